"""Tests of the scene description: JSON round trips, validation with field paths, versions."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tableclean.errors import SceneError, SceneVersionError, TableCleanError
from tableclean.sim.scene import (
    SCHEMA_VERSION,
    CameraPose,
    Distractor,
    Dustpan,
    FiducialMarker,
    LentilSet,
    Lighting,
    MarkerStroke,
    RobotErrors,
    SweepScene,
    TableScene,
    TrashObject,
    load_scene,
    save_scene,
    scene_from_dict,
    scene_from_json,
    scene_to_dict,
    scene_to_json,
)


def table_scene() -> TableScene:
    """A scene with every kind of part: two strokes, lentils, two distractors, errors."""
    t = np.linspace(0.0, 1.0, 8)
    stroke = MarkerStroke(
        tuple(map(tuple, np.column_stack([-0.3 + 0.03 * t, 0.1 + 0.02 * np.sin(6 * t)]).tolist())),
        0.004,
        (20, 40, 170),
    )
    return TableScene(
        dirt=(
            stroke,
            MarkerStroke(((-0.32, 0.12), (-0.31, 0.13)), 0.005, (185, 25, 35)),
            LentilSet(
                ((-0.25, 0.15), (-0.255, 0.151), (-0.26, 0.149), (-0.251, 0.16)), 0.0035, (125, 105, 45)
            ),
        ),
        distractors=(
            Distractor("rectangle", (-0.3, -0.1), (0.05, 0.02), (220, 225, 240), 0.4),
            Distractor("ellipse", (-0.8, 0.0), (0.3, 0.4), (190, 20, 30)),
        ),
        lighting=Lighting(0.9, (1.05, 1.0, 0.95)),
        kinematic_errors=RobotErrors({"torso_pitch": 0.026, "neck_yaw": -0.02}, fx_scale=1.03, cy_shift=2.0),
        arm="right",
        seed=7,
    )


def sweep_scene(marker: bool = True) -> SweepScene:
    return SweepScene(
        trash=TrashObject("box", (0.05, 0.03), (0.55, -0.05), (200, 30, 30), 0.3),
        dustpan=Dustpan((0.55, 0.30), yaw=math.pi / 2),
        marker=FiducialMarker(3, 0.025, (0.0, 0.005)) if marker else None,
        seed=11,
    )


def mutated(path: str, value: Any, scene: TableScene | SweepScene | None = None) -> dict[str, Any]:
    """The scene's JSON dict with the value at a dotted path (list indices as ints) set or deleted."""
    data = scene_to_dict(scene if scene is not None else table_scene())
    data = json.loads(json.dumps(data))
    keys: list[str | int] = [int(k) if k.isdigit() else k for k in path.split(".")]
    node: Any = data
    for key in keys[:-1]:
        node = node[key]
    if value is _DELETE:
        del node[keys[-1]]
    else:
        node[keys[-1]] = value
    return data


_DELETE = object()


def test_table_scene_round_trips_through_json_text() -> None:
    scene = table_scene()
    assert scene_from_json(scene_to_json(scene)) == scene


@pytest.mark.parametrize("marker", [True, False])
def test_sweep_scene_round_trips_through_json_text(marker: bool) -> None:
    scene = sweep_scene(marker)
    back = scene_from_json(scene_to_json(scene))
    assert back == scene
    assert isinstance(back, SweepScene)
    assert (back.marker is None) is not marker


def test_save_and_load_round_trip_and_leave_no_temporary_file(tmp_path: Path) -> None:
    path = tmp_path / "scenes" / "s.json"
    save_scene(table_scene(), path)
    save_scene(sweep_scene(), path)  # overwrite in place
    assert load_scene(path) == sweep_scene()
    assert [p.name for p in path.parent.iterdir()] == ["s.json"]


def test_json_carries_version_and_kind_first() -> None:
    data = json.loads(scene_to_json(table_scene()))
    assert list(data)[:2] == ["schema_version", "kind"]
    assert data["schema_version"] == SCHEMA_VERSION
    assert data["kind"] == "icub_table"
    assert data["dirt"][2]["kind"] == "lentils"


