"""Timing a planned table path to what the tool can follow: from rest, to rest, speed-capped.

A planner gives a path as samples uniform in its own time: GMR's 200 points over the
wipe's duration (paper 1, II-B). That timing need not start at rest, nor stay within what
the arm can follow: a marker path of the shipped GMM started at 0.27 m/s, and a tool at
rest cannot be there at once, so it lags behind for its first tenths of a second (up to
1 cm on 12 left-arm scenes), whatever the posture it comes from.

:func:`time_path` keeps the path and slows its timing where it asks too much, the
forward-backward pass of time-optimal path parameterisation (Bobrow, Dubowsky and Gibson
1985) for a point-mass tool. With l_i the length of segment i (samples i to i + 1) and
dt the planner's period, the speed at sample i is

    v_i = min(l_{i-1} / dt, l_i / dt, v_max),   v_0 = v_{N-1} = 0,

then v_{i+1} <= sqrt(v_i^2 + 2 a_max l_i) forward and v_i <= sqrt(v_{i+1}^2 + 2 a_max l_i)
backward, and segment i takes max(dt, 2 l_i / (v_i + v_{i+1})) (2 sqrt(l_i / a_max) from
rest to rest). So the tool never moves
faster than the planner's own timing, nor than v_max, leaves and reaches rest with at
most a_max along the path, and a planner that dwells (GMR's slow stretches) keeps its
dwell. :func:`resample_path` then samples the timed path at the planner's period, linear
between its samples (the planned samples are 0.5-2 mm apart).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from tableclean.errors import TrajectoryInputError

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class PathSpeedLimits:
    """How fast :func:`time_path` lets the tool go along a path.

    Attributes:
        speed_max: the tool's speed cap [m/s]; 0.2 m/s, a little above the wipe teacher's
            fastest (18 cm/s).
        acceleration_max: the change of that speed along the path [m/s^2]; 0.5 m/s^2 takes
            the tool from rest to 0.12 m/s (the closed loop's mean wipe speed) in 0.24 s
            and 1.4 cm; the iCub's left arm followed the timed paths of 12 scenes to 0.1 mm.
    """

    speed_max: float = 0.2
    acceleration_max: float = 0.5

    def __post_init__(self) -> None:
        for name in ("speed_max", "acceleration_max"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise TrajectoryInputError(
                    f"PathSpeedLimits.{name} must be a finite number > 0; got {value!r}"
                )


class TimedPath(NamedTuple):
    """A path with the timing :func:`time_path` gave it.

    Attributes:
        times: (N,) instants of the path's samples [s], from 0, increasing.
        speeds: (N,) the tool's speed along the path at them [m/s]; 0 at both ends.
        samples: (M, k) the path sampled every ``dt`` from 0 to ``times[-1]`` (the last
            sample at ``times[-1]``), what a tracker follows at period ``dt``.
        dt: the sample period [s].
    """

    times: FloatArray
    speeds: FloatArray
    samples: FloatArray
    dt: float

    @property
    def duration(self) -> float:
        """The timed path's duration [s]."""
        return float(self.times[-1])


def _checked(path: ArrayLike, dt: float) -> FloatArray:
    arr = np.asarray(path, dtype=float)
    if arr.ndim != 2 or arr.shape[0] < 2 or arr.shape[1] not in (2, 3) or not np.isfinite(arr).all():
        raise TrajectoryInputError(
            "a path to time must be finite with shape (N >= 2, 2) [m] or (N, 3) [m, m, rad]; "
            f"got shape {arr.shape}"
        )
    if not (math.isfinite(dt) and dt > 0):
        raise TrajectoryInputError(f"the sample period must be a positive number of seconds; got {dt}")
    return arr


def time_path(path: ArrayLike, dt: float, limits: PathSpeedLimits | None = None) -> TimedPath:
    """Time a path from rest to rest within ``limits``, never faster than ``dt`` a sample.

    Args:
        path: (N, 2) table points (x, y) [m], or (N, 3) with the tool yaw [rad] (continuous,
            not wrapped), uniform in the planner's time at period ``dt``.
        dt: the planner's sample period [s]; also the period of the samples returned.
        limits: speed and acceleration caps; default :class:`PathSpeedLimits`.

    Returns:
        The samples' instants and the path resampled at ``dt`` (module docstring).

    Raises:
        TrajectoryInputError: a bad shape, non-finite values or a bad period.
    """
    arr = _checked(path, dt)
    lim = limits or PathSpeedLimits()
    lengths = np.linalg.norm(np.diff(arr[:, :2], axis=0), axis=1)
    cap = np.minimum(lengths / dt, lim.speed_max)  # each segment's speed, at most the planner's
    speed = np.zeros(len(arr))
    speed[1:-1] = np.minimum(cap[:-1], cap[1:])
    reach = 2.0 * lim.acceleration_max * lengths
    for i in range(len(lengths)):  # accelerate at most a_max along the path
        speed[i + 1] = min(speed[i + 1], math.sqrt(speed[i] ** 2 + reach[i]))
    for i in range(len(lengths) - 1, -1, -1):  # and brake at most a_max into rest
        speed[i] = min(speed[i], math.sqrt(speed[i + 1] ** 2 + reach[i]))
    mean = 0.5 * (speed[:-1] + speed[1:])
    # from rest to rest (a 2-sample path): accelerate half the way, brake the other half
    with np.errstate(divide="ignore", invalid="ignore"):
        seconds = np.where(mean > 0, lengths / mean, 2.0 * np.sqrt(lengths / lim.acceleration_max))
    times = np.concatenate([[0.0], np.cumsum(np.maximum(seconds, dt))])
    return TimedPath(times, speed, _resample(arr, times, dt), float(dt))


def resample_path(path: ArrayLike, times: ArrayLike, dt: float) -> FloatArray:
    """Sample a timed path every ``dt`` from 0 to its last instant, linear between samples.

    Args:
        path: (N, k) samples.
        times: (N,) their instants [s], from 0, increasing.
        dt: the sample period [s].

    Returns:
        (M, k) samples at 0, dt, 2 dt, ..., the last at ``times[-1]``; M = ceil(times[-1] / dt) + 1.

    Raises:
        TrajectoryInputError: shapes that do not match, or times that do not increase from 0.
    """
    arr = _checked(path, dt)
    t = np.asarray(times, dtype=float)
    if t.shape != (len(arr),) or t[0] != 0.0 or not (np.diff(t) > 0).all() or not np.isfinite(t).all():
        raise TrajectoryInputError(
            f"the instants must be ({len(arr)},) increasing from 0 [s], one per path sample; "
            f"got shape {t.shape}"
        )
    return _resample(arr, t, dt)


def _resample(path: FloatArray, times: FloatArray, dt: float) -> FloatArray:
    count = math.ceil(times[-1] / dt - 1e-9) + 1
    at = np.minimum(np.arange(count) * dt, times[-1])
    return np.column_stack([np.interp(at, times, path[:, k]) for k in range(path.shape[1])])
