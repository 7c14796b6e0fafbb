"""BVH motions: a :class:`~rectipose.Linkage` and its frames from a BVH file, and back.

Read with plain text parsing (there is no well-kept BVH library; the format
is a few keywords). Conventions, as BVH readers use them:

- one point per joint (``ROOT`` and ``JOINT``), named by it, at its origin:
  the parent's origin plus its ``OFFSET`` and position channels, in the
  parent's frame; an ``End Site`` is a point ``<parent joint>_end``; the
  linkage's root is a fixed point ``world`` at the origin;
- a joint's rotation is the product of its rotation channels in the order
  listed (intrinsic: ``Zrotation Xrotation Yrotation`` is ``Rz @ Rx @ Ry``,
  scipy's ``Rotation.from_euler("ZXY", ...)``);
- coordinates in channel order, named ``<joint>_<channel>`` (e.g.
  ``Hips_Zrotation``): rotation channels are angles (radians in Python; the
  file has degrees), position channels slides in the file's unit;
- a joint's position channels must come before its rotation channels (the
  usual layout); a joint with a nonzero ``OFFSET`` and channels adds an
  auxiliary point ``<joint>.joint`` (see ``rectipose.io._tree``).

BVH does not state its length unit: ``unit=`` labels it (default ``"cm"``; the
command line's ``--bvh-unit``); numbers are never scaled here, but OpenSim output
converts from that unit (:func:`rectipose.io.write_mot`: metres).
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from .._output import check_output, write_text
from .._validation import read_text_file
from ._tree import AUX, TreeBuilder

__all__ = ["read_bvh", "write_bvh", "linkage_from_bvh", "CHANNELS"]

#: BVH channel names and (kind, axis index).
CHANNELS = {f"{a}{kind}": (kind, i) for kind in ("position", "rotation") for i, a in enumerate("XYZ")}

_ROOT = "world"


class _Lines:
    """The file's non-empty lines as (line number, tokens)."""

    def __init__(self, text: str, file: str) -> None:
        self.items = [(n, line.split()) for n, line in enumerate(text.splitlines(), 1) if line.strip()]
        self.k = 0
        self.file = file

    def error(self, message: str, line: int | None = None) -> ValueError:
        if line is None:
            line = self.items[min(self.k, len(self.items) - 1)][0] if self.items else 1
        return ValueError(f"BVH file {self.file}, line {line}: {message}")

    def next(self, what: str) -> tuple[int, list[str]]:
        if self.k >= len(self.items):
            raise self.error(f"expected {what}, got the end of the file")
        item = self.items[self.k]
        self.k += 1
        return item


def _floats(tokens: list[str], count: int, lines: _Lines, line: int, what: str) -> np.ndarray:
    try:
        values = np.array([float(t) for t in tokens], dtype=float)
    except ValueError:
        raise lines.error(f"expected {count} numbers for {what}, got {' '.join(tokens)!r}", line) from None
    if values.size != count or not np.all(np.isfinite(values)):
        raise lines.error(f"expected {count} finite numbers for {what}, got {len(tokens)}", line)
    return values


