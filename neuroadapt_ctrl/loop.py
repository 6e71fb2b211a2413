"""The closed-loop builder: plant, nominal loop and adaptive blocks, wired.

Mirrors `ct.create_statefbk_iosystem`: it creates the blocks, names the
signals and returns them with the closed loop built by `ct.interconnect`.
"""

import re
import warnings
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
import control as ct

from ._memo import once_per_params
from ._signals import interconnect, labels, no_states
from ._user_blocks import _UserFunction, _user_block
from ._validation import (_short, as_finite_array,
                          block_params, check_state_output, choice,
                          continuous_system, flag,
                          instance_of, model_with_states, positive_float,
                          positive_int,
                          system_name)
from .actuator import create_actuator, hedged_model
from .adaptive_law import create_adaptive_law
from .allocation import parse_allocation
from .approximate import FAILURE_POLICIES, create_approximate_system
from .case import Case
from .controller import DIAGNOSTIC_OUTPUTS, create_model_following_controller
from .fused import fuse
from .model import ModelSplit, _Constant, split_model
from .networks import ChannelNetworks
from .sampled import (WEIGHT_STEPS, check_correction, check_learning_rate,
                      check_period, exact_hold, sampled_approximate,
                      sampled_block, sampled_law)
from .slack import check_slack_poles

__all__ = ['AdaptiveLoop', 'create_adaptive_loop']


@dataclass(frozen=True)
class AdaptiveLoop:
    """The closed loop and its blocks (see `create_adaptive_loop`).

    Parameters
    ----------
    sys : InterconnectedSystem
        The closed loop: `diagram` fused (`fuse`), the same blocks,
        connections, signals, states and params evaluated in one pass, each
        block's output once per right-hand side (2 to 3 times faster
        through ``ct.input_output_response``); a sampled loop's is
        `diagram` itself.
    plant, nominal_model, nominal_controller, controller, approximate, \
adaptive_law : NonlinearIOSystem
        The blocks, as wired.
    reference : NonlinearIOSystem or None
        The reference block, if any.
    actuator : NonlinearIOSystem or None
        The actuator block, with ``input_limits``.
    dt : float or None
        The sample period of a sampled loop; None for a continuous one.
    split : ModelSplit
    networks : ChannelNetworks
    keep_residual : bool
        Whether the known non-affine remainder stays in the model.
    _blocks : tuple
        The blocks in the order of ``sys``'s states (internal).
    diagram : InterconnectedSystem
        The closed loop as ``ct.interconnect`` wired it, evaluated by
        python-control (settling passes and all): the reference `sys` is
        tested against.
    design : Design or None
        The choices `augment` made and why (None for a loop built by
        `create_adaptive_loop` directly).

    Examples
    --------
    >>> from neuroadapt_ctrl.systems import van_der_pol
    >>> loop = van_der_pol.paper_example().loop
    >>> loop.controller.name, loop.networks.nweights
    ('controller', 54)
    >>> loop.initial_state([1.0, 1.0]).shape
    (60,)
    """

    sys: ct.InterconnectedSystem
    plant: ct.NonlinearIOSystem
    nominal_model: ct.NonlinearIOSystem
    nominal_controller: ct.InputOutputSystem
    controller: ct.NonlinearIOSystem
    approximate: ct.NonlinearIOSystem
    adaptive_law: ct.NonlinearIOSystem
    split: ModelSplit
    networks: ChannelNetworks
    reference: Optional[ct.InputOutputSystem] = None
    keep_residual: bool = False
    _blocks: tuple = field(default=(), repr=False)
    actuator: Optional[ct.NonlinearIOSystem] = None
    dt: Optional[float] = None
    _nominal_wiring: tuple = field(default=(), repr=False)
    diagram: Optional[ct.InterconnectedSystem] = field(default=None,
                                                       repr=False)
    design: Optional[object] = field(default=None, repr=False)

    def nominal_case(self, x0, name='nominal', **others):
        """The nominal controller alone on the plant: the baseline the
        adaptive loop is measured against.

        The same plant, nominal controller, reference and sensor blocks as
        the loop (with their params), the controller reading the plant
        where it read the nominal model and driving the plant through the
        loop's actuator limits (`input_limits`, no hedge) or directly, no
        augmentation; the outputs ``x[i]``, ``u[j]`` (as applied), the
        reference's and the controller's other outputs, and the loop's own
        inputs (a desired trajectory) as inputs.

        Parameters
        ----------
        x0 : array_like
            Plant state.
        name : str
            Name of the system.
        **others : array_like
            States of the nominal controller or reference block, by system
            name (or as ``nominal_controller=`` and ``reference=``, whatever
            their names: python-control names a controller ``sys[4]``);
            default zero.

        Returns
        -------
        Case
            ``sys`` and ``X0``, for ``case.simulate(T)``,
            ``nac.simulate(case.sys, T, U, case.X0)`` or a sweep.

        Examples
        --------
        >>> import numpy as np
        >>> from neuroadapt_ctrl.systems import van_der_pol
        >>> ex = van_der_pol.paper_example(tfinal=1.0)
        >>> case = ex.loop.nominal_case([1.0, 1.0])
        >>> resp = case.simulate(ex.timepts)
        >>> ideal = ex.nominal.simulate(ex.timepts)    # the example's own
        >>> bool(np.allclose(resp.states, ideal.states, atol=1e-6))
        True
        """
        system_name(name)
        blocks, connections, inplist, inputs, outlist, outputs = \
            self._nominal_wiring
        sys = interconnect(list(blocks),
                           connections=[list(c) for c in connections],
                           inplist=list(inplist), inputs=list(inputs),
                           outlist=list(outlist), outputs=list(outputs),
                           name=name)
        x0 = as_finite_array(x0, 'x0', (self.split.nstates,))
        given = {self.plant.name: x0}
        if 'delay' not in others:
            given.update(_in_flight(blocks, self.split, x0, self.sys.params))
        return Case(sys, _stacked_states(blocks, given, self._by_name(others),
                                         'nominal_case'))

    def model_case(self, x0, name='model', **others):
        """The nominal controller on the nominal model: the run the plant
        is to follow.

        The loop's nominal model, nominal controller and reference, wired
        as in the loop but with no actuator limits and no hedge: with
        `input_limits` the loop's ``xn`` is the hedged model, and this is
        the nominal loop's own run to compare the plant with.  Outputs
        ``xn[i]``, ``un[j]`` and the reference's; inputs the loop's own
        (a desired trajectory).

        Parameters
        ----------
        x0 : array_like
            Nominal model state.
        name : str
            Name of the system.
        **others : array_like
            States of the nominal controller or reference block, by system
            name (or as ``nominal_controller=`` and ``reference=``, whatever
            their names: python-control names a controller ``sys[4]``);
            default zero.

        Returns
        -------
        Case
            ``sys`` and ``X0``, for ``nac.simulate(case.sys, T, U,
            case.X0)``.

        Examples
        --------
        >>> import numpy as np
        >>> import neuroadapt_ctrl as nac
        >>> from neuroadapt_ctrl.systems import van_der_pol
        >>> ex = van_der_pol.paper_example(tfinal=1.0)
        >>> case = ex.loop.model_case([1.0, 1.0])
        >>> model = nac.simulate(case.sys, ex.timepts, 0, case.X0)
        >>> resp = nac.simulate(ex.adaptive.sys, ex.timepts, 0, ex.adaptive.X0)
        >>> # no limits: the loop's xn is that run
        >>> bool(abs(nac.signals(model, 'xn') - nac.signals(resp, 'xn')).max()
        ...      < 1e-9)
        True
        """
        system_name(name)
        sys = nominal_loop(self.nominal_model, self.nominal_controller,
                           self.reference, name, self.split.ninputs)
        given = {self.nominal_model.name: as_finite_array(
            x0, 'x0', (self.split.nstates,))}
        blocks = [self.nominal_model, self.nominal_controller] + (
            [self.reference] if self.reference is not None else [])
        return Case(sys, _stacked_states(blocks, given, self._by_name(others), 'model_case'))

    def _by_name(self, others):
        """`others` with ``nominal_controller`` and ``reference`` keyed by
        those blocks' names."""
        others = dict(others)
        for role in ('nominal_controller', 'reference'):
            block = getattr(self, role)
            if role in others and block is not None and block.name != role:
                if block.name in others:
                    raise TypeError(
                        f"got the {role}'s state twice (as {role} and as "
                        f"{block.name!r})")
                others[block.name] = others.pop(role)
        return others

    def initial_state(self, x0, xd0=None, xa0=None, W0=None, **others):
        """Initial state of the closed loop, block by block.

        Parameters
        ----------
        x0 : array_like
            Plant state.
        xd0, xa0 : array_like, optional
            Nominal model and approximate system states; default `x0`
            (the paper's ``Xa(0) = X(0)``).
        W0 : array_like, optional
            Flat weights; default zero.
        **others : array_like
            States of the nominal controller or reference block, by system
            name (or as ``nominal_controller=`` and ``reference=``, whatever
            their names: python-control names a controller ``sys[4]``);
            default zero.

        Returns
        -------
        ndarray
            In the order of ``sys.state_labels``.

        Raises
        ------
        ControlArgument
            If ``G = [g0 C]`` is singular or badly conditioned at `x0`.
        """
        n = self.split.nstates
        x0 = as_finite_array(x0, 'x0', (n,))
        region = getattr(self.design, 'region', None)
        if region is not None and np.any(region.beyond(x0) > 0):
            # the split, the gains and the networks' scales were taken in
            # the region: from far outside it the plant had ended 25 times
            # further off the model, the reports clean
            far = np.flatnonzero(region.beyond(x0) > 0)
            warnings.warn(
                f"x0: {', '.join(f'x[{i}] = {x0[i]:.4g}' for i in far)} lies "
                f"far outside the operating region the loop was designed in ("
                + ", ".join(f"x[{i}]: {region.x_centre[i]:.4g} +- "
                            f"{region.x_scale[i]:.3g}" for i in far)
                + "): its split, gains and networks' scales were taken "
                "there", UserWarning, stacklevel=2)
        self.split.check(0.0, x0, self.sys.params)
        given = {
            self.plant.name: x0,
            self.nominal_model.name: x0 if xd0 is None else
            as_finite_array(xd0, 'xd0', (n,)),
            self.approximate.name: x0 if xa0 is None else
            as_finite_array(xa0, 'xa0', (n,)),
            self.adaptive_law.name: _law_state(
                self.adaptive_law, np.zeros(self.networks.nweights)
                if W0 is None else as_finite_array(
                    W0, 'W0', (self.networks.nweights,)),
                x0, x0 if xa0 is None else xa0),
        }
        if 'delay' not in others:
            given.update(_in_flight(self._blocks, self.split, x0,
                                    self.sys.params))
        return _stacked_states(self._blocks, given, self._by_name(others), 'initial_state')

    def state_scale(self, x_scale, rest):
        """A size per state of ``sys``, in its order: `x_scale` (one per
        model state) for the plant's, the nominal model's and the
        approximate system's states, `rest` (a number, or one per state of
        ``sys``, its entries taken) for the others (the weights, the
        controller's and the integrals' states).  A difference step in
        these sizes suits a plant whose states differ by many decades (a
        pressure in pascals beside a position in metres)."""
        x_scale = as_finite_array(x_scale, 'x_scale', (self.split.nstates,))
        rest = np.broadcast_to(np.asarray(rest, dtype=float),
                               (self.sys.nstates,))
        mirrored = {self.plant.name, self.nominal_model.name,
                    self.approximate.name}
        parts, start = [], 0
        for block in self._blocks:
            stop = start + block.nstates
            parts.append(x_scale if block.name in mirrored else
                         rest[start:stop])
            start = stop
        return np.concatenate(parts)

    def with_weights(self, state, W=None):
        """A copy of a loop state with the weights replaced (reset).

        python-control has no events; to reset or set the weights mid-run,
        simulate to the switching time, take the last state, replace its
        weights and go on from there.

        Parameters
        ----------
        state : array_like
            A state of ``sys`` (for example ``resp.states[:, -1]``).
        W : array_like, optional
            The flat weights; default zero (a reset).

        Returns
        -------
        ndarray

        Examples
        --------
        >>> import numpy as np
        >>> from neuroadapt_ctrl.systems import van_der_pol
        >>> loop = van_der_pol.paper_example().loop
        >>> state = loop.with_weights(loop.initial_state([1.0, 1.0]),
        ...                           np.ones(54))
        >>> float(state.sum())      # x, xn, xa at [1, 1], 54 weights of 1
        60.0
        """
        state = as_finite_array(state, 'state', (self.sys.nstates,)).copy()
        nw = self.networks.nweights
        start = 0
        for sys in self._blocks:
            if sys.name == self.adaptive_law.name:
                break
            start += sys.nstates
        state[start:start + nw] = np.zeros(nw) if W is None else \
            as_finite_array(W, 'W', (nw,))
        return state


