"""Benchmark: rectify a 56-coordinate whole-body tree beside mink and SLSQP, and the seated reach, in one run.

The tree (``_humanoid56.py``: ``rectipose.models.whole_body`` plus 13 joints,
56 coordinates, the dm_control CMU humanoid's size) with both hands and both
heels constrained (4 points x 3 = 12 rows), for a diagonal and a full
covariance; predictions a reference posture plus a draw from the prior,
targets the points of another draw. Measured, with the public API only
(warm-up first, medians):

- ``rectify`` paper and exact (``backend="auto"``: whatever serves the tree;
  the backend that ran and ``rectipose.rectify.fast.unserved(linkage)`` are
  recorded), batched and one posture per call;
- mink 1.3 (MuJoCo QP-based differential IK, ``_mink_ik.py``) on the same
  body (``_mjcf.py``: its MuJoCo kinematics are checked against rectipose's at
  setup), one solve per posture, and its answer against ``rectify``'s exact one;
- scipy's SLSQP (analytic gradients from ``linkage.jacobian``), one solve per posture;
- the seated reach of ``bench_rectify.py`` (its problem and timing helpers),
  paper and exact, batched and one posture per call: the figures the tree work
  must not regress;
- with ``--cold``: fresh interpreters with empty kernel caches
  (``NUMBA_CACHE_DIR`` and ``RECTIPOSE_CACHE_DIR`` temporary directories):
  ``rectipose.precompile`` for the tree, and the first calls without it.

Each measurement that would run long on a slow path (the NumPy reference) is
cut to a time budget: the batch is sized from a pilot call, one-posture calls
stop after the budget; the postures actually measured are reported. The goals
of issue 13 are printed as pass/fail beside the numbers.

    python benchmarks/bench_tree.py [--quick] [--cold] [--json benchmarks/results_tree_2core.json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import _humanoid56 as humanoid  # noqa: E402
import bench_rectify as seated  # noqa: E402

import rectipose  # noqa: E402
from rectipose._output import write_text  # noqa: E402
from rectipose.rectify import fast  # noqa: E402

try:  # mink and MuJoCo are optional: without them the mink rows are skipped
    import _mink_ik
    import _mjcf
    import mujoco
except ImportError:  # pragma: no cover - depends on the environment
    mujoco = None

BODY = humanoid.humanoid56()
COVS = {"diagonal": humanoid.cov_diagonal(BODY), "full": humanoid.cov_full(BODY)}
#: rectipose's default tolerance on the miss (the norm over all constraint rows), mm
TOL = 1e-10 * float(BODY.lengths.sum())
#: mink and SLSQP stop when the Mahalanobis norm of their step is below this (SD units)
STEP_TOL = 1e-8


def sub_targets(targets: dict, rows) -> dict:
    return {k: np.ascontiguousarray(v[rows]) for k, v in targets.items()}


def backend_of(res) -> dict:
    """Which path served a result: ``backend`` (``"numba"`` or ``"numpy"``) and the kernel."""
    extra = getattr(res, "_extra", None)
    if extra is None:
        return {}
    return {"backend": extra.get("backend", "numpy"), "kernel": extra.get("kernel")}


def budget_batched(name: str, fn, n_max: int, repeats: int, budget: float, pilot: int = 200) -> dict:
    """``fn(n)`` rectifies the first ``n`` postures: timed on up to ``n_max``, sized to ``budget`` s a call.

    The row records the backend that served the batch (``backend_of``).
    """
    fn(pilot)  # warm-up
    t = min(seated.timed(lambda: fn(pilot), 2)) / pilot
    n = int(min(n_max, max(pilot, budget / max(t, 1e-12))))
    n = n_max if n > 0.8 * n_max else n
    served = backend_of(fn(n))  # warm-up at the measured size (its memory pooled as in later calls)
    reps = max(1, min(repeats, int(budget / max(t * n, 1e-12))))
    row = seated.batched(name, lambda: fn(n), n, reps, times=seated.timed(lambda: fn(n), reps))
    return row | served | {"cut_to_budget": n < n_max}


def budget_single(name: str, call, args: list, budget: float) -> dict:
    """One posture per call: the median over the calls made within ``budget`` seconds (all of ``args``)."""
    served = backend_of(call(*args[0]))  # warm-up
    times = []
    stop = time.perf_counter() + budget
    for a in args:
        start = time.perf_counter()
        call(*a)
        times.append(time.perf_counter() - start)
        if start > stop:
            break
    med = statistics.median(times)
    return {
        "name": name,
        "kind": "single",
        "postures": len(times),
        "repeats": 1,
        "median_s": med,
        "postures_per_s": 1.0 / med,
        "us_per_posture": 1e6 * med,
        "cut_to_budget": len(times) < len(args),
    } | served


def whitening(cov: np.ndarray) -> np.ndarray:
    """``L^-1`` with ``cov = L L^T``: ``|L^-1 (theta - theta~)|`` is the Mahalanobis distance."""
    return np.linalg.inv(np.linalg.cholesky(cov))


# ------------------------------------------------------------------ mink


def mjcf_check(model, qidx: np.ndarray, n: int = 50, seed: int = 7) -> float:
    """Largest ``|data.xpos - linkage.forward|`` over ``n`` random postures, relative to the body's size.

    Angles uniform in +-pi, slides in +-1000 mm.
    """
    data = mujoco.MjData(model)
    bodies = [model.body(b).id for b in _mjcf.body_names(BODY)]
    rng = np.random.default_rng(seed)
    theta = rng.uniform(-np.pi, np.pi, (n, BODY.dof))
    theta[:, BODY.is_slide] *= 1000.0 / np.pi
    ref = BODY.forward(theta)
    worst = 0.0
    for th, pts in zip(theta, ref):
        data.qpos[qidx] = th
        mujoco.mj_kinematics(model, data)
        worst = max(worst, float(np.abs(data.xpos[bodies] - pts).max()))
    return worst / float(BODY.lengths.sum())


def mink_setup() -> tuple:
    model = mujoco.MjModel.from_xml_string(_mjcf.to_mjcf(BODY))
    qidx = _mjcf.qpos_index(model, BODY)
    err = mjcf_check(model, qidx)
    if not err <= 1e-9:  # (an assertion that python -O keeps)
        raise AssertionError(f"MuJoCo's kinematics of the MJCF differ from rectipose's by {err:.3g} relative")
    return model, qidx, err


def mink_rows(model, qidx, cov_name: str, pred: np.ndarray, targets: dict, exact: tuple) -> dict:
    """mink, one solve per posture: ms per solve, iterations, and its answer against rectify's exact one."""
    white = whitening(COVS[cov_name])
    white_mj = np.zeros_like(white)
    white_mj[:, qidx] = white  # columns in qpos order
    solver = _mink_ik.MinkRectifier(model, white_mj, list(humanoid.TARGET_POINTS), tol=TOL, step_tol=STEP_TOL)
    stacked = np.concatenate([targets[p] for p in humanoid.TARGET_POINTS], axis=1)
    q0 = np.zeros((len(pred), model.nq))
    q0[:, qidx] = pred
    solver.solve(q0[0], stacked[0])  # warm-up
    times, iters, misses, reached, theta = [], [], [], [], np.empty_like(pred)
    for i in range(len(pred)):
        start = time.perf_counter()
        q, it, miss = solver.solve(q0[i], stacked[i])
        times.append(time.perf_counter() - start)
        theta[i] = q[qidx]
        iters.append(it)
        misses.append(miss)
        reached.append(np.nan if solver.reached_at is None else solver.reached_at)
    return _solver_row(
        f"mink 1.3 (daqp), {cov_name}, one posture per call", times, theta, pred, stacked, exact, white
    ) | {
        "iterations_median": float(np.median(iters)),
        "iterations_max": int(np.max(iters)),
        "iterations_to_meet_targets_median": float(np.nanmedian(reached)),
        "solved": int(np.sum((np.array(misses) <= TOL) & (np.array(iters) < solver.max_iter))),
    }


