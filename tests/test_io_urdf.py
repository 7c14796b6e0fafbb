"""URDF models read with the standard library agree with MuJoCo's compilation of the same file."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import rectipose

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

DATA = Path(__file__).parent / "data"
HUMANOID = DATA / "humanoid.urdf"
JOINTS = re.findall(r'<joint name="(\w+)" type="(\w+)">', HUMANOID.read_text())
MOVABLE = [name for name, kind in JOINTS if kind != "fixed"]
LINKS = re.findall(r'<link name="(\w+)">', HUMANOID.read_text())


@pytest.fixture(scope="module")
def linkage():
    return rectipose.Linkage.from_urdf(HUMANOID)


def _postures(linkage, n, seed):
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(linkage.limits[:, 0]), linkage.limits[:, 0], -np.pi)
    hi = np.where(np.isfinite(linkage.limits[:, 1]), linkage.limits[:, 1], np.pi)
    return rng.uniform(lo, hi, (n, linkage.dof))


def test_points_coordinates_and_limits_follow_the_file(linkage):
    assert linkage.root == "pelvis" and linkage.unit == "m" and linkage.name == "test_humanoid_urdf"
    assert sorted(p for p in linkage.point_names if not p.endswith(".joint")) == sorted(LINKS)
    assert list(linkage.coordinate_names) == MOVABLE  # document order of the movable joints
    assert list(linkage.slide_names) == ["wrist_l"]  # the prismatic joint
    k = linkage.coordinate_names.index("neck")  # continuous: unlimited
    assert np.all(np.isinf(linkage.limits[k]))
    np.testing.assert_array_equal(linkage.limits[linkage.coordinate_names.index("knee_r")], [-2.6, 0.0])
    np.testing.assert_array_equal(linkage.limits[linkage.coordinate_names.index("wrist_l")], [-0.02, 0.02])
    # segment names never equal a coordinate's (a table column named like a segment is its length)
    assert not set(linkage.segment_names) & set(linkage.coordinate_names)
    assert "toe_l.segment" in linkage.segment_names  # link and joint are both called toe_l


def test_forward_kinematics_and_jacobians_equal_mujoco(linkage):
    mujoco = pytest.importorskip("mujoco")
    model = mujoco.MjModel.from_xml_path(str(HUMANOID))
    data = mujoco.MjData(model)
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(model.njnt)]
    cols = [linkage.coordinate_names.index(n) for n in names]
    bodies = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(1, model.nbody)]
    assert sorted(bodies) == sorted(LINKS)  # fusestatic off: every link is a body
    index = [linkage.point_names.index(b) for b in bodies]
    size = max(1.0, linkage.scale)
    for n, th in enumerate(_postures(linkage, 20, 4)):
        data.qpos[model.jnt_qposadr] = th[cols]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        np.testing.assert_allclose(linkage.forward(th)[index], data.xpos[1:], rtol=0, atol=1e-12 * size)
        if n >= 4:  # Jacobians of every body at the first 4 postures
            continue
        for b, body in enumerate(bodies, 1):
            jacp = np.zeros((3, model.nv))
            mujoco.mj_jacBody(model, data, jacp, None, b)
            ours = linkage.jacobian(th, body)
            np.testing.assert_allclose(ours[:, cols], jacp[:, model.jnt_dofadr], rtol=0, atol=1e-12)


def test_pinocchio_agrees_where_installed(linkage):
    pin = pytest.importorskip("pinocchio")
    model = pin.buildModelFromUrdf(str(HUMANOID))
    data = model.createData()
    for th in _postures(linkage, 5, 5):
        q = pin.neutral(model)
        for name in MOVABLE:
            joint = model.joints[model.getJointId(name)]
            value = th[linkage.coordinate_names.index(name)]
            if joint.nq == 2:  # a continuous joint: (cos, sin)
                q[joint.idx_q : joint.idx_q + 2] = np.cos(value), np.sin(value)
            else:
                q[joint.idx_q] = value
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        pts = linkage.forward(th)
        for link in LINKS:
            frame = model.getFrameId(link, pin.FrameType.BODY)  # (a fixed joint shares the name)
            np.testing.assert_allclose(
                pts[linkage.point_names.index(link)], data.oMf[frame].translation, atol=1e-12
            )


def test_urdf_to_toml_and_back(linkage, tmp_path):
    path = tmp_path / "humanoid.toml"
    linkage.to_toml(path)
    again = rectipose.Linkage.from_toml(path)
    assert again.coordinate_names == linkage.coordinate_names and again.point_names == linkage.point_names
    np.testing.assert_allclose(again.limits, linkage.limits, rtol=1e-15)  # written in degrees
    th = _postures(linkage, 5, 6)
    np.testing.assert_allclose(again.forward(th), linkage.forward(th), rtol=0, atol=1e-15)
    data = linkage.to_dict()
    assert tomllib.loads(rectipose.io.dumps_model(data)) == data  # dict -> TOML -> dict, exactly
    assert tomllib.loads(path.read_text()) == data
    _assert_close(rectipose.Linkage.from_dict(data).to_dict(), data)  # dict -> linkage -> dict


def _assert_close(a, b):
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for key in a:
            _assert_close(a[key], b[key])
    elif isinstance(a, list) and a and isinstance(a[0], (dict, str)):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            _assert_close(x, y)
    elif isinstance(a, str):
        assert a == b
    else:
        np.testing.assert_allclose(a, b, rtol=1e-15, atol=1e-15)


def _urdf(tmp_path, joints, links=("a", "b"), name="bad.urdf"):
    body = "".join(f'<link name="{x}"/>' for x in links)
    path = tmp_path / name
    path.write_text(f'<?xml version="1.0"?>\n<robot name="r">\n{body}\n{joints}\n</robot>\n')
    return path


def _joint(kind="revolute", extra='<axis xyz="0 0 1"/>', name="j"):
    return f'<joint name="{name}" type="{kind}">\n<parent link="a"/><child link="b"/>\n{extra}\n</joint>'


def test_floating_and_planar_joints_are_expanded(tmp_path):
    origin = '<origin xyz="1 2 3" rpy="0.1 0.2 0.3"/>'
    arm = rectipose.Linkage.from_urdf(_urdf(tmp_path, _joint("floating", origin), name="f.urdf"))
    assert list(arm.coordinate_names) == ["j_tx", "j_ty", "j_tz", "j_rx", "j_ry", "j_rz"]
    frame = Rotation.from_euler("xyz", [0.1, 0.2, 0.3]).as_matrix()  # URDF rpy: fixed axes
    t = np.array([0.4, -0.5, 0.6])
    np.testing.assert_allclose(arm.forward([*t, 0.3, 0.2, 0.1])[-1], [1, 2, 3] + frame @ t, atol=1e-15)
    plane = rectipose.Linkage.from_urdf(
        _urdf(tmp_path, _joint("planar", '<axis xyz="0 0 2"/>'), name="p.urdf")
    )
    assert list(plane.coordinate_names) == ["j_tu", "j_tv", "j"]
    jac = plane.jacobian([0.0, 0.0, 0.0], "b")
    np.testing.assert_allclose(jac[2, :2], 0.0, atol=1e-15)  # the slides lie in the plane normal to z
    assert np.linalg.matrix_rank(jac[:2, :2]) == 2


def test_mimic_joint_warns(tmp_path):
    with pytest.warns(UserWarning, match=r"mimic joints \['j'\]"):
        rectipose.Linkage.from_urdf(_urdf(tmp_path, _joint("continuous", '<mimic joint="k"/>')))


def test_missing_mesh_is_ignored(tmp_path):
    link = '<link name="b"><visual><geometry><mesh filename="package://nowhere/arm.stl"/></geometry></visual></link>'
    path = tmp_path / "mesh.urdf"
    path.write_text(f'<robot name="r"><link name="a"/>{link}{_joint("continuous")}</robot>')
    assert list(rectipose.Linkage.from_urdf(path).coordinate_names) == ["j"]


@pytest.mark.parametrize(
    "joints, match",
    [
        (_joint("screw"), r"unknown joint type 'screw' of joint 'j' \(line 4\)"),
        (_joint(extra="<axis/>"), r"joint 'j': expected attribute 'xyz' of <axis> \(line 6\)"),
        (_joint(extra='<axis xyz="0 0 0"/>'), r"joint 'j': expected a non-zero axis \(line 6\)"),
        (
            _joint(extra='<axis xyz="0 x 1"/>'),
            r"expected 3 finite number\(s\) for 'xyz' of <axis> \(line 6\)",
        ),
        (
            '<joint name="j" type="fixed"><parent link="a"/></joint>',
            r"expected <child link=...> in joint 'j'",
        ),
        (_joint().replace('"b"', '"c"'), r"unknown child link 'c' of joint 'j'"),
        ("", r"expected one root link .*\['a', 'b'\]"),
        (_joint() + "<joint", r"Invalid XML in URDF file '.*bad\.urdf', line 8"),
    ],
)
def test_bad_files_name_file_element_and_line(tmp_path, joints, match):
    path = _urdf(tmp_path, joints)
    with pytest.raises(ValueError, match=match) as info:
        rectipose.Linkage.from_urdf(path)
    assert "bad.urdf" in str(info.value) and "\n" not in str(info.value)


def test_a_serial_urdf_arm_stays_a_serial_chain(tmp_path):
    joints = "".join(
        f'<joint name="q{i}" type="revolute"><parent link="l{i}"/><child link="l{i + 1}"/>'
        f'<origin xyz="0.3 0 0.05" rpy="0 0.1 0"/><axis xyz="0 0 1"/>'
        f'<limit lower="-2" upper="2" effort="1" velocity="1"/></joint>'
        for i in range(3)
    )
    joints += (
        '<joint name="t" type="fixed"><parent link="l3"/><child link="tool"/><origin xyz="0.2 0 0"/></joint>'
    )
    path = tmp_path / "arm.urdf"
    links = "".join(f'<link name="l{i}"/>' for i in range(4)) + '<link name="tool"/>'
    path.write_text(f'<robot name="arm">{links}{joints}</robot>')
    arm = rectipose.Linkage.from_urdf(path)
    assert not arm.is_tree and arm.is_serial_rotational  # the compiled kernels serve it
    assert list(arm.point_names) == ["l0", "l1.joint", "l1", "l2.joint", "l2", "l3.joint", "l3", "tool"]
    pred = np.array([0.3, -0.4, 0.5])
    target = arm.forward(pred + 0.1)[-1]
    res = rectipose.rectify(arm, pred, target, method="exact", point="tool", backend="numpy")
    assert str(res.status) == "ok"


def test_toml_writer_quotes_names_and_writes_infinite_limits(tmp_path):
    arm = rectipose.Linkage(
        [
            rectipose.Segment('upper "arm"', "élbow", 0.3, axes="ZX", limits=[[-1, 1], [-np.inf, np.inf]]),
            rectipose.Segment("fore\\arm", "hand", 0.25, axes="Z"),
        ],
        name="quote's",
        unit="m",
    )
    path = tmp_path / "arm.toml"
    arm.to_toml(path)
    again = rectipose.Linkage.from_toml(path)
    assert again.segment_names == arm.segment_names and again.point_names == arm.point_names
    np.testing.assert_allclose(again.limits, arm.limits, rtol=1e-15)
    with pytest.raises(ValueError, match=r"ending in \.toml"):
        arm.to_toml(tmp_path / "arm.json")
