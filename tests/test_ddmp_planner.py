"""The Deep-DMP planner of paper 2: soft-argmax, one conv pass per image, DMP rollout, goal and tau."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from tableclean.errors import LearningInputError
from tableclean.learning.ddmp_planner import (
    DdmpNetwork,
    DdmpPlanner,
    DdmpPlannerConfig,
    position_to_px,
    px_to_position,
    spatial_soft_argmax,
)
from tableclean.learning.dmp import rollout
from tableclean.learning.planner import DdmpOutputs, PlanOptions

SIZE = 200


@settings(max_examples=30, deadline=None)
@given(st.integers(0, SIZE - 1), st.integers(0, SIZE - 1))
def test_soft_argmax_finds_a_one_hot_peak(row: int, col: int) -> None:
    feature = torch.zeros(1, SIZE, SIZE, dtype=torch.float64)
    feature[0, row, col] = 50.0  # a logit far above the rest: softmax puts ~all mass there
    position = spatial_soft_argmax(feature)
    # paper 2 eqs. 3-4: M_x(k, l) = (k - 100) / 100 exactly, so pixel k maps back to k, not k + 1/2
    np.testing.assert_allclose(position.numpy(), [[(row - 100) / 100, (col - 100) / 100]], atol=1e-12)
    np.testing.assert_allclose(position_to_px(position).numpy(), [[col, row]], atol=1e-9)


@settings(max_examples=30, deadline=None)
@given(st.floats(30.0, 170.0), st.floats(30.0, 170.0), st.floats(1.0, 6.0))
def test_soft_argmax_finds_the_centre_of_a_gaussian_map_to_half_a_pixel(
    row: float, col: float, sigma: float
) -> None:
    rows, cols = np.meshgrid(np.arange(SIZE), np.arange(SIZE), indexing="ij")
    log_gaussian = -((rows - row) ** 2 + (cols - col) ** 2) / (2 * sigma**2)
    position = spatial_soft_argmax(torch.as_tensor(log_gaussian)[None])
    # pixel centres at integer coordinates (OpenCV's, and sim's ``object_px``): a sampled Gaussian
    # of sigma >= 1 px has its centroid at its centre to ~1e-8 px, so no half-pixel shift hides here
    np.testing.assert_allclose(position_to_px(position).numpy()[0], [col, row], atol=0.01)
    back = px_to_position(position_to_px(position))
    torch.testing.assert_close(back, position)


def test_network_runs_the_convolutions_once_per_image_for_all_480_clock_samples() -> None:
    torch.manual_seed(0)
    network = DdmpNetwork(DdmpPlannerConfig())
    assert [m.out_channels for m in network.convs if isinstance(m, torch.nn.Conv2d)] == [8, 8, 32]
    calls: list[tuple[int, ...]] = []
    network.convs[0].register_forward_hook(lambda module, args, out: calls.append(tuple(out.shape)))
    images = torch.rand(2, 3, SIZE, SIZE)
    clock = torch.as_tensor(np.exp(-4.6 * np.linspace(0, 1, 480)), dtype=torch.float32)
    forcing, position = network(images, clock)
    assert calls == [(2, 8, SIZE, SIZE)]  # full resolution, one pass for the 2 x 480 samples
    assert forcing.shape == (2, 480, 3) and position.shape == (2, 2)
    assert bool((position >= -1).all()) and bool((position < 1).all())
    target = torch.zeros_like(forcing)
    loss = torch.nn.functional.mse_loss(network.normalised_forcing(forcing), target)
    assert torch.isfinite(loss)
    loss.backward()
    first = network.convs[0]
    assert isinstance(first, torch.nn.Conv2d) and first.weight.grad is not None
    assert float(first.weight.grad.abs().sum()) > 0


def test_forward_gathers_each_data_points_soft_argmax_from_its_image() -> None:
    torch.manual_seed(0)
    network = DdmpNetwork(DdmpPlannerConfig()).eval()
    images = torch.rand(2, 3, SIZE, SIZE)
    index = torch.tensor([1, 0, 1, 1])
    clock = torch.rand(4, 1)
    with torch.no_grad():
        forcing, position = network(images, clock, None, index)
        alone = network.position(images)
    torch.testing.assert_close(position, alone[index])
    torch.testing.assert_close(forcing, network.forcing(alone[index], clock))
    assert forcing.shape == (4, 1, 3)


def test_learned_temperature_scales_the_map_before_the_soft_argmax() -> None:
    torch.manual_seed(0)
    plain = DdmpNetwork(DdmpPlannerConfig())
    assert plain.log_gain is None and "log_gain" not in plain.state_dict()  # paper 2 as written
    tempered = DdmpNetwork(DdmpPlannerConfig(learned_temperature=True))
    tempered.load_state_dict({**plain.state_dict(), "log_gain": torch.tensor(np.log(10.0))})
    assert any(p is tempered.log_gain for p in tempered.vision_parameters())
    images = torch.rand(2, 3, SIZE, SIZE)
    with torch.no_grad():
        reduced = plain.convs(images * 2.0 - 1.0).mean(dim=1)
        torch.testing.assert_close(tempered.position(images), spatial_soft_argmax(10.0 * reduced))
    # a config written before the option reads as paper 2's network
    old = {k: v for k, v in json.loads(DdmpPlannerConfig().to_json()).items() if k != "learned_temperature"}
    assert DdmpPlannerConfig.from_json(json.dumps(old)) == DdmpPlannerConfig()


def test_given_position_skips_the_convolutions() -> None:
    network = DdmpNetwork(DdmpPlannerConfig())
    calls: list[int] = []
    network.convs[0].register_forward_hook(lambda module, args, out: calls.append(1))
    position = torch.tensor([[0.1, -0.2]])
    forcing, used = network(torch.zeros(1, 3, SIZE, SIZE), torch.linspace(1, 0.01, 480), position)
    assert calls == [] and forcing.shape == (1, 480, 3) and torch.equal(used, position)


@pytest.fixture(scope="module")
def planner() -> DdmpPlanner:
    torch.manual_seed(3)
    planner = DdmpPlanner(DdmpPlannerConfig(start=(0.1, -0.2, 0.0), goal=(0.4, 0.1, 0.5)))
    with torch.no_grad():  # forcing terms of a few cm, so the motion is not a plain spring
        planner.network.forcing_std.fill_(0.05)
    planner.network.eval()
    return planner


def image(seed: int) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (SIZE, SIZE, 3), dtype=np.uint8)


def test_plan_rolls_out_the_predicted_forcing_terms_as_a_plain_dmp(planner: DdmpPlanner) -> None:
    plan = planner.plan(image(0))
    raw = plan.raw
    assert isinstance(raw, DdmpOutputs) and plan.covariance is None
    assert plan.trajectory.shape == (480, 3) and raw.forcing_terms.shape == (480, 3)
    assert raw.position.shape == (2,) and raw.position_px.shape == (2,)
    cfg = planner.config
    reference = rollout(raw.forcing_terms, cfg.start, cfg.goal, cfg.tau, cfg.tau / 479, cfg.dmp)
    np.testing.assert_allclose(plan.trajectory, reference.x, atol=1e-12)
    np.testing.assert_allclose(raw.clock, reference.s, atol=1e-12)
    np.testing.assert_allclose(plan.trajectory[0], cfg.start)
    assert np.abs(raw.forcing_terms).max() > 1e-3


def test_goal_change_and_temporal_scaling_work_as_for_a_plain_dmp(planner: DdmpPlanner) -> None:
    base = planner.plan(image(1))
    goal = np.array([0.2, 0.3, -0.4])
    moved = planner.plan(image(1), PlanOptions(goal=goal))
    cfg = planner.config
    reference = rollout(moved.raw.forcing_terms, cfg.start, goal, cfg.tau, cfg.tau / 479, cfg.dmp)
    np.testing.assert_allclose(moved.trajectory, reference.x, atol=1e-12)
    np.testing.assert_allclose(moved.raw.forcing_terms, base.raw.forcing_terms)  # the image sets F
    # by t = tau the DMP has closed all but a few % of the way to whichever goal it has (eq. 2)
    for plan, end in ((moved, goal), (base, np.array(cfg.goal))):
        assert np.abs(plan.trajectory[-1] - end).max() < 0.05 * np.abs(end - np.array(cfg.start)).max()
    slow = planner.plan(image(1), PlanOptions(tau=2.5))
    # tau stretches time only: the same path at the same clock samples, 2.5 times slower
    np.testing.assert_allclose(slow.trajectory, base.trajectory, atol=1e-9)
    np.testing.assert_allclose(slow.times, 2.5 * base.times)
    with pytest.raises(LearningInputError, match="tau"):
        planner.plan(image(1), PlanOptions(tau=-1.0))
    with pytest.raises(LearningInputError, match="goal"):
        planner.plan(image(1), PlanOptions(goal=[1.0, 2.0]))


def test_plan_many_batches_the_torch_rollout_and_agrees_with_plan(planner: DdmpPlanner) -> None:
    images = np.stack([image(i) for i in range(10)])  # above 8: the batched torch rollout
    starts = np.random.default_rng(0).uniform(-0.2, 0.2, (10, 3))
    many = planner.plan_many(images, PlanOptions(start=starts))
    assert many.trajectory.shape == (10, 480, 3) and many.raw.forcing_terms.shape == (10, 480, 3)
    for i in (0, 9):
        one = planner.plan(images[i], PlanOptions(start=starts[i]))
        np.testing.assert_allclose(many.trajectory[i], one.trajectory, atol=1e-9)
        np.testing.assert_allclose(many.raw.position[i], one.raw.position, atol=1e-6)


@pytest.mark.parametrize("arch", ["small-keypoints", "small-anchored"])
def test_the_soft_argmax_networks_make_their_grids_on_the_inputs_device(arch: str) -> None:
    """``train --device cuda`` moves the networks to the GPU; the soft-argmax's pixel grids must
    follow. PyTorch's meta device stands in for CUDA here: a CPU tensor mixed in raises on both."""
    from tableclean.learning.gmm_planner import GmmNetwork, GmmPlannerConfig

    meta = torch.device("meta")
    assert spatial_soft_argmax(torch.zeros(1, 4, 4, device=meta)).device == meta
    ddmp = DdmpNetwork(DdmpPlannerConfig()).to(meta)
    forcing, position = ddmp(torch.zeros(2, 3, SIZE, SIZE, device=meta), torch.zeros(480, device=meta))
    assert forcing.device == position.device == meta
    gmm = GmmNetwork(GmmPlannerConfig(arch=arch)).to(meta)  # type: ignore[arg-type]
    assert gmm(gmm.prepare(torch.zeros(2, 3, 240, 320, device=meta))).device == meta


def test_the_ddmp_planner_refuses_a_wipe_task() -> None:
    planner = DdmpPlanner()
    with pytest.raises(LearningInputError, match="task: the Deep-DMP planner has one task"):
        planner.plan(np.zeros((200, 200, 3), np.uint8), PlanOptions(task="wipe-marker"))
