"""The common shape of a paper example."""

from dataclasses import dataclass
from typing import Any

import numpy as np
import control as ct

__all__ = ['Case', 'PaperExample']


@dataclass(frozen=True)
class Case:
    """A closed loop with no external input and its initial state.

    ``ct.input_output_response(case.sys, timepts, 0, case.X0)`` simulates it.
    """

    sys: ct.InputOutputSystem
    X0: np.ndarray

    def simulate(self, timepts, **kwargs):
        """Shorthand for `ct.input_output_response` of this case."""
        return ct.input_output_response(self.sys, timepts, 0, self.X0, **kwargs)


@dataclass(frozen=True)
class PaperExample:
    """One of the paper's examples, ready to simulate.

    Attributes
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
    """

    timepts: np.ndarray
    adaptive: Case
    nominal: Case
    ideal: Case
    loop: Any
