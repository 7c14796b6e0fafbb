"""The compiled fast path on trees, slides, fixed frames, placed roots and several/partial targets.

The kernels must give the NumPy reference's answers (statuses, flags and
iterations identical; angles to 1e-10 rad, slides and points to 1e-10 of the
linkage size), bad rows included, and must actually compute them (not hand
every row back to the reference).
"""

import numpy as np
import pytest
from _linkages import random_cov, random_tree
from hypothesis import given
from hypothesis import strategies as st

from rectipose import Linkage, Segment, covariance, models, rectify

pytest.importorskip("numba")

from test_fast import FIELDS  # noqa: E402 - after the skip: test_fast needs Numba too


def assert_same(got, ref, linkage):
    """Every field agrees: statuses, flags and iterations exactly; coordinates to 1e-10 (rad / size)."""
    size = max(linkage.scale, 1.0)
    assert got._extra.get("backend") == "numba"
    assert ref._extra.get("backend") is None
    np.testing.assert_array_equal(got.status, ref.status)
    np.testing.assert_array_equal(got.converged, ref.converged)
    solved = ref.converged
    np.testing.assert_array_equal(got.iterations[solved], ref.iterations[solved])
    tol = np.where(linkage.is_slide, 1e-10 * size, 1e-10)
    diff = np.abs(got.theta - ref.theta)
    both_nan = np.isnan(got.theta) & np.isnan(ref.theta)
    assert np.all((diff <= tol) | both_nan), np.nanmax(diff)
    np.testing.assert_allclose(got.points, ref.points, rtol=0, atol=1e-10 * size)
    np.testing.assert_allclose(got.residual, ref.residual, rtol=0, atol=1e-10 * size)
    np.testing.assert_allclose(got.distance, ref.distance, rtol=1e-9, atol=1e-11)
    for name in FIELDS:
        assert np.shape(getattr(got, name)) == np.shape(getattr(ref, name)), name


def both(linkage, theta, target, cov=None, **kw):
    return (
        rectify(linkage, theta, target, cov, backend="numba", **kw),
        rectify(linkage, theta, target, cov, backend="numpy", **kw),
    )


def random_targets(rng, linkage, points, n_points=2):
    """Targets on up to ``n_points`` points with enough coordinates on their paths; some partial."""
    dim = linkage.dim
    order = rng.permutation(np.arange(1, linkage.n_points))
    target, rows = {}, 0
    for j in order:
        if len(target) == n_points:
            break
        if linkage.moves[j].sum() < dim + 1:
            continue  # too few coordinates to move it: singular for every posture
        name = linkage.point_names[j]
        if rng.random() < 0.4:
            axes = sorted(rng.choice(dim, size=int(rng.integers(1, dim)), replace=False).tolist())
            if rows + len(axes) >= linkage.dof:
                continue
            target[name] = {"xyz"[a]: points[:, j, a] for a in axes}
            rows += len(axes)
        elif rows + dim < linkage.dof:
            target[name] = points[:, j]
            rows += dim
    return target


@given(seed=st.integers(0, 2**32 - 1), dim=st.sampled_from([2, 3]), kind=st.sampled_from(["diag", "full"]))
def test_random_trees_agree_with_the_reference_bad_rows_included(seed, dim, kind):
    rng = np.random.default_rng(seed)
    tree = random_tree(rng, dim, int(rng.integers(2, 7)))
    n = 24
    theta = rng.uniform(-1, 1, (n, tree.dof))
    theta = np.where(tree.is_slide, 0.3 * theta * tree.scale, theta)
    truth = theta + np.where(tree.is_slide, 0.05 * tree.scale, 0.1) * rng.standard_normal(theta.shape)
    points = tree.forward(truth)
    if not tree.has_slides:
        # row 3: out of reach (with slides it is reachable, along a path whose length the reference's
        # own answer depends on the batch for: tests/test_fast.py's failed_iterations)
        points[3] += 100.0 * tree.scale + 100.0
    target = random_targets(rng, tree, points)
    if not target:
        return
    theta[1, 0] = np.nan  # row 1: a missing cell
    name = next(iter(target))
    if isinstance(target[name], dict):
        axis = next(iter(target[name]))
        target[name][axis] = target[name][axis].copy()
        target[name][axis][2] = np.nan  # row 2: a missing target
    else:
        target[name] = target[name].copy()
        target[name][2, 0] = np.nan
    cov = random_cov(rng, tree.dof, kind)
    cov = cov * np.where(tree.is_slide, tree.scale, 1.0)[:, None] * np.where(tree.is_slide, tree.scale, 1.0)
    for method in ("paper", "exact"):
        got, ref = both(tree, theta, target, cov, method=method)
        assert_same(got, ref, tree)
        assert not ref.converged[1] and not ref.converged[2]


