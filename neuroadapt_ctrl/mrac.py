"""Textbook direct model reference adaptive control (MRAC) as blocks.

The state-feedback MRAC of Lavretsky and Wise (*Robust and Adaptive
Control*, 2013, ch. 9-10), with a matched uncertainty on a feature vector:

    plant            x' = A x + B Lambda (u + Theta^T Phi(x))
    reference model  xm' = Am xm + Bm r
    controller       u = Kx^T x + Kr^T r - Theta^T Phi(x)
    laws             Kx' = -Gx x e^T P B,  Kr' = -Gr r e^T P B,
                     Theta' = Gt Phi(x) e^T P B,   e = x - xm,

with ``A`` and ``Lambda`` (diagonal, positive) unknown, ``B`` known, and
``P`` from ``Am^T P + P Am = -Q``.  Every rate goes through the robust
weight law of `create_adaptive_law` (sigma, e-modification, dead zone,
projection): one kernel, ``_kernels.robust_rate``, for both methods.
"""

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import control as ct

from . import _kernels
from ._memo import once_per_params
from ._signals import interconnect, labels, static_system
from ._validation import (_short, as_finite_array, check_nac_params,
                          check_state_output, gain_matrix, per_channel,
                          positive_int)
from .adaptive_law import projection
from .basis import KroneckerBasis
from .networks import ChannelNetworks

__all__ = ['MRACFeatures', 'create_reference_model', 'create_mrac_controller',
           'create_mrac_law', 'MRACLoop', 'create_mrac_loop', 'mrac_gains']

#: The parameters the MRAC law reads from ``params`` (scalar or one per
#: block Kx, Kr, Theta)
MRAC_PARAMS = ('mrac_gamma', 'mrac_sigma')


class MRACFeatures:
    """The feature vector ``Phi(x)`` of the matched uncertainty.

    Parameters
    ----------
    features : KroneckerBasis, callable or None
        A basis of the library with state factors only (its features are
        computed by the compiled kernels where they apply), a function
        ``phi(x) -> (N,)`` of your own, or None (no uncertainty model,
        ``N = 0``).
    nstates : int
        Size of ``x``.

    Attributes
    ----------
    size : int
        ``N``, the number of features.

    Examples
    --------
    >>> import numpy as np
    >>> import neuroadapt_ctrl as nac
    >>> phi = nac.MRACFeatures(
    ...     nac.KroneckerBasis(x={0: nac.PolynomialFactor(2)}), nstates=2)
    >>> phi.size, phi(np.array([3.0, 0.0]))
    (3, array([1., 3., 9.]))
    >>> own = nac.MRACFeatures(lambda x: [abs(x[0]) * x[1]], nstates=2)
    >>> own(np.array([-2.0, 3.0]))
    array([6.])
    """

    def __init__(self, features, nstates):
        self.nstates = n = int(nstates)
        self.source = features
        self.tables = self.objects = self.function = None
        if features is None:
            self.size = 0
        elif isinstance(features, KroneckerBasis):
            if features.depends_on_control:
                raise ct.ControlArgument(
                    f"features: expected a basis of the state only (x "
                    f"factors), got {features!r}")
            features.check_sizes(n, 0, 0, name='features')
            _, self.tables, self.objects = ChannelNetworks(
                [features]).kernel_data(0)
            self.size = features.size
        elif callable(features):
            self.function = features
            try:
                probe = np.asarray(features(np.zeros(n)), dtype=float)
            except Exception as exc:
                raise ct.ControlArgument(
                    f"features: calling it with x = zeros({n}) raised "
                    f"{exc!r}") from exc
            if probe.ndim != 1 or not probe.size:
                raise ct.ControlDimension(
                    f"features: expected a function returning a vector, got "
                    f"shape {probe.shape} at x = zeros({n})")
            self.size = probe.size
        else:
            raise ct.ControlArgument(
                f"features: expected a KroneckerBasis, a callable phi(x) or "
                f"None, got {_short(features)}")
        self.python = self.function is not None or self.objects is not None

    def __call__(self, x, kernels=None):
        """``Phi(x)``, shape ``(size,)``."""
        if self.size == 0:
            return np.zeros(0)
        if self.function is not None:
            phi = np.asarray(self.function(x), dtype=float)
            if phi.shape != (self.size,):
                raise ct.ControlDimension(
                    f"features: expected {self.size} values, got shape "
                    f"{phi.shape} at x = {_short(x)}")
            return phi
        kernels = kernels or _kernels.select(None, self.python, 'features')
        return kernels.features(np.asarray(x, dtype=float), 0, 0,
                                self.tables, self.objects)


