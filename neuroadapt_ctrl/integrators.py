"""Fixed-step integrators that `scipy.integrate.solve_ivp` accepts.

The paper integrates with fixed-step fourth-order Runge-Kutta, ``dt = 0.01``.
`RK4` is an `OdeSolver` subclass, so python-control uses it as it is:
``ct.input_output_response(sys, T, U, X0, solve_ivp_method=nac.RK4,
solve_ivp_kwargs={'step': 0.01})``.
"""

import warnings

import numpy as np
from scipy.integrate import OdeSolver, DenseOutput

from ._validation import _short, all_finite
from .drivers import hermite, rk4_combine, rk4_stage

#: The formulas as Python (numpy) here: the compiled loop compiles them
_hermite = getattr(hermite, 'py_func', hermite)
_rk4_combine = getattr(rk4_combine, 'py_func', rk4_combine)

__all__ = ['RK4']

#: The paper's step, RK4's default
DEFAULT_STEP = 0.01


def rk4_step(fun, t, y, f, h):
    """One classical RK4 step of ``y' = fun(t, y)`` from ``(t, y)``.

    The one source of the formula: `RK4` steps with it, and the sampled
    loop (`neuroadapt_ctrl.sampled`) integrates its plant over a sample
    with it.

    Parameters
    ----------
    fun : callable
        ``fun(t, y) -> y'``.
    t : float
    y : ndarray
    f : ndarray
        ``fun(t, y)``, the first stage (the caller may have it already).
    h : float
        Step.

    Returns
    -------
    ndarray or None
        The state at ``t + h``; None when a stage or the result is not
        finite (a right-hand side at a NaN state only hides where the
        divergence happened, so evaluation stops at the first one).
    """
    def stage(a, k):
        state = np.empty(y.shape)
        return fun(t + a, state) if rk4_stage(state, y, a, k) else None

    k2 = stage(h / 2, f)
    k3 = None if k2 is None else stage(h / 2, k2)
    k4 = None if k3 is None else stage(h, k3)
    y_new = None if k4 is None else _rk4_combine(y, h, f, k2, k3, k4)
    return y_new if y_new is not None and all_finite(y_new) else None


#: RK4 is stable for ``h |lambda| <= 2.785`` on the negative real axis
#: (about 2.83 on the imaginary one): a step past it diverges on its own
RK4_STABILITY = 2.785


def central_jacobian(fun, z, steps):
    """``d fun / dz`` at `z` by central differences, coordinate ``j``
    stepped by ``steps[j]``.

    Shared by the package's difference Jacobians in Python; each caller
    picks its steps (in its own states' units).

    Parameters
    ----------
    fun : callable
        ``fun(z) -> (m,)`` (or ``(m, N)`` for an ``(n, N)`` `z`).
    z : array_like
        ``(n,)``, or ``(n, N)``: `N` points at once, the same step along
        each point's coordinate ``j``.
    steps : array_like
        ``(n,)`` positive steps, or one for all.

    Returns
    -------
    ndarray
        ``(m, n)`` (``(m, n, N)``): column ``j`` is ``(fun(z + h e_j) -
        fun(z - h e_j)) / (2 h)``, ``h = steps[j]``.

    Examples
    --------
    >>> import numpy as np
    >>> J = central_jacobian(lambda z: np.array([z[0] * z[1]]),
    ...                      np.array([2.0, 3.0]), 1e-6)
    >>> bool(np.allclose(J, [[3.0, 2.0]], rtol=1e-9))
    True
    """
    z = np.asarray(z, dtype=float)
    n = z.shape[0]
    steps = np.broadcast_to(np.asarray(steps, dtype=float), (n,))
    columns = []
    for j in range(n):
        # a step only in coordinate j, the same at every point
        e = np.zeros((n,) + (1,) * (z.ndim - 1))
        e[j] = steps[j]
        columns.append((np.asarray(fun(z + e), dtype=float)
                        - np.asarray(fun(z - e), dtype=float))
                       / (2 * steps[j]))
    if not columns:     # no coordinates: fun's size gives the rows
        value = np.asarray(fun(z), dtype=float)
        return np.empty(value.shape[:1] + (0,) + value.shape[1:])
    return np.stack(columns, axis=1)


def fastest_rate(rhs, t, x):
    """The largest ``|eigenvalue|`` of the loop's Jacobian at ``(t, x)``
    (central differences), NaN where the right-hand side cannot be
    evaluated there."""
    x = np.asarray(x, dtype=float)
    try:
        with warnings.catch_warnings(), np.errstate(all='ignore'):
            warnings.simplefilter('ignore')
            J = central_jacobian(lambda z: rhs(t, z), x,
                                 1e-6 * np.fmax(1.0, np.abs(x)))
        return float(np.abs(np.linalg.eigvals(J)).max()) \
            if np.all(np.isfinite(J)) else np.nan
    except Exception:   # noqa: BLE001 - a failed solve at a probe
        return np.nan


