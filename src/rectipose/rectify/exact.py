"""The exact method: the true constrained minimiser of the Mahalanobis distance.

In whitened coordinates ``theta = theta~ + L z`` (``L L^T = Sigma``; angles
with zero variance have no ``z`` and never move) the problem is::

    minimise 0.5 |z|^2   subject to   c(z) = f(theta~ + L z) - x_e = 0

We solve its KKT conditions ``z + G^T lam = 0``, ``c = 0`` (``G = J L``) by
sequential quadratic programming: a Newton step on the KKT system with the
exact Hessian of the Lagrangian ``I + L^T (sum_i lam_i d2 c_i) L`` (analytic for
linkages), replaced by the Gauss-Newton Hessian ``I`` where it is not positive
definite on the constraint's null space or the step is not a descent
direction. Steps are globalised with a backtracking line search on the exact
penalty ``0.5 |z|^2 + mu |c|`` with a second-order correction against the
Maratos effect. The Gauss-Newton step is the update in ../shared/PAPER.md's
notes: its fixed point is the exact optimum, not the paper's iterate.

The problem is not convex: the result is the optimum of the basin the
iteration reaches from the prediction, a strict local minimum (KKT with a
positive reduced Hessian). From predictions a few degrees off and away from a
kinematic singularity this is the optimum SLSQP finds too (tested); from a
prediction near a singularity, where the min-norm step is huge, any local
method (the paper's iteration included) may end in another basin.

A posture has converged when ``|c| <= tol`` and the stationarity residual
``|z + G^T lam|`` (with the least-squares multiplier) is at most ``kkt_tol``
times ``|z|``; both are invariant to the scale of ``Sigma``.
"""

from __future__ import annotations

import numpy as np

from ._linalg import SINGULAR_RCOND, gram_rcond, matvec, rmatvec, solve
from .paper import STALL_FAR, STALL_ITER
from .problem import Problem
from .reach import closest_approach
from .result import NOT_CONVERGED, OK, SINGULAR
from .state import SolverState

_ARMIJO = 1e-4
_MAX_BACKTRACK = 40
#: A row farther than ``STALL_FAR`` times the out-of-reach tolerance whose miss has not fallen by 1%
#: below its best for ``STALL_ITER`` iterations gets its reach checked (once).
_CHECK_FACTOR = 0.99


def _merit(z: np.ndarray, c: np.ndarray, mu: np.ndarray) -> np.ndarray:
    return 0.5 * np.einsum("nr,nr->n", z, z) + mu * np.linalg.norm(c, axis=1)


