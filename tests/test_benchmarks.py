"""The benchmark's yardsticks compute the library's trajectories.

Timings stay out of the tests: these check that the plain and careful numpy
loops in benchmarks/ simulate the same closed loop as the block diagram, so
the ratios the benchmark prints compare equal work.
"""

import sys
from pathlib import Path

import numpy as np
import pytest
import control as ct

import neuroadapt_ctrl as nac
from neuroadapt_ctrl.systems import double_pendulum, van_der_pol

sys.path.insert(0, str(Path(__file__).parents[1] / 'benchmarks'))
import baseline   # noqa: E402
import careful    # noqa: E402
import plain      # noqa: E402
import run        # noqa: E402
import sampled    # noqa: E402

RK4 = dict(solve_ivp_method=nac.RK4, solve_ivp_kwargs={'step': 0.01})
CASES = [(van_der_pol, 'van_der_pol', 1.0), (double_pendulum, 'double_pendulum', 0.3)]


@pytest.mark.parametrize('module, name, tfinal', CASES)
@pytest.mark.parametrize('yardstick', [baseline, careful, plain])
def test_yardstick_matches_block_diagram(module, name, tfinal, yardstick):
    ex = module.paper_example(tfinal=tfinal)
    T = np.arange(0.0, tfinal + 1e-9, 0.01)
    resp = ct.input_output_response(ex.adaptive.sys, T, 0, ex.adaptive.X0,
                                    **RK4)
    t, x, xd, xa, W = getattr(yardstick, name)(tfinal)
    np.testing.assert_allclose(t, T, atol=1e-12)
    weights = np.vstack([w for w in nac.weight_history(resp, ex.loop)
                         if w is not None])
    for label, values, expected in (
            ('x', x, nac.signals(resp, 'x')), ('xn', xd, nac.signals(resp, 'xn')),
            ('xa', xa, nac.signals(resp, 'xa')), ('W', W, weights)):
        np.testing.assert_allclose(values, expected, rtol=0, atol=1e-10,
                                   err_msg=label)


def test_trivial_copy_keeps_the_wiring():
    sys_ = van_der_pol.paper_example().loop.diagram
    floor = run.trivial_copy(sys_)
    assert floor is not sys_ and floor.syslist is not sys_.syslist
    assert [b.name for b in floor.syslist] == [b.name for b in sys_.syslist]
    assert [(b.ninputs, b.noutputs, b.nstates) for b in floor.syslist] == \
        [(b.ninputs, b.noutputs, b.nstates) for b in sys_.syslist]
    x = van_der_pol.paper_example().adaptive.X0 + 0.1
    floor._update_params({})
    # state blocks are frozen: every derivative is zero
    np.testing.assert_array_equal(floor._rhs(0.0, x, np.zeros(0)),
                                  np.zeros(sys_.nstates))
    # the original system is untouched
    sys_._update_params({})
    assert np.any(sys_._rhs(0.0, x, np.zeros(0)) != 0)


def test_benchmark_runs_and_checks_agreement(capsys):
    # a smoke run of one comparison, short horizon: the script must not rot
    run.compare_loop('Van der Pol', van_der_pol, [
        ('plain numpy script', plain.van_der_pol),
        ('careful numpy', careful.van_der_pol)], 0.2, 1)
    printed = capsys.readouterr().out
    for label in ('plain numpy script', 'careful numpy',
                  'loop.sys (fused), RK4, Python path',
                  'fused, RK4, compiled right-hand side',
                  'nac.simulate, compiled', 'nac.simulate, Python path',
                  'nac.simulate, RK45, compiled',
                  'floor: same wiring', 'per right-hand side'):
        assert label in printed
    differences = [float(line.split()[-1]) for line in printed.splitlines()
                   if 'max |x difference|' in line and 'accuracy' not in line]
    # two scripts and five modes against the block diagram, and compiled
    # RK45 against its Python path
    assert len(differences) == 8 and max(differences) < 1e-10


def test_sampled_benchmark_runs_and_agrees(capsys, monkeypatch):
    # a smoke run, 20 samples: every mode against python-control's diagram
    monkeypatch.setattr(sys, 'argv', ['sampled.py', '--tfinal', '0.02',
                                      '--repeat', '1'])
    sampled.main()
    lines = [line for line in capsys.readouterr().out.splitlines()
             if 'max diff' in line]
    assert len(lines) == 2 * (4 if nac._kernels.available() else 3)
    assert max(float(line.split('max diff')[1].split()[0])
               for line in lines) < 1e-9