def _law_state(law, W0, x0, xa0):
    """The adaptive law's initial state: the weights, and for a sampled
    law that keeps the inputs of the last sample (`DampedWeightStep`) those
    inputs, ``x`` and ``xa`` at their initial values, the others zero."""
    if law.nstates == W0.size:
        return W0
    n = x0.size
    last = np.zeros(law.ninputs)
    last[:n], last[n:2 * n] = x0, xa0
    return np.concatenate([W0, last])


def _in_flight(blocks, split, x0, params):
    """The controls in flight at the start, for a loop's computation delay
    (the block ``delay``, its states the controls then any slack
    controls): those that hold the model's reached channels at rest at
    `x0`, ``-g0^+ f0`` (the trim when the plant starts at rest on it), and
    zero slack; {} for a loop without the delay."""
    late = next((b for b in blocks if b.name == 'delay'), None)
    if late is None:
        return {}
    B = np.asarray(split.g0(0.0, x0, params), dtype=float)
    rest = np.linalg.lstsq(B, -np.asarray(split.f0(0.0, x0, params),
                                          dtype=float), rcond=None)[0]
    return {late.name: np.concatenate([rest, np.zeros(late.nstates
                                                      - rest.size)])}


def _stacked_states(blocks, given, others, caller):
    """The blocks' states in order: `given` by block name, `others` (the
    caller's keywords, by system name) for the rest, zero by default."""
    names = [block.name for block in blocks]
    for key in others:
        if key not in names or key in given:
            raise TypeError(
                f"{caller}() got an unexpected keyword {key!r}; "
                f"expected one of {[k for k in names if k not in given]}")
    parts = []
    for block in blocks:
        value = given.get(block.name, others.get(block.name))
        parts.append(np.zeros(block.nstates) if value is None else
                     as_finite_array(value, block.name, (block.nstates,)))
    return np.concatenate(parts)


class _Unprefixed:
    """``params`` with a block's ``'<name>.<param>'`` keys also as
    ``'<param>'``: what a function of that block's parameters reads."""

    def __init__(self, prefix):
        self.prefix = prefix

    def __call__(self, params):
        n = len(self.prefix)
        return {**params, **{key[n:]: value for key, value in params.items()
                             if isinstance(key, str)
                             and key.startswith(self.prefix)}}


