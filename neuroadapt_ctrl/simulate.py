"""Simulation without python-control's per-evaluation cost.

`ct.input_output_response` costs about 40 to 60 us per right-hand-side
evaluation whatever the system does (its input interpolation alone about
24 us, most of it ``np.clip`` on a scalar), and an `InterconnectedSystem`
adds settling passes.  `simulate` takes the same arguments and returns the
same `TimeResponseData`, fuses an interconnection (`fuse`), and integrates
its right-hand side directly: the fixed-step `RK4` stepped by its own
`OdeSolver` code, or any `scipy.integrate.solve_ivp` method.
"""

import inspect
import warnings

import numpy as np
import scipy.integrate
from scipy.integrate import OdeSolver
import control as ct
from control.timeresp import TimeResponseData, TimeResponseList

from ._validation import (_short, all_finite, as_finite_array,
                          check_block_params, flag, known_keys,
                          positive_float, time_points)
from .compiled import compiled_rates
from .fused import FusedSystem, fuse
from .drivers import interpolate
from .integrators import DEFAULT_STEP, RK4, RK4_STABILITY, fastest_rate
from .solver import ControlSolveError

__all__ = ['simulate']

#: solve_ivp's own methods (any OdeSolver subclass is accepted too)
ADAPTIVE_METHODS = ('RK23', 'RK45', 'DOP853', 'Radau', 'BDF', 'LSODA')

#: python-control's names for simulate's arguments (``timepts`` for ``T``)
ALIASES = {'timepts': 'T', 'inputs': 'U', 'initial_state': 'X0',
           'return_x': 'return_states', 't_eval': 'evaluation_times',
           'solve_ivp_method': 'method'}

#: solve_ivp options simulate passes on for an adaptive method
SOLVE_IVP_OPTIONS = ('rtol', 'atol', 'first_step', 'max_step', 'min_step',
                     'jac', 'jac_sparsity', 'lband', 'uband')

_DEFAULTS = dict(T=None, U=0.0, X0=0.0, method='RK4', return_states=False,
                 evaluation_times='T')


