"""One call: the adaptive loop for a plant, every choice made by a stated rule.

`augment` takes what a user has (the plant, the nominal model, the nominal
controller, where the loop will run) and makes the choices the factories
leave open, each by a rule it reports:

- the operating region: a run of the nominal loop (or the user's);
- the split of the model at the operating input, not at ``U = 0``;
- a network on every channel but a kinematic row (``x_i' = x_j``), where
  there is nothing to learn;
- factors of the states normalised by the region, of the controls only
  where the model is not affine in them;
- the gains from the nominal loop's own rates, in the region's units.
"""

import inspect
import warnings
from dataclasses import dataclass, replace

import numpy as np
import control as ct
import scipy.linalg

from ._validation import (_short, as_finite_array, continuous_system,
                          instance_of, positive_float,
                          per_channel, state_indices, state_names,
                          time_points)
from .actuator import input_bounds
from .basis import KroneckerBasis, SineFactor, TrigFactor
from .integrators import central_jacobian
from .loop import (controller_linearisation,
                   create_adaptive_loop, nominal_law_gain)
from .model import known_model, split_model
from .networks import ChannelNetworks
from .region import OperatingRegion, nominal_run
from .sampled import check_period, following_rate_bound
from .simulate import _inputs
from .slack import check_slack_poles, design_slack, score_slack

__all__ = ['augment', 'Design']

#: A row of g0 (in the region's units) below this share of the largest is
#: no control path
REACH = 1e-6
#: A channel whose remainder f - f0 - g0 U is beyond this share of g0 U over
#: the region is not affine in the control
AFFINE = 1e-3
#: The directions no control acts on are left alone when their own poles
#: are faster than this share of K
SLOW_OWN = 0.1
#: A mode of the nominal loop sets K when its share in a followed state (in
#: the region's units) is at least this share of its largest
PARTICIPATION = 1e-3
#: A zero is in the right half-plane when its real part is beyond this
#: share of its modulus (an undamped pair's, numerically, is not)
RIGHT_HALF_PLANE = 1e-6
#: A zero this close to a pole of the model's linearisation (relative to
#: its modulus) cancels it
CANCELS = 1e-6
#: Above this many RK4 steps over the span, a mode of the nominal loop is
#: too fast to integrate with it (a motor's electrical pole), and `augment`
#: says which state to neglect
STIFF_STEPS = 1e6
#: Kronecker products of [1, sin, cos] on up to this many states (3**n
#: terms per channel), of [1, sin] beyond
TRIG_STATES = 4


@dataclass(frozen=True)
class Design:
    """The choices `augment` made, and why.  Printing it gives the report.

    Parameters
    ----------
    region : OperatingRegion
    networks_on : tuple of int
        The channels with a network.
    affine : tuple of bool
        Per channel with a network: whether the model is affine in the
        control there (then the network takes no control factors).
    follow : tuple of int
        The states the loop must make follow.
    K, Ka, gamma : float
        The gains.
    slack_poles : ndarray or None
        The slack poles placed (fewer controls than states).
    lines : tuple of str
        The report, a line per choice.
    following_integral : dict or None
        ``{i: gain}``, the `create_adaptive_loop` ``following_integral``
        applied where no control reaches the integrated states directly
        (see `augment`'s Notes), else None.
    step : float
        An RK4 step for the loop, in the model's unit of time: a tenth of
        its fastest designed time constant ``1 / Ka``, and no longer than
        the time constant of the nominal loop's fastest mode (pass it to
        `simulate`; its default step warns when ten times longer).

    Examples
    --------
    >>> import numpy as np
    >>> import neuroadapt_ctrl as nac
    >>> from neuroadapt_ctrl.systems import van_der_pol as vdp
    >>> nominal = vdp.create_nominal_model()
    >>> loop = nac.augment(vdp.create_plant(), nominal,
    ...                    vdp.create_nominal_controller(nominal), [1.0, 1.0],
    ...                    np.linspace(0, 15, 151))
    >>> loop.design.networks_on, loop.design.follow
    ((1,), (0, 1))
    """

    region: OperatingRegion
    networks_on: tuple
    affine: tuple
    follow: tuple
    K: float
    Ka: float
    gamma: float
    slack_poles: object
    lines: tuple
    step: float = None
    following_integral: dict = None

    def __str__(self):
        return "\n".join(self.lines)


def _one_line(array):
    """An array's numbers on one line (a gain matrix in a sentence)."""
    return np.array2string(np.asarray(array), precision=3,
                           max_line_width=10 ** 6).replace("\n", "")


def _integrator_of(rate, x):
    """``(j, c)`` when ``rate = c x_j`` at every sampled state (a row of a
    chain of integrators), else None."""
    scale = max(float(np.max(np.abs(rate))), 1e-300)
    for j in range(x.shape[1]):
        column = x[:, j]
        c = float(column @ rate / max(float(column @ column), 1e-300))
        if c != 0 and np.max(np.abs(rate - c * column)) <= 1e-9 * scale:
            return j, c
    return None


def _given_region(region, n, m):
    """The user's `region`: an `OperatingRegion`, or ``(x_bounds,
    u_bounds)``, of the nominal model's ``n`` states and ``m`` controls."""
    if not isinstance(region, OperatingRegion):
        try:
            x_bounds, u_bounds = region
        except (TypeError, ValueError):
            raise ct.ControlArgument(
                f"region: expected an OperatingRegion or a pair (x_bounds, "
                f"u_bounds), got {_short(region)}") from None
        try:
            region = OperatingRegion.from_bounds(x_bounds, u_bounds)
        except (ct.ControlArgument, ct.ControlDimension) as error:
            raise type(error)(f"region: {error}") from None
    if region.x_centre.size != n or region.u_centre.size != m:
        raise ct.ControlDimension(
            f"region: expected {n} states and {m} controls (the nominal "
            f"model's), got {region.x_centre.size} and "
            f"{region.u_centre.size}")
    return region


#: Beyond this many half-ranges from the region's centre a normalised
#: signal folds in the sine factors (sin is monotonic within pi/2)
FOLD = np.pi / 2


def _outside_region(region, outputs, n):
    """Where the nominal run leaves a given region beyond `FOLD` half-
    ranges: there the features, normalised by it, fold ("" where not)."""
    signals = [(f"x[{i}]", outputs[i], region.x_centre[i], region.x_scale[i])
               for i in range(n)] + [
        (f"u[{j}]", outputs[n + j], region.u_centre[j], region.u_scale[j])
        for j in range(region.u_centre.size)]
    far = []
    for name, values, centre, scale in signals:
        k = int(np.argmax(np.abs(values - centre)))
        reach = abs(values[k] - centre) / scale
        if reach > FOLD:
            far.append(f"{name} = {values[k]:.4g}, {reach:.3g} half-ranges "
                       f"from the region's {centre:.4g} +- {scale:.3g}")
    if not far:
        return ""
    return (f"region: the nominal loop's run reaches {'; '.join(far)}: the "
            f"networks' features, normalised by the region, fold beyond "
            f"pi/2 half-ranges (sine and cosine are not monotonic there), "
            f"so the networks cannot tell those states apart")


def _integrated_states(nominal_model, nominal_controller, region, params):
    """The states the nominal controller integrates, in order: its states
    ``z_k' = x_i - (command)`` (a zero row of its own linearised dynamics,
    one state input with a nonzero gain), as python-control's
    ``create_statefbk_iosystem(..., integral_action=C)`` builds for ``C``
    of unit rows.  Empty when it has no such state (or no linearisation)."""
    nz = nominal_controller.nstates
    if nz == 0 or nominal_model.output_labels != nominal_model.state_labels:
        return ()
    lin, _, state_inputs, _ = controller_linearisation(
        nominal_model, nominal_controller, region.x_centre, params)
    if lin is None:     # no linearisation: no rule
        return ()
    A, B = np.asarray(lin.A, float), np.asarray(lin.B, float)
    found = []
    for row in range(nz):
        scale = max(float(np.abs(B[row]).max()), 1e-300)
        if np.abs(A[row]).max() > 1e-9 * scale:
            continue
        gains = [i for i, k in enumerate(state_inputs)
                 if k is not None and abs(B[row, k]) > 1e-9 * scale]
        if len(gains) == 1 and gains[0] not in found:
            found.append(gains[0])
    return tuple(found)


