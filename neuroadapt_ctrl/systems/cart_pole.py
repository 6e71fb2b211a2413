"""An underactuated example (not from the paper): the cart-pole.

A cart on a track pushed by a force ``u`` (N), a uniform pole hinged on it,
``n = 4``, ``m = 1``.  State ``X = [p, v, theta, omega]``: cart position
(m) and velocity (m/s), pole angle from upright (rad, positive when the
pole leans towards positive ``p``) and its rate (rad/s).  With the pole's
half-length ``l`` (pivot to centre of mass), its inertia about the pivot
``Jt = 4/3 mp l^2`` and ``Mt = mc + mp``, the equations of motion are::

    [Mt             mp l cos(theta)] [v'    ]   [u - bc v + mp l sin(theta) omega^2]
    [mp l cos(theta) Jt            ] [omega'] = [mp g l sin(theta) - bp omega      ]

solved in closed form by `vector_field` (``p' = v``, ``theta' = omega``).
These are the cart-pole equations of Barto, Sutton and Anderson (1983) as
written correctly by Florian (2007), with viscous friction at the pivot
(``bp omega``, as theirs) and viscous friction on the cart (``bc v``) in
place of their Coulomb term ``mu_c sgn(v)``, which is discontinuous.

Sizes (Barto et al.'s cart-pole): cart ``mc = 1 kg``, pole ``mp = 0.1 kg``,
``l = 0.5 m``, ``g = 9.81 m/s^2``.  The nominal model has no friction.
The actual plant (`PLANT`) has a 30 % heavier cart (a payload) and a 50 %
heavier pole, cart friction ``bc = 0.5 N s/m`` (a time constant
``mc / bc`` of 2.6 s) and pivot friction ``bp = 0.005 N m s``.

The nominal controller is LQR on the nominal model linearised at upright
(``Q = diag(10, 1, 10, 1)``, ``r = 1``), the cart tracking
``r(t) = 0.5 sin(2 pi t / 10)`` (m) through the desired state
``[r, r', 0, 0]`` while the pole balances.  The slack matrix is
`nac.design_slack`'s at upright, as it comes (slack poles -3.97, -4.97,
-5.96: the pole's open-loop instability, then 25 % faster each).
Design: ``K = I``, ``gamma = 10``, ``sigma = 1e-6``, the bases of
`create_networks` (272 weights).

References
----------
A. G. Barto, R. S. Sutton and C. W. Anderson, "Neuronlike adaptive
elements that can solve difficult learning control problems", IEEE Trans.
Systems, Man, and Cybernetics SMC-13(5), 834-846, 1983.

R. V. Florian, "Correct equations for the dynamics of the cart-pole
system", Center for Cognitive and Neural Studies (Coneural), Romania, 2007.
"""

import math

import numpy as np
import control as ct

from .._memo import once_per_input
from .._signals import interconnect, labels, static_system
from ..basis import KroneckerBasis, PolynomialFactor
from ..loop import create_adaptive_loop
from ..model import split_model
from ..networks import ChannelNetworks
from ..nominal import create_lqr_controller
from ..reference import create_sinusoid_reference
from ..slack import design_slack
from .._validation import (as_finite_array, finite_float, flag,
                           known_keys, positive_float)
from ._cases import Case, PaperExample, loop_keywords, time_grid

__all__ = ['NOMINAL', 'PLANT', 'PERIOD',
           'AMPLITUDE', 'TFINAL',
           'vector_field', 'control_map', 'linearization', 'create_split',
           'create_nominal_model', 'create_plant', 'create_reference',
           'create_nominal_controller', 'create_networks', 'paper_example',
           'scenario']

#: The nominal model's physical parameters (Barto et al.'s cart-pole, no
#: friction): masses (kg), half-length (m), gravity (m/s^2), cart and pivot
#: viscous friction (N s/m, N m s)
NOMINAL = dict(mc=1.0, mp=0.1, l=0.5, g=9.81, bc=0.0, bp=0.0)
#: The actual plant's: 30 % heavier cart, 50 % heavier pole, friction
PLANT = dict(mc=1.3, mp=0.15, l=0.5, g=9.81, bc=0.5, bp=0.005)
PERIOD = 10.0           #: period of the cart's position command (s)
AMPLITUDE = 0.5         #: amplitude of the cart's position command (m)
TFINAL = 30.0           #: run length (s), three periods
#: LQR weights of the nominal controller
Q_LQR = np.diag([10.0, 1.0, 10.0, 1.0])
R_LQR = 1.0
def _parameters(params, name='params'):
    """The physical parameters, `NOMINAL` updated by `params`, checked."""
    values = {**NOMINAL, **known_keys(params, name, NOMINAL,
                                      what='parameter')}
    for key in ('mc', 'mp', 'l', 'g'):
        values[key] = positive_float(values[key], key)
    for key in ('bc', 'bp'):
        values[key] = finite_float(values[key], key)
    return values


