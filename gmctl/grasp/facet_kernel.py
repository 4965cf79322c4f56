"""The candidate-facet scan of :func:`gmctl.grasp.polygon_q1.polygon_q1`, compiled with numba.

The same candidates, tests and tolerances as the polygon method's description in
:mod:`gmctl.grasp.polygon_q1`, as loops over the candidates of one set at a time: an edge of
every polygon (E^3), one polygon whole with an edge of another and a vertex of the third (6 E^2),
two polygons whole (3). Each candidate is a Cramer solution kept homogeneous (hyperplane
``n . w = det``); it supports the hull when every wrench lies on one side, and the origin's
signed distance is ``det / |n|`` on the low side, ``-det / |n|`` on the high side. ``|n|^2``
comes from Gram products of the ``H_k v_j``; a candidate whose ``|n|^2`` is below ``norm_rtol^2``
times the largest of its pattern (pattern 2: of its order) is undefined. Ties keep the first
candidate in the numbering of ``polygon_q1._facet_table``.

With the scan compiled, :func:`~gmctl.grasp.polygon_q1.polygon_q1` of a 64-set table takes 0.8 ms
against the 3.15 ms of the numpy tensors it replaced (temporaries of up to N E^3 values each).
``cache=True`` keeps the machine code beside this file, so only the first process after an
install compiles (a few seconds; ``make install`` does it once).
"""

from __future__ import annotations

import math

import numpy as np

from gmctl.compiled import compiled


