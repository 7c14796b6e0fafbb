"""rectify_frame / forward_frame / fit_frame on Dask DataFrames, on a real two-worker LocalCluster."""

import numpy as np
import pandas as pd
import pytest

dd = pytest.importorskip("dask.dataframe")
distributed = pytest.importorskip("distributed")

from rectipose.models import seated_reach  # noqa: E402
from rectipose.tables import fit_frame, forward_frame, rectify_frame  # noqa: E402

REACH = seated_reach()
SD = [1.0, 1.0, 2.0, 2.0, 2.0, 3.0, 3.0]


@pytest.fixture(scope="module")
def client():
    """Two worker processes, one thread each: partitions really travel (pickled) to other processes."""
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster, distributed.Client(cluster) as client:  # fmt: skip
        yield client


def reach_table(n, seed=0):
    rng = np.random.default_rng(seed)
    base = np.array([-15.0, 2.0, 10.0, 45.0, 10.0, 30.0, 70.0])
    true = base + rng.normal(0.0, [5, 2, 4, 10, 8, 10, 15], size=(n, 7))
    lens = REACH.lengths * rng.uniform(0.9, 1.1, size=(n, 1))
    hand = REACH.forward(np.deg2rad(true), lens)[:, -1]
    df = pd.DataFrame(true + rng.normal(0.0, SD, size=(n, 7)), columns=list(REACH.angle_names))
    df.insert(0, "trial", np.arange(n) * 10)
    df[list(REACH.segment_names)] = lens
    df[["hand_target_x", "hand_target_y", "hand_target_z"]] = hand
    df.loc[7, "hand_target_x"] = 5000.0  # out of reach
    df.loc[13, "elbow_flexion"] = np.nan  # missing value
    return df


def test_rectify_frame_dask_is_lazy_and_identical_to_pandas(client):
    """A Dask frame comes back as a lazy Dask frame with the pandas columns and dtypes; computed on
    the cluster it equals the pandas result exactly, rows in order, failures flagged the same way."""
    df = reach_table(40)
    ddf = dd.from_pandas(df, npartitions=4)
    out = rectify_frame(ddf, "seated-reach", sd=SD, method="exact")
    assert isinstance(out, dd.DataFrame) and out.npartitions == 4
    ref = rectify_frame(ddf.compute(), "seated-reach", sd=SD, method="exact")  # pandas path, same input
    assert list(out.columns) == list(ref.columns)
    assert out.dtypes.equals(ref.dtypes)  # the explicit meta matches what partitions produce
    got = client.compute(out).result()
    pd.testing.assert_frame_equal(got, ref, check_exact=True)
    assert got.loc[7, "status"] == "out of reach" and got.loc[13, "status"] == "missing value"
    # the numbers also equal those of the original pandas frame
    plain = rectify_frame(df, "seated-reach", sd=SD, method="exact")
    new = [c for c in plain.columns if c not in df.columns]
    pd.testing.assert_frame_equal(got[new], plain[new], check_exact=True)


def test_forward_and_fit_frames_on_dask(client):
    """forward_frame and fit_frame partition by partition give the pandas results."""
    df = reach_table(20).drop(columns=["hand_target_x", "hand_target_y", "hand_target_z"])
    df = df.dropna()
    ddf = dd.from_pandas(df, npartitions=3)
    pts = forward_frame(ddf, REACH)
    cols = [f"{p}_{ax}" for p in REACH.point_names for ax in "xyz"]
    fit = fit_frame(pts[["trial"] + cols], REACH)
    got = client.compute(fit).result()
    ref = fit_frame(forward_frame(df, REACH)[["trial"] + cols], REACH)
    pd.testing.assert_frame_equal(got, ref, check_exact=True)
    np.testing.assert_allclose(got[list(REACH.segment_names)], df[list(REACH.segment_names)], rtol=1e-9)


def test_column_errors_are_raised_eagerly(client):
    """Bad columns are reported when the graph is built, not when it runs."""
    ddf = dd.from_pandas(reach_table(10).rename(columns={"torso": "torso_len"}), npartitions=2)
    with pytest.raises(ValueError, match="Missing column 'torso_flexion'"):
        rectify_frame(ddf.drop(columns="torso_flexion"), REACH)


def test_string_columns_have_the_pandas_dtypes(client):
    """Dask stores strings as string[pyarrow] (missing value <NA>); the Dask result's string columns,
    passed-through and new, come back with the dtypes of the pandas result on the original frame (the
    meta says so too), missing values included."""
    df = reach_table(16)
    df.insert(0, "subject", [f"S{i // 4}" for i in range(16)])
    df["note"] = ["x", None] * 8
    ref = rectify_frame(df, "seated-reach", sd=SD)  # the pandas path, on the frame the user has
    ddf = dd.from_pandas(df, npartitions=3)
    out = rectify_frame(ddf, "seated-reach", sd=SD)
    assert out.dtypes.equals(ref.dtypes)
    got = client.compute(out).result()
    strings = ["subject", "note", "status"]
    pd.testing.assert_frame_equal(got[strings], ref[strings], check_dtype=True, check_exact=True)
    pd.testing.assert_frame_equal(got, ref, check_dtype=True, check_exact=True)
    assert got["note"].isna().sum() == 8
    fwd = client.compute(forward_frame(ddf.drop(columns=["hand_target_x"]), REACH)).result()
    ref_fwd = forward_frame(df.drop(columns=["hand_target_x"]), REACH)
    pd.testing.assert_frame_equal(fwd, ref_fwd, check_dtype=True)


def test_whole_body_tree_with_partial_targets_on_dask(client):
    """A whole-body tree (slides in mm, 12 constraint rows on five points of four branches, two of them
    partial, by the target columns present): the Dask result equals the pandas one exactly, a row with
    a missing value flagged the same way, and a frame without the partial columns leaves them free."""
    from _linkages import DRIVE_SD, drive_table

    body, df = drive_table(8)
    df.loc[5, "left_heel_target_y"] = np.nan
    for frame in (df, df.drop(columns=["left_heel_target_y", "right_ball_target_z"])):
        ddf = dd.from_pandas(frame, npartitions=3)
        out = rectify_frame(ddf, "whole-body", sd=DRIVE_SD, method="exact", limits=True)
        assert isinstance(out, dd.DataFrame)
        ref = rectify_frame(frame, "whole-body", sd=DRIVE_SD, method="exact", limits=True)
        assert out.dtypes.equals(ref.dtypes)
        got = client.compute(out).result()
        pd.testing.assert_frame_equal(got, ref, check_exact=True)
        ok = got["status"] == "ok"
        for col in [c for c in frame.columns if "_target_" in c]:
            point = col.replace("_target_", "_")
            np.testing.assert_allclose(got.loc[ok, point], frame.loc[ok, col], atol=1e-6)
        assert "left_heel_target_y" not in frame or got.loc[5, "status"] == "missing value"
    assert ok.all() and np.max(np.abs(got["left_heel_y"] + 500.0)) > 1.0  # no longer held on the floor
    assert got[[f"{s}_rectified" for s in body.slide_names]].eq(0.0).all().all()  # mm, SD 0: at the H-point
