"""The fast paths compute what the block diagram computes."""

import copy

import numpy as np
import pytest
import control as ct
import scipy.optimize

import neuroadapt_ctrl as nac
from neuroadapt_ctrl import _kernels
from neuroadapt_ctrl.systems import double_pendulum as dp
from neuroadapt_ctrl.systems import van_der_pol as vdp

RK4 = dict(solve_ivp_method=nac.RK4, solve_ivp_kwargs={'step': 0.01})
needs_numba = pytest.mark.skipif(not _kernels.available(),
                                 reason="numba is not installed")


@pytest.mark.parametrize("module, horizon", [(vdp, 3.0), (dp, 2.0)])
def test_fused_loop_gives_the_block_diagram_trajectories(module, horizon):
    ex = module.paper_example()
    T = np.arange(0, horizon + 1e-9, 0.01)
    diagram = ct.input_output_response(ex.loop.diagram, T, 0, ex.adaptive.X0,
                                       **RK4)
    # loop.sys is the diagram fused, and so is nac.fuse of the diagram
    for sys in (ex.loop.sys, nac.fuse(ex.loop.diagram, compiled=False)):
        fused = ct.input_output_response(sys, T, 0, ex.adaptive.X0, **RK4)
        assert fused.output_labels == diagram.output_labels
        # a fused loop is the same interconnection, evaluated in one pass
        assert isinstance(sys, nac.FusedSystem)
        assert isinstance(sys, ct.InterconnectedSystem)
        assert sys.syslist == ex.loop.diagram.syslist
        np.testing.assert_array_equal(sys.connect_map,
                                      ex.loop.diagram.connect_map)
        np.testing.assert_allclose(fused.states, diagram.states, atol=1e-8,
                                   rtol=0)
        np.testing.assert_allclose(fused.outputs, diagram.outputs, atol=1e-8,
                                   rtol=0)


def test_threads_sharing_the_fused_loop_get_their_own_signals():
    # every evaluation fills its own buffer: runs in threads on one loop.sys
    # (and on copies of it, as a sweep's cases are) give the serial result
    from concurrent.futures import ThreadPoolExecutor
    ex = vdp.paper_example()
    T = np.arange(0, 1.0 + 1e-9, 0.01)
    systems = [ex.loop.sys, ex.loop.sys, copy.copy(ex.loop.sys)]
    serial = ct.input_output_response(ex.loop.sys, T, 0, ex.adaptive.X0,
                                      **RK4)
    with ThreadPoolExecutor(max_workers=3) as pool:
        runs = list(pool.map(lambda sys: ct.input_output_response(
            sys, T, 0, ex.adaptive.X0, **RK4), systems * 2))
    for resp in runs:       # a shared buffer mixed signals: errors of O(1)
        np.testing.assert_allclose(resp.states, serial.states, rtol=0,
                                   atol=1e-12)
        np.testing.assert_allclose(resp.outputs, serial.outputs, rtol=0,
                                   atol=1e-12)


def test_fused_passes_params_to_every_block():
    ex = vdp.paper_example()
    fused = nac.fuse(ex.adaptive.sys)
    X = ex.adaptive.X0 + 0.05 * np.arange(ex.adaptive.X0.size) / 60
    for params in ({'nac_K': 3.0}, {'nac_gamma': 1.0, 'nac_sigma': 0.5}):
        np.testing.assert_allclose(
            fused.dynamics(0.3, X, [], params=params),
            ex.loop.diagram.dynamics(0.3, X, [], params=params), atol=1e-13)


