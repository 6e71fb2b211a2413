"""Planar vertical take-off and landing aircraft (PVTOL), python-control's.

Source: python-control's examples/pvtol.py (R. M. Murray, 2022), the
vectored-thrust aircraft of K. J. Astrom and R. M. Murray, *Feedback
Systems*, 2nd ed., Princeton, 2021 (Example 3.12) and *Optimization-Based
Control*:

    m x''     = F1 cos(theta) - F2 sin(theta) - c x'
    m y''     = F1 sin(theta) + F2 cos(theta) - m g - c y'
    J theta'' = r F1

with its input constraints kept as they are: F2 clipped to [0, 1.5 m g],
then F1 to [-0.1 F2, 0.1 F2].  m = 4 kg, J = 0.0475 kg m^2, r = 0.25 m,
g = 9.8 m/s^2, c = 0.05 N s/m.  State x = [x, y, theta, x', y', theta']
(m, m, rad, m/s, m/s, rad/s), inputs u = [F1, F2] (N): the side and
main thrust components.  (np.clip is written as min/max, the same values,
so that numba compiles it.)

Operating point: hover at the origin, F = (0, m g) = (0, 39.2) N.
Set-points: hover at (0, 0), then at (1, 0.5) m from t = 5 s.

Mismatch: the plant is 10 % heavier (m = 4.4 kg, a payload); its clip
bounds move with its mass, as in the published model.

Nominal controller: LQR about hover on the nominal model's linearisation,
Bryson weights (0.3 m, 0.3 m, 0.3 rad, 1 m/s,
1 m/s, 1 rad/s; 2 N, 10 N).  Integral action on x, y.
"""

import math

import numpy as np

from . import (PanelCase, make_pair, lqr_tracking,
               integral_lqr, held, hold_windows)

NOMINAL = dict(m=4.0, J=0.0475, r=0.25, g=9.8, c=0.05)
PLANT = dict(NOMINAL, m=4.4)


def pvtol(t, x, u, p):
    m, J, r, g, c = p[0], p[1], p[2], p[3], p[4]
    theta, xdot, ydot, thetadot = x[2], x[3], x[4], x[5]
    F2 = min(max(u[1], 0.0), 1.5 * m * g)
    F1 = min(max(u[0], -0.1 * F2), 0.1 * F2)
    ct_, st = math.cos(theta), math.sin(theta)
    return np.array([xdot, ydot, thetadot,
                     (F1 * ct_ - F2 * st - c * xdot) / m,
                     (F1 * st + F2 * ct_ - m * g - c * ydot) / m,
                     r * F1 / J])


def case():
    model, plant = make_pair(pvtol, 6, 2, NOMINAL, PLANT)
    mg = NOMINAL['m'] * NOMINAL['g']
    x1, u1 = np.zeros(6), np.array([0.0, mg])
    x2, u2 = np.array([1.0, 0.5, 0, 0, 0, 0]), np.array([0.0, mg])
    Q = np.diag([1 / 0.3 ** 2, 1 / 0.3 ** 2, 1 / 0.3 ** 2, 1.0, 1.0, 1.0])
    R = np.diag([1 / 2.0 ** 2, 1 / 10.0 ** 2])
    ctrl, K = lqr_tracking(model, x1, u1, Q, R)
    C = np.array([[1.0, 0, 0, 0, 0, 0], [0, 1.0, 0, 0, 0, 0]])
    closed, ictrl, _ = integral_lqr(model, plant, x1, u1, C, Q, R,
                                    Qi=np.diag([1.0, 1.0]))
    timepts = np.linspace(0, 15, 1501)
    segments = [(0.0, x1, u1), (5.0, x2, u2)]
    return PanelCase(
        name='pvtol', plant=plant, nominal_model=model,
        nominal_controller=ctrl, x0=np.array([0.2, -0.2, 0, 0, 0, 0.0]),
        timepts=timepts, U=held(timepts, segments), integral_lqr=closed,
        integral_controller=ictrl, integral_C=C, step=0.01,
        holds=hold_windows(timepts, segments),
        notes='python-control pvtol.py; mass +10 %')
