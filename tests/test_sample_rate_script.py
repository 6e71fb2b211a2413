"""The sample-rate study runs end to end (on a small grid) and its
boundary is where the classes change."""

import pathlib
import runpy

EXAMPLES = pathlib.Path(__file__).parents[1] / 'examples'


def test_sample_rate_script_runs_and_writes_its_figure(tmp_path, capsys):
    module = runpy.run_path(str(EXAMPLES / 'sample_rate.py'), run_name='test')
    results = module['main'](tmp_path, examples=('van_der_pol',), tfinal=3.0,
                             periods=(0.02, 0.1), gammas=(10, 3000))
    out = capsys.readouterr().out
    assert 'holds up to' in out and 'diverges from' in out
    result = results['van_der_pol']
    for step in ('damped', 'euler'):
        table = result['maps'][step]
        assert set(table) == {(0.02, 10), (0.02, 3000), (0.1, 10),
                              (0.1, 3000)}
        # the paper's gamma = 10 does not diverge at 50 Hz; gamma = 3000
        # does
        assert table[0.02, 10] != 'diverged'
        assert table[0.02, 3000] == 'diverged'
    # the trade-off has each period with and without the delay, and the
    # period of ten times the fastest pole
    ten = result['ten_times']
    assert {(0.02, 0), (0.02, 1), (ten, 0), (ten, 1)} <= set(
        result['tradeoff'])
    assert (tmp_path / 'sample_rate.png').stat().st_size > 10000
    # the docs read the JSON back as it was
    loaded = module['load'](tmp_path / 'sample_rate.json')['van_der_pol']
    assert loaded['maps'] == result['maps']
    assert loaded['tradeoff'] == result['tradeoff']


def test_boundary_brackets_the_first_divergence():
    module = runpy.run_path(str(EXAMPLES / 'sample_rate.py'), run_name='test')
    table = {(0.1, 1): 'follows', (0.1, 3): 'bounded', (0.1, 10): 'diverged',
             (0.1, 30): 'diverged', (0.2, 1): 'diverged'}
    assert module['boundary'](table) == {0.1: (3, 10), 0.2: (None, 1)}
