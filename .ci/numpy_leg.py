"""Choose the tests of CI's tests_without_numba step.

Without numba the kernels are the same functions run by Python, so the
step need not run the whole fast lane again: it needs the tests that
together reach every line of the package that the whole fast lane reaches
on the numpy path.  This script measures that and writes the choice to
``.ci/numpy_leg.txt``, one test per line:

    python -m pip install pytest-cov
    NEUROADAPT_NO_NUMBA=1 python -m pytest -p no:cacheprovider \\
        -m "not slow" --cov=neuroadapt_ctrl --cov-context=test \\
        --cov-report= --durations=0 > durations.txt
    python .ci/numpy_leg.py .coverage durations.txt

A test is a test function with all its parameters, or a doctest.  The
script adds tests greedily, the most new lines per second first, until
they reach every line the whole lane reaches, and prints the time they
take against the whole lane's.  Rerun it when the tests or the package
change much; a test it names that no longer exists fails the step.
"""

import collections
import pathlib
import re
import sys

import coverage

CHOICE = pathlib.Path(__file__).with_name('numpy_leg.txt')


def test_of(nodeid):
    """``tests/test_x.py::test_y`` of ``tests/test_x.py::test_y[3]``."""
    return nodeid.split('[')[0]


def line_sets(data_file):
    """{test: {(source file, line)}}; '' for the lines of collection."""
    data = coverage.CoverageData(data_file)
    data.read()
    reached = collections.defaultdict(set)
    for source in data.measured_files():
        for line, contexts in data.contexts_by_lineno(source).items():
            for context in contexts:
                nodeid = context.rsplit('|', 1)[0]
                reached[test_of(nodeid) if nodeid else ''].add((source, line))
    return reached


def durations(path):
    """{test: seconds} from pytest's ``--durations=0`` report."""
    seconds = collections.Counter()
    pattern = re.compile(r"^([\d.]+)s (?:call|setup|teardown)\s+(\S+)")
    for line in open(path):
        match = pattern.match(line)
        if match:
            seconds[test_of(match.group(2))] += float(match.group(1))
    return seconds


def choose(reached, seconds):
    """The greedy cover, in the order chosen: [(test, new lines)]."""
    needed = set().union(*reached.values()) - reached.pop('', set())
    chosen = []
    while needed:
        best = max(reached, key=lambda test: len(reached[test] & needed)
                   / (seconds.get(test, 0.0) + 0.01))
        new = reached.pop(best) & needed
        needed -= new
        chosen.append((best, len(new)))
    return chosen


def main(data_file, durations_file):
    reached, seconds = line_sets(data_file), durations(durations_file)
    lines = len(set().union(*reached.values()))
    if not lines or not seconds:
        sys.exit(f"no coverage in {data_file} or no durations in "
                 f"{durations_file}: run the lane as above first")
    chosen = choose(reached, seconds)
    spent = sum(seconds.get(test, 0.0) for test, _ in chosen)
    CHOICE.write_text(''.join(f"{test}\n" for test in sorted(
        test for test, _ in chosen)))
    print(f"{len(chosen)} tests reach the {lines} lines the fast lane "
          f"reaches; {spent:.0f} s of its {sum(seconds.values()):.0f} s "
          f"(under coverage); written to {CHOICE}")


if __name__ == '__main__':
    main(*sys.argv[1:])
