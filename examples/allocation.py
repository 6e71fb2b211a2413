"""Over-actuated allocation: three thrusters for two states.

A planar vehicle's velocity ``v = [vx, vy]`` with linear drag, pushed by
three thrusters at 90, 210 and 330 degrees (``n = 2``, ``m = 3``):

    v' = -c v + B E(t) u,   B = [[cos a_j], [sin a_j]],

with ``E(t) = diag(e(t), 1, 1)``: thruster 0 loses half its effectiveness
at ``t = 10`` s (the plant's, not the model's: the model keeps ``E = I``).
The nominal controller (LQR about a desired velocity, a circle of speed
1 m/s every 10 s, with the feed-forward thrust of the nominal model)
drives the nominal model; the model-following controller allocates
``G V = H - dhat`` (``G = B``) by minimum norm, and by Bodson's linear
program within ``|u_j| <= 0.7``.  Prints the effort (RMS command and RMS
delivered thrust ``e_j u_j``) per thruster before and after the fault and
the following error, and saves the figure.

    python examples/allocation.py [--outdir figures]
"""

import argparse
import pathlib
import time

import numpy as np
import matplotlib
matplotlib.use('Agg')
import matplotlib.pyplot as plt     # noqa: E402
import control as ct                # noqa: E402

import neuroadapt_ctrl as nac       # noqa: E402

ANGLES = np.deg2rad([90.0, 210.0, 330.0])
B = np.vstack([np.cos(ANGLES), np.sin(ANGLES)])     # thrust directions
DRAG = 0.5                  # 1/s
FAULT_TIME, EFFICIENCY = 10.0, 0.5
BOUND = 0.7                 # |u_j| <= BOUND for the 'lp' allocation
PERIOD, SPEED = 10.0, 1.0
TFINAL, DT = 20.0, 0.01
#: Windows (s) over which the effort is measured: before and after the fault
BEFORE, AFTER = (5.0, 10.0), (15.0, 20.0)


def model(t, v, u, params):
    """The nominal model: every thruster at full effectiveness."""
    return -DRAG * v + B @ u


class Plant:
    """The actual plant: thruster 0 at `efficiency` from `fault_time` on."""

    def __call__(self, t, v, u, params):
        e = np.ones(3)
        if t >= params['fault_time']:
            e[0] = params['efficiency']
        return -DRAG * v + B @ (e * u)


def create_blocks():
    """Nominal model, plant, nominal controller and networks."""
    nominal = ct.nlsys(model, None, states=['xn[0]', 'xn[1]'],
                       inputs=['un[0]', 'un[1]', 'un[2]'],
                       outputs=['xn[0]', 'xn[1]'], name='nominal_model')
    plant = ct.nlsys(Plant(), None, states=['x[0]', 'x[1]'],
                     inputs=['u[0]', 'u[1]', 'u[2]'],
                     outputs=['x[0]', 'x[1]'], name='plant',
                     params={'fault_time': FAULT_TIME,
                             'efficiency': EFFICIENCY})
    gain, _, _ = ct.lqr(-DRAG * np.eye(2), B, np.eye(2), np.eye(3))
    controller, _ = ct.create_statefbk_iosystem(nominal, gain,
                                                name='nominal_controller')
    # the fault is linear in the commands: [1, u_j] factors, 8 terms each
    line = nac.PolynomialFactor(1)
    basis = nac.KroneckerBasis(u={0: line, 1: line, 2: line})
    networks = nac.ChannelNetworks(basis, nstates=2)
    return nominal, plant, controller, networks


def desired(T):
    """Desired velocity (a circle) and the model's feed-forward thrust."""
    w = 2 * np.pi / PERIOD
    vd = SPEED * np.array([np.cos(w * T), np.sin(w * T)])
    vd_dot = SPEED * w * np.array([-np.sin(w * T), np.cos(w * T)])
    ud = np.linalg.pinv(B) @ (vd_dot + DRAG * vd)
    return vd, ud


def simulate(allocation, input_limits=None, adaptive=True, T=None):
    """One run; returns the response and its wall time."""
    nominal, plant, controller, networks = create_blocks()
    T = np.arange(0.0, TFINAL + DT / 2, DT) if T is None else T
    vd, ud = desired(T)
    X0 = vd[:, 0]
    start = time.perf_counter()
    if not adaptive:
        alone = ct.interconnect(
            [plant, controller], inplist=['xd[0]', 'xd[1]', 'ud[0]', 'ud[1]',
                                          'ud[2]'],
            outlist=['plant.x[0]', 'plant.x[1]', 'nominal_controller.un[0]',
                     'nominal_controller.un[1]', 'nominal_controller.un[2]'],
            outputs=['x[0]', 'x[1]', 'u[0]', 'u[1]', 'u[2]'],
            connections=[[f'plant.u[{j}]', f'nominal_controller.un[{j}]']
                         for j in range(3)]
            + [[f'nominal_controller.xn[{i}]', f'plant.x[{i}]']
               for i in range(2)], name='lqr_alone')
        resp = ct.input_output_response(alone, T, np.vstack([vd, ud]), X0,
                                        solve_ivp_method=nac.RK4,
                                        solve_ivp_kwargs={'step': DT})
        return resp, time.perf_counter() - start
    loop = nac.create_adaptive_loop(
        plant, nominal, controller, networks, K=1.0, gamma=10.0,
        allocation=allocation, input_limits=input_limits, hedging=False)
    resp = ct.input_output_response(
        nac.fuse(loop.sys), T, np.vstack([vd, ud]), loop.initial_state(X0),
        solve_ivp_method=nac.RK4, solve_ivp_kwargs={'step': DT})
    return resp, time.perf_counter() - start