def simulate(sys, T=None, U=0.0, X0=0.0, params=None, method='RK4', step=None,
             rtol=1e-3, atol=1e-6, *, evaluation_times='T',
             return_states=False, squeeze=None, transpose=False,
             ignore_errors=False, solve_ivp_kwargs=None, compiled=None,
             **aliases):
    """Simulate a system as `ct.input_output_response` does, faster.

    A drop-in for ``ct.input_output_response(sys, T, U, X0, params=params,
    solve_ivp_method=..., solve_ivp_kwargs=...)``: the same arguments, the
    same input handling and the same `TimeResponseData`.  An
    `InterconnectedSystem` (``loop.sys``) is fused first (`fuse`); a
    `FusedSystem` or any other `NonlinearIOSystem` runs as it is.  The
    right-hand side is integrated directly, without python-control's cost
    per evaluation.

    Parameters
    ----------
    sys : NonlinearIOSystem or list of NonlinearIOSystem
        A continuous-time system: ``loop.sys``, a fused loop or any
        `NonlinearIOSystem`; or a sampled one (``create_adaptive_loop(...,
        dt=h)``), stepped as python-control steps it, on `T` a grid of its
        period (its outputs and next state at each time; `method`, `step`
        and the tolerances do not apply).  A list gives a
        `TimeResponseList`, one response per system.
    T : array_like
        Strictly increasing times at which `U` is given (at least two); the
        response is evaluated at these times.
    U : array_like or float, optional
        Inputs at the times `T`, shape ``(ninputs, len(T))`` (or
        ``(len(T),)`` for one input), a scalar for a constant input, or a
        list of parts each broadcast along `T`, as python-control reads it.
        Between the times of `T` the input is linearly interpolated, as
        `ct.input_output_response` does.  Default 0.
    X0 : array_like or float, optional
        Initial state: ``sys.nstates`` values (a list of parts is stacked),
        or a scalar for every state.  Default 0.  A vector of the wrong
        length is an error, never padded.
    params : dict, optional
        Parameter values handed to the blocks, as for
        `ct.input_output_response`.
    method : str or OdeSolver subclass, optional
        ``'RK4'`` (default; the same as `RK4`): the paper's fixed-step
        fourth-order Runge-Kutta, results equal to
        ``ct.input_output_response(..., solve_ivp_method=nac.RK4,
        solve_ivp_kwargs={'step': step})``.  Any `scipy.integrate.solve_ivp`
        method (``'RK45'``, ``'DOP853'``, ``'LSODA'``, ...) or `OdeSolver`
        subclass: adaptive steps, with solve_ivp's meaning of `rtol` and
        `atol`.
    step : float, optional
        RK4's step; default the system's ``design_step`` where `augment`
        set one (``loop.design.step``, from the loop's rates), else 0.01,
        the paper's.
    rtol, atol : float, optional
        Relative and absolute tolerances of an adaptive method (`atol` may
        be one value per state); RK4 ignores them, with scipy's warning.
    evaluation_times : array_like or 'T', optional
        Times at which to evaluate the response, within ``[T[0], T[-1]]``;
        default `T`.
    return_states, squeeze, transpose
        As for `ct.input_output_response`.
    ignore_errors : bool, optional
        If True, a failed integration returns the response up to the failure
        with ``success`` False and the ``message``, instead of raising
        `RuntimeError`.
    solve_ivp_kwargs : dict, optional
        Options for `solve_ivp` (``max_step``, ``first_step``, ``rtol``, ...)
        with an adaptive method, or ``{'step': ...}`` with RK4, as
        python-control takes them.
    compiled : bool, optional
        Run the loop compiled whole (numba; see `neuroadapt_ctrl.compiled`
        and the guide's "Compiled simulation"): None (default), where every
        block has a compiled form, and otherwise the Python path with a
        `CompiledPathWarning` naming the block that has none; True, raise
        where it cannot (a lone block, not an interconnection, runs
        compiled as a loop of one); False, the Python path.  With RK4 the steps, the
        interpolation and the outputs are compiled too; with an adaptive
        method, the right-hand side.
    **aliases
        python-control's names: ``timepts``, ``inputs``, ``initial_state``,
        ``return_x``, ``t_eval``, ``solve_ivp_method``.

    Returns
    -------
    TimeResponseData
        As `ct.input_output_response` returns it: ``time``, ``outputs``,
        ``states``, ``inputs``, the signal labels, ``params``, ``success``
        and ``message``.

    Raises
    ------
    ControlArgument, ControlDimension
        A bad argument, named.
    RuntimeError
        The integration failed (RK4: a non-finite state, the loop diverged),
        as `ct.input_output_response` raises it; with an adaptive method a
        non-finite derivative raises, even with `ignore_errors` (scipy's
        step control would scale the step by NaN for ever).  Errors from
        the blocks (`ControlSolveError`, ...) propagate (after a fixed
        step longer than the default, a `ControlSolveError` also names the
        step as a likely cause).

    Notes
    -----
    With RK4 each step is taken by `RK4`'s own stepping code and the
    response is sampled as `solve_ivp` samples it (the state at a step end,
    `RK4`'s Hermite interpolation between), so the results are those of
    python-control with ``solve_ivp_method=nac.RK4``.  The outputs at a time
    of `T` that is a step end are the ones the right-hand side evaluated
    there (the blocks are functions of their arguments), which saves one
    evaluation per sample.

    Examples
    --------
    The Van der Pol loop, one second, against python-control:

    >>> import numpy as np
    >>> import control as ct
    >>> import neuroadapt_ctrl as nac
    >>> from neuroadapt_ctrl.systems import van_der_pol
    >>> ex = van_der_pol.paper_example()
    >>> T = np.arange(0, 1.0 + 1e-9, 0.01)
    >>> resp = nac.simulate(ex.adaptive.sys, T, 0, ex.adaptive.X0, step=0.01)
    >>> ref = ct.input_output_response(
    ...     ex.adaptive.sys, T, 0, ex.adaptive.X0, solve_ivp_method=nac.RK4,
    ...     solve_ivp_kwargs={'step': 0.01})
    >>> resp.outputs.shape == ref.outputs.shape, resp.output_labels == ref.output_labels
    (True, True)
    >>> bool(np.abs(resp.states - ref.states).max() < 1e-9)
    True
    """
    given = dict(T=T, U=U, X0=X0, method=method, return_states=return_states,
                 evaluation_times=evaluation_times)
    for alias, name in ALIASES.items():
        if alias in aliases:
            if given[name] is not _DEFAULTS[name] and not (
                    name == 'T' and given[name] is None):
                raise TypeError(
                    f"simulate() got {name} twice (as {name} and {alias})")
            given[name] = aliases.pop(alias)
    if aliases:
        raise TypeError(f"simulate() got an unexpected keyword argument "
                        f"{next(iter(aliases))!r}")
    T, U, X0, method = given['T'], given['U'], given['X0'], given['method']
    return_states = flag(given['return_states'], 'return_states')
    evaluation_times = given['evaluation_times']

    if isinstance(sys, (list, tuple)):
        return TimeResponseList([simulate(
            each, T, U, X0, params, method, step, rtol, atol,
            evaluation_times=evaluation_times, return_states=return_states,
            squeeze=squeeze, transpose=transpose, ignore_errors=ignore_errors,
            solve_ivp_kwargs=solve_ivp_kwargs, compiled=compiled)
            for each in sys])
    if not isinstance(sys, ct.NonlinearIOSystem) or not (
            sys.isctime() or sys.isdtime(strict=True)):
        raise ct.ControlArgument(
            f"sys: expected a NonlinearIOSystem (loop.sys, a fused loop), "
            f"got {_short(sys)}")
    run = sys
    if compiled is not None and not isinstance(compiled, (bool, np.bool_)):
        raise ct.ControlArgument(
            f"compiled: expected None, True or False, got {compiled!r}")
    if isinstance(params, dict) and isinstance(sys, ct.InterconnectedSystem):
        # a '<block>.<param>' key of no block (a nominal case's 'plant.mm')
        # changes nothing: named here, as the adaptive loop names it
        check_block_params(params, sys.syslist)
    if isinstance(sys, ct.InterconnectedSystem) and not isinstance(
            sys, FusedSystem):
        run = fuse(sys, compiled=compiled)
    elif compiled and not isinstance(sys, FusedSystem):
        # a lone block, compiled as a loop of one (or refused, named)
        run = fuse(ct.interconnect(
            [sys], inplist=list(sys.input_labels),
            outlist=list(sys.output_labels), inputs=list(sys.input_labels),
            outputs=list(sys.output_labels), name=sys.name),
            compiled=True)

    if T is None:
        raise TypeError("simulate() missing the time points T")
    T = time_points(T, 'T')
    U = _inputs(U, T, sys.ninputs)
    X0 = _initial_state(X0, sys.nstates)
    t_eval = T if isinstance(evaluation_times, str) and \
        evaluation_times == 'T' else _evaluation_times(evaluation_times, T)
    if params is not None and not isinstance(params, dict):
        raise ct.ControlArgument(
            f"params: expected a dict of parameter values, got {_short(params)}")
    ignore_errors = flag(ignore_errors, 'ignore_errors')
    transpose = flag(transpose, 'transpose')
    if sys.isdtime(strict=True):
        # a sampled loop steps at its period; its integrators are its own
        for value, default, name in (
                (method, 'RK4', 'method'), (step, None, 'step'),
                (rtol, 1e-3, 'rtol'), (atol, 1e-6, 'atol'),
                (solve_ivp_kwargs, None, 'solve_ivp_kwargs')):
            if value is not default and value != default:
                raise ct.ControlArgument(
                    f"{name}: a discrete-time system (dt = {sys.dt:g}) is "
                    f"stepped at its period, not integrated; its continuous "
                    f"blocks take their substeps when it is built "
                    f"(create_adaptive_loop(..., substeps=))")
    options = _options(method, step, rtol, atol, solve_ivp_kwargs, sys.nstates)
    chosen = step is not None or 'step' in (solve_ivp_kwargs or {})
    if options is None:
        if step is None and 'step' not in (solve_ivp_kwargs or {}) and \
                getattr(sys, 'design_step', None) is not None:
            # the step nac.augment chose for the loop's rates
            step = min(float(sys.design_step), T[-1] - T[0])
        step = _step(step, solve_ivp_kwargs, T)

    if sys.isdtime(strict=True):
        return _sampled(run, sys, T, U, X0, t_eval, params, compiled,
                        return_states, squeeze, transpose)
    inputs = _Interpolation(T, U)
    run._update_params(params)
    if not isinstance(run, FusedSystem) and sys.nstates:
        _check_update(run, T[0], X0, inputs(T[0]))
    rhs = _RightHandSide(run, inputs, python=compiled is False,
                         finite=options is not None)
    if sys.nstates == 0:
        u = np.array([inputs(t) for t in t_eval]).T.reshape(U.shape[0], -1)
        y = _sample_outputs(rhs, sys, t_eval, np.zeros((0, t_eval.size)))
        return TimeResponseData(
            t_eval, y, None, u, issiso=sys.issiso(),
            output_labels=sys.output_labels, input_labels=sys.input_labels,
            title="Input/output response for " + sys.name, sysname=sys.name,
            transpose=transpose, return_x=return_states, squeeze=squeeze)

    if options is None and chosen:
        # a step of the user's past RK4's stability at the start diverges
        # on its own, and a short run ends on huge finite states, no error
        rate = fastest_rate(rhs, T[0], X0)
        if step * rate > RK4_STABILITY:
            raise ct.ControlArgument(
                f"step: RK4 with a fixed step={step:g}, and the loop's "
                f"fastest rate at the start is {rate:.3g} (the largest "
                f"|eigenvalue| of its Jacobian), so step x rate = "
                f"{step * rate:.3g} is past RK4's stability limit "
                f"{RK4_STABILITY:g}: the integration itself diverges; try a "
                f"smaller step, at most {RK4_STABILITY / rate:.3g}")

    known, fast = {}, None
    if isinstance(run, FusedSystem):
        fast = compiled_rates(run, compiled, notice='simulate')
    y = None
    try:
        if (options is None or _dopri_options(options)) and \
                fast is not None and fast.check(T[0], X0, inputs(T[0]),
                                                compiled):
            result = _compiled_run(fast, run, T, U, X0, t_eval, step,
                                   options, inputs)
            if result is not None:
                times, states, y, message = result
                _first_failure(run, sys, times, states, y, inputs)
        if y is None and options is None:
            times, states, known, message = _rk4(rhs, T[0], X0, T[-1], step,
                                                 t_eval)
    except ControlSolveError as exc:
        h = DEFAULT_STEP if step is None else float(step)
        rate = fastest_rate(rhs, T[0], X0) if options is None else np.nan
        if h * rate > RK4_STABILITY:
            # the fixed step is the cause, not what the solve names
            raise ControlSolveError(
                f"{exc} (simulate: RK4 ran with a fixed step={h:g}, and the "
                f"loop's fastest rate at the start is {rate:.3g} (the "
                f"largest |eigenvalue| of its Jacobian), so step x rate = "
                f"{h * rate:.3g} is past RK4's stability limit "
                f"{RK4_STABILITY:g}: the integration itself diverges; try a "
                f"smaller step, at most {RK4_STABILITY / rate:.3g})") from exc
        raise
    if y is not None or options is None:
        pass
    else:
        soln = scipy.integrate.solve_ivp(
            rhs, (T[0], T[-1]), X0, t_eval=t_eval, **options)
        times, states = np.asarray(soln.t, dtype=float), np.asarray(soln.y)
        message = None if soln.success else soln.message
    if message is not None:
        message = "solve_ivp failed: " + message
        if not ignore_errors:
            raise RuntimeError(message)
    states = states.reshape(sys.nstates, times.size)
    u = np.array([inputs(t) for t in times]).T.reshape(
        U.shape[0], times.size) if U.shape[0] else np.zeros((0, times.size))
    if y is None:
        y = _sample_outputs(rhs, sys, times, states, known)
    return TimeResponseData(
        times, y, states, u, params=params, issiso=sys.issiso(),
        output_labels=sys.output_labels, input_labels=sys.input_labels,
        state_labels=sys.state_labels, sysname=sys.name,
        title="Input/output response for " + sys.name,
        transpose=transpose, return_x=return_states, squeeze=squeeze,
        success=message is None, message=message)


