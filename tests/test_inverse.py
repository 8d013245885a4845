"""Damped least squares, eq. (4), with σ_min-modulated damping."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from cobot_avoidance.inverse import damped_pinv, damping_factor


def test_damping_factor_hand_values():
    assert damping_factor(0.06, 0.05, 0.05) == 0.0
    assert damping_factor(0.05, 0.05, 0.05) == 0.0
    # σ = ε/2: (1 − 1/4)·0.05² = 0.001875
    assert damping_factor(0.025, 0.05, 0.05) == pytest.approx(0.001875, rel=1e-12)
    assert damping_factor(0.0, 0.05, 0.05) == pytest.approx(0.0025, rel=1e-12)


def test_undamped_equals_pseudo_inverse_when_well_conditioned():
    J = np.array([[1.0, 0.0, 0.0, 0.2, 0.0, 0.0], [0.0, 2.0, 0.0, 0.0, 0.1, 0.0], [0.0, 0.0, 0.5, 0.0, 0.0, 0.3]])
    res = damped_pinv(J, 0.05, 0.05)
    assert res.damping == 0.0
    np.testing.assert_allclose(res.matrix, J.T @ np.linalg.inv(J @ J.T), atol=1e-12)
    np.testing.assert_allclose(J @ res.matrix, np.eye(3), atol=1e-12)


def test_damped_matches_eq_4_formula_near_singularity():
    # diag(1, 0.02): σ_min = 0.02 < ε = 0.05 → λ² = (1 − 0.16)·0.0025 = 0.0021
    J = np.array([[1.0, 0.0], [0.0, 0.02]])
    res = damped_pinv(J, 0.05, 0.05)
    assert res.sigma_min == pytest.approx(0.02)
    assert res.damping == pytest.approx(0.0021, rel=1e-12)
    expected = J.T @ np.linalg.inv(J @ J.T + 0.0021 * np.eye(2))
    np.testing.assert_allclose(res.matrix, expected, atol=1e-12)
    # hand value of the damped entry: σ / (σ² + λ²) = 0.02 / (0.0004 + 0.0021) = 8
    assert res.matrix[1, 1] == pytest.approx(8.0, rel=1e-12)


def test_exactly_singular_matrix_stays_finite():
    J = np.zeros((3, 6))
    J[0, 0] = 1.0
    res = damped_pinv(J, 0.05, 0.05)
    assert np.all(np.isfinite(res.matrix))
    assert res.damping == pytest.approx(0.0025)


@settings(max_examples=200, deadline=None)
@given(st.sampled_from([3, 5, 6]), st.data())
def test_matches_explicit_eq_4_for_any_m_by_6(m, data):
    J = data.draw(arrays(np.float64, (m, 6), elements=st.floats(-2, 2)))
    res = damped_pinv(J, 0.05, 0.05)
    lam2 = res.damping
    if lam2 > 0:
        expected = J.T @ np.linalg.inv(J @ J.T + lam2 * np.eye(m))
    else:
        expected = np.linalg.pinv(J)
    np.testing.assert_allclose(res.matrix, expected, atol=1e-7 * max(1.0, np.abs(expected).max()))


def test_without_damping_a_rank_deficient_matrix_is_inverted_like_pinv():
    # lambda_max = 0 turns damping off; the zero direction is left out (rcond 1e-7), not blown up
    J = np.zeros((3, 6))
    J[0, 0] = 1.0
    J[1, 1] = 1e-12
    res = damped_pinv(J, 0.05, 0.0)
    assert res.damping == 0.0
    np.testing.assert_allclose(res.matrix, np.linalg.pinv(J, rcond=1e-7), atol=1e-12)
