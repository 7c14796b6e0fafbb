"""URDF models: a :class:`~rectipose.Linkage` from the kinematic part of a URDF file.

Read with the standard library's XML parser (``rectipose.io._xml``): the kinematic
subset of URDF is small (``<link name>``, ``<joint name type>`` with
``<parent link>``, ``<child link>``, ``<origin xyz rpy>``, ``<axis xyz>`` and
``<limit lower upper>``), and the libraries that read URDF also load meshes
and pull in heavy dependencies (trimesh, lxml) that kinematics never need.
Meshes, inertias, collisions, transmissions and Gazebo/MuJoCo extensions are
ignored, so a missing mesh file does not matter.

Conventions:

- one point per link, named by it, at the link frame's origin; the root link
  (the one that is no joint's child) is the linkage's root, at the origin;
- coordinates in document order of the movable joints (root outwards if the
  file lists a joint before its parent link's joint), named by the joints:
  ``revolute`` (limited) and ``continuous`` (unlimited) joints are angles in
  radians, ``prismatic`` joints slides in metres with their ``<limit>``;
- ``fixed`` joints are fixed frames; a ``floating`` joint becomes slides
  ``<joint>_tx, _ty, _tz`` along the joint frame's axes and angles
  ``<joint>_rx, _ry, _rz`` (intrinsic x, y, z); a ``planar`` joint becomes
  slides ``<joint>_tu, _tv`` in the plane normal to its axis (``u``: the
  axis crossed with the x axis, or with the y axis if parallel, normalised;
  ``v = axis x u``) and an angle ``<joint>`` about the axis;
- as the URDF specification says: an absent ``<axis>`` is ``1 0 0``, an
  absent ``<origin>`` the identity, ``rpy`` are fixed-axis roll, pitch, yaw
  (``R = Rz(yaw) Ry(pitch) Rx(roll)``), a ``<limit>`` without ``lower`` or
  ``upper`` has 0 there; a ``mimic`` joint becomes an independent coordinate,
  with a warning;
- a joint moving a frame whose origin is away from its parent link's origin
  adds an auxiliary point ``<child>.joint`` at the joint origin (see
  ``rectipose.io._tree``).
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np

from ._tree import TreeBuilder
from ._xml import Element, parse

__all__ = ["linkage_from_urdf", "JOINT_TYPES"]

#: URDF joint types and their number of coordinates.
JOINT_TYPES = {"revolute": 1, "continuous": 1, "prismatic": 1, "fixed": 0, "floating": 6, "planar": 3}


def _numbers(el: Element, key: str, count: int, default: tuple[float, ...] | None, where: str) -> np.ndarray:
    text = el.get(key)
    if text is None:
        if default is None:
            raise ValueError(f"{where}: expected attribute {key!r} of <{el.tag}> (line {el.line})")
        return np.array(default, dtype=float)
    try:
        values = np.array([float(v) for v in text.split()], dtype=float)
    except ValueError:
        values = np.array([])
    if values.size != count or not np.all(np.isfinite(values)):
        raise ValueError(
            f"{where}: expected {count} finite number(s) for {key!r} of <{el.tag}> (line {el.line}), "
            f"got {text!r}"
        )
    return values


def _rpy(rpy: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler("xyz", rpy).as_matrix()  # extrinsic x, y, z: Rz(yaw) Ry(pitch) Rx(roll)


def _order(joints: list[Element], root: str) -> list[Element]:
    """The joints root outwards, in document order where the document allows it."""
    placed = {root}
    order: list[Element] = []
    pending = list(joints)
    while pending:
        for k, joint in enumerate(pending):
            if joint.find("parent").get("link") in placed:  # type: ignore[union-attr]
                order.append(joint)
                placed.add(joint.find("child").get("link"))  # type: ignore[union-attr]
                del pending[k]
                break
        else:
            raise ValueError(
                f"expected joints forming a tree from the root link {root!r}; joint "
                f"{pending[0].get('name')!r} (line {pending[0].line}) is not connected to it"
            )
    return order


def linkage_from_urdf(path: str | os.PathLike, *, name: str | None = None):
    """A linkage from a URDF file (its links and joints; meshes are never read).

    Parameters
    ----------
    path : str or path
        The ``.urdf`` file (plain URDF: run ``xacro`` on a ``.xacro`` file first).
    name : str, optional
        The linkage's name (default: the robot's ``name``).

    Returns
    -------
    linkage : Linkage
        Points ``<link>`` (root link first), coordinates ``<joint>`` in document
        order, metres and radians (see the module's conventions).

    Raises
    ------
    ValueError
        Naming the file, the element and its line: malformed XML, an unknown
        joint type, an ``<axis>`` without ``xyz`` or of zero length, a joint
        without parent or child, a link named twice, links not forming a tree.
    """
    path = Path(path)
    root_el = parse(path, "URDF file")
    file = f"URDF file {str(path)!r}"
    try:
        return _build(root_el, file, name)
    except ValueError as exc:
        message = str(exc)
        raise ValueError(message if message.startswith(file) else f"{file}: {message}") from None


def _build(robot: Element, file: str, name: str | None):
    if robot.tag != "robot":
        raise ValueError(f"expected a <robot> element, got <{robot.tag}> (line {robot.line})")
    links: dict[str, Element] = {}
    for link in robot.findall("link"):
        lname = link.get("name")
        if not lname:
            raise ValueError(f"expected a name for <link> (line {link.line})")
        if lname in links:
            raise ValueError(f"expected unique link names, got link {lname!r} twice (line {link.line})")
        links[lname] = link
    if not links:
        raise ValueError("expected at least one <link>, got none")
    joints = robot.findall("joint")
    children: dict[str, Element] = {}
    seen: set[str] = set()
    for joint in joints:
        jname = joint.get("name")
        where = f"joint {jname!r} (line {joint.line})"
        if not jname:
            raise ValueError(f"expected a name for <joint> (line {joint.line})")
        if jname in seen:
            raise ValueError(f"expected unique joint names, got {where} twice")
        seen.add(jname)
        kind = joint.get("type")
        if kind not in JOINT_TYPES:
            raise ValueError(f"unknown joint type {kind!r} of {where}: expected one of {sorted(JOINT_TYPES)}")
        for tag in ("parent", "child"):
            el = joint.find(tag)
            if el is None or not el.get("link"):
                raise ValueError(f"expected <{tag} link=...> in {where}")
            if el.get("link") not in links:
                raise ValueError(f"unknown {tag} link {el.get('link')!r} of {where} (line {el.line})")
        child = joint.find("child").get("link")  # type: ignore[union-attr]
        if child in children:
            raise ValueError(f"link {child!r} is the child of two joints ({where})")
        children[child] = joint  # type: ignore[index]
    roots = [lname for lname in links if lname not in children]
    if len(roots) != 1:
        raise ValueError(f"expected one root link (a link that is no joint's child), got {roots}")
    builder = TreeBuilder(roots[0])
    mimics = []
    for joint in _order(joints, roots[0]):
        jname = joint.get("name")
        where = f"joint {jname!r}"
        kind = joint.get("type")
        parent = joint.find("parent").get("link")  # type: ignore[union-attr]
        child = joint.find("child").get("link")  # type: ignore[union-attr]
        origin = joint.find("origin")
        xyz = np.zeros(3) if origin is None else _numbers(origin, "xyz", 3, (0.0, 0.0, 0.0), where)
        rpy = np.zeros(3) if origin is None else _numbers(origin, "rpy", 3, (0.0, 0.0, 0.0), where)
        rot = _rpy(rpy) if np.any(rpy) else None
        if kind == "fixed":
            builder.fixed(parent, child, xyz, rot)
            continue
        if joint.find("mimic") is not None:
            mimics.append(jname)
        axis_el = joint.find("axis")
        axis = np.array([1.0, 0.0, 0.0])
        if axis_el is not None:
            axis = _numbers(axis_el, "xyz", 3, None, where)
            if not np.linalg.norm(axis) > 0:
                raise ValueError(
                    f"{where}: expected a non-zero axis (line {axis_el.line}), got {axis.tolist()}"
                )
            axis = axis / np.linalg.norm(axis)
        limit_el = joint.find("limit")
        limits = None
        if kind in ("revolute", "prismatic") and limit_el is not None:
            lo = _numbers(limit_el, "lower", 1, (0.0,), where)[0]
            hi = _numbers(limit_el, "upper", 1, (0.0,), where)[0]
            if lo > hi:
                raise ValueError(f"{where}: expected lower <= upper in <limit> (line {limit_el.line})")
            limits = np.array([[lo, hi]])
        common = dict(translation=xyz, offset=rot)
        if kind in ("revolute", "continuous"):
            builder.joint(parent, child, axes=[axis], angles=[jname], limits=limits, **common)
        elif kind == "prismatic":
            builder.joint(parent, child, slides=[axis], slide_names=[jname], slide_limits=limits, **common)
        elif kind == "floating":
            unit = list(np.eye(3))
            builder.joint(
                parent,
                child,
                slides=unit,
                slide_names=[f"{jname}_t{a}" for a in "xyz"],
                axes=unit,
                angles=[f"{jname}_r{a}" for a in "xyz"],
                **common,
            )
        else:  # planar
            helper = np.eye(3)[0] if abs(axis[0]) < 0.9 else np.eye(3)[1]
            u = np.cross(axis, helper)
            u /= np.linalg.norm(u)
            v = np.cross(axis, u)
            builder.joint(
                parent,
                child,
                slides=[u, v],
                slide_names=[f"{jname}_tu", f"{jname}_tv"],
                axes=[axis],
                angles=[jname],
                **common,
            )
    if mimics:
        warnings.warn(
            f"{file}: mimic joints {mimics} become independent coordinates (a linkage has no coupled joints)",
            UserWarning,
            stacklevel=3,
        )
    return builder.build(name=name or robot.get("name") or "urdf", unit="m")
