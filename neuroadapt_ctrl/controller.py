"""The model-following controller: a static block that solves for V = [U; Us].

It imposes ``(Xa' - Xd') + K (Xa - Xd) = 0`` (paper eq. 4) on the
approximate system, which with ``G = [g0(X)  C(X)]`` and

    H = f*(Xd, Ud) - K (Xa - Xd) - (X - Xa) - f0(X)

means ``G V = H - dhat(X, V)`` (eq. 83).  The iteration lives in the output
function: python-control's `interconnect` cannot solve algebraic loops.
"""

import warnings

import numpy as np
import control as ct

from ._signals import labels, static_system
from ._validation import (all_finite, as_finite_array, check_block_params,
                          check_nac_params, choice, flag, gain_matrix, instance_of,
                          positive_float, positive_int, relative_tolerance,
                          system_name)
from ._validation import check_flat_params
from ._memo import once_per_input, once_per_params
from . import _kernels
from .model import ModelSplit
from .networks import ChannelNetworks
from .allocation import Allocation, LinearProgramAllocator, parse_allocation
from .solver import MAX_CONDITION, SOLVERS

__all__ = ['create_model_following_controller', 'DIAGNOSTIC_OUTPUTS']

NO_INVERSE = np.zeros((0, 0))   # tells the kernel to invert G itself

#: Diagnostic outputs of the model-following controller, after u, us, dhat
DIAGNOSTIC_OUTPUTS = ['solver_iterations', 'solver_residual', 'solver_status',
                      'solver_rate']


def _vector(value, size, what):
    """`value` as a float vector of `size` entries, or a clear error."""
    try:
        return np.asarray(value, dtype=float).reshape(size)
    except (TypeError, ValueError):
        raise ct.ControlDimension(
            f"{what}: expected {size} values, got shape "
            f"{np.shape(value)}") from None


def check_nominal_model(nominal_model, split):
    """The nominal model must be a state-output system of the split's sizes."""
    if not isinstance(nominal_model, ct.NonlinearIOSystem) \
            or not nominal_model.isctime():
        raise ct.ControlArgument(
            f"nominal_model: expected a continuous-time NonlinearIOSystem, "
            f"got {nominal_model!r}")
    if (nominal_model.nstates, nominal_model.ninputs) != \
            (split.nstates, split.ninputs):
        raise ct.ControlDimension(
            f"nominal_model: expected {split.nstates} states and "
            f"{split.ninputs} inputs, got {nominal_model.nstates} states and "
            f"{nominal_model.ninputs} inputs")


