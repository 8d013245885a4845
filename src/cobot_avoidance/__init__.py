"""cobot_avoidance: adaptive obstacle avoidance for UR-class collaborative robots.

Implements Scalera, Giusti, Vidoni, Gasparetto, "Adaptive Obstacle Avoidance for a Class of
Collaborative Robots", Machines 2021, 9(6), 113: CLIK with a repulsive velocity at the link point
closest to the nearest obstacle, capsule radii that grow with the obstacle's speed, and three
perturbation modes.

    >>> from cobot_avoidance import Robot, Controller, Params, Obstacles, Target
    >>> ctrl = Controller(Robot.load("ur5"), Params(), mode="II")
    >>> # each tick: res = ctrl.step(q, target, obstacles); q = q + res.qd * ctrl.params.dt
"""

from .controller import Controller, Mode, StepResult, Target, orientation_error, saturate
from .errors import InputError
from .geometry import ClosestPair, Obstacles, closest_pair, segment_sphere_distances
from .inverse import damped_pinv
from .params import Params
from .robot import CONTROL_POINTS, Robot, point_jacobian
from .shaping import activation, safety_radius

__all__ = [
    "CONTROL_POINTS", "ClosestPair", "Controller", "InputError", "Mode", "Obstacles", "Params", "Robot",
    "StepResult", "Target", "activation", "closest_pair", "damped_pinv", "orientation_error", "point_jacobian",
    "safety_radius", "saturate", "segment_sphere_distances",
]
__version__ = "0.1.0"
