"""Basis functions against hand-computed values and np.kron."""

import numpy as np
import pytest
import control as ct
import scipy.optimize

import neuroadapt_ctrl as nac


@pytest.mark.parametrize("factor, z, expected", [
    (nac.TrigFactor(), 0.0, [1.0, 0.0, 1.0]),
    (nac.TrigFactor(), np.pi / 6, [1.0, 0.5, np.sqrt(3) / 2]),
    (nac.SineFactor(), -np.pi / 2, [1.0, -1.0]),
    (nac.PolynomialFactor(3), 2.0, [1.0, 2.0, 4.0, 8.0]),
])
def test_factor_values(factor, z, expected):
    np.testing.assert_allclose(factor(z), expected, atol=1e-15)
    # vectorised: a batch gives one row per point
    batch = factor(np.array([z, z]))
    np.testing.assert_allclose(batch, [expected, expected], atol=1e-15)
    assert factor.size == len(expected)


@pytest.mark.parametrize("factor", [nac.TrigFactor(), nac.SineFactor(),
                                    nac.PolynomialFactor(3)])
def test_factor_derivative_matches_central_difference(factor):
    z, h = 0.7, 1e-6
    numeric = (factor(z + h) - factor(z - h)) / (2 * h)
    np.testing.assert_allclose(factor.derivative(z), numeric, atol=1e-8)


def test_van_der_pol_basis_is_the_papers_kron_product():
    # eq. (71): kron(c(x1), kron(c(x2), c(us)))
    basis = nac.KroneckerBasis(x={0: 'trig', 1: 'trig'}, us={0: 'trig'})
    x, us = np.array([0.3, -1.2]), np.array([0.8])
    c = nac.TrigFactor()
    expected = np.kron(c(x[0]), np.kron(c(x[1]), c(us[0])))
    # products of sines and cosines (|.| <= 1) by two routes: equal to
    # rounding, whatever the machine's sin/cos (a wrong order is off by O(1))
    np.testing.assert_allclose(basis(x, u=[5.0], us=us), expected, rtol=1e-15,
                               atol=1e-12)
    assert basis.size == 27 and expected.size == 27


def test_pendulum_basis_order_and_size():
    # eq. (79): kron(c(x1), c(x2), s(u1), s(u2), s(us1), s(us2)), 144 terms
    basis = nac.KroneckerBasis(x={0: 'trig', 1: 'trig'}, u={0: 'sin', 1: 'sin'},
                               us={0: 'sin', 1: 'sin'})
    x, u, us = np.array([0.1, 0.2, 9, 9]), np.array([0.3, 0.4]), np.array([0.5, 0.6])
    c, s = nac.TrigFactor(), nac.SineFactor()
    expected = c(0.1)
    for vec in (c(0.2), s(0.3), s(0.4), s(0.5), s(0.6)):
        expected = np.kron(expected, vec)
    # products of sines and cosines, |.| <= 1 (see above)
    np.testing.assert_allclose(basis(x, u, us), expected, rtol=1e-15,
                               atol=1e-12)
    assert (basis.size, basis.state_size, basis.control_size) == (144, 9, 16)


def test_basis_factorises_into_state_and_control_parts():
    basis = nac.KroneckerBasis(x={1: 'trig'}, u={0: 'sin'}, us={0: 'trig'})
    x, u, us = [0.4, -0.9], [1.1], [0.2]
    np.testing.assert_allclose(
        basis(x, u, us),
        np.kron(basis.state_features(x), basis.control_features(u, us)))


def test_basis_is_vectorised_over_leading_axes():
    basis = nac.KroneckerBasis(x={0: 'trig', 1: 'sin'}, us={0: 'trig'})
    rng = np.random.default_rng(0)
    x, us = rng.normal(size=(5, 2)), rng.normal(size=(5, 1))
    batch = basis(x, None, us)
    assert batch.shape == (5, basis.size)
    for k in range(5):
        np.testing.assert_allclose(batch[k], basis(x[k], None, us[k]))


def test_state_only_basis_has_unit_control_part():
    basis = nac.KroneckerBasis(x={0: 'trig'})
    assert not basis.depends_on_control and basis.control_size == 1
    np.testing.assert_allclose(basis([0.0]), [1.0, 0.0, 1.0], atol=1e-15)


def test_control_jacobian_matches_central_difference():
    basis = nac.KroneckerBasis(x={0: 'trig'}, u={0: 'sin', 1: 'sin'},
                               us={0: 'trig'})
    u, us, h = np.array([0.3, -0.5]), np.array([0.9]), 1e-6
    jac = basis.control_jacobian(u, us)
    assert jac.shape == (basis.control_size, 3)
    for k in range(3):
        step = np.zeros(3)
        step[k] = h
        plus = basis.control_features(u + step[:2], us + step[2:])
        minus = basis.control_features(u - step[:2], us - step[2:])
        np.testing.assert_allclose(jac[:, k], (plus - minus) / (2 * h),
                                   atol=1e-8)


