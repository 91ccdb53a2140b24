"""The closed loop of paper 1 (``tableclean.cleaning_pipeline``) with a tiny trained planner."""

from __future__ import annotations

import math
import pickle
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tableclean.cleaning_pipeline import (
    CleanConfig,
    CleaningPipeline,
    LearnedPathPlanner,
    Repetition,
    calibrate_scene,
    load_calibration,
    load_gmm_planner,
    load_table_scene,
    model_table_height,
    random_table_scene,
    write_outputs,
)
from tableclean.errors import (
    CalibrationFileError,
    CheckpointError,
    OutOfReachError,
    SceneError,
    UnknownArmError,
    UnknownRobotError,
)
from tableclean.learning.gmm_planner import GmmPlanner
from tableclean.learning.planner import Planner, load
from tableclean.robots import ICubArmModel
from tableclean.sim import random_sweep_scene, save_scene
from tableclean.sim.scene import RobotErrors
from tableclean.vision.table_calibration import TableCalibration

from tiny_planners import tiny_ddmp_checkpoint, tiny_gmm_checkpoint


@pytest.fixture(scope="module")
def planner() -> Planner[Any]:
    return load_gmm_planner(tiny_gmm_checkpoint())


@pytest.fixture(scope="module")
def marker_run() -> tuple[CleaningPipeline, list[Repetition]]:
    # The tiny planner learned from 28 demos with the floor in view, and on the table-only image
    # (the default, made for the shipped planner) it sees none of what it learned: show it all,
    # its input support too (on this scene, shown only its support it wipes nothing).
    whole = load_gmm_planner(tiny_gmm_checkpoint())
    assert isinstance(whole, GmmPlanner) and whole.input_support is not None
    whole.input_support = None
    pipeline = CleaningPipeline(
        random_table_scene(1, "marker", "right", -0.10), whole, config=CleanConfig(3, table_only=False)
    )
    return pipeline, list(pipeline.run().repetitions)


def test_m1_drops_over_repetitions_on_a_seeded_marker_scene(
    marker_run: tuple[CleaningPipeline, list[Repetition]],
) -> None:
    """Every repetition wipes some ink, whatever the planner. The tiny planner is no cleaner: its
    paths move by centimetres when its demos' labels move by hundredths of a millimetre (trained on
    the tiny set as the tracker made it before its clearance rows, it left 20 % here; on the set
    made with them, 97 %). The shipped planner cleans the scene."""
    _, reps = marker_run
    true_m1 = [r.m1_true for r in reps]
    assert all(b < a for a, b in zip([100.0, *true_m1], true_m1, strict=False))
    assert all(math.isnan(r.m2_true) and math.isnan(r.m2_segmented) for r in reps)
    shipped = CleaningPipeline(
        random_table_scene(1, "marker", "right", -0.10), load_gmm_planner(None), config=CleanConfig(3)
    )
    cleaned = list(shipped.run().repetitions)
    true_m1 = [r.m1_true for r in cleaned]
    assert all(b < a for a, b in zip([100.0, *true_m1], true_m1, strict=False))
    assert true_m1[-1] < 10.0  # 8.5 % after the first pass, 0.6 % after the third
    # the faint ink the first pass leaves is below the segmentation's threshold: 0 % seen from then on
    assert cleaned[-1].m1_segmented <= cleaned[0].m1_segmented < 100.0


def test_true_contact_force_stays_in_the_band_despite_kinematic_errors(
    marker_run: tuple[CleaningPipeline, list[Repetition]],
) -> None:
    pipeline, reps = marker_run
    for r in reps:
        assert 2.0 <= r.force_min <= r.force_max <= 10.0
        assert r.in_contact == 1.0
        assert r.tracking_error_mean < 1e-3
        # the model believes the table 1-1.5 cm higher than it is; the tracker aims there
        assert 0.008 < r.tracked_height - pipeline.table_height < 0.02


def test_repetitions_record_the_planned_and_executed_paths(
    marker_run: tuple[CleaningPipeline, list[Repetition]], tmp_path: Path
) -> None:
    pipeline, reps = marker_run
    r = reps[0]
    assert r.planned.shape == (200, 2) and r.executed.shape[1] == 2
    assert r.virtual_image.shape == (240, 320, 3) and r.virtual_image.dtype == np.uint8
    # G maps the image onto the model's frame; the true hand lands where the plan is, within 1 cm
    assert np.linalg.norm(r.executed[-1] - r.planned[-1]) < 0.01
    run = pipeline.run()
    files = write_outputs(run, tmp_path)
    assert {f.name for f in files} == {"rep_1.png", "rep_2.png", "rep_3.png", "metrics.png"}
    assert all(f.stat().st_size > 1000 for f in files)


