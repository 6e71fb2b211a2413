"""Fused mode: a wired loop turned into one system evaluated in one pass.

`ct.interconnect` evaluates every block's output several times per
right-hand side (it iterates until the signals settle, up to one pass per
block), so a static block with an expensive output, the model-following
controller's solve, runs three or four times per evaluation, twice with
provisional inputs.  `fuse` orders the blocks once, by their feedthrough
dependencies, and evaluates each output once, then each update once: the
same dynamics, in one pass.
"""

import copy
import warnings

import numpy as np
import scipy.sparse
import scipy.sparse.csgraph
import control as ct

from ._gather import gather as _gather
from ._signals import _Interconnected
from ._validation import system_name


__all__ = ['fuse', 'FusedSystem']


def _has_feedthrough(sys):
    """Whether the block's output may depend on its input."""
    if isinstance(sys, ct.StateSpace):
        return bool(np.any(sys.D))
    if isinstance(sys, ct.NonlinearIOSystem):
        return sys.nstates == 0 or sys.outfcn is not None
    return True


def _output_rows(sys, rows):
    """The rows of a block's connection map that its output reads."""
    reads = getattr(sys, 'output_reads', None)
    return rows if reads is None else rows[reads]


def _is_state_output(sys):
    """Whether the block's output is its state (no output function)."""
    return isinstance(sys, ct.NonlinearIOSystem) and sys.outfcn is None \
        and sys.nstates > 0 and sys.noutputs <= sys.nstates


def fuse(sys, name=None, compiled=None):
    """Turn an interconnected system into one system evaluated in one pass.

    Parameters
    ----------
    sys : InterconnectedSystem
        An interconnection, continuous-time or sampled (for example
        ``loop.diagram`` of `create_adaptive_loop`, whose ``loop.sys`` is it
        fused; or a fused system, fused again with another `compiled`)
        whose static and feedthrough blocks form no algebraic loop.  A
        sampled one's update is its next state, as python-control's.
    name : str, optional
        Name of the fused system; default ``sys.name + '_fused'``.
    compiled : bool, optional
        Evaluate the loop compiled whole (`neuroadapt_ctrl.compiled`, numba):
        None (default), where every block has a compiled form; True, raise
        where one has not; False, never.  The code is compiled at the first
        evaluation (seconds, once per kind of loop: it is cached on disk),
        and checked against the Python path there.

    Returns
    -------
    FusedSystem
        An `InterconnectedSystem` with the same blocks, connections, inputs,
        outputs, states (in the same order) and parameters as `sys`
        (``syslist`` and ``connection_table()`` work as on `sys`), and the
        same dynamics.

    Notes
    -----
    A block counts as having no feedthrough when it is a
    `NonlinearIOSystem` with states and no output function (its output is
    its state) or a `StateSpace` with ``D = 0``; every other block is
    evaluated after the blocks it reads.  Blocks that read each other (a
    plant with an output function and a static controller, say) are
    evaluated in turn until their outputs settle, as `interconnect` does,
    and raise if they do not (a true algebraic loop).  The block functions are called
    as `interconnect` calls them (their private ``_rhs`` and ``_out``, with
    parameters merged the same way).

    Examples
    --------
    >>> import numpy as np
    >>> import control as ct
    >>> import neuroadapt_ctrl as nac
    >>> from neuroadapt_ctrl.systems import van_der_pol
    >>> loop = van_der_pol.paper_example().loop
    >>> fused = nac.fuse(loop.diagram, compiled=False)
    >>> x = loop.initial_state([1.1, 0.9])
    >>> bool(np.allclose(fused.dynamics(0.0, x, []),
    ...                  loop.diagram.dynamics(0.0, x, []), atol=1e-12))
    True
    >>> type(loop.sys).__name__             # the loop's own system is fused
    'FusedSystem'
    """
    if not isinstance(sys, ct.InterconnectedSystem):
        hint = " (pass loop.sys, the loop's system)" if hasattr(
            sys, 'sys') else ""
        raise ct.ControlArgument(
            f"sys: expected an InterconnectedSystem{hint}, got "
            f"{type(sys).__name__} {getattr(sys, 'name', '')!r}")
    system_name(name)
    _check_compiled(compiled)
    # the same interconnection (blocks, maps, signals, params), evaluated by
    # the plan: a shallow copy whose class says how it is evaluated
    fused = copy.copy(sys)
    fused.__class__ = FusedSystem
    fused.name = name or f"{sys.name}_fused"
    fused.params = dict(sys.params)
    _evaluate_by_plan(fused, compiled)
    return fused


def _check_compiled(compiled):
    if compiled is not None and not isinstance(compiled, (bool, np.bool_)):
        raise ct.ControlArgument(
            f"compiled: expected None, True or False, got {compiled!r}")


