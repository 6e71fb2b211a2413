"""The closed-loop builder: wiring, analytic properties, errors."""

import warnings

import numpy as np
import pytest
import control as ct

import neuroadapt_ctrl as nac
from neuroadapt_ctrl.systems import van_der_pol as vdp

TIGHT = dict(solve_ivp_kwargs={'rtol': 1e-10, 'atol': 1e-12})


def vdp_loop(**options):
    nominal = vdp.create_nominal_model()
    return nac.create_adaptive_loop(
        vdp.create_plant(), nominal, vdp.create_nominal_controller(nominal),
        vdp.create_networks(), slack=vdp.SLACK, **options)


def test_initial_state_follows_state_labels():
    loop = vdp_loop()
    X0 = loop.initial_state([1.0, 2.0], xa0=[3.0, 4.0], W0=np.arange(54.0))
    labels = loop.sys.state_labels
    assert labels[:6] == ['plant_x[0]', 'plant_x[1]', 'nominal_model_xn[0]',
                          'nominal_model_xn[1]', 'approximate_xa[0]',
                          'approximate_xa[1]']
    np.testing.assert_array_equal(X0[:6], [1, 2, 1, 2, 3, 4])
    np.testing.assert_array_equal(X0[6:], np.arange(54.0))


def test_approximate_state_equals_nominal_state_when_started_together():
    # With Xd(0) = Xa(0) the control solution keeps Xa = Xd (method.md)
    loop = vdp_loop()
    resp = ct.input_output_response(loop.sys, np.linspace(0, 3, 31), 0,
                                    loop.initial_state([1.0, 1.0]), **TIGHT)
    xa, xd = nac.signals(resp, 'xa'), nac.signals(resp, 'xn')
    assert np.max(np.abs(xa - xd)) < 1e-8
    assert np.max(np.abs(nac.signals(resp, 'x') - xd)) > 1e-3


@pytest.mark.parametrize("K", [1.0, 2.5])
def test_approximate_error_decays_with_gain_K(K):
    # (Xa - Xd)' = -K (Xa - Xd) exactly: an exponential at rate K
    loop = vdp_loop(K=K)
    e0 = np.array([0.2, -0.1])
    X0 = loop.initial_state([1.0, 1.0], xa0=np.array([1.0, 1.0]) + e0)
    t = np.linspace(0, 2, 21)
    resp = ct.input_output_response(loop.sys, t, 0, X0, **TIGHT)
    error = nac.signals(resp, 'xa') - nac.signals(resp, 'xn')
    np.testing.assert_allclose(error, np.outer(e0, np.exp(-K * t)),
                               rtol=1e-6, atol=1e-10)


def test_gain_K_from_params():
    loop = vdp_loop(K=1.0)
    e0 = np.array([0.2, -0.1])
    X0 = loop.initial_state([1.0, 1.0], xa0=np.array([1.0, 1.0]) + e0)
    t = np.linspace(0, 1, 11)
    resp = ct.input_output_response(loop.sys, t, 0, X0, params={'nac_K': 3.0},
                                    **TIGHT)
    error = nac.signals(resp, 'xa') - nac.signals(resp, 'xn')
    np.testing.assert_allclose(error, np.outer(e0, np.exp(-3.0 * t)),
                               rtol=1e-6, atol=1e-10)


def swapped_loops():
    """The same LQR gain as the helper, as statefbk and as a plain nlsys."""
    nominal = vdp.create_nominal_model()
    lqr = vdp.create_nominal_controller(nominal)
    gain = lqr.lqr_gain
    statefbk, _ = ct.create_statefbk_iosystem(
        nominal, gain, xd_labels='xref[{i}]', ud_labels='uref[{i}]',
        inputs=['xref[0]', 'xref[1]', 'uref[0]', 'xn[0]', 'xn[1]'],
        outputs=['un[0]'], name='statefbk')
    regulation = ct.nlsys(None, lambda t, x, u, p: np.zeros(3),
                          inputs=0, outputs=['xref[0]', 'xref[1]', 'uref[0]'],
                          name='setpoint')
    plain = ct.nlsys(None, lambda t, x, u, p: -gain @ u, inputs=['xn[0]', 'xn[1]'],
                     outputs=['un[0]'], name='plain')
    return [(lqr, None), (statefbk, regulation), (plain, None)]


