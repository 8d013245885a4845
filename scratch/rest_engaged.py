"""Which source engages the law at the first step of each moving start (rest_push.py's list), main's sources."""
import sys
from dataclasses import replace
import numpy as np
from cobot_avoidance.approach import LEGACY, approach_scenario, law_setup
from cobot_avoidance.controller import Controller, Target
from cobot_avoidance.obstacles import Obstacles
from cobot_avoidance.robot import Robot
robot = Robot.load("ur5"); robot.spec = replace(robot.spec, self_capsules=())
params, _ = law_setup("safe")
from collections import Counter
cnt = Counter()
for s in map(int, sys.argv[1].split(",")):
    sc = approach_scenario(s, (0.1, 0.5), robot, **LEGACY).scenario
    ctrl = Controller(robot, replace(params, dt=sc.dt), "I")
    kin = robot.kinematics(sc.q0)
    r = ctrl.step(sc.q0, Target.hold(kin.ee_position, kin.ee_rotation), Obstacles.empty())
    cnt[ctrl.last_engaged] += 1
    print(s, ctrl.last_engaged, "|qd| %.3g" % np.abs(r.qd).max(), "d %.4f" % r.distance if hasattr(r, "distance") else "")
print(cnt)
