"""Argument checks shared by the public factories.

Every error names the argument, quotes the value and says what was expected,
and uses python-control's exception types so callers can catch them alike.
"""

import math

import numpy as np
import control as ct

__all__ = []


def _short(value):
    """A one-line rendering of `value` for error messages."""
    text = np.array2string(np.asarray(value), threshold=8, precision=4) \
        if isinstance(value, (np.ndarray, list, tuple)) else repr(value)
    return text.replace("\n", "")


def as_finite_array(value, name, shape=None):
    """Convert to a float array, check it is finite and, if given, its shape."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ct.ControlArgument(
            f"{name}: expected a numeric array, got {_short(value)}") from None
    if shape is not None and arr.shape != tuple(shape):
        raise ct.ControlDimension(
            f"{name}: expected shape {tuple(shape)}, got shape {arr.shape} "
            f"({_short(value)})")
    if not np.all(np.isfinite(arr)):
        raise ct.ControlArgument(
            f"{name}: expected finite values, got {_short(value)}")
    return arr


def per_channel(value, name, size, *, positive=False, nonnegative=False):
    """Broadcast a scalar or length-`size` vector of per-channel values."""
    arr = as_finite_array(value, name)
    if arr.ndim == 0:
        arr = np.full(size, float(arr))
    if arr.shape != (size,):
        raise ct.ControlDimension(
            f"{name}: expected a scalar or a vector of length {size}, got "
            f"shape {arr.shape} ({_short(value)})")
    if positive and np.any(arr <= 0):
        raise ct.ControlArgument(
            f"{name}: expected positive values, got {_short(value)}")
    if nonnegative and np.any(arr < 0):
        raise ct.ControlArgument(
            f"{name}: expected non-negative values, got {_short(value)}")
    return arr


def gain_matrix(value, name, size):
    """A positive definite gain: scalar, diagonal vector or full matrix."""
    arr = as_finite_array(value, name)
    if arr.ndim < 2:
        arr = np.diag(per_channel(arr, name, size))
    if arr.shape != (size, size):
        raise ct.ControlDimension(
            f"{name}: expected a scalar, a vector of length {size} or a "
            f"{size}x{size} matrix, got shape {arr.shape}")
    if np.min(np.linalg.eigvalsh((arr + arr.T) / 2)) <= 0:
        raise ct.ControlArgument(
            f"{name}: expected a positive definite matrix, got {_short(value)}")
    return arr


def positive_int(value, name):
    """Check an iteration count or size."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) \
            or value < 1:
        raise ct.ControlArgument(
            f"{name}: expected a positive integer, got {value!r}")
    return int(value)


def positive_float(value, name):
    """Check a tolerance or step."""
    try:
        val = float(value)
    except (TypeError, ValueError):
        raise ct.ControlArgument(
            f"{name}: expected a positive number, got {value!r}") from None
    if not np.isfinite(val) or val <= 0:
        raise ct.ControlArgument(
            f"{name}: expected a positive number, got {value!r}")
    return val


def choice(value, name, options):
    """Check that `value` is one of `options`."""
    if value not in options:
        raise ct.ControlArgument(
            f"{name}: expected one of {sorted(options)}, got {value!r}")
    return value


def all_finite(y):
    """Whether every entry of the float array `y` is finite.

    A finite sum means all finite and costs less to test; the exact test
    runs only when the sum is not finite (an overflow of finite values).
    """
    return math.isfinite(y.sum()) or bool(np.isfinite(y).all())