def _as_features(features, n):
    return features if isinstance(features, MRACFeatures) \
        else MRACFeatures(features, n)


def _hurwitz(Am):
    """The reference model's ``Am``: square, eigenvalues in the left half."""
    Am = _matrix(Am, 'Am')
    if Am.shape[0] != Am.shape[1]:
        raise ct.ControlDimension(
            f"Am: expected a square matrix, got shape {Am.shape}")
    if np.max(np.linalg.eigvals(Am).real) >= 0:
        raise ct.ControlArgument(
            f"Am: expected a Hurwitz matrix (eigenvalues with negative real "
            f"parts), got eigenvalues {_short(np.linalg.eigvals(Am))}")
    return Am


def _matrix(value, name, rows=None, cols=None):
    """A finite 2-D matrix (a vector is one column), of the given sizes."""
    arr = as_finite_array(value, name)
    if arr.ndim < 2:
        arr = arr.reshape(-1, 1) if arr.ndim == 1 else arr.reshape(1, 1)
    if arr.ndim != 2 or (rows is not None and arr.shape[0] != rows) or (
            cols is not None and arr.shape[1] != cols):
        want = f"({rows if rows is not None else 'n'}, " \
               f"{cols if cols is not None else 'm'})"
        raise ct.ControlDimension(
            f"{name}: expected a matrix of shape {want}, got shape "
            f"{arr.shape}")
    return arr


class _LinearModel:
    """``xm' = Am xm + Bm r``, picklable."""

    def __init__(self, Am, Bm):
        self.Am, self.Bm = Am, Bm

    def __call__(self, t, x, u, params):
        return self.Am @ x + self.Bm @ u


def create_reference_model(Am, Bm, name='reference_model'):
    """The reference model ``xm' = Am xm + Bm r`` as a block.

    Parameters
    ----------
    Am : array_like
        ``(n, n)``, Hurwitz (its eigenvalues have negative real parts).
    Bm : array_like
        ``(n, q)``, or a vector for ``q = 1``.
    name : str
        System name.

    Returns
    -------
    NonlinearIOSystem
        States and outputs ``xm[i]``, inputs ``r[k]`` (picklable, unlike
        python-control 0.10's `StateSpace`).

    Examples
    --------
    >>> import neuroadapt_ctrl as nac
    >>> ref = nac.create_reference_model(-2.0, 2.0)
    >>> ref.input_labels, ref.output_labels
    (['r[0]'], ['xm[0]'])
    >>> ref.dynamics(0.0, [1.0], [3.0])          # -2 * 1 + 2 * 3
    array([4.])
    """
    Am = _hurwitz(Am)
    n = Am.shape[0]
    Bm = _matrix(Bm, 'Bm', rows=n)
    return ct.nlsys(_LinearModel(Am, Bm), None, name=name,
                    states=labels('xm', n), inputs=labels('r', Bm.shape[1]),
                    outputs=labels('xm', n))


class _Control:
    """The MRAC controller's output function."""

    def __init__(self, name, n, m, q, features, kernels):
        self.name, self.n, self.m, self.q = name, n, m, q
        self.features, self.kernels = features, kernels
        self.ninputs = n + q + (n + q + features.size) * m

    def __call__(self, t, x, inputs, params):
        if inputs.shape != (self.ninputs,):
            raise ct.ControlDimension(
                f"{self.name}: expected {self.ninputs} inputs (x, r, Kx, Kr, "
                f"Theta), got {inputs.size}")
        n, q = self.n, self.q
        state, r = inputs[:n], inputs[n:n + q]
        phi = self.features(state, self.kernels)
        return self.kernels.mrac_control(state, r, phi, inputs[n + q:],
                                         self.m)


def _gain_labels(n, q, N, m):
    return labels('Kx', n * m) + labels('Kr', q * m) + labels('Theta', N * m)


