"""Rectification: move predicted angles, each in proportion to its uncertainty, onto the target.

``rectify`` solves point constraints on a :class:`~rectipose.Linkage`;
``rectify_function`` takes any vectorised forward-kinematics callable (with
its Jacobian, or finite differences) for models that are not serial chains.
Both are batched over postures with no Python loop per posture.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from .._validation import check_array, check_bool, check_int
from ..kinematics import chain, point_jacobians_of
from ..linkage import Linkage
from ._buffers import release_memory
from .exact import solve_exact
from .fast import precompile, rectify_fast
from .limits import solve_exact_bounded
from .paper import solve_paper
from .problem import Problem, function_problem, linkage_problem
from .reach import closest_approach, closest_approach_within_limits
from .result import (
    INFEASIBLE,
    INVALID_LENGTH,
    MISSING,
    NOT_CONVERGED,
    OK,
    OUT_OF_REACH,
    SINGULAR,
    STATUSES,
    Rectification,
    raise_if_failed,
)
from .state import SolverState

__all__ = [
    "MotionRectification",
    "rectify_motion",
    "second_difference",
    "precompile",
    "release_memory",
    "rectify",
    "rectify_function",
    "Rectification",
    "STATUSES",
    "OK",
    "MISSING",
    "OUT_OF_REACH",
    "SINGULAR",
    "NOT_CONVERGED",
    "INFEASIBLE",
    "INVALID_LENGTH",
]

METHODS = ("paper", "exact")
DEFAULT_MAX_ITER = 100


def _check_options(method: str, max_iter: int | None, strict: Any = False) -> int:
    if not isinstance(method, str) or method not in METHODS:
        raise ValueError(f"Expected method in {METHODS}, got {method!r}")
    if strict is not False and strict is not True:
        check_bool(strict, "strict")
    if max_iter is None:
        return DEFAULT_MAX_ITER
    return check_int(max_iter, "max_iter")


def _check_limits(limits: Any, dof: int, default: np.ndarray | None) -> tuple[np.ndarray, np.ndarray] | None:
    """``None``/``False``: no limits; ``True``: the model's own; or an array (dof, 2), radians."""
    if isinstance(limits, np.bool_):
        limits = bool(limits)
    if limits is None or limits is False:
        return None
    if limits is True:
        if default is None:
            raise ValueError("Expected explicit limits (dof, 2): limits=True needs a linkage")
        arr = np.asarray(default, dtype=float)
    else:
        arr = check_array(limits, "limits")
        if arr.shape != (dof, 2):
            raise ValueError(
                f"Expected limits with shape ({dof}, 2) (lower, upper in radians), got {arr.shape}"
            )
    if np.any(np.isnan(arr)) or np.any(arr[:, 0] > arr[:, 1]):
        raise ValueError("Expected limits with lower <= upper and no NaN, got " + repr(arr.tolist()))
    if np.any(arr[:, 0] == np.inf) or np.any(arr[:, 1] == -np.inf):
        raise ValueError(
            "Expected limits that admit a finite angle (lower < inf, upper > -inf), got " + repr(arr.tolist())
        )
    return arr[:, 0].copy(), arr[:, 1].copy()


def _run(
    problem: Problem,
    method: str,
    max_iter: int,
    bounds: tuple[np.ndarray, np.ndarray] | None,
    start: np.ndarray | None = None,
    rows: np.ndarray | None = None,
) -> tuple[SolverState, np.ndarray | None]:
    """One run of the method (on ``rows`` from ``start`` if given) and its angles at a limit."""
    if method == "paper":
        state, locked = solve_paper(problem, max_iter, *(bounds or (None, None)), start=start, rows=rows)
        if bounds is None:
            return state, None
        return state, np.where(locked, np.where(state.theta <= bounds[0], -1, 1), 0).astype(np.int8)
    if bounds is None:
        return solve_exact(problem, max_iter, start=start, rows=rows), None
    return solve_exact_bounded(problem, *bounds, max_iter, start=start, rows=rows)


