"""Direct MRAC blocks: hand-computed laws, ideal gains, python-control's example."""

import pickle

import numpy as np
import pytest
import scipy.signal
import control as ct

import neuroadapt_ctrl as nac

# A hand-solvable Lyapunov case: Am = diag(-1, -2), Q = diag(2, 4) -> P = I
AM2 = np.diag([-1.0, -2.0])
Q2 = np.diag([2.0, 4.0])
B2 = np.array([[0.0], [1.0]])


def features2(x):
    return np.array([1.0, x[0] * x[1]])


def law2(**options):
    return nac.create_mrac_law(AM2, B2, features=features2, Q=Q2, **options)


def test_lyapunov_matrix_solves_the_equation():
    Am = np.array([[0.0, 1.0], [-4.0, -2.0]])
    law = nac.create_mrac_law(Am, [0.0, 1.0], Q=np.diag([1.0, 3.0]))
    residual = Am.T @ law.P + law.P @ Am + np.diag([1.0, 3.0])
    np.testing.assert_allclose(residual, 0.0, atol=1e-12)
    np.testing.assert_allclose(law.P, ct.lyap(Am.T, np.diag([1.0, 3.0])),
                               rtol=1e-10)
    np.testing.assert_allclose(law2().P, np.eye(2), atol=1e-14)


def test_law_rates_match_hand_values():
    # x = [1, 2], xm = [0.5, 1.5]: e = [0.5, 0.5], s = e^T P B = 0.5
    x, xm, r = np.array([1.0, 2.0]), np.array([0.5, 1.5]), np.array([3.0])
    K = np.array([0.1, -0.2, 0.4, 0.3, -0.6])   # Kx (2), Kr (1), Theta (2)
    gx, gr, gt = 2.0, 3.0, 5.0
    rates = law2(gamma=[gx, gr, gt]).dynamics(0.0, K, [*x, *xm, *r])
    phi = np.array([1.0, 2.0])
    s = 0.5
    np.testing.assert_allclose(
        rates, [*(-gx * s * x), -gr * s * 3.0, *(gt * s * phi)],
        rtol=1e-14)
    # sigma and e-mod leak per block: - gamma (sigma + mu |s|) K
    leaky = law2(gamma=[gx, gr, gt], sigma=[0.1, 0.0, 0.2],
                 emod=[0.0, 1.0, 2.0]).dynamics(0.0, K, [*x, *xm, *r])
    leak = np.array([gx * 0.1] * 2 + [gr * 1.0 * s] + [gt * (0.2 + 2 * s)] * 2)
    np.testing.assert_allclose(leaky, rates - leak * K, rtol=1e-14)


def test_dead_zone_shrinks_s():
    x, xm, r = np.array([1.0, 2.0]), np.array([0.5, 1.5]), np.array([3.0])
    K = np.zeros(5)
    inside = law2(dead_zone=0.6).dynamics(0.0, K, [*x, *xm, *r])
    np.testing.assert_array_equal(inside, 0.0)
    shrunk = law2(dead_zone=0.4).dynamics(0.0, K, [*x, *xm, *r])
    full = law2().dynamics(0.0, K, [*x, *xm, *r])
    np.testing.assert_allclose(shrunk, full * (0.5 - 0.4) / 0.5, rtol=1e-12)


