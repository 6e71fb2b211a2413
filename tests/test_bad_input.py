"""Every bad input gets a clear error that names its cause.

Each case is an honest mistake a user could make; each must raise
python-control's ``ControlArgument`` (a TypeError) or ``ControlDimension``
(a ValueError) with a message that starts with the argument's name, before
any simulation.  The rows of ``docs/failure_modes.rst`` point here.
"""

from concurrent.futures import ProcessPoolExecutor
import warnings
import types

import numpy as np
import pytest
import control as ct

import neuroadapt_ctrl as nac
from neuroadapt_ctrl import _validation as v
from neuroadapt_ctrl.studies import SweepResult
from neuroadapt_ctrl.systems import _cases, double_pendulum as dp, \
    van_der_pol as vdp

TIMEPTS = np.linspace(0, 1, 11)


# --- shared helpers ---------------------------------------------------------

def decay(k=1.0):
    """A tiny scenario for sweeps: x' = -k x, outputs x[0] and u[0] = x."""
    sys = ct.nlsys(lambda t, x, u, p: -k * x, lambda t, x, u, p: [x[0], x[0]],
                   states=['x[0]'], outputs=['x[0]', 'u[0]'], inputs=0)
    return _cases.Case(sys, np.array([1.0]))


@pytest.fixture(scope='module')
def resp():
    case = decay()
    return ct.input_output_response(case.sys, TIMEPTS, 0, case.X0)


class BadRepr:
    def __repr__(self):
        raise RuntimeError("no repr")


@pytest.mark.parametrize("value, text", [
    ([[1, 2], [3]], "[[1, 2], [3]]"),
    (BadRepr(), "<BadRepr object>"),
    ('x' * 500, "..."),
    (np.arange(1000), "..."),
    (['plant.m', 1.0], "['plant.m', 1.0]"),     # as written, not numpy's
    ([1.0, 2.5], "[1. 2.5]"),                  # numbers: numpy
])
def test_short_never_raises(value, text):
    out = v._short(value)
    assert text in out and len(out) <= 120 and "\n" not in out


@pytest.mark.parametrize("value, error, match", [
    ([[1, 2], [3]], ct.ControlArgument,
     r"x: expected a numeric array of consistent shape, got \[\[1, 2\], \[3\]\]"),
    ([1, [2, 3]], ct.ControlArgument, "x: expected a numeric array of consistent"),
    ('abc', ct.ControlArgument, "x: expected a numeric array, got 'abc'"),
    ('1.5', ct.ControlArgument, "x: expected a numeric array, got '1.5'"),
    (None, ct.ControlArgument, "x: expected a numeric array, got None"),
    ([1.0, None], ct.ControlArgument, "x: expected a numeric array"),
    (1 + 2j, ct.ControlArgument, r"x: expected real values, got \(1\+2j\)"),
    ([1.0, np.nan], ct.ControlArgument, "x: expected finite values"),
    ([1.0, np.inf], ct.ControlArgument, "x: expected finite values"),
])
def test_as_finite_array_names_the_cause(value, error, match):
    with pytest.raises(error, match=match):
        v.as_finite_array(value, 'x')


@pytest.mark.parametrize("value", [1.5, 3.0, '3', True, 0, -2, None, [1]])
def test_positive_int_rejects(value):
    with pytest.raises(ct.ControlArgument, match="n: expected a positive integer"):
        v.positive_int(value, 'n')


@pytest.mark.parametrize("value", [3, np.int64(3), np.uint8(3), np.array(3)])
def test_positive_int_accepts_integral_types(value):
    assert v.positive_int(value, 'n') == 3


@pytest.mark.parametrize("value", ['1e-3', 0, -1.0, np.nan, np.inf, None, 1j])
def test_positive_float_rejects(value):
    with pytest.raises(ct.ControlArgument, match="h: expected a positive number"):
        v.positive_float(value, 'h')


def test_choice_with_unhashable_value():
    with pytest.raises(ct.ControlArgument,
                       match=r"policy: expected one of \['raise', 'warn'\], got \[1\]"):
        v.choice([1], 'policy', {'raise', 'warn'})


# --- sweep ------------------------------------------------------------------

def sweep(**changes):
    args = dict(build=decay, parameters={'k': [1.0, 2.0]},
                metrics={'final': nac.final_error}, timepts=TIMEPTS)
    args.update(changes)
    return nac.sweep(**args)


def factory(threshold=1.0, scale=2.0):
    """A user's metric factory (two defaulted arguments)."""
    return lambda resp, case: threshold


def build_a(a):
    return decay(a)


@pytest.mark.parametrize("changes, match", [
    (dict(timepts=[]), r"timepts: expected at least 2 increasing finite times, got \[\]"),
    (dict(timepts=[0.0]), "timepts: expected at least 2 increasing"),
    (dict(timepts=[0, 1, 0.5]), "timepts: expected at least 2 increasing"),
    (dict(timepts=[0, np.nan]), "timepts: expected finite values"),
    (dict(timepts=[[0, 1], [2]]), "timepts: expected a numeric array of consistent"),
    (dict(metrics={'track': nac.tracking_error}),
     r"metrics\['track'\]: tracking_error makes a metric; expected the metric "
     r"itself, e.g. tracking_error\(period\) \(call it\)"),
    (dict(metrics={'one': lambda resp: 1.0}),
     r"metrics\['one'\]: expected a callable metric\(resp, case\) of two arguments"),
    (dict(metrics={'final': 'final_error'}),
     r"metrics\['final'\]: expected a callable metric"),
    (dict(metrics=[nac.final_error]), "metrics: expected a dict of name to metric"),
    (dict(metrics={'status': nac.final_error}), r"metrics\['status'\]: the name is taken"),
    (dict(metrics={'k': nac.final_error}), r"metrics\['k'\]: the name is taken by a parameter"),
    (dict(parameters={'kk': [1.0]}), "parameters: unknown name 'kk' for build decay"),
    (dict(build=build_a, parameters={}), "parameters: build build_a.. needs 'a'"),
    (dict(parameters=[('k', [1.0])]), "parameters: expected a dict"),
    (dict(parameters={'run': [1]}), "parameters: 'run' is a column of the table"),
    (dict(parameters={'k': 1.0}), r"parameters\['k'\]: expected a non-empty sequence"),
    (dict(parameters={'k': []}), r"parameters\['k'\]: expected a non-empty sequence"),
    (dict(parameters={'k': 'abc'}), r"parameters\['k'\]: expected a non-empty sequence"),
    (dict(parameters={'k': [[1, 2], [3]]}), r"parameters\['k'\]: expected a non-empty"),
    (dict(parameters={'k': lambda: 1.0}, runs=2),
     r"parameters\['k'\]: drawing a value failed \(TypeError"),
    (dict(parameters={'k': lambda rng: rng.normal()}), "runs: expected the number of random"),
    (dict(runs=3), r"runs: 3 random draws per grid point, but no parameter "
     r"is random \(\['k'\] are grids of values"),
    (dict(runs=0), "runs: expected a positive integer, got 0"),
    (dict(runs=2.0), "runs: expected a positive integer, got 2.0"),
    (dict(runs='2'), "runs: expected a positive integer, got '2'"),
    (dict(seed='7'), "seed: expected a non-negative integer"),
    (dict(seed=-1), "seed: expected a non-negative integer"),
    (dict(seed=1.5), "seed: expected a non-negative integer"),
    (dict(executor=ProcessPoolExecutor),
     "executor: expected an executor object, got the class ProcessPoolExecutor"),
    (dict(executor=object()), "executor: expected an object with submit"),
    (dict(keep=[0]), r"keep: expected signal names \(str\)"),
    (dict(keep=3), "keep: expected a signal name or a sequence of them"),
    (dict(build='decay'), "build: expected a callable returning a case"),
    (dict(progress='yes'), "progress: expected True or False"),
    (dict(simulate_kwargs={'solve_ivp_methd': 'LSODA'}),
     "simulate_kwargs: unknown keyword 'solve_ivp_methd'; expected some of"),
    (dict(simulate_kwargs={'X0': [0.0]}), "simulate_kwargs: 'X0' is set by the sweep"),
    (dict(simulate_kwargs=['LSODA']), "simulate_kwargs: expected a dict"),
])
def test_sweep_rejects_at_the_door(changes, match):
    with pytest.raises(ct.ControlArgument, match=match):
        sweep(**changes)


def test_sweep_keep_one_name_as_a_str():
    result = sweep(keep='x[0]')
    assert list(result.histories) == ['x[0]']
    assert result.histories['x[0]'].shape == (2, TIMEPTS.size)


def refuse(resp, case):
    """A metric every run fails on (a failure of the run, not a mistake in
    the sweep's arguments, which the first run raises)."""
    raise ct.ControlArgument("nothing to measure here")


def test_sweep_where_every_run_failed_warns_with_the_first_reason():
    with pytest.warns(RuntimeWarning, match=r"sweep: all 2 runs failed; the "
                      r"first: ControlArgument: nothing to measure here"):
        result = sweep(metrics={'m': refuse})
    assert list(result.table['status']) == ['failed', 'failed']


def test_sweep_keep_naming_no_signal_raises_from_the_first_run():
    with pytest.raises(ct.ControlArgument, match=r"keep: no signal 'y\[0\]' "
                       r"in a run's response; its outputs are \['x\[0\]', "
                       r"'u\[0\]'\]"):
        sweep(keep=['y[0]'])


def test_sweep_factory_with_defaults_is_caught_on_its_result():
    # a factory whose arguments have defaults passes the signature check;
    # what it returns (a function, not a number) is named on the row
    with pytest.warns(RuntimeWarning, match=r"metrics\['m'\]: returned a "
                      r"callable, not a number"):
        sweep(metrics={'m': factory})


def test_sweep_metric_returning_an_array_fails_its_row():
    with pytest.warns(RuntimeWarning, match=r"metrics\['m'\]: expected a number"):
        sweep(metrics={'m': lambda resp, case: resp.outputs})


def test_sweep_with_some_failures_does_not_warn(recwarn):
    def build(k):
        if k > 1:
            raise ValueError("too stiff")
        return decay(k)
    result = sweep(build=build)
    assert list(result.table['status']) == ['ok', 'failed']
    assert not [w for w in recwarn if 'runs failed' in str(w.message)]


# --- metrics and analysis ---------------------------------------------------

def test_max_weight_norm_without_weights(resp):
    with pytest.raises(ct.ControlArgument, match="resp: no weight signals W"):
        nac.max_weight_norm(resp, None)


@pytest.mark.parametrize("metric", [nac.final_error, nac.peak_control,
                                    nac.max_weight_norm, nac.tracking_error(1.0)])
def test_metrics_on_an_outputs_array(resp, metric):
    with pytest.raises(ct.ControlArgument, match=r"resp: expected a "
                       r"TimeResponseData .*not resp.outputs"):
        metric(resp.outputs, None)


@pytest.mark.parametrize("args, match", [
    ((0,), "period: expected a positive number, got 0"),
    (('10',), "period: expected a positive number, got '10'"),
    ((10.0, 'no'), "last: expected True or False, got 'no'"),
])
def test_tracking_error_arguments(args, match):
    with pytest.raises(ct.ControlArgument, match=match):
        nac.tracking_error(*args)


def test_tracking_error_without_references(resp):
    with pytest.raises(ct.ControlArgument, match=r"base: no signals 'r'\[i\]"):
        nac.tracking_error(1.0)(resp, None)


@pytest.mark.parametrize("call, match", [
    (lambda resp: nac.signals(resp.outputs, 'x'),
     "resp: expected a TimeResponseData"),
    (lambda resp: nac.signal(resp.outputs, 'x[0]'),
     "resp: expected a TimeResponseData"),
    (lambda resp: nac.signal(resp, 0), "name: expected a signal name"),
    (lambda resp: nac.signals(resp, None), "base: expected a signal name"),
    (lambda resp: nac.signals(resp, 'x[0]'),
     r"base: expected a base name such as 'x' .*use signal\(resp, 'x\[0\]'\)"),
    (lambda resp: nac.weight_history(resp, None),
     "loop: expected the AdaptiveLoop that was simulated"),
    (lambda resp: nac.weight_norms(resp, 'loop'),
     "loop: expected the AdaptiveLoop that was simulated"),
    (lambda resp: nac.learning_target(resp, None),
     "loop: expected the AdaptiveLoop that was simulated"),
    (lambda resp: nac.approximation_error(resp),
     r"resp: no signals xa\[i\] in the response, which approximation_error "
     r"needs; expected a simulation of an adaptive loop \(outputs are "
     r"\['x\[0\]', 'u\[0\]'\]\)"),
])
def test_analysis_names_the_cause(resp, call, match):
    with pytest.raises(ct.ControlArgument, match=match):
        call(resp)


@pytest.fixture(scope='module')
def vdp_run():
    ex = vdp.paper_example(tfinal=0.2, npoints=3)
    return ex, ex.adaptive.simulate(ex.timepts)


def test_weight_history_of_a_run_without_weights(vdp_run, resp):
    ex, _ = vdp_run
    with pytest.raises(ct.ControlArgument, match=r"resp: no weight states "
                       r"adaptive_law_W\[k\]"):
        nac.weight_history(resp, ex.loop)


def test_learning_target_params_not_a_dict(vdp_run):
    ex, run = vdp_run
    with pytest.raises(ct.ControlArgument, match="params: expected a dict"):
        nac.learning_target(run, ex.loop, params=[1.0])


@pytest.mark.parametrize("values, kwargs, match", [
    ([], {}, r"values: expected at least one value, got an empty array of shape \(0,\)"),
    ([[], []], {}, r"values: expected at least one value.*shape \(2, 0\)"),
    ([1.0, np.nan], {}, "values: expected finite values"),
    ([[1, 2], [3]], {}, "values: expected a numeric array of consistent shape"),
    ('abc', {}, "values: expected a numeric array"),
    ([1.0, 2.0], dict(axis=1), "axis: expected an integer axis of an array with 1"),
    ([1.0, 2.0], dict(axis='time'), "axis: expected an integer axis"),
])
def test_rms_rejects(values, kwargs, match):
    with pytest.raises(ct.ControlArgument, match=match):
        nac.rms(values, **kwargs)


def test_rms_of_a_scalar_and_of_everything():
    assert float(nac.rms(-2.0)) == 2.0
    assert float(nac.rms([[1.0, -1.0], [1.0, -1.0]], axis=None)) == 1.0


@pytest.mark.parametrize("figures, kwargs, match", [
    ([1], {}, "figures: expected a dict of file name to Figure"),
    ({'a': 1}, {}, r"figures\['a'\]: expected a matplotlib Figure"),
    ({'../a': None}, {}, "figures: expected file names without folders"),
    ({}, dict(dpi=0), "dpi: expected a positive number"),
    ({}, dict(outdir=3), "outdir: expected a folder path"),
])
def test_save_figures_rejects(tmp_path, figures, kwargs, match):
    args = dict(outdir=tmp_path)
    args.update(kwargs)
    with pytest.raises(ct.ControlArgument, match=match):
        nac.save_figures(figures, **args)


