"""Contact of a shell with collider meshes, the ground and itself (course notes ch. 5 §6.1 "collision
detection and response").

Two responses:

* **inside the implicit step** (the default with Newmark or backward Euler): :class:`ContactPotential`
  adds energies of the positions to the step's incremental potential, so Newton's line search and
  Jacobian see the contact — a C² one-sided penalty on the signed distance to the nearest candidate
  collider triangle (:func:`point_triangle_distance`, :func:`contact_penalty`) or the height above the
  ground, and IPC's lagged, smoothed Coulomb friction potential (Li et al. 2020, "Incremental Potential
  Contact", §5: normal forces frozen at the step's start, tangent plane frozen, smoothing ``f0``), with
  candidates from a cKDTree once per step (:func:`build_contact_potential`) and an inelastic velocity
  filter after the solve (:meth:`ContactPotential.filter_response`);
* **after the step by projection** (explicit integration, self-collision, and the safety net for a vertex
  that ends behind a collider surface), in the style of Bridson et al. 2002: position push-out plus an
  inelastic, Coulomb-frictional velocity projection — cheap, but on a stiff membrane the push-out
  stretches the sheet and injects energy (measured: a cotton drape thrown to z ≈ 2.5 m).

The projection is vectorised over vertex–triangle candidate pairs:

* candidates from a ``scipy.spatial.cKDTree`` over triangle centroids (colliders: built once, or once
  per step for animated ones; self-collision: once per step): every triangle whose centroid lies within
  the largest triangle reach plus the contact distance (:func:`candidate_pairs`, complete, so the
  nearest triangle is always among them); collider triangles much larger than the typical one — by
  edge length or by area, so the long thin side triangles of a Blender cylinder count — are subdivided
  once at construction (:func:`subdivide_large_triangles`, a linear map that animated colliders reuse)
  to keep that reach, and with it the candidate count, small;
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
    "beside_open_edge",
    "open_triangle_edges",
    "first_minimum_per_group",
    "point_triangle_distance",
    "ContactPotential",
    "build_contact_potential",
    "subdivide_large_triangles",
    "candidate_pairs",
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


def subdivide_large_triangles(vertices, faces, max_edge: float, max_levels: int = 32):
    """Split triangles until no edge is longer than ``max_edge`` (the surface stays the same).

    A needle (two long sides and a short one, like the 0.8 m × 1.6 mm side triangles of a Blender
    cylinder) is cut across its length into a strip of ``2k − 1`` pieces, its long sides in ``k`` equal
    parts; a cap (one side much longer than the others) is halved across its longest side; any other big
    triangle is split 4-to-1 at its edge midpoints; repeatedly.

    Returns ``(map (V', V) csr, faces' (T', 3), parent (T',))``: the new vertices are ``map @ vertices``
    (so an animated collider maps its frames with the same matrix), ``parent`` the original triangle
    of every new one. New vertices are not shared between neighbours (T-junctions; same surface).
    """
    v = np.asarray(vertices, float)
    f = np.asarray(faces, np.int64)
    W = sp.identity(len(v), format="csr")
    parent = np.arange(len(f))
    for _ in range(max_levels):
        p = W @ v
        e = np.stack([p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 1]], p[f[:, 0]] - p[f[:, 2]]], axis=1)
        length = np.linalg.norm(e, axis=2)  # side j runs from corner j to corner j + 1
        srt = np.sort(length, axis=1)
        big = srt[:, 2] > max_edge
        if not big.any():
            break
        needle = big & (srt[:, 0] < 0.5 * srt[:, 1])
        cap = big & ~needle & (srt[:, 2] > 1.5 * srt[:, 1])
        quad = big & ~needle & ~cap
        rows_w, cols_w, vals_w = [], [], []  # new vertices as combinations of the current ones
        new_faces, new_parents = [], []
        base = W.shape[0]

        def add_points(a, b, t):
            nonlocal base
            ids = base + np.arange(len(a))
            rows_w.append(np.repeat(ids - W.shape[0], 2))
            cols_w.append(np.stack([a, b], 1).ravel())
            vals_w.append(np.stack([1.0 - t, t], 1).ravel())
            base += len(a)
            return ids

        fq = f[quad]
        if len(fq):
            m01 = add_points(fq[:, 0], fq[:, 1], np.full(len(fq), 0.5))
            m12 = add_points(fq[:, 1], fq[:, 2], np.full(len(fq), 0.5))
            m20 = add_points(fq[:, 2], fq[:, 0], np.full(len(fq), 0.5))
            new_faces += [np.stack([fq[:, 0], m01, m20], 1), np.stack([m01, fq[:, 1], m12], 1),
                          np.stack([m20, m12, fq[:, 2]], 1), np.stack([m01, m12, m20], 1)]
            new_parents.append(np.tile(parent[quad], 4))
        fc = f[cap]
        if len(fc):
            j = length[cap].argmax(axis=1)
            r = np.arange(len(fc))
            c0, c1, c2 = fc[r, j], fc[r, (j + 1) % 3], fc[r, (j + 2) % 3]
            mid = add_points(c0, c1, np.full(len(fc), 0.5))
            new_faces += [np.stack([c0, mid, c2], 1), np.stack([mid, c1, c2], 1)]
            new_parents.append(np.tile(parent[cap], 2))
        fn = f[needle]
        if len(fn):
            j = length[needle].argmin(axis=1)  # the short side j: the apex is corner j + 2
            r = np.arange(len(fn))
            apex, b, c = fn[r, (j + 2) % 3], fn[r, j], fn[r, (j + 1) % 3]  # (apex, b, c) keeps the winding
            parts = np.ceil(srt[needle, 2] / max_edge).astype(np.int64)
            for k in np.unique(parts):  # a few distinct counts
                sel = parts == k
                a_, b_, c_ = apex[sel], b[sel], c[sel]
                cnt = len(a_)
                P = [a_] + [add_points(a_, b_, np.full(cnt, i / k)) for i in range(1, k)] + [b_]
                Q = [a_] + [add_points(a_, c_, np.full(cnt, i / k)) for i in range(1, k)] + [c_]
                tris = [np.stack([a_, P[1], Q[1]], 1)]
                for i in range(1, k):
                    tris += [np.stack([P[i], P[i + 1], Q[i + 1]], 1), np.stack([P[i], Q[i + 1], Q[i]], 1)]
                new_faces += tris
                new_parents.append(np.tile(parent[needle][sel], 2 * k - 1))
        if rows_w:
            rows = np.concatenate(rows_w)
            add = sp.csr_matrix((np.concatenate(vals_w), (rows, np.concatenate(cols_w))),
                                shape=(base - W.shape[0], W.shape[0]))
            W = sp.vstack([W, add @ W], format="csr")
        f = np.concatenate([f[~big]] + new_faces)
        parent = np.concatenate([parent[~big]] + new_parents)
    return W, f, parent


def beside_open_edge(weights: np.ndarray, open_edges: np.ndarray | None) -> np.ndarray:
    """``(K,)`` bool: whether the closest point of weights ``(K, 3)`` (:func:`closest_points_barycentric`) lies
    on an open edge of its triangle — on such an edge (side ``k`` from corner ``k`` to ``k + 1``, flagged in
    ``open_edges`` ``(K, 3)``) or at a corner of one — so that the point is *beside* the surface, where the
    side of the triangle's plane means nothing (below an open plane's level beyond its edge is not inside)."""
    if open_edges is None:
        return np.zeros(len(weights), bool)
    nonzero = weights > 0
    count = nonzero.sum(axis=1)
    rows = np.arange(len(weights))
    zero_corner = np.argmin(nonzero, axis=1)  # on an edge: the corner it is opposite
    on_edge = (count == 2) & open_edges[rows, (zero_corner + 1) % 3]
    corner = np.argmax(nonzero, axis=1)  # at a corner: the sides from and to it
    at_corner = (count == 1) & (open_edges[rows, corner] | open_edges[rows, (corner + 2) % 3])
    return on_edge | at_corner


def open_triangle_edges(vertices, faces, subdivision=None, sub_faces=None, parent=None, weld=1e-9) -> np.ndarray:
    """``(T', 3)`` bool: side ``k`` (corner ``k`` to ``k + 1``) of each triangle of ``sub_faces`` lies on an open
    edge of the mesh ``(vertices, faces)`` — an edge of one face only, vertices welded within ``weld`` of
    the bounding box (a mesh split at its UV seams is still closed) — which ``subdivision`` (the map of
    :func:`subdivide_large_triangles`, its T-junctions included) and ``parent`` relate it to; without them,
    of ``faces`` themselves."""
    v = np.asarray(vertices, float)
    f = np.asarray(faces, np.int64)
    if sub_faces is None:
        sub_faces, parent = f, np.arange(len(f))
    scale = max(float(np.ptp(v, axis=0).max()), 1e-300) * weld
    _, welded = np.unique(np.round(v / scale), axis=0, return_inverse=True)
    welded = welded.ravel()
    wf = welded[f]
    sides = np.sort(np.stack([wf[:, [0, 1]], wf[:, [1, 2]], wf[:, [2, 0]]], axis=1), axis=2)  # (T, 3, 2)
    keys = sides[..., 0] * (len(v) + 1) + sides[..., 1]
    _, inverse, counts = np.unique(keys.ravel(), return_inverse=True, return_counts=True)
    open_parent = (counts[inverse] == 1).reshape(-1, 3) & (sides[..., 0] != sides[..., 1])
    sub_faces = np.asarray(sub_faces, np.int64)
    parent = np.asarray(parent, np.int64)
    corners = f[parent]  # (T', 3) the parent's input vertices
    out = np.zeros(sub_faces.shape, bool)
    whole = np.all(sub_faces == corners, axis=1)  # triangles the subdivision left as they were
    out[whole] = open_parent[parent[whole]]
    pieces = np.flatnonzero(~whole)
    if len(pieces):
        # a side of a piece lies on its parent's side opposite corner m when both its ends weigh 0 on corner m
        W = sp.csr_matrix(subdivision)
        rows = np.repeat(sub_faces[pieces], 3, axis=1).ravel()
        weights = np.asarray(W[rows, np.tile(corners[pieces], (1, 3)).ravel()]).reshape(-1, 3, 3)
        zero = weights == 0.0  # [piece corner i, parent corner m]
        for k in range(3):
            both = zero[:, k, :] & zero[:, (k + 1) % 3, :]  # the parent corners both ends of side k avoid
            for m in range(3):
                out[pieces, k] |= both[:, m] & open_parent[parent[pieces], (m + 1) % 3]
    return out


def _first_minimum_per_group(values: np.ndarray, groups: np.ndarray) -> np.ndarray:
    """Per run of equal ``groups`` (sorted, ``(K,)``) the index of its smallest ``values`` entry, the first one
    among equals — what a stable sort by ``(group, value)`` puts first, without the sort."""
    starts = np.flatnonzero(np.concatenate([[True], groups[1:] != groups[:-1]]))
    lowest = np.minimum.reduceat(values, starts)
    run = np.cumsum(np.concatenate([[False], groups[1:] != groups[:-1]]))  # run number of each entry
    hit = np.flatnonzero(values == lowest[run])
    return hit[np.concatenate([[True], run[hit][1:] != run[hit][:-1]])]


first_minimum_per_group = _first_minimum_per_group  # (public name, for the rods' colliders)


def candidate_pairs(tree: cKDTree, points, bound):
    """Every (point, triangle) pair whose centroid (the points of ``tree``) is within ``bound`` of the point.

    ``points`` ``(P, 3)``; ``bound`` m, a number or one per point ``(P,)``; returns ``(point index (K,),
    triangle index (K,))`` sorted by point. With ``bound`` = the largest centroid-to-corner distance + the
    contact distance, every triangle that comes within the contact distance of a point is in it (a
    nearest-``k`` query is not: the centroids of long triangles lie far from the part of them that is
    near). Per-point bounds are searched in groups whose bounds lie within a factor √2 (each group with its
    largest), so one fast vertex does not widen the search of all the others (a cotton sheet falling onto
    a sphere, 6,400 vertices: 400K pairs per substep with the largest bound for all).
    """
    points = np.asarray(points, float)
    if len(points) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    bound = np.broadcast_to(np.asarray(bound, float), (len(points),))
    smallest = float(bound.min())
    if float(bound.max()) <= 1.2 * smallest:
        groups = [(np.arange(len(points)), float(bound.max()))]
    else:
        level = np.floor(2.0 * np.log2(bound / smallest)).astype(np.int64)
        order = np.argsort(level, kind="stable")
        cuts = np.flatnonzero(np.diff(level[order])) + 1
        groups = [(g, float(bound[g].max())) for g in np.split(order, cuts)]
    vi, ti = [], []
    for members, radius in groups:
        m = cKDTree(points[members]).sparse_distance_matrix(tree, radius, output_type="ndarray")
        if len(groups) > 1:  # keep each pair within its own point's bound
            m = m[m["v"] <= bound[members][m["i"]]]
        vi.append(members[m["i"]])
        ti.append(m["j"])
    vi, ti = np.concatenate(vi).astype(np.int64), np.concatenate(ti).astype(np.int64)
    order = np.argsort(vi, kind="stable")
    return vi[order], ti[order]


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
    vertex that crosses an open surface in one step is caught and one that stays behind it, or passes
    beside its edge, is left alone; each vertex is tested against its nearest triangle. Call
    :meth:`set_vertices` to move the colliders (same triangles).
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
        # one order for the same triangles however they come (each turned to start at its smallest
        # index, winding kept; then sorted): ties between equally near triangles, and so a chaotic
        # drape, do not depend on it (Blender's own UV sphere comes with its faces in another order
        # each run: the same scene baked differently)
        turn = (np.argmin(f, axis=1)[:, None] + np.arange(3)) % 3
        f = np.take_along_axis(f, turn, axis=1)
        order = np.lexsort((f[:, 2], f[:, 1], f[:, 0]))
        f, th, mu = f[order], th[order], mu[order]
        edges = np.linalg.norm(np.stack([v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 1]],
                                         v[f[:, 0]] - v[f[:, 2]]], 1), axis=2).max(axis=1)
        self.n_input_vertices = len(v)
        # the typical triangle: its median longest edge, or (if most triangles are long and thin, like a
        # cylinder's sides) the edge of an equilateral triangle of the mean area
        typical = min(float(np.median(edges)), float(np.sqrt(4.0 / np.sqrt(3.0) * 0.5 * area2[keep].mean())))
        self.map, self.faces, parent = subdivide_large_triangles(v, f, 3.0 * typical)
        self.open_edges = open_triangle_edges(v, f, self.map, self.faces, parent)  # (T', 3) sides on an open edge
        self.has_open_edges = bool(self.open_edges.any())
        self.thickness = th[parent]
        self.friction = mu[parent]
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
        # the largest displacement of a triangle corner since the step's start (m; 0 for a static collider)
        self.motion = 0.0 if self._prev is None else float(np.sqrt(max(
            float(np.max(np.einsum("ij,ij->i", now - start, now - start), initial=0.0))
            for now, start in zip((self.a, self.b, self.c), self._prev[:3]))))
        n = np.cross(self.b - self.a, self.c - self.a)
        self.normal = n / np.maximum(np.linalg.norm(n, axis=1), 1e-300)[:, None]
        centroid = (self.a + self.b + self.c) / 3.0
        self.centroid = centroid
        self.radius = np.max(np.linalg.norm(np.stack([self.a, self.b, self.c]) - centroid, axis=2), axis=0)  # (T,)
        self.reach = float(self.radius.max())
        self.lower = p.min(axis=0)
        self.upper = p.max(axis=0)
        self.tree = cKDTree(centroid)

    def contacts(self, x_prev, x, movable, sheet_thickness: float, dt: float, default_friction: float):
        """Contact data for the sheet vertices at ``x`` ``(n, 3)`` (step start ``x_prev``).

        Returns ``(vertex ids, contact points on the offset surface (k, 3), normals (k, 3), push depth
        (k,), collider velocity (k, 3), friction (k,))``; one (the deepest) contact per vertex.
        """
        clearance_max = sheet_thickness + float(self.thickness.max())
        # a vertex may have gone in by as much as it moved this step (each its own motion)
        travel = np.sqrt(np.einsum("ij,ij->i", x - x_prev, x - x_prev))  # (n,)
        bound = self.reach + clearance_max + travel
        near = movable & np.all((x >= self.lower - bound[:, None]) & (x <= self.upper + bound[:, None]), axis=1)
        idx = np.flatnonzero(near)
        empty = (np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros((0, 3)), np.zeros(0))
        if len(idx) == 0:
            return empty
        vi, ti = candidate_pairs(self.tree, x[idx], bound[idx])
        if len(ti) == 0:
            return empty
        # the side the vertex came from: the triangle's plane at the step's start
        pa, _, _, pn = self._prev
        clearance_all = sheet_thickness + self.thickness[ti]
        front = np.flatnonzero(_dot(x_prev[idx[vi]] - pa[ti], pn[ti]) >= -clearance_all)
        if len(front) == 0:
            return empty
        # per vertex the nearest front triangle (the contact feature): only the pairs whose centroid bound
        # |p − centroid| − radius does not exceed the distance to the front pair of smallest bound can be it
        # (same result as measuring them all; a drape: a fraction of the pairs measured)
        p_front = x[idx[vi[front]]]
        lower = np.linalg.norm(p_front - self.centroid[ti[front]], axis=1) - self.radius[ti[front]]
        seed = front[_first_minimum_per_group(lower, vi[front])]
        ps = x[idx[vi[seed]]]
        qs, _ = closest_points_barycentric(ps, self.a[ti[seed]], self.b[ti[seed]], self.c[ti[seed]])
        upper = np.full(len(idx), np.inf)
        upper[vi[seed]] = np.linalg.norm(ps - qs, axis=1)
        ub = upper[vi[front]]
        # and a contact's nearest triangle is within ``reach`` = clearance + the vertex's travel + the colliders'
        # largest motion this step (it is nearer than the clearance on the front side, or it went through a
        # front triangle within the step, which takes at least its distance in relative motion): farther
        # pairs need no measuring, and a vertex whose nearest triangle is beyond its reach is no contact —
        # one that went below an open collider's plane beside its edge, never within the clearance, was
        # taken for having gone through and pulled back onto the edge
        reach = clearance_max + self.motion + travel[idx]
        tolerance = 1e-9 * (ub + self.radius[ti[front]])
        keep = front[lower <= np.minimum(ub, reach[vi[front]]) + tolerance]
        vi, ti = vi[keep], ti[keep]
        p = x[idx[vi]]
        q, w = closest_points_barycentric(p, self.a[ti], self.b[ti], self.c[ti])
        d = p - q
        dist = np.linalg.norm(d, axis=1)
        nrm = self.normal[ti]
        # in the plane of a triangle beside it (a sheet's grid line right above a box's edge) is in front of it:
        # the round-off sign of d·n there had such a vertex, 10 cm above the edge, taken as one inside
        side = _dot(d, nrm)
        side = np.where(np.abs(side) <= 1e-9 * dist, 0.0, side)
        if self.has_open_edges:  # beside an open edge a vertex is never inside
            side = np.where(beside_open_edge(w, self.open_edges[ti]), 1.0, side)
        signed = np.where(side >= 0, dist, -dist)
        clearance = sheet_thickness + self.thickness[ti]
        pen = clearance - signed
        sel = _first_minimum_per_group(dist, vi)  # the nearest (first of equals, as a stable sort gives)
        sel = sel[(pen[sel] > 0) & (dist[sel] <= reach[vi[sel]] * (1.0 + 1e-9))]
        if len(sel) == 0:
            return empty
        direction = np.where(((side[sel] >= 0) & (dist[sel] > 1e-12 * clearance[sel]))[:, None],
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


# --- contact inside the implicit solve ------------------------------------------------------------

def point_triangle_distance(p, a, b, c, with_hessian=False, open_edges=None):
    """Signed distance from points ``p`` to triangles ``(a, b, c)`` (all ``(K, 3)``), with its derivatives in ``p``.

    Returns ``(d (K,), n (K, 3), weights (K, 3))`` and, if asked, the exact Hessian ``∇²d (K, 3, 3)``:
    ``d = s |p − q(p)|`` with ``q`` the closest point (weights of :func:`closest_points_barycentric`) and
    ``s = ±1`` the side of the triangle's plane (``N`` the unit normal of ``(b − a) × (c − a)``; ``+1`` in
    the plane), ``∇d = n = s (p − q)/|p − q|`` (the closest point's own motion is tangent to ``p − q``, so
    it drops out), ``∇²d = s (I − r̂ r̂ᵀ − P)/|p − q|`` with ``r̂ = (p − q)/|p − q|`` and ``P = ∂q/∂p`` the
    projector onto the closest feature's affine span: ``I − N Nᵀ`` over the face interior (so there
    ``d = N·(p − a)``, ``n = N``, ``∇²d = 0``), ``t tᵀ`` on an edge of direction ``t``, ``0`` at a corner.
    ``d`` is continuous except beside the triangle in its own plane (an open boundary), where ``s`` flips —
    unless ``open_edges`` ``(K, 3)`` (:func:`open_triangle_edges`) flags the sides on an open edge of the
    collider: beside those (:func:`beside_open_edge`) ``s = +1``, so a vertex below an open plane's level
    beyond its edge is outside, at its distance from the edge (a rounded edge), not inside.
    """
    q, w = closest_points_barycentric(p, a, b, c)
    r = p - q
    dist = np.linalg.norm(r, axis=1)
    N = np.cross(b - a, c - a)
    N /= np.maximum(np.linalg.norm(N, axis=1), 1e-300)[:, None]
    nonzero = w > 0
    count = nonzero.sum(axis=1)
    face = count == 3
    behind = _dot(r, N) < -1e-9 * dist  # (in its plane: in front)
    if open_edges is not None:
        behind &= ~beside_open_edge(w, open_edges)
    side = np.where(behind, -1.0, 1.0)
    safe = np.where(dist > 0, dist, 1.0)
    d = np.where(face, _dot(p - a, N), side * dist)
    n = np.where((face | (dist == 0))[:, None], N, (side / safe)[:, None] * r)
    if not with_hessian:
        return d, n, w
    K = len(p)
    eye = np.broadcast_to(np.eye(3), (K, 3, 3))
    P = np.zeros((K, 3, 3))
    edge = np.flatnonzero(count == 2)
    if len(edge):
        corners = np.stack([a[edge], b[edge], c[edge]], axis=1)  # (e, 3, 3)
        order = np.argsort(~nonzero[edge], axis=1, kind="stable")[:, :2]  # the two corners of the edge
        e0 = corners[np.arange(len(edge)), order[:, 0]]
        e1 = corners[np.arange(len(edge)), order[:, 1]]
        t = e1 - e0
        t /= np.maximum(np.linalg.norm(t, axis=1), 1e-300)[:, None]
        P[edge] = t[:, :, None] * t[:, None, :]
    rh = r / safe[:, None]
    H = (side / safe)[:, None, None] * (eye - rh[:, :, None] * rh[:, None, :] - P)
    H[face | (dist == 0)] = 0.0
    return d, n, w, H


def _mollified_friction(y, eps):
    """IPC's smoothed Coulomb profile (Li et al. 2020, eq. 15): ``f0(y)`` (energy per unit force), ``f1 = f0'``
    and ``f1(y)/y`` for tangential slips ``y ≥ 0`` (m) with smoothing length ``eps`` (m): ``f1`` rises from 0
    to 1 over ``[0, eps]`` (static friction as a stiff spring), then is 1 (kinetic friction)."""
    inside = y < eps
    yi = np.where(inside, y, 0.0)
    f0 = np.where(inside, -yi ** 3 / (3 * eps * eps) + yi * yi / eps + eps / 3.0, y)
    f1 = np.where(inside, -yi * yi / (eps * eps) + 2.0 * yi / eps, 1.0)
    f1_over_y = np.where(inside, -yi / (eps * eps) + 2.0 / eps, 1.0 / np.maximum(y, 1e-300))
    df1 = np.where(inside, -2.0 * yi / (eps * eps) + 2.0 / eps, 0.0)
    return f0, f1, f1_over_y, df1


def contact_penalty(gap, kappa, width):
    """The one-sided penalty ``ψ(g)`` of a gap ``g = d̂ − d`` (m, positive when the contact acts) with its
    first two derivatives ``(ψ, ψ', ψ'')`` (all ``(k,)``): 0 for ``g ≤ 0``, a cubic onset
    ``κ g³/(6w)`` over ``0 < g ≤ w`` (stiffness rising from 0 to ``κ``, so ``ψ`` is C² and Newton converges
    quadratically on a vertex that rests at the onset), then the quadratic ``κ (g²/2 − w g/2 + w²/6)``.
    ``κ`` N/m, ``w`` m."""
    g = np.maximum(gap, 0.0)
    w = np.maximum(width, 1e-300)
    onset = g <= w
    psi = np.where(onset, kappa * g ** 3 / (6.0 * w), kappa * (0.5 * g * g - 0.5 * w * g + w * w / 6.0))
    dpsi = np.where(onset, kappa * g * g / (2.0 * w), kappa * (g - 0.5 * w))
    ddpsi = np.where(onset, kappa * g / w, kappa)
    return psi, dpsi, ddpsi


class ContactPotential:
    """Contact of one implicit step as energies of the sheet's positions (ground plane and collider meshes).

    Built once per step (:func:`build_contact_potential`); the Newton solve of
    :class:`.integrators.ImplicitSolver` adds ``c_x h² (E_n + D_t)`` to its incremental potential and the
    Gauss–Newton Hessian to its Jacobian.

    * normal: one-sided penalty per contact vertex ``E_n = ψ(d̂ − d_i)`` (:func:`contact_penalty`: zero for
      ``d_i ≥ d̂``, a C² cubic onset over the band, then ``≈ ½ κ_i (d̂ − d_i)²``),
      with ``d_i`` the distance to the nearest candidate collider triangle (:func:`point_triangle_distance`;
      the distance to the union, C¹ outside a convex collider) or the height above the ground,
      ``d̂ = clearance + band`` (the penalty starts ``band`` before the clearance, so a vertex rests just
      outside the clearance; the onset width is the band), ``κ_i = stiffness_ratio · m_i / (c_x h²)`` (a vertex predicted a depth ``δ``
      beyond ``d̂`` is stopped at ``δ / (1 + stiffness_ratio)``);
    * friction: IPC's lagged dissipative potential ``D_t = Σ μ λ_i ε f0(|u_i|/ε)``-style
      (:func:`_mollified_friction`) of the tangential slip ``u_i = T_i (x_i − x_i⁰ − Δc_i)`` relative to the
      collider (``T_i = I − n_i n_iᵀ`` with the normal frozen at the step's start, ``Δc_i`` the collider's
      displacement there), ``λ_i = κ_i (d̂ − d_i)`` the normal force (N) of the current Newton iterate, frozen
      during each line search (:meth:`update_normal_forces`): the friction force never exceeds ``μ λ_i``;
    * the distance is signed over a triangle's interior (:func:`point_triangle_distance`), so an iterate
      that pushes a vertex through a collider face meets a growing penalty, not a hump it can pass.

    Attributes: ``vertices`` ``(k,)`` contact vertex ids (a vertex may hold a ground and a collider slot),
    per slot ``kappa`` N/m, ``d_hat`` m, ``mu``, ``normal0`` ``(k, 3)``, ``x0`` ``(k, 3)``, ``carry`` ``(k, 3)``
    (collider displacement over the step), ``collider_velocity`` ``(k, 3)`` m/s; ``normal_force`` ``(k,)`` N.
    """

    def __init__(self, n, ground, colliders, friction_eps):
        self.n = int(n)
        self.ground = ground        # dict of per-slot arrays (see build_contact_potential) or None
        self.coll = colliders       # the same, plus per-pair candidate triangles (pair_slot, a, b, c, N)
        self.eps = float(friction_eps)
        g_ids = np.zeros(0, np.int64) if ground is None else ground["vertices"]
        c_ids = np.zeros(0, np.int64) if colliders is None else colliders["vertices"]
        self.vertices = np.concatenate([g_ids, c_ids])
        self.n_ground = len(g_ids)
        self.normal_force = np.zeros(len(self.vertices))
        self._cache = None
        self._nearest_pair = None  # per collider slot: the pair of its nearest triangle at the last measurement
        self._measured = None  # per collider slot: (d_m, p_m, n_m) of its last measurement

    def __len__(self):
        return len(self.vertices)

    # --- per-slot geometry --------------------------------------------------------------------
    def _collider_distances(self, x, with_hessian=False):
        """Per collider slot: ``(d, n, H or None)`` for its nearest candidate triangle.

        Only the candidates that can be nearest are measured: a pair whose bound ``|p − centroid| − radius``
        (``radius`` the triangle's largest centroid-to-corner distance) exceeds the distance to the slot's
        nearest triangle of the last call cannot be (nor tie with) the nearest one. Same result as measuring
        every pair (tested); a cotton drape over 1,600 vertices: 8 % of the pairs measured, Newmark's contact
        Newton 2× faster.

        Nor are the slots that cannot act: one measured at ``d_m > 0`` from ``p_m`` is at least
        ``d_m − |p − p_m|`` away now (the distance to the triangles is 1-Lipschitz), so while that exceeds
        its ``d̂`` its penalty, force and stiffness are zero and it is not measured again (it returns that
        bound as ``d``, its last normal and a zero ``∇²d``). Of the line search's many evaluations, most
        slots of a sheet landing on a sphere are such (about 1,400 slots, 300 acting: frames 6–12 of a
        40 × 40 cotton drape with Newmark 1.4–1.9× faster, 24 frames 1.25–1.4×, the last state the same bit
        for bit); results are unchanged, except for a slot whose side would flip
        beside an open boundary (see :func:`point_triangle_distance`) while it is farther than ``d̂``: it
        stays without the penalty that flip would have switched on."""
        c = self.coll
        ps = c["pair_slot"]
        if "radius" not in c:  # per pair, once
            centroid = (c["a"] + c["b"] + c["c"]) / 3.0
            c["centroid"] = centroid
            c["radius"] = np.max(np.linalg.norm(np.stack([c["a"], c["b"], c["c"]]) - centroid, axis=2), axis=0)
            c["first_pair"] = np.flatnonzero(np.concatenate([[True], ps[1:] != ps[:-1]]))  # pairs grouped by slot
        k = len(c["vertices"])
        pos = x[c["vertices"]]  # (k, 3)
        d_out = np.empty(k)
        n_out = np.empty((k, 3))
        measured = self._measured
        if measured is None:
            need = np.arange(k)
        else:
            d_m, p_m, n_m = measured
            bound_now = d_m - np.linalg.norm(pos - p_m, axis=1)
            idle = bound_now > c["d_hat"]
            d_out[idle], n_out[idle] = bound_now[idle], n_m[idle]
            need = np.flatnonzero(~idle)
        if len(need) == 0:
            return d_out, n_out, (np.zeros((k, 3, 3)) if with_hessian else None)
        if self._nearest_pair is None:
            self._nearest_pair = c["first_pair"].copy()
        seed = self._nearest_pair[need]
        if len(need) < k:
            wanted = np.zeros(k, bool)
            wanted[need] = True
            sel = np.flatnonzero(wanted[ps])
        else:
            sel = np.arange(len(ps))
        q, _ = closest_points_barycentric(pos[need], c["a"][seed], c["b"][seed], c["c"][seed])
        bound = np.full(k, np.inf)
        bound[need] = np.linalg.norm(pos[need] - q, axis=1)  # the distance to beat
        p = pos[ps[sel]]
        lower = np.linalg.norm(p - c["centroid"][sel], axis=1) - c["radius"][sel]
        slack = 1e-9 * (bound[ps[sel]] + c["radius"][sel])  # round-off of the bound
        keep = sel[lower <= bound[ps[sel]] + slack]
        pk = ps[keep]
        out = point_triangle_distance(pos[pk], c["a"][keep], c["b"][keep], c["c"][keep], with_hessian,
                                      open_edges=None if c["open"] is None else c["open"][keep])
        d, nrm = out[0], out[1]
        # nearest kept candidate per slot by unsigned distance (kept pairs stay grouped by slot, in order)
        best = _first_minimum_per_group(np.abs(d), pk)
        assert len(best) == len(need)
        self._nearest_pair[need] = keep[best]
        d_out[need], n_out[need] = d[best], nrm[best]
        if measured is None:
            self._measured = (d_out.copy(), pos.copy(), n_out.copy())
        else:
            d_m[need], p_m[need], n_m[need] = d[best], pos[need], nrm[best]
        H = None
        if with_hessian:
            H = np.zeros((k, 3, 3))
            H[need] = out[3][best]
        return d_out, n_out, H

    def _slots(self, x, with_hessian=False):
        """Per slot ``(gap = d̂ − d (k,), normal ∇d (k, 3), ∇²d (k, 3, 3) or None)`` (the last one is cached)."""
        key = x[self.vertices]
        cached = self._cache
        if cached is not None and (cached[0] or not with_hessian) and np.array_equal(cached[1], key):
            return cached[2], cached[3], cached[4] if with_hessian else None
        out = self._slots_uncached(x, with_hessian)
        self._cache = (with_hessian, key.copy(), *out)
        return out

    def _slots_uncached(self, x, with_hessian):
        gaps, normals, hess = [], [], []
        if self.ground is not None:
            g = self.ground
            z = x[g["vertices"], 2]
            gaps.append(g["level_hat"] - z)
            normals.append(np.tile([0.0, 0.0, 1.0], (len(z), 1)))
            if with_hessian:
                hess.append(np.zeros((len(z), 3, 3)))
        if self.coll is not None:
            d, nrm, H = self._collider_distances(x, with_hessian)
            gaps.append(self.coll["d_hat"] - d)
            normals.append(nrm)
            if with_hessian:
                hess.append(H)
        gap = np.concatenate(gaps) if gaps else np.zeros(0)
        nrm = np.concatenate(normals) if normals else np.zeros((0, 3))
        H = (np.concatenate(hess) if hess else np.zeros((0, 3, 3))) if with_hessian else None
        return gap, nrm, H

    def _param(self, name):
        parts = []
        if self.ground is not None:
            parts.append(self.ground[name])
        if self.coll is not None:
            parts.append(self.coll[name])
        return np.concatenate(parts, axis=0)

    # --- energies ------------------------------------------------------------------------------
    def normal_energy_gradient(self, x):
        """``(E_n J, ∇E_n (n, 3))`` of the penalty alone."""
        gap, nrm, _ = self._slots(x)
        psi, dpsi, _ = contact_penalty(gap, self._param("kappa"), self._param("width"))
        grad = scatter_vectors(self.vertices, -dpsi[:, None] * nrm, self.n)
        return float(np.sum(psi)), grad

    def normal_hessian(self, x, exact=False):
        """Hessian of ``E_n`` ``(3n, 3n)`` csr: Gauss–Newton ``κ n nᵀ`` per active slot, or with ``exact`` also
        the (negative semidefinite) curvature term ``−κ (d̂ − d) ∇²d``."""
        gap, nrm, H = self._slots(x, with_hessian=exact)
        _, dpsi, ddpsi = contact_penalty(gap, self._param("kappa"), self._param("width"))
        blocks = ddpsi[:, None, None] * nrm[:, :, None] * nrm[:, None, :]
        if exact:
            blocks = blocks - dpsi[:, None, None] * H
        return self._assemble(blocks)

    def _slip(self, x):
        x0 = self._param("x0")
        carry = self._param("carry")
        n0 = self._param("normal0")
        rel = x[self.vertices] - x0 - carry
        u = rel - np.einsum("ij,ij->i", rel, n0)[:, None] * n0
        return u, n0

    def friction_energy_gradient(self, x):
        """``(D_t J, ∇D_t (n, 3))`` with the frozen normal forces."""
        mu_l = self._param("mu") * self.normal_force
        if not np.any(mu_l > 0):
            return 0.0, np.zeros((self.n, 3))
        u, _ = self._slip(x)
        y = np.linalg.norm(u, axis=1)
        f0, _, f1y, _ = _mollified_friction(y, self.eps)
        E = float(np.sum(mu_l * f0))
        grad = scatter_vectors(self.vertices, (mu_l * f1y)[:, None] * u, self.n)
        return E, grad

    def friction_hessian(self, x):
        """Hessian of ``D_t`` ``(3n, 3n)`` csr (PSD: ``μλ [f1' ûûᵀ + f1/y (T − ûûᵀ)]``)."""
        mu_l = self._param("mu") * self.normal_force
        u, n0 = self._slip(x)
        y = np.linalg.norm(u, axis=1)
        _, _, f1y, df1 = _mollified_friction(y, self.eps)
        uh = u / np.maximum(y, 1e-300)[:, None]
        uu = uh[:, :, None] * uh[:, None, :]
        T = np.eye(3) - n0[:, :, None] * n0[:, None, :]
        small = y < 1e-14 * max(self.eps, 1e-300)
        blocks = mu_l[:, None, None] * np.where(small[:, None, None], f1y[:, None, None] * T,
                                                df1[:, None, None] * uu + f1y[:, None, None] * (T - uu))
        return self._assemble(blocks)

    def energy_gradient(self, x):
        """``(E_n + D_t, ∇ (n, 3))``."""
        En, gn = self.normal_energy_gradient(x)
        Et, gt = self.friction_energy_gradient(x)
        return En + Et, gn + gt

    def hessian(self, x):
        """The SPD part ``(3n, 3n)`` the Newton Jacobian takes: Gauss–Newton normal plus friction."""
        return self.normal_hessian(x) + self.friction_hessian(x)

    def _assemble(self, blocks):
        dof = 3 * self.vertices[:, None] + np.arange(3)
        rows = np.repeat(dof, 3, axis=1).ravel()
        cols = np.tile(dof, (1, 3)).ravel()
        n3 = 3 * self.n
        return sp.csr_matrix((blocks.ravel(), (rows, cols)), shape=(n3, n3))

    # --- lagging, admissibility, response -----------------------------------------------------
    def update_normal_forces(self, x):
        """Freeze ``λ_i = ψ'(d̂ − d_i)`` (N) at ``x`` for the friction potential."""
        gap, _, _ = self._slots(x)
        self.normal_force = contact_penalty(gap, self._param("kappa"), self._param("width"))[1]

    def start_positions(self):
        """``(n, 3)`` positions with the contact vertices at the step's start (others zero: unused)."""
        x = np.zeros((self.n, 3))
        x[self.vertices] = self._param("x0")
        return x

    def has_friction(self) -> bool:
        """Whether any slot has a friction force bound ``μ λ > 0`` now."""
        return bool(np.any(self._param("mu") * self.normal_force > 0))

    def active(self, x):
        """``(slot mask (k,), normals (k, 3))``: the slots whose penalty acts at ``x``."""
        gap, nrm, _ = self._slots(x)
        return gap > 0, nrm

    def filter_response(self, x, v, a):
        """After the solve: at every active slot remove the normal velocity relative to the collider and the
        outward normal acceleration (in place on ``v``, ``a`` ``(n, 3)``) — the contact is inelastic (the
        vertex has arrived at the contact: the approach of this step, which an implicit velocity
        ``(x − x̂)``-based update still holds, is gone, and it does not bounce back), and the stored contact
        acceleration does not lift it off in the next predictor. Only kinetic energy is removed. Returns ``(active ground slots, active collider slots)``."""
        on, nrm = self.active(x)
        counts = (int(on[:self.n_ground].sum()), int(on[self.n_ground:].sum()))
        if not on.any():
            return counts
        ids = self.vertices[on]
        nrm = nrm[on]
        cv = self._param("collider_velocity")[on]
        rel = v[ids] - cv
        out_v = np.einsum("ij,ij->i", rel, nrm)
        out_a = np.maximum(np.einsum("ij,ij->i", a[ids], nrm), 0.0)
        # a vertex with two slots (ground and a collider) gets both corrections
        np.subtract.at(v, ids, out_v[:, None] * nrm)
        np.subtract.at(a, ids, out_a[:, None] * nrm)
        return counts


def build_contact_potential(x_start, guess, movable, masses, h, c_x, *, ground_height=None, colliders=None,
                            sheet_thickness=0.0, friction=0.0, stiffness_ratio=1.0e4, band_fraction=0.1,
                            band_floor=0.0, friction_velocity=4.0e-3, onset_fraction=0.01):
    """The :class:`ContactPotential` of one step from ``x_start`` (positions at its start) and ``guess``
    (the Newton start), or ``None`` when no vertex can come near a collider or the ground in this step.

    Candidates: vertices within ``d̂ + travel`` of the ground, and for colliders every triangle centroid
    (cKDTree of :class:`ShellColliders`, :func:`candidate_pairs`) within reach + ``d̂`` + travel of a movable vertex
    (``travel = 2 max |guess − x_start| + d̂``), keeping the triangles the vertex was in front of at the
    step's start. ``band = band_fraction × clearance + band_floor`` (m). Colliders must already be at the
    step's end (``set_vertices``); their placement at the start is the one they kept.
    """
    x_start = np.asarray(x_start, float)
    guess = np.asarray(guess, float)
    n = len(x_start)
    masses = np.asarray(masses, float)
    motion = float(np.sqrt(np.max(np.einsum("ij,ij->i", guess - x_start, guess - x_start), initial=0.0)))
    k_scale = float(stiffness_ratio) / (float(c_x) * h * h)
    eps = float(friction_velocity) * h
    ground = None
    if ground_height is not None:
        clearance = float(sheet_thickness)
        d_hat = clearance + band_fraction * clearance + band_floor
        level_hat = float(ground_height) + d_hat
        travel = 2.0 * motion + d_hat
        low = np.minimum(x_start[:, 2], guess[:, 2])
        ids = np.flatnonzero(movable & (low < level_hat + travel))
        if len(ids):
            ground = dict(vertices=ids, level_hat=np.full(len(ids), level_hat), kappa=k_scale * masses[ids],
                          width=np.full(len(ids), onset_fraction * (d_hat - clearance)),
                          mu=np.full(len(ids), float(friction)), x0=x_start[ids].copy(),
                          carry=np.zeros((len(ids), 3)), collider_velocity=np.zeros((len(ids), 3)),
                          normal0=np.tile([0.0, 0.0, 1.0], (len(ids), 1)))
    coll = None
    if colliders is not None:
        coll = _collider_slots(colliders, x_start, guess, movable, masses, k_scale, motion, h,
                               float(sheet_thickness), float(friction), band_fraction, band_floor, onset_fraction)
    if ground is None and coll is None:
        return None
    return ContactPotential(n, ground, coll, eps)


def _collider_slots(col, x_start, guess, movable, masses, k_scale, motion, h, sheet_thickness, friction,
                    band_fraction, band_floor, onset_fraction):
    th_max = float(col.thickness.max())
    clear_max = sheet_thickness + th_max
    dhat_max = clear_max * (1.0 + band_fraction) + band_floor
    # how far a vertex may travel during the step's Newton iterations: twice its own predicted motion plus a
    # quarter of the fastest vertex's (one fast vertex no longer widens everyone's search) plus d̂
    own = np.sqrt(np.einsum("ij,ij->i", guess - x_start, guess - x_start))
    travel_all = 2.0 * own + 0.25 * motion + dhat_max  # (n,)
    bound_all = col.reach + dhat_max + travel_all
    lo, hi = col.lower - bound_all[:, None], col.upper + bound_all[:, None]
    near = movable & (np.all((x_start >= lo) & (x_start <= hi), axis=1) | np.all((guess >= lo) & (guess <= hi), axis=1))
    idx = np.flatnonzero(near)
    if len(idx) == 0:
        return None
    vi, ti = candidate_pairs(col.tree, x_start[idx], bound_all[idx])
    if len(ti) == 0:
        return None
    travel = travel_all[idx][vi]  # per pair
    pa, pb, pc, pn = col._prev
    clearance = sheet_thickness + col.thickness[ti]
    p0 = x_start[idx[vi]]
    front = np.einsum("ij,ij->i", p0 - pa[ti], pn[ti]) >= -clearance
    vi, ti, clearance, p0 = vi[front], ti[front], clearance[front], p0[front]
    if len(ti) == 0:
        return None
    # keep the slots (vertices) whose nearest candidate is within reach of d̂ during the step (at the
    # start or at the Newton start) — by the unsigned distance: a vertex that goes through a face on its way
    # to the guess is within half its motion of it at one end, while one that went below an open collider's
    # plane beside its edge is as far from it as it looks (its signed distance, negative there, had it taken
    # for a vertex deep inside, and the penalty shot a cotton sheet hanging over a plane's edge up at 15 m/s)
    d0 = np.abs(point_triangle_distance(p0, pa[ti], pb[ti], pc[ti])[0])
    d1 = np.abs(point_triangle_distance(guess[idx[vi]], col.a[ti], col.b[ti], col.c[ti])[0])
    d_hat_pair = clearance * (1.0 + band_fraction) + band_floor
    slack = np.minimum(d0, d1) - d_hat_pair
    travel = travel[front]
    keep_v = np.zeros(len(idx), bool)
    np.logical_or.at(keep_v, vi, slack <= travel)
    if not keep_v.any():
        return None
    # pairs: of the kept vertices, the triangles that can come within d̂ during the step (the distance to a
    # triangle changes by at most the vertex's travel)
    sel = keep_v[vi] & (slack <= travel)
    vi, ti, d_hat_pair = vi[sel], ti[sel], d_hat_pair[sel]
    slot_of = np.full(len(idx), -1)
    slot_vertices_local = np.flatnonzero(keep_v)
    slot_of[slot_vertices_local] = np.arange(len(slot_vertices_local))
    ps = slot_of[vi]
    order = np.argsort(ps, kind="stable")
    vi, ti, ps, d_hat_pair = vi[order], ti[order], ps[order], d_hat_pair[order]
    ids = idx[slot_vertices_local]
    # per slot: the start's nearest feature gives the frozen friction normal and the collider's motion
    open_edges = col.open_edges[ti] if col.has_open_edges else None
    d_all, n_all, w_all = point_triangle_distance(x_start[idx[vi]], pa[ti], pb[ti], pc[ti], open_edges=open_edges)
    o2 = np.lexsort((np.abs(d_all), ps))
    f2 = o2[np.concatenate([[True], ps[o2][1:] != ps[o2][:-1]])]
    t_best, w_best = ti[f2], w_all[f2]
    normal0 = n_all[f2]
    old = w_best[:, :1] * pa[t_best] + w_best[:, 1:2] * pb[t_best] + w_best[:, 2:] * pc[t_best]
    new = w_best[:, :1] * col.a[t_best] + w_best[:, 1:2] * col.b[t_best] + w_best[:, 2:] * col.c[t_best]
    carry = new - old
    mu = col.friction[t_best] if col.own_friction else np.full(len(ids), friction)
    # per-slot d̂: that of its nearest pair (thickness is per triangle)
    d_hat_slot = d_hat_pair[f2]
    return dict(vertices=ids, pair_slot=ps, a=col.a[ti], b=col.b[ti], c=col.c[ti], N=col.normal[ti],
                open=open_edges,
                d_hat=d_hat_slot, width=onset_fraction * (d_hat_slot - (sheet_thickness + col.thickness[t_best])),
                kappa=k_scale * masses[ids], mu=mu, x0=x_start[ids].copy(),
                carry=carry, collider_velocity=carry / h, normal0=normal0)
