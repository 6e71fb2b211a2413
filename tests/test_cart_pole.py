"""The cart-pole example: equations, linearisation, slack, following."""

import inspect
import pathlib
import pickle
import runpy

import numpy as np
import pytest
import control as ct
from numpydoc.docscrape import FunctionDoc

import neuroadapt_ctrl as nac
from neuroadapt_ctrl.systems import cart_pole as cp

EXAMPLES = pathlib.Path(__file__).parents[1] / 'examples'
NOMINAL, PLANT = cp.NOMINAL, cp.PLANT
STATES = [np.zeros(4), np.array([0.3, -0.4, 0.05, 0.2]),
          np.array([-1.0, 0.7, -0.6, -1.5]), np.array([0.0, 0.0, 1.2, 3.0])]


def barto(x, force, p):
    """Barto, Sutton & Anderson's (1983) cart-pole as written by Florian
    (2007), with the cart's Coulomb friction mu_c sgn(v) replaced by bc v
    (our convention: theta from upright, positive towards +p)."""
    mc, mp, lh, g, bc, bp = (p[key] for key in ('mc', 'mp', 'l', 'g', 'bc', 'bp'))
    _, v, th, om = x
    s, c, M = np.sin(th), np.cos(th), mc + mp
    thdd = (g * s + c * (-force - mp * lh * om ** 2 * s + bc * v) / M
            - bp * om / (mp * lh)) / (lh * (4 / 3 - mp * c ** 2 / M))
    vdd = (force + mp * lh * (om ** 2 * s - thdd * c) - bc * v) / M
    return np.array([v, vdd, om, thdd])


@pytest.mark.parametrize('params', [NOMINAL, PLANT], ids=['nominal', 'plant'])
@pytest.mark.parametrize('p0', [0.0, 2.5])
def test_at_rest_upright_nothing_moves(params, p0):
    np.testing.assert_array_equal(
        cp.vector_field([p0, 0, 0, 0], [0.0], params), np.zeros(4))


@pytest.mark.parametrize('params', [NOMINAL, PLANT], ids=['nominal', 'plant'])
def test_a_force_at_upright_gives_the_textbook_accelerations(params):
    mc, mp, lh = params['mc'], params['mp'], params['l']
    force = 2.0
    rates = cp.vector_field(np.zeros(4), [force], params)
    # the rod's inertia 1/3 mp l^2 about its centre: v' = F / (mc + mp/4)
    np.testing.assert_allclose(rates[1], force / (mc + mp / 4), rtol=1e-14)
    np.testing.assert_allclose(rates[3], -3 * force / (lh * (4 * mc + mp)),
                               rtol=1e-14)


def test_horizontal_pole_falls_at_three_quarters_g_over_l():
    # cos(theta) = 0 decouples cart and pole: theta'' = mp g l / Jt = 3g/(4l)
    rates = cp.vector_field([0, 0, np.pi / 2, 0], [0.0])
    np.testing.assert_allclose(rates, [0, 0, 0, 3 * 9.81 / (4 * 0.5)],
                               atol=1e-14)


def test_friction_decelerates_cart_and_pole():
    p = dict(NOMINAL, bc=0.5, bp=0.01)
    rates = cp.vector_field([0, 1.0, 0, 0], [0.0], p)
    np.testing.assert_allclose(rates[1], -0.5 / (1.0 + 0.1 / 4), rtol=1e-14)
    rates = cp.vector_field([0, 0, 0, 1.0], [0.0], p)
    assert rates[3] < 0


@pytest.mark.parametrize('params', [NOMINAL, PLANT], ids=['nominal', 'plant'])
@pytest.mark.parametrize('x', STATES, ids=range(len(STATES)))
def test_equations_match_barto_florian(params, x):
    for force in (0.0, -3.0, 1.5):
        np.testing.assert_allclose(cp.vector_field(x, [force], params),
                                   barto(x, force, params), rtol=1e-12,
                                   atol=1e-12)


@pytest.mark.parametrize('x', STATES, ids=range(len(STATES)))
def test_control_map_is_the_derivative_in_the_force(x):
    h = 1e-6
    numeric = (cp.vector_field(x, [h]) - cp.vector_field(x, [-h])) / (2 * h)
    np.testing.assert_allclose(cp.control_map(0, x, {})[:, 0], numeric,
                               atol=1e-8)
    # affine: f(x, u) = f0 + g0 u exactly
    np.testing.assert_allclose(
        cp.vector_field(x, [2.0]),
        cp.vector_field(x, [0.0]) + 2.0 * cp.control_map(0, x, {})[:, 0],
        atol=1e-12)


