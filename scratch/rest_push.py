"""No motion at rest: each of the approach study's starts (seeds 0:200, legacy generator, 0.1-0.5 m/s),
its hold task with NO obstacle, 1 s of the safe law (mode I, the run the study makes, robot_model None), on
both backends; prints max |q-dot| [rad/s] per variant and the starts inside the capsule pair's hold.
usage: rest_push.py [SEEDS] [variant,...]   variants: main (no self capsules: the spec's record dropped),
       fix (this branch), recover (the prototype's rule: the pair pushes back out to its hold)."""
import sys
from dataclasses import replace
import numpy as np
from cobot_avoidance import environment
from cobot_avoidance.approach import LEGACY, approach_scenario, law_setup
from cobot_avoidance.robot import Robot
from cobot_avoidance.simulate import simulate

seeds = range(*map(int, (sys.argv[1] if len(sys.argv) > 1 else "0:200").split(":")))
variants = (sys.argv[2] if len(sys.argv) > 2 else "main,fix").split(",")
backend = sys.argv[3] if len(sys.argv) > 3 else "kernel"
robot = Robot.load("ur5")
bare = Robot.load("ur5"); bare.spec = replace(bare.spec, self_capsules=())
params, _ = law_setup("safe")
pair = environment.capsule_pairs(robot)[0]
seg_a, seg_b = robot.segment_endpoints
orig = environment.SelfPairs._capsule_candidates
if backend == "numpy":
    import cobot_avoidance.controller as C
    C._kernel_for = lambda robot, params: (None, "numpy")
worst = {v: 0.0 for v in variants}
moved = {v: 0 for v in variants}
inside = 0
still = {v: 0.0 for v in variants}  # max |qd| over the starts where every variant stays below 1e-6
for s in seeds:
    sc = replace(approach_scenario(s, (0.1, 0.5), robot, **LEGACY).scenario, obstacles=(), duration=1.0)
    d0 = pair.distance(robot.kinematics(sc.q0).points, seg_a, seg_b)
    inside += d0 < pair.hold
    row = [s, round(d0, 4)]
    for v in variants:
        if v == "recover":
            environment.SelfPairs._capsule_candidates = lambda self, *a: [replace(c, recover=True) for c in orig(self, *a)]
        else:
            environment.SelfPairs._capsule_candidates = orig
        tr = simulate(sc, "I", True, params=replace(params, dt=sc.dt), robot=bare if v == "main" else robot,
                      mesh_distance=False, robot_model=None)
        m = float(np.abs(tr.qd).max())
        worst[v] = max(worst[v], m); moved[v] += m > 1e-6
        row.append(f"{v}={m:.3g}")
    vals = [float(x.split("=")[1]) for x in row[2:]]
    if max(vals) <= 1e-6:
        for v, m in zip(variants, vals):
            still[v] = max(still[v], m)
    if d0 < pair.hold or max(vals) > 1e-6:
        print(*row, flush=True)
print(f"{len(seeds)} starts ({backend}), {inside} inside the pair's hold ({pair.hold} m):",
      ", ".join(f"{v}: max |qd| {worst[v]:.3g} rad/s, {moved[v]} starts above 1e-6" for v in variants))
print("at the starts that stay still in every variant: max |qd|", {v: f"{m:.3g}" for v, m in still.items()})
