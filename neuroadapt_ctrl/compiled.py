"""A fused loop compiled whole: every block, the wiring and RK4 in numba.

`fuse` orders a loop's blocks once; here that order becomes the source of
a module: each block's *compiled form*, ``evaluate(t, x, u, data,
fault)`` calling them in that order, and ``rates``.  The integrators
(`drivers.compiled`: RK4, RK45, the sampled loop's steps) are compiled once
per machine and kind of loop data, and call ``rates`` through a function
pointer (`CompiledLoop.run_rk4`): linked in, the loop's code was optimised
a second time inside each.  The module is written to a cache directory under the hash
of its text, of the library's files it calls and of what numba compiles
of the user's functions (`fingerprint`), and imported, so numba
caches its compiled code on disk: a second process (a sweep's worker, the
next session) loads it instead of compiling.

A block's compiled form is the source of a function ``(t, x, u, data)``:
the block's own function (the one its Python block calls, with Python
callables and a kernel set) with the functions it calls and its sizes
written in (`specialised`), and ``pack(params) -> data``, the block's
parameters as numbers, read once per simulation (the block's own `data`,
with the packs of the forms it calls).  Forms come from the block's
functions by the rules below (one per kind of library block and wrapper;
`compilable` user functions are compiled as they are); a block without
one is named by `NotCompilable`.

Faults: what the Python path raises or warns about (a failed solve, an
``adapt`` input outside [0, 1]) is not raised in compiled code.  A form
that can fault sets ``fault[0]``; the driver stops at the first fault or
non-finite rate and reports the point, and the caller evaluates the
Python path there, so the error raised is the Python path's own (the
solve history its messages read is shared, see `SolveHistory`).
"""

import ast
import functools
import hashlib
import importlib.util
import inspect
import os
import re
import sys
import tempfile
import textwrap
import warnings

import numpy as np
import control as ct

from . import _kernels, drivers
from ._kernels import numba
from ._gather import _Product, _Slice, _Take, _Zeros
from ._memo import _Memo
from ._signals import no_states
from .compilable import ArrayFunction
from .solver import MAX_CONDITION

__all__ = ['NotCompilable', 'CompiledPathWarning']


class NotCompilable(Exception):
    """A block (or a function of it) has no compiled form; says why.

    Raised while a loop's compiled code is built; `simulate` and `fuse`
    turn it into a `CompiledPathWarning` (or, with ``compiled=True``, a
    ``ct.ControlArgument``) that carries its text.

    Parameters
    ----------
    reason : str
        The block and its function that have no compiled form, and why.

    Examples
    --------
    >>> import neuroadapt_ctrl as nac
    >>> str(nac.NotCompilable("block 'plant': its update function is a "
    ...                       "Python function"))
    "block 'plant': its update function is a Python function"
    """


class CompiledPathWarning(UserWarning):
    """A loop runs on the Python path, and why (see the guide, "Compiled
    simulation").

    Given once per system by `simulate` (and by the first evaluation of a
    fused loop numba refuses) when ``compiled=None``: the blocks named have
    no compiled form (each of them is named), a function of one does not
    compile, or numba is not installed.

    Parameters
    ----------
    message : str
        The loop, and the cause.

    Examples
    --------
    >>> import warnings
    >>> import numpy as np
    >>> import control as ct
    >>> import neuroadapt_ctrl as nac
    >>> model = ct.nlsys(lambda t, x, u, p: -x + u, None, states=['xn[0]'],
    ...                  inputs=['un[0]'], outputs=['xn[0]'],
    ...                  name='nominal_model')
    >>> plant = ct.nlsys(lambda t, x, u, p: -x + u + 0.5, None,
    ...                  states=['x[0]'], inputs=['u[0]'], outputs=['x[0]'],
    ...                  name='plant')
    >>> loop = nac.create_adaptive_loop(
    ...     plant, model, nac.create_lqr_controller(model, Q=1, R=1),
    ...     nac.ChannelNetworks([nac.KroneckerBasis(x={0: 'trig'})]))
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter('always')
    ...     resp = nac.simulate(loop.sys, np.linspace(0, 1, 11), 0,
    ...                         loop.initial_state([1.0]))
    >>> [type(w.message).__name__ for w in caught]
    ['CompiledPathWarning']
    """


class Form:
    """A compiled form: ``pack(params) -> data`` and either `fun` (a user
    function, compiled as it is), `kernel` (a block's function, the one its
    Python block calls, written in by `specialised` with `calls`,
    `constants` and `literals`) or `template`, the source of a function
    with ``{name}`` and one field per entry of `calls` (the forms it
    calls) and of `constants`.

    `constants` are arrays (or tuples of arrays) fixed when the block was
    built, its structure (the networks' layout), written into the module
    as globals: numba compiles them in as constants, which are not
    reference counted.  Every array in `data` is, once per call it passes
    through; at these sizes that counting cost more than the arithmetic
    (about half the right-hand side, measured with perf).  Values a user
    may change between simulations stay in `data`, so that changing them
    does not compile the module again.
    """

    def __init__(self, pack, fun=None, template=None, calls=None,
                 faults=False, constants=None, kernel=None, literals=None):
        self.calls, self.faults = calls or {}, faults
        self.constants = constants or {}
        if kernel is not None:      # a function of the library, written in
            template = specialised(kernel, *self.calls,
                                   constants=self.constants,
                                   literals=literals)
        self.pack, self.fun, self.template = pack, fun, template


_RULES = {}


def _rule(*types):
    def register(rule):
        for kind in types:
            _RULES[kind] = rule
        return rule
    return register


#: The remedy for a block function in plain Python
MAKE_COMPILABLE = ("make it numba-compilable with nac.compilable / "
                   "nac.compilable_system")