def test_fuse_settles_loops_of_feedthrough_blocks_as_interconnect_does():
    a = ct.nlsys(None, lambda t, x, u, p: u + 1.0, inputs=['b'],
                 outputs=['a'], name='A')
    b = ct.nlsys(None, lambda t, x, u, p: 0.5 * u, inputs=['a'],
                 outputs=['b'], name='B')
    # a = b + 1, b = a / 2 has a unique solution but no finite settling:
    # interconnect and fuse both give up and say so
    loop = ct.interconnect([a, b], inplist=[], outlist=['a'])
    with pytest.raises(RuntimeError, match="[Aa]lgebraic loop"):
        loop.output(0.0, [], [])
    with pytest.raises(RuntimeError, match="A', 'B'.*did not settle"):
        nac.fuse(loop).output(0.0, [], [])
    with pytest.raises(ct.ControlArgument,
                       match="sys: expected an InterconnectedSystem"):
        nac.fuse(a)


def test_plant_with_an_output_function_fuses():
    # y = x written as an output function: no feedthrough, but it looks like
    # one to the block test, so fuse settles plant and controller together
    nominal = vdp.create_nominal_model()
    plant = vdp.create_plant()
    plant = ct.nlsys(plant.updfcn, lambda t, x, u, params: x,
                     states=plant.state_labels, inputs=plant.input_labels,
                     outputs=plant.output_labels, params=plant.params,
                     name='plant')
    loop = nac.create_adaptive_loop(
        plant, nominal, vdp.create_nominal_controller(nominal),
        vdp.create_networks(), slack=vdp.SLACK)
    T = np.arange(0, 1.0 + 1e-9, 0.01)
    X0 = loop.initial_state([1.0, 1.0])
    diagram = ct.input_output_response(loop.diagram, T, 0, X0, **RK4)
    fused = ct.input_output_response(loop.sys, T, 0, X0, **RK4)
    np.testing.assert_allclose(fused.states, diagram.states, atol=1e-12,
                               rtol=0)


def test_fused_system_built_as_an_interconnection_is_one():
    # FusedSystem takes InterconnectedSystem's arguments: x' = -x + u under
    # u = -2 x is x0 exp(-3 t)
    plant = ct.nlsys(lambda t, x, u, p: -x + u, None, inputs=['u'],
                     outputs=['y'], states=1, name='plant')
    gain = ct.nlsys(None, lambda t, x, u, p: -2.0 * u, inputs=['y'],
                    outputs=['u'], name='gain')
    wiring = dict(connections=[['plant.u', 'gain.u'], ['gain.y', 'plant.y']],
                  inplist=[], outlist=['plant.y'], name='loop')
    fused = nac.FusedSystem([plant, gain], **wiring)
    assert fused.name == 'loop' and fused.syslist == [plant, gain]
    T = np.linspace(0, 1, 11)
    resp = ct.input_output_response(fused, T, 0, [1.0], solve_ivp_kwargs=dict(
        rtol=1e-10, atol=1e-12))
    np.testing.assert_allclose(resp.outputs[0], np.exp(-3 * T), rtol=1e-8)
    diagram = ct.InterconnectedSystem([plant, gain], **wiring)
    np.testing.assert_allclose(fused.dynamics(0.3, [0.7], []),
                               diagram.dynamics(0.3, [0.7], []), rtol=1e-15)
    with pytest.raises(ct.ControlArgument, match="compiled: expected None"):
        nac.FusedSystem([plant, gain], **wiring, compiled='yes')
    # a sampled interconnection fuses too: x+ = 0.5 x + u, u = -x, so
    # x_k = (-0.5)^k, as python-control steps the diagram
    sampled = [ct.nlsys(lambda t, x, u, p: 0.5 * x + u, None, inputs=['u'],
                        outputs=['y'], states=1, name='plant', dt=0.1),
               ct.nlsys(None, lambda t, x, u, p: -u, inputs=['y'],
                        outputs=['u'], name='gain', dt=0.1)]
    fused = nac.FusedSystem(sampled, **wiring)
    T = 0.1 * np.arange(8)
    resp = ct.input_output_response(fused, T, 0, [1.0])
    np.testing.assert_allclose(resp.outputs[0], (-0.5) ** np.arange(8),
                               rtol=1e-15)
    np.testing.assert_array_equal(
        resp.outputs, ct.input_output_response(
            ct.InterconnectedSystem(sampled, **wiring), T, 0, [1.0]).outputs)


