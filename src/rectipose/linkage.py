"""Linkages: kinematic trees of segments, joints with rotations and slides, named points.

A :class:`Linkage` is a tree of segments given root outwards (Pinocchio-style:
topological order and a ``parents`` array). Segment ``i`` runs from its
proximal point (``point_names[parents[i]]``: the root or an earlier segment's
distal point; by default the previous segment's, so a list of segments is a
serial chain) to its distal point ``point_names[i + 1]``. The joint of a
segment sits at its proximal point: after an optional fixed ``offset``
rotation it may slide along ``slides`` (translational coordinates, in the
linkage's length unit) and then rotates the segment's frame relative to the
parent segment's frame by an intrinsic sequence of rotations about local axes
(the uppercase Euler convention of :class:`scipy.spatial.transform.Rotation`),
about axes through the displaced joint origin. A joint with neither is a fixed
frame. The segment itself is the straight line ``length * direction`` in its
own frame. The root sits at ``root_position`` with frame ``root_rotation``
(default: the origin, identity). Lengths are kept apart from the coordinates
(the paper's ``f(theta, l)``); the linkage carries default lengths.

The coordinate vector ``theta`` holds, per segment in segment order, its
slides then its angles (``coordinate_names``); ``angle_names`` and
``slide_names`` list each kind.

Batch convention (used throughout rectipose): angles have shape
``(..., dof)``, in radians; any leading axes are a batch of postures and are
preserved in every output.

Examples
--------
>>> import numpy as np
>>> from rectipose import Linkage, Segment
>>> arm = Linkage([Segment("upper", "elbow", 300.0, axes="Z"),
...                Segment("fore", "hand", 250.0, axes="Z")], dim=2, root="shoulder")
>>> arm.dof, arm.point_names
(2, ['shoulder', 'elbow', 'hand'])
>>> np.round(arm.forward([0.0, np.pi / 2])[-1], 6)
array([300., 250.])

A tree: a pelvis that slides in the plane and turns, two legs branching from it.

>>> legs = Linkage([Segment("pelvis", "pelvis", 0.0, slides="XY", axes="Z"),
...                 Segment("left", "left_foot", 900.0, direction=(0, -1)),
...                 Segment("right", "right_foot", 900.0, direction=(0, -1), parent="pelvis")], dim=2)
>>> legs.coordinate_names, legs.parents.tolist(), legs.leaves
(['pelvis_t0', 'pelvis_t1', 'pelvis_0', 'left_0', 'right_0'], [0, 1, 1], ['left_foot', 'right_foot'])
>>> legs.jacobian(legs.angle_vector({"pelvis_t1": 900.0}), "right_foot").round(6) + 0.0
array([[  1.,   0., 900.,   0., 900.],
       [  0.,   1.,   0.,   0.,   0.]])
"""

from __future__ import annotations

import numbers
import re
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from ._validation import as_real_array, check_array, check_bool, check_name


def _read_only(self: Names, *args: Any, **kwargs: Any) -> None:
    raise TypeError("Expected no change to a linkage's names (they are read-only): copy them with list(...)")


class Names(list):
    """A linkage's names in chain order: a read-only list of str.

    A list rather than a tuple so that ``df[linkage.angle_names]`` selects
    columns in pandas (a tuple there is one key). It cannot be changed (the
    linkage's structure depends on it), hashes like the tuple of its names and
    compares equal to any list or tuple of the same names; slices and sums
    with other lists are ``Names`` too, sums with a tuple are tuples.
    """

    __slots__ = ()

    __setitem__ = __delitem__ = __iadd__ = __imul__ = _read_only
    append = extend = insert = pop = remove = clear = sort = reverse = _read_only

    def __hash__(self) -> int:  # type: ignore[override]
        return hash(tuple(self))

    def __eq__(self, other: object) -> bool:
        if isinstance(other, (list, tuple)):
            return tuple(self) == tuple(other)
        return NotImplemented

    def __ne__(self, other: object) -> bool:
        eq = self.__eq__(other)
        return eq if eq is NotImplemented else not eq

    def __getitem__(self, index: Any) -> Any:
        item = list.__getitem__(self, index)
        return Names(item) if isinstance(index, slice) else item

    def __add__(self, other: Any) -> Any:
        if isinstance(other, tuple):
            return tuple(self) + other
        if isinstance(other, list):
            return Names([*self, *other])
        return NotImplemented

    def __radd__(self, other: Any) -> Any:
        if isinstance(other, tuple):
            return other + tuple(self)
        if isinstance(other, list):
            return [*other, *self]
        return NotImplemented

    def __reduce__(self) -> tuple[Any, ...]:
        return (Names, (list(self),))

    def __copy__(self) -> Names:
        return self

    def __deepcopy__(self, memo: dict) -> Names:
        return self


_AXES = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}


