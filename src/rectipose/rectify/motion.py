"""Rectifying whole motions: constraints at some frames, corrections spread over time.

A motion is ``n_frames`` postures ``theta (n_frames, dof)``, stacked frame by
frame into one vector of ``n_frames * dof`` coordinates with a prior
covariance ``Sigma`` over frames x coordinates: separable,
``Sigma = K_time (x) Sigma_angles``, or any matrix. The problem is the
paper's, on the stacked vector::

    minimise (theta - theta~)^T Sigma^-1 (theta - theta~)   subject to  c_f(theta_f) = 0,  f in F

where only the frames ``F`` carry constraints. It reduces exactly to the
constrained frames: for any ``theta_F`` the best other frames ``U`` are the
Gaussian conditional mean ``theta_U = theta~_U + Sigma_UF Sigma_FF^-1
(theta_F - theta~_F)``, and the remaining cost is ``(theta_F - theta~_F)^T
Sigma_FF^-1 (theta_F - theta~_F)``. So the constrained frames are solved as
one posture problem of ``|F| * dof`` coordinates with covariance ``Sigma_FF``
(block-diagonal constraint Jacobian) by the posture solvers themselves
(paper, exact, limits, closest approach, statuses), and the correction is
then propagated to all frames by ``Sigma_{:,F} Sigma_FF^+``. The cost grows
with the number of constrained frames (``(|F| dof)^3``), not with
``(n_frames dof)^3``. With one constrained frame, a separable prior and no
limits, the reduced problem is a posture problem with covariance
``K_ff Sigma_angles``, solved by :func:`rectipose.rectify` itself (the
compiled kernels where available).

The paper's iteration on the stacked problem has the same structure: its
update ``Sigma J^T (J Sigma J^T)^-1 (x_e - f)`` has ``J`` non-zero only at
``F``, so its ``F`` part is the reduced problem's update and its ``U`` part
is ``Sigma_UF Sigma_FF^-1`` times that: the iterates are the same.

Joint limits at every frame break the pure reduction: propagated frames can
leave their limits. We run an outer active set over frames: solve on the
frame set ``S`` (first the constrained frames) with the limits at those
frames, propagate, and add to ``S`` every frame where some motion of the
batch leaves a limit; repeat until no propagated frame does. A frame in
``S`` without constraints is a free variable of the reduced problem held by
its limits only. With the exact method the result is then a KKT point of the
whole stacked problem within all limits (bounds inactive at the frames
outside ``S``, which are the conditional mean given ``S``; "within" up to
``LIMIT_SLACK``, 1e-9). With the paper method it is the paper iteration
with clamping (as ``rectify(..., limits=...)``) on the frames of ``S``. The
set only grows, and is shared by the motions of a batch (a frame added for
one motion is a free variable for all: the same optimum, more work); in the
worst case it holds every frame, the dense problem.
"""

from __future__ import annotations

import operator
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from .._validation import check_array
from ..covariance import check_covariance, factor
from ..kinematics import chain, point_jacobians_of
from ..linkage import Linkage
from .problem import Problem, linkage_problem, unit_covariance
from .result import INFEASIBLE, INVALID_LENGTH, MISSING, OK, OUT_OF_REACH, SINGULAR, status_counts

#: Slack on the limits when checking propagated frames, radians.
LIMIT_SLACK = 1e-9
#: Condition number of the prior on the solved frames above which it counts as numerically
#: singular (the whitening drops directions below 1e-12 of the largest variance).
ILL_CONDITIONED = 1e10


@dataclass
class MotionPrior:
    """Prior covariance over frames x coordinates, on its own scale.

    Either separable (``time`` (n_frames, n_frames) and ``angles`` (dof, dof))
    or ``full`` (n_frames * dof, n_frames * dof), frame-major: coordinate
    ``k`` of frame ``t`` is entry ``t * dof + k``.
    """

    n_frames: int
    dof: int
    time: np.ndarray | None = None
    angles: np.ndarray | None = None
    full: np.ndarray | None = None

    def columns(self, frames: np.ndarray) -> np.ndarray:
        """``Sigma_{:, S}`` for the frames ``S``: shape (n_frames * dof, |S| * dof)."""
        if self.full is not None:
            idx = (frames[:, None] * self.dof + np.arange(self.dof)).ravel()
            return self.full[:, idx]
        return np.kron(self.time[:, frames], self.angles)

    def block(self, frames: np.ndarray) -> np.ndarray:
        """``Sigma_SS``: shape (|S| * dof, |S| * dof)."""
        if self.full is not None:
            idx = (frames[:, None] * self.dof + np.arange(self.dof)).ravel()
            return self.full[np.ix_(idx, idx)]
        return np.kron(self.time[np.ix_(frames, frames)], self.angles)

    def frame_cov(self) -> np.ndarray:
        """Prior covariance of each frame, shape (n_frames, dof, dof)."""
        if self.full is not None:
            d = self.dof
            return np.stack(
                [self.full[t * d : (t + 1) * d, t * d : (t + 1) * d] for t in range(self.n_frames)]
            )
        return np.diag(self.time)[:, None, None] * self.angles

    def sample(self, size: int, rng: np.random.Generator) -> np.ndarray:
        """Draws of ``N(0, Sigma)``: shape (size, n_frames, dof)."""
        if self.full is not None:
            fac = factor(self.full)
            z = rng.standard_normal((size, fac.shape[1]))
            return (z @ fac.T).reshape(size, self.n_frames, self.dof)
        ft, fa = factor(self.time), factor(self.angles)
        z = rng.standard_normal((size, ft.shape[1], fa.shape[1]))
        return ft @ z @ fa.T


