"""Figures: a posture with its point ellipsoids, and a cloud of sampled postures.

Matplotlib is imported lazily (the ``plot`` extra). Every function takes
``ax=None`` (a new figure with 3-D axes for a 3-D linkage) and returns the axes.
In 3-D, ``up`` names the model axis drawn vertically (``"y"`` for the ISB
frames of the built-in human models, where ``Y`` is superior). The axes
remember it: a later call on the same axes with ``up=None`` (the default)
draws in the same frame, and the equal-aspect limits grow to hold everything
drawn on them.

A stick figure draws one line per segment, from its proximal (parent) point
to its distal point, so a kinematic tree's branches each start at their
branch point. The tree is the ``linkage`` (or ``parents``) passed in, else
the linkage a :class:`~rectipose.Rectification` was computed for; plain
point arrays without either are drawn as a serial chain (points joined in
order), as before trees existed.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .rectify import Rectification

#: File suffixes every figure output accepts (formats matplotlib writes without extra software).
FIGURE_SUFFIXES = (".png", ".pdf", ".svg")


def check_figure_path(path: Any, what: str = "a figure path") -> str:
    """Check that a figure output path ends in one of :data:`FIGURE_SUFFIXES`.

    Parameters
    ----------
    path : str or path
    what : str
        How the error message names the path (e.g. ``"a --plot path"``).

    Returns
    -------
    path : str

    Raises
    ------
    ValueError
        For any other suffix (the format matplotlib infers from the name).
    """
    from ._output import check_suffix

    return check_suffix(path, what, FIGURE_SUFFIXES)


def _axes(ax: Any, dim: int) -> Any:
    import matplotlib.pyplot as plt

    if ax is not None:
        return ax
    fig = plt.figure(figsize=(6, 6))
    ax = fig.add_subplot(projection="3d") if dim == 3 else fig.add_subplot()
    if dim == 2:
        ax.set_aspect("equal")
    return ax


def _points(obj: Any, index: Any) -> tuple[np.ndarray, Rectification | None]:
    if isinstance(obj, Rectification):
        if obj.points is None:
            raise ValueError("Expected a linkage rectification with points, got rectify_function's")
        pts = obj.points if index is None else obj.points[index]
        return np.asarray(pts), obj
    return np.asarray(obj, dtype=float), None


def _parents(linkage: Any, parents: Any, res: Rectification | None, n_points: int) -> np.ndarray | None:
    """Each segment's proximal point index, shape (n_points - 1,), or None for a serial chain."""
    if linkage is not None and parents is not None:
        raise ValueError("Expected linkage or parents, not both, got both")
    if parents is None:
        if linkage is None and res is not None:
            linkage = res._extra.get("linkage")
        if linkage is None:
            return None
        if not hasattr(linkage, "parents") or not hasattr(linkage, "n_points"):
            raise ValueError(f"Expected linkage to be a rectipose.Linkage, got {type(linkage).__name__}")
        if linkage.n_points != n_points:
            raise ValueError(
                f"Expected linkage with {n_points} points (the points drawn), got {linkage.n_points} "
                f"({linkage.name!r})"
            )
        parents = linkage.parents
    arr = np.asarray(parents)
    if arr.shape != (n_points - 1,) or (arr.size and not np.issubdtype(arr.dtype, np.integer)):
        raise ValueError(
            f"Expected parents as integers with shape ({n_points - 1},) (one per segment), "
            f"got {arr.dtype} array with shape {arr.shape}"
        )
    bad = np.flatnonzero((arr < 0) | (arr > np.arange(arr.size)))
    if bad.size:
        i = int(bad[0])
        raise ValueError(
            f"Expected parents[{i}] to be a point index in [0, {i}] (the root or an earlier "
            f"segment's distal point), got {int(arr[i])}"
        )
    if np.array_equal(arr, np.arange(arr.size)):
        return None
    return arr.astype(int)


def _chains(parents: np.ndarray | None, n_points: int) -> list[list[int]]:
    """Point indices of the polylines drawing every segment once, parent to distal point.

    A serial chain is one polyline through every point in order; a tree starts a new
    polyline at each segment that does not continue the previous segment.
    """
    if parents is None:
        return [list(range(n_points))]
    chains: list[list[int]] = []
    for i, parent in enumerate(parents):
        if chains and chains[-1][-1] == parent:
            chains[-1].append(i + 1)
        else:
            chains.append([int(parent), i + 1])
    return chains or [[0]]


