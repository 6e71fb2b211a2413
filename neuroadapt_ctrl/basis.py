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

from ._validation import (_short, as_finite_array, flag, positive_float,
                          positive_int)
from . import _kernels
from ._kernels import CUSTOM, GAUSS, POLY, SINE, TRIG, read_only

__all__ = ['Factor', 'TrigFactor', 'SineFactor', 'PolynomialFactor',
           'GaussianFactor', 'KroneckerBasis']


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
    #: The kernels' code of the family (`CUSTOM`: evaluated in Python)
    code = CUSTOM
    #: The family's parameter vector in the kernels (see `_kernels`)
    param = np.zeros(0)
    #: Where a basis evaluates the factor it sees ``(z - offset) / scale``
    offset = 0.0
    scale = 1.0

    def scaled(self, offset, scale):
        """This factor of the normalised input ``(z - offset) / scale``.

        A basis evaluates the copy at ``(z - offset) / scale``, so that a
        signal of 350 K about 340 K with a range of 10 K reaches ``sin``
        as about 1 (see `OperatingRegion`).

        Parameters
        ----------
        offset : float
            The signal's centre, in its units.
        scale : float
            Its half-range (positive), in its units.

        Returns
        -------
        Factor

        Examples
        --------
        >>> import numpy as np
        >>> import neuroadapt_ctrl as nac
        >>> basis = nac.KroneckerBasis(x={0: nac.TrigFactor().scaled(340, 10)})
        >>> basis([350.0]).round(4)         # [1, sin 1, cos 1]
        array([1.    , 0.8415, 0.5403])
        """
        scale = positive_float(scale, 'scale')
        offset = float(as_finite_array(offset, 'offset', ()))
        copy = object.__new__(type(self))
        vars(copy).update(vars(self))
        copy.offset, copy.scale = offset, scale
        copy.lipschitz = self.lipschitz / scale * self.scale
        return copy

    def kernel_param(self):
        """``[offset, scale]`` and the family's `param`: the kernels' row."""
        return np.concatenate([[self.offset, self.scale],
                               np.ravel(self.param)])

    def __call__(self, z):
        raise NotImplementedError

    def derivative(self, z):
        """Derivative ``dc/dz``, same shape as ``self(z)``."""
        raise NotImplementedError

    def _scaling(self):
        return "" if (self.offset, self.scale) == (0.0, 1.0) else \
            f".scaled({self.offset:g}, {self.scale:g})"

    def __repr__(self):
        return f"{type(self).__name__}(){self._scaling()}"

    def __eq__(self, other):
        if type(self) is not type(other) or vars(self).keys() != \
                vars(other).keys():
            return False
        return all(np.array_equal(a, vars(other)[k])
                   for k, a in vars(self).items())

    def __hash__(self):
        # equal factors have the same type and size (array attributes
        # have no hash of their own)
        return hash((type(self), self.size))


class _CodedFactor(Factor):
    """A family the kernels evaluate by its `code`: one source for both."""

    def _evaluate(self, z, slope):
        z = as_finite_array(z, 'z')
        if z.ndim == 0:
            return _kernels.factor_values(self.code, self.kernel_param(),
                                          float(z),
                                          slope)
        param = self.kernel_param()
        values = [_kernels.factor_values(self.code, param, value, slope)
                  for value in z.ravel().tolist()]
        return np.array(values).reshape(z.shape + (self.size,))

    def __call__(self, z):
        return self._evaluate(z, False)

    def derivative(self, z):
        return self._evaluate(z, True)


class TrigFactor(_CodedFactor):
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
    code = TRIG


class SineFactor(_CodedFactor):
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
    code = SINE


class PolynomialFactor(_CodedFactor):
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

    code = POLY

    def __init__(self, degree):
        self.degree = positive_int(degree, 'degree')
        self.size = self.degree + 1
        self.lipschitz = 1.0 if self.degree == 1 else np.inf
        self.param = np.array([float(self.degree)])

    def __repr__(self):
        return f"PolynomialFactor({self.degree}){self._scaling()}"


