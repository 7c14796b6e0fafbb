"""Target forms of ``rectify``: one point, several points, partial points ``{"x": v}``."""

import subprocess
import sys
import warnings

import numpy as np
import pandas as pd
import pytest
from _linkages import random_cov, random_linkage
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize
from scipy.stats import chi2

import rectipose
from rectipose import RectificationError, covariance, models, rectify, rectify_function
from rectipose.rectify import fast
from rectipose.rectify.problem import check_targets
from rectipose.tables import rectify_frame

seeds = st.integers(0, 2**32 - 1)
REACH = models.seated_reach()
ARM = models.planar_arm([300.0, 250.0])
TRUE = np.deg2rad([-15.0, 2.0, 10.0, 45.0, 10.0, 30.0, 70.0])
COV = covariance.diagonal([1, 1, 2, 2, 2, 3, 3], degrees=True)
ELBOW, HAND = REACH.point_index("elbow"), REACH.point_index("hand")


def constraint(linkage, rows):
    """``g(theta)`` of the rows ``[(point index, axes), ...]``: the constrained coordinates."""

    def fun(theta):
        pts = linkage.forward(theta)
        return np.concatenate([pts[..., j, list(ax)] for j, ax in rows], axis=-1)

    def jac(theta):
        return np.concatenate(
            [linkage.jacobian(theta, linkage.point_names[j])[..., list(ax), :] for j, ax in rows], axis=-2
        )

    return fun, jac


def slsqp(linkage, pred, rows, values, cov):
    """SLSQP minimising the Mahalanobis distance subject to only the given coordinate equalities.

    Constraints in units of the linkage's size (the same problem, better scaled); ``None`` if
    SLSQP reports failure or ends off the constraint.
    """
    fun, jac = constraint(linkage, rows)
    prec = np.linalg.inv(cov)
    s = linkage.scale
    out = minimize(
        lambda t: 0.5 * (t - pred) @ prec @ (t - pred),
        pred,
        jac=lambda t: prec @ (t - pred),
        constraints=[{"type": "eq", "fun": lambda t: (fun(t) - values) / s, "jac": lambda t: jac(t) / s}],
        method="SLSQP",
        options={"ftol": 1e-15, "maxiter": 1000},
    )
    if not out.success or np.linalg.norm(fun(out.x) - values) > 1e-7 * s:
        return None
    return out.x


def kkt(linkage, theta, pred, rows, cov):
    """``|z + G^T lam| / |z|`` in whitened coordinates, ``G`` the constrained rows' Jacobian."""
    _, jac = constraint(linkage, rows)
    fac = covariance.factor(cov)
    z = np.linalg.lstsq(fac, theta - pred, rcond=None)[0]
    g = jac(theta) @ fac
    lam = np.linalg.lstsq(g.T, -z, rcond=None)[0]
    return np.linalg.norm(z + g.T @ lam) / np.linalg.norm(z)


def mahalanobis(d, cov):
    return float(np.sqrt(d @ np.linalg.solve(cov, d)))


# ------------------------------------------------------------------------------------- partial targets


@pytest.mark.parametrize("method", ["paper", "exact"])
def test_partial_target_fixes_only_the_named_coordinate(method):
    """``{"p2": {"y": 100}}`` on a planar arm: the hand's y is met, its x is left free."""
    pred = np.array([0.1, 1.4])
    res = rectify(ARM, pred, {"p2": {"y": 100.0}}, method=method)
    assert res.status == "ok" and res.converged
    assert abs(res.points[-1, 1] - 100.0) < 1e-9 * ARM.scale
    # not forced to the predicted x: pinning x as well costs a larger correction
    x_pred = ARM.forward(pred)[-1, 0]
    full = rectify(ARM, pred, [x_pred, 100.0], method=method)
    assert abs(res.points[-1, 0] - x_pred) > 1.0
    assert res.distance < full.distance
    assert res.residual == pytest.approx(abs(res.points[-1, 1] - 100.0), abs=1e-12)