def test_plots_of_a_sweep_result():
    result = SweepResult({'e': np.ones(2), 'status': np.array(['ok', 'ok'])},
                         np.linspace(0, 1, 3),
                         {'x[0]': np.zeros((2, 3))})
    with pytest.raises(ct.ControlArgument, match="result: expected a SweepResult"):
        nac.plot_envelope(result.histories, 'x[0]')
    with pytest.raises(ct.ControlArgument, match=r"name: no history 'x\[1\]' in "
                       r"the result; kept are \['x\[0\]'\]"):
        nac.plot_envelope(result, 'x[1]')
    with pytest.raises(ct.ControlDimension, match=r"reference: expected shape \(3,\)"):
        nac.plot_envelope(result, 'x[0]', reference=[0.0, 1.0])
    with pytest.raises(ct.ControlArgument, match=r"names: no metric 'f' in the "
                       r"table; columns are \['e'\]"):
        nac.plot_metric_distributions(result, ['f'])
    with pytest.raises(ct.ControlArgument, match="names: expected at least one"):
        nac.plot_metric_distributions(result, [])
    # a single name is one name, not its characters
    assert len(nac.plot_metric_distributions(result, 'e').axes) == 1


# --- references and nominal controllers -------------------------------------

@pytest.mark.parametrize("call, error, match", [
    (lambda: nac.create_reference(lambda t: [np.nan]), ct.ControlArgument,
     r"r: expected r\(t\) and its derivatives to be finite, got R = \[nan\]"),
    (lambda: nac.create_reference(lambda t: [np.sqrt(t)]), ct.ControlArgument,
     r"r: expected r\(t\) and its derivatives to be finite"),
    (lambda: nac.create_reference(lambda t: [t], rdot=lambda t: [np.inf]),
     ct.ControlArgument, r"r: expected r\(t\) and its derivatives to be finite"),
    (lambda: nac.create_reference(lambda t: [t], size=1.5), ct.ControlArgument,
     "size: expected a positive integer, got 1.5"),
    (lambda: nac.create_sinusoid_reference(10.0, amplitude=np.nan),
     ct.ControlArgument, "amplitude: expected finite values, got nan"),
    (lambda: nac.create_sinusoid_reference(10.0, amplitude='1'),
     ct.ControlArgument, "amplitude: expected a numeric array"),
    (lambda: nac.create_sinusoid_reference(10.0, amplitude=[1.0, 2.0]),
     ct.ControlDimension, "amplitude: expected a scalar or a vector of length 1"),
    (lambda: nac.create_sinusoid_reference(10.0, size=0), ct.ControlArgument,
     "size: expected a positive integer"),
])
@pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning")
def test_reference_rejects(call, error, match):
    with pytest.raises(error, match=match):
        call()


@pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning")
def test_reference_non_finite_later_names_the_reference():
    ref = nac.create_reference(lambda t: [np.log(2.0 - t)])
    with pytest.raises(ct.ControlArgument, match=r"r: expected r\(t\) and its "
                       r"derivatives to be finite.* at t = 3.0"):
        ref.output(3.0, [], [])


def test_sinusoid_amplitude_per_channel():
    ref = nac.create_sinusoid_reference(4.0, amplitude=[1.0, 2.0], size=2)
    np.testing.assert_allclose(ref.output(1.0, [], [])[:2], [1.0, 2.0])


@pytest.fixture(scope='module')
def tanh_model():
    return ct.nlsys(lambda t, x, u, p: [x[1], 2 * np.tanh(u[0])], None,
                    states=2, inputs=1, outputs=2)


@pytest.mark.parametrize("changes, error, match", [
    (dict(clip=2.0), ct.ControlArgument,
     r"clip: expected a relative margin in \(0, 1\), got 2.0"),
    (dict(clip=1.0), ct.ControlArgument, r"clip: expected a relative margin in \(0, 1\)"),
    (dict(clip=0.0), ct.ControlArgument, r"clip: expected a relative margin in \(0, 1\)"),
    (dict(clip=-0.1), ct.ControlArgument, r"clip: expected a relative margin"),
    (dict(clip=np.nan), ct.ControlArgument, r"clip: expected a relative margin"),
    (dict(clip=1e-17), ct.ControlArgument,
     r"clip: expected a margin that keeps inverse\(w\) finite"),
    (dict(positions=[0], velocities=[0]), ct.ControlArgument,
     "positions, velocities: expected distinct state indices"),
    (dict(positions=[[0], [1, 2]]), ct.ControlArgument,
     r"positions: expected state indices in 0..1"),
    (dict(positions=[0.0]), ct.ControlArgument, "positions: expected state indices"),
    (dict(positions=[1], velocities=[0]), ct.ControlArgument,
     r"positions, velocities: in the nominal model x\[1\]' is not x\[0\] "
     r"\(at x = .*\); pair each position with its velocity"),
])
def test_dynamic_inversion_rejects(tanh_model, changes, error, match):
    args = dict(positions=[0], velocities=[1], input_map='tanh')
    args.update(changes)
    with pytest.raises(error, match=match):
        nac.create_dynamic_inversion_controller(tanh_model, **args)


def test_dynamic_inversion_output_stays_finite_when_clipped(tanh_model):
    di = nac.create_dynamic_inversion_controller(
        tanh_model, [0], [1], input_map='tanh', clip=0.5)
    y = di.output(0, [], [0.0, 0.0, 100.0, 0.0, 0.0])     # far reference
    assert np.all(np.isfinite(y)) and y[1] == 1             # one clipped


def test_dynamic_inversion_needs_state_outputs():
    model = ct.nlsys(lambda t, x, u, p: [x[1], u[0]], lambda t, x, u, p: x[:1],
                     states=2, inputs=1, outputs=1)
    with pytest.raises(ct.ControlDimension, match="nominal_model: expected "
                       "its outputs to be its 2 states"):
        nac.create_dynamic_inversion_controller(model, [0], [1])


@pytest.fixture(scope='module')
def integrator():
    return ct.nlsys(lambda t, x, u, p: u, None, states=1, inputs=1, outputs=1)


@pytest.mark.parametrize("changes, match", [
    (dict(Q=np.nan), "Q: expected finite values"),
    (dict(R=[[1, 2], [3]]), "R: expected a numeric array of consistent shape"),
    (dict(params=[1.0]), "params: expected a dict of parameters or None"),
    (dict(inputs=[0]), r"inputs: expected signal names \(a list of str\)"),
    (dict(outputs=3), r"outputs: expected signal names"),
])
def test_lqr_rejects(integrator, changes, match):
    args = dict(Q=1.0, R=1.0)
    args.update(changes)
    with pytest.raises(ct.ControlArgument, match=match):
        nac.create_lqr_controller(integrator, **args)


def test_lqr_one_name_as_a_str(integrator):
    ctrl = nac.create_lqr_controller(integrator, Q=1.0, R=1.0, inputs='y',
                                     outputs='v')
    assert ctrl.input_labels == ['y'] and ctrl.output_labels == ['v']


# --- the paper examples -----------------------------------------------------

@pytest.mark.parametrize("call, error, match", [
    (lambda: vdp.paper_example(tfinal=-1), ct.ControlArgument,
     "tfinal: expected a positive number, got -1"),
    (lambda: vdp.paper_example(tfinal='15'), ct.ControlArgument,
     "tfinal: expected a positive number, got '15'"),
    (lambda: vdp.paper_example(npoints=1.5), ct.ControlArgument,
     "npoints: expected a positive integer, got 1.5"),
    (lambda: vdp.paper_example(npoints=1), ct.ControlArgument,
     "npoints: expected at least 2 points"),
    (lambda: vdp.paper_example(a=np.nan), ct.ControlArgument,
     "a: expected finite values, got nan"),
    (lambda: vdp.paper_example(X0=[1.0]), ct.ControlDimension,
     r"X0: expected shape \(2,\)"),
    (lambda: vdp.paper_example(gama=1.0), ct.ControlArgument,
     r"paper_example\(\): unknown keyword argument 'gama'; expected some of "
     r"\['K', .*'gamma'"),
    (lambda: vdp.paper_example(name='mine'), ct.ControlArgument,
     r"paper_example\(\): unknown keyword argument 'name'"),
    (lambda: vdp.create_plant(a='1'), ct.ControlArgument,
     "a: expected a numeric array"),
    (lambda: vdp.create_nominal_model(a=[1.0, 2.0]), ct.ControlDimension,
     r"a: expected a scalar, got shape \(2,\)"),
    (lambda: vdp.scenario(x1=np.nan), ct.ControlArgument, "x1: expected finite"),
    (lambda: vdp.scenario(fused='yes'), ct.ControlArgument,
     "fused: expected True or False, got 'yes'"),
    (lambda: dp.paper_example(plant_options={'Km': np.nan}), ct.ControlArgument,
     "Km: expected finite values, got nan"),
    (lambda: dp.paper_example(plant_options={'km': 0.1}), ct.ControlArgument,
     r"plant_options: unknown option 'km'; expected some of \['Km', 'alpha', "
     r"'delta'\]"),
    (lambda: dp.paper_example(plant_options=[0.1]), ct.ControlArgument,
     "plant_options: expected a dict of options"),
    (lambda: dp.paper_example(tfinal=0), ct.ControlArgument,
     "tfinal: expected a positive number, got 0"),
    (lambda: dp.paper_example(npoints=3001.0), ct.ControlArgument,
     "npoints: expected a positive integer, got 3001.0"),
    (lambda: dp.paper_example(reference=None), ct.ControlArgument,
     r"paper_example\(\): unknown keyword argument 'reference'"),
    (lambda: dp.create_plant(delta=np.inf), ct.ControlArgument,
     "delta: expected finite values"),
    (lambda: dp.scenario(x3=[0.1, 0.2]), ct.ControlDimension,
     "x3: expected a scalar"),
    (lambda: dp.scenario(alpha=np.nan), ct.ControlArgument,
     "alpha: expected finite values"),
    (lambda: dp.scenario(fused=1), ct.ControlArgument,
     "fused: expected True or False"),
    (lambda: dp.parameters(**{**dp.TABLE2, 'J1': 0.0}), ct.ControlArgument,
     "J1: expected a positive number, got 0.0"),
    (lambda: dp.parameters(**{**dp.TABLE2, 'g': np.nan}), ct.ControlArgument,
     "g: expected finite values"),
])
def test_paper_examples_reject(call, error, match):
    with pytest.raises(error, match=match):
        call()


def test_unknown_keywords_are_type_errors():
    # the project's convention: an unknown keyword is a TypeError
    with pytest.raises(TypeError, match="unknown option 'km'"):
        dp.paper_example(plant_options={'km': 0.1})
    with pytest.raises(TypeError, match="unknown keyword argument 'gama'"):
        vdp.paper_example(gama=1.0)


# --- classes found by the held-out probe ----------------
# Examples differ from the probe's: the fixes are by class, in _validation.

def two_state_nominal():
    return ct.nlsys(lambda t, x, u, p: [x[1], u[0]], None,
                    states=['xn[0]', 'xn[1]'], inputs=['un[0]'],
                    outputs=['xn[0]', 'xn[1]'], name='nominal_model')


@pytest.mark.parametrize("call, match", [
    (lambda: nac.ModelSplit(lambda x, p: x, np.eye(2), 2, 2),
     r"f0: expected a callable f0\(t, x, params\) of three arguments"),
    (lambda: nac.ModelSplit(lambda t, x, p: x, np.eye(2), 2, 2,
                            f=lambda t, x, u: x),
     r"f: expected a callable f\(t, x, u, params\) of four arguments"),
    (lambda: nac.ModelSplit(lambda t, x, p: x, lambda x: np.eye(2), 2, 2),
     r"g0: expected a callable g0\(t, x, params\) of three arguments"),
    (lambda: nac.ModelSplit(lambda t, x, p: x, [[0.0], [1.0]], 2, 1,
                            slack=lambda t, x, p, q: [[1.0], [0.0]]),
     r"slack: expected a callable slack\(t, x, params\) of three"),
    (lambda: nac.solve_newton(np.eye(1), [1.0], lambda: 0.0,
                              lambda v: np.zeros((1, 1)), [0.0], 1e-9, 5),
     r"dhat: expected a callable dhat\(V\) of one arguments"),
    (lambda: nac.sweep(decay, {'k': [1.0]}, {'m': lambda resp, case, x: 1},
                       TIMEPTS),
     r"metrics\['m'\]: expected a callable metric\(resp, case\) of two"),
])
def test_callbacks_of_the_wrong_arity_are_named_when_given(call, match):
    with pytest.raises(ct.ControlArgument, match=match):
        call()


def test_callbacks_with_defaults_or_varargs_pass():
    nac.ModelSplit(lambda t, x, p, extra=1: x, lambda *a: np.eye(2), 2, 2)


@pytest.mark.parametrize("factory", [
    lambda name: nac.create_model_following_controller(
        two_state_nominal(), nac.ModelSplit(lambda t, x, p: x, [[0.0], [1.0]],
                                            2, 1, slack=[[1.0], [0.0]]),
        nac.ChannelNetworks(nac.KroneckerBasis(x={0: 'sin'}), nstates=2),
        name=name),
    lambda name: nac.create_approximate_system(
        nac.ModelSplit(lambda t, x, p: x, np.eye(2), 2, 2), name=name),
    lambda name: nac.create_adaptive_law(
        nac.ChannelNetworks([nac.KroneckerBasis(x={0: 'sin'})]), 1, name=name),
    lambda name: nac.create_lqr_controller(two_state_nominal(), np.eye(2), 1.0,
                                           name=name),
    lambda name: nac.create_sinusoid_reference(5.0, name=name),
    lambda name: nac.create_reference(np.cos, name=name),
    lambda name: nac.fuse(vdp.paper_example(tfinal=1.0).adaptive.sys,
                          name=name),
])
@pytest.mark.parametrize("name", [7, b'ctrl', '', ('a',)])
def test_every_factory_checks_the_system_name(factory, name):
    with pytest.raises(ct.ControlArgument,
                       match="name: expected a system name"):
        factory(name)


@pytest.mark.parametrize("ninputs, nslack, match", [
    (0, 1, "ninputs: expected a positive integer, got 0"),
    ('1', 1, "ninputs: expected a positive integer, got '1'"),
    (1, -2, "nslack: expected a non-negative integer, got -2"),
    (1, 1.0, "nslack: expected a non-negative integer, got 1.0"),
    (1, None, "nslack: expected a non-negative integer, got None"),
])
def test_adaptive_law_sizes(ninputs, nslack, match):
    nets = nac.ChannelNetworks(nac.KroneckerBasis(x={0: 'sin'}), nstates=2)
    with pytest.raises(ct.ControlArgument, match=match):
        nac.create_adaptive_law(nets, ninputs, nslack)


