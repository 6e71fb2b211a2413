"""The numerics, written once: basis features, the folded network, the
control solve, the adaptive law and the inversion of G.

Every function here is plain numpy and Python in the subset numba
compiles.  With numba installed (the ``fast`` extra) each is compiled as it
is; without it, or with ``NEUROADAPT_NO_NUMBA=1``, the same functions run
uncompiled.  There is no second implementation anywhere in the package.

Two arguments reach Python objects, and are None on the compiled path
(numba then prunes the branches that use them):

- ``objects``: the user's `Factor` instances, for factors that have no
  code (``CUSTOM``); ``objects[part][row][f]`` is factor ``f``.
- ``known``: a callback with ``value(V)`` and ``jacobian(V)``, added to the
  network output inside the solve (the known non-affine residual, or the
  whole ``dhat`` of the public solvers).
- ``allocator``: a callback with ``allocate(r) -> (V, G V - r)``, the
  fixed-point step of an allocation that is no linear map (the linear
  program of `allocate_lp`); None for a linear map ``G^-1`` or
  ``G^+`` (`allocation_map`).

A design that needs any of them runs on `plain`, the uncompiled twins of these
functions, whose calls resolve to each other, never to compiled code.

Layout of the networks (see `ChannelNetworks`), one row per channel with a
network, rows sorted by the group of channels sharing a control part:
``layout = (channel, offset, group)``; ``tables = (nfactors, code, param,
index, size)``: the first four indexed ``[part, row, factor]`` (`param`
has one more axis: the family's parameter vector), `index` into X (part
0, the state features) or V (part 1, the control features), and
``size[part, row]`` the length of each part's features.
"""

import inspect
import math
import os
import types

import numpy as np
import control as ct

__all__ = []

try:
    if os.environ.get('NEUROADAPT_NO_NUMBA'):
        raise ImportError
    import numba
except ImportError:     # pragma: no cover - depends on the machine
    numba = None

#: Factor codes: values [1, sin z, cos z], [1, sin z], [1, z, ..., z**d],
#: Gaussian bumps ([1,] exp(-(z - c_k)^2 / (2 w^2)))
TRIG, SINE, POLY, GAUSS, CUSTOM = 0, 1, 2, 3, -1

#: Solver outcomes (the values of `SolverStatus`)
CONVERGED, NOT_CONVERGED, SINGULAR, NONFINITE = 0, 1, 2, 3

#: Halvings of a Newton step that does not lower the residual (damping)
NEWTON_HALVINGS = 8
#: An iterate that moves by at most this much relative to its size has
#: stopped: a fixed point to rounding (the residual left is the rounding of
#: the model's own terms, which a split at the operating input can make
#: far larger than the equation's: a servo's pressure row, 1e-9 Pa/s)
STALLED = 4 * np.finfo(float).eps

#: What a non-finite output value is reported as (see `pack_outputs`)
HUGE = np.finfo(float).max

_SOURCES = {}
#: The primitives (`primitive`): numpy in Python, loops in compiled code
_PRIMITIVES = {}


def available():
    """Whether the kernels are compiled on this machine."""
    return numba is not None


def read_only(arrays):
    """A tuple of arrays made read-only, as the networks' layout and tables
    are kept.

    A compiled loop holds them as module constants, which numba types as
    read-only arrays; passed read-only from Python too, every kernel that
    takes them is compiled once for both callers, not twice.
    """
    for array in arrays:
        array.flags.writeable = False
    return arrays


def structure(tables):
    """The networks' tables but `param` (``(nfactors, code, index,
    size)``): fixed when a block is built, a compiled loop's constants; a
    block's kernel puts `param` back in its place."""
    nfactors, code, _, index, size = tables
    return nfactors, code, index, size


def newton_flag(newton):
    """`iterate`'s `newton` from a bool: True, or None for the fixed point
    (numba then prunes the Newton branch from a fixed-point loop)."""
    return True if newton else None


def kernel(fun=None, *, cache=True, twin=True):
    """Compile `fun` with numba when it is installed; record its source.

    ``cache=False`` for a kernel that takes a function as an argument:
    numba compiles it anew per function and cannot cache that on disk.
    ``twin=False`` for a function of another module, which is no member of
    the kernel sets (`plain`, `compiled`) built here.
    """
    if fun is None:
        return lambda fun: kernel(fun, cache=cache, twin=twin)
    if twin:
        _SOURCES[fun.__name__] = fun
    return numba.njit(cache=cache)(fun) if numba is not None else fun


def primitive(loops):
    """A small array operation: `fun`'s numpy for Python, `loops` compiled.

    At the sizes here BLAS's call overhead and numba's temporaries cost
    more than the arithmetic, so compiled code runs `loops` (a numba
    overload); the plain path keeps numpy, which is fast in Python.  Both
    compute the same sums, in the same order but for BLAS's blocking.
    """
    def register(fun):
        _PRIMITIVES[fun.__name__] = fun
        if numba is not None:
            # numba's typing function takes the implementation's arguments
            arguments = ', '.join(inspect.signature(loops).parameters)
            namespace = {'loops': loops}
            exec(f"def typing({arguments}):\n    return loops", namespace)
            numba.extending.overload(fun, jit_options={'cache': True})(
                namespace['typing'])
        return fun
    return register


def _put_loops(out, start, v):
    for i in range(v.size):
        out[start + i] = v[i]


@primitive(_put_loops)
def put(out, start, v):
    """``out[start:start + v.size] = v`` (compiled: without the check of
    the shapes, whose message numba compiles anew in every process)."""
    out[start:start + v.size] = v


def _put_column_loops(M, j, v):
    for i in range(v.size):
        M[i, j] = v[i]


@primitive(_put_column_loops)
def put_column(M, j, v):
    """``M[:, j] = v`` (compiled: as `put`)."""
    M[:, j] = v


