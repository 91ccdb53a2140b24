"""The Meshcat viewer: the robot, the table with its dirt, the bodies on it, the paths and the motion.

A :class:`SceneViewer` draws one robot (the iCub arm model or the KUKA LWR4+) and its table:

- the robot as triangle meshes: pinocchio's visual :class:`GeometryModel` of the robot's own
  URDF text (the one :class:`~tableclean.robots.RobotModel` builds its model from), each
  geometry sent as a meshcat ``TriangularMeshGeometry`` (coal's BVH vertices and triangles, or
  the tessellated box, cylinder or sphere), placed by pinocchio's geometry placements. The iCub
  DAE files that hold several geometries do not render in three.js; their triangles do
  (DESIGN.md). Colours are fixed (:data:`ICUB_BODY_RGB`, :data:`ROBOT_ORANGE`) so that a
  screenshot can find the robot;
- the table as a box, with the table's top view as a PNG texture on a 1 mm layer on top: the
  ground truth of the simulator (:meth:`~tableclean.sim.SceneRenderer.table_texture`), one
  texture per state, the initial one and one after every cleaning repetition;
- the lentils as flattened spheres, the sweep's trash as a prism of its outline and the
  dustpan as a tray;
- each step's planned path in blue and executed path in green (the papers' figure colours);
- an animation (``meshcat.animation.Animation``) of the joint trajectory of every step, one
  after the other; the table, lentils and paths switch to each step's state as it starts.

Two modes, both from the same scene:

- **export**: :meth:`SceneViewer.static_html` is meshcat's ``static_html()`` (the scene as
  drawing commands after the embedded three.js viewer), from a scene tree this module keeps
  itself, so no server runs; the file opens in a browser with no network;
- **live**: :meth:`SceneViewer.start_live` serves meshcat's viewer on 127.0.0.1 from a thread
  of this process (no child process can outlive it), on the first free port from the one
  asked; :meth:`SceneViewer.close` stops it. Commands time out instead of blocking, and
  :meth:`SceneViewer.hold` waits for Enter only on a terminal: a headless run never waits.

Several viewers can share one :class:`Canvas` (one scene, one HTML, one animation), side by
side: :func:`write_demo_replay` shows the demo's two cleaning runs and its sweep together.

The runs' records (``CleaningRun``, ``SweepOutcome``) hold the paths but not the joint
trajectory or the table after each repetition, so the replays rebuild them from the record:
:class:`CleaningReplayer` tracks each planned path again with the pipeline's tracker (which is
deterministic) and executes it into a world of the same scene, then checks the executed sponge
path (bit for bit), the ink left and the lentils fallen against the record; :func:`sweep_step`
does the same for a sweep, with the trash pushed one brush segment at a time. A replay that
does not reproduce its record raises :class:`ViewerError` rather than show another run.
"""

from __future__ import annotations

import argparse
import asyncio
import importlib
import math
import re
import socket
import sys
import threading
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any, NamedTuple

import coal
import cv2
import numpy as np
import pinocchio as pin
import umsgpack
import zmq
from numpy.typing import NDArray

from tableclean.errors import ViewerError
from tableclean.robots.icub import SPONGE_THICKNESS, TORSO_JOINTS, ICubArmModel
from tableclean.robots.robot_model import RobotModel
from tableclean.robots.table_workspace import TableWorkspace
from tableclean.sim.cleaning_physics import BrushPath, SpongeConfig, TableWorld, sweep, trash_outline
from tableclean.sim.scene import Dustpan, SweepScene, Table, TableScene, TrashObject
from tableclean.sim.table_texture import TableTexture
from tableclean.vision.atomic_files import check_output_file, write_text_atomic

if TYPE_CHECKING:  # the pipelines import this module to show their runs
    from tableclean.cleaning_pipeline import CleaningPipeline, CleaningRun, Repetition
    from tableclean.sweep_pipeline import SweepOutcome

with warnings.catch_warnings():
    # meshcat imports its server module, which imports zmq.eventloop.ioloop (deprecated in pyzmq 17)
    warnings.simplefilter("ignore", DeprecationWarning)
    import meshcat
    import meshcat.geometry as mg
    from meshcat.animation import Animation


FloatArray = NDArray[np.float64]
ImageU8 = NDArray[np.uint8]
RGB = tuple[float, float, float]

#: The robot's highlight colour (RGB in [0, 1]): the KUKA LWR4+'s orange (its URDF's
#: ``lwr_orange``), also the iCub's cleaning arm. Nothing else in a scene is this saturated
#: orange, so a screenshot finds the robot by it.
ROBOT_ORANGE: RGB = (1.0, 0.5, 0.0)
#: The iCub's covers (RGB in [0, 1]): light grey, as the robot's white shells look lit.
ICUB_BODY_RGB: RGB = (0.82, 0.83, 0.86)
#: The sponge under the iCub's palm (RGB in [0, 1]): kitchen-sponge yellow.
SPONGE_RGB: RGB = (1.0, 0.85, 0.1)
#: Planned path colour (RGB in [0, 1]): blue, as in the papers' figures.
PLANNED_RGB: RGB = (40 / 255, 90 / 255, 230 / 255)
#: Executed path colour (RGB in [0, 1]): green, as in the papers' figures.
EXECUTED_RGB: RGB = (40 / 255, 200 / 255, 60 / 255)
#: The table body below the textured top (RGB in [0, 1]): the edge of a light table.
TABLE_EDGE_RGB: RGB = (0.72, 0.70, 0.66)
#: The first port tried by the live viewer (meshcat's own default web port).
DEFAULT_PORT = 7000
#: Loopback only: the live viewer is for this machine.
LOOPBACK = "127.0.0.1"
#: Root of everything this module draws in the meshcat tree.
ROOT = "tableclean"


