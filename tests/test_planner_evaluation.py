"""The evaluation maths of the planners: paper 1's MAE, paper 2's Table I and eq. 5, forcing NRMS, figures."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from tableclean.errors import ImageFormatError, LearningInputError
from tableclean.learning.ddmp_planner import DdmpPlanner, DdmpPlannerConfig
from tableclean.learning.gmm_planner import GmmPlanner, GmmPlannerConfig
from tableclean.learning.planner import PlanOptions
from tableclean.learning.planner_evaluation import (
    PositionAccuracy,
    evaluate_ddmp,
    evaluate_gmm,
    forcing_nrms,
    format_table_i,
    mean_point_distance,
    path_length,
    path_spread,
    plot_forcing_terms,
    plot_gmm_examples,
    position_accuracy,
    table_to_virtual_px,
    trajectory_mae,
)


def _paths(count: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, 200)
    centres = rng.uniform([-0.4, -0.1], [-0.25, 0.1], (count, 2))
    return centres[:, None] + np.stack([0.03 * np.sin(2 * np.pi * t), 0.1 * (t - 0.5)], axis=1)[None]


def test_mae_and_mean_point_distance_of_a_known_offset() -> None:
    demos = _paths(3)
    shifted = demos + np.array([0.03, -0.04])  # |dx| = 3 cm, |dy| = 4 cm, distance 5 cm
    np.testing.assert_allclose(trajectory_mae(shifted, demos), 0.035, atol=1e-12)
    np.testing.assert_allclose(mean_point_distance(shifted, demos), 0.05, atol=1e-12)
    np.testing.assert_allclose(trajectory_mae(demos, demos), 0.0)


def test_path_spread_is_the_rms_distance_from_the_paths_centroid() -> None:
    t = np.linspace(-0.5, 0.5, 2001)
    line = np.stack([0.2 * t, np.zeros_like(t)], axis=1)  # 20 cm: RMS about the middle 20/sqrt(12)
    circle = np.stack([0.03 * np.cos(2 * np.pi * t), 0.03 * np.sin(2 * np.pi * t)], axis=1)
    spread = path_spread(np.stack([line, circle, np.full_like(line, 0.4)]) + np.array([-0.3, 0.1]))
    np.testing.assert_allclose(spread, [0.2 / np.sqrt(12), 0.03, 0.0], rtol=1e-3, atol=1e-12)
    demos = _paths(4)  # the same paths shifted keep their spread; huddled at the centroid they lose it
    np.testing.assert_allclose(path_spread(demos + 0.05), path_spread(demos), atol=1e-12)
    huddled = demos.mean(axis=1, keepdims=True) + 0.2 * (demos - demos.mean(axis=1, keepdims=True))
    np.testing.assert_allclose(path_spread(huddled), 0.2 * path_spread(demos), atol=1e-12)
    with pytest.raises(LearningInputError, match="shape"):
        path_spread(demos[0])


def test_path_length_sums_the_segments_and_sees_the_strokes_the_spread_misses() -> None:
    t = np.linspace(-0.5, 0.5, 2001)
    line = np.stack([0.2 * t, np.zeros_like(t)], axis=1)
    circle = np.stack([0.03 * np.cos(2 * np.pi * t), 0.03 * np.sin(2 * np.pi * t)], axis=1)
    length = path_length(np.stack([line, circle, np.full_like(line, 0.4)]) + np.array([-0.3, 0.1]))
    np.testing.assert_allclose(length, [0.2, 2 * np.pi * 0.03, 0.0], rtol=1e-5, atol=1e-12)
    # three strokes across a 4 cm wide, 20 cm long stain, and one stroke along its middle
    s = np.linspace(0.0, 1.0, 600)
    leg = np.minimum((s * 3).astype(int), 2)
    along = np.where(leg % 2 == 0, 3 * s - leg, 1 - (3 * s - leg))
    strokes = np.stack([0.2 * along - 0.1, 0.04 * leg / 2 - 0.02], axis=1)
    one = np.stack([0.2 * s - 0.1, np.zeros_like(s)], axis=1)
    spread, length = path_spread(np.stack([one, strokes])), path_length(np.stack([one, strokes]))
    assert spread[0] / spread[1] > 0.9  # nearly the same spread
    assert length[0] / length[1] < 0.4  # 0.2 m against 3 x 0.2 m and the two steps across
    with pytest.raises(LearningInputError, match="shape"):
        path_length(line)


def test_trajectory_measures_refuse_mismatched_or_nan_inputs() -> None:
    with pytest.raises(LearningInputError, match="shape"):
        trajectory_mae(_paths(2), _paths(3))
    bad = _paths(2)
    bad[0, 5, 1] = np.nan
    with pytest.raises(LearningInputError, match="NaN"):
        mean_point_distance(bad, _paths(2))


def test_position_accuracy_follows_paper2_eq5() -> None:
    truth = np.array([[100.0, 50.0], [20.0, 180.0]])
    predicted = truth + np.array([[2.0, -4.0], [-2.0, 4.0]])
    result = position_accuracy(predicted, truth)
    np.testing.assert_allclose(result.error_px, [2.0, 4.0])
    # Accuracy = (1 - error / 200 px) x 100: 2 px -> 99 %, 4 px -> 98 % (paper 2 Table I's scale)
    np.testing.assert_allclose(result.accuracy_pct, [99.0, 98.0])
    assert result.images == 2


def test_forcing_nrms_is_rms_over_the_teacher_range() -> None:
    steps = np.linspace(0.0, 1.0, 480)
    teacher = np.stack([np.sin(2 * np.pi * steps), 2.0 * steps, 5.0 * np.cos(np.pi * steps)], axis=-1)[None]
    teacher = np.repeat(teacher, 2, axis=0)
    predicted = teacher + np.array([0.02, 0.0, -0.5])  # constant offsets: RMS = |offset|
    # ranges: 2, 2, 10
    np.testing.assert_allclose(forcing_nrms(predicted, teacher), [0.01, 0.0, 0.05], atol=1e-4)


def test_table_i_lists_errors_and_accuracies_per_set_and_object() -> None:
    marker = PositionAccuracy(np.array([1.87, 4.56]), np.array([99.07, 97.72]), 45)
    objects = PositionAccuracy(np.array([3.44, 8.36]), np.array([98.28, 95.82]), 5)
    text = format_table_i(
        {
            "Training": {"Marker": marker, "Real objects": objects},
            "Validation": {"Marker": marker, "Real objects": objects},
        }
    )
    lines = text.splitlines()
    assert "Marker" in lines[0] and "Real objects" in lines[0]
    assert lines[1].split() == ["horizontal", "vertical", "horizontal", "vertical"]
    assert lines[2].split() == ["Training", "Error", "[px]", "1.87", "4.56", "3.44", "8.36"]
    assert lines[3].split() == ["Accuracy", "[%]", "99.07", "97.72", "98.28", "95.82"]
    assert lines[4].startswith("Validation")
    with pytest.raises(LearningInputError, match="same objects"):
        format_table_i({"Training": {"Marker": marker}, "Validation": {"Real objects": objects}})


def test_table_points_map_to_the_virtual_image_by_paper1_eq3() -> None:
    corners = np.array([[-1.0, -2.0 / 3.0], [0.0, 2.0 / 3.0], [-0.5, 0.0]])
    np.testing.assert_allclose(table_to_virtual_px(corners), [[0.0, 0.0], [320.0, 240.0], [160.0, 120.0]])


def _gmm_planner(paths: np.ndarray) -> GmmPlanner:
    torch.manual_seed(0)
    planner = GmmPlanner(GmmPlannerConfig())
    planner.network.init_output_bias(paths, seed=0)
    planner.network.eval()
    return planner


def test_an_untrained_gmm_planner_scores_its_mean_motion() -> None:
    paths = _paths(6, seed=1)
    planner = _gmm_planner(paths)
    images = np.random.default_rng(2).integers(0, 256, (6, 240, 320, 3), dtype=np.uint8)
    result = evaluate_gmm(planner, images, paths)
    assert result.planned.shape == (6, 200, 2)
    # the output bias is the EM fit of these paths, so the plan is about their mean motion
    mean_mae = trajectory_mae(np.broadcast_to(paths.mean(axis=0), paths.shape), paths).mean()
    assert result.mae == pytest.approx(mean_mae, abs=0.01)
    np.testing.assert_allclose(result.mae_m, trajectory_mae(result.planned, paths))
    assert result.distance > result.mae  # the Euclidean distance exceeds the per-axis mean
    with pytest.raises(LearningInputError, match="one per trajectory"):
        evaluate_gmm(planner, images[:5], paths)
    with pytest.raises(ImageFormatError):
        evaluate_gmm(planner, images.astype(np.float32) * 2.0, paths)


def test_each_demo_is_planned_told_its_task() -> None:
    paths = _paths(6, seed=1)
    torch.manual_seed(0)
    config = GmmPlannerConfig(hypotheses=3, dedicated_tasks=("wipe-marker",))
    planner = GmmPlanner(config)
    layer = planner.network.output_layer
    planner.network.init_output_bias(paths, seed=0)
    with torch.no_grad():
        layer.bias[2 * 45 + 9 : 2 * 45 + 12] -= 0.05  # set 2: component 3's mean 5 cm away
        layer.bias[135:] = torch.tensor([0.0, 1.0, 2.0])  # set 2 scores highest
    planner.network.eval()
    images = np.random.default_rng(2).integers(0, 256, (6, 240, 320, 3), dtype=np.uint8)
    tasks = ["wipe-marker", "wipe-lentils", "wipe-lentils", "wipe-marker", "wipe-lentils", "wipe-marker"]
    told = evaluate_gmm(planner, images, paths, tasks)
    for image, task, planned in zip(images, tasks, told.planned, strict=True):
        np.testing.assert_allclose(planned, planner.plan(image, PlanOptions(task=task)).trajectory, atol=1e-6)
    alone = evaluate_gmm(planner, images, paths)  # the top score, set 2, for every image
    marker = np.array(tasks) == "wipe-marker"
    np.testing.assert_allclose(alone.planned[~marker], told.planned[~marker], atol=1e-6)
    assert np.abs(alone.planned[marker] - told.planned[marker]).max() > 0.01  # set 0 planned those
    with pytest.raises(LearningInputError, match="tasks: expected 6"):
        evaluate_gmm(planner, images, paths, tasks[:5])


def test_ddmp_evaluation_finds_a_bright_spot_and_predicts_at_the_teacher_clock() -> None:
    torch.manual_seed(0)
    planner = DdmpPlanner(DdmpPlannerConfig())
    network = planner.network
    with torch.no_grad():  # a network whose feature map is the image brightness, sharpened
        convs = [layer for layer in network.convs if isinstance(layer, torch.nn.Conv2d)]
        for layer in convs:
            if layer.bias is None:
                raise AssertionError("the D-DMP convolutions have biases")
            layer.weight.zero_()
            layer.bias.zero_()
            layer.weight[:, :, 1, 1] = 1.0
        convs[0].weight[:, :, 1, 1] = 20.0
        convs[0].bias.fill_(20.0)  # type: ignore[union-attr]
    images = np.zeros((2, 200, 200, 3), dtype=np.uint8)
    truth = np.array([[40.0, 150.0], [120.0, 30.0]])  # (column, row)
    for image, (col, row) in zip(images, truth.astype(int), strict=True):
        image[row, col] = 255
    clock = np.repeat(planner.clock()[None], 2, axis=0)
    teacher = np.zeros((2, 480, 3))
    result = evaluate_ddmp(planner, images, truth, clock, teacher)
    assert result.position.error_px.max() < 0.5
    position = torch.as_tensor(result.position_px[:, ::-1].copy() / 100.0 - 1.0, dtype=torch.float32)
    expected = network.forcing(position, torch.as_tensor(clock, dtype=torch.float32))
    assert result.forcing_terms is not None
    np.testing.assert_allclose(result.forcing_terms, expected.detach().double().numpy(), atol=1e-5)
    assert result.forcing_nrms is not None and result.forcing_nrms.shape == (3,)
    without = evaluate_ddmp(planner, images, truth)
    assert without.forcing_terms is None and without.forcing_nrms is None
    with pytest.raises(LearningInputError, match="both or neither"):
        evaluate_ddmp(planner, images, truth, clock)


def test_ddmp_evaluation_puts_pixel_centres_on_integer_coordinates() -> None:
    """The px of Table I: soft-argmax (x, y) -> (column, row) with pixel k centred on k.

    That is the convention of the data sets' ``object_px`` (OpenCV's: the sweep camera maps
    frame pixel u to (u - 160 + 0.5) 200 / 480 - 0.5). A 2 x 2 bright block over rows r, r + 1
    and columns c, c + 1 is centred on (c + 0.5, r + 0.5); a half-pixel slip in the conversion
    would show as 0.5 px here.
    """
    planner = DdmpPlanner(DdmpPlannerConfig())
    with torch.no_grad():  # a network whose feature map is the image brightness, sharpened
        convs = [layer for layer in planner.network.convs if isinstance(layer, torch.nn.Conv2d)]
        for layer in convs:
            layer.weight.zero_()
            layer.bias.zero_()  # type: ignore[union-attr]
            layer.weight[:, :, 1, 1] = 1.0
        convs[0].weight[:, :, 1, 1] = 20.0
        convs[0].bias.fill_(20.0)  # type: ignore[union-attr]
    corners = np.array([[20, 170], [57, 101], [150, 33], [188, 188]])  # (column, row) of the block
    images = np.zeros((len(corners), 200, 200, 3), dtype=np.uint8)
    for image, (col, row) in zip(images, corners, strict=True):
        image[row : row + 2, col : col + 2] = 255
    result = evaluate_ddmp(planner, images, corners + 0.5)
    np.testing.assert_allclose(result.position_px, corners + 0.5, atol=1e-3)
    assert result.position.error_px.max() < 1e-3
    shifted = evaluate_ddmp(planner, images, corners + 1.0)
    np.testing.assert_allclose(shifted.position.error_px, [0.5, 0.5], atol=1e-3)


def test_figures_are_written_as_png(tmp_path: Path) -> None:
    paths = _paths(4, seed=3)
    images = np.full((4, 240, 320, 3), 200, dtype=np.uint8)
    gmm = plot_gmm_examples(
        images, paths + 0.01, paths, tmp_path / "sub" / "gmm.png", [f"demo {i}" for i in range(4)]
    )
    assert gmm.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and gmm.stat().st_size > 10_000
    steps = np.linspace(0.0, 1.0, 480)
    teacher = np.stack([np.sin(6 * steps), np.cos(6 * steps), steps], axis=-1)[None]
    clock = np.exp(-4.6 * steps)[None]
    forcing = plot_forcing_terms(clock, teacher + 0.05, teacher, tmp_path / "forcing.png")
    assert forcing.read_bytes()[:4] == b"\x89PNG" and forcing.stat().st_size > 10_000
    with pytest.raises(LearningInputError, match="titles"):
        plot_gmm_examples(images, paths, paths, tmp_path / "x.png", ["one"])
