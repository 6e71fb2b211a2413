"""Following diagnostics: does the plant follow the nominal model, and why not.

The networks train on ``e_a = X - Xa``; the plant follows on ``X - Xn``.
With a slack matrix the two can part: the approximate system follows the
plant (``e_a`` small) while the plant does not follow the nominal model,
because the uncertainty the controls cannot reach (outside ``range(g0)``)
is steered out only through the coupling of the states (see `design_slack`).
These helpers read that from a simulation.
"""

import re
import warnings
from dataclasses import dataclass, field

import numpy as np
import control as ct

from ._validation import (_short, flag, positive_float, state_indices,
                          state_names)
from .analysis import _loop, _params, _signals_of, signals
from .integrators import central_jacobian
from .region import STRAY
from .slack import _poles, score_slack

__all__ = ['following_error', 'slack_effort', 'uncertainty_split',
           'following_report', 'FollowingReport', 'FollowingWarning']

#: Slack controls beyond this reach past where sine factors are monotonic
SLACK_RANGE = np.pi / 2


class FollowingWarning(UserWarning):
    """A channel of the plant does not follow the nominal model.

    Examples
    --------
    ``warnings.simplefilter('error', nac.FollowingWarning)`` makes a run
    that does not follow fail, in a test or a sweep.

    >>> import neuroadapt_ctrl as nac
    >>> issubclass(nac.FollowingWarning, UserWarning)
    True
    """


def _of_loop(resp, split, base):
    """The response's signals ``base[i]``, checked against the loop: as
    many as the loop has (a response of another loop is named, not a
    matrix product's mismatch) and finite (a diverged run kept with
    ``ignore_errors`` cannot be analysed)."""
    rows = _signals_of(resp, base, 'a report of the loop')
    size = {'u': split.ninputs, 'us': split.nslack}.get(base, split.nstates)
    if rows.shape[0] != size:
        raise ct.ControlDimension(
            f"resp: {rows.shape[0]} signals {base}[i] where the loop has "
            f"{size}; expected a simulation of this loop")
    bad = ~np.isfinite(rows).all(axis=0)
    if bad.any():
        raise ct.ControlArgument(
            f"resp: {base} is not finite from t = "
            f"{resp.time[np.argmax(bad)]:.6g} (a run that diverged, kept "
            f"with ignore_errors?); expected a finite run")
    return rows

def following_error(resp):
    """The following error ``X - Xn`` per channel over time.

    Parameters
    ----------
    resp : TimeResponseData
        A simulation of an adaptive loop (outputs ``x[i]`` and ``xn[i]``).

    Returns
    -------
    ndarray, shape (nstates, ntimes)

    Examples
    --------
    >>> import numpy as np
    >>> import neuroadapt_ctrl as nac
    >>> from neuroadapt_ctrl.systems import van_der_pol
    >>> ex = van_der_pol.paper_example(tfinal=1.0, npoints=11)
    >>> e = nac.following_error(ex.adaptive.simulate(ex.timepts))
    >>> e.shape, bool(np.all(e[:, 0] == 0))      # Xn(0) = X(0)
    ((2, 11), True)
    """
    return _signals_of(resp, 'x', 'following_error') - _signals_of(
        resp, 'xn', 'following_error')


def slack_effort(resp, loop, params=None):
    """The slack term ``C(X) Us`` per channel over time.

    The solver injects it into the approximate system, and the networks
    must cancel it; compare it with the network outputs ``dhat[i]``.

    Parameters
    ----------
    resp : TimeResponseData
        A simulation of ``loop.sys``.
    loop : AdaptiveLoop
        The loop that was simulated.
    params : dict, optional
        The parameters of the simulation; default ``resp.params``.

    Returns
    -------
    ndarray, shape (nstates, ntimes)
        Zero for a square plant.

    Examples
    --------
    >>> import neuroadapt_ctrl as nac
    >>> from neuroadapt_ctrl.systems import van_der_pol
    >>> ex = van_der_pol.paper_example(tfinal=1.0, npoints=11)
    >>> resp = ex.adaptive.simulate(ex.timepts)
    >>> effort = nac.slack_effort(resp, ex.loop)
    >>> bool(abs(effort[0] + effort[1]).max() < 1e-12)   # C = [-10, 10]
    True
    """
    split = _loop(loop).split
    params = _params(resp, params)
    if not split.nslack:
        return np.zeros((split.nstates, resp.time.size))
    x, us = _of_loop(resp, split, 'x'), _of_loop(resp, split, 'us')
    return np.column_stack([
        np.asarray(split.slack(t, x[:, k], params), dtype=float) @ us[:, k]
        for k, t in enumerate(resp.time)])