def form(fun, what):
    """The compiled form of a block function, or `NotCompilable`."""
    for kind in type(fun).__mro__:
        rule = _RULES.get(kind)
        if rule is not None:
            return rule(fun, what)
    name = getattr(fun, '__qualname__', type(fun).__qualname__)
    if type(fun).__module__.startswith('neuroadapt_ctrl.'):
        raise NotCompilable(f"its {what}, {name!r}, is a block of the library "
                            f"that has no compiled form yet")
    raise NotCompilable(f"its {what}, {name!r}, is a Python function "
                        f"({MAKE_COMPILABLE})")


def _then(pack, mapping):
    """``params -> pack(mapping(params))``."""
    return lambda params: pack(mapping(params))


def _written_in(fun, argument, others=()):
    """`fun`'s source, undecorated, without its parameter `argument`, which
    names the function written in; calls to `others` (functions rewritten
    the same way) no longer pass it."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(fun)))
    node = tree.body[0]
    node.decorator_list = []
    node.args.args = [a for a in node.args.args if a.arg != argument]
    for call in ast.walk(node):
        if isinstance(call, ast.Call) and isinstance(call.func, ast.Name) \
                and call.func.id in others:
            call.args = [a for a in call.args
                         if not (isinstance(a, ast.Name) and a.id == argument)]
    return node, ast.unparse


def specialised(kernel, *arguments, constants=(), literals=None):
    """The source of `kernel` (a name in `_kernels`, or a function) as a
    template: its parameters named in `arguments` (functions it calls) and
    `constants` (module globals) become fields ``{<name>}``, those in
    `literals` (numbers, flags, None) their values, and ``kernels`` the
    module's kernels; the others are the form's own.  numba cannot cache
    code that is handed a function, so the function is written in.  An
    ``if`` on a literal keeps the branch taken only: the other may call a
    function the form has none of."""
    source = _kernels._SOURCES[kernel] if isinstance(kernel, str) else kernel
    literals = literals or {}
    fields = set(arguments) | set(constants)
    fun, unparse = _written_in(source, None)
    fun.args.args = [a for a in fun.args.args if a.arg not in fields
                     and a.arg not in literals and a.arg != 'kernels']
    fun.name = '__name__'
    if ast.get_docstring(fun) is not None:
        fun.body = fun.body[1:] or [ast.Pass()]
    for node in ast.walk(fun):
        if isinstance(node, ast.Name) and node.id in fields:
            node.id = f'__{node.id}__'
    fun = _Literals(literals).visit(fun)
    for node in ast.walk(fun):
        if isinstance(getattr(node, 'body', None), list) and not node.body:
            node.body = [ast.Pass()]
    text = unparse(fun).replace('{', '{{').replace('}', '}}')
    for field in fields:
        text = text.replace(f'__{field}__', '{' + field + '}')
    return text.replace('__name__', '{name}') + '\n'


class _Literals(ast.NodeTransformer):
    """Names replaced by the values they stand for (sizes, flags)."""

    def __init__(self, values):
        self.values = values

    def visit_Name(self, node):
        if node.id not in self.values:
            return node
        value = self.values[node.id]
        value = value if value is None or isinstance(value, bool) else \
            int(value) if isinstance(value, (int, np.integer)) else float(value)
        return ast.copy_location(ast.Constant(value), node)

    def visit_Call(self, node):
        node = self.generic_visit(node)
        if isinstance(node.func, ast.Attribute) and isinstance(
                node.func.value, ast.Name) and node.func.value.id == 'kernels':
            # a number passed to a kernel as a literal would compile the
            # kernel again for that literal: one per kind of loop
            node.args = [_typed(arg) for arg in node.args]
        return node

    def visit_If(self, node):
        node = self.generic_visit(node)
        if not all(isinstance(part, _CONSTANT_TEST)
                   for part in ast.walk(node.test)):
            return node
        test = ast.fix_missing_locations(ast.Expression(node.test))
        return node.body if eval(compile(test, '<literal>', 'eval'), {}) \
            else node.orelse


def _typed(node):
    """A literal int or bool as a typed value (``np.int64(4)``), which numba
    types as int64 (or boolean), not as the literal; anything else as it is."""
    if not isinstance(node, ast.Constant) or node.value is None or not \
            isinstance(node.value, (bool, int)):
        return node
    kind = 'bool_' if isinstance(node.value, bool) else 'int64'
    return ast.copy_location(ast.Call(
        ast.Attribute(ast.Name('np', ast.Load()), kind, ast.Load()),
        [node], []), node)


#: What a test of literals alone is made of (`_Literals.visit_If`)
_CONSTANT_TEST = (ast.Constant, ast.UnaryOp, ast.BoolOp, ast.Compare,
                  ast.BinOp, ast.unaryop, ast.boolop, ast.cmpop, ast.operator,
                  ast.expr_context)


# --- wrappers and user functions ---------------------------------------------

@_rule(ArrayFunction)
def _array_function(fun, what):
    return Form(fun.vector, fun=fun.fun)


@_rule(_Memo)
def _memo(fun, what):
    return form(fun.fun, what)


def _passing(inner, pack):
    return Form(pack, inner.fun, inner.template, inner.calls, inner.faults)


def _register_wrappers():
    from ._user_blocks import _UserFunction
    from .model import (_Constant, _ControlMap, _Drift, _KnownModel,
                        _Reading, affine_drift, central_difference)

    @_rule(_UserFunction)
    def _user_function(fun, what):
        inner = form(fun.fun, what)
        return inner if fun.local is None else _passing(
            inner, _then(inner.pack, fun.local))

    @_rule(_KnownModel)
    def _known_model(fun, what):
        inner = form(fun.updfcn, what)
        return _passing(inner, _then(inner.pack, fun.merged))

    @_rule(_Reading)
    def _reading(fun, what):
        inner = form(fun.fun, what)
        return _passing(inner, _then(inner.pack, fun.mapping))

    @_rule(_Drift)
    def _drift(fun, what):
        f = form(fun.f, what)
        if fun.g0 is None:      # U0 = 0: no g0 to call
            return Form(lambda params: fun.data(params, f.pack),
                        kernel=affine_drift, calls={'model': f},
                        literals={'g0': None, 'shifted': False})
        g0 = form(fun.g0, 'g0')
        return Form(lambda params: fun.data(params, f.pack, g0.pack),
                    kernel=affine_drift, calls={'model': f, 'g0': g0},
                    literals={'shifted': True})

    @_rule(_Constant)
    def _constant(fun, what):
        return constant_form(np.ascontiguousarray(fun.matrix, dtype=float))

    @_rule(_ControlMap)
    def _control_map(fun, what):
        f = form(fun.f, what)
        return Form(lambda params: fun.data(params, f.pack),
                    kernel=central_difference, calls={'model': f})


def constant_form(value):
    """The form of a constant `value` (in data: `constant_value`)."""
    from .model import constant_value
    return Form(lambda params: value, kernel=constant_value)


def control_map_form(split):
    """The form of ``G(t, x) = [g0(X) C(X)]`` of a split
    (`model.control_map`; ``g0``'s own without slack)."""
    from .model import control_map
    g0 = form(split.g0, 'g0')
    if not split.nslack:
        return g0
    C = form(split.slack, 'slack matrix')
    return Form(lambda params: (g0.pack(params), C.pack(params)),
                kernel=control_map, calls={'g0': g0, 'slack': C},
                literals={'n': split.nstates, 'm': split.ninputs,
                          'ns': split.nslack})


# --- the library's blocks ----------------------------------------------------

def _check_kernels(fun):
    """A block on the compiled kernels (or on the plain ones for want of
    numba only)."""
    if fun.objects is not None:
        raise NotCompilable("a factor of its networks has no code (a Factor "
                            "of your own, called in Python)")
    if numba is not None and fun.kernels is not _kernels.compiled:
        raise NotCompilable("it was built with compiled=False")


def _network_constants(fun):
    """A block's networks as module constants: the layout, and the tables
    but their parameters (`_kernels.structure`).  The factors' parameters
    (offsets, scales, centres: the operating region's) stay in data, so
    that another region compiles nothing again; a block's kernel puts them
    back in the tables."""
    return {'layout': fun.layout, 'structure': _kernels.structure(fun.tables)}


def _register_blocks():
    from .actuator import _Actuator, _Hedged, actuator_outputs, hedged_rates
    from .adaptive_law import _WeightUpdate, weight_rates
    from .approximate import (_ApproximateUpdate, approximate_rates,
                              model_rate, solve_check)
    from .controller import _Solve, solve_outputs
    from .nominal import (INPUT_MAPS, _DynamicInversion, _StateFeedback,
                          feedback_control, inverted_outputs, tanh_inverse,
                          velocity_rows)
    from .reference import _Reference, sinusoid_signals
    from .sampled import (DampedWeightStep, DampedWeightUpdate, EulerStep,
                          HeldRK4, KnownFlow, PredictedStep,
                          damped_weight_step, euler_step, known_flow,
                          predicted_step, stored_step)

    @_rule(_Solve)
    def _solve(fun, what):
        if fun.lp is not None:
            raise NotCompilable("its 'lp' allocation runs scipy's linprog")
        if fun.keep_residual:
            raise NotCompilable("keep_residual=True evaluates the known "
                                "model inside the solve")
        _check_kernels(fun)
        fstar = form(fun.nominal_rhs, 'nominal model')
        f0 = form(fun.split.f0, 'drift f0')
        if fun.constant_G is not None:
            G = constant_form(fun.constant_G)
        else:
            G = control_map_form(fun.split)
        # sizes and the solver travel in data: written in, numba would
        # compile solve (and iterate) for them as literals, a second time
        # beside the Python path's
        return Form(
            lambda params: fun.data(params, fstar.pack, f0.pack, G.pack),
            kernel=solve_outputs,
            calls={'model': fstar, 'drift': f0, 'control_map': G},
            constants=_network_constants(fun),
            literals={'n': fun.n, 'objects': None, 'known': None,
                      'allocator': None, 'MAX_CONDITION': MAX_CONDITION})

    def model_rate_form(update):
        """The form of the approximate system's `rate` (`model_rate`)."""
        if update.keep_residual:
            raise NotCompilable("keep_residual=True evaluates the full "
                                "known model")
        split = update.split
        f0, G = form(split.f0, 'drift f0'), control_map_form(split)
        return Form(lambda params: update.data(params, f0.pack, G.pack),
                    kernel=model_rate, calls={'drift': f0, 'control_map': G},
                    literals={'n': split.nstates, 'applied': update.applied,
                              'dhat_at': update.idhat.start})

    def solve_check_form(update):
        """The form of the approximate system's `check` (`solve_check`):
        a fault where the Python path raises or warns."""
        history = update.history
        return Form(lambda params: history.arrays(), kernel=solve_check,
                    faults=True, literals={
                        'n': update.ix.stop, 'status_at': update.istatus,
                        'stops': update.on_failure in ('raise', 'warn'),
                        'CONVERGED': _kernels.CONVERGED,
                        'NONFINITE': _kernels.NONFINITE})

    @_rule(_ApproximateUpdate)
    def _approximate(fun, what):
        rate, check = model_rate_form(fun), solve_check_form(fun)
        return Form(lambda params: (check.pack(params), rate.pack(params)),
                    kernel=approximate_rates,
                    calls={'check': check, 'rate': rate},
                    literals={'n': fun.ix.stop}, faults=True)

    @_rule(_WeightUpdate)
    def _weight_update(fun, what):
        _check_kernels(fun)
        return Form(fun.data, kernel=weight_rates, faults=True,
                    constants=_network_constants(fun), literals={
                        'n': fun.ix.stop, 'nv': fun.iv.stop - fun.iv.start,
                        'enable': -1 if fun.enable is None else fun.enable,
                        'freeze': -1 if fun.freeze is None else fun.freeze,
                        'objects': None})

    @_rule(_Actuator)
    def _actuator(fun, what):
        if callable(fun.limits):
            raise NotCompilable("its input_limits is a function "
                                "input_limits(t, x, params), called in Python")
        if fun.known is not None:
            raise NotCompilable("keep_residual=True hedges with the full "
                                "known model")
        hedged = fun.gain is not None
        gain = form(fun.gain.split.g0, 'g0') if hedged else constant_form(
            np.zeros((0, fun.m)))
        return Form(lambda params: fun.data(params, gain.pack),
                    kernel=actuator_outputs, calls={'g0': gain},
                    literals={'m': fun.m, 'nhedge': fun.n if hedged else 0})

    @_rule(_Hedged)
    def _hedged(fun, what):
        model = form(fun.updfcn, what)
        return Form(model.pack, kernel=hedged_rates, calls={'model': model},
                    literals={'m': fun.m})

    @_rule(HeldRK4)
    def _held_rk4(fun, what):
        rate = form(fun.fun, what)
        if rate.faults:
            raise NotCompilable("its rate has faults to report, which a "
                                "sample's RK4 does not pass on")
        return Form(rate.pack, kernel=drivers.held_rk4, calls={'rate': rate},
                    literals={'dt': float(fun.dt),
                              'substeps': int(fun.substeps)})

    @_rule(KnownFlow)
    def _known_flow(fun, what):
        rate = model_rate_form(fun.update)
        return Form(rate.pack, kernel=known_flow, calls={'rate': rate})

    @_rule(PredictedStep)
    def _predicted_step(fun, what):
        check, flow = solve_check_form(fun.update), form(fun.flow, what)
        # the decay (Ka) in data, not in the text: another gain compiles
        # nothing again
        return Form(
            lambda params: (check.pack(params), flow.pack(params),
                            float(fun.decay)),
            kernel=predicted_step, calls={'check': check, 'flow': flow},
            literals={'n': fun.update.ix.stop}, faults=True)

    @_rule(EulerStep)
    def _euler_step(fun, what):
        rate = form(fun.fun, what)
        # a rate without faults is called without `fault`, as is the step
        literals = {'faults': True} if rate.faults else {'faults': False,
                                                         'fault': None}
        return Form(lambda params: fun.data(params, rate.pack),
                    kernel=euler_step, calls={'rate': rate},
                    literals=literals, faults=rate.faults)

    @_rule(DampedWeightStep)
    def _damped_weight_step(fun, what):
        law = fun.rate
        _check_kernels(law)
        rate = form(law, what)
        return Form(lambda params: fun.data(params, rate.pack),
                    kernel=damped_weight_step, calls={'rate': rate},
                    faults=True, constants=_network_constants(law),
                    literals={'nw': fun.nw, 'n': fun.n,
                              'nv': fun.m + fun.ns, 'dt': float(fun.dt),
                              'objects': None})

    @_rule(DampedWeightUpdate)
    def _damped_weight_update(fun, what):
        step = form(fun.step, what)
        return Form(step.pack, kernel=stored_step, calls={'step': step},
                    literals={'nw': fun.step.nw}, faults=True)

    @_rule(_StateFeedback)
    def _state_feedback(fun, what):
        return Form(fun.data, kernel=feedback_control)

    @_rule(_DynamicInversion)
    def _dynamic_inversion(fun, what):
        if fun.input_map is not INPUT_MAPS['tanh']:
            raise NotCompilable(
                "only input_map='tanh' has a compiled form (its Newton "
                "solve and user maps call Python)")
        model = form(fun.velocity_rows.rhs, 'nominal model')
        rows = Form(None, kernel=velocity_rows, calls={'model': model})
        rows_data = functools.partial(fun.velocity_rows.data,
                                      model=model.pack)
        return Form(lambda params: fun.data(params, rows_data),
                    kernel=inverted_outputs,
                    calls={'rows': rows,
                           'inverse': Form(None, kernel=tanh_inverse)},
                    literals={'n': fun.n, 'm': fun.m,
                              'MAX_CONDITION': MAX_CONDITION})

    @_rule(_Reference)
    def _reference(fun, what):
        if fun.sinusoid is None:
            raise NotCompilable("only create_sinusoid_reference has a "
                                "compiled form (r(t) is a Python function)")
        return Form(fun.data, kernel=sinusoid_signals,
                    literals={'size': fun.size})


def linear_map(kernels, t, x, u, data):
    """``M x + N u``: a StateSpace block's state rates (``data = (A, B)``)
    or outputs (``(C, D)``), the compiled form of what python-control
    evaluates itself on the Python path."""
    M, N = data
    return kernels.matvec(M, x) + kernels.matvec(N, u)


_registered = []


def block_forms(block):
    """``(output form or None, update form or None)`` of a block.

    None where the plan needs no function (a static block has no update; a
    block whose output is its state, no output function).
    """
    if not _registered:
        _register_wrappers()
        _register_blocks()
        _registered.append(True)
    linear = block if isinstance(block, ct.StateSpace) else getattr(
        block, 'linear', None)          # a StateSpace the loop wrapped
    if isinstance(linear, ct.StateSpace):
        A, B, C, D = (np.ascontiguousarray(M, dtype=float)
                      for M in (linear.A, linear.B, linear.C, linear.D))
        return (Form(lambda params: (C, D), kernel=linear_map),
                Form(lambda params: (A, B), kernel=linear_map)
                if block.nstates else None)
    if not isinstance(block, ct.NonlinearIOSystem) or isinstance(
            block, ct.InterconnectedSystem):
        raise NotCompilable(f"it is a {type(block).__name__}")
    update = None
    if block.nstates and block.updfcn is not no_states:
        update = form(block.updfcn, 'update function')
    output = None if block.outfcn is None else form(block.outfcn,
                                                    'output function')
    return output, update


# --- the loop: its wiring as a module, and the RK4 driver ----------------------

def jit_cached(fun):
    """numba's compiler with its disk cache (the generated modules' own)."""
    return numba.njit(cache=True)(fun) if numba is not None else fun


def jit_uncached(fun):
    """numba's compiler for a module run from memory (not cacheable)."""
    return numba.njit(fun) if numba is not None else fun


def inline_cached(fun):
    """numba's compiler, the function inlined where it is called: numba
    optimises each compiled function with all it calls, so every level
    of calls would optimise the kernels again."""
    return numba.njit(cache=True, inline='always')(fun) \
        if numba is not None else fun


def inline_uncached(fun):
    """`inline_cached` for a module run from memory."""
    return numba.njit(inline='always')(fun) if numba is not None else fun


def fingerprint(fun):
    """A digest of what numba compiles of a user's function: its code
    (without its line numbers) and every global and closure value it reads,
    helpers' code recursively; None where one of those is an object this
    cannot digest (the caller then keys by the function's file)."""
    digest, seen = hashlib.sha256(), set()

    def code(obj):
        digest.update(obj.co_code)
        digest.update(repr((obj.co_names, obj.co_varnames, obj.co_freevars,
                            obj.co_argcount, obj.co_flags)).encode())
        for const in obj.co_consts:
            if inspect.iscode(const):
                code(const)
            else:
                digest.update(repr(const).encode())

    def names(obj):
        found = set(obj.co_names)
        for const in obj.co_consts:
            if inspect.iscode(const):
                found |= names(const)
        return found

    def value(obj):
        obj = getattr(obj, 'py_func', obj)      # a numba dispatcher
        if isinstance(obj, (bool, int, float, complex, str, bytes,
                            type(None))):
            digest.update(repr(obj).encode())
        elif isinstance(obj, tuple):
            return all(value(item) for item in obj)
        elif isinstance(obj, np.ndarray) and obj.dtype.kind in 'biufc':
            digest.update(repr((obj.dtype.str, obj.shape)).encode())
            digest.update(np.ascontiguousarray(obj).tobytes())
        elif isinstance(obj, type(sys)):
            digest.update(obj.__name__.encode())
        elif inspect.isfunction(obj):
            return function(obj)
        else:
            return False
        return True

    def function(obj):
        if obj in seen:
            return True
        seen.add(obj)
        if obj.__module__ in ('numpy', 'math') or obj.__module__.startswith(
                ('numpy.', 'numba.')):
            digest.update(f"{obj.__module__}.{obj.__qualname__}".encode())
            return True
        code(obj.__code__)
        if not value(obj.__defaults__):
            return False
        for cell in obj.__closure__ or ():
            if not value(cell.cell_contents):
                return False
        scope = obj.__globals__
        builtins = scope.get('__builtins__', {})
        for name in sorted(names(obj.__code__)):
            digest.update(name.encode())
            if name in scope:
                if not value(scope[name]):
                    return False
            elif name not in (builtins if isinstance(builtins, dict)
                              else vars(builtins)):
                # an attribute name (np.sin's 'sin'): its module is read
                continue
        return True

    try:
        return digest.hexdigest() if function(fun) else None
    except (TypeError, ValueError, AttributeError):
        return None


class _Module:
    """The source of a loop's module, form by form."""

    def __init__(self):
        self.header = ["import numpy as np",
                       "from neuroadapt_ctrl import _kernels as kernels",
                       "from neuroadapt_ctrl._kernels import put, put_column, "
                       "put_columns",
                       _held_sample_imports(),
                       "from neuroadapt_ctrl.compilable import jit as user_jit"]
        self.lines, self.names, self.namespace = [], {}, {}
        self.files = {_kernels.__file__, drivers.__file__, __file__}
        self.fingerprints = []      # of the user's functions (`fingerprint`)
        self.cacheable = True
        self.functions = []         # the user's, for naming a refusal
        self.constants = {}         # source of a constant -> its name

    def emit(self, found):
        """The name of a form's function, emitting it (once) if new."""
        if found.fun is not None:
            return self.function(found.fun)
        calls = {key: self.emit(sub) for key, sub in found.calls.items()}
        calls.update({key: self.constant(value)
                      for key, value in found.constants.items()})
        body = found.template.format(name='{name}', **calls)
        name = self.names.get(body)
        if name is None:
            name = self.names[body] = f"f{len(self.names)}"
            self.lines.append("@inline\n" + body.replace('{name}', name))
        return name

    def function(self, fun):
        """A user's function, imported by name where it can be."""
        name = self.names.get(fun)
        if name is not None:
            return name
        name = self.names[fun] = f"user{len(self.names)}"
        self.functions.append(fun)
        module = sys.modules.get(fun.__module__)
        source = getattr(module, '__file__', None)
        # runpy.run_path names its module '<run_path>': no import reaches it
        importable = all(part.isidentifier()
                         for part in str(fun.__module__).split('.'))
        if source and importable and fun.__qualname__ == fun.__name__ and \
                getattr(module, fun.__name__, None) is fun:
            self.header.append(
                f"from {fun.__module__} import {fun.__name__} as _{name}")
            # keyed by what numba compiles of it, not by its file: an edit
            # elsewhere in the user's script compiles nothing again
            digest = fingerprint(fun)
            if digest is None:
                self.files.add(source)
            else:
                self.fingerprints.append(digest)
        else:           # a lambda, a closure, a run_path script: from memory
            self.namespace[f"_{name}"] = fun
            self.cacheable = False
        self.lines.append(f"{name} = user_jit(_{name})")
        return name

    def constant(self, value):
        """The name of a module global holding `value` (an array or a
        tuple of them), emitting it (once) if new."""
        code = _array_code(value)
        name = self.constants.get(code)
        if name is None:
            name = self.constants[code] = f"C{len(self.constants)}"
            self.lines.append(f"{name} = {code}")
        return name

    def text(self, glue):
        how = 'cached' if self.cacheable else 'uncached'
        return "\n".join(
            self.header + [f"from neuroadapt_ctrl.compiled import "
                           f"jit_{how} as jit, inline_{how} as inline", "",
                           ""]
            + ["\n\n".join(self.lines), "", glue])


def _held_sample_imports():
    """The import of what a held sample (`drivers.held_rk4`, written into
    a module) calls."""
    names = [name for name in drivers.held_rk4.__code__.co_names
             if callable(getattr(drivers, name, None))]
    return f"from neuroadapt_ctrl.drivers import {', '.join(names)}"


def _array_code(value):
    """Source that rebuilds `value`, an array or a (nested) tuple of them,
    exactly (``repr`` of a float round-trips)."""
    if isinstance(value, tuple):
        return "(" + "".join(_array_code(v) + ", " for v in value) + ")"
    value = np.asarray(value)
    kind = {'i': 'np.int64', 'f': 'np.float64', 'b': 'np.bool_'}[
        value.dtype.kind]
    cast = float if value.dtype.kind == 'f' else int
    flat = ", ".join(repr(cast(v)) for v in value.ravel())
    return f"np.array([{flat}], dtype={kind}).reshape({value.shape!r})"


def _gather_code(gather, var, name, namespace):
    """Source of ``gather(var)`` (see `_gather.gather`)."""
    if isinstance(gather, _Slice):
        return f"{var}[{gather.first}:{gather.last}]"
    if isinstance(gather, _Take):
        cols = [int(c) for c in gather.cols]
        runs = [[cols[0], cols[0] + 1]] if cols else []
        for c in cols[1:]:
            if c == runs[-1][1]:
                runs[-1][1] += 1
            else:
                runs.append([c, c + 1])
        if len(runs) <= 12:         # slice copies: memcpy, not a gather
            lines = [f"@inline\ndef {name}({var}):",
                     f"    out = np.empty({len(cols)})"]
            at = 0
            for first, last in runs:
                lines.append(f"    kernels.put(out, {at}, {var}[{first}:{last}])")
                at += last - first
            namespace.append("\n".join(lines + ["    return out", ""]))
            return f"{name}({var})"
        listed = ", ".join(map(str, cols))
        namespace.append(f"{name} = np.array([{listed}], dtype=np.int64)")
        return f"{var}[{name}]"
    if isinstance(gather, _Zeros):
        return f"np.zeros({gather.zeros.size})"
    if isinstance(gather, _Product):
        # sparse: written dense, an aircraft loop's wiring of its weights
        # into the solve was a 338 x 360 product per evaluation, most of
        # its right-hand side
        csr = gather.sparse
        arrays = (csr.indptr, csr.indices, csr.data.astype(float))
        namespace.append(f"{name} = {_array_code(arrays)}")
        return (f"kernels.sparse_matvec({name}[0], {name}[1], {name}[2], "
                f"{var})")
    raise NotCompilable(f"no source for the connection {gather!r}")


def _inputs_code(entry, tag, constants):
    _, _, _, from_outputs, from_inputs = entry
    code = _gather_code(from_outputs, 'y', f'Y{tag}', constants)
    if from_inputs is not None:
        code += " + " + _gather_code(from_inputs, 'u', f'U{tag}', constants)
    return code


def _glue(plan, module):
    """The source of ``evaluate`` and ``rates`` for a fused plan, and the
    (form, block) behind each ``data[k]``."""
    forms, per_block, constants = [], {}, []

    def call(entry, kind, inputs):
        block, xs = entry[0], entry[1]
        if id(block) not in per_block:
            try:
                per_block[id(block)] = block_forms(block)
            except NotCompilable as reason:
                raise NotCompilable(f"block {block.name!r}: {reason}") \
                    from None
        found = per_block[id(block)][0 if kind == 'out' else 1]
        k = len(forms)
        forms.append((found, block))
        fault = ", fault" if found.faults else ""
        return (f"{module.emit(found)}(t, x[{xs.start}:{xs.stop}], "
                f"{inputs}, data[{k}]{fault})")

    def assign(target, at, size, value, indent="    "):
        # a result of the wrong size (a user block's) is a fault: the
        # Python path at the point names the block (numba would broadcast
        # one value, or fail naming none)
        return [f"{indent}v = {value}",
                f"{indent}if np.size(v) == {size}:",
                f"{indent}    kernels.put({target}, {at}, v)",
                f"{indent}else:",
                f"{indent}    fault[0] = 1.0"]

    lines = ["@inline", "def evaluate(t, x, u, data, fault):",
             f"    y = np.zeros({plan.size})"]
    for ys, xs in plan.state_outputs:
        lines.append(f"    kernels.put(y, {ys.start}, x[{xs.start}:{xs.stop}])")
    for entry in plan.sources:
        lines += assign('y', entry[2].start, entry[2].stop - entry[2].start,
                        call(entry, 'out', f"np.zeros({entry[0].ninputs})"))
    for group, loops in plan.ordered:
        if loops:
            raise NotCompilable(
                f"blocks {[e[0].name for e in group]} read each other (an "
                f"algebraic loop the Python path settles by iteration)")
        entry = group[0]
        inputs = _inputs_code(entry, len(forms), constants)
        lines += assign('y', entry[2].start, entry[2].stop - entry[2].start,
                        call(entry, 'out', inputs))
    lines.append("    return y")
    lines += ["", "", "@jit", "def rates(t, x, u, data, fault, updates):",
              "    y = evaluate(t, x, u, data, fault)",
              f"    dx = np.zeros({plan.nstates})",
              "    if updates:"]
    for entry in plan.stateful:
        xs = entry[1]
        inputs = _inputs_code(entry, len(forms), constants)
        lines += assign('dx', xs.start, xs.stop - xs.start,
                        call(entry, 'upd', inputs), indent="        ")
    out = _gather_code(plan.output_map, 'y', 'OUT', constants)
    lines.append(f"    return dx, {out}")
    return "\n".join(constants + ["", ""] + lines) + "\n", forms




def cache_directory():
    """Where the loops' modules (and numba's cache of them) are written:
    ``$NEUROADAPT_CACHE_DIR``, else ``~/.cache/neuroadapt_ctrl``, else the
    temporary directory."""
    given = os.environ.get('NEUROADAPT_CACHE_DIR')
    home = os.path.join(os.environ.get('XDG_CACHE_HOME') or os.path.join(
        os.path.expanduser('~'), '.cache'), 'neuroadapt_ctrl')
    for path in ([given] if given else []) + [
            home, os.path.join(tempfile.gettempdir(),
                               f"neuroadapt_ctrl-{os.getuid()}")]:
        try:
            os.makedirs(path, exist_ok=True)
            if os.access(path, os.W_OK):
                return path
        except OSError:
            continue
    return None


_MODULES = {}
_FILE_HASHES = {}


def _file_hash(path):
    stamp = (path, os.path.getmtime(path), os.path.getsize(path))
    digest = _FILE_HASHES.get(stamp)
    if digest is None:
        with open(path, 'rb') as handle:
            digest = _FILE_HASHES[stamp] = hashlib.sha256(
                handle.read()).hexdigest()
    return digest


def load_module(text, module):
    """The loop's module: from the cache directory when every function it
    calls can be imported by name (so numba caches it on disk), else run
    from memory."""
    digest = hashlib.sha256(text.encode())
    for path in sorted(module.files):
        digest.update(_file_hash(path).encode())
    for value in module.fingerprints:
        digest.update(value.encode())
    digest.update(str(getattr(numba, '__version__', None)).encode())
    for value in module.namespace.values():
        # run from memory: these very functions (the module keeps them
        # alive, so their ids are not reused while it is kept)
        digest.update(str(id(value)).encode())
    key = digest.hexdigest()[:20]
    loaded = _MODULES.get(key)
    if loaded is not None:
        return loaded
    name = f"neuroadapt_ctrl_loop_{key}"
    directory = cache_directory() if module.cacheable else None
    if directory is None:
        namespace = dict(module.namespace, __name__=name)
        namespace['_keep'] = list(module.namespace.values())
        exec(compile(text, f"<loop {key}>", 'exec'), namespace)
        loaded = type(sys)(name)
        vars(loaded).update(namespace)
    else:
        path = os.path.join(directory, name + '.py')
        if not os.path.exists(path):
            temporary = f"{path}.{os.getpid()}.tmp"
            with open(temporary, 'w') as handle:
                handle.write(text)
            os.replace(temporary, path)     # atomic: workers may race
        spec = importlib.util.spec_from_file_location(name, path)
        loaded = importlib.util.module_from_spec(spec)
        sys.modules[name] = loaded
        spec.loader.exec_module(loaded)
    _MODULES[key] = loaded
    return loaded


class CompiledLoop:
    """A fused loop's compiled functions (see the module docstring).

    Parameters
    ----------
    fused : FusedSystem
        The loop; every block must have a compiled form, else
        `NotCompilable` names each that has none.

    Attributes
    ----------
    rates : numba dispatcher
        ``rates(t, x, u, data, fault, updates) -> (dx, y)`` (``dx`` zero
        unless `updates`: outputs only).
    source : str
        The module's text.
    """

    def __init__(self, fused):
        module = _Module()
        try:
            glue, self.forms = _glue(fused._plan, module)
        except NotCompilable:
            # name every block without a compiled form, not only the first:
            # a plant and a model in Python would take two runs to learn
            raise NotCompilable(_refusals(fused.syslist)) from None
        self.source = module.text(glue)
        loaded = load_module(self.source, module)
        self.functions = module.functions
        self.rates = loaded.rates
        self.pointers = {}      # numba type of the data -> `_RatesPointer`

    def pack(self):
        """Every form's data, from its block's current parameters."""
        return tuple(found.pack(block._current_params)
                     for found, block in self.forms)

    def run_rk4(self, T, U, x0, t_eval, h, data, fault):
        """`drivers.run_rk4` compiled, on this loop's rates."""
        return self._drive('run_rk4', T, U, x0, t_eval, h, data, fault)

    def run_dopri(self, T, U, x0, t_eval, rtol, atol, data, fault):
        """`drivers.run_dopri` compiled, on this loop's rates."""
        return self._drive('run_dopri', T, U, x0, t_eval, rtol, atol, data,
                           fault)

    def run_sampled(self, T, U, x0, data, fault):
        """`drivers.run_sampled` compiled, on this loop's rates."""
        return self._drive('run_sampled', T, U, x0, data, fault)

    def _drive(self, name, *args):
        data = args[-2]
        kind = numba.typeof(data)
        pointer = self.pointers.get(kind)
        driver = getattr(drivers.compiled, name)
        if pointer is None:
            pointer = self.pointers[kind] = _RatesPointer(self.rates, kind)
        if (name, kind) in pointer.driven:
            return driver(pointer, *args)
        with warnings.catch_warnings():
            # numba calls its first-class functions experimental; they are
            # what keeps a loop's code out of the drivers' own
            warnings.simplefilter('ignore', NumbaExperimentalFeatureWarning)
            found = driver(pointer, *args)
        pointer.driven.add((name, kind))
        return found


if numba is not None:
    from numba.core.errors import NumbaExperimentalFeatureWarning
    from numba.experimental.function_type import _get_wrapper_address

    class _RatesPointer(numba.types.WrapperAddressProtocol):
        """A loop's compiled ``rates`` for data of numba type `kind`, as a
        function pointer: a driver (`drivers.compiled`) typed with it is
        compiled once per kind of data and calls the loop's code without
        linking it in.  (numba's `_get_wrapper_address`, of its first-class
        functions, is the one private name used here.)"""

        def __init__(self, rates, kind):
            vector = numba.types.float64[::1]
            args = (numba.types.float64, vector, vector, kind, vector,
                    numba.types.boolean)
            self.rates = rates
            rates.compile(args)     # from numba's cache where it is there
            self.sig = rates.overloads[args].signature
            self.driven = set()     # the drivers typed with it so far

        def __wrapper_address__(self):
            return _get_wrapper_address(self.rates, self.sig)

        def signature(self):
            return self.sig


def _refusals(blocks):
    """``"block 'name': why; ..."`` for each of `blocks` with no compiled
    form, the remedy for Python functions said once, at the end."""
    found, remedy = [], f" ({MAKE_COMPILABLE})"
    for block in blocks:
        try:
            block_forms(block)
        except NotCompilable as reason:
            found.append(f"block {block.name!r}: {reason}")
    python = [text.endswith(remedy) for text in found]
    if sum(python) < 2:
        return "; ".join(found)
    found = [text[:-len(remedy)] if is_python else text
             for text, is_python in zip(found, python)]
    return "; ".join(found) + remedy.replace("make it", "make each")


def compiled_loop(fused):
    """The fused loop's `CompiledLoop`, built once; `NotCompilable` when
    numba is missing or a block has no compiled form."""
    loop = getattr(fused, '_compiled', None)
    if loop is None:
        if numba is None:
            raise NotCompilable("numba is not installed (pip install "
                                "neuroadapt_ctrl[fast])")
        loop = fused._compiled = CompiledLoop(fused)
    return loop


def _numba_reason(error, functions):
    """Why numba refused a loop, naming the user's function at fault and
    the name it could not type (numba's first lines say neither)."""
    text = str(error)
    found = []
    for fun in functions:       # the first named in numba's text: innermost
        places = [text.find(key) for key in (
            f"function {fun.__name__} ", f"function {fun.__qualname__} ",
            f"def {fun.__name__}(")]
        places = [place for place in places if place >= 0]
        if places:
            found.append((min(places), fun.__qualname__))
    where = f"in {min(found)[1]}: " if found else ""
    untyped = re.search(r"Untyped global name '([^']+)'", text)
    if untyped:
        return (f"numba cannot compile it: {where}{untyped.group(1)!r} has "
                f"no numba type (a helper function: mark it with "
                f"nac.jitable; data: pass it as a parameter, in p)")
    first = text.strip().splitlines()[0] if text.strip() else type(
        error).__name__
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    detail = next((line for line in lines[1:] if 'nopython' not in line),
                  '')
    return f"numba cannot compile it: {where}{first} {detail}"[:400]


class CompiledRates:
    """A fused loop's right-hand side and outputs on the compiled path.

    What the compiled code flags (a fault, a non-finite rate) is handed to
    the Python plan at the same point, which raises, warns or returns as
    the Python path does.  The first evaluation after new parameters is
    checked against the Python plan: a disagreement beyond rounding turns
    the compiled path off with a `CompiledPathWarning` (it would be a bug
    here, not the user's).
    """

    def __init__(self, fused, loop):
        self.fused, self.loop = fused, loop
        self.data, self.checked = None, False

    def repack(self):
        self.data, self.checked = None, False

    def packed(self):
        if self.data is None:
            self.data = self.loop.pack()
        return self.data

    def check(self, t, x, u, choice=None):
        """The Python plan against the compiled code at one point: False
        (and a warning) if they disagree.  `choice` is the caller's
        ``compiled=``: True raises where numba refuses the loop."""
        python = np.asarray(self.fused._plan.update(t, x, u), dtype=float)
        fault = np.zeros(1)     # per call: threads may share the loop
        try:
            compiled, _ = self.loop.rates(t, x, u, self.packed(), fault, True)
        except numba.core.errors.NumbaError as error:
            reason = self.fused._fast_rates = NotCompilable(
                _numba_reason(error, self.loop.functions))
            if choice:
                raise ct.ControlArgument(
                    f"compiled: {self.fused.name} has no compiled path: "
                    f"{reason}") from None
            warnings.warn(f"{self.fused.name} runs on the Python path: "
                          f"{reason}", CompiledPathWarning, stacklevel=4)
            return False
        flagged = fault[0] != 0.0
        scale = 1e-9 * (1.0 + np.abs(python))
        if flagged or np.any(np.abs(compiled - python) > scale):
            worst = int(np.argmax(np.abs(compiled - python) - scale))
            warnings.warn(
                f"{self.fused.name}: the compiled loop disagrees with the "
                f"Python path at t = {t:.6g} (state "
                f"{self.fused.state_labels[worst]!r}'s rate "
                f"{compiled[worst]:.17g} against {python[worst]:.17g}); "
                f"running the Python path (please report this)",
                CompiledPathWarning, stacklevel=4)
            self.fused._fast_rates = NotCompilable("it disagreed with the "
                                                   "Python path")
            return False
        self.checked = True
        return True

    def rates(self, t, x, u):
        fault = np.zeros(1)
        dx, _ = self.loop.rates(t, x, u, self.packed(), fault, True)
        if fault[0] != 0.0 or not np.all(np.isfinite(dx)):
            return self.fused._plan.update(t, x, u)
        return dx

    def outputs(self, t, x, u):
        fault = np.zeros(1)
        _, y = self.loop.rates(t, x, u, self.packed(), fault, False)
        if fault[0] != 0.0 or not np.all(np.isfinite(y)):
            return self.fused._plan.output(t, x, u)
        return y


def compiled_rates(fused, choice=None, notice=None):
    """The fused loop's `CompiledRates`, or None for the Python path.

    `choice` is the user's ``compiled=``: None, compiled where it can
    be; True, raise `ct.ControlArgument` where it cannot; False, never.
    `notice` names the caller: falling back is then announced, once per
    system, with a `CompiledPathWarning` naming the cause.
    """
    if choice is False:
        return None
    fast = fused.__dict__.get('_fast_rates')
    if fast is None:
        try:
            fast = CompiledRates(fused, compiled_loop(fused))
        except NotCompilable as reason:
            fast = reason
        fused._fast_rates = fast
    if isinstance(fast, CompiledRates):
        return fast
    if choice:
        raise ct.ControlArgument(
            f"compiled: {fused.name} has no compiled path: {fast}")
    if notice is not None and not fused.__dict__.get('_noticed'):
        fused._noticed = True
        warnings.warn(f"{notice}: {fused.name} runs on the Python path: "
                      f"{fast}", CompiledPathWarning, stacklevel=3)
    return None
