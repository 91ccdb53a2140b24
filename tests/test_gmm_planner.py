"""The GMM planner of paper 1: both architectures, the EM-initialised head, GMR outputs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from tableclean.cleaning_pipeline import LearnedPathPlanner, plan_for_arm
from tableclean.errors import CheckpointError, LearningInputError
from tableclean.learning.checkpoint import write_checkpoint
from tableclean.learning.gmm_planner import (
    UNTRAINED_ANCHOR_M,
    GmmNetwork,
    GmmPlanner,
    GmmPlannerConfig,
    input_support,
    parameter_count,
)
from tableclean.learning.planner import PlanOptions, load
from tableclean.learning.trajectory_loss import trajectory_loss


def paths(count: int, seed: int = 0) -> np.ndarray:
    """(count, 200, 2) strokes [m]: a sine in x and a line in y, at random table spots."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, 200)
    centres = rng.uniform([-0.4, -0.1], [-0.25, 0.1], (count, 2))
    shape = np.stack([0.03 * np.sin(2 * np.pi * t), 0.1 * (t - 0.5)], axis=1)
    return centres[:, None, :] + shape[None]


@pytest.mark.parametrize(
    ("arch", "count"),
    [
        ("small", 685_213),
        ("small-coords", 685_213 + 2 * 16 * 4 * 4),
        ("small-keypoints", 685_213 + (16 * 16 * 9 + 16) + (16 * 32 + 32) + 64 * 128),
        ("small-anchored", 685_213 + (16 * 16 * 9 + 16) + (16 + 1)),
        ("alexnet", 59_281_261),
    ],
)
def test_both_archs_map_images_to_45_outputs_with_a_finite_loss(arch: str, count: int) -> None:
    torch.manual_seed(0)
    network = GmmNetwork(GmmPlannerConfig(arch=arch))  # type: ignore[arg-type]
    assert parameter_count(network) == count
    network.init_output_bias(paths(8))
    images = torch.rand(2, 3, 240, 320)
    prepared = network.prepare(images)
    assert prepared.shape == (2, *network.input_shape)
    assert float(prepared.min()) >= -1.0 and float(prepared.max()) <= 1.0
    outputs = network(prepared)
    assert outputs.shape == (2, 45) and outputs.dtype == torch.float32
    result = network.regress(outputs)
    assert result.means.shape == (2, 200, 2) and result.covariances.shape == (2, 200, 2, 2)
    loss = trajectory_loss(torch.as_tensor(paths(2, 1), dtype=torch.float32), *result).total.mean()
    assert torch.isfinite(loss)
    loss.backward()
    grads = [p.grad for p in network.parameters()]
    assert all(g is not None and bool(torch.isfinite(g).all()) for g in grads)
    first = network.features[0]
    assert isinstance(first, torch.nn.Conv2d) and first.weight.grad is not None
    assert float(first.weight.grad.abs().sum()) > 0.0


def test_dropout_follows_the_paper_for_alexnet_only() -> None:
    assert GmmPlannerConfig(arch="alexnet").dropout_p == 0.5
    assert GmmPlannerConfig().dropout_p == 0.0
    assert GmmPlannerConfig(dropout=0.2).dropout_p == 0.2
    with pytest.raises(LearningInputError, match="arch"):
        GmmPlannerConfig(arch="resnet")  # type: ignore[arg-type]
    with pytest.raises(LearningInputError, match="dropout"):
        GmmPlannerConfig(dropout=1.5)


def test_em_bias_makes_the_untrained_planner_plan_the_mean_motion() -> None:
    torch.manual_seed(1)
    training = paths(30)
    planner = GmmPlanner(GmmPlannerConfig(output_weight_std=0.0))
    bias = planner.network.init_output_bias(training, seed=0)
    assert bias.shape == (45,)
    means = bias[:15].reshape(5, 3)
    assert np.all(np.diff(means[:, 0]) > 0)  # components in time order
    image = np.random.default_rng(0).integers(0, 256, (240, 320, 3), dtype=np.uint8)
    planner.network.eval()
    plan = planner.plan(image)
    mean_path = training.mean(axis=0)
    # 5 Gaussians over a spread-out cloud smooth the sine: 4.5 mm from the mean path on average,
    # a tenth of the demos' own spread about it (4.5 cm)
    error = np.abs(plan.trajectory - mean_path).mean()
    assert error < 6e-3 and error < 0.2 * np.abs(training - mean_path).mean()
    assert np.abs(plan.trajectory - mean_path).max() < 0.02
    assert plan.covariance is not None
    eigenvalues = np.linalg.eigvalsh(plan.covariance)
    assert np.all(eigenvalues > 0)
    with pytest.raises(LearningInputError, match="trajectories"):
        planner.network.init_output_bias(np.zeros((3, 100, 2)))


