"""rectify_motion: whole motions rectified with a prior over frames x coordinates.

References we did not write: the closed-form Gaussian conditional (linear constraints), a dense
solve of the stacked problem by the posture solvers on a stacked function (``rectify_function``
with the full ``(n_frames dof)^2`` covariance), and scipy's SLSQP on the stacked problem.
"""

import re
import warnings

import numpy as np
import pytest
from scipy.optimize import minimize

import rectipose
from rectipose import Linkage, Segment
from rectipose.covariance import time_kernel
from rectipose.rectify.motion import second_difference


def slide_linkage() -> Linkage:
    """Slides only, no rotations: the end point is linear in the coordinates (checked below)."""
    return Linkage(
        [
            Segment("a", "p1", 1.0, direction=(1, 0, 0), axes=[], slides=["X", "Y"]),
            Segment("b", "p2", 1.0, direction=(0, 1, 0), axes=[], slides=["Y", [0.0, 0.6, 0.8]]),
        ],
        root="p0",
        dim=3,
    )


def stacked_prior(n_frames, scale, sa, kind="squared_exponential"):
    k = time_kernel(np.arange(n_frames, dtype=float), scale=scale, kind=kind)
    return k, np.kron(k, sa)


def affine_map(linkage, point, dof):
    """A, b with forward(theta)[point] == A theta + b, from forward kinematics at 0 and unit steps."""
    base = linkage.forward(np.zeros(dof))[point]
    cols = [linkage.forward(np.eye(dof)[k])[point] - base for k in range(dof)]
    return np.stack(cols, axis=1), base


def test_linear_constraint_equals_gaussian_conditional(rng):
    link = slide_linkage()
    dof, n_frames = link.dof, 8
    a1, b = affine_map(link, -1, dof)
    th = rng.normal(size=(50, dof))
    assert np.allclose(link.forward(th)[:, -1], th @ a1.T + b)  # linear indeed
    sa = np.diag([1.0, 2.0, 0.5, 1.5]) + 0.2
    k, sigma = stacked_prior(n_frames, 2.5, sa)
    theta = rng.normal(size=(3, n_frames, dof))
    targets = {1: rng.normal(size=(3, 3)), 6: rng.normal(size=(3, 3))}
    # stacked A: rows only at the constrained frames
    a = np.zeros((6, n_frames * dof))
    a[:3, 1 * dof : 2 * dof] = a1
    a[3:, 6 * dof : 7 * dof] = a1
    x = np.concatenate([targets[1] - b, targets[6] - b], axis=1)  # (3, 6)
    flat = theta.reshape(3, -1)
    gain = sigma @ a.T @ np.linalg.inv(a @ sigma @ a.T)
    mean = flat + (x - flat @ a.T) @ gain.T
    post = sigma - gain @ a @ sigma
    for method in ("paper", "exact"):
        res = rectipose.rectify_motion(link, theta, targets, sa, time_cov=k, method=method)
        assert res.converged.all()
        np.testing.assert_allclose(res.theta.reshape(3, -1), mean, atol=1e-9)
        blocks = np.stack([post[t * dof : (t + 1) * dof, t * dof : (t + 1) * dof] for t in range(n_frames)])
        np.testing.assert_allclose(res.angle_cov, np.broadcast_to(blocks, res.angle_cov.shape), atol=1e-9)
        # the Mahalanobis distance of the whole motion
        d = res.theta.reshape(3, -1) - flat
        np.testing.assert_allclose(
            res.distance, np.sqrt(np.einsum("ni,ij,nj->n", d, np.linalg.inv(sigma), d))
        )
    # whole-motion draws: mean and covariance of the conditional, constraints met exactly (linear)
    draws = res.sample(4000, seed=1)
    assert draws.shape == (4000, 3, n_frames, dof)
    np.testing.assert_allclose(
        draws[:, :, [1, 6]] @ a1.T + b, np.broadcast_to(res.points[:, [1, 6], -1], (4000, 3, 2, 3)), atol=1e-9
    )
    emp = np.cov(draws[:, 0].reshape(4000, -1).T)
    assert np.max(np.abs(emp - post)) < 0.1 * np.max(np.diag(post))
    # a full covariance over frames x coordinates gives the same
    full = rectipose.rectify_motion(link, theta, targets, sigma, method="exact")
    np.testing.assert_allclose(full.theta.reshape(3, -1), mean, atol=1e-9)