def test_sizes_beyond_a_basis_name_the_count():
    nets = nac.ChannelNetworks(nac.KroneckerBasis(us={1: 'sin'}), nstates=3)
    with pytest.raises(ct.ControlDimension,
                       match=r"us index 1 out of range for a signal of size 1 "
                       r"\(nslack = 1\)"):
        nac.create_adaptive_law(nets, 2, 1)


G2 = np.array([[2.0, 0.0], [0.0, 4.0]])


@pytest.mark.parametrize("changes, error, match", [
    (dict(G=np.ones((2, 3))), ct.ControlDimension,
     r"G: expected a square matrix, got shape \(2, 3\)"),
    (dict(Ginv=None), ct.ControlArgument,
     "Ginv: expected the inverse of G, got None"),
    (dict(Ginv=np.eye(3)), ct.ControlDimension, r"Ginv: expected shape \(2, 2\)"),
    (dict(H=[1.0]), ct.ControlDimension, r"H: expected shape \(2,\)"),
    (dict(V0=[0.0, np.nan]), ct.ControlArgument, "V0: expected finite"),
    (dict(tol=0.0), ct.ControlArgument, r"tol: expected a relative tolerance "
     r"in \[1e-15, 1\)"),
    (dict(maxiter=2.5), ct.ControlArgument, "maxiter: expected a positive"),
    (dict(dhat=lambda v: np.zeros(3)), ct.ControlDimension,
     r"dhat\(V\): expected 2 values, got shape \(3,\)"),
])
def test_public_solvers_check_their_arguments(changes, error, match):
    args = dict(Ginv=np.linalg.inv(G2), G=G2, H=np.ones(2),
                dhat=lambda v: 0.1 * np.sin(v), V0=np.zeros(2), tol=1e-12,
                maxiter=20)
    args.update(changes)
    with pytest.raises(error, match=match):
        nac.solve_fixed_point(**args)


def test_newton_jacobian_of_the_wrong_shape():
    with pytest.raises(ct.ControlDimension,
                       match=r"jacobian\(V\): expected shape \(2, 2\)"):
        nac.solve_newton(G2, np.ones(2), lambda v: 0.1 * np.sin(v),
                         lambda v: np.zeros(2), np.zeros(2), 1e-12, 20)


def test_public_solvers_still_solve():
    res = nac.solve_fixed_point(np.linalg.inv(G2), G2, np.ones(2),
                                lambda v: 0.1 * np.sin(v), np.zeros(2),
                                1e-12, 50)
    np.testing.assert_allclose(G2 @ res.V + 0.1 * np.sin(res.V), np.ones(2),
                               atol=1e-11)


@pytest.mark.parametrize("G, networks, match", [
    ([[1.0, 2.0], [2.0, 4.0]], None,
     "G: expected a nonsingular control map"),
    (np.eye(3), None, r"G: expected a \(2, 2\) control map, or a wide"),
    (np.eye(2), 'networks', "networks: expected a ChannelNetworks"),
])
def test_contraction_bound_arguments(G, networks, match):
    nets = nac.ChannelNetworks(nac.KroneckerBasis(us={0: 'trig'}), nstates=2)
    with pytest.raises((ct.ControlArgument, ct.ControlDimension), match=match):
        nac.contraction_bound(G, nets if networks is None else networks,
                              np.zeros(nets.nweights))


@pytest.mark.parametrize("call, match", [
    (lambda: nac.control_case(vdp.create_networks(), vdp.create_networks()),
     "split: expected a ModelSplit"),
    (lambda: nac.control_case(vdp.create_split(vdp.create_nominal_model()),
                              [None, None]),
     "networks: expected a ChannelNetworks"),
])
def test_control_case_names_the_wrong_object(call, match):
    with pytest.raises(ct.ControlArgument, match=match):
        call()


@pytest.mark.parametrize("changes, error, match", [
    (dict(Q=np.eye(4)), ct.ControlDimension,
     r"Q: expected a scalar, a vector of length 2 or a 2x2 matrix"),
    (dict(Q=[1.0, -1.0]), ct.ControlArgument,
     "Q: expected a symmetric positive semidefinite matrix"),
    (dict(Q=[[1.0, 2.0], [0.0, 1.0]]), ct.ControlArgument,
     "Q: expected a symmetric positive semidefinite"),
    (dict(R=0.0), ct.ControlArgument, "R: expected a positive definite matrix"),
    (dict(R=[1.0, 1.0]), ct.ControlDimension,
     "R: expected a scalar or a vector of length 1"),
])
def test_lqr_weights_checked_before_the_riccati_solve(changes, error, match):
    args = dict(Q=np.eye(2), R=1.0)
    args.update(changes)
    with pytest.raises(error, match=match):
        nac.create_lqr_controller(two_state_nominal(), **args)


def test_lqr_without_a_stabilising_solution_is_named():
    # x1' = x1 is unstable and no input reaches it: scipy's Riccati solver
    # fails, and the message says why in the model's terms
    unreachable = ct.nlsys(lambda t, x, u, p: np.array([x[0], u[0]]), None,
                           states=['xn[0]', 'xn[1]'], inputs=['un[0]'],
                           outputs=['xn[0]', 'xn[1]'], name='nominal_model')
    with pytest.raises(ct.ControlArgument,
                       match=r"Q, R: LQR has no stabilising solution .* not "
                             r"stabilisable there"):
        nac.create_lqr_controller(unreachable, Q=np.eye(2), R=1.0)


def test_lqr_at_a_point_that_is_no_equilibrium_warns():
    model = two_state_nominal()
    with pytest.warns(UserWarning, match=r"xeq, ueq: .* is no equilibrium "
                                         r"of the nominal model"):
        nac.create_lqr_controller(model, Q=np.eye(2), R=1.0, xeq=[1.0, 1.0])


def test_lqr_scalar_and_diagonal_weights_mean_diagonal_matrices():
    model = two_state_nominal()
    full = nac.create_lqr_controller(model, Q=2 * np.eye(2), R=3.0).lqr_gain
    for Q in (2.0, [2.0, 2.0]):
        np.testing.assert_allclose(
            nac.create_lqr_controller(model, Q=Q, R=[[3.0]]).lqr_gain, full,
            rtol=1e-12)
    # a semidefinite Q is allowed: only the position weighted
    nac.create_lqr_controller(model, Q=[1.0, 0.0], R=1.0)


@pytest.mark.parametrize("call, error, match", [
    (lambda b: b([0.1, 0.2]), ct.ControlDimension,
     r"x: the basis reads x\[2\]; expected at least 3 values"),
    (lambda b: b(np.zeros((5, 2))), ct.ControlDimension,
     r"x: the basis reads x\[2\]; .*got shape \(5, 2\)"),
    (lambda b: b([0.1, 0.2, 0.3]), ct.ControlArgument,
     r"u: the basis reads u\[1\]; expected u, got None"),
    (lambda b: b([0.1, 0.2, 0.3], [0.5]), ct.ControlDimension,
     r"u: the basis reads u\[1\]; expected at least 2 values"),
    (lambda b: b([0.1, np.inf, 0.3], [0.0, 0.1]), ct.ControlArgument,
     "x: expected finite values"),
])
def test_a_basis_never_reads_past_its_inputs(call, error, match):
    # the compiled kernels do not check bounds: a short x was read past its end
    basis = nac.KroneckerBasis(x={2: 'trig'}, u={1: 'sin'})
    with pytest.raises(error, match=match):
        call(basis)


def test_network_output_checks_state_and_weights():
    nets = nac.ChannelNetworks(nac.KroneckerBasis(x={1: 'trig'}), nstates=2)
    with pytest.raises(ct.ControlDimension,
                       match=r"x: expected a state of 2 values, got shape \(1,\)"):
        nets.output(np.zeros(nets.nweights), [0.1])
    with pytest.raises(ct.ControlDimension, match="W: expected 6 weights"):
        nets.output(np.zeros(5), [0.1, 0.2])


@pytest.mark.parametrize("helper, base", [
    (lambda r: nac.peak_control(r, None), 'u'),
    (lambda r: nac.approximation_error(r), 'x'),
    (lambda r: nac.final_error(r, None), 'x'),
])
def test_helpers_on_a_response_without_their_signals_blame_resp(helper, base):
    sys = ct.nlsys(lambda t, x, u, p: -x, None, states=['z[0]'], inputs=0,
                   outputs=['z[0]'])
    resp = ct.input_output_response(sys, TIMEPTS, 0, [1.0])
    with pytest.raises(ct.ControlArgument,
                       match=rf"resp: no signals {base}\[i\] in the response, "
                       r"which \w+ needs; expected a simulation of an "
                       r"adaptive loop \(outputs are \['z\[0\]'\]\)"):
        helper(resp)


def test_weight_history_of_another_loop(vdp_run):
    _, resp = vdp_run
    other = nac.create_adaptive_loop(
        **{**dict(plant=vdp.create_plant(),
                  nominal_model=vdp.create_nominal_model(),
                  networks=nac.ChannelNetworks(
                      nac.KroneckerBasis(x={0: 'sin'}), nstates=2),
                  slack=vdp.SLACK),
           'nominal_controller': vdp.create_nominal_controller(
               vdp.create_nominal_model())})
    with pytest.raises(ct.ControlArgument,
                       match=r"loop: its networks have 4 weights, the response "
                       r"54 weight states"):
        nac.weight_norms(resp, other)


@pytest.mark.parametrize("kwargs, error, match", [
    ({'step': 0.1, 'max_step': 0.1}, TypeError,
     "RK4: unknown option 'max_step'; expected 'step'"),
    ({'step': '0.01'}, ValueError,
     "step: expected a positive step size, got '0.01'"),
    ({'step': (0.01, 0.02)}, ValueError,
     r"step: expected a positive step size, got \[0.01 0.02\]"),
])
def test_rk4_options(kwargs, error, match):
    sys = ct.nlsys(lambda t, x, u, p: -x, None, states=1, inputs=0)
    with pytest.raises(error, match=match):
        ct.input_output_response(sys, TIMEPTS, 0, [1.0],
                                 solve_ivp_method=nac.RK4,
                                 solve_ivp_kwargs=kwargs)


@pytest.mark.parametrize("figsize, match", [
    ((7,), "figsize: expected \\(width, height\\) in inches"),
    ((7, -1), "figsize: expected \\(width, height\\)"),
    ('7x5', "figsize: expected a numeric array"),
])
def test_plot_loop_figsize(vdp_run, figsize, match):
    ex, resp = vdp_run
    with pytest.raises(ct.ControlArgument, match=match):
        nac.plot_loop(resp, ex.loop, figsize=figsize)


def test_sweep_build_that_returns_no_case_fails_its_row():
    with pytest.warns(RuntimeWarning, match="all 1 runs failed"):
        result = nac.sweep(lambda k: {'sys': decay(k).sys, 'X0': [1.0]},
                           {'k': [1.0]}, {}, TIMEPTS)
    assert result.table['reason'][0].startswith(
        "ControlArgument: build: expected a case with sys and X0 (a Case)")


@pytest.mark.parametrize("call, match", [
    (lambda: vdp.scenario(npoints=11), r"scenario\(\): unknown keyword "
     r"argument 'npoints'"),
    (lambda: dp.scenario(plant_options={}), r"scenario\(\): unknown keyword "
     r"argument 'plant_options'"),
    (lambda: dp.scenario(name='x'), r"scenario\(\): unknown keyword argument "
     r"'name'"),
])
def test_scenario_names_itself_for_an_unknown_keyword(call, match):
    with pytest.raises(ct.ControlArgument, match=match):
        call()


def test_a_system_name_with_a_dot_is_refused_by_every_factory():
    # python-control refuses it, and '<block>.<param>' keys read the dot
    ex = vdp.paper_example(tfinal=0.1)
    for call in (lambda: nac.fuse(ex.loop.diagram, name='a.b'),
                 lambda: nac.create_sinusoid_reference(1.0, name='a.b'),
                 lambda: nac.create_lqr_controller(two_state_nominal(),
                                                   np.eye(2), 1.0,
                                                   name='a.b')):
        with pytest.raises(ct.ControlArgument,
                           match=r"name: expected a system name \(a "
                                 r"non-empty str without '\.'\)"):
            call()


def test_adaptation_input_is_named_as_given():
    ex = vdp.paper_example(tfinal=0.1)
    loop = ex.loop
    with pytest.raises(ct.ControlArgument,
                       match=r"adaptation_input: expected True or False"):
        nac.create_adaptive_loop(loop.plant, loop.nominal_model,
                                 loop.nominal_controller, loop.networks,
                                 slack=vdp.SLACK, adaptation_input='yes')


@pytest.mark.parametrize("call, match", [
    (lambda: nac.compilable_system(lambda t, x, u: -x, states=1, inputs=1,
                                   outputs=1),
     r"updfcn: expected a function updfcn\(t, x, u, p\) .* got "
     r"<lambda>\(t, x, u\)"),
    (lambda: nac.compilable(lambda t, x: x),
     r"fun: expected a function fun\(t, x, u, p\) or fun\(t, x, p\), got "
     r"<lambda>\(t, x\)"),
    (lambda: nac.compilable(lambda t, x, u, p, q: x),
     r"got <lambda>\(t, x, u, p, q\)"),
    (lambda: nac.compilable_system(lambda t, x, u, p: -x,
                                   params={'k': 10 ** 400}, states=1,
                                   inputs=1, outputs=1),
     r"params: expected finite numbers for \['k'\]"),
])
def test_compilable_callbacks_are_checked_when_given(call, match):
    # a wrong argument count was a TypeError at the first evaluation
    with pytest.raises(ct.ControlArgument, match=match):
        call()


def test_a_flag_is_no_parameter_value():
    # True read as 1.0 would run a plant with a wrong parameter, silently
    sys = nac.compilable_system(lambda t, x, u, p: -p[0] * x + u,
                                params={'k': 1.0}, states=1, inputs=1,
                                outputs=1)
    with pytest.raises(ct.ControlArgument,
                       match=r"params: expected finite numbers for \['k'\]"):
        sys.dynamics(0.0, [1.0], [0.0], params={'k': True})


# --- held-out probe, second round: silent or unclear classes ---------------

def _vdp_rates(x, u):
    return np.array([x[1], (1 - x[0] ** 2) * x[1] - x[0]
                     + (1 + x[0] ** 2 + x[1] ** 2) * u[0]])


def _later(t, value, size):
    """`value` until t = 0.05, then `size` values: a block that goes wrong
    only after the start (a probe at t = 0 passes)."""
    value = np.asarray(value, dtype=float)
    return value if t < 0.05 else np.resize(value, size)


