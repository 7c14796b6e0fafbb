"""OpenSim .mot and .trc output, from Python and from the command line (-o result.mot, -o points.trc)."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import rectipose
from rectipose.cli import main
from rectipose.io import marker_names, write_mot, write_trc

DATA = Path(__file__).parent / "data"
URDF = DATA / "humanoid.urdf"
ENDS = ("hand_r", "hand_l", "toe_l")  # (a foot point sits on its ankle axis: the toe is moved by it)


def read_mot(path):
    """Header lines (up to endheader) and the table, read the way OpenSim's Storage does."""
    lines = Path(path).read_text().splitlines()
    end = lines.index("endheader")
    table = pd.read_csv(io.StringIO("\n".join(lines[end + 1 :])), sep="\t")
    return lines[:end], table


def read_trc(path):
    lines = Path(path).read_text().splitlines()
    meta = dict(zip(lines[1].split("\t"), lines[2].split("\t")))
    markers = [m for m in lines[3].split("\t")[2:] if m]
    assert lines[5] == ""  # the blank line before the data
    data = np.array([[float(v) for v in line.split("\t")] for line in lines[6:]])
    return lines, meta, markers, data


@pytest.fixture(scope="module")
def body():
    return rectipose.Linkage.from_urdf(URDF)


def test_mot_header_and_values(body, tmp_path):
    theta = np.random.default_rng(0).uniform(-1, 1, (4, body.dof))
    path = tmp_path / "walk.mot"
    write_mot(path, body, theta, time=[0.0, 0.01, 0.02, 0.03])
    header, table = read_mot(path)
    assert header[0] == "walk" and "version=1" in header and "inDegrees=yes" in header
    assert f"nRows={4}" in header and f"nColumns={body.dof + 1}" in header
    assert list(table.columns) == ["time", *body.coordinate_names]
    np.testing.assert_allclose(table["time"], [0.0, 0.01, 0.02, 0.03])
    want = np.where(body.is_slide, theta, np.rad2deg(theta))  # degrees, slides in metres
    np.testing.assert_allclose(table[list(body.coordinate_names)].to_numpy(), want, rtol=1e-9, atol=1e-12)


def test_trc_header_and_values(body, tmp_path):
    theta = np.random.default_rng(1).uniform(-1, 1, (3, body.dof))
    points = body.forward(theta)
    path = tmp_path / "points.trc"
    write_trc(path, body, points, time=[0.0, 0.5, 1.0])
    lines, meta, markers, data = read_trc(path)
    assert lines[0].split("\t") == ["PathFileType", "4", "(X/Y/Z)", "points.trc"]
    assert meta == {
        "DataRate": "2", "CameraRate": "2", "NumFrames": "3", "NumMarkers": str(len(markers)),
        "Units": "m", "OrigDataRate": "2", "OrigDataStartFrame": "1", "OrigNumFrames": "3",
    }  # fmt: skip
    assert markers == marker_names(body) and not any(m.endswith(".joint") for m in markers)
    assert lines[4].split("\t")[2:5] == ["X1", "Y1", "Z1"]
    np.testing.assert_array_equal(data[:, 0], [1, 2, 3])
    np.testing.assert_allclose(data[:, 1], [0.0, 0.5, 1.0])
    index = [body.point_names.index(m) for m in markers]
    np.testing.assert_allclose(data[:, 2:].reshape(3, -1, 3), points[:, index], rtol=1e-9, atol=1e-12)


def test_bad_arguments_write_nothing(body, tmp_path):
    with pytest.raises(ValueError, match=r"ending in \.mot"):
        write_mot(tmp_path / "x.csv", body, np.zeros(body.dof))
    with pytest.raises(ValueError, match="increasing time"):
        write_mot(tmp_path / "x.mot", body, np.zeros((2, body.dof)), time=[1.0, 0.0])
    with pytest.raises(ValueError, match="points of shape"):
        write_trc(tmp_path / "x.trc", body, np.zeros((2, 3, 3)))
    assert not list(tmp_path.iterdir())


def _table(body, n=3, seed=2):
    rng = np.random.default_rng(seed)
    lo, hi = body.limits.T
    lo, hi = np.where(np.isfinite(lo), lo, -1.0), np.where(np.isfinite(hi), hi, 1.0)
    true = lo + (hi - lo) * rng.uniform(0.3, 0.7, (n, body.dof))
    pred = true + np.where(body.is_slide, 0.002, 0.05) * rng.normal(size=true.shape)
    df = pd.DataFrame(np.where(body.is_slide, pred, np.rad2deg(pred)), columns=list(body.coordinate_names))
    df.insert(0, "time", 0.1 * np.arange(n))
    pts = body.forward(true)
    for name in ENDS:
        for a, ax in enumerate("xyz"):
            df[f"{name}_target_{ax}"] = pts[:, body.point_names.index(name), a]
    return df


