"""Benchmark: the paper's loops as digital controllers, nac.simulate
against python-control.

Each paper example sampled at 1 kHz (``paper_example(dt=0.001)``, the
damped weight step, 4 RK4 substeps of the plant per sample) over 10 s,
simulated (a) by ``ct.input_output_response`` on the block diagram
(``loop.diagram``: python-control's interconnect, every block in Python),
(b) by ``ct.input_output_response`` on ``loop.sys`` (the same blocks,
fused: one pass per sample, Python), (c) by `nac.simulate` on the Python
path and (d) compiled (numba).  Prints medians, the ratios against (a), and
the largest difference of each run from (a) (states and outputs but
``solver_rate``, a ratio of rounding errors at convergence).

    python benchmarks/sampled.py [--repeat 3] [--tfinal 10]

Timings go to stdout only; the tests check the trajectories, not the time.
"""

import argparse
import time
import warnings

import numpy as np
import control as ct

import neuroadapt_ctrl as nac
from neuroadapt_ctrl import _kernels
from neuroadapt_ctrl.systems import double_pendulum, van_der_pol

from run import median_time     # the benchmarks' one timer


def difference(resp, ref):
    keep = [i for i, label in enumerate(ref.output_labels)
            if label != 'solver_rate']
    return max(np.abs(resp.states - ref.states).max(),
               np.abs(resp.outputs[keep] - ref.outputs[keep]).max())


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeat', type=int, default=3)
    parser.add_argument('--tfinal', type=float, default=10.0)
    parser.add_argument('--dt', type=float, default=0.001)
    args = parser.parse_args()
    print(f"numba: {_kernels.available()}; {args.tfinal:g} s at "
          f"dt = {args.dt:g} s; medians of {args.repeat}")
    for name, module in (('van_der_pol', van_der_pol),
                         ('double_pendulum', double_pendulum)):
        with warnings.catch_warnings():
            warnings.simplefilter('ignore', UserWarning)
            ex = module.paper_example(dt=args.dt)
        T = args.dt * np.arange(round(args.tfinal / args.dt) + 1)
        X0 = ex.adaptive.X0
        runs = {
            'python-control, block diagram': lambda: ct.input_output_response(
                ex.loop.diagram, T, 0, X0, return_x=True),
            'python-control, loop.sys (fused)': lambda:
                ct.input_output_response(ex.loop.sys, T, 0, X0,
                                         return_x=True),
            'nac.simulate, Python path': lambda: nac.simulate(
                ex.loop.sys, T, 0, X0, compiled=False, return_states=True),
        }
        if _kernels.available():
            start = time.perf_counter()
            nac.simulate(ex.loop.sys, T[:3], 0, X0, compiled=True)
            print(f"\n{name}: first compiled call (compile or cache load) "
                  f"{time.perf_counter() - start:.2f} s")
            runs['nac.simulate, compiled'] = lambda: nac.simulate(
                ex.loop.sys, T, 0, X0, compiled=True, return_states=True)
        else:
            print(f"\n{name}:")
        base, ref = None, None
        for label, fun in runs.items():
            # python-control's own runs are long: fewer repeats of them
            repeat = 1 if label.startswith('python-control') else args.repeat
            seconds, resp = median_time(fun, repeat)
            if base is None:
                base, ref = seconds, resp
            print(f"  {label:34s} {seconds:9.3f} s  x{base / seconds:7.1f}  "
                  f"max diff {difference(resp, ref):.1e}  "
                  f"({1e6 * seconds / T.size:.0f} us per sample)")


if __name__ == '__main__':
    main()
