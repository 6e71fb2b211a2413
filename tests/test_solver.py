"""The model-following controller's solve, in the paper's four cases.

Each case is a small system whose solution is known by hand or from an
independent root finder (scipy), and the controller block's outputs are
compared with it.
"""

import numpy as np
import pytest
import scipy.optimize
import control as ct

import neuroadapt_ctrl as nac
from neuroadapt_ctrl import SolverStatus


def integrator(n):
    """Nominal model xd' = ud (square) with n states."""
    return ct.nlsys(lambda t, x, u, p: u, None, states=n, inputs=n)


def chain():
    """Nominal model xd0' = 0, xd1' = ud (n = 2, m = 1)."""
    return ct.nlsys(lambda t, x, u, p: np.array([0.0, u[0]]), None,
                    states=2, inputs=1)


def zero_drift(n):
    return lambda t, x, p: np.zeros(n)


def run(ctrl, x, xa, xd, ud, W):
    """Controller outputs split into (V, dhat, iterations, residual, status)."""
    y = ctrl.output(0.0, [], np.concatenate([x, xa, xd, ud, W]))
    n = len(x)
    V, dhat = y[:n], y[n:2 * n]
    diag = dict(zip(ctrl.output_labels, y))
    return (V, dhat, int(diag['solver_iterations']), diag['solver_residual'],
            SolverStatus(int(diag['solver_status'])))


def test_square_affine_closed_form_by_hand():
    split = nac.ModelSplit(zero_drift(2), np.diag([1.0, 2.0]), 2, 2)
    nets = nac.ChannelNetworks([nac.KroneckerBasis(x={0: 'sin'}), None])
    ctrl = nac.create_model_following_controller(
        integrator(2), split, nets, K=[2.0, 3.0])
    x, xa, xd, ud = [0.5, -0.2], [0.4, -0.1], [0.1, 0.3], [1.0, 2.0]
    W = [0.2, 0.5]
    V, dhat, iterations, residual, status = run(ctrl, x, xa, xd, ud, W)
    # H = ud - K (xa - xd) - (x - xa) = [1 - 0.6 - 0.1, 2 + 1.2 + 0.1]
    d0 = 0.2 + 0.5 * np.sin(0.5)
    np.testing.assert_allclose(V, [0.3 - d0, 3.3 / 2], rtol=1e-13)
    # dhat[1] = 0 (no network on channel 1): rtol alone cannot hold a zero
    np.testing.assert_allclose(dhat, [d0, 0.0], rtol=1e-13, atol=1e-13)
    assert (iterations, status) == (1, SolverStatus.CONVERGED)
    assert residual < 1e-14


def test_non_square_affine_matches_scalar_root():
    # G = [g0 C] = [[0, 1], [1, 0]]: us + 0.3 sin(us) = H0, u = H1
    split = nac.ModelSplit(zero_drift(2), [[0.0], [1.0]], 2, 1,
                           slack=[[1.0], [0.0]])
    nets = nac.ChannelNetworks([nac.KroneckerBasis(us={0: 'sin'}), None])
    ctrl = nac.create_model_following_controller(chain(), split, nets, K=1.0)
    x, xa, xd, ud = [0.3, 0.0], [0.0, 0.0], [0.0, 0.0], [0.7]
    V, dhat, iterations, residual, status = run(ctrl, x, xa, xd, ud,
                                                [0.0, 0.3])
    H = np.array([0.0 - 0.0 - 0.3, 0.7])
    us = scipy.optimize.brentq(lambda s: s + 0.3 * np.sin(s) - H[0], -5, 5,
                               xtol=1e-15)
    np.testing.assert_allclose(V, [H[1], us], atol=1e-10)
    assert status == SolverStatus.CONVERGED and iterations > 1


def test_square_non_affine_matches_scalar_root():
    # 2 u + 0.5 sin(u) = H
    split = nac.ModelSplit(zero_drift(1), [[2.0]], 1, 1)
    nets = nac.ChannelNetworks([nac.KroneckerBasis(u={0: 'sin'})])
    ctrl = nac.create_model_following_controller(integrator(1), split, nets,
                                                 K=4.0, tol=1e-13)
    x, xa, xd, ud = [0.2], [0.1], [0.0], [1.5]
    V, _, _, residual, status = run(ctrl, x, xa, xd, ud, [0.0, 0.5])
    H = 1.5 - 4.0 * 0.1 - 0.1
    u = scipy.optimize.brentq(lambda v: 2 * v + 0.5 * np.sin(v) - H, -5, 5,
                              xtol=1e-15)
    np.testing.assert_allclose(V, [u], atol=1e-12)
    assert status == SolverStatus.CONVERGED and residual < 1e-12