#: The fixed frame on the trunk: a quarter turn about Z (X to Y), then X up to down (a rotation).
YOKE = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


def two_arms(floating=True, **kw):
    """A trunk (two slides if ``floating``, two angles) with two 2-link arms on a fixed frame (0 DOF)."""
    segs = [
        Segment(
            "trunk", "neck", 1.0, direction=(0, 1, 0), axes=["Z", "X"], slides=["X", "Z"] if floating else []
        ),
        Segment("yoke", "shoulders", 0.0, direction=(1, 0, 0), axes=[], offset=YOKE),
        Segment("r_upper", "r_elbow", 0.8, direction=(1, 0, 0), axes=["Z", "Y"], parent="shoulders"),
        Segment("r_fore", "r_hand", 0.7, direction=(1, 0, 0), axes=["Z", "Y"]),
        Segment("l_upper", "l_elbow", 0.8, direction=(-1, 0, 0), axes=["Z", "Y"], parent="shoulders"),
        Segment("l_fore", "l_hand", 0.7, direction=(-1, 0, 0), axes=["Z", "Y"]),
    ]
    return Linkage(segs, root="pelvis", **kw)


@pytest.mark.parametrize("method", ["paper", "exact"])
def test_backend_numba_on_a_tree_is_computed_by_the_kernel(rng, method):
    """A branched, floating, placed tree with two hand targets: the kernel solves (nearly) every row."""
    rot = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    arms = two_arms(root_position=[0.1, 0.2, 0.3], root_rotation=rot)
    assert arms.is_tree and arms.has_slides and arms.placed_root
    n = 300
    theta = rng.normal(0.0, 0.4, (n, arms.dof))
    truth = theta + rng.normal(0.0, 0.05, theta.shape)
    pts = arms.forward(truth)
    target = {"r_hand": pts[:, 4], "l_hand": pts[:, 6]}
    cov = covariance.diagonal(np.where(arms.is_slide, 0.1, 0.3))
    got, ref = both(arms, theta, target, cov, method=method)
    assert_same(got, ref, arms)
    assert got._extra["kernel"] == "generic" and got._extra["generic_rows"] == n
    assert np.all(ref.converged)
    assert got._extra["fallback_rows"] <= 0.05 * n


@pytest.mark.parametrize("method", ["paper", "exact"])
def test_partial_targets_are_served(rng, method):
    """A point's height only, and a whole point: the kernel solves them, as the reference does."""
    arms = two_arms()
    n = 200
    theta = rng.normal(0.0, 0.4, (n, arms.dof))
    pts = arms.forward(theta + rng.normal(0.0, 0.05, theta.shape))
    target = {"r_hand": pts[:, 4], "l_hand": {"y": pts[:, 6, 1], "x": pts[:, 6, 0]}}
    got, ref = both(arms, theta, target, None, method=method)
    assert_same(got, ref, arms)
    assert got._extra["fallback_rows"] <= 0.05 * n
    # the same call with one row, and with scalar partial targets
    one, one_ref = both(arms, theta[0], {"r_hand": pts[0, 4], "l_hand": {"y": float(pts[0, 6, 1])}}, None,
                        method=method)  # fmt: skip
    assert_same(one, one_ref, arms)
    assert one._extra["fallback_rows"] == 0


