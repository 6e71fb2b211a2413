"""The online approximate system (paper eqs. 3 and 29).

    Xa' = f0(X) + g0(X) U + C(X) Us + dhat + (X - Xa)

The ``X - Xa`` term drives the approximate state to the plant's; the
networks' training error is ``e_a = X - Xa``.
"""

import warnings

import numpy as np
import control as ct

from . import _kernels
from ._validation import (choice, flag, instance_of, positive_float,
                          system_name)
from ._signals import labels
from ._user_blocks import _DIVERGED
from .fallback import FallbackWarning
from .model import ModelSplit
from .solver import (SOLVERS, ControlSolveError, SolveHistory, SolverStatus,
                     failure_message)

__all__ = ['create_approximate_system', 'FAILURE_POLICIES']

#: What a failed control solve does during a simulation
FAILURE_POLICIES = ('fallback', 'raise', 'warn', 'ignore')
# plain ints: enum member lookups are slow in a right-hand side
CONVERGED, NONFINITE = int(SolverStatus.CONVERGED), int(SolverStatus.NONFINITE)
SINGULAR = int(SolverStatus.SINGULAR)


def create_approximate_system(split, keep_residual=False,
                              on_failure='fallback', virtual_slack=False,
                              solver='fixed-point', Ka=1.0,
                              name='approximate'):
    """Create the approximate system block.

    Parameters
    ----------
    split : ModelSplit
        The known model ``f0, g0`` and slack matrix ``C``.
    keep_residual : bool
        Add the known non-affine remainder ``f(X,U) - f0 - g0 U``, so the
        approximate system uses ``f(X, U)`` itself and the networks learn
        only the unknown part.
    on_failure : {'fallback', 'raise', 'warn', 'ignore'}
        What a failed control solve (the ``solver_status`` input non-zero)
        does here: nothing under ``'fallback'`` and ``'ignore'`` (the
        controller's output, the safe control or the last iterate, goes
        on), raise `ControlSolveError` with the time, the state and the
        cause, or warn with them.  A non-finite input (the loop has
        diverged) raises under every policy.
    virtual_slack : bool
        Leave the slack term ``C Us`` out: ``Xa' = f0 + g0 U + dhat + (X -
        Xa)``, the plant's own structure, so the networks learn ``d`` and
        nothing else (see Notes).  The paper's form (False) keeps it.
    solver : {'fixed-point', 'newton'}
        The controller's solver: a failure is described in its words.
    Ka : float
        The gain of ``X - Xa`` (positive; the paper's is 1): the training
        error decays at this rate where the networks are right.
    name : str
        System name.

    Returns
    -------
    NonlinearIOSystem
        States ``xa[i]``; inputs ``x[i], u[j], us[k], dhat[i],
        solver_status, solver_residual, solver_rate`` (the controller's
        diagnostics); outputs ``xa[i]``.

    Notes
    -----
    The failure policy is applied here, not in the controller's output
    function, because `interconnect` also evaluates outputs with
    provisional inputs while it propagates signals; update functions see
    only the settled ones.

    The slack term: the plant never receives ``C Us``, so in the paper's
    form the training error is ``e_a' = d - dhat - C Us - e_a``, and a
    network cannot tell ``d`` from ``-C Us``: where ``C`` has a part in
    ``range(g0)``, as a designed slack matrix has, a mismatch of a network
    is absorbed into ``Us`` with ``e_a = 0`` in that channel, and the
    channels without a network keep an offset ``-C Us``.  With
    `virtual_slack` the slack controls only shape the control, through the
    solve, and the training error is the plant's own, ``e_a' = d - dhat -
    e_a``.

    The cause of a failed solve is told apart here: the block keeps a small
    history of the recent solves (time, state, residual),
    so an iteration limit reads "the loop is diverging" when the state's
    size rose through the recent window to four times what it was at its
    start and at the run's (a ratio: no unit is assumed), and otherwise
    names the solver's own cause (`failure_message`); a singular ``G``
    names ``g0`` or the slack matrix (`ModelSplit.singular_reason`).

    Examples
    --------
    >>> import numpy as np
    >>> import neuroadapt_ctrl as nac
    >>> split = nac.ModelSplit(lambda t, x, p: -x, [[0.0], [1.0]], 2, 1,
    ...                        slack=[[1.0], [0.0]])
    >>> approx = nac.create_approximate_system(split)
    >>> # x = [1, 2], u = 3, us = 4, dhat = [5, 6], status 0 (residual and
    >>> # rate 0), xa = [0, 0]
    >>> approx.dynamics(0, [0, 0], [1, 2, 3, 4, 5, 6, 0, 0, 0])
    array([9., 9.])
    """
    instance_of(split, ModelSplit, 'split')
    choice(on_failure, 'on_failure', FAILURE_POLICIES)
    system_name(name)
    if flag(keep_residual, 'keep_residual') and split.f is None:
        raise ct.ControlArgument(
            "keep_residual: needs the full known model; build the split "
            "with split_model or pass f= to ModelSplit")
    n, m, ns = split.nstates, split.ninputs, split.nslack
    choice(solver, 'solver', SOLVERS)
    update = _ApproximateUpdate(split, keep_residual, on_failure,
                                flag(virtual_slack, 'virtual_slack'), solver,
                                positive_float(Ka, 'Ka'))

    return ct.nlsys(
        update, None, name=name,
        inputs=labels('x', n) + labels('u', m) + labels('us', ns)
        + labels('dhat', n) + ['solver_status', 'solver_residual',
                                'solver_rate'],
        states=labels('xa', n), outputs=labels('xa', n))


