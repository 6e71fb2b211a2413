"""Every remedy a message suggests is applied here and shown to help.

Advice in an error, a warning or a report is a claim: each test builds the
situation where the message appears, does exactly what it says, and shows
that this helps (the call works, the run reaches the end, the warning or
the problem is gone).  `test_every_piece_of_advice_has_a_test` scans the
package's string literals for advice and asserts that each is listed in
`ADVICE` with the test that applies it.
"""

import ast
import functools
import pathlib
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


# --- API corrections --------------------------------------------------------

def scalar_blocks():
    plant = ct.nlsys(lambda t, x, u, p: -x + u + 0.5, None, states=['x[0]'],
                     inputs=['u[0]'], outputs=['x[0]'], name='plant')
    nominal = ct.nlsys(lambda t, x, u, p: -x + u, None, states=['xn[0]'],
                       inputs=['un[0]'], outputs=['xn[0]'],
                       name='nominal_model')
    lqr = nac.create_lqr_controller(nominal, Q=1, R=1)
    nets = nac.ChannelNetworks([nac.KroneckerBasis(x={0: 'trig'})])
    return plant, nominal, lqr, nets


T_SHORT = np.linspace(0, 1, 101)


def test_saturation_report_a_loop_with_input_limits_has_one():
    plant, nominal, lqr, nets = scalar_blocks()
    loop = nac.create_adaptive_loop(plant, nominal, lqr, nets)
    resp = nac.simulate(loop.sys, T_SHORT, 0, loop.initial_state([1.0]))
    with pytest.raises(ct.ControlArgument, match=r"simulate a loop built "
                       r"with input_limits=\(lower, upper\)"):
        nac.saturation_report(resp)
    limited = nac.create_adaptive_loop(plant, nominal, lqr, nets,
                                       input_limits=(-0.2, 0.2))
    resp = nac.simulate(limited.sys, T_SHORT, 0, limited.initial_state([1.0]))
    assert nac.saturation_report(resp).fraction[0] > 0


def test_over_actuated_controller_an_allocation_builds_it():
    nominal, split, nets = over_actuated()
    with pytest.raises(ct.ControlArgument, match="choose an allocation: "
                       "'min-norm', a vector of 3 weights, or 'lp'"):
        nac.create_model_following_controller(nominal, split, nets, K=1.0)
    for allocation in ('min-norm', [1.0, 2.0, 4.0], 'lp'):
        ctrl = nac.create_model_following_controller(
            nominal, split, nets, K=1.0, allocation=allocation)
        assert ctrl.noutputs >= 3


def test_over_actuated_newton_the_fixed_point_builds_it():
    nominal, split, nets = over_actuated()
    with pytest.raises(ct.ControlArgument, match="use solver='fixed-point' "
                       "with the allocation"):
        nac.create_model_following_controller(
            nominal, split, nets, K=1.0, allocation='min-norm',
            solver='newton')
    nac.create_model_following_controller(
        nominal, split, nets, K=1.0, allocation='min-norm',
        solver='fixed-point')


def test_lp_allocation_compiled_the_uncompiled_or_a_linear_one_builds():
    from neuroadapt_ctrl import _kernels
    if not _kernels.available():
        pytest.skip("compiled=True needs numba")
    nominal, split, nets = over_actuated()
    with pytest.raises(ct.ControlArgument, match=r"use compiled=None or "
                       r"False, or a linear allocation"):
        nac.create_model_following_controller(
            nominal, split, nets, K=1.0, allocation='lp', compiled=True)
    for options in (dict(allocation='lp', compiled=None),
                    dict(allocation='lp', compiled=False),
                    dict(allocation='min-norm', compiled=True),
                    dict(allocation=[1.0, 2.0, 4.0], compiled=True)):
        nac.create_model_following_controller(nominal, split, nets, K=1.0,
                                              **options)


@pytest.fixture(scope='module')
def resp():
    sys = ct.nlsys(lambda t, x, u, p: -x, None, states=['x[0]'],
                   outputs=['x[0]'], inputs=0)
    return ct.input_output_response(sys, T_SHORT, 0, [1.0])


def test_an_outputs_array_the_response_itself_works(resp):
    with pytest.raises(ct.ControlArgument, match=r"\(pass the response "
                       r"itself, not resp.outputs\)"):
        nac.signal(resp.outputs, 'x[0]')
    np.testing.assert_allclose(nac.signal(resp, 'x[0]'), np.exp(-T_SHORT),
                               rtol=1e-3)


def test_signals_of_one_name_signal_works(resp):
    with pytest.raises(ct.ControlArgument, match=r"use signal\(resp, "
                       r"'x\[0\]'\) for one signal"):
        nac.signals(resp, 'x[0]')
    assert nac.signal(resp, 'x[0]').shape == T_SHORT.shape


