"""The paper's first example (section 3.1): a Van der Pol oscillator.

Nominal model (eq. 63), ``n = 2``, ``m = 1``, control affine::

    x1' = x2
    x2' = a (1 - x1^2) x2 - x1 + (1 + x1^2 + x2^2) u

The actual plant (eq. 65) adds ``d(X) = [0, -cos x2]``.  The nominal
controller is LQR on the linearisation at the origin (``Q = I``, ``r = 1``)
by default, or the paper's own, a single network adaptive critic for the
same cost (``nominal='snac'``, see `create_snac_controller`).  Design: ``C = [-10, 10]^T``,
``K = I``, ``gamma = 10``, ``sigma = 1e-6``, basis ``kron(c(x1), c(x2), c(us))``
with ``c(z) = [1, sin z, cos z]`` (eq. 71).
"""

import functools

import numpy as np

from .._signals import interconnect, labels, static_system
from ..basis import KroneckerBasis
from ..compilable import compilable, compilable_system, jitable
from ..loop import create_adaptive_loop
from ..model import split_model
from ..networks import ChannelNetworks
from ..nominal import create_lqr_controller
from ..snac import create_snac_controller
from .._validation import as_finite_array, choice, finite_float, flag
from ._cases import Case, PaperExample, loop_keywords, time_grid

__all__ = ['A', 'SLACK', 'X0', 'TFINAL', 'SNAC_DESIGN', 'vector_field', 'disturbance',
           'control_map', 'create_split',
           'create_nominal_model', 'create_plant', 'create_nominal_controller',
           'create_networks', 'paper_example', 'scenario']

A = 1.0                                 #: the nominal model's ``a``
SLACK = np.array([[-10.0], [10.0]])     #: slack matrix C
X0 = np.array([1.0, 1.0])               #: initial state
TFINAL = 15.0                           #: run length (s)
#: The SNAC nominal controller's design (training region, step, critic)
SNAC_DESIGN = dict(region=1.0, dt=0.01, degree=7, nsamples=400, stages=5,
                   seed=0)


@jitable
def vector_field(x, u, a=A):
    """Nominal model ``f*(X, U)`` (eq. 63).

    Parameters
    ----------
    x : array_like, shape (2,)
        State.
    u : array_like, shape (1,)
        Control.
    a : float
        The Van der Pol parameter.

    Returns
    -------
    ndarray, shape (2,)

    Examples
    --------
    >>> from neuroadapt_ctrl.systems import van_der_pol as vdp
    >>> vdp.vector_field([2.0, 1.0], [1.0])   # x2' = -3 - 2 + 6
    array([1., 1.])
    """
    x1, x2 = x[0], x[1]
    return np.array([x2, a * (1 - x1 ** 2) * x2 - x1
                     + (1 + x1 ** 2 + x2 ** 2) * u[0]])


@jitable
def disturbance(x):
    """The plant's unknown term ``d(X) = [0, -cos x2]`` (eq. 65).

    Parameters
    ----------
    x : array_like, shape (2,)
        State.

    Returns
    -------
    ndarray, shape (2,)

    Examples
    --------
    >>> from neuroadapt_ctrl.systems import van_der_pol as vdp
    >>> vdp.disturbance([0.0, 0.0])
    array([ 0., -1.])
    """
    return np.array([0.0, -np.cos(x[1])])


def control_map(t, x, params):
    """The known ``g0(X) = [0, 1 + x1^2 + x2^2]^T`` (the model is affine).

    Parameters
    ----------
    t : float
        Time (unused).
    x : array_like, shape (2,)
        State.
    params : dict
        Parameters (unused).

    Returns
    -------
    ndarray, shape (2, 1)

    Examples
    --------
    >>> from neuroadapt_ctrl.systems import van_der_pol as vdp
    >>> vdp.control_map(0, [1.0, 2.0], {})
    array([[0.],
           [6.]])
    """
    return np.array([[0.0], [1.0 + x[0] ** 2 + x[1] ** 2]])


def _nominal(t, x, u, p):
    """The nominal model's update, ``p = [a]`` (numba compiles it)."""
    return vector_field(x, u, p[0])


def _plant(t, x, u, p):
    """The plant's update, ``p = [a]`` (numba compiles it)."""
    return vector_field(x, u, p[0]) + disturbance(x)