@pytest.mark.parametrize("cov", [None, np.array([[0.3, 0.1], [0.1, 0.5]])])
def test_partial_target_exact_equals_slsqp_and_is_stationary(cov):
    """Exact method with only the hand's y constrained: SLSQP's optimum to 1e-6 and KKT holds."""
    pred = np.array([0.1, 1.4])
    res = rectify(ARM, pred, {"p2": {"y": 100.0}}, cov, method="exact")
    ref = slsqp(ARM, pred, [(2, (1,))], np.array([100.0]), np.eye(2) if cov is None else cov)
    assert ref is not None
    np.testing.assert_allclose(res.theta, ref, rtol=1e-6, atol=1e-6 * np.abs(ref).max())
    assert kkt(ARM, res.theta, pred, [(2, (1,))], np.eye(2) if cov is None else cov) < 1e-8


@pytest.mark.parametrize("method", ["paper", "exact"])
def test_linear_constraint_gives_the_gaussian_conditional_mean(rng, method):
    """A constraint linear in the angles: the closed form ``theta~ + S A^T (A S A^T)^-1 (b - A theta~)``."""
    dof, m = 5, 2
    a = rng.normal(size=(m, dof))
    cov = random_cov(rng, dof)
    pred = rng.normal(size=(10, dof))
    b = rng.normal(size=(10, m))

    def jac(t):
        return np.broadcast_to(a, (len(t), m, dof))

    res = rectify_function(lambda t: t @ a.T, pred, b, cov, jac=jac, method=method)
    gain = cov @ a.T @ np.linalg.inv(a @ cov @ a.T)
    expected = pred + (b - pred @ a.T) @ gain.T
    np.testing.assert_allclose(res.theta, expected, rtol=1e-9, atol=1e-9)
    # and its posterior covariance is the conditional covariance
    np.testing.assert_allclose(res.angle_cov[0], cov - gain @ a @ cov, atol=1e-9 * np.abs(cov).max())


@settings(max_examples=25, deadline=None)
@given(seed=seeds, dim=st.sampled_from([2, 3]))
def test_partial_target_equals_the_same_constraint_as_a_function(seed, dim):
    """Random chains: a partial linkage target solves as ``rectify_function`` on those coordinates."""
    rng = np.random.default_rng(seed)
    linkage = random_linkage(rng, dim=dim)
    j = int(rng.integers(1, linkage.n_points))
    axes = tuple(sorted(rng.choice(dim, size=int(rng.integers(1, min(dim, linkage.dof) + 1)), replace=False)))
    cov = random_cov(rng, linkage.dof)
    true = rng.normal(size=(6, linkage.dof))
    pred = true + 0.05 * rng.standard_normal(true.shape)
    values = linkage.forward(true)[:, j][:, list(axes)]
    target = {linkage.point_names[j]: {"xyz"[k]: values[:, q] for q, k in enumerate(axes)}}
    fun, jac = constraint(linkage, [(j, axes)])
    # the constrained coordinates must move independently (else no method solves it)
    assume(np.linalg.matrix_rank(jac(true[0]), tol=1e-6) == len(axes))
    for method in ("paper", "exact"):
        tol = 1e-12 * linkage.scale  # the same stopping rule for both
        got = rectify(linkage, pred, target, cov, method=method, tol=tol)
        ref = rectify_function(fun, pred, values, cov, jac=jac, method=method, tol=tol)
        both = got.converged & ref.converged
        assert both.sum() >= 4
        np.testing.assert_allclose(got.theta[both], ref.theta[both], atol=1e-6)
        assert np.all(got.residual[got.converged] < 1e-9 * linkage.scale)
        assert got._extra["problem"].n_rows == len(axes)


