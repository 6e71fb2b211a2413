"""Faults named by their cause: feedthrough, a g0 that
differentiation gets wrong, a failed control solve told apart by its cause,
initial states of the wrong length.

Small hand-built systems, not the paper examples.  Each test runs on the
compiled kernels (numba) and, under ``NEUROADAPT_NO_NUMBA=1``, on their
uncompiled twins.
"""


import warnings

import numpy as np
import pytest
import control as ct

import neuroadapt_ctrl as nac
from neuroadapt_ctrl.systems import _cases



def double_integrator(name, prefix, output=None, extra=None):
    """``x1' = x2, x2' = u`` (+ `extra`), outputs the state or `output`."""
    def update(t, x, u, p):
        rates = np.array([x[1], u[0]])
        return rates if extra is None else rates + extra(x, u)
    return ct.nlsys(update, output, states=[f'{prefix}[0]', f'{prefix}[1]'],
                    inputs=[f'{"u" if prefix == "x" else "un"}[0]'],
                    outputs=[f'{prefix}[0]', f'{prefix}[1]'], name=name)


def loop_on(plant, nominal=None, **options):
    nominal = nominal or double_integrator('nominal_model', 'xn')
    options.setdefault('slack', [[1.0], [0.0]])
    options.setdefault('on_failure', 'raise')     # these test its messages
    return nac.create_adaptive_loop(
        plant, nominal, nac.create_lqr_controller(nominal, Q=np.eye(2), R=1),
        nac.ChannelNetworks(nac.KroneckerBasis(x={0: 'trig'}), nstates=2),
        **options)


# --- 1. feedthrough, checked at several inputs -------------------------------

@pytest.mark.parametrize("output, where", [
    # y = x + [0, u]: equal to x at u = 0, the one probe checked before
    (lambda t, x, u, p: x + np.array([0.0, u[0]]), "feedthrough"),
    # y = x only where u = 0 or x is positive
    (lambda t, x, u, p: np.where(x > 0, x, x + u[0] ** 2), "feedthrough"),
    # y = x at the state probed first, x[1] mixed in elsewhere
    (lambda t, x, u, p: np.array([x[0], x[1] + (x[0] < 0) * x[0]]),
     r"x = \[-"),
])
def test_plant_output_is_checked_at_several_inputs(output, where):
    plant = double_integrator('plant', 'x', output=output)
    with pytest.raises(ct.ControlArgument,
                       match=r"plant: expected the outputs to be the state "
                       r"\(y = x\) at every state and input, got y = .*"
                       + where):
        loop_on(plant)


def test_nominal_model_feedthrough_is_named():
    nominal = double_integrator(
        'nominal_model', 'xn', output=lambda t, x, u, p: x + [u[0], 0.0])
    with pytest.raises(ct.ControlArgument,
                       match=r"nominal_model: expected the outputs to be the "
                       r"state .* \(feedthrough\)"):
        loop_on(double_integrator('plant', 'x'), nominal=nominal)


def test_state_output_function_that_returns_the_state_passes():
    plant = double_integrator('plant', 'x', output=lambda t, x, u, p: x.copy())
    loop = loop_on(plant)
    assert loop.plant.noutputs == 2


# --- 2. split_model's g0 at U = 0 --------------------------------------------

def known_model(drive):
    """``x1' = x2, x2' = -x1 + drive(u)``: the known model of the split."""
    return ct.nlsys(lambda t, x, u, p: np.array([x[1], -x[0] + drive(u[0])]),
                    None, states=2, inputs=1, name='known')


def deadzone(u, width=0.1):
    return np.sign(u) * max(abs(u) - width, 0.0)


@pytest.mark.parametrize("drive", [
    lambda u: np.clip(u, 0.0, 1.0),          # clipped at U = 0
    lambda u: 2.0 * abs(u),                  # a kink
    lambda u: u if u > 0 else 0.2 * u,       # two slopes
])
def test_split_model_refuses_a_kink_at_zero(drive):
    split = nac.split_model(known_model(drive), slack=[[1.0], [0.0]])
    with pytest.raises(ct.ControlArgument,
                       match=r"g0: split_model's central difference at U = 0 "
                       r"is no derivative .* input u\[0\] the forward "
                       r"difference is .* split_model\(sys, g0=\.\.\.\)"):
        split.check(0.0, np.array([0.3, -0.2]), {})


def test_split_model_deadzone_blames_g0_not_the_slack():
    split = nac.split_model(known_model(deadzone), slack=[[1.0], [0.0]])
    with pytest.raises(ct.ControlArgument,
                       match=r"g0: column 0 of g0\(X\) \(input u\[0\]\) is "
                       r"zero at X = .* whatever the slack matrix; "
                       r"split_model differentiated .* g0=\.\.\.\)"):
        split.check(0.0, np.array([0.3, -0.2]), {})


