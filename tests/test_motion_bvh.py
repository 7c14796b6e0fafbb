"""BVH motions in and out of whole-motion rectification: Python (read_bvh -> rectify_motion ->
write_bvh) and ``rectipose rectify-motion walk.bvh --targets t.csv -o out.bvh``.

Positions of the re-read files are checked against an independent evaluation (scipy
``Rotation`` composed joint by joint, as BVH readers do), not against our forward kinematics.
"""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
import types

import numpy as np
import pandas as pd
import pytest
from _bvh import bvh_text, scipy_positions

import rectipose
from rectipose.cli import main
from rectipose.covariance import diagonal, time_kernel
from rectipose.io import read_bvh, write_bvh

CLI = "import sys; from rectipose.cli import main; sys.exit(main())"

# (name, parent, offset, channels); End Sites have channels None
SKELETON = [
    ("Hips", None, (0.0, 90.0, 0.0), "Xposition Yposition Zposition Zrotation Xrotation Yrotation"),
    ("LeftLeg", "Hips", (9.0, -5.0, 0.0), "Zrotation Xrotation Yrotation"),
    ("LeftFoot", "LeftLeg", (0.0, -80.0, 0.0), "Xrotation Zrotation"),
    ("LeftFoot_end", "LeftFoot", (0.0, -5.0, 12.0), None),
    ("RightArm", "Hips", (-15.0, 50.0, 0.0), "Zrotation Yrotation Xrotation"),
    ("RightHand", "RightArm", (0.0, -55.0, 0.0), "Yrotation Xrotation"),
    ("RightHand_end", "RightHand", (0.0, -10.0, 0.0), None),
]
N_FRAMES, FRAME_TIME = 10, 0.05
HAND, FOOT = "RightHand_end", "LeftFoot_end"


def _names():
    return [f"{n}_{c}" for n, _, _, ch in SKELETON if ch for c in ch.split()]


def _text(frames, frame_time=FRAME_TIME):
    return bvh_text(SKELETON, frames, frame_time)


def positions(row):
    return scipy_positions(SKELETON, row)


def frames_in_file(path):
    """The frames of a BVH file as written (degrees / file unit), read without rectipose."""
    lines = path.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("Frame Time:")) + 1
    return np.array([[float(v) for v in line.split()] for line in lines[start:] if line.strip()])


@pytest.fixture
def walk(tmp_path):
    """A smooth predicted motion (an eased move) whose foot slides and whose hand misses."""
    names = _names()
    s = np.linspace(0, 1, N_FRAMES)[:, None]
    rng = np.random.default_rng(3)
    start = rng.normal(0, 4, len(names))
    end = start + rng.normal(0, 12, len(names))
    start[names.index("Hips_Yposition")] = end[names.index("Hips_Yposition")] = 0.0
    frames = start + (end - start) * (3 * s**2 - 2 * s**3)
    path = tmp_path / "walk.bvh"
    path.write_text(_text(frames))
    foot = positions(frames[0])[FOOT]  # planted: where it starts
    hand = positions(frames[-1])[HAND] + np.array([4.0, 6.0, 8.0])  # the end misses this
    return path, frames, foot, hand


def cli(*args, subprocess_=False):
    """Run the command line; in this process (fast) unless ``subprocess_``: then as a user does."""
    if subprocess_:
        return subprocess.run([sys.executable, "-c", CLI, *map(str, args)], capture_output=True, text=True)
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = main([str(a) for a in args])
    return types.SimpleNamespace(returncode=code, stderr=err.getvalue())


def targets_table(frames, foot, hand, key="frame"):
    rows = []
    for f in frames:
        row = {"frame": f} if key == "frame" else {"time": f * FRAME_TIME}
        row.update({f"{FOOT}_target_{a}": v for a, v in zip("xyz", foot)})
        row.update({f"{HAND}_target_{a}": (v if f == N_FRAMES - 1 else np.nan) for a, v in zip("xyz", hand)})
        rows.append(row)
    return pd.DataFrame(rows)


