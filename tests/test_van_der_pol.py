"""The paper's Van der Pol example (section 3.1), end to end."""

import pathlib
import runpy

import numpy as np
import pytest
import control as ct

import neuroadapt_ctrl as nac
from neuroadapt_ctrl.systems import van_der_pol as vdp

EXAMPLES = pathlib.Path(__file__).parents[1] / 'examples'


@pytest.fixture(scope='module')
def example():
    """The paper example simulated once, with the default integrator."""
    ex = vdp.paper_example()
    responses = {name: ct.input_output_response(
        getattr(ex, name).sys, ex.timepts, 0, getattr(ex, name).X0)
        for name in ('adaptive', 'nominal', 'ideal')}
    return ex, responses


def test_contract(example):
    ex, responses = example
    assert ex.timepts[0] == 0 and ex.timepts[-1] == 15.0
    for name, resp in responses.items():
        case = getattr(ex, name)
        assert case.sys.ninputs == 0
        assert {'x[0]', 'x[1]', 'u[0]'} <= set(resp.output_labels)
        np.testing.assert_array_equal(nac.signals(resp, 'x')[:, 0], vdp.X0)
    assert {'xn[0]', 'xn[1]', 'xa[0]', 'xa[1]', 'us[0]', 'dhat[0]',
            'dhat[1]'} <= set(responses['adaptive'].output_labels)
    assert isinstance(ex.adaptive.sys, ct.InterconnectedSystem)
    assert ex.adaptive.sys is ex.loop.sys


def test_nominal_controller_leaves_x1_away_from_origin(example):
    _, responses = example
    x = nac.signals(responses['nominal'], 'x')
    assert abs(x[0, -1]) > 0.5          # the paper's Fig. 1: stuck near -0.63
    assert abs(x[1, -1]) < 1e-3


def test_adaptive_controller_brings_both_states_to_origin(example):
    _, responses = example
    x = nac.signals(responses['adaptive'], 'x')
    assert np.all(np.abs(x[:, -1]) < 1e-3)
    ideal = nac.signals(responses['ideal'], 'x')
    assert np.all(np.abs(ideal[:, -1]) < 1e-3)


def test_adaptive_plant_follows_nominal_model(example):
    _, responses = example
    resp = responses['adaptive']
    error = nac.signals(resp, 'x') - nac.signals(resp, 'xn')
    late = resp.time >= 7.5
    assert np.all(nac.rms(error) < 0.03)
    assert np.max(np.abs(error[:, late])) < 2e-3


def test_network_outputs_track_what_they_should_learn(example):
    ex, responses = example
    resp = responses['adaptive']
    x, dhat = nac.signals(resp, 'x'), nac.signals(resp, 'dhat')
    late = resp.time >= 7.5
    d2 = -np.cos(x[1])
    # C = [-10, 10]: the slack terms cancel in the sum of the channels
    assert nac.rms(dhat.sum(axis=0)[late] - d2[late]) < 0.01
    target = nac.learning_target(resp, ex.loop)
    np.testing.assert_allclose(target.sum(axis=0), d2, atol=1e-12)
    assert np.all(nac.rms((dhat - target)[:, late]) < 0.01)


def test_weights_stay_bounded_and_unpack(example):
    ex, responses = example
    weights = nac.weight_history(responses['adaptive'], ex.loop)
    assert [w.shape[0] for w in weights] == [27, 27]
    assert np.all(weights[0][:, 0] == 0)
    assert 0 < np.linalg.norm(weights[1][:, -1]) < 10


@pytest.mark.slow
def test_example_script_writes_figures_and_prints(tmp_path, capsys):
    module = runpy.run_path(str(EXAMPLES / 'van_der_pol.py'), run_name='test')
    figures = module['main'](tmp_path)
    out = capsys.readouterr().out
    assert 'final x1 nominal' in out and 'RMS x - xn' in out
    assert (tmp_path / 'van_der_pol_fig1_states.png').stat().st_size > 10000
    assert (tmp_path / 'van_der_pol_fig2_controls_networks.png').stat().st_size > 10000
    assert abs(figures['final_x']['nominal'][0]) > 0.5
    # the paper's SNAC nominal controller, next to LQR
    assert 'SNAC nominal controller' in out and 'SNAC training' in out
    for name in ('van_der_pol_fig1_states_snac',
                 'van_der_pol_fig2_controls_networks_snac'):
        assert (tmp_path / f'{name}.png').stat().st_size > 10000
    snac = figures['snac']
    assert snac['snac_training'].success
    assert abs(snac['final_x']['nominal'][0]) > 0.5
    assert np.all(np.abs(snac['final_x']['adaptive']) < 1e-3)
    assert snac['rms_sum_dhat_minus_d_late'] < 0.01
