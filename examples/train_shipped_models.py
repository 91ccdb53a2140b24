"""Make the shipped planner checkpoints, models/gmm_hypotheses.pt and models/ddmp.pt, with their JSON.

You will see each data set generated, each planner trained (``tableclean train``), then one
line per model with its test metrics. The GMM is trained in DAgger rounds (see
:data:`GMM_DAGGER_ROUNDS`): the follow-up demos of each round start from the tables the
previous round's planner leaves, and a round trains on its set and the earlier rounds' (see
:data:`AGGREGATED_FROM`; the rounds whose marker teacher differs take only the lentil demos of
the rounds before it, see :data:`FIXED_AXIS_FROM`, and the last round only the marker demos of
its own set, see :data:`MARKER_ONLY_FROM`). The last round, gmm_small, is then fine-tuned on its
own set with six sets of outputs and scores into gmm_hypotheses, the planner `clean` uses (see
:data:`FINE_TUNED`). Every round ships, as each one's validation set is made
with the round before it. Each model ships as a slim checkpoint (weights, configs and
history; no optimiser state) beside a JSON with its configs, data-set settings, seed,
training time, final train/test metrics (``planner_evaluation.summary_metrics``, stored
images) and the metrics on a fresh seeded validation set that ``tests/test_shipped_models.py``
regenerates and checks. Data and runs go to ``--work``; a rerun resumes them. The D-DMP's
stage 1 inserts object images cut from marker-free renders of fresh scenes (paper 2 Fig. 5b,
``objects.npz``).

    python examples/train_shipped_models.py            # models/ (40-80 min per GMM round on 2 cores)
    python examples/train_shipped_models.py --quick    # tiny sets, 1 epoch, one worker, into out/quick_models
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from tableclean.cli import main as tableclean
from tableclean.learning.checkpoint import read_checkpoint, write_checkpoint
from tableclean.learning.demo_dataset import DemoDataset, SweepDemo, WipeDemo
from tableclean.learning.gmm_planner import GmmPlanner
from tableclean.learning.planner import load
from tableclean.learning.planner_evaluation import summary_metrics

#: Paper 1's 659 wipes with factor-21 augmentation, paper 2's 50 sweeps. GMM batches of 50
#: wipes: the set is small, so more steps. D-DMP: paper 2's batch of 100 data points (clock
#: samples) in stages 2 and 3; stage 1's data points are images, 100 of them a step take ~2.5 s on
#: a CPU core, so stage 1 takes one image a step (3 variants per motion: its own and two with an
#: inserted object). Stage 3 is one epoch (168 steps, each ~33 images through the convolutions)
#: at 1e-4, so it refines stage 2 instead of undoing it. A learned soft-argmax gain (Levine et
#: al.'s temperature) keeps the map's mass on the object.
DDMP_OPTIONS = (
    "--stage-epochs 40 150 1 --stage-batches 1 100 100 --stage1-augment 3 --stage3-lr 1e-4"
    " --learned-temperature"
)
GMM_OPTIONS = "--epochs 48 --lr-drop-epochs 8 --batch-size 50 --augment 21 --workers 2 --threads 1"
#: The rounds of the fixed-axis teacher (:data:`FIXED_AXIS_FROM`) add a coverage term to eq. 7 for
#: their marker wipes (``--coverage-weight``, ``learning.trajectory_loss.coverage_loss``): eq. 7
#: alone planned them at 0.47 of their demos' length. Chosen on fresh selection sets
#: (benchmarks/experiments/HISTORY.md, "The coverage term").
COVERAGE_OPTIONS = "--coverage-weight 0.1"
#: ``tableclean generate`` options of the GMM's first round. Its teacher has a habit: it always
#: starts a wipe at the same end and steps to the same side. The default teacher picks both at
#: random, and the GMR path, a conditional mean, averages the four orders into a short stroke at the
#: stain's centre (one pass of the mean of 40 default demos leaves 33 % of the marker, of habitual
#: ones 11 %, of a single demo 8 %). Its lentil teacher always drags in one stroke: the default one
#: drags 55 % of random clusters in two (the wide ones, and narrow ones at random), and GMR's mean
#: of one- and two-stroke drags stops short of the corner. Half the wipes are follow-ups: the table
#: after an earlier, imperfect pass (``sim.wipe_demos``), so the planner learns the repetitions
#: after the first. The images are table-only, as ``tableclean clean`` shows them to the planner.
#: ``--gathered-drag-to-aim``: the shipped rounds' lentil teacher, from before
#: ``TeacherConfig.gathered_to_corner``; it dragged lentils already nearer corner o than the hand's
#: stop out of the corner (one drag of rounds 1-4's sets, none of the lentil demos gmm_small trains
#: on). Kept so that the recipe makes the shipped models' sets again; a new round would drop it.
TEACHER_OPTIONS = (
    "--reverse-probability 0 --lentil-strokes 1 --followups 0.5 --table-only --gathered-drag-to-aim"
)
#: DAgger rounds after the first (Ross et al. 2011): round k's follow-ups start from the tables that
#: 1 to 4 passes of round k-1's planner leave (``generate --followup-planner``), and the teacher
#: demonstrates there; the fresh demos are round 0's. A planner trained on the teacher's passes
#: alone meets tables in its own loop that no demo showed: its drags start inside the lentils and
#: stop short of the corner, and the lentils it leaves it never learned to reach.
GMM_DAGGER_ROUNDS = 4
QUICK_DAGGER_ROUNDS = 4
#: The DAgger rounds' lentil teacher always drags to the end. Round 0's stops up to 2 cm short at
#: random: a bias of 1 cm on average, which the planner's mean learned (its drags ended 0.8 cm
#: farther from the corner than the baseline's). In the closed loop, the teacher that knows the
#: true lentils leaves them 0.040 +- 0.025 m from the corner this way, 0.053 +- 0.043 m with the
#: shortfall (seed-7 scenes). Round 0 only has to make the follow-ups' tables.
DAGGER_TEACHER_OPTIONS = "--lentil-shortfall 0"
#: DAgger aggregates: a round trains on its own set and the sets of the rounds before it, from this
#: round on (``tableclean merge``, each distinct demo once: the fresh demos rounds share appear once).
#: Round 0's set is left out, as its lentil teacher stops short. Trained on its own set alone, the
#: second round wiped the marker better and dragged the lentils worse than the first (twice), as its
#: follow-ups show only the tables the first round leaves.
AGGREGATED_FROM = 1
#: From this round on the marker teacher points the stain's long axis to +x (``--fixed-axis-sign``)
#: and wipes with the fewest strokes that cover the stain (``--extra-strokes 0``: random extra
#: strokes move every turn in time, and the mean of such demos keeps 0.59 of a demo's extent).
#: The SVD's sign of that axis is not the stain's shape: on the experiment's scenes, the earlier
#: rounds' planner planned short strokes at the stain's centre (the spread of its path 0.2-0.8 cm
#: against 1.9 cm for the mean of 20 demos of the scene), as similar images showed wipes from
#: either end. Such a round takes only the lentil demos of the rounds before it (``merge
#: --keep-task``): their marker demos have the other teacher.
FIXED_AXIS_FROM = 3
#: From this round on a round takes only the marker demos of its own set. Round 3's planner stalled
#: on 3 of the paper-1 experiment's 15 marker tables (3.7 to 16 % left after 5 passes): the stain's
#: remnant 1-2 cm from the table's near edge, its plans 4-6 cm farther out. Round 4's follow-ups
#: start from the tables it leaves, and trained on, they end those stalls; its lentil demos, trained
#: on too, dragged 0.5 cm farther from the corner than round 3 on two fresh selection sets (mostly on
#: the -0.15 m table), so they stay out (benchmarks/experiments/HISTORY.md, "Round 4").
MARKER_ONLY_FROM = 4


def gmm_rounds(dagger_rounds: int) -> dict[str, str]:
    """Model name -> ``generate`` options of each GMM round, in training order; the last is gmm_small."""
    names = [f"gmm_small_round{k}" for k in range(dagger_rounds)] + ["gmm_small"]
    rounds = {names[0]: TEACHER_OPTIONS}
    for k, (previous, name) in enumerate(itertools.pairwise(names), start=1):
        habit = " --fixed-axis-sign --extra-strokes 0" if k >= FIXED_AXIS_FROM else ""
        rounds[name] = (
            f"{TEACHER_OPTIONS} {DAGGER_TEACHER_OPTIONS}{habit} --followup-passes 4 --followup-planner "
            f"{previous}.pt"
        )
    return rounds


def round_index(name: str, dagger_rounds: int) -> int:
    """The DAgger round of GMM model ``name``: k for gmm_small_round<k>, ``dagger_rounds`` for gmm_small."""
    return int(name.removeprefix("gmm_small_round")) if name != "gmm_small" else dagger_rounds


def gmm_train_options(name: str, options: str, dagger_rounds: int) -> str:
    """The ``tableclean train`` options of GMM round ``name``: ``options``, and from
    :data:`FIXED_AXIS_FROM` on the coverage term."""
    coverage = round_index(name, dagger_rounds) >= FIXED_AXIS_FROM
    return f"{options} {COVERAGE_OPTIONS}" if coverage else options


#: Fine-tuned models: name -> (the shipped model it starts from and whose set it trains on, its
#: ``tableclean train`` options). gmm_hypotheses is gmm_small with six sets of GMM outputs and
#: scores (``--hypotheses 6``, relaxed winner-take-all, ``learning/train.py``): the marker demos (the
#: coverage term's) have set 0 to themselves, with the term at 0.3; each lentil demo trains the
#: nearest of sets 1 to 5. The late drags' stragglers lie round corner o, and one GMR mean drew a
#: start 16-30 degrees round it from the teacher's; a set per start does not average them. 12
#: epochs, the last 4 at a tenth of 3e-4 (benchmarks/experiments/HISTORY.md, "Six sets of outputs").
FINE_TUNED = {
    "gmm_hypotheses": (
        "gmm_small",
        "--epochs 12 --lr 3e-4 --lr-drop-epochs 4 --batch-size 50 --augment 21 --workers 2 --threads 1"
        " --coverage-weight 0.3 --hypotheses 6",
    )
}
QUICK_FINE_TUNED = {
    "gmm_hypotheses": (
        "gmm_small",
        "--epochs 1 --batch-size 8 --threads 1 --coverage-weight 0.3 --hypotheses 6",
    )
}
#: name -> (planner, task, demos, train options, generate options), in training order.
FULL = {
    **{
        name: ("gmm", "wipe", 659, gmm_train_options(name, GMM_OPTIONS, GMM_DAGGER_ROUNDS), extra)
        for name, extra in gmm_rounds(GMM_DAGGER_ROUNDS).items()
    },
    **{
        name: ("gmm", "wipe", 659, options, gmm_rounds(GMM_DAGGER_ROUNDS)[base])
        for name, (base, options) in FINE_TUNED.items()
    },
    "ddmp": ("ddmp", "sweep", 50, f"{DDMP_OPTIONS} --threads 1", ""),
}
QUICK = {
    **{
        name: (
            "gmm",
            "wipe",
            10,
            gmm_train_options(name, "--epochs 1 --batch-size 8 --threads 1", QUICK_DAGGER_ROUNDS),
            extra,
        )
        for name, extra in gmm_rounds(QUICK_DAGGER_ROUNDS).items()
    },
    **{
        name: ("gmm", "wipe", 10, options, gmm_rounds(QUICK_DAGGER_ROUNDS)[base])
        for name, (base, options) in QUICK_FINE_TUNED.items()
    },
    "ddmp": ("ddmp", "sweep", 6, "--stage-epochs 1 1 1 --stage-batches 2 100 100 --threads 1", ""),
}


def aggregated(dagger_rounds: int) -> dict[str, tuple[str, ...]]:
    """GMM round -> the rounds whose sets it trains on, itself last, for the rounds that aggregate."""
    names = list(gmm_rounds(dagger_rounds))
    return {
        name: tuple(names[AGGREGATED_FROM : k + 1]) for k, name in enumerate(names) if k > AGGREGATED_FROM
    }


def kept_task(name: str, source: str, dagger_rounds: int) -> str | None:
    """The one task GMM round ``name`` takes of round ``source``'s set, or None for all its demos:
    the lentils of another marker teacher's set (:data:`FIXED_AXIS_FROM`), the marker of its own
    set from :data:`MARKER_ONLY_FROM` on."""
    at, of = round_index(name, dagger_rounds), round_index(source, dagger_rounds)
    if of < FIXED_AXIS_FROM <= at:
        return "wipe-lentils"
    return "wipe-marker" if of == at >= MARKER_ONLY_FROM else None


def shipped(dagger_rounds: int) -> tuple[str, ...]:
    """The models written to the model folder: both planners, every GMM round, as the test makes
    each round's validation set with the round before it again, and the fine-tuned models."""
    return (*gmm_rounds(dagger_rounds), *FINE_TUNED, "ddmp")