def _chain(reached, kinematic):
    """The control's chain: the rows the control reaches and the
    integrators of them (``x_i' = c x_j``, ``x_j`` on the chain)."""
    chain = set(np.flatnonzero(reached))
    grown = True
    while grown:
        grown = False
        for i, row in enumerate(kinematic):
            if i not in chain and row is not None and row[0] in chain:
                chain.add(i)
                grown = True
    return chain


def _behind_the_chain(A, B, reached, kinematic, networks_on):
    """The steady following errors off the control's chain: an orthonormal
    basis (n, q) of the errors ``e`` at which the model's linearisation can
    rest, ``A e`` in ``range(B)`` plus the rows a network learns (where a
    steady mismatch can sit), with ``e`` zero on the chain: the rows the
    control reaches and the integrators of them (``x_i' = c x_j``, ``x_j``
    on the chain).  ``(chain, basis)``, or None when there is none."""
    n = A.shape[0]
    chain = _chain(reached, kinematic)
    if len(chain) == n:
        return None
    rest = np.hstack([B, np.eye(n)[:, list(networks_on)]])
    beyond = scipy.linalg.null_space(rest.T)      # where no mismatch sits
    at_rest = np.vstack([beyond.T @ A, np.eye(n)[sorted(chain)]])
    behind = scipy.linalg.null_space(at_rest)
    return (sorted(chain), behind) if behind.shape[1] else None


def _slack_keeping(model, x0, u0, params, poles, behind, margin,
                   state_scale):
    """``((C, slack poles), settles)``: the `design_slack` with `behind` in
    ``C``, the first ``n - m - q`` of `poles` placed, scaled up by 1, 2, 4,
    ... 16, the scale whose slack poles are all faster than `margin` and
    least spread (largest over smallest ``|Re|``), or None when no scale
    makes them so; `settles`, whether some scale made them stable at all
    (the states behind the chain settle with it held, if slowly)."""
    if behind.shape[1] == poles.size:
        # as many directions behind the chain as slack controls: C is
        # them, with no pole left to place
        found = score_slack(model, behind, x0=x0, u0=u0,
                            params=params).slack_poles[0]
        settles = bool(np.max(found.real) < 0)
        return (None if np.max(found.real) >= -margin else (behind, found)), \
            settles
    best, settles = None, False
    for factor in 2.0 ** np.arange(5):
        placed = factor * poles[:poles.size - behind.shape[1]]
        try:
            design = design_slack(model, x0=x0, u0=u0, poles=placed,
                                  params=params, free=behind,
                                  state_scale=state_scale)
        except ct.ControlArgument:
            continue
        found = design.slack_poles[0]
        settles = settles or bool(np.max(found.real) < 0)
        if np.max(found.real) >= -margin:
            continue
        spread = float(np.max(np.abs(found)) / np.min(np.abs(found.real)))
        if best is None or spread < best[0]:
            best = (spread, design.C, found)
    return (None if best is None else best[1:]), settles


def _follow_slack(A, B, follow):
    """The slack matrix that lets exactly the `follow` rows follow: ``C``
    the unit directions of the other states (``g0`` square on the followed
    rows), and the poles of what the others then do (the zero dynamics
    ``A_rr - B_r B_f^-1 A_fr``).  None when ``B_f`` is singular."""
    n = A.shape[0]
    rest = [i for i in range(n) if i not in follow]
    f = list(follow)
    Bf = B[f]
    if np.linalg.cond(Bf) > 1e8:
        return None
    zero_dynamics = A[np.ix_(rest, rest)] - B[rest] @ np.linalg.solve(
        Bf, A[np.ix_(f, rest)])
    return np.eye(n)[:, rest], np.linalg.eigvals(zero_dynamics)


def _left_to_plant(lines, follow, left, where):
    """`follow` without the states `left` to the plant, and the design's
    follow line (in `lines`) saying so: they are `where`."""
    follow = tuple(i for i in follow if i not in left)
    at = next(k for k, line in enumerate(lines) if line.startswith("follow: "))
    lines[at] = (f"follow: {state_names(follow)} (the nominal controller "
                 f"integrates none; {state_names(left)}, {where}, is left to "
                 f"the plant: see slack)")
    return follow


def _right_half_plane_zero(A, B, follow):
    """The smallest modulus of a right-half-plane zero of the followed
    states as the outputs of ``(A, B)``, where there are as many as
    controls (the control holds exactly those); None where none is in the
    right half-plane, or more states are followed (the slack design then
    places the zeros of what the control holds: a car's lateral velocity,
    capped at its zero beside its yaw rate, followed twice as badly)."""
    n, m = B.shape
    if len(follow) != m:
        return None
    poles = np.linalg.eigvals(A)
    # a zero on a pole of A cancels in the transfer function (a mode the
    # outputs do not see, as a reactor's instability): it limits nothing
    found = [abs(z) for z in ct.ss(A, B, np.eye(n)[list(follow)], 0).zeros()
             if np.isfinite(z) and z.real > RIGHT_HALF_PLANE * abs(z)
             and np.min(np.abs(poles - z)) > CANCELS * abs(z)]
    return min(found) if found else None


def _following_gains(A, B, C, K, follow):
    """The candidates ``(gains (m, k), poles, rate)`` of an integral of the
    following error on the `follow` states, ``zf' = e_f``, its ``-gains
    zf`` added to the control the solve inverts, fastest decay first, or
    the reason there is none (a str).

    Linearised with the networks converged, the solve holds ``l^T e' =
    -K l^T e`` (``l`` spanning ``null(C^T)``): ``u = -(l^T B)^-1 l^T (K +
    A) e + w`` on ``e' = A e + B u``.  At rest ``e_f = c w``, so the gains
    ``c^+ r`` set ``zf``'s rate to about ``r``.  The ``r`` taken, on a grid
    up to that loop's slowest rate, is the one whose loop with the integral
    decays fastest: the following error, offset included, settles as fast
    as an integral lets it (a slower one leaves a slow tail on every
    transient).  The others follow, by decay, for `augment` to fall back on
    where the whole loop, which this linearisation leaves out, is not
    stable with the first."""
    n, k = A.shape[0], len(follow)
    held = scipy.linalg.null_space(C.T)     # l: what the solve holds
    lB = held.T @ B
    if np.linalg.cond(lB) > 1e8:
        return "[g0 C] is singular at the region's centre"
    loop = A - B @ np.linalg.solve(lB, held.T @ (K * np.eye(n) + A))
    own = np.linalg.eigvals(loop)
    if np.max(own.real) >= 0:
        return (f"the following error's linearisation is not stable "
                f"(poles {np.array2string(own.real, precision=3)})")
    E = np.eye(n)[list(follow)]
    c = -E @ np.linalg.solve(loop, B)
    if np.linalg.matrix_rank(c, tol=1e-9 * max(np.abs(c).max(), 1e-300)) \
            < k:
        return (f"the controls cannot move {state_names(follow)} at rest "
                f"independently")
    found = []
    for rate in float(np.min(np.abs(own.real))) * np.geomspace(0.01, 1, 41):
        gains = np.linalg.pinv(c) * rate
        poles = np.linalg.eigvals(np.block([[loop, -B @ gains],
                                            [E, np.zeros((k, k))]]))
        decay = -float(np.max(poles.real))
        if decay > 0:
            found.append((decay, gains, poles, rate))
    if not found:
        return "no gain makes it stable"
    return [candidate[1:] for candidate in sorted(
        found, key=lambda candidate: -candidate[0])]


def _integral_decay(A, B, C, K, follow):
    """The fastest decay rate a following integral on `follow` gives with
    the slack matrix `C` (`_following_gains`), 0 where none is stable."""
    found = _following_gains(A, B, C, K, follow)
    return 0.0 if isinstance(found, str) else \
        -float(np.max(found[0][1].real))