@dataclass(frozen=True)
class ViewerConfig:
    """Drawing settings of :class:`SceneViewer`.

    Attributes:
        fps: animation frame rate [frames/s]; 25 follows a wipe (0.12 m/s moves 5 mm a frame)
            with every fourth joint sample of the 100 Hz tracker.
        texture_px: longest side of a table texture [px]; 256 (2 mm per texel on the iCub's
            0.5 m table) keeps a texture near 100 kB in the HTML.
        table_thickness: the table box's thickness [m].
        path_lift: height of the path lines above the table [m]; 3 mm keeps them over the
            texture and under the sponge.
        final_hold: how long the last state stays after the last step [s].
        trash_height: height of the trash prism [m]; the sweep simulation is planar, 2 cm is a
            crumpled paper ball.
        timeout: longest wait for the live server to answer one command [s].
    """

    fps: float = 25.0
    texture_px: int = 256
    table_thickness: float = 0.03
    path_lift: float = 0.003
    final_hold: float = 1.0
    trash_height: float = 0.02
    timeout: float = 10.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.fps) and 1.0 <= self.fps <= 120.0):
            raise ViewerError(f"fps must be in [1, 120] frames/s; got {self.fps!r}")
        if not 16 <= self.texture_px <= 4096:
            raise ViewerError(f"texture_px must be in [16, 4096]; got {self.texture_px!r}")
        for name in ("table_thickness", "path_lift", "trash_height", "timeout"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ViewerError(f"{name} must be finite and > 0; got {value!r}")
        if not (math.isfinite(self.final_hold) and self.final_hold >= 0):
            raise ViewerError(f"final_hold must be >= 0 s; got {self.final_hold!r}")


class TableView(NamedTuple):
    """A state of the table to draw.

    Attributes:
        image: (rows, columns, 3) uint8 RGB top view over the whole table, in the
            :class:`~tableclean.sim.TableTexture` layout: rows along +x from the table's x_min,
            columns along +y from its y_min.
        lentils: (L, 2) centres of the lentils on the table (x, y) [m]; (0, 2) for none.
        lentil_radius: [m].
        lentil_rgb: lentil colour, RGB in [0, 1].
    """

    image: ImageU8
    lentils: FloatArray
    lentil_radius: float = 0.004
    lentil_rgb: RGB = (135 / 255, 85 / 255, 45 / 255)


def _check_view(view: TableView | None, what: str) -> None:
    if view is None:
        return
    image, lentils = view.image, np.asarray(view.lentils)
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ViewerError(f"{what}: the table image must be a (rows, columns, 3) uint8 RGB array")
    if lentils.ndim != 2 or lentils.shape[1] != 2:
        raise ViewerError(f"{what}: lentils must be (L, 2) [m]; got shape {lentils.shape}")


class ReplayStep(NamedTuple):
    """One motion to replay: a cleaning repetition or a sweep.

    Attributes:
        label: what it is, e.g. ``"repetition 2"``.
        q: (T, nq) joint values of the viewer's robot at period ``dt`` [rad].
        dt: sample period of ``q`` [s].
        planned: (N, 2) or (N, 3) the planned tool path (x, y[, yaw]) [m] on the table.
        executed: (M, 2) or (M, 3) the executed tool path [m].
        table_after: the table once the step is done (cleaning); None keeps the table as it was.
        trash: (T, 2) the trash centre at each sample of ``q`` [m] (sweep); None without trash.
    """

    label: str
    q: FloatArray
    dt: float
    planned: FloatArray
    executed: FloatArray
    table_after: TableView | None = None
    trash: FloatArray | None = None


class RobotMesh(NamedTuple):
    """One visual geometry of the robot as triangles.

    Attributes:
        name: the geometry's name in pinocchio's model (``r_forearm_0``).
        vertices: (V, 3) in the geometry's frame [m] (the URDF mesh scale applied).
        faces: (F, 3) vertex indices of the triangles.
        rgb: its colour in the viewer, RGB in [0, 1].
    """

    name: str
    vertices: NDArray[np.float32]
    faces: NDArray[np.uint32]
    rgb: RGB


# --------------------------------------------------------------------------- meshes


def _box_mesh(half: FloatArray) -> tuple[FloatArray, NDArray[np.int64]]:
    """A box of half sides ``half`` (3,) [m], 4 vertices per face so its normals stay flat."""
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    vertices = np.vstack([corners[list(q)] for q in quads]) * half
    faces = np.array(
        [[4 * k, 4 * k + 1, 4 * k + 2] for k in range(6)] + [[4 * k, 4 * k + 2, 4 * k + 3] for k in range(6)]
    )
    return vertices, faces


def _prism_mesh(outline: FloatArray, z0: float, z1: float) -> tuple[FloatArray, NDArray[np.int64]]:
    """A vertical prism over a convex (K, 2) counter-clockwise outline, from z0 to z1 [m]."""
    k = len(outline)
    bottom = np.column_stack([outline, np.full(k, z0)])
    top = np.column_stack([outline, np.full(k, z1)])
    side = np.vstack(
        [np.vstack([bottom[i], bottom[(i + 1) % k], top[(i + 1) % k], top[i]]) for i in range(k)]
    )
    vertices = np.vstack([bottom, top, side])
    faces = [[0, j + 1, j] for j in range(1, k - 1)] + [[k, k + j, k + j + 1] for j in range(1, k - 1)]
    base = 2 * k
    for i in range(k):
        a = base + 4 * i
        faces += [[a, a + 1, a + 2], [a, a + 2, a + 3]]
    return vertices, np.array(faces)


def _cylinder_mesh(
    radius: float, half_length: float, segments: int = 32
) -> tuple[FloatArray, NDArray[np.int64]]:
    """A cylinder along z, centred at the origin [m] (coal's convention)."""
    t = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    return _prism_mesh(np.column_stack([radius * np.cos(t), radius * np.sin(t)]), -half_length, half_length)


def _sphere_mesh(radius: float, rings: int = 8, segments: int = 12) -> tuple[FloatArray, NDArray[np.int64]]:
    """A UV sphere at the origin [m]."""
    theta = np.linspace(0.0, np.pi, rings + 1)
    phi = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    th, ph = np.meshgrid(theta, phi, indexing="ij")
    vertices = radius * np.column_stack(
        [(np.sin(th) * np.cos(ph)).ravel(), (np.sin(th) * np.sin(ph)).ravel(), np.cos(th).ravel()]
    )
    faces = []
    for i in range(rings):
        for j in range(segments):
            a, b = i * segments + j, i * segments + (j + 1) % segments
            c, d = a + segments, b + segments
            faces += [[a, c, d], [a, d, b]]
    return vertices, np.array(faces)


def geometry_triangles(
    geometry: Any, scale: FloatArray | None = None
) -> tuple[FloatArray, NDArray[np.int64]]:
    """The triangles of a coal geometry: a mesh (BVH or convex) as it is, a box, cylinder or sphere
    tessellated.

    Args:
        geometry: a coal ``CollisionGeometry`` of pinocchio's geometry model.
        scale: (3,) the URDF mesh scale; ones by default.

    Returns:
        (V, 3) vertices [m] and (F, 3) triangle vertex indices.

    Raises:
        ViewerError: a geometry type the viewer does not draw.
    """
    if isinstance(geometry, coal.BVHModelBase):
        vertices = np.asarray(geometry.vertices(), dtype=float).reshape(-1, 3)
        faces = np.array([[t[0], t[1], t[2]] for t in map(geometry.tri_indices, range(geometry.num_tris))])
    elif isinstance(geometry, coal.ConvexBase):
        vertices = np.asarray(geometry.points(), dtype=float).reshape(-1, 3)
        faces = np.array([[t[0], t[1], t[2]] for t in map(geometry.polygons, range(geometry.num_polygons))])
    elif isinstance(geometry, coal.Box):
        vertices, faces = _box_mesh(np.asarray(geometry.halfSide, dtype=float))
    elif isinstance(geometry, coal.Cylinder):
        vertices, faces = _cylinder_mesh(float(geometry.radius), float(geometry.halfLength))
    elif isinstance(geometry, coal.Sphere):
        vertices, faces = _sphere_mesh(float(geometry.radius))
    else:
        raise ViewerError(
            f"the viewer draws meshes, boxes, cylinders and spheres; got a {type(geometry).__name__}"
        )
    if scale is not None:
        vertices = vertices * np.asarray(scale, dtype=float)
    return vertices, faces.reshape(-1, 3).astype(np.int64)


def visual_model(robot: RobotModel) -> pin.GeometryModel:
    """Pinocchio's visual geometry model of the robot, from the URDF text its model was built from.

    Raises:
        ViewerError: pinocchio cannot read the visuals (a missing mesh file).
    """
    try:
        return pin.buildGeomFromUrdfString(robot.model, robot.urdf, pin.GeometryType.VISUAL)
    except (RuntimeError, ValueError) as exc:
        raise ViewerError(f"pinocchio cannot load the visual meshes of {robot.name}: {exc}") from exc


def _urdf_rgb(obj: Any) -> RGB | None:
    """The URDF material colour of a geometry, or None when the URDF gives none (pinocchio's
    default is opaque black)."""
    rgba = np.asarray(obj.meshColor, dtype=float)
    if np.allclose(rgba, [0.0, 0.0, 0.0, 1.0]):
        return None
    return (float(rgba[0]), float(rgba[1]), float(rgba[2]))


def robot_meshes(robot: RobotModel, geometry: pin.GeometryModel) -> list[RobotMesh]:
    """Every visual geometry of ``robot`` as triangles, with its viewer colour.

    The iCub arm model is light grey (:data:`ICUB_BODY_RGB`) with the cleaning arm (the links
    its arm joints move) in :data:`ROBOT_ORANGE`; another robot keeps its URDF colours (the
    KUKA's orange links), with :data:`ROBOT_ORANGE` where the URDF gives none.
    """
    meshes = []
    arm_joints = set(robot.joint_names) - set(TORSO_JOINTS) if isinstance(robot, ICubArmModel) else set()
    for obj in geometry.geometryObjects:
        vertices, faces = geometry_triangles(obj.geometry, np.asarray(obj.meshScale, dtype=float))
        if isinstance(robot, ICubArmModel):
            rgb = ROBOT_ORANGE if robot.model.names[obj.parentJoint] in arm_joints else ICUB_BODY_RGB
        else:
            rgb = _urdf_rgb(obj) or ROBOT_ORANGE
        meshes.append(RobotMesh(obj.name, vertices.astype(np.float32), faces.astype(np.uint32), rgb))
    return meshes


# --------------------------------------------------------------------------- meshcat plumbing


def _hex(rgb: RGB) -> int:
    r, g, b = (min(255, max(0, round(255 * c))) for c in rgb)
    return (r << 16) | (g << 8) | b


def _png(image: ImageU8, longest: int) -> bytes:
    """PNG bytes of an RGB image, shrunk (area average) so that its longest side is <= ``longest``."""
    scale = min(1.0, longest / max(image.shape[:2]))
    if scale < 1.0:
        size = (max(1, round(image.shape[1] * scale)), max(1, round(image.shape[0] * scale)))
        image = np.asarray(cv2.resize(image, size, interpolation=cv2.INTER_AREA), dtype=np.uint8)
    ok, data = cv2.imencode(".png", np.ascontiguousarray(image[..., ::-1]))
    if not ok:
        raise ViewerError("OpenCV could not encode the table texture as PNG")
    return bytes(data.tobytes())


def _translation(xyz: Sequence[float]) -> FloatArray:
    T = np.eye(4)
    T[:3, 3] = xyz
    return T


def _yaw_pose(x: float, y: float, z: float, yaw: float) -> FloatArray:
    T = _translation((x, y, z))
    c, s = math.cos(yaw), math.sin(yaw)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


class _SceneRecord:
    """The scene tree as meshcat's server keeps it, in this process: the source of the static HTML.

    It takes the commands a meshcat ``Visualizer`` sends to its window and stores them per path
    with the server's rules (a new object clears the node's properties; delete drops the subtree).
    """

    def __init__(self) -> None:
        from meshcat.servers.tree import SceneTree

        self.tree = SceneTree()

    def send(self, command: Any) -> None:
        from meshcat.servers.tree import SceneTree, find_node

        data = command.lower()
        kind = data["type"]
        path = [p for p in data["path"].split("/") if p]
        packed = umsgpack.packb(data)
        if kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = SceneTree()
            return
        node = find_node(self.tree, path)
        if kind == "set_object":
            node.object = packed
            node.properties = []
        elif kind == "set_transform":
            node.transform = packed
        elif kind == "set_property":
            node.properties.append(packed)
        elif kind == "set_animation":
            node.animation = packed

    def get_scene(self) -> str:
        """The self-contained HTML of meshcat's server (``get_scene``): viewer script and commands."""
        from meshcat.servers.tree import walk

        server = _zmqserver()
        commands = []
        for node in walk(self.tree):
            if node.object is not None:
                commands.append(server.create_command(node.object))
            commands.extend(server.create_command(p) for p in node.properties)
            if node.transform is not None:
                commands.append(server.create_command(node.transform))
            if node.animation is not None:
                commands.append(server.create_command(node.animation))
        script = (Path(server.VIEWER_ROOT) / "main.min.js").read_text(encoding="utf-8")
        return _STATIC_HTML.format(script=script, commands="".join(commands))


_STATIC_HTML = """<!DOCTYPE html>
<html>
    <head> <meta charset=utf-8> <title>tableclean replay (MeshCat)</title> </head>
    <body>
        <div id="meshcat-pane">
        </div>
        <script>
            {script}
        </script>
        <script>
            var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
            {commands}
        </script>
         <style>
            body {{margin: 0; }}
            #meshcat-pane {{
                width: 100vw;
                height: 100vh;
                overflow: hidden;
            }}
        </style>
        <script id="embedded-json"></script>
    </body>
</html>
"""


def _zmqserver() -> Any:
    """meshcat's server module (its static HTML pieces and its websocket bridge)."""
    return importlib.import_module("meshcat.servers.zmqserver")  # loaded with meshcat, above


def _port_is_free(port: int) -> bool:
    """Nothing listens on 127.0.0.1:``port`` (SO_REUSEADDR, as tornado binds: TIME_WAIT is free)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind((LOOPBACK, port))
        except OSError:
            return False
    return True


#: Ports a live viewer tries, from the one asked for up.
PORT_ATTEMPTS = 50


def check_port(port: int, attempts: int = PORT_ATTEMPTS) -> int:
    """``port`` if the live viewer can try it and the ``attempts - 1`` ports above it.

    Raises:
        ViewerError: not an integer in [1, 65535 - attempts].
    """
    if not (isinstance(port, int) and 1 <= port <= 65535 - attempts):
        raise ViewerError(
            f"--port must be an integer in [1, {65535 - attempts}] (the live viewer tries it and the "
            f"{attempts - 1} ports above it); got {port!r}"
        )
    return port


class LiveServer:
    """Meshcat's websocket server (its ``ZMQWebSocketBridge``) on 127.0.0.1, in a thread of this process.

    Args:
        port: the first web port tried; the next ``attempts - 1`` follow when it is taken.
        attempts: how many ports to try.
        timeout: longest wait for the server to start [s].

    Attributes:
        port: the web port it serves on.
        url: the viewer's address, ``http://127.0.0.1:<port>/static/``.
        zmq_url: where it takes drawing commands (``tcp://127.0.0.1:<port>``).

    Raises:
        ViewerError: no free port in the range, or the server did not start.
    """

    def __init__(
        self, port: int = DEFAULT_PORT, attempts: int = PORT_ATTEMPTS, timeout: float = 20.0
    ) -> None:
        check_port(port, attempts)
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._bridge: Any = None
        self.port = 0
        self.url = ""
        self.zmq_url = ""
        self._thread = threading.Thread(
            target=self._serve, args=(port, attempts), name="tableclean-meshcat", daemon=True
        )
        self._thread.start()
        if not self._ready.wait(timeout):
            raise ViewerError(f"the meshcat server did not start within {timeout:g} s")
        if self._error is not None:
            raise ViewerError(f"the meshcat server did not start: {self._error}") from self._error

    def _serve(self, first_port: int, attempts: int) -> None:
        loop = asyncio.new_event_loop()
        asyncio.set_event_loop(loop)
        try:
            self._bridge = self._bind(first_port, attempts)
        except BaseException as exc:  # reported to the constructor, which raises ViewerError
            self._error = exc
            self._ready.set()
            loop.close()
            return
        self._ready.set()
        ioloop = self._bridge.ioloop
        try:
            ioloop.start()
        finally:
            ioloop.close(all_fds=True)
            loop.close()

    def _bind(self, first_port: int, attempts: int) -> Any:
        errors = []
        for port in range(first_port, first_port + attempts):
            if not _port_is_free(port):
                continue
            try:
                bridge = _make_bridge(port)
            except OSError as exc:  # taken between the probe and the bind
                errors.append(f"{port}: {exc}")
                continue
            self.port = port
            self.url = bridge.web_url
            self.zmq_url = bridge.zmq_socket.getsockopt_string(zmq.LAST_ENDPOINT)
            return bridge
        raise ViewerError(
            f"no free port on {LOOPBACK} in [{first_port}, {first_port + attempts}); "
            f"{'; '.join(errors) or 'all taken'}. Pass another port"
        )

    @property
    def running(self) -> bool:
        """The server thread is alive."""
        return self._thread.is_alive()

    def close(self, timeout: float = 10.0) -> None:
        """Stop serving and close every socket; returns when the thread has ended.

        Raises:
            ViewerError: the thread did not end within ``timeout`` [s].
        """
        if self._bridge is None or not self._thread.is_alive():
            return
        self._bridge.ioloop.add_callback(self._bridge.shutdown)
        self._thread.join(timeout)
        if self._thread.is_alive():
            raise ViewerError(f"the meshcat server thread did not stop within {timeout:g} s")


def _loopback_bridge_class() -> type:
    """meshcat's bridge, listening on 127.0.0.1 only (meshcat's own listens on every interface)."""
    import tornado.web

    server = _zmqserver()
    bridge_base: Any = server.ZMQWebSocketBridge

    class LoopbackBridge(bridge_base):
        def __init__(self, port: int) -> None:
            self.http_server: Any = None
            self._streams: list[Any] = []
            try:
                super().__init__(zmq_url=f"tcp://{LOOPBACK}:*", host=LOOPBACK, port=port)
            except OSError:
                for stream in self._streams:
                    stream.close(linger=0)
                raise

        def setup_zmq(self, url: str) -> tuple[Any, Any, str]:
            made = super().setup_zmq(url)
            self._streams.append(made[1])
            return made

        def make_app(self) -> Any:
            bridge = self

            class LoopbackApplication(tornado.web.Application):
                def listen(self, port: int, address: str | None = LOOPBACK, **kwargs: Any) -> Any:
                    bridge.http_server = super().listen(port, address=LOOPBACK, **kwargs)
                    return bridge.http_server

            return LoopbackApplication(
                [
                    (
                        r"/static/(.*)",
                        server.StaticFileHandlerNoCache,
                        {"path": server.VIEWER_ROOT, "default_filename": server.VIEWER_HTML},
                    ),
                    (r"/", server.WebSocketHandler, {"bridge": self}),
                ]
            )

        def shutdown(self) -> None:
            """Close the websockets, the listening socket and the command socket, then stop the loop."""
            for websocket in list(self.websocket_pool):
                websocket.close()
            if self.http_server is not None:
                self.http_server.stop()
            for stream in self._streams:
                stream.close(linger=0)
            self.ioloop.stop()

    return LoopbackBridge


def _make_bridge(port: int) -> Any:
    """A loopback bridge on ``port``; its class is made on first use (tornado loads then)."""
    global _BRIDGE_CLASS
    if _BRIDGE_CLASS is None:
        _BRIDGE_CLASS = _loopback_bridge_class()
    return _BRIDGE_CLASS(port)


_BRIDGE_CLASS: type | None = None


class _LiveWindow:
    """Sends meshcat commands to a server over zmq, with timeouts instead of blocking."""

    def __init__(self, zmq_url: str, timeout: float) -> None:
        self.socket: zmq.Socket[bytes] = zmq.Context.instance().socket(zmq.REQ)
        ms = int(1000 * timeout)
        self.socket.setsockopt(zmq.RCVTIMEO, ms)
        self.socket.setsockopt(zmq.SNDTIMEO, ms)
        self.socket.setsockopt(zmq.LINGER, 0)
        self.socket.connect(zmq_url)
        self.zmq_url = zmq_url

    def send(self, command: Any) -> None:
        data = command.lower()
        try:
            self.socket.send_multipart(
                [data["type"].encode("utf-8"), data["path"].encode("utf-8"), umsgpack.packb(data)]
            )
            self.socket.recv()
        except zmq.Again as exc:
            raise ViewerError(f"the meshcat server at {self.zmq_url} did not answer") from exc

    def send_packed(self, packed: bytes) -> None:
        """Send one recorded command again (msgpack of its lowered dict)."""
        data = umsgpack.unpackb(packed)
        try:
            self.socket.send_multipart([data["type"].encode("utf-8"), data["path"].encode("utf-8"), packed])
            self.socket.recv()
        except zmq.Again as exc:
            raise ViewerError(f"the meshcat server at {self.zmq_url} did not answer") from exc

    def close(self) -> None:
        self.socket.close(linger=0)


class _Windows:
    """The window a meshcat ``Visualizer`` draws into: the scene record, and the live server if any."""

    def __init__(self) -> None:
        self.record = _SceneRecord()
        self.live: _LiveWindow | None = None
        self.live_error: str | None = None

    def send(self, command: Any) -> None:
        self.record.send(command)
        if self.live is not None:
            try:
                self.live.send(command)
            except ViewerError as exc:
                # A REQ socket that missed a reply cannot send again: drop the live view, keep recording.
                self.live.close()
                self.live = None
                self.live_error = str(exc)
                warnings.warn(f"{exc}; the live view stops, the replay HTML is still complete", stacklevel=3)

    def get_scene(self) -> str:
        return self.record.get_scene()


# --------------------------------------------------------------------------- the viewer


@dataclass
@dataclass
class _Timeline:
    """Frames of the animation: for each frame, the step it belongs to and its sample index."""

    steps: list[ReplayStep] = field(default_factory=list)
    frames: list[tuple[int, int]] = field(default_factory=list)  # (step, sample)
    starts: list[int] = field(default_factory=list)


class Canvas:
    """One meshcat scene that one or more :class:`SceneViewer` draw into: recorded for the replay
    HTML, and served live once :meth:`start_live` is called.

    Args:
        fps: the animation's frame rate [frames/s]; every viewer on the canvas uses it.
        timeout: longest wait for the live server to answer a command [s].
    """

    def __init__(self, fps: float = ViewerConfig.fps, timeout: float = ViewerConfig.timeout) -> None:
        self.fps = fps
        self.timeout = timeout
        self._windows = _Windows()
        self.vis = meshcat.Visualizer(window=self._windows)
        self.server: LiveServer | None = None
        self.viewers: list[SceneViewer] = []
        self.vis["/Grid"].set_property("visible", False)
        self.vis["/Axes"].set_property("visible", False)

    def look_at(self, target: FloatArray, offset: FloatArray) -> None:
        """Orbit the camera about ``target`` (3,) [m], starting at ``target + offset`` [m]."""
        self.vis["/Cameras/default"].set_transform(_translation([float(v) for v in target]))
        # the camera sits in meshcat's y-up "rotated" frame: (x, y, z) -> (x, z, -y)
        self.vis["/Cameras/default/rotated/<object>"].set_property(
            "position", [float(offset[0]), float(offset[2]), float(-offset[1])]
        )

    def send_animation(self) -> None:
        """Send one animation holding every viewer's steps (each viewer on its own clock)."""
        animation = Animation(default_framerate=self.fps)
        for viewer in self.viewers:
            viewer._animate(animation)
        self.vis.set_animation(animation, play=True, repetitions=1)

    # --- export and live -------------------------------------------------------------

    def static_html(self) -> str:
        """The scene as one self-contained HTML page: three.js viewer, meshes, textures, animation
        (meshcat's ``static_html()``)."""
        return str(self.vis.static_html())

    def write_html(self, path: str | Path) -> Path:
        """Write :meth:`static_html` to ``path`` (folders made, replaced whole); returns the path."""
        target = Path(path)
        write_text_atomic(target, self.static_html())
        return target

    def start_live(self, port: int = DEFAULT_PORT) -> str:
        """Serve the scene on 127.0.0.1 (the first free port from ``port``); returns the URL.

        Everything drawn so far is sent, and everything drawn later follows.

        Raises:
            ViewerError: no free port, or the server did not start.
        """
        if self.server is not None:
            return self.server.url
        from meshcat.servers.tree import walk

        server = LiveServer(port, timeout=self.timeout)
        window = _LiveWindow(server.zmq_url, self.timeout)
        try:
            for node in walk(self._windows.record.tree):
                for packed in (node.object, *node.properties, node.transform, node.animation):
                    if packed is not None:
                        window.send_packed(packed)
        except ViewerError:
            window.close()
            server.close()
            raise
        self.server = server
        self._windows.live = window
        return server.url

    @property
    def url(self) -> str | None:
        """The live viewer's address, or None when not serving."""
        return None if self.server is None else self.server.url

    @property
    def live(self) -> bool:
        """Commands reach a live server (False once it stopped answering)."""
        return self._windows.live is not None

    def hold(self, seconds: float | None = None, prompt: Callable[[str], object] | None = None) -> None:
        """Keep serving the live view: ``seconds`` [s], or, on a terminal, until Enter.

        Returns at once when not serving, or when ``seconds`` is None and stdin is not a
        terminal (a headless run never waits on the viewer).
        """
        if self.server is None:
            return
        if seconds is not None:
            time.sleep(max(0.0, float(seconds)))
        elif sys.stdin is not None and sys.stdin.isatty():
            (prompt or input)(f"viewer at {self.server.url}; press Enter to close it ")

    def close(self) -> None:
        """Stop the live server (if any) and close its sockets. The record stays for export."""
        if self._windows.live is not None:
            self._windows.live.close()
            self._windows.live = None
        if self.server is not None:
            self.server.close()
            self.server = None

    def __enter__(self) -> Canvas:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, value: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


class SceneViewer:
    """One robot at its table in a meshcat scene: draw, animate, export, serve.

    Args:
        robot: the robot whose joints the steps' ``q`` are (an :class:`ICubArmModel` or the KUKA).
        table: the table (its rectangle and height in the robot's root frame).
        initial: the table before the first step (texture and lentils); None for a bare box.
        config: drawing settings.
        canvas: the scene to draw into; default a new one (this viewer alone, its camera set).
        name: this viewer's node under ``/meshcat/tableclean/`` (several on one canvas).
        offset: where the robot's root frame sits in the canvas (x, y) [m].

    Raises:
        ViewerError: the robot's visual meshes cannot be read, or a canvas of another frame rate.
    """

    def __init__(
        self,
        robot: RobotModel,
        table: Table,
        initial: TableView | None = None,
        config: ViewerConfig | None = None,
        *,
        canvas: Canvas | None = None,
        name: str = "scene",
        offset: tuple[float, float] = (0.0, 0.0),
    ) -> None:
        _check_view(initial, "the initial table")
        self.robot = robot
        self.table = table
        self.config = config or ViewerConfig()
        self.name: str = name
        own = canvas is None
        self.canvas = canvas if canvas is not None else Canvas(self.config.fps, self.config.timeout)
        if self.canvas.fps != self.config.fps:
            raise ViewerError(
                f"the canvas animates at {self.canvas.fps:g} fps, this viewer at {self.config.fps:g}"
            )
        if not re.fullmatch(r"[A-Za-z0-9_-]+", name) or any(v.name == name for v in self.canvas.viewers):
            raise ViewerError(f"name must be a new word of letters, digits, _ or -; got {name!r}")
        self.offset = (float(offset[0]), float(offset[1]))
        self.vis = self.canvas.vis
        self.geometry = visual_model(robot)
        self._geometry_data = self.geometry.createData()
        self._data = robot.model.createData()
        self.meshes = robot_meshes(robot, self.geometry)
        self._states: list[TableView | None] = [initial]
        self._timeline = _Timeline()
        self._trash: TrashObject | None = None
        self._sponge = isinstance(robot, ICubArmModel)
        self.canvas.viewers.append(self)
        self._node().set_transform(_translation((*self.offset, 0.0)))
        self._draw_static()
        self.set_configuration(robot.neutral())
        if own:
            self.canvas.look_at(*self.camera())

    # --- drawing ------------------------------------------------------------------

    def _node(self, *parts: str) -> Any:
        return self.vis["/".join((ROOT, self.name, *parts))]

    def _draw_static(self) -> None:
        table, cfg = self.table, self.config
        for mesh in self.meshes:
            geometry = mg.TriangularMeshGeometry(mesh.vertices, mesh.faces)
            # flat shading: the DAE triangles do not share vertices, so averaged normals speckle
            material = mg.MeshPhongMaterial(color=_hex(mesh.rgb), flatShading=True)
            self._node("robot", mesh.name).set_object(geometry, material)
        if self._sponge:
            sponge = SpongeConfig()
            # the sponge frame is the contact face, z out of the palm: the block lies at -z
            v, f = _box_mesh(np.array([sponge.depth, sponge.length, SPONGE_THICKNESS]) / 2)
            v = v + np.array([0.0, 0.0, -SPONGE_THICKNESS / 2])
            self._node("robot", "sponge").set_object(
                mg.TriangularMeshGeometry(v, f), mg.MeshPhongMaterial(color=_hex(SPONGE_RGB))
            )
        (x0, x1), (y0, y1) = table.x_range, table.y_range
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        body = mg.Box([x1 - x0, y1 - y0, cfg.table_thickness])
        self._node("table", "body").set_object(body, mg.MeshLambertMaterial(color=_hex(TABLE_EDGE_RGB)))
        self._node("table", "body").set_transform(
            _translation((cx, cy, table.height - 0.001 - cfg.table_thickness / 2))
        )
        self._draw_state(0)

    def camera(self) -> tuple[FloatArray, FloatArray]:
        """(target, offset) (3,) [m] in the canvas: the robot and its table, seen from beyond the
        table, to one side, from above.

        The orbit centre is 70 % of the way from the robot's root to the table centre; the camera
        sits 1.5 table diagonals from it (the whole table and the arm in an 800 x 600 view).
        """
        (x0, x1), (y0, y1) = self.table.x_range, self.table.y_range
        centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2])
        target = np.array([*(0.7 * centre + self.offset), self.table.height])
        out = centre / max(float(np.linalg.norm(centre)), 1e-9)  # from the robot to the table
        side = np.array([out[1], -out[0]])
        direction = np.array([*(0.75 * out + 0.5 * side), 0.55])
        return target, 1.5 * math.hypot(x1 - x0, y1 - y0) * direction / np.linalg.norm(direction)

    def _draw_state(self, index: int) -> None:
        """Draw table state ``index`` (0: before the first step) as its own texture and lentils."""
        state = self._states[index]
        if state is None:
            return
        table, cfg = self.table, self.config
        (x0, x1), (y0, y1) = table.x_range, table.y_range
        # The box's top face maps u along +x and v along +y, and three.js puts image row 0 at
        # v = 1: the texture is the top view transposed (columns along +x), rows flipped.
        image = np.ascontiguousarray(state.image.transpose(1, 0, 2)[::-1])
        texture = mg.ImageTexture(image=mg.PngImage(_png(image, cfg.texture_px)))
        top = self._node("table", f"state_{index}", "top")
        top.set_object(mg.Box([x1 - x0, y1 - y0, 0.001]), mg.MeshBasicMaterial(map=texture))
        top.set_transform(_translation(((x0 + x1) / 2, (y0 + y1) / 2, table.height - 0.0005)))
        if len(state.lentils):
            r = state.lentil_radius
            v, f = _sphere_mesh(1.0, rings=4, segments=6)
            v = v * np.array([r, r, r / 2])  # a lentil is a flat disc: half as tall as wide
            centres = np.column_stack([state.lentils, np.full(len(state.lentils), table.height + r / 2)])
            vertices = (v[None] + centres[:, None]).reshape(-1, 3)
            faces = (f[None] + len(v) * np.arange(len(centres))[:, None, None]).reshape(-1, 3)
            material = mg.MeshLambertMaterial(color=_hex(state.lentil_rgb))
            self._node("table", f"state_{index}", "lentils").set_object(
                mg.TriangularMeshGeometry(vertices, faces), material
            )
        for k, other in enumerate(self._states):
            if other is not None:
                self._node("table", f"state_{k}").set_property("visible", k == index)

    def _draw_paths(self, index: int, step: ReplayStep) -> None:
        z = self.table.height + self.config.path_lift
        for name, xy, rgb in (
            ("planned", step.planned, PLANNED_RGB),
            ("executed", step.executed, EXECUTED_RGB),
        ):
            points = np.column_stack([xy[:, 0], xy[:, 1], np.full(len(xy), z)]).astype(np.float32)
            line = mg.Line(mg.PointsGeometry(points.T), mg.LineBasicMaterial(color=_hex(rgb), linewidth=2))
            self._node("paths", f"step_{index}", name).set_object(line)
        for k in range(len(self._timeline.steps)):
            self._node("paths", f"step_{k}").set_property("visible", k == index)

    def set_trash(self, trash: TrashObject, dustpan: Dustpan) -> None:
        """Draw the sweep's trash (a prism of its outline, at its start) and the dustpan (a tray)."""
        h, cfg = self.table.height, self.config
        v, f = _prism_mesh(trash_outline(trash), 0.0, cfg.trash_height)
        node = self._node("trash")
        node.set_object(mg.TriangularMeshGeometry(v, f), mg.MeshPhongMaterial(color=_hex(_rgb(trash.color))))
        node.set_transform(_yaw_pose(*trash.position, h, trash.yaw))
        wall, height = 0.004, 0.03  # [m]: a plastic tray 4 mm thick with 3 cm walls
        d, w = dustpan.depth, dustpan.width
        parts = {
            "floor": ((d, w, wall), (0.0, 0.0, wall / 2)),
            "back": ((wall, w, height), (d / 2, 0.0, height / 2)),
            "left": ((d, wall, height), (0.0, -w / 2, height / 2)),
            "right": ((d, wall, height), (0.0, w / 2, height / 2)),
        }
        pan = self._node("dustpan")
        pan.set_transform(_yaw_pose(*dustpan.position, h, dustpan.yaw))
        for name, (size, centre) in parts.items():
            pan[name].set_object(mg.Box(list(size)), mg.MeshLambertMaterial(color=_hex(_rgb(dustpan.color))))
            pan[name].set_transform(_translation(centre))
        self._trash = trash

    def _trash_pose(self, xy: FloatArray) -> FloatArray:
        yaw = self._trash.yaw if self._trash is not None else 0.0
        return _yaw_pose(float(xy[0]), float(xy[1]), self.table.height, yaw)

    def _placements(self, q: FloatArray) -> list[FloatArray]:
        """T_root_geometry of every visual geometry at ``q`` (and the sponge last, if drawn)."""
        model, data = self.robot.model, self._data
        pin.forwardKinematics(model, data, q)
        pin.updateGeometryPlacements(model, data, self.geometry, self._geometry_data)
        poses = [np.array(p.homogeneous) for p in self._geometry_data.oMg]
        if self._sponge:
            frame = model.getFrameId(self.robot.tool_frame)
            poses.append(np.array(pin.updateFramePlacement(model, data, frame).homogeneous))
        return poses

    def _names(self) -> list[str]:
        return [m.name for m in self.meshes] + (["sponge"] if self._sponge else [])

    def set_configuration(self, q: FloatArray) -> None:
        """Put the robot at (nq,) joint values [rad] (the static pose, under any animation)."""
        q = self.robot.check_q(q, within_limits=False)
        for name, T in zip(self._names(), self._placements(q), strict=True):
            self._node("robot", name).set_transform(T)

    # --- steps and animation ---------------------------------------------------------

    def add_step(self, step: ReplayStep) -> None:
        """Append a motion: its paths, the table after it, and its frames in the animation.

        The animation is sent again with every step (in live mode it plays from the start).

        Raises:
            ViewerError: ``q`` of the wrong shape, a bad ``dt``, paths not (N, 2+), or ``trash``
                not (T, 2) (or given without :meth:`set_trash`).
        """
        q = np.asarray(step.q, dtype=float)
        if q.ndim != 2 or q.shape[1] != self.robot.nq or len(q) < 1:
            raise ViewerError(f"{step.label}: q must be (T, {self.robot.nq}) [rad]; got {q.shape}")
        if not (math.isfinite(step.dt) and step.dt > 0):
            raise ViewerError(f"{step.label}: dt must be > 0 s; got {step.dt!r}")
        if step.trash is not None and (np.shape(step.trash) != (len(q), 2) or self._trash is None):
            raise ViewerError(
                f"{step.label}: trash must be ({len(q)}, 2) [m], after set_trash; got {np.shape(step.trash)}"
            )
        _check_view(step.table_after, f"{step.label}: table_after")
        for name in ("planned", "executed"):
            path = np.asarray(getattr(step, name))
            if path.ndim != 2 or path.shape[1] < 2 or len(path) < 1:
                raise ViewerError(f"{step.label}: {name} must be (N, 2) or (N, 3) [m]; got {path.shape}")
        timeline = self._timeline
        index = len(timeline.steps)
        timeline.steps.append(step._replace(q=q))
        timeline.starts.append(len(timeline.frames))
        fps = self.config.fps
        n_frames = max(1, math.ceil(len(q) * step.dt * fps))
        samples = np.minimum(np.round(np.arange(n_frames) / fps / step.dt).astype(int), len(q) - 1)
        timeline.frames += [(index, int(s)) for s in samples]
        self._draw_paths(index, step)
        self._states.append(step.table_after)
        if step.table_after is not None:
            self._draw_state(len(self._states) - 1)
        self.set_configuration(q[-1])
        if step.trash is not None:
            self._node("trash").set_transform(self._trash_pose(step.trash[-1]))
        self.canvas.send_animation()

    def _latest_state(self, upto: int) -> int:
        """The last table state drawn among states 0..upto (state k is the table after step k)."""
        drawn = [k for k in range(upto + 1) if self._states[k] is not None]
        return drawn[-1] if drawn else -1

    def _animate(self, animation: Animation) -> None:
        """Put this viewer's steps into ``animation``: the robot (and trash) at every frame, and
        switches: step k shows its paths and the table left by step k - 1; the hold at the end
        shows the table after the last step."""
        timeline = self._timeline
        if not timeline.steps:
            return
        names = self._names()
        moving = [i for i, obj in enumerate(self.geometry.geometryObjects) if obj.parentJoint != 0]
        moving += [len(self.meshes)] if self._sponge else []
        last = len(timeline.steps) - 1
        hold = max(1, round(self.config.final_hold * self.config.fps))
        frames = timeline.frames + [(last, len(timeline.steps[last].q) - 1)] * hold

        def at(frame: int) -> Any:
            return animation.at_frame(self.vis, frame)[ROOT][self.name]

        for f, (k, s) in enumerate(frames):
            step = timeline.steps[k]
            poses = self._placements(step.q[s])
            frame = at(f)
            for i in moving:
                frame["robot"][names[i]].set_transform(poses[i])
            if step.trash is not None:
                frame["trash"].set_transform(self._trash_pose(step.trash[s]))
        for k, start in enumerate(timeline.starts):
            for j in range(len(timeline.steps)):
                at(start)["paths"][f"step_{j}"].set_property("visible", "boolean", j == k)
        end = len(timeline.frames)
        final = self._latest_state(len(timeline.steps))
        for k, state in enumerate(self._states):
            if state is None:
                continue
            for j, start in enumerate(timeline.starts):
                at(start)["table"][f"state_{k}"].set_property(
                    "visible", "boolean", self._latest_state(j) == k
                )
            at(end)["table"][f"state_{k}"].set_property("visible", "boolean", k == final)

    @property
    def duration(self) -> float:
        """Length of this viewer's animation, the final hold included [s]."""
        hold = max(1, round(self.config.final_hold * self.config.fps)) if self._timeline.steps else 0
        return (len(self._timeline.frames) + hold) / self.config.fps

    @property
    def steps(self) -> tuple[ReplayStep, ...]:
        """The steps added so far."""
        return tuple(self._timeline.steps)

    @property
    def states(self) -> tuple[TableView | None, ...]:
        """The table states: before the first step, then after each step (None: unchanged)."""
        return tuple(self._states)

    # --- the canvas's export and live view, for a viewer on its own ----------------------

    def static_html(self) -> str:
        """:meth:`Canvas.static_html` of this viewer's canvas."""
        return self.canvas.static_html()

    def write_html(self, path: str | Path) -> Path:
        """:meth:`Canvas.write_html` of this viewer's canvas."""
        return self.canvas.write_html(path)

    def start_live(self, port: int = DEFAULT_PORT) -> str:
        """:meth:`Canvas.start_live` of this viewer's canvas."""
        return self.canvas.start_live(port)

    def hold(self, seconds: float | None = None) -> None:
        """:meth:`Canvas.hold` of this viewer's canvas."""
        self.canvas.hold(seconds)

    def close(self) -> None:
        """:meth:`Canvas.close` of this viewer's canvas."""
        self.canvas.close()

    def __enter__(self) -> SceneViewer:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, value: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def _rgb(color: Sequence[int]) -> RGB:
    return (color[0] / 255, color[1] / 255, color[2] / 255)


