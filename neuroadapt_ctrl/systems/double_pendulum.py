"""The paper's second example (section 3.2): a double inverted pendulum.

Two pendulums coupled by a spring, each driven through ``tanh``
(non-affine), ``n = 4``, ``m = 2``.  Nominal model (eq. 72)::

    x1' = x2,  x2' = a1 sin x1 + b1 + xi1 tanh(u1) + s1 sin x4
    x3' = x4,  x4' = a2 sin x3 + b2 + xi2 tanh(u2) + s2 sin x2

(the coupling terms are printed as sin x4 and sin x2; the paper is
followed).  The actual plant (eq. 74) has ``a_i + 0.2 a_i`` and adds
``Km exp(alpha x1)`` to x2' and ``Km exp(alpha x3)`` to x4'.  The nominal
controller is dynamic inversion so that x1 and x3 track
``R = sin(2 pi t / T)``, ``T = 10``.  Design: the slack matrix ``C`` of
``method.md``, ``K = 5 I``, ``gamma = 20``, ``sigma = 1e-6`` and the 144-term
bases of eqs. (79-80).
"""

import copy
import functools
import math

import numpy as np

from .._signals import interconnect, labels
from ..basis import KroneckerBasis
from ..compilable import compilable_system, jitable
from ..loop import create_adaptive_loop
from ..model import split_model
from ..networks import ChannelNetworks
from ..nominal import create_dynamic_inversion_controller
from ..reference import create_sinusoid_reference
from .._validation import finite_float, flag, known_keys, positive_float
from ._cases import Case, PaperExample, loop_keywords, time_grid

__all__ = ['TABLE2', 'parameters', 'COEFFICIENTS', 'SLACK', 'G0', 'PERIOD',
           'TFINAL', 'vector_field', 'disturbance', 'create_split',
           'create_nominal_model', 'create_plant',
           'create_reference', 'create_nominal_controller', 'create_networks',
           'paper_example', 'scenario']

#: Table 2 of the paper
TABLE2 = dict(m1=2.0, m2=2.5, J1=0.5, J2=0.625, k=100.0, r=0.5, l=0.5,
              g=9.81, b=0.4, u_max=20.0)
#: Slack matrix, decoded with its minus signs (method.md)
SLACK = np.array([[-10.0, -10.0], [10.0, 10.0], [0.0, -10.0], [0.0, 10.0]])
PERIOD = 10.0           #: reference period T (s)
#: The keys of ``paper_example(plant_options=...)`` (see `create_plant`)
PLANT_OPTIONS = ('delta', 'Km', 'alpha')
TFINAL = 30.0           #: run length (s), three periods


def parameters(m1, m2, J1, J2, k, r, l, g, b, u_max):
    """The model coefficients of eq. (73) from the physical parameters.

    Parameters
    ----------
    m1, m2, J1, J2, k, r, l, g, b, u_max : float
        Masses, inertias, spring constant, pendulum height, spring length,
        gravity, pivot distance and torque limit (Table 2).

    Returns
    -------
    dict
        ``a1, a2, b1, b2, xi1, xi2, s1, s2``.

    Examples
    --------
    >>> from neuroadapt_ctrl.systems import double_pendulum as dp
    >>> p = dp.parameters(**dp.TABLE2)
    >>> [round(p[key], 4) for key in ('a1', 'a2', 'b1', 'b2', 'xi1', 's2')]
    [7.12, 9.62, 5.0, 4.0, 40.0, 10.0]
    """
    m1, m2, k, r, l, g, b = (finite_float(value, key) for value, key in (
        (m1, 'm1'), (m2, 'm2'), (k, 'k'), (r, 'r'), (l, 'l'), (g, 'g'),
        (b, 'b')))
    J1, J2 = positive_float(J1, 'J1'), positive_float(J2, 'J2')
    u_max = positive_float(u_max, 'u_max')
    out = {}
    for i, (mass, J) in enumerate(((m1, J1), (m2, J2)), start=1):
        out[f'a{i}'] = mass * g * r / J - k * r ** 2 / (4 * J)
        out[f'b{i}'] = k * r * (l - b) / (2 * J)
        out[f'xi{i}'] = u_max / J
        out[f's{i}'] = k * r ** 2 / (4 * J)
    return out


COEFFICIENTS = parameters(**TABLE2)


def vector_field(x, u, c=COEFFICIENTS):
    """Nominal model ``f*(X, U)`` (eq. 72) with coefficients `c`.

    Parameters
    ----------
    x : array_like, shape (4,)
        State.
    u : array_like, shape (2,)
        Control.
    c : dict
        Coefficients (see `parameters`).

    Returns
    -------
    ndarray, shape (4,)

    Examples
    --------
    >>> import numpy as np
    >>> from neuroadapt_ctrl.systems import double_pendulum as dp
    >>> dp.vector_field(np.zeros(4), [np.arctanh(0.5), 0.0])
    array([ 0., 25.,  0.,  4.])
    """
    return _field(np.asarray(x, dtype=float), np.asarray(u, dtype=float),
                  coefficient_vector(c))


