import numpy as np
import pytest
from _linkages import random_cov, random_linkage
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize

from rectipose import covariance, models, rectify
from rectipose.rectify.limits import solve_exact_bounded
from rectipose.rectify.problem import linkage_problem

seeds = st.integers(0, 2**32 - 1)
REACH = models.seated_reach()
COV = covariance.diagonal([1, 1, 2, 2, 2, 3, 3], degrees=True)
TRUE = np.deg2rad([-15.0, 2.0, 10.0, 45.0, 10.0, 30.0, 70.0])


def slsqp_reference(linkage, pred, target, cov, lower, upper, starts):
    """Best SLSQP solution with bounds over several starting points (None if none is feasible)."""
    inv = np.linalg.pinv(cov)
    best = None
    for start in starts:
        sol = minimize(
            lambda t: (t - pred) @ inv @ (t - pred),
            np.clip(start, lower, upper),
            jac=lambda t: 2 * inv @ (t - pred),
            method="SLSQP",
            bounds=list(zip(lower, upper)),
            constraints={"type": "eq", "fun": lambda t: linkage.forward(t)[-1] - target},
            options={"ftol": 1e-15, "maxiter": 1000},
        )
        miss = np.linalg.norm(linkage.forward(sol.x)[-1] - target)
        if miss < 1e-7 * linkage.scale and (best is None or sol.fun < best.fun):
            best = sol
    return best


def kkt_with_bounds(linkage, theta, pred, target, cov, lower, upper):
    """Stationarity residual and bound-multiplier signs at a rectified posture (independent check)."""
    inv = np.linalg.inv(cov)
    grad = inv @ (theta - pred)  # gradient of half the objective
    low = np.isclose(theta, lower, atol=1e-10)
    up = np.isclose(theta, upper, atol=1e-10)
    rows = [linkage.jacobian(theta)] + [np.eye(len(theta))[k : k + 1] for k in np.flatnonzero(low | up)]
    a = np.concatenate(rows)
    mult = np.linalg.lstsq(a.T, -grad, rcond=None)[0]
    stat = np.linalg.norm(grad + a.T @ mult) / max(np.linalg.norm(grad), 1e-300)
    nu = mult[linkage.dim :]
    kinds = np.where(low, -1, 1)[low | up]  # in the order of the unit rows
    # lower bound active: nu <= 0 (pushes up); upper: nu >= 0
    signs_ok = np.all(np.where(kinds < 0, nu <= 1e-8, nu >= -1e-8))
    return stat, signs_ok


def tight_problem(rng, n):
    true = TRUE + rng.normal(size=(n, 7)) * 0.05
    pred = true + np.deg2rad([3, 3, 6, 6, 6, 9, 9]) * rng.standard_normal((n, 7))
    target = REACH.forward(true)[:, -1]
    # limits just around the true posture, so the prediction's excursions hit them
    width = np.deg2rad(rng.uniform(1.0, 6.0, size=(n, 7)))
    return true, pred, target, true - width, true + width


def test_exact_within_limits_is_feasible_and_optimal(rng):
    """Within bounds to 1e-12 rad, on target, KKT with right-signed bound multipliers, and no
    worse than SLSQP with bounds from several starts."""
    true, pred, target, lower, upper = tight_problem(rng, 12)
    n_active = 0
    for i in range(12):
        lim = np.stack([lower[i], upper[i]], 1)
        res = rectify(REACH, pred[i], target[i], COV, method="exact", limits=lim)
        assert res.converged, res.status
        assert np.all(res.theta >= lower[i] - 1e-12) and np.all(res.theta <= upper[i] + 1e-12)
        assert res.residual < 1e-9 * REACH.scale
        stat, signs_ok = kkt_with_bounds(REACH, res.theta, pred[i], target[i], COV, lower[i], upper[i])
        assert stat < 1e-6 and signs_ok
        n_active += int(np.count_nonzero(res.at_limit))
        ref = slsqp_reference(
            REACH, pred[i], target[i], COV, lower[i], upper[i], [pred[i], true[i], (lower[i] + upper[i]) / 2]
        )
        assert ref is not None
        assert float(res.distance) ** 2 <= ref.fun * (1 + 1e-6) + 1e-12
        if abs(float(res.distance) ** 2 - ref.fun) < 1e-6 * ref.fun:
            np.testing.assert_allclose(res.theta, ref.x, atol=1e-4)
    assert n_active >= 12  # the limits really were active