# --------------------------------------------------------------------------- replaying the runs


class CleaningReplayer:
    """Replays a cleaning run's repetitions from its scene: the joints and the table after each.

    It builds what :class:`~tableclean.cleaning_pipeline.CleaningPipeline` builds from a scene
    (the arm model, the sponge's spring model, the tracker, the true kinematics, the world) and
    for each repetition, in order: tracks the planned path again (the tracker is deterministic:
    the same joints as the run), executes it on the true kinematics into the world (the same
    spring-model force and physics, seeded by the scene) and checks the result against the
    repetition's record: the executed sponge path bit for bit, the ink left and the lentils that
    fell. A disagreement raises instead of showing another run.

    Args:
        scene: the run's scene (``CleaningRun.scene``).
    """

    def __init__(self, scene: TableScene) -> None:
        from tableclean.control.trajectory_tracker import (
            CLOSED_LOOP_TRACKING,
            SpongeContact,
            TrajectoryTracker,
        )
        from tableclean.sim.scene_rendering import SceneRenderer

        self.scene = scene
        self.robot = ICubArmModel(scene.arm)
        self.contact = SpongeContact()
        self.tracker = TrajectoryTracker(self.robot, self.contact, CLOSED_LOOP_TRACKING)
        self.renderer = SceneRenderer(scene, model=self.robot)
        self.world = TableWorld.from_scene(scene)
        self.q_home = self.robot.neutral()
        self.count = 0

    def table_view(self) -> TableView:
        """The table now: the simulator's ground truth top view (ink, lentils, distractors) and
        the lentils on it (with several lentil sets, the first one's radius and colour)."""
        texture = self.renderer.table_texture(self.world)
        sets = self.world.lentils
        centres = [p.positions[p.on_table] for p in sets]
        lentils = np.vstack(centres) if centres else np.zeros((0, 2))
        if not sets:
            return TableView(np.array(texture.image), lentils)
        return TableView(np.array(texture.image), lentils, float(sets[0].radius), _rgb(sets[0].color))

    def step(self, repetition: Repetition) -> ReplayStep:
        """Replay the next repetition (they must come in order).

        Raises:
            ViewerError: out of order, or the replay does not reproduce the record.
        """
        from tableclean.control.path_timing import resample_path
        from tableclean.sim.cleaning_physics import SpongePath
        from tableclean.sim.ground_truth_metrics import world_metrics

        if repetition.number != self.count + 1:
            raise ViewerError(
                f"repetitions replay in order: expected {self.count + 1}, got {repetition.number}"
            )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # the run already counted clipped points
            tracked = self.tracker.track(
                resample_path(repetition.planned, repetition.planned_times, repetition.sample_period),
                repetition.tracked_height,
                dt=repetition.sample_period,
                q_start=self.q_home,
                q_end=self.q_home,
            )
        truth = self.renderer.truth
        tool = np.array([truth.tool_pose(q)[:3, 3] for q in tracked.q[tracked.on_table]])
        if tool.shape[0] != len(repetition.executed) or not np.array_equal(tool[:, :2], repetition.executed):
            raise ViewerError(
                f"replaying repetition {repetition.number} does not give its executed sponge path; "
                "the viewer and CleaningPipeline.repetition no longer execute alike"
            )
        self.world.wipe(
            SpongePath(tool[:, :2], self.contact.normal_force(self.scene.table.height, tool[:, 2]))
        )
        self.count += 1
        metrics = world_metrics(self.world)
        fallen = sum(p.n_fallen for p in self.world.lentils)
        m1 = metrics.marker.m1 if metrics.marker is not None else math.nan
        if fallen != repetition.lentils_fallen or not _same(m1, repetition.m1_true):
            raise ViewerError(
                f"replaying repetition {repetition.number} leaves another table (m1 {m1} % against "
                f"{repetition.m1_true} %, {fallen} lentils fallen against {repetition.lentils_fallen})"
            )
        return ReplayStep(
            f"repetition {repetition.number}",
            tracked.q,
            tracked.dt,
            repetition.planned,
            repetition.executed,
            self.table_view(),
        )


