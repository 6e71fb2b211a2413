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
- the adaptive law is updated by forward Euler, ``W+ = W + h W'``.  Its
  exact hold discretisation differs by the factor ``(1 - exp(-a h)) /
  (a h)`` with ``a = gamma sigma`` (1e-5 in the paper's designs: equal to
  1e-7), and has no closed form under projection, so Euler is the method.
"""

import numpy as np
import control as ct

from ._signals import no_states
from ._validation import _short, positive_float, positive_int
from .integrators import rk4_step

__all__ = []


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
