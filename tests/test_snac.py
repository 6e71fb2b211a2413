"""SNAC nominal controller: training, and an independent optimality check.

The check does not use the library's costate network to define the optimum:
it solves the Hamiltonian two-point boundary problem of the Van der Pol
regulator with `scipy.integrate.solve_bvp` (analytic partial derivatives,
written here), and compares costs by integrating the closed loops with
`solve_ivp`.  The trained controller is the paper's design (SNAC_DESIGN),
trained once per process (cached in the module).
"""

import numpy as np
import pytest
import control as ct
from scipy.integrate import simpson, solve_bvp, solve_ivp
from scipy.linalg import solve_continuous_are, solve_discrete_are

import neuroadapt_ctrl as nac
from neuroadapt_ctrl.systems import van_der_pol as vdp

A_VDP = vdp.A
HORIZON = 30.0          # s: x and the cost rate are below 1e-9 by then


@pytest.fixture(scope='module')
def snac():
    return vdp.create_nominal_controller(vdp.create_nominal_model(),
                                         nominal='snac')


@pytest.fixture(scope='module')
def riccati():
    A = np.array([[0.0, 1.0], [-1.0, A_VDP]])
    B = np.array([[0.0], [1.0]])
    return A, B, solve_continuous_are(A, B, np.eye(2), np.eye(1))


def closed_loop_cost(control, x0, T=HORIZON):
    """``1/2 int (x'x + u^2) dt`` of the nominal model under `control`."""
    def rhs(t, z):
        u = control(z[:2])
        return np.r_[vdp.vector_field(z[:2], u),
                     0.5 * (z[0] ** 2 + z[1] ** 2 + u[0] ** 2)]
    sol = solve_ivp(rhs, (0, T), [*x0, 0.0], rtol=1e-10, atol=1e-12)
    assert sol.success
    return sol.y[2, -1], sol.y[:2, -1]


def hamiltonian(t, z):
    """State and costate rates, ``u = -(1 + x1^2 + x2^2) l2``."""
    x1, x2, l1, l2 = z
    s = 1 + x1 ** 2 + x2 ** 2
    u = -s * l2
    return np.vstack([
        x2, A_VDP * (1 - x1 ** 2) * x2 - x1 + s * u,
        -(x1 + l2 * (-2 * A_VDP * x1 * x2 - 1) + l2 * 2 * x1 * u),
        -(x2 + l1 + l2 * A_VDP * (1 - x1 ** 2) + l2 * 2 * x2 * u)])


def bvp_optimum(x0, guess_control, P, T=HORIZON):
    """Finite-horizon optimal cost from `x0` (``x(0) = x0``, ``l(T) = 0``)."""
    t = np.linspace(0, T, 301)
    guess = solve_ivp(lambda t, x: vdp.vector_field(x, guess_control(x)),
                      (0, T), x0, t_eval=t, rtol=1e-8).y
    sol = solve_bvp(hamiltonian,
                    lambda za, zb: np.r_[za[:2] - x0, zb[2:]],
                    t, np.vstack([guess, P @ guess]), tol=1e-8,
                    max_nodes=100000)
    assert sol.status == 0, sol.message
    tt = np.linspace(0, T, 30001)
    z = sol.sol(tt)
    u = -(1 + z[0] ** 2 + z[1] ** 2) * z[3]
    return simpson(0.5 * (z[0] ** 2 + z[1] ** 2 + u ** 2), x=tt)


def lqr_control(P):
    K = np.array([[0.0, 1.0]]) @ P
    return lambda x: -K @ x


def snac_control(ctrl):
    return lambda x: np.asarray(ctrl.output(0, [], x), dtype=float)


@pytest.mark.slow
def test_training_converged_and_is_reproducible(snac):
    train = snac.snac_training
    assert train.success and len(train.stages) == vdp.SNAC_DESIGN['stages']
    assert all(s['status'] > 0 for s in train.stages)
    assert train.nfev == sum(s['nfev'] for s in train.stages)
    # same seed, same network (a small design, to keep it fast)
    small = dict(region=0.5, degree=3, nsamples=60, stages=2, seed=3)
    one = nac.create_snac_controller(vdp.create_nominal_model(), np.eye(2),
                                     1.0, **small)
    two = nac.create_snac_controller(vdp.create_nominal_model(), np.eye(2),
                                     1.0, **small)
    np.testing.assert_array_equal(one.snac.weights, two.snac.weights)
    other = nac.create_snac_controller(vdp.create_nominal_model(), np.eye(2),
                                       1.0, **{**small, 'seed': 4})
    assert np.abs(other.snac.weights - one.snac.weights).max() > 0


@pytest.mark.slow
def test_block_is_named_like_the_nominal_model(snac):
    assert snac.input_labels == ['xn[0]', 'xn[1]']
    assert snac.output_labels == ['un[0]']
    x = np.array([0.4, -0.3])
    g = vdp.control_map(0, x, {})
    lam = snac.snac.costate(x[:, None])[:, 0]
    np.testing.assert_allclose(snac.output(0, [], x), -g.T @ lam,
                               rtol=1e-6, atol=1e-12)
    np.testing.assert_array_equal(snac.output(0, [], [0.0, 0.0]), [0.0])