def _put_columns_loops(M, j, V):
    for i in range(V.shape[0]):
        for k in range(V.shape[1]):
            M[i, j + k] = V[i, k]


@primitive(_put_columns_loops)
def put_columns(M, j, V):
    """``M[:, j:j + V.shape[1]] = V`` (compiled: as `put`)."""
    M[:, j:j + V.shape[1]] = V


def _matvec_loops(A, v):
    out = np.zeros(A.shape[0])
    for i in range(A.shape[0]):
        acc = 0.0
        for j in range(A.shape[1]):
            acc += A[i, j] * v[j]
        out[i] = acc
    return out


@primitive(_matvec_loops)
def matvec(A, v):
    """``A @ v``."""
    return A @ v


def _sparse_matvec_loops(indptr, indices, values, v):
    out = np.zeros(indptr.size - 1)
    for i in range(indptr.size - 1):
        acc = 0.0
        for k in range(indptr[i], indptr[i + 1]):
            acc += values[k] * v[indices[k]]
        out[i] = acc
    return out


@primitive(_sparse_matvec_loops)
def sparse_matvec(indptr, indices, values, v):
    """``A @ v`` for ``A`` in compressed sparse rows (scipy's
    ``indptr, indices, data``): a connection matrix, mostly zeros."""
    return _sparse_matvec_loops(indptr, indices, values, v)


def _dot_loops(a, b):
    acc = 0.0
    for i in range(a.size):
        acc += a[i] * b[i]
    return acc


@primitive(_dot_loops)
def dot(a, b):
    """``a . b`` of two vectors."""
    return float(a @ b)


def _vecmat_into_loops(out, v, W, start, ncols):
    for j in range(ncols):
        out[j] = 0.0
    for i in range(v.size):
        vi = v[i]
        base = start + i * ncols
        for j in range(ncols):
            out[j] += vi * W[base + j]


@primitive(_vecmat_into_loops)
def vecmat_into(out, v, W, start, ncols):
    """``out[:ncols] = v @ M`` with ``M`` the ``(v.size, ncols)`` block of
    the flat `W` from `start`, row-major."""
    out[:ncols] = v @ W[start:start + v.size * ncols].reshape(v.size, ncols)


def _outer_into_loops(out, a, na, b, nb):
    for i in range(na):
        for j in range(nb):
            out[i * nb + j] = a[i] * b[j]


@primitive(_outer_into_loops)
def outer_into(out, a, na, b, nb):
    """``out[:na nb] = np.outer(a[:na], b[:nb]).ravel()``."""
    out[:na * nb] = np.outer(a[:na], b[:nb]).ravel()


def _combine_into_loops(out, a, x, b, y):
    for i in range(x.size):
        out[i] = a * x[i] + b * y[i]


@primitive(_combine_into_loops)
def combine_into(out, a, x, b, y):
    """``out = a x + b y`` (`out` may be `x`)."""
    out[:] = a * x + b * y


def _residual_loops(G, V, d, H, unmet):
    F = np.empty(H.size)
    for i in range(H.size):
        acc = 0.0
        for j in range(V.size):
            acc += G[i, j] * V[j]
        F[i] = acc + d[i] - H[i] - unmet[i]
    return F


@primitive(_residual_loops)
def equation_residual(G, V, d, H, unmet):
    """``G V + d - H - unmet``."""
    return G @ V + d - H - unmet


def _residual_and_scale_loops(G, V, d, H, unmet):
    out = scale = 0.0
    for i in range(H.size):
        acc = 0.0
        for j in range(V.size):
            acc += G[i, j] * V[j]
        a = abs(acc + d[i] - H[i] - unmet[i])
        if not a <= out:        # NaN wins, as in numpy's max
            out = a
        scale = max(scale, abs(acc), abs(d[i]), abs(H[i]))
    return out, scale


@primitive(_residual_and_scale_loops)
def residual_and_scale(G, V, d, H, unmet):
    """``max |G V + d - H - unmet|`` (`equation_residual`'s size) and
    ``max(|G V|, |d|, |H|)``, the size of the
    equation's own terms in the states' rates, against which a residual is
    judged (rounding leaves a residual of a few ulps of it, whatever the
    units): one product ``G V`` for both."""
    GV = G @ V
    return max_abs(GV + d - H - unmet), max(max_abs(GV), max_abs(d),
                                            max_abs(H))


def _map_step_loops(A, H, d, out):
    for i in range(A.shape[0]):
        acc = 0.0
        for j in range(A.shape[1]):
            acc += A[i, j] * (H[j] - d[j])
        out[i] = acc


@primitive(_map_step_loops)
def map_step(A, H, d, out):
    """``out = A (H - d)``: the fixed point's step, in place."""
    np.matmul(A, H - d, out=out)


def _eliminate_column_loops(M, inv, c):
    n = M.shape[0]
    p = c
    for i in range(c + 1, n):
        if abs(M[i, c]) > abs(M[p, c]):
            p = i
    if M[p, c] == 0.0:
        return False
    if p != c:
        for j in range(n):
            M[c, j], M[p, j] = M[p, j], M[c, j]
            inv[c, j], inv[p, j] = inv[p, j], inv[c, j]
    pivot = M[c, c]
    for j in range(n):
        M[c, j] = M[c, j] / pivot
        inv[c, j] = inv[c, j] / pivot
    for i in range(n):
        factor = M[i, c]
        if i != c and factor != 0.0:
            for j in range(n):
                M[i, j] = M[i, j] - factor * M[c, j]
                inv[i, j] = inv[i, j] - factor * inv[c, j]
    return True


