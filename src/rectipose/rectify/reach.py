"""Closest approach to the target for postures the solvers could not finish.

Minimises the miss ``0.5 |c(theta)|^2`` over all rows of a batch at once (no
Python loop per posture) by a damped Newton method with the exact Hessian, in
the covariance's whitened coordinates ``theta = theta_k + L dz`` (so that
locked, zero-variance angles stay locked)::

    H = G^T G + L^T (sum_i c_i d2 c_i) L = V diag(lam) V^T,    G = J L,    g = G^T c
    dz = -V diag(1 / (|lam| + mu max|lam|)) V^T g

"saddle-free": a negative eigenvalue counts by its size, so the step never
heads uphill; ``mu`` follows Nielsen's update (1999). The exact Hessian
matters twice. Away from the target (out of reach) the residual is large and
Gauss-Newton converges only linearly, slowly near the kinematic singularity
where such targets are closest. And at a singular posture (arm straight or
folded) the gradient ``g`` vanishes although the target may be reachable: a
saddle of the miss, where any gradient method stalls and wrongly reports
"out of reach". There ``H`` has a negative eigenvalue, and the step follows
its eigenvector (both signs are tried) out of the saddle.

With slides (coordinates in the length unit) the whitened coordinates can be
scaled very unlike each other (a slide of unit variance moves a point by one
unit, an angle by its lever arm, a thousand times more in mm): there the
Newton system is Jacobi-scaled by the square roots of ``diag(G^T G)`` before
its eigendecomposition (the same model, another metric for the damping), and
the step cap counts the angles only. Without that, the damping relative to
the largest eigenvalue froze a floating pelvis's slides and the step cap held
them to pi mm a step: a whole-body target 3 m away ended its 200 iterations
at a miss of 1052 mm, against the 534.53 mm that the closest approach (and
scipy's BFGS) finds now. Linkages without slides take exactly the former path.

Within joint limits the method is projected: an angle at a bound that the
gradient pushes outward (by more than rounding) is held there, its row of
``L`` zeroed for that step, and the step is clipped to the bounds; before a
row stops with angles held, one step with them free. Within limits the miss
can have several local minima: the result is the one this path reaches.
:func:`closest_approach_within_limits` therefore runs it from several starts
(the box's centre, the closest approach without the limits clipped to them,
and points drawn within the box) before a target is declared out of reach
within the limits: from a folded planar arm at its elbow limit, the hand at
the shoulder, the miss grows whichever way the arm moves within the limits,
though the target is reachable.
Used to give an honest residual for targets out of reach (or out of reach
within the limits), and a posture on the target where an iteration broke
down.
"""

from __future__ import annotations

import numpy as np

from .problem import Problem

#: Slack on the bounds, radians.
BOUND_EPS = 1e-12
#: Relative damping at the start, its floor, and its ceiling (no step decreases the miss).
_MU_START, _MU_MIN, _MU_MAX = 1e-3, 1e-15, 1e10
#: Relative size of a negative eigenvalue that counts as negative curvature.
_NEGATIVE = 1e-10
#: Longest step out of a saddle, whitened units (about a radian for the most uncertain angle).
_MAX_ESCAPE = 1.0
#: Longest step, whitened units (with slides: the norm of the step of the angles, radians).
_MAX_STEP = np.pi
#: Relative gain of the miss at rounding level: a failed step that promised no more stops the row.
_ROUNDING = 1e-15