def test_plan_returns_gmr_of_the_raw_gmm() -> None:
    torch.manual_seed(2)
    planner = GmmPlanner()
    planner.network.init_output_bias(paths(10))
    planner.network.eval()
    image = np.full((240, 320, 3), 128, np.uint8)
    plan = planner.plan(image)
    raw = plan.raw
    assert raw.outputs.shape == (45,) and raw.means.shape == (5, 3) and raw.covariances.shape == (5, 3, 3)
    # GMR at t = n / 199 from the raw components by numpy, as an independent check
    t = np.linspace(0.0, 1.0, 200)
    weights = np.stack(
        [
            np.exp(-0.5 * (t - m[0]) ** 2 / c[0, 0]) / np.sqrt(c[0, 0])
            for m, c in zip(raw.means, raw.covariances, strict=True)
        ]
    )
    weights /= weights.sum(axis=0)
    conditional = np.stack(
        [
            m[1:] + np.outer(t - m[0], c[1:, 0] / c[0, 0])
            for m, c in zip(raw.means, raw.covariances, strict=True)
        ]
    )
    np.testing.assert_allclose(plan.trajectory, (weights[..., None] * conditional).sum(axis=0), atol=1e-5)
    assert plan.times.shape == (200,)


def test_small_coords_sees_each_pixels_row_and_column_beside_its_colour() -> None:
    network = GmmNetwork(GmmPlannerConfig(arch="small-coords"))
    first = network.features[0]
    assert isinstance(first, torch.nn.Conv2d) and first.in_channels == 5
    grid = network.coordinates
    assert grid.shape == (1, 2, 120, 160)
    torch.testing.assert_close(grid[0, 0, :, 7], torch.linspace(-1.0, 1.0, 120))  # row, top to bottom
    torch.testing.assert_close(grid[0, 1, 11, :], torch.linspace(-1.0, 1.0, 160))  # column, left to right
    assert "coordinates" not in network.state_dict()  # made from the config, not stored
    # with the grid's weights at zero it is the plain network with the same colour weights
    torch.manual_seed(0)
    config = GmmPlannerConfig(arch="small-coords", output_weight_std=0.5)
    network = GmmNetwork(config)
    plain = GmmNetwork(GmmPlannerConfig(arch="small", output_weight_std=0.5))
    state = network.state_dict()
    state["features.0.weight"] = state["features.0.weight"][:, :3]
    plain.load_state_dict(state)
    prepared = torch.rand(2, 3, 120, 160) * 2.0 - 1.0
    first = network.features[0]
    assert isinstance(first, torch.nn.Conv2d)
    with torch.no_grad():
        assert (network(prepared) - plain(prepared)).abs().max() > 1e-3  # it sees where it is
        first.weight[:, 3:] = 0.0
        torch.testing.assert_close(network(prepared), plain(prepared))


def _read_brightness(network: GmmNetwork, branch: torch.nn.Sequential | None) -> None:
    """Set the first convolution and a soft-argmax branch (3 x 3, ReLU, 1 x 1) so that every
    logit map is 40 x the brightness of the 4 x 4 input patch under its cell."""
    first = network.features[0]
    assert branch is not None and isinstance(first, torch.nn.Conv2d)
    spread, pick = branch[0], branch[2]
    assert isinstance(spread, torch.nn.Conv2d) and isinstance(pick, torch.nn.Conv2d)
    assert first.bias is not None and spread.bias is not None and pick.bias is not None
    with torch.no_grad():
        first.weight.fill_(1.0 / 48.0)
        first.bias.fill_(1.0)  # black (-1) -> 0, white (+1) -> 2
        spread.weight.zero_()
        spread.bias.zero_()
        for c in range(16):
            spread.weight[c, c, 1, 1] = 1.0
        pick.weight.fill_(40.0 / 16.0)
        pick.bias.zero_()


def patch_at(row: int, col: int) -> torch.Tensor:
    """A black prepared input with one white 4 x 4 patch: one cell of the 30 x 40 map."""
    image = -torch.ones(1, 3, 120, 160)
    image[:, :, row : row + 4, col : col + 4] = 1.0
    return image


