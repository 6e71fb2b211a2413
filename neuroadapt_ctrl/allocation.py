"""Control allocation for over-actuated plants (more controls than states).

With ``m > n`` the control map ``G = g0(X)`` (n x m) is wide and
``G V = H - dhat(X, V)`` has many solutions; an *allocation* picks one,
inside the same fixed-point iteration (paper eq. 84, and the extension the
paper names in its conclusion):

    V <- A(X) (H - dhat(X, V)).

- Minimum norm: ``A = G^T (G G^T)^-1``, the right pseudo-inverse.
- Weighted minimum norm, minimising ``sum_j w_j u_j^2`` over ``G u = r``:
  ``A = W^-1 G^T (G W^-1 G^T)^-1``, ``W = diag(w)``.  A larger ``w_j``
  moves effort off input ``j``.
- Linear programming with actuator bounds, the mixed formulation of Bodson
  (2002, "Evaluation of optimization methods for control allocation",
  J. Guid. Control Dyn. 25(4)): minimise ``||G u - r||_1 + eps ||W u||_1``
  subject to ``lower <= u <= upper``.  A demand the bounds allow is met
  exactly with the least weighted effort (when ``eps`` is small enough:
  less than one over the weighted effort one unit of demand costs); one
  beyond them as closely as they allow, in the 1-norm.  Solved by
  `scipy.optimize.linprog` (HiGHS).

The first two are linear maps, computed in the kernels
(`_kernels.allocation_map`, with `_kernels.invert` for ``G W^-1 G^T``
and its singularity test), so the compiled fixed point runs unchanged with
a right inverse in place of ``G^-1``.  The linear program is not a map of
that kind: the same fixed-point kernel (`_kernels.iterate`) calls it back
through its ``allocator`` argument, on the uncompiled kernels, with one
stopping rule for every allocation.
"""

import numpy as np
import control as ct

from . import _kernels
from ._validation import _short, as_finite_array, known_keys, positive_float
from .solver import MAX_CONDITION

__all__ = ['ALLOCATIONS', 'allocation_matrix', 'allocate_lp']

#: The allocation methods (``allocation=`` of the controller and the loop)
ALLOCATIONS = ('min-norm', 'lp')

#: Default weight of the effort term in the linear program
LP_EPS = 1e-3


def _weights(value, m, name):
    """Positive, finite allocation weights: one per control."""
    w = as_finite_array(value, name)
    if w.ndim == 0:
        w = np.full(m, float(w))
    if w.shape != (m,):
        raise ct.ControlDimension(
            f"{name}: expected {m} weights (one per control), got shape "
            f"{w.shape} ({_short(value)})")
    if np.any(w <= 0):
        raise ct.ControlArgument(
            f"{name}: expected positive weights, got {_short(value)}")
    return w


class Allocation:
    """A parsed ``allocation=`` option (see `parse_allocation`)."""

    def __init__(self, method, weights, eps=LP_EPS, bounds=None):
        self.method, self.weights = method, weights
        self.eps, self.bounds = eps, bounds

    @property
    def linear(self):
        """Whether the allocation is a linear map (the compiled path)."""
        return self.method == 'min-norm'

    def __repr__(self):
        return (f"Allocation({self.method!r}, weights={self.weights}, "
                f"eps={self.eps}, bounds={'yes' if self.bounds else 'none'})")


def parse_allocation(value, nstates, ninputs, input_limits=None,
                     name='allocation'):
    """Check an ``allocation=`` option against the system's sizes.

    `value` is None (square or slack designs), ``'min-norm'``, a vector of
    weights (weighted minimum norm), ``'lp'``, or a dict with keys
    ``method`` ('min-norm' or 'lp'), ``weights`` and, for 'lp', ``eps``
    and ``bounds`` (``(lower, upper)`` or ``bounds(t, x, params)``, as
    ``input_limits``; default `input_limits`, else none).  Returns an
    `Allocation`, or None.
    """
    from .actuator import input_bounds
    n, m = nstates, ninputs
    if value is None:
        if m > n:
            raise ct.ControlArgument(
                f"{name}: the system has {m} controls for {n} states "
                f"(over-actuated); choose an allocation: 'min-norm', a "
                f"vector of {m} weights, or 'lp'")
        return None
    if m <= n:
        raise ct.ControlArgument(
            f"{name}: expected None for a system with {m} controls for {n} "
            f"states (allocation is for more controls than states), got "
            f"{_short(value)}")
    if isinstance(value, str):
        options = {'method': value}
    elif isinstance(value, dict):
        options = known_keys(value, name, ('method', 'weights', 'eps',
                                           'bounds'), what='key')
        options.setdefault('method', 'min-norm')
    else:
        options = {'method': 'min-norm', 'weights': value}
    method = options['method']
    if not isinstance(method, str) or method not in ALLOCATIONS:
        raise ct.ControlArgument(
            f"{name}: expected None, 'min-norm', a vector of {m} weights, "
            f"'lp' or a dict with 'method' in {list(ALLOCATIONS)}, got "
            f"{_short(method)}")
    weights = _weights(options.get('weights', 1.0), m, f"{name} weights")
    if method == 'min-norm':
        extra = [key for key in ('eps', 'bounds') if key in options]
        if extra:
            raise ct.ControlArgument(
                f"{name}: {extra[0]!r} is an option of 'lp', not of "
                f"'min-norm'")
        return Allocation(method, weights)
    eps = positive_float(options.get('eps', LP_EPS), f"{name} eps")
    bounds = options.get('bounds', input_limits)
    if bounds is not None:
        bounds = input_bounds(bounds, f"{name} bounds", m)
    return Allocation(method, weights, eps, bounds)


