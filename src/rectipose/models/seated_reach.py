"""The paper's seated reach linkage: four segments, seven angles, millimetres.

Faraway, Zhang & Chaffin (1999) use the torso-right-arm linkage of Zhang, Kuo
& Chaffin (1998): root at the anterior superior iliac spine (fixed), points
sternum, shoulder, elbow and hand (wrist fixed), seven angles. The paper does
not publish its axis conventions or lengths; this module writes ours down.

Points
------
- ``asis``: the root, fixed at the origin: the midpoint of the left and right
  ASIS (the paper says "the ASIS"; the midpoint keeps the torso segment in the
  mid-sagittal plane, so that zero lateral bending is symmetric).
- ``sternum``: the suprasternal notch (incisura jugularis, ISB landmark IJ).
- ``shoulder``: the right glenohumeral joint centre (GH).
- ``elbow``: the elbow joint centre (midpoint of the epicondyles, EL-EM).
- ``hand``: the grip centre, half a hand length beyond the wrist joint centre
  along the forearm line (the wrist is fixed straight, as in the paper).

Frame and zero posture
----------------------
ISB global/thorax axes (Wu et al. 2002, 2005): ``X`` anterior, ``Y``
superior, ``Z`` to the right; the right arm reaches. At zero angles the torso
(ASIS to IJ) is vertical, the clavicle line (IJ to GH) is horizontal and
retracted by a fixed 15 degrees (GH lies behind IJ: about 50 mm behind for a
188 mm lateral offset), the upper arm hangs vertically with the forearm
continuing it (straight elbow, no carrying angle), and at zero humeral
rotation a 90-degree elbow flexion points the forearm straight ahead.

Angles, in the paper's order (radians; the positive direction in brackets):

1. ``torso_flexion``: about the lateral axis ``-Z`` [forward lean].
2. ``torso_lateral_bending``: about the torso's anterior axis ``X`` (the
   floating axis of the torso's Z-X sequence) [bending to the right].
3. ``clavicle_rotation``: elevation/depression of the clavicle line about the
   anterior axis of the retracted clavicle frame (``-X``: horizontal and
   perpendicular to the clavicle line) [elevation].
4. ``shoulder_flexion``: humerus flexion/extension about the lateral axis
   ``Z`` [flexion, forward].
5. ``shoulder_adduction``: adduction/abduction about the floating anterior
   axis ``X`` [adduction, towards the midline; abduction is negative].
6. ``humeral_rotation``: axial rotation about the humerus long axis ``Y``
   [internal rotation].
7. ``elbow_flexion``: about the humerus lateral axis ``Z`` [flexion].

Each joint's rotations are intrinsic, in the order listed: torso ``(-Z)X``,
shoulder ``ZXY`` (a Cardan sequence: flexion, then adduction, then axial
rotation). A fixed offset of -15 degrees about ``Y`` (retraction) precedes the
clavicle rotation, and the inverse offset precedes the shoulder rotations, so
that at zero clavicle rotation the shoulder angles are measured in the torso's
axes.

Where we follow and where we depart from ISB
--------------------------------------------
- Axes: ISB global and thorax axes (``X`` anterior, ``Y`` superior, ``Z``
  right) and the ISB axes of each rotation: thorax flexion about ``Z`` and
  lateral bending about the floating ``X`` (Wu et al. 2005, thorax relative
  to global, ``Z-X-Y``; the torso here has no axial rotation, as in the
  paper), clavicle elevation about ``X`` (as in the ISB sternoclavicular
  ``Y-X-Z`` sequence; the paper's one clavicle angle has no protraction or
  axial rotation), elbow flexion about ``Z`` (Wu et al. 2005).
- Signs: ISB measures thorax flexion negative about ``+Z``; we flip the axis
  (``-Z``) so that every "flexion" angle of the paper is positive forward.
- Humerus: ISB recommends the ``Y-X-Y`` sequence (plane of elevation,
  elevation, axial rotation) for the humerus relative to the thorax. We use
  the Cardan ``Z-X-Y`` sequence because the paper names flexion, adduction
  and humeral rotation, and because ``Y-X-Y`` is gimbal-locked with the arm
  hanging down (near our zero posture). Shoulder angles are relative to the
  clavicle segment (a serial chain); they equal humerothoracic angles when
  the clavicle rotation is zero.
- Landmarks: the root is the ASIS midpoint, not an ISB pelvis origin; the
  clavicle segment runs IJ-GH (ISB defines the clavicle by SC and AC); there
  is no scapula, so scapulothoracic motion is absorbed by the clavicle angle.

Default segment lengths (a 50th-percentile adult man)
-----------------------------------------------------
Stature ``H = 1756 mm``: the ANSUR II mean male stature (Gordon et al. 2014,
2012 U.S. Army anthropometric survey; for a near-normal distribution the
mean is the 50th percentile). Joint-centre lengths from the segment-length /
stature proportions of Drillis & Contini (1966), as tabulated in Winter,
*Biomechanics and Motor Control of Human Movement* (Fig. 4.1), which are
joint-centre to joint-centre:

- ``upper_arm`` (GH to elbow centre): ``0.186 H = 327 mm``.
- ``forearm`` (elbow centre to grip centre): elbow-wrist ``0.146 H`` plus half
  the hand length ``0.108 H / 2``: ``0.200 H = 351 mm``.
- ``torso`` (ASIS midpoint to IJ): shoulder height ``0.818 H`` (IJ is taken at
  the level of the shoulder joints) less hip-joint height ``0.530 H`` less the
  height of the ASIS above the hip-joint centres, ``0.30`` of the inter-ASIS
  breadth (the hip-centre regression of Bell, Pedersen & Brand 1990) with an
  inter-ASIS breadth of ``0.14 H`` (246 mm; our assumption for an average
  man): ``(0.818 - 0.530 - 0.042) H = 432 mm``. The antero-posterior offset
  between ASIS and IJ is neglected.
- ``clavicle`` (IJ to GH): half the ANSUR II mean male biacromial breadth
  (416 mm) less 20 mm from the acromion to the joint centre below it: 188 mm.

These are population-average proportions, not one person's measurements:
pass ``lengths=`` for a subject. ``stature=`` scales all four defaults by
``stature / 1756`` (geometric similarity: three of them are fractions of
stature; the clavicle, from a breadth, is scaled likewise, an assumption).

Range-of-motion limits
----------------------
From the AAOS average ranges of motion (American Academy of Orthopaedic
Surgeons, *Joint Motion: Method of Measuring and Recording*, 1965; Greene &
Heckman 1994), in degrees: thoracolumbar flexion 80 and extension 25, lateral
bending 35 each way; shoulder flexion 180 and extension 60, abduction 180,
internal rotation 70 and external rotation 90; elbow flexion 150 from full
extension (0). AAOS gives no value for two of our angles: shoulder adduction
in this sequence (cross-body adduction; we allow 50) and clavicle elevation
(we allow 45 up and 10 down, a generous envelope of the sternoclavicular
elevation reported in vivo). Clinical ranges are measured one plane at a time,
so they only approximate limits on Cardan angles. Limits are metadata (used by
``rectify(..., limits=True)`` and by :func:`rectipose.fitting.fit_angles` to
choose among equivalent fits).

References
----------
Bell AL, Pedersen DR, Brand RA (1990) A comparison of the accuracy of several
hip center location prediction methods. J Biomech 23:617-621.
Drillis R, Contini R (1966) Body segment parameters. Report 1166-03, Office of
Vocational Rehabilitation, New York University.
Gordon CC et al. (2014) 2012 Anthropometric survey of U.S. Army personnel
(ANSUR II). Technical Report NATICK/TR-15/007.
Wu G et al. (2002, 2005) ISB recommendations on definitions of joint
coordinate systems. J Biomech 35:543-548; 38:981-992.
Zhang X, Kuo AD, Chaffin DB (1998) J Biomech 31:1035-1042.

Examples
--------
>>> import numpy as np
>>> from rectipose.models import seated_reach
>>> arm = seated_reach()
>>> arm.lengths
array([432., 188., 327., 351.])
>>> np.round(arm.forward(np.zeros(7))[-1])  # hand, zero posture: arm hanging at the side
array([ -49., -246.,  182.])
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._validation import as_real_array, check_real
from ..linkage import Linkage, Segment, rotation_about

#: Stature used for the default lengths, mm (ANSUR II mean male stature, Gordon et al. 2014).
STATURE = 1756.0

#: Default segment lengths, mm (a 50th-percentile man; derivation in the module docstring).
DEFAULT_LENGTHS = {"torso": 432.0, "clavicle": 188.0, "upper_arm": 327.0, "forearm": 351.0}

#: Fixed retraction of the clavicle line at zero clavicle rotation, degrees.
CLAVICLE_RETRACTION_DEG = 15.0

#: Range-of-motion limits, degrees (lower, upper), per angle (AAOS; see the module docstring).
LIMITS_DEG = {
    "torso_flexion": (-25.0, 80.0),
    "torso_lateral_bending": (-35.0, 35.0),
    "clavicle_rotation": (-10.0, 45.0),
    "shoulder_flexion": (-60.0, 180.0),
    "shoulder_adduction": (-180.0, 50.0),
    "humeral_rotation": (-90.0, 70.0),
    "elbow_flexion": (0.0, 150.0),
}

#: Angle names in the paper's order.
ANGLES = tuple(LIMITS_DEG)


def _lengths(lengths: Any, stature: Any = None) -> dict[str, float]:
    lens = dict(DEFAULT_LENGTHS)
    if stature is not None:
        h = check_real(stature, "stature", low=0.0, strict_low=True)
        lens = {key: val * h / STATURE for key, val in lens.items()}
    if lengths is None:
        return lens
    if hasattr(lengths, "items"):
        for key, val in lengths.items():
            if key not in lens:
                raise ValueError(f"Unknown segment {key!r}: valid names are {list(lens)}")
            lens[key] = check_real(val, f"lengths[{key!r}]", low=0.0)
        return lens
    arr = as_real_array(lengths, "lengths")
    if arr.shape != (4,):
        raise ValueError(f"Expected lengths with shape (4,), got shape {arr.shape}")
    return dict(zip(lens, arr.tolist()))


def seated_reach(lengths: Any = None, *, stature: Any = None) -> Linkage:
    """The seven-DOF seated reach linkage of Faraway, Zhang & Chaffin (1999).

    Points ``asis`` (root), ``sternum``, ``shoulder``, ``elbow``, ``hand``;
    segments ``torso``, ``clavicle``, ``upper_arm``, ``forearm``; the seven
    angles in the paper's order. Axes, signs, lengths and limits are
    documented in the module's docstring
    (:ref:`the seated-reach model <seated-reach-model>`). Units: mm, radians.

    Parameters
    ----------
    lengths : mapping or array_like of shape (4,), optional
        Default segment lengths (mm) to use instead of the average man's:
        ``{segment_name: length}`` (others keep their defaults) or all four
        in segment order (after the ``stature`` scaling).
    stature : float, optional
        Standing height in mm: every default length is scaled by
        ``stature / 1756`` (the ANSUR II mean male stature). Default 1756.

    Returns
    -------
    linkage : Linkage

    Raises
    ------
    ValueError
        If a segment name is unknown, ``lengths`` has the wrong shape, or
        ``stature`` is not a positive finite number.
    """
    lens = _lengths(lengths, stature)
    lim = np.deg2rad(np.array([LIMITS_DEG[a] for a in ANGLES]))
    retract = rotation_about(np.array([0.0, 1.0, 0.0]), np.deg2rad(-CLAVICLE_RETRACTION_DEG))
    segments = [
        Segment(
            "torso",
            "sternum",
            lens["torso"],
            direction=(0, 1, 0),
            axes=["-Z", "X"],
            angles=ANGLES[0:2],
            limits=lim[0:2],
        ),
        Segment(
            "clavicle",
            "shoulder",
            lens["clavicle"],
            direction=(0, 0, 1),
            axes=["-X"],
            angles=ANGLES[2:3],
            limits=lim[2:3],
            offset=retract,
        ),
        Segment(
            "upper_arm",
            "elbow",
            lens["upper_arm"],
            direction=(0, -1, 0),
            axes="ZXY",
            angles=ANGLES[3:6],
            limits=lim[3:6],
            offset=retract.T,
        ),
        Segment(
            "forearm",
            "hand",
            lens["forearm"],
            direction=(0, -1, 0),
            axes="Z",
            angles=ANGLES[6:7],
            limits=lim[6:7],
        ),
    ]
    return Linkage(segments, root="asis", dim=3, name="seated-reach", unit="mm")
