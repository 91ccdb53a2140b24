"""Tests of tableclean.learning.augmentation: paper 1's wipe variants, paper 2's object patches."""

from __future__ import annotations

import hashlib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_demo_dataset import SETTINGS, sweep_demo, wipe_demo, write_wipe

from tableclean.errors import LearningInputError
from tableclean.learning.augmentation import (
    PAPER_FACTOR,
    TABLE_RGB,
    DirtMaskConfig,
    ObjectPatch,
    SweepAugmentationConfig,
    SweepAugmenter,
    WipeAugmentationConfig,
    WipeAugmenter,
    cover_marker,
    dirt_mask,
    fractal_noise,
    materialise,
    paste_object,
    perlin_noise,
    shift_image,
    split_augmented_index,
)
from tableclean.learning.demo_dataset import (
    DatasetWriter,
    DemoDataset,
    SplitConfig,
    SweepDemo,
    SweepTorchDataset,
    WipeDemo,
    WipeTorchDataset,
)

PX_PER_M = 240.0
#: Only the shift: no light change, no background, no noise.
SHIFT_ONLY = WipeAugmentationConfig(
    gain_range=(1.0, 1.0),
    tint_range=(1.0, 1.0),
    uniform_probability=0.0,
    perlin_probability=0.0,
    noise_sigma_max=0.0,
)


def pixel_of(point: np.ndarray) -> tuple[float, float]:
    """(row, column) of a table point (x, y), paper 1 eq. 3."""
    return (point[0] + 1.0) * PX_PER_M, (point[1] + 2.0 / 3.0) * PX_PER_M


def stained_pair(point_index: int = 120) -> tuple[np.ndarray, np.ndarray, tuple[int, int]]:
    """A table image with a dark 5x5 blob at the pixel of one trajectory point."""
    demo = wipe_demo(3)
    image = np.full((240, 320, 3), TABLE_RGB, dtype=np.uint8)
    row, col = (round(v) for v in pixel_of(demo.trajectory[point_index]))
    image[row - 2 : row + 3, col - 2 : col + 3] = (20, 20, 20)
    return image, np.array(demo.trajectory), (row, col)


def blob_centre(image: np.ndarray) -> tuple[float, float]:
    rows, cols = np.nonzero(image.max(axis=2) < 60)
    return float(rows.mean()), float(cols.mean())


def test_variant_is_a_pure_function_of_seed_index_and_epoch() -> None:
    image, path, _ = stained_pair()
    augmenter = WipeAugmenter(WipeAugmentationConfig(seed=4))
    a, b = augmenter.augment(image, path, 43, epoch=2), augmenter.augment(image, path, 43, epoch=2)
    np.testing.assert_array_equal(a.image, b.image)
    np.testing.assert_array_equal(a.trajectory, b.trajectory)
    other_epoch = augmenter.augment(image, path, 43, epoch=3)
    assert not np.array_equal(a.image, other_epoch.image)
    other_seed = WipeAugmenter(WipeAugmentationConfig(seed=5)).augment(image, path, 43, epoch=2)
    assert not np.array_equal(a.image, other_seed.image)
    fixed = WipeAugmenter(WipeAugmentationConfig(seed=4, vary_with_epoch=False))
    np.testing.assert_array_equal(
        fixed.augment(image, path, 43, 0).image, fixed.augment(image, path, 43, 9).image
    )


def test_variant_zero_is_the_original() -> None:
    image, path, _ = stained_pair()
    result = WipeAugmenter().augment(image, path, 5 * PAPER_FACTOR, epoch=7)
    assert result.params.variant == 0
    np.testing.assert_array_equal(result.image, image)
    np.testing.assert_array_equal(result.trajectory, path)


