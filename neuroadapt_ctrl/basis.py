"""Basis functions of the linear-in-weights networks.

The paper's basis (eqs. 35-36) is a Kronecker product of small factor
vectors, one per chosen input: ``[1, sin z, cos z]`` or ``[1, sin z]``.
Factor families are classes with ``size``, ``__call__`` and ``derivative``;
a new family (polynomial, radial basis) is a new subclass of `Factor`.

Because the state factors come first, the basis separates as
``Phi(X, V) = kron(Phi_x(X), Phi_v(V))``.  The control solver relies on it:
for a fixed state, a network output is ``Phi_x(X)^T M Phi_v(V)`` with ``M``
the reshaped weights, so an iteration only evaluates the small ``Phi_v``.
"""

import math

import numpy as np
import control as ct

from ._validation import positive_int

__all__ = ['Factor', 'TrigFactor', 'SineFactor', 'PolynomialFactor',
           'KroneckerBasis']


class Factor:
    """A factor vector ``c(z)`` of a scalar input ``z``.

    Subclasses set `size` and `lipschitz` and implement `__call__` and
    `derivative`, both vectorised: an input of shape ``s`` gives an output
    of shape ``s + (size,)``.

    Attributes
    ----------
    size : int
        Length of the factor vector.
    lipschitz : float
        A Lipschitz constant of ``z -> c(z)`` in the 2-norm (a bound on
        ``||c'(z)||_2`` over all ``z``).
    bound : float
        A bound on ``||c(z)||_2`` over all ``z``.

    Examples
    --------
    A factor of Gaussian bumps, usable in any `KroneckerBasis`:

    >>> import numpy as np
    >>> import neuroadapt_ctrl as nac
    >>> class Bumps(nac.Factor):
    ...     centres = np.array([-1.0, 0.0, 1.0])
    ...     size = 3
    ...     lipschitz = np.sqrt(3 * 2 / np.e)
    ...     bound = np.sqrt(3)
    ...     def __call__(self, z):
    ...         return np.exp(-(np.asarray(z)[..., None] - self.centres) ** 2)
    ...     def derivative(self, z):
    ...         d = np.asarray(z)[..., None] - self.centres
    ...         return -2 * d * np.exp(-d ** 2)
    >>> nac.KroneckerBasis(x={0: Bumps()}, us={0: 'sin'}).size
    6
    """

    size = 0
    lipschitz = np.inf
    bound = np.inf

    def __call__(self, z):
        raise NotImplementedError

    def derivative(self, z):
        """Derivative ``dc/dz``, same shape as ``self(z)``."""
        raise NotImplementedError

    def __repr__(self):
        return f"{type(self).__name__}()"

    def __eq__(self, other):
        return type(self) is type(other) and vars(self) == vars(other)

    def __hash__(self):
        return hash((type(self), tuple(sorted(vars(self).items()))))


class TrigFactor(Factor):
    """The paper's factor ``[1, sin z, cos z]``.

    Examples
    --------
    >>> import numpy as np
    >>> from neuroadapt_ctrl import TrigFactor
    >>> TrigFactor()(np.pi / 2).round(12)
    array([1., 1., 0.])
    """

    size = 3
    lipschitz = 1.0     # ||(0, cos z, -sin z)|| = 1
    bound = math.sqrt(2.0)

    def __call__(self, z):
        if np.ndim(z) == 0:     # the solver's case: skip array building
            return np.array([1.0, math.sin(z), math.cos(z)])
        z = np.asarray(z, dtype=float)
        out = np.empty(z.shape + (3,))
        out[..., 0] = 1.0
        np.sin(z, out=out[..., 1])
        np.cos(z, out=out[..., 2])
        return out

    def derivative(self, z):
        z = np.asarray(z, dtype=float)
        return np.stack([np.zeros_like(z), np.cos(z), -np.sin(z)], axis=-1)


class SineFactor(Factor):
    """The paper's factor ``[1, sin z]``.

    Examples
    --------
    >>> from neuroadapt_ctrl import SineFactor
    >>> SineFactor()(0.0)
    array([1., 0.])
    """

    size = 2
    lipschitz = 1.0
    bound = math.sqrt(2.0)

    def __call__(self, z):
        if np.ndim(z) == 0:
            return np.array([1.0, math.sin(z)])
        z = np.asarray(z, dtype=float)
        out = np.empty(z.shape + (2,))
        out[..., 0] = 1.0
        np.sin(z, out=out[..., 1])
        return out

    def derivative(self, z):
        z = np.asarray(z, dtype=float)
        return np.stack([np.zeros_like(z), np.cos(z)], axis=-1)


