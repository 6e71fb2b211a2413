"""The yardstick: the paper's two loops written the plain numpy way.

Fixed-step RK4 (dt = 0.01), the basis built with repeated ``np.kron`` on the
small factor vectors, the fixed-point solve at every stage: what a
straightforward script of the method looks like.  The benchmark checks that
it gives the same trajectories as the library.
"""

import numpy as np

from neuroadapt_ctrl.systems import double_pendulum as dp
from neuroadapt_ctrl.systems import van_der_pol as vdp

TOL, MAXITER = 1e-10, 100


def trig(z):
    return np.array([1.0, np.sin(z), np.cos(z)])


def sine(z):
    return np.array([1.0, np.sin(z)])


def kron_all(vectors):
    out = vectors[0]
    for vec in vectors[1:]:
        out = np.kron(out, vec)
    return out


def fixed_point(G, H, dhat, V0):
    """Solve G V + dhat(V) = H as the paper does (eq. 84)."""
    V = V0
    scale = TOL * max(1.0, np.max(np.abs(H)))
    for _ in range(MAXITER + 1):
        d = dhat(V)
        if np.max(np.abs(G @ V + d - H)) <= scale:
            return V, d
        V = np.linalg.solve(G, H - d)
    raise RuntimeError("fixed point did not converge")


def rk4(rhs, y0, tfinal, dt=0.01):
    steps = int(round(tfinal / dt))
    ys = np.empty((steps + 1, y0.size))
    ys[0] = y = y0
    for k in range(steps):
        t = k * dt
        k1 = rhs(t, y)
        k2 = rhs(t + dt / 2, y + dt / 2 * k1)
        k3 = rhs(t + dt / 2, y + dt / 2 * k2)
        k4 = rhs(t + dt, y + dt * k3)
        ys[k + 1] = y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return np.arange(steps + 1) * dt, ys


def van_der_pol(tfinal=vdp.TFINAL, X0=vdp.X0):
    """The Van der Pol loop: returns (t, x, xd, xa, W) histories."""
    ex = vdp.paper_example()
    gain = ex.loop.nominal_controller.lqr_gain
    C = vdp.SLACK
    K = np.eye(2)
    gamma, sigma = 10.0, 1e-6

    def rhs(t, y):
        x, xd, xa, W = y[:2], y[2:4], y[4:6], y[6:].reshape(2, 27)
        ud = -gain @ xd
        fstar = vdp.vector_field(xd, ud)
        f0 = vdp.vector_field(x, [0.0])
        g0 = np.array([[0.0], [1 + x[0] ** 2 + x[1] ** 2]])
        G = np.hstack([g0, C])
        H = fstar - K @ (xa - xd) - (x - xa) - f0

        def dhat(V):
            phi = kron_all([trig(x[0]), trig(x[1]), trig(V[1])])
            return W @ phi

        V, d = fixed_point(G, H, dhat, np.array([ud[0], 0.0]))
        u, us = V[:1], V[1:]
        dx = vdp.vector_field(x, u) + vdp.disturbance(x)
        dxa = f0 + g0 @ u + C @ us + d + (x - xa)
        phi = kron_all([trig(x[0]), trig(x[1]), trig(us[0])])
        dW = gamma * np.outer(x - xa, phi) - gamma * sigma * W
        return np.concatenate([dx, fstar, dxa, dW.ravel()])

    y0 = np.concatenate([X0, X0, X0, np.zeros(54)])
    t, ys = rk4(rhs, y0, tfinal)
    return t, ys[:, :2].T, ys[:, 2:4].T, ys[:, 4:6].T, ys[:, 6:].T


def nominal_pendulum_control(t, xd, c=dp.COEFFICIENTS):
    """Dynamic inversion of the pendulum's nominal model, clipped tanh."""
    omega = 2 * np.pi / dp.PERIOD
    limit = 1 - 1e-3
    R = np.sin(omega * t)
    Rd = omega * np.cos(omega * t)
    Rdd = -omega ** 2 * R
    a1 = Rdd - (xd[1] - Rd) - (xd[0] - R)
    a2 = Rdd - (xd[3] - Rd) - (xd[2] - R)
    w1 = (a1 - c['a1'] * np.sin(xd[0]) - c['b1']
          - c['s1'] * np.sin(xd[3])) / c['xi1']
    w2 = (a2 - c['a2'] * np.sin(xd[2]) - c['b2']
          - c['s2'] * np.sin(xd[1])) / c['xi2']
    return np.arctanh(np.clip([w1, w2], -limit, limit))


def double_pendulum(tfinal=dp.TFINAL):
    """The pendulum loop: returns (t, x, xd, xa, W) histories."""
    C, G0 = dp.SLACK, dp.G0
    G = np.hstack([G0, C])
    K = 5.0 * np.eye(4)
    gamma, sigma = 20.0, 1e-6

    def basis(x, V, channel):
        xs = (x[0], x[1]) if channel < 2 else (x[2], x[3])
        return kron_all([trig(xs[0]), trig(xs[1]), sine(V[0]), sine(V[1]),
                         sine(V[2]), sine(V[3])])

    def rhs(t, y):
        x, xd, xa, W = y[:4], y[4:8], y[8:12], y[12:].reshape(4, 144)
        ud = nominal_pendulum_control(t, xd)
        fstar = dp.vector_field(xd, ud)
        f0 = dp.vector_field(x, [0.0, 0.0])
        H = fstar - K @ (xa - xd) - (x - xa) - f0

        def features(V):
            # channels 1, 2 share a basis, and so do 3, 4
            first, second = basis(x, V, 0), basis(x, V, 2)
            return np.array([first, first, second, second])

        def dhat(V):
            return np.sum(W * features(V), axis=1)

        V, d = fixed_point(G, H, dhat, np.concatenate([ud, [0.0, 0.0]]))
        dx = dp.vector_field(x, V[:2]) + dp.disturbance(x)
        dxa = f0 + G @ V + d + (x - xa)
        e = x - xa
        dW = gamma * e[:, None] * features(V) - gamma * sigma * W
        return np.concatenate([dx, fstar, dxa, dW.ravel()])

    y0 = np.zeros(12 + 576)
    t, ys = rk4(rhs, y0, tfinal)
    return t, ys[:, :4].T, ys[:, 4:8].T, ys[:, 8:12].T, ys[:, 12:].T
