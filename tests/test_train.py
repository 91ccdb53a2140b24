"""Training of both planners: learning, stages, checkpoints, resume after SIGKILL, DDP, the CLI."""

from __future__ import annotations

import csv
import dataclasses
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from tableclean.cli import main as cli_main
from tableclean.errors import CheckpointError, CheckpointMismatchError, LearningInputError
from tableclean.learning.augmentation import cover_marker, paste_object
from tableclean.learning.checkpoint import read_checkpoint, write_checkpoint
from tableclean.learning.ddmp_planner import DdmpNetwork, DdmpPlanner, DdmpPlannerConfig
from tableclean.learning.demo_dataset import DatasetWriter, DemoDataset, SplitConfig, SweepDemo, WipeDemo
from tableclean.learning.gmm_planner import GmmNetwork, GmmPlanner
from tableclean.learning.planner import load
from tableclean.learning.planner_evaluation import evaluate_ddmp, load_split, path_length
from tableclean.learning.train import (
    DDMP_SCHEDULES,
    TrainConfig,
    _DdmpTask,
    epoch_batches,
    hypothesis_weights,
    load_object_patches,
    train,
)
from tableclean.learning.trajectory_loss import coverage_loss

TABLE_RGB = (206, 184, 150)
PX_PER_M = 240.0  # virtual camera, paper 1 eq. 3


def wipe_demo(index: int) -> WipeDemo:
    """A dark square stain at a random table spot; the path is a fixed stroke over the stain."""
    rng = np.random.default_rng(index)
    x0, y0 = rng.uniform(-0.42, -0.22), rng.uniform(-0.15, 0.15)
    image = np.full((240, 320, 3), TABLE_RGB, np.uint8)
    row, col = int((x0 + 1.0) * PX_PER_M), int((y0 + 2.0 / 3.0) * PX_PER_M)
    image[row - 8 : row + 8, col - 8 : col + 8] = (30, 30, 30)
    t = np.linspace(0.0, 1.0, 200)
    path = np.stack([x0 + 0.04 * np.sin(2 * np.pi * t), y0 + 0.08 * (t - 0.5)], axis=1)
    return WipeDemo(
        virtual_image=image,
        trajectory=path,
        joints=np.zeros((2, 1)),
        joint_names=("torso_pitch",),
        raw_image=image,
        scene_json="{}",
        task="wipe-marker",
        arm="right",
        seed=index,
    )


def sweep_demo(index: int) -> SweepDemo:
    """A black 10 px marker at a random spot; forcing terms that depend on its position."""
    rng = np.random.default_rng(100 + index)
    col, row = (int(v) for v in rng.uniform(30, 170, 2))
    image = np.full((200, 200, 3), 235, np.uint8)
    image[row - 5 : row + 5, col - 5 : col + 5] = 0
    s = np.exp(-4.6 * np.linspace(0.0, 1.0, 480))
    u, v = (col - 100) / 100, (row - 100) / 100
    forcing = np.stack([0.1 * u * np.sin(np.pi * s), 0.1 * v * np.sin(np.pi * s), 0.3 * u * v * s], axis=1)
    return SweepDemo(
        image=image,
        clock=s,
        forcing_terms=forcing,
        task_parameters=np.array([u, v]),
        object_px=np.array([col - 0.5, row - 0.5]),
        marker_size_px=10.0,
        scene_json="{}",
        seed=index,
    )


def write_set(path: Path, demos: list[WipeDemo] | list[SweepDemo], seed: int = 1) -> Path:
    settings = {"count": len(demos)}
    if isinstance(demos[0], WipeDemo):
        with DatasetWriter(path, WipeDemo, settings=settings, seed=seed, compression=None) as wipe:
            wipe.append_batch([d for d in demos if isinstance(d, WipeDemo)])
            wipe.finalise(SplitConfig(0.7, seed=0))
    else:
        with DatasetWriter(path, SweepDemo, settings=settings, seed=seed, compression=None) as sweep:
            sweep.append_batch([d for d in demos if isinstance(d, SweepDemo)])
            sweep.finalise(SplitConfig(0.7, seed=0))
    return path


