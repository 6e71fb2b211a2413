"""Sampled-data blocks: the loop as one discrete-time python-control system.

python-control's `interconnect` does not mix continuous and discrete time,
so a sampled loop (``create_adaptive_loop(..., dt=h)``) makes every block
discrete with period ``h``:

- static blocks (the model-following controller, the actuator, an LQR
  nominal controller) are evaluated once per sample and held;
- the plant, the nominal model and any other continuous block with states
  are integrated over one sample with their inputs held, by ``substeps``
  steps of RK4 (`drivers.held_rk4`, with the stages `RK4` steps with): the plant under
  a zero-order hold, to the integrator's accuracy; a linear (`StateSpace`)
  nominal controller, reference or sensor takes its exact hold (`ct.c2d`);
- the approximate system predicts the plant's sample (`PredictedStep`):
  ``Xa+ = Phi(X) - (1 - Ka h) (X - Xa)``, ``Phi`` the learned model ``f0 +
  g0 U + C Us + dhat`` integrated over the sample from the plant's ``X``
  with its inputs held (the plant's RK4 substeps), so that the training
  error is what the plant did over the sample that the model did not;
- the adaptive law steps ``W_j = W_{j-1} + h W'`` with the features of
  sample ``j - 1`` and a training error that blends the one they produced,
  at sample ``j``, with that of ``j - 1`` (`DampedWeightStep`; forward
  Euler, ``weight_step='euler'``, takes the error of ``j - 1`` alone).
  Per direction of the features, with ``g = gamma |Phi|^2 h^2`` and ``x =
  Ka h``, the training error and the weight error obey ``e_j = (1 - x)
  e_{j-1} - h w_{j-1}``, ``w_j = w_{j-1} + (g / h) (theta e_j + (1 -
  theta) e_{j-1})``: ``det = 1 - x + g (1 - theta)``, ``trace = 2 - x -
  theta g``.  Euler (``theta = 0``) is stable only for ``g < x``, that is
  ``gamma |Phi|^2 h < Ka``.  ``theta = max(0, 1 - Ka^2 / (4 gamma
  |Phi|^2))``, the share of the learning rate beyond the continuous
  learning's critical damping, keeps ``det = (1 - x / 2)^2``, Euler's at
  that critical rate, and is stable for ``g < 4 - 2 x + x^2 / 2``, close
  to the ``g < 4`` that no blend exceeds (`stable_learning_rate`), with ``x
  < 2``: beyond, the error's own mode ``1 - x`` alternates and grows
  wherever ``g`` is below ``2 x - 4``, as it is where the features barely
  move.  The controller has the error of sample ``j``
  before it solves, so the step is causal.
"""

import warnings

import numpy as np
import control as ct

from ._memo import once_per_input
from ._signals import no_states
from ._validation import (_short, instance_of, nonnegative_int,
                          positive_float, positive_int)
from . import _kernels
from ._kernels import put
from .drivers import held_rk4
from .networks import ChannelNetworks

__all__ = ['stable_learning_rate', 'learning_rate_bounds']

#: The adaptive law's sample steps (`sampled_law`)
WEIGHT_STEPS = ('damped', 'euler')

#: From this ``Ka dt`` the sampled training error's own mode ``1 - Ka dt``
#: alternates and grows (`stable_learning_rate`, `check_correction`)
MAX_KA_DT = 2.0


def check_period(dt):
    """The sample period, a positive finite number (not text, not bool)."""
    return positive_float(dt, 'dt', 'a positive sample period (s), or None '
                          'for a continuous-time loop')


class HeldRK4:
    """One sample of ``x' = f(t, x, u)`` with ``u`` held: RK4 substeps
    (`drivers.held_rk4`, which the compiled loop writes in)."""

    def __init__(self, fun, dt, substeps):
        self.fun, self.dt, self.substeps = fun, dt, substeps

    def rate(self, t, x, u, params):
        return np.asarray(self.fun(t, x, u, params), dtype=float)

    def __call__(self, t, x, u, params):
        return held_rk4(self.rate, t, np.asarray(x, dtype=float), u, params,
                        self.dt, self.substeps)