def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == b


class CleaningRecorder:
    """Replays a cleaning run as it happens: pass it as ``CleaningPipeline.run``'s ``on_repetition``.

    Args:
        scene: the pipeline's scene.
        config: drawing settings.
        then: called with each repetition after it is drawn (e.g. the command line's printer).
        canvas, name, offset: as :class:`SceneViewer`.

    Attributes:
        viewer: the scene; start its live view before the run to watch it fill.
        replayer: the :class:`CleaningReplayer` of the steps.
    """

    def __init__(
        self,
        scene: TableScene,
        config: ViewerConfig | None = None,
        then: Callable[[Repetition], None] | None = None,
        *,
        canvas: Canvas | None = None,
        name: str = "scene",
        offset: tuple[float, float] = (0.0, 0.0),
    ) -> None:
        self.replayer = CleaningReplayer(scene)
        self.then = then
        self.viewer = SceneViewer(
            self.replayer.robot,
            scene.table,
            self.replayer.table_view(),
            config,
            canvas=canvas,
            name=name,
            offset=offset,
        )
        self.viewer.set_configuration(self.replayer.q_home)

    def __call__(self, repetition: Repetition) -> None:
        self.viewer.add_step(self.replayer.step(repetition))
        if self.then is not None:
            self.then(repetition)