#: Object images for the D-DMP's stage 1: (count, scene seed); the scenes differ from the sets'.
OBJECTS = (16, 10_000)
#: The fresh validation sets: (demos, seed), generated with the model's options again by the test.
VALIDATION = {"gmm_small": (12, 1000), "ddmp": (8, 1000)}
#: ``--quick``'s validation sets: a few demos, as its training sets are tiny too (CI's smoke test
#: spent a third of its time making the full ones).
QUICK_VALIDATION = {"gmm_small": (4, 1000), "ddmp": (2, 1000)}
SEED = 0


class Recipe(NamedTuple):
    """What one run makes.

    Attributes:
        specs: model name -> (planner, task, demos, train options, generate options), in
            training order (:data:`FULL` or :data:`QUICK`).
        dagger_rounds: the GMM's DAgger rounds after the first.
        validation: ``"gmm_small"`` (every GMM round) and ``"ddmp"`` -> (demos, seed) of the
            fresh validation set.
        workers: ``generate``'s worker processes (the demos do not depend on it).
    """

    specs: dict[str, tuple[str, str, int, str, str]]
    dagger_rounds: int
    validation: dict[str, tuple[int, int]]
    workers: int


FULL_RECIPE = Recipe(FULL, GMM_DAGGER_ROUNDS, VALIDATION, workers=2)
#: one worker: on a few demos, starting a second process costs more than it saves
QUICK_RECIPE = Recipe(QUICK, QUICK_DAGGER_ROUNDS, QUICK_VALIDATION, workers=1)


