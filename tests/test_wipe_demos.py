"""iCub demonstrations through the tracker, and the resumable, worker-count-independent data-set driver."""

from __future__ import annotations

import tempfile
from dataclasses import replace
from pathlib import Path

import cv2
import h5py
import numpy as np
import pytest

from tableclean.errors import DatasetError, GenerationError
from tableclean.learning.demo_dataset import DatasetWriter, DemoDataset, WipeDemo
from tableclean.robots.icub import ICUB_TABLE_X, ICUB_TABLE_Y
from tableclean.sim import SpongePath, TableWorld, world_metrics
from tableclean.sim.scene import TableScene
from tableclean.sim.scene_rendering import SceneRenderer, table_mask_virtual
from tableclean.sim.wipe_demos import (
    EARLIER_PASS_FORCE,
    DemoRecord,
    WipeDemoMaker,
    WipeDemoSettings,
    dataset_calibration,
    demo_seed,
    demo_task,
    generate_wipe_dataset,
    remaining_dirt,
    resample_in_time,
)
from tableclean.sim.wipe_teacher import TeacherConfig, demonstrate
from tableclean.vision.virtual_camera import VIRTUAL_FRAME

SEED = 11
#: demo_seed(3, 7): SeedSequence((3, 7)), 63 bits; numpy's SeedSequence is the same on every machine
DEMO_SEED_3_7 = 5540560351141022931
#: Half the sponge's swath (3 cm) in virtual pixels, plus one pixel of rendering blur.
SWATH_PX = 0.03 * VIRTUAL_FRAME.pixels_per_metre + 1.0


@pytest.fixture(scope="module")
def maker() -> WipeDemoMaker:
    settings = WipeDemoSettings()
    return WipeDemoMaker(settings, dataset_calibration(settings).G)


@pytest.fixture(scope="module")
def records(maker: WipeDemoMaker) -> list[DemoRecord]:
    return [maker.record(i, SEED) for i in range(6)]


def _dirt_pixels(record: DemoRecord, maker: WipeDemoMaker) -> np.ndarray:
    """(K, 2) virtual pixels (column, row) on the seen table whose colour is far from the table's."""
    image = record.demo.virtual_image.astype(float)
    seen = maker.virtual.remap_maps(record.q_start).valid.astype(np.uint8)
    table = table_mask_virtual(record.scene.table, inset_px=2) & cv2.erode(seen, np.ones((5, 5))).astype(bool)
    median = np.median(image[table], axis=0)
    rows, cols = np.nonzero(table & (np.linalg.norm(image - median, axis=-1) > 60))
    return np.column_stack([cols, rows]).astype(float)


def _share_under(pixels: np.ndarray, trajectory: np.ndarray) -> float:
    path = VIRTUAL_FRAME.table_to_pixels(trajectory)
    nearest = np.min(np.linalg.norm(pixels[:, None, :] - path[None, :, :], axis=2), axis=1)
    return float(np.mean(nearest < SWATH_PX))


def test_teacher_demonstrations_executed_through_the_tracker_clean_well() -> None:
    settings = WipeDemoSettings(task="wipe-marker")
    marker_maker = WipeDemoMaker(settings, dataset_calibration(settings).G)
    m1 = []
    for i in range(20):
        record = marker_maker.record(i, SEED)
        path = SpongePath.from_tracked(record.tracked)  # the true sponge path and its spring force
        assert (path.normal_forces > 0).all()
        world = TableWorld.from_scene(record.scene)
        world.wipe(path)
        metrics = world_metrics(world).marker
        assert metrics is not None
        m1.append(metrics.m1)
    assert np.mean(m1) < 30.0, f"m1 after one demonstrated pass: {np.round(m1, 1)} %"


