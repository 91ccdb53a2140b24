"""Kinematic tracking of a table trajectory with placo, at table height, force-bounded.

:class:`TrajectoryTracker` turns a planar path on the table, (N, 2) or (N, 3)
with the tool yaw, into a joint trajectory at a fixed rate. Each sample is one
or more steps of placo's ``KinematicsSolver`` (a QP on the joint step dq):

- soft tasks: tool position at the contact height, tool z axis down (palm-down
  for the sponge; the yaw is free unless the path gives it), a weak posture
  task and a regularisation;
- hard constraints, always on: joint position limits (shrunk by a margin),
  placo's per-step velocity limits, a box on the whole step of the sample that
  keeps |qd| <= v_max and |qdd| <= a_max at the commanded rate and never moves
  a joint faster than it can brake before its limit, the robot's joint
  inequalities (iCub shoulder cables), the contact-force bound, and the table
  clearance of the robot's clearance frames (the iCub's idle arm).

**Contact-force bound.** The sponge is a spring of stiffness k_s [N/m], so the
normal force is f_n = k_s (h_t - z_tool) with h_t the table height (the sponge
face touches the table at z_tool = h_t). The bound f_min <= f_n <= f_max is the
tool-height band h_t - f_max / k_s <= z_tool <= h_t - f_min / k_s, and with
z(q + dq) ~ z(q) + J_z dq it is two linear rows on the QP's step, rebuilt at
every step. While the tool descends onto the table only the lower row (never
press harder than f_max) is on; a bound the tool is already beyond only keeps it
from moving farther out, so the band is entered without an infeasible QP.

**Table clearance.** The torso bends and turns to bring the hand to the table, and
the idle arm, locked, rides along: at the highest table, right-arm wipes near the
table's near right corner brought the raised left forearm to 2.8 cm above the table
and, in another, its sponge to 0.7 cm. A hard row per clearance frame
(:class:`~tableclean.control.placo_constraints.TableClearanceRows`, rebuilt once per
sample with the force band's braking rule) keeps each one out of the region the
clearance check guards, and the approach's placement does the same. Frames away
from that region get no row, so wipes that never bring the idle arm near it are
tracked as before. A step the rows leave infeasible is solved without them, and the
clearance check has the last word.

The motion starts at the current configuration: a minimum-jerk joint motion to
a point ``approach_height`` above the first sample, a straight descent, then the
wipe. It ends at rest (``stop``, the default): the tool lifts ``approach_height``
straight up from the last sample, at the descent's speed and still tracked by the QP,
and the arm brakes to rest there; with ``q_end`` a minimum-jerk joint motion then takes
it to that configuration (the closed loops' home posture), with the tool kept above the
lifted height. A path need not end at rest: a GMR path ends at a few cm/s, and the
joints cannot stop in one sample. The lift's first samples still press the table, with
a falling force (the band's upper height bound is off, its lower one, f_max, stays on).
The result passes :func:`~tableclean.control.command_safety.check_joint_trajectory`
(ending at rest with ``stop``) and
:func:`~tableclean.control.command_safety.check_table_clearance` (the robot's clearance
frames, the iCub's idle arm, stay 5 cm or more above the table top wherever they pass over
it) before it is returned.

**Other approach postures.** The QP is local: from the posture its approach
placement finds, a wipe can slide into one where several joints sit on their
bounds and the tool falls behind (the iCub's left arm at -0.15 m, near
(-0.20, -0.05) m: 8.5 mm on a 5 mm circle). A wipe whose tool misses a sample by
more than ``retry_error`` after its first ``retry_after`` seconds (there the tool
leaves rest onto a path already at speed, and lags by what the joints' accelerations
allow from any posture) is tracked again with the approach placed from each of
a fixed set of seeded postures inside the limits (``retry_postures`` of them,
:data:`CLOSED_LOOP_TRACKING` in the closed loops), in turn, until one does not
miss; the best is returned. Such an approach must keep the tool above the
descent's start, so it cannot swing the tool through the table. Wipes that
track the first time are never touched; one whose QP fails from the first
posture, or that the safety checks refuse, goes on to the seeded ones too.

**An infeasible step.** The joints' acceleration bounds can keep a moving arm
moving, and then the force band and the box can leave no common step (a learned
left-arm wipe at -0.09 m did, at its 72nd sample). Such a step is solved once
more with the band's upper bound dropped: the sponge may rise, which only lowers
the force; the lower bound, the largest force, stays. A step infeasible even so
raises :class:`~tableclean.errors.TrackingError`.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np
import placo
from numpy.typing import ArrayLike, NDArray

from tableclean.control.command_safety import SafetyReport, check_joint_trajectory, check_table_clearance
from tableclean.control.placo_constraints import (
    TableClearanceRows,
    add_joint_inequalities,
    braking_step,
    braking_step_scalar,
    placo_joint_columns,
    placo_joint_slice,
    to_placo_rows,
)
from tableclean.control.tool_placement import (
    TOOL_DOWN,
    PlacementConfig,
    ToolPlacer,
    tilt_target,
    yaw_rotation,
)
from tableclean.errors import OutOfReachError, TrackingError, TrajectoryInputError, UnsafeCommandError
from tableclean.robots.robot_model import RobotModel

FloatArray = NDArray[np.float64]

#: How far a tracked motion's spring-model force may pass ``SpongeContact.force_max`` [N]
#: before the tracker refuses it: 0.5 mm of squash at 1000 N/m, 5 % of the 10 N bound. The
#: band rows are the force linearised through the Jacobian; on the paper-1 experiment's
#: 1590 tracked wipes that linearisation passed 10 N by 0.28 N at most, while 20 random
#: points of the reach band 0.2 s apart, which the tool lags far behind, pressed 28 N.
FORCE_TOLERANCE = 0.5
#: Longest the arm may take to brake to rest after the lift [s].
SETTLE_TIME = 1.0
#: The arm counts as at rest when no joint steps more than this share of a_max dt^2: it can
#: stop at the next sample within its acceleration limit, with room for round-off.
SETTLE_FRACTION = 0.9
#: How far below the lifted tool the motion to ``q_end`` may take it [m].
RETURN_DIP = 1e-3


def _real_number(value: object, name: str) -> float:
    """``value`` as a float if it is one real number (a 0-d array too; not text, not a longer
    array); else TrajectoryInputError."""
    if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iuf":
        return float(value)
    if isinstance(value, (bool, str, bytes)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TrajectoryInputError(f"{name} must be a real number; got {value!r}")
    return float(value)


def _phase(sample: int, wipe_start: int, wipe_end: int) -> str:
    if sample < wipe_start:
        return "approach or descent"
    return "wipe" if sample < wipe_end else "lift or motion home"


class _Ending(NamedTuple):
    """How a tracked motion ends: ``stop`` lifts and brakes to rest, then it goes to ``q_end``."""

    stop: bool
    q_end: FloatArray | None


@dataclass(frozen=True)
class SpongeContact:
    """The tool as a linear spring on the table: f_n = k_s (h_t - z_tool), f_n >= 0.

    Attributes:
        stiffness: k_s [N/m]; 1000 N/m is a kitchen sponge, 1 cm of compression per 10 N.
        force_min: lower bound [N]; 2 N keeps the sponge in contact over table bumps.
        force_max: upper bound [N]; 10 N is a firm human wipe and within the iCub wrist torques.
        force_target: force the tracker aims at [N]; mid-band, 6 N.
    """

    stiffness: float = 1000.0
    force_min: float = 2.0
    force_max: float = 10.0
    force_target: float = 6.0

    def __post_init__(self) -> None:
        finite = all(
            math.isfinite(v) for v in (self.stiffness, self.force_min, self.force_target, self.force_max)
        )
        if not (finite and self.stiffness > 0 and 0 <= self.force_min <= self.force_target <= self.force_max):
            raise TrajectoryInputError(
                "SpongeContact needs finite values, stiffness > 0 and "
                f"0 <= force_min <= force_target <= force_max; got {self}"
            )

    def height_band(self, table_height: float) -> tuple[float, float]:
        """(z_min, z_max) of the tool [m] for which force_min <= f_n <= force_max."""
        return (
            table_height - self.force_max / self.stiffness,
            table_height - self.force_min / self.stiffness,
        )

    def target_height(self, table_height: float) -> float:
        """Tool height [m] that gives force_target."""
        return table_height - self.force_target / self.stiffness

    def normal_force(self, table_height: float, z_tool: FloatArray) -> FloatArray:
        """f_n [N] at tool heights z_tool [m] (0 off the table), same shape as z_tool."""
        return np.maximum(self.stiffness * (table_height - np.asarray(z_tool, dtype=float)), 0.0)


@dataclass(frozen=True)
class TrackerConfig:
    """Settings of :class:`TrajectoryTracker`.

    Attributes:
        iterations_per_sample: most QP steps per sample; bounds the time of any input.
        position_tolerance: stop iterating a sample below this tool position error [m].
        orientation_tolerance: and below this tool-axis error [rad].
        posture_weight: weak pull to the start posture, picks among exact solutions.
        regularization: weight of the joint-step regularisation.
        limit_margin: joint limits are shrunk by this [rad] so round-off never crosses them.
        approach_height: the tool comes down onto the first sample from this high [m].
        descent_speed: speed of that descent [m/s].
        out_of_reach: ``clip`` points outside the reach band into it (with a warning and
            a report), or ``refuse`` them with :class:`OutOfReachError`.
        height_margin: table heights up to this far outside the workspace's range are
            accepted [m]; farther ones are refused.
        retry_error: a wipe whose tool misses a sample by more than this [m] is tracked
            again from other approach postures (module docstring).
        retry_after: the wipe's first seconds, whose misses do not decide that [s].
        retry_postures: how many seeded postures those retries try at most; 0 tracks
            once. The closed loops use :data:`CLOSED_LOOP_TRACKING`; the demo recorder
            tracks once, as the shipped data sets were made.
    """

    iterations_per_sample: int = 8
    position_tolerance: float = 1e-4
    orientation_tolerance: float = 2e-3
    posture_weight: float = 1e-5
    regularization: float = 1e-8
    limit_margin: float = 1e-3
    approach_height: float = 0.04
    descent_speed: float = 0.05
    out_of_reach: Literal["clip", "refuse"] = "clip"
    height_margin: float = 0.02
    retry_error: float = 2e-3
    retry_after: float = 0.1
    retry_postures: int = 0

    def __post_init__(self) -> None:
        counts = {
            "iterations_per_sample": (self.iterations_per_sample, 1),
            "retry_postures": (self.retry_postures, 0),
        }
        for name, (count, least) in counts.items():
            if not (isinstance(count, (int, np.integer)) and count >= least):
                raise TrajectoryInputError(
                    f"TrackerConfig.{name} must be an integer >= {least}; got {count!r}"
                )
        positive = (
            "position_tolerance",
            "orientation_tolerance",
            "regularization",
            "descent_speed",
            "retry_error",
        )
        at_least_zero = ("posture_weight", "limit_margin", "approach_height", "height_margin", "retry_after")
        for name in positive + at_least_zero:
            value = getattr(self, name)
            number = isinstance(value, (int, float, np.number)) and math.isfinite(value)
            if not (number and (value > 0 if name in positive else value >= 0)):
                sign = "> 0" if name in positive else ">= 0"
                raise TrajectoryInputError(
                    f"TrackerConfig.{name} must be a finite number {sign}; got {value!r}"
                )
        if self.out_of_reach not in ("clip", "refuse"):
            raise TrajectoryInputError(
                f"TrackerConfig.out_of_reach must be 'clip' or 'refuse'; got {self.out_of_reach!r}"
            )


#: The tracker settings of the closed loops (``clean``, ``sweep``, the experiments and the
#: viewer's replays): a wipe that falls behind is tracked again from up to 8 postures.
CLOSED_LOOP_TRACKING = TrackerConfig(retry_postures=8)


class ClipReport(NamedTuple):
    """How much of the path was moved into the reach band.

    Attributes:
        n_clipped: number of clipped samples.
        max_distance: largest move [m].
    """

    n_clipped: int
    max_distance: float


class TrackedTrajectory(NamedTuple):
    """A safe joint trajectory and what the tool does along it. M samples at period dt.

    Attributes:
        t: (M,) sample times [s], from 0.
        q: (M, n) joint values [rad]; q[0] is the configuration the motion starts from.
        dt: sample period [s].
        wipe_start: index of the first wipe sample; before it, approach and descent.
        wipe_end: index after the last wipe sample; from it, the lift (if the motion stops).
        lift_end: index after the lift and the braking to rest; from it, the motion to
            ``q_end`` (if one was given). Equal to ``wipe_end`` for a motion that does not stop.
        target_positions: (M, 3) commanded tool positions [m] (root frame).
        tool_positions: (M, 3) tool positions reached, forward kinematics of q [m].
        position_errors: (M,) distance between the two [m].
        axis_errors: (M,) angle of the tool z axis from straight down [rad].
        yaw_errors: (M,) tool yaw error [rad] where the path gives yaw, else zeros.
        normal_forces: (M,) spring-model contact force f_n [N].
        clip: how much of the path was clipped into reach.
        safety: margins from the safety check.
        tick_seconds: (M,) wall time of the QP steps of each sample [s]; 0 in the
            joint-space approach.
        retries: how many other approach postures were tried (0: the first did not
            miss by more than ``TrackerConfig.retry_error``).
    """

    t: FloatArray
    q: FloatArray
    dt: float
    wipe_start: int
    wipe_end: int
    lift_end: int
    target_positions: FloatArray
    tool_positions: FloatArray
    position_errors: FloatArray
    axis_errors: FloatArray
    yaw_errors: FloatArray
    normal_forces: FloatArray
    clip: ClipReport
    safety: SafetyReport
    tick_seconds: FloatArray
    retries: int = 0

    @property
    def wipe(self) -> slice:
        """The samples of the wipe itself, for metrics."""
        return slice(self.wipe_start, self.wipe_end)

    @property
    def lift(self) -> slice:
        """The lift off the wipe's last sample and the braking to rest."""
        return slice(self.wipe_end, self.lift_end)

    @property
    def on_table(self) -> slice:
        """The wipe and the lift: every sample after the descent that may touch the table,
        what the cleaning physics and the pushes execute."""
        return slice(self.wipe_start, self.lift_end)


