"""All exceptions of tableclean, under one base class.

Every message says what was expected, what was got, and what to do.
"""

from __future__ import annotations


class TableCleanError(Exception):
    """Base class of every error raised by tableclean."""


class UnknownRobotError(TableCleanError, KeyError):
    """A robot name that tableclean has no model for."""

    def __str__(self) -> str:  # KeyError quotes its message; keep it readable.
        return str(self.args[0]) if self.args else ""


class UnknownArmError(TableCleanError, ValueError):
    """An arm name other than ``right`` or ``left``."""


class UnknownFrameError(TableCleanError, KeyError):
    """A frame or joint name that the model does not have."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


class JointValueError(TableCleanError, ValueError):
    """Joint values of the wrong length, not finite, or outside the limits."""


class RobotModelError(TableCleanError):
    """A robot description (URDF) that cannot be loaded or edited."""


class PlacementError(TableCleanError):
    """An inverse-kinematics solve that did not reach its target."""
