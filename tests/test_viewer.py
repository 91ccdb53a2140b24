"""The Meshcat viewer (``tableclean.viewer``): replay HTML, a browser's screenshot of it, the live server."""

from __future__ import annotations

import argparse
import base64
import colorsys
import os
import re
import shutil
import socket
import subprocess
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any, NamedTuple

import cv2
import numpy as np
import pinocchio as pin
import pytest
import umsgpack

from tableclean.cleaning_pipeline import (
    CleanConfig,
    CleaningPipeline,
    CleaningRun,
    load_gmm_planner,
    random_table_scene,
)
from tableclean.errors import ViewerError
from tableclean.robots import KukaLwrModel
from tableclean.sweep_pipeline import SweepOutcome, SweepPipeline, load_ddmp_planner, random_sweep_start
from tableclean.viewer import (
    EXECUTED_RGB,
    PLANNED_RGB,
    ROBOT_ORANGE,
    TABLE_EDGE_RGB,
    CleaningReplayer,
    ReplayStep,
    SceneViewer,
    TableView,
    ViewerConfig,
    add_view_arguments,
    geometry_triangles,
    replay_cleaning,
    replay_cleaning_run,
    replay_sweep,
    run_view,
    sweep_step,
    sweep_table_view,
    visual_model,
    write_demo_replay,
)

coal = pytest.importorskip("coal")


class CleaningReplay(NamedTuple):
    pipeline: CleaningPipeline
    run: CleaningRun
    steps: tuple[ReplayStep, ...]
    viewer: SceneViewer
    html: Path


class SweepReplay(NamedTuple):
    outcome: SweepOutcome
    viewer: SceneViewer
    html: Path


@pytest.fixture(scope="module")
def cleaning(tmp_path_factory: pytest.TempPathFactory) -> CleaningReplay:
    """Two repetitions on the seeded lentil scene with the shipped GMM planner, replayed."""
    scene = random_table_scene(0, "lentils")
    pipeline = CleaningPipeline(scene, load_gmm_planner(None), None, CleanConfig(repetitions=2))
    html = tmp_path_factory.mktemp("clean") / "replay.html"
    run, replay = replay_cleaning(pipeline, html=html)
    assert replay.html == html and replay.url is None
    return CleaningReplay(pipeline, run, replay.viewer.steps, replay.viewer, html)


@pytest.fixture(scope="module")
def sweeping(tmp_path_factory: pytest.TempPathFactory) -> SweepReplay:
    outcome = SweepPipeline(random_sweep_start(0), load_ddmp_planner(None)).run()
    html = tmp_path_factory.mktemp("sweep") / "replay.html"
    replay = replay_sweep(outcome, html=html)
    return SweepReplay(outcome, replay.viewer, html)


