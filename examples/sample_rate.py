"""Designing for a sample rate: where the sampled paper loops go unstable
as gamma rises, and what sampling and a computation delay cost.

Each paper example's loop (its design but for the learning rate) run as a
sampled-data loop, ``create_adaptive_loop(..., dt=h)``: the controller
solved once per sample and held, the plant integrated over each sample with
the control held.

The stability map: on a coarse grid of sample periods ``h`` and learning
rates ``gamma``, for the damped weight step (the default) and
forward Euler, each run is classed

- ``follows``: the following error ``max |X - Xn|`` over the last window
  (Van der Pol: 2 s; double pendulum: the last reference period, 10 s)
  below 0.05;
- ``bounded``: neither;
- ``diverged``: ``|X|`` above 10, or a control solve failed (the weights
  grew until the fixed point no longer contracts; the loop then goes on on
  the safe control, which would hide it).

Per period the boundary is bracketed by the largest gamma that did not
diverge and the smallest that did; both are printed and drawn.  (The
paper's loops keep ``C Us`` in the approximate system, where
`nac.stable_learning_rate`'s bound is not exact; they hold past it.)
gamma is swept through the ``nac_gamma``
parameter, one loop per period.  A run that survives its horizon may still
diverge later: the boundary is the one within the horizon.

The trade-off: at the paper's gamma, the largest following error of the
run against the sample period, with and without one sample of computation
delay (``delay=1``), beside the continuous loop's.

    python examples/sample_rate.py [--outdir figures] \
        [--examples van_der_pol double_pendulum]
"""

import argparse
import json
import pathlib
import time
import warnings

import numpy as np
import matplotlib
matplotlib.use('Agg')
import matplotlib.pyplot as plt     # noqa: E402
import control as ct                # noqa: E402

import neuroadapt_ctrl as nac       # noqa: E402
from neuroadapt_ctrl.systems import double_pendulum, van_der_pol   # noqa: E402

#: Per example: module, grid, horizon (s) and the window of the last check
STUDIES = {
    'van_der_pol': dict(
        module=van_der_pol, periods=(0.005, 0.01, 0.02, 0.05, 0.1, 0.2),
        gammas=(3, 10, 20, 50, 100, 200, 500, 1000), tfinal=10.0,
        window=2.0, paper_gamma=10.0),
    'double_pendulum': dict(
        module=double_pendulum, periods=(0.005, 0.01, 0.02, 0.05, 0.1),
        gammas=(2, 5, 10, 20, 50, 100, 200), tfinal=30.0, window=10.0,
        paper_gamma=20.0),
}
CLASSES = ('follows', 'bounded', 'diverged')
TITLES = {'van_der_pol': 'Van der Pol', 'double_pendulum': 'Double pendulum'}
TOLERANCE = 0.05        #: following error of a run that 'follows'


def classify(case, dt, gamma, tfinal, window):
    """The class of one run of `case` (a `Case` of a sampled loop)."""
    t = dt * np.arange(round(tfinal / dt) + 1)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter('ignore', RuntimeWarning)
            warnings.simplefilter('ignore', nac.FallbackWarning)
            resp = ct.input_output_response(case.sys, t, 0, case.X0,
                                            params={'nac_gamma': gamma})
    except nac.ControlSolveError:
        return 'diverged'
    x = nac.signals(resp, 'x')
    if not np.all(np.isfinite(x)) or np.abs(x).max() > 10 or \
            np.any(nac.signal(resp, 'solver_status') != 0):
        return 'diverged'
    late = t >= tfinal - window
    error = np.abs(x[:, late] - nac.signals(resp, 'xn')[:, late]).max()
    return 'follows' if error < TOLERANCE else 'bounded'


def study(name, periods=None, gammas=None, tfinal=None,
          weight_step='damped'):
    """The class of every (period, gamma) of example `name`."""
    spec = STUDIES[name]
    periods = spec['periods'] if periods is None else periods
    gammas = spec['gammas'] if gammas is None else gammas
    tfinal = spec['tfinal'] if tfinal is None else tfinal
    window = min(spec['window'], tfinal / 2)
    table = {}
    for dt in periods:
        with warnings.catch_warnings():     # the paper's gamma may be
            warnings.simplefilter('ignore', UserWarning)    # beyond the bound
            case = spec['module'].paper_example(
                dt=dt, weight_step=weight_step).adaptive
        for gamma in gammas:
            table[dt, gamma] = classify(case, dt, gamma, tfinal, window)
    return table


