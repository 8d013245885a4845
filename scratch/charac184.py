"""Characterise a self contact of the study: usage charac184.py SEED MODE [main]"""
import sys
from dataclasses import replace
import numpy as np
from cobot_avoidance.approach import approach_scenario, LEGACY, MESH_EXACT_BELOW, law_setup
from cobot_avoidance.simulate import simulate
from cobot_avoidance.robot import Robot
from cobot_avoidance.collision import BodyJudge
from cobot_avoidance import environment
robot = Robot.load("ur5")
if len(sys.argv) > 3: robot.spec = replace(robot.spec, self_capsules=())
seed, mode = int(sys.argv[1]), sys.argv[2]
params, avoid = law_setup("safe")
sc = approach_scenario(seed, (0.1, 0.5), robot, **LEGACY).scenario
tr = simulate(sc, mode, avoid, params=replace(params, dt=sc.dt), robot=robot, mesh_exact_below=MESH_EXACT_BELOW, robot_model=None)
judge = BodyJudge(robot, 0.0)
ds = np.array([judge.self_distance(q) for q in tr.q])
cap = environment.capsule_pairs(Robot.load("ur5"))[0]
cd = np.array([cap.distance(robot.kinematics(q).points, *robot.segment_endpoints) for q in tr.q[::10]])
print("start self-mesh %.4f, capsule %.4f; min capsule %.4f" % (ds[0], cd[0], cd.min()))
hit = np.flatnonzero(ds <= 0)
if len(hit):
    k0 = int(hit[0]); j = BodyJudge(robot, 0.0); j.self_distance(tr.q[k0])
    print("first contact t %.3f pair %s, steps in contact %d, deepest %.4f" % (tr.t[k0], j.last_pair, len(hit), ds.min()))
    print("q start deg", np.round(np.rad2deg(tr.q[0]), 1).tolist()); print("q at contact", np.round(np.rad2deg(tr.q[k0]), 1).tolist())
    print("qd max before contact", np.abs(tr.qd[:k0]).max(), "first motion step", int(np.argmax(np.abs(tr.qd).max(axis=1) > 1e-6)), "sphere act at contact", tr.activation[k0], "min sphere mesh before", tr.mesh_distance[:k0].min())
else:
    print("no self contact; min", ds.min())
