"""Tree linkages: structure, forward kinematics, derivatives, I/O, rectification (issue 13)."""

import _kinematics_main as main_kin
import numpy as np
import pytest
from _linkages import random_cov, random_linkage, random_tree
from hypothesis import given
from hypothesis import strategies as st
from scipy.optimize import minimize
from scipy.spatial.transform import Rotation

import rectipose
from rectipose import Linkage, Segment, covariance, kinematics, rectify
from rectipose.rectify.problem import linkage_problem

seeds = st.integers(0, 2**32 - 1)
dims = st.sampled_from([2, 3])


# ---------------------------------------------------------------------------- references
def reference_points(linkage, theta, lengths=None):
    """Forward kinematics of one posture, plainly: walk up the parents of each point, then compose
    scipy Rotations and translations from the root down that path."""
    lengths = linkage.lengths if lengths is None else lengths
    first = np.cumsum([0] + [s.dof for s in linkage.segments])
    out = [np.asarray(linkage.root_position, dtype=float).copy()]
    for j in range(1, linkage.n_points):
        path = []
        i = j - 1
        while True:
            path.append(i)
            parent = linkage.parents[i]
            if parent == 0:
                break
            i = parent - 1
        rot = Rotation.from_matrix(linkage.root_rotation)
        pos = np.asarray(linkage.root_position, dtype=float).copy()
        for i in reversed(path):
            seg = linkage.segments[i]
            rot = rot * Rotation.from_matrix(seg.offset)
            k = first[i]
            for axis in seg._slides:
                pos = pos + rot.apply(theta[k] * axis)
                k += 1
            for axis in seg._axes:
                rot = rot * Rotation.from_rotvec(theta[k] * axis)
                k += 1
            pos = pos + rot.apply(lengths[i] * seg.direction)
        out.append(pos)
    return np.array(out)


def random_coordinates(rng, linkage, n=None):
    shape = (linkage.dof,) if n is None else (n, linkage.dof)
    th = rng.uniform(-2.0, 2.0, size=shape)
    return np.where(linkage.is_slide, th * linkage.scale / 4, th)


def fd_steps(linkage):
    """Central-difference step per coordinate: 1e-6 rad for angles, 1e-6 of the size for slides."""
    return np.where(linkage.is_slide, 1e-6 * max(linkage.scale, 1.0), 1e-6)


# ---------------------------------------------------------------------------- structure
def test_serial_chain_is_the_tree_whose_parent_of_segment_i_is_point_i():
    arm = rectipose.models.seated_reach()
    np.testing.assert_array_equal(arm.parents, np.arange(arm.n_segments))
    assert not arm.is_tree and not arm.has_slides and not arm.placed_root and arm.is_serial_rotational
    assert arm.coordinate_names == arm.angle_names and arm.slide_names == []
    assert not arm.is_slide.any()


def floating_tree():
    """A planar-ish 3-D pelvis floating with 3 slides + 3 rotations, two legs branching."""
    return Linkage(
        [
            Segment(
                "pelvis",
                "pelvis_centre",
                0.0,
                axes="ZXY",
                slides="XYZ",
                slide_limits=[[-500, 500], [-500, 500], [0, 1200]],
            ),
            Segment("left_hip", "left_hip_centre", 90.0, direction=(0, 0, 1), axes=""),
            Segment("left_thigh", "left_knee", 420.0, direction=(0, -1, 0), axes="ZXY"),
            Segment(
                "right_hip", "right_hip_centre", 90.0, direction=(0, 0, -1), axes="", parent="pelvis_centre"
            ),
            Segment("right_thigh", "right_knee", 420.0, direction=(0, -1, 0), axes="ZXY"),
        ],
        root="world",
        name="legs",
    )


def test_tree_structure_names_and_repr():
    legs = floating_tree()
    assert legs.dof == 12 and legs.is_tree and legs.has_slides
    assert legs.slide_names == ["pelvis_t0", "pelvis_t1", "pelvis_t2"]
    assert legs.angle_names[:3] == ["pelvis_0", "pelvis_1", "pelvis_2"]
    assert legs.coordinate_names[:6] == [
        "pelvis_t0",
        "pelvis_t1",
        "pelvis_t2",
        "pelvis_0",
        "pelvis_1",
        "pelvis_2",
    ]
    np.testing.assert_array_equal(legs.is_slide, [True] * 3 + [False] * 9)
    np.testing.assert_array_equal(legs.parents, [0, 1, 2, 1, 4])
    assert legs.leaves == ["left_knee", "right_knee"]
    assert "tree: 2 leaves" in repr(legs) and "slides=3" in repr(legs)
    np.testing.assert_array_equal(legs.limits[2], [0, 1200])
    # angle_vector: any coordinate, degrees only for the angles
    q = legs.angle_vector({"pelvis_t2": 900.0, "pelvis_0": 90.0, "right_thigh_1": 30.0}, degrees=True)
    assert (
        q[2] == 900.0
        and q[3] == pytest.approx(np.pi / 2)
        and q[legs.coordinate_names.index("right_thigh_1")] == (pytest.approx(np.pi / 6))
    )
    assert legs.coordinate_units() == ["mm"] * 3 + ["deg"] * 9


