"""Integration drivers of the compiled loop, written once as Python.

A driver takes the loop's ``rates(t, x, u, data, fault, updates) -> (dx,
y)`` (``updates`` False: the outputs are wanted, the rates may be zero)
and integrates from ``x0`` over the times ``T`` of the inputs ``U``,
sampling states and outputs at ``t_eval``.  Each returns ``(states,
outputs, sampled, code, t_fail, x_fail)``: code 0 ran to the end; 1 a
fault the compiled code flagged, or a non-finite rate, at ``(t_fail,
x_fail)`` (the Python path decides there: it raises, warns or goes on as
it would); 2 the method's own failure after ``t_fail`` (RK4: a non-finite
stage; Dormand-Prince: a step below scipy's minimum).

Run as they are, with a Python ``rates``, they are the reference the
tests hold the compiled ones to.  `compiled` holds the same functions
compiled by numba, calling each other's twins: a loop hands them its
compiled ``rates`` as a function pointer (numba's first-class functions,
see `neuroadapt_ctrl.compiled`), so they are compiled once per machine and
kind of loop data, and never link a loop's code into their own (which
had cost a new loop a second optimisation of all of it).
"""

import types

import numpy as np
from scipy.integrate._ivp.rk import RK45, SAFETY, MIN_FACTOR, MAX_FACTOR

from ._kernels import (kernel as _kernel, finite, matvec, numba, primitive,
                       put, put_column)

__all__ = []


def helper(fun):
    """A driver's helper: compiled with numba where it is installed."""
    return _kernel(fun, twin=False)

#: scipy's RK45 tableau, its own arrays (contiguous, for the compiled loops)
C = np.ascontiguousarray(RK45.C, dtype=float)
A = np.ascontiguousarray(RK45.A, dtype=float)
B = np.ascontiguousarray(RK45.B, dtype=float)
E = np.ascontiguousarray(RK45.E, dtype=float)
P = np.ascontiguousarray(RK45.P, dtype=float)
STAGES = RK45.n_stages
#: scipy's step-size exponent, -1 / (error estimator order + 1)
EXPONENT = -1.0 / (RK45.error_estimator_order + 1)


@helper
def interval(T, t):
    """``(i, s)``: t lies in ``[T[i-1], T[i]]`` at the fraction `s` (the
    first and last intervals extended beyond the ends)."""
    i = min(max(np.searchsorted(T, t), 1), T.size - 1)
    return i, (t - T[i - 1]) / (T[i] - T[i - 1])


def _interpolate_loops(T, U, t):
    i, s = interval(T, t)
    out = np.empty(U.shape[0])
    for k in range(U.shape[0]):
        out[k] = U[k, i - 1] * (1.0 - s) + U[k, i] * s
    return out


@primitive(_interpolate_loops)
def interpolate(T, U, t):
    """U at t, linear between the times T: python-control's ``ufun``
    (clipped to the first and last intervals)."""
    i, s = interval(T, t)
    return U[:, i - 1] * (1.0 - s) + U[:, i] * s


def _rk4_stage_loops(out, y, a, k):
    for i in range(y.size):
        out[i] = y[i] + a * k[i]
        if not np.isfinite(out[i]):
            return False
    return True


@primitive(_rk4_stage_loops)
def rk4_stage(out, y, a, k):
    """``out = y + a k``, an RK4 stage's state; whether it is finite."""
    np.add(y, a * k, out=out)
    return finite(out)


@helper
def reached(t_eval, first, t):
    """``np.searchsorted(t_eval, t, side='right')`` for sorted `t_eval`
    whose entries before `first` are at most `t`: the samples a step to
    `t` has passed (a loop, not numpy's, which numba compiles anew in
    every process)."""
    last = first
    while last < t_eval.size and t_eval[last] <= t:
        last += 1
    return last


