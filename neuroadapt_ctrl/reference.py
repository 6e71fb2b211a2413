"""Reference blocks: ``R(t)`` and its first two derivatives as signals.

A tracking loop then needs no external input: the reference is a block of
the diagram, and another reference is another block.
"""

import numpy as np
import control as ct

from . import _kernels
from ._signals import labels, static_system
from ._memo import once_per_input
from ._validation import (_short, all_finite, callable_of, per_channel,
                          positive_float, positive_int, system_name)

__all__ = ['create_reference', 'create_sinusoid_reference']


def create_reference(r, rdot=None, rddot=None, size=1, step=1e-4,
                     name='reference'):
    """A block with no inputs whose outputs are ``R(t), R'(t), R''(t)``.

    Parameters
    ----------
    r : callable
        ``r(t) -> (size,)``.
    rdot, rddot : callable, optional
        The derivatives; central differences of `r` (step `step`) if not
        given.
    size : int
        Number of reference channels.
    step : float
        Difference step for missing derivatives.
    name : str
        System name.

    Returns
    -------
    NonlinearIOSystem
        Static, no inputs, outputs ``r[k], rdot[k], rddot[k]``.

    Examples
    --------
    >>> import numpy as np
    >>> import neuroadapt_ctrl as nac
    >>> ref = nac.create_reference(lambda t: [t ** 2])
    >>> ref.output(1.0, [], []).round(6)
    array([1., 2., 2.])
    """
    for fun, what in ((r, 'r'), (rdot, 'rdot'), (rddot, 'rddot')):
        if fun is not None and not callable(fun):
            raise ct.ControlArgument(
                f"{what}: expected a callable of time, got {fun!r}")
        if fun is not None:
            callable_of(fun, what, f"{what}(t)")
    if r is None:
        raise ct.ControlArgument("r: expected a callable of time, got None")
    size = positive_int(size, 'size')
    h = positive_float(step, 'step')
    system_name(name)

    output = once_per_input(_Reference(r, rdot, rddot, size, h))

    try:
        output(0.0, None, None, {})
    except ct.ControlArgument:      # not finite: already says so
        raise
    except (TypeError, ValueError) as exc:
        raise ct.ControlDimension(
            f"r: expected r(t) (and its derivatives) to return {size} "
            f"values ({exc})") from None
    return static_system(output, inputs=0, name=name,
                         outputs=labels('r', size) + labels('rdot', size)
                         + labels('rddot', size))


def create_sinusoid_reference(period, amplitude=1.0, size=1,
                              name='reference'):
    """``R(t) = amplitude sin(2 pi t / period)`` on every channel.

    Parameters
    ----------
    period : float
        Period (s), positive.
    amplitude : float or array_like
        Amplitude, finite; one per channel or the same for all.
    size : int
        Number of channels.
    name : str
        System name.

    Returns
    -------
    NonlinearIOSystem
        See `create_reference`; the derivatives are analytic.

    Examples
    --------
    >>> import numpy as np
    >>> import neuroadapt_ctrl as nac
    >>> ref = nac.create_sinusoid_reference(period=4.0)
    >>> ref.output(1.0, [], []).round(6)   # R = 1, R' = 0, R'' = -(pi/2)^2
    array([ 1.      ,  0.      , -2.467401])
    """
    period = positive_float(period, 'period')
    system_name(name)
    omega = 2 * np.pi / period
    amplitude = per_channel(amplitude, 'amplitude', positive_int(size, 'size'))
    return create_reference(
        _Sinusoid(amplitude, omega, 0), _Sinusoid(amplitude, omega, 1),
        _Sinusoid(amplitude, omega, 2), size=size, name=name)


class _Sinusoid:
    """``amplitude sin(omega t)`` or its first or second derivative."""

    def __init__(self, amplitude, omega, order):
        self.amplitude, self.omega, self.order = amplitude, omega, order

    def __call__(self, t):
        return _kernels.plain.sinusoid(self.amplitude, self.omega, self.order,
                                       t)


class _Reference:
    """The reference block's output ``[R, R', R'']`` at time t."""

    def __init__(self, r, rdot, rddot, size, h):
        self.r, self.rdot, self.rddot = r, rdot, rddot
        self.size, self.h = size, h
        self.sinusoid = _sinusoid(r, rdot, rddot, size)

    def data(self, params):
        """`sinusoid_signals`' data (a sinusoid's reference only): the
        amplitude per channel and the angular frequency."""
        return self.sinusoid

    def _sized(self, fun, what, t):
        value = np.asarray(fun(t), dtype=float)
        if value.size != self.size:     # reshape's error names no function
            raise ct.ControlDimension(
                f"{what}: {what}(t) returned {value.size} values "
                f"{_short(value)} at t = {t!r}; expected {self.size} (size)")
        return value.reshape(self.size)

    def value(self, t):
        return self._sized(self.r, 'r', t)

    def first(self, t):
        if self.rdot is not None:
            return self._sized(self.rdot, 'rdot', t)
        h = self.h
        return (self.value(t + h) - self.value(t - h)) / (2 * h)

    def second(self, t):
        h = self.h
        if self.rddot is not None:
            return self._sized(self.rddot, 'rddot', t)
        if self.rdot is not None:
            return (self.first(t + h) - self.first(t - h)) / (2 * h)
        return (self.value(t + h) - 2 * self.value(t)
                + self.value(t - h)) / h ** 2

    def __call__(self, t, x, u, params):
        size = self.size
        if self.sinusoid is not None:
            y = sinusoid_signals(_kernels.plain, size, t, x, u,
                                 self.data(params))
        else:
            y = np.concatenate([self.value(t), self.first(t),
                                self.second(t)])
        if not all_finite(y):
            # the cause, here, rather than a NaN state somewhere downstream
            raise ct.ControlArgument(
                f"r: expected r(t) and its derivatives to be finite, got "
                f"R = {_short(y[:size])}, R' = {_short(y[size:2 * size])}, "
                f"R'' = {_short(y[2 * size:])} at t = {t!r}")
        return y


def _sinusoid(r, rdot, rddot, size):
    """``(amplitude per channel, omega)`` where `r`, `rdot` and `rddot` are
    one sinusoid and its derivatives (`create_sinusoid_reference`), else
    None."""
    parts = (r, rdot, rddot)
    if not all(isinstance(part, _Sinusoid) and part.order == order
               and part.omega == r.omega
               and np.array_equal(part.amplitude, r.amplitude)
               for order, part in enumerate(parts)):
        return None
    return np.asarray(r.amplitude, dtype=float) * np.ones(size), \
        float(r.omega)


def sinusoid_signals(kernels, size, t, x, u, data):
    """``[R, R', R'']`` of the sinusoid ``amplitude sin(omega t)`` on each
    of `size` channels (`_kernels.sinusoid`), ``data = (amplitude,
    omega)``.

    A sinusoid's reference block's one function: the Python block calls
    it, the compiled loop writes it in."""
    amplitude, omega = data
    out = np.empty(3 * size)
    for order in range(3):
        for k in range(size):
            out[order * size + k] = kernels.sinusoid(amplitude[k], omega,
                                                     order, t)
    return out
