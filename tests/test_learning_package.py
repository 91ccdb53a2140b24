"""The learning subpackage: its exports, and that it stays pure maths and torch."""

from __future__ import annotations

import subprocess
import sys

import tableclean.learning as learning


def test_every_exported_name_resolves() -> None:
    assert learning.__all__
    for name in learning.__all__:
        assert getattr(learning, name) is not None


def test_importing_learning_pulls_in_nothing_robot_specific() -> None:
    code = (
        "import sys, tableclean.learning; "
        "print(sorted(m for m in sys.modules if m.split('.')[:2] in "
        "[['tableclean', p] for p in ('robots', 'vision', 'control', 'sim')] or m in ('placo', 'pinocchio')))"
    )
    run = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    )
    assert run.stdout.strip() == "[]"