def controller_inputs(module, seed):
    """Controller inputs at a random state with random weights."""
    ex = module.paper_example()
    rng = np.random.default_rng(seed)
    n, m = ex.loop.split.nstates, ex.loop.split.ninputs
    return ex, np.concatenate([rng.normal(scale=0.4, size=3 * n),
                               rng.normal(scale=0.3, size=m),
                               rng.normal(scale=0.02,
                                          size=ex.loop.networks.nweights)])


def diagnostics(ctrl, y):
    return dict(zip(ctrl.output_labels[-4:], y[-4:]))


def both_paths(make, *args, **kwargs):
    """A block built on the compiled kernels (where numba is installed) and
    on the uncompiled ones: the same functions, run by Python."""
    return make(*args, compiled=None, **kwargs), \
        make(*args, compiled=False, **kwargs)


@pytest.mark.parametrize("module", [vdp, dp])
@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("solver", ['fixed-point', 'newton'])
def test_both_paths_agree_on_converged_solves(module, seed, solver):
    ex, inputs = controller_inputs(module, seed)
    loop = ex.loop
    fast, slow = both_paths(nac.create_model_following_controller,
                            loop.nominal_model, loop.split, loop.networks,
                            K=3.0, solver=solver)
    y_fast, y_slow = fast.output(0, [], inputs), slow.output(0, [], inputs)
    d_fast, d_slow = diagnostics(fast, y_fast), diagnostics(slow, y_slow)
    assert d_fast['solver_status'] == d_slow['solver_status'] == 0
    # both stop within the solver's tolerance, scaled as the stopping rule
    # scales it (max(1, |H|)); V differs by at most |G^-1| times that
    n, m = loop.split.nstates, loop.split.ninputs
    x, xa, xn, un = (inputs[:n], inputs[n:2 * n], inputs[2 * n:3 * n],
                     inputs[3 * n:3 * n + m])
    H = (loop.nominal_model.updfcn(0, xn, un, {}) - 3.0 * (xa - xn)
         - (x - xa) - loop.split.f0(0, x, {}))
    tol = 1e-10 * max(1.0, np.abs(H).max())
    G = loop.split.G(0, x, {})
    gain = np.abs(np.linalg.inv(G)).sum(axis=1).max()
    assert d_fast['solver_residual'] <= tol
    assert d_slow['solver_residual'] <= tol
    np.testing.assert_allclose(y_fast[:n], y_slow[:n], rtol=0,
                               atol=2 * gain * tol)
    assert d_fast['solver_iterations'] == d_slow['solver_iterations']


@pytest.mark.parametrize("module", [vdp, dp])
def test_both_paths_agree_on_the_adaptive_law(module):
    ex = module.paper_example()
    nets, split = ex.loop.networks, ex.loop.split
    rng = np.random.default_rng(5)
    W = rng.normal(size=nets.nweights)
    inputs = rng.normal(size=2 * split.nstates + split.nstates)
    laws = both_paths(nac.create_adaptive_law, nets, split.ninputs,
                      split.nslack, gamma=7.0, sigma=0.3)
    np.testing.assert_allclose(laws[0].dynamics(0, W, inputs),
                               laws[1].dynamics(0, W, inputs), atol=1e-12)


class Cube(nac.Factor):
    """A user factor with no code: [1, z**3], evaluated in Python."""

    size = 2

    def __call__(self, z):
        z = np.asarray(z, dtype=float)
        return np.stack([np.ones_like(z), z ** 3], axis=-1)

    def derivative(self, z):
        z = np.asarray(z, dtype=float)
        return np.stack([np.zeros_like(z), 3 * z ** 2], axis=-1)


