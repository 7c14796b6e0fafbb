"""The exact kernel's sparse Newton step: an elimination plan for the augmented Hessian.

On a tree, the Hessian of the Lagrangian couples two coordinates only where
some constrained point is moved by both (two arms never meet), and so does the
constraint Jacobian's ``G^T G``. The augmented Hessian ``K = HZ + rho G^T G``
(``HZ = I + L^T H L`` in the whitened coordinates) has that pattern, and on a
tree eliminating leaves first fills nothing in: every root-to-target path is a
clique, and a coordinate's uneliminated neighbours are its ancestors. Its
Cholesky factor costs a fraction of the dense null-space step's flops, and
it decides convexity too (Finsler): ``Z^T K Z`` is the reduced Hessian for any
orthonormal null-space basis ``Z`` of ``G``, so a factor of ``K - s I`` proves
the reduced Hessian's eigenvalues above ``s``.

This module works out, once per linkage and set of targets, the order of
elimination (minimum degree, which finds the leaves-first order on trees), the
factor's pattern, and the lists of operations the kernel
(``_kernels._augmented_step``) runs: the factor's entries and the products
that update them, the constraint rows that feed ``G^T G`` at each entry, the
columns that a triangular solve with each row of ``G`` reaches, the
entries that two such solves share, and the columns two rows of ``G`` share
(for ``G G^T``). It is written in NumPy and sets (no Numba:
it runs once per linkage, in microseconds to milliseconds) and packed into one
``int64`` array, so the kernel has one signature for every linkage.

Layout of the packed plan (``plan``): a header of ``HEADER`` integers, then
the arrays it names. ``header[0:3]``: ``rank``, ``m`` (constraint rows),
``nnz`` (entries of the factor's lower triangle); ``header[3 + 2 k]`` and
``header[4 + 2 k]``: offset and length of array ``k`` of ``ARRAYS``.
"""

from __future__ import annotations

import numpy as np

#: the packed arrays, in order (see :func:`elimination_plan`)
ARRAYS = (
    "perm",  # (rank,) the whitened coordinate eliminated p-th
    "col_ptr",  # (rank + 1,) entries of column p: col_ptr[p] (its diagonal) .. col_ptr[p + 1] - 1
    "ent_row",  # (nnz,) the row (elimination order) of entry e
    "ent_src",  # (nnz,) perm[i] * rank + perm[j]: entry e's place in the dense HZ
    "upd_ptr",  # (nnz + 1,) the products updating entry e: upd_ptr[e] .. upd_ptr[e + 1] - 1
    "upd_a",  # L[e] -= L[upd_a] * L[upd_b] (k < j with (i, k) and (j, k) in the pattern)
    "upd_b",
    "gg_ptr",  # (nnz + 1,) the constraint rows with nonzeros at both coordinates of entry e
    "gg_row",
    "reach_ptr",  # (m + 1,) the columns a solve L x = P g_q reaches, ascending
    "reach_col",
    "pair_ptr",  # (m (m + 1) / 2 + 1,) the rows two solves share, for pair (q1 >= q2) in order
    "pair_idx",
    "gram_ptr",  # (m (m + 1) / 2 + 1,) the columns of G two rows share, for pair (q1 >= q2) in order
    "gram_col",
)
HEADER = 3 + 2 * len(ARRAYS)


def minimum_degree(adjacency: list[set[int]]) -> tuple[list[int], list[list[int]]]:
    """Greedy minimum-degree order of a symmetric pattern, and the filled columns.

    Parameters
    ----------
    adjacency : list of set of int
        ``adjacency[v]``: the other vertices ``v`` is coupled to (no ``v`` itself).

    Returns
    -------
    order : list of int
        Vertices in the order of elimination (ties: the lowest index first).
    columns : list of list of int
        ``columns[p]``: the vertices still uneliminated that were coupled to the
        ``p``-th eliminated one at its elimination, fill included (the pattern
        of the factor's column ``p`` below its diagonal).
    """
    adj = [set(a) for a in adjacency]
    left = set(range(len(adj)))
    order, columns = [], []
    while left:
        v = min(left, key=lambda u: (len(adj[u]), u))
        nbrs = adj[v]
        for u in nbrs:
            adj[u] |= nbrs
            adj[u].discard(u)
            adj[u].discard(v)
        order.append(v)
        columns.append(sorted(nbrs))
        left.discard(v)
    return order, columns


