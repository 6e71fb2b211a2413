"""A second yardstick: the paper's two loops written with care in numpy.

The same work as ``baseline.py`` and ``plain.py`` (fixed-step RK4,
dt = 0.01, the fixed-point solve of ``G V + dhat(V) = H`` by
``V <- G^-1 (H - dhat(V))`` from ``V = [U_d, 0]`` at every stage, to
``TOL`` relative to ``max(1, |H|_inf)``, the sigma-modified weight law),
hand-specialised to each example the way ``../shared/design.md`` says a
fast loop is written: the state factors of the basis once per right-hand
side, the weights folded at the state (``Phi_x^T M_i``) with one product,
so each iteration costs only the control factors; outer products, never
``np.kron``.  It is what a generic library has to compete with.

What makes it fast: a numpy call costs about a microsecond here whatever
the size, so numpy is used only where an array pays for it, and the
scalars are Python floats and ``math`` (``np.sin`` on a scalar is ~5x
``math.sin``):

* the models, the nominal controller, ``H``, the residual and the solve
  are float expressions; ``G`` is triangular up to a row permutation in
  both examples, so ``G^-1 (H - d)`` is a back substitution of a few flops
  instead of ``np.linalg.inv`` of a 2 x 2 (Van der Pol, every right-hand
  side) and 4 x 4 products;
* an iteration makes no numpy call on Van der Pol (the folded weights are
  2 x 3: six flops) and one product on the pendulum (the folded 4 x 16
  weights times the 16 control factors, built from four sines as floats
  into a buffer);
* the weight law is one broadcast product and one subtraction, written
  into the stage's buffer; RK4 sums its stages in buffers allocated once.

None of ``np.hstack``, ``np.concatenate``, ``np.outer`` or ``np.linalg``
runs per right-hand side.  The operations are the other
scripts', in their order, so the trajectories agree with theirs (and the
library's) to rounding; the benchmark checks that.
"""

import math

import numpy as np

from baseline import MAXITER, TOL
from neuroadapt_ctrl.systems import double_pendulum as dp
from neuroadapt_ctrl.systems import van_der_pol as vdp


def fixed_point(Ginv, G, H, dhat, V0):
    """Solve ``G V + dhat(V) = H`` with arrays (``plain.py`` uses it)."""
    V = V0
    scale = TOL * max(1.0, np.abs(H).max())
    for _ in range(MAXITER + 1):
        d = dhat(V)
        if np.abs(G @ V + d - H).max() <= scale:
            return V, d
        V = Ginv @ (H - d)
    raise RuntimeError("fixed point did not converge")


def rk4(rhs, y0, tfinal, dt=0.01):
    """``baseline.rk4`` with ``rhs(t, y, out)`` writing into its stage's
    buffer: the same sums in the same order, no array allocated per step."""
    steps = int(round(tfinal / dt))
    ys = np.empty((steps + 1, y0.size))
    ys[0] = y0
    k1, k2, k3, k4, stage, acc = np.empty((6, y0.size))
    half, sixth = dt / 2, dt / 6
    for k in range(steps):
        t, y = k * dt, ys[k]
        rhs(t, y, k1)
        np.multiply(k1, half, out=stage)
        stage += y                              # y + dt/2 k1
        rhs(t + half, stage, k2)
        np.multiply(k2, half, out=stage)
        stage += y
        rhs(t + half, stage, k3)
        np.multiply(k3, dt, out=stage)
        stage += y
        rhs(t + dt, stage, k4)
        # y + dt/6 (k1 + 2 k2 + 2 k3 + k4), summed left to right
        np.multiply(k2, 2, out=acc)
        acc += k1
        np.multiply(k3, 2, out=stage)
        acc += stage
        acc += k4
        acc *= sixth
        np.add(y, acc, out=ys[k + 1])
    return np.arange(steps + 1) * dt, ys