class EulerStep:
    """``x+ = x + step * f(t, x, u)``: one evaluation per sample."""

    def __init__(self, fun, step):
        self.fun, self.step = fun, step

    def __call__(self, t, x, u, params):
        return euler_step(_kernels.plain, self.rate, False, t,
                          np.asarray(x, dtype=float), u, self.data(params),
                          None)

    def rate(self, t, x, u, params):
        return np.asarray(self.fun(t, x, u, params), dtype=float)

    def data(self, params, rate=None):
        """`euler_step`'s data: the parameters of ``f`` (packed by `rate`
        for the compiled loop's) and the step."""
        return rate(params) if rate else params, float(self.step)


def euler_step(kernels, rate, faults, t, x, u, data, fault):
    """`EulerStep`'s sample, ``x + step rate(t, x, u)``
    (`_kernels.euler_update`), ``data = (params of rate, step)``; `rate`
    is handed `fault` where it `faults` (sets ``fault[0]``).

    The block's one function: the Python block calls it, the compiled loop
    writes it in."""
    if faults:
        value = rate(t, x, u, data[0], fault)
    else:
        value = rate(t, x, u, data[0])
    return kernels.euler_update(x, data[1], value)


class KnownFlow:
    """``x' = f0(x) + G(x) V + dhat`` with ``V`` and ``dhat`` held: the
    approximate system's rate where ``Xa = X = x`` (`PredictedStep`)."""

    def __init__(self, update):
        self.update = update

    def __call__(self, t, y, inputs, params):
        return known_flow(self.update.rate, t, y, np.asarray(
            inputs, dtype=float), params)


def known_flow(rate, t, y, inputs, data):
    """`KnownFlow`'s rate: the approximate system's `rate` at ``X = Xa =
    y``."""
    return rate(t, y, y, inputs, data)


class PredictedStep:
    """The approximate system's sample: the learned model's prediction of
    the plant's.

    ``Xa_{k+1} = Phi(X_k) - (1 - Ka h) (X_k - Xa_k)``: forward Euler of
    ``Xa' = f0 + G V + dhat + Ka (X - Xa)``, but for its model part,
    ``Phi`` the flow over the sample of ``x' = f0(x) + G(x) V + dhat``
    (`KnownFlow`) from the plant's ``X_k`` with ``V`` and ``dhat`` held, by
    the plant's RK4 substeps.  The training error is then ``e_{k+1} = (1 -
    Ka h) e_k + X_{k+1} - Phi(X_k)``: what the plant did over the sample
    that the learned model did not, and nothing of the hold itself.  A
    model rate held from the sample's start lags the plant by half a
    sample of its change, which the networks learn as an uncertainty that
    is not there: on the paper's pendulum at 20 Hz their weights grew until
    the loop diverged.  The correction keeps Euler's ``Ka h``, the step the
    controller's ``Ka (X - Xa)`` assumes.  The approximate system's check
    runs first, for its failure policy and its solve history.
    """

    def __init__(self, update, dt, substeps):
        self.update, self.dt = update, dt
        self.flow = HeldRK4(KnownFlow(update), dt, substeps)
        self.decay = 1.0 - update.Ka * dt

    def __call__(self, t, xa, inputs, params):
        return predicted_step(
            _kernels.plain, self.update.checked, self.flow,
            self.update.ix.stop, t, np.asarray(xa, dtype=float),
            np.asarray(inputs, dtype=float), (params, params, self.decay),
            None)


def predicted_step(kernels, check, flow, n, t, xa, inputs, data, fault):
    """`PredictedStep`'s sample: the approximate system's `check`, then
    ``Phi(X_k) - decay (X_k - Xa_k)`` (`_kernels.predicted_state`)."""
    check(t, xa, inputs, data[0], fault)
    x = inputs[:n]
    return kernels.predicted_state(flow(t, x, inputs, data[1]), x, xa,
                                   data[2])