@helper
def rk4_combine(y, h, f, k2, k3, k4):
    """``y + h / 6 (f + 2 k2 + 2 k3 + k4)``: the classical RK4 step."""
    return y + h / 6 * (f + 2 * k2 + 2 * k3 + k4)


@helper
def hermite(y_old, f_old, y_new, f_new, h, s):
    """Cubic Hermite interpolation on a step of length `h` at ``s`` in [0,
    1] from its ends' states and rates (`s` and the vectors may broadcast:
    states as columns, ``s`` a row)."""
    h00 = (1 + 2 * s) * (1 - s) ** 2
    h10 = s * (1 - s) ** 2
    h01 = s ** 2 * (3 - 2 * s)
    h11 = s ** 2 * (s - 1)
    return y_old * h00 + h * (f_old * h10) + y_new * h01 + h * (f_new * h11)


def held_rk4(rate, t, x, u, params, dt, substeps):
    """One sample of ``x' = rate(t, x, u, params)`` with `u` held: `substeps`
    classical RK4 steps (`rk4_stage`, `rk4_combine`); NaN where a stage or
    a step is not finite (the loop's blocks then name the divergence)."""
    h = dt / substeps
    y = x.copy()
    for k in range(substeps):
        tk = t + k * h
        f = rate(tk, y, u, params)
        stage = np.empty(y.size)
        if not rk4_stage(stage, y, h / 2, f):
            return np.full(y.size, np.nan)
        k2 = rate(tk + h / 2, stage, u, params)
        stage = np.empty(y.size)
        if not rk4_stage(stage, y, h / 2, k2):
            return np.full(y.size, np.nan)
        k3 = rate(tk + h / 2, stage, u, params)
        stage = np.empty(y.size)
        if not rk4_stage(stage, y, h, k3):
            return np.full(y.size, np.nan)
        y = rk4_combine(y, h, f, k2, k3, rate(tk + h, stage, u, params))
        if not finite(y):
            return np.full(y.size, np.nan)
    return y


def run_sampled(rates, T, U, x0, data, fault):
    """A sampled loop as python-control steps it: at each time of `T` (a
    grid of its period) the outputs and the next state from the inputs
    there, ``U[:, k]``; the same return as `run_rk4` (code 1: a fault or
    a non-finite next state at ``T[k]``, the state there)."""
    n, nt = x0.size, T.size
    full = nt >= 0              # not a literal: one compilation of rates
    states = np.zeros((n, nt))
    x = x0.copy()
    x_next, out = rates(T[0], x, U[:, 0].copy(), data, fault, full)
    outputs = np.zeros((out.size, nt))
    for k in range(nt):
        if k:
            x_next, out = rates(T[k], x, U[:, k].copy(), data, fault, full)
        put_column(states, k, x)
        put_column(outputs, k, out)
        if fault[0] != 0.0 or not finite(x_next):
            return states, outputs, k, 1, T[k], x
        x = x_next
    return states, outputs, nt, 0, T[-1], x


def sample(rates, T, U, states, outputs, i, t, x, data, fault, only):
    """Sample `i` of a run: the state `x` at `t` and the outputs there."""
    put_column(states, i, x)
    _, out = rates(t, x, interpolate(T, U, t), data, fault, only)
    put_column(outputs, i, out)


