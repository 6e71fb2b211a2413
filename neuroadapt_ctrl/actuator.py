"""Actuator limits: the control the plant receives, and hedging.

A real actuator clips.  When the loop knows the limits, the plant and the
approximate system get the clipped control ``ua``, and the nominal model is
*hedged* (pseudo-control hedging, Johnson and Calise, 2001): it is moved
back by what the clipped part of the control would have done,

    Xn' = f*(Xn, Un) - h,    h = known(X, U) - known(X, Ua),

with ``known = f0 + g0 U`` (+ the known residual when the loop keeps it).
Then the control solution still keeps ``Xa = Xn``, the networks learn only
what the plant does differently from the model (never the saturation
deficit), and the nominal model asks no more of the plant than it can do.
"""

import numpy as np
import control as ct

from . import _kernels
from ._kernels import put
from ._signals import labels, no_states, static_system
from ._validation import _short, as_finite_array, callable_of, flag
from .solver import ControlSolveError

__all__ = ['create_actuator', 'saturation_report', 'SaturationReport']


def input_bounds(value, name, m):
    """(lower, upper) arrays of length m, lower < upper, inf allowed."""
    if callable(value):
        return callable_of(value, name, f"{name}(t, x, params)")
    if not isinstance(value, (tuple, list)) or len(value) != 2:
        raise ct.ControlArgument(
            f"{name}: expected (lower, upper) bounds or a callable "
            f"limits(t, x, params) -> (lower, upper), got {_short(value)}")
    bounds = []
    for k, bound in enumerate(value):
        try:
            # text and True are no bounds: '-1' or True would be a guess
            arr = np.asarray(bound, dtype=float) if np.asarray(
                bound).dtype.kind in 'iuf' else None
        except (TypeError, ValueError):
            arr = None
        if arr is None or np.isnan(arr).any() or arr.ndim > 1 \
                or arr.shape not in ((), (m,)):
            raise ct.ControlArgument(
                f"{name}[{k}]: expected a number or {m} numbers (inf for "
                f"none), got {_short(bound)}")
        bounds.append(np.broadcast_to(arr, (m,)).copy())
    lower, upper = bounds
    if not np.all(lower < upper):
        raise ct.ControlArgument(
            f"{name}: expected lower < upper for every input, got "
            f"{_short(lower)} and {_short(upper)}")
    return lower, upper


class _Actuator:
    """The actuator's output: ``[ua, u - ua, h]`` (`actuator_outputs`).

    `gain` is the hedge's ``g0`` (`_HedgeGain`) when the known part is
    affine, `known` the known model when it keeps its non-affine residual
    (the hedge is then two evaluations of it); neither: no hedge.
    """

    def __init__(self, limits, m, n, gain=None, known=None):
        self.limits, self.m, self.n = limits, m, n
        self.gain, self.known = gain, known

    def bounds(self, t, x, params):
        if not callable(self.limits):
            return self.limits
        value = self.limits(t, x, params)
        try:
            lower, upper = value
            lower = np.broadcast_to(np.asarray(lower, dtype=float), (self.m,))
            upper = np.broadcast_to(np.asarray(upper, dtype=float), (self.m,))
        except (TypeError, ValueError):
            raise ct.ControlDimension(
                f"input_limits(t, x, params): expected (lower, upper), each "
                f"a number or {self.m} numbers, got {_short(value)} at t = "
                f"{t:g}, x = {_short(x)}") from None
        if np.isnan(lower).any() or np.isnan(upper).any() \
                or not np.all(lower <= upper):
            raise ct.ControlArgument(
                f"input_limits(t, x, params): expected lower <= upper, no "
                f"NaN, got {_short(lower)} and {_short(upper)} at t = {t:g}, "
                f"x = {_short(x)}")
        return lower, upper

    def data(self, params, gain=None, bounds=None):
        """`actuator_outputs`' data: the bounds (the fixed limits, or
        `bounds` where they are a function of the state) and the parameters
        of the hedge's ``g0`` (packed by `gain` for the compiled loop's)."""
        lower, upper = self.limits if bounds is None else bounds
        return lower, upper, gain(params) if gain else params

    def __call__(self, t, states, inputs, params):
        m, n = self.m, self.n
        inputs = np.asarray(inputs, dtype=float)
        u, x = inputs[:m], inputs[m:]
        out = actuator_outputs(
            _kernels.plain, self.gain, m, n if self.gain is not None else 0,
            t, states, inputs,
            self.data(params, bounds=self.bounds(t, x, params)))
        if self.known is None:
            return out
        ua = out[:m]
        hedge = np.zeros(n) if np.array_equal(ua, u) else (
            np.asarray(self.known(t, x, u, params), float)
            - np.asarray(self.known(t, x, ua, params), float))
        return np.concatenate([out, hedge])