class GaussianFactor(_CodedFactor):
    """Gaussian radial basis functions ``exp(-(z - c_k)^2 / (2 w^2))``.

    Parameters
    ----------
    centres : array_like
        The centres ``c_k`` (finite, at least one).
    width : float
        The common width ``w`` (positive).
    bias : bool
        Lead with a constant 1, as the paper's factors do, so that a
        Kronecker product keeps the other factors' terms alone.

    Notes
    -----
    Each bump is at most 1 and its slope at most ``1 / (w sqrt(e))``, so
    `bound` is ``sqrt(size)`` and `lipschitz` ``sqrt(count) / (w sqrt(e))``.
    `GaussianFactor.grid` spreads centres evenly over an operating range.

    Examples
    --------
    >>> import numpy as np
    >>> import neuroadapt_ctrl as nac
    >>> rbf = nac.GaussianFactor([-1.0, 0.0, 1.0], width=1.0)
    >>> rbf(0.0).round(4)
    array([1.    , 0.6065, 1.    , 0.6065])
    >>> rbf.size, rbf == nac.GaussianFactor([-1, 0, 1], 1.0)
    (4, True)
    """

    code = GAUSS

    def __init__(self, centres, width, bias=True):
        self.centres = as_finite_array(centres, 'centres')
        if self.centres.ndim > 1:     # flattened, each entry a centre
            raise ct.ControlDimension(
                f"centres: expected a 1-D sequence of numbers (a factor is of "
                f"one variable; a KroneckerBasis gives each variable its "
                f"factor), got shape {self.centres.shape}: "
                f"{_short(centres)}")
        self.centres = self.centres.reshape(-1)
        if not self.centres.size:
            raise ct.ControlArgument("centres: expected at least one centre")
        self.width = positive_float(width, 'width')
        self.bias = flag(bias, 'bias')
        count = self.centres.size
        self.size = count + self.bias
        self.bound = math.sqrt(self.size)
        self.lipschitz = math.sqrt(count) / (self.width * math.sqrt(math.e))
        self.param = np.concatenate([[self.width, float(self.bias), count],
                                     self.centres])

    @classmethod
    def grid(cls, low, high, count, width=None, bias=True):
        """`count` centres evenly over ``[low, high]``; the width defaults
        to their spacing (neighbouring bumps cross at ``exp(-1/8)``)."""
        count = positive_int(count, 'count')
        bounds = (low, high)
        numbers = all(np.ndim(v) == 0 and not isinstance(
            v, (str, bytes, bool, np.bool_)) for v in bounds)
        try:
            low, high = (float(v) for v in bounds) if numbers else (0.0, 0.0)
        except (TypeError, ValueError):
            low = high = 0.0
        if not (np.isfinite(low) and np.isfinite(high) and high > low):
            raise ct.ControlArgument(
                f"low, high: expected finite numbers with low < high, got "
                f"{_short(bounds[0])}, {_short(bounds[1])}")
        centres = np.linspace(low, high, count)
        if width is None:
            width = (high - low) / max(count - 1, 1)
        return cls(centres, width, bias=bias)

    def __repr__(self):
        return (f"GaussianFactor({np.array2string(self.centres, precision=4)},"
                f" width={self.width:g}, bias={self.bias}){self._scaling()}")


_NAMED_FACTORS = {'trig': TrigFactor, 'sin': SineFactor}

#: The most features a `KroneckerBasis` may have.  Each channel holds a
#: weight vector of that length (plus its adaptive-law state and, for the
#: Jacobians, copies of it), so 10**7 features are already ~80 MB per
#: vector: beyond that a basis cannot be simulated on a usual machine, and
#: its size is most likely a mistake (one factor per state of a large
#: model, whose Kronecker product grows as 3**n for 'trig').
MAX_FEATURES = 10 ** 7


def _as_factor(spec, where):
    if isinstance(spec, Factor):
        if spec.code == CUSTOM:
            _check_custom(spec, where)
        return spec
    if isinstance(spec, str) and spec in _NAMED_FACTORS:
        return _NAMED_FACTORS[spec]()
    raise ct.ControlArgument(
        f"{where}: expected a Factor or one of {sorted(_NAMED_FACTORS)}, "
        f"got {spec!r}")