def _loop_with(which, size, dt=None):
    """The Van der Pol loop with one user block that returns `size` values
    from t = 0.05 on."""
    def plant(t, x, u, p):
        dx = _vdp_rates(x, u) + np.array([0.0, -np.cos(x[1])])
        return _later(t, dx, size) if which == 'plant' else dx
    gain = np.atleast_2d(nac.create_lqr_controller(
        vdp.create_nominal_model(), Q=np.eye(2), R=1.0).lqr_gain)

    def control(t, x, u, p):
        un = -gain @ np.asarray(u)[:2]
        return _later(t, un, size) if which == 'nominal_controller' else un
    blocks = dict(
        plant=ct.nlsys(plant, None, states=['x[0]', 'x[1]'], inputs=['u[0]'],
                       outputs=['x[0]', 'x[1]'], name='plant'),
        nominal_controller=ct.nlsys(None, control, inputs=['xn[0]', 'xn[1]'],
                                    outputs=['un[0]'],
                                    name='nominal_controller'))
    sensor = None
    if which == 'sensor':
        sensor = ct.nlsys(None, lambda t, x, u, p: _later(t, u, size),
                          inputs=2, outputs=2, name='sensor')
    reference = None
    if which == 'reference':
        reference = ct.nlsys(None, lambda t, x, u, p: _later(t, [0.0], size),
                             inputs=0, outputs=['r'], name='reference')
        blocks['nominal_controller'] = ct.nlsys(
            None, lambda t, x, u, p: -gain @ np.asarray(u)[:2],
            inputs=['xn[0]', 'xn[1]', 'r'], outputs=['un[0]'],
            name='nominal_controller')
    return nac.create_adaptive_loop(
        blocks['plant'], vdp.create_nominal_model(),
        blocks['nominal_controller'], vdp.create_networks(), slack=vdp.SLACK,
        sensor=sensor, reference=reference, dt=dt)


_LATER_T = np.linspace(0, 0.2, 21)


def _run(loop, path):
    X0 = loop.initial_state([1.0, 1.0])
    if path == 'diagram':
        return ct.input_output_response(loop.diagram, _LATER_T, 0, X0)
    if path == 'sys':
        return ct.input_output_response(loop.sys, _LATER_T, 0, X0)
    if path == 'sampled':
        return ct.input_output_response(loop.sys, 0.02 * np.arange(11), 0, X0)
    return nac.simulate(loop.sys, _LATER_T, X0=X0, compiled=path == 'compiled'
                        and None)


@pytest.mark.parametrize("which, size, match", [
    ('plant', 1, r"plant: its update function returned 1 value \[.*\] at "
                 r"t = .*; expected 2, one per state"),
    ('plant', 3, r"plant: its update function returned 3 values"),
    ('nominal_controller', 2, r"nominal_controller: its output function "
                              r"returned 2 values .*expected 1, one per "
                              r"output"),
    ('sensor', 1, r"sensor: its output function returned 1 value"),
    ('sensor', 3, r"sensor: its output function returned 3 values"),
    ('reference', 2, r"reference: its output function returned 2 values"),
])
@pytest.mark.parametrize("path", ['diagram', 'sys', 'simulate', 'python',
                                  'sampled'])
def test_a_block_of_the_wrong_size_later_is_named_on_every_path(
        which, size, match, path):
    # one value for two states was broadcast silently (fused, RK4, numba);
    # three failed in numpy ("could not broadcast") naming no block
    loop = _loop_with(which, size, dt=0.02 if path == 'sampled' else None)
    if path == 'python':
        X0 = loop.initial_state([1.0, 1.0])
        call = lambda: nac.simulate(loop.sys, _LATER_T, X0=X0,   # noqa: E731
                                    compiled=False)
    else:
        call = lambda: _run(loop, path)     # noqa: E731
    with pytest.raises(ct.ControlDimension, match=match):
        call()


# at module level, so that numba caches the loops: the two methods share
# each one's compiled blocks
@nac.jitable
def _short_later(t, x, u, p):
    dx = vdp.vector_field(x, u, p[0]) + vdp.disturbance(x)
    return dx[:1] if t > 0.05 else dx


@nac.jitable
def _long_later(t, x, u, p):
    dx = vdp.vector_field(x, u, p[0]) + vdp.disturbance(x)
    if t > 0.05:
        out = np.zeros(3)
        out[:2] = dx
        return out
    return dx


@pytest.mark.parametrize("size", [1, 3])
@pytest.mark.parametrize("method", ['RK4', 'RK45'])
def test_a_compiled_block_of_the_wrong_size_later_is_named(size, method):
    # numba broadcast one value silently, or failed "cannot assign slice"
    plant = nac.compilable_system(_short_later if size == 1 else _long_later,
                                  params={'a': 1.0}, states=['x[0]', 'x[1]'],
                                  inputs=['u[0]'], outputs=['x[0]', 'x[1]'],
                                  name='plant')
    nominal = vdp.create_nominal_model()
    loop = nac.create_adaptive_loop(plant, nominal,
                                    vdp.create_nominal_controller(nominal),
                                    vdp.create_networks(), slack=vdp.SLACK)
    with pytest.raises(ct.ControlDimension,
                       match=rf"plant: its update function returned {size} "
                             r"values?"):
        nac.simulate(loop.sys, _LATER_T, X0=loop.initial_state([1.0, 1.0]),
                     method=method)


@pytest.fixture(scope='module')
def vdp_loop():
    return vdp.paper_example(tfinal=0.2).loop


@pytest.mark.parametrize("params, match", [
    ({'plant': {'a': 2.0}}, r"params: 'plant' is a dict \{'a': 2.0\}, which "
                            r"reaches no block.*params=\{'plant.a': \.\.\.\}"),
    ({'nominal_model': {'a': 2.0, 'b': 1.0}},
     r"params: 'nominal_model' is a dict"),
    ({'nominal_controller': {'k': 2.0}},
     r"nominal_controller declares no parameters of its own"),
    ({'aa': 2.0}, r"params: 'aa' reaches no block of the loop: every user "
                  r"block declares its parameters.*'plant.a'"),
    ({'gamma': 3.0}, r"params: 'gamma' reaches no block.*'nac_gamma'"),
    ({'plant': 2.0}, r"params: 'plant' reaches no block"),
])
@pytest.mark.parametrize("path", ['ct', 'simulate'])
def test_params_that_change_nothing_are_refused(vdp_loop, params, match,
                                                path):
    # each ran, silently, with the parameters unchanged
    X0 = vdp_loop.initial_state([1.0, 1.0])
    T = np.linspace(0, 0.05, 6)
    with pytest.raises(ct.ControlArgument, match=match):
        if path == 'ct':
            ct.input_output_response(vdp_loop.sys, T, 0, X0, params=params)
        else:
            nac.simulate(vdp_loop.sys, T, X0=X0, params=params)


@pytest.mark.filterwarnings('ignore::neuroadapt_ctrl.CompiledPathWarning')
def test_a_flat_key_is_accepted_where_a_block_may_read_it():
    # a plant that declares no params sees the flat dict, as python-control
    # gives it: any key may be its
    plant = ct.nlsys(lambda t, x, u, p: -p.get('k', 1.0) * x + u, None,
                     states=['x[0]'], inputs=['u[0]'], outputs=['x[0]'],
                     name='plant')
    nominal = ct.nlsys(lambda t, x, u, p: -x + u, None, states=['xn[0]'],
                       inputs=['un[0]'], outputs=['xn[0]'],
                       name='nominal_model')
    loop = nac.create_adaptive_loop(
        plant, nominal, nac.create_lqr_controller(nominal, Q=1, R=1),
        nac.ChannelNetworks([nac.KroneckerBasis(x={0: 'trig'})]))
    T = np.linspace(0, 1, 11)
    fast = nac.simulate(loop.sys, T, X0=loop.initial_state([1.0]),
                        params={'k': 5.0})
    slow = nac.simulate(loop.sys, T, X0=loop.initial_state([1.0]))
    assert not np.allclose(fast.states, slow.states)


def _vdp_with_limits(limits):
    nominal = vdp.create_nominal_model()
    return nac.create_adaptive_loop(
        vdp.create_plant(), nominal, vdp.create_nominal_controller(nominal),
        vdp.create_networks(), slack=vdp.SLACK, input_limits=limits)


@pytest.mark.parametrize("limits", [lambda t, x: (-1, 1), lambda x: (-1, 1),
                                    lambda t, x, p, q: (-1, 1)])
def test_a_limits_function_of_the_wrong_arity_is_named_when_given(limits):
    # it was a TypeError at the first evaluation, inside the actuator
    with pytest.raises(ct.ControlArgument,
                       match=r"input_limits: expected a callable "
                             r"input_limits\(t, x, params\) of three"):
        _vdp_with_limits(limits)


@pytest.mark.parametrize("limits", [
    lambda t, x, p: 1.0,                            # not a pair
    lambda t, x, p: ([-1, -1, -1], [1, 1, 1]),      # 3 bounds for 1 input
    lambda t, x, p: (-1, 1, 2),                     # three values
])
@pytest.mark.filterwarnings("ignore::neuroadapt_ctrl.CompiledPathWarning")
def test_a_limits_function_of_the_wrong_shape_is_named(limits):
    # numpy's "cannot unpack" or broadcast error named no argument
    loop = _vdp_with_limits(limits)
    with pytest.raises(ct.ControlDimension,
                       match=r"input_limits\(t, x, params\): expected "
                             r"\(lower, upper\), each a number or 1 numbers"):
        nac.simulate(loop.sys, TIMEPTS, X0=loop.initial_state([1.0, 1.0]))


@pytest.mark.parametrize("call, error, match", [
    (lambda: nac.create_reference(lambda: 1.0), ct.ControlArgument,
     r"r: expected a callable r\(t\) of one"),
    (lambda: nac.create_reference(np.sin, rdot=lambda t, k: 1.0),
     ct.ControlArgument, r"rdot: expected a callable rdot\(t\)"),
    (lambda: nac.create_reference(lambda t: [0.0] if t < 1 else [0.0, 1.0])
     .output(2.0, [], []), ct.ControlDimension,
     r"r: r\(t\) returned 2 values \[0. 1.\] at t = 2.0; expected 1"),
])
def test_reference_callbacks_checked(call, error, match):
    with pytest.raises(error, match=match):
        call()


def test_input_map_callbacks_of_the_wrong_arity(tanh_model):
    with pytest.raises(ct.ControlArgument,
                       match=r"input_map\[1\]: expected a callable "
                             r"inverse\(w\)"):
        nac.create_dynamic_inversion_controller(
            tanh_model, positions=[0], velocities=[1],
            input_map=(np.tanh, lambda w, k: np.arctanh(w), 1.0))


@pytest.mark.parametrize("region, match", [
    # rows (low, high) per state, as create_snac_controller takes them
    ([[-1, 1], [-2, 2]], r"region: expected lower <= upper.*it reads as 2 "
                         r"rows \(low, high\), one per state: give "
                         r"region=\(\[-1. -2.\], \[1. 2.\]\)"),
    ([[-2, 1], [-1, 2]], r"region: as \(lower, upper\) the box .* excludes "
                         r"x0 = \[0. 0.\]; it reads as 2 rows"),
    ([[-1, 1], [-1, 1]], r"region: as \(lower, upper\) the box .* is flat"),
    ([[-1, 1], [-1, 1], [-1, 1]], r"region: expected \(lower, upper\) state "
                                  r"bounds"),
])
def test_a_region_given_as_rows_is_named(region, match):
    # the last two scored a box of the wrong shape, silently
    with pytest.raises(ct.ControlArgument, match=match):
        nac.score_slack(vdp.create_nominal_model(), vdp.SLACK, region=region)


def test_a_region_as_lower_upper_still_passes():
    nac.score_slack(vdp.create_nominal_model(), vdp.SLACK,
                    region=([-1, -2], [1, 2]))


@pytest.mark.parametrize("region, error, match", [
    ([[-1, -2], [1, 2]], ct.ControlArgument,
     r"region: expected a box around the origin.*it reads as \(lower, "
     r"upper\) bounds"),
    ([[-1, -2, -3], [1, 2, 3]], ct.ControlDimension,
     r"region: expected .* 3 rows \(low, high\), got shape \(2, 3\); it "
     r"reads as \(lower, upper\)"),
])
def test_snac_region_given_as_lower_upper_is_named(region, error, match):
    from neuroadapt_ctrl.snac import _region
    with pytest.raises(error, match=match):
        _region(region, len(region[0]))


@pytest.mark.parametrize("centres", [[[-1.0, 0.0], [0.0, 1.0], [1.0, 2.0]],
                                     [[0.0, 1.0]], np.zeros((2, 1))])
def test_gaussian_centres_in_two_dimensions_are_refused(centres):
    # they were flattened: 6 one-dimensional centres for 3 points in 2-D
    with pytest.raises(ct.ControlDimension,
                       match=r"centres: expected a 1-D sequence of numbers "
                             r"\(a factor is of one variable"):
        nac.GaussianFactor(centres, width=1.0)


def test_gaussian_scalar_centre_passes():
    assert nac.GaussianFactor(0.5, width=1.0).centres.shape == (1,)


@pytest.mark.parametrize("metric", [lambda resp, case: np.nan,
                                    lambda resp, case: np.array([np.nan])])
def test_sweep_metric_returning_nan_fails_its_row(metric):
    # it was an 'ok' row with a NaN in the table
    with pytest.warns(RuntimeWarning, match="all 2 runs failed"):
        result = nac.sweep(decay, {'k': [1.0, 2.0]}, {'m': metric}, TIMEPTS)
    assert list(result.table['status']) == ['failed', 'failed']
    assert "metrics['m']: returned nan" in result.table['reason'][0]


def _driven(k=1.0):
    sys = ct.nlsys(lambda t, x, u, p: -k * x + u,
                   lambda t, x, u, p: [x[0], x[0]], states=['x[0]'],
                   outputs=['x[0]', 'u[0]'], inputs=['r'], name='driven')
    return _cases.Case(sys, np.array([1.0]))


def test_sweep_of_a_system_with_inputs_raises_from_the_first_run():
    # its input was held at 0 without a word, every row 'ok'
    with pytest.raises(ct.ControlArgument,
                       match=r"build: the case's system 'driven' has inputs "
                             r"\['r'\] and the case no U to drive them"):
        nac.sweep(_driven, {'k': [1.0, 2.0]}, {'m': lambda r, c: 1.0},
                  TIMEPTS)


def test_sweep_drives_a_system_with_inputs_by_the_cases_U():
    # x' = -k x + r, r = 1: x(t) -> 1 / k, every run 'ok'
    T = np.linspace(0, 20, 201)

    def driven(k):
        case = _driven(k)
        return types.SimpleNamespace(sys=case.sys, X0=case.X0,
                                     U=np.ones(T.size))
    result = nac.sweep(driven, {'k': [1.0, 2.0]},
                       {'final': lambda r, c: float(r.states[0, -1])}, T)
    assert list(result.table['status']) == ['ok', 'ok']
    np.testing.assert_allclose(result.table['final'], [1.0, 0.5], rtol=1e-3)


