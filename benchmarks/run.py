"""Benchmark: the paper's loops in every mode, against numpy yardsticks.

Times, in one run and on one machine, (a) the block diagram through
``ct.interconnect`` and ``ct.input_output_response`` (``loop.diagram``;
fixed-step RK4, dt = 0.01, and the default integrator), (b) the fused loop
(``loop.sys``) on the Python path and with its right-hand side compiled,
(c) `nac.simulate` compiled whole and on the Python path, (d) three numpy scripts of the method
(``careful.py``, hand-specialised, the fastest here and the one the ratios
are against; ``plain.py``, the lean script (Kronecker products by ``np.outer``);
``baseline.py``, naive), and python-control's own cost with trivial blocks
(the ceiling of every ratio through it); checks that they give the same
trajectories; prints medians and ratios; the first compiled simulation in
a new process, with an empty and a filled compile cache; then the cost of
one control solve, and how the cost grows with the basis size, the number
of channels and the horizon.

    python benchmarks/run.py [--repeat 3] [--horizon-scale 1.0] [--loops-only]
                             [--no-first-call]

Timings go to stdout only; the tests check the trajectories, not the time.
"""

import argparse
import copy
import os
import subprocess
import tempfile
import statistics
import sys
import time
import timeit
from pathlib import Path

import numpy as np
import control as ct

sys.path.insert(0, str(Path(__file__).parent))
import baseline     # noqa: E402
import careful      # noqa: E402
import plain        # noqa: E402

import neuroadapt_ctrl as nac   # noqa: E402
from neuroadapt_ctrl import _kernels   # noqa: E402
from neuroadapt_ctrl.solver import MAX_CONDITION, invert_control_map  # noqa: E402
from neuroadapt_ctrl.systems import double_pendulum, van_der_pol  # noqa: E402

RK4 = dict(solve_ivp_method=nac.RK4, solve_ivp_kwargs={'step': 0.01})


def median_time(fun, repeat):
    times, result = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        result = fun()
        times.append(time.perf_counter() - start)
    return statistics.median(times), result


def grid(tfinal):
    return np.arange(0.0, tfinal + 1e-9, 0.01)


def simulate(sys, X0, T, **kwargs):
    return ct.input_output_response(sys, T, 0, X0, **kwargs)


def direct(sys, X0, T):
    """`nac.simulate` with RK4, dt = 0.01: the same results as `simulate`
    with `RK4`, without python-control's cost per evaluation."""
    return nac.simulate(sys, T, 0, X0, step=0.01)


def trivial_copy(sys):
    """The same interconnection with every block replaced by a trivial one.

    Same signals, states and wiring; state blocks have zero derivatives and
    output their state, static blocks output the sum of their inputs (so
    that signals settle in as many passes as in the real loop).  Simulating
    it measures what python-control and scipy cost by themselves.  (The
    1 + sum makes outputs non-zero even at a zero state.)
    """
    blocks = []
    for block in sys.syslist:
        if block.nstates and block.outfcn is None:
            zeros = np.zeros(block.nstates)
            new = ct.nlsys(lambda t, x, u, p, z=zeros: z, None,
                           states=block.nstates, inputs=block.ninputs,
                           outputs=block.noutputs, name=block.name)
        else:
            new = ct.nlsys(None, lambda t, x, u, p, k=block.noutputs:
                           np.full(k, 1.0 + u.sum()), inputs=block.ninputs,
                           outputs=block.noutputs, name=block.name)
        blocks.append(new)
    floor = copy.copy(sys)
    floor.syslist = blocks
    return floor


