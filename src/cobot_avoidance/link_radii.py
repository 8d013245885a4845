"""Physical link radii: for each segment, the smallest capsule about its axis that holds its meshes.

The paper measures d_o and the safety radii from each link's *axis* (eqs. 6–8). The real UR5's
links and joint housings reach 6–8 cm from those axes, so a radius of 9 cm from the axis leaves a
margin of 1–3 cm beyond the surface. This module fits, to the URDF's collision geometries, one
capsule per segment of :data:`cobot_avoidance.robot.SEGMENT_TABLE`:

* each collision geometry is rigidly attached to a joint (``parentJoint``); its triangles belong to
  the segments carried by that joint (for the UR5: one segment per joint, two for the upper arm,
  B–C and C–C1);
* each triangle goes to the carried segment whose capsule holds it with the smallest radius (the
  largest distance of its three vertices from the segment), so that every triangle, not only every
  vertex, lies inside one capsule; a capsule is convex, hence the whole mesh lies in the union of
  its segments' capsules;
* a segment's radius is the largest such distance among its triangles, in [m].

Because each mesh lies inside its capsules, the distance from an obstacle to the capsule surfaces
(axis distance − radius) is a lower bound of its distance to the meshes; :mod:`collision` uses it to
skip the exact mesh query when it is positive with margin.
"""

from __future__ import annotations

import weakref

import coal
import numpy as np
import pinocchio as pin

from .robot import Robot

_CACHE: "weakref.WeakKeyDictionary[Robot, np.ndarray]" = weakref.WeakKeyDictionary()


def geometry_triangles(geometry) -> np.ndarray:
    """(T, 3, 3) triangles of a Coal geometry in its own frame, in [m].

    Meshes (``BVHModel*``) give their triangles; a ``Box`` gives its 12 faces; any other shape its
    local axis-aligned bounding box's faces (a conservative stand-in).
    """
    if hasattr(geometry, "tri_indices") and hasattr(geometry, "vertices"):
        v = np.asarray(geometry.vertices(), dtype=float)
        tris = np.array([[t[0], t[1], t[2]] for t in (geometry.tri_indices(i) for i in range(geometry.num_tris))],
                        dtype=int)
        return v[tris]
    if isinstance(geometry, coal.Box):
        h = np.asarray(geometry.halfSide, dtype=float)
        lo, hi = -h, h
    else:
        geometry.computeLocalAABB()
        lo, hi = np.asarray(geometry.aabb_local.min_), np.asarray(geometry.aabb_local.max_)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    # 12 triangles over the 8 corners (index bits: x, y, z); only the vertices matter for the fit.
    faces = [(0, 1, 3), (0, 3, 2), (4, 5, 7), (4, 7, 6), (0, 1, 5), (0, 5, 4),
             (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 3, 7), (1, 7, 5)]
    return corners[np.array(faces)]


def point_segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of each of (..., 3) points from the segment [a, b], in [m]."""
    d = b - a
    L2 = float(d @ d)
    rel = points - a
    x = np.clip(rel @ d / L2, 0.0, 1.0) if L2 > 0.0 else np.zeros(points.shape[:-1])
    return np.linalg.norm(rel - x[..., None] * d, axis=-1)


def fit_link_radii(robot: Robot) -> np.ndarray:
    """Radius of the smallest capsule about each segment's axis holding its collision meshes.

    Returns:
        (8,) radii in [m], in the order of ``robot.segments``; 0 for a segment with no geometry.

    The segments and meshes are compared in the frame of the joint that carries them, where both
    are rigid, so the fit does not depend on the configuration.
    """
    model = robot.model
    data = model.createData()
    q = pin.neutral(model)
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    points = []
    for j, off in robot.point_specs[:-1]:
        M = data.oMi[j]
        points.append(M.translation + M.rotation @ off)
    points.append(data.oMf[robot.ee_frame_id].translation.copy())
    points = np.array(points)
    radii = np.zeros(len(robot.segments))
    for geom in robot.collision_model.geometryObjects:
        joint = geom.parentJoint
        carried = [k for k, s in enumerate(robot.segments) if s.joint == joint]
        if not carried:
            continue
        tris = geometry_triangles(geom.geometry)                       # (T, 3, 3), scale already applied
        P = geom.placement                                              # geometry frame -> joint frame
        tris = tris @ P.rotation.T + P.translation
        oMj = data.oMi[joint]
        # Each carried segment's extremities in the joint frame.
        seg_local = [(oMj.actInv(points[robot.segments[k].proximal]), oMj.actInv(points[robot.segments[k].distal]))
                     for k in carried]
        need = np.stack([point_segment_distance(tris, a, b).max(axis=1) for a, b in seg_local])  # (S_j, T)
        choice = np.argmin(need, axis=0)
        for i, k in enumerate(carried):
            mine = need[i, choice == i]
            if mine.size:
                radii[k] = max(radii[k], float(mine.max()))
    return radii


def link_radii(robot: Robot) -> np.ndarray:
    """:func:`fit_link_radii` of ``robot``, computed once per robot instance (read-only array)."""
    r = _CACHE.get(robot)
    if r is None:
        r = fit_link_radii(robot)
        r.setflags(write=False)
        _CACHE[robot] = r
    return r
