"""The benchmark's 56-coordinate body and its MJCF converter, checked against MuJoCo's own kinematics."""

import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rectipose import Linkage, Segment, rectify
from rectipose.models import planar_arm, seated_reach, whole_body

mujoco = pytest.importorskip("mujoco")

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import _humanoid56 as humanoid  # noqa: E402
import _mjcf  # noqa: E402


def _placed_tree():
    """A small tree with all the converter handles: a placed, turned root, offsets, slides, branches."""
    off = Rotation.from_euler("ZXY", [20, -35, 50], degrees=True).as_matrix()
    return Linkage(
        [
            Segment("base", "hub", 0.0, slides=["X", (0, 1, 1)], axes="YX"),
            Segment("arm", "elbow", 300.0, direction=(1, 2, -1), axes=[(1, 1, 0), "-Z"], offset=off),
            Segment("fore", "hand", 250.0, direction=(0, -1, 0), axes="ZXY"),
            Segment("fixed", "mark", 80.0, direction=(0, 0, 1), axes=None, offset=off.T, parent="hub"),
            Segment("leg", "foot", 400.0, direction=(0, -1, 0), axes="X", slides="Z", parent="hub"),
        ],
        root="base_point",
        root_position=[100.0, -50.0, 20.0],
        root_rotation=Rotation.from_euler("XYZ", [10, 20, 30], degrees=True).as_matrix(),
        name="placed",
    )


LINKAGES = {
    "humanoid56": humanoid.humanoid56,
    "whole_body": whole_body,
    "whole_body_fixed": lambda: whole_body(floating=False),
    "seated_reach": seated_reach,
    "placed_tree": _placed_tree,
    "planar_arm": lambda: planar_arm([300.0, 250.0, 80.0]),
}


def _model(linkage):
    model = mujoco.MjModel.from_xml_string(_mjcf.to_mjcf(linkage))
    return model, mujoco.MjData(model), _mjcf.qpos_index(model, linkage)


def _postures(linkage, n, seed):
    rng = np.random.default_rng(seed)
    theta = rng.uniform(-np.pi, np.pi, (n, linkage.dof))
    theta[:, linkage.is_slide] *= 500.0 / np.pi
    return theta


def test_humanoid56_structure():
    body = humanoid.humanoid56()
    assert body.dof == 56 and int(body.is_slide.sum()) == 3
    assert whole_body().dof == 43
    assert set(whole_body().coordinate_names) < set(body.coordinate_names)
    assert len(set(body.coordinate_names)) == 56
    for point in humanoid.TARGET_POINTS + ("t6", "skull_base", "right_toe", "left_fingertip"):
        assert point in body.point_names
    # whole_body's points are where they were (the split segments keep their end points)
    base = whole_body()
    theta = _postures(body, 3, 1)
    shared = [body.coordinate_names.index(n) for n in base.coordinate_names]
    extra = np.setdiff1d(np.arange(56), shared)
    theta[:, extra] = 0.0
    pts = body.forward(theta)
    ref = base.forward(theta[:, shared])
    for j, name in enumerate(base.point_names):
        np.testing.assert_allclose(pts[:, body.point_index(name)], ref[:, j], atol=1e-9)


def test_humanoid56_covariances():
    body = humanoid.humanoid56()
    diag, full = humanoid.cov_diagonal(body), humanoid.cov_full(body)
    np.testing.assert_array_equal(np.diag(diag), np.diag(full))
    assert np.all(np.linalg.eigvalsh(full) > 0) and np.array_equal(full, full.T)
    names = body.coordinate_names
    i, j = names.index("right_shoulder_flexion"), names.index("right_elbow_flexion")
    k = names.index("left_elbow_flexion")
    assert full[i, j] > 0 and full[i, k] == 0 and full[names.index("pelvis_tx"), i] == 0
    # slides' SD in mm, angles' in radians
    assert np.sqrt(diag[0, 0]) == humanoid.SD["slide"]
    assert np.isclose(np.sqrt(diag[i, i]), np.deg2rad(humanoid.SD["shoulder"]))


def test_problem_targets_are_reachable():
    body = humanoid.humanoid56()
    cov = humanoid.cov_full(body)
    pred, targets = humanoid.problem(body, cov, 2, seed=3)
    assert pred.shape == (2, 56) and sorted(targets) == sorted(humanoid.TARGET_POINTS)
    res = rectify(body, pred, targets, cov, method="exact")
    assert np.all(res.status == "ok")
    for point, target in targets.items():
        np.testing.assert_allclose(res.points[:, body.point_index(point)], target, atol=1e-6)


