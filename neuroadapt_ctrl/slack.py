"""Slack design: a slack matrix ``C`` for a plant with fewer controls than states.

Why ``C`` matters.  Linearise the loop at an operating point, ``A = df/dX``,
with the networks at zero and ``Xa = Xn`` (which the control solution keeps).
The following error ``e = X - Xn`` then obeys

    e' = (C S (A + I) - I) e,        S = the last n - m rows of G^-1,

whose eigenvalues are ``-1`` (m of them, along ``range(g0)``, set by the
approximate system's ``X - Xa`` term) and those of ``S A C`` (n - m of them:
the *slack poles*).  A ``C`` is good when ``S A C`` is Hurwitz: the error the
controls cannot act on directly is steered out through the coupling of the
states.  Write ``C = (N + Bo F) M``, with ``N`` an orthonormal basis of
``null(g0^T)`` and ``Bo`` of ``range(g0)``.  Then ``S A C`` is similar to
``A11 + A12 F`` with ``A11 = N^T A N`` and ``A12 = N^T A Bo``: choosing
``F`` is a state-feedback design on the unactuated part, the actuated
directions acting as its inputs (the regular form of sliding-mode design:
Utkin and Young 1978; Edwards and Spurgeon 1998, ch. 4).  ``M`` only scales:
it changes neither the slack poles nor the slack effort ``C Us``, but it
sets ``||G^-1||``, and so how well the fixed point contracts
(``||G^-1|| ||W|| < 1``, the paper's appendix).
"""

import warnings
from dataclasses import dataclass, field

import numpy as np
import control as ct
import scipy.linalg
import scipy.signal

from ._validation import _short, as_finite_array, positive_float
from .integrators import central_jacobian
from .model import ModelSplit, _constant_or_callable, known_model
from .solver import invert_control_map

__all__ = ['design_slack', 'score_slack', 'default_poles', 'SlackDesign']

#: Slack poles slower than this share of the model's slowest own rate
#: (`model_rate`) fail the score: a slack direction ten times slower than
#: the model itself moves leaves the states no control acts on behind
SLOW_POLE = -0.1

#: Grid points per axis of a region (a Halton set beyond `MAX_GRID` points)
GRID_POINTS, MAX_GRID = 3, 729


@dataclass(frozen=True)
class SlackDesign:
    """A slack matrix and its score (see `design_slack`, `score_slack`).

    Printing it gives the report.

    Parameters
    ----------
    C : ndarray, shape (n, n - m)
        The slack matrix at the operating point.
    points : ndarray, shape (k, n)
        The states it was scored at, the operating point first.
    slack_poles : ndarray, shape (k, n - m)
        Eigenvalues of ``S A C`` at each point: the rates of the following
        error along the slack directions (negative real parts decay).
    condition : ndarray, shape (k,)
        1-norm condition number of ``G = [g0 C]`` (inf where singular).
    slack_gain : ndarray, shape (k,)
        ``||C S||``: the slack effort ``C Us`` per unit of ``(A + I) e``
        that the networks must cancel; 1 when ``C`` is orthogonal to
        ``range(g0)``, large when nearly parallel.
    inverse_norm : ndarray, shape (k,)
        ``||G^-1||`` (2-norm): the fixed point contracts while the networks'
        Lipschitz constant in ``V`` stays below ``1 / ||G^-1||`` (the
        paper's appendix); a larger ``C`` lowers it, down to
        ``1 / sigma_min(g0)``.
    unmatched_gain : ndarray, shape (k,)
        ``||(I - C S (A + I))^-1 N||``: the steady following error per unit
        of a constant uncertainty outside ``range(g0)`` (``N``: an
        orthonormal basis of ``null(g0^T)``), networks off.  The networks
        cannot cancel such uncertainty; faster slack poles lower this gain.
    problems : tuple of str
        What fails, with the numbers and a remedy; empty when none.

    Examples
    --------
    >>> import neuroadapt_ctrl as nac
    >>> from neuroadapt_ctrl.systems import van_der_pol as vdp
    >>> print(nac.score_slack(vdp.create_nominal_model(), vdp.SLACK))
    slack matrix C = [[-10.] [ 10.]]
      at the operating point: slack poles [-1.], cond(G) 22, slack gain 1.41,
        ||G^-1|| 1.42, unmatched gain 2.24
      ok
    """

    C: np.ndarray
    points: np.ndarray
    slack_poles: np.ndarray
    condition: np.ndarray
    slack_gain: np.ndarray
    inverse_norm: np.ndarray
    unmatched_gain: np.ndarray
    problems: tuple = field(default=())

    @property
    def ok(self):
        """True when no criterion fails anywhere it was scored."""
        return not self.problems

    def __str__(self):
        worst = int(np.argmax(self.slack_poles.real.max(axis=1)))
        lines = [
            f"slack matrix C = {_short(self.C.round(4), 200)}",
            f"  at the operating point: slack poles "
            f"{_poles(self.slack_poles[0])}, cond(G) {self.condition[0]:.3g}, "
            f"slack gain {self.slack_gain[0]:.3g},",
            f"    ||G^-1|| {self.inverse_norm[0]:.3g}, unmatched gain "
            f"{self.unmatched_gain[0]:.3g}",
        ]
        if len(self.points) > 1:
            lines.append(
                f"  over {len(self.points)} states: slowest slack pole "
                f"{_poles(self.slack_poles[worst])} at X = "
                f"{_short(self.points[worst].round(4))}, max cond(G) "
                f"{np.max(self.condition):.3g}, max slack gain "
                f"{np.max(self.slack_gain):.3g}, max ||G^-1|| "
                f"{np.max(self.inverse_norm):.3g}, max unmatched gain "
                f"{np.max(self.unmatched_gain):.3g}")
        lines += ["  ok" if self.ok else "  problems:"] + \
            [f"  - {problem}" for problem in self.problems]
        return "\n".join(lines)