def sweep_step(outcome: SweepOutcome) -> ReplayStep:
    """The replay of a sweep: its joints, its paths and the trash at every joint sample.

    The joints are the KUKA tracker run again on the planned motion at the sweep's sample
    period (deterministic: the executed joints, checked against ``outcome.executed``). The
    trash follows the pushing physics (:func:`~tableclean.sim.sweep`) one brush segment at a
    time, each from where the last one left the trash: the same pushes as the whole sweep,
    sample by sample (its end is checked against ``outcome.final_position``).

    Raises:
        ViewerError: the replay does not reproduce the outcome.
    """
    from tableclean.control.trajectory_tracker import CLOSED_LOOP_TRACKING, TrajectoryTracker
    from tableclean.robots.kuka_lwr import KukaLwrModel
    from tableclean.sim.sweep_teacher import SweepTeacherConfig

    scene = outcome.scene
    robot = KukaLwrModel()
    duration = outcome.tau * SweepTeacherConfig().tau  # as SweepPipeline times it
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        tracker = TrajectoryTracker(robot, config=CLOSED_LOOP_TRACKING)
        tracked = tracker.track(
            outcome.planned,
            scene.table.height,
            dt=duration / (len(outcome.planned) - 1),
            q_end=robot.neutral(),  # as SweepPipeline.track
        )
    tool = np.array([robot.tool_pose(q) for q in tracked.q[tracked.on_table]])
    executed = np.column_stack([tool[:, 0, 3], tool[:, 1, 3], np.arctan2(tool[:, 1, 0], tool[:, 0, 0])])
    if executed.shape != outcome.executed.shape or not np.array_equal(executed, outcome.executed):
        raise ViewerError("replaying the sweep does not give its executed brush path")
    contact = tracked.normal_forces[tracked.on_table] > 0
    trash = np.empty((len(tracked.q), 2))
    start = tracked.wipe_start
    trash[: start + 1] = scene.trash.position
    current: SweepScene | None = scene
    centre = np.asarray(scene.trash.position, dtype=float)
    for i in range(len(executed) - 1):
        if current is not None:
            result = sweep(current, BrushPath(executed[i : i + 2], contact[i : i + 2]))
            centre, current = result.final_position, result.scene  # None once it fell off
        trash[start + i + 1] = centre
    trash[tracked.lift_end :] = centre  # the motion home
    if np.abs(centre - outcome.final_position).max() > 1e-9:
        raise ViewerError(f"replaying the sweep leaves the trash at {centre}, not {outcome.final_position}")
    return ReplayStep("sweep", tracked.q, tracked.dt, outcome.planned, outcome.executed, trash=trash)


