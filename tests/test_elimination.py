"""The exact kernel's sparse Newton step: the elimination plan and ``_kernels._augmented_step``.

References we did not write: NumPy's dense Cholesky and KKT solve, and the
reduced Hessian's eigenvalues from an SVD null-space basis.
"""

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from rectipose.rectify._elimination import elimination_plan, minimum_degree, unpack


def tree_problem(rng, rank, m):
    """A coordinate tree (``parent[i] < i``), ``m`` constraint rows on random nodes: patterns.

    Row ``q`` is moved by the path from the root to its node, and two
    coordinates are coupled where some row's path holds both (the exact
    method's Lagrangian Hessian on a kinematic tree).
    """
    parent = [-1] + [int(rng.integers(0, i)) for i in range(1, rank)]
    g = np.zeros((m, rank), dtype=bool)
    for q in range(m):
        v = int(rng.integers(0, rank))
        while v >= 0:
            g[q, v] = True
            v = parent[v]
    hz = (g.T.astype(int) @ g.astype(int)) > 0
    np.fill_diagonal(hz, True)
    return hz, g


def execute(plan, k):
    """The plan's factor of ``k`` (dense, symmetric), computed in NumPy from the plan's lists."""
    p = unpack(plan)
    rank = int(p["rank"])
    lx = k.ravel()[p["ent_src"]].astype(float)
    for j in range(rank):
        for e in range(p["col_ptr"][j], p["col_ptr"][j + 1]):
            u = slice(p["upd_ptr"][e], p["upd_ptr"][e + 1])
            lx[e] -= np.sum(lx[p["upd_a"][u]] * lx[p["upd_b"][u]])
            d = p["col_ptr"][j]
            lx[e] = np.sqrt(lx[e]) if e == d else lx[e] / lx[d]
    out = np.zeros((rank, rank))
    cols = np.repeat(np.arange(rank), np.diff(p["col_ptr"]))
    out[p["ent_row"], cols] = lx
    return out, p["perm"]


@given(seed=st.integers(0, 2**32 - 1), rank=st.integers(1, 30), m=st.integers(1, 8))
def test_a_tree_is_eliminated_without_fill_and_the_factor_is_numpys(seed, rank, m):
    rng = np.random.default_rng(seed)
    hz, g = tree_problem(rng, rank, m)
    plan = elimination_plan(hz, g)
    p = unpack(plan)
    assert sorted(p["perm"].tolist()) == list(range(rank))
    # no fill: the factor's lower triangle has exactly the pattern's entries
    assert int(p["nnz"]) == (np.count_nonzero(hz) + rank) // 2
    a = rng.normal(size=(rank, rank))
    k = np.where(hz, a @ a.T, 0.0) + rank * np.eye(rank)  # diagonally dominant on the pattern: PD
    got, perm = execute(plan, k)
    ref = np.linalg.cholesky(k[np.ix_(perm, perm)])
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * np.abs(ref).max())


def test_minimum_degree_fills_a_cycle_once():
    # a 4-cycle 0-1-2-3-0: eliminating any vertex couples its two neighbours, then nothing more
    adjacency = [{1, 3}, {0, 2}, {1, 3}, {0, 2}]
    order, columns = minimum_degree(adjacency)
    assert sorted(order) == [0, 1, 2, 3]
    assert sum(len(c) for c in columns) == 5  # 4 edges + 1 fill


def test_the_reach_of_each_solve_covers_its_nonzeros(rng):
    hz, g = tree_problem(rng, 25, 6)
    plan = elimination_plan(hz, g)
    p = unpack(plan)
    a = rng.normal(size=(25, 25))
    k = np.where(hz, a @ a.T, 0.0) + 25 * np.eye(25)
    fac, perm = execute(plan, k)
    for q in range(6):
        rhs = np.where(g[q, perm], rng.normal(size=25), 0.0)
        x = np.linalg.solve(fac, rhs)
        reach = p["reach_col"][p["reach_ptr"][q] : p["reach_ptr"][q + 1]]
        outside = np.setdiff1d(np.arange(25), reach)
        assert np.all(x[outside] == 0.0)


# ---------------------------------------------------------------------------- the kernel


def blocked(x):
    """``(n, *shape)`` postures to the kernels' layout: entry ``i`` of posture ``b`` at ``i * BLOCK + b``."""
    from rectipose.rectify._kernels import BLOCK

    n = x.shape[0]
    flat = x.reshape(n, -1)
    out = np.zeros((flat.shape[1], BLOCK))
    out[:, :n] = flat.T
    return out.ravel()