def test_a_state_that_takes_the_control_away_is_named_as_the_cause():
    # a valve: no flow once x[1] reaches the supply (1); below it, the
    # split is sound, and where the state took u's effect away the message
    # says so, and not a kink, which a clip at the same X would be
    def valve(t, x, u, p):
        return np.array([x[1], u[0] * np.sqrt(max(1.0 - x[1], 0.0))])
    split = nac.split_model(ct.nlsys(valve, None, states=2, inputs=1),
                            slack=[[1.0], [0.0]])
    split.check(0.0, np.array([0.3, 0.5]), {})
    with pytest.raises(ct.ControlArgument,
                       match=r"is zero at X = \[0.3 1.2\].*forward and "
                       r"backward differences agree there \(no clip or "
                       r"kink\).* at this X the state itself took u\[0\]'s "
                       r"effect away"):
        split.check(0.0, np.array([0.3, 1.2]), {})


def test_split_model_names_a_model_that_returns_nan_not_g0():
    split = nac.split_model(known_model(lambda u: np.nan * u),
                            slack=[[1.0], [0.0]])
    with pytest.raises(ct.ControlArgument, match=r"sys: the model's update "
                       r"function returned non-finite values .* the cause "
                       r"is that function, not g0"):
        split.check(0.0, np.array([0.3, -0.2]), {})


def test_split_model_deadzone_with_g0_given_is_accepted():
    split = nac.split_model(known_model(deadzone), slack=[[1.0], [0.0]],
                            g0=[[0.0], [1.0]])
    split.check(0.0, np.array([0.3, -0.2]), {})


def test_the_loop_blames_g0_at_the_initial_state():
    nominal = ct.nlsys(
        lambda t, x, u, p: np.array([x[1], np.clip(u[0], 0.0, 1.0)]), None,
        states=['xn[0]', 'xn[1]'], inputs=['un[0]'],
        outputs=['xn[0]', 'xn[1]'], name='nominal_model')
    loop = nac.create_adaptive_loop(
        double_integrator('plant', 'x'), nominal,
        ct.nlsys(None, lambda t, x, u, p: [-u[0] - u[1]],
                 inputs=['xn[0]', 'xn[1]'], outputs=['un[0]'], name='nc'),
        nac.ChannelNetworks(nac.KroneckerBasis(x={0: 'trig'}), nstates=2),
        slack=[[1.0], [0.0]])
    with pytest.raises(ct.ControlArgument, match=r"g0: split_model's central"):
        loop.initial_state([1.0, 0.0])


@pytest.mark.parametrize("drive", [
    np.tanh, np.sin, lambda u: np.exp(5 * u), lambda u: 30 * u + 20 * u ** 2,
    lambda u: 1e6 * u,
])
def test_split_model_smooth_models_pass(drive):
    split = nac.split_model(known_model(drive), slack=[[1.0], [0.0]])
    for x in ([0.0, 0.0], [0.3, -0.2], [5.0, 40.0]):
        split.check(0.0, np.array(x), {})


def test_square_singular_g0_names_g0():
    split = nac.ModelSplit(lambda t, x, p: np.zeros(2),
                           lambda t, x, p: np.array([[x[0], 0.0], [0.0, 1.0]]),
                           2, 2)
    with pytest.raises(ct.ControlArgument,
                       match=r"g0: column 0 of g0\(X\) \(input u\[0\]\) is "
                       r"zero at X = \[0. 1.\].*the g0 given is zero there"):
        split.check(0.0, np.array([0.0, 1.0]), {})
    split2 = nac.ModelSplit(lambda t, x, p: np.zeros(2),
                            [[1.0, 2.0], [2.0, 4.0]], 2, 2)
    with pytest.raises(ct.ControlArgument,
                       match=r"g0: G = \[g0\(X\) C\(X\)\] is singular .*"
                       r"g0\(X\) must be invertible"):
        split2.check(0.0, np.zeros(2), {})


# --- 3. a failed control solve, told apart by its cause -----------------------

RK4 = dict(solve_ivp_method=nac.RK4, solve_ivp_kwargs={'step': 0.01})
SQUARE = nac.ModelSplit(lambda t, x, p: np.zeros(1), [[1.0]], 1, 1)