def compare_loop(name, module, yardsticks, tfinal, repeat):
    """All modes of one paper loop; returns the rows printed.

    `yardsticks`: (label, function of tfinal) pairs, plain numpy scripts;
    the first is the one the ratios are against.
    """
    T = grid(tfinal)
    ex = module.paper_example(tfinal=tfinal)
    slow = module.paper_example(tfinal=tfinal, compiled=False)
    X0 = ex.adaptive.X0
    fused = nac.fuse(ex.adaptive.sys)
    fused_python = nac.fuse(ex.adaptive.sys, compiled=False)
    fused_slow = nac.fuse(slow.adaptive.sys, compiled=False)
    diagram, slow_diagram = ex.loop.diagram, slow.loop.diagram
    for system in (diagram, fused, fused_python):   # compile first
        simulate(system, X0, T[:3], **RK4)
    direct(ex.adaptive.sys, X0, T[:3])
    nac.simulate(ex.adaptive.sys, T[:3], 0, X0, method='RK45')

    scripts = []
    for label, script in yardsticks:
        seconds, (_, x, *_) = median_time(lambda: script(tfinal), repeat)
        scripts.append((label, seconds, x))
    base = scripts[0][1]
    modes = [
        ('block diagram, RK4', diagram, RK4),
        ('block diagram, RK4, uncompiled kernels', slow_diagram, RK4),
        ('block diagram, default integrator', diagram, {}),
        ('loop.sys (fused), RK4, Python path', ex.adaptive.sys, RK4),
        ('loop.sys (fused), default integrator', ex.adaptive.sys, {}),
        ('fused, RK4, compiled right-hand side', fused, RK4),
        ('fused, RK4, uncompiled kernels', fused_slow, RK4),
        ('fused, default integrator, compiled', fused, {}),
        ('nac.simulate, Python path', fused_python, 'python'),
        ('nac.simulate, compiled', ex.adaptive.sys, 'compiled'),
        ('nac.simulate, RK45, Python path', fused_python, 'python RK45'),
        ('nac.simulate, RK45, compiled', ex.adaptive.sys, 'compiled RK45'),
    ]
    results = {}
    print(f"\n{name}, {tfinal:g} s (medians of {repeat}; ratios against "
          f"{scripts[0][0]}):")
    print(f"  {'mode':40s} {'time (s)':>9s} {'ratio':>9s}")
    for label, seconds, _ in scripts:
        print(f"  {label:40s} {seconds:9.3f} {base / seconds:8.1f}x")
    for label, system, how in modes:
        if how == 'python':
            run = lambda: nac.simulate(system, T, 0, X0, step=0.01,  # noqa: E731
                                       compiled=False)
        elif how == 'compiled':
            run = lambda: direct(system, X0, T)     # noqa: E731
        elif how == 'python RK45':
            run = lambda: nac.simulate(system, T, 0, X0, method='RK45',  # noqa: E731
                                       compiled=False)
        elif how == 'compiled RK45':    # as 'compiled': where it can be
            run = lambda: nac.simulate(system, T, 0, X0, method='RK45')  # noqa: E731
        else:
            run = lambda: simulate(system, X0, T, **how)    # noqa: E731
        seconds, resp = median_time(run, repeat)
        results[label] = (seconds, resp)
        print(f"  {label:40s} {seconds:9.3f} {base / seconds:8.1f}x")
    # What python-control and scipy cost alone: the ceilings of the ratios
    floors = [
        ('floor: same wiring, trivial blocks, RK4', trivial_copy(diagram)),
        ('floor: one trivial system, RK4', ct.nlsys(
            lambda t, x, u, p, z=np.zeros(X0.size): z, None,
            states=X0.size, inputs=0, outputs=X0.size)),
    ]
    floors_seen = {}
    for label, system in floors:
        seconds, _ = median_time(lambda: simulate(system, X0, T, **RK4), repeat)
        floors_seen[label] = seconds
        print(f"  {label:40s} {seconds:9.3f} {base / seconds:8.1f}x"
              f"  (ceiling)")
    x_rk4 = nac.signals(results['block diagram, RK4'][1], 'x')
    checks = {f'{label} vs block diagram (RK4)': np.abs(x - x_rk4).max()
              for label, _, x in scripts}
    for label in ('loop.sys (fused), RK4, Python path',
                  'fused, RK4, compiled right-hand side',
                  'nac.simulate, Python path', 'nac.simulate, compiled',
                  'block diagram, RK4, uncompiled kernels'):
        checks[f'{label} vs block diagram (RK4)'] = np.abs(
            nac.signals(results[label][1], 'x') - x_rk4).max()
    checks['RK45: compiled vs Python path'] = np.abs(
        nac.signals(results['nac.simulate, RK45, compiled'][1], 'x')
        - nac.signals(results['nac.simulate, RK45, Python path'][1], 'x')).max()
    checks['default integrator vs RK4 (accuracy)'] = np.abs(
        nac.signals(results['block diagram, default integrator'][1], 'x')
        - x_rk4).max()
    for label, value in checks.items():
        print(f"  max |x difference|, {label:58s} {value:.1e}")
    ours = results['nac.simulate, compiled'][0]
    for label, seconds, _ in scripts:
        print(f"  nac.simulate, compiled: {seconds / ours:6.1f}x {label}")
    evaluations = 4 * (len(T) - 1)
    floor = floors_seen['floor: one trivial system, RK4']
    print(f"  per right-hand side: compiled {1e6 * ours / evaluations:.1f} us"
          f" in all; fused compiled through python-control "
          f"{1e6 * results['fused, RK4, compiled right-hand side'][0] / evaluations:.0f}"
          f" us, of which python-control's own {1e6 * floor / evaluations:.0f} us")
    return base, results