def _is_real(value: Any) -> bool:
    """A real number that is not a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _is_real_vector(value: Any, sizes: tuple[int, ...]) -> bool:
    """A flat list/tuple/1-D array of real numbers whose length is one of ``sizes``."""
    if isinstance(value, np.ndarray):
        return value.ndim == 1 and value.size in sizes and value.dtype.kind in "fiu"
    return isinstance(value, (list, tuple)) and len(value) in sizes and all(_is_real(v) for v in value)


def _is_real_matrix(value: Any, cols: int) -> bool:
    """A list/tuple/2-D array of rows, each a vector of ``cols`` real numbers."""
    if isinstance(value, np.ndarray):
        return value.ndim == 2 and value.shape[1] == cols and value.dtype.kind in "fiu"
    return isinstance(value, (list, tuple)) and all(_is_real_vector(row, (cols,)) for row in value)


def _short(value: Any, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _parse_axis(item: Any, where: str) -> np.ndarray:
    if isinstance(item, str):
        sign = -1.0 if item.startswith("-") else 1.0
        letter = item.lstrip("+-")
        if letter in ("x", "y", "z"):
            raise ValueError(
                f"Expected intrinsic (uppercase) axes in {where}, got {item!r}: extrinsic "
                "sequences are not supported; write the intrinsic sequence in reverse order"
            )
        if letter not in _AXES:
            raise ValueError(f"Expected an axis 'X', 'Y', 'Z' (or '-X', ...) in {where}, got {item!r}")
        return sign * np.array(_AXES[letter])
    if not _is_real_vector(item, (3,)):
        raise ValueError(f"Expected an axis letter or a 3-vector of numbers in {where}, got {_short(item)}")
    vec = np.array(item, dtype=float)
    if not np.all(np.isfinite(vec)) or np.linalg.norm(vec) == 0:
        raise ValueError(f"Expected a non-zero 3-vector axis in {where}, got {item!r}")
    return vec / np.linalg.norm(vec)


def _parse_axes(axes: Any, where: str) -> tuple[np.ndarray, ...]:
    if axes is None or (isinstance(axes, str) and axes == ""):
        return ()
    if isinstance(axes, str):
        signed = []
        i = 0
        while i < len(axes):
            if axes[i] in "+-":
                signed.append(axes[i : i + 2])
                i += 2
            else:
                signed.append(axes[i])
                i += 1
        items: Sequence[Any] = signed
    elif isinstance(axes, (list, tuple, np.ndarray)):
        items = list(axes)
        # a single 3-vector given directly
        if _is_real_vector(items, (3,)):
            items = [items]
    else:
        raise ValueError(
            f"Expected axes as a string such as 'ZXY' or a list of letters/3-vectors in {where}, "
            f"got {_short(axes)}"
        )
    parsed = tuple(_parse_axis(item, where) for item in items)
    if len(parsed) > 3:
        raise ValueError(f"Expected at most 3 joint axes in {where}, got {len(parsed)}")
    return parsed


def rotation_about(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotation matrices about a fixed unit axis (Rodrigues' formula).

    Parameters
    ----------
    axis : ndarray, shape (3,)
        Unit rotation axis.
    angle : ndarray, shape (...)
        Rotation angles, radians.

    Returns
    -------
    R : ndarray, shape (..., 3, 3)
    """
    angle = np.asarray(angle, dtype=float)
    c = np.cos(angle)[..., None, None]
    s = np.sin(angle)[..., None, None]
    x, y, z = axis
    cross = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    outer = np.outer(axis, axis)
    return c * np.eye(3) + s * cross + (1.0 - c) * outer


@dataclass(frozen=True)
class Segment:
    """One rigid segment of a serial linkage and the joint at its proximal end.

    Parameters
    ----------
    name : str
        Segment name (e.g. ``"upper_arm"``); lengths can be given by this name.
    point : str
        Name of the segment's distal point (e.g. ``"elbow"``).
    length : float
        Default segment length, in the linkage's unit.
    direction : array_like, shape (3,) or (2,)
        Direction of the segment in its own frame (normalised); default ``x``.
    axes : str or sequence, optional
        Rotation axes of the joint at the proximal end, applied intrinsically in
        order: a string such as ``"ZXY"`` (``"-X"`` flips a sign), or a sequence
        of letters or 3-vectors. Empty or ``None``: a rigid (0-DOF) connection.
    angles : sequence of str, optional
        Names of the joint's angles, one per axis. Default ``"<name>_<i>"``.
    limits : array_like, shape (n_axes, 2), optional
        Range-of-motion limits in radians, lower then upper (metadata; used by
        ``rectify(..., limits=True)``). ``None``: unlimited.
    offset : array_like, shape (3, 3), optional
        Fixed rotation of the joint frame relative to the parent frame, applied
        before the joint's rotations. Default identity.
    parent : str, optional (keyword only)
        Name of the segment's proximal point: the linkage's root or the
        distal point of an earlier segment. ``None`` (default): the previous
        segment's distal point (the root for the first segment), so a list of
        segments without parents is a serial chain.
    slides : str or sequence, optional (keyword only)
        Translational (prismatic) degrees of freedom of the joint, like
        ``axes`` (``"XYZ"``, ``"-X"``, 3-vectors): directions in the joint
        frame (parent frame times ``offset``), applied before the rotations,
        in the linkage's length unit. The rotations then turn about axes
        through the displaced joint origin.
    slide_names : sequence of str, optional (keyword only)
        Names of the slides, default ``"<name>_t<i>"``.
    slide_limits : array_like, shape (n_slides, 2), optional (keyword only)
        Limits of the slides in the linkage's length unit. ``None``: unlimited.

    A segment with neither axes nor slides is a fixed frame (0 DOF).
    """

    name: str
    point: str
    length: float
    direction: Any = (1.0, 0.0, 0.0)
    axes: Any = "Z"
    angles: Sequence[str] | None = None
    limits: Any = None
    offset: Any = None
    parent: str | None = field(default=None, kw_only=True)
    slides: Any = field(default=None, kw_only=True)
    slide_names: Sequence[str] | None = field(default=None, kw_only=True)
    slide_limits: Any = field(default=None, kw_only=True)
    _axes: tuple = field(init=False, repr=False, compare=False)
    _slides: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for key in ("name", "point"):
            value = getattr(self, key)
            if not isinstance(value, str) or not value:
                raise ValueError(f"Expected a non-empty string {key} of a segment, got {_short(value)}")
        where = f"segment {self.name!r}"
        if self.parent is not None and (not isinstance(self.parent, str) or not self.parent):
            raise ValueError(
                f"Expected parent (a point name, a non-empty string, or None) in {where}, "
                f"got {_short(self.parent)}"
            )
        axes = _parse_axes(self.axes, where)
        object.__setattr__(self, "_axes", axes)
        slides = _parse_axes(self.slides, f"slides of {where}")
        object.__setattr__(self, "_slides", slides)
        direction = np.zeros(3)
        if not _is_real_vector(self.direction, (2, 3)):
            raise ValueError(
                f"Expected a non-zero 2- or 3-vector direction in {where}, got {_short(self.direction)}"
            )
        d = np.array(self.direction, dtype=float)
        if not np.all(np.isfinite(d)) or not np.any(d):
            raise ValueError(
                f"Expected a non-zero 2- or 3-vector direction in {where}, got {self.direction!r}"
            )
        direction[: d.size] = d / np.linalg.norm(d)
        object.__setattr__(self, "direction", direction)
        if isinstance(self.length, np.ndarray) and self.length.ndim == 0 and self.length.dtype.kind in "fiu":
            object.__setattr__(self, "length", self.length.item())
        if not _is_real(self.length):
            raise ValueError(
                f"Expected a finite non-negative length (a number) in {where}, got {_short(self.length)}"
            )
        length = float(self.length)
        if not np.isfinite(length) or length < 0:
            raise ValueError(f"Expected a finite non-negative length in {where}, got {self.length!r}")
        object.__setattr__(self, "length", length)
        object.__setattr__(self, "angles", _names(self.angles, len(axes), f"{self.name}_", "angle", where))
        object.__setattr__(self, "limits", _limits(self.limits, len(axes), "limits", where))
        object.__setattr__(
            self, "slide_names", _names(self.slide_names, len(slides), f"{self.name}_t", "slide", where)
        )
        slide_limits = _limits(self.slide_limits, len(slides), "slide_limits", where)
        object.__setattr__(self, "slide_limits", slide_limits)
        if self.offset is None:
            offset = np.eye(3)
        else:
            offset = as_real_array(self.offset, f"offset in {where}")
            if (
                offset.shape != (3, 3)
                or not np.all(np.isfinite(offset))
                or not np.allclose(offset @ offset.T, np.eye(3), atol=1e-9)
            ):
                raise ValueError(f"Expected a 3x3 rotation matrix offset in {where}, got {self.offset!r}")
        object.__setattr__(self, "offset", offset)

    @property
    def dof(self) -> int:
        """Number of coordinates (slides and angles) of the joint at the proximal end."""
        return len(self._slides) + len(self._axes)

    @property
    def coordinate_names(self) -> tuple[str, ...]:
        """Names of the joint's coordinates: its slides, then its angles."""
        return tuple(self.slide_names) + tuple(self.angles)


