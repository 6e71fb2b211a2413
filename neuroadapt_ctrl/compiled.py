"""A fused loop compiled whole: every block, the wiring and RK4 in numba.

`fuse` orders a loop's blocks once; here that order becomes the source of
one function, ``evaluate(t, x, u, data, fault)``, which calls each block's
*compiled form* in turn, and of a fixed-step RK4 driver around it, both
compiled by numba.  A block's compiled form is a function ``(t, x, u,
data)`` numba compiles, calling the same kernels (`_kernels`) as the
block's Python function, and ``pack(params) -> data``, the block's
parameters as numbers, read once per simulation.  Forms come from the
block's functions by the rules below (one per kind of library block and
wrapper, and `compilable` user functions); a block without one is named
by `NotCompilable`.

Faults: what the Python path raises or warns about (a failed solve, a
non-finite value from a block) is not raised in compiled code.  A form
that can fault sets ``fault[0]``; the driver stops at the first fault or
non-finite rate and reports the point, and the Python path is evaluated
there, so the error raised is the Python path's own (the solve history
the messages read is shared, see `SolveHistory`).
"""


import numpy as np
import control as ct

from . import _kernels
from ._kernels import numba
from ._memo import _Memo
from ._signals import no_states
from .compilable import ArrayFunction, jit
from .solver import MAX_CONDITION

__all__ = ['NotCompilable', 'CompiledPathWarning']


class NotCompilable(Exception):
    """A block (or a function of it) has no compiled form; says why."""


class CompiledPathWarning(UserWarning):
    """A loop runs on the Python path: the block named has no compiled
    form (see the guide, "Compiled simulation")."""


def _jit(fun):
    return numba.njit(fun) if numba is not None else fun


class Form:
    """A compiled form: ``fun(t, x, u, data[, fault])`` and ``pack(params)``."""

    def __init__(self, fun, pack, faults=False):
        self.fun, self.pack, self.faults = fun, pack, faults


_RULES = {}
_CLOSURES = {}


def _rule(*types):
    def register(rule):
        for kind in types:
            _RULES[kind] = rule
        return rule
    return register


def _closure(key, make):
    """``make()`` once per key: loops built alike share compiled code."""
    made = _CLOSURES.get(key)
    if made is None:
        made = _CLOSURES[key] = _jit(make())
    return made


def form(fun, what):
    """The compiled form of a block function, or `NotCompilable`."""
    for kind in type(fun).__mro__:
        rule = _RULES.get(kind)
        if rule is not None:
            return rule(fun, what)
    name = getattr(fun, '__qualname__', type(fun).__qualname__)
    raise NotCompilable(
        f"its {what} {name} is a Python function (make it numba-compilable "
        f"with nac.compilable / nac.compilable_system)")


def _then(pack, mapping):
    """``params -> pack(mapping(params))``."""
    return lambda params: pack(mapping(params))


# --- wrappers and user functions ---------------------------------------------

@_rule(ArrayFunction)
def _array_function(fun, what):
    return Form(jit(fun.fun), fun.vector)


@_rule(_Memo)
def _memo(fun, what):
    return form(fun.fun, what)


def _register_wrappers():
    from .loop import _UserFunction
    from .model import _Constant, _ControlMap, _Drift, _KnownModel, _Reading

    @_rule(_UserFunction)
    def _user_function(fun, what):
        inner = form(fun.fun, what)
        if fun.local is None:
            return inner
        return Form(inner.fun, _then(inner.pack, fun.local), inner.faults)

    @_rule(_KnownModel)
    def _known_model(fun, what):
        inner = form(fun.updfcn, what)
        return Form(inner.fun, _then(inner.pack, fun.merged))

    @_rule(_Reading)
    def _reading(fun, what):
        inner = form(fun.fun, what)
        return Form(inner.fun, _then(inner.pack, fun.mapping))

    @_rule(_Drift)
    def _drift(fun, what):
        f, m = form(fun.f, what), fun.zero.size

        def make():
            model = f.fun

            def drift(t, x, data):
                return model(t, x, np.zeros(m), data)
            return drift
        return Form(_closure(('drift', f.fun, m), make), f.pack)

    @_rule(_Constant)
    def _constant(fun, what):
        matrix = np.ascontiguousarray(fun.matrix, dtype=float)
        return Form(_constant_value, lambda params: matrix)

    @_rule(_ControlMap)
    def _control_map(fun, what):
        f = form(fun.f, what)
        steps, eps = np.asarray(fun.steps, dtype=float), float(fun.eps)

        def make():
            model, difference = f.fun, _kernels.compiled.central_difference

            def control_map(t, x, data):
                return difference(model, t, x, data[1], data[2], data[0])
            return control_map
        return Form(_closure(('g0', f.fun), make),
                    lambda params: (f.pack(params), steps, eps))


