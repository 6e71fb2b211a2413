"""Textbook direct MRAC against the paper's method, on two cases.

Cases:

- ``lyapunov``: python-control's examples/mrac_siso_lyapunov.py, plant
  ``x' = -x + 0.5 u``, reference model ``xm' = -2 xm + 2 r``, r a square
  wave of 0.05 Hz, 100 s from rest.
- ``wing_rock``: the wing-rock roll dynamics with the uncertainty of
  Chowdhary and Johnson's concurrent-learning studies (the weights of
  their course script ``wingrock_dmrac_simple.m``):
  ``phi' = p``, ``p' = u + Delta(x)``,
  ``Delta = W*^T [1, phi, p, |phi| p, |p| p, phi^3]``,
  ``W* = [0.8, 0.2314, 0.6918, -0.6245, 0.0095, 0.0214]``, and the
  reference model of MathWorks' wing-rock MRAC example,
  ``xm'' = -4 xm - 2 xm' + 4 r``; r a square wave of period 20 s, 40 s
  from ``[phi, p] = [1.2, 1]`` (the course script's start).

Both methods get the same knowledge: the nominal model (the plant without
its uncertainty), the same reference behaviour (the paper's nominal
controller on the nominal model *is* MRAC's reference model) and the same
state basis ('trig' factors; the paper's method adds its control or slack
factor).  Each is tuned over the same grid of learning rates.

    python examples/mrac_comparison.py            # table, about 2 minutes
    python examples/mrac_comparison.py --plot out # and the figures
"""

import argparse
import os
import time

import numpy as np
import control as ct

import neuroadapt_ctrl as nac

GAMMAS = (1.0, 3.0, 10.0, 30.0, 100.0)

#: Wing-rock uncertainty weights, features [1, phi, p, |phi| p, |p| p, phi^3]
WING_ROCK_W = np.array([0.8, 0.2314, 0.6918, -0.6245, 0.0095, 0.0214])


def wing_rock_delta(x):
    """``Delta(x)`` of the wing-rock plant."""
    phi, p = x[0], x[1]
    return WING_ROCK_W @ np.array([1.0, phi, p, abs(phi) * p, abs(p) * p,
                                   phi ** 3])


def _wing_rock_rhs(t, x, u, params):
    return np.array([x[1], u[0] + wing_rock_delta(x)])


def _double_integrator(t, x, u, params):
    return np.array([x[1], u[0]])


def _wing_rock_nominal_control(t, x, u, params):
    # un = -4 xn0 - 2 xn1 + 4 r: the nominal loop is MRAC's reference model
    return np.array([-4.0 * u[0] - 2.0 * u[1] + 4.0 * u[2]])


def _lyapunov_rhs(t, x, u, params):
    return -x + 0.5 * u


def _half_integrator(t, x, u, params):
    return 0.5 * u


def _lyapunov_nominal_control(t, x, u, params):
    # xn' = un / 2 with un = -4 xn + 4 r: MRAC's reference model
    return np.array([-4.0 * u[0] + 4.0 * u[1]])


def _integrator(t, x, u, params):
    return u


def _sign_only_nominal_control(t, x, u, params):
    return np.array([-2.0 * u[0] + 2.0 * u[1]])


def _state_system(rhs, prefix, inputs, n, name):
    return ct.nlsys(rhs, None, states=[f'{prefix}[{i}]' for i in range(n)],
                    inputs=inputs, outputs=[f'{prefix}[{i}]' for i in range(n)],
                    name=name)


