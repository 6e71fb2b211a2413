"""A failed control solve never ends the run: the safe control, held
weights, and the events reported."""

import numpy as np
import pytest
import control as ct

import neuroadapt_ctrl as nac
from neuroadapt_ctrl import _kernels
from neuroadapt_ctrl.solver import solve_newton
from neuroadapt_ctrl.systems import van_der_pol as vdp

RK4 = dict(solve_ivp_method=nac.RK4, solve_ivp_kwargs={'step': 0.01})
# one iteration and no tolerance: the solve fails wherever the networks'
# output depends on the control, that is once the weights are not zero
FORCED = {'nac_maxiter': 1, 'nac_tol': 1e-15}


def vdp_loop(**options):
    nominal = vdp.create_nominal_model()
    return nac.create_adaptive_loop(
        vdp.create_plant(), nominal, vdp.create_nominal_controller(nominal),
        vdp.create_networks(), slack=vdp.SLACK, **options)


def weights(resp, loop):
    rows = [i for i, label in enumerate(loop.sys.state_labels)
            if label.startswith(loop.adaptive_law.name)]
    return resp.states[rows]


def run(loop, tfinal=4.0, params=None, **options):
    T = np.linspace(0, tfinal, int(round(100 * tfinal)) + 1)
    return ct.input_output_response(loop.sys, T, 0,
                                    loop.initial_state([1.0, 1.0]),
                                    params=params or {}, **{**RK4, **options})


@pytest.fixture(scope='module')
def forced():
    loop = vdp_loop()
    return loop, run(loop, params=FORCED)


def test_a_forced_failure_runs_to_the_end_and_is_reported(forced):
    loop, resp = forced
    status = nac.signal(resp, 'solver_status')
    assert resp.time[-1] == 4.0 and np.all(np.isfinite(resp.states))
    report = nac.fallback_report(resp)
    # the report is the status signal's runs of failures, no more, no less
    assert report.count >= 1
    assert np.isclose(report.fraction,
                      np.mean(status[:-1] != 0), atol=2 / status.size)
    assert all(c == nac.SolverStatus.NOT_CONVERGED for c in report.causes)
    assert str(report).startswith(f"{report.count} fallback event(s)")
    with pytest.raises(nac.ControlSolveError, match="did not converge"):
        run(vdp_loop(on_failure='raise'), params=FORCED)


def test_the_weights_hold_while_the_solve_fails(forced):
    loop, resp = forced
    status = nac.signal(resp, 'solver_status')
    W = weights(resp, loop)
    # between two failed samples the weights do not move at all
    held = (status[:-1] != 0) & (status[1:] != 0)
    assert held.sum() > 100
    step = np.abs(np.diff(W, axis=1))[:, held]
    assert step.max() <= 1e-12 * max(1.0, np.abs(W).max())
    # once the solve converges again (the iteration limit restored), the
    # loop learns again from the held weights
    T = resp.time[-1] + np.linspace(0, 0.3, 31)
    after = ct.input_output_response(loop.sys, T, 0, resp.states[:, -1],
                                     **RK4)
    assert np.all(nac.signal(after, 'solver_status') == 0)
    assert np.abs(np.diff(weights(after, loop), axis=1)).max() > 1e-8


