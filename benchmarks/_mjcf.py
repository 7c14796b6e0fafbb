"""A rectipose Linkage as MuJoCo MJCF text, so that MuJoCo's kinematics are rectipose's.

One MuJoCo body per point: the body of segment ``i`` has its frame at the
segment's distal point (``point_names[i + 1]``), oriented as the segment's frame
after its joint, so that ``data.xpos`` of that body is ``linkage.forward`` of the
point (and ``data.xmat`` the segment's frame). It is the child of the body of
the segment's proximal point (the root: a fixed body, or MuJoCo's world body
when the root is unplaced and named ``"world"``).

rectipose's segment: from its parent point, the fixed rotation ``offset``, then
the slides (along axes of the offset frame), then the intrinsic rotations about
axes through the displaced joint origin, then the distal point
``origin + length * R @ direction``. In MJCF: the body sits at
``offset @ (length * direction)`` in its parent's frame with orientation
``offset``; its joints are listed slides first, then hinges, each hinge anchored
at ``-length * direction`` in the body frame (the joint origin). MuJoCo applies a
body's joints in order, each in the frame its predecessors left
(``mj_kinematics``), which is rectipose's intrinsic sequence.

MuJoCo numbers joints depth-first through the body tree, which need not be the
linkage's coordinate order: :func:`qpos_index` gives the ``qpos`` address of
each coordinate. Bodies carry a unit mass and inertia (MuJoCo requires one on
moving bodies) and no geometry; joints are unlimited.
"""

from __future__ import annotations

from xml.sax.saxutils import quoteattr

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = ["to_mjcf", "body_names", "qpos_index"]


def _vec(v) -> str:
    return " ".join(repr(float(x)) for x in v)


def _quat(rot: np.ndarray) -> str:
    x, y, z, w = Rotation.from_matrix(rot).as_quat()
    return _vec((w, x, y, z))  # MuJoCo: scalar first


def body_names(linkage) -> list[str]:
    """The MuJoCo body name of each of ``linkage.point_names`` (the root: ``"world"`` or its own)."""
    root = linkage.root
    if root == "world" and linkage.placed_root:
        raise ValueError("Expected a root not named 'world' when it is placed (MuJoCo's world body is)")
    return list(linkage.point_names)


def to_mjcf(linkage, lengths=None) -> str:
    """MJCF text of ``linkage`` (default segment lengths, or ``lengths`` of shape (n_segments,)).

    Raises
    ------
    ValueError
        If the root is named ``"world"`` but placed (that name is MuJoCo's world body).
    """
    names = body_names(linkage)
    lens = np.asarray(linkage.lengths if lengths is None else lengths, dtype=float)
    if lens.shape != (linkage.n_segments,):
        raise ValueError(f"Expected lengths of shape ({linkage.n_segments},), got {lens.shape}")
    children: dict[int, list[int]] = {}
    for i, p in enumerate(linkage.parents):
        children.setdefault(int(p), []).append(i)
    lines = [
        f"<mujoco model={quoteattr(linkage.name)}>",
        '  <compiler angle="radian" autolimits="true"/>',
        "  <worldbody>",
    ]

    def emit(point: int, depth: int) -> None:
        for i in children.get(point, []):
            seg = linkage.segments[i]
            pad = "  " * depth
            tip = lens[i] * seg.direction
            lines.append(
                f"{pad}<body name={quoteattr(names[i + 1])} pos={quoteattr(_vec(seg.offset @ tip))} "
                f"quat={quoteattr(_quat(seg.offset))}>"
            )
            lines.append(f'{pad}  <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>')
            for axis, name in zip(seg._slides, seg.slide_names):
                lines.append(
                    f'{pad}  <joint name={quoteattr(name)} type="slide" axis={quoteattr(_vec(axis))}/>'
                )
            for axis, name in zip(seg._axes, seg.angles):
                lines.append(
                    f'{pad}  <joint name={quoteattr(name)} type="hinge" axis={quoteattr(_vec(axis))} '
                    f"pos={quoteattr(_vec(-tip))}/>"
                )
            emit(i + 1, depth + 1)
            lines.append(f"{pad}</body>")

    if names[0] == "world":
        emit(0, 2)
    else:
        lines.append(
            f"    <body name={quoteattr(names[0])} pos={quoteattr(_vec(linkage.root_position))} "
            f"quat={quoteattr(_quat(linkage.root_rotation))}>"
        )
        emit(0, 3)
        lines.append("    </body>")
    lines += ["  </worldbody>", "</mujoco>", ""]
    return "\n".join(lines)


def qpos_index(model, linkage) -> np.ndarray:
    """``qpos`` address of each of ``linkage.coordinate_names`` in a model built by :func:`to_mjcf`."""
    return np.array([model.joint(name).qposadr[0] for name in linkage.coordinate_names], dtype=int)
