"""The double inverted pendulum (section 3.2): blocks and closed loop."""

import pathlib
import runpy

import numpy as np
import pytest
import control as ct

import neuroadapt_ctrl as nac
from neuroadapt_ctrl.systems import double_pendulum as dp

EXAMPLES = pathlib.Path(__file__).parents[1] / 'examples'
C = dp.COEFFICIENTS


# --- reference ------------------------------------------------------------

@pytest.mark.parametrize("t", [0.0, 1.3, 7.9])
def test_sinusoid_reference_against_analytic(t):
    ref = dp.create_reference()
    w = 2 * np.pi / 10
    expected = np.repeat([np.sin(w * t), w * np.cos(w * t),
                          -w ** 2 * np.sin(w * t)], 2)
    np.testing.assert_allclose(ref.output(t, [], []), expected, atol=1e-15)
    assert ref.output_labels == ['r[0]', 'r[1]', 'rdot[0]', 'rdot[1]',
                                 'rddot[0]', 'rddot[1]']


def test_reference_numeric_derivatives():
    ref = nac.create_reference(lambda t: [np.sin(t), t ** 3], size=2)
    t = 0.7
    np.testing.assert_allclose(
        ref.output(t, [], []),
        [np.sin(t), t ** 3, np.cos(t), 3 * t ** 2, -np.sin(t), 6 * t],
        rtol=1e-6, atol=1e-6)


def test_reference_bad_arguments():
    with pytest.raises(ct.ControlArgument, match="r: expected a callable"):
        nac.create_reference(1.0)
    with pytest.raises(ct.ControlArgument, match="rdot: expected a callable"):
        nac.create_reference(np.sin, rdot=2.0)
    with pytest.raises(ct.ControlDimension, match="r: expected r.t. .* to "
                       "return 2 values"):
        nac.create_reference(lambda t: [t, t, t], size=2)
    with pytest.raises(ct.ControlArgument, match="period: expected a positive"):
        nac.create_sinusoid_reference(period=0)


# --- dynamic inversion ----------------------------------------------------

def di_inputs(x, r, rdot, rddot):
    return np.concatenate([x, r, rdot, rddot])


def test_dynamic_inversion_by_hand():
    di = dp.create_nominal_controller(dp.create_nominal_model())
    x = np.array([0.3, -0.2, 0.1, 0.4])
    r, rdot, rddot = np.array([0.2, 0.3]), np.array([0.1, -0.1]), \
        np.array([0.05, 0.0])
    y = di.output(0, [], di_inputs(x, r, rdot, rddot))
    # x2' desired = R'' - (x2 - R') - (x1 - R), Kp = Kd = 1
    want1 = 0.05 - (-0.2 - 0.1) - (0.3 - 0.2)
    want2 = 0.0 - (0.4 + 0.1) - (0.1 - 0.3)
    u1 = np.arctanh((want1 - C['a1'] * np.sin(0.3) - C['b1']
                     - C['s1'] * np.sin(0.4)) / C['xi1'])
    u2 = np.arctanh((want2 - C['a2'] * np.sin(0.1) - C['b2']
                     - C['s2'] * np.sin(-0.2)) / C['xi2'])
    np.testing.assert_allclose(y[:2], [u1, u2], rtol=1e-9)
    assert y[2] == 0 and y[3] < 1e-12


def test_dynamic_inversion_clips_and_reports():
    di = dp.create_nominal_controller(dp.create_nominal_model())
    x = np.array([0.0, 0.0, 0.0, 0.0])
    # a reference 100 rad away needs |tanh u| > 1 on the first pendulum
    y = di.output(0, [], di_inputs(x, [100.0, 0.0], [0, 0], [0, 0]))
    assert y[2] == 1
    np.testing.assert_allclose(y[0], np.arctanh(1 - 1e-3))
    assert y[3] > 50


