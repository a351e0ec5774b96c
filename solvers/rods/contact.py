"""Rod–rod and self-contact between non-adjacent edges (course notes ch. 6 §9.2: knots and plectonemes need it).

Edges are capsules of radius r (per rod). Candidate pairs come from a
``scipy.spatial.cKDTree`` over edge midpoints; closest points of segment
pairs are computed for all pairs at once; penetrations are removed by a
position projection (Jacobi-averaged, mass-weighted, frictionless), run
between inextensibility projections so the velocity update after the step
makes the contact inelastic in the normal direction.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ..shells.contact import beside_open_edge, closest_points_barycentric, first_minimum_per_group, open_triangle_edges
from .frames import dot
from .model import scatter_vectors
from .topology import RodTopology

__all__ = ["segment_closest_points", "contact_candidates", "resolve_contacts", "closest_points_on_triangles", "MeshColliders"]


def segment_closest_points(p0, p1, q0, q1, eps=1e-14):
    """Closest points of segments ``p0p1`` and ``q0q1`` (all ``(K, 3)``): ``(s, t)`` in [0, 1] with
    ``P = p0 + s(p1 − p0)``, ``Q = q0 + t(q1 − q0)`` (Ericson, *Real-Time Collision Detection* §5.1.9)."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e, f = dot(d1, d1), dot(d2, d2), dot(d2, r)
    c, b = dot(d1, r), dot(d1, d2)
    denom = a * e - b * b
    s = np.where(denom > eps * a * e, np.clip((b * f - c * e) / np.where(denom > 0, denom, 1.0), 0.0, 1.0), 0.0)
    t = (b * s + f) / e
    low, high = t < 0.0, t > 1.0
    s = np.where(low, np.clip(-c / a, 0.0, 1.0), np.where(high, np.clip((b - c) / a, 0.0, 1.0), s))
    t = np.clip(t, 0.0, 1.0)
    return s, t


def contact_candidates(topo: RodTopology, x, radius_per_edge, exclude: int = 2, margin: float = 0.0):
    """Edge pairs ``(a, b)`` (int arrays, a < b) whose capsules may touch within ``margin`` (m).

    Pairs in the same rod closer than ``exclude`` edges along it (cyclically on
    rings) are skipped: neighbours always touch.
    """
    e0, e1 = x[topo.edge_tail], x[topo.edge_head]
    mid = 0.5 * (e0 + e1)
    half = 0.5 * np.linalg.norm(e1 - e0, axis=1)
    reach = 2.0 * (half.max(initial=0.0) + radius_per_edge.max(initial=0.0)) + margin
    pairs = cKDTree(mid).query_pairs(reach, output_type="ndarray")
    if len(pairs) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    a, b = pairs[:, 0], pairs[:, 1]
    same = topo.edge_rod[a] == topo.edge_rod[b]
    gap = np.abs(topo.edge_local[a] - topo.edge_local[b])
    n_edges = (topo.edge_offset[1:] - topo.edge_offset[:-1])[topo.edge_rod[a]]
    gap = np.where(topo.closed[topo.edge_rod[a]], np.minimum(gap, n_edges - gap), gap)
    keep = ~(same & (gap <= exclude))
    dist_mid = np.linalg.norm(mid[a] - mid[b], axis=1)
    keep &= dist_mid <= half[a] + half[b] + radius_per_edge[a] + radius_per_edge[b] + margin
    return a[keep], b[keep]


