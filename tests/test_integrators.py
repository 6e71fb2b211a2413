"""The fixed-step RK4 against exact solutions."""

import numpy as np
import pytest
import control as ct
from scipy.integrate import solve_ivp

import neuroadapt_ctrl as nac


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
