"""One call on a new plant: the rules, and that they hold across units."""

import math
import warnings

import numpy as np
import pytest
import scipy.optimize
import control as ct

import neuroadapt_ctrl as nac
from neuroadapt_ctrl.augmentation import _following_gains
from neuroadapt_ctrl.loop import command_inputs
from neuroadapt_ctrl.systems import van_der_pol as vdp

STEP = dict(step=0.01)


def heater(scale=1.0, time=1.0, clip=False):
    """A heater in kelvins (``scale`` K per unit, ``time`` s per unit): the
    plant loses heat faster than its model and radiates; the model is
    affine, the plant (with `clip`) takes no negative power."""
    Ta, tau, b = 293.0 / scale, 120.0 / time, 0.05 * time / scale

    def model(t, x, u, p):
        power = np.maximum(u, 0.0) if clip else u
        return -(x - Ta) / tau + b * power

    def actual(t, x, u, p):
        kelvin = x * scale
        return model(t, x, u, p) - (x - Ta) / (4 * tau) \
            - 2e-10 * (kelvin ** 4 - 293.0 ** 4) / scale * time

    plant = ct.nlsys(actual, None, states=['x[0]'], inputs=['u[0]'],
                     outputs=['x[0]'], name='plant')
    nominal = ct.nlsys(model, None, states=['xn[0]'], inputs=['un[0]'],
                       outputs=['xn[0]'], name='nominal_model')
    setpoint = np.array([350.0]) / scale
    ueq = (setpoint - Ta) / tau / b
    K, _, _ = ct.lqr(nominal.linearize(setpoint, ueq), [[scale ** 2]],
                     [[1e-2]])
    controller, _ = ct.create_statefbk_iosystem(nominal, K)
    T = np.linspace(0, 600.0 / time, 601)
    xd = np.where(T < 300.0 / time, 350.0, 370.0) / scale
    U = np.vstack([xd, (xd - Ta) / tau / b])
    return plant, nominal, controller, np.array([293.0]) / scale, T, U


def run(loop, x0, T, U, step):
    with warnings.catch_warnings():
        warnings.simplefilter('error', nac.FallbackWarning)
        return nac.simulate(loop.sys, T, U, loop.initial_state(x0), step=step)


def test_the_rules_on_van_der_pol():
    nominal = vdp.create_nominal_model()
    T = np.linspace(0, 15, 1501)
    loop = nac.augment(vdp.create_plant(), nominal,
                       vdp.create_nominal_controller(nominal), [1.0, 1.0], T)
    design = loop.design
    # x1' = x2 has no control path: no network there
    assert design.networks_on == (1,) and design.affine == (True,)
    assert loop.networks.bases[0] is None
    assert not loop.networks.depends_on_control      # a closed-form solve
    # the gains' relations: Ka = 4 K, critically damped learning
    assert design.Ka == pytest.approx(4 * design.K)
    basis = loop.networks.bases[1]
    phi = basis(design.region.x_centre)
    assert design.gamma == pytest.approx(design.Ka ** 2 / 4 / (phi @ phi))
    text = str(design)
    assert 'x[0]: no network' in text and 'slack: 1 slack pole' in text
    resp = run(loop, [1.0, 1.0], T, 0, 0.01)
    alone = loop.nominal_case([1.0, 1.0]).simulate(T)
    err = np.abs(nac.signals(resp, 'x') - nac.signals(resp, 'xn'))[:, -500:]
    base = np.abs(nac.signals(alone, 'x'))[:, -500:]     # xn -> 0 there
    # the LQR alone leaves x1 at 0.63: gone; x2, which the LQR alone
    # settles (to 1e-5), ends within 1e-4
    assert err[0].max() < 0.01 * base[0].max()
    assert err[1, -1] < 1e-4


def test_defaults_hold_across_units():
    # the same heater in kelvins and in millikelvins (and in minutes): the
    # design is the same in the region's units, the run the same but for
    # the units
    runs = []
    for scale, time in ((1.0, 1.0), (1e-3, 1.0), (1.0, 60.0)):
        plant, nominal, ctrl, x0, T, U = heater(scale, time)
        loop = nac.augment(plant, nominal, ctrl, x0, T, U)
        resp = run(loop, x0, T, U, 0.5 / time)
        runs.append((loop.design, scale, time,
                     nac.signal(resp, 'x[0]') * scale,
                     nac.signal(resp, 'xn[0]') * scale))
    (d0, _, _, x0, xn0), others = runs[0], runs[1:]
    # (the region comes from an adaptive run of the nominal loop, whose
    # steps are not exactly those of the rescaled run: equal to 1e-4)
    span = np.ptp(x0)
    for design, scale, time, x, xn in others:
        np.testing.assert_allclose(design.K / time, d0.K, rtol=1e-4)
        np.testing.assert_allclose(design.gamma / time ** 2, d0.gamma,
                                   rtol=1e-4)
        np.testing.assert_allclose(design.region.x_scale * scale,
                                   d0.region.x_scale, rtol=1e-4)
        np.testing.assert_allclose(x, x0, atol=1e-4 * span)
        np.testing.assert_allclose(xn, xn0, atol=1e-4 * span)


def test_the_heater_follows_better_than_its_controller_alone():
    plant, nominal, ctrl, x0, T, U = heater()
    loop = nac.augment(plant, nominal, ctrl, x0, T, U)
    resp = run(loop, x0, T, U, 0.5)
    late = T > 400
    err = np.abs(nac.signal(resp, 'x[0]') - nac.signal(resp, 'xn[0]'))[late]
    alone = ct.input_output_response(loop.nominal_case(x0).sys, T, U, x0)
    base = np.abs(nac.signal(alone, 'x[0]')
                  - nac.signal(resp, 'xn[0]'))[late]
    assert err.max() < 0.1 * base.max()


def test_a_plant_that_clips_at_zero_is_split_where_it_works():
    # max(u, 0) has no derivative at U = 0: the split at U = 0 is refused,
    # the one call splits at the operating input and runs
    plant, nominal, ctrl, x0, T, U = heater(clip=True)
    with pytest.raises(ct.ControlArgument, match=r"u0=\.\.\."):
        nac.split_model(nominal).check(0.0, x0, {})
    loop = nac.augment(plant, nominal, ctrl, x0, T, U)
    assert 'operating input U0 = [' in str(loop.design)
    resp = run(loop, x0, T, U, 0.5)
    assert np.all(np.isfinite(resp.states))


def test_a_model_not_affine_in_the_control_gets_control_factors():
    def model(t, x, u, p):
        return [x[1], -x[0] + 2 * np.tanh(u[0])]
    nominal = ct.nlsys(model, None, states=['xn[0]', 'xn[1]'],
                       inputs=['un[0]'], outputs=['xn[0]', 'xn[1]'],
                       name='nominal_model')
    plant = ct.nlsys(lambda t, x, u, p: np.add(model(t, x, u, p),
                                               [0, -0.3 * x[1]]), None,
                     states=['x[0]', 'x[1]'], inputs=['u[0]'],
                     outputs=['x[0]', 'x[1]'], name='plant')
    lqr = nac.create_lqr_controller(nominal, Q=np.eye(2), R=1.0)
    T = np.linspace(0, 10, 1001)
    loop = nac.augment(plant, nominal, lqr, [1.0, 0.0], T)
    assert loop.design.networks_on == (1,)
    assert loop.design.affine == (False,)
    assert loop.networks.bases[1].u_indices.tolist() == [0]
    assert 'not affine in U' in str(loop.design)


def test_follow_is_checked_and_reaches_the_report():
    nominal = vdp.create_nominal_model()
    T = np.linspace(0, 15, 1501)
    args = (vdp.create_plant(), nominal,
            vdp.create_nominal_controller(nominal), [1.0, 1.0], T)
    with pytest.raises(ct.ControlArgument, match=r"follow: expected distinct state "):
        nac.augment(*args, follow=[2])
    with pytest.raises(ct.ControlArgument, match=r"got \[1, 1\]"):
        nac.augment(*args, follow=[1, 1])
    # none, a float, a bool, text: not state indices
    for bad in ([], [0.5], [True], 'x[0]', [[0]]):
        with pytest.raises(ct.ControlArgument,
                           match=r"follow: expected distinct state indices"):
            nac.augment(*args, follow=bad)
    loop = nac.augment(*args, follow=[1])
    assert loop.design.follow == (1,)
    resp = run(loop, [1.0, 1.0], T, 0, 0.01)
    report = nac.following_report(resp, loop, warn=False)
    assert 'x[0] is not asked to follow' in report.notes[0]
    assert report.notes[0].endswith('within the tolerance all the same')


def cstr(k0):
    """Seborg, Edgar and Mellichamp's exothermic CSTR: C_A (mol/L), T (K),
    coolant temperature T_c (K), time in minutes."""
    q, V, CAf, Tf, EoR, dH, rho, Cp, UA = (100.0, 100.0, 1.0, 350.0, 8750.0,
                                           5e4, 1000.0, 0.239, 5e4)

    def f(t, x, u, p):
        r = k0 * np.exp(-EoR / x[1]) * x[0]
        return np.array([q / V * (CAf - x[0]) - r,
                         q / V * (Tf - x[1]) + dH / (rho * Cp) * r
                         + UA / (V * rho * Cp) * (u[0] - x[1])])
    return f


def cstr_case():
    """The CSTR with 20 % faster kinetics than its model, and an LQR
    designed at 350 K: plant, model, controller, xe, ue."""
    plant = ct.nlsys(cstr(1.2 * 7.2e10), None, states=['x[0]', 'x[1]'],
                     inputs=['u[0]'], outputs=['x[0]', 'x[1]'], name='plant')
    nominal = ct.nlsys(cstr(7.2e10), None, states=['xn[0]', 'xn[1]'],
                       inputs=['un[0]'], outputs=['xn[0]', 'xn[1]'],
                       name='nominal_model')
    xe, ue = [0.5, 350.0], [300.0]
    K, _, _ = ct.lqr(nominal.linearize(xe, ue), np.diag([100.0, 1.0]), 1.0)
    ctrl, _ = ct.create_statefbk_iosystem(nominal, K)
    return plant, nominal, ctrl, xe, ue


def test_a_stable_unactuated_direction_is_left_to_the_plant():
    # the coolant reaches T only; C_A settles by itself: C spans null(g0^T)
    # (here the unit direction of C_A, the state not followed), T follows
    # the model and C_A goes where the faster kinetics put it
    plant, nominal, ctrl, xe, ue = cstr_case()
    T = np.linspace(0, 20, 2001)                    # minutes
    U = [np.full(T.size, 0.5), np.full(T.size, 350.0), np.full(T.size, 300.0)]
    loop = nac.augment(plant, nominal, ctrl, xe, T, U, follow=[1])
    C = loop.split.slack(0.0, np.array(xe), {})
    g0 = loop.split.g0(0.0, np.array(xe), {})
    assert abs((g0.T @ C).item()) < 1e-9 * np.abs(g0).max()
    assert 'slack: C the unit directions of x[0]' in str(loop.design)
    resp = run(loop, xe, T, U, 0.01)
    alone = ct.input_output_response(loop.nominal_case(xe).sys, T, U, xe)
    late = T > 10
    err = abs(nac.signal(resp, 'x[1]') - nac.signal(resp, 'xn[1]'))[late]
    base = abs(nac.signal(alone, 'x[1]') - nac.signal(resp, 'xn[1]'))[late]
    assert err.max() < 0.01 * base.max()
    assert nac.following_report(resp, loop, warn=False).ok