@compiled
def nearest_facets(h: np.ndarray, P: np.ndarray, Q: np.ndarray, Hk: np.ndarray, u: np.ndarray, tol: float,
                   norm_rtol: float) -> tuple[np.ndarray, np.ndarray]:
    """The nearest supporting facet candidate of each set (see the module docstring).

    Parameters
    ----------
    h : ndarray, shape (N, 3, 6, E)
        ``H_k v_j`` (C-contiguous, as every array here).
    P : ndarray, shape (N, 3, 3, E)
        ``P[m, k, j] = o_m . H_k v_j``.
    Q : ndarray, shape (N, 3, 3, 2)
        ``Q[m, k] = H_k^T o_m``.
    Hk : ndarray, shape (N, 3, 6, 2)
        The blocks of ``G^-1``: ``y = sum_k H_k g_k``.
    u : ndarray, shape (E, 2)
        The unit polygon's vertices.
    tol, norm_rtol : float
        ``FEASIBILITY_TOL`` and ``NORM_RTOL`` of :mod:`gmctl.grasp.polygon_q1`.

    Returns
    -------
    nearest : ndarray, shape (N,)
        Smallest signed distance of the origin over the supporting candidates (inf if none).
    winner : ndarray of int, shape (N,)
        Its candidate, numbered as in ``polygon_q1._facet_table``.
    """
    n = h.shape[0]
    e = h.shape[3]
    nearest = np.full(n, np.inf)
    winner = np.zeros(n, dtype=np.intp)
    orders = np.array([[0, 1, 2], [0, 2, 1], [1, 0, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]])
    pairs = np.array([[0, 1, 2], [0, 2, 1], [1, 2, 0]])
    # one set's scratch arrays, reused for every set
    d = np.empty((3, e))             # |H_k v_j|^2
    g01 = np.empty((e, e))           # 2 (H_0 v_i) . (H_1 v_j), and so on: the Gram cross terms
    g02 = np.empty((e, e))
    g12 = np.empty((e, e))
    c = np.empty((3, e, 3))          # c_k(j)[m] = delta_km + P[m, k, j]: column k of I + C
    x12 = np.empty((e, e, 3))        # c1(j) x c2(k)
    y2 = np.empty((e, 3))            # 1 x c2(k), 1 = (1, 1, 1)
    z1 = np.empty((e, 3))            # c1(j) x 1
    det1 = np.empty((e, e, e))       # pattern 1: det[c0(i), c1(j), c2(k)]
    n0 = np.empty((e, e))            # its Cramer numerators det[1, c1, c2] (j, k),
    n1 = np.empty((e, e))            # det[c0, 1, c2] (i, k)
    n2 = np.empty((e, e))            # and det[c0, c1, 1] (i, j)
    norm1 = np.empty((e, e, e))      # |n|^2
    det2 = np.empty((e, e))          # pattern 2, one order (edge j, vertex l): det,
    nb2 = np.empty((e, e))           # num_beta,
    za2 = np.empty((e, e))           # num_z
    zb2 = np.empty((e, e))
    norm2b = np.empty((e, e))        # and |n|^2
    for r in range(n):
        best = np.inf
        best_i = 0
        for k in range(3):
            for j in range(e):
                s = 0.0
                for t in range(6):
                    s += h[r, k, t, j] * h[r, k, t, j]
                d[k, j] = s
                for m in range(3):
                    c[k, j, m] = P[r, m, k, j] + (1.0 if m == k else 0.0)
        for i in range(e):
            for j in range(e):
                s01 = 0.0
                s02 = 0.0
                s12 = 0.0
                for t in range(6):
                    s01 += h[r, 0, t, i] * h[r, 1, t, j]
                    s02 += h[r, 0, t, i] * h[r, 2, t, j]
                    s12 += h[r, 1, t, i] * h[r, 2, t, j]
                g01[i, j] = 2.0 * s01
                g02[i, j] = 2.0 * s02
                g12[i, j] = 2.0 * s12
        # ---- pattern 1: an edge of every polygon
        for j in range(e):
            a0, a1, a2 = c[1, j, 0], c[1, j, 1], c[1, j, 2]
            z1[j, 0] = a1 - a2
            z1[j, 1] = a2 - a0
            z1[j, 2] = a0 - a1
            for k in range(e):
                b0, b1, b2 = c[2, k, 0], c[2, k, 1], c[2, k, 2]
                x0 = a1 * b2 - a2 * b1
                x1 = a2 * b0 - a0 * b2
                x2 = a0 * b1 - a1 * b0
                x12[j, k, 0] = x0
                x12[j, k, 1] = x1
                x12[j, k, 2] = x2
                n0[j, k] = x0 + x1 + x2
        for k in range(e):
            b0, b1, b2 = c[2, k, 0], c[2, k, 1], c[2, k, 2]
            y2[k, 0] = b2 - b1
            y2[k, 1] = b0 - b2
            y2[k, 2] = b1 - b0
        for i in range(e):
            p0, p1, p2 = c[0, i, 0], c[0, i, 1], c[0, i, 2]
            for k in range(e):
                n1[i, k] = p0 * y2[k, 0] + p1 * y2[k, 1] + p2 * y2[k, 2]
            for j in range(e):
                n2[i, j] = p0 * z1[j, 0] + p1 * z1[j, 1] + p2 * z1[j, 2]
        top = 0.0
        for i in range(e):
            p0, p1, p2 = c[0, i, 0], c[0, i, 1], c[0, i, 2]
            for j in range(e):
                m2 = n2[i, j]
                for k in range(e):
                    m0 = n0[j, k]
                    m1 = n1[i, k]
                    det1[i, j, k] = p0 * x12[j, k, 0] + p1 * x12[j, k, 1] + p2 * x12[j, k, 2]
                    v = (m0 * m0 * d[0, i] + m1 * m1 * d[1, j] + m2 * m2 * d[2, k]
                         + m0 * (m1 * g01[i, j] + m2 * g02[i, k]) + m1 * m2 * g12[j, k])
                    norm1[i, j, k] = v
                    if v > top:
                        top = v
        scale = math.sqrt(max(top, 1e-300))
        limit = (norm_rtol * scale) ** 2
        for i in range(e):
            for j in range(e):
                m2 = n2[i, j]
                for k in range(e):
                    v = norm1[i, j, k]
                    if not v > limit:
                        continue
                    m0 = n0[j, k]
                    m1 = n1[i, k]
                    lo = min(m0, m1, m2)
                    hi = max(m0, m1, m2)
                    signed = det1[i, j, k] / math.sqrt(v)
                    dist = np.inf
                    if lo >= -tol * hi:
                        dist = signed
                    if hi <= -tol * lo and -signed < dist:
                        dist = -signed
                    if dist < best:
                        best = dist
                        best_i = (i * e + j) * e + k
        # ---- pattern 2: a whole, an edge j of b, a vertex l of c. y = beta H_b v_j + H_c z solves
        # o_a . y = 1, o_b . y + beta = 1, o_c . y + z . u_l = 1 (a 3 x 3 system in beta, z)
        first = e * e * e
        for o in range(6):
            a, b, cc = orders[o, 0], orders[o, 1], orders[o, 2]
            qa0, qa1 = Q[r, a, cc, 0], Q[r, a, cc, 1]
            qb0, qb1 = Q[r, b, cc, 0], Q[r, b, cc, 1]
            qc0, qc1 = Q[r, cc, cc, 0], Q[r, cc, cc, 1]
            gr00 = 0.0
            gr01 = 0.0
            gr11 = 0.0
            for t in range(6):
                gr00 += Hk[r, cc, t, 0] * Hk[r, cc, t, 0]
                gr01 += Hk[r, cc, t, 0] * Hk[r, cc, t, 1]
                gr11 += Hk[r, cc, t, 1] * Hk[r, cc, t, 1]
            top = 0.0
            for j in range(e):
                # column 0 of the system: P[r, b, j] + [r = b] over the rows (a, b, c)
                k0 = P[r, a, b, j]
                k1 = P[r, b, b, j] + 1.0
                k2 = P[r, cc, b, j]
                cr0 = 0.0
                cr1 = 0.0
                for t in range(6):
                    cr0 += h[r, b, t, j] * Hk[r, cc, t, 0]
                    cr1 += h[r, b, t, j] * Hk[r, cc, t, 1]
                for l in range(e):
                    s0 = qc0 + u[l, 0]
                    s1 = qc1 + u[l, 1]
                    # columns: col0 = (k0, k1, k2), col1 = (qa0, qb0, s0), col2 = (qa1, qb1, s1)
                    w0 = qb0 * s1 - s0 * qb1      # col1 x col2
                    w1 = s0 * qa1 - qa0 * s1
                    w2 = qa0 * qb1 - qb0 * qa1
                    dt = k0 * w0 + k1 * w1 + k2 * w2
                    nb = w0 + w1 + w2
                    # z0 = det[col0, 1, col2], z1 = det[col0, col1, 1]
                    za = k0 * (s1 - qb1) + k1 * (qa1 - s1) + k2 * (qb1 - qa1)
                    zb = k0 * (qb0 - s0) + k1 * (s0 - qa0) + k2 * (qa0 - qb0)
                    det2[j, l] = dt
                    nb2[j, l] = nb
                    za2[j, l] = za
                    zb2[j, l] = zb
                    v = (nb * nb * d[b, j] + 2.0 * nb * (za * cr0 + zb * cr1)
                         + gr00 * za * za + 2.0 * gr01 * za * zb + gr11 * zb * zb)
                    norm2b[j, l] = v
                    if v > top:
                        top = v
            scale = math.sqrt(max(top, 1e-300))
            limit = (norm_rtol * scale) ** 2
            for j in range(e):
                for l in range(e):
                    v = norm2b[j, l]
                    if not v > limit:
                        continue
                    nb = nb2[j, l]
                    za = za2[j, l]
                    zb = zb2[j, l]
                    lp = l - 1 if l > 0 else e - 1
                    ln = l + 1 if l < e - 1 else 0
                    rise = za * (u[l, 0] - u[lp, 0]) + zb * (u[l, 1] - u[lp, 1])
                    fall = za * (u[l, 0] - u[ln, 0]) + zb * (u[l, 1] - u[ln, 1])
                    zslack = tol * (abs(za) + abs(zb))
                    bslack = tol * abs(nb)
                    signed = det2[j, l] / math.sqrt(v)
                    dist = np.inf
                    if nb >= -bslack and rise >= -zslack and fall >= -zslack:
                        dist = signed
                    if nb <= bslack and rise <= zslack and fall <= zslack and -signed < dist:
                        dist = -signed
                    if dist < best:
                        best = dist
                        best_i = first + (o * e + j) * e + l
        # ---- pattern 3: a and b whole
        first = e * e * e + 6 * e * e
        for p in range(3):
            a, b, cc = pairs[p, 0], pairs[p, 1], pairs[p, 2]
            qa0, qa1 = Q[r, a, cc, 0], Q[r, a, cc, 1]
            qb0, qb1 = Q[r, b, cc, 0], Q[r, b, cc, 1]
            qc0, qc1 = Q[r, cc, cc, 0], Q[r, cc, cc, 1]
            dt = qa0 * qb1 - qa1 * qb0
            za = qb1 - qa1
            zb = qa0 - qb0
            offset = qc0 * za + qc1 * zb - dt
            amax = -np.inf
            amin = np.inf
            for l in range(e):
                al = za * u[l, 0] + zb * u[l, 1] + offset
                amax = max(amax, al)
                amin = min(amin, al)
            slack = tol * (abs(za) + abs(zb) + abs(offset))
            v = 0.0
            hh = 0.0
            for t in range(6):
                x = Hk[r, cc, t, 0] * za + Hk[r, cc, t, 1] * zb
                v += x * x
                hh += Hk[r, cc, t, 0] * Hk[r, cc, t, 0] + Hk[r, cc, t, 1] * Hk[r, cc, t, 1]
            bound = math.sqrt(hh) * (abs(qa0) + abs(qa1) + abs(qb0) + abs(qb1))
            if not v > (norm_rtol * bound) ** 2:
                continue
            signed = dt / math.sqrt(v)
            dist = np.inf
            if amax <= slack:
                dist = signed
            if amin >= -slack and -signed < dist:
                dist = -signed
            if dist < best:
                best = dist
                best_i = first + p
        nearest[r] = best
        winner[r] = best_i
    return nearest, winner


def compile_kernel(edges: int = 8) -> None:
    """Compile :func:`nearest_facets` for the planner's arrays, or load it from numba's cache.

    ``make install`` runs it (``python -m gmctl.planner.compile_kernels``), so that the first plan
    after an install does not spend seconds compiling.
    """
    nearest_facets(np.zeros((1, 3, 6, edges)), np.zeros((1, 3, 3, edges)), np.zeros((1, 3, 3, 2)),
                   np.zeros((1, 3, 6, 2)), np.zeros((edges, 2)), 1e-9, 1e-12)
