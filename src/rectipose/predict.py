"""Predicting angles with their predictive covariance: a multivariate linear model.

:class:`AnglePredictor` fits all angles at once on the same covariates (the
columns of ``X`` are the user's choice: target coordinates, stature, sex, ...),
optionally with polynomial terms and/or natural cubic spline terms of chosen
columns, by ordinary least squares (the multivariate linear model
``Y = D B + E`` with rows of ``E`` i.i.d. ``N(0, Sigma)``). For a new row with
design vector ``d0`` it returns the prediction ``d0^T B_hat`` and the
predictive covariance

    ``Sigma_hat * (1 + d0^T (D^T D)^-1 d0)``

where ``Sigma_hat = E_hat^T E_hat / (n - k)`` is the unbiased residual
covariance (``k`` design columns): the residual scatter of the angles,
inflated for the uncertainty of the estimated coefficients. Under the model,
``(y0 - y0_hat)`` has exactly this covariance in expectation, each angle's
``(y0_j - y0_hat_j) / sqrt(C_jj)`` is Student-t with ``n - k`` degrees of freedom
(:meth:`AnglePredictor.predict_interval`) and the squared Mahalanobis distance
``T2`` of the whole vector satisfies ``T2 (n - k - q + 1) / (q (n - k)) ~ F(q, n - k - q + 1)``
(Hotelling; :meth:`AnglePredictor.prediction_region`).

The model is unit-agnostic: predictions and covariances are in the units of
``Y``. For :func:`rectipose.rectify`, fit on angles in radians (or convert).
Because the predictive covariance is ``Sigma_hat`` times a per-row scalar, and
only relative sizes of ``Sigma`` matter to rectification, rectifying with
``Sigma_hat`` or with a row's predictive covariance gives the same posture.

Examples
--------
>>> import numpy as np
>>> from rectipose.predict import AnglePredictor
>>> rng = np.random.default_rng(0)
>>> X = rng.normal(size=(200, 2))
>>> Y = X @ [[1.0, 0.0], [0.5, 2.0]] + 0.1 * rng.normal(size=(200, 2))
>>> model = AnglePredictor().fit(X, Y)
>>> mean, cov = model.predict(X[:3], return_cov=True)
>>> mean.shape, cov.shape
((3, 2), (3, 2, 2))
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import combinations_with_replacement
from typing import Any

import numpy as np

from ._validation import as_real_array, check_level

__all__ = ["AnglePredictor", "natural_spline_basis"]

#: Largest acceptable condition number of the (standardised) design matrix.
MAX_CONDITION = 1e10


def natural_spline_basis(x: Any, knots: Any) -> np.ndarray:
    """Natural cubic spline basis without the constant (Hastie, Tibshirani & Friedman, eq. 5.4-5.5).

    With knots ``k_1 < ... < k_K``: ``N_1(x) = x`` and for ``j = 1..K-2``
    ``N_{j+1}(x) = d_j(x) - d_{K-1}(x)``, ``d_j(x) = ((x - k_j)_+^3 - (x - k_K)_+^3) / (k_K - k_j)``.
    Together with a constant these span the natural cubic splines with those
    knots: cubic between knots, twice continuously differentiable, linear
    beyond the boundary knots.

    Parameters
    ----------
    x : array_like, shape (n,)
    knots : array_like, shape (K,)
        Strictly increasing, ``K >= 2``.

    Returns
    -------
    basis : ndarray, shape (n, K - 1)
    """
    x = np.asarray(x, dtype=float)
    knots = np.asarray(knots, dtype=float)
    if knots.ndim != 1 or knots.size < 2 or np.any(np.diff(knots) <= 0):
        raise ValueError(f"Expected at least 2 strictly increasing knots, got {knots.tolist()}")
    last = knots[-1]

    def d(j: int) -> np.ndarray:
        return (np.maximum(x - knots[j], 0.0) ** 3 - np.maximum(x - last, 0.0) ** 3) / (last - knots[j])

    cols = [x]
    if knots.size > 2:
        dk = d(knots.size - 2)
        cols += [d(j) - dk for j in range(knots.size - 2)]
    return np.stack(cols, axis=-1)


def _is_frame(obj: Any) -> bool:
    return hasattr(obj, "columns") and hasattr(obj, "iloc")


def _is_categorical(series: Any) -> bool:
    import pandas as pd

    dtype = series.dtype
    return (
        isinstance(dtype, pd.CategoricalDtype)
        or pd.api.types.is_bool_dtype(dtype)
        or pd.api.types.is_object_dtype(dtype)
        or pd.api.types.is_string_dtype(dtype)
    )


class AnglePredictor:
    """Multivariate linear model of angles on covariates, with predictive covariance.

    scikit-learn style: hyper-parameters in the constructor, ``fit(X, Y)``,
    then ``predict(X, return_cov=True)``; learned attributes end in ``_``.

    Parameters
    ----------
    poly : sequence of str or int, optional
        Covariates (column names of a DataFrame ``X``, or column indices of an
        array) expanded to all monomials up to total degree ``degree``,
        interactions included (e.g. the target coordinates).
    degree : int, default 2
        Degree of the polynomial in the ``poly`` columns.
    spline : sequence of str or int, optional
        Covariates given natural cubic spline terms (additive main effects),
        with ``n_knots`` knots at equally spaced quantiles of the training data
        (boundary knots at its minimum and maximum). Disjoint from ``poly``.
    n_knots : int, default 4
        Knots per spline covariate (``>= 2``; ``n_knots - 1`` terms each).
    shrinkage : None, "auto" or float, default None
        Residual covariance estimator: ``None`` the unbiased
        ``E^T E / (n - k)``; otherwise passed to
        :func:`rectipose.covariance.from_residuals` (shrinkage towards the
        diagonal, for few subjects and many angles).

    Attributes
    ----------
    coef_ : ndarray, shape (k, q)
        Coefficients of the design columns ``feature_names_out_`` (intercept
        first), in the units of ``Y`` per unit of each (raw, unscaled) term.
    residual_cov_ : ndarray, shape (q, q)
        Residual covariance ``Sigma_hat``.
    feature_names_in_ : tuple of str
        Covariate names (``"x0", "x1", ...`` for arrays).
    feature_names_out_ : tuple of str
        Names of the design columns.
    output_names_ : tuple of str
        Names of the outputs (``Y``'s columns, or ``"y0", ...``).
    n_samples_ : int
        Rows used in the fit.
    dof_resid_ : int
        Residual degrees of freedom ``n - k``.

    Notes
    -----
    Other covariates enter linearly. Non-numeric DataFrame columns (object,
    string, category, bool; e.g. ``sex``) are treatment-coded against their
    first level in sorted order. An intercept is always included.
    """

    def __init__(
        self,
        *,
        poly: Sequence[str | int] | None = None,
        degree: int = 2,
        spline: Sequence[str | int] | None = None,
        n_knots: int = 4,
        shrinkage: None | str | float = None,
    ) -> None:
        self.poly = poly
        self.degree = degree
        self.spline = spline
        self.n_knots = n_knots
        self.shrinkage = shrinkage

    def __repr__(self) -> str:
        return (
            f"AnglePredictor(poly={self.poly!r}, degree={self.degree!r}, spline={self.spline!r}, "
            f"n_knots={self.n_knots!r}, shrinkage={self.shrinkage!r})"
        )

    # ------------------------------------------------------------------ design
    def _columns(self, X: Any) -> tuple[list[np.ndarray], list[str], list[Any]]:
        """Split ``X`` into numeric columns (float arrays) per covariate, with their names and kinds."""
        if _is_frame(X):
            names = [str(c) for c in X.columns]
            cols, kinds = [], []
            for col in X.columns:
                series = X[col]
                if _is_categorical(series):
                    cols.append(series.to_numpy(dtype=object))
                    kinds.append("cat")
                else:
                    cols.append(series.to_numpy(dtype=float))
                    kinds.append("num")
            return cols, names, kinds
        arr = as_real_array(X, "X (a numeric array or a DataFrame)")
        if arr.ndim == 1:
            arr = arr[:, None]
        if arr.ndim != 2:
            raise ValueError(f"Expected X with shape (n, p), got shape {arr.shape}")
        names = [f"x{i}" for i in range(arr.shape[1])]
        return [arr[:, i] for i in range(arr.shape[1])], names, ["num"] * arr.shape[1]

    def _resolve(self, spec: Sequence[str | int] | None, names: list[str], what: str) -> list[int]:
        if spec is None:
            return []
        if isinstance(spec, (str, int)):
            spec = [spec]
        out = []
        for item in spec:
            if isinstance(item, (int, np.integer)) and not isinstance(item, bool):
                if not 0 <= item < len(names):
                    raise ValueError(f"Expected {what} column indices in [0, {len(names)}), got {item}")
                out.append(int(item))
            elif str(item) in names:
                out.append(names.index(str(item)))
            else:
                from ._validation import closest_names

                raise ValueError(f"Unknown {what} column {item!r}: {closest_names(str(item), names)}")
        return out

    def _design(self, X: Any) -> tuple[np.ndarray, np.ndarray]:
        """Design matrix (n, k) of the raw covariates, and the rows with missing values."""
        cols, names, kinds = self._columns(X)
        if names != list(self.feature_names_in_):
            raise ValueError(
                f"Expected the covariates {list(self.feature_names_in_)} (in that order), got {names}"
            )
        n = len(cols[0]) if cols else 0
        bad = np.zeros(n, dtype=bool)
        parts = [np.ones((n, 1))]
        z = {}
        for i, (col, kind) in enumerate(zip(cols, kinds)):
            if kind != self._kinds[i]:
                want = "numeric" if self._kinds[i] == "num" else "categorical"
                raise ValueError(f"Expected column {names[i]!r} to be {want} as in the fit")
            if kind == "num":
                bad |= ~np.isfinite(col)
                z[i] = col
        for i, kind in enumerate(kinds):
            if kind == "cat":
                col = cols[i]
                import pandas as pd

                missing = np.asarray(pd.isna(col), dtype=bool)
                bad |= missing
                levels = self._levels[i]
                known = set(levels)
                unknown = sorted({str(v) for v, m in zip(col, missing) if not m and v not in known})
                if unknown:
                    raise ValueError(
                        f"Unknown level(s) {unknown} in column {names[i]!r}: levels seen in the fit are "
                        f"{[str(v) for v in levels]}"
                    )
                parts.append(
                    np.stack([(col == lev).astype(float) for lev in levels[1:]], axis=-1)
                    if len(levels) > 1
                    else np.zeros((n, 0))
                )
            elif i in self._poly_idx:
                continue
            elif i in self._spline_idx:
                zi = np.where(np.isfinite(z[i]), z[i], 0.0)
                parts.append(natural_spline_basis(zi, self._knots[i]))
            else:
                parts.append(z[i][:, None])
        if self._poly_idx:
            zp = np.stack([np.where(np.isfinite(z[i]), z[i], 0.0) for i in self._poly_idx], axis=-1)
            for combo in self._monomials:
                parts.append(np.prod(zp[:, list(combo)], axis=1, keepdims=True))
        design = np.concatenate(parts, axis=1)
        design[bad] = np.nan
        return design, bad

    def _feature_names(self, names: list[str], kinds: list[str]) -> list[str]:
        out = ["1"]
        for i, kind in enumerate(kinds):
            if kind == "cat":
                out += [f"{names[i]}[{lev}]" for lev in self._levels[i][1:]]
            elif i in self._poly_idx:
                continue
            elif i in self._spline_idx:
                out += [names[i]] + [f"ns({names[i]})_{j + 1}" for j in range(len(self._knots[i]) - 2)]
            else:
                out.append(names[i])
        for combo in self._monomials:
            counts: dict[str, int] = {}
            for j in combo:
                nm = names[self._poly_idx[j]]
                counts[nm] = counts.get(nm, 0) + 1
            out.append("*".join(nm if c == 1 else f"{nm}^{c}" for nm, c in counts.items()))
        return out

    # ------------------------------------------------------------------ fit / predict
    def fit(self, X: Any, Y: Any) -> AnglePredictor:
        """Fit the model by least squares.

        Parameters
        ----------
        X : DataFrame or array_like, shape (n, p)
            Covariates, one row per posture.
        Y : DataFrame or array_like, shape (n, q)
            Outputs (angles), in any unit (radians for rectification).

        Returns
        -------
        self : AnglePredictor
        """
        if isinstance(self.degree, bool) or int(self.degree) != self.degree or self.degree < 1:
            raise ValueError(f"Expected a positive integer degree, got {self.degree!r}")
        if isinstance(self.n_knots, bool) or int(self.n_knots) != self.n_knots or self.n_knots < 2:
            raise ValueError(f"Expected an integer n_knots >= 2, got {self.n_knots!r}")
        cols, names, kinds = self._columns(X)
        if not cols:
            raise ValueError("Expected at least one covariate column in X, got none")
        if _is_frame(Y):
            out_names = tuple(str(c) for c in Y.columns)
            try:
                y = Y.to_numpy(dtype=float)
            except (TypeError, ValueError):
                raise ValueError(
                    f"Expected numeric columns in Y, got dtypes {list(map(str, Y.dtypes))}"
                ) from None
        else:
            y = np.array(as_real_array(Y, "Y (a numeric array or a DataFrame)"), dtype=float)
            if y.ndim == 1:
                y = y[:, None]
            out_names = tuple(f"y{j}" for j in range(y.shape[1]))
        if y.ndim != 2 or y.shape[0] != len(cols[0]):
            raise ValueError(f"Expected Y with shape ({len(cols[0])}, q) to match X's rows, got {y.shape}")
        self.feature_names_in_ = tuple(names)
        self._kinds = kinds
        self._poly_idx = self._resolve(self.poly, names, "poly")
        self._spline_idx = self._resolve(self.spline, names, "spline")
        both = sorted(set(self._poly_idx) & set(self._spline_idx))
        if both:
            raise ValueError(
                f"Expected poly and spline columns to be disjoint, got {[names[i] for i in both]} in both"
            )
        for i in self._poly_idx + self._spline_idx:
            if kinds[i] != "num":
                raise ValueError(f"Expected numeric poly/spline column, got categorical column {names[i]!r}")
        self._levels, self._knots = {}, {}
        for i, (col, kind) in enumerate(zip(cols, kinds)):
            if kind == "num":
                if not np.all(np.isfinite(col)):
                    raise ValueError(
                        f"Expected finite values in column {names[i]!r} to fit, got "
                        f"{int(np.count_nonzero(~np.isfinite(col)))} missing or infinite"
                    )
            else:
                import pandas as pd

                n_missing = int(np.count_nonzero(pd.isna(col)))
                if n_missing:
                    raise ValueError(
                        f"Expected no missing values in column {names[i]!r} to fit, got {n_missing}"
                    )
                self._levels[i] = sorted(set(col), key=str)
        for i in self._spline_idx:
            knots = np.unique(np.quantile(cols[i], np.linspace(0.0, 1.0, int(self.n_knots))))
            if knots.size < 2:
                raise ValueError(f"Expected at least 2 distinct values in spline column {names[i]!r}")
            self._knots[i] = knots
        self._monomials = [
            combo
            for d in range(1, int(self.degree) + 1)
            for combo in combinations_with_replacement(range(len(self._poly_idx)), d)
        ]
        if not np.all(np.isfinite(y)):
            raise ValueError(
                f"Expected finite values in Y to fit, got {int(np.count_nonzero(~np.isfinite(y)))}"
            )
        design, _ = self._design(X)
        n, k = design.shape
        if n <= k:
            raise ValueError(f"Expected more rows than design columns to fit, got {n} rows for {k} columns")
        # QR of the column-equilibrated design: D = Q R S^-1 with S = diag(1 / |D_j|)
        norms = np.linalg.norm(design, axis=0)
        col_scale = 1.0 / np.where(norms > 0, norms, 1.0)
        q_mat, r_mat = np.linalg.qr(design * col_scale)
        sv = np.linalg.svd(r_mat, compute_uv=False)
        if sv[-1] <= sv[0] / MAX_CONDITION:
            raise ValueError(
                f"Expected a full-rank design, got condition number {sv[0] / max(sv[-1], 1e-300):.3g} "
                f"({k} columns {self._feature_names(names, kinds)}); drop collinear covariates or lower "
                "the degree"
            )
        # whitening map: (D^T D)^-1 = W W^T with W = S R^-1
        self._white = col_scale[:, None] * np.linalg.inv(r_mat)
        coef = self._white @ (q_mat.T @ y)
        resid = y - design @ coef
        self.n_samples_ = n
        self.dof_resid_ = n - k
        self.output_names_ = out_names
        self.feature_names_out_ = tuple(self._feature_names(names, kinds))
        self.residuals_ = resid
        if self.shrinkage is None:
            self.residual_cov_ = resid.T @ resid / (n - k)
        else:
            from .covariance import from_residuals

            self.residual_cov_ = from_residuals(resid, shrinkage=self.shrinkage, ddof=k, center=False)
        self.coef_ = coef
        return self

    def _check_fitted(self) -> None:
        if not hasattr(self, "coef_"):
            raise ValueError("Expected a fitted AnglePredictor, got one not fitted yet: call fit(X, Y) first")

    def leverage(self, X: Any) -> np.ndarray:
        """``d0^T (D^T D)^-1 d0`` per row, shape (n,) (NaN for rows with missing covariates)."""
        self._check_fitted()
        design, _ = self._design(X)
        return np.sum((design @ self._white) ** 2, axis=1)

    def predict(self, X: Any, return_cov: bool = False):
        """Predicted angles and, optionally, their predictive covariance.

        Parameters
        ----------
        X : DataFrame or array_like, shape (n, p)
            Covariates, same columns as in :meth:`fit`.
        return_cov : bool, default False
            Also return the predictive covariance per row.

        Returns
        -------
        mean : ndarray or DataFrame, shape (n, q)
            A DataFrame (columns ``output_names_``, ``X``'s index) when ``X`` is one.
            Rows with a missing covariate are NaN (the others are unaffected).
        cov : ndarray, shape (n, q, q)
            Only with ``return_cov``: ``residual_cov_ * (1 + leverage)``.
        """
        self._check_fitted()
        design, _ = self._design(X)
        mean = design @ self.coef_
        out: Any = mean
        if _is_frame(X):
            import pandas as pd

            out = pd.DataFrame(mean, columns=list(self.output_names_), index=X.index)
        if not return_cov:
            return out
        lev = np.sum((design @ self._white) ** 2, axis=1)
        cov = (1.0 + lev)[:, None, None] * self.residual_cov_
        return out, cov

    def predict_interval(self, X: Any, level: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
        """Per-output prediction intervals (Student t with ``dof_resid_`` degrees of freedom).

        Returns
        -------
        lower, upper : ndarray, shape (n, q)
        """
        from scipy import stats

        level = check_level(level)
        mean, cov = self.predict(np.asarray(X) if not _is_frame(X) else X, return_cov=True)
        mean = np.asarray(mean, dtype=float)
        half = stats.t.ppf(0.5 + level / 2, self.dof_resid_) * np.sqrt(np.diagonal(cov, axis1=1, axis2=2))
        return mean - half, mean + half

    def prediction_region(self, X: Any, Y: Any, level: float = 0.95) -> np.ndarray:
        """Whether each row of ``Y`` lies in the joint ``level`` prediction ellipsoid (Hotelling).

        Returns
        -------
        inside : ndarray of bool, shape (n,)
        """
        from scipy import stats

        level = check_level(level)
        mean, cov = self.predict(X, return_cov=True)
        d = as_real_array(Y, "Y") - np.asarray(mean, dtype=float)
        t2 = np.einsum("ni,nij,nj->n", d, np.linalg.inv(cov), d)
        q, m = d.shape[1], self.dof_resid_
        if m - q + 1 <= 0:
            raise ValueError(f"Expected more residual degrees of freedom than outputs, got {m} for {q}")
        crit = q * m / (m - q + 1) * stats.f.ppf(level, q, m - q + 1)
        return t2 <= crit