#: A following integral is kept only where the whole loop's modes are damped
#: at least this much (or as much as the nominal loop's least damped one)
ZETA_MIN = 0.1


def _loop_damping(loop, x0, U, timepts, region, K):
    """The least damping ratio ``-Re / |lambda|`` of the whole loop's
    Jacobian at its initial state (weights zero, its inputs at the start),
    over the modes that move (``|lambda|`` above a thousandth of `K`: the
    weights' directions with no leak stand still); negative: unstable."""
    X = loop.initial_state(x0)
    inputs = _inputs(U, time_points(timepts, 'timepts'),
                     loop.sys.ninputs)[:, 0]
    # each state stepped in its own size, the region's half-range: one step
    # for all, the smallest state's, stepped a servo's pressure in pascals
    # by 3e-8 Pa, and its Jacobian had a spurious mode at +1.3e6 that
    # rejected every gain; a step in the state's own magnitude, an
    # aircraft's altitude at 1000 m by 1 mm, moved its thrust by 2 kN,
    # across its limit, and the clip's corner read as a mode at +8.8
    scale = loop.state_scale(region.x_scale, np.maximum(
        np.abs(X), np.min(region.x_scale)))
    values = np.linalg.eigvals(state_jacobian(loop.sys, X, inputs, {}, scale))
    if loop.dt is not None:
        # a sampled loop's Jacobian is its map over a sample: z = exp(l dt)
        # (read as rates, a stable z near 1 had rejected every gain)
        values = values[values != 0]        # deadbeat: gone in one sample
        values = np.log(values.astype(complex)) / loop.dt
    moving = values[np.abs(values) > 1e-3 * K]
    return float(np.min(-moving.real / np.abs(moving), initial=1.0))


def _nominal_damping(nominal, run, region, params):
    """The least damping ratio of the nominal loop's modes at its start."""
    try:
        x = np.atleast_2d(run.states)[:, 0]
        u = np.atleast_2d(run.inputs)[:, 0] if nominal.ninputs else \
            np.zeros(0)
        n = region.x_scale.size     # the model's states, then the rest
        scale = np.r_[region.x_scale, np.maximum(
            np.abs(x[n:]), float(np.min(region.x_scale)))]
        values = np.linalg.eigvals(state_jacobian(nominal, x, u, params,
                                                  scale))
    except Exception:   # noqa: BLE001 - no Jacobian: no bound from it
        return 1.0
    moving = values[np.abs(values) > 0]
    return float(np.min(-moving.real / np.abs(moving), initial=1.0))


def _stable_integral(build, options, candidates, follow, m, x0, U, timepts,
                     region, K, damping):
    """The loop with the first candidate following integral (fastest
    decay) whose whole loop is damped at its start (`ZETA_MIN`, or the
    nominal loop's own `damping` where that is less), its gains and the
    design's line; after a rejected one, only candidates of at most half
    its rate are tried; without one, the loop without an integral."""
    tried, below = 0, np.inf
    for gains, poles, rate in candidates:
        if rate > below:
            continue
        held = {i: gains[:, k] if m > 1 else float(gains[0, k])
                for k, i in enumerate(follow)}
        options['following_integral'] = held
        loop = build()
        try:
            least = _loop_damping(loop, x0, U, timepts, region, K)
        except Exception:   # noqa: BLE001 - no Jacobian: the linear rule
            least = np.inf
        if least < min(ZETA_MIN, damping):
            tried, below = tried + 1, rate / 2
            continue
        decay = -float(np.max(poles.real))
        faster = "" if not tried else (
            f"; {tried} faster gain(s) left the whole loop a mode damped "
            f"less than {min(ZETA_MIN, damping):.2g} at its start (its "
            f"Jacobian: the approximate system and the learning, which "
            f"this linearisation leaves out, included)")
        return loop, held, (
            f"following integral: zf' = x - xn on {state_names(follow)}, its "
            f"-gain zf added to the control the solve inverts (gain "
            f"{_one_line(gains[:, 0] if len(follow) == 1 else gains)}): "
            f"at rest the loop holds only one combination of the errors "
            f"per control, so without it the plant may rest off the model "
            f"on {state_names(follow)}.  The following error then "
            f"settles at rate {decay:.3g} (poles "
            f"{np.array2string(np.sort(poles.real), precision=3)}), the "
            f"fastest such gain gives (per unit of the model's time)"
            + faster)
    options.pop('following_integral')
    return build(), None, (
        f"following integral: none (every gain tried left the whole loop a "
        f"mode damped less than {min(ZETA_MIN, damping):.2g} at its start)")


@dataclass(frozen=True)
class _Rates:
    """The nominal closed loop's rates at a few times of its run: per time,
    the fastest ``sqrt(|Re lambda| |lambda|)`` of the modes that move the
    followed states (`K`)
    and the fastest ``|lambda|`` of all (the step), with the model's state
    that mode moves most (in the region's units) at the time it is
    fastest."""

    fastest: np.ndarray
    largest: np.ndarray
    largest_state: int = None


#: A Jacobian's difference step, in units of each state's scale
JACOBIAN_STEP = 1e-6


def state_jacobian(sys, x, u, params, scale):
    """``df/dx`` of a system's update at ``(x, u)``: central differences,
    state ``i`` stepped by `JACOBIAN_STEP` times its `scale` (python-
    control's absolute 1e-6 is a million times a state in micrometres)."""
    u = np.asarray(u, dtype=float)
    return central_jacobian(
        lambda z: sys.dynamics(0.0, z, u, params=params), x,
        JACOBIAN_STEP * np.asarray(scale, dtype=float))


def _fastest_growth(model, g0, region, u0, params):
    """The nominal model's fastest instability at the region's centre: the
    largest real part of the eigenvalues of its Jacobian, or of the
    directions no control acts on (``N^T A N``) where that is larger."""
    A = state_jacobian(model, region.x_centre, u0, params, region.x_scale)
    growth = float(np.max(np.linalg.eigvals(A).real))
    B = np.asarray(g0(0.0, region.x_centre, params), dtype=float)
    N = scipy.linalg.null_space(B.T)
    if N.size:
        growth = max(growth, float(np.max(np.linalg.eigvals(
            N.T @ A @ N).real)))
    return growth


def participation(vectors, n, scale):
    """Each mode's participation in each of the first `n` states,
    ``|v_ki w_ik|`` with ``w`` the left eigenvectors (``V^-1``): free of
    the states' units, so a state the run barely moves (a current held at
    zero) does not swamp the others.  Where ``V`` is defective, the
    eigenvectors' share in units of `scale`."""
    try:
        left = np.linalg.inv(vectors)
    except np.linalg.LinAlgError:
        left = None
    if left is None or not np.all(np.isfinite(left)) or \
            np.linalg.cond(vectors) > 1e12:
        return np.abs(vectors[:n]) / np.asarray(scale)[:, None]
    return np.abs(vectors[:n] * left.T[:n])