def _names(given: Any, count: int, prefix: str, what: str, where: str) -> tuple[str, ...]:
    """Checked coordinate names, one per axis (default ``prefix + index``)."""
    if given is None:
        return tuple(f"{prefix}{i}" for i in range(count))
    ok = isinstance(given, (str, list, tuple))
    names = (given,) if isinstance(given, str) else tuple(given) if ok else ()
    if not ok or not all(isinstance(a, str) and a for a in names):
        raise ValueError(
            f"Expected {what} names (a list of non-empty strings) in {where}, got {_short(given)}"
        )
    if len(names) != count:
        raise ValueError(f"Expected {count} {what} name(s) in {where} (one per axis), got {len(names)}")
    return names


def _limits(given: Any, count: int, key: str, where: str) -> np.ndarray:
    """Checked limits, shape (count, 2) (``None``: unlimited)."""
    if given is None:
        return np.tile([-np.inf, np.inf], (count, 1))
    limits = as_real_array(given, f"{key} in {where}")
    if limits.size == 2 * count:
        limits = limits.reshape(-1, 2)
    if limits.shape != (count, 2) or np.any(np.isnan(limits)):
        raise ValueError(f"Expected {key} of shape ({count}, 2) in {where}, got {np.shape(given)}")
    if np.any(limits[:, 0] > limits[:, 1]):
        raise ValueError(f"Expected lower <= upper {key} in {where}, got {limits.tolist()}")
    return limits