@pytest.mark.parametrize("method", ["paper", "exact"])
def test_singular_and_unreachable_starts_on_a_tree(method):
    """Straight arms reaching along themselves, targets out of reach, infinite targets: as the reference."""
    arms = two_arms(floating=False)
    theta = np.zeros((5, arms.dof))
    theta[3] = 0.3  # row 3 bent: an ordinary posture
    pts = arms.forward(theta)
    target = {"r_hand": pts[:, 4].copy(), "l_hand": pts[:, 6].copy()}
    target["r_hand"][0] += [0.2, 0.0, 0.0]  # along the straight right arm: a singular start
    target["r_hand"][1] += [50.0, 0.0, 0.0]  # out of reach
    target["l_hand"][2] = [np.inf, 0.0, 0.0]  # not a number
    target["l_hand"][3] += [0.0, 0.1, 0.1]
    got, ref = both(arms, theta, target, None, method=method)
    assert_same(got, ref, arms)
    assert ref.status[1] == "out of reach" and ref.status[3] == "ok"


@pytest.mark.parametrize("full", [False, True], ids=["diagonal", "full"])
@pytest.mark.parametrize("method", ["paper", "exact"])
def test_whole_body_both_hands_and_feet(rng, method, full):
    """The built-in whole body, floating, with both hands and both feet targeted (12 rows)."""
    body = models.whole_body()
    sd = np.where(body.is_slide, 20.0, 0.15)
    if full:
        corr = 0.3 ** np.abs(np.subtract.outer(np.arange(body.dof), np.arange(body.dof)))
        cov = corr * np.outer(sd, sd)
    else:
        cov = np.diag(sd**2)
    n = 64
    base = np.where(body.is_slide, 0.0, 0.2)
    theta = base + rng.normal(0.0, 1.0, (n, body.dof)) * sd
    pts = body.forward(theta + rng.normal(0.0, 0.5, theta.shape) * sd)
    names = ("right_hand", "left_hand", "right_ankle", "left_ankle")
    target = {p: pts[:, body.point_names.index(p)] for p in names}
    got, ref = both(body, theta, target, cov, method=method)
    assert_same(got, ref, body)
    assert np.mean(ref.converged) > 0.9
    assert got._extra["fallback_rows"] <= 0.1 * n
    # a partial target on the same body: the left heel's height only
    target["left_heel"] = {"y": pts[:, body.point_names.index("left_heel"), 1]}
    got, ref = both(body, theta, target, cov, method=method)
    assert_same(got, ref, body)


@pytest.mark.parametrize("full", [False, True], ids=["diagonal", "full"])
def test_a_posture_alone_gets_the_bits_it_gets_in_a_batch(rng, full, monkeypatch):
    """A posture's answer does not depend on its batch: the exact kernel's one-posture block (its
    sparse step in scalar statements) and a full block's lanes compute the same bits, and where the
    sparse step proves nothing for some postures of a block (targets far from the predictions), the
    others keep its step."""
    body = models.whole_body()
    sd = np.where(body.is_slide, 20.0, 0.15)
    corr = 0.3 ** np.abs(np.subtract.outer(np.arange(body.dof), np.arange(body.dof)))
    cov = corr * np.outer(sd, sd) if full else np.diag(sd**2)
    n = 40
    theta = np.where(body.is_slide, 0.0, 0.2) + rng.normal(0.0, 1.0, (n, body.dof)) * sd
    pts = body.forward(theta + rng.normal(0.0, 2.0, theta.shape) * sd)
    names = ("right_hand", "left_hand", "right_ankle", "left_ankle")
    target = {p: pts[:, body.point_names.index(p)] for p in names}
    # (postures the kernel hands to NumPy are left out: the reference's rounding depends on the
    # stack it solves; here e.g. one that takes 37 iterations)
    from rectipose.rectify import fast

    handed: list[np.ndarray] = []
    reference = fast._reference_rows

    def spy(linkage, prep, rows, cov, options):
        handed.append(np.asarray(rows))
        return reference(linkage, prep, rows, cov, options)

    monkeypatch.setattr(fast, "_reference_rows", spy)
    batch = rectify(body, theta, target, cov, method="exact", backend="numba")
    assert batch._extra.get("backend") == "numba" and np.mean(batch.status == "ok") > 0.9
    kernel_rows = np.setdiff1d(np.arange(n), np.concatenate([np.zeros(0, dtype=int), *handed]))
    assert kernel_rows.size >= 0.8 * n
    for i in kernel_rows:
        handed.clear()
        one = rectify(
            body, theta[i], {p: v[i] for p, v in target.items()}, cov, method="exact", backend="numba"
        )
        assert one._extra.get("backend") == "numba" and not handed
        np.testing.assert_array_equal(one.theta, batch.theta[i], err_msg=f"posture {i}")
        assert one.iterations == batch.iterations[i] and one.status == batch.status[i]


