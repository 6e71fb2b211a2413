"""The weight update of the networks (paper eq. 44), with robust options.

    W_i' = Proj( gamma_i (e_i Phi_i(X, U, Us) - sigma_i W_i - mu_i |e_i| W_i) )

with ``e_i = x_i - xa_i`` through an optional dead zone, sigma- and
e-modification leakage, and an optional projection onto ``||W_i|| <=
bound_i``.  The paper's law is ``mu = 0``, no dead zone, no bound.
"""

import numpy as np
import control as ct

from ._validation import (_short, check_nac_params, flag, instance_of,
                          nonnegative_int, per_channel, positive_int,
                          system_name)
from ._memo import once_per_params
from . import _kernels
from ._signals import labels
from .networks import ChannelNetworks

__all__ = ['create_adaptive_law']

#: The smallest projection bound: its square stays a normal float
MIN_BOUND = 1e-150


def projection_bound(bound, size):
    """A projection bound per channel: None or inf for none, else at least
    `MIN_BOUND` (the projection divides by ``bound**2``)."""
    values = per_channel(np.inf if bound is None else bound, 'bound', size,
                         positive=True, infinite=True)
    if np.any(values < MIN_BOUND):
        raise ct.ControlArgument(
            f"bound: expected values of at least {MIN_BOUND:g} (the "
            f"projection divides by bound**2), got {_short(bound)}")
    return values


#: The projection's boundary layer where none is given
PROJECTION_TOLERANCE = 0.1


def projection(bound, tolerance, size):
    """``(bound, tolerance)`` per channel of a weight projection:
    `projection_bound`, and the boundary layer's width in (0, 1] (default
    `PROJECTION_TOLERANCE`), which only a bound has."""
    if tolerance is None:
        tolerance = PROJECTION_TOLERANCE
    elif bound is None:
        raise ct.ControlArgument(
            f"projection_tolerance: {_short(tolerance)} is the width of the "
            f"projection onto the ball of radius bound, but bound is not "
            f"given (no projection)")
    widths = per_channel(tolerance, 'projection_tolerance', size,
                         positive=True)
    if np.any(widths > 1):
        raise ct.ControlArgument(
            f"projection_tolerance: expected values in (0, 1], got "
            f"{_short(tolerance)}")
    return projection_bound(bound, size), widths


def create_adaptive_law(networks, ninputs, nslack=0, gamma=10.0, sigma=1e-6,
                        emod=0.0, dead_zone=0.0, bound=None,
                        projection_tolerance=None, enable_input=False,
                        freeze_input=False, compiled=None,
                        name='adaptive_law'):
    """Create the adaptive law block, whose states are the weights.

    Parameters
    ----------
    networks : ChannelNetworks
        The networks to train.
    ninputs, nslack : int
        Sizes of ``U`` and ``Us``.
    gamma : float or array_like
        Learning rate, scalar or one per channel (positive).  Parameter
        ``nac_gamma`` overrides it.
    sigma : float or array_like
        Sigma-modification (leakage) gain, scalar or one per channel
        (non-negative).  Parameter ``nac_sigma`` overrides it.
    emod : float or array_like
        e-modification gain ``mu`` (Narendra and Annaswamy), scalar or one
        per channel (non-negative): leakage in proportion to ``|e_i|``,
        which vanishes as the error does, unlike sigma's.
    dead_zone : float or array_like
        Dead zone on ``e_ai`` (non-negative): errors within it do not
        train, and larger ones train on ``sign(e) (|e| - dead_zone)``.
        Stops the drift that noise drives, at the price of a residual
        error of that size.
    bound : float or array_like, optional
        Projection bound on each channel's ``||W_i||`` (positive; None or
        inf: none).  With ``||W_i(0)|| <= bound_i`` the weights never
        leave the ball, whatever the error does (Lavretsky and Wise,
        sec. 11.4).  That holds for the exact flow: the integrator's step
        must resolve the boundary, so a bound far below what one step of
        learning moves the weights (about ``dt gamma |e| |Phi|``) makes the
        projection stiff, and the run fails.
    projection_tolerance : float or array_like, optional
        Width of the projection's boundary layer, ``eps`` in (0, 1]: the
        update starts to bend at ``||W_i|| = bound_i / sqrt(1 + eps)``.
        Default 0.1; only with `bound`.
    enable_input : bool
        Add an input ``adapt`` in [0, 1] that scales every rate: 0 freezes
        the weights, 1 learns (the "enable adaptation" port of MATLAB's
        MRAC block).
    freeze_input : bool
        Add an input ``solver_status`` (the controller's): the weights hold
        while it is non-zero, so that a failed solve, and the safe control
        applied meanwhile, teach the networks nothing.
    compiled : bool, optional
        Compute the update on the compiled kernels (numba, factors of the
        built-in families).  None (default): when it can; True: raise if
        it cannot; False: the uncompiled kernels, the same functions.
    name : str
        System name.

    Returns
    -------
    NonlinearIOSystem
        States and outputs ``W[k]`` (the flat weights, channel after
        channel, see `ChannelNetworks.split`); inputs ``x[i], xa[i], u[j],
        us[k]`` (and ``adapt`` with `enable_input`, ``solver_status`` with
        `freeze_input`).

    Examples
    --------
    >>> import numpy as np
    >>> import neuroadapt_ctrl as nac
    >>> nets = nac.ChannelNetworks([nac.KroneckerBasis(x={0: 'trig'})])
    >>> law = nac.create_adaptive_law(nets, ninputs=1, gamma=2.0, sigma=0.5)
    >>> # x = 0, xa = -1 (e_a = 1), u = 0, W = [1, 0, 0]: 2 * ([1, 0, 1] - 0.5 W)
    >>> law.dynamics(0, [1.0, 0.0, 0.0], [0.0, -1.0, 0.0])
    array([1., 0., 2.])
    """
    instance_of(networks, ChannelNetworks, 'networks')
    system_name(name)
    n = networks.nstates
    ninputs = positive_int(ninputs, 'ninputs')
    nslack = nonnegative_int(nslack, 'nslack')
    networks.check_sizes(n, ninputs, nslack)
    m, ns = ninputs, nslack
    defaults = {'nac_gamma': per_channel(gamma, 'gamma', n, positive=True),
                'nac_sigma': per_channel(sigma, 'sigma', n, nonnegative=True)}
    options = (per_channel(emod, 'emod', n, nonnegative=True),
               per_channel(dead_zone, 'dead_zone', n, nonnegative=True),
               *projection(bound, projection_tolerance, n))
    enable_input = flag(enable_input, 'enable_input')
    freeze_input = flag(freeze_input, 'freeze_input')
    layout, tables, objects = networks.kernel_data(m)
    kernels = _kernels.select(compiled, objects is not None, 'update')
    nw = networks.nweights
    ni = 2 * n + m + ns
    gains = once_per_params(_Gains(defaults, n))
    update = _WeightUpdate(name, n, nw, ni, enable_input, freeze_input,
                           gains, options, kernels, layout, tables, objects)

    return ct.nlsys(
        update, None, name=name, params=defaults,
        inputs=labels('x', n) + labels('xa', n) + labels('u', m)
        + labels('us', ns) + (['adapt'] if enable_input else [])
        + (['solver_status'] if freeze_input else []),
        states=labels('W', nw), outputs=labels('W', nw))