def test_small_keypoints_follow_a_bright_patch_finer_than_the_trunks_grid() -> None:
    torch.manual_seed(0)
    network = GmmNetwork(GmmPlannerConfig(arch="small-keypoints", output_weight_std=0.5))
    _read_brightness(network, network.keypoint_maps)
    near, far = network.keypoints(patch_at(40, 60)), network.keypoints(patch_at(48, 72))
    assert near.shape == (1, 32, 2)
    # the patch moved 2 cells down and 3 right: (2 / 15, 3 / 20) in the soft-argmax's units
    torch.testing.assert_close(far - near, torch.tensor([2 / 15, 3 / 20]).expand(1, 32, 2), atol=1e-3, rtol=0)
    torch.testing.assert_close(near[0, 0], torch.tensor([(10 - 15) / 15, (15 - 20) / 20]), atol=1e-3, rtol=0)
    # with the keypoints' weights at zero it is the plain network with the same trunk
    plain = GmmNetwork(GmmPlannerConfig(arch="small", output_weight_std=0.5))
    state = {k: v for k, v in network.state_dict().items() if not k.startswith("keypoint_maps")}
    state["head.2.weight"] = state["head.2.weight"][:, : 64 * 8 * 10]
    plain.load_state_dict(state)
    prepared = torch.rand(2, 3, 120, 160) * 2.0 - 1.0
    linear = network.head[2]
    assert isinstance(linear, torch.nn.Linear)
    with torch.no_grad():
        assert (network(prepared) - plain(prepared)).abs().max() > 1e-3  # it reads the keypoints
        linear.weight[:, 64 * 8 * 10 :] = 0.0
        torch.testing.assert_close(network(prepared), plain(prepared))
    with pytest.raises(LearningInputError, match="no keypoints"):
        plain.keypoints(prepared)


def test_small_anchored_moves_every_mean_with_the_anchor_which_follows_a_bright_patch() -> None:
    torch.manual_seed(0)
    network = GmmNetwork(GmmPlannerConfig(arch="small-anchored", output_weight_std=0.5))
    training = paths(30)
    network.init_output_bias(training)
    prepared = torch.rand(2, 3, 120, 160) * 2.0 - 1.0
    # untrained: a uniform logit map, the anchor at the image's middle, and the EM bias
    # (made relative to it) gives the mean motion as for the other architectures
    torch.testing.assert_close(network.anchor(prepared), torch.tensor([UNTRAINED_ANCHOR_M] * 2))
    quiet = GmmNetwork(GmmPlannerConfig(arch="small-anchored", output_weight_std=0.0))
    quiet.init_output_bias(training)
    mean_path = torch.as_tensor(training.mean(axis=0), dtype=torch.float32)
    with torch.no_grad():
        assert float((quiet.regress(quiet(prepared)).means - mean_path).abs().mean()) < 6e-3
    _read_brightness(network, network.anchor_map)
    near, far = patch_at(40, 60), patch_at(48, 72)
    # cell (10, 15) spans virtual rows 80-88 and columns 120-128: x = 84 / 240 - 1, y = 124 / 240 - 2 / 3
    torch.testing.assert_close(
        network.anchor(near), torch.tensor([[84 / 240 - 1.0, 124 / 240 - 2 / 3]]), atol=1e-4, rtol=0
    )
    # moved 8 prepared px down and 12 right: 16 and 24 virtual px, 6.7 and 10 cm; every mean follows
    shift = torch.tensor([16 / 240, 24 / 240])
    torch.testing.assert_close(network.anchor(far) - network.anchor(near), shift[None], atol=1e-4, rtol=0)
    k = network.config.n_components
    # the trunk sees the patch too, so compare the anchor's part: outputs less the head's
    for image in (near, far):
        head = network.head(network.features(image))
        means = (network(image) - head)[0, : 3 * k].reshape(k, 3)
        torch.testing.assert_close(means[:, 1:], network.anchor(image).expand(k, 2))
        torch.testing.assert_close(means[:, 0], torch.zeros(k))  # time is not moved
    with pytest.raises(LearningInputError, match="no anchor"):
        GmmNetwork(GmmPlannerConfig()).anchor(prepared)


def test_input_support_holds_the_pixels_seen_in_at_least_the_share_of_images() -> None:
    images = np.zeros((4, 240, 320, 3), np.uint8)
    images[:, :, :100] = 200  # seen in every image
    images[:2, :, 100:200, 2] = 1  # seen in half: one channel above black is seen
    images[:1, :, 200:] = 50  # seen in a quarter
    support = input_support(iter(images))
    assert support.dtype == np.bool_ and support.shape == (240, 320) and not support.flags.writeable
    assert support[:, :200].all() and not support[:, 200:].any()
    assert input_support(images, min_fraction=0.25).all()
    assert input_support(images, min_fraction=1.0).sum() == 240 * 100
    with pytest.raises(LearningInputError, match="at least one image"):
        input_support([])
    with pytest.raises(LearningInputError, match=r"\(240, 320, 3\)"):
        input_support([np.zeros((120, 160, 3), np.uint8)])
    with pytest.raises(LearningInputError, match="share"):
        input_support(images, min_fraction=0.0)


