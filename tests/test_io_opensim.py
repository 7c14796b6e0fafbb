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


def raw_mot(path):
    """Header lines (up to endheader) and the table, with pandas (not rectipose.io.read_mot)."""
    lines = Path(path).read_text().splitlines()
    end = lines.index("endheader")
    table = pd.read_csv(io.StringIO("\n".join(lines[end + 1 :])), sep="\t")
    return lines[:end], table


def raw_trc(path):
    """Lines, header values by key, marker names, data (not rectipose.io.read_trc)."""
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
    header, table = raw_mot(path)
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
    lines, meta, markers, data = raw_trc(path)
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


def rail(unit, angle="turn"):
    """One joint: two slides (tx, ty) then an angle, in ``unit``."""
    seg = rectipose.Segment(
        "rail", "cart", 10.0, axes="Z", angles=[angle], slides="XY", slide_names=["tx", "ty"]
    )
    return rectipose.Linkage([seg], unit=unit)


@pytest.mark.parametrize(
    "unit, metres", [("m", 1.0), ("cm", 0.01), ("mm", 0.001), ("millimeters", 0.001), ("CM", 0.01)]
)
def test_mot_slides_in_metres(tmp_path, unit, metres):
    """OpenSim's .mot has translations in metres (its models' unit): slides are converted."""
    theta = np.array([[250.0, -40.0, 0.5], [10.0, 0.0, -1.0]])
    path = tmp_path / "rail.mot"
    write_mot(path, rail(unit), theta)
    header, table = raw_mot(path)
    np.testing.assert_allclose(table[["tx", "ty"]].to_numpy(), theta[:, :2] * metres, rtol=1e-9)
    np.testing.assert_allclose(table["turn"], np.rad2deg(theta[:, 2]), rtol=1e-9)
    assert "inDegrees=yes" in header and "Units are S.I. units (second, meters, Newtons, ...)" in header
    note = [h for h in header if h.startswith("Translations are in meters")]
    assert note == (
        [] if metres == 1.0 else [f"Translations are in meters (converted from the model's unit, {unit})."]
    )


def test_mot_of_a_built_in_model_and_a_bvh_skeleton_in_metres(tmp_path):
    """whole-body is in mm, a BVH skeleton labelled cm by default (or as read_bvh(unit=...) says)."""
    model = rectipose.models.whole_body()
    theta = model.angle_vector({"pelvis_ty": 950.0, "pelvis_tx": -120.0})  # mm
    write_mot(tmp_path / "wb.mot", model, theta)
    _, table = raw_mot(tmp_path / "wb.mot")
    assert table["pelvis_ty"][0] == pytest.approx(0.95) and table["pelvis_tx"][0] == pytest.approx(-0.12)
    bvh = Path(__file__).parents[1] / "examples" / "reach.bvh"
    for unit, metres in (("cm", 0.01), ("m", 1.0), ("mm", 0.001)):
        skeleton, frames, _ = rectipose.io.read_bvh(bvh, unit=unit)
        write_mot(tmp_path / "reach.mot", skeleton, frames)
        _, table = raw_mot(tmp_path / "reach.mot")
        want = frames[:, skeleton.is_slide] * metres
        np.testing.assert_allclose(table[skeleton.slide_names].to_numpy(), want, rtol=1e-9, atol=1e-12)
    assert rectipose.io.read_bvh(bvh)[0].unit == "cm"


def test_unknown_unit_is_refused_not_guessed(tmp_path):
    """Slides in a unit OpenSim does not read: no .mot (no silent 10x/1000x error); no .trc at all."""
    odd = rail("px")
    with pytest.raises(ValueError, match=r"unit 'px'.*in meters: .*'unit' key.*--bvh-unit") as info:
        write_mot(tmp_path / "x.mot", odd, np.zeros(3))
    assert "\n" not in str(info.value)
    with pytest.raises(ValueError, match=r"points of model 'linkage' \(unit 'px'\).*m, cm or mm"):
        write_trc(tmp_path / "x.trc", odd, odd.forward(np.zeros(3)))
    assert not list(tmp_path.iterdir())
    # no slides: nothing to convert, the .mot is right whatever the unit
    arm = rectipose.Linkage([rectipose.Segment("upper", "elbow", 30.0)], unit="px")
    write_mot(tmp_path / "arm.mot", arm, [0.5])
    assert raw_mot(tmp_path / "arm.mot")[1]["upper_0"][0] == pytest.approx(np.rad2deg(0.5))


def test_mot_refuses_a_coordinate_name_with_whitespace(tmp_path):
    """OpenSim splits a .mot's columns on spaces and tabs: such a name would shift every column."""
    with pytest.raises(ValueError, match="coordinate 'the turn'.*spaces and tabs"):
        write_mot(tmp_path / "x.mot", rail("m", angle="the turn"), np.zeros(3))
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("unit, written", [("m", "m"), ("millimeters", "mm"), ("Centimeters", "cm")])
def test_trc_units_are_opensim_spellings_and_match_the_numbers(tmp_path, unit, written):
    model = rail(unit)
    theta = np.array([3.0, 4.0, 0.2])
    write_trc(tmp_path / "p.trc", model, model.forward(theta))
    _, meta, markers, data = raw_trc(tmp_path / "p.trc")
    assert meta["Units"] == written
    np.testing.assert_allclose(data[0, 2:].reshape(-1, 3), model.forward(theta)[[0, 1]], rtol=1e-9)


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
    header, table = raw_mot(out)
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
    _, meta, markers, data = raw_trc(trc)
    index = [body.point_names.index(m) for m in markers]
    np.testing.assert_allclose(data[:, 2:].reshape(len(df), -1, 3), pts[:, index], atol=1e-8)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["points.trc", "pred.csv", "result.mot"]