@pytest.mark.parametrize("kwargs", [dict(step=2.0), dict(step=100.0),
                                    dict(solve_ivp_kwargs={'step': 1.5})])
@pytest.mark.parametrize("compiled", [None, False])
def test_a_step_longer_than_the_span_is_refused(vdp_loop, kwargs, compiled):
    # RK4 took one step, the state blew up and the error blamed G
    with pytest.raises(ct.ControlArgument,
                       match=r"step: RK4's fixed step .* is longer than the "
                             r"time span 0.2 \(T from 0 to 0.2\)"):
        nac.simulate(vdp_loop.sys, np.linspace(0, 0.2, 3),
                     X0=vdp_loop.initial_state([1.0, 1.0]), compiled=compiled,
                     **kwargs)


def test_rk4_step_longer_than_the_span_is_refused(vdp_loop):
    with pytest.raises(ValueError, match=r"step: RK4's fixed step 2 is "
                                         r"longer than the time span"):
        ct.input_output_response(
            vdp_loop.sys, np.linspace(0, 0.2, 3), 0,
            vdp_loop.initial_state([1.0, 1.0]), solve_ivp_method=nac.RK4,
            solve_ivp_kwargs={'step': 2.0})


def test_a_long_step_is_named_before_it_fails():
    ex = vdp.paper_example(tfinal=1.0)
    with pytest.raises(ct.ControlArgument,
                       match=r"step: RK4 with a fixed step=0.5, and "
                             r"the loop's fastest rate at the start is .* "
                             r"past RK4's stability limit 2.785"):
        nac.simulate(ex.loop.sys, np.linspace(0, 1, 11),
                     X0=ex.loop.initial_state([1.0, 1.0]), step=0.5)


@pytest.mark.parametrize("call, name", [
    (lambda c: nac.create_adaptive_loop(vdp.create_plant(), c, c,
                                        vdp.create_networks(),
                                        slack=vdp.SLACK), 'nominal_model'),
    (lambda c: nac.create_adaptive_loop(vdp.create_plant(), c, c,
                                        vdp.create_networks()),
     'nominal_model'),
    (lambda c: nac.split_model(c, slack=vdp.SLACK), 'sys'),
    (lambda c: nac.design_slack(c), 'model'),
    (lambda c: nac.score_slack(c, vdp.SLACK), 'model'),
])
@pytest.mark.parametrize("controller", [
    lambda: nac.create_lqr_controller(vdp.create_nominal_model(), Q=np.eye(2),
                                      R=1.0),
    lambda: ct.ss([], [], [], [[1.0, 2.0]], inputs=['xn[0]', 'xn[1]'],
                  outputs=['un[0]'], name='gain'),
])
def test_a_controller_given_as_the_model_is_named(call, name, controller):
    # it was read as a model of no states: "nstates: expected a positive
    # integer, got 0", or "has 2 controls for 0 states"
    with pytest.raises(ct.ControlArgument,
                       match=rf"{name}: expected a model with states, X' = "
                             r"f\(X, U\), got '.*', a static .* with no "
                             r"states"):
        call(controller())


def test_a_user_function_that_overflows_is_named_with_the_values():
    # math.exp of a run-away state raises OverflowError (numpy would give
    # inf): named as the block's, with the state, not python's bare error
    import math
    from neuroadapt_ctrl._user_blocks import _user_block
    plant = ct.nlsys(lambda t, x, u, p: [math.exp(x[0]) + u[0]], None,
                     states=['x[0]'], inputs=['u[0]'], outputs=['x[0]'],
                     name='plant')
    wrapped = _user_block(plant)
    assert wrapped.updfcn(0.0, np.array([1.0]), np.array([0.0]), {}) == \
        pytest.approx([math.e])
    with pytest.raises(nac.ControlSolveError, match=r"at t = 0, X = \[800\.?\]"
                       r".*plant's update function raised OverflowError "
                       r"\(math range error\) at values of 800: its arithmetic "
                       r"overflows there"):
        wrapped.updfcn(0.0, np.array([800.0]), np.array([0.0]), {})
    with pytest.raises(nac.ControlSolveError, match=r"the loop has diverged"):
        wrapped.updfcn(0.0, np.array([1e200]), np.array([0.0]), {})


def test_augment_names_its_time_points_inputs_and_a_nominal_loop_that_diverges():
    from neuroadapt_ctrl.systems import van_der_pol as vdp
    nominal = vdp.create_nominal_model()
    args = (vdp.create_plant(), nominal,
            nac.create_lqr_controller(nominal, Q=np.eye(2), R=1.0), [1.0, 1.0])
    T = np.linspace(0, 5, 501)
    for bad, kind, match in (
            (T[::-1], ct.ControlArgument, "timepts: expected strictly "
                                          "increasing"),
            ([0.0], ct.ControlDimension, "timepts: expected a vector of at "
                                         "least two"),
            (np.r_[T[:5], np.nan], ct.ControlArgument,
             "timepts: expected finite")):
        with pytest.raises(kind, match=match):
            nac.augment(*args, bad)
    with pytest.raises(ct.ControlArgument, match="U: expected finite"):
        nac.augment(*args, T, np.nan)
    # a controller of the wrong sign: the nominal loop diverges
    wrong = ct.ss([], [], [], [[5.0, 5.0]], inputs=['xn[0]', 'xn[1]'],
                  outputs=['un[0]'], name='wrong')
    with pytest.raises(ct.ControlArgument,
                       match=r"nominal_controller: the nominal loop .* cannot "
                             r"be run from x0 over timepts .* it must "
                             r"stabilise the nominal model"):
        nac.augment(args[0], nominal, wrong, [1.0, 1.0], T)
    # gamma: a number, not text or a bool
    for bad in ('fast', True):
        with pytest.raises(ct.ControlArgument, match="gamma: expected"):
            nac.augment(*args, T, gamma=bad)


def test_a_coarse_time_grid_gives_the_design_of_a_fine_one():
    # the region and the rates come from the nominal run seen densely, not
    # from the two times given
    from neuroadapt_ctrl.systems import van_der_pol as vdp
    nominal = vdp.create_nominal_model()
    args = (vdp.create_plant(), nominal,
            nac.create_lqr_controller(nominal, Q=np.eye(2), R=1.0), [1.0, 1.0])
    coarse = nac.augment(*args, [0.0, 15.0]).design
    fine = nac.augment(*args, np.linspace(0, 15, 1501)).design
    assert coarse.K == pytest.approx(fine.K, rel=1e-3)
    assert coarse.gamma == pytest.approx(fine.gamma, rel=1e-2)


@pytest.mark.parametrize("args, error, match", [
    (('warm', [1.0], [0.0], [1.0]), ct.ControlArgument,
     "x_centre: expected a numeric array"),
    (([1.0, 2.0], [1.0], [0.0], [1.0]), ct.ControlDimension,
     r"x_scale: expected one per entry of x_centre \(2\), got 1"),
    (([1.0], [0.0], [0.0], [1.0]), ct.ControlArgument,
     "x_scale: expected positive half-ranges"),
    (([1.0], [1.0], [0.0], [np.nan]), ct.ControlArgument,
     "u_scale: expected finite values"),
    (([1.0], [1.0], [0.0], [1.0], 'a note'), ct.ControlArgument,
     "notes: expected a tuple of str"),
])
def test_an_operating_region_built_directly_is_checked(args, error, match):
    with pytest.raises(error, match=match):
        nac.OperatingRegion(*args)


def test_augment_names_a_given_region_the_nominal_run_leaves_far_behind():
    # a region a billionth wide about the origin: accepted silently, the
    # features folded and the plant followed 23 times worse.  One that
    # covers the run gives no warning
    nominal = vdp.create_nominal_model()
    args = (vdp.create_plant(), nominal,
            nac.create_lqr_controller(nominal, Q=np.eye(2), R=1.0), [1.0, 1.0],
            np.linspace(0, 5, 501))
    with pytest.warns(UserWarning, match=r"region: the nominal loop's run "
                      r"reaches x\[0\] = 1.081, 1.08e\+09 half-ranges from the "
                      r"region's 0 \+- 1e-09;.*: the networks' features, "
                      r"normalised by the region, fold"):
        loop = nac.augment(*args, region=(([-1e-9, -1e-9], [1e-9, 1e-9]),
                                          ([-1e-9], [1e-9])))
    assert any("fold beyond pi/2" in line for line in loop.design.lines)
    with warnings.catch_warnings():
        warnings.simplefilter('error', UserWarning)
        nac.augment(*args, region=(([-2, -2], [2, 2]), ([-4], [4])))


def test_augment_names_a_region_of_another_size():
    nominal = vdp.create_nominal_model()
    args = (vdp.create_plant(), nominal,
            nac.create_lqr_controller(nominal, Q=np.eye(2), R=1.0), [1.0, 1.0],
            np.linspace(0, 5, 501))
    with pytest.raises(ct.ControlDimension, match=r"region: expected 2 "
                       r"states and 1 controls \(the nominal model's\), got "
                       r"3 and 1"):
        nac.augment(*args, region=nac.OperatingRegion(
            [0, 0, 0], [1, 1, 1], [0], [1]))
    with pytest.raises(ct.ControlArgument, match="region: expected an "
                       "OperatingRegion or a pair"):
        nac.augment(*args, region=5)
    # a pair that is no pair of bounds: named as the region
    with pytest.raises(ct.ControlArgument, match=r"region: x: expected a "
                       r"pair \(lower, upper\)"):
        nac.augment(*args, region=(0, 1))
    # the same region, of the right size, builds
    region = nac.OperatingRegion([0, 0], [1, 1], [0], [1])
    assert nac.augment(*args, region=region).design.region == region


@pytest.mark.parametrize("changes, match", [
    ({'networks': 'nets'}, "networks: expected a ChannelNetworks"),
    ({'m': 1.5}, "m: expected a positive integer"),
    ({'ns': -1}, "ns: expected a non-negative integer"),
    ({'Ka': -1.0}, "Ka: expected a positive number"),
    ({'dt': 'fast'}, "dt: expected a positive sample period"),
    ({'weight_step': 'rk4'}, "weight_step: expected one of"),
])
def test_learning_rate_bounds_names_its_arguments(changes, match):
    nets = nac.ChannelNetworks([nac.KroneckerBasis(x={0: 'trig'})])
    args = {'networks': nets, 'm': 1, 'ns': 0, 'Ka': 1.0, 'dt': 0.1} | changes
    with pytest.raises(ct.ControlArgument, match=match):
        nac.learning_rate_bounds(**args)


def vdp_blocks():
    nominal = vdp.create_nominal_model()
    return (vdp.create_plant(), nominal,
            nac.create_lqr_controller(nominal, Q=np.eye(2), R=1.0),
            vdp.create_networks())


def test_a_controller_that_reads_nothing_of_the_model_warns():
    plant, nominal, lqr, nets = vdp_blocks()
    gain = -np.ones((1, 2))
    misnamed = ct.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)),
                     gain, inputs=['x_n[0]', 'x_n[1]'], outputs=['un[0]'])
    with pytest.warns(UserWarning, match=r"nominal_controller: none of its "
                      r"inputs \['x_n\[0\]', 'x_n\[1\]'\] is an output of the "
                      r"nominal model \['xn\[0\]', 'xn\[1\]'\].*runs open"):
        loop = nac.create_adaptive_loop(plant, nominal, misnamed, nets,
                                        slack=vdp.SLACK)
    assert loop.sys.input_labels == ['x_n[0]', 'x_n[1]']
    with pytest.warns(UserWarning, match=r"reference: none of its outputs "
                      r"\['r\[0\]'.*nothing reads it"):
        nac.create_adaptive_loop(
            plant, nominal, lqr, nets, slack=vdp.SLACK,
            reference=nac.create_sinusoid_reference(1.0, size=2))
    with warnings.catch_warnings():         # named after the model: quiet
        warnings.simplefilter('error', UserWarning)
        nac.create_adaptive_loop(plant, nominal, lqr, nets, slack=vdp.SLACK)


def test_a_model_or_split_of_another_size_is_named():
    plant, nominal, lqr, nets = vdp_blocks()
    three = ct.nlsys(lambda t, x, u, p: -x, None, states=3, inputs=1,
                     outputs=3, name='nominal_model')
    with pytest.raises(ct.ControlDimension, match=r"plant: expected 3 "
                       r"states, 1 inputs and 3 outputs"):
        nac.create_adaptive_loop(plant, three, lqr, nets, slack=vdp.SLACK)
    with pytest.raises(ct.ControlDimension, match=r"plant: expected 3 states "
                       r"and 1 inputs \(the nominal model's\), got 2 and 1"):
        nac.augment(plant, three, lqr, [1.0, 1.0], TIMEPTS)
    with pytest.raises(ct.ControlDimension, match=r"split: a split of a "
                       r"model with 4 states and 2 inputs; nominal_model "
                       r"has 2 and 1"):
        nac.create_adaptive_loop(plant, nominal, lqr, nets, split=dp.create_split(
            dp.create_nominal_model()))


@pytest.mark.parametrize("option", [{'substeps': 8}, {'weight_step': 'euler'}])
def test_sampling_options_without_dt_are_named(option):
    key = next(iter(option))
    with pytest.raises(ct.ControlArgument, match=rf"{key}: it is of a "
                       rf"sampled loop; give dt"):
        nac.create_adaptive_loop(*vdp_blocks(), slack=vdp.SLACK, **option)
    # with dt, the same option builds
    nac.create_adaptive_loop(*vdp_blocks(), slack=vdp.SLACK, dt=0.05,
                             **option)


def test_augment_names_a_model_that_has_no_states():
    # a transfer function has no state to follow: named as the model, not
    # as a plant of "None states"
    nominal = vdp.create_nominal_model()
    lqr = nac.create_lqr_controller(nominal, Q=np.eye(2), R=1.0)
    T = np.linspace(0, 2, 201)
    with pytest.raises(ct.ControlArgument, match=r"nominal_model: expected "
                       r"a continuous-time NonlinearIOSystem, got "
                       r"TransferFunction"):
        nac.augment(vdp.create_plant(), ct.tf([1], [1, 1]), lqr, [1.0, 1.0],
                    T)
    with pytest.raises(ct.ControlArgument, match=r"plant: expected an "
                       r"InputOutputSystem, got 'plant'"):
        nac.augment('plant', nominal, lqr, [1.0, 1.0], T)


def test_augment_names_a_misspelt_keyword_before_designing():
    plant, nominal, lqr, _ = vdp_blocks()
    with pytest.raises(TypeError, match=r"augment\(\) got an unexpected "
                       r"keyword 'gama'"):
        nac.augment(plant, nominal, lqr, [1.0, 1.0], TIMEPTS, gama=3.0)


