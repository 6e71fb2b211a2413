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
        {'maxiter': [1, 100], 'tol': [1e-12], 'on_failure': ['raise'],
         'x1': stats.uniform(0.5, 1.0),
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


def test_batches_change_nothing(serial):
    pooled = nac.sweep(
        van_der_pol.scenario,
        {'maxiter': [1, 100], 'tol': [1e-12], 'on_failure': ['raise'],
         'x1': stats.uniform(0.5, 1.0), 'x2': lambda rng: rng.normal()},
        METRICS, TIMEPTS, runs=2, seed=7, keep=['x[0]'], batch=1)
    assert pooled.table.equals(serial.table)


_SHARED = {}


def shared_scenario(a, x1):
    """Runs differing in a param only: one loop, the case's params."""
    if 'loop' not in _SHARED:
        _SHARED['loop'] = van_der_pol.paper_example(tfinal=3.0).loop
    loop = _SHARED['loop']
    from neuroadapt_ctrl.systems import Case
    return Case(loop.sys, loop.initial_state([x1, 0.0]),
                params={'plant.a': a})


def fresh_scenario(a, x1):
    """The paper's loop built anew on a plant of parameter `a` (the
    nominal model keeps the paper's)."""
    from neuroadapt_ctrl.systems import Case
    vdp = van_der_pol
    model = vdp.create_nominal_model()
    loop = nac.create_adaptive_loop(
        vdp.create_plant(a), model, vdp.create_nominal_controller(model),
        vdp.create_networks(), split=vdp.create_split(model), K=1.0,
        gamma=10.0, sigma=1e-6, name='adaptive')
    return Case(loop.sys, loop.initial_state([x1, 0.0]))


def test_a_case_params_run_a_shared_loop_as_a_fresh_one():
    # the Python path: what is tested is where the params go, not speed
    grid = {'a': [0.6, 1.4], 'x1': [0.5, 1.0]}
    kwargs = dict(simulate_kwargs={'compiled': False})
    shared = nac.sweep(shared_scenario, grid, METRICS, TIMEPTS, **kwargs)
    fresh = nac.sweep(fresh_scenario, grid, METRICS, TIMEPTS, **kwargs)
    assert list(shared.table['status']) == ['ok'] * 4
    for name in METRICS:
        np.testing.assert_allclose(shared.table[name], fresh.table[name],
                                   rtol=1e-12)
    # and the param mattered
    assert len(set(np.round(shared.table['final'], 12))) == 4


def test_a_case_takes_a_dict_of_params_only():
    from neuroadapt_ctrl.systems import Case
    loop = van_der_pol.paper_example(tfinal=1.0).loop
    with pytest.raises(ct.ControlArgument, match="params: expected a dict"):
        Case(loop.sys, loop.initial_state([0.0, 0.0]), params=[1.0])


@pytest.mark.parametrize("params, match", [
    ({'plant.aa': 1.0}, r"params: 'plant.aa' is no parameter of plant; it "
                        r"declares \['a'\]"),
    ({'plnt.a': 1.0}, r"params: 'plnt.a' names no block of the loop: 'plnt' "
                      r"is not one of \['adaptive_law'"),
])
def test_a_case_refuses_a_params_key_no_run_could_use(params, match):
    # at construction, not as one failed row per run of a sweep
    from neuroadapt_ctrl.systems import Case
    loop = van_der_pol.paper_example(tfinal=1.0).loop
    with pytest.raises(ct.ControlArgument, match=match):
        Case(loop.sys, loop.initial_state([0.0, 0.0]), params=params)
    assert Case(loop.sys, loop.initial_state([0.0, 0.0]),
                params={'plant.a': 1.0}).params == {'plant.a': 1.0}


@pytest.mark.parametrize("kwargs, match", [
    (dict(batch=0), "batch: expected a positive"),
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


@pytest.mark.parametrize("kwargs, match", [
    (dict(keep=['x0']), r"keep: no signal 'x0' in a run's response; its "
                        r"outputs are \['x\[0\]'"),
    (dict(simulate_kwargs={'params': {'plant.aa': 1.0}}),
     r"simulate_kwargs\['params'\]: 'plant.aa' is no parameter of plant"),
    (dict(simulate_kwargs={'params': 'a'}),
     r"simulate_kwargs\['params'\]: expected a dict of parameter values"),
    (dict(simulate_kwargs={'method': 'bogus'}),
     r"simulate_kwargs\['method'\]: expected 'RK4', one of"),
    (dict(simulate_kwargs={'compiled': 'yes'}),
     r"simulate_kwargs\['compiled'\]: expected None, True or False"),
])
def test_a_mistake_every_run_would_repeat_raises_from_the_first(kwargs,
                                                                match):
    # not one failed row per run
    with pytest.raises(ct.ControlArgument, match=match):
        nac.sweep(van_der_pol.scenario, {'a': [0.5, 1.0]}, METRICS, TIMEPTS,
                  **kwargs)


def test_a_process_pool_refuses_a_lambda_build_in_our_words():
    with ProcessPoolExecutor(max_workers=1) as pool:
        with pytest.raises(ct.ControlArgument,
                           match=r"build: a process pool sends it to its "
                                 r"workers by pickle, which fails for "
                                 r"<function .*<lambda>.*define it at module "
                                 r"level"):
            nac.sweep(lambda a: van_der_pol.scenario(a=a), {'a': [1.0]},
                      METRICS, TIMEPTS, executor=pool)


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


def test_a_time_major_response_reads_as_the_signal_major_one():
    # transpose=True makes python-control's outputs (time, signal): the
    # helpers read the arrays it keeps, so every result is the same
    ex = van_der_pol.paper_example(tfinal=0.2, npoints=21)
    X0 = ex.adaptive.X0
    plain = ct.input_output_response(ex.loop.sys, ex.timepts, 0, X0)
    for resp in (ct.input_output_response(ex.loop.sys, ex.timepts, 0, X0,
                                          transpose=True),
                 nac.simulate(ex.loop.sys, ex.timepts, 0, X0,
                              transpose=True, method='RK45', compiled=False)):
        np.testing.assert_allclose(nac.signal(resp, 'x[0]'),
                                   nac.signal(plain, 'x[0]'), atol=1e-12)
        np.testing.assert_allclose(nac.signals(resp, 'xa'),
                                   nac.signals(plain, 'xa'), atol=1e-12)
        for metric in (nac.final_error, nac.peak_control,
                       nac.max_weight_norm):
            assert metric(resp, None) == pytest.approx(metric(plain, None),
                                                       abs=1e-12)
        for mine, theirs in zip(nac.weight_history(resp, ex.loop),
                                nac.weight_history(plain, ex.loop)):
            np.testing.assert_allclose(mine, theirs, atol=1e-12)