def test_diagonal_time_cov_is_frame_by_frame(rng):
    arm = rectipose.models.seated_reach()
    n_frames = 7
    theta = np.deg2rad(rng.normal(20, 10, size=(4, n_frames, arm.dof)))
    sa = rectipose.covariance.diagonal(rng.uniform(2, 8, arm.dof), degrees=True)
    pts = arm.forward(theta + 0.05)[..., -1, :]
    targets = {
        2: pts[:, 2],
        5: {"hand": pts[:, 5], "elbow": {"z": pts[:, 5, 2] * 0 + arm.forward(theta[:, 5] + 0.05)[:, 3, 2]}},
    }
    for method in ("paper", "exact"):
        res = rectipose.rectify_motion(arm, theta, targets, sa, time_cov=np.eye(n_frames), method=method)
        assert res.converged.all()
        for f, tgt in targets.items():
            ref = rectipose.rectify(arm, theta[:, f], tgt, sa, method=method, backend="numpy")
            np.testing.assert_allclose(res.theta[:, f], ref.theta, atol=1e-9)
        others = [0, 1, 3, 4, 6]
        np.testing.assert_array_equal(res.theta[:, others], theta[:, others])


def stacked_function(linkage, frames, n_frames, point=-1):
    dof = linkage.dof

    def fun(x):
        th = x.reshape(x.shape[0], n_frames, dof)[:, frames]
        return linkage.forward(th)[..., point, :].reshape(x.shape[0], -1)

    def jac(x):
        n = x.shape[0]
        th = x.reshape(n, n_frames, dof)[:, frames]
        out = np.zeros((n, len(frames), linkage.dim, n_frames, dof))
        j = linkage.jacobian(th)  # (n, |F|, dim, dof)
        for i, f in enumerate(frames):
            out[:, i, :, f] = j[:, i]
        return out.reshape(n, len(frames) * linkage.dim, n_frames * dof)

    return fun, jac


@pytest.mark.parametrize("kind", ["squared_exponential", "matern52", "matern32"])
def test_structured_equals_dense_stacked_solve(rng, kind):
    arm = rectipose.models.planar_arm([1.0, 0.8, 0.6])
    n_frames, dof = 6, arm.dof
    frames = [0, 4, 5]
    sa = np.array([[1.0, 0.3, 0.0], [0.3, 2.0, 0.2], [0.0, 0.2, 0.5]])
    k, sigma = stacked_prior(n_frames, 1.5, sa, kind)
    theta = np.cumsum(rng.normal(0.1, 0.05, size=(5, n_frames, dof)), axis=1) + [0.2, 0.9, 0.6]
    goal = arm.forward(theta + rng.normal(0, 0.08, size=theta.shape))[..., -1, :]
    targets = {f: goal[:, f] for f in frames}
    fun, jac = stacked_function(arm, frames, n_frames)
    tgt = np.concatenate([goal[:, f] for f in frames], axis=1)
    for method in ("paper", "exact"):
        res = rectipose.rectify_motion(arm, theta, targets, sa, time_cov=k, method=method, tol=1e-11)
        dense = rectipose.rectify_function(
            fun, theta.reshape(5, -1), tgt, sigma, jac=jac, method=method, tol=1e-11
        )
        assert res.converged.all() and dense.converged.all()
        np.testing.assert_allclose(res.theta.reshape(5, -1), dense.theta, atol=1e-7)
        if method == "paper":
            np.testing.assert_array_equal(res.iterations, dense.iterations)  # the same iterates