def test_same_scene_and_calibration_repeat_exactly(
    marker_run: tuple[CleaningPipeline, list[Repetition]],
) -> None:
    pipeline, reps = marker_run
    again = CleaningPipeline(
        pipeline.scene, pipeline.planner, pipeline.calibration, pipeline.config
    ).repetition()
    assert again.m1_true == reps[0].m1_true
    assert again.m1_segmented == reps[0].m1_segmented
    np.testing.assert_array_equal(again.executed, reps[0].executed)


def test_lentil_scene_reports_m2_by_segmentation_and_ground_truth(planner: Planner[Any]) -> None:
    scene = random_table_scene(2, "lentils", "right", -0.05)
    run = CleaningPipeline(scene, planner, config=CleanConfig(1)).run()
    rep = run.repetitions[0]
    assert math.isfinite(rep.m2_true) and math.isfinite(rep.m2_segmented)
    assert abs(rep.m2_segmented - rep.m2_true) < 0.03
    assert math.isfinite(run.initial_m2_true) and math.isnan(rep.m1_true)


def test_model_table_height_is_the_true_height_without_kinematic_errors() -> None:
    scene = replace(random_table_scene(0, "marker", "right", -0.05), kinematic_errors=RobotErrors())
    calibration = calibrate_scene(ICubArmModel("right"), scene, views=1)
    assert model_table_height(calibration, np.array([[-0.3, 0.1]])) == pytest.approx(-0.05, abs=2e-4)


def test_unreachable_table_height_is_refused(planner: Planner[Any]) -> None:
    with pytest.raises(OutOfReachError, match="outside what the iCub reaches"):
        random_table_scene(0, "marker", "right", -0.30)
    scene = random_table_scene(0, "marker", "right", -0.10)
    low = replace(scene, table=replace(scene.table, height=-0.30))
    with pytest.raises(OutOfReachError, match="outside what the iCub reaches"):
        CleaningPipeline(low, planner)


def test_wrong_arm_robot_or_planner_kind_is_refused(planner: Planner[Any]) -> None:
    scene = random_table_scene(0, "marker", "right", -0.10)
    with pytest.raises(UnknownArmError, match="right arm"):
        CleaningPipeline(scene, planner, arm="left")
    with pytest.raises(UnknownArmError, match="one of right, left"):
        CleaningPipeline(scene, planner, arm="middle")
    with pytest.raises(UnknownRobotError, match="icub"):
        CleaningPipeline(scene, planner, robot="kuka")
    with pytest.raises(CheckpointError, match="needs a gmm planner"):
        CleaningPipeline(scene, load(tiny_ddmp_checkpoint()))


def test_missing_checkpoint_says_how_to_make_one(tmp_path: Path) -> None:
    with pytest.raises(CheckpointError, match="tableclean train --planner gmm"):
        load_gmm_planner(tmp_path / "none.pt")


def test_bad_scene_files_are_refused(tmp_path: Path) -> None:
    broken = tmp_path / "broken.json"
    broken.write_text('{"schema_version": 1, "robot": "icub", "dirt": [', encoding="utf-8")
    with pytest.raises(SceneError, match="not valid JSON"):
        load_table_scene(broken)
    sweep = tmp_path / "sweep.json"
    save_scene(random_sweep_scene(0), sweep)
    with pytest.raises(SceneError, match="tableclean sweep"):
        load_table_scene(sweep)


def test_calibration_of_another_height_is_refused(
    marker_run: tuple[CleaningPipeline, list[Repetition]], tmp_path: Path
) -> None:
    pipeline, _ = marker_run
    path = pipeline.calibration.save(tmp_path / "calibration.json")
    assert isinstance(load_calibration(path, pipeline.scene), TableCalibration)
    other = replace(pipeline.scene, table=replace(pipeline.scene.table, height=-0.05))
    with pytest.raises(CalibrationFileError, match="one height only"):
        load_calibration(path, other)


def test_the_other_arm_plans_through_the_sagittal_mirror(planner: Planner[Any]) -> None:
    from tableclean.vision.virtual_camera import VIRTUAL_FRAME

    scene = random_table_scene(3, "marker", "left", -0.10)
    pipeline = CleaningPipeline(scene, planner, config=CleanConfig(table_only=False))
    assert pipeline.eye == "left"  # the planner's right eye, mirrored with the arm
    image = pipeline.image
    expected = np.asarray(planner.plan(VIRTUAL_FRAME.mirror_image(image)).trajectory) * [1.0, -1.0]
    np.testing.assert_allclose(pipeline.plan(image), expected, atol=1e-9)
    same_arm = CleaningPipeline(scene, planner, config=CleanConfig(planner_arm="left", table_only=False))
    np.testing.assert_allclose(same_arm.plan(image), np.asarray(planner.plan(image).trajectory), atol=1e-9)
    # the follow-up planner of `generate` mirrors the same way, also after pickling (spawn workers)
    learned = LearnedPathPlanner(planner, "left")
    np.testing.assert_allclose(learned.plan_path(image), expected, atol=1e-9)
    np.testing.assert_allclose(pickle.loads(pickle.dumps(learned)).plan_path(image), expected, atol=1e-6)
    with pytest.raises(CheckpointError, match="gmm planner"):
        LearnedPathPlanner(load(tiny_ddmp_checkpoint()), "left")