def minimum_jerk(q_from: FloatArray, q_to: FloatArray, robot: RobotModel, dt: float) -> FloatArray:
    """Joint-space minimum-jerk motion at rest at both ends, inside the rate limits.

    The duration T is the smallest multiple of dt with peak velocity 1.875 |dq| / T
    <= v_max and peak acceleration 5.774 |dq| / T^2 <= a_max on every joint (the
    peaks of s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5), with 10 % slack for the
    sampling.

    Returns:
        (K, n) samples from q_from to q_to inclusive, K >= 2.
    """
    delta = np.abs(q_to - q_from)
    duration = max(
        float(np.max(1.875 * delta / robot.limits.velocity)),
        float(np.max(np.sqrt(5.7735 * delta / robot.limits.acceleration))),
        dt,
    )
    steps = max(2, math.ceil(1.1 * duration / dt))
    tau = np.linspace(0.0, 1.0, steps + 1)[:, None]
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    return np.asarray(q_from + s * (q_to - q_from), dtype=float)


def seeded_postures(robot: RobotModel, count: int, seed: int = 0) -> tuple[FloatArray, ...]:
    """``count`` fixed postures for :class:`TrajectoryTracker`'s retries: uniform in the
    middle 70 % of every joint's range, drawn with ``seed``, keeping those that meet the
    robot's joint inequalities (at most 100 draws a posture)."""
    rng = np.random.default_rng(seed)
    lo, hi = robot.limits.lower, robot.limits.upper
    rows = robot.joint_inequalities
    postures: list[FloatArray] = []
    for _ in range(100 * count):
        if len(postures) == count:
            break
        q = lo + rng.uniform(0.15, 0.85, robot.nq) * (hi - lo)
        if (rows.A @ q <= rows.b).all():
            postures.append(q)
    return tuple(postures)


