"""The result vector of one control step, declared once for both backends.

Both the numpy step (:mod:`cobot_avoidance.controller`) and the compiled step (``_kernel.c``) write
one float64 vector per cycle; :class:`~cobot_avoidance.controller.StepResult` is a view over it.
This module is the only declaration of its layout:

* ``setup.py`` generates ``_layout.h`` (the C side's ``OUT_*`` constants) from :data:`FIELDS` when the
  extension is built;
* the compiled module reports the layout it was built with (``_kernel.LAYOUT``), and
  :func:`check_kernel_layout` compares it with this one when the kernel is loaded, so a stale build
  fails loudly instead of writing fields into the wrong slots.

The module has no imports beyond the standard library so that ``setup.py`` can execute it before the
package's dependencies are installed.
"""

from __future__ import annotations

#: Most joints a chain may have (the 7-DOF Panda); joint vectors take this many slots.
NJ_MAX = 7

#: (name, slots) in order. Units: q̇ in [rad/s], distances and points in [m], e in [m] and [rad].
FIELDS: tuple[tuple[str, int], ...] = (
    ("qd", NJ_MAX),          # command q̇ after saturation
    ("qd_raw", NJ_MAX),      # the law's command before saturation and the limits
    ("qdd", NJ_MAX),         # the command's acceleration (q̇ − q̇_previous)/dt, in [rad/s²]
    ("saturated", 1),        # 1 if saturation changed the command
    ("limited", 1),          # 1 if the acceleration/jerk limits changed the command
    ("segment", 1),          # segment of the closest movable pair, -1 without obstacles
    ("obstacle", 1),         # obstacle of that pair, -1 without obstacles
    ("distance", 1),         # d_o of that pair
    ("x", 1),                # position of P_r along its segment, 0..1
    ("point", 3),            # P_r
    ("witness", 3),          # P_o, the obstacle's point closest to P_r
    ("direction", 3),        # d̂_o used for the repulsion (unit)
    ("clearance", 1),        # min d_o over all segments (base included) and obstacles
    ("radius", 1),           # r of the pair, Fig. 4a
    ("activation", 1),       # a_v of the pair, eq. (13) (the largest over the rows for the priority law)
    ("error", 6),            # CLIK error e = [e_p; e_o], eq. (12)
    ("sigma_min", 1),        # σ_min of the end-effector Jacobian
    ("damped", 1),           # 1 if the end-effector inversion used λ > 0, eq. (4)
    ("ee_pos", 3),           # end-effector position at the input q
    ("ee_rot", 9),           # end-effector orientation (row-major)
    ("nonfinite", 1),        # bit 0: non-finite obstacle data; bit 1: non-finite command; bit 2: negative radius
    ("stop", 1),             # protective-stop code (controller.STOP_REASONS), written by Controller.step
    ("cycle_time", 1),       # wall time of the step, in [s], written by Controller.step
    ("overrun", 1),          # 1 if cycle_time exceeded Params.dt, written by Controller.step
    ("speed_scale", 1),      # s in [0, 1] of speed and separation monitoring (1: not limited; separation.py)
    ("ssm_gap", 1),          # d − S_p of the monitor's most limiting pair, in [m] (inf: none in range)
    ("joint_limited", 1),    # bit j set: the position limits changed joint j's command (limits.position_limit)
    ("engaged", 1),          # Contact.obstacle of the law's closest pair when it acted (a_v > 0): an obstacle
                             # index, FLOOR_CODE or SELF_CODE - k (environment.py); -1: nothing engaged
    ("held", 1),             # the smooth law's solve: bit j set: joint j ended at the lower bound of its box, bit
                             # NJ_MAX + j: at the upper (laws.held_mask; the next step's solve starts there)
)


#: Order of the parameter vector the compiled step reads (``Params`` fields of the same names).
#: ``floor_height`` is NaN when the floor is off (``None``).
PARAMS: tuple[str, ...] = ("r_inf", "r_sup", "v_inf", "v_sup", "r_min", "v_rep", "k_e", "eps", "lambda_max", "qd_max",
                           "dt", "floor_height", "ssm_latency", "ssm_stop_latency", "ssm_margin", "task_yield")
#: Per-step values that follow the Params fields in the same vector (written by ``Controller.step``):
#: ``data_age`` the age of the obstacle data, now − stamp, in [s] (0 without a clock), part of T_r.
STEP_PARAMS: tuple[str, ...] = ("data_age",)

