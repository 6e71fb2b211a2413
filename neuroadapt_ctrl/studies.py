"""Robustness studies: many simulations over uncertain parameters.

`sweep` builds a scenario per parameter set, simulates it with `simulate`
(python-control's arguments and default integrator; the loop compiled
where it can be), computes the metrics asked for and returns one
table row per run, failures included (never dropped).  Runs go to any
executor with ``submit`` (serial by default, a `concurrent.futures`
process pool, a `dask.distributed` client); every run's random draws come
from its own seed, spawned from the sweep's, so the table is the same
whichever executor runs it.
"""

import inspect
import itertools
import warnings
from concurrent.futures import Future

import numpy as np
import control as ct

from .analysis import _response, _rows, _signals_of, signal, signals
from ._validation import _short, as_finite_array, callable_of, \
    check_block_params, flag, initial_state, instance_of, known_keys, \
    positive_float, positive_int

__all__ = ['sweep', 'SweepResult', 'final_error', 'peak_control',
           'max_weight_norm', 'tracking_error', 'plot_envelope',
           'plot_metric_distributions']


class SerialExecutor:
    """Runs each task at once in this process (the default executor)."""

    def submit(self, fun, *args):
        future = Future()
        future.set_result(fun(*args))
        return future


class SweepResult:
    """A sweep's table and the histories it kept.

    Parameters
    ----------
    table : pandas.DataFrame or numpy structured array
        One row per run: ``run``, the parameters, the metrics (NaN where
        the run failed), ``status`` (``'ok'`` or ``'failed'``) and
        ``reason``.
    timepts : ndarray
        The common time grid.
    histories : dict of str to ndarray
        Signal name to an array ``(runs, ntimes)`` (NaN for failed runs).

    Examples
    --------
    >>> import numpy as np
    >>> from neuroadapt_ctrl.studies import SweepResult
    >>> result = SweepResult({'run': [0]}, np.zeros(2), {})
    >>> result.timepts.size
    2
    """

    def __init__(self, table, timepts, histories):
        self.table = table
        self.timepts = timepts
        self.histories = histories


def _cases(parameters, runs, seed):
    """Parameter sets: the grid of sequences, times `runs` random draws."""
    grid = {k: v for k, v in parameters.items()
            if not (callable(v) or hasattr(v, 'rvs'))}
    random = {k: v for k, v in parameters.items() if k not in grid}
    for name, values in grid.items():
        try:
            ndim = np.ndim(values)
        except ValueError:          # ragged nesting
            ndim = None
        if isinstance(values, (str, bytes, dict)) or ndim != 1 \
                or len(values) == 0:
            raise ct.ControlArgument(
                f"parameters[{name!r}]: expected a non-empty sequence of "
                f"values, a scipy.stats distribution or a callable of a "
                f"numpy Generator, got {_short(values)}")
    if random and runs is None:
        raise ct.ControlArgument(
            f"runs: expected the number of random draws for "
            f"{sorted(random)}, got None")
    draws = 1 if runs is None else positive_int(runs, 'runs')
    if runs is not None and not random:
        # the same grid point run `runs` times over: never what was meant
        raise ct.ControlArgument(
            f"runs: {draws} random draws per grid point, but no parameter "
            f"is random ({sorted(grid)} are grids of values, each point run "
            f"once)")
    combos = list(itertools.product(*grid.values())) if grid else [()]
    seeds = np.random.SeedSequence(seed).spawn(len(combos) * draws)
    cases = []
    for (combo, _), child in zip(itertools.product(combos, range(draws)),
                                 seeds):
        values = dict(zip(grid, combo))
        rng = np.random.default_rng(child)
        for name, dist in random.items():
            try:
                values[name] = float(dist.rvs(random_state=rng)) \
                    if hasattr(dist, 'rvs') else dist(rng)
            except Exception as exc:
                raise ct.ControlArgument(
                    f"parameters[{name!r}]: drawing a value failed "
                    f"({type(exc).__name__}: {exc}); expected a scipy.stats "
                    f"frozen distribution or a callable of a numpy "
                    f"Generator") from exc
        cases.append(values)
    return cases


#: Columns of the sweep table besides the parameters and the metrics
_OWN_COLUMNS = ('run', 'status', 'reason')
#: The metric factories of this module (to call, not to pass as metrics)
_FACTORIES = {}


