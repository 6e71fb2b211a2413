"""Each block against hand-computed dynamics and outputs."""

import numpy as np
import pytest
import control as ct

import neuroadapt_ctrl as nac
from neuroadapt_ctrl.systems import van_der_pol as vdp


# --- networks -------------------------------------------------------------

def test_networks_output_is_weights_times_basis():
    b0 = nac.KroneckerBasis(x={0: 'trig'}, us={0: 'sin'})
    b1 = nac.KroneckerBasis(x={1: 'sin'})
    nets = nac.ChannelNetworks([b0, b1])
    assert nets.nweights == 6 + 2
    W = np.arange(1.0, 9.0)
    x, us = np.array([0.3, -0.7]), np.array([0.2])
    expected = [W[:6] @ np.kron([1, np.sin(0.3), np.cos(0.3)],
                                [1, np.sin(0.2)]),
                W[6:] @ [1, np.sin(-0.7)]]
    np.testing.assert_allclose(nets.output(W, x, None, us), expected)
    # the solver's folded form gives the same
    folded = nets.at_state(W, x)
    np.testing.assert_allclose(nets.output_folded(folded, us, 0), expected)
    pieces = nets.split(W)
    np.testing.assert_array_equal(pieces[1], [7.0, 8.0])


def test_networks_split_time_history():
    nets = nac.ChannelNetworks(nac.KroneckerBasis(x={0: 'sin'}), nstates=2)
    history = np.arange(12.0).reshape(4, 3)
    first, second = nets.split(history)
    assert first.shape == (2, 3) and second.shape == (2, 3)
    np.testing.assert_array_equal(second, history[2:])


@pytest.mark.parametrize("args, error, match", [
    (([nac.TrigFactor()],), ct.ControlArgument,
     r"bases\[0\]: expected a KroneckerBasis or None"),
    ((nac.KroneckerBasis(x={0: 'sin'}),), ct.ControlArgument,
     "nstates: expected the number of channels"),
    (([None], 2), ct.ControlDimension, "bases: expected 2 entries"),
    (([],), ct.ControlArgument, "bases: expected at least one channel"),
    ((3,), ct.ControlArgument, "bases: expected a list"),
])
def test_networks_bad_arguments(args, error, match):
    with pytest.raises(error, match=match):
        nac.ChannelNetworks(*args)


def test_networks_wrong_weight_length():
    nets = nac.ChannelNetworks([nac.KroneckerBasis(x={0: 'sin'})])
    with pytest.raises(ct.ControlDimension, match="W: expected 2 weights"):
        nets.split(np.zeros(3))


# --- model split ----------------------------------------------------------

def pendulum_like():
    """x0' = x1, x1' = sin x0 + 3 tanh(u): non-affine in u."""
    return ct.nlsys(lambda t, x, u, p: [x[1], np.sin(x[0]) + 3 * np.tanh(u[0])],
                    None, states=2, inputs=1)


def test_split_model_matches_analytic_split():
    split = nac.split_model(pendulum_like(), slack=[[1.0], [0.0]])
    x = np.array([0.4, -0.3])
    np.testing.assert_allclose(split.f0(0, x, {}), [-0.3, np.sin(0.4)])
    np.testing.assert_allclose(split.g0(0, x, {}), [[0.0], [3.0]], atol=1e-9)
    np.testing.assert_allclose(split.G(0, x, {}), [[0.0, 1.0], [3.0, 0.0]],
                               atol=1e-9)
    u = np.array([0.8])
    np.testing.assert_allclose(split.residual(0, x, u, {}),
                               [0.0, 3 * (np.tanh(0.8) - 0.8)], atol=1e-9)
    assert split.nslack == 1 and not split.G_is_constant


def test_split_model_uses_given_g0_and_params():
    sys = ct.nlsys(lambda t, x, u, p: [p['b'] * u[0]], None, states=1,
                   inputs=1, params={'b': 2.0})
    split = nac.split_model(sys, g0=[[5.0]])
    assert split.g0(0, [0.0], {})[0, 0] == 5.0
    assert split.f(0, [0.0], [1.0], {'b': 3.0})[0] == 3.0
    assert split.f(0, [0.0], [1.0], {})[0] == 2.0


