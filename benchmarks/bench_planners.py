"""Speed of the two learned planners on this CPU; prints one flat JSON object.

- ``gmm_plan_ms``: ``GmmPlanner.plan`` on one (240, 320, 3) uint8 virtual image: validation,
  the ``small`` network, GMR at 200 times, trajectory and covariances out; median of repeats.
  Target (issue 7): < 5 ms.
- ``gmm_alexnet_plan_ms``: the same with the paper's ``alexnet`` network.
- ``ddmp_plan_ms``: ``DdmpPlanner.plan`` on one (200, 200, 3) image: the three full-resolution
  convolutions once, the fully connected part on 480 clock samples, the DMP rollout of
  480 samples x 3 DoFs; median. Target: < 15 ms (paper 2: 20 ms on a GTX1060).
- ``gmm_train_img_per_s``: training steps of the ``small`` network per second x batch 200
  (forward, GMR, paper-1 loss, backward, Adam step) on prepared 120 x 160 inputs, float32;
  ``gmm_train_bf16_img_per_s`` the same under bf16 autocast. Target: 1,000+ images/s.
- ``gmm_alexnet_train_img_per_s``: the same for ``alexnet`` at batch 32 (for scale).
- ``plan_threads``, ``train_threads``: torch CPU threads of the plan and the training timings.
  Plans run on one thread by default: a batch-1 forward pass gains little from a second one,
  and when other jobs share the two cores, two threads wait on each other and a plan can take
  30 times longer (measured 2.5 ms on one thread, 80 ms on two, on 2026-12-12).

    python benchmarks/bench_planners.py [--quick] [--plan-threads N]
"""

from __future__ import annotations

import argparse
import json
from functools import partial

import numpy as np
import torch

from tableclean.learning.ddmp_planner import DdmpPlanner
from tableclean.learning.gmm_planner import GmmNetwork, GmmPlanner, GmmPlannerConfig
from tableclean.learning.trajectory_loss import trajectory_loss

from timing import median_ms


def paths(count: int) -> np.ndarray:
    t = np.linspace(0.0, 1.0, 200)
    centres = np.random.default_rng(0).uniform([-0.4, -0.1], [-0.25, 0.1], (count, 2))
    return centres[:, None] + np.stack([0.03 * np.sin(2 * np.pi * t), 0.1 * (t - 0.5)], axis=1)[None]


def train_img_per_s(arch: str, batch: int, steps: int, bf16: bool) -> float:
    torch.manual_seed(0)
    network = GmmNetwork(GmmPlannerConfig(arch=arch))  # type: ignore[arg-type]
    network.init_output_bias(paths(16))
    optimiser = torch.optim.Adam(network.parameters(), lr=1e-3)
    inputs = torch.rand(batch, *network.input_shape) * 2.0 - 1.0
    targets = torch.as_tensor(paths(batch), dtype=torch.float32)

    def step() -> None:
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            outputs = network(inputs)
        result = network.regress(outputs)
        loss = trajectory_loss(targets, result.means, result.covariances).total.mean()
        optimiser.zero_grad(set_to_none=True)
        loss.backward()
        optimiser.step()

    return batch / (median_ms(step, steps, warmup=2) / 1e3)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats")
    parser.add_argument("--plan-threads", type=int, default=1, help="torch threads of the plans (default 1)")
    args = parser.parse_args()
    train_threads = torch.get_num_threads()
    torch.set_num_threads(args.plan_threads)
    repeats = 5 if args.quick else 30
    rng = np.random.default_rng(0)
    results: dict[str, float] = {"plan_threads": args.plan_threads, "train_threads": train_threads}

    torch.manual_seed(0)
    for arch, key in (("small", "gmm_plan_ms"), ("alexnet", "gmm_alexnet_plan_ms")):
        gmm = GmmPlanner(GmmPlannerConfig(arch=arch))  # type: ignore[arg-type]
        gmm.network.init_output_bias(paths(16))
        gmm.network.eval()
        virtual = rng.integers(0, 256, (240, 320, 3), dtype=np.uint8)
        results[key] = median_ms(partial(gmm.plan, virtual), repeats, warmup=3)

    ddmp = DdmpPlanner()
    ddmp.network.eval()
    camera = rng.integers(0, 256, (200, 200, 3), dtype=np.uint8)
    results["ddmp_plan_ms"] = median_ms(lambda: ddmp.plan(camera), repeats, warmup=3)

    torch.set_num_threads(train_threads)
    steps = 3 if args.quick else 10
    results["gmm_train_img_per_s"] = train_img_per_s("small", 200, steps, bf16=False)
    results["gmm_train_bf16_img_per_s"] = train_img_per_s("small", 200, steps, bf16=True)
    results["gmm_alexnet_train_img_per_s"] = train_img_per_s(
        "alexnet", 32, 2 if args.quick else 4, bf16=False
    )
    print(json.dumps({k: round(v, 3) for k, v in results.items()}))


if __name__ == "__main__":
    main()