@pytest.mark.parametrize("seed", range(4))
def test_full_covariance_random_cases_equal_dense(seed):
    """Any covariance over frames x coordinates (not separable); random frames, sizes, targets."""
    rng = np.random.default_rng(seed)
    arm = rectipose.models.planar_arm(rng.uniform(0.5, 1.0, size=int(rng.integers(2, 4))))
    dof, n_frames = arm.dof, int(rng.integers(3, 7))
    frames = sorted(rng.choice(n_frames, size=int(rng.integers(1, 3)), replace=False).tolist())
    k = time_kernel(np.arange(n_frames, dtype=float), scale=float(rng.uniform(0.5, 3.0)))
    a = rng.normal(size=(n_frames * dof, n_frames * dof))
    sigma = 0.02 * np.kron(k, np.eye(dof)) + 0.002 * a @ a.T / a.shape[0]  # PSD, not a Kronecker product
    theta = rng.uniform(0.3, 1.2, size=(3, n_frames, dof))
    goal = arm.forward(theta + rng.normal(0, 0.1, size=theta.shape))[..., -1, :]
    fun, jac = stacked_function(arm, frames, n_frames)
    tgt = np.concatenate([goal[:, f] for f in frames], axis=1)
    for method in ("paper", "exact"):
        res = rectipose.rectify_motion(
            arm, theta, {f: goal[:, f] for f in frames}, sigma, method=method, tol=1e-11
        )
        dense = rectipose.rectify_function(
            fun, theta.reshape(3, -1), tgt, sigma, jac=jac, method=method, tol=1e-11
        )
        both = res.converged & dense.converged
        assert both.sum() >= 2
        np.testing.assert_allclose(res.theta.reshape(3, -1)[both], dense.theta[both], atol=1e-7)


@pytest.mark.parametrize("method", ["paper", "exact"])
def test_tree_with_slides_structured_equals_dense(rng, method):
    """The whole body (a tree, a floating pelvis: slides in mm): hand and heels at two frames."""
    body = rectipose.models.whole_body()
    n_frames, dof, frames = 5, body.dof, [1, 4]
    sd = np.where(body.is_slide, 10.0, np.deg2rad(3.0))
    sa = np.diag(sd**2)
    k, sigma = stacked_prior(n_frames, 2.0, sa, "matern52")
    theta = rng.normal(0, 1, size=(2, n_frames, dof)) * sd * 3
    points = ["right_hand", "right_heel", "left_heel"]
    goal = body.forward(theta + rng.normal(0, 1, size=theta.shape) * sd)
    targets = {f: {p: goal[:, f, body.point_index(p)] for p in points} for f in frames}
    res = rectipose.rectify_motion(body, theta, targets, sa, time_cov=k, method=method, tol=1e-9)
    dof_idx = [body.point_index(p) for p in points]

    def fun(x):
        th = x.reshape(x.shape[0], n_frames, dof)[:, frames]
        return body.forward(th)[..., dof_idx, :].reshape(x.shape[0], -1)

    def jac(x):
        n = x.shape[0]
        th = x.reshape(n, n_frames, dof)[:, frames]
        out = np.zeros((n, len(frames), len(points), 3, n_frames, dof))
        for j, p in enumerate(points):
            jj = body.jacobian(th, p)
            for i, f in enumerate(frames):
                out[:, i, j, :, f] = jj[:, i]
        return out.reshape(n, -1, n_frames * dof)

    if method == "paper":  # the same iteration on the dense stacked problem
        tgt = np.concatenate(
            [np.concatenate([targets[f][p] for p in points], axis=1) for f in frames], axis=1
        )
        dense = rectipose.rectify_function(
            fun, theta.reshape(2, -1), tgt, sigma, jac=jac, method=method, tol=1e-9
        )
        assert res.converged.all() and dense.converged.all()
        scale = np.where(body.is_slide, 1e-6, 1e-8)  # mm, radians
        assert np.all(np.abs(res.theta - dense.theta.reshape(res.theta.shape)) <= scale)
    else:  # the KKT conditions of the whole stacked problem (the dense solve's FD Hessian: too slow)
        assert res.converged.all()
        x = res.theta.reshape(2, -1)
        grad = (x - theta.reshape(2, -1)) @ np.linalg.inv(sigma)  # (the cost's gradient / 2)
        a = jac(x)
        lam = (
            np.linalg.lstsq(a[0].T, -grad[0], rcond=None)[0],
            np.linalg.lstsq(a[1].T, -grad[1], rcond=None)[0],
        )
        for i in range(2):
            assert np.linalg.norm(grad[i] + a[i].T @ lam[i]) <= 1e-7 * np.linalg.norm(grad[i])
    np.testing.assert_allclose(
        res.points[:, frames][:, :, dof_idx], goal[:, frames][:, :, dof_idx], atol=1e-6
    )


