"""The compiled loop's integration drivers, run as the Python they are.

`drivers.run_dopri` claims to be scipy's RK45 step for step: same initial
step, same accepted and rejected steps (the same number of evaluations),
the same dense output at the sample times.  Run in Python with the same
right-hand side, it must agree with `scipy.integrate.solve_ivp` to
rounding.
"""

import numpy as np
import pytest
import scipy.integrate

from neuroadapt_ctrl import drivers


class ForcedVanDerPol:
    """``x'' = mu (1 - x^2) x' - x + u``, outputs ``[x, x x']``; counts the
    evaluations that ask for rates."""

    def __init__(self, mu):
        self.mu, self.evaluations = mu, 0

    def __call__(self, t, x, u, data, fault, updates):
        if updates:
            self.evaluations += 1
        dx = np.array([x[1], self.mu * (1 - x[0] ** 2) * x[1] - x[0] + u[0]])
        return dx, np.array([x[0], x[0] * x[1]])


@pytest.mark.parametrize('mu, rtol, atol', [(1.0, 1e-3, 1e-6),
                                            (8.0, 1e-6, 1e-9),
                                            (3.0, 1e-4, 1e-3)])
def test_run_dopri_is_scipys_rk45(mu, rtol, atol):
    T = np.linspace(0.0, 12.0, 241)
    U = np.sin(1.3 * T).reshape(1, -1)
    x0 = np.array([2.0, 0.0])
    ours = ForcedVanDerPol(mu)
    states, outputs, count, code, _, _ = drivers.run_dopri(
        ours, T, U, x0, T, rtol, np.full(2, atol), None, np.zeros(1))
    theirs = ForcedVanDerPol(mu)
    sol = scipy.integrate.solve_ivp(
        lambda t, x: theirs(t, x, drivers.interpolate(T, U, t), None, None,
                            True)[0],
        (T[0], T[-1]), x0, method='RK45', t_eval=T, rtol=rtol, atol=atol)
    assert sol.success and code == 0 and count == T.size
    # the same steps, rejected ones included: the same evaluations
    assert ours.evaluations == theirs.evaluations == sol.nfev
    scale = np.abs(sol.y).max()
    np.testing.assert_allclose(states, sol.y, rtol=0, atol=1e-12 * scale)
    expected = np.array([sol.y[0], sol.y[0] * sol.y[1]])
    np.testing.assert_allclose(outputs, expected, rtol=0,
                               atol=1e-12 * np.abs(expected).max())


def test_run_dopri_samples_between_steps_and_at_the_end():
    """Sparse and dense sample grids give the same trajectory (the steps do
    not depend on where it is sampled), ending at T's end."""
    T = np.linspace(0.0, 5.0, 11)
    U = np.zeros((1, T.size))
    fine = np.linspace(0.0, 5.0, 501)
    runs = [drivers.run_dopri(ForcedVanDerPol(2.0), T, U, np.array([1.0, 0.0]),
                              t_eval, 1e-5, np.full(2, 1e-8), None,
                              np.zeros(1)) for t_eval in (T, fine)]
    coarse, dense = runs[0][0], runs[1][0]
    np.testing.assert_allclose(coarse, dense[:, ::50], rtol=0, atol=1e-13)
    assert runs[0][2] == T.size and runs[1][2] == fine.size


def test_run_dopri_reports_a_non_finite_rate_where_it_happens():
    def blows_up(t, x, u, data, fault, updates):
        return (np.array([np.inf]) if t > 1.0 else x ** 2), x.copy()
    T = np.linspace(0.0, 3.0, 7)
    states, _, count, code, t, x = drivers.run_dopri(
        blows_up, T, np.zeros((0, T.size)), np.array([0.1]), T, 1e-3,
        np.full(1, 1e-6), None, np.zeros(1))
    assert code == 1 and t > 1.0 and np.all(np.isfinite(x))
    assert count <= 3 and np.all(np.isfinite(states[:, :count]))


def test_interpolate_is_python_controls_input_interpolation():
    T = np.array([0.0, 1.0, 3.0])
    U = np.array([[0.0, 2.0, -2.0]])
    for t, expected in ((0.5, 1.0), (2.0, 0.0), (3.0, -2.0), (0.0, 0.0)):
        assert drivers.interpolate(T, U, t)[0] == pytest.approx(expected,
                                                                abs=1e-15)


def test_run_rk4_is_nac_rk4_through_solve_ivp():
    """The compiled loop's RK4 driver, run in Python, against `nac.RK4`
    through scipy: the same steps, and the same Hermite samples between
    them."""
    import neuroadapt_ctrl as nac
    T = np.linspace(0.0, 3.0, 31)
    U = np.cos(T).reshape(1, -1)
    t_eval = np.linspace(0.0, 3.0, 47)         # mostly between steps
    x0 = np.array([1.5, -0.5])
    states, outputs, count, code, _, _ = drivers.run_rk4(
        ForcedVanDerPol(1.5), T, U, x0, t_eval, 0.02, None, np.zeros(1))
    rates = ForcedVanDerPol(1.5)
    sol = scipy.integrate.solve_ivp(
        lambda t, x: rates(t, x, drivers.interpolate(T, U, t), None, None,
                           True)[0],
        (T[0], T[-1]), x0, method=nac.RK4, step=0.02, t_eval=t_eval)
    assert code == 0 and count == t_eval.size
    np.testing.assert_allclose(states, sol.y, rtol=0, atol=1e-14)
    np.testing.assert_allclose(outputs[0], sol.y[0], rtol=0, atol=1e-14)