def uncertainty_split(resp, loop, params=None):
    """The learned uncertainty, split into matched and unmatched parts.

    The networks' estimate of the plant's uncertainty is ``dhat + C(X)
    Us`` where the approximate system carries the slack term (the paper's
    form: what they output, less the slack term they cancel, see
    `learning_target`), and ``dhat`` alone with ``virtual_slack`` (as
    `augment` builds it), where the slack term only shapes the control.
    Its part in ``range(g0(X))`` is *matched*: the controls cancel it.  The
    rest is *unmatched*: only the coupling of the states through the slack
    directions can remove its effect.

    Parameters
    ----------
    resp : TimeResponseData
        A simulation of ``loop.sys``.
    loop : AdaptiveLoop
        The loop that was simulated.
    params : dict, optional
        The parameters of the simulation; default ``resp.params``.

    Returns
    -------
    matched, unmatched : ndarray, shape (nstates, ntimes)
        They add up to the estimate.

    Examples
    --------
    In Van der Pol the control acts on ``x2`` only, so the estimate in the
    ``x2`` channel is all matched and that in the ``x1`` channel all
    unmatched:

    >>> import numpy as np
    >>> import neuroadapt_ctrl as nac
    >>> from neuroadapt_ctrl.systems import van_der_pol
    >>> ex = van_der_pol.paper_example(tfinal=5.0)
    >>> resp = ex.adaptive.simulate(ex.timepts)
    >>> matched, unmatched = nac.uncertainty_split(resp, ex.loop)
    >>> bool(np.all(matched[0] == 0)), bool(abs(unmatched[1]).max() < 1e-12)
    (True, True)
    """
    split = _loop(loop).split
    params = _params(resp, params)
    estimate = _of_loop(resp, split, 'dhat')
    if not getattr(_loop(loop).approximate.updfcn, 'virtual_slack', False):
        # the paper's approximate system carries C Us: the networks learn
        # d - C Us there, so the plant's uncertainty is their output plus it
        estimate = estimate + slack_effort(resp, loop, params)
    x = _of_loop(resp, split, 'x')
    matched = np.empty_like(estimate)
    for k, t in enumerate(resp.time):
        g0 = np.asarray(split.g0(t, x[:, k], params), dtype=float)
        coef = np.linalg.lstsq(g0, estimate[:, k], rcond=None)[0]
        matched[:, k] = g0 @ coef
    return matched, estimate - matched


