"""A single-link robot with a flexible joint, Spong (1987).

Source of the model: M. W. Spong, "Modeling and control of elastic joint
robots", ASME J. Dynamic Systems, Measurement, and Control 109(4),
310-319, 1987 (the single-link example; also Spong, Hutchinson and
Vidyasagar, *Robot Modeling and Control*, Wiley, 2006, ch. on flexible
joints):

    I q1'' + M g L sin(q1) + k (q1 - q2) = 0     link
    J q2'' - k (q1 - q2) = u                     motor

State x = [q1, q1', q2, q2'] (rad, rad/s: link angle and rate, motor angle
and rate), input u the motor torque (N m).

Parameter values: I = 1 kg m^2, J = 1 kg m^2, MgL = 10 N m,
k = 100 N m/rad.  CAUTION: these are the round values used in many
single-link flexible-joint examples; they could NOT be checked against
Spong's paper from here (no access to the text), so treat them as
unverified, not as the paper's table.

Operating point: link and motor at rest at q1 = q2 = 0 (link hanging
down), u = 0.  Set-points: 0, then q1 = 0.5 rad from t = 5 s (q2 =
q1 + MgL sin(q1)/k, u = MgL sin(q1): the model's equilibrium).

Mismatch: the plant's joint is 30 % softer (k = 70 N m/rad).

Nominal controller: LQR at the origin, Bryson weights (0.05 rad,
0.5 rad/s, 0.05 rad, 0.5 rad/s; 10 N m).  Integral action on q1.
"""

import math

import numpy as np

from . import (PanelCase, make_pair, equilibrium, lqr_tracking,
               integral_lqr, held, hold_windows)

NOMINAL = dict(I=1.0, J=1.0, MgL=10.0, k=100.0)
PLANT = dict(NOMINAL, k=70.0)


def flexible_joint(t, x, u, p):
    I, J, MgL, k = p[0], p[1], p[2], p[3]   # noqa: E741 - Spong's names
    spring = k * (x[0] - x[2])
    return np.array([x[1], (-MgL * math.sin(x[0]) - spring) / I,
                     x[3], (spring + u[0]) / J])


def case():
    model, plant = make_pair(flexible_joint, 4, 1, NOMINAL, PLANT)
    x1, u1 = np.zeros(4), np.zeros(1)
    x2, u2 = equilibrium(model, {0: 0.5}, [0.5, 0, 0.5, 0], [5.0])
    Q = np.diag([1 / 0.05 ** 2, 1 / 0.5 ** 2, 1 / 0.05 ** 2, 1 / 0.5 ** 2])
    R = np.diag([1 / 10.0 ** 2])
    ctrl, K = lqr_tracking(model, x1, u1, Q, R)
    C = np.array([[1.0, 0, 0, 0]])
    closed, ictrl, _ = integral_lqr(model, plant, x1, u1, C, Q, R,
                                    Qi=np.diag([1 / 0.05 ** 2]))
    timepts = np.linspace(0, 15, 1501)
    segments = [(0.0, x1, u1), (5.0, x2, u2)]
    return PanelCase(
        name='flexible_joint', plant=plant, nominal_model=model,
        nominal_controller=ctrl, x0=np.array([0.2, 0, 0.2, 0.0]),
        timepts=timepts, U=held(timepts, segments), integral_lqr=closed,
        integral_controller=ictrl, integral_C=C, step=0.005,
        holds=hold_windows(timepts, segments),
        notes='Spong 1987 model (values unverified); k -30 %')
