"""A simulated reach population: subjects, targets, and true reach postures.

The paper's data (38 drivers x 76 targets, motion capture) is not public, so
rectipose ships a **simulated** population with which the whole path
(prediction model -> predictive covariance -> rectification) can be run and
checked. Nothing here is measured: the numbers are a documented, plausible
model, written down so that a reader can change any of them.

The model, in four parts (every default is a field of a dataclass below):

1. **Anthropometry** (:class:`Anthropometry`). Sex is drawn with probability
   ``female_fraction``. Stature ``H`` is normal per sex with the ANSUR II means
   and standard deviations (Gordon et al. 2014, 2012 U.S. Army survey; men
   1756 mm, SD 69 mm; women 1629 mm, SD 64 mm, rounded). Segment lengths are
   proportional to stature with a log-normal residual::

       log l_j = log(r_j H) + e_j,   e ~ N(0, C),   C_jk = cv_j cv_k rho_jk

   with segment-to-stature ratios ``r_j`` from Drillis & Contini (1966), as
   tabulated in Winter, *Biomechanics and Motor Control of Human Movement*
   (Fig. 4.1), where the table has the segment: upper arm (shoulder-elbow)
   0.186, forearm to the grip centre (elbow-wrist 0.146 plus half the hand
   0.108) 0.200. Segments the table does not have (the seated-reach torso
   ASIS-suprasternale and clavicle) take the linkage's default length divided
   by the ANSUR II mean male stature (the linkage defaults describe an average
   man). Residuals have a coefficient of variation ``cv`` (default 4%) and a
   common correlation ``rho`` (default 0.3) between segments, so that a
   segment correlates with stature at about 0.7 and two segments at about 0.6
   (shared stature plus shared residual). Ratios are the same for both sexes
   (an assumption: Drillis & Contini give one set).

2. **Targets** (:class:`ReachRegion`): the same ``n_targets`` targets for every
   subject (as in the paper's design), uniform in a spherical sector around the
   reaching shoulder of the neutral posture: distance 0.5-0.85 of the
   population-mean arm length (upper arm + forearm), azimuth -25 to +50 degrees
   from straight ahead towards the right (inboard, towards the centre console,
   for a left-hand-drive driver reaching with the right hand), elevation -35 to
   +20 degrees from the horizontal. This is the region of instrument-panel and
   centre-stack controls in front of a seated driver. Frame: the seated-reach
   model's (``X`` anterior, ``Y`` superior, ``Z`` right, origin at the ASIS).

3. **Behaviour** (:class:`PostureModel`). The population-mean posture for a
   target is the exact rectification of a fixed neutral posture onto that
   target, with the population-mean segment lengths and a fixed prior
   covariance (torso and clavicle stiff, arm free): it is smooth in the target
   and reaches it. Subject ``i`` on trial ``t`` intends ``mu(t) + b_i + e_it``
   with a subject-level deviation ``b_i ~ N(0, S_b)`` and a trial-level
   deviation ``e_it ~ N(0, S_e)``; angles of the same joint correlate with
   ``rho_joint`` (default 0.3). The true posture is the exact rectification of
   the intended one onto the target with the subject's own lengths and
   covariance ``S_b + S_e``: the hand is on the target, the deviation from the
   mean is the most likely one that keeps it there.

4. **Joint limits**: every true posture is within ``linkage.limits``. Targets
   whose mean posture is not within the limits (or does not reach) are redrawn;
   trial deviations whose true posture leaves the limits are redrawn; a subject
   who still cannot reach every target within the limits after
   ``max_attempts // 4`` rounds is replaced by a new draw (so the population is
   conditioned on being able to do the task). When ``rectify`` accepts
   ``limits=``, the solves are also bounded.

Everything is seeded: the same ``seed`` gives the same population.

**Other linkages, trees and slides.** ``simulate(linkage=...)`` takes any 3-D
linkage, a tree with slides included (e.g. a floating pelvis), given a
:class:`PostureModel` for its coordinates, a :class:`ReachRegion` naming its
points and segments, and ``point=``. The posture model's values are keyed by
coordinate name: degrees for angles, the linkage's length unit for slides
(``linkage.coordinate_names``, ``linkage.is_slide``); the table has one
column per coordinate in the same units. A segment of length 0 (a point at a
joint origin, such as a floating pelvis) stays 0.

Examples
--------
>>> from rectipose.simulate import simulate
>>> pop = simulate(n_subjects=3, n_targets=4, seed=1)
>>> pop.theta.shape, pop.points.shape
((3, 4, 7), (3, 4, 5, 3))
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from .linkage import Linkage

__all__ = [
    "ANSUR2_STATURE",
    "DRILLIS_CONTINI",
    "Anthropometry",
    "PostureModel",
    "ReachRegion",
    "Population",
    "simulate",
    "simulate_population",
    "write_table",
]

#: Stature (mm) by sex, ANSUR II (Gordon et al. 2014): (mean, standard deviation), rounded.
ANSUR2_STATURE = {"M": (1756.0, 69.0), "F": (1629.0, 64.0)}

#: Segment length / stature from Drillis & Contini (1966), as in Winter's Fig. 4.1,
#: mapped to the seated-reach segments: upper arm = shoulder-elbow (0.186); forearm =
#: elbow to grip centre = elbow-wrist (0.146) + half the hand length (0.108 / 2).
DRILLIS_CONTINI = {"upper_arm": 0.186, "forearm": 0.146 + 0.108 / 2}

SEXES = ("F", "M")


def _supports_limits() -> bool:
    """Whether :func:`rectipose.rectify` accepts a ``limits=`` keyword."""
    from .rectify import rectify

    return "limits" in inspect.signature(rectify).parameters


def _rectify(linkage: Linkage, theta, target, cov, *, lengths=None, limits: bool = False, point=None):
    from .rectify import rectify

    kwargs: dict[str, Any] = {}
    if limits and _supports_limits():
        kwargs["limits"] = True
    return rectify(
        linkage, theta, target, cov, point=point, lengths=lengths, method="exact", max_iter=200, **kwargs
    )


def _within(theta: np.ndarray, limits: np.ndarray, margin: float = 0.0) -> np.ndarray:
    lo = limits[:, 0] + margin
    hi = limits[:, 1] - margin
    return np.all((theta >= lo) & (theta <= hi), axis=-1)


def _joint_correlation(linkage: Linkage, rho: float) -> np.ndarray:
    """Correlation ``rho`` between angles of the same joint (segment), 0 otherwise."""
    same = linkage.dof_segment[:, None] == linkage.dof_segment[None, :]
    corr = np.where(same, rho, 0.0)
    np.fill_diagonal(corr, 1.0)
    return corr


def _what(linkage: Linkage, what: str) -> str:
    """How messages name a per-coordinate value: ``"<what> angle"``, or coordinate with slides."""
    return f"{what} {'coordinate' if linkage.has_slides else 'angle'}"


def _from_table_units(linkage: Linkage, values: np.ndarray) -> np.ndarray:
    """Degrees to radians for the angles; slides (length unit) unchanged; shape (..., dof)."""
    return np.where(linkage.is_slide, values, np.deg2rad(values))


def _to_table_units(linkage: Linkage, theta: np.ndarray) -> np.ndarray:
    """Radians to degrees for the angles; slides (length unit) unchanged; shape (..., dof)."""
    return np.where(linkage.is_slide, theta, np.rad2deg(theta))


def _by_name(values: Mapping[str, float], names: tuple[str, ...], what: str, default: float | None):
    out = np.empty(len(names))
    for key in values:
        if key not in names:
            raise ValueError(f"Unknown {what} {key!r}: valid names are {list(names)}")
    for i, name in enumerate(names):
        if name in values:
            out[i] = float(values[name])
        elif default is not None:
            out[i] = default
        else:
            raise ValueError(f"Expected a value for {what} {name!r} in {what}s, got {sorted(values)}")
    return out


@dataclass(frozen=True)
class Anthropometry:
    """Stature by sex and segment lengths proportional to stature (see the module docstring).

    Parameters
    ----------
    stature : mapping of str to (float, float)
        ``{"F": (mean, sd), "M": (mean, sd)}`` in mm (default ANSUR II).
    ratios : mapping of str to float, optional
        Segment length / stature by segment name. Segments not given take
        :data:`DRILLIS_CONTINI` where it has them, else the linkage's default
        length over the mean male stature.
    cv : float, default 0.04
        Coefficient of variation of each segment length about ``ratio * stature``
        (standard deviation of the log residual).
    rho : float, default 0.3
        Correlation between the log residuals of any two segments.
    female_fraction : float, default 0.5
        Probability that a subject is female.
    """

    stature: Mapping[str, tuple[float, float]] = field(default_factory=lambda: dict(ANSUR2_STATURE))
    ratios: Mapping[str, float] | None = None
    cv: float = 0.04
    rho: float = 0.3
    female_fraction: float = 0.5

    def segment_ratios(self, linkage: Linkage) -> np.ndarray:
        """Length / stature per segment of ``linkage``, shape (n_segments,)."""
        given = dict(self.ratios or {})
        for key in given:
            if key not in linkage.segment_names:
                raise ValueError(
                    f"Unknown segment {key!r} in ratios: valid names are {list(linkage.segment_names)}"
                )
        male = float(self.stature["M"][0])
        out = np.empty(linkage.n_segments)
        for i, name in enumerate(linkage.segment_names):
            if name in given:
                out[i] = given[name]
            elif name in DRILLIS_CONTINI:
                out[i] = DRILLIS_CONTINI[name]
            else:
                out[i] = linkage.lengths[i] / male
        zero = linkage.lengths == 0  # a point at a joint origin (e.g. a floating pelvis) stays there
        if np.any((out <= 0) & ~zero) or np.any(out < 0) or not np.all(np.isfinite(out)):
            raise ValueError(f"Expected positive finite ratios, got {out.tolist()}")
        return out

    def log_residual_cov(self, n_segments: int) -> np.ndarray:
        """Covariance ``C`` of the log residuals ``log(l_j / (r_j H))``, shape (n, n)."""
        corr = np.full((n_segments, n_segments), float(self.rho))
        np.fill_diagonal(corr, 1.0)
        return self.cv**2 * corr

    def mean_stature(self) -> float:
        """Population-mean stature, mm (mixture of the sexes)."""
        f = float(self.female_fraction)
        return f * float(self.stature["F"][0]) + (1 - f) * float(self.stature["M"][0])

    def check(self) -> None:
        """Validate the parameters; raise ``ValueError`` naming the bad one."""
        for sex in SEXES:
            if sex not in self.stature:
                raise ValueError(f"Expected stature for sexes {SEXES}, got {sorted(self.stature)}")
            mean, sd = self.stature[sex]
            if not (mean > 0 and sd >= 0):
                raise ValueError(f"Expected positive stature mean and sd for {sex!r}, got {(mean, sd)}")
        if not (0 <= self.cv < 1):
            raise ValueError(f"Expected 0 <= cv < 1, got {self.cv!r}")
        if not (0 <= self.rho < 1):
            raise ValueError(f"Expected 0 <= rho < 1, got {self.rho!r}")
        if not (0 <= self.female_fraction <= 1):
            raise ValueError(f"Expected 0 <= female_fraction <= 1, got {self.female_fraction!r}")


#: Seated-reach defaults, degrees, by angle name (see PostureModel).
NEUTRAL_DEG = {
    "torso_flexion": -5.0,
    "torso_lateral_bending": 0.0,
    "clavicle_rotation": 5.0,
    "shoulder_flexion": 30.0,
    "shoulder_adduction": -10.0,
    "humeral_rotation": 20.0,
    "elbow_flexion": 80.0,
}
PRIOR_SD_DEG = {
    "torso_flexion": 8.0,
    "torso_lateral_bending": 3.0,
    "clavicle_rotation": 4.0,
    "shoulder_flexion": 25.0,
    "shoulder_adduction": 15.0,
    "humeral_rotation": 15.0,
    "elbow_flexion": 25.0,
}
SUBJECT_SD_DEG = {
    "torso_flexion": 4.0,
    "torso_lateral_bending": 2.0,
    "clavicle_rotation": 3.0,
    "shoulder_flexion": 5.0,
    "shoulder_adduction": 5.0,
    "humeral_rotation": 8.0,
    "elbow_flexion": 6.0,
}
TRIAL_SD_DEG = {
    "torso_flexion": 2.0,
    "torso_lateral_bending": 1.0,
    "clavicle_rotation": 2.0,
    "shoulder_flexion": 4.0,
    "shoulder_adduction": 4.0,
    "humeral_rotation": 6.0,
    "elbow_flexion": 5.0,
}


@dataclass(frozen=True)
class PostureModel:
    """How subjects reach: a smooth mean posture per target plus correlated deviations.

    All values are by coordinate name (``linkage.coordinate_names``): degrees
    for angles, the linkage's length unit (mm) for slides (defaults: the
    seated-reach model). For another linkage, give every mapping; a missing
    coordinate of ``neutral`` defaults to the middle of its limits (0 if
    unlimited).

    Parameters
    ----------
    neutral : mapping of str to float
        The posture rectified onto each target to give its mean posture.
    prior_sd : mapping of str to float
        SDs of the prior covariance of that rectification (which angles the
        population moves to reach: the arm rather than the torso).
    subject_sd, trial_sd : mapping of str to float
        SDs of the subject-level and trial-level deviations.
    rho_joint : float, default 0.3
        Correlation between deviations of angles of the same joint.
    """

    neutral: Mapping[str, float] = field(default_factory=lambda: dict(NEUTRAL_DEG))
    prior_sd: Mapping[str, float] = field(default_factory=lambda: dict(PRIOR_SD_DEG))
    subject_sd: Mapping[str, float] = field(default_factory=lambda: dict(SUBJECT_SD_DEG))
    trial_sd: Mapping[str, float] = field(default_factory=lambda: dict(TRIAL_SD_DEG))
    rho_joint: float = 0.3

    def neutral_angles(self, linkage: Linkage) -> np.ndarray:
        """Neutral posture, shape (dof,): radians for angles, the length unit for slides."""
        lim = linkage.limits
        mid = np.where(np.isfinite(lim).all(axis=1), lim.mean(axis=1), 0.0)
        given = _by_name(self.neutral, linkage.coordinate_names, _what(linkage, "neutral"), np.nan)
        return np.where(np.isnan(given), mid, _from_table_units(linkage, given))

    def covariances(self, linkage: Linkage) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Prior, subject-level and trial-level covariances, (dof, dof) each.

        Radians squared for angles, the length unit squared for slides.
        """
        if not (-1 < self.rho_joint < 1):
            raise ValueError(f"Expected -1 < rho_joint < 1, got {self.rho_joint!r}")
        names = linkage.coordinate_names
        corr = _joint_correlation(linkage, self.rho_joint)
        out = []
        for what, sd in (
            ("prior sd", self.prior_sd),
            ("subject sd", self.subject_sd),
            ("trial sd", self.trial_sd),
        ):
            s = _from_table_units(linkage, _by_name(sd, names, what, None))
            if np.any(s < 0):
                raise ValueError(f"Expected non-negative {what}s, got {s.tolist()}")
            out.append(np.diag(s) @ (np.eye(len(names)) if what == "prior sd" else corr) @ np.diag(s))
        return out[0], out[1], out[2]