def test_the_tolerance_is_the_same_in_any_units():
    # the equation above in micro-units (states and rates 1e-6 of it): the
    # same u to the same relative accuracy.  A tolerance floored at 1 rate
    # unit accepted the first iterate that came within 1e-10 absolute, a
    # ten-thousandth of the terms' size
    split = nac.ModelSplit(zero_drift(1), [[2e-6]], 1, 1)
    nets = nac.ChannelNetworks([nac.KroneckerBasis(u={0: 'sin'})])
    ctrl = nac.create_model_following_controller(integrator(1), split, nets,
                                                 K=4.0, tol=1e-13)
    V, _, _, residual, status = run(ctrl, [0.2e-6], [0.1e-6], [0.0],
                                    [1.5e-6], [0.0, 0.5e-6])
    u = scipy.optimize.brentq(lambda v: 2 * v + 0.5 * np.sin(v) - 1.0, -5, 5,
                              xtol=1e-15)
    np.testing.assert_allclose(V, [u], rtol=1e-11)
    assert status == SolverStatus.CONVERGED and residual < 1e-18


def test_non_square_non_affine_matches_scipy_root():
    # Basis in u and us; the state part is empty (Phi_x = [1])
    split = nac.ModelSplit(zero_drift(2), [[0.0], [1.0]], 2, 1,
                           slack=[[1.0], [0.5]])
    basis = nac.KroneckerBasis(u={0: 'sin'}, us={0: 'sin'})
    nets = nac.ChannelNetworks([basis, basis])
    ctrl = nac.create_model_following_controller(chain(), split, nets, K=1.0)
    W = np.array([0.0, 0.2, 0.1, 0.05, 0.1, -0.1, 0.2, 0.0])
    x, xa, xd, ud = [0.3, -0.4], [0.1, 0.0], [0.0, 0.2], [0.6]
    V, dhat, _, _, status = run(ctrl, x, xa, xd, ud, W)
    x, xa, xd = map(np.array, (x, xa, xd))
    H = np.array([0.0, 0.6]) - (xa - xd) - (x - xa)
    G = np.array([[0.0, 1.0], [1.0, 0.5]])

    def dhat_direct(v):
        phi = np.kron([1, np.sin(v[0])], [1, np.sin(v[1])])
        return np.array([W[:4] @ phi, W[4:] @ phi])

    root = scipy.optimize.fsolve(lambda v: G @ v + dhat_direct(v) - H,
                                 [0.6, 0.0], xtol=1e-14)
    np.testing.assert_allclose(V, root, atol=1e-10)
    np.testing.assert_allclose(dhat, dhat_direct(V), atol=1e-12)
    assert status == SolverStatus.CONVERGED


def scalar_case(gain, maxiter=100, tol=1e-10):
    """u + gain sin(u) = H: contracts for |gain| < 1, not for gain = 3."""
    split = nac.ModelSplit(zero_drift(1), [[1.0]], 1, 1)
    nets = nac.ChannelNetworks([nac.KroneckerBasis(u={0: 'sin'})])
    return nac.create_model_following_controller(
        integrator(1), split, nets, K=1.0, tol=tol, maxiter=maxiter)


def test_iteration_limit_is_reported():
    ctrl = scalar_case(0.5, maxiter=1, tol=1e-14)
    V, _, iterations, residual, status = run(ctrl, [0.0], [0.0], [0.0],
                                             [1.0], [0.0, 0.5])
    assert status == SolverStatus.NOT_CONVERGED and iterations == 1
    assert residual > 1e-3


def test_non_contracting_map_is_reported():
    # u + 3 sin u = 0 (x = 1, xa = 0, ud = 1 make H = 0): every root
    # (0, +-2.279) has |3 cos u| > 1, so the iteration cannot settle
    ctrl = scalar_case(3.0)
    *_, status = run(ctrl, [1.0], [0.0], [0.0], [1.0], [0.0, 3.0])
    assert status == SolverStatus.NOT_CONVERGED


