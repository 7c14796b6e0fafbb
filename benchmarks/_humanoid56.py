"""A 56-coordinate whole body (the dm_control CMU humanoid's size) and its benchmark problem.

``humanoid56()`` is :func:`rectipose.models.whole_body` (floating pelvis: 3
slides + 40 angles = 43 coordinates) with 13 more, built from its segments
(``Segment`` objects; the segments it adds or changes):

- a third spine segment: ``thoracic`` now runs from ``t12`` to a new point
  ``t6`` (half its length) and ``upper_thoracic`` from ``t6`` to ``sternum``
  with ``upper_thoracic_flexion / _lateral_bending / _rotation`` (3);
- an upper neck / head joint: ``neck`` runs from ``sternum`` to a new point
  ``skull_base`` (0.45 of its length) and ``head`` from there to the vertex
  ``head`` with ``head_flexion`` (``-Z``) and ``head_lateral_bending`` (``X``) (2);
- per side (x2, 8 in all): clavicle protraction at the sternoclavicular joint
  (``{side}_clavicle_protraction`` about the thorax ``Y``, mirrored: the
  shoulder moves forward), knee axial rotation (``{side}_knee_rotation`` about
  the shank ``Y``, mirrored: internal), toes (``{side}_toes`` from ``{side}_ball``
  to ``{side}_toe``, 0.27 foot lengths, ``{side}_toe_extension`` about ``Z``: the
  tip up) and fingers (``{side}_fingers`` from ``{side}_hand`` to
  ``{side}_fingertip``, the other half of the hand length,
  ``{side}_finger_flexion`` about the hand's ``X``, mirrored as the wrist flexion).

43 + 3 + 2 + 8 = 56. The added coordinates are unlimited (the benchmark uses no
limits). Lengths in mm (the 50th-percentile man of ``whole_body``).

The problem: both hands (``right_hand``, ``left_hand``, the grip centres) and
both heels (``right_heel``, ``left_heel``) constrained, 4 points x 3 = 12 rows.
Covariance: SDs per joint group (``SD``), diagonal, or full with correlations
within each limb and the trunk (``0.5 ** |i - j|`` between the coordinates
``i, j`` of one group, in coordinate order: positive definite). Predictions
are a reference posture (``REFERENCE_DEG``, a standing reach with bent knees
and elbows) plus a draw from the prior; targets are the points of the
reference plus another draw (so they are reachable).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from rectipose import Linkage, Segment, covariance
from rectipose.models import whole_body
from rectipose.models.whole_body import STATURE

TARGET_POINTS = ("right_hand", "left_hand", "right_heel", "left_heel")

#: SD per joint group: mm for the pelvis slides, degrees otherwise. Coordinates are matched by name.
SD = {
    "slide": 20.0,  # the pelvis slides (mm)
    "pelvis": 4.0,
    "lumbar": 3.0,
    "thoracic": 3.0,  # thoracic_* and upper_thoracic_*
    "neck": 6.0,
    "head": 6.0,
    "hip": 6.0,
    "knee_flexion": 8.0,
    "knee_rotation": 4.0,
    "ankle": 6.0,
    "toe": 10.0,
    "clavicle": 4.0,
    "shoulder": 8.0,
    "elbow": 10.0,
    "forearm": 10.0,
    "wrist": 10.0,
    "finger": 15.0,
}

#: Correlated groups of the full covariance (coordinate name prefixes or patterns).
LIMB_GROUPS = {
    "pelvis": ("pelvis_",),
    "trunk": ("lumbar_", "thoracic_", "upper_thoracic_", "neck_", "head_"),
    "right_leg": ("right_hip", "right_knee", "right_ankle", "right_toe"),
    "left_leg": ("left_hip", "left_knee", "left_ankle", "left_toe"),
    "right_arm": (
        "right_clavicle",
        "right_shoulder",
        "right_elbow",
        "right_forearm",
        "right_wrist",
        "right_finger",
    ),
    "left_arm": ("left_clavicle", "left_shoulder", "left_elbow", "left_forearm", "left_wrist", "left_finger"),
}

#: Reference posture: a standing reach (degrees; unnamed coordinates 0).
REFERENCE_DEG = {
    "pelvis_tilt": 5.0,
    "lumbar_flexion": 5.0,
    "thoracic_flexion": 5.0,
    "upper_thoracic_flexion": 3.0,
    "neck_flexion": 10.0,
    "head_flexion": 5.0,
    "right_hip_flexion": 15.0,
    "left_hip_flexion": 15.0,
    "right_knee_flexion": 20.0,
    "left_knee_flexion": 20.0,
    "right_ankle_dorsiflexion": 5.0,
    "left_ankle_dorsiflexion": 5.0,
    "right_clavicle_elevation": 5.0,
    "left_clavicle_elevation": 5.0,
    "right_shoulder_flexion": 40.0,
    "left_shoulder_flexion": 40.0,
    "right_shoulder_adduction": -10.0,
    "left_shoulder_adduction": -10.0,
    "right_elbow_flexion": 45.0,
    "left_elbow_flexion": 45.0,
    "right_forearm_pronation": 30.0,
    "left_forearm_pronation": 30.0,
    "right_wrist_flexion": 5.0,
    "left_wrist_flexion": 5.0,
    "right_finger_flexion": 20.0,
    "left_finger_flexion": 20.0,
    "right_toe_extension": 0.0,
}

_FREE = np.array([[-np.inf, np.inf]])


def _more(seg: Segment, axes: list, names: list[str]) -> Segment:
    """``seg`` with more rotation axes after its own (unlimited)."""
    return dataclasses.replace(
        seg,
        axes=[*seg._axes, *axes],
        angles=(*seg.angles, *names),
        limits=np.vstack([seg.limits, *[_FREE] * len(axes)]),
    )


def humanoid56(stature: float = STATURE) -> Linkage:
    """The 56-coordinate whole body (module docstring); mm, radians."""
    base = whole_body(stature)
    h = stature / STATURE
    segments = []
    for seg, parent in zip(base.segments, base.parents):
        seg = dataclasses.replace(seg, parent=base.point_names[parent])  # every parent explicit
        name = seg.name
        side = name.split("_")[0]
        m = 1.0 if side == "right" else -1.0
        if name == "thoracic":
            segments.append(dataclasses.replace(seg, point="t6", length=seg.length / 2))
            segments.append(
                dataclasses.replace(
                    seg,
                    name="upper_thoracic",
                    length=seg.length / 2,
                    angles=tuple("upper_" + a for a in seg.angles),
                    parent="t6",
                )
            )
        elif name == "neck":
            segments.append(dataclasses.replace(seg, point="skull_base", length=0.45 * seg.length))
            segments.append(
                Segment(
                    "head",
                    "head",
                    0.55 * seg.length,
                    direction=(0, 1, 0),
                    axes=["-Z", "X"],
                    angles=("head_flexion", "head_lateral_bending"),
                    parent="skull_base",
                )
            )
        elif name.endswith("_clavicle"):
            segments.append(_more(seg, [(0, m, 0)], [f"{side}_clavicle_protraction"]))
        elif name.endswith("_shank"):
            segments.append(_more(seg, [(0, m, 0)], [f"{side}_knee_rotation"]))
        elif name.endswith("_sole"):
            segments.append(seg)
            foot_length = seg.length / 0.73
            segments.append(
                Segment(
                    f"{side}_toes",
                    f"{side}_toe",
                    0.27 * foot_length,
                    direction=(1, 0, 0),
                    axes=[(0, 0, 1)],
                    angles=(f"{side}_toe_extension",),
                    parent=f"{side}_ball",
                )
            )
        elif name.endswith("_hand"):
            segments.append(seg)
            segments.append(
                Segment(
                    f"{side}_fingers",
                    f"{side}_fingertip",
                    0.054 * STATURE * h,
                    direction=(0, -1, 0),
                    axes=[(m, 0, 0)],
                    angles=(f"{side}_finger_flexion",),
                    parent=f"{side}_hand",
                )
            )
        else:
            segments.append(seg)
    return Linkage(segments, root="world", dim=3, name="humanoid-56", unit="mm")


def _group_of(name: str, keys) -> str:
    """The first key that ``name`` contains (keys tried longest first)."""
    for key in sorted(keys, key=len, reverse=True):
        if key in name:
            return key
    raise KeyError(name)


def sds(body: Linkage) -> np.ndarray:
    """Prior SD of every coordinate, shape (dof,): mm for slides, radians for angles."""
    angles = [
        SD[_group_of(n, SD)] if not slide else 0.0 for n, slide in zip(body.coordinate_names, body.is_slide)
    ]
    return np.where(body.is_slide, SD["slide"], np.deg2rad(angles))


def cov_diagonal(body: Linkage) -> np.ndarray:
    """Diagonal covariance, shape (dof, dof), from the group SDs."""
    return covariance.diagonal(sds(body), is_slide=body.is_slide)


def cov_full(body: Linkage, rho: float = 0.5) -> np.ndarray:
    """Full covariance, shape (dof, dof): ``rho ** |i - j|`` correlations within each limb group."""
    names = body.coordinate_names
    corr = np.eye(body.dof)
    for prefixes in LIMB_GROUPS.values():
        idx = [k for k, n in enumerate(names) if n.startswith(prefixes)]
        lag = np.abs(np.subtract.outer(np.arange(len(idx)), np.arange(len(idx))))
        corr[np.ix_(idx, idx)] = rho**lag
    s = sds(body)
    return covariance.full(corr * np.outer(s, s), dof=body.dof, is_slide=body.is_slide)


def reference(body: Linkage) -> np.ndarray:
    """The reference posture, shape (dof,)."""
    return body.angle_vector(REFERENCE_DEG, degrees=True)


def problem(body: Linkage, cov: np.ndarray, n: int, seed: int = 0) -> tuple[np.ndarray, dict]:
    """Predictions (n, dof) and targets ``{point: (n, 3)}`` (C-contiguous) for ``n`` postures.

    Predictions: the reference plus a draw from ``N(0, cov)``; targets: the
    points of the reference plus another draw.
    """
    rng = np.random.default_rng(seed)
    ref = reference(body)
    chol = np.linalg.cholesky(cov)
    pred = ref + rng.standard_normal((n, body.dof)) @ chol.T
    true = ref + rng.standard_normal((n, body.dof)) @ chol.T
    pts = body.forward(true)
    targets = {p: np.ascontiguousarray(pts[:, body.point_index(p)]) for p in TARGET_POINTS}
    return np.ascontiguousarray(pred), targets