def actuator_outputs(kernels, g0, m, nhedge, t, _, inputs, data):
    """The actuator's outputs ``[ua, u - ua, h]`` from its inputs ``[u,
    x]``: ``u`` clipped to ``[lower, upper]``, the excess, and (`nhedge`
    entries, zero or ``x.size``) the hedge ``h = known(X, U) - known(X, Ua)
    = g0(X) (U - Ua)`` of the affine known part, `g0` called only when a
    control is clipped; ``data = (lower, upper, params of g0)``.

    The block's one function: the Python block calls it with its kernel
    set, the compiled loop writes it in."""
    lower, upper, params = data
    u, x = inputs[:m], inputs[m:]
    out = np.zeros(2 * m + nhedge)
    clipped = False
    for j in range(m):
        applied = min(max(u[j], lower[j]), upper[j])
        out[j] = applied
        out[m + j] = u[j] - applied
        clipped = clipped or applied != u[j]
    if clipped and nhedge > 0:
        put(out, 2 * m, kernels.matvec(g0(t, x, params), out[m:2 * m]))
    return out


class _HedgeGain:
    """``g0(X)`` of the split, as an array: the hedge's gain."""

    def __init__(self, split):
        self.split = split

    def __call__(self, t, x, params):
        return np.asarray(self.split.g0(t, x, params), dtype=float)


def create_actuator(input_limits, ninputs, nstates, split=None,
                    keep_residual=False, name='actuator'):
    """The actuator block: the control clipped to its limits, and the hedge.

    Parameters
    ----------
    input_limits : (array_like, array_like) or callable
        ``(lower, upper)``, each a number or one per input (``inf`` for
        none), or ``input_limits(t, x, params) -> (lower, upper)`` of the
        plant state.
    ninputs, nstates : int
        Sizes of ``U`` and ``X``.
    split : ModelSplit, optional
        The known model split; with it the block also outputs the hedge
        ``h = known(X, U) - known(X, Ua)`` (module notes).
    keep_residual : bool
        Whether the known part includes the split's non-affine residual
        (as in the approximate system).
    name : str
        System name.

    Returns
    -------
    NonlinearIOSystem
        Static; inputs ``u[j]`` (commanded) and ``x[i]``; outputs
        ``ua[j]`` (applied), ``u_excess[j] = u - ua`` and, with a split,
        ``hedge[i]``.

    Examples
    --------
    >>> import neuroadapt_ctrl as nac
    >>> act = nac.create_actuator(([-1.0], [2.0]), ninputs=1, nstates=1)
    >>> act.output(0.0, [], [3.0, 0.0])      # ua = 2, excess 1
    array([2., 1.])
    """
    m, n = int(ninputs), int(nstates)
    limits = input_bounds(input_limits, 'input_limits', m)
    flag(keep_residual, 'keep_residual')
    gain = known = None
    outputs = labels('ua', m) + labels('u_excess', m)
    if split is not None:
        if keep_residual:
            known = split.f
        else:
            gain = _HedgeGain(split)
        outputs += labels('hedge', n)
    return static_system(
        _Actuator(limits, m, n, gain, known), inputs=labels('u', m)
        + labels('x', n), outputs=outputs, name=name)


