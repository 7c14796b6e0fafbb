"""Random linkages and problems for property tests (a test helper, not a test module)."""

import numpy as np
from scipy.spatial.transform import Rotation

from rectipose import Linkage, Segment


def random_linkage(rng: np.random.Generator, dim: int = 3, n_segments: int | None = None) -> Linkage:
    """A random serial chain: 1-4 segments, 0-3 axes per joint (at least one angle overall)."""
    n = int(rng.integers(1, 5)) if n_segments is None else n_segments
    segments = []
    for i in range(n):
        if dim == 2:
            n_axes = int(rng.integers(0 if i else 1, 2))
            axes = ["Z" if rng.random() < 0.5 else "-Z"] * n_axes
            phi = rng.uniform(0, 2 * np.pi)
            direction = (np.cos(phi), np.sin(phi))
            offset = Rotation.from_euler("Z", rng.uniform(-1, 1)).as_matrix() if rng.random() < 0.3 else None
        else:
            n_axes = int(rng.integers(0 if i else 1, 4))
            axes = [
                rng.normal(size=3) if rng.random() < 0.2 else str(rng.choice(["X", "Y", "Z", "-X"]))
                for _ in range(n_axes)
            ]
            direction = rng.normal(size=3)
            offset = Rotation.random(random_state=rng).as_matrix() if rng.random() < 0.3 else None
        segments.append(
            Segment(
                f"seg{i}",
                f"pt{i + 1}",
                float(rng.uniform(0.5, 2.0)),
                direction=direction,
                axes=axes,
                offset=offset,
            )
        )
    return Linkage(segments, root="pt0", dim=dim)


def random_cov(rng: np.random.Generator, dof: int, kind: str = "full") -> np.ndarray:
    """A random covariance: ``"full"`` (correlated), ``"diag"`` or ``"iso"``."""
    if kind == "iso":
        return np.eye(dof) * rng.uniform(0.1, 3.0)
    if kind == "diag":
        return np.diag(rng.uniform(0.1, 3.0, size=dof))
    a = rng.normal(size=(dof, dof))
    return a @ a.T + 0.1 * np.eye(dof)


def random_tree(
    rng: np.random.Generator,
    dim: int = 3,
    n_segments: int | None = None,
    *,
    slides: bool = True,
    placed: bool = True,
) -> Linkage:
    """A random tree: 1-6 segments, each branching from the root or any earlier point, with 0-3
    axes, 0-2 slides (if ``slides``), fixed frames (0 DOF), offsets and, if ``placed``, sometimes
    a placed root (at least one coordinate overall)."""
    n = int(rng.integers(1, 7)) if n_segments is None else n_segments
    segments = []
    for i in range(n):
        parent = f"pt{int(rng.integers(0, i + 1))}" if i and rng.random() < 0.7 else None
        n_slides = int(rng.integers(0, 3)) if slides and rng.random() < 0.4 else 0
        if dim == 2:
            n_axes = int(rng.integers(0, 2))
            axes = ["Z" if rng.random() < 0.5 else "-Z"] * n_axes
            phi = rng.uniform(0, 2 * np.pi)
            direction = (np.cos(phi), np.sin(phi))
            offset = Rotation.from_euler("Z", rng.uniform(-1, 1)).as_matrix() if rng.random() < 0.3 else None
            slide_axes = [
                [*rng.normal(size=2), 0.0] if rng.random() < 0.3 else str(rng.choice(["X", "Y", "-X"]))
                for _ in range(n_slides)
            ]
        else:
            n_axes = int(rng.integers(0, 4))
            axes = [
                rng.normal(size=3) if rng.random() < 0.2 else str(rng.choice(["X", "Y", "Z", "-X"]))
                for _ in range(n_axes)
            ]
            direction = rng.normal(size=3)
            offset = Rotation.random(random_state=rng).as_matrix() if rng.random() < 0.3 else None
            slide_axes = [
                rng.normal(size=3) if rng.random() < 0.3 else str(rng.choice(["X", "Y", "Z", "-Y"]))
                for _ in range(n_slides)
            ]
        if i == n - 1 and not n_axes and not n_slides and not any(s.dof for s in segments):
            axes, n_axes = ["Z"], 1  # at least one coordinate
        segments.append(
            Segment(
                f"seg{i}",
                f"pt{i + 1}",
                float(rng.uniform(0.0, 2.0)) if rng.random() < 0.1 else float(rng.uniform(0.5, 2.0)),
                direction=direction,
                axes=axes,
                offset=offset,
                parent=parent,
                slides=slide_axes,
            )
        )
    kw = {}
    if placed and rng.random() < 0.5:
        kw["root_position"] = rng.normal(size=dim)
        if dim == 2:
            kw["root_rotation"] = Rotation.from_euler("Z", rng.uniform(-3, 3)).as_matrix()
        else:
            kw["root_rotation"] = Rotation.random(random_state=rng).as_matrix()
    return Linkage(segments, root="pt0", dim=dim, **kw)


#: The drive demo's prior as table SDs: degrees for angles, mm for the pelvis slides (0: at the H-point).
DRIVE_SD = {
    "*": 5.0,
    "pelvis_tilt": 2.0,
    "pelvis_list": 2.0,
    "pelvis_rotation": 2.0,
    "pelvis_tx": 0.0,
    "pelvis_ty": 0.0,
    "pelvis_tz": 0.0,
}


def drive_table(n: int, seed: int = 1):
    """n perturbed seated-driver predictions of whole_body() as a table: one column per coordinate
    (degrees; slides mm) and the drive demo's targets as columns, partial ones as only the axes fixed
    (right_ball: y, z; left_heel: y). Returns (body, frame)."""
    import pandas as pd

    from rectipose.demos import drive

    body, reference, _, cov = drive.setup()
    rng = np.random.default_rng(seed)
    sd = np.sqrt(np.diag(cov))
    theta = np.clip(reference + rng.normal(size=(n, body.dof)) * sd, body.limits[:, 0], body.limits[:, 1])
    values = np.where(body.is_slide, theta, np.rad2deg(theta))
    frame = pd.DataFrame(values, columns=list(body.coordinate_names))
    frame.insert(0, "row", np.arange(n))
    for point, goal in drive.targets().items():
        items = goal.items() if isinstance(goal, dict) else zip("xyz", goal)
        for axis, value in items:
            frame[f"{point}_target_{axis}"] = float(value)
    return body, frame
