"""How the end-effector task and the repulsion are combined: one small class per law.

A law receives a :class:`LawInput` (the CLIK term, the closest contact, and on request every
segment's closest contact, as :class:`Contact` records like mink's) and returns a
:class:`LawOutput`. :class:`~cobot_avoidance.controller.Controller` does the kinematics, the
distances and the shaping, then calls the law chosen by ``Params.law`` from :data:`REGISTRY`; a new
law is a new class registered here, and the controller does not change. All velocities in [rad/s]
and [m/s].

* ``"paper"`` (:class:`PaperLaw`): q̇ = J*(ẋ_e + K e) + J_mode* [ẋ₀; 0], eqs. (11), (14), (16), for
  the single closest obstacle–link pair. The CLIK term keeps pulling the end-effector back with K e
  while the repulsion pushes P_r: a 6-DOF arm holding its end-effector cannot move its elbow
  without moving the end-effector, so the two terms fight, and an obstacle near two links (elbow,
  wrist) is pushed off one link into the other.
* ``"smooth"`` (:class:`SmoothLaw`, the ``safe`` preset's): one weighted least-squares problem whose
  weights are continuous in the state, within the joints' speed limit, so that the command is
  continuous too (no pair switch, no ordering, no projector that appears at once):

      min  Σ_k W a_v,k max(0, b_k − n_kᵀ J_0p,k q̇)²             every engaged (segment, obstacle) pair
         + W_o W max_k(a_v,k) ‖J_o,mode q̇ − ω_mode‖²              the mode's rotations held, eqs. 15, 17
         + ‖J q̇ − (ẋ_e + K e)‖² + λ² ‖q̇‖²                        the CLIK task, eq. (11), damped, eq. (4)
      s.t. |q̇_j| <= θ̇max,  and with pairs engaged  |q̇_j − q̇_prev,j| <= q̈max,j τ

  with W = :data:`PRIORITY_WEIGHT` and W_o = :data:`ORIENTATION_WEIGHT` (0.01): in modes II and III
  the held rotations rank between the repulsion and the position task (a row they cannot both meet
  bends the rotation: the paper's modes hold the orientation at the repulsion's level, and with equal
  weights a sphere that could be outpaced only by turning the tool got half the normal speed it asked;
  in issue 10's approach study mode III then met 4 spheres in 200 throws, with W_o = 0.01 one, the
  one all modes meet, docs/parameters.md). Each pair's row is one-sided, a velocity damper: P_r's normal speed
  must be at least b_k = (the obstacle's approach speed) − k_e (d_k − d_hold) (:func:`row_target`), so
  the link keeps its distance (d_hold grows with the obstacle's speed, like r in Fig. 4a; a person's limb,
  kind ``human:*``, is held at r_min at any speed, :func:`hold_distance`) without being
  pushed away when it need not be: a pose near a still obstacle can be held or reached, and an
  obstacle that stops leaves the arm at rest. A pair enters with a_v = 0 at the border of its region,
  so its row fades in; near r_min (a_v → 1) it outweighs the task W : 1. Far from every obstacle the
  solution is the paper's CLIK exactly (on a redundant arm whose λ² is below the solve's least damping,
  :func:`solve_damping`, the CLIK of that damping, the same on both sides of a region's border, so that
  the command stays continuous where a pair engages). Every pair within its region counts, not only the closest, up
  to :data:`SMOOTH_MAX_PAIRS` (64) pairs: with more engaged (a point cloud), the 64 of largest a_v,
  ties broken by the order (segment, obstacle index) (:func:`strongest`); the compiled step has the
  same static capacity. Where that choice changes (the 64th and 65th pair swap) the command jumps.
  With acceleration limits, every feedback term (K e, the damper) is shaped to what the joints can
  brake, and the jerk-limited tracking of :mod:`cobot_avoidance.limits` follows. While pairs are
  engaged the solve chooses among the velocities the joints can reach from the previous command
  within the reaction time τ (``LawInput.reach``), so the acceleration goes to the rows first and to
  the task with what is left; the last stage alone, tracking a far target joint by joint, spent it on
  whatever each joint lacked most (on the Panda in linear-path the law's rows held while the command
  sent broke them by up to 1 m/s, 6 cm into a still sphere). The arm's own margins (d_hold = r_min)
  on a link shrink by the activation of the obstacles pressing that link (:func:`yielded`), so that
  they do not hold it against a limb that comes on; the floor's does not (a link that gives way
  towards the table is pinned there). With
  ``Params.task_yield`` (on in the safe presets) the task's feedback yields the same way
  (:func:`yielding_task`): ẋ_e + (1 − y) K e, y = min(1, 3 a), a the largest activation of an obstacle
  that is not a fixture (a box, a kind ``"fixture"``), so that an arm a limb pushed off its task does
  not press back towards the limb: inside the region a hold task comes to rest when the limb stops,
  and recovers as the limb leaves (the reference's own motion ẋ_e goes on; without it, in issue 10's
  stop test the arm can swing about a still sphere at up to 5 rad/s for a second, pulled back towards
  its pose); beside a fixture the task recovers at once.
* ``"priority"`` (:class:`PriorityLaw`): every movable segment whose capsule has an obstacle within
  its region of influence contributes one repulsion row n_kᵀ J_0p,k q̇ = a_v,k v_rep (its normal
  direction d̂_o only, the tangential motion is left free); the rows are solved as a strict
  hierarchy, closest pair first (with the mode's orientation rows beside it, as in eqs. 15 and
  17), each next one in the null space of those before (Siciliano & Slotine 1991); the end-effector
  task comes last, in the null space of all of them (Maciejewski & Klein 1985; Flacco et al. 2012
  for the repulsion as the higher-priority task):

      q̇ = q̇_rep + (1 − h) J*(ẋ_e + K e) + h N (J N)*(ẋ_e + K e − J q̇_rep),

  with h ∈ [0, 1] rising continuously from 0 at the border of the region of influence to 1 at
  r_min (:func:`priority_blend`): far from obstacles the law is the paper's CLIK, and the command
  is continuous when an obstacle enters. The null-space projectors are exact (undamped), so a
  lower level never changes the normal velocity of a higher one; the velocities use the damped
  inverse of eq. (4). Consequently the closest pair's normal velocity from q̇_rep is
  ‖r₁‖²/(‖r₁‖² + λ²)·a_v v_rep ≥ 0 whatever the other rows ask.

Both laws add the escape term of a blocked direction (:func:`geometry.repulsion_direction`) below
the repulsion rows, where it cannot change their normal velocities.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np

from . import limits
from .geometry import escape_velocity
from .inverse import damped_pinv, damping_factor
# The smooth law's constants are declared in layout.py, once for both backends (the compiled step
# reads them from the generated _layout.h): PRIORITY_WEIGHT, the weight of a fully active repulsion
# row against the task, whose pull can bend a fully active row's normal speed by about 1/W of what it
# asks (1 %); ORIENTATION_WEIGHT, the mode's held rotations' share of it; SMOOTH_MAX_PAIRS, the most
# engaged pairs taken as rows; NEWTON_ITERATIONS, NEWTON_TOL, ARMIJO and MIN_STEP of the solve;
# LSTSQ_RCOND of its least-squares systems.
from .layout import (ARMIJO, LSTSQ_RCOND, MARGIN_RECOVER_SPEED, MIN_STEP, NEWTON_ITERATIONS, NEWTON_TOL, NJ_MAX,
                     PRIORITY_WEIGHT, ORIENTATION_WEIGHT, REDUNDANT_DAMPING, SELF_CODE, SMOOTH_MAX_PAIRS,
                     TASK_YIELD_GAIN)

#: Singular values below this are treated as zero in the exact null-space projectors.
PROJECTOR_TOL = 1e-9


@dataclass(frozen=True)
class Contact:
    """One obstacle–segment pair as a law sees it (world frame, SI units).

    Attributes:
        segment: Index of the segment (into ``Robot.segments``).
        obstacle: Index of the obstacle.
        distance: d_o, in [m] (from the axis, or from the fitted capsule's surface).
        point: P_r on the segment's axis, in [m].
        witness: P_o, the obstacle's point closest to P_r, in [m].
        J0p: (3, n) translational Jacobian of P_r, eq. (10); for the floor and the robot's own links
            the relative one of P_r and P_o, J_r − J_o (:mod:`cobot_avoidance.environment`), so that
            n̂ᵀ J0p q̇ is ḋ_o with both points moving.
        direction: Unit repulsion direction d̂_o (:func:`geometry.repulsion_direction`).
        escape: Unit escape direction (⊥ d̂_o) when d̂_o is blocked, else zero.
        escape_weight: Its weight in [0, 1].
        radius: r of the pair, in [m] (Fig. 4a).
        activation: a_v of the pair (eq. 13; 0 with avoidance off).
        witness_velocity: Velocity of P_o, in [m/s] (relative to P_r's previous velocity with
            ``radius_speed = "relative"``).
        hold: The distance the smooth law's damper keeps from it, in [m]; ``None``: from P_o's speed
            (:func:`hold_distance`). The floor and the robot's own links are held at r_min
            (:mod:`cobot_avoidance.environment`; a self-only capsule pair at its own hold).
        recover: The share, in [0, 1], of the gap below the hold distance that the damper pushes P_r back
            out of (1, the default: all of it). 0: inside the hold the row only keeps d_o from closing
            (:func:`row_target` asks ḋ_o ≥ 0), so the pair never moves an arm at rest; the floor's and
            the self pairs' (:mod:`~cobot_avoidance.environment`) come with 0 and recover only while a
            moving obstacle engages the arm (:func:`yielded`, :func:`margin_recovery`).
    """

    segment: int
    obstacle: int
    distance: float
    point: np.ndarray
    witness: np.ndarray
    J0p: np.ndarray
    direction: np.ndarray
    escape: np.ndarray
    escape_weight: float
    radius: float
    activation: float
    witness_velocity: np.ndarray | None = None
    hold: float | None = None
    recover: float = 1.0


@dataclass(frozen=True)
class LawInput:
    """Everything a law may use at one step.

    Attributes:
        mode: ``"I"``, ``"II"`` or ``"III"``.
        J: (6, n) end-effector Jacobian, world-aligned, eq. (2).
        task_rhs: ẋ_e + K e, in [m/s] and [rad/s] (eq. 11).
        qd_task: J*(ẋ_e + K e), the paper's CLIK command, in [rad/s].
        closest: The closest movable contact (``None`` without obstacles).
        contacts: Called with a distance, in [m], it returns the closest contact of every movable
            segment nearer than that, closest first (computed only for laws that ask).
        pairs: Called with a distance, in [m], it returns every (movable segment, obstacle) contact
            nearer than that (computed only for laws that ask).
        damping: λ² of the end-effector Jacobian's inversion (eq. 4).
        v_rep, r_min, eps, lambda_max: The parameters of eqs. (4), (11), (13).
        bounds: (lo, hi) the joint speed limits ±q̇_max, in [rad/s], for a law that honours them
            (``bounded = True``); ``None``: none.
        reach: (lo, hi) the joint velocities reachable from the previous command within the reaction
            time under the acceleration limits, q̇_prev ± q̈_max·delay, within ``bounds``, in [rad/s]
            (``None``: no acceleration limits). A law that chooses within it decides where the
            acceleration goes, rather than leaving it to the last stage's per-joint tracking.
        warm: (q̇_prev, side) the previous step's solve, to start this one's from (:func:`warm_start`):
            its command q̇_prev in [rad/s] (the previous ``qd_raw``) and the bound each joint ended at
            (``LawOutput.held``); ``None``: start cold. Only the path to the minimiser depends on it.
        task_feedforward: ẋ_e, the reference's own twist within ``task_rhs`` (its feedback K e is the
            rest), in [m/s] and [rad/s]; ``None``: taken as zero.
        task_yield: ``Params.task_yield``: the smooth law's task feedback yields to the obstacles
            (:func:`yielding_task`).
        fixtures: Which obstacles are fixtures of the cell (:func:`obstacles.is_fixture`), one flag per
            obstacle index; the task does not yield to them. ``None``: none is.
        qdd_max: The joints' acceleration limits, in [rad/s²] (``inf``: none), for feedback terms
            shaped to what the joints can brake (:func:`limits.shaped_gain`).
        delay: How long those terms plan to coast before their braking acts, in [s]
            (:func:`limits.reaction_time`: a period plus the jerk-limited reversal of the acceleration).
        k_e, v_inf, v_sup: CLIK gain, in [1/s], and the speeds of the radius ramp, in [m/s].
    """

    mode: str
    J: np.ndarray
    task_rhs: np.ndarray
    qd_task: np.ndarray
    closest: Contact | None
    contacts: Callable[[float], Sequence[Contact]]
    pairs: Callable[[float], Sequence[Contact]]
    damping: float
    v_rep: float
    r_min: float
    r_sup: float
    eps: float
    lambda_max: float
    bounds: tuple[np.ndarray, np.ndarray] | None = None
    qdd_max: np.ndarray | None = None
    k_e: float = 20.0
    v_inf: float = 0.1
    v_sup: float = 0.5
    delay: float = 0.0
    reach: tuple[np.ndarray, np.ndarray] | None = None
    warm: tuple[np.ndarray, np.ndarray] | None = None
    task_feedforward: np.ndarray | None = None
    task_yield: bool = False
    fixtures: np.ndarray | None = None


@dataclass(frozen=True)
class LawOutput:
    """A law's command before saturation, q̇ in [rad/s]; the activation it reports (the largest
    a_v it acted on); and its repulsive term q̇_rep, in [rad/s]."""

    qd: np.ndarray
    activation: float
    repulsion: np.ndarray
    bounded: bool = False  # a bound of LawInput.bounds is active (the law's saturation)
    held: np.ndarray | None = None  # the smooth law's solve: the bound each joint ended at (held_sides)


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


def perturbation(A: np.ndarray, xdot0: np.ndarray, eps: float, lambda_max: float) -> np.ndarray:
    """The paper's perturbation term A*[ẋ₀; 0] of eqs. (11), (14), (16), in [rad/s]."""
    return damped_pinv(A, eps, lambda_max).matrix @ padded(xdot0, A.shape[0])


