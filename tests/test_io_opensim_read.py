"""OpenSim .mot and .trc files read back: our writers' files, hand-written ones as documented, bad ones.

The hand-written files follow OpenSim's documentation ("Motion (.mot) Files", "Storage (.sto) Files",
"Marker (.trc) Files") and what opensim-core's TRCFileAdapter writes (a tab after every value);
their expected values are written out here, not produced by rectipose.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import rectipose
from rectipose.io import marker_names, read_mot, read_trc, write_mot, write_trc

URDF = Path(__file__).parent / "data" / "humanoid.urdf"


def rail(unit):
    """Two slides (tx, ty) then an angle (turn), in ``unit``."""
    seg = rectipose.Segment(
        "rail", "cart", 10.0, axes="Z", angles=["turn"], slides="XY", slide_names=["tx", "ty"]
    )
    return rectipose.Linkage([seg], unit=unit)


# ---------------------------------------------------------------------------------------------
# Round trips


@pytest.mark.parametrize("unit", ["m", "cm", "mm"])
def test_mot_round_trip_in_the_linkages_units(tmp_path, unit):
    model = rail(unit)
    rng = np.random.default_rng(0)
    theta = np.column_stack([rng.uniform(-500, 500, (5, 2)), rng.uniform(-3, 3, 5)])
    theta[2] = np.nan  # a posture not solved
    time = np.array([0.0, 0.01, 0.025, 0.5, 2.0])
    path = tmp_path / "rail.mot"
    write_mot(path, model, theta, time, name="trial 1")
    got = read_mot(path, model)
    assert got.name == "trial 1" and got.in_degrees and got.columns == ["tx", "ty", "turn"]
    assert got.units == [unit, unit, "rad"]
    assert got.header["nRows"] == "5" and got.header["nColumns"] == "4" and got.header["inDegrees"] == "yes"
    np.testing.assert_allclose(got.time, time, rtol=1e-12)
    np.testing.assert_allclose(got.values, theta, rtol=1e-9)  # NaN where NaN (10 significant digits)
    assert np.isnan(got.values[2]).all()
    # without the linkage: the file's own numbers, metres and degrees
    raw = read_mot(path)
    assert raw.units is None and raw.columns == ["tx", "ty", "turn"]
    metres = {"m": 1.0, "cm": 0.01, "mm": 0.001}[unit]
    np.testing.assert_allclose(raw.values[:, :2], theta[:, :2] * metres, rtol=1e-9)
    np.testing.assert_allclose(raw.values[:, 2], np.rad2deg(theta[:, 2]), rtol=1e-9)


def test_mot_round_trip_of_a_urdf_and_a_whole_body_model(tmp_path):
    for model in (rectipose.Linkage.from_urdf(URDF), rectipose.models.whole_body()):
        lo, hi = np.where(np.isfinite(model.limits), model.limits, [[-1.0, 1.0]]).T
        theta = np.random.default_rng(1).uniform(lo, hi, (3, model.dof))
        write_mot(tmp_path / "m.mot", model, theta)
        got = read_mot(tmp_path / "m.mot", model)
        np.testing.assert_allclose(got.values, theta, rtol=1e-9, atol=1e-12)
        np.testing.assert_array_equal(got.time, [0.0, 1.0, 2.0])


def test_trc_round_trip(tmp_path):
    body = rectipose.Linkage.from_urdf(URDF)
    theta = np.random.default_rng(2).uniform(-0.5, 0.5, (4, body.dof))
    points = body.forward(theta)
    path = tmp_path / "points.trc"
    write_trc(path, body, points, time=[0.0, 0.02, 0.04, 0.06])
    got = read_trc(path)
    index = [body.point_names.index(m) for m in marker_names(body)]
    assert got.markers == marker_names(body) and got.unit == "m" and got.rate == pytest.approx(50.0)
    np.testing.assert_array_equal(got.frames, [1, 2, 3, 4])
    np.testing.assert_allclose(got.time, [0.0, 0.02, 0.04, 0.06])
    np.testing.assert_allclose(got.points, points[:, index], rtol=1e-9, atol=1e-12)
    assert got.header["Units"] == "m" and got.header["NumFrames"] == "4"
    # in another unit: converted
    np.testing.assert_allclose(
        read_trc(path, unit="mm").points, 1000 * points[:, index], rtol=1e-9, atol=1e-9
    )
    # a 2-D arm: z = 0; a point not solved: NaN
    arm = rectipose.models.planar_arm([300.0, 250.0])
    pts = arm.forward([[0.3, 0.2], [np.nan, 0.0]])
    write_trc(tmp_path / "arm.trc", arm, pts, markers=["p2"])
    got = read_trc(tmp_path / "arm.trc", unit="cm")
    assert got.markers == ["p2"] and got.unit == "cm"
    np.testing.assert_allclose(got.points[0, 0], [*(pts[0, 2] / 10), 0.0], rtol=1e-9)
    assert np.isnan(got.points[1]).all()


# ---------------------------------------------------------------------------------------------
# Files written by hand in OpenSim's documented layout

# OpenSim 4 header (version, inDegrees), the S.I. line and "Angles are in degrees." of the documented
# form 2, CRLF line endings, columns separated by spaces and tabs, an extra column the model lacks.
OPENSIM_MOT = (
    "Coordinates\r\nversion=1\r\nnRows=3\r\nnColumns=5\r\ninDegrees=yes\r\n\r\n"
    "Units are S.I. units (second, meters, Newtons, ...)\r\nAngles are in degrees.\r\n\r\nendheader\r\n"
    "time\tpelvis_tx\thip_flexion_r  knee_angle_r\tankle_angle_r\r\n"
    "0.00000000\t0.1000\t30.0   -45.0\t5.0\r\n"
    "0.01000000\t0.1100\t31.5\t-44.0\t5.5\r\n"
    "0.02000000 0.1250 33.0 -42.5 6.0\r\n"
)


def leg(unit="mm"):
    """pelvis_tx (a slide along x), then hip_flexion_r and knee_angle_r (angles about z)."""
    pelvis = rectipose.Segment("pelvis", "hip", 0.0, axes=None, slides="X", slide_names=["pelvis_tx"])
    thigh = rectipose.Segment("thigh", "knee", 400.0, axes="Z", angles=["hip_flexion_r"])
    shank = rectipose.Segment("shank", "ankle", 380.0, axes="Z", angles=["knee_angle_r"])
    return rectipose.Linkage([pelvis, thigh, shank], root="ground", unit=unit)


def test_read_a_hand_written_opensim_mot(tmp_path):
    path = tmp_path / "subject01_walk1_ik.mot"
    path.write_bytes(OPENSIM_MOT.encode())
    got = read_mot(path, leg("mm"))
    assert got.name == "Coordinates" and got.columns == ["pelvis_tx", "hip_flexion_r", "knee_angle_r"]
    np.testing.assert_allclose(got.time, [0.0, 0.01, 0.02])
    want = np.array([[100.0, 30.0, -45.0], [110.0, 31.5, -44.0], [125.0, 33.0, -42.5]])  # mm, degrees
    want[:, 1:] *= np.pi / 180
    np.testing.assert_allclose(got.values, want, rtol=1e-12)
    assert read_mot(path, leg("m")).values[2, 0] == pytest.approx(0.125)
    raw = read_mot(path)
    assert raw.columns == ["pelvis_tx", "hip_flexion_r", "knee_angle_r", "ankle_angle_r"]
    np.testing.assert_allclose(raw.values[1], [0.11, 31.5, -44.0, 5.5])


def test_read_a_simm_header_and_an_inDegrees_no_storage_file(tmp_path):
    """A SIMM header (form 1: datacolumns/datarows, no inDegrees) says nothing of the angles' unit."""
    simm = tmp_path / "grf.mot"
    simm.write_text(
        "name subject01_walk1.mot\ndatacolumns 4\ndatarows 2\nrange 0.000000 0.500000\nendheader\n"
        "time pelvis_tx hip_flexion_r knee_angle_r\n0.0 0.1 10 20\n0.5 0.2 15 25\n"
    )
    with pytest.raises(ValueError, match=r"grf\.mot'.*no inDegrees line.*pass in_degrees=True or False"):
        read_mot(simm, leg())
    got = read_mot(simm, leg(), in_degrees=True)
    np.testing.assert_allclose(got.values[1], [200.0, np.deg2rad(15), np.deg2rad(25)])
    assert not read_mot(simm, in_degrees=False).in_degrees
    sto = tmp_path / "states.sto"
    sto.write_text(
        "states\nversion=1\nnRows=1\nnColumns=4\ninDegrees=no\nendheader\n"
        "time pelvis_tx hip_flexion_r knee_angle_r\n0.25 -0.05 0.5 -1.0\n"
    )
    got = read_mot(sto, leg("cm"))
    assert not got.in_degrees
    np.testing.assert_allclose(got.values, [[-5.0, 0.5, -1.0]])
    with pytest.raises(ValueError, match=r"line 5: in_degrees=True disagrees with the file's inDegrees=no"):
        read_mot(sto, leg(), in_degrees=True)


