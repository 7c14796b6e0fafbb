"""rectify_frame on a whole-body tree: several points on different branches, partial targets as the
target columns present or absent, slides in mm (pandas; the Dask path is in test_dask.py)."""

import numpy as np
import pytest

pd = pytest.importorskip("pandas")

from _linkages import DRIVE_SD, drive_table  # noqa: E402

from rectipose import rectify  # noqa: E402
from rectipose.tables import rectify_frame  # noqa: E402

N = 6


def rectified_theta(body, out):
    values = out[[f"{c}_rectified" for c in body.coordinate_names]].to_numpy()
    return np.where(body.is_slide, values, np.deg2rad(values))


def targets_present(frame):
    """{point: {axis: column}} of the target columns in the frame."""
    found = {}
    for col in frame.columns:
        if "_target_" in col:
            point, axis = col.rsplit("_target_", 1)
            found.setdefault(point, {})[axis] = col
    return found


def check_meets(body, frame, out):
    """Forward kinematics of the written coordinates gives the written points and meets every target
    column present (and only those)."""
    theta = rectified_theta(body, out)
    pts = body.forward(theta)
    cols = [f"{p}_{a}" for p in body.point_names for a in "xyz"]
    np.testing.assert_allclose(pts.reshape(len(out), -1), out[cols].to_numpy(), atol=1e-9)
    for point, axes in targets_present(frame).items():
        j = body.point_names.index(point)
        for axis, col in axes.items():
            np.testing.assert_allclose(pts[:, j, "xyz".index(axis)], frame[col].to_numpy(), atol=1e-6)
    return theta, pts


def test_partial_targets_on_several_branches_pandas():
    body, frame = drive_table(N)
    out = rectify_frame(frame, "whole-body", sd=DRIVE_SD, method="exact", limits=True)
    assert out["status"].tolist() == ["ok"] * N
    theta, pts = check_meets(body, frame, out)
    # slides in mm with SD 0: the pelvis stays exactly at the H-point; limits hold
    np.testing.assert_array_equal(theta[:, body.is_slide], 0.0)
    assert np.all((theta >= body.limits[:, 0] - 1e-9) & (theta <= body.limits[:, 1] + 1e-9))
    # the free axes of partially constrained points are free: the left heel slides along the floor
    assert out["left_heel_x"].std() > 1.0 and out["left_heel_z"].std() > 1.0
    # the same rows through rectify() with a target mapping (the table unit conversions are right)
    table = frame[list(body.coordinate_names)].to_numpy()
    theta0 = np.where(body.is_slide, table, np.deg2rad(table))
    cov = np.diag(np.where(body.is_slide, 0.0, np.deg2rad(5.0)) ** 2)
    pelvis = [body.coordinate_names.index(n) for n in ("pelvis_tilt", "pelvis_list", "pelvis_rotation")]
    cov[pelvis, pelvis] = np.deg2rad(2.0) ** 2
    present = targets_present(frame)
    target = {p: {a: frame[c].to_numpy() for a, c in axes.items()} for p, axes in present.items()}
    res = rectify(body, theta0, target, cov, method="exact", limits=True)
    np.testing.assert_allclose(theta, res.theta, atol=1e-9)


def test_absent_target_columns_leave_those_coordinates_free():
    """Without left_heel_target_y the left heel is no longer held on the floor; the other targets still
    hold; without any target column of the right ball, neither is it."""
    body, frame = drive_table(N)
    fewer = frame.drop(columns=["left_heel_target_y", "right_ball_target_y", "right_ball_target_z"])
    out = rectify_frame(fewer, "whole-body", sd=DRIVE_SD, method="exact", limits=True)
    assert out["status"].tolist() == ["ok"] * N
    check_meets(body, fewer, out)
    assert np.max(np.abs(out["left_heel_y"] + 500.0)) > 1.0
    assert np.max(np.abs(out["right_ball_y"] + 440.0)) > 1.0


def test_a_bad_row_is_flagged_and_does_not_sink_the_others():
    body, frame = drive_table(N)
    frame.loc[2, "right_ball_target_z"] = np.nan
    frame.loc[4, "left_knee_flexion"] = np.nan  # (an out-of-reach row costs seconds on the NumPy path)
    out = rectify_frame(frame, "whole-body", sd=DRIVE_SD, method="exact", limits=True)
    assert out.loc[2, "status"] == "missing value"
    assert out.loc[4, "status"] == "missing value"
    good = [0, 1, 3, 5]
    assert out.loc[good, "status"].tolist() == ["ok"] * 4
    alone = rectify_frame(
        frame.loc[good].reset_index(drop=True), "whole-body", sd=DRIVE_SD, method="exact", limits=True
    )
    np.testing.assert_allclose(rectified_theta(body, out.loc[good]), rectified_theta(body, alone), atol=1e-9)
