"""Nominal controller helpers.

Any python-control system can be the nominal controller: its inputs are
connected by name to the nominal model's outputs (and to a reference
block's), its outputs in order to the nominal model's inputs.
"""

import warnings

import numpy as np
import control as ct

from . import _kernels
from ._kernels import put, put_column
from ._signals import labels, static_system
from ._validation import (_short, as_finite_array, callable_of,
                          check_state_output, gain_matrix, positive_float,
                          positive_int, system_name)
from ._memo import once_per_input, once_per_params
from .model import _Merged
from .solver import MAX_CONDITION

__all__ = ['create_lqr_controller', 'create_dynamic_inversion_controller']


def create_lqr_controller(nominal_model, Q, R, xeq=0.0, ueq=0.0, params=None,
                          inputs=None, outputs=None,
                          name='nominal_controller'):
    """LQR state feedback for a nominal model linearised at a point.

    Linearises `nominal_model` at ``(xeq, ueq)`` with `ct.linearize`,
    computes the gain with `ct.lqr` and returns the static controller
    ``Ud = ueq - K_lqr (Xd - xeq)``.

    Parameters
    ----------
    nominal_model : NonlinearIOSystem
        The nominal model; its outputs must be its state.
    Q, R : array_like
        State and control weights of the quadratic cost.
    xeq, ueq : float or array_like
        Operating point (an equilibrium of the nominal model).
    params : dict, optional
        Parameters for the linearisation.
    inputs, outputs : list of str, optional
        Signal names; default the nominal model's outputs and inputs.
        Name them after a plant's signals to drive the plant directly.
    name : str
        System name.

    Returns
    -------
    NonlinearIOSystem
        Static controller, by default with inputs named as the nominal
        model's outputs and outputs named as its inputs.  The gain is its
        attribute ``lqr_gain`` (fixed at design: not a parameter).

    Examples
    --------
    The scalar integrator ``x' = u`` with ``Q = R = 1`` has ``K = 1``:

    >>> import control as ct
    >>> import neuroadapt_ctrl as nac
    >>> plant = ct.nlsys(lambda t, x, u, p: u, None, states=1, inputs=1,
    ...                  outputs=1)
    >>> ctrl = nac.create_lqr_controller(plant, Q=1, R=1)
    >>> float(ctrl.lqr_gain[0, 0].round(12))
    1.0
    >>> ctrl.output(0, [], [2.0])
    array([-2.])
    """
    if not isinstance(nominal_model, ct.NonlinearIOSystem):
        raise ct.ControlArgument(
            f"nominal_model: expected a NonlinearIOSystem, got "
            f"{nominal_model!r}")
    n, m = nominal_model.nstates, nominal_model.ninputs
    system_name(name)
    check_state_output(nominal_model, 'nominal_model', n, m)
    xeq = np.broadcast_to(as_finite_array(xeq, 'xeq'), (n,)).copy() \
        if np.ndim(xeq) == 0 else as_finite_array(xeq, 'xeq', (n,))
    ueq = np.broadcast_to(as_finite_array(ueq, 'ueq'), (m,)).copy() \
        if np.ndim(ueq) == 0 else as_finite_array(ueq, 'ueq', (m,))
    if params is not None and not isinstance(params, dict):
        raise ct.ControlArgument(
            f"params: expected a dict of parameters or None, got "
            f"{_short(params)}")
    Q = gain_matrix(Q, 'Q', n, semidefinite=True)
    R = gain_matrix(R, 'R', m)
    linear = ct.linearize(nominal_model, xeq, ueq, params=params)
    if not (np.all(np.isfinite(linear.A)) and np.all(np.isfinite(linear.B))):
        raise ct.ControlArgument(
            f"xeq, ueq: the nominal model's linearisation at xeq = "
            f"{_short(xeq)}, ueq = {_short(ueq)} is not finite")
    rate = np.asarray(nominal_model.dynamics(0.0, xeq, ueq, params=params),
                      dtype=float)
    if np.all(np.isfinite(rate)) and np.abs(rate).max(initial=0.0) > \
            1e-6 * (1.0 + np.abs(xeq).max(initial=0.0)):
        warnings.warn(
            f"xeq, ueq: ({_short(xeq)}, {_short(ueq)}) is no equilibrium of "
            f"the nominal model (its rate there is {_short(rate)}); the LQR "
            f"gain is designed for the linearisation at a point the model "
            f"does not stay at", UserWarning, stacklevel=2)
    try:
        gain, _, _ = ct.lqr(linear, Q, R)
    except (np.linalg.LinAlgError, ValueError) as error:
        raise ct.ControlArgument(
            f"Q, R: LQR has no stabilising solution for the nominal model "
            f"linearised at xeq = {_short(xeq)}, ueq = {_short(ueq)} (A = "
            f"{_short(linear.A)}, B = {_short(linear.B)}): the pair (A, B) "
            f"is not stabilisable there, or Q and R are too far apart in "
            f"scale (scipy: {error})") from None
    gain = np.asarray(gain, dtype=float)

    output = once_per_input(_StateFeedback(ueq, gain, xeq))

    inputs, outputs = signal_names(nominal_model, inputs, outputs)
    ctrl = static_system(output, name=name, inputs=inputs, outputs=outputs)
    ctrl.lqr_gain = gain
    return ctrl