def create_mrac_controller(nstates, ninputs, nref=None, features=None,
                           compiled=None, name='mrac_controller'):
    """The MRAC control law ``u = Kx^T x + Kr^T r - Theta^T Phi(x)``.

    Parameters
    ----------
    nstates, ninputs : int
        Sizes of ``x`` and ``u`` (``n``, ``m``).
    nref : int, optional
        Size of ``r`` (``q``); default `ninputs`.
    features : KroneckerBasis, callable, MRACFeatures or None
        ``Phi(x)``, see `MRACFeatures`.
    compiled : bool, optional
        Compiled kernels: None, where they apply (numba installed, a basis
        of the built-in factor families); True, raise where they do not;
        False, never.
    name : str
        System name.

    Returns
    -------
    NonlinearIOSystem
        Static; inputs ``x[i]``, ``r[k]`` and the gains ``Kx[k]`` (``n x
        m``), ``Kr[k]`` (``q x m``), ``Theta[k]`` (``N x m``), each
        flattened row-major (see `mrac_gains`); outputs ``u[j]``.

    Examples
    --------
    >>> import neuroadapt_ctrl as nac
    >>> ctrl = nac.create_mrac_controller(1, 1, features=lambda x: [1.0])
    >>> ctrl.input_labels
    ['x[0]', 'r[0]', 'Kx[0]', 'Kr[0]', 'Theta[0]']
    >>> ctrl.output(0.0, [], [2.0, 1.0, -2.0, 4.0, 0.5])  # -4 + 4 - 0.5
    array([-0.5])
    """
    n = positive_int(nstates, 'nstates')
    m = positive_int(ninputs, 'ninputs')
    q = m if nref is None else positive_int(nref, 'nref')
    features = _as_features(features, n)
    kernels = _kernels.select(compiled, features.python, 'MRAC controller')
    return static_system(
        _Control(name, n, m, q, features, kernels), name=name,
        inputs=labels('x', n) + labels('r', q)
        + _gain_labels(n, q, features.size, m),
        outputs=labels('u', m))


def lyapunov_matrix(Am, Q):
    """``P`` with ``Am^T P + P Am = -Q`` (symmetric positive definite)."""
    P = scipy.linalg.solve_continuous_lyapunov(Am.T, -Q)
    return (P + P.T) / 2


class _MRACGains:
    """``(gamma, sigma)`` per block, from the parameters and defaults."""

    def __init__(self, defaults):
        self.defaults = defaults

    def __call__(self, params):
        check_nac_params(params, 'mrac_', MRAC_PARAMS, 'MRAC')
        return (per_channel(params.get('mrac_gamma',
                                       self.defaults['mrac_gamma']),
                            'mrac_gamma', 3, positive=True),
                per_channel(params.get('mrac_sigma',
                                       self.defaults['mrac_sigma']),
                            'mrac_sigma', 3, nonnegative=True))


class _Laws:
    """The MRAC laws' update function, the gain rates."""

    def __init__(self, name, n, q, PB, features, gains, options, kernels):
        self.name, self.n, self.q, self.PB = name, n, q, PB
        self.features, self.gains, self.options = features, gains, options
        self.kernels = kernels
        self.nstates = (n + q + features.size) * PB.shape[1]

    def __call__(self, t, K, inputs, params):
        n, q = self.n, self.q
        if inputs.shape != (2 * n + q,) or K.shape != (self.nstates,):
            raise ct.ControlDimension(
                f"{self.name}: expected {self.nstates} states and "
                f"{2 * n + q} inputs (x, xm, r), got {K.size} and "
                f"{inputs.size}")
        gamma, sigma = self.gains(params)
        x = inputs[:n]
        phi = self.features(x, self.kernels)
        emod, dead_zone, bound, tolerance = self.options
        return self.kernels.mrac_rates(
            x, inputs[n:2 * n], inputs[2 * n:], phi, K, self.PB, gamma,
            sigma, emod, dead_zone, bound, tolerance)


