"""
Stick figures before and after rectification
============================================

The paper's seated driver reaches for the radio knob. A prediction of the seven angles
that is a few degrees off puts the hand some centimetres from the knob; rectification
moves every angle in proportion to its variance until the hand is on it.
:func:`rectipose.plot.posture` draws each posture as a stick figure, the rectified one
with the 95% confidence ellipsoid of each point.
"""

import matplotlib.pyplot as plt
import numpy as np

import rectipose
from rectipose import covariance
from rectipose.experiment import reference_posture

arm = rectipose.models.seated_reach()
true = reference_posture(arm)  # the documented driver; its hand is the target
error = np.deg2rad([1.0, -1.0, 2.0, 3.0, -2.0, 4.0, -5.0])  # a prediction's error
theta = true.theta + error
cov = covariance.diagonal([1, 1, 2, 2, 2, 2, 3], degrees=True)  # SDs 1:2:3 (scheme A)

res = rectipose.rectify(arm, theta, true.target, cov, method="exact", backend="numpy")
before = arm.forward(theta)
print(
    f"hand misses the target by {np.linalg.norm(before[-1] - true.target):.1f} mm before, "
    f"{float(res.residual):.1e} mm after"
)
for name, old, new in zip(arm.angle_names, np.rad2deg(theta), np.rad2deg(res.theta)):
    print(f"{name:22s} {old:7.1f} -> {new:7.1f} deg")

# %%
# Side view (X forward, Y up) and top view (X forward, Z right) of the true posture
# (black), the prediction (red) and the rectified posture (blue). ``plot.posture`` takes
# a rectification or an array of point coordinates; the 2-D views below pass the points
# projected on each plane. The hand's correction is spread over the chain; how far each joint
# is from its true position before and after:

for name, b, a in zip(
    arm.point_names[1:],
    np.linalg.norm(before - true.points, axis=-1)[1:],
    np.linalg.norm(res.points - true.points, axis=-1)[1:],
):
    print(f"{name:9s} {b:5.1f} mm -> {a:5.1f} mm")

# %%

views = {
    "side": ([0, 1], "X forward (mm)", "Y up (mm)"),
    "top": ([0, 2], "X forward (mm)", "Z right (mm)"),
}
fig, axes = plt.subplots(1, 2, figsize=(11, 5))
for ax, (view, (cols, xlabel, ylabel)) in zip(axes, views.items()):
    rectipose.plot.posture(true.points[:, cols], ax=ax, color="k", label="true")
    rectipose.plot.posture(before[:, cols], ax=ax, color="C3", label="predicted")
    rectipose.plot.posture(res.points[:, cols], ax=ax, color="C0", label="rectified", names=arm.point_names)
    ax.set(title=f"{view} view", xlabel=xlabel, ylabel=ylabel, aspect="equal")
    if view == "top":
        ax.invert_yaxis()  # Z right points down the page when seen from above, X forward
axes[0].legend(loc="lower right", fontsize=8)
fig.tight_layout()
plt.show()

# %%
# The same rectified posture in 3-D with the 95% ellipsoid of each point: flat for the
# points whose position the hand constraint pins down in some directions, a single point
# for the hand itself.

fig = plt.figure(figsize=(6, 6))
ax = fig.add_subplot(projection="3d")
rectipose.plot.posture(res, ax=ax, names=arm.point_names, up="y")
ax.view_init(elev=15, azim=-60)
plt.show()
