"""nac.simulate gives what ct.input_output_response gives, argument for
argument, on block diagrams, fused loops and plain systems."""

import warnings

import numpy as np
import pytest
import control as ct

import neuroadapt_ctrl as nac
from neuroadapt_ctrl.systems import double_pendulum as dp
from neuroadapt_ctrl.systems import van_der_pol as vdp
from test_loop import diverging_loop     # the same blow-up as there

RK4 = dict(solve_ivp_method=nac.RK4, solve_ivp_kwargs={'step': 0.01})


def assert_same_response(resp, ref, atol):
    """Same data, labels and shapes; values within `atol`."""
    for name in ('output_labels', 'state_labels', 'input_labels', 'sysname',
                 'title', 'issiso', 'squeeze', 'transpose', 'return_x',
                 'success', 'message'):
        assert getattr(resp, name) == getattr(ref, name), name
    assert resp.params is ref.params or resp.params == ref.params
    assert (resp.x is None) == (ref.x is None)     # no states: no data
    for name in ('time', 'outputs', 'states', 'inputs'):
        if name == 'states' and ref.x is None:
            continue
        value, expected = getattr(resp, name), getattr(ref, name)
        assert np.shape(value) == np.shape(expected), name
        if name == 'outputs' and 'solver_rate' in ref.output_labels:
            # the ratio of the last two fixed-point steps, both at rounding
            # level once converged: a ratio of rounding errors, compared
            # loosely where the loop ran compiled
            rate = ref.output_labels.index('solver_rate')
            np.testing.assert_allclose(value[rate], expected[rate], atol=1e-3)
            keep = np.arange(len(ref.output_labels)) != rate
            value, expected = value[keep], expected[keep]
        np.testing.assert_allclose(value, expected, rtol=0, atol=atol,
                                   err_msg=name)


def trajectory_loop():
    """Van der Pol with python-control's state feedback as the nominal
    controller: the desired trajectory xd, ud goes in as U."""
    nominal = vdp.create_nominal_model()
    ctrl, _ = ct.create_statefbk_iosystem(nominal, np.array([[2.0, 3.0]]))
    return nac.create_adaptive_loop(vdp.create_plant(), nominal, ctrl,
                                    vdp.create_networks(), slack=vdp.SLACK)


def trajectory(T):
    return np.vstack([0.5 * np.sin(0.5 * T), 0.25 * np.cos(0.5 * T),
                      0.1 * np.sin(3 * T)])


def mass_spring():
    """A plain NonlinearIOSystem with two inputs and an output function."""
    return ct.nlsys(
        lambda t, x, u, p: [x[1], -p['k'] * x[0] - 0.3 * x[1] + u[0] - u[1]],
        lambda t, x, u, p: [x[0], x[0] + u[1]], states=2, inputs=2,
        outputs=['y', 'z'], params={'k': 2.0}, name='mass')


@pytest.mark.parametrize("module, horizon", [(vdp, 3.0), (dp, 1.0)])
@pytest.mark.parametrize("fused", [False, True])
def test_rk4_equals_input_output_response_on_the_paper_loops(module, horizon,
                                                             fused):
    ex = module.paper_example()
    sys = nac.fuse(ex.adaptive.sys) if fused else ex.loop.diagram
    T = np.arange(0, horizon + 1e-9, 0.01)
    ref = ct.input_output_response(sys, T, 0, ex.adaptive.X0, **RK4)
    resp = nac.simulate(sys, T, 0, ex.adaptive.X0, step=0.01)
    # the block diagram is the loop the user passed, not its fused twin
    assert resp.sysname == ex.adaptive.sys.name + ('_fused' if fused else '')
    assert_same_response(resp, ref, atol=1e-9)


@pytest.mark.parametrize("spacing", [0.01, 0.025])
def test_rk4_with_an_input_trajectory(spacing):
    # a grid of 0.025 with steps of 0.01: half the samples are interpolated
    # within a step, and the input is interpolated between the points of T
    loop = trajectory_loop()
    assert loop.sys.input_labels == ['xd[0]', 'xd[1]', 'ud[0]']
    T = np.arange(0, 2.0 + 1e-9, spacing)
    U, X0 = trajectory(T), loop.initial_state([0.0, 0.25])
    ref = ct.input_output_response(loop.sys, T, U, X0, **RK4)
    resp = nac.simulate(loop.sys, T, U, X0, step=0.01)
    assert_same_response(resp, ref, atol=1e-9)
    assert np.abs(resp.inputs).max() > 0.4     # the input is not zero