def test_the_safe_control_is_the_nominal_law_at_the_plants_state(forced):
    loop, resp = forced
    failed = np.flatnonzero(nac.signal(resp, 'solver_status') != 0)
    nominal = vdp.create_nominal_model()
    ctrl = vdp.create_nominal_controller(nominal)
    model_states = nominal.output_labels
    for k in failed[::max(1, len(failed) // 20)]:
        x = nac.signals(resp, 'x')[:, k]
        # the nominal controller itself, its state inputs given the plant's
        # state (its other inputs, the loop's, are 0 here)
        inputs = np.array([x[model_states.index(label)]
                           if label in model_states else 0.0
                           for label in ctrl.input_labels])
        expected = np.atleast_1d(ctrl.output(resp.time[k], [], inputs))
        np.testing.assert_allclose(nac.signals(resp, 'u')[:, k], expected,
                                   atol=1e-9 * max(1, abs(expected).max()))
        np.testing.assert_array_equal(nac.signals(resp, 'us')[:, k], 0.0)


def test_a_failed_solve_throughout_is_the_nominal_controller_alone():
    # the solve forced to fail at every sample: the plant runs under the
    # nominal controller's law, as under the nominal controller alone
    loop = vdp_loop()
    T = np.linspace(0, 4, 401)
    # weights not zero from the start: the networks' output depends on the
    # control, so one iteration fails at t = 0 already
    X0 = loop.initial_state([1.0, 1.0],
                            W0=np.full(loop.networks.nweights, 1e-3))
    forced = ct.input_output_response(loop.sys, T, 0, X0, params=FORCED,
                                      **RK4)
    alone = ct.input_output_response(loop.nominal_case([1.0, 1.0]).sys, T,
                                     0, [1.0, 1.0], **RK4)
    failed = nac.signal(forced, 'solver_status') != 0
    assert failed[:-1].all()
    np.testing.assert_allclose(nac.signals(forced, 'x'),
                               nac.signals(alone, 'x'), atol=1e-9)


@pytest.mark.parametrize("compiled", [None, False])
def test_the_fallback_is_the_same_on_the_compiled_path(forced, compiled):
    if compiled is None and not _kernels.available():
        pytest.skip("needs numba")
    loop, resp = forced
    fast = nac.simulate(loop.sys, resp.time, 0, loop.initial_state([1.0, 1.0]),
                        step=0.01, params=FORCED, compiled=compiled)
    np.testing.assert_allclose(fast.states, resp.states, atol=1e-9)
    np.testing.assert_array_equal(nac.signal(fast, 'solver_status'),
                                  nac.signal(resp, 'solver_status'))


def test_warn_falls_back_and_warns():
    with pytest.warns(RuntimeWarning, match="did not converge"):
        resp = run(vdp_loop(on_failure='warn'), tfinal=1.0, params=FORCED)
    assert resp.time[-1] == 1.0


def test_ignore_keeps_the_last_iterate_and_keeps_learning(forced):
    loop, resp = forced
    quiet = vdp_loop(on_failure='ignore')
    ignored = run(quiet, params=FORCED)
    status = nac.signal(ignored, 'solver_status')
    assert np.any(status != 0)
    # not frozen: the weights move between failed samples
    held = (status[:-1] != 0) & (status[1:] != 0)
    assert np.abs(np.diff(weights(ignored, quiet), axis=1))[:, held].max() \
        > 1e-6


def test_a_report_of_a_clean_run():
    resp = run(vdp_loop(), tfinal=1.0)
    report = nac.fallback_report(resp)
    assert report.count == 0 and report.fraction == 0.0
    assert str(report) == ("the control solve converged at every sample (an "
                           "event between two samples is not seen here)")
    with pytest.raises(ct.ControlArgument, match="no solver_status output"):
        nac.fallback_report(ct.input_output_response(
            ct.rss(2, 1, 1), np.linspace(0, 1, 11), 0))


def test_damped_newton_converges_where_the_full_step_overshoots():
    # 10 atan(v) = 0 from v = 3: the full Newton step goes to -9.5, then
    # further out every step; halving it while the residual rises converges
    G, H = np.eye(1), np.zeros(1)
    res = solve_newton(G, H, lambda v: 10 * np.arctan(v) - v,
                       lambda v: np.diag(10 / (1 + v ** 2) - 1),
                       np.array([3.0]), 1e-12, 50)
    assert res.status == nac.SolverStatus.CONVERGED
    assert abs(res.V[0]) < 1e-11 and res.iterations < 20
    # the plain step overshoots to a larger residual (what damping avoids)
    v1 = 3.0 - 10 * np.arctan(3.0) / (10 / 10.0)
    assert abs(10 * np.arctan(v1)) > abs(10 * np.arctan(3.0))


def test_failures_at_an_adaptive_integrators_stages_do_not_end_the_run():
    # python-control's default integrator (RK45) evaluates trial stages off
    # the trajectory; a failed solve there falls back like any other, and
    # the step's error estimate decides: the run reaches the end
    loop = vdp_loop()
    T = np.linspace(0, 4, 41)
    with pytest.warns(nac.FallbackWarning):
        resp = ct.input_output_response(loop.sys, T, 0,
                                        loop.initial_state([1.0, 1.0]),
                                        params=FORCED)
    assert resp.time[-1] == 4.0 and np.all(np.isfinite(resp.states))
    assert nac.fallback_report(resp).count >= 1
