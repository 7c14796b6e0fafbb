import matplotlib

matplotlib.use("Agg")

from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import rectipose  # noqa: E402
from rectipose import covariance, models  # noqa: E402

REACH = models.seated_reach()
TRUE = np.deg2rad([-15.0, 2.0, 10.0, 45.0, 10.0, 30.0, 70.0])
COV = covariance.diagonal([1, 1, 2, 2, 2, 3, 3], degrees=True)


def test_posture_with_ellipsoids_and_cloud(tmp_path):
    """A 3-D posture figure with ellipsoids and a sample cloud renders to a non-empty PNG."""
    res = rectify_batch = rectipose.rectify(
        REACH, TRUE[None].repeat(2, 0), REACH.forward(TRUE)[-1], COV, method="exact"
    )
    ax = rectipose.plot.posture(rectify_batch, index=1, names=REACH.point_names, up="y", label="rectified")
    assert ax.name == "3d" and len(ax.lines) >= 1
    n_before = len(ax.collections)
    assert n_before >= 3  # wireframe ellipsoids of the points with spread
    draws = rectipose.sample(REACH, TRUE, REACH.forward(TRUE)[-1], COV, 50, rng=0)
    rectipose.plot.cloud(REACH.forward(draws), ax=ax, up="y")
    assert len(ax.lines) >= 51
    path = tmp_path / "fig.png"
    ax.figure.savefig(path)
    assert path.stat().st_size > 5000
    assert res.points.shape == (2, 5, 3)


def test_planar_posture_draws_ellipses():
    arm = models.planar_arm([1.0, 1.0, 0.5])
    res = rectipose.rectify(arm, [0.3, 0.6, 0.4], [1.2, 1.3], 0.01 * np.eye(3), method="exact")
    ax = rectipose.plot.posture(res)
    assert ax.name != "3d" and len(ax.lines) >= 3


def test_plot_input_errors():
    with pytest.raises(ValueError, match="n_points"):
        rectipose.plot.posture(np.zeros((2, 3, 3)))
    with pytest.raises(ValueError, match="up in"):
        rectipose.plot.posture(np.zeros((3, 3)), up="w")
    with pytest.raises(ValueError, match=r"\(n, n_points"):
        rectipose.plot.cloud(np.zeros((3, 3)))


def _drawn(line):
    """The plotted coordinates of a 3-D line, shape (n_points, 3)."""
    return np.column_stack(line.get_data_3d())


def test_documented_posture_then_cloud_share_one_frame():
    """Ellipsoids in a figure (docs/howto/uncertainty.rst): plot.posture(res, names=..., up="y"),
    then plot.cloud(forward(samples), ax=ax).

    The cloud must be drawn in the posture's frame (no up= repeated), with the same axis labels,
    and the limits must hold both: every sampled hand is on the target, so every cloud line ends
    where the posture's line ends.
    """
    target = REACH.forward(TRUE)[-1]
    res = rectipose.rectify(REACH, TRUE + 0.05, target, COV, method="exact")
    ax = rectipose.plot.posture(res, names=REACH.point_names, up="y")
    labels = (ax.get_xlabel(), ax.get_ylabel(), ax.get_zlabel())
    stick = _drawn(ax.lines[0])
    draws = rectipose.sample(REACH, TRUE + 0.05, target, COV, 20, rng=0)
    rectipose.plot.cloud(REACH.forward(draws), ax=ax)
    assert (ax.get_xlabel(), ax.get_ylabel(), ax.get_zlabel()) == labels == ("z", "x", "y")
    cloud_lines = ax.lines[-20:]
    hands = np.array([_drawn(line)[-1] for line in cloud_lines])
    scale = np.abs(target).max()
    np.testing.assert_allclose(hands, np.broadcast_to(stick[-1], hands.shape), atol=1e-6 * scale)
    # drawn coordinates are the model's (z, x, y), for the posture and the cloud alike
    np.testing.assert_allclose(stick, res.points[:, [2, 0, 1]])
    np.testing.assert_allclose(_drawn(cloud_lines[0]), REACH.forward(draws)[0][:, [2, 0, 1]])
    everything = np.vstack([stick] + [_drawn(line) for line in cloud_lines])
    limits = (ax.get_xlim(), ax.get_ylim(), ax.get_zlim())
    for lim, lo, hi in zip(limits, everything.min(0), everything.max(0)):
        assert lim[0] <= lo and hi <= lim[1]


