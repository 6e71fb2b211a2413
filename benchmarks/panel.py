"""Run the development panel (benchmarks/panel/) and print one table.

For each plant and state channel: the max |x - xn| over the last third of
the run, xn the nominal model under the nominal controller (the LQR on the
nominal model), for

(a) the nominal controller alone on the plant (``loop.nominal_case``),
(b) the integral-action LQR alone on the plant,
(c) the adaptive loop: ``nac.augment`` when the package has it, otherwise
    today's documented first try (one `ChannelNetworks` network on every
    channel on the quick start's basis, ``'trig'`` on every state and
    every slack control, ``nac.design_slack`` at the operating point,
    default gains, ``nac.create_adaptive_loop``),

and whether (c) ran to the end on its first try (else the exception type
and the first line of its message).  Then the offset |x - command| at the
end of each held command (the last held five times as long, to settle),
integral LQR alone against the adaptive loop
whose nominal controller is that integral LQR, beside the nominal model's
own |xn - command| (what following exactly would give).

    python benchmarks/panel.py                 # the table, CSV in results/
    python benchmarks/panel.py --check         # nominal-loop figures only
    python benchmarks/panel.py --only maglev pvtol

No tuning for the adaptive loop: whatever the first try does is the data.
"""

import argparse
import csv
import dataclasses
import os
import signal
import sys
import time
import traceback
import warnings

import numpy as np
import control as ct

HERE = os.path.dirname(os.path.abspath(__file__))
# this checkout's package, not whichever one the environment has installed
# (a script's sys.path[0] is its own folder, not the working directory)
sys.path.insert(0, os.path.dirname(HERE))
sys.path.insert(1, HERE)
import neuroadapt_ctrl as nac                              # noqa: E402
import panel                                               # noqa: E402

RESULTS = os.path.join(os.path.dirname(os.path.abspath(__file__)),
                       'results')
MAX_WEIGHTS = 60000       # a first-try basis above this is not run
FAILURES = []            # full messages, written to results/
TIME_LIMIT = 120          # s per simulation, then it counts as a failure


class Timeout(Exception):
    pass


def _alarm(signum, frame):
    raise Timeout(f'simulation exceeded {TIME_LIMIT} s')


def run(sys_, case, X0, timeout=TIME_LIMIT):
    """``nac.simulate`` with the case's RK4 step, under a time limit."""
    signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(timeout)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter('ignore', nac.CompiledPathWarning) \
                if hasattr(nac, 'CompiledPathWarning') else None
            return nac.simulate(sys_, case.timepts, case.U, X0,
                                step=case.step)
    finally:
        signal.alarm(0)


def states(resp, prefix, n):
    return np.array([resp.outputs[resp.output_labels.index(f'{prefix}[{i}]')]
                     for i in range(n)])


def nominal_on(sys_, case, prefix):
    """The nominal controller closing the loop on `sys_` (plant or model)."""
    n, m = case.plant.nstates, case.plant.ninputs
    ctrl = case.nominal_controller
    conn = [[f'{ctrl.name}.xn[{i}]', f'{sys_.name}.{prefix}[{i}]']
            for i in range(n)]
    uname = 'un' if prefix == 'xn' else 'u'
    conn += [[f'{sys_.name}.{uname}[{j}]', f'{ctrl.name}.un[{j}]']
             for j in range(m)]
    inp = [f'xd[{i}]' for i in range(n)] + [f'ud[{j}]' for j in range(m)]
    return ct.interconnect(
        [sys_, ctrl], connections=conn,
        inplist=[f'{ctrl.name}.{s}' for s in inp], inputs=inp,
        outlist=[f'{sys_.name}.{prefix}[{i}]' for i in range(n)]
        + [f'{ctrl.name}.un[{j}]' for j in range(m)],
        outputs=[f'{prefix}[{i}]' for i in range(n)]
        + [f'{uname}[{j}]' for j in range(m)], name=f'nominal_on_{prefix}')


