"""A development panel of six plants from the literature (not shipped).

Each module of this package is one plant in its published units and
parameter values, with a parametric mismatch between the nominal model and
the plant, and a nominal controller designed with python-control on the
nominal model.  ``module.case()`` returns a `PanelCase`.  The panel is a
check of the library on plants it was not written around: run
``python benchmarks/panel.py`` from the repository root.

Conventions (the README's): the plant has states and outputs ``x[i]``,
inputs ``u[j]``; the nominal model ``xn[i]``, ``un[j]``; the nominal
controller is ``ct.create_statefbk_iosystem(nominal_model, K)`` (inputs
``xd[i]``, ``ud[j]``, ``xn[i]``; outputs ``un[j]``), so a desired state and
input, held piecewise constant, are the loop inputs ``U``.
"""

from dataclasses import dataclass, field
from typing import Optional

import numpy as np
import scipy.optimize
import control as ct
import neuroadapt_ctrl as nac

__all__ = ['PanelCase', 'make_pair', 'equilibrium', 'lqr_tracking',
           'integral_lqr', 'held', 'MODULES', 'cases']

MODULES = ['maglev', 'ball_beam', 'quadruple_tank', 'bioreactor',
           'flexible_joint', 'pvtol']


@dataclass
class PanelCase:
    """One plant of the panel.

    name : str
    plant, nominal_model : NonlinearIOSystem
        States/outputs ``x[i]``/``xn[i]``, inputs ``u[j]``/``un[j]``.
    nominal_controller : InputOutputSystem
        LQR about the operating point, built on the nominal model with
        ``ct.create_statefbk_iosystem``: inputs ``xd[i]``, ``ud[j]``,
        ``xn[i]``, outputs ``un[j]``.
    x0 : ndarray
        Initial plant (and nominal model) state.
    timepts : ndarray
    U : ndarray, shape (n + m, len(timepts))
        The loop inputs ``[xd; ud]``: held set-points (equilibria of the
        nominal model), stepped during the run.
    follow : list of int or None
        Indices of the states that must follow, where the published problem
        names its outputs; None leaves the choice to ``nac.augment``.
    integral_lqr : InputOutputSystem
        The same plant under an integral-action LQR designed on the
        nominal model's linearisation (`integral_lqr`), closed loop,
        inputs ``U``, outputs ``x[i]``, ``u[j]``.
    integral_controller : InputOutputSystem
        That integral-action controller built on the nominal model
        (inputs ``xd``, ``ud``, ``xn``; outputs ``un``), usable as the
        nominal controller of an adaptive loop.
    integral_C : ndarray
        The rows of the state that the integrators act on.
    step : float
        RK4 step (s, or the plant's time unit) for the runs.
    holds : list of (float, float)
        ``(t_start, t_end)`` of each held command, for the offset check.
    notes : str
    """

    name: str
    plant: ct.NonlinearIOSystem
    nominal_model: ct.NonlinearIOSystem
    nominal_controller: ct.InputOutputSystem
    x0: np.ndarray
    timepts: np.ndarray
    U: np.ndarray
    follow: list = None
    integral_lqr: Optional[ct.InputOutputSystem] = None
    integral_controller: Optional[ct.InputOutputSystem] = None
    integral_C: Optional[np.ndarray] = None
    step: float = 0.01
    holds: list = field(default_factory=list)
    notes: str = ''


def make_pair(fun, n, m, nominal, plant):
    """The nominal model and the plant from one vector field.

    ``fun(t, x, u, p)`` with ``p`` the parameter vector in the order of
    the dicts `nominal` and `plant` (same keys): the plant is the nominal
    model with the plant's parameter values, i.e. the nominal dynamics plus
    the parametric mismatch.  Made with `nac.compilable_system` so the
    loop can compile.
    """
    assert list(nominal) == list(plant)
    model = nac.compilable_system(
        fun, params=dict(nominal), states=[f'xn[{i}]' for i in range(n)],
        inputs=[f'un[{j}]' for j in range(m)],
        outputs=[f'xn[{i}]' for i in range(n)], name='nominal_model')
    real = nac.compilable_system(
        fun, params=dict(plant), states=[f'x[{i}]' for i in range(n)],
        inputs=[f'u[{j}]' for j in range(m)],
        outputs=[f'x[{i}]' for i in range(n)], name='plant')
    return model, real