def scalar(name, prefix, extra=None):
    """``x' = u`` (+ `extra(x)`), outputs its state."""
    control = 'u' if prefix == 'x' else 'un'
    return ct.nlsys(
        (lambda t, x, u, p: u + extra(x)) if extra else (lambda t, x, u, p: u),
        None, states=[f'{prefix}[0]'], inputs=[f'{control}[0]'],
        outputs=[f'{prefix}[0]'], name=name)


def scalar_loop(basis, extra=None, **options):
    """A scalar loop: model ``x' = u``, nominal control ``un = -xn``."""
    options.setdefault('on_failure', 'raise')     # these test its messages
    return nac.create_adaptive_loop(
        scalar('plant', 'x', extra), scalar('nominal_model', 'xn'),
        ct.nlsys(None, lambda t, x, u, p: -u, inputs=['xn[0]'],
                 outputs=['un[0]'], name='nc'),
        nac.ChannelNetworks([basis]), split=SQUARE, **options)


def simulate(loop, fused, x0, tfinal, **initial):
    sys = nac.fuse(loop.sys) if fused else loop.diagram
    return ct.input_output_response(
        sys, np.arange(0, tfinal, 0.01), 0, loop.initial_state(x0, **initial),
        **RK4)


@pytest.mark.parametrize("fused", [False, True])
def test_a_map_that_does_not_contract_is_named(fused):
    # dhat = 3 sin(u): V -> H - 3 sin V has slope up to 3 at a state (x = 1)
    # that is not moving; gamma ~ 0 keeps the weights where they start
    loop = scalar_loop(nac.KroneckerBasis(u={0: 'trig'}), gamma=1e-9)
    with pytest.raises(nac.ControlSolveError,
                       match=r"at t = 0, X = \[1\.\]: the control solve did "
                       r"not converge: the map V -> G\^-1 \(H - dhat\(V\)\) "
                       r"does not contract at this state \(rate estimate "
                       r"[1-9][.\d]* >= 1, .*raising nac_maxiter cannot help: "
                       r"solver='newton'"):
        simulate(loop, fused, [1.0], 1.0, W0=[0.0, 3.0, 0.0])
    # the first remedy works: the (damped) Newton solve converges there
    newton = scalar_loop(nac.KroneckerBasis(u={0: 'trig'}), gamma=1e-9,
                         solver='newton')
    resp = simulate(newton, fused, [1.0], 1.0, W0=[0.0, 3.0, 0.0])
    assert np.all(nac.signal(resp, 'solver_status') == 0)


@pytest.mark.parametrize("fused", [False, True])
def test_a_diverging_loop_is_named(fused):
    # x' = u + 3 x^2 blows up in finite time; bounded trig networks cannot
    # hold it, and the solve fails as the weights grow
    loop = scalar_loop(nac.KroneckerBasis(x={0: 'trig'}, u={0: 'trig'}),
                       extra=lambda x: 3 * x ** 2, gamma=1.0)
    with pytest.raises(nac.ControlSolveError,
                       match=r"X = \[\d{2,}\.\d+\]: the control solve did not "
                       r"converge: the loop is diverging \(\|X\| went from "
                       r"[\d.]+ at t = [\d.]+ to \d{2,}[.\d]* "
                       r"\(\|X\(0\)\| = 1\), the residual to .*raising "
                       r"nac_maxiter only moves the failure later"):
        simulate(loop, fused, [1.0], 2.0)


def test_a_slow_contraction_advises_maxiter():
    # tol 1e-14 in one iteration of a contracting map: maxiter is the cure
    loop = scalar_loop(nac.KroneckerBasis(u={0: 'trig'}), maxiter=2,
                       tol=1e-14)
    with pytest.raises(nac.ControlSolveError,
                       match=r"did not converge within nac_maxiter iterations, "
                       r"though the map contracts \(rate estimate 0\.\d+ < 1"
                       r".*raise nac_maxiter"):
        simulate(loop, False, [1.0], 1.0, W0=[0.0, 0.3, 0.0])
    # and raising it cures it
    loop = scalar_loop(nac.KroneckerBasis(u={0: 'trig'}), maxiter=50,
                       tol=1e-14)
    resp = simulate(loop, False, [1.0], 1.0, W0=[0.0, 0.3, 0.0])
    assert np.all(nac.signal(resp, 'solver_status') == 0)


def test_a_slowly_contracting_map_advises_newton():
    # dhat = 0.7 sin(u): rate about 0.7, each iteration gains little, and
    # growing weights would raise it; Newton is the cure, not maxiter
    loop = scalar_loop(nac.KroneckerBasis(u={0: 'trig'}), maxiter=5,
                       tol=1e-14)
    with pytest.raises(nac.ControlSolveError,
                       match=r"the map contracts slowly \(rate estimate "
                       r"0\.[5-8]\d*, .*solver='newton'") as info:
        simulate(loop, False, [0.01], 1.0, W0=[0.0, 0.7, 0.0])
    assert 'slack' not in str(info.value)       # a square system has none
    newton = scalar_loop(nac.KroneckerBasis(u={0: 'trig'}), maxiter=5,
                         tol=1e-14, solver='newton')
    resp = simulate(newton, False, [0.01], 1.0, W0=[0.0, 0.7, 0.0])
    assert np.all(np.isfinite(resp.states))


