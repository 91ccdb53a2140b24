r"""Demonstration data sets on disk: one HDF5 file per set, in the style of robomimic.

Two kinds of set share one layout. A **wipe** set holds iCub demonstrations
(paper 1, III-B): the virtual bird's-eye image, the 200-point hand path, the
joint encoders, the scene and the raw camera image. A **sweep** set holds
KUKA Deep-DMP motions (paper 2, III-A): the 200 x 200 image, the 480 clock
samples, the forcing terms of the x, y and yaw DMPs and the task parameters.

HDF5 layout (schema version 1)
------------------------------

Every name below is literal; ``N`` is the demo index, 0 to ``num_demos - 1``
without gaps. Strings are UTF-8; arrays are C-ordered and little-endian.
Image datasets are gzip-compressed by default (any HDF5 reader decodes them).

::

    /                                attrs: format = "tableclean.demos"
                                            schema_version = 1 (int)
                                            kind = "wipe" | "sweep"
                                            settings_json = generator settings (JSON text)
                                            seed = data-set seed (int)
                                            finalised = bool (true once the split is written)
                                            checksum = SHA-256 hex of the whole set (when finalised)
    /data                            attrs: num_demos (int)
    /data/demo_N                     attrs: seed (int), checksum = SHA-256 hex of this demo
      wipe:                          attrs: task = "wipe-marker" | "wipe-lentils", arm = "right" | "left"
        virtual_image                uint8   (240, 320, 3)  RGB, paper 1 eq. 3, 240 px/m
        trajectory                   float64 (200, 2)       hand path (x, y) in frame O [m]
        joints                       float64 (T, n)         joint encoders [rad];
                                                            attr names = n joint names
        raw_image                    uint8   (240, 320, 3)  RGB robot camera image
        scene_json                   string (scalar)        the scene, as ``sim`` writes it
      sweep:                         attrs: marker_size_px (float) side of the marker [px]
        image                        uint8   (200, 200, 3)  RGB, paper 2's 480 x 480 crop resized
        clock                        float64 (480,)         DMP clock s, in [0, 1]
        forcing_terms                float64 (480, 3)       F of the x, y, yaw DMPs [m, m, rad]
        task_parameters              float64 (k,)           TP-DMP task parameters (k fixed per file)
        object_px                    float64 (2,)           object (marker) centre (column, row) [px]
        scene_json                   string (scalar)        the scene, as ``sim`` writes it
    /mask                            attrs: train_fraction (float), split_seed (int)   (when finalised)
      train                          |S (n_train,)          demo names, robomimic's filter-key form
      test                           |S (n_test,)           demo names; disjoint from train

Reading with plain h5py::

    with h5py.File("w.h5", "r") as f:
        image = f["data/demo_0/virtual_image"][()]           # (240, 320, 3) uint8
        path = f["data/demo_0/trajectory"][()]               # (200, 2) float64 [m]
        scene = f["data/demo_0/scene_json"].asstr()[()]      # str
        train = [n.decode() for n in f["mask/train"][()]]    # ["demo_0", ...]

Checksums
---------

A demo's checksum is the SHA-256 of, for each field in the order listed
above (``scene_json`` as the uint8 array of its UTF-8 bytes), the header
``f"{name}|{dtype.str}|{shape}\n"`` (shape as ``"240x320x3"``) followed by the
array's bytes; then the canonical JSON (sorted keys, no spaces) of the demo's
attributes other than ``checksum`` (``joint_names`` holds the joints' names
attribute). The set's checksum is the SHA-256 of the lines ``schema_version``,
``kind``, ``settings_json``, ``seed``, every demo checksum in index order, and
the train and test names joined by commas. :class:`DemoDataset` checks them
all when it opens a file, so a truncated file, a flipped byte or an edited
split is refused with a :class:`~tableclean.errors.DatasetError` that names
the demo.

Resumable writes
----------------

:class:`DatasetWriter` appends demos in batches. Each batch copies the file
to a temporary file beside it (``.<name>.tmp-<pid>``), appends the batch
there, flushes it to disk and renames it over the file with ``os.replace``,
which is atomic. An interrupted writer (Ctrl-C, SIGKILL, a power cut) leaves
the file as it was after the last complete batch, plus perhaps a stray
temporary file. Opening a writer again on the same path with the same kind,
settings and seed removes stray temporary files and continues from
:meth:`DatasetWriter.existing_count`; other settings are refused. A lock
file ``.<name>.lock`` (``flock``) keeps two writers off one path.
:meth:`DatasetWriter.finalise` writes the split and the set checksum, also
atomically. A batch costs one copy of the file, so use batches of a tenth of
the set or more.
"""

from __future__ import annotations

import abc
import fcntl
import hashlib
import json
import os
import shutil
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any, ClassVar, Generic, Literal, NamedTuple, Protocol, TypeVar

import h5py
import numpy as np
import torch
from numpy.typing import ArrayLike, NDArray
from torch.utils.data import Dataset
from tqdm import tqdm

from tableclean.errors import (
    DatasetChecksumError,
    DatasetError,
    DatasetVersionError,
    LearningInputError,
    TableCleanError,
)

FloatArray = NDArray[np.float64]
ByteImage = NDArray[np.uint8]

#: Value of the root attribute ``format``: marks a file as a tableclean demonstration set.
FORMAT = "tableclean.demos"
#: Version of the layout in the module docstring; readers refuse any other.
SCHEMA_VERSION = 1
#: Virtual image size (rows, columns): 4/3 m x 1 m at 240 px/m (paper 1 eq. 3).
VIRTUAL_IMAGE_SHAPE = (240, 320, 3)
#: Points per hand trajectory: paper 1 resamples every demonstration to 200.
TRAJECTORY_POINTS = 200
#: Sweep image size: paper 2 resizes the right 480 x 480 of the 640 x 480 frame to 200 x 200.
SWEEP_IMAGE_SHAPE = (200, 200, 3)
#: Clock samples per sweep motion (paper 2).
SWEEP_SAMPLES = 480
#: DMPs of a sweep motion: x, y and yaw.
SWEEP_DOFS = 3
#: Wipe tasks of paper 1.
WIPE_TASKS = ("wipe-marker", "wipe-lentils")
#: Arms of the iCub.
ARMS = ("right", "left")
#: Split names and ``"all"``.
SplitName = Literal["train", "test", "all"]


# --------------------------------------------------------------------------- validation


