"""Radius ramp (Fig. 4a) and activation factor (eq. 13) against hand-computed values."""

import pytest
from hypothesis import given
from hypothesis import strategies as st

from cobot_avoidance import Params, activation, safety_radius

P = Params()


@pytest.mark.parametrize(
    ("speed", "expected"),
    [
        (0.0, 0.09),  # fixed obstacle: r_inf
        (0.1, 0.09),  # at v_inf
        (0.25, 0.09 + (0.25 - 0.1) / 0.4 * 0.06),  # 0.1125 m, the fixed-pose obstacle
        (0.3, 0.12),  # midway
        (0.5, 0.15),  # at v_sup
        (2.0, 0.15),  # saturates at r_sup
    ],
)
def test_radius_ramp_matches_fig_4a(speed, expected):
    assert safety_radius(speed, P) == pytest.approx(expected, abs=1e-12)


def test_fixed_pose_obstacle_radius_is_0_1125():
    assert safety_radius(0.25, P) == pytest.approx(0.1125, abs=1e-12)


@pytest.mark.parametrize(
    ("d_o", "expected"),
    [
        (-0.02, 1.0),  # inside the link axis region
        (0.05, 1.0),  # d_o = r_min
        (0.07, ((0.07 - 0.09) / (0.05 - 0.09)) ** 2),  # 0.25, midway
        (0.08, 0.0625),
        (0.09, 0.0),  # d_o = r
        (0.2, 0.0),
    ],
)
def test_activation_eq_13(d_o, expected):
    assert activation(d_o, 0.09, 0.05) == pytest.approx(expected, abs=1e-12)


@given(st.floats(0.0, 0.5), st.floats(0.06, 0.3))
def test_activation_is_continuous_monotone_and_bounded(d, r):
    a = activation(d, r, 0.05)
    assert 0.0 <= a <= 1.0
    assert activation(d + 1e-3, r, 0.05) <= a + 1e-12
    # continuity at both ends of the quadratic branch
    assert activation(0.05 + 1e-9, r, 0.05) == pytest.approx(1.0, abs=1e-6)
    assert activation(r - 1e-9, r, 0.05) == pytest.approx(0.0, abs=1e-6)