def _sampled(run, sys, T, U, X0, t_eval, params, compiled, return_states,
             squeeze, transpose):
    """A sampled system as python-control steps it (its outputs and next
    state at each time of `T`, a grid of its period): the fused loop's
    compiled driver (`drivers.run_sampled`) where it has one, else its
    plan, else the system's own functions."""
    if t_eval is not T:
        raise ct.ControlArgument(
            "evaluation_times: a sampled system is evaluated at the times T "
            "(multiples of its period); leave evaluation_times='T'")
    if T.size > 1 and (not np.allclose(np.diff(T), T[1] - T[0]) or (
            sys.dt is not True and not np.isclose(T[1] - T[0], sys.dt))):
        raise ct.ControlArgument(
            f"T: a sampled system (dt = {sys.dt}) steps on a grid of its "
            f"period; expected T equally spaced by {sys.dt}, got steps from "
            f"{np.diff(T).min():.6g} to {np.diff(T).max():.6g}")
    run._update_params(params)
    states = outputs = None
    fast = compiled_rates(run, compiled, notice='simulate') if isinstance(
        run, FusedSystem) and sys.nstates else None
    if fast is not None and fast.check(T[0], X0, U[:, 0], compiled):
        fault = np.zeros(1)
        found, y, count, code, t, x = fast.loop.run_sampled(
            T, np.ascontiguousarray(U, dtype=float), X0, fast.packed(), fault)
        if code == 0:
            states, outputs = found, y
        else:       # the Python path at the point says what it says of it
            run._plan.update(t, x, U[:, count])
    if states is None:
        states = np.zeros((sys.nstates, T.size))
        outputs = np.zeros((sys.noutputs, T.size))
        x = X0
        for k, t in enumerate(T):
            states[:, k] = x
            if isinstance(run, FusedSystem):
                x_next, y = run._plan.rates(t, x, U[:, k])
                outputs[:, k] = run._plan.output_map(y)
            else:
                outputs[:, k] = np.reshape(run._out(t, x, U[:, k]), -1)
                x_next = run._rhs(t, x, U[:, k])
            x = np.asarray(x_next, dtype=float)
    return TimeResponseData(
        T, outputs, states, U, params=params, issiso=sys.issiso(),
        output_labels=sys.output_labels, input_labels=sys.input_labels,
        state_labels=sys.state_labels, sysname=sys.name,
        title="Input/output response for " + sys.name,
        transpose=transpose, return_x=return_states, squeeze=squeeze)


