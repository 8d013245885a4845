"""The compiled step equals the plain numpy/Pinocchio step on random states (issue 4)."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cobot_avoidance import Controller, Obstacles, Params, Target
from cobot_avoidance.controller import OUT_CYCLE_TIME, OUT_OVERRUN, OUT_QD, OUT_SEGMENT, OUT_SIGMA_MIN, OUT_SIZE, OUT_X


pytestmark = pytest.mark.usefixtures("kernel_built")


# Fields compared to 1e-9; two are special:
# * the segment index may legitimately differ at a shared control point (x = 1 on one segment,
#   x = 0 on the next: same P_r, same J_0p, same command);
# * σ_min: the kernel takes it from the eigenvalues of J Jᵀ, whose absolute accuracy is
#   √(machine ε)·σ_max ≈ 1e-8, against the SVD's 1e-16. Below ε = 0.05 it enters λ² only as
#   (σ_min/ε)², so the command is unaffected (it is compared to 1e-9 like the rest).
# The step's wall time and its overrun flag are measurements, not results of the law.
FIELDS = [i for i in range(OUT_SIZE) if i not in (OUT_SEGMENT, OUT_SIGMA_MIN, OUT_CYCLE_TIME, OUT_OVERRUN)]


@st.composite
def states(draw):
    q = np.array(draw(st.lists(st.floats(-2 * np.pi, 2 * np.pi), min_size=6, max_size=6)))
    n = draw(st.integers(0, 40))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    centre = np.array([0.3, 0.0, 0.4])
    pos = centre + rng.uniform(-0.7, 0.7, (n, 3))
    vel = rng.normal(0.0, 0.3, (n, 3)) * (rng.random((n, 1)) < 0.5)
    rad = rng.uniform(0.0, 0.1, n)
    dp = rng.normal(0.0, 0.05, 3)
    dv = rng.normal(0.0, 0.2, 3) * draw(st.booleans())
    w = rng.normal(0.0, 0.3, 3) * draw(st.booleans())
    last = rng.uniform(-3, 3, 6)
    return q, Obstacles(pos, vel, rad), dp, dv, w, last


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(states(), st.sampled_from(["I", "II", "III"]), st.sampled_from(["clip", "scale"]),
       st.sampled_from(["obstacle", "relative"]), st.booleans(), st.sampled_from(["axis", "capsule"]))
def test_kernel_matches_numpy_step(ur5, state, mode, saturation, radius_speed, avoidance, link_radius):
    q, obstacles, dp, dv, w, last = state
    params = Params(saturation=saturation, radius_speed=radius_speed, link_radius=link_radius)
    fast = Controller(ur5, params, mode, avoidance, backend="kernel")
    plain = Controller(ur5, params, mode, avoidance, backend="numpy")
    pose = ur5.ee_pose(q)
    target = Target(pose.translation + dp, pose.rotation, dv, w)
    fast.last_qd = last.copy()
    plain.last_qd = last.copy()
    a = fast.step(q, target, obstacles).out
    b = plain.step(q, target, obstacles).out
    finite = np.isfinite(b)
    assert np.array_equal(finite, np.isfinite(a))  # inf where there is no obstacle, in both
    scale = np.where(finite, np.maximum(1.0, np.abs(np.where(finite, b, 0.0))), 1.0)
    tie = a[OUT_SEGMENT] != b[OUT_SEGMENT]
    f = [i for i in FIELDS if finite[i] and not (tie and i == OUT_X)]
    np.testing.assert_allclose(a[f] / scale[f], b[f] / scale[f], rtol=0, atol=1e-9)
    assert abs(a[OUT_SIGMA_MIN] - b[OUT_SIGMA_MIN]) < 1e-7
    assert np.all(np.abs(a[OUT_QD:OUT_QD + 6]) <= np.pi)
    if tie:  # only at a shared extremity: the distal end of one segment, the proximal of the next
        lo, hi = (a, b) if a[OUT_SEGMENT] < b[OUT_SEGMENT] else (b, a)
        assert hi[OUT_SEGMENT] - lo[OUT_SEGMENT] == 1
        assert lo[OUT_X] == 1.0 and hi[OUT_X] == 0.0


def test_kernel_is_the_default_backend(ur5):
    assert Controller(ur5).backend == "kernel"
    assert Controller(ur5, backend="numpy").backend == "numpy"


def test_kernel_converts_lists_and_float32_inputs(ur5, q0):
    ctrl = Controller(ur5)
    pose = ur5.ee_pose(q0)
    target = Target.hold(pose.translation, pose.rotation)
    obstacles = Obstacles(np.array([[0.49, -0.1, 0.43]], dtype=np.float32), np.zeros((1, 3), np.float32),
                          np.array([0.05], np.float32))
    res = ctrl.step(list(q0), target, obstacles)
    ref = Controller(ur5, backend="numpy").step(q0, target, Obstacles.from_arrays([[0.49, -0.1, 0.43]], radii=0.05))
    np.testing.assert_allclose(res.qd, ref.qd, atol=1e-6)


def test_kernel_rejects_wrong_shapes_with_a_named_field(ur5, q0):
    ctrl = Controller(ur5)
    pose = ur5.ee_pose(q0)
    with pytest.raises(ValueError, match="^q: "):
        ctrl.step(q0[:5], Target.hold(pose.translation, pose.rotation), Obstacles.empty())


@pytest.mark.parametrize("mode", ["I", "II", "III"])
def test_kernel_matches_numpy_without_damping_at_singularities(ur5, mode):
    """lambda_max = 0 at the wrist, elbow and shoulder singularities: both drop the same directions."""
    pose_q = np.array([0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])
    target = Target.hold(ur5.ee_pose(pose_q).translation + 0.02, ur5.ee_pose(pose_q).rotation)
    obstacles = Obstacles.from_arrays([[0.3, 0.1, 0.5], [0.1, 0.0, 0.3]], radii=0.05)
    for q in ([0.3, -1.0, 1.2, 0.4, 0.0, 0.2],            # wrist: theta_5 = 0
              [0.3, -1.0, 0.0, 0.4, 1.0, 0.2],            # elbow: theta_3 = 0
              [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]):             # stretched, wrist and elbow at once
        q = np.array(q)
        params = Params(lambda_max=0.0)
        a = Controller(ur5, params, mode, backend="kernel").step(q, target, obstacles)
        b = Controller(ur5, params, mode, backend="numpy").step(q, target, obstacles)
        assert np.all(np.isfinite(a.qd)) and np.all(np.abs(a.qd) <= np.pi)
        np.testing.assert_allclose(a.qd, b.qd, atol=1e-7)


# -- an exact tie between two segments in one box (issue 13 review) ---------------------------------

UR10_TIE = dict(
    q=[-3.4240729824672838, -6.264275330680807, -1.1966446783530706, 6.266968377769555, -1.2890210767036596,
       -6.241467460051133],
    centre=[-0.797731711723779, 0.014456321464775178, 0.5137300849764656],
    rotation=[[-0.4833224202976143, -0.10211222563582441, -0.8694668086898745],
              [-0.037255695097256826, -0.9898753043235333, 0.13696311574001324],
              [-0.8746493304293308, 0.09858993491270042, 0.47462466593449737]],
    half=[0.07844489373029911, 0.25882053804860483, 0.25828263532300866],
)


def test_a_box_crossed_by_two_segments_is_a_tie_either_backend_may_break():
    """Segments 4 and 7 of the UR10 both cross the mid-plane x = 0 of a box's thin axis inside the box,
    so both are at its deepest penetration, d_o = −h_x: a tie of the argmin that eqs. (6)–(8) leave
    open. The backends' distances differ by an ulp (−h_x + |x| rounding), so each may take the other
    segment, and the paper law, which acts on its one pair, then commands differently (1.4 rad/s
    here). Either is the law; what must hold is checked: the hand-computed tie, and both backends at
    −h_x with one of the two segments and every field that does not follow the pair equal."""
    from cobot_avoidance import Robot
    from cobot_avoidance.controller import OUT_CLEARANCE, OUT_DISTANCE, OUT_EE_POS, OUT_ERROR
    from cobot_avoidance.obstacles import BoxSet

    robot = Robot.load("ur10")
    s = UR10_TIE
    q, c, R, h = (np.array(s[k]) for k in ("q", "centre", "rotation", "half"))
    pts = robot.kinematics(q).points
    sa, sb = robot.segment_endpoints
    for k in (4, 7):  # the oracle: each crosses x = 0 (box frame) within the box's y-z extent
        a, b = R.T @ (pts[sa[k]] - c), R.T @ (pts[sb[k]] - c)
        t = a[0] / (a[0] - b[0])
        assert 0.0 <= t <= 1.0 and np.all(np.abs((a + t * (b - a))[1:]) < h[1:] - h[0])
    none, still = np.zeros((0, 3)), np.zeros((1, 3))
    box = Obstacles(none, none, np.zeros(0), boxes=BoxSet(c[None], R[None], h[None], still, still))
    pose = robot.ee_pose(q)
    target = Target.hold(pose.translation.copy(), pose.rotation.copy())
    res = {b: Controller(robot, Params(), "II", backend=b).step(q, target, box) for b in ("kernel", "numpy")}
    for r in res.values():
        assert r.pair.segment in (4, 7) and r.pair.distance == pytest.approx(-h[0], abs=1e-12)
    same = [OUT_DISTANCE, OUT_CLEARANCE, *range(OUT_EE_POS, OUT_EE_POS + 3), *range(OUT_ERROR, OUT_ERROR + 6)]
    np.testing.assert_allclose(res["kernel"].out[same], res["numpy"].out[same], atol=1e-12, rtol=0)