@_jit
def _constant_value(t, x, data):
    return data


def control_map_form(split):
    """``G(t, x, data) = [g0(X) C(X)]`` of a split, compiled."""
    g0 = form(split.g0, 'g0')
    n, m, ns = split.nstates, split.ninputs, split.nslack
    if not ns:
        return g0
    C = form(split.slack, 'slack matrix')

    def make():
        g0f, Cf = g0.fun, C.fun

        def control_map(t, x, data):
            G = np.empty((n, m + ns))
            G[:, :m] = g0f(t, x, data[0])
            G[:, m:] = Cf(t, x, data[1])
            return G
        return control_map
    return Form(_closure(('G', g0.fun, C.fun, n, m, ns), make),
                lambda params: (g0.pack(params), C.pack(params)))


# --- the library's blocks ----------------------------------------------------

def _register_blocks():
    from .adaptive_law import _WeightUpdate
    from .approximate import _ApproximateUpdate
    from .controller import _Solve
    from .nominal import INPUT_MAPS, _DynamicInversion, _StateFeedback
    from .reference import _Reference, _Sinusoid

    @_rule(_Solve)
    def _solve(fun, what):
        if fun.lp is not None:
            raise NotCompilable("its 'lp' allocation runs scipy's linprog")
        if fun.keep_residual:
            raise NotCompilable("keep_residual=True evaluates the known "
                                "model inside the solve")
        if fun.kernels is not _kernels.compiled:
            raise NotCompilable("it runs on the uncompiled kernels "
                                "(compiled=False, or a factor without code)")
        fstar = form(fun.nominal_rhs, 'nominal model')
        f0 = form(fun.split.f0, 'drift f0')
        if fun.constant_G is not None:
            G = Form(_constant_value, lambda params: fun.constant_G)
        else:
            G = control_map_form(fun.split)
        n, m, ns, newton = fun.n, fun.m, fun.ns, bool(fun.newton)
        layout, tables, winv, Ginv = fun.layout, fun.tables, fun.winv, fun.Ginv

        def make():
            model, drift, control_map = fstar.fun, f0.fun, G.fun
            solve, unsolved = _kernels.compiled.solve, _kernels.compiled.unsolved

            def output(t, _, u, data):
                (pf, p0, pG, K, tol, maxiter, Ginv, winv, layout,
                 tables) = data
                if not np.all(np.isfinite(u)):
                    return unsolved(u, n, m, m + ns)
                x = u[:n]
                return solve(u, model(t, u[2 * n:3 * n], u[3 * n:3 * n + m],
                                      pf),
                             drift(t, x, p0), control_map(t, x, pG), Ginv,
                             winv, K, tol, maxiter, newton, MAX_CONDITION, m,
                             layout, tables, None, None, None)
            return output

        def pack(params):
            p = fun.parse(params)
            return (fstar.pack(p['nominal']), f0.pack(params), G.pack(params),
                    p['K'], float(p['tol']), int(p['maxiter']), Ginv, winv,
                    layout, tables)
        key = ('solve', fstar.fun, f0.fun, G.fun, n, m, ns, newton)
        return Form(_closure(key, make), pack)

    @_rule(_ApproximateUpdate)
    def _approximate(fun, what):
        if fun.keep_residual:
            raise NotCompilable("keep_residual=True evaluates the full "
                                "known model")
        split = fun.split
        f0, G = form(split.f0, 'drift f0'), control_map_form(split)
        n, m, ns = split.nstates, split.ninputs, split.nslack
        stops = {'raise': 2, 'warn': 1, 'ignore': 0}[fun.on_failure]
        history = fun.history

        def make():
            drift, control_map = f0.fun, G.fun
            rate, record = _kernels.compiled.approximate_rate, \
                _kernels.compiled.record_solve
            CONVERGED, NONFINITE = _kernels.CONVERGED, _kernels.NONFINITE
            status_at = 2 * n + m + ns

            def update(t, xa, inputs, data, fault):
                p0, pG, meta, times, states, residuals, first = data
                x = inputs[:n]
                status = inputs[status_at]
                if status != CONVERGED:
                    if status == NONFINITE or stops:
                        fault[0] = 1.0      # the Python path raises or warns
                elif t != meta[1]:
                    record(meta, times, states, residuals, first, t, x,
                           inputs[status_at + 1])
                return rate(drift(t, x, p0), control_map(t, x, pG),
                            inputs[n:n + m + ns], inputs[n + m + ns:status_at],
                            x, xa)
            return update
        key = ('approximate', f0.fun, G.fun, n, m, ns, stops)
        return Form(_closure(key, make),
                    lambda params: (f0.pack(params), G.pack(params),
                                    *history.arrays()), faults=True)

    @_rule(_WeightUpdate)
    def _weight_update(fun, what):
        if fun.kernels is not _kernels.compiled:
            raise NotCompilable("it runs on the uncompiled kernels "
                                "(compiled=False, or a factor without code)")
        n, ni, enable = fun.ix.stop, fun.iv.stop, fun.enable
        has_enable = enable is not None

        def make():
            rates = _kernels.compiled.weight_rates

            def update(t, W, inputs, data, fault):
                gamma, sigma, options, layout, tables = data
                adapt = 1.0
                if has_enable:
                    adapt = inputs[ni]
                    if not 0.0 <= adapt <= 1.0:
                        fault[0] = 1.0      # the Python path raises
                    if adapt == 0.0:
                        return np.zeros(W.size)
                x = inputs[:n]
                emod, dead_zone, bound, tolerance = options
                dW = rates(x, inputs[2 * n:ni], W, x - inputs[n:2 * n], gamma,
                           sigma, emod, dead_zone, bound, tolerance, layout,
                           tables, None)
                return dW * adapt if adapt != 1.0 else dW
            return update

        def pack(params):
            gamma, sigma = fun.gains(params)
            return (gamma, sigma, tuple(fun.options), fun.layout, fun.tables)
        return Form(_closure(('law', n, ni, has_enable), make), pack,
                    faults=True)

    @_rule(_StateFeedback)
    def _state_feedback(fun, what):
        ueq = np.asarray(fun.ueq, dtype=float).reshape(-1)
        gain = np.ascontiguousarray(fun.gain, dtype=float)
        xeq = np.asarray(fun.xeq, dtype=float).reshape(-1) * np.ones(
            gain.shape[1])
        return Form(_state_feedback_form, lambda params: (ueq, gain, xeq))

    @_rule(_DynamicInversion)
    def _dynamic_inversion(fun, what):
        if fun.input_map is not INPUT_MAPS['tanh']:
            raise NotCompilable(
                "only input_map='tanh' has a compiled form (its Newton "
                "solve and user maps call Python)")
        rows = form(fun.velocity_rows.rhs, 'nominal model')
        n, m = fun.n, fun.m
        u_zero = np.asarray(fun.u_zero, dtype=float)
        probes = np.array(fun.u_probes, dtype=float)
        pos, vel = np.asarray(fun.pos), np.asarray(fun.vel)

        def make():
            model = rows.fun
            demand, inverse = _kernels.compiled.tracking_demand, \
                _kernels.compiled.affine_inverse

            def output(t, _, inputs, data):
                (p, Kp, Kd, pos, vel, u_zero, probes, probe, limit) = data
                x = inputs[:n]
                desired = demand(x, inputs[n:n + m], inputs[n + m:n + 2 * m],
                                 inputs[n + 2 * m:n + 3 * m], pos, vel, Kp, Kd)
                q = model(t, x, u_zero, p)[vel]
                B = np.empty((m, m))
                for k in range(m):
                    B[:, k] = (model(t, x, probes[k], p)[vel] - q) / probe
                w, clipped = inverse(q, B, desired, limit, MAX_CONDITION)
                u = np.arctanh(w)
                out = np.empty(m + 2)
                out[:m] = u
                out[m] = clipped
                out[m + 1] = np.max(np.abs(model(t, x, u, p)[vel] - desired))
                return out
            return output

        def pack(params):
            return (rows.pack(fun.merged(params)), fun.Kp, fun.Kd, pos, vel,
                    u_zero, probes, float(fun.probe), float(fun.limit))
        return Form(_closure(('di', rows.fun, n, m), make), pack)

    @_rule(_Reference)
    def _reference(fun, what):
        parts = (fun.r, fun.rdot, fun.rddot)
        if not all(isinstance(part, _Sinusoid) and part.order == order
                   for order, part in enumerate(parts)):
            raise NotCompilable("only create_sinusoid_reference has a "
                                "compiled form (r(t) is a Python function)")
        amplitude = np.asarray(fun.r.amplitude, dtype=float) * np.ones(
            fun.size)
        omega = float(fun.r.omega)
        return Form(_sinusoid_form, lambda params: (amplitude, omega))