def null_space_first(A: np.ndarray, xdot0: np.ndarray, J: np.ndarray, eps: float,
                     lambda_max: float) -> np.ndarray:
    """The perturbation of a redundant arm (nv > 6 task rows), the end-effector task's null space
    first: q̇_n = N (A N)*[ẋ₀; 0] with N = I − J⁺J the exact projector onto the null space of J, then
    the paper's A* (eqs. 11, 14, 16) on what the null space could not give:

        q̇_rep = q̇_n + A*([ẋ₀; 0] − A q̇_n),

    so the end-effector moves only for the part of ẋ₀ that the self-motion cannot produce (for the
    Panda, a push of its elbow across the arm's plane is all self-motion; a push of its wrist is not).
    ``A`` is the mode's perturbation Jacobian (:func:`mode_rows`); N holds the end-effector still, so
    the mode's rows keep their meaning. In [rad/s]. The compiled step mirrors it (``null_space_first``
    in _kernel.c, its SVDs by one-sided Jacobi rotations)."""
    target = padded(xdot0, A.shape[0])
    N = null_projector(J, J.shape[1])
    q_null = N @ (_range_pinv(A @ N, eps, lambda_max) @ target)
    return q_null + damped_pinv(A, eps, lambda_max).matrix @ (target - A @ q_null)