def _as_array(
    name: str, value: ArrayLike, dtype: type[np.generic], shape: Sequence[int | None]
) -> NDArray[Any]:
    """Convert ``value`` to a read-only C-ordered array of ``dtype`` and check its shape.

    ``None`` in ``shape`` is a free size (at least 1). uint8 fields must already be uint8;
    float fields accept any real dtype and must be finite.
    """
    array = np.asarray(value)
    want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
    if array.ndim != len(shape) or any(
        (s is None and got < 1) or (s is not None and got != s)
        for got, s in zip(array.shape, shape, strict=False)
    ):
        raise LearningInputError(
            f"{name}: expected shape {want}, got {array.shape}. Check the array's layout."
        )
    if dtype is np.uint8:
        if array.dtype != np.uint8:
            raise LearningInputError(
                f"{name}: expected dtype uint8, got {array.dtype}. Convert images to uint8 RGB."
            )
    else:
        if not (np.issubdtype(array.dtype, np.floating) or np.issubdtype(array.dtype, np.integer)):
            raise LearningInputError(f"{name}: expected real numbers, got dtype {array.dtype}.")
        array = array.astype(np.float64)
        if not np.all(np.isfinite(array)):
            raise LearningInputError(f"{name}: expected finite values, got NaN or inf.")
    array = np.ascontiguousarray(array, dtype=dtype)
    if array is value:
        array = array.copy()
    array.setflags(write=False)
    return array


def _check_choice(name: str, value: object, choices: Sequence[str]) -> str:
    if not isinstance(value, str) or value not in choices:
        raise LearningInputError(f"{name}: expected one of {', '.join(choices)}, got {value!r}.")
    return value


