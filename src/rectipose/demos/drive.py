"""A seated driver: rectify a predicted whole-body posture onto the wheel, pedal and floor.

Run ``rectipose demo drive [--out DIR] [--method exact|paper] [--no-plot]``
(or :func:`run`): it prints the per-joint changes (degrees for angles, mm for
the pelvis slides) and each constrained point's miss before and after (mm),
and writes ``drive.png`` (side view and top view, before and after) into
``DIR`` (default: the current directory; created if missing, in an existing
directory), atomically. Exit status 0, 1 if the posture was not solved, 2 for
bad input (one line), 130 on Ctrl-C.

Model and frame
---------------
:func:`rectipose.models.whole_body` with a floating pelvis (43 coordinates),
its default 50th-percentile man (stature 1756 mm). World frame as the model's:
``X`` forward, ``Y`` up, ``Z`` to the driver's right, millimetres, origin at
the seat's H-point (the pelvis origin, midway between the hip centres).

Reference posture (hand-built, degrees, the model's sign conventions)
---------------------------------------------------------------------
Spine and neck upright (0); hips flexed 90 (thighs horizontal), abducted 5;
knees flexed 75 (right) and 85 (left) (``knee_flexion`` is positive in this
model, 0 = straight); left ankle plantarflexed 5; shoulders flexed 60, elbows
flexed 50, forearms pronated 45; everything else 0. The pelvis sits at the
H-point with its axes level.

Vehicle layout (assumptions, chosen so that the reference posture is near it)
-----------------------------------------------------------------------------
- Floor (heel plane): ``y = -500`` mm (the heel point 500 mm below the
  H-point, a tall, upright, heavy-vehicle seat; with an upright spine and
  horizontal thighs a car's 250-300 mm does not fit the reference posture).
- Steering wheel: a rim circle of radius 190 mm, centre 520 mm forward of and
  410 mm above the H-point on the mid-line, the wheel plane tilted 25 degrees
  from vertical (its top away from the driver; the hub axis points back and
  up). The brief suggested 600-700 mm up; with an upright spine this model's
  shoulders are 536 mm above the H-point, so a centre that high would put the
  hands above the shoulders, and we lowered it to where the reference hands
  are.
- Hands: grip centres on the rim at 10 and 2 o'clock (60 degrees either side
  of the top, as the driver sees it), full 3-D targets.
- Right foot: heel on the floor at ``(480, -500, 130)`` (full target); the
  ball of the foot on the accelerator pedal, whose pad is ``PEDAL_Y = -440``
  high on the line ``z = 140``: a partial target on ``y`` and ``z`` (the
  foot is rigid, so with the heel fixed the ball's ``x`` follows; a full
  ball target would make a redundant row, status ``singular``).
- Left foot: heel on the floor, only its height (``{"y": -500}``), free to
  slide on the floor.
- Pelvis: fixed at the H-point by zero prior variance of the three pelvis
  slides (they stay exactly at 0); the pelvis may tilt a little in the seat
  (SD 2 degrees).

That is 3 + 3 + 3 + 2 + 1 = 12 constraint rows on 40 free coordinates.

Prediction (a documented simple model)
--------------------------------------
The reference posture plus independent Gaussian errors on every angle,
SD ``PERTURB_SD_DEG = 5`` degrees (pelvis rotations 2), seeded
(``SEED = 2026``), clipped to the joint limits; the pelvis slides stay 0. The
prior covariance used by the rectification is the same diagonal (angles
5 degrees, pelvis rotations 2 degrees, slides 0 mm): the prediction model's
own error model.

Rectification: ``rectify(..., method="exact", limits=True, backend="numpy")``
(``method="paper"`` with ``--method paper``; the NumPy reference path: one
posture, no compile to wait for).

Examples
--------
>>> from rectipose.demos import drive
>>> res = drive.run(plot=False, quiet=True)
>>> str(res.status)
'ok'
>>> miss = drive.misses(drive.whole_body(), res.theta, drive.targets())
>>> max(miss.values()) < 1e-6
True
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from ..models import whole_body
from ..rectify import Rectification, rectify

__all__ = [
    "FLOOR_Y",
    "WHEEL_CENTRE",
    "WHEEL_RADIUS",
    "WHEEL_TILT_DEG",
    "GRIP_CLOCK_DEG",
    "RIGHT_HEEL",
    "PEDAL_Y",
    "PEDAL_Z",
    "REFERENCE_DEG",
    "wheel_frame",
    "rim",
    "targets",
    "setup",
    "misses",
    "report",
    "draw",
    "check_out",
    "run",
]

#: Seat and vehicle layout, mm, in the H-point frame (see the module docstring).
FLOOR_Y = -500.0
WHEEL_CENTRE = np.array([520.0, 410.0, 0.0])
WHEEL_RADIUS = 190.0
WHEEL_TILT_DEG = 25.0
GRIP_CLOCK_DEG = 60.0  # 10 and 2 o'clock: 60 degrees either side of the top
RIGHT_HEEL = np.array([480.0, FLOOR_Y, 130.0])
PEDAL_Y, PEDAL_Z = -440.0, 140.0

#: The prediction's error model.
PERTURB_SD_DEG = 5.0
PELVIS_SD_DEG = 2.0
SEED = 2026

#: The hand-built reference posture, degrees (unlisted coordinates are 0).
REFERENCE_DEG = {
    "right_hip_flexion": 90.0,
    "left_hip_flexion": 90.0,
    "right_hip_adduction": -5.0,
    "left_hip_adduction": -5.0,
    "right_knee_flexion": 75.0,
    "left_knee_flexion": 85.0,
    "left_ankle_dorsiflexion": -5.0,
    "right_shoulder_flexion": 60.0,
    "left_shoulder_flexion": 60.0,
    "right_elbow_flexion": 50.0,
    "left_elbow_flexion": 50.0,
    "right_forearm_pronation": 45.0,
    "left_forearm_pronation": 45.0,
}

#: Rectification methods the demo offers.
METHODS = ("exact", "paper")


def wheel_frame() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The wheel's in-plane "up" and "right" unit vectors and its hub axis (towards the driver).

    Returns
    -------
    up, right, axis : ndarray, shape (3,) each
    """
    a = np.deg2rad(WHEEL_TILT_DEG)
    up = np.array([np.sin(a), np.cos(a), 0.0])  # the top of the rim tips forward
    right = np.array([0.0, 0.0, 1.0])
    return up, right, np.cross(up, right)