def _range_pinv(M: np.ndarray, eps: float, lambda_max: float) -> np.ndarray:
    """Damped inverse of M on its range only: A N has rank nv − 6 at most (1 for the Panda), so eq. (4)'s
    damping is set by its smallest *non-zero* singular value, not by the zero ones."""
    U, s, Vt = np.linalg.svd(M, full_matrices=False)
    keep = s > PROJECTOR_TOL * max(1.0, float(s[0]) if s.size else 1.0)
    if not keep.any():
        return np.zeros((M.shape[1], M.shape[0]))
    s, U, Vt = s[keep], U[:, keep], Vt[keep]
    lam2 = damping_factor(float(s[-1]), eps, lambda_max)
    return (Vt.T * (s / (s * s + lam2))) @ U.T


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


class Law:
    """Base of the laws: ``command`` maps a :class:`LawInput` to a :class:`LawOutput`."""

    #: The value of ``Params.law`` that selects this law.
    name: ClassVar[str]
    #: Whether the law keeps its command within ``LawInput.bounds`` (then no saturation follows it).
    bounded: ClassVar[bool] = False

    def command(self, inp: LawInput) -> LawOutput:  # pragma: no cover - interface
        raise NotImplementedError


class PaperLaw(Law):
    """The paper's sum of CLIK and the closest pair's perturbation, eqs. (11), (14), (16).

    On a redundant arm (more joints than the 6 task rows) the perturbation uses the task's null space
    first (:func:`null_space_first`); with 6 joints it is the paper's A*[ẋ₀; 0] unchanged."""

    name = "paper"

    def command(self, inp: LawInput) -> LawOutput:
        c = inp.closest
        if c is None or c.activation <= 0.0:
            return LawOutput(inp.qd_task, 0.0, np.zeros_like(inp.qd_task))
        speed = c.activation * inp.v_rep
        A = mode_rows(inp.mode, inp.J, c.J0p)
        if inp.J.shape[1] > inp.J.shape[0]:
            qd_rep = null_space_first(A, speed * c.direction, inp.J, inp.eps, inp.lambda_max)
        else:
            qd_rep = perturbation(A, speed * c.direction, inp.eps, inp.lambda_max)
        if c.escape_weight > 0.0:
            qd_rep = qd_rep + escape_velocity(c.J0p, mode_orientation_rows(inp.mode, inp.J), c.direction, c.escape,
                                              c.escape_weight * speed, inp.eps, inp.lambda_max)
        return LawOutput(inp.qd_task + qd_rep, c.activation, qd_rep)