def _parse(path: Path) -> tuple[list[dict[str, Any]], np.ndarray, float]:
    file = repr(str(path))
    lines = _Lines(read_text_file(path, "BVH file"), file)
    n, tokens = lines.next("HIERARCHY")
    if tokens != ["HIERARCHY"]:
        raise lines.error(f"expected 'HIERARCHY', got {' '.join(tokens)!r}", n)
    joints: list[dict[str, Any]] = []

    def read_joint(name: str, parent: str | None, line: int, end: bool) -> None:
        n, tokens = lines.next("'{'")
        if tokens != ["{"]:
            raise lines.error(f"expected '{{' after joint {name!r}, got {' '.join(tokens)!r}", n)
        n, tokens = lines.next("OFFSET")
        if not tokens or tokens[0] != "OFFSET":
            raise lines.error(f"expected 'OFFSET x y z' in joint {name!r}, got {' '.join(tokens)!r}", n)
        joint = dict(
            name=name,
            parent=parent,
            line=line,
            offset=_floats(tokens[1:], 3, lines, n, f"the OFFSET of {name!r}"),
            channels=[],
            end=end,
        )
        joints.append(joint)
        while True:
            n, tokens = lines.next("'}'")
            head = tokens[0]
            if head == "}":
                return
            if head == "CHANNELS" and not end:
                if joint["channels"]:
                    raise lines.error(f"expected one CHANNELS line in joint {name!r}", n)
                try:
                    count = int(tokens[1])
                except (IndexError, ValueError):
                    raise lines.error(f"expected 'CHANNELS <count> <names>' in joint {name!r}", n) from None
                names = tokens[2:]
                if len(names) != count:
                    raise lines.error(
                        f"expected {count} channel names in joint {name!r}, got {len(names)}", n
                    )
                kinds = []
                for ch in names:
                    if ch not in CHANNELS:
                        raise lines.error(
                            f"unknown channel {ch!r} in joint {name!r}: expected one of {list(CHANNELS)}", n
                        )
                    kinds.append(CHANNELS[ch][0])
                if "rotation" in kinds and "position" in kinds[kinds.index("rotation") :]:
                    raise lines.error(
                        f"expected the position channels of joint {name!r} before its rotation channels "
                        f"(got {' '.join(names)})",
                        n,
                    )
                if len(set(names)) != len(names):
                    raise lines.error(
                        f"expected each channel once in joint {name!r}, got {' '.join(names)}", n
                    )
                joint["channels"] = names
            elif head in ("JOINT", "End") and not end:
                if head == "End":
                    if tokens[1:] != ["Site"]:
                        raise lines.error(f"expected 'End Site', got {' '.join(tokens)!r}", n)
                    read_joint(f"{name}_end", name, n, True)
                else:
                    if len(tokens) != 2:
                        raise lines.error(f"expected 'JOINT <name>', got {' '.join(tokens)!r}", n)
                    read_joint(tokens[1], name, n, False)
            else:
                raise lines.error(f"unexpected {' '.join(tokens)!r} in joint {name!r}", n)

    while True:
        n, tokens = lines.next("ROOT or MOTION")
        if tokens[0] == "MOTION":
            break
        if tokens[0] != "ROOT" or len(tokens) != 2:
            raise lines.error(f"expected 'ROOT <name>' or 'MOTION', got {' '.join(tokens)!r}", n)
        read_joint(tokens[1], None, n, False)
    if not joints:
        raise lines.error("expected a ROOT joint before MOTION", n)
    n, tokens = lines.next("Frames:")
    if tokens[:1] != ["Frames:"] or len(tokens) != 2 or not re.fullmatch(r"\d+", tokens[1]):
        raise lines.error(f"expected 'Frames: <count>', got {' '.join(tokens)!r}", n)
    count = int(tokens[1])
    n, tokens = lines.next("Frame Time:")
    if tokens[:2] != ["Frame", "Time:"] or len(tokens) != 3:
        raise lines.error(f"expected 'Frame Time: <seconds>', got {' '.join(tokens)!r}", n)
    frame_time = float(_floats(tokens[2:], 1, lines, n, "the frame time")[0])
    width = sum(len(j["channels"]) for j in joints)
    rows = lines.items[lines.k :]
    if len(rows) != count:
        raise lines.error(f"expected {count} frames (Frames: {count}), got {len(rows)}", n)
    values = np.empty((count, width))
    for f, (n, tokens) in enumerate(rows):
        if len(tokens) != width:
            raise lines.error(
                f"expected {width} values in frame {f + 1} of the file (frame index {f}; one per "
                f"channel), got {len(tokens)}",
                n,
            )
        values[f] = _floats(tokens, width, lines, n, f"frame {f + 1} of the file (frame index {f})")
    return joints, values, frame_time