def random_box_case(seed):
    """A random 3-D chain (4 or more angles), covariance, box around a posture (the target's) and a
    prediction near it; None for fewer angles."""
    rng = np.random.default_rng(seed)
    linkage = random_linkage(rng, 3, n_segments=int(rng.integers(2, 4)))
    if linkage.dof < 4:
        return None
    cov = random_cov(rng, linkage.dof, str(rng.choice(["diag", "full"])))
    true = rng.uniform(-1.0, 1.0, size=linkage.dof)
    target = linkage.forward(true)[-1]
    pred = true + 0.3 * rng.standard_normal(linkage.dof)
    width = rng.uniform(0.05, 0.4, size=linkage.dof)
    return linkage, pred, target, cov, true, true - width, true + width


@given(seed=seeds)
# SLSQP from the true posture finds a lower optimum on another piece of the feasible set within the
# box (the arc through exact's optimum, a bound's vertex, is 0.008 rad long; SLSQP from the
# prediction fails): the multistart comparison this test made failed with random seeds
@example(seed=35535)
# SLSQP from the prediction itself ends on another arc of the feasible set (0.0819 against 0.0837)
@example(seed=502)
# reachable, but flagged infeasible (a local minimum of the miss within the limits); from the
# closest approach the solver then took a start with locks off their bounds as optimal
@example(seed=414)
def test_random_linkages_with_limits_reach_a_local_optimum(seed):
    """Random chains, covariances and boxes around a reachable posture: exact with limits ends
    within the bounds at a KKT point with right-signed bound multipliers that is a local minimum
    (SLSQP with bounds, started next to it, finds nothing lower). The problem is not convex and its
    feasible set within the box can have several pieces: from the same start SLSQP may end on
    another piece, lower or higher (seeds 502, 35535), so its optimum is no bound on ours."""
    case = random_box_case(seed)
    if case is None:
        return
    linkage, pred, target, cov, _, lower, upper = case
    res = rectify(linkage, pred, target, cov, method="exact", limits=np.stack([lower, upper], 1))
    assert np.all(res.theta >= lower - 1e-12) and np.all(res.theta <= upper + 1e-12)
    if not res.converged:
        # (the target is reachable within the box: never "infeasible within limits")
        assert res.status in ("singular", "not converged"), res.status
        return
    stat, signs_ok = kkt_with_bounds(linkage, res.theta, pred, target, cov, lower, upper)
    assert stat < 1e-6 and signs_ok, (stat, signs_ok)
    rng = np.random.default_rng(seed)
    near = res.theta + 1e-3 * np.linalg.cholesky(cov) @ rng.standard_normal(linkage.dof)
    ref = slsqp_reference(linkage, pred, target, cov, lower, upper, [near])
    if ref is not None:
        assert float(res.distance) ** 2 <= ref.fun * (1 + 1e-6) + 1e-10


def test_exact_limits_from_a_start_off_the_locked_bounds():
    """A start other than the projected prediction (as the rerun from a closest approach): angles
    predicted beyond their limits start locked, but this start (on the target, within the limits)
    is not at those bounds. It was taken as optimal for the working set and returned unchanged as
    "ok" (distance^2 2347 against SLSQP's 472, the bounds it reported active not met)."""
    lower, upper = REACH.limits[:, 0], REACH.limits[:, 1]
    pred = TRUE + np.deg2rad([-20.0, 38.0, -30.0, 0.0, 0.0, 50.0, 0.0])  # four angles beyond limits
    target = REACH.forward(TRUE)[-1]
    problem, _, _ = linkage_problem(REACH, pred, target, COV)
    state, act = solve_exact_bounded(problem, lower, upper, 100, start=TRUE[None])
    theta = state.theta[0]
    assert state.status[0] == "ok"
    stat, signs_ok = kkt_with_bounds(REACH, theta, pred, target, COV, lower, upper)
    assert stat < 1e-6 and signs_ok, (stat, signs_ok)
    bound = np.where(act[0] < 0, lower, upper)
    np.testing.assert_array_equal(theta[act[0] != 0], bound[act[0] != 0])
    ref = slsqp_reference(REACH, pred, target, COV, lower, upper, [TRUE])
    inv = np.linalg.inv(COV)
    assert (theta - pred) @ inv @ (theta - pred) <= ref.fun * (1 + 1e-6)