def _first_run_code(module_name, tfinal):
    """A script printing the seconds of a paper loop's first compiled
    simulation in its process, import included."""
    return (f"import time; t = time.perf_counter(); import neuroadapt_ctrl as "
            f"nac; from neuroadapt_ctrl.systems import {module_name} as m; "
            f"ex = m.paper_example(tfinal={tfinal}); nac.simulate("
            f"ex.adaptive.sys, ex.timepts, 0, ex.adaptive.X0, compiled=True); "
            f"print(time.perf_counter() - t)")


def first_call(module_name, tfinal, other):
    """Seconds of the first compiled simulation in a new process: with an
    empty compile cache (it compiles the kernels and the loop), with it
    filled (it loads), and as a new kind of loop (the cache filled by the
    `other` paper loop: the kernels there, this loop's code not)."""
    def run(code, cache):
        env = dict(os.environ, NEUROADAPT_CACHE_DIR=cache,
                   NUMBA_CACHE_DIR=cache)
        return float(subprocess.run(
            [sys.executable, '-c', code], env=env, check=True,
            capture_output=True, text=True).stdout.split()[-1])
    code = _first_run_code(module_name, tfinal)
    with tempfile.TemporaryDirectory() as cache:
        cold, warm = run(code, cache), run(code, cache)
    with tempfile.TemporaryDirectory() as cache:
        run(_first_run_code(*other), cache)
        new = run(code, cache)
    return cold, warm, new


def solve_cost(repeat):
    """Microseconds of one pendulum control solve, at t = 20 s."""
    ex = double_pendulum.paper_example()
    resp = simulate(nac.fuse(ex.adaptive.sys), ex.adaptive.X0,
                    np.linspace(0, 20, 3))
    sys = ex.loop.diagram
    sys._update_params({})
    inputs, _ = sys._compute_static_io(20.0, resp.states[:, -1], np.zeros(0))
    names = [block.name for block in sys.syslist]
    first = sum(s.ninputs for s in sys.syslist[:names.index('controller')])
    number, repeats = 300, max(3, repeat)

    def per_call(fun):
        fun()
        samples = timeit.repeat(fun, number=number, repeat=repeats)
        return 1e6 * statistics.median(samples) / number

    print("\none control solve of the pendulum at t = 20 s (median us):")
    for compiled in (True, False):
        if compiled and not _kernels.available():
            continue
        ctrl = nac.create_model_following_controller(
            ex.loop.nominal_model, ex.loop.split, ex.loop.networks, K=5.0,
            compiled=compiled)
        u = inputs[first:first + ctrl.ninputs]
        params = dict(ctrl.params)
        clock = iter(range(10 ** 9))      # a new time each call: no cache hit
        micro = per_call(lambda: ctrl.outfcn(next(clock), [], u, params))
        iterations = int(ctrl.outfcn(-2.0, [], u, params)[-4])
        label = 'compiled' if compiled else 'uncompiled'
        print(f"  block output, {label:10s} (f*, f0, H, network output, "
              f"solve): {micro:6.1f} us  ({iterations} iterations)")
    # the kernel alone: H, network output and fixed-point solve
    split, n = ex.loop.split, ex.loop.split.nstates
    x = u[:n]
    fstar = ex.loop.nominal_model.updfcn(20.0, u[2 * n:3 * n],
                                         u[3 * n:3 * n + 2], {})
    f0 = split.f0(20.0, x, {})
    G = split.G(20.0, x, {})
    layout, tables, objects = ex.loop.networks.kernel_data(2)
    Ginv = invert_control_map(G)
    for label, kernels in (('compiled', _kernels.compiled),
                           ('uncompiled', _kernels.plain)):
        if label == 'compiled' and not _kernels.available():
            continue
        micro = per_call(lambda: kernels.solve(
            u, fstar, f0, G, Ginv, np.ones(2), 5.0 * np.eye(n), 1e-10, 100,
            False, MAX_CONDITION, 2, layout, tables, objects, None, None))
        print(f"  {label} kernel alone (H, network output, solve):"
              f"      {micro:6.1f} us")


