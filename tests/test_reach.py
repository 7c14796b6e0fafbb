"""Reachability: the closest approach and the statuses that rest on it.

References we did not write: the closed-form reach of a planar two-link arm
(``|l1 - l2| <= |x| <= l1 + l2``) and scipy's ``least_squares`` on the miss.
"""

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy.optimize import least_squares

from rectipose import covariance, models, rectify
from rectipose.rectify.problem import linkage_problem
from rectipose.rectify.reach import closest_approach

REACH = models.seated_reach()
COV = covariance.diagonal([1, 1, 2, 2, 2, 3, 3], degrees=True)
TRUE = np.deg2rad([-15.0, 2.0, 10.0, 45.0, 10.0, 30.0, 70.0])
#: Elbow on one side: the same annulus is reachable as without limits, and the straight and
#: folded arms sit exactly on the bounds.
HALF = np.array([[-np.inf, np.inf], [0.0, np.pi]])

lengths = st.tuples(st.floats(0.2, 3.0), st.floats(0.2, 3.0))
starts = st.one_of(
    st.tuples(st.floats(-np.pi, np.pi), st.sampled_from([0.0, np.pi, -np.pi])),  # straight / folded
    st.tuples(st.floats(-np.pi, np.pi), st.floats(-np.pi, np.pi)),
)


def planar_target(l1, l2, u, phi):
    """A target at radius ``|l1 - l2| + u (l1 + l2 - |l1 - l2|)`` (u in [0, 1]: reachable)."""
    inner, outer = abs(l1 - l2), l1 + l2
    r = inner + u * (outer - inner)
    return np.array([r * np.cos(phi), r * np.sin(phi)]), r, inner, outer


@settings(max_examples=60, deadline=None)
@given(
    lens=lengths,
    u=st.floats(1e-3, 1.0 - 1e-3),
    phi=st.floats(-np.pi, np.pi),
    start=starts,
    method=st.sampled_from(["paper", "exact"]),
    limits=st.sampled_from([None, "half"]),
)
# the folded arm at its elbow limit, the hand on the shoulder: within the limits the miss grows
# whichever way the arm moves from there (a local minimum), yet the target is reachable
@example(lens=(1.0, 1.0), u=0.5, phi=0.0, start=(1.0, np.pi), method="paper", limits="half")
@example(lens=(1.0, 1.0), u=0.5, phi=0.0, start=(1.0, np.pi), method="exact", limits="half")
@example(
    lens=(1.9469277894295758, 1.8573277929995093),
    u=0.35,
    phi=-1.24,
    start=(0.2874486844739179, np.pi),
    method="exact",
    limits="half",
)
def test_planar_reachable_targets_are_solved_from_any_start(lens, u, phi, start, method, limits):
    """A target inside the annulus |l1-l2| <= r <= l1+l2 is solved from any start, straight and
    folded arms included (never "out of reach"), with or without the one-sided elbow limit."""
    l1, l2 = lens
    arm = models.planar_arm([l1, l2])
    target, *_ = planar_target(l1, l2, u, phi)
    lim = HALF if limits else None
    res = rectify(arm, list(start), target, method=method, limits=lim, backend="numpy")
    assert res.status == "ok", (res.status, float(res.residual))
    assert res.residual <= 1e-9 * (l1 + l2)
    if lim is not None:
        assert 0.0 <= res.theta[1] <= np.pi


@settings(max_examples=60, deadline=None)
@given(
    lens=lengths,
    outside=st.one_of(st.floats(1.001, 3.0), st.floats(0.0, 0.999)),
    phi=st.floats(-np.pi, np.pi),
    start=starts,
    method=st.sampled_from(["paper", "exact"]),
)
def test_planar_unreachable_targets_report_the_closed_form_miss(lens, outside, phi, start, method):
    """Outside the annulus: "out of reach", with the miss of the closed form (distance to the
    nearer circle of the annulus), from any start."""
    l1, l2 = lens
    inner, outer = abs(l1 - l2), l1 + l2
    if outside > 1.0:
        r = outer * outside
    else:
        r = inner * outside
        if inner - r < 1e-3 * outer:
            return  # (equal lengths: no hole to miss)
    arm = models.planar_arm([l1, l2])
    target = np.array([r * np.cos(phi), r * np.sin(phi)])
    expected = r - outer if r > outer else inner - r
    res = rectify(arm, list(start), target, method=method, backend="numpy")
    assert res.status == "out of reach", res.status
    np.testing.assert_allclose(res.residual, expected, rtol=1e-7, atol=1e-9 * outer)


