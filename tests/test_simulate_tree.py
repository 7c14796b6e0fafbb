"""simulate / study / experiment on coordinates: a tree with a floating pelvis (slides in mm)."""

from pathlib import Path

import numpy as np
import pytest

from rectipose import Linkage
from rectipose.cli import main
from rectipose.models import whole_body
from rectipose.simulate import PostureModel, ReachRegion, simulate

pd = pytest.importorskip("pandas")

TOML = Path(__file__).resolve().parents[1] / "examples" / "tree_floating.toml"
SLIDES = ("pelvis_tx", "pelvis_ty", "pelvis_tz")


@pytest.fixture(scope="module")
def tree():
    return Linkage.from_toml(TOML)


def posture_model(tree, slide_sd=(15.0, 20.0, 10.0)):
    """Standing on the right leg, the right foot placed on targets; slides in mm, angles in degrees."""
    names = tree.coordinate_names
    slides = [n for n in SLIDES if n in names]
    neutral = dict.fromkeys(names, 0.0) | {
        "right_hip_flexion": 20.0,
        "right_knee_flexion": -30.0,
        "left_knee_flexion": -10.0,
    }
    prior = (
        dict.fromkeys(names, 5.0)
        | dict.fromkeys(slides, 0.0)
        | {"right_hip_flexion": 25.0, "right_knee_flexion": 25.0, "right_hip_adduction": 10.0}
    )
    subject = dict.fromkeys(names, 3.0) | dict(zip(slides, slide_sd))
    trial = dict.fromkeys(names, 2.0) | dict.fromkeys(slides, 5.0)
    if slides:
        neutral["pelvis_ty"] = 900.0
    return PostureModel(neutral=neutral, prior_sd=prior, subject_sd=subject, trial_sd=trial)


REGION = ReachRegion(
    origin="right_hip",
    arm=("right_thigh", "right_shank"),
    radius=(0.75, 0.9),
    azimuth=(-20.0, 20.0),
    elevation=(-80.0, -50.0),
)


@pytest.fixture(scope="module")
def population(tree):
    return simulate(
        4, 12, seed=3, linkage=tree, posture=posture_model(tree), region=REGION, point="right_ankle"
    )


def test_simulated_tree_table_has_slides_in_mm_and_angles_in_degrees(tree, population):
    """One column per coordinate: slides exactly the simulated mm values, angles their degrees; the
    table's own coordinates (converted back) reproduce its point columns through forward kinematics,
    and the right ankle is on its target in every row."""
    df = population.to_frame()
    theta = population.theta.reshape(-1, tree.dof)
    for k, (name, slide) in enumerate(zip(tree.coordinate_names, tree.is_slide)):
        expected = theta[:, k] if slide else np.rad2deg(theta[:, k])
        np.testing.assert_array_equal(df[name].to_numpy(), expected)
    # the pelvis slides vary by the subject and trial SDs given in mm (15-20 and 5 mm): were they
    # taken for degrees, they would vary by well under 1 mm
    assert 5.0 < df["pelvis_ty"].std() < 60.0 and abs(df["pelvis_ty"].mean() - 900.0) < 60.0
    table = np.where(
        tree.is_slide,
        df[list(tree.coordinate_names)].to_numpy(),
        np.deg2rad(df[list(tree.coordinate_names)].to_numpy()),
    )
    lengths = df[list(tree.segment_names)].to_numpy()
    pts = tree.forward(table, lengths)
    cols = [f"{p}_{a}" for p in tree.point_names for a in "xyz"]
    np.testing.assert_allclose(pts.reshape(len(df), -1), df[cols].to_numpy(), atol=1e-9)
    target = df[["right_ankle_target_x", "right_ankle_target_y", "right_ankle_target_z"]].to_numpy()
    np.testing.assert_allclose(pts[:, tree.point_names.index("right_ankle")], target, atol=1e-6)
    # the zero-length pelvis segment stays 0; the others are positive
    assert np.all(df["pelvis"] == 0.0) and np.all(lengths[:, 1:] > 0)
    assert np.all((theta >= tree.limits[:, 0]) & (theta <= tree.limits[:, 1]))