def closest_approach(
    problem: Problem,
    rows: np.ndarray,
    lower: np.ndarray | None = None,
    upper: np.ndarray | None = None,
    *,
    start: np.ndarray | None = None,
    max_iter: int = 200,
) -> tuple[np.ndarray, np.ndarray]:
    """Minimise the target miss, within ``lower <= theta <= upper`` if given.

    Parameters
    ----------
    problem : Problem
    rows : ndarray of int, shape (n,)
        Postures to work on (all valid).
    lower, upper : ndarray, shape (dof,), optional
        Joint limits, radians (default: none; infinite entries allowed).
    start : ndarray, shape (n, dof), optional
        Starting postures (default: the predictions), projected onto the limits.
    max_iter : int, default 200
        Iteration limit.

    Returns
    -------
    theta : ndarray, shape (n, dof)
        Closest approach found (a local minimum of the miss, or a posture
        within ``tol`` of the target).
    miss : ndarray, shape (n,)
        Its distance from the target.
    """
    lower = np.full(problem.dof, -np.inf) if lower is None else lower
    upper = np.full(problem.dof, np.inf) if upper is None else upper
    cov, fac = problem.cov, problem.factor
    rows = np.asarray(rows)
    n = rows.size
    theta = np.clip(problem.theta0[rows] if start is None else start, lower, upper)
    # with a one-pass evaluation, the second derivatives of each accepted trial come with it
    one_pass = problem.evaluate_second
    if one_pass is None:
        c, jac = problem.evaluate(theta, rows)
    else:
        c, jac, second_all = one_pass(theta, rows)
    f = 0.5 * np.einsum("nm,nm->n", c, c)
    goal = 0.5 * problem.tol[rows] ** 2
    mu = np.full(n, _MU_START)
    release = np.zeros(n, dtype=bool)
    freed = np.zeros(n, dtype=bool)  # the step with the held angles free gained nothing here
    active = np.isfinite(f) & (f > goal) & np.all(np.isfinite(jac), axis=(1, 2))
    slides = problem.slides if problem.slides is not None and problem.slides.any() else None
    for _ in range(max_iter):
        a = np.flatnonzero(active)
        if a.size == 0:
            break
        ja, ca, ta = jac[a], c[a], theta[a]
        grad = np.einsum("nmd,nm->nd", ja, ca)  # d f / d theta
        descent = -grad @ cov
        # held: at a bound that the gradient pushes outward, by more than rounding (at a saddle
        # such as a straight elbow at its limit the gradient is zero and the angle must stay free)
        noise = 1e-10 * np.linalg.norm(ja, axis=(1, 2)) * np.linalg.norm(ca, axis=1)
        held = ((ta <= lower + BOUND_EPS) & (descent < -noise[:, None])) | (
            (ta >= upper - BOUND_EPS) & (descent > noise[:, None])
        )
        held &= ~release[a, None]
        lf = (~held)[:, :, None] * fac[None]  # (n, dof, rank)
        g_mat = ja @ lf
        g = np.einsum("nmr,nm->nr", g_mat, ca)
        second = problem.hessian(ta, rows[a], ca) if one_pass is None else second_all[a]
        h = np.swapaxes(g_mat, 1, 2) @ g_mat + np.swapaxes(lf, 1, 2) @ second @ lf
        h = 0.5 * (h + np.swapaxes(h, 1, 2))
        if not np.all(np.isfinite(h)):
            bad = ~np.all(np.isfinite(h), axis=(1, 2))
            h[bad] = np.swapaxes(g_mat[bad], 1, 2) @ g_mat[bad]  # Gauss-Newton where S is not finite
        if slides is None:
            lam, vec = np.linalg.eigh(h)
            back = vec  # eigenbasis coefficients -> step dz
        else:
            # with slides, in the length unit, the whitened coordinates may be scaled very unlike
            # the angles (a unit-variance slide moves a point by 1 mm, an angle by its lever arm):
            # Jacobi-scaled (by the square roots of diag G^T G), so that the damping, relative
            # to the largest eigenvalue, does not freeze the slides
            d = np.sqrt(np.einsum("nmr,nmr->nr", g_mat, g_mat))
            d = np.maximum(d, 1e-8 * np.maximum(d.max(axis=1, keepdims=True), 1e-300))
            lam, vec = np.linalg.eigh(h / (d[:, :, None] * d[:, None, :]))
            g = g / d
            back = vec / d[:, :, None]
        top = np.maximum(np.abs(lam).max(axis=1), 1e-300)
        low = lam[:, 0]
        # saddle-free Newton: each eigenvalue by its size (a negative one would send the step
        # uphill), damped by mu relative to the largest
        damp = mu[a] * top
        gv = np.einsum("nrk,nr->nk", vec, g)
        coef = -gv / (np.abs(lam) + damp[:, None])
        # negative curvature where the gradient does not move along it (a saddle such as the
        # straight or folded arm): step along the eigenvector, as far as the model predicts
        # the miss vanishes, shortened as the damping grows; both signs are tried
        curved = low < -_NEGATIVE * top
        neg = np.maximum(-low, 0.0)
        reach = np.sqrt(2.0 * f[a] * neg) / np.maximum(neg + mu[a] * top, 1e-300)  # sqrt(2f/|lam|), damped
        if slides is None:
            reach = np.minimum(reach, _MAX_ESCAPE)
        else:  # (the longest escape in whitened units, as without the scaling)
            reach = np.minimum(reach, _MAX_ESCAPE / np.maximum(np.linalg.norm(back[:, :, 0], axis=1), 1e-300))
        # (elsewhere the saddle-free step already moves away from the saddle, faster)
        flat = np.abs(gv[:, 0]) <= 1e-8 * np.sqrt(top) * np.sqrt(2.0 * f[a])
        saddle = curved & flat & (np.abs(coef[:, 0]) < reach)
        sign = np.where(gv[:, 0] > 0, -1.0, 1.0)
        coef[saddle, 0] = sign[saddle] * reach[saddle]
        # a step of several radians: shorten it. With slides only the angles count (a slide in the
        # length unit may move far in one step: a floating pelvis walking towards a far target)
        if slides is None:
            size = np.linalg.norm(coef, axis=1)
        else:
            step = np.einsum("ndr,nr->nd", lf[:, ~slides], np.einsum("nrk,nk->nr", back, coef))
            size = np.linalg.norm(step, axis=1)
        long = size > _MAX_STEP
        coef[long] *= (_MAX_STEP / size[long])[:, None]
        dz = np.einsum("nrk,nk->nr", back, coef)
        predicted = -(np.einsum("nk,nk->n", gv, coef) + 0.5 * np.einsum("nk,nk->n", lam, coef**2))
        tt = np.clip(ta + np.einsum("ndr,nr->nd", lf, dz), lower, upper)
        if one_pass is None:
            ct, jt = problem.evaluate(tt, rows[a])
        else:
            ct, jt, st = one_pass(tt, rows[a])
        ft = 0.5 * np.einsum("nm,nm->n", ct, ct)
        two = np.flatnonzero(saddle)
        if two.size:  # the other sign too (at a bound one of them may be clipped away)
            flip = coef[two].copy()
            flip[:, 0] *= -1.0
            d2 = np.einsum("nrk,nk->nr", back[two], flip)
            t2 = np.clip(ta[two] + np.einsum("ndr,nr->nd", lf[two], d2), lower, upper)
            if one_pass is None:
                c2, j2 = problem.evaluate(t2, rows[a[two]])
            else:
                c2, j2, s2 = one_pass(t2, rows[a[two]])
            f2 = 0.5 * np.einsum("nm,nm->n", c2, c2)
            swap = np.isfinite(f2) & ~(f2 >= ft[two])
            s = two[swap]
            tt[s], ct[s], jt[s], ft[s] = t2[swap], c2[swap], j2[swap], f2[swap]
            if one_pass is not None:
                st[s] = s2[swap]
        better = np.isfinite(ft) & (ft < f[a]) & np.all(np.isfinite(jt), axis=(1, 2))
        b = a[better]
        actual = f[b] - ft[better]
        gain = actual / np.maximum(f[b], 1e-300)
        # a free step that gained no more than rounding: the hold stands until the row moves on
        gained = np.zeros(a.size, dtype=bool)
        gained[better] = gain >= _ROUNDING
        freed[a[gained]] = False
        freed[a[release[a] & ~gained]] = True
        theta[b], c[b], f[b], jac[b] = tt[better], ct[better], ft[better], jt[better]
        if one_pass is not None:
            second_all[b] = st[better]
        # damping update of Nielsen (1999): down by up to 3x as the gain matches the model's
        rho = actual / np.maximum(predicted[better], 1e-300)
        shrink = np.maximum(1.0 / 3.0, 1.0 - (2.0 * np.minimum(rho, 1.0) - 1.0) ** 3)
        mu[b] = np.maximum(mu[b] * shrink, _MU_MIN)
        mu[a[~better]] *= 4.0
        # stop where the miss is met, no step decreases it, or Newton's gain is at rounding level
        # at a posture without negative curvature (a local minimum of the miss)
        done = np.zeros(n, dtype=bool)
        done[b[(gain < _ROUNDING) & ~curved[better]]] = True
        done[a[mu[a] > _MU_MAX]] = True
        tiny = np.linalg.norm(tt - ta, axis=1) <= 1e-14 * (1.0 + np.linalg.norm(ta, axis=1))
        # or a step failed whose model gain was at rounding level (more damping only shrinks it)
        tiny |= predicted <= _ROUNDING * f[a]
        done[a[~better & tiny & ~curved]] = True
        # before stopping with angles held at a bound, one step with them free: a hold by the
        # first-order term can hide the negative curvature of a saddle at that bound (once per
        # posture: a free step that gains nothing is not tried again until the row moves on)
        was_held = np.zeros(n, dtype=bool)
        was_held[a] = np.any(held, axis=1)
        retry = done & was_held & ~freed
        done &= ~retry
        mu[retry] = np.maximum(mu[retry], _MU_START)
        release[:] = retry
        active &= ~done & (f > goal)
    return theta, np.sqrt(2.0 * f)