# The documented example's layout (subject01_walk1.trc): marker names over their X/Y/Z columns, a
# blank line, a tab after every value as opensim-core's TRCFileAdapter writes; frame 2 has lost
# L.ASIS (empty cells), and the file's Units are mm.
OPENSIM_TRC = (
    "PathFileType\t4\t(X/Y/Z)\tsubject01_walk1.trc\n"
    "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames\n"
    "60.00\t60.00\t3\t2\tmm\t60.00\t1\t900\n"
    "Frame#\tTime\tR.ASIS\t\t\tL.ASIS\t\t\t\n"
    "\t\tX1\tY1\tZ1\tX2\tY2\tZ2\t\n"
    "\n"
    "1\t0.000\t1198.43\t1002.24\t166.84\t1188.01\t998.61\t-83.45\t\n"
    "2\t0.017\t1210.11\t1001.87\t167.02\t\t\t\t\n"
    "3\t0.033\t1221.96\t1001.50\t167.20\t1211.65\t997.99\t-83.10\t\n"
)


def test_read_a_hand_written_opensim_trc(tmp_path):
    path = tmp_path / "subject01_walk1.trc"
    path.write_text(OPENSIM_TRC)
    got = read_trc(path)
    assert got.markers == ["R.ASIS", "L.ASIS"] and got.unit == "mm" and got.rate == 60.0
    np.testing.assert_array_equal(got.frames, [1, 2, 3])
    np.testing.assert_allclose(got.time, [0.0, 0.017, 0.033])
    np.testing.assert_allclose(got.points[0], [[1198.43, 1002.24, 166.84], [1188.01, 998.61, -83.45]])
    np.testing.assert_allclose(got.points[1, 0], [1210.11, 1001.87, 167.02])
    assert np.isnan(got.points[1, 1]).all()  # a marker missing in this frame
    assert got.header["OrigNumFrames"] == "900"
    np.testing.assert_allclose(read_trc(path, unit="m").points[2, 1], [1.21165, 0.99799, -0.0831])