def split_without_f():
    f0 = lambda t, x, p: np.array([x[1], -x[0]])        # noqa: E731
    g0 = [[0.0], [1.0]]
    return f0, g0


def test_keep_residual_needs_f_split_model_or_f_given_works():
    f0, g0 = split_without_f()
    bare = nac.ModelSplit(f0, g0, 2, 1, slack=[[-1.0], [1.0]])
    f = lambda t, x, u, p: f0(t, x, p) + np.array([0.0, u[0]])   # noqa: E731
    model = ct.nlsys(f, None, states=2, inputs=1, name='nominal_model')
    given = nac.ModelSplit(f0, g0, 2, 1, slack=[[-1.0], [1.0]], f=f)
    derived = nac.split_model(model, slack=[[-1.0], [1.0]])
    nets = nac.ChannelNetworks(nac.KroneckerBasis(x={0: 'trig'}), nstates=2)
    advice = (r"build the split with split_model or pass f= to ModelSplit")
    with pytest.raises(ct.ControlArgument, match=advice):
        nac.create_approximate_system(bare, keep_residual=True)
    with pytest.raises(ct.ControlArgument, match=advice):
        nac.create_model_following_controller(model, bare, nets, K=1.0,
                                              keep_residual=True)
    with pytest.raises(ct.ControlArgument, match=r"pass f= \(or build the "
                       r"split with split_model\)"):
        bare.residual(0.0, np.zeros(2), np.zeros(1), {})
    for split in (given, derived):
        nac.create_approximate_system(split, keep_residual=True)
        nac.create_model_following_controller(model, split, nets, K=1.0,
                                              keep_residual=True)
        np.testing.assert_allclose(
            split.residual(0.0, [1.0, 2.0], [3.0], {}), 0.0, atol=1e-6)


def test_augment_with_split_slack_or_create_adaptive_loop_works():
    plant, nominal, ctrl, _ = vdp_build()
    T = np.linspace(0, 1, 101)
    split = nac.split_model(nominal, slack=vdp.SLACK)
    with pytest.raises(ct.ControlArgument, match=r"give slack=C for a slack "
                       r"matrix of your own, or build the loop with "
                       r"create_adaptive_loop\(..., split=...\)"):
        nac.augment(plant, nominal, ctrl, [1.0, 1.0], T, split=split)
    loop = nac.augment(plant, nominal, ctrl, [1.0, 1.0], T, slack=vdp.SLACK)
    np.testing.assert_allclose(loop.split.slack(0.0, np.zeros(2), {}),
                               vdp.SLACK)
    loop = nac.create_adaptive_loop(plant, nominal, ctrl,
                                    vdp.create_networks(), split=split)
    runs_to_the_end(loop, T, [1.0, 1.0], compiled=False)


def test_loop_slack_and_split_the_slack_in_split_builds():
    build = vdp_build()
    split = nac.split_model(build[1], slack=vdp.SLACK)
    with pytest.raises(ct.ControlArgument,
                       match="give the slack matrix in split, not both"):
        nac.create_adaptive_loop(*build, split=split, slack=vdp.SLACK)
    loop = nac.create_adaptive_loop(*build, split=split, on_failure='raise')
    runs_to_the_end(loop, T_SHORT, [1.0, 1.0])


def test_a_nominal_controller_on_the_plant_built_on_the_model_works():
    plant, nominal, lqr, nets = scalar_blocks()
    K = np.array([[1.0]])
    on_plant, _ = ct.create_statefbk_iosystem(plant, K,
                                              name='nominal_controller')
    with pytest.raises(ct.ControlArgument, match=r"build it on "
                       r"nominal_model, as ct.create_statefbk_iosystem"
                       r"\(nominal_model, K\)"):
        nac.create_adaptive_loop(plant, nominal, on_plant, nets)
    on_model, _ = ct.create_statefbk_iosystem(nominal, K,
                                              name='nominal_controller')
    loop = nac.create_adaptive_loop(plant, nominal, on_model, nets,
                                    on_failure='raise')
    runs_to_the_end(loop, T_SHORT, [1.0])


def test_a_discrete_block_at_another_period_continuous_or_at_dt_works():
    plant, nominal, lqr, nets = scalar_blocks()
    other = ct.nlsys(None, lqr.outfcn, inputs=lqr.input_labels,
                     outputs=lqr.output_labels, name=lqr.name, dt=0.05)
    with pytest.raises(ct.ControlArgument, match=r"give it continuous \(the "
                       r"loop samples it\) or at dt"):
        nac.create_adaptive_loop(plant, nominal, other, nets, dt=0.1)
    at_dt = ct.nlsys(None, lqr.outfcn, inputs=lqr.input_labels,
                     outputs=lqr.output_labels, name=lqr.name, dt=0.1)
    t = 0.1 * np.arange(11)
    for ctrl in (lqr, at_dt):
        loop = nac.create_adaptive_loop(plant, nominal, ctrl, nets, dt=0.1)
        resp = ct.input_output_response(loop.sys, t, 0,
                                        loop.initial_state([1.0]))
        assert np.all(np.isfinite(resp.outputs))