def _evaluate_by_plan(sys, compiled):
    """Make `sys` (a `FusedSystem`) evaluate its blocks by a plan computed
    once from its blocks and connection maps."""
    blocks = sys.syslist
    nin = np.cumsum([0] + [b.ninputs for b in blocks])
    nout = np.cumsum([0] + [b.noutputs for b in blocks])
    nst = np.cumsum([0] + [b.nstates for b in blocks])
    connect, inmap = np.asarray(sys.connect_map), np.asarray(sys.input_map)
    feeds = [_has_feedthrough(b) for b in blocks]

    # Groups of feedthrough blocks that read each other (strongly connected
    # components), each after the groups it reads: a group of one block is
    # evaluated once, a larger one settled as interconnect settles signals
    # (a block's `output_reads`, where it has one, lists the inputs its
    # output depends on: a sampled law's output reads x and xa only)
    reads = np.array([[feeds[i] and feeds[j] and bool(np.any(
        _output_rows(blocks[j], connect[nin[j]:nin[j + 1]])[
            :, nout[i]:nout[i + 1]]))
        for i in range(len(blocks))] for j in range(len(blocks))])
    _, label = scipy.sparse.csgraph.connected_components(
        scipy.sparse.csr_array(reads), directed=True, connection='strong')
    members = {}
    for j in range(len(blocks)):
        if feeds[j]:
            members.setdefault(label[j], []).append(j)
    groups, placed = [], [not f for f in feeds]
    while len(groups) < len(members):
        for group in members.values():
            if not placed[group[0]] and all(
                    placed[i] or label[i] == label[group[0]]
                    for j in group for i in np.flatnonzero(reads[j])):
                groups.append(group)
                for j in group:
                    placed[j] = True

    # Per block: its state slice, output slice and input gatherers
    plan = []
    for j, block in enumerate(blocks):
        plan.append((block, slice(nst[j], nst[j + 1]),
                     slice(nout[j], nout[j + 1]),
                     _gather(connect[nin[j]:nin[j + 1]]),
                     _gather(inmap[nin[j]:nin[j + 1]]) if sys.ninputs else None))
    # blocks without feedthrough: state-output systems output (the first
    # noutputs entries of) their state, as NonlinearIOSystem._out does
    state_outputs = [(ys, slice(xs.start, xs.start + (ys.stop - ys.start)))
                     for block, xs, ys, _, _ in plan if _is_state_output(block)]
    sources = [entry for j, entry in enumerate(plan) if not feeds[j]
               and not _is_state_output(entry[0])]
    ordered = [([plan[j] for j in group],
                len(group) > 1 or bool(reads[group[0], group[0]]))
               for group in groups]
    stateful = [p for p in plan if p[0].nstates]
    output_map = _gather(sys.output_map)

    sys._plan = _Fused(state_outputs, sources, ordered, stateful,
                       output_map, int(nout[-1]), int(nst[-1]))
    sys._compiled_choice = compiled
    sys.updfcn = _Interconnected(sys, '_rhs')
    sys.outfcn = _Interconnected(sys, '_out')