def scaling_basis(repeat, tfinal):
    """Fused pendulum loop, RK4, with bases from 27 to 6561 terms."""
    print(f"\ncost against basis size (pendulum, fused, RK4, {tfinal:g} s):")
    T = grid(tfinal)
    specs = {
        27: dict(state='first2', control='trig', only_u0=True),
        144: dict(state='first2', control='sin'),
        1296: dict(state='all4', control='sin'),
        6561: dict(state='all4', control='trig'),
    }
    first = None
    for size, spec in specs.items():
        ex = double_pendulum.paper_example(tfinal=tfinal)
        nominal = ex.loop.nominal_model
        networks = _pendulum_networks(**spec)
        assert networks.nweights == 4 * size
        loop = nac.create_adaptive_loop(
            double_pendulum.create_plant(), nominal,
            double_pendulum.create_nominal_controller(nominal), networks,
            split=double_pendulum.create_split(nominal),
            reference=double_pendulum.create_reference(), K=5.0, gamma=20.0)
        fused = nac.fuse(loop.sys)
        X0 = loop.initial_state(np.zeros(4))
        simulate(fused, X0, T[:3], **RK4)
        seconds, _ = median_time(lambda: simulate(fused, X0, T, **RK4), repeat)
        first = first or (size, seconds)
        print(f"  {size:5d} terms x 4 channels: {seconds:7.3f} s   "
              f"{seconds / first[1]:5.2f}x the time for "
              f"{size / first[0]:5.1f}x the terms")


def _pendulum_networks(state, control, only_u0=False):
    states = [{0: 'trig', 1: 'trig'}, {2: 'trig', 3: 'trig'}]
    if state == 'all4':
        states = [{i: 'trig' for i in range(4)}] * 2
    controls = dict(u={0: control, 1: control}, us={0: control, 1: control})
    if only_u0:
        controls = dict(u={0: control})
    bases = [nac.KroneckerBasis(x=s, **controls) for s in states]
    return nac.ChannelNetworks([bases[0], bases[0], bases[1], bases[1]])