def _segment_lines(pts: np.ndarray, chains: list[list[int]]) -> list[np.ndarray]:
    """The vertices of each polyline; in a tree, zero-length segments skipped (their point stays a vertex).

    A serial chain (one polyline through every point) is drawn exactly as before trees existed.
    """
    if len(chains) == 1 and chains[0] == list(range(len(pts))):
        return [pts]
    lines = []
    for chain in chains:
        keep = [chain[0]]
        for k in chain[1:]:
            if not np.array_equal(pts[k], pts[keep[-1]]):
                keep.append(k)
        lines.append(pts[keep])
    return lines


_ORDER = {"z": (0, 1, 2), "y": (2, 0, 1), "x": (1, 2, 0)}


def _order(up: str) -> tuple[int, int, int]:
    if up not in _ORDER:
        raise ValueError(f"Expected up in {sorted(_ORDER)}, got {up!r}")
    return _ORDER[up]


def _frame_up(ax: Any, up: str | None) -> str:
    """The vertical model axis for drawing on ``ax``: the one it already uses, else ``up`` or "z"."""
    drawn = getattr(ax, "_rectipose_up", None) if ax is not None else None
    if up is None:
        return drawn or "z"
    _order(up)
    if drawn is not None and up != drawn:
        raise ValueError(f"Expected up={drawn!r} (the frame already drawn on these axes) or None, got {up!r}")
    return up


def _label_3d(ax: Any, order: tuple[int, int, int]) -> None:
    names = "xyz"
    ax.set_xlabel(names[order[0]])
    ax.set_ylabel(names[order[1]])
    ax.set_zlabel(names[order[2]])


def _set_equal_3d(ax: Any, pts: np.ndarray, up: str) -> None:
    """Equal-aspect limits holding ``pts`` and everything rectipose drew on ``ax`` before."""
    lo, hi = pts.reshape(-1, 3).min(0), pts.reshape(-1, 3).max(0)
    drawn = getattr(ax, "_rectipose_bounds", None)
    if drawn is not None:
        lo, hi = np.minimum(lo, drawn[0]), np.maximum(hi, drawn[1])
    ax._rectipose_bounds = (lo, hi)
    ax._rectipose_up = up
    centre, half = (lo + hi) / 2, max((hi - lo).max() / 2, 1e-9)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)