def test_by_default_a_state_no_control_acts_on_is_not_asked_to_follow():
    # the coolant reaches T only and C_A settles by itself, so the slack
    # spans null(g0^T) and leaves C_A to the plant: by default only T is
    # asked to follow (asking C_A too reported a design that works as
    # failing), and C_A strays less than under the LQR alone
    plant, nominal, ctrl, xe, ue = cstr_case()
    T = np.linspace(0, 10, 1001)                    # minutes
    U = [np.full(T.size, 0.5), np.full(T.size, 350.0), np.full(T.size, 300.0)]
    x0 = [0.6, 345.0]
    loop = nac.augment(plant, nominal, ctrl, x0, T, U)
    design = str(loop.design)
    assert loop.design.follow == (1,)
    assert 'slack: C spans null(g0^T)' in design
    assert 'x[0], which no control acts on, is left to the plant' in design
    resp = run(loop, x0, T, U, loop.design.step)
    case = loop.nominal_case(x0)
    alone = nac.simulate(case.sys, T, U, case.X0, step=loop.design.step)
    report = nac.following_report(resp, loop, baseline=alone, warn=False)
    assert report.ok, report.problems
    assert not any('over the whole run it strays' in note
                   for note in report.notes), report.notes
    xn = nac.signals(resp, 'xn')
    err = abs(nac.signals(resp, 'x') - xn)
    base = abs(nac.signals(alone, 'x') - xn)
    assert (err.max(axis=1) < 0.2 * base.max(axis=1)).all()


def loaded_boost(load, resistance, power):
    """An averaged boost converter (Vin 12 V, L 220 uH, C 470 uF): inductor
    current (A) and output voltage (V) under the duty, a load of `load`
    ohm and a constant-power load of `power` W, an inductor of
    `resistance` ohm."""
    def f(t, x, u, p):
        current, voltage = x
        return np.array([(12.0 - resistance * current
                          - (1 - u[0]) * voltage) / 220e-6,
                         ((1 - u[0]) * current - voltage / load
                          - power / voltage) / 470e-6])
    return f


@pytest.mark.slow
def test_K_stays_below_half_a_followed_states_right_half_plane_zero():
    # a boost converter's voltage first falls when the duty rises (a zero
    # at 1.2e4 1/s); its LQR's current pole is at 1.44e4.  Followed alone,
    # at that K the duty ran away under the limits and the loop diverged;
    # at half the zero the voltage follows better than under the LQR alone
    # (the current must leave the model: the heavier plant draws 46 W
    # where the model draws 29).  Both states followed, no state's zero
    # caps K (the slack design places what the control holds)
    names = lambda s: [f"{s}[0]", f"{s}[1]"]     # noqa: E731
    model = ct.nlsys(loaded_boost(20.0, 0.05, 0.0), None, states=names('xn'),
                     inputs=['un[0]'], outputs=names('xn'),
                     name='nominal_model')
    plant = ct.nlsys(loaded_boost(14.0, 0.15, 5.0), None, states=names('x'),
                     inputs=['u[0]'], outputs=names('x'), name='plant')

    def rest(v):        # the model's equilibrium at v volts
        a = (12.0 + np.sqrt(144.0 - 4 * v ** 2 * 0.05 / 20.0)) / (2 * v)
        return [v / (20.0 * a), v], 1 - a
    xe, de = rest(24.0)
    x0, _ = rest(20.0)
    gain, _, _ = ct.lqr(model.linearize(xe, [de]), np.diag([1 / 9, 1 / 16]),
                        np.array([[1 / 0.16]]))
    ctrl, _ = ct.create_statefbk_iosystem(model, gain)
    T = np.linspace(0, 0.02, 2001)
    U = [np.full(T.size, v) for v in (*xe, de)]
    limits = dict(input_limits=([0.0], [0.9]))
    both = nac.augment(plant, model, ctrl, x0, T, U, **limits)
    assert "right-half-plane zero" not in str(both.design)
    loop = nac.augment(plant, model, ctrl, x0, T, U, follow=[1], **limits)
    region = loop.design.region
    A = model.linearize(region.x_centre, region.u_centre).A
    B = loop.split.g0(0.0, region.x_centre, {})
    zero = max(ct.ss(A, B, [[0.0, 1.0]], 0).zeros().real)
    assert zero > 1e4 and both.design.K > zero
    # the zero from python-control's linearisation, K from augment's own
    # (other steps): they agree to the differences' truncation
    assert loop.design.K == pytest.approx(zero / 2, rel=1e-3)
    assert "right-half-plane zero" in str(loop.design)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', nac.CompiledPathWarning)
        resp = run(loop, x0, T, U, loop.design.step)
        case = loop.nominal_case(x0)
        alone = nac.simulate(case.sys, T, U, case.X0, step=loop.design.step)
    xn = nac.signal(resp, 'xn[1]')
    err = abs(nac.signal(resp, 'x[1]') - xn)
    base = abs(nac.signal(alone, 'x[1]') - xn)
    assert err.max() < 0.5 * base.max()
    assert err[-200:].max() < 1e-3 * base[-200:].max()


def test_a_settled_error_is_not_called_slow_learning():
    # the CSTR with a slack matrix that couples T to C_A (design_slack's):
    # T settles off the model, and the report says it settled
    plant, nominal, ctrl, xe, ue = cstr_case()
    T = np.linspace(0, 20, 2001)
    U = [np.full(T.size, 0.5), np.full(T.size, 350.0), np.full(T.size, 300.0)]
    coupled = nac.design_slack(nominal, x0=xe, u0=ue).C
    with pytest.raises(ct.ControlArgument, match="split: augment splits"):
        nac.augment(plant, nominal, ctrl, xe, T, U,
                    split=nac.split_model(nominal, slack=coupled))
    loop = nac.augment(plant, nominal, ctrl, xe, T, U, slack=coupled)
    assert 'slack: as given' in str(loop.design)
    resp = run(loop, xe, T, U, 0.01)
    report = nac.following_report(resp, loop, warn=False)
    text = [p for p in report.problems if p.startswith('x[1]')]
    assert text and 'it has settled' in text[0]


def test_a_loop_too_fast_for_the_paper_step_runs_at_its_design_step():
    # the heater in hours: every rate is 3600 times larger, and so is Ka;
    # the paper's RK4 step of 0.01 (36 s) is unstable there, refused
    # before the run
    plant, nominal, ctrl, x0, T, U = heater(time=3600.0)
    loop = nac.augment(plant, nominal, ctrl, x0, T, U)
    assert "nac.simulate(loop.sys, ...) takes it" in str(loop.design)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        with pytest.raises(ct.ControlArgument, match=r"step: RK4 with a "
                           r"fixed step=0.01, .* past RK4's stability limit"):
            nac.simulate(loop.sys, T, U, loop.initial_state(x0), step=0.01)
    resp = run(loop, x0, T, U, loop.design.step)
    # no step given: the design's
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', nac.CompiledPathWarning)
        default = nac.simulate(loop.sys, T, U, loop.initial_state(x0))
    np.testing.assert_array_equal(default.states, resp.states)
    # the same run as in seconds, but for the unit of time
    plant_s, nominal_s, ctrl_s, x0_s, T_s, U_s = heater()
    seconds = run(nac.augment(plant_s, nominal_s, ctrl_s, x0_s, T_s, U_s),
                  x0_s, T_s, U_s, loop.design.step * 3600)
    np.testing.assert_allclose(nac.signal(resp, 'x[0]'),
                               nac.signal(seconds, 'x[0]'),
                               atol=1e-4 * np.ptp(nac.signal(seconds, 'x[0]')))


def quadruple_tank(outlets=(1.0, 1.0, 1.0, 1.0), split=(0.70, 0.60)):
    """Johansson's (2000) four tanks, levels in cm, pumps in V, time in s:
    the model, and a plant whose outlets are scaled by `outlets`; `split`
    the valves' (gamma1, gamma2), (0.70, 0.60) minimum phase, (0.43, 0.34)
    not.  Returns plant, model, an integral-action LQR on h1, h2, the plain
    LQR, and the operating point."""
    A, g, k = [28.0, 32.0, 28.0, 32.0], 981.0, [3.33, 3.35]
    a = [0.071, 0.057, 0.071, 0.057]

    def tanks(scale):
        def f(t, x, u, p):
            q = [scale[i] * a[i] * np.sqrt(2 * g * max(x[i], 0.0))
                 for i in range(4)]
            g1, g2 = split
            return np.array([(-q[0] + q[2] + g1 * k[0] * u[0]) / A[0],
                             (-q[1] + q[3] + g2 * k[1] * u[1]) / A[1],
                             (-q[2] + (1 - g2) * k[1] * u[1]) / A[2],
                             (-q[3] + (1 - g1) * k[0] * u[0]) / A[3]])
        return f

    def system(f, x, u, name):
        return ct.nlsys(f, None, states=[f'{x}[{i}]' for i in range(4)],
                        inputs=[f'{u}[0]', f'{u}[1]'],
                        outputs=[f'{x}[{i}]' for i in range(4)], name=name)

    plant = system(tanks(outlets), 'x', 'u', 'plant')
    model = system(tanks((1.0,) * 4), 'xn', 'un', 'nominal_model')
    # the equilibrium with h1 = 12.4, h2 = 12.7 cm
    z = scipy.optimize.fsolve(lambda z: model.updfcn(
        0, np.r_[12.4, 12.7, z[:2]], z[2:], {}), [1.8, 1.4, 3.0, 3.0])
    xe, ue = np.r_[12.4, 12.7, z[:2]], z[2:]
    lin = model.linearize(xe, ue)
    Ci = np.eye(4)[:2]
    Aa = np.block([[lin.A, np.zeros((4, 2))], [Ci, np.zeros((2, 2))]])
    Ba = np.vstack([lin.B, np.zeros((2, 2))])
    Kg, _, _ = ct.lqr(Aa, Ba, np.diag([1, 1, 1, 1, 0.01, 0.01]), np.eye(2))
    integral, _ = ct.create_statefbk_iosystem(model, Kg, integral_action=Ci)
    K, _, _ = ct.lqr(lin, np.eye(4), np.eye(2))
    plain, _ = ct.create_statefbk_iosystem(model, K)
    return plant, model, integral, plain, xe, ue


def held_at(xe, ue, T):
    return np.vstack([np.repeat(xe[:, None], T.size, 1),
                      np.repeat(ue[:, None], T.size, 1)])


def test_an_integral_controller_says_what_follows_and_shapes_the_slack():
    plant, model, integral, plain, xe, ue = quadruple_tank()
    T = np.linspace(0, 300, 301)
    x0 = [11.0, 11.0, 1.5, 1.2]
    loop = nac.augment(plant, model, integral, x0, T, held_at(xe, ue, T))
    design = loop.design
    assert design.follow == (0, 1)
    assert 'the states the nominal controller integrates' in str(design)
    # the slack takes the upper tanks' rows: h1, h2 follow, h3, h4 serve
    C = loop.split.slack(0.0, xe, {})
    np.testing.assert_array_equal(C, np.eye(4)[:, 2:])
    assert design.networks_on == (0, 1)
    # the upper tanks' own poles once h1, h2 are held (stable: minimum
    # phase), from the linearisation at the region's centre
    assert np.all(design.slack_poles.real < 0)
    # a controller with no integrator: every state follows, C from g0
    loop = nac.augment(plant, model, plain, x0, T, held_at(xe, ue, T))
    assert loop.design.follow == (0, 1, 2, 3)
    g0 = loop.split.g0(0.0, xe, {})
    assert np.abs(g0.T @ loop.split.slack(0.0, xe, {})).max() < 1e-9


def test_followed_states_with_unstable_zero_dynamics_keep_the_slack_rule():
    # Johansson's non-minimum-phase setting: holding h1, h2 on the model
    # makes the upper tanks run away, so follow does not shape the slack
    plant, model, integral, plain, xe, ue = quadruple_tank(
        split=(0.43, 0.34))
    T = np.linspace(0, 300, 301)
    loop = nac.augment(plant, model, integral, [11.0, 11.0, 1.5, 1.2], T,
                       held_at(xe, ue, T))
    assert loop.design.follow == (0, 1)
    assert 'slack: not the unit directions of the states not followed: ' \
        'with x[0], x[1] held on the model the other states would not ' \
        'settle' in str(loop.design)
    assert not np.array_equal(loop.split.slack(0.0, xe, {}),
                              np.eye(4)[:, 2:])