def boundary(table):
    """Per period: the largest gamma not diverged, the smallest diverged."""
    periods = sorted({dt for dt, _ in table})
    rows = {}
    for dt in periods:
        gammas = sorted(g for d, g in table if d == dt)
        ok = [g for g in gammas if table[dt, g] != 'diverged']
        bad = [g for g in gammas if table[dt, g] == 'diverged']
        rows[dt] = (max(ok) if ok else None, min(bad) if bad else None)
    return rows


def print_table(name, table, rows, tfinal):
    mark = {'follows': '.', 'bounded': 'o', 'diverged': 'X'}
    periods = sorted({dt for dt, _ in table})
    gammas = sorted({g for _, g in table})
    print(f"\n{name}, sampled ({tfinal:g} s runs): . follows, o bounded, "
          f"X diverged")
    print("   dt \\ gamma " + "".join(f"{g:>6}" for g in gammas)
          + "   holds up to   diverges from   gamma*dt at the edge")
    for dt in periods:
        ok, bad = rows[dt]
        edge = "" if ok is None or bad is None else \
            f"{ok * dt:.3g} .. {bad * dt:.3g}"
        print(f"{dt:>13}" + "".join(f"{mark[table[dt, g]]:>6}" for g in gammas)
              + f"   {str(ok):>11}   {str(bad):>13}   {edge}")


def fastest_pole(name):
    """The largest ``|lambda|`` of the example's continuous adaptive loop
    (the plant, the model, the following error and the learning),
    linearised at its initial state."""
    case = STUDIES[name]['module'].paper_example().adaptive
    return float(np.abs(np.linalg.eigvals(
        case.sys.linearize(case.X0, []).A)).max())


def following_error(case, t, step=None):
    """``max |X - Xn|`` over the run of `case` on `t` (RK4 at `step` for a
    continuous loop); infinite where the loop diverged."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter('ignore', nac.FallbackWarning)
            warnings.simplefilter('ignore', RuntimeWarning)
            resp = nac.simulate(case.sys, t, 0, case.X0, step=step) \
                if step is not None else \
                ct.input_output_response(case.sys, t, 0, case.X0)
    except nac.ControlSolveError:
        return np.inf
    error = np.abs(nac.signals(resp, 'x') - nac.signals(resp, 'xn')).max()
    return float(error) if np.isfinite(error) else np.inf


def tradeoff(name, periods=None, tfinal=None):
    """At the paper's gamma: ``{(dt, delay): following error}`` of the
    sampled loop, ``dt`` over `periods` and the period that samples at ten
    times the fastest pole (``2 pi / (10 |lambda|)``), and the continuous
    loop's error (``'continuous'``) and that period (``'ten_times'``)."""
    spec = STUDIES[name]
    tfinal = spec['tfinal'] if tfinal is None else tfinal
    ten_times = 2 * np.pi / (10 * fastest_pole(name))
    periods = sorted(set(spec['periods'] if periods is None else periods)
                     | {ten_times})
    out = {'ten_times': ten_times}
    fine = 0.001
    out['continuous'] = following_error(
        spec['module'].paper_example().adaptive,
        fine * np.arange(round(tfinal / fine) + 1), step=fine)
    for dt in periods:
        t = dt * np.arange(round(tfinal / dt) + 1)
        for delay in (0, 1):
            case = spec['module'].paper_example(dt=dt, delay=delay).adaptive
            out[dt, delay] = following_error(case, t)
    return out


def print_tradeoff(name, out):
    print(f"\n{name}, following error max |X - Xn| at the paper's gamma "
          f"(continuous: {out['continuous']:.3g}; ten times the fastest pole "
          f"is dt = {out['ten_times']:.3g})")
    print(f"{'dt':>10}{'no delay':>12}{'ratio':>8}{'delay 1':>12}"
          f"{'ratio':>8}")
    for dt in sorted(k[0] for k in out if isinstance(k, tuple) and k[1] == 0):
        e0, e1 = out[dt, 0], out[dt, 1]
        print(f"{dt:>10.4g}{e0:>12.3g}{e0 / out['continuous']:>8.2f}"
              f"{e1:>12.3g}{e1 / out['continuous']:>8.2f}")