def create_model_following_controller(
        nominal_model, split, networks, K=1.0, tol=1e-10, maxiter=100,
        solver='fixed-point', keep_residual=False, compiled=None,
        allocation=None, fallback=True, Ka=1.0, safe_gain=None,
        name='controller'):
    """Create the model-following controller block.

    Parameters
    ----------
    nominal_model : NonlinearIOSystem
        The nominal model ``Xd' = f*(Xd, Ud)``; its update function gives
        ``f*`` (with its own `params` as defaults).
    split : ModelSplit
        The known model ``f0, g0`` and slack matrix ``C``.
    networks : ChannelNetworks
        The networks whose weights arrive on the ``W[k]`` inputs.
    K : float, array_like
        Positive definite gain (scalar, diagonal or matrix), usually
        ``diag(1/tau_i)``.  Parameter ``nac_K`` overrides it.
    tol : float
        Residual tolerance of the solve, relative to the size of the
        equation's terms, ``max(||G V||, ||dhat||, ||H||)`` (inf-norms).
        Parameter ``nac_tol`` overrides it.
    maxiter : int
        Iteration limit.  Parameter ``nac_maxiter`` overrides it.
    solver : {'fixed-point', 'newton'}
        Fixed-point iteration (paper eq. 84) or Newton-Raphson with the
        analytic Jacobian of the basis (and a finite-difference one of the
        known residual).  Both start from ``V0 = [Ud; 0]``.
    keep_residual : bool
        Keep the known non-affine remainder ``f(X,U) - f0 - g0 U`` in the
        solve (it must match the approximate system's option).
    compiled : bool, optional
        Run the solve on the compiled kernels (needs numba, the ``fast``
        extra, factors of the built-in families, no `keep_residual` and no
        ``'lp'`` allocation).
        None (default): when it can; True: raise if it cannot; False: the
        uncompiled kernels, the same functions run by Python.
    allocation : None, str, array_like or dict
        For an over-actuated split (more controls than states, ``G = g0``
        wide), how the fixed point allocates ``G V = H - dhat``:
        ``'min-norm'`` (``V <- G^+ (H - dhat)``, the right pseudo-inverse),
        a vector of per-input weights ``w`` (weighted minimum norm,
        minimising ``sum_j w_j u_j^2``), ``'lp'`` (Bodson's mixed linear
        program with bounds, see `allocate_lp`), or a dict with keys
        ``method``, ``weights`` and, for ``'lp'``, ``eps`` and ``bounds``
        (``(lower, upper)`` or ``bounds(t, x, params)``; default none).
        Must be None (the default) for square and slack designs, and given
        when over-actuated.  See the module `neuroadapt_ctrl.allocation`.
    fallback : bool
        On a failed solve (iteration limit, singular ``G``), output the
        safe control instead of the last iterate: the nominal controller's
        law at the plant's state, ``U = Ud + D (X - Xd)``, slack controls
        zero (see `safe_gain`); no network, no approximate state.
        ``solver_status`` still reports the failure; the adaptive law
        freezes the weights on it.
    safe_gain : array_like, shape (m, n), optional
        ``D``: the nominal controller's output's derivative in the nominal
        model's state (``-K`` for python-control's state feedback, for
        which the safe control is exactly what the nominal controller
        alone applies to the plant).  Default zero (``U = Ud``);
        `create_adaptive_loop` takes it from the nominal controller.
    Ka : float
        The gain of ``X - Xa`` in the approximate system (positive; the
        paper's is 1): the rate at which ``Xa`` is pulled onto ``X``, in
        the model's unit of time.  It must match the approximate system's.
    name : str
        System name.

    Returns
    -------
    NonlinearIOSystem
        Static system with inputs ``x[i], xa[i], xn[i], un[j], W[k]`` and
        outputs ``u[j], us[k], dhat[i], solver_iterations,
        solver_residual, solver_status`` (see `SolverStatus`) and
        ``solver_rate`` (ratio of the last two step lengths, a local
        contraction estimate).

    Notes
    -----
    The solve starts from ``V0 = [Ud; 0]``.  It never raises: a failed
    solve returns the safe control (see `fallback`; without it the last
    iterate, ``[Ud; 0]`` when ``G`` is singular) and ``[Ud; 0]`` when an
    input is not finite, with a non-zero ``solver_status``, and the
    approximate system, which sees only consistent inputs, applies the
    failure policy.  Outputs are always finite: a non-finite value is
    reported as the largest float (``solver_residual`` of a solve that
    evaluated no iterate) or, in the controls, with status ``NONFINITE``.
    A solve for the same time, inputs and parameters as the previous call
    is returned from a one-entry cache, since `interconnect` evaluates
    outputs several times per step; the array returned is the cached one,
    read-only (copy it to modify it).

    Examples
    --------
    A square, affine scalar system ``x' = u`` with nominal ``xd' = ud``:

    >>> import numpy as np
    >>> import control as ct
    >>> import neuroadapt_ctrl as nac
    >>> nominal = ct.nlsys(lambda t, x, u, p: u, None, states=1, inputs=1)
    >>> split = nac.ModelSplit(lambda t, x, p: np.zeros(1), [[1.0]], 1, 1)
    >>> nets = nac.ChannelNetworks([nac.KroneckerBasis(x={0: 'sin'})])
    >>> ctrl = nac.create_model_following_controller(nominal, split, nets, K=2)
    >>> # x = 0.5, xa = 0.4, xd = 0, ud = 1, W = 0: u = 1 - 2*0.4 - 0.1
    >>> ctrl.output(0, [], [0.5, 0.4, 0.0, 1.0, 0.0, 0.0])[:1].round(12)
    array([0.1])
    """
    instance_of(split, ModelSplit, 'split')
    instance_of(networks, ChannelNetworks, 'networks')
    check_nominal_model(nominal_model, split)
    system_name(name)
    n, m, ns = split.nstates, split.ninputs, split.nslack
    networks.check_sizes(n, m, ns)
    if flag(keep_residual, 'keep_residual') and split.f is None:
        raise ct.ControlArgument(
            "keep_residual: needs the full known model; build the split "
            "with split_model or pass f= to ModelSplit")
    choice(solver, 'solver', SOLVERS)
    allocation = parse_allocation(allocation, n, m) \
        if not isinstance(allocation, Allocation) else allocation
    if allocation is not None and solver == 'newton':
        raise ct.ControlArgument(
            f"solver: 'newton' needs a square G; the system has {m} controls "
            f"for {n} states (over-actuated): use solver='fixed-point' with "
            f"the allocation")
    lp = None if allocation is None or allocation.linear else \
        LinearProgramAllocator(allocation, n, m)
    winv = np.ones(m) if allocation is None else 1.0 / allocation.weights
    layout, tables, objects = networks.kernel_data(m)
    if lp is not None and compiled:
        raise ct.ControlArgument(
            "compiled: the 'lp' allocation runs scipy's linprog, on the "
            "uncompiled kernels; use compiled=None or False, or a linear "
            "allocation ('min-norm' or weights)")
    kernels = _kernels.select(compiled, objects is not None or keep_residual
                              or lp is not None, 'solve')
    iterative = networks.depends_on_control or keep_residual
    defaults = {
        'nac_K': gain_matrix(K, 'K', n),
        'nac_tol': relative_tolerance(tol, 'tol'),
        'nac_maxiter': positive_int(maxiter, 'maxiter'),
    }
    nominal_rhs, nominal_params = nominal_model.updfcn, nominal_model.params
    nw = networks.nweights
    ni = 3 * n + m + nw
    newton = _kernels.newton_flag(solver == 'newton')
    constant_G = split.G(0.0, np.zeros(n), {}) if split.G_is_constant else None
    Ginv = NO_INVERSE
    if constant_G is not None and lp is None:
        Ginv = _kernels.allocation_map(np.ascontiguousarray(constant_G),
                                       winv, MAX_CONDITION)
        if Ginv.size == 0:
            raise ct.ControlArgument(
                f"g0: the control map is constant and has not full row "
                f"rank (or G W^-1 G^T is badly conditioned): "
                f"{np.array2string(constant_G, precision=4)}"
                if split.overactuated else
                f"slack: G = [g0 C] is constant and singular or badly "
                f"conditioned: {np.array2string(constant_G, precision=4)}")
    parse = once_per_params(_Parameters(defaults, n, iterative, nominal_params))
    if safe_gain is None:
        safe_gain = np.zeros((m, n))
    else:
        # finite first: a NaN (scalar or not) is no wrong shape
        safe_gain = as_finite_array(safe_gain, 'safe_gain')
        if safe_gain.shape != (m, n):
            raise ct.ControlDimension(
                f"safe_gain: expected shape {(m, n)}, D of the safe "
                f"control: one row per control, one column per state (a "
                f"scalar or a vector is not broadcast), got shape "
                f"{safe_gain.shape}")
    output = once_per_input(_Solve(   # interconnect asks several times per step
        name, n, m, ns, ni, nominal_rhs, split, constant_G, Ginv, winv, lp,
        newton, flag(fallback, 'fallback'), positive_float(Ka, 'Ka'),
        np.ascontiguousarray(safe_gain, dtype=float), keep_residual, kernels,
        layout, tables, objects, parse))

    return static_system(
        output, name=name, params=defaults,
        inputs=labels('x', n) + labels('xa', n) + labels('xn', n)
        + labels('un', m) + labels('W', nw),
        outputs=labels('u', m) + labels('us', ns) + labels('dhat', n)
        + DIAGNOSTIC_OUTPUTS)