@pytest.mark.parametrize("U", [
    lambda T: np.vstack([np.sin(T), np.cos(2 * T)]),
    lambda T: [1.0, np.sin(T)],        # a list of parts, broadcast along T
    lambda T: 0.5,                      # a scalar, every input
])
def test_rk4_on_a_plain_system_with_inputs(U):
    sys = mass_spring()
    T = np.linspace(0, 3, 61)
    X0, params = [1.0, -0.5], {'k': 3.0}
    ref = ct.input_output_response(sys, T, U(T), X0, params=params,
                                   solve_ivp_method=nac.RK4,
                                   solve_ivp_kwargs={'step': 0.02})
    resp = nac.simulate(sys, T, U(T), X0, params=params, step=0.02)
    assert_same_response(resp, ref, atol=1e-12)
    # the params reached the system: k = 3 is not the default k = 2
    other = nac.simulate(sys, T, U(T), X0, step=0.02)
    assert np.abs(other.states - resp.states).max() > 1e-2


@pytest.mark.parametrize("method, rtol, atol", [
    ('RK45', 1e-3, 1e-6), ('RK45', 1e-8, 1e-10), ('DOP853', 1e-6, 1e-9),
    ('LSODA', 1e-6, 1e-9)])
def test_adaptive_methods_equal_input_output_response(method, rtol, atol):
    loop = trajectory_loop()
    T = np.arange(0, 2.0 + 1e-9, 0.02)
    U, X0 = trajectory(T), loop.initial_state([0.0, 0.25])
    ref = ct.input_output_response(
        loop.sys, T, U, X0, solve_ivp_method=method,
        solve_ivp_kwargs={'rtol': rtol, 'atol': atol})
    resp = nac.simulate(loop.sys, T, U, X0, method=method, rtol=rtol,
                        atol=atol, compiled=False)
    # the same right-hand side, called at the same points: the same steps
    assert_same_response(resp, ref, atol=1e-9)
    # compiled, the right-hand side differs by rounding, which can move an
    # adaptive method's steps: the results then differ by the method's own
    # error, of the order of its tolerance (here 1e-5 for DOP853 at rtol
    # 1e-6, 3e-7 for LSODA; RK45 keeps its steps, 1e-11)
    fast = nac.simulate(loop.sys, T, U, X0, method=method, rtol=rtol,
                        atol=atol)
    np.testing.assert_allclose(fast.states, ref.states, rtol=0,
                               atol=max(100 * rtol, 1e-6))


def test_adaptive_tolerances_mean_what_solve_ivp_means():
    # tighter tolerances bring RK45 to the RK4 solution at a small step
    ex = vdp.paper_example()
    T = np.arange(0, 2.0 + 1e-9, 0.01)
    fine = nac.simulate(ex.adaptive.sys, T, 0, ex.adaptive.X0, step=0.0025)
    errors = [np.abs(nac.simulate(ex.adaptive.sys, T, 0, ex.adaptive.X0,
                                  method='RK45', rtol=rtol,
                                  atol=rtol * 1e-3).states
                     - fine.states).max() for rtol in (1e-3, 1e-7)]
    assert errors[1] < 1e-5 < errors[0]
    # one absolute tolerance per state is accepted, as solve_ivp takes it
    per_state = nac.simulate(ex.adaptive.sys, T, 0, ex.adaptive.X0,
                             method='RK45', rtol=1e-7,
                             atol=np.full(ex.adaptive.sys.nstates, 1e-10))
    assert np.abs(per_state.states - fine.states).max() < 1e-5


def test_evaluation_times_and_the_rk4_class():
    loop = trajectory_loop()
    T = np.arange(0, 1.0 + 1e-9, 0.01)
    U, X0 = trajectory(T), loop.initial_state([0.0, 0.25])
    t_eval = [0.0, 0.123, 0.5, 0.999]
    ref = ct.input_output_response(loop.sys, T, U, X0, t_eval=t_eval, **RK4)
    resp = nac.simulate(loop.sys, T, U, X0, method=nac.RK4,
                        evaluation_times=t_eval)
    assert_same_response(resp, ref, atol=1e-12)


