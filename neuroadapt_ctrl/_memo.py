"""Memoisation for block functions that python-control calls repeatedly.

`interconnect` hands a block the same params dict for a whole run and
evaluates every output several times per right-hand side, up to one pass
per block, most of them with the inputs of the pass before; these helpers
make the repeats free.  Each keeps its last call as one tuple, replaced
whole, so a thread never reads one call's key with another's value.
They are classes, not closures, so that a block pickles; the cache is
dropped on pickling (an unpickled wrapper starts empty).
"""

import numpy as np

__all__ = []


class _Memo:
    """A memoised function, picklable: its cache is dropped on pickling."""

    _empty = ()

    def __init__(self, fun):
        self.fun = fun
        self.last = self._empty

    def __getstate__(self):
        state = self.__dict__.copy()
        state['last'] = self._empty
        return state


class once_per_params(_Memo):
    """Memoise ``fun(params)`` on the identity of the params dict.

    python-control hands a block the same dict for a whole simulation, so
    validating or merging parameters once per dict is once per run.  A
    function several blocks share (the nominal model's, read by its block,
    the controller and the approximate system, each with its own dict)
    sees a few dicts in turn: the last `size` are kept, alive, so their
    identities cannot be reused.
    """

    _empty = ()                 # ((params, value), ...), newest first

    def __init__(self, fun, size=4):
        super().__init__(fun)
        self.size = size

    def __call__(self, params):
        entries = self.last
        for seen, value in entries:
            if seen is params:
                return value
        value = self.fun(params)
        self.last = ((params, value),) + entries[:self.size - 1]
        return value


class once_per_input(_Memo):
    """Memoise a block's ``output(t, x, u, params)`` on its last call.

    A repeat with the same time, state, input (compared by value) and params
    dict returns the same array, made read-only so that no caller can
    change what the next repeat returns.
    """

    _empty = (None, None, None)     # (key, params, value)

    def __call__(self, t, x, u, params):
        key = (t, np.asarray(x).tobytes(), np.asarray(u).tobytes())
        seen, seen_params, value = self.last
        if seen != key or seen_params is not params:
            value = np.asarray(self.fun(t, x, u, params))
            value.flags.writeable = False
            self.last = (key, params, value)
        return value