def run_rk4(rates, T, U, x0, t_eval, h, data, fault):
    """Fixed-step RK4 as `nac.RK4` steps (on ``T[0] + k h``, the last step
    shortened to end at ``T[-1]``) and as `simulate` samples it: the step's
    end where a sample time is one, else `hermite`."""
    n, nt = x0.size, t_eval.size
    full, only = nt >= 0, nt < 0     # not literals: one compilation of rates
    states = np.zeros((n, nt))
    t0, t_bound = T[0], T[-1]
    t, y = t0, x0.copy()
    f, out = rates(t, y, interpolate(T, U, t), data, fault, full)
    outputs = np.zeros((out.size, nt))
    if fault[0] != 0.0 or not finite(f):
        return states, outputs, 0, 1, t, y
    first, count = 0, 0
    k = np.empty((3, n))
    stage = np.empty(n)
    while t < t_bound:
        count += 1
        t_new = min(t0 + count * h, t_bound)
        step = t_new - t
        for j in range(3):
            a = step if j == 2 else step / 2
            if not rk4_stage(stage, y, a, f if j == 0 else k[j - 1]):
                return states, outputs, first, 2, t, y
            kj, _ = rates(t + a, stage, interpolate(T, U, t + a), data, fault,
                          full)
            put(k[j], 0, kj)
            if fault[0] != 0.0 or not finite(kj):
                return states, outputs, first, 1, t + a, stage.copy()
        y_new = rk4_combine(y, step, f, k[0], k[1], k[2])
        if not finite(y_new):
            return states, outputs, first, 2, t, y
        f_new, out = rates(t_new, y_new, interpolate(T, U, t_new), data, fault,
                           full)
        if fault[0] != 0.0 or not finite(f_new):
            return states, outputs, first, 1, t_new, y_new
        last = reached(t_eval, first, t_new)
        for i in range(first, last):
            if t_eval[i] == t_new:
                put_column(states, i, y_new)
                put_column(outputs, i, out)
                continue
            sample(rates, T, U, states, outputs, i, t_eval[i],
                   hermite(y, f, y_new, f_new, step, (t_eval[i] - t) / step),
                   data, fault, only)
        first = last
        t, y, f = t_new, y_new, f_new
    return states, outputs, first, 0, t, y


def _stages_loops(K, w, count):
    out = np.zeros(K.shape[1])
    for i in range(count):
        for j in range(K.shape[1]):
            out[j] += K[i, j] * w[i]
    return out


@primitive(_stages_loops)
def stages(K, w, count):
    """``K[:count].T @ w[:count]``: stages combined as scipy combines them."""
    return np.dot(K[:count].T, w[:count])


def _rms_loops(v, scale):
    acc = 0.0
    for i in range(v.size):
        q = v[i] / scale[i]
        acc += q * q
    return np.sqrt(acc) / v.size ** 0.5


@primitive(_rms_loops)
def rms(v, scale):
    """scipy's norm of ``v / scale``: ``||v / scale||_2 / sqrt(n)``."""
    return np.linalg.norm(v / scale) / v.size ** 0.5


@helper
def dense(K, P, h, y_old, x):
    """scipy's RK45 dense output at ``t_old + x h``: ``y_old + h K^T P [x,
    x^2, ...]``.  scipy forms ``Q = K^T P`` (n by 4) once per step; here
    the stages are weighted by ``P [x, ...]`` (7 numbers) at each sample,
    a quarter of the work for a sample or two per step; the same sum, in
    another order (rounding)."""
    powers = np.cumprod(np.full(P.shape[1], x))
    return y_old + h * stages(K, matvec(P, powers), K.shape[0])


@helper
def error_scale(y, y_new, rtol, atol):
    """``atol + max(|y|, |y_new|) rtol``, scipy's error scale (`atol` a
    vector)."""
    return atol + np.maximum(np.abs(y), np.abs(y_new)) * rtol


def initial_step(rates, T, U, t0, y0, f0, data, fault, full, rtol, atol):
    """scipy's ``select_initial_step`` for RK45 (Hairer, Norsett and Wanner,
    sec. II.4), no maximum step; a NaN step when the probe's rate is
    flagged."""
    interval = T[-1] - t0
    scale = error_scale(y0, y0, rtol, atol)
    d0, d1 = rms(y0, scale), rms(f0, scale)
    h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
    h0 = min(h0, interval)
    f1, _ = rates(t0 + h0, y0 + h0 * f0, interpolate(T, U, t0 + h0), data,
                  fault, full)
    if fault[0] != 0.0 or not finite(f1):
        return np.nan
    d2 = rms(f1 - f0, scale) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** -EXPONENT
    return min(100 * h0, h1, interval)