@pytest.mark.parametrize("method", ["paper", "exact"])
def test_calls_that_alternate_covariances_and_targets_get_their_own_kept_arguments(rng, method):
    """The kernels' arguments made once per covariance and set of targets (``fast._kernel_args``) are
    those of the call: one-posture calls that alternate two covariances of the same shape, and whole
    and partial targets on different points, each give the reference's answer."""
    body = models.whole_body()
    sd = np.where(body.is_slide, 20.0, 0.15)
    corr = 0.3 ** np.abs(np.subtract.outer(np.arange(body.dof), np.arange(body.dof)))
    # (three covariances that differ after normalisation too: the kernels see the covariance scaled)
    uneven = sd * (1.0 + 0.5 * np.sin(np.arange(body.dof)))
    covs = [np.diag(sd**2), corr * np.outer(sd, sd), np.diag(uneven**2)]
    theta = np.where(body.is_slide, 0.0, 0.2) + rng.normal(0.0, 1.0, (6, body.dof)) * sd
    pts = body.forward(theta + rng.normal(0.0, 0.5, theta.shape) * sd)
    at = body.point_names.index
    targets = [
        lambda i: {p: pts[i, at(p)] for p in ("right_hand", "left_hand")},
        lambda i: {"right_ankle": pts[i, at("right_ankle")], "left_heel": {"y": pts[i, at("left_heel"), 1]}},
        lambda i: {p: pts[i, at(p)] for p in ("left_hand", "right_hand", "left_ankle")},
        # the first one's points, other rows (a partial target): the same points, other constraints
        lambda i: {"right_hand": {"x": pts[i, at("right_hand"), 0]}, "left_hand": pts[i, at("left_hand")]},
    ]
    for i in range(theta.shape[0]):
        for c, cov in enumerate(covs):
            target = targets[(i + c) % len(targets)](i)
            got, ref = both(body, theta[i], target, cov, method=method)
            assert_same(got, ref, body)


def ill_conditioned_cov(rng, dof, cond):
    """A random rotated covariance with eigenvalues from 1 down to ``1 / cond``."""
    q, _ = np.linalg.qr(rng.normal(size=(dof, dof)))
    cov = (q * np.logspace(0, -np.log10(cond), dof)) @ q.T
    return 0.5 * (cov + cov.T)


