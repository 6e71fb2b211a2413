"""Choose the test files of CI's tests_without_numba step.

Without numba the kernels are the same functions run by Python, so the
step need not run the whole fast lane again: it needs the doctests and the
test files that together reach every line of the package that the whole
fast lane reaches on the numpy path.  This script measures that and prints
the choice:

    NEUROADAPT_NO_NUMBA=1 python -m coverage run --rcfile=RC -m pytest \\
        -p no:cacheprovider -m "not slow" --durations=0 > DURATIONS
    python .ci/numpy_leg.py DATA DURATIONS

with RC a coverage config of ``source = neuroadapt_ctrl``,
``dynamic_context = test_function`` and ``data_file = DATA``.  coverage
names a test function's lines after it (``test_loop.test_x``); the lines
of the doctests and of importing the package have no name, and the step
runs every doctest.  The script adds test files greedily, the most new
lines per second first, until they reach every named line, then prints
the files and the time they take against the whole lane's.
"""

import collections
import re
import sys

import coverage


def line_sets(data_file):
    """{test file: {(source file, line)}}; '' for the unnamed lines."""
    data = coverage.CoverageData(data_file)
    data.read()
    reached = collections.defaultdict(set)
    for source in data.measured_files():
        for line, contexts in data.contexts_by_lineno(source).items():
            for context in contexts:
                name = f"tests/{context.split('.')[0]}.py" if context else ''
                reached[name].add((source, line))
    return reached


def durations(path):
    """{file: seconds} from pytest's ``--durations=0`` report."""
    seconds = collections.Counter()
    pattern = re.compile(r"^([\d.]+)s (?:call|setup|teardown)\s+(\S+?)::")
    for line in open(path):
        match = pattern.match(line)
        if match:
            seconds[match.group(2)] += float(match.group(1))
    return seconds


def choose(reached, seconds):
    """The greedy cover: [(file, new lines, seconds)]."""
    covered = set(reached.pop('', set()))
    needed = set().union(*reached.values()) - covered
    chosen = []
    while needed:
        best = max(reached, key=lambda f: len(reached[f] & needed)
                   / (seconds.get(f, 0.0) + 0.5))
        new = reached.pop(best) & needed
        needed -= new
        chosen.append((best, len(new), seconds.get(best, 0.0)))
    return chosen


def main(data_file, durations_file):
    reached, seconds = line_sets(data_file), durations(durations_file)
    total = sum(seconds.values())
    doctests = sum(s for f, s in seconds.items() if not f.startswith('tests/'))
    chosen = choose(reached, seconds)
    for name, new, time in sorted(chosen):
        print(f"{name:40s} {new:5d} new lines  {time:6.1f} s")
    spent = doctests + sum(time for _, _, time in chosen)
    print(f"doctests {doctests:.0f} s + {len(chosen)} files: {spent:.0f} s "
          f"of the whole lane's {total:.0f} s (with coverage's overhead)")


if __name__ == '__main__':
    main(*sys.argv[1:])
