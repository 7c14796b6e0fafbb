"""The worked whole-body example: ``rectipose demo drive`` (rectipose.demos.drive, examples/drive.py)."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rectipose.cli import main
from rectipose.demos import drive

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "examples" / "drive.py"
POINTS = ["right_hand", "left_hand", "right_heel", "right_ball", "left_heel"]


def _miss_rows(stdout: str) -> list[list[str]]:
    lines = stdout.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("constrained point"))
    return [line.split() for line in lines[start + 1 : start + 6]]


@pytest.mark.parametrize("method", ["exact", "paper"])
def test_rectified_driver_meets_the_wheel_pedal_floor_and_h_point(method):
    """The rectified posture's own forward kinematics: both hands on the documented rim (radius 190 mm
    about its centre, in the wheel plane, at 10 and 2 o'clock), the right heel at its floor point, the
    ball of the right foot on the pedal pad (y, z), the left heel on the floor, the pelvis at the
    H-point, every coordinate within the limits; the prediction missed each by more than 5 mm."""
    res = drive.run(method=method, plot=False, quiet=True)
    assert res.status == "ok"
    body, reference, prediction, cov = drive.setup()
    pts = dict(zip(body.point_names, body.forward(res.theta)))
    before = dict(zip(body.point_names, body.forward(prediction)))
    up, right, axis = drive.wheel_frame()
    assert abs(np.linalg.norm(axis) - 1) < 1e-12 and abs(up @ right) < 1e-12
    for hand, clock in (("right_hand", 1.0), ("left_hand", -1.0)):
        d = pts[hand] - drive.WHEEL_CENTRE
        assert abs(np.linalg.norm(d) - 190.0) < 1e-6 and abs(d @ axis) < 1e-6  # on the rim
        angle = np.degrees(np.arctan2(d @ right, d @ up))  # clockwise from the top, as the driver sees it
        assert abs(angle - clock * 60.0) < 1e-6
        assert (
            abs(np.linalg.norm(before[hand] - drive.WHEEL_CENTRE) - 190.0) > 5.0
            or abs((before[hand] - drive.WHEEL_CENTRE) @ axis) > 5.0
        )
    np.testing.assert_allclose(pts["right_heel"], [480.0, -500.0, 130.0], atol=1e-6)
    np.testing.assert_allclose(pts["right_ball"][1:], [-440.0, 140.0], atol=1e-6)
    assert abs(pts["left_heel"][1] - (-500.0)) < 1e-6
    assert abs(before["left_heel"][1] - (-500.0)) > 5.0 and abs(before["right_ball"][1] + 440.0) > 5.0
    # the pelvis stays at the H-point: zero prior variance on its slides
    assert pts["pelvis"].tolist() == [0.0, 0.0, 0.0]
    np.testing.assert_array_equal(res.theta[body.is_slide], 0.0)
    assert np.all(res.theta >= body.limits[:, 0] - 1e-9) and np.all(res.theta <= body.limits[:, 1] + 1e-9)
    # the misses the demo reports are those distances
    miss = drive.misses(body, res.theta, drive.targets())
    assert list(miss) == POINTS and max(miss.values()) < 1e-6


def test_cli_demo_drive_prints_the_changes_and_writes_the_png(tmp_path, capsys):
    """`rectipose demo drive --out DIR` (in-process): exit 0, every coordinate with its unit (deg, mm
    for the pelvis slides), misses before > 5 mm and after < 1e-6 mm, DIR created with drive.png
    (a PNG) and no temporary file beside it."""
    pytest.importorskip("matplotlib")
    out = tmp_path / "figs"
    assert main(["demo", "drive", "--out", str(out)]) == 0
    stdout = capsys.readouterr().out
    assert "status: ok" in stdout
    body = drive.whole_body()
    for name, slide in zip(body.coordinate_names, body.is_slide):
        line = next(row for row in stdout.splitlines() if row.split()[:1] == [name])
        assert line.endswith(" mm" if slide else " deg"), line
    rows = _miss_rows(stdout)
    assert [r[0] for r in rows] == POINTS
    assert [r[1] for r in rows] == ["xyz", "xyz", "xyz", "yz", "y"]
    for r in rows:
        assert float(r[2]) > 5.0 and float(r[3]) < 1e-6, r
    assert sorted(os.listdir(out)) == ["drive.png"]
    assert (out / "drive.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "drive.png").stat().st_size > 10_000


def test_cli_demo_drive_no_plot_and_method(capsys):
    """--no-plot writes nothing; --method paper is the paper iteration (it too meets every target)."""
    assert main(["demo", "drive", "--no-plot", "--method", "paper"]) == 0
    stdout = capsys.readouterr().out
    assert "wrote" not in stdout
    assert all(float(r[3]) < 1e-6 for r in _miss_rows(stdout))


@pytest.mark.parametrize("where", ["file", "no parent"])
def test_bad_out_is_one_line_exit_2_and_creates_nothing(tmp_path, capsys, where):
    """--out that is a file, or inside a directory that does not exist: one line, exit 2, checked
    before any work (nothing printed), nothing created."""
    out = tmp_path / "afile" if where == "file" else tmp_path / "missing" / "figs"
    if where == "file":
        out.write_text("keep")
    assert main(["demo", "drive", "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert captured.err.count("\n") == 1 and captured.err.startswith("rectipose demo: error: Expected --out")
    assert captured.out == ""
    if where == "file":
        assert out.read_text() == "keep"
    else:
        assert not (tmp_path / "missing").exists()


@pytest.mark.parametrize(
    "argv, option",
    [
        (["demo", "--out", "x"], "--out"),
        (["demo", "reach", "--no-plot"], "--no-plot"),
        (["demo", "drive", "--out", "x", "--no-plot"], "--out or --no-plot"),
    ],
)
def test_options_that_do_not_apply_are_one_line_exit_2(tmp_path, capsys, monkeypatch, argv, option):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and option in err and err.startswith("rectipose demo: error:")
    assert os.listdir(tmp_path) == []


def test_interrupted_while_writing_leaves_no_png(tmp_path, capsys, monkeypatch):
    """Ctrl-C while the PNG is being written: exit 130, one line, no drive.png, no temporary file."""
    pytest.importorskip("matplotlib")
    from matplotlib.figure import Figure

    def interrupted(self, fh, **kwargs):
        fh.write(b"\x89PNG half")
        raise KeyboardInterrupt

    monkeypatch.setattr(Figure, "savefig", interrupted)
    out = tmp_path / "figs"
    assert main(["demo", "drive", "--out", str(out)]) == 130
    assert capsys.readouterr().err == "rectipose demo: interrupted\n"
    assert os.listdir(out) == []


def test_reach_demo_is_still_the_default(capsys):
    assert main(["demo"]) == 0
    assert "hand miss:" in capsys.readouterr().out


def test_script_runs_from_the_command_line(tmp_path):
    """`python examples/drive.py --out DIR` is `rectipose demo drive --out DIR`: exit 0, DIR/drive.png."""
    pytest.importorskip("matplotlib")
    env = dict(os.environ, MPLBACKEND="Agg")
    proc = subprocess.run(
        [sys.executable, str(SCRIPT), "--out", str(tmp_path / "figs")],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "figs" / "drive.png").stat().st_size > 10_000
    assert all(float(r[3]) < 1e-6 for r in _miss_rows(proc.stdout))


def test_unwritable_out_is_refused_before_any_work(tmp_path, capsys):
    """drive.png that is a directory in --out: one line, exit 2, nothing printed (checked first)."""
    (tmp_path / "drive.png").mkdir()
    assert main(["demo", "drive", "--out", str(tmp_path)]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.count("\n") == 1 and "drive.png" in captured.err