class Replay(NamedTuple):
    """A replay made by :func:`replay_cleaning_run`, :func:`replay_cleaning` or :func:`replay_sweep`.

    Attributes:
        viewer: the scene (serving when ``url`` is set: call ``viewer.hold()`` then ``close()``).
        html: the replay HTML written, or None.
        url: the live viewer's address, or None.
    """

    viewer: SceneViewer
    html: Path | None
    url: str | None


def _announce(url: str) -> None:
    print(f"Meshcat viewer: {url}", file=sys.stderr, flush=True)


def _finish(
    viewer: SceneViewer, html: str | Path | None, live: bool, port: int, announce: Callable[[str], None]
) -> Replay:
    try:
        url = viewer.start_live(port) if live else None
        if url is not None:
            announce(url)
        written = viewer.write_html(html) if html is not None else None
    except BaseException:
        viewer.close()
        raise
    return Replay(viewer, written, url)


def replay_cleaning_run(
    run: CleaningRun,
    *,
    html: str | Path | None = None,
    live: bool = False,
    port: int = DEFAULT_PORT,
    config: ViewerConfig | None = None,
    announce: Callable[[str], None] = _announce,
) -> Replay:
    """Replay a finished cleaning run (:class:`CleaningReplayer`): as an HTML file and/or live.

    Args:
        run: the run of ``CleaningPipeline.run``.
        html: where to write the replay HTML; None for none.
        live: serve the scene on 127.0.0.1 (the URL goes to ``announce``); the caller then holds
            and closes ``replay.viewer``.
        port: first port tried for the live view.
        config: drawing settings.
        announce: told the live URL; default prints it to stderr.

    Raises:
        ViewerError: the replay does not reproduce the run, or the live view cannot start.
    """
    recorder = CleaningRecorder(run.scene, config)
    for repetition in run.repetitions:
        recorder(repetition)
    return _finish(recorder.viewer, html, live, port, announce)