def create_split(nominal_model):
    """The known-model split with the analytic ``g0`` and ``C``.

    Parameters
    ----------
    nominal_model : NonlinearIOSystem
        The nominal model (gives ``f0``).

    Returns
    -------
    ModelSplit

    Examples
    --------
    >>> import numpy as np
    >>> from neuroadapt_ctrl.systems import van_der_pol as vdp
    >>> split = vdp.create_split(vdp.create_nominal_model())
    >>> split.G(0, np.zeros(2), {})
    array([[  0., -10.],
           [  1.,  10.]])
    """
    return split_model(nominal_model, slack=SLACK, g0=compilable(control_map))


def create_nominal_model(a=A, name='nominal_model'):
    """The nominal model, states ``xn[i]``, input ``un[0]``, output the state.

    Parameters
    ----------
    a : float
        The Van der Pol parameter.
    name : str
        System name.

    Returns
    -------
    NonlinearIOSystem

    Examples
    --------
    >>> from neuroadapt_ctrl.systems import van_der_pol as vdp
    >>> vdp.create_nominal_model().dynamics(0, [1.0, 1.0], [1.0])
    array([1., 2.])
    """
    a = finite_float(a, 'a')
    return compilable_system(_nominal, params={'a': a},
                             states=labels('xn', 2), inputs=['un[0]'],
                             outputs=labels('xn', 2), name=name)


def create_plant(a=A, name='plant'):
    """The actual plant ``f*(X, U) + d(X)``, states ``x[i]``, input ``u[0]``.

    Parameters
    ----------
    a : float
        The Van der Pol parameter.
    name : str
        System name.

    Returns
    -------
    NonlinearIOSystem

    Examples
    --------
    >>> import numpy as np
    >>> from neuroadapt_ctrl.systems import van_der_pol as vdp
    >>> vdp.create_plant().dynamics(0, [1.0, 0.0], [0.0])
    array([ 0., -2.])
    """
    a = finite_float(a, 'a')
    return compilable_system(_plant, params={'a': a}, states=labels('x', 2),
                             inputs=['u[0]'], outputs=labels('x', 2),
                             name=name)


def create_nominal_controller(nominal_model, inputs=None, outputs=None,
                              name='nominal_controller', nominal='lqr'):
    """The nominal controller for ``Q = I``, ``r = 1``: LQR or SNAC.

    Parameters
    ----------
    nominal_model : NonlinearIOSystem
        The nominal model to design for.
    inputs, outputs : list of str, optional
        Signal names (see `create_lqr_controller`).
    name : str
        System name.
    nominal : {'lqr', 'snac'}
        LQR on the linearisation at the origin, or the paper's single
        network adaptive critic (`create_snac_controller` with
        `SNAC_DESIGN`; trained once per process and nominal model
        parameters, about 20 s here, then reused).

    Returns
    -------
    NonlinearIOSystem

    Examples
    --------
    >>> from neuroadapt_ctrl.systems import van_der_pol as vdp
    >>> ctrl = vdp.create_nominal_controller(vdp.create_nominal_model())
    >>> ctrl.lqr_gain.round(4)
    array([[0.4142, 2.6818]])
    """
    choice(nominal, 'nominal', ('lqr', 'snac'))
    if nominal == 'lqr':
        return create_lqr_controller(nominal_model, Q=np.eye(2), R=1.0,
                                     inputs=inputs, outputs=outputs,
                                     name=name)
    a = nominal_model.params.get('a') if getattr(
        nominal_model.updfcn, 'fun', None) is _nominal else None
    if a is None:
        return create_snac_controller(nominal_model, Q=np.eye(2), R=1.0,
                                      inputs=inputs, outputs=outputs,
                                      name=name, **SNAC_DESIGN)
    trained = _snac_controller(a)
    ctrl = static_system(
        trained.outfcn, name=name,
        inputs=list(nominal_model.output_labels) if inputs is None
        else inputs,
        outputs=list(nominal_model.input_labels) if outputs is None
        else outputs)
    ctrl.snac, ctrl.snac_training = trained.snac, trained.snac_training
    return ctrl


@functools.lru_cache(maxsize=4)
def _snac_controller(a):
    """The SNAC design for the nominal model with parameter `a`, once."""
    return create_snac_controller(create_nominal_model(a), Q=np.eye(2),
                                  R=1.0, **SNAC_DESIGN)


def create_networks():
    """Both channels with the basis of eq. (71), 27 terms each.

    Returns
    -------
    ChannelNetworks

    Examples
    --------
    >>> from neuroadapt_ctrl.systems import van_der_pol as vdp
    >>> vdp.create_networks().nweights
    54
    """
    return ChannelNetworks(
        KroneckerBasis(x={0: 'trig', 1: 'trig'}, us={0: 'trig'}), nstates=2)