class DampedWeightStep:
    """The adaptive law's sample step, damped: the law block's output.

    Its state is the weights ``W_{j-1}`` and the law's inputs of sample
    ``j - 1`` (``x, xa, u, us, ...``).  At sample ``j`` it outputs ``W_j =
    W_{j-1} + h rate(W_{j-1}, inputs)``, `rate` the law's own update
    function on the inputs of sample ``j - 1`` with their ``xa`` moved so
    that ``x - xa`` is, per channel, ``theta e_j + (1 - theta) e_{j-1}``
    (`blended_law_inputs`; ``theta = max(0, 1 - Ka^2 / (4 gamma
    |Phi|^2))``, the features of sample ``j - 1``; see the module's
    notes).  `DampedWeightUpdate` then stores ``W_j`` and the inputs of
    sample ``j``.  The output reads only ``x`` and ``xa`` of its inputs
    (`OUTPUT_READS`).
    """

    def __init__(self, rate, dt, networks, m, ns, Ka):
        self.rate, self.dt, self.networks = rate, dt, networks
        self.nw, self.n, self.m, self.ns = rate.nw, networks.nstates, m, ns
        self.Ka = Ka

    def __call__(self, t, state, u, params):
        """``W_j``, the law's output at sample ``j``."""
        law = self.rate
        return damped_weight_step(
            law.kernels, self.law_rate, self.nw, self.n, self.m + self.ns,
            self.dt, law.layout, _kernels.structure(law.tables), law.objects,
            t, np.asarray(state, dtype=float), np.asarray(u, dtype=float),
            self.data(params), None)

    def law_rate(self, t, W, inputs, params, fault):
        return np.asarray(self.rate(t, W, inputs, params), dtype=float)

    def data(self, params, rate=None):
        """`damped_weight_step`'s data: the parameters of the law (packed
        by `rate` for the compiled loop's), its ``gamma``, the networks'
        factors' parameters and ``Ka``."""
        gamma, _ = self.rate.gains(params)
        return (rate(params) if rate else params,
                np.asarray(gamma, dtype=float), self.rate.tables[2],
                float(self.Ka))


def damped_weight_step(kernels, rate, nw, n, nv, dt, layout, structure,
                       objects, t, state, u, data, fault):
    """`DampedWeightStep`'s ``W_j = W_{j-1} + dt rate(W_{j-1}, inputs)``
    (`_kernels.euler_update`), the law's `rate` on the inputs of sample ``j
    - 1`` blended with those of ``j`` (`_kernels.blended_law_inputs`).

    The block's one function: the Python block calls it with its law's
    kernel set, the compiled loop writes it in."""
    p, gamma, param, Ka = data
    tables = (structure[0], structure[1], param, structure[2], structure[3])
    inputs = kernels.blended_law_inputs(state, u, nw, n, nv, Ka, gamma,
                                        layout, tables, objects)
    return kernels.euler_update(state[:nw], dt,
                                rate(t - dt, state[:nw], inputs, p, fault))


class DampedWeightUpdate:
    """The damped law's update: ``[W_j, inputs of sample j]``."""

    def __init__(self, step, output):
        self.step, self.output = step, output

    def __call__(self, t, state, u, params):
        return stored_step(self.stepped, self.step.nw, t,
                           np.asarray(state, dtype=float),
                           np.asarray(u, dtype=float), params, None)

    def stepped(self, t, state, u, params, fault):
        return self.output(t, state, u, params)


def stored_step(step, nw, t, state, u, data, fault):
    """`DampedWeightUpdate`'s ``[W_j, inputs of sample j]``, ``W_j`` the
    `step`'s.

    The block's one function: the Python block calls it, the compiled loop
    writes it in."""
    out = np.empty(state.size)
    put(out, 0, step(t, state, u, data, fault))
    put(out, nw, u)
    return out


def sampled_law(law, dt, weight_step, networks, m, ns, Ka):
    """The adaptive law `law` sampled at `dt`: `DampedWeightStep`
    (``weight_step='damped'``) or forward Euler (``'euler'``)."""
    if weight_step == 'euler':
        return sampled_euler(law, dt, dt)
    step = DampedWeightStep(law.updfcn, dt, networks, m, ns, Ka)
    # python-control reads the outputs several times per sample and the
    # update once more: the step is computed once
    output = once_per_input(step)
    block = _rebuilt(law, DampedWeightUpdate(step, output), dt, output,
                     [f"last_{label}" for label in law.input_labels])
    n = networks.nstates
    block.output_reads = np.arange(2 * n)       # x and xa of sample j
    return block


