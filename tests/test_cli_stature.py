"""--stature: a built-in model chosen by name, scaled to a person's standing height."""

import os

import numpy as np
import pandas as pd
import pytest

from rectipose.cli import main
from rectipose.models import seated_reach, whole_body
from rectipose.models.seated_reach import DEFAULT_LENGTHS


def one_line_exit_2(capsys, argv, *needles):
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.err.count("\n") == 1 and "Traceback" not in captured.err, captured.err
    for needle in needles:
        assert needle in captured.err, captured.err
    return captured.err


def test_seated_reach_stature_scales_every_default_length():
    """seated_reach(stature=H): every default length times H / 1756; lengths= overrides after it; the
    zero posture's points scale by the same factor (forward kinematics is linear in the lengths)."""
    arm = seated_reach(stature=1600.0)
    np.testing.assert_allclose(arm.lengths, np.array(list(DEFAULT_LENGTHS.values())) * 1600.0 / 1756.0)
    np.testing.assert_array_equal(seated_reach(stature=1756.0).lengths, seated_reach().lengths)
    np.testing.assert_allclose(arm.forward(np.zeros(7)), seated_reach().forward(np.zeros(7)) * 1600 / 1756)
    custom = seated_reach({"forearm": 300.0}, stature=1600.0)
    assert custom.lengths[3] == 300.0 and custom.lengths[0] == arm.lengths[0]
    for bad in (0.0, -1.0, float("inf"), float("nan"), "tall", True):
        with pytest.raises(ValueError, match="stature"):
            seated_reach(stature=bad)


def test_forward_whole_body_with_stature_is_that_tall(tmp_path, capsys):
    """`forward -m whole-body --stature 1700`: standing straight (every coordinate 0), the head is
    1700 mm above the heels (the model's stature); without --stature 1756."""
    body = whole_body()
    src, out = tmp_path / "zero.csv", tmp_path / "points.csv"
    pd.DataFrame([np.zeros(body.dof)], columns=list(body.coordinate_names)).to_csv(src, index=False)
    for argv, height in ((["--stature", "1700"], 1700.0), ([], 1756.0)):
        assert main(["forward", str(src), "-o", str(out), "-m", "whole-body", "-q", *argv]) == 0
        row = pd.read_csv(out).iloc[0]
        assert abs(row["head_y"] - row["right_heel_y"] - height) < 1e-9
        assert abs(row["head_y"] - row["left_heel_y"] - height) < 1e-9
    capsys.readouterr()


def test_rectify_seated_reach_with_stature_reaches_with_the_scaled_arm(tmp_path, capsys):
    """A target that the 1600 mm person's hand reaches at a known posture: rectify with --stature
    1600 meets it (the miss is computed here from the scaled model's own kinematics)."""
    small = seated_reach(stature=1600.0)
    true = np.deg2rad([[-15.0, 2.0, 10.0, 45.0, 10.0, 30.0, 70.0], [0.0, 0.0, 5.0, 60.0, 0.0, 10.0, 90.0]])
    hand = small.forward(true)[:, -1]
    df = pd.DataFrame(np.rad2deg(true) + 3.0, columns=list(small.angle_names))
    df[["hand_target_x", "hand_target_y", "hand_target_z"]] = hand
    src, out = tmp_path / "in.csv", tmp_path / "out.csv"
    df.to_csv(src, index=False)
    assert main(["rectify", str(src), "-o", str(out), "-m", "seated-reach", "--stature", "1600", "-q"]) == 0
    res = pd.read_csv(out)
    theta = np.deg2rad(res[[f"{a}_rectified" for a in small.angle_names]].to_numpy())
    np.testing.assert_allclose(small.forward(theta)[:, -1], hand, atol=1e-6)
    np.testing.assert_allclose(res[["hand_x", "hand_y", "hand_z"]].to_numpy(), hand, atol=1e-6)
    capsys.readouterr()


def test_models_describes_the_scaled_lengths(capsys):
    assert main(["models", "seated-reach", "--stature", "1600"]) == 0
    text = capsys.readouterr().out
    assert f"upper_arm={327.0 * 1600 / 1756:g}" in text


@pytest.mark.parametrize("value", ["abc", "0", "-170", "inf", "nan"])
def test_bad_stature_is_one_line_exit_2(tmp_path, capsys, value):
    out = tmp_path / "out.csv"
    one_line_exit_2(
        capsys,
        ["forward", "-", "-o", str(out), "-m", "whole-body", "--stature", value],
        "--stature",
        repr(value),
    )
    assert not out.exists()


@pytest.mark.parametrize("kind", ["planar", "toml"])
def test_stature_for_a_model_without_one_is_one_line_exit_2(tmp_path, capsys, kind):
    """A planar arm or a model file has its own lengths: --stature is refused, naming the option and the
    models that take it, before any work (nothing written)."""
    spec = (
        "planar:300,250"
        if kind == "planar"
        else os.path.join(os.path.dirname(__file__), "..", "examples", "tree_floating.toml")
    )
    out = tmp_path / "out.csv"
    err = one_line_exit_2(
        capsys,
        ["rectify", "-", "-o", str(out), "-m", spec, "--stature", "1700"],
        "--stature",
        "seated-reach, whole-body",
        "--lengths",
    )
    assert repr(spec) in err
    assert not out.exists()
    one_line_exit_2(capsys, ["models", spec, "--stature", "1700"], "--stature")


def test_rectify_motion_takes_stature_too(tmp_path, capsys):
    """rectify-motion shares the model options: --stature with a model file is refused the same way."""
    out = tmp_path / "out.csv"
    argv = [
        "rectify-motion",
        "-",
        "-o",
        str(out),
        "-m",
        "planar:300,250",
        "--stature",
        "1700",
        "--time-scale",
        "0.1",
    ]
    one_line_exit_2(capsys, argv, "--stature", "'planar:300,250'")
    assert not out.exists()