def cube_design(factor):
    """x' = u, one network on [1, x] x factor(u): hand-checkable."""
    nets = nac.ChannelNetworks([nac.KroneckerBasis(
        x={0: nac.PolynomialFactor(1)}, u={0: factor})])
    split = nac.ModelSplit(lambda t, x, p: np.zeros(1), [[2.0]], 1, 1)
    nominal = ct.nlsys(lambda t, x, u, p: u, None, states=1, inputs=1)
    return nominal, split, nets


@pytest.mark.parametrize("solver", ['fixed-point', 'newton'])
def test_user_factor_runs_the_same_kernels(solver):
    # Cube and PolynomialFactor(3) without its z and z**2 terms differ;
    # compare each against the scalar root of 2 u + w . phi(x) [1, u^3] = H
    nominal, split, nets = cube_design(Cube())
    ctrl = nac.create_model_following_controller(nominal, split, nets,
                                                 K=1.0, solver=solver)
    W = np.array([0.1, 0.05, -0.2, 0.03])   # [1, x] kron [1, u^3]
    x, xa, xn, un = 0.4, 0.3, 0.0, 0.5
    y = ctrl.output(0, [], np.concatenate([[x, xa, xn, un], W]))
    H = un - 1.0 * (xa - xn) - (x - xa)
    a = W.reshape(2, 2).T @ [1.0, x]        # dhat = a0 + a1 u^3
    u = scipy.optimize.brentq(lambda v: 2 * v + a[0] + a[1] * v ** 3 - H,
                              -5, 5, xtol=1e-15)
    assert diagnostics(ctrl, y)['solver_status'] == 0
    np.testing.assert_allclose(y[0], u, atol=1e-9)
    with pytest.raises(ct.ControlArgument, match="compiled: the compiled"):
        nac.create_model_following_controller(nominal, split, nets,
                                              compiled=True)


@needs_numba
def test_polynomial_factors_compile():
    nominal, split, nets = cube_design(nac.PolynomialFactor(3))
    ctrl = nac.create_model_following_controller(nominal, split, nets,
                                                 compiled=True)
    law = nac.create_adaptive_law(nets, 1, compiled=True)
    assert ctrl.output(0, [], np.zeros(4 + 8))[-2] == 0    # converged
    # x = 1, e = x - xa = 1, u = 2, W = 0: dW = gamma kron([1, x], [1, u..u^3])
    np.testing.assert_allclose(
        law.dynamics(0, np.zeros(8), [1.0, 0.0, 2.0]),
        10.0 * np.kron([1.0, 1.0], [1.0, 2.0, 4.0, 8.0]), atol=1e-12)


def test_compiled_needs_numba_or_a_supported_design():
    nominal, split, nets = cube_design('sin')
    if not _kernels.available():
        with pytest.raises(ct.ControlArgument, match="needs numba"):
            nac.create_model_following_controller(nominal, split, nets,
                                                  compiled=True)
    split = nac.split_model(nominal)
    with pytest.raises(ct.ControlArgument, match="keep_residual=False"):
        nac.create_model_following_controller(
            nominal, split, nets, keep_residual=True, compiled=True)
    with pytest.raises(ct.ControlArgument, match="keep_residual=False"):
        nac.create_adaptive_loop(
            nominal, nominal, ct.nlsys(None, lambda t, x, u, p: -u,
                                       inputs=['xn[0]'], outputs=['un[0]'],
                                       name='ctrl'),
            nets, split=split, keep_residual=True, compiled=True)


@pytest.mark.parametrize("compiled", [None, False])
@pytest.mark.parametrize("x0, expected", [
    (1.0, nac.SolverStatus.CONVERGED), (0.0, nac.SolverStatus.SINGULAR),
    # invertible (its rows equilibrated, G is as well conditioned as at 1:
    # x[0] in a unit 1e9 or 1e13 times smaller), but G^-1 ~ 1 / x0 makes
    # the map expand: status only, the iterates of an expanding map are
    # not compared
    (1e-9, nac.SolverStatus.NOT_CONVERGED),
    (1e-13, nac.SolverStatus.NOT_CONVERGED)])