@dataclass(frozen=True)
class FollowingReport:
    """How well each channel followed (see `following_report`).

    Printing it gives the report.

    Parameters
    ----------
    scale : ndarray, shape (n,)
        Each state's range over the run (the larger of the plant's and the
        nominal model's), the yardstick of the tolerances.
    final_error : ndarray, shape (n,)
        ``max |X - Xn|`` over the final window (the column ``late |x-xn|``).
    followed : ndarray of bool, shape (n,)
        ``final_error <= rtol * scale``, every state's, asked to follow or
        not (``ok`` reads the states asked).
    slack_effort : ndarray, shape (n,)
        RMS of ``C Us`` per channel over the run (see `slack_effort`).
    network_output : ndarray, shape (n,)
        RMS of ``dhat`` per channel over the run.
    unmatched : ndarray, shape (n,)
        RMS of the unmatched part of the learned uncertainty per channel
        (see `uncertainty_split`).
    slack_max : float
        ``max |Us|`` over the run (0 for a square plant).
    slack_poles : ndarray or None
        The slack poles at the final state (`score_slack` of the loop's
        ``C``); None for a square plant.
    problems : tuple of str
        One line per channel that does not follow, with the likely cause,
        and one where the limits held the hedged model back.
    notes : tuple of str
        Observations that do not fail the run (large slack controls, the
        states not asked to follow).
    judged : ndarray of bool or None
        The states asked to follow (None: all).
    versus, versus_final : ndarray or None
        With a `baseline`: ``(2, n)``, the largest ``|X - Xn|`` over the
        whole run and over the final window, of the loop and of the
        nominal controller alone.
    worse : tuple of int
        With a `baseline`: the states asked to follow that follow worse
        than under the nominal controller alone over the run.
    serving : tuple of int
        States asked to follow that the loop holds off the model so that
        another followed state follows: they drive its rate, whose
        uncertainty no control reaches (a rudder held over against a
        current on the yaw rate).  The plant cannot have both on the
        model; a state that serves is the design working, and does not
        fail the report (it is noted).
    held_back : bool
        The controls sat at their limits over at least `HELD_BACK` of the
        final window with ``xn`` the hedged model: it gave up what the
        clip took off, so following it is not doing what the nominal loop
        does.

    Examples
    --------
    >>> import neuroadapt_ctrl as nac
    >>> from neuroadapt_ctrl.systems import van_der_pol
    >>> ex = van_der_pol.paper_example()
    >>> report = nac.following_report(ex.adaptive.simulate(ex.timepts),
    ...                               ex.loop)
    >>> print(report)       # doctest: +ELLIPSIS
    channel  range      late |x-xn|   rms C us     rms dhat     rms unmatched
    x[0]     1.09       1.1...e-05 ...
    x[1]     1.39       0.0001...
    max |us| 0.112; slack poles at the final state [-1.]
    every state follows the nominal model
    """

    scale: np.ndarray
    final_error: np.ndarray
    followed: np.ndarray
    slack_effort: np.ndarray
    network_output: np.ndarray
    unmatched: np.ndarray
    slack_max: float
    slack_poles: object = None
    problems: tuple = field(default=())
    notes: tuple = field(default=())
    judged: object = None
    held_back: bool = False
    serving: tuple = ()
    versus: object = None
    worse: tuple = ()
    versus_final: object = None

    @property
    def ok(self):
        """True when every state asked to follow does, the limits did not
        hold the hedged model back (`held_back`), and none follows worse
        than under the nominal controller alone (`worse`, with a
        baseline)."""
        return not np.any(self._lost()) and not self.held_back and \
            not self.worse

    def _lost(self):
        judged = np.ones(self.scale.size, bool) if self.judged is None \
            else np.asarray(self.judged)
        serving = np.zeros(self.scale.size, bool)
        serving[list(self.serving)] = True
        return judged & ~np.asarray(self.followed) & ~serving

    def __str__(self):
        lines = ["channel  range      late |x-xn|   rms C us     rms dhat"
                 "     rms unmatched"]
        for i in range(self.scale.size):
            lines.append(
                f"x[{i}]     {self.scale[i]:<9.3g}  "
                f"{self.final_error[i]:<12.3g}  "
                f"{self.slack_effort[i]:<11.3g}  "
                f"{self.network_output[i]:<11.3g}  {self.unmatched[i]:<.3g}"
                + ("   not asked to follow" if self.judged is not None
                   and not self.judged[i] else "" if self.followed[i]
                   else "   serves another" if i in self.serving
                   else "   does not follow"))
        if self.versus is not None:
            lines.append("max |x - xn|: the loop's and the nominal "
                         "controller's alone (the baseline), over the whole "
                         "run and over the final window")
            lines.append("channel     run          alone        final        "
                         "alone")
            lines += [f"{f'x[{i}]':<12}{self.versus[0, i]:<11.3g}  "
                      f"{self.versus[1, i]:<11.3g}  "
                      f"{self.versus_final[0, i]:<11.3g}  "
                      f"{self.versus_final[1, i]:.3g}"
                      for i in range(self.scale.size)]
        if self.slack_poles is not None:
            lines.append(f"max |us| {self.slack_max:.3g}; slack poles at the "
                         f"final state {_poles(self.slack_poles)}")
        lines += [f"- {text}" for text in self.problems + self.notes]
        lost = int(np.sum(self._lost()))
        asked = self.scale.size if self.judged is None else \
            int(np.sum(self.judged))
        worse = "" if not self.worse else (
            state_names(self.worse) + " follow"
            + ("s" if len(self.worse) == 1 else "") + " worse than under "
            "the nominal controller alone; by the tolerance alone, ")
        lines.append(worse + ("the limits held the hedged nominal model back: "
                      "the states follow it, not the nominal loop's run"
                      if self.held_back else
                      "every state follows the nominal model"
                      if asked == self.scale.size and not self.serving else
                      f"each of the {asked} states asked to follow does"
                      if not self.serving else
                      f"each of the {asked - len(self.serving)} states asked "
                      f"to follow that no other serves does; "
                      + state_names(self.serving)
                      + " serve" + ("s" if len(self.serving) == 1 else "")
                      + " them")
                     if not lost else
                     f"{lost} of the {asked} states asked to follow do not "
                     f"follow the nominal model")
        return "\n".join(lines)


#: The share of the final window with a control at its limit from which
#: the hedged model counts as held back (`FollowingReport.held_back`)
HELD_BACK = 0.1

#: A state not asked to follow is beyond the design's region only where
#: the model's linearisation on the way there (`PATH_POINTS` points from
#: the region's centre) differs from the centre's by more than this share
#: of it (2-norm, in the region's units); within, the design holds though
#: the state strayed
SAME_MODEL = 0.5
PATH_POINTS = 9

#: Against a baseline, a difference in errors below this share of the
#: following tolerance (`rtol` of a state's range) is not judged
BASELINE_FLOOR = 0.1

#: Over the final window, an error whose second half peaks below this
#: share of its first half, each quarter's peak below the last's, still
#: decays slowly (a steady ripple's halves differ by a few per cent)
SETTLED = 0.9
#: ... and whose quarters' successive ratios stay within this factor of
#: each other, as an exponential's do
STEADY_RATIO = 1.25

#: Over the final window, an error whose second half peaks above this
#: many times its first half's grows (a steady ripple's halves differ by
#: a few per cent)
GROWS = 1.25