class PolynomialFactor(Factor):
    """Monomials ``[1, z, z**2, ..., z**degree]``.

    Not globally Lipschitz for ``degree > 1`` (`lipschitz` is ``inf``).

    Parameters
    ----------
    degree : int
        Highest power, at least 1.

    Examples
    --------
    >>> from neuroadapt_ctrl import PolynomialFactor
    >>> PolynomialFactor(2)(3.0)
    array([1., 3., 9.])
    """

    def __init__(self, degree):
        self.degree = positive_int(degree, 'degree')
        self.size = self.degree + 1
        self.lipschitz = 1.0 if self.degree == 1 else np.inf

    def __call__(self, z):
        z = np.asarray(z, dtype=float)
        return z[..., None] ** np.arange(self.size)

    def derivative(self, z):
        z = np.asarray(z, dtype=float)
        powers = np.arange(self.size)
        return powers * z[..., None] ** np.maximum(powers - 1, 0)

    def __repr__(self):
        return f"PolynomialFactor({self.degree})"


_NAMED_FACTORS = {'trig': TrigFactor, 'sin': SineFactor}


def _as_factor(spec, where):
    if isinstance(spec, Factor):
        return spec
    if isinstance(spec, str) and spec in _NAMED_FACTORS:
        return _NAMED_FACTORS[spec]()
    raise ct.ControlArgument(
        f"{where}: expected a Factor or one of {sorted(_NAMED_FACTORS)}, "
        f"got {spec!r}")


def _as_factor_list(spec, signal):
    """Normalise ``{index: factor}`` or ``[(index, factor), ...]``."""
    if spec is None:
        return []
    try:
        items = [(index, factor) for index, factor in
                 (spec.items() if isinstance(spec, dict) else spec)]
    except (TypeError, ValueError):
        raise ct.ControlArgument(
            f"{signal}: expected a dict {{index: factor}} or a list of "
            f"(index, factor) pairs, got {spec!r}") from None
    out = []
    for index, factor in items:
        if isinstance(index, bool) or not isinstance(index, (int, np.integer)) \
                or index < 0:
            raise ct.ControlArgument(
                f"{signal}: expected non-negative integer indices, got "
                f"{index!r}")
        out.append((int(index), _as_factor(factor, f"{signal}[{index}]")))
    indices = [i for i, _ in out]
    if len(set(indices)) != len(indices):
        raise ct.ControlArgument(
            f"{signal}: each index may appear once, got {indices}")
    return out


def _kron_chain(vectors):
    """Row-wise ``kron(v1, kron(v2, ...))`` by outer products.

    Each vector has shape ``batch + (p_k,)``; the result ``batch + (prod p_k,)``.
    """
    out = vectors[0]
    for vec in vectors[1:]:
        out = (out[..., :, None] * vec[..., None, :]).reshape(
            out.shape[:-1] + (-1,))
    return out


class _ProductTable:
    """``kron(c_1(z_1), ..., c_k(z_k))`` at one point, by one gather and product
    (or by outer products, where those are faster).

    Row ``j`` of `index` is the multi-index (C order, as ``np.kron``) of
    term ``j``; the factor values sit in a ``(k, max size)`` matrix, filled
    with one vectorised call per distinct factor.
    """

    def __init__(self, factors):
        self.factors = factors
        sizes = [f.size for f in factors]
        self.index = np.indices(sizes).reshape(len(sizes), -1).T
        self.rows = np.broadcast_to(np.arange(len(sizes)), self.index.shape)
        self.width = max(sizes)
        groups = {}
        for k, f in enumerate(factors):
            groups.setdefault(f, []).append(k)
        self.groups = [(f, np.array(pos)) for f, pos in groups.items()]
        self.single = len(self.groups) == 1

    def matrix(self, z, derivative=False):
        """Factor values (or derivatives) as a ``(k, width)`` matrix."""
        if self.single:
            f = self.groups[0][0]
            return f.derivative(z) if derivative else f(z)
        F = np.zeros((len(self.factors), self.width))
        for f, pos in self.groups:
            F[pos, :f.size] = f.derivative(z[pos]) if derivative else f(z[pos])
        return F

    def values(self, z):
        # Measured: up to three factors, scalar calls and outer products
        # are fastest; then the gather, up to 256 terms; then outer products
        if len(self.factors) <= 3:
            out = self.factors[0](z[0])
            for f, value in zip(self.factors[1:], z[1:]):
                out = np.multiply.outer(out, f(value)).ravel()
            return out
        F = self.matrix(z)
        if len(self.index) > 256:
            # large tables: a chain of outer products beats the gather
            out = F[0, :self.factors[0].size]
            for k in range(1, len(self.factors)):
                out = np.multiply.outer(
                    out, F[k, :self.factors[k].size]).ravel()
            return out
        return np.prod(F[self.rows, self.index], axis=1)

    def jacobian(self, z):
        terms = self.matrix(z)[self.rows, self.index]
        slopes = self.matrix(z, derivative=True)[self.rows, self.index]
        columns = []
        for k in range(terms.shape[1]):
            mixed = terms.copy()
            mixed[:, k] = slopes[:, k]
            columns.append(np.prod(mixed, axis=1))
        return np.stack(columns, axis=-1)