@primitive(_eliminate_column_loops)
def eliminate_column(M, inv, c):
    """One Gauss-Jordan column of `invert`, in place: partial pivoting
    (False when the pivot is zero), the pivot row scaled to 1, column `c`
    cleared from every other row."""
    p = c + int(np.argmax(np.abs(M[c:, c])))
    if M[p, c] == 0.0:
        return False
    if p != c:
        M[[c, p]] = M[[p, c]]
        inv[[c, p]] = inv[[p, c]]
    pivot = M[c, c]
    M[c] = M[c] / pivot
    inv[c] = inv[c] / pivot
    factors = M[:, c].copy()
    factors[c] = 0.0
    M -= np.outer(factors, M[c])
    inv -= np.outer(factors, inv[c])
    return True


def _max_abs_loops(v):
    out = 0.0
    for i in range(v.size):
        a = abs(v[i])
        if not a <= out:        # NaN wins, as in numpy's max
            out = a
    return out


@primitive(_max_abs_loops)
def max_abs(v):
    """``max |v|`` (0 for an empty vector; NaN if any entry is NaN)."""
    return float(np.max(np.abs(v), initial=0.0))


def _max_abs_difference_loops(a, b):
    out = 0.0
    for i in range(a.size):
        d = abs(a[i] - b[i])
        if not d <= out:
            out = d
    return out


@primitive(_max_abs_difference_loops)
def max_abs_difference(a, b):
    """``max |a - b|``."""
    return float(np.max(np.abs(a - b), initial=0.0))


def _finite_loops(v):
    for x in v.flat:
        if not math.isfinite(x):
            return False
    return True


@primitive(_finite_loops)
def finite(v):
    """Whether every entry of the array `v` is finite."""
    return bool(np.all(np.isfinite(v)))


@kernel
def factor_into(values, code, param, z, slope):
    """Factor vector ``c((z - offset) / scale)`` (or its derivative in `z`
    when `slope`) of a coded factor, written into `values`; returns its
    length.

    `param` is ``[offset, scale]`` followed by the family's parameters:
    ``[degree]`` (POLY) or ``[width, bias, count, centre_1, ...,
    centre_count]`` (GAUSS).
    """
    gain = 1.0 / param[1]
    z = (z - param[0]) * gain
    if code == TRIG or code == SINE:
        values[0] = 0.0 if slope else 1.0
        values[1] = gain * math.cos(z) if slope else math.sin(z)
        if code == SINE:
            return 2
        values[2] = -gain * math.sin(z) if slope else math.cos(z)
        return 3
    if code == GAUSS:
        width, bias, count = param[2], int(param[3]), int(param[4])
        if bias:
            values[0] = 0.0 if slope else 1.0
        for k in range(count):
            offset = (z - param[5 + k]) / width
            bump = math.exp(-0.5 * offset * offset)
            values[bias + k] = -gain * offset / width * bump if slope \
                else bump
        return bias + count
    degree = int(param[2])
    power = 1.0
    for k in range(degree + 1):
        if slope:
            values[k] = gain * k * power if k > 0 else 0.0
            if k > 0:
                power *= z
        else:
            values[k] = power
            power *= z
    return degree + 1


@kernel
def factor_values(code, param, z, slope):
    """`factor_into` a new array."""
    length = 3 if code == TRIG else 2 if code == SINE else \
        int(param[3]) + int(param[4]) if code == GAUSS else int(param[2]) + 1
    values = np.empty(length)
    factor_into(values, code, param, z, slope)
    return values


@kernel
def custom_values(objects, part, row, f, z, slope):
    """A user factor's values at ``(z - offset) / scale`` (its derivative
    in `z` when `slope`), on the uncompiled path only."""
    if objects is None:
        return np.zeros(0)
    factor = objects[part][row][f]
    scaled = (z - factor.offset) / factor.scale
    values = np.asarray(factor.derivative(scaled), dtype=np.float64) \
        / factor.scale if slope else factor(scaled)
    return np.asarray(values, dtype=np.float64).reshape(-1)


@kernel
def factor_at(z, part, row, f, tables, objects, slope):
    """Factor ``f`` of a row, at its input in `z`."""
    nfactors, code, param, index, size = tables
    value = z[index[part, row, f]]
    if code[part, row, f] == CUSTOM:
        return custom_values(objects, part, row, f, value, slope)
    return factor_values(code[part, row, f], param[part, row, f], value, slope)


@kernel
def scratch_length(tables):
    """Length of `features_into`'s buffers: the longest row's features."""
    size = tables[4]
    return max(1, size.max()) if size.size else 1


@kernel
def features_into(out, values, z, part, row, tables, objects):
    """``kron(c_1, kron(c_2, ...))`` of a row's factors (``[1]`` if none),
    written into the first ``size[part, row]`` entries of `out`; `values`
    is scratch for one factor (as long as `out`).  Returns the length.

    Expanded in place, from the back, one factor at a time, allocating
    nothing (at these sizes a temporary costs more than the arithmetic).
    """
    nfactors, code, param, index, size = tables
    out[0] = 1.0
    n = 1
    for f in range(nfactors[part, row]):
        kind = code[part, row, f]
        value = z[index[part, row, f]]
        if kind == TRIG or kind == SINE:
            # [1, sin z(, cos z)] with no pass through `values`
            scaled = (value - param[part, row, f, 0]) / param[part, row, f, 1]
            s, c = math.sin(scaled), math.cos(scaled)
            p = 3 if kind == TRIG else 2
            for j in range(n - 1, -1, -1):
                a = out[j]
                out[j * p] = a
                out[j * p + 1] = a * s
                if p == 3:
                    out[j * p + 2] = a * c
            n *= p
            continue
        if objects is not None and kind == CUSTOM:   # the plain path only
            custom = custom_values(objects, part, row, f, value, False)
            p = custom.size
            values[:p] = custom
        else:
            p = factor_into(values, kind, param[part, row, f], value, False)
        for j in range(n - 1, -1, -1):
            a = out[j]
            for q in range(p):
                out[j * p + q] = a * values[q]
        n *= p
    return n