def _coefficients(theta, p):
    """``(D, Jt, mp l cos(theta), mp l, Mt)`` of the mass matrix."""
    mc, mp, length = p['mc'], p['mp'], p['l']
    Mt = mc + mp
    ml = mp * length
    Jt = 4.0 / 3.0 * mp * length * length
    mlc = ml * math.cos(theta)
    return Mt * Jt - mlc * mlc, Jt, mlc, ml, Mt


def vector_field(x, u, params=None):
    """The cart-pole ``X' = f(X, U)`` with the parameters `params`.

    Parameters
    ----------
    x : array_like, shape (4,)
        State ``[p, v, theta, omega]``.
    u : array_like, shape (1,)
        Force on the cart (N).
    params : dict, optional
        Physical parameters, keys of `NOMINAL` (``mc, mp, l, g, bc, bp``);
        `NOMINAL` for those not given.

    Returns
    -------
    ndarray, shape (4,)

    Examples
    --------
    At rest upright nothing moves; a force alone accelerates the cart by
    ``F Jt / D = F / (mc + mp / 4)`` at upright (``Jt = 4/3 mp l^2``):

    >>> import numpy as np
    >>> from neuroadapt_ctrl.systems import cart_pole
    >>> cart_pole.vector_field(np.zeros(4), [0.0])
    array([0., 0., 0., 0.])
    >>> cart_pole.vector_field(np.zeros(4), [1.025]).round(6)
    array([ 0. ,  1. ,  0. , -1.5])
    """
    x = as_finite_array(x, 'x', (4,))
    u = as_finite_array(u, 'u', (1,))
    return _rates(x, u[0], _parameters(params))


def _rates(x, force, p):
    # math on scalars: numpy's per-call overhead is larger than the work
    v, theta, omega = float(x[1]), float(x[2]), float(x[3])
    D, Jt, mlc, ml, Mt = _coefficients(theta, p)
    s = math.sin(theta)
    r1 = force - p['bc'] * v + ml * s * omega * omega
    r2 = ml * p['g'] * s - p['bp'] * omega
    return np.array([v, (Jt * r1 - mlc * r2) / D, omega,
                     (Mt * r2 - mlc * r1) / D])


def control_map(t, x, params):
    """The known ``g0(X) = df/du = [0, Jt/D, 0, -mp l cos(theta)/D]^T``.

    The cart-pole is affine in the force, so ``f = f0(X) + g0(X) u``.

    Parameters
    ----------
    t : float
        Time (unused).
    x : array_like, shape (4,)
        State.
    params : dict
        Physical parameters (keys of `NOMINAL`, defaults for those missing).

    Returns
    -------
    ndarray, shape (4, 1)

    Examples
    --------
    >>> import numpy as np
    >>> from neuroadapt_ctrl.systems import cart_pole
    >>> cart_pole.control_map(0, np.zeros(4), {}).round(6)
    array([[ 0.      ],
           [ 0.97561 ],
           [ 0.      ],
           [-1.463415]])
    """
    p = {**NOMINAL, **params}
    D, Jt, mlc, _, _ = _coefficients(float(x[2]), p)
    return np.array([[0.0], [Jt / D], [0.0], [-mlc / D]])