#: Input maps with a known inverse: (forward, inverse, bound on |forward|)
INPUT_MAPS = {'tanh': (np.tanh, np.arctanh, 1.0)}


def create_dynamic_inversion_controller(
        nominal_model, positions, velocities, Kp=1.0, Kd=1.0,
        input_map=None, clip=1e-3, tol=1e-10, maxiter=50,
        name='nominal_controller'):
    """Dynamic inversion for second-order tracking of a reference.

    For each pair ``k`` (position ``p_k``, velocity ``v_k = p_k'``) of the
    nominal model, impose

        (p_k'' - R_k'') + Kd (p_k' - R_k') + Kp (p_k - R_k) = 0

    and solve the velocity rows of the nominal model,
    ``f*_v(Xd, Ud) = R'' - Kd (v - R') - Kp (p - R)``, for ``Ud``.

    Parameters
    ----------
    nominal_model : NonlinearIOSystem
        The nominal model, outputs its state; as many pairs as inputs.
    positions, velocities : list of int
        State indices of each pair.
    Kp, Kd : float, array_like
        Positive definite gains (scalar, diagonal or matrix over pairs).
    input_map : 'tanh', (forward, inverse, bound) or None
        When the velocity rows are affine in ``w = forward(U)`` (as
        ``tanh`` in the paper's pendulum), the solve is closed form:
        ``w`` from the affine rows, clipped to ``|w| <= bound (1 - clip)``,
        then ``U = inverse(w)``.  None: Newton's method on ``U`` with a
        finite-difference Jacobian, from ``U = 0``.
    clip : float
        Relative margin of the clipping below `bound`, in ``(0, 1)``; it
        must keep ``inverse(bound (1 - clip))`` finite.
    tol, maxiter : float, int
        Tolerance and iteration limit of the Newton solve.
    name : str
        System name.

    Returns
    -------
    NonlinearIOSystem
        Static, inputs the nominal model's outputs and ``r[k], rdot[k],
        rddot[k]`` (see `create_reference`); outputs named as the
        nominal model's inputs,
        ``di_clipped`` (number of clipped channels) and ``di_residual``
        (``max |f*_v - desired|``, non-zero when clipped or unsolved).

    Examples
    --------
    A double integrator ``p' = v, v' = 2 tanh(u)`` at rest, reference
    ``R = 0.1, R' = R'' = 0``, ``Kp = Kd = 1``: ``2 tanh(u) = 0.1``.

    >>> import numpy as np
    >>> import control as ct
    >>> import neuroadapt_ctrl as nac
    >>> model = ct.nlsys(lambda t, x, u, p: [x[1], 2 * np.tanh(u[0])], None,
    ...                  states=2, inputs=1, outputs=2)
    >>> di = nac.create_dynamic_inversion_controller(model, [0], [1],
    ...                                              input_map='tanh')
    >>> y = di.output(0, [], [0.0, 0.0, 0.1, 0.0, 0.0])
    >>> bool(np.isclose(y[0], np.arctanh(0.05)))
    True
    """
    if not isinstance(nominal_model, ct.NonlinearIOSystem):
        raise ct.ControlArgument(
            f"nominal_model: expected a NonlinearIOSystem, got "
            f"{nominal_model!r}")
    n, m = nominal_model.nstates, nominal_model.ninputs
    system_name(name)
    if nominal_model.noutputs != n:
        raise ct.ControlDimension(
            f"nominal_model: expected its outputs to be its {n} states, got "
            f"{nominal_model.noutputs} outputs")
    check_state_output(nominal_model, 'nominal_model', n, m)
    pos = _indices(positions, 'positions', n)
    vel = _indices(velocities, 'velocities', n)
    if len(pos) != m or len(vel) != m:
        raise ct.ControlDimension(
            f"positions, velocities: expected {m} pairs (one per input), got "
            f"{len(pos)} and {len(vel)}")
    if len(set(pos.tolist()) | set(vel.tolist())) != 2 * m:
        raise ct.ControlArgument(
            f"positions, velocities: expected distinct state indices, got "
            f"{_short(positions)} and {_short(velocities)}")
    _check_kinematics(nominal_model, pos, vel)
    Kp, Kd = gain_matrix(Kp, 'Kp', m), gain_matrix(Kd, 'Kd', m)
    clip = _margin(clip)
    if isinstance(input_map, str):
        if input_map not in INPUT_MAPS:
            raise ct.ControlArgument(
                f"input_map: expected one of {sorted(INPUT_MAPS)} or a "
                f"(forward, inverse, bound) tuple, got {input_map!r}")
        input_map = INPUT_MAPS[input_map]
    inverse = probe = limit = None
    if input_map is not None:
        try:
            forward, inverse, bound = input_map
        except (TypeError, ValueError):
            raise ct.ControlArgument(
                f"input_map: expected a (forward, inverse, bound) tuple, got "
                f"{input_map!r}") from None
        if not (callable(forward) and callable(inverse)):
            raise ct.ControlArgument(
                "input_map: forward and inverse must be callables")
        callable_of(forward, 'input_map[0]', 'forward(u)')
        callable_of(inverse, 'input_map[1]', 'inverse(w)')
        limit = np.inf if bound is None else \
            positive_float(bound, 'bound') * (1 - clip)
        probe = 0.5 if bound is None else 0.5 * bound
        if bound is not None:
            with np.errstate(all='ignore'):
                edge = np.asarray(inverse(np.array([-limit, limit])),
                                  dtype=float)
            if limit >= bound or not np.all(np.isfinite(edge)):
                raise ct.ControlArgument(
                    f"clip: expected a margin that keeps inverse(w) finite "
                    f"at |w| = bound (1 - clip) = {limit!r}, got {clip!r}; "
                    f"use a larger clip")
    tol, maxiter = positive_float(tol, 'tol'), positive_int(maxiter, 'maxiter')
    rhs, defaults = nominal_model.updfcn, nominal_model.params
    velocity_rows = _VelocityRows(rhs, vel)
    merged = once_per_params(_Merged(defaults))
    u_zero = u_probes = None
    if input_map is not None:
        # the controls at w = 0 and w = probe e_k do not depend on the state
        u_zero = np.asarray(inverse(np.zeros(m)), dtype=float)
        u_probes = np.array([inverse(probe * e) for e in np.eye(m)],
                            dtype=float)
    output = once_per_input(_DynamicInversion(   # asked several times a step
        n, m, pos, vel, Kp, Kd, input_map, inverse, u_zero, u_probes, probe,
        limit, tol, maxiter, velocity_rows, merged))

    inputs = list(nominal_model.output_labels) + labels('r', m) \
        + labels('rdot', m) + labels('rddot', m)
    return static_system(output, name=name, inputs=inputs,
                         outputs=list(nominal_model.input_labels)
                         + ['di_clipped', 'di_residual'])