class _SafeControl:
    """The loop's safe control, applied always: the nominal controller's
    law at the plant's state, ``U = Un + D (X - Xn)`` with the package's
    own ``D`` (`nominal_law_gain` at the region's centre, as `augment`
    takes it)."""

    def __init__(self, case, loop):
        from neuroadapt_ctrl.loop import nominal_law_gain
        self.n, self.m = case.plant.nstates, case.plant.ninputs
        self.D = nominal_law_gain(case.nominal_model, case.nominal_controller,
                                  loop.design.region.x_centre)

    def __call__(self, t, _, inputs, params):
        n = self.n
        x, xn, un = inputs[:n], inputs[n:2 * n], inputs[2 * n:]
        return un + self.D @ (x - xn)


def bound(sys_):
    """`sys_` with its own parameter values fixed: `ct.interconnect` hands
    every block one merged params dict, so a plant and a model with the
    same parameter names would both run with the last block's values."""
    p = dict(sys_.params)
    out = None if sys_.outfcn is None else \
        (lambda t, x, u, _: sys_.outfcn(t, x, u, p))
    return ct.nlsys(lambda t, x, u, _: sys_.updfcn(t, x, u, p), out,
                    states=sys_.state_labels, inputs=sys_.input_labels,
                    outputs=sys_.output_labels, name=sys_.name)


def safe_alone(case, loop):
    """The plant under the safe control alone (the augmentation's fallback
    at every instant), following the nominal loop."""
    n, m = case.plant.nstates, case.plant.ninputs
    nominal = nominal_on(bound(case.nominal_model), case, 'xn')
    plant = bound(case.plant)
    safe = ct.nlsys(None, _SafeControl(case, loop),
                    inputs=[f'x[{i}]' for i in range(n)]
                    + [f'xn[{i}]' for i in range(n)]
                    + [f'un[{j}]' for j in range(m)],
                    outputs=[f'u[{j}]' for j in range(m)], name='safe')
    inp = [f'xd[{i}]' for i in range(n)] + [f'ud[{j}]' for j in range(m)]
    P = plant.name
    conn = [[f'safe.x[{i}]', f'{P}.x[{i}]'] for i in range(n)]
    conn += [[f'safe.xn[{i}]', f'{nominal.name}.xn[{i}]'] for i in range(n)]
    conn += [[f'safe.un[{j}]', f'{nominal.name}.un[{j}]'] for j in range(m)]
    conn += [[f'{P}.u[{j}]', f'safe.u[{j}]'] for j in range(m)]
    sys_ = ct.interconnect(
        [plant, nominal, safe], connections=conn,
        inplist=[f'{nominal.name}.{s}' for s in inp], inputs=inp,
        outlist=[f'{P}.x[{i}]' for i in range(n)],
        outputs=[f'x[{i}]' for i in range(n)], name='safe_alone')
    X0 = np.concatenate([case.x0, case.x0,
                         np.zeros(sys_.nstates - 2 * n)])
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        return run(sys_, case, X0)      # the same RK4 as the other runs


def reference(case):
    sys_ = nominal_on(case.nominal_model, case, 'xn')
    resp = run(sys_, case, case.x0)
    return resp, states(resp, 'xn', case.plant.nstates)


def last_third(case, err):
    mask = case.timepts >= case.timepts[-1] * 2.0 / 3.0
    return np.abs(err[:, mask]).max(axis=1)


def first_line(error):
    text = str(error).strip().splitlines()
    return f'{type(error).__name__}: {text[0] if text else ""}'