def elimination_plan(hz_pattern: np.ndarray, g_pattern: np.ndarray) -> np.ndarray:
    """The packed plan of the augmented Hessian's sparse Cholesky factor and solves.

    Parameters
    ----------
    hz_pattern : ndarray of bool, shape (rank, rank)
        Where ``HZ`` may be nonzero (symmetric; the diagonal is always kept).
    g_pattern : ndarray of bool, shape (m, rank)
        Where the whitened constraint Jacobian ``G`` may be nonzero.

    Returns
    -------
    plan : ndarray of int64, shape (HEADER + ...,)
        See the module docstring.
    """
    hz_pattern = np.asarray(hz_pattern, dtype=bool)
    g_pattern = np.asarray(g_pattern, dtype=bool)
    rank = hz_pattern.shape[0]
    m = g_pattern.shape[0]
    gg = (g_pattern.T.astype(np.int64) @ g_pattern.astype(np.int64)) > 0
    coupled = hz_pattern | hz_pattern.T | gg
    adjacency = [set(np.flatnonzero(coupled[v]).tolist()) - {v} for v in range(rank)]
    order, columns = minimum_degree(adjacency)
    where = np.empty(rank, dtype=np.int64)
    where[order] = np.arange(rank)
    # the factor's entries, column by column: the diagonal, then the rows below it ascending
    col_ptr = [0]
    ent_row: list[int] = []
    index: dict[tuple[int, int], int] = {}
    below: list[list[int]] = []
    for p in range(rank):
        rows_p = sorted(int(where[v]) for v in columns[p])
        below.append(rows_p)
        for i in [p, *rows_p]:
            index[(i, p)] = len(ent_row)
            ent_row.append(i)
        col_ptr.append(len(ent_row))
    nnz = len(ent_row)
    ent_col = np.repeat(np.arange(rank), np.diff(col_ptr))
    perm = np.asarray(order, dtype=np.int64)
    ent_src = perm[np.asarray(ent_row, dtype=np.int64)] * rank + perm[ent_col]
    # the columns k < j whose entries in rows i and j update entry (i, j)
    in_col = [set() for _ in range(rank)]  # in_col[i]: the columns with an entry in row i
    for e in range(nnz):
        in_col[ent_row[e]].add(int(ent_col[e]))
    upd_ptr, upd_a, upd_b = [0], [], []
    for e in range(nnz):
        i, j = ent_row[e], int(ent_col[e])
        for k in sorted(in_col[i] & in_col[j]):
            if k < j:
                upd_a.append(index[(i, k)])
                upd_b.append(index[(j, k)])
        upd_ptr.append(len(upd_a))
    gg_ptr, gg_row = [0], []
    for e in range(nnz):
        a, b = perm[ent_row[e]], perm[ent_col[e]]
        gg_row.extend(np.flatnonzero(g_pattern[:, a] & g_pattern[:, b]).tolist())
        gg_ptr.append(len(gg_row))
    # a forward solve reaches, from the rows of its right-hand side, every row below them in a column
    reach_ptr, reach_col, reach = [0], [], []
    for q in range(m):
        seen = set(int(where[v]) for v in np.flatnonzero(g_pattern[q]))
        todo = sorted(seen)
        while todo:
            p = todo.pop()
            for i in below[p]:
                if i not in seen:
                    seen.add(i)
                    todo.append(i)
        cols = sorted(seen)
        reach.append(seen)
        reach_col.extend(cols)
        reach_ptr.append(len(reach_col))
    pair_ptr, pair_idx = [0], []
    for q1 in range(m):
        for q2 in range(q1 + 1):
            pair_idx.extend(sorted(reach[q1] & reach[q2]))
            pair_ptr.append(len(pair_idx))
    gram_ptr, gram_col = [0], []
    for q1 in range(m):
        for q2 in range(q1 + 1):
            gram_col.extend(np.flatnonzero(g_pattern[q1] & g_pattern[q2]).tolist())
            gram_ptr.append(len(gram_col))
    arrays = {
        "perm": perm,
        "col_ptr": col_ptr,
        "ent_row": ent_row,
        "ent_src": ent_src,
        "upd_ptr": upd_ptr,
        "upd_a": upd_a,
        "upd_b": upd_b,
        "gg_ptr": gg_ptr,
        "gg_row": gg_row,
        "reach_ptr": reach_ptr,
        "reach_col": reach_col,
        "pair_ptr": pair_ptr,
        "pair_idx": pair_idx,
        "gram_ptr": gram_ptr,
        "gram_col": gram_col,
    }
    header = [rank, m, nnz]
    body = []
    offset = HEADER
    for name in ARRAYS:
        a = np.asarray(arrays[name], dtype=np.int64)
        header += [offset, a.size]
        body.append(a)
        offset += a.size
    return np.concatenate([np.asarray(header, dtype=np.int64), *body])


def unpack(plan: np.ndarray) -> dict[str, np.ndarray]:
    """The named arrays of a packed plan (views), and ``rank``, ``m``, ``nnz``."""
    out: dict[str, np.ndarray] = {"rank": plan[0], "m": plan[1], "nnz": plan[2]}
    for k, name in enumerate(ARRAYS):
        o, size = plan[3 + 2 * k], plan[4 + 2 * k]
        out[name] = plan[o : o + size]
    return out


def flops(plan: np.ndarray) -> int:
    """Multiply-adds of one factorization and the solves of one step (for choosing the step)."""
    p = unpack(plan)
    return int(p["upd_a"].size + p["gg_row"].size + p["pair_idx"].size + 3 * p["nnz"])