def test_split_model_at_an_operating_input_with_a_given_g0_matrix():
    # f0 = f(X, U0) - g0 U0 with the matrix given: the drift calls it
    sys = ct.nlsys(lambda t, x, u, p: [-x[0] + 2.0 * u[0] + u[0] ** 2], None,
                   states=1, inputs=1)
    split = nac.split_model(sys, g0=[[4.0]], u0=[1.0])
    assert split.G_is_constant
    np.testing.assert_allclose(split.f0(0, [0.5], {}), [-0.5 + 3.0 - 4.0])
    np.testing.assert_allclose(split.f0(0, [0.5], {}) + split.g0(
        0, [0.5], {}) @ [1.0], sys.updfcn(0, [0.5], [1.0], {}))


def test_control_case_detects_the_four_cases():
    square = nac.ModelSplit(lambda t, x, p: x, np.eye(2), 2, 2)
    slack = nac.ModelSplit(lambda t, x, p: x, [[0.0], [1.0]], 2, 1,
                           slack=[[1.0], [0.0]])
    state = nac.ChannelNetworks(nac.KroneckerBasis(x={0: 'trig'}), 2)
    with_u = nac.ChannelNetworks(nac.KroneckerBasis(x={0: 'trig'}, u={0: 'sin'}), 2)
    with_us = nac.ChannelNetworks(nac.KroneckerBasis(us={0: 'sin'}), 2)
    assert nac.control_case(square, state) == {
        'square': True, 'depends_on_u': False, 'depends_on_slack': False,
        'iterative': False}
    assert nac.control_case(square, with_u)['iterative']
    case = nac.control_case(slack, with_us)
    assert not case['square'] and case['depends_on_slack'] and case['iterative']


@pytest.mark.parametrize("kwargs, error, match", [
    (dict(g0=np.ones((2, 3)), nstates=2, ninputs=3, slack=[[1.0], [0.0]]),
     ct.ControlArgument, "slack: expected None for an over-actuated system"),
    (dict(g0=np.ones((3, 2)), nstates=2, ninputs=3), ct.ControlDimension,
     r"g0: expected shape \(2, 3\)"),
    (dict(g0=[[0.0], [1.0]], nstates=2, ninputs=1), ct.ControlArgument,
     r"slack: expected a \(2, 1\) slack matrix"),
    (dict(g0=np.eye(2), nstates=2, ninputs=2, slack=[[1.0], [0.0]]),
     ct.ControlArgument, "slack: expected None for a square system"),
    (dict(g0=[[0.0], [1.0]], nstates=2, ninputs=1, slack=[[1.0, 0.0]]),
     ct.ControlDimension, r"slack: expected shape \(2, 1\)"),
    (dict(g0=[[0.0, 1.0]], nstates=2, ninputs=1, slack=[[1.0], [0.0]]),
     ct.ControlDimension, r"g0: expected shape \(2, 1\)"),
    (dict(g0=[[np.inf], [1.0]], nstates=2, ninputs=1, slack=[[1.0], [0.0]]),
     ct.ControlArgument, "g0: expected finite values"),
    (dict(g0=np.eye(2), nstates=0, ninputs=2), ct.ControlArgument,
     "nstates: expected a positive integer"),
    (dict(g0=np.eye(2), nstates=2, ninputs=2, f=3), ct.ControlArgument,
     "f: expected a callable"),
])
def test_model_split_bad_arguments(kwargs, error, match):
    with pytest.raises(error, match=match):
        nac.ModelSplit(lambda t, x, p: np.zeros(2), **kwargs)


def test_model_split_f0_not_callable():
    with pytest.raises(ct.ControlArgument, match="f0: expected a callable"):
        nac.ModelSplit(np.zeros(2), np.eye(2), 2, 2)


