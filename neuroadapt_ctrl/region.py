"""The operating region: where the loop works, signal by signal.

A centre and a half-range per state and per control, in the signals' own
units.  The networks' factors see each signal normalised by it,
``(z - centre) / scale``, so that a basis and a learning rate mean the same
for a plant in kelvins as for one in metres.
"""

from dataclasses import dataclass

import numpy as np
import control as ct

from ._validation import (_short, as_finite_array, nonnegative_int,
                          ragged_hint, time_points)
from .simulate import _inputs

__all__ = ['OperatingRegion', 'nominal_region']

#: A signal that barely moves is scaled by this share of its size at least
#: (a tenth hid a reactor's 5 K excursion about 350 K inside a 35 K scale:
#: the features barely varied over the run, and the late following error
#: was seventeen times larger)
SIZE_SHARE = 0.01


#: A state farther from the region's centre than this many half-ranges and
#: the centre's own size has left the region a design was taken in
STRAY = 3.0


@dataclass(frozen=True)
class OperatingRegion:
    """Centres and half-ranges of the states and the controls.

    Parameters
    ----------
    x_centre, x_scale : ndarray
        Per state: the centre and the half-range (positive), its units.
    u_centre, u_scale : ndarray
        Per control, likewise.
    notes : tuple of str
        How the scales were found where a rule had to choose.

    Examples
    --------
    >>> import neuroadapt_ctrl as nac
    >>> region = nac.OperatingRegion.from_bounds(
    ...     x=([340.0, 0.0], [360.0, 2.0]), u=([0.0], [10.0]))
    >>> region.x_centre, region.x_scale      # at least a hundredth of 350 K
    (array([350.,   1.]), array([10.,  1.]))
    >>> nac.OperatingRegion.from_bounds(x=([349.0], [351.0]),
    ...                                 u=([0.0], [10.0])).x_scale
    array([3.5])
    """

    x_centre: np.ndarray
    x_scale: np.ndarray
    u_centre: np.ndarray
    u_scale: np.ndarray
    notes: tuple = ()

    def __post_init__(self):
        # one place checks every way of building a region: the classmethods
        # come here too
        for centre, scale in (('x_centre', 'x_scale'),
                              ('u_centre', 'u_scale')):
            c = as_finite_array(getattr(self, centre), centre).reshape(-1)
            s = as_finite_array(getattr(self, scale), scale).reshape(-1)
            if c.shape != s.shape:
                raise ct.ControlDimension(
                    f"{scale}: expected one per entry of {centre} "
                    f"({c.size}), got {s.size}")
            if np.any(s <= 0):
                raise ct.ControlArgument(
                    f"{scale}: expected positive half-ranges, got {s}")
            object.__setattr__(self, centre, c)
            object.__setattr__(self, scale, s)
        if isinstance(self.notes, str) or not all(
                isinstance(note, str) for note in self.notes):
            raise ct.ControlArgument(
                f"notes: expected a tuple of str, got {self.notes!r}")
        object.__setattr__(self, 'notes', tuple(self.notes))

    @classmethod
    def from_bounds(cls, x, u):
        """The region of boxes ``x = (lower, upper)``, ``u = (lower,
        upper)``, each a pair of arrays (one entry per signal)."""
        parts = []
        for value, name in ((x, 'x'), (u, 'u')):
            try:
                lower, upper = value
            except (TypeError, ValueError):
                raise ct.ControlArgument(
                    f"{name}: expected a pair (lower, upper) of arrays, got "
                    f"{value!r}") from None
            lower = as_finite_array(lower, f"{name} lower").reshape(-1)
            upper = as_finite_array(upper, f"{name} upper").reshape(-1)
            if lower.shape != upper.shape or np.any(upper < lower):
                raise ct.ControlArgument(
                    f"{name}: expected lower <= upper, of one size (a pair "
                    f"(lower, upper), not one row per signal), got "
                    f"{lower} and {upper}")
            parts.append(_centre_and_scale(lower, upper, name))
        (xc, xs, xn), (uc, us, un) = parts
        return cls(xc, xs, uc, us, xn + un)

    @classmethod
    def from_trajectory(cls, x, u):
        """The region a trajectory covers: ``x`` (n, N) and ``u`` (m, N)."""
        x = np.atleast_2d(as_finite_array(x, 'x'))
        u = np.atleast_2d(as_finite_array(u, 'u'))
        if x.ndim != 2 or u.ndim != 2 or x.shape[1] == 0 or \
                x.shape[1] != u.shape[1]:
            raise ct.ControlDimension(
                f"x, u: expected arrays (n, N) and (m, N), a state and an "
                f"input per column at the same N >= 1 times, got shapes "
                f"{x.shape} and {u.shape}")
        return cls.from_bounds((x.min(axis=1), x.max(axis=1)),
                               (u.min(axis=1), u.max(axis=1)))

    def beyond(self, x):
        """How far each state of `x` lies beyond the region: its distance
        from the centre past `STRAY` half-ranges and the centre's own size
        (positive where it has left the region a design was taken in)."""
        return np.abs(np.asarray(x, dtype=float) - self.x_centre) - (
            STRAY * self.x_scale + np.abs(self.x_centre))

    def samples(self, count=64):
        """The centre and `count` points drawn uniformly over the box
        (seeded, so the same every call): rows ``[x, u]``."""
        count = nonnegative_int(count, 'count')
        rng = np.random.default_rng(0)
        centre = np.concatenate([self.x_centre, self.u_centre])
        scale = np.concatenate([self.x_scale, self.u_scale])
        return np.vstack([centre, centre + scale * rng.uniform(
            -1, 1, (count, centre.size))])


