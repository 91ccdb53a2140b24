"""Atomic file writes: a reader sees the old file or the new one, never half of one."""

from __future__ import annotations

import io
import os
import tempfile
from pathlib import Path
from typing import Any

from tableclean.errors import OutputPathError


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder and ``os.replace``."""
    write_bytes_atomic(path, text.encode("utf-8"))


def write_bytes_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically: a reader sees the old file or the new one, never half."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:  # name the file asked for, not the temporary one
        blocker = next((p for p in path.parents if p.exists()), None)
        why = (
            f"{blocker} is a file, not a folder"
            if blocker is not None and not blocker.is_dir()
            else exc.strerror or str(exc)
        )
        raise OutputPathError(
            f"cannot write {path}: {why}; check the path and its permissions, or give another"
        ) from exc
    try:
        # mkstemp makes the file private (0600); give it the mode a plain open() would
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def check_output_folder(path: Path | str, option: str = "--out") -> Path:
    """Check, before a long run, that ``path`` is or can be made a folder this process writes in.

    Nothing is left behind: the nearest existing folder on the way must take a file (one is
    made there and removed at once, which also finds read-only file systems and folders that
    refuse files even to root), and no file may stand where a folder is needed.

    Returns:
        ``path`` as a Path.

    Raises:
        OutputPathError: what is in the way, and the option it came from.
    """
    folder = Path(path)
    existing = folder
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        where = "is" if existing == folder else f"would be a folder under {existing}, which is"
        raise OutputPathError(f"{option} {folder} {where} a file; give a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise OutputPathError(f"{option} {folder}: no permission to write in {existing}; give another folder")
    try:
        with tempfile.TemporaryFile(dir=existing):
            pass
    except OSError as exc:
        raise OutputPathError(
            f"{option} {folder}: cannot write in {existing} ({exc.strerror or exc}); give another folder"
        ) from exc
    return folder


def check_output_file(path: Path | str, option: str) -> Path:
    """Check, before a long run, that the file ``path`` can be written: not a folder, and its
    folder :func:`check_output_folder`'s.

    Raises:
        OutputPathError: what is in the way, and the option it came from.
    """
    file = Path(path)
    if file.is_dir():
        raise OutputPathError(f"{option} {file} is a folder; give a file name")
    check_output_folder(file.parent, f"{option} {file}: its folder")
    return file


def write_figure_atomic(figure: Any, path: Path, dpi: float | None = None) -> Path:
    """Save a matplotlib figure as PNG at ``path`` atomically (:func:`write_bytes_atomic`) and close it.

    The PNG is cut to what the figure draws (``bbox_inches="tight"``): legends placed outside
    the axes are kept whole, and the blank margins go.
    """
    from matplotlib import pyplot as plt

    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=dpi, bbox_inches="tight", pad_inches=0.1)
    plt.close(figure)
    write_bytes_atomic(path, buffer.getvalue())
    return path
