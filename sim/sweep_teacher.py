r"""The sweeping teacher of paper 2: a TP-DMP fit on four scripted "kinesthetic" sweeps.

Paper 2 (III-A 1, IV-A) collects its Deep-DMP data with an already trained
TP-DMP. That TP-DMP learned from four kinesthetic demonstrations on the KUKA,
with the trash's fiducial-marker position as its task parameter, and it
generates motions of 480 samples: the clock s, the forcing terms F of the x, y
and yaw DMPs, and (with the camera image) the task parameters. This module is
that teacher.

**The scripted demonstrations.** Each of the four sweeps is one brush pose path
(x [m], y [m], yaw [rad]) of ``n_samples`` samples over ``tau`` seconds, from the
fixed home pose H to the fixed goal pose G (the brush at the dustpan's lip):

1. approach (t / tau in [0, 0.35]): minimum-jerk from H to the point B behind the
   object, turning the blade to face the push direction d;
2. push ([0.35, 0.88]): minimum-jerk along d from B to G, so the blade carries the
   object along d into the pan;
3. square up ([0.88, 1]): the blade turns on the spot back to G's yaw (pushing nothing).

With o the object's centre, d = (G_xy - o) / |G_xy - o| and B = o - c d, for the
clearance c (larger than any object's reach from its centre). The blade's normal is
its x axis, yaw = atan2(d_y, d_x) during the push. A person's hand is not a script:
every demonstration carries a smooth tremor (a few low-frequency sines) of
``jitter`` metres and ``yaw_jitter`` radians that vanishes at H and G.

**The TP-DMP** (paper 2, II-B; :class:`~tableclean.learning.tp_dmp.TpDmp`). Its task
parameters T are the marker centre (x, y) on the table, in metres in the robot's
base frame, as paper 2's Alvar tracker gives them (a metric pose from the Kinect's
depth); the marker's pixel in the 200 x 200 image is stored beside them as
``SweepDemo.object_px``. The GMM over (s, T, F) is fit by EM to the forcing targets
of the four demonstrations (paper 2, II-A); for a new T, GMR gives F(s, T) and the
DMP of paper 2, eqs. 1-2, rolls it out from H to G:

    tau ds/dt = -alpha_s s                                           (1)
    tau dv/dt = k (g - x) - d v - k (g - x0) s + s k F(s, T)
    tau dx/dt = v                                                    (2)

H, G, tau and the DMP constants are the same for every motion (they are in
``SweepTeacherConfig`` and in the data set's settings), so F alone carries what
differs between two motions, which is what the Deep-DMP learns from the image.

Accuracy (measured when written). The TP-DMP reproduces its four demonstrations
to 5 mm in (x, y) and 0.11 rad in yaw at worst; for 100 random training-region
objects it follows the script (without tremor) to 5 mm and 0.08 rad at worst,
0.04 rad on average. The yaw error is GMR's: within a component the conditional
mean is affine in T, and the push yaw atan2(G - o) is not. Its generated sweeps
put the object into the dustpan for 200 of 200 training-region starts and for
200 of 200 extrapolation starts of ``random_sweep_scene(region="test")``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tableclean.errors import SimulationError
from tableclean.learning.demo_dataset import SWEEP_SAMPLES
from tableclean.learning.dmp import DmpConfig, clock, rollout
from tableclean.learning.tp_dmp import TpDmp, TpDmpConfig
from tableclean.sim.cleaning_physics import BrushConfig, BrushPath, SweepResult, sweep
from tableclean.sim.scene import FiducialMarker, SweepScene, TrashObject
from tableclean.sim.scene_generators import DEFAULT_DUSTPAN, SWEEP_TRAINING_REGION
from tableclean.sim.sweep_rendering import marker_centre

FloatArray = NDArray[np.float64]
Pose = tuple[float, float, float]

#: Duration of a motion [s]: 480 samples at 50 Hz; the push then peaks near 0.17 m/s.
SWEEP_DURATION = (SWEEP_SAMPLES - 1) / 50.0
#: The four demonstrated object starts [m]: the corners of the training region, so that
#: every training start lies between demonstrations (GMR interpolates, never extrapolates).
DEMO_OBJECT_STARTS: tuple[tuple[float, float], ...] = tuple(
    (x, y) for x in SWEEP_TRAINING_REGION[0] for y in SWEEP_TRAINING_REGION[1]
)


@dataclass(frozen=True)
class SweepTeacherConfig:
    """The scripted demonstrations and the TP-DMP fit on them.

    Attributes:
        home: (x [m], y [m], yaw [rad]) brush pose every motion starts from: behind the
            training region (y = -0.25, 8 cm behind its nearest object's rear), the
            blade facing +y, toward the dustpan.
        goal: pose every motion ends at: the brush 3 cm past the dustpan's lip (y = 0.24)
            on its centre line x = 0.55, so that a pushed object's centre (2-3.5 cm ahead
            of the blade) ends 5-6.5 cm inside the 12 cm deep pan; blade facing +y.
        clearance: c, distance from the object's centre back to the push start B [m];
            7 cm: an object's farthest point (half-diagonal of a 7 cm box, 5 cm) plus 2 cm.
        approach_end: t / tau at which the brush reaches B; 0.35, the short move behind the
            object takes a third of the motion, as a careful demonstrator's does.
        push_end: t / tau at which it reaches G; 0.88 leaves the push half the motion (its
            peak speed near 0.17 m/s) and the last 12 % to square the blade up.
        jitter: amplitude of the demonstrator's hand tremor [m]; 2 mm.
        yaw_jitter: amplitude of its blade tremor [rad]; 0.02 rad (1.1 deg).
        demo_starts: the object centres of the demonstrations [m].
        demo_object: the object swept in the demonstrations (its position is replaced).
        n_samples: samples per motion.
        tau: duration of a motion [s].
        seed: seed of the tremor.
        tp_dmp: the TP-DMP settings (GMM components, EM iterations, DMP constants).
    """

    home: Pose = (0.55, -0.25, math.pi / 2)
    goal: Pose = (0.55, 0.27, math.pi / 2)
    clearance: float = 0.07
    approach_end: float = 0.35
    push_end: float = 0.88
    jitter: float = 0.002
    yaw_jitter: float = 0.02
    demo_starts: tuple[tuple[float, float], ...] = DEMO_OBJECT_STARTS
    demo_object: TrashObject = field(
        default_factory=lambda: TrashObject("disc", (0.055, 0.055), (0.55, -0.05), (200, 30, 30))
    )
    n_samples: int = SWEEP_SAMPLES
    tau: float = SWEEP_DURATION
    seed: int = 0
    tp_dmp: TpDmpConfig = field(default_factory=TpDmpConfig)

    def __post_init__(self) -> None:
        for name in ("home", "goal"):
            pose = np.asarray(getattr(self, name), dtype=float)
            if pose.shape != (3,) or not np.isfinite(pose).all():
                raise SimulationError(f"SweepTeacherConfig.{name} must be a finite (x, y, yaw), got {pose}")
        if not 0.0 < self.approach_end < self.push_end < 1.0:
            raise SimulationError(
                "SweepTeacherConfig needs 0 < approach_end < push_end < 1, got "
                f"{self.approach_end}, {self.push_end}"
            )
        for name in ("clearance", "jitter", "yaw_jitter", "tau"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise SimulationError(f"SweepTeacherConfig.{name} must be finite and >= 0, got {value!r}")
        if self.tau <= 0 or self.clearance <= 0:
            raise SimulationError("SweepTeacherConfig.tau and clearance must be > 0")
        if isinstance(self.n_samples, bool) or not isinstance(self.n_samples, int) or self.n_samples < 10:
            raise SimulationError(
                f"SweepTeacherConfig.n_samples must be an integer >= 10, got {self.n_samples!r}"
            )
        starts = np.asarray(self.demo_starts, dtype=float)
        if starts.ndim != 2 or starts.shape[1] != 2 or len(starts) < 2 or not np.isfinite(starts).all():
            raise SimulationError(
                f"SweepTeacherConfig.demo_starts must be >= 2 finite (x, y) [m], got {self.demo_starts!r}"
            )

    @property
    def dt(self) -> float:
        """Sample period [s]."""
        return self.tau / (self.n_samples - 1)

    def to_dict(self) -> dict[str, Any]:
        """The settings a Deep-DMP needs to roll the forcing terms out, as plain JSON values."""
        dmp = self.tp_dmp.dmp
        return {
            "home_pose": list(self.home),
            "goal_pose": list(self.goal),
            "tau_s": self.tau,
            "dt_s": self.dt,
            "n_samples": self.n_samples,
            "dofs": ["x", "y", "yaw"],
            "dmp": {"stiffness": dmp.stiffness, "damping": dmp.damping, "s_end": dmp.s_end},
            "task_parameters": "marker centre (x, y) on the table in the robot base frame [m]",
            "demo_object_starts_m": [list(p) for p in self.demo_starts],
            "clearance_m": self.clearance,
            "phases": {"approach_end": self.approach_end, "push_end": self.push_end},
            "jitter_m": self.jitter,
            "yaw_jitter_rad": self.yaw_jitter,
            "tremor_seed": self.seed,
            "gmm_components": self.tp_dmp.n_components,
            "em_iterations": self.tp_dmp.em_iterations,
        }


class SweepDemonstration(NamedTuple):
    """One scripted kinesthetic sweep.

    Attributes:
        scene: the scene it was shown in.
        task_parameters: (2,) marker centre (x, y) [m].
        poses: (N, 3) brush poses (x [m], y [m], yaw [rad]).
    """

    scene: SweepScene
    task_parameters: FloatArray
    poses: FloatArray


class SweepMotion(NamedTuple):
    """A motion the TP-DMP generates (paper 2, III-A 1: 480 samples).

    Attributes:
        t: (N,) sample times [s], from 0.
        clock: (N,) DMP clock s, from 1 down to s_end (paper 2 eq. 1).
        forcing_terms: (N, 3) F(s, T) of the x, y and yaw DMPs [m, m, rad].
        poses: (N, 3) the rolled-out brush poses (x [m], y [m], yaw [rad]) (paper 2 eq. 2).
        task_parameters: (2,) the marker centre (x, y) it was generated for [m].
    """

    t: FloatArray
    clock: FloatArray
    forcing_terms: FloatArray
    poses: FloatArray
    task_parameters: FloatArray


def _minimum_jerk(u: FloatArray) -> FloatArray:
    """The minimum-jerk profile 10 u^3 - 15 u^4 + 6 u^5 of u in [0, 1]: at rest at both ends."""
    return u**3 * (10.0 - 15.0 * u + 6.0 * u**2)


def push_direction(object_xy: ArrayLike, goal: Pose) -> FloatArray:
    """(2,) unit vector d from the object's centre toward the goal's (x, y)."""
    delta = np.asarray(goal[:2], dtype=float) - np.asarray(object_xy, dtype=float)
    norm = float(np.hypot(*delta))
    if norm < 1e-6:
        raise SimulationError(f"the object at {np.asarray(object_xy)} m already lies at the sweep goal")
    return delta / norm


def scripted_sweep(
    object_xy: ArrayLike, config: SweepTeacherConfig, rng: np.random.Generator | None = None
) -> FloatArray:
    """The brush poses of one demonstrated sweep for the object at ``object_xy``.

    Args:
        object_xy: (2,) the object's centre (x, y) [m].
        config: home, goal, clearance, phase timing and tremor.
        rng: source of the tremor; None for none (the script itself).

    Returns:
        (n_samples, 3) poses (x [m], y [m], yaw [rad]), at rest at home and at the goal.
    """
    home, goal = np.asarray(config.home, dtype=float), np.asarray(config.goal, dtype=float)
    d = push_direction(object_xy, config.goal)
    behind = np.asarray(object_xy, dtype=float) - config.clearance * d
    push_yaw = home[2] + math.remainder(math.atan2(d[1], d[0]) - home[2], 2 * math.pi)
    b_pose = np.array([behind[0], behind[1], push_yaw])
    g_push = np.array([goal[0], goal[1], push_yaw])
    u = np.linspace(0.0, 1.0, config.n_samples)
    a, p = config.approach_end, config.push_end
    poses = np.empty((config.n_samples, 3))
    phase1, phase2 = u <= a, (u > a) & (u <= p)
    phase3 = u > p
    poses[phase1] = home + _minimum_jerk(u[phase1] / a)[:, None] * (b_pose - home)
    poses[phase2] = b_pose + _minimum_jerk((u[phase2] - a) / (p - a))[:, None] * (g_push - b_pose)
    poses[phase3] = g_push + _minimum_jerk((u[phase3] - p) / (1.0 - p))[:, None] * (goal - g_push)
    if rng is not None:
        poses += _tremor(u, rng, np.array([config.jitter, config.jitter, config.yaw_jitter]))
    return poses


def _tremor(u: FloatArray, rng: np.random.Generator, amplitude: FloatArray) -> FloatArray:
    """(N, 3) smooth tremor: three sines of 1-3 cycles per motion per DoF, zero at both ends.

    The window sin(pi u)^2 brings it to rest at the start and the end (zero value,
    velocity and acceleration there), so a demonstration still starts at home and ends at the goal.
    """
    freqs = rng.uniform(1.0, 3.0, (3, 3))
    phases = rng.uniform(0.0, 2 * np.pi, (3, 3))
    waves = np.sin(2 * np.pi * freqs[None] * u[:, None, None] + phases[None]).sum(axis=1) / math.sqrt(1.5 * 3)
    return np.sin(np.pi * u)[:, None] ** 2 * waves * amplitude


def demonstration_scene(object_xy: ArrayLike, config: SweepTeacherConfig) -> SweepScene:
    """The scene of a demonstration: the demo object at ``object_xy`` with a marker on its centre."""
    x, y = (float(v) for v in np.asarray(object_xy, dtype=float))
    trash = TrashObject(
        config.demo_object.shape, config.demo_object.size, (x, y), config.demo_object.color, 0.0
    )
    return SweepScene(trash=trash, dustpan=DEFAULT_DUSTPAN, marker=FiducialMarker(size=0.025))


def task_parameters(scene: SweepScene) -> FloatArray:
    """(2,) the TP-DMP's task parameters of a scene: its marker centre (x, y) [m] in the base frame.

    Raises:
        SimulationError: the scene's object carries no marker (the teacher tracks the marker).
    """
    if not isinstance(scene, SweepScene):
        raise SimulationError(f"expected a SweepScene, got {type(scene).__name__}")
    if scene.marker is None:
        raise SimulationError(
            "the TP-DMP teacher needs the fiducial marker on the object (paper 2, IV-A); "
            "make the scene with random_sweep_scene(..., with_marker=True)"
        )
    return marker_centre(scene)


class SweepTeacher:
    """The TP-DMP teacher: four scripted sweeps, a GMM over (s, T, F), and GMR + DMP generation.

    Args:
        config: the demonstrations and the TP-DMP; default SweepTeacherConfig().

    Attributes:
        config: the settings.
        demonstrations: the four (by default) scripted sweeps it learned from.
        tp_dmp: the fitted TP-DMP.
    """

    def __init__(self, config: SweepTeacherConfig | None = None) -> None:
        self.config = config or SweepTeacherConfig()
        cfg = self.config
        rng = np.random.default_rng(cfg.seed)
        demos = []
        for start in cfg.demo_starts:
            scene = demonstration_scene(start, cfg)
            demos.append(SweepDemonstration(scene, task_parameters(scene), scripted_sweep(start, cfg, rng)))
        self.demonstrations: tuple[SweepDemonstration, ...] = tuple(demos)
        t = np.arange(cfg.n_samples) * cfg.dt
        self.tp_dmp = TpDmp(cfg.tp_dmp).fit(
            t, np.stack([d.poses for d in demos]), np.stack([d.task_parameters for d in demos])
        )

    @property
    def dmp_config(self) -> DmpConfig:
        """The DMP constants of every motion (paper 2, eqs. 1-2)."""
        return self.config.tp_dmp.dmp

    def motion(self, task_params: ArrayLike) -> SweepMotion:
        """Generate the motion for a marker at ``task_params`` (paper 2, II-B).

        Args:
            task_params: (2,) marker centre (x, y) [m] in the base frame.

        Returns:
            The 480-sample motion: clock, forcing terms and the rolled-out poses.

        Raises:
            SimulationError: task_params is not a finite (2,) array.
        """
        param = np.asarray(task_params, dtype=float)
        if param.shape != (2,) or not np.isfinite(param).all():
            raise SimulationError(f"task_params must be a finite (x, y) [m], got {task_params!r}")
        cfg, dmp = self.config, self.dmp_config
        # TpDmp.rollout without its forcing terms: compute F once, keep it, roll it out.
        s = clock(np.arange(cfg.n_samples) * cfg.dt, cfg.tau, dmp)
        forcing = self.tp_dmp.forcing(param, s)
        roll = rollout(forcing, np.asarray(cfg.home), np.asarray(cfg.goal), cfg.tau, cfg.dt, dmp)
        return SweepMotion(roll.t, roll.s, forcing, roll.x, param)

    def motion_for(self, scene: SweepScene) -> SweepMotion:
        """The motion for a scene, from its marker position; see :meth:`motion`."""
        return self.motion(task_parameters(scene))


@lru_cache(maxsize=1)
def default_teacher() -> SweepTeacher:
    """The teacher with the default settings, fit once per process (deterministic)."""
    return SweepTeacher()


def execute_sweep(scene: SweepScene, poses: ArrayLike, config: BrushConfig | None = None) -> SweepResult:
    """Push the scene's object along brush ``poses`` (N, 3) (x [m], y [m], yaw [rad]), all in contact."""
    return sweep(scene, BrushPath(np.asarray(poses, dtype=float)), config or BrushConfig())