@pytest.mark.parametrize("point_index", [0, 60, 120, 199])
def test_shifted_stain_stays_under_the_shifted_trajectory(point_index: int) -> None:
    image, path, (row, col) = stained_pair(point_index)
    augmenter = WipeAugmenter(SHIFT_ONLY)
    shifts = set()
    for index in range(1, 21):
        result = augmenter.augment(image, path, index)
        shifts.add(result.params.shift_px)
        want_row, want_col = pixel_of(result.trajectory[point_index])
        got_row, got_col = blob_centre(result.image)
        assert abs(got_row - want_row) <= 0.5 and abs(got_col - want_col) <= 0.5
        dr, dc = result.params.shift_px
        assert (got_row, got_col) == (row + dr, col + dc)
        np.testing.assert_allclose(
            result.trajectory - path, np.broadcast_to([dr / PX_PER_M, dc / PX_PER_M], (200, 2))
        )
    assert len(shifts) > 10  # the shifts really vary
    assert max(abs(s[1]) for s in shifts) > 5


def test_shift_keeps_the_trajectory_inside_the_image() -> None:
    _, path, _ = stained_pair()
    near_edge = path + np.array([-0.95 - path[:, 0].min(), 0.0])  # top rows of the image
    augmenter = WipeAugmenter(WipeAugmentationConfig(max_shift_m=(0.3, 0.3)))
    for index in range(1, 40):
        moved = augmenter.augment(np.zeros((240, 320, 3), np.uint8), near_edge, index).trajectory
        rows, cols = (moved[:, 0] + 1.0) * PX_PER_M, (moved[:, 1] + 2.0 / 3.0) * PX_PER_M
        assert rows.min() >= 2 and rows.max() <= 237 and cols.min() >= 2 and cols.max() <= 317


def test_background_replacement_keeps_the_dirt_pixels() -> None:
    image, path, _ = stained_pair()
    for background in ("uniform", "perlin"):
        config = WipeAugmentationConfig(
            gain_range=(1.0, 1.0),
            tint_range=(1.0, 1.0),
            uniform_probability=1.0 if background == "uniform" else 0.0,
            perlin_probability=1.0 if background == "perlin" else 0.0,
            noise_sigma_max=0.0,
        )
        result = WipeAugmenter(config).augment(image, path, 7)
        assert result.params.background == background
        keep = shift_image(dirt_mask(image), result.params.shift_px)
        shifted = shift_image(image, result.params.shift_px)
        np.testing.assert_array_equal(result.image[keep], shifted[keep])
        changed = np.any(result.image != shifted, axis=2)
        assert changed[~keep].mean() > 0.9  # the table is gone
        if background == "perlin":
            assert np.unique(result.image[~keep].reshape(-1, 3), axis=0).shape[0] > 100


def test_illumination_scales_the_dirt_with_the_drawn_gain_and_tint() -> None:
    image, path, _ = stained_pair()
    config = WipeAugmentationConfig(noise_sigma_max=0.0, uniform_probability=0.0, perlin_probability=1.0)
    for index in (1, 2, 3):
        result = WipeAugmenter(config).augment(image, path, index)
        params = result.params
        assert params.gain != 1.0
        keep = shift_image(dirt_mask(image), params.shift_px)
        lit = shift_image(image, params.shift_px).astype(np.float32)
        lit = lit * np.float32(params.gain) * np.asarray(params.tint, dtype=np.float32)
        expected = np.clip(np.rint(lit), 0, 255).astype(np.uint8)
        np.testing.assert_array_equal(result.image[keep], expected[keep])


def test_caller_mask_is_what_is_kept() -> None:
    image, path, _ = stained_pair()
    mask = np.zeros((240, 320), dtype=bool)
    mask[:, :40] = True  # an off-table band the caller wants kept, no dirt
    config = WipeAugmentationConfig(
        gain_range=(1.0, 1.0), tint_range=(1.0, 1.0), uniform_probability=1.0, perlin_probability=0.0
    )
    result = WipeAugmenter(config).augment(image, path, 1, mask=mask)
    keep = shift_image(mask, result.params.shift_px)
    shifted = shift_image(image, result.params.shift_px).astype(int)
    assert np.abs(result.image[keep].astype(int) - shifted[keep]).max() <= 6 * 2.45 + 1  # only the noise
    stain = shift_image(dirt_mask(image), result.params.shift_px) & ~keep
    assert np.all(np.any(result.image[stain] != shifted[stain], axis=1))