#: The order of the coefficients in the vector the compiled model reads
COEFFICIENT_NAMES = ('a1', 'a2', 'b1', 'b2', 'xi1', 'xi2', 's1', 's2')


def coefficient_vector(c):
    """The coefficients `c` (a dict) as a tuple of floats in
    `COEFFICIENT_NAMES` order (a tuple: Python reads floats from it, fast,
    and numba compiles it as constants)."""
    return tuple(float(c[key]) for key in COEFFICIENT_NAMES)


@jitable
def _field(x, u, c):
    """``f*(X, U)`` with the coefficient vector `c`: the one formula."""
    # floats: numpy's scalars are several times slower in Python
    x1, x2, x3, x4 = float(x[0]), float(x[1]), float(x[2]), float(x[3])
    return np.array([
        x2,
        c[0] * math.sin(x1) + c[2] + c[4] * math.tanh(float(u[0]))
        + c[6] * math.sin(x4),
        x4,
        c[1] * math.sin(x3) + c[3] + c[5] * math.tanh(float(u[1]))
        + c[7] * math.sin(x2)])




def disturbance(x, delta=0.2, Km=0.1, alpha=0.01, c=COEFFICIENTS):
    """The plant's unknown terms (eq. 74): parameter errors and exponentials.

    Parameters
    ----------
    x : array_like, shape (4,)
        State.
    delta : float
        Relative error of ``a_i``.
    Km, alpha : float
        The ``Km exp(alpha x)`` terms.
    c : dict
        Coefficients (see `parameters`).

    Returns
    -------
    ndarray, shape (4,)

    Examples
    --------
    >>> import numpy as np
    >>> from neuroadapt_ctrl.systems import double_pendulum as dp
    >>> dp.disturbance(np.zeros(4))
    array([0. , 0.1, 0. , 0.1])
    """
    return _disturbance(np.asarray(x, dtype=float), delta, Km, alpha,
                        coefficient_vector(c))


@jitable
def _disturbance(x, delta, Km, alpha, c):
    """``d(X)`` with the coefficient vector `c`: the one formula."""
    x1, x3 = float(x[0]), float(x[2])
    return np.array([
        0.0, delta * c[0] * math.sin(x1) + Km * math.exp(alpha * x1),
        0.0, delta * c[1] * math.sin(x3) + Km * math.exp(alpha * x3)])


#: The known control map g0 = df*/dU (X, 0) (eq. 75), constant
G0 = np.array([[0.0, 0.0], [COEFFICIENTS['xi1'], 0.0], [0.0, 0.0],
               [0.0, COEFFICIENTS['xi2']]])


_NOMINAL = coefficient_vector(COEFFICIENTS)


def _nominal(t, x, u, p):
    """The nominal model's update (numba compiles it)."""
    return _field(x, u, _NOMINAL)


def _plant(t, x, u, p):
    """The plant's update, ``p = [delta, Km, alpha]`` (numba compiles it)."""
    return _field(x, u, _NOMINAL) + _disturbance(
        x, float(p[0]), float(p[1]), float(p[2]), _NOMINAL)


def create_split(nominal_model):
    """The known-model split of eq. (75), with the analytic ``g0``.

    Parameters
    ----------
    nominal_model : NonlinearIOSystem
        The nominal model (gives ``f0`` and the residual).

    Returns
    -------
    ModelSplit

    Examples
    --------
    >>> from neuroadapt_ctrl.systems import double_pendulum as dp
    >>> dp.create_split(dp.create_nominal_model()).G_is_constant
    True
    """
    return split_model(nominal_model, slack=SLACK, g0=G0)


def create_nominal_model(name='nominal_model'):
    """The nominal model, states ``xn[i]``, inputs ``un[j]``.

    Parameters
    ----------
    name : str
        System name.

    Returns
    -------
    NonlinearIOSystem

    Examples
    --------
    >>> import numpy as np
    >>> from neuroadapt_ctrl.systems import double_pendulum as dp
    >>> dp.create_nominal_model().dynamics(0, np.zeros(4), np.zeros(2))
    array([0., 5., 0., 4.])
    """
    return compilable_system(_nominal, states=labels('xn', 4),
                             inputs=labels('un', 2), outputs=labels('xn', 4),
                             name=name)


