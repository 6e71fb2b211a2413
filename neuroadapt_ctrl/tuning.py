"""Tuning: the one call's gains searched over a set of plants.

`tune` runs `augment`'s design at factors of its two rates, the following
gain ``K`` (with it ``Ka = 4 K``, the slack poles it places and the RK4
step) and the learning rate ``gamma``, on every plant of an uncertainty
set, through `sweep` (so any executor, a progress bar, seeded draws, the
compiled path), and keeps the candidate whose worst following error over
the set is smallest among those that never fell back and kept the control
within a limit.  Every run is a row of the result's table.
"""

from dataclasses import dataclass

import numpy as np
import control as ct

from ._validation import (_short, as_finite_array, callable_of, positive_float,
                          positive_int)
from .analysis import signal, signals
from .augmentation import augment
from .studies import sweep

__all__ = ['tune', 'Tuning']


@dataclass(frozen=True)
class Tuning:
    """What `tune` found.

    Parameters
    ----------
    K, gamma : float
        The gains chosen (pass them to `augment`).
    K_factor, gamma_factor : float
        Their ratios to the rule's gains.
    candidates : pandas.DataFrame or numpy structured array
        One row per candidate: ``K_factor``, ``gamma_factor``, ``K``,
        ``gamma``, ``following`` (the worst over the plants of the largest
        following error of a followed state over the last third of the
        run, in units of that state's half-range in the operating region),
        ``activity`` (the worst largest ``|u - u0| / u_scale``),
        ``fallback`` (the largest share of a run on the safe control) and
        ``feasible``.
    runs : SweepResult
        Every run (candidate and plant), from `sweep`.
    loop : AdaptiveLoop
        The chosen design built on the first plant.

    Examples
    --------
    What `tune` returns (see it for a search):

    >>> from neuroadapt_ctrl import Tuning
    >>> found = Tuning(K=2.0, gamma=8.0, K_factor=2.0, gamma_factor=1.0,
    ...                candidates=None, runs=None, loop=None)
    >>> found.K / found.K_factor          # the rule's K
    1.0
    """

    K: float
    gamma: float
    K_factor: float
    gamma_factor: float
    candidates: object
    runs: object
    loop: object

    def plot(self, ax=None):
        """The worst following error of each candidate over the grid of
        factors (crosses: infeasible), the chosen one circled."""
        import matplotlib.pyplot as plt
        if ax is None:
            _, ax = plt.subplots(figsize=(5, 4))
        table = self.candidates
        kf = np.asarray(table['K_factor'], float)
        gf = np.asarray(table['gamma_factor'], float)
        score = np.asarray(table['following'], float)
        ok = np.asarray(table['feasible'], bool)
        points = ax.scatter(kf[ok], gf[ok], c=np.log10(score[ok]),
                            cmap='viridis', s=120)
        ax.scatter(kf[~ok], gf[~ok], marker='x', color='tab:red', s=80,
                   label='infeasible')
        ax.scatter([self.K_factor], [self.gamma_factor], s=300,
                   facecolors='none', edgecolors='k', label='chosen')
        ax.set(xscale='log', yscale='log', xlabel='K / rule',
               ylabel='gamma / rule')
        plt.colorbar(points, ax=ax, label='log10 worst following error')
        ax.legend(loc='best', fontsize='small')
        return ax


class _Candidate:
    """``build(K_factor, gamma_factor, plant)`` for `sweep`: the one call
    at those factors on that plant, as a case with its inputs.  A class,
    not a closure, so that a process pool can take it."""

    def __init__(self, plants, nominal_model, nominal_controller, x0,
                 timepts, U, K, gamma, options):
        self.plants, self.nominal_model = plants, nominal_model
        self.nominal_controller, self.x0 = nominal_controller, x0
        self.timepts, self.U = timepts, U
        self.K, self.gamma, self.options = K, gamma, options

    def loop(self, K_factor, gamma_factor, plant):
        import warnings
        with warnings.catch_warnings():
            # the step warning: the sweep runs at the finest step anyway
            warnings.simplefilter('ignore', UserWarning)
            return augment(
                self.plants[plant], self.nominal_model,
                self.nominal_controller, self.x0, self.timepts, self.U,
                K=K_factor * self.K, gamma=gamma_factor * K_factor ** 2
                * self.gamma, **self.options)

    def __call__(self, K_factor, gamma_factor, plant):
        loop = self.loop(K_factor, gamma_factor, plant)
        design = loop.design
        return _Run(loop.sys, loop.initial_state(self.x0), self.U,
                    design.follow, design.region)