def test_linearisation_is_the_textbook_linear_cart_pole():
    mc, mp, lh, g = 1.0, 0.1, 0.5, 9.81
    A, B = cp.linearization()
    den = 4 / 3 * mc + mp / 3
    textbook_A = np.array([[0, 1, 0, 0], [0, 0, -mp * g / den, 0],
                           [0, 0, 0, 1], [0, 0, g * (mc + mp) / (lh * den), 0]])
    textbook_B = np.array([[0], [4 / 3 / den], [0], [-1 / (lh * den)]])
    np.testing.assert_allclose(A, textbook_A, atol=1e-14)
    np.testing.assert_allclose(B, textbook_B, atol=1e-14)
    # the pole's open-loop eigenvalues +-sqrt(g (mc + mp) / (l den))
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(A).real),
                               [-3.97387812, 0, 0, 3.97387812], atol=1e-8)


@pytest.mark.parametrize('params', [NOMINAL, PLANT], ids=['nominal', 'plant'])
def test_linearisation_matches_python_control(params):
    model = cp.create_nominal_model(params)
    linear = ct.linearize(model, np.zeros(4), [0.0])
    A, B = cp.linearization(params)
    np.testing.assert_allclose(linear.A, A, atol=1e-7)
    np.testing.assert_allclose(linear.B, B, atol=1e-9)


def slack_poles(C, params=None):
    """eig(S A C), S the last three rows of [g0 C]^-1 at upright."""
    A, B = cp.linearization(params)
    S = np.linalg.inv(np.hstack([B, C]))[1:]
    return np.sort(np.linalg.eigvals(S @ A @ C).real)


def test_default_slack_is_design_slacks_at_upright():
    """Its slack poles outrun the pole's open-loop instability."""
    split = cp.create_split(cp.create_nominal_model())
    C = split.slack(0, np.zeros(4), {})
    A, B = cp.linearization()
    instability = np.max(np.linalg.eigvals(A).real)
    assert instability == pytest.approx(3.97, abs=0.01)
    np.testing.assert_allclose(
        slack_poles(C), -instability * np.array([1.5, 1.25, 1.0]), rtol=1e-6)
    report = nac.score_slack(split)
    assert report.ok, str(report)


def test_G_is_nonsingular_over_the_operating_region():
    # G = [g0(X) C] depends on theta only; the run stays within
    # |theta| < 0.06 rad, scored to 0.35 rad (20 degrees)
    split = cp.create_split(cp.create_nominal_model())
    report = nac.score_slack(split, region=([-1.0, -1.0, -0.35, -2.0],
                                            [1.0, 1.0, 0.35, 2.0]))
    assert report.ok, str(report)
    assert report.condition.max() < 1e6     # 1e12 counts as singular
    for theta in np.linspace(-0.35, 0.35, 15):
        split.check(0.0, np.array([0.0, 0.0, theta, 0.0]), {})


def test_constant_slack_matrix_turns_singular_away_from_upright():
    # C is designed at upright; as g0(theta) turns into range(C), det G
    # changes sign, near 0.59 rad: the limit of a constant C
    from scipy.optimize import brentq
    split = cp.create_split(cp.create_nominal_model())

    def det(theta):
        return np.linalg.det(split.G(0.0, np.array([0, 0, theta, 0.0]), {}))
    for sign in (-1, 1):
        root = brentq(lambda t: det(sign * t), 0.35, 1.2, xtol=1e-14)
        assert 0.5 < root < 0.7
        with pytest.raises(ct.ControlArgument, match='singular'):
            split.check(0.0, np.array([0.0, 0.0, sign * root, 0.0]), {})
    report = nac.score_slack(split, region=([0, 0, -0.8, 0], [0, 0, 0.8, 0]))
    assert not report.ok


def test_parameters_are_read_at_call_time():
    plant = cp.create_plant()
    x = [0.0, 1.0, 0.0, 0.0]
    moving = plant.dynamics(0, x, [0.0])[1]
    frictionless = plant.dynamics(0, x, [0.0], params={'bc': 0.0})[1]
    assert moving < 0 and frictionless == 0.0
    assert plant.params == PLANT


