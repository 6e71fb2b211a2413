"""The known model split into an affine part, and the slack matrix.

``f(X, U) = f0(X) + g0(X) U + r(X, U)`` with ``f0(X) = f(X, 0)`` and
``g0(X) = df/dU (X, 0)`` (paper eqs. 23-24); ``r`` is zero for a
control-affine model.  With fewer controls than states, a slack matrix
``C(X)`` (n x (n-m)) squares the control map: ``G(X) = [g0(X)  C(X)]``.
"""

import copy

import numpy as np
import control as ct

from ._validation import (_short, as_finite_array, callable_of, instance_of,
                          model_with_states, positive_float, positive_int)
from ._memo import once_per_params
from . import _kernels
from ._kernels import put_column, put_columns
from .solver import MAX_CONDITION, invert_control_map

__all__ = ['ModelSplit', 'split_model', 'control_case']


def _constant_or_callable(value, name, shape):
    """Return ``fun(t, x, params)``: a constant matrix or the user's callable."""
    if callable(value):
        return callable_of(value, name, f"{name}(t, x, params)"), False
    matrix = as_finite_array(value, name)
    if matrix.ndim == 1 and shape[1] == 1:
        matrix = matrix.reshape(-1, 1)
    if matrix.shape != shape:
        raise ct.ControlDimension(
            f"{name}: expected shape {shape}, got shape {matrix.shape}")
    return _Constant(matrix.copy()), True


class _Constant:
    """``fun(t, x, params)`` returning a constant matrix."""

    def __init__(self, matrix):
        self.matrix = matrix

    def __call__(self, t, x, params):
        return constant_value(t, x, self.matrix)


def constant_value(t, x, data):
    """A constant's value (`_Constant`), its data at every state.

    The block's one function: the Python block calls it, the compiled loop
    writes it in."""
    return data


