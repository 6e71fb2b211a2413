"""The loop compiled whole (neuroadapt_ctrl.compiled): the same results as
the block diagram, the Python path's own errors, and a named fallback."""

import copy
import pickle
import warnings

import numpy as np
import pytest
import control as ct

import neuroadapt_ctrl as nac
from neuroadapt_ctrl import _kernels, compiled, drivers
from neuroadapt_ctrl.systems import double_pendulum, van_der_pol

needs_numba = pytest.mark.skipif(not _kernels.available(),
                                 reason="the compiled path needs numba")
RK4 = dict(solve_ivp_method=nac.RK4, solve_ivp_kwargs={'step': 0.01})


def block_diagram(sys, T, X0, **kwargs):
    """The reference: loop.sys through python-control, unfused, in Python."""
    return ct.input_output_response(sys, T, 0, X0, return_x=True, **RK4,
                                    **kwargs)


def assert_same(resp, ref, atol=1e-9):
    """States and outputs to `atol`, but ``solver_rate``: the ratio of the
    last two fixed-point step lengths, both near rounding at convergence, so
    a ratio of rounding errors, not a result (it is compared loosely)."""
    assert resp.output_labels == ref.output_labels
    np.testing.assert_allclose(resp.states, ref.states, rtol=0, atol=atol)
    keep = [i for i, label in enumerate(ref.output_labels)
            if label != 'solver_rate']
    np.testing.assert_allclose(resp.outputs[keep], ref.outputs[keep], rtol=0,
                               atol=atol)
    np.testing.assert_allclose(nac.signal(resp, 'solver_rate'),
                               nac.signal(ref, 'solver_rate'), atol=1e-3)


# --- a small loop of our own, with a g0 by central differences ---------------

def drift_plant(t, x, u, p):
    """x' = -x + u + offset (the model lacks the offset)."""
    return np.array([-x[0] + np.tanh(u[0]) + p[0]])


def drift_model(t, x, u, p):
    return np.array([-x[0] + np.tanh(u[0])])


def scalar_model(fun, name='nominal_model', prefix='xn', **keywords):
    """A one-state compilable system, states and output ``<prefix>[0]``."""
    return nac.compilable_system(
        fun, states=[f'{prefix}[0]'], inputs=['un[0]' if prefix == 'xn'
                                              else 'u[0]'],
        outputs=[f'{prefix}[0]'], name=name, **keywords)


def scalar_loop(**options):
    plant = scalar_model(drift_plant, 'plant', 'x', params={'offset': 0.5})
    nominal = scalar_model(drift_model)
    lqr = nac.create_lqr_controller(nominal, Q=1, R=1)
    nets = nac.ChannelNetworks([nac.KroneckerBasis(x={0: 'trig'})])
    return nac.create_adaptive_loop(plant, nominal, lqr, nets, gamma=20,
                                    **options)


@needs_numba
@pytest.mark.parametrize('example, tfinal', [(van_der_pol, 15.0),
                                             (double_pendulum, 5.0)])
def test_compiled_simulation_equals_the_block_diagram(example, tfinal):
    ex = example.paper_example(tfinal=tfinal, npoints=int(100 * tfinal) + 1)
    resp = nac.simulate(ex.adaptive.sys, ex.timepts, 0, ex.adaptive.X0,
                        return_states=True, compiled=True)
    assert_same(resp, block_diagram(ex.loop.diagram, ex.timepts,
                                    ex.adaptive.X0))


@needs_numba
def test_the_fused_loop_through_python_control_runs_compiled():
    ex = van_der_pol.paper_example(tfinal=3.0, npoints=301)
    fused = nac.fuse(ex.adaptive.sys, compiled=True)
    resp = ct.input_output_response(fused, ex.timepts, 0, ex.adaptive.X0,
                                    return_x=True, **RK4)
    assert isinstance(fused._fast_rates, compiled.CompiledRates)
    assert fused._fast_rates.checked
    assert_same(resp, block_diagram(ex.loop.diagram, ex.timepts,
                                    ex.adaptive.X0))