def test_exact_never_worse_than_slsqp(rng):
    arm = rectipose.models.planar_arm([1.0, 0.8])
    n_frames, dof = 5, arm.dof
    frames = [1, 4]
    sa = np.diag([1.0, 0.5])
    k, sigma = stacked_prior(n_frames, 2.0, sa, "matern52")
    inv = np.linalg.inv(sigma)
    fun, _ = stacked_function(arm, frames, n_frames)
    for _ in range(6):
        theta = np.linspace([0.3, 1.0], [0.6, 1.4], n_frames) + rng.normal(0, 0.05, size=(n_frames, dof))
        goal = arm.forward(theta + rng.normal(0, 0.2, size=theta.shape))[..., -1, :]
        res = rectipose.rectify_motion(
            arm, theta, {f: goal[f] for f in frames}, sa, time_cov=k, method="exact"
        )
        assert res.converged
        x0 = theta.ravel()
        tgt = np.concatenate([goal[f] for f in frames])
        sol = minimize(
            lambda x, x0=x0: (x - x0) @ inv @ (x - x0),
            x0,
            jac=lambda x, x0=x0: 2 * inv @ (x - x0),
            constraints=[{"type": "eq", "fun": lambda x, tgt=tgt: fun(x[None])[0] - tgt}],
            method="SLSQP",
            options={"ftol": 1e-14, "maxiter": 500},
        )
        if np.max(np.abs(fun(sol.x[None])[0] - tgt)) > 1e-6:
            continue  # SLSQP did not meet the constraint: nothing to compare
        ours = (res.theta.ravel() - x0) @ inv @ (res.theta.ravel() - x0)
        assert ours <= sol.fun * (1 + 1e-7) + 1e-12
        np.testing.assert_allclose(res.distance**2, ours, rtol=1e-9)


def test_limits_at_every_frame_exact_matches_slsqp_with_bounds(rng):
    arm = rectipose.models.planar_arm([1.0, 0.8])
    n_frames, dof = 8, arm.dof
    s = np.linspace(0, 1, n_frames)
    theta = np.stack([0.6 + 0.2 * np.sin(np.pi * s), 0.6 + 0.6 * s], axis=1)  # angle 0 peaks mid-motion
    goal = arm.forward(np.array([0.72, 1.25]))[-1]  # the end frame misses; correction spreads back
    k, sigma = stacked_prior(n_frames, 3.0, np.eye(dof))
    free = rectipose.rectify_motion(arm, theta, {-1: goal}, time_cov=k, method="exact")
    upper0 = 0.5 * (free.theta[:, 0].max() + theta[:, 0].max())  # binds at propagated frames only
    assert free.theta[-1, 0] < upper0
    limits = np.array([[-1.0, upper0], [-3.0, 3.0]])
    assert np.any(free.theta[:-1, 0] > upper0)
    res = rectipose.rectify_motion(arm, theta, {-1: goal}, time_cov=k, method="exact", limits=limits)
    assert res.converged and res.status == "ok"
    assert np.all(res.theta[:, 0] <= upper0 + 1e-12)
    assert len(res.solved_frames) > 1 and res.frames == (n_frames - 1,)
    np.testing.assert_allclose(res.points[-1, -1], goal, atol=1e-9)
    inv = np.linalg.inv(sigma)
    x0 = theta.ravel()
    bounds = [tuple(limits[j]) for _ in range(n_frames) for j in range(dof)]
    sol = minimize(
        lambda x: (x - x0) @ inv @ (x - x0),
        np.clip(x0, *np.array(bounds).T),
        jac=lambda x: 2 * inv @ (x - x0),
        bounds=bounds,
        constraints=[{"type": "eq", "fun": lambda x: arm.forward(x[-dof:])[-1] - goal}],
        method="SLSQP",
        options={"ftol": 1e-14, "maxiter": 500},
    )
    assert sol.success
    ours = (res.theta.ravel() - x0) @ inv @ (res.theta.ravel() - x0)
    assert ours <= sol.fun * (1 + 1e-6) + 1e-10
    np.testing.assert_allclose(res.theta.ravel(), sol.x, atol=1e-4)
    assert not res.rectified_outside_limits.any() and not res.outside_limits.any()
    assert free.rectified_outside_limits is None  # a planar arm without limits of its own
    # the paper method meets the constraints within the limits too
    paper = rectipose.rectify_motion(arm, theta, {-1: goal}, time_cov=k, limits=limits)
    assert paper.converged and np.all(paper.theta[:, 0] <= upper0 + 1e-12)