def test_constant_singular_G_is_refused():
    split = nac.ModelSplit(zero_drift(2), [[1.0], [1.0]], 2, 1,
                           slack=[[1.0], [1.0]])
    nets = nac.ChannelNetworks([nac.KroneckerBasis(x={0: 'sin'}), None])
    with pytest.raises(ct.ControlArgument,
                       match="slack: G = .* is constant and singular"):
        nac.create_model_following_controller(chain(), split, nets)


@pytest.mark.parametrize("compiled", [False, None])
def test_singular_G_is_reported_and_returns_nominal_control(compiled):
    # C(X) = [[x0], [x0]]: G = [[0, x0], [1, x0]] is singular at x0 = 0
    split = nac.ModelSplit(zero_drift(2), [[0.0], [1.0]], 2, 1,
                           slack=lambda t, x, p: np.array([[x[0]], [x[0]]]))
    nets = nac.ChannelNetworks([nac.KroneckerBasis(us={0: 'sin'}), None])
    ctrl = nac.create_model_following_controller(chain(), split, nets,
                                                 compiled=compiled)
    V, _, _, residual, status = run(ctrl, [0.0, 0.0], [0.0, 0.0], [0.0, 0.0],
                                    [0.7], [0.0, 0.1])
    assert status == SolverStatus.SINGULAR
    assert residual == np.finfo(float).max      # no iterate: reported huge
    np.testing.assert_array_equal(V, [0.7, 0.0])
    *_, status = run(ctrl, [0.5, 0.0], [0.0, 0.0], [0.0, 0.0], [0.7],
                     [0.0, 0.1])
    assert status == SolverStatus.CONVERGED


def test_non_finite_input_is_reported():
    ctrl = scalar_case(0.5)
    V, *_, status = run(ctrl, [np.nan], [0.0], [0.0], [1.0], [0.0, 0.5])
    assert status == SolverStatus.NONFINITE
    assert np.all(np.isfinite(V))


def test_state_dependent_slack_matrix():
    # C(X) = [[1 + x0^2], [0]]; dhat independent of V: closed form
    split = nac.ModelSplit(zero_drift(2), [[0.0], [1.0]], 2, 1,
                           slack=lambda t, x, p: np.array([[1 + x[0] ** 2],
                                                           [0.0]]))
    nets = nac.ChannelNetworks([nac.KroneckerBasis(x={0: 'sin'}), None])
    ctrl = nac.create_model_following_controller(chain(), split, nets)
    V, *_, status = run(ctrl, [1.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.5],
                        [0.1, 0.0])
    # row 0: (1 + 1) us + 0.1 = 0 - 0 - 1; row 1: u = 0.5
    np.testing.assert_allclose(V, [0.5, -1.1 / 2], rtol=1e-13)
    assert status == SolverStatus.CONVERGED


def test_repeated_call_returns_cached_solve():
    ctrl = scalar_case(0.5)
    inputs = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.5])
    params = dict(ctrl.params)
    first = ctrl.outfcn(0.0, [], inputs, params)
    assert ctrl.outfcn(0.0, [], inputs.copy(), params) is first
    assert ctrl.outfcn(0.1, [], inputs, params) is not first
    assert ctrl.outfcn(0.1, [], inputs, dict(params)) is not first


def test_params_override_gain():
    split = nac.ModelSplit(zero_drift(1), [[1.0]], 1, 1)
    nets = nac.ChannelNetworks([nac.KroneckerBasis(x={0: 'sin'})])
    ctrl = nac.create_model_following_controller(integrator(1), split, nets,
                                                 K=1.0)
    inputs = [0.0, 1.0, 0.0, 0.0, 0.0, 0.0]
    # u = ud - K (xa - xd) - (x - xa) = -K + 1
    assert ctrl.output(0, [], inputs)[0] == pytest.approx(0.0)
    assert ctrl.output(0, [], inputs, params={'nac_K': 3.0})[0] == \
        pytest.approx(-2.0)
    with pytest.raises(ct.ControlArgument,
                       match="nac_K: expected a positive definite matrix"):
        ctrl.output(0, [], inputs, params={'nac_K': -1.0})