def allocation_matrix(G, weights=None):
    """The linear allocation of a wide (or square) control map.

    Parameters
    ----------
    G : (n, m) array_like
        Control map, ``m >= n``, of full row rank.
    weights : array_like, optional
        Per-input weights ``w`` (positive); default ones.

    Returns
    -------
    (m, n) ndarray
        ``A = W^-1 G^T (G W^-1 G^T)^-1``: ``A r`` is the solution of
        ``G u = r`` that minimises ``sum_j w_j u_j^2``; the pseudo-inverse
        for unit weights, ``G^-1`` for a square ``G``.

    Raises
    ------
    ControlArgument
        If ``G W^-1 G^T`` is singular or badly conditioned (1-norm
        condition number at least ``MAX_CONDITION``): ``G`` has not full
        row rank, some state direction no control reaches.

    Examples
    --------
    >>> import numpy as np
    >>> import neuroadapt_ctrl as nac
    >>> G = np.array([[1.0, 1.0]])
    >>> nac.allocation_matrix(G)              # split evenly
    array([[0.5],
           [0.5]])
    >>> nac.allocation_matrix(G, [1.0, 3.0])  # u_2 costs three times more
    array([[0.75],
           [0.25]])
    """
    G = as_finite_array(G, 'G')
    if G.ndim != 2 or G.shape[1] < G.shape[0]:
        raise ct.ControlDimension(
            f"G: expected an (n, m) matrix with m >= n, got shape {G.shape}")
    w = _weights(1.0 if weights is None else weights, G.shape[1], 'weights')
    A = _kernels.allocation_map(np.ascontiguousarray(G), 1.0 / w,
                                MAX_CONDITION)
    if A.size == 0:
        raise ct.ControlArgument(
            f"G: G W^-1 G^T is singular or badly conditioned (G has not "
            f"full row rank): {_short(G)}")
    return A


class _LinearProgram:
    """Bodson's mixed allocation LP for one size, its constant parts built once.

    Variables ``z = [u (m), s (m), e+ (n), e- (n)]``: minimise
    ``eps w . s + sum(e+ + e-)`` subject to ``G u - e+ + e- = r``,
    ``u - s <= 0``, ``-u - s <= 0`` (so ``s_j >= |u_j|``) and the bounds.

    The demand ``r`` enters the constraints only, never the cost, so an
    optimal basis stays optimal (dual feasible) for any other ``r`` at
    which it is primal feasible.  Each solution's pattern (which ``u_j``
    sit at a bound or at zero, which rows are unmet and with what sign) is
    kept, and the next call with the same ``G`` and bounds first solves
    that pattern's ``n x n`` system: when its ``u`` and errors keep their
    intervals and signs, it is the optimum, without calling `linprog`
    (the fixed point and neighbouring time steps mostly stay on one
    basis).  Where the optimum is not unique, this keeps the last one.
    """

    def __init__(self, n, m, weights, eps):
        self.n, self.m = n, m
        self.cost = np.concatenate([np.zeros(m), eps * weights, np.ones(2 * n)])
        eye, zeros = np.eye(m), np.zeros((m, 2 * n))
        self.A_ub = np.block([[eye, -eye, zeros], [-eye, -eye, zeros]])
        self.b_ub = np.zeros(2 * m)
        self.slack_part = np.hstack([np.zeros((n, m)), -np.eye(n), np.eye(n)])
        self.free = [(0.0, None)] * (m + 2 * n)
        self.pattern = None     # (G, lower, upper, fixed, free, unmet, signs)
        self.calls = self.reused = 0

    def __call__(self, G, r, lower, upper):
        self.calls += 1
        u = self._reuse(G, r, lower, upper)
        if u is not None:
            self.reused += 1
            return u
        from scipy.optimize import linprog
        m = self.m
        bounds = [(None if np.isinf(lo) else lo, None if np.isinf(hi) else hi)
                  for lo, hi in zip(lower, upper)] + self.free
        result = linprog(self.cost, A_ub=self.A_ub, b_ub=self.b_ub,
                         A_eq=np.hstack([G, self.slack_part]), b_eq=r,
                         bounds=bounds, method='highs')
        if result.status != 0:      # cannot happen for finite data: NaN says so
            self.pattern = None
            return np.full(m, np.nan)
        u = np.minimum(np.maximum(result.x[:m], lower), upper)
        self._remember(G, r, u, lower, upper)
        return u

    def _remember(self, G, r, u, lower, upper, tol=1e-9):
        """Keep the solution's pattern, if it has exactly n unknowns."""
        scale = tol * (1.0 + np.abs(u))
        fixed = np.where(np.abs(u - lower) <= scale, lower,
                         np.where(np.abs(u - upper) <= scale, upper,
                                  np.where(np.abs(u) <= scale, 0.0, np.nan)))
        free = np.isnan(fixed)
        error = G @ u - r
        unmet = np.abs(error) > tol * (1.0 + np.abs(r))
        self.pattern = None
        if free.sum() + unmet.sum() == self.n:
            self.pattern = (G.copy(), lower.copy(), upper.copy(),
                            np.where(free, 0.0, fixed), free, unmet,
                            np.sign(u[free]), np.sign(error[unmet]))

    def _reuse(self, G, r, lower, upper):
        """The optimum for `r` on the kept basis, or None if it does not hold."""
        if self.pattern is None:
            return None
        G0, lower0, upper0, fixed, free, unmet, usign, esign = self.pattern
        if not (np.array_equal(G, G0) and np.array_equal(lower, lower0)
                and np.array_equal(upper, upper0)):
            return None
        # G[:, free] u_free - I[:, unmet] e_unmet = r - G u_fixed
        M = np.hstack([G[:, free], -np.eye(self.n)[:, unmet]])
        try:
            z = np.linalg.solve(M, r - G @ fixed)
        except np.linalg.LinAlgError:
            return None
        k = int(free.sum())
        u_free, e = z[:k], z[k:]
        if not (np.all(np.sign(u_free) == usign) and np.all(np.sign(e) == esign)
                and np.all(u_free > lower[free]) and np.all(u_free < upper[free])):
            return None
        u = fixed.copy()
        u[free] = u_free
        return u