def test_nominal_controllers_swap_without_touching_adaptive_blocks():
    t = np.linspace(0, 2, 21)
    finals = []
    for controller, reference in swapped_loops():
        nominal = vdp.create_nominal_model()
        loop = nac.create_adaptive_loop(
            vdp.create_plant(), nominal, controller, vdp.create_networks(),
            slack=vdp.SLACK, reference=reference)
        resp = ct.input_output_response(loop.sys, t, 0,
                                        loop.initial_state([1.0, 1.0]), **TIGHT)
        finals.append(nac.signals(resp, 'x'))
    np.testing.assert_allclose(finals[1], finals[0], atol=1e-8)
    np.testing.assert_allclose(finals[2], finals[0], atol=1e-8)


def test_failed_solve_raises_with_time_and_state():
    loop = vdp_loop(maxiter=1, tol=1e-14, on_failure='raise')
    with pytest.raises(nac.ControlSolveError,
                       match=r"at t = .*, X = .*: the control solve did not"):
        ct.input_output_response(loop.sys, np.linspace(0, 5, 11), 0,
                                 loop.initial_state([1.0, 1.0]))


def test_failed_solve_ignored_is_visible_in_status():
    loop = vdp_loop(maxiter=1, tol=1e-14, on_failure='ignore')
    resp = ct.input_output_response(loop.sys, np.linspace(0, 2, 21), 0,
                                    loop.initial_state([1.0, 1.0]))
    status = nac.signal(resp, 'solver_status')
    assert np.any(status == nac.SolverStatus.NOT_CONVERGED)
    assert np.all(nac.signal(resp, 'solver_iterations') <= 1)


def test_singular_slack_at_initial_state():
    # C parallel to g0 at X = 0: G = [[0, 0], [1, 1]] is singular
    nominal = vdp.create_nominal_model()
    loop = nac.create_adaptive_loop(
        vdp.create_plant(), nominal, vdp.create_nominal_controller(nominal),
        vdp.create_networks(), slack=[[0.0], [1.0]])
    with pytest.raises(ct.ControlArgument,
                       match="slack: G = .* singular or badly conditioned"):
        loop.initial_state([0.0, 0.0])


def test_initial_state_bad_arguments():
    loop = vdp_loop()
    with pytest.raises(ct.ControlDimension, match=r"x0: expected shape \(2,\)"):
        loop.initial_state([1.0])
    with pytest.raises(ct.ControlDimension, match=r"W0: expected shape \(54,\)"):
        loop.initial_state([1.0, 1.0], W0=np.zeros(3))
    with pytest.raises(TypeError, match="unexpected keyword 'plant'"):
        loop.initial_state([1.0, 1.0], plant=[0.0, 0.0])
    with pytest.raises(ct.ControlArgument, match="x0: expected finite"):
        loop.initial_state([np.nan, 1.0])


def builder_args():
    nominal = vdp.create_nominal_model()
    return dict(plant=vdp.create_plant(), nominal_model=nominal,
                nominal_controller=vdp.create_nominal_controller(nominal),
                networks=vdp.create_networks(), slack=vdp.SLACK)