@pytest.mark.parametrize("kwargs, error, match", [
    ({'K': [[1.0, 0.0], [0.0, -1.0]]}, ct.ControlArgument,
     "K: expected a positive definite matrix"),
    ({'K': [1.0, 2.0, 3.0]}, ct.ControlDimension,
     "K: expected a scalar or a vector of length 2"),
    ({'K': np.nan}, ct.ControlArgument, "K: expected finite values"),
    ({'tol': 0.0}, ct.ControlArgument, r"tol: expected a relative tolerance"),
    ({'tol': 1e-300}, ct.ControlArgument, r"tol: expected a relative "
     r"tolerance in \[1e-15, 1\) .* got 1e-300"),
    ({'tol': 2.0}, ct.ControlArgument, r"tol: .* 1 or more accepts any "
     r"iterate"),
    ({'maxiter': 0}, ct.ControlArgument, "maxiter: expected a positive integer"),
    ({'keep_residual': True}, ct.ControlArgument,
     "keep_residual: needs the full known model"),
])
def test_controller_bad_arguments(kwargs, error, match):
    split = nac.ModelSplit(zero_drift(2), [[0.0], [1.0]], 2, 1,
                           slack=[[1.0], [0.0]])
    nets = nac.ChannelNetworks([nac.KroneckerBasis(x={0: 'sin'}), None])
    with pytest.raises(error, match=match):
        nac.create_model_following_controller(chain(), split, nets, **kwargs)


def test_controller_wrong_sizes():
    split = nac.ModelSplit(zero_drift(2), [[0.0], [1.0]], 2, 1,
                           slack=[[1.0], [0.0]])
    nets = nac.ChannelNetworks([nac.KroneckerBasis(x={0: 'sin'})])
    with pytest.raises(ct.ControlDimension,
                       match="networks: expected 2 channels"):
        nac.create_model_following_controller(chain(), split, nets)
    nets = nac.ChannelNetworks([nac.KroneckerBasis(x={2: 'sin'}), None])
    with pytest.raises(ct.ControlDimension, match=r"bases\[0\]: x index 2"):
        nac.create_model_following_controller(chain(), split, nets)
    nets = nac.ChannelNetworks([nac.KroneckerBasis(x={0: 'sin'}), None])
    with pytest.raises(ct.ControlDimension,
                       match="nominal_model: expected 2 states and 1 inputs"):
        nac.create_model_following_controller(integrator(2), split, nets)
    with pytest.raises(ct.ControlArgument, match="split: expected a ModelSplit"):
        nac.create_model_following_controller(chain(), None, nets)
    with pytest.raises(ct.ControlArgument,
                       match="networks: expected a ChannelNetworks"):
        nac.create_model_following_controller(chain(), split, [None, None])


def test_solve_fixed_point_direct():
    G = np.array([[2.0, 0.0], [0.0, 4.0]])
    H = np.array([1.0, 2.0])
    result = nac.solve_fixed_point(np.linalg.inv(G), G, H,
                                   lambda v: 0.1 * np.sin(v), np.zeros(2),
                                   1e-13, 100)
    np.testing.assert_allclose(G @ result.V + 0.1 * np.sin(result.V), H,
                               atol=1e-12)
    assert result.status == SolverStatus.CONVERGED


@pytest.mark.parametrize("compiled", [False, None])
@pytest.mark.parametrize("bad", ["nominal", "f0"])
def test_wrong_size_model_functions_name_the_culprit(compiled, bad):
    wrong = lambda *args: np.zeros(3)    # noqa: E731 - two states expected
    nominal = ct.nlsys(wrong if bad == "nominal" else
                       (lambda t, x, u, p: np.zeros(2)), None, states=2,
                       inputs=2)
    split = nac.ModelSplit(wrong if bad == "f0" else zero_drift(2),
                           np.eye(2), 2, 2)
    nets = nac.ChannelNetworks([nac.KroneckerBasis(u={0: 'sin'}), None])
    ctrl = nac.create_model_following_controller(nominal, split, nets,
                                                 compiled=compiled)
    culprit = {"nominal": r"nominal_model update f\*\(t, xn, un, params\)",
               "f0": r"split.f0\(t, x, params\)"}[bad]
    match = culprit + ": expected 2 values, got shape"
    with pytest.raises(ct.ControlDimension, match=match):
        ctrl.output(0.0, [], np.zeros(4 * 2 + 2))