@pytest.mark.parametrize("option", [
    {'step': 0.001}, {'method': 'RK45'}, {'rtol': 1e-9},
    {'solve_ivp_kwargs': {'step': 0.01}}])
def test_integrator_options_on_a_sampled_loop_are_named(option):
    ex = vdp.paper_example(dt=0.03)
    t = 0.03 * np.arange(11)
    key = next(iter(option))
    with pytest.raises(ct.ControlArgument, match=rf"{key}: a discrete-time "
                       rf"system \(dt = 0.03\) is stepped at its period"):
        nac.simulate(ex.adaptive.sys, t, 0, ex.adaptive.X0, compiled=False,
                     **option)


def test_augment_reads_u_row_by_row_and_names_the_row():
    plant, nominal, _, _ = vdp_blocks()
    K, _, _ = ct.lqr(nominal.linearize([0, 0], [0]), np.eye(2), 1.0)
    ctrl, _ = ct.create_statefbk_iosystem(nominal, K)
    T = np.linspace(0, 2, 201)
    gap = np.zeros_like(T)
    gap[100] = np.nan
    with pytest.raises(ct.ControlArgument, match=r"U\[2\]: expected finite"):
        nac.augment(plant, nominal, ctrl, [0, 0.25], T,
                    [np.sin(T), np.cos(T), gap])
    with pytest.raises(ct.ControlDimension, match=r"U: expected a scalar or "
                       r"shape \(3, 201\).*got shape \(2, 201\)"):
        nac.augment(plant, nominal, ctrl, [0, 0.25], T, [np.sin(T), np.cos(T)])
    with pytest.raises(ct.ControlDimension, match=r"U\[0\] has 100 values "
                       r"where T has 201 times, so it reads as 100 constant "
                       r"inputs"):
        nac.augment(plant, nominal, ctrl, [0, 0.25], T,
                    [np.sin(T)[:100], np.cos(T)[:100], gap[:100]])


def test_a_split_function_that_gives_nan_mid_run_is_named():
    plant, nominal, lqr, nets = vdp_blocks()
    split = nac.split_model(nominal, slack=vdp.SLACK, g0=lambda t, x, p: (
        np.array([[0.0], [1.0]]) if x[0] > 0.7 else np.full((2, 1), np.nan)))
    loop = nac.create_adaptive_loop(plant, nominal, lqr, nets, split=split)
    with pytest.raises(nac.ControlSolveError, match=r"the model split's "
                       r"g0\(t, x, params\) returned non-finite values there "
                       r".*the cause is that function"):
        nac.simulate(loop.sys, np.linspace(0, 5, 501), 0,
                     loop.initial_state([1.0, 1.0]), compiled=False)


def test_tune_names_a_plant_of_another_size_and_a_failed_run():
    nominal = vdp.create_nominal_model()
    lqr = vdp.create_nominal_controller(nominal)
    T = np.linspace(0, 2, 201)
    three = ct.nlsys(lambda t, x, u, p: -x, None, states=3, inputs=1,
                     outputs=3, name='plant')
    with pytest.raises(ct.ControlDimension, match=r"plants\[1\]: expected 2 "
                       r"states and 1 inputs \(the nominal model's\), got 3"):
        nac.tune([vdp.create_plant(), three], nominal, lqr, [1.0, 1.0], T,
                 K=(1.0,), gamma=(1.0,))
    broken = ct.nlsys(lambda t, x, u, p: np.array([x[1], np.nan]), None,
                      states=['x[0]', 'x[1]'], inputs=['u[0]'],
                      outputs=['x[0]', 'x[1]'], name='plant')
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        with pytest.raises(ct.ControlArgument, match=r"no candidate is "
                           r"feasible.*2 of 2 runs failed, the first \(plant "
                           r"0\): .*the cause is in plant"):
            nac.tune([broken, broken], nominal, lqr, [1.0, 1.0], T,
                     K=(1.0,), gamma=(1.0,))


def test_tune_refuses_draws_from_a_list_of_plants():
    nominal = vdp.create_nominal_model()
    lqr = vdp.create_nominal_controller(nominal)
    with pytest.raises(ct.ControlArgument, match=r"runs: 4 draws, but plants "
                       r"is not a callable plants\(rng\)"):
        nac.tune([vdp.create_plant()], nominal, lqr, [1.0, 1.0],
                 np.linspace(0, 2, 201), runs=4)


def test_a_report_of_a_run_without_the_models_states_names_resp():
    ex = vdp.paper_example(tfinal=0.5, npoints=51)
    case = ex.loop.nominal_case([1.0, 1.0])
    alone = nac.simulate(case.sys, ex.timepts, 0, case.X0, compiled=False)
    for report in (lambda: nac.following_report(alone, ex.loop),
                   lambda: nac.following_error(alone)):
        with pytest.raises(ct.ControlArgument, match=r"resp: no signals "
                           r"xn\[i\] in the response, which .* needs; "
                           r"expected a simulation of an adaptive loop"):
            report()


def test_compilable_system_names_a_callback_that_is_no_function():
    with pytest.raises(ct.ControlArgument, match=r"updfcn: expected a "
                       r"function updfcn\(t, x, u, p\) or None, got 3"):
        nac.compilable_system(3)
    with pytest.raises(ct.ControlArgument, match=r"outfcn: expected a "
                       r"function outfcn\(t, x, u, p\) or None"):
        nac.compilable_system(None, 'y')


# --- a probe of the public API: each call was accepted, or failed deep ------

def _tutorial(plant_update=None, dt=None):
    """The tutorial's Van der Pol blocks; the plant's update replaced by
    `plant_update` (the model's own plus a cos term by default)."""
    def f(t, x, u, p):
        return np.array([x[1], (1 - x[0] ** 2) * x[1] - x[0]
                         + (1 + x[0] ** 2 + x[1] ** 2) * u[0]])

    def block(fun, x, u, name):
        return ct.nlsys(fun, None, states=[f'{x}[0]', f'{x}[1]'],
                        inputs=[f'{u}[0]'], outputs=[f'{x}[0]', f'{x}[1]'],
                        name=name)
    nominal = block(f, 'xn', 'un', 'nominal_model')
    plant = block(plant_update or (lambda t, x, u, p: f(t, x, u, p)
                                   + [0, -np.cos(x[1])]), 'x', 'u', 'plant')
    lqr = nac.create_lqr_controller(nominal, Q=np.eye(2), R=1.0)
    networks = nac.ChannelNetworks(nac.KroneckerBasis(
        x={0: 'trig', 1: 'trig'}, us={0: 'trig'}), nstates=2)
    return plant, nominal, lqr, networks


def _run_tutorial(loop, T=np.linspace(0, 1, 101)):
    return nac.simulate(loop.sys, T, 0, loop.initial_state([1.0, 1.0]),
                        compiled=False)


def test_networks_with_no_channel_are_named():
    # the first solve had failed in numba: "zero-size array to reduction"
    plant, nominal, lqr, _ = _tutorial()
    with pytest.raises(ct.ControlArgument, match=r"networks: no channel has "
                       r"a network \(every basis is None\)"):
        nac.create_adaptive_loop(plant, nominal, lqr,
                                 nac.ChannelNetworks([None, None]),
                                 slack=[[-10.0], [10.0]])


@pytest.mark.parametrize("value, kind, text", [
    (lambda f: (lambda t, x, u, p: f(t, x, u, p) + 1j), ct.ControlArgument,
     r"plant: its update function returned .* expected real numbers"),
    (lambda f: (lambda t, x, u, p: ['a', 'b']), ct.ControlArgument,
     r"plant: its update function returned \['a', 'b'\] .* expected real "
     r"numbers, one per state"),
])
def test_a_plant_that_returns_no_real_numbers_is_named(value, kind, text):
    # complex values were cast to real (numpy's ComplexWarning only), text
    # failed in numpy naming no block
    plant, nominal, lqr, networks = _tutorial()
    bad = ct.nlsys(value(plant.updfcn), None, states=plant.state_labels,
                   inputs=plant.input_labels, outputs=plant.output_labels,
                   name='plant')
    loop = nac.create_adaptive_loop(bad, nominal, lqr, networks,
                                    slack=[[-10.0], [10.0]])
    with pytest.raises(kind, match=text):
        _run_tutorial(loop)


def test_a_sampled_plant_may_return_a_column():
    # (n, 1) is one value per state, as the continuous loop reads it; the
    # sampled plant's RK4 had failed on the shape
    plant, nominal, lqr, networks = _tutorial()
    column = ct.nlsys(lambda t, x, u, p: plant.updfcn(t, x, u, p)[:, None],
                      None, states=plant.state_labels,
                      inputs=plant.input_labels,
                      outputs=plant.output_labels, name='plant')
    runs = []
    for block in (plant, column):
        loop = nac.create_adaptive_loop(block, nominal, lqr, networks,
                                        slack=[[-10.0], [10.0]], dt=0.05)
        runs.append(_run_tutorial(loop, 0.05 * np.arange(21)).states)
    np.testing.assert_array_equal(runs[0], runs[1])


def test_a_nominal_model_that_is_no_system_is_named():
    plant, _, lqr, networks = _tutorial()
    with pytest.raises(ct.ControlArgument, match=r"nominal_model: expected a "
                       r"continuous-time NonlinearIOSystem, got 'nominal'"):
        nac.create_adaptive_loop(plant, 'nominal', lqr, networks)


def test_a_nan_command_is_not_called_a_divergence():
    # python-control hands the loop a NaN xd; it had read "the loop has
    # diverged" at the plant's finite initial state
    _, nominal, _, networks = _tutorial()
    plant = _tutorial()[0]
    gain, _, _ = ct.lqr(nominal.linearize([0, 0], [0]), np.eye(2), 1.0)
    feedback, _ = ct.create_statefbk_iosystem(nominal, gain)
    loop = nac.create_adaptive_loop(plant, nominal, feedback, networks,
                                    slack=[[-10.0], [10.0]])
    T = np.linspace(0, 1, 101)
    with pytest.raises(nac.ControlSolveError, match=r"a non-finite value "
                       r"reached the controller: the plant's and the "
                       r"approximate system's states and the networks' "
                       r"output are finite, so a loop input"):
        ct.input_output_response(loop.sys, T, np.full((3, T.size), np.nan),
                                 loop.initial_state([0.0, 0.25]))


@pytest.mark.parametrize("follow", [[], [0.5], [-1], [True], 'x'])
def test_following_report_checks_follow_as_augment_does(follow):
    # [0.5] was read as state 0, [-1] and [True] as x[1], [] judged nothing
    plant, nominal, lqr, networks = _tutorial()
    loop = nac.create_adaptive_loop(plant, nominal, lqr, networks,
                                    slack=[[-10.0], [10.0]])
    resp = _run_tutorial(loop)
    with pytest.raises(ct.ControlArgument, match=r"follow: expected distinct "
                       r"state indices in \[0, 2\)"):
        nac.following_report(resp, loop, follow=follow, warn=False)


def test_following_report_of_one_sample_is_refused():
    # one sample has no range: each state's scale was read as 1, and both
    # judged off
    plant, nominal, lqr, networks = _tutorial()
    loop = nac.create_adaptive_loop(plant, nominal, lqr, networks,
                                    slack=[[-10.0], [10.0]])
    resp = nac.simulate(loop.sys, np.linspace(0, 1, 11), 0,
                        loop.initial_state([0.0, 0.25]),
                        evaluation_times=[1.0])
    with pytest.raises(ct.ControlArgument, match=r"resp: a run of 1 "
                       r"sample\(s\); expected at least two"):
        nac.following_report(resp, loop, warn=False)


@pytest.mark.parametrize("span, step", [(2.0, 2.0), (0.6, 0.3), (1.0, 1.0)])
def test_a_step_past_rk4s_stability_is_refused_before_the_run(span, step):
    # a short run at such a step ended on states of 1e19 to 1e32, finite,
    # with no error: the stability check ran only on a failure
    # (the README's loop: its fastest rate at the start is 13.5)
    nominal = vdp.create_nominal_model()
    basis = nac.KroneckerBasis(x={0: 'trig', 1: 'trig'}, us={0: 'trig'})
    loop = nac.create_adaptive_loop(
        vdp.create_plant(), nominal,
        nac.create_lqr_controller(nominal, Q=np.eye(2), R=1.0),
        nac.ChannelNetworks(basis, nstates=2),
        slack=nac.design_slack(nominal).C, K=1.0, gamma=10.0)
    with pytest.raises(ct.ControlArgument, match=rf"step: RK4 with a fixed "
                       rf"step={step:g}, .* past RK4's stability limit"):
        nac.simulate(loop.sys, np.linspace(0, span, 11), 0,
                     loop.initial_state([1.0, 1.0]), step=step)
    # and through python-control, with nac.RK4 as its solver
    with pytest.raises(ValueError, match=rf"step: RK4 with a fixed "
                       rf"step={step:g}, .* past RK4's stability limit"):
        ct.input_output_response(
            loop.sys, np.linspace(0, span, 11), 0,
            loop.initial_state([1.0, 1.0]), solve_ivp_method=nac.RK4,
            solve_ivp_kwargs={'step': step})


@pytest.mark.parametrize("x, u", [
    (np.zeros((100, 2)), np.zeros((1, 50))),    # x transposed
    (np.zeros((2, 0)), np.zeros((1, 0))),       # no sample
    ([[0.0, np.nan]], [[0.0, 1.0]]),
])
def test_a_region_of_a_trajectory_checks_its_shapes(x, u):
    with pytest.raises((ct.ControlArgument, ct.ControlDimension),
                       match=r"^(x, u: expected arrays \(n, N\) and \(m, N\)"
                       r"|x: expected finite values)"):
        nac.OperatingRegion.from_trajectory(x, u)


@pytest.mark.parametrize("count", [-1, 1.5, 'a', True])
def test_region_samples_count_is_checked(count):
    region = nac.OperatingRegion([0.0], [1.0], [0.0], [1.0])
    with pytest.raises(ct.ControlArgument, match="count: expected"):
        region.samples(count)


def test_a_sampled_example_has_its_samples_as_timepts():
    ex = vdp.paper_example(dt=0.02, tfinal=1.0)
    np.testing.assert_allclose(ex.timepts, 0.02 * np.arange(51), rtol=0,
                               atol=1e-15)
    nac.simulate(ex.adaptive.sys, ex.timepts, 0, ex.adaptive.X0,
                 compiled=False)


@pytest.mark.parametrize("call, match", [
    (lambda N: N.split('abc'), r"W: expected a numeric array of 9 weights"),
    (lambda N: N.output(np.zeros(N.nweights), [np.nan, 0.0]),
     r"x: expected finite values"),
    (lambda N: N.output(np.zeros(N.nweights), 'ab'),
     r"x: expected a numeric array"),
])
def test_channel_networks_name_bad_weights_and_states(call, match):
    N = nac.ChannelNetworks([None, nac.KroneckerBasis(x={0: 'trig',
                                                         1: 'trig'})])
    with pytest.raises(ct.ControlArgument, match=match):
        call(N)