def van_der_pol(tfinal=vdp.TFINAL, X0=vdp.X0):
    """The Van der Pol loop: returns (t, x, xd, xa, W) histories."""
    ex = vdp.paper_example()
    k1, k2 = (-ex.loop.nominal_controller.lqr_gain[0]).tolist()
    a = float(vdp.A)
    # G = [g0 C] = [[0, c1], [g, c2]]: us from the first row, then u
    (c1,), (c2,) = vdp.SLACK.tolist()
    gamma, sigma = 10.0, 1e-6
    gs = gamma * sigma

    def rhs(t, y, out):
        x1, x2, xd1, xd2, xa1, xa2 = y[:6].tolist()
        W = y[6:].reshape(2, 9, 3)          # (channel, state part, control)
        ud = k1 * xd1 + k2 * xd2            # -gain @ xd
        fstar2 = a * (1 - xd1 ** 2) * xd2 - xd1 \
            + (1 + xd1 ** 2 + xd2 ** 2) * ud
        f02 = a * (1 - x1 ** 2) * x2 - x1   # vector_field(x, 0)
        g = 1 + x1 ** 2 + x2 ** 2           # g0 = [0, g]
        e1, e2 = x1 - xa1, x2 - xa2
        H1 = xd2 - (xa1 - xd1) - e1 - x2
        H2 = fstar2 - (xa2 - xd2) - e2 - f02
        sin1, cos1 = math.sin(x1), math.cos(x1)
        sin2, cos2 = math.sin(x2), math.cos(x2)
        # outer(trig(x1), trig(x2)), trig(z) = [1, sin z, cos z]
        phi_x = np.array((1.0, sin2, cos2, sin1, sin1 * sin2, sin1 * cos2,
                          cos1, cos1 * sin2, cos1 * cos2))
        # the weights folded at the state: dhat_i = f_i . [1, sin us, cos us]
        (f10, f11, f12), (f20, f21, f22) = phi_x.dot(W).tolist()

        # the fixed point in floats: two unknowns, three control factors
        u, us = ud, 0.0
        scale = TOL * max(1.0, abs(H1), abs(H2))
        for _ in range(MAXITER + 1):
            s, c = math.sin(us), math.cos(us)
            d1 = f10 + f11 * s + f12 * c
            d2 = f20 + f21 * s + f22 * c
            # |G V + d - H|_inf <= scale, entry by entry: a NaN fails it,
            # as it fails np.max (Python's max could skip it)
            if (abs(c1 * us + d1 - H1) <= scale
                    and abs(g * u + c2 * us + d2 - H2) <= scale):
                break
            us = (H1 - d1) / c1
            u = (H2 - d2 - c2 * us) / g
        else:
            raise RuntimeError("fixed point did not converge")

        out[:6] = (x2, f02 + g * u - math.cos(x2),       # plant, d = -cos x2
                   xd2, fstar2,                          # nominal model
                   x2 + c1 * us + d1 + e1,               # xa
                   f02 + g * u + c2 * us + d2 + e2)
        # dW = gamma e phi(x, us)^T - gamma sigma W, one broadcast
        dW = out[6:].reshape(2, 9, 3)
        np.multiply(np.array((gamma * e1, gamma * e2))[:, None, None],
                    phi_x[:, None] * np.array((1.0, s, c)), out=dW)
        dW -= gs * W

    y0 = np.concatenate([X0, X0, X0, np.zeros(54)])
    t, ys = rk4(rhs, y0, tfinal)
    return t, ys[:, :2].T, ys[:, 2:4].T, ys[:, 4:6].T, ys[:, 6:].T