def rim(phi: Any) -> np.ndarray:
    """Points on the rim, clockwise angle ``phi`` (radians) from the top as the driver sees it.

    Parameters
    ----------
    phi : array_like, shape (n,)

    Returns
    -------
    points : ndarray, shape (n, 3)
        mm.
    """
    up, right, _ = wheel_frame()
    phi = np.asarray(phi, dtype=float)[..., None]
    return WHEEL_CENTRE + WHEEL_RADIUS * (np.cos(phi) * up + np.sin(phi) * right)


def targets() -> dict[str, Any]:
    """The constraint targets: ``{point: ndarray (3,) | {axis: value}}``, mm (12 rows)."""
    g = np.deg2rad(GRIP_CLOCK_DEG)
    right_grip, left_grip = rim(np.array([g, -g]))
    return {
        "right_hand": right_grip,
        "left_hand": left_grip,
        "right_heel": RIGHT_HEEL.copy(),
        "right_ball": {"y": PEDAL_Y, "z": PEDAL_Z},
        "left_heel": {"y": FLOOR_Y},
    }


def setup():
    """The body, the reference posture, the prediction and the prior covariance.

    Returns
    -------
    body : Linkage
        :func:`rectipose.models.whole_body` (floating pelvis, 43 coordinates).
    reference, prediction : ndarray, shape (dof,)
        Radians (slides mm).
    cov : ndarray, shape (dof, dof)
        Diagonal; zero variance on the pelvis slides.
    """
    body = whole_body()
    names = body.coordinate_names
    reference = np.zeros(body.dof)
    for name, value in REFERENCE_DEG.items():
        reference[names.index(name)] = np.deg2rad(value)
    sd = np.full(body.dof, np.deg2rad(PERTURB_SD_DEG))
    pelvis_rotations = [names.index(n) for n in ("pelvis_tilt", "pelvis_list", "pelvis_rotation")]
    sd[pelvis_rotations] = np.deg2rad(PELVIS_SD_DEG)
    sd[body.is_slide] = 0.0  # the pelvis origin stays at the H-point
    rng = np.random.default_rng(SEED)
    lo, hi = body.limits[:, 0], body.limits[:, 1]
    prediction = np.clip(reference + rng.normal(0.0, 1.0, body.dof) * sd, lo, hi)
    return body, reference, prediction, np.diag(sd**2)


