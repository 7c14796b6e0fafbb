"""
Confidence ellipses of the rectified points
===========================================

After rectification the hand is known exactly (it is on the target), but the elbow and
wrist are not: the constraint leaves them free to move along a curve. ``res.point_cov``
is each point's covariance ``J_p Sigma_post J_p^T`` under the posterior covariance of the
angles, and ``res.point_ellipsoids(0.95)`` its 95% semi-axes and directions. In 2-D they
are ellipses; the hand's is a point.

A planar four-segment arm (four angles, two constraint rows: two degrees of freedom are
left), rectified with two covariances: equal SDs, and a stiff shoulder (SD 2 degrees
against 15 for the other joints).
"""

import matplotlib.pyplot as plt
import numpy as np

import rectipose
from rectipose import covariance

arm = rectipose.models.planar_arm([300.0, 260.0, 200.0, 90.0])
theta = np.deg2rad([30.0, 50.0, 30.0, 20.0])
target = np.array([-60.0, 560.0])

fig, axes = plt.subplots(1, 2, figsize=(10, 5), sharex=True, sharey=True)
for ax, (title, sd) in zip(
    axes, [("equal SDs (8 deg each)", [8, 8, 8, 8]), ("stiff shoulder (2, 15, 15, 15 deg)", [2, 15, 15, 15])]
):
    cov = covariance.diagonal(sd, degrees=True)
    res = rectipose.rectify(arm, theta, target, cov, method="exact", backend="numpy")
    rectipose.plot.posture(arm.forward(theta), ax=ax, ellipsoids=False, color="0.6", label="predicted")
    rectipose.plot.posture(res, ax=ax, names=arm.point_names, label="rectified, 95% ellipses")
    ax.plot(*target, "x", color="C3", ms=10, mew=2, label="target")
    ax.set_title(title)
    ax.set_aspect("equal")
    semi, _ = res.point_ellipsoids(0.95)
    print(title, "95% semi-axes (mm):", np.round(semi, 1).tolist())
axes[0].legend(loc="lower right", fontsize=8)
fig.tight_layout()
plt.show()