def test_infeasible_frame_is_searched_once_as_frames_join(monkeypatch):
    """A motion with a frame target beyond the elbow limit (reachable without it), whose propagated
    correction carries other frames past the limits, so that they join the solved frames: the
    motion is "infeasible within limits", and the search for a closest approach from more starts
    (dear on a stacked problem: four 20-frame seated-reach motions, one infeasible, spent 4 of their
    5 minutes there, in every round of the frames' active set) ran once, on the first round's frames."""
    import importlib

    package = importlib.import_module("rectipose.rectify")
    searched = []
    original = package.closest_approach_within_limits

    def spy(problem, rows, *args, **kwargs):
        searched.append(problem.dof)
        return original(problem, rows, *args, **kwargs)

    monkeypatch.setattr(package, "closest_approach_within_limits", spy)
    arm = rectipose.models.planar_arm([300.0, 250.0])
    n_frames = 12
    s = np.linspace(0.0, 1.0, n_frames)
    true = np.stack([0.3 + 0.4 * s, 1.0 + 0.3 * s], 1)
    pred = np.tile([0.5, 1.38], (n_frames, 1))  # the elbow just inside its upper limit, 1.4
    limits = np.array([[0.0, 1.0], [0.9, 1.4]])
    targets = {2: arm.forward(true[2])[-1], 9: arm.forward(np.array([0.5, 2.5]))[-1]}
    k = time_kernel(np.arange(n_frames), 4.0, nugget=1e-6)
    res = rectipose.rectify_motion(arm, pred, targets, 0.01 * np.eye(2), time_cov=k, limits=limits)
    assert res.status == "infeasible within limits"
    assert np.all(res.theta >= limits[:, 0] - 1e-12) and np.all(res.theta <= limits[:, 1] + 1e-12)
    assert searched == [2 * arm.dof]  # the two constrained frames, once


def test_smooth_kernel_keeps_motion_smooth_where_frame_by_frame_jumps():
    # measure: RMS second difference over frames and angles (second_difference)
    arm = rectipose.models.seated_reach()
    n_frames = 40
    s = np.linspace(0, 1, n_frames)[:, None]
    start, end = (
        np.deg2rad(np.array([5, 0, 10, 20, 10, 30, 5.0])),
        np.deg2rad(np.array([10, 5, 40, 60, 30, 60, 20.0])),
    )
    theta = start + (end - start) * (3 * s**2 - 2 * s**3)  # a smooth, curved prediction
    goal = arm.forward(end + np.deg2rad(6.0))[-1]  # the end misses by a few cm
    sa = rectipose.covariance.diagonal(np.full(arm.dof, 5.0), degrees=True)
    k = time_kernel(s[:, 0], scale=0.3)
    res = rectipose.rectify_motion(arm, theta, {-1: goal}, sa, time_cov=k)
    assert res.converged
    assert res.outside_limits.shape == (n_frames,) and not res.outside_limits.any()  # the model's own
    per_frame = theta.copy()
    per_frame[-1] = rectipose.rectify(arm, theta[-1], goal, sa).theta
    pred = second_difference(theta)
    assert pred > 0
    assert res.second_difference <= 2.0 * pred
    assert second_difference(per_frame) >= 5.0 * pred
    np.testing.assert_allclose(second_difference(res.theta), res.second_difference)


@pytest.mark.parametrize("method", ["paper", "exact"])
def test_one_frame_shortcut_equals_general_reduced_solver(rng, method):
    arm = rectipose.models.seated_reach()
    theta = np.deg2rad(rng.normal(20, 10, size=(6, 15, arm.dof)))
    theta[2, 4, 0] = np.nan
    goal = arm.forward(theta[:, -1] + 0.1)[:, -1]
    goal[3] = [3000.0, 0.0, 0.0]
    sa = rectipose.covariance.diagonal(rng.uniform(1, 3, arm.dof), degrees=True)
    k = time_kernel(np.arange(15.0), scale=4.0, kind="matern32")
    fast = rectipose.rectify_motion(arm, theta, {14: goal}, sa, time_cov=k, method=method)
    ref = rectipose.rectify_motion(arm, theta, {14: goal}, sa, time_cov=k, method=method, backend="numpy")
    assert fast.status.tolist() == ref.status.tolist()
    assert fast.status[2] == "missing value" and fast.status[3] == "out of reach"
    np.testing.assert_allclose(fast.theta, ref.theta, atol=1e-7)
    np.testing.assert_allclose(fast.distance, ref.distance, rtol=1e-6)


