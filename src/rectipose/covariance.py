"""Covariance of the angle prediction: the prior that rectification trusts.

The prediction is taken as ``N(theta~, Sigma)``. Only the relative sizes in
``Sigma`` matter for the rectified posture: scaling ``Sigma`` changes nothing
(it does change the reported Mahalanobis distance). A zero variance locks its
angle: rectification never moves it.

All helpers return a float64 array of shape ``(dof, dof)`` in radians squared
(for a linkage with slides: the slides' rows and columns in the length unit,
``is_slide`` says which; with ``degrees=True`` only the angles are converted).

Examples
--------
>>> from rectipose import covariance
>>> covariance.diagonal([1.0, 2.0], degrees=True).round(8)
array([[0.00030462, 0.        ],
       [0.        , 0.00121847]])
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ._validation import as_real_array, check_bool, check_int, check_name, check_real

__all__ = [
    "isotropic",
    "diagonal",
    "grouped",
    "full",
    "check_covariance",
    "normalise",
    "factor",
    "from_residuals",
    "time_kernel",
]


def _slide_mask(is_slide: Any, dof: int) -> np.ndarray | None:
    """Checked ``is_slide`` (dof,) of bool, or None when there is none to honour."""
    if is_slide is None:
        return None
    mask = np.asarray(is_slide)
    if mask.shape != (dof,) or mask.dtype != bool:
        raise ValueError(
            f"Expected is_slide as {dof} booleans (one per coordinate, e.g. linkage.is_slide), "
            f"got {np.shape(is_slide)} of {mask.dtype}"
        )
    return mask if mask.any() else None


def _to_radians(values: np.ndarray, mask: np.ndarray | None) -> np.ndarray:
    """Degrees to radians along the last axis, slides (``mask``) unchanged."""
    if mask is None:
        return np.deg2rad(values)
    return np.where(mask, values, np.deg2rad(values))


def isotropic(dof: int, sd: float = 1.0, *, degrees: bool = False) -> np.ndarray:
    """``sd**2 * I``: independent, equally accurate angles.

    Parameters
    ----------
    dof : int
        Number of angles.
    sd : float, default 1.0
        Standard deviation of every angle.
    degrees : bool, default False
        Whether ``sd`` is in degrees.

    Returns
    -------
    cov : ndarray, shape (dof, dof)
    """
    dof = check_int(dof, "dof")
    sd = check_real(sd, "sd", low=0.0)
    return diagonal(np.full(dof, sd), degrees=check_bool(degrees, "degrees"))


def diagonal(sd: Any, *, degrees: bool = False, is_slide: Any = None) -> np.ndarray:
    """``diag(sd**2)``: independent coordinates with their own accuracy.

    Parameters
    ----------
    sd : array_like, shape (dof,)
        Standard deviations (zero locks the coordinate): of an angle in
        radians (degrees with ``degrees``), of a slide in the length unit.
    degrees : bool, default False
        Whether the angles' ``sd`` are in degrees.
    is_slide : array_like of bool, shape (dof,), optional
        Which coordinates are slides (``linkage.is_slide``): never converted.

    Returns
    -------
    cov : ndarray, shape (dof, dof)
    """
    sd = as_real_array(sd, "sd")
    degrees = check_bool(degrees, "degrees")
    if sd.ndim != 1 or sd.size == 0:
        raise ValueError(f"Expected sd with shape (dof,), got shape {sd.shape}")
    if not np.all(np.isfinite(sd)) or np.any(sd < 0):
        raise ValueError(f"Expected finite non-negative sd, got {sd.tolist()}")
    mask = _slide_mask(is_slide, sd.size)
    if degrees:
        sd = _to_radians(sd, mask)
    return np.diag(sd**2)


def grouped(
    groups: Mapping[str, Sequence[str]],
    sd: Mapping[str, float],
    angle_names: Sequence[str] | Any,
    *,
    degrees: bool = False,
    default: float | None = None,
) -> np.ndarray:
    """Diagonal covariance with one SD per group of coordinates (the paper's 1:2:3 groups).

    Parameters
    ----------
    groups : mapping of str to sequence of str
        Group name -> names of the angles in that group.
    sd : mapping of str to float
        Group name -> standard deviation of its angles.
    angle_names : sequence of str, or Linkage
        The linkage's coordinate names, in order; a :class:`~rectipose.Linkage`
        gives its ``coordinate_names`` and tells slides (SDs in the length unit,
        never converted) from angles.
    degrees : bool, default False
        Whether the angles' SDs are in degrees.
    default : float, optional
        SD of angles in no group; if ``None``, every angle must be in a group.

    Returns
    -------
    cov : ndarray, shape (dof, dof)

    Examples
    --------
    >>> cov = grouped({"a": ["q1"], "b": ["q2", "q3"]}, {"a": 1, "b": 2}, ["q1", "q2", "q3"])
    >>> np.diag(cov)
    array([1., 4., 4.])
    """
    for what, value in (("groups", groups), ("sd", sd)):
        if not isinstance(value, Mapping):
            raise ValueError(f"Expected {what} as a mapping by group name, got {type(value).__name__}")
    for group, members in groups.items():
        if isinstance(members, str) or not isinstance(members, (Sequence, np.ndarray)):
            raise ValueError(f"Expected a list of angle names for group {group!r}, got {members!r}")
    is_slide = None
    if hasattr(angle_names, "coordinate_names") and hasattr(angle_names, "is_slide"):
        is_slide = angle_names.is_slide
        angle_names = angle_names.coordinate_names
    angle_names = list(angle_names)
    values = np.full(len(angle_names), np.nan)
    for group, members in groups.items():
        if group not in sd:
            raise ValueError(f"Expected an sd for group {group!r}, got groups {sorted(sd)}")
        for name in members:
            check_name(name, angle_names, "angle" if is_slide is None or not any(is_slide) else "coordinate")
            values[angle_names.index(name)] = check_real(sd[group], f"sd[{group!r}]", low=0.0)
    for group in sd:
        check_name(group, list(groups), "group")
    missing = [n for n, v in zip(angle_names, values) if np.isnan(v)]
    if missing:
        if default is None:
            raise ValueError(f"Expected every angle in a group (or a default), got {missing} in none")
        values[np.isnan(values)] = check_real(default, "default", low=0.0)
    return diagonal(values, degrees=degrees, is_slide=is_slide)


def full(matrix: Any, *, dof: int | None = None, degrees: bool = False, is_slide: Any = None) -> np.ndarray:
    """A full (correlated) covariance matrix, validated.

    Parameters
    ----------
    matrix : array_like, shape (dof, dof)
    dof : int, optional
        Expected number of angles.
    degrees : bool, default False
        Whether the matrix is in degrees squared (degrees times the length
        unit between an angle and a slide, the length unit squared between slides).
    is_slide : array_like of bool, shape (dof,), optional
        Which coordinates are slides (``linkage.is_slide``): never converted.

    Returns
    -------
    cov : ndarray, shape (dof, dof)
    """
    if dof is not None:
        dof = check_int(dof, "dof")
    cov = check_covariance(matrix, dof, name="matrix")
    mask = _slide_mask(is_slide, cov.shape[0])
    if not check_bool(degrees, "degrees"):
        return cov
    if mask is None:
        return np.deg2rad(1.0) ** 2 * cov
    s = _to_radians(np.ones(cov.shape[0]), mask)
    return cov * np.outer(s, s)


def check_covariance(cov: Any, dof: int | None = None, name: str = "cov") -> np.ndarray:
    """Validate a covariance matrix: square, matching ``dof``, finite, symmetric, PSD.

    Parameters
    ----------
    cov : array_like, shape (dof, dof)
    dof : int, optional
        Expected size.
    name : str
        Argument name used in error messages.

    Returns
    -------
    cov : ndarray, shape (dof, dof)
        Float64 copy, exactly symmetrised.
    """
    arr = np.array(as_real_array(cov, name), dtype=float)
    if arr.ndim != 2 or arr.shape[0] != arr.shape[1]:
        raise ValueError(f"Expected {name} to be a square matrix, got shape {arr.shape}")
    if dof is not None and arr.shape != (dof, dof):
        raise ValueError(f"Expected {name} with shape ({dof}, {dof}) to match dof, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"Expected {name} with finite entries, got non-finite values")
    if arr.size == 0 or not np.any(arr):
        raise ValueError(f"Expected {name} with at least one positive variance, got all zero")
    # the checks run on the matrix divided by its largest entry: only relative sizes matter,
    # and a matrix of subnormal or huge numbers must neither underflow nor overflow here
    top = np.max(np.abs(arr))
    unit = arr / top
    if not np.allclose(unit, unit.T, rtol=0, atol=1e-10):
        raise ValueError(
            f"Expected {name} to be symmetric, got max |cov - cov.T| = {np.max(np.abs(arr - arr.T)):.3g}"
        )
    arr = np.where(arr == arr.T, arr, 0.5 * arr + 0.5 * arr.T)  # (halving a subnormal loses digits)
    eig = np.linalg.eigvalsh(0.5 * (unit + unit.T))
    if eig[-1] <= 0:
        diag = np.diagonal(arr)
        neg = int(np.sum(diag < 0))
        got = f"{neg} negative variance{'s' if neg != 1 else ''} on the diagonal" if neg else "none"
        raise ValueError(
            f"Expected {name} with at least one positive variance (a positive eigenvalue), got {got}"
            f" (largest eigenvalue {eig[-1] * top:.3g})"
        )
    if eig[0] < -1e-10 * eig[-1]:
        raise ValueError(
            f"Expected {name} to be positive semi-definite, got eigenvalue {eig[0]:.3g} relative to "
            f"its largest entry (eigenvalue {eig[0] * top:.3g} of {name} itself)"
        )
    return arr


def normalise(cov: np.ndarray) -> tuple[np.ndarray, float]:
    """A validated covariance divided by its largest variance, and that variance.

    Rectification depends only on the relative sizes of ``Sigma``; the solvers
    work with ``Sigma / s`` (largest variance 1), so that a covariance of
    subnormal or huge numbers neither underflows nor overflows. Quantities on
    the covariance's own scale (Mahalanobis distance, posterior covariance)
    are rescaled with ``s``.

    Parameters
    ----------
    cov : ndarray, shape (dof, dof)
        A validated covariance (see :func:`check_covariance`).

    Returns
    -------
    unit : ndarray, shape (dof, dof)
        ``cov / s``.
    s : float
        The largest diagonal entry of ``cov`` (positive).

    Examples
    --------
    >>> unit, s = normalise(np.eye(2) * 1e-320)
    >>> unit.tolist(), s
    ([[1.0, 0.0], [0.0, 1.0]], 1e-320)
    """
    s = float(np.max(np.diag(cov)))
    if not (np.isfinite(s) and s > 0):
        raise ValueError(f"Expected a covariance with a positive finite largest variance, got {s!r}")
    unit = cov / s
    return 0.5 * unit + 0.5 * unit.T, s


def factor(cov: np.ndarray) -> np.ndarray:
    """A factor ``L`` with ``L @ L.T == cov`` on the range of ``cov``.

    Zero-variance directions are dropped, so ``L`` has shape ``(dof, rank)``.
    Rectification works in the whitened coordinates ``z`` with
    ``theta = theta~ + L @ z``, where the objective is ``|z|**2``.

    Parameters
    ----------
    cov : ndarray, shape (dof, dof)
        A validated covariance.

    Returns
    -------
    L : ndarray, shape (dof, rank)
    """
    diag = np.diag(np.diag(cov))
    if np.array_equal(cov, diag):
        var = np.diag(cov)
        keep = np.flatnonzero(var > 0)
        out = np.zeros((cov.shape[0], keep.size))
        out[keep, np.arange(keep.size)] = np.sqrt(var[keep])
        return out
    eig, vec = np.linalg.eigh(cov)
    keep = eig > 1e-12 * eig[-1]
    return vec[:, keep] * np.sqrt(eig[keep])


def from_residuals(
    residuals: Any,
    *,
    shrinkage: str | float | None = "auto",
    ddof: int = 1,
    center: bool = True,
    degrees: bool = False,
    return_shrinkage: bool = False,
    is_slide: Any = None,
) -> np.ndarray | tuple[np.ndarray, float]:
    """Covariance of the angle predictions estimated from residuals, shrunk when samples are few.

    With ``n`` residual vectors ``r_k`` (rows), the sample covariance is
    ``S = sum_k r_k r_k^T / (n - ddof)`` (after subtracting the column means
    when ``center``). With few rows ``S`` is noisy and, for ``n <= dof``,
    singular; the estimate is then shrunk towards its own diagonal
    ``T = diag(S)`` (variances kept, correlations pulled towards zero)::

        Sigma = (1 - lam) S + lam T

    ``shrinkage="auto"`` uses the Ledoit-Wolf-type optimal intensity for this
    target (Schäfer & Strimmer 2005, Stat. Appl. Genet. Mol. Biol. 4:32, target
    "D"), the estimate of the ``lam`` minimising the expected squared Frobenius
    error::

        lam = sum_{i != j} Var^(s_ij) / sum_{i != j} s_ij^2,   clipped to [0, 1]

    with ``Var^(s_ij) = n / ((n - 1)^3) sum_k (w_kij - w_bar_ij)^2``,
    ``w_kij = r_ki r_kj`` (centred residuals when ``center``). ``lam -> 0`` as
    ``n`` grows (the estimator is consistent), and for ``lam > 0`` with positive
    variances the result is positive definite even when ``n <= dof``.

    Parameters
    ----------
    residuals : array_like, shape (n, dof)
        One residual vector (e.g. observed minus predicted angles) per row,
        radians (or degrees with ``degrees=True``). Must be finite.
    shrinkage : "auto", float in [0, 1], or None, default "auto"
        Shrinkage intensity ``lam``; ``None`` (or 0) gives ``S``.
    ddof : int, default 1
        Degrees of freedom used up: ``n - ddof`` divides the sums (use the
        number of regression coefficients per angle for regression residuals,
        with ``center=False``).
    center : bool, default True
        Subtract the column means first.
    degrees : bool, default False
        Whether ``residuals`` are in degrees (the result is radians squared).
    return_shrinkage : bool, default False
        Also return the intensity ``lam`` used.
    is_slide : array_like of bool, shape (dof,), optional
        Which columns are slides (``linkage.is_slide``, the length unit): not
        converted by ``degrees``.

    Returns
    -------
    cov : ndarray, shape (dof, dof)
        Radians squared.
    lam : float
        Only with ``return_shrinkage``.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> r = rng.normal(size=(5, 7))                  # 5 samples, 7 angles: S is singular
    >>> bool(np.linalg.eigvalsh(from_residuals(r))[0] > 0)
    True
    """
    res = np.array(as_real_array(residuals, "residuals"), dtype=float)
    if res.ndim != 2 or res.shape[0] < 2 or res.shape[1] < 1:
        raise ValueError(f"Expected residuals with shape (n, dof), n >= 2, got shape {res.shape}")
    if not np.all(np.isfinite(res)):
        bad = int(np.count_nonzero(~np.all(np.isfinite(res), axis=1)))
        raise ValueError(f"Expected finite residuals, got {bad} row(s) with NaN or infinity; drop them first")
    ddof = check_int(ddof, "ddof", low=0)
    degrees = check_bool(degrees, "degrees")
    n, dof = res.shape
    if n - ddof <= 0:
        raise ValueError(f"Expected more residual rows than ddof, got n={n} for ddof={ddof}")
    mask = _slide_mask(is_slide, dof)
    if degrees:
        res = _to_radians(res, mask)
    if center:
        res = res - res.mean(axis=0)
    sample = res.T @ res / (n - ddof)
    if shrinkage is None:
        lam = 0.0
    elif isinstance(shrinkage, str):
        if shrinkage != "auto":
            raise ValueError(f"Expected shrinkage 'auto', a float in [0, 1] or None, got {shrinkage!r}")
        # w_kij = r_ki r_kj; sum_k (w_kij - w_bar_ij)^2 = sum_k r_ki^2 r_kj^2 - n w_bar_ij^2
        w_bar = res.T @ res / n
        sq = res**2
        s_ss = w_bar * n / (n - 1)
        var = n / (n - 1) ** 3 * np.maximum(sq.T @ sq - n * w_bar**2, 0.0)
        off = ~np.eye(dof, dtype=bool)
        denom = float(np.sum(s_ss[off] ** 2))
        lam = 1.0 if denom == 0 else float(np.clip(np.sum(var[off]) / denom, 0.0, 1.0))
    else:
        ok = isinstance(shrinkage, numbers.Real) and not isinstance(shrinkage, (bool, np.bool_))
        if not ok or not 0.0 <= float(shrinkage) <= 1.0:  # (NaN fails too)
            raise ValueError(f"Expected shrinkage in [0, 1], 'auto' or None, got {shrinkage!r}")
        lam = float(shrinkage)
    cov = (1.0 - lam) * sample + lam * np.diag(np.diag(sample))
    cov = 0.5 * (cov + cov.T)
    return (cov, lam) if return_shrinkage else cov


#: Kinds of :func:`time_kernel`.
TIME_KERNELS = ("squared_exponential", "matern52", "matern32")


def time_kernel(
    times: Any, scale: float, *, kind: str = "squared_exponential", nugget: float = 0.0
) -> np.ndarray:
    """Correlation of the prediction errors over time: a stationary kernel on time stamps.

    With ``r = |t_i - t_j| / scale``:

    - ``"squared_exponential"``: ``k = exp(-r**2 / 2)`` (infinitely smooth corrections);
    - ``"matern52"``: ``k = (1 + sqrt(5) r + 5 r**2 / 3) exp(-sqrt(5) r)`` (twice differentiable);
    - ``"matern32"``: ``k = (1 + sqrt(3) r) exp(-sqrt(3) r)`` (once differentiable).

    ``scale`` is the length scale in the unit of ``times``: frames ``scale``
    apart have correlation 0.61 (squared exponential), 0.52 (Matérn 5/2) or
    0.48 (Matérn 3/2). Used as the separable prior of
    :func:`rectipose.rectify_motion`, ``Sigma = K (x) Sigma_angles``: a
    correction at a constrained frame spreads to its neighbours in proportion
    to ``k``. The diagonal is 1 (plus ``nugget``), so ``Sigma_angles`` keeps
    its meaning as the per-frame covariance.

    Parameters
    ----------
    times : array_like, shape (n_frames,)
        Time stamps (any unit, e.g. normalised time 0..1 or frame numbers); finite.
    scale : float
        Length scale, ``> 0``, in the unit of ``times``.
    kind : {"squared_exponential", "matern52", "matern32"}, default "squared_exponential"
    nugget : float, default 0
        Added to the diagonal (independent per-frame noise; ``>= 0``); a small
        nugget keeps the matrix well conditioned for densely sampled times.

    Returns
    -------
    K : ndarray, shape (n_frames, n_frames)
        Symmetric positive semi-definite.

    Examples
    --------
    >>> K = time_kernel([0.0, 1.0, 2.0], scale=1.0)
    >>> K[0].round(4).tolist()
    [1.0, 0.6065, 0.1353]
    """
    arr = as_real_array(times, "times")
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"Expected times with shape (n_frames,), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = np.flatnonzero(~np.isfinite(arr))
        raise ValueError(f"Expected finite times, got non-finite values at frames {bad[:10].tolist()}")
    scale = check_real(scale, "scale", low=0.0, strict_low=True)
    nugget = check_real(nugget, "nugget", low=0.0)
    kind = check_name(kind, TIME_KERNELS, "kind")
    r = np.abs(arr[:, None] - arr[None, :]) / scale
    if kind == "squared_exponential":
        k = np.exp(-0.5 * r**2)
    elif kind == "matern52":
        s5 = np.sqrt(5.0) * r
        k = (1.0 + s5 + s5**2 / 3.0) * np.exp(-s5)
    else:
        s3 = np.sqrt(3.0) * r
        k = (1.0 + s3) * np.exp(-s3)
    return k + nugget * np.eye(arr.size)