@pytest.mark.parametrize("z", [None, np.nan, np.inf, 'a', 1j])
def test_a_factor_names_a_bad_argument(z):
    # None, NaN and inf had given [1, nan, nan]
    with pytest.raises(ct.ControlArgument, match=r"^z: expected"):
        nac.TrigFactor()(z)


def test_tune_names_bad_factors_and_plants():
    nominal = vdp.create_nominal_model()
    lqr = vdp.create_nominal_controller(nominal)
    T = np.linspace(0, 2, 201)
    with pytest.raises(ct.ControlArgument, match=r"K: expected a numeric "
                       r"array, got \('a',\)"):
        nac.tune([vdp.create_plant()], nominal, lqr, [1.0, 1.0], T, K=('a',))
    with pytest.raises(ct.ControlArgument, match=r"plants: expected a "
                       r"callable plants\(rng\) of one argument"):
        nac.tune(lambda: vdp.create_plant(), nominal, lqr, [1.0, 1.0], T,
                 runs=1)
    with pytest.raises(ct.ControlArgument, match=r"plants: expected a "
                       r"non-empty sequence of plants or a callable"):
        nac.tune('plant', nominal, lqr, [1.0, 1.0], T)


def test_the_learning_rate_bound_names_its_arguments():
    with pytest.raises(ct.ControlArgument, match=r"^dt: expected a positive "
                       r"sample period \(s\), got None$"):
        nac.stable_learning_rate(None, 1.0, 2.0)
    networks = _tutorial()[3]       # its basis reads us[0]
    with pytest.raises(ct.ControlDimension, match=r"bases\[0\]: us index 0 "
                       r"out of range .*nslack = 0"):
        nac.learning_rate_bounds(networks, 1, 0, 1.0, 0.1)


def test_a_slack_matrix_that_gives_nan_is_named():
    plant, nominal, lqr, networks = _tutorial()
    loop = nac.create_adaptive_loop(
        plant, nominal, lqr, networks,
        slack=lambda t, x, p: np.array([[np.nan], [10.0]]))
    with pytest.raises(ct.ControlArgument, match=r"at X = \[1\. 1\.\]: the "
                       r"model split's slack C\(t, x, params\) returned "
                       r"non-finite values"):
        loop.initial_state([1.0, 1.0])


@pytest.mark.parametrize("call", [
    lambda a: nac.create_adaptive_loop(*a, slack=[[-10.0], [10.0]], K=True),
    lambda a: nac.create_adaptive_loop(*a, slack=[[-10.0], [10.0]]
                                       ).initial_state([True, False]),
    lambda a: nac.OperatingRegion([True, False], [1.0, 1.0], [0.0], [1.0]),
])
def test_true_is_not_a_number(call):
    # K=True read as a gain of 1, a state [True, False] as [1, 0]
    with pytest.raises(ct.ControlArgument, match=r"expected a numeric array"):
        call(_tutorial())


@pytest.mark.parametrize("value", [np.inf, -np.inf, True])
def test_sweep_metric_of_no_finite_number_fails_its_row(value):
    with pytest.warns(RuntimeWarning, match="all 2 runs failed"):
        result = nac.sweep(decay, {'k': [1.0, 2.0]},
                           {'m': lambda resp, case: value}, TIMEPTS)
    assert list(result.table['status']) == ['failed', 'failed']
    assert "metrics['m']: " in result.table['reason'][0]


def test_an_input_to_a_system_without_inputs_is_refused():
    case = decay()
    with pytest.raises(ct.ControlArgument, match=r"U: the system has no "
                       r"inputs, got 5\.0"):
        nac.simulate(case.sys, TIMEPTS, 5.0, case.X0, compiled=False)
    nac.simulate(case.sys, TIMEPTS, 0.0, case.X0, compiled=False)


def test_a_step_far_too_fine_warns():
    # a run of 1e9 RK4 steps had started with no word
    from neuroadapt_ctrl.simulate import _step
    with pytest.warns(UserWarning, match=r"step: 1e-09 over the span 1 is "
                      r"1e\+09 RK4 steps"):
        _step(1e-9, None, TIMEPTS)


@pytest.mark.parametrize("spec, size", [
    ({'x': {i: 'trig' for i in range(40)}}, 3 ** 40),     # past int64
    ({'x': {i: nac.PolynomialFactor(10 ** 6) for i in range(4)}},
     (10 ** 6 + 1) ** 4),                                 # wraps to > 0
    ({'x': {i: 'trig' for i in range(20)}}, 3 ** 20),     # MemoryError
])
def test_a_basis_of_too_many_features_is_refused(spec, size):
    # its size had wrapped around int64; calling it failed deep in numpy
    with pytest.raises(ct.ControlDimension, match=(
            rf"KroneckerBasis: expected at most {nac.basis.MAX_FEATURES} "
            rf"features \(MAX_FEATURES\), got {size}, the product of the "
            rf"factors' sizes \(x: \d+ of size \d+\)")):
        nac.KroneckerBasis(**spec)
    basis = nac.KroneckerBasis(x={i: 'trig' for i in range(14)})
    assert basis.size == 3 ** 14 and isinstance(basis.size, int)


def _vdp_loop_parts():
    nominal = vdp.create_nominal_model()
    networks = nac.ChannelNetworks(nac.KroneckerBasis(
        x={0: 'trig', 1: 'trig'}, us={0: 'trig'}), nstates=2)
    return vdp.create_plant(), nominal, networks, nac.design_slack(nominal).C


@pytest.mark.parametrize("inputs, outputs, match", [
    (['xn[0]', 'xn[1]', 'xn[2]'], ['un[0]'],
     r"nominal_controller: input 'xn\[2\]' is numbered as the nominal "
     r"model's outputs \['xn\[0\]', 'xn\[1\]'\], beyond them \(the model "
     r"has 2 states\): no block feeds it, so it would be an input of the "
     r"loop"),
    (['xn[0]', 'xn[1]'], ['un[0]', 'un[1]'],
     r"nominal_controller: output 'un\[1\]' is numbered as the nominal "
     r"model's inputs \['un\[0\]'\], beyond them \(the model has 1 input\): "
     r"it feeds no input of the model, so it would be an output of the "
     r"loop"),
])
def test_a_controller_signal_beyond_the_model_is_refused(inputs, outputs,
                                                         match):
    # xn[2] had become a loop input, un[1] a loop output, with no word
    plant, nominal, networks, C = _vdp_loop_parts()
    controller = ct.nlsys(
        None, lambda t, x, u, p: -np.ones(len(outputs)) * (u[0] + u[1]),
        inputs=inputs, outputs=outputs, name='nc')
    with pytest.raises(ct.ControlDimension, match=match):
        nac.create_adaptive_loop(plant, nominal, controller, networks,
                                 slack=C)
    # other inputs and outputs still become the loop's
    controller = ct.nlsys(None, lambda t, x, u, p: [-u[0] - u[1] + u[2],
                                                    u[0]],
                          inputs=['xn[0]', 'xn[1]', 'r'],
                          outputs=['un[0]', 'e'], name='nc')
    loop = nac.create_adaptive_loop(plant, nominal, controller, networks,
                                    slack=C)
    assert loop.sys.input_labels == ['r'] and 'e' in loop.sys.output_labels


def test_a_discrete_controller_in_a_continuous_loop_is_refused():
    # python-control's "Systems have incompatible timebases" from deep inside
    plant, nominal, networks, C = _vdp_loop_parts()
    controller = ct.nlsys(None, lambda t, x, u, p: [-u[0] - u[1]],
                          inputs=['xn[0]', 'xn[1]'], outputs=['un[0]'],
                          dt=0.01, name='nc')
    with pytest.raises(ct.ControlArgument, match=(
            r"nominal_controller: expected a continuous-time "
            r"NonlinearIOSystem, got <NonlinearIOSystem nc: .*dt=0\.01>; "
            r"the loop is continuous-time \(no dt given\)")):
        nac.create_adaptive_loop(plant, nominal, controller, networks,
                                 slack=C)
    # sampled at its period it is a block of the loop, as before
    loop = nac.create_adaptive_loop(plant, nominal, controller, networks,
                                    slack=C, dt=0.01)
    assert loop.sys.dt == 0.01


@pytest.mark.parametrize("channel", [0, 1])
def test_the_papers_form_needs_a_network_where_the_slack_acts(channel):
    # a network on one channel of two, C on both: the loop ran and ended
    # far off the model (x[1] 0.06 off with a network on x[0] only)
    plant, nominal, networks, C = _vdp_loop_parts()
    bases = [networks.bases[0], networks.bases[1]]
    bases[channel] = None
    lacking = nac.ChannelNetworks(bases)
    lqr = nac.create_lqr_controller(nominal, Q=np.eye(2), R=1.0)
    with pytest.raises(ct.ControlArgument, match=(
            rf"networks: channel {channel} has no network \(bases\[{channel}"
            rf"\] is None\), yet the slack matrix acts on it \(C\[{channel}\]"
            rf" = .*\): in the paper's form \(virtual_slack=False\) the "
            rf"approximate system carries C Us in that channel, so the "
            rf"channel must learn")):
        nac.create_adaptive_loop(plant, nominal, lqr, lacking, slack=C)
    # with the slack kept out of the approximate system it builds, and so
    # does the paper's form where C does not act on the channel
    nac.create_adaptive_loop(plant, nominal, lqr, lacking, slack=C,
                             virtual_slack=True)
    unit = np.zeros((2, 1))
    unit[1 - channel] = 1.0
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')     # the slack pole of unit's C
        nac.create_adaptive_loop(plant, nominal, lqr, lacking, slack=unit)
    # a slack matrix of the state is not checked (see _check_slack_channels)
    nac.create_adaptive_loop(plant, nominal, lqr, lacking,
                             slack=lambda t, x, p: C)


@pytest.mark.parametrize("rhs, match", [
    (lambda t, x, u, p: np.array([np.nan, u[0]]),
     r"model: its update function returned non-finite values \[nan 0\.\] "
     r"at X = \[0\. 0\.\], U = \[0\.\], where df/dX and g0 are taken by "
     r"central differences of it"),
    (lambda t, x, u, p: np.array([x[1], np.sqrt(u[0])]),
     r"model: g0 \(no g0 given\) is the central differences of its update "
     r"function in U, and they are not finite at X = \[0\. 0\.\]: got "
     r".*nan.*; its update function returned non-finite values near U = "
     r"\[0\.\]"),
    (lambda t, x, u, p: np.array([x[1], np.sqrt(-x[0]) + u[0]]),
     r"model: df/dX is the central differences of its update function in "
     r"X, and they are not finite at X = \[0\. 0\.\], U = \[0\.\]"),
])
def test_a_model_that_returns_nan_is_named_not_g0(rhs, match):
    # the message had been "g0(t, x, params): expected finite values",
    # though no g0 was given
    model = ct.nlsys(rhs, None, states=2, inputs=1, outputs=2)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', RuntimeWarning)     # sqrt(-1e-6)
        with pytest.raises(ct.ControlArgument, match=match):
            nac.design_slack(model)
        with pytest.raises(ct.ControlArgument, match=match):
            nac.score_slack(model, [[1.0], [0.0]])


def test_free_with_one_slack_control_says_it_does_not_apply():
    # it had said "expected ... shape (2, q), 0 < q < 1", which no q meets
    with pytest.raises(ct.ControlArgument, match=(
            r"free: does not apply with one slack control \(n - m = 2 - 1 = "
            r"1\): C has a single column, so a direction it must contain "
            r"would be the whole of C and leave no slack pole to place")):
        nac.design_slack(vdp.create_nominal_model(), free=[[1], [0]])


@pytest.mark.parametrize("value, error, match", [
    (np.nan, ct.ControlArgument, r"safe_gain: expected finite values, got "
     r"nan"),
    ([[np.nan, 1.0]], ct.ControlArgument, r"safe_gain: expected finite "
     r"values"),
    (1.0, ct.ControlDimension, r"safe_gain: expected shape \(1, 2\), D of "
     r"the safe control: one row per control, one column per state \(a "
     r"scalar or a vector is not broadcast\), got shape \(\)"),
])
def test_a_nan_safe_gain_is_called_not_finite(value, error, match):
    # a scalar NaN had been told "expected shape (1, 2), got shape ()"
    plant, nominal, networks, C = _vdp_loop_parts()
    lqr = nac.create_lqr_controller(nominal, Q=np.eye(2), R=1.0)
    with pytest.raises(error, match=match):
        nac.create_adaptive_loop(plant, nominal, lqr, networks, slack=C,
                                 safe_gain=value)


# --- the nominal loop's first evaluation, in augment ---------------------------

def spring(rhs, prefix, u_name, name):
    """A mass on a spring (x, v) whose update function is `rhs`."""
    return ct.nlsys(rhs, None, states=[f'{prefix}[0]', f'{prefix}[1]'],
                    inputs=[u_name], outputs=[f'{prefix}[0]', f'{prefix}[1]'],
                    name=name)


def spring_rhs(t, x, u, p):
    return np.array([x[1], -4.0 * x[0] - 0.5 * x[1] + u[0]])


def spring_loop(model_rhs=spring_rhs, plant_rhs=spring_rhs, controller=None):
    model = spring(model_rhs, 'xn', 'un[0]', 'nominal_model')
    plant = spring(plant_rhs, 'x', 'u[0]', 'plant')
    lqr = controller or nac.create_lqr_controller(
        spring(spring_rhs, 'xn', 'un[0]', 'nominal_model'), Q=np.eye(2),
        R=1.0)
    return plant, model, lqr


def massed_spring():
    """A mass on a spring with declared parameters ``m`` and ``k``: the
    plant (``m = 1.5``), the model (``m = 1``) and an LQR on the model."""
    def rhs(t, x, u, p):
        return np.array([x[1], (-p['k'] * x[0] + u[0]) / p['m']])
    names = lambda s: [f'{s}[0]', f'{s}[1]']     # noqa: E731
    model = ct.nlsys(rhs, None, states=names('xn'), inputs=['un[0]'],
                     outputs=names('xn'), name='nominal_model',
                     params={'m': 1.0, 'k': 4.0})
    plant = ct.nlsys(rhs, None, states=names('x'), inputs=['u[0]'],
                     outputs=names('x'), name='plant',
                     params={'m': 1.5, 'k': 4.0})
    return plant, model, nac.create_lqr_controller(model, Q=np.eye(2), R=1.0)