#: Starts drawn within the limits by :func:`closest_approach_within_limits` (beside the box's
#: centre and the closest approach without the limits, clipped to them).
N_DRAWN_STARTS = 6


def limit_starts(
    problem: Problem, rows: np.ndarray, lower: np.ndarray, upper: np.ndarray, n_drawn: int = N_DRAWN_STARTS
) -> np.ndarray:
    """Starts within the limits for the closest approach: the box's centre and drawn points.

    Where both bounds of a coordinate are finite the centre is their midpoint
    and the drawn points are uniform between them; where a side is infinite
    the centre is the prediction clipped to the finite side, and an angle is
    drawn within pi of it (a slide, in the length unit, stays at the centre).
    Coordinates of zero variance keep their predicted value (the solvers never
    move them), projected onto the limits. The points are drawn from a fixed
    seed: the same rows give the same starts.

    Parameters
    ----------
    problem : Problem
    rows : ndarray of int, shape (n,)
    lower, upper : ndarray, shape (dof,)
        Joint limits (infinite entries allowed).
    n_drawn : int, default N_DRAWN_STARTS
        Drawn points per row.

    Returns
    -------
    starts : ndarray, shape (1 + n_drawn, n, dof)
        The centre first, within the limits.
    """
    pred = problem.theta0[rows]
    both = np.isfinite(lower) & np.isfinite(upper)
    centre = np.where(both, 0.5 * (np.where(both, lower, 0.0) + np.where(both, upper, 0.0)), pred)
    centre = np.clip(centre, lower, upper)
    span = np.full(problem.dof, np.pi)
    if problem.slides is not None:
        span[problem.slides] = 0.0
    lo = np.where(np.isfinite(lower), lower, centre - span)
    hi = np.where(np.isfinite(upper), upper, centre + span)
    rng = np.random.default_rng(0)
    drawn = lo + rng.random((n_drawn,) + centre.shape) * (hi - lo)
    starts = np.concatenate([centre[None], drawn])
    fac = problem.factor
    if fac.shape[1] < problem.dof:  # only the covariance's range moves: keep the rest at the prediction
        proj = fac @ problem.white
        starts = pred + (starts - pred) @ proj.T
    return np.clip(starts, lower, upper)


