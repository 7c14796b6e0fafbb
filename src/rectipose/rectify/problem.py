"""Building a rectification problem: validated, flattened, ready for a solver.

A :class:`Problem` holds ``N`` postures flattened from the batch shape, the
covariance and its factor, and callables that evaluate the constraint
``c(theta) = f(theta) - x_e`` (shape ``(n, m)``), its Jacobian ``(n, m, dof)``
and the multiplier-weighted second derivatives ``sum_i lam_i d2 c_i``
``(n, dof, dof)`` for any subset of the postures (given by their row
indices). Building is kept apart from solving so tests can inspect problems.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._validation import as_real_array, check_array, check_real
from ..covariance import check_covariance, factor, normalise
from ..kinematics import chain, point_hessian_dot, point_jacobian
from ..linkage import Linkage

Evaluate = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
Hessian = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
EvaluateSecond = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]

#: Default tolerance on the target miss, relative to the linkage size.
RELATIVE_TOL = 1e-10
#: Closest approaches farther than this (relative to the linkage size) are "out of reach".
REACH_TOL = 1e-8


@dataclass
class Problem:
    """A flattened batch of rectification problems.

    Attributes
    ----------
    theta0 : ndarray, shape (N, dof)
        Predictions.
    cov : ndarray, shape (dof, dof)
        Prediction covariance divided by ``cov_scale`` (largest variance 1):
        the solvers see only relative sizes.
    factor : ndarray, shape (dof, rank)
        ``factor @ factor.T == cov``.
    evaluate : callable
        ``evaluate(theta (n, dof), rows (n,)) -> (c (n, m), J (n, m, dof))``.
    hessian : callable
        ``hessian(theta, rows, lam (n, m)) -> (n, dof, dof)``.
    evaluate_second : callable or None
        ``evaluate_second(theta, rows) -> (c, J, hessian(theta, rows, c))``
        in one pass (the same numbers as the two calls), or ``None``.
    tol : ndarray, shape (N,)
        Tolerance on ``|c|``.
    valid : ndarray of bool, shape (N,)
        Postures whose inputs are all finite.
    batch_shape : tuple of int
    n_rows : int
        Constraint rows ``m``.
    reach_tol : ndarray, shape (N,)
        Miss above which the closest approach counts as "out of reach".
    kkt_tol : float
        Relative tolerance on the stationarity of the exact method.
    invalid_length : ndarray of bool, shape (N,), or None
        Postures with a negative segment length (not valid; their status is
        ``"invalid length"``, not ``"missing value"``).
    cov_scale : float
        The covariance as given is ``cov_scale * cov``; quantities on its own
        scale (Mahalanobis distance, posterior covariance) use it.
    out_of_reach : ndarray of bool, shape (N,), or None
        Postures certainly out of reach whatever the angles (within limits or
        not): a target farther from the root than the sum of the segment
        lengths upstream of its point, by more than ``2 reach_tol``. The
        solvers skip them; only the closest approach runs. ``None``: no
        certificate (a model that is not a serial chain).
    slides : ndarray of bool, shape (dof,), or None
        Coordinates in the length unit rather than radians (a linkage's
        slides); ``None``: all angles (or not a linkage).
    """

    theta0: np.ndarray
    cov: np.ndarray
    factor: np.ndarray
    evaluate: Evaluate
    hessian: Hessian
    tol: np.ndarray
    valid: np.ndarray
    batch_shape: tuple[int, ...]
    n_rows: int
    reach_tol: np.ndarray
    kkt_tol: float = 1e-8
    invalid_length: np.ndarray | None = None
    cov_scale: float = 1.0
    out_of_reach: np.ndarray | None = None
    evaluate_second: EvaluateSecond | None = None
    slides: np.ndarray | None = None

    @functools.cached_property
    def white(self) -> np.ndarray:
        """``pinv(factor)``, shape (rank, dof): whitened coordinates ``z = white @ (theta - theta0)``.

        Computed once per problem (the solvers, the limits and the result each need it).
        """
        return np.linalg.pinv(self.factor)

    @property
    def n(self) -> int:
        """Number of postures."""
        return self.theta0.shape[0]

    @property
    def dof(self) -> int:
        """Number of angles."""
        return self.theta0.shape[1]


def unit_covariance(cov: Any, dof: int) -> tuple[np.ndarray, np.ndarray, float]:
    """Validated covariance normalised to largest variance 1, its factor, and the scale.

    The one place where the covariance's scale is taken out, for the NumPy
    solvers and the compiled kernels alike (:func:`rectipose.covariance.normalise`).

    Parameters
    ----------
    cov : array_like, shape (dof, dof), or None
        Covariance as given (``None``: identity).
    dof : int

    Returns
    -------
    unit : ndarray, shape (dof, dof)
    factor : ndarray, shape (dof, rank)
        ``factor @ factor.T == unit``.
    scale : float
        ``cov == scale * unit``.
    """
    if cov is None:
        unit, scale = np.eye(dof), 1.0
    else:
        unit, scale = normalise(check_covariance(cov, dof))
    return unit, factor(unit), scale


def _check_tol(tol: float | None) -> None:
    check_real(tol, "tol", low=0.0, strict_low=True, allow_none=True)


def _check_rows(n_rows: int, fac: np.ndarray) -> None:
    if n_rows > fac.shape[1]:
        raise ValueError(
            f"Expected at most as many constraint rows as free coordinates (coordinates with "
            f"non-zero variance), got {n_rows} rows for {fac.shape[1]} free coordinate(s)"
        )


#: Axis letters of point coordinates, in order (2-D linkages have the first two).
AXES = ("x", "y", "z")

#: One point constraint: point index, constrained axes (indices into ``AXES``), target (..., len(axes)).
Target = tuple[int, tuple[int, ...], np.ndarray]


def _partial_target(name: str, value: Mapping, dim: int) -> tuple[tuple[int, ...], np.ndarray]:
    """Axes and target array ``(..., k)`` of a partial target ``{"x": v, "z": v}`` of point ``name``."""
    valid = AXES[:dim]
    if not value:
        raise ValueError(
            f"Expected at least one axis in target[{name!r}] (a mapping of axis letter to value, "
            f"axes {list(valid)}), got an empty mapping"
        )
    axes: list[int] = []
    arrays: list[np.ndarray] = []
    for key, val in value.items():
        letter = key.lower() if isinstance(key, str) else key
        if letter not in valid:
            raise ValueError(
                f"Unknown axis {key!r} in target[{name!r}]: a {dim}-D linkage has axes {list(valid)}"
            )
        k = valid.index(letter)
        if k in axes:
            raise ValueError(f"Expected each axis once in target[{name!r}], got axis {letter!r} twice")
        axes.append(k)
        arrays.append(check_array(val, f"target[{name!r}][{key!r}]"))
    try:
        shape = np.broadcast_shapes(*[a.shape for a in arrays])
    except ValueError:
        shapes = {valid[k]: a.shape for k, a in zip(axes, arrays)}
        raise ValueError(f"Expected broadcastable shapes in target[{name!r}], got {shapes}") from None
    order = np.argsort(axes)
    stacked = np.stack([np.broadcast_to(arrays[i], shape) for i in order], axis=-1)
    return tuple(axes[i] for i in order), stacked


def check_targets(linkage: Linkage, target: Any, point: str | None = None) -> list[Target]:
    """Validate the ``target`` argument of :func:`rectipose.rectify`: the point constraints.

    Parameters
    ----------
    linkage : Linkage
    target : array_like, shape (..., dim), or mapping
        One point's target (``point``, default the last point); or
        ``{point_name: value}`` with ``value`` an array ``(..., dim)`` (the
        whole point) or a mapping ``{axis_letter: array_like (...)}`` (only
        those coordinates of the point; letters ``"x", "y"`` and in 3-D ``"z"``).
    point : str, optional
        The constrained point of an array ``target``.

    Returns
    -------
    targets : list of (int, tuple of int, ndarray of shape (..., k))
        Per constrained point, in the mapping's order: its index in
        ``linkage.point_names``, its constrained axes (ascending, 0 = x) and
        their targets. The constraint rows are these, in this order.

    Raises
    ------
    ValueError
        Unknown point names or axis letters, empty mappings, an axis given
        twice, the root point, a value of the wrong shape.
    """
    dim = linkage.dim
    full = tuple(range(dim))
    if isinstance(target, Mapping):
        if point is not None:
            raise ValueError("Expected point=None when target is a mapping {point: target}")
        if not target:
            raise ValueError(
                "Expected at least one point in the target mapping, got none "
                f"(points: {list(linkage.point_names[1:])})"
            )
        named: list[Target] = []
        for name, val in target.items():
            j = linkage.point_index(name)
            if isinstance(val, Mapping):
                axes, arr = _partial_target(name, val, dim)
                named.append((j, axes, arr))
            else:
                named.append((j, full, check_array(val, f"target[{name!r}]", last=dim)))
    else:
        j = linkage.point_index(point)
        named = [(j, full, check_array(target, "target", last=dim))]
    for j, _, _ in named:
        if j == 0:
            raise ValueError(
                f"Expected a constrained point other than the root {linkage.root!r}, which is "
                "fixed at the origin"
            )
    return named


def linkage_problem(
    linkage: Linkage,
    theta: Any,
    target: Any,
    cov: Any = None,
    *,
    point: str | None = None,
    lengths: Any = None,
    tol: float | None = None,
) -> Problem:
    """Validate and flatten a point-constraint problem on a linkage.

    Parameters are those of :func:`rectipose.rectify`.

    Returns
    -------
    problem : Problem
    targets_idx : list of int
        Indices of the constrained points (in ``linkage.point_names``).
    lengths : ndarray, shape (N, n_segments)
        Per-posture lengths.
    """
    if not isinstance(linkage, Linkage):
        raise ValueError(f"Expected a Linkage as linkage, got {type(linkage).__name__}")
    theta = check_array(theta, "theta", last=linkage.dof)
    named = check_targets(linkage, target, point)
    lens = linkage.resolve_lengths(lengths, theta.shape[:-1])
    try:
        batch = np.broadcast_shapes(theta.shape[:-1], lens.shape[:-1], *[t.shape[:-1] for _, _, t in named])
    except ValueError:
        shapes = {"theta": theta.shape, **{linkage.point_names[j]: t.shape for j, _, t in named}}
        raise ValueError(f"Expected broadcastable batch shapes, got {shapes}") from None
    n = int(np.prod(batch))
    theta0 = np.ascontiguousarray(np.broadcast_to(theta, batch + (linkage.dof,)).reshape(n, linkage.dof))
    lens = np.ascontiguousarray(
        np.broadcast_to(lens, batch + (linkage.n_segments,)).reshape(n, linkage.n_segments)
    )
    point_idx = [j for j, _, _ in named]
    point_axes = [list(ax) for _, ax, _ in named]
    targets = np.concatenate(
        [np.broadcast_to(t, batch + (len(ax),)).reshape(n, len(ax)) for _, ax, t in named], axis=1
    )
    cov, fac, cov_scale = unit_covariance(cov, linkage.dof)
    n_rows = targets.shape[1]
    _check_rows(n_rows, fac)
    _check_tol(tol)
    invalid_length = linkage.invalid_lengths(lens)
    valid = (
        np.all(np.isfinite(theta0), axis=1)
        & np.all(np.isfinite(lens), axis=1)
        & np.all(np.isfinite(targets), axis=1)
        & ~invalid_length
    )
    scale = lens.sum(axis=1)
    scale = np.where((scale > 0) & np.isfinite(scale), scale, 1.0)
    tol_rows = np.full(n, tol) if tol is not None else RELATIVE_TOL * scale

    def kinematics(th: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
        # one pass of the chain: positions, world axes and each constrained point's Jacobian
        pts, axes = chain(linkage, th, lens[rows])
        return pts, axes, [point_jacobian(linkage, pts, axes, j) for j in point_idx]

    def stacked(pts: np.ndarray, jacs: list[np.ndarray], rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c = np.concatenate([pts[:, j, ax] for j, ax in zip(point_idx, point_axes)], axis=1) - targets[rows]
        return c, np.concatenate([jj[:, ax] for jj, ax in zip(jacs, point_axes)], axis=1)

    def contracted(axes: np.ndarray, jacs: list[np.ndarray], lam: np.ndarray) -> np.ndarray:
        out = np.zeros((lam.shape[0], linkage.dof, linkage.dof))
        start = 0
        for jj, j, ax in zip(jacs, point_idx, point_axes):
            lam3 = np.zeros((lam.shape[0], 3))
            lam3[:, ax] = lam[:, start : start + len(ax)]
            start += len(ax)
            out += point_hessian_dot(linkage, axes, jj, j, lam3)
        return out

    def evaluate(th: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        pts, _, jacs = kinematics(th, rows)
        return stacked(pts, jacs, rows)

    def hessian(th: np.ndarray, rows: np.ndarray, lam: np.ndarray) -> np.ndarray:
        _, axes, jacs = kinematics(th, rows)
        return contracted(axes, jacs, lam)

    def evaluate_second(th: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        # evaluate and hessian(th, rows, c) sharing one pass of the chain (the same numbers)
        pts, axes, jacs = kinematics(th, rows)
        c, jac = stacked(pts, jacs, rows)
        return c, jac, contracted(axes, jacs, c)

    reach_tol = np.maximum(tol_rows, REACH_TOL * scale)
    problem = Problem(
        theta0=theta0,
        cov=cov,
        factor=fac,
        evaluate=evaluate,
        hessian=hessian,
        tol=tol_rows,
        valid=valid,
        batch_shape=batch,
        n_rows=n_rows,
        reach_tol=reach_tol,
        invalid_length=invalid_length if invalid_length.any() else None,
        cov_scale=cov_scale,
        out_of_reach=certainly_out_of_reach(linkage, lens, targets, point_idx, point_axes, reach_tol) & valid,
        evaluate_second=evaluate_second,
        slides=np.asarray(linkage.is_slide) if linkage.has_slides else None,
    )
    return problem, point_idx, lens


def certainly_out_of_reach(
    linkage: Linkage,
    lens: np.ndarray,
    targets: np.ndarray,
    point_idx: list[int],
    point_axes: list[list[int]],
    reach_tol: np.ndarray,
) -> np.ndarray:
    """Postures whose target no coordinates reach: a certificate for linkages without slides.

    Point ``j`` is the root plus the segments on its path to the root,
    ``p_j = r + sum_i l_i R_i d_i`` with rotations ``R_i`` and unit directions
    ``d_i``, so ``|p_j - r| <= sum_i l_i`` (the path's lengths) for any angles,
    and the constrained coordinates alone are no farther than the whole
    point: a target farther than that misses by at least the difference.
    Where the difference exceeds ``2 reach_tol`` (slack for rounding) the
    closest approach cannot come within ``reach_tol``: the posture is out of
    reach (infeasible within any limits) without running the method. A slide
    makes the reach unbounded: no certificate then.

    Parameters
    ----------
    linkage : Linkage
    lens : ndarray, shape (N, n_segments)
        Segment lengths per posture (non-negative where valid).
    targets : ndarray, shape (N, n_rows)
        Targets of the constrained coordinates, point after point.
    point_idx : list of int
        Constrained points (indices into ``linkage.point_names``).
    point_axes : list of list of int
        Constrained axes of each point.
    reach_tol : ndarray, shape (N,)

    Returns
    -------
    out : ndarray of bool, shape (N,)
        ``False`` where not certain (and for NaN inputs).
    """
    out = np.zeros(lens.shape[0], dtype=bool)
    if linkage.has_slides:
        return out
    reach = np.zeros((lens.shape[0], linkage.n_points))  # the longest path length to each point
    for i, parent in enumerate(linkage.parents):
        reach[:, i + 1] = reach[:, parent] + np.abs(lens[:, i])
    root = linkage.root_position
    start = 0
    with np.errstate(invalid="ignore"):
        for j, ax in zip(point_idx, point_axes):
            part = targets[:, start : start + len(ax)] - root[ax]
            start += len(ax)
            out |= np.linalg.norm(part, axis=1) - reach[:, j] > 2.0 * reach_tol
    return out


def finite_difference_jacobian(fun: Callable, theta: np.ndarray, step: float = 1e-6) -> np.ndarray:
    """Central finite-difference Jacobian of a vectorised ``fun``: (n, dof) -> (n, m, dof)."""
    cols = []
    for k in range(theta.shape[1]):
        h = step * np.maximum(1.0, np.abs(theta[:, k]))
        up, dn = theta.copy(), theta.copy()
        up[:, k] += h
        dn[:, k] -= h
        up_val = as_real_array(fun(up), "the output of fun")
        dn_val = as_real_array(fun(dn), "the output of fun")
        cols.append((up_val - dn_val) / (2 * h[:, None]))
    return np.stack(cols, axis=-1)


def function_problem(
    fun: Callable[[np.ndarray], np.ndarray],
    theta: Any,
    target: Any,
    cov: Any = None,
    *,
    jac: Callable[[np.ndarray], np.ndarray] | None = None,
    tol: float | None = None,
    fd_step: float = 1e-6,
) -> Problem:
    """Validate and flatten a problem whose constraint is any vectorised function.

    Parameters are those of :func:`rectipose.rectify_function`.
    """
    if not callable(fun):
        raise ValueError(f"Expected fun to be a callable, got {type(fun).__name__}")
    if jac is not None and not callable(jac):
        raise ValueError(f"Expected jac to be a callable or None, got {type(jac).__name__}")
    fd_step = check_real(fd_step, "fd_step", low=0.0, strict_low=True, high=1.0)
    theta = check_array(theta, "theta", ndim_min=1)
    dof = theta.shape[-1]
    target = check_array(target, "target", ndim_min=1)
    m = target.shape[-1]
    try:
        batch = np.broadcast_shapes(theta.shape[:-1], target.shape[:-1])
    except ValueError:
        raise ValueError(
            f"Expected broadcastable batch shapes, got theta {theta.shape} and target {target.shape}"
        ) from None
    n = int(np.prod(batch))
    theta0 = np.ascontiguousarray(np.broadcast_to(theta, batch + (dof,)).reshape(n, dof))
    targets = np.ascontiguousarray(np.broadcast_to(target, batch + (m,)).reshape(n, m))
    cov, fac, cov_scale = unit_covariance(cov, dof)
    _check_rows(m, fac)
    _check_tol(tol)
    valid = np.all(np.isfinite(theta0), axis=1) & np.all(np.isfinite(targets), axis=1)
    probe = as_real_array(fun(theta0[:1] if n else np.zeros((1, dof))), "the output of fun")
    if probe.shape != (1, m):
        raise ValueError(
            f"Expected fun to map theta (n, {dof}) to shape (n, {m}) matching target, "
            f"got shape {probe.shape} for n=1"
        )

    def jacobian(th: np.ndarray) -> np.ndarray:
        if jac is None:
            return finite_difference_jacobian(fun, th, fd_step)
        out = as_real_array(jac(th), "the output of jac")
        if out.size != th.shape[0] * m * dof:
            raise ValueError(
                f"Expected jac to map theta (n, {dof}) to shape (n, {m}, {dof}), got shape {out.shape}"
            )
        return out.reshape(th.shape[0], m, dof)

    def evaluate(th: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        out = as_real_array(fun(th), "the output of fun").reshape(th.shape[0], m)
        return out - targets[rows], jacobian(th)

    def hessian(th: np.ndarray, rows: np.ndarray, lam: np.ndarray) -> np.ndarray:
        # derivative of J^T lam by central differences of the Jacobian
        cols = []
        for k in range(dof):
            h = 1e-5 * np.maximum(1.0, np.abs(th[:, k]))
            up, dn = th.copy(), th.copy()
            up[:, k] += h
            dn[:, k] -= h
            g = np.einsum("nmd,nm->nd", jacobian(up) - jacobian(dn), lam) / (2 * h[:, None])
            cols.append(g)
        hess = np.stack(cols, axis=-1)
        return 0.5 * (hess + np.swapaxes(hess, 1, 2))

    scale = 1.0 + np.linalg.norm(targets, axis=1)
    scale = np.where(np.isfinite(scale), scale, 1.0)
    tol_rows = np.full(n, tol) if tol is not None else 1e3 * RELATIVE_TOL * scale
    return Problem(
        theta0=theta0,
        cov=cov,
        factor=fac,
        evaluate=evaluate,
        hessian=hessian,
        tol=tol_rows,
        valid=valid,
        batch_shape=batch,
        n_rows=m,
        reach_tol=np.maximum(tol_rows, 1e2 * REACH_TOL * scale),
        kkt_tol=1e-8 if jac is not None else 1e-5,
        cov_scale=cov_scale,
    )