@dataclass(frozen=True)
class ReachRegion:
    """Targets uniform in a spherical sector around a point of the neutral posture.

    Parameters
    ----------
    origin : str, default "shoulder"
        Point of the neutral posture at the centre of the sector.
    arm : tuple of str, default ("upper_arm", "forearm")
        Segments whose population-mean lengths add up to the arm length.
    radius : (float, float), default (0.5, 0.85)
        Distance from ``origin``, as fractions of the arm length.
    azimuth : (float, float), default (-25, 50)
        Degrees about the superior axis ``Y``, from anterior ``X`` towards ``Z`` (right).
    elevation : (float, float), default (-35, 20)
        Degrees from the horizontal ``XZ`` plane towards ``Y``.
    """

    origin: str = "shoulder"
    arm: tuple[str, ...] = ("upper_arm", "forearm")
    radius: tuple[float, float] = (0.5, 0.85)
    azimuth: tuple[float, float] = (-25.0, 50.0)
    elevation: tuple[float, float] = (-35.0, 20.0)

    def sample(self, n: int, centre: np.ndarray, arm_length: float, rng: np.random.Generator) -> np.ndarray:
        """``n`` targets, shape (n, 3), mm."""
        for what, (lo, hi) in (
            ("radius", self.radius),
            ("azimuth", self.azimuth),
            ("elevation", self.elevation),
        ):
            if not lo <= hi:
                raise ValueError(f"Expected {what} (low, high) with low <= high, got {(lo, hi)}")
        u = rng.random((n, 3))
        r = arm_length * (self.radius[0] + u[:, 0] * (self.radius[1] - self.radius[0]))
        az = np.deg2rad(self.azimuth[0] + u[:, 1] * (self.azimuth[1] - self.azimuth[0]))
        el = np.deg2rad(self.elevation[0] + u[:, 2] * (self.elevation[1] - self.elevation[0]))
        direction = np.stack([np.cos(el) * np.cos(az), np.sin(el), np.cos(el) * np.sin(az)], axis=-1)
        return centre + r[:, None] * direction