def _poles(values):
    return np.array2string(np.real_if_close(np.round(values, 4)),
                           precision=4)


class _Known:
    """The known model ``f``, ``g0`` and sizes, from a system or a split."""

    def __init__(self, model, g0, eps, params, u0=None):
        self.eps = positive_float(eps, 'eps')
        if params is not None and not isinstance(params, dict):
            raise ct.ControlArgument(
                f"params: expected a dict of parameters or None, got "
                f"{_short(params)}")
        self.params = dict(params or {})
        if isinstance(model, ModelSplit):
            if g0 is not None:
                raise ct.ControlArgument(
                    "g0: expected None with a ModelSplit (it has its g0)")
            self.n, self.m = model.nstates, model.ninputs
            self.g0 = model.g0
            self.f = model.f if model.f is not None else (
                lambda t, x, u, p: model.f0(t, x, p) + model.g0(t, x, p) @ u)
            self.slack = model.slack
            self.what = "the split's f(t, x, u, params)" \
                if model.f is not None else "the split's f0 + g0 U"
            self.derived = False
        elif isinstance(model, ct.NonlinearIOSystem):
            # g0 where the model operates: a model that clips its inputs
            # at U = 0 has no derivative there
            self.derived = g0 is None   # central differences of f in U
            self.f, g0 = known_model(model, g0, eps, None if u0 is None else
                                     _vector(u0, 'u0', model.ninputs),
                                     'model')
            self.n, self.m = model.nstates, model.ninputs
            self.g0, _ = _constant_or_callable(g0, 'g0', (self.n, self.m))
            self.slack = None
            self.what = "its update function"
        else:
            raise ct.ControlArgument(
                f"model: expected the known model (a continuous-time "
                f"NonlinearIOSystem) or a ModelSplit, got {_short(model)}")
        if self.m >= self.n:
            raise ct.ControlArgument(
                f"model: has {self.m} controls for {self.n} states; a slack "
                f"matrix is only needed with fewer controls than states")

    def linear(self, x, u):
        """``A = df/dX`` at ``(x, u)`` by central differences, and ``g0(x)``.

        A ``g0`` made by central differences is first checked against the
        one-sided ones (`split_model`'s check: a model that clips its
        inputs at ``U = 0`` is named as the cause, not the rank of g0).
        """
        f, p, h = self.f, self.params, self.eps
        # A and g0 are read from f: a non-finite f is their cause
        value = np.asarray(f(0.0, x, u, p), dtype=float)
        if not np.all(np.isfinite(value)):
            raise ct.ControlArgument(
                f"model: {self.what} returned non-finite values "
                f"{_short(value)} at X = {_short(x)}, U = {_short(u)}, where "
                f"df/dX{' and g0' if self.derived else ''} are taken by "
                f"central differences of it")
        check_one_sided = getattr(self.g0, 'check_one_sided', None)
        if check_one_sided is not None:
            check_one_sided(0.0, x, p)
        A = central_jacobian(lambda z: f(0.0, z, u, p), x,
                             np.full(self.n, h))
        B = self.g0(0.0, x, p)
        if self.derived and not np.all(np.isfinite(B)):
            raise ct.ControlArgument(
                f"model: g0 (no g0 given) is the central differences of "
                f"{self.what} in U, and they are not finite at X = "
                f"{_short(x)}: got {_short(B)}; {self.what} returned "
                f"non-finite values near U = "
                f"{_short(getattr(self.g0, 'u0', u))}")
        B = as_finite_array(B, 'g0(t, x, params)', (self.n, self.m))
        if not np.all(np.isfinite(A)):
            raise ct.ControlArgument(
                f"model: df/dX is the central differences of {self.what} "
                f"in X, and they are not finite at X = {_short(x)}, U = "
                f"{_short(u)}: got {_short(A)}; {self.what} returned "
                f"non-finite values within {h:g} of that X")
        return as_finite_array(A, 'df/dX (central differences of f)',
                               (self.n, self.n)), B