def test_dynamic_inversion_numeric_matches_closed_form():
    model = dp.create_nominal_model()
    closed = dp.create_nominal_controller(model)
    numeric = nac.create_dynamic_inversion_controller(
        model, positions=[0, 2], velocities=[1, 3], input_map=None)
    inputs = di_inputs([0.3, -0.2, 0.1, 0.4], [0.2, 0.3], [0.1, -0.1],
                       [0.05, 0.0])
    np.testing.assert_allclose(numeric.output(0, [], inputs)[:2],
                               closed.output(0, [], inputs)[:2], rtol=1e-8)
    assert numeric.output(0, [], inputs)[3] < 1e-9


@pytest.mark.parametrize("kwargs, error, match", [
    (dict(positions=[0], velocities=[1]), ct.ControlDimension,
     "positions, velocities: expected 2 pairs"),
    (dict(positions=[0, 7], velocities=[1, 3]), ct.ControlArgument,
     r"positions: expected state indices in 0..3"),
    (dict(positions=[0, 2], velocities=[1, 3], input_map='sigmoid'),
     ct.ControlArgument, "input_map: expected one of"),
    (dict(positions=[0, 2], velocities=[1, 3], input_map=(np.tanh,)),
     ct.ControlArgument, r"input_map: expected a \(forward, inverse, bound\)"),
    (dict(positions=[0, 2], velocities=[1, 3], Kp=-1.0), ct.ControlArgument,
     "Kp: expected a positive definite"),
])
def test_dynamic_inversion_bad_arguments(kwargs, error, match):
    with pytest.raises(error, match=match):
        nac.create_dynamic_inversion_controller(dp.create_nominal_model(),
                                                **kwargs)


# --- known-model split ----------------------------------------------------

@pytest.mark.parametrize("seed", [0, 1, 2])
def test_split_of_tanh_model_matches_analytic(seed):
    x = np.random.default_rng(seed).normal(size=4)
    numeric = nac.split_model(dp.create_nominal_model(), slack=dp.SLACK)
    f0 = [x[1], C['a1'] * np.sin(x[0]) + C['b1'] + C['s1'] * np.sin(x[3]),
          x[3], C['a2'] * np.sin(x[2]) + C['b2'] + C['s2'] * np.sin(x[1])]
    # sums of terms up to max |C| = 40 (sines computed by two routes): an
    # absolute tolerance at that scale, cancellation can bring a sum near 0
    scale = max(abs(v) for v in C.values())
    np.testing.assert_allclose(numeric.f0(0, x, {}), f0, rtol=1e-14,
                               atol=1e-12 * scale)
    np.testing.assert_allclose(numeric.g0(0, x, {}), dp.G0, atol=1e-7)
    u = np.array([0.4, -0.9])
    np.testing.assert_allclose(
        numeric.residual(0, x, u, {}),
        [0, C['xi1'] * (np.tanh(0.4) - 0.4), 0,
         C['xi2'] * (np.tanh(-0.9) + 0.9)], atol=1e-7)
    assert np.linalg.cond(numeric.G(0, x, {})) < 1e3


# --- Newton and fixed point on the same solve -----------------------------

@pytest.mark.parametrize("keep_residual",
                         [pytest.param(False, marks=pytest.mark.slow), True])
def test_newton_and_fixed_point_agree(keep_residual):
    model = dp.create_nominal_model()
    split = dp.create_split(model)
    nets = dp.create_networks()
    rng = np.random.default_rng(3)
    W = 0.02 * rng.normal(size=nets.nweights)
    inputs = np.concatenate([rng.normal(scale=0.3, size=12), [0.2, -0.3], W])
    out = {}
    for solver in nac.SOLVERS:
        ctrl = nac.create_model_following_controller(
            model, split, nets, K=5.0, tol=1e-13, solver=solver,
            keep_residual=keep_residual)
        out[solver] = ctrl.output(0, [], inputs)
    labels = ctrl.output_labels
    fixed, newton = (dict(zip(labels, out[s])) for s in nac.SOLVERS)
    for label in labels[:8]:            # u, us, dhat
        assert newton[label] == pytest.approx(fixed[label], abs=1e-10)
    assert newton['solver_status'] == fixed['solver_status'] == 0
    assert newton['solver_iterations'] < fixed['solver_iterations']
    assert 0 < fixed['solver_rate'] < 1       # a contraction, linear rate
    assert newton['solver_rate'] < fixed['solver_rate']   # faster


