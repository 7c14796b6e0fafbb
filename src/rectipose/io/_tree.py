"""Frames of a model file (links, bodies, BVH joints) to the segments of a :class:`~rectipose.Linkage`.

A file describes frames: each sits at a fixed translation from its parent
frame's origin (in the parent's frame), is turned by a fixed rotation and then
moved by its joint (slides, then rotations about axes through the joint
origin). A :class:`~rectipose.Segment` applies its fixed ``offset``, slides and
rotations at its proximal point and only then reaches its distal point, so a
frame whose joint moves and whose translation is not zero becomes two
segments: a fixed one from the parent's point to an auxiliary point at the
joint origin, named ``<frame>.joint``, and the moving one from there to the
frame's own point. :class:`TreeBuilder` does this bookkeeping for the readers
(``rectipose.io.urdf``, ``rectipose.io.mjcf``, ``rectipose.io.bvh``).

Naming: points are the frames' names (auxiliary points contain a dot:
``<frame>.joint``, and for an MJCF body whose joints have several anchors
``<frame>.joint<k>`` and ``<frame>.frame<k>``); each segment is named by its
distal point, with ``.segment`` appended where that name is also a
coordinate's (a table column named like a segment is read as its length).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

#: Marks the auxiliary points (joint origins between a frame's fixed translation and its joint).
AUX = ".joint"

_TINY = 1e-300


def _vector(v: Any) -> np.ndarray:
    return np.asarray(v, dtype=float).reshape(3)


class TreeBuilder:
    """Collect the segments of a tree of frames, root outwards.

    Parameters
    ----------
    root : str
        Name of the root point (the world frame or the root link).
    """

    def __init__(self, root: str) -> None:
        self.root = root
        self.rows: list[dict[str, Any]] = []
        self.points = {root}

    def _add(self, row: dict[str, Any]) -> None:
        if row["point"] in self.points:
            raise ValueError(f"Expected unique frame names, got {row['point']!r} twice")
        self.points.add(row["point"])
        self.rows.append(row)

    def fixed(self, parent: str, point: str, vector: Any, offset: Any = None) -> None:
        """A rigid segment: ``point`` at ``vector`` (in ``parent``'s frame) from ``parent``, then ``offset``.

        Parameters
        ----------
        parent, point : str
            Proximal and distal point.
        vector : array_like, shape (3,)
            Translation from the parent point to ``point``, in the parent's frame.
        offset : array_like, shape (3, 3), optional
            Fixed rotation of ``point``'s frame relative to the parent's frame.
        """
        v = _vector(vector)
        off = np.eye(3) if offset is None else np.asarray(offset, dtype=float)
        self._add(dict(parent=parent, point=point, offset=off, local=off.T @ v, dof=()))

    def joint(
        self,
        parent: str,
        point: str,
        *,
        translation: Any = (0.0, 0.0, 0.0),
        offset: Any = None,
        slides: Sequence[Any] = (),
        slide_names: Sequence[str] = (),
        slide_limits: Any = None,
        axes: Sequence[Any] = (),
        angles: Sequence[str] = (),
        limits: Any = None,
        back: Any = (0.0, 0.0, 0.0),
    ) -> None:
        """A moving frame: fixed translation, fixed rotation, slides, rotations, then ``back``.

        Parameters
        ----------
        parent, point : str
            The parent frame's point and this frame's point.
        translation : array_like, shape (3,)
            From the parent point to the joint origin, in the parent's frame.
            Not zero: an auxiliary point ``<point>.joint`` at the joint origin.
        offset : array_like, shape (3, 3), optional
            Fixed rotation of the joint frame relative to the parent's frame.
        slides, axes : sequence of array_like, shape (3,)
            Slide directions and rotation axes in the joint frame (the rotations
            intrinsic, in order).
        slide_names, angles : sequence of str
            Coordinate names.
        slide_limits, limits : array_like, shape (n, 2), optional
            Limits (length unit, radians).
        back : array_like, shape (3,)
            From the joint origin to ``point``, in the moved frame (an MJCF
            joint anchored away from its body's origin); default zero.
        """
        t = _vector(translation)
        off = np.eye(3) if offset is None else np.asarray(offset, dtype=float)
        if np.any(t):
            aux = point + AUX
            self.fixed(parent, aux, t, off)
            parent, off = aux, np.eye(3)
        self._add(
            dict(
                parent=parent,
                point=point,
                offset=off,
                local=_vector(back),
                dof=(list(slides), list(slide_names), slide_limits, list(axes), list(angles), limits),
            )
        )

    def build(self, *, name: str, unit: str):
        """The :class:`~rectipose.Linkage` of the segments collected so far."""
        from ..linkage import Linkage, Segment

        coords = {c for r in self.rows if r["dof"] for c in (*r["dof"][1], *r["dof"][4])}
        segments = []
        for i, r in enumerate(self.rows):
            length = float(np.linalg.norm(r["local"]))
            direction = r["local"] / length if length > _TINY else (1.0, 0.0, 0.0)
            seg_name = r["point"] + ".segment" if r["point"] in coords else r["point"]
            previous = self.root if i == 0 else self.rows[i - 1]["point"]
            kwargs: dict[str, Any] = dict(
                offset=None if np.array_equal(r["offset"], np.eye(3)) else r["offset"],
                parent=None if r["parent"] == previous else r["parent"],
            )
            if r["dof"]:
                slides, slide_names, slide_limits, axes, angles, limits = r["dof"]
                kwargs.update(
                    axes=[np.asarray(a, dtype=float) for a in axes] or None,
                    angles=list(angles),
                    limits=limits,
                    slides=[np.asarray(a, dtype=float) for a in slides] or None,
                    slide_names=list(slide_names),
                    slide_limits=slide_limits,
                )
            else:
                kwargs.update(axes=None)
            segments.append(Segment(seg_name, r["point"], length, direction=direction, **kwargs))
        return Linkage(segments, root=self.root, dim=3, name=name, unit=unit)