def _solve(
    problem: Problem,
    method: str,
    max_iter: int,
    bounds: tuple[np.ndarray, np.ndarray] | None = None,
    *,
    searched: np.ndarray | None = None,
) -> tuple[SolverState, np.ndarray | None]:
    """Run a solver, then give every unsolved posture an honest closest approach and reason.

    Postures certainly out of reach (``problem.out_of_reach``: a target beyond
    the chain's length) skip the method; they only get the closest approach.
    A posture the method did not solve gets the closest approach to its target
    (from the prediction, and from the method's last iterate where that is not
    enough), all such postures of the batch at once. Within limits, where
    neither comes within reach, also from more starts (the box's centre, the
    closest approach without the limits, points drawn within the limits:
    :func:`.reach.closest_approach_within_limits`), since the miss within
    limits has local minima besides the global one. If no posture reaches the
    target it is out of reach (infeasible within the limits): the closer of
    the method's last iterate and the closest approach is returned. If the
    target is reachable and the method stopped before its iteration limit, it
    runs again from the closest approach (a singular prediction, such as a
    straight arm, stops the method at its first step), and that result is
    kept if it solves the posture.
    The status follows the final posture: ``"ok"`` where the method's own
    criteria hold there (the miss within ``tol``; for the exact method also
    stationarity), otherwise the method's reason. ``searched (N,)`` marks rows
    whose target that search from more starts found out of reach within these
    limits already (in an earlier round of :func:`rectify_motion`'s active set
    of frames, whose added frames carry no constraint): it is not repeated.
    """
    lower, upper = bounds or (None, None)
    certain = problem.out_of_reach
    if certain is not None and certain.any():
        # certainly out of reach (target beyond the chain's length): only the closest approach runs
        solvable = np.flatnonzero(problem.valid & ~certain)
        state, at_limit = _run(problem, method, max_iter, bounds, rows=solvable)
        if bounds is not None:
            state.theta[certain] = np.clip(problem.theta0[certain], lower, upper)
    else:
        state, at_limit = _run(problem, method, max_iter, bounds)
    failed = np.flatnonzero(problem.valid & ~state.converged)
    if failed.size == 0:
        return state, at_limit
    c, _ = problem.evaluate(state.theta[failed], failed)
    miss = np.linalg.norm(c, axis=1)
    approach, approach_miss = closest_approach(problem, failed, lower, upper)
    # the prediction may lie in the basin of a local minimum of the miss: where the method's last
    # iterate came closer, try from there too
    finite = np.all(np.isfinite(state.theta[failed]), axis=1)
    again = np.flatnonzero((approach_miss > problem.reach_tol[failed]) & finite & (miss < approach_miss))
    if again.size:
        th2, miss2 = closest_approach(problem, failed[again], lower, upper, start=state.theta[failed[again]])
        closer = miss2 < approach_miss[again]
        approach[again[closer]], approach_miss[again[closer]] = th2[closer], miss2[closer]
    unreachable = approach_miss > problem.reach_tol[failed]
    if bounds is not None:
        # within limits the miss has local minima besides the global one (a folded arm at its elbow
        # limit): before a row is declared infeasible, the closest approach from more starts
        doubt = unreachable if certain is None else unreachable & ~certain[failed]
        if searched is not None:
            doubt &= ~searched[failed]
        if doubt.any():
            d = np.flatnonzero(doubt)
            th3, miss3 = closest_approach_within_limits(problem, failed[d], lower, upper)
            closer = miss3 < approach_miss[d]
            approach[d[closer]], approach_miss[d[closer]] = th3[closer], miss3[closer]
            unreachable = approach_miss > problem.reach_tol[failed]
    out_of_iterations = (state.status[failed] == NOT_CONVERGED) & (state.iterations[failed] >= max_iter)
    # Out of reach: return whichever posture came closest. Reachable but out of iterations: the
    # method's own last iterate. Reachable but the method broke down (singular step, non-finite
    # iterate) or stalled: the closest approach, unless the run from there solves it (below).
    keep_iterate = np.isfinite(miss) & np.where(unreachable, miss <= approach_miss, out_of_iterations)
    use = ~keep_iterate
    state.theta[failed[use]] = approach[use]
    state.status[failed[unreachable]] = OUT_OF_REACH if bounds is None else INFEASIBLE
    if at_limit is not None:
        th = state.theta[failed]
        at_limit[failed] = np.where(th <= lower, -1, np.where(th >= upper, 1, 0)).astype(np.int8)
    # reachable, and the method stopped before its iteration limit: once more, from the approach
    again = ~unreachable & ~out_of_iterations
    retry = failed[again]
    if retry.size:
        start = state.theta.copy()
        start[retry] = approach[again]
        second, second_at = _run(problem, method, max_iter, bounds, start=start, rows=retry)
        won = retry[second.converged[retry]]
        state.theta[won] = second.theta[won]
        state.status[won] = OK
        state.converged[won] = True
        state.iterations[won] += second.iterations[won]
        if at_limit is not None:
            at_limit[won] = second_at[won]
    return state, at_limit