class KroneckerBasis:
    """Kronecker product basis ``Phi(X, U, Us)`` of one network channel.

    The product is taken in the order: state factors, then control factors,
    then slack factors, each group in the order given, as in the paper's
    eqs. (71) and (79-80).

    Parameters
    ----------
    x, u, us : dict or list of (int, factor), optional
        The factors of each input: ``{index: factor}`` where ``factor`` is
        ``'trig'`` (``[1, sin z, cos z]``), ``'sin'`` (``[1, sin z]``) or a
        `Factor` instance.  ``u`` indexes the plant control, ``us`` the slack
        controls.

    Attributes
    ----------
    size : int
        Number of basis functions (length of the weight vector).
    state_size, control_size : int
        Lengths of the state part ``Phi_x`` and control part ``Phi_v``,
        ``size = state_size * control_size``.
    depends_on_control : bool
        True when ``u`` or ``us`` factors are present (the control solve
        then needs an iteration).

    Notes
    -----
    ``Phi(X, V) = kron(Phi_x(X), Phi_v(V))`` where ``Phi_x`` is the product
    of the state factors and ``Phi_v`` of the control and slack factors
    (``[1]`` when there are none).

    Examples
    --------
    The Van der Pol basis of the paper (eq. 71), 27 terms:

    >>> import numpy as np
    >>> import neuroadapt_ctrl as nac
    >>> basis = nac.KroneckerBasis(x={0: 'trig', 1: 'trig'}, us={0: 'trig'})
    >>> basis.size, basis.state_size, basis.control_size
    (27, 9, 3)
    >>> phi = basis([0.0, 0.0], u=[0.0], us=[0.0])
    >>> phi[:4]
    array([1., 0., 1., 0.])
    """

    def __init__(self, x=None, u=None, us=None):
        self._x = _as_factor_list(x, 'x')
        self._u = _as_factor_list(u, 'u')
        self._us = _as_factor_list(us, 'us')
        if not (self._x or self._u or self._us):
            raise ct.ControlArgument(
                "KroneckerBasis: expected at least one factor in x, u or us")
        self.state_indices = np.array([i for i, _ in self._x], dtype=int)
        self.u_indices = np.array([i for i, _ in self._u], dtype=int)
        self.us_indices = np.array([i for i, _ in self._us], dtype=int)
        self._state_factors = [f for _, f in self._x]
        self._control_factors = [f for _, f in self._u + self._us]
        self.state_size = int(np.prod([f.size for f in self._state_factors]))
        self.control_size = int(np.prod(
            [f.size for f in self._control_factors]))
        self.size = self.state_size * self.control_size
        self.depends_on_control = bool(self._control_factors)
        # Bases with equal keys have equal control parts Phi_v
        self.control_key = (tuple(self._u), tuple(self._us))
        self._state_table = _ProductTable(self._state_factors) \
            if self._state_factors else None
        self._control_table = _ProductTable(self._control_factors) \
            if self._control_factors else None
        self._v_index = {}

    def __repr__(self):
        def fmt(items):
            return "{" + ", ".join(f"{i}: {f!r}" for i, f in items) + "}"
        parts = [f"{name}={fmt(items)}" for name, items in
                 (('x', self._x), ('u', self._u), ('us', self._us)) if items]
        return f"KroneckerBasis({', '.join(parts)})"

    def check_sizes(self, nstates, ninputs, nslack, name='basis'):
        """Raise if an index is out of range for the given signal sizes."""
        for signal, indices, size in (('x', self.state_indices, nstates),
                                      ('u', self.u_indices, ninputs),
                                      ('us', self.us_indices, nslack)):
            if indices.size and indices.max() >= size:
                raise ct.ControlDimension(
                    f"{name}: {signal} index {indices.max()} out of range "
                    f"for a signal of size {size}")

    def state_features(self, x):
        """State part ``Phi_x(X)``: shape ``x.shape[:-1] + (state_size,)``."""
        x = np.asarray(x, dtype=float)
        if not self._state_factors:
            return np.ones(x.shape[:-1] + (1,))
        if x.ndim == 1:
            return self._state_table.values(x[self.state_indices])
        return _kron_chain([f(x[..., i]) for i, f in self._x])

    def _control_inputs(self, u, us):
        if not self._us:
            return np.asarray(u, dtype=float)[..., self.u_indices]
        if not self._u:
            return np.asarray(us, dtype=float)[..., self.us_indices]
        return np.concatenate(
            [np.asarray(u, dtype=float)[..., self.u_indices],
             np.asarray(us, dtype=float)[..., self.us_indices]], axis=-1)

    def control_features(self, u=None, us=None):
        """Control part ``Phi_v(U, Us)``: shape ``batch + (control_size,)``."""
        if not self._control_factors:
            batch = np.shape(u)[:-1] if u is not None else ()
            return np.ones(batch + (1,))
        z = self._control_inputs(u, us)
        if z.ndim == 1:
            return self._control_table.values(z)
        return _kron_chain(
            [f(z[..., k]) for k, f in enumerate(self._control_factors)])

    def control_features_at(self, V, ninputs):
        """``Phi_v`` at one augmented control ``V = [U; Us]`` (1-D).

        The solver's hot path: one gather from `V`, no concatenation.
        """
        if not self._control_factors:
            return np.ones(1)
        index = self._v_index.get(ninputs)
        if index is None:
            index = self._v_index[ninputs] = np.concatenate(
                [self.u_indices, ninputs + self.us_indices])
        return self._control_table.values(V[index])

    def control_jacobian_at(self, V, ninputs):
        """Derivative of `control_features_at` with respect to ``V``.

        Returns
        -------
        jac : ndarray, shape (control_size, len(V))
        """
        jac = np.zeros((self.control_size, len(V)))
        if self._control_factors:
            self.control_features_at(V, ninputs)     # fills the index cache
            index = self._v_index[ninputs]
            jac[:, index] = self._control_table.jacobian(V[index])
        return jac

    def control_jacobian(self, u=None, us=None):
        """Derivative of ``Phi_v`` with respect to its inputs.

        Returns
        -------
        jac : ndarray, shape ``batch + (control_size, len(u_indices) + len(us_indices))``
            Column ``k`` is the derivative with respect to the ``k``-th
            control input the basis uses (the ``u`` indices, then ``us``).
        """
        if not self._control_factors:
            raise ct.ControlArgument(
                "control_jacobian: the basis has no control factors")
        z = self._control_inputs(u, us)
        values = [f(z[..., k]) for k, f in enumerate(self._control_factors)]
        derivs = [f.derivative(z[..., k])
                  for k, f in enumerate(self._control_factors)]
        columns = [_kron_chain(values[:k] + [derivs[k]] + values[k + 1:])
                   for k in range(len(values))]
        return np.stack(columns, axis=-1)

    def control_lipschitz(self):
        """A Lipschitz constant of ``V -> Phi(X, V)``, valid for every ``X``.

        ``sup ||Phi_x|| * sqrt(sum_l (L_l prod_{m != l} B_m)^2)`` with
        ``L``, ``B`` the factors' `lipschitz` and `bound`: the Frobenius
        norm of the Jacobian, bounded column by column.  Not 1 in general,
        as the paper's appendix assumes.

        Returns
        -------
        float
            0 when the basis has no control factors.

        Examples
        --------
        >>> import neuroadapt_ctrl as nac
        >>> basis = nac.KroneckerBasis(x={0: 'trig', 1: 'trig'}, us={0: 'trig'})
        >>> round(basis.control_lipschitz(), 12)     # ||Phi_x|| <= 2, L = 1
        2.0
        """
        if not self._control_factors:
            return 0.0
        state = float(np.prod([f.bound for f in self._state_factors]))
        bounds = np.array([f.bound for f in self._control_factors])
        columns = [f.lipschitz * np.prod(np.delete(bounds, k))
                   for k, f in enumerate(self._control_factors)]
        return state * float(np.sqrt(np.sum(np.square(columns))))

    def __call__(self, x, u=None, us=None):
        """Full basis ``Phi(X, U, Us)``: shape ``batch + (size,)``."""
        return _kron_chain([self.state_features(x),
                            self.control_features(u, us)]) \
            if self.depends_on_control else self.state_features(x)