def _check_custom(factor, where):
    """A `Factor` of your own: a positive integer `size`, and values (and
    a derivative, where it has one) of that many entries per input, as
    the kernels index them; checked once, at z = 0 and on two inputs."""
    name = type(factor).__name__
    size = factor.size
    if isinstance(size, (bool, np.bool_)) or not isinstance(
            size, (int, np.integer)) or size < 1:
        raise ct.ControlArgument(
            f"{where}: {name}.size: expected a positive integer (the length "
            f"of its factor vector), got {size!r}")
    for method in ('__call__', 'derivative'):
        for z, shape in ((0.0, (size,)), (np.zeros(2), (2, size))):
            try:
                values = getattr(factor, method)(z)
            except NotImplementedError:
                if method == 'derivative':
                    break       # only Newton and the Jacobians need it
                raise
            got = np.shape(values)
            if got != shape:
                call = f"{name}(z)" if method == '__call__' else \
                    f"{name}.derivative(z)"
                raise ct.ControlDimension(
                    f"{where}: {call} of an input z of shape {np.shape(z)} "
                    f"returned shape {got}; expected {shape} (size = {size} "
                    f"values per input)")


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
                or not 0 <= index < 2 ** 31:
            raise ct.ControlArgument(
                f"{signal}: expected non-negative integer indices (below "
                f"2**31), got {index!r}")
        out.append((int(index), _as_factor(factor, f"{signal}[{index}]")))
    indices = [i for i, _ in out]
    if len(set(indices)) != len(indices):
        raise ct.ControlArgument(
            f"{signal}: each index may appear once, got {indices}")
    return out


