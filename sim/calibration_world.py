"""The simulated marked table: what ``tableclean calibrate`` sees without a camera image.

It holds the table texture with its ArUco markers, the planar renderer, and the
true robot behind the model (:class:`~tableclean.sim.kinematic_errors.TrueKinematics`).
Images come from the true pose and the true lens; the marker positions come
from paper 1's procedure: the robot's hand is put on each marker (the true
kinematics place the sponge on it) and the model's forward kinematics of the
encoder readings report where it is, errors included.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tableclean.control.tool_placement import ToolPlacer
from tableclean.errors import PlacementError, SimulationError
from tableclean.robots.icub import ICubArmModel
from tableclean.sim.kinematic_errors import KinematicErrors, TrueKinematics
from tableclean.sim.planar_renderer import PlanarRenderer, RenderSettings
from tableclean.sim.table_texture import TableTexture
from tableclean.vision.pinhole_camera import PinholeCamera
from tableclean.vision.table_calibration import MarkerView, TableCalibration, calibrate_table
from tableclean.vision.table_markers import TableMarkers
from tableclean.vision.virtual_camera import VirtualCamera

FloatArray = NDArray[np.float64]
_DEG = np.pi / 180.0
#: How far from a marker's centre the hand may land when touching it [m]: a
#: person guiding the hand does no better than 2 mm; the reading, not the
#: target, is what the measurement uses.
TOUCH_TOLERANCE = 0.002


class MarkerMeasurement(NamedTuple):
    """Marker positions as the robot measures them with its hand.

    Attributes:
        ids: (N,) marker ids.
        positions: (N, 3) the model's forward kinematics of the sponge on each marker [m].
        true_positions: (N, 3) where the markers really are [m].
        q_encoder: (N, n) the encoder readings while touching each marker [rad].
    """

    ids: tuple[int, ...]
    positions: FloatArray
    true_positions: FloatArray
    q_encoder: FloatArray


class CalibrationWorld:
    """A table with ArUco markers in front of an iCub whose kinematics are off.

    Args:
        model: the arm model the software uses (the truth differs by ``errors``).
        table_height: h_t [m].
        errors: the true robot's constant errors; default
            :meth:`KinematicErrors.default_for` the model's arm.
        markers: the marker layout; default a 3 x 2 grid over the arm's reach band.
        camera: the camera the model believes in; the true one adds ``errors``.
        eye: the camera used.
        seed: seed of the table grain.
        settings: colours off the table.
    """

    def __init__(
        self,
        model: ICubArmModel,
        table_height: float,
        *,
        errors: KinematicErrors | None = None,
        markers: TableMarkers | None = None,
        camera: PinholeCamera | None = None,
        eye: str = "right",
        seed: int = 0,
        settings: RenderSettings | None = None,
    ) -> None:
        if not np.isfinite(table_height):
            raise SimulationError(f"table_height must be finite [m]; got {table_height!r}")
        self.model = model
        self.table_height = float(table_height)
        self.errors = errors if errors is not None else KinematicErrors.default_for(model.arm)
        self.markers = markers if markers is not None else TableMarkers.grid(model.workspace)
        self.model_camera = camera or PinholeCamera()
        self.true_camera = self.errors.true_camera(self.model_camera)
        self.eye = eye
        self.truth = TrueKinematics(model, self.errors)
        self.texture = TableTexture.plain(model.workspace, seed=seed).with_markers(self.markers)
        self.renderer = PlanarRenderer(self.texture, self.table_height, settings)
        self._placer: ToolPlacer | None = None

    def capture(self, q_encoder: ArrayLike) -> NDArray[np.uint8]:
        """The true camera image when the encoders read ``q_encoder``: (H, W, 3) uint8 RGB."""
        return self.renderer.render_camera(self.truth.camera_pose(q_encoder, self.eye), self.true_camera)

    def ground_truth_virtual(self) -> NDArray[np.uint8]:
        """The error-free virtual image of the table (eq. 3): (240, 320, 3) uint8 RGB."""
        return self.renderer.render_virtual()

    def measure_markers(self) -> MarkerMeasurement:
        """Put the hand on every marker and read the model's forward kinematics.

        The true joint values q_true place the true sponge on the marker centre
        (a converged palm-down IK: the true robot is the model's chain at the
        true joint values); the encoders read q_true - offsets, and the model
        reports tool_pose(q_encoder).

        Raises:
            PlacementError: a marker lies out of the hand's reach.
        """
        if self._placer is None:
            self._placer = ToolPlacer(self.model)
        positions, truths, readings = [], [], []
        for marker_id, centre in zip(self.markers.ids, self.markers.centres, strict=True):
            target = np.array([centre[0], centre[1], self.table_height])
            placed = self._placer.place(target)
            if placed.position_error > TOUCH_TOLERANCE:
                raise PlacementError(
                    f"the {self.model.name} hand cannot reach marker {marker_id} at "
                    f"{target.round(3).tolist()} m "
                    f"(best {placed.position_error * 1e3:.1f} mm off); move the marker into the reach band "
                    f"x {self.model.workspace.reach_x}, y {self.model.workspace.reach_y} m"
                )
            q_true = placed.q
            q_encoder = self.truth.encoder_q(q_true)
            positions.append(self.model.tool_pose(q_encoder)[:3, 3])
            truths.append(self.truth.tool_pose(q_encoder)[:3, 3])
            readings.append(q_encoder)
        return MarkerMeasurement(self.markers.ids, np.array(positions), np.array(truths), np.array(readings))

    def postures(self, count: int, *, seed: int = 0, spread: float = 1.0) -> FloatArray:
        """Random encoder readings in which the camera looks at the table.

        The torso leans and turns (pitch 0 to 12 deg, roll ±4 deg, yaw ±8 deg,
        times ``spread``), which moves the camera; the arm stays at its neutral
        posture (the arm does not move the camera, and the renderer does not
        draw it).

        Args:
            count: how many postures.
            seed: seed of the draw.
            spread: scale of the torso ranges.

        Returns:
            (count, n) encoder readings [rad], inside the joint limits.
        """
        rng = np.random.default_rng(seed)
        out = np.tile(self.model.neutral(), (count, 1))
        torso_deg = np.column_stack(
            [rng.uniform(0, 12, count), rng.uniform(-4, 4, count), rng.uniform(-8, 8, count)]
        )
        out[:, :3] = torso_deg * spread * _DEG
        return np.asarray(np.clip(out, self.model.limits.lower, self.model.limits.upper))

    def calibrate(self, views: int = 3, *, seed: int = 0, spread: float = 0.5) -> TableCalibration:
        """G (paper 1 eq. 4) as ``tableclean calibrate`` computes it in simulation.

        The hand measures the markers (:meth:`measure_markers`), then G is fitted by
        :func:`~tableclean.vision.table_calibration.calibrate_table` on ``views`` images:
        the neutral posture and ``views - 1`` torso-moved ones (:meth:`postures`).

        Args:
            views: images of the marked table, >= 1.
            seed: seed of the torso postures.
            spread: scale of the torso ranges of :meth:`postures`.
        """
        if views < 1:
            raise SimulationError(f"calibration needs at least one view; got {views}")
        measured = self.measure_markers()
        positions = dict(zip(measured.ids, measured.positions, strict=True))
        postures = self.postures(views - 1, seed=seed, spread=spread)
        shots = [MarkerView(q, self.capture(q)) for q in [self.model.neutral(), *postures]]
        virtual = VirtualCamera(self.model, self.model_camera, self.table_height, eye=self.eye)
        return calibrate_table(virtual, shots, positions)