def _check_seed(name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or int(value) < 0:
        raise LearningInputError(f"{name}: expected a non-negative integer seed, got {value!r}.")
    return int(value)


def _check_json_text(name: str, value: object) -> str:
    if not isinstance(value, str):
        raise LearningInputError(f"{name}: expected JSON text (str), got {type(value).__name__}.")
    try:
        json.loads(value)
    except json.JSONDecodeError as exc:
        raise LearningInputError(f"{name}: not valid JSON ({exc}).") from exc
    return value


# --------------------------------------------------------------------------- demos


@dataclass(frozen=True, eq=False)
class WipeDemo:
    """One iCub wiping demonstration (paper 1, III-B). Arrays are validated and made read-only.

    Attributes:
        virtual_image: (240, 320, 3) uint8 RGB virtual camera image (paper 1 eq. 3, 240 px/m).
        trajectory: (200, 2) float64 hand path (x, y) on the table in frame O [m].
        joints: (T, n) float64 joint encoder values over the demonstration [rad].
        joint_names: n joint names, in the column order of ``joints``.
        raw_image: (240, 320, 3) uint8 RGB image of the robot camera.
        scene_json: the scene as JSON text.
        task: ``"wipe-marker"`` or ``"wipe-lentils"``.
        arm: ``"right"`` or ``"left"``.
        seed: the seed that generated this demonstration (scene and teacher).
    """

    virtual_image: ByteImage
    trajectory: FloatArray
    joints: FloatArray
    joint_names: tuple[str, ...]
    raw_image: ByteImage
    scene_json: str
    task: str
    arm: str
    seed: int

    kind: ClassVar[str] = "wipe"
    array_fields: ClassVar[tuple[str, ...]] = ("virtual_image", "trajectory", "joints", "raw_image")

    def __post_init__(self) -> None:
        put = object.__setattr__
        put(
            self,
            "virtual_image",
            _as_array("virtual_image", self.virtual_image, np.uint8, VIRTUAL_IMAGE_SHAPE),
        )
        put(self, "trajectory", _as_array("trajectory", self.trajectory, np.float64, (TRAJECTORY_POINTS, 2)))
        put(self, "joints", _as_array("joints", self.joints, np.float64, (None, None)))
        put(self, "raw_image", _as_array("raw_image", self.raw_image, np.uint8, VIRTUAL_IMAGE_SHAPE))
        names = tuple(self.joint_names)
        if len(names) != self.joints.shape[1] or not all(isinstance(n, str) and n for n in names):
            raise LearningInputError(
                f"joint_names: expected {self.joints.shape[1]} non-empty names (one per joints column), "
                f"got {names!r}."
            )
        if len(set(names)) != len(names):
            raise LearningInputError(f"joint_names: names must be unique, got {names!r}.")
        put(self, "joint_names", names)
        put(self, "scene_json", _check_json_text("scene_json", self.scene_json))
        put(self, "task", _check_choice("task", self.task, WIPE_TASKS))
        put(self, "arm", _check_choice("arm", self.arm, ARMS))
        put(self, "seed", _check_seed("seed", self.seed))

    def arrays(self) -> dict[str, NDArray[Any]]:
        """The stored arrays, in checksum order (``scene_json`` as UTF-8 bytes)."""
        return {
            "virtual_image": self.virtual_image,
            "trajectory": self.trajectory,
            "joints": self.joints,
            "raw_image": self.raw_image,
            "scene_json": _text_bytes(self.scene_json),
        }

    def attributes(self) -> dict[str, Any]:
        """The demo's attributes that the checksum covers."""
        return {"arm": self.arm, "joint_names": list(self.joint_names), "seed": self.seed, "task": self.task}


@dataclass(frozen=True, eq=False)
class SweepDemo:
    """One KUKA sweeping motion for the Deep-DMP (paper 2, III-A).

    Attributes:
        image: (200, 200, 3) uint8 RGB camera image at the start of the motion.
        clock: (480,) float64 DMP clock s, in [0, 1] (paper 2 eq. 1).
        forcing_terms: (480, 3) float64 forcing terms F of the x, y and yaw DMPs [m, m, rad].
        task_parameters: (k,) float64 task parameters of the TP-DMP teacher (the marker position).
        object_px: (2,) float64 centre (column, row) of the object's marker in ``image`` [px];
            the label of paper 2's first pretraining stage.
        marker_size_px: side of the square marker in ``image`` [px], for covering it (paper 2 Fig. 5a).
        scene_json: the scene as JSON text.
        seed: the seed that generated this motion.
    """

    image: ByteImage
    clock: FloatArray
    forcing_terms: FloatArray
    task_parameters: FloatArray
    object_px: FloatArray
    marker_size_px: float
    scene_json: str
    seed: int

    kind: ClassVar[str] = "sweep"
    array_fields: ClassVar[tuple[str, ...]] = (
        "image",
        "clock",
        "forcing_terms",
        "task_parameters",
        "object_px",
    )

    def __post_init__(self) -> None:
        put = object.__setattr__
        put(self, "image", _as_array("image", self.image, np.uint8, SWEEP_IMAGE_SHAPE))
        put(self, "clock", _as_array("clock", self.clock, np.float64, (SWEEP_SAMPLES,)))
        if np.any(self.clock < 0.0) or np.any(self.clock > 1.0):
            raise LearningInputError("clock: expected values in [0, 1] (the DMP clock s decays from 1).")
        put(
            self,
            "forcing_terms",
            _as_array("forcing_terms", self.forcing_terms, np.float64, (SWEEP_SAMPLES, 3)),
        )
        put(self, "task_parameters", _as_array("task_parameters", self.task_parameters, np.float64, (None,)))
        put(self, "object_px", _as_array("object_px", self.object_px, np.float64, (2,)))
        size = self.marker_size_px
        if (
            isinstance(size, bool)
            or not isinstance(size, int | float | np.number)
            or not 0.0 < float(size) < 200.0
        ):
            raise LearningInputError(f"marker_size_px: expected a size in (0, 200) px, got {size!r}.")
        put(self, "marker_size_px", float(size))
        put(self, "scene_json", _check_json_text("scene_json", self.scene_json))
        put(self, "seed", _check_seed("seed", self.seed))

    def arrays(self) -> dict[str, NDArray[Any]]:
        """The stored arrays, in checksum order (``scene_json`` as UTF-8 bytes)."""
        return {
            "image": self.image,
            "clock": self.clock,
            "forcing_terms": self.forcing_terms,
            "task_parameters": self.task_parameters,
            "object_px": self.object_px,
            "scene_json": _text_bytes(self.scene_json),
        }

    def attributes(self) -> dict[str, Any]:
        """The demo's attributes that the checksum covers."""
        return {"marker_size_px": self.marker_size_px, "seed": self.seed}


Demo = WipeDemo | SweepDemo
DemoT = TypeVar("DemoT", WipeDemo, SweepDemo)
_KINDS: dict[str, type[WipeDemo] | type[SweepDemo]] = {"wipe": WipeDemo, "sweep": SweepDemo}


def _text_bytes(text: str) -> NDArray[np.uint8]:
    return np.frombuffer(text.encode("utf-8"), dtype=np.uint8)


def demo_checksum(arrays: Mapping[str, NDArray[Any]], attributes: Mapping[str, Any]) -> str:
    """SHA-256 hex digest of a demo, as the module docstring defines it.

    Args:
        arrays: field name -> array, in the kind's field order.
        attributes: the demo's attributes other than ``checksum``.

    Returns:
        64 hex characters.
    """
    digest = hashlib.sha256()
    for name, array in arrays.items():
        stored = np.ascontiguousarray(array, dtype=array.dtype.newbyteorder("<"))
        shape = "x".join(str(s) for s in stored.shape)
        digest.update(f"{name}|{stored.dtype.str}|{shape}\n".encode())
        digest.update(stored.tobytes())
    digest.update(json.dumps(dict(attributes), sort_keys=True, separators=(",", ":")).encode())
    return digest.hexdigest()


def _set_checksum(
    kind: str,
    settings_json: str,
    seed: int,
    demo_checksums: Sequence[str],
    train: Sequence[str],
    test: Sequence[str],
) -> str:
    lines = [
        str(SCHEMA_VERSION),
        kind,
        settings_json,
        str(seed),
        *demo_checksums,
        ",".join(train),
        ",".join(test),
    ]
    return hashlib.sha256("\n".join(lines).encode()).hexdigest()


def _demo_name(index: int) -> str:
    return f"demo_{index}"


def _canonical_settings(settings: Mapping[str, Any]) -> str:
    try:
        return json.dumps(dict(settings), sort_keys=True, separators=(",", ":"), allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise LearningInputError(
            f"settings: expected a JSON-serialisable mapping without NaN ({exc})."
        ) from exc


# --------------------------------------------------------------------------- split


@dataclass(frozen=True)
class SplitConfig:
    """A seeded random train/test split.

    Attributes:
        train_fraction: share of demos in the train split; 0.7 as paper 1 (III-C).
            The train count is ``round(train_fraction * n)``.
        seed: seed of the permutation.
    """

    train_fraction: float = 0.7
    seed: int = 0

    def __post_init__(self) -> None:
        if not 0.0 <= self.train_fraction <= 1.0:
            raise LearningInputError(
                f"train_fraction: expected a value in [0, 1], got {self.train_fraction}."
            )
        _check_seed("split seed", self.seed)


class DemoSplit(NamedTuple):
    """Train and test demo indices, each sorted ascending and disjoint.

    Attributes:
        train: (n_train,) int64 demo indices.
        test: (n_test,) int64 demo indices.
    """

    train: NDArray[np.int64]
    test: NDArray[np.int64]


def random_split(count: int, config: SplitConfig = SplitConfig()) -> DemoSplit:
    """Split ``count`` demos at random into train and test.

    Args:
        count: number of demos.
        config: fraction and seed.

    Returns:
        The split; the same for the same count and config.
    """
    permutation = np.random.default_rng(config.seed).permutation(count)
    n_train = round(config.train_fraction * count)
    return DemoSplit(
        np.sort(permutation[:n_train]).astype(np.int64), np.sort(permutation[n_train:]).astype(np.int64)
    )


# --------------------------------------------------------------------------- HDF5 helpers


#: What h5py and the decoding of its attributes raise on a file whose bytes were damaged
#: after it was opened (a bad datatype message, undecodable text, a missing object).
_READ_ERRORS = (OSError, RuntimeError, KeyError, ValueError, UnicodeError, TypeError)


@contextmanager
def _damage_reported(path: Path) -> Iterator[None]:
    """Turn what h5py raises on damaged bytes (:data:`_READ_ERRORS`) into a DatasetError
    saying ``path`` is corrupt; the package's own errors pass unchanged."""
    try:
        yield
    except TableCleanError:
        raise
    except _READ_ERRORS as exc:
        raise DatasetError(
            f"{path}: the file is corrupt ({type(exc).__name__}: {str(exc)[:200]}); regenerate it "
            "with `tableclean generate`, or copy it again."
        ) from exc


def _open_error(path: Path, exc: BaseException) -> DatasetError:
    return DatasetError(
        f"{path}: cannot be read as an HDF5 file ({exc}). It is truncated or corrupt: "
        "regenerate it with `tableclean generate`, or copy it again."
    )


def _check_header(path: Path, handle: h5py.File, kind: str) -> None:
    attrs = handle.attrs
    if attrs.get("format") != FORMAT:
        raise DatasetError(
            f"{path}: expected a tableclean demonstration set (attribute format = {FORMAT!r}), "
            f"got format = {attrs.get('format')!r}."
        )
    version = attrs.get("schema_version")
    if version is None or int(version) != SCHEMA_VERSION:
        raise DatasetVersionError(
            f"{path}: written with schema version {version}, this tableclean reads version {SCHEMA_VERSION}. "
            "Regenerate the set with `tableclean generate`, or use the tableclean release that wrote it."
        )
    if attrs.get("kind") != kind:
        raise DatasetError(f"{path}: expected a {kind!r} set, got a {attrs.get('kind')!r} set.")
    if "data" not in handle or "num_demos" not in handle["data"].attrs:
        raise DatasetError(
            f"{path}: the group /data or its attribute num_demos is missing; the file is corrupt."
        )


def _write_demo(group: h5py.Group, demo: Demo, compression: str | None) -> None:
    for name in demo.array_fields:
        array = getattr(demo, name)
        image = array.dtype == np.uint8
        group.create_dataset(
            name,
            data=array,
            compression=compression if image else None,
            compression_opts=4 if image and compression == "gzip" else None,
        )
    group.create_dataset("scene_json", data=demo.scene_json, dtype=h5py.string_dtype("utf-8"))
    attributes = demo.attributes()
    for key, value in attributes.items():
        if key == "joint_names":
            group["joints"].attrs["names"] = list(value)
        else:
            group.attrs[key] = value
    group.attrs["checksum"] = demo_checksum(demo.arrays(), attributes)


def _read_demo(group: h5py.Group, demo_type: type[DemoT]) -> tuple[DemoT, str]:
    """Read a demo group without checking its checksum; returns the demo and the stored checksum."""
    values: dict[str, Any] = {name: group[name][()] for name in demo_type.array_fields}
    values["scene_json"] = group["scene_json"].asstr()[()]
    if demo_type is WipeDemo:
        values["joint_names"] = tuple(str(n) for n in group["joints"].attrs["names"])
        values["task"] = str(group.attrs["task"])
        values["arm"] = str(group.attrs["arm"])
    else:
        values["marker_size_px"] = float(group.attrs["marker_size_px"])
    values["seed"] = int(group.attrs["seed"])
    return demo_type(**values), str(group.attrs["checksum"])


def _load_checked(path: Path, group: h5py.Group, name: str, demo_type: type[DemoT]) -> DemoT:
    try:
        demo, stored = _read_demo(group, demo_type)
    except (OSError, KeyError, ValueError, TypeError, LearningInputError) as exc:
        raise DatasetError(
            f"{path}: demo {name!r} cannot be read ({exc}); the file is corrupt. Regenerate it."
        ) from exc
    computed = demo_checksum(demo.arrays(), demo.attributes())
    if computed != stored:
        raise DatasetChecksumError(
            f"{path}: demo {name!r} fails its checksum (stored {stored[:12]}..., computed "
            f"{computed[:12]}...): its bytes changed on disk. Regenerate the set or restore the file."
        )
    return demo


# --------------------------------------------------------------------------- writer


def _settings_differences(stored: object, given: str, limit: int = 5) -> list[str]:
    """The settings that differ between a stored and a given settings JSON, as "key: stored X,
    given Y" (nested keys dotted, a missing one "absent"), at most ``limit`` of them."""
    absent = object()

    def flat(value: object, prefix: str = "") -> dict[str, object]:
        if isinstance(value, dict):
            out: dict[str, object] = {}
            for key, item in value.items():
                out.update(flat(item, f"{prefix}{key}."))
            return out
        return {prefix[:-1]: value}

    try:
        a = flat(json.loads(str(stored))) if stored is not None else {}
        b = flat(json.loads(given))
    except (TypeError, ValueError):
        return []
    keys = sorted(k for k in a.keys() | b.keys() if a.get(k, absent) != b.get(k, absent))

    def shown(value: object) -> str:
        return "absent" if value is absent else json.dumps(value)

    lines = [f"{k}: stored {shown(a.get(k, absent))}, given {shown(b.get(k, absent))}" for k in keys[:limit]]
    if len(keys) > limit:
        lines.append(f"{len(keys) - limit} more")
    return lines


class DatasetWriter(Generic[DemoT]):
    """Append demos to a set in atomic batches; resume after an interruption.

    Use as a context manager (it holds a lock on the path)::

        with DatasetWriter(out, WipeDemo, settings={"count": 659}, seed=7) as writer:
            for start in range(writer.existing_count(), 659, 64):
                writer.append_batch([make_demo(seed=7 + i) for i in range(start, min(start + 64, 659))])
            writer.finalise(SplitConfig(0.7, seed=7))

    Args:
        path: the HDF5 file. Created on the first batch if missing.
        demo_type: :class:`WipeDemo` or :class:`SweepDemo`, the kind of set.
        settings: the generator settings, JSON-serialisable; stored as canonical JSON.
        seed: the data-set seed.
        compression: HDF5 filter of the image datasets, ``"gzip"`` (default) or None.

    Raises:
        DatasetError: ``path`` holds a set of another kind, settings or seed, or another
            writer holds the lock.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        demo_type: type[DemoT],
        *,
        settings: Mapping[str, Any],
        seed: int,
        compression: str | None = "gzip",
    ) -> None:
        if demo_type not in (WipeDemo, SweepDemo):
            raise LearningInputError(f"demo_type: expected WipeDemo or SweepDemo, got {demo_type!r}.")
        if compression not in ("gzip", None):
            raise LearningInputError(f"compression: expected 'gzip' or None, got {compression!r}.")
        self.path = Path(path)
        self.demo_type: type[DemoT] = demo_type
        self.settings_json = _canonical_settings(settings)
        self.seed = _check_seed("seed", seed)
        self.compression = compression
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = open(self.path.parent / f".{self.path.name}.lock", "a")
        try:
            fcntl.flock(self._lock.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            self._lock.close()
            raise DatasetError(
                f"{self.path}: another writer holds {self._lock.name}; wait for it to end."
            ) from exc
        for stray in self.path.parent.glob(f".{self.path.name}.tmp-*"):
            stray.unlink()
        self._count = 0
        self._task_parameter_dim: int | None = None
        if self.path.exists():
            try:
                self._count = self._check_existing()
            except BaseException:
                self.close()  # a refused resume leaves the lock free, even while its error is kept
                raise

    def _check_existing(self) -> int:
        try:
            handle = h5py.File(self.path, "r")
        except OSError as exc:
            raise _open_error(self.path, exc) from exc
        with handle, _damage_reported(self.path):
            _check_header(self.path, handle, self.demo_type.kind)
            stored = handle.attrs.get("settings_json")
            stored_seed = int(handle.attrs.get("seed", -1))
            if stored != self.settings_json or stored_seed != self.seed:
                differ = _settings_differences(stored, self.settings_json)
                if stored_seed != self.seed:
                    differ.insert(0, f"seed: stored {stored_seed}, given {self.seed}")
                raise DatasetError(
                    f"{self.path}: holds a set made with other settings or seed ({'; '.join(differ)}; "
                    f"stored seed {stored_seed}); to resume, pass the same ones, or write to another path."
                )
            count = int(handle["data"].attrs["num_demos"])
            if count and self.demo_type is SweepDemo:
                self._task_parameter_dim = int(handle["data/demo_0/task_parameters"].shape[0])
        return count

    def __enter__(self) -> DatasetWriter[DemoT]:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def close(self) -> None:
        """Release the lock. The file is complete after every batch; nothing else is flushed."""
        if not self._lock.closed:
            fcntl.flock(self._lock.fileno(), fcntl.LOCK_UN)
            self._lock.close()

    def existing_count(self) -> int:
        """Number of demos in the file: the index of the next demo written."""
        return self._count

    def append_batch(self, demos: Sequence[DemoT]) -> int:
        """Append ``demos`` as ``demo_{existing_count()}`` onwards, atomically.

        A finalised file loses its split and checksum until :meth:`finalise` runs again.

        Args:
            demos: demos of this writer's kind.

        Returns:
            The number of demos in the file afterwards.
        """
        if self._lock.closed:
            raise DatasetError(f"{self.path}: the writer is closed; open a new DatasetWriter to resume.")
        for demo in demos:
            if type(demo) is not self.demo_type:
                raise LearningInputError(
                    f"demos: expected {self.demo_type.__name__} items, got {type(demo).__name__}."
                )
            if isinstance(demo, SweepDemo):
                dim = demo.task_parameters.shape[0]
                if self._task_parameter_dim is None:
                    self._task_parameter_dim = dim
                elif dim != self._task_parameter_dim:
                    raise LearningInputError(
                        f"task_parameters: expected {self._task_parameter_dim} values, as in the file; "
                        f"got {dim}."
                    )
        if not demos:
            return self._count

        def write(handle: h5py.File) -> None:
            data = handle["data"]
            for offset, demo in enumerate(demos):
                _write_demo(data.create_group(_demo_name(self._count + offset)), demo, self.compression)
            data.attrs["num_demos"] = self._count + len(demos)
            self._clear_split(handle)

        self._transaction(write)
        self._count += len(demos)
        return self._count

    def finalise(self, split: SplitConfig | DemoSplit = SplitConfig()) -> DemoSplit:
        """Write the train/test split and the set checksum, atomically.

        Args:
            split: a seeded random split (default 70/30, seed 0), or explicit indices (for
                example the source split of a materialised augmented set).

        Returns:
            The split written.
        """
        if isinstance(split, SplitConfig):
            indices, fraction, split_seed = random_split(self._count, split), split.train_fraction, split.seed
        else:
            train = np.asarray(split.train, dtype=np.int64)
            test = np.asarray(split.test, dtype=np.int64)
            every = np.concatenate([train, test])
            if np.unique(every).size != every.size or not np.array_equal(
                np.sort(every), np.arange(self._count)
            ):
                raise LearningInputError(
                    f"split: train and test must be disjoint and together cover 0..{self._count - 1}."
                )
            indices = DemoSplit(np.sort(train), np.sort(test))
            fraction, split_seed = train.size / max(self._count, 1), -1
        train_names = [_demo_name(int(i)) for i in indices.train]
        test_names = [_demo_name(int(i)) for i in indices.test]

        def write(handle: h5py.File) -> None:
            self._clear_split(handle)
            mask = handle.create_group("mask")
            mask.attrs["train_fraction"] = float(fraction)
            mask.attrs["split_seed"] = int(split_seed)
            mask.create_dataset("train", data=np.array(train_names, dtype="S"))
            mask.create_dataset("test", data=np.array(test_names, dtype="S"))
            checksums = [str(handle[f"data/{_demo_name(i)}"].attrs["checksum"]) for i in range(self._count)]
            handle.attrs["checksum"] = _set_checksum(
                self.demo_type.kind, self.settings_json, self.seed, checksums, train_names, test_names
            )
            handle.attrs["finalised"] = True

        self._transaction(write)
        return indices

    @staticmethod
    def _clear_split(handle: h5py.File) -> None:
        if "mask" in handle:
            del handle["mask"]
        if "checksum" in handle.attrs:
            del handle.attrs["checksum"]
        handle.attrs["finalised"] = False

    def _transaction(self, write: Callable[[h5py.File], None]) -> None:
        """Copy the file to a temporary file, apply ``write``, fsync, and rename it over the file."""
        if self._lock.closed:
            raise DatasetError(f"{self.path}: the writer is closed; open a new DatasetWriter to resume.")
        tmp = self.path.parent / f".{self.path.name}.tmp-{os.getpid()}"
        try:
            if self.path.exists():
                shutil.copyfile(self.path, tmp)
                handle = h5py.File(tmp, "r+")
            else:
                handle = h5py.File(tmp, "w")
                handle.attrs["format"] = FORMAT
                handle.attrs["schema_version"] = SCHEMA_VERSION
                handle.attrs["kind"] = self.demo_type.kind
                handle.attrs["settings_json"] = self.settings_json
                handle.attrs["seed"] = self.seed
                handle.attrs["finalised"] = False
                handle.create_group("data").attrs["num_demos"] = 0
            with handle:
                write(handle)
            with open(tmp, "rb+") as raw:
                os.fsync(raw.fileno())
            os.replace(tmp, self.path)
            directory = os.open(self.path.parent, os.O_RDONLY)
            try:
                os.fsync(directory)
            finally:
                os.close(directory)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise


# --------------------------------------------------------------------------- reader


def read_kind(path: str | os.PathLike[str]) -> str:
    """The kind (``"wipe"`` or ``"sweep"``) of the set at ``path``, without checking the demos."""
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: no such file; make one with `tableclean generate`.")
    try:
        handle = h5py.File(path, "r")
    except OSError as exc:
        raise _open_error(path, exc) from exc
    with handle, _damage_reported(path):
        kind = handle.attrs.get("kind")
    if kind not in _KINDS:
        raise DatasetError(f"{path}: expected kind 'wipe' or 'sweep', got {kind!r}; is it a tableclean set?")
    return str(kind)


class DemoDataset(Sequence[DemoT]):
    """Random access to the demos of a set, checked against the schema and the checksums.

    ``dataset[i]`` reads demo ``i`` and checks its checksum. The file is opened lazily
    once per process, so the object can go to DataLoader worker processes.

    Args:
        path: the HDF5 file.
        demo_type: :class:`WipeDemo` or :class:`SweepDemo`; a set of the other kind is refused.
        verify: check every demo's checksum and the set checksum now (default). With False,
            only the header and the split are checked here and each demo when it is read.

    Raises:
        DatasetError: a missing, truncated or corrupt file, a set of another kind, or a bad split.
        DatasetVersionError: another schema version.
        DatasetChecksumError: a demo whose bytes changed.
    """

    def __init__(self, path: str | os.PathLike[str], demo_type: type[DemoT], *, verify: bool = True) -> None:
        if demo_type not in (WipeDemo, SweepDemo):
            raise LearningInputError(f"demo_type: expected WipeDemo or SweepDemo, got {demo_type!r}.")
        self.path = Path(path)
        self.demo_type: type[DemoT] = demo_type
        if not self.path.is_file():
            raise DatasetError(f"{self.path}: no such file; make one with `tableclean generate`.")
        self._handle: h5py.File | None = None
        self._pid = -1
        with _damage_reported(self.path):  # bytes HDF5 opens but cannot make sense of
            self._load(verify)

    def _load(self, verify: bool) -> None:
        demo_type = self.demo_type
        handle = self._file()
        _check_header(self.path, handle, demo_type.kind)
        attrs = handle.attrs
        self.settings_json = str(attrs["settings_json"])
        self.settings_json.encode("utf-8")  # damaged bytes decode to surrogates, which do not encode
        self.seed = int(attrs["seed"])
        self.finalised = bool(attrs.get("finalised", False))
        data = handle["data"]
        self._count = int(data.attrs["num_demos"])
        expected = {_demo_name(i) for i in range(self._count)}
        names = set(data.keys())
        if names != expected:
            missing = sorted(expected - names)
            extra = sorted(names - expected)
            raise DatasetError(
                f"{self.path}: expected demos demo_0..demo_{self._count - 1}; missing {missing[:5]}, "
                f"unexpected {extra[:5]}. The file is corrupt: regenerate it."
            )
        try:
            self._checksums = [str(data[_demo_name(i)].attrs["checksum"]) for i in range(self._count)]
        except (KeyError, OSError) as exc:
            raise DatasetError(
                f"{self.path}: a demo has no checksum attribute ({exc}); the file is corrupt."
            ) from exc
        self._split = self._read_split(handle) if self.finalised else None
        if verify:
            for i in range(self._count):
                _ = self[i]
            if self.finalised and self._split is not None:
                train, test = ([_demo_name(int(i)) for i in part] for part in self._split)
                stored = str(attrs.get("checksum"))
                if stored != _set_checksum(
                    demo_type.kind, self.settings_json, self.seed, self._checksums, train, test
                ):
                    raise DatasetChecksumError(
                        f"{self.path}: the set checksum does not match its demos and split; the file was "
                        "edited. Regenerate it."
                    )

    def _file(self) -> h5py.File:
        if self._handle is None or self._pid != os.getpid():
            try:
                self._handle = h5py.File(self.path, "r")
            except OSError as exc:
                raise _open_error(self.path, exc) from exc
            self._pid = os.getpid()
        return self._handle

    def _read_split(self, handle: h5py.File) -> DemoSplit:
        try:
            parts = [[n.decode("utf-8") for n in handle[f"mask/{key}"][()]] for key in ("train", "test")]
        except (KeyError, OSError, UnicodeDecodeError) as exc:
            raise DatasetError(
                f"{self.path}: finalised but /mask/train or /mask/test is unreadable ({exc})."
            ) from exc
        indices = []
        for part in parts:
            try:
                indices.append(np.array(sorted(int(n.removeprefix("demo_")) for n in part), dtype=np.int64))
            except ValueError as exc:
                raise DatasetError(
                    f"{self.path}: a split names something other than a demo ({exc})."
                ) from exc
        every = np.concatenate(indices)
        if np.unique(every).size != every.size or not np.array_equal(np.sort(every), np.arange(self._count)):
            raise DatasetError(
                f"{self.path}: the train and test masks overlap or miss demos; the file is corrupt."
            )
        return DemoSplit(indices[0], indices[1])

    @property
    def kind(self) -> str:
        """``"wipe"`` or ``"sweep"``."""
        return self.demo_type.kind

    @property
    def settings(self) -> dict[str, Any]:
        """The generator settings."""
        settings: dict[str, Any] = json.loads(self.settings_json)
        return settings

    @property
    def schema_version(self) -> int:
        """The layout version, :data:`SCHEMA_VERSION`."""
        return SCHEMA_VERSION

    @property
    def checksum(self) -> str:
        """SHA-256 hex of the set (stored when finalised; computed from the demos otherwise)."""
        split = (
            self._split
            if self._split is not None
            else DemoSplit(np.zeros(0, np.int64), np.zeros(0, np.int64))
        )
        train, test = ([_demo_name(int(i)) for i in part] for part in split)
        with _damage_reported(self.path):  # a demo checksum read back as undecodable text
            return _set_checksum(self.kind, self.settings_json, self.seed, self._checksums, train, test)

    def require_demos(self, *names: SplitName) -> None:
        """Raise DatasetError naming the first of the splits ``names`` that holds no demo
        (training needs both, an evaluation the one it scores)."""
        for name in names:
            if not len(self.split(name)):
                raise DatasetError(
                    f"{self.path}: its {name} split is empty "
                    f"({self._count} demo{'' if self._count == 1 else 's'} in all); "
                    "generate a set of at least 2 demos (70 % go to train, the rest to test)."
                )

    def split(self, name: SplitName = "train") -> NDArray[np.int64]:
        """Sorted demo indices of ``"train"``, ``"test"`` or ``"all"``.

        Raises:
            DatasetError: the set is not finalised (asked for train or test).
        """
        if name == "all":
            return np.arange(self._count, dtype=np.int64)
        if name not in ("train", "test"):
            raise LearningInputError(f"split: expected 'train', 'test' or 'all', got {name!r}.")
        if self._split is None:
            raise DatasetError(
                f"{self.path}: has no train/test split yet; the writer did not finish. Re-run "
                "`tableclean generate` with the same output to resume and finalise it."
            )
        return self._split.train if name == "train" else self._split.test

    def __len__(self) -> int:
        return self._count

    def tasks(self) -> list[str]:
        """Each wipe demo's task (``"wipe-marker"`` or ``"wipe-lentils"``), read without its arrays.

        Raises:
            LearningInputError: a sweep set (its demos have no task).
        """
        if self.demo_type is not WipeDemo:
            raise LearningInputError(f"{self.path}: a {self.kind} set's demos have no task.")
        with _damage_reported(self.path):
            data = self._file()["data"]
            return [str(data[_demo_name(i)].attrs["task"]) for i in range(self._count)]

    def __getitem__(self, index: int) -> DemoT:  # type: ignore[override]
        if not -self._count <= index < self._count:
            raise IndexError(f"demo index {index} out of range for {self._count} demos")
        index %= self._count
        name = _demo_name(index)
        with _damage_reported(self.path):
            return _load_checked(self.path, self._file()[f"data/{name}"], name, self.demo_type)

    def __iter__(self) -> Iterator[DemoT]:
        for index in range(self._count):
            yield self[index]

    def read_fields(self, index: int, names: Sequence[str]) -> dict[str, NDArray[Any]]:
        """Read some arrays of demo ``index`` without checking its checksum (fast path for loaders).

        Args:
            index: demo index.
            names: array fields of the kind (for example ``("virtual_image", "trajectory")``).

        Returns:
            name -> array as stored.
        """
        unknown = [n for n in names if n not in self.demo_type.array_fields]
        if unknown:
            raise LearningInputError(
                f"names: unknown fields {unknown}; available: {', '.join(self.demo_type.array_fields)}."
            )
        name = _demo_name(index)
        try:
            group = self._file()[f"data/{name}"]
            return {n: group[n][()] for n in names}
        except _READ_ERRORS as exc:
            raise DatasetError(
                f"{self.path}: demo {name!r} cannot be read ({exc}); the file is corrupt."
            ) from exc

    def attribute(self, index: int, name: str) -> Any:
        """Attribute ``name`` of demo ``index`` as stored (for example ``"marker_size_px"``), unchecked."""
        demo = _demo_name(index)
        try:
            return self._file()[f"data/{demo}"].attrs[name]
        except (OSError, KeyError) as exc:
            raise DatasetError(
                f"{self.path}: demo {demo!r} has no readable attribute {name!r} ({exc})."
            ) from exc

    def close(self) -> None:
        """Close the file handle of this process (it reopens on the next read)."""
        if self._handle is not None and self._pid == os.getpid():
            self._handle.close()
        self._handle = None

    def __enter__(self) -> DemoDataset[DemoT]:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_handle"] = None
        state["_pid"] = -1
        return state


# --------------------------------------------------------------------------- merge


class MergeReport(NamedTuple):
    """What :func:`merge_datasets` wrote.

    Attributes:
        path: the merged set.
        num_demos: demos in it.
        duplicates: demos of the sources left out because an earlier one had their checksum.
        resumed_from: demos already in the file when the merge started (0 for a new file).
        split: its train/test split: each demo in its source's.
        filtered: demos of the sources left out by the task filters.
    """

    path: Path
    num_demos: int
    duplicates: int
    resumed_from: int
    split: DemoSplit
    filtered: int = 0


def merge_datasets(
    out: str | os.PathLike[str],
    sources: Sequence[str | os.PathLike[str]],
    demo_type: type[DemoT],
    *,
    tasks: Sequence[Sequence[str] | None] | None = None,
    batch_size: int = 100,
    progress: bool = False,
) -> MergeReport:
    """Write the demos of finalised ``sources``, in order, to one set, each distinct demo once.

    This is DAgger's aggregation (Ross et al. 2011): the data of every round is kept, not
    replaced. A demo whose checksum an earlier one has is left out, so the fresh demos that
    rounds of one seed share appear once. A demo keeps its train or test split in the first
    source that holds it; sources of one seed and count (DAgger's rounds) are split alike,
    so then no test demo of any source lands in the train split. The merged set's settings
    record each source's file name, checksum, seed, demo count and settings; its seed is the
    first source's. An interrupted merge resumes when run again with the same sources and ``out``.

    Args:
        out: the merged HDF5 file; not one of the sources.
        sources: two or more finalised sets of the kind ``demo_type``.
        demo_type: :class:`WipeDemo` or :class:`SweepDemo`.
        tasks: for wipe sets, one entry per source: the tasks (``"wipe-marker"``,
            ``"wipe-lentils"``) whose demos it gives, or None for all of them (the default
            for every source). A round whose marker teacher changed can give only its
            lentil demos this way. The merged settings record each filter.
        batch_size: demos per atomic batch (each batch copies the file once).
        progress: show a tqdm bar.

    Raises:
        DatasetError: fewer than two sources, ``out`` among them, a source of another kind,
            an unfinalised or corrupt source, no demo left after the task filters, or ``out``
            holding another merge.
        LearningInputError: ``tasks`` not one entry per source, an unknown task, or a task
            filter on sweep sets.
    """
    out = Path(out)
    paths = [Path(p) for p in sources]
    if len(paths) < 2:
        raise DatasetError(f"merge: expected two or more source sets, got {len(paths)}.")
    if batch_size < 1:
        raise LearningInputError(f"batch_size: expected at least 1, got {batch_size}.")
    keep = _task_filters(paths, tasks, demo_type)
    if out.exists() and any(p.exists() and p.samefile(out) for p in paths):
        raise DatasetError(f"{out}: is one of the sources; write the merged set to another file.")
    sets = [DemoDataset(p, demo_type, verify=False) for p in paths]
    try:
        records: list[dict[str, Any]] = []
        for path, dataset, wanted in zip(paths, sets, keep, strict=True):
            if dataset._split is None:
                raise DatasetError(
                    f"{path}: has no train/test split yet; finish it (re-run `tableclean generate` on "
                    "it) before merging."
                )
            record = {
                "file": path.name,
                "checksum": dataset.checksum,
                "seed": dataset.seed,
                "num_demos": len(dataset),
                "settings": dataset.settings,
            }
            if wanted is not None:
                record["tasks"] = sorted(wanted)
            records.append(record)
        picked: list[tuple[int, int, bool]] = []  # (source, index, in test)
        seen: set[str] = set()
        left_out = 0
        for s, (dataset, wanted) in enumerate(zip(sets, keep, strict=True)):
            test = set(dataset.split("test").tolist())
            demo_tasks = dataset.tasks() if wanted is not None else []
            for i, checksum in enumerate(dataset._checksums):
                if wanted is not None and demo_tasks[i] not in wanted:
                    left_out += 1
                elif checksum not in seen:
                    seen.add(checksum)
                    picked.append((s, i, i in test))
        total = sum(len(d) for d in sets)
        if not picked:
            raise DatasetError(
                f"merge: no demo is left of the {total} in the sources after the task filters; "
                f"nothing was written to {out}. Keep a task the sources hold."
            )
        with DatasetWriter(out, demo_type, settings={"merged": records}, seed=sets[0].seed) as writer:
            start = writer.existing_count()
            if start > len(picked):
                raise DatasetError(f"{out}: holds {start} demos, more than the merge's {len(picked)}.")
            with tqdm(
                total=len(picked), initial=start, desc="merge", unit="demo", disable=not progress
            ) as bar:
                for first in range(start, len(picked), batch_size):
                    batch = [sets[s][i] for s, i, _ in picked[first : first + batch_size]]
                    writer.append_batch(batch)
                    bar.update(len(batch))
            test_indices = [k for k, (_, _, in_test) in enumerate(picked) if in_test]
            train_indices = [k for k, (_, _, in_test) in enumerate(picked) if not in_test]
            split = writer.finalise(
                DemoSplit(np.array(train_indices, dtype=np.int64), np.array(test_indices, dtype=np.int64))
            )
    finally:
        for dataset in sets:
            dataset.close()
    return MergeReport(out, len(picked), total - left_out - len(picked), start, split, left_out)


def _task_filters(
    paths: Sequence[Path], tasks: Sequence[Sequence[str] | None] | None, demo_type: type[Demo]
) -> list[frozenset[str] | None]:
    """The checked per-source task filters of :func:`merge_datasets` (None: every demo)."""
    if tasks is None:
        return [None] * len(paths)
    if len(tasks) != len(paths):
        raise LearningInputError(f"tasks: expected one entry per source ({len(paths)}), got {len(tasks)}.")
    filters: list[frozenset[str] | None] = []
    for path, wanted in zip(paths, tasks, strict=True):
        if wanted is None:
            filters.append(None)
            continue
        if demo_type is not WipeDemo:
            raise LearningInputError(f"{path}: a task filter is for wipe sets; sweep demos have no task.")
        unknown = sorted(set(wanted) - set(WIPE_TASKS))
        if unknown or not wanted:
            raise LearningInputError(
                f"{path}: tasks to keep must be some of {', '.join(WIPE_TASKS)}; got {list(wanted)}."
            )
        filters.append(frozenset(wanted))
    return filters


# --------------------------------------------------------------------------- torch view


class WipeSample(NamedTuple):
    """One training sample of a wipe set (``default_collate`` stacks the fields).

    Attributes:
        image: (3, 240, 320) float32 RGB virtual image in [0, 1].
        trajectory: (200, 2) float32 hand path (x, y) [m].
        augmented_index: int64 scalar, ``demo * factor + variant`` (the demo index without augmenter).
    """

    image: torch.Tensor
    trajectory: torch.Tensor
    augmented_index: torch.Tensor


class SweepSample(NamedTuple):
    """One training sample of a sweep set.

    Attributes:
        image: (3, 200, 200) float32 RGB image in [0, 1] (paper 2 rescales to [-1, 1) in the model).
        clock: (480,) float32 DMP clock s.
        forcing_terms: (480, 3) float32 forcing terms of x, y, yaw.
        task_parameters: (k,) float32 task parameters.
        object_px: (2,) float32 object centre (column, row) [px]: the label of pretraining stage 1.
        augmented_index: int64 scalar, ``demo * factor + variant``.
    """

    image: torch.Tensor
    clock: torch.Tensor
    forcing_terms: torch.Tensor
    task_parameters: torch.Tensor
    object_px: torch.Tensor
    augmented_index: torch.Tensor


class WipeAugmenterLike(Protocol):
    """What :class:`WipeTorchDataset` needs of an augmenter (see ``augmentation.WipeAugmenter``)."""

    @property
    def factor(self) -> int:
        """Variants per demo; variant 0 is the original."""
        ...

    def augment_arrays(
        self, image: ByteImage, trajectory: FloatArray, index: int, epoch: int
    ) -> tuple[ByteImage, FloatArray]:
        """Image (240, 320, 3) uint8 and trajectory (200, 2) [m] of augmented ``index``."""
        ...


class SweepAugmenterLike(Protocol):
    """What :class:`SweepTorchDataset` needs of an augmenter (see ``augmentation.SweepAugmenter``)."""

    @property
    def factor(self) -> int:
        """Variants per demo; variant 0 is the original."""
        ...

    def augment_arrays(
        self, image: ByteImage, object_px: FloatArray, marker_size_px: float, index: int, epoch: int
    ) -> tuple[ByteImage, FloatArray]:
        """Image (200, 200, 3) uint8 and object centre (2,) [px] of augmented ``index``."""
        ...


SampleT = TypeVar("SampleT", WipeSample, SweepSample)


def _image_tensor(image: ByteImage) -> torch.Tensor:
    # In numpy: on a busy CPU, torch's threaded elementwise ops cost ~50x more on one small image.
    chw = np.ascontiguousarray(image.transpose(2, 0, 1), dtype=np.float32)
    chw /= np.float32(255.0)
    return torch.from_numpy(chw)


@dataclass
class _TorchDemoView(Dataset[SampleT], Generic[DemoT, SampleT], abc.ABC):
    """A torch ``Dataset`` over one split of a set, optionally augmented on the fly.

    Sample ``k`` is demo ``split[k // factor]``, variant ``k % factor`` (factor 1 without an
    augmenter). The augmenter sees the augmented index ``demo * factor + variant`` over the whole
    file, so a demo's variants do not change with the split. Call :meth:`set_epoch` at each epoch
    (as with ``DistributedSampler``) for fresh variants. The demos were checksummed when
    ``dataset`` opened; reads here take the fast path.

    Args:
        dataset: an open set.
        split: ``"train"``, ``"test"`` or ``"all"``.
        epoch: the epoch the augmenter is keyed on.
        cache: keep the split's arrays in memory after the first read (the wipe virtual images
            of 659 demos take 152 MB).
    """

    dataset: DemoDataset[DemoT]
    split: SplitName = "train"
    epoch: int = 0
    cache: bool = False
    fields: ClassVar[tuple[str, ...]] = ()
    _indices: NDArray[np.int64] = field(init=False, repr=False)
    _memory: dict[int, dict[str, NDArray[Any]]] = field(init=False, repr=False, default_factory=dict)

    def __post_init__(self) -> None:
        self._indices = self.dataset.split(self.split)
        _check_seed("epoch", self.epoch)

    @property
    @abc.abstractmethod
    def factor(self) -> int:
        """Variants per demo."""

    def set_epoch(self, epoch: int) -> None:
        """Key the augmentation on ``epoch`` (non-negative)."""
        self.epoch = _check_seed("epoch", epoch)

    @property
    def demo_indices(self) -> NDArray[np.int64]:
        """(n,) demo indices of the split."""
        return self._indices

    def __len__(self) -> int:
        return int(self._indices.size) * self.factor

    def _arrays(self, demo: int) -> dict[str, NDArray[Any]]:
        if demo in self._memory:
            return self._memory[demo]
        arrays = self.dataset.read_fields(demo, self.fields)
        if self.cache:
            self._memory[demo] = arrays
        return arrays

    def __getitem__(self, k: int) -> SampleT:
        if not 0 <= k < len(self):
            raise IndexError(f"sample {k} out of range for {len(self)} samples")
        demo = int(self._indices[k // self.factor])
        return self._sample(self._arrays(demo), demo * self.factor + k % self.factor)

    @abc.abstractmethod
    def _sample(self, arrays: dict[str, NDArray[Any]], index: int) -> SampleT:
        """Build the sample of augmented index ``index`` from the demo's arrays."""


@dataclass
class WipeTorchDataset(_TorchDemoView[WipeDemo, WipeSample]):
    """Torch view of a wipe set: :class:`WipeSample` items (paper 1's image -> trajectory pairs).

    Args:
        augmenter: an ``augmentation.WipeAugmenter``, or None for the demos as stored.
    """

    augmenter: WipeAugmenterLike | None = None
    fields: ClassVar[tuple[str, ...]] = ("virtual_image", "trajectory")

    @property
    def factor(self) -> int:
        """Variants per demo (1 without augmenter)."""
        return 1 if self.augmenter is None else self.augmenter.factor

    def _sample(self, arrays: dict[str, NDArray[Any]], index: int) -> WipeSample:
        image, trajectory = arrays["virtual_image"], arrays["trajectory"]
        if self.augmenter is not None:
            image, trajectory = self.augmenter.augment_arrays(image, trajectory, index, self.epoch)
        return WipeSample(
            _image_tensor(image), torch.from_numpy(trajectory.astype(np.float32)), torch.tensor(index)
        )


@dataclass
class SweepTorchDataset(_TorchDemoView[SweepDemo, SweepSample]):
    """Torch view of a sweep set: :class:`SweepSample` items (paper 2's image, clock -> forcing terms).

    Args:
        augmenter: an ``augmentation.SweepAugmenter``, or None for the demos as stored.
    """

    augmenter: SweepAugmenterLike | None = None
    fields: ClassVar[tuple[str, ...]] = ("image", "clock", "forcing_terms", "task_parameters", "object_px")
    _sizes: dict[int, float] = field(init=False, repr=False, default_factory=dict)

    @property
    def factor(self) -> int:
        """Variants per demo (1 without augmenter)."""
        return 1 if self.augmenter is None else self.augmenter.factor

    def _sample(self, arrays: dict[str, NDArray[Any]], index: int) -> SweepSample:
        image, object_px = arrays["image"], arrays["object_px"]
        if self.augmenter is not None:
            demo = index // self.factor
            if demo not in self._sizes:
                self._sizes[demo] = float(self.dataset.attribute(demo, "marker_size_px"))
            image, object_px = self.augmenter.augment_arrays(
                image, object_px, self._sizes[demo], index, self.epoch
            )
        return SweepSample(
            _image_tensor(image),
            torch.from_numpy(arrays["clock"].astype(np.float32)),
            torch.from_numpy(arrays["forcing_terms"].astype(np.float32)),
            torch.from_numpy(arrays["task_parameters"].astype(np.float32)),
            torch.from_numpy(np.asarray(object_px, dtype=np.float32)),
            torch.tensor(index),
        )