def test_python_bvh_to_rectified_bvh(walk, tmp_path):
    path, given, foot, hand = walk
    linkage, theta, frame_time = read_bvh(path)
    targets = {f: {FOOT: foot} for f in range(N_FRAMES)}  # the foot at every frame
    targets[N_FRAMES - 1][HAND] = hand  # the hand at the end
    cov = diagonal(np.where(linkage.is_slide, 2.0, 5.0), degrees=True, is_slide=linkage.is_slide)
    K = time_kernel(frame_time * np.arange(N_FRAMES), scale=4 * frame_time, nugget=1e-6)
    res = rectipose.rectify_motion(linkage, theta, targets, cov, time_cov=K, method="exact")
    assert str(res.status) == "ok"
    out = tmp_path / "walk_rectified.bvh"
    write_bvh(out, linkage, res.theta, frame_time)
    again, theta2, time2 = read_bvh(out)
    assert again.coordinate_names == linkage.coordinate_names and time2 == pytest.approx(frame_time)
    np.testing.assert_allclose(theta2, res.theta, rtol=1e-11, atol=1e-12)  # round-off of 12 digits
    written = frames_in_file(out)
    miss_before = max(np.linalg.norm(positions(row)[FOOT] - foot) for row in given)
    assert miss_before > 1.0  # the prediction's foot slides
    for row in written:
        np.testing.assert_allclose(positions(row)[FOOT], foot, atol=1e-8)
    np.testing.assert_allclose(positions(written[-1])[HAND], hand, atol=1e-8)
    # the motion stays smooth: RMS second differences of the angles (radians) of the prediction's order
    rot = ~linkage.is_slide
    assert rectipose.second_difference(res.theta[:, rot]) < 3 * rectipose.second_difference(theta[:, rot])


def _run_bvh(walk, tmp_path, targets, *args, out="out.bvh"):
    path = walk[0]
    src = tmp_path / "targets.csv"
    targets.to_csv(src, index=False)
    dst = tmp_path / out
    return cli("rectify-motion", path, "--targets", src, "-o", dst, *args), dst


