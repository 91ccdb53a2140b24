"""Edits of URDF text: lock joints, add joints and frames, set limits, resolve meshes.

placo builds its model from a URDF path or text and cannot take a modified
``pinocchio.Model``, so every change to a robot (eye joints, tool frames, locked
joints, real velocity limits) is made here, on the URDF text, and both pinocchio
and placo load the result.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from tableclean.errors import RobotModelError, UnknownFrameError

FloatArray = NDArray[np.float64]


def rpy_to_matrix(rpy: FloatArray) -> FloatArray:
    """Rotation matrix of URDF roll-pitch-yaw angles, R = Rz(yaw) Ry(pitch) Rx(roll).

    Args:
        rpy: (3,) roll, pitch, yaw [rad].

    Returns:
        (3, 3) rotation matrix.
    """
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def matrix_to_rpy(R: FloatArray) -> FloatArray:
    """URDF roll-pitch-yaw angles of a rotation matrix (inverse of :func:`rpy_to_matrix`).

    Args:
        R: (3, 3) rotation matrix.

    Returns:
        (3,) roll, pitch, yaw [rad]; at pitch = ±pi/2 the roll is set to 0.
    """
    sp = -float(np.clip(R[2, 0], -1.0, 1.0))
    pitch = np.arcsin(sp)
    if abs(sp) < 1.0 - 1e-12:
        roll = np.arctan2(R[2, 1], R[2, 2])
        yaw = np.arctan2(R[1, 0], R[0, 0])
    else:  # gimbal lock: only roll - yaw (or roll + yaw) is defined
        roll = 0.0
        yaw = np.arctan2(-R[0, 1], R[1, 1])
    return np.array([roll, pitch, yaw])


def axis_angle_matrix(axis: Sequence[float] | FloatArray, angle: float) -> FloatArray:
    """Rotation of ``angle`` [rad] about the unit ``axis`` (3,), by Rodrigues' formula."""
    x, y, z = map(float, axis)
    norm = math.sqrt(x * x + y * y + z * z)
    x, y, z = x / norm, y / norm, z / norm
    c, s = math.cos(angle), math.sin(angle)
    t = 1.0 - c
    return np.array(
        [
            [c + t * x * x, t * x * y - s * z, t * x * z + s * y],
            [t * x * y + s * z, c + t * y * y, t * y * z - s * x],
            [t * x * z - s * y, t * y * z + s * x, c + t * z * z],
        ]
    )