@needs_numba
def test_params_reach_the_compiled_blocks():
    loop = scalar_loop()
    T = np.linspace(0, 5, 501)
    X0 = loop.initial_state([1.0])
    params = {'plant.offset': -0.8, 'nac_gamma': 5.0, 'nac_K': 2.0}
    resp = nac.simulate(loop.sys, T, 0, X0, params=params, compiled=True,
                        return_states=True)
    assert_same(resp, block_diagram(loop.diagram, T, X0, params=params))
    default = nac.simulate(loop.sys, T, 0, X0, compiled=True)
    assert np.abs(default.outputs - resp.outputs).max() > 1e-3


@needs_numba
def test_inputs_reach_the_compiled_loop():
    loop = scalar_loop(adaptation_input=True)
    T = np.linspace(0, 4, 401)
    adapt = (T > 2).astype(float)
    X0 = loop.initial_state([1.0])
    resp = nac.simulate(loop.sys, T, adapt, X0, compiled=True,
                        return_states=True)
    ref = ct.input_output_response(loop.sys, T, adapt, X0, return_x=True,
                                   **RK4)
    assert_same(resp, ref)
    W = resp.states[-loop.networks.nweights:]
    assert np.all(W[:, T <= 2] == 0) and np.abs(W[:, -1]).max() > 1e-3


def blowup_plant(t, x, u, p):
    """x' = u + 3 x^2: blows up in finite time without control."""
    return np.array([u[0] + 3 * x[0] ** 2])


def integrator_model(t, x, u, p):
    return np.array([u[0]])


@needs_numba
@pytest.mark.parametrize('gamma, cause', [
    pytest.param(1.0, 'the loop is diverging', marks=pytest.mark.slow),
    (1e6, 'raise nac_maxiter')])
def test_a_failed_solve_raises_the_python_paths_error(gamma, cause):
    plant = scalar_model(blowup_plant, 'plant', 'x')
    nominal = scalar_model(integrator_model)
    loop = nac.create_adaptive_loop(
        plant, nominal, nac.create_lqr_controller(nominal, Q=1, R=1),
        nac.ChannelNetworks([nac.KroneckerBasis(x={0: 'trig'},
                                                u={0: 'trig'})]),
        gamma=gamma, on_failure='raise')
    T = np.arange(0, 10, 0.01)
    X0 = loop.initial_state([1.0])
    with pytest.raises(nac.ControlSolveError, match=cause) as python:
        nac.simulate(loop.sys, T, 0, X0, compiled=False)
    with pytest.raises(nac.ControlSolveError) as fast:
        nac.simulate(loop.sys, T, 0, X0, compiled=True)
    assert str(fast.value) == str(python.value)


@needs_numba
def test_an_adapt_input_out_of_range_is_the_python_paths_error():
    loop = scalar_loop(adaptation_input=True)
    T = np.linspace(0, 1, 101)
    with pytest.raises(ct.ControlArgument, match=r"input 'adapt' must be in "
                       r"\[0, 1\]"):
        nac.simulate(loop.sys, T, 1.5, loop.initial_state([1.0]),
                     compiled=True)


def python_plant_loop():
    plant = ct.nlsys(lambda t, x, u, p: -x + u, None, states=['x[0]'],
                     inputs=['u[0]'], outputs=['x[0]'], name='plant')
    nominal = ct.nlsys(lambda t, x, u, p: -x + u, None, states=['xn[0]'],
                       inputs=['un[0]'], outputs=['xn[0]'],
                       name='nominal_model')
    lqr = nac.create_lqr_controller(nominal, Q=1, R=1)
    nets = nac.ChannelNetworks([nac.KroneckerBasis(x={0: 'trig'})])
    return nac.create_adaptive_loop(plant, nominal, lqr, nets)


def test_every_block_without_a_compiled_form_is_named():
    # the plant and the model both in Python: one notice names both (and
    # the blocks that carry the model), the remedy once
    loop = python_plant_loop()
    T = np.linspace(0, 1, 11)
    expected = (r"block 'plant': its update function, '.*<lambda>', is a "
                r"Python function; block 'nominal_model': .*; block "
                r"'controller': .* \(make each numba-compilable with "
                r"nac.compilable" if _kernels.available() else
                r"numba is not installed")
    with pytest.warns(compiled.CompiledPathWarning,
                      match=r"simulate: adaptive_loop runs on the "
                      r"Python path: " + expected):
        resp = nac.simulate(loop.sys, T, 0, loop.initial_state([1.0]))
    assert resp.success
    with pytest.raises(ct.ControlArgument, match=r"compiled: "
                       r"adaptive_loop has no compiled path: "
                       + expected):
        nac.simulate(loop.sys, T, 0, loop.initial_state([1.0]),
                     compiled=True)
    with warnings.catch_warnings():
        warnings.simplefilter('error')      # asked for Python: no notice
        nac.simulate(loop.sys, T, 0, loop.initial_state([1.0]),
                     compiled=False)