@pytest.mark.slow
def test_the_integral_baseline_keeps_its_zero_offset_on_the_plant():
    # the lower outlets 10 % smaller: the plant's upper tanks settle
    # elsewhere than the model's, off range(g0).  Following every state
    # (g0's null space as the slack) leaves h1, h2 off their commands; the
    # integral controller's own states followed hold them there
    plant, model, integral, plain, xe, ue = quadruple_tank(
        outlets=(0.9, 0.9, 1.0, 1.0))
    T = np.linspace(0, 2000, 2001)
    U, x0 = held_at(xe, ue, T), [11.0, 11.0, 1.5, 1.2]
    offset = {}
    for follow in (None, [0, 1, 2, 3]):
        loop = nac.augment(plant, model, integral, x0, T, U, follow=follow)
        resp = run(loop, x0, T, U, loop.design.step)
        x = nac.signals(resp, 'x')
        offset[follow is None] = np.abs(x[:2, -1] - xe[:2]).max()
        # settled: the last tenth of the run moved it by no more than 1 %
        late = np.abs(x[:2, -200:] - xe[:2, None]).max()
        assert late <= 1.01 * offset[follow is None] + 1e-9
    assert offset[False] > 0.05               # cm: a steady offset
    assert offset[True] < 1e-9                # cm: none (1e-10 of 12 cm)


def flexible_joint(stiffness=70.0):
    """A link behind a flexible joint (rad, rad/s, N m; round values): the
    model with a 100 N m/rad spring, the plant softer; an integral-action
    LQR on the link angle q1.  Returns plant, model, controller."""
    def joint(t, x, u, p):
        spring = p[3] * (x[0] - x[2])
        return np.array([x[1], (-p[2] * math.sin(x[0]) - spring) / p[0],
                         x[3], (spring + u[0]) / p[1]])

    def system(k, x, u, name):
        return nac.compilable_system(
            joint, params=dict(I=1.0, J=1.0, MgL=10.0, k=k),
            states=[f'{x}[{i}]' for i in range(4)], inputs=[f'{u}[0]'],
            outputs=[f'{x}[{i}]' for i in range(4)], name=name)

    plant = system(stiffness, 'x', 'u', 'plant')
    model = system(100.0, 'xn', 'un', 'nominal_model')
    Ci = np.array([[1.0, 0.0, 0.0, 0.0]])
    lin = model.linearize(np.zeros(4), [0.0])
    Q = np.diag([400.0, 4.0, 400.0, 4.0, 400.0])
    Kg, _, _ = ct.lqr(lin, Q, np.array([[0.01]]), integral_action=Ci)
    controller, _ = ct.create_statefbk_iosystem(model, Kg, integral_action=Ci)
    return plant, model, controller


def plain_joint():
    """The link behind a soft joint under a plain LQR (no integral action):
    plant, model, controller, held command U on T, x0."""
    plant, model, _ = flexible_joint()
    K, _, _ = ct.lqr(model.linearize(np.zeros(4), [0.0]),
                     np.diag([400.0, 4.0, 400.0, 4.0]), np.array([[0.01]]))
    controller, _ = ct.create_statefbk_iosystem(model, K)
    q1 = 0.5
    q2 = q1 + 10.0 * math.sin(q1) / 100.0       # the model's equilibrium
    T = np.arange(0.0, 20.0 + 1e-9, 0.01)
    U = held_at(np.array([q1, 0.0, q2, 0.0]),
                np.array([10.0 * math.sin(q1)]), T)
    return plant, model, controller, T, U, [0.2, 0.0, 0.2, 0.0]


def test_the_states_behind_the_chain_are_the_link():
    from neuroadapt_ctrl.augmentation import _behind_the_chain
    _, model, _, _, _, _ = plain_joint()
    A = np.asarray(model.linearize(np.zeros(4), [0.0]).A)
    B = np.eye(4)[:, [3]]
    reached = np.array([False, False, False, True])
    kinematic = [(1, 1.0), None, (3, 1.0), None]
    chain, behind = _behind_the_chain(A, B, reached, kinematic, (1, 3))
    assert chain == [2, 3]
    np.testing.assert_allclose(np.abs(behind.ravel()), [1, 0, 0, 0],
                               atol=1e-12)
    # a ball on a beam: its position is behind the chain but free (no force
    # at rest depends on it), so no slack leaves it and settles, and the
    # ball is not held by an integral either (the coupled design follows)
    from neuroadapt_ctrl.augmentation import _slack_keeping
    beam = ct.nlsys(lambda t, x, u, p: [x[1], -7.0 * x[2], x[3], u[0]],
                    None, states=4, inputs=1)
    A = np.asarray(beam.linearize(np.zeros(4), [0.0]).A)
    chain, behind = _behind_the_chain(A, B, reached, kinematic, (1, 3))
    np.testing.assert_allclose(np.abs(behind.ravel()), [1, 0, 0, 0],
                               atol=1e-12)
    assert _slack_keeping(beam, np.zeros(4), np.zeros(1), {},
                          -np.array([1.0, 1.25, 1.5]), behind, 0.1,
                          np.ones(4)) == (None, False)


@pytest.mark.slow
def test_a_link_behind_a_soft_joint_follows_better_than_its_lqr_alone():
    # no integral action: every state follows, but at rest the softer
    # spring must twist more than the model's, so the plant cannot sit
    # where the model does.  The slack leaves the link angle to the plant:
    # the motor angle follows exactly, and the link settles nearer than
    # under the LQR alone (which splits the error between the two angles)
    plant, model, controller, T, U, x0 = plain_joint()
    loop = nac.augment(plant, model, controller, x0, T, U)
    assert "the control's chain x[2], x[3] follows exactly and x[0] goes " \
        "where" in str(loop.design)
    assert loop.design.follow == (1, 2, 3)
    assert 'follow: x[1], x[2], x[3] (the nominal controller integrates ' \
        'none; x[0], behind' in str(loop.design)
    resp = run(loop, x0, T, U, loop.design.step)
    report = nac.following_report(resp, loop, warn=False)
    assert report.ok and report.notes[0].startswith(
        'x[0] is not asked to follow')
    case = loop.nominal_case(x0)
    alone = nac.simulate(case.sys, T, U, case.X0, step=loop.design.step)
    xn = nac.signals(resp, 'xn')
    late = T >= 2 * T[-1] / 3
    adaptive = np.abs(nac.signals(resp, 'x') - xn)[:, late].max(axis=1)
    baseline = np.abs(nac.signals(alone, 'x') - xn)[:, late].max(axis=1)
    # the rates settle to rounding in both (1e-13 rad/s): no worse than
    # that; the angles better, the motor's exact
    assert np.all(adaptive <= baseline + 1e-9), (adaptive, baseline)
    assert adaptive[0] < 0.8 * baseline[0]
    assert adaptive[2] < 1e-3 * baseline[2]


def test_the_controllers_command_inputs_are_found():
    plant, model, controller = flexible_joint()
    assert command_inputs(model, controller) == {
        i: f'xd[{i}]' for i in range(4)}
    assert command_inputs(model, ct.create_statefbk_iosystem(
        model, np.ones((1, 4)), xd_labels=[f'r[{i}]' for i in range(4)])[0]
    ) == {i: f'r[{i}]' for i in range(4)}


def joint_blocks():
    """The soft joint's plant, model, controller and a network on x[0],
    and a designed split: a loop to give bad integrals to."""
    plant, model, controller = flexible_joint()
    split = nac.split_model(model, slack=nac.design_slack(model).C)
    return (plant, model, controller, nac.ChannelNetworks(
        nac.KroneckerBasis(x={0: 'trig'}), nstates=4)), split


def test_a_plant_integral_needs_a_command_and_a_rate():
    build, split = joint_blocks()
    plant, model = build[:2]
    with pytest.raises(ct.ControlArgument, match=r"plant_integral: expected "
                       r"state indices in \[0, 4\), got 4"):
        nac.create_adaptive_loop(*build, split=split, plant_integral={4: 1.0})
    with pytest.raises(ct.ControlArgument, match=r"plant_integral\[0\]"):
        nac.create_adaptive_loop(*build, split=split,
                                 plant_integral={0: -1.0})
    with pytest.raises(ct.ControlArgument, match=r"plant_integral: expected "
                       r"a dict"):
        nac.create_adaptive_loop(*build, split=split, plant_integral=[0])
    # a controller with no command for the state: named, with its inputs
    bare = ct.nlsys(None, lambda t, x, u, p: [-u[0]],
                    inputs=[f'xn[{i}]' for i in range(4)],
                    outputs=['un[0]'], name='nominal_controller')
    with pytest.raises(ct.ControlArgument, match=r"no command input for "
                       r"x\[0\] .* its inputs are \['xn\[0\]'"):
        nac.create_adaptive_loop(plant, model, bare, build[3], split=split,
                                 plant_integral={0: 1.0})


def test_the_following_integral_of_a_double_integrator_by_hand():
    # x1' = x2, x2' = u; C = (1, -2) so l = (2, 1): the solve holds
    # 2 e1 + e2 on -K, so e' = [[0, 1], [-2K, -2 - K]] e + B w, with poles
    # -K and -2, and at rest e1 = w / (2K): the gain that sets zf' = e1 at
    # the rate r is 2 K r, and the loop with it is s^3 + (2 + K) s^2 +
    # 2K s + 2K r
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    C = np.array([[1.0], [-2.0]])

    def decay(K, r):
        return -np.roots([1.0, 2 + K, 2 * K, 2 * K * r]).real.max()

    for K in (0.5, 1.0, 8.0):
        gains, poles, rate = _following_gains(A, B, C, K, (0,))[0]   # fastest
        assert gains[0, 0] == pytest.approx(2 * K * rate, rel=1e-9)
        np.testing.assert_allclose(
            np.sort_complex(poles), np.sort_complex(
                np.roots([1.0, 2 + K, 2 * K, 2 * K * rate])), rtol=1e-9)
        # the rate of the grid (up to the loop's slowest, min(K, 2)) whose
        # loop decays fastest, and faster than at either end of the grid
        grid = min(K, 2.0) * np.geomspace(0.01, 1, 41)
        assert decay(K, rate) == pytest.approx(
            max(decay(K, r) for r in grid), rel=1e-9)
        assert decay(K, rate) > max(decay(K, grid[0]), decay(K, grid[-1]))
    # a slack that leaves the control no grip at rest: the reason, named
    assert "singular" in _following_gains(A, B, np.array([[0.0], [1.0]]),
                                          1.0, (0,))