#: Constants both backends use, declared here once.
#: Below this distance from P_r, in [m], the obstacle's closest point gives no direction d̂_o.
DIRECTION_EPS = 1e-9
#: Without damping, singular values at or below this fraction of the largest are left out (eq. 4).
DROP_RCOND = 1e-7
#: A repulsion direction d̂_o is *blocked* when P_r can move along it with less than this fraction
#: of its mobility, sqrt(d̂ᵀ G d̂ / tr G) with G = J_0p J_0pᵀ; the escape term then takes over
#: progressively (:func:`cobot_avoidance.geometry.repulsion_direction`).
RHO_BLOCKED = 0.05
#: The mobility of P_r across a segment is isotropic (every direction in the plane as mobile, the most
#: mobile one undefined) when its anisotropy is below this fraction of its size; the plane's first
#: basis vector is then taken (:func:`cobot_avoidance.geometry.best_in_plane`). The most mobile
#: direction's angle carries the kinematics' rounding (~1e-15 of the mobility) divided by the anisotropy:
#: at 1e-6 that was still 4e-9 rad between the backends; at 1e-4 it is below 1e-10, and the mobility
#: given up by taking the basis vector is below 0.01 %.
MOBILITY_TIE = 1e-4
#: Squared length below which a segment is taken as its point, in [m²].
DEGENERATE_LENGTH2 = 1e-18
#: Segments are parallel when (d₁·d₁)(d₂·d₂) − (d₁·d₂)² is below this fraction of (d₁·d₁)(d₂·d₂).
PARALLEL_TOL = 1e-12
#: Signed distances within this of a segment–box minimum are ties, in [m] (the middle is taken).
BOX_TIE = 1e-12
#: Faces whose depth is within this of the nearest one share the inside normal of a box, in [m].
BOX_FACE_TIE = 1e-9
#: Laws the compiled step implements; its ``law`` argument is the index in this tuple.
KERNEL_LAWS: tuple[str, ...] = ("paper", "smooth", "clik")
#: Speed and separation monitoring modes (``Params.ssm``); the compiled step's ``ssm`` flag is the index.
KERNEL_SSM: tuple[str, ...] = ("off", "stop", "scale")
#: Speed and separation monitoring (:mod:`cobot_avoidance.separation`): a pair is checked below this
#: separation, in [m] (2.0 m/s over a reaction and stop of 0.5 s plus a 1 m/s arm's stopping distance is
#: about 1.3 m); an obstacle that is not a person and whose every point moves slower than STILL_SPEED
#: [m/s] is not monitored (a still object cannot hurt anyone, the avoidance law keeps the arm off it); the
#: safety radius r = S_p of ``radius_model = "iso15066"`` is at most ISO_RADIUS_MAX [m] (the region of
#: influence never reaches farther).
SSM_RANGE = 2.0
STILL_SPEED = 1e-3
ISO_RADIUS_MAX = 1.0
#: ISO 13855's approach speeds of a person, in [m/s]: K = 1600 mm/s for the whole body, 2000 mm/s for a
#: hand or arm within REACH_DISTANCE_M [m] (500 mm, also the floor of the distance with 1600).
WALKING_SPEED_M_S = 1.6
REACHING_SPEED_M_S = 2.0
REACH_DISTANCE_M = 0.5
#: The smooth law (:class:`cobot_avoidance.laws.SmoothLaw`): weight of a fully active repulsion row
#: (and of the mode's rows) against the task; the task can bend a fully active row's normal speed by
#: about 1/W of what it asks (1 %).
PRIORITY_WEIGHT = 1e4
#: The smooth law's held rotation rows of modes II and III weigh ORIENTATION_WEIGHT · PRIORITY_WEIGHT ·
#: max a_v: above the task (100 : 1 at a_v = 1), below the repulsion rows they share the solve with, so
#: that a row the two cannot both meet turns the tool rather than letting the obstacle in (the paper holds
#: the rotations at the repulsion's level). Measured on issue 10's approach study (safe preset, spheres
#: at 0.1-0.5 m/s, seeds 0:200 / 200:400): mode III contacts with the weight 1: 4 / 3, with 0.01: 1 / 2
#: (mode II 1 / 2 either way); of the three throws only mode III met (seeds 98, 101, 151), 0.3 still met
#: 3, 0.1 met 2, 0.01 none. The stop test stays 30 of 30 at rest within 0.3 s in every mode, and
#: fixed-pose and linear-path are unchanged to 4 digits.
ORIENTATION_WEIGHT = 0.01
#: The smooth law takes at most this many engaged (segment, obstacle) pairs as rows: with more, the
#: ones of largest activation a_v, ties broken by the segment-major order (segment, then obstacle
#: index), kept in that order. A static capacity for the compiled step; a point cloud engages many.
SMOOTH_MAX_PAIRS = 64
#: The smooth law's solve (an active-set method on the joint bounds with Newton steps,
#: :func:`cobot_avoidance.laws.weighted_solve`): most iterations (on the tested scenes it stops within
#: 2-6, up to ~20 with several joints at their speed limit; if reached, the last iterate, feasible and
#: never worse than the start, is used); a Newton step below NEWTON_TOL [rad/s] means the free joints are
#: optimal; the Armijo sufficient-decrease constant; the smallest step fraction the line search tries.
NEWTON_ITERATIONS = 50
NEWTON_TOL = 1e-9
ARMIJO = 1e-4
MIN_STEP = 1.0 / 2**30
#: The smooth law's least-squares systems: singular values below this fraction of the largest are
#: left out (the minimum-norm solution where the system is singular).
LSTSQ_RCOND = 1e-6
#: The least damping λ² of the smooth law's solve on a redundant arm (more joints than the 6 task rows),
#: in [(m/s)² per (rad/s)²]: without it f is flat along the task's null space wherever no row acts, the
#: minimiser is not unique and the solve's start chose the self-motion (a warm-started Panda kept
#: swinging at full joint speed). λ = 3.2e-3 keeps the term above LSTSQ_RCOND's cut-off for rows of
#: weight PRIORITY_WEIGHT; its bias on the task's velocity is λ²/σ² (1e-3 at σ = 0.1).
REDUNDANT_DAMPING = 1e-5
#: The smooth law's yielding task (``Params.task_yield``, :func:`cobot_avoidance.laws.yielding_task`): the
#: task's feedback scales by 1 − min(1, TASK_YIELD_GAIN · a), a the largest activation of a pair with an
#: obstacle that is not a fixture, so that it is off once a >= 1/3 (eq. 13: where d − r_min <= (1 − 1/√3)
#: (r − r_min), the inner 42 % of the band r_min..r). With the gain 1 (off only at r_min) an arm the limb
#: had pushed crept back towards it for up to 1.3 s after the limb stopped (the recovery speed (1 − a) K e
#: falls with the distance to where a = 1, exponentially at a rate proportional to the yield's slope there); measured
#: on issue 10's stop test (30 seeds, lagging robot): gain 1: 3 of 30 arms moving later than 0.3 s,
#: gain 3: 0 (latest 0.19 s), gain 10: 0 (the same figures).
TASK_YIELD_GAIN = 3.0
#: The arm's own margins (floor, self pairs: :func:`cobot_avoidance.laws.margin_recovery`) recover the share
#: a_v · min(1, v_o / MARGIN_RECOVER_SPEED) of their gap while an obstacle moving at v_o [m/s] engages the
#: arm, in [m/s]: the paper's v_inf (0.1 m/s), the speed below which the ramp of Fig. 4a treats an obstacle
#: as still. An obstacle at rest recovers nothing, so an arm beside it comes to rest (issue 10's stop test).
MARGIN_RECOVER_SPEED = 0.1
#: Share of a direction's acceleration capacity that one feedback term may plan to use for braking
#: (the capacity is shared between the task and the repulsion rows), :mod:`cobot_avoidance.limits`.
BRAKING_SHARE = 0.5
#: The environment's pair sources (:mod:`cobot_avoidance.environment`): ``Contact.obstacle`` of a floor
#: contact, and SELF_CODE - k of a self contact with segment k (negative: never an obstacle index).
FLOOR_CODE = -2
SELF_CODE = -3
#: A floor or self pair whose normal row n̂ᵀJ_0p has no entry above this, in [m/rad], is left out (no
#: command can change its distance); a self pair's closest points nearer than SELF_GAP_EPS [m] give no normal.
IMMOBILE_ROW = 1e-9
SELF_GAP_EPS = 1e-12
#: Most self pairs the compiled step's chain may list (every pair of 20 segments, robot.MAX_SEGMENTS).
SELF_PAIRS_MAX = 190
#: Most self-only capsule pairs (a robot spec's ``self_capsules``) the compiled step's chain may list.
SELF_CAPSULES_MAX = 8
#: The acceleration/jerk limits "changed the command" when they moved a joint by more than this, in [rad/s].
LIMITED_TOL = 1e-12