def design_slack(model, x0=0.0, u0=0.0, poles=None, region=None, g0=None,
                 params=None, eps=1e-6, scale=10.0, free=None,
                 state_scale=None):
    """Propose a constant slack matrix ``C`` by pole placement.

    At the operating point ``(x0, u0)``: ``A = df/dX``, ``B = g0(x0)``,
    ``N`` and ``Bo`` orthonormal bases of ``null(B^T)`` and ``range(B)``.
    ``F`` places the eigenvalues of ``A11 + A12 F`` (``A11 = N^T A N``,
    ``A12 = N^T A Bo``) at `poles`, which makes them the slack poles of the
    loop: the rates at which the following error ``X - Xn`` decays along the
    directions no control acts on (see the module notes and the method
    page).  Then ``C = s (N + Bo F)``, scaled so that its weakest direction
    is `scale` (10) times the weakest control, ``sigma_min(C) = 10
    sigma_min(B)``: the slack rows of ``G^-1`` are then a tenth of the
    control rows, so what the networks learn in ``Us`` weighs little in the
    fixed point's contraction, and the slack controls stay small.  A
    smaller ``C`` weakens the contraction (the wing-rock benchmark stops
    converging at 1, not at 3, 10 or 30); a larger one only raises
    ``cond(G)``.

    Parameters
    ----------
    model : NonlinearIOSystem or ModelSplit
        The known model ``X' = f(X, U)`` (the nominal model, usually), or a
        split of it (its own slack is ignored).
    x0, u0 : array_like
        Operating point (state and control); scalars broadcast.  Default 0.
        ``g0`` of a system is taken at `u0` (`split_model`'s ``u0``).
    poles : array_like, optional
        The ``n - m`` slack poles, negative real parts (complex ones in
        conjugate pairs).  Default `default_poles`: ``-r``, ``-1.25 r``,
        ``-1.5 r``, ... with ``r`` the model's own rate at `x0`, the
        spectral radius of its linearisation ``A`` or of ``N^T A N`` (the
        directions no control acts on), whichever is larger (1 where
        neither has a nonzero eigenvalue): the same design in seconds as
        in hours.
    region : (array_like, array_like), optional
        Lower and upper state bounds of the operating region; the design is
        scored over a grid of it (`score_slack`).
    g0 : array_like or callable, optional
        Analytic ``g0(t, x, params)`` when `model` is a system (see
        `split_model`).
    params : dict, optional
        Parameters of `model`.
    eps : float
        Central-difference step.
    scale : float
        ``sigma_min(C) / sigma_min(B)`` (positive).  A larger ``C`` shrinks
        the slack controls the networks see, in proportion, without moving
        the slack poles, and raises ``cond(G)`` as much.
    free : array_like, shape (n, q), optional
        Following-error directions that ``C`` must contain, ``q < n - m``,
        one control (``m = 1``).  At a steady state the loop holds the
        error to ``l^T e = 0`` for the ``l`` orthogonal to ``C``: a
        direction in ``C`` is left to the plant, which is what a steady
        mismatch needs where the plant cannot settle where the model does
        (a softer spring, a link that must twist more).  Then `poles` has
        ``n - m - q`` entries, the poles placed; the other ``q`` land where
        the constraint puts them (``slack_poles`` of the result gives them
        all).
    state_scale : array_like, shape (n,), optional
        A positive size per state (an operating region's half-ranges): the
        design is made for the states divided by it and ``C`` scaled back,
        so that a model in pascals and metres gets the design it gets in
        megapascals and millimetres (the slack poles do not depend on
        it).  Default 1 for every state: the model's own units.

    Returns
    -------
    SlackDesign
        ``.C`` is the matrix (pass it as ``slack=``), and the score.

    Raises
    ------
    ControlArgument
        If some control has no effect at `x0`, or if the directions no
        control acts on are not stabilisable through the coupling at `x0`
        (then no constant ``C`` makes the plant follow there).

    Examples
    --------
    Van der Pol: the slack pole at -1 gives the paper's direction
    ``C ~ [-1, 1]``:

    >>> import neuroadapt_ctrl as nac
    >>> from neuroadapt_ctrl.systems import van_der_pol as vdp
    >>> design = nac.design_slack(vdp.create_nominal_model())
    >>> (design.C / design.C[1]).round(6).ravel()
    array([-1.,  1.])
    >>> design.slack_poles[0].round(6), design.ok
    (array([-1.]), True)
    """
    known = _Known(model, g0, eps, params, u0)
    n, m, ns = known.n, known.m, known.n - known.m
    x0 = _vector(x0, 'x0', n)
    u0 = _vector(u0, 'u0', m)
    A, B = known.linear(x0, u0)
    rank = np.linalg.matrix_rank(B)
    if rank < m:
        raise ct.ControlArgument(
            f"model: g0(x0) has rank {rank} < {m} at x0 = {_short(x0)}: some "
            f"control has no effect there; choose another operating point "
            f"x0, or check g0")
    D = np.ones(n) if state_scale is None else \
        as_finite_array(state_scale, 'state_scale', (n,))
    if np.any(D <= 0):
        raise ct.ControlArgument(
            f"state_scale: expected positive sizes, got {_short(D)}")
    # the design in the scaled states z = x / D: A_z = D^-1 A D, B_z = D^-1 B
    A, B = A * D[None, :] / D[:, None], B / D[:, None]
    N, Bo = scipy.linalg.null_space(B.T), scipy.linalg.orth(B)
    A11, A12 = N.T @ A @ N, N.T @ A @ Bo
    if free is not None:
        free = _free_argument(free, n, ns, m)
        if state_scale is not None:
            free = scipy.linalg.orth(free / D[:, None])
    if free is None:
        if poles is None:
            poles = default_poles(A, ns, A11)
        F = _place(A11, A12, _poles_argument(poles, ns), x0)
    else:
        if poles is None:
            poles = default_poles(A, ns - free.shape[1], A11)
        poles = _poles_argument(poles, ns - free.shape[1])
        F = _place_keeping(A11, A12, N.T @ free, Bo.T @ free, poles, x0)
    C0 = N + Bo @ F
    C = D[:, None] * C0 * (positive_float(scale, 'scale')
                           * np.linalg.svd(B, compute_uv=False)[-1]
                           / np.linalg.svd(C0, compute_uv=False)[-1])
    return _score(known, C, x0, u0, region)


