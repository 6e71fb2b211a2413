"""Single network adaptive critic (SNAC): an optimal nominal controller.

The nominal controller of the paper's Van der Pol example (its ref. [34]:
Padhi, Unnikrishnan and Balakrishnan, ACC 2004; Padhi, Unnikrishnan, Wang
and Balakrishnan, Neural Networks 19, 2006).  For a control-affine model
``X' = f(X) + g(X) U``, discretised by Euler's rule with step ``dt``,

    X_{k+1} = X_k + dt (f(X_k) + g(X_k) U_k),

and the cost ``1/2 sum_k (X_k^T Q X_k + U_k^T R U_k) dt``, the optimality
condition and the costate equation are

    U_k = -R^{-1} g(X_k)^T lambda_{k+1},
    lambda_{k+1} = Q dt X_{k+1} + A_{k+1}^T lambda_{k+2},
    A_{k+1} = dX_{k+2}/dX_{k+1} = I + dt d(f + g U)/dX at (X_{k+1}, U_{k+1}).

The single critic network maps ``X_k`` to ``lambda_{k+1}``; inserting it on
both sides makes the costate equation a condition on the network alone,
which is what training solves over states sampled from a region.
"""

import numpy as np
import control as ct
from scipy.linalg import solve_discrete_are
from scipy.optimize import least_squares

from ._memo import once_per_input
from ._signals import static_system
from .integrators import central_jacobian
from .nominal import signal_names
from ._validation import (_short, as_finite_array, positive_float,
                          positive_int)

__all__ = ['create_snac_controller', 'CostateNetwork', 'SNACTraining']


class CostateNetwork:
    """The critic ``lambda_{k+1} = W phi(X_k)``, linear in its weights.

    ``phi`` holds every monomial of the states of total degree 1 to
    `degree` (no constant, so ``lambda = 0`` and ``U = 0`` at the origin).

    Parameters
    ----------
    weights : array_like, shape (nstates, nterms)
        One row per costate component.
    degree : int
        Highest total degree of the monomials.
    model : callable
        ``f(X, U)`` of the discretised model, columns are samples.
    Q, R : ndarray
        Cost weights.
    dt : float
        Discretisation step.

    Attributes
    ----------
    powers : ndarray, shape (nterms, nstates)
        Exponents of each monomial.

    Examples
    --------
    >>> import neuroadapt_ctrl as nac
    >>> nac.CostateNetwork.monomials(2, 2).tolist()
    [[1, 0], [0, 1], [2, 0], [1, 1], [0, 2]]
    """

    def __init__(self, weights, degree, model, Q, R, dt):
        self.weights = np.asarray(weights, dtype=float)
        self.degree, self.model, self.Q, self.R, self.dt = \
            degree, model, Q, R, dt
        self.powers = self.monomials(self.weights.shape[0], degree)
        self.Rinv = np.linalg.inv(R)

    @staticmethod
    def monomials(nstates, degree):
        """Exponents of the monomials of degree 1 to `degree`, graded."""
        rows = []

        def fill(prefix, left, slots):
            if slots == 1:
                rows.append(prefix + [left])
                return
            for first in range(left, -1, -1):
                fill(prefix + [first], left - first, slots - 1)

        for d in range(1, degree + 1):
            fill([], d, nstates)
        return np.array(rows, dtype=int)

    def features(self, X):
        """``phi(X)``, shape (nterms, nsamples); `X` is (nstates, nsamples)."""
        X = np.asarray(X, dtype=float)
        out = np.ones((len(self.powers), X.shape[1]))
        for i in range(X.shape[0]):
            out *= X[i][None, :] ** self.powers[:, i][:, None]
        return out

    def costate(self, X, weights=None):
        """``lambda_{k+1} = W phi(X_k)``, columns are samples."""
        W = self.weights if weights is None else weights
        return W @ self.features(X)

    def control(self, X, weights=None):
        """``U_k = -R^{-1} g(X_k)^T lambda_{k+1}``, columns are samples."""
        lam = self.costate(X, weights)
        return -self.Rinv @ np.einsum('imN,iN->mN', self.model.g(X), lam)

    def jacobian(self, x):
        """``d lambda_{k+1} / d X_k`` at the state `x` (nstates,)."""
        x = np.asarray(x, dtype=float)
        n = len(x)
        cols = []
        for j in range(n):
            P = self.powers.copy()
            coef = P[:, j].astype(float)
            P[:, j] = np.maximum(P[:, j] - 1, 0)
            cols.append(self.weights @ (coef * np.prod(
                x[None, :] ** P, axis=1)))
        return np.column_stack(cols)

    def costate_residual(self, X, weights=None):
        """The costate equation's residual divided by ``dt``.

        ``(lambda_{k+1} - Q dt X_{k+1} - A_{k+1}^T lambda_{k+2}) / dt``
        with ``lambda_{k+1}`` and ``lambda_{k+2}`` the network's at ``X_k``
        and ``X_{k+1}``: zero where the network solves the costate
        equation; in the units of ``Q X``.  Columns are samples.
        """
        X = np.asarray(X, dtype=float)
        dt, model = self.dt, self.model
        lam1 = self.costate(X, weights)
        U = -self.Rinv @ np.einsum('imN,iN->mN', model.g(X), lam1)
        X1 = X + dt * model.f(X, U)
        lam2 = self.costate(X1, weights)
        U1 = -self.Rinv @ np.einsum('imN,iN->mN', model.g(X1), lam2)
        J = model.jac(X1, U1)          # (n, n, N): d(f + g U)/dX
        target = dt * (self.Q @ X1) + lam2 + dt * np.einsum(
            'jiN,jN->iN', J, lam2)
        return (lam1 - target) / dt

    def __call__(self, t, x, u, params):
        """The controller's output function: ``U`` at the state `u`."""
        return self.control(np.asarray(u, dtype=float)[:, None])[:, 0]