@pytest.mark.parametrize("change, error, match", [
    (dict(plant=vdp.create_plant(name='controller')), ct.ControlArgument,
     "system names must be unique"),
    (dict(plant=ct.nlsys(lambda t, x, u, p: -x, None, states=3, inputs=1,
                         name='p3')), ct.ControlDimension,
     "plant: expected 2 states, 1 inputs and 2 outputs"),
    (dict(plant=ct.nlsys(lambda t, x, u, p: -x, lambda t, x, u, p: 2 * x,
                         states=2, inputs=1, outputs=2, name='p2')),
     ct.ControlArgument, r"plant: expected the outputs to be the state"),
    (dict(nominal_controller=ct.nlsys(None, lambda t, x, u, p: u,
                                      inputs=['xn[0]', 'xn[1]'], outputs=2,
                                      name='nc')),
     ct.ControlDimension, r"nominal_controller: expected outputs named \['un\[0\]'\]"),
    (dict(reference=ct.nlsys(None, lambda t, x, u, p: u, inputs=1, outputs=1,
                             name='r')),
     ct.ControlArgument, "reference: expected an InputOutputSystem with no"),
    (dict(split=nac.split_model(vdp.create_nominal_model(), slack=vdp.SLACK)),
     ct.ControlArgument, "slack: give the slack matrix in split, not both"),
    (dict(networks=[None, None]), ct.ControlArgument,
     "networks: expected a ChannelNetworks"),
    (dict(slack=None), ct.ControlArgument, r"slack: expected a \(2, 1\)"),
    (dict(gamma=-1.0), ct.ControlArgument, "gamma: expected positive values"),
    (dict(on_failure='panic'), ct.ControlArgument,
     "on_failure: expected one of"),
])
def test_builder_bad_arguments(change, error, match):
    args = builder_args()
    args.update(change)
    with pytest.raises(error, match=match):
        nac.create_adaptive_loop(**args)


def diverging_loop(on_failure):
    """The Van der Pol loop on a plant with x1' += 5 x1^2: finite-time blow-up."""
    nominal = vdp.create_nominal_model()
    plant = ct.nlsys(
        lambda t, x, u, p: vdp.vector_field(x, u) + [5 * x[0] ** 2, 0], None,
        states=['x[0]', 'x[1]'], inputs=['u[0]'], outputs=['x[0]', 'x[1]'],
        name='plant')
    return nac.create_adaptive_loop(
        plant, nominal, vdp.create_nominal_controller(nominal),
        vdp.create_networks(), split=vdp.create_split(nominal),
        on_failure=on_failure)


@pytest.mark.parametrize("fused", [False, True])
@pytest.mark.parametrize("policy, match", [
    ('raise', "the control solve did not converge: the loop is diverging"),
    ('warn', "the loop has diverged"),
    ('ignore', "the loop has diverged"),
    ('fallback', "the loop has diverged"),
])
def test_divergence_is_announced_under_every_policy(policy, match, fused):
    loop = diverging_loop(policy)
    sys = nac.fuse(loop.sys) if fused else loop.diagram
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', RuntimeWarning)
        with pytest.raises(nac.ControlSolveError,
                           match=r"at t = 0\.\d+, X = .*\]: " + match):
            ct.input_output_response(
                sys, np.arange(0, 2, 0.01), 0, loop.initial_state([1.0, 1.0]),
                solve_ivp_method=nac.RK4, solve_ivp_kwargs={'step': 0.01})


def test_divergence_warns_before_it_raises():
    loop = diverging_loop('warn')
    with pytest.warns(RuntimeWarning, match="did not converge"):
        with pytest.raises(nac.ControlSolveError, match="the loop has diverged"):
            ct.input_output_response(
                loop.sys, np.arange(0, 2, 0.01), 0,
                loop.initial_state([1.0, 1.0]), solve_ivp_method=nac.RK4,
                solve_ivp_kwargs={'step': 0.01})