class RK4(OdeSolver):
    """Classical fourth-order Runge-Kutta with a fixed step.

    Steps land on ``t0 + k * step`` (the last one is shortened to end at
    ``t_bound``), so a time grid with spacing `step` is hit exactly.  Dense
    output is cubic Hermite interpolation, exact at the step ends.  The
    derivative at the end of a step is the first stage of the next one, so
    a step costs four evaluations.

    Parameters
    ----------
    fun, t0, y0, t_bound, vectorized
        As for every `scipy.integrate.OdeSolver`.
    step : float
        The step size (positive), default 0.01, the paper's.
    check_stability : bool
        Refuse a `step` past RK4's stability limit at the start (step
        times the largest ``|eigenvalue|`` of the Jacobian at ``(t0, y0)``,
        by differences, above `RK4_STABILITY`): a short run there ends on
        huge finite values with no error.  ``nac.simulate`` checks a step
        it is given itself, and names a default one where a run fails.
    **extraneous
        Other `solve_ivp` options (``rtol``, ``atol``, ...) are ignored with
        a warning, as scipy's solvers do.

    Examples
    --------
    ``y' = -y`` to ``t = 1``: RK4's error is of order ``step**4``.

    >>> import numpy as np
    >>> from scipy.integrate import solve_ivp
    >>> import neuroadapt_ctrl as nac
    >>> sol = solve_ivp(lambda t, y: -y, (0, 1), [1.0], method=nac.RK4,
    ...                 step=0.1, t_eval=[0.5, 1.0])
    >>> bool(abs(sol.y[0, -1] - np.exp(-1)) < 1e-6)
    True
    """

    def __init__(self, fun, t0, y0, t_bound, vectorized=False, step=DEFAULT_STEP,
                 check_stability=True, **extraneous):
        if extraneous:      # scipy only warns; a misspelt step is a mistake
            raise TypeError(
                f"RK4: unknown option {sorted(extraneous)[0]!r}; expected "
                f"'step' (the fixed step size)")
        super().__init__(fun, t0, y0, t_bound, vectorized)
        given = step
        try:
            step = float(step) if not isinstance(step, (str, bool)) \
                else np.nan
        except (TypeError, ValueError):
            step = np.nan
        if not np.isfinite(step) or step <= 0:
            raise ValueError(
                f"step: expected a positive step size, got {_short(given)}")
        if step > abs(t_bound - t0) > 0:    # one step: a failure would be
            raise ValueError(                # blamed on the system
                f"step: RK4's fixed step {step:g} is longer than the time "
                f"span {abs(t_bound - t0):g} (t0 = {t0:g}, t_bound = "
                f"{t_bound:g}), so the run would be one step; expected a "
                f"step well below the span")
        # one Jacobian, by differences: counted as such (njev), not as the
        # steps' evaluations
        rate = fastest_rate(self.fun_single, t0, self.y) \
            if check_stability else np.nan
        self.njev = int(bool(check_stability))
        if step * rate > RK4_STABILITY:
            # past it RK4 diverges on its own, and a short run ends on huge
            # finite states with no error
            raise ValueError(
                f"step: RK4 with a fixed step={step:g}, and the system's "
                f"fastest rate at the start is {rate:.3g} (the largest "
                f"|eigenvalue| of its Jacobian), so step x rate = "
                f"{step * rate:.3g} is past RK4's stability limit "
                f"{RK4_STABILITY:g}: the integration itself diverges; try a "
                f"smaller step, at most {RK4_STABILITY / rate:.3g}")
        self._h = step
        self.h_abs = step     # what OdeSolver.step_size reports
        self._t0 = t0
        self._count = 0
        self.f = self.fun(self.t, self.y)
        self._previous = None

    def _step_impl(self):
        t, y, f = self.t, self.y, self.f
        self._count += 1
        t_new = self._t0 + self.direction * self._count * self._h
        if self.direction * (t_new - self.t_bound) > 0:
            t_new = self.t_bound
        y_new = rk4_step(self.fun, t, y, f, t_new - t)
        if y_new is None:
            return False, f"non-finite state after t = {t:.6g} (diverged)"
        f_new = self.fun(t_new, y_new)
        self._previous = (t, y, f)
        self.t, self.y, self.f = t_new, y_new, f_new
        return True, None

    def _dense_output_impl(self):
        t, y, f = self._previous
        return _Hermite(t, self.t, y, self.y, f, self.f)


class _Hermite(DenseOutput):
    """Cubic Hermite interpolation on one step."""

    def __init__(self, t_old, t, y_old, y, f_old, f):
        super().__init__(t_old, t)
        self.h = t - t_old
        self.y_old, self.y_new = y_old, y
        self.f_old, self.f_new = f_old, f

    def _call_impl(self, t):
        t = np.asarray(t)
        if np.all(t == self.t):
            # the usual request, a grid point at the step's end: exact
            return np.multiply.outer(self.y_new, np.ones(t.shape))
        s = (t - self.t_old) / self.h
        column = (slice(None),) + (None,) * s.ndim   # states along axis 0
        return _hermite(self.y_old[column], self.f_old[column],
                        self.y_new[column], self.f_new[column], self.h, s)
