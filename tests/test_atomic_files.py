"""Atomic writes: the old file or the new one, never half, and no temporary file left."""

from __future__ import annotations

from pathlib import Path

import pytest

from tableclean.errors import OutputPathError
from tableclean.vision.atomic_files import check_output_file, write_bytes_atomic, write_text_atomic


def test_write_replaces_the_file_and_leaves_no_temporary(tmp_path: Path) -> None:
    path = tmp_path / "sub" / "a.json"
    write_text_atomic(path, "old")
    write_text_atomic(path, "new")
    assert path.read_text() == "new"
    assert [p.name for p in path.parent.iterdir()] == ["a.json"]


def test_a_failed_write_keeps_the_old_file(tmp_path: Path) -> None:
    path = tmp_path / "a.bin"
    write_bytes_atomic(path, b"old")
    with pytest.raises(TypeError):
        write_bytes_atomic(path, "not bytes")  # type: ignore[arg-type]
    assert path.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["a.bin"]


def test_written_files_get_the_usual_permissions(tmp_path: Path) -> None:
    path = tmp_path / "a.txt"
    write_text_atomic(path, "x")
    plain = tmp_path / "b.txt"
    plain.write_text("x")
    assert path.stat().st_mode == plain.stat().st_mode


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux /proc")
def test_a_folder_that_refuses_files_even_to_root_is_refused_before_the_run() -> None:
    # /proc takes no new files whatever the permission bits say (os.access passes for root)
    # root passes os.access and meets the probe file; another user meets os.access first
    with pytest.raises(
        OutputPathError,
        match=r"--html /proc/x.html: its folder /proc: (cannot|no permission to) write in /proc",
    ):
        check_output_file("/proc/x.html", "--html")
    with pytest.raises(OutputPathError, match=r"^cannot write /proc/x.html: ") as caught:
        write_bytes_atomic(Path("/proc/x.html"), b"x")
    assert ".tmp" not in str(caught.value)  # the path asked for, not the temporary file