def make_transform(R: FloatArray, p: FloatArray) -> FloatArray:
    """Homogeneous (4, 4) transform of a rotation (3, 3) and a translation (3,) [m]."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def _fmt(values: FloatArray) -> str:
    return " ".join(repr(float(v)) for v in values)


class UrdfEditor:
    """A URDF document that can be edited and written back as text.

    Args:
        urdf_text: the URDF XML.
        source: where the text came from, for error messages.
    """

    def __init__(self, urdf_text: str, source: str = "<text>") -> None:
        try:
            self._root = ET.fromstring(urdf_text)
        except ET.ParseError as exc:
            raise RobotModelError(f"{source} is not valid URDF XML: {exc}") from exc
        if self._root.tag != "robot":
            raise RobotModelError(f"{source}: expected a <robot> root element, got <{self._root.tag}>")
        self.source = source

    @classmethod
    def from_file(cls, path: Path) -> UrdfEditor:
        """Read a URDF file."""
        try:
            text = Path(path).read_text()
        except OSError as exc:
            raise RobotModelError(f"cannot read URDF {path}: {exc}") from exc
        return cls(text, source=str(path))

    def to_string(self) -> str:
        """The edited URDF as XML text."""
        return ET.tostring(self._root, encoding="unicode")

    # --- queries -------------------------------------------------------------

    def joint_names(self, types: tuple[str, ...] = ("revolute", "continuous", "prismatic")) -> list[str]:
        """Names of the joints of the given types, in document order."""
        return [j.get("name", "") for j in self._root.findall("joint") if j.get("type") in types]

    def link_names(self) -> list[str]:
        """Names of all links, in document order."""
        return [link.get("name", "") for link in self._root.findall("link")]

    def joint(self, name: str) -> ET.Element:
        """The <joint> element called ``name``."""
        for j in self._root.findall("joint"):
            if j.get("name") == name:
                return j
        raise UnknownFrameError(
            f"{self.source} has no joint {name!r}. Available joints: {', '.join(self.joint_names())}"
        )

    def joint_origin(self, name: str) -> FloatArray:
        """(4, 4) transform parent link -> joint frame at zero joint value."""
        origin = self.joint(name).find("origin")
        xyz = np.zeros(3)
        rpy = np.zeros(3)
        if origin is not None:
            xyz = np.array([float(v) for v in origin.get("xyz", "0 0 0").split()])
            rpy = np.array([float(v) for v in origin.get("rpy", "0 0 0").split()])
        return make_transform(rpy_to_matrix(rpy), xyz)

    def joint_axis(self, name: str) -> FloatArray:
        """(3,) joint axis in the joint frame (URDF default: x)."""
        axis = self.joint(name).find("axis")
        if axis is None:
            return np.array([1.0, 0.0, 0.0])
        return np.array([float(v) for v in axis.get("xyz", "1 0 0").split()])

    def joint_limits(self, name: str) -> tuple[float, float, float, float]:
        """(lower [rad], upper [rad], velocity [rad/s], effort [N m]) of a joint."""
        limit = self.joint(name).find("limit")
        if limit is None:
            raise RobotModelError(f"{self.source}: joint {name!r} has no <limit> element")
        return (
            float(limit.get("lower", "0")),
            float(limit.get("upper", "0")),
            float(limit.get("velocity", "0")),
            float(limit.get("effort", "0")),
        )

    # --- edits -----------------------------------------------------------------

    def lock_joint(self, name: str, value: float) -> None:
        """Turn a revolute joint into a fixed one at ``value`` [rad].

        The fixed origin becomes origin * Rot(axis, value), so every frame below
        the joint keeps the pose it had at that joint value.
        """
        joint = self.joint(name)
        if joint.get("type") not in ("revolute", "continuous"):
            raise RobotModelError(
                f"{self.source}: only revolute joints can be locked, {name!r} is {joint.get('type')}"
            )
        T = self.joint_origin(name)
        T[:3, :3] = T[:3, :3] @ axis_angle_matrix(self.joint_axis(name), value)
        joint.set("type", "fixed")
        for tag in ("axis", "limit", "dynamics", "safety_controller", "calibration"):
            for element in joint.findall(tag):
                joint.remove(element)
        self._set_origin(joint, T)

    def lock_joints(self, values: Mapping[str, float]) -> None:
        """Lock every joint of ``values`` (name -> [rad]) with :meth:`lock_joint`."""
        for name, value in values.items():
            self.lock_joint(name, value)

    def set_limits(
        self,
        name: str,
        *,
        lower: float | None = None,
        upper: float | None = None,
        velocity: float | None = None,
        effort: float | None = None,
    ) -> None:
        """Overwrite some of a joint's limits ([rad], [rad/s], [N m])."""
        joint = self.joint(name)
        limit = joint.find("limit")
        if limit is None:
            limit = ET.SubElement(joint, "limit")
        for key, value in (
            ("lower", lower),
            ("upper", upper),
            ("velocity", velocity),
            ("effort", effort),
        ):
            if value is not None:
                limit.set(key, repr(float(value)))

    def add_link(self, name: str) -> None:
        """Add an empty (massless) link; pinocchio and placo see it as a frame."""
        if name in self.link_names():
            raise RobotModelError(f"{self.source} already has a link {name!r}")
        ET.SubElement(self._root, "link", {"name": name})

    def add_joint(
        self,
        name: str,
        parent: str,
        child: str,
        T_parent_joint: FloatArray,
        *,
        joint_type: str = "fixed",
        axis: FloatArray | None = None,
        limits: tuple[float, float, float, float] | None = None,
    ) -> None:
        """Add a joint (and its child link) under ``parent``.

        Args:
            name: joint name.
            parent: existing parent link.
            child: new child link; it is created here.
            T_parent_joint: (4, 4) joint origin in the parent link frame.
            joint_type: ``fixed`` or ``revolute``.
            axis: (3,) rotation axis in the joint frame, for a revolute joint.
            limits: (lower [rad], upper [rad], velocity [rad/s], effort [N m]).
        """
        if parent not in self.link_names():
            raise UnknownFrameError(
                f"{self.source} has no link {parent!r}. Available links: {', '.join(self.link_names())}"
            )
        if name in self.joint_names(("revolute", "continuous", "prismatic", "fixed")):
            raise RobotModelError(f"{self.source} already has a joint {name!r}")
        self.add_link(child)
        joint = ET.SubElement(self._root, "joint", {"name": name, "type": joint_type})
        ET.SubElement(joint, "parent", {"link": parent})
        ET.SubElement(joint, "child", {"link": child})
        self._set_origin(joint, T_parent_joint)
        if joint_type == "revolute":
            if axis is None or limits is None:
                raise RobotModelError(f"revolute joint {name!r} needs an axis and limits")
            ET.SubElement(joint, "axis", {"xyz": _fmt(axis)})
            lower, upper, velocity, effort = limits
            ET.SubElement(
                joint,
                "limit",
                {
                    "lower": repr(lower),
                    "upper": repr(upper),
                    "velocity": repr(velocity),
                    "effort": repr(effort),
                },
            )

    def snap_origin_angles(self, step: float = np.pi / 12, tolerance: float = 1e-5) -> int:
        """Snap joint-origin rpy angles that are rounded multiples of ``step`` [rad].

        URDFs exported from DH tables print pi/2 as 1.5708 and pi as 3.14159, a
        2-4e-6 rad error that differs between mirrored chains. Every rpy value
        within ``tolerance`` [rad] of a multiple of ``step`` is replaced by it.

        Returns:
            how many values changed.
        """
        changed = 0
        for origin in self._root.iter("origin"):
            if "rpy" not in origin.attrib:
                continue
            rpy = np.array([float(v) for v in origin.get("rpy", "0 0 0").split()])
            snapped = np.round(rpy / step) * step
            close = np.abs(rpy - snapped) < tolerance
            changed += int(np.count_nonzero(close & (rpy != snapped)))
            origin.set("rpy", _fmt(np.where(close, snapped, rpy)))
        return changed

    def resolve_package_uris(self, package_dirs: Mapping[str, Path]) -> None:
        """Replace ``package://NAME/...`` mesh paths by absolute file paths.

        Args:
            package_dirs: package name -> folder that holds that package's files.
        """
        for mesh in self._root.iter("mesh"):
            filename = mesh.get("filename", "")
            if not filename.startswith("package://"):
                continue
            package, _, rest = filename[len("package://") :].partition("/")
            if package not in package_dirs:
                raise RobotModelError(
                    f"{self.source}: mesh {filename!r} is in package {package!r}; "
                    f"known packages: {', '.join(package_dirs)}"
                )
            mesh.set("filename", str(Path(package_dirs[package]) / rest))

    @staticmethod
    def _set_origin(joint: ET.Element, T: FloatArray) -> None:
        origin = joint.find("origin")
        if origin is None:
            origin = ET.Element("origin")
            joint.insert(2, origin)
        origin.set("xyz", _fmt(T[:3, 3]))
        origin.set("rpy", _fmt(matrix_to_rpy(T[:3, :3])))