def scaling_channels(repeat, tfinal):
    """n decoupled plants x_i' = -x_i + u_i + 0.5 sin x_i, n = 1 .. 16."""
    print(f"\ncost against channels (n decoupled scalar plants, fused, RK4, "
          f"{tfinal:g} s):")
    T = grid(tfinal)
    base_time = None
    for n in (1, 4, 16):
        def model(t, x, u, p):
            return -x + u
        names = [f'x[{i}]' for i in range(n)]
        plant = ct.nlsys(lambda t, x, u, p: model(t, x, u, p) + 0.5 * np.sin(x),
                         None, states=names, outputs=names,
                         inputs=[f'u[{i}]' for i in range(n)], name='plant')
        nominal = ct.nlsys(model, None, states=[f'xn[{i}]' for i in range(n)],
                           outputs=[f'xn[{i}]' for i in range(n)],
                           inputs=[f'un[{i}]' for i in range(n)],
                           name='nominal_model')
        ctrl = nac.create_lqr_controller(nominal, np.eye(n), np.eye(n))
        nets = nac.ChannelNetworks([nac.KroneckerBasis(x={i: 'trig'},
                                                       u={i: 'sin'})
                                    for i in range(n)])
        loop = nac.create_adaptive_loop(plant, nominal, ctrl, nets,
                                        split=nac.ModelSplit(
                                            lambda t, x, p: -x, np.eye(n),
                                            n, n))
        fused = nac.fuse(loop.sys)
        X0 = loop.initial_state(np.ones(n))
        simulate(fused, X0, T[:3], **RK4)
        seconds, _ = median_time(lambda: simulate(fused, X0, T, **RK4), repeat)
        base_time = base_time or seconds
        print(f"  {n:3d} channels: {seconds:7.3f} s   relative to 1: "
              f"{seconds / base_time:5.2f}")


def scaling_horizon(repeat):
    print("\ncost against horizon (Van der Pol, fused, RK4):")
    per_second = None
    for tfinal in (5.0, 10.0, 20.0):
        ex = van_der_pol.paper_example(tfinal=tfinal)
        fused = nac.fuse(ex.adaptive.sys)
        T = grid(tfinal)
        simulate(fused, ex.adaptive.X0, T[:3], **RK4)
        seconds, _ = median_time(
            lambda: simulate(fused, ex.adaptive.X0, T, **RK4), repeat)
        per_second = per_second or seconds / tfinal
        print(f"  {tfinal:5.1f} s: {seconds:7.3f} s   time per simulated "
              f"second relative to 5 s: {seconds / tfinal / per_second:5.2f}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeat', type=int, default=3)
    parser.add_argument('--horizon-scale', type=float, default=1.0,
                        help='scale the paper horizons (15 s, 30 s)')
    parser.add_argument('--no-first-call', action='store_true',
                        help='skip the compile-time runs in new processes')
    parser.add_argument('--loops-only', action='store_true',
                        help='the two paper loops only (no solve cost or '
                             'scaling sections)')
    args = parser.parse_args()
    print(f"numba kernels: {'on' if _kernels.available() else 'off'}")
    a, b = np.ones(3), np.ones(2)
    kron = 1e6 * min(timeit.repeat(lambda: np.kron(a, b), number=2000,
                                   repeat=5)) / 2000
    print(f"np.kron of two small vectors here: {kron:.1f} us a call (the "
          f"baseline's main cost)")
    scale = args.horizon_scale
    compare_loop('Van der Pol', van_der_pol, [
        ('careful numpy (careful.py), RK4', careful.van_der_pol),
        ('plain numpy script (plain.py), RK4', plain.van_der_pol),
        ('naive numpy (baseline.py), RK4', baseline.van_der_pol)],
        van_der_pol.TFINAL * scale, args.repeat)
    compare_loop('double inverted pendulum', double_pendulum, [
        ('careful numpy (careful.py), RK4', careful.double_pendulum),
        ('plain numpy script (plain.py), RK4', plain.double_pendulum),
        ('naive numpy (baseline.py), RK4', baseline.double_pendulum)],
        double_pendulum.TFINAL * scale, args.repeat)
    if _kernels.available() and not args.no_first_call:
        print("\nfirst compiled simulation in a new process (s), import "
              "included:")
        loops = (('van_der_pol', 15.0), ('double_pendulum', 30.0))
        for (module_name, tfinal), other in zip(loops, loops[::-1]):
            cold, warm, new = first_call(module_name, tfinal, other)
            print(f"  {module_name:16s} empty cache (compiles) {cold:6.1f}"
                  f"   filled cache (loads) {warm:5.2f}   a new kind of "
                  f"loop (the other's kernels cached) {new:5.1f}")
    if args.loops_only:
        return
    solve_cost(args.repeat)
    scaling_basis(args.repeat, 2.0)
    scaling_channels(args.repeat, 5.0)
    scaling_horizon(args.repeat)


if __name__ == '__main__':
    main()