@pytest.mark.slow
def test_a_link_behind_a_soft_joint_holds_its_command():
    # the control reaches the motor only; the link angle follows through
    # the spring.  The nominal controller's integrator holds the model's
    # link; at rest the loop holds only l^T e = 0, so the plant's link
    # would keep an offset (the softer spring needs more twist).  The
    # following integral the design applies settles it on the model, and
    # leaves the model's run as it was
    plant, model, controller = flexible_joint()
    q1 = 0.5
    q2 = q1 + 10.0 * math.sin(q1) / 100.0       # the model's equilibrium
    T = np.arange(0.0, 40.0 + 1e-9, 0.01)
    U = held_at(np.array([q1, 0.0, q2, 0.0]),
                np.array([10.0 * math.sin(q1)]), T)
    x0 = [0.2, 0.0, 0.2, 0.0]
    loop = nac.augment(plant, model, controller, x0, T, U)
    assert 'following integral: zf\' = x - xn on x[0]' in str(loop.design)
    assert set(loop.design.following_integral) == {0}
    assert 'following_integral' in [s.name for s in loop.diagram.syslist]
    resp = run(loop, x0, T, U, 0.005)
    offset = abs(nac.signal(resp, 'x[0]')[-1] - q1)
    assert nac.following_report(resp, loop, warn=False).ok
    # without it (following_integral=None): the offset
    bare = nac.augment(plant, model, controller, x0, T, U,
                       following_integral=None)
    assert 'following_integral' not in [s.name
                                        for s in bare.diagram.syslist]
    kept = run(bare, x0, T, U, 0.005)
    assert not nac.following_report(kept, bare, warn=False).followed[0]
    assert abs(nac.signal(kept, 'x[0]')[-1] - q1) > 0.01   # rad: an offset
    assert offset < 1e-9                                   # rad: settled
    # the model is untouched: its run is the same with and without
    np.testing.assert_allclose(nac.signals(resp, 'xn'),
                               nac.signals(kept, 'xn'), rtol=0, atol=1e-12)
    # and the transient is not worse (the integral is ten times slower
    # than the following error): the largest |x - xn| of the run
    transient = [np.abs(nac.signals(r, 'x') - nac.signals(r, 'xn')).max(
        axis=1) for r in (resp, kept)]
    assert np.all(transient[0] <= 1.1 * transient[1]), transient


def test_a_sampled_augment_loop_says_so_and_runs_as_it_says():
    # dt passes to create_adaptive_loop; the design says the loop is
    # sampled, and how to run it: on multiples of dt, by nac.simulate or
    # ct.input_output_response, which agree, and the plant follows
    nominal = vdp.create_nominal_model()
    T = np.linspace(0, 15, 151)
    loop = nac.augment(vdp.create_plant(), nominal,
                       vdp.create_nominal_controller(nominal), [1.0, 1.0], T,
                       dt=0.05, gamma=5.0)
    report = str(loop.design)
    assert "sampled at dt = 0.05: the design is the continuous one" in report
    assert "gamma = 5: as given" in report
    assert not any(line.startswith("step: ") for line in report.splitlines())
    t = 0.05 * np.arange(301)
    resp = ct.input_output_response(loop.sys, t, 0,
                                    loop.initial_state([1.0, 1.0]))
    late = t >= 10
    error = np.abs(nac.signals(resp, 'x') - nac.signals(resp, 'xn'))[:, late]
    assert error.max() < 1e-3
    fast = nac.simulate(loop.sys, t, 0, loop.initial_state([1.0, 1.0]))
    np.testing.assert_allclose(fast.outputs, resp.outputs, rtol=0, atol=1e-9)


def dc_servo(inductance=True):
    """A DC motor position servo (SI units: rad, rad/s, A; V), the model's
    torque constant 20 % above the plant's, with an integral-action LQR on
    the angle; with ``inductance=False`` the current is its steady state
    ``i = (V - Ke w) / R`` in both.  Returns plant, model, controller."""
    J, b, Ke, R, L = 3.2284e-6, 3.5077e-6, 0.0274, 4.0, 2.75e-6

    def motor(t, x, u, p):
        if inductance:
            return np.array([x[1], (p[0] * x[2] - b * x[1]) / J,
                             (u[0] - R * x[2] - Ke * x[1]) / L])
        current = (u[0] - Ke * x[1]) / R
        return np.array([x[1], (p[0] * current - b * x[1]) / J])

    n = 3 if inductance else 2

    def system(Kt, x, u, name):
        return nac.compilable_system(
            motor, params=dict(Kt=Kt), states=[f'{x}[{i}]' for i in range(n)],
            inputs=[f'{u}[0]'], outputs=[f'{x}[{i}]' for i in range(n)],
            name=name)

    plant = system(0.8 * 0.0274, 'x', 'u', 'plant')
    model = system(0.0274, 'xn', 'un', 'nominal_model')
    Ci = np.eye(1, n)
    Q = np.diag([1e4, 1e-2, 1.0, 1e4][:n] + [1e4])
    Kg, _, _ = ct.lqr(model.linearize(np.zeros(n), [0.0]), Q,
                      np.array([[1 / 144]]), integral_action=Ci)
    controller, _ = ct.create_statefbk_iosystem(model, Kg, integral_action=Ci)
    return plant, model, controller


def test_a_mode_too_fast_for_the_span_is_named_with_the_state_to_neglect():
    # the motor's electrical pole (|lambda| = 4.6e6 rad/s) sets RK4's step
    # to 2e-7 s: millions of steps for a second.  The warning names the
    # current, and the remedy, the current at its steady state, grows the
    # step fifty-fold and is quiet
    T = np.linspace(0, 1.0, 1001)
    U = np.zeros((4, T.size))
    U[0, T >= 0.05] = 1.0
    plant, model, controller = dc_servo()
    with pytest.warns(UserWarning, match=r"step: the nominal loop's fastest "
                      r"mode \(\|lambda\| = 4\.6e\+06, mostly x\[2\]\) "
                      r"sets RK4's step to 2\.17e-07: 4\.6e\+06 steps over the "
                      r"span of 1\..*set x\[2\] to its steady state"):
        stiff = nac.augment(plant, model, controller, [0.0] * 3, T, U)
    plant, model, controller = dc_servo(inductance=False)
    with warnings.catch_warnings():
        warnings.simplefilter('error', UserWarning)
        reduced = nac.augment(plant, model, controller, [0.0] * 2, T,
                              U[[0, 1, 3]])
    assert reduced.design.step > 30 * stiff.design.step
    assert T[-1] / reduced.design.step < 1e6


def norrbin_ship():
    """A ship's heading (rad, rad/s, rudder rad): Norrbin's model, the
    plant's gain 30 % lower and time constant 40 % longer, with a yaw
    moment; an integral-action LQR on the heading.  Returns plant, model,
    controller and a 20 degree turn at t = 50 s held to 600 s."""
    def ship(t, x, u, p):
        return np.array([x[1], (p[0] * u[0] - x[1] - p[2] * x[1] ** 3
                                + p[3]) / p[1]])

    def system(params, x, u, name):
        return nac.compilable_system(
            ship, params=params, states=[f'{x}[{i}]' for i in range(2)],
            inputs=[f'{u}[0]'], outputs=[f'{x}[{i}]' for i in range(2)],
            name=name)

    model = system(dict(K=0.1, T=20.0, n3=30.0, b=0.0), 'xn', 'un',
                   'nominal_model')
    plant = system(dict(K=0.07, T=28.0, n3=30.0, b=0.002), 'x', 'u', 'plant')
    deg = math.pi / 180
    Ci = np.array([[1.0, 0.0]])
    Q = np.diag([1 / (5 * deg) ** 2, 1 / (0.5 * deg) ** 2,
                 0.01 / (5 * deg) ** 2])
    Kg, _, _ = ct.lqr(model.linearize(np.zeros(2), [0.0]), Q,
                      np.array([[1 / (20 * deg) ** 2]]), integral_action=Ci)
    controller, _ = ct.create_statefbk_iosystem(model, Kg, integral_action=Ci)
    T = np.linspace(0, 600, 6001)
    U = np.zeros((3, T.size))
    U[0, T >= 50] = 20 * deg
    return plant, model, controller, T, U


@pytest.mark.slow
def test_the_following_integral_keeps_a_turn_as_it_was():
    # the rudder reaches the yaw rate only: the heading gets the following
    # integral; in the turn the heading follows as closely as without it,
    # and settles on the command
    plant, model, controller, T, U = norrbin_ship()
    loop = nac.augment(plant, model, controller, [0.0, 0.0], T, U)
    assert set(loop.design.following_integral) == {0}
    bare = nac.augment(plant, model, controller, [0.0, 0.0], T, U,
                       following_integral=None)
    turn = (T > 50) & (T < 150)
    runs = [run(sys, [0.0, 0.0], T, U, sys.design.step) for sys in (loop,
                                                                   bare)]
    err = [np.abs(nac.signal(r, 'x[0]') - nac.signal(r, 'xn[0]'))[turn].max()
           for r in runs]
    assert err[0] <= 1.01 * err[1], err
    assert abs(nac.signal(runs[0], 'x[0]')[-1] - U[0, -1]) < 1e-9   # rad


@pytest.mark.slow
def test_a_plant_integral_given_holds_the_link_on_its_command():
    # the plant integral moves the nominal controller's command instead
    plant, model, controller = flexible_joint()
    q1 = 0.5
    q2 = q1 + 10.0 * math.sin(q1) / 100.0
    T = np.arange(0.0, 40.0 + 1e-9, 0.01)
    U = held_at(np.array([q1, 0.0, q2, 0.0]),
                np.array([10.0 * math.sin(q1)]), T)
    x0 = [0.2, 0.0, 0.2, 0.0]
    held = nac.augment(plant, model, controller, x0, T, U,
                       plant_integral={0: 0.344})
    assert 'following integral' not in str(held.design)
    resp = run(held, x0, T, U, 0.005)
    offset = abs(nac.signal(resp, 'x[0]')[-1] - q1)
    notes = nac.following_report(resp, held, warn=False).notes
    assert any(note.startswith("xn is the nominal model under a command "
                               "the plant integral moves") for note in notes)
    assert offset < 1e-6                        # rad: settled on q1


def test_a_following_integral_is_checked_when_given():
    build, split = joint_blocks()
    with pytest.raises(ct.ControlArgument, match=r"following_integral: "
                       r"expected state indices in \[0, 4\), got 4"):
        nac.create_adaptive_loop(*build, split=split,
                                 following_integral={4: 1.0})
    with pytest.raises(ct.ControlArgument, match=r"following_integral: "
                       r"expected a dict"):
        nac.create_adaptive_loop(*build, split=split, following_integral=[0])
    with pytest.raises(ct.ControlArgument,
                       match=r"following_integral\[0\]: expected a numeric"):
        nac.create_adaptive_loop(*build, split=split,
                                 following_integral={0: 'fast'})
    with pytest.raises(ct.ControlDimension, match=r"following_integral\[0\]"):
        nac.create_adaptive_loop(*build, split=split,
                                 following_integral={0: [1.0, 2.0]})


def test_the_learned_uncertainty_of_a_virtual_slack_is_dhat_alone():
    # virtual_slack: the approximate system has no C Us, so the networks
    # learn the plant's d itself; the slack term is not uncertainty
    nominal = vdp.create_nominal_model()
    T = np.linspace(0, 5, 501)
    loop = nac.augment(vdp.create_plant(), nominal,
                       vdp.create_nominal_controller(nominal), [1.0, 1.0], T)
    resp = run(loop, [1.0, 1.0], T, 0, 0.01)
    matched, unmatched = nac.uncertainty_split(resp, loop)
    assert np.abs(nac.signals(resp, 'us')).max() > 1e-6    # a slack term
    np.testing.assert_allclose(matched + unmatched, nac.signals(resp, 'dhat'),
                               atol=1e-12)
    # the network is on x[1], which the control reaches: all matched
    assert np.abs(unmatched).max() <= 1e-9 * max(1.0, np.abs(matched).max())


def test_a_nominal_loop_beyond_the_input_limits_is_named():
    # Van der Pol's LQR asks up to |u| = 3.1 from [1, 1]; limits of 1.2
    nominal = vdp.create_nominal_model()
    args = (vdp.create_plant(), nominal,
            vdp.create_nominal_controller(nominal), [1.0, 1.0],
            np.linspace(0, 15, 151))
    with pytest.warns(UserWarning, match=r"input_limits: the nominal loop "
                      r"on its own model asks for u\[0\] from -?[\d.]+ to "
                      r"[\d.]+, beyond the limits \[-1.2, 1.2\]"):
        nac.augment(*args, input_limits=([-1.2], [1.2]))
    with warnings.catch_warnings():
        warnings.simplefilter('error', UserWarning)
        nac.augment(*args, input_limits=([-5.0], [5.0]))