def _centre_and_scale(lower, upper, name):
    centre, half = (upper + lower) / 2, (upper - lower) / 2
    floor = SIZE_SHARE * np.abs(centre)
    scale = np.maximum(half, floor)
    notes = tuple(
        f"{name}[{i}] does not move in the region and is 0 there: its "
        f"scale is taken as 1 (give the region to set it)"
        for i in np.flatnonzero(scale == 0))
    return centre, np.where(scale > 0, scale, 1.0), notes


def nominal_region(nominal_model, nominal_controller, x0, timepts, U=0.0,
                   params=None):
    """The region the nominal loop covers: the nominal controller on the
    nominal model, from `x0` over `timepts` with loop inputs `U`.

    Parameters
    ----------
    nominal_model, nominal_controller : InputOutputSystem
        As for `create_adaptive_loop`.
    x0 : array_like
        The nominal model's initial state.
    timepts : array_like
        Time points of the run.
    U : array_like
        The loop's inputs (a desired trajectory), as for
        `ct.input_output_response`.
    params : dict, optional
        Parameters of the run.

    Returns
    -------
    OperatingRegion
        The box of the run's ``xn`` and ``un``; a signal that moves less
        than a hundredth of its size is scaled by that hundredth
        (`SIZE_SHARE`).

    Examples
    --------
    >>> import numpy as np
    >>> import neuroadapt_ctrl as nac
    >>> from neuroadapt_ctrl.systems import van_der_pol as vdp
    >>> nominal = vdp.create_nominal_model()
    >>> lqr = vdp.create_nominal_controller(nominal)
    >>> region = nac.nominal_region(nominal, lqr, [1.0, 1.0],
    ...                             np.linspace(0, 15, 301))
    >>> bool(np.all(region.x_scale > 0.4)), region.x_centre.shape
    (True, (2,))
    """
    n = nominal_model.nstates
    _, resp = nominal_run(nominal_model, nominal_controller, x0, timepts, U,
                          params)
    y = np.atleast_2d(resp.outputs)
    return OperatingRegion.from_trajectory(y[:n], y[n:])


#: Above this many of its fastest time constants over the span, the
#: nominal run is stiff for an explicit method (RK45 would take millions of
#: steps for a motor's electrical pole): it runs on LSODA instead
STIFF_SPAN = 1e4


#: The nominal run is seen at this many points at least (and at timepts)
DENSE_RUN = 2001

#: The nominal run's relative tolerance (its absolute one, per state, a
#: thousandth of that times the state's size along a coarse run at
#: `SIZING_RTOL`)
RUN_RTOL = 1e-6
SIZING_RTOL = 1e-3


def _evaluated(what, function, t, x, u, expected):
    """``function(t, x, u)`` as a float array of `expected` shape, or a
    ControlArgument naming `what`: a NaN there would stall the nominal run's
    solver without a word, and a wrong shape fail deep in numpy."""
    at = (f"at t = {t:g}, x = {np.array2string(np.asarray(x), precision=4)}"
          f", u = {np.array2string(np.asarray(u), precision=4)}")
    try:
        value = np.asarray(function(t, x, u), dtype=float)
    except Exception as error:  # noqa: BLE001 - the user's function, named
        raise ct.ControlArgument(
            f"{what} failed {at}: {type(error).__name__}: "
            f"{str(error)[:80]}{ragged_hint(error)}") from error
    if value.shape != expected:
        raise ct.ControlArgument(
            f"{what} returned shape {value.shape} {at}; expected "
            f"{expected}")
    if not np.all(np.isfinite(value)):
        raise ct.ControlArgument(
            f"{what} returned non-finite values {_short(value)} {at}")
    return value