class TrajectoryTracker:
    """Tracks table paths for one robot with a reused placo solver.

    Args:
        robot: the robot model.
        contact: the tool's spring model and force bounds.
        config: solver and safety settings.
    """

    def __init__(
        self, robot: RobotModel, contact: SpongeContact | None = None, config: TrackerConfig | None = None
    ) -> None:
        self.robot = robot
        self.contact = contact or SpongeContact()
        self.config = config or TrackerConfig()
        cfg = self.config
        self._placer = ToolPlacer(robot, PlacementConfig(max_iterations=100))
        self._placo = robot.make_placo_robot()
        lo, hi = robot.limits.lower + cfg.limit_margin, robot.limits.upper - cfg.limit_margin
        for name, low, high in zip(robot.joint_names, lo, hi, strict=True):
            self._placo.set_joint_limits(name, float(low), float(high))
        self._lo, self._hi = lo, hi
        self._columns = placo_joint_columns(robot, self._placo)
        self._joints = placo_joint_slice(robot, self._placo)  # the same columns, as a slice if it can
        solver = placo.KinematicsSolver(self._placo)
        solver.mask_fbase(True)
        solver.enable_joint_limits(True)
        solver.enable_velocity_limits(True)
        self._position = solver.add_position_task(robot.tool_frame, np.zeros(3))
        self._position.configure("tool_position", "soft", 1.0)
        self._orientation = solver.add_orientation_task(robot.tool_frame, np.eye(3))
        # 0.1: when both cannot be met, 1 mm of position weighs like 3 mrad of tilt
        self._orientation.configure("tool_orientation", "soft", 0.1)
        self._posture = solver.add_joints_task()
        self._posture.configure("posture", "soft", cfg.posture_weight)
        solver.add_regularization_task(cfg.regularization)
        self._inequalities = add_joint_inequalities(solver, robot, self._placo)
        n = robot.nq
        box_rows = np.vstack([np.eye(n), -np.eye(n)])
        self._box = solver.add_joint_space_half_spaces_constraint(
            to_placo_rows(robot, self._placo, box_rows), np.zeros(2 * n)
        )
        self._box.configure("rate_box", "hard", 1.0)
        self._force_rows = np.zeros((2, len(self._placo.state.q)))
        self._force = solver.add_joint_space_half_spaces_constraint(self._force_rows, np.zeros(2))
        self._force.configure("contact_force_band", "hard", 1.0)
        self._clearance = TableClearanceRows.add_to(solver, robot, self._placo)
        self._solver = solver
        self._retry_postures = seeded_postures(robot, cfg.retry_postures)

    # --- input checks ------------------------------------------------------------

    def _checked_path(self, path: ArrayLike) -> tuple[FloatArray, FloatArray | None, ClipReport]:
        try:
            raw = np.asarray(path)
            if raw.dtype.kind not in "biuf":  # complex, text, ragged lists
                raise TypeError(f"dtype {raw.dtype}")
            arr = np.asarray(raw, dtype=float)
        except (TypeError, ValueError) as exc:
            raise TrajectoryInputError(
                f"a table path must be an (N, 2) or (N, 3) array of real numbers; got {exc}"
            ) from exc
        if arr.ndim != 2 or arr.shape[1] not in (2, 3):
            raise TrajectoryInputError(
                f"a table path must have shape (N, 2) [m] or (N, 3) [m, m, rad]; got {arr.shape}"
            )
        if arr.shape[0] < 2:
            raise TrajectoryInputError(f"a table path needs at least 2 samples; got {arr.shape[0]}")
        if not np.isfinite(arr).all():
            raise TrajectoryInputError(
                "the table path has non-finite values at samples "
                f"{np.flatnonzero(~np.isfinite(arr).all(axis=1))[:5].tolist()}"
            )
        ws = self.robot.workspace
        xy = arr[:, :2]
        clipped = np.column_stack([np.clip(xy[:, 0], *ws.reach_x), np.clip(xy[:, 1], *ws.reach_y)])
        moved = np.linalg.norm(clipped - xy, axis=1)
        report = ClipReport(int(np.count_nonzero(moved > 0)), float(moved.max()))
        if report.n_clipped:
            message = (
                f"{report.n_clipped} of {len(xy)} path samples lie outside the reach band of "
                f"{self.robot.name} (x in {ws.reach_x}, y in {ws.reach_y}) by up to "
                f"{report.max_distance:.3f} m"
            )
            if self.config.out_of_reach == "refuse":
                raise OutOfReachError(message + "; pass out_of_reach='clip' to clip them into the band")
            warnings.warn(message + "; clipped into the band", stacklevel=3)
        yaw = arr[:, 2].copy() if arr.shape[1] == 3 else None
        return clipped, yaw, report

    def _checked_height(self, table_height: float) -> float:
        h = _real_number(table_height, "the table height [m]")
        heights = self.robot.workspace.heights
        lo, hi = min(heights) - self.config.height_margin, max(heights) + self.config.height_margin
        if not (math.isfinite(h) and lo <= h <= hi):
            raise OutOfReachError(
                f"table height {table_height} m is outside what {self.robot.name} reaches "
                f"([{lo:.3f}, {hi:.3f}] m)"
            )
        return h

    @staticmethod
    def _checked_dt(n: int, duration: float | None, dt: float | None) -> float:
        if (duration is None) == (dt is None):
            raise TrajectoryInputError("give exactly one of duration [s] or dt [s]")
        if dt is not None:
            step = _real_number(dt, "dt [s]")
        else:
            step = _real_number(duration, "duration [s]") / (n - 1)
        if not (math.isfinite(step) and 1e-4 <= step <= 1.0):
            raise TrajectoryInputError(f"the sample period must be in [1e-4, 1] s; got {step} s")
        return step

    # --- tracking ----------------------------------------------------------------

    def track(
        self,
        path: ArrayLike,
        table_height: float,
        *,
        duration: float | None = None,
        dt: float | None = None,
        q_start: ArrayLike | None = None,
        stop: bool = True,
        q_end: ArrayLike | None = None,
    ) -> TrackedTrajectory:
        """Track a table path from the current configuration.

        Args:
            path: (N, 2) table points (x, y) [m] in the root frame, or (N, 3) with the
                tool yaw [rad] (angle of the tool x axis from the root x axis).
            table_height: h_t, the table plane z [m].
            duration: time of the wipe from its first to its last sample [s]; or
            dt: the sample period [s].
            q_start: (n,) the robot's configuration now [rad], inside the limits;
                default the neutral configuration.
            stop: lift the tool off the last sample and brake to rest (module docstring);
                False ends the motion at the last wipe sample, in motion (the demo
                recorder's demonstrations, as the shipped data sets were made).
            q_end: (n,) a configuration to go to at rest after the lift [rad]; needs ``stop``.

        Returns:
            the safe joint trajectory at period dt: approach, descent, the wipe, then the lift
            and the motion to ``q_end``.

        Raises:
            TrajectoryInputError: bad shape, non-finite values, fewer than 2 samples, bad timing.
            OutOfReachError: a table height out of reach, or points out of reach with ``refuse``.
            TrackingError: the QP became infeasible; carries the tick and the last safe q.
            UnsafeCommandError: the result failed the safety check (never returned), or the
                motion to ``q_end`` would bring the tool down toward the table.
        """
        robot, cfg = self.robot, self.config
        xy, yaw, clip = self._checked_path(path)
        h = self._checked_height(table_height)
        step = self._checked_dt(len(xy), duration, dt)
        q0 = robot.check_q(robot.neutral() if q_start is None else q_start, name="q_start")
        if q_end is not None and not stop:
            raise TrajectoryInputError("q_end needs stop=True: the motion goes there from rest")
        end = None if q_end is None else robot.check_q(q_end, name="q_end")
        ending = _Ending(stop, end)
        z_contact = self.contact.target_height(h)
        first = np.array([xy[0, 0], xy[0, 1], z_contact])
        above = first + np.array([0.0, 0.0, cfg.approach_height])
        yaw0 = None if yaw is None else float(yaw[0])
        first_approach = self._approach(q0, q0, above, yaw0, step, h)
        best: TrackedTrajectory | None = None
        failure: TrackingError | UnsafeCommandError | None = None
        worst = math.inf
        try:
            best = self._track_after(first_approach, first, above, xy, yaw, h, step, clip, ending)
            worst = self._settled_error(best)
        except (TrackingError, UnsafeCommandError) as exc:
            if not self._retry_postures:
                raise
            failure = exc  # the QP failed or the check refused: the seeded postures may not
        retries = 0
        for seed in self._retry_postures:
            if best is not None and worst <= cfg.retry_error:
                break
            retries += 1
            try:  # a retry that fails leaves the first result as it is
                approach = self._approach(q0, seed, above, yaw0, step, h)
                lowest = min(robot.tool_pose(q)[2, 3] for q in approach)
                if lowest < above[2] - 1e-3:  # it would swing the tool down toward the table
                    continue
                candidate = self._track_after(approach, first, above, xy, yaw, h, step, clip, ending)
            except (TrackingError, UnsafeCommandError, RuntimeError):
                continue
            error = self._settled_error(candidate)
            if error < worst:
                best, worst = candidate, error
        if best is None:
            assert failure is not None
            raise failure
        return best._replace(retries=retries)

    def _settled_error(self, tracked: TrackedTrajectory) -> float:
        """The largest tool position error of the wipe after its first ``retry_after`` seconds [m]."""
        start = tracked.wipe_start + math.ceil(self.config.retry_after / tracked.dt - 1e-9)
        errors = tracked.position_errors[start : tracked.wipe_end]
        return float(errors.max()) if len(errors) else 0.0

    def _approach(
        self,
        q0: FloatArray,
        placement_start: FloatArray,
        above: FloatArray,
        yaw: float | None,
        step: float,
        table_height: float,
    ) -> FloatArray:
        """The minimum-jerk joint motion from ``q0`` to the tool at ``above``, placed by
        IK started from ``placement_start`` with the clearance frames kept off the table."""
        q_above = self._placer.place(above, yaw=yaw, q_start=placement_start, table_height=table_height).q
        return minimum_jerk(q0, np.clip(q_above, self._lo, self._hi), self.robot, step)

    def _track_after(
        self,
        approach: FloatArray,
        first: FloatArray,
        above: FloatArray,
        xy: FloatArray,
        yaw: FloatArray | None,
        h: float,
        step: float,
        clip: ClipReport,
        ending: _Ending,
    ) -> TrackedTrajectory:
        """The descent from ``above`` (where ``approach`` ends) to ``first``, the first
        sample at the contact height, the wipe, and the ending, checked and reported."""
        robot, cfg = self.robot, self.config
        q0 = approach[0]
        z_contact = first[2]
        n_descent = max(2, math.ceil(cfg.approach_height / (cfg.descent_speed * step)))
        s = np.linspace(0.0, 1.0, n_descent + 1)[1:, None]
        s = 10 * s**3 - 15 * s**4 + 6 * s**5
        descent = above + s * (first - above)
        last = np.array([xy[-1, 0], xy[-1, 1], z_contact])
        lift = last + s * np.array([0.0, 0.0, cfg.approach_height]) if ending.stop else np.zeros((0, 3))
        targets = np.vstack([descent, np.column_stack([xy, np.full(len(xy), z_contact)]), lift])
        yaws = None
        if yaw is not None:  # the descent keeps the first yaw, the lift the last
            yaws = np.concatenate([np.full(n_descent, yaw[0]), yaw, np.full(len(lift), yaw[-1])])
        wipe_start = len(approach) + n_descent
        wipe_end = wipe_start + len(xy)

        q_tracked, ticks = self._track_points(
            approach, targets, yaws, h, step, n_descent, n_descent + len(xy), settle=ending.stop
        )
        n_settle = len(q_tracked) - len(targets)  # the samples that brake to rest at the top
        targets = np.vstack([targets, np.repeat(targets[-1:], n_settle, axis=0)])
        if yaws is not None:
            yaws = np.concatenate([yaws, np.full(n_settle, yaws[-1])])
        lift_end = len(approach) + len(q_tracked)
        q_all = np.vstack([approach, q_tracked])
        if ending.q_end is not None:
            q_all = np.vstack([q_all, minimum_jerk(q_all[-1], ending.q_end, robot, step)[1:]])
        safety = check_joint_trajectory(robot, q_all, step, q0, end_at_rest=ending.stop)
        safety = safety._replace(min_table_clearance=check_table_clearance(robot, q_all, h))
        report = self._report(q_all, targets, yaws, h, step, (wipe_start, wipe_end, lift_end), clip, safety)
        homeward = report.tool_positions[lift_end:, 2]
        if len(homeward):
            lowest = int(np.argmin(homeward))
            if homeward[lowest] < targets[-1, 2] - RETURN_DIP:
                raise UnsafeCommandError(
                    f"{robot.name}: the motion to q_end takes the tool down to "
                    f"{homeward[lowest] - h:.3f} m above the table at sample {lift_end + lowest}, "
                    f"below the lift's {targets[-1, 2] - h:.3f} m; give a q_end with the tool higher"
                )
        # the band holds per QP step through the Jacobian; what the rows linearise is checked
        # on the motion itself: a tool pressed past force_max is refused, never returned
        peak = int(np.argmax(report.normal_forces))
        if report.normal_forces[peak] > self.contact.force_max + FORCE_TOLERANCE:
            raise UnsafeCommandError(
                f"{robot.name}: sample {peak} ({_phase(peak, wipe_start, wipe_end)}) "
                f"presses the tool {report.normal_forces[peak]:.2f} N into the table, over the "
                f"{self.contact.force_max:g} N bound; track the path at a shorter sample period "
                "or a smoother path, or start with the tool above the table"
            )
        tick_seconds = np.concatenate([np.zeros(len(approach)), ticks, np.zeros(len(q_all) - lift_end)])
        return report._replace(tick_seconds=tick_seconds)

    def _track_points(
        self,
        approach: FloatArray,
        targets: FloatArray,
        yaws: FloatArray | None,
        table_height: float,
        dt: float,
        n_descent: int,
        n_band_end: int,
        settle: bool = False,
    ) -> tuple[FloatArray, FloatArray]:
        """QP tracking of (K, 3) targets after the approach.

        The force band is whole on targets n_descent to n_band_end - 1 (the wipe); before
        and after, only its bound on the largest force is on. With ``settle`` the last target
        is held after them until the arm can stop at once: no joint's step is more than
        a_max dt^2 (at most :data:`SETTLE_TIME`).

        Returns:
            (K', n) joint values [rad] and (K',) wall time of each sample's QP steps [s];
            K' = K, or K plus the samples that brought the arm to rest.

        Raises:
            TrackingError: a QP step failed, or the arm did not come to rest.
        """
        robot, cfg = self.robot, self.config
        v_step = robot.limits.velocity * dt
        a_step = robot.limits.acceleration * dt**2
        q_prev, q_prev2 = approach[-1], approach[-2]
        robot.set_placo_q(self._placo, q_prev)
        self._posture.set_joints(dict(zip(robot.joint_names, map(float, approach[0]), strict=True)))
        self._solver.dt = dt
        z_lo, z_hi = self.contact.height_band(table_height)
        rows = robot.joint_inequalities
        row_capacity = np.abs(rows.A) @ a_step
        v_step2, a_step2 = np.concatenate([v_step, v_step]), np.concatenate([a_step, a_step])
        bounds = np.concatenate([self._hi, -self._lo])  # [I; -I] q <= bounds
        cos_tolerance = math.cos(cfg.orientation_tolerance)
        tolerance_sq = cfg.position_tolerance**2
        n_hold = math.ceil(SETTLE_TIME / dt) if settle else 0
        out = np.empty((len(targets) + n_hold, robot.nq))
        ticks = np.empty(len(targets) + n_hold)
        # per-sample buffers, written in place: a tick's vectors are short, and numpy's
        # per-call cost is then mostly the new arrays
        n = robot.nq
        signed_q, step_cap, box_b = np.empty(2 * n), np.empty(2 * n), np.empty(2 * n)
        row_b = np.empty(len(rows.b))
        at_rest = False
        for k in range(len(targets) + n_hold):
            if k >= len(targets) and at_rest:
                return out[:k], ticks[:k]
            target = targets[min(k, len(targets) - 1)]
            tick_start = time.perf_counter()
            # the whole step of this sample: velocity and acceleration at the commanded
            # rate, and slow enough to stop before a joint limit (braking_step)
            # rows [I; -I]: up and down at once, (2 n,) vectors
            np.subtract(q_prev, q_prev2, out=step_cap[:n])  # the drift, then its cap
            np.negative(step_cap[:n], out=step_cap[n:])
            step_cap += a_step2
            np.minimum(v_step2, step_cap, out=step_cap)
            signed_q[:n] = q_prev
            np.negative(q_prev, out=signed_q[n:])
            np.subtract(bounds, signed_q, out=box_b)  # the distance to each limit
            braking_step(box_b, a_step2, out=box_b)
            np.minimum(step_cap, box_b, out=box_b)
            box_b += signed_q
            self._box.b = box_b
            if self._inequalities is not None:
                # the same braking rule on each row r = a . q of A q <= b, whose rate can
                # change by at most sum |a_i| A_i per sample
                r_prev = rows.A @ q_prev
                np.subtract(rows.b, r_prev, out=row_b)
                braking_step(row_b, row_capacity, out=row_b)
                row_b += r_prev
                np.minimum(rows.b, row_b, out=row_b)
                self._inequalities.b = row_b
            if self._clearance is not None:
                self._clearance.update(table_height, a_step)
            self._position.target_world = target
            tx, ty, tz = float(target[0]), float(target[1]), float(target[2])
            z_top = z_hi if n_descent <= k < n_band_end else math.inf
            R_fixed = None if yaws is None else yaw_rotation(float(yaws[min(k, len(yaws) - 1)]))
            T = self._placo.get_T_world_frame(robot.tool_frame)
            for _ in range(cfg.iterations_per_sample):
                self._orientation.R_world_frame = (
                    tilt_target(T[:3, :3], TOOL_DOWN) if R_fixed is None else R_fixed
                )
                self._set_force_band(float(T[2, 3]), z_lo, z_top, a_step)
                try:
                    self._solve_lifting_if_needed(float(T[2, 3]), z_lo, z_top, a_step)
                except RuntimeError as exc:
                    raise TrackingError(
                        f"{robot.name}: the tracking QP failed at sample {k} ({exc}); the motion stops "
                        "at the last safe configuration (TrackingError.q_safe)",
                        tick=len(approach) + k,
                        q_safe=q_prev.copy(),
                    ) from exc
                self._placo.update_kinematics()
                T = self._placo.get_T_world_frame(robot.tool_frame)
                x, y, z = float(T[0, 3]), float(T[1, 3]), float(T[2, 3])
                if (
                    z_lo <= z <= z_top
                    and (x - tx) ** 2 + (y - ty) ** 2 + (z - tz) ** 2 < tolerance_sq
                    and -T[2, 2] > cos_tolerance
                ):
                    break
            q = self._placo.state.q[self._columns]
            out[k] = q
            ticks[k] = time.perf_counter() - tick_start
            if settle and k >= len(targets) - 1:  # holding the last target: can it stop now?
                at_rest = bool(np.all(np.abs(q - q_prev) <= SETTLE_FRACTION * a_step))
            q_prev2, q_prev = q_prev, q
        if settle and not at_rest:
            raise TrackingError(
                f"{robot.name}: the arm did not come to rest within {SETTLE_TIME:g} s after the lift; "
                "the motion stops at the last safe configuration (TrackingError.q_safe)",
                tick=len(approach) + len(out) - 1,
                q_safe=q_prev.copy(),
            )
        return out, ticks

    def _solve_lifting_if_needed(self, z: float, z_lo: float, z_top: float, a_step: FloatArray) -> None:
        """One QP step; if it is infeasible, once more with the band's upper bound dropped.

        The joints' acceleration bounds can make a moving arm keep moving, and then the
        band (the contact force's bounds) and the box can leave no common step. Lifting
        the sponge only lowers the force, so the second try may let the tool rise above
        the band for the step; its lower bound (the largest force) stays.

        If that is infeasible too while clearance rows are on, the step is solved once
        more without them (the clearance check after the motion has the last word).

        Raises:
            RuntimeError: every try was infeasible.
        """
        try:
            self._solver.solve(True)
            return
        except RuntimeError as exc:
            infeasible = exc
        relaxations: list[Callable[[], None]] = []  # built only here: most steps are feasible
        if not math.isinf(z_top):
            relaxations.append(lambda: self._set_force_band(z, z_lo, math.inf, a_step))
        if self._clearance is not None and self._clearance.active:
            # the clearance check after the motion refuses it if a frame then came too low
            relaxations.append(self._clearance.release)
        if not relaxations:
            raise infeasible
        for k, relax in enumerate(relaxations):  # each try keeps the relaxations before it
            relax()
            try:
                self._solver.solve(True)
                return
            except RuntimeError:
                if k == len(relaxations) - 1:
                    raise

    def _set_force_band(self, z: float, z_lo: float, z_hi: float, a_step: FloatArray) -> None:
        """Rows J_z q' <= z_up - z + J_z q and -J_z q' <= -(z_down - z + J_z q) on placo's q.

        z_up and z_down are how far the tool may go this step: toward a bound, no
        farther than it can brake before it (the rate of z changes by at most
        sum |J_z,i| A_i per step); beyond a bound, no farther out, so the step
        dq = 0 always satisfies both rows and the band is entered over several
        samples instead of making the QP infeasible.
        """
        J_z = self._placo.frame_jacobian(self.robot.tool_frame, "local_world_aligned")[2, 6:]
        Jq = float(J_z @ self._placo.state.q[self._joints])
        capacity = float(np.abs(J_z) @ a_step)
        self._force_rows[0, self._joints] = J_z
        self._force_rows[1, self._joints] = -J_z
        self._force.A = self._force_rows
        # an inactive upper bound (z_hi = inf) is a row 1 m away, so the problem keeps its shape
        up = min(z + braking_step_scalar(z_hi - z, capacity), z + 1.0)
        down = z - braking_step_scalar(z - z_lo, capacity)
        z_up, z_down = max(min(z_hi, up), z), min(max(z_lo, down), z)
        self._force.b = np.array([z_up - z + Jq, z - z_down - Jq])

    def _report(
        self,
        q: FloatArray,
        targets: FloatArray,
        yaws: FloatArray | None,
        table_height: float,
        dt: float,
        phases: tuple[int, int, int],
        clip: ClipReport,
        safety: SafetyReport,
    ) -> TrackedTrajectory:
        """The result of joints ``q`` (M, n); ``targets`` (K, 3) and ``yaws`` are the QP's, and
        end at the lift's end, ``phases`` = (wipe_start, wipe_end, lift_end). The joint-space
        motions (the approach, the motion home) have their own tool positions as targets."""
        wipe_start, wipe_end, lift_end = phases
        poses = np.array([self.robot.tool_pose(qk) for qk in q])
        tool = poses[:, :3, 3]
        commanded = tool.copy()
        commanded[lift_end - len(targets) : lift_end] = targets
        axis_errors = np.arccos(np.clip(-poses[:, 2, 2], -1.0, 1.0))
        yaw_errors = np.zeros(len(q))
        if yaws is not None:
            achieved = np.arctan2(poses[:, 1, 0], poses[:, 0, 0])
            tracked = slice(lift_end - len(yaws), lift_end)
            yaw_errors[tracked] = np.abs(np.angle(np.exp(1j * (achieved[tracked] - yaws))))
        return TrackedTrajectory(
            t=np.arange(len(q), dtype=float) * dt,
            q=q,
            dt=dt,
            wipe_start=wipe_start,
            wipe_end=wipe_end,
            lift_end=lift_end,
            target_positions=commanded,
            tool_positions=tool,
            position_errors=np.linalg.norm(tool - commanded, axis=1),
            axis_errors=axis_errors,
            yaw_errors=yaw_errors,
            normal_forces=self.contact.normal_force(table_height, tool[:, 2]),
            clip=clip,
            safety=safety,
            tick_seconds=np.zeros(len(q)),
        )