@pytest.mark.parametrize("backend", ["numpy", "auto"])
@pytest.mark.parametrize("method", ["paper", "exact"])
def test_issue_straight_arm_reachable_target(method, backend):
    """The issue's case: planar 300/250, straight-arm prediction, target at 500 mm: solved."""
    arm = models.planar_arm([300.0, 250.0])
    res = rectify(arm, [0.0, 0.0], [500.0, 0.0], method=method, backend=backend)
    assert res.status == "ok" and res.residual < 1e-9 * arm.scale
    assert np.isclose(np.linalg.norm(res.points[-1]), 500.0)


@pytest.mark.parametrize("limits", [None, True])
@pytest.mark.parametrize("method", ["paper", "exact"])
def test_seated_reach_straight_elbow_is_solved(rng, method, limits):
    """Seated reach predictions with the elbow exactly straight (its lower limit): reachable
    targets are solved, within the limits when asked."""
    true = TRUE + rng.normal(size=(30, 7)) * 0.1
    target = REACH.forward(true)[:, -1]
    pred = true + np.deg2rad([1, 1, 2, 2, 2, 3, 3]) * rng.standard_normal((30, 7))
    pred[:, 6] = 0.0
    res = rectify(REACH, pred, target, COV, method=method, limits=limits)
    assert np.all(res.status == "ok"), np.unique(res.status, return_counts=True)
    assert np.all(res.residual < 1e-9 * REACH.scale)
    if limits:
        assert np.all(res.theta >= REACH.limits[:, 0] - 1e-12)
        assert np.all(res.theta <= REACH.limits[:, 1] + 1e-12)


@pytest.mark.parametrize("limits", [None, True])
def test_closest_approach_no_worse_than_scipy_least_squares(rng, limits):
    """Out-of-reach seated targets: our closest approach misses by no more than scipy's
    least_squares (trust region, bounds where given) on the miss, from the same start."""
    n = 12
    true = TRUE + rng.normal(size=(n, 7)) * 0.1
    hand = REACH.forward(true)[:, -1]
    # beyond the sum of the segment lengths from the root: out of reach
    target = hand / np.linalg.norm(hand, axis=1, keepdims=True) * REACH.scale * rng.uniform(1.02, 2.0, (n, 1))
    pred = true + np.deg2rad([1, 1, 2, 2, 2, 3, 3]) * rng.standard_normal((n, 7))
    problem, _, _ = linkage_problem(REACH, pred, target, COV)
    lower, upper = (REACH.limits[:, 0], REACH.limits[:, 1]) if limits else (None, None)
    _, miss = closest_approach(problem, np.arange(n), lower, upper)
    for i in range(n):
        start = pred[i] if limits is None else np.clip(pred[i], lower, upper)
        ref = least_squares(
            lambda t, i=i: REACH.forward(t)[-1] - target[i],
            start,
            jac=lambda t: REACH.jacobian(t),
            bounds=(-np.inf, np.inf) if limits is None else (lower, upper),
            xtol=1e-15,
            ftol=1e-15,
            gtol=1e-15,
        )
        ref_miss = np.linalg.norm(ref.fun)
        assert miss[i] <= ref_miss * (1 + 1e-9) + 1e-9, (i, miss[i], ref_miss)
    res = rectify(REACH, pred, target, COV, limits=limits)
    assert np.all(res.status == ("out of reach" if limits is None else "infeasible within limits"))


@pytest.mark.parametrize("method", ["paper", "exact"])
def test_backends_agree_on_statuses(method):
    """Singular starts, reachable and unreachable targets in one batch: the compiled path (which
    hands failed rows to the NumPy reference) and the NumPy path give the same statuses."""
    pytest.importorskip("numba")
    arm = models.planar_arm([300.0, 250.0])
    pred = np.array([[0.0, 0.0], [0.0, np.pi], [0.3, 0.8], [0.1, 0.2], [0.0, 0.0]])
    target = np.array([[500.0, 0.0], [100.0, 20.0], [300.0, 350.0], [900.0, 0.0], [10.0, 0.0]])
    fast = rectify(arm, pred, target, method=method, backend="numba")
    ref = rectify(arm, pred, target, method=method, backend="numpy")
    np.testing.assert_array_equal(fast.status, ref.status)
    assert list(ref.status) == ["ok", "ok", "ok", "out of reach", "out of reach"]
    np.testing.assert_allclose(fast.residual, ref.residual, atol=1e-9 * arm.scale)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), scale=st.floats(1e-3, 1e3))
