"""OpenSim's motion (``.mot``) and marker (``.trc``) files, out and back in.

- :func:`~rectipose.io.write_mot` / :func:`~rectipose.io.read_mot`: coordinates as an
  OpenSim motion (Storage) file: the header OpenSim writes itself (name,
  ``version=1``, ``nRows``, ``nColumns`` counting the ``time`` column,
  ``inDegrees=yes``, ``endheader``), then a tab-separated table with a ``time``
  column and one column per coordinate, named by the linkage's coordinate names.
  Angles are in degrees and translations (slides) in **metres**, whatever the
  linkage's unit: OpenSim's models are in metres, its ``inDegrees`` flag
  converts only the rotational coordinates, and its motion header says "Units
  are S.I. units (second, meters, Newtons, ...)" (OpenSim documentation,
  "Motion (.mot) Files" and "Storage (.sto) Files"). Slides are therefore
  converted from the linkage's unit (``m``, ``cm`` or ``mm``); a linkage with
  slides in any other unit is refused rather than written wrong.
- :func:`~rectipose.io.write_trc` / :func:`~rectipose.io.read_trc`: point positions as
  a Motion Analysis / OpenSim marker file: the three header lines
  (``PathFileType 4 (X/Y/Z) <file>``, the keys ``DataRate CameraRate NumFrames
  NumMarkers Units OrigDataRate OrigDataStartFrame OrigNumFrames`` and their
  values), the marker names over their ``X<i> Y<i> Z<i>`` columns, a blank
  line, then ``Frame#``, ``Time`` and the coordinates, tab-separated (OpenSim
  documentation, "Marker (.trc) Files"; opensim-core's ``TRCFileAdapter``).
  One marker per point, in the linkage's unit, which ``Units`` names: ``mm``,
  ``cm`` or ``m``, the length units OpenSim's ``Units`` class reads
  (opensim-core ``OpenSim/Common/Units.cpp``); OpenSim scales markers to the
  model's unit itself.

The writers write atomically (nothing half-written is left behind); rows with a
missing value (e.g. a posture not solved) are written as ``NaN``. The readers
raise one ``ValueError`` naming the file and the line for a malformed file.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._output import check_output, write_text
from .._validation import check_array, read_text_file

__all__ = [
    "write_mot",
    "write_trc",
    "read_mot",
    "read_trc",
    "MotFile",
    "TrcFile",
    "marker_names",
    "opensim_unit",
    "METRES_PER_UNIT",
]

_AUXILIARY = re.compile(r"\.(joint|frame)\d*$")

#: Metres per length unit, for the units OpenSim reads (``mm``, ``cm``, ``m``).
METRES_PER_UNIT = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}

# The spellings OpenSim's Units class accepts (MM, MILLIMETERS, mm, millimeters, ...), any case,
# and the British ones.
_SPELLINGS = {
    **{s: "mm" for s in ("mm", "millimeter", "millimeters", "millimetre", "millimetres")},
    **{s: "cm" for s in ("cm", "centimeter", "centimeters", "centimetre", "centimetres")},
    **{s: "m" for s in ("m", "meter", "meters", "metre", "metres")},
}

_UNIT_HINT = (
    "give the model one of the length units OpenSim reads, m, cm or mm (a TOML model's 'unit' key; "
    "a BVH file: read_bvh(unit=...), or --bvh-unit on the command line)"
)

_NAN = frozenset({"nan", "-nan", "+nan"})


def opensim_unit(unit: str) -> str | None:
    """The abbreviation (``"mm"``, ``"cm"``, ``"m"``) of a length unit OpenSim reads, else ``None``.

    Parameters
    ----------
    unit : str
        A unit label, such as ``Linkage.unit``: ``mm``, ``millimeters``, ``CM``, ``meters``, ...
        (the spellings OpenSim's ``Units`` class accepts, in any case, and ``metres``).

    Examples
    --------
    >>> opensim_unit("millimeters"), opensim_unit("M"), opensim_unit("px")
    ('mm', 'm', None)
    """
    return _SPELLINGS.get(str(unit).strip().lower())


def marker_names(linkage) -> list[str]:
    """The points a ``.trc`` file gets by default: all but the auxiliary ones (``<frame>.joint``...)."""
    return [p for p in linkage.point_names if not _AUXILIARY.search(p)]


def check_opensim_output(path: str | os.PathLike, linkage) -> None:
    """Before any work: whether ``linkage`` can be written as the ``.mot`` or ``.trc`` ``path``.

    Raises
    ------
    ValueError
        For a ``.mot`` of a linkage with slides, or a ``.trc``, when the linkage's unit is
        not ``m``, ``cm`` or ``mm`` (the message says how to set it); or a ``.mot`` whose
        coordinate names hold whitespace (OpenSim splits its columns on spaces and tabs).
    """
    mot = os.fspath(path).lower().endswith(".mot")
    if mot:
        bad = [c for c in linkage.coordinate_names if not c or re.search(r"\s", c)]
        if bad:
            raise ValueError(
                f"Cannot write coordinate {bad[0]!r} to the OpenSim motion {str(path)!r}: "
                "OpenSim splits a .mot's columns on spaces and tabs"
            )
    if (linkage.has_slides or not mot) and opensim_unit(linkage.unit) is None:
        what = "slides" if mot else "points"
        target = "meters" if mot else "a unit OpenSim reads"
        raise ValueError(
            f"Cannot write the {what} of model {linkage.name!r} (unit {linkage.unit!r}) to "
            f"{str(path)!r} in {target}: {_UNIT_HINT}"
        )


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
    r"""Write coordinates as an OpenSim motion file (``.mot``): angles in degrees, slides in metres.

    Parameters
    ----------
    path : str or path
        The ``.mot`` file.
    linkage : Linkage
        Gives the column names (``coordinate_names``), which are slides, and their unit.
    theta : array_like, shape (n_frames, dof) or (dof,)
        Radians for angles, the linkage's unit for slides (written in metres).
    time : array_like, shape (n_frames,), optional
        Increasing times, seconds (default: 0, 1, 2, ...).
    name : str, optional
        The first header line, the motion's name in OpenSim (default: the file's stem).

    Raises
    ------
    ValueError
        If the linkage has slides and its unit is not ``m``, ``cm`` or ``mm`` (OpenSim wants
        metres: nothing is written rather than a guess), a coordinate name holds whitespace,
        or ``theta``/``time`` do not fit.

    Examples
    --------
    A slide of 25 (cm) is written as 0.25 (m), an angle of 0.5 rad as 28.65 degrees:

    >>> import pathlib, tempfile, rectipose
    >>> seg = rectipose.Segment("rail", "cart", 10.0, axes="Z", angles=["turn"],
    ...                         slides="X", slide_names=["shift"])
    >>> rail = rectipose.Linkage([seg], unit="cm")
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "rail.mot"
    >>> write_mot(path, rail, [25.0, 0.5])
    >>> path.read_text().splitlines()[-2:]
    ['time\tshift\tturn', '0\t0.25\t28.64788976']
    >>> read_mot(path, rail).values
    array([[25. ,  0.5]])
    """
    check_output(path, "motion output", (".mot",))
    check_opensim_output(path, linkage)
    theta = np.atleast_2d(check_array(theta, "theta", last=linkage.dof))
    if theta.ndim != 2:
        raise ValueError(f"Expected theta of shape (n_frames, {linkage.dof}), got shape {theta.shape}")
    n = theta.shape[0]
    t = _time(time, n, None)
    scale = METRES_PER_UNIT[opensim_unit(linkage.unit)] if linkage.has_slides else 1.0  # type: ignore[index]
    values = np.where(linkage.is_slide, theta * scale, np.rad2deg(theta))
    header = [
        name or Path(path).stem,
        "version=1",
        f"nRows={n}",
        f"nColumns={linkage.dof + 1}",
        "inDegrees=yes",
        "",
        "Units are S.I. units (second, meters, Newtons, ...)",
        "If the header above contains a line with 'inDegrees', this indicates whether rotational values "
        "are in degrees (yes) or radians (no).",
    ]
    if linkage.has_slides and opensim_unit(linkage.unit) != "m":
        header.append(f"Translations are in meters (converted from the model's unit, {linkage.unit}).")
    header += ["", "endheader", "\t".join(["time", *linkage.coordinate_names])]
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
    """Write point positions as a marker file (``.trc``), one marker per point, in the linkage's unit.

    Parameters
    ----------
    path : str or path
        The ``.trc`` file.
    linkage : Linkage
        Gives the point names and the unit (``Units``: ``m``, ``cm`` or ``mm``).
    points : array_like, shape (n_frames, n_points, dim) or (n_points, dim)
        Positions of ``linkage.point_names``, as :meth:`~rectipose.Linkage.forward` returns them
        (a 2-D linkage gets ``Z = 0``).
    time : array_like, shape (n_frames,), optional
        Increasing times, seconds (default: ``frame / rate``).
    rate : float, optional
        Frames per second for ``DataRate`` (default: from ``time`` if evenly spaced, else 1).
    markers : list of str, optional
        The points to write (default: :func:`~rectipose.io.marker_names`, all but the auxiliary ones).

    Raises
    ------
    ValueError
        If the linkage's unit is not one OpenSim reads (``m``, ``cm``, ``mm`` and their
        spellings), or the arguments do not fit.
    """
    from .._validation import check_name

    check_output(path, "marker output", (".trc",))
    check_opensim_output(path, linkage)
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
        "\t".join(_TRC_KEYS),
        f"{rate:g}\t{rate:g}\t{n}\t{len(names)}\t{opensim_unit(linkage.unit)}\t{rate:g}\t1\t{n}",
        "\t".join(["Frame#", "Time", *(f"{m}\t\t" for m in names)]).rstrip("\t"),
        "\t".join(["", "", *(f"X{i}\tY{i}\tZ{i}" for i in range(1, len(names) + 1))]),
        "",
    ]
    for f in range(n):
        lines.append("\t".join([str(f + 1), _fmt(t[f]), *map(_fmt, xyz[f].reshape(-1))]))
    write_text(path, "\n".join(lines) + "\n", "marker output")


# ---------------------------------------------------------------------------------------------
# Reading


_TRC_KEYS = (
    "DataRate",
    "CameraRate",
    "NumFrames",
    "NumMarkers",
    "Units",
    "OrigDataRate",
    "OrigDataStartFrame",
    "OrigNumFrames",
)


@dataclass(frozen=True)
class MotFile:
    """An OpenSim motion file as :func:`~rectipose.io.read_mot` read it.

    Attributes
    ----------
    name : str
        The header's first line (the motion's name in OpenSim).
    time : ndarray, shape (n_frames,)
        The ``time`` column, seconds.
    columns : list of str
        The columns after ``time``: the linkage's ``coordinate_names`` when read with a
        linkage, else the file's.
    values : ndarray, shape (n_frames, len(columns))
        With a linkage: its coordinates, radians for angles and the linkage's unit for
        slides (converted from the file's degrees and metres). Without: the numbers as
        in the file (rotations in degrees if ``in_degrees``, translations in metres).
    units : list of str or None
        Each column's unit with a linkage (``"rad"`` or the linkage's unit), else ``None``.
    in_degrees : bool
        Whether the file's rotations are in degrees (its ``inDegrees`` line).
    header : dict of str to str
        The header's ``key=value`` lines (``version``, ``nRows``, ``nColumns``, ``inDegrees``, ...).
    """

    name: str
    time: np.ndarray
    columns: list[str]
    values: np.ndarray
    units: list[str] | None
    in_degrees: bool
    header: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class TrcFile:
    """An OpenSim/Motion Analysis marker file as :func:`~rectipose.io.read_trc` read it.

    Attributes
    ----------
    frames : ndarray of int, shape (n_frames,)
        The ``Frame#`` column.
    time : ndarray, shape (n_frames,)
        The ``Time`` column, seconds.
    markers : list of str
        The marker names, in the file's order.
    points : ndarray, shape (n_frames, n_markers, 3)
        Marker positions in ``unit``; ``NaN`` where the file leaves a marker's cells empty
        (a marker not seen in that frame) or writes ``NaN``.
    unit : str
        ``"mm"``, ``"cm"`` or ``"m"`` (the file's ``Units``, or the unit asked for), or the
        file's ``Units`` as written if OpenSim would not read it either.
    rate : float
        ``DataRate``, frames per second.
    header : dict of str to str
        The eight values of the second and third header lines, by key (``DataRate``, ...).
    """

    frames: np.ndarray
    time: np.ndarray
    markers: list[str]
    points: np.ndarray
    unit: str
    rate: float
    header: dict[str, str] = field(default_factory=dict)


class _Text:
    """A file's lines (numbered from 1) and how its errors name it."""

    def __init__(self, path: str | os.PathLike, kind: str, suffixes: tuple[str, ...]) -> None:
        self.kind = kind
        self.file = repr(os.fspath(path))
        text = read_text_file(path, f"{kind} file", f"{kind} file ({', '.join(suffixes)})")
        self.lines = text.splitlines()

    def error(self, message: str, line: int | None = None) -> ValueError:
        where = f", line {line}" if line is not None else ""
        return ValueError(f"{self.kind} file {self.file}{where}: {message}")

    def cells(self, first: int, labels: list[str], split, *, empty: bool) -> np.ndarray:
        """The numbers of the data lines from index ``first`` on, shape (n_rows, len(labels)).

        One row per line up to the end (trailing blank lines allowed, none between rows);
        ``split`` splits a line into its cells; extra cells must be empty (trailing
        delimiters). ``empty``: an empty cell is ``NaN`` (else an error). Non-numbers are
        errors naming the line and the column.
        """
        import pandas as pd

        width = len(labels)
        last = len(self.lines)
        while last > first and not self.lines[last - 1].strip():
            last -= 1
        rows = []
        for i in range(first, last):
            cells = [c.strip() for c in split(self.lines[i])]
            if not any(cells):
                raise self.error("a blank line between data rows", i + 1)
            if len(cells) < width or any(cells[width:]):
                count = len(cells) if len(cells) < width else width + sum(1 for c in cells[width:] if c)
                names = ", ".join(labels[:3])
                raise self.error(f"expected {width} values ({names}, ...), got {count}", i + 1)
            rows.append(cells[:width])
        if not rows:
            return np.zeros((0, width))
        text = np.array(rows, dtype=object)
        flat = text.reshape(-1)
        values = pd.to_numeric(pd.Series(flat), errors="coerce").to_numpy(dtype=float)
        lowered = np.char.lower(flat.astype(str))
        allowed = np.isin(lowered, list(_NAN)) | ((lowered == "") if empty else False)
        bad = np.flatnonzero(np.isnan(values) & ~allowed)
        if bad.size:
            r, c = divmod(int(bad[0]), width)
            what = "an empty cell" if flat[bad[0]] == "" else f"{flat[bad[0]]!r}"
            raise self.error(f"{what} in column {labels[c]!r} is not a number", first + r + 1)
        return values.reshape(len(rows), width)


def _check_time(text: _Text, time: np.ndarray, first: int, column: str) -> None:
    bad = np.flatnonzero(~np.isfinite(time))
    if bad.size:
        raise text.error(f"the {column} column is not a finite number", first + int(bad[0]) + 1)
    back = np.flatnonzero(np.diff(time) <= 0)
    if back.size:
        raise text.error(f"{column} {time[back[0] + 1]:g} does not increase", first + int(back[0]) + 2)


def read_mot(path: str | os.PathLike, linkage=None, *, in_degrees: bool | None = None) -> MotFile:
    """Read an OpenSim motion or storage file (``.mot``, ``.sto``): :func:`~rectipose.io.write_mot` reversed.

    The header is read as OpenSim reads it: every line up to ``endheader``; ``key=value``
    lines are kept (``inDegrees=yes`` or ``no`` says the rotations' unit; ``nRows`` and
    ``nColumns``, or a SIMM header's ``datarows`` and ``datacolumns``, are checked against
    the table), the first line is the name. Then the column labels (the first one
    ``time``) and one row per frame, separated by spaces or tabs.

    Parameters
    ----------
    path : str or path
        The file.
    linkage : Linkage, optional
        Which columns to return and how: its ``coordinate_names`` (each must be a column;
        other columns are left out), angles in radians (from degrees if the file is
        ``inDegrees=yes``), slides in its unit (from the file's metres). Without it the
        numbers are returned as in the file.
    in_degrees : bool, optional
        For a file without an ``inDegrees`` line, whose rotations' unit is otherwise
        unknown (OpenSim's documentation has old ``.sto`` files in radians and SIMM
        ``.mot`` headers saying degrees): required then, and must agree with the
        file's line where there is one.

    Returns
    -------
    MotFile
        ``name``, ``time`` (n_frames,), ``columns``, ``values`` (n_frames, len(columns)),
        ``units`` (with a linkage), ``in_degrees`` and the ``header`` keys.

    Raises
    ------
    ValueError
        Naming the file and the line: no ``endheader``, no ``time`` column first, a
        repeated column, a row with too few or too many values, a cell that is not a
        number, times that are not finite and increasing, counts that disagree with
        ``nRows``/``nColumns``, an ``inDegrees`` value other than yes/no; naming the
        file: a coordinate of ``linkage`` with no column, no ``inDegrees`` line and no
        ``in_degrees``, or slides with a linkage unit other than ``m``, ``cm``, ``mm``.

    Examples
    --------
    >>> import pathlib, tempfile, rectipose
    >>> arm = rectipose.models.planar_arm([300.0, 250.0])
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "arm.mot"
    >>> rectipose.io.write_mot(path, arm, [[0.1, 0.2], [0.3, 0.4]], time=[0.0, 0.5])
    >>> motion = read_mot(path, arm)
    >>> motion.time, motion.columns, motion.units
    (array([0. , 0.5]), ['q1', 'q2'], ['rad', 'rad'])
    >>> motion.values
    array([[0.1, 0.2],
           [0.3, 0.4]])
    >>> read_mot(path).values.round(2)  # without a linkage: the file's degrees
    array([[ 5.73, 11.46],
           [17.19, 22.92]])
    """
    text = _Text(path, "OpenSim motion", (".mot", ".sto"))
    lines = text.lines
    end = next((i for i, line in enumerate(lines) if line.strip() == "endheader"), None)
    if end is None:
        raise text.error("no 'endheader' line (an OpenSim header ends with one)")
    name = lines[0].strip() if end > 0 else ""
    header: dict[str, str] = {}
    counts: dict[str, tuple[int, int]] = {}  # rows / columns -> (value, line)
    for i in range(end):
        line = lines[i].strip()
        match = re.fullmatch(r"([^=]+)=(.*)", line)
        simm = re.fullmatch(r"(datarows|datacolumns)\s+(\S+)", line)
        if match:
            key, value = match[1].strip(), match[2].strip()
            header[key] = value
            if key in ("nRows", "nColumns"):
                counts[key] = (_count(text, value, key, i + 1), i + 1)
        elif simm:
            key = {"datarows": "nRows", "datacolumns": "nColumns"}[simm[1]]
            counts.setdefault(key, (_count(text, simm[2], simm[1], i + 1), i + 1))
    flag = header.get("inDegrees")
    if flag is not None:
        line = max(i for i in range(end) if lines[i].split("=")[0].strip() == "inDegrees") + 1
        if flag.lower() not in ("yes", "no"):
            raise text.error(f"expected inDegrees=yes or inDegrees=no, got inDegrees={flag}", line)
        degrees = flag.lower() == "yes"
        if in_degrees is not None and bool(in_degrees) != degrees:
            raise text.error(f"in_degrees={in_degrees} disagrees with the file's inDegrees={flag}", line)
    elif in_degrees is None:
        raise text.error(
            "no inDegrees line, so the rotations' unit is unknown: pass in_degrees=True or False"
        )
    else:
        degrees = bool(in_degrees)
    start = end + 1
    while start < len(lines) and not lines[start].strip():
        start += 1
    if start == len(lines):
        raise text.error("no column labels after 'endheader'")
    labels = lines[start].split()
    if labels[0].lower() != "time":
        raise text.error(f"expected the first column to be 'time', got {labels[0]!r}", start + 1)
    seen: set[str] = set()
    for label in labels:
        if label in seen:
            raise text.error(f"column {label!r} appears twice", start + 1)
        seen.add(label)
    table = text.cells(start + 1, labels, str.split, empty=False)
    for key, got in (("nRows", len(table)), ("nColumns", len(labels))):
        if key in counts and counts[key][0] != got:
            raise text.error(f"{key} says {counts[key][0]}, the table has {got}", counts[key][1])
    time = table[:, 0]
    _check_time(text, time, start + 1, labels[0])
    columns, values = labels[1:], table[:, 1:]
    units = None
    if linkage is not None:
        missing = [c for c in linkage.coordinate_names if c not in seen]
        if missing:
            raise text.error(
                f"no column for coordinate{'s' if len(missing) > 1 else ''} "
                f"{', '.join(map(repr, missing[:5]))}{', ...' if len(missing) > 5 else ''} "
                f"of model {linkage.name!r}"
            )
        index = [columns.index(c) for c in linkage.coordinate_names]
        values = values[:, index]
        if linkage.has_slides:
            unit = opensim_unit(linkage.unit)
            if unit is None:
                raise text.error(
                    f"cannot convert its translations (meters) to the unit {linkage.unit!r} of model "
                    f"{linkage.name!r}: {_UNIT_HINT}"
                )
            values = np.where(linkage.is_slide, values / METRES_PER_UNIT[unit], values)
        if degrees:
            values = np.where(linkage.is_slide, values, np.deg2rad(values))
        columns = list(linkage.coordinate_names)
        units = linkage.coordinate_units(degrees=False)
    return MotFile(name, time, columns, values, units, degrees, header)


def _count(text: _Text, value: str, key: str, line: int) -> int:
    try:
        count = int(value)
    except ValueError:
        count = -1
    if count < 0:
        raise text.error(f"expected {key} to be a whole number, got {value!r}", line)
    return count


def read_trc(path: str | os.PathLike, *, unit: str | None = None) -> TrcFile:
    """A marker file (``.trc``) read as OpenSim's TRCFileAdapter does: :func:`~rectipose.io.write_trc` undone.

    Parameters
    ----------
    path : str or path
        The file: a ``PathFileType`` line, the eight keys ``DataRate CameraRate NumFrames
        NumMarkers Units OrigDataRate OrigDataStartFrame OrigNumFrames`` and their values,
        ``Frame# Time`` and the marker names, their ``X1 Y1 Z1 X2 ...`` labels, then
        (after blank lines) one tab-separated row per frame.
    unit : {"mm", "cm", "m"}, optional
        Return the points in this unit (e.g. a linkage's, for its forward kinematics),
        converted from the file's ``Units``; default: the file's.

    Returns
    -------
    TrcFile
        ``frames``, ``time``, ``markers``, ``points`` (n_frames, n_markers, 3), ``unit``,
        ``rate`` and the ``header`` values.

    Raises
    ------
    ValueError
        Naming the file and the line: a missing or different header line, a value that is
        not a number where one is due, marker labels that disagree with ``NumMarkers``, X/Y/Z
        labels out of order, a row with too few or too many values, a cell that is not a
        number, times that are not finite and increasing, rows that disagree with
        ``NumFrames``; or ``unit`` (or, with ``unit``, the file's ``Units``) not one of
        ``mm``, ``cm``, ``m``.

    Examples
    --------
    >>> import pathlib, tempfile, rectipose
    >>> arm = rectipose.models.planar_arm([300.0, 250.0])
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "arm.trc"
    >>> rectipose.io.write_trc(path, arm, arm.forward([[0.0, 0.0], [0.0, 1.5708]]), rate=50)
    >>> markers = read_trc(path, unit="m")
    >>> markers.markers, markers.unit, markers.rate, markers.time
    (['p0', 'p1', 'p2'], 'm', 50.0, array([0.  , 0.02]))
    >>> markers.points[0, 2]  # metres, z = 0 for a 2-D arm
    array([0.55, 0.  , 0.  ])
    """
    want = None
    if unit is not None:
        want = opensim_unit(unit)
        if want is None:
            raise ValueError(f"Expected unit one of mm, cm, m, got {unit!r}")
    text = _Text(path, "TRC marker", (".trc",))
    lines = text.lines

    def tokens(i: int, what: str) -> list[str]:
        if i >= len(lines):
            raise text.error(f"expected {what}, got the end of the file", len(lines) or None)
        cells = lines[i].split() if i < 3 else lines[i].split("\t")
        return [t.strip() for t in cells if t.strip()]

    first = tokens(0, "the 'PathFileType' line")
    if not first or first[0] != "PathFileType":
        raise text.error(f"expected 'PathFileType ...' (a .trc header), got {lines[0][:40]!r}", 1)
    keys = tokens(1, "the header keys")
    if tuple(keys) != _TRC_KEYS:
        raise text.error(f"expected the header keys {' '.join(_TRC_KEYS)}, got {' '.join(keys)!r}", 2)
    values = tokens(2, "the header values")
    if len(values) != len(keys):
        raise text.error(f"expected {len(keys)} header values (one per key), got {len(values)}", 3)
    header = dict(zip(keys, values))
    numbers = {}
    for key in ("DataRate", "NumFrames", "NumMarkers"):
        try:
            numbers[key] = float(header[key])
        except ValueError:
            numbers[key] = np.nan
        value = numbers[key]
        ok = np.isfinite(value) and (value > 0 if key == "DataRate" else value >= 0 and value == int(value))
        if not ok:
            kind = "a positive number" if key == "DataRate" else "a whole number"
            raise text.error(f"expected {key} to be {kind}, got {header[key]!r}", 3)
    n_markers, n_frames = int(numbers["NumMarkers"]), int(numbers["NumFrames"])
    labels = tokens(3, "the 'Frame# Time <markers>' line")
    if labels[:2] != ["Frame#", "Time"]:
        raise text.error(f"expected 'Frame#' and 'Time' first, got {' '.join(labels[:2])!r}", 4)
    markers = labels[2:]
    if len(markers) != n_markers:
        raise text.error(f"NumMarkers says {n_markers}, the line names {len(markers)} markers", 4)
    if len(set(markers)) != len(markers):
        twice = next(m for m in markers if markers.count(m) > 1)
        raise text.error(f"marker {twice!r} appears twice", 4)
    xyz = tokens(4, "the X1 Y1 Z1 ... line")
    expected = [f"{a}{i}" for i in range(1, n_markers + 1) for a in "XYZ"]
    if xyz != expected:
        k = next(k for k in range(max(len(xyz), len(expected))) if xyz[k : k + 1] != expected[k : k + 1])
        want_label = expected[k] if k < len(expected) else "no more labels"
        got_label = repr(xyz[k]) if k < len(xyz) else "the end of the line"
        raise text.error(f"expected {want_label} (X/Y/Z per marker), got {got_label}", 5)
    start = 5
    while start < len(lines) and not lines[start].strip():
        start += 1
    columns = ["Frame#", "Time", *(f"{m}_{a}" for m in markers for a in "XYZ")]
    table = text.cells(start, columns, lambda line: line.split("\t"), empty=True)
    if len(table) != n_frames:
        raise text.error(f"NumFrames says {n_frames}, the file has {len(table)} rows", 3)
    frames = table[:, 0]
    bad = np.flatnonzero(~(np.isfinite(frames) & (frames == np.round(frames))))
    if bad.size:
        raise text.error("Frame# is not a whole number", start + int(bad[0]) + 1)
    time = table[:, 1]
    _check_time(text, time, start, "Time")
    points = table[:, 2:].reshape(len(table), n_markers, 3)
    # as OpenSim: a marker with an empty (missing) component is missing
    points = np.where(np.isnan(points).any(axis=-1, keepdims=True), np.nan, points)
    have = opensim_unit(header["Units"])
    if want is not None:
        if have is None:
            raise text.error(
                f"Units {header['Units']!r} is not a length unit OpenSim reads (mm, cm, m), "
                f"so the points cannot be converted to {want}",
                3,
            )
        points = points * (METRES_PER_UNIT[have] / METRES_PER_UNIT[want])
    unit_out = want or have or header["Units"]
    return TrcFile(frames.astype(int), time, markers, points, unit_out, numbers["DataRate"], header)