def test_cli_rectify_writes_a_mot_whose_angles_reach_the_targets(body, tmp_path, capsys):
    src = tmp_path / "pred.csv"
    df = _table(body)
    df.to_csv(src, index=False)
    out = tmp_path / "result.mot"
    assert main(["rectify", str(src), "-o", str(out), "--model", str(URDF), "--method", "exact", "-q"]) == 0
    header, table = read_mot(out)
    assert "inDegrees=yes" in header and list(table.columns) == ["time", *body.coordinate_names]
    np.testing.assert_allclose(table["time"], df["time"])
    values = table[list(body.coordinate_names)].to_numpy()
    theta = np.where(body.is_slide, values, np.deg2rad(values))
    pts = body.forward(theta)
    for name in ENDS:
        want = df[[f"{name}_target_{ax}" for ax in "xyz"]].to_numpy()
        np.testing.assert_allclose(pts[:, body.point_names.index(name)], want, atol=1e-8)
    trc = tmp_path / "points.trc"
    assert main(["rectify", str(src), "-o", str(trc), "--model", str(URDF), "--method", "exact", "-q"]) == 0
    _, meta, markers, data = read_trc(trc)
    index = [body.point_names.index(m) for m in markers]
    np.testing.assert_allclose(data[:, 2:].reshape(len(df), -1, 3), pts[:, index], atol=1e-8)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["points.trc", "pred.csv", "result.mot"]


def test_cli_forward_writes_a_trc(body, tmp_path):
    src = tmp_path / "angles.csv"
    df = _table(body)
    df.to_csv(src, index=False)
    out = tmp_path / "points.trc"
    assert main(["forward", str(src), "-o", str(out), "--model", str(URDF), "-q"]) == 0
    _, meta, markers, data = read_trc(out)
    values = df[list(body.coordinate_names)].to_numpy()
    pts = body.forward(np.where(body.is_slide, values, np.deg2rad(values)))
    index = [body.point_names.index(m) for m in markers]
    np.testing.assert_allclose(data[:, 2:].reshape(len(df), -1, 3), pts[:, index], rtol=1e-9, atol=1e-12)
    assert meta["DataRate"] == "10"  # from the time column, 0.1 s apart


def test_cli_rectify_on_a_bvh_skeleton(tmp_path):
    bvh = tmp_path / "walk.bvh"
    bvh.write_text(
        "HIERARCHY\nROOT Hips\n{\n OFFSET 0 90 0\n"
        " CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
        " JOINT Arm\n {\n  OFFSET 20 10 0\n  CHANNELS 3 Zrotation Yrotation Xrotation\n"
        "  JOINT Hand\n  {\n   OFFSET 25 0 0\n   CHANNELS 3 Yrotation Xrotation Zrotation\n"
        "   End Site\n   {\n    OFFSET 8 0 0\n   }\n  }\n }\n}\nMOTION\nFrames: 2\nFrame Time: 0.04\n"
        "0 90 0 0 0 0 10 20 30 5 5 5\n1 90 0 3 0 0 12 18 30 5 6 5\n"
    )
    skeleton, theta, _ = rectipose.io.read_bvh(bvh)
    df = pd.DataFrame(
        np.where(skeleton.is_slide, theta, np.rad2deg(theta)), columns=list(skeleton.coordinate_names)
    )
    df[["Hand_end_target_x", "Hand_end_target_y", "Hand_end_target_z"]] = skeleton.forward(theta + 0.05)[
        :, -1
    ]
    src, out = tmp_path / "frames.csv", tmp_path / "out.csv"
    df.to_csv(src, index=False)
    assert main(["rectify", str(src), "-o", str(out), "--model", str(bvh), "-q"]) == 0
    res = pd.read_csv(out)
    assert (res["status"] == "ok").all() and "Hips_Zrotation_rectified" in res.columns


@pytest.mark.parametrize(
    "name, text, message",
    [
        ("bad.urdf", "<robot name='r'><link name='a'>", "Invalid XML in URDF file"),
        (
            "bad.urdf",
            "<robot name='r'><link name='a'/><link name='b'/><joint name='j' type='screw'>"
            "<parent link='a'/><child link='b'/></joint></robot>",
            "unknown joint type 'screw'",
        ),
        (
            "bad.xml",
            "<mujoco><worldbody><body><joint type='screw'/></body></worldbody></mujoco>",
            "Invalid MJCF",
        ),
        (
            "bad.bvh",
            "HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 1 Xrotation\n}\nMOTION\nFrames: 1\n"
            "Frame Time: 0.1\n1 2\n",
            "line 10: expected 1 values in frame 1",
        ),
    ],
)
def test_cli_bad_model_files_exit_2_with_one_line(tmp_path, capsys, name, text, message):
    model = tmp_path / name
    model.write_text(text)
    (tmp_path / "in.csv").write_text("a\n1\n")
    code = main(["rectify", str(tmp_path / "in.csv"), "-o", str(tmp_path / "out.mot"), "--model", str(model)])
    err = capsys.readouterr().err
    assert code == 2 and message in err and name in err, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "out.mot").exists()


def test_cli_without_mujoco_says_which_extra(tmp_path, capsys, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "mujoco", None)  # as if not installed
    (tmp_path / "in.csv").write_text("a\n1\n")
    (tmp_path / "robot.xml").write_text("<mujoco/>")
    code = main(["forward", str(tmp_path / "in.csv"), "--model", str(tmp_path / "robot.xml")])
    err = capsys.readouterr().err
    assert code == 2 and "pip install 'rectipose[mujoco]'" in err and len(err.strip().splitlines()) == 1


def test_from_file_picks_by_suffix(tmp_path):
    with pytest.raises(
        ValueError, match=r"ending in \.toml, \.urdf, \.xml, \.mjcf, \.bvh, got '.*model\.txt'"
    ):
        rectipose.Linkage.from_file(tmp_path / "model.txt")
    assert (
        rectipose.Linkage.from_file(URDF).coordinate_names
        == rectipose.Linkage.from_urdf(URDF).coordinate_names
    )
    assert rectipose.models.load_model(str(URDF)).dof == 14
