"""Slack design (design_slack, score_slack) and the following diagnostics."""

import warnings

import numpy as np
import pytest
import scipy.linalg
import control as ct

import neuroadapt_ctrl as nac
from neuroadapt_ctrl.systems import double_pendulum as dp
from neuroadapt_ctrl.systems import van_der_pol as vdp


def _direction(C):
    """Unit columns, sign fixed by the largest entry: compare ranges."""
    C = np.asarray(C, dtype=float)
    return scipy.linalg.orth(C) @ scipy.linalg.orth(C).T


def test_design_reproduces_the_papers_van_der_pol_direction():
    design = nac.design_slack(vdp.create_nominal_model(), g0=vdp.control_map)
    np.testing.assert_allclose(_direction(design.C), _direction(vdp.SLACK),
                               atol=1e-8)
    np.testing.assert_allclose(design.slack_poles[0], [-1.0], atol=1e-6)
    # sigma_min(C) = 10 sigma_min(g0(0)) = 10, and scale sets the factor
    assert np.linalg.norm(design.C) == pytest.approx(10.0, rel=1e-8)
    balanced = nac.design_slack(vdp.create_nominal_model(), scale=1.0)
    np.testing.assert_allclose(balanced.C, design.C / 10, rtol=1e-10)


def test_design_places_the_pendulum_poles_at_its_instability():
    model = dp.create_nominal_model()
    # The linearisation at rest (eq. 72), by hand: x2' = a1 x1 + s1 x4,
    # x4' = a2 x3 + s2 x2
    c = dp.COEFFICIENTS
    a1, a2, s1, s2 = c['a1'], c['a2'], c['s1'], c['s2']
    A = np.array([[0, 1, 0, 0], [a1, 0, 0, s1], [0, 0, 0, 1], [0, s2, a2, 0]])
    rate = np.max(np.linalg.eigvals(A).real)
    assert rate > 1
    design = nac.design_slack(model, g0=dp.G0)
    np.testing.assert_allclose(np.sort(design.slack_poles[0].real),
                               [-1.25 * rate, -rate], rtol=1e-6)
    paper = nac.score_slack(model, dp.SLACK, g0=dp.G0)
    np.testing.assert_allclose(paper.slack_poles[0], [-1.0, -1.0], atol=1e-6)
    assert design.ok and paper.ok


@pytest.mark.parametrize('case', ['vdp', 'pendulum'])
def test_designed_G_is_nonsingular_over_the_region(case):
    if case == 'vdp':
        model, g0, region = vdp.create_nominal_model(), vdp.control_map, \
            ([-2.0, -2.0], [2.0, 2.0])
    else:
        model, g0, region = dp.create_nominal_model(), dp.G0, \
            ([-1.2] * 4, [1.2] * 4)
    design = nac.design_slack(model, g0=g0, region=region)
    assert len(design.points) > 1
    assert np.all(np.isfinite(design.condition))
    assert np.max(design.condition) < 1e3
    assert np.all(design.slack_poles.real < 0)


def test_slack_poles_are_the_following_error_dynamics():
    """Linear plant = model, networks frozen: e' = (C S (A + I) - I) e.

    With Xa = Xn at the start (the control solution keeps them equal) and
    W = 0, the following error X - Xn is linear with eigenvalues -1 along
    range(g0) and the slack poles; the simulated error must match the
    matrix exponential.
    """
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, -2.0, -0.5]])
    B = np.array([[0.0], [0.0], [1.0]])

    def linear(t, x, u, p):
        return A @ x + B @ u

    names = dict(inputs=['u[0]'], outputs=[f'x[{i}]' for i in range(3)],
                 states=[f'x[{i}]' for i in range(3)])
    plant = ct.nlsys(linear, None, name='plant', **names)
    nominal = ct.nlsys(linear, None, name='nominal_model', inputs=['un[0]'],
                       outputs=[f'xn[{i}]' for i in range(3)],
                       states=[f'xn[{i}]' for i in range(3)])
    lqr = nac.create_lqr_controller(nominal, Q=np.eye(3), R=1.0)
    design = nac.design_slack(nominal, poles=[-0.5, -2.0])
    np.testing.assert_allclose(np.sort(design.slack_poles[0].real),
                               [-2.0, -0.5], atol=1e-6)
    nets = nac.ChannelNetworks(nac.KroneckerBasis(x={0: 'trig'}), 3)
    loop = nac.create_adaptive_loop(plant, nominal, lqr, nets,
                                    slack=design.C, gamma=1e-12)
    x0, xn0 = np.array([0.3, -0.2, 0.1]), np.zeros(3)
    T = np.linspace(0.0, 4.0, 41)
    resp = ct.input_output_response(
        loop.sys, T, 0, loop.initial_state(x0, xd0=xn0, xa0=xn0),
        solve_ivp_kwargs=dict(rtol=1e-10, atol=1e-12))
    C = design.C
    S = np.linalg.inv(np.hstack([B, C]))[1:]
    M = C @ S @ (A + np.eye(3)) - np.eye(3)
    expected = np.column_stack([scipy.linalg.expm(M * t) @ (x0 - xn0)
                                for t in T])
    np.testing.assert_allclose(nac.following_error(resp), expected,
                               atol=1e-7)
    eig = np.sort(np.linalg.eigvals(M).real)
    np.testing.assert_allclose(eig, [-2.0, -1.0, -0.5], atol=1e-6)


def test_score_flags_the_all_positive_reading():
    report = nac.score_slack(vdp.create_nominal_model(), [[10.0], [10.0]])
    assert not report.ok
    assert 'grows' in report.problems[0]
    np.testing.assert_allclose(report.slack_poles[0], [1.0], atol=1e-6)
    assert 'problems' in str(report)