def _rates(loop, resp, n, follow, scale, params, count=5):
    """`_Rates` of the nominal `loop` at `count` times of its run `resp`,
    where its state and inputs are consistent (at a state of the region
    with zero inputs a model that clips its thrust at zero would have no
    control); None without a linearisation.  A mode moves the followed
    states where its participation in one of them (`participation`) is
    at least `PARTICIPATION` of its largest in any state: a motor's
    electrical pole, a million times faster than its angle, does not set
    the pull on the angle.  Times at which no mode moves them (a marginal
    integrator alone) are passed over."""
    p = params or {}
    try:
        states = np.atleast_2d(resp.states)
        inputs = np.atleast_2d(resp.inputs) if loop.ninputs else \
            np.zeros((0, states.shape[1]))
        steps = OperatingRegion.from_trajectory(
            states, inputs if inputs.size else np.zeros((1, states.shape[1]))
        ).x_scale
        modes = [np.linalg.eig(state_jacobian(
            loop, states[:, k], inputs[:, k], p, steps))
            for k in np.linspace(0, states.shape[1] - 1, count).astype(int)]
    except Exception:   # noqa: BLE001 - no linearisation: no rate rule
        return None
    fastest, largest = [], []
    largest_state, top = None, -1.0
    follow = list(follow)
    for values, vectors in modes:
        ok = np.isfinite(values) & (np.abs(values.real) > 0)
        if not ok.any():
            continue
        share = participation(vectors, n, scale)
        moves = share[follow].max(axis=0) >= \
            PARTICIPATION * np.maximum(share.max(axis=0), 1e-300)
        # a mode's pull: the geometric mean of its decay rate and |lambda|.
        # At the decay rate alone the plant lags a lightly damped loop's
        # swing (a crane: x late 0.018 m, against 0.0038 under its LQR
        # alone); at |lambda| the pull outruns the transient and excites it
        # (its speed over the run 2.3 m/s, against 1.0)
        rate = np.sqrt(np.abs(values.real) * np.abs(values))
        if not (ok & moves).any():
            continue
        fastest.append(rate[ok & moves].max())
        largest.append(np.abs(values[ok]).max())
        k = int(np.argmax(np.where(ok, np.abs(values), -1.0)))
        if largest[-1] > top:
            top, largest_state = largest[-1], int(np.argmax(share[:, k]))
    fastest = np.array(fastest)
    if not fastest.size:
        return None
    return _Rates(fastest, np.array(largest), largest_state)


#: A nominal run whose last tenth peaks beyond this many times its first
#: half's, with its linearisation unstable there, is diverging
GROWTH = 10.0


