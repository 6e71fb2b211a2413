"""A chemostat with substrate-inhibition (Haldane) kinetics.

Source: B. W. Bequette, *Process Dynamics: Modeling, Analysis and
Simulation*, Prentice Hall, 1998, and *Process Control: Modeling, Design
and Simulation*, Prentice Hall, 2003 (the bioreactor example, Module 9 /
Example 2.7):

    x1' = (mu - D) x1                   biomass (g/L)
    x2' = D (x2f - x2) - mu x1 / Y      substrate (g/L)
    mu  = mu_max x2 / (km + x2 + k1 x2^2)

mu_max = 0.53 1/h, km = 0.12 g/L, k1 = 0.4545 L/g, Y = 0.4, x2f = 4.0 g/L;
at D = 0.3 1/h the stable steady state is (1.5302, 0.1746) g/L.  Input
u = D (1/h), time in h.

Operating point: that steady state, D = 0.3 1/h.  Set-points: it, then the
model's steady state on the same (stable) branch at biomass 1.45 g/L from
t = 20 h.

Mismatch: the plant's organism grows 10 % slower (mu_max = 0.477 1/h).

Output: the biomass (Bequette's controlled variable), so it must follow;
the substrate serves it.

Nominal controller: LQR about the operating point on the nominal model's
linearisation, Bryson weights (0.1 g/L, 0.1 g/L; 0.05 1/h).  Integral
action on the biomass.
"""

import numpy as np

from . import (PanelCase, make_pair, equilibrium, lqr_tracking,
               integral_lqr, held, hold_windows)

NOMINAL = dict(mu_max=0.53, km=0.12, k1=0.4545, Y=0.4, x2f=4.0)
PLANT = dict(NOMINAL, mu_max=0.9 * 0.53)


def bioreactor(t, x, u, p):
    mu_max, km, k1, Y, x2f = p[0], p[1], p[2], p[3], p[4]
    mu = mu_max * x[1] / (km + x[1] + k1 * x[1] * x[1])
    D = u[0]
    return np.array([(mu - D) * x[0], D * (x2f - x[1]) - mu * x[0] / Y])


def case():
    model, plant = make_pair(bioreactor, 2, 1, NOMINAL, PLANT)
    x1, u1 = equilibrium(model, {0: 1.5302}, [1.5302, 0.1746], [0.3])
    x2, u2 = equilibrium(model, {0: 1.45}, [1.45, 0.37], [0.28])
    Q = np.diag([1 / 0.1 ** 2, 1 / 0.1 ** 2])
    R = np.diag([1 / 0.05 ** 2])
    ctrl, K = lqr_tracking(model, x1, u1, Q, R)
    C = np.array([[1.0, 0.0]])
    closed, ictrl, _ = integral_lqr(model, plant, x1, u1, C, Q, R,
                                    Qi=np.diag([1 / 0.1 ** 2]))
    timepts = np.linspace(0, 60, 1201)
    segments = [(0.0, x1, u1), (20.0, x2, u2)]
    return PanelCase(
        name='bioreactor', plant=plant, nominal_model=model,
        nominal_controller=ctrl, x0=np.array([1.4, 0.3]),
        timepts=timepts, U=held(timepts, segments), follow=[0],
        integral_lqr=closed, integral_controller=ictrl, integral_C=C,
        step=0.01,
        holds=hold_windows(timepts, segments),
        notes='Bequette bioreactor; mu_max -10 %')