def offsets() -> dict[str, tuple[int, int]]:
    """Field name -> (first slot, number of slots)."""
    out, k = {}, 0
    for name, size in FIELDS:
        out[name] = (k, size)
        k += size
    return out


#: Total number of slots.
SIZE = sum(size for _, size in FIELDS)


#: The constants above that the compiled step uses (generated into _layout.h, reported back by the
#: built module as ``_kernel.CONSTANTS`` and checked at import like the result layout).
KERNEL_CONSTANTS: tuple[str, ...] = ("DIRECTION_EPS", "DROP_RCOND", "RHO_BLOCKED", "MOBILITY_TIE", "DEGENERATE_LENGTH2",
                                     "PARALLEL_TOL", "BOX_TIE", "BOX_FACE_TIE", "PRIORITY_WEIGHT",
                                     "ORIENTATION_WEIGHT", "SMOOTH_MAX_PAIRS",
                                     "NEWTON_ITERATIONS", "NEWTON_TOL", "ARMIJO", "MIN_STEP", "LSTSQ_RCOND",
                                     "REDUNDANT_DAMPING", "TASK_YIELD_GAIN", "MARGIN_RECOVER_SPEED", "BRAKING_SHARE",
                                     "LIMITED_TOL",
                                     "FLOOR_CODE", "SELF_CODE",
                                     "IMMOBILE_ROW",
                                     "SELF_GAP_EPS", "SELF_PAIRS_MAX", "SELF_CAPSULES_MAX", "SSM_RANGE", "STILL_SPEED",
                                     "ISO_RADIUS_MAX",
                                     "WALKING_SPEED_M_S", "REACHING_SPEED_M_S", "REACH_DISTANCE_M")


