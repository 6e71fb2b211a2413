"""The common shape of a paper example."""

from dataclasses import dataclass
from typing import Any

import numpy as np
import control as ct

__all__ = ["Case", "PaperExample"]


def time_grid(tfinal, npoints):
    """The examples' time grid ``linspace(0, tfinal, npoints)``, checked."""
    from .._validation import positive_float, positive_int
    tfinal = positive_float(tfinal, 'tfinal')
    npoints = positive_int(npoints, 'npoints')
    if npoints < 2:
        raise ct.ControlArgument(
            f"npoints: expected at least 2 points (a start and an end), got "
            f"{npoints}")
    return np.linspace(0.0, tfinal, npoints)


def loop_keywords(options, name, taken):
    """Check keywords for `create_adaptive_loop`, but for those in `taken`."""
    import inspect
    from ..loop import create_adaptive_loop
    from .._validation import known_keys
    known = set(inspect.signature(create_adaptive_loop).parameters) - \
        set(taken)
    return known_keys(options, name, known, what='keyword argument')


@dataclass(frozen=True)
class Case:
    """A closed loop with no external input and its initial state.

    ``ct.input_output_response(case.sys, timepts, 0, case.X0)`` simulates it.

    Parameters
    ----------
    sys : InputOutputSystem
        The closed loop, no inputs.
    X0 : array_like
        Its initial state, one value per state of `sys` (a short one is
        refused: python-control would pad it with zeros).
    params : dict, optional
        Parameter values to simulate with (python-control's ``params``),
        so that cases differing only in parameters can share one `sys`;
        None: the system's own.

    Examples
    --------
    >>> import numpy as np
    >>> from neuroadapt_ctrl.systems import van_der_pol
    >>> case = van_der_pol.paper_example().ideal
    >>> case.simulate(np.linspace(0, 1, 3)).outputs.shape
    (3, 3)
    """

    sys: ct.InputOutputSystem
    X0: np.ndarray
    params: Any = None

    def __post_init__(self):
        from .._validation import _short, check_block_params, initial_state
        if not isinstance(self.sys, ct.InputOutputSystem):
            raise ct.ControlArgument(
                f"sys: expected an InputOutputSystem, got {_short(self.sys)}")
        if self.params is not None and not isinstance(self.params, dict):
            raise ct.ControlArgument(
                f"params: expected a dict of parameter values or None, got "
                f"{_short(self.params)}")
        if self.params and isinstance(self.sys, ct.InterconnectedSystem):
            # a misspelt key here would fail every run of a sweep, late
            check_block_params(self.params, self.sys.syslist)
        # python-control pads a short X0 with zeros: refuse it here
        object.__setattr__(self, 'X0', initial_state(self.X0, 'X0', self.sys))

    def simulate(self, timepts, **kwargs):
        """Shorthand for `ct.input_output_response` of this case.

        Parameters
        ----------
        timepts : array_like
            Time grid.
        **kwargs
            Passed to `ct.input_output_response` (with the case's
            ``params`` unless given).

        Returns
        -------
        TimeResponseData
        """
        if self.params is not None:
            kwargs.setdefault('params', self.params)
        return ct.input_output_response(self.sys, timepts, 0, self.X0, **kwargs)


@dataclass(frozen=True)
class PaperExample:
    """One of the paper's examples, ready to simulate.

    Parameters
    ----------
    timepts : ndarray
        The default time grid.
    adaptive : Case
        The adaptive controller on the actual plant.
    nominal : Case
        The nominal controller alone on the actual plant.
    ideal : Case
        The nominal controller on the nominal model.
    loop : AdaptiveLoop
        The blocks of the adaptive case.

    Examples
    --------
    >>> from neuroadapt_ctrl.systems import double_pendulum
    >>> ex = double_pendulum.paper_example()
    >>> float(ex.timepts[-1]), ex.adaptive.sys.nstates   # 4 + 4 + 4 + 576
    (30.0, 588)
    """

    timepts: np.ndarray
    adaptive: Case
    nominal: Case
    ideal: Case
    loop: Any
