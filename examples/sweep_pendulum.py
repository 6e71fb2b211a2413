"""Monte Carlo sweep of the pendulum: Delta a_i, Km and the initial state.

Draws Delta a_i / a_i ~ U(-0.4, 0.4), Km ~ U(0, 1) and x1(0), x3(0) ~
U(-0.2, 0.2), runs the adaptive loop (fused, default integrator, 30 s) on
the executor chosen, and draws the envelope of x1 and the tracking error
and the distribution of each metric.

    python examples/sweep_pendulum.py [--runs 1000] [--workers 2]
        [--executor process|dask|serial] [--outdir figures]
"""

import argparse
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import matplotlib
matplotlib.use('Agg')
import matplotlib.pyplot as plt     # noqa: E402
from scipy import stats             # noqa: E402

import neuroadapt_ctrl as nac       # noqa: E402
from neuroadapt_ctrl.systems import double_pendulum     # noqa: E402

PARAMETERS = {'delta': stats.uniform(-0.4, 0.8), 'Km': stats.uniform(0.0, 1.0),
              'x1': stats.uniform(-0.2, 0.4), 'x3': stats.uniform(-0.2, 0.4)}
METRICS = {'tracking_last_period': nac.tracking_error(double_pendulum.PERIOD),
           'peak_control': nac.peak_control,
           'max_weight_norm': nac.max_weight_norm}
TIMEPTS = np.linspace(0, double_pendulum.TFINAL, 301)


def run(runs, executor=None, progress=True, seed=0):
    return nac.sweep(double_pendulum.scenario, PARAMETERS, METRICS, TIMEPTS,
                     runs=runs, seed=seed, executor=executor,
                     keep=['x[0]', 'r[0]'], progress=progress)


def figures(result):
    figs = {}
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(8, 5.5))
    reference = np.nanmedian(result.histories['r[0]'], axis=0)
    nac.plot_envelope(result, 'x[0]', ax=axes[0], reference=reference)
    axes[0].legend(fontsize=8)
    axes[0].set_title(f'pendulum, {len(result.table)} runs')
    error = result.histories['x[0]'] - result.histories['r[0]']
    axes[1].fill_between(result.timepts, np.nanmin(error, axis=0),
                         np.nanmax(error, axis=0), alpha=0.3)
    axes[1].plot(result.timepts, np.nanmedian(error, axis=0))
    axes[1].set_ylabel('$x_1 - R$')
    axes[1].set_xlabel('time (s)')
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    figs['sweep_envelope'] = fig
    figs['sweep_metrics'] = nac.plot_metric_distributions(
        result, list(METRICS))
    return figs


def main(runs=1000, workers=2, executor='process', outdir='figures'):
    start = time.perf_counter()
    if executor == 'serial':
        result = run(runs)
    elif executor == 'process':
        with ProcessPoolExecutor(max_workers=workers) as pool:
            result = run(runs, pool)
    else:
        from dask.distributed import Client, LocalCluster
        with LocalCluster(n_workers=workers, threads_per_worker=1,
                          dashboard_address=None) as cluster, \
                Client(cluster) as client:
            result = run(runs, client)
    seconds = time.perf_counter() - start
    table = result.table
    ok = table['status'] == 'ok'
    print(f"{runs} pendulum runs on {executor} x {workers}: {seconds:.0f} s "
          f"({seconds / runs:.2f} s per run); {int(ok.sum())} ok, "
          f"{int((~ok).sum())} failed")
    for name in METRICS:
        values = table[name][ok]
        print(f"  {name:22s} median {np.median(values):.4g}  95 % "
              f"{np.percentile(values, 95):.4g}  max {values.max():.4g}")
    worst = table.loc[table['tracking_last_period'].idxmax()]
    print(f"  worst tracking: delta {worst['delta']:+.2f}, Km "
          f"{worst['Km']:.2f}, x1(0) {worst['x1']:+.2f}, x3(0) "
          f"{worst['x3']:+.2f}")
    for reason in table['reason'][~ok][:5]:
        print(f"  failed: {reason[:120]}")
    nac.save_figures(figures(result), outdir)
    return result, seconds


if __name__ == '__main__':
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--runs', type=int, default=1000)
    parser.add_argument('--workers', type=int, default=2)
    parser.add_argument('--executor', default='process',
                        choices=['serial', 'process', 'dask'])
    parser.add_argument('--outdir', default='figures')
    args = parser.parse_args()
    main(args.runs, args.workers, args.executor, args.outdir)