@pytest.mark.parametrize("name", sorted(LINKAGES))
def test_mjcf_positions_match_mujoco(name):
    """MuJoCo's data.xpos of the converted model is rectipose's forward kinematics."""
    linkage = LINKAGES[name]()
    model, data, qidx = _model(linkage)
    assert model.nq == linkage.dof and model.nv == linkage.dof
    bodies = [model.body(b).id for b in _mjcf.body_names(linkage)]
    for theta in _postures(linkage, 6, 11):
        data.qpos[:] = 0.0
        data.qpos[qidx] = theta
        mujoco.mj_kinematics(model, data)
        expected = linkage.forward(theta)
        if linkage.dim == 2:
            expected = np.concatenate([expected, np.zeros((len(expected), 1))], axis=1)
        scale = linkage.lengths.sum() + np.abs(theta[linkage.is_slide]).sum()
        np.testing.assert_allclose(data.xpos[bodies], expected, rtol=0, atol=1e-9 * scale)


@pytest.mark.parametrize("name", ["humanoid56", "placed_tree"])
def test_mjcf_jacobians_match_mujoco(name):
    """MuJoCo's body Jacobians (what the mink constraint task uses) are rectipose's point Jacobians."""
    linkage = LINKAGES[name]()
    model, data, qidx = _model(linkage)
    jacp = np.zeros((3, model.nv))
    for theta in _postures(linkage, 3, 5):
        data.qpos[qidx] = theta
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        for point in linkage.point_names[1:]:
            mujoco.mj_jacBody(model, data, jacp, None, model.body(point).id)
            expected = linkage.jacobian(theta, point)
            np.testing.assert_allclose(jacp[:, qidx], expected, rtol=0, atol=1e-9 * linkage.lengths.sum())


def test_mjcf_rejects_a_placed_root_named_world():
    seg = [Segment("a", "tip", 1.0)]
    with pytest.raises(ValueError, match="world"):
        _mjcf.to_mjcf(Linkage(seg, root="world", root_position=[1.0, 0.0, 0.0]))
    assert "<body" in _mjcf.to_mjcf(Linkage(seg, root="world"))


def test_mink_agrees_with_exact():
    """The benchmark's mink solver reaches rectify's exact optimum (a reference we did not write)."""
    pytest.importorskip("mink")
    import _mink_ik

    body = humanoid.humanoid56()
    cov = humanoid.cov_full(body)
    pred, targets = humanoid.problem(body, cov, 2, seed=4)
    exact = rectify(body, pred, targets, cov, method="exact")
    model, _, qidx = _model(body)
    white = np.linalg.inv(np.linalg.cholesky(cov))
    white_mj = np.zeros_like(white)
    white_mj[:, qidx] = white
    tol = 1e-10 * body.lengths.sum()
    solver = _mink_ik.MinkRectifier(model, white_mj, list(humanoid.TARGET_POINTS), tol=tol, step_tol=1e-9)
    stacked = np.concatenate([targets[p] for p in humanoid.TARGET_POINTS], axis=1)
    for i in range(2):
        q0 = np.zeros(model.nq)
        q0[qidx] = pred[i]
        q, iterations, miss = solver.solve(q0, stacked[i])
        assert miss <= tol and iterations < solver.max_iter
        theta = q[qidx]
        np.testing.assert_allclose(np.linalg.norm(white @ (theta - pred[i])), exact.distance[i], rtol=1e-7)
        assert np.linalg.norm(white @ (theta - exact.theta[i])) < 1e-6


def test_bench_tree_goals():
    """The goals' verdicts: ratios to mink the right way round, bounds inclusive, n/a without mink."""
    import bench_tree

    def row(name, per_s):
        return {"name": name, "postures_per_s": per_s, "us_per_posture": 1e6 / per_s}

    rows = []
    for cov in bench_tree.COVS:
        rows += [
            row(f"tree rectify exact, {cov}, batched", 20_000.0),  # 100 x mink's 200/s: passes
            row(f"tree rectify exact, {cov}, one posture per call", 3_999.0),  # 19.995 x faster: fails
            row(f"tree rectify paper, {cov}, batched", 99_999.0),  # fails
        ]
    rows.append(row("mink 1.3 (daqp), diagonal, one posture per call", 200.0))  # none for "full"
    rows += [
        row("seated reach rectify paper, batched", 1e7),
        row("seated reach rectify exact, batched", 2.9e6),
        row("seated reach rectify paper, one posture per call", 1e6 / 20.0),
    ]
    verdicts = {g["goal"]: g["pass"] for g in bench_tree.goals(rows)}
    assert verdicts == {
        "tree exact batched, diagonal: x mink's per-posture rate": True,
        "tree exact one posture per call, diagonal: x faster than mink": False,
        "tree paper batched, diagonal": False,
        "tree exact batched, full: x mink's per-posture rate": None,
        "tree exact one posture per call, full: x faster than mink": None,
        "tree paper batched, full": False,
        "seated reach paper batched": True,
        "seated reach exact batched": False,
        "seated reach paper one posture per call": True,
    }