def test_projection_is_the_adaptive_laws_operator():
    """On its bound a column's rate never points out; inside it is off;
    and it is the same operator as `create_adaptive_law`'s."""
    rng = np.random.default_rng(1)
    bound = 1.5
    law = law2(gamma=4.0, bound=[np.inf, np.inf, bound])
    for _ in range(30):
        theta = rng.normal(size=2)
        theta *= bound / np.linalg.norm(theta)
        x, xm = rng.normal(size=2), rng.normal(size=2)
        K = np.concatenate([[0.0, 0.0, 0.0], theta])
        rates = law.dynamics(0.0, K, [*x, *xm, 1.0])[3:]
        assert theta @ rates <= 1e-12 * np.linalg.norm(rates)
        free = law2(gamma=4.0).dynamics(0.0, K * [1, 1, 1, .5, .5],
                                        [*x, *xm, 1.0])
        inside = law.dynamics(0.0, K * [1, 1, 1, .5, .5], [*x, *xm, 1.0])
        np.testing.assert_array_equal(inside, free)
    # the adaptive law's projection on the same vector, rate and error
    nets = nac.ChannelNetworks([nac.KroneckerBasis(x={0: 'sin'})])
    adaptive = nac.create_adaptive_law(nets, ninputs=1, gamma=4.0, sigma=0.0,
                                       bound=bound)
    W = np.array([1.2, 0.9])
    W *= bound / np.linalg.norm(W) * 0.99            # in the boundary layer
    z = 0.8                                          # x[0] of the network
    e_a = 0.7
    expected = adaptive.dynamics(0.0, W, [z, z - e_a, 0.0])
    # the MRAC Theta column with Phi = [1, sin z] and s = e_a
    single = nac.create_mrac_law(-1.0, 1.0, Q=2.0, gamma=4.0, bound=bound,
                                 features=nac.KroneckerBasis(x={0: 'sin'}))
    got = single.dynamics(0.0, np.array([0.0, 0.0, *W]),
                          [z, z - e_a, 0.0])[2:]     # P = 1: s = x - xm
    np.testing.assert_allclose(got, expected, rtol=1e-13)


def test_controller_output_matches_hand_value():
    ctrl = nac.create_mrac_controller(2, 1, features=features2)
    # Kx = [1, -1], Kr = 2, Theta = [0.5, 0.25]; x = [1, 2], r = 3
    u = ctrl.output(0.0, [], [1.0, 2.0, 3.0, 1.0, -1.0, 2.0, 0.5, 0.25])
    np.testing.assert_allclose(u, [1 - 2 + 6 - (0.5 + 0.25 * 2)], rtol=1e-14)


def test_gains_converge_to_the_ideal_ones_under_persistent_excitation():
    """x' = x + 2 (u + 0.5 - sin x + 0.3 cos x), Am = -2, Bm = 2, B = 1:
    Lambda = 2, so Kx* = (Am - A) / Lambda = -1.5, Kr* = Bm / Lambda = 1,
    Theta* = [0.5, -1, 0.3] on the 'trig' basis; r of two sinusoids."""
    theta = np.array([0.5, -1.0, 0.3])

    def rhs(t, x, u, p):
        return x + 2.0 * (u + theta @ [1.0, np.sin(x[0]), np.cos(x[0])])

    plant = ct.nlsys(rhs, None, states=['x[0]'], inputs=['u[0]'],
                     outputs=['x[0]'], name='plant')
    loop = nac.create_mrac_loop(plant, Am=-2.0, Bm=2.0, B=1.0, gamma=10.0,
                                features=nac.KroneckerBasis(x={0: 'trig'}))
    T = np.linspace(0, 60, 1201)
    resp = ct.input_output_response(
        nac.fuse(loop.sys), T, 3 * (np.sin(T) + np.sin(2.3 * T)),
        loop.initial_state([0.0]), solve_ivp_kwargs=dict(rtol=1e-6,
                                                         atol=1e-8))
    Kx, Kr, Th = nac.mrac_gains(resp, loop)
    gains = np.concatenate([Kx[:, 0], Kr[:, 0], Th[:, 0]])
    error = np.abs(gains - np.array([-1.5, 1.0, *theta])[:, None]).max(axis=0)
    at = np.searchsorted(T, [20.0, 60.0])
    assert error[at[1]] < 0.01                   # from 5.5 (Kr, Theta at 0)
    assert error[at[1]] < 0.2 * error[at[0]]     # and still shrinking