def case(name):
    """The case's systems, time grid, command and initial state (a dict)."""
    if name in ('lyapunov', 'lyapunov_sign_only'):
        T = np.arange(0, 100, 0.1)
        c = dict(
            T=T, r=np.where(np.sin(2 * np.pi * 0.05 * T) >= 0, 1.0, -1.0),
            x0=[0.0], Am=-2.0, Bm=2.0, B=1.0, Q=4.0, Kx0=None, Kr0=None,
            plant=_state_system(_lyapunov_rhs, 'x', ['u[0]'], 1, 'plant'),
            # MRAC: Kx, Kr only, B = sign(0.5) (the script's)
            mrac_features=None)
        if name == 'lyapunov':
            # the paper's method needs g0: the input gain 0.5 is known, so
            # it learns d(x) = -x on [1, x], exactly
            c.update(
                nominal=_state_system(_half_integrator, 'xn', ['un[0]'], 1,
                                      'nominal_model'),
                controller=ct.nlsys(None, _lyapunov_nominal_control,
                                    inputs=['xn[0]', 'r[0]'],
                                    outputs=['un[0]'],
                                    name='nominal_controller'),
                networks=nac.ChannelNetworks([nac.KroneckerBasis(
                    x={0: nac.PolynomialFactor(1)})]))
        else:
            # only the sign, as MRAC: d(x, u) = -x - u/2 on [1, x] (x) [1, u]
            c.update(
                nominal=_state_system(_integrator, 'xn', ['un[0]'], 1,
                                      'nominal_model'),
                controller=ct.nlsys(None, _sign_only_nominal_control,
                                    inputs=['xn[0]', 'r[0]'],
                                    outputs=['un[0]'],
                                    name='nominal_controller'),
                networks=nac.ChannelNetworks([nac.KroneckerBasis(
                    x={0: nac.PolynomialFactor(1)},
                    u={0: nac.PolynomialFactor(1)})]))
        return c
    if name == 'wing_rock':
        T = np.linspace(0, 40, 4001)
        state = {0: 'trig', 1: 'trig'}
        return dict(
            T=T, r=np.where(np.sin(2 * np.pi * T / 20) >= 0, 1.0, -1.0),
            x0=[1.2, 1.0], Am=[[0.0, 1.0], [-4.0, -2.0]], Bm=[0.0, 4.0],
            B=[0.0, 1.0], Q=None, Kx0=[-4.0, -2.0], Kr0=[4.0],
            plant=_state_system(_wing_rock_rhs, 'x', ['u[0]'], 2, 'plant'),
            nominal=_state_system(_double_integrator, 'xn', ['un[0]'], 2,
                                  'nominal_model'),
            controller=ct.nlsys(None, _wing_rock_nominal_control,
                                inputs=['xn[0]', 'xn[1]', 'r[0]'],
                                outputs=['un[0]'], name='nominal_controller'),
            mrac_features=nac.KroneckerBasis(x=state),
            networks=nac.ChannelNetworks([
                nac.KroneckerBasis(us={0: 'trig'}),
                nac.KroneckerBasis(x=state, us={0: 'trig'})]))
    raise ValueError(f"no case {name!r}")


def metrics(resp, reference, elapsed):
    """RMS and peak of ``x[0] - reference``, total variation of ``u[0]``."""
    e = nac.signal(resp, 'x[0]') - nac.signal(resp, reference)
    u = nac.signal(resp, 'u[0]')
    return dict(rms=float(np.sqrt(np.mean(e ** 2))),
                peak=float(np.max(np.abs(e))),
                tv=float(np.sum(np.abs(np.diff(u)))), time=elapsed)


def run_mrac(name, gamma, **options):
    """MRAC on a case: ``(metrics, response)``."""
    c = case(name)
    loop = nac.create_mrac_loop(c['plant'], c['Am'], c['Bm'], c['B'],
                                features=c['mrac_features'], Q=c['Q'],
                                gamma=gamma, **options)
    X0 = loop.initial_state(c['x0'], Kx0=c['Kx0'], Kr0=c['Kr0'])
    sys = nac.fuse(loop.sys)
    start = time.perf_counter()
    resp = ct.input_output_response(sys, c['T'], c['r'], X0)
    return metrics(resp, 'xm[0]', time.perf_counter() - start), resp


def wing_rock_slack(poles=None, scale=10.0):
    """design_slack's C for the wing-rock nominal model, at `scale`."""
    design = nac.design_slack(case('wing_rock')['nominal'], x0=0.0,
                              poles=poles, scale=scale)
    return design.C


def run_nac(name, gamma, slack=None, **options):
    """The paper's method (`create_adaptive_loop`): ``(metrics, response)``.

    Raises `ControlSolveError` when the control solve fails.
    """
    c = case(name)
    if name == 'wing_rock' and slack is None:
        slack = wing_rock_slack()
    loop = nac.create_adaptive_loop(c['plant'], c['nominal'], c['controller'],
                                    c['networks'], slack=slack, gamma=gamma,
                                    **options)
    X0 = loop.initial_state(c['x0'])
    sys = nac.fuse(loop.sys)
    start = time.perf_counter()
    resp = ct.input_output_response(sys, c['T'], c['r'], X0)
    return metrics(resp, 'xn[0]', time.perf_counter() - start), resp


def sweep(name, runner, gammas=GAMMAS, **options):
    """One row per learning rate: gamma and the metrics (or the failure)."""
    rows = []
    for gamma in gammas:
        try:
            row, _ = runner(name, gamma, **options)
        except nac.ControlSolveError as exc:
            row = dict(rms=np.nan, peak=np.nan, tv=np.nan, time=np.nan,
                       failed=str(exc).split(':')[0])
        rows.append(dict(gamma=gamma, **row))
    return rows