def model_rate(A, slowest=False):
    """The model's own rate at a point: the spectral radius of its
    linearisation ``A`` (at least its fastest instability), or with
    `slowest` the smallest nonzero ``|eigenvalue|``; 1 in its unit of time
    where ``A`` has no nonzero eigenvalue (a chain of integrators)."""
    sizes = np.abs(np.linalg.eigvals(A))
    sizes = sizes[sizes > 1e-9 * max(float(sizes.max(initial=0.0)), 1e-300)]
    if not sizes.size:
        return 1.0
    return float(sizes.min() if slowest else sizes.max())


def default_poles(A, count, unactuated=None):
    """The default slack poles: ``-r (1, 1.25, 1.5, ...)``.

    ``r = model_rate(A)``, the spectral radius of ``A``: the model's own
    time scale, whatever its unit of time (a converter's LC resonance, a
    heater's hour), and fast enough to outrun the open-loop instability.
    With `unactuated`, ``r`` is at least its spectral radius too: the
    directions no control acts on can move faster than ``A``'s modes (a
    PVTOL aircraft at hover: ``A``'s only nonzero eigenvalue is its drag,
    0.0125 1/s, while the direction mixing its sway and roll rates tips
    over at 0.69 1/s).  Distinct, 25 % apart: pole placement with several
    inputs handles a repeated pole poorly, and with one input not at all.

    Parameters
    ----------
    A : ndarray, shape (n, n)
        The linearised known model, ``df/dX``.
    count : int
        Number of slack poles, ``n - m``.
    unactuated : ndarray, shape (n - m, n - m), optional
        ``N^T A N``, ``A`` on the directions ``N`` no control acts on.

    Returns
    -------
    ndarray, shape (count,)

    Examples
    --------
    >>> import numpy as np
    >>> import neuroadapt_ctrl as nac
    >>> A = np.array([[0.0, 1.0], [4.0, 0.0]])     # eigenvalues +-2
    >>> nac.default_poles(A, count=3)
    array([-2. , -2.5, -3. ])
    """
    rate = model_rate(A)
    if unactuated is not None and np.size(unactuated):
        rate = max(rate, float(np.abs(np.linalg.eigvals(unactuated)).max()))
    return -rate * (1.0 + 0.25 * np.arange(count))