@pytest.mark.parametrize('x0', [[1.0, 1.0], [1.0, 0.0], [0.0, 1.0],
                                [-1.0, 1.0], [0.5, -0.5]])
@pytest.mark.slow
def test_cost_against_the_bvp_optimum(snac, riccati, x0):
    # the finite-horizon optimum bounds any controller's cost from below;
    # SNAC comes within 1 % of it (0.05 to 0.75 % measured), LQR does not
    _, _, P = riccati
    x0 = np.array(x0)
    J_opt = bvp_optimum(x0, lqr_control(P), P)
    J_snac, x_end = closed_loop_cost(snac_control(snac), x0)
    J_lqr, _ = closed_loop_cost(lqr_control(P), x0)
    assert np.abs(x_end).max() < 1e-6
    assert J_snac >= J_opt * (1 - 1e-6)
    assert J_snac <= J_opt * 1.01
    assert J_snac < J_lqr


@pytest.mark.slow
def test_cost_against_lqr_over_a_grid(snac, riccati):
    _, _, P = riccati
    # the 5 x 5 grid of the training box but the origin and the corner
    # (1, -1), from which the SNAC loop diverges (test below)
    grid = [np.array([a, b]) for a in np.linspace(-1, 1, 5)
            for b in np.linspace(-1, 1, 5) if (a, b) not in ((0, 0), (1, -1))]
    ratio = np.array([closed_loop_cost(snac_control(snac), x0)[0]
                      / closed_loop_cost(lqr_control(P), x0)[0]
                      for x0 in grid])
    # never worse than LQR by more than 1 % (near the origin LQR is
    # optimal), and better by 7 % or more at the grid's edge
    assert ratio.max() < 1.01
    edge = np.array([np.abs(x0).max() == 1 for x0 in grid])
    assert np.median(ratio[edge]) < 0.93


@pytest.mark.xfail(strict=True, reason="known limitation: from the box "
                   "corner (1, -1) the degree-7 critic's loop diverges")
@pytest.mark.slow
def test_cost_from_the_corner(snac):
    J_snac, x_end = closed_loop_cost(snac_control(snac), np.array([1.0, -1.0]))
    assert np.abs(x_end).max() < 1e-6


@pytest.mark.slow
def test_linearisation_against_riccati(snac, riccati):
    # d lambda_{k+1} / dX_k at 0 against the discrete-time Riccati
    # solution of the Euler model, P_d (A_d - B_d K_d), and the continuous
    # P: the critic's linear part is a least-squares compromise over the
    # region, within 15 % (11 % measured) of the Riccati solution
    A, B, P = riccati
    dt = vdp.SNAC_DESIGN['dt']
    Ad, Bd = np.eye(2) + dt * A, dt * B
    Pd = solve_discrete_are(Ad, Bd, dt * np.eye(2), dt * np.eye(1))
    Kd = np.linalg.solve(dt * np.eye(1) + Bd.T @ Pd @ Bd, Bd.T @ Pd @ Ad)
    M = Pd @ (Ad - Bd @ Kd)
    np.testing.assert_allclose(M, P, atol=0.05)         # O(dt)
    J = snac.snac.jacobian([0.0, 0.0])
    assert np.linalg.norm(J - M) / np.linalg.norm(M) < 0.15
    # the gain at the origin, against LQR's
    K_snac = -(vdp.control_map(0, np.zeros(2), {}).T @ J)
    K_lqr = B.T @ P
    assert np.linalg.norm(K_snac + K_lqr) / np.linalg.norm(K_lqr) < 0.15
    # and the cost from a small initial state within 1 % of LQR's
    x0 = np.array([0.1, 0.1])
    J_snac = closed_loop_cost(snac_control(snac), x0)[0]
    J_lqr = closed_loop_cost(lqr_control(P), x0)[0]
    assert abs(J_snac / J_lqr - 1) < 0.01


@pytest.mark.slow
def test_costate_equation_on_held_out_states(snac):
    # held-out states drawn from the training box with another seed; the
    # residual is in the units of Q X (|X| up to 1.41 in the box)
    X = np.random.default_rng(12345).uniform(-1, 1, (2, 500))
    r = snac.snac.costate_residual(X)
    size = np.sqrt(np.sum(X ** 2, axis=0))
    rms = np.sqrt(np.mean(r ** 2))
    # stated tolerance: RMS residual below 20 % of RMS |X| over the box
    # (15 % measured: 0.122 against 0.801), and in the inner half of the
    # box max residual below 25 % of max |X| there (21 % measured)
    assert rms < 0.20 * np.sqrt(np.mean(size ** 2))
    inner = np.abs(X).max(axis=0) <= 0.5
    assert np.abs(r[:, inner]).max() < 0.25 * size[inner].max()
    # the LQR costate does not satisfy it (the check can fail)
    lqr = nac.CostateNetwork(np.zeros_like(snac.snac.weights),
                             snac.snac.degree, snac.snac.model, np.eye(2),
                             np.eye(1), snac.snac.dt)
    lqr.weights[:, :2] = snac.snac.jacobian([0.0, 0.0])
    assert np.sqrt(np.mean(lqr.costate_residual(X) ** 2)) > 3 * rms


