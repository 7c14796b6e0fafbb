"""The reference posture: an average man in a car, right hand on the radio controls.

The paper measured one average male driver with the hand on the radio
controls and derived the seven angles from his joint coordinates; neither the
coordinates nor the car are published. We write down a plausible set instead
(constructed, not measured) and derive the angles the same way, with
:func:`rectipose.fitting.fit_angles`.

Frame (:data:`~rectipose.experiment.VEHICLE_POINTS`): origin at the driver's H-point (SAE J826, the
hip pivot on the seat centreline), axes as the model's (ISB): ``X`` forward,
``Y`` up, ``Z`` to the right (towards the centre console of a left-hand-drive
car). In SAE J1100 vehicle axes (``X`` rearward, ``Y`` right, ``Z`` up) a
point ``(x, y, z)`` here is ``(-x, z, y)`` relative to the H-point.

How the coordinates were built (mm, rounded to 1 mm), for the default lengths
of :func:`rectipose.models.seated_reach` (a 50th-percentile man):

- ``asis`` (midpoint of the ASIS): above the hip-joint centres by 0.30 and in
  front of them by 0.19 of the inter-ASIS breadth (246 mm; the hip-centre
  regression of Bell et al. 1990) in the pelvis frame, with the pelvis tilted
  40 degrees rearward from standing, as in a car seat: ``(-12, 87, 0)``.
- ``sternum`` (suprasternal notch): the torso (432 mm) leaning 5 degrees
  forward of vertical, off the seat back, and 6 degrees towards the radio:
  ``(26, 515, 45)``.
- ``shoulder`` (right glenohumeral centre): 182 mm to the right of the notch,
  45 mm behind it and 20 mm below: ``(-19, 495, 227)``.
- ``hand`` (grip centre on the radio knob): on the centre stack, 560 mm in
  front of the H-point, 290 mm above it and 350 mm to its right (about the
  vehicle centreline for a typical 350-380 mm driver offset):
  ``(560, 290, 350)``.
- ``elbow``: 327 mm from the shoulder and 351 mm from the hand, swung 20
  degrees outwards from the lowest such point (elbow down and slightly out):
  ``(210, 281, 321)``.

The linkage cannot match these points exactly (its torso has no axial
rotation and its clavicle moves in one plane), so the fitted posture misses
them by about 2.5 mm RMS: the same situation as fitting measured markers.
The experiment's *true* posture is the fitted one, and its hand position is
the target, so that the true posture meets the constraint exactly.

Fitted angles (degrees): torso flexion 5.6, lateral bending 6.2, clavicle
rotation -1.7, shoulder flexion 54.8, adduction -21.4 (21 degrees of
abduction), humeral rotation 17.1 (internal), elbow flexion 44.5.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..linkage import Linkage

__all__ = ["VEHICLE_POINTS", "ReferencePosture", "reference_posture"]

#: Joint coordinates of the reference driver, mm, H-point frame (X forward, Y up, Z right).
VEHICLE_POINTS = {
    "asis": (-12.0, 87.0, 0.0),
    "sternum": (26.0, 515.0, 45.0),
    "shoulder": (-19.0, 495.0, 227.0),
    "elbow": (210.0, 281.0, 321.0),
    "hand": (560.0, 290.0, 350.0),
}


class ReferencePosture(NamedTuple):
    """The true posture of the experiment.

    Attributes
    ----------
    theta : ndarray, shape (dof,)
        Angles fitted to :data:`~rectipose.experiment.VEHICLE_POINTS`, radians.
    points : ndarray, shape (n_points, 3)
        Forward kinematics of ``theta`` (root at the origin), mm.
    target : ndarray, shape (3,)
        The hand of ``points``: the constraint of every trial, mm.
    vehicle_points : ndarray, shape (n_points, 3)
        The documented coordinates, H-point frame, mm.
    misfit : float
        RMS distance between the documented (root-translated) and fitted points, mm.
    """

    theta: np.ndarray
    points: np.ndarray
    target: np.ndarray
    vehicle_points: np.ndarray
    misfit: float


def reference_posture(linkage: Linkage | None = None) -> ReferencePosture:
    """Fit the seated-reach linkage to the documented reference coordinates.

    Parameters
    ----------
    linkage : Linkage, optional
        A linkage with the seated-reach point names (default
        :func:`rectipose.models.seated_reach`); its default lengths are used.

    Returns
    -------
    reference : ReferencePosture

    Examples
    --------
    >>> import numpy as np
    >>> from rectipose.experiment import reference_posture
    >>> ref = reference_posture()
    >>> np.round(np.rad2deg(ref.theta), 1)
    array([  5.6,   6.2,  -1.7,  54.8, -21.4,  17.1,  44.5])
    >>> bool(ref.misfit < 3.0)
    True
    """
    from ..models import seated_reach

    link = seated_reach() if linkage is None else linkage
    if isinstance(link, Linkage) and not link.is_serial_rotational:
        raise ValueError(
            "Expected the paper's serial chain of angles (the seated reach: its schemes give SDs to "
            f"angles in a chain rooted at the origin), got {link!r}"
        )
    missing = [p for p in link.point_names if p not in VEHICLE_POINTS]
    if missing or link.dim != 3:
        raise ValueError(
            f"Expected a 3-D linkage with points {list(VEHICLE_POINTS)}, got {link.dim}-D points "
            f"{list(link.point_names)}"
        )
    vehicle = np.array([VEHICLE_POINTS[p] for p in link.point_names])
    fit = link.fit_angles(vehicle, lengths=link.lengths)
    points = link.forward(fit.theta)
    return ReferencePosture(
        theta=fit.theta,
        points=points,
        target=points[-1].copy(),
        vehicle_points=vehicle,
        misfit=float(fit.misfit),
    )