def unblocked(x, n, shape):
    from rectipose.rectify._kernels import BLOCK

    return x.reshape(-1, BLOCK)[:, :n].T.reshape((n, *shape))


def run_step(hz, g, z, c, plan):
    """``_augmented_step`` on postures ``(n, ...)``: dz, lam, the certified slots, the return value."""
    k = pytest.importorskip("rectipose.rectify._kernels")
    B = k.BLOCK
    n, m, rank = g.shape
    gram = g @ np.swapaxes(g, 1, 2)
    gl = np.linalg.cholesky(gram)
    idx = np.arange(m)
    gl[:, idx, idx] = 1.0 / gl[:, idx, idx]  # the kernels' factors hold reciprocal pivots
    nnz = int(plan[2])
    args = dict(
        HK=blocked(hz.reshape(n, -1)[:, unpack(plan)["ent_src"]]),  # HZ at the factor's entries
        G=blocked(g),
        GR=blocked(gram),
        GL=blocked(gl),
        CC=blocked(c),
        Z=blocked(z),
        KX=np.empty(nnz * B),
        LX=np.empty(nnz * B),
        LS=np.empty(nnz * B),
        XQ=np.zeros(m * rank * B),
        YP=np.empty(rank * B),
        RHO=np.empty(B),
        SHF=np.empty(B),
        SG=np.empty(m * m * B),
        SGL=np.empty(m * m * B),
        OKA=np.empty(B),
        ZERO=np.zeros(B),
        ACC=np.empty(B),
        DZ=np.full(rank * B, np.nan),
        LAMN=np.full(m * B, np.nan),
        ST=np.full(B, k.ACTIVE),
    )
    out = k._augmented_step(n, m, rank, plan, *args.values())
    ok = args["OKA"][:n] > 0.5
    return unblocked(args["DZ"], n, (rank,)), unblocked(args["LAMN"], n, (m,)), ok, out


def kkt_solution(hz, g, z, c):
    """NumPy's solve of ``[HZ G^T; G 0] [dz; lam] = [-z; -c]``, shape ``(n, rank + m)``."""
    n, m, rank = g.shape
    kkt = np.zeros((n, rank + m, rank + m))
    kkt[:, :rank, :rank] = hz
    kkt[:, :rank, rank:] = np.swapaxes(g, 1, 2)
    kkt[:, rank:, :rank] = g
    return np.linalg.solve(kkt, np.concatenate([-z, -c], axis=1)[..., None])[..., 0]


def reduced_min_eig(hz, g):
    m = g.shape[1]
    null = np.linalg.svd(g, full_matrices=True)[2][:, m:, :]
    red = null @ hz @ np.swapaxes(null, 1, 2)
    return np.linalg.eigvalsh(red)[:, 0], np.abs(np.diagonal(red, axis1=1, axis2=2)).max(axis=1)


@given(
    seed=st.integers(0, 2**32 - 1),
    rank=st.integers(4, 30),
    m=st.integers(1, 6),
    scale=st.sampled_from([0.1, 1.0, 3.0]),
)
def test_the_sparse_step_solves_the_kkt_system_where_it_proves_convexity(seed, rank, m, scale):
    """Where the step certifies a slot, its reduced Hessian is convex by the reference's test with the
    kernels' margin, and ``dz``, ``lam`` solve ``[HZ G^T; G 0] [dz; lam] = [-z; -c]``."""
    rng = np.random.default_rng(seed)
    m = min(m, rank - 1)
    hz_pat, g_pat = tree_problem(rng, rank, m)
    plan = elimination_plan(hz_pat, g_pat)
    n = 9
    g = np.where(g_pat, rng.normal(size=(n, m, rank)), 0.0)
    a = rng.normal(size=(n, rank, rank)) * scale
    hz = np.eye(rank) + np.where(hz_pat, a + np.swapaxes(a, 1, 2), 0.0) / np.sqrt(rank)
    z, c = rng.normal(size=(n, rank)), rng.normal(size=(n, m))
    sv = np.linalg.svd(g, compute_uv=False)
    assume(np.all(sv[:, -1] > 1e-3 * sv[:, 0]))  # rows of full rank (the kernel's callers ensure it)
    dz, lam, ok, out = run_step(hz, g, z, c, plan)
    eig, top = reduced_min_eig(hz, g)
    assert np.all(eig[ok] > 1e-8 + 1e-10 * (1.0 + top[ok]))  # sound: never certifies a flat or concave one
    assert out == np.count_nonzero(~ok)  # the slots the caller must take the dense step for
    sol = kkt_solution(hz, g, z, c)
    check = ok
    if out == 0:
        scale_dz = 1.0 + np.abs(sol[:, :rank]).max(axis=1)
        err = np.abs(dz - sol[:, :rank]).max(axis=1) / scale_dz
        assert np.all(err[check] < 1e-8), err[check].max()
        err_l = np.abs(lam - sol[:, rank:]).max(axis=1) / (1.0 + np.abs(sol[:, rank:]).max(axis=1))
        assert np.all(err_l[check] < 1e-8), err_l[check].max()
    if scale == 0.1:
        assert ok.all()  # HZ within 0.1-ish of I: positive definite, so is K