def test_the_planner_sees_the_table_only_unless_told_otherwise(planner: Planner[Any]) -> None:
    from tableclean.sim.scene_rendering import table_mask_virtual

    scene = random_table_scene(4, "marker", "right", -0.15)
    pipeline = CleaningPipeline(scene, planner)
    image = pipeline.image
    on_table = table_mask_virtual(scene.table, inset_px=0.0)
    assert image[~on_table].max() > 50  # the floor around a low table is in view
    masked = np.where(on_table[:, :, None], image, np.uint8(0))
    expected = np.asarray(planner.plan(masked).trajectory)
    np.testing.assert_allclose(pipeline.plan(image), expected, atol=1e-9)
    whole = CleaningPipeline(
        scene, planner, calibration=pipeline.calibration, config=CleanConfig(table_only=False)
    )
    np.testing.assert_allclose(whole.plan(image), np.asarray(planner.plan(image).trajectory), atol=1e-9)


def test_eye_for_mirrors_the_planner_eye_unless_one_is_given() -> None:
    assert CleanConfig().eye_for("right") == "right"
    assert CleanConfig().eye_for("left") == "left"
    assert CleanConfig(eye="right").eye_for("left") == "right"
    with pytest.raises(UnknownArmError, match="planner_arm"):
        CleanConfig(planner_arm="middle")


class _FirstPathThenAnother:
    """A path planner that gives the teacher's wipe of the scene first, then a path beside it."""

    name = "first path, then another"

    def __init__(self, first: np.ndarray, later: np.ndarray) -> None:
        self.first, self.later, self.calls = first, later, 0

    def plan_path(self, image: np.ndarray) -> np.ndarray:
        self.calls += 1
        return self.first if self.calls == 1 else self.later


@pytest.mark.parametrize("repeat", [True, False])
def test_a_table_that_looks_clean_is_wiped_again_along_the_earlier_path(repeat: bool) -> None:
    from tableclean.sim.wipe_teacher import TeacherConfig, demonstrate

    scene = random_table_scene(5, "marker", "right", -0.10)
    first = np.asarray(demonstrate(scene, np.random.default_rng(0), TeacherConfig(variability=0.0)).points)
    planner = _FirstPathThenAnother(first, first + np.array([0.0, 0.08]))  # 8 cm beside the stain
    pipeline = CleaningPipeline(scene, planner, config=CleanConfig(3, repeat_when_clean=repeat))
    reps = pipeline.run().repetitions
    # one pass leaves faint ink the segmentation no longer sees, under the wipe that left it
    assert reps[0].m1_segmented == 0.0 and reps[0].m1_true > 2.0
    assert [r.repeated for r in reps] == [False, repeat, repeat]
    if repeat:
        assert planner.calls == 1
        np.testing.assert_array_equal(reps[2].planned, first)
        assert reps[2].m1_true < 0.1 * reps[0].m1_true
    else:
        assert planner.calls == 3
        assert reps[2].m1_true > 0.9 * reps[0].m1_true  # the planner's other path misses it
    assert pipeline.looks_clean()


def test_the_earlier_paths_are_wiped_again_in_turn() -> None:
    from tableclean.sim.wipe_teacher import TeacherConfig, demonstrate

    scene = random_table_scene(5, "marker", "right", -0.10)
    wipe = np.asarray(demonstrate(scene, np.random.default_rng(0), TeacherConfig(variability=0.0)).points)
    beside = wipe + np.array([0.0, 0.08])
    planner = _FirstPathThenAnother(beside, wipe)  # misses the stain, then wipes it
    reps = CleaningPipeline(scene, planner, config=CleanConfig(5)).run().repetitions
    assert reps[0].m1_segmented > 50.0 and reps[1].m1_segmented == 0.0  # the table looks clean after two
    assert [r.repeated for r in reps] == [False, False, True, True, True] and planner.calls == 2
    for rep, path in zip(reps, (beside, wipe, beside, wipe, beside), strict=True):
        np.testing.assert_array_equal(rep.planned, path)
    assert reps[3].m1_true < 0.5 * reps[1].m1_true  # the wipe again takes the faint ink it left
