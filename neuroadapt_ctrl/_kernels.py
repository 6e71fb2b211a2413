"""Compiled kernels of the control solve and the adaptive law (optional).

With numba installed (the ``fast`` extra), a model-following controller
whose bases use only the paper's factors (``'trig'``, ``'sin'``) goes from
its inputs (and the user's f*, f0 and G) to its outputs in one compiled
call: H, the weights folded at X, the fixed-point iteration and the packed,
always-finite outputs, with `control_target` and `pack_outputs` compiled
from the numpy path's own functions.  The numpy path computes the same
numbers and is used everywhere else; setting the environment variable
``NEUROADAPT_NO_NUMBA=1`` forces it.  Every call goes through numba's
dispatcher, about 5 us here for these argument lists: fewer, larger calls.
"""

import os

import numpy as np
import control as ct

from .basis import SineFactor, TrigFactor
from .solver import condition_number, control_target, pack_outputs

__all__ = []

try:
    if os.environ.get('NEUROADAPT_NO_NUMBA'):
        raise ImportError
    import numba
except ImportError:     # pragma: no cover - depends on the machine
    numba = None

#: Factor classes the kernel knows, by code: values [1, sin z (, cos z)]
_CODES = {TrigFactor: 0, SineFactor: 1}


def available():
    """Whether the compiled kernel can be used on this machine."""
    return numba is not None


def kernel_args(networks, ninputs, compiled, applies=True, what='kernel'):
    """Arguments for the kernels, or None for the numpy path.

    `compiled` is the user's choice (None: when it can, True: must, False:
    never); `applies` says whether the caller's options allow a kernel.
    """
    structure = Structure(networks, ninputs) if available() else None
    can = structure is not None and structure.supported and applies
    if compiled and not can:
        raise ct.ControlArgument(
            f"compiled: the compiled {what} needs numba (pip install "
            f"neuroadapt_ctrl[fast]) and bases of 'trig'/'sin' factors"
            + ("" if applies else ", solver='fixed-point', keep_residual="
               "False and a basis with a control input"))
    return structure.args() if can and compiled is not False else None


class Structure:
    """The networks' layout as flat arrays the kernel reads."""

    def __init__(self, networks, ninputs):
        active = [(i, b, s) for i, (b, s) in
                  enumerate(zip(networks.bases, networks.slices))
                  if b is not None]
        factors = [f for _, b, _ in active
                   for f in b._state_factors + b._control_factors]
        self.supported = bool(active) and all(
            type(f) in _CODES for f in factors)
        if not self.supported:
            return
        count = len(active)
        kmax = max(max(len(b._state_factors), len(b._control_factors), 1)
                   for _, b, _ in active)
        pmax = max(max(b.state_size, b.control_size) for _, b, _ in active)
        self.channel = np.array([i for i, _, _ in active], dtype=np.int64)
        self.offset = np.array([s.start for _, _, s in active], dtype=np.int64)
        shape = (2, count, kmax)
        self.nfactors = np.zeros((2, count), dtype=np.int64)
        self.size = np.zeros((2, count), dtype=np.int64)
        self.index = np.zeros(shape, dtype=np.int64)     # into x or V
        self.code = np.zeros(shape, dtype=np.int64)
        self.table = np.zeros((2, count, pmax, kmax), dtype=np.int64)
        # channels with the same control part share one Phi_v per iteration
        keys = {}
        self.group = np.zeros(count, dtype=np.int64)
        for r, (_, basis, _) in enumerate(active):
            self.group[r] = keys.setdefault(basis.control_key, len(keys))
            parts = ((basis._state_factors, basis.state_indices),
                     (basis._control_factors, np.concatenate(
                         [basis.u_indices, ninputs + basis.us_indices])))
            for part, (facs, idx) in enumerate(parts):
                k = len(facs)
                self.nfactors[part, r] = k
                self.size[part, r] = int(np.prod([f.size for f in facs]))
                if k:
                    self.index[part, r, :k] = idx
                    self.code[part, r, :k] = [_CODES[type(f)] for f in facs]
                    multi = np.indices([f.size for f in facs]).reshape(k, -1).T
                    self.table[part, r, :len(multi), :k] = multi
        self.ngroups = len(keys)
        self.nstates = networks.nstates
        self.pmax = pmax

    def args(self):
        return (self.channel, self.offset, self.nfactors, self.size,
                self.index, self.code, self.table, self.group, self.ngroups,
                self.nstates, self.pmax)