def _in_units(sys, c, x, u):
    """`sys` with its states and inputs in units c times smaller (each value
    c times its own): ``x' = c f(x / c, u / c)``."""
    def rates(t, state, inputs, params):
        return c * np.asarray(sys.updfcn(t, np.asarray(state) / c,
                                         np.asarray(inputs) / c,
                                         {**sys.params, **params}))
    n = sys.nstates
    return ct.nlsys(rates, None, states=[f"{x}[{i}]" for i in range(n)],
                    inputs=[f"{u}[0]"], outputs=[f"{x}[{i}]" for i in range(n)],
                    name=sys.name)


@pytest.mark.parametrize('c', [1e-9, 1e-3, 1e3, 1e9])
def test_the_design_is_the_same_in_any_units(c):
    # Van der Pol with its states and control in nanometres or gigametres,
    # say: the same loop in other units, so the same gains, learning rate
    # (in the region's units), slack poles and step
    nominal, plant = vdp.create_nominal_model(), vdp.create_plant()
    T = np.linspace(0, 15, 1501)

    def design(c):
        model = _in_units(nominal, c, 'xn', 'un')
        lqr = nac.create_lqr_controller(model, Q=np.eye(2), R=1.0)  # u/x: c/c
        return nac.augment(_in_units(plant, c, 'x', 'u'), model, lqr,
                           [c, c], T).design
    ours, base = design(c), design(1.0)
    for name in ('K', 'Ka', 'gamma', 'step'):
        assert getattr(ours, name) == pytest.approx(getattr(base, name),
                                                    rel=1e-6), name
    np.testing.assert_allclose(np.sort_complex(np.ravel(ours.slack_poles)),
                               np.sort_complex(np.ravel(base.slack_poles)),
                               rtol=1e-6)


def jacketed_cstr():
    """An exothermic CSTR with a cooling jacket (Seborg, Henson): C_A
    (mol/L), T (K), T_j (K); coolant inlet temperature (K); minutes.  The
    plant's kinetics 20 % faster, its jacket fouled (UA 25 % lower), its
    heat of reaction 10 % larger; an integral LQR on T.  Returns plant,
    model, controller, x0 and the loop inputs of a +5 K step at 1 min
    over T."""
    def model(k0, UA, dH):
        def f(t, x, u, p):
            r = k0 * np.exp(-8750.0 / x[1]) * x[0]
            return np.array([
                (1.0 - x[0]) - r,
                (350.0 - x[1]) + dH / 239.0 * r + UA / 23900.0 * (x[2] - x[1]),
                2.5 * (u[0] - x[2]) + UA / 4780.0 * (x[1] - x[2])])
        return f
    names = lambda x: [f"{x}[{i}]" for i in range(3)]     # noqa: E731
    plant = ct.nlsys(model(1.2 * 7.2e10, 0.75 * 5e4, 1.1 * 5e4), None,
                     states=names('x'), inputs=['u[0]'], outputs=names('x'),
                     name='plant')
    nominal = ct.nlsys(model(7.2e10, 5e4, 5e4), None, states=names('xn'),
                       inputs=['un[0]'], outputs=names('xn'),
                       name='nominal_model')

    def rest(temperature):
        z = scipy.optimize.fsolve(lambda z: nominal.updfcn(
            0, [z[0], temperature, z[1]], [z[2]], {}), [0.5, 300.0, 100.0],
            xtol=1e-12)
        return np.array([z[0], temperature, z[1]]), z[2]
    x0, u0 = rest(350.0)
    x1, u1 = rest(355.0)
    C = np.array([[0.0, 1.0, 0.0]])
    gain, _, _ = ct.lqr(nominal.linearize(x0, [u0]),
                        np.diag([100.0, 1.0, 0.01, 1.0]), 1 / 400.0,
                        integral_action=C)
    ctrl, _ = ct.create_statefbk_iosystem(nominal, gain, integral_action=C)
    T = np.linspace(0, 10, 1001)
    on = T >= 1.0
    U = [np.where(on, x1[i], x0[i]) for i in range(3)] + [
        np.where(on, u1, u0)]
    return plant, nominal, ctrl, x0, T, U


def test_a_gain_given_at_simulation_time_is_named_as_another_design():
    # a quarter of the design's K, given as a parameter, runs a loop no rule
    # designed (its slack poles, following integral and step are K's): the
    # jacketed reactor's temperature is lost (47 K off, late); augment with
    # that K designs for it, and it follows
    plant, nominal, ctrl, x0, T, U = jacketed_cstr()
    late = T > 5
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', nac.CompiledPathWarning)
        loop = nac.augment(plant, nominal, ctrl, x0, T, U)
        quarter = 0.25 * loop.design.K
        with pytest.warns(UserWarning, match=r"params: nac_K = .* is not the "
                          r"gain K = .* of the design"):
            given = nac.simulate(loop.sys, T, U, loop.initial_state(x0),
                                 params={'nac_K': quarter})
        redesigned = nac.augment(plant, nominal, ctrl, x0, T, U, K=quarter)
        resp = nac.simulate(redesigned.sys, T, U,
                            redesigned.initial_state(x0))
    errors = [np.abs(nac.signal(r, 'x[1]') - nac.signal(r, 'xn[1]'))[late]
              for r in (given, resp)]
    assert errors[0].max() > 10.0             # kelvins: lost
    assert errors[1].max() < 1.0              # redesigned: it follows
    assert np.all(nac.signal(resp, 'solver_status') == 0)


def short_period():
    """An aircraft's short period with its elevator servo (alpha, q, delta_e;
    rad, rad/s, s; F-16-like at low speed), the plant's static stability 50
    % worse, its pitch damping 35 % and its elevator 25 % weaker, and a
    moment 0.8 alpha |alpha|; an integral LQR on q.  Returns plant, model,
    controller and the loop inputs of a 0.1 rad/s pitch-rate command from
    1 to 6 s over 12 s."""
    def model(t, x, u, p):
        return np.array([-1.02 * x[0] + 0.905 * x[1] - 0.0022 * x[2],
                         0.82 * x[0] - 1.08 * x[1] - 0.176 * x[2],
                         -20.2 * x[2] + 20.2 * u[0]])

    def actual(t, x, u, p):
        return np.array([-1.02 * x[0] + 0.905 * x[1] - 0.0022 * x[2],
                         1.23 * x[0] - 0.702 * x[1] - 0.132 * x[2]
                         + 0.8 * x[0] * abs(x[0]),
                         -20.2 * x[2] + 20.2 * u[0]])
    names = lambda x: [f"{x}[{i}]" for i in range(3)]     # noqa: E731
    plant = nac.compilable_system(actual, states=names('x'), inputs=['u[0]'],
                                  outputs=names('x'), name='plant')
    nominal = nac.compilable_system(model, states=names('xn'),
                                    inputs=['un[0]'], outputs=names('xn'),
                                    name='nominal_model')
    Cq = np.array([[0.0, 1.0, 0.0]])
    A = np.array([[-1.02, 0.905, -0.0022], [0.82, -1.08, -0.176],
                  [0.0, 0.0, -20.2]])
    gain, _, _ = ct.lqr(ct.ss(A, [[0.0], [0.0], [20.2]], np.eye(3), 0),
                        np.diag([10.0, 10.0, 0.0, 10.0]), 1.0,
                        integral_action=Cq)
    ctrl, _ = ct.create_statefbk_iosystem(nominal, gain, integral_action=Cq)
    T = np.linspace(0, 12, 1201)
    on = (T >= 1) & (T < 6)
    return plant, nominal, ctrl, T, [0 * T, 0.1 * on, 0 * T, 0 * T]


def test_an_integral_gain_that_would_ring_the_whole_loop_is_passed_over():
    # the fastest-decay gain of the following integral, by the linearisation
    # without the approximate system and the learning, leaves the whole
    # loop a 5 Hz mode that grows (the elevator rang at 66 rad of total
    # variation in 12 s); augment checks the whole loop's Jacobian and takes
    # a slower gain
    plant, nominal, ctrl, T, U = short_period()
    loop = nac.augment(plant, nominal, ctrl, [0.0, 0.0, 0.0], T, U)
    report = str(loop.design)
    assert "faster gain(s) left the whole loop a mode damped less than " \
           "0.1" in report
    from neuroadapt_ctrl.augmentation import _loop_damping
    assert _loop_damping(loop, [0.0, 0.0, 0.0], U, T, loop.design.region,
                         loop.design.K) >= 0.1


@pytest.mark.slow
def test_the_elevator_does_not_ring_under_the_chosen_integral():
    plant, nominal, ctrl, T, U = short_period()
    loop = nac.augment(plant, nominal, ctrl, [0.0, 0.0, 0.0], T, U)
    resp = nac.simulate(loop.sys, T, U, loop.initial_state([0.0, 0.0, 0.0]))
    alone = loop.nominal_case([0.0, 0.0, 0.0])
    nominal_run = nac.simulate(alone.sys, T, U, alone.X0,
                               step=loop.design.step)
    variation = [np.abs(np.diff(nac.signal(r, 'u[0]'))).sum()
                 for r in (resp, nominal_run)]
    assert variation[0] < 3 * variation[1], variation
    # and q follows the model better than under the LQR alone
    follow = [np.abs(nac.signal(r, 'x[1]') - nac.signal(resp, 'xn[1]')).max()
              for r in (resp, nominal_run)]
    assert follow[0] < 0.2 * follow[1], follow


def hydraulic_servo():
    """A valve-controlled cylinder in m, m/s and Pa (Merritt's model: 21 MPa
    supply, flow ``Kv u sqrt(Ps - sign(u) P)``, not affine in the valve
    ``u``); the plant 50 % heavier, twice the friction and the leakage, and
    a 2 kN load the model lacks; an integral LQR on the position.  Returns
    plant, model, controller and the loop inputs of a 5 cm step at 0.1 s
    over 1.5 s."""
    Ps, area, volume, bulk = 21e6, 1e-3, 4e-4, 1.4e9
    Kv = 0.61 * 0.025 * 1e-3 / np.sqrt(850.0)

    def servo(mass, friction, load, leak):
        def f(t, x, u, p):
            flow = Kv * u[0] * np.sqrt(max(Ps - np.sign(u[0]) * x[2], 0.0))
            return np.array([x[1], (area * x[2] - friction * x[1] - load)
                             / mass, 4 * bulk / volume * (
                                 flow - area * x[1] - leak * x[2])])
        return f
    names = lambda x: [f"{x}[{i}]" for i in range(3)]     # noqa: E731
    plant = ct.nlsys(servo(30.0, 2000.0, 2000.0, 3e-12), None,
                     states=names('x'), inputs=['u[0]'], outputs=names('x'),
                     name='plant')
    nominal = ct.nlsys(servo(20.0, 1000.0, 0.0, 1e-12), None,
                       states=names('xn'), inputs=['un[0]'],
                       outputs=names('xn'), name='nominal_model')
    C = np.array([[1.0, 0.0, 0.0]])
    gain, _, _ = ct.lqr(nominal.linearize([0, 0, 0], [0]),
                        np.diag([1e4, 1e2, 1e-12, 1e6]), 1.0,
                        integral_action=C)
    ctrl, _ = ct.create_statefbk_iosystem(nominal, gain, integral_action=C)
    T = np.linspace(0, 1.5, 1501)
    return plant, nominal, ctrl, T, [np.where(T < 0.1, 0.0, 0.05), 0 * T,
                                     0 * T, 0 * T]


