"""Contact of a shell with collider meshes, the ground and itself (course notes ch. 5 §6.1 "collision
detection and response"; response in the style of Bridson et al. 2002: position push-out plus an
inelastic, Coulomb-frictional velocity projection).

Everything is vectorised over vertex–triangle candidate pairs:

* candidates from a ``scipy.spatial.cKDTree`` over triangle centroids (colliders: built once, or once
  per step for animated ones; self-collision: once per step), queried with the ``k`` nearest
  centroids within the largest triangle reach — so collider triangles much larger than the rest are
  subdivided once at construction (:func:`subdivide_large_triangles`, a linear map that animated
  colliders reuse) to keep the nearest-centroid query exact;
* :func:`closest_points_barycentric` — point–triangle closest points with barycentric weights
  (Voronoi regions, Ericson, *Real-Time Collision Detection* §5.1.5), all pairs at once;
* a vertex closer than ``clearance = sheet thickness + collider thickness`` to a collider, on the side
  it came from, is put back at the clearance along the contact normal; its relative normal velocity
  and acceleration into the collider are removed (inelastic) and the tangential ones reduced by
  ``μ ×`` what was removed (Coulomb: sticking when the tangential part is smaller); the tangential
  displacement of the step is limited the same way by ``μ ×`` the push-out depth, so a sheet on a
  slope sticks exactly when ``μ ≥ tan(slope)``.

Units: m, s; friction coefficients are dimensionless.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from .forces import scatter_vectors

__all__ = [
    "closest_points_barycentric",
    "subdivide_large_triangles",
    "ShellColliders",
    "apply_contact_response",
    "ground_contacts",
    "SelfCollision",
]


def _dot(a, b):
    return np.einsum("ij,ij->i", a, b)


def closest_points_barycentric(p, a, b, c):
    """Closest points on triangles ``(a, b, c)`` to ``p`` (all ``(K, 3)``).

    Returns ``(q (K, 3), weights (K, 3))`` with ``q = w0 a + w1 b + w2 c``, ``w ≥ 0``, ``Σw = 1``.
    """
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = _dot(ab, ap), _dot(ac, ap)
    bp = p - b
    d3, d4 = _dot(ab, bp), _dot(ac, bp)
    cp = p - c
    d5, d6 = _dot(ab, cp), _dot(ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    denom = va + vb + vc

    def safe(z):
        return np.where(np.abs(z) > 1e-300, z, 1.0)

    v = vb / safe(denom)
    w = vc / safe(denom)
    w0, w1, w2 = 1.0 - v - w, v, w
    # edge regions (vertex regions below override them)
    t_ab = np.clip(d1 / safe(d1 - d3), 0.0, 1.0)
    m = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
    w0, w1, w2 = np.where(m, 1 - t_ab, w0), np.where(m, t_ab, w1), np.where(m, 0.0, w2)
    t_ac = np.clip(d2 / safe(d2 - d6), 0.0, 1.0)
    m = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
    w0, w1, w2 = np.where(m, 1 - t_ac, w0), np.where(m, 0.0, w1), np.where(m, t_ac, w2)
    t_bc = np.clip((d4 - d3) / safe((d4 - d3) + (d5 - d6)), 0.0, 1.0)
    m = (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0)
    w0, w1, w2 = np.where(m, 0.0, w0), np.where(m, 1 - t_bc, w1), np.where(m, t_bc, w2)
    m = (d1 <= 0) & (d2 <= 0)
    w0, w1, w2 = np.where(m, 1.0, w0), np.where(m, 0.0, w1), np.where(m, 0.0, w2)
    m = (d3 >= 0) & (d4 <= d3)
    w0, w1, w2 = np.where(m, 0.0, w0), np.where(m, 1.0, w1), np.where(m, 0.0, w2)
    m = (d6 >= 0) & (d5 <= d6)
    w0, w1, w2 = np.where(m, 0.0, w0), np.where(m, 0.0, w1), np.where(m, 1.0, w2)
    weights = np.stack([w0, w1, w2], axis=1)
    q = w0[:, None] * a + w1[:, None] * b + w2[:, None] * c
    return q, weights


def subdivide_large_triangles(vertices, faces, max_edge: float, max_levels: int = 12):
    """Split triangles (4-to-1 at edge midpoints, repeatedly) until no edge is longer than ``max_edge``.

    Returns ``(map (V', V) csr, faces' (T', 3), parent (T',))``: the new vertices are ``map @ vertices``
    (so an animated collider maps its frames with the same matrix), ``parent`` the original triangle
    of every new one. Midpoints are not shared between neighbours (the surface is the same).
    """
    v = np.asarray(vertices, float)
    f = np.asarray(faces, np.int64)
    n0 = len(v)
    W = sp.identity(n0, format="csr")
    parent = np.arange(len(f))
    for _ in range(max_levels):
        p = W @ v
        e = np.stack([p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 1]], p[f[:, 0]] - p[f[:, 2]]], axis=1)
        big = np.linalg.norm(e, axis=2).max(axis=1) > max_edge
        if not big.any():
            break
        fb = f[big]
        k = len(fb)
        base = W.shape[0]
        m01, m12, m20 = base + np.arange(k), base + k + np.arange(k), base + 2 * k + np.arange(k)
        pairs = np.concatenate([fb[:, [0, 1]], fb[:, [1, 2]], fb[:, [2, 0]]])  # (3k, 2)
        rows = np.repeat(np.arange(3 * k), 2)
        half = sp.csr_matrix((np.full(6 * k, 0.5), (rows, pairs.ravel())), shape=(3 * k, W.shape[0]))
        W = sp.vstack([W, half @ W], format="csr")
        new = np.concatenate([
            np.stack([fb[:, 0], m01, m20], 1), np.stack([m01, fb[:, 1], m12], 1),
            np.stack([m20, m12, fb[:, 2]], 1), np.stack([m01, m12, m20], 1)])
        f = np.concatenate([f[~big], new])
        parent = np.concatenate([parent[~big], np.tile(parent[big], 4)])
    return W, f, parent


class ShellColliders:
    """Triangle meshes a shell collides with (Blender objects with a Collision modifier), closed or open.

    Parameters
    ----------
    vertices : ``(V, 3)`` m, all colliders in one soup (world space).
    faces : ``(T, 3)`` int triangles; their winding gives the outside (the normal side).
    thickness : outer thickness in m, scalar or ``(T,)`` (Blender's "thickness outer").
    friction : Coulomb coefficient, scalar or ``(T,)``; ``None`` = the simulation's ``friction``.

    A sheet vertex is in contact with a triangle when it is nearer than the clearance (sheet + collider
    thickness) on the side it came from (the side of the triangle's plane at the step's start), so a
    vertex that crosses an open surface in one step is caught and one that stays behind it is left
    alone; each vertex is tested against its nearest triangle. Call :meth:`set_vertices` to move the
    colliders (same triangles).
    """

    def __init__(self, vertices, faces, thickness=0.0, friction=None):
        v = np.asarray(vertices, float)
        f = np.asarray(faces, np.int64)
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
            raise ValueError("collider vertices must be (V, 3) and faces (T, 3)")
        if len(f) == 0:
            raise ValueError("a collider needs at least one triangle")
        if not np.isfinite(v).all():
            raise ValueError("collider vertices have NaN or infinite coordinates")
        if f.min() < 0 or f.max() >= len(v):
            raise ValueError("collider faces index vertices that do not exist")
        T = len(f)
        th = np.broadcast_to(np.asarray(thickness, float), (T,)).copy()
        if not np.isfinite(th).all() or (th < 0).any():
            raise ValueError("collider thickness must be finite and not negative")
        self.own_friction = friction is not None
        mu = np.zeros(T) if friction is None else np.broadcast_to(np.asarray(friction, float), (T,)).copy()
        if not np.isfinite(mu).all() or (mu < 0).any():
            raise ValueError("collider friction must be finite and not negative")
        # drop degenerate triangles, then subdivide the ones much larger than the typical triangle
        a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
        area2 = np.linalg.norm(np.cross(b - a, c - a), axis=1)
        keep = area2 > 1e-20 * max(float(area2.max()), 1e-300)
        if not keep.any():
            raise ValueError("every collider triangle has zero area")
        f, th, mu = f[keep], th[keep], mu[keep]
        edges = np.linalg.norm(np.stack([v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 1]],
                                         v[f[:, 0]] - v[f[:, 2]]], 1), axis=2).max(axis=1)
        self.n_input_vertices = len(v)
        self.map, self.faces, parent = subdivide_large_triangles(v, f, 3.0 * float(np.median(edges)))
        self.thickness = th[parent]
        self.friction = mu[parent]
        self.k_nearest = int(min(12, len(self.faces)))
        self._prev = None
        self.set_vertices(v)
        self._prev = self._state()

    def _state(self):
        return (self.a, self.b, self.c, self.normal)

    def set_vertices(self, vertices, keep_previous: bool = True) -> None:
        """Move the colliders to ``vertices`` ``(V, 3)`` (the input vertex order); the old placement is
        kept as the step's start for the side test and the collider velocity."""
        v = np.asarray(vertices, float)
        if v.shape != (self.n_input_vertices, 3):
            raise ValueError(f"collider vertices must be ({self.n_input_vertices}, 3)")
        if not np.isfinite(v).all():
            raise ValueError("collider vertices have NaN or infinite coordinates")
        if keep_previous and self._prev is not None:
            self._prev = self._state()
        p = self.map @ v
        self.points = p
        self.a, self.b, self.c = p[self.faces[:, 0]], p[self.faces[:, 1]], p[self.faces[:, 2]]
        n = np.cross(self.b - self.a, self.c - self.a)
        self.normal = n / np.maximum(np.linalg.norm(n, axis=1), 1e-300)[:, None]
        centroid = (self.a + self.b + self.c) / 3.0
        self.reach = float(np.max(np.linalg.norm(np.stack([self.a, self.b, self.c]) - centroid, axis=2)))
        self.lower = p.min(axis=0)
        self.upper = p.max(axis=0)
        self.tree = cKDTree(centroid)

    def contacts(self, x_prev, x, movable, sheet_thickness: float, dt: float, default_friction: float):
        """Contact data for the sheet vertices at ``x`` ``(n, 3)`` (step start ``x_prev``).

        Returns ``(vertex ids, contact points on the offset surface (k, 3), normals (k, 3), push depth
        (k,), collider velocity (k, 3), friction (k,))``; one (the deepest) contact per vertex.
        """
        clearance_max = sheet_thickness + float(self.thickness.max())
        # a vertex may have gone in by as much as it moved this step
        travel = float(np.sqrt(np.max(np.einsum("ij,ij->i", x - x_prev, x - x_prev), initial=0.0)))
        bound = self.reach + clearance_max + travel
        lo, hi = self.lower - bound, self.upper + bound
        near = movable & np.all((x >= lo) & (x <= hi), axis=1)
        idx = np.flatnonzero(near)
        empty = (np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros((0, 3)), np.zeros(0))
        if len(idx) == 0:
            return empty
        k = self.k_nearest
        dist, tri = self.tree.query(x[idx], k=k, distance_upper_bound=bound)
        dist, tri = dist.reshape(len(idx), k), tri.reshape(len(idx), k)
        ok = np.isfinite(dist)
        vi = np.broadcast_to(np.arange(len(idx))[:, None], ok.shape)[ok]
        ti = tri[ok]
        if len(ti) == 0:
            return empty
        p = x[idx[vi]]
        q, w = closest_points_barycentric(p, self.a[ti], self.b[ti], self.c[ti])
        d = p - q
        dist = np.linalg.norm(d, axis=1)
        nrm = self.normal[ti]
        side = _dot(d, nrm)
        signed = np.where(side >= 0, dist, -dist)
        clearance = sheet_thickness + self.thickness[ti]
        # the side the vertex came from: the triangle's plane at the step's start
        pa, _, _, pn = self._prev
        prev_side = _dot(x_prev[idx[vi]] - pa[ti], pn[ti])
        came_from_front = prev_side >= -clearance
        pen = clearance - signed
        # per vertex the nearest triangle (the contact feature), then penetration on it
        cand = np.flatnonzero(came_from_front)
        if len(cand) == 0:
            return empty
        order = np.lexsort((dist[cand], vi[cand]))
        cand = cand[order]
        cv = vi[cand]
        first = np.concatenate([[True], cv[1:] != cv[:-1]])
        sel = cand[first]
        sel = sel[pen[sel] > 0]
        if len(sel) == 0:
            return empty
        direction = np.where(((side[sel] > 0) & (dist[sel] > 1e-12 * clearance[sel]))[:, None],
                             d[sel] / np.maximum(dist[sel], 1e-300)[:, None], nrm[sel])
        target = q[sel] + clearance[sel][:, None] * direction
        # collider velocity at the contact point
        pa0, pb0, pc0, _ = self._prev
        ws = w[sel]
        ts = ti[sel]
        old = ws[:, :1] * pa0[ts] + ws[:, 1:2] * pb0[ts] + ws[:, 2:] * pc0[ts]
        vel = (q[sel] - old) / dt
        mu = self.friction[ts] if self.own_friction else np.full(len(sel), float(default_friction))
        depth = _dot(target - x[idx[vi[sel]]], direction)
        return idx[vi[sel]], target, direction, np.maximum(depth, 0.0), vel, mu


def ground_contacts(x, movable, height: float, sheet_thickness: float, default_friction: float):
    """Contacts with the plane ``z = height`` (normal +z): same tuple as :meth:`ShellColliders.contacts`."""
    level = height + sheet_thickness
    idx = np.flatnonzero(movable & (x[:, 2] < level))
    k = len(idx)
    target = x[idx].copy()
    depth = level - target[:, 2]
    target[:, 2] = level
    normal = np.tile([0.0, 0.0, 1.0], (k, 1))
    return idx, target, normal, depth, np.zeros((k, 3)), np.full(k, float(default_friction))


def apply_contact_response(x_prev, x, v, a, contact, dt: float):
    """Push contact vertices out and project their velocity, acceleration and step displacement.

    ``contact`` is the tuple of :meth:`ShellColliders.contacts`. In place on ``x``, ``v``, ``a``
    ``(n, 3)``; returns the number of vertices moved. Per contact vertex with normal ``n``, push depth
    ``δ``, collider velocity ``u`` and coefficient ``μ``:

    * position ← the contact point; the tangential part ``d_t`` of the step's displacement relative to
      the collider is scaled by ``max(0, 1 − μ δ / |d_t|)`` (static friction holds it when
      ``|d_t| ≤ μ δ``);
    * velocity relative to the collider: the normal part into the collider ``w = min(v·n, 0)`` is
      removed, the tangential part scaled by ``max(0, 1 − μ|w|/|v_t|)``;
    * acceleration: the same projection (this stands for the contact force in Newmark's stored
      acceleration, so a resting vertex is not pushed into the collider by the next predictor).
    """
    idx, target, normal, depth, cvel, mu = contact
    if len(idx) == 0:
        return 0

    def friction_project(vec, nrm, mu_):
        vn = _dot(vec, nrm)
        into = np.minimum(vn, 0.0)
        vec = vec - into[:, None] * nrm
        vt = vec - _dot(vec, nrm)[:, None] * nrm
        vt_norm = np.linalg.norm(vt, axis=1)
        budget = mu_ * np.abs(into)
        scale = np.where(vt_norm > budget, 1.0 - budget / np.maximum(vt_norm, 1e-300), 0.0)
        return vec - (1.0 - scale)[:, None] * vt

    # position: contact point, then friction on the tangential displacement of the step relative to
    # the collider's own motion
    d = target - x_prev[idx] - cvel * dt
    rel = d - _dot(d, normal)[:, None] * normal
    rel_norm = np.linalg.norm(rel, axis=1)
    budget = mu * depth
    scale = np.where(rel_norm > budget, 1.0 - budget / np.maximum(rel_norm, 1e-300), 0.0)
    x[idx] = target - (1.0 - scale)[:, None] * rel
    v[idx] = friction_project(v[idx] - cvel, normal, mu) + cvel
    a[idx] = friction_project(a[idx], normal, mu)
    return int(len(idx))


class SelfCollision:
    """Vertex–triangle self-contact of one sheet between elements that do not touch at rest.

    Pairs come from a cKDTree over the current face centroids (one per step); a pair is skipped when
    the vertex is a corner of the triangle or lies within ``2 × thickness`` of it in the rest shape
    (neighbours that touch by construction). A pair closer than ``thickness`` on the side the vertex
    was at the step's start is separated: vertex and triangle corners move along the triangle normal,
    weighted by inverse mass (pinned = 0) and barycentric weights, so the gap is exactly ``thickness``
    (Jacobi passes, corrections averaged per vertex); their relative normal velocity is then removed
    (inelastic, mass-weighted, frictionless).
    """

    def __init__(self, rest_vertices, faces, inverse_mass, thickness: float, iterations: int = 4):
        self.rest = np.asarray(rest_vertices, float)
        self.faces = np.asarray(faces, np.int64)
        self.inverse_mass = np.asarray(inverse_mass, float)
        self.thickness = float(thickness)
        self.iterations = int(iterations)
        self.k = int(min(12, len(self.faces)))

    def _pairs(self, x, x_prev):
        f = self.faces
        p0, p1, p2 = x[f[:, 0]], x[f[:, 1]], x[f[:, 2]]
        cen = (p0 + p1 + p2) / 3.0
        reach = float(np.max(np.linalg.norm(np.stack([p0, p1, p2]) - cen, axis=2)))
        tree = cKDTree(cen)
        dist, tri = tree.query(x, k=self.k, distance_upper_bound=reach + self.thickness)
        dist, tri = dist.reshape(len(x), self.k), tri.reshape(len(x), self.k)
        ok = np.isfinite(dist)
        vi = np.broadcast_to(np.arange(len(x))[:, None], ok.shape)[ok]
        ti = tri[ok]
        corner = (f[ti] == vi[:, None]).any(axis=1)
        vi, ti = vi[~corner], ti[~corner]
        if len(vi) == 0:
            return vi, ti, None
        r = self.rest
        _, rw = closest_points_barycentric(r[vi], r[f[ti, 0]], r[f[ti, 1]], r[f[ti, 2]])
        rq = rw[:, :1] * r[f[ti, 0]] + rw[:, 1:2] * r[f[ti, 1]] + rw[:, 2:] * r[f[ti, 2]]
        far = np.linalg.norm(r[vi] - rq, axis=1) > 2.0 * self.thickness
        vi, ti = vi[far], ti[far]
        # side at the step's start
        a, b, c = x_prev[f[ti, 0]], x_prev[f[ti, 1]], x_prev[f[ti, 2]]
        nrm = np.cross(b - a, c - a)
        q, _ = closest_points_barycentric(x_prev[vi], a, b, c)
        side = np.sign(_dot(x_prev[vi] - q, nrm))
        side[side == 0] = 1.0
        return vi, ti, side

    def resolve(self, x_prev, x, v) -> int:
        """Separate close pairs in place on ``x`` and ``v`` ``(n, 3)``; returns the number of pairs fixed."""
        vi, ti, side = self._pairs(x, x_prev)
        if len(vi) == 0:
            return 0
        f = self.faces
        n = len(x)
        wm = self.inverse_mass
        fixed = 0
        reach_back = np.linalg.norm(x[vi] - x_prev[vi], axis=1) + 2.0 * self.thickness
        for it in range(self.iterations):
            a, b, c = x[f[ti, 0]], x[f[ti, 1]], x[f[ti, 2]]
            q, bw = closest_points_barycentric(x[vi], a, b, c)
            nrm = np.cross(b - a, c - a)
            nrm /= np.maximum(np.linalg.norm(nrm, axis=1), 1e-300)[:, None]
            nrm *= side[:, None]
            rel = x[vi] - q
            gap = _dot(rel, nrm)
            lateral = np.linalg.norm(rel - gap[:, None] * nrm, axis=1)
            # near the triangle (not beside it), and not deeper behind it than the vertex moved
            hit = (gap < self.thickness) & (lateral <= self.thickness) & (gap > -reach_back)
            if it == 0:
                fixed = int(hit.sum())
            if not hit.any():
                break
            h = np.flatnonzero(hit)
            verts = np.concatenate([vi[h], f[ti[h], 0], f[ti[h], 1], f[ti[h], 2]])
            beta = np.concatenate([np.ones(len(h)), -bw[h, 0], -bw[h, 1], -bw[h, 2]])
            wsum = wm[vi[h]] + (bw[h] ** 2 * wm[f[ti[h]]]).sum(axis=1)
            lam = np.where(wsum > 0, (self.thickness - gap[h]) / np.where(wsum > 0, wsum, 1.0), 0.0)
            corr = (np.tile(lam, 4) * beta * wm[verts])[:, None] * np.tile(nrm[h], (4, 1))
            count = np.bincount(verts, (wm[verts] > 0).astype(float), n)
            x += scatter_vectors(verts, corr, n) / np.maximum(count, 1.0)[:, None]
            # inelastic normal velocity
            vrel = v[vi[h]] - (bw[h, :1] * v[f[ti[h], 0]] + bw[h, 1:2] * v[f[ti[h], 1]] + bw[h, 2:] * v[f[ti[h], 2]])
            vn = _dot(vrel, nrm[h])
            mu = np.where(wsum > 0, np.minimum(vn, 0.0) / np.where(wsum > 0, wsum, 1.0), 0.0)
            dv = (np.tile(-mu, 4) * beta * wm[verts])[:, None] * np.tile(nrm[h], (4, 1))
            v += scatter_vectors(verts, dv, n) / np.maximum(count, 1.0)[:, None]
        return fixed