@needs_numba
def test_a_function_numba_cannot_compile_falls_back_with_a_notice():
    table = {'gain': -1.0}

    def uncompilable(t, x, u, p):           # reads a dict: not numba's
        return np.array([table['gain'] * x[0] + u[0]])
    plant = scalar_model(uncompilable, 'plant', 'x')
    nominal = scalar_model(drift_model)
    loop = nac.create_adaptive_loop(
        plant, nominal, nac.create_lqr_controller(nominal, Q=1, R=1),
        nac.ChannelNetworks([nac.KroneckerBasis(x={0: 'trig'})]))
    T = np.linspace(0, 2, 201)
    X0 = loop.initial_state([1.0])
    with pytest.warns(compiled.CompiledPathWarning,
                      match=r"runs on the Python path: numba cannot compile "
                      r"it: in .*uncompilable: ") as caught:
        resp = nac.simulate(loop.sys, T, 0, X0, return_states=True)
    print(caught[0].message)
    assert_same(resp, block_diagram(loop.diagram, T, X0))
    with pytest.raises(ct.ControlArgument, match=r"compiled: .* has no "
                       r"compiled path: numba cannot compile it: in "
                       r".*uncompilable"):
        nac.simulate(loop.sys, T, 0, X0, compiled=True)


@needs_numba
def test_an_unmarked_helper_is_named():
    def helper(x):
        return -x

    def plant_rhs(t, x, u, p):
        return np.array([helper(x[0]) + u[0]])
    loop = nac.create_adaptive_loop(
        scalar_model(plant_rhs, 'plant', 'x'), scalar_model(drift_model),
        nac.create_lqr_controller(scalar_model(drift_model), Q=1, R=1),
        nac.ChannelNetworks([nac.KroneckerBasis(x={0: 'trig'})]))
    with pytest.raises(ct.ControlArgument, match=r"numba cannot compile it: "
                       r"in .*plant_rhs: 'helper' has no numba type \(a "
                       r"helper function: mark it with nac.jitable"):
        nac.simulate(loop.sys, np.linspace(0, 1, 11), 0,
                     loop.initial_state([1.0]), compiled=True)


def test_a_dotted_parameter_of_no_block_is_named():
    loop = scalar_loop()
    with pytest.raises(ct.ControlArgument, match=r"params: 'plnt.offset' "
                       r"names no block of the loop: 'plnt' is not one of "
                       r"\['adaptive_law', .*'plant'\]"):
        nac.simulate(loop.sys, [0, 0.1], 0, loop.initial_state([1.0]),
                     params={'plnt.offset': 1.0})


def test_an_index_past_p_names_the_declared_parameters():
    def reads_two(t, x, u, p):
        return np.array([-p[0] * x[0] + p[1] * u[0]])
    sys = nac.compilable_system(reads_two, params={'a': 1.0}, states=1,
                                inputs=1, outputs=1)
    with pytest.raises(IndexError, match=r"p holds the 1 parameters "
                       r"\['a'\], in that order"):
        sys.dynamics(0.0, [1.0], [1.0])


@pytest.mark.slow
def test_the_generated_module_runs_as_plain_python_too():
    # the module's functions uncompiled (numba or not): the same results
    loop = scalar_loop()
    fused = nac.fuse(loop.sys)
    T = np.linspace(0, 2, 201)
    X0 = loop.initial_state([1.0])
    module = compiled._Module()
    glue, forms = compiled._glue(fused._plan, module)
    text = module.text(glue).replace(
        "from neuroadapt_ctrl.compiled import jit_cached as jit, "
        "inline_cached as inline", "jit = inline = lambda fun: fun").replace(
        "from neuroadapt_ctrl.compilable import jit as user_jit",
        "user_jit = lambda fun: fun")
    assert "user_jit = lambda" in text and "jit = inline = lambda" in text
    loaded = dict(module.namespace, __name__='plain_loop')
    exec(compile(text, "<plain loop>", 'exec'), loaded)
    fused._update_params({})
    data = tuple(found.pack(block._current_params) for found, block in forms)
    states, outputs, count, code, _, _ = drivers.run_rk4(
        loaded['rates'], T, np.zeros((0, T.size)), X0, T, 0.01, data,
        np.zeros(1))
    ref = block_diagram(loop.diagram, T, X0)
    assert code == 0 and count == T.size
    np.testing.assert_allclose(states, ref.states, rtol=0, atol=1e-9)
    np.testing.assert_allclose(outputs, ref.outputs, rtol=0, atol=1e-9)


