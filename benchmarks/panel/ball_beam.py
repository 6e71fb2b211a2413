"""Ball and beam, Hauser, Sastry and Kokotovic (1992).

Source: J. Hauser, S. Sastry and P. Kokotovic, "Nonlinear control via
approximate input-output linearization: the ball and beam example", IEEE
Trans. Automatic Control 37(3), 392-398, 1992, eqs. (2)-(4):

    x1' = x2
    x2' = B (x1 x4^2 - G sin x3)
    x3' = x4
    x4' = u

with B = M / (Jb / R^2 + M) = 0.7143 (a solid ball, 5/7) and
G = 9.81 m/s^2.  x1 = r the ball's position on the beam (m), x3 = theta
the beam angle (rad); u (rad/s^2) is the beam's angular acceleration, the
input after the paper's own change of input from the torque tau,
tau = 2 M r r' theta' + M G r cos(theta) + (M r^2 + J + Jb) u (the paper
gives no M, J, Jb, R values, only B and G: this is its published model).

Operating point: the ball at rest at r = 0, beam level, u = 0.  Set-points:
r = 0, then 0.2 m from t = 10 s.  Every (r, 0, 0, 0) is an equilibrium
with u = 0.

Mismatch: the plant's ball is a thin hollow shell (Jb = 2/3 M R^2,
B = 3/5 = 0.6) where the model assumes a solid one (B = 5/7 = 0.7143).

Nominal controller: LQR on the linearisation at the origin, Bryson weights
(0.05 m, 0.2 m/s, 0.1 rad, 0.5 rad/s; 2 rad/s^2).  Integral action on r.
"""

import math

import numpy as np

from . import (PanelCase, make_pair, lqr_tracking,
               integral_lqr, held, hold_windows)

NOMINAL = dict(B=0.7143, G=9.81)
PLANT = dict(NOMINAL, B=0.6)


def ball_beam(t, x, u, p):
    B, G = p[0], p[1]
    return np.array([x[1], B * (x[0] * x[3] * x[3] - G * math.sin(x[2])),
                     x[3], u[0]])


def case():
    model, plant = make_pair(ball_beam, 4, 1, NOMINAL, PLANT)
    x1, u1 = np.zeros(4), np.zeros(1)
    x2, u2 = np.array([0.2, 0, 0, 0.0]), np.zeros(1)
    Q = np.diag([1 / 0.05 ** 2, 1 / 0.2 ** 2, 1 / 0.1 ** 2, 1 / 0.5 ** 2])
    R = np.diag([1 / 2.0 ** 2])
    ctrl, K = lqr_tracking(model, x1, u1, Q, R)
    C = np.array([[1.0, 0, 0, 0]])
    closed, ictrl, _ = integral_lqr(model, plant, x1, u1, C, Q, R,
                                    Qi=np.diag([1 / 0.05 ** 2]))
    timepts = np.linspace(0, 30, 3001)
    segments = [(0.0, x1, u1), (10.0, x2, u2)]
    return PanelCase(
        name='ball_beam', plant=plant, nominal_model=model,
        nominal_controller=ctrl, x0=np.array([0.1, 0, 0, 0.0]),
        timepts=timepts, U=held(timepts, segments), integral_lqr=closed,
        integral_controller=ictrl, integral_C=C, step=0.01,
        holds=hold_windows(timepts, segments),
        notes='HSK 1992; hollow ball B = 0.6 vs 0.7143')
