"""Postures out in OpenSim's formats: a motion (``.mot``) and a marker file (``.trc``).

- :func:`~rectipose.io.write_mot`: coordinates as an OpenSim motion (Storage) file: the
  header OpenSim writes itself (name, ``version=1``, ``nRows``, ``nColumns``
  counting the ``time`` column, ``inDegrees=yes``, ``endheader``), then a
  tab-separated table with a ``time`` column and one column per coordinate,
  named by the linkage's coordinate names; angles in degrees, slides in the
  linkage's unit (OpenSim expects metres: a model read from URDF or MJCF is in
  metres).
- :func:`~rectipose.io.write_trc`: point positions as a Motion Analysis / OpenSim marker
  file: the three header lines (``PathFileType 4 (X/Y/Z)``, ``DataRate
  CameraRate NumFrames NumMarkers Units OrigDataRate OrigDataStartFrame
  OrigNumFrames`` and their values), the marker names over their ``X<i> Y<i>
  Z<i>`` columns, a blank line, then ``Frame#``, ``Time`` and the
  coordinates, tab-separated; one marker per point, in the linkage's unit.

Both write atomically (nothing half-written is left behind). Rows with a
missing value (e.g. a posture not solved) are written as ``NaN``.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from .._output import check_output, write_text
from .._validation import check_array

__all__ = ["write_mot", "write_trc", "marker_names"]

_AUXILIARY = re.compile(r"\.(joint|frame)\d*$")


def marker_names(linkage) -> list[str]:
    """The points a ``.trc`` file gets by default: all but the auxiliary ones (``<frame>.joint``...)."""
    return [p for p in linkage.point_names if not _AUXILIARY.search(p)]


def _time(time: Any, n: int, rate: float | None) -> np.ndarray:
    if time is None:
        return np.arange(n) / (rate or 1.0)
    t = check_array(time, "time").reshape(-1)
    if t.shape != (n,) or not np.all(np.isfinite(t)):
        raise ValueError(
            f"Expected time of shape ({n},) with finite values (one per frame), got {np.shape(time)}"
        )
    if n > 1 and np.any(np.diff(t) <= 0):
        raise ValueError("Expected increasing time values (one per frame)")
    return t


def _fmt(x: float) -> str:
    return "NaN" if np.isnan(x) else f"{x:.10g}"


def write_mot(
    path: str | os.PathLike, linkage, theta: Any, time: Any = None, *, name: str | None = None
) -> None:
    """Write coordinates as an OpenSim motion file (``.mot``, degrees).

    Parameters
    ----------
    path : str or path
        The ``.mot`` file.
    linkage : Linkage
        Gives the column names (``coordinate_names``) and which are slides.
    theta : array_like, shape (n_frames, dof) or (dof,)
        Radians for angles, the linkage's unit for slides.
    time : array_like, shape (n_frames,), optional
        Increasing times, seconds (default: 0, 1, 2, ...).
    name : str, optional
        The first header line, the motion's name in OpenSim (default: the file's stem).
    """
    check_output(path, "motion output", (".mot",))
    theta = np.atleast_2d(check_array(theta, "theta", last=linkage.dof))
    if theta.ndim != 2:
        raise ValueError(f"Expected theta of shape (n_frames, {linkage.dof}), got shape {theta.shape}")
    n = theta.shape[0]
    t = _time(time, n, None)
    values = np.where(linkage.is_slide, theta, np.rad2deg(theta))
    header = [
        name or Path(path).stem,
        "version=1",
        f"nRows={n}",
        f"nColumns={linkage.dof + 1}",
        "inDegrees=yes",
        "",
        f"Units are S.I. units (second, meters, Newtons, ...); slides in {linkage.unit}",
        "If the header above contains a line with 'inDegrees', this indicates whether rotational values "
        "are in degrees (yes) or radians (no).",
        "",
        "endheader",
        "\t".join(["time", *linkage.coordinate_names]),
    ]
    rows = ["\t".join([_fmt(ti), *map(_fmt, row)]) for ti, row in zip(t, values)]
    write_text(path, "\n".join(header + rows) + "\n", "motion output")


def write_trc(
    path: str | os.PathLike,
    linkage,
    points: Any,
    time: Any = None,
    *,
    rate: float | None = None,
    markers: list[str] | None = None,
) -> None:
    """Write point positions as a marker file (``.trc``), one marker per point.

    Parameters
    ----------
    path : str or path
        The ``.trc`` file.
    linkage : Linkage
        Gives the point names and the unit.
    points : array_like, shape (n_frames, n_points, dim) or (n_points, dim)
        Positions of ``linkage.point_names``, as :meth:`~rectipose.Linkage.forward` returns them
        (a 2-D linkage gets ``Z = 0``).
    time : array_like, shape (n_frames,), optional
        Increasing times, seconds (default: ``frame / rate``).
    rate : float, optional
        Frames per second for ``DataRate`` (default: from ``time`` if evenly spaced, else 1).
    markers : list of str, optional
        The points to write (default: :func:`~rectipose.io.marker_names`, all but the auxiliary ones).
    """
    from .._validation import check_name

    check_output(path, "marker output", (".trc",))
    pts = check_array(points, "points", last=linkage.dim)
    if pts.ndim == 2:
        pts = pts[None]
    if pts.ndim != 3 or pts.shape[1] != linkage.n_points:
        raise ValueError(
            f"Expected points of shape (n_frames, {linkage.n_points}, {linkage.dim}), "
            f"got shape {np.shape(points)}"
        )
    if rate is not None and not (isinstance(rate, (int, float)) and not isinstance(rate, bool) and rate > 0):
        raise ValueError(f"Expected a positive rate (frames per second), got {rate!r}")
    n = pts.shape[0]
    t = _time(time, n, rate)
    if rate is None:
        steps = np.diff(t)
        rate = float(1.0 / steps[0]) if n > 1 and np.allclose(steps, steps[0], rtol=1e-9) else 1.0
    names = (
        marker_names(linkage)
        if markers is None
        else [check_name(m, linkage.point_names, "point") for m in markers]
    )
    index = [linkage.point_names.index(m) for m in names]
    xyz = np.zeros((n, len(index), 3))
    xyz[..., : linkage.dim] = pts[:, index]
    lines = [
        f"PathFileType\t4\t(X/Y/Z)\t{Path(path).name}",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
        f"{rate:g}\t{rate:g}\t{n}\t{len(names)}\t{linkage.unit}\t{rate:g}\t1\t{n}",
        "\t".join(["Frame#", "Time", *(f"{m}\t\t" for m in names)]).rstrip("\t"),
        "\t".join(["", "", *(f"X{i}\tY{i}\tZ{i}" for i in range(1, len(names) + 1))]),
        "",
    ]
    for f in range(n):
        lines.append("\t".join([str(f + 1), _fmt(t[f]), *map(_fmt, xyz[f].reshape(-1))]))
    write_text(path, "\n".join(lines) + "\n", "marker output")