def _linkage(joints: list[dict[str, Any]], file: str, name: str, unit: str):
    builder = TreeBuilder(_ROOT)
    for j in joints:
        parent = j["parent"] or _ROOT
        try:
            if not j["channels"]:
                builder.fixed(parent, j["name"], j["offset"])
                continue
            eye = np.eye(3)
            slides = [eye[CHANNELS[c][1]] for c in j["channels"] if CHANNELS[c][0] == "position"]
            axes = [eye[CHANNELS[c][1]] for c in j["channels"] if CHANNELS[c][0] == "rotation"]
            names = [f"{j['name']}_{c}" for c in j["channels"]]
            builder.joint(
                parent,
                j["name"],
                translation=j["offset"],
                slides=slides,
                slide_names=names[: len(slides)],
                axes=axes,
                angles=names[len(slides) :],
            )
        except ValueError as exc:
            raise ValueError(f"BVH file {file}, line {j['line']}: {exc}") from None
    try:
        return builder.build(name=name, unit=unit)
    except ValueError as exc:
        raise ValueError(f"BVH file {file}: {exc}") from None


def read_bvh(path: str | os.PathLike, *, unit: str = "cm", name: str | None = None):
    """The skeleton and the motion of a BVH file.

    Parameters
    ----------
    path : str or path
        The ``.bvh`` file.
    unit : str, default "cm"
        The file's length unit (a label: BVH does not state it; nothing is scaled). It
        becomes ``linkage.unit``, which OpenSim output relies on: a ``.mot`` converts
        the position channels from it to metres and a ``.trc`` names it, so give the
        right one (``"mm"``, ``"cm"`` or ``"m"``; ``--bvh-unit`` on the command line).
    name : str, optional
        The linkage's name (default: the file's stem).

    Returns
    -------
    linkage : Linkage
        Points ``world``, then the joints and end sites in file order; coordinates
        ``<joint>_<channel>`` in channel order (see the module's conventions).
    theta : ndarray, shape (n_frames, dof)
        The frames: rotation channels in radians, position channels in ``unit``.
    frame_time : float
        Seconds per frame.

    Raises
    ------
    ValueError
        Naming the file and line: bad syntax, an unknown channel, position
        channels after rotation channels, a frame with a wrong number of values,
        a frame count that does not match ``Frames:``.
    """
    path = Path(path)
    joints, values, frame_time = _parse(path)
    linkage = _linkage(joints, repr(str(path)), name or path.stem, unit)
    theta = np.where(linkage.is_slide, values, np.deg2rad(values))
    return linkage, theta, frame_time


def linkage_from_bvh(path: str | os.PathLike, *, unit: str = "cm", name: str | None = None):
    """The skeleton of a BVH file as a linkage (:func:`~rectipose.io.read_bvh` also returns the frames)."""
    return read_bvh(path, unit=unit, name=name)[0]


def _bvh_layout(linkage) -> list[dict[str, Any]]:
    """The BVH joints of a linkage in BVH layout (as ``read_bvh`` builds it), root outwards."""
    bad = f"Expected a linkage in BVH layout (as read_bvh returns) for write_bvh, got {linkage.name!r}"
    if linkage.dim != 3 or linkage.placed_root:
        raise ValueError(f"{bad}: it is 2-D or has a placed root")
    eye = np.eye(3)
    pending: dict[str, np.ndarray] = {}  # auxiliary point -> offset from its BVH parent
    parent_of: dict[str, str | None] = {linkage.root: None}
    joints: list[dict[str, Any]] = []
    k = 0
    for i, seg in enumerate(linkage.segments):
        parent = linkage.point_names[linkage.parents[i]]
        if not np.array_equal(seg.offset, eye):
            raise ValueError(f"{bad}: segment {seg.name!r} has a fixed rotation (offset)")
        vector = seg.length * seg.direction
        coords = list(range(k, k + seg.dof))
        k += seg.dof
        if seg.dof and np.any(vector):
            raise ValueError(f"{bad}: segment {seg.name!r} has a joint and a length (not a BVH joint)")
        if parent in pending:
            if np.any(vector):
                raise ValueError(f"{bad}: segment {seg.name!r} continues a fixed offset (not a BVH joint)")
            vector = pending.pop(parent)
            parent = parent_of[parent]
        if seg.point.endswith(AUX) and seg.dof == 0:
            pending[seg.point] = vector
            parent_of[seg.point] = parent
            continue
        channels = []
        for axis, slide in zip(np.asarray(linkage.axes_local)[coords], linkage.is_slide[coords]):
            hit = [a for a in range(3) if np.array_equal(axis, eye[a])]
            if not hit:
                raise ValueError(f"{bad}: segment {seg.name!r} has an axis other than +X, +Y, +Z")
            channels.append("XYZ"[hit[0]] + ("position" if slide else "rotation"))
        parent_of[seg.point] = parent
        joints.append(
            dict(name=seg.point, parent=parent, offset=vector, channels=channels, coords=coords, index=i + 1)
        )
    leaves = set(linkage.leaves)
    for j in joints:
        j["end"] = j["name"] in leaves and not j["channels"] and j["parent"] != linkage.root
    return joints


