"""The events of a run where the control solve failed and the safe control
was applied (``on_failure='fallback'``, the default)."""

from dataclasses import dataclass

import numpy as np
import control as ct

from .solver import SolverStatus

__all__ = ['FallbackReport', 'fallback_report', 'FallbackWarning']

#: A report whose samples leave the share on the safe control uncertain by
#: more than this (of the run) says how far they bound it
COARSE = 0.01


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
    before, last : ndarray, optional
        Time of the sample before each event's first failed one, and of
        its last failed sample: the event began after ``before`` and ended
        after ``last``, so the samples bound its length between ``last -
        starts`` and ``ends - before`` (`fraction_bounds`).  Default: the
        event as sampled (``starts`` and ``ends``).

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
    before: np.ndarray = None
    last: np.ndarray = None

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

    @property
    def fraction_bounds(self):
        """The least and the most share of the run the samples allow on
        the safe control (an event may start after the sample before its
        first failed one, and end after its last failed one)."""
        if not self.span > 0:
            return 0.0, 0.0
        before = self.starts if self.before is None else self.before
        last = self.ends if self.last is None else self.last
        return (float((last - self.starts).sum() / self.span),
                float(min((self.ends - before).sum() / self.span, 1.0)))

    def __str__(self):
        if not self.count:
            # a fallback between two samples is in no sample: the run's
            # FallbackWarning may have named one all the same
            return ("the control solve converged at every sample (an event "
                    "between two samples is not seen here)")
        low, high = self.fraction_bounds
        # samples too sparse to time the events: say how far they bound it
        bounds = "" if high - low <= COARSE else (
            f" (between {100 * low:.3g} and {100 * high:.3g} %: the events "
            f"are seen at the response's samples only; evaluation_times "
            f"more dense time them closer)")
        shown = ", ".join(
            f"{start:.4g} to {end:.4g} ({cause.name.lower()})"
            for start, end, cause in list(zip(self.starts, self.ends,
                                              self.causes))[:5])
        more = f", and {self.count - 5} more" if self.count > 5 else ""
        return (f"{self.count} fallback event(s), {100 * self.fraction:.3g} % "
                f"of the run on the safe control{bounds} (networks off, "
                f"weights held): {shown}{more}")


def fallback_report(resp):
    """When a run applied the safe control, and for how long.

    Reads the ``solver_status`` output at the response's samples, so an
    event shorter than the sample spacing between two samples is not seen,
    and each event's length is known only to within the samples around it:
    ``fraction`` reads it from its first failed sample to the next
    converged one, ``fraction_bounds`` gives the least and the most the
    samples allow (a run sampled at its ends only may be anywhere from 0
    to 100 % on the safe control).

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
                          float(time[-1] - time[0]) if time.size else 0.0,
                          time[np.maximum(first - 1, 0)], time[after - 1])