def replay_cleaning(
    pipeline: CleaningPipeline,
    *,
    html: str | Path | None = None,
    live: bool = False,
    port: int = DEFAULT_PORT,
    config: ViewerConfig | None = None,
    calibration_source: str = "computed",
    on_repetition: Callable[[Repetition], None] | None = None,
    announce: Callable[[str], None] = _announce,
) -> tuple[CleaningRun, Replay]:
    """Run the pipeline's closed loop and replay it as it runs (live: each repetition appears as
    soon as it is done), then as an HTML file.

    Args: as :func:`replay_cleaning_run`, and
        calibration_source: passed to :meth:`CleaningPipeline.run`.
        on_repetition: called with each repetition after it is drawn.

    Returns:
        The run, and the replay.
    """
    recorder = CleaningRecorder(pipeline.scene, config, then=on_repetition)
    url = recorder.viewer.start_live(port) if live else None
    if url is not None:
        announce(url)
    try:
        run = pipeline.run(calibration_source, on_repetition=recorder)
        written = recorder.viewer.write_html(html) if html is not None else None
    except BaseException:
        recorder.viewer.close()
        raise
    return run, Replay(recorder.viewer, written, url)


def sweep_table_view(scene: SweepScene) -> TableView:
    """The sweep table's top view: its colour and grain (the trash and dustpan are bodies)."""
    table = scene.table
    workspace = TableWorkspace(table.x_range, table.y_range, table.x_range, table.y_range, (table.height,))
    texture = TableTexture.plain(workspace, rgb=table.color, seed=scene.seed)
    return TableView(texture.image, np.zeros((0, 2)))