def test_a_servo_in_pascals_keeps_its_following_integral():
    # the whole loop's Jacobian, each state stepped by the smallest state's
    # size (3e-8 Pa for the pressure), had a spurious mode at +1.3e6 that
    # rejected every gain: the position then rested 3.5e-4 m off its command,
    # against 8e-5 under the integral LQR alone at the end of a 1 s run.
    # Stepped in each state's own size, the fastest gain is well damped
    plant, nominal, ctrl, T, U = hydraulic_servo()
    loop = nac.augment(plant, nominal, ctrl, [0.0, 0.0, 0.0], T, U)
    assert set(loop.design.following_integral) == {0}
    assert "faster gain" not in str(loop.design)
    from neuroadapt_ctrl.augmentation import _loop_damping
    assert _loop_damping(loop, [0.0, 0.0, 0.0], U, T, loop.design.region,
                         loop.design.K) >= 0.5


def test_the_nominal_run_costs_the_same_in_pascals_as_in_megapascals():
    # a valve-controlled cylinder (m, m/s and a pressure) and its LQR in
    # Bryson's weights, the same loop in either unit of pressure: the
    # nominal run's tolerances are each state's own size, so it takes the
    # same steps (91 thousand evaluations in either, the coarse sizing run's
    # included).  From the size of x0 and U alone (5 cm) they had asked
    # 5e-11 Pa of the pressure: 91 thousand in pascals against 80 thousand
    # in megapascals, and over a 4 s run of filtered steps 1.4 million
    from neuroadapt_ctrl.region import nominal_run
    calls = [0]

    def servo(unit):
        def f(t, x, u, p):
            calls[0] += 1
            pressure = unit * x[2]
            flow = 0.62 * 0.025 * u[0] * math.sqrt(max(
                (7e6 - math.tanh(u[0] / 1e-6) * pressure) / 850.0, 0.0))
            return [x[1], (6.5e-4 * pressure - 800.0 * x[1]) / 30.0,
                    4 * 7e8 / 4.6e-4 * (flow - 6.5e-4 * x[1]
                                        - 2.5e-13 * pressure) / unit]
        return ct.nlsys(f, None, states=3, inputs=1, outputs=3,
                        name='nominal_model')
    T = np.linspace(0, 0.5, 501)
    U = [np.where(T > 0.1, 0.05, 0.0), 0 * T, 0 * T, 0 * T]
    counts, peaks = [], []
    for unit in (1.0, 1e6):
        model = servo(unit)
        gain, _, _ = ct.lqr(model.linearize([0, 0, 0], [0]), np.diag(
            [1e6, 1e2, (unit / 1e6) ** 2]), 1e6)
        ctrl, _ = ct.create_statefbk_iosystem(model, gain)
        calls[0] = 0
        _, resp = nominal_run(model, ctrl, [0.0, 0.0, 0.0], T, U)
        counts.append(calls[0])
        peaks.append(np.abs(resp.states).max(axis=1) * [1.0, 1.0, unit])
    assert counts[0] == pytest.approx(counts[1], rel=0.05)
    np.testing.assert_allclose(peaks[0], peaks[1], rtol=1e-5)
    assert peaks[0][2] > 1e6       # pascals: the pressure moved by MPa


@pytest.mark.slow
def test_a_servo_in_pascals_holds_its_position_under_a_load():
    plant, nominal, ctrl, T, U = hydraulic_servo()
    loop = nac.augment(plant, nominal, ctrl, [0.0, 0.0, 0.0], T, U)
    resp = nac.simulate(loop.sys, T, U, loop.initial_state([0.0, 0.0, 0.0]))
    case = loop.nominal_case([0.0, 0.0, 0.0])
    alone = nac.simulate(case.sys, T, U, case.X0, step=loop.design.step)
    offsets = [abs(nac.signal(r, 'x[0]')[-1] - 0.05) for r in (resp, alone)]
    # the integral LQR alone has settled to 1e-6 of the 5 cm step
    assert offsets[1] < 1e-5
    assert offsets[0] <= offsets[1], offsets
    assert np.all(nac.signal(resp, 'solver_status') == 0)


def light_aircraft():
    """A light aircraft's longitudinal flight (V, gamma, q, theta, h in m/s,
    rad, rad/s, rad, m; thrust in N, elevator in rad; Cessna 172-like), the
    plant's drag 30 % higher, its static stability 40 % and its elevator 20
    % weaker; an integral LQR on V and h about level flight at 60 m/s and
    1000 m.  Returns plant, model, controller, the trim and the loop inputs
    of a 50 m climb at 5 s over 60 s."""
    def aircraft(drag, stability, elevator):
        def f(t, x, u, p):
            V, gam, q, th, h = x
            al = th - gam
            qbar = 0.5 * 1.225 * V ** 2
            CL = 0.31 + 5.14 * al
            L, D = qbar * 16.2 * CL, qbar * 16.2 * (drag + 0.054 * CL ** 2)
            M = qbar * 16.2 * 1.49 * (-0.015 + stability * al - 12.4 * q
                                      * 1.49 / (2 * V) + elevator * u[1])
            return np.array([
                (u[0] * np.cos(al) - D - 1043.0 * 9.81 * np.sin(gam)) / 1043.0,
                (u[0] * np.sin(al) + L - 1043.0 * 9.81 * np.cos(gam))
                / (1043.0 * V), M / 1825.0, q, V * np.sin(gam)])
        return f
    names = lambda x: [f"{x}[{i}]" for i in range(5)]     # noqa: E731
    plant = ct.nlsys(aircraft(1.3 * 0.031, 0.6 * -0.89, 0.8 * -1.28), None,
                     states=names('x'), inputs=['u[0]', 'u[1]'],
                     outputs=names('x'), name='plant')
    model = aircraft(0.031, -0.89, -1.28)
    nominal = ct.nlsys(model, None, states=names('xn'),
                       inputs=['un[0]', 'un[1]'], outputs=names('xn'),
                       name='nominal_model')
    theta, thrust, elevator = scipy.optimize.fsolve(
        lambda z: model(0, [60.0, 0, 0, z[0], 1000.0], z[1:], None)[:3],
        [0.0, 1300.0, 0.0], xtol=1e-14)
    x0, u0 = np.array([60.0, 0, 0, theta, 1000.0]), np.array([thrust,
                                                              elevator])
    C = np.array([[1.0, 0, 0, 0, 0], [0, 0, 0, 0, 1.0]])
    Q = np.diag(1 / np.array([2.0, 0.1, 1.0, 0.2, 100.0, 50.0, 400.0]) ** 2)
    R = np.diag(1 / np.array([500.0, 0.2]) ** 2)
    gain, _, _ = ct.lqr(nominal.linearize(x0, u0), Q, R, integral_action=C)
    ctrl, _ = ct.create_statefbk_iosystem(nominal, gain, integral_action=C)
    T = np.linspace(0, 60, 6001)
    h = np.where(T < 5, 1000.0, 1050.0)
    U = [60.0 + 0 * T, 0 * T, 0 * T, theta + 0 * T, h, thrust + 0 * T,
         elevator + 0 * T]
    return plant, nominal, ctrl, x0, T, U


def test_an_aircraft_with_thrust_limits_keeps_its_following_integral():
    # the whole loop's Jacobian stepped the altitude, at 1000 m, by a
    # millionth of that: 1 mm, which moved the solve's thrust by 2 kN,
    # across its limit, and the clip's corner read as a mode at +8.8 that
    # rejected every gain; the speed then rested 5.4e-3 m/s off the model.
    # Stepped in the region's half-range (30 m), the fastest gain holds
    plant, nominal, ctrl, x0, T, U = light_aircraft()
    loop = nac.augment(plant, nominal, ctrl, x0, T, U,
                       input_limits=([0.0, -0.4], [2500.0, 0.4]))
    assert set(loop.design.following_integral) == {0, 4}
    assert "faster gain" not in str(loop.design)


def test_a_following_integral_given_to_augment_is_in_its_design():
    plant, nominal, ctrl, T, U = hydraulic_servo()
    held = {0: 1000.0}
    loop = nac.augment(plant, nominal, ctrl, [0.0, 0.0, 0.0], T, U,
                       following_integral=held)
    assert loop.design.following_integral == held
    assert "following integral: as given, on x[0]" in str(loop.design)
    loop = nac.augment(plant, nominal, ctrl, [0.0, 0.0, 0.0], T, U,
                       following_integral=None)
    assert "following integral: none (as given)" in str(loop.design)


def motor_arm(dt=0.002):
    """A link driven by a DC motor through a 50:1 gearbox (Spong's form,
    its 1 mH armature kept: angle, rate, current in rad, rad/s, A; volts
    in), the plant's payload 40 % heavier and a joint friction the model
    lacks; an integral LQR on the angle about 0.5 rad whose fastest pole
    is the electrical one, -923 1/s.  Returns plant, model, controller and
    the loop inputs of held steps to 0.5 rad at 1 s and 0.2 rad at 6 s
    over 10 s, sampled at `dt`."""
    def arm(payload, viscous, coulomb):
        inertia = 0.5 * 0.09 / 3 + payload * 0.09 + 2500 * 1e-5
        weight = (0.5 * 0.15 + payload * 0.3) * 9.81

        def f(t, x, u, p):
            friction = viscous * x[1] + coulomb * np.tanh(x[1] / 0.05)
            return np.array([
                x[1], (2.5 * x[2] - 0.025 * x[1] - weight * np.sin(x[0])
                       - friction) / inertia,
                (u[0] - x[2] - 2.5 * x[1]) / 1e-3])
        return f, weight
    names = lambda x: [f"{x}[{i}]" for i in range(3)]     # noqa: E731
    plant = ct.nlsys(arm(0.7, 0.2, 0.3)[0], None, states=names('x'),
                     inputs=['u[0]'], outputs=names('x'), name='plant')
    model, weight = arm(0.5, 0.0, 0.0)
    nominal = ct.nlsys(model, None, states=names('xn'), inputs=['un[0]'],
                       outputs=names('xn'), name='nominal_model')
    i0 = weight * np.sin(0.5) / 2.5
    C = np.array([[1.0, 0.0, 0.0]])
    gain, _, _ = ct.lqr(nominal.linearize([0.5, 0.0, i0], [i0]),
                        np.diag([100.0, 0.01, 0.001, 2000.0]),
                        100.0 / 24 ** 2, integral_action=C)
    ctrl, _ = ct.create_statefbk_iosystem(nominal, gain, integral_action=C)
    T = dt * np.arange(round(10 / dt) + 1)
    qd = np.where(T < 1.0, 0.0, np.where(T < 6.0, 0.5, 0.2))
    current = weight * np.sin(qd) / 2.5
    return plant, nominal, ctrl, T, [qd, 0 * T, current, current]


def jacketed_reactor():
    """An exothermic CSTR (Seborg's: mol/L, K, minutes; the coolant's inlet
    temperature the control, through a 2 min jacket lag), open-loop unstable
    at 2.83 1/min at 350 K; the plant's catalyst 5 % more active, its jacket
    5 % fouled; an LQR about 350 K.  Returns plant, model, controller and
    the trim (x0, u0)."""
    def cstr(k0, UA, dH):
        def f(t, x, u, p):
            r = k0 * math.exp(-8750.0 / x[1]) * x[0]
            return np.array([1.0 - x[0] - r,
                             350.0 - x[1] - dH / 239.0 * r
                             + UA / 23900.0 * (x[2] - x[1]),
                             (u[0] - x[2]) / 2.0])
        return f
    names = lambda s: [f"{s}[{i}]" for i in range(3)]     # noqa: E731
    model = ct.nlsys(cstr(7.2e10, 5e4, -5e4), None, states=names('xn'),
                     inputs=['un[0]'], outputs=names('xn'),
                     name='nominal_model')
    plant = ct.nlsys(cstr(7.56e10, 4.75e4, -5.1e4), None, states=names('x'),
                     inputs=['u[0]'], outputs=names('x'), name='plant')
    k = 7.2e10 * math.exp(-8750.0 / 350.0)
    x0 = np.array([1 / (1 + k), 350.0, 0.0])
    x0[2] = 350.0 - 5e4 / 239.0 * k * x0[0] / (5e4 / 23900.0)
    gain, _, _ = ct.lqr(model.linearize(x0, [x0[2]]),
                        np.diag([1e3, 1.0, 10.0]), 1.0)
    ctrl, _ = ct.create_statefbk_iosystem(model, gain)
    return plant, model, ctrl, x0, x0[2]


