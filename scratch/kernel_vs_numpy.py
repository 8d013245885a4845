"""The kernel's environment candidates against environment.SelfPairs/Floor at random UR5 configurations."""
import numpy as np
from cobot_avoidance.controller import Controller, _KERNEL
from cobot_avoidance.params import Params
from cobot_avoidance.robot import Robot
robot = Robot.load("ur5")
ctrl = Controller(robot, Params.preset("safe"), "I", backend="kernel")
rng = np.random.default_rng(3)
listed = 0
for k in range(2000):
    q = rng.uniform(-np.pi, np.pi, 6)
    pts = robot.kinematics(q).points
    ref = [c for src in ctrl._sources for c in src.candidates(pts, ctrl._seg_a, ctrl._seg_b, ctrl._link_r, ctrl._region)]
    got = _KERNEL.environment_candidates(ctrl._plan, ctrl._prm, q)
    assert [(c.segment, c.code) for c in ref] == [(s, code) for s, code, _, _ in got]
    np.testing.assert_allclose([d for _, _, d, _ in got], [c.distance for c in ref], rtol=0, atol=1e-12)
    np.testing.assert_allclose([x for _, _, _, x in got], [c.x for c in ref], rtol=0, atol=1e-9)
    listed += any(not c.recover for c in ref)
print("2000 configurations agree; capsule pair listed in", listed)
