"""The distribution installs one import package, ``tableclean``, with its subpackages."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]
DOMAIN_FOLDERS = ("robots", "vision", "learning", "control", "sim")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(out),
            str(ROOT),
        ],
        check=True,
        timeout=300,
        env={**os.environ, "PIP_NO_INDEX": "1"},
    )
    (path,) = out.glob("tableclean-*.whl")
    return path


def test_wheel_holds_only_the_tableclean_package(wheel: Path) -> None:
    names = zipfile.ZipFile(wheel).namelist()
    top = {n.split("/")[0] for n in names if not n.startswith("tableclean-")}
    assert top == {"tableclean"}
    for folder in DOMAIN_FOLDERS:
        assert f"tableclean/{folder}/__init__.py" in names
    assert "tableclean/py.typed" in names
    assert "tableclean/robots/kuka_lwr4.urdf" in names


def test_plain_install_imports_from_the_installed_copy(wheel: Path, tmp_path: Path) -> None:
    target = tmp_path / "site"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--no-deps",
            "-q",
            "--target",
            str(target),
            str(wheel),
        ],
        check=True,
        timeout=300,
    )
    code = "import tableclean.robots as r; print(r.__file__); print(r.KukaLwrModel().nq)"
    run = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": str(target)},
        timeout=120,
    )
    assert run.returncode == 0, run.stderr
    file, nq = run.stdout.split()
    assert file.startswith(str(target)) and nq == "7"


def test_installed_environment_has_no_top_level_domain_modules(tmp_path: Path) -> None:
    # run from an empty folder so that the repository root is not on sys.path
    code = (
        "import importlib.util as u\n"
        f"print([m for m in {DOMAIN_FOLDERS!r} if u.find_spec(m) is not None])\n"
        f"print([m for m in {DOMAIN_FOLDERS!r} if u.find_spec('tableclean.' + m) is None])"
    )
    run = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, timeout=120
    )
    assert run.returncode == 0, run.stderr
    assert run.stdout.split("\n")[:2] == ["[]", "[]"]