def _evaluation_times(value, T):
    """Times to evaluate the response at, increasing, within T's span."""
    times = as_finite_array(value, 'evaluation_times')
    if times.ndim != 1 or times.size < 1:
        raise ct.ControlDimension(
            f"evaluation_times: expected a vector of times, got shape "
            f"{times.shape}")
    if np.any(np.diff(times) <= 0) or times[0] < T[0] or times[-1] > T[-1]:
        raise ct.ControlArgument(
            f"evaluation_times: expected increasing times within "
            f"[{T[0]:g}, {T[-1]:g}] (the span of T), got {_short(times)}")
    return times


def _inputs(U, T, ninputs):
    """U as an array ``(ninputs, len(T))``, read as python-control reads it:
    a list of other than ``len(T)`` parts is stacked, each part broadcast
    along T; a scalar is every input at every time."""
    read_as = ""
    if isinstance(U, (list, tuple)) and len(U) != T.size:
        parts = []
        for i, part in enumerate(U):
            part = as_finite_array(part, f'U[{i}]')
            if part.ndim == 1 and part.size not in (1, T.size) \
                    and not read_as:
                read_as = (f"; U[{i}] has {part.size} values where T has "
                           f"{T.size} times, so it reads as {part.size} "
                           f"constant inputs")
            if part.ndim == 0 or (part.ndim == 1 and part.size != T.size):
                part = np.outer(part, np.ones(T.size))
            elif part.ndim > 2 or part.shape[-1] != T.size:
                raise ct.ControlDimension(
                    f"U[{i}]: expected a scalar, a vector or rows of "
                    f"{T.size} values (one per time in T), got shape "
                    f"{part.shape}")
            parts.append(part.reshape(-1, T.size))
        U = np.vstack(parts) if parts else np.zeros((0, T.size))
    U = as_finite_array(U, 'U')
    if U.ndim == 0:
        if ninputs == 0 and float(U) != 0.0:
            raise ct.ControlArgument(
                f"U: the system has no inputs, got {_short(float(U))}")
        return np.full((ninputs, T.size), float(U))
    if U.shape == (ninputs, T.size) or (ninputs == 1 and U.shape == (T.size,)):
        return U.reshape(ninputs, T.size)
    raise ct.ControlDimension(
        f"U: expected a scalar or shape {(ninputs, T.size)} ({ninputs} "
        f"inputs at the {T.size} times of T), got shape {U.shape}{read_as}")