def test_model_split_check_singular_and_sizes():
    singular = nac.ModelSplit(lambda t, x, p: np.zeros(2), [[1.0], [1.0]], 2,
                              1, slack=[[2.0], [2.0]])
    with pytest.raises(ct.ControlArgument, match="singular or badly conditioned"):
        singular.check(0, np.zeros(2), {})
    wrong_f0 = nac.ModelSplit(lambda t, x, p: np.zeros(3), np.eye(2), 2, 2)
    with pytest.raises(ct.ControlDimension,
                       match=r"f0\(t, x, params\): expected shape \(2,\)"):
        wrong_f0.check(0, np.zeros(2), {})
    with pytest.raises(ct.ControlArgument, match="residual needs the full"):
        wrong_f0.residual(0, np.zeros(2), np.zeros(2), {})


def test_split_model_rejects_non_systems():
    with pytest.raises(ct.ControlArgument, match="sys: expected a continuous"):
        nac.split_model(ct.tf([1], [1, 1]))
    with pytest.raises(ct.ControlArgument, match="eps: expected a positive"):
        nac.split_model(pendulum_like(), eps=0.0, slack=[[1.0], [0.0]])


# --- adaptive law ---------------------------------------------------------

def test_adaptive_law_dynamics_by_hand():
    basis = nac.KroneckerBasis(x={0: 'sin'}, us={0: 'sin'})
    nets = nac.ChannelNetworks([basis, None])
    law = nac.create_adaptive_law(nets, ninputs=1, nslack=1, gamma=[2.0, 9.0],
                                  sigma=0.1)
    W = np.array([1.0, 2.0, 3.0, 4.0])
    x, xa, u, us = [0.5, 0.0], [0.2, 7.0], [9.0], [0.3]
    phi = np.kron([1, np.sin(0.5)], [1, np.sin(0.3)])
    expected = 2.0 * 0.3 * phi - 2.0 * 0.1 * W
    np.testing.assert_allclose(law.dynamics(0, W, x + xa + u + us), expected)
    np.testing.assert_allclose(law.output(0, W, x + xa + u + us), W)
    # learning rate and leakage from params
    np.testing.assert_allclose(
        law.dynamics(0, W, x + xa + u + us,
                     params={'nac_gamma': 1.0, 'nac_sigma': 0.0}),
        0.3 * phi)


@pytest.mark.parametrize("kwargs, error, match", [
    ({'gamma': 0.0}, ct.ControlArgument, "gamma: expected positive values"),
    ({'gamma': [1.0, 2.0, 3.0]}, ct.ControlDimension,
     "gamma: expected a scalar or a vector of length 2"),
    ({'sigma': -1e-3}, ct.ControlArgument, "sigma: expected non-negative"),
    ({'sigma': 'big'}, ct.ControlArgument, "sigma: expected a numeric array"),
])
def test_adaptive_law_bad_arguments(kwargs, error, match):
    nets = nac.ChannelNetworks(nac.KroneckerBasis(x={0: 'sin'}), 2)
    with pytest.raises(error, match=match):
        nac.create_adaptive_law(nets, ninputs=1, nslack=1, **kwargs)


def test_adaptive_law_basis_needs_slack():
    nets = nac.ChannelNetworks(nac.KroneckerBasis(us={0: 'sin'}), 2)
    with pytest.raises(ct.ControlDimension, match="us index 0 out of range"):
        nac.create_adaptive_law(nets, ninputs=2, nslack=0)


# --- approximate system ---------------------------------------------------

def vdp_split():
    return nac.split_model(vdp.create_nominal_model(), slack=vdp.SLACK)


def test_approximate_system_van_der_pol_by_hand():
    approx = nac.create_approximate_system(vdp_split())
    x, xa, u, us, dhat = [1.0, 2.0], [0.5, -1.0], [0.3], [0.1], [0.2, -0.4]
    # f0 = [x2, (1 - x1^2) x2 - x1] = [2, -1]; g0 u = [0, 6 * 0.3]
    # C us = [-1, 1]; x - xa = [0.5, 3]
    expected = np.array([2 - 1 + 0.2 + 0.5, -1 + 1.8 + 1 - 0.4 + 3])
    np.testing.assert_allclose(
        approx.dynamics(0, xa, x + u + us + dhat + [0, 0, 0]), expected,
        rtol=1e-8)