class PriorityLaw(Law):
    """Repulsion rows of every engaged segment in a strict hierarchy, the task in their null space."""

    name = "priority"

    def command(self, inp: LawInput) -> LawOutput:
        c = inp.closest
        zero = LawOutput(inp.qd_task, 0.0, np.zeros_like(inp.qd_task))
        if c is None or c.distance >= inp.r_sup:  # the closest movable pair is outside every region
            return zero
        engaged = [k for k in inp.contacts(inp.r_sup) if k.activation > 0.0]
        if not engaged:
            return zero
        # the closest pair first (even if its a_v is 0: it carries the mode's orientation rows)
        ordered = [c] + [k for k in engaged if k.segment != c.segment]
        rows = [k.direction @ k.J0p for k in ordered]
        speeds = [k.activation * inp.v_rep for k in ordered]
        if c.escape_weight > 0.0 and c.activation > 0.0:  # lowest repulsion level: cannot change the rows above
            rows.append(c.escape @ c.J0p)
            speeds.append(c.escape_weight * c.activation * inp.v_rep)
        h = max(priority_blend(k.distance, k.radius, inp.r_min) for k in ordered)
        a_v = max(k.activation for k in ordered)
        qd_rep, N = repulsion_hierarchy(np.array(rows), np.array(speeds), mode_orientation_rows(inp.mode, inp.J),
                                        inp.eps, inp.lambda_max)
        qd = priority_combination(inp.qd_task, inp.task_rhs, inp.J, qd_rep, N, h, inp.eps, inp.lambda_max)
        return LawOutput(qd, a_v, qd_rep)


def hold_distance(speed: float, r_min: float, v_inf: float, v_sup: float) -> float:
    """The distance the smooth law keeps from an obstacle moving at ``speed`` [m/s], in [m]: 0 at or
    below v_inf, r_min at or above v_sup, linear between — the ramp of Fig. 4a applied to the margin
    ("fixed obstacles allow smaller safety regions", as the paper argues for r).

    A person's limb (kind ``human:*``) is no fixed obstacle however slowly it moves: its pairs are held
    at r_min whatever its speed (the controller sets ``Contact.hold``; the compiled step the same from
    the obstacles' classes). With the ramp, a hand creeping in below v_inf was let onto the capsule
    and met the arm: 6 of the 7 contacts of `safe+ssm` in mode I throws at <= 0.5 m/s aimed beyond the
    shoulder (campaign seeds 0:330) came at 0.02-0.10 m/s."""
    if speed <= v_inf:
        return 0.0
    if speed >= v_sup:
        return r_min
    return r_min * (speed - v_inf) / (v_sup - v_inf)


def _gap(c: Contact, inp: "LawInput") -> tuple[float, float]:
    """(approach speed of the obstacle's closest point towards P_r [m/s], gap d − d_hold [m]; below the hold
    the gap is scaled by ``Contact.recover``: with 0 it is never below 0, and inside the hold the damper
    only stops the closing)."""
    v = c.witness_velocity if c.witness_velocity is not None else np.zeros(3)
    hold = c.hold if c.hold is not None else hold_distance(float(np.linalg.norm(v)), inp.r_min, inp.v_inf, inp.v_sup)
    gap = c.distance - hold
    return float(c.direction @ v), gap if gap >= 0.0 else c.recover * gap


def _braking(row: np.ndarray, inp: "LawInput") -> float:
    """The acceleration the joints can plan to brake with along ``row`` (inf without limits)."""
    if inp.qdd_max is None or not np.isfinite(inp.qdd_max).all():
        return np.inf
    return limits.BRAKING_SHARE * limits.capacity(row, inp.qdd_max)


def escape_target(c: Contact, inp: "LawInput") -> float:
    """Least speed of P_r along a blocked contact's escape direction, in [m/s]: what the damper asks
    inside the hold distance (the gap closed at the CLIK gain, as far as the joints can brake it along
    the escape), weighted by the escape's weight; zero outside it."""
    _, gap = _gap(c, inp)
    if gap >= 0.0:
        return 0.0
    return c.escape_weight * limits.shaped_gain(-gap, inp.k_e, _braking(c.escape @ c.J0p, inp), inp.delay)


def row_target(c: Contact, inp: "LawInput") -> float:
    """Least normal speed n̂ᵀ J_0p q̇ of contact ``c``'s repulsion row, in [m/s]: the speed at which the
    obstacle's closest point approaches P_r, less the speed at which the gap above the hold distance
    may close, k_e·(d − d_hold) — a velocity damper with the CLIK gain (eq. 11) — shaped so that the
    joints can brake it (:func:`limits.shaped_gain`). Negative: the link may approach; positive: it must
    move away."""
    approach, gap = _gap(c, inp)
    return approach - float(np.sign(gap)) * limits.shaped_gain(abs(gap), inp.k_e, _braking(c.direction @ c.J0p, inp),
                                                                inp.delay)


