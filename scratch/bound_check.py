"""Capsule pair W (F-G line) | T (C1-D tube) vs Coal mesh distance forearm-{wrist_2, wrist_3, ee}, random q."""
import sys
import numpy as np, pinocchio as pin, coal
from cobot_avoidance.robot import Robot
from cobot_avoidance.geometry import segment_segment_distances
r = Robot.load("ur5"); m, cm = r.model, r.collision_model
d, gd = m.createData(), pin.GeometryData(cm)
names = [g.name for g in cm.geometryObjects]
fa = names.index("forearm_link_0"); others = [names.index(n) for n in ("wrist_2_link_0", "wrist_3_link_0", "ee_link_0")]
A, B = r.segment_endpoints; segn = [s.name for s in r.segments]
fg, cd = segn.index("F-G"), segn.index("C1-D")
p0 = r.kinematics(r.q0).points
Lfg = np.linalg.norm(p0[B[fg]] - p0[A[fg]]); Lcd = np.linalg.norm(p0[B[cd]] - p0[A[cd]])
W = (fg, float(sys.argv[1]) / Lfg, float(sys.argv[2]) / Lfg, float(sys.argv[3]))
T = (cd, float(sys.argv[4]) / Lcd, float(sys.argv[5]) / Lcd, float(sys.argv[6]))
print("L", Lfg, Lcd)
rng = np.random.default_rng(int(sys.argv[7]) if len(sys.argv) > 7 else 0)
n = 3000
rows = []
def cap(p, c):
    s, t0, t1, rr = c
    a, b = p[A[s]], p[B[s]]
    return a + t0 * (b - a), a + t1 * (b - a), rr
for k in range(n):
    q = rng.uniform(-np.pi, np.pi, 6)
    if k % 2: q[3] = rng.uniform(np.deg2rad(20), np.deg2rad(160))
    pin.updateGeometryPlacements(m, d, cm, gd, q)
    dm = min(coal.distance(cm.geometryObjects[fa].geometry, gd.oMg[fa], cm.geometryObjects[j].geometry, gd.oMg[j],
                           coal.DistanceRequest(), coal.DistanceResult()) for j in others)
    p = r.kinematics(q).points
    a1, b1, r1 = cap(p, W); a2, b2, r2 = cap(p, T)
    g, x, y = segment_segment_distances(a1[None], b1[None], a2[None], b2[None])
    rows.append((dm, float(g[0, 0]) - r1 - r2, float(y[0, 0])))
R = np.array(rows); dm, dc = R[:, 0], R[:, 1]
ex = dc - dm
print("mesh contacts", int((dm <= 0).sum()), "cap at contacts max", dc[dm <= 0].max() if (dm <= 0).any() else None)
print("excess cap - mesh: max %.4f; count > 1e-3: %d; where mesh<0.05: max %.4f" % (ex.max(), (ex > 1e-3).sum(), ex[dm < 0.05].max()))
bad = np.argsort(-ex)[:8]
for b in bad: print("  mesh %.4f cap %.4f y %.3f" % tuple(R[b]))