def _result(
    problem: Problem,
    state: SolverState,
    method: str,
    points: np.ndarray | None,
    strict: bool,
    *,
    at_limit: np.ndarray | None = None,
    bounds: tuple[np.ndarray, np.ndarray] | None = None,
    extra: dict[str, Any] | None = None,
    range_of_motion: np.ndarray | None = None,
) -> Rectification:
    """The result of a solved problem; ``range_of_motion (dof, 2)``: limits checked when not used."""
    n = problem.n
    residual = np.full(n, np.nan)
    valid = np.flatnonzero(problem.valid)
    if valid.size:
        c, _ = problem.evaluate(state.theta[valid], valid)
        residual[valid] = np.linalg.norm(c, axis=1)
    white = problem.white
    # on the covariance's own scale: the solvers saw it divided by cov_scale
    distance = np.linalg.norm((state.theta - problem.theta0) @ white.T, axis=1) / np.sqrt(problem.cov_scale)
    distance[~problem.valid] = np.nan
    batch = problem.batch_shape
    check = bounds
    if check is None and range_of_motion is not None and np.any(np.isfinite(range_of_motion)):
        check = (range_of_motion[:, 0], range_of_motion[:, 1])
    res = Rectification(
        theta=state.theta.reshape(batch + (problem.dof,)),
        points=points,
        converged=state.converged.reshape(batch),
        iterations=state.iterations.reshape(batch),
        residual=residual.reshape(batch),
        distance=distance.reshape(batch),
        status=state.status.astype(str).reshape(batch),
        method=method,
        prediction=problem.theta0.reshape(batch + (problem.dof,)),
        at_limit=None if at_limit is None else at_limit.reshape(batch + (problem.dof,)),
        _extra={"problem": problem, "range_of_motion": check, **(extra or {})},
    )
    if strict:
        raise_if_failed(res)
    return res


def rectify(
    linkage: Linkage,
    theta: Any,
    target: Any,
    cov: Any = None,
    *,
    point: str | None = None,
    lengths: Any = None,
    method: str = "paper",
    max_iter: int | None = None,
    tol: float | None = None,
    strict: bool = False,
    limits: Any = None,
    backend: str = "auto",
) -> Rectification:
    """Move predicted angles onto the target: the most likely posture that meets it.

    Solves ``min (theta - theta~)^T Sigma^-1 (theta - theta~)`` subject to
    ``f(theta, l) = x_e`` for every posture of the batch.

    Parameters
    ----------
    linkage : Linkage
        The kinematic chain.
    theta : array_like, shape (..., dof)
        Predicted angles ``theta~``, radians.
    target : array_like, shape (..., dim), or mapping
        Target position ``x_e`` of ``point``; or a mapping
        ``{point_name: value}`` for several simultaneous point constraints,
        where ``value`` is an array ``(..., dim)`` (the point's position) or
        a mapping of axis letter to value ``{"x": ..., "z": ...}`` (a partial
        constraint: only those coordinates of the point are fixed, the others
        stay free; letters ``"x", "y"`` and, in 3-D, ``"z"``; scalars or
        arrays that broadcast over the batch). Each fixed coordinate is one
        constraint row; the rows in total may not exceed the coordinates with
        non-zero variance.
    cov : array_like, shape (dof, dof), optional
        Prediction covariance ``Sigma`` (radians squared). Default: the
        identity, an SD of 1 radian for every angle, so that ``distance`` is
        then the Euclidean norm of the correction in radians. Only relative
        sizes matter to the rectified posture (not to ``distance``); a zero
        variance locks its angle. See :mod:`rectipose.covariance`.
    point : str, optional
        Constrained point when ``target`` is an array (default: the last point).
    lengths : None, array_like of shape (..., n_segments), or mapping
        Segment lengths per posture (default: the linkage's own). A posture
        with a negative length (``-inf`` included) is not solved: it comes
        back flagged ``"invalid length"`` (NaN or ``+inf``: ``"missing value"``).
    method : {"paper", "exact"}, default "paper"
        ``"paper"``: the published iteration, from the prediction with ``J``
        at the current iterate, until the miss is below ``tol``.
        ``"exact"``: the true constrained minimiser (a KKT point found by
        globalised SQP with the analytic second derivatives).
    max_iter : int, optional
        Iteration limit (default 100).
    tol : float, optional
        Tolerance on the target miss (the norm over all constraint rows),
        linkage units (default ``1e-10`` times the sum of the posture's
        segment lengths).
    strict : bool, default False
        Raise :class:`~rectipose.exceptions.RectificationError` (naming the
        failed postures and carrying the result) if any posture is not solved.
    limits : None, bool or array_like of shape (dof, 2), optional
        Joint range-of-motion limits, radians, lower then upper: ``True`` uses
        ``linkage.limits``. With ``method="exact"`` the result is the
        minimiser within the limits (active-set SQP); with ``"paper"``, the
        published iteration with angles clamped and locked at the limits they
        reach (our extension). A target that no posture within the limits
        reaches is flagged ``"infeasible within limits"`` with the closest
        feasible approach; predictions outside the limits are projected onto
        them first. Whether or not limits are used, predictions and results
        outside the linkage's range of motion are reported
        (``res.outside_limits``, ``res.rectified_outside_limits``).
    backend : {"auto", "numpy", "numba"}, default "auto"
        ``"numpy"`` forces the vectorised NumPy reference implementation;
        ``"auto"`` uses the compiled kernels when available.

    Returns
    -------
    result : Rectification
        Rectified angles and points with per-posture diagnostics. Postures
        with missing values, invalid lengths, out-of-reach targets or singular
        Jacobians come back flagged (``converged=False``, ``status``) without
        disturbing the others.

    Raises
    ------
    ValueError
        For a bad argument, naming it: arrays of booleans, complex numbers,
        dates/times, strings or other objects that are not numbers, masked
        arrays (pass ``a.filled(np.nan)`` to mark entries missing), wrong
        shapes, and options of the wrong type or value.

    Examples
    --------
    >>> import numpy as np
    >>> import rectipose
    >>> arm = rectipose.models.planar_arm([300.0, 250.0])
    >>> res = rectipose.rectify(arm, [0.1, 1.4], target=[280.0, 260.0])
    >>> bool(res.converged), bool(res.residual < 1e-6)
    (True, True)

    Only the hand's height fixed (its x is free to move):

    >>> res = rectipose.rectify(arm, [0.1, 1.4], target={"p2": {"y": 100.0}}, method="exact")
    >>> bool(abs(res.points[-1, 1] - 100.0) < 1e-6)
    True
    """
    max_iter = _check_options(method, max_iter, strict)
    if not isinstance(linkage, Linkage):
        raise ValueError(f"Expected a Linkage as linkage, got {type(linkage).__name__}")
    bounds = _check_limits(limits, linkage.dof, linkage.limits)
    fast = (
        None
        if bounds is not None
        else rectify_fast(
            linkage,
            theta,
            target,
            cov,
            point=point,
            lengths=lengths,
            method=method,
            max_iter=max_iter,
            tol=tol,
            strict=strict,
            backend=backend,
        )
    )
    if fast is not None:
        return fast
    problem, _, lens = linkage_problem(linkage, theta, target, cov, point=point, lengths=lengths, tol=tol)
    state, at_limit = _solve(problem, method, max_iter, bounds)
    with np.errstate(invalid="ignore"):
        pts, _ = chain(linkage, state.theta, lens)
    if problem.invalid_length is not None:
        pts[problem.invalid_length] = np.nan  # a negative length: no posture (as Linkage.forward)
    points = pts[..., : linkage.dim].reshape(problem.batch_shape + (linkage.n_points, linkage.dim))
    return _result(
        problem,
        state,
        method,
        points,
        strict,
        at_limit=at_limit,
        bounds=bounds,
        extra={"point_jacobians": point_jacobians_of(linkage, lens), "linkage": linkage},
        range_of_motion=linkage.limits,
    )


