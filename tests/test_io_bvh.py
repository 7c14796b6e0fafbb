"""BVH motions: positions equal scipy Rotations composed joint by joint; read -> write -> read is the same."""

from __future__ import annotations

import numpy as np
import pytest
from _bvh import bvh_text, scipy_positions

import rectipose
from rectipose.io import read_bvh, write_bvh

# the skeleton of the test file: (name, parent, offset, channels); End Sites have channels None
SKELETON = [
    ("Hips", None, (0.0, 90.0, 0.0), "Xposition Yposition Zposition Zrotation Xrotation Yrotation"),
    ("Spine", "Hips", (0.0, 10.0, 1.0), "Zrotation Yrotation Xrotation"),
    ("Head", "Spine", (0.0, 30.0, 0.0), "Yrotation Xrotation Zrotation"),
    ("Head_end", "Head", (0.0, 15.0, 0.0), None),
    ("LeftArm", "Spine", (15.0, 25.0, 0.0), "Zrotation Xrotation Yrotation"),
    ("LeftHand", "LeftArm", (28.0, 0.0, 0.0), "Xrotation Zrotation"),
    ("LeftHand_end", "LeftHand", (10.0, 0.0, 0.0), None),
    ("RightArm", "Spine", (-15.0, 25.0, 0.0), "Zrotation Yrotation Xrotation"),
    ("RightHand", "RightArm", (-28.0, 0.0, 0.0), "Yrotation Xrotation Zrotation"),
    ("RightHand_end", "RightHand", (-10.0, 0.0, 0.0), None),
    ("LeftLeg", "Hips", (9.0, -5.0, 0.0), "Xposition Yposition Zposition Zrotation Xrotation Yrotation"),
    ("LeftFoot", "LeftLeg", (0.0, -80.0, 0.0), "Zrotation Xrotation Yrotation"),
    ("LeftFoot_end", "LeftFoot", (0.0, -5.0, 12.0), None),
]


def _text(frames, frame_time=1 / 30):
    return bvh_text(SKELETON, frames, frame_time)


def _width():
    return sum(len(c.split()) for *_, c in SKELETON if c)


def _expected(row):
    return scipy_positions(SKELETON, row)


@pytest.fixture
def motion(tmp_path):
    rng = np.random.default_rng(7)
    frames = rng.uniform(-90, 90, (6, _width()))
    path = tmp_path / "walk.bvh"
    path.write_text(_text(frames))
    return path, frames


def test_conventions_and_positions_equal_scipy(motion):
    path, frames = motion
    linkage, theta, frame_time = read_bvh(path)
    assert frame_time == pytest.approx(1 / 30, abs=1e-6) and theta.shape == (6, _width())
    assert linkage.root == "world" and linkage.unit == "cm" and linkage.name == "walk"
    names = [f"{n}_{c}" for n, _, _, ch in SKELETON if ch for c in ch.split()]
    assert list(linkage.coordinate_names) == names  # channel order
    assert list(linkage.slide_names) == [n for n in names if n.endswith("position")]
    assert [p for p in linkage.point_names[1:] if not p.endswith(".joint")] == [j[0] for j in SKELETON]
    rot = ~linkage.is_slide
    np.testing.assert_allclose(theta[:, rot], np.deg2rad(frames[:, rot]), rtol=1e-15)
    np.testing.assert_array_equal(theta[:, ~rot], frames[:, ~rot])
    points = linkage.forward(theta)
    for row, pts in zip(frames, points):
        for name, want in _expected(row).items():
            np.testing.assert_allclose(pts[linkage.point_names.index(name)], want, rtol=0, atol=1e-11)


def test_read_write_read_is_the_same(motion, tmp_path):
    path, _ = motion
    linkage, theta, frame_time = read_bvh(path)
    out = tmp_path / "again.bvh"
    write_bvh(out, linkage, theta, frame_time)
    again, theta2, time2 = read_bvh(out)
    assert again.point_names == linkage.point_names and again.coordinate_names == linkage.coordinate_names
    np.testing.assert_allclose(theta2, theta, rtol=1e-11, atol=1e-13)
    assert time2 == pytest.approx(frame_time, rel=1e-11)
    np.testing.assert_allclose(again.forward(theta2), linkage.forward(theta), atol=1e-9)
    # through TOML: the layout survives a model file
    toml = tmp_path / "skeleton.toml"
    linkage.to_toml(toml)
    write_bvh(tmp_path / "from_toml.bvh", rectipose.Linkage.from_toml(toml), theta, frame_time)
    assert (tmp_path / "from_toml.bvh").read_text() == out.read_text()


def test_write_refuses_a_linkage_not_in_bvh_layout(tmp_path):
    arm = rectipose.models.seated_reach()
    with pytest.raises(ValueError, match="BVH layout"):
        write_bvh(tmp_path / "x.bvh", arm, np.zeros(arm.dof), 0.1)
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize(
    "edit, match",
    [
        (
            lambda t: t.rstrip("\n") + " 1.0\n",
            r"line \d+: expected \d+ values in frame 6 of the file \(frame index 5; one per channel\), got",
        ),
        (lambda t: t.replace("Frames: 6", "Frames: 7"), r"expected 7 frames \(Frames: 7\), got 6"),
        (
            lambda t: t.replace("Zrotation Yrotation Xrotation", "Zrotation Yrotation Wrotation"),
            "unknown channel 'Wrotation'",
        ),
        (
            lambda t: t.replace("CHANNELS 3 Zrotation Yrotation", "CHANNELS 4 Zrotation Yrotation"),
            "expected 4 channel names",
        ),
        (
            lambda t: t.replace(
                "CHANNELS 3 Yrotation Xrotation Zrotation", "CHANNELS 3 Yrotation Xposition Zrotation", 1
            ),
            "position channels of joint 'Head' before its rotation channels",
        ),
        (
            lambda t: t.replace("OFFSET 0.000000 30.000000 0.000000", "OFFSET 0 30"),
            "expected 3 numbers|expected 3 finite",
        ),
        (lambda t: t.replace("HIERARCHY", "HIERARCH"), r"line 1: expected 'HIERARCHY'"),
    ],
)
def test_bad_files_name_the_line(motion, edit, match):
    path, _ = motion
    path.write_text(edit(path.read_text()))
    with pytest.raises(ValueError, match=match) as info:
        read_bvh(path)
    assert "walk.bvh" in str(info.value) and "\n" not in str(info.value)