def test_sensor_block_feeds_the_adaptive_blocks():
    nominal = vdp.create_nominal_model()
    bias = ct.nlsys(None, lambda t, x, y, p: y + [0.0, 0.1], inputs=2,
                    outputs=2, name='sensor')
    loop = nac.create_adaptive_loop(
        vdp.create_plant(), nominal, vdp.create_nominal_controller(nominal),
        vdp.create_networks(), split=vdp.create_split(nominal), sensor=bias)
    resp = ct.input_output_response(loop.sys, np.linspace(0, 1, 11), 0,
                                    loop.initial_state([1.0, 1.0]))
    np.testing.assert_allclose(nac.signals(resp, 'xm') - nac.signals(resp, 'x'),
                               np.array([[0.0], [0.1]]) * np.ones(11),
                               atol=1e-12)
    with pytest.raises(ct.ControlDimension,
                       match="sensor: expected an InputOutputSystem with 2"):
        nac.create_adaptive_loop(
            vdp.create_plant(), nominal, vdp.create_nominal_controller(nominal),
            vdp.create_networks(), split=vdp.create_split(nominal),
            sensor=ct.nlsys(None, lambda t, x, y, p: y, inputs=1, outputs=1,
                            name='sensor'))


@pytest.mark.parametrize("policy", ['raise', 'warn', 'ignore', 'fallback'])
def test_slack_turning_singular_during_the_run(policy):
    # C(X) = [-10 max(x1 - 0.5, 0), 10]: G = [[0, c1], [g, 10]] is singular
    # once x1 < 0.5, which the Van der Pol loop reaches within 3 s.  The
    # networks take X only, so the solve is closed form up to there (with
    # us in the basis the iteration stops contracting first, and that is
    # what gets reported)
    def slack(t, x, p):
        return np.array([[-10.0 * max(x[0] - 0.5, 0.0)], [10.0]])
    nominal = vdp.create_nominal_model()
    split = nac.split_model(nominal, slack=slack, g0=vdp.control_map)
    networks = nac.ChannelNetworks(
        nac.KroneckerBasis(x={0: 'trig', 1: 'trig'}), nstates=2)
    loop = nac.create_adaptive_loop(
        vdp.create_plant(), nominal, vdp.create_nominal_controller(nominal),
        networks, split=split, on_failure=policy)
    run = dict(timepts=np.linspace(0, 3, 31), inputs=0,
               initial_state=loop.initial_state([1.0, 1.0]),
               solve_ivp_method=nac.RK4, solve_ivp_kwargs={'step': 0.01})
    singular = r"at t = .*: G = \[g0\(X\) C\(X\)\] is singular"
    if policy == 'raise':
        with pytest.raises(nac.ControlSolveError, match=singular):
            ct.input_output_response(loop.sys, **run)
    elif policy == 'warn':
        with pytest.warns(RuntimeWarning, match=singular):
            ct.input_output_response(loop.sys, **run)
    else:
        resp = ct.input_output_response(loop.sys, **run)
        status = nac.signal(resp, 'solver_status')
        assert np.any(status == nac.SolverStatus.SINGULAR)
        x1 = nac.signal(resp, 'x[0]')
        late = status == nac.SolverStatus.SINGULAR
        assert np.all(x1[late] < 0.5)
        u = nac.signal(resp, 'u[0]')[late]
        if policy == 'ignore':
            # where singular, the nominal control goes to the plant
            np.testing.assert_allclose(u, nac.signal(resp, 'un[0]')[late])
        else:
            # the nominal controller's law at the plant's state: the LQR's
            # un + D (x - xn), D = -K
            x, xn = nac.signals(resp, 'x')[:, late], nac.signals(resp, 'xn')
            un = nac.signal(resp, 'un[0]')[late]
            K = np.asarray(vdp.create_nominal_controller(nominal).linearize(
                [], np.zeros(2)).D)
            expected = un + (K @ (x - xn[:, late])).ravel()
            np.testing.assert_allclose(u, expected, atol=1e-9)


@pytest.mark.parametrize("example", ['van_der_pol', 'double_pendulum'])
def test_the_nominal_case_is_the_examples_own_baseline(example):
    import importlib
    mod = importlib.import_module(f"neuroadapt_ctrl.systems.{example}")
    ex = mod.paper_example(tfinal=2.0)
    n = ex.loop.split.nstates
    case = ex.loop.nominal_case(ex.adaptive.X0[:n])
    resp = case.simulate(ex.timepts)
    ref = ex.nominal.simulate(ex.timepts)      # wired by hand in the example
    assert resp.output_labels[:len(ref.output_labels) - 2] == \
        ref.output_labels[:-2]
    np.testing.assert_allclose(resp.outputs[:n + 2], ref.outputs[:n + 2],
                               atol=1e-12, rtol=0)


