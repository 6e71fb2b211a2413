"""Over-actuated allocation: min-norm, weighted, LP, loop."""

import itertools
import pathlib
import runpy

import numpy as np
import pytest
import control as ct

import neuroadapt_ctrl as nac
from neuroadapt_ctrl import _kernels
from neuroadapt_ctrl.allocation import _LinearProgram
from neuroadapt_ctrl.solver import MAX_CONDITION

RNG = np.random.default_rng(16)
WIDE = [RNG.normal(size=(n, m)) for n, m in ((1, 2), (2, 3), (2, 5), (3, 4))]
KERNELS = [_kernels.plain] + ([_kernels.compiled] if _kernels.available()
                              else [])


@pytest.mark.parametrize("kernels", KERNELS, ids=lambda k: k._name)
@pytest.mark.parametrize("G", WIDE, ids=lambda G: f"{G.shape}")
def test_min_norm_is_numpys_pseudo_inverse_and_meets_the_demand(G, kernels):
    A = kernels.allocation_map(G, np.ones(G.shape[1]), MAX_CONDITION)
    np.testing.assert_allclose(A, np.linalg.pinv(G), rtol=0, atol=1e-12)
    r = RNG.normal(size=G.shape[0])
    np.testing.assert_allclose(G @ (A @ r), r, rtol=0, atol=1e-12)


def test_weighted_min_norm_hand_computed():
    # u1 + u2 = r, minimise w1 u1^2 + w2 u2^2: u_j = r (1/w_j) / sum(1/w)
    A = nac.allocation_matrix([[1.0, 1.0]], [1.0, 3.0])
    np.testing.assert_allclose(A, [[0.75], [0.25]], rtol=0, atol=1e-15)
    # two states, three inputs, G = [I, e]: Lagrange by hand for w = (1, 2, 4)
    G = np.array([[1.0, 0.0, 1.0], [0.0, 1.0, 1.0]])
    w = np.array([1.0, 2.0, 4.0])
    r = np.array([1.0, 2.0])
    # u = W^-1 G^T y, G W^-1 G^T = [[1.25, 0.25], [0.25, 0.75]]
    y = np.linalg.solve([[1.25, 0.25], [0.25, 0.75]], r)
    expected = np.array([y[0], y[1] / 2, (y[0] + y[1]) / 4])
    u = nac.allocation_matrix(G, w) @ r
    np.testing.assert_allclose(u, expected, rtol=1e-13)
    np.testing.assert_allclose(G @ u, r, rtol=1e-13)
    # and it is the least weighted effort among the solutions u + t null(G)
    null = np.array([1.0, 1.0, -1.0])
    cost = lambda z: float(np.sum(w * z ** 2))      # noqa: E731
    assert all(cost(u) < cost(u + t * null) for t in (-1e-3, 1e-3))


def test_square_allocation_is_the_inverse():
    G = np.array([[2.0, 1.0], [0.0, 3.0]])
    np.testing.assert_allclose(nac.allocation_matrix(G, [1.0, 7.0]),
                               np.linalg.inv(G), rtol=1e-14)


def test_rank_deficient_control_map_is_refused():
    with pytest.raises(ct.ControlArgument, match="has not full row rank"):
        nac.allocation_matrix([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0]])


def _vertices(G, r, lower, upper):
    """Brute force: the bounded u meeting G u = r with least 1-norm.

    The optimum of the LP over {G u = r, bounds} is at a vertex: at most
    n inputs are off their bounds or zero; try every such pattern.
    """
    n, m = G.shape
    best, best_cost = None, np.inf
    for free in itertools.combinations(range(m), n):
        rest = [j for j in range(m) if j not in free]
        for values in itertools.product(*[(lower[j], 0.0, upper[j])
                                          for j in rest]):
            u = np.zeros(m)
            u[rest] = values
            try:
                u[list(free)] = np.linalg.solve(G[:, free],
                                                r - G[:, rest] @ u[rest])
            except np.linalg.LinAlgError:
                continue
            if np.all(u >= lower - 1e-12) and np.all(u <= upper + 1e-12):
                cost = np.abs(u).sum()
                if cost < best_cost:
                    best, best_cost = u, cost
    return best


