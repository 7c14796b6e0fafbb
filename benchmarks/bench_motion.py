"""Benchmark: rectified motions per second, structured vs a dense stacked solve vs frame by frame.

Two 100-frame motions, predicted as smooth trajectories whose errors are draws of the prior
(a squared-exponential time kernel on normalised time, scale 0.25, times a per-frame
covariance), with targets at the end frame (and the start frame) taken from the true motion:

- the seated reach (7 angles): the hand's target;
- the whole body (``rectipose.models.whole_body()``, 43 coordinates with the floating
  pelvis): the right hand reaching forward, and both heels on their floor positions.

Measured, with the public API only (a warm-up call first; medians of repeats):

- ``rectify_motion`` paper / exact: the structured solver (the reduced problem on the
  constrained frames, then the propagation to every frame); ``_with_points`` adds the
  forward kinematics of every frame (``result.points``, computed on first access);
- the dense reference, ``dense_numpy_paper`` / ``_exact``: plain NumPy on the stacked
  ``n_frames * dof`` vector with the full covariance ``Sigma = K (x) Sigma_angles``, the
  stacked forward kinematics and their analytic Jacobian (no validation, no batching
  machinery: what a user would write), one motion at a time until the step is below 1e-12
  rad. Paper: the published iteration ``x <- x + Sigma J^T (J Sigma J^T)^-1 (t - f(x))``
  from ``x = p``. Exact: the Lagrange-Newton iteration anchored at the prediction,
  ``x <- p + Sigma J^T (J Sigma J^T)^-1 (t - f(x) + J (x - p))``, whose fixed point meets
  the target with ``x - p`` in the range of ``Sigma J^T``: the first-order conditions of
  the constrained minimiser (the exact method's answer where it converges);
- ``dense_rectify_function_paper`` / ``_exact``: the package's generic solver
  (``rectify_function``) on the same stacked problem (slower than the plain loop: it
  validates and factors the full covariance, and its exact method solves a KKT system of
  ``n_frames * dof`` unknowns). For every dense row the largest difference of the angles
  (radians) from the structured solver, and of all coordinates relative to the largest
  correction, are reported;
- frame-by-frame ``rectify`` of the constrained frames only (the others left as predicted:
  not the same answer, the speed of the per-posture problem itself).

The ``rectify_function`` dense solves are slow: on 2 shared cores the seated reach's dense
exact solve takes about 7 s per motion and the whole body's dense paper iteration about
3 minutes for one motion (a 4,300 x 4,300 covariance); the whole body's dense exact solve
(a KKT system of 4,300 unknowns per motion and iteration) runs only with
``--dense-whole-body-exact``. ``--quick``: fewer motions and repeats. ``--json PATH``
writes everything.

    python benchmarks/bench_motion.py [--quick] [--json results.json] [--dense-whole-body-exact]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time

import numpy as np

import rectipose
from rectipose import covariance, models

N_FRAMES = 100
SCALE = 0.25
NUGGET = 1e-8  # keeps the dense 100-frame kernel numerically PSD; the same prior for every solver


def timed(fun, repeats: int) -> tuple[float, object]:
    """Median wall time of ``fun()`` over ``repeats`` calls (after one warm-up call), and its last result."""
    out = fun()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fun()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def seated_case(n: int, seed: int = 0):
    """Predicted reaches (n, 100, 7), targets per constrained frame, per-frame covariance."""
    link = models.seated_reach()
    rng = np.random.default_rng(seed)
    sd = np.deg2rad([1, 1, 2, 2, 2, 3, 3.0])
    start = np.deg2rad([-15.0, 2.0, 10.0, 20.0, 10.0, 30.0, 40.0]) + rng.normal(0, 0.05, (n, 1, 7))
    end = np.deg2rad([-10.0, 5.0, 30.0, 60.0, 20.0, 50.0, 70.0]) + rng.normal(0, 0.1, (n, 1, 7))
    return link, start, end, np.diag(sd**2), {"hand": None}


def whole_body_case(n: int, seed: int = 0):
    """A standing forward reach of the right hand; the heels stay on the floor."""
    link = models.whole_body()
    rng = np.random.default_rng(seed)
    names = list(link.coordinate_names)
    start = np.zeros(link.dof)
    end = np.zeros(link.dof)
    for name, deg in {
        "right_shoulder_flexion": 70.0,
        "right_elbow_flexion": 40.0,
        "lumbar_flexion": 15.0,
        "thoracic_flexion": 5.0,
        "right_hip_flexion": 10.0,
        "left_hip_flexion": 10.0,
        "right_ankle_dorsiflexion": 10.0,
        "left_ankle_dorsiflexion": 10.0,
    }.items():
        end[names.index(name)] = np.deg2rad(deg)
    start[names.index("right_elbow_flexion")] = np.deg2rad(10.0)
    sd = np.where(link.is_slide, 10.0, np.deg2rad(3.0))  # slides mm, angles radians
    start = start + rng.normal(0, 0.3, (n, 1, link.dof)) * sd
    end = end + rng.normal(0, 0.3, (n, 1, link.dof)) * sd
    return link, start, end, np.diag(sd**2), {"right_hand": None, "right_heel": None, "left_heel": None}


def motions(case, n: int, frames: list[int], seed: int = 0):
    """True and predicted motions and targets ``{frame: {point: (n, 3)}}``."""
    link, start, end, sa, points = case(n, seed)
    s = np.linspace(0, 1, N_FRAMES)[:, None]
    true = start + (end - start) * (10 * s**3 - 15 * s**4 + 6 * s**5)  # minimum jerk
    k = covariance.time_kernel(s[:, 0], SCALE, nugget=NUGGET)
    rng = np.random.default_rng(seed + 1)
    lk = np.linalg.cholesky(k + 1e-9 * np.eye(N_FRAMES))
    err = lk @ rng.standard_normal((n, N_FRAMES, link.dof)) @ np.linalg.cholesky(sa).T
    pred = true + err
    pts = link.forward(true[:, frames])  # (n, |F|, n_points, 3)
    targets = {f: {p: pts[:, i, link.point_index(p)] for p in points} for i, f in enumerate(frames)}
    return link, pred, targets, sa, k


def stacked(link, frames: list[int], points: list[str]):
    """Stacked forward kinematics of the constrained points and its analytic Jacobian."""
    dof = link.dof
    idx = [link.point_index(p) for p in points]

    def fun(x):
        th = x.reshape(x.shape[0], N_FRAMES, dof)[:, frames]
        return link.forward(th)[..., idx, :].reshape(x.shape[0], -1)

    def jac(x):
        n = x.shape[0]
        th = x.reshape(n, N_FRAMES, dof)[:, frames]
        out = np.zeros((n, len(frames), len(idx), 3, N_FRAMES, dof))
        for j, p in enumerate(points):
            jj = link.jacobian(th, p)  # (n, |F|, 3, dof)
            for i, f in enumerate(frames):
                out[:, i, j, :, f] = jj[:, i]
        return out.reshape(n, len(frames) * len(idx) * 3, N_FRAMES * dof)

    return fun, jac


def dense_numpy(
    fun, jac, full: np.ndarray, x0: np.ndarray, tgt: np.ndarray, method: str, max_iter: int = 100
):
    """The paper's iteration (or the anchored exact one) on the stacked problem in plain NumPy.

    ``x0 (n, N)`` predictions (the prior means), ``tgt (n, m)`` stacked targets; one motion
    at a time; returns the solutions ``(n, N)`` and whether each converged (step below 1e-12).
    """
    out, done = np.empty_like(x0), np.zeros(len(x0), dtype=bool)
    for i, (p, t) in enumerate(zip(x0, tgt)):
        x = p.copy()
        for _ in range(max_iter):
            J, f = jac(x[None])[0], fun(x[None])[0]
            SJ = full @ J.T
            if method == "paper":
                x_new = x + SJ @ np.linalg.solve(J @ SJ, t - f)
            else:
                x_new = p + SJ @ np.linalg.solve(J @ SJ, t - f + J @ (x - p))
            step = np.abs(x_new - x).max()
            x = x_new
            if step < 1e-12:
                done[i] = True
                break
        out[i] = x
    return out, done


def bench_case(name, case, frames, n_struct, n_dense, dense_exact, repeats):
    link, pred, targets, sa, k = motions(case, n_struct, frames)
    out: dict = {"model": name, "frames": frames, "n_frames": N_FRAMES, "dof": link.dof}
    res = {}
    for method in ("paper", "exact"):

        def run(m=method, points=False):
            r = rectipose.rectify_motion(link, pred, targets, sa, time_cov=k, method=m)
            if points:
                r.points  # noqa: B018  (the forward kinematics of every frame, computed on access)
            return r

        for suffix, points in (("", False), ("_with_points", True)):
            t, r = timed(lambda run=run, points=points: run(points=points), repeats)
            res[method] = r
            out[f"structured_{method}{suffix}"] = {
                "motions": n_struct,
                "seconds": t,
                "motions_per_s": n_struct / t,
                "solved": int(r.converged.sum()),
            }
    # frame by frame: the constrained frames only, one batch of n * |F| postures
    th = pred[:, frames]
    tg = {p: np.stack([targets[f][p] for f in frames], axis=1) for p in targets[frames[0]]}
    for method in ("paper", "exact"):
        t, r = timed(lambda m=method: rectipose.rectify(link, th, tg, sa, method=m), repeats)
        out[f"frame_by_frame_{method}"] = {
            "motions": n_struct,
            "seconds": t,
            "motions_per_s": n_struct / t,
            "solved": int(r.converged.all(axis=1).sum()),
        }
    # dense stacked problem: the posture solvers on n_frames * dof coordinates
    fun, jac = stacked(link, frames, list(targets[frames[0]]))
    full = np.kron(k, sa)
    x0 = pred[:n_dense].reshape(n_dense, -1)
    tgt = np.concatenate(
        [np.concatenate([targets[f][p][:n_dense] for p in targets[f]], axis=1) for f in frames], axis=1
    )

    def compare(theta, method):
        delta = theta.reshape(n_dense, N_FRAMES, -1) - res[method].theta[:n_dense]
        size = np.abs(res[method].theta[:n_dense] - pred[:n_dense])
        angles = ~link.is_slide
        diff = float(np.max(np.abs(delta[..., angles])))
        return diff, float(np.max(np.abs(delta)) / np.max(size))

    # the dense reference: plain NumPy (median of repeats)
    for method in ("paper", "exact"):
        t, (x, done) = timed(lambda m=method: dense_numpy(fun, jac, full, x0, tgt, m), repeats)
        diff, rel = compare(x, method)
        out[f"dense_numpy_{method}"] = {
            "motions": n_dense,
            "seconds": t,
            "motions_per_s": n_dense / t,
            "solved": int(done.sum()),
            "max_abs_diff_from_structured": diff,
            "max_diff_relative_to_correction": rel,
        }
    for method in ("paper", "exact") if dense_exact else ("paper",):
        t0 = time.perf_counter()
        r = rectipose.rectify_function(fun, x0, tgt, full, jac=jac, method=method)
        t = time.perf_counter() - t0
        diff, rel = compare(r.theta, method)
        out[f"dense_rectify_function_{method}"] = {
            "motions": n_dense,
            "seconds": t,
            "motions_per_s": n_dense / t,
            "solved": int(r.converged.sum()),
            "max_abs_diff_from_structured": diff,
            "max_diff_relative_to_correction": rel,
        }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--json", metavar="PATH")
    parser.add_argument("--dense-whole-body-exact", action="store_true", help="also the slowest dense solve")
    args = parser.parse_args()
    quick = args.quick
    repeats = 3 if quick else 5
    rows = []
    for name, case, n_struct, n_dense in (
        ("seated_reach", seated_case, 200 if quick else 2000, 2 if quick else 10),
        ("whole_body", whole_body_case, 20 if quick else 200, 1),
    ):
        for frames in ([N_FRAMES - 1], [0, N_FRAMES - 1]):
            dense_exact = name == "seated_reach" or args.dense_whole_body_exact
            row = bench_case(name, case, frames, n_struct, n_dense, dense_exact, repeats)
            rows.append(row)
            print(f"{name}, constrained frames {frames}:")
            for key, val in row.items():
                if isinstance(val, dict):
                    extra = (
                        f", max |diff| {val['max_abs_diff_from_structured']:.2g} rad, "
                        f"{val['max_diff_relative_to_correction']:.2g} of the correction"
                        if "max_abs_diff_from_structured" in val
                        else ""
                    )
                    print(
                        f"  {key:32s} {val['motions_per_s']:12.3g} motions/s, "
                        f"{val['seconds'] / val['motions']:9.3g} s/motion "
                        f"({val['motions']} motions, {val['solved']} solved{extra})"
                    )
    if args.json:
        meta = {
            "machine": platform.platform(),
            "processor": platform.processor(),
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "numpy": np.__version__,
            "rectipose": rectipose.__version__,
            "quick": quick,
            "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS"),
            "load_average_at_end": os.getloadavg(),
            "n_frames": N_FRAMES,
            "kernel": f"squared_exponential, scale {SCALE} (normalised time), nugget {NUGGET}",
        }
        with open(args.json, "w") as fh:
            json.dump({"meta": meta, "rows": rows}, fh, indent=2)


if __name__ == "__main__":
    main()