def test_the_model_case_is_the_nominal_loop_unhedged():
    # with limits that clip, the loop's xn is the hedged model; the model
    # case is the nominal controller on the nominal model, as wired by hand
    nominal = vdp.create_nominal_model()
    K, _, _ = ct.lqr(nominal.linearize([0, 0], [0]), np.eye(2), 1.0)
    ctrl, by_hand = ct.create_statefbk_iosystem(nominal, K)
    loop = nac.create_adaptive_loop(vdp.create_plant(), nominal, ctrl,
                                    vdp.create_networks(), slack=vdp.SLACK,
                                    input_limits=([-0.5], [0.5]))
    case = loop.model_case([1.0, 1.0])
    assert case.sys.input_labels == ['xd[0]', 'xd[1]', 'ud[0]']
    assert case.sys.output_labels == ['xn[0]', 'xn[1]', 'un[0]']
    T = np.arange(0, 5 + 1e-9, 0.01)
    U = np.zeros((3, T.size))
    model = nac.simulate(case.sys, T, U, case.X0)
    ref = nac.simulate(by_hand, T, U, [1.0, 1.0])
    np.testing.assert_allclose(nac.signals(model, 'xn'), ref.outputs[:2],
                               atol=1e-9, rtol=0)
    assert np.abs(nac.signal(model, 'un[0]')).max() > 1.0   # would clip
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        resp = nac.simulate(loop.sys, T, U, loop.initial_state([1.0, 1.0]),
                            compiled=False)
    hedged = np.abs(nac.signals(resp, 'xn') - nac.signals(model, 'xn')).max()
    assert hedged > 1e-2
    with pytest.raises(TypeError, match=r"model_case\(\) got an "):
        loop.model_case([1.0, 1.0], plant=[0.0, 0.0])


def test_the_nominal_case_takes_the_loops_inputs_and_keeps_its_params():
    nominal = vdp.create_nominal_model()
    K, _, _ = ct.lqr(nominal.linearize([0, 0], [0]), np.eye(2), 1.0)
    ctrl, _ = ct.create_statefbk_iosystem(nominal, K)
    loop = nac.create_adaptive_loop(vdp.create_plant(), nominal, ctrl,
                                    vdp.create_networks(), slack=vdp.SLACK)
    case = loop.nominal_case([0.0, 0.25])
    assert case.sys.input_labels == ['xd[0]', 'xd[1]', 'ud[0]']
    T = np.arange(0, 5 + 1e-9, 0.01)
    U = np.vstack([0.5 * np.sin(0.5 * T), 0.25 * np.cos(0.5 * T),
                   np.zeros_like(T)])
    alone = ct.interconnect(       # the same, wired by hand
        [vdp.create_plant(), ctrl], inplist=['xd[0]', 'xd[1]', 'ud[0]'],
        connections=[['plant.u[0]', f'{ctrl.name}.un[0]'],
                     [f'{ctrl.name}.xn[0]', 'plant.x[0]'],
                     [f'{ctrl.name}.xn[1]', 'plant.x[1]']],
        outlist=['plant.x[0]', 'plant.x[1]'])
    for params in ({}, {'plant.a': 1.5}):
        resp = ct.input_output_response(case.sys, T, U, case.X0,
                                        params=params)
        base = ct.input_output_response(
            alone, T, U, [0.0, 0.25],
            params={'a': params['plant.a']} if params else {})
        np.testing.assert_allclose(nac.signals(resp, 'x'), base.outputs,
                                   atol=1e-9, rtol=0)
    with pytest.raises(TypeError, match="nominal_case\\(\\) got an "
                                        "unexpected keyword 'plant'"):
        loop.nominal_case([0.0, 0.25], plant=[1.0, 0.0])