def test_additive_noise_has_the_drawn_standard_deviation() -> None:
    image = np.full((240, 320, 3), 128, dtype=np.uint8)
    path = np.zeros((200, 2)) + np.array([-0.5, 0.0])
    config = WipeAugmentationConfig(
        max_shift_m=(0.0, 0.0), gain_range=(1.0, 1.0), tint_range=(1.0, 1.0), perlin_probability=0.0,
        uniform_probability=0.0, noise_sigma_max=8.0,
    )  # fmt: skip
    result = WipeAugmenter(config).augment(image, path, 1)
    residual = result.image.astype(float) - 128.0
    assert abs(residual.mean()) < 0.1
    assert abs(residual.std() - result.params.noise_sigma) < 0.05 * result.params.noise_sigma + 0.3


def test_blur_softens_the_stain_and_leaves_the_other_draws_alone() -> None:
    image, path, _ = stained_pair()  # the table kept: no fill is drawn after the blur
    sharp_config = WipeAugmentationConfig(
        seed=3, noise_sigma_max=0.0, uniform_probability=0.0, perlin_probability=0.0
    )
    sharp = WipeAugmenter(sharp_config)
    blurred = WipeAugmenter(replace(sharp_config, blur_sigma_max=1.5))
    for index in range(1, 8):
        a, b = sharp.augment(image, path, index), blurred.augment(image, path, index)
        assert a.params.blur_sigma == 0.0
        assert 0.0 < b.params.blur_sigma <= 1.5
        assert a.params._replace(blur_sigma=0.0) == b.params._replace(blur_sigma=0.0)
        np.testing.assert_array_equal(a.trajectory, b.trajectory)
        # the edges spread: the energy of the vertical steps falls, to under 0.7 of it from
        # 0.4 px on (a blur under 0.3 px rounds away in 8 bits)
        edge = (np.diff(a.image.astype(float), axis=0) ** 2).sum()
        softer = (np.diff(b.image.astype(float), axis=0) ** 2).sum()
        assert softer < 0.7 * edge if b.params.blur_sigma > 0.4 else softer <= edge
        if b.params.blur_sigma > 1.0:
            assert b.image.min() > a.image.min()  # the 5 x 5 blob's darkest pixel lightens


#: sha256 of variants 1-21 (images, then trajectories) of ``stained_pair`` at epoch 1 with
#: ``WipeAugmentationConfig(seed=2, perlin_probability=0.0)``, made by the augmenter before
#: it had the blur (commit 169d144); no Perlin background, whose float32 sin and cos may round
#: differently on another CPU.
VARIANTS_BEFORE_THE_BLUR = "9b9620356d05be8733d0c1c794b600d5041782e58015cf3cfbdaa34705feea55"


def test_blur_off_is_the_augmentation_without_it() -> None:
    image, path, _ = stained_pair()
    config = WipeAugmentationConfig(seed=2, perlin_probability=0.0)
    digest = hashlib.sha256()
    for index in range(1, 22):
        variant = WipeAugmenter(config).augment(image, path, index, epoch=1)
        digest.update(variant.image.tobytes())
        digest.update(variant.trajectory.tobytes())
    assert digest.hexdigest() == VARIANTS_BEFORE_THE_BLUR
    # with it, the blur is drawn after the variant's other parameters, which stay as they were
    blurred = WipeAugmenter(replace(config, blur_sigma_max=1.0))
    for index in range(1, 6):
        params = WipeAugmenter(config).augment(image, path, index).params
        assert blurred.augment(image, path, index).params[:6] == params[:6]


def test_dirt_mask_finds_the_stain_and_ignores_the_table_grain() -> None:
    rng = np.random.default_rng(0)
    image = np.clip(np.asarray(TABLE_RGB) + rng.integers(-10, 11, (240, 320, 3)), 0, 255).astype(np.uint8)
    image[50:60, 70:90] = (40, 60, 200)
    mask = dirt_mask(image, DirtMaskConfig(grow_px=0))
    assert mask[50:60, 70:90].all() and mask.sum() == 200
    assert dirt_mask(image)[49, 75] and not dirt_mask(image)[47, 75]


