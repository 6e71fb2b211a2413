"""Sweeps give the same table on every executor and record failures."""

from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest
from scipy import stats
import control as ct

import neuroadapt_ctrl as nac
from neuroadapt_ctrl.systems import van_der_pol

TIMEPTS = np.linspace(0, 3, 31)
METRICS = {'final': nac.final_error, 'peak_u': nac.peak_control,
           'weights': nac.max_weight_norm}


def small_sweep(executor=None):
    # a grid over the iteration limit (1 cannot converge: a failure), two
    # random initial states per grid point
    return nac.sweep(
        van_der_pol.scenario,
        {'maxiter': [1, 100], 'tol': [1e-12], 'x1': stats.uniform(0.5, 1.0),
         'x2': lambda rng: rng.normal()},
        METRICS, TIMEPTS, runs=2, seed=7, executor=executor, keep=['x[0]'])


@pytest.fixture(scope='module')
def serial():
    return small_sweep()


def test_failures_are_recorded_and_the_sweep_goes_on(serial):
    table = serial.table
    assert list(table['status']) == ['failed', 'failed', 'ok', 'ok']
    assert all('ControlSolveError' in r and 'did not converge' in r
               for r in table['reason'][:2])
    assert np.all(np.isnan(table['final'][:2]))
    assert np.all(np.isfinite(table['final'][2:]))
    assert np.all(np.isnan(serial.histories['x[0]'][:2]))
    np.testing.assert_allclose(serial.histories['x[0]'][2:, 0],
                               table['x1'][2:])


def test_same_seed_same_draws_whatever_the_grid(serial):
    # draws come from per-run seeds spawned from the sweep's seed
    again = small_sweep()
    np.testing.assert_array_equal(again.table['x1'], serial.table['x1'])
    assert len(set(serial.table['x1'])) == 4


def test_process_pool_and_dask_give_identical_tables(serial):
    distributed = pytest.importorskip('dask.distributed')
    with ProcessPoolExecutor(max_workers=2) as pool:
        pooled = small_sweep(pool)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1,
                                  processes=True, dashboard_address=None) \
            as cluster, distributed.Client(cluster) as client:
        on_dask = small_sweep(client)
    for other in (pooled, on_dask):
        assert other.table.equals(serial.table)
        np.testing.assert_array_equal(other.histories['x[0]'],
                                      serial.histories['x[0]'])


@pytest.mark.parametrize("kwargs, match", [
    (dict(parameters={'a': 3.0}), r"parameters\['a'\]: expected a non-empty"),
    (dict(parameters={'x1': stats.norm()}), "runs: expected the number of"),
    (dict(parameters={'x1': stats.norm()}, runs=0), "runs: expected a positive"),
    (dict(executor=3), "executor: expected an object with submit"),
    (dict(metrics=[nac.final_error]), "metrics: expected a dict"),
])
def test_sweep_bad_arguments(kwargs, match):
    args = dict(build=van_der_pol.scenario, parameters={'a': [1.0]},
                metrics=METRICS, timepts=TIMEPTS)
    args.update(kwargs)
    with pytest.raises(ct.ControlArgument, match=match):
        nac.sweep(**args)


def test_plots(serial):
    ax = nac.plot_envelope(serial, 'x[0]')
    assert ax.get_xlabel() == 'time (s)'
    fig = nac.plot_metric_distributions(serial, ['final', 'weights'])
    assert len(fig.axes) == 2


def test_pendulum_sweep_example_runs(tmp_path, capsys):
    import pathlib
    import runpy
    script = pathlib.Path(__file__).parents[1] / 'examples' / 'sweep_pendulum.py'
    module = runpy.run_path(str(script), run_name='test')
    result, _ = module['main'](runs=3, workers=1, executor='serial',
                               outdir=tmp_path)
    assert list(result.table['status']) == ['ok'] * 3
    assert result.table['tracking_last_period'].max() < 0.05
    assert '3 pendulum runs on serial' in capsys.readouterr().out
    for name in ('sweep_envelope', 'sweep_metrics'):
        assert (tmp_path / f'{name}.png').stat().st_size > 10000