def first_try_loop(case, nominal_controller=None):
    """Today's documented first try (or ``nac.augment`` when it exists)."""
    ctrl = nominal_controller or case.nominal_controller
    if hasattr(nac, 'augment'):
        # an integral-action controller says itself what must follow
        loop = nac.augment(case.plant, case.nominal_model, ctrl,
                           x0=case.x0, timepts=case.timepts, U=case.U,
                           follow=None if nominal_controller is not None
                           else case.follow)
        return loop, 'nac.augment'
    n, m = case.plant.nstates, case.plant.ninputs
    ns = max(n - m, 0)
    basis = nac.KroneckerBasis(x={i: 'trig' for i in range(n)},
                               us={k: 'trig' for k in range(ns)} or None)
    networks = nac.ChannelNetworks(basis, nstates=n)
    slack = None
    if ns:
        design = nac.design_slack(case.nominal_model, x0=case.U[:n, 0],
                                  u0=case.U[n:, 0])
        slack = design.C
    loop = nac.create_adaptive_loop(case.plant, case.nominal_model, ctrl,
                                    networks, slack=slack)
    return loop, f'first try ({networks.nweights} weights)'


def adaptive(case, nominal_controller=None):
    """Build and run (c); returns (resp or None, status, loop or None)."""
    loop = None
    stage = 'build'
    try:
        loop, how = first_try_loop(case, nominal_controller)
        stage = 'initial state'
        X0 = loop.initial_state(case.x0)
        stage = 'simulate'
        if loop.networks.nweights > MAX_WEIGHTS:
            raise MemoryError(
                f'first-try basis has {loop.networks.nweights} weights '
                f'({loop.networks.nweights // case.plant.nstates} per '
                f'channel): not simulated here (limit {MAX_WEIGHTS}; the '
                f'recorded weight history alone would be '
                f'{loop.networks.nweights * len(case.timepts) * 8 / 1e9:.1f}'
                f' GB)')
        resp = run(loop.sys, case, X0)
        return resp, f'ok ({how})', loop
    except Exception as error:                     # the failure is data
        FAILURES.append(f'{case.name} ({stage}):\n' + ''.join(
            traceback.format_exception_only(type(error), error)))
        return None, f'{stage}: {first_line(error)}', loop


def offsets(case, resp, prefix):
    """|x_i - xd_i| at the end of every hold, for the integral rows."""
    n = case.plant.nstates
    x = states(resp, prefix, n)
    rows = [int(np.flatnonzero(r)[0]) for r in case.integral_C]
    out = []
    for (t0, t1) in case.holds:
        k = np.searchsorted(case.timepts, t1 - 1e-9) - 1 \
            if t1 < case.timepts[-1] else len(case.timepts) - 1
        out.append([abs(x[i, k] - case.U[i, k]) for i in rows])
    return rows, np.array(out)


def held_longer(case, factor=5):
    """The case with its last command held `factor` times as long: its
    offsets at the end are the loops' settled ones, not a transient's."""
    t = case.timepts
    start, end = case.holds[-1]
    extra = np.arange(1, int(round((factor - 1) * (end - start)
                                   / (t[1] - t[0]))) + 1) * (t[1] - t[0])
    timepts = np.concatenate([t, t[-1] + extra])
    U = np.hstack([case.U, np.repeat(case.U[:, -1:], extra.size, axis=1)])
    return dataclasses.replace(
        case, timepts=timepts, U=U,
        holds=case.holds[:-1] + [(start, float(timepts[-1]))])


