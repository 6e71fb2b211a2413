"""python-control conventions: statefbk plugs in, the desired trajectory is
a loop input, each block keeps its own parameters."""

import warnings

import numpy as np
import pytest
import control as ct

import neuroadapt_ctrl as nac
from neuroadapt_ctrl.systems import van_der_pol as vdp

RK4 = dict(solve_ivp_method=nac.RK4, solve_ivp_kwargs={'step': 0.01})


def test_statefbk_with_default_labels_tracks_a_trajectory_given_as_U():
    nominal = vdp.create_nominal_model()
    K, _, _ = ct.lqr(nominal.linearize([0, 0], [0]), np.eye(2), 1.0)
    ctrl, nominal_loop = ct.create_statefbk_iosystem(nominal, K)
    loop = nac.create_adaptive_loop(vdp.create_plant(), nominal, ctrl,
                                    vdp.create_networks(), slack=vdp.SLACK)
    assert loop.sys.input_labels == ['xd[0]', 'xd[1]', 'ud[0]']
    T = np.arange(0, 20 + 1e-9, 0.01)
    xd = np.vstack([0.5 * np.sin(0.5 * T), 0.25 * np.cos(0.5 * T)])
    U = np.vstack([xd, np.zeros_like(T)])
    X0 = loop.initial_state([0.0, 0.25])
    resp = ct.input_output_response(loop.sys, T, U, X0, **RK4)
    # the nominal half of the loop is python-control's own closed loop
    ref = ct.input_output_response(nominal_loop, T, U, [0.0, 0.25], **RK4)
    np.testing.assert_allclose(nac.signals(resp, 'xn'), ref.states,
                               atol=1e-9, rtol=0)
    # and the plant follows it once the networks have learned
    late = T > 10
    error = nac.signals(resp, 'x')[:, late] - nac.signals(resp, 'xn')[:, late]
    assert np.abs(error).max() < 5e-3
    # without the augmentation the plant does not follow (d = -cos x2)
    alone = ct.interconnect(
        [vdp.create_plant(), ctrl], inplist=['xd[0]', 'xd[1]', 'ud[0]'],
        connections=[['plant.u[0]', f'{ctrl.name}.un[0]'],
                     [f'{ctrl.name}.xn[0]', 'plant.x[0]'],
                     [f'{ctrl.name}.xn[1]', 'plant.x[1]']],
        outlist=['plant.x[0]', 'plant.x[1]'])
    base = ct.input_output_response(alone, T, U, [0.0, 0.25], **RK4)
    assert np.abs(base.outputs[:, late] - ref.states[:, late]).max() > 0.2


def mass_block(name, m, state):
    """x' = u / m: a plant and its model that both declare params m."""
    return ct.nlsys(lambda t, x, u, p: u / p['m'], None, name=name,
                    states=[f'{state}[0]'], inputs=[f'{"u" if state == "x" else "un"}[0]'],
                    outputs=[f'{state}[0]'], params={'m': m})


def mass_loop():
    """A plant (m = 4.8) and its model (m = 4.0), both declaring m."""
    plant, model = mass_block('plant', 4.8, 'x'), mass_block('nominal_model',
                                                              4.0, 'xn')
    lqr = nac.create_lqr_controller(model, Q=1.0, R=1.0)
    nets = nac.ChannelNetworks([nac.KroneckerBasis(x={0: 'trig'})])
    return nac.create_adaptive_loop(plant, model, lqr, nets)


def test_plant_and_model_keep_their_own_params():
    loop = mass_loop()
    assert loop.sys.params['plant.m'] == 4.8
    assert loop.sys.params['nominal_model.m'] == 4.0
    X = loop.initial_state([0.7])
    labels = loop.sys.state_labels
    ip, inn = labels.index('plant_x[0]'), labels.index('nominal_model_xn[0]')

    def rates(params=None):
        y = dict(zip(loop.sys.output_labels,
                     loop.sys.output(0.0, X, [], params=params)))
        dx = loop.sys.dynamics(0.0, X, [], params=params)
        return dx[ip], dx[inn], y['u[0]'], y['un[0]']

    xdot, xndot, u, un = rates()
    assert xdot == pytest.approx(u / 4.8, rel=1e-12)
    assert xndot == pytest.approx(un / 4.0, rel=1e-12)
    # overriding the plant's at simulation time changes the plant only
    xdot, xndot, u, un = rates({'plant.m': 6.0})
    assert xdot == pytest.approx(u / 6.0, rel=1e-12)
    assert xndot == pytest.approx(un / 4.0, rel=1e-12)
    # a flat 'm' reaches neither (each block reads its own), and says so
    with pytest.warns(UserWarning, match="reaches no block as given"):
        xdot, xndot, u, un = rates({'m': 100.0})
    assert xdot == pytest.approx(u / 4.8, rel=1e-12)
    # the fused loop hands out the same params
    fused = nac.fuse(loop.sys)
    np.testing.assert_allclose(
        fused.dynamics(0.0, X, [], params={'plant.m': 6.0}),
        loop.diagram.dynamics(0.0, X, [], params={'plant.m': 6.0}),
        atol=1e-14)