def _initial_state(X0, nstates):
    """X0 as ``nstates`` values: a scalar broadcast, parts of a list
    stacked, never padded."""
    if isinstance(X0, (list, tuple)):
        parts = [as_finite_array(part, f'X0[{i}]').reshape(-1)
                 for i, part in enumerate(X0)]
        X0 = np.concatenate(parts) if parts else np.zeros(0)
    X0 = as_finite_array(X0, 'X0')
    if X0.ndim == 0:
        return np.full(nstates, float(X0))
    X0 = X0.reshape(-1)
    if X0.size != nstates:
        raise ct.ControlDimension(
            f"X0: expected {nstates} initial states (or a scalar), got "
            f"{X0.size} ({_short(X0)})")
    return X0


#: RK4 steps over a run beyond which `simulate` warns (a step far too fine)
MANY_STEPS = 1e8


def _step(step, solve_ivp_kwargs, T):
    """RK4's fixed step (None: the default), refused when longer than the
    span of `T`: the run would be one step, and its failure blamed on the
    loop."""
    if step is None and solve_ivp_kwargs:
        step = solve_ivp_kwargs.get('step')
    if step is None:
        return None
    span = T[-1] - T[0]
    if step > span:
        raise ct.ControlArgument(
            f"step: RK4's fixed step {float(step):g} is longer than the time span "
            f"{span:g} (T from {T[0]:g} to {T[-1]:g}), so the run would be "
            f"one step; expected a step well below the span and the loop's "
            f"time constants (default {DEFAULT_STEP:g})")
    if span / step > MANY_STEPS:
        warnings.warn(
            f"step: {float(step):g} over the span {span:g} is {span / step:.3g} "
            f"RK4 steps, which can take hours",
            UserWarning, stacklevel=3)
    return step


