"""Every remedy a message suggests is applied here and shown to help.

Advice in an error, a warning or a report is a claim: each test builds the
situation where the message appears, does exactly what it says, and shows
that this helps (the call works, the run reaches the end, the warning or
the problem is gone).  `test_every_piece_of_advice_has_a_test` scans the
package's string literals for advice and asserts that each is listed in
`ADVICE` with the test that applies it.
"""

import ast
import pathlib
import pickle
import re
import warnings

import numpy as np
import pytest
import control as ct

import neuroadapt_ctrl as nac
from neuroadapt_ctrl.systems import van_der_pol as vdp

PACKAGE = pathlib.Path(nac.__file__).parent
TESTS = pathlib.Path(__file__).parent


# --- small systems ----------------------------------------------------------

def vdp_build():
    nominal = vdp.create_nominal_model()
    return [vdp.create_plant(), nominal, vdp.create_nominal_controller(nominal),
            vdp.create_networks()]


def runs_to_the_end(loop, T, x0, **options):
    resp = nac.simulate(loop.sys, T, 0, loop.initial_state(x0), **options)
    assert resp.time[-1] == T[-1]
    assert np.all(nac.signal(resp, 'solver_status') == 0)
    return resp


def decay_case(k=1.0):
    sys = ct.nlsys(lambda t, x, u, p: -k * x, lambda t, x, u, p: [x[0], x[0]],
                   states=['x[0]'], outputs=['x[0]', 'u[0]'], inputs=0,
                   name='decay')
    return nac.studies.Case(sys, np.array([1.0])) if hasattr(
        nac, 'studies') else None


def over_actuated():
    B = np.array([[1.0, 0.0, 1.0], [0.0, 1.0, 1.0]])
    nominal = ct.nlsys(lambda t, x, u, p: -x + B @ u, None, states=2,
                       inputs=3, name='nominal_model')
    split = nac.ModelSplit(lambda t, x, p: -x, B, 2, 3)
    nets = nac.ChannelNetworks(
        nac.KroneckerBasis(u={0: nac.PolynomialFactor(1)}), nstates=2)
    return nominal, split, nets


# --- slack matrices ---------------------------------------------------------

def test_loop_slack_pole_warning_a_sign_of_C_removes_it():
    # C = [10, 10] puts the slack pole at +1; the sign the warning names
    # (C = [-10, 10]) puts it at -1: no warning, and the run ends
    build = vdp_build()
    with pytest.warns(UserWarning, match=r"change C's direction \(a sign"):
        nac.create_adaptive_loop(*build, slack=[[10.0], [10.0]])
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        loop = nac.create_adaptive_loop(*build, slack=[[-10.0], [10.0]],
                                        on_failure='raise')
    runs_to_the_end(loop, np.linspace(0, 15, 1501), [1.0, 1.0])


def test_score_slack_unstable_pole_a_sign_or_design_slack_fixes_it():
    model = vdp.create_nominal_model()
    report = nac.score_slack(model, [[10.0], [10.0]])
    assert any("change the direction of C (for example a sign), or use "
               "design_slack" in p for p in report.problems)
    assert nac.score_slack(model, [[-10.0], [10.0]]).ok
    assert nac.score_slack(model, nac.design_slack(model).C).ok


def test_score_slack_slow_pole_design_slack_places_it_faster():
    model = vdp.create_nominal_model()
    report = nac.score_slack(model, [[-10.0], [0.5]])
    assert any("place the slack poles faster (design_slack)" in p
               for p in report.problems)
    design = nac.design_slack(model)
    assert design.ok and not design.problems
    assert design.slack_poles[0].real.max() < report.slack_poles[0].real.max()


def test_score_slack_singular_G_a_C_outside_range_g0_fixes_it():
    model = vdp.create_nominal_model()     # g0 = [0, 1]
    report = nac.score_slack(model, [[0.0], [1.0]])
    assert any("choose C with columns outside range(g0) there" in p
               for p in report.problems)
    fixed = nac.score_slack(model, [[-1.0], [1.0]])
    assert fixed.ok and np.all(np.isfinite(fixed.condition))


