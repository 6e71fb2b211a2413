"""The control solution: solve ``G V = H - dhat(V)`` for the augmented control.

Fixed-point iteration (paper eq. 84), ``V_{k+1} = G^-1 (H - dhat(V_k))``,
or in closed form when ``dhat`` does not depend on ``V`` (eq. 10); or
Newton-Raphson, the alternative the paper names (section 2.4).
"""

import enum
from typing import NamedTuple

import numpy as np
import control as ct

from . import _kernels
from ._validation import (_short, as_finite_array, callable_of, instance_of,
                          positive_int, relative_tolerance)
from .basis import factor_tables

__all__ = ['SolverStatus', 'SolveResult', 'ControlSolveError',
           'solve_fixed_point', 'solve_newton', 'contraction_bound', 'SOLVERS']


class SolverStatus(enum.IntEnum):
    """Outcome of one control solve, as reported on ``solver_status``.

    Examples
    --------
    >>> from neuroadapt_ctrl import SolverStatus
    >>> SolverStatus(1).name
    'NOT_CONVERGED'
    """

    CONVERGED = 0       #: residual within tolerance
    NOT_CONVERGED = 1   #: iteration limit reached
    SINGULAR = 2        #: ``G`` singular or badly conditioned
    NONFINITE = 3       #: non-finite inputs or iterates


class SolveResult(NamedTuple):
    """Result of one control solve (a named tuple).

    Parameters
    ----------
    V : ndarray
        Augmented control ``[U; Us]``.
    dhat : ndarray
        Everything but ``G V`` on the left, at ``V``.
    iterations : int
        Number of ``G^-1`` applications (or Newton steps).
    residual : float
        ``||G V + dhat(V) - H||_inf``.
    status : SolverStatus
        Outcome.
    rate : float
        Local contraction estimate: the ratio of the last two step lengths
        (0 when fewer than two steps were taken).  Near or above 1, the map
        does not contract there.

    Examples
    --------
    >>> import numpy as np
    >>> from neuroadapt_ctrl import SolveResult, SolverStatus
    >>> SolveResult(np.zeros(1), np.zeros(1), 3, 1e-12,
    ...             SolverStatus.CONVERGED).iterations
    3
    """

    V: np.ndarray           #: augmented control [U; Us]
    dhat: np.ndarray        #: everything but G V on the left, at V
    iterations: int         #: number of G^-1 applications
    residual: float         #: ||G V + dhat(V) - H||_inf
    status: SolverStatus    #: outcome
    rate: float = 0.0       #: ratio of the last two step lengths


#: The solvers a model-following controller can use
SOLVERS = ('fixed-point', 'newton')

#: A fixed-point rate this close to 1 barely contracts: more iterations
#: rarely help, since the weights that slow it keep growing
SLOW_RATE = 0.9
#: From this rate on an iteration limit is a slow contraction: Newton's cure
SLOW_CONTRACTION = 0.5

#: Condition number (1-norm) above which G counts as singular
MAX_CONDITION = 1e12


def invert_control_map(G):
    """Inverse of ``G``, or None when it is singular or badly conditioned.

    The package's one test (`_kernels.invert`): a zero pivot, or a 1-norm
    condition number not below `MAX_CONDITION`.
    """
    G = np.ascontiguousarray(G, dtype=float)
    Ginv = _kernels.invert(G, MAX_CONDITION)
    return Ginv if Ginv.size else None


class _Callbacks:
    """A Python ``dhat`` (and its Jacobian) in the kernels' solve, each
    result checked for its shape (O(1): these are the public helpers, not
    the loop's solve)."""

    def __init__(self, value, jacobian=None, n=None):
        self._value, self._jacobian, self.n = value, jacobian, n

    def value(self, V):
        d = np.asarray(self._value(V), dtype=float)
        if self.n is not None and d.shape != (self.n,):
            raise ct.ControlDimension(
                f"dhat(V): expected {self.n} values, got shape {d.shape}")
        return d

    def jacobian(self, V):
        J = np.asarray(self._jacobian(V), dtype=float)
        if self.n is not None and J.shape != (self.n, self.n):
            raise ct.ControlDimension(
                f"jacobian(V): expected shape {(self.n, self.n)}, got shape "
                f"{J.shape}")
        return J