@needs_numba
def test_a_module_level_loop_is_cached_on_disk(tmp_path, monkeypatch):
    monkeypatch.setenv('NEUROADAPT_CACHE_DIR', str(tmp_path))
    monkeypatch.setattr(compiled, '_MODULES', {})
    loop = scalar_loop()
    fast = compiled.compiled_loop(nac.fuse(loop.sys))
    files = sorted(p.name for p in tmp_path.glob('neuroadapt_ctrl_loop_*.py'))
    assert len(files) == 1 and fast.source in (tmp_path / files[0]).read_text()
    # a lambda plant is compiled from memory, nothing written
    nominal = scalar_model(drift_model)
    plant = scalar_model(lambda t, x, u, p: -x + u, 'plant', 'x')
    other = nac.create_adaptive_loop(
        plant, nominal, nac.create_lqr_controller(nominal, Q=1, R=1),
        nac.ChannelNetworks([nac.KroneckerBasis(x={0: 'trig'})]))
    compiled.compiled_loop(nac.fuse(other.sys))
    assert len(list(tmp_path.glob('neuroadapt_ctrl_loop_*.py'))) == 1


@needs_numba
def test_a_copy_shares_the_compiled_code_and_keeps_its_own_params():
    loop = scalar_loop()
    fused = nac.fuse(loop.sys)
    T = np.linspace(0, 2, 201)
    X0 = loop.initial_state([1.0])
    nac.simulate(fused, T, 0, X0, compiled=True)
    copied = copy.copy(fused)
    assert copied._compiled is fused._compiled      # no code to rebuild
    copied.params = dict(fused.params, **{'plant.offset': -0.8})
    resp = nac.simulate(copied, T, 0, X0, compiled=True)
    assert_same(resp, block_diagram(loop.diagram, T, X0,
                                    params={'plant.offset': -0.8}))
    # and the original still simulates its own
    assert_same(nac.simulate(fused, T, 0, X0, compiled=True),
                block_diagram(loop.diagram, T, X0))


@needs_numba
def test_a_used_compiled_loop_pickles():
    loop = scalar_loop()
    fused = nac.fuse(loop.sys)
    T = np.linspace(0, 1, 101)
    X0 = loop.initial_state([1.0])
    first = nac.simulate(fused, T, 0, X0, compiled=True)
    again = pickle.loads(pickle.dumps(fused))
    assert '_fast_rates' not in vars(again)
    resp = nac.simulate(again, T, 0, X0, compiled=True)
    np.testing.assert_allclose(resp.outputs, first.outputs, rtol=0,
                               atol=1e-12)


def test_compilable_names_a_missing_or_bad_parameter():
    sys = nac.compilable_system(drift_plant, params={'offset': 0.5},
                                states=1, inputs=1, outputs=1)
    with pytest.raises(ct.ControlArgument, match=r"params: expected finite "
                       r"numbers for \['offset'\]"):
        sys.dynamics(0.0, [1.0], [0.0], params={'offset': 'big'})
    f = nac.compilable(drift_plant, ['offset'])
    with pytest.raises(ct.ControlArgument, match=r"params: drift_plant reads "
                       r"'offset', which the params lack"):
        f(0.0, np.ones(1), np.zeros(1), {})
    with pytest.raises(ct.ControlArgument, match=r"params: expected finite "
                       r"numbers"):
        nac.compilable_system(drift_plant, params={'offset': np.nan},
                              states=1, inputs=1, outputs=1)
    with pytest.raises(ct.ControlArgument, match=r"fun: expected a function"):
        nac.compilable(3.0)
    with pytest.raises(ct.ControlArgument, match=r"params: expected "
                       r"parameter names"):
        nac.compilable(drift_plant, 'offset')