class FusedSystem(ct.InterconnectedSystem):
    """An interconnection evaluated in one pass (made by `fuse`).

    The same blocks, connections, signals and parameters as the
    `InterconnectedSystem` it was made from (``syslist``,
    ``connection_table()``, ``params``, state and signal labels); only the
    evaluation differs: each block's output once per right-hand side, in
    an order computed once.  Parameters reach the blocks as
    `InterconnectedSystem` hands them out.

    Parameters
    ----------
    syslist, connections, inplist, outlist, **kwargs
        As for `InterconnectedSystem` (or build one with `fuse`).
    compiled : bool, optional
        As for `fuse`.

    Examples
    --------
    >>> import control as ct
    >>> import neuroadapt_ctrl as nac
    >>> from neuroadapt_ctrl.systems import van_der_pol
    >>> sys = van_der_pol.paper_example().loop.diagram
    >>> fused = nac.fuse(sys)
    >>> isinstance(fused, ct.InterconnectedSystem), fused.syslist == sys.syslist
    (True, True)
    """

    def __init__(self, syslist, *args, compiled=None, **kwargs):
        _check_compiled(compiled)
        super().__init__(syslist, *args, **kwargs)
        _evaluate_by_plan(self, compiled)

    def _fast(self, t, x, u):
        """The compiled path (`compiled.CompiledRates`) or None."""
        if self._compiled_choice is False:     # even if simulate built it
            return None
        fast = self.__dict__.get('_fast_rates')
        if fast is None:
            from .compiled import compiled_rates
            fast = compiled_rates(self, self._compiled_choice)
        if fast is None or isinstance(fast, Exception):
            return None
        if not fast.checked and not fast.check(t, x, u,
                                               self._compiled_choice):
            return None
        return fast

    def _rhs(self, t, x, u):
        return self._rates(t, x, u)[0]

    def _rates(self, t, x, u):
        """``(dx, y)``: `y` the blocks' outputs of this evaluation when the
        Python plan ran (`simulate` reads the outputs there), else None."""
        # contiguous: one compiled specialisation whoever calls
        x = np.ascontiguousarray(x, dtype=float)
        u = np.ascontiguousarray(u, dtype=float)
        fast = self._fast(t, x, u)
        if fast is not None:
            return fast.rates(t, x, u), None
        return self._plan.rates(t, x, u)

    def _out(self, t, x, u):
        x = np.ascontiguousarray(x, dtype=float)
        u = np.ascontiguousarray(u, dtype=float)
        fast = self.__dict__.get('_fast_rates')
        if self._compiled_choice is not False and fast is not None and \
                not isinstance(fast, Exception) and fast.checked:
            return fast.outputs(t, x, u)
        return self._plan.output(t, x, u)

    def _update_params(self, params):
        design = self.__dict__.get('design_K')
        given = (params or {}).get('nac_K')
        if design is not None and given is not None:
            try:
                differs = not np.allclose(np.asarray(given, dtype=float),
                                          design, rtol=1e-9, atol=0)
            except (TypeError, ValueError):
                differs = False     # the controller names a bad value
            if differs:
                warnings.warn(
                    f"params: nac_K = {given!r} is not the gain K = "
                    f"{design:.6g} of the design (loop.design): its slack "
                    f"poles, following integral, Ka and step were made for "
                    f"that K, and with this one the loop is another, "
                    f"undesigned one; nac.augment(..., K=...) designs for a "
                    f"gain", UserWarning, stacklevel=3)
        super()._update_params(params)
        fast = self.__dict__.get('_fast_rates')
        if fast is not None and not isinstance(fast, Exception):
            fast.repack()

    def __getstate__(self):
        state = self.__dict__.copy()   # compiled code is rebuilt, not pickled
        for key in ('_fast_rates', '_compiled', '_noticed'):
            state.pop(key, None)
        return state

    def __copy__(self):
        # a copy (a sweep's case) shares the compiled code, which depends on
        # the blocks only; what is packed from params is its own
        copied = object.__new__(type(self))
        vars(copied).update({key: value for key, value in vars(self).items()
                             if key not in ('_fast_rates', '_noticed')})
        return copied


class _Fused:
    """The fused system's update and output functions.

    Each evaluation fills a buffer of its own with the blocks' outputs, so
    that threads (a sweep's, or a user's) sharing a loop never read each
    other's signals.
    """

    def __init__(self, state_outputs, sources, ordered, stateful,
                 output_map, size, nstates):
        self.state_outputs, self.sources = state_outputs, sources
        self.ordered, self.stateful = ordered, stateful
        self.output_map, self.size, self.nstates = output_map, size, nstates

    @staticmethod
    def inputs_of(entry, u, y):
        _, _, _, from_outputs, from_inputs = entry
        values = from_outputs(y)
        return values if from_inputs is None else values + from_inputs(u)

    def evaluate(self, t, x, u):
        """The blocks' outputs at (t, x, u), in a new buffer."""
        y = np.zeros(self.size)
        for ys, xs in self.state_outputs:
            y[ys] = x[xs]
        for block, xs, ys, _, _ in self.sources:
            y[ys] = block._out(t, x[xs], np.zeros(block.ninputs))
        for group, loops in self.ordered:
            if loops:
                self.settle(group, t, x, u, y)
                continue
            block, xs, ys, from_outputs, from_inputs = group[0]   # inlined
            values = from_outputs(y)
            y[ys] = block._out(t, x[xs], values if from_inputs is None
                               else values + from_inputs(u))
        return y

    def settle(self, group, t, x, u, y):
        """Evaluate a group of blocks that read each other until their
        outputs settle, as `interconnect` does (at most one pass a block,
        and one more)."""
        outputs = [entry[2] for entry in group]
        previous = None
        for _ in range(len(group) + 1):
            for entry in group:
                block, xs, ys = entry[:3]
                y[ys] = block._out(t, x[xs], self.inputs_of(entry, u, y))
            current = np.concatenate([y[ys] for ys in outputs])
            if previous is not None and np.array_equal(current, previous,
                                                       equal_nan=True):
                return
            previous = current
        raise RuntimeError(
            f"blocks {[entry[0].name for entry in group]}: algebraic loop, "
            f"their outputs did not settle at t = {t:.6g}")

    def rates(self, t, x, u):
        """``(dx, y)``: the state derivative and the blocks' outputs."""
        y = self.evaluate(t, x, u)
        dx = np.empty(self.nstates)
        for entry in self.stateful:
            block, xs = entry[:2]
            dx[xs] = block._rhs(t, x[xs], self.inputs_of(entry, u, y))
        return dx, y

    def update(self, t, x, u):
        return self.rates(t, x, u)[0]

    def output(self, t, x, u):
        return self.output_map(self.evaluate(t, x, u)).copy()