@kernel
def features(z, part, row, tables, objects):
    """A row's features (`features_into` a new array)."""
    out = np.empty(tables[4][part, row])
    features_into(out, np.empty(out.size), z, part, row, tables, objects)
    return out


@kernel
def features_jacobian(z, part, row, tables, objects):
    """Derivative of `features` with respect to `z`: ``(size, z.size)``."""
    nfactors, code, param, index, size = tables
    k = nfactors[part, row]
    jac = np.zeros((size[part, row], z.size))
    for f in range(k):
        column = np.ones(1)
        for j in range(k):
            column = np.outer(column, factor_at(z, part, row, j, tables,
                                                objects, j == f)).ravel()
        jac[:, index[part, row, f]] += column
    return jac


@kernel
def fold(x, W, layout, tables, objects):
    """Weights folded at the state: row ``r`` is ``M_r^T Phi_x,r(X)``.

    With ``M_r`` the weights of row ``r`` reshaped to (state, control)
    size, the network output is then ``folded[r] . Phi_v,r(V)``: the work a
    solve does once instead of once per iteration.
    """
    channel, offset, group = layout
    size = tables[4]
    folded = np.zeros((channel.size, max(1, size[1].max())))
    phi = np.empty(scratch_length(tables))
    values = np.empty(phi.size)
    for r in range(channel.size):
        features_into(phi, values, x, 0, r, tables, objects)
        vecmat_into(folded[r], phi[:size[0, r]], W, offset[r], size[1, r])
    return folded


@kernel
def network_into(d, phi, values, V, folded, layout, tables, objects):
    """``dhat_i = folded_i . Phi_v,i(V)`` into `d`, ``Phi_v`` once per group
    (into the scratch `phi` and `values`, `features_into`'s).

    Returns nothing: compiled, returning the array cost more than the sums
    (measured in the solve).
    """
    channel, offset, group = layout
    size = tables[4]
    d[:] = 0.0
    for r in range(channel.size):
        nv = size[1, r]
        if r == 0 or group[r] != group[r - 1]:
            features_into(phi, values, V, 1, r, tables, objects)
        d[channel[r]] = dot(folded[r, :nv], phi[:nv])


@kernel
def network_output(V, folded, nstates, layout, tables, objects):
    """``dhat_i = folded_i . Phi_v,i(V)`` (`network_into` a new array)."""
    d = np.zeros(nstates)
    phi = np.empty(scratch_length(tables))
    network_into(d, phi, np.empty(phi.size), V, folded, layout, tables,
                 objects)
    return d


@kernel
def network_jacobian(V, folded, nstates, layout, tables, objects):
    """Derivative of `network_output` with respect to ``V``: ``(n, V.size)``."""
    channel, offset, group = layout
    size = tables[4]
    jac = np.zeros((nstates, V.size))
    for r in range(channel.size):
        jac[channel[r]] = folded[r, :size[1, r]] @ features_jacobian(
            V, 1, r, tables, objects)
    return jac


@kernel
def dead_zone_error(error, width):
    """``sign(e) max(|e| - width, 0)``: the error through a dead zone."""
    excess = abs(error) - width
    return math.copysign(excess, error) if excess > 0.0 else 0.0


@kernel
def robust_rate_into(out, phi, W, e, gamma, sigma, emod, bound, tolerance):
    """One weight vector's rate into `out`: the robust law, the one formula
    for it.

    ``y = gamma (e phi - sigma W - emod |e| W)``, then the projection
    operator onto ``||W|| <= bound`` (Lavretsky and Wise, sec. 11.4; off
    where `bound` is inf), with the convex function ``f = ((1 + eps)
    ||W||^2 - bound^2) / (eps bound^2)``, ``eps = tolerance``: where ``f >
    0`` and ``y`` points outward, the outward part of ``y`` is scaled by
    ``1 - f`` (zero on the bound, so ``||W||`` never crosses it).  `e` is
    already through the dead zone (`dead_zone_error`).
    """
    combine_into(out, gamma * e, phi, -gamma * (sigma + emod * abs(e)), W)
    if not math.isinf(bound):
        outward = dot(W, out)
        if outward > 0.0:
            norm2, bound2 = dot(W, W), bound * bound
            f = ((1.0 + tolerance) * norm2 - bound2) / (tolerance * bound2)
            if f > 0.0:
                combine_into(out, 1.0, out, -(outward / norm2 * f), W)


@kernel
def robust_rate(phi, W, e, gamma, sigma, emod, bound, tolerance):
    """`robust_rate_into` a new array."""
    out = np.empty(W.size)
    robust_rate_into(out, phi, W, e, gamma, sigma, emod, bound, tolerance)
    return out


@kernel
def weight_rates(x, V, W, error, gamma, sigma, emod, dead_zone, bound,
                 tolerance, layout, tables, objects):
    """The adaptive law of every channel ``i`` (see `create_adaptive_law`).

    Channel ``i`` trains on ``e_ai`` through its dead zone, with the
    features ``Phi_i(X, V)``, by `robust_rate_into` (a row is a channel's
    whole network, so the projection bounds each channel's ``||W_i||``).
    """
    channel, offset, group = layout
    size = tables[4]
    dW = np.zeros(W.size)
    length = scratch_length(tables)
    phi_x, phi_v, values = np.empty(length), np.empty(length), \
        np.empty(length)
    phi = np.empty(max(1, W.size))
    for r in range(channel.size):
        i = channel[r]
        if r == 0 or group[r] != group[r - 1]:
            features_into(phi_v, values, V, 1, r, tables, objects)
        features_into(phi_x, values, x, 0, r, tables, objects)
        nx, nv = size[0, r], size[1, r]
        outer_into(phi, phi_x, nx, phi_v, nv)
        a, b = offset[r], offset[r] + nx * nv
        robust_rate_into(dW[a:b], phi[:nx * nv], W[a:b],
                         dead_zone_error(error[i], dead_zone[i]), gamma[i],
                         sigma[i], emod[i], bound[i], tolerance[i])
    return dW