def test_compiled_is_checked():
    loop = scalar_loop()
    for bad in ('yes', 1, 0.0):
        with pytest.raises(ct.ControlArgument, match=r"compiled: expected "
                           r"None, True or False"):
            nac.simulate(loop.sys, [0, 1], 0, loop.initial_state([1.0]),
                         compiled=bad)
        with pytest.raises(ct.ControlArgument, match=r"compiled: expected "
                           r"None, True or False"):
            nac.fuse(loop.sys, compiled=bad)


@needs_numba
@pytest.mark.slow
def test_loops_alike_but_for_their_closures_run_their_own_functions():
    # the same generated text, different functions: run from memory, each
    # module must call its own (not the first one compiled)
    T = np.linspace(0, 2, 201)
    results = []
    for offset in (0.5, -0.5):
        def plant_rhs(t, x, u, p, offset=offset):
            return np.array([-x[0] + np.tanh(u[0]) + offset])
        loop = nac.create_adaptive_loop(
            scalar_model(plant_rhs, 'plant', 'x'), scalar_model(drift_model),
            nac.create_lqr_controller(scalar_model(drift_model), Q=1, R=1),
            nac.ChannelNetworks([nac.KroneckerBasis(x={0: 'trig'})]))
        X0 = loop.initial_state([1.0])
        resp = nac.simulate(loop.sys, T, 0, X0, compiled=True,
                            return_states=True)
        assert_same(resp, block_diagram(loop.diagram, T, X0))
        results.append(resp.states)
    assert np.abs(results[0] - results[1]).max() > 0.1


@needs_numba
@pytest.mark.parametrize('method', ['RK4', 'RK45'])
def test_a_sweep_gives_the_python_paths_table(method):
    T = np.linspace(0, 3, 301)
    metrics = {'final': lambda resp, case: abs(nac.signal(resp, 'x[0]')[-1]),
               'peak_control': nac.peak_control}
    kwargs = dict(parameters={'a': [0.5, 1.0, 1.5], 'x1': [0.5, -1.0]},
                  metrics=metrics, timepts=T, keep=['x[1]'])
    tables = [nac.sweep(van_der_pol.scenario, **kwargs, simulate_kwargs={
        'solve_ivp_method': method, 'compiled': compiled})
        for compiled in (False, None)]
    python, fast = tables
    assert list(python.table['status']) == ['ok'] * 6
    for name in metrics:
        np.testing.assert_allclose(fast.table[name], python.table[name],
                                   rtol=0, atol=1e-9)
    np.testing.assert_allclose(fast.histories['x[1]'],
                               python.histories['x[1]'], rtol=0, atol=1e-9)


@needs_numba
@pytest.mark.slow
def test_python_controls_state_feedback_compiles_and_takes_its_inputs():
    # ct.create_statefbk_iosystem's controller (a StateSpace: the desired
    # trajectory xd, ud comes in as U) is compiled from its matrices
    nominal = van_der_pol.create_nominal_model()
    K, _, _ = ct.lqr(nominal.linearize([0, 0], [0]), np.eye(2), 1.0)
    statefbk, _ = ct.create_statefbk_iosystem(nominal, K)
    loop = nac.create_adaptive_loop(
        van_der_pol.create_plant(), nominal, statefbk,
        van_der_pol.create_networks(), slack=van_der_pol.SLACK)
    T = np.linspace(0, 4, 401)
    U = [0.5 * np.sin(0.5 * T), 0.25 * np.cos(0.5 * T), 0 * T]
    X0 = loop.initial_state([0.0, 0.25])
    resp = nac.simulate(loop.sys, T, U, X0, compiled=True,
                        return_states=True)
    ref = ct.input_output_response(loop.sys, T, U, X0, return_x=True, **RK4)
    assert_same(resp, ref)


def test_limits_that_are_a_function_of_the_state_say_why_the_loop_is_not_compiled():
    ex = van_der_pol.paper_example(
        tfinal=0.5, npoints=51,
        input_limits=lambda t, x, params: (-1.2, 1.2))
    expected = (r"block 'actuator': its input_limits is a function"
                if _kernels.available() else r"numba is not installed")
    with pytest.warns(compiled.CompiledPathWarning, match=expected):
        nac.simulate(ex.adaptive.sys, ex.timepts, 0, ex.adaptive.X0)