def _solver_row(
    name: str, times: list, theta: np.ndarray, pred: np.ndarray, stacked: np.ndarray, exact, white: np.ndarray
) -> dict:
    """A one-posture-per-call row, its answers compared to ``exact`` (rectify's theta, distance, converged).

    ``exact`` may hold more rows than ``theta``: the first ones are compared.
    """
    med = statistics.median(times)
    dist = np.linalg.norm((theta - pred) @ white.T, axis=1)
    idx = [BODY.point_index(p) for p in humanoid.TARGET_POINTS]
    miss = np.linalg.norm(BODY.forward(theta)[:, idx].reshape(len(theta), -1) - stacked, axis=1)
    k = len(theta)
    ex_theta, ex_dist, ok = exact[0][:k], exact[1][:k], exact[2][:k]
    return {
        "name": name,
        "kind": "single",
        "postures": len(times),
        "repeats": 1,
        "median_s": med,
        "postures_per_s": 1.0 / med,
        "us_per_posture": 1e6 * med,
        "max_miss_mm": float(miss.max()),
        "agreement_with_exact": {
            "postures_compared": int(ok.sum()),
            "max_distance_difference": float(np.max(np.abs(dist - ex_dist)[ok])),
            "max_relative_distance_difference": float(np.max(np.abs(dist / ex_dist - 1)[ok])),
            "max_mahalanobis_theta_difference": float(
                np.max(np.linalg.norm((theta - ex_theta) @ white.T, axis=1)[ok])
            ),
            # > 0: the solver found a shorter distance than rectify's exact method (by this fraction)
            "max_exact_distance_excess_relative": float(np.max((ex_dist / dist - 1)[ok])),
        },
    }