#: The loop keywords the examples set themselves
_TAKEN = ('plant', 'nominal_model', 'nominal_controller', 'networks', 'name')


def paper_example(a=A, X0=X0, tfinal=TFINAL, npoints=1501, nominal='lqr',
                  **loop_options):
    """The paper's Van der Pol example, ready to simulate.

    Parameters
    ----------
    a : float
        The Van der Pol parameter (not given in the paper).
    X0 : array_like
        Initial state (not given in the paper).
    tfinal : float
        Run length (s), positive.
    npoints : int
        Points of the time grid, at least 2 (with ``dt``, a
        sampled loop, the grid is its samples over `tfinal` instead).
    nominal : {'lqr', 'snac'}
        The nominal controller (see `create_nominal_controller`); 'snac'
        is the paper's design.
    **loop_options
        Passed to `create_adaptive_loop` (``K``, ``gamma``, ``sigma``, ...);
        the paper's values by default.

    Returns
    -------
    PaperExample

    Examples
    --------
    >>> import numpy as np
    >>> import control as ct
    >>> import neuroadapt_ctrl as nac
    >>> from neuroadapt_ctrl.systems import van_der_pol
    >>> ex = van_der_pol.paper_example()
    >>> resp = ct.input_output_response(ex.adaptive.sys, ex.timepts, 0,
    ...                                 ex.adaptive.X0)
    >>> bool(np.all(np.abs(nac.signals(resp, 'x')[:, -1]) < 1e-3))
    True
    """
    a = finite_float(a, 'a')
    X0 = as_finite_array(X0, 'X0', (2,))
    timepts = time_grid(tfinal, npoints, loop_options.get('dt'))
    loop_options = loop_keywords(loop_options, 'paper_example()', _TAKEN)
    plant = create_plant(a)
    nominal_model = create_nominal_model(a)
    choice(nominal, 'nominal', ('lqr', 'snac'))
    nominal_controller = create_nominal_controller(nominal_model,
                                                   nominal=nominal)
    options = dict(split=create_split(nominal_model), K=1.0, gamma=10.0,
                   sigma=1e-6)
    options.update(loop_options)
    loop = create_adaptive_loop(plant, nominal_model, nominal_controller,
                                create_networks(), name='adaptive', **options)
    adaptive = Case(loop.sys, loop.initial_state(X0))

    # The nominal controller alone, on the actual plant
    direct = create_nominal_controller(
        nominal_model, inputs=plant.output_labels,
        outputs=plant.input_labels, name=nominal, nominal=nominal)
    alone = Case(interconnect(
        [plant, direct], inplist=[], outlist=['plant.x[0]', 'plant.x[1]',
                                              f'{nominal}.u[0]'],
        outputs=labels('x', 2) + ['u[0]'], name='nominal'), X0)

    # The nominal controller on the nominal model
    ideal = Case(interconnect(
        [create_nominal_model(a),
         create_nominal_controller(nominal_model, nominal=nominal)],
        inplist=[], outlist=['nominal_model.xn[0]', 'nominal_model.xn[1]',
                             'nominal_controller.un[0]'],
        outputs=labels('x', 2) + ['u[0]'], name='ideal'), X0)
    return PaperExample(timepts, adaptive, alone, ideal, loop)


def scenario(a=A, x1=X0[0], x2=X0[1], fused=True, **loop_options):
    """The adaptive case for one parameter set, for `nac.sweep`.

    A module-level function, so process pools and dask workers can run it.

    Parameters
    ----------
    a : float
        The Van der Pol parameter (plant and model).
    x1, x2 : float
        Initial state.
    fused : bool
        Return the fused system (same dynamics, faster).
    **loop_options
        Passed to `create_adaptive_loop` through `paper_example`.

    Returns
    -------
    Case

    Examples
    --------
    >>> from neuroadapt_ctrl.systems import van_der_pol
    >>> van_der_pol.scenario(x1=0.5).X0[:2]
    array([0.5, 1. ])
    """
    from ..fused import fuse
    x1, x2 = finite_float(x1, 'x1'), finite_float(x2, 'x2')
    fused = flag(fused, 'fused')
    loop_options = loop_keywords(loop_options, 'scenario()', _TAKEN)
    ex = paper_example(a=a, X0=[x1, x2], **loop_options)
    sys = fuse(ex.adaptive.sys) if fused else ex.adaptive.sys
    return Case(sys, ex.adaptive.X0)
