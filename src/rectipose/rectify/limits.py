"""Rectification within joint range-of-motion limits ``lower <= theta <= upper``.

Exact method: the minimiser of the Mahalanobis distance from the prediction
subject to the point constraint(s) and the bounds, by the SQP of
:mod:`.exact` with a primal active set of angles locked at their bounds. The
working set's bounds enter each step as extra equality rows; a step that
would carry a free angle past a bound is cut there (ratio test) and the angle
is locked; once the posture is optimal for its working set, a locked angle
whose multiplier has the wrong sign (the bound pulls instead of pushes) is
released. Iterates stay within the bounds, so the line search needs only the
point constraints in its penalty. At the solution the KKT conditions hold
with the bounds: stationarity, every bound multiplier of the right sign,
every angle within its limits.

Paper method with limits (our extension; the paper has none): the published
update, except that an angle the step would carry past a bound is clamped at
the bound and locked (its variance set to zero) for the remaining steps, the
paper's own rule that a zero-variance angle does not move. It meets the
constraint within the limits where it converges, but is not optimal.

A prediction outside its limits is projected onto them first (the objective
still measures the distance from the prediction itself).
"""

from __future__ import annotations

import numpy as np

from ._linalg import SINGULAR_RCOND, gram_rcond, matvec, rmatvec, solve
from .exact import _ARMIJO, _MAX_BACKTRACK, _merit
from .problem import Problem
from .reach import closest_approach
from .result import NOT_CONVERGED, OK, SINGULAR
from .state import SolverState

#: Slack on the bounds while iterating, radians (the result is clipped exactly).
BOUND_EPS = 1e-12