def _check_first_evaluation(loop, nominal_model, nominal_controller, t, X0,
                            u, params):
    """Evaluate the nominal loop's blocks once at the start, each named
    where it fails: the model's update function (at the controller's
    first output), the controller's output and update functions."""
    n, m = nominal_model.nstates, nominal_model.ninputs
    x0 = X0[:n]
    y = _evaluated("nominal_model: its output function",
                   lambda t, x, v: nominal_model.output(t, x, v,
                                                        params=params),
                   t, x0, np.zeros(m), (nominal_model.noutputs,))
    try:
        outputs = _evaluated(
            "nominal_controller: the nominal loop's outputs (the model's "
            "output and the controller's)", lambda t, x, v: loop.output(
                t, x, v, params=params), t, X0, u, (loop.noutputs,))
    except ct.ControlArgument:
        # python-control reads a static controller's NaN as an "algebraic
        # loop": its output function alone, at the model's output and the
        # loop's inputs, names the cause
        read, given = dict(zip(nominal_model.output_labels, y)), iter(u)
        inputs = np.array([read[label] if label in read else next(given, 0.0)
                           for label in nominal_controller.input_labels])
        _evaluated("nominal_controller: its output function",
                   lambda t, x, v: nominal_controller.output(
                       t, x, v, params=params), t,
                   np.zeros(nominal_controller.nstates), inputs,
                   (nominal_controller.noutputs,))
        raise
    un = outputs[nominal_model.noutputs:nominal_model.noutputs + m]
    _evaluated("nominal_model: its update function (at the controller's "
               "output)", lambda t, x, v: nominal_model.dynamics(
                   t, x, v, params=params), t, x0, un, (n,))
    if nominal_controller.nstates:
        _evaluated("nominal_controller: its update function", lambda t, x, v:
                   loop.dynamics(t, x, v, params=params), t, X0, u,
                   (loop.nstates,))


def nominal_run(nominal_model, nominal_controller, x0, timepts, U=0.0,
                params=None):
    """The nominal loop (`nominal_loop`) and its run from `x0` over
    `timepts` with loop inputs `U`, states kept: python-control's RK45,
    or LSODA where the loop's fastest rate at the start times the span is
    beyond `STIFF_SPAN`."""
    from .fused import fuse
    from .loop import nominal_loop
    loop = nominal_loop(nominal_model, nominal_controller)
    n = nominal_model.nstates
    x0 = as_finite_array(x0, 'x0', (n,))
    X0 = np.concatenate([x0, np.zeros(loop.nstates - n)])
    timepts = time_points(timepts, 'timepts')
    U = _inputs(U, timepts, loop.ninputs)   # as python-control reads it
    if params is not None and not isinstance(params, dict):
        raise ct.ControlArgument(
            f"params: expected a dict of parameter values, got {params!r}")
    p = params or {}
    _check_first_evaluation(loop, nominal_model, nominal_controller,
                            timepts[0], X0, U[:, 0], p)
    method = 'RK45'
    try:
        u0 = U[:, 0]
        rate = np.abs(np.linalg.eigvals(loop.linearize(
            X0, u0, params=p).A)).max(initial=0.0)
        if rate * (timepts[-1] - timepts[0]) > STIFF_SPAN:
            method = 'LSODA'
    except Exception:   # noqa: BLE001 - no linearisation: the default method
        pass
    # the region is the box of the run: seen at DENSE_RUN points at least,
    # not only at the times given (two would miss every transient)
    dense = np.union1d(timepts, np.linspace(timepts[0], timepts[-1],
                                            DENSE_RUN))
    # fused: each block evaluated once per right-hand side, the same run
    fused = fuse(loop, compiled=False)

    def run(rtol, atol):
        resp = ct.input_output_response(
            fused, timepts, U, X0, params=p, return_x=True, t_eval=dense,
            solve_ivp_method=method,
            solve_ivp_kwargs=dict(rtol=rtol, atol=atol))
        if not np.all(np.isfinite(np.atleast_2d(resp.outputs))):
            raise ct.ControlArgument(
                "nominal_controller: the nominal loop (the controller on the "
                "nominal model) does not stay finite from x0; it must "
                "stabilise the nominal model before it can be augmented")
        return resp

    # absolute tolerances in each state's own size, from a coarse run: one
    # from the size of x0 and U would ask a pressure in pascals beside a
    # position in metres for 5e-11 Pa (a hydraulic servo's run took 416
    # thousand LSODA steps for it; 60 thousand in its own size, the coarse
    # run's included)
    size = max(np.abs(x0).max(initial=0.0), np.abs(U).max(initial=0.0)) \
        or 1.0
    try:
        coarse = run(SIZING_RTOL, SIZING_RTOL * 1e-3 * size)
        sizes = np.abs(np.atleast_2d(coarse.states)).max(axis=1, initial=0.0)
        resp = run(RUN_RTOL, RUN_RTOL * 1e-3 * np.where(
            sizes > 0.0, sizes, size))
    except RuntimeError as error:   # solve_ivp's, or a NaN's "algebraic loop"
        raise ct.ControlArgument(
            f"nominal_controller: the nominal loop (the controller on the "
            f"nominal model) cannot be run from x0 over timepts "
            f"({str(error)[:120]}): it diverges, or the model or the "
            f"controller gives no finite value along it; it must stabilise "
            f"the nominal model before it can be augmented") from None
    return loop, resp
