"""The python-control internals the library relies on are still there and
behave as assumed (see `neuroadapt_ctrl._private_control`)."""

import copy
import inspect
import pickle

import numpy as np
import pytest
import control as ct

import neuroadapt_ctrl as nac
from neuroadapt_ctrl._private_control import PRIVATE_USES
from neuroadapt_ctrl._signals import interconnect, static_system
from neuroadapt_ctrl.systems import van_der_pol as vdp


def lag(t, x, u, p):
    return -x + u


def double(t, x, u, p):
    return -2 * u


def two_blocks():
    """x' = -x + u fed by a static gain u = -2 x: x' = -3 x."""
    plant = ct.nlsys(lag, None, states=['x'], inputs=['u'], outputs=['x'],
                     name='plant', params={'a': 1.0})
    gain = ct.nlsys(None, double, inputs=['x'], outputs=['u'], name='gain')
    return plant, gain


def test_every_private_use_is_listed_with_where_and_why():
    assert len(PRIVATE_USES) >= 7
    for name, where, why in PRIVATE_USES:
        assert name and '.py' in where
        assert len(why) > 40


def test_rhs_out_and_params_are_as_assumed():
    for method in ('_rhs', '_out'):
        assert list(inspect.signature(getattr(ct.NonlinearIOSystem,
                                              method)).parameters) == \
            ['self', 't', 'x', 'u']
    assert list(inspect.signature(
        ct.NonlinearIOSystem._update_params).parameters)[:2] == \
        ['self', 'params']
    plant, _ = two_blocks()
    plant._update_params({'a': 3.0})
    assert plant._current_params['a'] == 3.0
    np.testing.assert_allclose(plant._rhs(0.0, np.array([1.0]),
                                          np.array([0.5])), [-0.5])
    np.testing.assert_allclose(plant._out(0.0, np.array([1.0]),
                                          np.array([0.5])), [1.0])


def test_the_wiring_maps_are_as_assumed():
    plant, gain = two_blocks()
    sys = ct.interconnect([plant, gain], inplist=[], outlist=['plant.x'])
    # connect_map: block inputs x block outputs; output_map: system
    # outputs x (block outputs, then block inputs), as the fused plan reads
    # them
    np.testing.assert_array_equal(sys.connect_map, [[0, 1], [1, 0]])
    np.testing.assert_array_equal(sys.output_map, [[1, 0, 0, 0]])
    np.testing.assert_allclose(sys._rhs(0.0, np.array([1.0]), np.zeros(0)),
                               [-3.0])


def test_a_copy_with_the_fused_class_evaluates_as_python_control_does():
    loop = vdp.paper_example().loop
    fused = nac.fuse(loop.diagram, compiled=False)
    assert isinstance(fused, ct.InterconnectedSystem)
    x = loop.initial_state([1.0, 1.0]) + 0.01
    np.testing.assert_allclose(fused._rhs(0.0, x, np.zeros(0)),
                               loop.diagram._rhs(0.0, x, np.zeros(0)),
                               rtol=1e-12, atol=1e-12)
    assert copy.copy(loop.diagram).syslist == loop.diagram.syslist


def test_replaced_update_and_output_functions_are_used_and_pickle():
    # python-control's own (a lambda for a static block, closures for an
    # interconnection) do not pickle: the reason for the replacements
    plant, gain = two_blocks()
    with pytest.raises((AttributeError, pickle.PicklingError)):
        pickle.dumps(ct.interconnect([plant, gain], inplist=[],
                                     outlist=['plant.x']))
    # the replacements: python-control calls the updfcn and outfcn a system
    # holds, and they pickle
    gain = static_system(double, inputs=['x'], outputs=['u'], name='gain')
    sys = interconnect([plant, gain], inplist=[], outlist=['plant.x'])
    np.testing.assert_allclose(sys.dynamics(0.0, [1.0], []), [-3.0])
    again = pickle.loads(pickle.dumps(sys))
    np.testing.assert_allclose(again.dynamics(0.0, [1.0], []), [-3.0])