def _check_slack_channels(split, networks):
    """The paper's form (``virtual_slack=False``) needs a network on every
    channel the slack matrix acts on: the approximate system carries
    ``C Us`` there, so the training error is ``d - dhat - C Us``, which a
    channel without a network cannot learn (it is absorbed into ``Us``
    and the loop settles off the model)."""
    if not isinstance(split.slack, _Constant):
        # a slack matrix of the state (a callable): the channels it acts
        # on may change with X, and the user's callable may read params
        # the loop gets only at simulation; not checked
        return
    C = split.slack.matrix
    for i, basis in enumerate(networks.bases):
        if basis is None and np.any(C[i] != 0):
            raise ct.ControlArgument(
                f"networks: channel {i} has no network (bases[{i}] is "
                f"None), yet the slack matrix acts on it (C[{i}] = "
                f"{_short(C[i])}): in the paper's form (virtual_slack="
                f"False) the approximate system carries C Us in that "
                f"channel, so the channel must learn, and this form needs a "
                f"network on every channel the slack acts on")


def _reads_flat(fun):
    """Whether `fun`, a function of a user block (or of its split), may
    read an unprefixed params key: False only where it cannot (it reads
    its own ``'<block>.<param>'`` keys, or is a library function that
    reads none)."""
    from ._memo import _Memo
    from .actuator import _Hedged
    from .compilable import ArrayFunction
    from .model import _Constant, _ControlMap, _Drift, _KnownModel, _Reading
    from .nominal import _StateFeedback
    from .reference import _Reference, _Sinusoid
    from .sampled import EulerStep, HeldRK4
    while True:
        if isinstance(fun, _UserFunction) and fun.local is not None:
            return False
        if isinstance(fun, (_UserFunction, HeldRK4, EulerStep, _Memo)):
            fun = fun.fun
        elif isinstance(fun, _Hedged):
            fun = fun.updfcn
        else:
            break
    if fun is None or fun is no_states or isinstance(
            getattr(fun, '__self__', None), ct.StateSpace):
        return False
    if isinstance(fun, ArrayFunction):
        return bool(fun.names)
    # split_model's functions read the nominal model's params (counted
    # with that block); _Reading, a block's own
    return not isinstance(fun, (_StateFeedback, _Reference, _Sinusoid,
                                _Reading, _Drift, _KnownModel, _ControlMap,
                                _Constant))


def _flat_readers(user_blocks, split, actuator):
    """What in a loop may read an unprefixed params key (see
    `check_flat_params`): the user blocks that declare no params, a split
    of the user's own functions, a limits function."""
    readers = [sys.name for sys in user_blocks if sys is not None and (
        not isinstance(sys, ct.NonlinearIOSystem)
        or isinstance(sys, ct.InterconnectedSystem)
        or _reads_flat(sys.updfcn) or _reads_flat(sys.outfcn))]
    if any(_reads_flat(fun) for fun in (split.f0, split.g0, split.slack,
                                         split.f)):
        readers.append('split')
    limits = getattr(getattr(actuator, 'outfcn', None), 'limits', None)
    if callable(limits):
        readers.append('input_limits')
    return readers


def controls_of(nominal_model, nominal_controller, m=None):
    """The nominal controller's outputs that feed the model's (first `m`)
    inputs, in order: by name, or all of them when there are exactly as
    many."""
    nu = list(nominal_model.input_labels)[:m]
    cu = nominal_controller.output_labels
    if set(nu) <= set(cu):
        # by name; any other outputs (diagnostics) become loop outputs
        return list(nu)
    if len(cu) == len(nu):
        return list(cu)
    raise ct.ControlDimension(
        f"nominal_controller: expected outputs named {list(nu)} (the "
        f"nominal model's inputs) or exactly {len(nu)} outputs, got {cu}")


_NUMBERED = re.compile(r"(.*)\[(\d+)\]$")


def _check_numbering(nominal_model, unfed, extra):
    """A nominal controller's input numbered as the nominal model's outputs
    (``xn[k]``) but not one of them, or an extra output numbered as the
    model's inputs (``un[k]``): python-control would make the one an input
    of the loop and the other an output, with no word.  `unfed` are the
    controller's inputs no block feeds, `extra` its outputs that feed no
    input of the model."""
    for kind, given, model, side, count in (
            ('input', unfed, nominal_model.output_labels, 'outputs',
             f"{nominal_model.nstates} state"
             f"{'s' if nominal_model.nstates != 1 else ''}"),
            ('output', extra, nominal_model.input_labels, 'inputs',
             f"{nominal_model.ninputs} input"
             f"{'s' if nominal_model.ninputs != 1 else ''}")):
        bases = {match.group(1) for match in map(_NUMBERED.match, model)
                 if match}
        for label in given:
            match = _NUMBERED.match(label)
            if match and match.group(1) in bases:
                fate = "no block feeds it, so it would be an input" \
                    if kind == 'input' else \
                    "it feeds no input of the model, so it would be an output"
                raise ct.ControlDimension(
                    f"nominal_controller: {kind} {label!r} is numbered as "
                    f"the nominal model's {side} {list(model)}, beyond "
                    f"them (the model has {count}): {fate} of the loop")


def _check_reads(nominal_model, nominal_controller, reference):
    """Warn where the nominal controller reads none of the model's outputs
    (its inputs would become the loop's, the nominal loop open), or reads
    none of the reference's."""
    reads = set(nominal_controller.input_labels)
    if nominal_controller.ninputs and not reads & set(
            nominal_model.output_labels):
        warnings.warn(
            f"nominal_controller: none of its inputs "
            f"{list(nominal_controller.input_labels)} is an output of the "
            f"nominal model {list(nominal_model.output_labels)}: they become "
            f"the loop's inputs and the nominal loop runs open; name the "
            f"inputs it reads the model by after the model's outputs",
            UserWarning, stacklevel=3)
    if reference is not None and reference.noutputs and not reads & set(
            reference.output_labels):
        warnings.warn(
            f"reference: none of its outputs "
            f"{list(reference.output_labels)} is an input of the nominal "
            f"controller {list(nominal_controller.input_labels)}: nothing "
            f"reads it", UserWarning, stacklevel=3)


def nominal_loop(nominal_model, nominal_controller, reference=None,
                 name='nominal_loop', m=None):
    """The nominal controller on the nominal model, wired by name as in
    `create_adaptive_loop`: outputs ``xn[i]`` and ``un[j]`` (and the
    reference's), the controller's other inputs as inputs.  The controller
    drives the model's first `m` inputs (default all; a hedged model's
    ``hedge[i]`` after them are left at zero)."""
    nx = nominal_model.output_labels
    nu = list(nominal_model.input_labels)[:m]
    cu = controls_of(nominal_model, nominal_controller, m)
    M, NC = nominal_model.name, nominal_controller.name
    read = {label: f"{M}.{label}" for label in nx}
    blocks = [nominal_model, nominal_controller]
    outlist = [f"{M}.{label}" for label in nx] + \
        [f"{NC}.{label}" for label in cu]
    outputs = labels('xn', len(nx)) + labels('un', len(nu))
    inplist, inputs = [], []
    if reference is not None:
        blocks.append(reference)
        read.update({label: f"{reference.name}.{label}"
                     for label in reference.output_labels})
        outlist += [read[label] for label in reference.output_labels]
        outputs += list(reference.output_labels)
        inplist += [f"{reference.name}.{label}"
                    for label in reference.input_labels]
        inputs += list(reference.input_labels)
    connections = [[f"{M}.{nu[j]}", f"{NC}.{cu[j]}"] for j in range(len(nu))]
    for label in nominal_controller.input_labels:
        if label in read:
            connections.append([f"{NC}.{label}", read[label]])
        else:
            inplist.append(f"{NC}.{label}")
            inputs.append(label)
    unfed = [f"{M}.{label}" for label in nominal_model.input_labels[len(nu):]]
    return ct.interconnect(blocks, connections=connections, inplist=inplist,
                           inputs=inputs, outlist=outlist, outputs=outputs,
                           ignore_inputs=unfed, name=name)