def double_pendulum(tfinal=dp.TFINAL):
    """The pendulum loop: returns (t, x, xd, xa, W) histories."""
    a1, a2, b1, b2, xi1, xi2, s1, s2 = (dp.COEFFICIENTS[key] for key in
                                        dp.COEFFICIENT_NAMES)
    G0, C = dp.G0, dp.SLACK
    # G = [G0 C] is triangular up to a row permutation: rows 3 and 1 give
    # us2 and us1, then rows 2 and 4 give u1 and u2 (back substitution)
    assert not G0[[0, 2]].any() and G0[1, 1] == G0[3, 0] == 0
    assert C[2, 0] == C[3, 0] == 0
    (c11, c12), (c21, c22), (_, c32), (_, c42) = C.tolist()
    K = 5.0
    gamma, sigma = 20.0, 1e-6
    gs = gamma * sigma
    delta, Km, alpha = 0.2, 0.1, 0.01       # dp.disturbance's defaults
    da1, da2 = delta * a1, delta * a2
    # the nominal controller, baseline.nominal_pendulum_control
    omega = 2 * np.pi / dp.PERIOD
    omega2 = omega ** 2
    limit = 1 - 1e-3
    phi_v = np.empty(16)                    # the control factors, refilled

    def rhs(t, y, out):
        x1, x2, x3, x4, xd1, xd2, xd3, xd4, xa1, xa2, xa3, xa4 = \
            y[:12].tolist()
        W = y[12:].reshape(4, 9, 16)        # (channel, state part, control)
        sxd1, sxd2 = math.sin(xd1), math.sin(xd2)
        sxd3, sxd4 = math.sin(xd3), math.sin(xd4)
        R = math.sin(omega * t)
        Rd = omega * math.cos(omega * t)
        Rdd = -omega2 * R
        w1 = (Rdd - (xd2 - Rd) - (xd1 - R) - a1 * sxd1 - b1
              - s1 * sxd4) / xi1
        w2 = (Rdd - (xd4 - Rd) - (xd3 - R) - a2 * sxd3 - b2
              - s2 * sxd2) / xi2
        ud1 = math.atanh(min(max(w1, -limit), limit))
        ud2 = math.atanh(min(max(w2, -limit), limit))
        fstar2 = a1 * sxd1 + b1 + xi1 * math.tanh(ud1) + s1 * sxd4
        fstar4 = a2 * sxd3 + b2 + xi2 * math.tanh(ud2) + s2 * sxd2
        sin1, cos1 = math.sin(x1), math.cos(x1)
        sin2, cos2 = math.sin(x2), math.cos(x2)
        sin3, cos3 = math.sin(x3), math.cos(x3)
        sin4, cos4 = math.sin(x4), math.cos(x4)
        f02 = a1 * sin1 + b1 + s1 * sin4    # vector_field(x, 0)
        f04 = a2 * sin3 + b2 + s2 * sin2
        e1, e2, e3, e4 = x1 - xa1, x2 - xa2, x3 - xa3, x4 - xa4
        H1 = xd2 - K * (xa1 - xd1) - e1 - x2
        H2 = fstar2 - K * (xa2 - xd2) - e2 - f02
        H3 = xd4 - K * (xa3 - xd3) - e3 - x4
        H4 = fstar4 - K * (xa4 - xd4) - e4 - f04
        # channels 1, 2 see outer(trig(x1), trig(x2)); 3, 4 (x3, x4)
        phi_a = (1.0, sin2, cos2, sin1, sin1 * sin2, sin1 * cos2,
                 cos1, cos1 * sin2, cos1 * cos2)
        phi_b = (1.0, sin4, cos4, sin3, sin3 * sin4, sin3 * cos4,
                 cos3, cos3 * sin4, cos3 * cos4)
        phi_x = np.array([phi_a, phi_a, phi_b, phi_b])        # (4, 9)
        # the weights folded at the state, one batched product: (4, 16)
        folded = (phi_x[:, None, :] @ W).reshape(4, 16)

        # the fixed point in floats but for one (4, 16) x 16 product
        u1, u2, us1, us2 = ud1, ud2, 0.0, 0.0
        scale = TOL * max(1.0, abs(H1), abs(H2), abs(H3), abs(H4))
        for _ in range(MAXITER + 1):
            v1, v2 = math.sin(u1), math.sin(u2)
            v3, v4 = math.sin(us1), math.sin(us2)
            # kron of [1, sin v] over V, products left to right
            p12, p13, p23 = v1 * v2, v1 * v3, v2 * v3
            p123 = p12 * v3
            phi_v[:] = (1.0, v4, v3, v3 * v4, v2, v2 * v4, p23, p23 * v4,
                        v1, v1 * v4, p13, p13 * v4, p12, p12 * v4, p123,
                        p123 * v4)
            d1, d2, d3, d4 = folded.dot(phi_v).tolist()
            GV1 = c11 * us1 + c12 * us2
            GV2 = xi1 * u1 + c21 * us1 + c22 * us2
            GV3 = c32 * us2
            GV4 = xi2 * u2 + c42 * us2
            if (abs(GV1 + d1 - H1) <= scale and abs(GV2 + d2 - H2) <= scale
                    and abs(GV3 + d3 - H3) <= scale
                    and abs(GV4 + d4 - H4) <= scale):
                break
            us2 = (H3 - d3) / c32
            us1 = (H1 - d1 - c12 * us2) / c11
            u1 = (H2 - d2 - c21 * us1 - c22 * us2) / xi1
            u2 = (H4 - d4 - c42 * us2) / xi2
        else:
            raise RuntimeError("fixed point did not converge")

        out[:12] = (
            # the plant, vector_field(x, u) + disturbance(x)
            x2, a1 * sin1 + b1 + xi1 * math.tanh(u1) + s1 * sin4
            + (da1 * sin1 + Km * math.exp(alpha * x1)),
            x4, a2 * sin3 + b2 + xi2 * math.tanh(u2) + s2 * sin2
            + (da2 * sin3 + Km * math.exp(alpha * x3)),
            # the nominal model, vector_field(xd, ud)
            xd2, fstar2, xd4, fstar4,
            # xa: f0 + G V + d + (x - xa)
            x2 + GV1 + d1 + e1, f02 + GV2 + d2 + e2,
            x4 + GV3 + d3 + e3, f04 + GV4 + d4 + e4)
        # dW = gamma e_i phi_i(x) phi(V)^T - gamma sigma W, one broadcast
        ge = np.array((gamma * e1, gamma * e2, gamma * e3, gamma * e4))
        dW = out[12:].reshape(4, 9, 16)
        np.multiply((ge[:, None] * phi_x)[:, :, None], phi_v, out=dW)
        dW -= gs * W

    y0 = np.zeros(12 + 576)
    t, ys = rk4(rhs, y0, tfinal)
    return t, ys[:, :4].T, ys[:, 4:8].T, ys[:, 8:12].T, ys[:, 12:].T