def score_slack(model, C=None, x0=0.0, u0=0.0, region=None, g0=None,
                params=None, eps=1e-6):
    """Score a slack matrix on the criteria of `design_slack`, as a report.

    At the operating point and over the region, the slack poles (real
    parts below `SLOW_POLE` = -0.1 times the model's slowest own rate at
    `x0`, `model_rate`, else the following error decays late,
    or not at all, along the slack directions) and the conditioning of
    ``G = [g0 C]`` (nonsingular) decide ``.ok``; the slack gain ``||C S||``
    and ``||G^-1||`` are reported.  Whether ``C`` is large enough shows in
    a run, in the size of the slack controls (`following_report`).

    Parameters
    ----------
    model : NonlinearIOSystem or ModelSplit
        The known model, or its split.
    C : array_like or callable, optional
        The slack matrix, constant or ``C(t, x, params)``; default the
        split's own.
    x0, u0, region, g0, params, eps
        See `design_slack`.

    Returns
    -------
    SlackDesign
        Print it for the report; ``.ok`` is False when a criterion fails,
        and ``.problems`` says which, where, and what to change.

    Examples
    --------
    The all-positive reading of the paper's Van der Pol ``C`` puts the
    slack pole at +1:

    >>> import neuroadapt_ctrl as nac
    >>> from neuroadapt_ctrl.systems import van_der_pol as vdp
    >>> report = nac.score_slack(vdp.create_nominal_model(), [[10.0], [10.0]])
    >>> report.ok, report.slack_poles[0].round(6)
    (False, array([1.]))
    """
    # g0 at the operating input: a model undefined at U = 0 (a turbine's
    # head (q / G)^2) is scored where it works
    known = _Known(model, g0, eps, params, u0)
    if C is None:
        if known.slack is None:
            raise ct.ControlArgument(
                "C: expected the slack matrix to score (the model has none)")
        slack = known.slack
    else:
        slack, _ = _constant_or_callable(C, 'C', (known.n, known.n - known.m))
    x0 = _vector(x0, 'x0', known.n)
    u0 = _vector(u0, 'u0', known.m)
    return _score(known, slack, x0, u0, region)