def constants() -> tuple[tuple[str, float | int], ...]:
    """(name, value) of every constant the compiled step uses (:data:`KERNEL_CONSTANTS`)."""
    return tuple((name, globals()[name]) for name in KERNEL_CONSTANTS)


def as_tuple() -> tuple[tuple[str, int, int], ...]:
    """(name, offset, size) of every field: what the compiled kernel reports as ``LAYOUT``."""
    return tuple((name, off, size) for name, (off, size) in offsets().items())


def c_header() -> str:
    """The C declaration of this layout (written to ``_layout.h`` by ``setup.py``)."""
    lines = ["/* Generated by setup.py from src/cobot_avoidance/layout.py: do not edit. */",
             "#ifndef COBOT_LAYOUT_H", "#define COBOT_LAYOUT_H", f"#define NJ_MAX {NJ_MAX}"]
    for name, (off, _size) in offsets().items():
        lines.append(f"#define OUT_{name.upper()} {off}")
    lines.append(f"#define OUT_SIZE {SIZE}")
    entries = ", ".join(f'{{"{name}", {off}, {size}}}' for name, (off, size) in offsets().items())
    lines.append(f"#define OUT_LAYOUT_ENTRIES {entries}")
    lines.append(f"#define OUT_NFIELDS {len(FIELDS)}")
    for i, name in enumerate(PARAMS + STEP_PARAMS):
        lines.append(f"#define PRM_{name.upper()} {i}")
    lines.append(f"#define PRM_SIZE {len(PARAMS) + len(STEP_PARAMS)}")
    for name, value in constants():
        lines.append(f"#define {name} {value!r}")
    entries = ", ".join(f'{{"{name}", {name}}}' for name, _ in constants())
    lines.append(f"#define CONSTANT_ENTRIES {entries}")
    lines.append(f"#define N_CONSTANTS {len(constants())}")
    for i, name in enumerate(KERNEL_LAWS):
        lines.append(f"#define LAW_{name.upper()} {i}")
    lines.append("#define LAW_ENTRIES " + ", ".join(f'"{name}"' for name in KERNEL_LAWS))
    lines.append(f"#define N_LAWS {len(KERNEL_LAWS)}")
    for i, name in enumerate(KERNEL_SSM):
        lines.append(f"#define SSM_{name.upper()} {i}")
    lines.append("#endif")
    return "\n".join(lines) + "\n"


def check_kernel_layout(kernel) -> None:
    """Raise ``ImportError`` if the compiled kernel was built with another layout, other constants or
    other laws than this module declares."""
    built = tuple(tuple(e) for e in getattr(kernel, "LAYOUT", ()))
    built_constants = tuple((name, float(value)) for name, value in getattr(kernel, "CONSTANTS", ()))
    expected_constants = tuple((name, float(value)) for name, value in constants())
    laws = tuple(getattr(kernel, "LAWS", ()))
    if built_constants != expected_constants or laws != KERNEL_LAWS:
        raise ImportError(
            "cobot_avoidance._kernel was built with other constants or laws than layout.py declares; rebuild it: "
            "pip install -e . or python setup.py build_ext --inplace"
        )
    if built != as_tuple():
        raise ImportError(
            "cobot_avoidance._kernel was built with another result layout than layout.py declares "
            f"(kernel: {len(built)} fields, Python: {len(FIELDS)}); rebuild it: pip install -e . "
            "or python setup.py build_ext --inplace"
        )