class Linkage:
    """A kinematic tree of segments, rooted at a fixed point (the origin by default).

    Segments are given root outwards (topological order): each one's proximal
    point (``Segment.parent``) is the root or the distal point of an earlier
    segment, by default the previous segment's, so segments without parents
    form a serial chain (the tree whose parent of segment ``i`` is point
    ``i``). Forward kinematics is one pass from the root outwards.

    Parameters
    ----------
    segments : sequence of Segment
        Segments from the root outwards.
    root : str, default "root"
        Name of the root point.
    dim : {2, 3}, default 3
        Spatial dimension. A 2-D linkage rotates about ``Z`` only and lies in
        the ``xy`` plane; positions then have 2 coordinates.
    name : str, optional
        Human-readable name.
    unit : str, default "mm"
        Unit of lengths, coordinates and slides (documentation only).
    root_position : array_like, shape (dim,), optional
        Position of the root in the world (default: the origin).
    root_rotation : array_like, shape (3, 3), optional
        Orientation of the root frame in the world (default: identity; 2-D: a
        rotation about ``Z``).

    Attributes
    ----------
    dof : int
        Number of coordinates (slides and angles).
    dim : int
        Spatial dimension.
    coordinate_names : Names
        All coordinates, per segment in segment order its slides then its angles.
    angle_names, slide_names : Names
        The rotational / translational coordinates, in coordinate order.
    segment_names, point_names : Names (a read-only list of str)
        Names in segment order; ``point_names`` starts with the root. Lists, so
        that ``df[linkage.angle_names]`` selects those columns in pandas; they
        cannot be changed, hash, and compare equal to a tuple or list of the
        same names.
    is_slide : ndarray of bool, shape (dof,)
        Whether each coordinate is a slide (length unit) rather than an angle (radians).
    parents : ndarray of int, shape (n_segments,)
        Index in ``point_names`` of each segment's proximal point (``parents[i] <= i``).
    lengths : ndarray, shape (n_segments,)
        Default segment lengths.
    limits : ndarray, shape (dof, 2)
        Limits: radians for angles, the length unit for slides (``-inf``/``inf`` where none).
    """

    def __init__(
        self,
        segments: Sequence[Segment],
        *,
        root: str = "root",
        dim: int = 3,
        name: str = "linkage",
        unit: str = "mm",
        root_position: Any = None,
        root_rotation: Any = None,
    ) -> None:
        segments = tuple(segments)
        if not segments:
            raise ValueError("Expected at least one segment, got none")
        if isinstance(dim, (bool, np.bool_)) or not isinstance(dim, numbers.Integral) or dim not in (2, 3):
            raise ValueError(f"Expected dim 2 or 3 (an integer), got {_short(dim)}")
        for key, value in (("root", root), ("name", name), ("unit", unit)):
            if not isinstance(value, str) or (key == "root" and not value):
                raise ValueError(
                    f"Expected {key} to be a {'non-empty ' if key == 'root' else ''}string, "
                    f"got {_short(value)}"
                )
        for seg in segments:
            if not isinstance(seg, Segment):
                raise ValueError(f"Expected Segment objects in segments, got {type(seg).__name__}")
        self.segments = segments
        self.root = str(root)
        self.dim = int(dim)
        self.name = str(name)
        self.unit = str(unit)
        self.coordinate_names = Names(c for s in segments for c in s.coordinate_names)
        self.angle_names = Names(a for s in segments for a in s.angles)
        self.slide_names = Names(t for s in segments for t in s.slide_names)
        self.segment_names = Names(s.name for s in segments)
        self.point_names = Names([self.root, *(s.point for s in segments)])
        for what, names in (
            (
                "angle" if not any(s._slides for s in segments) else "coordinate (angle or slide)",
                self.coordinate_names,
            ),
            ("segment", self.segment_names),
            ("point", self.point_names),
        ):
            dupes = sorted({n for n in names if names.count(n) > 1})
            if dupes:
                raise ValueError(f"Expected unique {what} names, got duplicates {dupes}")
        self.dof = len(self.coordinate_names)
        if self.dof == 0:
            raise ValueError("Expected a linkage with at least one angle or slide, got 0 degrees of freedom")
        self.n_segments = len(segments)
        self.n_points = len(self.point_names)
        parents = []
        for i, s in enumerate(segments):
            if s.parent is None:
                parents.append(i)
                continue
            earlier = list(self.point_names[: i + 1])
            if s.parent not in earlier:
                later = s.parent in self.point_names
                raise ValueError(
                    f"Expected parent of segment {i} ({s.name!r}) to be the root or the distal point of "
                    f"an earlier segment (segments are listed root outwards, so a cycle cannot be "
                    f"written), got {s.parent!r}"
                    + (" (a later point)" if later else " (no such point)")
                    + f": valid parents are {earlier}"
                )
            parents.append(earlier.index(s.parent))
        self.parents = np.array(parents, dtype=int)
        self.parents.setflags(write=False)
        self._lengths = np.array([s.length for s in segments])
        self._lengths.setflags(write=False)
        self._limits = np.concatenate(
            [np.concatenate([s.slide_limits, s.limits], axis=0) for s in segments], axis=0
        )
        self._limits.setflags(write=False)
        # flat arrays driving the kinematics (coordinate order: per segment, slides then angles)
        self.axes_local = np.array([a for s in segments for a in (*s._slides, *s._axes)]).reshape(-1, 3)
        self.dof_segment = np.array([i for i, s in enumerate(segments) for _ in range(s.dof)], dtype=int)
        self.is_slide = np.array([k < len(s._slides) for s in segments for k in range(s.dof)], dtype=bool)
        self.is_slide.setflags(write=False)
        #: index in point_names of each coordinate's proximal point (its joint's parent point)
        self.dof_parent = self.parents[self.dof_segment]
        self.has_slides = bool(self.is_slide.any())
        # moves[j, k]: coordinate k is on the path from point j to the root (it moves point j)
        on_path = np.zeros((self.n_points, self.n_segments), dtype=bool)
        for i in range(self.n_segments):
            on_path[i + 1] = on_path[self.parents[i]]
            on_path[i + 1, i] = True
        self.segment_on_path = on_path
        self.moves = on_path[:, self.dof_segment]
        self.moves.setflags(write=False)
        self.directions = np.array([s.direction for s in segments])
        self.offsets = np.array([s.offset for s in segments])
        self.has_offset = np.array([not np.array_equal(s.offset, np.eye(3)) for s in segments])
        self.root_position = np.zeros(3)
        if root_position is not None:
            pos = as_real_array(root_position, "root_position")
            if pos.shape != (self.dim,) or not np.all(np.isfinite(pos)):
                raise ValueError(
                    f"Expected root_position of shape ({self.dim},) with finite values, "
                    f"got {_short(root_position)}"
                )
            self.root_position[: self.dim] = pos
        self.root_position.setflags(write=False)
        self.root_rotation = np.eye(3)
        if root_rotation is not None:
            rot = as_real_array(root_rotation, "root_rotation")
            if (
                rot.shape != (3, 3)
                or not np.all(np.isfinite(rot))
                or not np.allclose(rot @ rot.T, np.eye(3), atol=1e-9)
                or np.linalg.det(rot) < 0
            ):
                raise ValueError(
                    f"Expected root_rotation as a 3x3 rotation matrix, got {_short(root_rotation)}"
                )
            self.root_rotation = rot
        self.root_rotation.setflags(write=False)
        rotated = not np.array_equal(self.root_rotation, np.eye(3))
        self.placed_root = bool(np.any(self.root_position) or rotated)
        if dim == 2:
            rot = self.root_rotation
            if not (np.allclose(rot[2], [0, 0, 1]) and np.allclose(rot[:, 2], [0, 0, 1])):
                raise ValueError(
                    f"Expected root_rotation about Z only in a 2-D linkage, got {self.root_rotation.tolist()}"
                )
            for s in segments:
                ok_axes = all(abs(a[0]) < 1e-12 and abs(a[1]) < 1e-12 for a in s._axes)
                ok_dir = abs(s.direction[2]) < 1e-12
                ok_off = np.allclose(s.offset[2], [0, 0, 1]) and np.allclose(s.offset[:, 2], [0, 0, 1])
                if not (ok_axes and ok_dir and ok_off):
                    raise ValueError(
                        f"Expected a planar segment (Z axes, xy direction, Z offset) in a 2-D "
                        f"linkage, got segment {s.name!r}"
                    )
                if any(abs(a[2]) > 1e-12 for a in s._slides):
                    raise ValueError(
                        f"Expected slides in the xy plane (no Z component) in a 2-D linkage, "
                        f"got segment {s.name!r} with slides {[a.tolist() for a in s._slides]}"
                    )

    @cached_property
    def is_tree(self) -> bool:
        """Whether any segment branches off a point other than the previous segment's distal point."""
        return bool(np.any(self.parents != np.arange(self.n_segments)))

    @property
    def leaves(self) -> Names:
        """Points that no segment starts from (the ends of the branches)."""
        used = set(self.parents.tolist())
        return Names(p for j, p in enumerate(self.point_names) if j not in used and j > 0)

    @cached_property
    def is_serial_rotational(self) -> bool:
        """A serial chain of rotations rooted at the origin (what generated kernels are written for)."""
        return not (self.is_tree or self.has_slides or self.placed_root)

    # ------------------------------------------------------------------ metadata
    @property
    def lengths(self) -> np.ndarray:
        """Default segment lengths, shape (n_segments,), in segment order."""
        return self._lengths

    @property
    def limits(self) -> np.ndarray:
        """Limits, shape (dof, 2), lower then upper: radians for angles, the length unit for slides."""
        return self._limits

    @property
    def has_limits(self) -> bool:
        """Whether any angle has a finite range-of-motion limit."""
        return bool(np.any(np.isfinite(self._limits)))

    @property
    def scale(self) -> float:
        """Size of the linkage: the sum of its default segment lengths."""
        return float(self._lengths.sum())

    def __repr__(self) -> str:
        tree = ""
        if self.is_tree:
            tree = f", tree: {len(self.leaves)} leaves {list(self.leaves)}"
        slides = f", slides={len(self.slide_names)}" if self.has_slides else ""
        return (
            f"Linkage(name={self.name!r}, dim={self.dim}, dof={self.dof}{slides}, "
            f"points={list(self.point_names)}{tree})"
        )

    def point_index(self, point: str | None) -> int:
        """Index of a named point in ``point_names`` (``None``: the last point)."""
        if point is None:
            return self.n_points - 1
        check_name(point, self.point_names, "point")
        return self.point_names.index(point)

    def angle_vector(self, values: Mapping[str, float], *, degrees: bool = False) -> np.ndarray:
        """Build a coordinate vector, shape (dof,), from ``{coordinate_name: value}``; others are 0.

        Parameters
        ----------
        values : mapping of str to float
            Values by name: angles (and slides, in the length unit).
        degrees : bool, default False
            Whether the angles in ``values`` are in degrees (the result is
            always radians); slides are never converted.
        """
        if not isinstance(values, Mapping):
            raise ValueError(f"Expected values as a mapping {{angle: value}}, got {type(values).__name__}")
        what = "angle" if not self.has_slides else "coordinate (angle or slide)"
        theta = np.zeros(self.dof)
        for key, val in values.items():
            check_name(key, self.coordinate_names, what)
            if not _is_real(val):
                raise ValueError(f"Expected a number for {what.split()[0]} {key!r}, got {_short(val)}")
            theta[self.coordinate_names.index(key)] = val
        if check_bool(degrees, "degrees"):
            if not self.has_slides:
                return np.deg2rad(theta)
            theta = np.where(self.is_slide, theta, np.deg2rad(theta))
        return theta

    def coordinate_units(self, *, degrees: bool = True) -> list[str]:
        """Unit of each coordinate, in order: ``"deg"`` (or ``"rad"``) for angles, ``unit`` for slides."""
        angle = "deg" if degrees else "rad"
        return [self.unit if t else angle for t in self.is_slide]

    def resolve_lengths(self, lengths: Any = None, batch_shape: tuple[int, ...] = ()) -> np.ndarray:
        """Segment lengths broadcast to ``batch_shape + (n_segments,)``.

        Parameters
        ----------
        lengths : None, array_like of shape (..., n_segments), or mapping
            ``None`` uses the defaults; a mapping ``{segment_name: length}``
            overrides the named defaults (values may be arrays over the batch).
        batch_shape : tuple of int
            Batch shape to broadcast to.

        Returns
        -------
        lengths : ndarray, shape batch_shape + (n_segments,)
            The lengths as given: a negative length (``-inf`` included) is
            not refused here but flags its posture (see :meth:`invalid_lengths`):
            ``rectify`` reports it with the status ``"invalid length"``,
            :meth:`forward` and :meth:`jacobian` return NaN for it.
        """
        if lengths is None:
            return np.broadcast_to(self._lengths, batch_shape + (self.n_segments,))
        if isinstance(lengths, Mapping):
            cols = []
            for key in lengths:
                check_name(key, self.segment_names, "segment")
            for i, name in enumerate(self.segment_names):
                val = check_array(lengths.get(name, self._lengths[i]), f"lengths[{name!r}]")
                try:
                    cols.append(np.broadcast_to(val, batch_shape))
                except ValueError:
                    raise ValueError(
                        f"Expected lengths[{name!r}] broadcastable to the batch shape {batch_shape}, "
                        f"got shape {val.shape}"
                    ) from None
            arr = np.stack(cols, axis=-1) if cols else np.empty(batch_shape + (0,))
        else:
            arr = check_array(lengths, "lengths", last=self.n_segments)
            try:
                arr = np.broadcast_to(arr, batch_shape + (self.n_segments,))
            except ValueError:
                raise ValueError(
                    f"Expected lengths broadcastable to {batch_shape + (self.n_segments,)}, "
                    f"got shape {arr.shape}"
                ) from None
        return arr

    @staticmethod
    def invalid_lengths(lengths: np.ndarray) -> np.ndarray:
        """Postures with a negative segment length (``-inf`` included), shape ``lengths.shape[:-1]``.

        NaN and ``+inf`` lengths are missing values, not counted here.
        """
        return np.any(lengths < 0, axis=-1)

    # ------------------------------------------------------------------ kinematics
    def forward(self, theta: Any, lengths: Any = None) -> np.ndarray:
        """Positions of every point (forward kinematics), batched.

        Parameters
        ----------
        theta : array_like, shape (..., dof)
            Coordinates: angles in radians, slides in the length unit.
        lengths : None, array_like of shape (..., n_segments), or mapping
            Segment lengths (default: the linkage's own), see :meth:`resolve_lengths`.

        Returns
        -------
        points : ndarray, shape (..., n_points, dim)
            Positions of ``point_names`` in order; the root is at ``root_position``.
            NaN for a posture with a NaN or negative length (each posture on
            its own: the others are computed as usual).
        """
        from .kinematics import chain

        theta = check_array(theta, "theta", last=self.dof)
        batch = theta.shape[:-1]
        lens = self.resolve_lengths(lengths, batch)
        batch = np.broadcast_shapes(batch, lens.shape[:-1])
        th = np.broadcast_to(theta, batch + (self.dof,)).reshape(-1, self.dof)
        ln = np.broadcast_to(lens, batch + (self.n_segments,)).reshape(-1, self.n_segments)
        bad = self.invalid_lengths(ln)
        with np.errstate(invalid="ignore"):
            points, _ = chain(self, th, ln)
        points[bad] = np.nan  # a negative length: no posture (as for a NaN length)
        return points[..., : self.dim].reshape(batch + (self.n_points, self.dim))

    def jacobian(self, theta: Any, point: str | None = None, lengths: Any = None) -> np.ndarray:
        """Analytic (geometric) Jacobian of a point's position with respect to the coordinates.

        Parameters
        ----------
        theta : array_like, shape (..., dof)
            Coordinates: angles in radians, slides in the length unit.
        point : str, optional
            Point name (default: the last point).
        lengths : None, array_like of shape (..., n_segments), or mapping
            Segment lengths (default: the linkage's own).

        Returns
        -------
        J : ndarray, shape (..., dim, dof)
            ``J[..., i, k]`` is the derivative of coordinate ``i`` by coordinate
            ``k`` (linkage units per radian for an angle, dimensionless for a
            slide); zero for the coordinates not on the path from the point to
            the root. NaN for a posture with a negative length.
        """
        from .kinematics import chain, point_jacobian

        j = self.point_index(point)
        theta = check_array(theta, "theta", last=self.dof)
        batch = theta.shape[:-1]
        lens = self.resolve_lengths(lengths, batch)
        batch = np.broadcast_shapes(batch, lens.shape[:-1])
        th = np.broadcast_to(theta, batch + (self.dof,)).reshape(-1, self.dof)
        ln = np.broadcast_to(lens, batch + (self.n_segments,)).reshape(-1, self.n_segments)
        with np.errstate(invalid="ignore"):
            points, axes = chain(self, th, ln)
            jac = point_jacobian(self, points, axes, j)
        jac[self.invalid_lengths(ln)] = np.nan  # a negative length: no posture
        return jac[:, : self.dim].reshape(batch + (self.dim, self.dof))

    def fit_angles(self, points: Any, lengths: Any = None, **kwargs: Any):
        """Angles whose forward kinematics best match measured point coordinates.

        See :func:`rectipose.fitting.fit_angles` for parameters and returns.
        """
        from .fitting import fit_angles

        return fit_angles(self, points, lengths=lengths, **kwargs)

    # ------------------------------------------------------------------ I/O
    def to_dict(self) -> dict[str, Any]:
        """Describe the linkage as plain data (the layout of the TOML model file)."""
        segs = []
        for s in self.segments:
            d: dict[str, Any] = {
                "name": s.name,
                "point": s.point,
                "length": s.length,
                "direction": s.direction[: self.dim].tolist() if self.dim == 2 else s.direction.tolist(),
                "axes": [a.tolist() for a in s._axes],
                "angles": list(s.angles),
            }
            if np.any(np.isfinite(s.limits)):
                d["limits_deg"] = np.rad2deg(s.limits).tolist()
            if not np.array_equal(s.offset, np.eye(3)):
                d["offset"] = s.offset.tolist()
            if s.parent is not None:
                d["parent"] = s.parent
            if s._slides:
                d["slides"] = [a.tolist() for a in s._slides]
                d["slide_names"] = list(s.slide_names)
                if np.any(np.isfinite(s.slide_limits)):
                    d["slide_limits"] = s.slide_limits.tolist()
            segs.append(d)
        out: dict[str, Any] = {
            "name": self.name,
            "dim": self.dim,
            "unit": self.unit,
            "root": self.root,
        }
        if np.any(self.root_position):
            out["root_position"] = self.root_position[: self.dim].tolist()
        if not np.array_equal(self.root_rotation, np.eye(3)):
            out["root_rotation"] = self.root_rotation.tolist()
        out["segment"] = segs
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Linkage:
        """Build a linkage from plain data in the TOML model layout (see :meth:`from_toml`).

        Every key's type and value is checked: a bad one raises a ``ValueError``
        naming the segment (index and name) and the key.
        """
        if not isinstance(data, Mapping):
            raise ValueError(f"Expected a model as a mapping of keys, got {type(data).__name__}")
        known = {
            "name",
            "dim",
            "unit",
            "root",
            "segment",
            "description",
            "root_position",
            "root_rotation",
            "root_euler",
            "root_deg",
        }
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"Unknown model key(s) {sorted(unknown)}: valid keys are {sorted(known)}")
        for key in ("name", "unit", "description", "root"):
            if key in data and (not isinstance(data[key], str) or (key == "root" and not data[key])):
                what = "a non-empty string" if key == "root" else "a string"
                raise ValueError(f"Expected {what} for model key {key!r}, got {_short(data[key])}")
        dim = data.get("dim", 3)
        if isinstance(dim, bool) or not isinstance(dim, int) or dim not in (2, 3):
            raise ValueError(f"Expected 2 or 3 (an integer) for model key 'dim', got {_short(dim)}")
        if "segment" not in data or (isinstance(data["segment"], (list, tuple)) and not data["segment"]):
            raise ValueError("Expected at least one [[segment]] table in the model, got none")
        if not isinstance(data["segment"], (list, tuple)) or not all(
            isinstance(raw, Mapping) for raw in data["segment"]
        ):
            raise ValueError(
                f"Expected [[segment]] tables (a list of tables) for model key 'segment', "
                f"got {_short(data['segment'])}"
            )
        root_position = None
        if "root_position" in data:
            if not _is_real_vector(data["root_position"], (dim,)) or not np.all(
                np.isfinite(data["root_position"])
            ):
                raise ValueError(
                    f"Expected {dim} finite numbers for model key 'root_position' (the model is {dim}-D), "
                    f"got {_short(data['root_position'])}"
                )
            root_position = data["root_position"]
        root_rotation = _rotation_from_dict(data, "root_rotation", "root_euler", "root_deg", "the model")
        segments = [_segment_from_dict(i, raw, dim) for i, raw in enumerate(data["segment"])]
        return cls(
            segments,
            root=data.get("root", "root"),
            dim=dim,
            name=data.get("name", "linkage"),
            unit=data.get("unit", "mm"),
            root_position=root_position,
            root_rotation=root_rotation,
        )

    @classmethod
    def from_toml(cls, path: str | Path) -> Linkage:
        """Load a linkage from a TOML model file.

        The file has top-level keys ``name``, ``dim`` (2 or 3), ``unit``, ``root``
        and one ``[[segment]]`` table per segment, root outwards, with keys
        ``name``, ``point`` (distal point), ``length``, ``direction``, ``axes``
        (e.g. ``"ZXY"``), ``angles`` (names), optional ``limits_deg``
        (``[[lo, hi], ...]`` in degrees) and an optional fixed offset rotation
        given by ``offset_euler`` (scipy convention, e.g. ``"ZX"``) and
        ``offset_deg``. A tree: ``parent`` (the proximal point, default the
        previous segment's distal point); slides: ``slides`` (e.g. ``"XYZ"``),
        ``slide_names``, ``slide_limits`` (``[[lo, hi], ...]`` in the length
        unit); a placed root: top-level ``root_position`` and ``root_euler`` +
        ``root_deg`` or ``root_rotation`` (3x3). See ``examples/planar3.toml``
        and ``examples/tree_floating.toml``.
        """
        if sys.version_info >= (3, 11):
            import tomllib
        else:  # pragma: no cover
            import tomli as tomllib
        path = Path(path)
        if not path.is_file():
            raise ValueError(f"Expected an existing model file, got {str(path)!r}")
        try:
            with path.open("rb") as fh:
                data = tomllib.load(fh)
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"Invalid TOML in model file {str(path)!r}: {exc}") from None
        except RecursionError:
            raise ValueError(f"Invalid TOML in model file {str(path)!r}: nested too deeply") from None
        try:
            return cls.from_dict(data)
        except ValueError as exc:
            raise ValueError(f"In model file {str(path)!r}: {exc}") from None

    def to_toml(self, path: str | Path) -> None:
        """Write the linkage as a TOML model file (atomically; read back with :meth:`from_toml`)."""
        from .io.toml import write_toml

        write_toml(path, self)

    @classmethod
    def from_urdf(cls, path: str | Path, **kwargs: Any) -> Linkage:
        """Load a linkage from a URDF file (see :func:`rectipose.io.linkage_from_urdf`)."""
        from .io.urdf import linkage_from_urdf

        return linkage_from_urdf(path, **kwargs)

    @classmethod
    def from_mjcf(cls, source: Any, **kwargs: Any) -> Linkage:
        """Load a linkage from an MJCF file or ``mujoco.MjModel`` (:func:`rectipose.io.linkage_from_mjcf`)."""
        from .io.mjcf import linkage_from_mjcf

        return linkage_from_mjcf(source, **kwargs)

    @classmethod
    def from_bvh(cls, path: str | Path, **kwargs: Any) -> Linkage:
        """Load the skeleton of a BVH file (see :func:`rectipose.io.read_bvh` for its frames)."""
        from .io.bvh import linkage_from_bvh

        return linkage_from_bvh(path, **kwargs)

    @classmethod
    def from_file(cls, path: str | Path) -> Linkage:
        """Load a linkage from a model file by suffix: ``.toml``, ``.urdf``, ``.xml``/``.mjcf``, ``.bvh``."""
        from .io import load_file

        return load_file(path)