def test_an_unstable_slack_pole_warns_and_its_failure_names_the_slack():
    nominal = vdp.create_nominal_model()
    build = [vdp.create_plant(), nominal,
             vdp.create_nominal_controller(nominal), vdp.create_networks()]
    with pytest.warns(UserWarning, match=r"slack: C puts a slack pole at 1 "
                      r"at X = 0, U = 0 .* grows .*nac.design_slack"):
        loop = nac.create_adaptive_loop(*build, slack=[[10.0], [10.0]],
                                        on_failure='raise')
    with pytest.raises(nac.ControlSolveError,
                       match=r"or the slack matrix: where a slack pole of C "
                       r"is not stable .*nac.score_slack"):
        nac.simulate(loop.sys, np.linspace(0, 15, 1501), 0,
                     loop.initial_state([1.0, 1.0]))
    with warnings.catch_warnings():
        warnings.simplefilter('error')          # the paper's C: no notice
        nac.create_adaptive_loop(*build, slack=vdp.SLACK)
    # the remedy named: design_slack's C runs the 15 s
    designed = nac.create_adaptive_loop(
        *build, slack=nac.design_slack(nominal).C, on_failure='raise')
    resp = nac.simulate(designed.sys, np.linspace(0, 15, 1501), 0,
                        designed.initial_state([1.0, 1.0]))
    assert np.all(nac.signal(resp, 'solver_status') == 0)


def test_score_flags_a_slow_and_a_marginal_slack():
    model = vdp.create_nominal_model()
    slow = nac.score_slack(model, [[-10.0], [0.5]])
    np.testing.assert_allclose(slow.slack_poles[0], [-0.05], atol=1e-6)
    assert not slow.ok and 'slow' in slow.problems[0]
    marginal = nac.score_slack(model, [[1.0], [0.0]])
    assert 'does not decay' in marginal.problems[0]


def test_score_flags_a_singular_G_over_the_region():
    # C parallel to g0: G singular everywhere
    report = nac.score_slack(vdp.create_nominal_model(), [[0.0], [1.0]],
                             region=([-1, -1], [1, 1]))
    assert not report.ok
    assert 'singular' in report.problems[0]
    assert np.all(np.isinf(report.condition))


def test_score_of_a_split_uses_its_slack():
    split = vdp.create_split(vdp.create_nominal_model())
    report = nac.score_slack(split)
    np.testing.assert_allclose(report.C, vdp.SLACK)
    assert report.ok


def test_state_dependent_slack_is_scored_at_each_state():
    def C(t, x, p):         # flips sign with x1: unstable for x1 > 0
        return np.array([[-1.0], [-np.sign(x[0]) or 1.0]])
    report = nac.score_slack(vdp.create_nominal_model(), C,
                             x0=[-0.5, 0.0], region=([-1, 0], [1, 0]))
    assert report.slack_poles[0].real[0] < 0
    assert not report.ok and 'grows' in report.problems[0]


def test_poles_that_placement_cannot_reach_are_refused():
    # one input, a pole repeated three times: scipy cannot place it
    from neuroadapt_ctrl.systems import cart_pole as cp
    with pytest.raises(ct.ControlArgument, match="poles: cannot place|"
                       "poles: pole placement did not reach"):
        nac.design_slack(cp.create_nominal_model(), poles=[-2.0, -2.0, -2.0])


def test_unmatched_gain_falls_with_faster_slack_poles():
    """Van der Pol at the origin, networks off, C ~ [1, p] (slack pole p).

    By hand: M = I - C S (A + I) = [[0, -1], [-p, 1 - p]], so a unit
    constant uncertainty in x1' (unmatched) leaves the steady error
    M^-1 [1, 0] = -[1 - p, p] / p, of norm sqrt((1 - p)^2 + p^2) / |p|.
    """
    model = vdp.create_nominal_model()
    gains = []
    for p in (-0.5, -2.0, -8.0):
        design = nac.design_slack(model, poles=[p])
        expected = np.hypot(1 - p, p) / abs(p)
        assert design.unmatched_gain[0] == pytest.approx(expected, rel=1e-6)
        gains.append(design.unmatched_gain[0])
    assert gains[0] > gains[1] > gains[2]


def test_design_names_a_clipped_input_as_the_cause():
    clipped = ct.nlsys(lambda t, x, u, p: [x[1], np.clip(u[0], 0.0, 1.0)],
                       None, states=2, inputs=1)
    with pytest.raises(ct.ControlArgument, match="g0: .*forward difference"):
        nac.design_slack(clipped)


def test_uncoupled_unactuated_state_has_no_slack_design():
    # x0' = x0 (no coupling to x1), x1' = u
    model = ct.nlsys(lambda t, x, u, p: [x[0], u[0]], None, states=2,
                     inputs=1)
    with pytest.raises(ct.ControlArgument, match="not coupled"):
        nac.design_slack(model)


def _joint(k=100.0, g=10.0):
    """A link behind a linear spring, the motor driven (unit inertias):
    x = [q1, q1', q2, q2'], u the motor torque."""
    return ct.nlsys(lambda t, x, u, p: [
        x[1], -g * x[0] - k * (x[0] - x[2]), x[3], k * (x[0] - x[2]) + u[0]],
        None, states=4, inputs=1)


@pytest.mark.parametrize('poles', [[-20.0, -25.0], [-6.0 + 9.0j, -6.0 - 9.0j]])
def test_a_free_direction_is_in_C_and_the_other_poles_are_placed(poles):
    # the link angle free: l^T e = 0 (l orthogonal to C) needs no link angle.
    # The zeros of l^T (sI - A)^-1 B with l_0 = 0 are the roots of
    # s^3 + s1 s^2 + s2 s + w^2 s1 (w^2 = g + k = 110): the third pole is
    # r3 = w^2 (r1 + r2) / (r1 r2 - w^2)
    design = nac.design_slack(_joint(), poles=poles, free=[1, 0, 0, 0])
    normal = scipy.linalg.null_space(design.C.T)[:, 0]
    assert abs(normal[0]) <= 1e-12 * np.abs(normal).max()
    r1, r2 = poles
    third = 110.0 * (r1 + r2) / (r1 * r2 - 110.0)
    found = np.sort_complex(design.slack_poles[0])
    np.testing.assert_allclose(found, np.sort_complex([r1, r2, third]),
                               rtol=1e-8)
    # without the constraint the link angle is in l: the steady error splits
    plain = nac.design_slack(_joint(), poles=[r1, r2, -30.0])
    assert abs(scipy.linalg.null_space(plain.C.T)[0, 0]) > 0.1
    # the motor angle free instead: no s^2 term, the poles sum to 0, so the
    # third is -(r1 + r2), never stable
    motor = nac.design_slack(_joint(), poles=poles, free=[0, 0, 1, 0])
    np.testing.assert_allclose(np.sum(motor.slack_poles[0]), 0.0, atol=1e-6)