# --- closed loop, through the example script ------------------------------

@pytest.fixture(scope='module')
def results(tmp_path_factory):
    module = runpy.run_path(str(EXAMPLES / 'double_pendulum.py'),
                            run_name='test')
    outdir = tmp_path_factory.mktemp('figures')
    return module['main'](outdir), outdir


@pytest.mark.slow
def test_contract(results):
    out, _ = results
    ex = out['example']
    assert ex.timepts[-1] == 30.0
    for name in ('adaptive', 'nominal', 'ideal'):
        case = getattr(ex, name)
        assert case.sys.ninputs == 0
        np.testing.assert_array_equal(case.X0[:4], np.zeros(4))
        labels = set(out['responses'][name].output_labels)
        assert {'x[0]', 'x[3]', 'u[0]', 'u[1]', 'r[0]', 'r[1]'} <= labels
    assert {'xn[3]', 'xa[3]', 'us[1]', 'dhat[3]'} <= \
        set(out['responses']['adaptive'].output_labels)


@pytest.mark.slow
def test_nominal_controller_misses_reference_every_period(results):
    errors = results[0]['errors']
    assert np.all(errors['nominal'].max(axis=1) > 1.0)
    assert errors['ideal'][-1].max() < 1e-3


@pytest.mark.slow
def test_adaptive_controller_tracks_over_last_period(results):
    errors = results[0]['errors']
    assert errors['adaptive'][-1].max() < 0.03
    for name, row in results[0]['comparison'].items():
        assert row['last_period_error'].max() < 0.03, name
        assert row['worst_status'] == 0, name


@pytest.mark.slow
def test_network_outputs_follow_targets_after_start_up(results):
    out, _ = results
    resp = out['responses']['adaptive']
    target = nac.learning_target(resp, out['example'].loop)
    after = resp.time >= dp.PERIOD
    error = nac.rms((nac.signals(resp, 'dhat') - target)[:, after])
    assert np.all(error < 0.03)
    assert np.all(error < 0.05 * nac.rms(target[:, after]))


@pytest.mark.slow
def test_solver_reports_iterations(results):
    comparison = results[0]['comparison']
    fixed = comparison['fixed point, networks learn tanh residual']
    newton = comparison['Newton, networks learn tanh residual']
    assert 1 < fixed['iterations_max'] < 100
    assert newton['iterations_max'] < fixed['iterations_max']


@pytest.mark.slow
def test_newton_and_fixed_point_give_the_same_loop(results):
    variants = results[0]['variants']
    fixed = variants['fixed point, networks learn tanh residual'][1]
    newton = variants['Newton, networks learn tanh residual'][1]
    np.testing.assert_allclose(nac.signals(newton, 'x'),
                               nac.signals(fixed, 'x'), atol=1e-6)


@pytest.mark.slow
def test_figures_written(results):
    _, outdir = results
    for name in ('fig3_states', 'fig4_controls', 'fig5_networks'):
        assert (outdir / f'double_pendulum_{name}.png').stat().st_size > 10000


def test_scenario_cases_share_a_loop_yet_simulate_their_own_plant():
    T = np.linspace(0.0, 0.5, 51)
    shared = dp.scenario(delta=-0.3, Km=0.7, x1=0.1)
    other = dp.scenario(delta=0.3, Km=0.2)
    # K=5.0 is the paper's value: a loop option, so a loop built afresh
    fresh = dp.scenario(delta=-0.3, Km=0.7, x1=0.1, K=5.0)
    assert shared.sys.params['plant.delta'] == -0.3
    assert other.sys.params['plant.delta'] == 0.3
    runs = [nac.simulate(case.sys, T, 0, case.X0, compiled=False)
            for case in (shared, fresh)]
    np.testing.assert_allclose(runs[0].states, runs[1].states, rtol=0,
                               atol=1e-13)
    with pytest.raises(ct.ControlArgument, match="delta"):
        dp.scenario(delta=float('nan'))