def test_demo_fields_are_valid(records: list[DemoRecord], maker: WipeDemoMaker) -> None:
    robot = maker.robot
    for i, record in enumerate(records):
        demo = record.demo
        assert demo.task == demo_task(maker.settings, i) == ("wipe-marker", "wipe-lentils")[i % 2]
        assert demo.seed == demo_seed(SEED, i)
        assert demo.virtual_image.shape == demo.raw_image.shape == (240, 320, 3)
        assert demo.virtual_image.dtype == demo.raw_image.dtype == np.uint8
        assert demo.trajectory.shape == (200, 2) and demo.trajectory.dtype == np.float64
        assert demo.joints.shape[1] == robot.nq and demo.joint_names == robot.joint_names
        x, y = demo.trajectory[:, 0], demo.trajectory[:, 1]
        assert (x > ICUB_TABLE_X[0]).all() and (x < ICUB_TABLE_X[1]).all()
        assert (y > ICUB_TABLE_Y[0]).all() and (y < ICUB_TABLE_Y[1]).all()
        # the encoders start at the posture of the image and end where the model says the hand is
        np.testing.assert_allclose(demo.joints[0], record.q_start, atol=1e-12)
        end = robot.tool_pose(demo.joints[-1])[:2, 3]
        np.testing.assert_allclose(demo.trajectory[-1], end, atol=1e-9)
        # the model's forward kinematics differ from the true sponge path by the kinematic errors
        true_path = resample_in_time(record.tracked.tool_positions[record.tracked.wipe][:, :2])
        offset = np.linalg.norm(true_path - demo.trajectory, axis=1)
        assert 1e-3 < offset.mean() < 0.03


def test_the_stain_lies_under_the_trajectory_in_the_virtual_image(
    records: list[DemoRecord], maker: WipeDemoMaker
) -> None:
    for record in records:
        pixels = _dirt_pixels(record, maker)
        assert len(pixels) > 20, "no dirt visible in the virtual image"
        under = _share_under(pixels, record.demo.trajectory)
        away = _share_under(pixels, record.demo.trajectory + np.array([0.0, 0.20]))
        floor = 0.95 if record.demo.task == "wipe-marker" else 0.85
        assert under > floor, f"{record.demo.task}: {100 * under:.0f} % of the dirt under the path"
        assert away < 0.5


def _demo_checksums(path: Path) -> tuple[list[str], str]:
    with h5py.File(path, "r") as handle:
        count = int(handle["data"].attrs["num_demos"])
        return [str(handle[f"data/demo_{i}"].attrs["checksum"]) for i in range(count)], str(
            handle.attrs["checksum"]
        )