@pytest.mark.parametrize('kwargs, match', [
    (dict(free=np.ones((4, 3))), r"free: expected an array of shape \(4, q\), "
                                 r"0 < q < 3"),
    (dict(free=np.ones((3, 1))), r"free: expected an array of shape \(4, q\)"),
    (dict(free=np.ones((4, 2))), r"free: expected independent directions"),
    (dict(free=[1, 0, 0, 0], poles=[-1.0, -2.0, -3.0]),
     "poles: expected 2 finite slack poles"),
])
def test_free_bad_input(kwargs, match):
    with pytest.raises((ct.ControlArgument, ct.ControlDimension), match=match):
        nac.design_slack(_joint(), **kwargs)


def test_free_directions_no_slack_can_keep_are_named():
    # x0 settles alone; keeping x1 (the integrator of the chain) free pins
    # the slack poles at -1 and 0 whatever F: a pole at -2 cannot be placed
    model = ct.nlsys(lambda t, x, u, p: [-x[0], x[2], u[0]], None,
                     states=3, inputs=1)
    with pytest.raises(ct.ControlArgument, match="free: at x0 = .* no slack "
                       "matrix both keeps these directions and places the "
                       "slack poles"):
        nac.design_slack(model, poles=[-2.0], free=[0, 1, 0])


def test_free_needs_one_control():
    model = ct.nlsys(lambda t, x, u, p: [x[1], x[2], u[0], u[1]], None,
                     states=4, inputs=2)
    with pytest.raises(ct.ControlArgument, match="free: supported for one "
                       "control, the model has 2"):
        nac.design_slack(model, free=[1, 0, 0, 0], poles=[-1.0])


@pytest.mark.parametrize('kwargs, match', [
    (dict(poles=[-1.0, -2.0]), "poles: expected 1 finite slack poles"),
    (dict(poles=[0.5]), "poles: expected negative real parts"),
    (dict(x0=[0.0, 0.0, 0.0]), "x0: expected a scalar or a vector of length 2"),
    (dict(u0=[np.nan]), "u0"),
    (dict(region=[-1.0, 1.0, 2.0]), r"region: expected \(lower, upper\)"),
    (dict(region=([1.0, 1.0], [0.0, 0.0])), "region: expected lower <= upper"),
    (dict(params=[1]), "params: expected a dict"),
])
def test_design_bad_input(kwargs, match):
    with pytest.raises((ct.ControlArgument, ct.ControlDimension), match=match):
        nac.design_slack(vdp.create_nominal_model(), **kwargs)


def test_design_refuses_a_square_model_and_other_objects():
    square = ct.nlsys(lambda t, x, u, p: -x + u, None, states=1, inputs=1)
    with pytest.raises(ct.ControlArgument, match="only needed with fewer"):
        nac.design_slack(square)
    with pytest.raises(ct.ControlArgument, match="model: expected the known"):
        nac.design_slack(np.eye(2))
    with pytest.raises(ct.ControlDimension, match=r"C: expected shape \(2, 1\)"):
        nac.score_slack(vdp.create_nominal_model(), [[1.0, 2.0]])


def _vdp_response(slack):
    model = vdp.create_nominal_model()
    ex = vdp.paper_example(
        split=nac.split_model(model, slack=slack, g0=vdp.control_map))
    return ct.input_output_response(nac.fuse(ex.adaptive.sys), ex.timepts,
                                    0, ex.adaptive.X0), ex.loop


def test_following_report_passes_the_designed_slack():
    design = nac.design_slack(vdp.create_nominal_model(), g0=vdp.control_map)
    resp, loop = _vdp_response(design.C)
    with warnings.catch_warnings():
        warnings.simplefilter('error', nac.FollowingWarning)
        report = nac.following_report(resp, loop)
    assert report.ok and not report.problems
    assert str(report).endswith("every state follows the nominal model")
    np.testing.assert_allclose(report.slack_poles, [-1.0], atol=1e-3)


def test_following_report_flags_a_slow_slack_and_names_the_cause():
    resp, loop = _vdp_response([[-10.0], [0.5]])     # slack pole -0.05
    with pytest.warns(nac.FollowingWarning, match=r"x\[0\] does not follow"):
        report = nac.following_report(resp, loop)
    assert list(report.followed) == [False, True]
    assert 'outside range(g0)' in report.problems[0]
    assert 'time constant 20, in the model' in report.problems[0]
    assert str(report).endswith("1 of the 2 states asked to follow do not "
                                "follow the nominal model")
    # a state not asked to follow is reported, not judged
    with warnings.catch_warnings():
        warnings.simplefilter('error', nac.FollowingWarning)
        relaxed = nac.following_report(resp, loop, follow=[1])
    assert relaxed.ok and 'x[0] is not asked to follow' in relaxed.notes[0]
    assert relaxed.notes[0].endswith('beyond the tolerance (not judged)')
    assert str(relaxed).endswith("each of the 1 states asked to follow does")


def test_the_table_tags_every_state_not_asked_to_follow():
    # x[0] follows all the same: its row had carried no tag while its note
    # said it was not asked to follow
    resp, loop = _vdp_response(vdp.SLACK)
    report = nac.following_report(resp, loop, follow=[1])
    rows = str(report).splitlines()[1:3]
    assert report.followed[0] and 'within the tolerance' in report.notes[0]
    assert rows[0].endswith('not asked to follow')
    assert not rows[1].endswith('follow')


def test_diagnostic_signals_add_up():
    resp, loop = _vdp_response(vdp.SLACK)
    np.testing.assert_array_equal(
        nac.following_error(resp),
        nac.signals(resp, 'x') - nac.signals(resp, 'xn'))
    effort = nac.slack_effort(resp, loop)
    us = nac.signal(resp, 'us[0]')
    np.testing.assert_allclose(effort, vdp.SLACK @ us[None, :], atol=1e-12)
    matched, unmatched = nac.uncertainty_split(resp, loop)
    np.testing.assert_allclose(matched + unmatched,
                               nac.signals(resp, 'dhat') + effort, atol=1e-12)
    assert np.all(matched[0] == 0)        # g0 = [0, g]: nothing matched in x1
    np.testing.assert_allclose(unmatched[1], 0.0, atol=1e-12)


