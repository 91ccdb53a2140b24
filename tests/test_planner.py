"""The planner interface: load from a checkpoint, plan and plan_many, and clear errors on bad images."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import torch

from tableclean.errors import CheckpointError, ImageFormatError, LearningInputError, TableCleanError
from tableclean.learning.checkpoint import write_checkpoint
from tableclean.learning.ddmp_planner import DdmpPlanner
from tableclean.learning.gmm_planner import GmmPlanner, GmmPlannerConfig
from tableclean.learning.planner import GmmOutputs, Planner, PlanOptions, load


def gmm_planner() -> GmmPlanner:
    torch.manual_seed(0)
    planner = GmmPlanner(GmmPlannerConfig(output_weight_std=0.05))
    t = np.linspace(0.0, 1.0, 200)
    paths = np.stack([-0.3 + 0.05 * np.sin(2 * np.pi * t), 0.1 * (t - 0.5)], axis=1)[None]
    planner.network.init_output_bias(paths + np.random.default_rng(0).normal(0, 0.01, (5, 1, 2)))
    planner.network.eval()
    return planner


def save(planner: Planner, path: Path) -> Path:
    config = planner.config  # type: ignore[attr-defined]
    payload = {
        "planner": planner.kind,
        "planner_config": config.to_json(),
        "model": planner.network.state_dict(),
    }
    return write_checkpoint(path, payload)


def rgb(shape: tuple[int, ...], seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, shape, dtype=np.uint8)


@pytest.mark.parametrize("kind", ["gmm", "ddmp"])
def test_load_round_trips_both_planners(kind: str, tmp_path: Path) -> None:
    planner: Planner = gmm_planner() if kind == "gmm" else DdmpPlanner()
    planner.network.eval()
    loaded = load(save(planner, tmp_path / f"{kind}.pt"))
    assert type(loaded) is type(planner) and not loaded.network.training
    image = rgb(planner.image_shape)
    np.testing.assert_array_equal(loaded.plan(image).trajectory, planner.plan(image).trajectory)


def test_the_weights_checksum_names_the_weights_whatever_else_the_checkpoint_holds(tmp_path: Path) -> None:
    planner = gmm_planner()
    digest = planner.weights_checksum()
    assert re.fullmatch("[0-9a-f]{64}", digest)
    plain = save(planner, tmp_path / "plain.pt")
    payload = {
        "planner": "gmm",
        "planner_config": planner.config.to_json(),
        "model": planner.network.state_dict(),
    }
    annotated = write_checkpoint(tmp_path / "annotated.pt", {**payload, "history": [{"epoch": 1}]})
    assert plain.read_bytes() != annotated.read_bytes()
    assert load(plain).weights_checksum() == load(annotated).weights_checksum() == digest
    with torch.no_grad():
        planner.network.output_layer.bias[0] += 1e-6  # one weight, one float32 step or so
    assert planner.weights_checksum() != digest
    assert DdmpPlanner().weights_checksum() != digest


def test_gmm_plan_and_plan_many_agree_and_carry_covariances() -> None:
    planner = gmm_planner()
    images = np.stack([rgb((240, 320, 3), seed) for seed in range(3)])
    many = planner.plan_many(images)
    assert many.trajectory.shape == (3, 200, 2) and many.covariance is not None
    assert many.covariance.shape == (3, 200, 2, 2)
    for i in range(3):
        one = planner.plan(images[i])
        assert isinstance(one.raw, GmmOutputs) and one.raw.outputs.shape == (45,)
        np.testing.assert_allclose(one.trajectory, many.trajectory[i], atol=1e-6)
        assert one.covariance is not None
        # a float32 network: a batch of 3 may take other kernels than a batch of 1 (3e-6 apart on
        # an AMD EPYC with AVX2)
        np.testing.assert_allclose(one.covariance, many.covariance[i], rtol=1e-5, atol=1e-9)
    # float images in [0, 1] plan as their uint8 originals, and torch tensors are accepted
    as_float = planner.plan(images[0].astype(np.float32) / 255.0).trajectory
    np.testing.assert_allclose(as_float, planner.plan(torch.as_tensor(images[0])).trajectory, atol=1e-6)
    with pytest.raises(LearningInputError, match="image alone"):
        planner.plan(images[0], PlanOptions(tau=2.0))


@pytest.mark.parametrize("kind", ["gmm", "ddmp"])
def test_bad_images_raise_a_clear_error(kind: str) -> None:
    planner: Planner = gmm_planner() if kind == "gmm" else DdmpPlanner()
    rows, cols, _ = planner.image_shape
    good = rgb(planner.image_shape)
    bad: list[tuple[object, str]] = [
        (good.transpose(2, 0, 1), "channels-first"),
        (good[:-1], "resize"),
        (np.concatenate([good, good[..., :1]], axis=-1), "4 channels"),
        (good.astype(np.int16), "dtype"),
        (good.astype(np.float32), r"\[0, 1\]"),
        (np.full(planner.image_shape, np.nan, np.float32), "NaN"),
        (good.tolist(), "numpy array"),
        (good[..., 0], "shape"),
    ]
    if rows != cols:
        bad.append((good.transpose(1, 0, 2), "swapped"))
    for image, message in bad:
        with pytest.raises(ImageFormatError, match=message) as info:
            planner.plan(image)  # type: ignore[arg-type]
        assert isinstance(info.value, TableCleanError)
    with pytest.raises(ImageFormatError, match="shape"):
        planner.plan_many(good)
    with pytest.raises(ImageFormatError, match="shape"):
        planner.plan_many(good[None][:0])


def test_load_refuses_what_is_not_a_planner(tmp_path: Path) -> None:
    planner = gmm_planner()
    path = save(planner, tmp_path / "ok.pt")
    payload = torch.load(path, weights_only=True)
    write_checkpoint(tmp_path / "kind.pt", {**payload, "planner": "rrt"})
    with pytest.raises(CheckpointError, match="rrt"):
        load(tmp_path / "kind.pt")
    other = GmmPlannerConfig(arch="alexnet").to_json()
    write_checkpoint(tmp_path / "arch.pt", {**payload, "planner_config": other})
    with pytest.raises(CheckpointError, match="valid gmm planner"):
        load(tmp_path / "arch.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError):
        load(tmp_path / "junk.pt")
