"""The paper's double inverted pendulum (section 3.2): Figs. 3, 4 and 5.

Simulates, with python-control's default integrator, the dynamic inversion
controller on the nominal model ("ideal") and on the actual plant
("nominal"), and the adaptive controller on the actual plant ("adaptive"),
then the adaptive controller with the options of the control solution
(fixed point or Newton; networks learning the tanh residual, or the known
model keeping it).  Saves the figures, prints the key figures.

    python examples/double_pendulum.py [--outdir figures]
"""

import argparse
import time

import numpy as np
import matplotlib
matplotlib.use('Agg')
import matplotlib.pyplot as plt     # noqa: E402

import neuroadapt_ctrl as nac       # noqa: E402
from neuroadapt_ctrl.systems import double_pendulum     # noqa: E402

STYLES = {'ideal': dict(color='k', ls='--', label='nominal model, DI control'),
          'nominal': dict(color='tab:red', ls=':', label='plant, DI control'),
          'adaptive': dict(color='tab:blue', label='plant, adaptive control')}
#: The options of the control solution compared
VARIANTS = {
    'fixed point, networks learn tanh residual': dict(),
    'Newton, networks learn tanh residual': dict(solver='newton'),
    'fixed point, known model keeps tanh': dict(keep_residual=True),
}


def tracking_error_per_period(resp):
    """Max |x1 - R| and |x3 - R| in each reference period, shape (periods, 2)."""
    t = resp.time
    error = np.abs(nac.signals(resp, 'x')[[0, 2]] - nac.signals(resp, 'r'))
    periods = int(round(t[-1] / double_pendulum.PERIOD))
    out = []
    for k in range(periods):
        sel = (t >= k * double_pendulum.PERIOD) & \
            (t <= (k + 1) * double_pendulum.PERIOD)
        out.append(error[:, sel].max(axis=1))
    return np.array(out)


def simulate_variants():
    """Each option of the control solution: response, loop and run time."""
    results = {}
    for name, options in VARIANTS.items():
        ex = double_pendulum.paper_example(**options)
        start = time.perf_counter()
        resp = ex.adaptive.simulate(ex.timepts)
        results[name] = (ex, resp, time.perf_counter() - start)
    return results


def figures(ex, responses):
    """Figs. 3, 4 and 5, as matplotlib figures by file name."""
    figs = {}
    adaptive = responses['adaptive']
    t = adaptive.time

    fig, axes = plt.subplots(2, 2, sharex=True, figsize=(11, 6.5))
    for i, ax in enumerate(axes.T.flat):
        for name, resp in responses.items():
            ax.plot(resp.time, nac.signal(resp, f'x[{i}]'), **STYLES[name])
        if i in (0, 2):
            ax.plot(t, nac.signal(adaptive, f'r[{i // 2}]'), color='tab:green',
                    lw=0.8, label='reference $R$')
        ax.set_ylabel(f'$x_{i + 1}$')
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8, loc='lower left')
    fig.suptitle('Double inverted pendulum: states (paper Fig. 3)')
    for ax in axes[-1]:
        ax.set_xlabel('time (s)')
    fig.tight_layout()
    figs['double_pendulum_fig3_states'] = fig

    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(8, 5.5))
    for j, ax in enumerate(axes):
        ax.plot(t, nac.signal(adaptive, f'un[{j}]'), 'k--',
                label='nominal $u_d$ (DI on the nominal model state)')
        ax.plot(t, nac.signal(adaptive, f'u[{j}]'), color='tab:blue',
                label='modified $u$ (adaptive)')
        ax.set_ylabel(f'$u_{j + 1}$')
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[0].set_title('controls (paper Fig. 4)')
    axes[-1].set_xlabel('time (s)')
    fig.tight_layout()
    figs['double_pendulum_fig4_controls'] = fig

    target = nac.learning_target(adaptive, ex.loop)
    fig, axes = plt.subplots(2, 2, sharex=True, figsize=(11, 6.5))
    for i, ax in enumerate(axes.T.flat):
        ax.plot(t, target[i], 'k--', label='should learn')
        ax.plot(t, nac.signal(adaptive, f'dhat[{i}]'), color='tab:blue',
                label='network output')
        ax.set_ylabel(f'$\\hat d_{i + 1}$')
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle('network outputs against '
                 '$d_i + [\\xi(\\tanh u - u)]_i - [C u_s]_i$ (paper Fig. 5)')
    for ax in axes[-1]:
        ax.set_xlabel('time (s)')
    fig.tight_layout()
    figs['double_pendulum_fig5_networks'] = fig
    return figs


def main(outdir='figures'):
    variants = simulate_variants()
    ex, adaptive, _ = variants['fixed point, networks learn tanh residual']
    responses = {'ideal': ex.ideal.simulate(ex.timepts),
                 'nominal': ex.nominal.simulate(ex.timepts),
                 'adaptive': adaptive}
    nac.save_figures(figures(ex, responses), outdir)

    print("Double inverted pendulum (paper section 3.2), default integrator, "
          "30 s")
    print("  max tracking error |x1 - R|, |x3 - R| (rad) per period:")
    errors = {name: tracking_error_per_period(r) for name, r in responses.items()}
    for name, err in errors.items():
        cells = "  ".join(f"[{e[0]:.4f} {e[1]:.4f}]" for e in err)
        print(f"    {name:9s} {cells}")
    late = adaptive.time >= 2 * double_pendulum.PERIOD
    target = nac.learning_target(adaptive, ex.loop)
    network_error = nac.rms((nac.signals(adaptive, 'dhat') - target)[:, late])
    print("  RMS network error, last period: ",
          np.array2string(network_error, precision=4))
    print("  options of the control solution (last-period max tracking "
          "error; solver iterations median/max; run time):")
    comparison = {}
    for name, (_, resp, seconds) in variants.items():
        err = tracking_error_per_period(resp)[-1]
        iterations = nac.signal(resp, 'solver_iterations')
        comparison[name] = dict(
            last_period_error=err, iterations_median=float(np.median(iterations)),
            iterations_max=int(iterations.max()), seconds=seconds,
            worst_status=int(nac.signal(resp, 'solver_status').max()))
        print(f"    {name:42s} [{err[0]:.4f} {err[1]:.4f}]  "
              f"{np.median(iterations):.0f}/{iterations.max():.0f}  "
              f"{seconds:.1f} s")
    print("  dynamic inversion clipped: "
          f"{int(nac.signal(adaptive, 'di_clipped').max())} channels at most")
    return dict(responses=responses, errors=errors, example=ex,
                network_error=network_error, comparison=comparison,
                variants=variants)


if __name__ == '__main__':
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--outdir', default='figures')
    main(parser.parse_args().outdir)