def test_a_transfer_function_in_a_sampled_loop_as_a_statespace_works():
    plant, nominal, lqr, nets = scalar_blocks()
    tf = ct.tf([-1.0], [0.1, 1.0], inputs='xn[0]', outputs='un[0]',
               name='nominal_controller')
    with pytest.raises(ct.ControlArgument, match=r"give a NonlinearIOSystem, "
                       r"a StateSpace or a discrete-time system at dt"):
        nac.create_adaptive_loop(plant, nominal, tf, nets, dt=0.1)
    ss = ct.ss(tf, inputs='xn[0]', outputs='un[0]', name='nominal_controller')
    loop = nac.create_adaptive_loop(plant, nominal, ss, nets, dt=0.1)
    resp = ct.input_output_response(loop.sys, 0.1 * np.arange(11), 0,
                                    loop.initial_state([1.0]))
    assert np.all(np.isfinite(resp.outputs))


def test_fuse_of_a_loop_its_system_works():
    plant, nominal, lqr, nets = scalar_blocks()
    loop = nac.create_adaptive_loop(plant, nominal, lqr, nets)
    with pytest.raises(ct.ControlArgument, match=r"\(pass loop.sys, the "
                       r"loop's system\)"):
        nac.fuse(loop)
    fused = nac.fuse(loop.sys)
    x = loop.initial_state([1.0])
    np.testing.assert_allclose(fused.dynamics(0.0, x, []),
                               loop.diagram.dynamics(0.0, x, []), atol=1e-12)


def test_dynamic_inversion_clip_too_small_a_larger_clip_works():
    model = ct.nlsys(lambda t, x, u, p: [x[1], 2 * np.tanh(u[0])], None,
                     states=2, inputs=1, outputs=2)
    tanh = (np.tanh, np.arctanh, 1.0)
    with pytest.raises(ct.ControlArgument, match="use a larger clip"):
        nac.create_dynamic_inversion_controller(model, [0], [1],
                                                input_map=tanh, clip=1e-17)
    di = nac.create_dynamic_inversion_controller(model, [0], [1],
                                                 input_map=tanh, clip=1e-3)
    y = di.output(0, [], [0.0, 0.0, 0.1, 0.0, 0.0])
    assert np.isclose(y[0], np.arctanh(0.05))


def test_region_note_of_a_state_that_does_not_move_the_region_given_sets_it():
    x = np.vstack([np.linspace(1.0, 2.0, 11), np.zeros(11)])
    u = np.linspace(0.0, 1.0, 11)[None, :]
    run = nac.OperatingRegion.from_trajectory(x, u)
    assert any("(give the region to set it)" in note for note in run.notes)
    given = nac.OperatingRegion.from_bounds(x=([1.0, -0.5], [2.0, 0.5]),
                                            u=([0.0], [1.0]))
    assert not given.notes
    np.testing.assert_allclose(given.x_scale, [0.5, 0.5])


# --- simulate ---------------------------------------------------------------

def test_a_step_past_rk4s_limit_is_named_and_a_smaller_step_runs():
    # the loop's fastest rate at the start is 13.5: RK4 diverges past a
    # step of 2.785 / 13.5 = 0.207
    loop = nac.create_adaptive_loop(*vdp_build(), slack=vdp.SLACK,
                                    on_failure='raise')
    T = np.linspace(0, 5, 11)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        with pytest.raises(ct.ControlArgument, match=r"step: RK4 with a "
                           r"fixed step=0.3, and the loop's fastest rate at "
                           r"the start is 13\.\d .*step x rate = 4\.0\d is "
                           r"past RK4's stability limit 2\.785: .*try a "
                           r"smaller step, at most 0\.207"):
            nac.simulate(loop.sys, T, 0, loop.initial_state([1.0, 1.0]),
                         step=0.3)
    runs_to_the_end(loop, T, [1.0, 1.0], step=0.2)
    # the same through python-control with nac.RK4, at the step it gives
    for step in (0.3, 0.2):
        run = functools.partial(
            ct.input_output_response, loop.sys, T, 0,
            loop.initial_state([1.0, 1.0]), solve_ivp_method=nac.RK4,
            solve_ivp_kwargs={'step': step})
        if step == 0.3:
            with pytest.raises(ValueError, match=r"try a smaller step, at "
                               r"most 0\.207"):
                run()
        else:
            with warnings.catch_warnings():
                warnings.simplefilter('ignore')
                assert np.all(np.isfinite(run().states))


