"""The cart-pole (not from the paper): underactuated, n = 4, m = 1.

Simulates, with python-control's default integrator, the LQR nominal
controller on the nominal model ("ideal"), the same controller alone on the
actual plant (heavier cart and pole, cart and pivot friction: "nominal")
and the adaptive controller on the actual plant ("adaptive"); the cart
tracks a 0.5 m, 10 s sinusoid while the pole balances.  Saves the figures
and prints the following error per state.

    python examples/cart_pole.py [--outdir figures]
"""

import argparse
import time

import numpy as np
import matplotlib
matplotlib.use('Agg')
import matplotlib.pyplot as plt     # noqa: E402

import neuroadapt_ctrl as nac       # noqa: E402
from neuroadapt_ctrl.systems import cart_pole     # noqa: E402

STYLES = {'ideal': dict(color='k', ls='--', label='nominal model, LQR'),
          'nominal': dict(color='tab:red', ls=':', label='plant, LQR alone'),
          'adaptive': dict(color='tab:blue', label='plant, adaptive control')}
NAMES = ['cart position $p$ (m)', 'cart velocity $v$ (m/s)',
         'pole angle $\\theta$ (rad)', 'pole rate $\\omega$ (rad/s)']


def simulate(**options):
    """Simulate the three cases; return the example, responses and run times."""
    ex = cart_pole.paper_example(**options)
    responses, seconds = {}, {}
    for name in STYLES:
        start = time.perf_counter()
        responses[name] = getattr(ex, name).simulate(ex.timepts)
        seconds[name] = time.perf_counter() - start
    return ex, responses, seconds


def following_errors(responses):
    """``|X - Xn|`` of the adaptive loop and ``|X - X_ideal|`` of the LQR
    alone on the plant, per state, shape (4, time)."""
    adaptive = responses['adaptive']
    ideal = nac.signals(responses['ideal'], 'x')
    return {'adaptive': np.abs(nac.signals(adaptive, 'x')
                               - nac.signals(adaptive, 'xn')),
            'nominal': np.abs(nac.signals(responses['nominal'], 'x') - ideal)}


def summary(ex, responses, seconds=None):
    """The key figures, as a dict: per state, the range of the nominal
    model's state over the run, the final and last-period following
    errors, and the last-period error as a fraction of the range."""
    t = responses['adaptive'].time
    xn = nac.signals(responses['adaptive'], 'xn')
    span = xn.max(axis=1) - xn.min(axis=1)
    late = t >= t[-1] - cart_pole.PERIOD
    out = {'range': span, 'seconds': seconds}
    for name, error in following_errors(responses).items():
        out[name] = dict(final=error[:, -1], last_period=error[:, late].max(1),
                         relative=error[:, late].max(1) / span)
    iterations = nac.signal(responses['adaptive'], 'solver_iterations')
    out['iterations'] = (float(np.median(iterations)), int(iterations.max()))
    return out


def figures(ex, responses):
    """The three loops' states, the following errors, the controls and the
    networks, as matplotlib figures by file name."""
    figs = {}
    adaptive = responses['adaptive']
    t = adaptive.time

    fig, axes = plt.subplots(2, 2, sharex=True, figsize=(11, 6.5))
    for i, ax in enumerate(axes.flat):
        for name, resp in responses.items():
            ax.plot(resp.time, nac.signal(resp, f'x[{i}]'), **STYLES[name])
        if i == 0:
            ax.plot(t, nac.signal(adaptive, 'r[0]'), color='tab:green',
                    lw=0.8, label='command $r$')
        ax.set_ylabel(NAMES[i])
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8, loc='lower left')
    fig.suptitle('Cart-pole: the three loops')
    for ax in axes[-1]:
        ax.set_xlabel('time (s)')
    fig.tight_layout()
    figs['cart_pole_states'] = fig

    errors = following_errors(responses)
    xn = nac.signals(adaptive, 'xn')
    span = xn.max(axis=1) - xn.min(axis=1)
    fig, axes = plt.subplots(2, 2, sharex=True, figsize=(11, 6.5))
    for i, ax in enumerate(axes.flat):
        ax.semilogy(t, errors['nominal'][i], color='tab:red', lw=0.8,
                    label='LQR alone: $|X - X_{ideal}|$')
        ax.semilogy(t, errors['adaptive'][i], color='tab:blue', lw=0.8,
                    label='adaptive: $|X - X_n|$')
        ax.axhline(0.01 * span[i], color='k', ls='--', lw=0.8,
                   label='1 % of the range')
        ax.set_ylim(1e-6, None)
        ax.set_ylabel(NAMES[i])
        ax.grid(alpha=0.3, which='both')
    axes[0, 0].legend(fontsize=8, loc='lower right')
    fig.suptitle('Cart-pole: following error per state')
    for ax in axes[-1]:
        ax.set_xlabel('time (s)')
    fig.tight_layout()
    figs['cart_pole_following_error'] = fig

    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(8, 5.5))
    for name, resp in responses.items():
        axes[0].plot(resp.time, nac.signal(resp, 'u[0]'), **STYLES[name])
    axes[0].plot(t, nac.signal(adaptive, 'un[0]'), color='tab:gray', lw=0.8,
                 label='adaptive loop: nominal $u_n$')
    axes[0].set_ylabel('force $u$ (N)')
    axes[0].legend(fontsize=8)
    for k in range(3):
        axes[1].plot(t, nac.signal(adaptive, f'us[{k}]'), lw=0.8,
                     label=f'$u_{{s,{k + 1}}}$')
    axes[1].set_ylabel('slack controls')
    axes[1].legend(fontsize=8)
    axes[-1].set_xlabel('time (s)')
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    figs['cart_pole_controls'] = fig

    target = nac.learning_target(adaptive, ex.loop)
    fig, axes = plt.subplots(2, 2, sharex=True, figsize=(11, 6.5))
    for i, ax in enumerate(axes.flat):
        ax.plot(t, target[i], 'k--', label='should learn')
        ax.plot(t, nac.signal(adaptive, f'dhat[{i}]'), color='tab:blue',
                lw=0.8, label='network output')
        ax.set_ylabel(f'$\\hat d_{i + 1}$')
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle('network outputs against $d_i - [C u_s]_i$')
    for ax in axes[-1]:
        ax.set_xlabel('time (s)')
    fig.tight_layout()
    figs['cart_pole_networks'] = fig
    return figs


def main(outdir='figures'):
    ex, responses, seconds = simulate()
    nac.save_figures(figures(ex, responses), outdir)
    key = summary(ex, responses, seconds)
    fmt = dict(precision=5)
    print("Cart-pole, default integrator, 30 s; states "
          "[p, v, theta, omega]")
    print("  range of the nominal model's state: ",
          np.array2string(key['range'], **fmt))
    for name, what in (('adaptive', 'adaptive |X - Xn|'),
                       ('nominal', 'LQR alone |X - X_ideal|')):
        print(f"  {what}, final:       ",
              np.array2string(key[name]['final'], **fmt))
        print(f"  {what}, last period: ",
              np.array2string(key[name]['last_period'], **fmt))
        print(f"  {what}, / range:     ",
              np.array2string(key[name]['relative'], **fmt))
    print(f"  solver iterations median/max: {key['iterations'][0]:.0f}/"
          f"{key['iterations'][1]}")
    print("  run times (s): " + ", ".join(
        f"{name} {value:.1f}" for name, value in seconds.items()))
    return key


if __name__ == '__main__':
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--outdir', default='figures')
    main(parser.parse_args().outdir)