class ModelSplit:
    """Known model ``f0(X) + g0(X) U`` (+ residual), with its slack matrix.

    Parameters
    ----------
    f0 : callable
        ``f0(t, x, params) -> (nstates,)``, the drift ``f(X, 0)``.
    g0 : callable or array_like
        ``g0(t, x, params) -> (nstates, ninputs)``, the control map
        ``df/dU(X, 0)``, or a constant matrix.
    nstates, ninputs : int
        Sizes of X and U.  With ``ninputs > nstates`` (over-actuated) the
        control map ``G = g0`` is wide and the controller allocates (its
        ``allocation=`` option).
    slack : callable or array_like, optional
        Slack matrix ``C(X)``, shape ``(nstates, nstates - ninputs)``, as a
        constant or ``C(t, x, params)``.  Required when
        ``ninputs < nstates``, not allowed otherwise.
    f : callable, optional
        The full known model ``f(t, x, u, params)``.  Only needed to keep
        the non-affine residual in the approximate system.

    Attributes
    ----------
    nslack : int
        Number of slack controls, ``max(0, nstates - ninputs)``.
    overactuated : bool
        More controls than states.

    Examples
    --------
    >>> import numpy as np
    >>> import neuroadapt_ctrl as nac
    >>> split = nac.ModelSplit(lambda t, x, p: -x, [[0.0], [1.0]], 2, 1,
    ...                        slack=[[1.0], [0.0]])
    >>> split.G(0, np.zeros(2), {})
    array([[0., 1.],
           [1., 0.]])
    """

    def __init__(self, f0, g0, nstates, ninputs, slack=None, f=None):
        nstates = positive_int(nstates, 'nstates')
        ninputs = positive_int(ninputs, 'ninputs')
        callable_of(f0, 'f0', 'f0(t, x, params)')
        if f is not None:
            callable_of(f, 'f', 'f(t, x, u, params)')
        self.nstates, self.ninputs = int(nstates), int(ninputs)
        self.nslack = max(0, self.nstates - self.ninputs)
        self.overactuated = self.ninputs > self.nstates
        self.f0 = f0
        self.g0, self._g0_constant = _constant_or_callable(
            g0, 'g0', (self.nstates, self.ninputs))
        if self.nslack and slack is None:
            raise ct.ControlArgument(
                f"slack: expected a ({self.nstates}, {self.nslack}) slack "
                f"matrix, since the system has {self.ninputs} controls for "
                f"{self.nstates} states")
        if not self.nslack and slack is not None:
            raise ct.ControlArgument(
                "slack: expected None for a square system (as many controls "
                "as states)" if not self.overactuated else
                f"slack: expected None for an over-actuated system "
                f"({self.ninputs} controls for {self.nstates} states): it "
                f"needs an allocation, not slack controls")
        if self.nslack:
            self.slack, self._slack_constant = _constant_or_callable(
                slack, 'slack', (self.nstates, self.nslack))
        else:
            self.slack, self._slack_constant = None, True
        self.f = f
        # G is a constant when g0 and C are: factor it once
        self.G_is_constant = self._g0_constant and self._slack_constant

    def reading(self, mapping):
        """This split with its callables fed ``mapping(params)``.

        The loop uses it to hand a given split the nominal model's own
        parameters (keyed ``'<name>.<param>'`` inside the loop).
        """
        split = copy.copy(self)
        split.f0 = _Reading(self.f0, mapping)
        split.f = None if self.f is None else _Reading(self.f, mapping)
        if not self._g0_constant:
            split.g0 = _Reading(self.g0, mapping)
        if not self._slack_constant:
            split.slack = _Reading(self.slack, mapping)
        return split

    def G(self, t, x, params):
        """The control map ``[g0(X)  C(X)]``: square, or ``g0`` (wide) when
        over-actuated."""
        return control_map(self.checked_g0, self.checked_slack, self.nstates,
                           self.ninputs, self.nslack, t, x, (params, params))

    # the functions `control_map` calls, their shapes checked (the compiled
    # loop's are typed by numba)
    def checked_g0(self, t, x, params):
        g0 = np.asarray(self.g0(t, x, params), dtype=float)
        if g0.shape != (self.nstates, self.ninputs):
            raise ct.ControlDimension(
                f"g0(t, x, params): expected shape "
                f"{(self.nstates, self.ninputs)}, got shape {g0.shape}")
        return np.ascontiguousarray(g0)

    def checked_slack(self, t, x, params):
        C = np.asarray(self.slack(t, x, params), dtype=float)
        if C.shape != (self.nstates, self.nslack):
            raise ct.ControlDimension(
                f"slack C(t, x, params): expected shape "
                f"{(self.nstates, self.nslack)}, got shape {C.shape}")
        return C

    def residual(self, t, x, u, params):
        """Non-affine remainder ``f(X, U) - f0(X) - g0(X) U`` of the known model."""
        if self.f is None:
            raise ct.ControlArgument(
                "f: the residual needs the full known model f; pass f= "
                "(or build the split with split_model)")
        return (np.asarray(self.f(t, x, u, params), dtype=float)
                - np.asarray(self.f0(t, x, params), dtype=float)
                - np.asarray(self.g0(t, x, params), dtype=float) @ u)

    def nonfinite_reason(self, t, x, params):
        """Which of the split's functions gives a non-finite value at a
        finite state `x` (None where none does, or `x` is not finite)."""
        x = np.asarray(x, dtype=float)
        if not np.all(np.isfinite(x)):
            return None
        parts = [('f0(t, x, params)', self.f0),
                 ('g0(t, x, params)', self.g0)]
        if self.nslack:
            parts.append(('slack C(t, x, params)', self.slack))
        for name, fun in parts:
            value = np.asarray(fun(t, x, params), dtype=float)
            if not np.all(np.isfinite(value)):
                return (f"the model split's {name} returned non-finite "
                        f"values there ({_short(value)}): the cause is that "
                        f"function, not the loop")
        return None

    def singular_reason(self, t, x, params, G=None):
        """Why ``G = [g0(X) C(X)]`` is singular at `x`: a zero column of
        ``g0`` (an input without effect there: blame g0), or else the slack
        matrix.  Called on a failure only (build or failed solve)."""
        G = np.asarray(self.G(t, x, params) if G is None else G, dtype=float)
        where = f"at X = {np.array2string(np.asarray(x), precision=4)}"
        g0 = G[:, :self.ninputs]
        # zero against g0's own size: a huge slack must not make g0 look zero
        scale = max(1.0, float(np.max(np.abs(g0), initial=0.0)))
        zero = [j for j in range(self.ninputs)
                if np.max(np.abs(g0[:, j])) <= _ZERO_COLUMN * scale]
        if zero:
            u0 = getattr(self.g0, 'u0', None)
            at = "U = 0" if u0 is None or not np.any(u0) else \
                f"U0 = {np.array2string(np.asarray(u0), precision=4)}"
            made = (f"split_model differentiated the model at {at} by "
                    f"central differences; a model that clips its inputs or "
                    f"has a deadzone at {at} gives a zero column there. Pass "
                    f"the derivative you mean: split_model(sys, g0=...)") if \
                getattr(self.g0, 'check_one_sided', None) is not None else \
                ("the g0 given is zero there; an input without effect "
                 "cannot be solved for")
            if getattr(self.g0, 'check_one_sided', None) is not None:
                try:
                    self.g0.check_one_sided(t, np.asarray(x, dtype=float),
                                            params)
                except ct.ControlArgument:
                    pass        # a kink at U0: the message above holds
                else:
                    # no kink here: a deadzone at U0, or the state took the
                    # input's effect away (a valve whose load pressure
                    # reached its supply pressure)
                    made = (f"split_model differentiated the model at {at} "
                            f"by central differences, and its forward and "
                            f"backward differences agree there (no clip or "
                            f"kink): either the model has a deadzone at "
                            f"{at} (pass the derivative you mean: "
                            f"split_model(sys, g0=...)), or at this X the "
                            f"state itself took u[{zero[0]}]'s effect away "
                            f"(the model has lost that control's authority "
                            f"there, as a valve whose load pressure reached "
                            f"its supply pressure), which no g0 restores")
            return (f"g0: column {zero[0]} of g0(X) (input u[{zero[0]}]) is "
                    f"zero {where}, so G = [g0(X) C(X)] is singular whatever "
                    f"the slack matrix; {made}")
        rows, columns = _kernels.plain.equilibration(G) \
            if np.all(np.isfinite(G)) else (np.zeros(0), np.zeros(0))
        # the condition number invert judges: of G in its rows' and
        # columns' own scales
        cond = np.linalg.cond(rows[:, None] * G * columns, 1) \
            if rows.size == G.shape[0] else np.inf
        what = "choose C so that G is nonsingular" if self.nslack else \
            "g0(X) must be invertible (square system, no slack)"
        return (f"{'slack' if self.nslack else 'g0'}: G = [g0(X) C(X)] is "
                f"singular or badly conditioned {where} (1-norm condition "
                f"number {cond:.3g}, rows and columns equilibrated, at least "
                f"{MAX_CONDITION:.0e}); {what}")

    def check(self, t, x, params):
        """Check sizes, finiteness and conditioning of the split at a state.

        Raises `ct.ControlDimension` for wrong sizes and `ct.ControlArgument`
        for non-finite values or a singular (or badly conditioned) ``G``.
        """
        x = as_finite_array(x, 'x', (self.nstates,))
        check_one_sided = getattr(self.g0, 'check_one_sided', None)
        if check_one_sided is not None:      # split_model's differences
            check_one_sided(t, x, params)   # first: f0 is made of f too
        as_finite_array(self.f0(t, x, params), 'f0(t, x, params)',
                        (self.nstates,))
        G = np.asarray(self.G(t, x, params), dtype=float)
        if not np.all(np.isfinite(G)):      # name the function that gave it
            reason = self.nonfinite_reason(t, x, params)
            if reason is not None:
                raise ct.ControlArgument(
                    f"at X = {_short(x)}: {reason}")
        G = as_finite_array(G, 'G = [g0 C]',
                            (self.nstates, max(self.nstates, self.ninputs)))
        if self.overactuated:
            if _kernels.allocation_map(
                    np.ascontiguousarray(G), np.ones(self.ninputs),
                    MAX_CONDITION).size == 0:
                raise ct.ControlArgument(
                    f"g0: the control map g0(X) has not full row rank (or "
                    f"g0 g0^T is badly conditioned) at X = "
                    f"{np.array2string(x, precision=4)}: some state "
                    f"direction no control reaches, and no allocation can "
                    f"meet every demand")
        elif invert_control_map(G) is None:
            raise ct.ControlArgument(self.singular_reason(t, x, params, G))
        if self.f is not None:
            as_finite_array(self.f(t, x, np.zeros(self.ninputs), params),
                            'f(t, x, u, params)', (self.nstates,))


