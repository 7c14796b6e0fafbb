"""
The paper's iteration against the exact optimum
===============================================

Both methods put the hand on the target. The paper's iteration takes each step with the
Jacobian of its current iterate and stops on the constraint; the exact method finds the
posture that is *most likely* on the constraint, where the KKT condition holds:
``Sigma^-1 (theta - theta~)`` lies in the row space of ``J(theta)``. This script measures
both on 1,000 predictions of the seated reach with scheme B's errors (SDs 3:6:9 degrees):
the Mahalanobis distance of each result from its prediction, and how far each result is
from satisfying the KKT condition (the share of ``Sigma^-1 (theta - theta~)`` outside the
row space of ``J``). See :doc:`/explanation/method`.
"""

import matplotlib.pyplot as plt
import numpy as np

import rectipose
from rectipose import covariance
from rectipose.experiment import reference_posture

arm = rectipose.models.seated_reach()
true = reference_posture(arm)
sd = np.deg2rad([3, 3, 6, 6, 6, 6, 9])
cov = covariance.diagonal(sd)
rng = np.random.default_rng(0)
theta = true.theta + sd * rng.standard_normal((1000, arm.dof))

paper = rectipose.rectify(arm, theta, true.target, cov, method="paper", backend="numpy")
exact = rectipose.rectify(arm, theta, true.target, cov, method="exact", backend="numpy")
ok = (paper.status == "ok") & (exact.status == "ok")


def kkt_share(res):
    """|part of Sigma^-1 (theta - theta~) outside the row space of J| / |Sigma^-1 (theta - theta~)|."""
    g = np.linalg.solve(cov, (res.theta - res.prediction)[..., None])[..., 0]
    jac = arm.jacobian(res.theta)  # (n, 3, 7)
    coef = np.linalg.solve(jac @ np.swapaxes(jac, -1, -2), (jac @ g[..., None]))
    off = g - (np.swapaxes(jac, -1, -2) @ coef)[..., 0]
    return np.linalg.norm(off, axis=-1) / np.linalg.norm(g, axis=-1)


gap = paper.distance[ok] - exact.distance[ok]
print(f"{ok.sum()} of {len(theta)} predictions solved by both")
print(
    f"iterations: paper median {np.median(paper.iterations[ok]):.0f}, "
    f"exact median {np.median(exact.iterations[ok]):.0f}"
)
print(
    f"Mahalanobis distance, paper minus exact: median {np.median(gap):.2e}, "
    f"max {gap.max():.2e}, min {gap.min():.1e}"
)
print(
    f"KKT share off the row space: paper median {np.median(kkt_share(paper)[ok]):.1e}, "
    f"exact max {kkt_share(exact)[ok].max():.1e}"
)
diff = np.rad2deg(np.abs(paper.theta - exact.theta)[ok]).max(axis=-1)
print(f"largest angle difference per posture: median {np.median(diff):.3f} deg, max {diff.max():.2f} deg")

# %%
# The exact posture is never less likely than the paper's (the gap is never negative
# beyond round-off); the two usually differ by a fraction of a degree.

fig, axes = plt.subplots(1, 2, figsize=(10, 4))
axes[0].hist(np.log10(np.maximum(gap, 1e-16)), bins=40, color="C0")
axes[0].set_xlabel("log10(distance of paper result - distance of exact result)")
axes[0].set_ylabel("predictions")
axes[1].hist(diff, bins=40, color="C2")
axes[1].set_xlabel("largest angle difference, paper vs exact (deg)")
fig.tight_layout()
plt.show()