def allocate_lp(G, r, lower=-np.inf, upper=np.inf, weights=None, eps=LP_EPS):
    """Allocate a demand by linear programming within actuator bounds.

    Solves Bodson's mixed formulation: minimise ``||G u - r||_1 + eps
    ||W u||_1`` subject to ``lower <= u <= upper``, ``W = diag(w)``.

    Parameters
    ----------
    G : (n, m) array_like
        Control map.
    r : (n,) array_like
        Demand.
    lower, upper : float or (m,) array_like
        Bounds (``inf`` for none).
    weights : array_like, optional
        Per-input effort weights ``w``; default ones.
    eps : float
        Weight of the effort term (small: the error term comes first).

    Returns
    -------
    (m,) ndarray
        ``u``: meets a demand the bounds allow exactly with the least
        weighted 1-norm effort, provided ``eps`` is below one over the
        weighted effort one unit of demand costs; otherwise the closest
        the bounds allow (1-norm of the error).

    Examples
    --------
    >>> import numpy as np
    >>> import neuroadapt_ctrl as nac
    >>> G = np.array([[1.0, 1.0, 1.0]])
    >>> nac.allocate_lp(G, [2.5], -1.0, 1.0, weights=[1, 2, 3]).round(9)
    array([1. , 1. , 0.5])
    >>> nac.allocate_lp(G, [5.0], -1.0, 1.0).round(9)      # beyond the bounds
    array([1., 1., 1.])
    """
    from .actuator import input_bounds
    G = as_finite_array(G, 'G')
    if G.ndim != 2:
        raise ct.ControlDimension(
            f"G: expected an (n, m) matrix, got shape {G.shape}")
    n, m = G.shape
    r = as_finite_array(r, 'r', (n,))
    lower, upper = input_bounds((lower, upper), 'bounds', m)
    w = _weights(1.0 if weights is None else weights, m, 'weights')
    lp = _LinearProgram(n, m, w, positive_float(eps, 'eps'))
    return lp(G, r, lower, upper)


class LinearProgramStep:
    """The LP allocation at one state, as the kernels' ``allocator``.

    ``allocate(r)`` returns ``u`` and the unmet part ``G u - r``.
    """

    def __init__(self, lp, G, lower, upper):
        self.lp, self.G, self.lower, self.upper = lp, G, lower, upper

    def allocate(self, r):
        u = self.lp(self.G, r, self.lower, self.upper)
        return u, self.G @ u - r


class LinearProgramAllocator:
    """What the controller keeps of an 'lp' allocation: the LP and bounds."""

    def __init__(self, allocation, n, m):
        from .actuator import _Actuator
        self.lp = _LinearProgram(n, m, allocation.weights, allocation.eps)
        unbounded = (np.full(m, -np.inf), np.full(m, np.inf))
        self.limits = _Actuator(allocation.bounds or unbounded, m, n, None)

    def at(self, t, x, G, params):
        """The allocator at a state (bounds may depend on it)."""
        lower, upper = self.limits.bounds(t, x, params)
        return LinearProgramStep(self.lp, G, lower, upper)