def test_following_report_bad_input():
    resp, loop = _vdp_response(vdp.SLACK)
    with pytest.raises(ct.ControlArgument, match="window: expected a fraction"):
        nac.following_report(resp, loop, window=2.0)
    with pytest.raises(ct.ControlArgument, match="rtol: expected a positive"):
        nac.following_report(resp, loop, rtol=-1)
    with pytest.raises(ct.ControlArgument, match="loop: expected the"):
        nac.following_report(resp, resp)
    with pytest.raises(ct.ControlArgument, match="warn: expected True or"):
        nac.following_report(resp, loop, warn='no')


@pytest.mark.parametrize('case', ['vdp', 'pendulum', 'cart_pole'])
def test_designed_slack_follows_on_the_first_try(case):
    """Issue 15: design_slack's C as it comes; every state within 1 % of
    its range over the final 10 % of the run, no FollowingWarning."""
    from neuroadapt_ctrl.systems import cart_pole as cp
    if case == 'cart_pole':
        ex = cp.paper_example()             # its default C is design_slack's
    else:
        module, g0 = (vdp, vdp.control_map) if case == 'vdp' else \
            (dp, dp.G0)
        model = module.create_nominal_model()
        C = nac.design_slack(model, g0=g0).C
        ex = module.paper_example(
            split=nac.split_model(model, slack=C, g0=g0))
    resp = ct.input_output_response(nac.fuse(ex.adaptive.sys), ex.timepts,
                                    0, ex.adaptive.X0)
    with warnings.catch_warnings():
        warnings.simplefilter('error', nac.FollowingWarning)
        report = nac.following_report(resp, ex.loop)
    assert report.ok
    assert np.all(report.final_error <= 0.01 * report.scale)


