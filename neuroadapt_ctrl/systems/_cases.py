"""The common shape of a paper example."""

from dataclasses import dataclass
from typing import Any

import numpy as np
import control as ct

from ..case import Case

__all__ = ["Case", "PaperExample"]


def time_grid(tfinal, npoints, dt=None):
    """The examples' time grid ``linspace(0, tfinal, npoints)``, checked; a
    sampled example's (`dt`) is its samples, ``dt * arange(...)``."""
    from .._validation import positive_float, positive_int
    from ..sampled import check_period
    tfinal = positive_float(tfinal, 'tfinal')
    npoints = positive_int(npoints, 'npoints')
    if dt is not None:
        dt = check_period(dt)
        return dt * np.arange(round(tfinal / dt) + 1)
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