def resolve_contacts(topo: RodTopology, x, inverse_mass, radius_per_edge, pairs, *, iterations: int = 4):
    """Push penetrating capsule pairs apart; returns ``(x, deepest penetration before, count)``.

    For a pair with closest points P (on edge a, parameter s) and Q (edge b,
    t), gap ``g = |P − Q| − (r_a + r_b) < 0``, normal ``n = (P − Q)/|P − Q|``:
    the four vertices move along ±n by their barycentric weight × inverse
    mass × λ with ``λ = −g / Σ wᵢ βᵢ²`` (the mass-weighted closest
    configuration with the gap closed); corrections of all pairs are
    averaged per vertex (Jacobi), repeated ``iterations`` times.
    """
    a, b = pairs
    x = np.array(x, float)
    if len(a) == 0:
        return x, 0.0, 0
    w = np.asarray(inverse_mass, float)
    ta, ha, tb, hb = topo.edge_tail[a], topo.edge_head[a], topo.edge_tail[b], topo.edge_head[b]
    thick = radius_per_edge[a] + radius_per_edge[b]
    deepest = 0.0
    count = 0
    N = topo.n_vertices
    for it in range(iterations):
        s, t = segment_closest_points(x[ta], x[ha], x[tb], x[hb])
        P = x[ta] + s[:, None] * (x[ha] - x[ta])
        Q = x[tb] + t[:, None] * (x[hb] - x[tb])
        d = P - Q
        dist = np.linalg.norm(d, axis=1)
        gap = dist - thick
        hit = gap < 0.0
        if it == 0:
            deepest = float(-gap[hit].min(initial=0.0)) if hit.any() else 0.0
            count = int(hit.sum())
        if not hit.any():
            break
        n = d[hit] / np.maximum(dist[hit], 1e-300)[:, None]
        sa, sb = s[hit], t[hit]
        verts = np.concatenate([ta[hit], ha[hit], tb[hit], hb[hit]])
        beta = np.concatenate([1.0 - sa, sa, -(1.0 - sb), -sb])
        k = len(sa)
        wsum = (w[ta[hit]] * (1 - sa) ** 2 + w[ha[hit]] * sa**2 + w[tb[hit]] * (1 - sb) ** 2 + w[hb[hit]] * sb**2)
        lam = np.where(wsum > 0, -gap[hit] / np.where(wsum > 0, wsum, 1.0), 0.0)
        corr = (np.tile(lam, 4) * beta * w[verts])[:, None] * np.tile(n, (4, 1))
        dx = scatter_vectors(verts, corr, N)
        hits = np.bincount(verts, (w[verts] > 0).astype(float), N)
        x += dx / np.maximum(hits, 1.0)[:, None]
    return x, deepest, count


def closest_points_on_triangles(p, a, b, c):
    """Closest points ``(K, 3)`` on triangles ``(a, b, c)`` to points ``p`` (all ``(K, 3)``), by Voronoi regions
    (Ericson, *Real-Time Collision Detection* §5.1.5), all pairs at once: the points of
    :func:`solvers.shells.contact.closest_points_barycentric`."""
    return closest_points_barycentric(p, a, b, c)[0]


