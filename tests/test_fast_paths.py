"""The fast paths compute what the block diagram computes."""

import numpy as np
import pytest
import control as ct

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
    diagram = ct.input_output_response(ex.adaptive.sys, T, 0, ex.adaptive.X0,
                                       **RK4)
    fused = ct.input_output_response(nac.fuse(ex.adaptive.sys), T, 0,
                                     ex.adaptive.X0, **RK4)
    assert fused.output_labels == diagram.output_labels
    np.testing.assert_allclose(fused.states, diagram.states, atol=1e-8,
                               rtol=0)
    np.testing.assert_allclose(fused.outputs, diagram.outputs, atol=1e-8,
                               rtol=0)


def test_fused_passes_params_to_every_block():
    ex = vdp.paper_example()
    fused = nac.fuse(ex.adaptive.sys)
    X = ex.adaptive.X0 + 0.05 * np.arange(ex.adaptive.X0.size) / 60
    for params in ({'nac_K': 3.0}, {'nac_gamma': 1.0, 'nac_sigma': 0.5}):
        np.testing.assert_allclose(
            fused.dynamics(0.3, X, [], params=params),
            ex.adaptive.sys.dynamics(0.3, X, [], params=params), atol=1e-13)


def test_fuse_refuses_algebraic_loops_and_other_systems():
    a = ct.nlsys(None, lambda t, x, u, p: u, inputs=['b'], outputs=['a'],
                 name='A')
    b = ct.nlsys(None, lambda t, x, u, p: u, inputs=['a'], outputs=['b'],
                 name='B')
    loop = ct.interconnect([a, b], inplist=[], outlist=['a'])
    with pytest.raises(ct.ControlArgument, match="form an algebraic loop"):
        nac.fuse(loop)
    with pytest.raises(ct.ControlArgument, match="sys: expected a continuous"):
        nac.fuse(a)


def controller_inputs(module, seed):
    """Controller inputs at a random state with random weights."""
    ex = module.paper_example()
    rng = np.random.default_rng(seed)
    n, m = ex.loop.split.nstates, ex.loop.split.ninputs
    return ex, np.concatenate([rng.normal(scale=0.4, size=3 * n),
                               rng.normal(scale=0.3, size=m),
                               rng.normal(scale=0.02,
                                          size=ex.loop.networks.nweights)])


@needs_numba
@pytest.mark.parametrize("module", [vdp, dp])
@pytest.mark.parametrize("seed", [0, 1])
def test_compiled_solve_matches_numpy(module, seed):
    ex, inputs = controller_inputs(module, seed)
    loop = ex.loop
    args = (loop.nominal_model, loop.split, loop.networks)
    fast = nac.create_model_following_controller(*args, K=3.0, compiled=True)
    slow = nac.create_model_following_controller(*args, K=3.0, compiled=False)
    y_fast, y_slow = fast.output(0, [], inputs), slow.output(0, [], inputs)
    diag = fast.output_labels.index('solver_iterations')
    fast_d = dict(zip(fast.output_labels, y_fast))
    slow_d = dict(zip(fast.output_labels, y_slow))
    assert fast_d['solver_status'] == slow_d['solver_status'] == 0
    np.testing.assert_allclose(y_fast[:diag], y_slow[:diag], atol=1e-12)
    assert fast_d['solver_iterations'] == slow_d['solver_iterations']
    assert fast_d['solver_rate'] == pytest.approx(slow_d['solver_rate'],
                                                  rel=1e-6)


@needs_numba
@pytest.mark.parametrize("module", [vdp, dp])
def test_compiled_adaptive_law_matches_numpy(module):
    ex = module.paper_example()
    nets, split = ex.loop.networks, ex.loop.split
    rng = np.random.default_rng(5)
    W = rng.normal(size=nets.nweights)
    inputs = rng.normal(size=2 * split.nstates + split.nstates)
    laws = [nac.create_adaptive_law(nets, split.ninputs, split.nslack,
                                    gamma=7.0, sigma=0.3, compiled=c)
            for c in (True, False)]
    np.testing.assert_allclose(laws[0].dynamics(0, W, inputs),
                               laws[1].dynamics(0, W, inputs), atol=1e-12)


def test_compiled_needs_supported_design():
    nets = nac.ChannelNetworks([nac.KroneckerBasis(x={0: nac.PolynomialFactor(2)},
                                                   u={0: 'sin'})])
    split = nac.ModelSplit(lambda t, x, p: np.zeros(1), [[1.0]], 1, 1)
    nominal = ct.nlsys(lambda t, x, u, p: u, None, states=1, inputs=1)
    with pytest.raises(ct.ControlArgument, match="compiled: the compiled solve"):
        nac.create_model_following_controller(nominal, split, nets,
                                              compiled=True)
    with pytest.raises(ct.ControlArgument, match="compiled: the compiled update"):
        nac.create_adaptive_law(nets, 1, compiled=True)


@needs_numba
@pytest.mark.parametrize("x0, expected", [
    (1.0, nac.SolverStatus.CONVERGED), (0.0, nac.SolverStatus.SINGULAR),
    (1e-13, nac.SolverStatus.SINGULAR),
    # invertible, but G^-1 ~ 1e9 makes the map expand
    (1e-9, nac.SolverStatus.NOT_CONVERGED)])
def test_compiled_and_numpy_agree_on_singular_state_dependent_G(x0, expected):
    # G = [g0 C(x)] = [[0, x0], [1, 0]]: singular at x0 = 0, 1-norm
    # condition number 1 / |x0| (above MAX_CONDITION = 1e12 for 1e-13)
    split = nac.ModelSplit(lambda t, x, p: np.zeros(2), [[0.0], [1.0]], 2, 1,
                           slack=lambda t, x, p: np.array([[x[0]], [0.0]]))
    nominal = ct.nlsys(lambda t, x, u, p: np.array([0.0, u[0]]), None,
                       states=2, inputs=1)
    nets = nac.ChannelNetworks([nac.KroneckerBasis(x={1: 'trig'},
                                                   us={0: 'sin'}), None])
    inputs = np.concatenate([[x0, 0.2], [0.1, 0.1], [0.0, 0.0], [0.3],
                             0.1 * np.ones(nets.nweights)])
    outputs = [nac.create_model_following_controller(
        nominal, split, nets, compiled=compiled).output(0.0, [], inputs)
        for compiled in (True, False)]
    status = [dict(zip(nac.DIAGNOSTIC_OUTPUTS, y[-4:]))['solver_status']
              for y in outputs]
    assert status == [expected, expected]
    np.testing.assert_allclose(outputs[0], outputs[1], rtol=1e-9, atol=1e-12)
