"""Benchmark: rectify many postures per second, and one posture in microseconds.

The seven-angle seated-reach problem of the paper: a 3-D hand target, a
diagonal covariance (SDs 1:2:3 degrees), predictions a few degrees off true
postures whose hand positions are the targets. Measured, with the public API
only (warm-up first, several repeats, medians):

- ``rectify`` paper and exact, batched (1,000,000 postures) and one posture per call;
- the same batches with fresh result memory every time (``rectipose.release_memory()``
  first: the memory of the previous batch's results is not reused);
- the same batches on the generic kernel (``RECTIPOSE_SPECIALISE=0``: no kernel generated
  for the linkage);
- the NumPy reference path of ``rectify`` (``backend="numpy"``);
- a straightforward batched NumPy implementation of the paper iteration (the
  baseline, written here: three updates with ``linkage.jacobian``/``forward``);
- scipy's SLSQP, one posture at a time, on a small subset.

Ratios are postures per second relative to the baseline measured in the same
run. ``--json PATH`` writes everything, ``--quick`` makes a smoke run.

    python benchmarks/bench_rectify.py [--quick] [--json results.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc

import numpy as np

import rectipose
from rectipose import covariance, models

REACH = models.seated_reach()
SD_DEG = np.array([1, 1, 2, 2, 2, 3, 3], dtype=float)
COV = covariance.diagonal(SD_DEG, degrees=True)
TRUE = np.deg2rad([-15.0, 2.0, 10.0, 45.0, 10.0, 30.0, 70.0])


def problem(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Predictions (n, 7) a few degrees off true postures, and the true hand positions (n, 3).

    Both C-contiguous, as read from a file (a strided view would add a copy to every call).
    """
    rng = np.random.default_rng(seed)
    true = TRUE + rng.normal(size=(n, 7)) * 0.1
    pred = true + np.deg2rad(SD_DEG) * rng.standard_normal((n, 7))
    return pred, np.ascontiguousarray(REACH.forward(true)[:, -1])