def create_mrac_law(Am, B, nref=None, features=None, Q=None, gamma=1.0,
                    sigma=0.0, emod=0.0, dead_zone=0.0, bound=None,
                    projection_tolerance=None, compiled=None,
                    name='mrac_law'):
    """The direct MRAC adaptive laws, whose states are the gains.

    Parameters
    ----------
    Am : array_like
        Reference model state matrix ``(n, n)``, Hurwitz.
    B : array_like
        The plant's known input matrix ``(n, m)`` (``x' = A x + B Lambda
        (u + ...)``, ``Lambda`` diagonal positive and unknown: with only
        the sign of the input gain known, give that sign here).
    nref : int, optional
        Size of ``r``; default ``m``.
    features : KroneckerBasis, callable, MRACFeatures or None
        ``Phi(x)`` of the matched uncertainty, see `MRACFeatures`.
    Q : array_like, optional
        Positive definite ``Q`` of ``Am^T P + P Am = -Q`` (scalar, diagonal
        or matrix); default identity.
    gamma : float or array_like
        Adaptation rates ``Gx, Gr, Gt``: a scalar for all three or one per
        block ``[Kx, Kr, Theta]`` (positive).  Parameter ``mrac_gamma``
        overrides it at simulation.
    sigma : float or array_like
        Sigma-modification gains, scalar or per block (non-negative).
        Parameter ``mrac_sigma`` overrides it.
    emod : float or array_like
        e-modification gains ``mu``, scalar or per block: leakage
        ``mu |s_j|`` with ``s = B^T P e``.
    dead_zone : float
        Dead zone on each ``s_j`` (non-negative).
    bound : float or array_like, optional
        Projection bound on the norm of each column (one per control) of
        ``Kx``, ``Kr``, ``Theta``: scalar or per block, inf or None for
        none.
    projection_tolerance : float or array_like, optional
        Boundary layer ``eps`` in (0, 1] of the projection, per block;
        default 0.1, only with `bound`.
    compiled : bool, optional
        See `create_mrac_controller`.
    name : str
        System name.

    Returns
    -------
    NonlinearIOSystem
        States and outputs the gains ``Kx[k]``, ``Kr[k]``, ``Theta[k]``
        (flattened row-major, see `mrac_gains`); inputs ``x[i]``,
        ``xm[i]``, ``r[k]``.  Its attribute ``P`` is the Lyapunov matrix.

    Notes
    -----
    With ``s = B^T P (x - xm)`` and the columns ``j`` of each gain,
    ``Kx_j' = Proj(Gx (-s_j x - sigma Kx_j - mu |s_j| Kx_j))`` and alike
    ``Kr_j`` (regressor ``r``) and ``Theta_j`` (regressor ``Phi(x)``,
    error ``+s_j``): the law of `create_adaptive_law`, the same kernel.
    Projection per column is the vector operator of Lavretsky and Wise
    (sec. 11.4) on each; the rates ``G`` are scalars per block (the book
    allows positive definite matrices).

    Examples
    --------
    python-control's ``mrac_siso_lyapunov.py``: ``x' = -x + 0.5 u``
    (``B = sign(0.5) = 1``, ``Lambda = 0.5``), ``Am = -2``.  ``Q = 4``
    makes ``P B = 1``, so the laws are its script's
    ``kr' = gam r (xm - x)``, ``kx' = gam x (xm - x)``:

    >>> import neuroadapt_ctrl as nac
    >>> law = nac.create_mrac_law(-2.0, 1.0, Q=4.0, gamma=0.2)
    >>> float(law.P[0, 0])
    1.0
    >>> # x = 1, xm = 0.5, r = 2: kx' = 0.2 * 1 * -0.5, kr' = 0.2 * 2 * -0.5
    >>> law.dynamics(0.0, [0.0, 0.0], [1.0, 0.5, 2.0])
    array([-0.1, -0.2])
    """
    Am = _hurwitz(Am)
    n = Am.shape[0]
    B = _matrix(B, 'B', rows=n)
    m = B.shape[1]
    q = m if nref is None else positive_int(nref, 'nref')
    Q = np.eye(n) if Q is None else gain_matrix(Q, 'Q', n)
    P = lyapunov_matrix(Am, Q)
    features = _as_features(features, n)
    defaults = {'mrac_gamma': per_channel(gamma, 'gamma', 3, positive=True),
                'mrac_sigma': per_channel(sigma, 'sigma', 3,
                                          nonnegative=True)}
    width = per_channel(dead_zone, 'dead_zone', 1, nonnegative=True)[0]
    options = (per_channel(emod, 'emod', 3, nonnegative=True), width,
               *projection(bound, projection_tolerance, 3))
    kernels = _kernels.select(compiled, features.python, 'MRAC law')
    gains = once_per_params(_MRACGains(defaults))
    update = _Laws(name, n, q, np.ascontiguousarray(P @ B), features, gains,
                   options, kernels)
    gain_names = _gain_labels(n, q, features.size, m)
    law = ct.nlsys(update, None, name=name, params=defaults,
                   inputs=labels('x', n) + labels('xm', n) + labels('r', q),
                   states=gain_names, outputs=gain_names)
    law.P = P
    return law