@pytest.mark.parametrize("kwargs, match", [
    ({}, "at least one factor"),
    ({'x': {0: 'cosine'}}, r"x\[0\]: expected a Factor or one of"),
    ({'x': {-1: 'trig'}}, "x: expected non-negative integer indices"),
    ({'x': [(0, 'trig'), (0, 'sin')]}, "x: each index may appear once"),
    ({'u': 'trig'}, "u: expected a dict"),
])
def test_basis_bad_arguments(kwargs, match):
    with pytest.raises(ct.ControlArgument, match=match):
        nac.KroneckerBasis(**kwargs)


class _Ramp(nac.Factor):
    """[1, z] of a vectorised input, declaring `declared` entries."""

    def __init__(self, declared=2, slope_entries=2):
        self.size, self.slope_entries = declared, slope_entries

    def __call__(self, z):
        z = np.asarray(z, dtype=float)
        return np.stack([np.ones_like(z), z], axis=-1)

    def derivative(self, z):
        z = np.asarray(z, dtype=float)
        return np.stack([np.zeros_like(z)] * self.slope_entries, axis=-1)


@pytest.mark.parametrize("factor, error, match", [
    (_Ramp(3), ct.ControlDimension, r"x\[0\]: _Ramp\(z\) of an input z of "
     r"shape \(\) returned shape \(2,\); expected \(3,\)"),
    (_Ramp(0), ct.ControlArgument, r"_Ramp.size: expected a positive integer"),
    (_Ramp(2.5), ct.ControlArgument, r"_Ramp.size: expected a positive "
     r"integer .* got 2.5"),
    (_Ramp(2, slope_entries=1), ct.ControlDimension,
     r"_Ramp.derivative\(z\) .* returned shape \(1,\); expected \(2,\)"),
])
def test_a_factor_of_your_own_is_checked_against_its_size(factor, error,
                                                          match):
    # the kernels index `size` entries: fewer would read memory not written
    with pytest.raises(error, match=match):
        nac.KroneckerBasis(x={0: factor})
    assert nac.KroneckerBasis(x={0: _Ramp()}).size == 2


def test_an_index_too_large_for_the_kernels_is_refused():
    with pytest.raises(ct.ControlArgument, match=r"below 2\*\*31"):
        nac.KroneckerBasis(x={10 ** 20: 'trig'})


def test_basis_index_out_of_range():
    basis = nac.KroneckerBasis(x={0: 'trig'}, us={1: 'trig'})
    with pytest.raises(ct.ControlDimension,
                       match="us index 1 out of range for a signal of size 1"):
        basis.check_sizes(2, 1, 1)


def test_polynomial_factor_bad_degree():
    with pytest.raises(ct.ControlArgument, match="degree: expected a positive"):
        nac.PolynomialFactor(0)


def test_control_jacobian_of_state_only_basis():
    with pytest.raises(ct.ControlArgument, match="no control factors"):
        nac.KroneckerBasis(x={0: 'trig'}).control_jacobian([0.0])


def test_solver_hot_path_matches_generic_evaluation():
    # control_features_at gathers from V = [U; Us] directly
    basis = nac.KroneckerBasis(x={0: 'trig'}, u={1: 'sin', 0: 'trig'},
                               us={0: 'sin'})
    u, us = np.array([0.3, -0.5]), np.array([0.9])
    V = np.concatenate([u, us])
    # values and derivatives of products of sines and cosines, |.| <= 1, by
    # two routes; the Jacobian has exact zeros (derivatives of the constant
    # 1), so an absolute tolerance at that scale
    np.testing.assert_allclose(basis.control_features_at(V, 2),
                               basis.control_features(u, us), rtol=1e-15,
                               atol=1e-12)
    c, s = nac.TrigFactor(), nac.SineFactor()
    np.testing.assert_allclose(basis.control_features_at(V, 2),
                               np.kron(s(-0.5), np.kron(c(0.3), s(0.9))),
                               rtol=1e-15, atol=1e-12)
    jac = basis.control_jacobian_at(V, 2)
    generic = basis.control_jacobian(u, us)    # columns: u[1], u[0], us[0]
    np.testing.assert_allclose(jac[:, [1, 0, 2]], generic, rtol=1e-14,
                               atol=1e-12)


def test_gaussian_factor_by_hand_and_its_slope():
    rbf = nac.GaussianFactor([-1.0, 0.5], width=0.5)
    z = 0.2
    bumps = np.exp(-0.5 * ((z - np.array([-1.0, 0.5])) / 0.5) ** 2)
    np.testing.assert_allclose(rbf(z), np.concatenate([[1.0], bumps]),
                               rtol=1e-14, atol=1e-15)
    h = 1e-6
    np.testing.assert_allclose(rbf.derivative(z),
                               (rbf(z + h) - rbf(z - h)) / (2 * h),
                               atol=1e-8)
    # vectorised: a (2, 3) grid gives (2, 3, size)
    zz = np.linspace(-2, 2, 6).reshape(2, 3)
    assert rbf(zz).shape == (2, 3, 3)
    np.testing.assert_allclose(rbf(zz)[1, 2], rbf(zz[1, 2]), atol=1e-15)
    # the declared Lipschitz constant bounds the slope's 2-norm
    grid = np.linspace(-4, 4, 2001)
    slopes = np.linalg.norm(rbf.derivative(grid), axis=-1)
    assert slopes.max() <= rbf.lipschitz


