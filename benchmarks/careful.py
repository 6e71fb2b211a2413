"""A second yardstick: the paper's two loops written with care in numpy.

The same work as ``baseline.py`` (fixed-step RK4, dt = 0.01, fixed-point
solve at every stage), hand-specialised to each example the way
``../shared/design.md`` says a fast loop is written: the state factors of
the basis once per right-hand side, the weights folded at the state
(``Phi_x^T M_i``) once, so each iteration costs only the control factors;
outer products, never ``np.kron``.  It is what a generic library has to
compete with.  The benchmark checks that it gives the same trajectories.
"""

import numpy as np

from baseline import MAXITER, TOL, nominal_pendulum_control, rk4, trig
from neuroadapt_ctrl.systems import double_pendulum as dp
from neuroadapt_ctrl.systems import van_der_pol as vdp


def sines(V):
    """kron of [1, sin v] over the entries of V, by outer products."""
    out = np.ones(1)
    for v in V:
        out = np.outer(out, [1.0, np.sin(v)]).ravel()
    return out


def fixed_point(Ginv, G, H, dhat, V0):
    V = V0
    scale = TOL * max(1.0, np.abs(H).max())
    for _ in range(MAXITER + 1):
        d = dhat(V)
        if np.abs(G @ V + d - H).max() <= scale:
            return V, d
        V = Ginv @ (H - d)
    raise RuntimeError("fixed point did not converge")


def van_der_pol(tfinal=vdp.TFINAL, X0=vdp.X0):
    """The Van der Pol loop: returns (t, x, xd, xa, W) histories."""
    ex = vdp.paper_example()
    gain = ex.loop.nominal_controller.lqr_gain
    C = vdp.SLACK
    gamma, sigma = 10.0, 1e-6

    def rhs(t, y):
        x, xd, xa = y[:2], y[2:4], y[4:6]
        W = y[6:].reshape(2, 9, 3)          # (channel, state part, control)
        ud = -gain @ xd
        fstar = vdp.vector_field(xd, ud)
        f0 = vdp.vector_field(x, [0.0])
        g0 = np.array([[0.0], [1 + x[0] ** 2 + x[1] ** 2]])
        G = np.hstack([g0, C])
        H = fstar - (xa - xd) - (x - xa) - f0
        phi_x = np.outer(trig(x[0]), trig(x[1])).ravel()
        folded = phi_x @ W                  # (2, 3): one product per RHS
        V, d = fixed_point(np.linalg.inv(G), G, H,
                           lambda V: folded @ trig(V[1]),
                           np.array([ud[0], 0.0]))
        u, us = V[:1], V[1:]
        dx = vdp.vector_field(x, u) + vdp.disturbance(x)
        dxa = f0 + g0 @ u + C @ us + d + (x - xa)
        e = x - xa
        dW = gamma * e[:, None, None] * np.outer(phi_x, trig(us[0])) \
            - gamma * sigma * W
        return np.concatenate([dx, fstar, dxa, dW.ravel()])

    y0 = np.concatenate([X0, X0, X0, np.zeros(54)])
    t, ys = rk4(rhs, y0, tfinal)
    return t, ys[:, :2].T, ys[:, 2:4].T, ys[:, 4:6].T, ys[:, 6:].T


def double_pendulum(tfinal=dp.TFINAL):
    """The pendulum loop: returns (t, x, xd, xa, W) histories."""
    G = np.hstack([dp.G0, dp.SLACK])
    Ginv = np.linalg.inv(G)
    K = 5.0
    gamma, sigma = 20.0, 1e-6

    def rhs(t, y):
        x, xd, xa = y[:4], y[4:8], y[8:12]
        W = y[12:].reshape(4, 9, 16)        # (channel, state part, control)
        ud = nominal_pendulum_control(t, xd)
        fstar = dp.vector_field(xd, ud)
        f0 = dp.vector_field(x, [0.0, 0.0])
        H = fstar - K * (xa - xd) - (x - xa) - f0
        # channels 1, 2 see (x1, x2); channels 3, 4 see (x3, x4)
        phi_a = np.outer(trig(x[0]), trig(x[1])).ravel()
        phi_b = np.outer(trig(x[2]), trig(x[3])).ravel()
        folded = np.concatenate([phi_a @ W[:2], phi_b @ W[2:]])  # (4, 16)
        V, d = fixed_point(Ginv, G, H, lambda V: folded @ sines(V),
                           np.concatenate([ud, [0.0, 0.0]]))
        dx = dp.vector_field(x, V[:2]) + dp.disturbance(x)
        dxa = f0 + G @ V + d + (x - xa)
        e = x - xa
        phi_x = np.array([phi_a, phi_a, phi_b, phi_b])
        dW = gamma * e[:, None, None] * phi_x[:, :, None] \
            * sines(V)[None, None, :] - gamma * sigma * W
        return np.concatenate([dx, fstar, dxa, dW.ravel()])

    y0 = np.zeros(12 + 576)
    t, ys = rk4(rhs, y0, tfinal)
    return t, ys[:, :4].T, ys[:, 4:8].T, ys[:, 8:12].T, ys[:, 12:].T
