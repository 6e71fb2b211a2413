"""Memoisation for block functions that python-control calls repeatedly.

`interconnect` hands a block the same params dict for a whole run and
evaluates every output several times per right-hand side, up to one pass
per block, most of them with the inputs of the pass before; these helpers
make the repeats free.
"""

import numpy as np

__all__ = []


def once_per_params(fun):
    """Memoise ``fun(params)`` on the identity of the params dict.

    python-control hands a block the same dict for a whole simulation, so
    validating or merging parameters once per dict is once per run.  The
    wrapper keeps the last dict alive, so its identity cannot be reused.
    """
    last = {'params': None, 'value': None}

    def wrapper(params):
        if last['params'] is not params:
            last['value'] = fun(params)
            last['params'] = params
        return last['value']
    return wrapper


def once_per_input(output):
    """Memoise a block's ``output(t, x, u, params)`` on its last call.

    A repeat with the same time, state, input (compared by value) and params
    dict returns the same array, made read-only so that no caller can
    change what the next repeat returns.
    """
    last = {'key': None, 'params': None, 'value': None}

    def wrapper(t, x, u, params):
        key = (t, np.asarray(x).tobytes(), np.asarray(u).tobytes())
        if last['key'] != key or last['params'] is not params:
            value = np.asarray(output(t, x, u, params))
            value.flags.writeable = False
            last['value'], last['key'], last['params'] = value, key, params
        return last['value']
    return wrapper
