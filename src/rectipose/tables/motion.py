"""Motion tables: a long table, one row per frame of a motion, rectified motion by motion.

Columns (for a model with angles A, segments S, points P):

- ``motion`` (any values; the column name is an option): which motion the row belongs to;
- ``frame`` (integers) or ``time`` (numbers): the frame's place in its motion; rows of a
  motion may come in any order (they are sorted by it) and each value occurs once per
  motion. The time kernel runs on these values (frame numbers, or times);
- ``<angle>``: the predicted angle, degrees unless ``degrees=False``;
- ``<point>_target_x/_y[/_z]``: a frame's targets. A frame is constrained where its row
  has target cells; the constrained coordinates are exactly its non-empty target cells
  (empty everywhere: an unconstrained frame);
- optional ``<segment>`` lengths, the same at every frame of a motion.

Output: every input column unchanged and in order, then ``<angle>_rectified``,
``<point>_x/_y[/_z]`` of every point, ``constrained`` (the row's frame carries a target),
the motion's ``converged``, ``iterations``, ``residual_<unit>``, ``mahalanobis`` and
``status`` repeated on each of its rows, and the frame's ``outside_limits`` /
``rectified_outside_limits`` (its predicted / rectified angles outside the model's range
of motion, checked whether or not ``limits`` is used). A motion with a non-numeric cell, a repeated
frame, lengths that differ between its frames or no target at all is flagged (its
prediction copied) without stopping the others. Motions with the same frames and the
same constrained coordinates are rectified together in one batch.

The whole table is held in memory (motions cannot be split between chunks).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from .._validation import check_bool, check_int, check_name, check_real
from ..covariance import TIME_KERNELS, time_kernel
from ..linkage import Linkage
from ..rectify.result import INVALID_LENGTH, MISSING
from . import columns as C
from .cells import NON_NUMERIC, numeric_block
from .plans import _check_fixed_lengths, _coordinates_what, _Plan, _to_degrees, _to_radians
from .report import OK, TableReport

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

#: Status of a motion with the same frame (or time) on two rows, or a missing one.
BAD_FRAMES = "invalid frames"
#: Status of a motion whose segment length columns differ between its frames.
LENGTHS_DIFFER = "lengths differ between frames"


class MotionReport(TableReport):
    """A :class:`TableReport` whose ``rows`` are motions."""

    def summary(self) -> str:
        """One line: motions, solved, failed by reason, worst residual."""
        text = f"{self.rows} motion{'' if self.rows == 1 else 's'}, {self.solved} solved"
        if self.failed:
            reasons = ", ".join(f"{k}: {v}" for k, v in sorted(self.statuses.items()) if k != OK)
            text += f", {self.failed} failed ({reasons})"
        if np.isfinite(self.worst):
            text += f"; worst residual of solved motions {self.worst:.3g} {self.unit}".rstrip()
        return text


class MotionPlan(_Plan):
    """Rectify every motion of a long table (see :mod:`rectipose.tables.motion`).

    Parameters
    ----------
    linkage : Linkage
    columns : sequence of str
    cov : ndarray, shape (dof, dof)
        Per-frame prediction covariance, radians squared.
    time_scale : float
        Length scale of the time kernel, in the unit of the frame/time column.
    kernel : str
        One of :data:`rectipose.covariance.TIME_KERNELS`.
    nugget : float, default 0
        Added to the kernel's diagonal (``>= 0``), see :func:`rectipose.covariance.time_kernel`.
    motion : str
        Name of the motion id column.
    time : str, optional
        Name of the frame/time column (default ``"time"`` if present, else ``"frame"``).
    lengths, degrees, method, max_iter, tol, limits, replace
        As for :class:`~rectipose.tables.plans.RectifyPlan`.
    """

    def __init__(
        self,
        linkage: Linkage,
        columns: Sequence[str],
        cov: np.ndarray,
        *,
        time_scale: float,
        kernel: str = "squared_exponential",
        nugget: float = 0.0,
        motion: str = "motion",
        time: str | None = None,
        lengths: Any = None,
        degrees: bool = True,
        method: str = "paper",
        max_iter: int | None = None,
        tol: float | None = None,
        limits: bool = False,
        replace: bool = False,
    ) -> None:
        from ..covariance import check_covariance
        from ..rectify import METHODS

        if method not in METHODS:
            raise ValueError(f"Expected method in {METHODS}, got {method!r}")
        self.linkage = linkage
        columns = [str(c) for c in columns]
        self.time_scale = check_real(time_scale, "time_scale", low=0.0, strict_low=True)
        self.kernel = check_name(kernel, TIME_KERNELS, "kernel")
        self.nugget = check_real(nugget, "nugget", low=0.0)
        if time is None:
            time = "time" if "time" in columns else "frame"
        C.require_columns(columns, [motion], "motion id column")
        C.require_columns(columns, [time], "frame or time column")
        self.motion_col, self.time_col = motion, time
        unit = "degrees" if degrees else "radians"
        C.require_columns(columns, linkage.coordinate_names, _coordinates_what(linkage, unit))
        self.points = C.find_target_points(linkage, columns)
        self.length_cols = [s for s in linkage.segment_names if s in columns]
        self.target_axes = [C.target_axes(linkage, p, columns) for p in self.points]
        self.target_cols = [
            [f"{p}{C.TARGET}_{ax}" for ax in axs] for p, axs in zip(self.points, self.target_axes)
        ]
        self.input_columns = (
            [motion, time]
            + list(linkage.coordinate_names)
            + self.length_cols
            + [c for cols in self.target_cols for c in cols]
        )
        self.cov = check_covariance(cov, linkage.dof)
        self.lengths = lengths
        _check_fixed_lengths(linkage, lengths)
        self.degrees = check_bool(degrees, "degrees")
        self.method = method
        self.max_iter = None if max_iter is None else check_int(max_iter, "max_iter")
        self.tol = check_real(tol, "tol", low=0.0, strict_low=True, allow_none=True)
        self.limits = check_bool(limits, "limits")
        self.residual_col = f"residual_{C.length_unit_suffix(linkage)}"
        self.rectified_cols = [f"{a}{C.RECTIFIED}" for a in linkage.coordinate_names]
        self.point_cols = C.all_point_columns(linkage)
        diag = ["constrained", "converged", "iterations", self.residual_col, "mahalanobis", "status"]
        diag += ["outside_limits", "rectified_outside_limits"]
        self.output_columns = self.rectified_cols + self.point_cols + diag
        self.dtypes = {"constrained": "bool", "converged": "bool", "iterations": "int64", "status": "str"}
        self.dtypes.update(outside_limits="bool", rectified_outside_limits="bool")
        self._finish(columns, check_bool(replace, "replace"))

    def __call__(self, df: pd.DataFrame, row_offset: int = 0) -> tuple[pd.DataFrame, MotionReport]:
        """Rectify every motion of ``df``; returns its new columns and report (rows = motions)."""
        import pandas as pd

        from ..rectify.motion import rectify_motion

        L = self.linkage
        n = len(df)
        angles, bad_theta = numeric_block(df, list(L.coordinate_names))
        theta = _to_radians(L, angles) if self.degrees else angles
        times, bad_time = numeric_block(df, [self.time_col])
        times = times[:, 0]
        lens, bad_len = self._lengths(df, self.lengths, self.length_cols)
        tgt_vals, bad_tgt = [], []
        for cols in self.target_cols:
            v, b = numeric_block(df, cols)
            tgt_vals.append(v)
            bad_tgt.append(b)
        bad = np.concatenate([bad_time, bad_theta, bad_len, *bad_tgt], axis=1)  # input_columns[1:]
        has = [np.isfinite(v) for v in tgt_vals]  # constrained coordinates, per point (n, k)
        constrained = np.zeros(n, dtype=bool)
        for h in has:
            constrained |= h.any(axis=1)

        ids = pd.Series(df[self.motion_col].to_numpy(), dtype=object)
        codes, uniques = pd.factorize(ids, use_na_sentinel=True)
        n_motions = len(uniques) + int(np.any(codes < 0))
        codes = np.where(codes < 0, len(uniques), codes)  # rows without an id: one more "motion"
        status = np.full(n_motions, "", dtype=object)
        if np.any(codes == len(uniques)):
            status[len(uniques)] = MISSING
        bad_motion = np.bincount(codes, weights=bad.any(axis=1), minlength=n_motions) > 0
        status[bad_motion & (status == "")] = NON_NUMERIC

        out_theta = angles.copy()
        points = np.full((n, L.n_points, L.dim), np.nan)
        converged = np.zeros(n_motions, dtype=bool)
        iterations = np.zeros(n_motions, dtype=np.int64)
        residual = np.full(n_motions, np.nan)
        distance = np.full(n_motions, np.nan)
        outside = np.zeros(n, dtype=bool)  # per row (frame)
        outside_after = np.zeros(n, dtype=bool)

        # structure of each motion: its sorted times and which coordinates are constrained where
        groups: dict[tuple, list[tuple[int, np.ndarray]]] = {}
        for m in range(n_motions):
            if status[m]:
                continue
            rows = np.flatnonzero(codes == m)
            order = rows[np.argsort(times[rows], kind="stable")]
            t = times[order]
            if not np.all(np.isfinite(t)) or np.any(np.diff(t) == 0):
                status[m] = BAD_FRAMES
                continue
            if self.length_cols and not np.all(lens[order] == lens[order[0]]):
                status[m] = LENGTHS_DIFFER
                continue
            if not constrained[order].any():
                status[m] = MISSING
                continue
            pattern = tuple(tuple(map(tuple, h[order].tolist())) for h in has)
            groups.setdefault((tuple(t.tolist()), pattern), []).append((m, order))

        options = {"limits": True} if self.limits else {}
        for (t, pattern), members in groups.items():
            ms = np.array([m for m, _ in members])
            orders = np.stack([o for _, o in members])  # (k, n_frames)
            th = theta[orders]  # (k, n_frames, dof)
            targets: dict[int, Any] = {}
            for f in range(len(t)):
                spec: dict[str, Any] = {}
                for p, (point, axs) in enumerate(zip(self.points, self.target_axes)):
                    on = [i for i, flag in enumerate(pattern[p][f]) if flag]
                    if not on:
                        continue
                    vals = tgt_vals[p][orders[:, f]]
                    if len(on) == L.dim:
                        spec[point] = vals
                    else:
                        spec[point] = {axs[i]: vals[:, i] for i in on}
                if spec:
                    targets[f] = spec
            kern = time_kernel(np.asarray(t), self.time_scale, kind=self.kernel, nugget=self.nugget)
            res = rectify_motion(
                L, th, targets, self.cov, time_cov=kern, lengths=lens[orders[:, 0]], method=self.method,
                max_iter=self.max_iter, tol=self.tol, **options,
            )  # fmt: skip
            rect = _to_degrees(L, res.theta) if self.degrees else res.theta
            solved = ~np.isin(res.status, [MISSING, INVALID_LENGTH])  # else the prediction as given
            out_theta[orders[solved]] = rect[solved]
            points[orders] = res.points
            converged[ms], iterations[ms] = res.converged, res.iterations
            residual[ms], distance[ms] = res.residual, res.distance
            status[ms] = res.status
            if res.outside_limits is not None:
                outside[orders] = res.outside_limits
                outside_after[orders] = res.rectified_outside_limits

        data: dict[str, np.ndarray] = dict(zip(self.rectified_cols, out_theta.T))
        data.update(zip(self.point_cols, points.reshape(n, L.n_points * L.dim).T))
        data.update(
            constrained=constrained,
            converged=converged[codes],
            iterations=iterations[codes],
            mahalanobis=distance[codes],
            status=status[codes],
            outside_limits=outside,
            rectified_outside_limits=outside_after,
        )
        data[self.residual_col] = residual[codes]
        report = MotionReport(
            rows=n_motions,
            statuses=Counter(status.tolist()),
            worst_name="residual",
            unit=L.unit,
            angle_unit="degrees" if self.degrees else "radians",
            model_unit=L.unit,
        )
        ok = status == OK
        if ok.any():
            report.worst = float(np.max(residual[ok]))
        self._bad_report(report, bad, self.input_columns[1:], df, row_offset)
        return self._frame(df, data), report


def rectify_motion_frame(
    df: pd.DataFrame,
    model: str | Linkage,
    cov: Any = None,
    *,
    time_scale: float,
    kernel: str = "squared_exponential",
    nugget: float = 0.0,
    motion: str = "motion",
    time: str | None = None,
    sd: Any = None,
    lengths: Any = None,
    degrees: bool = True,
    method: str = "paper",
    max_iter: int | None = None,
    tol: float | None = None,
    limits: bool = False,
    replace: bool = False,
) -> pd.DataFrame:
    """Rectify every motion of a long table (one row per frame) with a time-kernel prior.

    The prior of a motion is ``time_kernel(times, time_scale, kind=kernel, nugget=nugget) (x) Sigma``
    with ``Sigma`` the per-frame covariance (``cov`` in radians squared, or ``sd`` in
    the table's angle unit, as for :func:`rectipose.tables.rectify_frame`); see
    :func:`rectipose.rectify_motion` and :mod:`rectipose.tables.motion` for the columns.

    Parameters
    ----------
    df : pandas.DataFrame
    model : str or Linkage
    cov : array_like, shape (dof, dof), optional
    time_scale : float
        Length scale of the kernel in the unit of the frame/time column.
    kernel : {"squared_exponential", "matern52", "matern32"}
    nugget : float, default 0
        Added to the kernel's diagonal (``>= 0``; independent per-frame noise): a small
        nugget (e.g. 1e-6) keeps the prior well conditioned when many frames are constrained.
    motion : str, default "motion"
        Motion id column.
    time : str, optional
        Frame or time column (default ``"time"`` if present, else ``"frame"``).
    sd, lengths, degrees, method, max_iter, tol, limits, replace
        As for :func:`rectipose.tables.rectify_frame`.

    Returns
    -------
    out : pandas.DataFrame
        ``df`` followed by the new columns (see :mod:`rectipose.tables.motion`).

    Examples
    --------
    >>> import numpy as np, pandas as pd
    >>> df = pd.DataFrame({"motion": ["a"] * 5, "frame": range(5),
    ...                    "q1": np.linspace(0, 10, 5), "q2": np.linspace(60, 80, 5),
    ...                    "p2_target_x": [np.nan] * 4 + [280.0], "p2_target_y": [np.nan] * 4 + [260.0]})
    >>> out = rectify_motion_frame(df, "planar:300,250", time_scale=2.0)
    >>> out[["p2_x", "p2_y"]].iloc[-1].round(6).tolist(), out["status"].iloc[-1]
    ([280.0, 260.0], 'ok')
    """
    from ..models.spec import load_model
    from . import prior

    linkage = load_model(model)
    cov = prior.covariance(linkage, cov=cov, sd=sd, degrees=degrees)
    plan = MotionPlan(
        linkage,
        [str(c) for c in df.columns],
        cov,
        time_scale=time_scale,
        kernel=kernel,
        nugget=nugget,
        motion=motion,
        time=time,
        lengths=prior.parse_lengths(linkage, lengths),
        degrees=degrees,
        method=method,
        max_iter=max_iter,
        tol=tol,
        limits=limits,
        replace=replace,
    )
    import pandas as pd

    new, report = plan(df)
    message = report.bad_cell_message()
    if message:
        import warnings

        warnings.warn(message.replace(" at row ", " at data row "), RuntimeWarning, stacklevel=2)
    base = df.drop(columns=list(plan.dropped)) if plan.dropped else df
    return pd.concat([base, new], axis=1)


def read_whole(src: Any) -> tuple[Any, list[str]]:
    """A CSV/Parquet table read whole: a :class:`~rectipose.tables.chunks.Chunk` and its columns.

    ``-`` is CSV on stdin.
    """
    from .chunks import Chunk, TableReader

    reader = TableReader(str(src), 1 << 20)
    try:
        chunks = list(reader)
        if not chunks:
            return reader.empty_chunk(), reader.columns
        if reader.format == "parquet":
            import pyarrow as pa

            table = pa.Table.from_batches([c._batch for c in chunks]).combine_chunks()
            return Chunk(batch=table.to_batches()[0]), reader.columns
        import pandas as pd

        return Chunk(frame=pd.concat([c.to_pandas() for c in chunks], ignore_index=True)), reader.columns
    finally:
        reader.close()


def motion_options(linkage: Linkage, cov: Any, options: dict[str, Any]) -> tuple[np.ndarray, dict[str, Any]]:
    """The per-frame covariance and :class:`MotionPlan` options from ``sd``/``cov`` and ``lengths``."""
    from . import prior

    options = dict(options)
    sd = options.pop("sd", None)
    cov = prior.covariance(linkage, cov=cov, sd=sd, degrees=options.get("degrees", True))
    options["lengths"] = prior.parse_lengths(linkage, options.get("lengths"))
    return cov, options


def write_table(whole: Any, dst: str, new: pd.DataFrame, dropped: Sequence[str]) -> None:
    """Write the input columns of ``whole`` and the ``new`` columns to ``dst``, atomically."""
    from .chunks import TableWriter

    writer = TableWriter(dst)
    try:
        writer.write(whole, new, dropped)
    except BaseException:
        writer.abort()
        raise
    writer.commit()


def bvh_motion_frame(
    linkage: Linkage,
    theta: Any,
    frame_time: float,
    targets: pd.DataFrame,
    *,
    name: str = "motion",
    motion: str = "motion",
    time: str | None = None,
    degrees: bool = True,
    what: str = "targets",
) -> pd.DataFrame:
    """The long table of one motion (e.g. of a BVH file) with its targets, as the motion tables read it.

    Parameters
    ----------
    linkage : Linkage
    theta : array_like, shape (n_frames, dof)
        The motion, radians (slides in the linkage's unit), e.g. from :func:`rectipose.io.read_bvh`.
    frame_time : float
        Seconds per frame.
    targets : pandas.DataFrame
        One row per constrained frame: a ``frame`` column (frame indices ``0 .. n_frames - 1``)
        or a ``time`` column (seconds, frame ``f`` at ``f * frame_time``), and target columns
        ``<point>_target_x/_y/_z`` (other columns are carried along).
    name : str, default "motion"
        The motion's id (the ``motion`` column's value).
    motion : str, default "motion"
        Name of the motion id column.
    time : {"frame", "time"}, optional
        The column of ``targets`` that places its rows (default ``"time"`` if present, else
        ``"frame"``); the time kernel of :func:`rectify_motion_frame` runs on its values.
    degrees : bool, default True
        Angle columns in degrees (else radians).
    what : str
        How messages name ``targets`` (e.g. the file name).

    Returns
    -------
    table : pandas.DataFrame
        ``n_frames`` rows in frame order: ``motion``, ``frame``, ``time`` (seconds), a column per
        coordinate, then the columns of ``targets`` on their frames (empty elsewhere).

    Raises
    ------
    ValueError
        Naming ``what``: no ``frame``/``time`` column, frames that do not exist, times that
        are not frame times, a frame on two rows, a non-numeric frame, time or target cell,
        or a column that would replace one made from the motion.

    Examples
    --------
    >>> import numpy as np, pandas as pd, rectipose
    >>> arm = rectipose.models.planar_arm([300.0, 250.0])
    >>> table = bvh_motion_frame(arm, np.zeros((4, 2)), 0.5,
    ...                          pd.DataFrame({"frame": [3], "p2_target_x": [500.0], "p2_target_y": [100.0]}))
    >>> table.columns.tolist()
    ['motion', 'frame', 'time', 'q1', 'q2', 'p2_target_x', 'p2_target_y']
    >>> table["time"].tolist(), table["p2_target_x"].tolist()
    ([0.0, 0.5, 1.0, 1.5], [nan, nan, nan, 500.0])
    """
    import pandas as pd

    theta = np.asarray(theta, dtype=float)
    n = len(theta)
    columns = [str(c) for c in targets.columns]
    key = time if time is not None else "time" if "time" in columns else "frame"
    if key not in ("frame", "time"):
        raise ValueError(f"Expected the frame or time column of {what} to be 'frame' or 'time', got {key!r}")
    C.require_columns(columns, [key], f"frame or time column of {what}")
    made = [motion, "frame", "time", *linkage.coordinate_names]
    clash = [c for c in columns if c in made and c != key]
    if clash:
        raise ValueError(
            f"Expected no column {clash[0]!r} in {what}: the table made from the motion has it "
            f"(the columns {made[:3]} and one per coordinate)"
        )
    points = C.find_target_points(linkage, columns)
    target_cols = [f"{p}{C.TARGET}_{ax}" for p in points for ax in C.target_axes(linkage, p, columns)]
    for col in [key, *target_cols]:
        values = pd.to_numeric(targets[col], errors="coerce")
        given = targets[col].notna() & (targets[col].astype(str).str.strip() != "")
        bad = np.flatnonzero((values.isna() & given).to_numpy())
        if bad.size:
            raise ValueError(
                f"Expected numbers in column {col!r} of {what}, got {str(targets[col].iloc[bad[0]])!r} "
                f"at data row {bad[0] + 1}"
            )
    keys = pd.to_numeric(targets[key], errors="coerce").to_numpy(dtype=float)
    if np.any(np.isnan(keys)):
        raise ValueError(f"Expected a value in column {key!r} of {what} on every row, got an empty cell "
                         f"at data row {int(np.flatnonzero(np.isnan(keys))[0]) + 1}")  # fmt: skip
    if key == "time":
        steps = keys / frame_time
        frames = np.rint(steps)
        off = np.abs(steps - frames) > 1e-6
        if off.any():
            raise ValueError(
                f"Expected times in {what} at frames (multiples of the frame time {frame_time:g} s), "
                f"got {keys[off][:5].tolist()}"
            )
    else:
        frames = keys
        if np.any(frames != np.rint(frames)):
            raise ValueError(
                f"Expected integer frame indices in column 'frame' of {what}, "
                f"got {frames[frames != np.rint(frames)][:5].tolist()}"
            )
    frames = frames.astype(np.int64)
    outside = sorted(set(frames[(frames < 0) | (frames >= n)].tolist()))
    if outside:
        raise ValueError(
            f"Expected target frames within the motion's {n} frames (0..{n - 1}) in {what}, "
            f"got frames {outside[:10]} that do not exist"
        )
    count = Counter(frames.tolist())
    twice = sorted(f for f, c in count.items() if c > 1)
    if twice:
        raise ValueError(f"Expected each frame once in {what}, got frames {twice[:10]} on several rows")
    angles = _to_degrees(linkage, theta) if degrees else theta
    base = pd.DataFrame({motion: [name] * n, "frame": np.arange(n), "time": np.arange(n) * frame_time})
    base = pd.concat([base, pd.DataFrame(angles, columns=list(linkage.coordinate_names))], axis=1)
    extra = targets.drop(columns=[key]).copy()
    for col in target_cols:
        extra[col] = pd.to_numeric(extra[col], errors="coerce")
    extra.index = frames
    return base.join(extra)


def rectify_motion_file(
    src: Any,
    dst: Any,
    model: str | Linkage,
    cov: Any = None,
    **options: Any,
) -> TableReport:
    """Rectify every motion of a CSV/Parquet long table, writing the table with the new columns.

    ``options`` are those of :func:`rectify_motion_frame`. The table is read
    whole (a motion may not be split between chunks); the output replaces
    ``dst`` only once complete.

    Returns
    -------
    report : TableReport
        ``rows`` counts motions.
    """
    from .._output import check_output
    from ..models.spec import load_model
    from .chunks import STDIO, table_format
    from .files import _same_file

    linkage = load_model(model)
    cov, options = motion_options(linkage, cov, options)
    src, dst = str(src), str(dst)
    if _same_file(src, dst):
        raise ValueError(f"Expected an output file other than the input, got {dst!r} for both")
    table_format(dst, "an output file")
    if dst != STDIO:
        check_output(dst, "output")
    whole, columns = read_whole(src)
    plan = MotionPlan(linkage, columns, cov, **options)
    new, report = plan(whole.select(plan.input_columns))
    write_table(whole, dst, new, plan.dropped)
    return report