def test_factor_21_indexing_maps_to_demo_and_variant(tmp_path: Path) -> None:
    assert 659 * PAPER_FACTOR == 13839
    assert split_augmented_index(13838, PAPER_FACTOR) == (658, 20)
    assert split_augmented_index(21, PAPER_FACTOR) == (1, 0)
    path = tmp_path / "w.h5"
    write_wipe(path)
    dataset = DemoDataset(path, WipeDemo)
    view = WipeTorchDataset(
        dataset, "train", augmenter=WipeAugmenter(WipeAugmentationConfig(seed=2)), epoch=1
    )
    train = dataset.split("train")
    assert len(view) == train.size * 21
    for k in (0, 20, 21, 22, len(view) - 1):
        sample = view[k]
        demo = int(train[k // 21])
        assert int(sample.augmented_index) == demo * 21 + k % 21
        original = wipe_demo(demo).virtual_image
        image = np.rint(sample.image.permute(1, 2, 0).numpy() * 255.0).astype(np.uint8)
        assert np.array_equal(image, original) == (k % 21 == 0)
    first = view[22].image
    view.set_epoch(2)
    assert not np.array_equal(view[22].image.numpy(), first.numpy())
    view.set_epoch(1)
    np.testing.assert_array_equal(view[22].image.numpy(), first.numpy())


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 2**31), st.integers(1, 6), st.integers(1, 8))
def test_perlin_noise_is_bounded_smooth_and_seeded(seed: int, cy: int, cx: int) -> None:
    shape = (8 * cy, 8 * cx)
    noise = perlin_noise(shape, (cy, cx), np.random.default_rng(seed))
    assert noise.shape == shape and np.all(np.abs(noise) <= 1.0) and noise.std() > 0.05
    # Gradient noise has a bounded slope: at 8 px a cell, a step changes it by well under 0.5.
    assert np.abs(np.diff(noise, axis=0)).max() < 0.5 and np.abs(np.diff(noise, axis=1)).max() < 0.5
    np.testing.assert_array_equal(noise, perlin_noise(shape, (cy, cx), np.random.default_rng(seed)))


def test_fractal_noise_spans_zero_to_one() -> None:
    noise = fractal_noise((120, 160), 3, 4, np.random.default_rng(1))
    assert noise.min() == 0.0 and noise.max() == 1.0
    with pytest.raises(LearningInputError):
        fractal_noise((120, 160), 3, 0, np.random.default_rng(1))


def test_bad_configs_and_inputs_are_refused() -> None:
    with pytest.raises(LearningInputError, match="factor"):
        WipeAugmentationConfig(factor=0)
    with pytest.raises(LearningInputError, match="background probabilities"):
        WipeAugmentationConfig(uniform_probability=0.7, perlin_probability=0.7)
    with pytest.raises(LearningInputError, match="gain_range"):
        WipeAugmentationConfig(gain_range=(1.2, 0.8))
    for blur in (-0.5, float("nan"), 6.0):
        with pytest.raises(LearningInputError, match="blur_sigma_max"):
            WipeAugmentationConfig(blur_sigma_max=blur)
    image, path, _ = stained_pair()
    with pytest.raises(LearningInputError, match="image"):
        WipeAugmenter().augment(image.astype(np.float32), path, 1)
    with pytest.raises(LearningInputError, match="trajectory"):
        WipeAugmenter().augment(image, path[:10], 1)
    with pytest.raises(LearningInputError, match="mode"):
        SweepAugmentationConfig(mode="swap")  # type: ignore[arg-type]


# ------------------------------------------------------------------ paper 2


def red_disc(size: int = 15) -> ObjectPatch:
    rows, cols = np.mgrid[:size, :size]
    centre = (size - 1) / 2.0
    alpha = ((rows - centre) ** 2 + (cols - centre) ** 2 <= centre**2).astype(float)
    return ObjectPatch(np.broadcast_to(np.array([200, 20, 20], np.uint8), (size, size, 3)), alpha)


def test_cover_marker_paints_it_in_the_surrounding_table_colour() -> None:
    demo = sweep_demo(2)  # black 10x10 marker centred at (54.5, 94.5)
    covered = cover_marker(demo.image, demo.object_px, demo.marker_size_px)
    assert covered.min() == 235 and covered.max() == 235
    given_colour = cover_marker(demo.image, demo.object_px, demo.marker_size_px, colour=(1, 2, 3))
    assert (given_colour[94, 54] == (1, 2, 3)).all() and (given_colour[0, 0] == 235).all()