class _Hedged:
    """The nominal model's update, hedged: ``f*(Xn, Un) - h``."""

    def __init__(self, updfcn, m):
        self.updfcn, self.m = updfcn, m

    def __call__(self, t, x, u, params):
        try:
            return hedged_rates(self.model, self.m, t, x,
                                np.asarray(u, dtype=float), params)
        except ControlSolveError as error:
            # the function is the user's model, but what diverged is the
            # loop under the limits (an aircraft's: its integrators wound up)
            raise ControlSolveError(
                f"{error} (the block is the hedged nominal model: the "
                f"model's rates less what input_limits took off the "
                f"controls, so what diverged is the loop under the limits, "
                f"not the model function)") from None

    def model(self, t, x, u, params):
        return np.asarray(self.updfcn(t, x, u, params), dtype=float)


def hedged_rates(model, m, t, x, u, data):
    """The hedged nominal model's rates ``f*(Xn, Un) - h``, `u` its inputs
    ``[Un, h]``, `model` ``f*(t, xn, un, params)`` and `data` its
    parameters.

    The block's one function: the Python block calls it, the compiled loop
    writes it in."""
    return model(t, x, u[:m], data) - u[m:]


def hedged_model(nominal_model):
    """`nominal_model` with inputs ``hedge[i]`` subtracted from its rates."""
    n, m = nominal_model.nstates, nominal_model.ninputs
    hedged = ct.nlsys(
        _Hedged(nominal_model.updfcn, m), nominal_model.outfcn,
        states=nominal_model.state_labels,
        inputs=list(nominal_model.input_labels) + labels('hedge', n),
        outputs=nominal_model.output_labels, name=nominal_model.name,
        params=nominal_model.params)
    if nominal_model.nstates == 0:
        hedged.updfcn = no_states
    return hedged


class SaturationReport:
    """How often and how far the commanded control passed its limits.

    Parameters
    ----------
    fraction : ndarray, shape (m,)
        Fraction of the samples at which input ``j`` was clipped.
    max_excess : ndarray, shape (m,)
        ``max |u - ua|`` over the run.
    rms_excess : ndarray, shape (m,)
        RMS of ``u - ua`` over the run.

    Examples
    --------
    >>> import numpy as np
    >>> report = SaturationReport(np.array([0.02]), np.array([0.5]),
    ...                           np.array([0.01]))
    >>> print(report)
    u[0]: clipped at 2.0 % of the samples, by at most 0.5 (rms 0.01)
    """

    def __init__(self, fraction, max_excess, rms_excess):
        self.fraction, self.max_excess = fraction, max_excess
        self.rms_excess = rms_excess

    def __str__(self):
        return "\n".join(
            f"u[{j}]: clipped at {100 * self.fraction[j]:.1f} % of the "
            f"samples, by at most {self.max_excess[j]:.3g} (rms "
            f"{self.rms_excess[j]:.3g})" for j in range(self.fraction.size))


def saturation_report(resp):
    """Summarise the clipping of a loop built with ``input_limits``.

    Parameters
    ----------
    resp : TimeResponseData
        A simulation of a loop with actuator limits (outputs
        ``u_excess[j]``).

    Returns
    -------
    SaturationReport

    Examples
    --------
    >>> import numpy as np
    >>> import control as ct
    >>> import neuroadapt_ctrl as nac
    >>> from neuroadapt_ctrl.systems import van_der_pol
    >>> ex = van_der_pol.paper_example(input_limits=([-1.2], [1.2]))
    >>> resp = ct.input_output_response(ex.adaptive.sys, ex.timepts, 0,
    ...                                 ex.adaptive.X0)
    >>> report = nac.saturation_report(resp)
    >>> bool(report.fraction[0] > 0), bool(np.abs(nac.signal(resp, 'ua[0]')).max() <= 1.2)
    (True, True)
    """
    from .analysis import signals
    try:
        excess = signals(resp, 'u_excess')
    except ct.ControlArgument:
        raise ct.ControlArgument(
            "resp: no u_excess[j] outputs; simulate a loop built with "
            "input_limits=(lower, upper)") from None
    excess = as_finite_array(excess, 'u_excess')
    return SaturationReport(np.mean(excess != 0, axis=1),
                            np.abs(excess).max(axis=1),
                            np.sqrt(np.mean(excess ** 2, axis=1)))