class SNACTraining:
    """How the critic's training went: one entry per stage of the region.

    Parameters
    ----------
    stages : list of dict
        One entry per stage, keys as in the attribute below.
    max_residual, rms_residual : float
        The final costate residual on the training states.

    Attributes
    ----------
    stages : list of dict
        Per stage: ``scale`` (fraction of the region), ``nfev``,
        ``status`` and ``message`` (`scipy.optimize.least_squares`),
        ``max_residual`` and ``rms_residual`` (of the weighted residual).
    nfev : int
        Residual evaluations over all stages.
    success : bool
        Every stage ended with a positive least-squares status.
    max_residual, rms_residual : float
        Of ``costate_residual`` (unweighted, units of ``Q X``) on the
        training states of the full region.

    Examples
    --------
    >>> import neuroadapt_ctrl as nac
    >>> stages = [dict(scale=1.0, nfev=12, status=2, message='',
    ...                max_residual=0.1, rms_residual=0.01)]
    >>> nac.SNACTraining(stages, 0.2, 0.02)
    SNACTraining(stages=1, nfev=12, success=True, max_residual=0.2, rms_residual=0.02)
    """

    def __init__(self, stages, max_residual, rms_residual):
        self.stages = stages
        self.nfev = int(sum(s['nfev'] for s in stages))
        self.success = all(s['status'] > 0 for s in stages)
        self.max_residual, self.rms_residual = max_residual, rms_residual

    def __repr__(self):
        return (f"SNACTraining(stages={len(self.stages)}, nfev={self.nfev}, "
                f"success={self.success}, max_residual="
                f"{self.max_residual:.3g}, rms_residual="
                f"{self.rms_residual:.3g})")


class _VectorModel:
    """``f(X, U)``, ``g(X)`` and ``d(f + g U)/dX`` of a nominal model.

    Columns are samples.  The model's update function is called once with
    whole arrays when it gives the same values as sample by sample (numpy
    code indexed as ``x[0]``, ``u[0]`` does), otherwise sample by sample.
    """

    def __init__(self, updfcn, params, n, m, eps=1e-6):
        self.updfcn, self.params, self.n, self.m, self.eps = \
            updfcn, params, n, m, eps
        self.vectorised = False

    def probe(self, X, U):
        """Decide whether the update function takes arrays of samples."""
        single = self._loop(X, U)
        try:
            with np.errstate(all='ignore'):
                whole = np.asarray(self.updfcn(0.0, X, U, self.params),
                                   dtype=float)
            self.vectorised = whole.shape == single.shape and bool(
                np.allclose(whole, single, rtol=1e-12, atol=1e-12))
        except Exception:           # a model written for one sample only
            self.vectorised = False

    def _loop(self, X, U):
        return np.column_stack([
            np.asarray(self.updfcn(0.0, X[:, k], U[:, k], self.params),
                       dtype=float).reshape(-1) for k in range(X.shape[1])])

    def f(self, X, U):
        if self.vectorised:
            return np.asarray(self.updfcn(0.0, X, U, self.params),
                              dtype=float)
        return self._loop(X, U)

    def g(self, X):
        """``df/dU`` at ``U = 0``, central differences: (n, m, N)."""
        N, eps = X.shape[1], self.eps
        cols = []
        for j in range(self.m):
            h = np.zeros((self.m, N))
            h[j] = eps
            cols.append((self.f(X, h) - self.f(X, -h)) / (2 * eps))
        return np.stack(cols, axis=1)

    def jac(self, X, U):
        """``df/dX`` at ``(X, U)``, central differences: (n, n, N)."""
        return central_jacobian(lambda Z: self.f(Z, U), X, self.eps)