def arguments(task: str, count: int, seed: int, out: str) -> list[str]:
    """``tableclean generate`` options for a set."""
    return ["--task", task, "--count", str(count), "--seed", str(seed), "--out", out]


def generate(
    task: str,
    count: int,
    seed: int,
    path: Path,
    options: str = "",
    models: tuple[Path, ...] = (),
    workers: int = 2,
) -> None:
    """``tableclean generate`` with ``workers`` processes; a ``--followup-planner`` file name is
    looked up in the folders ``models``."""
    extra = options.split()
    if "--followup-planner" in extra:
        at = extra.index("--followup-planner") + 1
        found = [folder / extra[at] for folder in models if (folder / extra[at]).is_file()]
        if not found:
            raise SystemExit(
                f"{extra[at]}, the planner of the follow-ups, is in none of {models}: make it first"
            )
        extra[at] = str(found[0])
    status = tableclean(
        ["generate", *arguments(task, count, seed, str(path)), *extra, "--workers", str(workers)]
    )
    if status != 0:
        raise SystemExit(status)


def object_patches(count: int, seed: int, path: Path) -> Path:
    """Cut ``count`` trash objects out of renders into ``path`` (RGBA ``patch_<k>``), odd k with the marker.

    Scene k (``random_sweep_scene(seed + k)``) is rendered twice, with the object on a whole
    pixel (a Newton step on its projection) and moved 0.2 m aside; the same seed gives the same
    sensor noise, so the difference is the object alone: alpha = difference / its median inside.
    Objects with the marker teach stage 1 the marker anywhere in the image, not only in the
    training motions' 35 spots; those without it, the real objects (paper 2 Fig. 5b).
    """
    from tableclean.sim.scene_generators import random_sweep_scene
    from tableclean.sim.sweep_rendering import object_pixel, render_sweep_frame

    patches: dict[str, Any] = {}  # np.savez keywords: the RGBA arrays
    for k in range(count):
        scene = random_sweep_scene(seed + k, region="train", with_marker=k % 2 == 1)
        position = np.asarray(scene.trash.position, dtype=float)
        step = 1e-4  # [m], finite-difference step of the projection's Jacobian
        for _ in range(2):
            px = object_pixel(scene, position)
            jacobian = np.column_stack(
                [(object_pixel(scene, position + step * e) - px) / step for e in np.eye(2)]
            )
            position = position + np.linalg.solve(jacobian, np.round(px) - px)
        shown = render_sweep_frame(scene, position)
        moved = render_sweep_frame(scene, position + np.array([0.0, -0.2]))  # ~45 px to the left
        col, row = np.round(shown.object_px).astype(int)
        half = 12  # [px], more than half the largest object (7 cm ~ 16 px)
        window = np.s_[row - half : row + half + 1, col - half : col + half + 1]
        difference = np.abs(shown.image[window].astype(float) - moved.image[window].astype(float)).sum(-1)
        inside = np.median(difference[difference > 0.5 * difference.max()])
        alpha = np.clip(difference / inside, 0.0, 1.0)
        patches[f"patch_{k}"] = np.dstack([shown.image[window], np.rint(255 * alpha).astype(np.uint8)])
    np.savez(path, **patches)
    return path