_SEGMENT_KEYS = (
    "name",
    "point",
    "length",
    "direction",
    "axes",
    "angles",
    "limits_deg",
    "limits",
    "offset",
    "offset_euler",
    "offset_deg",
    "parent",
    "slides",
    "slide_names",
    "slide_limits",
)


def _rotation_from_dict(raw: Mapping[str, Any], key: str, euler: str, deg: str, where: str) -> Any:
    """A rotation given as ``key`` (3x3) or as ``euler`` + ``deg``; ``None`` when absent."""
    if key in raw and euler in raw:
        raise ValueError(f"Expected one of {key!r} or {euler!r} in {where}, got both")
    if deg in raw and euler not in raw:
        raise ValueError(f"Expected key {euler!r} with {deg!r} in {where}, got {sorted(raw)}")
    if key in raw:
        if not _is_real_matrix(raw[key], 3) or len(raw[key]) != 3:
            raise ValueError(
                f"Expected a 3x3 rotation matrix (3 rows of 3 numbers) for key {key!r} in {where}, "
                f"got {_short(raw[key])}"
            )
        return raw[key]
    if euler not in raw:
        return None
    seq = raw[euler]
    if not isinstance(seq, str) or not re.fullmatch(r"[XYZ]{1,3}|[xyz]{1,3}", seq):
        raise ValueError(
            f"Expected an Euler sequence such as 'ZX' (1-3 letters of XYZ, or of xyz) for key {euler!r} "
            f"in {where}, got {_short(seq)}"
        )
    angles = raw.get(deg, [0.0] * len(seq))
    if _is_real(angles) and len(seq) == 1:
        angles = [angles]
    if not _is_real_vector(angles, (len(seq),)) or not np.all(np.isfinite(angles)):
        raise ValueError(
            f"Expected {len(seq)} finite angle(s) in degrees for key {deg!r} in {where} "
            f"(one per letter of {euler} {seq!r}), got {_short(raw.get(deg))}"
        )
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler(seq, angles, degrees=True).as_matrix()


