"""The README's Python code runs as a new user would paste it."""

import pathlib
import re


README = pathlib.Path(__file__).parents[1] / 'README.md'


def python_blocks():
    return re.findall(r"```python\n(.*?)```", README.read_text(), re.S)


def test_readme_has_a_quick_start():
    assert python_blocks()


def test_readme_quick_start_runs(capsys):
    namespace = {}
    for block in python_blocks():
        exec(compile(block, str(README), 'exec'), namespace)
    nac = namespace['nac']
    final = nac.signals(namespace['resp'], 'x')[:, -1]
    assert abs(final).max() < 1e-3
    # the trajectory given as U: the plant follows the nominal model
    tracked = namespace['tracked']
    late = tracked.time > 10
    assert abs(nac.signals(tracked, 'x') - nac.signals(tracked, 'xn'))[
        :, late].max() < 5e-3
    # the one call: the offset the LQR alone leaves in x1 (0.63) is gone,
    # and both states end within 1e-3 of the model, no solve failing
    run, auto = namespace['run'], namespace['auto']
    alone = auto.nominal_case([1.0, 1.0]).simulate(run.time)
    late = run.time > 10
    err = abs(nac.signals(run, 'x') - nac.signals(run, 'xn'))
    assert err[0, late].max() < 0.01 * abs(nac.signal(alone, 'x[0]'))[
        late].max()
    assert err[:, -1].max() < 1e-3
    assert nac.fallback_report(run).count == 0
    assert capsys.readouterr().out.strip()
