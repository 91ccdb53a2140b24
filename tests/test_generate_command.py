"""``tableclean generate``: wipe and sweep data sets from the command line, resumable, with clear errors."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tableclean.cleaning_pipeline import DEFAULT_GMM_CHECKPOINT, SHIPPED_MODELS, load_gmm_planner
from tableclean.cli import main
from tableclean.learning.demo_dataset import DemoDataset, SweepDemo, WipeDemo
from tableclean.learning.gmm_planner import GmmPlanner
from tableclean.sim.wipe_demos import GENERATOR_VERSION


def test_generate_wipe_writes_a_checked_set_with_both_tasks_and_a_split(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "w.h5"
    args = ["generate", "--task", "wipe", "--count", "4", "--out", str(out), "--workers", "1"]
    assert main([*args, "--seed", "3", "--no-progress", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["count"] == 4 and report["resumed_from"] == 0
    assert (report["train"], report["test"]) == (3, 1)
    with DemoDataset(out, WipeDemo) as dataset:
        assert [d.task for d in dataset] == ["wipe-marker", "wipe-lentils"] * 2
        assert dataset.seed == 3 and dataset.settings["table_height"] == -0.01
    # run again: nothing left to make, the file is unchanged
    assert main([*args, "--seed", "3", "--no-progress", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["resumed_from"] == 4
    # asking for fewer demos than the file holds is a clear error
    assert main([*args[:4], "2", *args[5:], "--seed", "3", "--no-progress"]) == 2
    assert "already holds 4 demos" in capsys.readouterr().err


def test_generate_lentils_at_another_height_with_the_left_arm(tmp_path: Path) -> None:
    out = tmp_path / "l.h5"
    options = ["--task", "wipe-lentils", "--count", "2", "--arm", "left", "--table-height", "-0.05"]
    run = subprocess.run(
        [sys.executable, "-m", "tableclean", "generate", *options, "--out", str(out), "--workers", "1"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0, run.stderr
    assert f"wrote 2 wipe-lentils demos to {out}" in run.stdout
    assert "wipe-lentils demos:" in run.stderr  # the progress bar
    with DemoDataset(out, WipeDemo) as dataset:
        assert {(d.task, d.arm) for d in dataset} == {("wipe-lentils", "left")}
        assert all((d.trajectory[:, 1] < 0.01).all() for d in dataset)  # the left arm's half


def test_generate_with_followups_a_habitual_teacher_and_table_only_images_records_them(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "f.h5"
    args = ["generate", "--task", "wipe-marker", "--count", "2", "--out", str(out), "--workers", "1"]
    options = ["--followups", "1", "--followup-passes", "3", "--reverse-probability", "0", "--table-only"]
    options += ["--lentil-strokes", "1", "--lentil-shortfall", "0", "--fixed-axis-sign"]
    options += ["--extra-strokes", "0"]
    assert main([*args, *options, "--no-progress"]) == 0
    with DemoDataset(out, WipeDemo) as dataset:
        assert dataset.settings["followup_fraction"] == 1.0 and dataset.settings["followup_passes"] == 3
        assert dataset.settings["generator_version"] == GENERATOR_VERSION
        assert dataset.settings["teacher"]["reverse_probability"] == 0.0 and dataset.settings["table_only"]
        assert dataset.settings["teacher"]["lentil_strokes"] == 1
        assert dataset.settings["teacher"]["lentil_shortfall"] == 0.0
        assert dataset.settings["teacher"]["fixed_axis_sign"] is True
        assert dataset.settings["teacher"]["extra_strokes"] == 0
        assert dataset.settings["teacher"]["gathered_to_corner"] is True  # the default lentil teacher
    old = tmp_path / "old.h5"  # the shipped sets' lentil teacher: recorded by the key's absence
    old_args = [*args[:6], str(old), *args[7:], "--gathered-drag-to-aim", "--no-progress"]
    assert main(old_args) == 0
    with DemoDataset(old, WipeDemo) as dataset:
        assert "gathered_to_corner" not in dataset.settings["teacher"]
    capsys.readouterr()
    assert main([*args, "--lentil-shortfall", "-0.01", "--no-progress"]) == 2
    assert "TeacherConfig.lentil_shortfall must be finite and >= 0" in capsys.readouterr().err
    assert main([*args, "--extra-strokes", "11", "--no-progress"]) == 2
    assert "TeacherConfig.extra_strokes must be in [0, 10]" in capsys.readouterr().err
    # resuming with other settings is refused: the set would mix two kinds of demos
    assert main([*args[:4], "3", *args[5:], "--no-progress"]) == 2
    assert "settings" in capsys.readouterr().err


def test_generate_with_a_teacher_variability_records_it_and_varies_the_demos_by_it(tmp_path: Path) -> None:
    args = ["generate", "--task", "wipe-marker", "--count", "2", "--workers", "1", "--no-progress"]
    paths = {v: tmp_path / f"v{v}.h5" for v in ("0", "1", "2")}
    for value, out in paths.items():
        assert main([*args, "--out", str(out), "--teacher-variability", value]) == 0
    demos_at = {}
    for value, out in paths.items():
        with DemoDataset(out, WipeDemo) as dataset:
            assert dataset.settings["teacher"]["variability"] == float(value)
            demos_at[value] = list(dataset)
    # the same scenes (the same seed), demonstrated with more of the teacher's randomness
    for a, b in zip(demos_at["0"], demos_at["1"], strict=True):
        np.testing.assert_array_equal(a.virtual_image, b.virtual_image)
    roughness = {  # mean |second difference| of the hand's path [m]: its jitter and speed changes
        v: np.mean([np.abs(np.diff(d.trajectory, n=2, axis=0)).mean() for d in demos])
        for v, demos in demos_at.items()
    }
    assert roughness["0"] < roughness["1"] < roughness["2"]


def test_generate_with_a_followup_planner_records_it_and_starts_from_the_tables_it_leaves(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["generate", "--task", "wipe-lentils", "--count", "3", "--no-progress", "--followups", "1"]
    teacher, learner = tmp_path / "teacher.h5", tmp_path / "learner.h5"
    assert main([*args, "--out", str(teacher), "--workers", "1"]) == 0
    # two spawn workers: the planner travels to them pickled
    planner = ["--followup-planner", str(DEFAULT_GMM_CHECKPOINT)]
    assert main([*args, "--out", str(learner), "--workers", "2", *planner]) == 0
    with DemoDataset(teacher, WipeDemo) as moved, DemoDataset(learner, WipeDemo) as planned:
        assert "followup_planner" not in moved.settings
        shipped = load_gmm_planner(DEFAULT_GMM_CHECKPOINT)
        assert isinstance(shipped, GmmPlanner)  # named by its weights and its input support
        weights, support = shipped.weights_checksum(), shipped.support_checksum()
        assert (
            planned.settings["followup_planner"]
            == f"gmm weights sha256:{weights} input support sha256:{support}"
        )
        # the same drawn tables, each left by another earlier pass
        assert [d.seed for d in moved] == [d.seed for d in planned]
        assert all(a.scene_json != b.scene_json for a, b in zip(moved, planned, strict=True))
    capsys.readouterr()
    # resuming with another follow-up planner (or none) is refused
    assert main([*args[:4], "4", *args[5:], "--out", str(learner), "--workers", "1"]) == 2
    assert "settings" in capsys.readouterr().err


def test_bad_followup_planners_are_clear_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "x.h5"
    args = ["generate", "--count", "2", "--out", str(out), "--no-progress"]
    cases = [
        (["--followup-planner", str(DEFAULT_GMM_CHECKPOINT)], "also pass --followups"),
        (["--followups", "1", "--followup-planner", str(tmp_path / "none.pt")], "does not exist"),
        (["--followups", "1", "--followup-planner", str(SHIPPED_MODELS / "ddmp.pt")], "needs a gmm planner"),
        (["--task", "sweep", "--followup-planner", str(DEFAULT_GMM_CHECKPOINT)], "sweep demos have no"),
    ]
    for options, message in cases:
        assert main([*args, *options]) == 2
        assert message in capsys.readouterr().err
    assert not out.exists()


def test_generate_sweep_writes_a_sweep_set(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "s.h5"
    assert main(["generate", "--task", "sweep", "--count", "2", "--out", str(out), "--no-progress"]) == 0
    assert "wrote 2 sweep demos" in capsys.readouterr().out
    with DemoDataset(out, SweepDemo) as dataset:
        assert len(dataset) == 2 and dataset[0].image.shape == (200, 200, 3)


@pytest.mark.parametrize(
    "args",
    [
        ["--task", "mop"],
        ["--count", "0"],
        ["--workers", "0"],
        ["--arm", "middle"],
        ["--seed", "-1"],
        ["--followups", "1.5"],
        ["--followups", "half"],
        ["--followup-passes", "5"],
        ["--reverse-probability", "-0.1"],
        ["--teacher-variability", "3.5"],
        ["--teacher-variability", "nan"],
    ],
)
def test_bad_generate_options_are_rejected_by_the_parser(
    args: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["generate", "--out", str(tmp_path / "x.h5"), *args])
    assert exc.value.code == 2
    assert f"argument {args[0]}:" in capsys.readouterr().err  # the option named, not another error
    assert not (tmp_path / "x.h5").exists()


def test_an_unreachable_table_height_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "x.h5"
    assert main(["generate", "--count", "2", "--table-height", "0.4", "--out", str(out)]) == 2
    assert "table_height must be in" in capsys.readouterr().err
    assert not out.exists()


def test_merge_aggregates_two_dagger_rounds_with_their_shared_fresh_demos_once(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = [
        "generate",
        "--count",
        "6",
        "--seed",
        "2",
        "--followups",
        "0.5",
        "--no-progress",
        "--workers",
        "1",
    ]
    first, second, merged = tmp_path / "round1.h5", tmp_path / "round2.h5", tmp_path / "both.h5"
    assert main([*args, "--out", str(first)]) == 0
    assert main([*args, "--out", str(second), "--followup-planner", str(DEFAULT_GMM_CHECKPOINT)]) == 0
    capsys.readouterr()
    assert main(["merge", str(first), str(second), "--out", str(merged), "--no-progress", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    with DemoDataset(first, WipeDemo) as a, DemoDataset(second, WipeDemo) as b:
        fresh = [i for i in range(6) if a[i].scene_json == b[i].scene_json]  # no earlier pass
        assert 0 < len(fresh) < 6
        followups = [b[i] for i in range(6) if i not in fresh]
        with DemoDataset(merged, WipeDemo) as both:
            assert [d.scene_json for d in both] == [
                *(d.scene_json for d in a),
                *(d.scene_json for d in followups),
            ]
            planners = [source["settings"].get("followup_planner") for source in both.settings["merged"]]
            assert planners == [None, b.settings["followup_planner"]]
    assert report["count"] == 12 - len(fresh) and report["duplicates"] == len(fresh)
    assert report["train"] + report["test"] == report["count"]
    sweeps = tmp_path / "s.h5"
    assert main(["generate", "--task", "sweep", "--count", "1", "--out", str(sweeps), "--no-progress"]) == 0
    capsys.readouterr()
    assert main(["merge", str(first), str(sweeps), "--out", str(tmp_path / "x.h5")]) == 2
    assert "must be of one kind" in capsys.readouterr().err
    assert main(["merge", str(first), "--out", str(tmp_path / "x.h5")]) == 2
    assert "two or more" in capsys.readouterr().err
    lentils_of_first = ["--keep-task", str(first), "wipe-lentils"]
    two_sets = ["merge", str(first), str(second), "--out", str(tmp_path / "x.h5")]
    assert main([*two_sets, "--keep-task", str(first), "wipe-crumbs"]) == 2
    assert "tasks to keep must be some of wipe-marker, wipe-lentils" in capsys.readouterr().err
    assert main([*two_sets, "--keep-task", "y.h5", "wipe-lentils"]) == 2
    assert "y.h5 is not one of the sets to merge" in capsys.readouterr().err
    assert not (tmp_path / "x.h5").exists()
    filtered = tmp_path / "filtered.h5"
    assert main(["merge", str(first), str(second), "--out", str(filtered), *lentils_of_first, "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    with (
        DemoDataset(first, WipeDemo) as a,
        DemoDataset(second, WipeDemo) as b,
        DemoDataset(filtered, WipeDemo) as f,
    ):
        kept = [d.scene_json for d in a if d.task == "wipe-lentils"]
        kept += [d.scene_json for d in b if d.scene_json not in kept]
        assert [d.scene_json for d in f] == kept
        assert report["filtered"] == sum(d.task == "wipe-marker" for d in a) and report["count"] == len(kept)
        assert f.settings["merged"][0]["tasks"] == ["wipe-lentils"]


def _children(pid: int) -> list[int]:
    """The child processes of ``pid`` (Linux /proc)."""
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(c) for c in text.split()]


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux /proc")
def test_ctrl_c_while_the_workers_start_ends_with_one_line_and_no_traceback(tmp_path: Path) -> None:
    import signal
    import time

    out = tmp_path / "w.h5"
    command = [sys.executable, "-m", "tableclean", "generate", "--count", "8", "--workers", "2"]
    process = subprocess.Popen(
        [*command, "--seed", "3", "--out", str(out), "--no-progress"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group, as a terminal's Ctrl-C reaches it
        # Ctrl-C as a terminal gives it, even when pytest runs as a background job (SIGINT ignored)
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.monotonic() + 120
    while len(_children(process.pid)) < 2 and time.monotonic() < deadline and process.poll() is None:
        time.sleep(0.05)
    assert len(_children(process.pid)) >= 2, "the worker pool did not start"
    time.sleep(0.5)  # the workers are importing, before their initializer
    os.killpg(process.pid, signal.SIGINT)
    _, err = process.communicate(timeout=120)
    assert process.returncode == 130
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert err.strip().endswith("Run the same command again to resume.")
    assert f"{out} was not written" in err or f"{out} keeps every complete batch" in err