def test_the_sparse_step_does_not_certify_a_concave_reduced_hessian(rng):
    rank, m, n = 12, 3, 6
    _, g_pat = tree_problem(rng, rank, m)
    g = np.where(g_pat, rng.normal(size=(n, m, rank)), 0.0)
    null = np.linalg.svd(g, full_matrices=True)[2][:, m:, :]
    # HZ = I - 2 v v^T along a null-space direction: the reduced Hessian has eigenvalue -1
    v = null[:, 0, :]
    hz = np.eye(rank) - 2.0 * v[:, :, None] * v[:, None, :]
    hz_pat = np.ones((rank, rank), dtype=bool)  # (v is dense)
    plan = elimination_plan(hz_pat, g_pat)
    z, c = rng.normal(size=(n, rank)), rng.normal(size=(n, m))
    _, _, ok, out = run_step(hz, g, z, c, plan)
    assert not ok.any()
    assert out == n


def factor_lanes(plan, k):
    """The kernel's factor of the ``(n, rank, rank)`` matrices ``k`` (``LX``, reciprocal pivots), blocked."""
    kern = pytest.importorskip("rectipose.rectify._kernels")
    p = unpack(plan)
    n = k.shape[0]
    kx = blocked(k.reshape(n, -1)[:, p["ent_src"]])
    lx = np.empty_like(kx)
    ok = np.ones(kern.BLOCK)
    args = (p["col_ptr"], p["ent_row"], p["upd_ptr"], p["upd_a"], p["upd_b"], kx, lx, ok)
    kern._sparse_cholesky(n, int(p["rank"]), *args, np.zeros(kern.BLOCK), np.empty(kern.BLOCK))
    return lx, ok[:n] > 0.5


@given(
    seed=st.integers(0, 2**32 - 1),
    rank=st.integers(1, 30),
    m=st.integers(1, 6),
    cond=st.sampled_from([1, 3, 6]),
)
def test_the_inverse_bound_bounds_the_factors_inverse(seed, rank, m, cond):
    """``YMAX * XMAX >= |L^-1|_2^2 = 1 / lambda_min(K)`` for SPD ``K`` on a tree's pattern, conditioned
    up to ``10^cond``; one posture alone gets the bits it gets in a batch."""
    kern = pytest.importorskip("rectipose.rectify._kernels")
    B = kern.BLOCK
    rng = np.random.default_rng(seed)
    hz, g = tree_problem(rng, rank, m)
    plan = elimination_plan(hz, g)
    p = unpack(plan)
    n = 7
    a = np.where(hz, rng.normal(size=(n, rank, rank)), 0.0)
    k = a @ np.swapaxes(a, 1, 2)  # PSD, with fill where the pattern has none: keep the pattern's part
    k = np.where(hz, k, 0.0) + np.eye(rank) * (np.abs(k).sum(axis=2, keepdims=True) + 10.0**-cond)
    lx, ok = factor_lanes(plan, k)
    assert ok.all()
    y, x = np.empty(rank * B), np.empty(rank * B)
    ymax, xmax = np.empty(B), np.empty(B)
    args = (int(p["rank"]), p["col_ptr"], p["ent_row"], lx, y, x)
    kern._inverse_bound(n, *args, ymax, xmax)
    eig = np.linalg.eigvalsh(k)
    # the bound is the computed factor's, L L^T = K + E with |E|_2 <= n (n + 1) u |K|_2 (Higham),
    # so 1 / lambda_min(L L^T) >= 1 / (lambda_min(K) + |E|); and eigvalsh's lambda_min(K) errs by a
    # small multiple of u |K|_2 (a bound that is tight, as on a diagonally dominant K, is met only
    # to those roundings)
    lam_min = eig[:, 0] + (64.0 + rank * (rank + 1)) * np.finfo(float).eps * eig[:, -1]
    assert np.all(ymax[:n] * xmax[:n] * lam_min >= 1.0)
    for i in range(n):
        one = factor_lanes(plan, k[i : i + 1])[0]
        y1, x1 = np.empty(2), np.empty(2)
        kern._inverse_bound(1, int(p["rank"]), p["col_ptr"], p["ent_row"], one, y, x, y1, x1)
        assert (y1[0], x1[0]) == (ymax[i], xmax[i])