@pytest.mark.skipif(not _kernels.available(), reason="needs numba")
@pytest.mark.parametrize('hedging', [True, False])
def test_a_loop_with_limits_runs_compiled_as_the_block_diagram(hedging):
    ex = van_der_pol.paper_example(tfinal=6.0, npoints=601,
                                   input_limits=([-1.2], [1.2]),
                                   hedging=hedging)
    resp = nac.simulate(ex.loop.sys, ex.timepts, 0, ex.adaptive.X0,
                        compiled=True, return_states=True)
    ref = block_diagram(ex.loop.diagram, ex.timepts, ex.adaptive.X0)
    assert np.mean(nac.signal(ref, 'u_excess[0]') != 0) > 0.1   # it clips
    assert_same(resp, ref)


def _module_of(path, name, text):
    import importlib.util
    path.write_text(text)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_a_user_function_is_keyed_by_what_numba_compiles_of_it(tmp_path):
    body = '''
import numpy as np
import neuroadapt_ctrl as nac
GAIN = {gain}


@nac.jitable
def spring(x):
    return -GAIN * x


def rhs(t, x, u, p):
    return spring(x) + p[0] * np.sin(u)
'''
    first = _module_of(tmp_path / "a.py", "user_a", body.format(gain=2.0))
    # the same function further down a file with other code above it
    moved = _module_of(tmp_path / "b.py", "user_b", "import math\n\n\n"
                       "def other():\n    return math.pi\n"
                       + body.format(gain=2.0))
    # a constant it reads (through its helper) changed
    stiffer = _module_of(tmp_path / "c.py", "user_c", body.format(gain=3.0))
    digest = compiled.fingerprint(first.rhs)
    assert digest is not None
    assert compiled.fingerprint(moved.rhs) == digest
    assert compiled.fingerprint(stiffer.rhs) != digest
    # a global it reads that is no number, array or function: not digested
    odd = _module_of(tmp_path / "d.py", "user_d",
                     "TABLE = {'k': 1.0}\n\n\ndef rhs(t, x, u, p):\n"
                     "    return TABLE['k'] * x\n")
    assert compiled.fingerprint(odd.rhs) is None


SAMPLED = [
    (van_der_pol, 0.02, {}),
    (van_der_pol, 0.02, {'weight_step': 'euler'}),
    (van_der_pol, 0.02, {'delay': 1, 'input_limits': ([-1.2], [1.2])}),
    (double_pendulum, 0.01, {}),
]


@pytest.mark.parametrize('example, dt, options', SAMPLED)
def test_a_sampled_loop_runs_as_python_control_steps_it(example, dt,
                                                        options):
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', UserWarning)    # gamma's bound
        ex = example.paper_example(dt=dt, **options)
    T = dt * np.arange(round(3.0 / dt) + 1)
    X0 = ex.adaptive.X0
    ref = ct.input_output_response(ex.loop.diagram, T, 0, X0, return_x=True)
    for choice in ([False, True] if _kernels.available() else [False]):
        resp = nac.simulate(ex.loop.sys, T, 0, X0, compiled=choice,
                            return_states=True)
        assert_same(resp, ref)
    # and through python-control, fused
    assert_same(ct.input_output_response(ex.loop.sys, T, 0, X0,
                                         return_x=True), ref)


def test_a_sampled_loop_is_simulated_on_its_own_grid():
    ex = van_der_pol.paper_example(dt=0.02)
    with pytest.raises(ct.ControlArgument,
                       match=r"T: a sampled system \(dt = 0.02\) steps on a "
                             r"grid of its period"):
        nac.simulate(ex.loop.sys, np.linspace(0, 1, 11), 0, ex.adaptive.X0)
    with pytest.raises(ct.ControlArgument, match="evaluation_times"):
        nac.simulate(ex.loop.sys, 0.02 * np.arange(11), 0, ex.adaptive.X0,
                     evaluation_times=[0.0, 0.1])
    # as the message says: evaluation_times='T', the samples
    resp = nac.simulate(ex.loop.sys, 0.02 * np.arange(11), 0, ex.adaptive.X0,
                        evaluation_times='T')
    np.testing.assert_array_equal(resp.time, 0.02 * np.arange(11))