class Population(NamedTuple):
    """A simulated population: ``S`` subjects each reaching the same ``T`` targets.

    Attributes
    ----------
    linkage : Linkage
    sex : ndarray of str, shape (S,)
        ``"F"`` or ``"M"``.
    stature : ndarray, shape (S,)
        mm.
    lengths : ndarray, shape (S, n_segments)
        Segment lengths, mm, in ``linkage.segment_names`` order.
    targets : ndarray, shape (T, 3)
        Target of ``point``, mm.
    mean_theta : ndarray, shape (T, dof)
        Population-mean posture per target, radians.
    theta : ndarray, shape (S, T, dof)
        True coordinates, within ``linkage.limits``: radians for angles, mm for slides.
    points : ndarray, shape (S, T, n_points, 3)
        True joint coordinates: forward kinematics of ``theta`` with each subject's lengths, mm.
    point : str
        The point on the target (the linkage's last point by default).
    seed : int or None
    """

    linkage: Linkage
    sex: np.ndarray
    stature: np.ndarray
    lengths: np.ndarray
    targets: np.ndarray
    mean_theta: np.ndarray
    theta: np.ndarray
    points: np.ndarray
    point: str
    seed: int | None

    def to_frame(self):
        """The population as a tidy DataFrame, one row per subject x trial.

        Columns: ``subject`` (1..S), ``trial`` (1..T, the target index), ``sex``,
        ``stature`` (mm), one column per segment name (mm), ``<point>_target_x/y/z``
        (mm), ``<p>_x/_y/_z`` for every point ``p`` (true coordinates, mm), one
        column per coordinate name (true angles in degrees; slides, if any, in
        mm), and ``source``
        (``"simulated"`` in every row: the study's tables and figure say so when they
        ran on such data). Needs pandas.
        """
        import pandas as pd

        link = self.linkage
        s, t = self.theta.shape[:2]
        cols: dict[str, Any] = {
            "subject": np.repeat(np.arange(1, s + 1), t),
            "trial": np.tile(np.arange(1, t + 1), s),
            "sex": np.repeat(self.sex, t),
            "stature": np.repeat(self.stature, t),
        }
        for j, name in enumerate(link.segment_names):
            cols[name] = np.repeat(self.lengths[:, j], t)
        axes = "xyz"[: link.dim]
        for k, ax in enumerate(axes):
            cols[f"{self.point}_target_{ax}"] = np.tile(self.targets[:, k], s)
        pts = self.points.reshape(s * t, link.n_points, link.dim)
        for j, name in enumerate(link.point_names):
            for k, ax in enumerate(axes):
                cols[f"{name}_{ax}"] = pts[:, j, k]
        values = _to_table_units(link, self.theta.reshape(s * t, link.dof))
        for k, name in enumerate(link.coordinate_names):
            cols[name] = values[:, k]
        cols[SOURCE_COLUMN] = SIMULATED
        return pd.DataFrame(cols)