def control_map(g0, slack, n, m, ns, t, x, data):
    """``G(X) = [g0(X) C(X)]`` (`ModelSplit.G`): ``g0`` alone without
    slack controls (square or over-actuated), `data` the parameters of
    `g0` and `slack`.

    The split's one function: `ModelSplit.G` calls it with its checked
    functions, the compiled loop writes it in."""
    if not ns:
        return g0(t, x, data[0])
    G = np.empty((n, m + ns))
    put_columns(G, 0, g0(t, x, data[0]))
    put_columns(G, m, slack(t, x, data[1]))
    return G


def split_model(sys, slack=None, g0=None, eps=1e-6, u0=None):
    """Split a known model, given as a python-control system, at ``U = 0``
    or at an operating input ``U0``.

    ``f0(X) = f(X, 0)`` and ``g0(X) = df/dU(X, 0)`` (paper eq. 24); the
    derivative is the user's `g0` if given, otherwise central differences.
    At ``U0``, the affine expansion there: ``g0(X) = df/dU(X, U0)`` and
    ``f0(X) = f(X, U0) - g0(X) U0``.

    Parameters
    ----------
    sys : NonlinearIOSystem
        The known model ``X' = f(X, U)`` (continuous time).  Its `params`
        are the defaults, updated by the params of each call.
    slack : array_like or callable, optional
        The slack matrix, see `ModelSplit`.
    g0 : array_like or callable, optional
        Analytic ``g0(t, x, params)``, or a constant matrix.
    eps : float
        Central-difference step for ``g0`` (relative to ``max(1, |U0|)``).
    u0 : array_like, optional
        The operating input (default zero): where the model is split.  Give
        it where ``f`` has no derivative at ``U = 0`` (a plant that clips
        its inputs at 0), or where the plant works far from ``U = 0`` (a
        hover thrust), so the affine part is the slope where it operates.

    Returns
    -------
    ModelSplit

    Notes
    -----
    The central difference is the derivative only where ``f`` is
    differentiable in ``U`` at ``U = 0``.  `ModelSplit.check` (run by
    `AdaptiveLoop.initial_state` at the initial state) compares the forward
    and backward differences there and raises, blaming ``g0``, when they
    disagree (a model that clips its inputs at 0, ``|u|``, two slopes); a
    zero column of ``g0`` (a deadzone around 0) is named as the cause of a
    singular ``G``.  Either way, pass the derivative you mean as `g0`.

    Examples
    --------
    >>> import numpy as np
    >>> import control as ct
    >>> import neuroadapt_ctrl as nac
    >>> sys = ct.nlsys(lambda t, x, u, p: [x[1], np.sin(x[0]) + np.tanh(u[0])],
    ...                None, states=2, inputs=1)
    >>> split = nac.split_model(sys, slack=[[1.0], [0.0]])
    >>> split.g0(0, np.zeros(2), {}).round(8)
    array([[0.],
           [1.]])
    """
    u0 = operating_input(u0, sys)
    f, g0 = known_model(sys, g0, eps, u0)
    # the drift calls g0: a matrix given is made a function of the state
    shifted = _constant_or_callable(g0, 'g0', (sys.nstates, sys.ninputs))[0] \
        if np.any(u0) else None
    f0 = _Drift(f, u0, shifted)
    return ModelSplit(f0, g0, sys.nstates, sys.ninputs, slack=slack, f=f)