def test_a_given_split_reads_the_nominal_models_own_params():
    """A split made outside the loop (analytic g0 reading 'mp') follows
    'nominal_model.mp' given at simulation, as the nominal model does."""
    from neuroadapt_ctrl.systems import cart_pole as cp
    loop = cp.paper_example(tfinal=0.01, npoints=2).loop
    x = np.array([0.1, 0.2, 0.05, 0.1])
    params = {**loop.sys.params, 'nominal_model.mp': 0.5}
    f = loop.nominal_model.updfcn
    np.testing.assert_allclose(loop.split.f0(0.0, x, params),
                               f(0.0, x, [0.0], params), atol=1e-14)
    h = 1e-6
    g0 = (np.asarray(f(0.0, x, [h], params))
          - np.asarray(f(0.0, x, [-h], params))) / (2 * h)
    np.testing.assert_allclose(loop.split.g0(0.0, x, params)[:, 0], g0,
                               rtol=1e-6, atol=1e-9)
    assert not np.allclose(g0, loop.split.g0(0.0, x, loop.sys.params)[:, 0])


def test_a_misspelt_adaptive_parameter_raises_naming_it():
    ex = vdp.paper_example(tfinal=0.1)
    with pytest.raises(ct.ControlArgument,
                       match=r"params: unknown adaptive parameter 'nac_gama'; "
                             r"expected some of \['nac_K'"):
        ct.input_output_response(ex.adaptive.sys, ex.timepts, 0,
                                 ex.adaptive.X0, params={'nac_gama': 1.0})


def test_plot_loop_draws_the_signals_it_names():
    import matplotlib
    matplotlib.use('Agg')
    ex = vdp.paper_example(tfinal=2.0)
    resp = ct.input_output_response(ex.adaptive.sys, ex.timepts, 0,
                                    ex.adaptive.X0)
    fig = nac.plot_loop(resp, ex.loop)
    states, controls, slack, networks = (fig.axes[:2], fig.axes[2],
                                         fig.axes[3], fig.axes[4])
    for i, ax in enumerate(states):
        plant, model = ax.get_lines()
        np.testing.assert_array_equal(plant.get_ydata(),
                                      nac.signal(resp, f'x[{i}]'))
        np.testing.assert_array_equal(model.get_ydata(),
                                      nac.signal(resp, f'xn[{i}]'))
    assert [line.get_label() for line in controls.get_lines()] == \
        ['u[0]', 'un[0] (nominal)']
    np.testing.assert_array_equal(slack.get_lines()[0].get_ydata(),
                                  nac.signal(resp, 'us[0]'))
    target = nac.learning_target(resp, ex.loop)
    np.testing.assert_array_equal(networks.get_lines()[1].get_ydata(),
                                  target[0])


def test_block_params_misspelt_or_flat_are_not_silent():
    loop = mass_loop()
    X = loop.initial_state([0.7])
    with pytest.raises(ct.ControlArgument,
                       match=r"params: 'plant.mm' is no parameter of plant; "
                             r"it declares \['m'\]"):
        loop.sys.dynamics(0.0, X, [], params={'plant.mm': 5.0})
    with pytest.warns(UserWarning, match=r"params: 'm' reaches no block as "
                                         r"given: .* keyed "
                                         r"'(plant|nominal_model).m'"):
        loop.sys.dynamics(0.0, X, [], params={'m': 5.0})


def test_a_dotted_key_for_a_block_without_params_is_refused():
    # the key names a block of the loop, but one that reads the flat dict:
    # it would change nothing, silently
    loop = mass_loop()
    X = loop.initial_state([0.7])
    with pytest.raises(ct.ControlArgument,
                       match=r"params: 'adaptive_law.nac_gamma': adaptive_law "
                             r"declares no parameters of its own.*"
                             r"unprefixed: 'nac_gamma'"):
        loop.sys.dynamics(0.0, X, [], params={'adaptive_law.nac_gamma': 1.0})
    with pytest.raises(ct.ControlArgument,
                       match=r"params: 'controller.k': controller declares no "
                             r"parameters .* as python-control gives it"):
        loop.sys.dynamics(0.0, X, [], params={'controller.k': 1.0})