def equilibrium(model, fixed, guess_x, guess_u):
    """An equilibrium ``(xe, ue)`` of `model` with ``xe[i] = fixed[i]``.

    Solves ``f(xe, ue) = 0`` for the free states and every input (as many
    unknowns as equations when ``len(fixed) == m``).
    """
    n = model.nstates
    free = [i for i in range(n) if i not in fixed]

    def pack(z):
        x = np.array(guess_x, dtype=float)
        for i, v in fixed.items():
            x[i] = v
        x[free] = z[:len(free)]
        return x, z[len(free):]

    def residual(z):
        x, u = pack(z)
        return np.asarray(model.dynamics(0.0, x, u), dtype=float)

    z0 = np.concatenate([np.asarray(guess_x, float)[free],
                         np.asarray(guess_u, float)])
    sol = scipy.optimize.least_squares(residual, z0, xtol=1e-14,
                                       ftol=1e-14, gtol=1e-14)
    x, u = pack(sol.x)
    assert np.abs(residual(sol.x)).max() < 1e-8, (x, u, residual(sol.x))
    return x, u


def lqr_tracking(model, xe, ue, Q, R):
    """LQR about ``(xe, ue)``, as python-control's tracking state feedback.

    ``u = ud - K (xn - xd)`` with ``K`` from ``ct.lqr`` on the model's
    linearisation; returns ``(controller, K)``.
    """
    lin = ct.linearize(model, xe, ue)
    K, _, _ = ct.lqr(lin, Q, R)
    ctrl, _ = _statefbk(model, K)
    return ctrl, K


def _statefbk(sys, K, **keywords):
    n, m = sys.nstates, sys.ninputs
    ctrl, clsys = ct.create_statefbk_iosystem(
        sys, K, xd_labels=[f'xd[{i}]' for i in range(n)],
        ud_labels=[f'ud[{j}]' for j in range(m)],
        name='nominal_controller' if sys.name == 'nominal_model'
        else 'controller', **keywords)
    return ctrl, clsys


def integral_lqr(model, plant, xe, ue, C, Q, R, Qi):
    """Integral-action LQR on the nominal model's linearisation.

    Augments the linearisation with ``z' = C (x - xd)`` and designs the
    gain ``[K, Ki]`` with ``ct.lqr`` on it (weights ``blkdiag(Q, Qi)``,
    ``R``).  Returns ``(closed loop on the plant, controller on the model,
    gain)``: both with ``ct.create_statefbk_iosystem(...,
    integral_action=C)``.
    """
    lin = ct.linearize(model, xe, ue)
    A, B = np.asarray(lin.A), np.asarray(lin.B)
    C = np.atleast_2d(np.asarray(C, float))
    n, m, ni = A.shape[0], B.shape[1], C.shape[0]
    Aa = np.block([[A, np.zeros((n, ni))], [C, np.zeros((ni, ni))]])
    Ba = np.vstack([B, np.zeros((ni, m))])
    Qa = np.block([[np.atleast_2d(Q), np.zeros((n, ni))],
                   [np.zeros((ni, n)), np.atleast_2d(Qi)]])
    K, _, _ = ct.lqr(Aa, Ba, Qa, R)
    ctrl_model, _ = _statefbk(model, K, integral_action=C)
    _, closed = _statefbk(plant, K, integral_action=C)
    return closed, ctrl_model, K


def held(timepts, segments):
    """``U`` for held set-points: ``segments`` is a list of ``(t_start,
    xd, ud)``, each held from ``t_start`` to the next one."""
    timepts = np.asarray(timepts, float)
    rows = len(segments[0][1]) + len(segments[0][2])
    U = np.zeros((rows, len(timepts)))
    for k, (t0, xd, ud) in enumerate(segments):
        mask = timepts >= t0
        U[:, mask] = np.concatenate([xd, ud])[:, None]
    return U


def hold_windows(timepts, segments):
    starts = [s[0] for s in segments] + [float(timepts[-1])]
    return [(starts[k], starts[k + 1]) for k in range(len(segments))]


def cases(names=None):
    """Every panel case (or those named), in `MODULES` order."""
    import importlib
    out = []
    for name in names or MODULES:
        out.append(importlib.import_module(f'{__name__}.{name}').case())
    return out
