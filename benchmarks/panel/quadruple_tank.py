"""The quadruple-tank process, Johansson (2000), minimum-phase setting.

Source: K. H. Johansson, "The quadruple-tank process: a multivariable
laboratory process with an adjustable zero", IEEE Trans. Control Systems
Technology 8(3), 456-465, 2000, eqs. (1) and Tables I-II:

    h1' = -a1/A1 sqrt(2 g h1) + a3/A1 sqrt(2 g h3) + g1 k1/A1 v1
    h2' = -a2/A2 sqrt(2 g h2) + a4/A2 sqrt(2 g h4) + g2 k2/A2 v2
    h3' = -a3/A3 sqrt(2 g h3) + (1 - g2) k2/A3 v2
    h4' = -a4/A4 sqrt(2 g h4) + (1 - g1) k1/A4 v1

A1 = A3 = 28 cm^2, A2 = A4 = 32 cm^2, a1 = a3 = 0.071 cm^2,
a2 = a4 = 0.057 cm^2, g = 981 cm/s^2; minimum-phase operating point P-:
(h1, h2, h3, h4) = (12.4, 12.7, 1.8, 1.4) cm, (v1, v2) = (3.00, 3.00) V,
(k1, k2) = (3.33, 3.35) cm^3/(V s), (gamma1, gamma2) = (0.70, 0.60).
Levels in cm, pump voltages in V, time in s.  (The square roots are of
max(h, 0): an empty tank does not drain.)

Operating point: P- on the nominal model (the published h's are rounded:
the equilibrium for h1 = 12.4, h2 = 12.7 is recomputed).  Set-points on the
lower tanks: P-'s, then h1 = 14, h2 = 14 cm from t = 300 s (h3, h4, v the
model's equilibrium there).

Mismatch: the plant's outlet holes are 10 % smaller (a_i = 0.9 a_i,
scale or deposits), so its tanks stand higher at the same voltages.

Outputs: the lower levels h1, h2 (Johansson's y = k_c (h1, h2)), so
those two must follow; the upper tanks serve them.

Nominal controller: LQR about P- on the nominal model's linearisation,
Q = I (1 cm), R = I (1 V).  Integral action on h1, h2 (the measured lower
tanks, as in Johansson's decentralised PI).
"""

import math

import numpy as np

from . import (PanelCase, make_pair, equilibrium, lqr_tracking,
               integral_lqr, held, hold_windows)

NOMINAL = dict(A1=28.0, A2=32.0, A3=28.0, A4=32.0, a1=0.071, a2=0.057,
               a3=0.071, a4=0.057, g=981.0, k1=3.33, k2=3.35, g1=0.70,
               g2=0.60)
PLANT = dict(NOMINAL, a1=0.9 * 0.071, a2=0.9 * 0.057, a3=0.9 * 0.071,
             a4=0.9 * 0.057)


def quadruple_tank(t, x, u, p):
    A1, A2, A3, A4 = p[0], p[1], p[2], p[3]
    a1, a2, a3, a4 = p[4], p[5], p[6], p[7]
    g, k1, k2, g1, g2 = p[8], p[9], p[10], p[11], p[12]
    q1 = a1 * math.sqrt(2.0 * g * max(x[0], 0.0))
    q2 = a2 * math.sqrt(2.0 * g * max(x[1], 0.0))
    q3 = a3 * math.sqrt(2.0 * g * max(x[2], 0.0))
    q4 = a4 * math.sqrt(2.0 * g * max(x[3], 0.0))
    v1, v2 = u[0], u[1]
    return np.array([(-q1 + q3 + g1 * k1 * v1) / A1,
                     (-q2 + q4 + g2 * k2 * v2) / A2,
                     (-q3 + (1.0 - g2) * k2 * v2) / A3,
                     (-q4 + (1.0 - g1) * k1 * v1) / A4])


def case():
    model, plant = make_pair(quadruple_tank, 4, 2, NOMINAL, PLANT)
    guess_x, guess_u = [12.4, 12.7, 1.8, 1.4], [3.0, 3.0]
    x1, u1 = equilibrium(model, {0: 12.4, 1: 12.7}, guess_x, guess_u)
    x2, u2 = equilibrium(model, {0: 14.0, 1: 14.0}, guess_x, guess_u)
    Q, R = np.eye(4), np.eye(2)
    ctrl, K = lqr_tracking(model, x1, u1, Q, R)
    C = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])
    closed, ictrl, _ = integral_lqr(model, plant, x1, u1, C, Q, R,
                                    Qi=0.01 * np.eye(2))
    timepts = np.linspace(0, 900, 1801)
    segments = [(0.0, x1, u1), (300.0, x2, u2)]
    return PanelCase(
        name='quadruple_tank', plant=plant, nominal_model=model,
        nominal_controller=ctrl, x0=np.array([11.0, 11.0, 1.5, 1.2]),
        timepts=timepts, U=held(timepts, segments), follow=[0, 1],
        integral_lqr=closed,
        integral_controller=ictrl, integral_C=C, step=0.1,
        holds=hold_windows(timepts, segments),
        notes='Johansson 2000 P-; outlet areas -10 %')
