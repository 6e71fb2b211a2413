"""A user's block as the loop calls it: its own params, and a non-finite
or wrong-size result named by the block (what python-control does not)."""

import numpy as np
import control as ct

from ._memo import once_per_params
from ._signals import no_states
from ._validation import _short, all_finite
from .solver import ControlSolveError

#: A state or input beyond this has blown up: no physical signal gets here,
#: in any unit (an aircraft's hedged model reached 1e78 before its rates
#: overflowed, and was blamed as a bad block)
_DIVERGED = 1e50


class _UserFunction:
    """A user block's update or output function, as the loop calls it.

    Two things python-control does not: parameters per block, and a
    non-finite result named by its block.

    - `ct.interconnect` hands every block the union of all blocks' params,
      so a plant and its model that both declare ``m`` would both see one
      value.  Inside the loop the params a block declares are keyed
      ``'<name>.<param>'`` and this wrapper hands the block its own, updated
      by any ``'<name>.<param>'`` given at simulation.
    - A NaN or inf from a block at a finite state and input is announced
      here, with the block, the time and the values; downstream it would
      only show as python-control's "algebraic loop detected".
    - So is a result of the wrong size (`size` values, one per state or
      output), at any time: one value for two states would be broadcast
      silently, three would fail in numpy naming no block.
    """

    def __init__(self, fun, name, what, defaults, check=True, size=None):
        self.fun, self.name, self.what, self.check = fun, name, what, check
        self.size = size
        self.prefix, self.defaults = f"{name}.", dict(defaults)
        # a block that declares no params sees them all, as python-control
        # gives them: no per-call lookup
        self.local = once_per_params(self._local) if defaults else None

    def _local(self, params):
        # keys checked by the controller (`check_block_params`)
        n = len(self.prefix)
        own = {key[n:]: value for key, value in params.items()
               if isinstance(key, str) and key.startswith(self.prefix)
               and key[n:] in self.defaults}
        return {**self.defaults, **own}

    def __call__(self, t, x, u, params):
        try:
            value = self.fun(t, x, u, params if self.local is None
                             else self.local(params))
        except OverflowError as error:      # math.exp of a state run away
            if not self.check:
                raise
            size = max(np.abs(np.asarray(x, dtype=float)).max(initial=0.0),
                       np.abs(np.asarray(u, dtype=float)).max(initial=0.0))
            raise ControlSolveError(
                f"at t = {t:.6g}, X = {_short(x)}: {self.name}'s {self.what} "
                f"function raised OverflowError ({error}) at values of "
                f"{size:.3g}" + (
                    "; the loop has diverged: an unstable design or a gain "
                    "too high, not a bad block" if size > _DIVERGED else
                    ": its arithmetic overflows there (math.exp of a large "
                    "argument, say); where such values are not physical, "
                    "the loop diverged to reach them")) from None
        if not self.check:
            return value
        try:
            if np.iscomplexobj(value):
                raise TypeError("complex")
            result = np.asarray(value, dtype=float)
            if result.ndim != 1:    # a column (n, 1) is one value per state
                result = result.reshape(-1)
        except (TypeError, ValueError):
            raise ct.ControlArgument(
                f"{self.name}: its {self.what} function returned "
                f"{_short(value)} at t = {t:.6g}, X = {_short(x)}; expected "
                f"real numbers, one per "
                f"{'state' if self.what == 'update' else 'output'}") from None
        if result.size != self.size and self.size is not None:
            raise ct.ControlDimension(
                f"{self.name}: its {self.what} function returned "
                f"{result.size} value{'' if result.size == 1 else 's'} "
                f"{_short(result)} at t = {t:.6g}, X = {_short(x)}, U = "
                f"{_short(u)}; expected {self.size}, one per "
                f"{'state' if self.what == 'update' else 'output'}")
        if all_finite(result):
            return result
        x, u = np.asarray(x, dtype=float), np.asarray(u, dtype=float)
        if not (all_finite(x) and all_finite(u)):
            return result       # the cause is upstream, and named there
        size = max(np.abs(x).max(initial=0.0), np.abs(u).max(initial=0.0))
        if size > _DIVERGED:
            raise ControlSolveError(
                f"at t = {t:.6g}, X = {_short(x)}: the loop has diverged "
                f"({self.name}'s {self.what} function overflowed at values "
                f"of {size:.3g}); an unstable design or a gain too high, not "
                f"a bad block")
        raise ControlSolveError(
            f"at t = {t:.6g}: {self.name}'s {self.what} function returned "
            f"non-finite values {_short(result)} at the finite state "
            f"{_short(x)} and input {_short(u)}; the cause is in {self.name}")


def _user_block(sys, check=True):
    """`sys` with its functions wrapped (see `_UserFunction`); with `check`
    False, only its params (the view the controller and the model split
    evaluate many times per step, and check themselves)."""
    if not isinstance(sys, ct.NonlinearIOSystem) \
            or isinstance(sys, ct.InterconnectedSystem) \
            or not (check or sys.params):
        return sys
    wrap = [None if fun is None else
            _UserFunction(fun, sys.name, what, sys.params, check, size)
            for fun, what, size in ((sys.updfcn, 'update', sys.nstates),
                                    (sys.outfcn, 'output', sys.noutputs))]
    if sys.nstates == 0:
        wrap[0] = no_states
    wrapped = ct.nlsys(
        *wrap, states=sys.state_labels, inputs=sys.input_labels,
        outputs=sys.output_labels, name=sys.name, dt=sys.dt,
        params={f"{sys.name}.{key}": value for key, value in sys.params.items()})
    for key, value in vars(sys).items():    # what the user set (lqr_gain)
        vars(wrapped).setdefault(key, value)
    if isinstance(sys, ct.StateSpace):      # its matrices, for compiling
        wrapped.linear = sys
    return wrapped