def factor_tables(rows):
    """The kernels' tables of factor rows, and the Python objects they need.

    `rows` lists, per row, two lists of ``(factor, index)`` pairs: part 0
    (state factors, `index` into X) and part 1 (control factors, `index`
    into the control vector).  Returns ``(nfactors, code, param, index)``
    (see `neuroadapt_ctrl._kernels`) and ``objects``: None when every factor
    has a code, else ``objects[part][row]``, the factors, for the
    uncompiled kernels.
    """
    width = max([len(items) for row in rows for items in row], default=0)
    shape = (2, len(rows), max(width, 1))
    nparam = max([np.size(factor.param) + 2 for row in rows for items in row
                  for factor, _ in items], default=2)
    nfactors = np.zeros(shape[:2], dtype=np.int64)
    code = np.zeros(shape, dtype=np.int64)
    param = np.zeros(shape + (nparam,))
    index = np.zeros(shape, dtype=np.int64)
    size = np.ones(shape[:2], dtype=np.int64)
    for r, row in enumerate(rows):
        for part, items in enumerate(row):
            nfactors[part, r] = len(items)
            size[part, r] = np.prod([f.size for f, _ in items], dtype=int)
            for f, (factor, i) in enumerate(items):
                code[part, r, f] = factor.code
                values = factor.kernel_param()
                param[part, r, f, :values.size] = values
                index[part, r, f] = i
    custom = any(factor.code == CUSTOM for row in rows for items in row
                 for factor, _ in items)
    objects = [[[factor for factor, _ in row[part]] for row in rows]
               for part in (0, 1)] if custom else None
    return read_only((nfactors, code, param, index, size)), objects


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
        # Python ints: numpy's int64 product wraps around for large bases
        self.state_size = math.prod(int(f.size) for f in self._state_factors)
        self.control_size = math.prod(
            int(f.size) for f in self._control_factors)
        self.size = self.state_size * self.control_size
        if self.size > MAX_FEATURES:
            def sizes(items):
                counts = [int(f.size) for _, f in items]
                if len(set(counts)) == 1:
                    return f"{len(counts)} of size {counts[0]}"
                return _short(counts)
            parts = ", ".join(f"{name}: {sizes(items)}" for name, items in
                              (('x', self._x), ('u', self._u),
                               ('us', self._us)) if items)
            raise ct.ControlDimension(
                f"KroneckerBasis: expected at most {MAX_FEATURES} features "
                f"(MAX_FEATURES), got {self.size}, the product of the "
                f"factors' sizes ({parts})")
        self.depends_on_control = bool(self._control_factors)
        # Bases with equal keys have equal control parts Phi_v
        self.control_key = (tuple(self._u), tuple(self._us))
        # one row of the kernels' tables: control part indexed locally,
        # by the position in [u[u_indices], us[us_indices]]
        self._local = factor_tables([(
            [(f, i) for i, f in self._x],
            [(f, k) for k, f in enumerate(self._control_factors)])])
        self._at = {}       # tables with control indices into V, by ninputs

    def rows(self, ninputs):
        """The factor rows of this basis with control indices into
        ``V = [U; Us]`` (see `factor_tables`)."""
        return ([(f, i) for i, f in self._x],
                [(f, i) for i, f in self._u]
                + [(f, ninputs + i) for i, f in self._us])

    def _tables_at(self, ninputs):
        tables = self._at.get(ninputs)
        if tables is None:
            tables = self._at[ninputs] = factor_tables([self.rows(ninputs)])
        return tables

    def __repr__(self):
        def fmt(items):
            return "{" + ", ".join(f"{i}: {f!r}" for i, f in items) + "}"
        parts = [f"{name}={fmt(items)}" for name, items in
                 (('x', self._x), ('u', self._u), ('us', self._us)) if items]
        return f"KroneckerBasis({', '.join(parts)})"

    def check_sizes(self, nstates, ninputs, nslack, name='basis'):
        """Raise if an index is out of range for the given signal sizes."""
        for signal, indices, size, count in (
                ('x', self.state_indices, nstates, 'nstates'),
                ('u', self.u_indices, ninputs, 'ninputs'),
                ('us', self.us_indices, nslack, 'nslack')):
            if indices.size and indices.max() >= size:
                raise ct.ControlDimension(
                    f"{name}: {signal} index {indices.max()} out of range "
                    f"for a signal of size {size} ({count} = {size})")

    def _each(self, fun, z, part, tables):
        """`fun` of the kernels at one point, or at each row of a batch."""
        (tables, objects), kernels = tables, _kernels.select(
            None, tables[1] is not None, 'basis')
        z = np.asarray(z, dtype=float)
        run = getattr(kernels, fun)
        if z.ndim == 1:
            return run(z, part, 0, tables, objects)
        flat = z.reshape(-1, z.shape[-1])
        values = [run(point, part, 0, tables, objects) for point in flat]
        if not values:
            size = run(np.zeros(z.shape[-1]), part, 0, tables, objects).shape
            return np.zeros(z.shape[:-1] + size)
        return np.array(values).reshape(z.shape[:-1] + values[0].shape)

    @staticmethod
    def _signal(value, name, indices):
        """`value` as floats whose last axis holds every index the basis
        reads (the compiled kernels do not check bounds: a short signal
        would be read past its end)."""
        if value is None:
            raise ct.ControlArgument(
                f"{name}: the basis reads {name}{sorted(indices.tolist())}; "
                f"expected {name}, got None")
        arr = as_finite_array(value, name)
        if arr.ndim == 0 or arr.shape[-1] <= indices.max():
            raise ct.ControlDimension(
                f"{name}: the basis reads {name}[{indices.max()}]; expected "
                f"at least {indices.max() + 1} values along the last axis, "
                f"got shape {arr.shape}")
        return arr

    def state_features(self, x):
        """State part ``Phi_x(X)``: shape ``x.shape[:-1] + (state_size,)``."""
        if self.state_indices.size:
            x = self._signal(x, 'x', self.state_indices)
        return self._each('features', x, 0, self._local)

    def _control_inputs(self, u, us):
        parts = [self._signal(value, name, indices)[..., indices]
                 for value, name, indices in ((u, 'u', self.u_indices),
                                              (us, 'us', self.us_indices))
                 if indices.size]
        return np.concatenate(parts, axis=-1) if len(parts) > 1 else parts[0]

    def control_features(self, u=None, us=None):
        """Control part ``Phi_v(U, Us)``: shape ``batch + (control_size,)``."""
        if not self._control_factors:
            batch = np.shape(u)[:-1] if u is not None else ()
            return np.ones(batch + (1,))
        return self._each('features', self._control_inputs(u, us), 1,
                          self._local)

    def control_features_at(self, V, ninputs):
        """``Phi_v`` at one augmented control ``V = [U; Us]`` (1-D)."""
        return self._each('features', V, 1, self._tables_at(ninputs))

    def control_jacobian_at(self, V, ninputs):
        """Derivative of `control_features_at` with respect to ``V``.

        Returns
        -------
        jac : ndarray, shape (control_size, len(V))
        """
        return self._each('features_jacobian', V, 1, self._tables_at(ninputs))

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
        return self._each('features_jacobian', self._control_inputs(u, us), 1,
                          self._local)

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
        state = self.state_features(x)
        if not self.depends_on_control:
            return state
        control = self.control_features(u, us)
        return (state[..., :, None] * control[..., None, :]).reshape(
            np.broadcast_shapes(state.shape[:-1], control.shape[:-1])
            + (self.size,))