def test_a_barely_contracting_map_advises_bounding_the_weights():
    # dhat = 0.99 sin(u): the map's rate is 0.99 cos(u) near u = 0, so
    # more iterations barely help; the advice names the weight laws
    loop = scalar_loop(nac.KroneckerBasis(u={0: 'trig'}), maxiter=5,
                       tol=1e-14)
    with pytest.raises(nac.ControlSolveError,
                       match=r"the map barely contracts \(rate estimate "
                       r"0\.9\d+, near 1.*solver='newton' \(quadratic"):
        simulate(loop, False, [0.01], 1.0, W0=[0.0, 0.99, 0.0])
    # and the first advice works: Newton solves it with the same budget
    newton = scalar_loop(nac.KroneckerBasis(u={0: 'trig'}), maxiter=5,
                         tol=1e-14, solver='newton')
    resp = simulate(newton, False, [0.01], 1.0, W0=[0.0, 0.99, 0.0])
    assert np.all(np.isfinite(resp.states))


@pytest.mark.parametrize("fused", [False, True])
def test_g_becoming_ill_conditioned_is_named(fused):
    # C(X) = [max(x1 - 0.5, 0), 1]: G = [[0, c], [1, 1]] singular once
    # x1 < 0.5, which the double integrator under LQR reaches from x1 = 1
    def slack(t, x, p):
        return np.array([[max(x[0] - 0.5, 0.0)], [1.0]])
    loop = loop_on(double_integrator('plant', 'x'), slack=slack)
    with pytest.raises(nac.ControlSolveError,
                       match=r"at t = 1\.\d+, X = \[ ?0\.4\d+ .*\]: G became "
                       r"ill-conditioned along the trajectory: slack: G = "
                       r"\[g0\(X\) C\(X\)\] is singular or badly conditioned "
                       r".*\(1-norm condition number inf, rows and columns "
                       r"equilibrated, at least 1e\+12\); choose C"):
        simulate(loop, fused, [1.0, 0.0], 5.0)


def test_g0_losing_a_column_during_the_run_names_g0():
    # g0(X) = [0, x1 - 0.5]: its column vanishes as x1 passes 0.5
    split = nac.ModelSplit(
        lambda t, x, p: np.array([x[1], 0.0]),
        lambda t, x, p: np.array([[0.0], [max(x[0] - 0.5, 0.0)]]), 2, 1,
        slack=[[1.0], [0.0]])
    nominal = double_integrator('nominal_model', 'xn')
    loop = nac.create_adaptive_loop(
        double_integrator('plant', 'x'), nominal,
        nac.create_lqr_controller(nominal, Q=np.eye(2), R=1),
        nac.ChannelNetworks(nac.KroneckerBasis(x={0: 'trig'}), nstates=2),
        split=split, on_failure='raise')
    with pytest.raises(nac.ControlSolveError,
                       match=r"G became ill-conditioned along the trajectory: "
                       r"g0: column 0 of g0\(X\) \(input u\[0\]\) is zero"):
        simulate(loop, False, [1.0, 0.0], 5.0)


def test_the_history_starts_again_with_each_run():
    loop = scalar_loop(nac.KroneckerBasis(u={0: 'trig'}), gamma=1e-9)
    update = loop.approximate.updfcn
    ct.input_output_response(loop.sys, np.arange(0, 0.5, 0.01), 0,
                             loop.initial_state([1.0]), **RK4)
    assert update.history.first[0] == 0 and update.history.count > 10
    ct.input_output_response(loop.sys, np.arange(0, 0.05, 0.01), 0,
                             loop.initial_state([1.0]), **RK4)
    assert update.history.count < 12 and update.history.first[0] == 0


# --- 4. initial states of the wrong length ------------------------------------

def decay_system():
    return ct.nlsys(lambda t, x, u, p: -x, None, states=2, inputs=0,
                    outputs=2, name='decay')