def test_a_failed_solve_at_a_stable_step_is_not_blamed_on_the_step():
    # C = [10, 10]: a slack pole at +1, the solve fails whatever the step;
    # step x rate = 0.27 is well inside RK4's limit, so no step advice
    with pytest.warns(UserWarning, match="slack pole"):
        loop = nac.create_adaptive_loop(*vdp_build(), slack=[[10.0], [10.0]],
                                        on_failure='raise')
    T = np.linspace(0, 15, 151)
    for step in (0.02, 0.005):
        with pytest.raises(nac.ControlSolveError) as info:
            nac.simulate(loop.sys, T, 0, loop.initial_state([1.0, 1.0]),
                         step=step)
        assert "smaller step" not in str(info.value)
        assert "or the slack matrix" in str(info.value)


def test_step_with_an_adaptive_method_max_step_bounds_it(recwarn):
    plant, nominal, lqr, nets = scalar_blocks()
    loop = nac.create_adaptive_loop(plant, nominal, lqr, nets)
    x0 = loop.initial_state([1.0])
    with pytest.warns(UserWarning, match=r"bound them with max_step=\.\.\."):
        nac.simulate(loop.sys, T_SHORT, 0, x0, method='RK45', step=0.05,
                     compiled=False)
    recwarn.clear()
    resp = nac.simulate(loop.sys, T_SHORT, 0, x0, method='RK45',
                        compiled=False, solve_ivp_kwargs={'max_step': 0.05})
    assert not [w for w in recwarn if 'no effect' in str(w.message)]
    assert resp.success and resp.time[-1] == T_SHORT[-1]


# --- split_model's g0 -------------------------------------------------------

def clipped_model():
    """``x0' = x1, x1' = max(u, 0)``: no derivative at U = 0."""
    return ct.nlsys(lambda t, x, u, p: [x[1], max(u[0], 0.0)], None,
                    states=2, inputs=1, name='nominal_model')


def test_a_kink_at_U0_an_operating_input_or_g0_given_splits_it():
    model = clipped_model()
    with pytest.raises(ct.ControlArgument, match=r"split it where the plant "
                       r"operates, split_model\(sys, u0=...\) .*or pass the "
                       r"derivative you mean: split_model\(sys, g0=...\)"):
        nac.split_model(model, slack=[[-1.0], [1.0]]).check(
            0.0, np.array([0.3, -0.2]), {})
    for split in (nac.split_model(model, slack=[[-1.0], [1.0]], u0=[1.0]),
                  nac.split_model(model, slack=[[-1.0], [1.0]],
                                  g0=lambda t, x, p: np.array([[0.0], [1.0]]))):
        split.check(0.0, np.array([0.3, -0.2]), {})
        np.testing.assert_allclose(split.g0(0.0, np.zeros(2), {}),
                                   [[0.0], [1.0]], atol=1e-6)


def test_a_deadzone_at_U0_the_derivative_given_splits_it():
    def deadzone(t, x, u, p):
        return [x[1], np.sign(u[0]) * max(abs(u[0]) - 0.1, 0.0)]
    model = ct.nlsys(deadzone, None, states=2, inputs=1)
    with pytest.raises(ct.ControlArgument, match=r"either the model has a "
                       r"deadzone at U = 0 \(pass the derivative you mean: "
                       r"split_model\(sys, g0=...\)\)"):
        nac.split_model(model, slack=[[-1.0], [1.0]]).check(
            0.0, np.array([0.3, -0.2]), {})
    split = nac.split_model(model, slack=[[-1.0], [1.0]], g0=[[0.0], [1.0]])
    split.check(0.0, np.array([0.3, -0.2]), {})


# --- sweeps -----------------------------------------------------------------

def decay(k=1.0):
    """``x' = -k x``, outputs x[0] and u[0] = x: a scenario for sweeps."""
    sys = ct.nlsys(lambda t, x, u, p: -k * x, lambda t, x, u, p: [x[0], x[0]],
                   states=['x[0]'], outputs=['x[0]', 'u[0]'], inputs=0,
                   name='decay')
    return nac.systems._cases.Case(sys, np.array([1.0]))


def sweep(**changes):
    args = dict(build=decay, parameters={'k': [1.0, 2.0]},
                metrics={'final': nac.final_error}, timepts=T_SHORT)
    args.update(changes)
    return nac.sweep(**args)