def test_certificate_never_flags_a_reachable_target(seed, scale):
    """The out-of-reach certificate (target beyond the chain's upstream length) never flags a
    target that forward kinematics reaches, down to the straight arm (the sphere itself)."""
    rng = np.random.default_rng(seed)
    lens = REACH.lengths * scale * rng.uniform(0.5, 2.0, (50, REACH.n_segments))
    theta = rng.uniform(-np.pi, np.pi, (50, 7))
    theta[:10, 3:] = 0.0  # (straight arms, as far as this chain reaches)
    target = REACH.forward(theta, lengths=lens)[:, -1]
    problem, _, _ = linkage_problem(REACH, theta, target, COV, lengths=lens)
    assert not problem.out_of_reach.any()
    # beyond the sum of the lengths by more than the out-of-reach tolerance: always flagged
    far = target / np.linalg.norm(target, axis=1, keepdims=True) * lens.sum(axis=1, keepdims=True) * 1.001
    problem, _, _ = linkage_problem(REACH, theta, far, COV, lengths=lens)
    assert problem.out_of_reach.all()


@pytest.mark.parametrize("backend", ["numpy", "auto"])
@pytest.mark.parametrize("limits", [None, True])
@pytest.mark.parametrize("method", ["paper", "exact"])
def test_certified_rows_skip_the_method(method, limits, backend):
    """Targets beyond the sum of the segment lengths: the method never iterates on them (only
    the closest approach runs), their status is unchanged, and the reachable rows of the same
    batch are solved."""
    rng = np.random.default_rng(5)
    true = TRUE + rng.normal(size=(20, 7)) * 0.1
    target = REACH.forward(true)[:, -1]
    target[::2] *= REACH.scale * 1.5 / np.linalg.norm(target[::2], axis=1, keepdims=True)
    pred = true + np.deg2rad([1, 1, 2, 2, 2, 3, 3]) * rng.standard_normal((20, 7))
    res = rectify(REACH, pred, target, COV, method=method, limits=limits, backend=backend)
    bad = "out of reach" if limits is None else "infeasible within limits"
    assert np.all(res.status[::2] == bad) and np.all(res.status[1::2] == "ok")
    assert np.all(res.iterations[::2] == 0)
    far = np.linalg.norm(target[::2], axis=1) - REACH.scale  # the miss of the straight arm
    assert np.all(res.residual[::2] >= far * (1 - 1e-12))


@pytest.mark.parametrize("limits", [None, True])
def test_closest_approach_stops_at_its_own_result(limits):
    """Started at a closest approach it found (a local minimum of the miss), the iteration stops
    after a few steps that promise no more than rounding, instead of raising the damping until
    it gives up (one evaluation per step and row: the cost of every out-of-reach row); within
    limits, angles held at a bound are freed for one step, not again and again."""
    rng = np.random.default_rng(11)
    true = TRUE + rng.normal(size=(20, 7)) * 0.1
    hand = REACH.forward(true)[:, -1]
    target = hand / np.linalg.norm(hand, axis=1, keepdims=True) * REACH.scale * 1.5
    problem, _, _ = linkage_problem(REACH, true, target, COV)
    bounds = (REACH.limits[:, 0], REACH.limits[:, 1]) if limits else (None, None)
    theta, miss = closest_approach(problem, np.arange(20), *bounds)
    if limits:
        assert np.any((theta <= bounds[0]) | (theta >= bounds[1]))  # (some angles at a bound)
    calls = []

    def counting(fun):
        def counted(th, rows):
            calls.append(rows.size)
            return fun(th, rows)

        return counted

    problem.evaluate = counting(problem.evaluate)
    problem.evaluate_second = counting(problem.evaluate_second)
    _, again = closest_approach(problem, np.arange(20), *bounds, start=theta)
    assert np.all(again <= miss)
    assert sum(calls) <= 20 * 4, calls


def test_one_pass_evaluation_matches_the_two_calls(rng):
    """``evaluate_second`` (one pass of the chain, used by the closest approach) gives exactly
    the numbers of ``evaluate`` and ``hessian(theta, rows, c)``, for two constrained points."""
    theta = TRUE + rng.normal(size=(25, 7))
    pts = REACH.forward(theta + 0.1)
    names = REACH.point_names
    target = {names[-1]: pts[:, -1], names[-2]: pts[:, -2]}
    problem, _, _ = linkage_problem(REACH, theta, target, COV)
    rows = np.arange(25)
    c, jac = problem.evaluate(theta, rows)
    c1, jac1, second = problem.evaluate_second(theta, rows)
    np.testing.assert_array_equal(c1, c)
    np.testing.assert_array_equal(jac1, jac)
    np.testing.assert_array_equal(second, problem.hessian(theta, rows, c))