# ---------------------------------------------------------------------------------------------
# Malformed files: one ValueError naming the file and the line

MOT_HEAD = "walk\nversion=1\nnRows=2\nnColumns=3\ninDegrees=yes\nendheader\n"  # endheader: line 6


@pytest.mark.parametrize(
    "text, message",
    [
        ("walk\nversion=1\ntime a b\n0 1 2\n", r"no 'endheader' line"),
        (MOT_HEAD, r"no column labels after 'endheader'"),
        (
            MOT_HEAD + "frame a b\n0 1 2\n1 1 2\n",
            r"line 7: expected the first column to be 'time', got 'frame'",
        ),
        (MOT_HEAD + "time a a\n0 1 2\n1 1 2\n", r"line 7: column 'a' appears twice"),
        (MOT_HEAD + "time a b\n0 1 2\n1 1\n", r"line 9: expected 3 values \(time, a, b, ...\), got 2"),
        (MOT_HEAD + "time a b\n0 1 2\n1 1 2 3\n", r"line 9: expected 3 values .*got 4"),
        (MOT_HEAD + "time a b\n0 1 2\n1 x 2\n", r"line 9: 'x' in column 'a' is not a number"),
        (MOT_HEAD + "time a b\n0 1 2\n\n1 1 2\n", r"line 9: a blank line between data rows"),
        (MOT_HEAD + "time a b\n0 1 2\n0 1 2\n", r"line 9: time 0 does not increase"),
        (MOT_HEAD + "time a b\nnan 1 2\n1 1 2\n", r"line 8: the time column is not a finite number"),
        (MOT_HEAD + "time a b\n0 1 2\n", r"line 3: nRows says 2, the table has 1"),
        (
            MOT_HEAD.replace("nColumns=3", "nColumns=4") + "time a b\n0 1 2\n1 1 2\n",
            r"line 4: nColumns says 4",
        ),
        (
            MOT_HEAD.replace("nRows=2", "nRows=two") + "time a b\n",
            r"line 3: expected nRows to be a whole number",
        ),
        (
            MOT_HEAD.replace("=yes", "=maybe") + "time a b\n",
            r"line 5: expected inDegrees=yes or inDegrees=no",
        ),
    ],
)
def test_malformed_mot(tmp_path, text, message):
    path = tmp_path / "bad.mot"
    path.write_text(text)
    with pytest.raises(ValueError, match=r"^OpenSim motion file '.*bad\.mot'(, line \d+)?: ") as info:
        read_mot(path)
    assert len(str(info.value).splitlines()) == 1
    assert info.match(message)