def figure(results, path=None):
    """Per example, the stability map (the damped step's classes,
    both steps' measured boundaries) over the trade-off
    (the following error against the sample period, with and without the
    delay); saved to `path` and closed, or left open (for the docs' plot
    directive).  `results` maps an example's name to `run_example`'s dict.
    """
    fig, axes = plt.subplots(2, len(results), figsize=(5.5 * len(results),
                                                       8.4), squeeze=False)
    style = {'follows': ('o', 'tab:green'), 'bounded': ('s', 'tab:orange'),
             'diverged': ('x', 'tab:red')}
    for k, (name, result) in enumerate(results.items()):
        ax = axes[0, k]
        table = result['maps']['damped']
        for cls in CLASSES:
            pts = [(dt, g) for (dt, g), c in table.items() if c == cls]
            if pts:
                marker, color = style[cls]
                ax.scatter(*zip(*pts), marker=marker, color=color,
                           label=f"{cls} (damped step)")
        for step, line in (('damped', 'k'), ('euler', 'tab:purple')):
            edge = [(dt, np.sqrt(ok * bad)) for dt, (ok, bad) in
                    boundary(result['maps'][step]).items()
                    if ok is not None and bad is not None]
            if edge:
                ax.plot(*zip(*edge), '--', color=line,
                        label=f"{step} weight step: its edge")
        paper = STUDIES[name]['paper_gamma']
        ax.axhline(paper, color='0.6', lw=0.8)
        gammas = sorted({g for _, g in table})
        ax.set(xscale='log', yscale='log', xlabel='sample period dt (s)',
               ylabel='learning rate gamma',
               ylim=(gammas[0] / 2, gammas[-1] * 2),
               title=f"{TITLES[name]}: where the learning holds")
        ax.text(0.02, paper * 1.08, f"the paper's gamma = {paper:g}",
                transform=ax.get_yaxis_transform(), fontsize=7, color='0.35')
        ax.legend(fontsize=6, loc='upper right', ncol=2)
        ax = axes[1, k]
        trade = result['tradeoff']
        periods = sorted(p for p, d in trade if d == 0)
        for delay, marker in ((0, 'o-'), (1, 's-')):
            ax.plot(periods, [trade[p, delay] for p in periods], marker,
                    label='no delay' if delay == 0 else
                    'one sample of computation delay')
        ax.axhline(result['continuous'], color='k', lw=0.8,
                   label='continuous loop')
        ax.axvline(result['ten_times'], color='0.6', lw=0.8, ls='--',
                   label='10 x the fastest pole')
        ax.set(xscale='log', yscale='log', xlabel='sample period dt (s)',
               ylabel='max |X - Xn| over the run',
               title=f"{TITLES[name]}: the cost of sampling "
                     f"(gamma = {paper:g})")
        ax.legend(fontsize=7)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return fig


def run_example(name, tfinal=None, periods=None, gammas=None):
    """The maps of both weight steps and the trade-off."""
    maps = {step: study(name, periods, gammas, tfinal, step)
            for step in nac.sampled.WEIGHT_STEPS}
    trade = tradeoff(name, periods, tfinal)
    return dict(maps=maps, tradeoff={k: v for k, v in trade.items()
                          if isinstance(k, tuple)},
                continuous=trade['continuous'], ten_times=trade['ten_times'])


def save(results, path):
    """`results` as JSON (tuples of keys flattened), for the docs."""
    def keyed(mapping):
        return [[*k, v] if isinstance(k, tuple) else [k, v]
                for k, v in mapping.items()]
    json.dump({name: dict(
        maps={step: keyed(table) for step, table in r['maps'].items()},
        tradeoff=keyed(r['tradeoff']), continuous=r['continuous'],
        ten_times=r['ten_times']) for name, r in results.items()},
        open(path, 'w'), indent=1)


def load(path):
    """`save`'s results back."""
    raw = json.load(open(path))
    return {name: dict(
        maps={step: {(dt, g): c for dt, g, c in rows}
              for step, rows in r['maps'].items()},
        tradeoff={(dt, d): e for dt, d, e in r['tradeoff']},
        continuous=r['continuous'], ten_times=r['ten_times'])
        for name, r in raw.items()}


def main(outdir='figures', examples=tuple(STUDIES), tfinal=None,
         periods=None, gammas=None):
    """Run the study of each example, print it, draw ``sample_rate.png``
    and write ``sample_rate.json``.  Returns ``{name: run_example's}``."""
    outdir = pathlib.Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    start = time.time()
    results = {}
    for name in examples:
        result = results[name] = run_example(name, tfinal, periods, gammas)
        for step, table in result['maps'].items():
            print_table(f"{name} ({step} weight step)", table,
                        boundary(table),
                        STUDIES[name]['tfinal'] if tfinal is None else tfinal)
        print_tradeoff(name, dict(result['tradeoff'],
                                  continuous=result['continuous'],
                                  ten_times=result['ten_times']))
    save(results, outdir / 'sample_rate.json')
    path = outdir / 'sample_rate.png'
    figure(results, path)
    print(f"({time.time() - start:.0f} s; figure {path})")
    return results


if __name__ == '__main__':
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--outdir', default='figures')
    parser.add_argument('--examples', nargs='+', choices=list(STUDIES),
                        default=list(STUDIES))
    args = parser.parse_args()
    main(args.outdir, tuple(args.examples))