def reachable_case(seed):
    """A random 2-D or 3-D chain, a box around a posture within it (its target), and a prediction
    anywhere (None for a chain with fewer coordinates than target rows)."""
    rng = np.random.default_rng(seed)
    linkage = random_linkage(rng, int(rng.choice([2, 3])))
    if linkage.dof < linkage.dim:
        return None
    cov = random_cov(rng, linkage.dof, str(rng.choice(["diag", "full"])))
    true = rng.uniform(-2.0, 2.0, linkage.dof)
    width = rng.uniform(0.05, 1.5, linkage.dof)
    lower = true - rng.uniform(0.0, 1.0, linkage.dof) * width
    upper = true + rng.uniform(0.0, 1.0, linkage.dof) * width
    pred = true + rng.uniform(0.1, 2.0) * rng.standard_normal(linkage.dof)
    return linkage, pred, linkage.forward(true)[-1], cov, np.stack([lower, upper], 1)


@settings(max_examples=20)
@given(seed=seeds)
# seeds whose closest approach from the prediction ends at a local minimum of the miss within the
# limits (the earlier code flagged them "infeasible within limits")
@example(seed=37)
@example(seed=235)
@example(seed=276)
@example(seed=320)
def test_targets_reachable_within_limits_are_never_flagged_infeasible(seed):
    """A target that a posture within the limits reaches (by construction) is never reported
    "infeasible within limits", by either method; where solved, within the limits and on target."""
    case = reachable_case(seed)
    if case is None:
        return
    linkage, pred, target, cov, lim = case
    for method in ("paper", "exact"):
        res = rectify(linkage, pred, target, cov, method=method, limits=lim)
        assert res.status != "infeasible within limits", (method, float(res.residual))
        assert np.all(res.theta >= lim[:, 0] - 1e-12) and np.all(res.theta <= lim[:, 1] + 1e-12)
        if res.converged:
            assert res.residual <= 1e-9 * linkage.scale


def test_exact_limits_release_without_cycling():
    """Seed 414 of the random boxes, started from the true posture: a lock whose QP multiplier had
    the wrong sign was released, the new step carried the angle straight out of its bound, the
    ratio test cut the step to nothing and locked it again, and so on until the row stalled ("not
    converged"). Now it stays locked for that step: the optimum SLSQP finds (0.6545)."""
    linkage, pred, target, cov, true, lower, upper = random_box_case(414)
    problem, _, _ = linkage_problem(linkage, pred, target, cov)
    state, _ = solve_exact_bounded(problem, lower, upper, 100, start=true[None])
    assert state.status[0] == "ok", state.status
    theta = state.theta[0]
    stat, signs_ok = kkt_with_bounds(linkage, theta, pred, target, cov, lower, upper)
    assert stat < 1e-6 and signs_ok
    ref = slsqp_reference(linkage, pred, target, cov, lower, upper, [true])
    inv = np.linalg.inv(cov)
    assert (theta - pred) @ inv @ (theta - pred) <= ref.fun * (1 + 1e-6)


@pytest.mark.parametrize("seed", [471, 504, 538])
def test_exact_limits_converge_after_a_restoration(seed):
    """Random boxes whose exact solve stalled where the linearised constraint and the bounds were
    incompatible: after the feasibility restoration the penalty weight grown far off held every
    step to ~1e-4 of its length, and the row ran out of iterations ("not converged"). With the
    penalty rebuilt at the restored posture: solved, at a KKT point within the bounds."""
    linkage, pred, target, cov, _, lower, upper = random_box_case(seed)
    res = rectify(linkage, pred, target, cov, method="exact", limits=np.stack([lower, upper], 1))
    assert res.status == "ok", res.status
    stat, signs_ok = kkt_with_bounds(linkage, res.theta, pred, target, cov, lower, upper)
    assert stat < 1e-6 and signs_ok