class _Parameters:
    """The controller's parameters, checked, with the defaults filled in."""

    def __init__(self, defaults, n, iterative, nominal_params):
        self.defaults, self.n, self.iterative = defaults, n, iterative
        self.nominal_params = nominal_params
        self.blocks = None      # inside a loop: its blocks
        self.dotted = {}        # inside a loop: '<param>' -> its block keys
        self.readers = None     # inside a loop: what may read a flat key

    def __call__(self, params):
        defaults, n = self.defaults, self.n
        check_nac_params(params)
        if self.blocks is not None:
            check_block_params(params, self.blocks)
            check_flat_params(params, self.blocks, self.dotted, self.readers)
            for key in params:
                if key in self.dotted:      # once per simulation, here
                    keyed = ' and '.join(repr(k) for k in self.dotted[key])
                    warnings.warn(
                        f"params: {key!r} reaches no block as given: inside "
                        f"the loop it is keyed {keyed} ('<block "
                        f"name>.<parameter>')", UserWarning, stacklevel=2)
        # checked where an affine solve does not iterate too: a bad value
        # is the user's mistake whichever solve reads it
        maxiter = positive_int(
            params.get('nac_maxiter', defaults['nac_maxiter']), 'nac_maxiter')
        return dict(
            K=gain_matrix(params.get('nac_K', defaults['nac_K']), 'nac_K', n),
            tol=relative_tolerance(params.get('nac_tol', defaults['nac_tol']),
                                   'nac_tol'),
            maxiter=maxiter if self.iterative else 1,
            nominal={**self.nominal_params, **params})