if numba is not None:
    @numba.njit(cache=True)
    def _features(z, part, r, nfactors, size, index, code, table, out):
        """Product-table features of channel row r, part 0 (x) or 1 (V)."""
        k = nfactors[part, r]
        sines = np.empty(k)
        cosines = np.empty(k)
        for l in range(k):
            value = z[index[part, r, l]]
            sines[l] = np.sin(value)
            cosines[l] = np.cos(value)
        for j in range(size[part, r]):
            acc = 1.0
            for l in range(k):
                e = table[part, r, j, l]
                if e == 1:
                    acc *= sines[l]
                elif e == 2:
                    acc *= cosines[l]
            out[j] = acc
        return size[part, r]

    @numba.njit(cache=True)
    def _dhat(V, folded, channel, nfactors, size, index, code, table, group,
              ngroups, nstates, pmax, out):
        phi = np.empty((ngroups, pmax))
        done = np.zeros(ngroups, dtype=np.bool_)
        out[:] = 0.0
        for r in range(channel.size):
            g = group[r]
            if not done[g]:
                _features(V, 1, r, nfactors, size, index, code, table, phi[g])
                done[g] = True
            acc = 0.0
            for v in range(size[1, r]):
                acc += folded[r, v] * phi[g, v]
            out[channel[r]] = acc

    @numba.njit(cache=True)
    def _matvec(A, v):
        # plain loops: BLAS's call overhead dominates for these small G
        out = np.zeros(A.shape[0])
        for i in range(A.shape[0]):
            acc = 0.0
            for j in range(A.shape[1]):
                acc += A[i, j] * v[j]
            out[i] = acc
        return out

    @numba.njit(cache=True)
    def _inverse(A):
        # Gauss-Jordan with partial pivoting; empty when a pivot is zero
        # (np.linalg.inv would raise inside compiled code)
        n = A.shape[0]
        M = A.copy()
        inv = np.eye(n)
        for c in range(n):
            p = c + np.argmax(np.abs(M[c:, c]))
            if M[p, c] == 0.0:
                return np.zeros((0, 0))
            for j in range(n):
                M[c, j], M[p, j] = M[p, j], M[c, j]
                inv[c, j], inv[p, j] = inv[p, j], inv[c, j]
            pivot = M[c, c]
            for j in range(n):
                M[c, j] /= pivot
                inv[c, j] /= pivot
            for r in range(n):
                if r != c and M[r, c] != 0.0:
                    factor = M[r, c]
                    for j in range(n):
                        M[r, j] -= factor * M[c, j]
                        inv[r, j] -= factor * inv[c, j]
        return inv

    _condition_number = numba.njit(cache=True)(condition_number)
    _control_target = numba.njit(cache=True)(control_target)
    _pack_outputs = numba.njit(cache=True)(pack_outputs)

    @numba.njit(cache=True)
    def solve(inputs, fstar, f0, G, Ginv, K, tol, maxiter, max_condition,
              ninputs, channel, offset, nfactors, size, index, code, table,
              group, ngroups, nstates, pmax):
        """The controller's outputs from its inputs ``[x, xa, xd, ud, W]``.

        ``H`` from `fstar`, `f0` and `K`, then the fixed-point solve from
        ``V0 = [ud; 0]``; an empty `Ginv` means: invert `G` here.
        """
        n = nstates
        x, xa, xd = inputs[:n], inputs[n:2 * n], inputs[2 * n:3 * n]
        W = inputs[3 * n + ninputs:]
        V0 = np.zeros(n)
        V0[:ninputs] = inputs[3 * n:3 * n + ninputs]
        H = _control_target(fstar, f0, K, x, xa, xd)
        V, d, iterations, residual, status, rate = _fixed_point(
            x, W, H, G, Ginv, V0, tol, maxiter, max_condition, channel,
            offset, nfactors, size, index, code, table, group, ngroups,
            nstates, pmax)
        return _pack_outputs(V, d, iterations, residual, status, rate)

    @numba.njit(cache=True)
    def _fixed_point(x, W, H, G, Ginv, V0, tol, maxiter, max_condition,
                     channel, offset, nfactors, size, index, code, table,
                     group, ngroups, nstates, pmax):
        """Fold the weights at X, iterate V = G^-1 (H - dhat(V))."""
        d = np.zeros(nstates)
        if not (np.all(np.isfinite(G)) and np.all(np.isfinite(H))):
            return V0.copy(), d, 0, np.inf, 3, 0.0
        if Ginv.size == 0:
            Ginv = _inverse(G)
            # the numpy path's test: 1-norm condition number (or singular)
            if Ginv.size == 0 or not (_condition_number(G, Ginv)
                                      < max_condition):
                return V0.copy(), d, 0, np.inf, 2, 0.0
        count = channel.size
        folded = np.zeros((count, pmax))
        phi_x = np.empty(pmax)
        for r in range(count):
            ps = _features(x, 0, r, nfactors, size, index, code, table, phi_x)
            pv = size[1, r]
            base = offset[r]
            for s in range(ps):
                for v in range(pv):
                    folded[r, v] += phi_x[s] * W[base + s * pv + v]
        scale = tol * max(1.0, np.max(np.abs(H)))
        V = V0.copy()
        _dhat(V, folded, channel, nfactors, size, index, code, table, group,
              ngroups, nstates, pmax, d)
        residual = np.inf
        last = rate = 0.0
        for k in range(maxiter + 1):
            residual = np.max(np.abs(_matvec(G, V) + d - H))
            if not np.isfinite(residual):
                return V, d, k, residual, 3, rate
            if residual <= scale:
                return V, d, k, residual, 0, rate
            if k == maxiter:
                break
            V_new = _matvec(Ginv, H - d)
            length = np.max(np.abs(V_new - V))
            if last > 0 and np.isfinite(length):
                rate = length / last
            last = length
            V = V_new
            _dhat(V, folded, channel, nfactors, size, index, code, table,
                  group, ngroups, nstates, pmax, d)
        return V, d, maxiter, residual, 1, rate

    @numba.njit(cache=True)
    def weight_rates(x, V, W, error, gamma, leak, channel, offset, nfactors,
                     size, index, code, table, group, ngroups, nstates, pmax):
        """The adaptive law: gamma_i e_i Phi_i(X, V) - gamma_i sigma_i W_i."""
        dW = np.zeros(W.size)
        phi_x = np.empty(pmax)
        phi_v = np.empty(pmax)
        for r in range(channel.size):
            i = channel[r]
            ps = _features(x, 0, r, nfactors, size, index, code, table, phi_x)
            pv = _features(V, 1, r, nfactors, size, index, code, table, phi_v)
            base = offset[r]
            rate = gamma[i] * error[i]
            for s in range(ps):
                scaled = rate * phi_x[s]
                for v in range(pv):
                    k = base + s * pv + v
                    dW[k] = scaled * phi_v[v] - leak[i] * W[k]
        return dW
else:   # pragma: no cover
    solve = weight_rates = None