def test_partial_values_broadcast_over_the_batch(rng):
    """A scalar for one axis, an array over the batch for another; theta broadcast against both."""
    pred = TRUE + np.deg2rad(2.0) * rng.standard_normal((5, 7))
    heights = np.linspace(200.0, 300.0, 5)
    res = rectify(REACH, pred, {"elbow": {"y": heights, "x": 120.0}}, COV, method="exact")
    assert res.theta.shape == (5, 7) and np.all(res.status == "ok")
    np.testing.assert_allclose(res.points[:, ELBOW, 1], heights, atol=1e-8 * REACH.scale)
    np.testing.assert_allclose(res.points[:, ELBOW, 0], 120.0, atol=1e-8 * REACH.scale)
    one = rectify(REACH, pred[0], {"elbow": {"y": heights, "x": 120.0}}, COV, method="exact")
    assert one.theta.shape == (5, 7)


# --------------------------------------------------------------------- several points, partial included


def reach_targets(rng, n):
    true = TRUE + 0.1 * rng.standard_normal((n, 7))
    pts = REACH.forward(true)
    return true, {"elbow": {"y": pts[:, ELBOW, 1]}, "hand": pts[:, HAND]}


ROWS = [(ELBOW, (1,)), (HAND, (0, 1, 2))]


@settings(max_examples=15, deadline=None)
@given(seed=seeds, kind=st.sampled_from(["full", "diag", "iso"]))
def test_elbow_height_and_hand_exact_is_stationary_and_no_worse_than_slsqp(seed, kind):
    """Seated arm, elbow height + the hand's position (4 rows): KKT holds, never worse than SLSQP."""
    rng = np.random.default_rng(seed)
    cov = random_cov(rng, 7, kind) * 1e-2
    true, target = reach_targets(rng, 3)
    pred = true + np.deg2rad(3.0) * rng.standard_normal(true.shape)
    res = rectify(REACH, pred, target, cov, method="exact")
    paper = rectify(REACH, pred, target, cov, method="paper")
    values = np.concatenate([target["elbow"]["y"][:, None], target["hand"]], axis=1)
    compared = 0
    for i in np.flatnonzero(res.converged):
        assert np.linalg.norm(constraint(REACH, ROWS)[0](res.theta[i]) - values[i]) < 1e-9 * REACH.scale
        assert kkt(REACH, res.theta[i], pred[i], ROWS, cov) < 1e-7
        ref = slsqp(REACH, pred[i], ROWS, values[i], cov)
        if ref is not None:
            compared += 1
            assert res.distance[i] <= mahalanobis(ref - pred[i], cov) * (1 + 1e-6)
        if paper.converged[i]:
            assert res.distance[i] <= paper.distance[i] * (1 + 1e-9)
    assert res.converged.sum() >= 2 and compared >= 1
    assert np.all(paper.residual[paper.converged] < 1e-9 * REACH.scale)


def test_several_points_uncertainty_counts_every_row(rng):
    """Posterior, point covariances, ellipsoids and p-value with 4 constraint rows (elbow y + hand)."""
    true, target = reach_targets(rng, 4)
    pred = true + np.deg2rad(2.0) * rng.standard_normal(true.shape)
    res = rectify(REACH, pred, target, COV, method="exact")
    assert np.all(res.status == "ok")
    _, jac = constraint(REACH, ROWS)
    a = jac(res.theta)  # (4, 4 rows, 7)
    scale = np.abs(COV).max()
    # the constrained coordinates are known exactly, the free ones are not
    np.testing.assert_allclose(
        a @ res.angle_cov @ np.swapaxes(a, 1, 2), 0, atol=1e-10 * scale * REACH.scale**2
    )
    pc = res.point_cov
    assert np.all(np.abs(pc[:, ELBOW, 1, 1]) < 1e-8 * scale * REACH.scale**2)
    assert np.all(pc[:, ELBOW, 0, 0] > 1e-3 * scale * REACH.scale**2)
    semi, _ = res.point_ellipsoids(0.95)
    assert semi.shape == (4, REACH.n_points, 3)
    np.testing.assert_allclose(res.p_value, chi2.sf(res.distance**2, 4))
    assert res._extra["problem"].n_rows == 4