def sweep_viewer(
    outcome: SweepOutcome,
    config: ViewerConfig | None = None,
    *,
    canvas: Canvas | None = None,
    name: str = "scene",
    offset: tuple[float, float] = (0.0, 0.0),
) -> SceneViewer:
    """The KUKA, its table, the dustpan and the trash, with the sweep's step (:func:`sweep_step`)."""
    from tableclean.robots.kuka_lwr import KukaLwrModel

    scene = outcome.scene
    viewer = SceneViewer(
        KukaLwrModel(), scene.table, sweep_table_view(scene), config, canvas=canvas, name=name, offset=offset
    )
    viewer.set_trash(scene.trash, scene.dustpan)
    viewer.add_step(sweep_step(outcome))
    return viewer


def replay_sweep(
    outcome: SweepOutcome,
    *,
    html: str | Path | None = None,
    live: bool = False,
    port: int = DEFAULT_PORT,
    config: ViewerConfig | None = None,
    announce: Callable[[str], None] = _announce,
) -> Replay:
    """Replay a sweep (``SweepPipeline.run``'s outcome) as an HTML file and/or live.

    Args: as :func:`replay_cleaning_run`.

    Raises:
        ViewerError: the replay does not reproduce the outcome, or the live view cannot start.
    """
    return _finish(sweep_viewer(outcome, config), html, live, port, announce)


#: Spacing of the scenes of :func:`write_demo_replay` along y [m]: an iCub table (0.5 m) and
#: the KUKA's (0.8 m) with a metre to spare.
DEMO_SPACING = 1.2


def write_demo_replay(
    runs: Sequence[CleaningRun],
    sweep_outcome: SweepOutcome | None,
    path: str | Path,
    config: ViewerConfig | None = None,
) -> Path:
    """One replay HTML of several cleaning runs and a sweep, side by side along y, animated together.

    Args:
        runs: cleaning runs (each its own iCub and table), placed at y = 0, -1.2, -2.4 m ...
        sweep_outcome: a sweep, placed at y = +1.2 m; None for none.
        path: the HTML file.
        config: drawing settings.

    Returns:
        The file written.

    Raises:
        ViewerError: a replay does not reproduce its run.
    """
    cfg = config or ViewerConfig()
    canvas = Canvas(cfg.fps, cfg.timeout)
    viewers = []
    for k, run in enumerate(runs):
        recorder = CleaningRecorder(
            run.scene, cfg, canvas=canvas, name=f"{run.task}_{k}", offset=(0.0, -DEMO_SPACING * k)
        )
        for repetition in run.repetitions:
            recorder(repetition)
        viewers.append(recorder.viewer)
    if sweep_outcome is not None:
        viewers.append(
            sweep_viewer(sweep_outcome, cfg, canvas=canvas, name="sweep", offset=(0.0, DEMO_SPACING))
        )
    if not viewers:
        raise ViewerError("write_demo_replay needs at least one run or a sweep")
    # the row along y, seen from in front of the iCubs (-x) and above: its width fills the view
    targets = np.array([v.camera()[0] for v in viewers])
    spread = float(np.ptp(targets[:, 1])) + 1.0
    canvas.look_at(targets.mean(axis=0), spread * np.array([-0.55, 0.0, 0.4]))
    return canvas.write_html(path)


# --------------------------------------------------------------------------- command line

VIEW_TASKS = ("marker", "lentils", "sweep")


def add_view_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``tableclean view`` to ``parser``."""
    parser.add_argument(
        "--task",
        choices=VIEW_TASKS,
        default="marker",
        help="iCub wiping marker ink or pushing lentils (paper 1), or the KUKA sweep (paper 2); "
        "default marker",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the random scene (default 0)")
    parser.add_argument("--reps", type=int, default=2, help="iCub cleaning repetitions (default 2)")
    parser.add_argument("--arm", default="right", help="iCub arm, right or left (default right)")
    parser.add_argument(
        "--table-height", type=float, default=-0.10, help="iCub table height h_t [m] (default -0.10)"
    )
    parser.add_argument(
        "--checkpoint", help="planner checkpoint (default: the shipped GMM or Deep-DMP planner)"
    )
    parser.add_argument("--html", help="write the replay HTML here (default replay.html without --live)")
    parser.add_argument("--live", action="store_true", help="serve the live Meshcat viewer on 127.0.0.1")
    parser.add_argument(
        "--port", type=int, default=DEFAULT_PORT, help=f"first port tried (default {DEFAULT_PORT})"
    )
    parser.add_argument(
        "--hold",
        type=float,
        help="with --live, keep serving this many seconds (default: until Enter on a terminal; "
        "not at all without one)",
    )


def run_view(args: argparse.Namespace) -> int:
    """Run ``tableclean view``: clean or sweep a seeded scene with the shipped planners, and show it.

    Prints one line per repetition (or the sweep's outcome), the live URL and the HTML written.
    Returns 0.

    Raises:
        TrajectoryInputError: ``--reps`` < 1.
    """
    from tableclean.cleaning_pipeline import CleanConfig, load_gmm_planner, random_table_scene
    from tableclean.cleaning_pipeline import CleaningPipeline as Cleaning
    from tableclean.errors import TrajectoryInputError
    from tableclean.sweep_pipeline import SweepPipeline as Sweeping
    from tableclean.sweep_pipeline import load_ddmp_planner, random_sweep_start

    html = args.html if args.html is not None else (None if args.live else "replay.html")
    if html is not None:
        check_output_file(html, "--html")
    if args.live:
        check_port(args.port)
    if args.hold is not None and not (math.isfinite(args.hold) and args.hold >= 0):
        raise ViewerError(f"--hold must be a number of seconds >= 0; got {args.hold}")
    if args.task == "sweep":
        outcome = Sweeping(random_sweep_start(args.seed), load_ddmp_planner(args.checkpoint)).run()
        replay = replay_sweep(outcome, html=html, live=args.live, port=args.port)
        verdict = "in the dustpan" if outcome.success else "not in the dustpan"
        print(
            f"sweep, seed {args.seed}: trash {verdict}, {100 * outcome.final_distance:.1f} cm from the pan "
            f"centre; {replay.viewer.duration:.1f} s of animation"
        )
    else:
        if args.reps < 1:
            raise TrajectoryInputError(f"--reps must be >= 1; got {args.reps}")
        scene = random_table_scene(args.seed, args.task, args.arm, args.table_height)
        cleaning = Cleaning(
            scene, load_gmm_planner(args.checkpoint), None, CleanConfig(repetitions=args.reps)
        )

        def report(rep: Repetition) -> None:
            metric = (
                f"m1 {rep.m1_true:.1f} % ink left" if args.task == "marker" else f"m2 {rep.m2_true:.3f} m"
            )
            print(f"repetition {rep.number}: {metric}", flush=True)

        _, replay = replay_cleaning(cleaning, html=html, live=args.live, port=args.port, on_repetition=report)
    try:
        if replay.html is not None:
            print(f"wrote {replay.html} ({replay.html.stat().st_size / 1e6:.1f} MB); open it in a browser")
        if replay.url is not None:
            print(f"live viewer at {replay.url}", flush=True)
            replay.viewer.hold(args.hold)
    finally:
        replay.viewer.close()
    return 0
