"""The paper's three perturbation schemes and the grouping of angles into its 1:2:3 groups.

The paper perturbs the true angles with normal errors whose SDs are in the
ratio 1:2:3 "for the angles associated with the sternum, shoulder and elbow"
(variability growing along the chain):

- Scheme A: low variance, no bias: SD 1, 2, 3 degrees.
- Scheme B: high variance, no bias: SD 3, 6, 9 degrees.
- Scheme C: low variance with bias: SD 1, 2, 3 degrees and bias +1, +2, +3
  degrees (every angle of a group gets its group's bias, in the model's sign
  convention: see :ref:`the seated-reach model <seated-reach-model>`).

Which angle belongs to which group is not published. Two readings are
plausible (:data:`~rectipose.experiment.GROUPINGS`):

- ``"joint"`` (our default): by the joint the angle rotates, named as the
  paper names its angles. The sternoclavicular joint is at the sternum, and
  the torso angles are the ones that place the sternum: torso flexion, torso
  lateral bending and clavicle rotation form the sternum group; the three
  shoulder angles the shoulder group; elbow flexion the elbow group.
- ``"distal"``: by the first point the angle moves. Torso flexion and lateral
  bending move the sternum; clavicle rotation moves the shoulder; the shoulder
  angles move the elbow, and elbow flexion (which moves only the hand) joins
  them in the elbow group.

The errors *before* rectification depend only on this choice (not on the
rectification), which lets the paper's Table 2 arbitrate: with our model the
``joint`` grouping gives median elbow and hand errors of about 16 and 32 mm
under scheme A (paper: 16.0 and 30.5); ``distal`` gives about 23 and 43 mm.

The covariance used for rectification is the scheme's own: ``diag(sd**2)``
(only relative variances matter; the bias of scheme C is unknown to the
rectification, as it would be in practice).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .._validation import check_name
from ..covariance import diagonal
from ..linkage import Linkage

__all__ = [
    "GROUPS",
    "GROUPINGS",
    "DEFAULT_GROUPING",
    "Scheme",
    "SCHEMES",
    "ISB_BIAS_SIGNS",
    "angle_sd_bias",
    "scheme_covariance",
]

#: The paper's three groups, root outwards.
GROUPS = ("sternum", "shoulder", "elbow")

#: The two plausible assignments of the seated-reach angles to the groups.
GROUPINGS: dict[str, dict[str, tuple[str, ...]]] = {
    "joint": {
        "sternum": ("torso_flexion", "torso_lateral_bending", "clavicle_rotation"),
        "shoulder": ("shoulder_flexion", "shoulder_adduction", "humeral_rotation"),
        "elbow": ("elbow_flexion",),
    },
    "distal": {
        "sternum": ("torso_flexion", "torso_lateral_bending"),
        "shoulder": ("clavicle_rotation",),
        "elbow": ("shoulder_flexion", "shoulder_adduction", "humeral_rotation", "elbow_flexion"),
    },
}

#: The grouping used unless told otherwise.
DEFAULT_GROUPING = "joint"

#: Sign of each angle's positive direction under ISB signs relative to ours: ISB measures
#: thorax flexion and clavicle elevation negative. Multiply a bias by these to apply it in
#: ISB signs (the paper's conventions are not published; see the README).
ISB_BIAS_SIGNS = {"torso_flexion": -1.0, "clavicle_rotation": -1.0}


@dataclass(frozen=True)
class Scheme:
    """A perturbation scheme: per-group SD and bias, degrees, in ``GROUPS`` order.

    Attributes
    ----------
    name : str
        ``"A"``, ``"B"`` or ``"C"``.
    sd : tuple of float
        SD of the angle errors of the sternum, shoulder and elbow groups, degrees.
    bias : tuple of float
        Bias of the angle errors of each group, degrees.
    label : str
        The paper's description.
    """

    name: str
    sd: tuple[float, float, float]
    bias: tuple[float, float, float]
    label: str


#: The paper's schemes.
SCHEMES = {
    "A": Scheme("A", (1.0, 2.0, 3.0), (0.0, 0.0, 0.0), "low variance, no bias"),
    "B": Scheme("B", (3.0, 6.0, 9.0), (0.0, 0.0, 0.0), "high variance, no bias"),
    "C": Scheme("C", (1.0, 2.0, 3.0), (1.0, 2.0, 3.0), "low variance with bias"),
}


def _check_grouping(grouping: str | Mapping[str, Sequence[str]], linkage: Linkage) -> dict:
    if isinstance(grouping, str):
        check_name(grouping, GROUPINGS, "grouping")
        groups = GROUPINGS[grouping]
    else:
        groups = {g: tuple(v) for g, v in grouping.items()}
    if set(groups) != set(GROUPS):
        raise ValueError(f"Expected a grouping with groups {list(GROUPS)}, got {sorted(groups)}")
    names = [a for g in GROUPS for a in groups[g]]
    for a in names:
        check_name(a, linkage.angle_names, "angle")
    if sorted(names) != sorted(linkage.angle_names):
        raise ValueError(
            f"Expected every angle in exactly one group, got {names} for angles {list(linkage.angle_names)}"
        )
    return groups


def angle_sd_bias(
    scheme: Scheme | str,
    grouping: str | Mapping[str, Sequence[str]],
    linkage: Linkage,
    bias_signs: Mapping[str, float] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Per-angle SD and bias of a scheme under a grouping, degrees.

    Parameters
    ----------
    scheme : Scheme or str
        A scheme or its name in :data:`SCHEMES`.
    grouping : str or mapping
        A name in :data:`~rectipose.experiment.GROUPINGS`, or ``{group: angle names}`` covering every angle.
    linkage : Linkage
        The model (for the angle order).
    bias_signs : mapping of str to float, optional
        Factors applied to the bias of the named angles (e.g. :data:`~rectipose.experiment.ISB_BIAS_SIGNS`).

    Returns
    -------
    sd, bias : ndarray, shape (dof,)
        Degrees, in ``linkage.angle_names`` order.
    """
    if isinstance(scheme, str):
        check_name(scheme, SCHEMES, "scheme")
        scheme = SCHEMES[scheme]
    groups = _check_grouping(grouping, linkage)
    sd = np.zeros(linkage.dof)
    bias = np.zeros(linkage.dof)
    for g, s, b in zip(GROUPS, scheme.sd, scheme.bias):
        for a in groups[g]:
            k = linkage.angle_names.index(a)
            sd[k], bias[k] = s, b
    for a, factor in (bias_signs or {}).items():
        check_name(a, linkage.angle_names, "angle")
        bias[linkage.angle_names.index(a)] *= float(factor)
    return sd, bias


def scheme_covariance(scheme: Scheme | str, grouping: str | Mapping, linkage: Linkage) -> np.ndarray:
    """The rectification covariance of a scheme: ``diag(sd**2)``, radians squared, shape (dof, dof)."""
    sd, _ = angle_sd_bias(scheme, grouping, linkage)
    return diagonal(sd, degrees=True)