def _score(known, slack, x0, u0, region):
    """Score `slack` (a matrix or a callable) at `x0` and over `region`."""
    points = np.vstack([x0[None, :], _region_points(region, known.n, x0)])
    m = known.m
    if not callable(slack):
        slack = _constant_or_callable(slack, 'C', (known.n, known.n - m))[0]
    rows = []
    for x in points:
        A, B = known.linear(x, u0)
        C = as_finite_array(slack(0.0, x, known.params), 'C(t, x, params)',
                            (known.n, known.n - m))
        G = np.hstack([B, C])
        Ginv = invert_control_map(G)
        if Ginv is None:
            rows.append((np.full(known.n - m, np.nan), np.inf, np.inf, np.inf,
                         np.inf))
            continue
        S = Ginv[m:]
        # steady following error under a constant uncertainty, networks off
        steady = np.eye(known.n) - C @ S @ (A + np.eye(known.n))
        try:
            unmatched = np.linalg.norm(np.linalg.solve(
                steady, scipy.linalg.null_space(B.T)), 2)
        except np.linalg.LinAlgError:       # a slack pole at 0
            unmatched = np.inf
        rows.append((np.linalg.eigvals(S @ A @ C), np.linalg.cond(G, 1),
                     np.linalg.norm(C @ S, 2), np.linalg.norm(Ginv, 2),
                     unmatched))
    poles, condition, gain, inverse, unmatched = (np.array(col)
                                                  for col in zip(*rows))
    C0 = np.asarray(slack(0.0, x0, known.params), dtype=float)
    rate = model_rate(known.linear(x0, u0)[0], slowest=True)
    return SlackDesign(C0, points, poles, condition, gain, inverse, unmatched,
                       tuple(_problems(points, poles, condition, rate)))


def _problems(points, poles, condition, rate):
    """The failed criteria, each with where, the numbers and a remedy
    (`rate`, the model's slowest own, `model_rate`, sets what is slow)."""
    problems = []
    singular = ~np.isfinite(condition)
    if singular.any():
        x = points[np.argmax(singular)]
        problems.append(
            f"G = [g0 C] is singular or badly conditioned at X = "
            f"{_short(x.round(4))} ({singular.sum()} of {len(points)} "
            f"states): choose C with columns outside range(g0) there")
    fast = np.full(len(points), -np.inf)
    fast[~singular] = poles[~singular].real.max(axis=1)
    if np.any(fast >= 0):
        k = int(np.argmax(fast))
        problems.append(
            f"slack pole {_poles(poles[k])} at X = {_short(points[k].round(4))}"
            f" has a non-negative real part: the following error X - Xn "
            f"{'grows' if fast[k] > 0 else 'does not decay'} along the slack "
            f"directions; change the direction of C (for example a sign), or "
            f"use design_slack")
    elif np.any(fast > SLOW_POLE * rate):
        k = int(np.argmax(fast))
        problems.append(
            f"slack pole {_poles(poles[k])} at X = {_short(points[k].round(4))}"
            f" is slow (time constant {-1 / fast[k]:.3g}, against the model's "
            f"own {1 / rate:.3g}, in its unit of time): the states no control "
            f"acts on follow late; place the slack poles faster "
            f"(design_slack)")
    return problems


def _vector(value, name, size):
    arr = as_finite_array(value, name)
    if arr.ndim == 0:
        return np.full(size, float(arr))
    if arr.shape != (size,):
        raise ct.ControlDimension(
            f"{name}: expected a scalar or a vector of length {size}, got "
            f"shape {arr.shape}")
    return arr


def _poles_argument(poles, size):
    arr = np.atleast_1d(np.asarray(poles))
    if arr.shape != (size,) or not np.issubdtype(arr.dtype, np.number) \
            or not np.all(np.isfinite(arr)):
        raise ct.ControlDimension(
            f"poles: expected {size} finite slack poles (one per slack "
            f"control), got {_short(poles)}")
    if np.any(arr.real >= 0):
        raise ct.ControlArgument(
            f"poles: expected negative real parts (the following error must "
            f"decay), got {_short(poles)}")
    return arr