# python-control's examples/mrac_siso_lyapunov.py, its computation ported
# as it is (plots left out): plant x' = -x + 0.5 u, reference model
# xm' = -2 xm + 2 r, u = kx x + kr r, kr' = gam r e sign(B),
# kx' = gam x e sign(B), e = xm - x; r a square wave of 0.05 Hz on
# t = 0, 0.1, ..., 99.9; gam = 0.2, 1, 5; all from rest.
def script_loop():
    io_plant = ct.ss(-1, 0.5, 1, 0, inputs=('u'), outputs=('x'),
                     states=('x'), name='plant')
    io_ref_model = ct.ss(-2, 2, 1, 0, inputs=('r'), outputs=('xm'),
                         states=('xm'), name='ref_model')

    def adaptive_controller_state(_t, xc, uc, params):
        gam, signB = params["gam"], params["signB"]
        r, xm, x = uc[0], uc[1], uc[2]
        e = xm - x
        return [gam * r * e * signB, gam * x * e * signB]

    def adaptive_controller_output(_t, xc, uc, params):
        return [xc[1] * uc[2] + xc[0] * uc[0]]

    io_controller = ct.nlsys(
        adaptive_controller_state, adaptive_controller_output,
        inputs=('r', 'xm', 'x'), outputs=('u'), states=2,
        params={"gam": 1, "Am": -2, "Bm": 2, "signB": np.sign(0.5)},
        name='control', dt=0)
    return ct.interconnect(
        [io_plant, io_ref_model, io_controller],
        connections=[['plant.u', 'control.u'],
                     ['control.xm', 'ref_model.xm'],
                     ['control.x', 'plant.x']],
        inplist=['control.r', 'ref_model.r'], outlist=['plant.x', 'control.u'],
        dt=0)


def plant_rhs(t, x, u, params):
    return -x + 0.5 * u


def lyapunov_example_loop():
    """The same plant and reference as library blocks: B = sign(0.5) = 1
    (Lambda = 0.5 unknown), Q = 4 so that P B = 1, the script's scaling."""
    plant = ct.nlsys(plant_rhs, None, states=['x[0]'], inputs=['u[0]'],
                     outputs=['x[0]'], name='plant')
    return nac.create_mrac_loop(plant, Am=-2.0, Bm=2.0, B=1.0, Q=4.0)


@pytest.mark.parametrize('gam', [0.2, 1.0, 5.0])
def test_same_trajectory_as_python_controls_mrac_siso_lyapunov(gam):
    """Both integrated at rtol 1e-9, atol 1e-12: they agree to 1e-6 in x,
    u and both gains over the script's 100 s.  (At the script's default
    tolerances each is off the exact trajectory by up to 0.05 to 0.1 in x,
    after the square wave's edges, and the two differ by as much.)"""
    t_vec = np.arange(0, 100, 0.1)
    r = scipy.signal.square(2 * np.pi * 0.05 * t_vec)
    tight = dict(rtol=1e-9, atol=1e-12)
    script = ct.input_output_response(
        script_loop(), t_vec, [r, r], np.zeros(4), return_x=True,
        params={"gam": gam}, solve_ivp_kwargs=tight)
    loop = lyapunov_example_loop()
    ours = ct.input_output_response(
        nac.fuse(loop.sys), t_vec, r, loop.initial_state([0.0]),
        params={'mrac_gamma': gam}, solve_ivp_kwargs=tight)
    for name, theirs in (('x[0]', script.outputs[0]),
                         ('u[0]', script.outputs[1]),
                         ('Kr[0]', script.states[2]),
                         ('Kx[0]', script.states[3])):
        np.testing.assert_allclose(nac.signal(ours, name), theirs, rtol=0,
                                   atol=1e-6, err_msg=name)
    # and the published behaviour: gains head for kx* = -2, kr* = 4
    Kx, Kr, _ = nac.mrac_gains(ours, loop)
    assert Kx[0, 0, -1] < Kx[0, 0, 0] and Kr[0, 0, -1] > Kr[0, 0, 0]
    if gam == 5.0:
        np.testing.assert_allclose([Kx[0, 0, -1], Kr[0, 0, -1]], [-2, 4],
                                   atol=0.1)


def test_block_diagram_fused_and_uncompiled_agree():
    loop = lyapunov_example_loop()
    T = np.linspace(0, 20, 201)
    r = np.sign(np.sin(0.5 * T))
    X0 = loop.initial_state([0.5])
    base = ct.input_output_response(loop.sys, T, r, X0)
    fused = ct.input_output_response(nac.fuse(loop.sys), T, r, X0)
    np.testing.assert_allclose(fused.outputs, base.outputs, rtol=0,
                               atol=1e-12)
    plain = nac.create_mrac_loop(loop.plant, Am=-2.0, Bm=2.0, B=1.0, Q=4.0,
                                 compiled=False)
    other = ct.input_output_response(plain.sys, T, r, X0)
    np.testing.assert_allclose(other.outputs, base.outputs, rtol=0,
                               atol=1e-12)