def test_python_control_keywords_and_aliases():
    loop = trajectory_loop()
    T = np.arange(0, 0.5 + 1e-9, 0.01)
    run = dict(timepts=T, inputs=trajectory(T),
               initial_state=loop.initial_state([0.0, 0.25]), **RK4)
    ref = ct.input_output_response(loop.sys, **run)
    assert_same_response(nac.simulate(loop.sys, **run), ref, atol=1e-12)
    with pytest.raises(TypeError, match="got U twice"):
        nac.simulate(loop.sys, T, 0.0 + trajectory(T), inputs=trajectory(T))
    with pytest.raises(TypeError, match="unexpected keyword argument 'stp'"):
        nac.simulate(loop.sys, T, stp=0.01)
    with pytest.raises(TypeError, match="step twice"):
        nac.simulate(loop.sys, T, step=0.02, solve_ivp_kwargs={'step': 0.01})


@pytest.mark.parametrize("options", [
    dict(), dict(squeeze=False), dict(squeeze=True), dict(transpose=True),
    dict(return_states=True)])
def test_squeeze_transpose_and_return_states_as_python_control(options):
    sys = ct.nlsys(lambda t, x, u, p: -x + u, None, states=1, inputs=1,
                   outputs=1, name='lag')
    T = np.linspace(0, 1, 11)
    ref = ct.input_output_response(sys, T, np.sin(T), 1.0, **options, **RK4)
    resp = nac.simulate(sys, T, np.sin(T), 1.0, **options)
    assert_same_response(resp, ref, atol=1e-12)
    ref_tuple, resp_tuple = tuple(ref), tuple(resp)
    assert len(resp_tuple) == len(ref_tuple)
    for value, expected in zip(resp_tuple, ref_tuple):
        assert np.shape(value) == np.shape(expected)
        np.testing.assert_allclose(value, expected, atol=1e-12)


def test_static_system_and_list_of_systems():
    static = ct.nlsys(None, lambda t, x, u, p: [2 * u[0], u[0] * t],
                      inputs=1, outputs=2, name='gain')
    T = np.linspace(0, 1, 5)
    ref = ct.input_output_response(static, T, np.cos(T))
    assert_same_response(nac.simulate(static, T, np.cos(T)), ref, atol=1e-15)
    both = nac.simulate([mass_spring(), mass_spring()], T, 0.5, [1.0, 0.0])
    assert isinstance(both, ct.TimeResponseList) and len(both) == 2
    np.testing.assert_array_equal(both[0].states, both[1].states)


def test_params_reach_the_blocks_of_a_loop():
    ex = vdp.paper_example()
    T = np.arange(0, 1.0 + 1e-9, 0.01)
    params = {'nac_gamma': 1.0, 'nac_K': 3.0}
    ref = ct.input_output_response(ex.adaptive.sys, T, 0, ex.adaptive.X0,
                                   params=params, **RK4)
    resp = nac.simulate(ex.adaptive.sys, T, 0, ex.adaptive.X0, params=params)
    assert_same_response(resp, ref, atol=1e-9)
    default = nac.simulate(ex.adaptive.sys, T, 0, ex.adaptive.X0)
    assert np.abs(default.states - resp.states).max() > 1e-3


def nan_plant(t0=0.5):
    """The Van der Pol plant, returning NaN after t0."""
    plant = vdp.create_plant()

    def update(t, x, u, p):
        return np.asarray(plant.updfcn(t, x, u, p)) + (np.nan if t > t0 else 0.0)
    return ct.nlsys(update, None, name='plant', states=plant.state_labels,
                    inputs=plant.input_labels, outputs=plant.output_labels,
                    params=plant.params)


def failing_loops():
    nominal = vdp.create_nominal_model()
    blocks = dict(nominal_model=nominal,
                  nominal_controller=vdp.create_nominal_controller(nominal),
                  networks=vdp.create_networks(), slack=vdp.SLACK)
    return [
        (diverging_loop('raise'), "the control solve did not converge"),
        (diverging_loop('ignore'), "the loop has diverged"),
        (nac.create_adaptive_loop(vdp.create_plant(), maxiter=1, tol=1e-14,
                                  on_failure='raise', **blocks),
         "the control solve did not"),
        (nac.create_adaptive_loop(nan_plant(), **blocks),
         "plant's update function returned non-finite values"),
    ]