#: Column marking a table's rows as simulated (its value, :data:`SIMULATED`, in every row).
SOURCE_COLUMN = "source"
SIMULATED = "simulated"


def _check_count(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"Expected a positive integer {name}, got {value!r}")
    return int(value)


def simulate(
    n_subjects: int = 20,
    n_targets: int = 30,
    *,
    seed: int | np.random.Generator | None = None,
    linkage: Linkage | None = None,
    anthropometry: Anthropometry | None = None,
    posture: PostureModel | None = None,
    region: ReachRegion | None = None,
    point: str | None = None,
    max_attempts: int = 40,
) -> Population:
    """Simulate a reach population (see the module docstring for the model).

    Parameters
    ----------
    n_subjects, n_targets : int
        Number of subjects ``S`` and of targets ``T`` (each subject reaches every target once).
    seed : int or numpy.random.Generator, optional
        Seed for reproducibility.
    linkage : Linkage, optional
        Default: :func:`rectipose.models.seated_reach`. Must be 3-D.
    anthropometry, posture, region : optional
        Model parameters (defaults documented on each class).
    point : str, optional
        Point placed on the target (default: the last point, ``"hand"``).
    max_attempts : int, default 40
        Rounds of redrawing before giving up (``RuntimeError``).

    Returns
    -------
    population : Population
    """
    from .models import seated_reach

    n_subjects = _check_count(n_subjects, "n_subjects")
    n_targets = _check_count(n_targets, "n_targets")
    max_attempts = _check_count(max_attempts, "max_attempts")
    link = seated_reach() if linkage is None else linkage
    if not isinstance(link, Linkage) or link.dim != 3:
        raise ValueError(f"Expected a 3-D Linkage as linkage, got {link!r}")
    anthro = Anthropometry() if anthropometry is None else anthropometry
    anthro.check()
    if posture is None and set(link.coordinate_names) != set(NEUTRAL_DEG):
        raise ValueError(
            "Expected posture= (a PostureModel keyed by this linkage's coordinates: degrees, slides in "
            f"{link.unit}) for linkage {link.name!r}: the default behaviour is the seated reach's"
        )
    post = PostureModel() if posture is None else posture
    reg = ReachRegion() if region is None else region
    jpoint = link.point_index(point)
    point_name = link.point_names[jpoint]
    int_seed = int(seed) if isinstance(seed, (int, np.integer)) else None
    rng = np.random.default_rng(seed)

    ratios = anthro.segment_ratios(link)
    mean_lengths = ratios * anthro.mean_stature()
    neutral = post.neutral_angles(link)
    prior, s_b, s_e = post.covariances(link)
    s_dev = s_b + s_e
    limits = link.limits
    margin = np.deg2rad(2.0)

    # targets: redraw those whose mean posture does not reach within the limits
    centre = link.forward(neutral, mean_lengths)[link.point_index(reg.origin)]
    arm_idx = [link.segment_names.index(n) for n in reg.arm if n in link.segment_names]
    if len(arm_idx) != len(reg.arm):
        raise ValueError(
            f"Unknown segment in region.arm {reg.arm}: valid names are {list(link.segment_names)}"
        )
    arm_length = float(mean_lengths[arm_idx].sum())
    targets = np.empty((n_targets, 3))
    mean_theta = np.empty((n_targets, link.dof))
    todo = np.arange(n_targets)
    for _ in range(max_attempts):
        cand = reg.sample(todo.size, centre, arm_length, rng)
        res = _rectify(link, neutral, cand, prior, lengths=mean_lengths, limits=True, point=point_name)
        good = np.asarray(res.converged) & _within(res.theta, limits, margin)
        targets[todo[good]] = cand[good]
        mean_theta[todo[good]] = res.theta[good]
        todo = todo[~good]
        if todo.size == 0:
            break
    else:
        raise RuntimeError(
            f"Could not place {todo.size} target(s) within reach and limits; shrink the region"
        )

    # subjects
    fem = anthro.female_fraction
    chol_len = np.linalg.cholesky(anthro.log_residual_cov(link.n_segments) + 1e-300 * np.eye(link.n_segments))
    chol_b = np.linalg.cholesky(s_b + 1e-18 * np.eye(link.dof))
    chol_e = np.linalg.cholesky(s_e + 1e-18 * np.eye(link.dof))

    def draw_subjects(k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        sex = np.where(rng.random(k) < fem, "F", "M")
        mean = np.array([anthro.stature[x][0] for x in sex], dtype=float)
        sd = np.array([anthro.stature[x][1] for x in sex], dtype=float)
        stature = mean + sd * rng.standard_normal(k)
        lengths = ratios * stature[:, None] * np.exp(rng.standard_normal((k, link.n_segments)) @ chol_len.T)
        b = rng.standard_normal((k, link.dof)) @ chol_b.T
        return sex, stature, lengths, b

    sex, stature, lengths, b = draw_subjects(n_subjects)
    e = rng.standard_normal((n_subjects, n_targets, link.dof)) @ chol_e.T
    theta = np.empty((n_subjects, n_targets, link.dof))
    pending = np.ones((n_subjects, n_targets), dtype=bool)
    stuck = np.zeros(n_subjects, dtype=int)
    for _ in range(max_attempts):
        si, ti = np.nonzero(pending)
        intended = mean_theta[ti] + b[si] + e[si, ti]
        res = _rectify(link, intended, targets[ti], s_dev, lengths=lengths[si], limits=True, point=point_name)
        good = np.asarray(res.converged) & _within(res.theta, limits)
        theta[si[good], ti[good]] = res.theta[good]
        pending[si[good], ti[good]] = False
        if not pending.any():
            break
        bad_s = np.unique(si[~good])
        stuck[bad_s] += 1
        replace = bad_s[stuck[bad_s] >= max(1, max_attempts // 4)]
        if replace.size:
            sex[replace], stature[replace], lengths[replace], b[replace] = draw_subjects(replace.size)
            pending[replace] = True
            stuck[replace] = 0
            e[replace] = rng.standard_normal((replace.size, n_targets, link.dof)) @ chol_e.T
        redraw = pending.copy()
        redraw[replace] = False
        e[redraw] = rng.standard_normal((int(redraw.sum()), link.dof)) @ chol_e.T
    else:
        raise RuntimeError(
            f"Could not find postures within the joint limits for {int(pending.sum())} subject x target "
            "pair(s); reduce the deviations or the reach region"
        )
    points = link.forward(theta, lengths[:, None, :])
    return Population(
        linkage=link,
        sex=sex,
        stature=stature,
        lengths=lengths,
        targets=targets,
        mean_theta=mean_theta,
        theta=theta,
        points=points,
        point=point_name,
        seed=int_seed,
    )


def simulate_population(n_subjects: int = 20, n_targets: int = 30, **kwargs: Any):
    """Simulate a reach population and return it as a tidy DataFrame.

    Same parameters as :func:`simulate`; the columns are those of
    :meth:`Population.to_frame`. Needs pandas.
    """
    return simulate(n_subjects, n_targets, **kwargs).to_frame()


#: Suffixes :func:`write_table` accepts.
TABLE_SUFFIXES = (".csv", ".parquet", ".pq")


def write_table(frame, path) -> None:
    """Write a DataFrame to ``.csv`` or ``.parquet`` (chosen by the file extension), atomically.

    The file replaces ``path`` only once complete (see
    ``rectipose._output.AtomicOutput``); Parquet pages carry checksums.
    """
    import io
    import os

    from ._output import AtomicOutput, check_output

    path = check_output(os.fspath(path), "an output file", TABLE_SUFFIXES)
    with AtomicOutput(path) as fh:
        if path.lower().endswith(".csv"):
            text = io.TextIOWrapper(fh, encoding="utf-8", newline="")
            frame.to_csv(text, index=False)
            text.flush()
            text.detach()
        else:
            frame.to_parquet(fh, index=False, write_page_checksum=True)