def controller_linearisation(nominal_model, nominal_controller, x=None,
                             params=None):
    """The nominal controller linearised at its zero state, the model's
    state `x` (default 0) on the inputs it reads the model by, its other
    inputs 0: ``(lin, controls, state_inputs, error)``, ``controls`` the
    rows of its outputs that drive the model, ``state_inputs`` the position
    among its inputs of each model state (None where it reads none);
    ``lin`` None (and `error` the reason) where it has no linearisation."""
    n = nominal_model.nstates
    inputs = list(nominal_controller.input_labels)
    outputs = list(nominal_controller.output_labels)
    controls = [outputs.index(c) for c in
                controls_of(nominal_model, nominal_controller)]
    state_inputs = [inputs.index(label) if label in inputs else None
                    for label in nominal_model.output_labels]
    u = np.zeros(len(inputs))
    x = np.zeros(n) if x is None else np.asarray(x, dtype=float)
    for i, k in enumerate(state_inputs):
        if k is not None:
            u[k] = x[i]
    try:
        lin = nominal_controller.linearize(
            np.zeros(nominal_controller.nstates), u, params=params or {})
    except Exception as error:   # noqa: BLE001 - the caller reports it
        return None, controls, state_inputs, error
    return lin, controls, state_inputs, None


def nominal_law_gain(nominal_model, nominal_controller, x=None):
    """``D``: the derivative of the nominal controller's controls in the
    nominal model's state (its inputs wired to the model's outputs by
    name), linearised at its zero state, the model's state `x` (default
    0) and its other inputs 0.  ``-K`` for python-control's state
    feedback, wherever it is taken.  The safe control is ``Un + D (X -
    Xn)``: the nominal controller's law at the plant's state."""
    n, m = nominal_model.nstates, nominal_model.ninputs
    lin, controls, state_inputs, error = controller_linearisation(
        nominal_model, nominal_controller, x)
    if lin is None:
        x = np.zeros(n) if x is None else np.asarray(x, dtype=float)
        warnings.warn(
            f"safe_gain: the nominal controller could not be linearised at "
            f"X = {np.array2string(x, precision=4)} ({error}); the safe "
            f"control is the nominal control Un alone, with no feedback of "
            f"the plant's state", UserWarning, stacklevel=3)
        return np.zeros((m, n))
    D = np.asarray(lin.D, dtype=float)[controls]
    gain = np.zeros((m, n))
    for i, k in enumerate(state_inputs):
        if k is not None:
            gain[:, i] = D[:, k]
    if not np.all(np.isfinite(gain)):
        raise ct.ControlArgument(
            "nominal_controller: its linearisation is not finite")
    return gain


def command_inputs(nominal_model, nominal_controller):
    """``{i: label}``: the nominal controller's input that commands the
    model's state ``x[i]``, where it has one (its controls' derivative in
    it the opposite of theirs in ``x[i]``, nonzero: ``xd[i]`` of
    python-control's state feedback)."""
    lin, controls, state_inputs, _ = controller_linearisation(
        nominal_model, nominal_controller)
    if lin is None:
        return {}
    D = np.asarray(lin.D, dtype=float)[controls]
    labels_ = list(nominal_controller.input_labels)
    taken = {k for k in state_inputs if k is not None}
    found = {}
    for i, k in enumerate(state_inputs):
        if k is None or not np.any(D[:, k]):
            continue
        scale = np.abs(D[:, k]).max()
        matches = [j for j in range(len(labels_)) if j not in taken
                   and np.abs(D[:, j] + D[:, k]).max() <= 1e-9 * scale]
        # equal gains match several: the one of the state's own index
        # (xd[i] for x[i]) first
        own = [j for j in matches if labels_[j].endswith(f"[{i}]")]
        if matches:
            j = (own or matches)[0]
            found[i] = labels_[j]
            taken.add(j)
    return found


def _plant_integrator(plant_integral, nominal_model, nominal_controller,
                      dt):
    """The block of `plant_integral` (None without one) and ``{i: the
    nominal controller's command input for x[i]}``."""
    if plant_integral is None:
        return None, {}
    n = nominal_model.nstates
    if not isinstance(plant_integral, dict) or not plant_integral:
        raise ct.ControlArgument(
            f"plant_integral: expected a dict {{state index: rate}}, got "
            f"{plant_integral!r}")
    commands = command_inputs(nominal_model, nominal_controller)
    held = []
    for i, rate in plant_integral.items():
        if isinstance(i, (bool, np.bool_)) or not isinstance(
                i, (int, np.integer)) or not 0 <= i < n:
            raise ct.ControlArgument(
                f"plant_integral: expected state indices in [0, {n}), got "
                f"{i!r}")
        positive_float(rate, f"plant_integral[{i}]")
        if i not in commands:
            raise ct.ControlArgument(
                f"plant_integral: the nominal controller has no command "
                f"input for x[{i}] (an input whose effect on its controls "
                f"is the opposite of x[{i}]'s, as xd[{i}] of "
                f"ct.create_statefbk_iosystem); its inputs are "
                f"{list(nominal_controller.input_labels)}")
        held.append(int(i))
    held.sort()
    k = len(held)
    rates = np.diag([float(plant_integral[i]) for i in held])
    block = ct.ss(np.zeros((k, k)), np.hstack([rates, -rates]), -np.eye(k),
                  np.hstack([np.zeros((k, k)), np.eye(k)]),
                  inputs=[f"x[{i}]" for i in held]
                  + [f"xd[{i}]" for i in held],
                  outputs=[f"xc[{i}]" for i in held],
                  states=[f"z[{i}]" for i in held], name='plant_integral')
    if dt is not None:
        block = exact_hold(block, dt)
    return block, {i: commands[i] for i in held}


def _following_integrator(following_integral, n, m, dt):
    """The block of `following_integral` (None without one): states
    ``zf[i]' = x_i - xn_i``, outputs ``w[j] = -sum_i gain_ij zf[i]``."""
    if following_integral is None:
        return None
    if not isinstance(following_integral, dict) or not following_integral:
        raise ct.ControlArgument(
            f"following_integral: expected a dict {{state index: gain (one "
            f"per control)}}, got {following_integral!r}")
    held, gains = [], []
    for i, gain in sorted(following_integral.items(), key=lambda kv: kv[0]):
        if not isinstance(i, (int, np.integer)) or not 0 <= i < n:
            raise ct.ControlArgument(
                f"following_integral: expected state indices in [0, {n}), "
                f"got {i!r}")
        what = f"following_integral[{i}]"
        gain = as_finite_array(gain, what).ravel()
        if gain.size == 1:      # one gain for every control
            gain = np.full(m, gain[0])
        gains.append(as_finite_array(gain, what, (m,)))
        held.append(int(i))
    k = len(held)
    block = ct.ss(np.zeros((k, k)), np.hstack([np.eye(k), -np.eye(k)]),
                  -np.array(gains).T, np.zeros((m, 2 * k)),
                  inputs=[f"x[{i}]" for i in held]
                  + [f"xn[{i}]" for i in held],
                  outputs=[f"w[{j}]" for j in range(m)],
                  states=[f"zf[{i}]" for i in held],
                  name='following_integral')
    return block if dt is None else exact_hold(block, dt)


def _computation_delay(delay, m, ns, dt):
    """The block of one sample of computation delay (None for none)."""
    if isinstance(delay, (bool, np.bool_)) or not isinstance(
            delay, (int, np.integer)) or delay not in (0, 1):
        raise ct.ControlArgument(
            f"delay: expected 0 or 1 (samples of computation delay), got "
            f"{delay!r}")
    if not delay:
        return None
    if dt is None:
        raise ct.ControlArgument(
            "delay: a computation delay is of a sampled loop; give dt (the "
            "sample period) too")
    k = m + ns
    names = labels('u', m) + labels('us', ns)
    return ct.ss(np.zeros((k, k)), np.eye(k), np.eye(k), np.zeros((k, k)),
                 dt=dt, inputs=names, outputs=names,
                 states=[f"sent_{label}" for label in names], name='delay')