def test_cli_bvh_round_trip_equals_python(walk, tmp_path):
    path, given, foot, hand = walk
    last = N_FRAMES - 1
    table = targets_table([0, last], foot, hand)
    run, dst = _run_bvh(walk, tmp_path, table, "--time-scale", 3, "--method", "exact")
    assert run.returncode == 0, run.stderr
    assert "1 motion, 1 solved" in run.stderr
    # the same problem in Python: the kernel on frame numbers, SD 1 degree (1 cm for slides)
    linkage, theta, frame_time = read_bvh(path)
    cov = diagonal(np.ones(linkage.dof), degrees=True, is_slide=linkage.is_slide)
    want = rectipose.rectify_motion(
        linkage, theta, {0: {FOOT: foot}, last: {FOOT: foot, HAND: hand}}, cov,
        time_cov=time_kernel(np.arange(N_FRAMES), 3.0), method="exact",
    )  # fmt: skip
    again, theta2, time2 = read_bvh(dst)
    assert again.point_names == linkage.point_names and time2 == pytest.approx(frame_time)
    np.testing.assert_allclose(theta2, want.theta, rtol=1e-9, atol=1e-10)
    written = frames_in_file(dst)
    np.testing.assert_allclose(positions(written[0])[FOOT], foot, atol=1e-8)
    np.testing.assert_allclose(positions(written[-1])[FOOT], foot, atol=1e-8)
    np.testing.assert_allclose(positions(written[-1])[HAND], hand, atol=1e-8)
    # unconstrained frames change smoothly: the correction grows into the last frame, no jump
    delta = theta2 - theta
    step = np.linalg.norm(np.diff(delta, axis=0), axis=1)
    assert np.linalg.norm(delta[last]) > 0.05 and step.max() < 0.5 * np.linalg.norm(delta[last])
    rot = ~linkage.is_slide  # smoothness: RMS second differences of the angles, radians
    assert rectipose.second_difference(theta2[:, rot]) < 1.5 * rectipose.second_difference(theta[:, rot])
    # frame by frame (no correlation over time) jumps into the last frame instead
    alone = rectipose.rectify_motion(
        linkage, theta, {0: {FOOT: foot}, last: {FOOT: foot, HAND: hand}}, cov,
        time_cov=np.eye(N_FRAMES), method="exact",
    )  # fmt: skip
    assert rectipose.second_difference(alone.theta[:, rot]) > 3 * rectipose.second_difference(theta2[:, rot])
    assert np.linalg.norm(np.diff(alone.theta - theta, axis=0), axis=1).max() == pytest.approx(
        np.linalg.norm(alone.theta[last] - theta[last])
    )  # all of the correction in one step

    # a time column in seconds: the kernel on seconds, the same motion
    run, dst_t = _run_bvh(
        walk, tmp_path, targets_table([0, last], foot, hand, key="time"),
        "--time-scale", 3 * FRAME_TIME, "--method", "exact", out="out_t.bvh",
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    np.testing.assert_allclose(read_bvh(dst_t)[1], theta2, rtol=1e-9, atol=1e-10)

    # the long table: motion, frame, time, the channels (degrees), then the results
    run, csv = _run_bvh(walk, tmp_path, table, "--time-scale", 3, "--method", "exact", out="out.csv")
    assert run.returncode == 0, run.stderr
    out = pd.read_csv(csv)
    assert out.columns[:4].tolist() == ["motion", "frame", "time", linkage.coordinate_names[0]]
    assert len(out) == N_FRAMES and set(out["motion"]) == {"walk"} and (out["status"] == "ok").all()
    np.testing.assert_allclose(out[linkage.coordinate_names].to_numpy(), given, rtol=1e-12)
    assert out["constrained"].tolist() == [True] + [False] * (N_FRAMES - 2) + [True]
    np.testing.assert_allclose(out["time"], FRAME_TIME * np.arange(N_FRAMES))
    # an OpenSim motion: times in seconds, degrees
    run, mot = _run_bvh(walk, tmp_path, table, "--time-scale", 3, "--method", "exact", out="out.mot")
    assert run.returncode == 0, run.stderr
    body = pd.read_csv(mot, sep="\t", skiprows=mot.read_text().splitlines().index("endheader") + 1)
    np.testing.assert_allclose(body["time"], FRAME_TIME * np.arange(N_FRAMES), atol=1e-12)
    np.testing.assert_allclose(body[linkage.coordinate_names].to_numpy()[:, rot],
                               np.rad2deg(theta2[:, rot]), rtol=1e-8, atol=1e-8)  # fmt: skip
    # and the position channels in metres (the skeleton is labelled cm: BVH states no unit)
    np.testing.assert_allclose(
        body[linkage.slide_names].to_numpy(), 0.01 * theta2[:, ~rot], rtol=1e-8, atol=1e-10
    )


def test_cli_flagged_motion_keeps_prediction(walk, tmp_path):
    path, given, foot, hand = walk
    # target cells all empty: nothing to rectify; the prediction is written, exit 1
    empty = targets_table([N_FRAMES - 1], foot, hand)
    empty.loc[:, [c for c in empty.columns if "_target_" in c]] = np.nan
    run, dst = _run_bvh(walk, tmp_path, empty, "--time-scale", 3)
    assert run.returncode == 1, run.stderr
    assert "1 failed (missing value: 1)" in run.stderr and "Traceback" not in run.stderr
    np.testing.assert_allclose(frames_in_file(dst), given, rtol=1e-11, atol=1e-11)
    # out of reach: flagged (exit 1), the file written from the table's rectified columns
    far = targets_table([N_FRAMES - 1], foot, np.array([5000.0, 0.0, 0.0]))
    run, dst = _run_bvh(walk, tmp_path, far, "--time-scale", 3)
    assert run.returncode == 1 and "out of reach: 1" in run.stderr, run.stderr
    run_csv, csv = _run_bvh(walk, tmp_path, far, "--time-scale", 3, out="far.csv")
    out = pd.read_csv(csv)
    assert set(out["status"]) == {"out of reach"}
    np.testing.assert_allclose(
        frames_in_file(dst), out[[f"{c}_rectified" for c in _names()]].to_numpy(), rtol=1e-11, atol=1e-10
    )


def _bad_bvh(walk):
    path = walk[0]
    text = path.read_text().splitlines()
    text[-1] += " 1.0"  # a frame with one value too many
    path.write_text("\n".join(text) + "\n")
    return None


@pytest.mark.parametrize(
    ("case", "message"),
    [
        ("frames", "frames [10, 12] that do not exist"),
        ("time", "Expected times in targets file"),
        ("twice", "got frames [3] on several rows"),
        ("text", "Expected numbers in column 'RightHand_end_target_x' of targets file"),
        ("clash", "Expected no column 'Hips_Xrotation' in targets file"),
        ("channels", "line 47: expected 16 values in frame 10 of the file (frame index 9; one per channel)"),
        ("model", "--model: not with a .bvh INPUT"),
        ("stature", "--stature: not with a .bvh INPUT"),
        ("no targets", "--targets FILE is required with a .bvh INPUT"),
        ("table to bvh", "Expected a .bvh INPUT for a .bvh output"),
        ("targets with table", "--targets: only with a .bvh INPUT"),
        ("two motions", "Expected one motion (column 'motion')"),
    ],
)
def test_cli_bad_inputs_one_line_exit_2(walk, tmp_path, case, message):
    path, given, foot, hand = walk
    table = targets_table([0, N_FRAMES - 1], foot, hand)
    args = ["--targets", tmp_path / "targets.csv"]
    src = path
    out = "out.bvh"
    if case == "frames":
        table = targets_table([0, 10, 12], foot, hand)
    elif case == "time":
        table = targets_table([0], foot, hand, key="time")
        table.loc[0, "time"] = 0.07
    elif case == "twice":
        table = targets_table([3, 3], foot, hand)
    elif case == "text":
        table = table.astype({f"{HAND}_target_x": object})
        table.loc[1, f"{HAND}_target_x"] = "1,5"
    elif case == "clash":
        table["Hips_Xrotation"] = 0.0
    elif case == "channels":
        _bad_bvh(walk)
    elif case == "model":
        args += ["--model", path]
    elif case == "stature":
        args += ["--stature", 1750]
    elif case == "no targets":
        args = []
    elif case in ("table to bvh", "targets with table", "two motions"):
        src = tmp_path / "motion.csv"
        linkage, theta, _ = read_bvh(path)
        long = rectipose.tables.bvh_motion_frame(linkage, theta, FRAME_TIME, table)
        if case == "two motions":
            long = pd.concat([long, long.assign(motion="other")])
            out = "out.mot"
        long.to_csv(src, index=False)
        args = ["--model", path] if case != "targets with table" else args + ["--model", path]
        out = "out.csv" if case == "targets with table" else out
    table.to_csv(tmp_path / "targets.csv", index=False)
    dst = tmp_path / out
    dst.write_text("keep me\n")  # an existing output is left as it was
    run = cli("rectify-motion", src, *args, "-o", dst, "--time-scale", 3, subprocess_=case == "channels")
    assert run.returncode == 2, (run.returncode, run.stderr)
    assert message in run.stderr, run.stderr
    assert "Traceback" not in run.stderr and len(run.stderr.strip().splitlines()) == 1
    assert dst.read_text() == "keep me\n"
    assert sorted(os.listdir(tmp_path)) == sorted({src.name, "targets.csv", "walk.bvh", dst.name})


def test_bvh_motion_frame_matches_rectify_motion_frame(walk):
    """The Python table route: bvh_motion_frame then rectify_motion_frame is the CLI's table."""
    path, given, foot, hand = walk
    linkage, theta, frame_time = read_bvh(path)
    table = rectipose.tables.bvh_motion_frame(
        linkage, theta, frame_time, targets_table([N_FRAMES - 1], foot, hand), name="walk"
    )
    out = rectipose.tables.rectify_motion_frame(table, linkage, time_scale=3.0, time="frame")
    cov = diagonal(np.ones(linkage.dof), degrees=True, is_slide=linkage.is_slide)
    want = rectipose.rectify_motion(
        linkage, theta, {-1: {FOOT: foot, HAND: hand}}, cov, time_cov=time_kernel(np.arange(N_FRAMES), 3.0)
    )
    got = out[[f"{c}_rectified" for c in linkage.coordinate_names]].to_numpy()
    np.testing.assert_allclose(np.where(linkage.is_slide, got, np.deg2rad(got)), want.theta, atol=1e-12)


def test_documented_example_command(tmp_path):
    """The command of docs/howto/motions.rst on examples/reach.bvh: feet kept, the hand on its target."""
    root = os.path.join(os.path.dirname(__file__), "..", "examples")
    dst = tmp_path / "reach_rectified.bvh"
    src, targets = os.path.join(root, "reach.bvh"), os.path.join(root, "reach_targets.csv")
    run = cli("rectify-motion", src, "--targets", targets, "-o", dst, "--time-scale", 8, "--sd", 5)
    assert run.returncode == 0, run.stderr
    linkage, theta, frame_time = read_bvh(dst)
    given = read_bvh(os.path.join(root, "reach.bvh"))[1]
    points = linkage.forward(theta)
    index = linkage.point_names.index
    for _, row in pd.read_csv(targets).iterrows():
        for point in ("LeftFoot_end", "RightFoot_end", "RightHand_end"):
            want = row[[f"{point}_target_{a}" for a in "xyz"]].to_numpy(float)
            if np.isfinite(want).all():
                np.testing.assert_allclose(points[int(row["frame"]), index(point)], want, atol=1e-8)
    slide = np.abs(points[:, index("LeftFoot_end")] - [9.0, 0.0, 14.0]).max()
    before = np.abs(linkage.forward(given)[:, index("LeftFoot_end")] - [9.0, 0.0, 14.0]).max()
    assert before > 5.0 and slide < 0.5  # cm: between the constrained frames too (0.26)


def test_cli_table_of_one_motion_to_mot_in_frame_order(walk, tmp_path):
    """A long table (rows shuffled) on a BVH skeleton: ``-o .mot`` writes its frames in time order."""
    path, given, foot, hand = walk
    linkage, theta, frame_time = read_bvh(path)
    long = rectipose.tables.bvh_motion_frame(linkage, theta, frame_time, targets_table([9], foot, hand))
    src = tmp_path / "motion.csv"
    long.sample(frac=1.0, random_state=1).to_csv(src, index=False)
    run = cli("rectify-motion", src, "--model", path, "-o", tmp_path / "out.mot", "--time-scale", 0.15)
    assert run.returncode == 0, run.stderr
    run = cli("rectify-motion", src, "--model", path, "-o", tmp_path / "out.csv", "--time-scale", 0.15)
    assert run.returncode == 0, run.stderr
    table = pd.read_csv(tmp_path / "out.csv").sort_values("time")
    mot = (tmp_path / "out.mot").read_text().splitlines()
    body = pd.read_csv(tmp_path / "out.mot", sep="\t", skiprows=mot.index("endheader") + 1)
    np.testing.assert_allclose(body["time"], FRAME_TIME * np.arange(N_FRAMES), atol=1e-12)
    names = linkage.coordinate_names
    rot = ~linkage.is_slide
    got, want = body[names].to_numpy(), table[[f"{c}_rectified" for c in names]].to_numpy()
    np.testing.assert_allclose(got[:, rot], want[:, rot], rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(got[:, ~rot], 0.01 * want[:, ~rot], rtol=1e-8, atol=1e-10)  # cm -> m