def test_batched_motions_flag_bad_ones(rng):
    arm = rectipose.models.planar_arm([1.0, 0.8])
    theta = np.tile(np.linspace([0.2, 0.6], [0.5, 1.2], 10), (4, 1, 1))
    goal = np.tile(arm.forward(np.array([0.6, 1.3]))[-1], (4, 1))
    goal[1] = [5.0, 0.0]  # out of reach
    theta[2, 3, 1] = np.nan  # missing
    k = time_kernel(np.arange(10.0), scale=3.0)
    res = rectipose.rectify_motion(arm, theta, {9: goal}, time_cov=k, method="exact")
    assert res.status.tolist() == ["ok", "out of reach", "missing value", "ok"]
    assert res.converged.tolist() == [True, False, False, True]
    np.testing.assert_allclose(res.theta[0], res.theta[3])
    np.testing.assert_array_equal(res.theta[2], theta[2])
    assert res.points.shape == (4, 10, 3, 2)
    with pytest.raises(rectipose.RectificationError, match="motion"):
        rectipose.rectify_motion(arm, theta, {9: goal}, time_cov=k, strict=True)


def test_bad_input_names_it():
    arm = rectipose.models.planar_arm([1.0, 0.8])
    theta = np.zeros((5, 2))
    k = time_kernel(np.arange(5.0), scale=2.0)
    with pytest.raises(ValueError, match=r"frames \[5, 7\] that do not exist"):
        rectipose.rectify_motion(arm, theta, {5: [1, 0], 7: [1, 0]}, time_cov=k)
    with pytest.raises(ValueError, match=r"time_cov with shape \(5, 5\).*\(4, 4\)"):
        rectipose.rectify_motion(arm, theta, {4: [1, 0]}, time_cov=np.eye(4))
    bad = np.eye(5)
    bad[0, 1] = bad[1, 0] = 2.0
    with pytest.raises(ValueError, match="time_cov to be positive semi-definite"):
        rectipose.rectify_motion(arm, theta, {4: [1, 0]}, time_cov=bad)
    with pytest.raises(ValueError, match=r"cov with shape \(10, 10\)"):
        rectipose.rectify_motion(arm, theta, {4: [1, 0]}, np.eye(3))
    with pytest.raises(ValueError, match="a prior over time"):
        rectipose.rectify_motion(arm, theta, {4: [1, 0]})
    with pytest.raises(ValueError, match=r"targets\[4\]"):
        rectipose.rectify_motion(arm, theta, {4: [1, 0, 0]}, time_cov=k)
    with pytest.raises(ValueError, match="integer frame indices"):
        rectipose.rectify_motion(arm, theta, {"end": [1, 0]}, time_cov=k)
    with pytest.raises(ValueError, match="frame 4 twice"):
        rectipose.rectify_motion(arm, theta, {4: [1, 0], -1: [1, 0]}, time_cov=k)
    with pytest.raises(ValueError, match="empty"):
        rectipose.rectify_motion(arm, theta, {}, time_cov=k)
    with pytest.raises(ValueError, match="theta"):
        rectipose.rectify_motion(arm, np.zeros(2), {0: [1, 0]}, time_cov=k)
    with pytest.raises(ValueError, match="backend"):
        rectipose.rectify_motion(arm, theta, {4: [1, 0]}, time_cov=k, backend="gpu")


def test_time_kernel_formulas_and_errors():
    t = np.array([0.0, 0.5, 2.0])
    r = np.abs(t[:, None] - t) / 0.7
    np.testing.assert_allclose(time_kernel(t, 0.7), np.exp(-0.5 * r**2))
    np.testing.assert_allclose(
        time_kernel(t, 0.7, kind="matern52"),
        (1 + np.sqrt(5) * r + 5 * r**2 / 3) * np.exp(-np.sqrt(5) * r),
    )
    np.testing.assert_allclose(
        time_kernel(t, 0.7, kind="matern32"), (1 + np.sqrt(3) * r) * np.exp(-np.sqrt(3) * r)
    )
    np.testing.assert_allclose(np.diag(time_kernel(t, 0.7, nugget=0.1)), 1.1)
    for kind in ("squared_exponential", "matern52", "matern32"):
        assert np.linalg.eigvalsh(time_kernel(np.linspace(0, 1, 30), 0.2, kind=kind))[0] > -1e-10
    with pytest.raises(ValueError, match="scale"):
        time_kernel(t, 0.0)
    with pytest.raises(ValueError, match="kind"):
        time_kernel(t, 1.0, kind="gauss")
    with pytest.raises(ValueError, match="times"):
        time_kernel(np.zeros((2, 2)), 1.0)
    with pytest.raises(ValueError, match=r"frames \[1\]"):
        time_kernel([0.0, np.nan], 1.0)