@pytest.fixture(scope="module")
def wipe_set(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_set(tmp_path_factory.mktemp("wipe") / "wipe.h5", [wipe_demo(i) for i in range(40)])


@pytest.fixture(scope="module")
def sweep_set(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_set(tmp_path_factory.mktemp("sweep") / "sweep.h5", [sweep_demo(i) for i in range(10)])


def weights(path: Path) -> dict[str, torch.Tensor]:
    model: dict[str, torch.Tensor] = read_checkpoint(path)["model"]
    return model


def assert_same_weights(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor], atol: float) -> None:
    assert a.keys() == b.keys()
    for name in a:
        torch.testing.assert_close(a[name], b[name], atol=atol, rtol=0.0, msg=name)


FAST_GMM = TrainConfig(epochs=40, batch_size=14, seed=3, threads=1)
#: bf16 autocast learns later than fp32 on the same run (0.69 of the mean path's error after
#: 32 epochs, 0.24 after 40; fp32 0.26): the whole run, and fp32's bound
BF16_EPOCHS, BF16_MAE_RATIO = FAST_GMM.epochs, 0.6


def test_gmm_training_beats_the_mean_trajectory_on_the_test_split(wipe_set: Path, tmp_path: Path) -> None:
    result = train(FAST_GMM, wipe_set, tmp_path / "run", progress=False)
    last = result.history[-1]
    baseline = last["test_mae_mean_m"]
    assert baseline > 0.04  # the stains move by +-0.1 m: the mean path is a poor plan
    assert last["test_mae_m"] < 0.6 * baseline
    assert result.history[0]["test_mae_m"] > last["test_mae_m"]
    for name in ("checkpoint.pt", "metrics.csv", "curves.png"):
        assert (tmp_path / "run" / name).stat().st_size > 0
    with open(tmp_path / "run" / "metrics.csv") as handle:
        rows = list(csv.DictReader(handle))
    assert [int(r["epoch"]) for r in rows] == list(range(1, 41))
    assert float(rows[-1]["test_mae_m"]) == pytest.approx(last["test_mae_m"])
    loaded = load(result.checkpoint)
    image = wipe_demo(39).virtual_image
    np.testing.assert_allclose(
        loaded.plan(image).trajectory, result.planner.plan(image).trajectory, atol=1e-6
    )


def test_gmm_checkpoint_holds_the_pixels_seen_in_half_the_training_images(tmp_path: Path) -> None:
    demos = [wipe_demo(i) for i in range(12)]
    for k, demo in enumerate(demos):  # black beyond the camera's view: 24 rows, in every 3rd image 16 more
        image = demo.virtual_image.copy()
        image[: 40 if k % 3 == 0 else 24] = 0
        demos[k] = dataclasses.replace(demo, virtual_image=image)
    data = write_set(tmp_path / "band.h5", demos)
    result = train(TrainConfig(epochs=1, batch_size=6, threads=1), data, tmp_path / "run", progress=False)
    with DemoDataset(data, WipeDemo) as dataset:
        train_rows = [40 if int(i) % 3 == 0 else 24 for i in dataset.split("train")]
    first_seen = 40 if sum(rows == 40 for rows in train_rows) > len(train_rows) / 2 else 24
    loaded = load(result.checkpoint)
    assert isinstance(loaded, GmmPlanner) and loaded.input_support is not None
    assert not loaded.input_support[:first_seen].any() and loaded.input_support[first_seen:].all()
    assert isinstance(result.planner, GmmPlanner)
    assert loaded.support_checksum() == result.planner.support_checksum()


def test_untrained_gmm_planner_starts_from_the_mean_motion(wipe_set: Path, tmp_path: Path) -> None:
    result = train(
        TrainConfig(epochs=1, batch_size=14, learning_rate=1e-9), wipe_set, tmp_path, progress=False
    )
    first = result.history[0]
    # with the EM bias and small output weights the plan is about the mean path
    assert first["test_mae_m"] == pytest.approx(first["test_mae_mean_m"], abs=0.01)


def test_lr_drop_runs_the_last_epochs_at_a_tenth_of_the_rate(wipe_set: Path, tmp_path: Path) -> None:
    config = TrainConfig(epochs=3, batch_size=14, learning_rate=2e-3, lr_drop_epochs=1, threads=1)
    result = train(config, wipe_set, tmp_path, progress=False)
    assert [row["lr"] for row in result.history] == pytest.approx([2e-3, 2e-3, 2e-4])
    with pytest.raises(LearningInputError, match="lr_drop_epochs"):
        TrainConfig(lr_drop_epochs=-1)


def test_seeded_runs_are_reproducible_and_bf16_trains(wipe_set: Path, tmp_path: Path) -> None:
    config = TrainConfig(epochs=3, batch_size=14, seed=5, threads=1)
    train(config, wipe_set, tmp_path / "a", progress=False)
    train(config, wipe_set, tmp_path / "b", progress=False)
    assert_same_weights(weights(tmp_path / "a/checkpoint.pt"), weights(tmp_path / "b/checkpoint.pt"), 0.0)
    bf16 = train(
        dataclasses.replace(FAST_GMM, epochs=BF16_EPOCHS, bf16=True), wipe_set, tmp_path / "c", progress=False
    )
    assert all(np.isfinite(row["train_loss"]) for row in bf16.history)
    # and it learns: below the mean path, and below where it started
    last = bf16.history[-1]
    assert last["test_mae_m"] < BF16_MAE_RATIO * last["test_mae_mean_m"]
    assert last["test_mae_m"] < bf16.history[0]["test_mae_m"]


def test_resume_after_sigkill_gives_the_weights_of_an_uninterrupted_run(
    wipe_set: Path, tmp_path: Path
) -> None:
    epochs = 12
    options = ["--data", str(wipe_set), "--epochs", str(epochs), "--batch-size", "7", "--seed", "2"]
    options += ["--threads", "1", "--no-progress"]
    killed, whole = tmp_path / "killed", tmp_path / "whole"
    process = subprocess.Popen(
        [sys.executable, "-m", "tableclean.learning.train", *options, "--out", str(killed)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    checkpoint = killed / "checkpoint.pt"
    deadline = time.monotonic() + 60.0
    done = 0
    while time.monotonic() < deadline and process.poll() is None:
        if checkpoint.exists():
            done = int(read_checkpoint(checkpoint)["epoch"])
            if done >= 3:
                break
        time.sleep(0.01)
    assert process.poll() is None, "the run ended before it could be killed"
    process.send_signal(signal.SIGKILL)
    process.wait()
    done = int(read_checkpoint(checkpoint)["epoch"])
    assert 3 <= done < epochs
    config = TrainConfig(epochs=epochs, batch_size=7, seed=2, threads=1)
    resumed = train(config, wipe_set, killed, resume=True, progress=False)
    assert [int(r["epoch"]) for r in resumed.history] == list(range(1, epochs + 1))
    train(config, wipe_set, whole, progress=False)
    assert_same_weights(weights(checkpoint), weights(whole / "checkpoint.pt"), atol=1e-6)


def test_mismatched_checkpoints_are_refused(wipe_set: Path, tmp_path: Path) -> None:
    config = TrainConfig(epochs=1, batch_size=14)
    train(config, wipe_set, tmp_path, progress=False)
    with pytest.raises(CheckpointError, match="--resume"):
        train(config, wipe_set, tmp_path, progress=False)
    with pytest.raises(CheckpointMismatchError, match="learning_rate"):
        train(TrainConfig(epochs=2, batch_size=14, learning_rate=0.01), wipe_set, tmp_path, resume=True)
    other = write_set(tmp_path / "other.h5", [wipe_demo(i) for i in range(100, 110)])
    with pytest.raises(CheckpointMismatchError, match="checksum"):
        train(config, other, tmp_path, resume=True, progress=False)
    # more epochs of the same GMM run is a resumption, not a mismatch
    longer = train(TrainConfig(epochs=2, batch_size=14), wipe_set, tmp_path, resume=True, progress=False)
    assert len(longer.history) == 2


def test_checkpoint_round_trip_and_corrupt_files(tmp_path: Path) -> None:
    planner = GmmPlanner()
    payload = {
        "planner": "gmm",
        "planner_config": planner.config.to_json(),
        "model": planner.network.state_dict(),
    }
    path = write_checkpoint(tmp_path / "c.pt", payload)
    again = read_checkpoint(path)
    assert again["planner"] == "gmm" and again["format"] == "tableclean.checkpoint"
    assert_same_weights(again["model"], planner.network.state_dict(), 0.0)
    assert not list(tmp_path.glob(".c.pt.tmp-*"))
    (tmp_path / "cut.pt").write_bytes(path.read_bytes()[:1000])
    with pytest.raises(CheckpointError, match="truncated"):
        read_checkpoint(tmp_path / "cut.pt")
    torch.save({"format": "tableclean.checkpoint", "version": 1, "evil": Path("x")}, tmp_path / "obj.pt")
    with pytest.raises(CheckpointError):  # weights_only refuses arbitrary objects
        read_checkpoint(tmp_path / "obj.pt")
    with pytest.raises(CheckpointError, match="no such"):
        read_checkpoint(tmp_path / "missing.pt")
    # text torch's unpickler would fail on with KeyError, IndexError or struct.error
    for name, text in [
        ("hello.pt", "hello\n"),
        ("abc.pt", "abc"),
        ("metrics.pt", "epoch,loss\n1,0.5"),
        ("g.pt", "G"),
    ]:
        (tmp_path / name).write_text(text)
        with pytest.raises(CheckpointError, match="not the zip archive torch"):
            read_checkpoint(tmp_path / name)
    with pytest.raises(CheckpointError, match="a folder, not a checkpoint"):
        read_checkpoint(tmp_path)


def test_epoch_batches_split_each_global_batch_across_ranks() -> None:
    single = epoch_batches(29, 10, seed=4, epoch=2)
    ranks = [epoch_batches(29, 10, seed=4, epoch=2, rank=r, world=2) for r in range(2)]
    assert [len(b) for b in single] == [10, 10, 9]
    for j, batch in enumerate(single):
        assert sorted(ranks[0][j] + ranks[1][j]) == sorted(batch)
    assert epoch_batches(29, 10, seed=4, epoch=3) != single
    assert len(epoch_batches(21, 10, seed=0, epoch=0, rank=0, world=2)) == 2  # the 1-sample batch is dropped


def test_ddmp_trains_in_three_stages_with_paper_schedules(sweep_set: Path, tmp_path: Path) -> None:
    result = train(
        TrainConfig(planner="ddmp", stage_epochs=(1, 2, 1), stage_batches=(4, 100, 100), threads=2),
        sweep_set,
        tmp_path / "all",
        progress=False,
    )
    assert [(int(r["stage"]), r["lr"]) for r in result.history] == [
        (1, 1e-3),
        (2, 1e-2),
        (2, 1e-2),
        (3, 1e-3),
    ]
    assert all(np.isfinite(r["train_loss"]) for r in result.history)
    assert DDMP_SCHEDULES[1].rate(20) == pytest.approx(5e-3) and DDMP_SCHEDULES[1].rate(500) == 1e-4
    assert DDMP_SCHEDULES[2].rate(3) == pytest.approx(5e-4) and DDMP_SCHEDULES[2].rate(30) == 1e-4
    torch.manual_seed(0)
    fresh = DdmpNetwork(DdmpPlannerConfig()).state_dict()
    runs = {}
    for stages, trained in (((46, 0, 0), "convs"), ((0, 40, 0), "fc")):
        config = TrainConfig(planner="ddmp", stage_epochs=stages, stage_batches=(7, 100, 100), threads=2)
        runs[trained] = train(config, sweep_set, tmp_path / trained, progress=False).history
        model = weights(tmp_path / trained / "checkpoint.pt")
        for name, value in model.items():
            if name.startswith(("convs", "fc")):  # parameters; the buffers hold data statistics
                changed = not torch.equal(value, fresh[name])
                assert changed == name.startswith(trained), name
    # stage 1 finds the unseen test markers through the soft-argmax (55 px off at the start)
    assert runs["convs"][0]["test_position_error_px"] > 30.0
    assert runs["convs"][-1]["test_position_error_px"] < 1.0
    # stage 2: the fully connected layers learn forcing terms from the marker position
    assert runs["fc"][-1]["test_forcing_nmse"] < 0.5 * runs["fc"][0]["test_forcing_nmse"]


def test_ddmp_stage3_learns_end_to_end_from_the_images(sweep_set: Path, tmp_path: Path) -> None:
    """Stage 3 trains the whole network on the forcing loss, the soft-argmax included: from
    untrained convolutions and stage-2 layers, one epoch at paper 2's 1e-3 against the same
    epoch at a learning rate of ~0."""
    finals = {}
    for name, rate in (("frozen", 1e-12), ("trained", 1e-3)):
        config = TrainConfig(
            planner="ddmp", stage_epochs=(0, 40, 1), stage_batches=(7, 100, 100), stage3_lr=rate, threads=2
        )
        history = train(config, sweep_set, tmp_path / name, progress=False).history
        assert int(history[-1]["stage"]) == 3
        finals[name] = history[-1]
    # measured: NMSE 0.83 -> 0.39, the soft-argmax 55 -> 46 px from the markers
    assert finals["trained"]["test_forcing_nmse"] < 0.6 * finals["frozen"]["test_forcing_nmse"]
    assert finals["trained"]["test_position_error_px"] < finals["frozen"]["test_position_error_px"] - 5.0


def test_ddmp_batches_count_clock_samples_as_paper2(sweep_set: Path) -> None:
    assert TrainConfig(planner="ddmp").global_batch == 100  # paper 2: 100 data points
    config = TrainConfig(planner="ddmp", stage_batches=(4, 100, 50))
    assert [config.batch_of(stage) for stage in range(3)] == [4, 100, 50]
    dataset = DemoDataset(sweep_set, SweepDemo)
    task = _DdmpTask(config, dataset, True, None)
    motions = len(dataset.split("train"))
    assert len(task.samples_for(0)) == motions  # stage 1: images with their object position
    assert len(task.samples_for(1)) == len(task.samples_for(2)) == motions * 480  # clock samples
    # a batch of data points scores as the motions it samples: all 480 samples of motion 2
    points = task.samples_for(2)
    batch = points.take([2 * 480 + n for n in range(480)][::-1])  # type: ignore[union-attr]
    network = task.planner.network.eval()
    with torch.no_grad():
        loss, metrics = task.step(network, batch, 2)
        whole = tuple(t[None] for t in task.train_samples[2])
        motion_loss, motion_metrics = task.step(network, whole, 2)
    assert float(loss) / 480 == pytest.approx(float(motion_loss), rel=1e-5)
    assert metrics[0] / 480 == pytest.approx(motion_metrics[0], rel=1e-5)  # the same soft-argmax
    assert TrainConfig(planner="ddmp", stage3_lr=1e-4).stage3_schedule().rate(30) == 1e-4
    assert TrainConfig(planner="ddmp").stage1_schedule().rate(500) == 1e-3  # paper 2: constant
    decaying = TrainConfig(planner="ddmp", stage1_decay_every=15).stage1_schedule()
    assert [decaying.rate(e) for e in (14, 15, 45, 500)] == pytest.approx([1e-3, 5e-4, 1.25e-4, 1e-4])
    with pytest.raises(LearningInputError, match="stage_batches"):
        TrainConfig(planner="ddmp", stage_batches=(4, 0, 100))


def red_disc_patches(path: Path) -> Path:
    yy, xx = np.mgrid[-6:7, -6:7]
    rgba = np.zeros((13, 13, 4), np.uint8)
    rgba[..., :3] = (200, 30, 30)
    rgba[..., 3] = np.where(yy**2 + xx**2 <= 25, 255, 0)
    np.savez(path, patch_0=rgba)
    return path


def test_ddmp_stage1_inserts_objects_from_the_command_line(
    sweep_set: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Paper 2 Fig. 5b: stage 1 with inserted objects finds them anywhere; without, it cannot."""
    patches = red_disc_patches(tmp_path / "objects.npz")
    assert len(load_object_patches(patches)) == 1
    common = ["train", "--planner", "ddmp", "--data", str(sweep_set), "--threads", "2", "--no-progress"]
    stage1 = ["--stage-epochs", "30", "0", "0", "--stage-batches", "7", "100", "100"]
    inserted = [*common, *stage1, "--stage1-patches", str(patches), "--stage1-augment", "3"]
    assert cli_main([*inserted, "--out", str(tmp_path / "inserted")]) == 0
    assert cli_main([*common, *stage1, "--out", str(tmp_path / "plain")]) == 0
    assert "trained ddmp for 30 epochs" in capsys.readouterr().out
    recorded = read_checkpoint(tmp_path / "inserted" / "checkpoint.pt")["train_config"]
    assert TrainConfig.from_json(recorded).stage1_patches == str(patches)
    # the unseen test motions with the marker covered and the disc put somewhere else
    test = load_split(DemoDataset(sweep_set, SweepDemo), "test", ("image", "object_px"))
    rng = np.random.default_rng(5)
    disc = load_object_patches(patches)[0]
    images, centres = [], []
    for image, centre in zip(test["image"], test["object_px"], strict=True):
        covered = cover_marker(image, centre, 10.0)
        moved, placed = paste_object(covered, disc, rng.uniform(30, 170, 2))
        images.append(moved)
        centres.append(placed)
    errors = {}
    for run in ("inserted", "plain"):
        planner = load(tmp_path / run / "checkpoint.pt")
        assert isinstance(planner, DdmpPlanner)
        errors[run] = evaluate_ddmp(planner, np.stack(images), np.stack(centres))
    assert errors["inserted"].position.error_px.max() < 3.0
    assert errors["plain"].position.error_px.max() > 4 * errors["inserted"].position.error_px.max()
    with pytest.raises(LearningInputError, match="patch_0"):
        np.savez(tmp_path / "empty.npz", other=np.zeros(3))
        load_object_patches(tmp_path / "empty.npz")
    with pytest.raises(LearningInputError, match="no such file"):
        TrainConfig(planner="ddmp", stage1_patches=str(tmp_path / "missing.npz"))


def test_two_process_torchrun_matches_one_process(wipe_set: Path, tmp_path: Path) -> None:
    torchrun = shutil.which("torchrun") or str(Path(sys.executable).with_name("torchrun"))
    options = ["--data", str(wipe_set), "--epochs", "3", "--batch-size", "14", "--seed", "6", "--no-progress"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    command = [*options, "--out", str(tmp_path / "ddp"), "--threads", "1"]
    completed = subprocess.run(
        [torchrun, "--standalone", "--nproc-per-node", "2", "-m", "tableclean.learning.train", *command],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )
    assert completed.returncode == 0, completed.stderr[-3000:]
    single = train(
        TrainConfig(epochs=3, batch_size=14, seed=6, threads=1), wipe_set, tmp_path / "one", progress=False
    )
    assert_same_weights(weights(tmp_path / "ddp/checkpoint.pt"), weights(single.checkpoint), atol=1e-4)
    ddp_history = read_checkpoint(tmp_path / "ddp/checkpoint.pt")["history"]
    assert ddp_history[-1]["test_mae_m"] == pytest.approx(single.history[-1]["test_mae_m"], rel=1e-3)


def test_tableclean_train_command(wipe_set: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = cli_main(
        ["train", "--data", str(wipe_set), "--out", str(tmp_path), "--epochs", "2", "--no-progress"]
    )
    assert code == 0
    assert "trained gmm for 2 epochs" in capsys.readouterr().out
    assert cli_main(["train", "--data", str(wipe_set), "--out", str(tmp_path), "--epochs", "2"]) == 2
    assert "--resume" in capsys.readouterr().err
    with pytest.raises(LearningInputError, match="augment_factor"):
        TrainConfig(augment_factor=0)


def test_the_anchor_term_teaches_small_anchored_where_the_paths_lie(wipe_set: Path, tmp_path: Path) -> None:
    """Eq. 7 alone leaves the anchor near the image's middle (the output bias takes up the offset);
    the anchor term pulls it onto the demonstrated paths' centres."""

    def anchor_miss(planner: object) -> float:
        assert isinstance(planner, GmmPlanner)
        with DemoDataset(wipe_set, WipeDemo) as dataset:
            demos = [dataset[int(i)] for i in dataset.split("test")]
        network = planner.network.eval()
        images = torch.from_numpy(np.stack([d.virtual_image for d in demos])).permute(0, 3, 1, 2)
        with torch.no_grad():
            anchors = network.anchor(network.prepare(images.float() / 255.0)).numpy()
        centres = np.stack([d.trajectory.mean(axis=0) for d in demos])
        return float(np.linalg.norm(anchors - centres, axis=1).mean())

    config = TrainConfig(
        arch="small-anchored", epochs=30, batch_size=14, learning_rate=5e-3, seed=3, threads=1
    )
    taught = train(config, wipe_set, tmp_path / "taught", progress=False)
    alone = train(
        dataclasses.replace(config, anchor_weight=0.0), wipe_set, tmp_path / "alone", progress=False
    )
    untrained = train(
        dataclasses.replace(config, epochs=1, learning_rate=1e-9), wipe_set, tmp_path / "u", progress=False
    )
    start = anchor_miss(untrained.planner)
    assert start > 0.1  # the image's middle is far from the stains
    assert anchor_miss(taught.planner) < 0.5 * min(start, anchor_miss(alone.planner))
    assert taught.history[-1]["test_mae_m"] < taught.history[-1]["test_mae_mean_m"]
    with pytest.raises(LearningInputError, match="anchor_weight"):
        TrainConfig(anchor_weight=-1.0)


def test_the_coverage_term_keeps_the_wipe_whole_where_the_demos_disagree_on_timing(tmp_path: Path) -> None:
    """Every stain is demonstrated twice, the stroke once each way, which the image cannot
    show: eq. 7's regression to the mean of the two draws a short stroke at the stain's
    centre; the coverage term asks the plan to pass over every demonstrated point and keeps
    the stroke's extent."""

    def either_way(index: int) -> WipeDemo:
        demo = wipe_demo(index // 2)
        return dataclasses.replace(demo, trajectory=demo.trajectory[::-1].copy()) if index % 2 else demo

    data = write_set(tmp_path / "either_way.h5", [either_way(i) for i in range(40)])

    def test_plans(planner: object) -> tuple[float, float]:
        assert isinstance(planner, GmmPlanner)
        with DemoDataset(data, WipeDemo) as dataset:
            demos = [dataset[int(i)] for i in dataset.split("test")]
        plans = planner.plan_many(np.stack([d.virtual_image for d in demos])).trajectory
        labels = np.stack([d.trajectory for d in demos])
        covered = coverage_loss(
            torch.from_numpy(labels), torch.from_numpy(np.asarray(plans, dtype=np.float64))
        )
        return float(np.median(path_length(plans) / path_length(labels))), float(covered.mean())

    config = TrainConfig(epochs=30, batch_size=14, learning_rate=3e-3, seed=3, threads=1)
    alone = train(config, data, tmp_path / "alone", progress=False)
    covering = train(
        dataclasses.replace(config, coverage_weight=1.0), data, tmp_path / "cover", progress=False
    )
    length_alone, coverage_alone = test_plans(alone.planner)
    length_covering, coverage_covering = test_plans(covering.planner)
    assert length_alone < 0.7  # the average of a stroke and its reverse is short
    assert length_covering > 2.0 * length_alone
    assert coverage_covering < 0.4 * coverage_alone
    assert covering.history[-1]["test_mae_m"] < covering.history[-1]["test_mae_mean_m"]


def test_the_coverage_term_applies_to_the_demos_of_its_tasks_only(wipe_set: Path, tmp_path: Path) -> None:
    config = TrainConfig(epochs=2, batch_size=14, seed=3, threads=1)
    plain = train(config, wipe_set, tmp_path / "plain", progress=False)
    other_task = dataclasses.replace(config, coverage_weight=5.0, coverage_tasks=("wipe-lentils",))
    unchanged = train(other_task, wipe_set, tmp_path / "lentils", progress=False)
    changed = train(
        dataclasses.replace(other_task, coverage_tasks=("wipe-marker",)), wipe_set, tmp_path / "m"
    )
    assert_same_weights(
        weights(tmp_path / "plain" / "checkpoint.pt"), weights(tmp_path / "lentils" / "checkpoint.pt"), 0.0
    )
    assert unchanged.history[-1]["train_loss"] == plain.history[-1]["train_loss"]
    assert changed.history[-1]["train_loss"] > plain.history[-1]["train_loss"]  # the term is in the loss
    with pytest.raises(LearningInputError, match="coverage_weight"):
        TrainConfig(coverage_weight=float("nan"))
    with pytest.raises(LearningInputError, match="coverage_tasks"):
        TrainConfig(coverage_tasks=("sweep",))
    with pytest.raises(LearningInputError, match="coverage_tasks"):
        TrainConfig(coverage_tasks=())


def test_the_augmentation_shift_can_be_narrowed_or_turned_off() -> None:
    assert TrainConfig(augment_factor=3).augmentation().max_shift_m == (0.08, 0.12)
    off = TrainConfig(augment_factor=3, augment_max_shift_m=(0, 0))
    assert off.augmentation().max_shift_m == (0.0, 0.0) and off.augmentation().factor == 3
    with pytest.raises(LearningInputError, match="augment_max_shift_m"):
        TrainConfig(augment_max_shift_m=(0.1, 0.1, 0.1))  # type: ignore[arg-type]
    with pytest.raises(LearningInputError, match="max_shift_m"):
        TrainConfig(augment_max_shift_m=(-0.1, 0.1))
    with pytest.raises(LearningInputError, match=r"got \(nan, 0.0\)"):  # in the order given
        TrainConfig(augment_max_shift_m=(float("nan"), 0.0))


def test_the_augmentation_blur_is_off_by_default_and_checked() -> None:
    assert TrainConfig(augment_factor=3).augmentation().blur_sigma_max == 0.0
    assert TrainConfig(augment_factor=3, augment_blur_max_px=1.2).augmentation().blur_sigma_max == 1.2
    for blur in (-1.0, float("nan"), 7.0):
        with pytest.raises(LearningInputError, match="augment_blur_max_px"):
            TrainConfig(augment_blur_max_px=blur)


def test_relaxed_winner_take_all_weights_the_best_set_of_each_demos_pool() -> None:
    losses = torch.tensor([[3.0, 1.0, 2.0, 5.0], [0.5, 4.0, 3.0, 2.0], [9.0, 8.0, 7.0, 6.0]])
    weights, best = hypothesis_weights(losses, None, 0.06)
    assert best.tolist() == [1, 0, 3]
    np.testing.assert_allclose(
        weights.numpy(),
        [[0.02, 0.94, 0.02, 0.02], [0.94, 0.02, 0.02, 0.02], [0.02, 0.02, 0.02, 0.94]],
        atol=1e-7,
    )
    # set 0 belongs to the dedicated demos; the others choose among sets 1 to 3
    dedicated = torch.tensor([False, False, True])
    weights, best = hypothesis_weights(losses, dedicated, 0.06)
    assert best.tolist() == [1, 3, 0]
    np.testing.assert_allclose(
        weights.numpy(), [[0.0, 0.94, 0.03, 0.03], [0.0, 0.03, 0.03, 0.94], [1.0, 0.0, 0.0, 0.0]], atol=1e-7
    )
    weights, best = hypothesis_weights(losses[:, :2], dedicated, 0.06)  # a pool of one set
    assert best.tolist() == [1, 1, 0]
    np.testing.assert_allclose(weights.numpy(), [[0.0, 1.0], [0.0, 1.0], [1.0, 0.0]])


def test_several_sets_draw_both_strokes_where_one_set_draws_their_mean(tmp_path: Path) -> None:
    """Every stain is demonstrated twice, the stroke once each way, which the image cannot
    show: one set of outputs regresses to the mean of the two, a short stroke; two sets
    trained by winner-take-all each draw a whole stroke, and the better of them is near
    the demo either way."""

    def either_way(index: int) -> WipeDemo:
        demo = wipe_demo(index // 2)
        return dataclasses.replace(demo, trajectory=demo.trajectory[::-1].copy()) if index % 2 else demo

    data = write_set(tmp_path / "either_way.h5", [either_way(i) for i in range(40)])
    with DemoDataset(data, WipeDemo) as dataset:
        demos = [dataset[int(i)] for i in dataset.split("test")]
    images = torch.from_numpy(np.stack([d.virtual_image for d in demos])).permute(0, 3, 1, 2) / 255.0
    labels = np.stack([d.trajectory for d in demos])

    def sets_of(planner: object) -> np.ndarray:
        """(demos, H, 200, 2): the GMR path of every set."""
        assert isinstance(planner, GmmPlanner)
        network = planner.network
        with torch.no_grad():
            sets, _ = network.split(network(network.prepare(images)))
            means = network.regress(sets.reshape(-1, 45)).means
        return means.reshape(len(demos), sets.shape[1], 200, 2).double().numpy()

    config = TrainConfig(epochs=30, batch_size=14, learning_rate=3e-3, seed=3, threads=1)
    one = train(config, data, tmp_path / "one", progress=False)
    two = train(dataclasses.replace(config, hypotheses=2), data, tmp_path / "two", progress=False)
    single, both = sets_of(one.planner), sets_of(two.planner)
    lengths = path_length(both.reshape(-1, 200, 2)).reshape(len(demos), 2) / path_length(labels)[:, None]
    assert float(np.median(path_length(single[:, 0]) / path_length(labels))) < 0.7
    assert float(np.median(lengths)) > 0.8
    nearest = np.abs(both - labels[:, None]).mean(axis=(2, 3)).min(axis=1)
    # 1.9 against 2.9 cm here: both nets miss the stains' spots by about as much
    assert float(np.median(nearest)) < 0.75 * float(
        np.median(np.abs(single[:, 0] - labels).mean(axis=(1, 2)))
    )
    loaded = load(two.checkpoint)
    np.testing.assert_allclose(
        loaded.plan(demos[0].virtual_image).trajectory,
        two.planner.plan(demos[0].virtual_image).trajectory,
        atol=1e-6,
    )


def test_the_coverage_tasks_demos_train_set_0_and_the_scores_learn_the_task(tmp_path: Path) -> None:
    """Dark stains are marker demos (the coverage term's task), light ones lentil demos: with
    the term on, the marker demos have set 0 to themselves, and the scores learn to pick it
    for their images and sets 1 to 2 for the others'."""

    def mixed(index: int) -> WipeDemo:
        demo = wipe_demo(index)
        if index % 2:
            return demo
        image = demo.virtual_image.copy()
        image[(image == 30).all(axis=2)] = 250
        return dataclasses.replace(demo, virtual_image=image, raw_image=image, task="wipe-lentils")

    data = write_set(tmp_path / "mixed.h5", [mixed(i) for i in range(40)])
    config = TrainConfig(
        epochs=30, batch_size=7, learning_rate=3e-3, seed=3, threads=1, hypotheses=3, coverage_weight=0.1
    )
    run = train(config, data, tmp_path / "run", progress=False)
    assert run.history[-1]["test_mae_m"] < 0.75 * run.history[-1]["test_mae_mean_m"]  # 0.64 here
    network = run.planner.network
    assert isinstance(network, GmmNetwork)
    with DemoDataset(data, WipeDemo) as dataset:
        demos = [dataset[int(i)] for i in dataset.split("test")]
    images = torch.from_numpy(np.stack([d.virtual_image for d in demos])).permute(0, 3, 1, 2) / 255.0
    with torch.no_grad():
        _, scores = network.split(network(network.prepare(images)))
    assert scores is not None
    picked = scores.argmax(dim=1).numpy()
    marker = np.array([d.task == "wipe-marker" for d in demos])
    assert marker.any() and (~marker).any()
    assert (picked[marker] == 0).all() and (picked[~marker] != 0).all()


def test_fine_tuning_starts_every_set_from_a_trained_one_set_checkpoint(
    wipe_set: Path, tmp_path: Path
) -> None:
    config = TrainConfig(epochs=2, batch_size=14, seed=3, threads=1)
    first = train(config, wipe_set, tmp_path / "one", progress=False)
    tuned = dataclasses.replace(
        config, epochs=1, hypotheses=3, init_checkpoint=str(first.checkpoint), hypothesis_noise=0.0
    )
    # a zero learning rate leaves the spread weights as they were loaded: every set is the first run's
    tuned_run = train(
        dataclasses.replace(tuned, learning_rate=1e-30), wipe_set, tmp_path / "tuned", progress=False
    )
    image = wipe_demo(39).virtual_image
    np.testing.assert_allclose(
        tuned_run.planner.plan(image).trajectory, first.planner.plan(image).trajectory, atol=1e-5
    )
    assert tuned_run.history[0]["test_mae_m"] == pytest.approx(first.history[-1]["test_mae_m"], rel=1e-4)
    with pytest.raises(LearningInputError, match="init_checkpoint: no such file"):
        dataclasses.replace(tuned, init_checkpoint=str(tmp_path / "none.pt"))
    with pytest.raises(LearningInputError, match="small-coords"):
        train(dataclasses.replace(tuned, arch="small-coords"), wipe_set, tmp_path / "coords", progress=False)
    # a checkpoint with the run's sets is loaded as it is: a fine-tune goes on from it
    again = dataclasses.replace(tuned, init_checkpoint=str(tuned_run.checkpoint), learning_rate=1e-30)
    again_run = train(again, wipe_set, tmp_path / "again", progress=False)
    ours, theirs = again_run.planner.network.state_dict(), tuned_run.planner.network.state_dict()
    assert ours.keys() == theirs.keys()
    for name in ours:
        torch.testing.assert_close(ours[name], theirs[name], atol=1e-6, rtol=0.0)
    with pytest.raises(LearningInputError, match="has 3 sets of outputs with dedicated tasks"):
        train(dataclasses.replace(again, hypotheses=2), wipe_set, tmp_path / "2")
    with pytest.raises(LearningInputError, match="wta_epsilon"):
        TrainConfig(wta_epsilon=1.0)
    with pytest.raises(LearningInputError, match="score_weight"):
        TrainConfig(score_weight=-1.0)
    with pytest.raises(LearningInputError, match="hypothesis_noise"):
        TrainConfig(hypothesis_noise=float("nan"))