def misses(body, theta: Any, target: dict[str, Any]) -> dict[str, float]:
    """Distance of each constrained point from its target over the constrained axes, mm.

    Parameters
    ----------
    body : Linkage
    theta : array_like, shape (dof,)
    target : dict
        As :func:`targets`.

    Returns
    -------
    miss : dict of str to float
    """
    pts = dict(zip(body.point_names, body.forward(theta)))
    out = {}
    for point, goal in target.items():
        if isinstance(goal, dict):
            d = [pts[point]["xyz".index(axis)] - value for axis, value in goal.items()]
        else:
            d = pts[point] - goal
        out[point] = float(np.linalg.norm(d))
    return out


def report(body, reference: np.ndarray, prediction: np.ndarray, res: Rectification, target: dict) -> str:
    """The printed tables: every coordinate before and after, and each constrained point's miss.

    Parameters
    ----------
    body : Linkage
    reference, prediction : ndarray, shape (dof,)
    res : Rectification
        Of ``prediction``.
    target : dict
        As :func:`targets`.

    Returns
    -------
    text : str
        Angles in degrees, slides in mm, misses in mm.
    """
    theta = np.asarray(res.theta)
    lines = [
        f"status: {res.status}",
        f"{'coordinate':28s} {'reference':>10s} {'predicted':>10s} {'rectified':>10s} {'change':>8s}",
    ]
    for i, name in enumerate(body.coordinate_names):
        f = 1.0 if body.is_slide[i] else 180.0 / np.pi
        unit = body.unit if body.is_slide[i] else "deg"
        lines.append(
            f"{name:28s} {reference[i] * f:10.2f} {prediction[i] * f:10.2f} {theta[i] * f:10.2f} "
            f"{(theta[i] - prediction[i]) * f:8.2f} {unit}"
        )
    m0, m1 = misses(body, prediction, target), misses(body, theta, target)
    lines += ["", f"{'constrained point':18s} {'axes':5s} {'miss before (mm)':>17s} {'miss after (mm)':>16s}"]
    for point, goal in target.items():
        axes = "".join(goal) if isinstance(goal, dict) else "xyz"
        lines.append(f"{point:18s} {axes:5s} {m0[point]:17.3f} {m1[point]:16.2e}")
    return "\n".join(lines)


_LABELLED = (
    "head",
    "right_shoulder",
    "left_shoulder",
    "right_hand",
    "left_hand",
    "right_knee",
    "left_knee",
    "right_heel",
    "left_heel",
    "right_ball",
    "left_ball",
)


