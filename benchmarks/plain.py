"""The plain numpy script: the paper's two loops as a competent engineer
writes them in numpy, the speed yardstick of ``run.py``.

Fixed-step RK4 (dt = 0.01); at each right-hand side ``G`` and its inverse
once (``np.linalg.inv``), the basis ``Phi(X, V)`` built as Kronecker
products of the small factor vectors (the state factors once per
right-hand side, the control factors at each iteration), the network outputs
``dhat_i = W_i . Phi_i`` by ``np.einsum``, the fixed-point iteration
``V <- G^-1 (H - dhat(V))`` (eq. 84) to the library's tolerance, and the
sigma-modified weight update (eq. 44).

It exists because the other two yardsticks bracket it: ``baseline.py`` is
deliberately naive (the whole basis rebuilt and a linear solve at every
iteration) and ``careful.py`` is hand-specialised to each example (weights
folded at the state, outer products).  This one is the lean middle, what a
library has to beat to be worth using.  It solves the same equations with
the same integrator and tolerance, so its trajectories agree with theirs.
Products of factors are ``np.outer(a, b).ravel()``, which is
``np.kron(a, b)`` of 1-D vectors: since numpy 1.25 ``np.kron`` costs tens
of microseconds even on vectors of a few entries, and a script written with
it would flatter every ratio against it.
"""

import numpy as np

from baseline import nominal_pendulum_control, rk4, trig
from careful import fixed_point
from neuroadapt_ctrl.systems import double_pendulum as dp
from neuroadapt_ctrl.systems import van_der_pol as vdp


def kron(a, b):
    """``np.kron`` of two 1-D vectors, or of each row of a 2-D `a` with
    `b` (rows stacked), without np.kron's cost."""
    if a.ndim == 1:
        return np.outer(a, b).ravel()
    return (a[:, :, None] * b[None, None, :]).reshape(a.shape[0], -1)


def sine(z):
    return np.array([1.0, np.sin(z)])


def van_der_pol(tfinal=vdp.TFINAL, X0=vdp.X0):
    """The Van der Pol loop: returns (t, x, xd, xa, W) histories."""
    ex = vdp.paper_example()
    gain = ex.loop.nominal_controller.lqr_gain
    C = vdp.SLACK
    K = 1.0
    gamma, sigma = 10.0, 1e-6

    def rhs(t, y):
        x, xd, xa, W = y[:2], y[2:4], y[4:6], y[6:].reshape(2, 27)
        ud = -gain @ xd
        fstar = vdp.vector_field(xd, ud)
        f0 = vdp.vector_field(x, [0.0])
        g0 = np.array([[0.0], [1 + x[0] ** 2 + x[1] ** 2]])
        G = np.hstack([g0, C])
        Ginv = np.linalg.inv(G)
        H = fstar - K * (xa - xd) - (x - xa) - f0
        phi_x = kron(trig(x[0]), trig(x[1]))

        def basis(V):
            return kron(phi_x, trig(V[1]))

        V, d = fixed_point(Ginv, G, H,
                           lambda V: np.einsum('ij,j->i', W, basis(V)),
                           np.array([ud[0], 0.0]))
        e = x - xa
        dx = vdp.vector_field(x, V[:1]) + vdp.disturbance(x)
        dxa = f0 + G @ V + d + e
        dW = gamma * np.einsum('i,j->ij', e, basis(V)) - gamma * sigma * W
        return np.concatenate([dx, fstar, dxa, dW.ravel()])

    y0 = np.concatenate([X0, X0, X0, np.zeros(54)])
    t, ys = rk4(rhs, y0, tfinal)
    return t, ys[:, :2].T, ys[:, 2:4].T, ys[:, 4:6].T, ys[:, 6:].T


def double_pendulum(tfinal=dp.TFINAL):
    """The pendulum loop: returns (t, x, xd, xa, W) histories."""
    K = 5.0
    gamma, sigma = 20.0, 1e-6

    def rhs(t, y):
        x, xd, xa, W = y[:4], y[4:8], y[8:12], y[12:].reshape(4, 144)
        ud = nominal_pendulum_control(t, xd)
        fstar = dp.vector_field(xd, ud)
        f0 = dp.vector_field(x, [0.0, 0.0])
        G = np.hstack([dp.G0, dp.SLACK])
        Ginv = np.linalg.inv(G)
        H = fstar - K * (xa - xd) - (x - xa) - f0
        # channels 1, 2 see (x1, x2); channels 3, 4 see (x3, x4)
        phi_a = kron(trig(x[0]), trig(x[1]))
        phi_b = kron(trig(x[2]), trig(x[3]))
        phi_x = np.array([phi_a, phi_a, phi_b, phi_b])     # (4, 9)

        def basis(V):
            # row i is kron(phi_x[i], phi_v): one product for all four channels
            phi_v = kron(kron(sine(V[0]), sine(V[1])),
                         kron(sine(V[2]), sine(V[3])))
            return kron(phi_x, phi_v)                   # (4, 144)

        V, d = fixed_point(Ginv, G, H,
                           lambda V: np.einsum('ij,ij->i', W, basis(V)),
                           np.concatenate([ud, [0.0, 0.0]]))
        e = x - xa
        dx = dp.vector_field(x, V[:2]) + dp.disturbance(x)
        dxa = f0 + G @ V + d + e
        dW = gamma * e[:, None] * basis(V) - gamma * sigma * W
        return np.concatenate([dx, fstar, dxa, dW.ravel()])

    y0 = np.zeros(12 + 576)
    t, ys = rk4(rhs, y0, tfinal)
    return t, ys[:, :4].T, ys[:, 4:8].T, ys[:, 8:12].T, ys[:, 12:].T