def test_bad_trees_raise_valueerror_naming_the_problem():
    a = Segment("a", "p1", 1.0)
    with pytest.raises(ValueError, match=r"parent of segment 1 \('b'\).*'p2'.*later point.*\['r', 'p1'\]"):
        Linkage([a, Segment("b", "p2", 1.0, parent="p2")], root="r")
    with pytest.raises(ValueError, match=r"cycle cannot be written.*'p3' \(a later point\)"):
        Linkage([a, Segment("b", "p2", 1.0, parent="p3"), Segment("c", "p3", 1.0)], root="r")
    with pytest.raises(ValueError, match=r"'nowhere' \(no such point\): valid parents are \['r', 'p1'\]"):
        Linkage([a, Segment("b", "p2", 1.0, parent="nowhere")], root="r")
    with pytest.raises(ValueError, match=r"unique point names.*'p1'"):
        Linkage([a, Segment("b", "p1", 1.0, parent="r")], root="r")
    with pytest.raises(ValueError, match=r"unique coordinate .*'x'"):
        Linkage([Segment("a", "p1", 1.0, angles=["x"], slides="X", slide_names=["x"])], root="r")
    with pytest.raises(ValueError, match=r"slides in the xy plane.*'a'"):
        Linkage([Segment("a", "p1", 1.0, slides="Z")], dim=2)
    with pytest.raises(ValueError, match=r"root_rotation about Z only"):
        Linkage([a], dim=2, root_rotation=Rotation.from_euler("X", 0.3).as_matrix())
    with pytest.raises(ValueError, match=r"root_position of shape \(2,\)"):
        Linkage([a], dim=2, root_position=[1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match=r"at least one angle or slide"):
        Linkage([Segment("a", "p1", 1.0, axes="")])
    with pytest.raises(ValueError, match=r"slide_limits of shape \(1, 2\) in segment 'a'"):
        Segment("a", "p1", 1.0, slides="X", slide_limits=[[0, 1], [0, 1]])
    with pytest.raises(ValueError, match=r"parent \(a point name"):
        Segment("a", "p1", 1.0, parent=3)


# ---------------------------------------------------------------------------- kinematics
@given(seed=seeds)
def test_serial_chains_give_bit_for_bit_the_chain_only_results(seed):
    """The tree code gives serial chains exactly (assert_array_equal) what kinematics.py did before trees."""
    rng = np.random.default_rng(seed)
    linkage = random_linkage(rng, int(rng.choice([2, 3])))
    n = 7
    theta = rng.uniform(-3, 3, size=(n, linkage.dof))
    lengths = linkage.lengths * rng.uniform(0.5, 1.5, size=(n, linkage.n_segments))
    pts, axes = kinematics.chain(linkage, theta, lengths)
    ref_pts, ref_axes = main_kin.chain(linkage, theta, lengths)
    np.testing.assert_array_equal(pts, ref_pts)
    np.testing.assert_array_equal(axes, ref_axes)
    for j in range(linkage.n_points):
        jac = kinematics.point_jacobian(linkage, pts, axes, j)
        ref_jac = main_kin.point_jacobian(linkage, ref_pts, ref_axes, j)
        np.testing.assert_array_equal(jac, ref_jac)
        lam = rng.normal(size=(n, 3))
        np.testing.assert_array_equal(
            kinematics.point_hessian_dot(linkage, axes, jac, j, lam),
            main_kin.point_hessian_dot(linkage, ref_axes, ref_jac, j, lam),
        )
    np.testing.assert_array_equal(
        kinematics.point_jacobians_of(linkage, lengths)(theta),
        main_kin.point_jacobians_of(linkage, lengths)(theta),
    )


@given(seed=seeds, dim=dims)
def test_tree_forward_matches_scipy_rotation_products_along_the_path(seed, dim):
    rng = np.random.default_rng(seed)
    linkage = random_tree(rng, dim)
    theta = random_coordinates(rng, linkage, 4)
    lengths = linkage.lengths * rng.uniform(0.5, 1.5, size=(4, linkage.n_segments))
    got = linkage.forward(theta, lengths)
    tol = 1e-12 * (linkage.scale + np.abs(linkage.root_position).sum() + np.abs(theta).sum())
    for n in range(4):
        ref = reference_points(linkage, theta[n], lengths[n])
        np.testing.assert_allclose(got[n], ref[:, :dim], rtol=0, atol=tol)


@given(seed=seeds, dim=dims)
def test_tree_jacobians_match_central_differences_and_vanish_off_the_path(seed, dim):
    rng = np.random.default_rng(seed)
    linkage = random_tree(rng, dim)
    theta = random_coordinates(rng, linkage)
    h = fd_steps(linkage)
    scale = max(linkage.scale, 1.0)
    for j, name in enumerate(linkage.point_names):
        jac = linkage.jacobian(theta, name)
        fd = np.empty_like(jac)
        for k in range(linkage.dof):
            e = np.zeros(linkage.dof)
            e[k] = h[k]
            fd[:, k] = (linkage.forward(theta + e)[j] - linkage.forward(theta - e)[j]) / (2 * h[k])
        np.testing.assert_allclose(jac, fd, rtol=0, atol=1e-6 * scale)
        # exactly zero for the coordinates not on the point's path to the root
        off = ~linkage.moves[j]
        assert np.all(jac[:, off] == 0.0)
        # ... and the others are those of the segments on the path
        path = set()
        i = j - 1
        while i >= 0:
            path.add(i)
            i = linkage.parents[i] - 1
        np.testing.assert_array_equal(
            linkage.moves[j], [linkage.dof_segment[k] in path for k in range(linkage.dof)]
        )


@given(seed=seeds, dim=dims)
def test_tree_hessian_contraction_matches_differences_of_the_jacobian(seed, dim):
    """sum_i lam_i d2 P_i/dq_k dq_l from point_hessian_dot against central differences of lam . J."""
    rng = np.random.default_rng(seed)
    linkage = random_tree(rng, dim)
    theta = random_coordinates(rng, linkage)
    lens = linkage.lengths[None]
    h = fd_steps(linkage)

    def jac(th, j):
        pts, axes = kinematics.chain(linkage, th[None], lens)
        return kinematics.point_jacobian(linkage, pts, axes, j)

    pts, axes = kinematics.chain(linkage, theta[None], lens)
    for j in range(linkage.n_points):
        lam = rng.normal(size=(1, 3))
        if dim == 2:
            lam[:, 2] = 0.0
        got = kinematics.point_hessian_dot(
            linkage, axes, kinematics.point_jacobian(linkage, pts, axes, j), j, lam
        )[0]
        fd = np.empty((linkage.dof, linkage.dof))
        for l_ in range(linkage.dof):
            e = np.zeros(linkage.dof)
            e[l_] = h[l_]
            d = (jac(theta + e, j) - jac(theta - e, j))[0] / (2 * h[l_])  # (3, dof): d J[:, k] / dq_l
            fd[:, l_] = lam[0] @ d
        np.testing.assert_allclose(got, fd, rtol=0, atol=1e-5 * max(linkage.scale, 1.0))
        np.testing.assert_array_equal(got, got.T)


def test_kinematics_does_not_import_linkage_at_runtime():
    import ast
    import inspect

    tree = ast.parse(inspect.getsource(kinematics))
    runtime = [
        node
        for node in tree.body
        if isinstance(node, (ast.Import, ast.ImportFrom)) and "linkage" in ast.dump(node)
    ]
    assert runtime == []


def test_axes_without_origins_on_a_sliding_linkage_raise():
    legs = floating_tree()
    pts, axes = kinematics.chain(legs, np.zeros((1, legs.dof)), legs.lengths[None])
    with pytest.raises(ValueError, match="joint origins"):
        kinematics.point_jacobian(legs, pts, np.array(axes), 2)


# ---------------------------------------------------------------------------- I/O
def assert_same_data(a, b, where="model"):
    """Equal plain data, numbers to 1e-15 relative (axes are renormalised on reading)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and sorted(a) == sorted(b), (where, sorted(a), sorted(b))
        for key in a:
            assert_same_data(a[key], b[key], f"{where}.{key}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same_data(x, y, f"{where}[{i}]")
    elif isinstance(a, float):
        assert a == pytest.approx(b, rel=1e-15, abs=1e-15), where
    else:
        assert a == b, where


@given(seed=seeds, dim=dims)
def test_to_dict_from_dict_round_trip_of_random_trees(seed, dim):
    rng = np.random.default_rng(seed)
    linkage = random_tree(rng, dim)
    back = Linkage.from_dict(linkage.to_dict())
    assert_same_data(back.to_dict(), linkage.to_dict())
    np.testing.assert_array_equal(back.parents, linkage.parents)
    np.testing.assert_array_equal(back.is_slide, linkage.is_slide)
    theta = random_coordinates(rng, linkage, 3)
    np.testing.assert_allclose(
        back.forward(theta), linkage.forward(theta), rtol=0, atol=1e-12 * linkage.scale + 1e-12
    )


def test_toml_example_tree_round_trips_and_places_its_root(tmp_path):
    import pathlib

    path = pathlib.Path(__file__).parents[1] / "examples" / "tree_floating.toml"
    body = Linkage.from_toml(path)
    assert body.is_tree and body.has_slides and len(body.leaves) >= 2
    assert_same_data(Linkage.from_dict(body.to_dict()).to_dict(), body.to_dict())
    q = np.zeros(body.dof)
    np.testing.assert_allclose(body.forward(q)[0], body.root_position[: body.dim])


@pytest.mark.parametrize(
    ("segment", "message"),
    [
        ({"parent": 3}, r"key 'parent' in segment 1 \('b'\)"),
        ({"slides": 5}, r"key 'slides' in segment 1 \('b'\)"),
        ({"slides": "X", "slide_names": [1]}, r"key 'slide_names' in segment 1 \('b'\)"),
        ({"slides": "X", "slide_limits": "wide"}, r"key 'slide_limits' in segment 1 \('b'\)"),
        ({"slides": "X", "slide_limits": [[0, 1], [2, 3]]}, r"segment 1 \('b'\).*slide_limits of shape"),
        ({"parent": "b_end"}, r"parent of segment 1 \('b'\).*later point"),
        ({"slides": "Q"}, r"slides of segment 'b'"),
    ],
)
def test_from_dict_checks_tree_keys(segment, message):
    data = {
        "root": "r",
        "segment": [
            {"name": "a", "point": "a_end", "length": 1.0},
            {"name": "b", "point": "b_end", "length": 1.0, **segment},
        ],
    }
    with pytest.raises(ValueError, match=message):
        Linkage.from_dict(data)


@pytest.mark.parametrize(
    ("top", "message"),
    [
        ({"root_position": [1, 2]}, r"3 finite numbers for model key 'root_position'"),
        ({"root_rotation": [[1, 0], [0, 1]]}, r"3x3 rotation matrix .*'root_rotation'"),
        ({"root_euler": "ZQ"}, r"'root_euler'"),
        ({"root_deg": [1.0]}, r"key 'root_euler' with 'root_deg'"),
        ({"root_euler": "ZX", "root_deg": [1.0]}, r"2 finite angle\(s\) in degrees for key 'root_deg'"),
        ({"root_euler": "Z", "root_rotation": np.eye(3).tolist()}, r"one of 'root_rotation' or 'root_euler'"),
    ],
)
def test_from_dict_checks_root_placement_keys(top, message):
    data = {"root": "r", **top, "segment": [{"name": "a", "point": "a_end", "length": 1.0}]}
    with pytest.raises(ValueError, match=message):
        Linkage.from_dict(data)


def test_root_euler_places_the_root_frame():
    data = {
        "root": "r",
        "root_position": [1.0, 2.0, 3.0],
        "root_euler": "Z",
        "root_deg": 90.0,
        "segment": [
            {"name": "a", "point": "a_end", "length": 2.0, "axes": ""},
            {"name": "b", "point": "b_end", "length": 1.0, "slides": "X", "axes": ""},
        ],
    }
    link = Linkage.from_dict(data)
    np.testing.assert_allclose(link.forward([0.5]), [[1, 2, 3], [1, 4, 3], [1, 5.5, 3]], atol=1e-12)


# ---------------------------------------------------------------------------- rectify
def branch_targets(rng, linkage):
    """A reachable posture and targets on two different leaves (branches) of a tree."""
    true = random_coordinates(rng, linkage) * 0.5
    pts = linkage.forward(true)
    leaves = list(linkage.leaves)[:2]
    return true, {p: pts[linkage.point_index(p)] for p in leaves}


def scaled_cov(rng, linkage, kind):
    cov = random_cov(rng, linkage.dof, kind)
    s = np.where(linkage.is_slide, 0.1 * linkage.scale, 1.0)
    return cov * np.outer(s, s)


def two_branch_case(seed, kind):
    """A random 3-D tree with at least two leaves and 8 coordinates, targets on two branches, a
    covariance and a prediction off the true posture (None if no such tree came up)."""
    rng = np.random.default_rng(seed)
    linkage = None
    for _ in range(20):
        cand = random_tree(rng, 3, int(rng.integers(3, 7)))
        if len(cand.leaves) >= 2 and cand.dof >= 8:
            linkage = cand
            break
    if linkage is None:
        return None
    true, target = branch_targets(rng, linkage)
    cov = scaled_cov(rng, linkage, kind)
    step = np.where(linkage.is_slide, 0.02 * linkage.scale, 0.15)
    pred = true + step * rng.standard_normal(linkage.dof)
    return linkage, pred, target, cov


def slsqp(linkage, pred, target, cov):
    """scipy SLSQP on the Mahalanobis distance subject to the targets; (result, its miss)."""
    names = list(target)
    inv = np.linalg.inv(cov)

    def miss(t):
        p = linkage.forward(t)
        return np.concatenate([p[linkage.point_index(n)] - target[n] for n in names])

    sl = minimize(
        lambda t: (t - pred) @ inv @ (t - pred),
        pred,
        method="SLSQP",
        constraints={"type": "eq", "fun": miss},
        options={"ftol": 1e-14, "maxiter": 500},
    )
    return sl, float(np.linalg.norm(miss(sl.x)))


@given(seed=seeds, kind=st.sampled_from(["diag", "full"]))
def test_rectify_tree_with_targets_on_two_branches(seed, kind):
    """Paper and exact (NumPy) on random 3-D trees with two leaves constrained: both meet the targets; the
    exact optimum satisfies the KKT conditions and is never worse than SLSQP from the same start by more
    than a relative 1e-6 (rows with a near-singular constraint Jacobian skipped, as in test_rectify)."""
    case = two_branch_case(seed, kind)
    if case is None:
        return
    linkage, pred, target, cov = case
    names = list(target)
    jac = np.concatenate([linkage.jacobian(pred, p) for p in names]) @ covariance.factor(cov)
    sv = np.linalg.svd(jac, compute_uv=False)
    if sv.size < 6 or not sv[0] > 0 or sv[-1] < 0.1 * sv[0]:  # (a target no coordinate moves: skipped)
        return
    tol = 1e-9 * linkage.scale
    for method in ("paper", "exact"):
        res = rectify(linkage, pred, target, cov, method=method, backend="numpy")
        if method == "paper" and not res.converged:
            continue
        assert res.converged, (method, res.status)
        pts = linkage.forward(res.theta)
        for p in names:
            np.testing.assert_allclose(pts[linkage.point_index(p)], target[p], rtol=0, atol=tol)
    exact = rectify(linkage, pred, target, cov, method="exact", backend="numpy")
    fac = covariance.factor(cov)
    z = np.linalg.lstsq(fac, exact.theta - pred, rcond=None)[0]
    g = np.concatenate([linkage.jacobian(exact.theta, p) for p in names]) @ fac
    lam = np.linalg.lstsq(g.T, -z, rcond=None)[0]
    assert np.linalg.norm(z + g.T @ lam) <= 1e-7 * max(np.linalg.norm(z), 1e-12)
    sl, sl_miss = slsqp(linkage, pred, target, cov)
    if sl.success and sl_miss < 1e-7 * linkage.scale:
        assert float(exact.distance) ** 2 <= sl.fun * (1 + 1e-6) + 1e-12


def test_problem_hessian_of_a_sliding_tree_matches_differences():
    """The exact method's Lagrangian Hessian (rectify.problem): floating pelvis, two knee targets."""
    legs = floating_tree()
    rng = np.random.default_rng(3)
    theta = legs.angle_vector({"pelvis_t1": 900.0}) + np.where(
        legs.is_slide, 0.0, rng.normal(0, 0.3, legs.dof)
    )
    pts = legs.forward(theta)
    target = {"left_knee": pts[3], "right_knee": pts[5]}
    problem, _, _ = linkage_problem(legs, theta, target, np.eye(legs.dof))
    lam = rng.normal(size=(1, 6))
    got = problem.hessian(theta[None], np.array([0]), lam)[0]
    h = fd_steps(legs)
    fd = np.empty_like(got)
    for k in range(legs.dof):
        e = np.zeros(legs.dof)
        e[k] = h[k]
        jp = np.concatenate([legs.jacobian(theta + e, p) for p in target])
        jm = np.concatenate([legs.jacobian(theta - e, p) for p in target])
        fd[:, k] = lam[0] @ (jp - jm) / (2 * h[k])
    np.testing.assert_allclose(got, fd, rtol=0, atol=1e-5 * legs.scale)


def test_fast_path_serves_trees_slides_and_placed_roots():
    """A floating tree and a placed root are served by the kernels (backend='numba' computes them),
    with the NumPy reference's answers; tests/test_fast_tree.py checks the kernels in depth."""
    from rectipose.rectify.fast import precompile, rectify_fast, unserved

    legs = floating_tree()
    rng = np.random.default_rng(5)
    theta = legs.angle_vector({"pelvis_t1": 900.0}) + np.where(
        legs.is_slide, 0.0, rng.normal(0, 0.2, (50, legs.dof))
    )
    pts = legs.forward(theta + 0.05)
    target = {"left_knee": pts[:, 3], "right_knee": pts[:, 5]}
    cov = np.diag(np.where(legs.is_slide, 100.0, 0.05))
    assert unserved(legs) == ""
    for method in ("paper", "exact"):
        fast = rectify_fast(legs, theta, target, cov, method=method, max_iter=50)
        assert fast is not None and fast._extra["backend"] == "numba"
        numba = rectify(legs, theta, target, cov, method=method, backend="numba")
        ref = rectify(legs, theta, target, cov, method=method, backend="numpy")
        assert numba._extra["backend"] == "numba" and numba._extra["fallback_rows"] < 50
        np.testing.assert_allclose(numba.theta, ref.theta, rtol=0, atol=1e-10 * legs.scale)
        np.testing.assert_array_equal(numba.status, ref.status)
    arm = rectipose.models.seated_reach()
    assert unserved(arm) == ""
    placed = Linkage(arm.segments, root=arm.root, root_position=[1.0, 0.0, 0.0])
    assert unserved(placed) == ""
    th = np.deg2rad([-15.0, 2.0, 10.0, 45.0, 10.0, 30.0, 70.0])
    goal = placed.forward(th + 0.05)[-1]
    got = rectify(placed, th, goal, backend="numba")
    ref = rectify(placed, th, goal, backend="numpy")
    assert got._extra["backend"] == "numba" and got._extra["fallback_rows"] == 0
    np.testing.assert_allclose(got.theta, ref.theta, rtol=0, atol=1e-10)
    assert unserved(object()) != ""
    assert precompile(legs, target, cov) is False  # no generated kernel for a tree: the generic one serves


def test_fit_angles_on_a_placed_branching_tree():
    rng = np.random.default_rng(11)
    for _ in range(50):
        tree = random_tree(rng, 3, 4, slides=False)
        if tree.is_tree:
            break
    theta = rng.uniform(-1, 1, size=(5, tree.dof))
    fit = tree.fit_angles(tree.forward(theta))
    assert np.all(fit.misfit < 1e-8 * tree.scale)
    np.testing.assert_allclose(fit.points, tree.forward(theta), atol=1e-7 * tree.scale)


def test_fit_angles_keeps_slides_unwrapped():
    legs = floating_tree()
    theta = legs.angle_vector({"pelvis_t1": 900.0, "left_thigh_0": 20, "right_thigh_0": -10}, degrees=True)
    fit = legs.fit_angles(legs.forward(theta), lengths=legs.lengths, theta0=theta + 0.01)
    assert fit.misfit < 1e-6 * legs.scale
    np.testing.assert_allclose(fit.points, legs.forward(theta), atol=1e-6 * legs.scale)


# ---------------------------------------------------------------------------- tables, CLI
EXAMPLE = __import__("pathlib").Path(__file__).parents[1] / "examples" / "tree_floating.toml"


def test_tables_rectify_forward_fit_on_a_toml_tree_slides_in_mm_angles_in_degrees():
    import pandas as pd

    from rectipose.tables import fit_frame, forward_frame, rectify_frame

    body = Linkage.from_toml(EXAMPLE)
    rng = np.random.default_rng(2)
    n = 6
    true = np.zeros((n, body.dof))
    true[:, body.coordinate_names.index("pelvis_ty")] = 900.0 + rng.normal(0, 20, n)
    angles = ~body.is_slide
    lo, hi = body.limits[angles, 0], body.limits[angles, 1]
    true[:, angles] = lo + (hi - lo) * rng.uniform(
        0.35, 0.65, (n, angles.sum())
    )  # inside the range of motion
    pred = true + np.where(
        body.is_slide, rng.normal(0, 15, (n, body.dof)), np.deg2rad(rng.normal(0, 3, (n, body.dof)))
    )
    shown = np.where(body.is_slide, pred, np.rad2deg(pred))  # the table: slides in mm, angles in degrees
    df = pd.DataFrame(shown, columns=list(body.coordinate_names))
    pts = body.forward(true)
    for point in ("left_ankle", "right_ankle"):
        for a, ax in enumerate("xyz"):
            df[f"{point}_target_{ax}"] = pts[:, body.point_index(point), a]
    sd = {
        "pelvis_tx": 20.0,
        "pelvis_ty": 20.0,
        "pelvis_tz": 20.0,
        "*": 3.0,
    }  # mm for slides, degrees for angles
    for method in ("paper", "exact"):
        out = rectify_frame(df, EXAMPLE, sd=sd, method=method)
        assert (out["status"] == "ok").all()
        cov = covariance.diagonal(
            [20.0 if s else 3.0 for s in body.is_slide], degrees=True, is_slide=body.is_slide
        )
        ref = rectify(
            body,
            pred,
            {p: pts[:, body.point_index(p)] for p in ("left_ankle", "right_ankle")},
            cov,
            method=method,
            backend="numpy",
        )
        got = out[[f"{c}_rectified" for c in body.coordinate_names]].to_numpy()
        np.testing.assert_allclose(
            got, np.where(body.is_slide, ref.theta, np.rad2deg(ref.theta)), rtol=1e-9, atol=1e-9
        )
        np.testing.assert_allclose(
            out[["left_ankle_x", "left_ankle_y", "left_ankle_z"]].to_numpy(),
            pts[:, body.point_index("left_ankle")],
            atol=1e-6,
        )
    # forward: slide columns in mm (never converted), angles in degrees or radians
    fwd = forward_frame(df[list(body.coordinate_names)], EXAMPLE)
    np.testing.assert_allclose(fwd["pelvis_y"], pred[:, body.coordinate_names.index("pelvis_ty")], atol=1e-9)
    rad = df[list(body.coordinate_names)].copy()
    rad[list(body.angle_names)] = np.deg2rad(rad[list(body.angle_names)])
    fwd_rad = forward_frame(rad, EXAMPLE, degrees=False)
    pcols = [f"{p}_{ax}" for p in body.point_names for ax in "xyz"]
    np.testing.assert_allclose(fwd_rad[pcols].to_numpy(), fwd[pcols].to_numpy(), atol=1e-9)
    # fit: back to the coordinates from the points (slides in mm)
    fitted = fit_frame(fwd[pcols], EXAMPLE, lengths=dict(zip(body.segment_names, body.lengths)))
    assert (fitted["status"] == "ok").all()
    np.testing.assert_allclose(
        body.forward(
            np.where(
                body.is_slide,
                fitted[list(body.coordinate_names)],
                np.deg2rad(fitted[list(body.coordinate_names)]),
            )
        ),
        body.forward(pred),
        atol=1e-6 * body.scale,
    )


def test_sd_and_covariance_file_keep_slides_in_the_length_unit(tmp_path):
    from rectipose.tables import prior

    body = Linkage.from_toml(EXAMPLE)
    cov = prior.covariance(
        body, sd={"pelvis": 10.0, "*": 2.0}
    )  # the pelvis group: 3 slides (mm) + 3 angles (deg)
    diag = np.sqrt(np.diag(cov))
    np.testing.assert_allclose(diag[:3], 10.0)
    np.testing.assert_allclose(diag[3:6], np.deg2rad(10.0))
    np.testing.assert_allclose(diag[6:], np.deg2rad(2.0))
    np.testing.assert_allclose(
        covariance.grouped(
            {"pelvis": ["pelvis_ty", "pelvis_tilt"]}, {"pelvis": 5.0}, body, degrees=True, default=1.0
        ).diagonal()[1:4],
        [25.0, 1.0, np.deg2rad(5.0) ** 2],
    )
    full = np.diag(np.where(body.is_slide, 100.0, 4.0))
    full[0, 3] = full[3, 0] = 5.0  # mm x degrees
    path = tmp_path / "cov.csv"
    path.write_text(
        ",".join(body.coordinate_names) + "\n" + "\n".join(",".join(map(str, r)) for r in full) + "\n"
    )
    got = prior.read_covariance(path, body)
    s = np.where(body.is_slide, 1.0, np.deg2rad(1.0))
    np.testing.assert_allclose(got, full * np.outer(s, s))
    np.testing.assert_allclose(covariance.full(full, degrees=True, is_slide=body.is_slide), got)
    res = np.random.default_rng(0).normal(size=(50, body.dof))
    np.testing.assert_allclose(
        covariance.from_residuals(res, degrees=True, is_slide=body.is_slide, shrinkage=None),
        covariance.from_residuals(np.where(body.is_slide, res, np.deg2rad(res)), shrinkage=None),
    )
    with pytest.raises(ValueError, match="is_slide as 14 booleans"):
        covariance.diagonal(np.ones(14), degrees=True, is_slide=[1] * 14)


def test_cli_models_lists_coordinates_with_units_and_limits(capsys):
    from rectipose.cli import main

    assert main(["models", str(EXAMPLE)]) == 0
    out = capsys.readouterr().out
    assert (
        "14 coordinates (11 angles, 3 slides), unit mm, a tree with 2 leaves (left_ankle, right_ankle)" in out
    )
    assert "slides (mm, limits):  pelvis_tx [-1000, 1000], pelvis_ty [0, 1500]" in out
    assert "angles (degrees, range of motion):  pelvis_tilt [-60, 60]" in out
    assert "right_hip=90 (rigid) from pelvis" in out


def test_cli_rectify_a_toml_tree_with_slides_in_mm(tmp_path):
    import pandas as pd

    from rectipose.cli import main

    body = Linkage.from_toml(EXAMPLE)
    theta = body.angle_vector(
        {"pelvis_ty": 900.0, "left_knee_flexion": -20.0, "right_knee_flexion": -30.0}, degrees=True
    )
    pts = body.forward(theta)
    row = {c: (v if s else np.rad2deg(v)) for c, v, s in zip(body.coordinate_names, theta, body.is_slide)}
    row["pelvis_ty"] = 880.0  # the prediction is 20 mm too low
    for point in ("left_ankle", "right_ankle"):
        row.update({f"{point}_target_{ax}": pts[body.point_index(point), a] for a, ax in enumerate("xyz")})
    src, out = tmp_path / "in.csv", tmp_path / "out.csv"
    pd.DataFrame([row]).to_csv(src, index=False)
    code = main(
        [
            "rectify",
            str(src),
            "-o",
            str(out),
            "-m",
            str(EXAMPLE),
            "--method",
            "exact",
            "-q",
            "--sd",
            "pelvis_tx=20",
            "pelvis_ty=20",
            "pelvis_tz=20",
            "1",
        ]
    )
    assert code == 0
    res = pd.read_csv(out)
    assert res["status"].tolist() == ["ok"]
    np.testing.assert_allclose(
        res[["left_ankle_x", "left_ankle_y", "left_ankle_z"]].to_numpy()[0],
        pts[body.point_index("left_ankle")],
        atol=1e-6,
    )
    assert 880.0 < res["pelvis_ty_rectified"][0] <= 900.0 + 1e-6  # mm, not converted from degrees


@pytest.mark.parametrize("seed", [152, 44150])
def test_slowly_converging_exact_rows_are_not_cut_by_a_stall_rule(seed):
    """Rows the exact method solves slowly (44 and 39 iterations, the miss rising for many of them;
    random trees, full covariance) are solved and match SLSQP: a stall rule once stopped them (at 14
    and 37 iterations) and the restart ended 'not converged' at worse distances (0.198 vs 0.1784,
    0.634 vs 0.2193). The exact method has no stall rule; out-of-reach rows skip it by certificate."""
    linkage, pred, target, cov = two_branch_case(seed, "full")
    res = rectify(linkage, pred, target, cov, method="exact", backend="numpy")
    assert res.status == "ok"
    sl, sl_miss = slsqp(linkage, pred, target, cov)
    assert sl_miss < 1e-7 * linkage.scale
    assert float(res.distance) ** 2 <= sl.fun * (1 + 1e-6)


@given(seed=seeds, dim=dims)
def test_out_of_reach_certificate_never_flags_a_reachable_target_on_trees(seed, dim):
    """The certificate that lets out-of-reach rows skip the method (rectify.problem) never flags a
    target some coordinates reach, on random trees (placed roots, slides, fixed frames), whole-point
    and partial; and it flags a target beyond every path length of a tree without slides."""
    from rectipose.rectify.problem import linkage_problem

    rng = np.random.default_rng(seed)
    linkage = random_tree(rng, dim)
    theta = random_coordinates(rng, linkage, 6)
    pts = linkage.forward(theta)
    j = int(rng.integers(1, linkage.n_points))
    name = linkage.point_names[j]
    axis = "xyz"[int(rng.integers(0, dim))]
    targets = [{name: {axis: pts[:, j, "xyz".index(axis)]}}]
    if dim <= linkage.dof:
        targets.append({name: pts[:, j]})
    for target in targets:
        problem, _, _ = linkage_problem(linkage, theta, target)
        assert not problem.out_of_reach.any()
    if not linkage.has_slides and dim <= linkage.dof:
        far = linkage.root_position[:dim] + 3.0 * (linkage.scale + 1.0) * np.eye(dim)[0]
        problem, _, _ = linkage_problem(linkage, theta, {name: far})
        assert problem.out_of_reach.all()


@pytest.mark.parametrize("method", ["paper", "exact"])
@pytest.mark.parametrize("limits", [None, [[-3.0, 3.0], [-3.0, 3.0]]])
def test_target_already_met_on_a_point_no_coordinate_moves_is_ok(method, limits):
    """A prediction that already hits the target comes back unchanged, "ok", even when the target
    is on a fixed frame's point (its Jacobian rows are zero, so the constraint Jacobian is
    singular): distance 0 is the global minimum. The exact method once said "singular" here,
    the paper method "ok"; a missed target on such a point is out of reach for both."""
    linkage = Linkage(
        [Segment("base", "fixed", 100.0, axes=""), Segment("arm", "tip", 200.0, axes="ZZ", parent="root")],
        dim=2,
    )
    theta = np.array([0.3, 0.2])
    fixed = linkage.forward(theta)[linkage.point_index("fixed")]
    lim = None if limits is None else np.array(limits)
    res = rectify(linkage, theta, {"fixed": fixed}, method=method, limits=lim, backend="numpy")
    assert res.status == "ok" and res.iterations == 0
    np.testing.assert_array_equal(res.theta, theta)
    off = rectify(linkage, theta, {"fixed": fixed + 1.0}, method=method, limits=lim, backend="numpy")
    assert off.status == ("out of reach" if limits is None else "infeasible within limits")