def linearization(params=None):
    """The textbook linear cart-pole at upright, ``(A, B)``.

    With ``D0 = Mt Jt - (mp l)^2``::

        A = [[0, 1, 0, 0],
             [0, -bc Jt/D0, -(mp l)^2 g/D0, mp l bp/D0],
             [0, 0, 0, 1],
             [0, mp l bc/D0, Mt mp g l/D0, -Mt bp/D0]]
        B = [0, Jt/D0, 0, -mp l/D0]^T

    Without friction this is ``theta'' = g (mc + mp) / (l (4/3 mc + mp/3))
    theta - u / (l (4/3 mc + mp/3))``, the pole's open-loop eigenvalues
    ``+-sqrt(g (mc + mp) / (l (4/3 mc + mp/3)))``.

    Parameters
    ----------
    params : dict, optional
        Physical parameters (keys of `NOMINAL`).

    Returns
    -------
    A : ndarray, shape (4, 4)
    B : ndarray, shape (4, 1)

    Examples
    --------
    >>> import numpy as np
    >>> from neuroadapt_ctrl.systems import cart_pole
    >>> A, B = cart_pole.linearization()
    >>> float(np.linalg.eigvals(A).real.max().round(4))   # rad/s
    3.9739
    """
    p = _parameters(params)
    D0, Jt, ml, _, Mt = _coefficients(0.0, p)
    bc, bp, g = p['bc'], p['bp'], p['g']
    A = np.array([[0.0, 1.0, 0.0, 0.0],
                  [0.0, -bc * Jt / D0, -ml * ml * g / D0, ml * bp / D0],
                  [0.0, 0.0, 0.0, 1.0],
                  [0.0, ml * bc / D0, Mt * ml * g / D0, -Mt * bp / D0]])
    B = np.array([[0.0], [Jt / D0], [0.0], [-ml / D0]])
    return A, B


class _Model:
    """``f(t, x, u, params)`` of a cart-pole block: parameters read at call
    time from the block's params (python-control merges its defaults)."""

    def __call__(self, t, x, u, params):
        return _rates(x, u[0], params)


def _block(params, states, inputs, name):
    values = _parameters(params)
    return ct.nlsys(_Model(), None, states=labels(states, 4),
                    inputs=[f'{inputs}[0]'], outputs=labels(states, 4),
                    params=values, name=name)


def create_nominal_model(params=None, name='nominal_model'):
    """The nominal model, states ``xn[i]``, input ``un[0]``.

    Parameters
    ----------
    params : dict, optional
        Physical parameters (keys of `NOMINAL`), the block's defaults; any
        can be changed at simulation (``params={'mp': 0.2}``, or
        ``'nominal_model.mp'`` inside the adaptive loop).
    name : str
        System name.

    Returns
    -------
    NonlinearIOSystem

    Examples
    --------
    >>> import numpy as np
    >>> from neuroadapt_ctrl.systems import cart_pole
    >>> model = cart_pole.create_nominal_model()
    >>> model.params['bc'], float(model.dynamics(0, [0, 1.0, 0, 0], [0.0])[1])
    (0.0, 0.0)
    """
    return _block(params, 'xn', 'un', name)


def create_plant(params=None, name='plant'):
    """The actual plant, states ``x[i]``, input ``u[0]``: `PLANT` by default.

    Parameters
    ----------
    params : dict, optional
        Physical parameters (keys of `NOMINAL`) updating `PLANT`.
    name : str
        System name.

    Returns
    -------
    NonlinearIOSystem

    Examples
    --------
    Cart friction: at 1 m/s the cart decelerates.

    >>> import numpy as np
    >>> from neuroadapt_ctrl.systems import cart_pole
    >>> plant = cart_pole.create_plant()
    >>> bool(plant.dynamics(0, [0, 1.0, 0, 0], [0.0])[1] < 0)
    True
    """
    values = {**PLANT, **known_keys(params, 'params', NOMINAL,
                                    what='parameter')}
    return _block(values, 'x', 'u', name)


def create_split(nominal_model, slack=None):
    """The known-model split with the analytic ``g0`` and the slack matrix.

    Parameters
    ----------
    nominal_model : NonlinearIOSystem
        The nominal model (gives ``f0``).
    slack : array_like, shape (4, 3), optional
        Slack matrix ``C``; by default `nac.design_slack` of the nominal
        model at upright.

    Returns
    -------
    ModelSplit

    Examples
    --------
    >>> import numpy as np
    >>> from neuroadapt_ctrl.systems import cart_pole
    >>> split = cart_pole.create_split(cart_pole.create_nominal_model())
    >>> G = split.G(0, np.zeros(4), {})
    >>> G.shape, bool(abs(np.linalg.det(G)) > 1e-3)
    ((4, 4), True)
    """
    g0 = _ControlMap(dict(nominal_model.params))
    if slack is None:
        slack = design_slack(nominal_model, g0=g0).C
    else:
        slack = as_finite_array(slack, 'slack', (4, 3))
    return split_model(nominal_model, slack=slack, g0=g0)


class _ControlMap:
    """`control_map` with the nominal model's parameters as defaults (as
    `split_model` gives ``f0``)."""

    def __init__(self, defaults):
        self.defaults = defaults

    def __call__(self, t, x, params):
        return control_map(t, x, {**self.defaults, **params})