@pytest.mark.parametrize("fused", [False, True])
@pytest.mark.parametrize("case", range(4))
def test_errors_from_the_blocks_surface_as_through_python_control(case,
                                                                  fused):
    loop, match = failing_loops()[case]
    sys = nac.fuse(loop.sys) if fused else loop.diagram
    run = (np.arange(0, 2, 0.01), 0, loop.initial_state([1.0, 1.0]))
    errors = []
    for simulate in (lambda: ct.input_output_response(sys, *run, **RK4),
                     lambda: nac.simulate(sys, *run)):
        with warnings.catch_warnings():
            warnings.simplefilter('ignore', RuntimeWarning)
            with pytest.raises(Exception) as info:
                simulate()
        errors.append(info.value)
    assert type(errors[1]) is type(errors[0]) is nac.ControlSolveError
    assert str(errors[1]) == str(errors[0])
    assert match in str(errors[1])


def blow_up():
    """x' = x^2 from 10: the state overflows at t = 0.1, RK4 fails."""
    return ct.nlsys(lambda t, x, u, p: x ** 2, None, states=1, inputs=0,
                    outputs=1, name='blow_up')


def test_a_failed_integration_raises_or_returns_as_python_control():
    T = np.linspace(0, 1, 101)
    with np.errstate(over='ignore', invalid='ignore'):
        with pytest.raises(RuntimeError) as ref:
            ct.input_output_response(blow_up(), T, 0, 10.0, **RK4)
        with pytest.raises(RuntimeError, match="solve_ivp failed: non-finite "
                                               "state after t = ") as info:
            nac.simulate(blow_up(), T, 0, 10.0)
        assert str(info.value) == str(ref.value)
        ref = ct.input_output_response(blow_up(), T, 0, 10.0,
                                       ignore_errors=True, **RK4)
        resp = nac.simulate(blow_up(), T, 0, 10.0, ignore_errors=True)
    assert not resp.success and 0 < resp.time.size < T.size
    assert_same_response(resp, ref, atol=1e-9)


@pytest.mark.parametrize("change, error, match", [
    (dict(X0=np.zeros(59)), ct.ControlDimension,
     r"X0: expected 60 initial states \(or a scalar\), got 59"),
    (dict(X0=[np.ones(2), np.zeros(3)]), ct.ControlDimension,
     "X0: expected 60 initial states"),
    (dict(X0=np.full(60, np.nan)), ct.ControlArgument,
     "X0: expected finite values"),
    (dict(X0=['a'] * 60), ct.ControlArgument, r"X0\[0\]: expected a numeric"),
    (dict(T=[0.0, 1.0, 0.5]), ct.ControlArgument,
     "T: expected strictly increasing times"),
    (dict(T=[0.0]), ct.ControlDimension, "T: expected a vector of at least two"),
    (dict(T=None), TypeError, "missing the time points T"),
    (dict(U=np.zeros((1, 11))), ct.ControlDimension,
     r"U: expected a scalar or shape \(0, 11\)"),
    (dict(U=np.inf), ct.ControlArgument, "U: expected finite values"),
    (dict(method='Euler'), ct.ControlArgument, "method: expected 'RK4', one of"),
    (dict(step=-0.01), ct.ControlArgument, "step: expected a positive number"),
    (dict(method='RK45', rtol=0.0), ct.ControlArgument,
     "rtol: expected a positive number"),
    (dict(method='RK45', atol=np.ones(3)), ct.ControlArgument,
     "atol: expected a non-negative scalar or 60 values"),
    (dict(method='RK45', solve_ivp_kwargs={'max_stepp': 0.1}),
     ct.ControlArgument, "solve_ivp_kwargs: unknown option 'max_stepp'"),
    (dict(params=[('nac_K', 1.0)]), ct.ControlArgument,
     "params: expected a dict"),
    (dict(evaluation_times=[0.5, 2.0]), ct.ControlArgument,
     r"evaluation_times: expected increasing times within \[0, 1\]"),
    (dict(return_states=1), ct.ControlArgument,
     "return_states: expected True or False"),
])
def test_bad_arguments_are_named(change, error, match):
    ex = vdp.paper_example()
    args = dict(T=np.linspace(0, 1, 11), U=0.0, X0=ex.adaptive.X0)
    args.update(change)
    with pytest.raises(error, match=match):
        nac.simulate(ex.adaptive.sys, **args)


