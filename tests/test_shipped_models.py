"""The shipped checkpoints in models/: small, documented, and reproducing their recorded metrics.

Each model's JSON names a fresh seeded validation set (task, count, seed) and the metrics the
model scored on it when it was made (``examples/train_shipped_models.py``). The test generates
that set again with the simulated world, runs the planner, and compares. The GMM is trained in
DAgger rounds: gmm_small_round0 to 3, then gmm_small. A round's follow-up demos start from the
tables the round before it leaves, so its validation set is made with that planner again, and
after round 0 the lentil teacher always drags to the end (``--lentil-shortfall 0``). From round 2
on a round trains on its set and the earlier rounds' from round 1, merged (DAgger's aggregation).
From round 3 on the marker teacher points the stroke axis to +x (``--fixed-axis-sign``) and wipes
with the fewest strokes that cover the stain (``--extra-strokes 0``), so those rounds take only
the lentil demos of rounds 1 and 2, and they are trained with a coverage term beside eq. 7 for the
marker wipes (``--coverage-weight 0.1``). gmm_small takes only the marker demos of its own set.
gmm_hypotheses, the planner ``clean`` uses, is gmm_small fine-tuned on gmm_small's set with six
sets of outputs and scores.
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tableclean.cli import main as tableclean
from tableclean.learning.demo_dataset import DatasetWriter, DemoDataset, SplitConfig, SweepDemo, WipeDemo
from tableclean.learning.gmm_planner import GmmPlanner
from tableclean.learning.planner import load
from tableclean.learning.planner_evaluation import summary_metrics
from tableclean.robots.icub import ICUB_REACH_X, ICUB_REACH_Y
from tableclean.sim.scene import default_icub_table
from tableclean.sim.scene_rendering import table_mask_virtual
from tableclean.sim.sweep_demos import SWEEP_SETTINGS, make_sweep_demos
from tableclean.vision.virtual_camera import VIRTUAL_FRAME

MODELS = Path(__file__).parents[1] / "models"
GMM_ROUNDS = ("gmm_small_round0", "gmm_small_round1", "gmm_small_round2", "gmm_small_round3", "gmm_small")
SHIPPED = (*GMM_ROUNDS, "gmm_hypotheses", "ddmp")
FIXED_AXIS = ("gmm_small_round3", "gmm_small")  # the rounds of the fixed-axis marker teacher
TEACHER_OPTIONS = "--reverse-probability 0 --lentil-strokes 1 --followups 0.5 --table-only"


def _record(name: str) -> dict[str, Any]:
    return dict(json.loads((MODELS / f"{name}.json").read_text()))


def _generator_settings(record: dict[str, Any]) -> list[dict[str, Any]]:
    """The ``generate`` settings of the model's set: one, or each merged set's."""
    settings = record["dataset"]["settings"]
    return [source["settings"] for source in settings["merged"]] if "merged" in settings else [settings]


def _validation_set(record: dict[str, Any], folder: Path) -> DemoDataset[Any]:
    spec = record["validation"]
    path = folder / f"{spec['task']}_{spec['count']}_{spec['seed']}.h5"
    if spec["task"] == "wipe":  # with the options the model's own set was made with
        count, seed = str(spec["count"]), str(spec["seed"])
        options = ["--task", "wipe", "--count", count, "--seed", seed, "--out", str(path)]
        extra = spec.get("generate_options", "").split()
        if "gathered_to_corner" not in _generator_settings(record)[-1]["teacher"]:
            extra.append("--gathered-drag-to-aim")  # the lentil teacher from before the setting
        if "--followup-planner" in extra:  # a planner shipped beside this one
            at = extra.index("--followup-planner") + 1
            extra[at] = str(MODELS / extra[at])
        options += extra
        assert tableclean(["generate", *options, "--workers", "1", "--no-progress"]) == 0
        return DemoDataset(path, WipeDemo)
    with DatasetWriter(path, SweepDemo, settings=SWEEP_SETTINGS, seed=spec["seed"]) as writer:
        writer.append_batch(make_sweep_demos(spec["count"], spec["seed"]))
        writer.finalise(SplitConfig(0.7, seed=spec["seed"]))
    return DemoDataset(path, SweepDemo)


def test_shipped_models_are_small_and_carry_their_settings() -> None:
    total = 0
    for name in SHIPPED:
        record = _record(name)
        checkpoint = MODELS / record["checkpoint"]
        total += checkpoint.stat().st_size + (MODELS / f"{name}.json").stat().st_size
        assert record["planner"] == load(checkpoint).kind
        assert record["seed"] == record["train_config"]["seed"]
        assert record["epochs"] == record["final_epoch"]["epoch"]
        assert {"task", "count", "seed", "checksum", "settings", "train", "test"} <= set(record["dataset"])
        assert any(key.startswith("train_") for key in record["metrics"])
        assert any(key.startswith("test_") for key in record["metrics"])
    assert total < 20 * 2**20, f"the shipped models take {total / 2**20:.1f} MiB"
    for name in GMM_ROUNDS:
        gmm = _record(name)
        for settings in _generator_settings(gmm):  # a teacher with a habit, half the wipes follow-ups
            assert settings["teacher"]["reverse_probability"] == 0.0 and settings["followup_fraction"] == 0.5
            assert settings["teacher"]["lentil_strokes"] == 1  # and a lentil habit: one stroke
            assert settings["table_only"]  # images as `clean` shows them to the planner
        assert gmm["train_config"]["lr_drop_epochs"] > 0
        # the fixed-axis rounds add the coverage term to eq. 7 for their marker wipes; the others do not
        coverage = gmm["train_config"].get("coverage_weight", 0.0)
        assert coverage == (0.1 if name in FIXED_AXIS else 0.0), (name, coverage)
        if name in FIXED_AXIS:
            assert gmm["train_config"]["coverage_tasks"] == ["wipe-marker"]
            assert gmm["train_command"].endswith("--coverage-weight 0.1")
    assert _record("gmm_small_round0")["validation"]["generate_options"] == TEACHER_OPTIONS
    assert "lentil_shortfall" not in _record("gmm_small_round0")["dataset"]["settings"]["teacher"]
    # the DAgger rounds: a round's follow-ups start from 1 to 4 passes of the round before it
    planners, own_sets = {}, {}
    for earlier, name in itertools.pairwise(GMM_ROUNDS):
        record = _record(name)
        habit = " --fixed-axis-sign --extra-strokes 0" if name in FIXED_AXIS else ""
        dagger = f"--followup-passes 4 --followup-planner {earlier}.pt"
        options = f"{TEACHER_OPTIONS} --lentil-shortfall 0{habit} {dagger}"
        assert record["validation"]["generate_options"] == options
        settings = record["dataset"]["settings"]
        own = _generator_settings(record)[-1]
        own_sets[name] = (
            settings["merged"][-1]["checksum"] if "merged" in settings else record["dataset"]["checksum"],
            own,
        )
        # its lentil teacher always drags to the end; round 0's stopped up to 2 cm short at random
        assert own["teacher"]["lentil_shortfall"] == 0.0 and own["followup_passes"] == 4
        assert own["teacher"].get("fixed_axis_sign", False) == (name in FIXED_AXIS)
        assert own["teacher"]["extra_strokes"] == (0 if name in FIXED_AXIS else 2)
        follower = load(MODELS / f"{earlier}.pt")
        assert isinstance(follower, GmmPlanner)
        planners[name] = f"gmm weights sha256:{follower.weights_checksum()}"
        if follower.input_support is not None:  # the support changes its plans
            planners[name] += f" input support sha256:{follower.support_checksum()}"
        assert own["followup_planner"] == planners[name]
    # rounds 2 on aggregate from round 1's set, each distinct demo once; the fixed-axis rounds take
    # only the lentil demos of the rounds of the other marker teacher, and gmm_small only the
    # marker demos of its own set
    lentils, marker = ["wipe-lentils"], ["wipe-marker"]
    for name, kept in (
        ("gmm_small_round2", {"gmm_small_round1": None, "gmm_small_round2": None}),
        (
            "gmm_small_round3",
            {"gmm_small_round1": lentils, "gmm_small_round2": lentils, "gmm_small_round3": None},
        ),
        (
            "gmm_small",
            {
                "gmm_small_round1": lentils,
                "gmm_small_round2": lentils,
                "gmm_small_round3": None,
                "gmm_small": marker,
            },
        ),
    ):
        merged = _record(name)
        sources = merged["dataset"]["settings"]["merged"]
        for source, (checksum, own) in zip(sources, (own_sets[r] for r in kept), strict=True):
            assert source["settings"] == own  # the round's generate options, its follow-up planner
            # gmm_small's sets of rounds 1 to 3 were made again, with the clearance rows, which moved
            # some demos' hand paths by hundredths of a millimetre (README): the rounds before it
            # were trained on the sets made before the rows
            assert (source["checksum"] == checksum) == (name != "gmm_small" or source is sources[-1])
        assert [source["settings"]["followup_planner"] for source in sources] == [planners[r] for r in kept]
        assert [source.get("tasks") for source in sources] == list(kept.values())
        assert max(source["num_demos"] for source in sources) < merged["dataset"]["count"] < 2 * 659
        assert merged["merge_command"].startswith("tableclean merge ")
        assert merged["merge_command"].count("--keep-task") == sum(v is not None for v in kept.values())
    ddmp = _record("ddmp")["train_config"]
    assert ddmp["stage1_patches"] is not None  # stage 1 on inserted objects (paper 2 Fig. 5b)
    assert ddmp["stage_batches"][1:] == [100, 100]  # paper 2's batch of 100 data points


def test_gmm_hypotheses_is_gmm_small_fine_tuned_with_six_sets_of_outputs() -> None:
    record, base = _record("gmm_hypotheses"), _record("gmm_small")
    config = record["train_config"]
    assert config["hypotheses"] == 6 and config["wta_epsilon"] == 0.05 and config["score_weight"] == 1.0
    assert Path(config["init_checkpoint"]).name == "gmm_small.pt"
    assert config["coverage_weight"] == 0.3 and config["coverage_tasks"] == ["wipe-marker"]
    assert record["planner_config"]["hypotheses"] == 6
    assert record["planner_config"]["dedicated_tasks"] == ["wipe-marker"]  # set 0 is the marker's
    assert record["train_command"].endswith("--hypotheses 6 --init-checkpoint gmm_small.pt")
    # gmm_small's set, made again by the recipe: the same sets, tasks kept, demos and split
    ours, theirs = record["dataset"], base["dataset"]
    assert (ours["count"], ours["train"], ours["test"]) == (theirs["count"], theirs["train"], theirs["test"])
    assert [(m["num_demos"], m.get("tasks")) for m in ours["settings"]["merged"]] == [
        (m["num_demos"], m.get("tasks")) for m in theirs["settings"]["merged"]
    ]
    planner = load(MODELS / "gmm_hypotheses.pt")
    assert isinstance(planner, GmmPlanner) and planner.config.hypotheses == 6
    assert planner.input_support is not None
    # the same teacher: gmm_small's JSON predates the flag that names its lentil teacher
    options = record["validation"]["generate_options"]
    assert " --gathered-drag-to-aim" in options
    assert options.replace(" --gathered-drag-to-aim", "") == base["validation"]["generate_options"]


def test_gmm_small_shows_its_network_the_pixels_its_training_images_showed() -> None:
    planner = load(MODELS / "gmm_small.pt")
    assert isinstance(planner, GmmPlanner) and planner.input_support is not None
    support = planner.input_support
    assert _record("gmm_small")["input_support"] == {
        "pixels": int(support.sum()),
        "sha256": planner.support_checksum(),
    }
    # the recording set-up's table (the right arm's, at -0.01 m) less the far part the camera's
    # view cut off: the whole reach band, and nothing off the table
    table = table_mask_virtual(default_icub_table(-0.01), inset_px=0.0)
    (x0, x1), (y0, y1) = ICUB_REACH_X, ICUB_REACH_Y["right"]
    (c0, r0), (c1, r1) = np.round(VIRTUAL_FRAME.table_to_pixels(np.array([[x0, y0], [x1, y1]]))).astype(int)
    assert support[r0:r1, c0:c1].all() and not support[~table].any()
    assert 0.5 * table.sum() < support.sum() < table.sum()
    # rounds 0 to 2 were trained before the support existed: their follow-ups are named by their
    # weights alone; round 3 has its own, from its own training images
    for name in GMM_ROUNDS[:-1]:
        earlier = load(MODELS / f"{name}.pt")
        assert isinstance(earlier, GmmPlanner)
        if name in FIXED_AXIS:
            assert earlier.input_support is not None
            assert _record(name)["input_support"] == {
                "pixels": int(earlier.input_support.sum()),
                "sha256": earlier.support_checksum(),
            }
        else:
            assert earlier.input_support is None and "input_support" not in _record(name)


def test_shipped_ddmp_met_issue_7_targets_on_its_test_split() -> None:
    """Marker < 1.5 px horizontal and < 3 px vertical; forcing NRMS < 5 % per DoF (x, y, yaw).

    What the training run recorded on its test split; the test below measures the model again
    on fresh scenes."""
    metrics = _record("ddmp")["metrics"]
    assert metrics["test_error_h_px"] < 1.5 and metrics["test_error_v_px"] < 3.0
    for dof in ("x", "y", "yaw"):
        assert metrics[f"test_forcing_nrms_{dof}"] < 0.05, dof


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_model_reproduces_its_validation_metrics(name: str, tmp_path: Path) -> None:
    record = _record(name)
    planner = load(MODELS / record["checkpoint"])
    measured = summary_metrics(planner, _validation_set(record, tmp_path), ("all",))
    recorded = record["validation"]["metrics"]
    assert set(measured) == set(recorded)
    # The same seeded scenes and weights: equal up to float32 summation order. A follow-up
    # planner's passes run the closed loop (plan, track, cleaning physics), which turns a last-bit
    # difference of another machine into other tables: rounds 1 to 3, recorded on the machine
    # that trained them, regenerate here (AMD EPYC, AVX2) 0.0-1.2 % off, each set still the same
    # on every run on one machine.
    followups = "--followup-planner" in record["validation"].get("generate_options", "")
    for key, value in recorded.items():
        assert measured[key] == pytest.approx(value, rel=3e-2 if followups else 1e-3, abs=1e-4), key
    # and the fresh scenes score like the data set's own test split (statistical tolerance)
    test = record["metrics"]
    if record["planner"] == "gmm":
        assert abs(measured["all_mae_m"] - test["test_mae_m"]) < 0.015
        assert np.isfinite(measured["all_distance_m"])
        # measured here, not read from the JSON: well under the mean path's error (0.37-0.43 of it)
        assert measured["all_mae_m"] < 0.5 * measured["all_mean_path_mae_m"]
    else:
        for key in ("error_h_px", "error_v_px"):
            assert abs(measured[f"all_{key}"] - test[f"test_{key}"]) < 3.0, key
        assert measured["all_forcing_nrms_max"] < 2.0 * test["test_forcing_nrms_max"] + 0.02
        # issue 7's limits on the fresh scenes: forcing NRMS < 5 % per DoF, the marker within
        # 3 px (its test split met < 1.5 px horizontally; these 8 scenes give 2.05 px)
        for dof in ("x", "y", "yaw"):
            assert measured[f"all_forcing_nrms_{dof}"] < 0.05, dof
        assert measured["all_error_h_px"] < 3.0 and measured["all_error_v_px"] < 3.0
