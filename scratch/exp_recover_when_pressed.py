"""EXPERIMENT (numpy only, not the branch's rule): the capsule pair recovers its hold while an obstacle's
pair is engaged with a_v > A (laws.yielded patched), else only stops the closing. Seeds' self contact and
at-rest motion.  usage: exp_recover_when_pressed.py SEEDS A"""
import sys
from dataclasses import replace
import numpy as np
import cobot_avoidance.controller as C
C._kernel_for = lambda robot, params: (None, "numpy")
from cobot_avoidance import laws
from cobot_avoidance.approach import approach_scenario, LEGACY, law_setup
from cobot_avoidance.simulate import simulate
from cobot_avoidance.robot import Robot
from cobot_avoidance.collision import BodyJudge
A = float(sys.argv[2])
orig = laws.yielded
def patched(engaged):
    a = max((c.activation for c in engaged if c.obstacle >= 0), default=0.0)
    return [replace(c, recover=True) if (not c.recover and a > A) else c for c in orig(engaged)]
laws.yielded = patched
robot = Robot.load("ur5"); params, avoid = law_setup("safe")
for s in map(int, sys.argv[1].split(",")):
    sc = approach_scenario(s, (0.1, 0.5), robot, **LEGACY).scenario
    for mode in ("I",):
        tr = simulate(sc, mode, avoid, params=replace(params, dt=sc.dt), robot=robot, mesh_distance=True, robot_model=None)
        j = BodyJudge(robot, 0.0)
        ds = min(j.self_distance(q) for q in tr.q[::5])
        print(s, mode, "self min %.4f" % ds, "sphere mesh min %.4f" % np.nanmin(tr.mesh_distance), flush=True)