@dataclass
class _Run:
    sys: object
    X0: np.ndarray
    U: object
    follow: tuple
    region: object


def _following(resp, case):
    """The largest following error of a followed state over the last third,
    in units of its half-range in the region."""
    late = resp.time >= resp.time[0] + 2 * (resp.time[-1] - resp.time[0]) / 3
    error = np.abs(signals(resp, 'x') - signals(resp, 'xn'))[:, late]
    follow = list(case.follow)
    return float((error[follow].max(axis=1)
                  / case.region.x_scale[follow]).max())


def _activity(resp, case):
    """The largest ``|u - u0| / u_scale`` of the run."""
    u = signals(resp, 'u')
    region = case.region
    return float((np.abs(u - region.u_centre[:, None])
                  / region.u_scale[:, None]).max())


def _fallback(resp, case):
    """The share of the run's samples on the safe control."""
    return float(np.mean(signal(resp, 'solver_status') != 0))


def tune(plants, nominal_model, nominal_controller, x0, timepts, U=0.0, *,
         K=(0.5, 1.0, 2.0), gamma=(0.25, 1.0, 4.0), activity=3.0, runs=None,
         seed=0, executor=None, progress=False, **options):
    """Search `augment`'s gains over an uncertainty set of plants.

    Parameters
    ----------
    plants : sequence of InputOutputSystem, or callable
        The uncertainty set: plants, or ``plants(rng)`` drawing one from a
        numpy ``Generator`` (then `runs` draws, seeded by `seed`).
    nominal_model, nominal_controller, x0, timepts, U
        As for `augment`.
    K, gamma : sequence of float
        Factors of the rule's following gain ``K`` (``Ka = 4 K``, the slack
        poles and the step follow it) and of its learning rate ``gamma``
        at that ``K`` (``Ka^2 / (4 |Phi|^2)``): the grid searched.
    activity : float
        The limit on control activity: a candidate is infeasible where a
        run's control leaves the operating region's controls by more than
        `activity` half-ranges (``|u - u0| / u_scale``).  A candidate that
        falls back to the safe control in any run, or fails, is infeasible
        too.
    runs : int, optional
        Draws of a callable `plants`.
    seed : int
        Seed of the draws.
    executor, progress
        As for `sweep`.
    **options
        Passed to `augment` (``follow``, ``region``, ``on_failure``, ...).

    Returns
    -------
    Tuning

    Raises
    ------
    ControlArgument
        For a bad argument, or when no candidate is feasible (with the
        least active candidate's figures).

    Examples
    --------
    The Van der Pol plant and one with a 30 % stronger damping term:

    >>> import numpy as np
    >>> import neuroadapt_ctrl as nac
    >>> from neuroadapt_ctrl.systems import van_der_pol as vdp
    >>> nominal = vdp.create_nominal_model()
    >>> lqr = vdp.create_nominal_controller(nominal)
    >>> T = np.linspace(0, 6, 601)
    >>> found = nac.tune([vdp.create_plant(), vdp.create_plant(a=1.3)],
    ...                  nominal, lqr, [1.0, 1.0], T, K=(1.0, 2.0),
    ...                  gamma=(1.0, 4.0))
    >>> len(found.candidates), len(found.runs.table)
    (4, 8)
    >>> bool(found.candidates['feasible'].any())
    True
    """
    if callable(plants) and not isinstance(plants, ct.InputOutputSystem):
        draws = positive_int(runs, 'runs') if runs is not None else None
        if draws is None:
            raise ct.ControlArgument(
                "runs: expected the number of plants to draw from the "
                "callable plants(rng), got None")
        callable_of(plants, 'plants', 'plants(rng)')
        rngs = [np.random.default_rng(s) for s in
                np.random.SeedSequence(seed).spawn(draws)]
        plants = [plants(rng) for rng in rngs]
    elif runs is not None:
        raise ct.ControlArgument(
            f"runs: {_short(runs)} draws, but plants is not a callable "
            f"plants(rng) to draw from (a sequence of plants: each run "
            f"once)")
    if isinstance(plants, (ct.InputOutputSystem, str, bytes)) or \
            not hasattr(plants, '__len__') or not len(plants):
        raise ct.ControlArgument(
            f"plants: expected a non-empty sequence of plants or a callable "
            f"plants(rng), got {_short(plants)}")
    plants = list(plants)
    for k, plant in enumerate(plants):
        if not isinstance(plant, ct.InputOutputSystem):
            raise ct.ControlArgument(
                f"plants[{k}]: expected an InputOutputSystem, got "
                f"{_short(plant)}")
        if isinstance(nominal_model, ct.InputOutputSystem) and (
                plant.nstates, plant.ninputs) != (nominal_model.nstates,
                                                  nominal_model.ninputs):
            raise ct.ControlDimension(
                f"plants[{k}]: expected {nominal_model.nstates} states and "
                f"{nominal_model.ninputs} inputs (the nominal model's), got "
                f"{plant.nstates} and {plant.ninputs}")
    factors = {}
    for name, values in (('K', K), ('gamma', gamma)):
        values = np.atleast_1d(as_finite_array(values, name))
        if values.ndim != 1 or not values.size or \
                not np.all(np.isfinite(values) & (values > 0)):
            raise ct.ControlArgument(
                f"{name}: expected positive factors of the rule's {name}, "
                f"got {_short(values)}")
        factors[name] = [float(v) for v in values]
    activity = positive_float(activity, 'activity')
    if 'Ka' in options:     # Ka = 4 K: it moves with the K searched
        raise ct.ControlArgument(
            f"Ka: tune searches it with K (Ka = 4 K; give the factors K=); "
            f"got Ka={options['Ka']!r} among the options")
    rule = augment(plants[0], nominal_model, nominal_controller, x0,
                   timepts, U, **options).design
    build = _Candidate(plants, nominal_model, nominal_controller, x0,
                       timepts, U, rule.K, rule.gamma, options)
    # one RK4 step for every run: the design's step at the fastest K (a
    # sampled loop steps at its period)
    simulate_kwargs = {} if options.get('dt') is not None else {
        'method': 'RK4', 'step': rule.step / max(factors['K'])}
    result = sweep(build, {'K_factor': factors['K'],
                           'gamma_factor': factors['gamma'],
                           'plant': list(range(len(plants)))},
                   {'following': _following, 'activity': _activity,
                    'fallback': _fallback}, timepts, seed=seed,
                   executor=executor, progress=progress,
                   simulate_kwargs=simulate_kwargs)
    table = result.table
    rows = []
    for kf in factors['K']:
        for gf in factors['gamma']:
            mine = (np.asarray(table['K_factor']) == kf) & \
                (np.asarray(table['gamma_factor']) == gf)
            ok = np.asarray(table['status'])[mine] == 'ok'
            follow = np.asarray(table['following'], float)[mine]
            active = np.asarray(table['activity'], float)[mine]
            fell = np.asarray(table['fallback'], float)[mine]
            worst = float(follow.max()) if ok.all() else np.inf
            rows.append(dict(
                K_factor=kf, gamma_factor=gf, K=kf * rule.K,
                gamma=gf * kf ** 2 * rule.gamma, following=worst,
                activity=float(active.max()) if ok.all() else np.inf,
                fallback=float(fell.max()) if ok.all() else 1.0,
                feasible=bool(ok.all() and np.all(fell == 0)
                              and active.max() <= activity)))
    feasible = [r for r in rows if r['feasible']]
    if not feasible:
        calm = min(rows, key=lambda r: r['activity'])
        failed = np.asarray(table['status']) == 'failed'
        why = "" if not failed.any() else (
            f"; {int(failed.sum())} of {failed.size} runs failed, the first "
            f"(plant {int(np.asarray(table['plant'])[failed][0])}): "
            f"{np.asarray(table['reason'])[failed][0]}")
        raise ct.ControlArgument(
            f"activity: no candidate is feasible (each failed, fell back "
            f"or left the controls' region by more than {activity:g} "
            f"half-ranges); the least active, K x {calm['K_factor']:g} and "
            f"gamma x {calm['gamma_factor']:g}, reached {calm['activity']:.3g}"
            f" with a worst following error of {calm['following']:.3g}{why}")
    # the smallest worst-case error; among equals, the nearest the rule
    best = min(feasible, key=lambda r: (
        r['following'], abs(np.log(r['K_factor'])) +
        abs(np.log(r['gamma_factor']))))
    return Tuning(best['K'], best['gamma'], best['K_factor'],
                  best['gamma_factor'], _frame(rows), result,
                  build.loop(best['K_factor'], best['gamma_factor'], 0))


def _frame(rows):
    try:
        import pandas
    except ImportError:         # pragma: no cover - depends on the machine
        return {key: np.array([r[key] for r in rows]) for key in rows[0]}
    return pandas.DataFrame(rows)