def test_kronecker_and_user_features_give_the_same_law():
    basis = nac.KroneckerBasis(x={0: 'trig', 1: nac.PolynomialFactor(1)})
    own = nac.MRACFeatures(basis, 2)
    x = np.array([0.4, -1.3])
    np.testing.assert_allclose(own(x), basis(x), rtol=1e-14)
    a = nac.create_mrac_law(AM2, B2, features=basis, Q=Q2)
    b = nac.create_mrac_law(AM2, B2, features=lambda z: basis(z), Q=Q2)
    K = np.linspace(-1, 1, 2 + 1 + 6)
    inputs = [*x, 0.1, 0.2, 0.7]
    np.testing.assert_allclose(a.dynamics(0, K, inputs),
                               b.dynamics(0, K, inputs), rtol=1e-14)


def test_loop_pickles_and_initial_state_checks():
    loop = lyapunov_example_loop()
    again = pickle.loads(pickle.dumps(loop))
    X0 = loop.initial_state([0.5], Kx0=[[-1.0]], Kr0=[2.0])
    np.testing.assert_array_equal(X0, [0.5, 0.5, -1.0, 2.0])
    np.testing.assert_array_equal(again.sys._rhs(0.0, X0, [1.0]),
                                  loop.sys._rhs(0.0, X0, [1.0]))
    with pytest.raises(ct.ControlDimension, match="Kx0: expected 1 values"):
        loop.initial_state([0.5], Kx0=[1.0, 2.0])


@pytest.mark.parametrize('kwargs, error, match', [
    (dict(Am=1.0, B=1.0), ct.ControlArgument, "Am: expected a Hurwitz"),
    (dict(Am=np.ones((2, 3)), B=1.0), ct.ControlDimension,
     "Am: expected a square matrix"),
    (dict(Am=AM2, B=[1.0, 2.0, 3.0]), ct.ControlDimension,
     r"B: expected a matrix of shape \(2, m\)"),
    (dict(Am=-1.0, B=1.0, Q=-1.0), ct.ControlArgument,
     "Q: expected a positive definite"),
    (dict(Am=-1.0, B=1.0, gamma=0.0), ct.ControlArgument,
     "gamma: expected positive"),
    (dict(Am=-1.0, B=1.0, gamma=[1.0, 2.0]), ct.ControlDimension,
     "gamma: expected a scalar or a vector of length 3"),
    (dict(Am=-1.0, B=1.0, bound=10.0, projection_tolerance=2.0),
     ct.ControlArgument, r"projection_tolerance: expected values in \(0, 1\]"),
    (dict(Am=-1.0, B=1.0, projection_tolerance=0.2), ct.ControlArgument,
     r"projection_tolerance: 0.2 is the width .* bound is not given"),
    (dict(Am=-1.0, B=1.0, features=nac.KroneckerBasis(u={0: 'sin'})),
     ct.ControlArgument, "features: expected a basis of the state only"),
    (dict(Am=-1.0, B=1.0, features=nac.KroneckerBasis(x={3: 'sin'})),
     ct.ControlDimension, "features: x index 3 out of range"),
    (dict(Am=-1.0, B=1.0, features='trig'), ct.ControlArgument,
     "features: expected a KroneckerBasis, a callable"),
    (dict(Am=-1.0, B=1.0, features=lambda x: 1.0), ct.ControlDimension,
     "features: expected a function returning a vector"),
])
def test_bad_arguments(kwargs, error, match):
    with pytest.raises(error, match=match):
        nac.create_mrac_law(**kwargs)


def test_unknown_mrac_parameter_raises():
    loop = lyapunov_example_loop()
    with pytest.raises(ct.ControlArgument,
                       match="unknown MRAC parameter 'mrac_gama'"):
        ct.input_output_response(loop.sys, [0, 1], 0.0,
                                 loop.initial_state([0.0]),
                                 params={'mrac_gama': 2.0})


def test_plant_of_the_wrong_size_raises():
    with pytest.raises(ct.ControlDimension, match="plant: expected 2 states"):
        nac.create_mrac_loop(nac.create_reference_model(-1.0, 1.0,
                                                        name='plant'),
                             Am=AM2, Bm=B2, B=B2)