def _check_problem(G, Ginv, H, V0, tol, maxiter, newton):
    """The public solvers' arguments, checked at the door."""
    G = as_finite_array(G, 'G')
    if G.ndim != 2 or G.shape[0] != G.shape[1]:
        raise ct.ControlDimension(
            f"G: expected a square matrix, got shape {G.shape}")
    n = G.shape[0]
    if not newton:
        if Ginv is None:
            raise ct.ControlArgument(
                "Ginv: expected the inverse of G, got None (invert_control_map "
                "returns None when G is singular or badly conditioned: there "
                "is no fixed point to iterate to)")
        as_finite_array(Ginv, 'Ginv', (n, n))
    as_finite_array(H, 'H', (n,))
    as_finite_array(V0, 'V0', (n,))
    relative_tolerance(tol, 'tol')
    positive_int(maxiter, 'maxiter')
    return n


#: Kernel data of networks with no channel: dhat is the callback's alone
_NO_NETWORK = (np.zeros((0, 1)),
               (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64),
                np.zeros(0, dtype=np.int64)),
               *factor_tables([]))


def _solve(G, Ginv, H, V0, tol, maxiter, newton, known):
    G = np.ascontiguousarray(G, dtype=float)
    Ginv = np.ascontiguousarray(G if Ginv is None else Ginv, dtype=float)
    H, V0 = np.asarray(H, dtype=float), np.asarray(V0, dtype=float)
    folded, layout, tables, objects = _NO_NETWORK
    V, d, k, residual, status, rate = _kernels.plain.iterate(
        G, Ginv, H, V0, folded, float(tol), int(maxiter),
        _kernels.newton_flag(newton), MAX_CONDITION, layout, tables, objects,
        known, None)
    return SolveResult(V, known.value(V), int(k), float(residual),
                       SolverStatus(status), float(rate))


def solve_fixed_point(Ginv, G, H, dhat, V0, tol, maxiter, iterative=True):
    """Solve ``G V + dhat(V) = H`` by fixed-point iteration.

    Parameters
    ----------
    Ginv, G : (n, n) ndarray
        The control map and its inverse (see `invert_control_map`).
    H : (n,) ndarray
        Right-hand side.
    dhat : callable
        ``dhat(V) -> (n,)``, everything on the left that is not ``G V``.
    V0 : (n,) ndarray
        First iterate.
    tol : float
        Stop when ``||G V + dhat(V) - H||_inf <= tol * max(||G V||_inf,
        ||dhat(V)||_inf, ||H||_inf)``.
    maxiter : int
        Iteration limit.
    iterative : bool
        False when `dhat` does not depend on ``V``: one step is exact.

    Returns
    -------
    SolveResult
        The last iterate, ``dhat`` there, the number of ``G^-1``
        applications, the residual norm and the `SolverStatus`.

    Examples
    --------
    A scalar contraction, ``2 v + 0.5 sin v = 1``:

    >>> import numpy as np
    >>> from neuroadapt_ctrl.solver import solve_fixed_point
    >>> G = np.array([[2.0]])
    >>> res = solve_fixed_point(np.linalg.inv(G), G, np.array([1.0]),
    ...                         lambda v: 0.5 * np.sin(v), np.zeros(1),
    ...                         1e-12, 50)
    >>> bool(abs(2 * res.V[0] + 0.5 * np.sin(res.V[0]) - 1) < 1e-12)
    True
    """
    n = _check_problem(G, Ginv, H, V0, tol, maxiter, False)
    callable_of(dhat, 'dhat', 'dhat(V)')
    return _solve(G, Ginv, H, V0, tol, maxiter if iterative else 1, False,
                  _Callbacks(dhat, n=n))


class ControlSolveError(RuntimeError):
    """A control solve failed during a simulation (see `SolverStatus`).

    Raised by the approximate system's update under ``on_failure='raise'``;
    the message gives the time, the state and the reason.

    Examples
    --------
    >>> import neuroadapt_ctrl as nac
    >>> issubclass(nac.ControlSolveError, RuntimeError)
    True
    """