def test_cloud_then_posture_keeps_limits_of_both():
    """Drawing order does not matter: the limits grow to hold everything drawn."""
    far = REACH.forward(TRUE)[None] + np.array([0.0, 0.0, 2000.0])
    ax = rectipose.plot.cloud(far, up="y")
    rectipose.plot.posture(REACH.forward(TRUE), ax=ax)
    assert ax.get_xlim()[1] >= 2000.0 and ax.get_zlim()[0] <= REACH.forward(TRUE)[:, 1].min()


def test_conflicting_up_on_one_axes_is_an_error():
    ax = rectipose.plot.posture(REACH.forward(TRUE), up="y")
    with pytest.raises(ValueError, match="up='y'"):
        rectipose.plot.cloud(REACH.forward(TRUE)[None], ax=ax, up="z")


# --- kinematic trees: one line per segment, parent point to distal point -----------------------

TREE = rectipose.Linkage.from_toml(Path(__file__).parents[1] / "examples" / "tree_floating.toml")


def _tree_theta(linkage, rng=0):
    lo, hi = linkage.limits.T
    return np.random.default_rng(rng).uniform(lo, hi)


def _segments_drawn(ax):
    """Every straight piece of every line on ``ax``, as a set of (start, end) coordinate tuples."""
    pieces = set()
    for line in ax.lines:
        xyz = _drawn(line) if hasattr(line, "get_data_3d") else np.column_stack(line.get_data())
        for a, b in zip(xyz[:-1], xyz[1:]):
            pieces.add((tuple(np.round(a, 6)), tuple(np.round(b, 6))))
    return pieces


def _segments_expected(linkage, pts):
    """{(parent point, distal point)} of the forward kinematics, zero-length segments left out."""
    return {
        (tuple(np.round(pts[p], 6)), tuple(np.round(pts[i + 1], 6)))
        for i, p in enumerate(linkage.parents)
        if not np.array_equal(pts[p], pts[i + 1])
    }


def test_serial_chain_drawn_as_before():
    """A serial chain is one line through every point in order, as before trees existed.

    The reference is the pre-tree drawing, ``ax.plot(*points.T, "-o")`` on the (up-ordered) points,
    with or without the linkage passed, for a point array, a rectification and a cloud.
    """
    import matplotlib.pyplot as plt

    target = REACH.forward(TRUE)[-1]
    res = rectipose.rectify(REACH, TRUE + 0.05, target, COV, method="exact")
    for kwargs in ({}, {"linkage": REACH}, {"parents": np.arange(REACH.n_points - 1)}):
        for obj in (res, res.points):
            ax = rectipose.plot.posture(obj, ellipsoids=False, up="y", label="r", **kwargs)
            assert len(ax.lines) == 1 and ax.lines[0].get_label() == "r"
            assert ax.lines[0].get_marker() == "o" and ax.lines[0].get_linestyle() == "-"
            np.testing.assert_array_equal(_drawn(ax.lines[0]), res.points[:, [2, 0, 1]])
            plt.close(ax.figure)
        draws = REACH.forward(rectipose.sample(REACH, TRUE, target, COV, 7, rng=0))
        ax = rectipose.plot.cloud(draws, up="y", **kwargs)
        assert len(ax.lines) == 7
        for line, p in zip(ax.lines, draws):
            np.testing.assert_array_equal(_drawn(line), p[:, [2, 0, 1]])
        plt.close(ax.figure)
    arm = models.planar_arm([1.0, 1.0, 0.5])
    pts = arm.forward([0.3, 0.6, 0.4])
    ax = rectipose.plot.posture(pts, linkage=arm)
    assert len(ax.lines) == 1
    np.testing.assert_array_equal(np.column_stack(ax.lines[0].get_data()), pts)
    plt.close(ax.figure)


