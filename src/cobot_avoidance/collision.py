"""Distances between spherical obstacles and the robot's own collision meshes (Coal via Pinocchio).

Used to judge a run (did the obstacle touch the real UR5?), never inside the controller step.
"""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin

from .robot import Robot


class MeshDistance:
    """Signed distance from each obstacle sphere to the closest of the robot's collision geometries.

    Args:
        robot: The arm; its URDF collision geometries are used.
        radii: (M,) obstacle radii, in [m].

    Builds one Pinocchio ``GeometryModel`` holding the robot geometries plus one sphere per
    obstacle (attached to the world) and the robot–obstacle collision pairs; each call updates the
    placements and runs ``pin.computeDistances`` (correct and fast, unlike coal 3.0.3's broadphase
    default callback from Python).
    """

    def __init__(self, robot: Robot, radii: np.ndarray):
        self.robot = robot
        self.model = robot.collision_model.copy()
        n_robot = self.model.ngeoms
        self.obstacle_ids = []
        for i, r in enumerate(np.asarray(radii, dtype=float)):
            geom = pin.GeometryObject(f"obstacle_{i}", 0, 0, pin.SE3.Identity(), coal.Sphere(max(float(r), 1e-9)))
            self.obstacle_ids.append(self.model.addGeometryObject(geom))
        for oid in self.obstacle_ids:
            for gid in range(n_robot):
                self.model.addCollisionPair(pin.CollisionPair(gid, oid))
        self.data = pin.GeometryData(self.model)
        self._radii = np.asarray(radii, dtype=float)
        self._zero_radius = self._radii <= 0.0
        self._data = robot.model.createData()

    def distance(self, q: np.ndarray, positions: np.ndarray) -> float:
        """Minimum signed distance, in [m], between any obstacle and any robot collision geometry.

        Negative means penetration. ``inf`` without obstacles.
        """
        if not self.obstacle_ids:
            return float("inf")
        for oid, p in zip(self.obstacle_ids, positions):
            self.model.geometryObjects[oid].placement = pin.SE3(np.eye(3), np.asarray(p, dtype=float))
        pin.updateGeometryPlacements(self.robot.model, self._data, self.model, self.data, np.asarray(q, float))
        pin.computeDistances(self.model, self.data)
        d = np.array([res.min_distance for res in self.data.distanceResults])
        if self._zero_radius.any():  # the stand-in sphere has 1e-9 m radius
            d = d.reshape(len(self.obstacle_ids), -1) + np.where(self._zero_radius, 1e-9, 0.0)[:, None]
        return float(d.min())