def test_sweep_a_metric_factory_called_works():
    with pytest.raises(ct.ControlArgument, match=r"tracking_error\(period\) "
                       r"\(call it\)"):
        sweep(metrics={'track': nac.tracking_error})

    def factory(threshold=1.0, scale=2.0):
        return lambda resp, case: threshold
    with pytest.warns(RuntimeWarning, match=r"pass the metric \(the factory "
                      r"called\), not the factory"):
        sweep(metrics={'m': factory})
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        result = sweep(metrics={'track': nac.final_error, 'm': factory()})
    assert list(result.table['status']) == ['ok', 'ok']
    assert list(result.table['m']) == [1.0, 1.0]


def test_sweep_a_closure_in_a_process_pool_module_level_or_serial_works():
    from concurrent.futures import ProcessPoolExecutor
    closure = lambda k: decay(k)        # noqa: E731
    with ProcessPoolExecutor(max_workers=1) as pool:
        with pytest.raises(ct.ControlArgument, match=r"define it at module "
                           r"level \(or run serially, or on dask"):
            sweep(build=closure, executor=pool)
        result = sweep(build=decay, executor=pool)     # at module level
    assert list(result.table['status']) == ['ok', 'ok']
    assert list(sweep(build=closure).table['status']) == ['ok', 'ok']


def test_sweep_an_executor_class_an_instance_works():
    from concurrent.futures import ThreadPoolExecutor
    with pytest.raises(ct.ControlArgument, match=r"\(create one: "
                       r"ThreadPoolExecutor\(...\)\)"):
        sweep(executor=ThreadPoolExecutor)
    with ThreadPoolExecutor(max_workers=1) as pool:
        assert list(sweep(executor=pool).table['status']) == ['ok', 'ok']


def test_plot_envelope_of_a_history_not_kept_keep_works():
    import matplotlib
    matplotlib.use('Agg')
    with pytest.raises(ct.ControlArgument, match=r"\(pass keep=\[...\] to "
                       r"sweep\)"):
        nac.plot_envelope(sweep(), 'x[0]')
    ax = nac.plot_envelope(sweep(keep=['x[0]']), 'x[0]')
    assert ax.get_ylabel() == 'x[0]'


# --- compiled paths ---------------------------------------------------------

@pytest.mark.slow
def test_python_blocks_compilable_ones_run_compiled():
    from neuroadapt_ctrl import _kernels, compiled
    if not _kernels.available():
        pytest.skip("numba is not installed")

    def model(t, x, u, p):
        return np.array([-x[0] + u[0]])

    def plant_rhs(t, x, u, p):
        return np.array([helper(x[0]) + u[0]])
    helper = lambda x: -x       # noqa: E731
    blocks = dict(states=['x[0]'], inputs=['u[0]'], outputs=['x[0]'])
    python = nac.create_adaptive_loop(*scalar_blocks())
    with pytest.warns(compiled.CompiledPathWarning, match=r"make (it|each) "
                      r"numba-compilable with nac.compilable / "
                      r"nac.compilable_system"):
        nac.simulate(python.sys, T_SHORT, 0, python.initial_state([1.0]))
    nominal = nac.compilable_system(
        model, states=['xn[0]'], inputs=['un[0]'], outputs=['xn[0]'],
        name='nominal_model')
    nets = nac.ChannelNetworks([nac.KroneckerBasis(x={0: 'trig'})])
    lqr = nac.create_lqr_controller(nominal, Q=1, R=1)
    unmarked = nac.create_adaptive_loop(
        nac.compilable_system(plant_rhs, name='plant', **blocks), nominal,
        lqr, nets)
    with pytest.raises(ct.ControlArgument, match=r"mark it with nac.jitable"):
        nac.simulate(unmarked.sys, T_SHORT, 0, unmarked.initial_state([1.0]),
                     compiled=True)
    marked_helper = nac.jitable(lambda x: -x)      # the remedy: marked

    def marked_rhs(t, x, u, p):
        return np.array([marked_helper(x[0]) + u[0]])
    marked = nac.create_adaptive_loop(
        nac.compilable_system(marked_rhs, name='plant', **blocks), nominal,
        lqr, nets)
    with warnings.catch_warnings():
        warnings.simplefilter('error', compiled.CompiledPathWarning)
        resp = nac.simulate(marked.sys, T_SHORT, 0,
                            marked.initial_state([1.0]), compiled=True)
    assert resp.success


# --- the registry -----------------------------------------------------------