# ------------------------------------------------------------------ SLSQP


def slsqp_one(pred: np.ndarray, target: np.ndarray, inv: np.ndarray) -> np.ndarray:
    """scipy SLSQP: the Mahalanobis objective, the 12 target rows as equalities, analytic gradients."""
    from scipy.optimize import minimize

    idx = [BODY.point_index(p) for p in humanoid.TARGET_POINTS]
    sol = minimize(
        lambda t: (t - pred) @ inv @ (t - pred),
        pred,
        jac=lambda t: 2.0 * inv @ (t - pred),
        method="SLSQP",
        constraints={
            "type": "eq",
            "fun": lambda t: BODY.forward(t)[idx].ravel() - target,
            "jac": lambda t: np.concatenate([BODY.jacobian(t, p) for p in humanoid.TARGET_POINTS]),
        },
        options={"ftol": 1e-12, "maxiter": 500},
    )
    return sol.x


def slsqp_rows(cov_name: str, pred: np.ndarray, targets: dict, exact: tuple, budget: float) -> dict:
    """SLSQP, one solve per posture, on the postures it gets through in ``budget`` seconds (at least one)."""
    cov = COVS[cov_name]
    inv = np.linalg.inv(cov)
    stacked = np.concatenate([targets[p] for p in humanoid.TARGET_POINTS], axis=1)
    theta, times = np.empty_like(pred), []
    stop = time.perf_counter() + budget
    for i in range(len(pred)):
        start = time.perf_counter()
        theta[i] = slsqp_one(pred[i], stacked[i], inv)
        times.append(time.perf_counter() - start)
        if start > stop:
            break
    k = len(times)
    return _solver_row(
        f"scipy SLSQP, {cov_name}, one posture per call",
        times,
        theta[:k],
        pred[:k],
        stacked[:k],
        exact,
        whitening(cov),
    )


# ------------------------------------------------------------------ cold compile


