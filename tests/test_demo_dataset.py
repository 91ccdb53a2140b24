"""Tests of tableclean.learning.demo_dataset: layout, checksums, resumable writes, split, torch view."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from tableclean.errors import (
    DatasetChecksumError,
    DatasetError,
    DatasetVersionError,
    LearningInputError,
    TableCleanError,
)
from tableclean.learning.demo_dataset import (
    SCHEMA_VERSION,
    DatasetWriter,
    DemoDataset,
    SplitConfig,
    SweepDemo,
    SweepSample,
    SweepTorchDataset,
    WipeDemo,
    WipeSample,
    WipeTorchDataset,
    merge_datasets,
    random_split,
    read_kind,
)

JOINTS = ("torso_pitch", "torso_roll", "torso_yaw", "r_shoulder_pitch", "r_shoulder_roll", "r_elbow")
SETTINGS = {"task": "wipe", "count": 12, "variability": 0.02}


def wipe_demo(index: int) -> WipeDemo:
    """A small seeded wipe demo: a table-coloured image with a dark stain, a line trajectory."""
    rng = np.random.default_rng(index)
    image = np.full((240, 320, 3), (206, 184, 150), dtype=np.uint8)
    row, col = 60 + 5 * index, 100 + 7 * index
    image[row : row + 8, col : col + 12] = (30, 30, 140)
    x = np.linspace(-0.45, -0.2, 200) + 0.01 * index
    y = np.linspace(-0.1, 0.1, 200) + 0.005 * rng.standard_normal(200)
    return WipeDemo(
        virtual_image=image,
        trajectory=np.stack([x, y], axis=1),
        joints=rng.uniform(-1.0, 1.0, (30 + index, len(JOINTS))),
        joint_names=JOINTS,
        raw_image=rng.integers(0, 256, (240, 320, 3), dtype=np.uint8),
        scene_json=json.dumps({"seed": index, "dirt": [{"kind": "marker"}]}),
        task="wipe-marker" if index % 2 == 0 else "wipe-lentils",
        arm="right",
        seed=1000 + index,
    )


def sweep_demo(index: int) -> SweepDemo:
    """A small seeded sweep motion."""
    rng = np.random.default_rng(100 + index)
    image = np.full((200, 200, 3), 235, dtype=np.uint8)
    image[90:100, 40 + 5 * index : 50 + 5 * index] = 0
    return SweepDemo(
        image=image,
        clock=np.exp(-4.6 * np.linspace(0.0, 1.0, 480)),
        forcing_terms=rng.normal(0.0, 0.05, (480, 3)),
        task_parameters=rng.uniform(-0.3, 0.3, 2),
        object_px=np.array([44.5 + 5 * index, 94.5]),
        marker_size_px=10.0,
        scene_json=json.dumps({"object": "box", "seed": index}),
        seed=2000 + index,
    )


def write_wipe(path: Path, count: int = 12, batch: int = 4, compression: str | None = "gzip") -> None:
    with DatasetWriter(path, WipeDemo, settings=SETTINGS, seed=7, compression=compression) as writer:
        for start in range(0, count, batch):
            writer.append_batch([wipe_demo(i) for i in range(start, min(start + batch, count))])
        writer.finalise(SplitConfig(0.7, seed=3))


@pytest.fixture(scope="module")
def wipe_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("wipe") / "w.h5"
    write_wipe(path)
    return path


def assert_wipe_equal(a: WipeDemo, b: WipeDemo) -> None:
    for name in ("virtual_image", "trajectory", "joints", "raw_image"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert (a.joint_names, a.scene_json, a.task, a.arm, a.seed) == (
        b.joint_names,
        b.scene_json,
        b.task,
        b.arm,
        b.seed,
    )


@pytest.mark.parametrize("compression", ["gzip", None])
def test_wipe_set_round_trips(tmp_path: Path, compression: str | None) -> None:
    path = tmp_path / "w.h5"
    write_wipe(path, compression=compression)
    with DemoDataset(path, WipeDemo) as dataset:
        assert len(dataset) == 12
        assert dataset.kind == "wipe" and dataset.seed == 7 and dataset.settings == SETTINGS
        for i, demo in enumerate(dataset):
            assert_wipe_equal(demo, wipe_demo(i))
        assert dataset[-1].seed == 1011
    assert read_kind(path) == "wipe"


def test_sweep_set_round_trips(tmp_path: Path) -> None:
    path = tmp_path / "s.h5"
    with DatasetWriter(path, SweepDemo, settings={"task": "sweep"}, seed=1) as writer:
        writer.append_batch([sweep_demo(i) for i in range(5)])
        writer.finalise()
    dataset = DemoDataset(path, SweepDemo)
    for i in range(5):
        got, want = dataset[i], sweep_demo(i)
        for name in SweepDemo.array_fields:
            np.testing.assert_array_equal(getattr(got, name), getattr(want, name))
        assert (got.marker_size_px, got.scene_json, got.seed) == (
            want.marker_size_px,
            want.scene_json,
            want.seed,
        )


def test_file_is_readable_with_plain_h5py_as_documented(wipe_file: Path) -> None:
    with h5py.File(wipe_file, "r") as f:
        assert f.attrs["format"] == "tableclean.demos" and f.attrs["schema_version"] == SCHEMA_VERSION
        assert f["data"].attrs["num_demos"] == 12
        demo = f["data/demo_2"]
        assert demo["virtual_image"].shape == (240, 320, 3) and demo["virtual_image"].dtype == np.uint8
        np.testing.assert_array_equal(demo["trajectory"][()], wipe_demo(2).trajectory)
        assert list(demo["joints"].attrs["names"]) == list(JOINTS)
        assert json.loads(demo["scene_json"].asstr()[()])["seed"] == 2
        assert demo.attrs["task"] == "wipe-marker" and len(demo.attrs["checksum"]) == 64
        train = [n.decode() for n in f["mask/train"][()]]
        test = [n.decode() for n in f["mask/test"][()]]
    assert len(train) == 8 and len(test) == 4 and not set(train) & set(test)


def flip_byte(path: Path, offset: int) -> None:
    with open(path, "r+b") as raw:
        raw.seek(offset)
        value = raw.read(1)[0]
        raw.seek(offset)
        raw.write(bytes([value ^ 0x5A]))


@pytest.mark.parametrize(
    ("compression", "field"), [(None, "trajectory"), (None, "raw_image"), ("gzip", "raw_image")]
)
def test_flipped_byte_in_a_demo_is_refused_naming_it(
    tmp_path: Path, compression: str | None, field: str
) -> None:
    path = tmp_path / "w.h5"
    write_wipe(path, compression=compression)
    with h5py.File(path, "r") as f:
        dset = f[f"data/demo_5/{field}"]
        if dset.chunks is None:
            offset = dset.id.get_offset() + dset.id.get_storage_size() // 2
        else:
            info = dset.id.get_chunk_info(0)
            offset = info.byte_offset + info.size // 2
    flip_byte(path, offset)
    with pytest.raises(DatasetError, match="demo_5"):
        DemoDataset(path, WipeDemo)
    lazy = DemoDataset(path, WipeDemo, verify=False)  # the header is sound: only demo_5 fails
    assert lazy[4].seed == 1004
    with pytest.raises(DatasetError, match="demo_5"):
        lazy[5]


def test_flipped_byte_in_a_demo_attribute_fails_the_checksum(tmp_path: Path) -> None:
    path = tmp_path / "w.h5"
    write_wipe(path)
    with h5py.File(path, "r+") as f:
        f["data/demo_1"].attrs["seed"] = 999
    with pytest.raises(DatasetChecksumError, match="demo_1"):
        DemoDataset(path, WipeDemo)


def test_truncated_file_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "w.h5"
    write_wipe(path)
    size = path.stat().st_size
    with open(path, "r+b") as raw:
        raw.truncate(int(size * 0.6))
    with pytest.raises(DatasetError, match="truncated or corrupt"):
        DemoDataset(path, WipeDemo)


def test_damaged_metadata_anywhere_is_refused_with_the_package_error(tmp_path: Path) -> None:
    """32 bytes damaged at offsets through the header, the attributes and the index: h5py
    then fails with RuntimeError, OSError, KeyError or undecodable text, all reported as the
    set being corrupt, or the set still reads (the damage hit padding or a checksummed array)."""
    source = tmp_path / "w.h5"
    write_wipe(source, count=3, batch=3, compression=None)
    original = source.read_bytes()
    refused = 0
    for offset in range(0, 6000, 97):
        damaged = bytearray(original)
        damaged[offset : offset + 32] = bytes(b ^ 0xA5 for b in damaged[offset : offset + 32])
        path = tmp_path / f"d{offset}.h5"
        path.write_bytes(bytes(damaged))
        try:
            read_kind(path)
            lazy = DemoDataset(path, WipeDemo, verify=False)
            _ = lazy.checksum, lazy.tasks(), [lazy.read_fields(i, ("trajectory",)) for i in range(len(lazy))]
            DemoDataset(path, WipeDemo)
        except TableCleanError:
            refused += 1
        path.unlink()
    assert refused > 20  # most of these offsets hold metadata


def test_an_empty_split_is_named_before_training_or_scoring(tmp_path: Path) -> None:
    path = tmp_path / "one.h5"
    write_wipe(path, count=1, batch=1)
    dataset = DemoDataset(path, WipeDemo)
    dataset.require_demos("train")
    with pytest.raises(DatasetError, match="its test split is empty \\(1 demo in all\\); generate"):
        dataset.require_demos("train", "test")


def test_other_schema_version_kind_or_format_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "w.h5"
    write_wipe(path, count=3, batch=3)
    with pytest.raises(DatasetError, match="expected a 'sweep' set"):
        DemoDataset(path, SweepDemo)
    with h5py.File(path, "r+") as f:
        f.attrs["schema_version"] = SCHEMA_VERSION + 1
    with pytest.raises(DatasetVersionError, match="schema version 2"):
        DemoDataset(path, WipeDemo)
    with pytest.raises(DatasetVersionError):
        DatasetWriter(path, WipeDemo, settings=SETTINGS, seed=7)
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f.create_dataset("x", data=np.zeros(3))
    with pytest.raises(DatasetError, match="tableclean demonstration set"):
        DemoDataset(other, WipeDemo)
    with pytest.raises(DatasetError, match="no such file"):
        DemoDataset(tmp_path / "missing.h5", WipeDemo)


def test_edited_split_fails_the_set_checksum(tmp_path: Path) -> None:
    path = tmp_path / "w.h5"
    write_wipe(path)
    with h5py.File(path, "r+") as f:
        train = [n for n in f["mask/train"][()]]
        test = [n for n in f["mask/test"][()]]
        del f["mask/train"], f["mask/test"]
        f["mask/train"] = np.array(train[:-1], dtype="S")
        f["mask/test"] = np.array([*test, train[-1]], dtype="S")
    with pytest.raises(DatasetChecksumError, match="set checksum"):
        DemoDataset(path, WipeDemo)


def test_interrupted_batch_leaves_the_last_complete_batch_and_resumes(tmp_path: Path) -> None:
    path = tmp_path / "w.h5"
    with DatasetWriter(path, WipeDemo, settings=SETTINGS, seed=7) as writer:
        writer.append_batch([wipe_demo(i) for i in range(4)])
        writer.append_batch([wipe_demo(i) for i in range(4, 8)])
    # The third batch crashed before its rename: a half-written temporary copy is left behind.
    stray = tmp_path / ".w.h5.tmp-99999"
    stray.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    partial = DemoDataset(path, WipeDemo)
    assert len(partial) == 8 and not partial.finalised
    with pytest.raises(DatasetError, match="no train/test split"):
        partial.split("train")
    with DatasetWriter(path, WipeDemo, settings=SETTINGS, seed=7) as writer:
        assert writer.existing_count() == 8
        assert not stray.exists()
        writer.append_batch([wipe_demo(i) for i in range(writer.existing_count(), 12)])
        writer.finalise(SplitConfig(0.7, seed=3))
    resumed = DemoDataset(path, WipeDemo)
    assert len(resumed) == 12
    for i in range(12):
        assert_wipe_equal(resumed[i], wipe_demo(i))
    uninterrupted = tmp_path / "u.h5"
    write_wipe(uninterrupted)
    assert resumed.checksum == DemoDataset(uninterrupted, WipeDemo).checksum
    assert [p.name for p in tmp_path.iterdir() if ".tmp-" in p.name] == []


WRITER_SCRIPT = textwrap.dedent(
    """
    import sys
    sys.path.insert(0, {tests!r})
    from test_demo_dataset import SETTINGS, wipe_demo
    from tableclean.learning.demo_dataset import DatasetWriter, WipeDemo
    with DatasetWriter({path!r}, WipeDemo, settings=SETTINGS, seed=7) as writer:
        while writer.existing_count() < 400:
            n = writer.existing_count()
            writer.append_batch([wipe_demo(n % 12), wipe_demo((n + 1) % 12)])
    """
)


def test_writer_killed_with_sigkill_leaves_a_readable_file_that_resumes(tmp_path: Path) -> None:
    path = tmp_path / "k.h5"
    script = WRITER_SCRIPT.format(tests=str(Path(__file__).parent), path=str(path))
    child = subprocess.Popen([sys.executable, "-c", script])
    try:
        deadline = time.monotonic() + 60.0
        count = 0
        while count < 6 and time.monotonic() < deadline and child.poll() is None:
            time.sleep(0.05)
            if path.exists():
                with h5py.File(path, "r") as f:
                    count = int(f["data"].attrs["num_demos"])
        os.kill(child.pid, signal.SIGKILL)
    finally:
        child.wait()
    assert count >= 6, "the writer process did not get going"
    killed = DemoDataset(path, WipeDemo)  # every checksum verified
    assert len(killed) % 2 == 0 and len(killed) >= 6
    with DatasetWriter(path, WipeDemo, settings=SETTINGS, seed=7) as writer:
        start = writer.existing_count()
        writer.append_batch([wipe_demo(n % 12) for n in range(start, start + 3)])
    resumed = DemoDataset(path, WipeDemo)
    assert len(resumed) == start + 3
    assert_wipe_equal(resumed[start + 2], wipe_demo((start + 2) % 12))


def test_resume_with_other_settings_or_a_second_writer_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "w.h5"
    with DatasetWriter(path, WipeDemo, settings=SETTINGS, seed=7) as writer:
        writer.append_batch([wipe_demo(0)])
        with pytest.raises(DatasetError, match="another writer"):
            DatasetWriter(path, WipeDemo, settings=SETTINGS, seed=7)
    with pytest.raises(DatasetError, match="other settings or seed") as refused:
        DatasetWriter(path, WipeDemo, settings={**SETTINGS, "count": 13}, seed=7)
    assert f"(count: stored {SETTINGS['count']}, given 13; stored seed 7" in str(refused.value)
    nested = {**SETTINGS, "teacher": {"variability": 0.5}}
    # the key that differs is named; the refused writer above, its error still held, left the lock free
    with pytest.raises(DatasetError, match=r"teacher\.variability: stored absent, given 0\.5; stored seed"):
        DatasetWriter(path, WipeDemo, settings=nested, seed=7)
    with pytest.raises(DatasetError, match="other settings or seed"):
        DatasetWriter(path, WipeDemo, settings=SETTINGS, seed=8)
    with DatasetWriter(path, WipeDemo, settings=SETTINGS, seed=7) as writer:
        with pytest.raises(LearningInputError, match="expected WipeDemo"):
            writer.append_batch([sweep_demo(0)])  # type: ignore[list-item]


def test_split_is_seeded_70_30_disjoint_and_covers_all() -> None:
    split = random_split(659, SplitConfig(0.7, seed=5))
    assert split.train.size == 461 and split.test.size == 198
    assert np.intersect1d(split.train, split.test).size == 0
    np.testing.assert_array_equal(np.union1d(split.train, split.test), np.arange(659))
    np.testing.assert_array_equal(random_split(659, SplitConfig(0.7, seed=5)).train, split.train)
    assert not np.array_equal(random_split(659, SplitConfig(0.7, seed=6)).train, split.train)
    with pytest.raises(LearningInputError):
        SplitConfig(1.5)


def test_stored_split_matches_the_seeded_split(wipe_file: Path) -> None:
    dataset = DemoDataset(wipe_file, WipeDemo)
    expected = random_split(12, SplitConfig(0.7, seed=3))
    np.testing.assert_array_equal(dataset.split("train"), expected.train)
    np.testing.assert_array_equal(dataset.split("test"), expected.test)
    np.testing.assert_array_equal(dataset.split("all"), np.arange(12))


def test_appending_after_finalise_drops_the_split_until_finalised_again(tmp_path: Path) -> None:
    path = tmp_path / "w.h5"
    write_wipe(path, count=4, batch=4)
    with DatasetWriter(path, WipeDemo, settings=SETTINGS, seed=7) as writer:
        writer.append_batch([wipe_demo(4)])
        assert not DemoDataset(path, WipeDemo).finalised
        writer.finalise()
    assert DemoDataset(path, WipeDemo).split("all").size == 5


def test_bad_demos_are_refused_with_the_field_named() -> None:
    good = wipe_demo(0)
    with pytest.raises(LearningInputError, match="virtual_image: expected shape"):
        WipeDemo(**{**vars(good), "virtual_image": np.zeros((240, 320), np.uint8)})
    with pytest.raises(LearningInputError, match="raw_image: expected dtype uint8"):
        WipeDemo(**{**vars(good), "raw_image": np.zeros((240, 320, 3))})
    with pytest.raises(LearningInputError, match="trajectory: expected finite"):
        WipeDemo(**{**vars(good), "trajectory": np.full((200, 2), np.nan)})
    with pytest.raises(LearningInputError, match="joint_names"):
        WipeDemo(**{**vars(good), "joint_names": JOINTS[:-1]})
    with pytest.raises(LearningInputError, match="task"):
        WipeDemo(**{**vars(good), "task": "wipe"})
    with pytest.raises(LearningInputError, match="scene_json"):
        WipeDemo(**{**vars(good), "scene_json": "{"})
    with pytest.raises(LearningInputError, match="clock"):
        SweepDemo(**{**vars(sweep_demo(0)), "clock": np.linspace(0.0, 2.0, 480)})
    assert not good.trajectory.flags.writeable


def test_wipe_torch_view_yields_tensors_of_the_documented_shapes(wipe_file: Path) -> None:
    dataset = DemoDataset(wipe_file, WipeDemo)
    train, test = WipeTorchDataset(dataset, "train"), WipeTorchDataset(dataset, "test", cache=True)
    assert (len(train), len(test)) == (8, 4)
    sample = test[1]
    assert isinstance(sample, WipeSample)
    assert sample.image.shape == (3, 240, 320) and sample.image.dtype == torch.float32
    assert sample.image.is_contiguous()
    assert sample.trajectory.shape == (200, 2) and sample.trajectory.dtype == torch.float32
    demo = int(dataset.split("test")[1])
    assert int(sample.augmented_index) == demo
    np.testing.assert_allclose(
        sample.image.permute(1, 2, 0).numpy() * 255.0, wipe_demo(demo).virtual_image, atol=1e-3
    )
    batch = next(iter(DataLoader(train, batch_size=4, shuffle=False, num_workers=1)))
    assert isinstance(batch, WipeSample)
    assert batch.image.shape == (4, 3, 240, 320) and batch.trajectory.shape == (4, 200, 2)
    assert batch.augmented_index.dtype == torch.int64
    with pytest.raises(IndexError):
        train[8]


def test_sweep_torch_view_yields_tensors_of_the_documented_shapes(tmp_path: Path) -> None:
    path = tmp_path / "s.h5"
    with DatasetWriter(path, SweepDemo, settings={"task": "sweep"}, seed=1) as writer:
        writer.append_batch([sweep_demo(i) for i in range(4)])
        writer.finalise(SplitConfig(0.5, seed=0))
    view = SweepTorchDataset(DemoDataset(path, SweepDemo), "all")
    batch = next(iter(DataLoader(view, batch_size=4)))
    assert isinstance(batch, SweepSample)
    assert batch.image.shape == (4, 3, 200, 200) and batch.image.dtype == torch.float32
    assert batch.clock.shape == (4, 480) and batch.forcing_terms.shape == (4, 480, 3)
    assert batch.task_parameters.shape == (4, 2) and batch.object_px.shape == (4, 2)
    assert batch.forcing_terms.dtype == torch.float32
    torch.testing.assert_close(batch.object_px[2], torch.tensor([54.5, 94.5]))


def write_set(path: Path, indices: range, split_seed: int) -> DemoDataset[WipeDemo]:
    with DatasetWriter(path, WipeDemo, settings={**SETTINGS, "first": indices.start}, seed=7) as writer:
        writer.append_batch([wipe_demo(i) for i in indices])
        writer.finalise(SplitConfig(0.7, seed=split_seed))
    return DemoDataset(path, WipeDemo)


def test_merge_keeps_each_distinct_demo_once_in_its_source_split(tmp_path: Path) -> None:
    first = write_set(tmp_path / "a.h5", range(0, 12), split_seed=3)
    second = write_set(tmp_path / "b.h5", range(6, 18), split_seed=4)  # demos 6..11 in both
    report = merge_datasets(tmp_path / "m.h5", [first.path, second.path], WipeDemo, batch_size=5)
    assert (report.num_demos, report.duplicates, report.resumed_from) == (18, 6, 0)
    merged = DemoDataset(tmp_path / "m.h5", WipeDemo)  # every checksum verified
    assert len(merged) == 18 and merged.seed == 7
    for k in range(18):
        assert_wipe_equal(merged[k], wipe_demo(k))  # a's demos, then b's new ones, in order
    in_test = set(first.split("test").tolist()) | {6 + i for i in second.split("test").tolist() if i >= 6}
    assert set(merged.split("test").tolist()) == in_test
    np.testing.assert_array_equal(report.split.test, merged.split("test"))
    sources = merged.settings["merged"]
    assert [s["file"] for s in sources] == ["a.h5", "b.h5"]
    assert [s["checksum"] for s in sources] == [first.checksum, second.checksum]
    assert [s["num_demos"] for s in sources] == [12, 12] and sources[1]["settings"]["first"] == 6


def test_merge_takes_only_the_kept_tasks_of_a_filtered_source(tmp_path: Path) -> None:
    first = write_set(tmp_path / "a.h5", range(0, 12), split_seed=3)  # even demos marker, odd lentils
    second = write_set(tmp_path / "b.h5", range(6, 18), split_seed=4)
    report = merge_datasets(
        tmp_path / "m.h5", [first.path, second.path], WipeDemo, tasks=[("wipe-lentils",), None], batch_size=5
    )
    # a gives its 6 lentil demos (1, 3, .., 11); b all its 12, of which 7, 9, 11 are a's already
    assert (report.num_demos, report.duplicates, report.filtered) == (15, 3, 6)
    merged = DemoDataset(tmp_path / "m.h5", WipeDemo)
    expected = [*range(1, 12, 2), 6, 8, 10, *range(12, 18)]
    for k, index in enumerate(expected):
        assert_wipe_equal(merged[k], wipe_demo(index))
    sources = merged.settings["merged"]
    assert sources[0]["tasks"] == ["wipe-lentils"] and "tasks" not in sources[1]
    whole = merge_datasets(tmp_path / "w.h5", [first.path, second.path], WipeDemo)
    assert whole.filtered == 0 and DemoDataset(tmp_path / "w.h5", WipeDemo).checksum != merged.checksum
    with pytest.raises(DatasetError, match="other settings or seed"):  # another filter, same file
        merge_datasets(tmp_path / "m.h5", [first.path, second.path], WipeDemo)
    for tasks, message in (
        ([None], "one entry per source"),
        ([("wipe-crumbs",), None], "wipe-marker, wipe-lentils"),
        ([(), None], "tasks to keep must be"),
    ):
        with pytest.raises(LearningInputError, match=message):
            merge_datasets(tmp_path / "bad.h5", [first.path, second.path], WipeDemo, tasks=tasks)
    assert not (tmp_path / "bad.h5").exists()
    markers = [write_set(tmp_path / f"m{k}.h5", range(k, k + 12, 2), split_seed=3).path for k in (0, 12)]
    with pytest.raises(DatasetError, match="no demo is left of the 12 in the sources"):  # even: marker
        merge_datasets(tmp_path / "none.h5", markers, WipeDemo, tasks=[("wipe-lentils",), ("wipe-lentils",)])
    assert not (tmp_path / "none.h5").exists()


def test_interrupted_merge_resumes_to_the_same_set(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    sources = [
        write_set(tmp_path / "a.h5", range(0, 8), 3).path,
        write_set(tmp_path / "b.h5", range(4, 12), 3).path,
    ]
    merge_datasets(tmp_path / "whole.h5", sources, WipeDemo, batch_size=3)
    append = DatasetWriter.append_batch
    calls = []

    def interrupted(self: DatasetWriter[WipeDemo], demos: list[WipeDemo]) -> int:
        calls.append(len(demos))
        if len(calls) == 3:
            raise KeyboardInterrupt
        return append(self, demos)

    monkeypatch.setattr(DatasetWriter, "append_batch", interrupted)
    with pytest.raises(KeyboardInterrupt):
        merge_datasets(tmp_path / "m.h5", sources, WipeDemo, batch_size=3)
    monkeypatch.setattr(DatasetWriter, "append_batch", append)
    assert len(DemoDataset(tmp_path / "m.h5", WipeDemo)) == 6
    report = merge_datasets(tmp_path / "m.h5", sources, WipeDemo, batch_size=3)
    assert (report.resumed_from, report.num_demos) == (6, 12)
    whole = DemoDataset(tmp_path / "whole.h5", WipeDemo)
    assert DemoDataset(tmp_path / "m.h5", WipeDemo).checksum == whole.checksum
    with pytest.raises(DatasetError, match="other settings or seed"):  # other sources, same file
        merge_datasets(tmp_path / "m.h5", sources[::-1], WipeDemo)


def test_merge_refuses_bad_sources_with_what_to_do(tmp_path: Path) -> None:
    a = write_set(tmp_path / "a.h5", range(0, 4), 3).path
    with pytest.raises(DatasetError, match="two or more"):
        merge_datasets(tmp_path / "m.h5", [a], WipeDemo)
    with pytest.raises(DatasetError, match="is one of the sources"):
        merge_datasets(a, [a, a], WipeDemo)
    with DatasetWriter(tmp_path / "open.h5", WipeDemo, settings=SETTINGS, seed=7) as writer:
        writer.append_batch([wipe_demo(0)])
    with pytest.raises(DatasetError, match="no train/test split yet"):
        merge_datasets(tmp_path / "m.h5", [a, tmp_path / "open.h5"], WipeDemo)
    with DatasetWriter(tmp_path / "s.h5", SweepDemo, settings=SETTINGS, seed=7) as sweeps:
        sweeps.append_batch([sweep_demo(0)])
        sweeps.finalise()
    with pytest.raises(DatasetError, match="expected a 'wipe' set"):
        merge_datasets(tmp_path / "m.h5", [a, tmp_path / "s.h5"], WipeDemo)
    with pytest.raises(DatasetError, match="no such file"):
        merge_datasets(tmp_path / "m.h5", [a, tmp_path / "missing.h5"], WipeDemo)
    assert not (tmp_path / "m.h5").exists()