def test_gaussian_factor_equality_hash_and_grid():
    a = nac.GaussianFactor.grid(-1.0, 1.0, 5)
    b = nac.GaussianFactor(np.linspace(-1, 1, 5), width=0.5)
    assert a == b and hash(a) == hash(b) and len({a, b}) == 1
    assert a != nac.GaussianFactor(np.linspace(-1, 1, 5), width=0.4)
    # a basis of array-holding factors builds (it hashes its factors)
    basis = nac.KroneckerBasis(x={0: a}, u={0: a})
    assert basis.size == 36
    with pytest.raises(ct.ControlArgument, match="width: expected a positive"):
        nac.GaussianFactor([0.0], width=0.0)
    with pytest.raises(ct.ControlArgument, match="centres: expected at least"):
        nac.GaussianFactor([], width=1.0)
    for low, high in (('0', 1.0), ([0.0, 1.0], [1.0, 2.0]), (True, 2.0)):
        with pytest.raises(ct.ControlArgument,
                           match="low, high: expected finite numbers"):
            nac.GaussianFactor.grid(low, high, 3)
    with pytest.raises(ct.ControlArgument, match="low, high: expected finite"):
        nac.GaussianFactor.grid(1.0, -1.0, 3)


@pytest.mark.parametrize("compiled", [None, False])
def test_gaussian_factors_in_a_controller(compiled):
    # x' = u, dhat = W . kron([1, bumps(x)], [1, bumps(u)]): scalar root
    rbf = nac.GaussianFactor.grid(-1.0, 1.0, 3)
    nets = nac.ChannelNetworks([nac.KroneckerBasis(x={0: rbf}, u={0: rbf})])
    split = nac.ModelSplit(lambda t, x, p: np.zeros(1), [[2.0]], 1, 1)
    nominal = ct.nlsys(lambda t, x, u, p: u, None, states=1, inputs=1)
    ctrl = nac.create_model_following_controller(nominal, split, nets,
                                                 compiled=compiled)
    W = np.linspace(-0.1, 0.1, 16)
    y = ctrl.output(0, [], np.concatenate([[0.3, 0.2, 0.0, 0.4], W]))
    H = 0.4 - (0.2 - 0.0) - (0.3 - 0.2)
    u = scipy.optimize.brentq(
        lambda v: 2 * v + W @ np.kron(rbf(0.3), rbf(v)) - H, -5, 5,
        xtol=1e-15)
    assert y[-2] == 0
    np.testing.assert_allclose(y[0], u, atol=1e-9)


class _Bumps(nac.Factor):
    """A factor of one's own: [1, exp(-z^2)]."""
    size, lipschitz, bound = 2, 1.0, np.sqrt(2)

    def __call__(self, z):
        z = np.asarray(z, dtype=float)
        return np.stack([np.ones_like(z), np.exp(-z ** 2)], axis=-1)

    def derivative(self, z):
        z = np.asarray(z, dtype=float)
        return np.stack([np.zeros_like(z), -2 * z * np.exp(-z ** 2)], axis=-1)


@pytest.mark.parametrize("factor", [
    nac.TrigFactor(), nac.SineFactor(), nac.PolynomialFactor(2),
    nac.GaussianFactor([-1.0, 0.5], 0.7), _Bumps()])
def test_a_scaled_factor_sees_the_normalised_input(factor):
    # 350 K about 340 K with a half-range of 20 K is 0.5 to the factor
    scaled = factor.scaled(340.0, 20.0)
    z = np.array([350.0, 330.0])
    basis = nac.KroneckerBasis(x={0: scaled, 1: factor})
    x = np.array([[350.0, 0.5], [330.0, -0.5]])
    expected = [np.kron(factor((z[k] - 340) / 20), factor(x[k, 1]))
                for k in range(2)]
    np.testing.assert_allclose(basis(x), expected, atol=1e-14)
    # the control part of a basis: its jacobian is by the chain rule
    control = nac.KroneckerBasis(u={0: scaled})
    h = 1e-4
    numeric = (control.control_features(u=[350.0 + h])
               - control.control_features(u=[350.0 - h])) / (2 * h)
    np.testing.assert_allclose(control.control_jacobian(u=[350.0])[:, 0],
                               numeric, atol=1e-9)
    if factor.code != nac.Factor.code:      # the coded families: also direct
        np.testing.assert_allclose(scaled(350.0), factor(0.5), atol=1e-15)
        np.testing.assert_allclose(scaled.derivative(350.0),
                                   factor.derivative(0.5) / 20, atol=1e-15)
    assert scaled.lipschitz == factor.lipschitz / 20
    assert (factor.offset, factor.scale) == (0.0, 1.0)      # a copy


def test_a_scale_must_be_positive():
    with pytest.raises(ct.ControlArgument, match="scale"):
        nac.TrigFactor().scaled(0.0, 0.0)
    with pytest.raises(ct.ControlArgument, match="offset"):
        nac.TrigFactor().scaled(np.nan, 1.0)