def test_the_planner_shows_its_network_only_the_pixels_of_its_support(tmp_path: Path) -> None:
    torch.manual_seed(3)
    network = GmmNetwork(GmmPlannerConfig(output_weight_std=0.1))
    network.init_output_bias(paths(10))
    network.eval()
    support = np.zeros((240, 320), bool)
    support[40:200, 60:260] = True
    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, (240, 320, 3), dtype=np.uint8)
    outside = image.copy()
    outside[~support] = rng.integers(0, 256, (int((~support).sum()), 3), dtype=np.uint8)
    blackened = np.where(support[:, :, None], image, np.uint8(0))
    plain, masked = GmmPlanner(network.config, network), GmmPlanner(network.config, network, support)
    # the pixels off the support make no difference to the masked planner, and the plan is
    # the plain planner's for the image blackened there
    np.testing.assert_array_equal(masked.plan(image).trajectory, masked.plan(outside).trajectory)
    np.testing.assert_allclose(masked.plan(image).trajectory, plain.plan(blackened).trajectory, atol=1e-6)
    assert np.abs(plain.plan(image).trajectory - plain.plan(outside).trajectory).max() > 1e-4
    # saved with the checkpoint and loaded back; a checkpoint without one shows every pixel
    payload = {
        "planner": "gmm",
        "planner_config": network.config.to_json(),
        "model": network.state_dict(),
        "input_support": torch.from_numpy(support),
    }
    write_checkpoint(tmp_path / "masked.pt", payload)
    loaded = load(tmp_path / "masked.pt")
    assert isinstance(loaded, GmmPlanner) and loaded.input_support is not None
    np.testing.assert_array_equal(loaded.input_support, support)
    assert loaded.support_checksum() == masked.support_checksum() and plain.support_checksum() is None
    np.testing.assert_allclose(loaded.plan(outside).trajectory, masked.plan(image).trajectory, atol=1e-6)
    write_checkpoint(tmp_path / "plain.pt", {k: v for k, v in payload.items() if k != "input_support"})
    assert isinstance(unmasked := load(tmp_path / "plain.pt"), GmmPlanner) and unmasked.input_support is None
    for bad, match in ((support[:, :300], r"\(240, 320\) bool"), (np.zeros((240, 320), bool), "no pixel")):
        with pytest.raises(LearningInputError, match=match):
            GmmPlanner(network.config, network, bad)
        write_checkpoint(tmp_path / "bad.pt", {**payload, "input_support": torch.from_numpy(bad.copy())})
        with pytest.raises(CheckpointError, match="valid gmm planner"):
            load(tmp_path / "bad.pt")


def test_several_sets_of_outputs_plan_with_the_top_scored_one() -> None:
    torch.manual_seed(4)
    network = GmmNetwork(GmmPlannerConfig(hypotheses=3))
    assert network.n_packed == 3 * 45 + 3
    bias = network.init_output_bias(paths(10))
    layer = network.output_layer
    torch.testing.assert_close(layer.bias[:135], torch.as_tensor(bias, dtype=torch.float32).repeat(3))
    assert float(layer.bias.detach()[135:].abs().max()) == 0.0
    with torch.no_grad():
        layer.bias[45 + 9 : 45 + 12] += 0.05  # set 1: component 3's mean moved by 5 cm in x and y
        layer.bias[137] = 5.0  # set 2 scores highest
    network.eval()
    prepared = network.prepare(torch.rand(2, 3, 240, 320))
    packed = network(prepared)
    sets, scores = network.split(packed)
    assert sets.shape == (2, 3, 45) and scores is not None and scores.shape == (2, 3)
    torch.testing.assert_close(network.best(packed), sets[:, 2])
    planner = GmmPlanner(GmmPlannerConfig(hypotheses=3), network)
    plan = planner.plan(np.full((240, 320, 3), 128, np.uint8))
    assert plan.raw.outputs.shape == (45,)
    with torch.no_grad():
        layer.bias[137] = -5.0
        layer.bias[136] = 5.0  # now set 1, whose path differs from sets 0 and 2
    moved = planner.plan(np.full((240, 320, 3), 128, np.uint8))
    assert float(np.abs(moved.trajectory - plan.trajectory).max()) > 0.01
    with pytest.raises(LearningInputError, match="expected \\(B, 138\\)"):
        network.split(packed[:, :45])


