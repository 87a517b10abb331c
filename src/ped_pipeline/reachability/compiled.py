"""The compiled loops of the reachability core (numba): what is sequential, step by step, and
would otherwise be many small array operations per step (docs/reachability.md, "The compiled
recursion").

They live in one module because numba's cache is invalidated per source file: a function compiled
into another (``girard_into`` into ``generator_path``) must be in the same file to be recompiled
when it changes. Their arguments are C-contiguous, writeable float64 / int64 arrays
(``data_driven._compiled_argument``), so one compiled version of each serves every call.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

TINY = np.finfo(np.float64).tiny  # keeps 0/0 out of pseudo-angles of zero directions


@numba.vectorize(cache=True)
def direction_keys(dx: float, dy: float) -> float:
    """The pseudo-angle of the boundary of each direction d = (d_x, d_y) among the sorted keys
    (``zonotope.SortedSupport2D._coefficients``): a ufunc, also called by the compiled loops."""
    return dy / (dx + math.copysign(abs(dy) + TINY, dx))


@numba.njit(cache=True)
def sorted_support_total(
    keys: FloatArray, p2: FloatArray, row: int, g: FloatArray, q: int
) -> float:
    """Σ_j h_row(g_j) over the first q columns of ``g`` (2, ≥ q), h_row the support function of
    zonotope ``row`` of a ``zonotope.SortedSupports2D`` (its ``arrays``: sorted keys (M, w),
    prefix sums (M, 2, w + 1)): one binary search per column, as
    ``SortedSupport2D._coefficients``."""
    row_keys = keys[row]
    total = 0.0
    for j in range(q):
        dx, dy = g[0, j], g[1, j]
        at = np.searchsorted(row_keys, direction_keys(dx, dy))
        total += (p2[row, 0, at] * dx + p2[row, 1, at] * dy) * math.copysign(1.0, dx)
    return total


@numba.njit(cache=True)
def girard_into(g: FloatArray, q: int, order: float, out: FloatArray) -> int:
    """``zonotope.reduce_girard`` of the first q columns of g (n, ≥ q) into ``out`` (n, ≥ q + n),
    compiled (the reachability recursion calls it every step). Deletes g's zero columns in place;
    returns the number of columns written. Among generators of equal score the lower-indexed ones
    are boxed first (:func:`lowest_scores`; a tie changes the set only if the tied generators are not
    axis-aligned)."""
    n = g.shape[0]
    kept = 0
    for j in range(q):  # CORA deletes zero generators first
        norm1 = 0.0
        for i in range(n):
            norm1 += abs(g[i, j])
        if norm1 > 0.0:
            for i in range(n):
                g[i, kept] = g[i, j]
            kept += 1
    q = kept
    boxed = np.zeros(q, dtype=np.bool_)
    if q > n * order:
        n_boxed = min(q, q - int(math.floor(n * (order - 1))))  # CORA keeps ⌊n(order − 1)⌋
        score = np.empty(q)
        for j in range(q):  # ‖g‖₁ − ‖g‖∞; in 2-D min(|g_x|, |g_y|)
            norm1, top = 0.0, 0.0
            for i in range(n):
                norm1 += abs(g[i, j])
                top = max(top, abs(g[i, j]))
            score[j] = min(abs(g[0, j]), abs(g[1, j])) if n == 2 else norm1 - top
        for j in lowest_scores(score, n_boxed):
            boxed[j] = True
    written = 0
    for j in range(q):
        if not boxed[j]:
            for i in range(n):
                out[i, written] = g[i, j]
            written += 1
    if q > n * order:  # the box diag(Σ|g_boxed|)
        for i in range(n):
            total = 0.0
            for j in range(q):
                if boxed[j]:
                    total += abs(g[i, j])
            for row in range(n):
                out[row, written + i] = total if row == i else 0.0
        written += n
    return written


@numba.njit(cache=True)
def lowest_scores(score: FloatArray, count: int) -> NDArray[np.int64]:
    """The indices of the ``count`` lowest scores, ties to the lower index (the first ``count``
    of a stable sort). Few of many (a reachability step boxes at most the columns it added, + 1):
    one pass, each kept in a short sorted list; many (``zp_reduction`` of T columns): a sort."""
    if count > 32:
        return np.argsort(score, kind="mergesort")[:count]
    lowest = np.empty(count, dtype=np.int64)
    filled = 0
    for j in range(len(score)):
        if filled == count:
            if score[j] >= score[lowest[filled - 1]]:
                continue
            filled -= 1  # the highest of the list makes room
        at = filled
        while at > 0 and score[lowest[at - 1]] > score[j]:
            lowest[at] = lowest[at - 1]
            at -= 1
        lowest[at] = j
        filled += 1
    return lowest


@numba.njit(cache=True)
def centre_path(cx: FloatArray, u_shift: FloatArray, x0: FloatArray) -> FloatArray:
    """c_0 = x0, c_{k+1} = C_x c_k + (C_u m_k + c_w) for each pedestrian: (B, steps + 1, 2)."""
    n, steps = u_shift.shape[0], u_shift.shape[1]
    centers = np.empty((n, steps + 1, 2))
    for b in range(n):
        x, y = x0[b, 0], x0[b, 1]
        centers[b, 0, 0], centers[b, 0, 1] = x, y
        for k in range(steps):
            x, y = (
                cx[b, 0, 0] * x + cx[b, 0, 1] * y + u_shift[b, k, 0],
                cx[b, 1, 0] * x + cx[b, 1, 1] * y + u_shift[b, k, 1],
            )
            centers[b, k + 1, 0], centers[b, k + 1, 1] = x, y
    return centers


@numba.njit(cache=True)
def generator_path(  # noqa: PLR0913, PLR0917 (compiled: positional)
    cx: FloatArray,
    u_gens: FloatArray,
    wg: FloatArray,
    s: FloatArray,
    g0: FloatArray,
    order: float,
    keys: FloatArray,
    p2: FloatArray,
    zp: FloatArray,
    owner: NDArray[np.int64],
) -> tuple[FloatArray, NDArray[np.int64]]:
    """The generators of R_1 … R_steps of each pedestrian b, step by step: s_k += the position
    term Σ_j h_{Z_P}([g_j; 0]) of R_k's generators g (O(q log T) from the sorted supports
    ``keys``, ``p2`` of model ``owner[b]``, or with Ẑ_P = ``zp`` when it has rows), then
    R_{k+1}'s generators [C_x g, C_u diag(h_k), s_k·W, W], Girard-reduced to ``order``
    (:func:`girard_into`). ``s`` (B, steps) is updated in place. Returns the generators
    (B, steps, 2, q_max), zero columns past each one's count, and the counts (B, steps)."""
    n, steps, m = s.shape[0], s.shape[1], wg.shape[2]
    grow = 2 + 2 * m  # columns a step adds before its reduction
    width = g0.shape[1] + steps * grow
    if width > 2 * order:  # a reduced step keeps ⌊2(order − 1)⌋ + 2 ≤ 2·order
        width = int(2 * order)
    out = np.zeros((n, steps, 2, width))
    counts = np.zeros((n, steps), dtype=np.int64)
    g = np.empty((2, max(width, g0.shape[1]) + grow))
    step = np.empty_like(g)
    for b in range(n):
        r = owner[b]
        q = g0.shape[1]
        for j in range(q):
            g[0, j], g[1, j] = g0[0, j], g0[1, j]
        for k in range(steps):
            if zp.shape[0]:
                term = 0.0
                for j in range(q):
                    for i in range(zp.shape[2]):
                        term += abs(g[0, j] * zp[r, 0, i] + g[1, j] * zp[r, 1, i])
            else:
                term = sorted_support_total(keys, p2, r, g, q)
            s[b, k] += term
            for a in range(2):  # [C_x g, C_u diag(h_k), s_k·W, W], one row at a time
                for j in range(q):
                    step[a, j] = cx[b, a, 0] * g[0, j] + cx[b, a, 1] * g[1, j]
                step[a, q], step[a, q + 1] = u_gens[b, k, a, 0], u_gens[b, k, a, 1]
                for j in range(m):
                    step[a, q + 2 + j] = s[b, k] * wg[b, a, j]
                    step[a, q + 2 + m + j] = wg[b, a, j]
            q = girard_into(step, q + grow, order, g)
            for a in range(2):
                for j in range(q):
                    out[b, k, a, j] = g[a, j]
            counts[b, k] = q
    return out, counts