def test_approximate_system_keeps_residual():
    split = nac.split_model(pendulum_like(), slack=[[1.0], [0.0]])
    affine = nac.create_approximate_system(split)
    full = nac.create_approximate_system(split, keep_residual=True)
    inputs = [0.4, -0.3, 0.8, 0.0, 0.0, 0.0, 0, 0, 0]
    diff = full.dynamics(0, [0.4, -0.3], inputs) - \
        affine.dynamics(0, [0.4, -0.3], inputs)
    np.testing.assert_allclose(diff, [0.0, 3 * (np.tanh(0.8) - 0.8)],
                               atol=1e-8)


@pytest.mark.parametrize("status, match", [
    (nac.SolverStatus.NOT_CONVERGED,
     r"at t = 1.5, X = \[1. 2.\]: the control solve did not converge"),
    (nac.SolverStatus.SINGULAR,
     r"at t = 1.5, .*: G = \[g0\(X\) C\(X\)\] is singular"),
])
def test_approximate_system_failure_policy(status, match):
    inputs = [1.0, 2.0, 0.3, 0.1, 0.0, 0.0, int(status), 1e-3, 0.5]
    strict = nac.create_approximate_system(vdp_split(), on_failure='raise')
    with pytest.raises(nac.ControlSolveError, match=match):
        strict.dynamics(1.5, [0.0, 0.0], inputs)
    warn = nac.create_approximate_system(vdp_split(), on_failure='warn')
    with pytest.warns(RuntimeWarning, match=match):
        warn.dynamics(1.5, [0.0, 0.0], inputs)
    for policy in ('ignore', 'fallback'):     # the default: no word here
        quiet = nac.create_approximate_system(vdp_split(), on_failure=policy)
        assert np.all(np.isfinite(quiet.dynamics(1.5, [0.0, 0.0], inputs)))


@pytest.mark.parametrize("policy", ['raise', 'warn', 'ignore', 'fallback'])
def test_non_finite_input_raises_under_every_policy(policy):
    inputs = [1.0, 2.0, 0.3, 0.1, 0.0, 0.0, int(nac.SolverStatus.NONFINITE),
              0, 0]
    approx = nac.create_approximate_system(vdp_split(), on_failure=policy)
    with pytest.raises(nac.ControlSolveError,
                       match="non-finite value reached the controller"):
        approx.dynamics(1.5, [0.0, 0.0], inputs)


def test_approximate_system_bad_arguments():
    with pytest.raises(ct.ControlArgument, match="on_failure: expected one of"):
        nac.create_approximate_system(vdp_split(), on_failure='retry')
    with pytest.raises(ct.ControlArgument, match="split: expected a ModelSplit"):
        nac.create_approximate_system(vdp.create_nominal_model())
    square = nac.ModelSplit(lambda t, x, p: x, np.eye(2), 2, 2)
    with pytest.raises(ct.ControlArgument, match="keep_residual: needs"):
        nac.create_approximate_system(square, keep_residual=True)


# --- controller on the paper's Van der Pol, by hand ------------------------

def test_controller_van_der_pol_by_hand():
    nominal = vdp.create_nominal_model()
    nets = vdp.create_networks()
    ctrl = nac.create_model_following_controller(nominal, vdp_split(), nets,
                                                 K=1.0)
    x, xa, xd, ud = np.array([1.0, 2.0]), np.array([0.5, 1.0]), \
        np.array([0.0, 1.0]), np.array([0.5])
    y = ctrl.output(0, [], np.concatenate([x, xa, xd, ud,
                                           np.zeros(nets.nweights)]))
    # W = 0: G V = H, H = f*(xd, ud) - (xa - xd) - (x - xa) - f0(x)
    fstar = np.array([1.0, 1.0 + 2 * 0.5])
    H = fstar - (xa - xd) - (x - xa) - np.array([2.0, -1.0])
    G = np.array([[0.0, -10.0], [6.0, 10.0]])
    # V = [0, 0.2]: the zero comes out exact or as rounding noise (0.0 here,
    # -1.85e-17 on another machine), so an absolute tolerance at the scale
    # of H (|H| = 2)
    np.testing.assert_allclose(y[:2], np.linalg.solve(G, H), rtol=1e-8,
                               atol=1e-12 * np.abs(H).max())
    np.testing.assert_array_equal(y[2:4], [0.0, 0.0])