def test_a_one_set_network_spreads_into_every_set_for_fine_tuning() -> None:
    torch.manual_seed(5)
    single = GmmNetwork(GmmPlannerConfig())
    single.init_output_bias(paths(10))
    with torch.no_grad():
        single.output_layer.weight.normal_(std=0.01)
    single.eval()
    prepared = single.prepare(torch.rand(2, 3, 240, 320))
    several = GmmNetwork(GmmPlannerConfig(hypotheses=4))
    several.spread_single(single.state_dict(), noise=0.3, seed=0)
    several.eval()
    with torch.no_grad():
        sets, scores = several.split(several(prepared))
        alone = single(prepared)
    assert scores is not None and float(scores.abs().max()) == 0.0
    torch.testing.assert_close(sets[:, 0], alone)  # set 0: the single network
    assert float((sets[:, 1:] - sets[:, :1]).abs().min(dim=2).values.max()) > 0.0  # the others: noisy
    alike = GmmNetwork(GmmPlannerConfig(hypotheses=4))
    alike.spread_single(single.state_dict(), noise=0.0)
    alike.eval()
    for k in range(4):
        torch.testing.assert_close(alike.split(alike(prepared))[0][:, k], single(prepared))
    with pytest.raises(LearningInputError, match="one-set"):
        alike.spread_single(several.state_dict(), noise=0.3)
    with pytest.raises(LearningInputError, match="noise"):
        alike.spread_single(single.state_dict(), noise=-1.0)
    for bad in (0, 17, 2.5, True):
        with pytest.raises(LearningInputError, match="hypotheses"):
            GmmPlannerConfig(hypotheses=bad)  # type: ignore[arg-type]


def test_a_plan_told_its_task_takes_a_set_of_that_tasks_own() -> None:
    torch.manual_seed(6)
    config = GmmPlannerConfig(hypotheses=3, dedicated_tasks=("wipe-marker",))
    network = GmmNetwork(config)
    network.init_output_bias(paths(10))
    layer = network.output_layer
    with torch.no_grad():
        layer.bias[9:12] += 0.05  # set 0 (the marker's): component 3's mean 5 cm away
        layer.bias[2 * 45 + 9 : 2 * 45 + 12] -= 0.05  # set 2: 5 cm the other way
        layer.bias[135:] = torch.tensor([2.0, 1.0, 0.0])  # set 0 scores highest, then set 1
    network.eval()
    planner = GmmPlanner(config, network)
    image = np.full((240, 320, 3), 128, np.uint8)
    prepared = network.prepare(torch.from_numpy(image).permute(2, 0, 1)[None] / 255.0)
    with torch.no_grad():
        sets, _ = network.split(network(prepared))
        paths_of = network.regress(sets[0]).means.double().numpy()  # (3, 200, 2): each set's path
    for task, chosen in ((None, 0), ("wipe-marker", 0), ("wipe-lentils", 1)):
        np.testing.assert_allclose(
            planner.plan(image, PlanOptions(task=task)).trajectory, paths_of[chosen], atol=1e-5
        )
    # the closed loop's planning call passes the task on
    np.testing.assert_allclose(
        plan_for_arm(planner, image, "right", "right", "wipe-lentils"), paths_of[1], atol=1e-5
    )
    # and so does the follow-up planner of `generate`, told each demo's task
    followup = LearnedPathPlanner(planner, "right")
    np.testing.assert_allclose(followup.plan_path(image, "wipe-lentils"), paths_of[1], atol=1e-5)
    np.testing.assert_allclose(followup.plan_path(image, "wipe-marker"), paths_of[0], atol=1e-5)
    undivided = GmmNetwork(GmmPlannerConfig(hypotheses=3))  # the same weights, no dedicated tasks
    undivided.load_state_dict(network.state_dict())
    plain = GmmPlanner(GmmPlannerConfig(hypotheses=3), undivided.eval())  # the top score, whatever the task
    np.testing.assert_allclose(
        plain.plan(image, PlanOptions(task="wipe-lentils")).trajectory, paths_of[0], atol=1e-5
    )
    with pytest.raises(LearningInputError, match="task: expected one of wipe-marker, wipe-lentils"):
        planner.plan(image, PlanOptions(task="marker"))
    with pytest.raises(LearningInputError, match="no start, goal or tau"):
        planner.plan(image, PlanOptions(tau=2.0))
    with pytest.raises(LearningInputError, match="hypotheses >= 2"):
        GmmPlannerConfig(dedicated_tasks=("wipe-marker",))
    with pytest.raises(LearningInputError, match="dedicated_tasks: expected wipe tasks"):
        GmmPlannerConfig(hypotheses=2, dedicated_tasks=("sweep",))
