"""Column conventions of posture tables: which column holds what.

For a linkage with angles ``A``, segments ``S`` and points ``P`` (root first)
a posture table has one row per posture and these columns (``<dim>`` axes are
``x, y`` for a 2-D linkage and ``x, y, z`` for a 3-D one):

============================  =====================================================
column                        meaning
============================  =====================================================
``<angle>``                   joint angle, degrees (radians with ``degrees=False``)
``<slide>``                   joint slide (translational coordinate), linkage unit
                              (never converted); angles and slides are the
                              linkage's ``coordinate_names``
``<segment>``                 optional per-row segment length, linkage unit
``<point>_target_<axis>``     target of a constrained coordinate (rectify input):
                              the constrained coordinates of a point are exactly
                              the target columns present for it (all axes: the
                              whole point; some, e.g. only ``hand_target_z``:
                              only those coordinates, the others stay free)
``<point>_<axis>``            point coordinates: fit input; forward/rectify output
``<angle>_rectified``         rectified angle, same unit as the input angles
``converged``                 rectify diagnostics, per row: constraint(s) met
``iterations``                rectify: updates applied
``residual_<unit>``           rectify: the miss, the Euclidean norm over all
                              constrained coordinates of all constrained points
``mahalanobis``               rectify: Mahalanobis distance of the rectified
                              angles from the prediction
``status``                    rectify: ``ok`` or the reason the row was not solved
``outside_limits``            rectify: the prediction lies outside the model's
                              range of motion (checked with or without
                              ``--limits``; False for a model without limits)
``rectified_outside_limits``  rectify: the rectified posture lies outside it
============================  =====================================================

Functions here only name and look up columns; they never read cells.
"""

from __future__ import annotations

import difflib
from collections.abc import Sequence

from .._validation import closest_names
from ..linkage import Linkage

AXES = ("x", "y", "z")

#: Suffix of the target columns: ``<point>_target_x``.
TARGET = "_target"
#: Suffix of rectified angles: ``<angle>_rectified``.
RECTIFIED = "_rectified"


def axes(linkage: Linkage) -> tuple[str, ...]:
    """Coordinate axis names of the linkage: ``("x", "y")`` or ``("x", "y", "z")``."""
    return AXES[: linkage.dim]


def point_columns(linkage: Linkage, point: str, suffix: str = "") -> list[str]:
    """Coordinate columns of one point: ``<point><suffix>_x``, ``_y`` (and ``_z`` in 3-D)."""
    return [f"{point}{suffix}_{ax}" for ax in axes(linkage)]


def all_point_columns(linkage: Linkage, suffix: str = "") -> list[str]:
    """Coordinate columns of every point, root first, axes fastest."""
    return [c for p in linkage.point_names for c in point_columns(linkage, p, suffix)]


def target_columns(linkage: Linkage, point: str) -> list[str]:
    """Target columns of one point: ``<point>_target_x``, ..."""
    return point_columns(linkage, point, TARGET)


def target_axes(linkage: Linkage, point: str, columns: Sequence[str]) -> list[str]:
    """The axes of ``point`` that have a target column ``<point>_target_<axis>`` in ``columns``."""
    present = set(columns)
    return [ax for ax in axes(linkage) if f"{point}{TARGET}_{ax}" in present]


def length_unit_suffix(linkage: Linkage) -> str:
    """The linkage unit as a column-name suffix (``"mm"`` for the built-in models)."""
    unit = "".join(ch if ch.isalnum() else "_" for ch in linkage.unit.strip()) or "units"
    return unit


def _closest(name: str, columns: Sequence[str]) -> str | None:
    close = difflib.get_close_matches(name, [str(c) for c in columns], n=1, cutoff=0.6)
    return close[0] if close else None


def _shown(columns: Sequence[str], limit: int = 12) -> str:
    cols = [str(c) for c in columns]
    more = f", ... ({len(cols)} columns)" if len(cols) > limit else ""
    return ", ".join(repr(c) for c in cols[:limit]) + more


def require_columns(columns: Sequence[str], needed: Sequence[str], what: str) -> None:
    """Raise a ``ValueError`` naming the first missing column and the closest present one.

    Parameters
    ----------
    columns : sequence of str
        Columns of the table.
    needed : sequence of str
        Columns that must be present.
    what : str
        What the columns are, for the message (e.g. ``"angle column of model 'planar2'"``).
    """
    present = set(columns)
    missing = [c for c in needed if c not in present]
    if not missing:
        return
    first = missing[0]
    unused = [c for c in columns if c not in set(needed)]
    close = _closest(first, unused)
    hint = f"; did you mean {close!r}?" if close else f"; the table has {_shown(columns)}"
    more = f" (and {len(missing) - 1} more: {missing[1:4]})" if len(missing) > 1 else ""
    raise ValueError(f"Missing column {first!r} ({what}){more}{hint}")


