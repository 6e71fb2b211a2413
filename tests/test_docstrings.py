"""Every public function and class has a complete numpydoc docstring."""

import enum
import inspect

import pytest
from numpydoc.docscrape import ClassDoc, FunctionDoc

import neuroadapt_ctrl as nac
from neuroadapt_ctrl import systems
from neuroadapt_ctrl.systems import double_pendulum, van_der_pol

PUBLIC = [(module.__name__, name, getattr(module, name))
          for module in (nac, systems, van_der_pol, double_pendulum)
          for name in module.__all__
          if inspect.isfunction(getattr(module, name))
          or inspect.isclass(getattr(module, name))]


def takes_arguments(obj):
    """Whether the callable (or the class's constructor) has parameters."""
    if inspect.isclass(obj) and (obj.__init__ is object.__init__
                                 or issubclass(obj, enum.Enum)):
        return False
    try:
        params = inspect.signature(obj).parameters
    except (TypeError, ValueError):
        return False
    return any(name not in ('self', 'cls') for name in params)


@pytest.mark.parametrize("module, name, obj", PUBLIC,
                         ids=[f"{m}.{n}" for m, n, _ in PUBLIC])
def test_numpydoc_sections(module, name, obj):
    assert obj.__doc__, f"{module}.{name} has no docstring"
    doc = ClassDoc(obj) if inspect.isclass(obj) else FunctionDoc(obj)
    assert doc['Summary'], f"{name}: no summary line"
    assert doc['Examples'], f"{name}: no Examples section"
    if takes_arguments(obj):
        assert doc['Parameters'], f"{name}: no Parameters section"
    if inspect.isfunction(obj):
        assert doc['Returns'] or doc['Yields'], f"{name}: no Returns section"


def test_public_names_are_listed():
    assert len(PUBLIC) > 40
