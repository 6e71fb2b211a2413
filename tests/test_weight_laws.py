"""Robust weight laws (e-mod, projection, dead zone), adaptation on and off."""

import numpy as np
import pytest
import control as ct

import neuroadapt_ctrl as nac
from neuroadapt_ctrl.systems import van_der_pol as vdp

TRIG = nac.ChannelNetworks([nac.KroneckerBasis(x={0: 'trig'})])
W_STAR = np.array([0.3, 0.5, 0.0])      # d(x) = 0.3 + 0.5 sin x


def scalar_loop(**options):
    """x' = -x + u + d(x), d = W*^T [1, sin x, cos x]: e_a' = d - dhat - e_a.

    The nominal controller is python-control's state feedback, so the
    desired state ``xd[0]`` and input ``ud[0]`` are the loop's first inputs.
    """
    def model(t, x, u, p):
        return -x + u

    def actual(t, x, u, p):
        return model(t, x, u, p) + W_STAR @ [1.0, np.sin(x[0]), np.cos(x[0])]

    plant = ct.nlsys(actual, None, states=['x[0]'], inputs=['u[0]'],
                     outputs=['x[0]'], name='plant')
    nominal = ct.nlsys(model, None, states=['xn[0]'], inputs=['un[0]'],
                       outputs=['xn[0]'], name='nominal_model')
    ctrl, _ = ct.create_statefbk_iosystem(nominal, np.array([[1.0]]))
    return nac.create_adaptive_loop(plant, nominal, ctrl, TRIG, **options)


def law_rates(W, e, x=0.0, **options):
    law = nac.create_adaptive_law(TRIG, ninputs=1, **options)
    return law.dynamics(0.0, np.asarray(W, float), [x, x - e, 0.0])


def test_default_law_is_the_papers():
    W, e, x = np.array([0.2, -0.1, 0.4]), 0.3, 0.7
    phi = np.array([1.0, np.sin(x), np.cos(x)])
    np.testing.assert_allclose(
        law_rates(W, e, x, gamma=2.0, sigma=0.1),
        2.0 * (e * phi - 0.1 * W), rtol=1e-12, atol=1e-15)


def test_emod_leaks_in_proportion_to_the_error():
    W, x = np.array([0.2, -0.1, 0.4]), 0.7
    phi = np.array([1.0, np.sin(x), np.cos(x)])
    for e in (0.3, -0.3):
        np.testing.assert_allclose(
            law_rates(W, e, x, gamma=2.0, sigma=0.0, emod=0.5),
            2.0 * (e * phi - 0.5 * abs(e) * W), rtol=1e-12, atol=1e-15)


def test_dead_zone_stops_learning_inside_and_shrinks_the_error_outside():
    W, x = np.array([0.2, -0.1, 0.4]), 0.7
    phi = np.array([1.0, np.sin(x), np.cos(x)])
    for e in (0.05, -0.1, 0.0):
        np.testing.assert_array_equal(
            law_rates(W, e, x, gamma=2.0, sigma=0.0, dead_zone=0.1), 0.0)
    np.testing.assert_allclose(
        law_rates(W, -0.25, x, gamma=2.0, sigma=0.0, dead_zone=0.1),
        2.0 * -0.15 * phi, rtol=1e-12)


def test_projection_never_points_out_of_the_ball_on_its_boundary():
    rng = np.random.default_rng(0)
    bound = 2.0
    for _ in range(50):
        W = rng.normal(size=3)
        W *= bound / np.linalg.norm(W)          # on the bound
        e, x = rng.normal(), rng.normal()
        rates = law_rates(W, e, x, gamma=5.0, sigma=0.0, bound=bound)
        assert W @ rates <= 1e-12 * np.linalg.norm(rates)
        inside = law_rates(0.5 * W, e, x, gamma=5.0, sigma=0.0, bound=bound)
        free = law_rates(0.5 * W, e, x, gamma=5.0, sigma=0.0)
        np.testing.assert_array_equal(inside, free)   # inactive inside


def test_projection_keeps_the_weights_within_the_bound_in_a_run():
    ex = vdp.paper_example()
    free = ex.adaptive.simulate(ex.timepts)
    peak = nac.weight_norms(free, ex.loop).max(axis=1)
    bound = 0.5 * peak.max()              # the unprojected run goes past it
    assert peak.max() > bound
    ex = vdp.paper_example(bound=bound)
    resp = ex.adaptive.simulate(ex.timepts,
                                solve_ivp_kwargs=dict(rtol=1e-8, atol=1e-10))
    norms = nac.weight_norms(resp, ex.loop)
    assert norms.max() <= bound * (1 + 1e-6)
    assert norms.max() >= 0.9 * bound       # and the bound was reached


def test_emod_lyapunov_function_decreases_outside_its_residual_set():
    """V = e^2/2 + ||W - W*||^2 / (2 gamma); V' = -e^2 - mu |e| W~^T W.

    So V' <= -|e| (|e| - mu ||W*||^2 / 4) < 0 where |e| exceeds
    mu ||W*||^2 / 4; checked along a simulated run, from weights far off.
    """
    gamma, mu = 5.0, 2.0
    loop = scalar_loop(gamma=gamma, sigma=0.0, emod=mu)
    T = np.linspace(0.0, 20.0, 10001)
    U = np.vstack([np.sin(T), np.zeros_like(T)])        # xd[0], ud[0]
    W0 = np.array([2.0, -2.0, 1.0])
    resp = ct.input_output_response(
        nac.fuse(loop.sys), T, U, loop.initial_state([0.0], W0=W0),
        solve_ivp_method=nac.RK4, solve_ivp_kwargs={'step': 2e-3})
    e = nac.approximation_error(resp)[0]
    W = nac.weight_history(resp, loop)[0]
    V = e ** 2 / 2 + np.sum((W - W_STAR[:, None]) ** 2, axis=0) / (2 * gamma)
    residual = mu * (W_STAR @ W_STAR) / 4
    outside = np.abs(e) > 2 * residual
    both = outside[1:] & outside[:-1]
    assert both.sum() > 100                      # the set is visited
    assert np.all(np.diff(V)[both] < 0)
    assert V[-1] < 0.1 * V[0]