def test_linear_model_gives_the_discrete_lqr_gain():
    model = ct.nlsys(lambda t, x, u, p: [x[1], -x[0] + u[0]], None,
                     states=2, inputs=1, outputs=2)
    ctrl = nac.create_snac_controller(model, Q=[1.0, 2.0], R=0.5,
                                      region=1.0, degree=1, nsamples=20,
                                      stages=1, dt=0.01)
    A = np.array([[0.0, 1.0], [-1.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    Q, R, dt = np.diag([1.0, 2.0]), np.array([[0.5]]), 0.01
    Ad, Bd = np.eye(2) + dt * A, dt * B
    Pd = solve_discrete_are(Ad, Bd, dt * Q, dt * R)
    Kd = np.linalg.solve(dt * R + Bd.T @ Pd @ Bd, Bd.T @ Pd @ Ad)
    np.testing.assert_allclose(ctrl.snac.jacobian([0, 0]), Pd @ (Ad - Bd @ Kd),
                               rtol=1e-6)
    np.testing.assert_allclose(-ctrl.output(0, [], [1.0, 0.0]),
                               Kd[:, 0], rtol=1e-6)


MODEL = ct.nlsys(lambda t, x, u, p: [x[1], -x[0] + u[0]], None,
                 states=2, inputs=1, outputs=2)


@pytest.mark.parametrize('kwargs, error, match', [
    (dict(Q=-1.0), ct.ControlArgument, "Q: expected a positive semidefinite"),
    (dict(Q=[[1, 2], [0, 1]]), ct.ControlArgument, "Q: expected a symmetric"),
    (dict(R=0.0), ct.ControlArgument, "R: expected a positive definite"),
    (dict(Q=np.eye(3)), ct.ControlDimension, "Q: expected a scalar"),
    (dict(region=[1.0, 2.0, 3.0]), ct.ControlDimension, "region: expected"),
    (dict(region=[[0.0, 1.0], [-1, 1]]), ct.ControlArgument,
     "region: expected a box around the origin"),
    (dict(dt=0.0), ct.ControlArgument, "dt: expected a positive number"),
    (dict(degree=1.5), ct.ControlArgument, "degree: expected a positive"),
    (dict(nsamples=1), ct.ControlArgument, "nsamples: expected at least"),
    (dict(seed=-1), ct.ControlArgument, "seed: expected a non-negative"),
    (dict(stages=0), ct.ControlArgument, "stages: expected a positive"),
    (dict(params=[1]), ct.ControlArgument, "params: expected a dict"),
    (dict(inputs=['a']), ct.ControlDimension, "inputs, outputs: expected 2"),
])
def test_bad_arguments(kwargs, error, match):
    args = dict(Q=1.0, R=1.0, region=1.0, degree=1, nsamples=20, stages=1)
    args.update(kwargs)
    with pytest.raises(error, match=match):
        nac.create_snac_controller(MODEL, **args)


@pytest.mark.parametrize('rhs, match', [
    (lambda t, x, u, p: [x[1], -x[0] + np.tanh(u[0])], "control-affine"),
    (lambda t, x, u, p: [x[1] + 1.0, -x[0] + u[0]], "an equilibrium"),
])
def test_model_checks(rhs, match):
    model = ct.nlsys(rhs, None, states=2, inputs=1, outputs=2)
    with pytest.raises(ct.ControlArgument, match=match):
        nac.create_snac_controller(model, 1.0, 1.0, 1.0, degree=1,
                                   nsamples=20, stages=1)


def test_not_a_model():
    with pytest.raises(ct.ControlArgument, match="nominal_model: expected"):
        nac.create_snac_controller(ct.tf([1], [1, 1]), 1.0, 1.0, 1.0)


@pytest.mark.slow
def test_paper_example_with_snac():
    ex = vdp.paper_example(nominal='snac', tfinal=15.0)
    ideal = ex.ideal.simulate(ex.timepts)
    alone = ex.nominal.simulate(ex.timepts)
    adaptive = ex.adaptive.simulate(ex.timepts)
    assert np.abs(nac.signals(ideal, 'x')[:, -1]).max() < 1e-3
    # the nominal controller alone leaves x1 of the actual plant away from 0
    assert abs(nac.signals(alone, 'x')[0, -1]) > 0.3
    assert np.abs(nac.signals(adaptive, 'x')[:, -1]).max() < 1e-3
    with pytest.raises(ct.ControlArgument, match="nominal: expected one of"):
        vdp.paper_example(nominal='mpc')
