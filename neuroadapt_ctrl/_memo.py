"""Memoisation for block functions that python-control calls repeatedly.

`interconnect` hands a block the same params dict for a whole run and
evaluates every output several times per right-hand side, up to one pass
per block, most of them with the inputs of the pass before; these helpers
make the repeats free.  Each keeps its last call as one tuple, replaced
whole, so a thread never reads one call's key with another's value.
"""

import numpy as np

__all__ = []


def once_per_params(fun):
    """Memoise ``fun(params)`` on the identity of the params dict.

    python-control hands a block the same dict for a whole simulation, so
    validating or merging parameters once per dict is once per run.  The
    wrapper keeps the last dict alive, so its identity cannot be reused.
    """
    last = [(None, None)]       # (params, value)

    def wrapper(params):
        seen, value = last[0]
        if seen is not params:
            value = fun(params)
            last[0] = (params, value)
        return value
    return wrapper


def once_per_input(output):
    """Memoise a block's ``output(t, x, u, params)`` on its last call.

    A repeat with the same time, state, input (compared by value) and params
    dict returns the same array, made read-only so that no caller can
    change what the next repeat returns.
    """
    last = [(None, None, None)]     # (key, params, value)

    def wrapper(t, x, u, params):
        key = (t, np.asarray(x).tobytes(), np.asarray(u).tobytes())
        seen, seen_params, value = last[0]
        if seen != key or seen_params is not params:
            value = np.asarray(output(t, x, u, params))
            value.flags.writeable = False
            last[0] = (key, params, value)
        return value
    return wrapper