def _check_settles(loop, resp, params):
    """Warn where the nominal loop grows away (an LQR of another model: the
    run is finite, and the region, the split and the gains would be taken
    from a divergence): its last tenth peaks beyond `GROWTH` times its
    first half, and its linearisation at the end has an unstable pole."""
    states = np.atleast_2d(resp.states)
    k = states.shape[1]
    if k < 10:
        return
    early = np.abs(states[:, :k // 2]).max()
    late = np.abs(states[:, -(k // 10):]).max()
    if not late > GROWTH * early:
        return
    inputs = np.atleast_2d(resp.inputs) if loop.ninputs else np.zeros((0, k))
    try:
        scale = np.fmax(np.abs(states[:, -1]), 1e-6)
        poles = np.linalg.eigvals(state_jacobian(
            loop, states[:, -1], inputs[:, -1], params or {}, scale))
    except Exception:   # noqa: BLE001 - no linearisation: no judgement
        return
    top = poles[np.argmax(poles.real)]
    if top.real > 1e-3 * np.abs(poles).max():
        warnings.warn(
            f"nominal_controller: the nominal loop grows away from x0 "
            f"(|x| {early:.3g} over the first half of timepts, {late:.3g} "
            f"over the last tenth) and its linearisation at the end has a "
            f"pole at {top:.3g}: the controller does not stabilise the "
            f"nominal model, and the region and the gains come from that "
            f"run; it must stabilise the nominal model before it can be "
            f"augmented", UserWarning, stacklevel=3)


def _check_limits(limits, un):
    """Warn where the nominal loop on its own model asks for controls
    beyond constant `limits` (the region and the gains come from that run;
    the plant will be clipped where the model is not); ``(lower, upper)``,
    or None for no constant limits."""
    if limits is None or callable(limits):
        return None
    # checked as the actuator checks them, before any warning of them
    lower, upper = input_bounds(limits, 'input_limits', un.shape[0])
    for j in range(un.shape[0]):
        low, high = float(un[j].min()), float(un[j].max())
        if low < lower[j] or high > upper[j]:
            last = float(un[j, -1])
            # a boost converter's duty asked up to 4.9 against [0, 1]: the
            # hedged loop diverged, and a calmer LQR ran; two tanks' pump
            # asked 1.6 times its top: the loop followed, and a calmer LQR,
            # slower, followed worse than the LQR alone
            far = max(lower[j] - low, high - upper[j]) > upper[j] - lower[j]
            # where the run ends outside the limits, no transient is to
            # blame: the command itself needs more than the actuator has
            held = "" if lower[j] <= last <= upper[j] else (
                f"; at the end of the run it still asks for {last:.4g}: "
                f"the command held there needs more than the limits allow, "
                f"so no controller holds it within them")
            warnings.warn(
                f"input_limits: the nominal loop on its own model asks for "
                f"u[{j}] from {low:.4g} to {high:.4g}, beyond the limits "
                f"[{lower[j]:.4g}, {upper[j]:.4g}]: the plant will be "
                f"clipped where the nominal model is not (the hedged model "
                f"then sets xn){held}" + ("" if held or not far else
                f"; a nominal loop beyond them by more than their span can "
                f"make the hedged loop diverge: a nominal controller that "
                f"keeps u[{j}] within them on the model (a calmer design, "
                f"as an LQR with a larger R) avoids it"), UserWarning,
                stacklevel=3)
    return lower, upper


def augment(plant, nominal_model, nominal_controller, x0, timepts, U=0.0, *,
            region=None, follow=None, K=None, Ka=None, gamma=None,
            slack=None, params=None, **options):
    """The adaptive loop of a plant, each choice made by a stated rule.

    Parameters
    ----------
    plant, nominal_model, nominal_controller : InputOutputSystem
        As for `create_adaptive_loop`.
    x0 : array_like
        The initial state the loop will start from.
    timepts : array_like
        The time points it will run over.
    U : array_like
        The loop's inputs over `timepts` (a desired trajectory, held
        commands), as for ``ct.input_output_response``.
    region : OperatingRegion or (x_bounds, u_bounds), optional
        Where the loop works; default: what the nominal loop covers from
        `x0` over `timepts` with `U` (`nominal_region`).
    follow : array_like of int, optional
        The states that must follow the nominal model; default: the states
        the nominal controller integrates (its integral action), else all.
        A state whose difference the plant physically needs (an actuator
        deflection, a concentration that physics sets) need not; one that
        must follow though the controller does not integrate it (an
        aircraft's sideslip beside an integrated bank angle) is named
        here with the integrated ones.  With
        fewer controls than states and exactly as many followed states as
        controls, it shapes the slack (see Notes).
    K, Ka, gamma : float, optional
        The following gain, the approximate system's gain and the learning
        rate; default by the rules in Notes.
    slack : array_like or callable, optional
        The slack matrix ``C`` (fewer controls than states), instead of the
        rule's; `augment` builds the split itself, at the operating input.
    params : dict, optional
        Parameters for the nominal run and the linearisation.
    **options
        Passed to `create_adaptive_loop` (``sigma``, ``on_failure``,
        ``input_limits``, ...).

    Returns
    -------
    AdaptiveLoop
        With ``.design``, the `Design` (print it for the report).

    Notes
    -----
    The rules:

    - Region: the box of the nominal run's ``xn`` and ``un``, each signal
      scaled by its half-range (at least a hundredth of its size).
    - Split: at the operating input, the centre of the region's controls
      (`split_model` with ``u0``): where the plant works (the middle of the
      nominal run's span, transients included), and where a model that
      clips at ``U = 0`` is differentiable.
    - Networks: channel ``i`` gets one unless it is a kinematic row
      ``x_i' = c x_j`` over the region, not reached by ``g0`` (above
      `REACH` = 1e-6 of the largest row, in the region's units).  Its
      factors are ``[1, sin, cos]`` (``[1, sin]`` beyond `TRIG_STATES` = 4
      states) of every state normalised by the region; control factors
      only when the model is not affine in the control in that channel
      (its remainder beyond `AFFINE` = 1e-3 of ``g0 U``).
    - ``K``: the nominal closed loop's fastest pole rate (the largest
      ``sqrt(|Re lambda| |lambda|)``: a real pole's rate; for a lightly
      damped pair, between the rate it decays at, which lets the plant lag
      its swing, and its ``|lambda|``, which pulls harder than its
      transient needs and excites it; the step reads ``|lambda|``) among
      the modes that move the followed states (their
      eigenvector's share there, in the region's units, at least
      `PARTICIPATION` = 1e-3 of its largest), the median of it at five
      times of the loop's run (1 when it has no
      linearisation): the plant is pulled onto the model as fast as the
      model's followed states move (a slower pull lets the plant lag it),
      whatever the unit of time; a mode they do not show (a motor's
      electrical pole under its angle) does not set it.  With as many
      followed states as controls, at most half their smallest
      right-half-plane zero (`RIGHT_HALF_PLANE`) at the region's centre,
      one that does not cancel a pole: such a state first goes the wrong
      way, and a faster pull fights it (a boost converter's voltage).  In a sampled loop
      at most ``1 / dt``, or ``1 / (4 dt)`` with a delay: beyond, the
      sampled following error rings (`sampled.following_rate_bound`).
    - The step: a tenth of ``1 / Ka``, and at most one time constant of the
      nominal loop's fastest mode (its ``|lambda|``), which the plant has
      too, and of the fastest slack pole; ``nac.simulate(loop.sys, ...)``
      takes it unless given another.  The nominal run itself goes to LSODA where that mode is
      beyond ten thousand time constants over the span (RK45
      would stall).
    - ``Ka = 4 K`` (in a sampled loop at most ``1 / dt``: from ``Ka dt =
      2`` the sampled training error alternates and grows) and ``gamma =
      Ka^2 / (4 |Phi|^2)``: with the weights
      carrying the states' units, the training error and the weight error
      obey ``e'' + Ka e' + gamma |Phi|^2 e = 0`` (``|Phi|^2`` at the
      region's centre), so this is critically damped, at twice the rate of
      ``K``: the networks learn faster than the loop moves, without
      ringing.
    - Follow: the states the nominal controller integrates (a state
      ``z' = x_i - r_i`` of its linearisation, as
      ``create_statefbk_iosystem(..., integral_action=C)`` builds), so that
      the plant keeps the baseline's zero offset on held commands; all
      states when it integrates none, but those along the directions the
      slack leaves to the plant (C spanning ``null(g0^T)``, below): they go
      where the plant's physics puts them.
    - ``sigma = 0`` where the nominal controller integrates: the default
      sigma-modification leaks the weights towards zero and so leaves an
      offset of about ``sigma |W|`` on held commands (1.3e-8 g/L on a
      bioreactor's biomass, 3e-15 without).
    - A following integral (``following_integral``) where the integrated
      states do not shape the slack (no control reaches them directly): at
      rest the loop holds only ``l^T (X - Xn) = 0``, ``l`` orthogonal to
      ``C``, so a mismatch no network learns (a softer joint) leaves the
      plant off the model there.  ``zf' = x_i - xn_i``, its ``-gain zf``
      added to the control the solve inverts, holds it on the model.  Its
      gain is the one with which the following error's linearisation (the
      networks converged) settles fastest, so that no slow tail is left on
      a transient; the model and its command are untouched.
      ``loop.design.following_integral`` holds the gains.
    - Slack (fewer controls than states), kept out of the approximate
      system (``virtual_slack``): with as many followed states as controls,
      ``g0`` invertible on their rows and the others' zero dynamics
      (``A_rr - B_r B_f^-1 A_fr`` at the centre) stable, ``C`` is the unit
      directions of the states not followed: the followed states follow
      exactly (networks on their rows only) and the others go where the
      plant's physics puts them.  Otherwise, where the directions no control acts on
      settle by themselves (the model's poles along ``null(g0^T)`` at the
      centre faster than `SLOW_OWN` ``K``, 0.1 ``K``), ``C`` spans ``null(g0^T)``: no
      coupling, the channels the control reaches follow and the others go
      where the plant's physics puts them.  Otherwise (a chain of
      integrators, an unstable mode) `design_slack` at the centre, its
      poles ``-r (1, 1.25, ...)`` with ``r`` the larger of ``K`` and the
      model's fastest instability.  There, with one control and every
      state followed, the steady errors off the control's chain (the rows
      ``g0`` reaches and their integrators) at which the model's
      linearisation can rest, a mismatch sitting in a network's row, go
      into ``C`` (``design_slack(..., free=...)``) and out of `follow`: at
      a steady state the chain follows exactly and the states behind it go
      where the plant's physics puts them (a joint softer than its model
      twists more; splitting that between the link and the motor left
      both worse than the LQR alone).  The placed poles are scaled by 1,
      2, 4, 8 or 16, the scale whose poles are stable and least spread;
      where none is, `design_slack` as above.

    Examples
    --------
    The Van der Pol plant, augmenting an LQR designed on its model:

    >>> import numpy as np
    >>> import control as ct
    >>> import neuroadapt_ctrl as nac
    >>> from neuroadapt_ctrl.systems import van_der_pol as vdp
    >>> nominal = vdp.create_nominal_model()
    >>> lqr = vdp.create_nominal_controller(nominal)
    >>> T = np.linspace(0, 15, 1501)
    >>> loop = nac.augment(vdp.create_plant(), nominal, lqr, [1.0, 1.0], T)
    >>> print(loop.design)                          # doctest: +ELLIPSIS
    region: ...
    >>> resp = nac.simulate(loop.sys, T, 0, loop.initial_state([1.0, 1.0]))
    >>> case = loop.nominal_case([1.0, 1.0])        # the LQR alone
    >>> alone = nac.simulate(case.sys, T, 0, case.X0, step=loop.design.step)
    >>> xn = nac.signals(resp, 'xn')                # the nominal loop's run
    >>> err = abs(nac.signals(resp, 'x') - xn)[:, -500:]
    >>> base = abs(nac.signals(alone, 'x') - xn)[:, -500:]
    >>> bool(err.max() < 0.05 * base.max())        # 2.7e-3 against 0.63
    True
    """
    for sys, name in ((plant, 'plant'), (nominal_model, 'nominal_model'),
                      (nominal_controller, 'nominal_controller')):
        instance_of(sys, ct.InputOutputSystem, name)
    for sys, name in ((plant, 'plant'), (nominal_model, 'nominal_model')):
        continuous_system(sys, name)
    if 'split' in options:
        raise ct.ControlArgument(
            "split: augment splits the model itself, at the operating input "
            "(the region's centre); give slack=C for a slack matrix of your "
            "own, or build the loop with create_adaptive_loop(..., "
            "split=...)")
    n, m = nominal_model.nstates, nominal_model.ninputs
    if (plant.nstates, plant.ninputs) != (n, m):
        raise ct.ControlDimension(
            f"plant: expected {n} states and {m} inputs (the nominal "
            f"model's), got {plant.nstates} and {plant.ninputs}")
    known = inspect.signature(create_adaptive_loop).parameters
    for key in options:
        if key not in known or key in ('plant', 'nominal_model',
                                       'nominal_controller', 'networks'):
            raise TypeError(
                f"augment() got an unexpected keyword {key!r}: it takes its "
                f"own and create_adaptive_loop's options (K, Ka, gamma, "
                f"input_limits, dt, ...; see help(nac.augment))")
    x0 = as_finite_array(x0, 'x0', (n,))
    lines = []
    if isinstance(params, dict) and params:
        # the nominal loop passes each key to all its blocks, as python-
        # control does: a key none of them reads (a typo, a '<block>.<name>'
        # key of the adaptive loop's) would change nothing, silently
        known = set(nominal_model.params) | set(nominal_controller.params)
        for key in params:
            if key not in known:
                raise ct.ControlArgument(
                    f"params: {key!r} is no parameter of the nominal model or "
                    f"the nominal controller (theirs: {sorted(known)}); "
                    f"augment's params are the nominal loop's, by name")
        lines.append(
            f"params: the nominal run and the design at {params}; the loop's "
            f"blocks keep their own values unless nac.simulate is given them "
            f"('<block name>.<parameter>', as '{nominal_model.name}."
            f"{next(iter(params))}')")
    nominal, run = nominal_run(nominal_model, nominal_controller, x0,
                               timepts, U, params)
    _check_settles(nominal, run, params)
    limits = options.get('input_limits')
    asked = np.atleast_2d(run.outputs)[n:]
    bounds = _check_limits(limits, asked)
    if region is None:
        # the controls the plant can receive: a pump asked twice its top
        # had put the split's operating input above it
        received = asked if bounds is None else np.clip(
            asked, bounds[0][:, None], bounds[1][:, None])
        region = OperatingRegion.from_trajectory(
            np.atleast_2d(run.outputs)[:n], received)
        lines.append("region: the nominal loop's run from x0 (centre, "
                     "half-range per signal" + (
                         ", the controls clipped to input_limits"
                         if np.any(received != asked) else "") + ")")
    else:
        region = _given_region(region, n, m)
        lines.append("region: as given")
        outside = _outside_region(region, np.atleast_2d(run.outputs), n)
        if outside:
            lines.append(f"  note: {outside}")
            warnings.warn(outside, UserWarning, stacklevel=2)
    lines += [f"  x[{i}]: {c:.4g} +- {s:.3g}" for i, (c, s) in
              enumerate(zip(region.x_centre, region.x_scale))]
    lines += [f"  u[{j}]: {c:.4g} +- {s:.3g}" for j, (c, s) in
              enumerate(zip(region.u_centre, region.u_scale))]
    lines += [f"  note: {note}" for note in region.notes]

    # the known model's affine expansion at the operating input
    u0 = region.u_centre
    p = dict(params or {})
    f, g0 = known_model(nominal_model, None, 1e-6, u0)
    g0.check_one_sided(0.0, region.x_centre, p)
    lines.append(f"split: f0 + g0 U at the operating input U0 = "
                 f"{np.array2string(u0, precision=4)} (the region's centre)")

    every = follow is None      # the default, unless the controller integrates
    if follow is None:
        follow = _integrated_states(nominal_model, nominal_controller,
                                    region, p)
        lines.append(
            f"follow: {state_names(follow)}, the states the nominal controller "
            f"integrates (its integral action holds them at their commands; "
            f"the others serve them)" if follow else
            f"follow: {state_names(range(n))}, every state (the nominal controller "
            f"integrates none)")
        integrated = bool(follow)
        every = not integrated
        if follow and 'sigma' not in options:
            # sigma-modification leaks the weights towards zero, which
            # leaves an offset of about sigma |W| on a held command
            options['sigma'] = 0.0
            lines.append("sigma = 0: no leak of the weights, so the integral "
                         "action's zero offset on held commands holds on the "
                         "plant")
        follow = follow or tuple(range(n))
    else:
        integrated = False
        follow = state_indices(follow, n, 'follow')
        lines.append(f"follow: {state_names(follow)}, as given")
    given_follow = not integrated and len(follow) < n

    # which channels the control reaches, and where it is affine in it
    points = region.samples()
    reach, remainder, linear = np.zeros(n), np.zeros(n), np.zeros(n)
    rates = np.array([f(0.0, x, u, p) for x, u in zip(points[:, :n],
                                                        points[:, n:])])
    for x, u in zip(points[:, :n], points[:, n:]):
        B = np.asarray(g0(0.0, x, p), dtype=float)
        # each row's pull in the region's units: per unit of u's range,
        # in units of x's range per unit time
        reach = np.maximum(reach, np.abs(
            B * region.u_scale / region.x_scale[:, None]).max(axis=1))
        rest = f(0.0, x, u, p) - f(0.0, x, u0, p) - B @ (u - u0)
        remainder = np.maximum(remainder, np.abs(rest) / region.x_scale)
        linear = np.maximum(linear, np.abs(B @ (u - u0)) / region.x_scale)
    reached = reach > REACH * reach.max()
    kinematic = [None if reached[i] else _integrator_of(rates[:, i],
                                                        points[:, :n])
                 for i in range(n)]
    on = tuple(i for i in range(n) if kinematic[i] is None)
    # as many followed states as controls: the slack takes the other rows,
    # so the control serves the followed ones alone
    shaped = None
    if n > m and slack is None and len(follow) == m:
        A = state_jacobian(nominal_model, region.x_centre, u0, p,
                           region.x_scale)
        shaped = _follow_slack(A, np.asarray(g0(0.0, region.x_centre, p),
                                             dtype=float), follow)
        if shaped is None:
            lines.append(f"slack: not the unit directions of the states "
                         f"not followed: the controls cannot move the "
                         f"followed {state_names(follow)} independently (g0 is "
                         f"singular on their rows)")
        elif np.max(shaped[1].real) >= 0:
            lines.append(f"slack: not the unit directions of the states "
                         f"not followed: with {state_names(follow)} held on the "
                         f"model the other states would not settle "
                         f"(zero-dynamics poles "
                         f"{np.array2string(shaped[1].real, precision=3)})")
            shaped = None
    unfollowed = ()
    if shaped is not None:
        unfollowed = tuple(i for i in on if i not in follow)
        on = tuple(i for i in on if i in follow)
    affine = tuple(bool(remainder[i] <= AFFINE * max(linear[i], 1e-300))
                   for i in on)
    for i in range(n):
        if i in on and reached[i]:
            kind = "affine in U" if affine[on.index(i)] else \
                "not affine in U: control factors too"
            lines.append(f"x[{i}]: a network (the control reaches it; "
                         f"{kind})")
        elif i in on:
            lines.append(f"x[{i}]: a network (no control reaches it "
                         f"directly: what it learns acts through the slack "
                         f"coupling)")
        elif i in unfollowed:
            lines.append(f"x[{i}]: no network (not followed: the slack "
                         f"takes its row, so what it would learn reaches no "
                         f"control)")
        else:
            lines.append(f"x[{i}]: no network (x[{i}]' = "
                         f"{kinematic[i][1]:.4g} x[{kinematic[i][0]}], a "
                         f"kinematic row: nothing to learn)")
    if not any(reached):
        if remainder.max() > 0 and options.get('input_limits') is None:
            # a model that clips its input where the nominal loop asks for
            # more: flat at U0, so g0 is zero there, though not elsewhere
            raise ct.ControlArgument(
                f"nominal_model: g0 is zero over the region at the operating "
                f"input U0 = {np.array2string(u0, precision=4)} (the centre "
                f"of the controls the nominal loop asks for), yet the model "
                f"responds to the controls elsewhere in the region: it "
                f"clips or saturates them before U0 (the nominal loop asks "
                f"beyond that); input_limits= with those bounds clips the "
                f"region's controls to them")
        raise ct.ControlArgument(
            "nominal_model: g0 is zero over the region; no control reaches "
            "any state")

    family = TrigFactor if n <= TRIG_STATES else SineFactor
    state_factors = {j: family().scaled(region.x_centre[j], region.x_scale[j])
                     for j in range(n)}
    bases = [None] * n
    for i, is_affine in zip(on, affine):
        controls = None if is_affine else {
            j: family().scaled(region.u_centre[j], region.u_scale[j])
            for j in range(m)}
        bases[i] = KroneckerBasis(x=state_factors, u=controls)
    networks = ChannelNetworks(bases)

    # gains from the nominal loop's rates (no unit of time assumed)
    rates = _rates(nominal, run, n, follow, region.x_scale, params)
    gains_given = K is not None or Ka is not None
    if K is None:
        K = float(np.median(rates.fastest)) if rates is not None else 1.0
        among = "" if len(follow) == n else \
            "among the modes that move the followed states "
        lines.append(f"K = {K:.3g}: the nominal loop's fastest pole rate "
                     f"sqrt(|Re lambda| |lambda|) {among}(median along its "
                     f"run)" if rates is not None
                     else "K = 1: the nominal loop has no linearisation")
        dt, delayed = options.get('dt'), options.get('delay') == 1
        if dt is not None and K > following_rate_bound(check_period(dt),
                                                       delayed):
            # a held control answers a rate faster than the sample by
            # overshooting it: a DC motor's electrical pole (923 1/s) at
            # 500 Hz with a delay diverged
            bound = following_rate_bound(dt, delayed)
            lines[-1] = (
                f"K = {bound:.3g}: held to the sample (the nominal loop's "
                f"fastest pole rate would be K dt = {K * dt:.3g}); beyond K "
                f"dt = " + ("1/4, with the delay," if delayed else "1")
                + " the sampled following error rings")
            K = bound
        if rates is not None:
            zero = _right_half_plane_zero(
                state_jacobian(nominal_model, region.x_centre, u0, p,
                               region.x_scale),
                np.asarray(g0(0.0, region.x_centre, p), dtype=float), follow)
            if zero is not None and K > zero / 2:
                # a followed state that first goes the wrong way: pulled
                # faster than half that zero, the loop fights it (a boost
                # converter's voltage, zero at 1.2e4 1/s: at K = 1.44e4
                # its duty ran away under the limits; at 6e3 it follows)
                lines[-1] = (
                    f"K = {zero / 2:.3g}: half the followed states' right-"
                    f"half-plane zero at {zero:.3g} (the model's "
                    f"linearisation at the region's centre), which a "
                    f"faster pull fights (the nominal loop's fastest pole "
                    f"rate would be {K:.3g})")
                K = zero / 2
    else:
        lines.append(f"K = {positive_float(K, 'K'):.3g}: as given")
    K = positive_float(K, 'K')
    dt = options.get('dt')
    if Ka is None and dt is not None and 4 * K * check_period(dt) > 1:
        # a sample longer than the training error's time constant: its
        # sampled mode 1 - Ka dt alternates from Ka dt = 1 and grows from 2
        # (sampled.check_correction); at 1 it is deadbeat
        Ka = 1 / dt
        lines.append(f"Ka = {Ka:.3g} = 1 / dt: the training error's rate, "
                     f"held to the sample (4 K would be Ka dt = "
                     f"{4 * K * dt:.3g}; from 2 the sampled training error "
                     f"alternates and grows)")
    elif Ka is None:
        Ka = 4 * K
        lines.append(f"Ka = {Ka:.3g} = 4 K: the training error's rate")
    else:
        lines.append(f"Ka = {positive_float(Ka, 'Ka'):.3g}: as given")
    Ka = positive_float(Ka, 'Ka')
    if gamma is not None:
        given = per_channel(gamma, 'gamma', n, positive=True) if np.ndim(
            gamma) else per_channel(gamma, 'gamma', 1, positive=True)[0]
        lines.append(f"gamma = {float(given):.3g}: as given" if given.ndim == 0
                     else f"gamma = {np.array2string(given, precision=3)}: "
                     f"as given")
    if gamma is None:
        phi = networks.bases[on[0]](region.x_centre,
                                    u=region.u_centre if m else None)
        size = max(float(phi @ phi), 1.0)
        gamma = Ka ** 2 / 4 / size
        lines.append(f"gamma = {gamma:.3g} = Ka^2 / (4 |Phi|^2): the weights' "
                     f"error dynamics e'' + Ka e' + gamma |Phi|^2 e = 0 "
                     f"critically damped (|Phi|^2 = {size:.3g} at the centre)")
    slack_poles, C = None, None
    if n > m and slack is not None:
        C = slack
        lines.append("slack: as given")
    elif shaped is not None:
        C, slack_poles = shaped
        rest = [i for i in range(n) if i not in follow]
        lines.append(f"slack: C the unit directions of {state_names(rest)}: the "
                     f"followed {state_names(follow)} follow exactly, the "
                     f"others go where the plant's physics puts them (their "
                     f"zero-dynamics poles "
                     f"{np.array2string(slack_poles.real, precision=3)})")
    elif n > m:
        A = state_jacobian(nominal_model, region.x_centre, u0, p,
                           region.x_scale)
        B = np.asarray(g0(0.0, region.x_centre, p), dtype=float)
        N = scipy.linalg.null_space(B.T)
        own = np.linalg.eigvals(N.T @ A @ N)
        rate = max(K, float(np.max(np.linalg.eigvals(A).real)))
        poles = -rate * (1 + 0.25 * np.arange(n - m))
        placed = None
        if np.max(own.real) < -SLOW_OWN * K and len(follow) < n and (
                integrated or given_follow) and not (
                {'plant_integral', 'following_integral'} & set(options)):
            # a following integral will hold the followed states, and it
            # settles no faster than the directions left to the plant (a
            # boost converter's voltage, held through its current: 157 1/s
            # with C along null(g0^T) at K = 2030, its error 5.99 V over
            # the run against 3.08 under the LQR alone; 645 1/s with the
            # slack poles at -K, 1.77 V): the slack that lets it settle
            # faster
            placed = design_slack(nominal_model, x0=region.x_centre, u0=u0,
                                  poles=poles, params=p,
                                  state_scale=region.x_scale)
            decays = [_integral_decay(A, B, slack_C, K, follow)
                      for slack_C in (N, placed.C)]
            if decays[1] <= decays[0]:
                placed = None
        if np.max(own.real) < -SLOW_OWN * K and placed is None:
            # the directions no control acts on settle by themselves: no
            # coupling, so the channels the control reaches follow exactly
            # and the others go where the plant's physics puts them
            C, slack_poles = N, own
            lines.append(f"slack: C spans null(g0^T): the {n - m} "
                         f"direction(s) no control acts on are stable by "
                         f"themselves (poles "
                         f"{np.array2string(own.real, precision=3)}), so "
                         f"they are left to the plant and the reached "
                         f"channels follow uncoupled")
            left = [i for i in range(n) if np.abs(N[i]).max() > 1e-9]
            if every and len(left) < n:
                # states along those directions go where the plant's
                # physics puts them: asking them to follow would report a
                # design that works as failing (a reactor's concentration)
                follow = _left_to_plant(lines, follow, left,
                                        "which no control acts on")
        elif placed is not None:
            slack_poles, C = placed.slack_poles[0], placed.C
            lines.append(
                f"slack: {n - m} slack pole(s) placed at "
                f"{np.array2string(slack_poles.real, precision=3)}: the "
                f"following integral on {state_names(follow)} settles at "
                f"rate {decays[1]:.3g} with them, {decays[0]:.3g} with C "
                f"along null(g0^T), where the directions no control acts on "
                f"are left to the plant (poles "
                f"{np.array2string(own.real, precision=3)})")
        else:
            behind = _behind_the_chain(A, B, reached, kinematic, on) \
                if m == 1 and len(follow) == n else None
            kept, settles = (None, False) if behind is None else \
                _slack_keeping(nominal_model, region.x_centre, u0, p, poles,
                               behind[1], SLOW_OWN * K, region.x_scale)
            if kept is not None:
                C, slack_poles = kept
                chain, behind = behind
                off = [i for i in range(n) if np.abs(behind[i]).max() > 1e-9]
                follow = _left_to_plant(lines, follow, off,
                                        "behind the control's chain")
                lines.append(
                    f"slack: at a steady state the control's chain "
                    f"{state_names(chain)} follows exactly and {state_names(off)} "
                    f"goes where the plant's physics puts it (a steady "
                    f"mismatch the plant cannot follow is left there: C "
                    f"contains that direction); slack poles "
                    f"{np.array2string(slack_poles.real, precision=3)}")
            else:
                design = design_slack(nominal_model, x0=region.x_centre,
                                      u0=u0, poles=poles, params=p,
                                      state_scale=region.x_scale)
                slack_poles, C = design.slack_poles[0], design.C
                lines.append(
                    f"slack: {n - m} slack pole(s) placed at "
                    f"{np.array2string(slack_poles.real, precision=3)} "
                    f"(the directions no control acts on do not settle "
                    f"faster than {SLOW_OWN:g} K = {SLOW_OWN * K:.3g} by "
                    f"themselves: poles "
                    f"{np.array2string(own.real, precision=3)})")
                off = [] if not settles else [
                    i for i in range(n) if np.abs(behind[1][i]).max() > 1e-9]
                if off and len(off) <= m:
                    # a steady mismatch can rest behind the chain, where
                    # the states settle with the chain held, but slower
                    # than the loop moves (a converter's voltage: under a
                    # load the model lacks, far off the model): hold them
                    # with the following integral, the chain going where
                    # the physics puts it.  Where they would not settle at
                    # all (a ball on a beam), the coupled design follows
                    follow, integrated = tuple(off), True
                    at = next(k for k, line in enumerate(lines)
                              if line.startswith("follow: "))
                    lines[at] = (
                        f"follow: {state_names(follow)}, behind the control's "
                        f"chain {state_names(behind[0])}: held there by a "
                        f"following integral (the nominal controller "
                        f"integrates none; with the chain held on the model, "
                        f"{state_names(follow)} would settle slower than "
                        f"{SLOW_OWN:g} K); the chain goes where the plant's "
                        f"physics puts it")
    # a tenth of the fastest time constant the design sets (1 / Ka), in the
    # model's unit of time: the loop's nonlinear rates run beyond Ka (Van der
    # Pol's diverges at a step of 1 / Ka); and no longer than the time
    # constant of the nominal loop's fastest mode, which the plant has too
    # (a motor's electrical pole: RK4 is stable to step x rate = 2.8)
    step = 0.1 / Ka
    fastest_mode = None if rates is None else float(rates.largest.max())
    if slack_poles is not None:     # the following error's own rates
        fastest_mode = max(fastest_mode or 0.0,
                           float(np.max(np.abs(slack_poles))))
    if options.get('dt') is not None:
        lines.append(
            f"sampled at dt = {options['dt']:.3g}"
            + (" with a sample of computation delay" if options.get('delay')
               else "") + ": the design is the continuous one (K at most "
            + ("1 / (4 dt)" if options.get('delay') == 1 else "1 / dt")
            + f", Ka at most 1 / dt), its weight "
            f"step {options.get('weight_step', 'damped')!r} (its learning-rate "
            f"bound: nac.learning_rate_bounds; a gamma beyond it warns); "
            f"simulate it on multiples of dt (nac.simulate, compiled, or "
            f"ct.input_output_response)")
        growth = _fastest_growth(nominal_model, g0, region, u0, p)
        delayed = options.get('delay') == 1
        bound = following_rate_bound(options['dt'], delayed)
        if growth > bound:
            # the slack directions must outrun the instability: the paper's
            # pendulum (11.9 1/s) sampled at 0.05 s with a delay diverged,
            # a jacketed reactor (3.96 1/min) at 0.1 min too
            text = (f"sampled: the nominal model grows at {growth:.3g} per "
                    f"unit of time at the region's centre (its fastest "
                    f"instability), beyond {bound:.3g}, the fastest rate a "
                    f"loop sampled at dt = {options['dt']:.3g}"
                    + (" with a sample of delay" if delayed else "")
                    + " follows without ringing (" + (
                        "1 / (4 dt)" if delayed else "1 / dt")
                    + "): the sampled loop rings or diverges where the plant "
                    "leaves the model; the sample is too slow for this model")
            lines.append(text)
            warnings.warn(text, UserWarning, stacklevel=2)
    if fastest_mode and 1.0 / fastest_mode < step:
        step = 1.0 / fastest_mode
        lines.append(f"step: RK4 steps of at most {step:.3g} (one time "
                     f"constant of the nominal loop's fastest mode, "
                     f"|lambda| = {fastest_mode:.3g}; nac.simulate(loop.sys, "
                     f"...) takes it unless given another)")
        span = float(np.ptp(np.asarray(timepts, dtype=float)))
        if rates is not None and fastest_mode == float(rates.largest.max()) \
                and span / step > STIFF_STEPS:
            # a mode far faster than the span: RK4 would run for hours
            state = rates.largest_state
            warnings.warn(
                f"step: the nominal loop's fastest mode (|lambda| = "
                f"{fastest_mode:.3g}, mostly x[{state}]) sets RK4's step to "
                f"{step:.3g}: {span / step:.3g} steps over the span of "
                f"{span:.3g}.  A mode {span * fastest_mode:.2g} times faster "
                f"than the span is usually one to neglect: in the model and "
                f"the plant, set x[{state}] to its steady state (as a "
                f"motor's current, i = (V - K w) / R, its inductance "
                f"neglected), which lets the step grow to the loop's next "
                f"fastest mode", UserWarning, stacklevel=2)
    else:
        lines.append(f"step: RK4 steps of at most {step:.3g} "
                     f"(nac.simulate(loop.sys, ...) takes it unless given "
                     f"another)")
        span = float(np.ptp(np.asarray(timepts, dtype=float)))
        if gains_given and span / step > STIFF_STEPS and \
                options.get('dt') is None:
            # K = 1e6 on a spring of 1 1/s: 4e7 steps, a run of hours in
            # Python with no word why
            fastest = "" if rates is None else (
                f", against the nominal loop's fastest pole rate "
                f"{float(np.median(rates.fastest)):.3g}")
            warnings.warn(
                f"step: the gains given (K = {K:.3g}, Ka = {Ka:.3g}{fastest}) "
                f"set RK4's step to {step:.3g}, a tenth of 1 / Ka: "
                f"{span / step:.3g} steps over the span of {span:.3g}, which "
                f"can take hours", UserWarning, stacklevel=2)
    if options.get('dt') is not None:   # a sampled loop: its own steps
        lines = [line for line in lines if not line.startswith("step: ")]
    split = split_model(nominal_model, slack=C, u0=u0)
    if n > m and slack is not None:     # a C of one's own, as the loop's
        check_slack_poles(split, region.x_centre, u0, p, stacklevel=3)
    held = None
    candidates = None
    if (integrated or given_follow) and len(follow) < n and n > m and \
            shaped is None and not (
                {'plant_integral', 'following_integral'} & set(options)):
        # the control reaches the integrated states only through the
        # plant's dynamics: the nominal controller's integrator holds the
        # model there, and the plant can rest off it (a flexible joint's
        # link: 0.028 rad), since at rest the loop holds only l^T e = 0
        # with l orthogonal to C
        held = _following_gains(
            state_jacobian(nominal_model, region.x_centre, u0, p,
                           region.x_scale),
            np.asarray(g0(0.0, region.x_centre, p), dtype=float),
            np.asarray(split.G(0.0, region.x_centre, p),
                       dtype=float)[:, m:], K, follow)
        if isinstance(held, str):
            lines.append(f"following integral: none ({held})")
            held = None
        else:
            candidates, held = held, None
            if 'sigma' not in options:      # an integrating controller set it
                options['sigma'] = 0.0
                lines.append("sigma = 0: no leak of the weights, so the "
                             "followed states' zero offset holds")
    if candidates:
        lines.append(None)      # the following integral's line, below
    elif isinstance(options.get('following_integral'), dict):
        held = options['following_integral']
        lines.append(f"following integral: as given, on "
                     f"{state_names(sorted(held))}")
    elif 'following_integral' in options:
        lines.append("following integral: none (as given)")
    if options.get('on_failure', 'fallback') in ('fallback', 'warn') and \
            'safe_gain' not in options:
        options['safe_gain'] = nominal_law_gain(nominal_model,
                                                nominal_controller,
                                                region.x_centre)
        lines.append("safe control (a failed solve): the nominal "
                     "controller's law at the plant's state, Un + D (X - Xn), "
                     "D its derivative at the region's centre")
    if m > n:
        options.setdefault('allocation', 'min-norm')
    if n > m:
        options.setdefault('virtual_slack', True)
    def build():
        return create_adaptive_loop(plant, nominal_model, nominal_controller,
                                    networks, split=split, K=K, Ka=Ka,
                                    gamma=gamma, **options)
    if not candidates:
        loop = build()
    else:
        loop, held, line = _stable_integral(
            build, options, candidates, follow, m, x0, U, timepts, region, K,
            _nominal_damping(nominal, run, region, p))
        lines[lines.index(None)] = line
    loop.sys.design_step = step         # nac.simulate's default step
    loop.sys.design_K = K               # what the slack and integral assume
    return replace(loop, design=Design(region, on, affine, follow, K, Ka,
                                       gamma, slack_poles, tuple(lines),
                                       step, held))
