"""Trials: perturbed predictions, their rectification, and joint-location errors.

One trial of a scheme draws predicted angles ``theta~ = theta + bias + sd * z``
(``z`` standard normal, per angle), rectifies them onto the true hand position
with the scheme's own covariance, and measures the distance of each joint of
the predicted and of the rectified posture from its true position. All trials
of a scheme are rectified in batches (no Python loop per trial).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import NamedTuple

import numpy as np

from ..covariance import diagonal
from ..linkage import Linkage
from .reference import ReferencePosture
from .schemes import Scheme, angle_sd_bias

__all__ = ["JOINTS", "COLUMNS", "Trials", "perturb", "joint_errors", "run_trials"]

#: Points whose location error is reported, root outwards.
JOINTS = ("sternum", "shoulder", "elbow", "hand")
#: Reported columns: the joints and their sum.
COLUMNS = JOINTS + ("total",)

#: Postures per rectify call (bounds memory; one progress step each).
CHUNK = 25_000


class Trials(NamedTuple):
    """All trials of one scheme.

    Attributes
    ----------
    scheme : str
    predicted : ndarray, shape (n, dof)
        Perturbed angles, radians.
    before : ndarray, shape (n, 5)
        Distance of sternum, shoulder, elbow, hand of the predicted posture
        from their true positions, and their sum (``COLUMNS``), mm.
    rectified : dict of str to ndarray, shape (n, dof)
        Rectified angles by method, radians.
    after : dict of str to ndarray, shape (n, 5)
        As ``before``, for the rectified postures, by method.
    status : dict of str to ndarray of str, shape (n,)
        Rectification status by method (``"ok"`` when solved).
    """

    scheme: str
    predicted: np.ndarray
    before: np.ndarray
    rectified: dict[str, np.ndarray]
    after: dict[str, np.ndarray]
    status: dict[str, np.ndarray]


def perturb(
    theta: np.ndarray, sd_deg: np.ndarray, bias_deg: np.ndarray, n: int, rng: np.random.Generator
) -> np.ndarray:
    """Predicted angles ``theta + bias + sd * z``, shape (n, dof), radians (sd, bias in degrees)."""
    z = rng.standard_normal((n, theta.shape[-1]))
    return theta + np.deg2rad(bias_deg + sd_deg * z)


def joint_errors(linkage: Linkage, points: np.ndarray, true_points: np.ndarray) -> np.ndarray:
    """Distances of the ``JOINTS`` from their true positions and their sum, shape (n, 5), mm."""
    idx = [linkage.point_index(j) for j in JOINTS]
    dist = np.linalg.norm(points[:, idx] - true_points[idx], axis=-1)
    return np.concatenate([dist, dist.sum(axis=1, keepdims=True)], axis=1)


def run_trials(
    linkage: Linkage,
    reference: ReferencePosture,
    scheme: Scheme,
    grouping: str | Mapping[str, Sequence[str]],
    n_trials: int,
    rng: np.random.Generator,
    methods: Sequence[str] = ("paper", "exact"),
    *,
    bias_signs: Mapping[str, float] | None = None,
    backend: str = "auto",
    progress: Callable[[int], None] | None = None,
) -> Trials:
    """Run the trials of one scheme.

    Parameters
    ----------
    linkage : Linkage
        The model (its default lengths are the subject's).
    reference : ReferencePosture
        True angles and target.
    scheme : Scheme
    grouping : str or mapping
        See :func:`rectipose.experiment.angle_sd_bias`.
    n_trials : int
    rng : numpy.random.Generator
        Source of the perturbations.
    methods : sequence of {"paper", "exact"}
    bias_signs : mapping, optional
        Factors on the bias of named angles.
    backend : str, default "auto"
        Passed to :func:`rectipose.rectify`.
    progress : callable, optional
        Called with the number of postures rectified after each batch.

    Returns
    -------
    trials : Trials
    """
    from ..rectify import rectify

    sd, bias = angle_sd_bias(scheme, grouping, linkage, bias_signs)
    cov = diagonal(sd, degrees=True)
    predicted = perturb(reference.theta, sd, bias, n_trials, rng)
    before = joint_errors(linkage, linkage.forward(predicted), reference.points)
    rectified, after, status = {}, {}, {}
    for method in methods:
        theta = np.empty_like(predicted)
        points = np.empty((n_trials, linkage.n_points, linkage.dim))
        stat = np.empty(n_trials, dtype=object)
        for start in range(0, n_trials, CHUNK):
            sl = slice(start, min(start + CHUNK, n_trials))
            res = rectify(linkage, predicted[sl], reference.target, cov, method=method, backend=backend)
            theta[sl], points[sl], stat[sl] = res.theta, res.points, res.status
            if progress is not None:
                progress(sl.stop - sl.start)
        rectified[method] = theta
        after[method] = joint_errors(linkage, points, reference.points)
        status[method] = stat.astype(str)
    return Trials(scheme.name, predicted, before, rectified, after, status)