def cold(quick: bool) -> dict:
    """Fresh interpreters, empty kernel caches: precompile for the tree; the first calls without it."""
    n = 20_000 if quick else 200_000
    setup = (
        f"import sys, time; sys.path.insert(0, {str(HERE)!r}); t0 = time.perf_counter(); "
        "import numpy as np, rectipose, _humanoid56 as h; from rectipose.rectify import fast; "
        "t1 = time.perf_counter(); b = h.humanoid56(); cov = h.cov_diagonal(b); "
        f"pred, tg = h.problem(b, cov, {n}); one = {{k: v[0] for k, v in tg.items()}}; "
        "out = {'import_s': t1 - t0}\n"
    )
    pre = setup + (
        "for m in ('paper', 'exact'):\n"
        "    t = time.perf_counter(); ready = rectipose.precompile(b, one, cov, method=m)\n"
        "    out['precompile_' + m + '_s'] = time.perf_counter() - t\n"
        "    out['precompile_' + m + '_ready'] = ready\n"
        "import json; print(json.dumps(out))"
    )
    first = setup + (
        "for m in ('paper', 'exact'):\n"
        "    t = time.perf_counter(); r = rectipose.rectify(b, pred[0], one, cov, method=m)\n"
        "    out['first_single_' + m + '_s'] = time.perf_counter() - t\n"
        "    out['first_single_' + m + '_backend'] = r._extra.get('backend', 'numpy')\n"
        "    t = time.perf_counter(); r = rectipose.rectify(b, pred, tg, cov, method=m)\n"
        "    out['first_batch_' + m + '_s'] = time.perf_counter() - t\n"
        "    out['first_batch_' + m + '_backend'] = r._extra.get('backend', 'numpy')\n"
        "    out['first_batch_' + m + '_kernel'] = r._extra.get('kernel')\n"
        "t = time.perf_counter(); out['background_compiles_done'] = fast.wait_for_compiles(900.0)\n"
        "out['background_compiles_wait_s'] = time.perf_counter() - t; out['postures'] = len(pred)\n"
        "import json; print(json.dumps(out))"
    )
    result = {}
    runs = [("precompile", pre), ("first_calls", first)]
    if fast.unserved(BODY):  # a first batch on the NumPy reference would take minutes and say nothing
        result["first_calls"] = {"skipped": "the fast path does not serve the tree: " + fast.unserved(BODY)}
        runs = runs[:1]
    for label, code in runs:
        with tempfile.TemporaryDirectory() as numba_dir, tempfile.TemporaryDirectory() as cache_dir:
            env = dict(os.environ, NUMBA_CACHE_DIR=numba_dir, RECTIPOSE_CACHE_DIR=cache_dir)
            start = time.perf_counter()
            out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
            wall = time.perf_counter() - start
        if out.returncode:
            result[label] = {"error": out.stderr.strip().splitlines()[-1:], "wall_s": wall}
        else:
            result[label] = json.loads(out.stdout.strip().splitlines()[-1]) | {"wall_s": wall}
    return result


# ------------------------------------------------------------------ goals


def goals(rows: list[dict]) -> list[dict]:
    by = {r["name"]: r for r in rows}
    out = []

    def goal(what: str, value: float | None, bound: float, unit: str, at_least: bool) -> None:
        ok = None if value is None else (value >= bound if at_least else value <= bound)
        out.append(
            {"goal": what, "value": value, "bound": bound, "unit": unit, "at_least": at_least, "pass": ok}
        )

    for cov in COVS:
        mink = by.get(f"mink 1.3 (daqp), {cov}, one posture per call")
        mink_rate = mink["postures_per_s"] if mink else None
        exact_b = by[f"tree rectify exact, {cov}, batched"]["postures_per_s"]
        exact_s = by[f"tree rectify exact, {cov}, one posture per call"]["us_per_posture"]
        goal(
            f"tree exact batched, {cov}: x mink's per-posture rate",
            None if mink_rate is None else exact_b / mink_rate,
            100.0,
            "x",
            True,
        )
        goal(
            f"tree exact one posture per call, {cov}: x faster than mink",
            None if mink is None else mink["us_per_posture"] / exact_s,
            20.0,
            "x",
            True,
        )
        goal(
            f"tree paper batched, {cov}",
            by[f"tree rectify paper, {cov}, batched"]["postures_per_s"],
            1e5,
            "postures/s",
            True,
        )
    goal(
        "seated reach paper batched",
        by["seated reach rectify paper, batched"]["postures_per_s"],
        1e7,
        "postures/s",
        True,
    )
    goal(
        "seated reach exact batched",
        by["seated reach rectify exact, batched"]["postures_per_s"],
        3e6,
        "postures/s",
        True,
    )
    goal(
        "seated reach paper one posture per call",
        by["seated reach rectify paper, one posture per call"]["us_per_posture"],
        20.0,
        "us",
        False,
    )
    return out