def _best_miss_by_bfgs(problem, starts):
    """Smallest miss scipy's BFGS finds on ``0.5 |c|^2`` from each start (a reference we did not write)."""
    from scipy.optimize import minimize

    def fun(x):
        c, jac = problem.evaluate(x[None], np.array([0]))
        return 0.5 * c[0] @ c[0], jac[0].T @ c[0]

    runs = [
        minimize(fun, x0, jac=True, method="BFGS", options={"maxiter": 5000, "gtol": 1e-9}) for x0 in starts
    ]
    return min(np.sqrt(2.0 * r.fun) for r in runs)


@pytest.mark.parametrize("method", ["paper", "exact"])
def test_out_of_reach_on_a_tree_with_a_floating_pelvis(method):
    """A hand target 3 m away with the left heel held (whole body, floating pelvis: no certificate,
    position alone cannot certify) is out of reach, and its residual is the closest approach that
    scipy's BFGS finds from several starts (to 1e-3). It was 1052 mm against 534.5 mm: the step cap
    of the closest approach, meant for angles, held the pelvis slides to pi mm a step."""
    body = models.whole_body()
    pred = np.zeros(body.dof)
    target = {"right_hand": [3000.0, 0.0, 0.0], "left_heel": [-65.0, -932.0, -88.0]}
    res = rectify(body, pred, target, method=method, backend="numpy")
    assert res.status == "out of reach"
    problem, _, _ = linkage_problem(body, pred, target)
    rng = np.random.default_rng(0)
    best = _best_miss_by_bfgs(
        problem, [pred] + [pred + 0.3 * rng.standard_normal(body.dof) for _ in range(3)]
    )
    assert best > 500.0
    assert best * (1 - 1e-9) <= float(res.residual) <= best * (1 + 1e-3)


def test_reachable_rows_on_the_floating_body_are_still_solved():
    """The reach check of the exact method (a stall far from the target) moves nothing: targets the
    body reaches from a posture 0.5 rad per coordinate away are solved by both methods."""
    body = models.whole_body()
    rng = np.random.default_rng(3)
    true = 0.2 * rng.standard_normal((6, body.dof))
    pts = body.forward(true)
    hand, heel = body.point_index("right_hand"), body.point_index("left_heel")
    pred = true + 0.5 * rng.standard_normal(true.shape)
    for method in ("paper", "exact"):
        res = rectify(
            body,
            pred,
            {"right_hand": pts[:, hand], "left_heel": pts[:, heel]},
            method=method,
            backend="numpy",
        )
        assert (res.status == "ok").all(), (method, res.status)


def test_exact_reach_check_moves_nothing_on_a_reachable_row(monkeypatch):
    """A reachable row of a random tree (test_tree's seed 44150, 39 iterations, its miss rising far
    from the target) is parked by the exact method's reach check; the closest approach from its
    iterate reaches the target, and the row resumes: the same posture, iterations and status, bit
    for bit, as with the check switched off; in a batch beside an out-of-reach row too (to rounding)."""
    import importlib

    from test_tree import two_branch_case

    exact = importlib.import_module("rectipose.rectify.exact")
    linkage, pred, target, cov = two_branch_case(44150, "full")
    calls = []
    original = exact.closest_approach

    def spy(problem, rows, *args, **kwargs):
        calls.append(np.asarray(rows).size)
        return original(problem, rows, *args, **kwargs)

    monkeypatch.setattr(exact, "closest_approach", spy)
    checked = rectify(linkage, pred, target, cov, method="exact", backend="numpy")
    assert calls and checked.status == "ok"
    # the same row first in a batch whose second row's targets are far out of reach
    far = {
        k: np.stack([np.asarray(v, float), np.asarray(v, float) + 10.0 * linkage.scale])
        for k, v in target.items()
    }
    both = rectify(linkage, np.stack([pred, pred]), far, cov, method="exact", backend="numpy")
    assert both.status.tolist() == ["ok", "out of reach"]
    monkeypatch.setattr(exact, "STALL_FAR", np.inf)  # no row is ever far: no check
    calls.clear()
    plain = rectify(linkage, pred, target, cov, method="exact", backend="numpy")
    assert not calls
    np.testing.assert_array_equal(checked.theta, plain.theta)
    np.testing.assert_allclose(both.theta[0], plain.theta, rtol=0, atol=1e-12)  # (batched rounding)
    assert checked.iterations == plain.iterations == both.iterations[0] and plain.status == "ok"