def create_reference(name='reference'):
    """The cart's position command ``r(t) = 0.5 sin(2 pi t / 10)`` (m).

    Parameters
    ----------
    name : str
        System name.

    Returns
    -------
    NonlinearIOSystem
        Outputs ``r[0], rdot[0], rddot[0]``.

    Examples
    --------
    >>> from neuroadapt_ctrl.systems import cart_pole
    >>> cart_pole.create_reference().output(2.5, [], []).round(4)
    array([ 0.5   ,  0.    , -0.1974])
    """
    return create_sinusoid_reference(PERIOD, AMPLITUDE, name=name)


class _Tracking:
    """``u = -K (X - [r, r', 0, 0])``: LQR about the moving cart position.

    Every ``[p, 0, 0, 0]`` is an equilibrium with ``u = 0``, so the
    desired state is the command and its rate, the pole upright.
    """

    def __init__(self, gain):
        self.gain = gain

    def __call__(self, t, x, u, params):
        # inputs: the state (4), then r[0], rdot[0]
        error = np.array([u[0] - u[4], u[1] - u[5], u[2], u[3]])
        return -self.gain @ error


def create_nominal_controller(nominal_model, inputs=None, outputs=None,
                              name='nominal_controller'):
    """LQR at upright tracking the cart command: ``u = -K (X - [r, r', 0, 0])``.

    The gain is `nac.create_lqr_controller`'s on the nominal model
    linearised at upright, ``Q = diag(10, 1, 10, 1)``, ``r = 1``.

    Parameters
    ----------
    nominal_model : NonlinearIOSystem
        The nominal model to linearise.
    inputs : list of str, optional
        Names of the four state inputs; default the nominal model's outputs.
        The command comes in as ``r[0]``, ``rdot[0]`` (see
        `create_reference`).
    outputs : list of str, optional
        Name of the force output; default the nominal model's input.
    name : str
        System name.

    Returns
    -------
    NonlinearIOSystem
        Static, inputs the state and ``r[0], rdot[0]``; the gain is its
        attribute ``lqr_gain``.

    Examples
    --------
    On the command, at rest upright, no force:

    >>> import numpy as np
    >>> from neuroadapt_ctrl.systems import cart_pole
    >>> ctrl = cart_pole.create_nominal_controller(
    ...     cart_pole.create_nominal_model())
    >>> ctrl.input_labels[4:], ctrl.output(0, [], [0.3, 0, 0, 0, 0.3, 0])
    (['r[0]', 'rdot[0]'], array([0.]))
    >>> ctrl.lqr_gain.round(3)
    array([[ -3.162,  -4.462, -40.128, -10.283]])
    """
    lqr = create_lqr_controller(nominal_model, Q=Q_LQR, R=R_LQR,
                                inputs=inputs, outputs=outputs, name=name)
    ctrl = static_system(
        once_per_input(_Tracking(lqr.lqr_gain)), name=name,
        inputs=list(lqr.input_labels) + ['r[0]', 'rdot[0]'],
        outputs=list(lqr.output_labels))
    ctrl.lqr_gain = lqr.lqr_gain
    return ctrl


def create_networks():
    """One network per channel, slack controls among the inputs.

    Channels 0 and 2 (``p' = v``, ``theta' = omega``: the plant and the
    model agree there) learn only ``-[C us]_i``: basis
    ``[1, us_1] x [1, us_2] x [1, us_3]``, 8 terms.  Channels 1 and 3 (the
    accelerations) learn the mass and friction errors too, nearly linear
    in ``v, theta, omega, u`` over the balancing region: basis
    ``[1, v] x [1, sin theta] x [1, omega] x [1, u] x`` (the slack
    factors), 128 terms.

    Returns
    -------
    ChannelNetworks

    Examples
    --------
    >>> from neuroadapt_ctrl.systems import cart_pole
    >>> cart_pole.create_networks().nweights
    272
    """
    line = PolynomialFactor(1)
    slack = {0: line, 1: line, 2: line}
    kinematic = KroneckerBasis(us=slack)
    dynamic = KroneckerBasis(x={1: line, 2: 'sin', 3: line}, u={0: line},
                             us=slack)
    return ChannelNetworks([kinematic, dynamic, kinematic, dynamic])