#: Every piece of advice in the package, by (module, a phrase of it), and
#: the test that applies it and shows that it helps
def test_tune_given_a_gain_its_factors_search_it():
    nominal = vdp.create_nominal_model()
    args = ([vdp.create_plant()], nominal,
            vdp.create_nominal_controller(nominal), [1.0, 1.0],
            np.linspace(0, 1, 101))
    with pytest.raises(ct.ControlArgument, match=r"Ka: tune searches it "
                       r"with K \(Ka = 4 K; give the factors K=\)"):
        nac.tune(*args, gamma=(1.0,), Ka=8.0)
    # the remedy: the gain as a factor of the rule's, searched
    found = nac.tune(*args, K=(2.0,), gamma=(1.0,))
    assert found.K_factor == 2.0
    rule = nac.augment(args[0][0], *args[1:]).design
    assert found.K == pytest.approx(2.0 * rule.K)


ADVICE = {
    ('loop.py', "give dt (the sample period), or leave"):
        'test_sampling_options_without_dt_are_named',
    ('actuator.py', "simulate a loop built with input_limits"):
        'test_saturation_report_a_loop_with_input_limits_has_one',
    ('allocation.py', "choose an allocation"):
        'test_over_actuated_controller_an_allocation_builds_it',
    ('analysis.py', "pass the response itself, not resp.outputs"):
        'test_an_outputs_array_the_response_itself_works',
    ('analysis.py', "for one signal"):
        'test_signals_of_one_name_signal_works',
    ('approximate.py', "build the split with split_model or pass f="):
        'test_keep_residual_needs_f_split_model_or_f_given_works',
    ('approximate.py', "nac.fallback_report(resp) lists the events"):
        'test_fallback_warning_names_fallback_report_which_lists_the_events',
    ('augmentation.py', "give slack=C for a slack matrix of your own"):
        'test_augment_with_split_slack_or_create_adaptive_loop_works',
    ('augmentation.py', "takes it unless given another"):
        'test_a_loop_too_fast_for_the_paper_step_runs_at_its_design_step',
    ('augmentation.py', "simulate it on multiples of dt (nac.simulate"):
        'test_a_sampled_augment_loop_says_so_and_runs_as_it_says',
    ('augmentation.py', "to its steady state (as a motor's current"):
        'test_a_mode_too_fast_for_the_span_is_named_with_the_state_to_neglect',
    ('compiled.py', "make it numba-compilable with nac.compilable"):
        'test_python_blocks_compilable_ones_run_compiled',
    ('compiled.py', "mark it with nac.jitable"):
        'test_python_blocks_compilable_ones_run_compiled',
    ('controller.py', "build the split with split_model or pass f="):
        'test_keep_residual_needs_f_split_model_or_f_given_works',
    ('controller.py', "use solver='fixed-point' with the allocation"):
        'test_over_actuated_newton_the_fixed_point_builds_it',
    ('controller.py', "use compiled=None or False, or a linear allocation"):
        'test_lp_allocation_compiled_the_uncompiled_or_a_linear_one_builds',
    ('fused.py', "pass loop.sys, the loop's system"):
        'test_fuse_of_a_loop_its_system_works',
    ('loop.py', "give dt (the sample period) too"):
        'test_a_computation_delay_applies_the_last_samples_control',
    ('slack.py', "change C's direction (a sign, say)"):
        'test_loop_slack_pole_warning_a_sign_of_C_removes_it',
    ('loop.py', "give the slack matrix in split, not both"):
        'test_loop_slack_and_split_the_slack_in_split_builds',
    ('loop.py', "build it on nominal_model"):
        'test_a_nominal_controller_on_the_plant_built_on_the_model_works',
    ('model.py', "choose C so that G is nonsingular"):
        'test_singular_reason_a_C_that_makes_G_nonsingular_fixes_it',
    ('model.py', "pass f= (or build the split with split_model)"):
        'test_keep_residual_needs_f_split_model_or_f_given_works',
    ('model.py', "Pass the derivative you mean: split_model(sys, g0=...)"):
        'test_a_deadzone_at_U0_the_derivative_given_splits_it',
    ('model.py', "deadzone at {} (pass the derivative you mean"):
        'test_a_deadzone_at_U0_the_derivative_given_splits_it',
    ('model.py', "split_model(sys, u0=...)"):
        'test_a_kink_at_U0_an_operating_input_or_g0_given_splits_it',
    ('nominal.py', "use a larger clip"):
        'test_dynamic_inversion_clip_too_small_a_larger_clip_works',
    ('region.py', "give the region to set it"):
        'test_region_note_of_a_state_that_does_not_move_the_region_given_'
        'sets_it',
    ('sampled.py', "give it continuous (the loop samples it) or at dt"):
        'test_a_discrete_block_at_another_period_continuous_or_at_dt_works',
    ('sampled.py', "give a NonlinearIOSystem, a StateSpace"):
        'test_a_transfer_function_in_a_sampled_loop_as_a_statespace_works',
    ('simulate.py', "bound them with max_step"):
        'test_step_with_an_adaptive_method_max_step_bounds_it',
    ('integrators.py', "try a smaller step"):
        'test_a_step_past_rk4s_limit_is_named_and_a_smaller_step_runs',
    ('simulate.py', "try a smaller step"):
        'test_a_step_past_rk4s_limit_is_named_and_a_smaller_step_runs',
    ('slack.py', "otherwise choose distinct poles"):
        'test_design_slack_repeated_poles_distinct_ones_place',
    ('slack.py', "give region=("):
        'test_design_slack_region_as_rows_the_pair_it_names_works',
    ('slack.py', "choose another operating point x0, or check g0"):
        'test_design_slack_rank_deficient_g0_another_x0_or_g0_fixes_it',
    ('slack.py', "choose C with columns outside range(g0) there"):
        'test_score_slack_singular_G_a_C_outside_range_g0_fixes_it',
    ('slack.py', "change the direction of C (for example a sign)"):
        'test_score_slack_unstable_pole_a_sign_or_design_slack_fixes_it',
    ('slack.py', "choose another operating point x0 or add a control"):
        'test_design_slack_uncoupled_another_x0_or_a_control_fixes_it',
    ('slack.py', "place the slack poles faster (design_slack)"):
        'test_score_slack_slow_pole_design_slack_places_it_faster',
    ('snac.py', "np.column_stack(region)"):
        'test_snac_region_as_pair_the_rows_it_names_work',
    ('solver.py', "nac.design_slack places them"):
        'test_an_unstable_slack_pole_warns_and_its_failure_names_the_slack',
    ('solver.py', "raising nac_maxiter cannot help: solver='newton'"):
        'test_a_map_that_does_not_contract_is_named',
    ('solver.py', "Raising nac_maxiter only helps while the rate stays"):
        'test_a_barely_contracting_map_advises_bounding_the_weights',
    ('solver.py', "more iterations only move the failure later: solver="):
        'test_a_slowly_contracting_map_advises_newton',
    ('solver.py', "though the map contracts"):
        'test_a_slow_contraction_advises_maxiter',
    ('studies.py', "(call it)"):
        'test_sweep_a_metric_factory_called_works',
    ('studies.py', "pass the metric (the factory called)"):
        'test_sweep_a_metric_factory_called_works',
    ('studies.py', "define it at module level (or run serially"):
        'test_sweep_a_closure_in_a_process_pool_module_level_or_serial_works',
    ('studies.py', "(create one: "):
        'test_sweep_an_executor_class_an_instance_works',
    ('tuning.py', "give the factors K="):
        'test_tune_given_a_gain_its_factors_search_it',
    ('simulate.py', "leave evaluation_times='T'"):
        'test_a_sampled_loop_is_simulated_on_its_own_grid',
    ('studies.py', "pass keep=[...] to sweep"):
        'test_plot_envelope_of_a_history_not_kept_keep_works',
}