class _Solve:
    """The controller's output function: the solve of ``G V = H - dhat``."""

    def __init__(self, name, n, m, ns, ni, nominal_rhs, split, constant_G,
                 Ginv, winv, lp, newton, fallback, Ka, safe_gain,
                 keep_residual, kernels, layout, tables, objects, parse):
        self.name, self.n, self.m, self.ns, self.ni = name, n, m, ns, ni
        self.fallback, self.Ka, self.safe_gain = fallback, Ka, safe_gain
        self.nominal_rhs, self.split = nominal_rhs, split
        self.constant_G, self.Ginv, self.newton = constant_G, Ginv, newton
        self.winv, self.lp = winv, lp
        self.keep_residual, self.kernels = keep_residual, kernels
        self.layout, self.tables, self.objects = layout, tables, objects
        self.parse = parse
        # Input layout: x, xa, xn, un, W
        self.ix, self.ixn = slice(0, n), slice(2 * n, 3 * n)
        self.iun = slice(3 * n, 3 * n + m)

    def data(self, params, model=None, drift=None, control_map=None):
        """`solve_outputs`'s data: the parameters of the functions it calls
        (`params` itself, or packed by `model`, `drift` and `control_map`
        for the compiled loop's) and the solve's own."""
        p = self.parse(params)
        n, m, ns = self.n, self.m, self.ns
        return (model(p['nominal']) if model else p['nominal'],
                drift(params) if drift else params,
                control_map(params) if control_map else params, p['K'],
                float(p['tol']), int(p['maxiter']), self.Ginv, self.winv,
                (int(n), int(m), int(m + ns), self.newton), self.fallback,
                self.Ka, self.safe_gain, self.tables[2])

    # the functions the solve calls, their results checked (the compiled
    # loop's are typed by numba)
    def model(self, t, xn, un, params):
        return _vector(self.nominal_rhs(t, xn, un, params), self.n,
                       'nominal_model update f*(t, xn, un, params)')

    def drift(self, t, x, params):
        return _vector(self.split.f0(t, x, params), self.n,
                       'split.f0(t, x, params)')

    def control_map(self, t, x, params):
        return self.constant_G if self.constant_G is not None \
            else self.split.G(t, x, params)

    def __call__(self, t, x, u, params):
        u = np.asarray(u, dtype=float)
        if u.shape != (self.ni,):
            raise ct.ControlDimension(
                f"{self.name}: expected {self.ni} input values (x, xa, xn, "
                f"un, W), got shape {u.shape}")
        x = u[self.ix]
        known = _KnownResidual(self.split, t, x, params) \
            if self.keep_residual and all_finite(u) else None
        allocator = None
        if self.lp is not None and all_finite(u):
            allocator = self.lp.at(t, x, np.asarray(
                self.control_map(t, x, params), dtype=float), params)
        return solve_outputs(
            self.kernels, self.model, self.drift, self.control_map, self.n,
            self.layout, _kernels.structure(self.tables), self.objects, known,
            allocator, t, None, u, self.data(params))


def solve_outputs(kernels, model, drift, control_map, n, layout, structure,
                  objects, known, allocator, t, _, u, data):
    """The controller's outputs from its inputs ``u = [x, xa, xn, un, W]``:
    the solve (`_kernels.solve`) of ``f*(Xn, Un)``, ``f0(X)`` and
    ``G(X)``, or no solve where an input is not finite.

    The block's one function: the Python block calls it with its own
    functions and kernel set, the compiled loop writes them in."""
    pf, p0, pG, K, tol, maxiter, Ginv, winv, shape, fallback, Ka, \
        safe_gain, param = data
    _, m, nv, newton = shape
    if not kernels.finite(u):
        return kernels.unsolved(u, n, m, nv)
    x = u[:n]
    fstar = model(t, u[2 * n:3 * n], u[3 * n:3 * n + m], pf)
    tables = (structure[0], structure[1], param, structure[2], structure[3])
    return kernels.solve(u, fstar, drift(t, x, p0), control_map(t, x, pG),
                         Ginv, winv, K, Ka, tol, maxiter, newton, fallback,
                         safe_gain, MAX_CONDITION, m, layout, tables, objects,
                         known, allocator)


class _KnownResidual:
    """The known non-affine remainder ``f(X, U) - f0 - g0 U`` in the solve."""

    def __init__(self, split, t, x, params, step=1e-6):
        self.split, self.t, self.x, self.params = split, t, x, params
        self.step = step

    def value(self, V):
        m = self.split.ninputs
        return self.split.residual(self.t, self.x, V[:m], self.params)

    def jacobian(self, V):
        # central differences: the residual is the user's f, no derivative
        m, n = self.split.ninputs, self.split.nstates
        jac = np.zeros((n, V.size))
        for j in range(m):
            h = np.zeros(V.size)
            h[j] = self.step
            jac[:, j] = (self.value(V + h) - self.value(V - h)) / (2 * self.step)
        return jac
