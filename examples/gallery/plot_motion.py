"""
Rectifying a whole motion
=========================

A model predicts a whole seated reach, the seven angles over normalised time, but its end
posture misses the target by several centimetres. Rectifying the last frame on its own puts
the hand on the target and leaves the motion with a jump into the last frame.
:func:`rectipose.rectify_motion` rectifies the motion as one problem: the frames are stacked
with a prior that correlates them over time, ``Sigma = K_time (x) Sigma_angles`` (here a
squared-exponential kernel with a length scale of a quarter of the motion, from
:func:`rectipose.covariance.time_kernel`), and the correction at the constrained frames
spreads to their neighbours in proportion to their correlation. The start frame is held on
its own hand position, so the correction fades in from zero.
"""

import matplotlib.pyplot as plt
import numpy as np

import rectipose
from rectipose import covariance

reach = rectipose.models.seated_reach()
n_frames = 60
t = np.linspace(0.0, 1.0, n_frames)
start = np.deg2rad([-15.0, 2.0, 10.0, 20.0, 10.0, 30.0, 40.0])
end = np.deg2rad([-10.0, 5.0, 35.0, 60.0, 20.0, 50.0, 75.0])
s = (10 * t**3 - 15 * t**4 + 6 * t**5)[:, None]  # a minimum-jerk profile
predicted = start + (end - start) * s  # (n_frames, 7)

hand = reach.point_index("hand")
start_hand = reach.forward(start)[hand]
target = reach.forward(end + np.deg2rad([3, 2, 6, 8, 5, 6, 10]))[hand]  # the true end of the reach
print(f"predicted end misses the target by {np.linalg.norm(reach.forward(end)[hand] - target):.0f} mm")

sd = covariance.diagonal([1, 1, 2, 2, 2, 3, 3], degrees=True)  # per-frame covariance
K = covariance.time_kernel(t, scale=0.25)  # correlation over time
targets = {0: start_hand, -1: target}  # frame -> what rectify takes for one frame

motion = rectipose.rectify_motion(reach, predicted, targets, sd, time_cov=K, method="exact")
per_frame = predicted.copy()
per_frame[-1] = rectipose.rectify(reach, predicted[-1], target, sd, method="exact").theta
print("motion:", motion.status, f"residual {float(motion.residual):.1e} mm")

# %%
# Smoothness: the RMS second difference over frames and angles (radians per frame squared).
# The motion keeps the prediction's order; the per-frame fix adds a jump at the end.

for name, th in [("predicted", predicted), ("per frame", per_frame), ("motion", motion.theta)]:
    print(f"{name:10s} RMS second difference {float(rectipose.second_difference(th)):.2e}")

# %%
# The hand path (top view, x forward, z to the right) and three angles over time. The band
# is +- 2 posterior SDs of the rectified motion's elbow angle (``motion.angle_cov``):
# narrower than the prior's +- 6 degrees everywhere, most at the constrained frames (the
# hand fixes three of the seven angles' combinations there) and, through the time
# correlation, between them.

hand_pred = reach.forward(predicted)[:, hand]
hand_frame = reach.forward(per_frame)[:, hand]
hand_motion = motion.points[:, hand]
sd_post = np.sqrt(np.clip(np.diagonal(motion.angle_cov, axis1=-2, axis2=-1), 0, None))

fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 4.5))
view = [0, 2]  # x forward, z to the right
ax0.plot(*hand_pred[:, view].T, color="0.6", lw=3, label="predicted")
ax0.plot(*hand_frame[:, view].T, ".--", color="C3", ms=3, label="last frame rectified")
ax0.plot(*hand_motion[:, view].T, ".-", color="C0", ms=3, label="motion rectified")
ax0.plot(*target[view], "x", color="k", ms=10, mew=2, label="target")
ax0.plot(*start_hand[view], "o", color="k", ms=5, label="start")
ax0.set(xlabel="x (mm, forward)", ylabel="z (mm, to the right)", title="hand path, top view")
ax0.set_aspect("equal")
ax0.legend(fontsize=8)

for k, color in zip([3, 5, 6], ["C0", "C1", "C2"]):
    name = reach.angle_names[k]
    ax1.plot(t, np.rad2deg(predicted[:, k]), color=color, alpha=0.4, lw=1)
    ax1.plot(t, np.rad2deg(per_frame[:, k]), "--", color=color, lw=1)
    ax1.plot(t, np.rad2deg(motion.theta[:, k]), color=color, lw=2, label=name)
elbow = reach.angle_names.index("elbow_flexion")
band = np.rad2deg(2 * sd_post[:, elbow])
ax1.fill_between(
    t,
    np.rad2deg(motion.theta[:, elbow]) - band,
    np.rad2deg(motion.theta[:, elbow]) + band,
    color="C2",
    alpha=0.15,
    lw=0,
)
ax1.set(
    xlabel="normalised time",
    ylabel="angle (degrees)",
    title="angles: predicted (thin), last frame only (dashed), motion (thick)",
)
ax1.legend(fontsize=8, loc="upper left")
fig.tight_layout()
plt.show()

# %%
# Whole constrained motions can be drawn from the linearised posterior
# (``motion.sample(n)``): each draw is smooth as the prior and meets the constraints to
# first order.

draws = motion.sample(200, seed=0)  # (200, n_frames, 7)
miss = np.linalg.norm(reach.forward(draws[:, -1])[:, hand] - target, axis=1)
print(f"draws: median end miss {np.median(miss):.2f} mm (second-order: the constraint is curved)")