def test_an_interrupted_run_resumes_to_the_file_of_an_uninterrupted_one(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    settings = WipeDemoSettings(calibration_views=1)
    whole = tmp_path / "whole.h5"
    report = generate_wipe_dataset(whole, 5, SEED, settings, workers=2, batch_size=2, progress=False)
    assert report.num_demos == 5 and report.resumed_from == 0

    resumed = tmp_path / "resumed.h5"
    original = DatasetWriter.append_batch
    calls = []

    def interrupt_second_batch(self: DatasetWriter[WipeDemo], demos: list[WipeDemo]) -> int:
        calls.append(len(demos))
        if len(calls) == 2:
            raise KeyboardInterrupt
        return original(self, demos)

    monkeypatch.setattr(DatasetWriter, "append_batch", interrupt_second_batch)
    with pytest.raises(KeyboardInterrupt):
        generate_wipe_dataset(resumed, 5, SEED, settings, workers=1, batch_size=2, progress=False)
    monkeypatch.setattr(DatasetWriter, "append_batch", original)
    with h5py.File(resumed, "r") as handle:
        assert int(handle["data"].attrs["num_demos"]) == 2 and not handle.attrs["finalised"]

    report = generate_wipe_dataset(resumed, 5, SEED, settings, workers=1, batch_size=2, progress=False)
    assert report.resumed_from == 2 and report.num_demos == 5
    assert _demo_checksums(resumed) == _demo_checksums(whole)  # worker count changed nothing either
    assert len(DemoDataset(resumed, WipeDemo)) == 5

    with pytest.raises(DatasetError, match="other settings or seed"):
        generate_wipe_dataset(resumed, 5, SEED + 1, settings, workers=1, progress=False)
    with pytest.raises(GenerationError, match="already holds 5"):
        generate_wipe_dataset(resumed, 3, SEED, settings, workers=1, progress=False)


def test_follow_up_demos_show_the_remnants_of_an_earlier_pass_and_wipe_them(
    records: list[DemoRecord], maker: WipeDemoMaker
) -> None:
    settings = WipeDemoSettings(followup_fraction=1.0)
    follow_maker = WipeDemoMaker(settings, dataset_calibration(settings).G)
    seen = 0
    m2_changes: list[float] = []
    for i, fresh in enumerate(records):
        record = follow_maker.record(i, SEED)
        # the same table as the fresh demo (drawn before the follow-up), with less dirt in view
        assert record.demo.seed == fresh.demo.seed and record.scene.table == fresh.scene.table
        before, after = _dirt_pixels(fresh, maker), _dirt_pixels(record, follow_maker)
        if record.scene == fresh.scene:  # the earlier pass left too little: a fresh demo (other noise)
            difference = np.abs(record.demo.virtual_image.astype(float) - fresh.demo.virtual_image)
            assert difference.mean() < 3.0
            continue
        seen += 1
        assert 5 < len(after) < len(before), f"demo {i}: {len(before)} -> {len(after)} dirt pixels"
        if record.demo.task == "wipe-lentils":
            # The drag never takes the remnant away from o, and brings a scattered one nearer; it
            # leaves the lentils already by the table's edge where they are, so it need not pass
            # over all of them.
            world = TableWorld.from_scene(record.scene)
            before_m2 = world_metrics(world).lentils
            world.wipe(SpongePath.from_tracked(record.tracked))
            after_m2 = world_metrics(world).lentils
            assert before_m2 is not None and after_m2 is not None
            m2_changes.append(after_m2.m2 - before_m2.m2)
            assert m2_changes[-1] < 0.002, f"demo {i}: m2 {before_m2.m2:.3f} -> {after_m2.m2:.3f} m"
            continue
        under = _share_under(after, record.demo.trajectory)
        assert under > 0.9, f"{record.demo.task} {i}: {100 * under:.0f} % of the remnant under the path"
        points = record.scene.strokes[0].points_array()  # the remnant stroke: the ink the teacher sees
        assert len(points) >= 10 and record.scene.strokes[0].width == pytest.approx(0.002)
    assert seen >= 3, "the earlier pass cleaned nearly every table: no follow-up demo to check"
    assert m2_changes and min(m2_changes) < -0.01


def test_follow_ups_of_several_earlier_passes_show_the_tables_of_later_repetitions(
    records: list[DemoRecord],
) -> None:
    one, several = (
        WipeDemoMaker(settings, dataset_calibration(settings).G)
        for settings in (WipeDemoSettings(followup_fraction=1.0), WipeDemoSettings(followup_passes=4))
    )
    marker = next(r for r in records if r.demo.task == "wipe-marker").scene
    lentils = next(r for r in records if r.demo.task == "wipe-lentils").scene
    ink: dict[int, list[float]] = {1: [], 4: []}
    m2: dict[int, list[float]] = {1: [], 4: []}
    for passes, maker in ((1, one), (4, several)):
        for k in range(8):
            inked = maker.earlier_pass(marker, np.random.default_rng(k))
            ink[passes].append(0.0 if inked is None else float(inked[0].ink.ink.sum()))
            dragged = maker.earlier_pass(lentils, np.random.default_rng(k))
            assert dragged is not None  # the lentils stay on the table, in corner o or not
            metrics = world_metrics(dragged[0]).lentils
            assert metrics is not None
            m2[passes].append(metrics.m2)
    # one to four passes (2.5 on average) leave less ink, and lentils nearer o, than one
    assert np.mean(ink[4]) < 0.7 * np.mean(ink[1])
    assert np.mean(m2[4]) < np.mean(m2[1]) - 0.01


class _RecordingPlanner:
    """A follow-up planner that keeps the images and tasks it is shown and plans a fixed path for them."""

    def __init__(self, path: np.ndarray) -> None:
        self.path = path
        self.images: list[np.ndarray] = []
        self.tasks: list[str] = []

    def plan_path(self, image: np.ndarray, task: str) -> np.ndarray:
        self.images.append(image)
        self.tasks.append(task)
        return self.path


def _lentil_m2(scene: TableScene) -> float:
    metrics = world_metrics(TableWorld.from_scene(scene)).lentils
    assert metrics is not None
    return metrics.m2


def test_a_followup_planner_makes_the_earlier_passes_from_the_image_of_the_table_it_would_see(
    records: list[DemoRecord], maker: WipeDemoMaker
) -> None:
    index = next(i for i, r in enumerate(records) if r.demo.task == "wipe-lentils")
    fresh = records[index]
    drawn = fresh.scene
    named = WipeDemoSettings(followup_fraction=1.0, followup_planner="test planner")
    G = dataset_calibration(named).G
    # a planner whose path misses the table: the follow-up's table is the drawn one, untouched
    away = _RecordingPlanner(np.column_stack([np.linspace(3.0, 3.2, 200), np.zeros(200)]))
    missed = WipeDemoMaker(named, G, planner=away).record(index, SEED)
    assert missed.scene == drawn and len(away.images) == 1
    assert away.tasks == ["wipe-lentils"]  # told the demo's task, as the closed loop is
    shown = away.images[0]
    assert shown.shape == (240, 320, 3) and shown.dtype == np.uint8
    # it saw the table the fresh demo shows (the renderer's noise differs), so it saw the lentils
    assert np.abs(shown.astype(float) - fresh.demo.virtual_image).mean() < 3.0
    # a planner whose path drags the lentils (the exact teacher's): the teacher then demonstrates
    # on the lentils that path left (the same seed gives the same scene as drawn)
    drag = demonstrate(drawn, np.random.default_rng(0), TeacherConfig(variability=0.0)).points
    dragger = _RecordingPlanner(drag)
    dragged = WipeDemoMaker(named, G, planner=dragger).record(index, SEED)
    assert dragged.scene.table == drawn.table and len(dragger.images) == 1
    world = TableWorld.from_scene(drawn)
    world.wipe(SpongePath(drag, np.full(len(drag), EARLIER_PASS_FORCE)))
    assert dragged.scene == replace(drawn, dirt=world.scene().dirt)
    assert _lentil_m2(dragged.scene) < _lentil_m2(drawn)
    # with several passes, it plans each from the table the previous one left
    several = replace(named, followup_passes=4)
    repeat = _RecordingPlanner(drag)
    several_maker = WipeDemoMaker(several, G, planner=repeat)
    several_maker.earlier_pass(
        drawn,
        np.random.default_rng(3),
        SceneRenderer(drawn, model=maker.robot),
        fresh.q_start,
        "wipe-lentils",
    )
    assert len(repeat.images) == int(np.random.default_rng(3).integers(1, 5))
    with pytest.raises(GenerationError, match="the renderer, the start posture and the task"):
        several_maker.earlier_pass(
            drawn, np.random.default_rng(3), SceneRenderer(drawn, model=maker.robot), fresh.q_start
        )


def test_a_followup_planner_is_named_in_the_settings_and_refused_unnamed(tmp_path: Path) -> None:
    assert "followup_planner" not in WipeDemoSettings().to_dict()  # sets made before it still resume
    named = WipeDemoSettings(followup_fraction=1.0, followup_planner="gmm.pt sha256:00")
    assert named.to_dict()["followup_planner"] == "gmm.pt sha256:00"
    planner = _RecordingPlanner(np.zeros((200, 2)))
    with pytest.raises(GenerationError, match="do not name it"):
        generate_wipe_dataset(tmp_path / "x.h5", 2, 0, WipeDemoSettings(), followup_planner=planner)
    with pytest.raises(GenerationError, match="none was given"):
        generate_wipe_dataset(tmp_path / "x.h5", 2, 0, named)
    with pytest.raises(GenerationError, match="plan_path"):
        generate_wipe_dataset(tmp_path / "x.h5", 2, 0, named, followup_planner=object())  # type: ignore[arg-type]
    with pytest.raises(GenerationError, match="followup_planner must name"):
        WipeDemoSettings(followup_planner=" ")
    assert not (tmp_path / "x.h5").exists()


def test_a_lentil_shortfall_is_recorded_where_it_is_not_the_default() -> None:
    assert "lentil_shortfall" not in WipeDemoSettings().to_dict()["teacher"]  # older sets resume
    to_end = WipeDemoSettings(teacher=TeacherConfig(lentil_shortfall=0.0))
    assert to_end.to_dict()["teacher"]["lentil_shortfall"] == 0.0


def test_a_fixed_axis_sign_is_recorded_only_when_on() -> None:
    assert "fixed_axis_sign" not in WipeDemoSettings().to_dict()["teacher"]  # older sets resume
    assert WipeDemoSettings(teacher=TeacherConfig(fixed_axis_sign=True)).to_dict()["teacher"][
        "fixed_axis_sign"
    ]


def test_the_old_gathered_drag_is_recorded_by_its_absence() -> None:
    """Sets made before ``gathered_to_corner`` existed have no such key: their teacher is False."""
    assert WipeDemoSettings().to_dict()["teacher"]["gathered_to_corner"] is True
    old = WipeDemoSettings(teacher=TeacherConfig(gathered_to_corner=False))
    assert "gathered_to_corner" not in old.to_dict()["teacher"]


def test_table_only_images_are_black_off_the_table_and_unchanged_on_it(records: list[DemoRecord]) -> None:
    settings = WipeDemoSettings(table_only=True)
    masked_maker = WipeDemoMaker(settings, dataset_calibration(settings).G)
    for i in (0, 1):
        whole, masked = records[i].demo, masked_maker.record(i, SEED).demo
        on_table = table_mask_virtual(records[i].scene.table, inset_px=0.0)
        assert whole.virtual_image[~on_table].max() > 50  # the floor beside the table is in view
        assert masked.virtual_image[~on_table].max() == 0
        np.testing.assert_array_equal(masked.virtual_image[on_table], whole.virtual_image[on_table])
        np.testing.assert_array_equal(masked.raw_image, whole.raw_image)
        np.testing.assert_array_equal(masked.trajectory, whole.trajectory)


def test_remaining_dirt_keeps_visible_ink_and_lentils_on_the_table(records: list[DemoRecord]) -> None:
    marker = next(r for r in records if r.demo.task == "wipe-marker")
    world = TableWorld.from_scene(marker.scene)
    left = remaining_dirt(world)
    assert left is not None and not left.lentil_sets
    ink = world.ink.ink
    xs, ys = world.ink.cell_centers()
    points = left.strokes[0].points_array()
    inked = np.column_stack([xs[np.nonzero(ink >= 0.3)[0]], ys[np.nonzero(ink >= 0.3)[1]]])
    # every visible ink cell lies in a 2 mm block of the stroke, and every block holds one
    assert np.abs(inked[:, None, :] - points[None, :, :]).max(axis=2).min(axis=1).max() <= 1e-3 + 1e-9
    world.wipe(SpongePath(points, np.full(len(points), 200.0)))  # pressed hard over all of it
    assert remaining_dirt(world) is None
    lentils = next(r for r in records if r.demo.task == "wipe-lentils")
    kept = remaining_dirt(TableWorld.from_scene(lentils.scene))
    assert kept is not None and kept.lentil_sets == lentils.scene.lentil_sets


def test_settings_and_arguments_are_checked_where_they_enter(tmp_path: Path) -> None:
    with pytest.raises(GenerationError, match="followup_fraction"):
        WipeDemoSettings(followup_fraction=1.5)
    with pytest.raises(GenerationError, match="followup_offset"):
        WipeDemoSettings(followup_offset=-0.01)
    for passes in (0, 5, 1.5):
        with pytest.raises(GenerationError, match="followup_passes"):
            WipeDemoSettings(followup_passes=passes)  # type: ignore[arg-type]
    with pytest.raises(GenerationError, match="task"):
        WipeDemoSettings(task="mop")
    with pytest.raises(GenerationError, match="table_height"):
        WipeDemoSettings(table_height=0.3)
    with pytest.raises(GenerationError, match="count"):
        generate_wipe_dataset(tmp_path / "x.h5", 0, 0)
    with pytest.raises(GenerationError, match="workers"):
        generate_wipe_dataset(tmp_path / "x.h5", 3, 0, workers=0)
    assert not (tmp_path / "x.h5").exists()
    seeds = {demo_seed(0, i) for i in range(100)} | {demo_seed(1, i) for i in range(100)}
    assert len(seeds) == 200 and demo_seed(3, 7) == DEMO_SEED_3_7  # the same seed on every machine


def test_worker_processes_make_the_same_followups_with_the_planner_they_load_from_a_file(
    tmp_path: Path,
) -> None:
    # the pool's workers get the follow-up planner through a pickled file (small spawn arguments)
    settings = WipeDemoSettings(calibration_views=1, followup_fraction=1.0, followup_planner="fixed path")
    planner = _RecordingPlanner(np.column_stack([np.linspace(-0.40, -0.25, 200), np.full(200, 0.1)]))
    sets = {}
    # the pickled planner's folder is removed afterwards; counted against what was there before, as a
    # process killed earlier on this machine (SIGKILL) leaves its folder behind
    temporary = Path(tempfile.gettempdir())
    before = set(temporary.glob("tableclean-workers-*/followup_planner.pickle"))
    for workers in (1, 2):
        path = tmp_path / f"w{workers}.h5"
        generate_wipe_dataset(
            path, 3, SEED, settings, workers=workers, progress=False, followup_planner=planner
        )
        sets[workers] = DemoDataset(path, WipeDemo).checksum
    assert sets[1] == sets[2]
    assert set(temporary.glob("tableclean-workers-*/followup_planner.pickle")) <= before
