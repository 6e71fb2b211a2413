"""The events of a run where the control solve failed and the safe control
was applied (``on_failure='fallback'``, the default)."""

from dataclasses import dataclass

import numpy as np
import control as ct

from .solver import SolverStatus

__all__ = ['FallbackReport', 'fallback_report', 'FallbackWarning']


class FallbackWarning(RuntimeWarning):
    """A control solve failed and the loop went on on the safe control.

    Issued once per run, at the first failure, with its cause
    (``on_failure='fallback'``, the default); `fallback_report` lists every
    event of the run.

    Examples
    --------
    >>> import neuroadapt_ctrl as nac
    >>> issubclass(nac.FallbackWarning, RuntimeWarning)
    True
    """


@dataclass(frozen=True)
class FallbackReport:
    """The fallback events of one run (see `fallback_report`).

    Parameters
    ----------
    starts, ends : ndarray
        Time of each event's first failed sample, and of the first sample
        after it where the solve converged again (the run's last time for
        an event still open at the end).
    causes : tuple of SolverStatus
        The status at each event's first sample.
    span : float
        The run's duration.

    Examples
    --------
    >>> import numpy as np
    >>> from neuroadapt_ctrl import FallbackReport, SolverStatus
    >>> report = FallbackReport(np.array([1.0]), np.array([1.5]),
    ...                         (SolverStatus.NOT_CONVERGED,), 10.0)
    >>> report.count, float(report.durations[0]), float(report.fraction)
    (1, 0.5, 0.05)
    """

    starts: np.ndarray
    ends: np.ndarray
    causes: tuple
    span: float

    @property
    def count(self):
        """Number of events."""
        return len(self.starts)

    @property
    def durations(self):
        """Length of each event."""
        return self.ends - self.starts

    @property
    def fraction(self):
        """Share of the run spent on the safe control."""
        return float(self.durations.sum() / self.span) if self.span > 0 \
            else 0.0

    def __str__(self):
        if not self.count:
            return "the control solve converged at every sample"
        shown = ", ".join(
            f"{start:.4g} to {end:.4g} ({cause.name.lower()})"
            for start, end, cause in list(zip(self.starts, self.ends,
                                              self.causes))[:5])
        more = f", and {self.count - 5} more" if self.count > 5 else ""
        return (f"{self.count} fallback event(s), {100 * self.fraction:.3g} % "
                f"of the run on the safe control (networks off, weights "
                f"held): {shown}{more}")


def fallback_report(resp):
    """When a run applied the safe control, and for how long.

    Reads the ``solver_status`` output at the response's samples, so an
    event shorter than the sample spacing between two samples is not seen.

    Parameters
    ----------
    resp : TimeResponseData
        A simulation of an adaptive loop (output ``solver_status``).

    Returns
    -------
    FallbackReport

    Examples
    --------
    A solve allowed one iteration fails at every sample of the paper's
    Van der Pol loop: the run goes on, on the safe control.

    >>> import numpy as np
    >>> import control as ct
    >>> import neuroadapt_ctrl as nac
    >>> from neuroadapt_ctrl.systems import van_der_pol
    >>> ex = van_der_pol.paper_example(tfinal=2.0)
    >>> resp = ct.input_output_response(
    ...     ex.adaptive.sys, ex.timepts, 0, ex.adaptive.X0,
    ...     params={'nac_maxiter': 1, 'nac_tol': 1e-15})
    >>> report = nac.fallback_report(resp)
    >>> report.count >= 1, report.fraction > 0.9
    (True, True)
    """
    from .analysis import signal
    try:
        status = signal(resp, 'solver_status')
    except ct.ControlArgument:
        raise ct.ControlArgument(
            "resp: no solver_status output; expected a simulation of an "
            "adaptive loop") from None
    time = np.asarray(resp.time, dtype=float)
    failed = np.asarray(status) != 0
    edges = np.diff(np.concatenate([[False], failed, [False]]).astype(int))
    first, after = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    ends = np.where(after < time.size, time[np.minimum(after, time.size - 1)],
                    time[-1])
    causes = tuple(SolverStatus(int(status[i])) for i in first)
    return FallbackReport(time[first], ends, causes,
                          float(time[-1] - time[0]) if time.size else 0.0)