def _check_seed(seed):
    if seed is None or isinstance(seed, np.random.SeedSequence):
        return seed
    if isinstance(seed, (bool, np.bool_)) or \
            not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ct.ControlArgument(
            f"seed: expected a non-negative integer (or None for fresh "
            f"entropy), got {_short(seed)}")
    return int(seed)


def _check_timepts(timepts):
    times = as_finite_array(timepts, 'timepts')
    if times.ndim != 1 or times.size < 2 or np.any(np.diff(times) <= 0):
        raise ct.ControlArgument(
            f"timepts: expected at least 2 increasing finite times, got "
            f"{_short(timepts)}")
    return times


def _check_build(build, names):
    """`build` must take every parameter name and need no other."""
    if not callable(build):
        raise ct.ControlArgument(
            f"build: expected a callable returning a case, got {_short(build)}")
    try:
        signature = inspect.signature(build)
    except (TypeError, ValueError):     # builtins: nothing to check
        return
    accepted = [p.name for p in signature.parameters.values()
                if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
    takes_any = any(p.kind is p.VAR_KEYWORD
                    for p in signature.parameters.values())
    unknown = [name for name in names if name not in accepted]
    if unknown and not takes_any:
        raise ct.ControlArgument(
            f"parameters: unknown name {unknown[0]!r} for build "
            f"{getattr(build, '__name__', '')}(); it takes {accepted}")
    missing = [p.name for p in signature.parameters.values()
               if p.default is p.empty and p.name not in names
               and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
    if missing:
        raise ct.ControlArgument(
            f"parameters: build {getattr(build, '__name__', '')}() needs "
            f"{missing[0]!r}, which has no default and is not swept")


def _check_metrics(metrics, names):
    if not isinstance(metrics, dict):
        raise ct.ControlArgument(
            f"metrics: expected a dict of name to metric(resp, case), got "
            f"{_short(metrics)}")
    for name, fun in metrics.items():
        if not isinstance(name, str):
            raise ct.ControlArgument(
                f"metrics: expected str names, got {name!r}")
        if name in _OWN_COLUMNS or name in names:
            raise ct.ControlArgument(
                f"metrics[{name!r}]: the name is taken by "
                f"{'a parameter' if name in names else 'the table'}; "
                f"expected a name not in {sorted(set(_OWN_COLUMNS) | set(names))}")
        factory = _FACTORIES.get(id(fun))
        if factory is fun:
            raise ct.ControlArgument(
                f"metrics[{name!r}]: {fun.__name__} makes a metric; expected "
                f"the metric itself, e.g. {fun.__name__}(period) (call it)")
        callable_of(fun, f"metrics[{name!r}]", 'metric(resp, case)')


#: Keywords of ct.input_output_response that a sweep sets itself
_SET_BY_SWEEP = ('sys', 'timepts', 'T', 'inputs', 'U', 'u', 'initial_state',
                 'X0', 'x0')


def _simulate_keywords():
    from control import timeresp
    names = set(inspect.signature(ct.input_output_response).parameters)
    for key, (aliases, legacy) in timeresp._timeresp_aliases.items():
        if key in names:
            names.update(aliases, legacy)
    names.update(('solve_ivp_method', 'method', 'compiled', 'step'))
    return names - {'kwargs'} - set(_SET_BY_SWEEP)


def _check_simulate_kwargs(simulate_kwargs):
    if simulate_kwargs is None:
        return {}
    if not isinstance(simulate_kwargs, dict):
        raise ct.ControlArgument(
            f"simulate_kwargs: expected a dict of keywords for "
            f"ct.input_output_response, got {_short(simulate_kwargs)}")
    for key in simulate_kwargs:
        if key in _SET_BY_SWEEP:
            raise ct.ControlArgument(
                f"simulate_kwargs: {key!r} is set by the sweep (timepts, "
                f"no inputs, case.X0); expected other keywords")
    given = simulate_kwargs.get('params')
    if given is not None and not isinstance(given, dict):
        raise ct.ControlArgument(
            f"simulate_kwargs['params']: expected a dict of parameter "
            f"values, got {_short(given)}")
    try:
        known = _simulate_keywords()
    except Exception:                   # pragma: no cover - other versions
        return dict(simulate_kwargs)
    # the keywords of ct.input_output_response
    return known_keys(simulate_kwargs, 'simulate_kwargs', known,
                      what='keyword')


def _check_executor(executor):
    if executor is None:
        return SerialExecutor()
    if isinstance(executor, type):
        raise ct.ControlArgument(
            f"executor: expected an executor object, got the class "
            f"{executor.__name__} (create one: {executor.__name__}(...))")
    if not callable(getattr(executor, 'submit', None)):
        raise ct.ControlArgument(
            f"executor: expected an object with submit (concurrent.futures "
            f"or dask.distributed), got {_short(executor)}")
    return executor


def _check_keep(keep):
    if isinstance(keep, str):
        return (keep,)              # one signal name, not its characters
    try:
        names = tuple(keep)
    except TypeError:
        raise ct.ControlArgument(
            f"keep: expected a signal name or a sequence of them, got "
            f"{_short(keep)}") from None
    for name in names:
        if not isinstance(name, str) or not name:
            raise ct.ControlArgument(
                f"keep: expected signal names (str), got {_short(keep)}")
    return tuple(dict.fromkeys(names))


def _metric_value(name, fun, resp, case):
    value = fun(resp, case)
    if callable(value):
        raise ct.ControlArgument(
            f"metrics[{name!r}]: returned a callable, not a number; pass "
            f"the metric (the factory called), not the factory")
    arr = np.asarray(value)
    if arr.size != 1 or arr.dtype.kind not in 'iuf':
        raise ct.ControlArgument(
            f"metrics[{name!r}]: expected a number, got {_short(value)}")
    if not np.isfinite(arr.reshape(())):    # would read as an ordinary value
        raise ct.ControlArgument(
            f"metrics[{name!r}]: returned {float(arr.reshape(()))}, expected "
            f"a finite number (a metric of signals the response lacks, of an "
            f"empty window, or of a run that went non-finite?)")
    return float(arr.reshape(()))


class _SweepArgumentError(ct.ControlArgument):
    """A mistake in the sweep's own arguments (``keep``,
    ``simulate_kwargs``) that every run would repeat: raised from the first
    run, not recorded as a failure of each."""


def _check_picklable(executor, build, what):
    """A process pool sends `build` to its workers by pickle: a lambda or a
    closure fails there with pickle's words; say it here, with ours."""
    from concurrent.futures import ProcessPoolExecutor
    if not isinstance(executor, ProcessPoolExecutor):
        return
    import pickle
    try:
        pickle.dumps(build)
    except Exception as exc:        # noqa: BLE001 - pickle raises several
        raise ct.ControlArgument(
            f"{what}: a process pool sends it to its workers by pickle, "
            f"which fails for {_short(build)} ({type(exc).__name__}: {exc}); "
            f"define it at module level (or run serially, or on dask, "
            f"which takes closures)") from None


def _simulation(sys, timepts, X0, params, simulate_kwargs, quiet, U=0.0):
    """The run's response: `simulate` (compiled where the loop can be) with
    python-control's default integrator unless one is given (a sampled
    loop steps at its period); with the case's `params` (None: the
    system's own)."""
    from .compiled import CompiledPathWarning
    from .simulate import simulate
    given = simulate_kwargs.get('params')
    if given and isinstance(given, dict) and isinstance(
            sys, ct.InterconnectedSystem):
        try:
            check_block_params(given, sys.syslist)
        except ct.ControlArgument as exc:
            detail = str(exc).removeprefix('params: ')
            raise _SweepArgumentError(
                f"simulate_kwargs['params']: {detail}") from None
    if params is not None:      # the case's, over any in simulate_kwargs
        simulate_kwargs = dict(simulate_kwargs, params={
            **(given or {}), **params})
    if not isinstance(sys, ct.NonlinearIOSystem):
        return ct.input_output_response(sys, timepts, U, X0,
                                        **simulate_kwargs)
    options = dict(simulate_kwargs)
    if sys.isctime() and 'solve_ivp_method' not in options and \
            'method' not in options:
        options['method'] = 'RK45'      # python-control's default
    with warnings.catch_warnings():
        if quiet:       # the first run, in the caller's process, said it
            warnings.simplefilter('ignore', CompiledPathWarning)
        try:
            return simulate(sys, timepts, U, X0, **options)
        except ct.ControlArgument as exc:
            # a keyword of the sweep's own that simulate refuses: every run
            # would (a run's params, merged in, are the run's own)
            key = str(exc).split(':', 1)[0]
            if key in simulate_kwargs and key != 'params':
                raise _SweepArgumentError(
                    f"simulate_kwargs[{key!r}]: "
                    f"{str(exc).split(':', 1)[1].strip()}") from None
            raise


def _run_one(build, params, timepts, metrics, keep, simulate_kwargs,
             quiet=True):
    """One run: never raises; a failure becomes a row with its reason
    (but for a mistake in the sweep's own arguments, which the first run,
    not `quiet`, raises)."""
    record = {'params': params, 'metrics': {}, 'histories': {},
              'status': 'ok', 'reason': ''}
    try:
        case = build(**params)
        if not (hasattr(case, 'sys') and hasattr(case, 'X0')):
            raise ct.ControlArgument(
                f"build: expected a case with sys and X0 (a Case), got "
                f"{_short(case)}")
        X0 = initial_state(case.X0, 'case.X0', case.sys)
        inputs = getattr(case.sys, 'input_labels', None)
        U = getattr(case, 'U', None)
        if inputs and U is None:    # held at 0 they would mean nothing
            raise _SweepArgumentError(
                f"build: the case's system {getattr(case.sys, 'name', '')!r} "
                f"has inputs {_short(list(inputs))} and the case no U to "
                f"drive them (they would be held at 0); expected a case "
                f"with U (the inputs over timepts), or a system without "
                f"inputs (a reference block for a desired trajectory, as "
                f"paper_example's cases)")
        case_params = getattr(case, 'params', None)
        if case_params is not None and not isinstance(case_params, dict):
            raise ct.ControlArgument(
                f"build: expected the case's params to be a dict or None, "
                f"got {_short(case_params)}")
        resp = _simulation(case.sys, timepts, X0, case_params,
                           simulate_kwargs, quiet, 0.0 if U is None else U)
        for name, fun in metrics.items():
            record['metrics'][name] = _metric_value(name, fun, resp, case)
        for name in keep:
            try:
                record['histories'][name] = signal(resp, name)
            except ct.ControlArgument:
                raise _SweepArgumentError(
                    f"keep: no signal {name!r} in a run's response; its "
                    f"outputs are {_short(list(resp.output_labels))}") \
                    from None
    except Exception as exc:      # recorded, not dropped: the sweep goes on
        if isinstance(exc, _SweepArgumentError) and not quiet:
            # the first run: every run would fail the same way
            raise ct.ControlArgument(str(exc)) from None
        record['status'] = 'failed'
        record['reason'] = f"{type(exc).__name__}: {exc}"[:300]
    return record


def _run_batch(build, cases, timepts, metrics, keep, simulate_kwargs):
    """`_run_one` of each case, in order: one task of an executor."""
    return [_run_one(build, params, timepts, metrics, keep, simulate_kwargs)
            for params in cases]


def sweep(build, parameters, metrics, timepts, runs=None, seed=0,
          executor=None, keep=(), progress=False, simulate_kwargs=None,
          batch=16):
    """Simulate a scenario over a grid or distribution of parameters.

    Parameters
    ----------
    build : callable
        ``build(**params)`` returns an object with ``sys`` and ``X0``,
        such as a paper example's ``Case``, and optionally ``params``, the
        values to simulate with (so that runs differing only in parameters
        can share one system), and ``U``, the system's inputs over
        `timepts` (required when it has inputs).  For a process pool it
        must be picklable (a module-level function); dask also takes
        closures.
    parameters : dict
        Name to a sequence of values (a grid: the sweep runs the Cartesian
        product), a scipy.stats frozen distribution, or a callable of a
        numpy ``Generator`` (random: ``runs`` draws per grid point).
    metrics : dict
        Name to ``metric(resp, case) -> float`` (see `final_error`,
        `peak_control`, `max_weight_norm`, `tracking_error`).
    timepts : array_like
        Time grid of every simulation: at least 2 increasing finite times.
    runs : int, optional
        Random draws per grid point (required with random parameters).
    seed : int or None
        Seed of the whole sweep (non-negative); each run gets its own
        spawned seed.  None draws fresh entropy (not reproducible).
    executor : object with ``submit``, optional
        ``concurrent.futures.ProcessPoolExecutor``, a
        ``dask.distributed.Client``, ...; serial in this process if None.
    keep : str or sequence of str
        Signals whose histories to keep (for `plot_envelope`); a single
        str is one signal name.
    progress : bool
        Show a tqdm progress bar (if tqdm is installed).
    simulate_kwargs : dict, optional
        Keywords of `ct.input_output_response` (``solve_ivp_method``,
        ``solve_ivp_kwargs``, ``params``, ...), and ``method``,
        ``compiled`` and ``step`` of `simulate`, which runs each case
        (python-control for a sampled loop).  The default integrator is
        python-control's, RK45, which runs compiled whole where the loop
        compiles (scipy's steps; ``solve_ivp_method=nac.RK4`` for the
        paper's fixed step).  A case's ``params`` are merged over these
        ``params``.  The first run is done here before the others go to
        the executor, so a compiled loop compiles once and the workers
        load it from the disk cache (see `simulate`).
    batch : int
        Runs per task sent to the executor (positive): fewer, larger
        tasks cost less to send and collect.  The table does not depend on
        it.

    Returns
    -------
    SweepResult

    Raises
    ------
    ControlArgument
        For a bad argument, before any run: names unknown to `build`,
        a metric factory passed uncalled, bad `timepts`, `runs`, `seed`,
        `executor`, `keep` or `simulate_kwargs` (see the failure modes).

    Warns
    -----
    RuntimeWarning
        When every run failed, with the first run's reason.

    Examples
    --------
    >>> import numpy as np
    >>> import neuroadapt_ctrl as nac
    >>> from neuroadapt_ctrl.systems import van_der_pol
    >>> def scenario(a):
    ...     return van_der_pol.paper_example(a=a).adaptive
    >>> result = nac.sweep(scenario, {'a': [0.5, 1.0]},
    ...                    {'final': nac.final_error}, np.linspace(0, 5, 51))
    >>> list(result.table['status'])
    ['ok', 'ok']
    """
    if not isinstance(parameters, dict):
        raise ct.ControlArgument(
            f"parameters: expected a dict of name to values, distribution or "
            f"callable, got {_short(parameters)}")
    for name in parameters:
        if not isinstance(name, str) or not name.isidentifier():
            raise ct.ControlArgument(
                f"parameters: expected keyword names (str), got {name!r}")
        if name in _OWN_COLUMNS:
            raise ct.ControlArgument(
                f"parameters: {name!r} is a column of the table; expected "
                f"a name not in {list(_OWN_COLUMNS)}")
    _check_build(build, list(parameters))
    _check_metrics(metrics, list(parameters))
    timepts = _check_timepts(timepts)
    keep = _check_keep(keep)
    seed = _check_seed(seed)
    progress = flag(progress, 'progress')
    kwargs = _check_simulate_kwargs(simulate_kwargs)
    executor = _check_executor(executor)
    _check_picklable(executor, build, 'build')
    for name, metric in metrics.items():
        _check_picklable(executor, metric, f"metrics[{name!r}]")
    batch = positive_int(batch, 'batch')
    cases = _cases(dict(parameters), runs, seed)
    # the first run here: it compiles the loop once (workers then load it
    # from the disk cache) and gives any notice once
    first = [_run_one(build, cases[0], timepts, metrics, keep, kwargs,
                      quiet=False)] if cases else []
    rest = cases[1:]
    futures = [executor.submit(_run_batch, build, rest[k:k + batch], timepts,
                               metrics, keep, kwargs)
               for k in range(0, len(rest), batch)]
    bar = None
    if progress:
        try:
            from tqdm import tqdm
            bar = tqdm(total=len(rest), desc='sweep', unit='run')
        except ImportError:     # pragma: no cover
            pass
    records = list(first)
    for future in futures:
        done = future.result()
        records.extend(done)
        if bar is not None:
            bar.update(len(done))
    if bar is not None:
        bar.close()
    if all(r['status'] == 'failed' for r in records):
        warnings.warn(
            f"sweep: all {len(records)} runs failed; the first: "
            f"{records[0]['reason']}", RuntimeWarning, stacklevel=2)
    return SweepResult(_table(records, list(parameters), list(metrics)),
                       timepts, _histories(records, keep, timepts.size))


def _result(result):
    return instance_of(result, SweepResult, 'result',
                       'a SweepResult (from sweep)')


def _table(records, param_names, metric_names):
    columns = {'run': np.arange(len(records))}
    for name in param_names:
        columns[name] = np.array([r['params'][name] for r in records])
    for name in metric_names:
        columns[name] = np.array([r['metrics'].get(name, np.nan)
                                  for r in records], dtype=float)
    columns['status'] = np.array([r['status'] for r in records])
    columns['reason'] = np.array([r['reason'] for r in records], dtype=object)
    try:
        import pandas
    except ImportError:         # pragma: no cover - depends on the machine
        dtype = [(k, v.dtype if v.dtype != object else 'U300')
                 for k, v in columns.items()]
        table = np.zeros(len(records), dtype=dtype)
        for k, v in columns.items():
            table[k] = v
        return table
    return pandas.DataFrame(columns)


def _histories(records, keep, ntimes):
    return {name: np.array([r['histories'].get(name, np.full(ntimes, np.nan))
                            for r in records]) for name in keep}


def final_error(resp, case):
    """Largest ``|x_i|`` at the final time (regulation to the origin).

    Parameters
    ----------
    resp : TimeResponseData
        The run.
    case : object
        The scenario (unused).

    Returns
    -------
    float

    Examples
    --------
    >>> import numpy as np
    >>> import control as ct
    >>> import neuroadapt_ctrl as nac
    >>> sys = ct.nlsys(lambda t, x, u, p: -x, None, states=['x[0]'], inputs=0)
    >>> resp = ct.input_output_response(sys, [0, 1], 0, [1.0])
    >>> round(nac.final_error(resp, None), 3)
    0.368
    """
    _response(resp)
    return float(np.abs(_signals_of(resp, 'x', 'final_error')[:, -1]).max())


def peak_control(resp, case):
    """Largest ``|u_j|`` over the run.

    Parameters
    ----------
    resp : TimeResponseData
        The run (outputs ``u[j]``).
    case : object
        The scenario (unused).

    Returns
    -------
    float

    Examples
    --------
    >>> import control as ct
    >>> import neuroadapt_ctrl as nac
    >>> sys = ct.nlsys(lambda t, x, u, p: [1.0], lambda t, x, u, p: 2 * x,
    ...                states=1, inputs=0, outputs=['u[0]'])
    >>> resp = ct.input_output_response(sys, [0, 1], 0, [0.0])
    >>> round(nac.peak_control(resp, None), 6)      # u = 2 t
    2.0
    """
    _response(resp)
    return float(np.abs(_signals_of(resp, 'u', 'peak_control')).max())


def max_weight_norm(resp, case):
    """Largest norm of the flat weight vector over the run.

    Parameters
    ----------
    resp : TimeResponseData
        A run of an adaptive loop (states ``adaptive_law_W[k]``).
    case : object
        The scenario (unused).

    Returns
    -------
    float

    Examples
    --------
    >>> import numpy as np
    >>> import neuroadapt_ctrl as nac
    >>> from neuroadapt_ctrl.systems import van_der_pol
    >>> ex = van_der_pol.paper_example(tfinal=1.0, npoints=11)
    >>> value = nac.max_weight_norm(ex.adaptive.simulate(ex.timepts), None)
    >>> bool(0 < value < 10)
    True
    """
    _response(resp)
    (_, states, _), (_, rows, _) = _rows(resp)
    weights = [row for label, row in zip(states, rows) if '_W[' in label] \
        if rows is not None else []
    if not weights:
        raise ct.ControlArgument(
            "resp: no weight signals W (states named '<law>_W[k]') in the "
            "response; expected a run of an adaptive loop")
    return float(np.linalg.norm(np.array(weights), axis=0).max())


def tracking_error(period, last=True):
    """A metric: the largest ``|x_pos - r|`` in the last reference period.

    Parameters
    ----------
    period : float
        The reference period (s).
    last : bool
        Only the last period (True) or the whole run.

    Returns
    -------
    callable
        ``metric(resp, case) -> float`` for a response with outputs
        ``r[k]`` and positions ``x[0], x[2], ...`` (one per reference).

    Examples
    --------
    >>> import neuroadapt_ctrl as nac
    >>> import pickle
    >>> metric = nac.tracking_error(10.0)
    >>> callable(pickle.loads(pickle.dumps(metric)))
    True
    """
    return _TrackingError(positive_float(period, 'period'),
                          flag(last, 'last'))


_FACTORIES[id(tracking_error)] = tracking_error


class _TrackingError:
    """Picklable metric (process pools pickle the metrics with the task)."""

    def __init__(self, period, last):
        self.period, self.last = period, last

    def __call__(self, resp, case):
        _response(resp)
        r = signals(resp, 'r')
        x = signals(resp, 'x')[0:2 * len(r):2]
        if len(x) != len(r):
            raise ct.ControlDimension(
                f"resp: expected a position x[2k] for each of the {len(r)} "
                f"references r[k], got {len(x)}")
        window = resp.time >= resp.time[-1] - self.period if self.last \
            else np.ones(resp.time.size, dtype=bool)
        return float(np.abs(x - r)[:, window].max())


def plot_envelope(result, name, ax=None, reference=None, color='tab:blue'):
    """Median and min-max envelope of a kept history across runs.

    Parameters
    ----------
    result : SweepResult
        With `name` in its histories.
    name : str
        The signal.
    ax : matplotlib Axes, optional
        Where to draw; a new figure if None.
    reference : array_like, optional
        A curve to draw for comparison (dashed).
    color : str
        Colour of the envelope.

    Returns
    -------
    matplotlib Axes

    Examples
    --------
    >>> import numpy as np
    >>> from neuroadapt_ctrl.studies import SweepResult, plot_envelope
    >>> result = SweepResult({}, np.linspace(0, 1, 3),
    ...                      {'x[0]': np.array([[0, 1, 2], [0, 2, 4.0]])})
    >>> plot_envelope(result, 'x[0]').get_ylabel()
    'x[0]'
    """
    import matplotlib.pyplot as plt
    _result(result)
    if name not in result.histories:
        raise ct.ControlArgument(
            f"name: no history {name!r} in the result; kept are "
            f"{sorted(result.histories)} (pass keep=[...] to sweep)")
    data = result.histories[name]
    if reference is not None:
        reference = as_finite_array(reference, 'reference',
                                    np.shape(result.timepts))
    if ax is None:
        _, ax = plt.subplots()
    ax.fill_between(result.timepts, np.nanmin(data, axis=0),
                    np.nanmax(data, axis=0), color=color, alpha=0.25,
                    label='min-max over runs')
    ax.plot(result.timepts, np.nanmedian(data, axis=0), color=color,
            label='median')
    if reference is not None:
        ax.plot(result.timepts, reference, 'k--', lw=0.8, label='reference')
    ax.set_ylabel(name)
    ax.set_xlabel('time (s)')
    return ax


def plot_metric_distributions(result, names, bins=20):
    """Histograms of metrics across the runs that succeeded.

    Parameters
    ----------
    result : SweepResult
        The sweep.
    names : list of str
        Metric columns.
    bins : int
        Histogram bins.

    Returns
    -------
    matplotlib Figure

    Examples
    --------
    >>> import numpy as np
    >>> from neuroadapt_ctrl.studies import SweepResult, plot_metric_distributions
    >>> result = SweepResult({'e': np.array([1.0, 2.0]),
    ...                       'status': np.array(['ok', 'ok'])}, None, {})
    >>> len(plot_metric_distributions(result, ['e']).axes)
    1
    """
    import matplotlib.pyplot as plt
    _result(result)
    names = [names] if isinstance(names, str) else list(names)
    if not names:
        raise ct.ControlArgument("names: expected at least one metric name")
    columns = list(result.table.keys()) if hasattr(result.table, 'keys') \
        else list(result.table.dtype.names)
    for name in names:
        if name not in columns or name in _OWN_COLUMNS:
            raise ct.ControlArgument(
                f"names: no metric {name!r} in the table; columns are "
                f"{[c for c in columns if c not in _OWN_COLUMNS]}")
    fig, axes = plt.subplots(1, len(names), figsize=(4 * len(names), 3),
                             squeeze=False)
    ok = np.asarray(result.table['status']) == 'ok'
    for ax, name in zip(axes[0], names):
        ax.hist(np.asarray(result.table[name])[ok], bins=bins)
        ax.set_xlabel(name)
        ax.set_ylabel('runs')
    fig.tight_layout()
    return fig
