"""Model specifications: load_model("seated-reach" | "planar:..." | "PATH.toml" | Linkage)."""

import textwrap
from pathlib import Path

import numpy as np
import pytest

from rectipose import Linkage
from rectipose.models import BUILTIN, load_model, planar_arm, seated_reach

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "planar3.toml"


def test_builtin_name_gives_the_builtin_linkage():
    """'seated-reach' is the seated_reach() linkage (same names, same kinematics)."""
    got, ref = load_model("seated-reach"), seated_reach()
    assert got.angle_names == ref.angle_names and got.point_names == ref.point_names
    theta = np.deg2rad([-10.0, 3.0, 12.0, 40.0, 5.0, 20.0, 60.0])
    np.testing.assert_array_equal(got.forward(theta), ref.forward(theta))
    assert load_model(" seated-reach ").name == ref.name  # surrounding blanks are ignored
    lengths = dict(zip(ref.segment_names, [400.0, 180.0, 290.0, 350.0]))
    assert load_model("seated-reach", lengths=lengths).lengths.tolist() == list(lengths.values())


def test_planar_spec_is_planar_arm_with_those_lengths():
    """'planar:300,250,90' is planar_arm([300, 250, 90]); a 2-link arm's reach is l1 + l2."""
    arm = load_model("planar:300, 250,90")
    assert arm.lengths.tolist() == [300.0, 250.0, 90.0] and arm.dim == 2
    theta = np.array([0.3, -0.4, 1.1])
    np.testing.assert_array_equal(arm.forward(theta), planar_arm([300.0, 250.0, 90.0]).forward(theta))
    np.testing.assert_allclose(load_model("planar:3,4").forward([0.0, 0.0])[-1], [7.0, 0.0])


def test_toml_path_and_linkage_passthrough(tmp_path):
    """A .toml path loads Linkage.from_toml; a Linkage is returned unchanged."""
    got = load_model(str(EXAMPLE))
    ref = Linkage.from_toml(EXAMPLE)
    assert got.point_names == ref.point_names == ("shoulder", "elbow", "wrist", "fingertip")
    np.testing.assert_array_equal(got.forward([0.1, 0.2, 0.3]), ref.forward([0.1, 0.2, 0.3]))
    assert load_model(EXAMPLE).angle_names == ref.angle_names  # a Path works too
    assert load_model(ref) is ref
    copy = tmp_path / "model.TOML"
    copy.write_text(EXAMPLE.read_text())
    assert load_model(str(copy)).name == "planar3"


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("seated_reach", r"Unknown model 'seated_reach': valid models are the built-in 'seated-reach'.*"
                         r"did you mean 'seated-reach'\?"),
        ("reach", r"valid models are the built-in 'seated-reach', 'whole-body', "
                  r"'planar:L1,L2,...' \(segment lengths\) or a PATH.toml file"),
        ("whole_body", r"Unknown model 'whole_body'.*did you mean 'whole-body'\?"),
        ("planar:300,x", r"Expected model 'planar:L1,L2,...' with numeric segment lengths, got 'planar:3"),
        ("planar:", "with numeric segment lengths"),
        ("planar:300,-1", "with positive finite lengths"),
        ("missing.toml", "Model file 'missing.toml' not found"),
    ],
)  # fmt: skip
def test_bad_specs_raise_value_errors_listing_valid_names(spec, message):
    """A spec that names no model raises ValueError listing the valid names and forms."""
    with pytest.raises(ValueError, match=message):
        load_model(spec)


def test_other_bad_inputs():
    """Non-strings and keyword arguments for non-built-in models are refused."""
    with pytest.raises(ValueError, match="Expected a model name"):
        load_model(3)
    with pytest.raises(ValueError, match="Expected no keyword arguments"):
        load_model("planar:1,1", lengths=[1, 1])
    assert "seated-reach" in BUILTIN


def test_documented_model_file_example_loads(tmp_path):
    """The annotated TOML model of the format reference ("The keys at a glance") is a valid model file."""
    page = (EXAMPLE.parents[1] / "docs" / "reference" / "model_format.rst").read_text()
    lines = page[page.index("The keys at a glance") :].splitlines()
    start = lines.index(".. code-block:: toml") + 1
    body = []
    for line in lines[start:]:
        if line.strip() and not line.startswith(" "):
            break
        body.append(line)
    block = textwrap.dedent("\n".join(body))
    assert "[[segment]]" in block and "limits_deg" in block
    (tmp_path / "m.toml").write_text(block)
    arm = load_model(str(tmp_path / "m.toml"))
    assert arm.point_names == ("shoulder", "elbow") and arm.angle_names == ("shoulder_angle",)
    np.testing.assert_allclose(np.rad2deg(arm.limits), [[-90.0, 180.0]])


def test_docstring_examples_run():
    """The module's Examples run and give what they say."""
    import doctest

    from rectipose.models import spec

    result = doctest.testmod(spec)
    assert result.attempted >= 2 and result.failed == 0


def test_builtin_constructors_refuse_coerced_lengths():
    """planar_arm and seated_reach: complex, bool or non-number lengths are ValueErrors naming them."""
    with pytest.raises(ValueError, match="lengths to be numeric .*complex"):
        planar_arm([300.0, 250j])
    with pytest.raises(ValueError, match="lengths to be numeric .*booleans"):
        planar_arm([True, False])
    with pytest.raises(ValueError, match="limits to be numeric .*complex"):
        planar_arm([300.0, 250.0], limits=np.zeros((2, 2)) * 1j)
    with pytest.raises(ValueError, match=r"lengths\['torso'\] to be a finite number >= 0, got True"):
        seated_reach({"torso": True})
    with pytest.raises(ValueError, match="lengths to be numeric .*complex"):
        seated_reach(np.array([1.0, 2.0, 3.0, 4j]))
