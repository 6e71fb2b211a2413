"""Magnetic levitation: a steel ball under an electromagnet, current input.

Source: H. K. Khalil, *Nonlinear Systems*, 3rd ed., Prentice Hall, 2002,
Exercise 1.18 (the magnetic suspension system) with the numerical values
of its later exercises (12.x, 14.x): m = 0.1 kg, k = 0.001 N/m/s,
g = 9.81 m/s^2, a = 0.05 m, L0 = 0.01 H (L1 = 0.02 H and R = 1 ohm belong
to the coil's electrical dynamics, not modelled here: the current is the
input, as with a current-driven amplifier).

    m y'' = -k y' + m g + F(y, i),   F(y, i) = -L0 a i^2 / (2 (a + y)^2)

y (m) is the ball's distance below the magnet (y >= 0), i (A) the coil
current.  State x = [y, y'] (m, m/s), input u = [i] (A).

Operating point: y = 0.05 m, which needs i = 6.264 A on the nominal model.
Set-points: 0.05 m, then 0.06 m from t = 5 s.

Mismatch: the plant's ball is 20 % heavier (m = 0.12 kg), so at the same
current it sags: the nominal controller alone leaves a position offset.

Nominal controller: LQR about the operating point on the nominal model's
linearisation, Bryson weights (1 cm, 0.1 m/s, 1 A):
``ct.create_statefbk_iosystem(nominal_model, K)``.  Integral action on y.
"""


import numpy as np

from . import (PanelCase, make_pair, equilibrium, lqr_tracking,
               integral_lqr, held, hold_windows)

NOMINAL = dict(m=0.1, k=0.001, g=9.81, a=0.05, L0=0.01)
PLANT = dict(NOMINAL, m=0.12)


def maglev(t, x, u, p):
    m, k, g, a, L0 = p[0], p[1], p[2], p[3], p[4]
    y, v, i = x[0], x[1], u[0]
    force = -L0 * a * i * i / (2.0 * (a + y) * (a + y))
    return np.array([v, (-k * v + m * g + force) / m])


def case():
    model, plant = make_pair(maglev, 2, 1, NOMINAL, PLANT)
    x1, u1 = equilibrium(model, {0: 0.05}, [0.05, 0.0], [6.0])
    x2, u2 = equilibrium(model, {0: 0.06}, [0.06, 0.0], [6.0])
    Q = np.diag([1 / 0.01 ** 2, 1 / 0.1 ** 2])
    R = np.diag([1 / 1.0 ** 2])
    ctrl, K = lqr_tracking(model, x1, u1, Q, R)
    C = np.array([[1.0, 0.0]])
    closed, ictrl, _ = integral_lqr(model, plant, x1, u1, C, Q, R,
                                    Qi=np.diag([1 / 0.01 ** 2]))
    timepts = np.linspace(0, 15, 1501)
    segments = [(0.0, x1, u1), (5.0, x2, u2)]
    return PanelCase(
        name='maglev', plant=plant, nominal_model=model,
        nominal_controller=ctrl, x0=np.array([0.055, 0.0]),
        timepts=timepts, U=held(timepts, segments), integral_lqr=closed,
        integral_controller=ictrl, integral_C=C, step=0.001,
        holds=hold_windows(timepts, segments),
        notes='Khalil Ex. 1.18; +20 % ball mass')