def test_study_on_a_tree_reads_slides_in_mm(tree, population):
    """loso_study on the tree's table: the coordinates agree with the points (no consistency note:
    slides read as mm, angles as degrees), the constrained ankle is met after rectification."""
    from rectipose.study import loso_study

    df = population.to_frame()
    res = loso_study(df, linkage=tree, methods=("exact",), limits=(False,), degree=1)
    assert not [n for n in res.notes if "differ" in n], res.notes
    k = res.joints.index("right_ankle")
    assert np.median(res.before[:, k]) > 1.0
    for err in res.after.values():
        assert np.max(err[:, k]) < 1e-6
    assert res.n_failed == 0
    # columns wider than 10 characters keep their own column in the printed table
    assert "right_ankle" in res.table().splitlines()[1].split()


def test_study_with_slides_needs_length_columns(tree, population):
    """Lengths from coordinates: a sliding joint's two points are not its segment length apart."""
    from rectipose.study import loso_study

    df = population.to_frame().drop(columns=list(tree.segment_names))
    with pytest.raises(ValueError, match=r"slides.*segments \['pelvis'\]"):
        loso_study(df, linkage=tree, methods=("exact",), limits=(False,), degree=1)


def test_study_on_a_tree_without_slides_takes_lengths_from_each_parent():
    """A tree without slides: lengths from the coordinates are each segment's distance from its
    parent point (not from the previous point), equal to the true lengths."""
    import dataclasses

    from rectipose.study import loso_study

    legs = Linkage.from_toml(TOML)
    pelvis = dataclasses.replace(
        legs.segments[0],
        length=900.0,
        direction=(0.0, 1.0, 0.0),
        slides=None,
        slide_names=None,
        slide_limits=None,
    )
    fixed = Linkage([pelvis, *legs.segments[1:]], root="floor")
    assert fixed.is_tree and not fixed.has_slides
    model = posture_model(fixed)
    pop = simulate(3, 12, seed=5, linkage=fixed, posture=model, region=REGION, point="right_ankle")
    df = pop.to_frame()
    no_lengths = df.drop(columns=list(fixed.segment_names))
    res = loso_study(
        no_lengths, linkage=fixed, methods=("exact",), limits=(False,), degree=1, covariances=("diagonal",)
    )
    assert "segment lengths taken from the joint coordinates (no length columns)" in res.notes
    assert not [n for n in res.notes if "differ" in n], res.notes
    with_lengths = loso_study(
        df, linkage=fixed, methods=("exact",), limits=(False,), degree=1, covariances=("diagonal",)
    )
    np.testing.assert_allclose(res.before, with_lengths.before, atol=1e-6)


def test_cli_study_with_a_tree_model_file(tree, population, tmp_path, capsys):
    """`rectipose study POP --model examples/tree_floating.toml`: exit 0, the tree's points in the table."""
    path = tmp_path / "pop.csv"
    population.to_frame().to_csv(path, index=False)
    argv = ["study", str(path), "--model", str(TOML), "--method", "exact", "--limits", "off", "--degree", "1"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "right_ankle" in out and "left_knee" in out


def test_cli_study_whole_body_on_a_table_without_its_columns_is_one_line(population, tmp_path, capsys):
    path = tmp_path / "pop.csv"
    population.to_frame().to_csv(path, index=False)
    assert main(["study", str(path), "--model", "whole-body"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Missing angle column 'pelvis_list' (degrees)" in err


def test_study_names_a_missing_slide_column_with_its_unit(tree, population):
    from rectipose.study import loso_study

    with pytest.raises(ValueError, match=r"Missing slide column 'pelvis_ty' \(mm\)"):
        loso_study(population.to_frame().drop(columns=["pelvis_ty"]), linkage=tree)


def test_reproduce_refuses_a_tree_naming_why():
    from rectipose.experiment import reference_posture, reproduce

    for link in (whole_body(), Linkage.from_toml(TOML)):
        with pytest.raises(ValueError, match="serial chain of angles"):
            reference_posture(link)
        with pytest.raises(ValueError, match="serial chain of angles"):
            reproduce(trials=2, linkage=link, n_boot=10)


def test_simulate_without_a_posture_model_for_another_linkage_says_so():
    with pytest.raises(ValueError, match="Expected posture=.*'whole-body'.*seated reach"):
        simulate(2, 2, linkage=whole_body())


@pytest.mark.parametrize("model", ["whole-body", str(TOML)])
def test_cli_simulate_with_a_tree_model_is_one_line_exit_2_naming_why(tmp_path, capsys, model):
    """`rectipose simulate --model whole-body`: the simulated behaviour is the seated reach's; one line
    that says so and where to go instead, exit 2, nothing written."""
    out = tmp_path / "pop.csv"
    assert main(["simulate", "--model", model, "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--model" in err and "seated reach" in err and "simulate(linkage=" in err
    assert not out.exists()