def operating_input(u0, sys, name='sys'):
    """`u0` as the finite input vector of `sys` (zero when None)."""
    if not isinstance(sys, ct.NonlinearIOSystem) or not sys.isctime():
        raise ct.ControlArgument(
            f"{name}: expected a continuous-time NonlinearIOSystem, got "
            f"{sys!r}")
    if u0 is None:
        return np.zeros(sys.ninputs)
    return as_finite_array(u0, 'u0', (sys.ninputs,)).astype(float)


def known_model(sys, g0=None, eps=1e-6, u0=None, name='sys'):
    """``f(t, x, u, params)`` of a python-control system, and its ``g0``.

    ``g0`` is the user's, or central differences of ``f`` at ``U0`` (zero
    by default) with step `eps` relative to ``max(1, |U0|)``; see
    `split_model`.
    """
    u0 = operating_input(u0, sys, name)
    model_with_states(sys, name)
    eps = positive_float(eps, 'eps') * max(1.0, float(np.max(np.abs(u0),
                                                             initial=0.0)))
    f = _KnownModel(sys.updfcn, once_per_params(_Merged(sys.params)))
    if g0 is None:
        g0 = _ControlMap(f, eps * np.eye(sys.ninputs), eps, u0)
    return f, g0


class _Reading:
    """``fun(..., params)`` called with ``mapping(params)``."""

    def __init__(self, fun, mapping):
        self.fun, self.mapping = fun, mapping

    def __call__(self, *args):
        return self.fun(*args[:-1], self.mapping(args[-1]))