def _options(method, step, rtol, atol, solve_ivp_kwargs, nstates):
    """None for RK4 (after checking `step`), else solve_ivp's options."""
    is_rk4 = method is RK4 or (isinstance(method, str) and method == 'RK4')
    known = ('step',) if is_rk4 else SOLVE_IVP_OPTIONS
    extra = known_keys(solve_ivp_kwargs, 'solve_ivp_kwargs', known)
    if is_rk4:
        if 'step' in extra:
            if step is not None and step != extra['step']:
                raise TypeError("simulate() got step twice (as step and in "
                                "solve_ivp_kwargs)")
            step = extra['step']
        for key, given in (('rtol', rtol != 1e-3),
                           ('atol', np.any(np.asarray(atol) != 1e-6))):
            if given:
                warnings.warn(
                    f"simulate: {key} has no effect with method='RK4' (a "
                    f"fixed step, step=...; an adaptive method such as "
                    f"'RK45' reads {key})", UserWarning, stacklevel=3)
        positive_float(DEFAULT_STEP if step is None else step, 'step')
        return None
    if not (isinstance(method, str) and method in ADAPTIVE_METHODS) and not (
            inspect.isclass(method) and issubclass(method, OdeSolver)):
        raise ct.ControlArgument(
            f"method: expected 'RK4', one of {list(ADAPTIVE_METHODS)} or an "
            f"OdeSolver subclass, got {_short(method)}")
    if step is not None:
        warnings.warn(
            f"simulate: step={step!r} has no effect with method="
            f"{getattr(method, '__name__', method)!r} (it is RK4's fixed "
            f"step; an adaptive method chooses its own steps: bound them "
            f"with max_step=...)", UserWarning, stacklevel=3)
    for key, value in (('rtol', rtol), ('atol', atol)):
        if key in extra and np.any(np.asarray(value) != extra[key]) and \
                np.any(np.asarray(value) != {'rtol': 1e-3, 'atol': 1e-6}[key]):
            raise TypeError(f"simulate() got {key} twice (as {key} and in "
                            f"solve_ivp_kwargs)")
        extra.setdefault(key, value)
    extra['rtol'] = positive_float(extra['rtol'], 'rtol')
    atol = as_finite_array(extra['atol'], 'atol')
    if atol.ndim and atol.shape != (nstates,) or np.any(atol < 0):
        raise ct.ControlArgument(
            f"atol: expected a non-negative scalar or {nstates} values (one "
            f"per state), got {_short(extra['atol'])}")
    extra['atol'] = float(atol) if atol.ndim == 0 else atol
    return dict(method=method, **extra)