def hand_and_jacobian(linkage, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """End point (n, 3) and its Jacobian (n, 3, dof), vectorised over postures (arrays of shape (3, 3, n))."""
    n = theta.shape[0]
    c, s = np.cos(theta).T, np.sin(theta).T
    rot = np.broadcast_to(np.eye(3)[:, :, None], (3, 3, n))
    point = np.zeros((3, n))
    joints, axes = [], []
    k = 0
    for i, seg in enumerate(linkage.segments):
        rot = np.einsum("ikn,kj->ijn", rot, seg.offset)
        for a in seg._axes:
            axes.append(np.einsum("ikn,k->in", rot, a))
            joints.append(point)
            cross = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
            step = (
                c[k] * np.eye(3)[:, :, None]
                + s[k] * cross[:, :, None]
                + (1.0 - c[k]) * np.outer(a, a)[:, :, None]
            )
            rot = np.einsum("ikn,kjn->ijn", rot, step)
            k += 1
        point = point + linkage.lengths[i] * np.einsum("ikn,k->in", rot, seg.direction)
    jac = np.stack([np.cross(w, point - p, axis=0) for w, p in zip(axes, joints)], axis=-1)
    return point.T, np.moveaxis(jac, 1, 0)


def numpy_paper(
    linkage, theta: np.ndarray, target: np.ndarray, cov: np.ndarray, n_iter: int = 3
) -> np.ndarray:
    """The baseline: the paper's update, batched with NumPy, a fixed number of times."""
    th = np.array(theta, dtype=float)
    for _ in range(n_iter):
        hand, jac = hand_and_jacobian(linkage, th)
        js = jac @ cov
        gram = js @ np.swapaxes(jac, 1, 2)
        step = np.linalg.solve(gram, (target - hand)[..., None])[..., 0]
        th += np.einsum("nij,ni->nj", js, step)
    return th


def slsqp_one(linkage, pred: np.ndarray, target: np.ndarray, inv: np.ndarray) -> np.ndarray:
    from scipy.optimize import minimize

    sol = minimize(
        lambda t: (t - pred) @ inv @ (t - pred),
        pred,
        jac=lambda t: 2.0 * inv @ (t - pred),
        method="SLSQP",
        constraints={
            "type": "eq",
            "fun": lambda t: linkage.forward(t)[-1] - target,
            "jac": lambda t: linkage.jacobian(t),
        },
        options={"ftol": 1e-12, "maxiter": 200},
    )
    return sol.x


def timed(fn, repeats: int) -> list[float]:
    out = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        out.append(time.perf_counter() - start)
    return out


def batched(name: str, fn, n: int, repeats: int, times: list[float] | None = None) -> dict:
    if times is None:
        fn()  # warm-up (compilation or cache load happens here, not in the timings)
        times = timed(fn, repeats)
    med = statistics.median(times)
    return {
        "name": name,
        "kind": "batched",
        "postures": n,
        "repeats": repeats,
        "median_s": med,
        "postures_per_s": n / med,
        "us_per_posture": 1e6 * med / n,
        "times_s": times,
    }


def paired(names: tuple[str, str], fns: tuple, n: int, repeats: int) -> list[dict]:
    """Two batched measurements taken in turns (a slow phase of the machine hits both alike)."""
    for fn in fns:
        fn()
    times: tuple[list[float], list[float]] = ([], [])
    for _ in range(repeats):
        for fn, out in zip(fns, times):
            out += timed(fn, 1)
    return [batched(name, fn, n, repeats, t) for name, fn, t in zip(names, fns, times)]


def single(name: str, call, pred: np.ndarray, target: np.ndarray, repeats: int) -> dict:
    """One posture per call: median over repeats of the mean call time over the postures."""
    call(pred[0], target[0])  # warm-up

    def loop() -> None:
        for i in range(len(pred)):
            call(pred[i], target[i])

    times = [t / len(pred) for t in timed(loop, repeats)]
    med = statistics.median(times)
    return {
        "name": name,
        "kind": "single",
        "postures": len(pred),
        "repeats": repeats,
        "median_s": med,
        "postures_per_s": 1.0 / med,
        "us_per_posture": 1e6 * med,
        "times_s": times,
    }


def single_median(name: str, call, pred: np.ndarray, target: np.ndarray) -> dict:
    """One posture per call: the median over all calls (robust to scheduling noise)."""
    call(pred[0], target[0])
    times = []
    for i in range(len(pred)):
        start = time.perf_counter()
        call(pred[i], target[i])
        times.append(time.perf_counter() - start)
    med = statistics.median(times)
    return {
        "name": name,
        "kind": "single",
        "postures": len(pred),
        "repeats": 1,
        "median_s": med,
        "postures_per_s": 1.0 / med,
        "us_per_posture": 1e6 * med,
    }


def peak_memory(method: str, n: int) -> dict:
    """Peak traced allocation of one batched call relative to its input and output arrays."""
    pred, target = problem(n, seed=3)
    rectipose.release_memory()  # memory kept from earlier batches would not be traced
    tracemalloc.start()
    tracemalloc.reset_peak()
    base = tracemalloc.get_traced_memory()[0]
    res = rectipose.rectify(REACH, pred, target, COV, method=method)
    peak = tracemalloc.get_traced_memory()[1] - base
    tracemalloc.stop()
    inputs = pred.nbytes + target.nbytes
    outputs = sum(
        np.asarray(getattr(res, f)).nbytes
        for f in ("theta", "points", "converged", "iterations", "residual", "distance", "status")
    )
    return {
        "method": method,
        "postures": n,
        "peak_bytes": peak,
        "input_bytes": inputs,
        "output_bytes": outputs,
        "peak_over_inputs_outputs": peak / (inputs + outputs),
    }


def first_call() -> dict:
    """A fresh interpreter: import, one posture per method, then a batch (cache loads included)."""
    code = (
        "import time; t0 = time.perf_counter(); import numpy as np, rectipose; t1 = time.perf_counter(); "
        "arm = rectipose.models.seated_reach(); th = np.deg2rad([-15, 2, 10, 45, 10, 30, 70]); "
        "tg = arm.forward(th + 0.02)[-1]; t2 = time.perf_counter(); "
        "rectipose.rectify(arm, th, tg, method='paper'); t3 = time.perf_counter(); "
        "rectipose.rectify(arm, th, tg, method='exact'); t4 = time.perf_counter(); "
        "cov = np.diag(np.deg2rad([1, 1, 2, 2, 2, 3, 3]) ** 2); "
        "big = np.repeat(th[None], 200_000, axis=0) + 0.01; "
        "res = rectipose.rectify(arm, big, tg, cov); t5 = time.perf_counter(); "
        "print(t1 - t0, t3 - t2, t4 - t3, t5 - t4, res._extra['kernel'])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    *times, kernel = out.stdout.split()
    imp, paper, exact, batch = (float(v) for v in times)
    return {
        "import_s": imp,
        "first_paper_call_s": paper,
        "first_exact_call_s": exact,
        "first_batch_of_200000_s": batch,
        "first_batch_kernel": kernel,
    }


def cold_compile() -> dict:
    """A fresh interpreter with an empty kernel cache: ``rectipose.precompile`` for each method."""
    code = (
        "import time, numpy as np, rectipose; arm = rectipose.models.seated_reach(); "
        "cov = np.diag(np.deg2rad([1, 1, 2, 2, 2, 3, 3]) ** 2); t0 = time.perf_counter(); "
        "rectipose.precompile(arm, np.zeros(3), cov, method='paper'); t1 = time.perf_counter(); "
        "rectipose.precompile(arm, np.zeros(3), cov, method='exact'); t2 = time.perf_counter(); "
        "print(t1 - t0, t2 - t1)"
    )
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, RECTIPOSE_CACHE_DIR=tmp)
        cmd = [sys.executable, "-c", code]
        out = subprocess.run(cmd, capture_output=True, text=True, check=True, env=env)
    paper, exact = (float(v) for v in out.stdout.split())
    return {"generated_paper_kernel_s": paper, "generated_exact_kernel_s": exact}


def machine() -> dict:
    cpu = platform.processor()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        import numba

        numba_version = numba.__version__
    except ImportError:
        numba_version = None
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:
        cores = os.cpu_count()
    return {
        "cpu": cpu,
        "cores": cores,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": numba_version,
        "rectipose": rectipose.__version__,
        "platform": platform.platform(),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="small sizes and few repeats (smoke run)")
    parser.add_argument("--json", metavar="PATH", help="write the results as JSON")
    parser.add_argument(
        "--repeats", type=int, default=None, help="repeats per measurement (default 5, quick 2)"
    )
    args = parser.parse_args(argv)
    quick = args.quick
    repeats = args.repeats or (2 if quick else 5)
    n_batch = 20_000 if quick else 1_000_000
    n_numpy = 20_000 if quick else 200_000
    n_single = 200 if quick else 3_000
    n_slsqp = 10 if quick else 100

    pred, target = problem(n_batch)
    rows = []
    print(f"seated reach, 7 angles, 3-D hand target, diagonal covariance; {machine()['cpu']}", flush=True)
    base = batched(
        "baseline: batched NumPy paper iteration, 3 updates",
        lambda: numpy_paper(REACH, pred[:n_numpy], target[:n_numpy], COV),
        n_numpy,
        max(2, repeats // 2),
    )
    rows.append(base)
    later = []
    for method in ("paper", "exact"):
        # the kernels generated for the seated reach: compiled once per machine, loaded here
        rectipose.precompile(REACH, target, COV, method=method)

        def fresh(m=method):
            rectipose.release_memory()  # as if each batch were the process's first of its size
            return rectipose.rectify(REACH, pred, target, COV, method=m)

        reused, first = paired(
            (f"rectify {method}, batched", f"rectify {method}, batched, fresh result memory"),
            (lambda m=method: rectipose.rectify(REACH, pred, target, COV, method=m), fresh),
            n_batch,
            repeats,
        )
        rows.append(reused)
        later.append(first)
    rows += later
    os.environ["RECTIPOSE_SPECIALISE"] = "0"
    for method in ("paper", "exact"):
        rows.append(
            batched(
                f"rectify {method}, batched, generic kernel",
                lambda m=method: rectipose.rectify(REACH, pred, target, COV, method=m),
                n_batch,
                max(2, repeats // 2),
            )
        )
    del os.environ["RECTIPOSE_SPECIALISE"]
    for method in ("paper", "exact"):
        rows.append(
            batched(
                f"rectify {method}, batched, backend='numpy'",
                lambda m=method: rectipose.rectify(
                    REACH, pred[:n_numpy], target[:n_numpy], COV, method=m, backend="numpy"
                ),
                n_numpy,
                max(2, repeats // 2),
            )
        )
    few, few_t = pred[:n_single], target[:n_single]
    for method in ("paper", "exact"):
        rows.append(
            single_median(
                f"rectify {method}, one posture per call",
                lambda p, t, m=method: rectipose.rectify(REACH, p, t, COV, method=m),
                few,
                few_t,
            )
        )
    for method in ("paper", "exact"):
        rows.append(
            single_median(
                f"rectify {method}, one posture per call, backend='numpy'",
                lambda p, t, m=method: rectipose.rectify(REACH, p, t, COV, method=m, backend="numpy"),
                few[: max(20, n_single // 10)],
                few_t[: max(20, n_single // 10)],
            )
        )
    inv = np.linalg.inv(COV)
    rows.append(
        single(
            "scipy SLSQP, one posture per call",
            lambda p, t: slsqp_one(REACH, p, t, inv),
            pred[:n_slsqp],
            target[:n_slsqp],
            max(1, repeats // 2),
        )
    )
    for row in rows:
        row["ratio_to_baseline"] = row["postures_per_s"] / base["postures_per_s"]

    width = max(len(r["name"]) for r in rows)
    print(f"\n{'measurement':<{width}}  {'x baseline':>10}  {'postures/s':>12}  {'us/posture':>11}")
    for r in rows:
        print(
            f"{r['name']:<{width}}  {r['ratio_to_baseline']:>10.3g}  {r['postures_per_s']:>12.4g}  "
            f"{r['us_per_posture']:>11.4g}"
        )

    memory = [peak_memory(m, n_batch) for m in ("paper", "exact")]
    for mem in memory:
        print(
            f"peak memory, {mem['method']} on {mem['postures']:,} postures: "
            f"{mem['peak_over_inputs_outputs']:.2f} x (inputs + outputs) "
            f"= {mem['peak_bytes'] / 2**20:.0f} MiB"
        )
    first = first_call()
    print(
        f"fresh process: import {first['import_s']:.2f} s, "
        f"first paper call {first['first_paper_call_s']:.2f} s, "
        f"first exact call {first['first_exact_call_s']:.2f} s, "
        f"first batch of 200,000 {first['first_batch_of_200000_s']:.2f} s "
        f"({first['first_batch_kernel']} kernel)"
    )
    cold = None if quick else cold_compile()
    if cold:
        print(
            f"empty kernel cache: generated paper kernel {cold['generated_paper_kernel_s']:.1f} s, "
            f"exact {cold['generated_exact_kernel_s']:.1f} s (once per machine)"
        )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(
                {
                    "machine": machine(),
                    "quick": quick,
                    "results": rows,
                    "memory": memory,
                    "first_call": first,
                    "cold_compile": cold,
                },
                fh,
                indent=2,
            )
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
