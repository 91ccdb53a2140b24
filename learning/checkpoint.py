"""Training checkpoints on disk: atomic writes, safe reads, and the refusal of mismatches.

A checkpoint is one ``torch.save`` file of plain types (``dict``, ``list``, ``str``, ``int``,
``float``, ``bool``, ``None`` and tensors), so it loads with ``torch.load(weights_only=True)``,
which never runs pickled code. Its keys:

::

    format            "tableclean.checkpoint"
    version           CHECKPOINT_VERSION (int)
    planner           "gmm" | "ddmp"
    planner_config    JSON text of the planner's architecture config
    train_config      JSON text of the training config (resume compares it, see train.py)
    dataset           {"kind", "schema_version", "checksum", "path"} of the training set
    epoch             epochs completed (int)
    model             the network's state_dict (weights and buffers)
    optimiser         the optimiser's state_dict (of the current stage for the D-DMP)
    rng               {"torch": ByteTensor of torch.get_rng_state()}
    history           list of per-epoch metric dicts (str -> float)
    input_support     GMM only, optional: (240, 320) bool tensor, the pixels the planner is
                      shown (``gmm_planner.input_support``); older checkpoints have none

:func:`write_checkpoint` writes to a temporary file beside the target, flushes and
fsyncs it, and renames it over the target with ``os.replace`` (atomic on POSIX), then
fsyncs the folder. A SIGKILL or power cut at any moment leaves either the previous
checkpoint or the new one, never a torn file.
"""

from __future__ import annotations

import os
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

from tableclean.errors import CheckpointError

#: Value of ``format``: marks a file as a tableclean checkpoint.
CHECKPOINT_FORMAT = "tableclean.checkpoint"
#: Version of the layout in the module docstring; readers refuse any other.
CHECKPOINT_VERSION = 1


def write_checkpoint(path: str | os.PathLike[str], payload: Mapping[str, Any]) -> Path:
    """Write ``payload`` to ``path`` atomically (temporary file, fsync, ``os.replace``).

    Args:
        path: the checkpoint file; its folder is created if missing.
        payload: the keys of the module docstring (``format`` and ``version`` are added).

    Returns:
        The path written.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    temporary = target.parent / f".{target.name}.tmp-{os.getpid()}"
    data = {**payload, "format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION}
    try:
        with open(temporary, "wb") as handle:
            torch.save(data, handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(temporary, target)
    except BaseException:
        temporary.unlink(missing_ok=True)  # a failed write leaves the old checkpoint, nothing else
        raise
    folder = os.open(target.parent, os.O_RDONLY)
    try:
        os.fsync(folder)
    finally:
        os.close(folder)
    return target


def read_checkpoint(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a checkpoint with ``torch.load(weights_only=True)`` onto the CPU and check its header.

    Args:
        path: the checkpoint file.

    Returns:
        The payload (see the module docstring).

    Raises:
        CheckpointError: the file is missing, truncated or corrupt, holds other than plain
            types, or is not a tableclean checkpoint of this version.
    """
    source = Path(path)
    if source.is_dir():
        hint = (
            " (a training run's folder holds checkpoint.pt)" if (source / "checkpoint.pt").is_file() else ""
        )
        raise CheckpointError(f"{source}: a folder, not a checkpoint; give the .pt file{hint}.")
    if not source.is_file():
        raise CheckpointError(f"{source}: no such checkpoint; train one with `tableclean train`.")
    # torch.save writes a zip archive; anything else (text, JSON, a legacy pickle) is refused
    # before torch's unpickler, which fails on such bytes with whatever error it meets
    if not zipfile.is_zipfile(source):
        raise CheckpointError(
            f"{source}: not a checkpoint (not the zip archive torch.save writes); it is truncated, "
            "corrupt or another kind of file. Retrain or restore it."
        )
    try:
        payload = torch.load(source, map_location="cpu", weights_only=True)
    except Exception as exc:  # a damaged archive fails in torch's reader with many error types
        raise CheckpointError(
            f"{source}: cannot be read as a checkpoint ({type(exc).__name__}: {str(exc)[:200]}); "
            "it is truncated, corrupt or not a tableclean checkpoint. Retrain or restore it."
        ) from exc
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{source}: not a tableclean checkpoint (no format {CHECKPOINT_FORMAT!r}).")
    if payload.get("version") != CHECKPOINT_VERSION:
        raise CheckpointError(
            f"{source}: checkpoint version {payload.get('version')!r}, this tableclean reads "
            f"{CHECKPOINT_VERSION}; retrain with this version."
        )
    return payload