def _rate(split, t, x, u, params):
    """The known model's rate ``f(x, u)``, of the loop's split."""
    if split.f is not None:
        return np.asarray(split.f(t, x, u, params), dtype=float)
    return np.asarray(split.f0(t, x, params), dtype=float) + \
        np.asarray(split.g0(t, x, params), dtype=float) @ u


def _column(split, t, x, u, params, i, scale):
    """``df/dx_i`` of the known model at ``(x, u)``, by central
    differences a millionth of `scale` wide."""
    # one column only: the rate along e_i (a probe elsewhere may fail)
    unit = np.eye(x.size)[i]
    return central_jacobian(
        lambda d: _rate(split, t, x + d[0] * unit, u, params),
        np.zeros(1), 1e-6 * scale)[:, 0]


def _scaled_jacobian(split, t, x, u, params, region):
    """``[df/dx, df/du]`` of the known model at ``(x, u)``, in the region's
    units (each signal over its half-range)."""
    x, u = np.asarray(x, dtype=float), np.asarray(u, dtype=float)
    A = central_jacobian(lambda z: _rate(split, t, z, u, params), x,
                         1e-6 * region.x_scale)
    B = central_jacobian(lambda v: _rate(split, t, x, v, params), u,
                         1e-6 * region.u_scale) \
        if u.size else np.zeros((x.size, 0))
    return np.hstack([A * region.x_scale, B * region.u_scale]) \
        / region.x_scale[:, None]


def _versus(resp, baseline, split, error, start):
    """Two ``(2, n)``: the largest ``|X - Xn|`` over the run and from
    sample `start` on, of the loop and of the `baseline` run (the nominal
    controller alone on the plant)."""
    time = getattr(baseline, 'time', None)
    if time is None or np.shape(time) != np.shape(resp.time) or \
            not np.allclose(time, resp.time, rtol=0, atol=1e-9 * max(
                1.0, float(np.max(np.abs(resp.time))))):
        raise ct.ControlArgument(
            "baseline: expected a run of the nominal controller alone "
            "(loop.nominal_case) on the same time points as resp")
    labels = [str(label) for label in getattr(baseline, 'output_labels', ())]
    expected = ("expected a run of the nominal controller alone on the plant "
                "(loop.nominal_case)")
    if not any(re.fullmatch(r"x\[\d+\]", label) for label in labels):
        raise ct.ControlArgument(
            f"baseline: no signals x[i] (its outputs: {_short(labels)}); "
            f"{expected}: a loop.model_case run is the reference xn, not a "
            f"baseline")
    if any(label.startswith('xn[') for label in labels):
        raise ct.ControlArgument(
            f"baseline: a run of an adaptive loop (it has signals xn[i]); "
            f"{expected}")
    x = _of_loop(baseline, split, 'x')
    xn = _of_loop(resp, split, 'xn')
    first = _of_loop(resp, split, 'x')[:, 0]
    if not np.allclose(x[:, 0], first, rtol=1e-6,
                       atol=1e-9 * max(1.0, float(np.abs(first).max()))):
        raise ct.ControlArgument(
            f"baseline: starts at x = {np.array2string(x[:, 0], precision=4)}"
            f", resp at {np.array2string(first, precision=4)}; {expected} "
            f"from the same initial state")
    ours, theirs = np.abs(error), np.abs(x - xn)
    return (np.vstack([ours.max(axis=1), theirs.max(axis=1)]),
            np.vstack([ours[:, start:].max(axis=1),
                       theirs[:, start:].max(axis=1)]))


def _served(split, t, x, u, params, i, error, unmatched, followed, scale):
    """Why ``x[i]`` stays off the model where another state's row has an
    uncertainty no control reaches that ``x[i]`` drives: the loop holds
    ``x[i]`` off by what cancels it, so that the other follows ("" where
    no followed row is so served)."""
    try:
        column = _column(split, t, x, u, params, i, scale[i])
    except Exception:   # noqa: BLE001 - a model that cannot be probed here
        return ""
    off = np.sqrt(np.mean(error ** 2))
    for k in np.flatnonzero(followed):
        rms = np.sqrt(np.mean(unmatched[k] ** 2))
        if k == i or not rms > 0 or not np.isfinite(column[k]):
            continue
        if 0.1 <= abs(column[k]) * off / rms <= 10:
            return (f"; x[{i}] drives x[{k}]'s rate (df/dx = "
                    f"{column[k]:.3g}), whose uncertainty lies outside "
                    f"range(g0) (rms {rms:.3g} over the final window): the "
                    f"loop holds x[{i}] off the model by about that over "
                    f"df/dx ({rms / abs(column[k]):.3g}), so that x[{k}] "
                    f"follows: the plant cannot have both on the model, and "
                    f"x[{i}] serving x[{k}] is the design working (not "
                    f"judged)")
    return ""