def _place(A11, A12, poles, x0):
    """``F`` with ``eig(A11 + A12 F) = poles``."""
    # place_poles wants a full-column-rank input matrix: use A12's range
    U, sv, Vt = np.linalg.svd(A12, full_matrices=False)
    keep = sv > sv[0] * 1e-10 if sv.size and sv[0] > 0 else np.zeros(0, bool)
    if not keep.any():
        raise ct.ControlArgument(
            f"model: at x0 = {_short(x0)} the states no control acts on are "
            f"not coupled to the controlled ones (N^T A Bo = 0), so no slack "
            f"matrix can make them follow; choose another operating point "
            f"x0 or add a control")
    basis = Vt[keep].T
    hint = (f"If the unactuated states are not stabilisable through the "
            f"coupling (eigenvalues of N^T A N: "
            f"{_poles(np.linalg.eigvals(A11))}), no constant C makes them "
            f"follow; otherwise choose distinct poles, each repeated at most "
            f"{int(keep.sum())} times (the rank of the coupling)")
    try:
        with warnings.catch_warnings():     # non-convergence: checked below
            warnings.simplefilter('ignore', UserWarning)
            gain = scipy.signal.place_poles(A11, A12 @ basis,
                                            poles).gain_matrix
    except ValueError as err:
        raise ct.ControlArgument(
            f"poles: cannot place the slack poles {_short(poles)} at x0 = "
            f"{_short(x0)}: {err}.  {hint}") from None
    F = -basis @ gain
    placed = np.linalg.eigvals(A11 + A12 @ F)
    # every requested pole must be matched (a greedy nearest match)
    left = list(placed)
    for pole in poles:
        k = int(np.argmin(np.abs(np.array(left) - pole)))
        if not np.all(np.isfinite(F)) or \
                abs(left[k] - pole) > 1e-6 * max(1.0, abs(pole)):
            raise ct.ControlArgument(
                f"poles: pole placement did not reach the slack poles "
                f"{_short(poles)} at x0 = {_short(x0)} (it gave "
                f"{_poles(placed)}).  {hint}")
        left.pop(k)
    return F


def _free_argument(free, n, ns, m):
    if ns == 1:
        # 0 < q < ns has no solution: a direction C must contain would be
        # all of C's one column
        raise ct.ControlArgument(
            f"free: does not apply with one slack control (n - m = {n} - "
            f"{m} = 1): C has a single column, so a direction it must "
            f"contain would be the whole of C and leave no slack pole to "
            f"place; free takes q directions with 0 < q < n - m, got "
            f"{_short(free)}")
    free = np.asarray(free, dtype=float)
    if free.ndim == 1:
        free = free[:, None]
    if free.ndim != 2 or free.shape[0] != n or not 0 < free.shape[1] < ns \
            or not np.all(np.isfinite(free)):
        raise ct.ControlDimension(
            f"free: expected an array of shape ({n}, q), 0 < q < {ns} (the "
            f"number of slack controls), got {_short(free)}")
    if m != 1:
        raise ct.ControlArgument(
            f"free: supported for one control, the model has {m}")
    if np.linalg.matrix_rank(free) < free.shape[1]:
        raise ct.ControlArgument(
            f"free: expected independent directions, got rank "
            f"{np.linalg.matrix_rank(free)} of {free.shape[1]}")
    return free


def _place_keeping(A11, A12, Nv, Bv, poles, x0):
    """``F`` (one control) with ``F Nv = Bv``, so that ``N + Bo F`` spans
    the directions ``N Nv + Bo Bv``, and `poles` among the eigenvalues of
    ``A11 + A12 F``.  ``det(rI - A11 - A12 F)`` is affine in ``F`` (a
    rank-one update): a pole ``r`` is one linear equation in ``F`` (its
    real and imaginary parts for a complex pair), each scaled to its
    largest coefficient."""
    ns = A11.shape[0]
    rows, rhs = [Nv.T], [Bv.ravel()]
    for r in poles:
        if r.imag < 0:
            continue            # its conjugate's equations hold for it too
        shifted = r * np.eye(ns) - A11
        at_zero = np.linalg.det(shifted)            # the value at F = 0
        slope = np.array([np.linalg.det(shifted - np.outer(A12[:, 0], e))
                          for e in np.eye(ns)]) - at_zero
        parts = (np.real, np.imag) if r.imag > 0 else (np.real,)
        for part in parts:
            size = max(float(np.abs(part(slope)).max()), 1e-300)
            rows.append(part(slope)[None, :] / size)
            rhs.append([-part(at_zero) / size])
    M, b = np.vstack(rows), np.concatenate(rhs)
    if np.linalg.cond(M) > 1e10:
        raise ct.ControlArgument(
            f"free: at x0 = {_short(x0)} no slack matrix both keeps these "
            f"directions and places the slack poles {_short(poles)}: the "
            f"conditions are dependent (a pole no control can move, or a "
            f"direction that fixes it); no remedy is known to this message")
    return np.linalg.solve(M, b)[None, :]


