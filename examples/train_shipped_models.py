"""Make the shipped planner checkpoints, models/gmm_small.pt and models/ddmp.pt, with their JSON.

You will see each data set generated, each planner trained (``tableclean train``), then one
line per model with its test metrics. Each model ships as a slim checkpoint (weights, configs
and history; no optimiser state) beside a JSON with its configs, data-set settings, seed,
training time, final train/test metrics (``planner_evaluation.summary_metrics``, stored
images) and the metrics on a fresh seeded validation set that ``tests/test_shipped_models.py``
regenerates and checks. Data and runs go to ``--work``; a rerun resumes them.

    python examples/train_shipped_models.py            # models/ (~25 min on 2 cores: GMM 17, D-DMP 4-8)
    python examples/train_shipped_models.py --quick    # tiny sets, 1 epoch, into out/quick_models
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from tableclean.cli import main as tableclean
from tableclean.learning.checkpoint import read_checkpoint, write_checkpoint
from tableclean.learning.demo_dataset import DemoDataset, SweepDemo, WipeDemo
from tableclean.learning.planner import load
from tableclean.learning.planner_evaluation import summary_metrics

#: name -> (planner, task, demos, train options); paper 1's 659 wipes with factor-21 augmentation,
#: paper 2's 50 sweeps. Batches of 50 wipes / 1 sweep (480 samples): the sets are small, so more steps.
FULL = {
    "gmm_small": ("gmm", "wipe", 659, "--epochs 12 --batch-size 50 --augment 21 --workers 2 --threads 1"),
    "ddmp": ("ddmp", "sweep", 50, "--stage-epochs 100 400 120 --batch-size 1 --threads 1"),
}
QUICK = {
    "gmm_small": ("gmm", "wipe", 16, "--epochs 1 --batch-size 8 --threads 1"),
    "ddmp": ("ddmp", "sweep", 6, "--stage-epochs 1 1 1 --batch-size 2 --threads 1"),
}
#: The fresh validation sets: (demos, seed), generated again by the test.
VALIDATION = {"gmm_small": (12, 1000), "ddmp": (8, 1000)}
SEED = 0


def generate(task: str, count: int, seed: int, path: Path) -> None:
    status = tableclean(
        ["generate", "--task", task, "--count", str(count), "--seed", str(seed), "--out", str(path)]
    )
    if status != 0:
        raise SystemExit(status)


def ship(name: str, planner: str, task: str, count: int, options: str, work: Path, out: Path) -> dict:
    data, run = work / f"{task}{count}.h5", work / "runs" / name
    generate(task, count, SEED, data)
    command = ["train", "--planner", planner, "--data", str(data), "--out", str(run), "--seed", str(SEED)]
    if tableclean([*command, *options.split(), "--resume", "--no-progress"]) != 0:
        raise SystemExit(f"training {name} failed")
    payload = read_checkpoint(run / "checkpoint.pt")
    slim = {k: v for k, v in payload.items() if k not in ("optimiser", "rng", "format", "version")}
    slim["dataset"] = {**payload["dataset"], "path": data.name}
    write_checkpoint(out / f"{name}.pt", slim)
    model = load(out / f"{name}.pt")
    demo_type: type[WipeDemo] | type[SweepDemo] = WipeDemo if task == "wipe" else SweepDemo
    dataset: DemoDataset[Any] = DemoDataset(data, demo_type)
    val_count, val_seed = VALIDATION[name]
    val_data = work / f"{task}{val_count}_seed{val_seed}.h5"
    generate(task, val_count, val_seed, val_data)
    history = payload["history"]
    record = {
        "planner": planner,
        "checkpoint": f"{name}.pt",
        "command": "python examples/train_shipped_models.py",
        "train_command": " ".join(
            ["tableclean", *command[:4], data.name, "--out", f"runs/{name}", *command[7:], *options.split()]
        ),
        "planner_config": json.loads(payload["planner_config"]),
        "train_config": json.loads(payload["train_config"]),
        "dataset": {
            "task": task,
            "count": count,
            "seed": SEED,
            "train": len(dataset.split("train")),
            "test": len(dataset.split("test")),
            "checksum": dataset.checksum,
            "settings": dataset.settings,
        },
        "seed": SEED,
        "epochs": len(history),
        "train_seconds": round(sum(row["seconds"] for row in history), 1),
        "final_epoch": history[-1],
        "metrics": summary_metrics(model, dataset),
        "validation": {
            "task": task,
            "count": val_count,
            "seed": val_seed,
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
    parser.add_argument("--only", choices=tuple(FULL), help="make one of the models")
    args = parser.parse_args()
    work = Path(args.work or ("out/quick_work" if args.quick else "out/shipped_work"))
    out = Path(args.out or ("out/quick_models" if args.quick else "models"))
    out.mkdir(parents=True, exist_ok=True)
    for name, (planner, task, count, options) in (QUICK if args.quick else FULL).items():
        if args.only and name != args.only:
            continue
        record = ship(name, planner, task, count, options, work, out)
        shown = {k: round(v, 4) for k, v in record["metrics"].items() if k.startswith("test")}
        print(
            f"{out / record['checkpoint']}: {record['epochs']} epochs, {record['train_seconds']} s; {shown}"
        )


if __name__ == "__main__":
    main()
