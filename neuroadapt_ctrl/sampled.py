"""Sampled-data blocks: the loop as one discrete-time python-control system.

python-control's `interconnect` does not mix continuous and discrete time,
so a sampled loop (``create_adaptive_loop(..., dt=h)``) makes every block
discrete with period ``h``:

- static blocks (the model-following controller, the actuator, an LQR
  nominal controller) are evaluated once per sample and held;
- the plant, the nominal model and any other continuous block with states
  are integrated over one sample with their inputs held, by ``substeps``
  steps of RK4 (`rk4_step`, the formula `RK4` steps with): the plant under
  a zero-order hold, to the integrator's accuracy; a linear (`StateSpace`)
  nominal controller, reference or sensor takes its exact hold (`ct.c2d`);
- the approximate system is updated by its exact zero-order-hold
  discretisation: with its inputs held, ``Xa' = q - Xa`` (``q`` the held
  ``f0 + g0 U + C Us + dhat + X``) is linear in ``Xa`` with Jacobian
  ``-I``, so ``Xa+ = Xa + (1 - exp(-h)) Xa'``, one evaluation;
- the adaptive law takes a semi-implicit step (`ErrorAfterStep`): the
  weights of sample ``j`` are ``W_j = W_{j-1} + h W'`` with the features of
  sample ``j - 1`` and the training error they produced, at sample ``j``
  (forward Euler, ``weight_step='euler'``, takes both at ``j - 1``).  Per
  direction of the features, the training error ``e`` and the weight error
  ``w`` obey ``e_j = (1 - Ka h) e_{j-1} - h w_{j-1}`` and the step
  ``w_j = w_{j-1} + h gamma |Phi|^2 e``: with ``e`` of sample ``j`` the map
  keeps ``det = 1 - Ka h`` and is stable for ``gamma |Phi|^2 h^2 < 2 (2 -
  Ka h)``; with ``e_{j-1}`` (Euler) ``det = 1 - Ka h + gamma |Phi|^2 h^2``,
  stable only for ``gamma |Phi|^2 h < Ka`` (`stable_learning_rate`).  The
  controller has the error of sample ``j`` before it solves, so the step
  is causal.
"""

import warnings

import numpy as np
import control as ct

from ._signals import no_states
from ._validation import _short, positive_float, positive_int
from .integrators import rk4_step

__all__ = ['stable_learning_rate', 'learning_rate_bounds']

#: The adaptive law's sample steps (`sampled_law`)
WEIGHT_STEPS = ('semi-implicit', 'euler')


def check_period(dt):
    """The sample period, a positive finite number (not text, not bool)."""
    return positive_float(dt, 'dt', 'a positive sample period (s), or None '
                          'for a continuous-time loop')


class HeldRK4:
    """One sample of ``x' = f(t, x, u)`` with ``u`` held: RK4 substeps."""

    def __init__(self, fun, dt, substeps):
        self.fun, self.dt, self.substeps = fun, dt, substeps

    def __call__(self, t, x, u, params):
        fun, h = self.fun, self.dt / self.substeps

        def rate(tau, state):
            return np.asarray(fun(tau, state, u, params), dtype=float)

        x = np.asarray(x, dtype=float)
        for k in range(self.substeps):
            tk = t + k * h
            x_new = rk4_step(rate, tk, x, rate(tk, x), h)
            if x_new is None:   # diverged within the sample: go on with NaN,
                return np.full(x.shape, np.nan)  # the blocks name it
            x = x_new
        return x


class EulerStep:
    """``x+ = x + step * f(t, x, u)``: one evaluation per sample."""

    def __init__(self, fun, step):
        self.fun, self.step = fun, step

    def __call__(self, t, x, u, params):
        return x + self.step * np.asarray(self.fun(t, x, u, params),
                                          dtype=float)