def outputs_of_blocks(blocks):
    """Every output label of the blocks."""
    return {label for block in blocks for label in block.output_labels}


def create_adaptive_loop(
        plant, nominal_model, nominal_controller, networks, split=None,
        slack=None, reference=None, K=1.0, gamma=10.0, sigma=1e-6,
        emod=0.0, dead_zone=0.0, bound=None, projection_tolerance=None,
        adaptation_input=False, input_limits=None, hedging=True, tol=1e-10,
        maxiter=100, solver='fixed-point', keep_residual=False,
        on_failure='fallback', compiled=None, sensor=None, allocation=None,
        dt=None, substeps=4, virtual_slack=False, Ka=1.0, safe_gain=None,
        plant_integral=None, following_integral=None,
        weight_step='damped', delay=0, name='adaptive_loop'):
    """Wire the model-following neuro-adaptive loop with `ct.interconnect`.

    Parameters
    ----------
    plant : NonlinearIOSystem
        The actual plant ``X' = f(X, U) + d(X)``, outputs its state.
    nominal_model : NonlinearIOSystem
        The nominal model ``Xd' = f*(Xd, Ud)``, outputs its state.
    nominal_controller : InputOutputSystem
        Any python-control system computing ``Ud``: its inputs are
        connected by name to the nominal model's outputs and the
        reference's outputs, and those that match neither become the
        loop's inputs (``ct.create_statefbk_iosystem(nominal_model, K)``
        plugs in as it comes: its ``xd[i]``, ``ud[j]``, the desired
        trajectory, are then given as ``U`` to ``ct.input_output_response``);
        its outputs named as the nominal model's inputs feed them (or, if
        it has exactly as many outputs as the model has inputs, in order),
        and its other outputs become outputs of the loop.
    networks : ChannelNetworks
        The networks, one per state channel.
    split : ModelSplit, optional
        The known model split; by default `split_model` of the nominal
        model with `slack`.
    slack : array_like or callable, optional
        Slack matrix ``C`` when `split` is not given.
    reference : InputOutputSystem, optional
        A block with no inputs whose outputs feed the nominal controller.
    K, tol, maxiter, solver, keep_residual
        See `create_model_following_controller`.
    gamma, sigma, emod, dead_zone, bound, projection_tolerance
        See `create_adaptive_law`: learning rates and the weight law.
    input_limits : (array_like, array_like) or callable, optional
        The plant's input limits, ``(lower, upper)`` per input (a number
        for all, ``inf`` for none), or ``input_limits(t, x, params) ->
        (lower, upper)`` of the plant state.  An actuator block clips the
        solved control ``u`` to them; the plant and the approximate system
        get the clipped ``ua`` (loop outputs ``ua[j]`` and ``u_excess[j] =
        u - ua``; see `saturation_report`).
    hedging : bool
        With `input_limits`, hedge the nominal model (pseudo-control
        hedging, see `create_actuator`): it is held back by what the clipped
        control would have done, so it asks no more than the plant can do
        and the networks never learn the saturation deficit.
    adaptation_input : bool
        Add a loop input ``adapt`` in [0, 1] that scales the weight rates:
        0 freezes the weights, 1 learns (``U`` of
        `ct.input_output_response`, after the nominal controller's unfed
        inputs).
    on_failure : {'fallback', 'raise', 'warn', 'ignore'}
        What a failed control solve does (see Notes, "A failed solve"):
        ``'fallback'`` (default) applies the safe control and holds the
        weights until the solve recovers, the run goes on, and
        `fallback_report` summarises the events; ``'warn'`` does the same
        and warns at each; ``'raise'`` stops the run with
        `ControlSolveError` (the time, the state, the cause); ``'ignore'``
        applies the last iterate and keeps learning.
    compiled : bool, optional
        Use the compiled kernels (numba) in the controller and the adaptive
        law, by the rule of `create_model_following_controller`: None, where
        they apply; True, raise where they do not; False, never.
    sensor : InputOutputSystem, optional
        A block between the plant and the adaptive blocks (measurement
        noise, quantisation, a filter): its inputs, in order, take the
        plant's outputs; its outputs, in order, are the ``X`` the
        controller, approximate system and adaptive law see (loop outputs
        ``xm[i]``).
    allocation : None, str, array_like or dict
        For an over-actuated plant (more controls than states): how the
        controller allocates, ``'min-norm'``, per-input weights, ``'lp'``
        or a dict (see `create_model_following_controller`).  ``'lp'``
        takes its bounds from `input_limits` when given (the actuator then
        clips nothing the allocation commanded).
    dt : float, optional
        Sample period (s) of a sampled-data loop; None (default): the
        continuous loop.  With `dt` every block is discrete-time with
        period `dt` and the loop is simulated on a grid of multiples of
        `dt`, by `nac.simulate` (compiled) or `ct.input_output_response`
        (see Notes).
    substeps : int
        With `dt`: RK4 steps per sample that integrate the plant, the
        nominal model and other continuous blocks with states.
    weight_step : {'damped', 'euler'}
        With `dt`: the weights' sample step.  ``'damped'`` (default) steps
        with the features of the previous sample and a training error that
        blends the one they produced, now, with the previous one: stable
        for ``gamma |Phi|^2 dt^2 < 4 - 2 Ka dt + (Ka dt)^2 / 2``;
        ``'euler'``, forward Euler on the previous sample alone, only for
        ``gamma |Phi|^2 dt < Ka`` (see `neuroadapt_ctrl.sampled`,
        `stable_learning_rate`), both with ``Ka dt < 2``.  A learning rate
        beyond the bound warns, and so does ``Ka dt`` of 2 or more.
    delay : {0, 1}
        With `dt`: samples of computation delay.  With 1 the controls (and
        slack controls) computed at a sample are applied from the next
        one, as on a controller that computes during the sample (a block
        ``delay``, states the controls in flight; at the start those that
        hold the model's reached channels at rest at ``x0``, ``-g0^+ f0``,
        the trim when the plant starts at rest, and zero slack, unless
        ``initial_state(..., delay=...)`` gives them); the plant, the
        approximate system and the adaptive law see them as applied, the
        loop's ``u`` outputs are the controls as computed.
    virtual_slack : bool
        Keep the slack term ``C Us`` out of the approximate system, so the
        networks learn the plant's uncertainty alone (see
        `create_approximate_system`); the paper's form (False) keeps it,
        and then needs a network on every channel the slack acts on (a
        constant slack matrix is checked: a channel it acts on without a
        network is refused).
    Ka : float
        The gain of ``X - Xa`` in the approximate system and the solve
        (positive; the paper's is 1, in the model's unit of time): the
        training error decays at this rate.
    safe_gain : array_like, shape (m, n), optional
        ``D`` of the safe control ``Un + D (X - Xn)`` (see Notes, "A failed
        solve"); default the nominal controller's derivative in the
        model's state, from its linearisation at ``X = 0`` (exact for
        python-control's state feedback, where it is ``-K``).
    plant_integral : dict, optional
        ``{i: rate}``: hold the plant's state ``x[i]`` at its command with
        an integrator of the plant's own error, ``z' = rate (x_i - xd_i)``,
        that moves the nominal controller's command to ``xd_i - z`` (a
        block ``plant_integral``, states ``z[i]``).  For a state the
        control reaches only through the plant's dynamics (a link angle
        behind a flexible joint, a pitch rate behind an actuator), where
        the nominal loop's own integrator holds the model, not the plant.
        ``rate`` in the model's unit of time, slower than the loop.  The
        nominal controller must have a command input for ``x[i]``
        (``xd[i]`` of ``ct.create_statefbk_iosystem``).
    following_integral : dict, optional
        ``{i: gain}``: hold the plant on the nominal model in ``x[i]`` at a
        steady state with an integrator of the following error,
        ``zf' = x_i - xn_i``, whose ``-gain zf`` (one gain per control) is
        added to the nominal control the solve inverts (a block
        ``following_integral``, states ``zf[i]``); the nominal model and its
        command are untouched.  For a state the control reaches only
        through the plant's dynamics, where a mismatch the networks cannot
        learn (a softer joint) leaves the plant off the model at rest.
        ``augment`` computes the gains from the loop's linearisation.
    name : str
        Name of the closed loop.

    Notes
    -----
    Sampled loops (`dt`, module `neuroadapt_ctrl.sampled`): the controller
    is solved once per sample and held (zero-order hold); the plant, the
    nominal model and any continuous user block with states are integrated
    over the sample with their inputs held (`substeps` RK4 steps; a
    `StateSpace` nominal controller, reference or sensor takes its exact
    hold, `ct.c2d`); the approximate system predicts the plant's sample,
    ``Xa+ = Phi(X) - (1 - Ka dt) (X - Xa)``, ``Phi`` its learned model
    integrated over the sample from the plant's ``X`` (`substeps` RK4
    steps), so that the networks learn what the plant did over the sample
    that the model did not, and not the hold; the adaptive law the damped weight
    step (`weight_step`), its learning rate checked against
    `stable_learning_rate`.  With ``delay=1`` the controls reach the plant
    a sample after they are computed.  The
    zero-order hold makes the loop first order in `dt`: the sampled
    Van der Pol example's state error against the continuous loop falls by
    2.13, 2.06 and 2.03 per halving of `dt` from 0.04 to 0.005 s (0.067 to
    0.0075).

    A failed solve: a real controller cannot stop, so by default the
    controller falls back to the safe control, the nominal controller's law
    at the plant's state: ``U = Un + D (X - Xn)``, ``D`` its derivative in
    the model's state (`safe_gain`), slack controls zero.  For
    python-control's state feedback, ``u = ud - K (x - xd) - Ki z``, that
    is exactly the control the nominal controller alone would apply to the
    plant (with the nominal loop's integrator state), so a failed solve is
    never worse than the design the user started from.  It is chosen over
    the nominal control ``Un`` alone, which is computed from the nominal
    model's state and would drive the plant open loop; over the last good
    control, which held while the state moves is no control; over the
    loop's own right-hand side with the networks off, which reads the
    approximate state the networks that broke the solve have driven; and
    over the known model inverted onto the nominal one (``G V = f*(Xd,
    Ud) - K (X - Xd) - f0(X)``), which on a panel of six plants followed
    worse than the nominal controller alone on four (the flexible joint's
    link angle 0.049 rad against 0.024).  The weights hold meanwhile (the
    adaptive law reads ``solver_status``), so whatever broke the solve
    does not grow.  ``solver_status`` is non-zero at every such sample,
    and the first failure of a run warns (`FallbackWarning`) with its
    cause.

    Parameters per block: `ct.interconnect` hands every block the union of
    all blocks' params, so a plant and a nominal model that both declare
    ``m`` would silently share one value.  Inside the loop the params a
    user block declares (plant, nominal model, nominal controller,
    reference, sensor) are keyed by its name, ``'plant.m'`` and
    ``'nominal_model.m'``; each block reads its own, and
    ``params={'plant.m': 5.0}`` at simulation changes the plant only.
    Blocks that declare no params see the flat dict, as python-control
    gives it; the adaptive blocks read their ``nac_*`` keys.

    Returns
    -------
    AdaptiveLoop
        ``.sys`` is the closed loop, with the nominal controller's unfed
        inputs (none for a controller fed by the model and a reference),
        outputs ``x[i]``,
        ``u[j]``, ``us[k]``, ``xn[i]``, ``un[j]``, ``xa[i]``, ``dhat[i]``,
        the solver diagnostics and the reference outputs, fused (`fuse`:
        each block evaluated once per right-hand side); ``.diagram`` is the
        same interconnection as python-control evaluates it; the blocks are
        attributes.  ``.initial_state(x0)`` builds the state vector.

    Examples
    --------
    A scalar plant ``x' = -x + u + 0.5`` whose model lacks the constant:

    >>> import numpy as np
    >>> import control as ct
    >>> import neuroadapt_ctrl as nac
    >>> def model(t, x, u, p):
    ...     return -x + u
    >>> plant = ct.nlsys(lambda t, x, u, p: model(t, x, u, p) + 0.5, None,
    ...                  states=['x[0]'], inputs=['u[0]'], outputs=['x[0]'],
    ...                  name='plant')
    >>> nominal = ct.nlsys(model, None, states=['xn[0]'], inputs=['un[0]'],
    ...                    outputs=['xn[0]'], name='nominal_model')
    >>> lqr = nac.create_lqr_controller(nominal, Q=1, R=1)
    >>> nets = nac.ChannelNetworks([nac.KroneckerBasis(x={0: 'trig'})])
    >>> loop = nac.create_adaptive_loop(plant, nominal, lqr, nets, gamma=20)
    >>> resp = ct.input_output_response(
    ...     loop.sys, np.linspace(0, 20, 201), 0, loop.initial_state([1.0]))
    >>> x = nac.signal(resp, 'x[0]')
    >>> bool(abs(x[-1]) < 1e-2)
    True

    The same loop sampled at 10 Hz, a discrete-time system:

    >>> sampled = nac.create_adaptive_loop(plant, nominal, lqr, nets,
    ...                                    gamma=20, dt=0.1)
    >>> resp = ct.input_output_response(
    ...     sampled.sys, 0.1 * np.arange(201), 0, sampled.initial_state([1.0]))
    >>> sampled.sys.dt, bool(abs(nac.signal(resp, 'x[0]')[-1]) < 1e-2)
    (0.1, True)
    """
    instance_of(networks, ChannelNetworks, 'networks')
    if networks.nweights == 0:
        raise ct.ControlArgument(
            "networks: no channel has a network (every basis is None), so "
            "there is nothing to learn")
    system_name(name)
    if dt is not None:
        dt = check_period(dt)
    substeps = positive_int(substeps, 'substeps')
    choice(weight_step, 'weight_step', WEIGHT_STEPS)
    for value, default, option in ((substeps, 4, 'substeps'),
                                   (weight_step, 'damped', 'weight_step')):
        if dt is None and value != default:
            raise ct.ControlArgument(
                f"{option}: it is of a sampled loop; give dt (the sample "
                f"period), or leave {option} out for a continuous-time loop")
    if dt is None:
        # a discrete block in the continuous loop: python-control's
        # "incompatible timebases" from deep inside ct.interconnect
        for sys, what in ((nominal_controller, 'nominal_controller'),
                          (reference, 'reference'), (sensor, 'sensor')):
            if isinstance(sys, ct.InputOutputSystem) and not sys.isctime():
                continuous_system(
                    sys, what, why="the loop is continuous-time (no dt "
                    "given), and python-control connects no blocks of "
                    "different timebases")
    else:
        # linear user blocks that only compute take their exact hold
        nominal_controller, reference, sensor = (
            exact_hold(sys, dt) for sys in (nominal_controller, reference,
                                            sensor))
    model_with_states(continuous_system(nominal_model, 'nominal_model'),
                      'nominal_model')
    # the plant against the model the design is built on, before the split
    # of that model reads anything of another size
    check_state_output(plant, 'plant', nominal_model.nstates,
                       nominal_model.ninputs)
    # f*, f0 and g0 come from the nominal model's params-only view
    nominal_view = _user_block(nominal_model, check=False)
    given = plant, nominal_model    # checked as given: no t = 0 in a probe
    given_controller = nominal_controller
    plant, nominal_model, nominal_controller, reference, sensor = map(
        _user_block, (plant, nominal_model, nominal_controller, reference,
                      sensor))
    given_split = split is not None
    if split is None:
        split = split_model(nominal_view, slack=slack)
    elif slack is not None:
        raise ct.ControlArgument(
            "slack: give the slack matrix in split, not both")
    instance_of(split, ModelSplit, 'split')
    if (split.nstates, split.ninputs) != (nominal_model.nstates,
                                          nominal_model.ninputs):
        raise ct.ControlDimension(
            f"split: a split of a model with {split.nstates} states and "
            f"{split.ninputs} inputs; nominal_model has "
            f"{nominal_model.nstates} and {nominal_model.ninputs}")
    if given_split and nominal_model.params:
        # the split is the nominal model's: it reads that block's params
        split = split.reading(once_per_params(
            _Unprefixed(f"{nominal_model.name}.")))
    n, m, ns = split.nstates, split.ninputs, split.nslack
    if ns and not given_split:      # a split of one's own was designed
        check_slack_poles(split)
    check_state_output(given[1], 'nominal_model', n, m)
    if not isinstance(nominal_controller, ct.InputOutputSystem):
        raise ct.ControlArgument(
            f"nominal_controller: expected an InputOutputSystem, got "
            f"{nominal_controller!r}")
    nu = nominal_model.input_labels
    cu = nominal_controller.output_labels
    control_outputs = controls_of(nominal_model, nominal_controller)
    extra_outputs = [label for label in cu if label not in control_outputs]
    if reference is not None and (
            not isinstance(reference, ct.InputOutputSystem)
            or reference.ninputs):
        raise ct.ControlArgument(
            f"reference: expected an InputOutputSystem with no inputs, got "
            f"{reference!r}")
    allocation = parse_allocation(allocation, n, m, input_limits)
    choice(on_failure, 'on_failure', FAILURE_POLICIES)
    fallback = on_failure in ('fallback', 'warn')
    if safe_gain is None and fallback:
        safe_gain = nominal_law_gain(given[1], given_controller)
    controller = create_model_following_controller(
        nominal_view, split, networks, K=K, tol=tol, maxiter=maxiter,
        solver=solver, keep_residual=keep_residual, compiled=compiled,
        allocation=allocation, fallback=fallback, Ka=Ka,
        safe_gain=safe_gain)
    solve = controller.outfcn.fun       # the _Solve behind its memo
    approximate = create_approximate_system(
        split, keep_residual=keep_residual, on_failure=on_failure,
        virtual_slack=virtual_slack, solver=solver, Ka=Ka)
    if ns and not virtual_slack:
        _check_slack_channels(split, networks)
    adaptation_input = flag(adaptation_input, 'adaptation_input')
    law = create_adaptive_law(
        networks, m, ns, gamma=gamma, sigma=sigma, emod=emod,
        dead_zone=dead_zone, bound=bound,
        projection_tolerance=projection_tolerance,
        enable_input=adaptation_input, freeze_input=fallback,
        compiled=compiled)

    actuator = None
    if input_limits is not None:
        hedging = flag(hedging, 'hedging')
        actuator = create_actuator(input_limits, m, n,
                                   split=split if hedging else None,
                                   keep_residual=keep_residual)
        if hedging:
            nominal_model = hedged_model(nominal_model)

    if sensor is not None and (
            not isinstance(sensor, ct.InputOutputSystem)
            or (sensor.ninputs, sensor.noutputs) != (n, n)):
        raise ct.ControlDimension(
            f"sensor: expected an InputOutputSystem with {n} inputs and {n} "
            f"outputs, got {sensor!r}")
    if dt is not None:
        plant, nominal_model, nominal_controller, reference, sensor, \
            actuator, controller = (
                sampled_block(sys, dt, substeps, what) for sys, what in (
                    (plant, 'plant'), (nominal_model, 'nominal_model'),
                    (nominal_controller, 'nominal_controller'),
                    (reference, 'reference'), (sensor, 'sensor'),
                    (actuator, 'actuator'), (controller, 'controller')))
        approximate = sampled_approximate(approximate, dt, substeps)
        if check_correction(Ka, dt) and (not ns or virtual_slack):
            # the bound is of an approximate system that carries the whole
            # learned term; with C Us in it, only the part the control
            # cancels couples (the paper's Van der Pol, with Euler at 200
            # Hz, learns at 20 times its bound)
            check_learning_rate(networks, m, ns, law.params['nac_gamma'], Ka,
                                dt, weight_step)
        law = sampled_law(law, dt, weight_step, networks, m, ns, Ka)
    integrator, commands = _plant_integrator(plant_integral, given[1],
                                             given_controller, dt)
    following = _following_integrator(following_integral, n, m, dt)
    delayed = _computation_delay(delay, m, ns, dt)
    blocks = [plant, nominal_model, nominal_controller, controller,
              approximate, law] + ([reference] if reference is not None else []) \
        + ([sensor] if sensor is not None else []) \
        + ([actuator] if actuator is not None else []) \
        + ([integrator] if integrator is not None else []) \
        + ([following] if following is not None else []) \
        + ([delayed] if delayed is not None else [])
    names = [sys.name for sys in blocks]
    # the controller sees every key, once per simulation: it names a dotted
    # one no block owns, and a flat one that reaches no block
    solve.parse.fun.blocks = blocks
    dotted = {}
    for sys in blocks:
        for param in block_params(sys):
            dotted.setdefault(param, []).append(f"{sys.name}.{param}")
    solve.parse.fun.dotted = dotted
    solve.parse.fun.readers = _flat_readers(
        (plant, nominal_model, nominal_controller, reference, sensor), split,
        actuator)
    if len(set(names)) != len(names):
        raise ct.ControlArgument(
            f"system names must be unique in the loop, got {names}; rename "
            f"the plant, nominal model or nominal controller (name=...)")
    P, N, NC, R = (plant.name, nominal_model.name, nominal_controller.name,
                   reference.name if reference is not None else None)
    C, A, L = controller.name, approximate.name, law.name
    px, pu = plant.output_labels, plant.input_labels
    nx = nominal_model.output_labels

    connections = []
    if sensor is None:
        measured = [f"{P}.{label}" for label in px]
    else:
        measured = [f"{sensor.name}.{label}" for label in sensor.output_labels]
        connections += [[f"{sensor.name}.{label}", f"{P}.{px[i]}"]
                        for i, label in enumerate(sensor.input_labels)]
    for i in range(n):
        xi, xai = f"x[{i}]", f"xa[{i}]"
        connections += [[f"{C}.{xi}", measured[i]],
                        [f"{A}.{xi}", measured[i]],
                        [f"{L}.{xi}", measured[i]],
                        [f"{C}.xn[{i}]", f"{N}.{nx[i]}"],
                        [f"{C}.{xai}", f"{A}.{xai}"],
                        [f"{L}.{xai}", f"{A}.{xai}"],
                        [f"{A}.dhat[{i}]", f"{C}.dhat[{i}]"]]
    # what leaves the controller: its controls now, or with a computation
    # delay those of the last sample
    sent = [f"{C}.u[{j}]" for j in range(m)] + \
        [f"{C}.us[{k}]" for k in range(ns)]
    if delayed is not None:
        connections += [[f"{delayed.name}.{label}", source] for label, source
                        in zip(delayed.input_labels, sent)]
        sent = [f"{delayed.name}.{label}" for label in delayed.output_labels]
    # the plant and the approximate system get the control as applied
    applied = sent[:m] if actuator is None else \
        [f"{actuator.name}.ua[{j}]" for j in range(m)]
    if actuator is not None:
        connections += [[f"{actuator.name}.u[{j}]", sent[j]]
                        for j in range(m)]
        connections += [[f"{actuator.name}.x[{i}]", measured[i]]
                        for i in range(n)]
        if hedging:
            connections += [[f"{N}.hedge[{i}]", f"{actuator.name}.hedge[{i}]"]
                            for i in range(n)]
    # the integral of the following error adds to the control the solve
    # inverts, not to the nominal model's
    extra = [] if following is None else \
        [[f"{following.name}.w[{j}]"] for j in range(m)]
    for j in range(m):
        uj = f"u[{j}]"
        connections += [[f"{P}.{pu[j]}", applied[j]],
                        [f"{A}.{uj}", applied[j]],
                        [f"{L}.{uj}", sent[j]],
                        [f"{N}.{nu[j]}", f"{NC}.{control_outputs[j]}"],
                        [f"{C}.un[{j}]", f"{NC}.{control_outputs[j]}"]
                        + (extra[j] if extra else [])]
    if following is not None:
        for label in following.input_labels:
            i = int(label[label.index('[') + 1:-1])
            connections.append([f"{following.name}.{label}",
                                measured[i] if label.startswith('x[')
                                else f"{N}.{nx[i]}"])
    for k in range(ns):
        connections += [[f"{A}.us[{k}]", sent[m + k]],
                        [f"{L}.us[{k}]", sent[m + k]]]
    if networks.nweights:       # by base name: every W[k] in one entry
        connections.append([f"{C}.W", f"{L}.W"])
    connections += [[f"{A}.{label}", f"{C}.{label}"] for label in
                    ('solver_status', 'solver_residual', 'solver_rate')]
    if fallback:
        connections.append([f"{L}.solver_status", f"{C}.solver_status"])
    sources = {label: N for label in nx}
    if reference is not None:
        sources.update({label: R for label in reference.output_labels})
    # a held state's command reaches the nominal controller through the
    # integrator of the plant's error; the loop input keeps its name
    entry = {}
    for i, label in commands.items():
        connections += [[f"{integrator.name}.x[{i}]", measured[i]],
                        [f"{NC}.{label}", f"{integrator.name}.xc[{i}]"]]
        entry[label] = f"{integrator.name}.xd[{i}]"
    # the nominal controller's inputs no block feeds (a desired state and
    # input, as ct.create_statefbk_iosystem's xd, ud) are the loop's inputs
    loop_inputs = []
    for label in nominal_controller.input_labels:
        if label in sources:
            connections.append([f"{NC}.{label}", f"{sources[label]}.{label}"])
        else:
            loop_inputs.append(label)
    entry.update({label: f"{NC}.{label}" for label in loop_inputs
                  if label not in entry})
    clash = [label for label in loop_inputs
             if label in px or label in outputs_of_blocks(
                 [controller, approximate, law])]
    if clash:
        raise ct.ControlArgument(
            f"nominal_controller: input {clash[0]!r} is a signal of the "
            f"loop, not of the nominal model {list(nx)}; the nominal "
            f"controller reads the nominal model (build it on "
            f"nominal_model, as ct.create_statefbk_iosystem(nominal_model, "
            f"K)), and its other inputs become the loop's")
    _check_numbering(given[1], loop_inputs, extra_outputs)
    _check_reads(nominal_model, nominal_controller, reference)

    outlist = [f"{P}.{label}" for label in px] \
        + [f"{C}.u[{j}]" for j in range(m)] \
        + [f"{C}.us[{k}]" for k in range(ns)] \
        + [f"{N}.{label}" for label in nx] \
        + [f"{NC}.{label}" for label in control_outputs] \
        + [f"{A}.xa[{i}]" for i in range(n)] \
        + [f"{C}.dhat[{i}]" for i in range(n)] \
        + [f"{C}.{label}" for label in DIAGNOSTIC_OUTPUTS]
    outputs = labels('x', n) + labels('u', m) + labels('us', ns) \
        + labels('xn', n) + labels('un', m) + labels('xa', n) \
        + labels('dhat', n) + DIAGNOSTIC_OUTPUTS
    if actuator is not None:
        outlist += [f"{actuator.name}.{label}" for label in
                    labels('ua', m) + labels('u_excess', m)]
        outputs += labels('ua', m) + labels('u_excess', m)
    outlist += [f"{NC}.{label}" for label in extra_outputs]
    outputs += extra_outputs
    if sensor is not None:
        outlist += measured
        outputs += labels('xm', n)
    if reference is not None:
        outlist += [f"{R}.{label}" for label in reference.output_labels]
        outputs += list(reference.output_labels)
    inplist = [entry[label] for label in loop_inputs]
    if adaptation_input:
        if 'adapt' in loop_inputs:
            raise ct.ControlArgument(
                "adaptation_input: the nominal controller already has an "
                "input 'adapt'; rename it")
        inplist.append(f"{L}.adapt")
        loop_inputs = loop_inputs + ['adapt']
    closed = interconnect(
        blocks, connections=connections, inplist=inplist,
        inputs=loop_inputs, outlist=outlist, outputs=outputs, name=name)
    # the baseline (AdaptiveLoop.nominal_case): the nominal controller reads
    # the plant (measured) where it read the nominal model, and drives it
    read = dict(zip(nx, measured))
    if reference is not None:
        read.update({label: f"{R}.{label}"
                     for label in reference.output_labels})
    nominal_blocks = [plant, nominal_controller] + [
        sys for sys in (reference, sensor) if sys is not None]
    nominal_connections = [[f"{NC}.{label}", read[label]]
                           for label in nominal_controller.input_labels
                           if label in read]
    # the controls as the nominal controller sends them: through the loop's
    # computation delay too, as the same computer would
    nominal_sent = [f"{NC}.{label}" for label in control_outputs]
    if delayed is not None:
        late = _computation_delay(1, m, 0, dt)
        nominal_blocks.append(late)
        nominal_connections += [[f"{late.name}.u[{j}]", nominal_sent[j]]
                                for j in range(m)]
        nominal_sent = [f"{late.name}.u[{j}]" for j in range(m)]
    if actuator is None:
        nominal_connections += [[f"{P}.{pu[j]}", nominal_sent[j]]
                                for j in range(m)]
        nominal_applied = nominal_sent
    else:
        # the loop's actuator limits on the baseline too: the comparison is
        # of two controllers on one plant with one actuator
        clip = create_actuator(input_limits, m, n, name=actuator.name)
        if dt is not None:
            clip = sampled_block(clip, dt, substeps, 'actuator')
        nominal_blocks.append(clip)
        nominal_applied = [f"{clip.name}.ua[{j}]" for j in range(m)]
        nominal_connections += [
            [f"{clip.name}.u[{j}]", nominal_sent[j]] for j in range(m)]
        nominal_connections += [[f"{clip.name}.x[{i}]", measured[i]]
                                for i in range(n)]
        nominal_connections += [[f"{P}.{pu[j]}", nominal_applied[j]]
                                for j in range(m)]
    if sensor is not None:
        nominal_connections += [[f"{sensor.name}.{label}", f"{P}.{px[i]}"]
                                for i, label in enumerate(sensor.input_labels)]
    nominal_out = [f"{P}.{label}" for label in px] + nominal_applied \
        + [f"{NC}.{label}" for label in extra_outputs] \
        + ([f"{R}.{label}" for label in reference.output_labels]
           if reference is not None else [])
    nominal_names = labels('x', n) + labels('u', m) + extra_outputs \
        + (list(reference.output_labels) if reference is not None else [])
    if actuator is not None:    # what the clip took off, as in the loop
        nominal_out += [f"{actuator.name}.u_excess[{j}]" for j in range(m)]
        nominal_names += labels('u_excess', m)
    nominal_inputs = [label for label in loop_inputs if label != 'adapt']
    wiring = (tuple(nominal_blocks), tuple(map(tuple, nominal_connections)),
              tuple(f"{NC}.{label}" for label in nominal_inputs),
              tuple(nominal_inputs), tuple(nominal_out), tuple(nominal_names))
    # python-control evaluates every output several times per right-hand
    # side; fused, each once (the Python path: compiling is nac.simulate's
    # or nac.fuse's, not a side effect of ct.input_output_response)
    sys = fuse(closed, name=name, compiled=False)
    return AdaptiveLoop(sys, plant, nominal_model, nominal_controller,
                        controller, approximate, law, split, networks,
                        reference, bool(keep_residual), tuple(blocks),
                        actuator, dt, wiring, closed)
