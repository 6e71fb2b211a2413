"""Actuator limits: clipping, the hedge, the saturation report."""

import warnings

import numpy as np
import pytest
import control as ct

import neuroadapt_ctrl as nac
from neuroadapt_ctrl.systems import van_der_pol as vdp


def test_actuator_clips_and_reports_the_excess():
    act = nac.create_actuator(([-1.0, -np.inf], [2.0, 0.5]), ninputs=2,
                              nstates=1)
    assert act.output_labels == ['ua[0]', 'ua[1]', 'u_excess[0]',
                                 'u_excess[1]']
    np.testing.assert_array_equal(act.output(0.0, [], [3.0, -7.0, 0.0]),
                                  [2.0, -7.0, 1.0, 0.0])
    np.testing.assert_allclose(act.output(0.0, [], [-1.5, 0.7, 0.0]),
                               [-1.0, 0.5, -0.5, 0.2], atol=1e-15)


def test_hedge_is_what_the_clipped_control_would_have_done():
    split = vdp.create_split(vdp.create_nominal_model())
    act = nac.create_actuator(([-1.0], [1.0]), 1, 2, split=split)
    x = np.array([0.5, -1.0])
    out = act.output(0.0, [], np.concatenate([[3.0], x]))
    g = 1 + x @ x                       # g0 = [0, 1 + x1^2 + x2^2]
    np.testing.assert_allclose(out, [1.0, 2.0, 0.0, g * 2.0], rtol=1e-12)
    inside = act.output(0.0, [], np.concatenate([[0.3], x]))
    np.testing.assert_array_equal(inside, [0.3, 0.0, 0.0, 0.0])


def test_a_hedged_model_that_diverges_says_what_it_is():
    # in a loop with input_limits the model block is the hedged model: its
    # divergence is the loop's under the limits, not the model function's
    ex = vdp.paper_example(input_limits=([-1.2], [1.2]))
    model = next(s for s in ex.loop.diagram.syslist
                 if s.name == 'nominal_model')
    with pytest.raises(nac.ControlSolveError, match=r"the loop has diverged "
                       r".*\(the block is the hedged nominal model: the "
                       r"model's rates less what input_limits took off the "
                       r"controls"):
        model.dynamics(0.0, [1e200, 1e200], [0.0, 0.0, 0.0])


def test_state_dependent_limits_are_read_at_the_plant_state():
    def limits(t, x, params):
        return -abs(x[0]), abs(x[0])
    act = nac.create_actuator(limits, 1, 1)
    np.testing.assert_array_equal(act.output(0.0, [], [5.0, -2.0]),
                                  [2.0, 3.0])

    def broken(t, x, params):
        return 1.0, -1.0
    act = nac.create_actuator(broken, 1, 1)
    with pytest.raises(ct.ControlArgument, match=r"input_limits\(t, x, params\)"
                       ": expected lower <= upper"):
        act.output(0.0, [], [0.0, 0.0])


@pytest.fixture(scope='module')
def limited():
    ex = vdp.paper_example(input_limits=([-1.2], [1.2]))
    resp = ct.input_output_response(nac.fuse(ex.adaptive.sys), ex.timepts,
                                    0, ex.adaptive.X0)
    return ex, resp


def test_hedged_loop_holds_within_the_limits(limited):
    """Van der Pol with |u| <= 1.2 (the unlimited loop asks up to 3.1)."""
    ex, resp = limited
    ua, u = nac.signal(resp, 'ua[0]'), nac.signal(resp, 'u[0]')
    assert np.abs(ua).max() <= 1.2
    assert np.abs(u).max() > 1.5                    # the limit was active
    np.testing.assert_allclose(nac.signal(resp, 'u_excess[0]'), u - ua,
                               atol=1e-15)
    # the plant follows the hedged nominal model and reaches the origin
    assert np.abs(nac.following_error(resp)[:, -100:]).max() < 1e-3
    assert np.abs(nac.signals(resp, 'x')[:, -1]).max() < 1e-3
    # the control solution still keeps Xa = Xn: the networks never see the
    # saturation deficit
    np.testing.assert_allclose(nac.signals(resp, 'xa'),
                               nac.signals(resp, 'xn'), atol=1e-6)


def test_saturation_report_counts_the_clipped_samples(limited):
    _, resp = limited
    report = nac.saturation_report(resp)
    excess = nac.signal(resp, 'u_excess[0]')
    assert report.fraction[0] == pytest.approx(np.mean(excess != 0))
    assert 0.05 < report.fraction[0] < 0.5
    assert report.max_excess[0] == pytest.approx(np.abs(excess).max())
    assert 'clipped at' in str(report)


def test_fused_and_diagram_agree_with_limits(limited):
    ex, fused = limited
    T = ex.timepts[:301]
    diagram = ct.input_output_response(ex.loop.diagram, T, 0, ex.adaptive.X0,
                                       solve_ivp_method=nac.RK4,
                                       solve_ivp_kwargs={'step': 0.01})
    again = ct.input_output_response(nac.fuse(ex.adaptive.sys), T, 0,
                                     ex.adaptive.X0, solve_ivp_method=nac.RK4,
                                     solve_ivp_kwargs={'step': 0.01})
    np.testing.assert_allclose(again.outputs, diagram.outputs, atol=1e-9)