def paper_example(tfinal=TFINAL, npoints=3001, X0=None, slack=None,
                  plant_params=None, **loop_options):
    """The cart-pole example, ready to simulate (same shape as the paper's).

    Parameters
    ----------
    tfinal : float
        Run length (s), positive.
    npoints : int
        Points of the time grid, at least 2 (with ``dt``, a
        sampled loop, the grid is its samples over `tfinal` instead).
    X0 : array_like, shape (4,), optional
        Initial state; default at rest upright at the origin.
    slack : array_like, shape (4, 3), optional
        Slack matrix ``C``; by default `nac.design_slack` of the nominal
        model at upright.
    plant_params : dict, optional
        Physical parameters of the plant (keys of `NOMINAL`), updating
        `PLANT`.
    **loop_options
        Passed to `create_adaptive_loop` (``K``, ``gamma``, ``sigma``,
        ``solver``, ...).

    Returns
    -------
    PaperExample
        Cases ``adaptive``, ``nominal`` and ``ideal``; each outputs
        ``x[i]``, ``u[0]`` and the command ``r[0], rdot[0], rddot[0]``.

    Examples
    --------
    >>> import numpy as np
    >>> import neuroadapt_ctrl as nac
    >>> from neuroadapt_ctrl.systems import cart_pole
    >>> ex = cart_pole.paper_example(tfinal=10.0, npoints=101)
    >>> resp = ex.ideal.simulate(ex.timepts)
    >>> error = nac.signal(resp, 'x[0]') - nac.signal(resp, 'r[0]')
    >>> bool(np.abs(error).max() < 0.2)        # the cart follows the command
    True
    """
    timepts = time_grid(tfinal, npoints, loop_options.get('dt'))
    X0 = np.zeros(4) if X0 is None else as_finite_array(X0, 'X0', (4,))
    plant_params = known_keys(plant_params, 'plant_params', NOMINAL,
                              what='parameter')
    loop_options = loop_keywords(
        loop_options, 'paper_example()',
        ('plant', 'nominal_model', 'nominal_controller', 'networks',
         'reference', 'name', 'slack'))
    plant = create_plant(plant_params)
    nominal_model = create_nominal_model()
    options = dict(split=create_split(nominal_model, slack), K=1.0,
                   gamma=10.0, sigma=1e-6)
    options.update(loop_options)
    loop = create_adaptive_loop(
        plant, nominal_model, create_nominal_controller(nominal_model),
        create_networks(), reference=create_reference(), name='adaptive',
        **options)
    adaptive = Case(loop.sys, loop.initial_state(X0))

    def nominal_loop(model, name):
        ctrl = create_nominal_controller(
            nominal_model, inputs=model.output_labels,
            outputs=model.input_labels, name='lqr')
        mp = model.name
        return interconnect(
            [model, ctrl, create_reference()], inplist=[],
            outlist=[f"{mp}.{label}" for label in model.output_labels]
            + [f"lqr.{model.input_labels[0]}", 'reference.r[0]',
               'reference.rdot[0]', 'reference.rddot[0]'],
            outputs=labels('x', 4) + ['u[0]', 'r[0]', 'rdot[0]', 'rddot[0]'],
            name=name)

    nominal = Case(nominal_loop(create_plant(plant_params), 'nominal'), X0)
    ideal = Case(nominal_loop(create_nominal_model(), 'ideal'), X0)
    return PaperExample(timepts, adaptive, nominal, ideal, loop)


def scenario(mc=PLANT['mc'], mp=PLANT['mp'], bc=PLANT['bc'], bp=PLANT['bp'],
             theta0=0.0, fused=True, **loop_options):
    """The adaptive case for one plant, for `nac.sweep`.

    A module-level function, so process pools and dask workers can run it.

    Parameters
    ----------
    mc, mp, bc, bp : float
        The plant's masses and friction (see `PLANT`).
    theta0 : float
        Initial pole angle (rad); the rest of the state starts at zero.
    fused : bool
        Return the fused system (same dynamics, faster).
    **loop_options
        Passed to `create_adaptive_loop` through `paper_example`.

    Returns
    -------
    Case

    Examples
    --------
    >>> from neuroadapt_ctrl.systems import cart_pole
    >>> cart_pole.scenario(theta0=0.05).X0[:4]
    array([0.  , 0.  , 0.05, 0.  ])
    """
    from ..fused import fuse
    theta0 = finite_float(theta0, 'theta0')
    fused = flag(fused, 'fused')
    ex = paper_example(
        X0=[0.0, 0.0, theta0, 0.0],
        plant_params=dict(mc=mc, mp=mp, bc=bc, bp=bp), **loop_options)
    sys = fuse(ex.adaptive.sys) if fused else ex.adaptive.sys
    return Case(sys, ex.adaptive.X0)