def stable_learning_rate(dt, Ka, size, weight_step='damped'):
    """The largest stable ``gamma`` of a sampled loop's linearised learning.

    Per direction of the features, with ``|Phi|^2 = size``, ``h = dt`` and
    ``x = Ka h < 2``: ``gamma size h^2 < 4 - 2 x + x^2 / 2`` for the damped
    weight step, ``gamma size h < Ka`` for forward Euler (see
    `neuroadapt_ctrl.sampled`).  Zero where ``x >= 2``: the training error
    alone, ``e_j = (1 - x) e_{j-1}``, then alternates and grows, and only
    a learning rate above ``(2 x - 4) / (size h^2)`` holds it, which a
    direction the features barely excite does not have.  Exact where the
    approximate system carries the whole learned term (square and
    ``virtual_slack`` loops).

    Parameters
    ----------
    dt : float
        Sample period, in the model's unit of time.
    Ka : float
        The approximate system's gain.
    size : float
        ``|Phi|^2``, the squared norm of a channel's features.
    weight_step : {'damped', 'euler'}

    Returns
    -------
    float

    Examples
    --------
    Trig features of one state (``|Phi|^2 = 2``), ``Ka = 1``, at 10 Hz:

    >>> import neuroadapt_ctrl as nac
    >>> round(nac.stable_learning_rate(0.1, 1.0, 2.0), 9)
    190.25
    >>> round(nac.stable_learning_rate(0.1, 1.0, 2.0, "euler"), 9)
    5.0
    """
    dt = positive_float(dt, 'dt', 'a positive sample period (s)')
    Ka = positive_float(Ka, 'Ka')
    size = positive_float(size, 'size')
    if weight_step not in WEIGHT_STEPS:
        raise ct.ControlArgument(
            f"weight_step: expected one of {list(WEIGHT_STEPS)}, got "
            f"{weight_step!r}")
    x = Ka * dt
    if x >= MAX_KA_DT:
        return 0.0
    if weight_step == 'euler':
        return Ka / (size * dt)
    return (4.0 - 2.0 * x + x * x / 2.0) / (size * dt ** 2)


def learning_rate_bounds(networks, m, ns, Ka, dt, weight_step='damped'):
    """`stable_learning_rate` of each channel of `networks`.

    ``|Phi|^2`` at ``X = 0``, ``U = 0``, ``Us = 0``; infinite for a channel
    with no network (or no feature there).

    Parameters
    ----------
    networks : ChannelNetworks
    m, ns : int
        Controls and slack controls.
    Ka, dt, weight_step
        As for `stable_learning_rate`.

    Returns
    -------
    ndarray, shape (n,)

    Examples
    --------
    >>> import neuroadapt_ctrl as nac
    >>> nets = nac.ChannelNetworks([nac.KroneckerBasis(x={0: 'trig'})])
    >>> nac.learning_rate_bounds(nets, 1, 0, 1.0, 0.1).round(9)
    array([190.25])
    """
    instance_of(networks, ChannelNetworks, 'networks')
    m, ns = positive_int(m, 'm'), nonnegative_int(ns, 'ns')
    stable_learning_rate(dt, Ka, 1.0, weight_step)      # checks them
    networks.check_sizes(networks.nstates, m, ns)       # names m and ns
    bounds = np.full(networks.nstates, np.inf)
    for i, basis in enumerate(networks.bases):
        if basis is None:
            continue
        phi = basis(np.zeros(networks.nstates), u=np.zeros(m),
                    us=np.zeros(ns))
        size = float(phi @ phi)
        if size > 0:
            bounds[i] = stable_learning_rate(dt, Ka, size, weight_step)
    return bounds


def following_rate_bound(dt, delay=0):
    """The largest ``K`` whose sampled following error does not ring: ``K
    dt = 1`` (``e_{k+1} = (1 - K dt) e_k``, deadbeat there, alternating
    beyond), or ``1/4`` with a sample of computation delay (``e_{k+1} = e_k
    - K dt e_{k-1}``: a double root at 1/2 there, ringing beyond, growing
    from 1)."""
    return (0.25 if delay else 1.0) / dt