class _Gains:
    """``(gamma, sigma)`` from the parameters and the defaults."""

    def __init__(self, defaults, n):
        self.defaults, self.n = defaults, n

    def __call__(self, params):
        defaults, n = self.defaults, self.n
        check_nac_params(params)
        gamma = per_channel(params.get('nac_gamma', defaults['nac_gamma']),
                            'nac_gamma', n, positive=True)
        sigma = per_channel(params.get('nac_sigma', defaults['nac_sigma']),
                            'nac_sigma', n, nonnegative=True)
        return gamma, sigma


class _WeightUpdate:
    """The adaptive law's update function, the weight rates."""

    def __init__(self, name, n, nw, ni, enable_input, freeze_input, gains,
                 options, kernels, layout, tables, objects):
        # ni counts x, xa, u, us; inputs 'adapt', 'solver_status' follow
        self.name, self.nw = name, nw
        self.ni = ni + enable_input + freeze_input
        self.gains, self.options, self.kernels = gains, options, kernels
        self.layout, self.tables, self.objects = layout, tables, objects
        self.enable = ni if enable_input else None
        self.freeze = self.ni - 1 if freeze_input else None
        self.ix, self.ixa, self.iv = slice(0, n), slice(n, 2 * n), \
            slice(2 * n, ni)

    def data(self, params):
        """`weight_rates`' data."""
        gamma, sigma = self.gains(params)
        return gamma, sigma, tuple(self.options), self.tables[2]

    def __call__(self, t, W, inputs, params):
        ni, nw = self.ni, self.nw
        if inputs.shape != (ni,) or W.shape != (nw,):
            raise ct.ControlDimension(
                f"{self.name}: expected {nw} states and {ni} inputs (x, xa, "
                f"u, us{'' if self.enable is None else ', adapt'}"
                f"{'' if self.freeze is None else ', solver_status'}), got "
                f"{W.size} and {inputs.size}")
        fault = np.zeros(1)
        rates = weight_rates(
            self.kernels, self.ix.stop, self.iv.stop - self.iv.start,
            -1 if self.enable is None else self.enable,
            -1 if self.freeze is None else self.freeze, self.layout,
            _kernels.structure(self.tables), self.objects, t, W, inputs,
            self.data(params), fault)
        if fault[0]:
            raise ct.ControlArgument(
                f"{self.name}: input 'adapt' must be in [0, 1] (0 freezes "
                f"the weights, 1 learns), got {inputs[self.enable]!r} at "
                f"t = {t:g}")
        return rates


def weight_rates(kernels, n, nv, enable, freeze, layout, structure, objects,
                 t, W, inputs, data, fault):
    """The weight rates (`_kernels.law_rates`) from the inputs ``[x, xa, u,
    us, (adapt), (solver_status)]``; ``fault[0]`` set where ``adapt`` is
    outside [0, 1].

    The block's one function: the Python block calls it with its kernel
    set, the compiled loop writes it in."""
    gamma, sigma, options, param = data
    emod, dead_zone, bound, tolerance = options
    tables = (structure[0], structure[1], param, structure[2], structure[3])
    rates, valid = kernels.law_rates(
        W, inputs, n, nv, enable, freeze, gamma, sigma, emod, dead_zone,
        bound, tolerance, layout, tables, objects)
    if not valid:
        fault[0] = 1.0
    return rates