def check_prior(cov: Any, time_cov: Any, n_frames: int, dof: int) -> MotionPrior:
    """Validate the prior: ``time_cov (n_frames, n_frames)`` with ``cov (dof, dof)``, or a full ``cov``."""
    size = n_frames * dof
    if time_cov is None:
        if cov is None:
            raise ValueError(
                f"Expected a prior over time: time_cov of shape ({n_frames}, {n_frames}) (e.g. "
                f"rectipose.covariance.time_kernel(times, scale=...)), or cov of shape ({size}, {size}) "
                "over frames x coordinates; got neither"
            )
        arr = check_covariance(cov, None, "cov")
        if arr.shape != (size, size):
            raise ValueError(
                f"Expected cov with shape ({size}, {size}) (n_frames * dof, frames x coordinates) when "
                f"time_cov is None, or time_cov ({n_frames}, {n_frames}) with cov ({dof}, {dof}); got cov "
                f"{arr.shape} for {n_frames} frames of {dof} coordinates"
            )
        return MotionPrior(n_frames, dof, full=arr)
    time = check_covariance(time_cov, None, "time_cov")
    if time.shape != (n_frames, n_frames):
        raise ValueError(
            f"Expected time_cov with shape ({n_frames}, {n_frames}) (n_frames), got {time.shape}"
        )
    angles = np.eye(dof) if cov is None else check_covariance(cov, None, "cov")
    if angles.shape != (dof, dof):
        raise ValueError(
            f"Expected cov with shape ({dof}, {dof}) (per-frame, with time_cov), got {angles.shape}"
        )
    return MotionPrior(n_frames, dof, time=time, angles=angles)


def check_frame_targets(targets: Any, n_frames: int) -> dict[int, Any]:
    """``{frame: target}`` with frames as non-negative ints (negative ones count from the end)."""
    if not isinstance(targets, Mapping):
        raise ValueError(
            f"Expected targets as a mapping {{frame_index: target}}, got {type(targets).__name__}"
        )
    if not targets:
        raise ValueError("Expected at least one constrained frame in targets, got an empty mapping")
    out: dict[int, Any] = {}
    bad = []
    for key, val in targets.items():
        try:
            if isinstance(key, (bool, np.bool_)):
                raise TypeError
            f = operator.index(key)
        except TypeError:
            raise ValueError(f"Expected integer frame indices as the keys of targets, got {key!r}") from None
        if not -n_frames <= f < n_frames:
            bad.append(f)
            continue
        f = f % n_frames
        if f in out:
            raise ValueError(f"Expected each frame once in targets, got frame {f} twice (as {key!r})")
        out[f] = val
    if bad:
        raise ValueError(
            f"Expected target frames within the motion's {n_frames} frames (0..{n_frames - 1}, or "
            f"-{n_frames}..-1 from the end), got frames {bad} that do not exist"
        )
    return dict(sorted(out.items()))