def test_a_nearly_flat_reduced_hessian_is_proven_by_the_shifted_factor():
    """Where the inverse bound is too loose to prove ``lambda_min(K) > s``, the factor of ``K - s I``
    decides: a reduced Hessian whose smallest eigenvalue is 1.2 s (``s``: the kernel's shift, about
    1e-8) is certified and the step solves the KKT system."""
    kern = pytest.importorskip("rectipose.rectify._kernels")
    B = kern.BLOCK
    rng = np.random.default_rng(1)
    rank, m, n = 12, 3, 4
    _, g_pat = tree_problem(rng, rank, m)
    g = np.where(g_pat, rng.normal(size=(n, m, rank)), 0.0)
    v = np.linalg.svd(g, full_matrices=True)[2][:, m, :]  # a null-space direction

    def problem(eps):
        """``HZ = I - (1 - eps) v v^T`` (reduced eigenvalue ``eps``), the kernel's ``rho``, ``s``, ``K``."""
        hz = np.eye(rank) - (1.0 - eps)[:, None, None] * v[:, :, None] * v[:, None, :]
        gram = g @ np.swapaxes(g, 1, 2)
        pivots = np.diagonal(np.linalg.cholesky(gram), axis1=1, axis2=2)
        rho = (1.0 + np.abs(np.diagonal(hz, axis1=1, axis2=2)).max(axis=1)) / (pivots**2).min(axis=1)
        trace = np.trace(gram, axis1=1, axis2=2)
        frobenius = np.sqrt((hz**2).sum(axis=(1, 2)))
        rounding = 4.0 * rank * (rank + 1) * 2.0**-53
        shift = 1e-8 + 1e-10 * (1.0 + frobenius) + rounding * (frobenius + rho * trace)
        return hz, shift, hz + rho[:, None, None] * (np.swapaxes(g, 1, 2) @ g)

    _, shift, _ = problem(np.full(n, 1e-8))
    hz, shift, k = problem(1.2 * shift)
    plan = elimination_plan(np.ones((rank, rank), dtype=bool), g_pat)
    eig, _ = reduced_min_eig(hz, g)
    np.testing.assert_allclose(eig, 1.2 * shift, rtol=1e-3)
    # the bound alone does not prove lambda_min(K) > s here, but K - s I is positive definite
    p = unpack(plan)
    lx, _ = factor_lanes(plan, k)
    y, x, ymax, xmax = np.empty(rank * B), np.empty(rank * B), np.empty(B), np.empty(B)
    kern._inverse_bound(n, rank, p["col_ptr"], p["ent_row"], lx, y, x, ymax, xmax)
    assert np.all(shift * ymax[:n] * xmax[:n] > 1.0)
    assert np.all(np.linalg.eigvalsh(k)[:, 0] > 1.1 * shift)
    z, c = rng.normal(size=(n, rank)), rng.normal(size=(n, m))
    dz, lam, ok, out = run_step(hz, g, z, c, plan)
    assert ok.all() and out == 0
    sol = kkt_solution(hz, g, z, c)
    scale = np.abs(sol[:, :rank]).max()
    np.testing.assert_allclose(dz, sol[:, :rank], rtol=0, atol=1e-6 * scale)