#: The compiled drivers' interpolation, as Python (one formula)
_interpolate = getattr(interpolate, 'py_func', interpolate)


class _Interpolation:
    """U given at T, linearly interpolated: python-control's ``ufun``
    (clipped to the first and last intervals), by `drivers.interpolate`."""

    def __init__(self, T, U):
        self.T, self.U = T, U
        self.empty = None if U.shape[0] else np.zeros(0)

    def __call__(self, t):
        if self.empty is not None:
            return self.empty
        return _interpolate(self.T, self.U, t)


def _check_update(sys, t, x, u):
    """A system that is not a fused loop (whose blocks the loop checked):
    its update function gives one number per state at the start, where
    python-control would broadcast one value over every state."""
    dx = np.asarray(sys._rhs(t, x, u))
    if dx.dtype.kind not in 'fiu' or dx.shape != (sys.nstates,):
        raise ct.ControlDimension(
            f"sys: its update function returns {_short(dx)} (shape "
            f"{dx.shape}) at t = {t:.6g}, X0 = {_short(x)}; expected "
            f"{sys.nstates} numbers, one per state")


class _RightHandSide:
    """``(t, x) -> sys._rhs(t, x, U(t))``; for a fused system, the outputs
    of its last evaluation can be read back (`last_outputs`).  With
    `finite` (an adaptive method) a non-finite derivative raises."""

    def __init__(self, sys, inputs, python=False, finite=False):
        self.sys, self.inputs, self.finite = sys, inputs, finite
        self.plan = sys._plan if isinstance(sys, FusedSystem) else None
        # compiled=False: the fused plan itself, whatever the system's own
        # choice
        self.python = python and self.plan is not None
        self.last = None

    def __call__(self, t, x):
        self.last = None
        y = None
        if self.python:
            dx, y = self.plan.rates(t, np.asarray(x, dtype=float),
                                    self.inputs(t))
        elif self.plan is not None:
            dx, y = self.sys._rates(t, x, self.inputs(t))
        else:
            dx = self.sys._rhs(t, x, self.inputs(t))
        if self.finite and not all_finite(np.asarray(dx, dtype=float)):
            # scipy's step control would scale the step by NaN for ever
            raise RuntimeError(
                f"solve_ivp failed: the derivative of {self.sys.name} is "
                f"not finite at t = {t:.6g}, X = {_short(np.asarray(x))}: "
                f"{_short(np.asarray(dx))} (its update function, or a "
                f"state that has diverged)")
        self.last = (t, x, y)
        return dx

    def last_outputs(self, t, x):
        """The outputs at (t, x) if the last evaluation was there and ran
        the fused plan (its outputs are those of `sys._out` at the same
        arguments), else None."""
        if self.last is None or self.last[2] is None:
            return None
        seen_t, seen_x, y = self.last
        if seen_t != t or not (seen_x is x or np.array_equal(seen_x, x)):
            return None
        return self.plan.output_map(y).copy()

    def outputs(self, t, x):
        if self.python:
            return self.plan.output(t, np.asarray(x, dtype=float),
                                    self.inputs(t))
        return self.sys._out(t, x, self.inputs(t))