@_jit
def _state_feedback_form(t, x, u, data):
    ueq, gain, xeq = data
    return _kernels.state_feedback(ueq, gain, u, xeq)


@_jit
def _sinusoid_form(t, x, u, data):
    amplitude, omega = data
    size = amplitude.size
    out = np.empty(3 * size)
    for order in range(3):
        for k in range(size):
            out[order * size + k] = _kernels.sinusoid(
                amplitude[k], omega, order, t)
    return out


@_jit
def _linear_form(t, x, u, data):
    M, N = data
    return _kernels.matvec(M, x) + _kernels.matvec(N, u)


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
    if isinstance(block, ct.StateSpace):
        A, B, C, D = (np.ascontiguousarray(M, dtype=float)
                      for M in (block.A, block.B, block.C, block.D))
        return (Form(_linear_form, lambda params: (C, D)),
                Form(_linear_form, lambda params: (A, B))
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


# --- the loop: its wiring as source, and the RK4 driver ------------------------

def _gather_code(gather, var, name, namespace):
    """Source of ``gather(var)`` (see `fused._gather`)."""
    from .fused import _Product, _Slice, _Take, _Zeros
    if isinstance(gather, _Slice):
        return f"{var}[{gather.first}:{gather.last}].copy()"
    if isinstance(gather, _Take):
        namespace[name] = np.asarray(gather.cols, dtype=np.int64)
        return f"{var}[{name}]"
    if isinstance(gather, _Zeros):
        return f"np.zeros({gather.zeros.size})"
    if isinstance(gather, _Product):
        namespace[name] = np.ascontiguousarray(gather.sparse.toarray(),
                                               dtype=float)
        return f"matvec({name}, {var})"
    raise NotCompilable(f"no source for the connection {gather!r}")


def _inputs_code(entry, tag, namespace):
    _, _, _, from_outputs, from_inputs = entry
    code = _gather_code(from_outputs, 'y', f'Y{tag}', namespace)
    if from_inputs is not None:
        code += " + " + _gather_code(from_inputs, 'u', f'U{tag}', namespace)
    return code


_DRIVER = '''
def interpolate(T, U, t):
    """U at t, as simulate's _Interpolation (python-control's ufun)."""
    last = T.size - 1
    i = min(max(np.searchsorted(T, t), 1), last)
    s = (t - T[i - 1]) / (T[i] - T[i - 1])
    return U[:, i - 1] * (1.0 - s) + U[:, i] * s


def run_rk4(T, U, x0, t_eval, h, data, fault):
    """Fixed-step RK4 as nac.RK4 steps and simulate samples it.

    Returns (states, outputs, sampled, code, t_fail, x_fail): code 0 ran
    to the end; 1 a fault or a non-finite rate at (t_fail, x_fail): the
    Python path decides; 2 a non-finite stage state in the step from
    t_fail (RK4's own failure).
    """
    n, nt = x0.size, t_eval.size
    states = np.zeros((n, nt))
    outputs = np.zeros((NOUTPUTS, nt))
    t0, t_bound = T[0], T[-1]
    t, y = t0, x0.copy()
    f, out = rates(t, y, interpolate(T, U, t), data, fault)
    if fault[0] != 0.0 or not np.all(np.isfinite(f)):
        return states, outputs, 0, 1, t, y
    first, count = 0, 0
    while t < t_bound:
        count += 1
        t_new = t0 + count * h
        if t_new > t_bound:
            t_new = t_bound
        step = t_new - t
        k = np.zeros((3, n))
        stage = y
        for j in range(3):
            tau = t + (step if j == 2 else step / 2)
            stage = y + (step if j == 2 else step / 2) * (f if j == 0 else k[j - 1])
            if not np.all(np.isfinite(stage)):
                return states, outputs, first, 2, t, y
            kj, _ = rates(tau, stage, interpolate(T, U, tau), data, fault)
            k[j] = kj
            if fault[0] != 0.0 or not np.all(np.isfinite(kj)):
                return states, outputs, first, 1, tau, stage
        y_new = y + step / 6 * (f + 2 * k[0] + 2 * k[1] + k[2])
        if not np.all(np.isfinite(y_new)):
            return states, outputs, first, 2, t, y
        f_new, out = rates(t_new, y_new, interpolate(T, U, t_new), data, fault)
        if fault[0] != 0.0 or not np.all(np.isfinite(f_new)):
            return states, outputs, first, 1, t_new, y_new
        last = np.searchsorted(t_eval, t_new, side='right')
        for i in range(first, last):
            if t_eval[i] == t_new:
                states[:, i] = y_new
                outputs[:, i] = out
                continue
            s = (t_eval[i] - t) / step
            h00 = (1 + 2 * s) * (1 - s) ** 2
            h10 = s * (1 - s) ** 2
            h01 = s ** 2 * (3 - 2 * s)
            h11 = s ** 2 * (s - 1)
            states[:, i] = (y * h00 + step * f * h10 + y_new * h01
                            + step * f_new * h11)
            outputs[:, i] = evaluated(t_eval[i], states[:, i],
                                      interpolate(T, U, t_eval[i]), data, fault)
        first = last
        t, y, f = t_new, y_new, f_new
    return states, outputs, first, 0, t, y
'''


def _source(plan, namespace):
    """The source of ``evaluate``, ``rates`` and ``outputs`` for a fused
    plan, with the forms it calls (``F<k>`` in `namespace`, ``data[k]``)."""
    forms, per_block = [], {}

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
        namespace[f"F{k}"] = found.fun
        fault = ", fault" if found.faults else ""
        return (f"F{k}(t, x[{xs.start}:{xs.stop}].copy(), {inputs}, "
                f"data[{k}]{fault})")

    lines = ["def evaluate(t, x, u, data, fault):",
             f"    y = np.zeros({plan.y.size})"]
    for ys, xs in plan.state_outputs:
        lines.append(f"    y[{ys.start}:{ys.stop}] = x[{xs.start}:{xs.stop}]")
    for entry in plan.sources:
        lines.append(f"    y[{entry[2].start}:{entry[2].stop}] = "
                     + call(entry, 'out', f"np.zeros({entry[0].ninputs})"))
    for group, loops in plan.ordered:
        if loops:
            raise NotCompilable(
                f"blocks {[e[0].name for e in group]} read each other (an "
                f"algebraic loop the Python path settles by iteration)")
        entry = group[0]
        inputs = _inputs_code(entry, len(forms), namespace)
        lines.append(f"    y[{entry[2].start}:{entry[2].stop}] = "
                     + call(entry, 'out', inputs))
    lines.append("    return y")
    lines += ["", "", "def rates(t, x, u, data, fault):",
              "    y = evaluate(t, x, u, data, fault)",
              f"    dx = np.empty({plan.nstates})"]
    for entry in plan.stateful:
        xs = entry[1]
        inputs = _inputs_code(entry, len(forms), namespace)
        lines.append(f"    dx[{xs.start}:{xs.stop}] = "
                     + call(entry, 'upd', inputs))
    out = _gather_code(plan.output_map, 'y', 'OUT', namespace)
    lines.append(f"    return dx, {out}")
    lines += ["", "", "def evaluated(t, x, u, data, fault):",
              "    y = evaluate(t, x, u, data, fault)",
              f"    return {out}"]
    namespace['NOUTPUTS'] = plan.output_map(plan.y).size
    return "\n".join(lines) + "\n" + _DRIVER, forms


class CompiledLoop:
    """A fused loop's compiled functions (see the module docstring).

    Parameters
    ----------
    fused : FusedSystem
        The loop; every block must have a compiled form, else
        `NotCompilable` names the first that has none.
    """

    def __init__(self, fused):
        namespace = {'np': np, 'matvec': _kernels.compiled.matvec}
        source, self.forms = _source(fused._plan, namespace)
        self.source = source
        exec(compile(source, f"<compiled loop {fused.name}>", 'exec'),
             namespace)
        for name in ('interpolate', 'evaluate', 'rates', 'evaluated',
                     'run_rk4'):
            namespace[name] = _jit(namespace[name])
        self.rates, self.outputs = namespace['rates'], namespace['evaluated']
        self.run_rk4 = namespace['run_rk4']
        self.fault = np.zeros(1)

    def pack(self):
        """Every form's data, from its block's current parameters."""
        return tuple(found.pack(block._current_params)
                     for found, block in self.forms)


def compiled_loop(fused):
    """The fused loop's `CompiledLoop`, built once (None when it has none:
    numba missing, or a block without a compiled form, `NotCompilable`)."""
    loop = getattr(fused, '_compiled', None)
    if loop is None:
        if numba is None:
            raise NotCompilable("numba is not installed (pip install "
                                "neuroadapt_ctrl[fast])")
        loop = fused._compiled = CompiledLoop(fused)
    return loop