@dataclass(frozen=True)
class MRACLoop:
    """The MRAC closed loop and its blocks (see `create_mrac_loop`).

    Parameters
    ----------
    sys : InterconnectedSystem
        The closed loop: inputs ``r[k]``, outputs ``x[i]``, ``xm[i]``,
        ``u[j]`` and the gains.
    plant, reference_model, controller, law : NonlinearIOSystem
        The blocks, as wired.
    P : ndarray
        The Lyapunov matrix of the laws.
    sizes : tuple
        ``(n, m, q, N)``.
    _blocks : tuple
        The blocks in the order of ``sys``'s states (internal).

    Examples
    --------
    >>> import neuroadapt_ctrl as nac
    >>> plant = nac.create_reference_model(-1.0, 0.5, name='plant')
    >>> loop = nac.create_mrac_loop(plant, Am=-2.0, Bm=2.0, B=1.0)
    >>> loop.sys.input_labels, loop.sizes
    (['r[0]'], (1, 1, 1, 0))
    >>> loop.initial_state([1.0], Kx0=[-1.0], Kr0=[2.0])
    array([ 1.,  1., -1.,  2.])
    """

    sys: ct.InterconnectedSystem
    plant: ct.NonlinearIOSystem
    reference_model: ct.NonlinearIOSystem
    controller: ct.NonlinearIOSystem
    law: ct.NonlinearIOSystem
    P: np.ndarray
    sizes: tuple
    _blocks: tuple = field(default=(), repr=False)

    def initial_state(self, x0, xm0=None, Kx0=None, Kr0=None, Theta0=None):
        """Initial state of the closed loop.

        Parameters
        ----------
        x0 : array_like
            Plant state.
        xm0 : array_like, optional
            Reference model state; default `x0`.
        Kx0, Kr0, Theta0 : array_like, optional
            Initial gains, ``(n, m)``, ``(q, m)``, ``(N, m)`` (or flat);
            default zero.

        Returns
        -------
        ndarray
            In the order of ``sys.state_labels``.
        """
        n, m, q, N = self.sizes
        x0 = as_finite_array(x0, 'x0', (n,))
        xm0 = x0 if xm0 is None else as_finite_array(xm0, 'xm0', (n,))
        parts = []
        for value, rows, what in ((Kx0, n, 'Kx0'), (Kr0, q, 'Kr0'),
                                  (Theta0, N, 'Theta0')):
            if value is None:
                parts.append(np.zeros(rows * m))
                continue
            arr = as_finite_array(value, what)
            if arr.size != rows * m:
                raise ct.ControlDimension(
                    f"{what}: expected {rows * m} values ({rows} x {m}), got "
                    f"shape {arr.shape}")
            parts.append(arr.reshape(-1))
        given = {self.plant.name: x0, self.reference_model.name: xm0,
                 self.law.name: np.concatenate(parts)}
        return np.concatenate([given.get(sys.name, np.zeros(sys.nstates))
                               for sys in self._blocks])