class ErrorAfterStep:
    """The adaptive law's semi-implicit sample step.

    Its state is the weights ``W_{j-1}`` and the law's inputs of sample
    ``j - 1`` (``x, xa, u, us, ...``).  At sample ``j`` it outputs ``W_j =
    W_{j-1} + h rate(W_{j-1}, inputs)``, `rate` the law's own update
    function on the inputs of sample ``j - 1`` with their ``xa`` moved so
    that ``x - xa`` is the training error of sample ``j``; it then stores
    ``W_j`` and the inputs of sample ``j``.
    """

    def __init__(self, rate, dt, nw, n):
        self.rate, self.dt, self.nw, self.n = rate, dt, nw, n

    def output(self, t, state, u, params):
        nw, n = self.nw, self.n
        state, u = np.asarray(state, dtype=float), np.asarray(u, dtype=float)
        W, inputs = state[:nw], state[nw:].copy()
        inputs[n:2 * n] = inputs[:n] - (u[:n] - u[n:2 * n])
        return W + self.dt * np.asarray(
            self.rate(t - self.dt, W, inputs, params), dtype=float)

    def update(self, t, state, u, params):
        return np.concatenate([self.output(t, state, u, params),
                               np.asarray(u, dtype=float)])


def sampled_law(law, dt, weight_step, n):
    """The adaptive law `law` of `n` states sampled at `dt`:
    `ErrorAfterStep` (``weight_step='semi-implicit'``) or forward Euler
    (``'euler'``)."""
    if weight_step == 'euler':
        return sampled_euler(law, dt, dt)
    step = ErrorAfterStep(law.updfcn, dt, law.nstates, n)
    new = ct.nlsys(
        step.update, step.output, inputs=law.input_labels,
        outputs=law.output_labels,
        states=list(law.state_labels)
        + [f"last_{label}" for label in law.input_labels],
        name=law.name, dt=dt, params=law.params)
    for key, value in vars(law).items():
        vars(new).setdefault(key, value)
    return new


def stable_learning_rate(dt, Ka, size, weight_step='semi-implicit'):
    """The largest stable ``gamma`` of a sampled loop's linearised learning.

    Per direction of the features, with ``|Phi|^2 = size`` and ``h = dt``:
    ``gamma size h^2 < 2 (2 - Ka h)`` for the semi-implicit weight step,
    ``gamma size h < Ka`` for forward Euler (see `neuroadapt_ctrl.sampled`).

    Parameters
    ----------
    dt : float
        Sample period, in the model's unit of time.
    Ka : float
        The approximate system's gain.
    size : float
        ``|Phi|^2``, the squared norm of a channel's features.
    weight_step : {'semi-implicit', 'euler'}

    Returns
    -------
    float

    Examples
    --------
    Trig features of one state (``|Phi|^2 = 2``), ``Ka = 1``, at 10 Hz:

    >>> import neuroadapt_ctrl as nac
    >>> round(nac.stable_learning_rate(0.1, 1.0, 2.0), 9)
    190.0
    >>> round(nac.stable_learning_rate(0.1, 1.0, 2.0, "euler"), 9)
    5.0
    """
    dt = check_period(dt)
    Ka = positive_float(Ka, 'Ka')
    size = positive_float(size, 'size')
    if weight_step not in WEIGHT_STEPS:
        raise ct.ControlArgument(
            f"weight_step: expected one of {list(WEIGHT_STEPS)}, got "
            f"{weight_step!r}")
    if weight_step == 'euler':
        return Ka / (size * dt)
    return 2.0 * (2.0 - Ka * dt) / (size * dt ** 2)


def learning_rate_bounds(networks, m, ns, Ka, dt, weight_step='semi-implicit'):
    """`stable_learning_rate` of each channel of `networks`.

    ``|Phi|^2`` at ``X = 0``, ``U = 0``, ``Us = 0``; infinite for a channel
    with no network (or no feature there).

    Parameters
    ----------
    networks : ChannelNetworks
    m, ns : int
        Controls and slack controls.
    Ka, dt, weight_step
        As for `stable_learning_rate`.

    Returns
    -------
    ndarray, shape (n,)

    Examples
    --------
    >>> import neuroadapt_ctrl as nac
    >>> nets = nac.ChannelNetworks([nac.KroneckerBasis(x={0: 'trig'})])
    >>> nac.learning_rate_bounds(nets, 1, 0, 1.0, 0.1).round(9)
    array([190.])
    """
    bounds = np.full(networks.nstates, np.inf)
    for i, basis in enumerate(networks.bases):
        if basis is None:
            continue
        phi = basis(np.zeros(networks.nstates), u=np.zeros(m),
                    us=np.zeros(ns))
        size = float(phi @ phi)
        if size > 0:
            bounds[i] = stable_learning_rate(dt, Ka, size, weight_step)
    return bounds