def run_dopri(rates, T, U, x0, t_eval, rtol, atol, data, fault):
    """Dormand-Prince 5(4), step for step as scipy's RK45 (no maximum
    step, no first step given) and sampled as `solve_ivp` samples it: by
    RK45's dense output at the times of `t_eval` within each step.
    `atol` is a vector (one per state)."""
    n, nt = x0.size, t_eval.size
    full, only = nt >= 0, nt < 0     # not literals: one compilation of rates
    states = np.zeros((n, nt))
    t_bound = T[-1]
    t, y = T[0], x0.copy()
    f, out = rates(t, y, interpolate(T, U, t), data, fault, full)
    outputs = np.zeros((out.size, nt))
    if fault[0] != 0.0 or not finite(f):
        return states, outputs, 0, 1, t, y
    h_abs = initial_step(rates, T, U, t, y, f, data, fault, full, rtol, atol)
    if np.isnan(h_abs):
        return states, outputs, 0, 1, t, y
    K = np.empty((STAGES + 1, n))
    first = 0
    while t < t_bound:
        min_step = 10 * abs(np.nextafter(t, np.inf) - t)
        if h_abs < min_step:
            h_abs = min_step
        accepted, rejected = False, False
        while not accepted:
            if h_abs < min_step:
                return states, outputs, first, 2, t, y
            t_new = min(t + h_abs, t_bound)
            h = t_new - t
            h_abs = abs(h)
            put(K[0], 0, f)
            for s in range(1, STAGES):
                stage = y + stages(K, A[s], s) * h
                k, _ = rates(t + C[s] * h, stage,
                             interpolate(T, U, t + C[s] * h), data, fault,
                             full)
                put(K[s], 0, k)
                if fault[0] != 0.0 or not finite(K[s]):
                    return states, outputs, first, 1, t + C[s] * h, stage
            y_new = y + h * stages(K, B, STAGES)
            f_new, _ = rates(t + h, y_new, interpolate(T, U, t + h), data,
                             fault, full)
            if fault[0] != 0.0 or not finite(f_new):
                return states, outputs, first, 1, t + h, y_new
            put(K[STAGES], 0, f_new)
            scale = error_scale(y, y_new, rtol, atol)
            error = rms(stages(K, E, STAGES + 1) * h, scale)
            if error < 1:
                factor = MAX_FACTOR if error == 0 else min(
                    MAX_FACTOR, SAFETY * error ** EXPONENT)
                if rejected:
                    factor = min(1.0, factor)
                h_abs *= factor
                accepted = True
            else:
                h_abs *= max(MIN_FACTOR, SAFETY * error ** EXPONENT)
                rejected = True
        last = reached(t_eval, first, t_new)
        for i in range(first, last):
            sample(rates, T, U, states, outputs, i, t_eval[i],
                   dense(K, P, h, y, (t_eval[i] - t) / h), data, fault, only)
        first = last
        t, y, f = t_new, y_new, f_new
    return states, outputs, first, 0, t, y


#: The drivers, each calling the others
DRIVERS = ('sample', 'run_rk4', 'initial_step', 'run_dopri', 'run_sampled')


def _compiled():
    """The drivers compiled by numba, each calling the others' compiled
    twins (None without numba)."""
    if numba is None:
        return None
    namespace = dict(globals())
    for name in DRIVERS:
        fun = globals()[name]
        # the helpers inlined: each compiled apart would be typed again
        # with the loop's data, for every kind of loop
        inline = 'never' if name.startswith('run_') else 'always'
        namespace[name] = numba.njit(cache=True, inline=inline)(
            types.FunctionType(fun.__code__, namespace, name,
                               fun.__defaults__))
    return types.SimpleNamespace(**{name: namespace[name]
                                    for name in DRIVERS})


#: The compiled drivers (None without numba)
compiled = _compiled()