@pytest.mark.parametrize("method", ["paper", "exact"])
def test_several_points_with_limits_meet_targets_within_limits(rng, method):
    """With the model's limits, partial + full targets are met and every angle stays within them."""
    true, target = reach_targets(rng, 6)
    pred = true + np.deg2rad(3.0) * rng.standard_normal(true.shape)
    res = rectify(REACH, pred, target, COV, method=method, limits=True)
    ok = res.status == "ok"
    assert ok.sum() >= 5
    lo, hi = REACH.limits.T
    assert np.all((res.theta[ok] >= lo - 1e-12) & (res.theta[ok] <= hi + 1e-12))
    assert np.all(res.residual[ok] < 1e-9 * REACH.scale)


def test_sampling_with_a_partial_target_keeps_it_on_every_draw():
    """``rectipose.sample`` with elbow height + hand: every draw meets both, the x of the elbow varies."""
    target = {"elbow": {"y": REACH.forward(TRUE)[ELBOW, 1]}, "hand": REACH.forward(TRUE)[HAND]}
    draws = rectipose.sample(REACH, TRUE, target, COV, 200, rng=1)
    pts = REACH.forward(draws)
    np.testing.assert_allclose(pts[:, ELBOW, 1], target["elbow"]["y"], atol=1e-8 * REACH.scale)
    np.testing.assert_allclose(
        pts[:, HAND], np.broadcast_to(target["hand"], (200, 3)), atol=1e-8 * REACH.scale
    )
    assert np.std(pts[:, ELBOW, 0]) > 1.0


def test_bad_rows_are_flagged_and_residual_is_the_norm_over_all_rows(rng):
    """NaN in a partial value: that row "missing value", the others solved; residual covers all rows."""
    true, target = reach_targets(rng, 4)
    target["elbow"]["y"][1] = np.nan
    target["hand"][2] *= 3.0  # out of reach
    pred = true + np.deg2rad(2.0) * rng.standard_normal(true.shape)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = rectify(REACH, pred, target, COV, method="exact")
    assert res.status.tolist() == ["ok", "missing value", "out of reach", "ok"]
    values = np.concatenate([target["elbow"]["y"][:, None], target["hand"]], axis=1)
    miss = constraint(REACH, ROWS)[0](res.theta) - values
    # (to rounding: the compiled kernels, which solve partial targets too, sum the rows in their own order)
    np.testing.assert_allclose(
        res.residual[[0, 2, 3]], np.linalg.norm(miss[[0, 2, 3]], axis=1), rtol=1e-12, atol=1e-10 * REACH.scale
    )
    assert np.isnan(res.residual[1])
    with pytest.raises(RectificationError):
        rectify(REACH, pred, target, COV, method="exact", strict=True)
    # an unmet step limit shows up in the residual over both points
    one = rectify(
        REACH, pred[0], {"elbow": {"y": 0.0}, "hand": target["hand"][0]}, COV, max_iter=1, tol=1e-300
    )
    miss = constraint(REACH, ROWS)[0](one.theta) - np.r_[0.0, target["hand"][0]]
    assert one.residual == pytest.approx(np.linalg.norm(miss), rel=1e-12)