def following_report(resp, loop, rtol=0.01, window=0.1, params=None,
                     warn=True, follow=None, baseline=None):
    """Check that each channel of the plant follows the nominal model.

    A channel follows when ``max |X - Xn|`` over the final `window` of the
    run is at most `rtol` times the state's range over the run.  This is
    the silent failure of a non-square design: the solver converges and
    nothing raises, but a state stays off.  (``Xa = Xn`` is kept by the
    control solution, so ``e_a = X - Xa`` is then off as much.)  Each
    channel that does not follow is explained by where its final error
    lies: along ``range(g0)``, which the controls reach (the networks have
    not learned the uncertainty), or outside it, where only the slack
    directions steer it out (slow or unstable slack poles, or unmatched
    uncertainty).

    Parameters
    ----------
    resp : TimeResponseData
        A simulation of ``loop.sys``.
    loop : AdaptiveLoop
        The loop that was simulated.
    rtol : float
        Tolerance, relative to each state's range.
    window : float
        Final fraction of the run that is checked, in (0, 1].
    params : dict, optional
        The parameters of the simulation; default ``resp.params``.
    warn : bool
        Issue a `FollowingWarning` when a channel does not follow.
    follow : array_like of int, optional
        The states that must follow; default the loop's (`augment`'s
        ``follow``), else all.  The others are reported, not judged: their
        difference may be what the plant physically needs (an actuator
        deflection that a weaker plant must exceed).
    baseline : TimeResponseData, optional
        A run of the nominal controller alone on the plant
        (``loop.nominal_case``), on the same time points.  Each state asked
        to follow is then judged over the whole run too: where its largest
        ``|X - Xn|``, over the whole run or over the final `window`, is
        above the baseline's (and above `BASELINE_FLOOR` times `rtol` of
        its range), the augmentation made the plant follow worse than the
        nominal controller alone there: a problem, though the final window
        may follow within `rtol` (a transient the augmentation drove
        harder; a slow tail).  ``.versus`` and ``.versus_final`` hold both,
        state by state.

    Returns
    -------
    FollowingReport

    Examples
    --------
    >>> import neuroadapt_ctrl as nac
    >>> from neuroadapt_ctrl.systems import van_der_pol
    >>> ex = van_der_pol.paper_example()
    >>> report = nac.following_report(ex.adaptive.simulate(ex.timepts),
    ...                               ex.loop)
    >>> report.ok, report.followed
    (True, array([ True,  True]))
    """
    split = _loop(loop).split
    params = _params(resp, params)
    rtol = positive_float(rtol, 'rtol')
    window = positive_float(window, 'window')
    warn = flag(warn, 'warn')
    if window > 1:
        raise ct.ControlArgument(
            f"window: expected a fraction of the run in (0, 1], got "
            f"{_short(window)}")
    x, xn = _of_loop(resp, split, 'x'), _of_loop(resp, split, 'xn')
    if resp.time.size < 2:
        raise ct.ControlArgument(
            f"resp: a run of {resp.time.size} sample(s); expected at least "
            f"two, over which each state's range and its final error are "
            f"read")
    error = x - xn
    start = min(int(np.floor((1 - window) * resp.time.size)),
                resp.time.size - 1)
    scale = np.maximum(np.ptp(x, axis=1), np.ptp(xn, axis=1))
    scale = np.where(scale > 0, scale, 1.0)     # a state that never moved
    final = np.abs(error[:, start:]).max(axis=1)
    if follow is None:
        design = getattr(loop, 'design', None)
        follow = range(split.nstates) if design is None else design.follow
    judged = np.zeros(split.nstates, dtype=bool)
    judged[list(state_indices(follow, split.nstates, 'follow'))] = True
    followed = final <= rtol * scale
    effort = slack_effort(resp, loop, params)
    unmatched = uncertainty_split(resp, loop, params)[1]
    dhat = _of_loop(resp, split, 'dhat')
    poles, slack_max = None, 0.0
    if split.nslack:
        slack_max = float(np.abs(signals(resp, 'us')).max())
        poles = score_slack(split, x0=x[:, -1],
                            u0=signals(resp, 'u')[:, -1],
                            params=params).slack_poles[0]

    # Where the final error lies: along range(g0), or outside it
    g0 = np.asarray(split.g0(resp.time[-1], x[:, -1], params), dtype=float)
    along = g0 @ np.linalg.lstsq(g0, error[:, -1], rcond=None)[0]
    problems = []
    networks = _loop(loop).networks
    # the controls at their limits over the final window: the plant may
    # need more than they give, a cause no learning removes
    clipped = np.mean(signals(resp, 'u_excess')[:, start:] != 0, axis=1) \
        if 'u_excess[0]' in resp.output_labels else np.zeros(0)
    limits = "" if not np.any(clipped) else (
        "; the controls were at their limits over the final window (" + ", "
        .join(f"u[{j}] {share:.0%} of it" for j, share in enumerate(clipped)
              if share) + "; nac.saturation_report): the plant needs more "
        "than the limits give there, so it cannot follow")
    serving, served_notes = [], []
    resting = []        # (state, its problem): settled outside range(g0)
    held_off = []       # settled along range(g0), serving none followed
    for i in np.flatnonzero(judged & ~followed):
        head = (f"x[{i}] does not follow: max |x - xn| = {final[i]:.3g} over "
                f"the final {window:.0%} of the run, above {rtol:g} of its "
                f"range {scale[i]:.3g}")
        tail = np.abs(error[i, start:])
        half = tail.size // 2
        change = tail[half:].max() / tail[:half].max() if half > 0 and \
            tail[:half].max() > 0 else 1.0
        # a slow mode of the loop (a cruise control's 0.07 1/s after a
        # hill): each quarter of the window peaks below the last by about
        # the same ratio, as an exponential does; a held error riding on a
        # periodic command, seen over part of its period, falls faster and
        # faster towards its zero
        quarters = np.array([part.max() for part in np.array_split(tail, 4)]
                            ) if tail.size >= 4 else np.zeros(0)
        ratios = quarters[1:] / quarters[:-1] if quarters.size == 4 and \
            np.all(quarters > 0) else np.ones(1)
        slow = change < SETTLED and bool(np.all(ratios < 1)) and \
            ratios.max() / ratios.min() < STEADY_RATIO
        settled = 0.5 <= change <= GROWS and not slow
        if abs(error[i, -1] - along[i]) > abs(along[i]):
            slowest = np.max(poles.real) if poles is not None else np.nan
            text = (f"{head}.  The error lies outside range(g0), where no "
                    f"control acts: only the slack directions steer it out, "
                    f"and the slowest slack pole at the final state is "
                    f"{slowest:.3g}")
            if not slowest < 0:
                text += ("; it does not decay there: the slack matrix's "
                         "poles are not stable at this state; no remedy is "
                         "known to this report")
            else:
                text += (f" (time constant {-1 / slowest:.3g}, in the "
                         f"model's unit of time)")
                if networks.bases[i] is not None:
                    text += (f"; the uncertainty learnt outside range(g0) "
                             f"(rms {np.sqrt(np.mean(unmatched[i] ** 2)):.3g}) "
                             f"reaches the plant only through the slack "
                             f"coupling")
                if settled and not limits:
                    resting.append((i, len(problems)))
                text += "; no remedy is known to this report"
            problems.append(text)
        else:
            if limits:
                trend = limits
            elif change > GROWS:
                trend = ("; it grows over the final window (by "
                         f"{change:.3g} times from its first half to its "
                         "second)")
            elif settled:
                trend = ("; it has settled (over the final window it fell "
                         f"by less than half and grew by less than "
                         f"{GROWS - 1:.0%}): the loop holds it there, it is "
                         "not slow learning" + (
                             "; with slack controls whose matrix has a part "
                             "in range(g0), the controls trade this channel "
                             "against the ones no control reaches"
                             if split.nslack else ""))
            elif change >= 0.5:
                half_time = float(np.ptp(resp.time[start:])) / 2
                trend = (f"; it still decays, slowly: the final window's "
                         f"second half peaks at {change:.0%} of its first, a "
                         f"time constant of about "
                         f"{half_time / np.log(1 / change):.3g} against the "
                         f"window's {2 * half_time:.3g}: the run ends before "
                         f"it settles")
            else:
                trend = (": it is still decaying, the networks have not "
                         "learned the uncertainty there yet")
            served = "" if limits or not settled else \
                _served(split, resp.time[-1], x[:, -1],
                        signals(resp, 'u')[:, -1], params, i,
                        error[i, start:], unmatched[:, start:],
                        judged & followed, scale)
            if served:
                serving.append(i)
                served_notes.append(
                    f"x[{i}] serves another state: max |x - xn| = "
                    f"{final[i]:.3g} over the final {window:.0%}, settled, "
                    f"along range(g0)" + served)
                continue
            if not limits and settled:
                held_off.append(i)      # settled where the control reaches
            problems.append(
                f"{head}.  The error lies along range(g0), which the "
                f"controls reach" + trend
                + ("" if networks.bases[i] is not None else
                   "; this channel has no network, so nothing is learnt "
                   "there") + ("" if limits else
                               "; no remedy is known to this report"))
    versus = versus_final = None
    worse = []
    if baseline is not None:
        versus, versus_final = _versus(resp, baseline, split, error, start)
        for i in np.flatnonzero(judged):
            floor = BASELINE_FLOOR * rtol * scale[i]
            spans = [f"{what} {ours:.3g}, against {theirs:.3g} for the "
                     f"baseline" for what, (ours, theirs) in (
                         ("over the whole run", versus[:, i]),
                         (f"over the final {window:.0%}",
                          versus_final[:, i]))
                     if ours > theirs and ours > floor]
            if spans:
                worse.append(int(i))
                problems.append(
                    f"x[{i}] follows worse than under the nominal controller "
                    f"alone: max |x - xn| " + "; ".join(spans)
                    + (f" (within {rtol:g} of its range over the final "
                       f"{window:.0%}, so read as following without the "
                       f"baseline)" if followed[i] else "")
                    + "; no remedy is known to this report")
    design = getattr(loop, 'design', None)
    rest = [int(i) for i, _ in resting]
    m = split.ninputs
    alike = design is not None and design.following_integral is None and \
        bool(rest) and len(resting) + len(held_off) + len(serving) == \
        int(np.sum(judged & ~followed))
    # at rest the loop holds one combination of the errors per control
    # (l^T (X - Xn) = 0, l orthogonal to C).  A state the plant needs off
    # the model (a rudder against a current; a turbine's pitch, its blades
    # weaker) pulls these off with it; and more states than controls cannot
    # all rest on it under a mismatch no control reaches (a boost converter
    # under a heavier load: its current held near the model's, its voltage
    # 7.25 V off against 3.08 under the LQR alone).  Asked for at most as
    # many as controls, augment holds them with a following integral (or a
    # slack shaped on them), the others left to the plant (the voltage:
    # 4.8e-11 V late, 1.77 V over the run)
    advice = None
    if alike and len(rest) > m:
        pick = sorted(rest, key=lambda i: -final[i] / scale[i])[:m]
        advice = (f"so of {state_names(rest)} at most {m} can rest on the "
                  f"model.  augment(..., follow={pick}) asks only "
                  f"{state_names(pick)} (the furthest off here, for its "
                  f"range; any {m} of them you need) to follow", len(pick))
    elif alike and set(rest) < set(design.follow):
        advice = (f"so a state the plant needs off the model pulls it off "
                  f"too.  augment(..., follow={rest}) asks only "
                  f"{state_names(rest)} to follow", len(rest))
    if advice is not None:
        text, count = advice
        for i, k in resting:
            problems[k] = problems[k].replace(
                "; no remedy is known to this report",
                f"; it rests there: at rest the loop holds only one "
                f"combination of the errors per control, {text}: augment "
                f"then holds {'it' if count == 1 else 'them'} on the model "
                f"at rest (loop.design says how), the others going where "
                f"the plant's physics puts them")
    advised = {i for i, k in resting
               if "no remedy is known" not in problems[k]}
    for k, text in enumerate(problems):
        state = re.match(r"x\[(\d+)\] follows worse", text)
        if state and int(state.group(1)) in advised:
            problems[k] = text.replace("; no remedy is known to this report",
                                       "; its problem above says what to do")
    # a state not asked to follow may go where the plant's physics puts it,
    # but not far outside the region the loop was designed for: there the
    # plant works on another equilibrium (a boost converter's high-current
    # branch) and the design, taken in the region, does not hold
    region = getattr(getattr(loop, 'design', None), 'region', None)
    strayed, far = [], {}
    if region is not None:
        reach = region.beyond(x[:, start:].T).T
        u = signals(resp, 'u')
        for i in np.flatnonzero(~judged & (reach.max(axis=1) > 0)):
            k = start + int(np.argmax(reach[i]))
            # the design holds where the model is as it was at the centre
            # all the way there (a ship's rudder, linear, held far off to
            # meet a current the model lacks); not where the model changes
            # on the way (a second well, past a hump)
            try:
                jacobians = [_scaled_jacobian(
                    split, resp.time[k],
                    region.x_centre + s * (x[:, k] - region.x_centre),
                    region.u_centre + s * (u[:, k] - region.u_centre),
                    params, region) for s in np.linspace(0, 1, PATH_POINTS)]
                change = max(np.linalg.norm(J - jacobians[0], 2)
                             for J in jacobians) / max(
                    np.linalg.norm(jacobians[0], 2), 1e-300)
            except Exception:   # noqa: BLE001 - a model not probed here
                change = np.inf
            where = (f"the plant's x[{i}] reaches {x[i, k]:.4g} over the "
                     f"final {window:.0%}, far outside the operating region "
                     f"the loop was designed for ({region.x_centre[i]:.4g} "
                     f"+- {region.x_scale[i]:.3g}; farther than {STRAY:g} "
                     f"half-ranges and the centre's own size)")
            if change <= SAME_MODEL:
                far[i] = (f"; {where}, where the model's linearisation "
                          f"differs from the centre's by {change:.2g} of it "
                          f"(in the region's units), so the design holds "
                          f"there")
                continue
            strayed.append(i)
            problems.append(
                f"x[{i}] is not asked to follow, but {where}, where the "
                f"model's linearisation differs from the centre's by "
                f"{change:.2g} of it (in the region's units): the plant "
                f"works where the design does not hold (on another "
                f"equilibrium, or drifting); no remedy is known to this "
                f"report")
    # where a state left to the plant must follow after all (a flexible
    # joint's link, behind the motor: 0.018 rad off at rest), asked alone
    # augment holds it with a following integral (1e-9 rad)
    ask = "" if design is None else (
        "; where it must follow, augment(..., follow=[{}]) holds it on the "
        "model at rest (a following integral), the states then not asked "
        "going where the plant's physics puts them")
    # a state left to the plant is not judged, but where it strays from
    # the model more than under the nominal controller alone (a DC motor's
    # current, 5.35 A against 2.44) the user who compares the two needs to
    # know
    further = {} if versus is None else {
        int(i): f"; over the whole run it strays {versus[0, i]:.3g} from "
                f"the model, against {versus[1, i]:.3g} under the nominal "
                f"controller alone"
        for i in np.flatnonzero(~judged)
        if versus[0, i] > versus[1, i]
        and versus[0, i] > BASELINE_FLOOR * rtol * scale[i]}
    notes = served_notes + [
        f"x[{i}] is not asked to follow: max |x - xn| = {final[i]:.3g} over "
        f"the final {window:.0%}" + (
            ", within the tolerance all the same" if followed[i] else
            ", beyond the tolerance (not judged)" + ask.format(i))
        + far.get(i, "") + further.get(int(i), "")
        for i in np.flatnonzero(~judged) if i not in strayed]
    # the loop's xn is not the nominal run where the loop moves it
    names = [sys.name for sys in getattr(_loop(loop).diagram, 'syslist', ())]
    if 'plant_integral' in names:
        notes.append("xn is the nominal model under a command the plant "
                     "integral moves, not the nominal loop's own run: the "
                     "plant can follow xn closely and the nominal run less")
    hedged = 'hedge[0]' in _loop(loop).nominal_model.input_labels
    held_back = bool(hedged and np.any(clipped >= HELD_BACK))
    if held_back:
        # the plant follows a model that gave up the command: a motor 69
        # rad/s short of its speed, an arm sagging a radian, read "follows"
        problems.append(
            "the controls sat at their limits over the final window ("
            + ", ".join(f"u[{j}] {share:.0%} of it" for j, share in
                        enumerate(clipped) if share)
            + "; nac.saturation_report), and xn is the hedged nominal model "
            "(input_limits): held back by what the clip took off, it gave "
            "up the command there, so the plant follows a model that does "
            "not do what the nominal loop does (loop.model_case runs that): "
            "within these limits the plant needs more than they give")
    elif hedged and ('u_excess[0]' not in resp.output_labels
                     or np.any(signals(resp, 'u_excess') != 0)):
        notes.append("xn is the hedged nominal model (input_limits): held "
                     "back by what the clip took off, not the nominal "
                     "loop's own run")
    periodic_us = any(
        basis is not None and basis.us_indices.size for basis in
        networks.bases)
    if slack_max > SLACK_RANGE and periodic_us:
        factor = int(np.ceil(slack_max / SLACK_RANGE))
        notes.append(
            f"the slack controls reach |us| = {slack_max:.3g}, past pi/2: "
            f"sine and cosine factors in us may misfit the slack term there "
            f"(a C {factor} times larger would keep us within pi/2); no "
            f"remedy is known to this report")
    report = FollowingReport(
        scale, final, followed, _rms(effort), _rms(dhat), _rms(unmatched),
        slack_max, poles, tuple(problems), tuple(notes), judged, held_back,
        tuple(serving), versus, tuple(worse), versus_final)
    if warn and problems:       # one line: the report holds the causes
        names = [f"x[{i}]" for i in np.flatnonzero(judged & ~followed)
                 if i not in serving]
        what = [f"{', '.join(names)} {'does' if len(names) == 1 else 'do'} "
                f"not follow the nominal model (within {rtol:g} of the range "
                f"over the final {window:.0%})"] if names else []
        if held_back:
            what.append("xn, the hedged model, is held back by the limits "
                        "over the final window")
        if worse:
            what.append(f"{state_names(worse)} "
                        f"follow{'s' if len(worse) == 1 else ''} worse than "
                        f"under the nominal controller alone (the baseline)")
        if strayed:
            what.append(f"{state_names(strayed)}, not "
                        f"asked to follow, leave{'s' if len(strayed) == 1 else ''}"
                        f" the operating region far behind")
        warnings.warn(f"{'; '.join(what)}; the report's .problems give the "
                      f"causes", FollowingWarning, stacklevel=2)
    return report


def _rms(values):
    return np.sqrt(np.mean(values ** 2, axis=1))