def figure(case, ref, resp_a, resp_b, resp_c, path):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    n, m = case.plant.nstates, case.plant.ninputs
    fig, axes = plt.subplots(n + m, 1, sharex=True,
                             figsize=(8, 1.6 * (n + m) + 1))
    T = case.timepts
    for i in range(n):
        ax = axes[i]
        ax.plot(T, case.U[i], 'k:', lw=1, label='command xd')
        ax.plot(ref.time, states(ref, 'xn', n)[i], 'k', lw=1.5,
                label='nominal model, nominal ctrl')
        if resp_a is not None:
            ax.plot(T, states(resp_a, 'x', n)[i], 'C0', lw=1,
                    label='(a) plant, nominal ctrl')
        if resp_b is not None:
            ax.plot(T, states(resp_b, 'x', n)[i], 'C1', lw=1,
                    label='(b) plant, integral LQR')
        if resp_c is not None:
            ax.plot(T, states(resp_c, 'x', n)[i], 'C2--', lw=1,
                    label='(c) plant, adaptive')
        ax.set_ylabel(f'x[{i}]')
    for j in range(m):
        ax = axes[n + j]
        ax.plot(T, case.U[n + j], 'k:', lw=1)
        ax.plot(ref.time, ref.outputs[ref.output_labels.index(f'un[{j}]')],
                'k', lw=1.5)
        if resp_a is not None:
            ax.plot(T, resp_a.outputs[resp_a.output_labels.index(
                f'u[{j}]')], 'C0', lw=1)
        if resp_b is not None:
            ax.plot(T, resp_b.outputs[resp_b.output_labels.index(
                f'u[{j}]')], 'C1', lw=1)
        if resp_c is not None:
            u = resp_c.outputs[resp_c.output_labels.index(f'u[{j}]')]
            ax.plot(T, u, 'C2--', lw=1)
            ref_u = ref.outputs[ref.output_labels.index(f'un[{j}]')]
            span = np.ptp(ref_u) + np.abs(ref_u).max() + 1e-9
            ax.set_ylim(ref_u.min() - span, ref_u.max() + span)
        ax.set_ylabel(f'u[{j}]')
    for i in range(n):
        if resp_c is not None:
            r = states(ref, 'xn', n)[i]
            span = np.ptp(r) + 0.1 * np.abs(r).max() + 1e-9
            axes[i].set_ylim(r.min() - span, r.max() + span)
    axes[0].legend(fontsize=7, loc='best')
    axes[0].set_title(f'{case.name}: {case.notes}')
    axes[-1].set_xlabel('time')
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--only', nargs='*', default=None)
    parser.add_argument('--check', action='store_true',
                        help='nominal loops and figures only')
    parser.add_argument('--offsets', nargs='*', default=list(panel.MODULES),
                        help='plants for the held-command offset check')
    args = parser.parse_args(argv)
    os.makedirs(RESULTS, exist_ok=True)
    print(f'neuroadapt_ctrl from {os.path.dirname(nac.__file__)}; '
          f'nac.augment: {hasattr(nac, "augment")}', flush=True)
    rows, offset_rows = [], []
    for name in args.only or panel.MODULES:
        t0 = time.perf_counter()
        case = panel.cases([name])[0]
        n = case.plant.nstates
        ref, xn = reference(case)
        resp_a = resp_b = resp_c = None
        ea = eb = ec = es = np.full(n, np.nan)
        status_a = status_b = 'ok'
        try:
            resp_b = run(case.integral_lqr, case, np.concatenate(
                [case.x0, np.zeros(case.integral_lqr.nstates - n)]))
            eb = last_third(case, states(resp_b, 'x', n) - xn)
        except Exception as error:
            status_b = first_line(error)
        if args.check:
            status, loop = 'not run (--check)', None
            followed = [''] * n
        else:
            resp_c, status, loop = adaptive(case)
            followed = [''] * n
            if resp_c is not None:
                ec = last_third(case, states(resp_c, 'x', n) - xn)
                keep = [k for k in resp_c.output_labels
                        if k.split('[')[0] in ('x', 'xn', 'u', 'us', 'xa')
                        or k.startswith('solver')]
                np.savez(os.path.join(RESULTS, f'panel_{name}_adaptive.npz'),
                         time=resp_c.time, labels=np.array(keep),
                         outputs=np.array([resp_c.outputs[
                             resp_c.output_labels.index(k)] for k in keep]))
                try:
                    with warnings.catch_warnings():
                        warnings.simplefilter('ignore')
                        report = nac.following_report(resp_c, loop,
                                                      warn=False)
                    followed = [bool(f) for f in report.followed]
                    for p in report.problems:
                        FAILURES.append(f'{name} (following_report): {p}')
                except Exception as error:
                    followed = [first_line(error)] * n
        if loop is not None and loop.design is not None:
            try:
                es = last_third(case, states(safe_alone(case, loop), 'x', n)
                                - xn)
            except Exception as error:
                FAILURES.append(f'{name} (safe control alone): '
                                f'{first_line(error)}')
        try:
            if loop is not None:
                alone = loop.nominal_case(case.x0)
                resp_a = run(alone.sys, case, alone.X0)
            else:                     # no loop was built: same wiring
                resp_a = run(nominal_on(case.plant, case, 'x'), case,
                             case.x0)
            ea = last_third(case, states(resp_a, 'x', n) - xn)
        except Exception as error:
            status_a = first_line(error)
        figure(case, ref, resp_a, resp_b, resp_c,
               os.path.join(RESULTS, f'panel_{name}.png'))
        # the nominal loop on its own model must settle on the command
        settle = np.abs(xn[:, -1] - case.U[:n, -1]).max()
        seconds = time.perf_counter() - t0
        for i in range(n):
            rows.append(dict(
                plant=name, state=f'x[{i}]',
                follow=i in (loop.design.follow if getattr(
                    loop, 'design', None) else case.follow or range(n)),
                nominal_alone=ea[i], integral_lqr=eb[i], adaptive=ec[i],
                safe_alone=es[i],
                first_try_ok=resp_c is not None if not args.check else '',
                followed=followed[i],
                status=status if i == 0 else '',
                nominal_settle=settle if i == 0 else '',
                seconds=round(seconds, 1) if i == 0 else ''))
        if status_a != 'ok' or status_b != 'ok':
            print(f'{name}: (a) {status_a}; (b) {status_b}')
        if not args.check and name in args.offsets:
            # the last command held five times as long, so that the last
            # row is the settled offset
            case = held_longer(case)
            resp_b = run(case.integral_lqr, case, np.concatenate(
                [case.x0, np.zeros(case.integral_lqr.nstates - n)]))
            rows_i, off_b = offsets(case, resp_b, 'x')
            resp_ci, status_i, _ = adaptive(case, case.integral_controller)
            off_c, off_n = (offsets(case, resp_ci, 'x')[1],
                            offsets(case, resp_ci, 'xn')[1]) \
                if resp_ci is not None else (np.full_like(off_b, np.nan),) * 2
            for h, (t_0, t_1) in enumerate(case.holds):
                for k, i in enumerate(rows_i):
                    offset_rows.append(dict(
                        plant=name, hold=f'{t_0:g}-{t_1:g}',
                        state=f'x[{i}]', command=case.U[i, np.searchsorted(
                            case.timepts, t_0)],
                        integral_lqr=off_b[h, k],
                        adaptive_on_integral_lqr=off_c[h, k],
                        # what following exactly would give: the nominal
                        # loop's own residual on its model
                        nominal_model=off_n[h, k],
                        status=status_i if h == k == 0 else ''))
        print(f'{name}: {seconds:.1f} s', flush=True)
    print_table(rows, ['plant', 'state', 'nominal_alone', 'integral_lqr',
                       'adaptive', 'safe_alone', 'first_try_ok', 'followed',
                       'status',
                       'nominal_settle', 'seconds'])
    write(rows, 'panel.csv' if not args.check else 'panel_check.csv')
    if FAILURES:
        with open(os.path.join(RESULTS, 'panel_failures.txt'), 'w') as f:
            f.write('\n'.join(FAILURES) + '\n')
    if offset_rows:
        print('\nOffset |x - command| at the end of each hold (the last held '
              'five times as long):')
        print_table(offset_rows, list(offset_rows[0]))
        write(offset_rows, 'panel_offsets.csv')


def fmt(v):
    if isinstance(v, (float, np.floating)):
        return 'nan' if np.isnan(v) else f'{v:.3g}'
    return str(v)


def print_table(rows, keys):
    cells = [[fmt(r[k]) for k in keys] for r in rows]
    width = [max(len(k), *(len(c[j]) for c in cells))
             for j, k in enumerate(keys)]
    width = [min(w, 90) for w in width]
    print('  '.join(k.ljust(w) for k, w in zip(keys, width)))
    for c in cells:
        print('  '.join(s[:90].ljust(w) for s, w in zip(c, width)))


def write(rows, name):
    with open(os.path.join(RESULTS, name), 'w', newline='') as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


if __name__ == '__main__':
    main()
