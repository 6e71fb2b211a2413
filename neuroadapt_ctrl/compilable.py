"""Dynamics numba can compile: plain functions of arrays.

python-control hands a block's functions a ``params`` dict, which numba
cannot compile.  `compilable` wraps ``fun(t, x, u, p)`` (or ``fun(t, x,
p)``), with ``p`` a float vector of the named parameters in order, as a
python-control callback ``(t, x, u, params)``: the Python path calls it
with ``p`` read from the dict, and a compiled loop (`simulate`,
`neuroadapt_ctrl.compiled`) compiles the same function with numba.
`compilable_system` is ``ct.nlsys`` with such callbacks.
"""

import inspect

import numpy as np
import control as ct

from ._kernels import numba
from ._memo import once_per_params
from ._validation import _short

__all__ = ['compilable', 'compilable_system', 'jitable']


class ArrayFunction:
    """``fun(..., p)`` called as ``(..., params)``: ``p`` the values of
    `names` in the params dict, in order (see `compilable`)."""

    def __init__(self, fun, names, defaults=None):
        self.fun, self.names = fun, names
        self.vector = once_per_params(_Vector(fun, names, defaults or {}))

    def __call__(self, *args):
        p = self.vector(args[-1])
        try:
            return self.fun(*args[:-1], p)
        except IndexError as error:     # name the likely cause
            raise IndexError(
                f"{error} (in {getattr(self.fun, '__name__', 'the function')}"
                f"; if the index is into p: p holds the {len(self.names)} "
                f"parameters {list(self.names)}, in that order, so declare "
                f"every parameter the function reads in params)") from error


class _Vector:
    """``params -> [params[name] for name in names]`` as a float vector."""

    def __init__(self, fun, names, defaults):
        self.fun, self.names, self.defaults = fun, names, defaults

    def __call__(self, params):
        params = {**self.defaults, **params}
        missing = [name for name in self.names if name not in params]
        if missing:
            raise ct.ControlArgument(
                f"params: {getattr(self.fun, '__name__', 'the function')} "
                f"reads {missing[0]!r}, which the params lack (they have "
                f"{sorted(map(str, params))})")
        values = [params[name] for name in self.names]
        try:
            p = np.array(values, dtype=float).reshape(len(self.names))
        except (TypeError, ValueError, OverflowError):
            p = None
        if any(isinstance(v, (bool, np.bool_, str, bytes)) for v in values):
            p = None        # a flag or text is no parameter value
        if p is None or not np.all(np.isfinite(p)):
            raise ct.ControlArgument(
                f"params: expected finite numbers for "
                f"{list(self.names)} (the vector p of "
                f"{getattr(self.fun, '__name__', 'the function')}), got "
                f"{_short(values)}")
        return p


def compilable(fun, params=()):
    """A function of arrays as a python-control callback.

    Parameters
    ----------
    fun : callable
        ``fun(t, x, u, p)`` (an update or output function) or ``fun(t, x,
        p)`` (``g0``, a slack matrix ``C(X)``): plain numpy and Python in the
        subset numba compiles, returning an array.  ``p`` is a float vector
        of the parameters `params`, in order.  A numba dispatcher
        (``@numba.njit``) is accepted; its Python function is used.
    params : sequence of str or dict
        The names of the parameters ``p`` holds; a dict gives their
        defaults too (its keys, in order), used where a call's params lack
        one.

    Returns
    -------
    callable
        ``(t, x, u, params)`` (or ``(t, x, params)``): what python-control
        calls, reading ``p`` from the params dict.

    Examples
    --------
    >>> import numpy as np
    >>> import neuroadapt_ctrl as nac
    >>> def pendulum(t, x, u, p):
    ...     return np.array([x[1], -p[0] * np.sin(x[0]) + u[0]])
    >>> f = nac.compilable(pendulum, ['g'])
    >>> f(0.0, np.array([0.0, 1.0]), np.array([2.0]), {'g': 9.81})
    array([1., 2.])
    """
    fun = getattr(fun, 'py_func', fun)      # a numba dispatcher's function
    if not callable(fun) or not _arities(fun):
        raise ct.ControlArgument(
            f"fun: expected a function fun(t, x, u, p) or fun(t, x, p), got "
            f"{_described(fun)}")
    if isinstance(params, str) or not all(
            isinstance(name, str) for name in params):
        raise ct.ControlArgument(
            f"params: expected parameter names (strings, or a dict), got "
            f"{_short(params)}")
    return ArrayFunction(fun, tuple(params),
                         dict(params) if isinstance(params, dict) else None)