@given(
    seed=st.integers(0, 2**32 - 1),
    kind=st.sampled_from(["diag", "full", "cond1e11", "cond1e12"]),
    singular=st.booleans(),
)
def test_the_exact_kernels_marginal_factor_is_the_conditional_mean(seed, kind, singular):
    """Coordinates that move no constrained point follow the others at their conditional mean.

    With ``F`` the factor, ``A`` the moving coordinates and ``D`` the others, the
    kernel's postures are ``theta~ + F w``; they are the conditional means given
    ``theta_A`` and ``|w|`` is the marginal distance when ``F_A F_A^T = S_AA``,
    ``F_D F_A^T = S_DA`` and ``F_A`` has full column rank (checked by products
    against the full factor ``L`` the reference uses, ``S = L L^T``, with no
    inversion, so that ill-conditioned covariances are checked as tightly); for
    well-conditioned ones also against the regression solved by ``lstsq``.
    """
    from rectipose.rectify import fast

    rng = np.random.default_rng(seed)
    dof = int(rng.integers(3, 9))
    if kind.startswith("cond"):
        cov = ill_conditioned_cov(rng, dof, float(kind[4:]))
    else:
        cov = random_cov(rng, dof, kind)
    if singular:
        cov[0, :] = cov[:, 0] = 0.0  # a coordinate with zero variance
    moving = rng.random(dof) < 0.6
    moving[int(rng.integers(dof))] = True
    moving[int(rng.integers(dof))] = False
    entry = fast._covariance(cov, dof)
    a, f = np.flatnonzero(moving), np.flatnonzero(~moving)
    unit = entry.cov
    sub = unit[np.ix_(a, a)]
    rank, (rows, cols, vals), one_per_column = fast._marginal_factor(entry, moving, 0)
    if not np.any(entry.factor[a]):  # nothing free among the moving coordinates: the full factor
        assert rank == entry.factor.shape[1]
        return
    fac = np.zeros((dof, rank))
    fac[rows, cols] = vals
    # against the full factor the reference solves with (whose product is the covariance up to the
    # eigen-directions it drops, 1e-12 of the largest: the condition limit's size)
    full = entry.factor
    top = np.linalg.eigvalsh(unit)[-1]  # (the dropped directions' share is up to 1e-12 of it a term)
    np.testing.assert_allclose(full @ full.T, unit, rtol=0, atol=2e-12 * max(1.0, top))
    np.testing.assert_allclose(fac[a] @ fac[a].T, full[a] @ full[a].T, rtol=0, atol=1e-13)
    np.testing.assert_allclose(fac[f] @ fac[a].T, full[f] @ full[a].T, rtol=0, atol=1e-13)
    assert np.linalg.matrix_rank(fac[a], tol=1e-9 * np.abs(fac).max()) == rank
    if kind in ("diag", "full"):
        assert rank == np.linalg.matrix_rank(sub, tol=1e-9)
        regression = np.linalg.lstsq(sub, unit[np.ix_(a, f)], rcond=1e-12)[0].T  # S_DA S_AA^+
        np.testing.assert_allclose(fac[f], regression @ fac[a], atol=1e-10)
    assert one_per_column == (kind == "diag")
    # as many rows as the marginal's rank or more: the full factor is kept
    assert fast._marginal_factor(entry, moving, rank)[0] == entry.factor.shape[1]


#: (condition number, SD, seed): cases where the factor through the marginal's pseudo-inverse
#: (``S[:, A] S_AA^+ L_A``, before) missed the reference by 2.9e-10 rad, 2.5e-7 rad, and 3.9e-7
#: of the distance
ILL_CONDITIONED = [(1e11, 1.0, 0), (1e12, 0.3, 2), (1e12, 0.05, 1)]


