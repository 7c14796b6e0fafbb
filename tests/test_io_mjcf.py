"""MJCF models read through MuJoCo's compiler agree with MuJoCo's own kinematics (data.xpos, mj_jacBody)."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

import rectipose
from rectipose.io import mjcf

mujoco = pytest.importorskip("mujoco")

from _mujoco_jacobian import theta_jacobian  # noqa: E402

DATA = Path(__file__).parent / "data"
HUMANOID = DATA / "humanoid.xml"


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_path(str(HUMANOID))


@pytest.fixture(scope="module")
def linkage(model):
    return rectipose.Linkage.from_mjcf(model)


def _postures(linkage, n, seed):
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(linkage.limits[:, 0]), linkage.limits[:, 0], -np.pi)
    hi = np.where(np.isfinite(linkage.limits[:, 1]), linkage.limits[:, 1], np.pi)
    return rng.uniform(lo, hi, (n, linkage.dof))


def _mujoco_xpos(model, qpos):
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)  # (mj_jacBody's inputs)
    return data.xpos.copy(), data


def _body(model, b):
    return mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b)


def test_points_and_coordinates_follow_the_file(model, linkage):
    bodies = [_body(model, b) for b in range(model.nbody)]
    assert linkage.root == "world"
    named = [p for p in linkage.point_names if "." not in p]
    assert named == bodies  # one point per body, in body order, and only auxiliary points besides
    assert all(p.rsplit(".", 1)[0] in bodies for p in linkage.point_names if "." in p)
    expected = []
    for j in range(model.njnt):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j)
        kind = model.jnt_type[j]
        if kind == mujoco.mjtJoint.mjJNT_FREE:
            expected += [f"{name}_t{a}" for a in "xyz"] + [f"{name}_r{a}" for a in "xyz"]
        elif kind == mujoco.mjtJoint.mjJNT_BALL:
            expected += [f"{name}_r{a}" for a in "xyz"]
        else:
            expected.append(name)
    assert list(linkage.coordinate_names) == expected  # MuJoCo's qpos order
    assert linkage.unit == "m" and linkage.name == "test_humanoid"
    slides = [n for n in expected if n.endswith("_slide") or n.startswith("root_t")]
    assert list(linkage.slide_names) == slides


def test_limits_are_the_files(model, linkage):
    for j in range(model.njnt):
        if model.jnt_type[j] in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
            k = linkage.coordinate_names.index(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j))
            want = model.jnt_range[j] if model.jnt_limited[j] else [-np.inf, np.inf]
            np.testing.assert_array_equal(linkage.limits[k], want)
    k = linkage.coordinate_names.index("hip_r_x")  # from the "hip" class, degrees in the file
    np.testing.assert_allclose(np.rad2deg(linkage.limits[k]), [-60, 100])


def test_forward_kinematics_equals_mujoco(model, linkage):
    theta = _postures(linkage, 25, 1)
    points = linkage.forward(theta)
    index = [linkage.point_names.index(_body(model, b)) for b in range(model.nbody)]
    size = max(1.0, linkage.scale)
    for th, pts in zip(theta, points):
        xpos, _ = _mujoco_xpos(model, mjcf.qpos_from_theta(model, th))
        np.testing.assert_allclose(pts[index], xpos, rtol=0, atol=1e-12 * size)


def test_jacobians_equal_mj_jacbody(model, linkage):
    # hinge and slide columns are mj_jacBody's; ball and free joints' Euler-angle columns are its
    # body-frame angular-velocity columns times the Euler rates (tests/_mujoco_jacobian.py)
    for th in _postures(linkage, 4, 2):
        _, data = _mujoco_xpos(model, mjcf.qpos_from_theta(model, th))
        for b in range(1, model.nbody):
            ours = linkage.jacobian(th, _body(model, b))
            np.testing.assert_allclose(ours, theta_jacobian(model, data, th, b), rtol=0, atol=1e-12)


def test_euler_columns_equal_differences_of_mujoco_positions(model, linkage):
    th = _postures(linkage, 1, 8)[0]
    hand, h = model.body("hand_l").id, 1e-6
    ours = linkage.jacobian(th, "hand_l")
    for k in [*range(3, 6), *range(9, 12)]:  # the free joint's and the neck's Euler angles
        step = np.zeros(linkage.dof)
        step[k] = h
        up, _ = _mujoco_xpos(model, mjcf.qpos_from_theta(model, th + step))
        down, _ = _mujoco_xpos(model, mjcf.qpos_from_theta(model, th - step))
        np.testing.assert_allclose(ours[:, k], (up[hand] - down[hand]) / (2 * h), atol=1e-8)


def test_qpos_conversions_invert_each_other(model, linkage):
    theta = _postures(linkage, 10, 3)
    theta[:, 3:6] = np.clip(theta[:, 3:6], -1.2, 1.2)  # away from the Euler singularity (ry = 90 deg)
    theta[:, 9:12] = np.clip(theta[:, 9:12], -1.2, 1.2)
    qpos = mjcf.qpos_from_theta(model, theta)
    assert qpos.shape == (10, model.nq)
    np.testing.assert_allclose(mjcf.theta_from_qpos(model, qpos), theta, atol=1e-12)


def test_paths_and_from_file_agree(linkage):
    for loaded in (
        rectipose.Linkage.from_mjcf(HUMANOID),
        rectipose.Linkage.from_file(HUMANOID),
        rectipose.models.load_model(str(HUMANOID)),
    ):
        assert loaded.coordinate_names == linkage.coordinate_names
        assert loaded.point_names == linkage.point_names
        np.testing.assert_array_equal(
            loaded.forward(np.full(linkage.dof, 0.3)), linkage.forward(np.full(linkage.dof, 0.3))
        )


def test_ball_cone_limit_is_dropped_with_a_warning(tmp_path):
    path = tmp_path / "ball.xml"
    path.write_text(
        '<mujoco><worldbody><body name="a"><joint name="b" type="ball" range="0 45" limited="true"/>'
        '<geom size="0.1"/></body></worldbody></mujoco>'
    )
    with pytest.warns(UserWarning, match="Ball joint 'b'.*cone limit"):
        arm = rectipose.Linkage.from_mjcf(path)
    assert list(arm.coordinate_names) == ["b_rx", "b_ry", "b_rz"] and not arm.has_limits


def test_missing_mesh_is_ignored(tmp_path):
    path = tmp_path / "mesh.xml"
    path.write_text(
        '<mujoco><asset><mesh name="m" file="no_such_mesh.stl"/></asset><worldbody>'
        '<body name="a" pos="0 0 1"><joint name="j" axis="0 1 0"/><geom type="mesh" mesh="m"/>'
        '<body name="b" pos="0.5 0 0"/></body></worldbody></mujoco>'
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        arm = rectipose.Linkage.from_mjcf(path)
    np.testing.assert_allclose(arm.forward([np.pi / 2])[-1], [0.0, 0.0, 0.5], atol=1e-15)


@pytest.mark.parametrize(
    "body, match",
    [
        ('<body name="a"><joint name="j" type="screw"/><geom size="1"/></body>', r"screw.*line 1"),
        ('<body name="a"><joint name="j" axis="0 0 0"/><geom size="1"/></body>', r"axis"),
        ('<body name="a"><joint name="j"/><geom size="1"/>', r"(?i)line number=1"),
    ],
)
def test_bad_files_name_the_file(tmp_path, body, match):
    path = tmp_path / "bad.xml"
    path.write_text(f"<mujoco><worldbody>{body}</worldbody></mujoco>")
    with pytest.raises(ValueError, match=r"Invalid MJCF file '.*bad\.xml'") as info:
        rectipose.Linkage.from_mjcf(path)
    assert "\n" not in str(info.value)
    assert __import__("re").search(match, str(info.value))


def test_a_model_without_joints_is_refused(tmp_path):
    path = tmp_path / "rigid.xml"
    path.write_text('<mujoco><worldbody><body name="a"><geom size="1"/></body></worldbody></mujoco>')
    with pytest.raises(ValueError, match="at least one angle or slide"):
        rectipose.Linkage.from_mjcf(path)