def _check_target_names(linkage: Linkage, columns: Sequence[str]) -> None:
    """Refuse columns named like target columns that name no point's axis (e.g. ``hand_target_Z``).

    The constrained coordinates are the target columns present, so a misspelt
    one would silently leave its coordinate free: it is an error instead.
    """
    valid = axes(linkage)
    for col in columns:
        head, sep, tail = str(col).rpartition(f"{TARGET}_")
        if not sep or not head:
            continue
        if head in linkage.point_names:
            if tail not in valid and tail not in AXES:
                close = [f"{head}{TARGET}_{ax}" for ax in valid if ax == tail.lower()]
                hint = f"; did you mean {close[0]!r}?" if close else ""
                raise ValueError(
                    f"Unexpected column {col!r}: target columns of point {head!r} are "
                    f"{target_columns(linkage, head)}{hint}"
                )
        elif tail in AXES:
            raise ValueError(
                f"Unexpected target column {col!r}: unknown point {head!r} of model {linkage.name!r}; "
                f"{closest_names(head, linkage.point_names[1:])}"
            )


def find_target_points(linkage: Linkage, columns: Sequence[str]) -> list[str]:
    """The constrained points: those with ``<point>_target_<axis>`` columns, in point order.

    A point may have target columns for some axes only (a partial target:
    see :func:`target_axes`).

    Raises
    ------
    ValueError
        If no point has target columns (naming a column that looks like a
        misspelt target column, if any), if the root is given a target, if
        a 2-D linkage is given ``_target_z`` columns, if a target column
        appears twice, or if a column named ``<name>_target_<axis>`` names an
        unknown point or axis (a misspelt target column would otherwise leave
        its coordinate free).
    """
    _check_target_names(linkage, columns)
    present = set(columns)
    points = []
    for point in linkage.point_names:
        for ax in AXES:
            col = f"{point}{TARGET}_{ax}"
            count = sum(1 for c in columns if c == col)
            if count > 1:
                raise ValueError(f"Expected target column {col!r} once, got it {count} times")
        if linkage.dim == 2 and f"{point}{TARGET}_z" in present:
            raise ValueError(
                f"Unexpected column '{point}{TARGET}_z': model {linkage.name!r} is 2-D (targets x, y only)"
            )
        if not target_axes(linkage, point, columns):
            continue
        if point == linkage.root:
            raise ValueError(
                f"Unexpected target columns for the root point {point!r} of model {linkage.name!r}, "
                "which is fixed at the origin"
            )
        points.append(point)
    if points:
        return points
    candidates = [c for p in linkage.point_names[1:] for c in target_columns(linkage, p)]
    best = None
    for cand in candidates:
        close = _closest(cand, columns)
        if close is not None:
            ratio = difflib.SequenceMatcher(None, cand, close).ratio()
            if best is None or ratio > best[0]:
                best = (ratio, cand, close)
    example = ", ".join(repr(c) for c in target_columns(linkage, linkage.point_names[-1]))
    hint = f"; column {best[2]!r} looks like a misspelt {best[1]!r}" if best else ""
    raise ValueError(
        f"Missing target columns: expected {example} (or '<point>{TARGET}_x', ... for another point of "
        f"model {linkage.name!r}: {list(linkage.point_names[1:])}), got none{hint}"
    )


def check_collisions(columns: Sequence[str], outputs: Sequence[str], replace: bool) -> list[str]:
    """Input columns that output columns would overwrite.

    Parameters
    ----------
    columns : sequence of str
        Input columns.
    outputs : sequence of str
        Columns the computation appends.
    replace : bool
        Whether colliding input columns may be dropped (the new column is
        appended at the end instead).

    Returns
    -------
    dropped : list of str
        Input columns to drop (empty unless ``replace``).

    Raises
    ------
    ValueError
        If an output column exists in the input and ``replace`` is false.
    """
    present = set(columns)
    clash = [c for c in outputs if c in present]
    if clash and not replace:
        raise ValueError(
            f"Output column {clash[0]!r} already exists in the input"
            f"{f' (and {len(clash) - 1} more)' if len(clash) > 1 else ''}; rename or drop it, or "
            "replace it (replace=True, --replace)"
        )
    return clash