@pytest.mark.parametrize("where, rhs, match", [
    # a NaN at x0 had stalled the nominal run's solver without a word
    ('model', lambda t, x, u, p: np.array([x[1], np.sqrt(x[0] - 1.0) + u[0]]),
     r"nominal_model: its update function .*returned non-finite values "
     r"\[ 0\. nan\] at t = 0, x = \[0\.5 0\. \]"),
    ('model', lambda t, x, u, p: np.array([x[1], -x[0], u[0]]),
     r"nominal_model: its update function .*returned shape \(3,\) .*"
     r"expected \(2,\)"),
    ('model', lambda t, x, u, p: [x[1], -4.0 * x[0] + u],
     r"nominal_model: its update function .*failed .*ValueError.* a list "
     r"holding an array .*is ragged: index the input \(u\[0\]\)"),
    ('plant', lambda t, x, u, p: [x[1], -4.0 * x[0] + u],
     r"plant: its update function returns no array of 2 values .*a list "
     r"holding an array .*index the input \(u\[0\]\)"),
])
@pytest.mark.filterwarnings("ignore:invalid value encountered")
def test_a_model_that_fails_at_the_start_is_named(where, rhs, match):
    plant, model, lqr = spring_loop(
        **{'model_rhs' if where == 'model' else 'plant_rhs': rhs})
    with pytest.raises(ct.ControlArgument, match=match):
        nac.augment(plant, model, lqr, [0.5, 0.0], np.linspace(0, 1, 101))


@pytest.mark.parametrize("output, match", [
    # python-control reads a static controller's NaN as "algebraic loop"
    (lambda t, x, u, p: np.array([np.nan]),
     r"nominal_controller: its output function returned non-finite values "
     r"\[nan\] at t = 0, x = \[\], u = \[0\.5 0\. \]"),
    (lambda t, x, u, p: np.array([-u[0], -u[1]]),
     r"nominal_controller: its output function returned shape \(2,\) .*"
     r"expected \(1,\)"),
])
def test_a_nominal_controller_that_fails_at_the_start_is_named(output, match):
    controller = ct.nlsys(None, output, inputs=['xn[0]', 'xn[1]'],
                          outputs=['un[0]'], name='ctrl')
    plant, model, _ = spring_loop()
    with pytest.raises(ct.ControlArgument, match=match):
        nac.augment(plant, model, controller, [0.5, 0.0],
                    np.linspace(0, 1, 101))


def test_augments_params_are_the_nominal_loops_by_name():
    # a key no block of the nominal loop reads had changed nothing, silently
    plant, model, lqr = massed_spring()
    T = np.linspace(0, 1, 101)
    for key in ('mm', 'nominal_model.m'):
        with pytest.raises(ct.ControlArgument, match=rf"params: '{key}' is no "
                           r"parameter of the nominal model or the nominal "
                           r"controller \(theirs: \['k', 'm'\]\)"):
            nac.augment(plant, model, lqr, [0.5, 0.0], T, params={key: 2.0})
    loop = nac.augment(plant, model, lqr, [0.5, 0.0], T, params={'m': 2.0})
    assert "params: the nominal run and the design at {'m': 2.0}; the " \
        "loop's blocks keep their own values unless nac.simulate is given " \
        "them ('<block name>.<parameter>', as 'nominal_model.m')" in \
        str(loop.design)


def test_a_gain_given_far_beyond_the_loops_rates_warns_of_its_steps():
    # K = 1e6 on a spring whose LQR moves at about 1 1/s: a step of 2.5e-8
    # and 4e7 RK4 steps, a run of hours with no word why
    plant, model, lqr = spring_loop()
    T = np.linspace(0, 1, 101)
    with pytest.warns(UserWarning, match=r"step: the gains given \(K = 1e\+06,"
                      r" Ka = 4e\+06, against the nominal loop's fastest pole "
                      r"rate .*\) set RK4's step to 2\.5e-08.*4e\+07 steps"):
        nac.augment(plant, model, lqr, [0.5, 0.0], T, K=1e6)
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        nac.augment(plant, model, lqr, [0.5, 0.0], T)


def test_a_baseline_that_is_not_the_nominal_controller_alone_is_named():
    # a model_case run had been blamed on resp; the adaptive run itself and
    # a run from another state had been compared as if baselines
    plant, model, lqr = spring_loop()
    T, x0 = np.linspace(0, 1, 101), [0.5, 0.0]
    loop = nac.augment(plant, model, lqr, x0, T)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', nac.CompiledPathWarning)
        resp = nac.simulate(loop.sys, T, 0.0, loop.initial_state(x0))
        runs = {name: nac.simulate(case.sys, T, 0.0, case.X0) for name, case
                in (('model', loop.model_case(x0)),
                    ('elsewhere', loop.nominal_case([0.1, 0.0])))}
    for baseline, match in (
            (runs['model'], r"baseline: no signals x\[i\] \(its outputs: "
             r"\['xn\[0\]', 'xn\[1\]', 'un\[0\]'\]\); expected a run of the "
             r"nominal controller alone on the plant \(loop.nominal_case\): a"
             r" loop.model_case run is the reference xn, not a baseline"),
            (resp, r"baseline: a run of an adaptive loop \(it has signals "
             r"xn\[i\]\)"),
            (runs['elsewhere'], r"baseline: starts at x = \[0\.1 0\. \], "
             r"resp at \[0\.5 0\. \]; .*from the same initial state")):
        with pytest.raises(ct.ControlArgument, match=match):
            nac.following_report(resp, loop, baseline=baseline, warn=False)


def test_a_nominal_loop_that_grows_away_is_named():
    # an LQR designed on another model leaves this one unstable (about +9.6
    # 1/s at the end): the run stays finite over a second, and the region
    # and the gains had been taken from it without a word
    def unstable(t, x, u, p):
        return np.array([x[1], 100.0 * x[0] + u[0]])
    plant, model, lqr = spring_loop(model_rhs=unstable, plant_rhs=unstable)
    with pytest.warns(UserWarning, match=r"nominal_controller: the nominal "
                      r"loop grows away from x0 .* and its linearisation at "
                      r"the end has a pole at 9\.\d+: the controller does not "
                      r"stabilise the nominal model"):
        nac.augment(plant, model, lqr, [0.5, 0.0], np.linspace(0, 1, 101))


def test_augment_with_a_slack_matrix_of_unstable_poles_warns():
    # create_adaptive_loop warned of it; augment, with the same C, had not
    plant, model, lqr = spring_loop()
    with pytest.warns(UserWarning, match=r"slack: C puts a slack pole at 1 at "
                      r"X = \[.*\], U = \[.*\] \(a non-negative real part\)"):
        nac.augment(plant, model, lqr, [0.5, 0.0], np.linspace(0, 1, 101),
                    slack=[[10.0], [10.0]])


def test_the_nominal_controllers_state_is_given_by_its_role():
    # python-control names an integral-action controller 'sys[4]' or so:
    # initial_state(x0, nominal_controller=...) had been refused
    plant, model, _ = spring_loop()
    C = np.array([[1.0, 0.0]])
    gain, _, _ = ct.lqr(model.linearize([0, 0], [0]), np.eye(3), 1.0,
                        integral_action=C)
    pi, _ = ct.create_statefbk_iosystem(model, gain, integral_action=C)
    T = np.linspace(0, 1, 101)
    U = [0.2 + 0 * T, 0 * T, 0.8 + 0 * T]
    loop = nac.augment(plant, model, pi, [0.0, 0.0], T, U)
    by_name = {pi.name: [0.3]}
    assert np.array_equal(
        loop.initial_state([0.0, 0.0], nominal_controller=[0.3]),
        loop.initial_state([0.0, 0.0], **by_name))
    assert np.array_equal(
        loop.nominal_case([0.0, 0.0], nominal_controller=[0.3]).X0,
        loop.nominal_case([0.0, 0.0], **by_name).X0)
    assert not np.array_equal(
        loop.initial_state([0.0, 0.0], nominal_controller=[0.3]),
        loop.initial_state([0.0, 0.0]))
    with pytest.raises(TypeError, match=r"got the nominal_controller's state "
                       r"twice"):
        loop.initial_state([0.0, 0.0], nominal_controller=[0.3], **by_name)


def test_a_model_that_clips_before_the_operating_input_is_named():
    # the nominal loop asks up to 0.53 of a model that clips at 0.2: flat
    # at the operating input, g0 was "zero over the region", with no word
    # of the clip.  With its bounds as input_limits the loop builds and runs
    def clipped(t, x, u, p):
        return np.array([x[1], -4.0 * x[0] - 0.5 * x[1]
                         + np.clip(u[0], -0.2, 0.2)])
    plant, model, lqr = spring_loop(model_rhs=clipped, plant_rhs=clipped)
    lqr = nac.create_lqr_controller(spring(spring_rhs, 'xn', 'un[0]',
                                           'nominal_model'),
                                    Q=np.eye(2) * 100, R=1.0)
    T = np.linspace(0, 1, 101)
    with pytest.raises(ct.ControlArgument, match=r"nominal_model: g0 is zero "
                       r"over the region at the operating input U0 = .*it "
                       r"clips or saturates them before U0.*input_limits= "
                       r"with those bounds"):
        nac.augment(plant, model, lqr, [0.5, 0.0], T)
    with pytest.warns(UserWarning, match="input_limits: the nominal loop"):
        loop = nac.augment(plant, model, lqr, [0.5, 0.0], T,
                           input_limits=([-0.2], [0.2]))
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', nac.CompiledPathWarning)
        resp = nac.simulate(loop.sys, T, 0.0, loop.initial_state([0.5, 0.0]))
    assert np.all(np.isfinite(resp.states))


def test_an_initial_state_far_outside_the_design_region_warns():
    plant, model, lqr = spring_loop()
    loop = nac.augment(plant, model, lqr, [0.5, 0.0], np.linspace(0, 1, 101))
    with pytest.warns(UserWarning, match=r"x0: x\[0\] = 100 lies far outside "
                      r"the operating region the loop was designed in \(x\[0\]"
                      r": 0\.\d+ \+- 0\.\d+\)"):
        loop.initial_state([100.0, 0.0])
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        loop.initial_state([0.5, 0.0])
        loop.initial_state([0.4, 0.05])


@pytest.mark.parametrize("value", [0, -1, 1.5, True])
def test_a_bad_iteration_limit_is_named_on_an_affine_loop_too(value):
    # a non-affine loop refused it; an affine one, whose solve does not
    # iterate, had taken it silently
    plant, model, lqr = spring_loop()
    T = np.linspace(0, 1, 101)
    loop = nac.augment(plant, model, lqr, [0.5, 0.0], T)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', nac.CompiledPathWarning)
        with pytest.raises(ct.ControlArgument, match=r"nac_maxiter"):
            nac.simulate(loop.sys, T, 0.0, loop.initial_state([0.5, 0.0]),
                         params={'nac_maxiter': value})


@pytest.mark.parametrize("limits, match", [
    # text had been read as numbers; equal bounds had warned of limits
    # [0, 0] before being refused
    (('-1', '1'), r"input_limits\[0\]: expected a number or 1 numbers"),
    ((True, 2.0), r"input_limits\[0\]: expected a number or 1 numbers"),
    ((0.0, 0.0), r"input_limits: expected lower < upper"),
])
def test_augments_input_limits_are_checked_before_they_are_read(limits,
                                                                 match):
    plant, model, lqr = spring_loop()
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        with pytest.raises(ct.ControlArgument, match=match):
            nac.augment(plant, model, lqr, [0.5, 0.0],
                        np.linspace(0, 1, 101), input_limits=limits)


def test_a_case_takes_its_inputs_as_U_or_inputs():
    # Case.simulate(T, inputs=U) had raised "multiple values for argument"
    plant, model, lqr = spring_loop()
    T = np.linspace(0, 1, 101)
    U = [0.1 + 0 * T, 0 * T, 0.4 + 0 * T]
    gain, _, _ = ct.lqr(model.linearize([0, 0], [0]), np.eye(2), 1.0)
    ctrl, _ = ct.create_statefbk_iosystem(model, gain)
    loop = nac.augment(plant, model, ctrl, [0.0, 0.0], T, U)
    case = loop.nominal_case([0.0, 0.0])
    a, b = case.simulate(T, U), case.simulate(T, inputs=U)
    assert np.array_equal(a.states, b.states) and np.any(a.states != 0)
    with pytest.raises(TypeError, match="got the inputs twice"):
        case.simulate(T, U, inputs=U)


def test_a_nominal_case_run_names_a_block_key_that_changes_nothing():
    # nac.simulate of loop.nominal_case had taken 'plant.mm' silently
    plant, model, lqr = massed_spring()
    T = np.linspace(0, 1, 101)
    case = nac.augment(plant, model, lqr, [0.5, 0.0], T).nominal_case(
        [0.5, 0.0])
    with pytest.raises(ct.ControlArgument, match=r"params: 'plant.mm' is no "
                       r"parameter of plant; it declares \['k', 'm'\]"):
        nac.simulate(case.sys, T, 0.0, case.X0, params={'plant.mm': 2.0})
    heavier = nac.simulate(case.sys, T, 0.0, case.X0, params={'plant.m': 3.0})
    assert not np.allclose(heavier.states,
                           nac.simulate(case.sys, T, 0.0, case.X0).states)


def test_the_ragged_list_hint_applied_builds_the_loop():
    # the hint says to index the input: [x[1], -4 x[0] + u[0]] builds
    plant, model, lqr = spring_loop(
        model_rhs=lambda t, x, u, p: [x[1], -4.0 * x[0] - 0.5 * x[1] + u[0]])
    loop = nac.augment(plant, model, lqr, [0.5, 0.0], np.linspace(0, 1, 101))
    assert loop.design.K > 0


def test_the_design_lines_params_given_to_simulate_reach_the_model():
    # the design line says the loop's blocks keep their own values unless
    # simulate is given them as '<block name>.<parameter>': so given, the
    # model runs at them
    plant, model, lqr = massed_spring()
    T, x0 = np.linspace(0, 1, 101), [0.5, 0.0]
    loop = nac.augment(plant, model, lqr, x0, T, params={'m': 2.0})
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', nac.CompiledPathWarning)
        runs = [nac.simulate(loop.sys, T, 0.0, loop.initial_state(x0),
                             params=params)
                for params in (None, {'nominal_model.m': 2.0})]
    from neuroadapt_ctrl.region import nominal_run
    nominal = nominal_run(model, lqr, x0, T, params={'m': 2.0})[1]
    xn = [nac.signal(run, 'xn[0]') for run in runs]
    assert not np.allclose(xn[0], xn[1], atol=1e-3)
    # the nominal loop at m = 2 (augment's own RK45 run of it) against the
    # loop's RK4: 5e-4, a thousandth of the 0.5 start, is far above both
    # integration errors and far below the 1.0 -> 2.0 mass's difference
    assert np.allclose(xn[1], np.interp(T, nominal.time, nominal.outputs[0]),
                       atol=5e-4)
