"""
Joint limits
============

Without limits, the most likely posture on the constraint may bend a joint further than
it can go. ``rectify(..., limits=True)`` keeps every angle within the linkage's range of
motion (``linkage.limits``): with ``method="exact"`` the result is the most likely
posture that meets the target *and* the limits; ``res.at_limit`` says which angles ended
on which bound (-1 lower, +1 upper).

A planar arm (``examples/planar3.toml``: shoulder -90..180, elbow 0..150, wrist -70..80
degrees) whose prediction has the wrist well bent; the target calls for more.
"""

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import rectipose
from rectipose import covariance

here = Path(__file__).resolve().parent if "__file__" in globals() else Path.cwd()
places = (here.parent, here, Path("examples"))  # run from the gallery, the repository or the docs build
toml = next(p / "planar3.toml" for p in places if (p / "planar3.toml").is_file())
arm = rectipose.Linkage.from_toml(toml)
print("limits (deg):", np.rad2deg(arm.limits).tolist())

theta = np.deg2rad([30.0, 80.0, 60.0])
target = np.array([100.0, 275.0])
cov = covariance.diagonal([2, 4, 8], degrees=True)  # the wrist is the least certain

free = rectipose.rectify(arm, theta, target, cov, method="exact", backend="numpy")
held = rectipose.rectify(arm, theta, target, cov, method="exact", limits=True, backend="numpy")
for name, res in [("no limits", free), ("limits=True", held)]:
    print(
        f"{name:12s} angles {np.round(np.rad2deg(res.theta), 1)} deg, status {res.status}, "
        f"distance {float(res.distance):.2f}"
    )
print("at_limit:", dict(zip(arm.angle_names, held.at_limit.tolist())))

# %%
# Without limits the wrist takes most of the correction and passes its 80 degree limit;
# with limits it stops there and the shoulder and elbow make up the rest. The limited
# posture is less likely (a larger Mahalanobis distance), but it is one the arm can take.

fig, ax = plt.subplots(figsize=(6, 6))
rectipose.plot.posture(arm.forward(theta), ax=ax, ellipsoids=False, color="0.6", label="predicted")
rectipose.plot.posture(free.points, ax=ax, color="C3", label="rectified, no limits")
rectipose.plot.posture(held, ax=ax, color="C0", label="rectified within limits", names=arm.point_names)
ax.plot(*target, "x", color="k", ms=10, mew=2, label="target")
ax.set_aspect("equal")
ax.legend(loc="lower left", fontsize=8)
plt.show()