def matched(mrac_rows, nac_rows, ratio=1.25):
    """The best pair at matched activity: TVs within `ratio` of each other,
    least sum of the two RMS relative to the best of each."""
    best = None
    lowest = [min(r['rms'] for r in rows if np.isfinite(r['rms']))
              for rows in (mrac_rows, nac_rows)]
    for a in mrac_rows:
        for b in nac_rows:
            if not (np.isfinite(a['tv']) and np.isfinite(b['tv'])):
                continue
            if max(a['tv'], b['tv']) > ratio * min(a['tv'], b['tv']):
                continue
            score = a['rms'] / lowest[0] + b['rms'] / lowest[1]
            if best is None or score < best[0]:
                best = (score, a, b)
    return None if best is None else best[1:]


def format_row(label, row):
    if not np.isfinite(row['rms']):
        return f"{label:<34s} gamma {row['gamma']:>5g}  failed ({row['failed']})"
    return (f"{label:<34s} gamma {row['gamma']:>5g}  RMS {row['rms']:.4f}  "
            f"peak {row['peak']:.4f}  TV {row['tv']:7.2f}  "
            f"{row['time']:.2f} s")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--plot', metavar='DIR',
                        help='save the figures to DIR')
    args = parser.parse_args(argv)
    for name in ('lyapunov', 'wing_rock'):
        mrac_rows, nac_rows = sweep(name, run_mrac), sweep(name, run_nac)
        print(f"== {name}: every learning rate")
        for row in mrac_rows:
            print(format_row('MRAC', row))
        for row in nac_rows:
            print(format_row('paper', row))
        pair = matched(mrac_rows, nac_rows)
        print(f"== {name}: matched activity (TV within 1.25x)")
        print(format_row('MRAC', pair[0]))
        print(format_row('paper', pair[1]))
    print("== wing_rock, options of the paper's method at gamma 30")
    for label, options in wing_rock_options():
        row = sweep('wing_rock', run_nac, gammas=(30.0,), **options)[0]
        print(format_row(label, row))
    if args.plot:
        import matplotlib
        matplotlib.use('Agg')
        plot(args.plot)


def wing_rock_options():
    """The options of the paper's method, one at a time, measured on the wing rock."""
    return [
        ("as designed (design_slack as it comes: scale 10, pole -1)", {}),
        ("C scale 1", dict(slack=wing_rock_slack(scale=1.0))),
        ("C scale 3", dict(slack=wing_rock_slack(scale=3.0))),
        ("C scale 30", dict(slack=wing_rock_slack(scale=30.0))),
        ("slack pole -2", dict(slack=wing_rock_slack(poles=[-2.0]))),
        ("slack pole -4", dict(slack=wing_rock_slack(poles=[-4.0]))),
        ("e-mod 0.1", dict(emod=0.1)),
        ("e-mod 1", dict(emod=1.0)),
        ("projection ||W_i|| <= 5", dict(bound=5.0)),
        ("projection ||W_i|| <= 2", dict(bound=2.0)),
    ]


def plot(outdir=None):
    """The two cases at one learning rate each; saved to `outdir` if given,
    else left open (the docs' plot directive shows them)."""
    import matplotlib.pyplot as plt
    if outdir is not None:
        os.makedirs(outdir, exist_ok=True)
    for name, gamma in (('lyapunov', 10.0), ('wing_rock', 30.0)):
        (_, a), (_, b) = run_mrac(name, gamma), run_nac(name, gamma)
        fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
        t = a.time
        axes[0].plot(t, nac.signal(a, 'xm[0]'), 'k--', label='reference')
        axes[0].plot(t, nac.signal(a, 'x[0]'), label='MRAC')
        axes[0].plot(b.time, nac.signal(b, 'x[0]'), label="paper's method")
        axes[0].set_ylabel('x[0]')
        axes[0].legend(loc='upper right')
        axes[1].plot(t, nac.signal(a, 'x[0]') - nac.signal(a, 'xm[0]'),
                     label='MRAC')
        axes[1].plot(b.time, nac.signal(b, 'x[0]') - nac.signal(b, 'xn[0]'),
                     label="paper's method")
        axes[1].set_ylabel('tracking error')
        axes[1].legend(loc='upper right')
        axes[2].plot(t, nac.signal(a, 'u[0]'), label='MRAC')
        axes[2].plot(b.time, nac.signal(b, 'u[0]'), label="paper's method")
        axes[2].set_ylabel('u[0]')
        axes[2].set_xlabel('t (s)')
        axes[2].legend(loc='upper right')
        fig.suptitle(f"{name}, gamma = {gamma:g}")
        fig.tight_layout()
        if outdir is not None:
            fig.savefig(os.path.join(outdir, f'comparison_{name}.png'),
                        dpi=90)
            plt.close(fig)


if __name__ == '__main__':
    main()