# --- nominal controller ---------------------------------------------------

def test_lqr_controller_van_der_pol_gain_by_hand():
    # A = [[0, 1], [-1, a]], B = [0, 1], Q = I, r = 1: Riccati by hand gives
    # p12 = sqrt(2) - 1 and p22 = a + sqrt(a^2 + 1 + 2 p12); K = [p12, p22]
    ctrl = vdp.create_nominal_controller(vdp.create_nominal_model())
    p12 = np.sqrt(2) - 1
    np.testing.assert_allclose(ctrl.lqr_gain,
                               [[p12, 1 + np.sqrt(2 + 2 * p12)]], rtol=1e-6)
    np.testing.assert_allclose(ctrl.output(0, [], [1.0, 0.0]), [-p12],
                               rtol=1e-6)
    assert ctrl.input_labels == ['xn[0]', 'xn[1]']
    assert ctrl.output_labels == ['un[0]']


def test_lqr_controller_bad_arguments():
    nominal = vdp.create_nominal_model()
    with pytest.raises(ct.ControlDimension, match=r"xeq: expected shape \(2,\)"):
        nac.create_lqr_controller(nominal, np.eye(2), 1, xeq=[0, 0, 0])
    with pytest.raises(ct.ControlDimension, match="inputs, outputs: expected 2"):
        nac.create_lqr_controller(nominal, np.eye(2), 1, inputs=['a'])
    with pytest.raises(ct.ControlArgument, match="nominal_model: expected a"):
        nac.create_lqr_controller(ct.tf([1], [1, 1]), 1, 1)


# --- analysis helpers -----------------------------------------------------

def test_signal_lookup_errors():
    sys = ct.nlsys(lambda t, x, u, p: -x, None, states=['x[0]'], inputs=0)
    resp = ct.input_output_response(sys, [0, 1], 0, [1.0])
    with pytest.raises(ct.ControlArgument, match="name: no signal 'z'"):
        nac.signal(resp, 'z')
    with pytest.raises(ct.ControlArgument, match="base: no signals 'z'"):
        nac.signals(resp, 'z')
    np.testing.assert_allclose(nac.signals(resp, 'x')[0], [1.0, np.exp(-1)],
                               rtol=1e-3)


# --- memoised static outputs ------------------------------------------------

def _static_blocks():
    from neuroadapt_ctrl.systems import double_pendulum as dp
    nominal = dp.create_nominal_model()
    di = dp.create_nominal_controller(nominal)
    lqr = vdp.paper_example().loop.nominal_controller
    ref = dp.create_reference()
    return [(di, np.r_[0.1, 0.2, 0.3, 0.4, 0.5, 0.5, 0.0, 0.0, -1.0, -1.0]),
            (lqr, np.array([0.3, -0.2])), (ref, np.zeros(0))]


@pytest.mark.parametrize("index", range(3))
def test_static_blocks_compute_once_per_input(index):
    block, u = _static_blocks()[index]
    params = dict(block.params)
    first = block.outfcn(0.25, np.zeros(0), u, params)
    # a repeat is the same read-only array, and equals a fresh evaluation
    assert block.outfcn(0.25, np.zeros(0), u.copy(), params) is first
    assert not first.flags.writeable
    with pytest.raises(ValueError, match="read-only"):
        first[0] = 1.0
    fresh = _static_blocks()[index][0].outfcn(0.25, np.zeros(0), u, params)
    np.testing.assert_array_equal(first, fresh)
    # a new time, input or params dict is computed again
    later = block.outfcn(0.5, np.zeros(0), u, params)
    assert later is not first
    if u.size:
        other = block.outfcn(0.5, np.zeros(0), u + 0.01, params)
        assert other is not later and np.any(other != later)
    assert block.outfcn(0.5, np.zeros(0), u, dict(params)) is not later
