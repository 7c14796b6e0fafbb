"""Motion tables: rectify_motion_frame and ``rectipose rectify-motion`` on long tables."""

import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

import rectipose
from rectipose.covariance import time_kernel
from rectipose.tables import rectify_motion_frame

REACH = rectipose.models.seated_reach()
CLI = "import sys; from rectipose.cli import main; sys.exit(main())"
HAND = ["hand_target_x", "hand_target_y", "hand_target_z"]


def cli(*args):
    return subprocess.run([sys.executable, "-c", CLI, *map(str, args)], capture_output=True, text=True)


def reach_motions(n_motions=3, n_frames=12, seed=0, time=False):
    """Long table of seated-reach motions (degrees); the last frame has a hand target, frame 0 too."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0, 1, n_frames)[:, None]
    rows = []
    for m in range(n_motions):
        start = np.array([-15.0, 2.0, 10.0, 45.0, 10.0, 30.0, 70.0]) + rng.normal(0, 3, 7)
        end = start + rng.normal(20, 5, 7)
        theta = start + (end - start) * (3 * s**2 - 2 * s**3)
        hand_end = REACH.forward(np.deg2rad(end + rng.normal(0, 4, 7)))[-1]
        hand_start = REACH.forward(np.deg2rad(start))[-1]
        for f in range(n_frames):
            row = {"motion": f"M{m}", "note": "x"}
            row["time" if time else "frame"] = f / (n_frames - 1) if time else f
            row.update(dict(zip(REACH.angle_names, theta[f])))
            tgt = hand_end if f == n_frames - 1 else hand_start if f == 0 else [np.nan] * 3
            row.update(dict(zip(HAND, tgt)))
            rows.append(row)
    return pd.DataFrame(rows).sample(frac=1.0, random_state=seed).reset_index(drop=True)


def test_frame_matches_rectify_motion_in_input_order():
    df = reach_motions(time=True)
    df.loc[(df["motion"] == "M0") & np.isclose(df["time"], 6 / 11), "elbow_flexion"] = 179.0  # outside
    out = rectify_motion_frame(df, REACH, sd=2.0, time_scale=0.3, kernel="matern52", method="exact")
    assert list(out.columns[: len(df.columns)]) == list(df.columns)
    pd.testing.assert_frame_equal(out[df.columns], df)
    assert (out["status"] == "ok").all()
    assert out["outside_limits"].sum() == 1 and out["rectified_outside_limits"].sum() == 1
    for _, part in out.groupby("motion"):
        part = part.sort_values("time")
        theta = np.deg2rad(part[list(REACH.angle_names)].to_numpy())
        targets = {0: part[HAND].to_numpy()[0], -1: part[HAND].to_numpy()[-1]}
        sa = rectipose.covariance.diagonal(np.full(REACH.dof, 2.0), degrees=True)
        k = time_kernel(part["time"].to_numpy(), 0.3, kind="matern52")
        ref = rectipose.rectify_motion(REACH, theta, targets, sa, time_cov=k, method="exact")
        got = part[[f"{a}_rectified" for a in REACH.angle_names]].to_numpy()
        np.testing.assert_allclose(got, np.rad2deg(ref.theta), atol=1e-8)
        np.testing.assert_allclose(
            part[["hand_x", "hand_y", "hand_z"]].to_numpy()[-1], targets[-1], atol=1e-6
        )
        assert part["constrained"].tolist() == [True] + [False] * (len(part) - 2) + [True]
        np.testing.assert_allclose(part["mahalanobis"], ref.distance)
        np.testing.assert_array_equal(part["outside_limits"], ref.outside_limits)
        np.testing.assert_array_equal(part["rectified_outside_limits"], ref.rectified_outside_limits)


def test_bad_motions_are_flagged_and_others_solved():
    df = reach_motions(n_motions=7)
    df["forearm"] = REACH.lengths[REACH.segment_names.index("forearm")]
    df.loc[df["motion"] == "M5", "forearm"] = -1.0  # a negative length
    df.loc[df.index[df["motion"] == "M6"][0], "forearm"] = 250.0  # lengths differ between frames
    a0 = REACH.angle_names[0]
    df[a0] = df[a0].astype(object)
    df.loc[df.index[df["motion"] == "M1"][0], a0] = "abc"  # non-numeric
    dup = df.index[(df["motion"] == "M2") & (df["frame"] == 3)][0]
    df.loc[dup, "frame"] = 4  # frame 4 twice
    df.loc[df["motion"] == "M3", HAND] = np.nan  # no target at all
    with pytest.warns(RuntimeWarning, match="non-numeric value 'abc' in column"):
        out = rectify_motion_frame(df, REACH, time_scale=3.0)
    status = out.groupby("motion")["status"].first().to_dict()
    assert status == {
        "M0": "ok",
        "M1": "non-numeric value",
        "M2": "invalid frames",
        "M3": "missing value",
        "M4": "ok",
        "M5": "invalid length",
        "M6": "lengths differ between frames",
    }
    bad = out["motion"].isin(["M1", "M2", "M3", "M5", "M6"])
    rect = out.loc[bad, f"{a0}_rectified"].to_numpy(float)
    given = pd.to_numeric(out.loc[bad, a0], errors="coerce").to_numpy(float)
    np.testing.assert_array_equal(rect, given)  # the prediction, as given
    assert not out.loc[bad, "converged"].any()


def test_cli_rectify_motion(tmp_path):
    src, dst = tmp_path / "in.csv", tmp_path / "out.parquet"
    df = reach_motions(n_motions=2)
    df.to_csv(src, index=False)
    run = cli(
        "rectify-motion", src, "-o", dst, "--model", "seated-reach", "--time-scale", "3", "--method", "exact"
    )
    assert run.returncode == 0, run.stderr
    assert "2 motions, 2 solved" in run.stderr
    out = pd.read_parquet(dst)
    assert len(out) == len(df) and (out["status"] == "ok").all()
    # a failed motion: exit 1, every row written
    far = df.copy()
    far.loc[(far["motion"] == "M1") & (far["frame"] == 11), HAND] = [5000.0, 0.0, 0.0]
    far.to_csv(src, index=False)
    run = cli("rectify-motion", src, "-o", tmp_path / "o.csv", "--model", "seated-reach", "--time-scale", "3")
    assert run.returncode == 1, run.stderr
    assert "1 failed (out of reach: 1)" in run.stderr
    assert len(pd.read_csv(tmp_path / "o.csv")) == len(df)
    # a non-numeric cell: a one-line warning naming it, the motion flagged, exit 1
    bad = df.astype({REACH.angle_names[0]: object})
    bad.loc[bad.index[bad["motion"] == "M0"][0], REACH.angle_names[0]] = "1,5"
    bad.to_csv(src, index=False)
    run = cli("rectify-motion", src, "-o", tmp_path / "b.csv", "--model", "seated-reach", "--time-scale", "3")
    assert run.returncode == 1, run.stderr
    assert f"warning: non-numeric value '1,5' in column '{REACH.angle_names[0]}'" in run.stderr
    out = pd.read_csv(tmp_path / "b.csv")
    assert set(out.loc[out["motion"] == "M0", "status"]) == {"non-numeric value"}
    assert set(out.loc[out["motion"] == "M1", "status"]) == {"ok"}


def test_nugget_reaches_the_time_kernel(tmp_path):
    """``nugget`` (API and ``--nugget``) is the time kernel's: equal to rectify_motion with that kernel."""
    df = reach_motions(n_motions=1, time=True)
    part = df.sort_values("time")
    theta = np.deg2rad(part[list(REACH.angle_names)].to_numpy())
    targets = {0: part[HAND].to_numpy()[0], -1: part[HAND].to_numpy()[-1]}
    sa = rectipose.covariance.diagonal(np.ones(REACH.dof), degrees=True)
    cols = [f"{a}_rectified" for a in REACH.angle_names]
    outs = {}
    for nugget in (0.0, 0.5):
        k = time_kernel(part["time"].to_numpy(), 0.3, nugget=nugget)
        ref = rectipose.rectify_motion(REACH, theta, targets, sa, time_cov=k)
        out = rectify_motion_frame(df, REACH, time_scale=0.3, nugget=nugget).sort_values("time")
        np.testing.assert_allclose(out[cols].to_numpy(), np.rad2deg(ref.theta), atol=1e-8)
        outs[nugget] = out[cols].to_numpy()
    assert np.abs(outs[0.5] - outs[0.0]).max() > 1e-3  # the nugget changes the spread of the correction
    src = tmp_path / "in.csv"
    df.to_csv(src, index=False)
    run = cli("rectify-motion", src, "-o", tmp_path / "o.csv", "-m", "seated-reach", "--time-scale", "0.3",
              "--nugget", "0.5")  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert run.stderr.startswith("rectipose rectify-motion: 1 motion, 1 solved")  # singular
    got = pd.read_csv(tmp_path / "o.csv").sort_values("time")[cols].to_numpy()
    np.testing.assert_allclose(got, outs[0.5], atol=1e-8)
    with pytest.raises(ValueError, match="nugget"):
        rectify_motion_frame(df, REACH, time_scale=0.3, nugget=-1.0)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--time-column", "t"], "Missing column 't' (frame or time column)"),
        (["--motion-column", "trial"], "Missing column 'trial' (motion id column)"),
        (["--kernel", "gauss"], "argument --kernel: invalid choice"),
        (["--time-scale", "-1"], "argument --time-scale: expected a positive number, got '-1'"),
        (["--time-scale", "0"], "argument --time-scale: expected a positive number, got '0'"),
        (["--time-scale", "inf"], "argument --time-scale: expected a positive number, got 'inf'"),
        (["--nugget", "-0.5"], "argument --nugget: expected a number >= 0, got '-0.5'"),
        (["--nugget", "nan"], "argument --nugget: expected a number >= 0, got 'nan'"),
        (["--max-iter", "0"], "argument --max-iter: expected a positive integer"),
        (["--tol", "x"], "argument --tol: expected a positive number"),
        (["--method", "fast"], "argument --method: invalid choice"),
        (["--bogus"], "unrecognized arguments: --bogus"),
    ],
)
def test_cli_usage_errors(tmp_path, args, message):
    """Every usage error: exit 2, ONE line on stderr (no argparse usage block), nothing written."""
    src, dst = tmp_path / "in.csv", tmp_path / "out.csv"
    reach_motions(n_motions=1).to_csv(src, index=False)
    run = cli("rectify-motion", src, "-o", dst, "--model", "seated-reach", "--time-scale", "3", *args)
    assert run.returncode == 2, run.stderr
    assert message in run.stderr and "Traceback" not in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1, run.stderr
    assert not os.path.exists(dst)
    run = cli("rectify-motion", src, "-o", dst, "--model", "seated-reach")
    assert run.returncode == 2 and "--time-scale" in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1, run.stderr


def test_cli_output_suffix_error_lists_every_suffix_rectify_motion_writes(tmp_path):
    src = tmp_path / "in.csv"
    reach_motions(n_motions=1).to_csv(src, index=False)
    run = cli("rectify-motion", src, "-o", tmp_path / "out.xyz", "-m", "seated-reach", "--time-scale", "3")
    assert run.returncode == 2, run.stderr
    assert len(run.stderr.strip().splitlines()) == 1, run.stderr
    for suffix in (".csv", ".parquet", ".mot", ".trc", ".bvh"):
        assert suffix in run.stderr, suffix
    assert not os.path.exists(tmp_path / "out.xyz")