def create_mrac_loop(plant, Am, Bm, B, features=None, Q=None, gamma=1.0,
                     sigma=0.0, emod=0.0, dead_zone=0.0, bound=None,
                     projection_tolerance=None, compiled=None,
                     name='mrac_loop'):
    """Wire plant, reference model, MRAC controller and laws.

    Parameters
    ----------
    plant : NonlinearIOSystem
        ``n`` states, ``m`` inputs, outputs its state (connected in order).
    Am, Bm : array_like
        The reference model ``xm' = Am xm + Bm r``.
    B : array_like
        The plant's known input matrix (see `create_mrac_law`).
    features, Q, gamma, sigma, emod, dead_zone, bound, \
projection_tolerance, compiled
        See `create_mrac_law` and `create_mrac_controller`.
    name : str
        Name of the closed loop.

    Returns
    -------
    MRACLoop
        ``.sys`` has inputs ``r[k]`` and outputs ``x[i]``, ``xm[i]``,
        ``u[j]``, ``Kx[k]``, ``Kr[k]``, ``Theta[k]``; simulate it with
        ``ct.input_output_response`` (or `fuse` it first);
        ``.initial_state(x0, Kx0=..., Kr0=..., Theta0=...)`` builds the
        state.

    Examples
    --------
    python-control's ``mrac_siso_lyapunov.py`` plant, reference and law:

    >>> import numpy as np
    >>> import control as ct
    >>> import neuroadapt_ctrl as nac
    >>> def plant_rhs(t, x, u, params):
    ...     return -x + 0.5 * u
    >>> plant = ct.nlsys(plant_rhs, None, states=['x[0]'], inputs=['u[0]'],
    ...                  outputs=['x[0]'], name='plant')
    >>> loop = nac.create_mrac_loop(plant, Am=-2.0, Bm=2.0, B=1.0, Q=4.0,
    ...                             gamma=5.0)
    >>> T = np.arange(0, 100, 0.1)
    >>> r = np.where(np.sin(2 * np.pi * 0.05 * T) >= 0, 1.0, -1.0)
    >>> resp = ct.input_output_response(loop.sys, T, r,
    ...                                 loop.initial_state([0.0]))
    >>> Kx, Kr, _ = nac.mrac_gains(resp, loop)
    >>> print(np.round([Kx[0, 0, -1], Kr[0, 0, -1]], 1))  # ideal -2, 4
    [-1.9  3.9]
    """
    from ._user_blocks import _user_block
    Am_ = _matrix(Am, 'Am')
    n = Am_.shape[0]
    B_ = _matrix(B, 'B', rows=n)
    m = B_.shape[1]
    reference = create_reference_model(Am, Bm)
    q = reference.ninputs
    plant = _user_block(plant)
    check_state_output(plant, 'plant', n, m)
    features = _as_features(features, n)
    controller = create_mrac_controller(n, m, q, features, compiled=compiled)
    law = create_mrac_law(Am, B, q, features, Q=Q, gamma=gamma, sigma=sigma,
                          emod=emod, dead_zone=dead_zone, bound=bound,
                          projection_tolerance=projection_tolerance,
                          compiled=compiled)
    blocks = [plant, reference, controller, law]
    names = [sys.name for sys in blocks]
    if len(set(names)) != len(names):
        raise ct.ControlArgument(
            f"system names must be unique in the loop, got {names}; rename "
            f"the plant (name=...)")
    P_, R, C, L = plant.name, reference.name, controller.name, law.name
    px, pu = plant.output_labels, plant.input_labels
    connections = []
    for i in range(n):
        connections += [[f"{C}.x[{i}]", f"{P_}.{px[i]}"],
                        [f"{L}.x[{i}]", f"{P_}.{px[i]}"],
                        [f"{L}.xm[{i}]", f"{R}.xm[{i}]"]]
    for j in range(m):
        connections.append([f"{P_}.{pu[j]}", f"{C}.u[{j}]"])
    gain_names = list(law.output_labels)
    connections += [[f"{C}.{label}", f"{L}.{label}"] for label in gain_names]
    inplist = [[f"{R}.r[{k}]", f"{C}.r[{k}]", f"{L}.r[{k}]"]
               for k in range(q)]
    outlist = [f"{P_}.{label}" for label in px] \
        + [f"{R}.xm[{i}]" for i in range(n)] \
        + [f"{C}.u[{j}]" for j in range(m)] \
        + [f"{L}.{label}" for label in gain_names]
    outputs = labels('x', n) + labels('xm', n) + labels('u', m) + gain_names
    closed = interconnect(blocks, connections=connections, inplist=inplist,
                          inputs=labels('r', q), outlist=outlist,
                          outputs=outputs, name=name)
    return MRACLoop(closed, plant, reference, controller, law, law.P,
                    (n, m, q, features.size), tuple(blocks))


def mrac_gains(resp, loop):
    """The gain histories of a simulated `MRACLoop`, as matrices.

    Parameters
    ----------
    resp : TimeResponseData
        A response of ``loop.sys``.
    loop : MRACLoop
        The loop.

    Returns
    -------
    Kx, Kr, Theta : ndarray
        Shapes ``(n, m, T)``, ``(q, m, T)``, ``(N, m, T)``.

    Examples
    --------
    >>> import numpy as np
    >>> import control as ct
    >>> import neuroadapt_ctrl as nac
    >>> plant = nac.create_reference_model(-1.0, 0.5, name='plant')
    >>> loop = nac.create_mrac_loop(plant, Am=-2.0, Bm=2.0, B=1.0)
    >>> resp = ct.input_output_response(loop.sys, [0.0, 1.0], 0.0,
    ...                                 loop.initial_state([0.0], Kr0=[3.0]))
    >>> [g.shape for g in nac.mrac_gains(resp, loop)]
    [(1, 1, 2), (1, 1, 2), (0, 1, 2)]
    """
    from .analysis import signal
    if not isinstance(loop, MRACLoop):
        raise ct.ControlArgument(
            f"loop: expected an MRACLoop, got {_short(loop)}")
    n, m, q, N = loop.sizes
    out = []
    for base, rows in (('Kx', n), ('Kr', q), ('Theta', N)):
        values = np.array([signal(resp, f"{base}[{k}]")
                           for k in range(rows * m)])
        out.append(values.reshape(rows, m, -1) if rows else
                   np.zeros((0, m, np.size(resp.time))))
    return tuple(out)