class MeshColliders:
    """Triangle meshes that rods bounce off (Blender's Collision objects); :meth:`update` moves them.

    ``vertices`` ``(V, 3)`` m and ``triangles`` ``(T, 3)`` of all colliders in
    one soup, ``thickness`` (m, scalar or per triangle ``(T,)``) added to the
    rod radius (Blender's outer thickness). A rod vertex closer than ``radius + thickness`` to its nearest
    triangle, or behind it (inside), is moved out along that triangle's normal side: frictionless, inelastic
    once the step's velocity update has run. Beside an open edge of the soup (a side of one face only, as
    a Plane's border) a vertex is never inside: the edge is rounded
    (:func:`solvers.shells.contact.beside_open_edge`).
    """

    def __init__(self, vertices, triangles, thickness: float = 0.0):
        v = np.asarray(vertices, float).reshape(-1, 3)
        t = np.asarray(triangles, np.int64).reshape(-1, 3)
        if len(t) == 0:
            raise ValueError("a collider needs at least one triangle")
        if not np.isfinite(v).all():
            raise ValueError("collider vertices have NaN or infinite coordinates")
        a, b, c = v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]
        area2 = np.linalg.norm(np.cross(b - a, c - a), axis=1)
        keep = area2 > 1e-20 * max(float(area2.max(initial=0.0)), 1e-300)
        if not keep.any():
            raise ValueError("every collider triangle has zero area")
        self.triangles = t[keep]
        self.n_vertices = len(v)
        self.thickness = np.broadcast_to(np.asarray(thickness, float), (len(t),))[keep].copy()  # (T,) m
        self.open_edges = open_triangle_edges(v, self.triangles)  # (T, 3) sides on an open edge
        self.has_open_edges = bool(self.open_edges.any())
        self.update(v)

    def update(self, vertices):
        """Move the colliders: new vertex positions ``(V, 3)`` m, same triangles (animated colliders)."""
        v = np.asarray(vertices, float).reshape(-1, 3)
        if len(v) != self.n_vertices:
            raise ValueError(f"the colliders have {self.n_vertices} vertices, got {len(v)} (their topology changed)")
        if not np.isfinite(v).all():
            raise ValueError("collider vertices have NaN or infinite coordinates")
        t = self.triangles
        self.a, self.b, self.c = v[t[:, 0]], v[t[:, 1]], v[t[:, 2]]
        n = np.cross(self.b - self.a, self.c - self.a)
        self.normal = n / np.maximum(np.linalg.norm(n, axis=1), 1e-300)[:, None]
        self.centroid = (self.a + self.b + self.c) / 3.0
        self.reach = float(np.max(np.linalg.norm(np.stack([self.a, self.b, self.c]) - self.centroid, axis=2)))
        self.tree = cKDTree(self.centroid)

    def resolve(self, x, movable, radius_per_vertex, margin: float = 0.0):
        """Positions ``x`` ``(N, 3)`` with the ``movable`` vertices pushed out of the colliders; returns
        ``(x, contacts, deepest penetration)``."""
        x = np.array(x, float)
        idx = np.flatnonzero(movable)
        if len(idx) == 0:
            return x, 0, 0.0
        radius = radius_per_vertex[idx]
        lists = self.tree.query_ball_point(x[idx], self.reach + radius.max() + self.thickness.max() + margin)
        counts = np.fromiter((len(l) for l in lists), np.int64, len(lists))
        if counts.sum() == 0:
            return x, 0, 0.0
        vi = np.repeat(np.arange(len(idx)), counts)
        ti = np.fromiter((k for l in lists for k in l), np.int64, int(counts.sum()))
        p = x[idx[vi]]
        q, w = closest_points_barycentric(p, self.a[ti], self.b[ti], self.c[ti])
        d = p - q
        dist = np.linalg.norm(d, axis=1)
        # per vertex its nearest triangle (the first of equals): behind it (it crossed a face this step) is
        # inside, pushed out on the front side. Every candidate used to count: a vertex 10 cm beside a
        # cube's face, being below its top face's plane, was taken for one 0.5 m inside and moved onto it
        sel = first_minimum_per_group(dist, vi)
        hv, ts, hd, hdist = vi[sel], ti[sel], d[sel], dist[sel]
        side = dot(hd, self.normal[ts])
        side = np.where(np.abs(side) <= 1e-9 * hdist, 0.0, side)  # in a face's plane beside it: in front
        if self.has_open_edges:  # beside an open edge: never inside
            side = np.where(beside_open_edge(w[sel], self.open_edges[ts]), np.abs(side), side)
        signed = np.where(side >= 0, hdist, -hdist)
        clearance = radius[hv] + self.thickness[ts]
        pen = clearance - signed
        hit = pen > 0
        if not hit.any():
            return x, 0, 0.0
        hv, ts, hd, hdist, side, clearance = hv[hit], ts[hit], hd[hit], hdist[hit], side[hit], clearance[hit]
        direction = np.where(((side >= 0) & (hdist > 1e-12))[:, None], hd / np.maximum(hdist, 1e-300)[:, None],
                             self.normal[ts])
        x[idx[hv]] = q[sel][hit] + clearance[:, None] * direction
        return x, int(len(hv)), float(pen[hit].max())