def scene_commands(html: str) -> list[dict[str, Any]]:
    """The meshcat commands embedded in a static HTML page, decoded."""
    blobs = re.findall(r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"\)', html)
    return [umsgpack.unpackb(base64.b64decode(blob)) for blob in blobs]


def float_array(packed: Any) -> np.ndarray:
    """A numpy array meshcat packed into a msgpack extension (float32 here)."""
    assert packed["type"] == "Float32Array"
    return np.frombuffer(packed["array"].data, dtype=np.float32)


def objects_under(commands: list[dict[str, Any]], prefix: str) -> dict[str, dict[str, Any]]:
    return {
        c["path"]: c["object"] for c in commands if c["type"] == "set_object" and c["path"].startswith(prefix)
    }


def rgb_int(rgb: tuple[float, float, float]) -> int:
    r, g, b = (round(255 * c) for c in rgb)
    return (r << 16) | (g << 8) | b


# --------------------------------------------------------------------------- meshes


def test_primitives_become_closed_triangle_meshes_of_their_size() -> None:
    box_v, box_f = geometry_triangles(coal.Box(0.2, 0.4, 0.6))
    np.testing.assert_allclose(box_v.max(axis=0) - box_v.min(axis=0), [0.2, 0.4, 0.6])
    assert box_f.shape == (12, 3) and box_f.max() < len(box_v)
    cyl_v, _ = geometry_triangles(coal.Cylinder(0.05, 0.3), scale=np.array([1.0, 1.0, 2.0]))
    np.testing.assert_allclose(np.hypot(cyl_v[:, 0], cyl_v[:, 1]), 0.05)
    np.testing.assert_allclose([cyl_v[:, 2].min(), cyl_v[:, 2].max()], [-0.3, 0.3])  # along z, scaled
    sph_v, _ = geometry_triangles(coal.Sphere(0.1))
    np.testing.assert_allclose(np.linalg.norm(sph_v, axis=1), 0.1)
    with pytest.raises(ViewerError, match="meshes, boxes, cylinders and spheres"):
        geometry_triangles(coal.Capsule(0.1, 0.2))


def test_icub_meshes_are_the_urdf_triangles(cleaning: CleaningReplay) -> None:
    viewer = cleaning.viewer
    geometry = visual_model(cleaning.pipeline.robot)
    assert len(viewer.meshes) == geometry.ngeoms > 20
    for mesh, obj in zip(viewer.meshes, geometry.geometryObjects, strict=True):
        assert mesh.name == obj.name
        assert len(mesh.faces) == obj.geometry.num_tris > 0
        assert mesh.faces.max() < len(mesh.vertices)
    arm = {m.name for m in viewer.meshes if m.rgb == ROBOT_ORANGE}
    assert {"r_upper_arm_0", "r_forearm_0", "r_hand_0"} <= arm and "chest_0" not in arm


def test_robot_transforms_are_pinocchio_placements() -> None:
    robot = KukaLwrModel()
    table = sweep_table_view(random_sweep_start(0))
    viewer = SceneViewer(robot, random_sweep_start(0).table, table)
    q = robot.neutral() + np.linspace(-0.3, 0.3, robot.nq)
    viewer.set_configuration(q)
    commands = scene_commands(viewer.static_html())
    transforms = {
        c["path"]: np.array(c["matrix"]).reshape(4, 4).T for c in commands if c["type"] == "set_transform"
    }
    geometry = visual_model(robot)
    data, gdata = robot.model.createData(), geometry.createData()
    pin.forwardKinematics(robot.model, data, q)
    pin.updateGeometryPlacements(robot.model, data, geometry, gdata)
    for obj, placement in zip(geometry.geometryObjects, gdata.oMg, strict=True):
        np.testing.assert_allclose(
            transforms[f"/meshcat/tableclean/scene/robot/{obj.name}"], placement.homogeneous, atol=1e-12
        )
    # the brush tip (the tool frame) sits on the brush geometry's axis
    brush = transforms["/meshcat/tableclean/scene/robot/brush_0"]
    tool = robot.tool_pose(q)
    np.testing.assert_allclose(brush[:3, 2], tool[:3, 2], atol=1e-9)


# --------------------------------------------------------------------------- the replay HTML


def test_cleaning_replay_html_holds_robot_table_lentils_paths_and_animation(cleaning: CleaningReplay) -> None:
    html = cleaning.html.read_text(encoding="utf-8")
    assert "MeshCat.Viewer" in html and "http://" not in html.split("<script>")[0]
    commands = scene_commands(html)
    robot = objects_under(commands, "/meshcat/tableclean/scene/robot/")
    names = {m.name for m in cleaning.viewer.meshes}
    assert {p.rsplit("/", 1)[1] for p in robot} == names | {"sponge"}
    for obj in robot.values():
        geometry = obj["geometries"][0]
        assert geometry["type"] == "BufferGeometry"  # triangles, not DAE files
        assert len(float_array(geometry["data"]["attributes"]["position"])) > 0
    assert "DaeMeshGeometry" not in html and ".dae" not in html

    table = objects_under(commands, "/meshcat/tableclean/scene/table/")
    assert table["/meshcat/tableclean/scene/table/body"]["geometries"][0]["type"] == "BoxGeometry"
    # one textured top per state: the scene as given, then one after each repetition
    tops = [p for p in table if p.endswith("/top")]
    assert len(tops) == 1 + len(cleaning.run.repetitions)
    for path in tops:
        image = table[path]["images"][0]["url"]
        assert image.startswith("data:image/png;base64,")
        png = cv2.imdecode(
            np.frombuffer(base64.b64decode(image.split(",", 1)[1]), np.uint8), cv2.IMREAD_COLOR
        )
        assert png is not None and png.shape == (256, 256, 3)
    lentils = [p for p in table if p.endswith("/lentils")]
    assert len(lentils) == len(tops)  # lentil bodies in every state

    paths = objects_under(commands, "/meshcat/tableclean/scene/paths/")
    assert len(paths) == 2 * len(cleaning.run.repetitions)
    for rep in cleaning.run.repetitions:
        for name, xy, rgb in (
            ("planned", rep.planned, PLANNED_RGB),
            ("executed", rep.executed, EXECUTED_RGB),
        ):
            line = paths[f"/meshcat/tableclean/scene/paths/step_{rep.number - 1}/{name}"]
            assert line["object"]["type"] == "Line"
            assert line["materials"][0]["color"] == rgb_int(rgb)
            points = float_array(line["geometries"][0]["data"]["attributes"]["position"]).reshape(-1, 3)
            np.testing.assert_allclose(points[:, :2], xy, atol=1e-6)
            np.testing.assert_allclose(points[:, 2], cleaning.run.scene.table.height + 0.003, atol=1e-6)

    animations = [c for c in commands if c["type"] == "set_animation"]
    assert len(animations) == 1
    clips = {a["path"]: a["clip"] for a in animations[0]["animations"]}
    arm = clips["/meshcat/tableclean/scene/robot/r_forearm_0"]
    keys = next(t for t in arm["tracks"] if t["name"] == ".position")["keys"]
    assert len(keys) == round(cleaning.viewer.duration * arm["fps"])
    moved = np.ptp(np.array([k["value"] for k in keys]), axis=0)
    assert moved.max() > 0.05  # the forearm travels during the wipes
    # the states switch: state 0 shows during repetition 1, state 1 during repetition 2
    visible = next(
        t for t in clips["/meshcat/tableclean/scene/table/state_1"]["tracks"] if t["name"] == ".visible"
    )
    assert [k["value"] for k in visible["keys"]][:2] == [False, True]


def test_cleaning_steps_are_the_executed_joints_and_the_table_after(cleaning: CleaningReplay) -> None:
    truth = cleaning.pipeline.truth
    before = cleaning.viewer.states[0]
    assert before is not None
    home = cleaning.pipeline.q_home
    for step, rep in zip(cleaning.steps, cleaning.run.repetitions, strict=True):
        # from home and back: the animation is continuous from one repetition to the next
        np.testing.assert_array_equal(step.q[0], home)
        np.testing.assert_array_equal(step.q[-1], home)
        tool = np.array([truth.tool_pose(q)[:2, 3] for q in step.q])
        start = int(np.flatnonzero((tool == rep.executed[0]).all(axis=1))[0])
        # the same joints, bit for bit: the wipe and the lift, then the motion home
        np.testing.assert_array_equal(tool[start : start + len(rep.executed)], rep.executed)
        assert start + len(rep.executed) < len(step.q)
        assert step.table_after is not None
        moved = np.abs(step.table_after.image.astype(int) - before.image.astype(int)).max(axis=2) > 30
        assert moved.sum() > 100  # the wipe changed the table
        assert len(step.table_after.lentils) > 0
    final = cleaning.steps[-1].table_after
    assert final is not None
    world = cleaning.pipeline.world
    np.testing.assert_array_equal(final.lentils, np.vstack([p.positions[p.on_table] for p in world.lentils]))


def test_a_finished_run_replays_as_it_was_recorded_live(cleaning: CleaningReplay) -> None:
    replay = replay_cleaning_run(cleaning.run)
    assert replay.html is None and replay.url is None
    for again, live in zip(replay.viewer.steps, cleaning.steps, strict=True):
        np.testing.assert_array_equal(again.q, live.q)
        assert again.table_after is not None and live.table_after is not None
        np.testing.assert_array_equal(again.table_after.image, live.table_after.image)


def test_a_replay_that_does_not_reproduce_its_run_is_refused(cleaning: CleaningReplay) -> None:
    first = cleaning.run.repetitions[0]
    replayer = CleaningReplayer(cleaning.run.scene)
    with pytest.raises(ViewerError, match="expected 1, got 2"):
        replayer.step(cleaning.run.repetitions[1])
    with pytest.raises(ViewerError, match="does not give its executed sponge path"):
        replayer.step(first._replace(executed=first.executed + 1e-4))
    with pytest.raises(ViewerError, match="leaves another table"):
        replayer.step(first._replace(lentils_fallen=first.lentils_fallen + 1))


def test_demo_replay_shows_every_scene_side_by_side(
    cleaning: CleaningReplay, sweeping: SweepReplay, tmp_path: Path
) -> None:
    html = write_demo_replay([cleaning.run], sweeping.outcome, tmp_path / "replay.html")
    commands = scene_commands(html.read_text(encoding="utf-8"))
    assert objects_under(commands, "/meshcat/tableclean/lentils_0/robot/")
    assert objects_under(commands, "/meshcat/tableclean/sweep/robot/")
    roots = {c["path"]: c["matrix"] for c in commands if c["type"] == "set_transform"}
    assert roots["/meshcat/tableclean/sweep"][13] == pytest.approx(1.2)  # the KUKA 1.2 m along +y
    animations = [c for c in commands if c["type"] == "set_animation"]
    assert len(animations) == 1
    paths = {a["path"] for a in animations[0]["animations"]}
    assert "/meshcat/tableclean/lentils_0/robot/r_forearm_0" in paths
    assert "/meshcat/tableclean/sweep/trash" in paths


def test_sweep_replay_moves_the_trash_as_the_physics_did(sweeping: SweepReplay) -> None:
    step = sweeping.viewer.steps[0]
    outcome = sweeping.outcome
    assert step.trash is not None and len(step.trash) == len(step.q)
    np.testing.assert_allclose(step.trash[0], outcome.scene.trash.position)
    np.testing.assert_allclose(step.trash[-1], outcome.final_position, atol=1e-9)
    again = sweep_step(outcome)  # deterministic
    np.testing.assert_array_equal(again.q, step.q)
    np.testing.assert_array_equal(again.trash, step.trash)
    robot = KukaLwrModel()
    np.testing.assert_array_equal(step.q[0], robot.neutral())  # from the neutral posture and back
    np.testing.assert_array_equal(step.q[-1], robot.neutral())
    tool = np.array([robot.tool_pose(q)[:2, 3] for q in step.q])
    start = int(np.flatnonzero((tool == outcome.executed[0, :2]).all(axis=1))[0])
    # the sweep and the lift, bit for bit; the trash rests from the lift's end on
    np.testing.assert_array_equal(tool[start : start + len(outcome.executed)], outcome.executed[:, :2])
    assert (step.trash[start + len(outcome.executed) :] == outcome.final_position).all()
    commands = scene_commands(sweeping.html.read_text(encoding="utf-8"))
    clips = {a["path"]: a["clip"] for c in commands if c["type"] == "set_animation" for a in c["animations"]}
    keys = next(t for t in clips["/meshcat/tableclean/scene/trash"]["tracks"] if t["name"] == ".position")[
        "keys"
    ]
    np.testing.assert_allclose(keys[-1]["value"][:2], outcome.final_position, atol=1e-9)
    assert objects_under(commands, "/meshcat/tableclean/scene/dustpan/")


def test_steps_of_the_wrong_shape_are_refused(sweeping: SweepReplay) -> None:
    step = sweeping.viewer.steps[0]
    with pytest.raises(ViewerError, match=r"q must be \(T, 7\)"):
        sweeping.viewer.add_step(step._replace(q=step.q[:, :6]))
    with pytest.raises(ViewerError, match="uint8 RGB"):
        sweeping.viewer.add_step(
            step._replace(table_after=TableView(np.zeros((4, 4), np.uint8), np.zeros((0, 2))))
        )
    with pytest.raises(ViewerError, match="trash must be"):
        sweeping.viewer.add_step(step._replace(trash=step.trash[:5] if step.trash is not None else None))


def test_view_command_writes_a_sweep_replay(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    parser = argparse.ArgumentParser()
    add_view_arguments(parser)
    html = tmp_path / "sweep.html"
    assert run_view(parser.parse_args(["--task", "sweep", "--html", str(html)])) == 0
    out = capsys.readouterr().out
    assert f"wrote {html}" in out and "sweep, seed 0" in out
    assert html.stat().st_size > 1_000_000  # the three.js viewer and the scene


def test_view_command_serves_live_and_returns_when_headless(capsys: pytest.CaptureFixture[str]) -> None:
    parser = argparse.ArgumentParser()
    add_view_arguments(parser)
    assert run_view(parser.parse_args(["--task", "sweep", "--live", "--port", "7300"])) == 0
    out = capsys.readouterr()
    url = re.search(r"live viewer at (http://127\.0\.0\.1:\d+/static/)", out.out)
    assert url is not None and "wrote" not in out.out  # --live alone writes no HTML
    assert f"Meshcat viewer: {url.group(1)}" in out.err
    assert not any(t.name == "tableclean-meshcat" for t in threading.enumerate())  # closed again


# --------------------------------------------------------------------------- a browser's screenshot


def chromium() -> str:
    """The chromium binary; skip when there is none, unless in CI (env CI set), where it must exist."""
    for name in ("chromium", "chromium-browser"):
        found = shutil.which(name)
        if found:
            return found
    if os.environ.get("CI"):
        pytest.fail("chromium is not installed; CI must install it (.ci/run does: apt-get install chromium)")
    pytest.skip("chromium is not installed (set CI to make this a failure)")


def table_pixels(image: np.ndarray) -> int:
    """Pixels of the table: its light textured top, or the plain table colour the top shows
    while software WebGL on a loaded machine has not decoded the texture yet."""
    pixels = image.astype(int)
    textured = np.all(np.abs(pixels - (235, 235, 228)) < 40, axis=2)
    plain = np.all(np.abs(pixels - np.round(255 * np.asarray(TABLE_EDGE_RGB))) < 25, axis=2)
    return int(np.count_nonzero(textured | plain))


def screenshot(html: Path, tmp_path: Path, name: str) -> np.ndarray:
    """Render ``html`` in headless chromium (software WebGL); the (600, 800, 3) RGB image."""
    png = tmp_path / f"{name}.png"
    args = [
        chromium(),
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        # WebGL on SwiftShader without a GPU: chromium deprecates falling back to it silently
        "--enable-unsafe-swiftshader",
        "--disable-background-networking",
        f"--user-data-dir={tmp_path / f'profile_{name}'}",
        f"--screenshot={png}",
        "--window-size=800,600",
        # 3 s of page time: under load the meshes, decoded in real time, may not be drawn sooner
        "--virtual-time-budget=3000",
        html.resolve().as_uri(),
    ]
    run = subprocess.run(args, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0 and png.is_file(), run.stderr[-2000:]
    image = cv2.imread(str(png), cv2.IMREAD_COLOR)
    assert image is not None and image.shape == (600, 800, 3)
    return np.asarray(image[..., ::-1])


def orange_pixels(image: np.ndarray) -> int:
    """Pixels of the robot's orange, lit or shaded: hue within 12 deg of it, saturated, not dark."""
    hsv = cv2.cvtColor(image, cv2.COLOR_RGB2HSV_FULL).astype(float)  # hue in [0, 255]
    target = 255 * colorsys.rgb_to_hsv(*ROBOT_ORANGE)[0]
    near = np.abs(hsv[..., 0] - target) < 255 * 12 / 360
    return int(np.count_nonzero(near & (hsv[..., 1] > 0.75 * 255) & (hsv[..., 2] > 0.35 * 255)))


def without_robot(html: str) -> str:
    """The page with the robot's set_object commands taken out."""

    def keep(match: re.Match[str]) -> str:
        command = umsgpack.unpackb(base64.b64decode(match.group(1)))
        robot = command["type"] == "set_object" and command["path"].startswith(
            "/meshcat/tableclean/scene/robot/"
        )
        return "" if robot else match.group(0)

    pattern = r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"\)[^;]*;'
    return re.sub(pattern, keep, html)


def test_browser_screenshot_of_the_replay_shows_the_robot(
    cleaning: CleaningReplay, sweeping: SweepReplay, tmp_path: Path
) -> None:
    icub = screenshot(cleaning.html, tmp_path, "icub")
    kuka = screenshot(sweeping.html, tmp_path, "kuka")
    # the control: the same replay without the robot's objects
    control_html = tmp_path / "no_robot.html"
    control_html.write_text(without_robot(cleaning.html.read_text(encoding="utf-8")), encoding="utf-8")
    control = screenshot(control_html, tmp_path, "control")
    for image in (icub, kuka, control):
        assert image.reshape(-1, 3).std(axis=0).min() > 10  # a drawn canvas, not a blank page
        assert table_pixels(image) > 5000  # the light table top
    assert orange_pixels(icub) > 800  # the cleaning arm
    assert orange_pixels(kuka) > 5000  # the whole KUKA
    assert orange_pixels(control) < 20


# --------------------------------------------------------------------------- live mode


def children_of(pid: int) -> list[int]:
    """Processes whose parent is ``pid`` (Linux /proc)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                found.append(int(entry.name))
    return found


def test_live_viewer_serves_on_loopback_moves_off_a_taken_port_and_shuts_down() -> None:
    robot = KukaLwrModel()
    scene = random_sweep_start(0)
    viewer = SceneViewer(robot, scene.table, sweep_table_view(scene))
    children = children_of(os.getpid())
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        url = viewer.start_live(port)
    match = re.fullmatch(r"http://127\.0\.0\.1:(\d+)/static/", url)
    assert match is not None, url
    served = int(match.group(1))
    assert served != port and served > port
    with urllib.request.urlopen(url, timeout=10) as page:
        assert page.status == 200 and b"meshcat" in page.read().lower()
    # drawing after the start reaches the server: its scene is the viewer's own
    viewer.set_configuration(robot.neutral() + 0.2)
    window = viewer.canvas._windows.live
    assert window is not None
    window.socket.send(b"get_scene")
    served_html = window.socket.recv().decode("utf-8")
    assert scene_commands(served_html) == scene_commands(viewer.static_html())
    start = time.perf_counter()
    viewer.hold()  # stdin is not a terminal under pytest: returns at once
    assert time.perf_counter() - start < 1.0
    assert children_of(os.getpid()) == children  # a thread, no server process
    viewer.close()
    assert viewer.canvas.url is None
    assert not any(t.name == "tableclean-meshcat" for t in threading.enumerate())
    with pytest.raises(urllib.error.URLError):
        urllib.request.urlopen(url, timeout=5)
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as again:
        # nothing listens there any more (SO_REUSEADDR: the closed GET may sit in TIME_WAIT)
        again.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        again.bind(("127.0.0.1", served))
        again.listen()
    viewer.close()  # closing twice is fine


def test_a_dead_live_server_never_blocks_the_run() -> None:
    robot = KukaLwrModel()
    scene = random_sweep_start(0)
    viewer = SceneViewer(robot, scene.table, sweep_table_view(scene), ViewerConfig(timeout=0.5))
    viewer.start_live(7000)
    assert viewer.canvas.server is not None
    viewer.canvas.server.close()  # the server goes away, the viewer does not know yet
    start = time.perf_counter()
    with pytest.warns(UserWarning, match="did not answer"):
        viewer.set_configuration(robot.neutral())
    viewer.set_configuration(robot.neutral())  # recording only, at once
    assert time.perf_counter() - start < 3.0
    assert not viewer.canvas.live  # the live view stopped; the record goes on
    transforms = [c for c in scene_commands(viewer.static_html()) if c["type"] == "set_transform"]
    assert any(c["path"] == "/meshcat/tableclean/scene/robot/lwr_link_7_0" for c in transforms)
    viewer.close()


def test_table_views_must_cover_the_table() -> None:
    scene = random_sweep_start(0)
    view = sweep_table_view(scene)
    assert isinstance(view, TableView)
    rows, cols = view.image.shape[:2]
    (x0, x1), (y0, y1) = scene.table.x_range, scene.table.y_range
    assert (rows, cols) == (round((x1 - x0) / 0.001), round((y1 - y0) / 0.001))