def test_cli_forward_writes_a_trc(body, tmp_path):
    src = tmp_path / "angles.csv"
    df = _table(body)
    df.to_csv(src, index=False)
    out = tmp_path / "points.trc"
    assert main(["forward", str(src), "-o", str(out), "--model", str(URDF), "-q"]) == 0
    _, meta, markers, data = raw_trc(out)
    values = df[list(body.coordinate_names)].to_numpy()
    pts = body.forward(np.where(body.is_slide, values, np.deg2rad(values)))
    index = [body.point_names.index(m) for m in markers]
    np.testing.assert_allclose(data[:, 2:].reshape(len(df), -1, 3), pts[:, index], rtol=1e-9, atol=1e-12)
    assert meta["DataRate"] == "10"  # from the time column, 0.1 s apart


REACH = Path(__file__).parents[1] / "examples" / "reach.bvh"


def test_cli_bvh_unit_sets_the_mot_and_trc_units(tmp_path):
    """--bvh-unit labels a BVH model: .mot slides converted from it, .trc Units named by it."""
    skeleton, frames, _ = rectipose.io.read_bvh(REACH)
    frames = frames[:2]
    df = pd.DataFrame(
        np.where(skeleton.is_slide, frames, np.rad2deg(frames)), columns=list(skeleton.coordinate_names)
    )
    src = tmp_path / "frames.csv"
    df.to_csv(src, index=False)
    for option, metres in (([], 0.01), (["--bvh-unit", "m"], 1.0), (["--bvh-unit", "mm"], 0.001)):
        out = tmp_path / "out.trc"
        assert main(["forward", str(src), "-o", str(out), "--model", str(REACH), "-q", *option]) == 0
        _, meta, markers, data = raw_trc(out)
        assert meta["Units"] == (option[1] if option else "cm")
        index = [skeleton.point_names.index(m) for m in markers]  # the numbers: the file's, unscaled
        np.testing.assert_allclose(
            data[:, 2:].reshape(2, -1, 3), skeleton.forward(frames)[:, index], atol=1e-8
        )
        hand = skeleton.forward(frames)[:, skeleton.point_names.index("RightHand_end")]
        df[["RightHand_end_target_x", "RightHand_end_target_y", "RightHand_end_target_z"]] = hand
        df.to_csv(src, index=False)
        mot = tmp_path / "out.mot"
        code = main(
            ["rectify", str(src), "-o", str(mot), "--model", str(REACH), "--method", "exact", "-q", *option]
        )
        assert code == 0
        _, table = raw_mot(mot)
        # the targets are where the prediction already is: the rectified slides are the given ones
        want = frames[:, skeleton.is_slide] * metres
        np.testing.assert_allclose(table[skeleton.slide_names].to_numpy(), want, rtol=1e-7, atol=1e-9)
        df = df[list(skeleton.coordinate_names)]


def test_cli_rectify_motion_bvh_input_with_bvh_unit(tmp_path):
    """A .bvh INPUT labelled by --bvh-unit: the same motion; its .mot slides converted from that unit."""
    targets = REACH.parent / "reach_targets.csv"
    args = ["rectify-motion", str(REACH), "--targets", str(targets), "--time-scale", "8", "-q"]
    assert main([*args, "-o", str(tmp_path / "out.csv")]) == 0
    hips = ["Hips_Xposition", "Hips_Yposition", "Hips_Zposition"]
    table = pd.read_csv(tmp_path / "out.csv").sort_values("frame")
    rectified = table[[f"{c}_rectified" for c in hips]].to_numpy()  # the file's numbers
    assert np.abs(rectified).max() > 1.0  # the hips do move
    for option, metres in (([], 0.01), (["--bvh-unit", "cm"], 0.01), (["--bvh-unit", "m"], 1.0)):
        out = tmp_path / "out.mot"
        assert main([*args, "-o", str(out), *option]) == 0
        np.testing.assert_allclose(
            raw_mot(out)[1][hips].to_numpy(), metres * rectified, rtol=1e-8, atol=1e-12
        )
    assert main([*args, "-o", str(tmp_path / "m.trc"), "--bvh-unit", "m"]) == 0
    assert raw_trc(tmp_path / "m.trc")[1]["Units"] == "m"


def test_cli_unknown_unit_and_misplaced_bvh_unit_exit_2_before_any_work(tmp_path, capsys):
    model = tmp_path / "rail.toml"
    rail("px").to_toml(model)
    src = tmp_path / "in.csv"
    pd.DataFrame({"tx": [1.0], "ty": [2.0], "turn": [3.0], "cart_target_x": [1.0]}).to_csv(src, index=False)
    code = main(["rectify", str(src), "-o", str(tmp_path / "out.mot"), "--model", str(model)])
    err = capsys.readouterr().err
    assert code == 2 and "unit 'px'" in err and "--bvh-unit" in err and len(err.strip().splitlines()) == 1
    code = main(
        ["rectify", str(src), "-o", str(tmp_path / "out.csv"), "--model", str(URDF), "--bvh-unit", "m"]
    )
    err = capsys.readouterr().err
    assert code == 2 and "--bvh-unit: only with a .bvh model" in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.csv", "rail.toml"]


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