class _Merged:
    """``params -> {**defaults, **params}``: a system's parameters, merged."""

    def __init__(self, defaults):
        self.defaults = defaults

    def __call__(self, params):
        return {**self.defaults, **params}


class _KnownModel:
    """``f(t, x, u, params)`` of a python-control system, as a flat vector."""

    def __init__(self, updfcn, merged):
        self.updfcn, self.merged = updfcn, merged

    def __call__(self, t, x, u, params):
        return np.asarray(self.updfcn(t, x, u, self.merged(params)),
                          dtype=float).reshape(-1)


class _Drift:
    """``f0(t, x, params) = f(t, x, U0, params) - g0(t, x, params) U0``: the
    drift of the affine expansion at the operating input `u0` (`g0` None
    when ``U0 = 0``)."""

    def __init__(self, f, u0, g0=None):
        self.f, self.zero, self.g0 = f, u0, g0

    def __call__(self, t, x, params):
        return affine_drift(self.f, self.gain, self.g0 is not None, t, x,
                            self.data(params))

    def gain(self, t, x, params):
        return np.asarray(self.g0(t, x, params))

    def data(self, params, model=None, gain=None):
        """`affine_drift`'s data: the parameters of ``f`` (and of ``g0``
        where ``U0`` is not zero; packed by `model` and `gain` for the
        compiled loop's) and ``U0``."""
        data = (model(params) if model else params, self.zero)
        if self.g0 is None:
            return data
        return data + (gain(params) if gain else params,)


def affine_drift(model, g0, shifted, t, x, data):
    """``f0(X) = f(X, U0) - g0(X) U0`` (`_Drift`), ``f(X, U0)`` alone where
    not `shifted` (``U0 = 0``, no `g0`); ``data = (params, U0[, params of
    g0])``.

    The block's one function: the Python block calls it, the compiled loop
    writes it in."""
    value = model(t, x, data[1], data[0])
    if shifted:
        value = value - g0(t, x, data[2]) @ data[1]
    return value


#: A column of g0 at most this (relative to max(1, |G|)) counts as zero
_ZERO_COLUMN = 1e-8


