"""The whole reproduction: reference posture, three schemes, both methods, summary records.

Seeds: ``numpy.random.SeedSequence(seed)`` is split into one stream per
scheme (A, B, C, in that order) and one for the bootstrap, so a scheme's
trials do not depend on which methods are run, and both methods rectify the
same predictions (a paired comparison).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

from .._validation import check_name
from ..linkage import Linkage
from .published import paper_value
from .reference import ReferencePosture, reference_posture
from .schemes import DEFAULT_GROUPING, GROUPINGS, SCHEMES
from .stats import bootstrap_median_ci, reduction_pct
from .trials import COLUMNS, Trials, run_trials

__all__ = ["METHODS", "Reproduction", "reproduce", "summarize", "RECORD_KEYS"]

#: Rectification methods compared.
METHODS = ("paper", "exact")

#: Keys of a result record, in order (see :func:`summarize`).
RECORD_KEYS = (
    "scheme",
    "method",
    "joint",
    "before_mm",
    "after_mm",
    "reduction_pct",
    "reduction_pct_ci",
    "before_mm_ci",
    "after_mm_ci",
    "paper_before_mm",
    "paper_after_mm",
    "paper_reduction_pct",
)


class Reproduction(NamedTuple):
    """Everything the reproduction computed.

    Attributes
    ----------
    trials : int
        Trials per scheme.
    seed : int
    grouping : str
    methods : tuple of str
    level : float
        Confidence level of the intervals.
    n_boot : int
        Bootstrap resamples per interval.
    reference : ReferencePosture
    runs : dict of str to Trials
        By scheme name.
    results : list of dict
        One record per scheme x method x joint (see :func:`summarize`).
    """

    trials: int
    seed: int
    grouping: str
    methods: tuple[str, ...]
    level: float
    n_boot: int
    reference: ReferencePosture
    runs: dict[str, Trials]
    results: list[dict[str, Any]]

    def to_json_dict(self) -> dict[str, Any]:
        """The tidy JSON layout: ``{"trials", "seed", "grouping", "results"}``."""
        return {"trials": self.trials, "seed": self.seed, "grouping": self.grouping, "results": self.results}

    @property
    def n_failed(self) -> int:
        """Trials (over schemes and methods) whose rectification did not converge."""
        return int(sum(np.sum(s != "ok") for run in self.runs.values() for s in run.status.values()))


def _pair(ci: np.ndarray) -> list[float] | None:
    return None if not np.all(np.isfinite(ci)) else [float(ci[0]), float(ci[1])]


def _median(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)]
    return float(np.median(x)) if x.size else None


def summarize(
    runs: Mapping[str, Trials],
    methods: Sequence[str],
    *,
    n_boot: int = 2000,
    level: float = 0.95,
    rng: np.random.Generator | None = None,
) -> list[dict[str, Any]]:
    """Tidy summary records: one per scheme x method x column of ``COLUMNS``.

    Each record has the keys :data:`RECORD_KEYS`: ``before_mm`` and
    ``after_mm`` are the median errors over trials (mm); ``reduction_pct`` is
    the median over trials of the per-trial reduction ``100 (1 - after /
    before)`` (so it is not ``1 - after_mm / before_mm``); each ``*_ci`` is
    the percentile bootstrap interval of that median; ``paper_*`` are the
    paper's values (``None`` where it gives none, e.g. for ``"total"``).

    Parameters
    ----------
    runs : mapping of str to Trials
    methods : sequence of str
    n_boot : int, default 2000
    level : float, default 0.95
    rng : numpy.random.Generator, optional
        For the bootstrap.

    Returns
    -------
    records : list of dict
    """
    rng = np.random.default_rng() if rng is None else rng
    k = len(COLUMNS)
    # one table of every statistic, so that one set of bootstrap resamples serves them all
    blocks, where = [], {}
    for name, run in runs.items():
        where[name, "before"] = len(blocks) * k
        blocks.append(run.before)
        for method in methods:
            where[name, method] = len(blocks) * k
            blocks.append(run.after[method])
            blocks.append(reduction_pct(run.before, run.after[method]))
    table = np.concatenate(blocks, axis=1)
    ci = bootstrap_median_ci(table, n_boot=n_boot, level=level, rng=rng)
    records = []
    for name in runs:
        b0 = where[name, "before"]
        for method in methods:
            a0 = where[name, method]
            r0 = a0 + k
            for j, joint in enumerate(COLUMNS):
                records.append(
                    {
                        "scheme": name,
                        "method": method,
                        "joint": joint,
                        "before_mm": _median(table[:, b0 + j]),
                        "after_mm": _median(table[:, a0 + j]),
                        "reduction_pct": _median(table[:, r0 + j]),
                        "reduction_pct_ci": _pair(ci[r0 + j]),
                        "before_mm_ci": _pair(ci[b0 + j]),
                        "after_mm_ci": _pair(ci[a0 + j]),
                        "paper_before_mm": paper_value("before_mm", name, joint),
                        "paper_after_mm": paper_value("after_mm", name, joint),
                        "paper_reduction_pct": paper_value("reduction_pct", name, joint),
                    }
                )
    return records


def _check_int(value: Any, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"Expected an integer {name} >= {minimum}, got {value!r}")
    return int(value)


def reproduce(
    trials: int = 100,
    seed: int = 0,
    *,
    methods: Sequence[str] = METHODS,
    grouping: str = DEFAULT_GROUPING,
    schemes: Sequence[str] = tuple(SCHEMES),
    n_boot: int = 2000,
    level: float = 0.95,
    linkage: Linkage | None = None,
    bias_signs: Mapping[str, float] | None = None,
    backend: str = "auto",
    progress: Callable[[int], None] | None = None,
) -> Reproduction:
    """Rerun the paper's simulation study.

    Parameters
    ----------
    trials : int, default 100
        Trials per scheme (the paper used 100).
    seed : int, default 0
        Seed of everything random (trials and bootstrap).
    methods : sequence of {"paper", "exact"}, default both
        Rectification methods.
    grouping : {"joint", "distal"}, default "joint"
        Assignment of angles to the 1:2:3 groups (see
        :mod:`rectipose.experiment.schemes`).
    schemes : sequence of str, default ("A", "B", "C")
    n_boot : int, default 2000
        Bootstrap resamples per interval.
    level : float, default 0.95
        Confidence level of the intervals.
    linkage : Linkage, optional
        Default :func:`rectipose.models.seated_reach`.
    bias_signs : mapping of str to float, optional
        Factors on the bias of named angles (e.g.
        :data:`rectipose.experiment.ISB_BIAS_SIGNS`).
    backend : str, default "auto"
        Rectification backend (see :func:`rectipose.rectify`).
    progress : callable, optional
        Called with the number of postures rectified after each batch; the
        total is ``trials * len(schemes) * len(methods)``.

    Returns
    -------
    result : Reproduction

    Examples
    --------
    >>> from rectipose.experiment import reproduce
    >>> res = reproduce(trials=20, seed=1, methods=["paper"], n_boot=200)
    >>> rec = [r for r in res.results if (r["scheme"], r["joint"]) == ("A", "hand")][0]
    >>> rec["after_mm"] < 1e-6, round(rec["reduction_pct"], 6)
    (True, 100.0)
    """
    from ..models import seated_reach

    trials = _check_int(trials, "trials", 1)
    seed = _check_int(seed, "seed", 0)
    n_boot = _check_int(n_boot, "n_boot", 1)
    if not (isinstance(level, (int, float)) and 0.0 < level < 1.0):
        raise ValueError(f"Expected a level between 0 and 1, got {level!r}")
    methods = tuple(methods)
    if not methods:
        raise ValueError(f"Expected at least one method of {METHODS}, got none")
    for m in methods:
        check_name(m, METHODS, "method")
    check_name(grouping, GROUPINGS, "grouping")
    for s in schemes:
        check_name(s, SCHEMES, "scheme")
    link = seated_reach() if linkage is None else linkage
    reference = reference_posture(link)
    streams = np.random.SeedSequence(seed).spawn(len(SCHEMES) + 1)
    runs = {}
    for i, name in enumerate(SCHEMES):
        if name not in schemes:
            continue
        runs[name] = run_trials(
            link,
            reference,
            SCHEMES[name],
            grouping,
            trials,
            np.random.default_rng(streams[i]),
            methods,
            bias_signs=bias_signs,
            backend=backend,
            progress=progress,
        )
    records = summarize(runs, methods, n_boot=n_boot, level=level, rng=np.random.default_rng(streams[-1]))
    return Reproduction(trials, seed, grouping, methods, level, n_boot, reference, runs, records)