def _dense_arm_motion(n, scale, nugget=0.0):
    """A 3-link planar arm with its hand targeted at every one of ``n`` frames in [0, 1]."""
    arm = rectipose.models.planar_arm([300.0, 250.0, 150.0])
    t = np.linspace(0.0, 1.0, n)
    theta = np.linspace([0.1, 0.3, 0.5], [0.3, 0.6, 0.9], n)
    pts = arm.forward(theta)[:, -1]
    targets = {f: pts[f] + np.array([10.0, -5.0]) * (1.0 + t[f]) for f in range(n)}
    return arm, theta, targets, time_kernel(t, scale, nugget=nugget)


def test_ill_conditioned_time_kernel_warns_and_names_the_nugget():
    """SE kernel on closely spaced constrained frames: a warning naming the condition number, never
    'out of reach' (issue: reach.bvh with the feet at every frame was reported out of reach)."""
    arm, theta, targets, K = _dense_arm_motion(10, 0.5)
    cond = np.linalg.cond(K)
    assert cond > 1e10  # the premise: numerically singular
    with pytest.warns(RuntimeWarning, match=r"condition number .*nugget=1e-6") as rec:
        res = rectipose.rectify_motion(arm, theta, targets, time_cov=K)
    named = float(re.search(r"condition number (\S+) >", str(rec[0].message)).group(1))
    assert np.isinf(named) or np.isclose(named, cond, rtol=0.2)  # eigenvalues vs singular values
    assert str(res.status) in ("ok", "singular")
    # with a nugget: well conditioned, no warning, solved on every frame
    arm, theta, targets, Kn = _dense_arm_motion(10, 0.5, nugget=1e-6)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for method in ("paper", "exact"):
            res = rectipose.rectify_motion(arm, theta, targets, time_cov=Kn, method=method)
            assert str(res.status) == "ok"
            hand = arm.forward(res.theta)[:, -1]
            assert np.allclose(hand, np.array([targets[f] for f in range(10)]), atol=1e-6)


def test_ill_conditioned_time_kernel_too_few_directions_names_the_nugget():
    """More constraint rows than the numerical rank of the prior: the ValueError says why and what to do."""
    arm, theta, targets, K = _dense_arm_motion(20, 0.3)
    with pytest.raises(ValueError, match=r"40 rows .*condition number .*nugget"):
        rectipose.rectify_motion(arm, theta, targets, time_cov=K)


def test_ill_conditioned_prior_never_reports_out_of_reach(monkeypatch):
    """Where the closest approach within the prior's numerical range misses (as on reach.bvh), the
    status is 'singular' for an ill-conditioned prior, and stays 'out of reach' for a good one."""
    import sys

    rect = sys.modules["rectipose.rectify"]

    real = rect._solve

    def missing(problem, method, max_iter, bounds=None, **kwargs):  # the closest approach failing to reach
        state, at_limit = real(problem, method, max_iter, bounds, **kwargs)
        state.converged[:] = False
        state.status[:] = "out of reach"
        return state, at_limit

    monkeypatch.setattr(rect, "_solve", missing)
    arm, theta, targets, K = _dense_arm_motion(10, 0.5)
    with pytest.warns(RuntimeWarning, match="condition number"):
        res = rectipose.rectify_motion(arm, theta, targets, time_cov=K, backend="numpy")
    assert str(res.status) == "singular"
    arm, theta, targets, K = _dense_arm_motion(10, 0.5, nugget=1e-6)
    res = rectipose.rectify_motion(arm, theta, targets, time_cov=K, backend="numpy")
    assert str(res.status) == "out of reach"
