"""The blocks and loops pickle, and run the same after a round trip."""

import pickle
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import control as ct
import pytest
from numpy.testing import assert_allclose

import neuroadapt_ctrl as nac
from neuroadapt_ctrl import _kernels
from neuroadapt_ctrl.systems import double_pendulum, van_der_pol

TIMEPTS = np.linspace(0.0, 1.0, 101)


def _final_state(sys, X0):
    """The state at t = 1 s (run in a worker process)."""
    response = ct.input_output_response(sys, TIMEPTS, 0, X0)
    # a plain array: python-control's NamedSignal does not unpickle
    return np.array(response.states[:, -1])


@pytest.fixture(scope='module')
def van_der_pol_loop():
    return van_der_pol.paper_example().adaptive


@pytest.fixture(scope='module')
def pendulum_loop():
    return double_pendulum.paper_example().adaptive


@pytest.mark.parametrize('which', ['van_der_pol_loop', 'pendulum_loop'])
def test_paper_loop_round_trip(which, request):
    case = request.getfixturevalue(which)
    copy = pickle.loads(pickle.dumps(case.sys))
    assert copy.output_labels == case.sys.output_labels
    assert copy.state_labels == case.sys.state_labels
    expected = ct.input_output_response(case.sys, TIMEPTS, 0, case.X0)
    got = ct.input_output_response(copy, TIMEPTS, 0, case.X0)
    assert_allclose(got.outputs, expected.outputs, rtol=0, atol=1e-12)


@pytest.mark.parametrize('which', ['van_der_pol_loop', 'pendulum_loop'])
def test_fused_loop_round_trip(which, request):
    case = request.getfixturevalue(which)
    fused = nac.fuse(case.sys)
    copy = pickle.loads(pickle.dumps(fused))
    x = case.X0 + 0.1
    assert_allclose(copy.dynamics(0.0, x, []), fused.dynamics(0.0, x, []),
                    rtol=0, atol=1e-12)
    assert_allclose(copy.output(0.0, x, []), fused.output(0.0, x, []),
                    rtol=0, atol=1e-12)


def test_process_pool(van_der_pol_loop):
    case = van_der_pol_loop
    with ProcessPoolExecutor(max_workers=1) as pool:
        got = pool.submit(_final_state, case.sys, case.X0).result()
    assert_allclose(got, _final_state(case.sys, case.X0), rtol=0, atol=1e-12)


def test_kernel_sets_pickle_by_name():
    for kernels in (_kernels.plain, _kernels.compiled):
        assert pickle.loads(pickle.dumps(kernels)) is kernels


def test_memo_cache_not_pickled():
    ctrl = van_der_pol.paper_example().loop.controller
    u = np.linspace(0.1, 0.6, ctrl.ninputs)
    y = ctrl.output(0.0, [], u)
    memo = ctrl.outfcn
    assert memo.last[0] is not None
    copy = pickle.loads(pickle.dumps(ctrl))
    assert copy.outfcn.last == (None, None, None)
    assert_allclose(copy.output(0.0, [], u), y, rtol=0, atol=1e-12)