def posture(
    posture: Rectification | np.ndarray,
    *,
    index: Any = None,
    ellipsoids: bool = True,
    level: float = 0.95,
    names: tuple[str, ...] | None = None,
    ax: Any = None,
    color: str = "C0",
    label: str | None = None,
    up: str | None = None,
    linkage: Any = None,
    parents: Any = None,
) -> Any:
    """Draw one posture as a stick figure, with the confidence ellipsoid of each point.

    Parameters
    ----------
    posture : Rectification or array_like, shape (n_points, dim)
        A rectification (``index`` picks the posture of a batch) or point coordinates.
    index : int or tuple, optional
        Batch index into a batched rectification.
    ellipsoids : bool, default True
        Draw the ``level`` ellipsoids (ellipses in 2-D) of ``posture.point_cov``.
    level : float, default 0.95
    names : tuple of str, optional
        Point names to annotate.
    ax : matplotlib Axes, optional
    color : str, default "C0"
    label : str, optional
    up : {"z", "y", "x"}, optional
        Model axis drawn vertically in 3-D (``"y"`` for the built-in human
        models). Default: the frame ``ax`` was drawn in by rectipose before,
        else ``"z"``.
    linkage : Linkage, optional
        The linkage the points belong to: each segment is drawn from its parent
        point to its distal point (``linkage.parents``), so the branches of a
        tree start at their branch point. Default: the linkage of a
        rectification, else (point arrays) a serial chain, points joined in order.
    parents : array_like of int, shape (n_points - 1,), optional
        Instead of ``linkage``: the index of each segment's proximal point
        (``parents[i] <= i``; segment ``i`` ends at point ``i + 1``).

    Returns
    -------
    ax : matplotlib Axes
    """
    pts, res = _points(posture, index)
    if pts.ndim != 2 or pts.shape[-1] not in (2, 3):
        raise ValueError(f"Expected one posture's points with shape (n_points, 2|3), got {pts.shape}")
    dim = pts.shape[-1]
    up = _frame_up(ax, up) if dim == 3 else "z"
    order = _order(up) if dim == 3 else (0, 1)
    pts = pts[:, list(order)]
    chains = _chains(_parents(linkage, parents, res, len(pts)), len(pts))
    ax = _axes(ax, dim)
    for k, line in enumerate(_segment_lines(pts, chains)):
        ax.plot(*line.T, "-o", color=color, label=label if k == 0 else "_nolegend_", lw=2, ms=4)
    if names is not None:
        for name, p in zip(names, pts):
            ax.text(*p, f" {name}", fontsize=8)
    if ellipsoids and res is not None:
        axes_len, dirs = res.point_ellipsoids(level)
        if index is not None:
            axes_len, dirs = axes_len[index], dirs[index]
        dirs = dirs[..., list(order), :]
        t = np.linspace(0, 2 * np.pi, 40)
        for centre, semi, vec in zip(pts, axes_len, dirs):
            if not np.all(np.isfinite(semi)) or semi.max() <= 0:
                continue
            if dim == 2:
                ring = centre[:, None] + (vec * semi) @ np.stack([np.cos(t), np.sin(t)])
                ax.plot(*ring, color=color, lw=0.8, alpha=0.7)
            else:
                u, v = np.meshgrid(t, np.linspace(0, np.pi, 20))
                sphere = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)])
                shell = np.einsum("ij,jkl->ikl", vec * semi, sphere) + centre[:, None, None]
                ax.plot_wireframe(*shell, color=color, lw=0.3, alpha=0.4)
    if dim == 3:
        _set_equal_3d(ax, pts, up)
        _label_3d(ax, order)
    return ax


def cloud(
    points: np.ndarray,
    *,
    ax: Any = None,
    color: str = "C1",
    alpha: float = 0.15,
    max_postures: int = 200,
    up: str | None = None,
    linkage: Any = None,
    parents: Any = None,
) -> Any:
    """Draw a cloud of postures (e.g. from :func:`rectipose.sample`) as faint stick figures.

    Parameters
    ----------
    points : array_like, shape (n, n_points, dim)
        Point coordinates of each posture (``linkage.forward(samples)``).
    ax : matplotlib Axes, optional
    color : str, default "C1"
    alpha : float, default 0.15
    max_postures : int, default 200
        At most this many postures are drawn (evenly spaced), for legibility.
    up : {"z", "y", "x"}, optional
        Model axis drawn vertically in 3-D. Default: the frame ``ax`` was drawn
        in by rectipose before (e.g. by :func:`posture` with ``up="y"``), else ``"z"``.
    linkage : Linkage, optional
        The linkage the points belong to: each segment is drawn from its parent
        point to its distal point (``linkage.parents``), so the branches of a
        tree start at their branch point. Default: a serial chain, points
        joined in order.
    parents : array_like of int, shape (n_points - 1,), optional
        Instead of ``linkage``: the index of each segment's proximal point
        (``parents[i] <= i``; segment ``i`` ends at point ``i + 1``).

    Returns
    -------
    ax : matplotlib Axes
    """
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 3 or pts.shape[-1] not in (2, 3):
        raise ValueError(f"Expected points with shape (n, n_points, 2|3), got {pts.shape}")
    chains = _chains(_parents(linkage, parents, None, pts.shape[1]), pts.shape[1])
    pts = pts[np.all(np.isfinite(pts), axis=(1, 2))]
    if pts.shape[-1] == 3:
        up = _frame_up(ax, up)
        pts = pts[..., list(_order(up))]
    step = max(1, len(pts) // max_postures)
    ax = _axes(ax, pts.shape[-1])
    for p in pts[::step]:
        for line in _segment_lines(p, chains):
            ax.plot(*line.T, "-", color=color, alpha=alpha, lw=1)
    if pts.shape[-1] == 3 and len(pts):
        _set_equal_3d(ax, pts, up)
        _label_3d(ax, _order(up))
    return ax
