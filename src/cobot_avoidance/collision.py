"""Distances between spherical obstacles and the robot's own collision meshes (Coal via Pinocchio).

Used to judge a run (did the obstacle touch the real UR5?), never inside the controller step.
"""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin

from .geometry import segment_sphere_distances
from .link_radii import link_radii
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
        self._capsule_radii = link_radii(robot)
        #: The largest fitted radius, in [m]: axis clearance minus this bounds the mesh distance.
        self.max_link_radius = float(self._capsule_radii.max())
        self._seg_a, self._seg_b = robot.segment_endpoints

    def capsule_bound(self, q: np.ndarray, positions: np.ndarray) -> float:
        """Lower bound of :meth:`distance`, in [m]: obstacle surfaces to the fitted link capsules.

        Every collision mesh lies inside its segments' capsules (:mod:`cobot_avoidance.link_radii`),
        so the sphere–capsule distance never exceeds the sphere–mesh distance.
        """
        if not self.obstacle_ids:
            return float("inf")
        model, data = self.robot.model, self._data
        pin.forwardKinematics(model, data, np.asarray(q, float))
        return self._bound_from_data(np.asarray(positions, float))

    def _bound_from_data(self, positions: np.ndarray) -> float:
        data, robot = self._data, self.robot
        pts = np.empty((len(robot.point_specs), 3))
        for k, (j, off) in enumerate(robot.point_specs):
            M = data.oMi[j]
            pts[k] = M.translation + M.rotation @ off
        d, _ = segment_sphere_distances(pts[self._seg_a], pts[self._seg_b], positions, self._radii)
        return float((d - self._capsule_radii[:, None]).min())

    def distance(self, q: np.ndarray, positions: np.ndarray, exact_below: float | None = None,
                 known_bound: float | None = None) -> float:
        """Minimum signed distance, in [m], between any obstacle and any robot collision geometry.

        Negative means penetration. ``inf`` without obstacles.

        Args:
            q: Joint configuration, in [rad].
            positions: (M, 3) obstacle centres, in [m].
            exact_below: If given, the mesh query runs only when the capsule bound
                (:meth:`capsule_bound`) is below this value, in [m]; otherwise the bound itself is
                returned. The result is then exact whenever it is below ``exact_below``, and never
                above the true distance, so a minimum over a run and its sign are exact as long as
                the minimum is below ``exact_below``.
            known_bound: A lower bound of the distance the caller already has, in [m] (e.g. the
                controller's clearance minus the largest link radius); returned as is when it is
                at or above ``exact_below``, which saves the capsule computation.
        """
        if not self.obstacle_ids:
            return float("inf")
        positions = np.asarray(positions, dtype=float)
        q = np.asarray(q, float)
        if exact_below is not None and known_bound is not None and known_bound >= exact_below:
            return float(known_bound)
        if exact_below is not None:
            pin.forwardKinematics(self.robot.model, self._data, q)
            bound = self._bound_from_data(positions)
            if bound >= exact_below:
                return bound
        for oid, p in zip(self.obstacle_ids, positions):
            self.model.geometryObjects[oid].placement = pin.SE3(np.eye(3), p)
        pin.updateGeometryPlacements(self.robot.model, self._data, self.model, self.data, q)
        pin.computeDistances(self.model, self.data)
        d = np.array([res.min_distance for res in self.data.distanceResults])
        if self._zero_radius.any():  # the stand-in sphere has 1e-9 m radius
            d = (d.reshape(len(self.obstacle_ids), -1) + np.where(self._zero_radius, 1e-9, 0.0)[:, None]).ravel()
        self._last_argmin = int(np.argmin(d))
        return float(d[self._last_argmin])

    def nearest_geometry(self) -> str:
        """Name of the robot collision geometry in the closest pair of the last exact query."""
        pair = self.model.collisionPairs[self._last_argmin]
        return self.model.geometryObjects[pair.first].name