def test_paste_object_composites_with_alpha_and_clips_at_the_border() -> None:
    background = np.full((200, 200, 3), 235, dtype=np.uint8)
    disc = red_disc()
    out, placed = paste_object(background, disc, (100.0, 50.0))
    np.testing.assert_allclose(placed, [100.0, 50.0])
    assert (out[50, 100] == (200, 20, 20)).all() and (
        out[43, 93] == 235
    ).all()  # a corner of the box: alpha 0
    edge, _ = paste_object(background, disc, (1.0, 198.0))
    assert (edge[198, 1] == (200, 20, 20)).all()
    rgba = np.dstack([disc.rgb, (disc.alpha * 255).astype(np.uint8)])
    np.testing.assert_array_equal(ObjectPatch.from_rgba(rgba).alpha, disc.alpha)


@pytest.mark.parametrize("mode", ["replace", "insert"])
def test_sweep_variants_put_an_object_where_the_label_says(mode: str) -> None:
    demo = sweep_demo(1)
    augmenter = SweepAugmenter([red_disc()], SweepAugmentationConfig(mode=mode))  # type: ignore[arg-type]
    original = augmenter.augment(demo.image, demo.object_px, demo.marker_size_px, 5)
    assert original.patch_index == -1
    np.testing.assert_array_equal(original.image, demo.image)
    positions = []
    for index in range(6, 10):
        result = augmenter.augment(demo.image, demo.object_px, demo.marker_size_px, index, epoch=3)
        col, row = (round(v) for v in result.object_px)
        assert (result.image[row, col] == (200, 20, 20)).all()
        assert not np.any(result.image.max(axis=2) == 0)  # the black marker is gone
        positions.append(tuple(result.object_px))
        again = augmenter.augment(demo.image, demo.object_px, demo.marker_size_px, index, epoch=3)
        np.testing.assert_array_equal(result.image, again.image)
    if mode == "replace":
        assert len(set(positions)) == 1  # whole-pixel placement: within half a pixel of the marker
        np.testing.assert_allclose(positions[0], demo.object_px, atol=0.5)
    else:
        assert len(set(positions)) == 4


def test_sweep_torch_view_with_object_insertion_labels_the_object(tmp_path: Path) -> None:
    path = tmp_path / "s.h5"
    with DatasetWriter(path, SweepDemo, settings={"task": "sweep"}, seed=1) as writer:
        writer.append_batch([sweep_demo(i) for i in range(4)])
        writer.finalise(SplitConfig(0.5, seed=0))
    augmenter = SweepAugmenter([red_disc()], SweepAugmentationConfig(factor=3, mode="insert"))
    view = SweepTorchDataset(DemoDataset(path, SweepDemo), "train", augmenter=augmenter)
    assert len(view) == 6
    sample = view[4]
    col, row = (round(float(v)) for v in sample.object_px)
    np.testing.assert_allclose(sample.image[:, row, col].numpy() * 255.0, [200, 20, 20], atol=1e-3)


def test_materialised_set_keeps_the_source_split(tmp_path: Path) -> None:
    source_path = tmp_path / "w.h5"
    write_wipe(source_path, count=6, batch=6)
    source = DemoDataset(source_path, WipeDemo)
    augmenter = WipeAugmenter(WipeAugmentationConfig(factor=3, vary_with_epoch=False))
    out = tmp_path / "aug.h5"
    assert materialise(source, augmenter, out, batch_size=5) == 18
    augmented = DemoDataset(out, WipeDemo)
    assert len(augmented) == 18 and augmented.settings["source"] == SETTINGS
    for part in ("train", "test"):
        np.testing.assert_array_equal(np.unique(augmented.split(part) // 3), source.split(part))
    on_the_fly = augmenter.augment(source[4].virtual_image, source[4].trajectory, 13)
    np.testing.assert_array_equal(augmented[13].virtual_image, on_the_fly.image)
    np.testing.assert_array_equal(augmented[13].trajectory, on_the_fly.trajectory)
    np.testing.assert_array_equal(augmented[13].joints, source[4].joints)
    assert materialise(source, augmenter, out) == 18  # a re-run finds the set complete
    assert DemoDataset(out, WipeDemo).checksum == augmented.checksum