@pytest.mark.parametrize("method", ["paper", "exact"])
def test_inactive_limits_change_nothing(rng, method):
    """Bounds far from the solution: identical to the unbounded method."""
    _, pred, target, _, _ = tight_problem(rng, 20)
    free = rectify(REACH, pred, target, COV, method=method)
    wide = np.tile([-10.0, 10.0], (7, 1))
    bounded = rectify(REACH, pred, target, COV, method=method, limits=wide)
    np.testing.assert_allclose(bounded.theta, free.theta, atol=1e-10)
    assert np.all(bounded.at_limit == 0) and not np.any(bounded.outside_limits)


def test_paper_with_limits_meets_target_within_limits(rng):
    """Clamp-and-lock paper iteration: within the bounds, on target, never better than exact."""
    _, pred, target, lower, upper = tight_problem(rng, 30)
    for i in range(30):
        lim = np.stack([lower[i], upper[i]], 1)
        paper = rectify(REACH, pred[i], target[i], COV, method="paper", limits=lim)
        exact = rectify(REACH, pred[i], target[i], COV, method="exact", limits=lim)
        assert np.all(paper.theta >= lower[i]) and np.all(paper.theta <= upper[i])
        if paper.converged:
            assert paper.residual < 1e-9 * REACH.scale
            assert exact.distance <= paper.distance * (1 + 1e-9)


@pytest.mark.parametrize("method", ["paper", "exact"])
def test_infeasible_within_limits_is_flagged_not_raised(rng, method):
    """A reachable target that the limits forbid: flagged with the closest feasible approach."""
    _, pred, target, _, _ = tight_problem(rng, 3)
    lim = np.stack([TRUE - 0.02, TRUE + 0.02], 1)
    target[1] = REACH.forward(TRUE + 0.5)[-1]  # reachable, but far outside this narrow box
    res = rectify(REACH, pred, target, COV, method=method, limits=lim)
    assert res.status[1] == "infeasible within limits" and not res.converged[1]
    assert np.all(res.theta[1] >= lim[:, 0] - 1e-12) and np.all(res.theta[1] <= lim[:, 1] + 1e-12)
    start = np.clip(pred[1], lim[:, 0], lim[:, 1])
    assert res.residual[1] < np.linalg.norm(REACH.forward(start)[-1] - target[1])
    # unconstrained by limits, the same target is fine
    assert rectify(REACH, pred[1], target[1], COV, method=method).converged
    with pytest.raises(Exception, match="infeasible within limits"):
        rectify(REACH, pred, target, COV, method=method, limits=lim, strict=True)


def test_prediction_outside_limits_is_projected_and_reported():
    lim = REACH.limits
    pred = TRUE.copy()
    pred[6] = lim[6, 1] + 0.3  # elbow beyond its range
    target = REACH.forward(TRUE)[-1]
    res = rectify(REACH, pred, target, COV, method="exact", limits=True)
    assert res.outside_limits and res.converged
    assert np.all(res.theta >= lim[:, 0] - 1e-12) and np.all(res.theta <= lim[:, 1] + 1e-12)


def test_limits_argument_errors():
    with pytest.raises(ValueError, match=r"limits with shape \(7, 2\)"):
        rectify(REACH, TRUE, [400.0, 100, 200], limits=np.zeros((6, 2)))
    with pytest.raises(ValueError, match="lower <= upper"):
        rectify(REACH, TRUE, [400.0, 100, 200], limits=np.tile([1.0, -1.0], (7, 1)))


def _bounds_for_scipy(lower, upper):
    """scipy's bounds: ``None`` for an infinite side."""
    return [(None if np.isinf(lo) else lo, None if np.isinf(hi) else hi) for lo, hi in zip(lower, upper)]


def test_exact_limits_with_unbounded_angles_planar():
    """A linkage without limits (every bound infinite): exact + limits=True solves, as without limits."""
    arm = models.planar_arm([300.0, 250.0])
    assert np.all(np.isinf(arm.limits))
    res = rectify(arm, [0.3, 0.8], [300.0, 350.0], method="exact", limits=True)
    free = rectify(arm, [0.3, 0.8], [300.0, 350.0], method="exact", backend="numpy")
    assert res.status == "ok" and res.residual < 1e-9 * arm.scale
    np.testing.assert_allclose(res.theta, free.theta, atol=1e-9)