def closest_approach_within_limits(
    problem: Problem,
    rows: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    *,
    max_iter: int = 200,
    n_drawn: int = N_DRAWN_STARTS,
) -> tuple[np.ndarray, np.ndarray]:
    """The best closest approach within the limits from several starts.

    For rows about to be declared out of reach within the limits (the miss
    within limits has local minima besides the global one): the closest
    approach from the closest approach without the limits, clipped to them,
    from the box's centre and from ``n_drawn`` points drawn within it
    (:func:`limit_starts`), all rows and starts of a stage in one batch: the
    drawn points only for rows that the centre and the approach without
    limits leave out of reach. A row out of reach within the limits costs
    ``n_drawn + 3`` closest approaches (motions, whose stacked problems make
    each approach dear, feel it most); rows so flagged are few.

    Parameters
    ----------
    problem : Problem
    rows : ndarray of int, shape (n,)
    lower, upper : ndarray, shape (dof,)
    max_iter : int, default 200
        Iteration limit of each closest approach.
    n_drawn : int, default N_DRAWN_STARTS

    Returns
    -------
    theta : ndarray, shape (n, dof)
        The closest of the approaches, within the limits.
    miss : ndarray, shape (n,)
        Its distance from the target.
    """
    rows = np.asarray(rows)
    n = rows.size
    free, _ = closest_approach(problem, rows, max_iter=max_iter)
    drawn = limit_starts(problem, rows, lower, upper, n_drawn)
    # the centre and the approach without limits first; the drawn points only for rows still missing
    stages = [np.stack([np.clip(free, lower, upper), drawn[0]]), drawn[1:]]
    theta = np.clip(free, lower, upper)
    miss = np.full(n, np.inf)
    todo = np.arange(n)
    for starts in stages:
        if todo.size == 0 or starts.shape[0] == 0:
            break
        k, m = starts.shape[0], todo.size
        th, ms = closest_approach(
            problem,
            np.tile(rows[todo], k),
            lower,
            upper,
            start=starts[:, todo].reshape(k * m, -1),
            max_iter=max_iter,
        )
        ms = np.where(np.isfinite(ms), ms, np.inf).reshape(k, m)
        best = np.argmin(ms, axis=0)
        closest = ms[best, np.arange(m)]
        better = closest < miss[todo]
        theta[todo[better]] = th.reshape(k, m, -1)[best[better], np.flatnonzero(better)]
        miss[todo[better]] = closest[better]
        todo = todo[miss[todo] > problem.reach_tol[rows[todo]]]
    return theta, miss