def solve_exact(
    problem: Problem, max_iter: int, *, start: np.ndarray | None = None, rows: np.ndarray | None = None
) -> SolverState:
    """Solve every valid posture of ``problem`` to its KKT point.

    Parameters
    ----------
    problem : Problem
    max_iter : int
        Maximum number of SQP iterations.
    start : ndarray, shape (N, dof), optional
        Starting postures (default: the predictions); the objective is still
        the distance from the predictions.
    rows : ndarray of int, optional
        Postures to solve (default: all valid ones).

    Returns
    -------
    state : SolverState
    """
    state = SolverState.start(problem, rows)
    solving = state.active.copy()  # (``rows`` is reused below)
    fac = problem.factor
    rank = fac.shape[1]
    m = problem.n_rows
    z = np.zeros((problem.n, rank))
    if start is not None:
        z = np.nan_to_num((start - problem.theta0) @ problem.white.T)
    mu = np.zeros(problem.n)
    eye = np.eye(rank)
    best = np.full(problem.n, np.inf)
    since = np.zeros(problem.n, dtype=int)
    checked = np.zeros(problem.n, dtype=bool)

    def theta_of(zz: np.ndarray, rows: np.ndarray) -> np.ndarray:
        return problem.theta0[rows] + zz @ fac.T

    parked = np.zeros(problem.n, dtype=bool)  # stalled far from the target, awaiting the check
    while True:
        rows = np.flatnonzero(state.active)
        if rows.size == 0:
            # the reach check of every parked row at once (all other rows have stopped): out of
            # reach stops it, otherwise it resumes exactly where it was (rows are independent)
            q = np.flatnonzero(parked)
            if q.size == 0:
                break
            parked[q] = False
            checked[q] = True
            _, approach = closest_approach(problem, q, start=theta_of(z[q], q))
            out = approach > problem.reach_tol[q]
            state.finish(q[out], NOT_CONVERGED)
            state.active[q[~out]] = True
            continue
        zr = z[rows]
        th = theta_of(zr, rows)
        c, jac = problem.evaluate(th, rows)
        g = jac @ fac
        gram = g @ np.swapaxes(g, 1, 2)
        miss = np.linalg.norm(c, axis=1)
        broken = ~np.isfinite(miss) | ~np.all(np.isfinite(g), axis=(1, 2))
        state.finish(rows[broken], NOT_CONVERGED)
        # the prediction itself meets the constraint: distance 0, the global minimum, whatever the
        # constraint Jacobian (a target on a point no coordinate moves makes it singular)
        feasible = ~broken & (miss <= problem.tol[rows]) & ~np.any(zr, axis=1)
        state.finish(rows[feasible], OK)
        singular = ~(broken | feasible) & (
            gram_rcond(np.where(broken[:, None, None], 1.0, gram)) < SINGULAR_RCOND
        )
        state.finish(rows[singular], SINGULAR)
        keep = ~(broken | feasible | singular)
        rows, zr, th, c, g, gram, miss = (a[keep] for a in (rows, zr, th, c, g, gram, miss))
        lam = -solve(gram, matvec(g, zr))
        stat = np.linalg.norm(zr + rmatvec(g, lam), axis=1)
        done = (miss <= problem.tol[rows]) & (stat <= problem.kkt_tol * np.linalg.norm(zr, axis=1))
        state.finish(rows[done], OK)
        # (no stall rule by the miss alone, unlike the paper iteration: the SQP trades the miss
        # against the distance, so its miss may rise for many iterations on the way to the optimum;
        # seen: a tree whose exact optimum takes 39 iterations was stopped at 37, far from it. Rows
        # out of reach beyond every path length skip this solver: problem.out_of_reach.) A row
        # whose miss stalls far from the target is checked once: where the closest approach from
        # its iterate (a descent method on the miss) ends out of reach, the row stops; otherwise
        # it runs on unchanged (the check moves nothing). The checks wait until the other rows
        # have stopped, so that they run batched.
        new_low = miss < _CHECK_FACTOR * best[rows]
        best[rows] = np.where(new_low, miss, best[rows])
        since[rows] = np.where(new_low, 0, since[rows] + 1)
        far = miss > STALL_FAR * problem.reach_tol[rows]
        last = state.iterations[rows] >= max_iter  # (each row counts its own iterations)
        state.finish(rows[~done & last], NOT_CONVERGED)
        check = ~done & ~last & (since[rows] >= STALL_ITER) & far & ~checked[rows]
        parked[rows[check]] = True
        state.active[rows[check]] = False
        go = ~done & ~last & ~check
        rows, zr, th, c, g, gram, miss, lam = (a[go] for a in (rows, zr, th, c, g, gram, miss, lam))
        n = rows.size
        if n == 0:
            continue

        # Newton step on the KKT system with the exact Hessian of the Lagrangian
        hz = eye + fac.T @ problem.hessian(th, rows, lam) @ fac
        if rank > m:
            vt = np.linalg.svd(g, full_matrices=True)[2]
            null = vt[:, m:, :]
            reduced = null @ hz @ np.swapaxes(null, 1, 2)
            convex = np.linalg.eigvalsh(reduced)[:, 0] > 1e-8
            hz[~convex] = eye
        kkt = np.zeros((n, rank + m, rank + m))
        kkt[:, :rank, :rank] = hz
        kkt[:, :rank, rank:] = np.swapaxes(g, 1, 2)
        kkt[:, rank:, :rank] = g
        sol = solve(kkt, np.concatenate([-zr, -c], axis=1))
        dz, lam_new = sol[:, :rank], sol[:, rank:]

        # fall back to the Gauss-Newton step where Newton's is no descent direction
        mu_r = np.maximum(mu[rows], 2.0 * np.linalg.norm(lam_new, axis=1))
        slope = np.einsum("nr,nr->n", zr, dz) - mu_r * miss
        gn = ~np.isfinite(slope) | (slope >= 0)
        if np.any(gn):
            lam_gn = solve(gram[gn], c[gn] - matvec(g[gn], zr[gn]))
            dz[gn] = -zr[gn] - rmatvec(g[gn], lam_gn)
            lam_new[gn] = lam_gn
            mu_r[gn] = np.maximum(mu[rows][gn], 2.0 * np.linalg.norm(lam_gn, axis=1))
            slope[gn] = np.einsum("nr,nr->n", zr[gn], dz[gn]) - mu_r[gn] * miss[gn]
        mu[rows] = mu_r

        # backtracking line search on the exact penalty, with a second-order correction
        phi0 = _merit(zr, c, mu_r)
        slack = 1e-14 * (1.0 + np.abs(phi0))
        alpha = np.ones(n)
        z_new = zr + dz
        pending = np.ones(n, dtype=bool)
        for trial in range(_MAX_BACKTRACK):
            p = np.flatnonzero(pending)
            if p.size == 0:
                break
            zt = zr[p] + alpha[p, None] * dz[p]
            ct, _ = problem.evaluate(theta_of(zt, rows[p]), rows[p])
            ok = _merit(zt, ct, mu_r[p]) <= phi0[p] + _ARMIJO * alpha[p] * slope[p] + slack[p]
            z_new[p[ok]] = zt[ok]
            if trial == 0 and np.any(~ok):
                q = p[~ok]
                corr = -rmatvec(g[q], solve(gram[q], ct[~ok]))
                zs = zr[q] + dz[q] + corr
                cs, _ = problem.evaluate(theta_of(zs, rows[q]), rows[q])
                ok_soc = _merit(zs, cs, mu_r[q]) <= phi0[q] + _ARMIJO * slope[q] + slack[q]
                z_new[q[ok_soc]] = zs[ok_soc]
                ok[~ok] = ok_soc
            pending[p[ok]] = False
            alpha[p[~ok]] *= 0.5
        stuck = np.flatnonzero(pending)
        z_new[stuck] = zr[stuck] + alpha[stuck, None] * dz[stuck]
        z[rows] = z_new
        state.iterations[rows] += 1

    valid = solving
    state.theta[valid] = problem.theta0[valid] + z[valid] @ fac.T
    return state
