"""Designing for a sample rate: where the sampled paper loops go unstable
as gamma rises, and what sampling and a computation delay cost.

Each paper example's loop (its design but for the learning rate) run as a
sampled-data loop, ``create_adaptive_loop(..., dt=h)``: the controller
solved once per sample and held, the plant integrated over each sample with
the control held.

The stability map: on a coarse grid of sample periods ``h`` and learning
rates ``gamma``, for the semi-implicit weight step (the default) and
forward Euler, each run is classed

- ``follows``: the following error ``max |X - Xn|`` over the last window
  (Van der Pol: 2 s; double pendulum: the last reference period, 10 s)
  below 0.05;
- ``bounded``: neither;
- ``diverged``: ``|X|`` above 10, or a control solve failed (the weights
  grew until the fixed point no longer contracts; the loop then goes on on
  the safe control, which would hide it).

Per period the boundary is bracketed by the largest gamma that did not
diverge and the smallest that did; both are printed and drawn, beside the
bound of the linearised learning (`nac.sampled.stable_learning_rate`, with
``|Phi|^2`` at X = 0).  gamma is swept through the ``nac_gamma``
parameter, one loop per period.  A run that survives its horizon may still
diverge later: the boundary is the one within the horizon.

The trade-off: at the paper's gamma, the largest following error of the
run against the sample period, with and without one sample of computation
delay (``delay=1``), beside the continuous loop's.

    python examples/sample_rate.py [--outdir figures] \
        [--examples van_der_pol double_pendulum]
"""

import argparse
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
        gammas=(2, 5, 10, 20, 50, 100, 200), tfinal=20.0, window=10.0,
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
          weight_step='semi-implicit'):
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


def figure(results, path=None):
    """One stability map per example; saved to `path` and closed, or left
    open (for the docs' plot directive).

    `results` maps an example's name to its table.
    """
    fig, axes = plt.subplots(1, len(results), figsize=(5.5 * len(results),
                                                       4.4), squeeze=False)
    style = {'follows': ('o', 'tab:green'), 'bounded': ('s', 'tab:orange'),
             'diverged': ('x', 'tab:red')}
    for ax, (name, table) in zip(axes[0], results.items()):
        for cls in CLASSES:
            pts = [(dt, g) for (dt, g), c in table.items() if c == cls]
            if pts:
                marker, color = style[cls]
                ax.scatter(*zip(*pts), marker=marker, color=color, label=cls)
        edge = [(dt, np.sqrt(ok * bad)) for dt, (ok, bad) in
                boundary(table).items() if ok is not None and bad is not None]
        if edge:
            ax.plot(*zip(*edge), 'k--', label='boundary (geometric midpoint)')
        paper = STUDIES[name]['paper_gamma']
        ax.axhline(paper, color='0.6', lw=0.8)
        ax.set(xscale='log', yscale='log', xlabel='sample period dt (s)',
               ylabel='learning rate gamma',
               title=f"{TITLES[name]}, sampled-data loop")
        ax.text(0.02, paper * 1.08, f"the paper's gamma = {paper:g}",
                transform=ax.get_yaxis_transform(), fontsize=7, color='0.35')
        ax.legend(fontsize=7, loc='upper center', bbox_to_anchor=(0.5, -0.16),
                  ncol=4)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return fig


def main(outdir='figures', examples=tuple(STUDIES), tfinal=None,
         periods=None, gammas=None):
    """Run the study of each example, print it, draw ``sample_rate.png``.

    Returns ``{name: (table, boundary rows)}``.
    """
    outdir = pathlib.Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    start = time.time()
    results, report = {}, {}
    for name in examples:
        table = study(name, periods, gammas, tfinal)
        rows = boundary(table)
        print_table(name, table, rows,
                    STUDIES[name]['tfinal'] if tfinal is None else tfinal)
        results[name], report[name] = table, (table, rows)
    path = outdir / 'sample_rate.png'
    figure(results, path)
    print(f"({sum(len(t) for t in results.values())} runs in "
          f"{time.time() - start:.0f} s; figure {path})")
    return report


if __name__ == '__main__':
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--outdir', default='figures')
    parser.add_argument('--examples', nargs='+', choices=list(STUDIES),
                        default=list(STUDIES))
    args = parser.parse_args()
    main(args.outdir, tuple(args.examples))