#: Diverging: over the recent window the state's size grew by this factor
DIVERGING_GROWTH = 4.0


class SolveHistory:
    """A small record of the recent solves, kept by the block that raises.

    One entry per distinct time (``t``, the state ``X`` and the solve's
    residual), the last `length` of them, and the first entry of the run;
    O(1) per call.  A time not after the run's first starts a new run.
    Read only when a solve fails, to tell a diverging loop from a map that
    does not contract (`failure_message`).  The entries live in arrays
    that `_kernels.record_solve` fills in place, on the Python path and in
    a compiled loop alike (`neuroadapt_ctrl.compiled`).
    """

    def __init__(self, nstates, length=32):
        self.nstates, self.length = nstates, length
        self.meta = np.array([0.0, np.nan, np.nan])   # count, last t, first t
        self.times = np.zeros(length)
        self.states = np.zeros((length, nstates))
        self.residuals = np.zeros(length)
        self.first_state = np.zeros(nstates)

    def arrays(self):
        """The arrays `_kernels.record_solve` takes after ``meta``."""
        return (self.meta, self.times, self.states, self.residuals,
                self.first_state)

    def clear(self):
        self.meta[:] = (0.0, np.nan, np.nan)

    @property
    def count(self):
        """Solves recorded in this run."""
        return int(self.meta[0])

    @property
    def last_t(self):
        return None if not self.meta[0] else float(self.meta[1])

    @property
    def first(self):
        return None if not self.meta[0] else (float(self.meta[2]),
                                              self.first_state.copy())

    def record(self, t, x, residual):
        _kernels.plain.record_solve(*self.arrays(), float(t),
                                    np.asarray(x, dtype=float),
                                    float(residual))

    def window(self):
        """The recorded entries ``(t, X, residual)``, oldest first."""
        k, n = int(self.meta[0]), self.length
        order = range(k) if k <= n else [(k + i) % n for i in range(n)]
        return [(float(self.times[i]), self.states[i].copy(),
                 float(self.residuals[i])) for i in order]

    def __getstate__(self):                 # a fresh history after pickling
        return {'nstates': self.nstates, 'length': self.length}

    def __setstate__(self, state):
        self.__init__(state['nstates'], state['length'])


