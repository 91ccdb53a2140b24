"""Timing a planned path from rest to rest within speed and acceleration caps."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tableclean.control import PathSpeedLimits, TrajectoryTracker, resample_path, time_path
from tableclean.errors import TrajectoryInputError
from tableclean.robots import ICubArmModel


def _line(length: float, n: int, profile: np.ndarray | None = None) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n) if profile is None else profile
    return np.column_stack([-0.40 + length * s, np.full(n, 0.10)])


def test_a_fast_straight_stroke_takes_the_bang_bang_time_from_rest_to_rest() -> None:
    # 10 cm planned in 10 ms: the caps decide; 0.2 m/s is reached after 4 cm at 0.5 m/s^2
    limits = PathSpeedLimits(speed_max=0.2, acceleration_max=0.5)
    path = _line(0.10, 2001)
    timed = time_path(path, 0.01 / 2000, limits)
    accelerate = 0.2 / 0.5  # s, over 0.04 m each way; 0.02 m at full speed
    assert timed.duration == pytest.approx(2 * accelerate + 0.02 / 0.2, rel=2e-3)
    # too short to reach the cap: 2 sqrt(L / a)
    short = time_path(_line(0.02, 2001), 0.01 / 2000, limits)
    assert short.duration == pytest.approx(2 * math.sqrt(0.02 / 0.5), rel=2e-3)


def test_a_slow_path_keeps_the_planners_timing_between_its_ramps() -> None:
    dt = 0.01
    path = _line(0.05, 501)  # 1 cm/s for 5 s
    timed = time_path(path, dt)
    steps = np.diff(timed.times)
    assert (steps >= dt - 1e-12).all()
    ramp = 0.01**2 / (2 * 0.5)  # 0.1 mm to reach 1 cm/s at 0.5 m/s^2
    middle = (np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1)) > 2 * ramp)[:-5]
    np.testing.assert_allclose(steps[:-5][middle], dt, rtol=1e-9)
    assert timed.duration == pytest.approx(5.0, abs=0.05)


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    dt=st.floats(0.002, 0.05),
    speed_max=st.floats(0.05, 0.5),
    acceleration_max=st.floats(0.1, 5.0),
)
def test_the_timing_holds_its_caps_and_starts_and_ends_at_rest(
    seed: int, dt: float, speed_max: float, acceleration_max: float
) -> None:
    rng = np.random.default_rng(seed)
    path = np.cumsum(rng.normal(0.0, 0.003, (int(rng.integers(2, 300)), 2)), axis=0)
    limits = PathSpeedLimits(speed_max, acceleration_max)
    timed = time_path(path, dt, limits)
    lengths = np.linalg.norm(np.diff(path, axis=0), axis=1)
    v = timed.speeds
    assert v[0] == 0.0 and v[-1] == 0.0
    assert (v <= speed_max + 1e-12).all()
    # the speed's change along each segment: v'^2 - v^2 <= 2 a l both ways
    assert (np.abs(np.diff(v**2)) <= 2 * acceleration_max * lengths + 1e-12).all()
    assert (np.diff(timed.times) >= dt - 1e-12).all()  # never faster than the planner
    # the samples run through the path's own points at its instants
    np.testing.assert_allclose(timed.samples[0], path[0])
    np.testing.assert_allclose(timed.samples[-1], path[-1])
    assert len(timed.samples) == math.ceil(timed.duration / dt - 1e-9) + 1


def test_a_path_that_starts_at_speed_is_tracked_closely_once_timed() -> None:
    robot = ICubArmModel("left")
    n, duration = 200, 2.0
    u = np.linspace(0.0, 1.0, n)
    # 10 cm, at 0.3 m/s at its first sample and slowing down: a GMR path can start so
    path = np.column_stack([-0.38 + 0.10 * (1 - (1 - u) ** 6), np.full(n, -0.12)])
    tracker = TrajectoryTracker(robot)
    dt = duration / (n - 1)
    untimed = tracker.track(path, -0.10, dt=dt)
    timed = time_path(path, dt)
    followed = tracker.track(timed.samples, -0.10, dt=dt)
    assert untimed.position_errors[untimed.wipe].max() > 5e-3  # it lags at the start (7.8 mm)
    assert followed.position_errors[followed.wipe].max() < 2e-4  # 0.06 mm
    assert timed.duration < duration + 0.5


def test_resampling_returns_the_samples_at_their_instants() -> None:
    path = np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.1], [0.01, 0.02, 0.2]])
    samples = resample_path(path, [0.0, 0.1, 0.3], 0.05)
    np.testing.assert_allclose(samples[[0, 2, 6]], path)
    np.testing.assert_allclose(samples[1], [0.005, 0.0, 0.05])


@pytest.mark.parametrize(
    ("path", "dt", "match"),
    [
        (np.zeros((1, 2)), 0.01, "shape"),
        (np.zeros((5, 4)), 0.01, "shape"),
        (np.full((5, 2), np.nan), 0.01, "finite"),
        (np.zeros((5, 2)), 0.0, "sample period"),
    ],
)
def test_bad_paths_and_periods_are_refused(path: np.ndarray, dt: float, match: str) -> None:
    with pytest.raises(TrajectoryInputError, match=match):
        time_path(path, dt)


def test_bad_limits_and_instants_are_refused() -> None:
    with pytest.raises(TrajectoryInputError, match="speed_max must be a finite number > 0"):
        PathSpeedLimits(speed_max=0.0)
    with pytest.raises(TrajectoryInputError, match="acceleration_max"):
        PathSpeedLimits(acceleration_max=math.inf)
    with pytest.raises(TrajectoryInputError, match="increasing from 0"):
        resample_path(np.zeros((3, 2)), [0.0, 0.2, 0.1], 0.05)