@pytest.mark.parametrize("method", ["paper", "exact"])
def test_mixed_infinite_limits_match_slsqp(rng, method):
    """Seated reach with some bounds infinite (one side or both): within the finite bounds, on
    target, and (exact) no worse than SLSQP with those bounds (None for an infinite side)."""
    true, pred, target, lower, upper = tight_problem(rng, 8)
    inv = np.linalg.pinv(COV)
    for i in range(8):
        lo, hi = lower[i].copy(), upper[i].copy()
        lo[[0, 3]] = -np.inf
        hi[[0, 5]] = np.inf
        lo[6] = -np.inf
        res = rectify(REACH, pred[i], target[i], COV, method=method, limits=np.stack([lo, hi], 1))
        assert res.status == "ok", res.status
        assert np.all(res.theta >= lo - 1e-12) and np.all(res.theta <= hi + 1e-12)
        assert res.residual < 1e-9 * REACH.scale
        if method == "paper":
            continue
        ref = minimize(
            lambda t, p=pred[i]: (t - p) @ inv @ (t - p),
            np.clip(true[i], lo, hi),
            jac=lambda t, p=pred[i]: 2 * inv @ (t - p),
            method="SLSQP",
            bounds=_bounds_for_scipy(lo, hi),
            constraints={"type": "eq", "fun": lambda t, x=target[i]: REACH.forward(t)[-1] - x},
            options={"ftol": 1e-15, "maxiter": 1000},
        )
        assert np.linalg.norm(REACH.forward(ref.x)[-1] - target[i]) < 1e-6 * REACH.scale
        assert float(res.distance) ** 2 <= ref.fun * (1 + 1e-6) + 1e-12


@pytest.mark.parametrize("method", ["paper", "exact"])
def test_rectify_frame_planar_limits_solves_reachable_rows(rng, method):
    """The table API (as the CLI's ``--model planar:300,250 --limits``): reachable rows all solved."""
    import pandas as pd

    from rectipose.tables import rectify_frame

    arm = models.planar_arm([300.0, 250.0])
    n = 200
    true = rng.uniform(-2.5, 2.5, size=(n, 2))
    target = arm.forward(true)[:, -1]
    pred = true + 0.05 * rng.standard_normal((n, 2))
    hand = arm.point_names[-1]
    targets = {f"{hand}_target_x": target[:, 0], f"{hand}_target_y": target[:, 1]}
    frame = pd.DataFrame({**dict(zip(arm.angle_names, pred.T)), **targets})
    out = rectify_frame(frame, "planar:300,250", degrees=False, method=method, limits=True)
    status = np.asarray(out["status"], dtype=str)
    assert np.all(status == "ok"), np.unique(status, return_counts=True)


def test_limits_admitting_no_finite_angle_raise():
    """A lower bound of +inf (or upper of -inf) admits no posture: ValueError naming limits."""
    arm = models.planar_arm([300.0, 250.0])
    with pytest.raises(ValueError, match="limits"):
        rectify(arm, [0.3, 0.8], [300.0, 350.0], limits=[[np.inf, np.inf], [0.0, 1.0]])


def test_paper_limits_status_follows_the_final_miss(rng):
    """Degree/radian-confused seated predictions (degrees passed as radians) with limits: the
    paper method flags no row whose miss is within tol; every row here is reachable, so all ok."""
    true = TRUE + rng.normal(size=(60, 7)) * 0.1
    target = REACH.forward(true)[:, -1]
    pred = np.rad2deg(true + np.deg2rad([3, 3, 6, 6, 6, 9, 9]) * rng.standard_normal((60, 7)))
    res = rectify(REACH, pred, target, COV, method="paper", limits=True)
    tol = 1e-10 * REACH.scale
    np.testing.assert_array_equal(res.status == "ok", res.residual <= tol)
    assert np.all(res.status == "ok"), np.unique(res.status, return_counts=True)
    assert np.all(res.theta >= REACH.limits[:, 0]) and np.all(res.theta <= REACH.limits[:, 1])
    exact = rectify(REACH, pred, target, COV, method="exact", limits=True)
    assert np.all(exact.residual[exact.status == "ok"] <= tol)