@pytest.mark.skipif(not _kernels.available(), reason="needs numba")
def test_another_region_or_gain_compiles_nothing_again():
    # the operating region (the factors' offsets and scales), K and Ka are
    # data: two designs of one plant share one module
    nominal = van_der_pol.create_nominal_model()
    args = (van_der_pol.create_plant(), nominal,
            nac.create_lqr_controller(nominal, Q=np.eye(2), R=1.0))
    T = np.linspace(0, 5, 501)
    first = nac.augment(*args, [1.0, 1.0], T)
    other = nac.augment(*args, [0.5, -0.8], T, K=2.0)
    assert not np.allclose(first.design.region.x_scale,
                           other.design.region.x_scale)
    assert compiled.compiled_loop(first.sys).source == \
        compiled.compiled_loop(other.sys).source
    # and each runs as its block diagram
    X0 = other.initial_state([0.5, -0.8])
    assert_same(nac.simulate(other.sys, T, 0, X0, compiled=True, step=0.01,
                             return_states=True),
                block_diagram(other.diagram, T, X0))
    # so in a sampled loop, whose approximate system's step reads Ka
    first, other = (nac.augment(*args, [1.0, 1.0], T, dt=0.05, **gain)
                    for gain in ({}, {'K': 2.0}))
    assert first.design.Ka != other.design.Ka
    assert compiled.compiled_loop(first.sys).source == \
        compiled.compiled_loop(other.sys).source


def _state_feedback_law(t, x, u, p):
    return np.array([-p[0] * u[0] - p[1] * u[1]])


@pytest.mark.skipif(not _kernels.available(), reason="needs numba")
def test_a_static_user_controller_made_with_compilable_system_compiles():
    nominal = van_der_pol.create_nominal_model()
    law = nac.compilable_system(None, _state_feedback_law,
                                params={'k0': 1.0, 'k1': 2.4},
                                inputs=['xn[0]', 'xn[1]'], outputs=['un[0]'],
                                name='law')
    loop = nac.create_adaptive_loop(van_der_pol.create_plant(), nominal, law,
                                    van_der_pol.create_networks(),
                                    slack=van_der_pol.SLACK)
    T, X0 = np.linspace(0, 3, 301), loop.initial_state([1.0, 1.0])
    assert_same(nac.simulate(loop.sys, T, 0, X0, compiled=True,
                             return_states=True),
                block_diagram(loop.diagram, T, X0))


@needs_numba
def test_a_lone_block_runs_compiled_or_is_refused_by_name():
    plant = scalar_model(drift_plant, 'plant', 'x', params={'offset': 0.5})
    T = np.linspace(0, 2, 201)
    fast = nac.simulate(plant, T, 0.3, [1.0], compiled=True,
                        return_states=True)
    python = nac.simulate(plant, T, 0.3, [1.0], compiled=False,
                          return_states=True)
    assert fast.state_labels == python.state_labels == ['x[0]']
    np.testing.assert_allclose(fast.states, python.states, rtol=0, atol=1e-12)

    def plain(t, x, u, params):
        return np.array([float(str(-x[0]))])       # no numba for str()
    lone = ct.nlsys(plain, None, inputs=1, states=1, outputs=1, name='lone')
    with pytest.raises(ct.ControlArgument, match=r"compiled: .*plain', is "
                       r"a Python function"):
        nac.simulate(lone, T, 0, [1.0], compiled=True)


@needs_numba
def test_a_script_run_by_runpy_compiles_its_functions_from_memory(tmp_path):
    # runpy.run_path names the script's module '<run_path>', which no
    # import statement reaches: the cached module had read
    # "from <run_path> import rhs" and raised a SyntaxError
    script = tmp_path / "script.py"
    script.write_text('''
import numpy as np
import neuroadapt_ctrl as nac


def rhs(t, x, u, p):
    return np.array([-2.0 * x[0] + u[0]])


lone = nac.compilable_system(rhs, states=['x[0]'], inputs=['u[0]'],
                             outputs=['x[0]'], name='lone')
resp = nac.simulate(lone, np.linspace(0, 1, 101), 1.0, [0.0], compiled=True)
''')
    import runpy
    run = runpy.run_path(str(script))
    t = np.linspace(0, 1, 101)
    np.testing.assert_allclose(nac.signal(run['resp'], 'x[0]'),
                               (1 - np.exp(-2 * t)) / 2, rtol=0, atol=1e-8)