def test_unhedged_loop_clips_but_leaves_the_model_alone():
    ex = vdp.paper_example(input_limits=([-2.0], [2.0]), hedging=False,
                           tfinal=1.0, npoints=11)
    assert 'hedge[0]' not in ex.loop.nominal_model.input_labels
    resp = ex.adaptive.simulate(ex.timepts)
    assert np.abs(nac.signal(resp, 'ua[0]')).max() <= 2.0


@pytest.mark.parametrize('limits, match', [
    (1.0, r"input_limits: expected \(lower, upper\)"),
    (([-1.0, 0.0], [1.0, 1.0]), r"input_limits\[0\]: expected a number or 1"),
    (([1.0], [1.0]), "expected lower < upper"),
    (([np.nan], [1.0]), r"input_limits\[0\]"),
    ((['a'], [1.0]), r"input_limits\[0\]"),
])
def test_input_limits_bad_input(limits, match):
    with pytest.raises(ct.ControlArgument, match=match):
        vdp.paper_example(input_limits=limits)


def test_saturation_report_needs_a_limited_loop():
    ex = vdp.paper_example(tfinal=0.1, npoints=3)
    with pytest.raises(ct.ControlArgument, match="no u_excess"):
        nac.saturation_report(ex.adaptive.simulate(ex.timepts))


def test_the_baseline_has_the_loops_actuator_limits(limited):
    # the nominal controller alone runs through the same clip: two
    # controllers on one plant with one actuator
    ex, _ = limited
    T = np.linspace(0, 5, 501)
    with warnings.catch_warnings():
        warnings.simplefilter('error')      # every output of the clip used
        case = ex.loop.nominal_case([1.0, 1.0])
    resp = case.simulate(T)
    assert 'u_excess[0]' in resp.output_labels
    u = nac.signal(resp, 'u[0]')
    assert np.abs(u).max() <= 1.2 + 1e-12
    # and clips what the controller asks: without limits it asks more
    free = vdp.paper_example(tfinal=5.0).loop.nominal_case([1.0, 1.0])
    assert np.abs(nac.signal(free.simulate(T), 'u[0]')).max() > 1.3


def test_the_report_says_when_xn_is_the_hedged_model(limited):
    ex, resp = limited
    report = nac.following_report(resp, ex.loop, warn=False)
    assert any(note.startswith("xn is the hedged nominal model")
               for note in report.notes)
    plain = vdp.paper_example(tfinal=2.0)
    resp = plain.adaptive.simulate(plain.timepts)
    assert not any(note.startswith("xn is") for note in
                   nac.following_report(resp, plain.loop, warn=False).notes)


def test_the_report_is_silent_on_hedging_when_nothing_was_clipped():
    # limits the run never reaches: xn is the nominal run itself
    ex = vdp.paper_example(tfinal=2.0, input_limits=([-50.0], [50.0]))
    resp = ex.adaptive.simulate(ex.timepts)
    assert not np.any(nac.signal(resp, 'u_excess[0]'))
    assert not any(note.startswith("xn is") for note in
                   nac.following_report(resp, ex.loop, warn=False).notes)


def test_a_plant_that_needs_more_than_the_limits_is_told_so():
    # the model rests at x = 0.6 on u = 0.6; the plant, losing 0.6 more,
    # needs u = 1.2 there, beyond the limit 0.9 (no hedging: xn is the
    # nominal loop's own run): the report said "it has settled ... no
    # remedy is known" and did not name the clip
    def model(t, x, u, p):
        return -x + u
    plant = ct.nlsys(lambda t, x, u, p: model(t, x, u, p) - 0.6, None,
                     states=['x[0]'], inputs=['u[0]'], outputs=['x[0]'],
                     name='plant')
    nominal = ct.nlsys(model, None, states=['xn[0]'], inputs=['un[0]'],
                       outputs=['xn[0]'], name='nominal_model')
    gain, _, _ = ct.lqr(nominal.linearize([0.0], [0.0]), 1.0, 1.0)
    ctrl, _ = ct.create_statefbk_iosystem(nominal, gain)
    T = np.linspace(0, 20, 2001)
    U = [0.6 * np.ones_like(T), 0.6 * np.ones_like(T)]
    loop = nac.augment(plant, nominal, ctrl, [0.0], T, U,
                       input_limits=([-0.9], [0.9]), hedging=False)
    resp = nac.simulate(loop.sys, T, U, loop.initial_state([0.0]),
                        compiled=False)
    report = nac.following_report(resp, loop, warn=False)
    assert not report.ok
    assert "the controls were at their limits over the final window (u[0] " \
        "100% of it; nac.saturation_report): the plant needs more than the " \
        "limits give there" in report.problems[0]
    assert "no remedy" not in report.problems[0]