def test_following_report_of_another_loop_or_a_diverged_run_is_named():
    resp, loop = _vdp_response(vdp.SLACK)
    pendulum = dp.paper_example(tfinal=0.2)
    other = ct.input_output_response(pendulum.loop.sys,
                                     np.linspace(0, 0.2, 21), 0,
                                     pendulum.adaptive.X0)
    with pytest.raises(ct.ControlDimension, match=r"resp: 4 signals x\[i\] "
                       r"where the loop has 2"):
        nac.following_report(other, loop)
    resp.y[0, resp.time.size // 2] = np.nan     # as a diverged run keeps it
    with pytest.raises(ct.ControlArgument, match=r"resp: x is not finite "
                       r"from t = .*ignore_errors"):
        nac.following_report(resp, loop)


def test_the_default_slack_poles_are_in_the_models_own_time_scale():
    # a buck converter (iL, vC; duty), in seconds and in milliseconds: the
    # default poles are the model's own rate (its LC resonance, about 4.6e3
    # rad/s), so the design is the same in either unit of time, and the
    # same slack matrix scores the same
    def model(per):
        def buck(t, x, u, p):
            return per * np.array([(24.0 * u[0] - x[1] - 0.05 * x[0]) / 100e-6,
                                   (x[0] - x[1] / 10.0) / 470e-6])
        return ct.nlsys(buck, None, states=2, inputs=1, outputs=2,
                        name='nominal_model')
    trim = dict(x0=[1.2, 12.0], u0=[0.5025])
    seconds = nac.design_slack(model(1.0), **trim)
    millis = nac.design_slack(model(1e-3), **trim)
    assert abs(seconds.slack_poles[0][0]) == pytest.approx(4613, rel=0.01)
    np.testing.assert_allclose(millis.slack_poles[0], 1e-3 *
                               seconds.slack_poles[0], rtol=1e-6)
    direction = [(d.C / np.linalg.norm(d.C)).ravel() for d in (seconds, millis)]
    np.testing.assert_allclose(direction[0], direction[1], atol=1e-9)
    assert seconds.ok and millis.ok
    # a slack pole at -1 rad/s is slow for this model (it was the default)
    slow = nac.design_slack(model(1.0), poles=[-1.0], **trim)
    assert not slow.ok and "is slow (time constant 1, against the model's " \
        "own 0.00021" in slow.problems[0]


def test_the_default_slack_poles_outrun_the_unactuated_directions():
    # python-control's PVTOL at hover (m, J, r, g, c = 4, 0.0475, 0.25, 9.8,
    # 0.05): A's only nonzero eigenvalue is its drag, c/m = 0.0125 1/s, but
    # the direction no thrust reaches, sway rate against roll rate, tips
    # over under gravity at 0.69 1/s.  Poles at A's own rate could not be
    # placed there; the default is the faster of the two rates
    m, J, r, g, c = 4.0, 0.0475, 0.25, 9.8, 0.05

    def pvtol(t, x, u, p):
        return np.array([x[3], x[4], x[5],
                         (u[0] * np.cos(x[2]) - u[1] * np.sin(x[2])
                          - c * x[3]) / m,
                         (u[0] * np.sin(x[2]) + u[1] * np.cos(x[2]) - m * g
                          - c * x[4]) / m,
                         r * u[0] / J])
    model = ct.nlsys(pvtol, None, states=6, inputs=2, outputs=6,
                     name='nominal_model')
    design = nac.design_slack(model, x0=np.zeros(6), u0=[0.0, m * g])
    A = model.linearize(np.zeros(6), [0.0, m * g]).A
    B = model.linearize(np.zeros(6), [0.0, m * g]).B
    N = scipy.linalg.null_space(B.T)
    tipping = np.abs(np.linalg.eigvals(N.T @ A @ N)).max()
    assert tipping == pytest.approx(0.688, abs=1e-3)
    assert np.abs(np.linalg.eigvals(A)).max() == pytest.approx(c / m)
    poles = np.sort(design.slack_poles[0].real)[::-1]
    np.testing.assert_allclose(poles, -tipping * np.array(
        [1.0, 1.25, 1.5, 1.75]), rtol=1e-6)
    assert design.ok


def test_a_state_that_serves_a_followed_one_is_named_with_the_row_it_serves():
    # a mass on a force actuator (m, m/s, N); the plant heavier and with
    # twice the damping, which enters the velocity row, outside range(g0).
    # Following every state (an LQR, no integrator), the loop holds the
    # force off the model by what makes the velocity follow: the plant
    # cannot have both on the model, so the report names the force as
    # serving the velocity, a note, and passes the run
    def cart(m, c, tau):
        def f(t, x, u, p):
            return np.array([x[1], (x[2] - c * x[1]) / m, (u[0] - x[2]) / tau])
        return f
    names = lambda s: [f"{s}[{i}]" for i in range(3)]     # noqa: E731
    plant = ct.nlsys(cart(3.0, 8.0, 0.05), None, states=names('x'),
                     inputs=['u[0]'], outputs=names('x'), name='plant')
    model = ct.nlsys(cart(2.0, 4.0, 0.05), None, states=names('xn'),
                     inputs=['un[0]'], outputs=names('xn'),
                     name='nominal_model')
    gain, _, _ = ct.lqr(model.linearize([0, 0, 0], [0]),
                        np.diag([1e2, 1.0, 1e-2]), 1e-2)
    ctrl, _ = ct.create_statefbk_iosystem(model, gain)
    T = np.linspace(0, 10, 2001)
    a, w = 0.1, 2.0
    r, rd = a * np.sin(w * T), a * w * np.cos(w * T)
    rdd, rddd = -w ** 2 * r, -w ** 2 * rd
    force = 2.0 * rdd + 4.0 * rd
    U = [r, rd, force, force + 0.05 * (2.0 * rddd + 4.0 * rdd)]
    loop = nac.augment(plant, model, ctrl, [0, 0, 0], T, U)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', nac.CompiledPathWarning)
        resp = nac.simulate(loop.sys, T, U, loop.initial_state([0, 0, 0]),
                            step=loop.design.step)
        case = loop.nominal_case([0, 0, 0])
        alone = nac.simulate(case.sys, T, U, case.X0, step=loop.design.step)
    with warnings.catch_warnings():
        warnings.simplefilter('error', nac.FollowingWarning)
        report = nac.following_report(resp, loop)
    assert list(report.followed) == [True, True, False]
    assert report.serving == (2,) and report.ok and not report.problems
    (text,) = [note for note in report.notes if note.startswith("x[2]")]
    assert "x[2] drives x[1]'s rate (df/dx = 0.5)" in text
    assert "settled" in text and "no remedy" not in text
    assert "serves another" in str(report)
    assert str(report).endswith("x[2] serves them")
    # asked to follow in the report, the force is judged as any other
    # state where nothing it drives is followed
    lone = nac.following_report(resp, loop, warn=False, follow=[2])
    assert not lone.ok and lone.serving == ()
    late = T > 7
    xn = nac.signals(resp, 'xn')
    ours, theirs = (np.abs(nac.signals(run, 'x') - xn)[:2, late].max(axis=1)
                    for run in (resp, alone))
    assert np.all(ours < theirs / 10)


def integral_action_on_x0(model, plant, x0):
    """`augment`'s loop of two states ``u -> x[0] -> x[1]`` under an LQR
    that integrates ``x[0]`` (held at 0.5, ``x[1]`` at its start), and its
    run over 20 s."""
    names = lambda s: [f"{s}[{i}]" for i in range(2)]     # noqa: E731
    model = ct.nlsys(model, None, states=names('xn'), inputs=['un[0]'],
                     outputs=names('xn'), name='nominal_model')
    plant = ct.nlsys(plant, None, states=names('x'), inputs=['u[0]'],
                     outputs=names('x'), name='plant')
    C = np.array([[1.0, 0.0]])
    gain, _, _ = ct.lqr(model.linearize(x0, [0.5]), np.eye(3), 1.0,
                        integral_action=C)
    ctrl, _ = ct.create_statefbk_iosystem(model, gain, integral_action=C)
    T = np.linspace(0, 20, 2001)
    U = [np.full(T.size, 0.5), np.full(T.size, x0[1]), np.full(T.size, 0.5)]
    loop = nac.augment(plant, model, ctrl, x0, T, U)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', nac.CompiledPathWarning)
        return loop, nac.simulate(loop.sys, T, U, loop.initial_state(x0),
                                  step=loop.design.step)


def test_a_state_not_followed_that_leaves_the_region_far_behind_is_named():
    # x[1]' = x[1] - x[1]^3 + b + x[0] / 2 has two wells; the plant's bias
    # (-1.5 against the model's 0.3) leaves it only the lower one.  The
    # followed x[0] follows exactly, while x[1], left to the plant, ends at
    # -1.38 against the model's 1.21: a silent wrong answer, now a problem
    def bistable(bias):
        def f(t, x, u, p):
            return np.array([u[0] - x[0], x[1] - x[1] ** 3 + bias + x[0] / 2])
        return f
    x0 = np.array([0.5, max(np.roots([-1.0, 0.0, 1.0, 0.55]).real)])
    loop, resp = integral_action_on_x0(bistable(0.3), bistable(-1.5), x0)
    assert nac.signals(resp, 'x')[1, -1] < -1.0
    with pytest.warns(nac.FollowingWarning, match=r"x\[1\], not asked to "
                      r"follow, leaves the operating region far behind"):
        report = nac.following_report(resp, loop)
    assert report.ok            # x[0], the one asked to follow, does
    (text,) = report.problems
    assert "reaches -1.38" in text and "(1.207 +- 0.0121" in text
    # a state the plant needs near the region is no such problem: the
    # force of the mass above, 0.9 N off, is named only as serving


def test_a_state_not_followed_that_strays_where_the_model_is_linear_is_noted():
    # the same loop on a linear x[1]' = b + x[0] / 2 - x[1]: the plant's
    # bias (-1.5 against the model's 0.3) takes x[1] as far from the region
    # as the two wells above, but the model is the same all the way there
    # (a ship's rudder held over against a current), so the design holds:
    # a note, not a problem, and no warning
    def lag(bias):
        def f(t, x, u, p):
            return np.array([u[0] - x[0], bias + x[0] / 2 - x[1]])
        return f
    loop, resp = integral_action_on_x0(lag(0.3), lag(-1.5), [0.5, 0.55])
    with warnings.catch_warnings():
        warnings.simplefilter('error', nac.FollowingWarning)
        report = nac.following_report(resp, loop)
    assert nac.signals(resp, 'x')[1, -1] == pytest.approx(-1.25, abs=0.01)
    assert report.ok and not report.problems
    (text,) = [note for note in report.notes if note.startswith("x[1]")]
    assert "reaches -1.25" in text and "so the design holds there" in text


def ship(K, T, cubic, current):
    """A ship's heading (rad), yaw rate (rad/s) and rudder (rad) under a
    rudder servo of 2.5 s: Norrbin's ``T r' + r + n3 r^3 = K delta``, and
    a current's yaw acceleration on the yaw rate."""
    def f(t, x, u, p):
        return np.array([x[1], (K * x[2] - x[1] - cubic * x[1] ** 3) / T
                         + current, (u[0] - x[2]) / 2.5])
    return f


def turbine(inertia, density, cp):
    """A 5 MW wind turbine above rated wind (16 m/s): rotor speed (rad/s)
    and blade pitch (rad) under a pitch servo of 0.15 s; the generator
    takes 5 MW, the rotor of 63 m gives ``cp`` times the usual analytic
    power coefficient."""
    def f(t, x, u, p):
        speed, pitch = x
        degrees = np.degrees(pitch)
        ratio = speed * 63.0 / 16.0
        inverse = 1 / (ratio + 0.08 * degrees) - 0.035 / (degrees ** 3 + 1)
        power = 0.5176 * (116 * inverse - 0.4 * degrees - 5) * np.exp(
            -21 * inverse) + 0.0068 * ratio
        aero = 0.5 * density * np.pi * 63.0 ** 2 * 16.0 ** 3 * cp * power
        return np.array([(aero - 5e6) / speed / inertia,
                         (u[0] - pitch) / 0.15])
    return f


def held_when_asked_alone(model, plant, Q, R, x0, T, U, at, late, follow):
    """The report of `augment`'s loop with its defaults, the largest late
    error of each state, and the same of the loop with ``follow`` given."""
    n = len(x0)
    names = lambda s: [f"{s}[{i}]" for i in range(n)]     # noqa: E731
    model = ct.nlsys(model, None, states=names('xn'), inputs=['un[0]'],
                     outputs=names('xn'), name='nominal_model')
    plant = ct.nlsys(plant, None, states=names('x'), inputs=['u[0]'],
                     outputs=names('x'), name='plant')
    gain, _, _ = ct.lqr(model.linearize(*at), Q, R)
    ctrl, _ = ct.create_statefbk_iosystem(model, gain)

    def run(**keywords):
        loop = nac.augment(plant, model, ctrl, x0, T, U, **keywords)
        with warnings.catch_warnings():
            warnings.simplefilter('ignore', nac.CompiledPathWarning)
            resp = nac.simulate(loop.sys, T, U, loop.initial_state(x0),
                                step=loop.design.step)
        error = np.abs(nac.signals(resp, 'x') - nac.signals(resp, 'xn'))
        return nac.following_report(resp, loop, warn=False), \
            error[:, T > late].max(axis=1)
    return run(), run(follow=follow)


@pytest.mark.slow
def test_a_state_pulled_off_by_one_that_serves_is_held_when_asked_alone():
    # a cargo ship (K = 0.185 1/s, T = 107.3 s) on a plain LQR, following
    # every state: the plant (K 30 % lower, T 20 % higher, Norrbin's cubic
    # term, a current) needs its rudder 0.5 rad off the model, which serves
    # the yaw rate; the heading, pulled off with it, rests 4e-3 rad off.
    # As the report says, asked alone it follows (a following integral)
    T = np.linspace(0, 800, 8001)
    U = [np.where(T < 50, 0.0, np.deg2rad(20)), 0 * T, 0 * T, 0 * T]
    (report, error), (alone, held) = held_when_asked_alone(
        ship(0.185, 107.3, 0.0, 0.0), ship(0.7 * 0.185, 1.2 * 107.3, 30.0,
                                           5e-4),
        np.diag([1.0, 100.0, 0.0]), 1.0, [0, 0, 0], T, U,
        ([0, 0, 0], [0]), 400, [0])
    assert report.serving == (2,)
    (text,) = report.problems
    assert text.startswith("x[0] does not follow") and "it rests there" in text
    assert "augment(..., follow=[0]) asks only x[0] to follow" in text
    assert error[0] > 1e-3
    # as it says
    assert alone.ok and not alone.problems
    assert held[0] < error[0] / 100


@pytest.mark.slow
def test_a_state_pulled_off_by_an_actuator_held_off_is_held_when_asked_alone():
    # a 5 MW turbine from 5 % overspeed under an LQR on its model; the
    # plant is 20 % heavier, its blades give 90 % and the air is thinner:
    # following both states, the pitch settles off the model (along
    # range(g0)) and pulls the speed 1.7e-3 rad/s off with it.  As the
    # report says, the speed asked alone follows
    trim = 0.28813      # the model's pitch at 1.267 rad/s
    T = np.linspace(0, 30, 3001)
    U = [np.full(T.size, 1.267), np.full(T.size, trim), np.full(T.size, trim)]
    (report, error), (alone, held) = held_when_asked_alone(
        turbine(4e7, 1.225, 1.0), turbine(1.2 * 4e7, 1.15, 0.9),
        np.diag([1 / 0.05 ** 2, 1 / 0.1 ** 2]), 1 / 0.1 ** 2,
        [1.05 * 1.267, trim], T, U, ([1.267, trim], [trim]), 20, [0])
    assert report.serving == ()
    first, second = report.problems
    assert first.startswith("x[0] does not follow") and \
        "augment(..., follow=[0]) asks only x[0] to follow" in first
    assert second.startswith("x[1] does not follow") and \
        "along range(g0)" in second
    assert alone.ok and not alone.problems
    assert held[0] < error[0] / 100


def boost(load, resistance):
    """An averaged boost converter (Vin 12 V, L 220 uH, C 470 uF): its
    inductor current (A) and output voltage (V) under the duty (in [0, 1]),
    a load of `load` ohm, an inductor of `resistance` ohm."""
    def f(t, x, u, p):
        current, voltage = x
        return np.array([(12.0 - resistance * current
                          - (1 - u[0]) * voltage) / 220e-6,
                         ((1 - u[0]) * current - voltage / load) / 470e-6])
    return f


def boost_loop(R):
    """A boost converter regulated to 24 V by an LQR (``Q = I``, `R`) on its
    model; the plant's load is heavier (6 against 10 ohm) and its inductor
    has 0.1 ohm: the model, the plant, the LQR, x0 and the time points."""
    names = lambda s: [f"{s}[0]", f"{s}[1]"]     # noqa: E731
    model = ct.nlsys(boost(10.0, 0.0), None, states=names('xn'),
                     inputs=['un[0]'], outputs=names('xn'),
                     name='nominal_model')
    plant = ct.nlsys(boost(6.0, 0.1), None, states=names('x'),
                     inputs=['u[0]'], outputs=names('x'), name='plant')
    lqr = nac.create_lqr_controller(model, Q=np.eye(2), R=R,
                                    xeq=[4.8, 24.0], ueq=[0.5])
    return model, plant, lqr, [3.0, 20.0], np.linspace(0, 0.05, 5001)


@pytest.mark.slow
def test_a_nominal_loop_far_beyond_its_limits_is_named_and_a_calmer_one_runs():
    # R = 1 asks the converter for a duty of 4.9: the warning says the
    # hedged loop can diverge, and it does; R = 1000 keeps the duty within
    # [0, 1] on the model: no warning, and the loop runs to the end
    model, plant, lqr, x0, T = boost_loop(1.0)
    limits = dict(input_limits=([0.0], [1.0]))
    with pytest.warns(UserWarning, match=r"from 0.35\d+ to 4.9\d+, beyond the"
                      r" limits .*a calmer design, as an LQR with a larger "
                      r"R\) avoids it"):
        loop = nac.augment(plant, model, lqr, x0, T, **limits)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', nac.CompiledPathWarning)
        with pytest.raises(nac.ControlSolveError, match="diverged"):
            nac.simulate(loop.sys, T, 0, loop.initial_state(x0))
        model, plant, lqr, x0, T = boost_loop(1000.0)
        warnings.simplefilter('error', UserWarning)
        warnings.simplefilter('ignore', nac.CompiledPathWarning)
        loop = nac.augment(plant, model, lqr, x0, T, **limits)
        resp = nac.simulate(loop.sys, T, 0, loop.initial_state(x0))
    assert resp.time[-1] == T[-1]
    assert np.all(np.isfinite(nac.signals(resp, 'x')))


def test_a_nominal_loop_a_little_beyond_its_limits_is_named_without_advice():
    # two cascaded tanks, the lower level held at 0.2 m by an integral-action
    # LQR whose pump asks 1.6 times its top on the model: named, but no
    # calmer design is advised (the loop follows; a calmer one, slower,
    # followed worse than the LQR alone)
    def tanks(t, x, u, p):
        out = 5e-5 * np.sqrt(2 * 9.81 * np.maximum(x, 0.0))
        return np.array([u[0] - out[0], out[0] - out[1]]) / 0.0154
    model = ct.nlsys(tanks, None, states=['xn[0]', 'xn[1]'],
                     inputs=['un[0]'], outputs=['xn[0]', 'xn[1]'],
                     name='nominal_model')
    trim = 5e-5 * np.sqrt(2 * 9.81 * 0.2)
    linear = model.linearize([0.2, 0.2], [trim])
    augmented = ct.ss(np.block([[linear.A, np.zeros((2, 1))],
                                [np.array([[0.0, 1.0, 0.0]])]]),
                      np.vstack([linear.B, [[0.0]]]), np.eye(3), 0)
    gain, _, _ = ct.lqr(augmented, np.diag([100.0, 100.0, 0.04]), 1e8)
    ctrl, _ = ct.create_statefbk_iosystem(model, gain,
                                          integral_action=np.array([[0, 1]]))
    T = np.linspace(0, 1500, 3001)
    with pytest.warns(UserWarning, match="beyond the limits") as caught:
        nac.augment(model.copy(name='plant'), model, ctrl, [0.1, 0.1], T,
                    [0.2, 0.2, trim], input_limits=([0.0], [2e-4]))
    (text,) = [str(w.message) for w in caught
               if "beyond the limits" in str(w.message)]
    assert "to 0.0003" in text and "a calmer design" not in text


@pytest.mark.slow
def test_more_states_resting_off_the_model_than_controls_one_is_held_when_asked():
    # the converter with the calmer LQR.  Following both states with one
    # duty, the current is held near the model's and the voltage rests 7 V
    # off, worse than under the LQR alone.  As the report says, the voltage
    # asked alone follows (a following integral, the slack placed so that
    # it settles fast), better than the LQR alone over the whole run
    model, plant, lqr, x0, T = boost_loop(1000.0)

    def run(**keywords):
        loop = nac.augment(plant, model, lqr, x0, T,
                           input_limits=([0.0], [1.0]), **keywords)
        case = loop.nominal_case(x0)
        with warnings.catch_warnings():
            warnings.simplefilter('ignore', nac.CompiledPathWarning)
            resp = nac.simulate(loop.sys, T, 0, loop.initial_state(x0))
            alone = nac.simulate(case.sys, T, 0, case.X0,
                                 step=loop.design.step)
        return loop, nac.following_report(resp, loop, baseline=alone,
                                          warn=False)
    _, report = run()
    assert not report.ok and 1 in report.worse
    advice = "augment(..., follow=[1]) asks only x[1]"
    assert all(advice in text for text in report.problems
               if "does not follow" in text)
    assert report.versus[0, 1] > 2 * report.versus[1, 1]    # 7.25 V vs 3.08
    assert any(text.startswith("x[1] follows worse") and
               text.endswith("its problem above says what to do")
               for text in report.problems)
    # as it says
    loop, held = run(follow=[1])
    assert held.ok and not held.worse
    assert held.versus_final[0, 1] < 1e-6 * 24                 # 4.8e-11 V
    assert held.versus[0, 1] < 0.75 * held.versus[1, 1]       # 1.77 V vs 3.08
    assert any(line.startswith("slack: 1 slack pole(s) placed")
               for line in loop.design.lines)


def flexible_joint(k):
    """Spong's single link on a flexible joint (I = J = 1 kg m^2, MgL = 10
    N m, stiffness `k` N m/rad): link angle and rate, motor angle and rate
    (rad, rad/s) under the motor torque (N m)."""
    def f(t, x, u, p):
        spring = k * (x[0] - x[2])
        return np.array([x[1], -10.0 * np.sin(x[0]) - spring, x[3],
                         spring + u[0]])
    return f


@pytest.mark.slow
def test_a_state_left_to_the_plant_is_held_when_asked():
    # the joint 30 % softer than its model's, the link commanded to 0.5
    # rad under an LQR: augment leaves the link, behind the motor's chain,
    # to the plant, and it rests 0.02 rad off.  As the note says, asked
    # alone it follows
    torque = 10.0 * np.sin(0.5)
    T = np.linspace(0, 15, 1501)
    step = np.where(T < 1, 0.0, 1.0)
    U = [0.5 * step, 0 * T, (0.5 + torque / 100.0) * step, 0 * T,
         torque * step]
    (report, error), (alone, held) = held_when_asked_alone(
        flexible_joint(100.0), flexible_joint(70.0),
        np.diag([400.0, 4.0, 400.0, 4.0]), 0.01, [0, 0, 0, 0], T, U,
        ([0, 0, 0, 0], [0]), 10, [0])
    assert report.ok and 0 not in report.judged.nonzero()[0]
    (note,) = [text for text in report.notes if text.startswith("x[0]")]
    assert "augment(..., follow=[0]) holds it on the model at rest" in note
    assert error[0] > 5e-3
    # as it says
    assert alone.ok and not alone.problems
    assert held[0] < error[0] / 1000


def crane(load, rope, friction):
    """A lab crane: a trolley of 1 kg on a rail (m, m/s) pulled by a force
    (N), its load (kg) swinging on a rope (m) by an angle (rad, rad/s)."""
    def f(t, x, u, p):
        s, c = np.sin(x[2]), np.cos(x[2])
        push = u[0] - friction * x[1] + load * rope * x[3] ** 2 * s
        mass = 1.0 + load * s ** 2
        return np.array([x[1], (push + load * 9.81 * s * c) / mass, x[3],
                         (-(1.0 + load) * 9.81 * s - c * push)
                         / (rope * mass)])
    return f


@pytest.mark.slow
def test_a_loop_that_follows_worse_than_the_baseline_over_the_run_is_named():
    # the crane under a hot LQR, its load 60 % heavier and its rope 20 %
    # longer: the final window follows, the transient swings the load 0.31
    # rad off the nominal run against 0.09 under the LQR alone.  Without a
    # baseline the report passes it; with one, every state is named
    names = lambda s: [f"{s}[{i}]" for i in range(4)]     # noqa: E731
    model = ct.nlsys(crane(0.5, 0.5, 2.0), None, states=names('xn'),
                     inputs=['un[0]'], outputs=names('xn'),
                     name='nominal_model')
    plant = ct.nlsys(crane(0.8, 0.6, 4.0), None, states=names('x'),
                     inputs=['u[0]'], outputs=names('x'), name='plant')
    gain, _, _ = ct.lqr(model.linearize([0] * 4, [0]),
                        np.diag([100.0, 1.0, 100.0, 1.0]), 0.01)
    ctrl, _ = ct.create_statefbk_iosystem(model, gain)
    T = np.linspace(0, 10, 1001)
    U = [np.ones(T.size)] + [0 * T] * 4
    loop = nac.augment(plant, model, ctrl, [0] * 4, T, U)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', nac.CompiledPathWarning)
        resp = nac.simulate(loop.sys, T, U, loop.initial_state([0] * 4),
                            step=loop.design.step)
        case = loop.nominal_case([0] * 4)
        alone = nac.simulate(case.sys, T, U, case.X0, step=loop.design.step)
        assert nac.following_report(resp, loop, warn=False).ok
        with pytest.warns(nac.FollowingWarning, match=r"x\[0\], x\[1\], "
                          r"x\[2\], x\[3\] follow worse than under the "
                          r"nominal controller alone \(the baseline\)"):
            report = nac.following_report(resp, loop, baseline=alone)
    assert not report.ok and report.worse == (0, 1, 2, 3)
    ours, theirs = report.versus
    np.testing.assert_allclose(ours[2], 0.31, atol=0.01)
    np.testing.assert_allclose(theirs[2], 0.091, atol=0.005)
    assert all("over the whole run" in text and "read as following without "
               "the baseline" in text for text in report.problems)
    with pytest.raises(ct.ControlArgument, match=r"baseline: expected a run "
                       r"of the nominal controller alone"):
        nac.following_report(resp, loop, baseline=nac.simulate(
            case.sys, T[:501], np.array(U)[:, :501], case.X0,
            step=loop.design.step))


def test_an_error_that_still_decays_slowly_is_not_read_as_settled():
    # a car's speed (m/s) under a slow integral LQR (poles near -0.07 1/s),
    # a hill at 30 s: over a run of 60 s the speed is still recovering at
    # its end, which the report had read as "settled, the loop holds it
    # there".  Run four times as long, it settles and follows
    def car(drag, grade):
        def f(t, x, u, p):
            return np.array([2.0 * u[0] - drag * x[0] - grade * (t > 30)])
        return f
    model = ct.nlsys(car(0.02, 0.0), None, states=['xn[0]'],
                     inputs=['un[0]'], outputs=['xn[0]'],
                     name='nominal_model')
    plant = ct.nlsys(car(0.025, 1.0), None, states=['x[0]'], inputs=['u[0]'],
                     outputs=['x[0]'], name='plant')
    C = np.array([[1.0]])
    gain, _, _ = ct.lqr(model.linearize([25.0], [0.25]), np.diag([1.0, 0.1]),
                        3000.0, integral_action=C)
    ctrl, _ = ct.create_statefbk_iosystem(model, gain, integral_action=C)

    def report(span):
        T = np.linspace(0, span, 20 * span + 1)
        U = [np.where(T < 5, 20.0, 25.0), np.where(T < 5, 0.2, 0.25)]
        loop = nac.augment(plant, model, ctrl, [20.0], T, U)
        with warnings.catch_warnings():
            warnings.simplefilter('ignore', nac.CompiledPathWarning)
            resp = nac.simulate(loop.sys, T, U, loop.initial_state([20.0]),
                                step=loop.design.step)
        return nac.following_report(resp, loop, warn=False)
    short = report(60)
    (text,) = short.problems
    assert "it still decays, slowly" in text and "the run ends before it " \
        "settles" in text and "settled (" not in text
    assert report(240).ok


def test_score_slack_takes_g0_at_the_operating_input():
    # a hydro turbine's penstock: the head (q / G)^2 is undefined at a
    # closed gate, G = 0; the slack is scored at the gate where it works
    def penstock(t, x, u, p):
        head = (x[0] / u[0]) ** 2
        return np.array([(1.0 - head) / 1.5,
                         (1.1 * head * (x[0] - 0.05) - 0.7 - x[1]) / 8.0])
    model = ct.nlsys(penstock, None, states=2, inputs=1, name='model')
    x0, u0 = [0.6864, 0.0], [0.6864]
    with warnings.catch_warnings():
        warnings.simplefilter('error', RuntimeWarning)
        score = nac.score_slack(model, [[0.0], [1.0]], x0=x0, u0=u0)
    assert np.all(np.isfinite(score.slack_poles[0]))