def effort(resp, window, efficiency=EFFICIENCY):
    """RMS command and RMS delivered thrust per thruster over `window`."""
    T = resp.time
    pick = (T >= window[0]) & (T < window[1])
    u = nac.signals(resp, 'u')[:, pick]
    e = np.ones((3, 1)) * np.ones(pick.sum())
    e[0] = np.where(T[pick] >= FAULT_TIME, efficiency, 1.0)
    rms = lambda z: np.sqrt(np.mean(z ** 2, axis=1))     # noqa: E731
    return rms(u), rms(e * u)


def following_error(resp, window):
    """max |x - xn| (both channels) over `window`."""
    T = resp.time
    pick = (T >= window[0]) & (T < window[1])
    return float(np.abs(nac.signals(resp, 'x')[:, pick]
                        - nac.signals(resp, 'xn')[:, pick]).max())


def run():
    """The three runs: LQR alone, min-norm and LP allocation; numbers."""
    results = {}
    for name, options in (('min-norm', dict(allocation='min-norm')),
                          ('lp', dict(allocation='lp',
                                      input_limits=(-BOUND, BOUND)))):
        resp, seconds = simulate(**options)
        results[name] = dict(
            resp=resp, seconds=seconds,
            before=effort(resp, BEFORE), after=effort(resp, AFTER),
            error_before=following_error(resp, BEFORE),
            error_after=following_error(resp, AFTER),
            error_transient=following_error(resp, (FAULT_TIME, FAULT_TIME + 5)),
            max_u=float(np.abs(nac.signals(resp, 'u')).max()))
    alone, _ = simulate(None, adaptive=False)
    vd, _ = desired(alone.time)
    pick = alone.time >= AFTER[0]
    results['lqr alone'] = dict(
        resp=alone, error_after=float(np.abs(
            nac.signals(alone, 'x')[:, pick] - vd[:, pick]).max()))
    return results


def figure(results, path=None):
    """Commands per thruster and following error, both allocations."""
    fig, axes = plt.subplots(3, 1, figsize=(8, 8.5), sharex=True)
    colours = ['tab:red', 'tab:blue', 'tab:green']
    for k, (name, style) in enumerate((('min-norm', '-'), ('lp', '--'))):
        resp = results[name]['resp']
        u = nac.signals(resp, 'u')
        for j in range(3):
            label = f"thruster {j}" + (" (fails at 10 s)" if j == 0 else "")
            axes[k].plot(resp.time, u[j], color=colours[j], label=label)
        axes[k].axvline(FAULT_TIME, color='k', lw=0.8, ls=':')
        title = {'min-norm': 'minimum norm (pseudo-inverse)',
                 'lp': f'linear program, |u| <= {BOUND}'}[name]
        axes[k].set_ylabel('command $u_j$')
        axes[k].set_title(f'allocation: {title}', fontsize=10)
        if name == 'lp':
            for s in (-1, 1):
                axes[k].axhline(s * BOUND, color='grey', lw=0.6)
        err = np.abs(nac.signals(resp, 'x') - nac.signals(resp, 'xn')).max(
            axis=0)
        axes[2].semilogy(resp.time, np.maximum(err, 1e-12), style,
                         color='k', label=title)
    axes[0].legend(fontsize=8, loc='upper right', ncol=3)
    axes[2].axvline(FAULT_TIME, color='k', lw=0.8, ls=':')
    axes[2].set_ylabel(r'$\max_i |x_i - x_{ni}|$ (m/s)')
    axes[2].set_xlabel('time (s)')
    axes[2].legend(fontsize=8)
    fig.tight_layout()
    if path is None:        # the docs' plot directive shows it
        return fig
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return None


def report(results):
    """The numbers, as text."""
    lines = []
    for name in ('min-norm', 'lp'):
        r = results[name]
        lines.append(f"{name} allocation ({r['seconds']:.1f} s wall):")
        for label, (cmd, thrust) in (('before', r['before']),
                                     ('after', r['after'])):
            lines.append(f"  RMS command {label:6s} the fault: "
                         f"{np.array2string(cmd, precision=3)}, delivered "
                         f"thrust {np.array2string(thrust, precision=3)}")
        lines.append(f"  max |x - xn|: {r['error_before']:.2e} before, "
                     f"{r['error_transient']:.2e} in the 5 s after the "
                     f"fault, {r['error_after']:.2e} in {AFTER} s; "
                     f"max |u| {r['max_u']:.3f}")
    lines.append(f"LQR alone on the faulty plant: max |x - xd| "
                 f"{results['lqr alone']['error_after']:.3f} in {AFTER} s")
    return "\n".join(lines)


def main(outdir='figures'):
    outdir = pathlib.Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    results = run()
    figure(results, outdir / 'allocation.png')
    print(report(results))
    return results


if __name__ == '__main__':
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--outdir', default='figures')
    main(parser.parse_args().outdir)