@pytest.mark.parametrize("seed", range(6))
def test_lp_meets_a_feasible_demand_exactly_with_least_effort(seed):
    rng = np.random.default_rng(seed)
    G = rng.normal(size=(2, 4))
    lower, upper = -np.ones(4), np.ones(4)
    r = G @ rng.uniform(-0.5, 0.5, 4)           # feasible by construction
    u = nac.allocate_lp(G, r, lower, upper)
    np.testing.assert_allclose(G @ u, r, rtol=0, atol=1e-9)
    assert np.all(u >= lower) and np.all(u <= upper)
    best = _vertices(G, r, lower, upper)
    assert np.abs(u).sum() <= np.abs(best).sum() + 1e-9


def test_lp_beyond_the_bounds_comes_as_close_as_they_allow():
    # G = [[1, 1, 0], [0, 1, 1]], |u| <= 1: r = (3, 0) cannot be met.
    # ||G u - r||_1 = |u1 + u2 - 3| + |u2 + u3|: the least error is 1, at
    # u1 = u2 = 1, u3 = -1 (KKT: u1, u2 at their upper bound, u3 at its
    # lower, multipliers y = (-1, 1) of the two rows' signs; any other
    # bounded u errs by more since u1 + u2 <= 2 costs 1 on row 1 and row 2
    # is then met only with u3 = -u2 = -1)
    G = np.array([[1.0, 1.0, 0.0], [0.0, 1.0, 1.0]])
    u = nac.allocate_lp(G, [3.0, 0.0], -1.0, 1.0)
    np.testing.assert_allclose(u, [1.0, 1.0, -1.0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.abs(G @ u - [3.0, 0.0]).sum(), 1.0,
                               rtol=0, atol=1e-9)
    # against a grid over the box: nothing beats an error of 1
    grid = np.linspace(-1, 1, 21)
    U = np.array(np.meshgrid(grid, grid, grid)).reshape(3, -1)
    errors = np.abs(G @ U - np.array([[3.0], [0.0]])).sum(axis=0)
    assert errors.min() >= 1.0 - 1e-12


def test_lp_weights_move_the_effort():
    G = np.array([[1.0, 1.0, 1.0]])
    cheap_last = nac.allocate_lp(G, [1.5], -1.0, 1.0, weights=[3.0, 2.0, 1.0])
    np.testing.assert_allclose(cheap_last, [0.0, 0.5, 1.0], atol=1e-9)


def test_lp_kept_basis_gives_linprogs_optimum():
    rng = np.random.default_rng(3)
    for _ in range(40):
        n = int(rng.integers(1, 4))
        m = n + int(rng.integers(1, 4))
        G, w = rng.normal(size=(n, m)), rng.uniform(0.5, 2.0, m)
        lower, upper = -rng.uniform(0.2, 1, m), rng.uniform(0.2, 1, m)
        kept, fresh = _LinearProgram(n, m, w, 1e-3), _LinearProgram(n, m, w, 1e-3)
        r = rng.normal(size=n)
        for _ in range(5):
            r = r + 0.01 * rng.normal(size=n)
            u = kept(G, r, lower, upper)
            fresh.pattern = None
            v = fresh(G, r, lower, upper)
            cost = lambda z: (np.abs(G @ z - r).sum()          # noqa: E731
                              + 1e-3 * np.sum(w * np.abs(z)))
            assert cost(u) <= cost(v) + 1e-9
            assert np.all(u >= lower) and np.all(u <= upper)
    assert kept.reused > 0


# --- the controller --------------------------------------------------------

B = np.array([[1.0, 0.0, 1.0], [0.0, 1.0, 1.0]])


def _controller(allocation, basis=None, **options):
    nominal = ct.nlsys(lambda t, x, u, p: -x + B @ u, None, states=2,
                       inputs=3, name='nominal_model')
    split = nac.ModelSplit(lambda t, x, p: -x, B, 2, 3)
    basis = basis or nac.KroneckerBasis(u={0: nac.PolynomialFactor(1)})
    nets = nac.ChannelNetworks(basis, nstates=2)
    return nac.create_model_following_controller(
        nominal, split, nets, K=1.0, allocation=allocation, **options), nets


@pytest.mark.parametrize("compiled", [None, False])
@pytest.mark.parametrize("allocation, weights", [
    ('min-norm', np.ones(3)), ([1.0, 2.0, 4.0], np.array([1.0, 2.0, 4.0]))])
def test_controller_fixed_point_with_right_inverse(allocation, weights,
                                                   compiled):
    ctrl, nets = _controller(allocation, compiled=compiled)
    x, xa, xn = np.array([0.3, -0.2]), np.array([0.25, -0.1]), np.zeros(2)
    un = np.array([0.1, 0.2, 0.3])
    W = RNG.uniform(-0.2, 0.2, nets.nweights)      # dhat depends on u0
    y = ctrl.output(0.0, [], np.concatenate([x, xa, xn, un, W]))
    u, dhat = y[:3], y[3:5]
    assert y[5 + 2] == nac.SolverStatus.CONVERGED and y[5] > 1
    H = (-xn + B @ un) - (xa - xn) - (x - xa) + x
    np.testing.assert_allclose(B @ u + dhat, H, rtol=0, atol=1e-9)
    # u is the weighted least-effort solution: in range(W^-1 B^T)
    A = nac.allocation_matrix(B, weights)
    np.testing.assert_allclose(u, A @ (H - dhat), rtol=0, atol=1e-9)


def test_controller_lp_within_bounds():
    ctrl, nets = _controller({'method': 'lp', 'bounds': (-0.5, 0.5)})
    x, xa, xn = np.array([0.3, -0.2]), np.array([0.25, -0.1]), np.zeros(2)
    un = np.array([0.1, 0.2, 0.3])
    W = RNG.uniform(-0.2, 0.2, nets.nweights)
    y = ctrl.output(0.0, [], np.concatenate([x, xa, xn, un, W]))
    u, dhat = y[:3], y[3:5]
    assert y[7] == nac.SolverStatus.CONVERGED
    H = (-xn + B @ un) - (xa - xn) - (x - xa) + x
    np.testing.assert_allclose(B @ u + dhat, H, rtol=0, atol=1e-8)
    np.testing.assert_allclose(u, nac.allocate_lp(B, H - dhat, -0.5, 0.5),
                               rtol=0, atol=1e-8)


def test_controller_lp_beyond_the_bounds_stops_at_the_fixed_point():
    ctrl, nets = _controller({'method': 'lp', 'bounds': (-0.1, 0.1)})
    x, xa, xn = np.array([0.3, -0.2]), np.array([0.25, -0.1]), np.zeros(2)
    un = np.array([1.0, 2.0, 3.0])              # far beyond the bounds
    W = RNG.uniform(-0.2, 0.2, nets.nweights)
    y = ctrl.output(0.0, [], np.concatenate([x, xa, xn, un, W]))
    u, dhat = y[:3], y[3:5]
    assert y[7] == nac.SolverStatus.CONVERGED
    assert np.all(np.abs(u) <= 0.1)
    H = (-xn + B @ un) - (xa - xn) - (x - xa) + x
    # the fixed point: u is the LP's answer to the demand at u itself
    np.testing.assert_allclose(u, nac.allocate_lp(B, H - dhat, -0.1, 0.1),
                               rtol=0, atol=1e-8)
    assert np.abs(B @ u + dhat - H).max() > 1.0     # not met: bounds


@pytest.mark.parametrize("kwargs, error, match", [
    (dict(allocation=None), ct.ControlArgument,
     "allocation: the system has 3 controls for 2 states"),
    (dict(allocation='pinv'), ct.ControlArgument,
     "allocation: expected None, 'min-norm', a vector of 3 weights"),
    (dict(allocation=[1.0, 2.0]), ct.ControlDimension,
     "allocation weights: expected 3 weights"),
    (dict(allocation=[1.0, 0.0, 2.0]), ct.ControlArgument,
     "allocation weights: expected positive weights"),
    (dict(allocation={'method': 'lp', 'eps': -1}), ct.ControlArgument,
     "allocation eps: expected a positive number"),
    (dict(allocation={'method': 'lp', 'bound': 1}), ct.ControlArgument,
     "allocation: unknown key 'bound'"),
    (dict(allocation={'method': 'min-norm', 'eps': 1e-3}), ct.ControlArgument,
     "allocation: 'eps' is an option of 'lp'"),
    (dict(allocation={'method': 'lp', 'bounds': (1.0, -1.0)}),
     ct.ControlArgument, "allocation bounds: expected lower < upper"),
    (dict(allocation='min-norm', solver='newton'), ct.ControlArgument,
     "solver: 'newton' needs a square G"),
    (dict(allocation='lp', compiled=True), ct.ControlArgument,
     "compiled: the 'lp' allocation runs scipy's linprog"),
])
def test_bad_allocation(kwargs, error, match):
    with pytest.raises(error, match=match):
        _controller(**kwargs)


def test_allocation_refused_for_square_and_slack_designs():
    nominal = ct.nlsys(lambda t, x, u, p: -x + u, None, states=1, inputs=1)
    split = nac.ModelSplit(lambda t, x, p: -x, [[1.0]], 1, 1)
    nets = nac.ChannelNetworks([nac.KroneckerBasis(x={0: 'sin'})])
    with pytest.raises(ct.ControlArgument,
                       match="allocation: expected None for a system with 1"):
        nac.create_model_following_controller(nominal, split, nets,
                                              allocation='min-norm')


def test_rank_deficient_constant_g0_is_refused():
    nominal = ct.nlsys(lambda t, x, u, p: -x, None, states=2, inputs=3)
    flat = np.array([[1.0, 1.0, 1.0], [2.0, 2.0, 2.0]])
    split = nac.ModelSplit(lambda t, x, p: -x, flat, 2, 3)
    nets = nac.ChannelNetworks(nac.KroneckerBasis(x={0: 'sin'}), nstates=2)
    with pytest.raises(ct.ControlArgument,
                       match="g0: the control map is constant and has not"):
        nac.create_model_following_controller(nominal, split, nets,
                                              allocation='min-norm')
    with pytest.raises(ct.ControlArgument, match="g0: the control map g0"):
        split.check(0.0, np.zeros(2), {})


# --- the loop ----------------------------------------------------------------

@pytest.fixture(scope='module')
def example():
    path = pathlib.Path(__file__).parents[1] / 'examples' / 'allocation.py'
    return runpy.run_path(str(path), run_name='example')


@pytest.mark.parametrize("allocation, limits", [
    ('min-norm', None), ([1.0, 1.0, 2.0], None), ('lp', (-0.7, 0.7))])
@pytest.mark.slow
def test_loop_follows_with_the_failing_thruster(example, allocation, limits):
    # 14 s: the fault at 10 s, 4 s to learn it; shorter grid for the LP
    T = np.arange(0.0, 14.0 + 1e-9, 0.02)
    resp, _ = example['simulate'](allocation, input_limits=limits, T=T)
    error = np.abs(nac.signals(resp, 'x') - nac.signals(resp, 'xn'))
    before = resp.time < 10.0
    # before the fault the plant is the model: Xa = Xn = X to solver level
    assert error[:, before].max() < 1e-9
    # after it, the networks take up the lost thrust: 6 % of the 1 m/s
    # speed at worst, under 3 % over the last 2 s (the LQR alone: 22 %)
    assert error[:, ~before].max() < 0.08
    assert error[:, resp.time >= 12.0].max() < 0.03
    status = nac.signal(resp, 'solver_status')
    assert np.all(status == 0)
    if limits is not None:
        assert np.abs(nac.signals(resp, 'u')).max() <= 0.7 + 1e-12


@pytest.mark.slow
def test_example_script_numbers(example, tmp_path):
    results = example['main'](tmp_path)
    assert (tmp_path / 'allocation.png').exists()
    for name in ('min-norm', 'lp'):
        cmd_before, thrust_before = results[name]['before']
        cmd_after, thrust_after = results[name]['after']
        # the faulty thruster is driven harder but delivers less; the
        # healthy two deliver more
        assert cmd_after[0] > cmd_before[0]
        assert thrust_after[0] < thrust_before[0]
        assert np.all(thrust_after[1:] > 1.1 * thrust_before[1:])
        assert results[name]['error_after'] < 0.05
    assert results['lqr alone']['error_after'] > 0.15


def test_contraction_bound_of_a_wide_map_uses_the_pseudo_inverse():
    nets = nac.ChannelNetworks(nac.KroneckerBasis(u={0: 'trig'}), nstates=2)
    W = np.full(nets.nweights, 0.1)
    expected = np.linalg.norm(np.linalg.pinv(B), 2) * np.sqrt(2) * \
        np.linalg.norm(W[:3]) * nets.bases[0].control_lipschitz()
    assert nac.contraction_bound(B, nets, W) == pytest.approx(expected,
                                                              rel=1e-12)