def growth(history, t, x, residual):
    """The state's and residual's growth over the recent window.

    Returns ``(diverging, text)``: `diverging` when the state's size
    ``||X||_inf`` rose at every recorded time of the window's last half and
    grew by `DIVERGING_GROWTH` or more over it, against the larger of its
    size at the window's start and at the run's start: a ratio, so the
    test means the same whatever the state's units (a state that moves from
    rest towards a reference leaves the window's start behind only by what
    it moved); `text` the numbers, with no unit of time assumed.
    """
    window = [entry for entry in history.window() if entry[0] < t]
    size = float(np.max(np.abs(x), initial=0.0))
    if not window:
        return False, f"|X| = {size:.3g}"
    t_old, x_old, r_old = window[0]
    size_old = float(np.max(np.abs(x_old), initial=0.0))
    size0 = float(np.max(np.abs(history.first[1]), initial=0.0))
    sizes = [float(np.max(np.abs(entry[1]), initial=0.0))
             for entry in window] + [size]
    recent = sizes[len(sizes) // 2:]
    rising = all(b >= a for a, b in zip(recent, recent[1:]))
    residuals = [entry[2] for entry in window]
    text = (f"|X| went from {size_old:.3g} at t = {t_old:.6g} to {size:.3g} "
            f"(|X(0)| = {size0:.3g}), the residual to {residual:.3g} from at "
            f"most {max(residuals):.3g}")
    reference = max(size_old, size0)
    diverging = rising and reference > 0 and \
        size >= DIVERGING_GROWTH * reference
    return diverging, text


def failure_message(status, t, x, rate=0.0, residual=float('nan'),
                    history=None, singular=None, nslack=0,
                    solver='fixed-point', nonfinite=None):
    """Text of a failed solve: the time, the state, the cause and the remedy.

    An iteration limit (status 1) is told apart by its cause, in the words
    of the `solver` in use: the loop is diverging (`growth` over the
    `history`); for the fixed point, the map does not contract at this
    state (`rate` at or above 1), barely contracts, contracts slowly, or
    contracts but too slowly for ``nac_maxiter``; for Newton, its damped
    steps stopped lowering the residual.  With slack controls (`nslack`)
    the slack poles are named as a cause too.  A singular ``G`` (status 2)
    gives `singular`, the split's reason (`ModelSplit.singular_reason`),
    when known; a non-finite value (status 3), `nonfinite`, the split's
    function that gave it (`ModelSplit.nonfinite_reason`), when known.  A
    remedy is named only where the tests show it helps, and never the
    solver already in use.
    """
    status = SolverStatus(status)
    where = (f"at t = {t:.6g}, X = "
             f"{np.array2string(np.asarray(x), precision=5)}: ")
    if status == SolverStatus.NOT_CONVERGED:
        diverging, numbers = (False, None) if history is None else \
            growth(history, t, x, residual)
        state = f"; the state is not blowing up: {numbers}" \
            if numbers and 'went' in numbers else \
            f", {numbers}" if numbers else ""
        if diverging:
            text = (f"the control solve did not converge: the loop is "
                    f"diverging ({numbers}; rate {rate:.3g}); the state "
                    f"blows up, so raising nac_maxiter only moves the failure "
                    f"later: the cause is the loop's dynamics (can the plant "
                    f"follow the nominal model from here?), not the solve; "
                    f"no remedy is known to this message")
        elif solver == 'newton':
            text = (f"the Newton solve did not converge within nac_maxiter "
                    f"steps (residual {residual:.3g}{state}): its damped "
                    f"steps stopped lowering the residual of G V + dhat(V) "
                    f"= H, so near V0 = [Ud; 0] the networks' output leaves "
                    f"no solution, or the Jacobian G + dhat'(V) is nearly "
                    f"singular on the way; no remedy is known to this "
                    f"message")
        elif rate >= 1:
            text = (f"the control solve did not converge: the map V -> G^-1 "
                    f"(H - dhat(V)) does not contract at this state (rate "
                    f"estimate {rate:.3g} >= 1, residual {residual:.3g}"
                    f"{state}); raising nac_maxiter cannot help: "
                    f"solver='newton' (docs: guide, 'The solver's "
                    f"diagnostics')")
        elif rate >= SLOW_RATE:
            text = (f"the control solve did not converge within nac_maxiter "
                    f"iterations: the map barely contracts (rate estimate "
                    f"{rate:.3g}, near 1; residual {residual:.3g}), which "
                    f"is where the weights grow towards the limit "
                    f"||G^-1|| ||W|| ~ 1. Raising nac_maxiter only helps "
                    f"while the rate stays below 1: solver='newton' "
                    f"(quadratic, whatever the rate)")
        elif rate >= SLOW_CONTRACTION:
            text = (f"the control solve did not converge within nac_maxiter "
                    f"iterations: the map contracts slowly (rate estimate "
                    f"{rate:.3g}, residual {residual:.3g}), each iteration "
                    f"gaining a factor {rate:.2g} only, and the rate rises "
                    f"as the weights grow, so more iterations only move the "
                    f"failure later: solver='newton' (a few iterations "
                    f"whatever the rate)")
        else:
            text = (f"the control solve did not converge within nac_maxiter "
                    f"iterations, though the map contracts (rate estimate "
                    f"{rate:.3g} < 1, residual {residual:.3g}): raise "
                    f"nac_maxiter")
        if nslack and not diverging and solver != 'newton':
            text += (f"; or the slack matrix: where a slack pole of C is not "
                     f"stable the following error grows along the "
                     f"{nslack} direction(s) no control acts on, and no "
                     f"solver can keep up (nac.score_slack(nominal_model, C) "
                     f"reports them, nac.design_slack places them)")
    elif status == SolverStatus.SINGULAR:
        text = ("G became ill-conditioned along the trajectory: " + (
            singular if singular is not None else
            "G = [g0(X) C(X)] is singular or badly conditioned"))
    elif nonfinite is not None:
        text = f"a non-finite value reached the controller: {nonfinite}"
    else:
        text = ("a non-finite value reached the controller (the loop has "
                "diverged)")
    return where + text


def solve_newton(G, H, dhat, jacobian, V0, tol, maxiter):
    """Solve ``G V + dhat(V) = H`` by Newton-Raphson.

    Parameters
    ----------
    G, H, dhat, V0, tol, maxiter
        As in `solve_fixed_point`.
    jacobian : callable
        ``jacobian(V) -> (n, n)``, the derivative of `dhat`.

    Returns
    -------
    SolveResult
        ``iterations`` counts Newton steps.

    Examples
    --------
    >>> import numpy as np
    >>> from neuroadapt_ctrl.solver import solve_newton
    >>> G = np.array([[2.0]])
    >>> res = solve_newton(G, np.array([1.0]), lambda v: 0.5 * np.sin(v),
    ...                    lambda v: np.diag(0.5 * np.cos(v)), np.zeros(1),
    ...                    1e-14, 20)
    >>> bool(abs(2 * res.V[0] + 0.5 * np.sin(res.V[0]) - 1) < 1e-14)
    True
    """
    n = _check_problem(G, None, H, V0, tol, maxiter, True)
    callable_of(dhat, 'dhat', 'dhat(V)')
    callable_of(jacobian, 'jacobian', 'jacobian(V)')
    return _solve(G, None, H, V0, tol, maxiter, True,
                  _Callbacks(dhat, jacobian, n=n))


def contraction_bound(G, networks, W):
    """The paper's sufficient condition for the fixed point, made correct.

    The map ``V -> G^-1 (H - dhat(X, V))`` contracts when

        ||G^-1||_2 sqrt(sum_i (||W_i|| L_i)^2) < 1,

    with ``L_i`` the Lipschitz constant of channel ``i``'s basis in ``V``
    (`KroneckerBasis.control_lipschitz`).  The appendix's
    ``||G^-1|| ||W|| < 1`` takes ``L_i = 1``, which products of
    ``[1, sin, cos]`` factors do not have.  The bound is sufficient, not
    necessary: the ``solver_rate`` output measures the local rate.

    Parameters
    ----------
    G : (n, n) or (n, m) array_like
        The control map ``[g0(X) C(X)]``, or a wide ``g0(X)`` (m > n; the
        bound is then that of the minimum-norm allocation ``G^+``).
    networks : ChannelNetworks
        The networks.
    W : array_like
        Flat weights.

    Returns
    -------
    float
        The bound; below 1 guarantees convergence from any start.

    Examples
    --------
    >>> import numpy as np
    >>> import neuroadapt_ctrl as nac
    >>> nets = nac.ChannelNetworks([nac.KroneckerBasis(us={0: 'trig'}), None])
    >>> G = np.array([[0.0, 10.0], [1.0, 10.0]])
    >>> W = np.array([0.0, 0.3, 0.4])      # ||W_0|| = 0.5, L_0 = 1
    >>> round(nac.contraction_bound(G, nets, W), 4)    # ||G^-1||_2 = 1.416
    0.708
    """
    from .networks import ChannelNetworks
    instance_of(networks, ChannelNetworks, 'networks')
    n = networks.nstates
    G = as_finite_array(G, 'G')
    if G.ndim != 2 or G.shape[0] != n or G.shape[1] < n:
        raise ct.ControlDimension(
            f"G: expected a ({n}, {n}) control map, or a wide ({n}, m) one, "
            f"got shape {G.shape}")
    if G.shape[1] == n:
        Ginv = invert_control_map(G)
        if Ginv is None:
            raise ct.ControlArgument(
                f"G: expected a nonsingular control map (the bound is "
                f"||G^-1|| times the networks' gain), got a singular or badly "
                f"conditioned G = {_short(G)}")
    else:       # the minimum-norm allocation G^+
        Ginv = np.linalg.pinv(G)
    gain = np.linalg.norm(Ginv, 2)
    terms = [np.linalg.norm(w) * basis.control_lipschitz()
             for basis, w in zip(networks.bases, networks.split(np.asarray(W)))
             if basis is not None]
    return float(gain * np.sqrt(np.sum(np.square(terms))))