@pytest.mark.parametrize(("cond", "sd", "seed"), ILL_CONDITIONED)
def test_ill_conditioned_covariances_with_coordinates_beyond_the_targets(cond, sd, seed):
    """A tree whose second branch moves no target (its coordinates follow at their conditional
    mean in the kernel's marginal factor), and a covariance up to the exact method's condition
    limit correlating everything: the kernel still gives the reference's answers."""
    rng = np.random.default_rng(seed)
    tree = Linkage(
        [
            Segment("a", "p1", 1.0, direction=(0.3, 0.9, 0.2), axes=["Z", "X"]),
            Segment("b", "p2", 0.8, direction=(1.0, 0.0, 0.0), axes=["Y", "Z"]),
            Segment("c", "p3", 0.6, direction=(0.0, 0.0, 1.0), axes=["Y", "X"], parent="p1"),
        ],
        root="p0",
    )
    n = 200
    cov = sd**2 * ill_conditioned_cov(rng, tree.dof, cond)
    truth = 0.5 * rng.normal(size=(n, tree.dof))
    theta = truth + rng.multivariate_normal(np.zeros(tree.dof), cov, size=n, method="eigh")
    target = {"p2": tree.forward(truth)[:, 2]}
    got, ref = both(tree, theta, target, cov, method="exact")
    assert_same(got, ref, tree)
    assert np.mean(ref.converged) > 0.9


def test_the_marginal_factor_keeps_the_blocks_of_a_block_diagonal_covariance():
    """Two equal blocks (a left and a right limb): every column of the kernel's factor stays in
    one block (a basis from one SVD over all columns would mix the blocks, their singular values
    being equal, and fill the factor)."""
    from rectipose.rectify import fast

    corr = 0.5 ** np.abs(np.subtract.outer(np.arange(4), np.arange(4)))
    block = corr * np.outer([0.1, 0.2, 0.3, 0.2], [0.1, 0.2, 0.3, 0.2])
    cov = np.zeros((8, 8))
    cov[:4, :4] = cov[4:, 4:] = block
    moving = np.array([1, 1, 1, 0, 1, 1, 1, 0], dtype=bool)  # the last coordinate of each limb is beyond
    rank, (rows, cols, vals), _ = fast._marginal_factor(fast._covariance(cov, 8), moving, 0)
    fac = np.zeros((8, rank))
    fac[rows, cols] = vals
    assert rank == 6
    in_first = np.any(fac[:4] != 0.0, axis=0)
    in_second = np.any(fac[4:] != 0.0, axis=0)
    assert not np.any(in_first & in_second)
    assert in_first.sum() == in_second.sum() == 3


@pytest.mark.parametrize("method", ["paper", "exact"])
def test_a_correlated_group_beyond_the_targets_leaves_a_diagonal_factor_in_row_order(method):
    """A diagonal covariance but for correlations among coordinates that move no constrained point
    (the left arm's, with the right hand targeted): the exact kernel's factor has one nonzero per
    column, which it reads as diagonal (column ``s`` at row ``l_row[s]``), so its columns must be in
    the order of their rows; the kernels serve every row and give the reference's answers. (Its
    columns came in the order of their correlation groups, and every row went to NumPy.)"""
    from rectipose.rectify import fast

    body = models.whole_body()
    sd = np.where(body.is_slide, 20.0, 0.15)
    cov = np.diag(sd**2)
    right, left = body.point_names.index("right_hand"), body.point_names.index("left_hand")
    beyond = np.flatnonzero((body.moves[left] != 0) & (body.moves[right] == 0))
    assert beyond.size >= 4
    cov[np.ix_(beyond, beyond)] = 0.5 * np.outer(sd[beyond], sd[beyond])
    cov[beyond, beyond] = sd[beyond] ** 2
    rng = np.random.default_rng(0)
    n = 40
    theta = np.where(body.is_slide, 0.0, 0.2) + rng.normal(0.0, 1.0, (n, body.dof)) * sd
    pts = body.forward(theta + rng.normal(0.0, 0.5, theta.shape) * sd)
    target = {"right_hand": pts[:, right]}
    prep = fast._prepare(body, theta[0], {"right_hand": pts[0, right]}, cov, None, None, None)
    _, (_, cols, _), diagonal = fast._marginal_factor(prep.cov, body.moves[right] != 0, 3)
    assert diagonal and np.array_equal(cols, np.arange(cols.size))
    got, ref = both(body, theta, target, cov, method=method)
    assert_same(got, ref, body)
    assert got._extra["fallback_rows"] <= 0.1 * n