#: An imperative remedy at the start of a clause, a call of the library's
#: suggested in parentheses, or a solver named after a colon
VERBS = ("try|use|pass|give|raise|choose|change|scale|let|add|call|build|"
         "split|place|mark|make|define|simulate|bound|check|set|create|"
         "increase|reduce|shorten|widen|narrow|remove|drop|install|supply|"
         "provide|select|pick|replace|wrap|convert|run|leave")
ADVICE_PATTERN = re.compile(
    r"(?:^|[;:,(]\s*|\.\s+|\bor\s+|\botherwise\s+|\bthen\s+)(?:" + VERBS
    + r")\s+(?!\{\}\()[\w'\"({]|\(\s*nac\.\w+\(|:\s*solver=|\bplaces? them\b", re.I)


def string_literals(source):
    """``(line, text)`` of each string literal but docstrings, an f-string
    joined (its fields as ``{}``)."""
    tree = ast.parse(source)
    skip = {id(node.body[0].value) for node in ast.walk(tree)
            if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef,
                                 ast.AsyncFunctionDef))
            and node.body and isinstance(node.body[0], ast.Expr)
            and isinstance(node.body[0].value, ast.Constant)}
    for node in ast.walk(tree):
        if isinstance(node, ast.JoinedStr):
            skip.update(id(value) for value in node.values)
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Constant) and isinstance(node.value, str):
            yield node.lineno, node.value
        elif isinstance(node, ast.JoinedStr):
            yield node.lineno, ''.join(
                value.value if isinstance(value, ast.Constant) else '{}'
                for value in node.values)


def advice_in(source):
    """The string literals of `source` that give advice (messages only:
    generated code, with its newlines, is not one)."""
    return [(line, text) for line, text in string_literals(source)
            if len(text) > 25 and '\n' not in text.strip()
            and ADVICE_PATTERN.search(text)]