class _ControlMap:
    """``g0(t, x, params)``: central differences of ``f`` at ``U = U0``."""

    def __init__(self, f, steps, eps, u0):
        self.f, self.steps, self.eps, self.u0 = f, steps, eps, u0

    def __call__(self, t, x, params):
        return central_difference(self.f, t, np.asarray(x, dtype=float),
                                  self.data(params))

    def data(self, params, model=None):
        """`central_difference`'s data: the parameters of ``f`` (packed by
        `model` for the compiled loop's), ``U0``, the steps and ``eps``."""
        return (model(params) if model else params, self.u0, self.steps,
                float(self.eps))

    def check_one_sided(self, t, x, params):
        """Raise when the forward and backward differences at ``U = 0``
        disagree: ``f`` is not differentiable there (a clip, a deadzone
        edge, ``|u|``), and the central difference is no derivative.

        A smooth ``f`` gives ``forward - backward = eps f'' + rounding``;
        a kink gives the jump of the slope.  The threshold,
        ``sqrt(eps) (1 + |slope|)`` plus the rounding of ``f`` divided by
        the step, lies between the two for curvatures below about
        ``1 / sqrt(eps)`` (1000 at the default step).
        """
        f, eps, u0 = self.f, self.eps, self.u0
        base = f(t, x, u0, params)
        if not np.all(np.isfinite(base)):
            # a NaN compares false with every threshold: it would pass as
            # smooth, and g0's differences be blamed for it
            raise ct.ControlArgument(
                f"sys: the model's update function returned non-finite "
                f"values {_short(np.asarray(base))} at X = "
                f"{np.array2string(np.asarray(x), precision=4)}, U0 = "
                f"{np.array2string(np.asarray(u0), precision=4)}: the cause "
                f"is that function, not g0")
        noise = 100 * np.finfo(float).eps * (1 + np.max(np.abs(base))) / eps
        for j, h in enumerate(self.steps):
            forward = (f(t, x, u0 + h, params) - base) / eps
            backward = (base - f(t, x, u0 - h, params)) / eps
            jump = np.max(np.abs(forward - backward))
            slope = max(np.max(np.abs(forward)), np.max(np.abs(backward)))
            if jump > np.sqrt(eps) * (1 + slope) + noise:
                at = "U = 0" if not np.any(u0) else \
                    f"U = {np.array2string(u0, precision=4)}"
                raise ct.ControlArgument(
                    f"g0: split_model's central difference at {at} is no "
                    f"derivative of the model at X = "
                    f"{np.array2string(np.asarray(x), precision=4)}: for "
                    f"input u[{j}] the forward difference is "
                    f"{np.array2string(forward, precision=4)} and the "
                    f"backward {np.array2string(backward, precision=4)}, so "
                    f"f is not differentiable at {at} (does the model clip "
                    f"its inputs, or have a deadzone or |u| there?); split "
                    f"it where the plant operates, split_model(sys, u0=...) "
                    f"(the input that holds its operating point), or pass "
                    f"the derivative you mean: split_model(sys, g0=...)")


def central_difference(model, t, x, data):
    """``g0 = df/dU (X, U0)`` by central differences (`_ControlMap`),
    column ``j`` with the step ``steps[j]`` (``eps e_j``); `model` is ``f(t,
    x, u, params)`` and ``data = (params, U0, steps, eps)``.

    The block's one function: the Python block calls it, the compiled loop
    writes it in."""
    params, u0, steps, eps = data
    g0 = np.empty((x.size, steps.shape[0]))
    for j in range(steps.shape[0]):
        put_column(g0, j, (model(t, x, u0 + steps[j], params)
                           - model(t, x, u0 - steps[j], params)) / (2 * eps))
    return g0


def control_case(split, networks):
    """Which of the paper's four cases a design falls in.

    Parameters
    ----------
    split : ModelSplit
        The known model split (square when it has no slack).
    networks : ChannelNetworks
        The networks (their inputs decide whether the solve iterates).

    Returns
    -------
    dict
        ``square`` (no slack), ``depends_on_u`` and ``depends_on_slack``
        (the network inputs), and ``iterative`` (whether the control
        solution needs an iteration; false when no basis takes a control).

    Examples
    --------
    >>> import neuroadapt_ctrl as nac
    >>> split = nac.ModelSplit(lambda t, x, p: x, [[0.0], [1.0]], 2, 1,
    ...                        slack=[[1.0], [0.0]])
    >>> nets = nac.ChannelNetworks(nac.KroneckerBasis(x={0: 'trig'}), 2)
    >>> nac.control_case(split, nets)['iterative']
    False
    """
    from .networks import ChannelNetworks
    instance_of(split, ModelSplit, 'split')
    instance_of(networks, ChannelNetworks, 'networks')
    active = [b for b in networks.bases if b is not None]
    return {
        'square': split.nslack == 0,
        'depends_on_u': any(b.u_indices.size for b in active),
        'depends_on_slack': any(b.us_indices.size for b in active),
        'iterative': networks.depends_on_control,
    }
