"""The model-following controller: a static block that solves for V = [U; Us].

It imposes ``(Xa' - Xd') + K (Xa - Xd) = 0`` (paper eq. 4) on the
approximate system, which with ``G = [g0(X)  C(X)]`` and

    H = f*(Xd, Ud) - K (Xa - Xd) - (X - Xa) - f0(X)

means ``G V = H - dhat(X, V)`` (eq. 83).  The iteration lives in the output
function: python-control's `interconnect` cannot solve algebraic loops.
"""

import numpy as np
import control as ct

from ._signals import labels
from ._validation import (all_finite, choice, gain_matrix,
                          positive_float, positive_int)
from ._memo import once_per_input, once_per_params
from . import _kernels
from .model import ModelSplit
from .networks import ChannelNetworks
from .solver import (MAX_CONDITION, SOLVERS, SolveResult, SolverStatus,
                     control_target, invert_control_map, pack_outputs,
                     solve_fixed_point, solve_newton)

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
        Residual tolerance of the solve, relative to ``max(1, ||H||_inf)``.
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
        Run the fixed-point solve in the compiled kernel (needs numba, the
        ``fast`` extra, and bases of ``'trig'``/``'sin'`` factors only; not
        with `keep_residual`).  None (default): when it can; True: raise if
        it cannot; False: the numpy path.  Both give the same numbers.
    name : str
        System name.

    Returns
    -------
    NonlinearIOSystem
        Static system with inputs ``x[i], xa[i], xd[i], ud[j], W[k]`` and
        outputs ``u[j], us[k], dhat[i], solver_iterations,
        solver_residual, solver_status`` (see `SolverStatus`) and
        ``solver_rate`` (ratio of the last two step lengths, a local
        contraction estimate).

    Notes
    -----
    The solve starts from ``V0 = [Ud; 0]``.  It never raises: a failed
    solve returns its last iterate (``[Ud; 0]`` when ``G`` is singular or
    an input is not finite) with a non-zero ``solver_status``, and the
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
    if not isinstance(split, ModelSplit):
        raise ct.ControlArgument(
            f"split: expected a ModelSplit, got {split!r}")
    if not isinstance(networks, ChannelNetworks):
        raise ct.ControlArgument(
            f"networks: expected a ChannelNetworks, got {networks!r}")
    check_nominal_model(nominal_model, split)
    n, m, ns = split.nstates, split.ninputs, split.nslack
    networks.check_sizes(n, m, ns)
    if keep_residual and split.f is None:
        raise ct.ControlArgument(
            "keep_residual: needs the full known model; build the split "
            "with split_model or pass f= to ModelSplit")
    choice(solver, 'solver', SOLVERS)
    kernel_args = _kernels.kernel_args(
        networks, m, compiled, what='solve',
        applies=(solver == 'fixed-point' and not keep_residual
                 and networks.depends_on_control))
    defaults = {
        'nac_K': gain_matrix(K, 'K', n),
        'nac_tol': positive_float(tol, 'tol'),
        'nac_maxiter': positive_int(maxiter, 'maxiter'),
    }
    nominal_rhs, nominal_params = nominal_model.updfcn, nominal_model.params
    nw = networks.nweights
    iterative = networks.depends_on_control or keep_residual
    constant_G = split.G(0.0, np.zeros(n), {}) if split.G_is_constant else None
    constant_Ginv = None if constant_G is None else invert_control_map(constant_G)
    if constant_G is not None and constant_Ginv is None:
        raise ct.ControlArgument(
            f"slack: G = [g0 C] is constant and singular or badly "
            f"conditioned: {np.array2string(constant_G, precision=4)}")
    # Input layout: x, xa, xd, ud, W
    ix, ixa, ixd = slice(0, n), slice(n, 2 * n), slice(2 * n, 3 * n)
    iud, iW = slice(3 * n, 3 * n + m), slice(3 * n + m, 3 * n + m + nw)

    @once_per_params
    def parse(params):
        return dict(
            K=gain_matrix(params.get('nac_K', defaults['nac_K']), 'nac_K', n),
            tol=positive_float(params.get('nac_tol', defaults['nac_tol']),
                               'nac_tol'),
            maxiter=positive_int(
                params.get('nac_maxiter', defaults['nac_maxiter']),
                'nac_maxiter'),
            nominal={**nominal_params, **params})

    def solve(t, inputs, params):
        p = parse(params)
        x, xa, xd, ud, W = (inputs[ix], inputs[ixa], inputs[ixd],
                            inputs[iud], inputs[iW])
        V0 = np.concatenate([ud, np.zeros(ns)])
        G = split.G(t, x, params) if constant_G is None else constant_G
        fstar = _vector(nominal_rhs(t, xd, ud, p['nominal']), n,
                        'nominal_model update f*(t, xd, ud, params)')
        f0 = _vector(split.f0(t, x, params), n, 'split.f0(t, x, params)')
        H = control_target(fstar, f0, p['K'], x, xa, xd)
        Ginv = constant_Ginv if constant_G is not None else invert_control_map(G)
        if Ginv is None:
            return SolveResult(V0, np.zeros(n), 0, np.inf, SolverStatus.SINGULAR)
        folded = networks.at_state(W, x)
        if keep_residual:
            def dhat(V):
                return networks.output_folded(folded, V, m) + \
                    split.residual(t, x, V[:m], params)
        else:
            def dhat(V):
                return networks.output_folded(folded, V, m)
        if solver == 'fixed-point' or not iterative:
            return solve_fixed_point(Ginv, G, H, dhat, V0, p['tol'],
                                     p['maxiter'], iterative=iterative)

        def jacobian(V):
            jac = networks.jacobian_folded(folded, V, m)
            if keep_residual:
                jac[:, :m] += residual_jacobian(t, x, V[:m], params)
            return jac
        return solve_newton(G, H, dhat, jacobian, V0, p['tol'], p['maxiter'])

    def residual_jacobian(t, x, u, params, step=1e-6):
        # central differences: the residual is the user's f, no derivative
        return np.column_stack([
            (split.residual(t, x, u + h, params)
             - split.residual(t, x, u - h, params)) / (2 * step)
            for h in step * np.eye(m)])

    def numpy_outputs(t, u, params):
        V, d, iterations, residual, status, rate = solve(t, u, params)
        # dhat output: the network estimate only, without the residual
        if keep_residual and status <= SolverStatus.NOT_CONVERGED:
            d = d - split.residual(t, u[ix], V[:m], params)
        return pack_outputs(V, d, iterations, residual, status, rate)

    Ginv_arg = NO_INVERSE if constant_G is None else constant_Ginv

    def compiled_outputs(t, u, params):
        # H, the network output and the solve in one compiled call
        p = parse(params)
        x = u[ix]
        fstar = _vector(nominal_rhs(t, u[ixd], u[iud], p['nominal']), n,
                        'nominal_model update f*(t, xd, ud, params)')
        f0 = _vector(split.f0(t, x, params), n, 'split.f0(t, x, params)')
        G = constant_G if constant_G is not None else \
            np.asarray(split.G(t, x, params), dtype=float)
        return _kernels.solve(u, fstar, f0, G, Ginv_arg, p['K'], p['tol'],
                              p['maxiter'], MAX_CONDITION, m, *kernel_args)

    outputs_of = numpy_outputs if kernel_args is None else compiled_outputs

    @once_per_input     # interconnect asks several times per step
    def output(t, x, u, params):
        u = np.asarray(u, dtype=float)
        if not all_finite(u):
            V0 = np.concatenate([u[iud], np.zeros(ns)])
            return pack_outputs(V0, np.zeros(n), 0, np.inf,
                                SolverStatus.NONFINITE, 0.0)
        return outputs_of(t, u, params)

    return ct.nlsys(
        None, output, name=name, params=defaults,
        inputs=labels('x', n) + labels('xa', n) + labels('xd', n)
        + labels('ud', m) + labels('W', nw),
        outputs=labels('u', m) + labels('us', ns) + labels('dhat', n)
        + DIAGNOSTIC_OUTPUTS)