def test_initial_state_in_parts_is_stacked():
    ex = vdp.paper_example()
    T, X0 = np.linspace(0, 0.5, 11), ex.adaptive.X0
    whole = nac.simulate(ex.adaptive.sys, T, 0, X0)
    parts = nac.simulate(ex.adaptive.sys, T, 0, [X0[:2], X0[2:6], X0[6:]])
    np.testing.assert_array_equal(parts.states, whole.states)
    assert np.abs(whole.states[:, -1] - whole.states[:, 0]).max() > 1e-3


def test_not_a_system_is_named():
    with pytest.raises(ct.ControlArgument,
                       match=r"sys: expected a NonlinearIOSystem \(loop.sys"):
        nac.simulate(vdp.paper_example().loop, np.linspace(0, 1, 11))


def test_a_discrete_system_steps_as_python_control_steps_it():
    # x+ = 0.5 x + u, y = 2 x: exact at every sample
    halving = ct.nlsys(lambda t, x, u, p: 0.5 * x + u,
                       lambda t, x, u, p: 2 * x, states=1, inputs=1,
                       outputs=1, dt=0.1)
    T = 0.1 * np.arange(11)
    resp = nac.simulate(halving, T, 1.0, 4.0, return_states=True)
    # x_k = 2 + 2 (0.5)^k from x0 = 4 with u = 1
    np.testing.assert_allclose(resp.states[0], 2 + 2 * 0.5 ** np.arange(11),
                               rtol=1e-15)
    ref = ct.input_output_response(halving, T, 1.0, 4.0, return_x=True)
    np.testing.assert_array_equal(resp.outputs, ref.outputs)


def test_options_rk4_ignores_are_warned_as_scipy_warns():
    sys = mass_spring()
    with pytest.warns(UserWarning, match="no effect.*rtol"):
        nac.simulate(sys, np.linspace(0, 1, 11), 0.0, 1.0, rtol=1e-8)
    with pytest.warns(UserWarning, match=r"step=0.01 has no effect with "
                                         r"method='RK45' \(it is RK4's fixed "
                                         r"step; .* max_step"):
        nac.simulate(sys, np.linspace(0, 1, 11), 0.0, 1.0, method='RK45',
                     step=0.01)


def test_a_nan_derivative_under_an_adaptive_method_raises_not_hangs():
    # scipy's RK45 and RK23 scale the step by NaN for ever on a NaN rate
    sys = ct.nlsys(lambda t, x, u, p: np.array([np.nan, x[0]]), None,
                   states=2, inputs=1, outputs=2, name='bad')
    for method in ('RK45', 'RK23'):
        with pytest.raises(RuntimeError, match=r"the derivative of bad is "
                           r"not finite at t = 0, X = \[1\. 0\.\]"):
            nac.simulate(sys, [0, 0.1], 0, [1, 0], method=method,
                         compiled=False)


@pytest.mark.parametrize("update, shape", [
    (lambda t, x, u, p: np.array([-x[0]]), r"\(1,\)"),     # one for two
    (lambda t, x, u, p: None, r"\(1,\)"),
])
def test_an_update_function_of_the_wrong_size_is_named(update, shape):
    # python-control would broadcast one value over both states
    sys = ct.nlsys(update, None, states=2, inputs=1, outputs=2)
    with pytest.raises(ct.ControlDimension,
                       match=r"sys: its update function returns .* \(shape "
                       + shape + r"\) at t = 0, X0 = \[1\. 2\.\]; expected 2 "
                       r"numbers, one per state"):
        nac.simulate(sys, [0, 0.5, 1], 0, [1, 2], compiled=False)


def test_a_list_of_systems_keeps_compiled():
    # compiled=True reaches each system: a loop with a Python plant raises
    # as it would alone
    model = ct.nlsys(lambda t, x, u, p: -x + u, None, states=['xn[0]'],
                     inputs=['un[0]'], outputs=['xn[0]'], name='nominal_model')
    plant = ct.nlsys(lambda t, x, u, p: -x + u + 0.5, None, states=['x[0]'],
                     inputs=['u[0]'], outputs=['x[0]'], name='plant')
    loop = nac.create_adaptive_loop(
        plant, model, nac.create_lqr_controller(model, Q=1, R=1),
        nac.ChannelNetworks([nac.KroneckerBasis(x={0: 'trig'})]))
    T, X0 = np.linspace(0, 1, 11), loop.initial_state([1.0])
    for sys in (loop.sys, [loop.sys]):
        with pytest.raises(ct.ControlArgument,
                           match="compiled: .* has no compiled path"):
            nac.simulate(sys, T, 0, X0, compiled=True)