def _sample_outputs(rhs, sys, times, states, known=None):
    """The outputs at each sampled time (`known`: index -> outputs already
    read back), in time order, checked against ``noutputs``."""
    known = known or {}
    y = np.zeros((sys.noutputs, times.size))
    for i, t in enumerate(times):
        value = known.get(i)
        if value is None:
            value = np.reshape(rhs.outputs(t, states[:, i]), -1)
        if value.size != sys.noutputs:
            raise RuntimeError(
                f"inconsistent size of outputs; system specified "
                f"{sys.noutputs}, output function returned {value.size}")
        y[:, i] = value
    return y


def _dopri_options(options):
    """Whether solve_ivp's options are RK45's that the compiled driver runs
    step for step (`neuroadapt_ctrl.drivers.run_dopri`): the method named,
    tolerances only, an rtol scipy takes as it is."""
    return isinstance(options['method'], str) and options['method'] == 'RK45' \
        and set(options) == {'method', 'rtol', 'atol'} \
        and options['rtol'] >= 100 * np.finfo(float).eps


def _first_failure(run, sys, times, states, outputs, inputs):
    """The Python path at a compiled run's first failed solve: there the
    blocks say what they say of it (a fallback's one warning), as they do
    through python-control."""
    if 'solver_status' not in sys.output_labels:
        return
    failed = np.flatnonzero(outputs[sys.output_labels.index('solver_status')])
    if failed.size:
        k = failed[0]
        run._plan.update(times[k], states[:, k], inputs(times[k]))


def _compiled_run(fast, run, T, U, X0, t_eval, step, options, inputs):
    """RK4 (`options` None) or RK45 on the compiled path: ``(times,
    states, outputs, message)``, or None when the Python path must run the
    whole (a point the compiled code flagged at which the Python path
    raised nothing)."""
    fault = np.zeros(1)         # per run: threads may share the loop
    U = np.ascontiguousarray(U, dtype=float)
    if options is None:
        states, outputs, count, code, t, x = fast.loop.run_rk4(
            T, U, X0, t_eval, DEFAULT_STEP if step is None else float(step),
            fast.packed(), fault)
        failure = "non-finite state after t = {:.6g} (diverged)"
    else:
        atol = np.broadcast_to(np.asarray(options['atol'], dtype=float),
                               X0.shape).copy()
        states, outputs, count, code, t, x = fast.loop.run_dopri(
            T, U, X0, t_eval, float(options['rtol']), atol, fast.packed(),
            fault)
        # scipy's message for the same failure (RK45.TOO_SMALL_STEP)
        failure = "Required step size is less than spacing between numbers."
    message = None
    if code == 1:
        # the Python path at the point decides: it raises its own error
        run._plan.update(t, x, inputs(t))
        return None
    if code == 2:
        message = failure.format(t)
    return t_eval[:count], states[:, :count], outputs[:, :count], message


def _rk4(rhs, t0, y0, t_bound, step, t_eval):
    """`RK4` stepped by its own code and sampled at `t_eval` as
    `solve_ivp` samples it: ``(times, states, known, message)``, with
    `known` the outputs read back at sampled step ends and the message None
    unless a step failed."""
    solver = RK4(rhs, float(t0), y0, float(t_bound),
                 step=DEFAULT_STEP if step is None else step,
                 check_stability=False)     # simulate's own check, above
    times, states, known, first = [], [], {}, 0
    if t_eval[0] == solver.t:       # RK4 has just evaluated at (t0, y0)
        value = rhs.last_outputs(solver.t, solver.y)
        if value is not None:
            known[0] = value
    message = None
    while solver.status == 'running':
        message = solver.step()
        if solver.status == 'failed':
            break
        last = int(np.searchsorted(t_eval, solver.t, side='right'))
        if last > first:
            times.append(t_eval[first:last])
            states.append(solver.dense_output()(t_eval[first:last]))
            value = rhs.last_outputs(t_eval[last - 1], states[-1][:, -1])
            if value is not None:
                known[last - 1] = value
            first = last
    n = y0.size
    return (np.hstack(times) if times else np.zeros(0),
            np.hstack(states) if states else np.zeros((n, 0)), known,
            message if solver.status == 'failed' else None)
