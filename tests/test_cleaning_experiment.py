"""Paper 1's experiment protocol (``tableclean experiment paper1``) on a tiny seeded run."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from tableclean.cleaning_experiment import (
    Experiment,
    Paper1Config,
    Paper1Results,
    lentil_distance_floor,
    markdown_report,
    paired_difference,
    run_paper1,
    with_distractors,
    write_paper1_outputs,
)
from tableclean.cleaning_pipeline import load_gmm_planner, random_table_scene
from tableclean.cli import main
from tableclean.errors import SceneError, TrajectoryInputError, UnknownArmError


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, Path]:
    out = tmp_path_factory.mktemp("paper1")
    status = main(
        ["experiment", "paper1", "--quick", "--tasks", "marker", "--out", str(out), "--no-progress"]
    )
    assert status == 0
    return json.loads((out / "results.json").read_text()), out


def test_quick_run_writes_the_report_figures_and_json(quick_run: tuple[dict, Path]) -> None:
    record, out = quick_run
    for name in ("fig7_marker_repetitions.png", "fig8_marker_top4.png", "fig11_distractors.png", "report.md"):
        assert (out / name).stat().st_size > 1000, name
    runs = {(e["planner"], e["condition"]) for e in record["experiments"]}
    assert runs == {
        ("learned", "plain"),
        ("learned", "distractors"),
        ("baseline", "plain"),
        ("baseline", "distractors"),
    }
    for e in record["experiments"]:
        assert e["truth"][0] == 100.0 and len(e["truth"]) == 3  # before, then 2 repetitions
        assert e["table_height_m"] == -0.10
    report = (out / "report.md").read_text()
    assert "| marker | learned | plain | 1 |" in report and "20.0 +- 15.0 %" in report
    for row in record["statistics"]:  # each row says whether its truth and segmented means meet < 10 %
        line = next(
            x
            for x in report.splitlines()
            if x.startswith(f"| marker | {row['planner']} | {row['condition']} |")
        )
        meets = " / ".join("yes" if row[k] < 10.0 else "no" for k in ("truth_mean", "segmented_mean"))
        assert line.endswith(f"| {meets} |") and f"| {row['truth_median']:.2f} % |" in line
    assert (
        record["config"]["repeat_when_clean"] is True
        and "wiped again along the paths planned so far" in report
    )
    plain = [e for e in record["experiments"] if e["condition"] == "plain"]
    assert all(set(e["repeated_paths"]) <= {2} for e in plain)  # the first repetition always plans
    for planner in ("learned", "baseline"):
        count = sum(len(e["repeated_paths"]) for e in plain if e["planner"] == planner)
        assert f"- marker, {planner}: {count} of 2" in report  # 1 scene, 2 repetitions


def test_the_baseline_cleans_and_the_record_holds_its_scores(quick_run: tuple[dict, Path]) -> None:
    record, _ = quick_run
    baseline = next(
        e for e in record["experiments"] if e["planner"] == "baseline" and e["condition"] == "plain"
    )
    assert baseline["truth"][-1] < 10.0  # segment-then-script wipes the seen stain off
    stats = {(s["planner"], s["condition"]): s for s in record["statistics"]}
    assert math.isclose(stats[("baseline", "plain")]["truth_mean"], baseline["truth"][-1], abs_tol=1e-4)


def test_the_record_pairs_learned_and_baseline_by_scene(quick_run: tuple[dict, Path]) -> None:
    record, out = quick_run
    final = {(e["planner"], e["condition"]): e["truth"][-1] for e in record["experiments"]}
    rows = {row["condition"]: row for row in record["comparisons"]}
    assert set(rows) == {"plain", "distractors"}
    for condition, row in rows.items():
        difference = final[("learned", condition)] - final[("baseline", condition)]
        assert row["scenes"] == 1 and math.isclose(row["mean"], difference, abs_tol=2e-5)
        assert row["better"] + row["tied"] + row["worse"] == 1
        assert row["ci95"] == [None, None] and row["wilcoxon_p"] is None  # one scene: no spread
    assert "| marker | plain | 1 |" in (out / "report.md").read_text()


def test_paired_difference_matches_scipy() -> None:
    rng = np.random.default_rng(4)
    baseline = rng.uniform(0.02, 0.08, 15)
    learned = baseline + rng.normal(0.005, 0.01, 15)
    learned[3] = baseline[3]  # one tie
    pair = paired_difference(learned, baseline)
    reference = stats.ttest_rel(learned, baseline).confidence_interval(0.95)
    np.testing.assert_allclose(pair.ci95, (reference.low, reference.high), rtol=1e-12)
    assert pair.mean == pytest.approx(np.mean(learned - baseline))
    assert pair.wilcoxon_p == pytest.approx(stats.wilcoxon(learned - baseline).pvalue)
    assert (pair.better, pair.tied, pair.worse) == (
        int((learned < baseline).sum()),
        1,
        int((learned > baseline).sum()),
    )
    same = paired_difference(baseline, baseline)
    assert same.mean == 0.0 and same.tied == 15 and math.isnan(same.wilcoxon_p)


def test_a_scene_without_a_score_is_left_out_of_the_pairs_and_counted() -> None:
    # m2 is NaN once every lentil has left the table: that scene cannot be paired
    def experiment(seed: int, planner: str, final: float) -> Experiment:
        truth = np.array([0.2, final])
        return Experiment("lentils", -0.1, seed, planner, "plain", truth, truth, (1.0, 2.0), 0, 0.0, None)  # type: ignore[arg-type]

    finals = {"learned": (0.05, math.nan, 0.04), "baseline": (0.04, 0.03, 0.05)}
    runs = [experiment(seed, p, f) for p, values in finals.items() for seed, f in enumerate(values)]
    results = Paper1Results(Paper1Config(tasks=("lentils",)), "", {}, tuple(runs), 0.0)
    (row,) = results.comparisons()
    assert row["scenes"] == 2 and row["unpaired"] == 1
    assert row["mean"] == pytest.approx(0.0) and (row["better"], row["worse"]) == (1, 1)


def test_paired_difference_refuses_unpaired_scores() -> None:
    with pytest.raises(TrajectoryInputError, match="one score per scene"):
        paired_difference([0.1, 0.2], [0.1])
    with pytest.raises(TrajectoryInputError, match="one score per scene"):
        paired_difference([], [])
    with pytest.raises(TrajectoryInputError, match="finite"):
        paired_difference([0.1, math.nan], [0.1, 0.2])


def test_runs_repeat_exactly_with_the_seed() -> None:
    planner = load_gmm_planner(None)
    config = Paper1Config(1, 1, (-0.10,), ("marker",), baseline=False, distractors=False, seed=3)
    a, b = (run_paper1(config, planner, progress=False) for _ in range(2))
    np.testing.assert_array_equal(a.experiments[0].truth, b.experiments[0].truth)
    assert "| marker | learned | plain | 1 |" in markdown_report(a)


def test_lentil_runs_report_where_corner_o_lies(tmp_path: Path) -> None:
    planner = load_gmm_planner(None)
    config = Paper1Config(1, 1, (-0.10,), ("lentils",), baseline=False, distractors=False)
    results = run_paper1(config, planner, progress=False)
    write_paper1_outputs(results, tmp_path)
    assert "is within the sponge's reach" in (tmp_path / "report.md").read_text()
    assert (tmp_path / "fig10_lentils_top4.png").is_file()


def test_lentil_floor_is_the_distance_from_the_reach_corner() -> None:
    # the default table: o = (-0.20, -0.25) is the band's own corner
    assert lentil_distance_floor("left", (-0.20, -0.25)) == 0.0
    # a table 15 cm nearer the robot: the band's corner (-0.20, -0.25) plus a half sponge
    # depth (2 cm) toward o = (-0.05, -0.25)
    assert lentil_distance_floor("left", (-0.05, -0.25)) == pytest.approx(0.13)
    assert lentil_distance_floor("right", (-0.05, 0.30)) == pytest.approx(np.hypot(0.13, 0.05))


def test_distractors_lie_in_the_other_arms_half_and_beside_the_table() -> None:
    scene = random_table_scene(2, "marker", "left", -0.10)
    eraser, shirt = with_distractors(scene, 2).distractors
    (x_far, x_near), (y_left, _) = scene.table.x_range, scene.table.y_range
    assert eraser.center[1] > 0.05 and x_far < eraser.center[0] < x_near
    # on the left arm's side (y < 0), its nearest point 1 cm or more beyond the table's edge
    assert shirt.center[1] + shirt.size[1] / 2 < y_left - 0.01 and shirt.color[0] > 150


def test_bad_settings_are_refused() -> None:
    with pytest.raises(TrajectoryInputError, match="scenes_per_height"):
        Paper1Config(scenes_per_height=0)
    with pytest.raises(SceneError, match="tasks"):
        Paper1Config(tasks=("dust",))
    with pytest.raises(UnknownArmError):
        Paper1Config(arm="middle")


def test_missing_checkpoint_is_a_clear_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    status = main(
        ["experiment", "paper1", "--quick", "--checkpoint", str(tmp_path / "none.pt"), "--out", str(tmp_path)]
    )
    assert status == 2
    assert "does not exist" in capsys.readouterr().err