def compilable_system(updfcn, outfcn=None, params=None, **keywords):
    """``ct.nlsys`` with callbacks numba can compile.

    Parameters
    ----------
    updfcn, outfcn : callable or None
        ``f(t, x, u, p)`` as for `compilable`; `outfcn` None outputs the
        state, as for ``ct.nlsys``; `updfcn` None makes a static block (no
        states: a nominal controller ``u = k(t, x_n, ...)``, say), as for
        ``ct.nlsys``.
    params : dict, optional
        Parameter defaults, in the order of ``p``.  ``params=`` of a
        simulation changes them as for any python-control system.
    **keywords
        Passed to ``ct.nlsys`` (``states``, ``inputs``, ``outputs``,
        ``name``, ...).

    Returns
    -------
    NonlinearIOSystem

    Examples
    --------
    >>> import numpy as np
    >>> import control as ct
    >>> import neuroadapt_ctrl as nac
    >>> def rhs(t, x, u, p):
    ...     return np.array([x[1], -p[0] * x[0] - p[1] * x[1] + u[0]])
    >>> sys = nac.compilable_system(rhs, params={'k': 4.0, 'c': 0.5},
    ...                             states=2, inputs=1, outputs=2)
    >>> sys.dynamics(0.0, [1.0, 0.0], [1.0], params={'k': 2.0})
    array([ 0., -1.])
    >>> def law(t, x, u, p):                 # a static block: no update
    ...     return np.array([-p[0] * u[0]])
    >>> gain = nac.compilable_system(None, law, params={'k': 3.0}, inputs=1,
    ...                              outputs=1)
    >>> gain.nstates, gain.output(0.0, [], [2.0])
    (0, array([-6.]))
    """
    for what, fun in (('updfcn', updfcn), ('outfcn', outfcn)):
        fun = getattr(fun, 'py_func', fun)
        if fun is not None and not callable(fun):
            raise ct.ControlArgument(
                f"{what}: expected a function {what}(t, x, u, p) or None, "
                f"got {_short(fun)}")
        if fun is not None and 4 not in _arities(fun):
            raise ct.ControlArgument(
                f"{what}: expected a function {what}(t, x, u, p) (p: the "
                f"params vector), got {_described(fun)}")
    params = {} if params is None else params
    if not isinstance(params, dict):
        raise ct.ControlArgument(
            f"params: expected a dict of parameter defaults, got "
            f"{_short(params)}")
    if updfcn is None and outfcn is None:
        raise ct.ControlArgument(
            "updfcn, outfcn: expected an update function, an output "
            "function or both, got neither")
    update = None if updfcn is None else compilable(updfcn, params)
    output = None if outfcn is None else compilable(outfcn, params)
    sys = ct.nlsys(update, output, params=params, **keywords)
    (update or output).vector(sys.params)   # the defaults are numbers
    return sys


def _arities(fun):
    """Which of the callbacks' argument counts, 4 ``(t, x, u, p)`` and 3
    ``(t, x, p)``, `fun` accepts (both, for a signature unknown)."""
    try:
        signature = inspect.signature(fun)
    except (TypeError, ValueError):
        return (4, 3)
    accepted = []
    for count in (4, 3):
        try:
            signature.bind(*range(count))
        except TypeError:
            continue
        accepted.append(count)
    return tuple(accepted)


def _described(fun):
    """`fun` and its signature, for a message."""
    try:
        return (f"{getattr(fun, '__name__', type(fun).__name__)}"
                f"{inspect.signature(fun)}")
    except (TypeError, ValueError):
        return _short(fun)


def jitable(fun):
    """Mark a helper that a `compilable` function calls.

    numba compiles only the functions it is given and those marked so; a
    marked helper stays the plain Python function when Python calls it
    (numba's ``register_jitable``; without numba, `fun` itself).

    Parameters
    ----------
    fun : callable
        A function in the subset of numpy and Python numba compiles.

    Returns
    -------
    callable
        `fun`, callable from Python as before and from compiled code.

    Examples
    --------
    >>> import numpy as np
    >>> import neuroadapt_ctrl as nac
    >>> @nac.jitable
    ... def spring(x, k):
    ...     return -k * x
    >>> spring(2.0, 3.0)
    -6.0
    """
    if numba is None:
        return fun
    from numba.extending import register_jitable
    return register_jitable(fun)


_JITTED = {}


def jit(fun):
    """`fun` compiled by numba, once per function (cached on disk when
    numba can cache it: a function defined at module level in a file)."""
    if numba is None:
        return fun
    jitted = _JITTED.get(fun)
    if jitted is None:
        jitted = _JITTED[fun] = numba.njit(cache=_cacheable(fun))(fun)
    return jitted


def _cacheable(fun):
    try:
        source = inspect.getsourcefile(fun)
    except TypeError:
        return False
    return bool(source) and not fun.__code__.co_freevars and \
        '<' not in fun.__qualname__ and source.endswith('.py')