def test_compiled_path_serves_partial_targets_and_several_full_points():
    """The kernels take constraint rows as (point, axis) pairs: a partial target is one row per given axis."""
    theta = np.tile(TRUE, (3, 1))
    pts = REACH.forward(TRUE)
    prep = fast._prepare(REACH, theta, {"elbow": {"y": 250.0}, "hand": pts[HAND]}, COV, None, None, None)
    assert prep is not None and prep.point_idx.tolist() == [ELBOW, HAND]
    assert prep.rows.tolist() == [[0, 1], [1, 0], [1, 1], [1, 2]]
    np.testing.assert_array_equal(prep.targets, [[250.0, *pts[HAND]]])
    prep = fast._prepare(REACH, theta, {"elbow": {"z": 1.0, "X": 2.0}}, COV, None, None, None)
    assert prep.rows.tolist() == [[0, 0], [0, 2]] and prep.targets.tolist() == [[2.0, 1.0]]
    prep = fast._prepare(REACH, theta, {"elbow": pts[ELBOW], "hand": pts[HAND]}, COV, None, None, None)
    assert prep is not None and prep.point_idx.tolist() == [ELBOW, HAND] and prep.point_axes is None
    # bad axes are the reference's to report
    assert fast._prepare(REACH, theta, {"elbow": {"w": 1.0}}, COV, None, None, None) is None
    assert fast._prepare(REACH, theta, {"elbow": {"x": 1.0, "X": 2.0}}, COV, None, None, None) is None
    # precompile takes a partial target (the reference validates it); no kernel is generated for it
    assert rectipose.precompile(REACH, {"elbow": {"y": 250.0}}, COV, method="exact") is False
    with pytest.raises(ValueError, match="Unknown axis 'w'"):
        rectipose.precompile(REACH, {"elbow": {"w": 250.0}}, COV)


# ---------------------------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    ("target", "kwargs", "match"),
    [
        ({"wrist": [1.0, 2.0]}, {}, r"Unknown point 'wrist': valid names are \['p0', 'p1', 'p2'\]"),
        ({"p2": {"z": 1.0}}, {}, r"Unknown axis 'z' in target\['p2'\]: a 2-D linkage has axes \['x', 'y'\]"),
        ({"p2": {"x": 1.0, "X": 2.0}}, {}, r"axis 'x' twice"),
        ({"p2": {}}, {}, r"at least one axis in target\['p2'\].*got an empty mapping"),
        ({}, {}, r"at least one point in the target mapping, got none \(points: \['p1', 'p2'\]\)"),
        ({"p0": {"x": 1.0}}, {}, "other than the root 'p0'"),
        ({"p2": {"x": 1.0}}, {"point": "p2"}, "point=None"),
        ({"p2": {"x": [1.0, 2.0], "y": [1.0, 2.0, 3.0]}}, {}, r"broadcastable shapes in target\['p2'\]"),
        ({"p2": {"x": "a"}}, {}, r"target\['p2'\]\['x'\]"),
        ({"p1": {"x": 1.0}, "p2": [1.0, 2.0]}, {}, "got 3 rows for 2 free coordinate"),
        ({"p2": [1.0, 2.0, 3.0]}, {}, r"target\['p2'\] with shape \(\.\.\., 2\)"),
    ],
)
def test_bad_targets_raise_naming_them(target, kwargs, match):
    with pytest.raises(ValueError, match=match):
        rectify(ARM, [0.1, 1.4], target, **kwargs)


def test_rows_beyond_free_coordinates_name_the_counts():
    """A zero variance takes its angle out of the count: 4 rows on 7 angles with 4 locked is too many."""
    cov = np.diag([0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0])
    target = {"elbow": {"y": 250.0}, "hand": REACH.forward(TRUE)[HAND]}
    with pytest.raises(ValueError, match=r"got 4 rows for 3 free coordinate\(s\)"):
        rectify(REACH, TRUE, target, cov)


def test_check_targets_lists_rows_in_mapping_order_with_axes_ascending():
    named = check_targets(REACH, {"hand": {"z": 1.0, "x": [2.0, 3.0]}, "elbow": np.zeros(3)})
    assert [(j, ax) for j, ax, _ in named] == [(HAND, (0, 2)), (ELBOW, (0, 1, 2))]
    np.testing.assert_array_equal(named[0][2], [[2.0, 1.0], [3.0, 1.0]])


# -------------------------------------------------------------------------------------- tables and CLI


