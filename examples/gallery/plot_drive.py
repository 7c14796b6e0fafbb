"""
A whole-body driver on the wheel, the pedal and the floor
=========================================================

:func:`rectipose.models.whole_body` is a kinematic tree: a floating pelvis (three slides,
three rotations) branching into two legs and a spine, the spine into two arms and a head,
43 coordinates. A prediction of a seated driver's posture (here: a documented reference
posture plus 5-degree errors) has the hands off the steering wheel and the feet off the
pedal and the floor. One call to :func:`rectipose.rectify` with several targets on
different branches, two of them partial, moves it onto all of them at once:

- both hands on the rim at 10 and 2 o'clock (full 3-D targets);
- the right heel on the floor and the ball of the foot on the pedal pad (its height and
  its lateral position only: with the heel fixed, a full target on the rigid foot's ball
  would be a redundant row);
- the left heel on the floor (only its height ``y``; it may slide along the floor);
- the pelvis at the seat's H-point: zero prior variance on its three slides.

That is 12 constraint rows on the 40 coordinates with non-zero variance. The layout and
the prediction are :mod:`rectipose.demos.drive`'s, the same as ``rectipose demo drive``.
"""

import matplotlib.pyplot as plt
import numpy as np

import rectipose
from rectipose.demos import drive

body, reference, prediction, cov = drive.setup()  # radians (slides mm); cov: diagonal
right_grip, left_grip = drive.rim(np.deg2rad([60.0, -60.0]))  # 2 and 10 o'clock, as the driver sees it
target = {
    "right_hand": right_grip,
    "left_hand": left_grip,
    "right_heel": np.array([480.0, drive.FLOOR_Y, 130.0]),
    "right_ball": {"y": drive.PEDAL_Y, "z": drive.PEDAL_Z},  # partial: y and z only
    "left_heel": {"y": drive.FLOOR_Y},  # partial: on the floor, free to slide on it
}
res = rectipose.rectify(body, prediction, target, cov, method="exact", limits=True, backend="numpy")
print(res.status, f"({body.dof} coordinates, 12 constraint rows)")

# %%
# How far each constrained point was from its target, and is after (mm, over the
# constrained axes only):

for point, (before, after) in zip(
    target,
    zip(drive.misses(body, prediction, target).values(), drive.misses(body, res.theta, target).values()),
):
    print(f"{point:11s} {before:6.1f} mm -> {after:.1e} mm")

# %%
# The largest changes, in degrees (the pelvis slides stay at exactly 0 mm):

change = np.where(body.is_slide, 0.0, np.rad2deg(res.theta - prediction))  # angles only
for i in np.argsort(-np.abs(change))[:8]:
    print(
        f"{body.coordinate_names[i]:26s} {np.rad2deg(prediction[i]):7.1f} -> "
        f"{np.rad2deg(res.theta[i]):7.1f} deg"
    )
print("pelvis slides (mm):", res.theta[body.is_slide].tolist())

# %%
# The predicted (orange) and rectified (blue) postures from the side and from above, with
# the steering-wheel rim, the hand targets, the pedal and the floor:

drive.draw(body, prediction, res.theta, fig=plt.figure(figsize=(13, 7)))
plt.show()