@kernel
def feature_sizes(x, V, nstates, layout, tables, objects):
    """``|Phi_i(X, V)|^2`` per channel, zero where a channel has no network:
    a Kronecker product's, ``|Phi_x|^2 |Phi_v|^2``."""
    channel, offset, group = layout
    size = tables[4]
    out = np.zeros(nstates)
    length = scratch_length(tables)
    phi, values = np.empty(length), np.empty(length)
    for r in range(channel.size):
        features_into(phi, values, x, 0, r, tables, objects)
        state_part = dot(phi[:size[0, r]], phi[:size[0, r]])
        features_into(phi, values, V, 1, r, tables, objects)
        out[channel[r]] = state_part * dot(phi[:size[1, r]],
                                           phi[:size[1, r]])
    return out


@kernel
def blended_law_inputs(state, inputs, nw, n, nv, Ka, gamma, layout, tables,
                       objects):
    """The damped weight step's law inputs (see `neuroadapt_ctrl.sampled`):
    those of sample ``j - 1`` (``state[nw:]``, ``[x, xa, V, ...]``) with
    ``xa`` moved so that ``x - xa`` is, per channel, ``theta e_j + (1 -
    theta) e_{j-1}``, ``e_j`` from the `inputs` of sample ``j`` and
    ``theta = max(0, 1 - Ka^2 / (4 gamma |Phi|^2))`` at the features of
    sample ``j - 1``."""
    last = state[nw:].copy()
    size = feature_sizes(last[:n], last[2 * n:2 * n + nv], n, layout,
                         tables, objects)
    for i in range(n):
        theta = 0.0
        if size[i] > 0.0:
            theta = max(0.0, 1.0 - Ka * Ka / (4.0 * gamma[i] * size[i]))
        error = theta * (inputs[i] - inputs[n + i]) + (1.0 - theta) * (
            last[i] - last[n + i])
        last[n + i] = last[i] - error
    return last


@kernel
def euler_update(x, h, rate):
    """``x + h rate``: a sampled block's forward Euler step."""
    return x + h * rate


@kernel
def predicted_state(flow, x, xa, decay):
    """``Phi(X) - decay (X - Xa)``, ``decay = 1 - Ka h``: the approximate
    system's sample, `flow` the learned model's ``Phi(X)``
    (`sampled.PredictedStep`)."""
    return flow - decay * (x - xa)


@kernel
def law_rates(W, inputs, n, nv, enable, freeze, gamma, sigma, emod,
              dead_zone, bound, tolerance, layout, tables, objects):
    """The adaptive law's block: the weight rates from its inputs
    ``[x, xa, V]`` (`nv` entries of ``V``), then ``adapt`` at index
    `enable` and ``solver_status`` at `freeze` (-1: no such input).

    Returns ``(rates, valid)``: `valid` is False when ``adapt`` is outside
    [0, 1] (the caller names it).  ``adapt = 0`` and a failed solve
    (a non-zero status) give zero rates; ``adapt`` in between scales them.
    """
    adapt = inputs[enable] if enable >= 0 else 1.0
    valid = 0.0 <= adapt <= 1.0
    if not valid or adapt == 0.0 or (freeze >= 0 and inputs[freeze] != 0.0):
        return np.zeros(W.size), valid
    x = inputs[:n]
    rates = weight_rates(x, inputs[2 * n:2 * n + nv], W, x - inputs[n:2 * n],
                         gamma, sigma, emod, dead_zone, bound, tolerance,
                         layout, tables, objects)
    if adapt != 1.0:
        rates *= adapt
    return rates, valid


@kernel
def mrac_control(x, r, phi, gains, m):
    """``u = Kx^T x + Kr^T r - Theta^T Phi(x)`` (see `create_mrac_controller`).

    `gains` is ``[Kx, Kr, Theta]``, each flattened row-major from its
    ``(rows, m)`` matrix.
    """
    n, q, N = x.size, r.size, phi.size
    u = np.zeros(m)
    for j in range(m):
        acc = 0.0
        for i in range(n):
            acc += gains[i * m + j] * x[i]
        for i in range(q):
            acc += gains[(n + i) * m + j] * r[i]
        for i in range(N):
            acc -= gains[(n + q + i) * m + j] * phi[i]
        u[j] = acc
    return u


@kernel
def mrac_rates(x, xm, r, phi, gains, PB, gamma, sigma, emod, dead_zone,
               bound, tolerance):
    """The direct MRAC laws (see `create_mrac_law`), column by column.

    With ``s = B^T P (x - xm)`` (``e^T P B``, one entry per control):
    ``Kx' = -Gx x s^T``, ``Kr' = -Gr r s^T``, ``Theta' = Gt Phi s^T``, each
    column by `robust_rate` (``gamma``, ``sigma``, ``emod``, ``bound``,
    ``tolerance`` indexed 0, 1, 2 for Kx, Kr, Theta), ``s_j`` through the
    dead zone.
    """
    n, q, N, m = x.size, r.size, phi.size, PB.shape[1]
    rates = np.zeros(gains.size)
    for j in range(m):
        s = 0.0
        for i in range(n):
            s += (x[i] - xm[i]) * PB[i, j]
        s = dead_zone_error(s, dead_zone)
        start = 0
        for block in range(3):
            if block == 0:
                rows, regressor, sign = n, x, -1.0
            elif block == 1:
                rows, regressor, sign = q, r, -1.0
            else:
                rows, regressor, sign = N, phi, 1.0
            if rows:
                column = np.empty(rows)
                for i in range(rows):
                    column[i] = gains[(start + i) * m + j]
                rate = robust_rate(regressor, column, sign * s, gamma[block],
                                   sigma[block], emod[block], bound[block],
                                   tolerance[block])
                for i in range(rows):
                    rates[(start + i) * m + j] = rate[i]
            start += rows
    return rates