class _ApproximateUpdate:
    """The approximate system's update function, with the failure policy."""

    def __init__(self, split, keep_residual, on_failure, virtual_slack=False,
                 solver='fixed-point', Ka=1.0):
        self.split, self.keep_residual = split, keep_residual
        self.on_failure, self.virtual_slack = on_failure, virtual_slack
        self.solver, self.Ka = solver, Ka
        n, m, ns = split.nstates, split.ninputs, split.nslack
        self.ns = ns
        # the columns of G and entries of V the approximate system applies
        self.applied = m if virtual_slack else m + ns
        self.ix, self.iu = slice(0, n), slice(n, n + m)
        self.ius = slice(n + m, n + m + ns)
        self.idhat = slice(n + m + ns, 2 * n + m + ns)
        self.istatus = 2 * n + m + ns
        self.history = SolveHistory(n)
        self.warned = None      # the run whose first failure was announced

    def message(self, status, t, x, inputs, params, xa=None):
        """The failure's text, with its cause (read on a failure only)."""
        i = self.istatus
        residual, rate = (float(inputs[i + 1]), float(inputs[i + 2])) \
            if inputs.size > i + 2 else (float('nan'), 0.0)
        singular = self.split.singular_reason(t, x, params) \
            if status == SINGULAR else None
        nonfinite = self.split.nonfinite_reason(t, x, params) \
            if status == NONFINITE else None
        if status == NONFINITE and nonfinite is None and xa is not None:
            nonfinite = self.nonfinite_source(inputs, xa)
        return failure_message(status, t, x, rate, residual, self.history,
                               singular, self.ns, self.solver, nonfinite)

    def nonfinite_source(self, inputs, xa):
        """Where a non-finite value came from when the plant's and this
        block's states are finite (None where either has diverged)."""
        x, dhat = inputs[self.ix], inputs[self.idhat]
        states = np.concatenate([x, np.asarray(xa, dtype=float)])
        if not np.all(np.isfinite(states)) or \
                np.abs(states).max(initial=0.0) > _DIVERGED:
            return None
        if not np.all(np.isfinite(dhat)):
            return ("the networks' output dhat is not finite at a finite "
                    "plant state: the weights have diverged")
        return ("the plant's and the approximate system's states and the "
                "networks' output are finite, so a loop input (the commands, "
                "U), the nominal loop or another block is not finite there")

    def __call__(self, t, xa, inputs, params):
        return approximate_rates(self.checked, self.rate, self.ix.stop, t,
                                 xa, inputs, (params, params), None)

    def checked(self, t, xa, inputs, params, fault):
        self.check(t, xa, inputs, params)

    def check(self, t, xa, inputs, params):
        """The failure policy on the solve's status, and its history: what
        `rate` leaves out."""
        on_failure = self.on_failure
        fault = np.zeros(1)
        solve_check(_kernels.plain, self.ix.stop, self.istatus,
                    on_failure in ('raise', 'warn'), t, xa, inputs,
                    self.history.arrays(), fault)
        x = inputs[self.ix]
        status = inputs[self.istatus]
        if fault[0]:
            # a diverged loop cannot go on, whatever the policy
            if status == NONFINITE or on_failure == 'raise':
                raise ControlSolveError(
                    self.message(int(status), t, x, inputs, params, xa))
            warnings.warn(self.message(int(status), t, x, inputs, params),
                          RuntimeWarning, stacklevel=5)
        elif status != CONVERGED and on_failure == 'fallback':
            # once per run: the run is the history's (its first time)
            run = self.history.meta[2] if self.history.count else -np.inf
            if self.warned != run:
                self.warned = run
                warnings.warn(FallbackWarning(
                    self.message(int(status), t, x, inputs, params)
                    + "; the loop goes on on the safe control, the "
                    "weights held until the solve recovers "
                    "(nac.fallback_report(resp) lists the events)"),
                    stacklevel=5)

    def drift(self, t, x, params):
        return np.asarray(self.split.f0(t, x, params), dtype=float)

    def data(self, params, drift=None, control_map=None):
        """`model_rate`'s data: the parameters of ``f0`` and ``G`` (packed
        by `drift` and `control_map` for the compiled loop's) and ``Ka``."""
        return (drift(params) if drift else params,
                control_map(params) if control_map else params,
                float(self.Ka))

    def rate(self, t, x, xa, inputs, params):
        """``Xa'`` at the plant's state `x` (which `inputs` carry too, but
        for the sampled loop's flow), without the failure policy."""
        if not self.keep_residual:
            return model_rate(_kernels.plain, self.drift, self.split.G,
                              self.ix.stop, self.applied, self.idhat.start,
                              t, x, xa, inputs, self.data(params))
        split = self.split
        u, us = inputs[self.iu], inputs[self.ius]
        dhat = inputs[self.idhat]
        known = split.f(t, x, u, params)
        if self.ns and not self.virtual_slack:
            known = known + split.slack(t, x, params) @ us
        return known + dhat + self.Ka * (x - xa)


