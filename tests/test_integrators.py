"""The fixed-step RK4 against exact solutions."""

import numpy as np
import pytest
import control as ct
from scipy.integrate import solve_ivp

import neuroadapt_ctrl as nac
from neuroadapt_ctrl.integrators import central_jacobian, fastest_rate


def test_rk4_fourth_order_convergence():
    # y' = A y, a rotation with decay: exact y(t) = expm(A t) y0
    A = np.array([[-0.1, 2.0], [-2.0, -0.1]])
    exact = np.exp(-0.1) * np.array([np.cos(2.0) + np.sin(2.0),
                                     np.cos(2.0) - np.sin(2.0)])
    errors = []
    for step in (0.1, 0.05):
        sol = solve_ivp(lambda t, y: A @ y, (0, 1), [1.0, 1.0], method=nac.RK4,
                        step=step, t_eval=[1.0])
        errors.append(np.abs(sol.y[:, -1] - exact).max())
    assert 14 < errors[0] / errors[1] < 18       # 2**4 = 16


def test_rk4_steps_land_on_the_grid_and_count_evaluations():
    sol = solve_ivp(lambda t, y: np.ones(1), (0, 1), [0.0], method=nac.RK4,
                    step=0.1, dense_output=True)
    np.testing.assert_allclose(sol.t, np.linspace(0, 1, 11), atol=1e-15)
    np.testing.assert_allclose(sol.y[0], sol.t, atol=1e-14)
    assert sol.nfev == 1 + 4 * 10


def test_rk4_dense_output_is_exact_for_cubics():
    # y' = 3 t^2: RK4 is exact for this and Hermite reproduces cubics
    sol = solve_ivp(lambda t, y: [3 * t ** 2], (0, 1), [0.0], method=nac.RK4,
                    step=0.25, t_eval=[0.1, 0.33, 0.9])
    np.testing.assert_allclose(sol.y[0], np.array([0.1, 0.33, 0.9]) ** 3,
                               atol=1e-14)


def test_rk4_through_input_output_response():
    sys = ct.nlsys(lambda t, x, u, p: -x + u, None, states=1, inputs=1)
    T = np.arange(0, 2.0001, 0.01)
    resp = ct.input_output_response(sys, T, 1.0, [0.0], solve_ivp_method=nac.RK4,
                                    solve_ivp_kwargs={'step': 0.01})
    np.testing.assert_allclose(resp.outputs, 1 - np.exp(-T), atol=1e-9)


@pytest.mark.parametrize("step", [0.0, -0.1, np.nan, 'big'])
def test_rk4_bad_step(step):
    with pytest.raises(ValueError, match="step: expected a positive step size"):
        solve_ivp(lambda t, y: -y, (0, 1), [1.0], method=nac.RK4, step=step)


def test_rk4_reports_divergence():
    with np.errstate(over='ignore', invalid='ignore'):
        sol = solve_ivp(lambda t, y: y ** 2, (0, 5), [10.0], method=nac.RK4,
                        step=0.1)
    assert not sol.success and 'non-finite state' in sol.message


def _nonlinear(z):
    return np.array([z[0] ** 2 * z[1], np.sin(z[1]) + z[2] ** 3,
                     np.exp(z[0])])


def _nonlinear_jacobian(z):
    return np.array([[2 * z[0] * z[1], z[0] ** 2, 0.0],
                     [0.0, np.cos(z[1]), 3 * z[2] ** 2],
                     [np.exp(z[0]), 0.0, 0.0]])


def test_central_jacobian_against_the_exact_one():
    z = np.array([0.7, -1.3, 2.1])
    exact = _nonlinear_jacobian(z)
    # truncation ~h^2 and rounding ~1e-16 / h: both far below 1e-8, which
    # a one-sided difference (error ~h) would miss
    for steps in (1e-6, 1e-6 * np.array([1.0, 3.0, 0.5])):
        J = central_jacobian(_nonlinear, z, steps)
        np.testing.assert_allclose(J, exact, rtol=1e-8,
                                   atol=1e-8 * np.abs(exact).max())
    # points as columns: each point's Jacobian
    Z = np.column_stack([z, -z, 2 * z])
    J = central_jacobian(_nonlinear, Z, 1e-6)
    assert J.shape == (3, 3, 3)
    for k in range(3):
        exact = _nonlinear_jacobian(Z[:, k])
        np.testing.assert_allclose(J[:, :, k], exact, rtol=1e-8,
                                   atol=1e-8 * np.abs(exact).max())


def test_fastest_rate_is_nan_where_the_rhs_fails():
    A = np.array([[-1.0, 2.0], [0.0, -3.0]])
    assert fastest_rate(lambda t, x: A @ x, 0.0, [1.0, 2.0]) == \
        pytest.approx(3.0, rel=1e-8)

    def fails(t, x):
        raise RuntimeError("no rate here")
    assert np.isnan(fastest_rate(fails, 0.0, [1.0, 2.0]))
    assert np.isnan(fastest_rate(lambda t, x: np.sqrt(x - 1.0), 0.0,
                                 [1.0, 2.0]))
