"""The end-to-end study: predict, reconstruct, rectify, leave one subject out.

:func:`~rectipose.study.loso_study` runs the whole path a user of rectipose follows, on a table
of measured (or simulated, see :mod:`rectipose.simulate`) reach postures:

1. for each subject, fit :class:`rectipose.predict.AnglePredictor` on the
   **other** subjects (angles on the covariates, by default a quadratic in the
   target coordinates plus stature);
2. predict the held-out subject's angles for its targets, with the model's
   residual covariance ``Sigma_hat``;
3. reconstruct the postures with the held-out subject's **own** segment
   lengths (forward kinematics): the hand misses the target;
4. rectify them (the paper's method and the exact method, without and with the
   joint limits) with three covariances: the model's (``"model"``:
   ``Sigma_hat``; the per-row predictive covariance is ``Sigma_hat`` times a
   scalar, which gives the same rectified posture), its diagonal
   (``"diagonal"``) and the identity (``"identity"``; with slides: an SD of
   1 radian per angle and 1 length unit per slide);
5. measure the distance of every joint from its true (measured) position,
   before and after, and report per joint the median in mm, in the layout of
   the paper's Table 2, and the median per-posture percentage reduction (its
   Table 1).

Input layout (the simulated population's, :meth:`rectipose.simulate.Population.to_frame`;
the column conventions of the ``rectipose`` tables):

- ``subject``: subject identifier (any type);
- one column per coordinate of the model (``linkage.coordinate_names``): true
  angles in **degrees**; slides (a tree's translational coordinates, e.g. a
  floating pelvis) in the model's length unit (mm);
- ``<point>_target_x``, ``<point>_target_y``, ``<point>_target_z``: the target of
  the constrained point (mm; exactly one point has target columns);
- segment lengths, one column per segment name (mm) and/or true joint
  coordinates ``<p>_x``, ``<p>_y``, ``<p>_z`` for every point ``p`` (mm). When
  lengths are missing they are the distances between each segment's two points
  (its parent point and its own; a tree's branches included), which a joint
  with slides does not preserve: a model with slides needs the length columns;
  when the coordinates are missing they are the forward kinematics of the
  angles; given coordinates are moved so that the root is at the model's root
  position;
- the covariates (by default the target columns and ``stature`` if present).

Rows with a missing value in a needed column are left out (and counted in
``notes``); the others are unaffected. When the coordinates and the forward
kinematics of the angles disagree (median above ``CONSISTENCY_MM``), a note
says so: the errors are measured against the coordinates. With real data, derive the angles from
measured joint centres first (``linkage.fit_angles`` / ``rectipose fit``).

Examples
--------
>>> from rectipose.simulate import simulate_population
>>> from rectipose.study import loso_study
>>> res = loso_study(simulate_population(4, 12, seed=0), methods=("exact",), limits=(False,))
>>> sorted({r["covariance"] for r in res.records})
['diagonal', 'identity', 'model']
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .linkage import Linkage

__all__ = ["COVARIANCES", "StudyResult", "loso_study", "plot_study", "read_table"]

#: The covariances compared, in report order.
COVARIANCES = ("model", "diagonal", "identity")
METHODS = ("paper", "exact")
#: What the tables and the figure of a study on a simulated population say about its data.
SIMULATED_CAPTION = "simulated population (rectipose simulate), not measured data"
#: Median misfit (mm) between the coordinates and the angles' forward kinematics above which a note is added.
CONSISTENCY_MM = 0.5


def read_table(path) -> Any:
    """Read a ``.csv`` or ``.parquet`` table (by extension) into a DataFrame."""
    from pathlib import Path

    import pandas as pd

    from .tables.chunks import _read_errors, read_error

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"Expected an existing input file, got {str(path)!r}")
    suffix = path.suffix.lower()
    if suffix not in (".csv", ".parquet", ".pq"):
        raise ValueError(f"Expected an input file ending in .csv or .parquet, got {str(path)!r}")
    try:
        if suffix == ".csv":
            return pd.read_csv(path)
        return pd.read_parquet(path, page_checksum_verification=True)
    except pd.errors.EmptyDataError:
        raise ValueError(f"Input file {str(path)!r} is empty (expected a header row)") from None
    except _read_errors() as exc:
        raise read_error(str(path), exc) from None


@dataclass
class StudyResult:
    """Outcome of :func:`~rectipose.study.loso_study`.

    Attributes
    ----------
    records : list of dict
        One per covariance x method x limits x joint (the linkage's points
        after the root, then ``"total"``, the sum over those joints):
        ``{"covariance", "method", "limits", "joint", "before_mm", "after_mm",
        "reduction_pct", "n_postures", "n_failed"}``. ``before_mm`` and
        ``after_mm`` are medians over postures of the joint's distance from its
        true position; ``reduction_pct`` is the median per-posture
        ``100 (before - after) / before``; ``n_failed`` counts postures the
        rectification flagged (they keep their closest approach).
    before : ndarray, shape (N, n_joints)
        Per-posture error before rectification, mm (``n_joints`` includes "total").
    after : dict
        ``(covariance, method, limits) -> ndarray (N, n_joints)`` after rectification.
    joints : tuple of str
    n_subjects, n_postures : int
    covariates : tuple of str
    design : tuple of str
        Names of the prediction model's design columns.
    notes : list of str
        Rows left out, variants skipped, and why.
    seconds : float
        Wall time.
    source : str, optional
        ``"simulated"`` when every row's ``source`` column says so (the tables of
        :mod:`rectipose.simulate`): the tables and the figure then say that the
        data are simulated, not measured.
    """

    records: list[dict[str, Any]]
    before: np.ndarray
    after: dict[tuple[str, str, bool], np.ndarray]
    joints: tuple[str, ...]
    n_subjects: int
    n_postures: int
    covariates: tuple[str, ...]
    design: tuple[str, ...]
    notes: list[str] = field(default_factory=list)
    seconds: float = 0.0
    source: str | None = None

    @property
    def data_label(self) -> str | None:
        """A caption for tables and figures of a study on simulated data, else ``None``."""
        return SIMULATED_CAPTION if self.source == "simulated" else None

    def to_dict(self) -> dict[str, Any]:
        """The JSON document: metadata plus the tidy ``results`` records."""
        return {
            "study": "leave-one-subject-out",
            "n_subjects": self.n_subjects,
            "n_postures": self.n_postures,
            "covariates": list(self.covariates),
            "design": list(self.design),
            "notes": list(self.notes),
            "source": self.source,
            "results": self.records,
        }

    def to_frame(self):
        """The records as a DataFrame (needs pandas)."""
        import pandas as pd

        return pd.DataFrame(self.records)

    def table(self) -> str:
        """Readable tables: median error (mm) before/after (paper's Table 2) and % reduction (Table 1)."""
        w = max([10] + [len(j) + 1 for j in self.joints])  # a tree's point names can be long
        head = f"{'covariance':10s} {'method':6s} {'limits':6s} {'':6s}" + "".join(
            f"{j:>{w}s}" for j in self.joints
        )
        lines = [
            f"Median joint-location error (mm), leave-one-subject-out: {self.n_subjects} subjects, "
            f"{self.n_postures} postures" + (f"; {self.data_label}" if self.data_label else ""),
            head,
            f"{'-':10s} {'-':6s} {'-':6s} {'before':6s}"
            + "".join(f"{v:{w}.1f}" for v in np.median(self.before, axis=0)),
        ]
        by = {(r["covariance"], r["method"], r["limits"], r["joint"]): r for r in self.records}
        variants = list(self.after)
        for cov, method, lim in variants:
            vals = [by[(cov, method, lim, j)]["after_mm"] for j in self.joints]
            lines.append(
                f"{cov:10s} {method:6s} {('on' if lim else 'off'):6s} {'after':6s}"
                + "".join(f"{v:{w}.1f}" for v in vals)
            )
        lines += ["", "Median reduction of the joint-location error (%)", head]
        for cov, method, lim in variants:
            vals = [by[(cov, method, lim, j)]["reduction_pct"] for j in self.joints]
            lines.append(
                f"{cov:10s} {method:6s} {('on' if lim else 'off'):6s} {'':6s}"
                + "".join(f"{v:{w}.0f}" for v in vals)
            )
        failed = {v: int(self._failed[v]) for v in variants if self._failed.get(v)}
        if failed:
            lines.append("")
            lines.append(
                "postures not solved (kept at their closest approach): "
                + ", ".join(
                    f"{c}/{m}/limits {'on' if lim else 'off'}: {n}" for (c, m, lim), n in failed.items()
                )
            )
        for note in self.notes:
            lines.append(f"note: {note}")
        return "\n".join(lines)

    @property
    def _failed(self) -> dict[tuple[str, str, bool], int]:
        out = {}
        for r in self.records:
            out[(r["covariance"], r["method"], r["limits"])] = r["n_failed"]
        return out

    @property
    def n_failed(self) -> int:
        """Postures not solved, summed over all variants."""
        return int(sum(self._failed.values()))


def _supports_limits() -> bool:
    from .simulate import _supports_limits as supports

    return supports()


def _column_groups(frame, link: Linkage, point: str | None) -> tuple[str, list[str]]:
    from ._validation import closest_names

    axes = "xyz"[: link.dim]
    cols = [str(c) for c in frame.columns]
    if point is None:
        found = [p for p in link.point_names if all(f"{p}_target_{a}" in cols for a in axes)]
        if not found:
            want = [f"{link.point_names[-1]}_target_{a}" for a in axes]
            raise ValueError(
                f"Expected target columns such as {want}, got none for any point of the model "
                f"({closest_names(want[0], cols)})"
            )
        if len(found) > 1:
            raise ValueError(f"Expected target columns for exactly one point, got {found}: pass point=")
        point = found[0]
    link.point_index(point)
    targets = [f"{point}_target_{a}" for a in axes]
    for c in targets:
        if c not in cols:
            raise ValueError(f"Missing target column {c!r}: {closest_names(c, cols)}")
    return point, targets


def loso_study(
    frame: Any,
    *,
    linkage: Linkage | str | None = None,
    covariates: Sequence[str] | None = None,
    poly: Sequence[str] | None = None,
    degree: int = 2,
    spline: Sequence[str] | None = None,
    shrinkage: None | str | float = None,
    covariances: Sequence[str] = COVARIANCES,
    methods: Sequence[str] = METHODS,
    limits: Sequence[bool] = (False, True),
    point: str | None = None,
    subject: str = "subject",
) -> StudyResult:
    """Leave-one-subject-out study of prediction + rectification (see the module docstring).

    Parameters
    ----------
    frame : DataFrame
        Postures in the documented layout (angles in degrees, lengths and
        coordinates in mm).
    linkage : Linkage or str, optional
        The model (default: the seated-reach linkage); a string is a model
        specification (built-in name or TOML path).
    covariates : sequence of str, optional
        Covariate columns (default: the target columns, plus ``stature`` if present).
    poly : sequence of str, optional
        Covariates with polynomial terms of degree ``degree`` (default: the target columns).
    degree : int, default 2
        Polynomial degree.
    spline : sequence of str, optional
        Covariates with natural-spline terms (see :class:`~rectipose.predict.AnglePredictor`).
    shrinkage : None, "auto" or float
        Residual covariance estimator of the prediction model.
    covariances : sequence of {"model", "diagonal", "identity"}
        Covariances compared.
    methods : sequence of {"paper", "exact"}
        Rectification methods.
    limits : sequence of bool, default (False, True)
        Without and/or with the joint limits (``rectify(..., limits=True)``).
        Skipped with a note when this rectipose's ``rectify`` has no ``limits=``.
    point : str, optional
        Constrained point (default: the one with target columns).
    subject : str, default "subject"
        Subject column.

    Returns
    -------
    result : StudyResult
    """
    from .models import seated_reach
    from .predict import AnglePredictor
    from .rectify import rectify

    t0 = time.perf_counter()
    if linkage is None:
        link = seated_reach()
    elif isinstance(linkage, str):
        from .models import load_model

        link = load_model(linkage)
    else:
        link = linkage
    if not isinstance(link, Linkage):
        raise ValueError(f"Expected a Linkage or a model name as linkage, got {type(link).__name__}")
    if not hasattr(frame, "columns"):
        raise ValueError(f"Expected a DataFrame as frame, got {type(frame).__name__}")
    for c in covariances:
        if c not in COVARIANCES:
            raise ValueError(f"Expected covariances among {COVARIANCES}, got {c!r}")
    for m in methods:
        if m not in METHODS:
            raise ValueError(f"Expected methods among {METHODS}, got {m!r}")
    limits = [bool(v) for v in limits]
    if not covariances or not methods or not limits:
        raise ValueError("Expected at least one covariance, method and limits setting, got an empty choice")
    from ._validation import closest_names

    cols = [str(c) for c in frame.columns]
    if subject not in cols:
        raise ValueError(f"Missing subject column {subject!r}: {closest_names(subject, cols)}")
    for name, slide in zip(link.coordinate_names, link.is_slide):
        if name not in cols:
            what = f"slide column {name!r} ({link.unit})" if slide else f"angle column {name!r} (degrees)"
            raise ValueError(f"Missing {what}: {closest_names(name, cols)}")
    point, target_cols = _column_groups(frame, link, point)
    if covariates is None:
        covariates = target_cols + (["stature"] if "stature" in cols else [])
        if poly is None:
            poly = target_cols
    covariates = list(covariates)
    for c in covariates:
        if c not in cols:
            raise ValueError(f"Missing covariate column {c!r}: {closest_names(c, cols)}")
    axes = "xyz"[: link.dim]
    point_cols = [f"{p}_{a}" for p in link.point_names for a in axes]
    has_points = all(c in cols for c in point_cols)
    has_lengths = all(s in cols for s in link.segment_names)
    if has_points and not has_lengths and link.has_slides:
        sliding = [s.name for s in link.segments if s.slide_names]
        raise ValueError(
            f"Expected segment length columns {list(link.segment_names)} ({link.unit}) for a model with "
            f"slides: the distance between a sliding joint's points (segments {sliding}) is not its "
            "segment's length, so the lengths cannot be taken from the joint coordinates"
        )
    if not (has_points or has_lengths):
        missing = [s for s in link.segment_names if s not in cols]
        raise ValueError(
            f"Expected segment length columns {list(link.segment_names)} (mm) or joint coordinate columns "
            f"{point_cols[:3]}... (mm), got neither (missing lengths {missing})"
        )

    notes: list[str] = []
    numeric = [*link.coordinate_names, *target_cols]
    numeric += list(link.segment_names) if has_lengths else []
    numeric += point_cols if has_points else []
    need = list(dict.fromkeys(numeric + covariates + [subject]))
    for c in numeric:
        try:
            frame[c].to_numpy(dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"Expected numeric values in column {c!r}, got dtype {frame[c].dtype}") from None
    ok = ~frame[need].isna().any(axis=1).to_numpy()
    if not ok.all():
        notes.append(f"{int((~ok).sum())} row(s) with missing values left out")
    data = frame.loc[ok].reset_index(drop=True)
    n = len(data)
    subjects = data[subject].to_numpy()
    levels = list(dict.fromkeys(subjects.tolist()))
    if len(levels) < 2:
        raise ValueError(f"Expected at least 2 subjects in column {subject!r}, got {len(levels)}")

    from .simulate import _from_table_units

    theta_true = _from_table_units(link, data[list(link.coordinate_names)].to_numpy(dtype=float))
    targets = data[target_cols].to_numpy(dtype=float)
    if has_points:
        true_pts = data[point_cols].to_numpy(dtype=float).reshape(n, link.n_points, link.dim)
    if has_lengths:
        lengths = data[list(link.segment_names)].to_numpy(dtype=float)
    else:
        lengths = np.linalg.norm(true_pts[:, 1:] - true_pts[:, link.parents], axis=-1)
        notes.append("segment lengths taken from the joint coordinates (no length columns)")
    if not has_points:
        true_pts = link.forward(theta_true, lengths)
        notes.append(
            "true joint coordinates are the forward kinematics of the angles (no coordinate columns)"
        )
    else:
        true_pts = true_pts - (true_pts[:, :1] - link.root_position[: link.dim])
        misfit = np.median(np.linalg.norm(link.forward(theta_true, lengths) - true_pts, axis=-1), axis=0)
        if misfit.max() > CONSISTENCY_MM:
            worst = int(np.argmax(misfit))
            notes.append(
                f"the joint coordinates differ from the forward kinematics of the angles by a median "
                f"{misfit[worst]:.1f} mm at {link.point_names[worst]!r}: errors are measured against the "
                "coordinates; check that the angles follow the model's conventions"
            )

    supports = _supports_limits()
    if any(limits) and not supports:
        notes.append(
            "rectify() in this rectipose has no limits= keyword: the limits=true variants are omitted"
        )
        limits = [v for v in limits if not v]
        if not limits:
            raise ValueError("Expected limits=(False,) or a rectipose whose rectify() accepts limits=")

    X = data[covariates]
    Y = theta_true
    theta_hat = np.full_like(theta_true, np.nan)
    cov_by_subject: dict[Any, np.ndarray] = {}
    design: tuple[str, ...] = ()
    index = {s: np.flatnonzero(subjects == s) for s in levels}
    for s in levels:
        test = index[s]
        train = np.setdiff1d(np.arange(n), test)
        model = AnglePredictor(poly=poly, degree=degree, spline=spline, shrinkage=shrinkage)
        try:
            model.fit(X.iloc[train], Y[train])
        except ValueError as exc:
            raise ValueError(f"Prediction model without subject {s!r}: {exc}") from None
        theta_hat[test] = np.asarray(model.predict(X.iloc[test]), dtype=float)
        cov_by_subject[s] = model.residual_cov_
        design = model.feature_names_out_

    def joint_errors(theta: np.ndarray) -> np.ndarray:
        pts = link.forward(theta, lengths)
        d = np.linalg.norm(pts[:, 1:] - true_pts[:, 1:], axis=-1)
        return np.concatenate([d, d.sum(axis=1, keepdims=True)], axis=1)

    joints = tuple(link.point_names[1:]) + ("total",)
    before = joint_errors(theta_hat)
    after: dict[tuple[str, str, bool], np.ndarray] = {}
    records: list[dict[str, Any]] = []
    for cov_kind in covariances:
        for method in methods:
            for lim in limits:
                theta_r = np.empty_like(theta_hat)
                converged = np.zeros(n, dtype=bool)
                kwargs: dict[str, Any] = {"limits": True} if lim else {}
                groups = [(None, np.arange(n))] if cov_kind == "identity" else list(index.items())
                try:
                    for s, rows in groups:
                        if cov_kind == "identity":
                            cov = np.eye(link.dof)
                        elif cov_kind == "model":
                            cov = cov_by_subject[s]
                        else:
                            cov = np.diag(np.diag(cov_by_subject[s]))
                        res = rectify(
                            link,
                            theta_hat[rows],
                            targets[rows],
                            cov,
                            point=point,
                            lengths=lengths[rows],
                            method=method,
                            **kwargs,
                        )
                        theta_r[rows] = res.theta
                        converged[rows] = res.converged
                except ValueError as exc:
                    if not lim:
                        raise
                    notes.append(f"{cov_kind}/{method} with limits skipped: {exc}")
                    continue
                err = joint_errors(theta_r)
                after[(cov_kind, method, lim)] = err
                with np.errstate(invalid="ignore", divide="ignore"):
                    red = np.where(before > 0, 100.0 * (before - err) / before, np.nan)
                for k, joint in enumerate(joints):
                    records.append(
                        {
                            "covariance": cov_kind,
                            "method": method,
                            "limits": lim,
                            "joint": joint,
                            "before_mm": float(np.median(before[:, k])),
                            "after_mm": float(np.median(err[:, k])),
                            "reduction_pct": float(np.nanmedian(red[:, k])),
                            "n_postures": int(n),
                            "n_failed": int(n - converged.sum()),
                        }
                    )
    return StudyResult(
        records=records,
        before=before,
        after=after,
        joints=joints,
        n_subjects=len(levels),
        n_postures=n,
        covariates=tuple(covariates),
        design=tuple(design),
        notes=notes,
        seconds=time.perf_counter() - t0,
        source=_source(frame),
    )


def _source(frame: Any) -> str | None:
    """``"simulated"`` when the table's ``source`` column says so in every row, else ``None``."""
    from .simulate import SIMULATED, SOURCE_COLUMN

    if SOURCE_COLUMN not in frame.columns or len(frame) == 0:
        return None
    return SIMULATED if bool((frame[SOURCE_COLUMN].astype(str) == SIMULATED).all()) else None


def plot_study(result: StudyResult, ax: Any = None):
    """Bar chart of the median error per joint, before and after, per covariance.

    A study on a simulated population (``result.source == "simulated"``) says so:
    in the subtitle of a new figure, in each title on given axes.

    Parameters
    ----------
    result : StudyResult
    ax : sequence of matplotlib Axes, optional
        One axis per covariance in the result; default a new figure.

    Returns
    -------
    axes : list of matplotlib Axes
    """
    import matplotlib.pyplot as plt

    covs = list(dict.fromkeys(k[0] for k in result.after))
    if ax is None:
        fig, axes = plt.subplots(1, len(covs), figsize=(4.2 * len(covs), 3.8), sharey=True, squeeze=False)
        axes = list(axes[0])
        title = (
            f"Leave-one-subject-out: {result.n_subjects} subjects, {result.n_postures} postures "
            "(median joint-location error)"
        )
        fig.suptitle(title + (f"\n{result.data_label}" if result.data_label else ""))
    else:
        axes = list(np.atleast_1d(ax))
        if len(axes) != len(covs):
            raise ValueError(f"Expected {len(covs)} axes (one per covariance), got {len(axes)}")
    joints = [j for j in result.joints if j != "total"]
    idx = [result.joints.index(j) for j in joints]
    x = np.arange(len(joints))
    for a, cov in zip(axes, covs):
        variants = [k for k in result.after if k[0] == cov]
        width = 0.8 / (len(variants) + 1)
        a.bar(
            x - 0.4 + width / 2, np.median(result.before[:, idx], axis=0), width, color="0.6", label="before"
        )
        for i, key in enumerate(variants):
            _, method, lim = key
            a.bar(
                x - 0.4 + width * (i + 1.5),
                np.median(result.after[key][:, idx], axis=0),
                width,
                color="C0" if method == "paper" else "C1",
                hatch="//" if lim else None,
                edgecolor="white" if lim else None,
                label=f"{method}{' + limits' if lim else ''}",
            )
        a.set_xticks(x, joints)
        simulated = " (simulated data)" if ax is not None and result.data_label else ""
        a.set_title(f"covariance: {cov}{simulated}")
        a.grid(axis="y", alpha=0.3)
    axes[0].set_ylabel("median error (mm)")
    if ax is None:
        handles, labels = axes[0].get_legend_handles_labels()
        fig = axes[0].figure
        fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize="small", frameon=False)
        fig.tight_layout(rect=(0, 0.07, 1, 1))
    else:
        axes[-1].legend(fontsize="small")
    return axes