def _check_kinematics(model, pos, vel):
    """Each velocity must be its position's derivative in the model
    (``x[p]' = x[v]``): dynamic inversion solves the velocity rows and
    reads the position rows as kinematics.  Checked at a few states and
    inputs; a model that cannot be evaluated there is not judged."""
    probes = np.random.default_rng(0).uniform(-0.9, 0.9,
                                              (3, model.nstates + model.ninputs))
    for probe in probes:
        x, u = probe[:model.nstates], probe[model.nstates:]
        try:
            with np.errstate(all='ignore'):
                dx = np.asarray(model.updfcn(0.0, x, u, model.params),
                                dtype=float).reshape(-1)
        except Exception:       # noqa: BLE001 - the model's own business
            return
        if dx.shape != (model.nstates,) or not np.all(np.isfinite(dx)):
            return
        for p, v in zip(pos, vel):
            if abs(dx[p] - x[v]) > 1e-8 * (1.0 + abs(x[v])):
                labels = model.state_labels
                raise ct.ControlArgument(
                    f"positions, velocities: in the nominal model "
                    f"{labels[p]}' is not {labels[v]} (at x = {_short(x)}, "
                    f"u = {_short(u)}: {labels[p]}' = {dx[p]:.6g}, "
                    f"{labels[v]} = {x[v]:.6g}); pair each position with "
                    f"its velocity, v_k = p_k'")