def test_a_sample_too_slow_for_the_models_instability_is_named():
    # sampled with a delay, the loop follows rates up to 1 / (4 dt): at
    # 0.1 min (2.5 1/min) the reactor's instability outruns it, the design
    # says so and the loop diverges; at 0.05 min (5 1/min) it is quiet and
    # holds the reactor within 6 K of 350 K, where the LQR alone lets the
    # plant ignite (80 K off)
    plant, model, ctrl, x0, u0 = jacketed_reactor()
    runs = {}
    for dt in (0.1, 0.05):
        t = dt * np.arange(int(round(30 / dt)) + 1)
        U = [np.full(t.size, v) for v in (*x0, u0)]
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter('always')
            loop = nac.augment(plant, model, ctrl, x0, t, U, dt=dt, delay=1)
        named = [str(w.message) for w in caught
                 if "the sample is too slow" in str(w.message)]
        runs[dt] = named, loop, t, U
    named, loop, t, U = runs[0.1]
    assert len(named) == 1 and "grows at 2.83" in named[0] and \
        "beyond 2.5" in named[0]
    with pytest.raises(nac.ControlSolveError, match="diverged"), \
            warnings.catch_warnings():
        warnings.simplefilter('ignore')
        nac.simulate(loop.sys, t, U, loop.initial_state(x0), compiled=False)
    named, loop, t, U = runs[0.05]
    assert not named
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', RuntimeWarning)
        resp = nac.simulate(loop.sys, t, U, loop.initial_state(x0),
                            compiled=False)
        case = loop.nominal_case(x0)
        alone = nac.simulate(case.sys, t, U, case.X0, compiled=False)
    assert np.abs(nac.signals(resp, 'x')[1] - 350.0).max() < 6.0
    assert np.abs(nac.signals(alone, 'x')[1] - 350.0).max() > 50.0


def test_a_sampled_design_holds_k_to_the_sample_and_keeps_its_integral():
    # at 500 Hz with a sample of delay the nominal loop's fastest rate, the
    # armature's 923 1/s, is K dt = 1.85: the held control overshot and the
    # loop diverged at 1.6 s.  And the whole loop's check read the sampled
    # Jacobian's z (near 1) as rates, rejecting every integral gain
    plant, nominal, ctrl, T, U = motor_arm()
    with warnings.catch_warnings():
        warnings.simplefilter('error', UserWarning)
        loop = nac.augment(plant, nominal, ctrl, [0.0] * 3, T, U, dt=0.002,
                           delay=1, input_limits=([-24.0], [24.0]))
    design = loop.design
    assert design.K == pytest.approx(0.25 / 0.002, rel=1e-12)
    assert "K = 125: held to the sample (the nominal loop's fastest pole " \
        "rate would be K dt = 1.85)" in str(design)
    assert set(design.following_integral) == {0}
    # without the delay, K dt = 1
    loop = nac.augment(plant, nominal, ctrl, [0.0] * 3, T, U, dt=0.002)
    assert loop.design.K == pytest.approx(1 / 0.002, rel=1e-12)


@pytest.mark.slow
def test_a_sampled_motor_arm_follows_with_a_delay():
    # measured: over the last third 2.2e-5 rad off the nominal loop against
    # 3.0e-3 under the integral LQR alone; resting 3e-12 rad off the 0.2 rad
    # command against 1e-7
    plant, nominal, ctrl, T, U = motor_arm()
    loop = nac.augment(plant, nominal, ctrl, [0.0] * 3, T, U, dt=0.002,
                       delay=1, input_limits=([-24.0], [24.0]))
    model = loop.model_case([0.0] * 3)
    xn = nac.signal(nac.simulate(model.sys, T, U, model.X0), 'xn[0]')
    resp = nac.simulate(loop.sys, T, U, loop.initial_state([0.0] * 3))
    case = loop.nominal_case([0.0] * 3)
    alone = nac.simulate(case.sys, T, U, case.X0)
    late = T >= 20 / 3
    errors = [np.abs(nac.signal(r, 'x[0]') - xn)[late].max()
              for r in (resp, alone)]
    assert errors[0] < 0.1 * errors[1], errors
    offsets = [abs(nac.signal(r, 'x[0]')[-1] - 0.2) for r in (resp, alone)]
    assert offsets[0] <= offsets[1], offsets
    assert np.all(nac.signal(resp, 'solver_status') == 0)


def test_a_sample_longer_than_the_training_errors_time_constant_holds_ka():
    # x' = -x + u with an unknown 0.5 + 0.3 sin x, its LQR's pole at
    # -sqrt(2): K = 1.41 and 4 K = 5.66.  Sampled at 0.5 s that is Ka dt =
    # 2.83, where the sampled training error alternates and grows; the
    # design holds Ka to 1 / dt (Ka dt = 1, deadbeat) and says so
    def model(t, x, u, p):
        return -x + u
    plant = ct.nlsys(lambda t, x, u, p: model(t, x, u, p) + 0.5
                     + 0.3 * np.sin(x), None, states=['x[0]'],
                     inputs=['u[0]'], outputs=['x[0]'], name='plant')
    nominal = ct.nlsys(model, None, states=['xn[0]'], inputs=['un[0]'],
                       outputs=['xn[0]'], name='nominal_model')
    K, _, _ = ct.lqr(nominal.linearize([0.0], [0.0]), 1.0, 1.0)
    ctrl, _ = ct.create_statefbk_iosystem(nominal, K)

    def run(dt, **options):
        t = dt * np.arange(round(30 / dt) + 1)
        U = [np.ones_like(t), np.ones_like(t)]         # xd = 1, its trim
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter('always')
            loop = nac.augment(plant, nominal, ctrl, [0.0], t, U, dt=dt,
                               **options)
            resp = nac.simulate(loop.sys, t, U, loop.initial_state([0.0]),
                                compiled=False)
        error = np.abs(nac.signal(resp, 'x[0]') - nac.signal(resp, 'xn[0]'))
        warned = [str(w.message) for w in caught if 'Ka dt' in str(w.message)]
        return loop.design, warned, error.max(), error[t > 20].max(), \
            error[(t > 15) & (t <= 20)].max() / error[t > 25].max()

    design, warned, largest, late, _ = run(0.5)
    assert design.Ka == pytest.approx(2.0, rel=1e-12)
    assert any(line.startswith("Ka = 2 = 1 / dt: the training error's rate, "
                               "held to the sample (4 K would be Ka dt = 2.83")
               for line in str(design).splitlines())
    assert not warned and largest < 0.4 and late < 1e-5
    # 4 K of the nominal loop's rate at that sample: warned, and it
    # diverges (1.5e9 off the model at 30 s, against 0.35 at worst)
    _, warned, largest_4K, _, _ = run(0.5, Ka=4 * np.sqrt(2))
    assert len(warned) == 1 and largest_4K > 8 * largest
    # at 0.8 s, 4 K (Ka dt = 4.5) diverges; the design's Ka holds and its
    # error falls (0.56 at most, 0.025, 0.0079, 0.0029 over 15-20, 20-25,
    # 25-30 s: the learning at gamma = 0.2 takes its time at one sample per
    # 0.8 s, K and Ka both held to 1.25)
    _, warned, largest, late, falls = run(0.8)
    assert not warned and largest < 1.0 and late < 1e-2 and falls > 4
    _, warned, largest, _, _ = run(0.8, Ka=4 * np.sqrt(2))
    assert warned and largest > 1e3
    # a fast sample keeps 4 K
    design, warned, _, _, _ = run(0.05)
    assert design.Ka == pytest.approx(4 * design.K, rel=1e-12) and not warned


def buck(t, x, u, p):
    """An averaged buck converter: x = [iL (A), vC (V)], u = [duty]; p =
    [Vin, L, C, rL, R, P], P a constant-power load."""
    diL = (u[0] * p[0] - x[1] - p[3] * x[0]) / p[1]
    dvC = (x[0] - x[1] / p[4] - p[5] / x[1]) / p[2]
    return np.array([diL, dvC])


def buck_trial(**options):
    """The converter at 20 kHz with a sample of delay and its duty in [0,
    1], augmenting an LQR designed at 12 V; the model lacks a 20 W load
    (and has other parts wrong).  ``(design, late |x - xn| of the loop,
    of the LQR alone, final vC - 12 of both)``."""
    nominal_p = {'Vin': 24.0, 'L': 100e-6, 'C': 470e-6, 'rL': 0.05,
                 'R': 10.0, 'P': 0.0}
    true_p = dict(nominal_p, L=80e-6, C=400e-6, rL=0.1, P=20.0)
    plant = ct.nlsys(lambda t, x, u, p: buck(t, x, u, list(true_p.values())),
                     None, states=['x[0]', 'x[1]'], inputs=['u[0]'],
                     outputs=['x[0]', 'x[1]'], name='plant')
    nominal = ct.nlsys(
        lambda t, x, u, p: buck(t, x, u, list(nominal_p.values())), None,
        states=['xn[0]', 'xn[1]'], inputs=['un[0]'],
        outputs=['xn[0]', 'xn[1]'], name='nominal_model')
    trim = np.array([1.2, 12.0]), np.array([(12.0 + 0.05 * 1.2) / 24.0])
    K, _, _ = ct.lqr(nominal.linearize(*trim), np.diag([1 / 25, 1.0]), 400.0)
    ctrl, _ = ct.create_statefbk_iosystem(nominal, K)
    h = 50e-6
    T = h * np.arange(401)
    U = [np.full_like(T, v) for v in (*trim[0], *trim[1])]
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        loop = nac.augment(plant, nominal, ctrl, [1.0, 10.0], T, U, dt=h,
                           delay=1, input_limits=([0.0], [1.0]), **options)
        resp = nac.simulate(loop.sys, T, U, loop.initial_state([1.0, 10.0]),
                            compiled=False)
        case = loop.nominal_case([1.0, 10.0])
        alone = nac.simulate(case.sys, T, U, case.X0, compiled=False)
    xn = nac.signals(resp, 'xn')
    late = T >= T[-1] * 2 / 3
    errors = [np.abs(nac.signals(run, 'x') - xn)[:, late].max(axis=1)
              for run in (resp, alone)]
    return loop.design, errors[0], errors[1], \
        nac.signal(resp, 'x[1]')[-1] - 12, nac.signal(alone, 'x[1]')[-1] - 12


def test_a_state_behind_the_chain_with_a_load_the_model_lacks_is_held():
    # the duty reaches the current; the voltage sits behind it, where the
    # load the model lacks rests.  Holding the current on the model would
    # leave the voltage to a load it cannot carry (1.47 V low, worse than
    # the LQR alone's 0.69): the design holds the voltage with a following
    # integral and the current goes where the load needs it
    design, adaptive, alone, offset, offset_alone = buck_trial()
    assert design.follow == (1,)
    assert design.following_integral is not None
    lines = str(design).splitlines()
    assert any(line.startswith("follow: x[1], behind the control's chain "
                               "x[0]: held there by a following integral")
               for line in lines)
    assert abs(offset) < 1e-4 and abs(offset_alone) > 0.5
    assert adaptive[1] < 0.01 * alone[1]
    assert adaptive[0] <= 1.01 * alone[0]   # the current: as the load needs
    # asked for, the same
    design, given, _, offset, _ = buck_trial(follow=[1])
    assert design.following_integral is not None and abs(offset) < 1e-4
    np.testing.assert_allclose(given, adaptive, rtol=1e-6)