def project(problem: Problem, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Start of the bounded solvers: the predictions clipped to the limits, shape (N, dof)."""
    return np.clip(problem.theta0, lower, upper)


def _kkt_system(hz, g, fac, act, theta, lower, upper, c, z):
    """Fixed-size KKT system with the bounds in the working set as equality rows."""
    n, rank = z.shape
    m = g.shape[1]
    dof = act.shape[1]
    w = (act != 0).astype(float)
    brows = w[:, :, None] * fac[None]  # (n, dof, rank)
    size = rank + m + dof
    kkt = np.zeros((n, size, size))
    kkt[:, :rank, :rank] = hz
    kkt[:, :rank, rank : rank + m] = np.swapaxes(g, 1, 2)
    kkt[:, rank : rank + m, :rank] = g
    kkt[:, :rank, rank + m :] = np.swapaxes(brows, 1, 2)
    kkt[:, rank + m :, :rank] = brows
    idx = np.arange(dof)
    kkt[:, rank + m + idx, rank + m + idx] = 1.0 - w
    # only the working set's bounds enter (a free angle's bound may be infinite: 0 * inf is NaN)
    rb = np.where(act < 0, lower - theta, np.where(act > 0, upper - theta, 0.0))
    rhs = np.concatenate([-z, -c, rb], axis=1)
    return kkt, rhs, brows


def _constraint_rows(g, brows, act):
    """Stacked active constraint rows and the regularised Gram of the whole row set."""
    a = np.concatenate([g, brows], axis=1)  # (n, m + dof, rank)
    m = g.shape[1]
    gram = a @ np.swapaxes(a, 1, 2)
    idx = np.arange(act.shape[1])
    gram[:, m + idx, m + idx] += (act == 0).astype(float)
    return a, gram


def _working_set_step(hz, g, fac, act, theta, lower, upper, c, z):
    """SQP step with the working set's bounds as equality rows.

    The Hessian is replaced by the identity (Gauss-Newton) where it is not
    convex on the null space of the active rows. Returns ``dz (n, rank)``, the
    point-constraint multipliers ``(n, m)`` and the bound multipliers ``(n, dof)``.
    """
    rank = z.shape[1]
    m = g.shape[1]
    eye = np.eye(rank)
    w = (act != 0).astype(float)
    a, _ = _constraint_rows(g, w[:, :, None] * fac[None], act)
    proj = eye - np.linalg.pinv(a) @ a
    reduced = proj @ hz @ proj + (eye - proj)
    convex = np.linalg.eigvalsh(0.5 * (reduced + np.swapaxes(reduced, 1, 2)))[:, 0] > 1e-8
    hz = np.where(convex[:, None, None], hz, eye)
    kkt, rhs, _ = _kkt_system(hz, g, fac, act, theta, lower, upper, c, z)
    sol = solve(kkt, rhs)
    return sol[:, :rank], sol[:, rank : rank + m], sol[:, rank + m :]


def _initial_working_set(
    problem: Problem, first: np.ndarray, lower: np.ndarray, upper: np.ndarray, rows: np.ndarray
) -> np.ndarray:
    """Start with the angles whose prediction lies beyond a bound locked at it, farthest first.

    The objective pulls such an angle outward, so its bound is active unless the
    constraint needs it inside (the multiplier test then releases it). Far-off
    predictions (degrees taken as radians) otherwise send the SQP's first steps
    far from the target. An angle joins only while the working set's rows stay
    independent, at most ``rank - m`` of them.
    """
    n, dof = problem.n, problem.dof
    act = np.zeros((n, dof), dtype=np.int8)
    pred = problem.theta0[rows]
    side = np.where(pred < lower, -1, np.where(pred > upper, 1, 0)).astype(np.int8)
    outside = np.flatnonzero(np.any(side != 0, axis=1))
    if outside.size == 0:
        return act
    rows, side, pred = rows[outside], side[outside], pred[outside]
    fac = problem.factor
    sd = np.sqrt(np.maximum(np.diag(problem.cov), 1e-300))
    far = np.where(side != 0, np.abs(pred - np.clip(pred, lower, upper)) / sd, -1.0)
    _, jac = problem.evaluate(first[rows], rows)
    g = jac @ fac
    ok = np.all(np.isfinite(g), axis=(1, 2))
    work = np.zeros((rows.size, dof), dtype=np.int8)
    room = fac.shape[1] - problem.n_rows
    count = np.zeros(rows.size, dtype=int)
    for k in np.argsort(-far, axis=1).T:  # each row's farthest angle first
        i = np.arange(rows.size)
        cand = ok & (far[i, k] > 0) & (count < room)
        if not np.any(cand):
            continue
        trial = work[cand].copy()
        trial[np.arange(trial.shape[0]), k[cand]] = side[cand, k[cand]]
        wt = (trial != 0).astype(float)
        _, gram = _constraint_rows(g[cand], wt[:, :, None] * fac[None], trial)
        fine = gram_rcond(gram) >= SINGULAR_RCOND
        idx = np.flatnonzero(cand)[fine]
        work[idx] = trial[fine]
        count[idx] += 1
    act[rows] = work
    return act


def solve_exact_bounded(
    problem: Problem,
    lower: np.ndarray,
    upper: np.ndarray,
    max_iter: int,
    *,
    start: np.ndarray | None = None,
    rows: np.ndarray | None = None,
) -> tuple[SolverState, np.ndarray]:
    """The exact constrained minimiser within joint limits (primal active-set SQP).

    Each iteration takes the SQP step of :mod:`.exact` with the working set's
    angles held at their bounds. A step that would carry a free angle past a
    bound is cut at the bound (ratio test) and that angle joins the working
    set. When the posture is optimal for its working set (every locked angle
    on its bound: a start other than the projected prediction may have one
    inside), the bound multipliers are checked and the most wrong-signed
    angle is released.
    The step releases a lock whose QP multiplier has the wrong sign, unless
    the released step would carry that angle out of its bound (where the
    ratio test would cut it to nothing and lock it again, a cycle).
    Where the linearised constraint and the bounds are incompatible (the row
    stalls), feasibility is restored by the closest approach from there and
    the iteration starts afresh, its penalty weight included.

    Parameters
    ----------
    problem : Problem
    lower, upper : ndarray, shape (dof,)
        Joint limits, radians (infinite entries allowed).
    max_iter : int
    start : ndarray, shape (N, dof), optional
        Starting postures (default: the predictions), projected onto the limits.
    rows : ndarray of int, optional
        Postures to solve (default: all valid ones).

    Returns
    -------
    state : SolverState
    active : ndarray of int8, shape (N, dof)
        Working set at the end: -1 angle at its lower bound, +1 at its upper, 0 free.
    """
    state = SolverState.start(problem, rows)
    solving = state.active.copy()  # (``rows`` is reused below)
    fac = problem.factor
    rank = fac.shape[1]
    m = problem.n_rows
    dof = problem.dof
    white = problem.white
    first = project(problem, lower, upper) if start is None else np.clip(start, lower, upper)
    z = np.nan_to_num((first - problem.theta0) @ white.T)
    act = _initial_working_set(problem, first, lower, upper, np.flatnonzero(solving))
    stall = np.zeros(problem.n, dtype=int)
    restored = np.zeros(problem.n, dtype=int)
    mu = np.zeros(problem.n)
    eye = np.eye(rank)

    def theta_of(zz: np.ndarray, rows: np.ndarray) -> np.ndarray:
        return problem.theta0[rows] + zz @ fac.T

    for it in range(max_iter + 1):
        rows = np.flatnonzero(state.active)
        if rows.size == 0:
            break
        zr, ar = z[rows], act[rows]
        th = theta_of(zr, rows)
        c, jac = problem.evaluate(th, rows)
        g = jac @ fac
        miss = np.linalg.norm(c, axis=1)
        broken = ~np.isfinite(miss) | ~np.all(np.isfinite(g), axis=(1, 2)) | (stall[rows] > 2 * dof + 4)
        state.finish(rows[broken], NOT_CONVERGED)
        # stuck where the linearised constraint and the bounds are incompatible: restore
        # feasibility (closest feasible approach from here), then resume from that posture
        restore = ~broken & (stall[rows] >= 3) & (restored[rows] < 2)
        if np.any(restore):
            rr = rows[restore]
            th_r, _ = closest_approach(problem, rr, lower, upper, start=th[restore])
            z[rr] = (th_r - problem.theta0[rr]) @ white.T
            act[rr] = 0
            stall[rr] = 0
            restored[rr] += 1
            # a fresh start: the penalty is rebuilt from the multipliers there (one grown far off,
            # where the linearisation failed, held every step from the restored posture to ~1e-4)
            mu[rr] = 0.0
            zr[restore], ar[restore] = z[rr], 0
            th[restore] = theta_of(z[rr], rr)
            c[restore], jac_r = problem.evaluate(th[restore], rr)
            g[restore] = jac_r @ fac
            miss[restore] = np.linalg.norm(c[restore], axis=1)
        # the prediction itself (within the limits) meets the constraint: distance 0, the global
        # minimum, whatever the constraint Jacobian (as in the unbounded exact method)
        feasible = ~broken & (miss <= problem.tol[rows]) & ~np.any(zr, axis=1)
        state.finish(rows[feasible], OK)
        keep = ~(broken | feasible)
        rows, zr, ar, th, c, g, miss = (a[keep] for a in (rows, zr, ar, th, c, g, miss))
        w = (ar != 0).astype(float)
        a, gram = _constraint_rows(g, w[:, :, None] * fac[None], ar)
        singular = gram_rcond(gram) < SINGULAR_RCOND
        state.finish(rows[singular], SINGULAR)
        keep = ~singular
        rows, zr, ar, th, c, g, miss, a, gram = (x[keep] for x in (rows, zr, ar, th, c, g, miss, a, gram))
        # optimality for the working set: least-squares multipliers of point rows and locked bounds
        mult = -solve(gram, matvec(a, zr))
        lam, nu = mult[:, :m], mult[:, m:]
        znorm = np.linalg.norm(zr, axis=1)
        stat = np.linalg.norm(zr + rmatvec(a, mult), axis=1)
        # a locked angle off its bound (by more than the rounding of the whitened coordinates): a
        # start other than the projected prediction, whose next step takes the lock onto its bound
        off = np.where(ar < 0, th - lower, np.where(ar > 0, upper - th, 0.0))
        on_bound = np.all(off <= 1e-10 * (1.0 + np.abs(th)), axis=1)
        optimal_w = (miss <= problem.tol[rows]) & (stat <= problem.kkt_tol * znorm) & on_bound
        wrong = np.where(ar < 0, nu, np.where(ar > 0, -nu, -np.inf)) - 1e-9 * znorm[:, None]
        wrong_any = np.max(wrong, axis=1) > 0
        done = optimal_w & ~wrong_any
        state.finish(rows[done], OK)
        if it == max_iter:
            state.finish(rows[~done], NOT_CONVERGED)
            break
        # optimal for the working set but a bound pulls: release it and go on
        rel = np.flatnonzero(optimal_w & wrong_any)
        ar[rel, np.argmax(wrong[rel], axis=1)] = 0
        act[rows] = ar
        go = ~optimal_w
        rows, zr, ar, th, c, g, miss, lam = (x[go] for x in (rows, zr, ar, th, c, g, miss, lam))
        n = rows.size
        if n == 0:
            continue

        # SQP step for the working set, releasing locks whose QP multiplier has the wrong sign
        hz = eye + fac.T @ problem.hessian(th, rows, lam) @ fac
        dz = np.zeros((n, rank))
        lam_new = np.zeros((n, m))
        todo = np.arange(n)
        locked = ar.copy()
        for _ in range(dof + 1):
            dz[todo], lam_new[todo], nu_t = _working_set_step(
                hz[todo], g[todo], fac, ar[todo], th[todo], lower, upper, c[todo], zr[todo]
            )
            wrong_t = np.where(ar[todo] < 0, nu_t, np.where(ar[todo] > 0, -nu_t, -np.inf))
            wrong_t -= 1e-9 * np.linalg.norm(zr[todo], axis=1)[:, None]
            pulls = np.max(wrong_t, axis=1) > 0
            if not np.any(pulls):
                break
            ar[todo[pulls], np.argmax(wrong_t[pulls], axis=1)] = 0
            todo = todo[pulls]
        # away from the working set's optimum a QP multiplier's sign does not say where an angle goes
        # once free: a released angle that the new step carries out of its bound (which the ratio test
        # would cut to nothing and lock again, the next step release again: a cycle) is locked again,
        # and the step recomputed, until no released angle leaves its bound
        released = (locked != 0) & (ar == 0)
        todo = np.flatnonzero(np.any(released, axis=1))
        for _ in range(dof):
            if todo.size == 0:
                break
            move = dz[todo] @ fac.T
            tiny = 1e-12 * np.linalg.norm(move, axis=1, keepdims=True)
            side = locked[todo]
            back = released[todo] & np.where(side < 0, move < -tiny, move > tiny)
            again = np.any(back, axis=1)
            todo, back = todo[again], back[again]
            if todo.size == 0:
                break
            ar[todo] = np.where(back, locked[todo], ar[todo])
            released[todo] &= ~back
            dz[todo], lam_new[todo], _ = _working_set_step(
                hz[todo], g[todo], fac, ar[todo], th[todo], lower, upper, c[todo], zr[todo]
            )
        mu_r = np.maximum(mu[rows], 2.0 * np.linalg.norm(lam_new, axis=1))
        slope = np.einsum("nr,nr->n", zr, dz) - mu_r * miss
        gn = ~np.isfinite(slope) | (slope >= 0)
        if np.any(gn):
            eye_gn = np.broadcast_to(eye, (int(gn.sum()), rank, rank))
            dz[gn], lam_new[gn], _ = _working_set_step(
                eye_gn, g[gn], fac, ar[gn], th[gn], lower, upper, c[gn], zr[gn]
            )
            mu_r[gn] = np.maximum(mu[rows][gn], 2.0 * np.linalg.norm(lam_new[gn], axis=1))
            slope[gn] = np.einsum("nr,nr->n", zr[gn], dz[gn]) - mu_r[gn] * miss[gn]
        mu[rows] = mu_r

        # ratio test: how far the free angles may go before one reaches a bound
        dtheta = dz @ fac.T
        free = ar == 0
        with np.errstate(divide="ignore", invalid="ignore"):
            room = np.where(
                free & (dtheta < -1e-300),
                (lower - th) / dtheta,
                np.where(free & (dtheta > 1e-300), (upper - th) / dtheta, np.inf),
            )
        room = np.clip(np.where(np.isnan(room), np.inf, room), 0.0, None)
        blocking = np.argmin(room, axis=1)
        alpha_max = room[np.arange(n), blocking]
        alpha0 = np.minimum(1.0, alpha_max)

        # backtracking line search on the exact penalty of the point constraints
        phi0 = _merit(zr, c, mu_r)
        slack = 1e-14 * (1.0 + np.abs(phi0))
        alpha = alpha0.copy()
        z_new = zr + alpha[:, None] * dz
        pending = np.isfinite(slope) & (slope < 0) & (alpha0 > 0)
        for trial in range(_MAX_BACKTRACK):
            p = np.flatnonzero(pending)
            if p.size == 0:
                break
            zt = zr[p] + alpha[p, None] * dz[p]
            ct, _ = problem.evaluate(theta_of(zt, rows[p]), rows[p])
            ok = _merit(zt, ct, mu_r[p]) <= phi0[p] + _ARMIJO * alpha[p] * slope[p] + slack[p]
            z_new[p[ok]] = zt[ok]
            if trial == 0 and np.any(~ok & (alpha0[p] == 1.0)):
                q = p[~ok & (alpha0[p] == 1.0)]
                gq = g[q]
                cq = ct[~ok & (alpha0[p] == 1.0)]
                corr = -rmatvec(gq, solve(gq @ np.swapaxes(gq, 1, 2), cq))
                corr_t = corr @ fac.T
                corr_t[ar[q] != 0] = 0.0  # the correction must not move locked angles
                zs = zr[q] + dz[q] + corr_t @ white.T
                ths = theta_of(zs, rows[q])
                within = np.all((ths >= lower - BOUND_EPS) & (ths <= upper + BOUND_EPS), axis=1)
                cs, _ = problem.evaluate(ths, rows[q])
                ok_soc = within & (_merit(zs, cs, mu_r[q]) <= phi0[q] + _ARMIJO * slope[q] + slack[q])
                z_new[q[ok_soc]] = zs[ok_soc]
                sub = np.flatnonzero(~ok & (alpha0[p] == 1.0))
                ok[sub[ok_soc]] = True
            pending[p[ok]] = False
            alpha[p[~ok]] *= 0.5
        left = np.flatnonzero(pending)
        z_new[left] = zr[left] + alpha[left, None] * dz[left]
        # a step cut at a bound locks the blocking angle there, unless that would leave the
        # working set with dependent rows
        cut = np.flatnonzero((alpha_max < 1.0) & (alpha >= alpha_max))
        if cut.size:
            k = blocking[cut]
            trial_set = ar[cut].copy()
            trial_set[np.arange(cut.size), k] = np.where(dtheta[cut, k] < 0, -1, 1)
            wt = (trial_set != 0).astype(float)
            independent = gram_rcond(_constraint_rows(g[cut], wt[:, :, None] * fac[None], trial_set)[1])
            ar[cut[independent >= SINGULAR_RCOND]] = trial_set[independent >= SINGULAR_RCOND]
        moved = alpha * np.linalg.norm(dz, axis=1) > 1e-10 * np.linalg.norm(zr, axis=1)
        stall[rows] = np.where(moved, 0, stall[rows] + 1)
        # snap locked angles exactly onto their bounds
        th_new = theta_of(z_new, rows)
        bound = np.where(ar < 0, lower, upper)
        th_new = np.clip(np.where(ar != 0, bound, th_new), lower, upper)
        z[rows] = (th_new - problem.theta0[rows]) @ white.T
        act[rows] = ar
        state.iterations[rows] += 1

    valid = solving
    state.theta[valid] = np.clip(problem.theta0[valid] + z[valid] @ fac.T, lower, upper)
    return state, act