def _norm1_loops(A):
    out = 0.0
    for j in range(A.shape[1]):
        column = 0.0
        for i in range(A.shape[0]):
            column += abs(A[i, j])
        if not column <= out:       # NaN wins, as in numpy's max
            out = column
    return out


@primitive(_norm1_loops)
def norm1(A):
    """The 1-norm of a matrix: its largest column sum of ``|A|``."""
    return float(np.abs(A).sum(axis=0).max(initial=0.0))


@kernel
def condition_number(G, Ginv):
    """1-norm condition number of `G` from its inverse: cheap for small G."""
    return norm1(G) * norm1(Ginv)


@kernel
def equilibration(G):
    """Powers of two ``(rows, columns)`` that scale the rows of `G`, then
    its columns, to a largest entry in [1, 2) (exact); empty where a row
    or a column is zero."""
    n, m = G.shape
    rows, columns = np.empty(n), np.empty(m)
    for i in range(n):
        big = 0.0
        for j in range(m):
            big = max(big, abs(G[i, j]))
        if big == 0.0:
            return np.zeros(0), np.zeros(0)
        rows[i] = 2.0 ** -np.floor(np.log2(big))
    for j in range(m):
        big = 0.0
        for i in range(n):
            big = max(big, abs(rows[i] * G[i, j]))
        if big == 0.0:
            return np.zeros(0), np.zeros(0)
        columns[j] = 2.0 ** -np.floor(np.log2(big))
    return rows, columns


@kernel
def invert(G, max_condition):
    """Inverse of `G` by Gauss-Jordan with partial pivoting, on `G`
    equilibrated (`equilibration`).

    The inverse and the test are then those of `G` in any units of the
    states (its rows) and the controls (its columns): a plant in pascals
    and metres is judged as one in megapascals and millimetres.  Empty
    (shape (0, 0)) when `G` is not finite, singular (a zero row or column
    among them), or the equilibrated 1-norm condition number is not below
    `max_condition`: the one test of a singular G in the package.
    """
    n = G.shape[0]
    if not finite(G):
        return np.zeros((0, 0))
    rows, columns = equilibration(G)
    if rows.size < n:
        return np.zeros((0, 0))
    M = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            M[i, j] = rows[i] * G[i, j] * columns[j]
    scaled = M.copy()
    inv = np.eye(n)
    for c in range(n):
        if not eliminate_column(M, inv, c):
            return np.zeros((0, 0))
    if not condition_number(scaled, inv) < max_condition:
        return np.zeros((0, 0))
    for i in range(n):
        for j in range(n):
            inv[i, j] = columns[i] * inv[i, j] * rows[j]
    return inv


@kernel
def allocation_map(G, winv, max_condition):
    """The linear allocation ``A`` with ``G A = I``: the fixed point's map.

    ``G^-1`` (`invert`) for a square ``G``.  For a wide ``G`` (n x m,
    m > n) the weighted minimum-norm right inverse
    ``W^-1 G^T (G W^-1 G^T)^-1``, ``W = diag(1 / winv)``: ``A r``
    minimises ``sum_j u_j^2 / winv_j`` over ``G u = r`` (the
    pseudo-inverse for unit weights).  Empty when ``G W^-1 G^T`` fails
    `invert`'s test (``G`` not of full row rank, or too badly
    conditioned: its condition number is about ``cond(G)^2``).
    """
    n, m = G.shape
    if n == m:
        return invert(G, max_condition)
    if not finite(G):
        return np.zeros((0, 0))
    WGt = np.empty((m, n))      # W^-1 G^T
    for j in range(m):
        for i in range(n):
            WGt[j, i] = winv[j] * G[i, j]
    inner = invert(np.ascontiguousarray(G) @ WGt, max_condition)
    if inner.size == 0:
        return inner
    return WGt @ inner


@kernel
def control_target(fstar, f0, K, Ka, x, xa, xd):
    """``H = f*(Xd, Ud) - K (Xa - Xd) - Ka (X - Xa) - f0(X)`` (paper eq. 83,
    where ``Ka = 1``)."""
    return fstar - matvec(K, xa - xd) - Ka * (x - xa) - f0


