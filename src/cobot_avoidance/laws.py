"""How the end-effector task and the repulsion are combined: the paper's sum and a priority law.

Pure functions, arrays in and joint velocities out (all in [rad/s]); the controller calls them.

* ``"paper"`` (:func:`paper_combination`): q̇ = J*(ẋ_e + K e) + J_mode* [ẋ₀; 0], eqs. (11), (14),
  (16), for the single closest obstacle–link pair. The CLIK term keeps pulling the end-effector
  back with K e while the repulsion pushes P_r: a 6-DOF arm holding its end-effector cannot move
  its elbow without moving the end-effector, so the two terms fight, and an obstacle near two
  links (elbow, wrist) is pushed off one link into the other.
* ``"priority"`` (:func:`priority_combination`): every movable segment whose capsule has an
  obstacle within its region of influence contributes one repulsion row n_kᵀ J_0p,k q̇ = a_v,k v_rep
  (its normal direction d̂_o only, the tangential motion is left free); the rows are solved as a
  strict hierarchy, closest pair first (with the mode's orientation rows beside it, as in eqs. 15
  and 17), each next one in the null space of those before (Siciliano & Slotine 1991); the
  end-effector task comes last, in the null space of all of them (Maciejewski & Klein 1985;
  Flacco et al. 2012 for the repulsion as the higher-priority task):

      q̇ = q̇_rep + (1 − h) J*(ẋ_e + K e) + h N (J N)*(ẋ_e + K e − J q̇_rep),

  with h ∈ [0, 1] rising continuously from 0 at the border of the region of influence to 1 at
  r_min (:func:`priority_blend`): far from obstacles the law is the paper's CLIK, and the command
  is continuous when an obstacle enters. The null-space projectors are exact (undamped), so a
  lower level never changes the normal velocity of a higher one; the velocities use the damped
  inverse of eq. (4). Consequently the closest pair's normal velocity from q̇_rep is
  ‖r₁‖²/(‖r₁‖² + λ²)·a_v v_rep ≥ 0 whatever the other rows ask.
"""

from __future__ import annotations

import numpy as np

from .inverse import damped_pinv, damping_factor

#: Singular values below this are treated as zero in the exact null-space projectors.
PROJECTOR_TOL = 1e-9


def mode_orientation_rows(mode: str, J: np.ndarray) -> np.ndarray:
    """The end-effector angular rows a mode keeps at zero during the perturbation: none (I),
    j_o4, j_o5 (II, eq. 15), J_o (III, eq. 17)."""
    if mode == "I":
        return J[:0]
    if mode == "II":
        return J[3:5]
    return J[3:6]


def mode_rows(mode: str, J: np.ndarray, J0p: np.ndarray) -> np.ndarray:
    """The Jacobian of the paper's perturbation task: J_0p (I, eq. 10), [J_0p; j_o4; j_o5] (II,
    eq. 15) or [J_0p; J_o] (III, eq. 17)."""
    return np.vstack([J0p, mode_orientation_rows(mode, J)])


def padded(xdot0: np.ndarray, rows: int) -> np.ndarray:
    """[ẋ₀; 0] with as many entries as the task rows."""
    out = np.zeros(rows)
    out[: len(xdot0)] = xdot0
    return out


def paper_combination(qd_task: np.ndarray, A: np.ndarray, xdot0: np.ndarray, eps: float,
                      lambda_max: float) -> np.ndarray:
    """q̇ = q̇_task + A*[ẋ₀; 0], eqs. (11), (14), (16)."""
    return qd_task + damped_pinv(A, eps, lambda_max).matrix @ padded(xdot0, A.shape[0])


def priority_blend(d_o: float, r: float, r_min: float) -> float:
    """h = (r − d_o)/(r − r_min) clipped to [0, 1]: 0 at the border of the region of influence,
    1 at and below r_min (the square root of a_v of eq. 13)."""
    if d_o >= r:
        return 0.0
    if d_o <= r_min:
        return 1.0
    return (r - d_o) / (r - r_min)


def null_projector(A: np.ndarray, n: int) -> np.ndarray:
    """Exact projector I − A⁺A onto the null space of A (n columns), from its SVD."""
    if A.shape[0] == 0:
        return np.eye(n)
    _, s, Vt = np.linalg.svd(A, full_matrices=False)
    V = Vt[s > PROJECTOR_TOL * max(1.0, float(s[0]) if s.size else 1.0)]
    return np.eye(n) - V.T @ V


def repulsion_hierarchy(rows: np.ndarray, speeds: np.ndarray, orientation_rows: np.ndarray, eps: float,
                        lambda_max: float) -> tuple[np.ndarray, np.ndarray]:
    """The repulsive term of the priority law and the projector onto what it leaves free.

    Args:
        rows: (K, n) repulsion rows n_kᵀ J_0p,k, closest pair first.
        speeds: (K,) desired normal speeds a_v,k v_rep, in [m/s] (≥ 0).
        orientation_rows: (0, 2 or 3, n) angular rows held at zero beside the first row (mode).
        eps, lambda_max: Damping of eq. (4).

    Returns:
        (q̇_rep, N): q̇_rep in [rad/s] and the exact projector onto the null space of all rows.
    """
    n = rows.shape[1]
    qd = np.zeros(n)
    N = np.eye(n)
    for k in range(rows.shape[0]):
        if k == 0:
            A = np.vstack([rows[:1], orientation_rows])
            rhs = padded(speeds[:1], A.shape[0])
        else:
            A = rows[k:k + 1]
            rhs = speeds[k:k + 1]
        AN = A @ N
        if AN.shape[0] == 1:  # one row: closed forms of eq. (4) and of the projector
            row = AN[0]
            nn = float(row @ row)
            lam2 = damping_factor(np.sqrt(nn), eps, lambda_max)
            if nn + lam2 > 1e-24:
                qd = qd + N @ (row * (float(rhs[0] - A[0] @ qd) / (nn + lam2)))
            if nn > PROJECTOR_TOL**2:
                N = N - np.outer(N @ row, row @ N) / nn  # row = row·N: N(I − rrᵀ/‖r‖²)N = N − (Nr)(Nr)ᵀ/‖r‖²
        else:
            qd = qd + N @ (damped_pinv(AN, eps, lambda_max).matrix @ (rhs - A @ qd))
            N = N @ null_projector(AN, n)
        N = 0.5 * (N + N.T)  # symmetric in exact arithmetic; keep it so
    return qd, N


def priority_combination(qd_task: np.ndarray, task_rhs: np.ndarray, J: np.ndarray, qd_rep: np.ndarray,
                         N: np.ndarray, h: float, eps: float, lambda_max: float) -> np.ndarray:
    """q̇ = q̇_rep + (1 − h) q̇_task + h N (J N)*(ẋ_e + K e − J q̇_rep) (module docstring).

    Args:
        qd_task: J*(ẋ_e + K e), the paper's CLIK command, in [rad/s].
        task_rhs: ẋ_e + K e, in [m/s] and [rad/s].
        J: End-effector Jacobian (6×n).
        qd_rep, N: From :func:`repulsion_hierarchy`.
        h: Blend in [0, 1] (:func:`priority_blend`).
    """
    if h <= 0.0:
        return qd_rep + qd_task
    qd_null = N @ (damped_pinv(J @ N, eps, lambda_max).matrix @ (task_rhs - J @ qd_rep))
    return qd_rep + (1.0 - h) * qd_task + h * qd_null
