"""Profile of the controller step on the benchmark scene (cProfile), to see what limits it.

    python benchmarks/profile_step.py --mode I --n 1 --steps 5000 [--top 25]

Same scene as ``test_step.py`` (``bench_scene.make_scene``: fixed seed, q₀, hold target). Prints the
functions sorted by their own time (tottime); cProfile's overhead inflates small calls, so use it
for the shape of the cost, and the benchmark figures for the numbers.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from cobot_avoidance import Controller, Robot, Target  # noqa: E402
from cobot_avoidance.scenarios import load_scenario  # noqa: E402
from bench_scene import make_scene  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mode", default="I", choices=("I", "II", "III"))
    ap.add_argument("--n", type=int, default=1, help="number of obstacle spheres")
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument("--sort", default="tottime", help="pstats sort key (tottime, cumulative, ...)")
    args = ap.parse_args(argv)
    scenario = load_scenario("fixed-pose")
    robot = Robot.load("ur5")
    q0 = scenario.q0
    pose = robot.ee_pose(q0)
    target = Target.hold(pose.translation.copy(), pose.rotation.copy())
    obstacles = make_scene(robot, q0, args.n, scenario.params)
    ctrl = Controller(robot, scenario.params, args.mode, True)
    for _ in range(200):
        ctrl.step(q0, target, obstacles)
    prof = cProfile.Profile()
    prof.enable()
    for _ in range(args.steps):
        ctrl.step(q0, target, obstacles)
    prof.disable()
    print(f"mode {args.mode}, N = {args.n}, {args.steps} steps")
    pstats.Stats(prof).sort_stats(args.sort).print_stats(args.top)
    return 0


if __name__ == "__main__":
    sys.exit(main())