def tree_rows(cov_name: str, size: dict, repeats: int, budget: float, mink_model, notes: dict) -> list[dict]:
    """The tree rows for one covariance: rectify batched and one per call, mink, SLSQP."""
    cov = COVS[cov_name]
    n_all = max(size["tree"], size["tree_single"], size["mink"], size["slsqp"])
    pred, targets = humanoid.problem(BODY, cov, n_all, seed=1)
    rows = []
    for method in ("paper", "exact"):
        label = f"tree rectify {method}, {cov_name}"
        ready = rectipose.precompile(BODY, sub_targets(targets, 0), cov, method=method)
        notes["precompile_ready"][label] = ready

        def call(n, m=method):
            return rectipose.rectify(BODY, pred[:n], sub_targets(targets, slice(n)), cov, method=m)

        res = call(min(size["tree"], 2_000))
        notes["solved"][label] = {"postures": int(res.status.size), "ok": int(np.sum(res.status == "ok"))}
        rows.append(budget_batched(label + ", batched", call, size["tree"], repeats, budget))
        print(f"  {rows[-1]['name']}: {rows[-1]['postures_per_s']:.4g} postures/s", flush=True)
    singles = [(pred[i], sub_targets(targets, i)) for i in range(size["tree_single"])]
    for method in ("paper", "exact"):
        label = f"tree rectify {method}, {cov_name}, one posture per call"

        def one(p, t, m=method):
            return rectipose.rectify(BODY, p, t, cov, method=m)

        rows.append(budget_single(label, one, singles, budget))
        print(f"  {label}: {rows[-1]['us_per_posture']:.4g} us", flush=True)
    n_ref = max(size["mink"], size["slsqp"])
    res = rectipose.rectify(BODY, pred[:n_ref], sub_targets(targets, slice(n_ref)), cov, method="exact")
    exact = (res.theta, res.distance, res.converged)
    if mink_model is not None:
        k = size["mink"]
        rows.append(mink_rows(*mink_model, cov_name, pred[:k], sub_targets(targets, slice(k)), exact))
        agree = rows[-1]["agreement_with_exact"]
        print(
            f"  {rows[-1]['name']}: {rows[-1]['us_per_posture'] / 1e3:.3g} ms, "
            f"{rows[-1]['iterations_median']:.0f} iterations, {rows[-1]['solved']}/{k} solved, "
            f"distance differs from exact's by <= {agree['max_distance_difference']:.2g}",
            flush=True,
        )
    k = size["slsqp"]
    rows.append(slsqp_rows(cov_name, pred[:k], sub_targets(targets, slice(k)), exact, budget))
    agree = rows[-1]["agreement_with_exact"]
    print(
        f"  {rows[-1]['name']}: {rows[-1]['us_per_posture'] / 1e3:.3g} ms, "
        f"distance differs from exact's by <= {agree['max_distance_difference']:.2g}",
        flush=True,
    )
    return rows


def seated_rows(size: dict, repeats: int) -> list[dict]:
    """The seated reach as ``bench_rectify.py`` measures it: paper and exact, batched and one per call."""
    pred, target = seated.problem(size["seated"])
    reach, cov = seated.REACH, seated.COV
    rows = []
    for method in ("paper", "exact"):
        rectipose.precompile(reach, target, cov, method=method)

        def call(m=method):
            return rectipose.rectify(reach, pred, target, cov, method=m)

        rows.append(seated.batched(f"seated reach rectify {method}, batched", call, size["seated"], repeats))
        rows[-1].update(backend_of(call()))
        print(f"  {rows[-1]['name']}: {rows[-1]['postures_per_s']:.4g} postures/s", flush=True)
    k = size["seated_single"]
    for method in ("paper", "exact"):

        def one(p, t, m=method):
            return rectipose.rectify(reach, p, t, cov, method=m)

        label = f"seated reach rectify {method}, one posture per call"
        rows.append(seated.single_median(label, one, pred[:k], target[:k]))
        rows[-1].update(backend_of(one(pred[0], target[0])))
        print(f"  {label}: {rows[-1]['us_per_posture']:.4g} us", flush=True)
    return rows


