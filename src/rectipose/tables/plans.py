"""Per-chunk computations of rectify, forward and fit on posture tables.

A *plan* is built once from a table's column names (this is where missing
or misspelt columns are reported) and then applied to any number of chunks
of that table, each a :class:`pandas.DataFrame` holding at least the plan's
``input_columns``. Applying a plan returns the new columns (same index as
the chunk) and a :class:`~rectipose.tables.report.TableReport`. Plans hold
only plain data (linkage, covariance, options), so they pickle to Dask
workers.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from .._validation import check_bool, check_int, check_name, check_real
from ..linkage import Linkage
from ..rectify.result import INVALID_LENGTH, MISSING, NOT_CONVERGED
from . import columns as C
from .cells import NON_NUMERIC, numeric_block
from .report import OK, TableReport


def _to_radians(linkage: Linkage, values: np.ndarray) -> np.ndarray:
    """Coordinate columns in degrees to radians; slides (the length unit) unchanged."""
    if not linkage.has_slides:
        return np.deg2rad(values)
    return np.where(linkage.is_slide, values, np.deg2rad(values))


def _to_degrees(linkage: Linkage, values: np.ndarray) -> np.ndarray:
    """Coordinates in radians to degrees; slides (the length unit) unchanged."""
    if not linkage.has_slides:
        return np.rad2deg(values)
    return np.where(linkage.is_slide, values, np.rad2deg(values))


def _coordinates_what(linkage: Linkage, unit: str) -> str:
    """How the coordinate columns are described in messages."""
    if not linkage.has_slides:
        return f"angle of model {linkage.name!r}, {unit}"
    return f"coordinate of model {linkage.name!r}, angles in {unit}, slides in {linkage.unit}"


if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd


class _Plan:
    """Shared machinery: input columns, output columns, collisions, chunk bookkeeping."""

    linkage: Linkage
    input_columns: list[str]
    output_columns: list[str]
    dropped: list[str]
    dtypes: dict[str, str]

    def _finish(self, columns: Sequence[str], replace: bool) -> None:
        self.dropped = C.check_collisions(columns, self.output_columns, replace)

    def _lengths(self, df: pd.DataFrame, fixed: Any, length_cols: list[str]) -> tuple[np.ndarray, ...]:
        """Per-row lengths (fixed ones, then the length columns) and the non-numeric length cells."""
        n = len(df)
        lens = np.array(self.linkage.resolve_lengths(fixed, (n,)), dtype=float)
        vals, bad = numeric_block(df, length_cols)
        for k, name in enumerate(length_cols):
            lens[:, self.linkage.segment_names.index(name)] = vals[:, k]
        return lens, bad

    def _frame(self, df: pd.DataFrame, data: dict[str, np.ndarray]) -> pd.DataFrame:
        import pandas as pd

        return pd.DataFrame(
            {c: pd.Series(data[c], index=df.index, dtype=self.dtypes.get(c, "float64")) for c in data},
            index=df.index,
        )[self.output_columns]

    @staticmethod
    def _bad_report(
        report: TableReport, bad: np.ndarray, cols: list[str], df: pd.DataFrame, row_offset: int
    ) -> None:
        report.bad_cells = int(bad.sum())
        if report.bad_cells:
            i, k = np.argwhere(bad)[0]
            report.first_bad = (row_offset + int(i) + 1, cols[k], str(df[cols[k]].iloc[i]))


def _check_fixed_lengths(linkage: Linkage, lengths: Any) -> np.ndarray:
    """Lengths given for the whole table (not per row), shape (n_segments,): finite and non-negative."""
    fixed = linkage.resolve_lengths(lengths, ())
    if not np.all(np.isfinite(fixed)) or np.any(fixed < 0):
        raise ValueError(f"Expected finite non-negative segment lengths, got {fixed.tolist()}")
    return fixed


def _unit_hints(
    linkage: Linkage, lens: np.ndarray, given: list[str], targets: list[np.ndarray]
) -> dict[str, int]:
    """Counts of rows whose lengths or targets look like another unit (see :class:`TableReport`).

    A row's lengths look 100 times too small (or large) when every length given
    in a column is below 1/100 (above 100 times) of the model's default; a
    row's targets look too small when every target lies within 1/100 of the
    model's size of the root. Rows with no such values are not counted.
    ``targets`` holds the whole-point targets, each (n, dim): a partial target
    (e.g. a height of 0 on the floor) says nothing of the unit and is left out.
    """
    counts = {}
    if given:
        idx = [linkage.segment_names.index(name) for name in given]
        default = linkage.lengths[idx]
        ratio = lens[:, idx] / np.where(default > 0, default, np.nan)
        with np.errstate(invalid="ignore"):
            known = np.all(np.isfinite(ratio) & (ratio > 0), axis=1) & (default > 0).any()
            counts["length_rows"] = int(known.sum())
            counts["small_lengths"] = int((known & np.all(ratio < 1e-2, axis=1)).sum())
            counts["large_lengths"] = int((known & np.all(ratio > 1e2, axis=1)).sum())
    if not targets:
        counts["target_rows"] = counts["small_targets"] = 0
        return counts
    dist = np.stack([np.linalg.norm(t, axis=1) for t in targets], axis=1)
    known = np.all(np.isfinite(dist), axis=1)
    counts["target_rows"] = int(known.sum())
    with np.errstate(invalid="ignore"):
        counts["small_targets"] = int((known & np.all(dist < 1e-2 * linkage.scale, axis=1)).sum())
    return counts


class RectifyPlan(_Plan):
    """Rectify every row of a table with targets on its constrained points.

    Parameters
    ----------
    linkage : Linkage
    columns : sequence of str
        Columns of the table.
    cov : ndarray, shape (dof, dof)
        Prediction covariance, radians squared.
    lengths : None, mapping or array_like of shape (n_segments,)
        Lengths of the segments that have no length column (default: the
        model's).
    degrees : bool
        Unit of the angle columns (and of the ``_rectified`` output).
    method, max_iter, tol
        As for :func:`rectipose.rectify`.
    limits : bool
        Whether to keep the angles within the model's range of motion
        (``rectify(..., limits=True)``).
    replace : bool
        Whether output columns may replace input columns of the same name.
    """

    def __init__(
        self,
        linkage: Linkage,
        columns: Sequence[str],
        cov: np.ndarray,
        *,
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
        unit = "degrees" if degrees else "radians"
        C.require_columns(columns, linkage.coordinate_names, _coordinates_what(linkage, unit))
        self.points = C.find_target_points(linkage, columns)
        self.length_cols = [s for s in linkage.segment_names if s in columns]
        # the constrained coordinates of a point: exactly its target columns present
        self.target_axes = [C.target_axes(linkage, p, columns) for p in self.points]
        self.target_cols = [
            [f"{p}{C.TARGET}_{ax}" for ax in axs] for p, axs in zip(self.points, self.target_axes)
        ]
        self.input_columns = (
            list(linkage.coordinate_names) + self.length_cols + [c for cols in self.target_cols for c in cols]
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
        diag = ["converged", "iterations", self.residual_col, "mahalanobis", "status"]
        diag += ["outside_limits", "rectified_outside_limits"]
        self.output_columns = self.rectified_cols + self.point_cols + diag
        self.dtypes = {
            "converged": "bool",
            "iterations": "int64",
            "status": "str",
            "outside_limits": "bool",
            "rectified_outside_limits": "bool",
        }
        self._finish(columns, check_bool(replace, "replace"))

    def __call__(self, df: pd.DataFrame, row_offset: int = 0) -> tuple[pd.DataFrame, TableReport]:
        """Rectify one chunk; returns its new columns and report."""
        from ..rectify import rectify

        L = self.linkage
        n = len(df)
        angles, bad_theta = numeric_block(df, list(L.coordinate_names))
        theta = _to_radians(L, angles) if self.degrees else angles
        lens, bad_len = self._lengths(df, self.lengths, self.length_cols)
        targets: dict[str, Any] = {}
        bad_tgt, whole = [], []
        for point, axs, cols in zip(self.points, self.target_axes, self.target_cols):
            values, b = numeric_block(df, cols)
            if len(axs) == L.dim:
                targets[point] = values
                whole.append(values)
            else:  # a partial target: only these coordinates
                targets[point] = {ax: values[:, k] for k, ax in enumerate(axs)}
            bad_tgt.append(b)
        bad = np.concatenate([bad_theta, bad_len, *bad_tgt], axis=1)
        bad_row = bad.any(axis=1)
        if n:
            options = {"limits": True} if self.limits else {}
            res = rectify(
                L, theta, targets, self.cov, lengths=lens, method=self.method, max_iter=self.max_iter,
                tol=self.tol, **options,
            )  # fmt: skip
            out_theta, points = res.theta, res.points
            converged, iterations = res.converged.copy(), res.iterations
            residual, distance = res.residual, res.distance
            status = res.status.astype(object)
            none = np.zeros(n, dtype=bool)  # (a model without limits: nothing is outside them)
            outside = none if res.outside_limits is None else res.outside_limits
            outside_after = none if res.rectified_outside_limits is None else res.rectified_outside_limits
        else:
            out_theta, points = np.empty((0, L.dof)), np.empty((0, L.n_points, L.dim))
            converged, iterations = np.empty(0, dtype=bool), np.empty(0, dtype=np.int64)
            residual = distance = np.empty(0)
            status = np.empty(0, dtype=object)
            outside = outside_after = np.empty(0, dtype=bool)
        status[bad_row] = NON_NUMERIC
        converged[bad_row] = False
        if self.degrees:
            out_theta = _to_degrees(L, out_theta)
        unsolved_input = (status == MISSING) | (status == INVALID_LENGTH) | bad_row
        out_theta[unsolved_input] = angles[unsolved_input]  # the prediction, exactly as given
        data: dict[str, np.ndarray] = dict(zip(self.rectified_cols, out_theta.T))
        data.update(zip(self.point_cols, points.reshape(n, L.n_points * L.dim).T))
        data.update(
            converged=converged,
            iterations=np.asarray(iterations, dtype=np.int64),
            mahalanobis=distance,
            status=status,
            outside_limits=outside,
            rectified_outside_limits=outside_after,
        )
        data[self.residual_col] = residual
        report = TableReport(
            rows=n,
            statuses=Counter(status.tolist()),
            worst_name="residual",
            unit=L.unit,
            outside_limits=int(np.count_nonzero(outside)),
            rectified_outside_limits=int(np.count_nonzero(outside_after)),
            angle_unit="degrees" if self.degrees else "radians",
            model_unit=L.unit,
            **_unit_hints(L, lens, self.length_cols, whole),
        )
        ok = status == OK
        if ok.any():
            report.worst = float(np.max(residual[ok]))
        self._bad_report(report, bad, self.input_columns, df, row_offset)
        return self._frame(df, data), report


class ForwardPlan(_Plan):
    """Forward kinematics of every row: angle columns to point coordinate columns.

    Parameters
    ----------
    linkage : Linkage
    columns : sequence of str
    lengths : None, mapping or array_like of shape (n_segments,)
        Lengths of the segments without a length column.
    degrees : bool
        Unit of the angle columns.
    replace : bool
        Whether output columns may replace input columns of the same name.
    """

    def __init__(
        self,
        linkage: Linkage,
        columns: Sequence[str],
        *,
        lengths: Any = None,
        degrees: bool = True,
        replace: bool = False,
    ) -> None:
        self.linkage = linkage
        columns = [str(c) for c in columns]
        unit = "degrees" if degrees else "radians"
        C.require_columns(columns, linkage.coordinate_names, _coordinates_what(linkage, unit))
        self.length_cols = [s for s in linkage.segment_names if s in columns]
        self.input_columns = list(linkage.coordinate_names) + self.length_cols
        self.lengths = lengths
        _check_fixed_lengths(linkage, lengths)
        self.degrees = check_bool(degrees, "degrees")
        self.output_columns = C.all_point_columns(linkage) + ["status"]
        self.dtypes = {"status": "str"}
        self._finish(columns, check_bool(replace, "replace"))

    def __call__(self, df: pd.DataFrame, row_offset: int = 0) -> tuple[pd.DataFrame, TableReport]:
        """Forward kinematics of one chunk; returns its new columns and report."""
        L = self.linkage
        n = len(df)
        theta, bad_theta = numeric_block(df, list(L.coordinate_names))
        if self.degrees:
            theta = _to_radians(L, theta)
        lens, bad_len = self._lengths(df, self.lengths, self.length_cols)
        bad = np.concatenate([bad_theta, bad_len], axis=1)
        with np.errstate(invalid="ignore"):
            points = L.forward(theta, lens) if n else np.empty((0, L.n_points, L.dim))
        finite = np.isfinite(theta).all(axis=1) & np.isfinite(lens).all(axis=1)
        status = np.where(finite, OK, MISSING).astype(object)
        negative = L.invalid_lengths(lens)
        status[negative] = INVALID_LENGTH
        finite &= ~negative
        status[bad.any(axis=1)] = NON_NUMERIC
        points[~finite] = np.nan
        data = dict(zip(self.output_columns, points.reshape(n, L.n_points * L.dim).T))
        data["status"] = status
        report = TableReport(rows=n, statuses=Counter(status.tolist()), done="computed")
        self._bad_report(report, bad, self.input_columns, df, row_offset)
        return self._frame(df, data), report


class FitPlan(_Plan):
    """Fit angles (and segment lengths) to measured point coordinates, row by row.

    Parameters
    ----------
    linkage : Linkage
    columns : sequence of str
        Must hold ``<point>_x, <point>_y[, <point>_z]`` for every point.
    lengths : None, mapping or array_like of shape (n_segments,)
        Fixed lengths of segments without a length column; a segment with
        neither gets the length implied by its two points.
    degrees : bool
        Unit of the output angles.
    max_iter, tol
        Passed to :func:`rectipose.fitting.fit_angles` when given.
    replace : bool
        Whether output columns may replace input columns of the same name.
    """

    def __init__(
        self,
        linkage: Linkage,
        columns: Sequence[str],
        *,
        lengths: Any = None,
        degrees: bool = True,
        max_iter: int | None = None,
        tol: float | None = None,
        replace: bool = False,
    ) -> None:
        self.linkage = linkage
        columns = [str(c) for c in columns]
        self.point_cols = C.all_point_columns(linkage)
        C.require_columns(columns, self.point_cols, f"point coordinates of model {linkage.name!r}")
        self.length_cols = [s for s in linkage.segment_names if s in columns]
        self.input_columns = self.point_cols + self.length_cols
        if isinstance(lengths, Mapping):
            for key in lengths:
                check_name(key, linkage.segment_names, "segment")
            fixed = _check_fixed_lengths(linkage, lengths)
            self.fixed = {k: float(fixed[linkage.segment_names.index(k)]) for k in lengths}
        elif lengths is not None:
            self.fixed = dict(zip(linkage.segment_names, _check_fixed_lengths(linkage, lengths).tolist()))
        else:
            self.fixed = {}
        self.degrees = check_bool(degrees, "degrees")
        if max_iter is not None:
            max_iter = check_int(max_iter, "max_iter")
        tol = check_real(tol, "tol", low=0.0, strict_low=True, allow_none=True)
        self.options = {k: v for k, v in (("max_iter", max_iter), ("tol", tol)) if v is not None}
        self.misfit_col = f"misfit_{C.length_unit_suffix(linkage)}"
        self.out_lengths = [s for s in linkage.segment_names if s not in self.length_cols]
        self.output_columns = (
            list(linkage.coordinate_names) + self.out_lengths + [self.misfit_col, "converged", "status"]
        )
        self.dtypes = {"converged": "bool", "status": "str"}
        self._finish(columns, check_bool(replace, "replace"))

    def __call__(self, df: pd.DataFrame, row_offset: int = 0) -> tuple[pd.DataFrame, TableReport]:
        """Fit one chunk; returns its new columns and report."""
        from ..fitting import fit_angles

        L = self.linkage
        n = len(df)
        pts, bad_pts = numeric_block(df, self.point_cols)
        pts = pts.reshape(n, L.n_points, L.dim)
        seg_lens = np.linalg.norm(np.diff(pts, axis=1), axis=2)  # implied by the points
        vals, bad_len = numeric_block(df, self.length_cols)
        given = bool(self.length_cols or self.fixed)
        for name, value in self.fixed.items():
            seg_lens[:, L.segment_names.index(name)] = value
        for k, name in enumerate(self.length_cols):
            seg_lens[:, L.segment_names.index(name)] = vals[:, k]
        bad = np.concatenate([bad_pts, bad_len], axis=1)
        negative = L.invalid_lengths(seg_lens)
        valid = np.isfinite(pts).all(axis=(1, 2)) & np.isfinite(seg_lens).all(axis=1) & ~negative
        theta = np.full((n, L.dof), np.nan)
        misfit = np.full(n, np.nan)
        converged = np.zeros(n, dtype=bool)
        rows = np.flatnonzero(valid)
        if rows.size:
            fit = fit_angles(L, pts[rows], lengths=seg_lens[rows] if given else None, **self.options)
            theta[rows] = fit.theta
            seg_lens[rows] = fit.lengths
            misfit[rows] = fit.misfit
            converged[rows] = fit.converged
        status = np.where(valid, np.where(converged, OK, NOT_CONVERGED), MISSING).astype(object)
        status[negative] = INVALID_LENGTH
        status[bad.any(axis=1)] = NON_NUMERIC
        converged[~valid] = False
        if self.degrees:
            theta = _to_degrees(L, theta)
        data: dict[str, np.ndarray] = dict(zip(L.coordinate_names, theta.T))
        for name in self.out_lengths:
            data[name] = seg_lens[:, L.segment_names.index(name)]
        data[self.misfit_col] = misfit
        data.update(converged=converged, status=status)
        report = TableReport(
            rows=n, statuses=Counter(status.tolist()), worst_name="misfit", unit=L.unit, done="fitted"
        )
        ok = status == OK
        if ok.any():
            report.worst = float(np.max(misfit[ok]))
        self._bad_report(report, bad, self.input_columns, df, row_offset)
        return self._frame(df, data), report
