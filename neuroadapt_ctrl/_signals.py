"""Signal labels, python-control style."""

import numpy as np
import control as ct

__all__ = []


def labels(prefix, size):
    """Signal labels ``prefix[0] ... prefix[size-1]``."""
    return [f"{prefix}[{i}]" for i in range(size)]


def no_states(t, x, u, params):
    """The update function of a static block: no states, no rates."""
    return np.zeros(0)


def static_system(output, **keywords):
    """``ct.nlsys(None, output, ...)``, picklable.

    python-control gives a static system a lambda as its update function;
    this replaces it with `no_states`, which does the same and pickles.
    """
    sys = ct.nlsys(None, output, **keywords)
    if sys.nstates == 0:
        sys.updfcn = no_states
    return sys


class _Interconnected:
    """An interconnection's update or output function, as python-control's.

    `ct.interconnect` makes them closures over the system; this does the
    same (`method` is ``'_rhs'`` or ``'_out'``) and pickles.
    """

    def __init__(self, sys, method):
        self.sys, self.method = sys, method

    def __call__(self, t, x, u, params):
        self.sys._update_params(params)
        return getattr(self.sys, self.method)(t, x, u)


def interconnect(*args, **keywords):
    """``ct.interconnect(...)``, picklable (see `_Interconnected`)."""
    sys = ct.interconnect(*args, **keywords)
    if isinstance(sys, ct.InterconnectedSystem):
        sys.updfcn = _Interconnected(sys, '_rhs')
        sys.outfcn = _Interconnected(sys, '_out')
    return sys