@pytest.mark.parametrize(
    ("path", "value", "field"),
    [
        ("dirt.0.points.5", [3.0, 0.0], "dirt[0].points[5]"),
        ("dirt.0.points.5", [0.0, "a"], "dirt[0].points[5][1]"),
        ("dirt.0.points.5", [0.0], "dirt[0].points[5]"),
        ("dirt.1.points.1", [-0.3, 0.4], "dirt[1].points[1]"),  # off the table
        ("dirt.2.centers.3", [-0.75, 0.0], "dirt[2].centers[3]"),  # off the table
        ("dirt.0.width", "thick", "dirt[0].width"),
        ("dirt.0.width", 0.5, "dirt[0].width"),  # 50 cm: not metres of a marker
        ("dirt.0.width", True, "dirt[0].width"),
        ("dirt.0.color.1", 300, "dirt[0].color[1]"),
        ("dirt.0.color", [1, 2], "dirt[0].color"),
        ("dirt.0.kind", "crumbs", "dirt[0].kind"),
        ("dirt.0.width", _DELETE, "dirt[0].width"),
        ("dirt.0.thickness", 0.004, "dirt[0].thickness"),
        ("dirt.2.radius", 0.05, "dirt[2].radius"),
        ("table.colr", [1, 2, 3], "table.colr"),
        ("table.height", -3.0, "table.height"),
        ("distractors.1.shape", "star", "distractors[1].shape"),
        ("distractors.0.center", [0.0, 2.5], "distractors[0].center"),
        ("lighting.tint.2", -1.0, "lighting.tint[2]"),
        ("kinematic_errors.joint_offsets.torso_pitch", 0.5, "kinematic_errors.joint_offsets.torso_pitch"),
        ("kinematic_errors.fx_scale", 2.0, "kinematic_errors.fx_scale"),
        ("arm", "middle", "arm"),
        ("seed", -1, "seed"),
        ("seed", 1.5, "seed"),
        ("colour", "red", "colour"),
        ("dirt", {"points": []}, "dirt"),
    ],
)
def test_bad_table_scene_is_rejected_with_the_field_named(path: str, value: Any, field: str) -> None:
    with pytest.raises(SceneError) as info:
        scene_from_dict(mutated(path, value))
    assert info.value.field == field
    assert str(info.value).startswith(field + ":")


@pytest.mark.parametrize(
    ("path", "value", "field"),
    [
        ("trash.position", [1.5, 0.0], "trash.position"),  # off the KUKA table
        ("trash.shape", "banana", "trash.shape"),
        ("trash.size.0", 0.5, "trash.size[0]"),
        ("dustpan.depth", "deep", "dustpan.depth"),
        ("marker.size", 0.5, "marker.size"),
        ("marker.marker_id", -2, "marker.marker_id"),
        ("camera.up", [0.0, 0.0, 0.0], "camera.up"),
        ("camera.width", 640.5, "camera.width"),
        ("robot", "icub", "robot"),
        ("trash", _DELETE, "trash"),
    ],
)
def test_bad_sweep_scene_is_rejected_with_the_field_named(path: str, value: Any, field: str) -> None:
    with pytest.raises(SceneError) as info:
        scene_from_dict(mutated(path, value, sweep_scene()))
    assert info.value.field == field


def test_point_three_metres_away_names_the_unit() -> None:
    with pytest.raises(SceneError, match="metres"):
        scene_from_dict(mutated("dirt.0.points.5", [3.0, 0.0]))


@pytest.mark.parametrize("version", [SCHEMA_VERSION - 1, SCHEMA_VERSION + 1, "1", None, True])
def test_other_schema_version_is_refused(version: object) -> None:
    data = scene_to_dict(table_scene())
    data["schema_version"] = version
    with pytest.raises(SceneVersionError, match=f"reads scene schema version {SCHEMA_VERSION}"):
        scene_from_dict(data)