def create_snac_controller(nominal_model, Q, R, region, dt=0.01, degree=7,
                           nsamples=400, stages=5, seed=0, params=None,
                           max_nfev=2000, inputs=None, outputs=None,
                           name='nominal_controller'):
    """Optimal regulator by a single network adaptive critic (SNAC).

    Trains a costate network offline on the Euler-discretised nominal
    model for the cost ``1/2 sum (X^T Q X + U^T R U) dt`` and returns the
    static controller ``U = -R^{-1} g(X)^T lambda(X)``.

    Parameters
    ----------
    nominal_model : NonlinearIOSystem
        Continuous time, control affine (``X' = f(X) + g(X) U``, checked),
        its outputs its state, the origin an equilibrium (``f(0) = 0``).
    Q : array_like
        State weight, symmetric positive semidefinite (n x n, or a scalar
        or vector for a diagonal).
    R : array_like
        Control weight, symmetric positive definite (m x m, scalar or
        vector for a diagonal).
    region : float, array_like
        The box of training states: a half-width (scalar or one per
        state, box ``[-r, r]``) or bounds of shape (n, 2), each row
        ``(low, high)`` with ``low < 0 < high``.
    dt : float
        Discretisation step of the model (s).
    degree : int
        Highest total degree of the critic's monomials (see
        `CostateNetwork`).
    nsamples : int
        Training states, drawn uniformly from the box; at least the number
        of weights.
    stages : int
        Training grows the box from ``1/stages`` of `region` to all of it
        in this many stages, each started from the last one's weights.
    seed : int or numpy Generator
        Seed of the training states.  Same seed, same controller.
    params : dict, optional
        Parameters of the nominal model (its defaults updated by these).
    max_nfev : int
        Residual evaluations allowed per stage.
    inputs, outputs : list of str, optional
        Signal names; default the nominal model's outputs and inputs.
    name : str
        System name.

    Returns
    -------
    NonlinearIOSystem
        Static controller, inputs named as the nominal model's outputs and
        outputs as its inputs.  Attributes ``snac`` (the trained
        `CostateNetwork`: ``costate``, ``control``, ``jacobian``,
        ``costate_residual``) and ``snac_training`` (`SNACTraining`: the
        stages, residual evaluations, final residual).

    Notes
    -----
    The critic is linear in its weights (monomials of the state), not the
    paper's two 2-6-1 sigmoid sub-networks: on the Van der Pol example the
    2-6-1 networks trained this way did not reach a stabilising solution,
    while the monomials of degree 7 come within 0.5 % of the optimal cost
    (docs/examples/van_der_pol.rst has the comparison).

    Training solves the costate equation directly:
    `scipy.optimize.least_squares` (Levenberg-Marquardt) on the residual
    ``costate_residual(X_k) / max(|X_k|, 0.05 r)`` over the sampled
    states (each equation scaled by its state's size, so that the states
    near the origin count), where ``r`` is the box's smallest half-width.
    The first stage starts from the discrete-time LQR costate of the
    linearisation at the origin, ``lambda_{k+1} = P (A - B K) X_k``
    (``scipy.linalg.solve_discrete_are``); each stage grows the box and
    starts from the last stage's weights, so training follows the
    stabilising solution out from the origin (started on the full box at
    once it can end at a costate that solves the equation in the least-
    squares sense but does not stabilise).

    Examples
    --------
    On a linear model the costate network is linear: its gain is the
    discrete-time LQR gain, close to the continuous one for small ``dt``
    (``x' = u``, ``Q = R = 1``: ``K = 1``).

    >>> import control as ct
    >>> import neuroadapt_ctrl as nac
    >>> model = ct.nlsys(lambda t, x, u, p: u, None, states=1, inputs=1,
    ...                  outputs=1)
    >>> ctrl = nac.create_snac_controller(model, Q=1, R=1, region=1.0,
    ...                                   degree=1, nsamples=20, stages=1)
    >>> ctrl.snac_training.success
    True
    >>> float(ctrl.output(0, [], [2.0])[0].round(2))
    -1.99
    """
    if not isinstance(nominal_model, ct.NonlinearIOSystem) or \
            not nominal_model.isctime():
        raise ct.ControlArgument(
            f"nominal_model: expected a continuous-time NonlinearIOSystem, "
            f"got {nominal_model!r}")
    n, m = nominal_model.nstates, nominal_model.ninputs
    if nominal_model.noutputs != n:
        raise ct.ControlDimension(
            f"nominal_model: expected its outputs to be its {n} states, got "
            f"{nominal_model.noutputs} outputs")
    Q = _weight(Q, 'Q', n, definite=False)
    R = _weight(R, 'R', m, definite=True)
    bounds = _region(region, n)
    dt = positive_float(dt, 'dt')
    degree = positive_int(degree, 'degree')
    nsamples = positive_int(nsamples, 'nsamples')
    stages = positive_int(stages, 'stages')
    max_nfev = positive_int(max_nfev, 'max_nfev')
    if params is not None and not isinstance(params, dict):
        raise ct.ControlArgument(
            f"params: expected a dict of parameters or None, got "
            f"{_short(params)}")
    if isinstance(seed, np.random.Generator):
        rng = seed
    elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) \
            and seed >= 0:
        rng = np.random.default_rng(int(seed))
    else:
        raise ct.ControlArgument(
            f"seed: expected a non-negative integer or a numpy Generator, "
            f"got {_short(seed)}")
    nterms = len(CostateNetwork.monomials(n, degree))
    if nsamples < nterms:
        raise ct.ControlArgument(
            f"nsamples: expected at least the {nterms} weights of a costate "
            f"component of degree {degree}, got {nsamples}")

    model = _VectorModel(nominal_model.updfcn,
                         {**nominal_model.params, **(params or {})}, n, m)
    unit = rng.uniform(0.0, 1.0, (n, nsamples))
    samples = bounds[:, :1] + (bounds[:, 1:] - bounds[:, :1]) * unit
    probe_U = rng.uniform(-1.0, 1.0, (m, min(nsamples, 8)))
    model.probe(samples[:, :probe_U.shape[1]], probe_U)
    _check_model(model, samples[:, :probe_U.shape[1]], probe_U, n, m)

    # Start: the discrete-time LQR costate of the linearisation at 0
    A = model.jac(np.zeros((n, 1)), np.zeros((m, 1)))[:, :, 0]
    B = model.g(np.zeros((n, 1)))[:, :, 0]
    Ad, Bd = np.eye(n) + dt * A, dt * B
    try:
        P = solve_discrete_are(Ad, Bd, Q * dt, R * dt)
    except (np.linalg.LinAlgError, ValueError) as err:
        raise ct.ControlArgument(
            f"nominal_model: its linearisation at the origin has no "
            f"stabilising Riccati solution for these Q, R ({err})") from None
    Kd = np.linalg.solve(R * dt + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    W = np.zeros((n, nterms))
    W[:, :n] = P @ (Ad - Bd @ Kd)       # the first n monomials are x_i
    network = CostateNetwork(W, degree, model, Q, R, dt)

    floor = 0.05 * np.min(np.minimum(-bounds[:, 0], bounds[:, 1]))
    log = []
    for stage in range(1, stages + 1):
        X = samples * (stage / stages)
        scale = 1.0 / np.maximum(np.sqrt(np.sum(X ** 2, axis=0)), floor)

        def residual(w, X=X, scale=scale):
            r = network.costate_residual(X, w.reshape(n, nterms)) * scale
            return r.ravel()

        with np.errstate(all='ignore'):
            sol = least_squares(residual, W.ravel(), method='lm',
                                max_nfev=max_nfev)
        if not np.all(np.isfinite(sol.x)):
            raise ct.ControlArgument(
                f"region: training diverged in stage {stage} of {stages} (the "
                f"least-squares fit of the costate network left finite "
                f"weights); no remedy is known to this message")
        W = sol.x.reshape(n, nterms)
        log.append(dict(scale=stage / stages, nfev=int(sol.nfev),
                        status=int(sol.status), message=sol.message,
                        max_residual=float(np.abs(sol.fun).max()),
                        rms_residual=float(np.sqrt(np.mean(sol.fun ** 2)))))
    network.weights = W
    final = network.costate_residual(samples)
    training = SNACTraining(log, float(np.abs(final).max()),
                            float(np.sqrt(np.mean(final ** 2))))

    inputs, outputs = signal_names(nominal_model, inputs, outputs)
    ctrl = static_system(once_per_input(network), name=name, inputs=inputs,
                         outputs=outputs)
    ctrl.snac, ctrl.snac_training = network, training
    return ctrl


def _weight(value, name, size, definite):
    """A symmetric cost weight: scalar, diagonal vector or matrix."""
    arr = as_finite_array(value, name)
    if arr.ndim == 0:
        arr = np.full(size, float(arr))
    if arr.ndim == 1 and arr.shape == (size,):
        arr = np.diag(arr)
    if arr.shape != (size, size):
        raise ct.ControlDimension(
            f"{name}: expected a scalar, a vector of length {size} or a "
            f"{size}x{size} matrix, got shape {arr.shape}")
    if not np.allclose(arr, arr.T, rtol=1e-12, atol=1e-12):
        raise ct.ControlArgument(
            f"{name}: expected a symmetric matrix, got {_short(value)}")
    low = np.min(np.linalg.eigvalsh(arr))
    if (definite and low <= 0) or (not definite and low < -1e-12):
        kind = 'positive definite' if definite else 'positive semidefinite'
        raise ct.ControlArgument(
            f"{name}: expected a {kind} matrix, got {_short(value)}")
    return arr


def _region(value, n):
    """Box bounds (n, 2) from a half-width or (low, high) rows."""
    arr = as_finite_array(value, 'region')
    if arr.ndim == 0 or arr.shape == (n,):
        half = np.broadcast_to(arr, (n,))
        arr = np.column_stack([-half, half])
    # (lower, upper), the layout of design_slack's region, read as rows
    pairs = arr.shape == (2, n) and np.all(arr[0] < 0) and np.all(arr[1] > 0)
    hint = (f"; it reads as (lower, upper) bounds: give {n} rows (low, "
            f"high), np.column_stack(region) = "
            f"{_short(arr.T.tolist())}") if pairs else ""
    if arr.shape != (n, 2):
        raise ct.ControlDimension(
            f"region: expected a half-width (scalar or {n} values) or {n} "
            f"rows (low, high), got shape {arr.shape}{hint}")
    if np.any(arr[:, 0] >= 0) or np.any(arr[:, 1] <= 0):
        raise ct.ControlArgument(
            f"region: expected a box around the origin (low < 0 < high in "
            f"every row), got {_short(value)}{hint}")
    return arr.astype(float)


def _check_model(model, X, U, n, m):
    """Shape, finiteness, equilibrium at the origin and affinity in U."""
    try:
        F = model.f(X, U)
        F0 = model.f(np.zeros((n, 1)), np.zeros((m, 1)))
    except Exception as err:
        raise ct.ControlArgument(
            f"nominal_model: its update function failed on states of the "
            f"region ({err!r})") from None
    if F.shape != X.shape or not np.all(np.isfinite(F)):
        raise ct.ControlArgument(
            f"nominal_model: expected finite rates of shape ({n},) in the "
            f"region, got {_short(F)}")
    scale = 1.0 + np.max(np.abs(F))
    if np.max(np.abs(F0)) > 1e-9 * scale:
        raise ct.ControlArgument(
            f"nominal_model: expected the origin to be an equilibrium "
            f"(f(0, 0) = 0), got f(0, 0) = {_short(F0[:, 0])}")
    affine = model.f(X, np.zeros_like(U)) + np.einsum(
        'imN,mN->iN', model.g(X), U)
    gap = np.max(np.abs(F - affine))
    if gap > 1e-6 * scale:
        raise ct.ControlArgument(
            f"nominal_model: expected a control-affine model "
            f"(f(X, U) = f(X, 0) + g(X) U); it differs by {gap:.3g} in the "
            f"region")