class _StateFeedback:
    """``u = ueq - gain (xd - xeq)``."""

    def __init__(self, ueq, gain, xeq):
        self.gain = np.ascontiguousarray(gain, dtype=float)
        self.ueq = np.asarray(ueq, dtype=float).reshape(-1)
        self.xeq = np.asarray(xeq, dtype=float).reshape(-1) * np.ones(
            self.gain.shape[1])

    def __call__(self, t, x, xd, params):
        return feedback_control(_kernels.plain, t, x,
                                np.asarray(xd, dtype=float),
                                self.data(params))

    def data(self, params):
        """`feedback_control`'s data: ``ueq``, the gain and ``xeq``."""
        return self.ueq, self.gain, self.xeq


def feedback_control(kernels, t, x, xd, data):
    """`_StateFeedback`'s ``u = ueq - gain (xd - xeq)``
    (`_kernels.state_feedback`), ``data = (ueq, gain, xeq)``.

    The block's one function: the Python block calls it with its kernel
    set, the compiled loop writes it in."""
    ueq, gain, xeq = data
    return kernels.state_feedback(ueq, gain, xd, xeq)


class _VelocityRows:
    """The velocity rows of the nominal model's right-hand side."""

    def __init__(self, rhs, vel):
        self.rhs, self.vel = rhs, vel

    def __call__(self, t, x, u, params):
        return velocity_rows(self.model, t, x, u, self.data(params))

    def model(self, t, x, u, params):
        return np.asarray(self.rhs(t, x, u, params), dtype=float)

    def data(self, params, model=None):
        """`velocity_rows`' data: the model's parameters (packed by `model`
        for the compiled loop's) and the velocities' indices."""
        return model(params) if model else params, self.vel


def velocity_rows(model, t, x, u, data):
    """The velocity rows ``f*(t, x, u)[vel]`` of the nominal model's
    right-hand side `model`, ``data = (params, vel)``.

    The rows' one function: `_VelocityRows` calls it, the compiled loop
    writes it in."""
    return model(t, x, u, data[0])[data[1]]


class _DynamicInversion:
    """The dynamic inversion controller's output ``[u, clipped, residual]``."""

    def __init__(self, n, m, pos, vel, Kp, Kd, input_map, inverse, u_zero,
                 u_probes, probe, limit, tol, maxiter, velocity_rows, merged):
        self.n, self.m, self.pos, self.vel, self.Kp, self.Kd = \
            n, m, pos, vel, Kp, Kd
        self.input_map, self.inverse = input_map, inverse
        self.u_zero, self.u_probes, self.probe, self.limit = \
            u_zero, u_probes, probe, limit
        self.tol, self.maxiter = tol, maxiter
        self.velocity_rows, self.merged = velocity_rows, merged
        self.ir = slice(n, n + m)
        self.ird, self.irdd = slice(n + m, n + 2 * m), \
            slice(n + 2 * m, n + 3 * m)

    def data(self, params, rows=None):
        """`inverted_outputs`' data: the velocity rows' parameters (the
        nominal model's merged with its defaults, packed by `rows` for the
        compiled loop's), the gains, the pairs, and the input map's probes
        and limit."""
        params = self.merged(params)
        return (rows(params) if rows else params, self.Kp, self.Kd, self.pos,
                self.vel, self.u_zero, self.u_probes, float(self.probe),
                float(self.limit))

    def __call__(self, t, _, inputs, params):
        if self.input_map is not None:
            # compiled kernels where numba is: the Gauss-Jordan solve is
            # slow in Python, and this is called at every evaluation
            return inverted_outputs(
                _kernels.compiled, self.velocity_rows, self.inverse, self.n,
                self.m, t, _, inputs, self.data(params))
        # no input map: Newton's method on u, in Python
        n, m, velocity_rows = self.n, self.m, self.velocity_rows
        params = self.merged(params)
        x, r, rdot, rddot = inputs[:n], inputs[self.ir], inputs[self.ird], \
            inputs[self.irdd]
        desired = _kernels.plain.tracking_demand(
            x, r, rdot, rddot, self.pos, self.vel, self.Kp, self.Kd)
        u = _newton(lambda v: velocity_rows(t, x, v, params) - desired,
                    np.zeros(m), self.tol, self.maxiter)
        residual = np.abs(velocity_rows(t, x, u, params) - desired).max()
        return np.concatenate([u, [0, residual]])