@given(seed=st.integers(0, 2**32 - 1), rank=st.integers(2, 30), m=st.integers(1, 8))
def test_the_plans_gram_matrix_has_the_dense_ones_bits(seed, rank, m):
    """``G G^T`` over the columns two rows share is the dense sum bit for bit (the skipped products
    are exact zeros), in a block and one posture alone; and it is NumPy's to rounding."""
    kern = pytest.importorskip("rectipose.rectify._kernels")
    B = kern.BLOCK
    rng = np.random.default_rng(seed)
    hz, g_pat = tree_problem(rng, rank, m)
    plan = elimination_plan(hz, g_pat)
    n = 9
    g = np.where(g_pat, rng.normal(size=(n, m, rank)), 0.0)
    gb = blocked(g)
    dense, sparse, alone = (np.zeros(m * m * B) for _ in range(3))
    kern._gram(n, m, rank, gb, dense)
    kern._gram_plan(n, m, rank, gb, sparse, plan)
    lower = np.tril_indices(m)
    got = unblocked(sparse, n, (m, m))[:, lower[0], lower[1]]
    np.testing.assert_array_equal(got, unblocked(dense, n, (m, m))[:, lower[0], lower[1]])
    ref = (g @ np.swapaxes(g, 1, 2))[:, lower[0], lower[1]]
    np.testing.assert_allclose(got, ref, rtol=1e-13, atol=1e-13 * np.abs(ref).max())
    for i in range(n):
        kern._gram_plan(1, m, rank, blocked(g[i : i + 1]), alone, plan)
        np.testing.assert_array_equal(unblocked(alone, 1, (m, m))[0][lower], got[i])


@pytest.mark.parametrize("full", [False, True], ids=["diagonal", "full"])
@pytest.mark.parametrize("n", [1, 37])
def test_the_packed_hessian_is_the_dense_one_at_the_factors_entries_bit_for_bit(rng, full, n):
    """``_packed_hessian`` (HZ = I + L^T H L at the plan's entries only) gives ``_lagrangian_hessian``'s
    dense HZ there, bit for bit, for one posture (scalar statements) and a block, with a diagonal and a
    full covariance on the whole body; ``_unpack_hessian`` gives the whole dense HZ back."""
    kern = pytest.importorskip("rectipose.rectify._kernels")
    from rectipose import models
    from rectipose.rectify import fast

    B = kern.BLOCK
    body = models.whole_body()
    sd = np.where(body.is_slide, 20.0, 0.15)
    corr = 0.3 ** np.abs(np.subtract.outer(np.arange(body.dof), np.arange(body.dof)))
    cov = corr * np.outer(sd, sd) if full else np.diag(sd**2)
    pts = body.forward(np.zeros(body.dof))
    target = {p: pts[body.point_names.index(p)] for p in ("right_hand", "left_hand", "left_ankle")}
    prep = fast._prepare(body, np.zeros(body.dof), target, cov, None, None, None)
    kernel, args = fast._kernel_args(kern, prep, "exact", body.dim, 1, None)
    a = dict(zip(list(kernel.py_func.__code__.co_varnames)[3:], args))
    plan, dof, rank = a["plan"], body.dof, a["rank"]
    assert plan.shape[0] > 0 and a["l_diag"] == (not full)
    # H: symmetric, nonzero where some constrained point is moved by both coordinates
    moved = body.moves[prep.point_idx].astype(int)
    coupled = (moved.T @ moved) > 0
    h = rng.normal(size=(n, dof, dof))
    h = np.where(coupled, h + np.swapaxes(h, 1, 2), 0.0)
    lists = [a[k] for k in ("tz", "tp_t", "tp_h", "tp_e")]
    lval = (a["l_row"], a["l_val"], a["l_diag"])
    T, HZ = np.zeros(dof * rank * B), np.full(rank * rank * B, np.nan)
    kern._lagrangian_hessian(n, dof, rank, blocked(h), *lists, a["hp_o"], a["hp_t"], a["hp_e"], *lval, T, HZ)
    nnz = int(plan[2])
    HK = np.full(nnz * B, np.nan)
    T2 = np.zeros(dof * rank * B)
    kern._packed_hessian(
        n, dof, rank, blocked(h), *lists, a["hp_c"], a["hp_t"], a["hp_e"], *lval, plan, T2, HK
    )
    dense = unblocked(HZ, n, (rank * rank,))
    ent_src = unpack(plan)["ent_src"]
    np.testing.assert_array_equal(unblocked(HK, n, (nnz,)), dense[:, ent_src])
    # and NumPy's I + L^T H L (l_row, l_col, l_val: the factor's nonzeros)
    fac = np.zeros((dof, rank))
    fac[a["l_row"], a["l_col"]] = a["l_val"]
    ref = np.eye(rank) + np.swapaxes(fac, 0, 1)[None] @ h @ fac[None]
    np.testing.assert_allclose(dense.reshape(n, rank, rank), ref, rtol=0, atol=1e-12 * np.abs(ref).max())
    HZ2 = np.full(rank * rank * B, np.nan)
    kern._unpack_hessian(n, rank, plan, HK, HZ2)
    np.testing.assert_array_equal(unblocked(HZ2, n, (rank * rank,)), dense)