def _segment_from_dict(i: int, raw: Mapping[str, Any], dim: int) -> Segment:
    """One ``[[segment]]`` table of a model, every key checked (errors name the segment and key)."""
    name = raw.get("name")
    where = f"segment {i}" + (f" ({name!r})" if isinstance(name, str) else "")

    def bad(key: str, what: str) -> ValueError:
        return ValueError(f"Expected {what} for key {key!r} in {where}, got {_short(raw[key])}")

    unknown = set(raw) - set(_SEGMENT_KEYS)
    if unknown:
        raise ValueError(
            f"Unknown key(s) {sorted(unknown)} in {where}: valid keys are {sorted(_SEGMENT_KEYS)}"
        )
    for req in ("name", "point", "length"):
        if req not in raw:
            raise ValueError(f"Expected key {req!r} in {where}, got {sorted(raw)}")
    for key in ("name", "point"):
        if not isinstance(raw[key], str) or not raw[key]:
            raise bad(key, "a non-empty string")
    if not _is_real(raw["length"]) or not (0 <= raw["length"] < np.inf):
        raise bad("length", "a finite non-negative number")
    sizes = (2,) if dim == 2 else (2, 3)
    if "direction" in raw and not _is_real_vector(raw["direction"], sizes):
        raise bad("direction", f"a list of {' or '.join(map(str, sizes))} numbers (the model is {dim}-D)")

    def check_axes(key: str, example: str) -> None:
        value = raw[key]
        ok = isinstance(value, str) or (
            isinstance(value, list)
            and (
                _is_real_vector(value, (3,))
                or all(isinstance(a, str) or _is_real_vector(a, (3,)) for a in value)
            )
        )
        if not ok:
            raise bad(key, f"a string such as {example!r} or a list of axis letters or 3-vectors")

    def check_names(key: str, what: str) -> None:
        value = raw[key]
        if not (isinstance(value, str) and value) and not (
            isinstance(value, list) and all(isinstance(a, str) and a for a in value)
        ):
            raise bad(key, f"a list of {what} names (non-empty strings)")

    def read_limits(key: str, what: str) -> np.ndarray:
        value = raw[key]
        if _is_real_vector(value, (2,)):
            value = [value]
        if not _is_real_matrix(value, 2):
            raise bad(key, f"a list of [lower, upper] pairs of numbers{what}")
        arr = np.array(value, dtype=float).reshape(-1, 2)
        if np.any(np.isnan(arr)):
            raise bad(key, "limits without NaN")
        return arr

    if "axes" in raw:
        check_axes("axes", "ZXY")
    if "angles" in raw:
        check_names("angles", "angle")
    if "limits" in raw and "limits_deg" in raw:
        raise ValueError(f"Expected one of 'limits' (radians) or 'limits_deg' in {where}, got both")
    limits = None
    if "limits" in raw:
        limits = read_limits("limits", ", one per axis")
    if "limits_deg" in raw:
        limits = np.deg2rad(read_limits("limits_deg", ", one per axis"))
    if "offset" in raw and "offset_euler" in raw:
        raise ValueError(f"Expected one of 'offset' or 'offset_euler' in {where}, got both")
    if "offset_deg" in raw and "offset_euler" not in raw:
        raise ValueError(f"Expected key 'offset_euler' with 'offset_deg' in {where}, got {sorted(raw)}")
    offset = None
    if "offset" in raw:
        if not _is_real_matrix(raw["offset"], 3) or len(raw["offset"]) != 3:
            raise bad("offset", "a 3x3 rotation matrix (3 rows of 3 numbers)")
        offset = raw["offset"]
    if "offset_euler" in raw:
        seq = raw["offset_euler"]
        if not isinstance(seq, str) or not re.fullmatch(r"[XYZ]{1,3}|[xyz]{1,3}", seq):
            raise bad("offset_euler", "an Euler sequence such as 'ZX' (1-3 letters of XYZ, or of xyz)")
        deg = raw.get("offset_deg", [0.0] * len(seq))
        if _is_real(deg) and len(seq) == 1:
            deg = [deg]
        if not _is_real_vector(deg, (len(seq),)) or not np.all(np.isfinite(deg)):
            raise ValueError(
                f"Expected {len(seq)} finite angle(s) in degrees for key 'offset_deg' in {where} "
                f"(one per letter of offset_euler {seq!r}), got {_short(raw.get('offset_deg'))}"
            )
        from scipy.spatial.transform import Rotation

        offset = Rotation.from_euler(seq, deg, degrees=True).as_matrix()
    if "parent" in raw and (not isinstance(raw["parent"], str) or not raw["parent"]):
        raise bad("parent", "a point name (a non-empty string)")
    if "slides" in raw:
        check_axes("slides", "XYZ")
    if "slide_names" in raw:
        check_names("slide_names", "slide")
    slide_limits = None
    if "slide_limits" in raw:
        slide_limits = read_limits("slide_limits", " (length unit), one a slide")
    try:
        return Segment(
            name=raw["name"],
            point=raw["point"],
            length=raw["length"],
            direction=raw.get("direction", (1.0, 0.0, 0.0)),
            axes=raw.get("axes", "Z"),
            angles=raw.get("angles"),
            limits=limits,
            offset=offset,
            parent=raw.get("parent"),
            slides=raw.get("slides"),
            slide_names=raw.get("slide_names"),
            slide_limits=slide_limits,
        )
    except ValueError as exc:
        raise ValueError(f"In {where}: {exc}") from None