def reach_frame(n, seed=0):
    """n seated-reach predictions (degrees) and the true postures' points (mm)."""
    rng = np.random.default_rng(seed)
    true = np.rad2deg(TRUE) + rng.normal(0.0, [5, 2, 4, 10, 8, 10, 15], size=(n, 7))
    pred = true + rng.normal(0.0, [1, 1, 2, 2, 2, 3, 3], size=(n, 7))
    return pd.DataFrame(pred, columns=list(REACH.angle_names)), REACH.forward(np.deg2rad(true))


SD_DEG = [1.0, 1.0, 2.0, 2.0, 2.0, 3.0, 3.0]


@pytest.mark.parametrize("axes", ["y", "z", "xz"])
def test_frame_with_some_target_columns_constrains_only_those(axes):
    """Only ``hand_target_<axes>`` columns: those coordinates met, the same as the partial mapping."""
    df, pts = reach_frame(6)
    for ax in axes:
        df[f"hand_target_{ax}"] = pts[:, HAND, "xyz".index(ax)]
    df.loc[2, f"hand_target_{axes[0]}"] = np.nan
    out = rectify_frame(df, REACH, sd=SD_DEG, method="exact")
    assert out["status"].tolist() == ["ok", "ok", "missing value", "ok", "ok", "ok"]
    for ax in axes:
        np.testing.assert_allclose(out[f"hand_{ax}"].drop(2), df[f"hand_target_{ax}"].drop(2), atol=1e-6)
    cov = covariance.diagonal(SD_DEG, degrees=True)
    target = {"hand": {ax: df[f"hand_target_{ax}"].to_numpy() for ax in axes}}
    ref = rectify(REACH, np.deg2rad(df[list(REACH.angle_names)].to_numpy()), target, cov, method="exact")
    cols = [f"{a}_rectified" for a in REACH.angle_names]
    np.testing.assert_allclose(np.deg2rad(out[cols].drop(2)), np.delete(ref.theta, 2, 0), atol=1e-12)
    # a free coordinate is not pinned to the truth
    free = [ax for ax in "xyz" if ax not in axes][0]
    assert np.abs(out[f"hand_{free}"] - pts[:, HAND, "xyz".index(free)]).max() > 1.0


def test_frame_with_targets_for_two_points_and_partial_residual():
    """Elbow height and the whole hand from columns: both met; residual_mm is the norm over 4 rows."""
    df, pts = reach_frame(5)
    df["elbow_target_y"] = pts[:, ELBOW, 1]
    df[["hand_target_x", "hand_target_y", "hand_target_z"]] = pts[:, HAND]
    df.loc[3, "hand_target_x"] += 3000.0  # out of reach
    out = rectify_frame(df, REACH, sd=SD_DEG, method="exact")
    assert out["status"].tolist() == ["ok", "ok", "ok", "out of reach", "ok"]
    got = np.column_stack([out["elbow_y"], out["hand_x"], out["hand_y"], out["hand_z"]])
    want = df[["elbow_target_y", "hand_target_x", "hand_target_y", "hand_target_z"]].to_numpy()
    np.testing.assert_allclose(out["residual_mm"], np.linalg.norm(got - want, axis=1), rtol=1e-9, atol=1e-9)
    assert out["residual_mm"][3] > 1000.0 and out["residual_mm"].drop(3).max() < 1e-6


def test_frame_on_dask_with_a_partial_target():
    """A Dask DataFrame with only ``hand_target_z`` gives the pandas result (partitions pickled plans)."""
    dd = pytest.importorskip("dask.dataframe")
    import dask

    df, pts = reach_frame(8)
    df["hand_target_z"] = pts[:, HAND, 2]
    ref = rectify_frame(df, REACH, sd=SD_DEG)
    with dask.config.set(scheduler="processes", num_workers=2):
        got = rectify_frame(dd.from_pandas(df, npartitions=2), REACH, sd=SD_DEG).compute()
    pd.testing.assert_frame_equal(got, ref)


