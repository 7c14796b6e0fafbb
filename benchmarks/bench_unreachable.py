"""Cost of out-of-reach rows: the closest approach of a batch of unreachable targets.

Seated reach (seven angles, 3-D hand target, SDs 1:2:3 degrees), predictions a
few degrees off true postures, targets pushed beyond the sum of the segment
lengths (no posture reaches them; without limits the answer is "out of reach",
with the model's limits "infeasible within limits"). Public API only; one
warm-up call, then the median of ``--repeats`` calls; wall-clock and process
CPU time (the machine may be shared: CPU time travels better) per row.

    python benchmarks/bench_unreachable.py                 # 20,000 rows
    python benchmarks/bench_unreachable.py --rows 2000 --json out.json
    python benchmarks/bench_unreachable.py --tree --tree-rows 1000   # also the trees

With ``--tree``: trees with a floating pelvis (slides: no certificate of
reach exists, so the method runs before the closest approach), NumPy
reference path (``backend="numpy"``): one out-of-reach posture per call on
``rectipose.models.whole_body`` (right hand 3 m away, left heel held) and on
``_humanoid56.py``'s 56-coordinate body (its ``problem()``, the right hand
pushed 3 m away), and a batch of ``--tree-rows`` postures of the latter with
10% out of reach, beside the same batch all reachable (the difference is the cost of
the out-of-reach rows).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from functools import partial
from pathlib import Path

import numpy as np

import rectipose
from rectipose import covariance, models

REACH = models.seated_reach()
SD_DEG = np.array([1, 1, 2, 2, 2, 3, 3], dtype=float)
COV = covariance.diagonal(SD_DEG, degrees=True)
TRUE = np.deg2rad([-15.0, 2.0, 10.0, 45.0, 10.0, 30.0, 70.0])


def unreachable(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Predictions (n, 7) and targets (n, 3) 1.05-2 times the linkage's size from the root."""
    rng = np.random.default_rng(seed)
    true = TRUE + rng.normal(size=(n, 7)) * 0.1
    pred = true + np.deg2rad(SD_DEG) * rng.standard_normal((n, 7))
    hand = REACH.forward(true)[:, -1]
    direction = hand / np.linalg.norm(hand, axis=1, keepdims=True)
    return pred, direction * REACH.scale * rng.uniform(1.05, 2.0, size=(n, 1))


def measure(method: str, limits: bool, pred: np.ndarray, target: np.ndarray, repeats: int) -> dict:
    """Median wall and CPU microseconds per row of one batched call (after a warm-up)."""

    def call():
        return rectipose.rectify(REACH, pred, target, COV, method=method, limits=limits or None)

    call()
    walls, cpus = [], []
    for _ in range(repeats):
        w, c = time.perf_counter(), time.process_time()
        res = call()
        walls.append(time.perf_counter() - w)
        cpus.append(time.process_time() - c)
    n = pred.shape[0]
    status, counts = np.unique(res.status, return_counts=True)
    return {
        "method": method,
        "limits": limits,
        "rows": n,
        "wall_us_per_row": 1e6 * statistics.median(walls) / n,
        "cpu_us_per_row": 1e6 * statistics.median(cpus) / n,
        "median_miss_mm": float(np.median(res.residual)),
        "status": dict(zip(status.tolist(), counts.tolist())),
    }


def _timed(call) -> tuple[float, float, object]:
    w, c = time.perf_counter(), time.process_time()
    res = call()
    return time.perf_counter() - w, time.process_time() - c, res


def tree_cases(n_batch: int) -> list[dict]:
    """Out-of-reach rows on trees with a floating pelvis (NumPy path): single calls and a batch."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import _humanoid56 as humanoid

    rows = []
    body = models.whole_body()
    h56 = humanoid.humanoid56()
    cov56 = humanoid.cov_diagonal(h56)
    pred56, tgt56 = humanoid.problem(h56, cov56, max(n_batch, 1))
    far = np.array([3000.0, 0.0, 0.0])
    cases = [
        (
            "whole_body",
            body,
            np.zeros(body.dof),
            {"right_hand": far, "left_heel": [-65.0, -932.0, -88.0]},
            None,
        ),
        ("humanoid56", h56, pred56[0], {**{k: v[0] for k, v in tgt56.items()}, "right_hand": far}, cov56),
    ]
    for name, linkage, pred, target, cov in cases:
        for method in ("paper", "exact"):
            call = partial(rectipose.rectify, linkage, pred, target, cov, method=method, backend="numpy")
            wall, cpu, res = _timed(call)
            rows.append(
                {
                    "case": f"{name} single",
                    "method": method,
                    "rows": 1,
                    "wall_ms": 1e3 * wall,
                    "cpu_ms": 1e3 * cpu,
                    "status": str(res.status),
                    "iterations": int(res.iterations),
                    "residual_mm": float(res.residual),
                }
            )
            print(rows[-1], flush=True)
    if n_batch:
        out = np.arange(n_batch) % 10 == 0
        for share, mask in (("10%", out), ("0%", np.zeros(n_batch, dtype=bool))):
            tgt = {k: v.copy() for k, v in tgt56.items()}
            tgt["right_hand"][mask] = far
            for method in ("paper", "exact"):
                call = partial(rectipose.rectify, h56, pred56, tgt, cov56, method=method, backend="numpy")
                wall, cpu, res = _timed(call)
                status, counts = np.unique(res.status, return_counts=True)
                rows.append(
                    {
                        "case": f"humanoid56 batch, {share} out of reach",
                        "method": method,
                        "rows": n_batch,
                        "wall_ms": 1e3 * wall,
                        "cpu_ms": 1e3 * cpu,
                        "status": dict(zip(status.tolist(), counts.tolist())),
                    }
                )
                print(rows[-1], flush=True)
    return rows


def main(argv: list[str] | None = None) -> int:
    """Run every case and print (optionally save) the results."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=20_000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", help="write the results to this JSON file")
    parser.add_argument("--tree", action="store_true", help="also the trees (NumPy path)")
    parser.add_argument("--tree-rows", type=int, default=1000, help="batch size of the tree case")
    args = parser.parse_args(argv)
    pred, target = unreachable(args.rows)
    rows = []
    for method in ("paper", "exact"):
        for limits in (False, True):
            row = measure(method, limits, pred, target, args.repeats)
            rows.append(row)
            print(
                f"{method:5s} limits={limits!s:5s} {row['wall_us_per_row']:9.1f} us/row wall "
                f"{row['cpu_us_per_row']:9.1f} us/row cpu  median miss {row['median_miss_mm']:.6f} mm  "
                f"{row['status']}",
                flush=True,
            )
    if args.tree:
        rows += tree_cases(args.tree_rows)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