def test_adapt_input_freezes_and_scales_the_weights():
    W, e = np.array([0.2, -0.1, 0.4]), 0.3
    law = nac.create_adaptive_law(TRIG, ninputs=1, enable_input=True)
    assert law.input_labels[-1] == 'adapt'
    on = law.dynamics(0.0, W, [0.0, -e, 0.0, 1.0])
    np.testing.assert_array_equal(law.dynamics(0.0, W, [0.0, -e, 0.0, 0.0]),
                                  0.0)
    np.testing.assert_allclose(law.dynamics(0.0, W, [0.0, -e, 0.0, 0.25]),
                               0.25 * on, rtol=1e-12)
    np.testing.assert_allclose(on, law_rates(W, e), rtol=1e-12)
    with pytest.raises(ct.ControlArgument, match="input 'adapt' must be in"):
        law.dynamics(0.0, W, [0.0, -e, 0.0, 1.5])


def test_loop_adaptation_input_holds_the_weights_while_off():
    loop = scalar_loop(gamma=5.0, adaptation_input=True)
    assert list(loop.sys.input_labels) == ['xd[0]', 'ud[0]', 'adapt']
    T = np.linspace(0.0, 10.0, 1001)
    adapt = (T < 5.0).astype(float)
    U = np.vstack([np.sin(T), np.zeros_like(T), adapt])
    resp = ct.input_output_response(
        loop.sys, T, U, loop.initial_state([0.0]),
        solve_ivp_method=nac.RK4, solve_ivp_kwargs={'step': 0.01})
    W = nac.weight_history(resp, loop)[0]
    assert np.ptp(W[:, T <= 4.9], axis=1).max() > 0.1        # learning
    frozen = W[:, T >= 5.0]
    np.testing.assert_array_equal(frozen, frozen[:, :1] * np.ones_like(frozen))


def test_with_weights_resets_mid_run():
    loop = scalar_loop(gamma=5.0)
    T1, T2 = np.linspace(0.0, 5.0, 51), np.linspace(5.0, 10.0, 51)

    def U(T):
        return np.vstack([np.sin(T), np.zeros_like(T)])
    first = ct.input_output_response(loop.sys, T1, U(T1),
                                     loop.initial_state([0.0]))
    assert np.abs(nac.weight_history(first, loop)[0][:, -1]).max() > 0.05
    state = loop.with_weights(first.states[:, -1])
    second = ct.input_output_response(loop.sys, T2, U(T2), state)
    np.testing.assert_array_equal(nac.weight_history(second, loop)[0][:, 0],
                                  0.0)
    np.testing.assert_array_equal(second.states[:3, 0], first.states[:3, -1])
    with pytest.raises(ct.ControlDimension, match="W: expected shape"):
        loop.with_weights(state, np.ones(2))


@pytest.mark.parametrize('kwargs, match', [
    (dict(emod=-1.0), "emod: expected non-negative"),
    (dict(dead_zone=[0.1, 0.2]), "dead_zone: expected a scalar or a vector"),
    (dict(bound=0.0), "bound: expected positive"),
    (dict(bound=np.nan), "bound"),
    (dict(bound=10.0, projection_tolerance=2.0),
     r"projection_tolerance: expected values in \(0, 1\]"),
    (dict(projection_tolerance=0.2),
     r"projection_tolerance: 0.2 is the width of the projection onto the "
     r"ball of radius bound, but bound is not given"),
    (dict(enable_input='yes'), "enable_input: expected True or False"),
])
def test_weight_law_bad_input(kwargs, match):
    with pytest.raises((ct.ControlArgument, ct.ControlDimension), match=match):
        nac.create_adaptive_law(TRIG, ninputs=1, **kwargs)


def test_bound_per_channel_with_none_as_inf():
    nets = nac.ChannelNetworks(nac.KroneckerBasis(x={0: 'trig'}), 2)
    law = nac.create_adaptive_law(nets, ninputs=1, sigma=0.0,
                                  bound=[1.0, np.inf])
    W = np.array([1.0, 0, 0, 1.0, 0, 0])        # both on a unit norm
    rates = law.dynamics(0.0, W, [0.0, 0.0, -1.0, -1.0, 0.0])
    assert rates[:3] @ W[:3] <= 1e-12           # channel 0 projected
    assert rates[3:] @ W[3:] > 1.0              # channel 1 free


@pytest.mark.parametrize("factory", ["adaptive", "mrac"])
def test_a_bound_whose_square_underflows_is_refused(factory):
    # the projection divides by bound**2: 1e-300 was a ZeroDivisionError
    # deep in the first evaluation
    with pytest.raises(ct.ControlArgument,
                       match=r"bound: expected values of at least 1e-150"):
        if factory == "adaptive":
            nac.create_adaptive_law(
                nac.ChannelNetworks([nac.KroneckerBasis(x={0: 'trig'})]),
                1, 0, bound=1e-300)
        else:
            plant = ct.nlsys(lambda t, x, u, p: -x + u, None,
                             states=['x[0]'], inputs=['u[0]'],
                             outputs=['x[0]'], name='plant')
            nac.create_mrac_loop(plant, Am=-2.0, Bm=2.0, B=1.0, bound=1e-300)