def margin_recovery(engaged: Sequence[Contact]) -> float:
    """The share, in [0, 1], of the gap below its hold that the arm's own margins (the floor's, the self
    pairs': ``Contact.recover`` 0) recover at this step: max over the engaged obstacle pairs
    (``Contact.obstacle`` >= 0) of a_v · min(1, ‖v_o‖ / MARGIN_RECOVER_SPEED), v_o the obstacle's
    velocity at P_o (``Contact.witness_velocity``, in [m/s]; relative to P_r with ``radius_speed =
    "relative"``), :data:`~cobot_avoidance.layout.MARGIN_RECOVER_SPEED` 0.1 m/s. 0 with no obstacle
    engaged, or with every engaged one at rest: an arm inside a margin then stays at rest (the row only
    stops the gap closing). While an obstacle moves in, the arm moves anyway and restores its margins in
    proportion to how close the obstacle is. Continuous in the state."""
    share = 0.0
    for c in engaged:
        if c.obstacle >= 0 and c.activation > 0.0:
            v = 0.0 if c.witness_velocity is None else float(np.linalg.norm(c.witness_velocity))
            share = max(share, c.activation * min(1.0, v / MARGIN_RECOVER_SPEED))
    return min(share, 1.0)


def yielded(engaged: Sequence[Contact]) -> list[Contact]:
    """The engaged contacts with the arm's own margins yielding to the obstacles that press the same
    links: the hold distance of a self pair (obstacle <= SELF_CODE, held at r_min) scaled by 1 − a, a
    the largest activation a_v of an obstacle's pair on either of its two segments. With no obstacle at
    those links the arm keeps r_min from itself; with a limb at r_min of a link (a_v = 1) that link may
    give way towards another link down to contact of the capsules (hold 0, which the damper still
    keeps), instead of the two margins fighting while the limb comes on (both links move, so there is
    room on the other side). Continuous in the state. The floor's margin does not yield: the table does
    not move, and a link that gave way towards it was pinned there by the limb (issue 10's approach
    study, safe preset, mode I: seeds 0 and 340, the arm pressed 2.8 cm below the table
    top with the sphere in it; holding r_min, both clear it and mode I meets 2 -> 1 spheres in 200
    throws, held-out seeds 1 -> 0).

    Every margin of the arm's own (floor and self pairs, ``Contact.recover`` 0: inside its hold the row
    only stops the gap closing, so that an arm at rest there stays at rest) recovers the share
    :func:`margin_recovery` of its gap while a moving obstacle engages the arm (issue: the UR5's study
    start 184, capsules 5.7 mm into each other with the meshes 14 mm apart, slid into contact under a
    sphere's push while the capsule distance held)."""
    pressed: dict[int, float] = {}
    for c in engaged:
        if c.obstacle >= 0:
            pressed[c.segment] = max(pressed.get(c.segment, 0.0), c.activation)
    if not pressed:
        return list(engaged)
    share = margin_recovery(engaged)
    out = []
    for c in engaged:
        if c.obstacle <= SELF_CODE and c.hold is not None:  # the other link: segment SELF_CODE − code
            a = max(pressed.get(c.segment, 0.0), pressed.get(SELF_CODE - c.obstacle, 0.0))
            c = replace(c, hold=c.hold * (1.0 - a)) if a > 0.0 else c
        if c.obstacle < 0 and c.recover < share:
            c = replace(c, recover=share)
        out.append(c)
    return out


def task_yield_factor(activation: float) -> float:
    """How much of the task's feedback yields to an obstacle pair of activation a_v: min(1, G a_v),
    G = :data:`layout.TASK_YIELD_GAIN` (0 at the border of the region, all of it once a_v >= 1/G)."""
    return min(1.0, TASK_YIELD_GAIN * activation)


def yielding_task(inp: LawInput, engaged: Sequence[Contact]) -> np.ndarray:
    """The task's ẋ_e + K e, in [m/s] and [rad/s]; with ``inp.task_yield`` (``Params.task_yield``) its
    feedback (K e, or its shaped form with acceleration limits: ``task_rhs`` − ẋ_e) yields to the
    obstacles pressing the arm that may be a person: ẋ_e + (1 − y) K e, y = min(1, G a)
    (:func:`task_yield_factor`), a the largest activation a_v of an engaged pair with an obstacle that is
    not a fixture of the cell (``inp.fixtures``; the floor's and the self pairs' do not count either).
    The reference's own motion ẋ_e goes on (the damper rows keep it from the obstacle); the recovery of
    the error a limb pushed in waits until the limb leaves: once a >= 1/G the arm stays where it was
    pushed instead of pressing back towards the limb (on a hold task it comes to rest when the limb
    stops, issue 10's stop test), and it recovers as the limb leaves. Continuous in the state, as a_v
    is. A fixture (a still object declared part of the cell: the paper's fixed spheres of Fig. 11, a
    box) is worked beside: the error it causes is recovered at once. The price: a hand held still
    within the region holds every error the arm has, and a limb sweeping past carries the arm along
    (fixed-pose: the arm ends 0.19 m off its pose while the sphere is still beside it)."""
    if not inp.task_yield:
        return inp.task_rhs
    fixed = inp.fixtures
    a = max((c.activation for c in engaged
             if c.obstacle >= 0 and (fixed is None or c.obstacle >= len(fixed) or not fixed[c.obstacle])), default=0.0)
    if a <= 0.0:
        return inp.task_rhs
    ff = np.zeros_like(inp.task_rhs) if inp.task_feedforward is None else inp.task_feedforward
    return ff + (1.0 - task_yield_factor(a)) * (inp.task_rhs - ff)


