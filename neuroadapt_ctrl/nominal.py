"""Nominal controller helpers.

Any python-control system can be the nominal controller: its inputs are
connected by name to the nominal model's outputs (and to a reference
block's), its outputs in order to the nominal model's inputs.
"""

import numpy as np
import control as ct

from ._signals import labels
from ._validation import as_finite_array

__all__ = ['create_lqr_controller']


def create_lqr_controller(nominal_model, Q, R, xeq=0.0, ueq=0.0, params=None,
                          inputs=None, outputs=None,
                          name='nominal_controller'):
    """LQR state feedback for a nominal model linearised at a point.

    Linearises `nominal_model` at ``(xeq, ueq)`` with `ct.linearize`,
    computes the gain with `ct.lqr` and returns the static controller
    ``Ud = ueq - K_lqr (Xd - xeq)``.

    Parameters
    ----------
    nominal_model : NonlinearIOSystem
        The nominal model; its outputs must be its state.
    Q, R : array_like
        State and control weights of the quadratic cost.
    xeq, ueq : float or array_like
        Operating point (an equilibrium of the nominal model).
    params : dict, optional
        Parameters for the linearisation.
    inputs, outputs : list of str, optional
        Signal names; default the nominal model's outputs and ``ud[j]``.
        Name them after a plant's signals to drive the plant directly.
    name : str
        System name.

    Returns
    -------
    NonlinearIOSystem
        Static controller, by default with inputs named as the nominal
        model's outputs and outputs ``ud[j]``.
        The gain is in its `params` as ``lqr_gain`` (read-only use).

    Examples
    --------
    The scalar integrator ``x' = u`` with ``Q = R = 1`` has ``K = 1``:

    >>> import control as ct
    >>> import neuroadapt_ctrl as nac
    >>> plant = ct.nlsys(lambda t, x, u, p: u, None, states=1, inputs=1,
    ...                  outputs=1)
    >>> ctrl = nac.create_lqr_controller(plant, Q=1, R=1)
    >>> float(ctrl.params['lqr_gain'][0, 0].round(12))
    1.0
    >>> ctrl.output(0, [], [2.0])
    array([-2.])
    """
    if not isinstance(nominal_model, ct.NonlinearIOSystem):
        raise ct.ControlArgument(
            f"nominal_model: expected a NonlinearIOSystem, got "
            f"{nominal_model!r}")
    n, m = nominal_model.nstates, nominal_model.ninputs
    xeq = np.broadcast_to(as_finite_array(xeq, 'xeq'), (n,)).copy() \
        if np.ndim(xeq) == 0 else as_finite_array(xeq, 'xeq', (n,))
    ueq = np.broadcast_to(as_finite_array(ueq, 'ueq'), (m,)).copy() \
        if np.ndim(ueq) == 0 else as_finite_array(ueq, 'ueq', (m,))
    linear = ct.linearize(nominal_model, xeq, ueq, params=params)
    gain, _, _ = ct.lqr(linear, Q, R)
    gain = np.asarray(gain, dtype=float)

    def output(t, x, xd, params):
        return ueq - gain @ (xd - xeq)

    inputs = list(nominal_model.output_labels) if inputs is None else inputs
    outputs = labels('ud', m) if outputs is None else outputs
    if len(inputs) != n or len(outputs) != m:
        raise ct.ControlDimension(
            f"inputs, outputs: expected {n} input and {m} output names, got "
            f"{len(inputs)} and {len(outputs)}")
    return ct.nlsys(None, output, name=name, params={'lqr_gain': gain},
                    inputs=inputs, outputs=outputs)
