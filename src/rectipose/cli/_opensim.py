"""``-o result.mot`` / ``-o points.trc``: a command's table written as an OpenSim motion or marker file.

(OpenSim's formats only; ``rectify-motion -o out.bvh`` writes with :func:`rectipose.io.write_bvh`.)

The command writes its usual table to a temporary CSV file; the columns the
format needs are then written with :func:`rectipose.io.write_mot`
(``<coordinate>_rectified``, or ``<coordinate>`` for ``forward``; slides converted
to metres) or :func:`rectipose.io.write_trc` (``<point>_x``, ...; ``Units`` the
model's). A ``time`` column of the input gives the times (seconds); otherwise rows
are 0, 1, 2, ... seconds apart. A model whose unit OpenSim would not read (not
``m``, ``cm``, ``mm``) is refused before any work.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from typing import Any

#: Output suffixes written as motion (``.mot``) or marker (``.trc``) files.
MOTION_SUFFIXES = (".mot", ".trc")


def is_motion_output(path: str) -> bool:
    """Whether ``path`` names a ``.mot`` or ``.trc`` output."""
    return path != "-" and path.lower().endswith(MOTION_SUFFIXES)


def write_motion(
    output: str,
    linkage: Any,
    run_table: Callable[[str], Any],
    *,
    coordinates: str | None,
    degrees: bool,
) -> Any:
    """Run ``run_table(csv_path)`` and write its table as ``output`` (``.mot`` or ``.trc``).

    Parameters
    ----------
    output : str
        The ``.mot`` or ``.trc`` file.
    linkage : Linkage
    run_table : callable
        Writes the command's table to the given CSV path and returns its report.
    coordinates : str or None
        Suffix of the coordinate columns for ``.mot`` (``"_rectified"``, or ``""``);
        ``None``: the command cannot write a ``.mot``.
    degrees : bool
        Whether the table's angles are in degrees.

    Returns
    -------
    report
        What ``run_table`` returned.
    """
    import pandas as pd

    from .._output import check_output

    mot = output.lower().endswith(".mot")
    if mot and coordinates is None:
        raise ValueError(f"Expected a table or .trc output for this command, got {output!r}")
    check_output(output, "output", MOTION_SUFFIXES if coordinates is not None else (".trc",))
    from ..io.opensim import check_opensim_output

    check_opensim_output(output, linkage)  # its unit: before the work, not after
    with tempfile.TemporaryDirectory(prefix="rectipose-") as tmp:
        table = os.path.join(tmp, "table.csv")
        report = run_table(table)
        frame = pd.read_csv(table)
    write_frame(output, linkage, frame, coordinates=coordinates, degrees=degrees)
    return report


def write_frame(output: str, linkage: Any, frame: Any, *, coordinates: str | None, degrees: bool) -> None:
    """Write the rows of a command's output table as ``output`` (``.mot`` or ``.trc``), in their order.

    Parameters are those of :func:`write_motion`; ``frame`` is the table (pandas).
    A ``time`` column gives the times (seconds), else rows are 0, 1, 2, ... seconds apart.
    """
    import numpy as np

    from ..io import write_mot, write_trc
    from ..tables import columns as C

    mot = output.lower().endswith(".mot")
    time = frame["time"].to_numpy(dtype=float) if "time" in frame.columns else None
    if mot:
        cols = [f"{c}{coordinates}" for c in linkage.coordinate_names]
        values = frame[cols].to_numpy(dtype=float)
        if degrees:
            values = np.where(linkage.is_slide, values, np.deg2rad(values))
        write_mot(output, linkage, values, time)
    else:
        points = frame[C.all_point_columns(linkage)].to_numpy(dtype=float)
        write_trc(output, linkage, points.reshape(len(frame), linkage.n_points, linkage.dim), time)