def smooth_rows(inp: LawInput, engaged: Sequence[Contact]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The weighted rows of the smooth law: (A, b, w, one_sided) with rows A (K, n), targets b (K,),
    weights w (K,) and which rows are inequalities A_k q̇ >= b_k: the repulsion row of every engaged
    pair (and its escape row where its direction is blocked), the arm's own margins yielding to the
    obstacles' (:func:`yielded`), then the mode's rotation rows (equalities, weight
    ORIENTATION_WEIGHT · PRIORITY_WEIGHT · max a_v: below the repulsion, above the task)."""
    rows, targets, weights, ineq = [], [], [], []
    for c in yielded(engaged):
        b = row_target(c, inp)
        rows.append(c.direction @ c.J0p)
        targets.append(b)
        weights.append(PRIORITY_WEIGHT * c.activation)
        ineq.append(True)
        if c.escape_weight > 0.0:  # the blocked row's push, across it
            rows.append(c.escape @ c.J0p)
            targets.append(escape_target(c, inp))
            weights.append(PRIORITY_WEIGHT * c.activation * c.escape_weight)
            ineq.append(True)
    held = mode_orientation_rows(inp.mode, inp.J)
    if held.shape[0] and engaged:
        top = max(c.activation for c in engaged)
        rows.extend(held)
        targets.extend(inp.task_rhs[3:3 + held.shape[0]])
        weights.extend([ORIENTATION_WEIGHT * PRIORITY_WEIGHT * top] * held.shape[0])
        ineq.extend([False] * held.shape[0])
    n = inp.J.shape[1]
    return (np.array(rows).reshape(-1, n), np.array(targets, dtype=float), np.array(weights, dtype=float),
            np.array(ineq, dtype=bool))


def stacked_system(A: np.ndarray, b: np.ndarray, w: np.ndarray, rows: np.ndarray, J: np.ndarray,
                   task_rhs: np.ndarray, damping: float) -> tuple[np.ndarray, np.ndarray]:
    """The objective with the rows ``rows`` active as one least-squares system ‖M q̇ − y‖²:
    M = [J; λI; √w_k A_k], y = [ẋ_e + K e; 0; √w_k b_k] (so MᵀM = JᵀJ + λ²I + A_aᵀ W A_a)."""
    n = J.shape[1]
    sw = np.sqrt(w[rows])
    M = np.vstack([J, np.sqrt(damping) * np.eye(n), A[rows] * sw[:, None]])
    y = np.concatenate([task_rhs, np.zeros(n), b[rows] * sw])
    return M, y


def least_squares(M: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Minimum-norm least-squares solution of M x ≈ y (singular values below LSTSQ_RCOND of the largest
    left out, where M is singular). Solving M rather than its normal equations MᵀM x = Mᵀy keeps the
    accuracy: cond(MᵀM) = cond(M)², about 10⁷ with fully active rows against a damped task. The compiled
    step reaches the same solution by Householder QR: of M, or of Mᵀ where M has fewer rows than columns
    (a 7-joint arm's task rows alone), each where R is proved well conditioned, else by the SVD of R."""
    if M.shape[1] == 0:
        return np.zeros(0)
    return np.linalg.lstsq(M, y, rcond=LSTSQ_RCOND)[0]


def _objective(x, A, b, w, one_sided, J, task_rhs, damping) -> float:
    """f(q̇) = Σ_eq w_k r_k² + Σ_ineq w_k min(r_k, 0)² + ‖J q̇ − t‖² + λ²‖q̇‖², r = A q̇ − b."""
    r = A @ x - b
    r = np.where(one_sided, np.minimum(r, 0.0), r)
    e = J @ x - task_rhs
    return float(w @ (r * r) + e @ e + damping * (x @ x))


def newton_step(M: np.ndarray, y: np.ndarray, x: np.ndarray, held: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The Newton step at x for ‖M q̇ − y‖² (the rows active at x) with the ``held`` joints fixed, and ½∇f.

    The free joints take the Newton step −H_ff⁻¹ g_f, H = MᵀM, g = Mᵀ(M x − y), solved as the
    least-squares problem ‖M_f s + (M x − y)‖ (minimum norm where singular, :func:`least_squares`); the
    held ones stay (step 0). Returns (step, ½∇f)."""
    resid = M @ x - y
    grad = M.T @ resid
    step = np.zeros_like(x)
    free = ~held
    step[free] = least_squares(M[:, free], -resid)
    return step, grad


def feasible_fraction(x: np.ndarray, step: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[float, int]:
    """The largest t in [0, 1] with lo <= x + t·step <= hi, and the joint whose bound stops it there
    (−1: none, t = 1). The first such joint in index order among equals."""
    t, block = 1.0, -1
    for j in range(len(x)):
        if step[j] > 0.0 and x[j] + step[j] > hi[j]:
            r = (hi[j] - x[j]) / step[j]
        elif step[j] < 0.0 and x[j] + step[j] < lo[j]:
            r = (lo[j] - x[j]) / step[j]
        else:
            continue
        if r < t:
            t, block = r, j
    return max(t, 0.0), block


def release(held: np.ndarray, x: np.ndarray, grad: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> int:
    """The held joint whose gradient points most into the box, to free it (−1: none, so that x, optimal on
    the free joints, satisfies the optimality conditions of the box: it is the minimiser). At a lower
    bound f decreases inwards when g_j < 0, at an upper bound when g_j > 0; the first among equals. A
    joint whose box has no width (lo = hi: a previous command beyond the speed limit by more than the
    reach) is never freed: it has no inside to move into."""
    best, joint = 0.0, -1
    for j in range(len(x)):
        if held[j] and lo[j] < hi[j]:  # (a joint whose box has no width stays)
            inward = -grad[j] if x[j] <= lo[j] else grad[j]
            if inward > best:
                best, joint = inward, j
    return joint


def line_search(objective, x: np.ndarray, f: float, step: np.ndarray, grad: np.ndarray, t_max: float,
                lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, float, float] | None:
    """Armijo backtracking along the segment x + t·step, t = t_max, t_max/2, … ≥ MIN_STEP (inside the box:
    the clip only removes rounding): the first point with f ≤ f(x) + ARMIJO·t·∇f·step and f < f(x), its f
    and t; None if none decreases f (enough): to rounding, the free joints are then optimal."""
    t = t_max
    slope = 2.0 * float(grad @ step)
    while t >= MIN_STEP:
        trial = np.clip(x + t * step, lo, hi)
        f_trial = objective(trial)
        if f_trial <= f + ARMIJO * t * slope and f_trial < f:
            return trial, f_trial, t
        t *= 0.5
    return None


def held_sides(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The bound each joint of x is at: −1 its lower bound lo, +1 its upper bound hi (a box of no width:
    −1), 0 inside (the next step's :func:`warm_start`; the result vector's ``held`` slot, :func:`held_mask`)."""
    return np.where(x <= lo, -1.0, np.where(x >= hi, 1.0, 0.0))


def held_mask(side: np.ndarray) -> float:
    """:func:`held_sides` as the result vector's ``held`` slot: bit j for joint j at its lower bound, bit
    NJ_MAX + j at its upper (one float: the recording grows by one slot, not one per joint)."""
    j = np.arange(len(side))
    return float(np.sum(np.where(side < 0, 2.0 ** j, 0.0) + np.where(side > 0, 2.0 ** (NJ_MAX + j), 0.0)))


def mask_sides(mask: float, n: int) -> np.ndarray:
    """The inverse of :func:`held_mask` for ``n`` joints: −1, +1 or 0 per joint (a slot that is no such
    mask, e.g. NaN: none held)."""
    m = int(mask) if 0.0 <= mask < 2.0 ** (2 * NJ_MAX) else 0
    return np.array([-1.0 if (m >> j) & 1 else (1.0 if (m >> (NJ_MAX + j)) & 1 else 0.0) for j in range(n)])


def warm_start(lo: np.ndarray, hi: np.ndarray, warm: tuple[np.ndarray, np.ndarray] | None) -> np.ndarray | None:
    """The starting point of :func:`weighted_solve` from the previous step's solution (x_prev, side):
    x_prev clipped into this box, and the joints that were held at a bound (side −1: lower, +1: upper,
    :func:`held_sides`) put on the same (finite) bound of this box, so that, where the box only moved,
    the active set starts as the previous step's ended. None (start cold) without a finite x_prev.
    Any feasible start reaches the same minimiser: f is strictly convex over the box."""
    if warm is None or not np.isfinite(warm[0]).all():
        return None
    x_prev, side = warm
    x = np.clip(x_prev, lo, hi)
    x = np.where((side < 0) & np.isfinite(lo), lo, x)
    return np.where((side > 0) & np.isfinite(hi), hi, x)


def solve_damping(damping: float, J: np.ndarray) -> float:
    """λ² of :func:`weighted_solve`: the task's (eq. 4), at least :data:`~cobot_avoidance.layout.REDUNDANT_DAMPING`
    on a redundant arm (more columns than rows in J), so that f is strictly convex and its minimiser over the
    box unique: without it the self-motion the start carried was as good as any."""
    return max(damping, REDUNDANT_DAMPING) if J.shape[1] > J.shape[0] else damping


def weighted_solve(A: np.ndarray, b: np.ndarray, w: np.ndarray, one_sided: np.ndarray, J: np.ndarray,
                   task_rhs: np.ndarray, damping: float, lo: np.ndarray | None = None,
                   hi: np.ndarray | None = None,
                   warm: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray, bool]:
    """q̇ minimising f = Σ_eq w_k (A_k q̇ − b_k)² + Σ_ineq w_k max(0, b_k − A_k q̇)² + ‖J q̇ − task_rhs‖²
    + λ²‖q̇‖² subject to lo <= q̇ <= hi (per joint), its repulsive part, and whether a bound is active.

    f is strictly convex (λ > 0 or J full rank) and piecewise quadratic with a continuous gradient, so
    the minimiser over the box is unique and continuous in the data. It is found by a primal active-set
    method on the joint bounds (Nocedal & Wright, Numerical Optimization, 2nd ed., 2006, sec. 16.5) with
    Newton steps on the pieces of f: from the minimiser of the equality rows and the task, clipped into
    the box, with the joints it clipped held at their bounds, each iteration takes the Newton step of the
    free joints with the one-sided rows violated at x counted as equalities (:func:`stacked_system`,
    :func:`newton_step`), as far as the box allows (:func:`feasible_fraction`), with an Armijo line
    search (:func:`line_search`; f decreases at every step, so it cannot cycle); a joint whose bound stops
    the full step is held there (also a free joint on its bound that the step would leave: a step of
    length 0, or one that moves no joint by more than NEWTON_TOL before that bound — two joints that met
    their bounds in one step leave the second a rounding error short of it; without this the method
    stopped there, short of the minimiser, taking the blocked step for optimality); when the free
    joints are optimal (step <= NEWTON_TOL, or no point of the step decreases f: a step above the
    tolerance that is only rounding, where the rows' weights make M ill-conditioned, must not keep the
    held joints from being freed) the held joint whose gradient points most into the box is freed
    (:func:`release`), and when there is none x is the minimiser. (A projected Newton method, which
    this replaced, can stall where the projection turns its step uphill, and then returned a command
    far from the minimiser.) With ``warm`` (the previous step's
    solution and the bounds its joints ended at) the method starts from there instead (:func:`warm_start`):
    where the box moved and the held joints stayed, it then ends after one Newton step and its check,
    rather than freeing the joints one by one from the clipped start (two iterations each). The start
    changes only the path: the minimiser is unique. The repulsive part, for diagnostics, is the
    unconstrained solution with the task's target set to zero for the final rows. The compiled step
    mirrors each of these functions.
    """
    n = J.shape[1]
    lo = np.full(n, -np.inf) if lo is None else lo
    hi = np.full(n, np.inf) if hi is None else hi
    eq = ~one_sided

    damping = solve_damping(damping, J)

    def objective(x: np.ndarray) -> float:
        return _objective(x, A, b, w, one_sided, J, task_rhs, damping)

    x = warm_start(lo, hi, warm)
    if x is None:  # cold: the minimiser of the equality rows and the task, clipped into the box
        x = np.clip(least_squares(*stacked_system(A, b, w, eq, J, task_rhs, damping)), lo, hi)
    f = objective(x)
    held = (x <= lo) | (x >= hi)
    for _ in range(NEWTON_ITERATIONS):
        M, y = stacked_system(A, b, w, eq | (A @ x < b), J, task_rhs, damping)
        step, grad = newton_step(M, y, x, held)
        found = None
        if np.abs(step).max(initial=0.0) > NEWTON_TOL:
            t_max, block = feasible_fraction(x, step, lo, hi)
            if block >= 0 and t_max * np.abs(step).max() <= NEWTON_TOL:  # a free joint on its bound (to
                # rounding: two joints met their bounds in one step) that the step would leave: hold it
                x[block] = hi[block] if step[block] > 0.0 else lo[block]
                held[block] = True
                f = objective(x)
                continue
            found = line_search(objective, x, f, step, grad, t_max, lo, hi)
        else:  # the free joints' last step, within the tolerance: taken, so that the result is the
            # minimiser to rounding whatever the start (a warm start within NEWTON_TOL of it ended there)
            x = np.clip(x + step, lo, hi)
            f = objective(x)
        if found is None:  # the free joints are optimal (no step, or none that decreases f)
            joint = release(held, x, grad, lo, hi)
            if joint < 0:
                break
            held[joint] = False
            continue
        x, f, t = found
        if block >= 0 and t == t_max:  # the bound of `block` stopped the step: hold it there
            x[block] = hi[block] if step[block] > 0.0 else lo[block]
            held[block] = True
            f = objective(x)
    M, y = stacked_system(A, b, w, eq | (A @ x < b), J, np.zeros_like(task_rhs), damping)
    return x, least_squares(M, y), bool(np.any((x <= lo) | (x >= hi)))


def strongest(contacts: Sequence[Contact], k: int = SMOOTH_MAX_PAIRS) -> list[Contact]:
    """The ``k`` contacts of largest activation a_v, in their given order; among equal activations the
    earlier ones (for :meth:`Controller._pairs`' segment-major order: the lower segment, then the lower
    obstacle index). All of them when there are at most ``k``."""
    if len(contacts) <= k:
        return list(contacts)
    keep = sorted(range(len(contacts)), key=lambda i: -contacts[i].activation)[:k]  # sorted() is stable
    return [contacts[i] for i in sorted(keep)]


class SmoothLaw(Law):
    """Every engaged pair a one-sided damper row weighted by its activation, the task with weight 1,
    within the joints' speed limit: continuous in the state (module docstring). At most
    SMOOTH_MAX_PAIRS pairs are taken, those of largest activation (:func:`strongest`)."""

    name = "smooth"
    bounded = True  # honours LawInput.bounds itself

    def command(self, inp: LawInput) -> LawOutput:
        c = inp.closest
        engaged = [] if c is None or c.distance >= inp.r_sup else [k for k in inp.pairs(inp.r_sup) if k.activation > 0]
        engaged = strongest(engaged)  # the static capacity the compiled step shares (layout.py)
        lo, hi = inp.bounds if inp.bounds is not None else (None, None)
        same_damping = solve_damping(inp.damping, inp.J) == inp.damping  # not an undamped redundant arm
        if not engaged and same_damping and (lo is None or np.all((inp.qd_task >= lo) & (inp.qd_task <= hi))):
            return LawOutput(inp.qd_task, 0.0, np.zeros_like(inp.qd_task))  # CLIK alone, within the limits
        if engaged and inp.task_yield:  # (off: the task's rhs as it is, no copy of the input every step)
            inp = replace(inp, task_rhs=yielding_task(inp, engaged))
        A, b, w, one_sided = smooth_rows(inp, engaged)
        box = inp.reach if engaged and inp.reach is not None else (lo, hi)
        qd, qd_rep, _ = weighted_solve(A, b, w, one_sided, inp.J, inp.task_rhs, inp.damping, *box, warm=inp.warm)
        bounded = lo is not None and bool(np.any((qd <= lo) | (qd >= hi)))  # at the speed limit
        held = None if box[0] is None else held_sides(qd, *box)
        return LawOutput(qd, max((k.activation for k in engaged), default=0.0), qd_rep, bounded, held)


class ClikLaw(Law):
    """CLIK alone, eq. (11): the end-effector task and no repulsion (the ``ssm-stop`` preset's law,
    which never steers: speed and separation monitoring stops it instead)."""

    name = "clik"

    def command(self, inp: LawInput) -> LawOutput:
        return LawOutput(inp.qd_task, 0.0, np.zeros_like(inp.qd_task))


#: ``Params.law`` name -> law class.
REGISTRY: dict[str, type[Law]] = {law.name: law for law in (PaperLaw, PriorityLaw, SmoothLaw, ClikLaw)}