def test_singular_reason_a_C_that_makes_G_nonsingular_fixes_it():
    f0 = lambda t, x, p: np.array([x[1], 0.0])      # noqa: E731
    bad = nac.ModelSplit(f0, [[0.0], [1.0]], 2, 1, slack=[[0.0], [2.0]])
    assert "choose C so that G is nonsingular" in bad.singular_reason(
        0.0, np.zeros(2), {})
    good = nac.ModelSplit(f0, [[0.0], [1.0]], 2, 1, slack=[[-1.0], [1.0]])
    assert np.linalg.cond(good.G(0.0, np.zeros(2), {})) < 10


def x_times_u():
    """``x0' = x1, x1' = x0 u``: no control at x0 = 0."""
    return ct.nlsys(lambda t, x, u, p: [x[1], x[0] * u[0]], None, states=2,
                    inputs=1)


def test_design_slack_rank_deficient_g0_another_x0_or_g0_fixes_it():
    model = x_times_u()
    with pytest.raises(ct.ControlArgument, match="choose another operating "
                       "point x0, or check g0"):
        nac.design_slack(model)
    assert nac.design_slack(model, x0=[1.0, 0.0]).ok
    # a g0 given wrong (zero) names it too; the right g0 designs
    vdp_model = vdp.create_nominal_model()
    with pytest.raises(ct.ControlArgument, match="or check g0"):
        nac.design_slack(vdp_model, g0=lambda t, x, p: np.zeros((2, 1)))
    assert nac.design_slack(vdp_model, g0=vdp.control_map).ok


def test_design_slack_uncoupled_another_x0_or_a_control_fixes_it():
    # x0' = x0 x1 + x0: the coupling to x1 is x0, zero at x0 = 0
    model = ct.nlsys(lambda t, x, u, p: [x[0] * x[1] - x[0], u[0]], None,
                     states=2, inputs=1)
    with pytest.raises(ct.ControlArgument, match="choose another operating "
                       "point x0 or add a control"):
        nac.design_slack(model)
    assert nac.design_slack(model, x0=[1.0, 0.0]).slack_poles[0].real.max() < 0
    # a control on x0 too: square, every state reached, no slack needed
    square = ct.nlsys(lambda t, x, u, p: [x[0] * x[1] - x[0] + u[1], u[0]],
                      None, states=2, inputs=2)
    split = nac.split_model(square)
    assert split.nslack == 0
    assert np.linalg.matrix_rank(split.G(0.0, np.zeros(2), {})) == 2


def test_design_slack_repeated_poles_distinct_ones_place():
    chain = ct.nlsys(lambda t, x, u, p: [x[1], x[2], u[0]], None, states=3,
                     inputs=1)
    with pytest.raises(ct.ControlArgument, match="otherwise choose distinct "
                       "poles, each repeated at most 1 times"):
        nac.design_slack(chain, poles=[-1.0, -1.0])
    design = nac.design_slack(chain, poles=[-1.0, -2.0])
    np.testing.assert_allclose(np.sort(design.slack_poles[0].real),
                               [-2.0, -1.0], atol=1e-6)


def test_design_slack_region_as_rows_the_pair_it_names_works():
    model = vdp.create_nominal_model()
    rows = [[-1.0, 1.0], [-2.0, 2.0]]
    with pytest.raises(ct.ControlArgument) as info:
        nac.design_slack(model, region=rows)
    message = str(info.value)
    assert re.search(r"give region=\(\[-1\.? -2\.?\], \[1\.? 2\.?\]\)",
                     message), message
    design = nac.design_slack(model, region=([-1.0, -2.0], [1.0, 2.0]))
    assert design.ok and len(design.points) > 1


def test_snac_region_as_pair_the_rows_it_names_work():
    model = ct.nlsys(lambda t, x, u, p: [x[1], u[0]], None, states=2,
                     inputs=1)
    pair = ([-1.0, -2.0], [1.0, 2.0])
    with pytest.raises((ct.ControlArgument, ct.ControlDimension),
                       match=r"give 2 rows \(low, high\), "
                       r"np.column_stack\(region\)"):
        nac.create_snac_controller(model, Q=1, R=1, region=pair, degree=3,
                                   stages=1)
    ctrl = nac.create_snac_controller(model, Q=1, R=1, degree=3, stages=1,
                                      region=np.column_stack(pair))
    assert ctrl.ninputs >= 2