def test_a_flat_key_is_warned_once_naming_every_block_that_declares_it():
    loop = mass_loop()
    X = loop.initial_state([0.7])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        loop.sys.dynamics(0.0, X, [], params={'m': 5.0})
    texts = [str(w.message) for w in caught if 'reaches no block' in
             str(w.message)]
    assert texts == ["params: 'm' reaches no block as given: inside the "
                     "loop it is keyed 'plant.m' and 'nominal_model.m' "
                     "('<block name>.<parameter>')"]


def test_a_controller_built_on_the_plant_is_refused():
    nominal, plant = vdp.create_nominal_model(), vdp.create_plant()
    K, _, _ = ct.lqr(nominal.linearize([0, 0], [0]), np.eye(2), 1.0)
    on_plant, _ = ct.create_statefbk_iosystem(plant, K)
    with pytest.raises(ct.ControlArgument,
                       match=r"nominal_controller: input 'x\[0\]' is a signal "
                             r"of the loop, not of the nominal model"):
        nac.create_adaptive_loop(plant, nominal, on_plant,
                                 vdp.create_networks(), slack=vdp.SLACK)


def test_an_update_function_of_the_wrong_size_is_refused():
    nominal = vdp.create_nominal_model()
    short = ct.nlsys(lambda t, x, u, p: [x[1]], None, name='plant',
                     states=['x[0]', 'x[1]'], inputs=['u[0]'],
                     outputs=['x[0]', 'x[1]'])
    with pytest.raises(ct.ControlDimension,
                       match=r"plant: its update function returns 1 values "
                             r"\(shape \(1,\)\) for 2 states"):
        nac.create_adaptive_loop(short, nominal,
                                 vdp.create_nominal_controller(nominal),
                                 vdp.create_networks(), slack=vdp.SLACK)


def test_learning_target_defaults_to_the_simulated_params():
    loop = mass_loop()
    T = np.linspace(0, 1, 11)
    resp = ct.input_output_response(loop.sys, T, 0, loop.initial_state([0.7]),
                                    params={'plant.m': 6.0})
    u = nac.signal(resp, 'u[0]')
    # the plant x' = u / 6 against the known model u / 4
    np.testing.assert_allclose(nac.learning_target(resp, loop)[0],
                               u / 6.0 - u / 4.0, atol=1e-12)


def nan_after(fun, t0=0.5):
    """`fun`, returning NaN after t0."""
    def wrapped(t, x, u, p):
        value = np.asarray(fun(t, x, u, p), dtype=float)
        return value + (np.nan if t > t0 else 0.0)
    return wrapped


@pytest.mark.parametrize("fused", [False, True])
@pytest.mark.parametrize("block", ['plant', 'nominal_model',
                                   'nominal_controller'])
def test_a_nan_from_a_block_is_announced_with_its_name(block, fused):
    nominal, plant = vdp.create_nominal_model(), vdp.create_plant()
    ctrl = vdp.create_nominal_controller(nominal)
    blocks = {'plant': plant, 'nominal_model': nominal,
              'nominal_controller': ctrl}
    old = blocks[block]
    if block == 'nominal_controller':
        blocks[block] = ct.nlsys(None, nan_after(old.outfcn), name=old.name,
                                 inputs=old.input_labels,
                                 outputs=old.output_labels)
    else:
        blocks[block] = ct.nlsys(nan_after(old.updfcn), None, name=old.name,
                                 states=old.state_labels,
                                 inputs=old.input_labels,
                                 outputs=old.output_labels, params=old.params)
    loop = nac.create_adaptive_loop(
        blocks['plant'], blocks['nominal_model'], blocks['nominal_controller'],
        vdp.create_networks(), slack=vdp.SLACK)
    sys = nac.fuse(loop.sys) if fused else loop.diagram
    what = 'output' if block == 'nominal_controller' else 'update'
    with pytest.raises(nac.ControlSolveError,
                       match=rf"at t = 0\.5\d*: {block}'s {what} function "
                             rf"returned non-finite values .* the cause is "
                             rf"in {block}"):
        ct.input_output_response(sys, np.linspace(0, 1, 101), 0,
                                 loop.initial_state([1.0, 1.0]), **RK4)