def test_plant_params_are_per_block_inside_the_loop():
    ex = cp.paper_example(tfinal=0.5, npoints=6)
    assert ex.adaptive.sys.params['plant.mc'] == PLANT['mc']
    assert ex.adaptive.sys.params['nominal_model.mc'] == NOMINAL['mc']


@pytest.mark.parametrize('call, match', [
    (lambda: cp.vector_field(np.zeros(3), [0.0]), 'x: expected shape'),
    (lambda: cp.vector_field(np.zeros(4), [0.0], {'M': 1.0}),
     "unknown parameter 'M'"),
    (lambda: cp.create_plant({'mc': -1.0}), 'mc: expected a positive'),
    (lambda: cp.create_nominal_model({'bc': np.nan}), 'bc: expected finite'),
    (lambda: cp.paper_example(X0=[0.0, 0.0]), 'X0: expected shape'),
    (lambda: cp.paper_example(plant_params={'friction': 1.0}),
     "unknown parameter 'friction'"),
    (lambda: cp.paper_example(slack=np.ones((4, 2))), 'slack: expected shape'),
    (lambda: cp.paper_example(networks=None), "unknown keyword argument"),
    (lambda: cp.scenario(theta0='0.1'), 'theta0: expected a numeric'),
    (lambda: cp.scenario(fused=1), 'fused: expected True or False'),
])
def test_bad_arguments_are_named(call, match):
    with pytest.raises((ct.ControlArgument, ct.ControlDimension), match=match):
        call()


def test_docstrings_have_the_numpydoc_sections():
    for name in cp.__all__:
        obj = getattr(cp, name)
        if not inspect.isfunction(obj):
            continue
        doc = FunctionDoc(obj)
        assert doc['Summary'] and doc['Examples'], name
        assert doc['Returns'], name
        if inspect.signature(obj).parameters:
            assert doc['Parameters'], name


def test_adaptive_case_pickles():
    case = cp.paper_example(tfinal=0.5, npoints=6).adaptive
    clone = pickle.loads(pickle.dumps(case))
    np.testing.assert_array_equal(clone.X0, case.X0)


@pytest.fixture(scope='module')
def short_run():
    """15 s (one and a half command periods) of the three cases."""
    ex = cp.paper_example(tfinal=15.0, npoints=1501)
    return ex, {name: getattr(ex, name).simulate(ex.timepts)
                for name in ('ideal', 'nominal', 'adaptive')}


def test_contract(short_run):
    ex, responses = short_run
    for name, resp in responses.items():
        assert getattr(ex, name).sys.ninputs == 0
        assert {'x[0]', 'x[3]', 'u[0]', 'r[0]'} <= set(resp.output_labels)
    assert ex.loop.networks.nweights == 272
    assert ex.loop.split.nslack == 3


def test_short_run_follows_the_nominal_model(short_run):
    _, responses = short_run
    adaptive = responses['adaptive']
    t = adaptive.time
    xn = nac.signals(adaptive, 'xn')
    span = xn.max(axis=1) - xn.min(axis=1)
    late = t >= 12.0
    error = np.abs(nac.signals(adaptive, 'x') - xn)[:, late].max(axis=1)
    # the last 3 s within 1 % of each state's range over the run (0.15 to
    # 0.55 % here; the 30 s run's last period 0.11 to 0.22 %)
    assert np.all(error < 0.01 * span), error / span
    # the LQR alone on the plant is worse, by a factor of 3 or more in p, v
    alone = np.abs(nac.signals(responses['nominal'], 'x')
                   - nac.signals(responses['ideal'], 'x'))[:, late].max(axis=1)
    assert np.all(alone[:2] > 3 * error[:2]), (alone, error)
    # the pole balances and the cart follows the command
    assert np.abs(nac.signal(adaptive, 'x[2]')).max() < 0.1


@pytest.mark.slow
def test_example_script_writes_figures_and_prints(tmp_path, capsys):
    module = runpy.run_path(str(EXAMPLES / 'cart_pole.py'), run_name='test')
    key = module['main'](tmp_path)
    out = capsys.readouterr().out
    assert 'adaptive |X - Xn|, last period' in out
    for name in ('states', 'following_error', 'controls', 'networks'):
        assert (tmp_path / f'cart_pole_{name}.png').stat().st_size > 10000
    # the target: within 1 % of each state's range over the last
    # period, where the LQR alone on the plant misses p, v and theta by more
    assert np.all(key['adaptive']['relative'] < 0.01)
    assert np.all(key['nominal']['relative'][:3] > 0.01)