@pytest.mark.parametrize("X0, got", [
    ([1.0], r"shape \(1,\)"), ([1.0, 0.0, 0.0], r"shape \(3,\)"),
    (np.ones((2, 1)), r"shape \(2, 1\)"), (1.0, r"shape \(\)"),
])
def test_case_refuses_an_initial_state_of_the_wrong_length(X0, got):
    with pytest.raises(ct.ControlDimension,
                       match=r"X0: expected 2 initial states \(one per state "
                       r"of 'decay'\), got " + got + r".*pad a short one"):
        _cases.Case(decay_system(), X0)


def test_case_refuses_a_non_system():
    with pytest.raises(ct.ControlArgument,
                       match="sys: expected an InputOutputSystem"):
        _cases.Case("decay", [1.0, 0.0])


def test_python_control_pads_what_the_library_refuses():
    # the behaviour documented in docs/failure_modes.rst (python-control 0.10)
    sys = decay_system()
    with warnings.catch_warnings():
        warnings.simplefilter('error')      # last value zero: no warning
        resp = ct.input_output_response(sys, [0, 1], 0, [0.0])
    assert resp.states.shape == (2, 2)
    with pytest.warns(UserWarning, match="X0 too short; padding with zeros"):
        resp = ct.input_output_response(sys, [0, 1], 0, [1.0])
    np.testing.assert_allclose(resp.states[:, 0], [1.0, 0.0])


class ShortCase:
    """A build result that is not a Case: its X0 is checked by the sweep."""

    def __init__(self, k=1.0):
        self.sys, self.X0 = decay_system(), [k]


def test_sweep_refuses_a_short_initial_state_in_its_row():
    with pytest.warns(RuntimeWarning, match="all 1 runs failed"):
        result = nac.sweep(ShortCase, {'k': [1.0]}, {}, np.linspace(0, 1, 3))
    assert result.table['status'][0] == 'failed'
    assert result.table['reason'][0].startswith(
        "ControlDimension: case.X0: expected 2 initial states")


def test_loop_initial_state_names_each_argument():
    loop = scalar_loop(nac.KroneckerBasis(u={0: 'trig'}))
    for kwargs, name in [({'xd0': [1.0, 2.0]}, 'xd0'),
                         ({'xa0': []}, 'xa0'), ({'W0': [0.0]}, 'W0')]:
        with pytest.raises(ct.ControlDimension, match=rf"{name}: expected "
                           r"shape \("):
            loop.initial_state([1.0], **kwargs)
    with pytest.raises(ct.ControlDimension, match=r"x0: expected shape \(1,\)"):
        loop.initial_state([1.0, 0.0])


@pytest.mark.parametrize("helper", [
    lambda model: nac.create_lqr_controller(model, Q=np.eye(2), R=1.0),
    lambda model: nac.create_dynamic_inversion_controller(model, [0], [1]),
])
def test_nominal_controller_helpers_check_the_model_outputs_the_state(helper):
    # state feedback on y = x + [0, u] would feed back the input
    model = double_integrator('nominal_model', 'xn',
                              output=lambda t, x, u, p: x + [0.0, u[0]])
    with pytest.raises(ct.ControlArgument,
                       match=r"nominal_model: expected the outputs to be the "
                       r"state \(y = x\) .*\(feedthrough\)"):
        helper(model)


def test_a_failed_newton_solve_is_told_in_newtons_words():
    # dhat = 3 sin(u) with one Newton step allowed and no tolerance
    loop = scalar_loop(nac.KroneckerBasis(u={0: 'trig'}), gamma=1e-9,
                       solver='newton', maxiter=1, tol=1e-15)
    with pytest.raises(nac.ControlSolveError,
                       match=r"the Newton solve did not converge within "
                       r"nac_maxiter steps") as info:
        simulate(loop, False, [1.0], 1.0, W0=[0.0, 3.0, 0.0])
    text = str(info.value)
    assert "solver='newton'" not in text and 'contract' not in text


def test_divergence_is_judged_by_ratios_not_units():
    # the same blow-up in metres and in micrometres reads the same
    history = [nac.solver.SolveHistory(1) for _ in range(2)]
    for scale, h in zip((1.0, 1e-6), history):
        for k in range(20):
            h.record(0.01 * k, np.array([0.5 * scale * 1.3 ** k]), 1e-9)
    texts = [nac.solver.growth(h, 0.2, np.array([0.5 * s * 1.3 ** 20]), 1.0)
             for s, h in zip((1.0, 1e-6), history)]
    assert texts[0][0] and texts[1][0]
    # a state that settles is no divergence, whatever its size
    calm = nac.solver.SolveHistory(1)
    for k in range(20):
        calm.record(0.01 * k, np.array([1e6 * (2 - 0.9 ** k)]), 1e-9)
    assert not nac.solver.growth(calm, 0.2, np.array([1e6 * 1.9]), 1.0)[0]