def create_plant(delta=0.2, Km=0.1, alpha=0.01, name='plant'):
    """The actual plant, states ``x[i]``, inputs ``u[j]``.

    Parameters
    ----------
    delta : float
        Relative error of ``a_i`` (``Delta a_i = delta a_i``).
    Km, alpha : float
        The unmodelled ``Km exp(alpha x)`` terms.
    name : str
        System name.

    Returns
    -------
    NonlinearIOSystem

    Examples
    --------
    >>> import numpy as np
    >>> from neuroadapt_ctrl.systems import double_pendulum as dp
    >>> dp.create_plant().dynamics(0, np.zeros(4), np.zeros(2))
    array([0. , 5.1, 0. , 4.1])
    """
    delta, Km = finite_float(delta, 'delta'), finite_float(Km, 'Km')
    alpha = finite_float(alpha, 'alpha')
    return compilable_system(
        _plant, params={'delta': delta, 'Km': Km, 'alpha': alpha},
        states=labels('x', 4), inputs=labels('u', 2),
        outputs=labels('x', 4), name=name)


def create_reference(name='reference'):
    """``R = sin(2 pi t / T)`` for both pendulums.

    Parameters
    ----------
    name : str
        System name.

    Returns
    -------
    NonlinearIOSystem
        Outputs ``r[k], rdot[k], rddot[k]``, ``k = 0, 1``.

    Examples
    --------
    >>> from neuroadapt_ctrl.systems import double_pendulum as dp
    >>> dp.create_reference().noutputs
    6
    """
    return create_sinusoid_reference(PERIOD, size=2, name=name)


def create_nominal_controller(nominal_model, name='nominal_controller'):
    """Dynamic inversion with ``Kp = Kd = I``, closed form through atanh.

    Parameters
    ----------
    nominal_model : NonlinearIOSystem
        The nominal model to invert.
    name : str
        System name.

    Returns
    -------
    NonlinearIOSystem

    Examples
    --------
    At rest on the reference, the controller cancels ``b_i``:
    ``xi_i tanh(u_i) = -b_i``.

    >>> import numpy as np
    >>> from neuroadapt_ctrl.systems import double_pendulum as dp
    >>> di = dp.create_nominal_controller(dp.create_nominal_model())
    >>> u = di.output(0, [], np.zeros(10))[:2]
    >>> np.tanh(u).round(6)
    array([-0.125, -0.125])
    """
    return create_dynamic_inversion_controller(
        nominal_model, positions=[0, 2], velocities=[1, 3], Kp=1.0, Kd=1.0,
        input_map='tanh', name=name)


def create_networks():
    """The bases of eqs. (79-80), 144 terms per channel.

    Returns
    -------
    ChannelNetworks

    Examples
    --------
    >>> from neuroadapt_ctrl.systems import double_pendulum as dp
    >>> dp.create_networks().nweights
    576
    """
    controls = dict(u={0: 'sin', 1: 'sin'}, us={0: 'sin', 1: 'sin'})
    first = KroneckerBasis(x={0: 'trig', 1: 'trig'}, **controls)
    second = KroneckerBasis(x={2: 'trig', 3: 'trig'}, **controls)
    return ChannelNetworks([first, first, second, second])


#: The loop keywords the examples set themselves
_TAKEN = ('plant', 'nominal_model', 'nominal_controller', 'networks',
          'reference', 'name')


def _adaptive_loop(plant_options, loop_options):
    """The paper's adaptive loop on `create_plant(**plant_options)`."""
    nominal_model = create_nominal_model()
    options = dict(split=create_split(nominal_model), K=5.0, gamma=20.0,
                   sigma=1e-6)
    options.update(loop_options)
    return create_adaptive_loop(
        create_plant(**plant_options), nominal_model,
        create_nominal_controller(nominal_model), create_networks(),
        reference=create_reference(), name='adaptive', **options)


@functools.lru_cache(maxsize=None)
def _shared_loop(fused):
    """One adaptive loop per process and mode, for `scenario`'s cases with
    the paper's loop options: they differ in the plant's params only."""
    from ..compiled import compiled_rates
    from ..fused import fuse
    loop = _adaptive_loop({}, {})
    if not fused:
        return loop, loop.sys
    sys = fuse(loop.sys)
    compiled_rates(sys)     # built once: the copies share it
    return loop, sys