def check_correction(Ka, dt):
    """Warn, with the numbers, where ``Ka dt`` is 2 or more; False then."""
    if Ka * dt < MAX_KA_DT:
        return True
    warnings.warn(
        f"dt: Ka dt = {Ka * dt:.3g} is {MAX_KA_DT:g} or more: the held "
        f"control's correction Ka (X - Xa) overshoots, the training error "
        f"alternates and grows from sample to sample, and no learning rate "
        f"holds it everywhere; a dt below {MAX_KA_DT / Ka:.3g} (or a Ka below "
        f"{MAX_KA_DT / dt:.3g})", UserWarning, stacklevel=3)
    return False


def check_learning_rate(networks, m, ns, gamma, Ka, dt, weight_step):
    """Warn, with the numbers, where a channel's ``gamma`` is beyond its
    `learning_rate_bounds` (``Ka dt`` below 2, `check_correction`)."""
    gamma = np.broadcast_to(np.asarray(gamma, dtype=float),
                            (networks.nstates,))
    bounds = learning_rate_bounds(networks, m, ns, Ka, dt, weight_step)
    for i in np.flatnonzero(gamma > bounds):
        better = "" if weight_step != 'euler' else (
            f", or weight_step='damped' (stable up to "
            f"{learning_rate_bounds(networks, m, ns, Ka, dt)[i]:.3g})")
        warnings.warn(
            f"gamma: {gamma[i]:.3g} on x[{i}] is beyond the stable learning "
            f"rate {bounds[i]:.3g} of the {weight_step} weight step at dt = "
            f"{dt:g} (Ka = {Ka:g}, |Phi|^2 at X = 0; nac.stable_learning_rate"
            f"): the weights oscillate and grow from sample to sample; a "
            f"gamma below {bounds[i]:.3g}{better}", UserWarning, stacklevel=3)


def _rebuilt(sys, update, dt, output=None, states=()):
    """`sys` as a discrete nlsys with `update`, its labels, params, name;
    `output` instead of its own, and `states` after its own."""
    new = ct.nlsys(
        update, output or sys.outfcn,
        states=list(sys.state_labels) + list(states) or None,
        inputs=sys.input_labels,
        outputs=sys.output_labels, name=sys.name, dt=dt, params=sys.params)
    if sys.nstates == 0:
        new.updfcn = no_states
    for key, value in vars(sys).items():    # what the user set (lqr_gain)
        vars(new).setdefault(key, value)
    return new


def sampled_block(sys, dt, substeps, what):
    """`sys` as a block of the loop sampled at `dt`.

    Static blocks are held; continuous blocks with states are integrated
    over the sample by `HeldRK4`; a discrete block must already run at
    `dt` (see `exact_hold` for linear blocks).
    """
    if sys is None:
        return None
    if sys.isdtime(strict=True):
        if sys.dt is not True and not np.isclose(sys.dt, dt, rtol=1e-12,
                                                 atol=0):
            raise ct.ControlArgument(
                f"{what}: a discrete-time block with period {sys.dt!r} in a "
                f"loop sampled at dt = {dt!r}; give it continuous (the loop "
                f"samples it) or at dt")
        return sys
    if not isinstance(sys, ct.NonlinearIOSystem):
        raise ct.ControlArgument(
            f"{what}: cannot sample {_short(sys)} in a loop with dt; give a "
            f"NonlinearIOSystem, a StateSpace or a discrete-time system at "
            f"dt = {dt!r}")
    if sys.nstates == 0:
        return _rebuilt(sys, None, dt)
    return _rebuilt(sys, HeldRK4(sys.updfcn, dt,
                                 positive_int(substeps, 'substeps')), dt)


def exact_hold(sys, dt):
    """A continuous `StateSpace` `sys` by its exact zero-order hold
    (`ct.c2d`); any other block as it is."""
    if isinstance(sys, ct.StateSpace) and sys.isctime(strict=True):
        return ct.c2d(sys, dt, 'zoh', name=sys.name)
    return sys


def sampled_euler(sys, dt, step):
    """A block of the library, `sys`, updated by ``x + step * x'``."""
    return _rebuilt(sys, EulerStep(sys.updfcn, step), dt)


def sampled_approximate(sys, dt, substeps):
    """The approximate system sampled at `dt` (`PredictedStep`)."""
    return _rebuilt(sys, PredictedStep(sys.updfcn, dt, substeps), dt)