def stacked_problem(
    frame_problems: dict[int, Problem],
    theta0: np.ndarray,
    frames: np.ndarray,
    prior: MotionPrior,
    valid: np.ndarray,
    batch: tuple[int, ...],
) -> Problem:
    """The reduced problem on the frames ``S``: coordinates ``(|S| * dof)``, covariance ``Sigma_SS``.

    ``frame_problems`` holds one posture problem per constrained frame (its
    rows are the motions); frames of ``S`` without one have no constraint.
    """
    dof = prior.dof
    size = frames.size * dof
    cov, fac, cov_scale = unit_covariance(prior.block(frames), size)
    pos = {int(f): i for i, f in enumerate(frames)}
    parts = [(pos[f], p) for f, p in frame_problems.items()]
    n_rows = sum(p.n_rows for _, p in parts)
    if n_rows > fac.shape[1]:
        cond = prior_condition(prior, frames)
        hint = f"; {conditioning_hint(cond, frames)}" if cond > ILL_CONDITIONED else ""
        raise ValueError(
            f"Expected at most as many constraint rows as free coordinates of the constrained frames "
            f"(with non-zero prior variance), got {n_rows} rows for {fac.shape[1]} free coordinate(s)" + hint
        )

    def evaluate(th: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        cs, jac = [], np.zeros((th.shape[0], n_rows, size))
        r = 0
        for i, p in parts:
            c, j = p.evaluate(th[:, i * dof : (i + 1) * dof], rows)
            cs.append(c)
            jac[:, r : r + p.n_rows, i * dof : (i + 1) * dof] = j
            r += p.n_rows
        return np.concatenate(cs, axis=1), jac

    def hessian(th: np.ndarray, rows: np.ndarray, lam: np.ndarray) -> np.ndarray:
        out = np.zeros((th.shape[0], size, size))
        r = 0
        for i, p in parts:
            sl = slice(i * dof, (i + 1) * dof)
            out[:, sl, sl] = p.hessian(th[:, sl], rows, lam[:, r : r + p.n_rows])
            r += p.n_rows
        return out

    def evaluate_second(th: np.ndarray, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        c, jac = evaluate(th, rows)
        return c, jac, hessian(th, rows, c)

    probs = [p for _, p in parts]
    out_of_reach = None
    if all(p.out_of_reach is not None for p in probs):
        out_of_reach = np.logical_or.reduce([p.out_of_reach for p in probs]) & valid
    invalid = [p.invalid_length for p in probs if p.invalid_length is not None]
    return Problem(
        theta0=theta0[:, frames].reshape(theta0.shape[0], size),
        cov=cov,
        factor=fac,
        evaluate=evaluate,
        hessian=hessian,
        tol=np.min([p.tol for p in probs], axis=0),
        valid=valid,
        batch_shape=batch,
        n_rows=n_rows,
        reach_tol=np.max([p.reach_tol for p in probs], axis=0),
        invalid_length=np.logical_or.reduce(invalid) if invalid else None,
        cov_scale=cov_scale,
        out_of_reach=out_of_reach,
        evaluate_second=evaluate_second,
    )


def prior_condition(prior: MotionPrior, frames: np.ndarray) -> float:
    """Condition number of the prior on the frames ``S`` (of ``time_cov[S, S]`` for a separable prior).

    Zero-variance coordinates (locked angles) are left out, as the whitening
    leaves them out; ``inf`` for a numerically singular matrix.
    """
    if prior.full is None:
        block = prior.time[np.ix_(frames, frames)]
    else:
        block = prior.block(frames)
    keep = np.diag(block) > 0
    block = block[np.ix_(keep, keep)]
    if block.size == 0:
        return 1.0
    eig = np.linalg.eigvalsh(block)
    return float(eig[-1] / eig[0]) if eig[0] > 0 else float("inf")


def conditioning_hint(cond: float, frames: np.ndarray) -> str:
    """The advice for an ill-conditioned prior on the solved frames."""
    return (
        f"the prior covariance on the {frames.size} solved frame(s) is numerically singular "
        f"(condition number {cond:.3g} > {ILL_CONDITIONED:.0e}; e.g. a squared-exponential time kernel "
        "on closely spaced constrained frames): its smallest directions are dropped, so the "
        "constraints may be redundant or unreachable within what is left. Give the time kernel a "
        "small nugget (rectipose.covariance.time_kernel(times, scale, nugget=1e-6)) or constrain "
        "fewer frames"
    )


def propagate(prior: MotionPrior, frames: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """Conditional-mean correction of every frame given ``delta (N, |S| * dof)`` at ``S``: (N, n_frames, dof).

    ``Sigma_{:,S} Sigma_SS^+ delta``; the ``S`` frames get ``delta`` itself.
    """
    block = prior.block(frames)
    top = np.max(np.abs(np.diag(block)))
    gain = np.linalg.pinv(block / top, rcond=1e-12, hermitian=True) / top
    out = (delta @ gain.T) @ prior.columns(frames).T  # (gain symmetric)
    out = out.reshape(delta.shape[0], prior.n_frames, prior.dof)
    out[:, frames] = delta.reshape(delta.shape[0], frames.size, prior.dof)
    return out


@dataclass(frozen=True)
class MotionRectification:
    """Rectified motions and their diagnostics, per motion of the batch.

    Attributes
    ----------
    theta : ndarray, shape (..., n_frames, dof)
        Rectified angles, radians (for a motion that was not solved: the
        closest approach at the constrained frames, propagated to the others;
        the prediction for missing values).
    points : ndarray, shape (..., n_frames, n_points, dim)
        Forward kinematics of ``theta`` (computed on first access: the
        kinematics of every frame can cost more than the solve).
    converged : ndarray of bool, shape (...)
        Every constraint of the motion met (and for ``"exact"`` the optimality conditions).
    iterations : ndarray of int, shape (...)
        Updates of the last round of the reduced problem.
    residual : ndarray, shape (...)
        Norm of the misses over all constraint rows of all constrained frames, linkage units.
    distance : ndarray, shape (...)
        Mahalanobis distance of the whole motion's correction on the prior's own scale.
    status : ndarray of str, shape (...)
        ``"ok"`` or the reason (the statuses of :func:`rectipose.rectify`).
    method : str
    prediction : ndarray, shape (..., n_frames, dof)
    frames : tuple of int
        The constrained frames.
    solved_frames : tuple of int
        The frames of the reduced problem: the constrained ones plus any that
        joint limits added (see :mod:`rectipose.rectify.motion`).
    at_limit : ndarray of int8, shape (..., n_frames, dof), or None
        -1 / +1 where an angle ends at its lower / upper limit (with limits).

    Notes
    -----
    Computed on first access: ``points``; ``angle_cov`` (..., n_frames, dof, dof),
    ``point_cov``, ``point_ellipsoids(level)`` and ``sample(size)`` (whole motions);
    ``outside_limits`` and ``rectified_outside_limits`` (..., n_frames);
    ``second_difference`` (...).
    """

    theta: np.ndarray
    converged: np.ndarray
    iterations: np.ndarray
    residual: np.ndarray
    distance: np.ndarray
    status: np.ndarray
    method: str
    prediction: np.ndarray
    frames: tuple[int, ...]
    solved_frames: tuple[int, ...]
    at_limit: np.ndarray | None = None
    _extra: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def _batch(self) -> tuple[int, ...]:
        return self.converged.shape

    def _outside(self, theta: np.ndarray) -> np.ndarray | None:
        from .result import outside

        rom = self._extra.get("range_of_motion")
        if rom is None:
            return None
        d = theta.shape[-1]
        return outside(theta.reshape(-1, d), *rom).reshape(self._batch + (theta.shape[-2],))

    @cached_property
    def outside_limits(self) -> np.ndarray | None:
        """Frames whose prediction lies outside the range of motion, shape (..., n_frames), or None.

        The ``limits`` used, or without them the linkage's own, checked whether
        or not they are used in solving (as :attr:`rectipose.Rectification.outside_limits`,
        per frame); ``None`` without finite limits.
        """
        return self._outside(self.prediction)

    @cached_property
    def rectified_outside_limits(self) -> np.ndarray | None:
        """Frames whose rectified angles lie outside the same limits, shape (..., n_frames), or None."""
        return self._outside(self.theta)

    @cached_property
    def points(self) -> np.ndarray:
        """Every point at every frame, shape (..., n_frames, n_points, dim), linkage units."""
        prior: MotionPrior = self._extra["prior"]
        problem: Problem = self._extra["problem"]
        theta = self.theta.reshape(-1, prior.n_frames, prior.dof)
        pts = points_of(self._extra["linkage"], theta, self._extra["lengths"])
        if problem.invalid_length is not None:
            pts[problem.invalid_length] = np.nan  # a negative length: no posture (as Linkage.forward)
        return pts.reshape(self._batch + pts.shape[1:])

    @property
    def n_failed(self) -> int:
        """Number of motions that were not solved."""
        return int(np.size(self.converged) - np.count_nonzero(self.converged))

    def summary(self) -> dict[str, int]:
        """Count of motions per status."""
        return status_counts(self.status)

    def _rows(self) -> tuple[np.ndarray, np.ndarray]:
        """Linearised constraint rows ``A_S`` at the rectified motions and ``Sigma_{:,S} A_S^T``.

        Rows: the constraint Jacobian at the constrained frames plus one unit row per
        angle of ``S`` held at a limit (zero rows elsewhere: fixed sizes).
        Returns ``A (N, m + |S| dof, |S| dof)`` and ``B (N, n_frames dof, m + |S| dof)``.
        """
        problem: Problem = self._extra["problem"]
        prior: MotionPrior = self._extra["prior"]
        frames = np.asarray(self.solved_frames)
        n = problem.n
        th = self.theta.reshape(n, prior.n_frames, prior.dof)[:, frames].reshape(n, -1)
        _, jac = problem.evaluate(np.nan_to_num(th), np.arange(n))
        rows = jac
        if self.at_limit is not None:
            locked = self.at_limit.reshape(n, prior.n_frames, prior.dof)[:, frames].reshape(n, -1) != 0
            rows = np.concatenate([jac, np.eye(th.shape[1])[None] * locked[:, :, None]], axis=1)
        return rows, prior.columns(frames) @ np.swapaxes(rows, 1, 2)

    @cached_property
    def _gram_inverse(self) -> np.ndarray:
        rows, cross = self._rows()
        prior: MotionPrior = self._extra["prior"]
        frames = np.asarray(self.solved_frames)
        idx = (frames[:, None] * prior.dof + np.arange(prior.dof)).ravel()
        gram = rows @ cross[:, idx]
        gram = 0.5 * (gram + np.swapaxes(gram, 1, 2))
        return np.linalg.pinv(gram, rcond=1e-12, hermitian=True)

    @cached_property
    def angle_cov(self) -> np.ndarray:
        """Linearised posterior covariance of each frame's angles, shape (..., n_frames, dof, dof).

        The conditional covariance of the stacked prior given the constraint
        rows at the rectified motion (``A``: the Jacobians at the constrained
        frames, plus unit rows for angles held at a limit),
        ``Sigma_tt - Sigma_{t,S} A^T (A Sigma_SS A^T)^+ A Sigma_{S,t}`` per
        frame ``t``, on the prior's own scale; NaN for missing values.
        """
        prior: MotionPrior = self._extra["prior"]
        _, cross = self._rows()
        n, d = cross.shape[0], prior.dof
        b = cross.reshape(n, prior.n_frames, d, -1)
        post = prior.frame_cov()[None] - b @ self._gram_inverse[:, None] @ np.swapaxes(b, -1, -2)
        post = 0.5 * (post + np.swapaxes(post, -1, -2))
        post[~self._extra["problem"].valid] = np.nan
        return post.reshape(self._batch + post.shape[1:])

    @cached_property
    def point_cov(self) -> np.ndarray:
        """Position covariance of every point at every frame, shape (..., n_frames, n_points, dim, dim)."""
        from .uncertainty import point_cov

        prior: MotionPrior = self._extra["prior"]
        d = prior.dof
        pj = self._extra["point_jacobians"](np.nan_to_num(self.theta.reshape(-1, d)))
        out = point_cov(pj, self.angle_cov.reshape(-1, d, d))
        return out.reshape(self._batch + (prior.n_frames,) + out.shape[1:])

    def point_ellipsoids(self, level: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
        """Confidence ellipsoids of every point at every frame.

        Returns
        -------
        semi_axes : ndarray, shape (..., n_frames, n_points, dim)
        directions : ndarray, shape (..., n_frames, n_points, dim, dim)
        """
        from .._validation import check_level
        from .uncertainty import ellipsoids

        return ellipsoids(self.point_cov, check_level(level))

    def sample(self, size: int, seed: Any = None) -> np.ndarray:
        """Whole constrained motions drawn from the linearised posterior.

        ``theta^ + e - Sigma A^T (A Sigma A^T)^+ A e`` with ``e ~ N(0, Sigma)``
        over the whole motion (conditioning by projection): exact draws of the
        Gaussian conditional given the linearised constraints (so each draw
        meets them to first order, and is smooth as the prior is).

        Parameters
        ----------
        size : int
            Draws per motion.
        seed : int or numpy.random.Generator, optional

        Returns
        -------
        draws : ndarray, shape (size, ..., n_frames, dof)
        """
        from .._validation import check_int

        size = check_int(size, "size")
        rng = np.random.default_rng(seed)
        prior: MotionPrior = self._extra["prior"]
        problem: Problem = self._extra["problem"]
        rows, cross = self._rows()
        n, d, t = problem.n, prior.dof, prior.n_frames
        frames = np.asarray(self.solved_frames)
        e = prior.sample(size * n, rng).reshape(size, n, t, d)
        a_e = np.einsum("nrk,snk->snr", rows, e[:, :, frames].reshape(size, n, -1))
        coef = np.einsum("nrq,snq->snr", self._gram_inverse, a_e)
        post = e.reshape(size, n, t * d) - np.einsum("nkr,snr->snk", cross, coef)
        out = self.theta.reshape(n, t * d)[None] + post
        out[:, ~problem.valid] = np.nan
        return out.reshape((size,) + self.theta.shape)

    @cached_property
    def second_difference(self) -> np.ndarray:
        """Roughness of each motion: RMS over frames and angles of ``theta[t+1] - 2 theta[t] + theta[t-1]``.

        Shape (...), radians per frame squared (0 for fewer than 3 frames).
        See :func:`second_difference`.
        """
        return second_difference(self.theta)


def second_difference(theta: Any) -> np.ndarray:
    """RMS second difference of motions over frames and angles: a roughness measure.

    ``sqrt(mean_{t,k} (theta[t+1,k] - 2 theta[t,k] + theta[t-1,k])**2)``, in
    radians per frame squared: a jump of ``h`` into one frame adds about
    ``h sqrt(6 / ((n_frames - 2) dof))``.

    Parameters
    ----------
    theta : array_like, shape (..., n_frames, dof)

    Returns
    -------
    rms : ndarray, shape (...)
    """
    arr = check_array(theta, "theta", ndim_min=2)
    if arr.shape[-2] < 3:
        return np.zeros(arr.shape[:-2])
    d2 = arr[..., 2:, :] - 2.0 * arr[..., 1:-1, :] + arr[..., :-2, :]
    return np.sqrt(np.mean(d2**2, axis=(-2, -1)))


def build(
    linkage: Linkage,
    theta: Any,
    targets: Any,
    cov: Any,
    time_cov: Any,
    point: str | None,
    lengths: Any,
    tol: float | None,
) -> tuple[
    np.ndarray, dict[int, Problem], dict[int, Any], MotionPrior, np.ndarray, tuple[int, ...], np.ndarray
]:
    """Validate a motion problem.

    Returns the predictions (N, n_frames, dof), the per-frame problems and targets (flattened
    over the motions), the prior, the lengths (N, n_segments), the batch shape and the
    constrained frames.
    """
    if not isinstance(linkage, Linkage):
        raise ValueError(f"Expected a Linkage as linkage, got {type(linkage).__name__}")
    arr = check_array(theta, "theta", last=linkage.dof, ndim_min=2)
    n_frames = arr.shape[-2]
    frame_targets = check_frame_targets(targets, n_frames)
    prior = check_prior(cov, time_cov, n_frames, linkage.dof)
    from .problem import check_targets

    checked = {}
    for f, tgt in frame_targets.items():
        try:
            named = check_targets(linkage, tgt, point)
        except ValueError as err:
            raise ValueError(f"targets[{f}]: {err}") from None
        checked[f] = named
    lens = linkage.resolve_lengths(lengths, arr.shape[:-2])
    shapes = [arr.shape[:-2], lens.shape[:-1]] + [t.shape[:-1] for nm in checked.values() for _, _, t in nm]
    try:
        batch = np.broadcast_shapes(*shapes)
    except ValueError:
        raise ValueError(
            f"Expected broadcastable motion batch shapes, got theta {arr.shape[:-2]} and targets "
            + str({f: [t.shape for _, _, t in nm] for f, nm in checked.items()})
        ) from None
    n = int(np.prod(batch))
    theta0 = np.ascontiguousarray(
        np.broadcast_to(arr, batch + (n_frames, linkage.dof)).reshape(n, n_frames, linkage.dof)
    )
    lens = np.broadcast_to(lens, batch + (linkage.n_segments,)).reshape(n, linkage.n_segments)
    problems, flat = {}, {}
    for f, tgt in frame_targets.items():
        flat[f] = _broadcast_target(tgt, n, batch)
        try:
            problems[f], _, _ = linkage_problem(
                linkage,
                theta0[:, f],
                flat[f],
                None,
                point=point,
                lengths=lens,
                tol=tol,
            )
        except ValueError as err:
            raise ValueError(f"targets[{f}]: {err}") from None
    return theta0, problems, flat, prior, lens, batch, np.array(sorted(frame_targets), dtype=int)


def _broadcast_target(target: Any, n: int, batch: tuple[int, ...]) -> Any:
    """One frame's target (validated) flattened over the motion batch to ``(n, ...)``."""
    if isinstance(target, Mapping):
        out = {}
        for name, val in target.items():
            if isinstance(val, Mapping):
                out[name] = {
                    k: np.broadcast_to(np.asarray(v, dtype=float), batch).reshape(n) for k, v in val.items()
                }
            else:
                a = np.asarray(val, dtype=float)
                out[name] = np.broadcast_to(a, batch + a.shape[-1:]).reshape(n, a.shape[-1])
        return out
    a = np.asarray(target, dtype=float)
    return np.broadcast_to(a, batch + a.shape[-1:]).reshape(n, a.shape[-1])


def points_of(linkage: Linkage, theta: np.ndarray, lens: np.ndarray) -> np.ndarray:
    """Forward kinematics of motions ``theta (N, n_frames, dof)``: (N, n_frames, n_points, dim)."""
    n, t, d = theta.shape
    with np.errstate(invalid="ignore"):
        pts, _ = chain(linkage, theta.reshape(n * t, d), np.repeat(lens, t, axis=0))
    return pts[..., : linkage.dim].reshape(n, t, linkage.n_points, linkage.dim)


def frames_outside(theta: np.ndarray, lower: np.ndarray, upper: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Frames where some valid motion leaves a limit by more than ``LIMIT_SLACK``: indices."""
    th = theta[valid]
    bad = (th < lower - LIMIT_SLACK) | (th > upper + LIMIT_SLACK)
    return np.flatnonzero(bad.any(axis=(0, 2)))


def _range_of_motion(bounds: tuple | None, limits: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The limits to report against: those used, else the linkage's own (None if none is finite)."""
    if bounds is not None:
        return bounds
    if np.any(np.isfinite(limits)):
        return limits[:, 0], limits[:, 1]
    return None


def _one_frame(linkage, theta0, flat, prior, frames, point, lens, method, max_iter, tol, backend):
    """The reduced problem of a single constrained frame ``f`` as a posture problem, by ``rectify``."""
    from . import rectify
    from .state import SolverState

    f = int(frames[0])
    n, _, dof = theta0.shape
    res = rectify(
        linkage, theta0[:, f], flat[f], prior.time[f, f] * prior.angles, point=point, lengths=lens,
        method=method, max_iter=max_iter, tol=tol, backend=backend,
    )  # fmt: skip
    return SolverState(
        theta=np.array(res.theta, dtype=float).reshape(n, dof),
        iterations=np.array(res.iterations).reshape(n),
        converged=np.array(res.converged).reshape(n),
        status=np.array(res.status, dtype=object).reshape(n),
        active=np.zeros(n, dtype=bool),
    )


def rectify_motion(
    linkage: Linkage,
    theta: Any,
    targets: Any,
    cov: Any = None,
    *,
    time_cov: Any = None,
    point: str | None = None,
    lengths: Any = None,
    method: str = "paper",
    max_iter: int | None = None,
    tol: float | None = None,
    strict: bool = False,
    limits: Any = None,
    backend: str = "auto",
) -> MotionRectification:
    """Rectify whole motions: constraints at some frames, the corrections spread over time.

    Solves ``min (theta - theta~)^T Sigma^-1 (theta - theta~)`` over the
    stacked motion (frames x coordinates) subject to each constrained frame's
    point constraints, for every motion of the batch. With a prior that
    correlates frames, the correction at a constrained frame moves its
    neighbours in proportion to their correlation, so the motion stays smooth.
    Solved exactly on the constrained frames only (see
    :mod:`rectipose.rectify.motion`): the cost grows with their number, not
    with the number of frames.

    Parameters
    ----------
    linkage : Linkage
    theta : array_like, shape (..., n_frames, dof)
        Predicted motions, radians.
    targets : mapping
        ``{frame_index: target}``; each ``target`` is what :func:`rectipose.rectify`
        takes for one frame: an array ``(..., dim)`` for ``point`` (default the
        last point) or ``{point_name: (..., dim) or {axis: ...}}``, broadcast
        over the motions. Negative frame indices count from the end.
    cov : array_like, optional
        With ``time_cov``: the per-frame covariance ``Sigma_angles (dof, dof)``
        (default identity), so that ``Sigma = time_cov (x) Sigma_angles``.
        Without: the full covariance ``(n_frames * dof, n_frames * dof)``,
        frame-major (coordinate ``k`` of frame ``t`` at ``t * dof + k``).
    time_cov : array_like, shape (n_frames, n_frames), optional
        Covariance (or correlation) of the prediction errors over frames, e.g.
        :func:`rectipose.covariance.time_kernel`. The identity makes frames
        independent: frame-by-frame rectification at the constrained frames,
        the others untouched.
    point : str, optional
        Constrained point of array targets.
    lengths : array_like, shape (..., n_segments), or mapping, optional
        Segment lengths per motion (the same at every frame).
    method : {"paper", "exact"}, default "paper"
        As in :func:`rectipose.rectify`, on the stacked problem.
    max_iter, tol, strict
        As in :func:`rectipose.rectify` (``tol`` on the norm of the misses over
        all constrained frames; ``strict`` raises naming the failed motions).
    limits : None, bool or array_like of shape (dof, 2), optional
        Joint limits at every frame (``True``: the linkage's). Frames that the
        propagated correction would carry past a limit join the solved frames
        (an outer active set; see :mod:`rectipose.rectify.motion`).
    backend : {"auto", "numpy", "numba"}, default "auto"
        With one constrained frame, a separable prior and no limits the reduced
        problem is a posture problem with covariance ``time_cov[f, f] * cov``:
        it is solved by :func:`rectipose.rectify` with this backend (the
        compiled kernels with ``"auto"``). ``"numpy"`` forces the general
        reduced solver (the same numbers to the solvers' tolerance).

    Returns
    -------
    result : MotionRectification
        ``theta (..., n_frames, dof)``, ``points``, per-motion ``converged``,
        ``status``, ``residual``, ``distance``; ``angle_cov`` per frame,
        ``point_ellipsoids`` and ``sample`` of whole motions.

    Warns
    -----
    RuntimeWarning
        The prior on the solved frames is numerically singular (condition
        number above ``ILL_CONDITIONED``, 1e10; typically a squared-exponential
        ``time_cov`` without nugget on many closely spaced constrained frames),
        naming the condition number. Its smallest directions are then lost to
        rounding, and the constraints may be redundant or unreachable within
        what is left (although reachable for the exact matrix, at a cost that
        grows without bound as the nugget goes to 0): motions not solved are
        reported ``"singular"``, never ``"out of reach"`` (unless the chain's
        length proves it). Give ``time_kernel`` a small ``nugget`` (e.g. 1e-6).

    Raises
    ------
    ValueError
        Target frames that do not exist, a time covariance of the wrong size
        or not positive semi-definite, bad targets (naming the frame) and the
        errors of :func:`rectipose.rectify`.

    Examples
    --------
    >>> import numpy as np
    >>> import rectipose
    >>> arm = rectipose.models.planar_arm([300.0, 250.0])
    >>> theta = np.linspace([0.0, 1.0], [0.2, 1.3], 20)           # 20 frames
    >>> K = rectipose.covariance.time_kernel(np.linspace(0, 1, 20), scale=0.3)
    >>> res = rectipose.rectify_motion(arm, theta, {-1: [250.0, 330.0]}, time_cov=K)
    >>> bool(res.converged), res.theta.shape
    (True, (20, 2))
    >>> bool(np.allclose(res.points[-1, -1], [250.0, 330.0]))
    True
    """
    from . import _check_limits, _check_options, _solve

    max_iter = _check_options(method, max_iter, strict)
    if not isinstance(linkage, Linkage):
        raise ValueError(f"Expected a Linkage as linkage, got {type(linkage).__name__}")
    if backend not in ("auto", "numpy", "numba"):
        raise ValueError(f"Expected backend in ('auto', 'numpy', 'numba'), got {backend!r}")
    bounds = _check_limits(limits, linkage.dof, linkage.limits)
    theta0, problems, flat, prior, lens, batch, constrained = build(
        linkage, theta, targets, cov, time_cov, point, lengths, tol
    )
    n, n_frames, dof = theta0.shape
    valid = np.all(np.isfinite(theta0), axis=(1, 2))
    for p in problems.values():
        valid &= p.valid
    frames = constrained
    warned = False
    searched = np.zeros(n, dtype=bool)  # motions found infeasible within the limits: not searched again
    while True:
        problem = stacked_problem(problems, theta0, frames, prior, valid, batch)
        cond = prior_condition(prior, frames)
        if cond > ILL_CONDITIONED and not warned:
            warned = True
            warnings.warn(
                f"rectify_motion: {conditioning_hint(cond, frames)}. Motions not solved are reported "
                f"{SINGULAR!r}, not {OUT_OF_REACH!r}.",
                RuntimeWarning,
                stacklevel=2,
            )
        sb = None if bounds is None else (np.tile(bounds[0], frames.size), np.tile(bounds[1], frames.size))
        if bounds is None and frames.size == 1 and prior.full is None and backend != "numpy":
            state, at_limit = (
                _one_frame(linkage, theta0, flat, prior, frames, point, lens, method, max_iter, tol, backend),
                None,
            )
            unsolved = ~valid & (state.status != INVALID_LENGTH)  # NaN at another frame
            state.status[unsolved], state.converged[unsolved] = MISSING, False
        else:
            state, at_limit = _solve(problem, method, max_iter, sb, searched=searched)
            searched |= state.status == INFEASIBLE
        delta = np.where(valid[:, None], state.theta - problem.theta0, 0.0)
        out = theta0 + propagate(prior, frames, delta)
        if bounds is None:
            break
        extra = np.setdiff1d(frames_outside(out, bounds[0], bounds[1], valid), frames)
        if extra.size == 0:
            break
        frames = np.union1d(frames, extra)
    out[~valid] = theta0[~valid]
    if cond > ILL_CONDITIONED:
        # the closest approach ran in the prior's numerical range only: not a proof that the
        # target is out of reach (unless the chain's length says so)
        certain = problem.out_of_reach if problem.out_of_reach is not None else np.zeros(n, dtype=bool)
        relabel = np.isin(state.status, (OUT_OF_REACH, INFEASIBLE)) & ~certain
        state.status[relabel] = SINGULAR
    full_limit = None
    if at_limit is not None:
        full_limit = np.zeros((n, n_frames, dof), dtype=np.int8)
        full_limit[:, frames] = at_limit.reshape(n, frames.size, dof)
    residual = np.full(n, np.nan)
    rows = np.flatnonzero(valid)
    if rows.size:
        c, _ = problem.evaluate(out[rows][:, frames].reshape(rows.size, -1), rows)
        residual[rows] = np.linalg.norm(c, axis=1)
    white = problem.white
    distance = np.linalg.norm(delta @ white.T, axis=1) / np.sqrt(problem.cov_scale)
    distance[~valid] = np.nan
    res = MotionRectification(
        theta=out.reshape(batch + (n_frames, dof)),
        converged=state.converged.reshape(batch),
        iterations=state.iterations.reshape(batch),
        residual=residual.reshape(batch),
        distance=distance.reshape(batch),
        status=state.status.astype(str).reshape(batch),
        method=method,
        prediction=theta0.reshape(batch + (n_frames, dof)),
        frames=tuple(int(f) for f in constrained),
        solved_frames=tuple(int(f) for f in frames),
        at_limit=None if full_limit is None else full_limit.reshape(batch + (n_frames, dof)),
        _extra={
            "problem": problem,
            "prior": prior,
            "linkage": linkage,
            "lengths": lens,
            "range_of_motion": _range_of_motion(bounds, linkage.limits),
            "point_jacobians": point_jacobians_of(linkage, np.repeat(lens, n_frames, axis=0)),
        },
    )
    if strict and res.n_failed:
        from ..exceptions import RectificationError

        failed = np.argwhere(~res.converged) if batch else np.zeros((1, 0), dtype=int)
        reasons = res.summary()
        reasons.pop(OK, None)
        raise RectificationError(
            f"{res.n_failed} of {res.converged.size} motion(s) not solved ({reasons}); failed at "
            f"batch indices {failed[:10].tolist()}{' ...' if len(failed) > 10 else ''}",
            failed,
            res,
        )
    return res