def rectify_function(
    fun: Callable[[np.ndarray], np.ndarray],
    theta: Any,
    target: Any,
    cov: Any = None,
    *,
    jac: Callable[[np.ndarray], np.ndarray] | None = None,
    method: str = "paper",
    max_iter: int | None = None,
    tol: float | None = None,
    fd_step: float = 1e-6,
    strict: bool = False,
    limits: Any = None,
) -> Rectification:
    """Rectify with any forward-kinematics callable (models that are not serial chains).

    Parameters
    ----------
    fun : callable
        ``fun(theta)`` maps angles of shape ``(n, dof)`` to constrained
        coordinates of shape ``(n, m)``, vectorised over rows.
    theta : array_like, shape (..., dof)
        Predicted angles, radians.
    target : array_like, shape (..., m)
        Target of ``fun``.
    cov : array_like, shape (dof, dof), optional
        Prediction covariance (default identity).
    jac : callable, optional
        ``jac(theta)`` of shape ``(n, m, dof)``; default central finite differences.
    method : {"paper", "exact"}, default "paper"
        As in :func:`rectify`; with finite differences the exact method's
        stationarity tolerance is relaxed to ``1e-5``.
    max_iter : int, optional
        Iteration limit (default 100).
    tol : float, optional
        Tolerance on ``|fun(theta) - target|`` (default ``1e-7 (1 + |target|)``).
    fd_step : float, default 1e-6
        Relative finite-difference step.
    strict : bool, default False
        Raise if any posture is not solved.
    limits : array_like of shape (dof, 2), optional
        Bounds on the angles, radians, as in :func:`rectify`.

    Returns
    -------
    result : Rectification
        As for :func:`rectify`, with ``points=None``.
    """
    max_iter = _check_options(method, max_iter, strict)
    problem = function_problem(fun, theta, target, cov, jac=jac, tol=tol, fd_step=fd_step)
    bounds = _check_limits(limits, problem.dof, None)
    state, at_limit = _solve(problem, method, max_iter, bounds)
    return _result(problem, state, method, None, strict, at_limit=at_limit, bounds=bounds)


from .motion import MotionRectification, rectify_motion, second_difference  # noqa: E402  (uses _solve above)
