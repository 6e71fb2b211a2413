"""A closed loop and its initial state: what a sweep, a study or a
baseline simulates."""

from dataclasses import dataclass
from typing import Any

import numpy as np
import control as ct

from ._validation import _short, check_block_params, initial_state

__all__ = ["Case"]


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

    def simulate(self, timepts, U=0.0, **kwargs):
        """Shorthand for `ct.input_output_response` of this case.

        Parameters
        ----------
        timepts : array_like
            Time grid.
        U : array_like, optional
            The system's inputs (python-control's ``U``, or ``inputs=``);
            default zero.
        **kwargs
            Passed to `ct.input_output_response` (with the case's
            ``params`` unless given).

        Returns
        -------
        TimeResponseData
        """
        if 'inputs' in kwargs:      # python-control's other name for U
            if not (np.isscalar(U) and U == 0.0):
                raise TypeError("simulate() got the inputs twice (as U and "
                                "as inputs)")
            U = kwargs.pop('inputs')
        if self.params is not None:
            kwargs.setdefault('params', self.params)
        return ct.input_output_response(self.sys, timepts, U, self.X0,
                                        **kwargs)