def check_learning_rate(networks, m, ns, gamma, Ka, dt, weight_step):
    """Warn, with the numbers, where a channel's ``gamma`` is beyond its
    `learning_rate_bounds`."""
    gamma = np.broadcast_to(np.asarray(gamma, dtype=float),
                            (networks.nstates,))
    bounds = learning_rate_bounds(networks, m, ns, Ka, dt, weight_step)
    for i in np.flatnonzero(gamma > bounds):
        better = "" if weight_step != 'euler' else (
            f", or weight_step='semi-implicit' (stable up to "
            f"{learning_rate_bounds(networks, m, ns, Ka, dt)[i]:.3g})")
        warnings.warn(
            f"gamma: {gamma[i]:.3g} on x[{i}] is beyond the stable learning "
            f"rate {bounds[i]:.3g} of the {weight_step} weight step at dt = "
            f"{dt:g} (Ka = {Ka:g}, |Phi|^2 at X = 0; nac.stable_learning_rate"
            f"): the weights oscillate and grow from sample to sample; a "
            f"gamma below {bounds[i]:.3g}{better}", UserWarning, stacklevel=3)


def _rebuilt(sys, update, dt):
    """`sys` as a discrete nlsys with `update`, its labels, params, name."""
    new = ct.nlsys(
        update, sys.outfcn, states=sys.state_labels or None,
        inputs=sys.input_labels,
        outputs=sys.output_labels, name=sys.name, dt=dt, params=sys.params)
    if sys.nstates == 0:
        new.updfcn = no_states
    for key, value in vars(sys).items():    # what the user set (lqr_gain)
        vars(new).setdefault(key, value)
    return new


def sampled_block(sys, dt, substeps, what):
    """`sys` as a block of the loop sampled at `dt`.

    Static blocks are held; continuous blocks with states are integrated
    over the sample by `HeldRK4`; a discrete block must already run at
    `dt` (see `exact_hold` for linear blocks).
    """
    if sys is None:
        return None
    if sys.isdtime(strict=True):
        if sys.dt is not True and not np.isclose(sys.dt, dt, rtol=1e-12,
                                                 atol=0):
            raise ct.ControlArgument(
                f"{what}: a discrete-time block with period {sys.dt!r} in a "
                f"loop sampled at dt = {dt!r}; give it continuous (the loop "
                f"samples it) or at dt")
        return sys
    if not isinstance(sys, ct.NonlinearIOSystem):
        raise ct.ControlArgument(
            f"{what}: cannot sample {_short(sys)} in a loop with dt; give a "
            f"NonlinearIOSystem, a StateSpace or a discrete-time system at "
            f"dt = {dt!r}")
    if sys.nstates == 0:
        return _rebuilt(sys, None, dt)
    return _rebuilt(sys, HeldRK4(sys.updfcn, dt,
                                 positive_int(substeps, 'substeps')), dt)


def exact_hold(sys, dt):
    """A continuous `StateSpace` `sys` by its exact zero-order hold
    (`ct.c2d`); any other block as it is."""
    if isinstance(sys, ct.StateSpace) and sys.isctime(strict=True):
        return ct.c2d(sys, dt, 'zoh', name=sys.name)
    return sys


def sampled_euler(sys, dt, step):
    """A block of the library, `sys`, updated by ``x + step * x'``."""
    return _rebuilt(sys, EulerStep(sys.updfcn, step), dt)


def zoh_step(dt, rate=1.0):
    """The exact hold step of ``x' = q - rate x``: ``(1 - exp(-rate dt)) /
    rate``."""
    return -np.expm1(-rate * dt) / rate
