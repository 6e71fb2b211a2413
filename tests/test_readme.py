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
    assert capsys.readouterr().out.strip()