@kernel
def iterate(G, Ginv, H, V0, folded, tol, maxiter, newton, max_condition,
            layout, tables, objects, known, allocator):
    """Solve ``G V + dhat(V) = H`` from `V0`: fixed point or Newton.

    Fixed point (paper eq. 84): ``V <- A (H - dhat(V))`` with ``A`` the
    linear map `Ginv` (``G^-1``, or a right inverse of a wide ``G``), or
    ``V <- allocator.allocate(H - dhat(V))`` when an allocator is given.
    Newton: ``V <- V - (G + dhat'(V))^-1 F``.  One stopping rule for all:
    ``||F||_inf <= tol max(||G V||_inf, ||dhat||_inf, ||H||_inf)``
    (`residual_and_scale`: relative to the equation's own terms, so the same in
    any units; a floor of 1 had asked a pressure row in Pa/s at rest for
    less than its rounding), ``F = G V + dhat(V) - H - e``,
    where ``e = G V - r`` is what the last allocation left unmet of its
    demand ``r`` (zero for a linear map, where ``G A = I``, and for
    Newton); so with an allocator that cannot meet a demand (bounds) the
    rule stops at the fixed point ``V = allocate(H - dhat(V))``, and with
    one that can, where ``G V + dhat(V) = H``.  An iterate that no longer
    moves (`STALLED`) is a fixed point to rounding and counts as converged.
    An allocator's first iterate is always allocated (``V0`` is not
    tested).
    `newton` is None for the fixed point (numba prunes the Newton branch
    then: a fixed-point loop compiles without it), True for Newton.
    Returns ``V``, the network part of ``dhat``, the iteration count, the
    residual, the status and the ratio of the last two step lengths.
    """
    n = H.size
    V = V0.copy()
    V_new = np.empty(V0.size)      # the linear map's step writes here
    network = np.zeros(n)
    phi = np.empty(scratch_length(tables))     # features_into's scratch
    values = np.empty(phi.size)
    network_into(network, phi, values, V, folded, layout, tables, objects)
    d = network if known is None else network + known.value(V)
    last = rate = 0.0
    size = np.inf
    unmet = np.zeros(n)
    for k in range(maxiter + 1):
        size, scale = residual_and_scale(G, V, d, H, unmet)
        if not np.isfinite(size):
            return V, network, k, size, NONFINITE, rate
        if size <= tol * scale and (
                allocator is None or k > 0):
            return V, network, k, size, CONVERGED, rate
        if k == maxiter:
            break
        if newton is not None:
            J = G + network_jacobian(V, folded, n, layout, tables, objects)
            if known is not None:
                J = J + known.jacobian(V)
            Jinv = invert(J, max_condition)
            if Jinv.size == 0:      # the Jacobian went singular
                return V, network, k, size, NOT_CONVERGED, rate
            step = matvec(Jinv, equation_residual(G, V, d, H, unmet))
            # damped: where dhat bends, the full step can overshoot to a
            # larger residual (and plain Newton cycle or diverge); halve it
            # until the residual falls
            damping = 1.0
            for _ in range(NEWTON_HALVINGS):
                combine_into(V_new, 1.0, V, -damping, step)
                network_into(network, phi, values, V_new, folded, layout,
                             tables, objects)
                d = network if known is None else network + known.value(V_new)
                if residual_and_scale(G, V_new, d, H, unmet)[0] < size:
                    break
                damping *= 0.5
        elif allocator is not None:
            V_new, unmet = allocator.allocate(H - d)
        else:
            map_step(Ginv, H, d, V_new)
        length = max_abs_difference(V_new, V)
        if last > 0 and np.isfinite(length):
            rate = length / last
        last = length
        V, V_new = V_new, V
        network_into(network, phi, values, V, folded, layout, tables, objects)
        d = network if known is None else network + known.value(V)
        if length <= STALLED * max_abs(V) and (allocator is None or k > 0):
            # the iterate no longer moves: more iterations change nothing
            return (V, network, k + 1,
                    residual_and_scale(G, V, d, H, unmet)[0], CONVERGED, rate)
    return V, network, maxiter, size, NOT_CONVERGED, rate


@kernel
def safe_control(V0, safe_gain, x, xn, folded, layout, tables, objects):
    """The control a failed solve falls back to, and the networks at it.

    The nominal controller's law at the plant's state: ``U = Un + D (X -
    Xn)``, ``D`` (`safe_gain`) its output's derivative in its state inputs,
    slack controls zero.  For python-control's state feedback (``u = ud -
    K (x - xd) - Ki z``, ``D = -K``) that is exactly what the nominal
    controller alone would apply to the plant (with the nominal loop's
    integrator state): a failed solve is never worse than the design the
    user started from, whatever the networks and the approximate system
    have become.
    """
    V = V0.copy()
    m = safe_gain.shape[0]
    V[:m] += matvec(safe_gain, x - xn)
    return V, network_output(V, folded, x.size, layout, tables, objects)


@kernel
def pack_outputs(V, dhat, iterations, residual, status, rate):
    """One solve as the controller's outputs ``[V, dhat, diagnostics]``.

    Every value is finite: `interconnect` multiplies all outputs by a dense
    connection matrix, so one inf (0 * inf = nan) would poison every signal.
    NaN becomes 0 and +-inf +-`HUGE`; the status becomes ``NONFINITE``
    unless it is ``SINGULAR`` with a finite ``V`` (its residual is inf by
    convention).
    """
    nv, nd = V.size, dhat.size
    y = np.empty(nv + nd + 4)
    y[:nv] = V
    y[nv:nv + nd] = dhat
    y[nv + nd] = iterations
    y[nv + nd + 1] = residual
    y[nv + nd + 2] = status
    y[nv + nd + 3] = rate
    if not finite(y):
        finite_V = finite(V)
        for i in range(y.size):
            if np.isnan(y[i]):
                y[i] = 0.0
            elif np.isinf(y[i]):
                y[i] = HUGE if y[i] > 0 else -HUGE
        if status != SINGULAR or not finite_V:
            y[nv + nd + 2] = NONFINITE
    return y


@kernel
def solve(inputs, fstar, f0, G, Ginv, winv, K, Ka, tol, maxiter, newton,
          fallback, safe_gain, max_condition, ninputs, layout, tables,
          objects, known, allocator):
    """The model-following controller's outputs from its inputs.

    `inputs` is ``[x, xa, xn, un, W]``; ``H`` from `fstar`, `f0`, `K` and
    `Ka`,
    then the solve from ``V0 = [un; 0]`` (``V`` has ``max(n, ninputs)``
    entries: ``[U; Us]``, or ``U`` alone when over-actuated); an empty
    `Ginv` means: compute `allocation_map` of `G` with the inverse weights
    `winv` here (not needed with an `allocator`).  Never raises: a failure
    is a status, with `V` the last iterate, or with `fallback` the
    `safe_control` of `safe_gain` (the status still says the solve
    failed).
    """
    n = fstar.size
    x, xa, xn = inputs[:n], inputs[n:2 * n], inputs[2 * n:3 * n]
    W = inputs[3 * n + ninputs:]
    V0 = np.zeros(max(n, ninputs))
    V0[:ninputs] = inputs[3 * n:3 * n + ninputs]
    H = control_target(fstar, f0, K, Ka, x, xa, xn)
    if not (finite(G) and finite(H)):
        return pack_outputs(V0, np.zeros(n), 0, np.inf, NONFINITE, 0.0)
    folded = fold(x, W, layout, tables, objects)
    if Ginv.size == 0 and allocator is None:
        Ginv = allocation_map(G, winv, max_condition)
        if Ginv.size == 0:
            if not fallback:
                return pack_outputs(V0, np.zeros(n), 0, np.inf, SINGULAR, 0.0)
            V, d = safe_control(V0, safe_gain, x, xn, folded, layout,
                                tables, objects)
            return pack_outputs(V, d, 0, np.inf, SINGULAR, 0.0)
    V, d, iterations, residual, status, rate = iterate(
        G, Ginv, H, V0, folded, tol, maxiter, newton, max_condition, layout,
        tables, objects, known, allocator)
    if fallback and status == NOT_CONVERGED:
        V, d = safe_control(V0, safe_gain, x, xn, folded, layout, tables,
                            objects)
    return pack_outputs(V, d, iterations, residual, status, rate)