def draw(body, prediction: np.ndarray, theta: np.ndarray, *, method: str = "exact", fig: Any = None):
    """The before/after figure: side view (X-Y) and top view (X-Z) with the wheel, pedal and floor.

    Parameters
    ----------
    body : Linkage
    prediction, theta : ndarray, shape (dof,)
        The predicted and the rectified posture.
    method : str
        Named in the title.
    fig : matplotlib Figure, optional
        Where to draw (e.g. ``plt.figure(figsize=(13, 7))``); default a new
        :class:`matplotlib.figure.Figure` of that size, not registered with
        pyplot (no window, whatever the backend).

    Returns
    -------
    fig : matplotlib Figure
    """
    from ..plot import posture

    if fig is None:
        from matplotlib.figure import Figure

        fig = Figure(figsize=(13, 7))
    before, after = body.forward(prediction), body.forward(theta)
    ring = rim(np.linspace(0.0, 2 * np.pi, 121))
    g = np.deg2rad(GRIP_CLOCK_DEG)
    grips = rim(np.array([g, -g]))
    axes = fig.subplots(1, 2)
    views = [
        (axes[0], 1, "side view (from the driver's right)", "Y: up (mm)"),
        (axes[1], 2, "top view (from above)", "Z: right (mm)"),
    ]
    for ax, col, title, ylabel in views:
        cols = [0, col]
        posture(before[:, cols], ax=ax, linkage=body, color="C1", label="predicted")
        posture(after[:, cols], ax=ax, linkage=body, color="C0", label="rectified")
        ax.plot(ring[:, 0], ring[:, col], "-", color="0.3", lw=1.5, label="steering-wheel rim")
        ax.plot(
            grips[:, 0], grips[:, col], "x", color="k", ms=9, mew=2, label="hand targets (10 and 2 o'clock)"
        )
        ax.plot(
            RIGHT_HEEL[0],
            RIGHT_HEEL[col],
            "s",
            color="C2",
            ms=8,
            mfc="none",
            mew=2,
            label="right heel target",
        )
        if col == 1:
            ax.axhline(FLOOR_Y, color="0.5", lw=1, ls="--", label=f"floor (y = {FLOOR_Y:g})")
            ax.plot(
                [560, 760],
                [PEDAL_Y, PEDAL_Y],
                "-",
                color="C2",
                lw=4,
                alpha=0.6,
                label=f"pedal pad (ball: y = {PEDAL_Y:g})",
            )
        else:
            ax.axhline(PEDAL_Z, color="C2", lw=4, alpha=0.3, label=f"pedal line (ball: z = {PEDAL_Z:g})")
            ax.invert_yaxis()  # seen from above with X to the right, the driver's right is down
        ax.plot(0, 0, "P", color="k", ms=10, label="H-point (pelvis, fixed)")
        for name in _LABELLED if col == 2 else [n for n in _LABELLED if not n.startswith("left")]:
            x = after[body.point_names.index(name)]
            ax.annotate(
                name.replace("_", " "),
                (x[0], x[col]),
                xytext=(4, 4),
                textcoords="offset points",
                fontsize=7,
                color="C0",
            )
        ax.set_aspect("equal")
        ax.set_xlabel("X: forward (mm)")
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        ax.grid(alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    extra = [(h, lab) for h, lab in zip(*axes[1].get_legend_handles_labels()) if lab.startswith("pedal line")]
    fig.legend(
        handles + [h for h, _ in extra],
        labels + [lab for _, lab in extra],
        loc="lower center",
        ncol=5,
        fontsize=9,
        frameon=False,
    )
    fig.suptitle(
        "Seated driver: predicted posture rectified onto the wheel, pedal and floor "
        f"(rectipose, {method}, limits)"
    )
    fig.tight_layout(rect=(0, 0.09, 1, 1))
    return fig


def check_out(out: str | os.PathLike, what: str = "--out") -> str:
    """Before any work: ``out`` is a directory, or one to create in an existing directory (created).

    Parameters
    ----------
    out : str or path
    what : str
        How messages name it.

    Returns
    -------
    out : str

    Raises
    ------
    ValueError
        If ``out`` is a file or its parent directory does not exist (nothing is created).
    """
    out = os.fspath(out)
    if os.path.isdir(out):
        return out
    if os.path.exists(out):
        raise ValueError(f"Expected {what} to be a directory, got the file {out!r}")
    parent = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(parent):
        raise ValueError(f"Expected {what} in an existing directory, got {out!r} (no directory {parent!r})")
    os.mkdir(out)
    return out


def run(
    out: str | os.PathLike = ".", *, method: str = "exact", plot: bool = True, quiet: bool = False
) -> Rectification:
    """Rectify the driver, print the tables, write ``drive.png`` into ``out``.

    Parameters
    ----------
    out : str or path
        Output directory (created if missing, in an existing directory); checked first.
    method : {"exact", "paper"}
        Rectification method (with the joint limits either way).
    plot : bool
        Write the figure (needs matplotlib), atomically.
    quiet : bool
        Print nothing.

    Returns
    -------
    res : Rectification
        Its ``theta`` (shape (dof,)) meets every target in :func:`targets`.

    Raises
    ------
    ValueError
        If ``out`` is not a usable directory (a file, no parent directory, not
        writable, ``drive.png`` in it a directory) or ``method`` is unknown
        (before any work).
    ImportError
        If ``plot`` and matplotlib is not installed (before any work).
    """
    from .._output import check_output
    from .._validation import check_name

    check_name(method, METHODS, "method")
    if plot:
        import matplotlib  # noqa: F401 - before any work: the figure needs it

        out = check_out(out)
        check_output(os.path.join(out, "drive.png"), "drive.png")  # writable, not a directory
    body, reference, prediction, cov = setup()
    target = targets()
    res = rectify(body, prediction, target, cov, method=method, limits=True, backend="numpy")
    if not quiet:
        print(report(body, reference, prediction, res, target))
    if plot:
        from .._output import save_figure

        path = os.path.join(out, "drive.png")
        save_figure(draw(body, prediction, np.asarray(res.theta), method=method), path, "drive.png", dpi=110)
        if not quiet:
            print(f"\nwrote {path}")
    return res