def paper_example(tfinal=TFINAL, npoints=3001, plant_options=None,
                  **loop_options):
    """The paper's double inverted pendulum example, ready to simulate.

    Parameters
    ----------
    tfinal : float
        Run length (s), positive; the plant starts at rest.
    npoints : int
        Points of the time grid, at least 2 (with ``dt``, a
        sampled loop, the grid is its samples over `tfinal` instead).
    plant_options : dict, optional
        Passed to `create_plant` (keys ``delta``, ``Km``, ``alpha``).
    **loop_options
        Passed to `create_adaptive_loop` (``K``, ``gamma``, ``solver``,
        ``keep_residual``, ...); the paper's values by default.

    Returns
    -------
    PaperExample
        Cases ``adaptive``, ``nominal`` and ``ideal``; each outputs
        ``x[i]``, ``u[j]`` and the reference ``r[k]``.

    Examples
    --------
    >>> import numpy as np
    >>> import neuroadapt_ctrl as nac
    >>> from neuroadapt_ctrl.systems import double_pendulum as dp
    >>> ex = dp.paper_example()
    >>> resp = ex.nominal.simulate(ex.timepts)
    >>> error = nac.signal(resp, 'x[0]') - nac.signal(resp, 'r[0]')
    >>> bool(np.abs(error).max() > 1)        # DI alone misses by > 1 rad
    True
    """
    timepts = time_grid(tfinal, npoints, loop_options.get('dt'))
    plant_options = known_keys(plant_options, 'plant_options',
                               PLANT_OPTIONS)
    loop_options = loop_keywords(loop_options, 'paper_example()', _TAKEN)
    X0 = np.zeros(4)
    nominal_model = create_nominal_model()
    loop = _adaptive_loop(plant_options, loop_options)
    adaptive = Case(loop.sys, loop.initial_state(X0))

    def nominal_loop(model, name):
        # The dynamic inversion controller reads the state by the names of
        # the nominal model's outputs; rename the plant's to match
        ctrl = create_dynamic_inversion_controller(
            nominal_model, positions=[0, 2], velocities=[1, 3],
            input_map='tanh', name='di')
        mp = model.name
        connections = [[f"di.{ctrl.input_labels[i]}", f"{mp}.{model.output_labels[i]}"]
                       for i in range(4)]
        connections += [[f"{mp}.{model.input_labels[j]}", f"di.un[{j}]"]
                        for j in range(2)]
        connections += [[f"di.{label}", f"reference.{label}"]
                        for label in create_reference().output_labels]
        return interconnect(
            [model, ctrl, create_reference()], connections=connections,
            inplist=[], outlist=[f"{mp}.{label}" for label in model.output_labels]
            + ['di.un[0]', 'di.un[1]', 'di.di_clipped', 'di.di_residual',
               'reference.r[0]',
               'reference.r[1]'],
            outputs=labels('x', 4) + labels('u', 2)
            + ['di_clipped', 'di_residual']
            + labels('r', 2), name=name)

    nominal = Case(nominal_loop(create_plant(**plant_options),
                                'nominal'), X0)
    ideal = Case(nominal_loop(create_nominal_model(), 'ideal'), X0)
    return PaperExample(timepts, adaptive, nominal, ideal, loop)


def scenario(delta=0.2, Km=0.1, alpha=0.01, x1=0.0, x3=0.0, fused=True,
             **loop_options):
    """The adaptive case for one parameter set, for `nac.sweep`.

    A module-level function, so process pools and dask workers can run it.

    Parameters
    ----------
    delta, Km, alpha : float
        The plant's uncertainty (see `create_plant`).
    x1, x3 : float
        Initial angles (the velocities start at zero).
    fused : bool
        Return the fused system (same dynamics, faster).
    **loop_options
        Passed to `create_adaptive_loop` (the paper's values by default).

    Returns
    -------
    Case
        With the paper's loop options, every case's `sys` is a copy of one
        loop per process whose params are this plant's (``plant.delta``,
        ``plant.Km``, ``plant.alpha``): simulated as it is, it is this
        plant's loop.

    Examples
    --------
    >>> from neuroadapt_ctrl.systems import double_pendulum
    >>> double_pendulum.scenario(x1=0.1).X0[:4]
    array([0.1, 0. , 0. , 0. ])
    """
    from ..fused import fuse
    x1, x3 = finite_float(x1, 'x1'), finite_float(x3, 'x3')
    plant_params = {'delta': finite_float(delta, 'delta'),
                    'Km': finite_float(Km, 'Km'),
                    'alpha': finite_float(alpha, 'alpha')}
    fused = flag(fused, 'fused')
    loop_options = loop_keywords(loop_options, 'scenario()', _TAKEN)
    if loop_options:
        loop = _adaptive_loop(plant_params, loop_options)
        sys = fuse(loop.sys) if fused else loop.sys
    else:
        # a copy of one loop with the plant's values as its own params: no
        # loop to build (or compile) per case, and any way of simulating
        # the case's sys simulates this plant
        loop, shared = _shared_loop(fused)
        sys = copy.copy(shared)
        sys.params = dict(shared.params, **{
            f"plant.{key}": value for key, value in plant_params.items()})
    return Case(sys, loop.initial_state([x1, 0.0, x3, 0.0]))