def solve_check(kernels, n, status_at, stops, t, xa, inputs, data, fault):
    """The failure policy's test of the solve's status: ``fault[0]`` set
    where the loop must stop (a non-finite solve, or `stops`: the policy
    raises or warns); a converged solve recorded in the history (`data`,
    `SolveHistory.arrays`).

    One function for both paths: the Python block then raises or warns
    with the cause, the compiled loop hands the point to it."""
    meta, times, states, residuals, first = data
    status = inputs[status_at]
    if status != CONVERGED:
        if status == NONFINITE or stops:
            fault[0] = 1.0
    elif t != meta[1]:
        kernels.record_solve(meta, times, states, residuals, first, t,
                             inputs[:n], inputs[status_at + 1])


def model_rate(kernels, drift, control_map, n, applied, dhat_at, t, x, xa,
               inputs, data):
    """``f0(X) + G(X) V + dhat + Ka (X - Xa)`` (`_kernels.approximate_rate`)
    with ``V`` and ``dhat`` from the approximate system's `inputs`; ``G``
    its first `applied` columns (``g0`` alone with a virtual slack)."""
    p0, pG, Ka = data
    return kernels.approximate_rate(
        drift(t, x, p0), control_map(t, x, pG)[:, :applied],
        inputs[n:n + applied], inputs[dhat_at:dhat_at + n], x, xa, Ka)


def approximate_rates(check, rate, n, t, xa, inputs, data, fault):
    """The approximate system's update: the failure policy (`check`), then
    its `rate` at the plant's state."""
    check(t, xa, inputs, data[0], fault)
    return rate(t, inputs[:n], xa, inputs, data[1])
