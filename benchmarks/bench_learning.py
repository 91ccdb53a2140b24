"""Speed of the learning core against the peer libraries; prints one flat JSON object.

Measured side by side in one run, on the CPU:

- ``gmr_torch_ms``: GMR (means and covariances) of 256 GMMs (K = 5, D = 3) at
  200 query times each, torch batched, median of repeats; ``gmr_reference_ms``:
  the same with ``gmr`` (``GMM.condition([0], [t]).to_mvn()`` per GMM and time),
  timed once over all 256 x 200 queries. ``gmr_max_abs_diff`` checks they agree.
- ``gmr_loss_fwd_bwd_ms``: parameterisation (200, 45) -> GMR at 200 times ->
  the paper-1 loss -> backward, float32, batch 200, median.
- ``dmp_torch_ms``: 64 DMP rollouts of 480 steps x 3 DoFs with their own
  weights, starts and goals, torch batched (float32), median;
  ``dmp_reference_ms``: 64 ``movement_primitives`` ``open_loop`` calls (its
  default RK4 Cython step), timed once.

A speedup is the reference time divided by ours. Targets (issue 4): GMR >= 20x,
loss forward + backward < 10 ms, DMP >= 10x.

    python benchmarks/bench_learning.py
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable

import numpy as np
import torch
from gmr import GMM
from movement_primitives.dmp import DMP

from tableclean.learning import (
    DmpConfig,
    GmmParameterisation,
    basis_forcing,
    gaussian_mixture_regression,
    rollout_torch,
    trajectory_loss,
)

from timing import median_ms


def once_ms(fn: Callable[[], object]) -> float:
    start = time.perf_counter()
    fn()
    return 1e3 * (time.perf_counter() - start)


def bench_gmr(rng: np.random.Generator) -> dict[str, float]:
    n_gmms, n_times = 256, 200
    means = rng.normal(size=(n_gmms, 5, 3))
    a = rng.normal(size=(n_gmms, 5, 3, 3)) / np.sqrt(3)
    covs = a @ np.swapaxes(a, -1, -2) + 0.3 * np.eye(3)
    times = np.linspace(-2.0, 2.0, n_times)
    means_t = torch.as_tensor(means)
    chol_t = torch.linalg.cholesky(torch.as_tensor(covs))
    times_t = torch.as_tensor(times)
    ours_ms = median_ms(lambda: gaussian_mixture_regression(means_t, chol_t, times_t), 20, warmup=3)
    ours = gaussian_mixture_regression(means_t, chol_t, times_t)

    priors = np.full(5, 0.2)
    reference_means = np.empty((n_gmms, n_times, 2))
    reference_covs = np.empty((n_gmms, n_times, 2, 2))

    def reference() -> None:
        for b in range(n_gmms):
            gmm = GMM(5, priors=priors, means=means[b], covariances=covs[b], random_state=0)
            for n, t in enumerate(times):
                mvn = gmm.condition([0], [t]).to_mvn()
                reference_means[b, n], reference_covs[b, n] = mvn.mean, mvn.covariance

    reference_ms = once_ms(reference)
    diff = max(
        float(np.abs(ours.means.numpy() - reference_means).max()),
        float(np.abs(ours.covariances.numpy() - reference_covs).max()),
    )
    return {
        "gmr_torch_ms": ours_ms,
        "gmr_reference_ms": reference_ms,
        "gmr_speedup": reference_ms / ours_ms,
        "gmr_max_abs_diff": diff,
    }


def bench_loss() -> dict[str, float]:
    gen = torch.Generator().manual_seed(0)
    param = GmmParameterisation()
    outputs = torch.randn(200, param.n_outputs, generator=gen).requires_grad_()
    times = torch.linspace(0.0, 1.0, 200)
    target = 0.1 * torch.randn(200, 200, 2, generator=gen)

    def step() -> None:
        gmm = param.to_gmm(outputs)
        gmr = gaussian_mixture_regression(gmm.means, gmm.scale_tril, times)
        trajectory_loss(target, gmr.means, gmr.covariances).total.mean().backward()
        outputs.grad = None

    return {"gmr_loss_fwd_bwd_ms": median_ms(step, 50, warmup=3)}


def bench_dmp(rng: np.random.Generator) -> dict[str, float]:
    n_dmps, n_steps, n_dofs, tau = 64, 480, 3, 4.8
    dt = tau / (n_steps - 1)
    cfg = DmpConfig(n_basis=10)
    weights = rng.normal(scale=0.2, size=(n_dmps, n_dofs, cfg.n_basis))
    starts = rng.normal(scale=0.1, size=(n_dmps, n_dofs))
    goals = rng.normal(scale=0.1, size=(n_dmps, n_dofs))

    weights_t = torch.as_tensor(weights, dtype=torch.float32)
    starts_t = torch.as_tensor(starts, dtype=torch.float32)
    goals_t = torch.as_tensor(goals, dtype=torch.float32)
    s = torch.exp(-cfg.alpha_s * torch.arange(n_steps) * dt / tau)

    def ours() -> None:
        with torch.no_grad():
            rollout_torch(basis_forcing(weights_t, s, cfg), starts_t, goals_t, tau, dt, cfg)

    ours_ms = median_ms(ours, 20, warmup=3)

    references = []
    for b in range(n_dmps):
        dmp = DMP(n_dofs, execution_time=tau, dt=dt, n_weights_per_dim=cfg.n_basis, smooth_scaling=True)
        # movement_primitives' forcing term is s k F, so its weights are k times ours
        dmp.set_weights(cfg.stiffness * weights[b])
        dmp.configure(start_y=starts[b], goal_y=goals[b])
        references.append(dmp)

    reference_ms = once_ms(lambda: [dmp.open_loop() for dmp in references])
    return {"dmp_torch_ms": ours_ms, "dmp_reference_ms": reference_ms, "dmp_speedup": reference_ms / ours_ms}


def main() -> None:
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    results = {**bench_gmr(rng), **bench_loss(), **bench_dmp(rng), "torch_threads": torch.get_num_threads()}
    print(
        json.dumps(
            {key: value if key == "gmr_max_abs_diff" else round(value, 3) for key, value in results.items()}
        )
    )


if __name__ == "__main__":
    main()