def held_command():
    """x' = -x + u (the plant 0.1 more) under an LQR, held at xd = 2, which
    needs u = 2: plant, model, controller, T and U."""
    def model(t, x, u, p):
        return -x + u
    plant = ct.nlsys(lambda t, x, u, p: model(t, x, u, p) + 0.1, None,
                     states=['x[0]'], inputs=['u[0]'], outputs=['x[0]'],
                     name='plant')
    nominal = ct.nlsys(model, None, states=['xn[0]'], inputs=['un[0]'],
                       outputs=['xn[0]'], name='nominal_model')
    K, _, _ = ct.lqr(nominal.linearize([0.0], [0.0]), 100.0, 1.0)
    ctrl, _ = ct.create_statefbk_iosystem(nominal, K)
    T = np.linspace(0, 10, 1001)
    U = [2 * np.ones_like(T), 2 * np.ones_like(T)]      # xd, its trim ud
    return plant, nominal, ctrl, T, U


def test_the_limits_warning_says_when_the_held_command_needs_more():
    # beyond limits of 1.5 the command itself cannot be held, which the
    # warning says; with limits of 3 only the LQR's first kick passes
    # them, and it says no more
    plant, nominal, ctrl, T, U = held_command()
    for limit, held in ((1.5, True), (3.0, False)):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter('always')
            nac.augment(plant, nominal, ctrl, [0.0], T, U,
                        input_limits=([-limit], [limit]))
        said = [str(w.message) for w in caught
                if str(w.message).startswith('input_limits:')]
        assert len(said) == 1
        assert ("at the end of the run it still asks for 2: the command "
                "held there needs more than the limits allow" in said[0]) \
            == held


def test_a_state_the_nominal_run_barely_moves_leaves_the_gain_rule_whole():
    # a PMSM speed loop on a ramp with the model's exact inverse dynamics
    # as ud: the d-axis current moves by 3e-5 A over the run, and in the
    # region's units its share swamped every mode's, so no mode seemed to
    # move the speed: K = 1 ("no linearisation") and a step of 0.025 s
    # against a 3.4e4 1/s mode.  Participation factors have no units
    Rs, L, psi, poles, J, B = 0.6, 1.4e-3, 0.12, 4, 1.1e-4, 1.0e-4

    def pmsm(t, x, u, p):
        return np.array([
            (u[0] - Rs * x[0] + poles * x[2] * L * x[1]) / L,
            (u[1] - Rs * x[1] - poles * x[2] * L * x[0]
             - poles * x[2] * psi) / L,
            (1.5 * poles * psi * x[1] - B * x[2]) / J])
    names = lambda s: [f"{s}[{i}]" for i in range(3)]     # noqa: E731
    model = ct.nlsys(pmsm, None, states=names('xn'), inputs=['un[0]', 'un[1]'],
                     outputs=names('xn'), name='nominal_model')
    plant = ct.nlsys(pmsm, None, states=names('x'), inputs=['u[0]', 'u[1]'],
                     outputs=names('x'), name='plant')
    w0, Cw = 200.0, np.array([[0.0, 0.0, 1.0]])
    iq0 = B * w0 / (1.5 * poles * psi)
    lin = model.linearize([0.0, iq0, w0], [-poles * w0 * L * iq0,
                                           Rs * iq0 + poles * w0 * psi])
    gain, _, closed = ct.lqr(lin, np.diag([1.0, 0.01, 0.01, 400.0]),
                             np.eye(2) / 48 ** 2, integral_action=Cw)
    ctrl, _ = ct.create_statefbk_iosystem(model, gain, integral_action=Cw)
    T = np.linspace(0, 0.2, 2001)
    tau = np.clip(T / 0.04, 0, 1)
    wd = w0 * (3 * tau ** 2 - 2 * tau ** 3)
    dwd = np.where(T < 0.04, w0 * 6 * tau * (1 - tau) / 0.04, 0.0)
    ddwd = np.where(T < 0.04, w0 * 6 * (1 - 2 * tau) / 0.04 ** 2, 0.0)
    iqd = (J * dwd + B * wd) / (1.5 * poles * psi)
    diqd = (J * ddwd + B * dwd) / (1.5 * poles * psi)
    U = [0 * T, iqd, wd, -poles * wd * L * iqd,
         Rs * iqd + L * diqd + poles * wd * psi]
    loop = nac.augment(plant, model, ctrl, [0.0] * 3, T, U,
                       following_integral=None)
    slowest, fastest = np.abs(closed.real).min(), np.abs(closed).max()
    assert loop.design.region.x_scale[0] < 1e-4         # the barely moved
    assert slowest <= loop.design.K <= fastest
    assert loop.design.step < 1 / fastest


def test_a_hedged_model_the_limits_hold_back_is_not_read_as_following():
    # under limits of 1.5 the hedged model gives up the held command, the
    # plant follows it, and the report had said "every state follows the
    # nominal model"; under limits of 3 the clip passes and it is clean
    plant, nominal, ctrl, T, U = held_command()
    reports = {}
    for limit in (1.5, 3.0):
        with warnings.catch_warnings():
            warnings.simplefilter('ignore', UserWarning)
            loop = nac.augment(plant, nominal, ctrl, [0.0], T, U,
                               input_limits=([-limit], [limit]))
            resp = nac.simulate(loop.sys, T, U, loop.initial_state([0.0]))
        reports[limit] = resp, loop
    resp, loop = reports[1.5]
    assert abs(nac.signal(resp, 'x[0]')[-1] - 2.0) > 0.3   # the plant falls short
    with pytest.warns(nac.FollowingWarning, match="held back by the limits"):
        report = nac.following_report(resp, loop)
    assert report.held_back and not report.ok and report.followed.all()
    assert "u[0] 100% of it" in report.problems[0]
    assert str(report).endswith("the limits held the hedged nominal model "
                                "back: the states follow it, not the "
                                "nominal loop's run")
    with warnings.catch_warnings():
        warnings.simplefilter('error', nac.FollowingWarning)
        clean = nac.following_report(*reports[3.0])
    assert clean.ok and not clean.held_back


def dc_motor(J, b, R, load):
    """A DC motor servo (Kt = Ke = 0.05, L = 1.5 mH) of inertia `J` kg m^2,
    friction `b` N m s, winding `R` ohm under a load torque `load` N m:
    angle, speed and current (rad, rad/s, A) under the voltage (V)."""
    def f(t, x, u, p):
        return np.array([x[1], (0.05 * x[2] - b * x[1] - load) / J,
                         (u[0] - R * x[2] - 0.05 * x[1]) / 1.5e-3])
    return f


@pytest.mark.slow
def test_a_state_left_to_the_plant_that_strays_more_than_alone_is_noted():
    # an integral LQR on the angle: augment holds the angle, the current is
    # left to the plant, whose heavier rotor and load need more of it than
    # the model's.  The note says so, with the two runs' figures
    names = lambda s: [f"{s}[{i}]" for i in range(3)]     # noqa: E731
    model = nac.compilable_system(
        dc_motor(2e-4, 1e-4, 1.2, 0.0), states=names('xn'), inputs=['un[0]'],
        outputs=names('xn'), name='nominal_model')
    plant = nac.compilable_system(
        dc_motor(3e-4, 3e-4, 1.5, 0.02), states=names('x'), inputs=['u[0]'],
        outputs=names('x'), name='plant')
    C = np.array([[1.0, 0.0, 0.0]])
    gain, _, _ = ct.lqr(model.linearize([0, 0, 0], [0]),
                        np.diag([100.0, 0.0, 0.0, 1000.0]), 1.0,
                        integral_action=C)
    pi, _ = ct.create_statefbk_iosystem(model, gain, integral_action=C)
    T = np.linspace(0, 0.5, 501)
    U = [np.where(T < 0.1, 0.0, 1.0), 0 * T, 0 * T, 0 * T]
    loop = nac.augment(plant, model, pi, [0, 0, 0], T, U)
    assert tuple(loop.design.follow) == (0,)
    resp = nac.simulate(loop.sys, T, U, loop.initial_state([0, 0, 0]))
    case = loop.nominal_case([0, 0, 0])
    alone = nac.simulate(case.sys, T, U, case.X0, step=loop.design.step)
    report = nac.following_report(resp, loop, baseline=alone)
    xn = nac.signals(resp, 'xn')
    ours = np.abs(nac.signal(resp, 'x[2]') - xn[2]).max()
    theirs = np.abs(nac.signal(alone, 'x[2]') - xn[2]).max()
    assert ours > theirs
    note, = [n for n in report.notes if n.startswith("x[2]")]
    assert f"over the whole run it strays {ours:.3g} from the model, " \
        f"against {theirs:.3g} under the nominal controller alone" in note


def crane(t, x, u, p):
    """A gantry crane: trolley position and speed, rope angle and rate (m,
    m/s, rad, rad/s) under the trolley force (N); ``p = [M, m, l, b, Fc]``,
    trolley and load masses (kg), rope length (m), viscous (N s/m) and
    Coulomb (N, smoothed at 0.05 m/s) friction."""
    M, m, length, b, coulomb = p[0], p[1], p[2], p[3], p[4]
    s, c = math.sin(x[2]), math.cos(x[2])
    push = u[0] - b * x[1] - coulomb * math.tanh(x[1] / 0.05) \
        + m * length * x[3] * x[3] * s
    den = M + m * s * s
    return np.array([x[1], (push + m * 9.81 * s * c) / den, x[3],
                     (-(M + m) * 9.81 * s - c * push) / (length * den)])


@pytest.mark.slow
def test_a_lightly_damped_nominal_loop_sets_K_between_its_decay_and_its_swing():
    # an industrial crane's LQR swings at 2.4 rad/s and decays at 0.5 1/s:
    # K = sqrt(0.5 x 2.4).  Pulled at the decay rate alone, its trolley
    # ended further off the model than under the LQR alone; at |lambda|,
    # the transient outgrew the LQR's.  Here the plant follows better than
    # under the LQR alone over the whole run and over the final window
    names = lambda s: [f"{s}[{i}]" for i in range(4)]     # noqa: E731
    nominal = nac.compilable_system(
        crane, params={'M': 1000.0, 'm': 5000.0, 'l': 10.0, 'b': 500.0,
                       'Fc': 0.0},
        states=names('xn'), inputs=['un[0]'], outputs=names('xn'),
        name='nominal_model')
    plant = nac.compilable_system(
        crane, params={'M': 1000.0, 'm': 8000.0, 'l': 12.0, 'b': 1000.0,
                       'Fc': 500.0},
        states=names('x'), inputs=['u[0]'], outputs=names('x'),
        name='plant')
    lin = nominal.linearize([0, 0, 0, 0], [0])
    gain, _, poles = ct.lqr(lin, np.diag([1.0, 1.0, 10.0, 1.0]), 1e-6)
    ctrl, _ = ct.create_statefbk_iosystem(nominal, gain)
    T = np.linspace(0, 60, 3001)
    U = [10 * np.ones_like(T), 0 * T, 0 * T, 0 * T, 0 * T]
    loop = nac.augment(plant, nominal, ctrl, [0, 0, 0, 0], T, U)
    swing = poles[np.argmax(np.abs(poles.real))]
    assert loop.design.K == pytest.approx(
        math.sqrt(abs(swing.real) * abs(swing)), rel=0.05)
    resp = nac.simulate(loop.sys, T, U, loop.initial_state([0, 0, 0, 0]))
    case = loop.nominal_case([0, 0, 0, 0])
    alone = nac.simulate(case.sys, T, U, case.X0, step=loop.design.step)
    report = nac.following_report(resp, loop, baseline=alone)
    assert report.ok and report.worse == ()
    ours, theirs = report.versus
    assert np.all(ours < theirs)