def test_target_column_errors():
    """A target column twice, ``_z`` on a 2-D model, none at all: ValueError naming the column."""
    frame = pd.DataFrame({"q1": [0.0], "q2": [1.0], "p2_target_y": [100.0]})
    twice = pd.concat([frame, frame[["p2_target_y"]]], axis=1)
    with pytest.raises(ValueError, match="Expected target column 'p2_target_y' once, got it 2 times"):
        rectify_frame(twice, "planar:300,250")
    with pytest.raises(ValueError, match="Unexpected column 'p2_target_z'"):
        rectify_frame(frame.assign(p2_target_z=0.0), "planar:300,250")
    with pytest.raises(ValueError, match="Missing target columns"):
        rectify_frame(frame.drop(columns="p2_target_y"), "planar:300,250")
    with pytest.raises(ValueError, match=r"got 3 rows for 2 free coordinate"):
        rectify_frame(frame.assign(p1_target_x=1.0, p2_target_x=1.0), "planar:300,250")
    # a misspelt target column would leave its coordinate free: refused, naming the valid ones
    with pytest.raises(ValueError, match=r"Unexpected column 'p2_target_Y'.*did you mean 'p2_target_y'\?"):
        rectify_frame(frame.assign(p2_target_Y=1.0), "planar:300,250")
    with pytest.raises(ValueError, match=r"unknown point 'p3' .*valid names are \['p1', 'p2'\]"):
        rectify_frame(frame.assign(p3_target_x=1.0), "planar:300,250")


CLI = "import sys; from rectipose.cli import main; sys.exit(main())"


def cli(*args):
    return subprocess.run([sys.executable, "-c", CLI, *map(str, args)], capture_output=True, text=True)


def test_cli_rectify_with_one_target_column_and_with_two_points(tmp_path):
    """``rectipose rectify`` on a CSV with only ``hand_target_y``, then with elbow and hand targets."""
    df, pts = reach_frame(6, seed=3)
    one = df.assign(hand_target_y=pts[:, HAND, 1])
    one.to_csv(tmp_path / "one.csv", index=False)
    run = cli("rectify", tmp_path / "one.csv", "-o", tmp_path / "one_out.csv", "-m", "seated-reach", "-q")
    assert run.returncode == 0, run.stderr
    res = pd.read_csv(tmp_path / "one_out.csv")
    assert (res["status"] == "ok").all()
    np.testing.assert_allclose(res["hand_y"], one["hand_target_y"], atol=1e-6)
    assert np.abs(res["hand_x"] - pts[:, HAND, 0]).max() > 1.0  # x was free
    two = df.assign(
        elbow_target_y=pts[:, ELBOW, 1], hand_target_x=pts[:, HAND, 0], hand_target_z=pts[:, HAND, 2]
    )
    two.to_csv(tmp_path / "two.csv", index=False)
    run = cli("rectify", tmp_path / "two.csv", "-o", tmp_path / "two_out.csv", "-m", "seated-reach", "-q")
    assert run.returncode == 0, run.stderr
    res = pd.read_csv(tmp_path / "two_out.csv")
    assert (res["status"] == "ok").all()
    for col in ("elbow_y", "hand_x", "hand_z"):
        np.testing.assert_allclose(res[col], two[col.replace("_", "_target_")], atol=1e-6)
    # too many rows for the free angles: one line, exit 2
    bad = df.assign(**{f"{p}_target_{ax}": 1.0 for p in ("sternum", "elbow", "hand") for ax in "xyz"})
    bad.to_csv(tmp_path / "bad.csv", index=False)
    run = cli("rectify", tmp_path / "bad.csv", "-o", tmp_path / "bad_out.csv", "-m", "seated-reach")
    assert run.returncode == 2 and "9 rows for 7 free coordinate" in run.stderr
    assert "Traceback" not in run.stderr and len(run.stderr.strip().splitlines()) == 1
