"""The result of a rectification: rectified angles, points and per-posture diagnostics."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

#: Status of a solved posture.
OK = "ok"
#: The posture's angles, target or lengths contain NaN or infinity (but ``-inf`` lengths: INVALID_LENGTH).
MISSING = "missing value"
#: No posture reaches the target; ``theta`` is the closest approach found.
OUT_OF_REACH = "out of reach"
#: ``J Sigma J^T`` became singular (kinematic singularity or locked angles).
SINGULAR = "singular"
#: The iteration limit was reached before the tolerance was met.
NOT_CONVERGED = "not converged"
#: No posture within the joint limits reaches the target; ``theta`` is the closest feasible approach.
INFEASIBLE = "infeasible within limits"

#: A segment length of the posture is negative (``-inf`` included); the posture is not solved.
INVALID_LENGTH = "invalid length"

STATUSES = (OK, MISSING, OUT_OF_REACH, SINGULAR, NOT_CONVERGED, INFEASIBLE, INVALID_LENGTH)


def status_counts(status: Any) -> dict[str, int]:
    """How many entries of a status array have each status (``Rectification.summary``)."""
    values, counts = np.unique(np.asarray(status).ravel(), return_counts=True)
    return {str(v): int(c) for v, c in zip(values, counts)}


@dataclass(frozen=True)
class Rectification:
    """Rectified postures and their diagnostics; every array keeps the batch shape.

    Attributes
    ----------
    theta : ndarray, shape (..., dof)
        Rectified angles, radians. For a posture that was not solved: the
        closest approach to the target found (the prediction when its input
        has missing values).
    points : ndarray, shape (..., n_points, dim) or None
        Forward kinematics of ``theta`` with the posture's lengths (``None``
        for :func:`rectify_function`).
    converged : ndarray of bool, shape (...)
        Whether the posture meets the constraint(s) to ``tol`` (and, for the
        exact method, the optimality conditions).
    iterations : ndarray of int, shape (...)
        Updates applied.
    residual : ndarray, shape (...)
        Distance of the constrained point(s) from the target(s), linkage units
        (Euclidean norm over all constraint rows: every constrained
        coordinate of every constrained point, partial targets included).
    distance : ndarray, shape (...)
        Mahalanobis distance of ``theta`` from the prediction,
        ``sqrt(d^T Sigma^+ d)``, on the covariance's own scale.
    status : ndarray of str, shape (...)
        ``"ok"`` or the reason the posture was not solved (see ``STATUSES``).
    method : str
        ``"paper"`` or ``"exact"``.
    prediction : ndarray, shape (..., dof)
        The predicted angles ``theta~`` that were rectified.
    at_limit : ndarray of int8, shape (..., dof), or None
        With joint limits: -1 for an angle held at its lower limit, +1 at its
        upper limit, 0 free. ``None`` without limits.

    Notes
    -----
    Uncertainty (computed on first access; see :mod:`rectipose.rectify.uncertainty`):
    ``angle_cov`` (..., dof, dof), ``point_cov`` (..., n_points, dim, dim),
    ``point_ellipsoids(level)``, ``p_value`` (...), ``correction_share`` (..., dof).
    Range of motion (computed on first access): ``outside_limits`` (...),
    ``rectified_outside_limits`` (...).
    """

    theta: np.ndarray
    points: np.ndarray | None
    converged: np.ndarray
    iterations: np.ndarray
    residual: np.ndarray
    distance: np.ndarray
    status: np.ndarray
    method: str
    prediction: np.ndarray
    at_limit: np.ndarray | None = None
    _extra: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def _of(cls, **fields: Any) -> Rectification:
        """The result with these fields, without the dataclass's ``__init__``.

        A frozen dataclass sets each field through ``object.__setattr__``,
        a few microseconds per result: most of the cost of a single-posture
        call. Every field must be given (the fast path's results).
        """
        res = object.__new__(cls)
        res.__dict__.update(fields)
        return res

    @property
    def _batch(self) -> tuple[int, ...]:
        return self.converged.shape

    def _flat_theta(self) -> np.ndarray:
        return self.theta.reshape(-1, self.theta.shape[-1])

    def _outside(self, theta: np.ndarray) -> np.ndarray | None:
        rom = self._extra.get("range_of_motion")
        if rom is None:
            return None
        return outside(theta.reshape(-1, theta.shape[-1]), *rom).reshape(self._batch)

    @cached_property
    def outside_limits(self) -> np.ndarray | None:
        """Whether the prediction lies outside the range of motion, shape (...), or None.

        The ``limits`` used, or without ``limits`` the linkage's own
        (``linkage.limits``), which are checked whether or not they are used
        in solving. With ``limits`` the prediction is projected onto them
        first. Many predictions outside the range of motion often mean angles
        in the wrong unit (degrees given as radians). ``None`` when there are
        no finite limits to check (``rectify_function`` without ``limits``, a
        linkage without limits). False for postures with missing values.
        """
        return self._outside(self.prediction)

    @cached_property
    def rectified_outside_limits(self) -> np.ndarray | None:
        """Whether the rectified ``theta`` lies outside the same limits, shape (...), or None.

        Possible only when the limits are not used in solving; ``None`` as for
        :attr:`outside_limits`.
        """
        return self._outside(self.theta)

    @cached_property
    def angle_cov(self) -> np.ndarray:
        """Linearised posterior covariance of the rectified angles, shape (..., dof, dof).

        ``Sigma - Sigma A^T (A Sigma A^T)^+ A Sigma`` with ``A`` the constraint
        Jacobian at ``theta`` (plus unit rows for angles held at a joint limit),
        on the covariance's own scale; NaN for postures with missing values.
        """
        from .uncertainty import posterior_cov

        problem = self._extra["problem"]
        theta = self._flat_theta()
        rows = np.arange(theta.shape[0])
        safe = np.where(problem.valid[:, None], theta, problem.theta0.dtype.type(0))
        _, jac = problem.evaluate(np.nan_to_num(safe), rows)
        locked = None if self.at_limit is None else self.at_limit.reshape(theta.shape) != 0
        post = problem.cov_scale * posterior_cov(problem.cov, jac, locked)
        post[~problem.valid] = np.nan
        return post.reshape(self._batch + post.shape[1:])

    @cached_property
    def point_cov(self) -> np.ndarray | None:
        """Position covariance of every point, shape (..., n_points, dim, dim) (None without a linkage)."""
        from .uncertainty import point_cov

        point_jacobians = self._extra.get("point_jacobians")
        if point_jacobians is None:
            return None
        dof = self.theta.shape[-1]
        post = self.angle_cov.reshape(-1, dof, dof)
        pj = point_jacobians(np.nan_to_num(self._flat_theta()))
        out = point_cov(pj, post)
        return out.reshape(self._batch + out.shape[1:])

    def point_ellipsoids(self, level: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
        """Confidence ellipsoids of every point's position.

        Parameters
        ----------
        level : float, default 0.95

        Returns
        -------
        semi_axes : ndarray, shape (..., n_points, dim)
            Semi-axis lengths (ascending), linkage units, on the covariance's scale.
        directions : ndarray, shape (..., n_points, dim, dim)
            Axis directions as columns.
        """
        from .._validation import check_level
        from .uncertainty import ellipsoids

        level = check_level(level)
        if self.point_cov is None:
            raise ValueError("Expected a linkage rectification for point ellipsoids, got rectify_function's")
        return ellipsoids(self.point_cov, level)

    @cached_property
    def p_value(self) -> np.ndarray:
        """Chi-square p-value of the squared Mahalanobis distance, shape (...).

        Meaningful when ``cov`` is on its true scale: under the model the
        squared distance of the correction is about chi-square with as many
        degrees of freedom as constraint rows. A small value flags a prediction
        that only a very unlikely correction could rescue.
        """
        from scipy.stats import chi2

        with np.errstate(over="ignore"):  # a distance beyond 1e154 has p-value 0
            return chi2.sf(self.distance**2, self._extra["problem"].n_rows)

    @cached_property
    def correction_share(self) -> np.ndarray:
        """Each angle's share of the squared Mahalanobis distance, shape (..., dof); rows sum to 1."""
        from .uncertainty import correction_share

        problem = self._extra["problem"]
        delta = self._flat_theta() - problem.theta0
        share = correction_share(np.nan_to_num(delta), problem.cov)
        share[~problem.valid] = np.nan
        return share.reshape(self.theta.shape)

    @property
    def n_failed(self) -> int:
        """Number of postures that were not solved."""
        return int(np.size(self.converged) - np.count_nonzero(self.converged))

    def summary(self) -> dict[str, int]:
        """Count of postures per status."""
        return status_counts(self.status)


def outside(theta: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Rows of ``theta (N, dof)`` with an angle below ``lower`` or above ``upper`` (dof,); NaN is inside."""
    return ((theta < lower) | (theta > upper)).any(axis=1)  # (comparisons with NaN do not warn)


def raise_if_failed(res: Rectification) -> Rectification:
    """``strict=True``: raise :class:`RectificationError` naming the postures that failed."""
    from ..exceptions import RectificationError

    if res.n_failed:
        batch = res.converged.shape
        failed = np.argwhere(~res.converged) if batch else np.zeros((1, 0), dtype=int)
        reasons = res.summary()
        reasons.pop(OK, None)
        raise RectificationError(
            f"{res.n_failed} of {res.converged.size} posture(s) not solved ({reasons}); failed at "
            f"batch indices {failed[:10].tolist()}{' ...' if len(failed) > 10 else ''}",
            failed,
            res,
        )
    return res