def _rows_hint(region, n, x0=None):
    """If `region` reads as `n` rows ``(low, high)``, one per state (the
    layout of `create_snac_controller`), the (lower, upper) it meant."""
    try:
        rows = np.asarray(region, dtype=float)
    except (TypeError, ValueError):
        return ""
    if rows.shape != (n, 2) or not np.all(rows[:, 0] < rows[:, 1]) or (
            x0 is not None and not np.all((rows[:, 0] <= x0)
                                          & (x0 <= rows[:, 1]))):
        return ""
    return (f"; it reads as {n} rows (low, high), one per state: give "
            f"region=({_short(rows[:, 0])}, {_short(rows[:, 1])}) (lower, "
            f"upper)")


def _region_points(region, n, x0=None):
    """Scoring states of a box region: a grid, or a Halton set if large."""
    if region is None:
        return np.zeros((0, n))
    if not isinstance(region, (tuple, list)) or len(region) != 2:
        raise ct.ControlArgument(
            f"region: expected (lower, upper) state bounds, got "
            f"{_short(region)}{_rows_hint(region, n)}")
    lower, upper = (_vector(bound, f'region[{k}]', n)
                    for k, bound in enumerate(region))
    if np.any(upper < lower):
        raise ct.ControlArgument(
            f"region: expected lower <= upper, got {_short(lower)} and "
            f"{_short(upper)}{_rows_hint(region, n)}")
    hint = _rows_hint(region, n, x0)
    if hint and (np.any(upper == lower) or (x0 is not None and not np.all(
            (lower <= x0) & (x0 <= upper)))):
        # (lower, upper) gives a flat box, or one without the operating
        # point, where the rows reading is a box around it: ambiguous
        raise ct.ControlArgument(
            f"region: as (lower, upper) the box {_short(lower)} to "
            f"{_short(upper)} is flat or excludes x0 = {_short(x0)}{hint}")
    if GRID_POINTS ** n <= MAX_GRID:
        axes = np.linspace(0.0, 1.0, GRID_POINTS)
        unit = np.stack(np.meshgrid(*[axes] * n, indexing='ij'),
                        axis=-1).reshape(-1, n)
    else:
        from scipy.stats import qmc
        unit = qmc.Halton(n, scramble=False).random(MAX_GRID)
    return lower + unit * (upper - lower)


def check_slack_poles(split, x0=0.0, u0=0.0, params=None, stacklevel=3):
    """Warn when the slack matrix puts a slack pole off the left half-plane
    at ``(x0, u0)``: the loop builds, and fails later in the solve, which is
    no place to find the cause."""
    try:
        with np.errstate(all='ignore'):
            poles = score_slack(split, x0=x0, u0=u0,
                                params=params).slack_poles[0]
    except Exception:   # noqa: BLE001 - the model's or C's, raised elsewhere
        return
    if np.all(np.isfinite(poles)) and poles.real.max() >= 0:
        worst = poles[np.argmax(poles.real)]
        at = "X = 0, U = 0" if not (np.any(x0) or np.any(u0)) else (
            f"X = {np.array2string(np.atleast_1d(x0), precision=4)}, U = "
            f"{np.array2string(np.atleast_1d(u0), precision=4)}")
        warnings.warn(
            f"slack: C puts a slack pole at {worst:.3g} at {at} (a "
            f"non-negative real part): the following error X - Xn "
            f"{'grows' if worst.real > 0 else 'does not decay'} along the "
            f"direction(s) no control acts on, and the control solve may "
            f"fail later; change C's direction (a sign, say) or let "
            f"nac.design_slack(nominal_model) place the poles "
            f"(nac.score_slack scores a C over a region)", UserWarning,
            stacklevel=stacklevel)