def test_singular_state_dependent_G_is_announced_alike(x0, expected,
                                                       compiled):
    # G = [g0 C(x)] = [[0, x0], [1, 0]]: singular at x0 = 0 (a zero row);
    # elsewhere its equilibrated condition number is 1
    split = nac.ModelSplit(lambda t, x, p: np.zeros(2), [[0.0], [1.0]], 2, 1,
                           slack=lambda t, x, p: np.array([[x[0]], [0.0]]))
    nominal = ct.nlsys(lambda t, x, u, p: np.array([0.0, u[0]]), None,
                       states=2, inputs=1)
    nets = nac.ChannelNetworks([nac.KroneckerBasis(x={1: 'trig'},
                                                   us={0: 'sin'}), None])
    inputs = np.concatenate([[x0, 0.2], [0.1, 0.1], [0.0, 0.0], [0.3],
                             0.1 * np.ones(nets.nweights)])
    D = np.array([[-1.0, -2.0]])
    ctrl = nac.create_model_following_controller(nominal, split, nets,
                                                 compiled=compiled,
                                                 safe_gain=D)
    y = ctrl.output(0.0, [], inputs)
    assert diagnostics(ctrl, y)['solver_status'] == expected
    assert np.all(np.isfinite(y))
    if expected == nac.SolverStatus.SINGULAR:
        # the safe control, the nominal law at the plant's state: u = un +
        # D (x - xn), un = 0.3, x - xn = [x0, 0.2]; slack control 0
        u = 0.3 + (D @ np.array([x0, 0.2])).item()
        np.testing.assert_allclose(y[:2], [u, 0.0], atol=1e-12)
        # without the fallback: V0 = [ud; 0], as documented
        plain = nac.create_model_following_controller(
            nominal, split, nets, compiled=compiled, fallback=False)
        np.testing.assert_array_equal(plain.output(0.0, [], inputs)[:2],
                                      [0.3, 0.0])


@pytest.mark.parametrize("compiled", [None, False])
def test_wrong_sizes_raise_on_both_paths(compiled):
    ex = vdp.paper_example()
    loop = ex.loop
    ctrl = nac.create_model_following_controller(
        loop.nominal_model, loop.split, loop.networks, compiled=compiled,
        name='mfc')
    with pytest.raises(ct.ControlDimension,
                       match=r"mfc: expected 61 input values .* got shape "
                             r"\(7,\)"):
        ctrl.output(0, [], np.zeros(7))
    law = nac.create_adaptive_law(loop.networks, 1, 1, compiled=compiled,
                                  name='law')
    with pytest.raises(ct.ControlDimension,
                       match="law: expected 54 states and 6 inputs"):
        law.dynamics(0, np.zeros(54), np.zeros(5))
    # a callable slack of the wrong shape is named, not used
    split = nac.ModelSplit(loop.split.f0, loop.split.g0, 2, 1,
                           slack=lambda t, x, p: np.ones((2, 2)))
    bad = nac.create_model_following_controller(
        loop.nominal_model, split, loop.networks, compiled=compiled)
    with pytest.raises(ct.ControlDimension,
                       match=r"slack C\(t, x, params\): expected shape "
                             r"\(2, 1\), got shape \(2, 2\)"):
        bad.output(0, [], np.zeros(61))


def test_one_source_for_the_kernels():
    # the uncompiled twins run the very code objects numba compiles
    for name, fun in _kernels._SOURCES.items():
        assert getattr(_kernels.plain, name).__code__ is fun.__code__
        compiled = getattr(_kernels.compiled, name)
        assert getattr(compiled, 'py_func', compiled).__code__ is \
            fun.__code__