def test_mot_without_a_linkages_coordinate_or_unit(tmp_path):
    path = tmp_path / "walk.mot"
    path.write_text(MOT_HEAD + "time pelvis_tx hip_flexion_r\n0 1 2\n1 1 2\n")
    with pytest.raises(
        ValueError, match=r"walk\.mot': no column for coordinate 'knee_angle_r' of model 'linkage'"
    ):
        read_mot(path, leg())
    path.write_text(
        MOT_HEAD.replace("nColumns=3", "nColumns=4")
        + "time pelvis_tx hip_flexion_r knee_angle_r\n0 1 2 3\n1 1 2 3\n"
    )
    with pytest.raises(
        ValueError, match=r"translations \(meters\) to the unit 'px' of model 'linkage'.*--bvh-unit"
    ):
        read_mot(path, leg("px"))
    with pytest.raises(
        ValueError, match=r"Expected an existing OpenSim motion file \(\.mot, \.sto\), got '.*nope\.mot'"
    ):
        read_mot(tmp_path / "nope.mot")


def _trc(**replace):
    text = OPENSIM_TRC
    for old, new in replace.values():
        text = text.replace(old, new)
    return text


@pytest.mark.parametrize(
    "text, message",
    [
        ("", r"expected the 'PathFileType' line, got the end of the file"),
        (_trc(a=("PathFileType", "Path")), r"line 1: expected 'PathFileType ...'"),
        (_trc(a=("\tUnits", "")), r"line 2: expected the header keys DataRate CameraRate"),
        (_trc(a=("\tmm\t", "\t")), r"line 3: expected 8 header values \(one per key\), got 7"),
        (_trc(a=("\t2\tmm", "\ttwo\tmm")), r"line 3: expected NumMarkers to be a whole number, got 'two'"),
        (_trc(a=("60.00\t60.00", "0\t60.00")), r"line 3: expected DataRate to be a positive number, got '0'"),
        (_trc(a=("\t2\tmm", "\t3\tmm")), r"line 4: NumMarkers says 3, the line names 2 markers"),
        (_trc(a=("L.ASIS", "R.ASIS")), r"line 4: marker 'R.ASIS' appears twice"),
        (_trc(a=("Frame#\tTime", "Time\tFrame#")), r"line 4: expected 'Frame#' and 'Time' first"),
        (_trc(a=("Y2\tZ2", "Z2\tY2")), r"line 5: expected Y2 \(X/Y/Z per marker\), got 'Z2'"),
        (_trc(a=("Z2\t\n", "Z2\tX3\n")), r"line 5: expected no more labels .*got 'X3'"),
        (_trc(a=("\t-83.45\t\n", "\n")), r"line 7: expected 8 values \(Frame#, Time, R.ASIS_X, ...\), got 7"),
        (_trc(a=("1002.24", "1002,24")), r"line 7: '1002,24' in column 'R.ASIS_Y' is not a number"),
        (_trc(a=("\n2\t0.017", "\n\n2\t0.017")), r"line 8: a blank line between data rows"),
        (_trc(a=("0.033", "0.017")), r"line 9: Time 0.017 does not increase"),
        (_trc(a=("\n3\t0.033", "\n3.5\t0.033")), r"line 9: Frame# is not a whole number"),
        (_trc(a=("60.00\t3\t2", "60.00\t4\t2")), r"line 3: NumFrames says 4, the file has 3 rows"),
        (
            OPENSIM_TRC[: OPENSIM_TRC.index("Frame#")],
            r"line 3: expected the 'Frame# Time <markers>' line, got the end",
        ),
    ],
)
def test_malformed_trc(tmp_path, text, message):
    path = tmp_path / "bad.trc"
    path.write_text(text)
    with pytest.raises(ValueError, match=r"^TRC marker file '.*bad\.trc'(, line \d+)?: ") as info:
        read_trc(path)
    assert len(str(info.value).splitlines()) == 1
    assert info.match(message)


def test_trc_units_that_cannot_be_converted(tmp_path):
    path = tmp_path / "inches.trc"
    path.write_text(OPENSIM_TRC.replace("\tmm\t", "\tin\t"))
    got = read_trc(path)  # read as it is, its unit kept as written
    assert got.unit == "in" and got.points[0, 0, 0] == pytest.approx(1198.43)
    with pytest.raises(
        ValueError, match=r"inches\.trc', line 3: Units 'in' is not a length unit OpenSim reads"
    ):
        read_trc(path, unit="m")
    with pytest.raises(ValueError, match=r"Expected unit one of mm, cm, m, got 'ft'"):
        read_trc(path, unit="ft")