def test_tree_posture_draws_each_segment_from_its_parent():
    """examples/tree_floating.toml: the pieces drawn are exactly {(parent point, distal point)}.

    No line joins one leg's ankle to the other leg's hip (the drawing of points in order would).
    """
    import matplotlib.pyplot as plt

    theta = _tree_theta(TREE)
    pts = TREE.forward(theta)
    expected = _segments_expected(TREE, pts[:, [2, 0, 1]])
    assert len(expected) == TREE.n_segments  # no zero-length segment in this posture
    ax = rectipose.plot.posture(pts, linkage=TREE, ellipsoids=False, up="y", label="tree")
    assert _segments_drawn(ax) == expected
    assert [line.get_label() for line in ax.lines].count("tree") == 1  # one legend entry
    names = TREE.point_names
    left_ankle, right_hip = (
        tuple(np.round(pts[names.index(n)][[2, 0, 1]], 6)) for n in ("left_ankle", "right_hip")
    )
    assert (left_ankle, right_hip) not in _segments_drawn(ax)
    plt.close(ax.figure)
    # the same from parents=
    ax = rectipose.plot.posture(pts, parents=TREE.parents, ellipsoids=False, up="y")
    assert _segments_drawn(ax) == expected
    plt.close(ax.figure)


def test_tree_rectification_knows_its_linkage():
    """A tree rectification (both ankles on targets) is drawn as a tree without linkage=, with ellipsoids."""
    import matplotlib.pyplot as plt

    theta = _tree_theta(TREE, 1)
    pts = TREE.forward(theta)
    names = TREE.point_names
    target = {
        "left_ankle": pts[names.index("left_ankle")] + 5.0,
        "right_ankle": pts[names.index("right_ankle")],
    }
    cov = np.diag(np.r_[[100.0**2] * 3, np.deg2rad([5.0] * 11) ** 2])
    res = rectipose.rectify(TREE, theta, target, cov, method="exact")
    assert res.converged
    ax = rectipose.plot.posture(res, up="y")
    assert _segments_drawn(ax) == _segments_expected(TREE, res.points[:, [2, 0, 1]])
    assert len(ax.collections) >= 1  # ellipsoids
    plt.close(ax.figure)


def test_tree_cloud_draws_each_segment_from_its_parent():
    import matplotlib.pyplot as plt

    thetas = np.stack([_tree_theta(TREE, k) for k in range(5)])
    clouds = TREE.forward(thetas)
    ax = rectipose.plot.cloud(clouds, linkage=TREE, up="y")
    expected = set().union(*(_segments_expected(TREE, p[:, [2, 0, 1]]) for p in clouds))
    assert _segments_drawn(ax) == expected
    plt.close(ax.figure)


def test_tree_branches_from_root_placed_root_and_zero_length_segments():
    """Branches from the root and from a mid point, a placed root, a zero-length segment (skipped)."""
    import matplotlib.pyplot as plt

    seg = rectipose.Segment
    tree = rectipose.Linkage(
        [
            seg("a", "a", 1.0),
            seg("b", "b", 1.0),
            seg("c", "c", 0.7, parent="root"),  # a second branch from the root
            seg("d", "d", 0.0, parent="a"),  # zero-length: a point on a
            seg("e", "e", 0.5, parent="d"),
            seg("f", "f", 0.4, parent="a"),  # a third branch from a
        ],
        dim=2,
        root_position=[2.0, -1.0],
    )
    pts = tree.forward(np.linspace(0.1, 0.9, tree.dof))
    np.testing.assert_allclose(pts[0], [2.0, -1.0])
    expected = _segments_expected(tree, pts)
    assert len(expected) == tree.n_segments - 1  # d is zero-length
    ax = rectipose.plot.posture(pts, linkage=tree)
    drawn = _segments_drawn(ax)
    assert drawn == expected
    assert all(a != b for a, b in drawn)
    plt.close(ax.figure)
    ax = rectipose.plot.cloud(pts[None], linkage=tree)
    assert _segments_drawn(ax) == expected
    plt.close(ax.figure)


def test_plot_linkage_errors():
    pts = TREE.forward(_tree_theta(TREE))
    with pytest.raises(ValueError, match="linkage with 8 points"):
        rectipose.plot.posture(pts, linkage=REACH)
    with pytest.raises(ValueError, match="linkage or parents"):
        rectipose.plot.posture(pts, linkage=TREE, parents=TREE.parents)
    with pytest.raises(ValueError, match=r"parents.*shape \(7,\)"):
        rectipose.plot.cloud(pts[None], parents=[0, 1])
    with pytest.raises(ValueError, match=r"parents\[2\].*\[0, 2\].*got 5"):
        rectipose.plot.posture(pts, parents=[0, 1, 5, 3, 1, 5, 6])
    with pytest.raises(ValueError, match=r"parents\[0\]"):
        rectipose.plot.posture(pts, parents=[-1, 1, 2, 3, 1, 5, 6])