def test_missing_schema_version_is_refused() -> None:
    data = scene_to_dict(table_scene())
    del data["schema_version"]
    with pytest.raises(SceneVersionError):
        scene_from_dict(data)


def test_load_names_the_file_and_refuses_non_json(tmp_path: Path) -> None:
    path = tmp_path / "bad.json"
    path.write_text("{not json")
    with pytest.raises(SceneError, match=r"bad\.json.*not valid JSON"):
        load_scene(path)
    path.write_text(json.dumps({**scene_to_dict(table_scene()), "schema_version": 99}))
    with pytest.raises(SceneVersionError, match=r"bad\.json"):
        load_scene(path)
    with pytest.raises(SceneError, match="cannot read"):
        load_scene(tmp_path / "missing.json")


def test_scene_error_is_a_tableclean_value_error() -> None:
    assert issubclass(SceneError, TableCleanError)
    assert issubclass(SceneError, ValueError)


def test_dataclasses_validate_when_built_in_code() -> None:
    with pytest.raises(SceneError, match="points"):
        MarkerStroke(((-0.3, 0.1),), 0.004, (0, 0, 0))
    with pytest.raises(SceneError) as info:
        TableScene(dirt=(LentilSet(((-0.3, 0.1), (-0.3, 0.3)), 0.0035, (1, 2, 3)),))
    assert info.value.field == "dirt[0].centers[1]"
    with pytest.raises(SceneError, match="dirt\\[0\\]"):
        TableScene(dirt=("not dirt",))  # type: ignore[arg-type]


def test_values_are_normalised_to_plain_tuples() -> None:
    stroke = MarkerStroke(np.array([[-0.3, 0.1], [-0.29, 0.1]]), np.float32(0.004), np.array([1, 2, 3]))  # type: ignore[arg-type]
    assert stroke.points == ((-0.3, 0.1), (-0.29, 0.1))
    assert isinstance(stroke.width, float) and stroke.color == (1, 2, 3)
    assert stroke.points_array().shape == (2, 2)


def test_corner_o_is_largest_x_and_largest_y() -> None:
    assert table_scene().corner_o == pytest.approx((-0.20, 0.25))


def test_dustpan_contains_its_rotated_rectangle() -> None:
    pan = Dustpan((0.55, 0.30), yaw=math.pi / 2, depth=0.12, width=0.20)
    inside = pan.contains(np.array([[0.55, 0.30], [0.64, 0.25], [0.46, 0.35]]))
    outside = pan.contains(np.array([[0.55, 0.23], [0.66, 0.30], [0.55, 0.37]]))
    assert inside.all() and not outside.any()


def test_default_camera_looks_down_at_the_table() -> None:
    cam = CameraPose()
    T = cam.T_world_camera()
    R = T[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    axis = np.subtract(cam.look_at, cam.position)
    np.testing.assert_allclose(R[:, 2], axis / np.linalg.norm(axis), atol=1e-12)
    assert R[2, 2] < -0.5  # optical axis points down


@settings(max_examples=40, deadline=None)
@given(
    points=st.lists(
        st.tuples(st.floats(-0.70, -0.20, allow_nan=False), st.floats(-0.25, 0.25, allow_nan=False)),
        min_size=2,
        max_size=30,
    ),
    width=st.floats(5e-4, 0.03, allow_nan=False),
    color=st.tuples(st.integers(0, 255), st.integers(0, 255), st.integers(0, 255)),
    seed=st.integers(0, 2**63 - 1),
)
def test_any_valid_stroke_scene_round_trips_exactly(
    points: list[tuple[float, float]], width: float, color: tuple[int, int, int], seed: int
) -> None:
    scene = TableScene(dirt=(MarkerStroke(tuple(points), width, color),), seed=seed)
    assert scene_from_json(scene_to_json(scene)) == scene


def test_corner_o_of_the_left_arm_is_the_mirror_corner() -> None:
    from dataclasses import replace

    assert replace(table_scene(), arm="left").corner_o == pytest.approx((-0.20, -0.25))