def _number(x: float) -> str:
    text = f"{x:.12g}"
    return "0" if text == "-0" else text


def write_bvh(path: str | os.PathLike, linkage, theta: Any, frame_time: float) -> None:
    """Write a skeleton and its motion as a BVH file (atomically): :func:`~rectipose.io.read_bvh` reversed.

    Parameters
    ----------
    path : str or path
        The ``.bvh`` file to write.
    linkage : Linkage
        In BVH layout (as :func:`~rectipose.io.read_bvh` returns it, or a TOML written from one):
        fixed segments for offsets, zero-length segments with unit axes for joints.
    theta : array_like, shape (n_frames, dof) or (dof,)
        Radians for angles, the linkage's unit for slides.
    frame_time : float
        Seconds per frame (> 0).

    Raises
    ------
    ValueError
        If the linkage is not in BVH layout, ``theta`` has the wrong shape or is
        not finite, ``frame_time`` is not positive, or ``path`` cannot be written.
    """
    from .._validation import check_array

    check_output(path, "BVH output", (".bvh",))
    theta = np.atleast_2d(check_array(theta, "theta", last=linkage.dof))
    if theta.ndim != 2 or not np.all(np.isfinite(theta)):
        raise ValueError(f"Expected theta of shape (n_frames, {linkage.dof}) with finite values")
    if isinstance(frame_time, bool) or not (isinstance(frame_time, (int, float)) and frame_time > 0):
        raise ValueError(f"Expected a positive frame_time (seconds), got {frame_time!r}")
    joints = _bvh_layout(linkage)
    children: dict[str | None, list[dict[str, Any]]] = {}
    for j in joints:
        children.setdefault(j["parent"], []).append(j)
    out = ["HIERARCHY"]
    order: list[int] = []

    def emit(j: dict[str, Any], depth: int) -> None:
        pad = "  " * depth
        head = "End Site" if j["end"] else ("ROOT " if j["parent"] == linkage.root else "JOINT ") + j["name"]
        out.append(pad + head)
        out.append(pad + "{")
        out.append(pad + "  OFFSET " + " ".join(_number(v) for v in j["offset"]))
        if not j["end"]:
            out.append(pad + f"  CHANNELS {len(j['channels'])} " + " ".join(j["channels"]))
            order.extend(j["coords"])
        for c in children.get(j["name"], []):
            emit(c, depth + 1)
        out.append(pad + "}")

    for j in children.get(linkage.root, []):
        emit(j, 0)
    values = np.where(linkage.is_slide, theta, np.rad2deg(theta))[:, order]
    out += ["MOTION", f"Frames: {values.shape[0]}", f"Frame Time: {_number(frame_time)}"]
    out += [" ".join(_number(v) for v in row) for row in values]
    write_text(path, "\n".join(out) + "\n", "BVH output")
