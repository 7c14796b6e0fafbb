"""A whole-body linkage: a (floating) pelvis, a two-joint spine, neck/head, two arms, two legs.

A kinematic tree of 22 segments, millimetres, 43 coordinates (37 with the
pelvis fixed): the pelvis branches into two legs and the lumbar spine, the
top of the thoracic spine into two clavicles and the neck.

Points
------
- ``world``: the root, at the origin of the world (or the seat / floor frame
  the user works in).
- ``pelvis``: the pelvis origin, taken at the midpoint of the two hip joint
  centres (de Leva's MIDH); it floats (``floating=True``: three slides and
  three rotations) or is fixed at the origin (``floating=False``).
- ``right_hip``, ``left_hip``: hip joint centres, fixed on the pelvis.
- ``right_knee``, ``right_ankle``: knee and ankle joint centres; ``right_heel``
  (the back of the heel on the sole, pternion) and ``right_ball`` (the ball of
  the foot, under the first metatarsal head, on the sole); the same on the left.
- ``t12``: the top of the lumbar spine (thoracolumbar junction, approximate).
- ``sternum``: the suprasternal notch (incisura jugularis, ISB landmark IJ),
  where the neck and both clavicles branch.
- ``head``: the vertex (top of the head).
- ``right_shoulder``, ``right_elbow``, ``right_wrist``, ``right_hand``:
  glenohumeral, elbow and wrist joint centres and the grip centre (half a
  hand length beyond the wrist); the same on the left.

Frame and zero posture
----------------------
ISB global axes (Wu et al. 2002, 2005), as in
:ref:`the seated-reach model <seated-reach-model>`: ``X`` anterior, ``Y`` superior, ``Z`` to
the right. At zero coordinates the body stands upright in the anatomical
position with the pelvis origin at the world origin: legs straight and
vertical (hip centres ``0.0504 H`` either side of the pelvis origin), soles
horizontal ``0.5308 H`` below the pelvis origin, spine and neck vertical (the
vertex at ``+0.4692 H``, so the standing stature is ``H``), clavicles
horizontal and retracted 15 degrees (as in ``seated_reach``), arms hanging
straight with the palms facing the thighs (forearm in neutral rotation).

Left-right symmetry: the left side is the mirror image of the right in the
sagittal plane (``z -> -z``). Mirroring keeps rotations about ``Z`` and flips
rotations about ``X`` and ``Y``; so every left angle turns about ``+Z`` where
its right twin does, and about ``-X`` / ``-Y`` where its right twin turns about
``+X`` / ``+Y``. Equal left and right angles give mirror-image postures, and
each angle's name means the same anatomical motion on both sides.

Coordinates (radians, slides in mm; positive direction in brackets). Each
joint's rotations are intrinsic, applied in the order listed.

- Pelvis (``floating=True`` only), relative to the world: slides
  ``pelvis_tx``, ``pelvis_ty``, ``pelvis_tz`` along the world ``X, Y, Z``
  axes, then ``pelvis_tilt`` about ``-Z`` [anterior tilt: the top tips
  forward], ``pelvis_list`` about ``X`` [the top tips to the right],
  ``pelvis_rotation`` about ``Y`` [the front turns to the left]: a
  ``Z-X-Y`` Cardan sequence (as the ISB pelvis/trunk sequences).
- Lumbar spine (thorax base relative to the pelvis, joint at the pelvis
  origin) and thoracic spine (relative to the lumbar segment, joint at
  ``t12``): ``lumbar_flexion`` / ``thoracic_flexion`` about ``-Z``
  [forward], ``..._lateral_bending`` about ``X`` [to the right],
  ``..._rotation`` about ``Y`` [the front turns to the left] (ISB spine:
  ``Z-X-Y``, Wu et al. 2002).
- Neck (head relative to the thorax, joint at ``sternum``): ``neck_flexion``
  (``-Z``, forward), ``neck_lateral_bending`` (``X``, to the right),
  ``neck_rotation`` (``Y``, face turns to the left).
- Hips, relative to the pelvis (ISB hip, Wu et al. 2002: flexion about the
  pelvis ``Z``, adduction about the floating ``X``, rotation about the femur
  ``Y``): ``right_hip_flexion`` (``Z``) [the knee moves forward],
  ``right_hip_adduction`` (``X``; left: ``-X``) [towards the midline;
  abduction negative], ``right_hip_rotation`` (``Y``; left: ``-Y``)
  [internal rotation].
- Knees: ``right_knee_flexion`` about ``-Z`` [the ankle moves backward;
  0 is full extension].
- Ankles (ISB ankle joint complex, Wu et al. 2002: dorsiflexion about the
  tibia ``Z``, inversion about the floating ``X``; no axial rotation here):
  ``right_ankle_dorsiflexion`` (``Z``) [toes up; plantarflexion negative],
  ``right_ankle_inversion`` (``X``; left: ``-X``) [the sole turns towards the
  midline; eversion negative].
- Clavicles (relative to the thorax, after the fixed 15-degree retraction):
  ``right_clavicle_elevation`` about the anterior axis of the retracted
  clavicle frame (right ``-X``, left ``+X``) [elevation], as
  ``seated_reach``'s ``clavicle_rotation``.
- Shoulders (humerus relative to the clavicle frame, measured in the thorax
  axes at zero clavicle elevation; ``Z-X-Y`` Cardan, as ``seated_reach`` and
  for the same reasons: the ISB ``Y-X-Y`` humerus sequence is gimbal-locked
  with the arm hanging): ``right_shoulder_flexion`` (``Z``) [forward],
  ``right_shoulder_adduction`` (``X``; left ``-X``) [towards the midline],
  ``right_shoulder_rotation`` (``Y``; left ``-Y``) [internal rotation].
- Elbows and forearms (ISB elbow/forearm, Wu et al. 2005: flexion about
  ``Z``, pronation about the forearm long axis ``Y``):
  ``right_elbow_flexion`` (``Z``) [forearm forward; 0 is full extension],
  ``right_forearm_pronation`` (``Y``; left ``-Y``) [pronation; supination
  negative]. Pronation turns the hand's frame; it does not move the wrist.
- Wrists (ISB wrist, Wu et al. 2005: flexion about ``Z``, deviation about
  ``X`` of the hand; here in our zero posture, palm facing the thigh):
  ``right_wrist_flexion`` (``X``; left ``-X``) [towards the palm],
  ``right_wrist_ulnar_deviation`` (``-Z``, both sides) [towards the little
  finger; radial deviation negative].

Where we follow and where we depart from ISB
--------------------------------------------
- Axes and rotation orders follow ISB (Wu et al. 2002 for the pelvis, hip,
  ankle and spine; 2005 for the shoulder, elbow, forearm and wrist), with
  the shoulder exception above. Signs are flipped where needed (``-Z`` for
  spine, neck and knee flexion, ``-Y``/``-X`` on the left) so that every
  named motion is positive in its anatomical direction on both sides.
- Joint centres: the lumbar joint sits at the midpoint of the hip centres
  (not at L5/S1), the thoracic joint at the top of the lumbar segment, the
  neck joint at IJ (not at C7/T1); the ankle has no axial rotation, the knee
  one angle, the foot one rigid segment (no toes); there is no scapula
  (scapulothoracic motion is absorbed by the clavicle elevation).

Default segment lengths (a 50th-percentile adult man)
-----------------------------------------------------
Stature ``H = 1756 mm``, the ANSUR II mean male stature (Gordon et al. 2014),
as in ``seated_reach``. Each default length is a fixed fraction of ``H``, so
``stature=`` scales them all; ``lengths=`` overrides single segments.

- Thigh (hip to knee joint centre, HJC-KJC) ``0.2425 H = 425.8 mm``; shank
  (knee to ankle joint centre, KJC-AJC) ``0.2493 H = 437.8 mm``; foot length
  (heel to tip of the longest toe, HEEL-TTIP) ``0.1482 H = 260.2 mm``; trunk
  (suprasternale to mid-hip, SUPR-MIDH) ``0.3055 H = 536.5 mm``: de Leva
  (1996, Table 1) male segment lengths as fractions of his reference
  stature, as tabulated in the source ``Functions/Zatsiorsky_parameters.m``
  of the GitHub repository ``GabrielEGC/review-sim-amber-robot`` (found with
  the search tool; de Leva's landmark abbreviations as listed in
  ``data/BSPlandmarks_ZdeLeva.txt`` and ``data/BSPmale_ZdeLeva.txt`` of
  ``BMClab/BMC``, https://github.com/BMClab/BMC).
- Upper arm ``0.186 H``, forearm (elbow to wrist) ``0.146 H``, hand (wrist
  to grip centre: half the hand length ``0.108 H``) ``0.054 H``, clavicle
  (IJ to GH) 188 mm at ``H`` (``188/1756 H``): Drillis & Contini (1966) via
  Winter (Fig. 4.1) and ANSUR II, exactly as derived in
  :ref:`the seated-reach model <seated-reach-model>`.
- Ankle height (ankle centre above the sole) ``0.039 H = 68.5 mm``: Winter
  (2009, Fig. 4.1, Drillis & Contini), as quoted by a source found with the
  search tool (not checked against the book). Then the hip-centre height is
  ``0.039 + 0.2493 + 0.2425 = 0.5308 H``, which agrees with Winter's hip
  height ``0.530 H`` quoted in ``seated_reach``.
- Neck and head (IJ to vertex) ``1 - 0.5308 - 0.3055 = 0.1637 H = 287.5 mm``:
  derived, so that the standing model is ``H`` tall.
- Assumptions (no source number found in this session; chosen values):
  the lumbar / thoracic split of the trunk, ``0.45`` / ``0.55`` of
  ``0.3055 H`` (``0.1375 H = 241.4 mm`` and ``0.1680 H = 295.1 mm``;
  de Leva's sub-trunk boundaries are at the omphalion and xiphion, not at
  T12/L1); the hip centres ``0.0504 H = 88.5 mm`` either side of their
  midpoint (36 % of an inter-ASIS breadth of ``0.14 H`` each side, the
  lateral hip-centre offset of the Bell, Pedersen & Brand 1990 regression as
  we recall it, with ``seated_reach``'s assumed inter-ASIS breadth); the
  heel ``0.25`` foot lengths behind the ankle centre and the ball of the foot
  ``0.73`` foot lengths ahead of the heel, both on the sole (typical
  proportions of foot anatomy, not measured values). Pass ``lengths=`` for a
  subject.

Constraining the feet: the heel and the ball of one foot lie on one rigid
segment, so their distance is fixed and full targets for both give one
redundant constraint row (``rectify`` reports ``singular``). Fix one point
fully and only the coordinates of the other that move when the foot turns
about it, e.g. ``{"right_heel": heel, "right_ball": {"y": pedal_height}}``
(not the coordinate along the heel-ball line).

Segments whose lengths can be overridden (``lengths={segment: mm}``):
``lumbar``, ``thoracic``, ``neck``, ``{side}_hip`` (hip centre from the
midpoint), ``{side}_thigh``, ``{side}_shank``, ``{side}_foot`` (ankle to
heel, a fixed direction), ``{side}_sole`` (heel to ball),
``{side}_clavicle``, ``{side}_upper_arm``, ``{side}_forearm``,
``{side}_hand``, with ``side`` ``right`` or ``left``. The ``pelvis`` segment
has length 0 (it names the pelvis origin).

Range-of-motion limits
----------------------
Degrees (lower, upper) in ``LIMITS_DEG``. Sources:

- Arm: ``seated_reach``'s AAOS numbers (shoulder flexion 180 / extension 60,
  abduction 180, internal 70 / external rotation 90, elbow 0-150, clavicle
  elevation 45 up / 10 down and cross-body adduction 50, our assumptions
  there). Forearm pronation 80 / supination 85 and wrist palmar flexion 80 /
  dorsiflexion 70, ulnar deviation 45 / radial 20: "Normal ROM",
  https://www.scribd.com/doc/247726428/Normal-ROM.
- Hip flexion 125 / extension 30, abduction 45 / adduction 25, internal 40 /
  external rotation 60; knee flexion 140; ankle dorsiflexion 20 /
  plantarflexion 45: the same page. Ankle (foot) inversion 35 / eversion 25:
  the Merck Manual table "Normal Values for Range of Motion of Joints",
  https://medicospace.com/range-of-motion-of-joints/ and
  https://pdfcoffee.com/download/nilai-normal-untuk-jarak-dari-gerakan-sendi-pdf-free.html.
- Lumbar flexion 75 / extension 30, lateral bending 35 each way:
  http://www.veryfocus.online/articles_74p2fa.html; lumbar axial rotation 18
  each way (the upper end of 3-18):
  https://brainscape.com/flashcards/passive-rom-angles-9104471/packs/15904746.
- Thoracic spine: the AAOS thoracolumbar flexion 80 / extension 25 and
  lateral bending 35 quoted in ``seated_reach`` (whole-spine values: the
  two spine joints together may exceed the whole spine's range, a
  simplification); thoracic axial rotation 45 each way is our assumption.
- Neck (cervicocranial): flexion 50, extension 80, lateral flexion 45,
  rotation 80 each way (Muscolino),
  https://learnmuscles.com/glossary/cervical-spine-ranges-of-motion-rom/.
- Pelvis (floating root): rotations ``tilt`` and ``list`` within +-90 and
  ``rotation`` within +-180 degrees (any heading); slides within
  ``SLIDE_LIMIT_MM`` = +-10 m of the world origin: wide, finite bounds
  that never bind in a workspace of a few metres (a floating root has no
  anatomical limit).

Clinical ranges are measured one plane at a time, so they only approximate
limits on Cardan angles. Limits are metadata (used by
``rectify(..., limits=True)`` and by :func:`rectipose.fitting.fit_angles`).

References
----------
Bell AL, Pedersen DR, Brand RA (1990) J Biomech 23:617-621.
de Leva P (1996) Adjustments to Zatsiorsky-Seluyanov's segment inertia
parameters. J Biomech 29:1223-1230.
Drillis R, Contini R (1966) Body segment parameters. Report 1166-03, NYU.
Gordon CC et al. (2014) 2012 Anthropometric survey of U.S. Army personnel
(ANSUR II). Technical Report NATICK/TR-15/007.
Winter DA (2009) Biomechanics and Motor Control of Human Movement, 4th ed.
Wu G et al. (2002, 2005) ISB recommendations on definitions of joint
coordinate systems. J Biomech 35:543-548; 38:981-992.

Examples
--------
>>> import numpy as np
>>> from rectipose.models import whole_body
>>> body = whole_body()
>>> body.dof, whole_body(floating=False).dof
(43, 37)
>>> p = dict(zip(body.point_names, body.forward(np.zeros(body.dof))))
>>> print(round(float(p["head"][1] - p["right_heel"][1]), 6))  # standing height: the stature
1756.0
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .._validation import check_real
from ..linkage import Linkage, Segment, rotation_about

__all__ = ["whole_body", "STATURE", "PROPORTIONS", "LIMITS_DEG", "SLIDE_LIMIT_MM"]

#: Reference stature of the default lengths, mm (ANSUR II mean male stature, Gordon et al. 2014).
STATURE = 1756.0

#: Slide limits of the floating pelvis, mm either way from the world origin.
SLIDE_LIMIT_MM = 10000.0

#: Fixed retraction of each clavicle line at zero elevation, degrees (as seated_reach).
CLAVICLE_RETRACTION_DEG = 15.0

_TRUNK = 0.3055
_FOOT = 0.1482
_ANKLE_HEIGHT = 0.039
_LEG = _ANKLE_HEIGHT + 0.2493 + 0.2425

#: Default segment lengths as fractions of stature (derivation in the module docstring).
PROPORTIONS = {
    "lumbar": 0.45 * _TRUNK,
    "thoracic": 0.55 * _TRUNK,
    "neck": 1.0 - _LEG - _TRUNK,
    "hip": 0.36 * 0.14,
    "thigh": 0.2425,
    "shank": 0.2493,
    "foot": float(np.hypot(_ANKLE_HEIGHT, 0.25 * _FOOT)),
    "sole": 0.73 * _FOOT,
    "clavicle": 188.0 / STATURE,
    "upper_arm": 0.186,
    "forearm": 0.146,
    "hand": 0.108 / 2,
}

#: Range-of-motion limits, degrees (lower, upper), per angle (sources in the module docstring).
#: One entry per right/left pair, keyed without the side.
LIMITS_DEG = {
    "pelvis_tilt": (-90.0, 90.0),
    "pelvis_list": (-90.0, 90.0),
    "pelvis_rotation": (-180.0, 180.0),
    "lumbar_flexion": (-30.0, 75.0),
    "lumbar_lateral_bending": (-35.0, 35.0),
    "lumbar_rotation": (-18.0, 18.0),
    "thoracic_flexion": (-25.0, 80.0),
    "thoracic_lateral_bending": (-35.0, 35.0),
    "thoracic_rotation": (-45.0, 45.0),
    "neck_flexion": (-80.0, 50.0),
    "neck_lateral_bending": (-45.0, 45.0),
    "neck_rotation": (-80.0, 80.0),
    "hip_flexion": (-30.0, 125.0),
    "hip_adduction": (-45.0, 25.0),
    "hip_rotation": (-60.0, 40.0),
    "knee_flexion": (0.0, 140.0),
    "ankle_dorsiflexion": (-45.0, 20.0),
    "ankle_inversion": (-25.0, 35.0),
    "clavicle_elevation": (-10.0, 45.0),
    "shoulder_flexion": (-60.0, 180.0),
    "shoulder_adduction": (-180.0, 50.0),
    "shoulder_rotation": (-90.0, 70.0),
    "elbow_flexion": (0.0, 150.0),
    "forearm_pronation": (-85.0, 80.0),
    "wrist_flexion": (-70.0, 80.0),
    "wrist_ulnar_deviation": (-20.0, 45.0),
}

SIDES = ("right", "left")
_SIDED = ("hip", "thigh", "shank", "foot", "sole", "clavicle", "upper_arm", "forearm", "hand")


def segment_lengths(stature: float = STATURE) -> dict[str, float]:
    """Default length of every segment for a stature, mm, keyed by segment name.

    Parameters
    ----------
    stature : float
        Standing height, mm.

    Returns
    -------
    lengths : dict of str to float
        ``pelvis`` (0), the spine and neck, and each ``right_``/``left_`` segment.
    """
    out = {"pelvis": 0.0}
    for key in ("lumbar", "thoracic", "neck"):
        out[key] = PROPORTIONS[key] * stature
    for side in SIDES:
        for key in _SIDED:
            out[f"{side}_{key}"] = PROPORTIONS[key] * stature
    return out


def _lim(*names: str) -> np.ndarray:
    return np.deg2rad(np.array([LIMITS_DEG[n] for n in names], dtype=float))


def whole_body(stature: Any = None, lengths: Any = None, *, floating: bool = True) -> Linkage:
    """A whole-body kinematic tree with ISB-style axes (43 coordinates floating, 37 fixed).

    Points, axes, signs, default lengths and limits are documented in
    the module's docstring
    (:ref:`the whole-body model <whole-body-model>`). Units: mm, radians.

    Parameters
    ----------
    stature : float, optional
        Standing height in mm; every default length is scaled by
        ``stature / 1756`` (the ANSUR II mean male stature). Default 1756.
    lengths : mapping of str to float, optional
        Segment lengths in mm overriding single segments after scaling,
        e.g. ``{"right_thigh": 440.0}``; names as ``Linkage.segment_names``
        (``pelvis`` excepted: it has no length).
    floating : bool
        ``True`` (default): the pelvis floats, with three slides
        (``pelvis_tx``, ``pelvis_ty``, ``pelvis_tz``, mm) and three rotations
        at the root. ``False``: the pelvis is fixed at the world origin,
        axes aligned with the world.

    Returns
    -------
    linkage : Linkage
        Named ``"whole-body"``, root ``"world"``.

    Raises
    ------
    ValueError
        If ``stature`` is not a positive finite number, a segment name in
        ``lengths`` is unknown, or a length is negative or not finite.
    """
    h = STATURE if stature is None else check_real(stature, "stature", low=0.0, strict_low=True)
    if not isinstance(floating, bool):
        raise ValueError(f"Expected floating True or False, got {floating!r}")
    lens = segment_lengths(h)
    if lengths is not None:
        if not hasattr(lengths, "items"):
            kind = type(lengths).__name__
            raise ValueError(f"Expected lengths a mapping of segment name to mm, got {kind}")
        valid = [k for k in lens if k != "pelvis"]
        for key, val in lengths.items():
            if key not in valid:
                raise ValueError(f"Unknown segment {key!r} in lengths: valid names are {valid}")
            v = check_real(val, f"lengths[{key!r}]", low=0.0)
            if not v < np.inf:
                raise ValueError(f"Expected lengths[{key!r}] a finite length in mm, got {val!r}")
            lens[key] = v

    if floating:
        pelvis = Segment(
            "pelvis",
            "pelvis",
            0.0,
            direction=(0, 1, 0),
            axes=["-Z", "X", "Y"],
            angles=("pelvis_tilt", "pelvis_list", "pelvis_rotation"),
            limits=_lim("pelvis_tilt", "pelvis_list", "pelvis_rotation"),
            slides="XYZ",
            slide_names=("pelvis_tx", "pelvis_ty", "pelvis_tz"),
            slide_limits=np.tile([-SLIDE_LIMIT_MM, SLIDE_LIMIT_MM], (3, 1)),
        )
    else:
        pelvis = Segment("pelvis", "pelvis", 0.0, direction=(0, 1, 0), axes=None)
    segments = [pelvis]
    heel_dir = (-0.25 * _FOOT, -_ANKLE_HEIGHT, 0.0)
    for side in SIDES:
        m = 1.0 if side == "right" else -1.0  # mirror sign of Z, and of rotations about X and Y
        s = f"{side}_"
        segments += [
            Segment(s + "hip", s + "hip", lens[s + "hip"], direction=(0, 0, m), axes=None, parent="pelvis"),
            Segment(
                s + "thigh",
                s + "knee",
                lens[s + "thigh"],
                direction=(0, -1, 0),
                axes=[(0, 0, 1), (m, 0, 0), (0, m, 0)],
                angles=(s + "hip_flexion", s + "hip_adduction", s + "hip_rotation"),
                limits=_lim("hip_flexion", "hip_adduction", "hip_rotation"),
            ),
            Segment(
                s + "shank",
                s + "ankle",
                lens[s + "shank"],
                direction=(0, -1, 0),
                axes=["-Z"],
                angles=(s + "knee_flexion",),
                limits=_lim("knee_flexion"),
            ),
            Segment(
                s + "foot",
                s + "heel",
                lens[s + "foot"],
                direction=heel_dir,
                axes=[(0, 0, 1), (m, 0, 0)],
                angles=(s + "ankle_dorsiflexion", s + "ankle_inversion"),
                limits=_lim("ankle_dorsiflexion", "ankle_inversion"),
            ),
            Segment(s + "sole", s + "ball", lens[s + "sole"], direction=(1, 0, 0), axes=None),
        ]
    segments += [
        Segment(
            "lumbar",
            "t12",
            lens["lumbar"],
            direction=(0, 1, 0),
            axes=["-Z", "X", "Y"],
            angles=("lumbar_flexion", "lumbar_lateral_bending", "lumbar_rotation"),
            limits=_lim("lumbar_flexion", "lumbar_lateral_bending", "lumbar_rotation"),
            parent="pelvis",
        ),
        Segment(
            "thoracic",
            "sternum",
            lens["thoracic"],
            direction=(0, 1, 0),
            axes=["-Z", "X", "Y"],
            angles=("thoracic_flexion", "thoracic_lateral_bending", "thoracic_rotation"),
            limits=_lim("thoracic_flexion", "thoracic_lateral_bending", "thoracic_rotation"),
        ),
        Segment(
            "neck",
            "head",
            lens["neck"],
            direction=(0, 1, 0),
            axes=["-Z", "X", "Y"],
            angles=("neck_flexion", "neck_lateral_bending", "neck_rotation"),
            limits=_lim("neck_flexion", "neck_lateral_bending", "neck_rotation"),
            parent="sternum",
        ),
    ]
    for side in SIDES:
        m = 1.0 if side == "right" else -1.0
        s = f"{side}_"
        retract = rotation_about(np.array([0.0, 1.0, 0.0]), m * np.deg2rad(-CLAVICLE_RETRACTION_DEG))
        segments += [
            Segment(
                s + "clavicle",
                s + "shoulder",
                lens[s + "clavicle"],
                direction=(0, 0, m),
                axes=[(-m, 0, 0)],
                angles=(s + "clavicle_elevation",),
                limits=_lim("clavicle_elevation"),
                offset=retract,
                parent="sternum",
            ),
            Segment(
                s + "upper_arm",
                s + "elbow",
                lens[s + "upper_arm"],
                direction=(0, -1, 0),
                axes=[(0, 0, 1), (m, 0, 0), (0, m, 0)],
                angles=(s + "shoulder_flexion", s + "shoulder_adduction", s + "shoulder_rotation"),
                limits=_lim("shoulder_flexion", "shoulder_adduction", "shoulder_rotation"),
                offset=retract.T,
            ),
            Segment(
                s + "forearm",
                s + "wrist",
                lens[s + "forearm"],
                direction=(0, -1, 0),
                axes=[(0, 0, 1), (0, m, 0)],
                angles=(s + "elbow_flexion", s + "forearm_pronation"),
                limits=_lim("elbow_flexion", "forearm_pronation"),
            ),
            Segment(
                s + "hand",
                s + "hand",
                lens[s + "hand"],
                direction=(0, -1, 0),
                axes=[(m, 0, 0), (0, 0, -1)],
                angles=(s + "wrist_flexion", s + "wrist_ulnar_deviation"),
                limits=_lim("wrist_flexion", "wrist_ulnar_deviation"),
            ),
        ]
    return Linkage(segments, root="world", dim=3, name="whole-body", unit="mm")