@kernel
def unsolved(inputs, n, ninputs, nv):
    """The controller's outputs for inputs that are not all finite: no
    solve, ``V = [un; 0]``, status ``NONFINITE`` (the cause is upstream)."""
    V0 = np.zeros(nv)
    V0[:ninputs] = inputs[3 * n:3 * n + ninputs]
    return pack_outputs(V0, np.zeros(n), 0, np.inf, NONFINITE, 0.0)


@kernel
def approximate_rate(f0, G, V, dhat, x, xa, Ka):
    """``Xa' = f0(X) + G(X) V + dhat + Ka (X - Xa)`` (paper eq. 76, where
    ``Ka = 1``), with ``G V = g0 U + C Us``."""
    return f0 + matvec(G, V) + dhat + Ka * (x - xa)


@kernel
def record_solve(meta, times, states, residuals, first_state, t, x, residual):
    """Record a solve in a ring of recent ones (see `SolveHistory`).

    ``meta = [count, last time, first time]``; a time equal to the last is
    not recorded again, a time not after the first starts a new run.
    """
    if t == meta[1]:
        return
    count = int(meta[0])
    if count > 0 and t <= meta[2]:
        count = 0                   # a new run
    if count == 0:
        meta[2] = t
        first_state[:] = x
    i = count % times.size
    times[i] = t
    states[i, :] = x
    residuals[i] = residual
    meta[0] = count + 1
    meta[1] = t


@kernel
def state_feedback(ueq, gain, xd, xeq):
    """``u = ueq - gain (xd - xeq)``."""
    return ueq - matvec(gain, xd - xeq)


@kernel
def tracking_demand(x, r, rdot, rddot, pos, vel, Kp, Kd):
    """``R'' - Kd (v - R') - Kp (p - R)``: what dynamic inversion asks of
    the velocity rows."""
    return rddot - matvec(Kd, x[vel] - rdot) - matvec(Kp, x[pos] - r)


@kernel
def affine_inverse(q, B, desired, limit, max_condition):
    """``w`` with ``q + B w = desired``, clipped to ``|w| <= limit``, and the
    number clipped; ``w = 0`` where ``B`` is singular."""
    Binv = invert(B, max_condition)
    w = np.zeros(q.size) if Binv.size == 0 else matvec(Binv, desired - q)
    clipped = 0
    for k in range(w.size):
        if abs(w[k]) > limit:
            clipped += 1
            w[k] = math.copysign(limit, w[k])
    return w, clipped


@kernel
def sinusoid(amplitude, omega, order, t):
    """``amplitude sin(omega t)`` (order 0), or its first or second
    derivative."""
    if order == 0:
        return amplitude * np.sin(omega * t)
    if order == 1:
        return amplitude * omega * np.cos(omega * t)
    return -amplitude * omega ** 2 * np.sin(omega * t)


class Kernels(types.SimpleNamespace):
    """A set of kernels, pickled by name: `plain` or `compiled` of this module.

    The plain twins are made with `types.FunctionType` and cannot be found
    by pickle; a block holding a set pickles the name and finds the set
    again on unpickling.
    """

    def __init__(self, name, functions):
        super().__init__(**functions)
        self._name = name

    def __reduce__(self):
        return kernel_set, (self._name,)


def kernel_set(name):
    """The kernel set called `name` ('plain' or 'compiled')."""
    if name not in ('plain', 'compiled'):
        raise ValueError(f"no kernel set {name!r}")
    return globals()[name]


def _uncompiled():
    """The kernels' plain twins, resolving their calls to each other."""
    namespace = dict(globals())
    for name, fun in _SOURCES.items():
        namespace[name] = types.FunctionType(fun.__code__, namespace, name,
                                             fun.__defaults__)
    return Kernels('plain', {**_PRIMITIVES, **{name: namespace[name]
                                               for name in _SOURCES}})


#: The uncompiled kernels, for designs with Python objects (see above)
plain = _uncompiled()


#: The compiled kernels (the plain functions themselves without numba)
compiled = Kernels('compiled', {**_PRIMITIVES, **{
    name: globals()[name] for name in _SOURCES}})


def select(choice, python, what):
    """The kernels a block runs on: the one rule of the package.

    Compiled when numba is installed and the design needs no Python object
    (`python`: a factor without a code, or a callback in the solve).
    `choice` is the user's ``compiled=``: None, when it can; True, raise
    if it cannot; False, never.
    """
    if choice is not None and not isinstance(choice, (bool, np.bool_)):
        raise ct.ControlArgument(
            f"compiled: expected None, True or False, got {choice!r}")
    can = numba is not None and not python
    if choice and not can:
        raise ct.ControlArgument(
            f"compiled: the compiled {what} needs numba (pip install "
            f"neuroadapt_ctrl[fast]), factors of the built-in families "
            f"('trig', 'sin', PolynomialFactor, GaussianFactor) and"
            f" keep_residual=False")
    return compiled if can and choice is not False else plain