@numba.njit(cache=True)
def support_sums(
    z: FloatArray, zp: FloatArray, owner: NDArray[np.int64], columns: NDArray[np.int64]
) -> FloatArray:
    """h_{Z_P}(z_bk) = Σ_i |z_bkᵀ p_i| for each pedestrian b's points z (B, 4, S) (steps last:
    the inner loop runs over them, in SIMD lanes) and the first ``columns[b]`` columns p_i of
    model ``owner[b]`` of zp (M, 4, T): (B, S). One pass over the columns, no temporaries."""
    n, steps = z.shape[0], z.shape[2]
    out = np.zeros((n, steps))
    for b in range(n):
        r, zb, total = owner[b], z[b], out[b]
        for i in range(columns[b]):
            p0, p1, p2, p3 = zp[r, 0, i], zp[r, 1, i], zp[r, 2, i], zp[r, 3, i]
            for k in range(steps):
                total[k] += abs(zb[0, k] * p0 + zb[1, k] * p1 + zb[2, k] * p2 + zb[3, k] * p3)
    return out


@numba.njit(cache=True)
def folded_keys(
    generators: FloatArray, counts: NDArray[np.int64], pad_key: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """For M zonotopes' generators (rows 0 and 1 of (M, ≥ 2, q)): the generators folded to
    g_y ≥ 0, (fx, |g_y|) (M, q) each, and their pseudo-angle keys −fx / (|fx| + |g_y| + tiny)
    (M, q), ``pad_key`` past each one's ``counts[m]`` real columns (``zonotope.sorted_supports``)."""
    n, q = generators.shape[0], generators.shape[2]
    fx, fy, keys = np.empty((n, q)), np.empty((n, q)), np.empty((n, q))
    for m in range(n):
        for j in range(q):
            x = generators[m, 0, j] * math.copysign(1.0, generators[m, 1, j])
            y = abs(generators[m, 1, j])
            fx[m, j], fy[m, j] = x, y
            keys[m, j] = pad_key if j >= counts[m] else -(x / (abs(x) + y + TINY))
    return fx, fy, keys


@numba.njit(cache=True)
def sorted_prefix_sums(
    keys: FloatArray, fx: FloatArray, fy: FloatArray, order: NDArray[np.int64]
) -> tuple[FloatArray, FloatArray]:
    """The keys (M, q) in ``order`` (each row's argsort), and 2·S_j − S per axis (M, 2, q + 1)
    of the folded generators in that order (S_j the prefix sums, S = S_q), in one pass a row."""
    n, q = keys.shape
    ordered, p2 = np.empty((n, q)), np.empty((n, 2, q + 1))
    for m in range(n):
        sx, sy = 0.0, 0.0
        p2[m, 0, 0], p2[m, 1, 0] = 0.0, 0.0
        for j in range(q):
            i = order[m, j]
            ordered[m, j] = keys[m, i]
            sx += fx[m, i]
            sy += fy[m, i]
            p2[m, 0, j + 1], p2[m, 1, j + 1] = sx, sy
        for j in range(q + 1):  # as 2·S_j − (2·S)/2
            p2[m, 0, j] = 2.0 * p2[m, 0, j] - (2.0 * sx) / 2.0
            p2[m, 1, j] = 2.0 * p2[m, 1, j] - (2.0 * sy) / 2.0
    return ordered, p2