def data_path(work: Path, task: str, count: int, options: str, seed: int = SEED) -> Path:
    """The set ``generate`` writes with these options, in ``work``."""
    suffix = options.replace("--", "_").replace(" ", "").replace(".pt", "")  # the options in the file names
    return work / f"{task}{count}{'' if seed == SEED else f'_seed{seed}'}{suffix}.h5"


def ship(
    name: str, recipe: Recipe, sources: tuple[str, ...], work: Path, out: Path, models: tuple[Path, ...]
) -> dict:
    """Generate model ``name``'s data, train it (resumably), write its slim checkpoint and JSON to ``out``.

    ``recipe.specs[name]`` is its (planner, task, demos, train options, generate options); a
    follow-up planner of the generate options is looked up in ``models``. With ``sources``
    (model names, itself last) it trains on their sets merged (``tableclean merge``), made earlier.
    A fine-tuned model (:data:`FINE_TUNED`) starts from its base model, found in ``models``, and
    trains on the base's set.
    """
    specs, dagger_rounds = recipe.specs, recipe.dagger_rounds
    planner, task, count, options, extra = specs[name]
    data = data_path(work, task, count, extra)
    run = work / "runs" / name
    generate(task, count, SEED, data, extra, models, recipe.workers)
    merge_command: list[str] = []
    base = FINE_TUNED[name][0] if name in FINE_TUNED else None
    init: Path | None = None  # the checkpoint a fine-tuned model starts from
    if base is not None:
        found = [folder / f"{base}.pt" for folder in models if (folder / f"{base}.pt").is_file()]
        if not found:
            raise SystemExit(
                f"{base}.pt, the model {name} starts from, is in none of {models}: make it first"
            )
        init = found[0]
        options += f" --init-checkpoint {init}"
        if (work / f"{base}_aggregated.h5").is_file():
            data = work / f"{base}_aggregated.h5"
    elif sources:
        merged = [data_path(work, *specs[source][1:3], specs[source][4]) for source in sources]
        data = work / f"{name}_aggregated.h5"
        merge_command = ["merge", *(str(path) for path in merged), "--out", str(data)]
        for source, path in zip(sources, merged, strict=True):
            if (task_kept := kept_task(name, source, dagger_rounds)) is not None:
                merge_command += ["--keep-task", str(path), task_kept]
        if tableclean([*merge_command, "--no-progress"]) != 0:
            raise SystemExit(f"merging the sets of {', '.join(sources)} failed")
    extra_args = extra.split()
    command = ["train", "--planner", planner, "--data", str(data), "--out", str(run), "--seed", str(SEED)]
    if planner == "ddmp":
        options += f" --stage1-patches {object_patches(*OBJECTS, work / 'objects.npz')}"
    if tableclean([*command, *options.split(), "--resume", "--no-progress"]) != 0:
        raise SystemExit(f"training {name} failed")
    payload = read_checkpoint(run / "checkpoint.pt")
    slim = {k: v for k, v in payload.items() if k not in ("optimiser", "rng", "format", "version")}
    slim["dataset"] = {**payload["dataset"], "path": data.name}
    write_checkpoint(out / f"{name}.pt", slim)
    model = load(out / f"{name}.pt")
    demo_type: type[WipeDemo] | type[SweepDemo] = WipeDemo if task == "wipe" else SweepDemo
    dataset: DemoDataset[Any] = DemoDataset(data, demo_type)
    val_count, val_seed = recipe.validation["gmm_small" if planner == "gmm" else name]
    val_data = data_path(work, task, val_count, extra, val_seed)
    generate(task, val_count, val_seed, val_data, extra, models, recipe.workers)
    history = payload["history"]
    train_command = " ".join(
        ["tableclean", *command[:4], data.name, "--out", f"runs/{name}", *command[7:], *options.split()]
    ).replace(str(work / "objects.npz"), "objects.npz")
    if init is not None:
        train_command = train_command.replace(str(init), init.name)
    record = {
        "planner": planner,
        "checkpoint": f"{name}.pt",
        "command": "python examples/train_shipped_models.py",
        "generate_command": " ".join(
            [
                "tableclean",
                "generate",
                *arguments(task, count, SEED, data_path(work, task, count, extra).name),
                *extra_args,
            ]
        ),
        **(
            {"merge_command": " ".join(["tableclean", *merge_command]).replace(f"{work}/", "")}
            if merge_command
            else {}
        ),
        "train_command": train_command,
        "planner_config": json.loads(payload["planner_config"]),
        "train_config": json.loads(payload["train_config"]),
        "dataset": {
            "task": task,
            "count": len(dataset),
            "seed": SEED,
            "train": len(dataset.split("train")),
            "test": len(dataset.split("test")),
            "checksum": dataset.checksum,
            "settings": dataset.settings,
        },
        "seed": SEED,
        **({"stage1_objects": {"count": OBJECTS[0], "scene_seed": OBJECTS[1]}} if planner == "ddmp" else {}),
        "epochs": len(history),
        "train_seconds": round(sum(row["seconds"] for row in history), 1),
        "final_epoch": history[-1],
        **(
            {"input_support": {"pixels": int(model.input_support.sum()), "sha256": model.support_checksum()}}
            if isinstance(model, GmmPlanner) and model.input_support is not None
            else {}
        ),
        "metrics": summary_metrics(model, dataset),
        "validation": {
            "task": task,
            "count": val_count,
            "seed": val_seed,
            "generate_options": extra,
            "metrics": summary_metrics(model, DemoDataset(val_data, demo_type), ("all",)),
        },
    }
    (out / f"{name}.json").write_text(json.dumps(record, indent=2, sort_keys=True) + "\n")
    return record


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny sets and 1 epoch (CI smoke test)")
    parser.add_argument(
        "--work", default=None, help="data and runs (default out/shipped_work, or out/quick_work)"
    )
    parser.add_argument("--out", default=None, help="model folder (default models, or out/quick_models)")
    parser.add_argument(
        "--only", choices=tuple(FULL), help="make one of the models (a GMM round needs the round before it)"
    )
    args = parser.parse_args()
    work = Path(args.work or ("out/quick_work" if args.quick else "out/shipped_work"))
    out = Path(args.out or ("out/quick_models" if args.quick else "models"))
    out.mkdir(parents=True, exist_ok=True)
    rounds = work / "models"  # the GMM rounds that do not ship
    rounds.mkdir(parents=True, exist_ok=True)
    recipe = QUICK_RECIPE if args.quick else FULL_RECIPE
    ships, merges = shipped(recipe.dagger_rounds), aggregated(recipe.dagger_rounds)
    for name in recipe.specs:
        if args.only and name != args.only:
            continue
        target = out if name in ships else rounds
        record = ship(name, recipe, merges.get(name, ()), work, target, (out, rounds))
        shown = {k: round(v, 4) for k, v in record["metrics"].items() if k.startswith("test")}
        print(
            f"{out / record['checkpoint']}: {record['epochs']} epochs, {record['train_seconds']} s; {shown}"
        )


if __name__ == "__main__":
    main()