def test_fallback_warning_names_fallback_report_which_lists_the_events():
    # one iteration to 1e-15: the solve fails at once, the loop falls back
    loop = nac.create_adaptive_loop(*vdp_build(), slack=vdp.SLACK)
    with pytest.warns(nac.FallbackWarning, match=r"nac.fallback_report\(resp"
                      r"\) lists the events"):
        resp = nac.simulate(loop.sys, np.linspace(0, 1, 11), 0,
                            loop.initial_state([1.0, 1.0]),
                            params={'nac_maxiter': 1, 'nac_tol': 1e-15})
    report = nac.fallback_report(resp)
    assert report.count >= 1 and report.fraction > 0
    assert "fallback event(s)" in str(report)


def test_fallback_report_of_sparse_samples_bounds_the_share_and_dense_ones_time_it():
    # the solve fails from the first step on; sampled at the ends only, the
    # events cannot be timed: the report bounds the share (0 to 100 %)
    # rather than read it as 0 %, and denser samples time it
    loop = nac.create_adaptive_loop(*vdp_build(), slack=vdp.SLACK)
    T = np.linspace(0, 1, 201)
    runs = []
    for times in ([0.0, 1.0], T):
        with warnings.catch_warnings():
            warnings.simplefilter('ignore', nac.FallbackWarning)
            runs.append(nac.fallback_report(nac.simulate(
                loop.sys, T, 0, loop.initial_state([1.0, 1.0]),
                params={'nac_maxiter': 1, 'nac_tol': 1e-15},
                evaluation_times=times)))
    sparse, dense = runs
    assert sparse.fraction_bounds == (0.0, 1.0)
    assert "(between 0 and 100 %: the events are seen at the response's " \
        "samples only; evaluation_times more dense" in str(sparse)
    low, high = dense.fraction_bounds
    assert high - low <= 0.01 and low <= dense.fraction <= high
    assert dense.fraction > 0.9 and "between" not in str(dense)


def test_the_detector_finds_advice_and_passes_causes():
    found = [text for _, text in advice_in(
        'raise ValueError(f"x: expected a number, got {x}; use float(x)")\n'
        'warn("the loop is slow; no remedy is known to this message")\n'
        'lines.append(f"step: at most {h} (nac.simulate(..., step=h))")\n'
        'raise ValueError("bound: expected values of at least 1")\n')]
    assert found == ["x: expected a number, got {}; use float(x)",
                     "step: at most {} (nac.simulate(..., step=h))"]


def test_every_piece_of_advice_has_a_test():
    found = [(path.name, line, text)
             for path in sorted(PACKAGE.rglob('*.py'))
             for line, text in advice_in(path.read_text())]
    assert len(found) >= len(ADVICE) // 2      # the scan reads the package
    untested = [f"{module}:{line}: {text}" for module, line, text in found
                if not any(module == key[0] and key[1] in text
                           for key in ADVICE)]
    assert not untested, (
        "advice without a test in ADVICE (apply it in a test, or say the "
        "cause and 'no remedy is known to this message'):\n"
        + "\n".join(untested))
    stale = [key for key in ADVICE if not any(
        module == key[0] and key[1] in text for module, _, text in found)]
    assert not stale, f"ADVICE lists advice the package no longer gives: " \
        f"{stale}"
    tests = {node.name for path in TESTS.glob('test_*.py')
             for node in ast.walk(ast.parse(path.read_text()))
             if isinstance(node, ast.FunctionDef)
             and node.name.startswith('test_')}
    missing = sorted(set(ADVICE.values()) - tests)
    assert not missing, f"ADVICE names tests that do not exist: {missing}"


def test_rtol_with_rk4_is_named_and_an_adaptive_method_reads_it():
    # the warning's statement, applied: RK45 takes the tolerance
    sys = ct.nlsys(lambda t, x, u, p: -x, None, states=['x[0]'], inputs=0,
                   outputs=['x[0]'], name='decay')
    T = np.linspace(0, 2, 21)
    with pytest.warns(UserWarning, match=r"rtol has no effect with "
                      r"method='RK4' .* an adaptive method such as 'RK45' "
                      r"reads rtol"):
        nac.simulate(sys, T, 0, [1.0], rtol=1e-9)
    with warnings.catch_warnings():
        warnings.simplefilter('error', UserWarning)
        tight = nac.simulate(sys, T, 0, [1.0], method='RK45', rtol=1e-10,
                             atol=1e-12)
    loose = nac.simulate(sys, T, 0, [1.0], method='RK45', rtol=1e-2)
    exact = np.exp(-T)
    assert np.abs(tight.states[0] - exact).max() < 1e-8
    assert np.abs(loose.states[0] - exact).max() > \
        10 * np.abs(tight.states[0] - exact).max()