#: postures per measurement (full run, --quick run)
SIZES = {
    "tree": (20_000, 2_000),
    "tree_single": (2_000, 50),
    "mink": (200, 10),
    "slsqp": (20, 3),
    "seated": (1_000_000, 20_000),
    "seated_single": (3_000, 200),
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="small sizes and short budgets (smoke run)")
    parser.add_argument("--cold", action="store_true", help="also time compiles into empty kernel caches")
    parser.add_argument("--json", metavar="PATH", help="write the results as JSON")
    parser.add_argument(
        "--repeats", type=int, default=None, help="repeats per batched measurement (default 5, quick 2)"
    )
    args = parser.parse_args(argv)
    if args.json:
        from rectipose._output import check_output

        check_output(args.json, "--json", (".json",))
    quick = args.quick
    repeats = args.repeats or (2 if quick else 5)
    size = {key: pair[1 if quick else 0] for key, pair in SIZES.items()}
    budget = 3.0 if quick else 30.0  # seconds per measurement on a slow path
    load_start = os.getloadavg()

    unserved = fast.unserved(BODY)
    info = seated.machine()
    print(
        f"{BODY.name}: {BODY.dof} coordinates ({int(BODY.is_slide.sum())} slides), "
        f"{BODY.n_segments} segments, targets {list(humanoid.TARGET_POINTS)} (12 rows); "
        f"{info['cpu']}, {info['cores']} cores; load {load_start[0]:.2f}",
        flush=True,
    )
    served = "serves it" if not unserved else "does not serve it: " + unserved
    print(f"fast path for the tree: {served}", flush=True)
    notes: dict = {"unserved": unserved, "precompile_ready": {}, "solved": {}}
    mink_model = None
    mjcf_err = None
    if mujoco is not None:
        model, qidx, mjcf_err = mink_setup()
        mink_model = (model, qidx)
        print(
            f"MJCF of the tree: MuJoCo's xpos = rectipose's forward to {mjcf_err:.1e} (relative)", flush=True
        )
    else:
        print("mujoco/mink not installed: the mink rows are skipped", flush=True)
    rows: list[dict] = []
    for cov_name in COVS:
        rows += tree_rows(cov_name, size, repeats, budget, mink_model, notes)
    rows += seated_rows(size, repeats)

    width = max(len(r["name"]) for r in rows)
    print(f"\n{'measurement':<{width}}  {'postures/s':>12}  {'us/posture':>11}  {'postures':>9}  backend")
    for r in rows:
        backend = r.get("backend", "")
        if r.get("kernel"):
            backend += f" ({r['kernel']})"
        cut = "  (cut to the time budget)" if r.get("cut_to_budget") else ""
        print(
            f"{r['name']:<{width}}  {r['postures_per_s']:>12.4g}  {r['us_per_posture']:>11.4g}  "
            f"{r['postures']:>9}  {backend}{cut}"
        )
    checks = goals(rows)
    caveat = " (a --quick run: batches too small and budgets too short to judge them)" if quick else ""
    print(f"\ngoals (issue 13){caveat}")
    for g in checks:
        verdict = {True: "PASS", False: "FAIL", None: "n/a "}[g["pass"]]
        value = "-" if g["value"] is None else f"{g['value']:.4g}"
        sign = ">=" if g["at_least"] else "<="
        print(f"  {verdict}  {g['goal']}: {value} {g['unit']} (goal {sign} {g['bound']:.4g})")
    cold_result = None
    if args.cold:
        cold_result = cold(quick)
        print(f"\ncold compile (empty caches): {json.dumps(cold_result, indent=1)}")
    load_end = os.getloadavg()
    print(
        f"load average at start {load_start[0]:.2f}, at end {load_end[0]:.2f} "
        "(a shared machine: numbers are noisy when it is well above 0)"
    )
    if args.json:
        out = {
            "machine": info | {"threads": fast._threads()},
            "quick": quick,
            "load_average": {"start": load_start, "end": load_end},
            "tree": {
                "name": BODY.name,
                "coordinates": BODY.dof,
                "slides": int(BODY.is_slide.sum()),
                "segments": BODY.n_segments,
                "targets": list(humanoid.TARGET_POINTS),
                "constraint_rows": 3 * len(humanoid.TARGET_POINTS),
                "tol_mm": TOL,
                "step_tol": STEP_TOL,
                "mjcf_xpos_max_relative_error": mjcf_err,
                **notes,
            },
            "results": rows,
            "goals": checks,
            "cold": cold_result,
        }
        write_text(args.json, json.dumps(out, indent=2) + "\n", "--json")
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