def inverted_outputs(kernels, rows, inverse, n, m, t, _, inputs, data):
    """Dynamic inversion's outputs ``[u, clipped, residual]`` through an
    input map: the velocity `rows` are affine in ``w = forward(u)``, ``q +
    B w``, ``q`` at ``u_zero`` (``w = 0``) and column ``k`` of ``B`` the
    difference quotient at ``probes[k]`` (``w = probe e_k``); ``w`` meets
    the demand (`_kernels.tracking_demand`) clipped to ``|w| <= limit``
    (`_kernels.affine_inverse`), and ``u = inverse(w)``.

    The block's one function where it has an input map: the Python block
    calls it, the compiled loop writes it in (for 'tanh')."""
    p, Kp, Kd, pos, vel, u_zero, probes, probe, limit = data
    x = inputs[:n]
    desired = kernels.tracking_demand(
        x, inputs[n:n + m], inputs[n + m:n + 2 * m],
        inputs[n + 2 * m:n + 3 * m], pos, vel, Kp, Kd)
    q = rows(t, x, u_zero, p)
    B = np.empty((q.size, m))
    for k in range(m):
        put_column(B, k, (rows(t, x, probes[k], p) - q) / probe)
    w, clipped = kernels.affine_inverse(q, B, desired, limit, MAX_CONDITION)
    u = inverse(w)
    out = np.empty(m + 2)
    put(out, 0, u)
    out[m] = clipped
    out[m + 1] = np.max(np.abs(rows(t, x, u, p) - desired))
    return out


def tanh_inverse(w):
    """``arctanh(w)``: the inverse of input_map='tanh', as the compiled loop
    writes it in."""
    return np.arctanh(w)


def _margin(clip):
    """The relative clipping margin, in (0, 1)."""
    try:
        value = positive_float(clip, 'clip')
    except ct.ControlArgument:
        value = None
    if value is None or value >= 1:
        raise ct.ControlArgument(
            f"clip: expected a relative margin in (0, 1), got {_short(clip)}")
    return value


def signal_names(nominal_model, inputs, outputs):
    """A state feedback's input and output names: by default the model's
    outputs (``xn[i]``) and inputs (``un[j]``), else the given ones."""
    n, m = nominal_model.noutputs, nominal_model.ninputs
    inputs = list(nominal_model.output_labels) if inputs is None else \
        _names(inputs, 'inputs')
    outputs = list(nominal_model.input_labels) if outputs is None else \
        _names(outputs, 'outputs')
    if len(inputs) != n or len(outputs) != m:
        raise ct.ControlDimension(
            f"inputs, outputs: expected {n} input and {m} output names, got "
            f"{len(inputs)} and {len(outputs)}")
    return inputs, outputs


def _names(value, name):
    """Signal names: one str or a sequence of them."""
    names = [value] if isinstance(value, str) else value
    try:
        names = list(names)
    except TypeError:
        names = None
    if names is None or not all(isinstance(v, str) for v in names):
        raise ct.ControlArgument(
            f"{name}: expected signal names (a list of str), got "
            f"{_short(value)}")
    return names


def _indices(value, name, size):
    try:
        idx = np.atleast_1d(np.asarray(value))
    except ValueError:                  # ragged nesting
        idx = np.zeros((0, 0))
    if idx.ndim != 1 or not np.issubdtype(idx.dtype, np.integer) \
            or np.any(idx < 0) or np.any(idx >= size):
        raise ct.ControlArgument(
            f"{name}: expected state indices in 0..{size - 1}, got {value!r}")
    return idx


def _newton(fun, u, tol, maxiter, step=1e-7):
    """Newton's method with a forward-difference Jacobian; last iterate."""
    for _ in range(maxiter):
        F = fun(u)
        if np.max(np.abs(F)) <= tol:
            break
        J = np.column_stack([(fun(u + step * e) - F) / step
                             for e in np.eye(len(u))])
        try:
            u = u - np.linalg.solve(J, F)
        except np.linalg.LinAlgError:
            break
    return u
