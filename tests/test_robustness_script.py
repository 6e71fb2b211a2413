"""The robustness script runs end to end (at a small scale of its horizons)."""

import pathlib
import runpy
import warnings

import pytest

EXAMPLES = pathlib.Path(__file__).parents[1] / 'examples'


@pytest.mark.slow
def test_robustness_script_runs_and_writes_figures(tmp_path, capsys):
    module = runpy.run_path(str(EXAMPLES / 'robustness.py'), run_name='test')
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', RuntimeWarning)
        report = module['main'](tmp_path, scale=0.02)
    out = capsys.readouterr().out
    assert 'Long runs (12 s' in out and 'Parameter sweep' in out
    long_run = report['long van_der_pol']
    assert long_run['ea_max_late'] < 1e-2 and long_run['W_norm_max'] < 10
    assert len(report['sweep']) == 15
    assert 'Weight laws under noise' in out
    assert set(key for key in report if key.startswith('law ')) == {
        'law sigma (paper)', 'law e-mod', 'law projection'}
    assert isinstance(report['saturation 1.2 hedged'], dict)   # it ran
    for name in ('robustness_long_runs', 'robustness_sweep',
                 'robustness_weight_laws'):
        assert (tmp_path / f'{name}.png').stat().st_size > 10000
