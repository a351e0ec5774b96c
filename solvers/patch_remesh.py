"""Retriangulation of a free patch for Willmore hole filling (ch. 5 §7; isotropic remeshing).

The hinge energy of :mod:`solvers.willmore` depends on the triangulation, so a
hole filled with a fan (Blender's Fill + Poke: one vertex of valence ~40 and
slivers; a polar fan: rings of the rim's vertex count around a centre) fairs to
the wrong shape however long the flow runs (measured: radius errors 0.17 and
0.023 against a 0.002 bar). :func:`remesh_patch` rebuilds the triangulation of
the *patch* only — the faces ``patch_faces`` (default: every face with a free
vertex) — towards the surroundings' edge length ``L`` (the mean edge length of
the fixed faces around the patch), with the operations of isotropic remeshing
(Botsch & Kobbelt 2004):

* **split** patch-interior edges longer than ``4/3 L`` at their midpoints;
* **collapse** patch-interior edges shorter than ``4/5 L`` into an end point
  (only a free vertex inside the patch is removed; link condition, no new edge
  longer than ``4/3 L``, no flipped or degenerate triangle);
* **flip** patch-interior edges that are not locally Delaunay (the two angles
  opposite the edge sum to more than π), when the new edge does not exist yet
  and both new triangles keep the orientation;
* **relax** the free vertices inside the patch by umbrella (uniform Laplacian)
  steps in their tangent planes, projected back onto the input patch surface.

The patch's boundary edges, its boundary vertices and every face outside it are
never touched (bit-exactly), so the rings around a hole keep giving the G1
boundary conditions. Every vertex of the result lies on the *input* patch
surface, so it is a barycentric combination of the three vertices of one input
triangle: the result carries these weights as a sparse matrix (``vertices ==
weights @ input_vertices``) so that a caller (the Blender operator) can
interpolate every shape key the same way. Each operation pass is vectorised:
a set of non-interfering operations (no two share a claimed vertex or face) is
chosen at once by priority and applied together.

:func:`flip_patch_edges` does the flips alone on a current (faired) shape, with
the orientation also checked on a second (rest) shape; :class:`RemeshedPatchFairing`
alternates these flips with the Willmore steps of :class:`solvers.willmore.WillmoreFairing`
(whose tangential regulariser does the relaxation on the curved surface).

Cost (2 shared cores, load 4–6): a 30° hole of a 2,562-vertex icosphere (patch ≈ 450 triangles
after) 0.5–1.5 s, Fill + Poke + Subdivide + Beautify (1,440 → 516) 3.6 s; it grows faster than the
patch (the same hole at 9,574 vertices, 1,800 triangles: 6 s; at 38,268, 7,000: 37 s), because a
one-vertex fan is refined by repeated midpoint splits that the collapses partly undo.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from .mesh_checks import validate_triangle_mesh

__all__ = ["PatchRemesh", "fill_hole_with_rings", "remesh_patch", "patch_needs_remesh", "flip_patch_edges", "patch_face_mask", "min_patch_angle",
           "RemeshedPatchFairing"]


# --- small vectorised helpers ---------------------------------------------------------------


def _cross(a, b):
    return np.cross(a, b)


def _normals(x, tris):
    """Twice the area times the unit normal of each triangle ``(k, 3)``."""
    p0, p1, p2 = x[tris[:, 0]], x[tris[:, 1]], x[tris[:, 2]]
    a, b = p1 - p0, p2 - p0
    return np.stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1], a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                     a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]], axis=1)


def _half_edges(tris):
    """Half-edges ``(a → b)`` of each triangle with the opposite corner ``c`` and the face index."""
    a = tris.ravel()
    b = tris[:, [1, 2, 0]].ravel()
    c = tris[:, [2, 0, 1]].ravel()
    return a, b, c, np.repeat(np.arange(len(tris)), 3)


def _edge_pairs(tris, n_vertices):
    """Interior edges of ``tris`` (two triangles) and the patch-boundary vertex mask.

    Returns ``(a, b, c, d, f0, f1, boundary_vertex)``: the edge ``a → b`` runs
    that way in triangle ``f0 = (a, b, c)`` and the other way in ``f1 = (b, a, d)``.
    """
    a, b, c, face = _half_edges(tris)
    key = np.minimum(a, b) * n_vertices + np.maximum(a, b)
    order = np.argsort(key, kind="stable")
    ks = key[order]
    same = ks[1:] == ks[:-1]
    i0, i1 = order[:-1][same], order[1:][same]
    single = np.ones(len(key), bool)
    single[i0] = False
    single[i1] = False
    boundary_vertex = np.zeros(n_vertices, bool)
    boundary_vertex[a[single]] = True
    boundary_vertex[b[single]] = True
    return a[i0], b[i0], c[i0], c[i1], face[i0], face[i1], boundary_vertex


def _independent(op_index, resource, priority, n_ops, n_resources):
    """Operations whose claimed resources are claimed by no operation of better (lower) priority."""
    if n_ops == 0:
        return np.zeros(0, bool)
    best = np.full(n_resources, np.iinfo(np.int64).max)
    np.minimum.at(best, resource, priority[op_index])
    chosen = np.ones(n_ops, bool)
    chosen[op_index[best[resource] != priority[op_index]]] = False
    return chosen


def _ranks(score):
    """Unique integer priorities: rank 0 for the largest score."""
    order = np.argsort(-score, kind="stable")
    rank = np.empty(len(score), np.int64)
    rank[order] = np.arange(len(score))
    return rank


def _adjacency(edge_keys_a, edge_keys_b, n):
    data = np.ones(2 * len(edge_keys_a), np.int8)
    a = sp.csr_matrix((data, (np.concatenate([edge_keys_a, edge_keys_b]), np.concatenate([edge_keys_b, edge_keys_a]))),
                      shape=(n, n))
    a.data[:] = 1
    return a


def _all_edges(tris_list, n):
    t = np.vstack(tris_list)
    a = t.ravel()
    b = t[:, [1, 2, 0]].ravel()
    key = np.unique(np.minimum(a, b) * n + np.maximum(a, b))
    return key // n, key % n


def _corner_angles(x, tris):
    p = x[tris]
    out = np.empty((len(tris), 3))
    for k in range(3):
        u = p[:, (k + 1) % 3] - p[:, k]
        v = p[:, (k + 2) % 3] - p[:, k]
        out[:, k] = np.arctan2(np.linalg.norm(_cross(u, v), axis=1), np.einsum("ij,ij->i", u, v))
    return out


def fill_hole_with_rings(vertices, faces, loop, n_rings=1):
    """Fill the hole bounded by ``loop`` with a flat polar fan, oriented like the mesh.

    ``n_rings − 1`` rings of ``len(loop)`` vertices shrink linearly from the rim to a centre vertex at
    the rim's centroid (``n_rings = 1``: a one-vertex fan, what Blender's Fill + Poke makes). Vertices
    that no face uses (e.g. those of a removed cap) are dropped.

    Parameters: ``vertices`` ``(n, 3)``, ``faces`` ``(m, 3)`` with a hole, ``loop`` ``(k,)`` its rim
    vertices in order, ``n_rings`` ≥ 1. Returns ``(positions (n', 3), faces (m', 3), filled (n',) bool)``
    with ``filled`` marking the new vertices.
    """
    v = np.asarray(vertices, float)
    keep = np.asarray(faces, np.int64)
    loop = np.asarray(loop, np.int64)
    n_rim = len(loop)
    centre = v[loop].mean(axis=0)
    rings, pts, next_index = [loop], [], len(v)
    for k in range(1, int(n_rings)):
        pts.append(centre + (n_rings - k) / n_rings * (v[loop] - centre))
        rings.append(np.arange(next_index, next_index + n_rim))
        next_index += n_rim
    pts.append(centre[None])
    x = np.vstack([v] + pts)
    new = []
    for a, b in zip(rings[:-1], rings[1:]):
        a1, b1 = np.roll(a, -1), np.roll(b, -1)
        new += [np.stack([a, a1, b], 1), np.stack([a1, b1, b], 1)]
    last = rings[-1]
    new.append(np.stack([last, np.roll(last, -1), np.full(n_rim, next_index)], 1))
    patch = np.vstack(new)
    # the patch runs the rim loop → loop[1]; the mesh must run it the other way
    he = keep[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    if np.any((he[:, 0] == loop[0]) & (he[:, 1] == loop[1])):
        patch = patch[:, ::-1]
    all_faces = np.vstack([keep, patch])
    used = np.zeros(len(x), bool)
    used[all_faces.ravel()] = True
    remap = np.full(len(x), -1, np.int64)
    remap[used] = np.arange(used.sum())
    filled = np.zeros(int(used.sum()), bool)
    filled[remap[len(v):]] = True
    return x[used], remap[all_faces], filled


def min_patch_angle(vertices, faces, patch_faces=None) -> float:
    """Smallest corner angle (degrees) of the triangles ``faces[patch_faces]``."""
    faces = np.asarray(faces, np.int64)
    tris = faces if patch_faces is None else faces[np.asarray(patch_faces, bool)]
    return float(np.degrees(_corner_angles(np.asarray(vertices, float), tris).min()))


def patch_face_mask(faces, free) -> np.ndarray:
    """The default patch: every face with at least one free vertex, ``(m,)`` bool."""
    return np.asarray(free, bool)[np.asarray(faces, np.int64)].any(axis=1)


def _closest_on_triangles(points, tri_points, candidates=24):
    """Closest point of each point on the union of triangles; returns ``(triangle index, barycentric (q, 3))``.

    Exact (trimesh's point–triangle routine) over the ``candidates`` triangles
    whose centroids are nearest (scipy's k-d tree), which is all of them for
    the small patches of hole filling and the right ones for the small moves of
    the relaxation.
    """
    import trimesh.triangles as tt
    from scipy.spatial import cKDTree

    q, t = len(points), len(tri_points)
    k = min(int(candidates), t)
    _, near = cKDTree(tri_points.mean(axis=1)).query(points, k=k)
    near = np.asarray(near).reshape(q, k)
    rows = np.repeat(np.arange(q), k)
    cols = near.ravel()
    closest = tt.closest_point(tri_points[cols], points[rows])
    d2 = np.einsum("ij,ij->i", closest - points[rows], closest - points[rows]).reshape(q, k)
    best = near[np.arange(q), np.argmin(d2, axis=1)]
    closest = tt.closest_point(tri_points[best], points)
    bary = tt.points_to_barycentric(tri_points[best], closest)
    bary = np.clip(bary, 0.0, None)
    bary /= bary.sum(axis=1, keepdims=True)
    return best, bary


# --- the remesher ---------------------------------------------------------------------------


@dataclass
class PatchRemesh:
    """What :func:`remesh_patch` returns.

    ``vertices`` ``(n', 3)``: the input vertices that are kept, in input order
    (``kept`` ``(k,)`` their input indices: output vertex ``i < k`` is input
    vertex ``kept[i]``), then the new ones; ``faces`` ``(m', 3)``: the faces
    outside the patch first, in input order and renumbered, then the patch's
    (``patch_faces`` ``(m',)`` bool); ``free`` ``(n',)`` bool; ``weights``
    ``(n', n)`` CSR, rows of barycentric weights with ``vertices == weights @
    input_vertices`` (identity rows for kept vertices that did not move, three
    entries summing to 1 for the others); ``removed`` ``(n,)`` bool, input
    vertices that the collapses removed (all free, all inside the patch);
    ``target_length`` (length); ``stats`` operation counts and angles.
    """

    vertices: np.ndarray
    faces: np.ndarray
    patch_faces: np.ndarray
    free: np.ndarray
    weights: sp.csr_matrix
    kept: np.ndarray
    removed: np.ndarray
    target_length: float
    stats: dict = field(default_factory=dict)

    def interpolate(self, values: np.ndarray) -> np.ndarray:
        """Per-vertex values of the input ``(n, …)`` (a shape key, an attribute) on the result ``(n', …)``."""
        values = np.asarray(values, float)
        flat = values.reshape(len(values), -1)
        return np.asarray(self.weights @ flat).reshape((self.weights.shape[0],) + values.shape[1:])


class _Remesher:
    """State of one remeshing: positions grow as vertices are split in; patch triangles change."""

    def __init__(self, vertices, faces, free, patch, target_length, locked=None):
        self.n_input = len(vertices)
        self.x = vertices.copy()
        self.free = free.copy()
        self.outside = faces[~patch]
        self.tris = faces[patch].copy()
        in_patch = np.zeros(len(vertices), bool)
        in_patch[self.tris.ravel()] = True
        self.outside_near = self.outside[in_patch[self.outside].any(axis=1)]  # all that edge checks need
        self.surface = vertices[faces[patch]]  # (k, 3, 3) the input patch surface, for the projection
        self.removed = np.zeros(len(vertices), bool)
        self.L = float(target_length)
        self.stats = {"splits": 0, "collapses": 0, "flips": 0, "iterations": 0}
        locked = np.zeros(len(vertices), bool) if locked is None else np.asarray(locked, bool).copy()
        locked[self.outside.ravel()] = True
        self.locked_outside = locked  # touches a face outside the patch
        self.moved = np.zeros(len(vertices), bool)

    @property
    def n(self):
        return len(self.x)

    def _movable(self):
        """Free vertices strictly inside the patch (may move or be collapsed away)."""
        *_, boundary = _edge_pairs(self.tris, self.n)
        lock = np.zeros(self.n, bool)
        lock[: self.n_input] = self.locked_outside
        in_patch = np.zeros(self.n, bool)
        in_patch[self.tris.ravel()] = True
        return self.free & in_patch & ~boundary & ~lock

    # -- split
    def split_pass(self) -> int:
        a, b, c, d, f0, f1, _ = _edge_pairs(self.tris, self.n)
        length = np.linalg.norm(self.x[a] - self.x[b], axis=1)
        cand = np.flatnonzero(length > 4.0 / 3.0 * self.L)
        if len(cand) == 0:
            return 0
        k = len(cand)
        prio = _ranks(length[cand])
        ops = np.concatenate([np.arange(k), np.arange(k)])
        chosen = _independent(ops, np.concatenate([f0[cand], f1[cand]]), prio, k, len(self.tris))
        sel = cand[chosen]
        a, b, c, d, f0, f1 = a[sel], b[sel], c[sel], d[sel], f0[sel], f1[sel]
        mid = np.arange(self.n, self.n + len(sel))
        self.x = np.vstack([self.x, 0.5 * (self.x[a] + self.x[b])])
        self.free = np.concatenate([self.free, np.ones(len(sel), bool)])
        self.moved = np.concatenate([self.moved, np.ones(len(sel), bool)])
        self.tris[f0] = np.stack([a, mid, c], axis=1)
        self.tris[f1] = np.stack([b, mid, d], axis=1)
        self.tris = np.vstack([self.tris, np.stack([mid, b, c], axis=1), np.stack([mid, a, d], axis=1)])
        self.stats["splits"] += len(sel)
        return len(sel)

    # -- collapse
    def collapse_pass(self) -> int:
        n = self.n
        a, b, c, d, f0, f1, _ = _edge_pairs(self.tris, n)
        length = np.linalg.norm(self.x[a] - self.x[b], axis=1)
        movable = self._movable()
        short = length < 0.8 * self.L
        # remove `rem` into `keep`: a movable end point goes
        keep = np.where(movable[b], a, b)
        rem = np.where(movable[b], b, a)
        cand = np.flatnonzero(short & movable[rem])
        if len(cand) == 0:
            return 0
        keep, rem, c, d = keep[cand], rem[cand], c[cand], d[cand]
        ea, eb = _all_edges([self.outside_near, self.tris], n)
        adj = _adjacency(ea, eb, n)
        valence = np.asarray(adj.sum(axis=1)).ravel()
        common = np.asarray(adj[keep].multiply(adj[rem]).sum(axis=1)).ravel()
        ok = (common == 2) & (valence[c] > 3) & (valence[d] > 3)
        # no edge from `keep` to the neighbours of `rem` longer than 4/3 L
        nb = adj[rem].tocoo()
        far = np.linalg.norm(self.x[keep[nb.row]] - self.x[nb.col], axis=1) > 4.0 / 3.0 * self.L
        ok[np.unique(nb.row[far])] = False
        # the triangles around `rem` (not containing `keep`) must keep their orientation and area
        nt = len(self.tris)
        vf = sp.csr_matrix((np.ones(3 * nt, np.int8), (self.tris.ravel(), np.repeat(np.arange(nt), 3))), shape=(n, nt))
        ring = vf[rem].tocoo()
        t = self.tris[ring.col]
        has_keep = (t == keep[ring.row][:, None]).any(axis=1)
        old = _normals(self.x, t)
        moved = np.where(t == rem[ring.row][:, None], keep[ring.row][:, None], t)
        new = _normals(self.x, moved)
        old_len = np.linalg.norm(old, axis=1)
        new_len = np.linalg.norm(new, axis=1)
        bad = ~has_keep & ((np.einsum("ij,ij->i", old, new) <= 0.5 * old_len * new_len) | (new_len < 1e-3 * self.L ** 2))
        ok[np.unique(ring.row[bad])] = False
        idx = np.flatnonzero(ok)
        if len(idx) == 0:
            return 0
        # claims: every vertex of the triangles around both end points
        both = vf[np.concatenate([keep[idx], rem[idx]])].tocoo()
        op = np.concatenate([np.arange(len(idx)), np.arange(len(idx))])[both.row]
        claim_op = np.repeat(op, 3)
        claim_vertex = self.tris[both.col].ravel()
        prio = _ranks(-length[cand][idx])  # shortest first
        chosen = _independent(claim_op, claim_vertex, prio, len(idx), n)
        idx = idx[chosen]
        keep, rem = keep[idx], rem[idx]
        target = np.arange(n)
        target[rem] = keep
        self.tris = target[self.tris]
        degenerate = (self.tris[:, 0] == self.tris[:, 1]) | (self.tris[:, 1] == self.tris[:, 2]) | (
            self.tris[:, 2] == self.tris[:, 0])
        self.tris = self.tris[~degenerate]
        removed_input = rem[rem < self.n_input]
        self.removed[removed_input] = True
        self.free[rem] = False  # gone: no longer part of anything
        self._gone = getattr(self, "_gone", np.zeros(0, np.int64))
        self._gone = np.concatenate([self._gone, rem])
        self.stats["collapses"] += len(rem)
        return len(rem)

    # -- flips
    def flip_pass(self, rest=None) -> int:
        flipped = flip_patch_edges(self.x, self.outside_near, self.tris, rest=rest, passes=1)
        self.tris = flipped[0]
        self.stats["flips"] += flipped[1]
        return flipped[1]

    # -- relaxation
    def relax(self, sweeps=1):
        movable = self._movable()
        idx = np.flatnonzero(movable)
        if len(idx) == 0:
            return
        ea, eb = _all_edges([self.tris], self.n)
        adj = _adjacency(ea, eb, self.n).astype(float)
        degree = np.asarray(adj.sum(axis=1)).ravel()
        tri_n = _normals(self.x, self.tris)
        vn = np.zeros((self.n, 3))
        for k in range(3):
            np.add.at(vn, self.tris[:, k], tri_n)
        vn /= np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-300)
        for _ in range(sweeps):
            centroid = (adj[idx] @ self.x) / degree[idx][:, None]
            move = centroid - self.x[idx]
            move -= np.einsum("ij,ij->i", move, vn[idx])[:, None] * vn[idx]
            self.x[idx] += 0.5 * move
        tri, bary = _closest_on_triangles(self.x[idx], self.surface)
        self.x[idx] = np.einsum("ij,ijk->ik", bary, self.surface[tri])
        self.moved[idx] = True


def flip_patch_edges(vertices, outside_faces, patch_triangles, *, rest=None, passes=50, min_cos=0.0):
    """Delaunay edge flips on the interior edges of ``patch_triangles`` ``(k, 3)``; returns ``(triangles, flips)``.

    An edge ``a–b`` with opposite corners ``c`` and ``d`` is flipped to ``c–d``
    when ``∠c + ∠d > π`` at ``vertices`` ``(n, 3)`` (not locally Delaunay),
    the edge ``c–d`` does not exist in the mesh (``outside_faces`` included),
    and both new triangles keep the orientation of the old pair (their normals
    make a positive angle with the old ones, ``cos > min_cos``) at
    ``vertices`` and, when given, at ``rest`` ``(n, 3)`` (so a flip chosen on a
    faired shape is valid on the Basis as well). Up to ``passes`` passes, each
    flipping a vertex-disjoint set of edges (worst violation first).
    """
    x = np.asarray(vertices, float)
    tris = np.asarray(patch_triangles, np.int64).copy()
    outside = np.asarray(outside_faces, np.int64).reshape(-1, 3)
    n = len(x)
    total = 0
    shapes = [x] if rest is None else [x, np.asarray(rest, float)]
    for _ in range(int(passes)):
        a, b, c, d, f0, f1, _ = _edge_pairs(tris, n)
        if len(a) == 0:
            break
        ang = _corner_angles(x, tris)
        pos0 = np.argmax(tris[f0] == c[:, None], axis=1)
        pos1 = np.argmax(tris[f1] == d[:, None], axis=1)
        excess = ang[f0, pos0] + ang[f1, pos1] - np.pi
        cand = np.flatnonzero((excess > 1e-9) & (c != d))
        if len(cand) == 0:
            break
        a, b, c, d, f0, f1, excess = a[cand], b[cand], c[cand], d[cand], f0[cand], f1[cand], excess[cand]
        ea, eb = _all_edges([outside, tris], n)
        existing = np.isin(np.minimum(c, d) * n + np.maximum(c, d), ea * n + eb)
        ok = ~existing
        new0 = np.stack([a, d, c], axis=1)
        new1 = np.stack([b, c, d], axis=1)
        for shape in shapes:
            old = _normals(shape, tris[f0]) + _normals(shape, tris[f1])
            for new in (new0, new1):
                nn = _normals(shape, new)
                ok &= np.einsum("ij,ij->i", nn, old) > min_cos * np.linalg.norm(nn, axis=1) * np.linalg.norm(old, axis=1)
                ok &= np.linalg.norm(nn, axis=1) > 1e-12 * np.linalg.norm(old, axis=1)
        idx = np.flatnonzero(ok)
        if len(idx) == 0:
            break
        prio = _ranks(excess[idx])
        op = np.tile(np.arange(len(idx)), 4)
        res = np.concatenate([a[idx], b[idx], c[idx], d[idx]])
        chosen = idx[_independent(op, res, prio, len(idx), n)]
        tris[f0[chosen]] = new0[chosen]
        tris[f1[chosen]] = new1[chosen]
        total += len(chosen)
    return tris, total


def _target_length(vertices, faces, patch):
    """Mean edge length of the faces outside the patch that touch its vertices (the fixed ring)."""
    in_patch = np.zeros(len(vertices), bool)
    in_patch[faces[patch].ravel()] = True
    ring = faces[~patch & in_patch[faces].any(axis=1)]
    if len(ring) == 0:
        ring = faces[patch]
        a, b, c, face = _half_edges(ring)
        key = np.minimum(a, b) * len(vertices) + np.maximum(a, b)
        uniq, counts = np.unique(key, return_counts=True)
        boundary = uniq[counts == 1]
        if len(boundary):
            ea, eb = boundary // len(vertices), boundary % len(vertices)
            return float(np.linalg.norm(vertices[ea] - vertices[eb], axis=1).mean())
    ea, eb = _all_edges([ring], len(vertices))
    return float(np.linalg.norm(vertices[ea] - vertices[eb], axis=1).mean())


def patch_needs_remesh(vertices, faces, free, patch_faces=None, *, max_valence=8, max_length=2.0) -> bool:
    """Whether the patch looks unlike its surroundings: a free vertex of valence above ``max_valence``
    (a fan's centre) or a patch edge longer than ``max_length`` × the surrounding mean edge length.

    A patch without either (a Grid Fill, a cap's own triangulation) is left as it is by the operator:
    retriangulating it measured no better there (the UV-sphere Grid Fill of the tests: 0.013 kept,
    0.022 retriangulated).
    """
    vertices = np.asarray(vertices, float)
    faces = np.asarray(faces, np.int64)
    free = np.asarray(free, bool)
    patch = patch_face_mask(faces, free) if patch_faces is None else np.asarray(patch_faces, bool)
    if not patch.any():
        return False
    tris = faces[patch]
    ea, eb = _all_edges([faces], len(vertices))
    valence = np.bincount(np.concatenate([ea, eb]), minlength=len(vertices))
    if valence[free].max(initial=0) > max_valence:
        return True
    pa, pb = _all_edges([tris], len(vertices))
    longest = float(np.linalg.norm(vertices[pa] - vertices[pb], axis=1).max())
    return longest > max_length * _target_length(vertices, faces, patch)


def remesh_patch(vertices, faces, free, patch_faces=None, *, target_length=None, iterations=8,
                 relax_sweeps=3, locked=None, validate=True) -> PatchRemesh:
    """Isotropic retriangulation of a free patch towards the surrounding edge length (module docstring).

    Parameters
    ----------
    vertices : ``(n, 3)`` float positions (any unit).
    faces : ``(m, 3)`` int triangles, manifold and consistently wound.
    free : ``(n,)`` bool, the vertices that may move (the rest are fixed).
    patch_faces : ``(m,)`` bool, the triangles to retriangulate (default
        :func:`patch_face_mask`: every triangle with a free vertex). Its
        boundary edges and vertices and everything outside stay as they are.
    target_length : edge length ``L`` to aim for (length); default the mean
        edge length of the fixed faces around the patch (:func:`_target_length`).
    iterations : rounds of split / collapse / flip / relax (count).
    relax_sweeps : tangential umbrella sweeps per round (count).
    locked : ``(n,)`` bool, free vertices the remesher must neither move nor
        remove (they still move in the fairing), e.g. a selected rim.

    Returns a :class:`PatchRemesh`. Raises ``ValueError`` for an empty patch
    and :class:`solvers.mesh_checks.MeshError` for invalid meshes.
    """
    vertices = np.asarray(vertices, float)
    faces = np.asarray(faces, np.int64)
    n = len(vertices)
    free = np.asarray(free, bool)
    if free.shape != (n,):
        raise ValueError(f"free must be a boolean array of {n} entries, got shape {free.shape}")
    if validate:
        validate_triangle_mesh(vertices, faces)
    patch = patch_face_mask(faces, free) if patch_faces is None else np.asarray(patch_faces, bool)
    if patch.shape != (len(faces),):
        raise ValueError(f"patch_faces must be a boolean array of {len(faces)} entries")
    if not patch.any():
        raise ValueError("the patch is empty: no face to retriangulate")
    L = _target_length(vertices, faces, patch) if target_length is None else float(target_length)
    if not np.isfinite(L) or L <= 0:
        raise ValueError("the target edge length must be a positive number")
    angle_before = min_patch_angle(vertices, faces, patch)
    if locked is not None and np.asarray(locked).shape != (n,):
        raise ValueError(f"locked must be a boolean array of {n} entries")
    r = _Remesher(vertices, faces, free, patch, L, locked)
    for _ in range(int(iterations)):
        changed = 0
        for _ in range(64):
            s = r.split_pass()
            changed += s
            if s == 0:
                break
        for _ in range(16):
            s = r.collapse_pass()
            changed += s
            if s == 0:
                break
        for _ in range(64):
            s = r.flip_pass()
            changed += s
            if s == 0:
                break
        r.relax(relax_sweeps)
        r.stats["iterations"] += 1
        if changed == 0 and _ > 1:
            break
    for _ in range(64):
        if r.flip_pass() == 0:
            break
    # barycentric weights of every moved vertex in the input patch surface
    n_all = r.n
    alive = np.ones(n_all, bool)
    alive[getattr(r, "_gone", np.zeros(0, np.int64))] = False
    moved = r.moved & alive
    midx = np.flatnonzero(moved)
    input_patch = faces[patch]
    rows, cols, vals = [], [], []
    if len(midx):
        tri, bary = _closest_on_triangles(r.x[midx], r.surface)
        rows.append(np.repeat(midx, 3))
        cols.append(input_patch[tri].ravel())
        vals.append(bary.ravel())
    still = np.flatnonzero(alive & ~moved)
    rows.append(still)
    cols.append(still)
    vals.append(np.ones(len(still)))
    w_all = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n_all, n))
    order = np.flatnonzero(alive)  # kept input vertices first (input order), then the new ones
    renumber = -np.ones(n_all, np.int64)
    renumber[order] = np.arange(len(order))
    weights = w_all[order].tocsr()
    out_vertices = np.asarray(weights @ vertices)
    keep_input = order[order < n]
    out_vertices[: len(keep_input)][~moved[keep_input]] = vertices[keep_input][~moved[keep_input]]
    new_faces = np.vstack([renumber[r.outside], renumber[r.tris]])
    patch_mask = np.concatenate([np.zeros(len(r.outside), bool), np.ones(len(r.tris), bool)])
    stats = dict(r.stats)
    stats.update(target_length=L, min_angle_before=angle_before,
                 min_angle_after=min_patch_angle(out_vertices, new_faces, patch_mask),
                 vertices_before=int(n), vertices_after=int(len(order)),
                 patch_faces_before=int(patch.sum()), patch_faces_after=int(len(r.tris)))
    return PatchRemesh(vertices=out_vertices, faces=new_faces, patch_faces=patch_mask, free=r.free[order],
                       weights=weights, kept=keep_input, removed=r.removed.copy(), target_length=L, stats=stats)


class RemeshedPatchFairing:
    """Willmore fairing of a retriangulated patch, alternating Delaunay flips with the Willmore steps.

    ``vertices`` ``(n, 3)``, ``faces`` ``(m, 3)``, ``free`` ``(n,)`` bool,
    ``patch_faces`` ``(m,)`` bool (default every face with a free vertex):
    :func:`remesh_patch` runs at construction (``remesh``: the
    :class:`PatchRemesh`, ``rest_positions`` its vertices); then :meth:`step`
    takes steps of :class:`solvers.willmore.WillmoreFairing` (``fairing_options``
    are its keyword arguments; its vertices outside ``free`` are fixed) and
    every ``flip_every`` steps flips the patch's non-Delaunay edges on the
    current shape (valid on the rest shape too, :func:`flip_patch_edges`) and
    restarts the fairing from the current shape on the new connectivity. The
    same interface as :class:`WillmoreFairing` (``prepare``, ``step``,
    ``iter_frames``, ``run``, ``result``, ``steps_done``, ``converged``,
    ``positions``, ``faces``, ``warnings``, ``notes``).
    """

    def __init__(self, vertices, faces, free, patch_faces=None, *, flip_every=10, remesh_options=None,
                 **fairing_options):
        from .willmore import WillmoreFairing, willmore_functional

        self._fairing_cls = WillmoreFairing
        self._willmore = willmore_functional
        vertices = np.asarray(vertices, float)
        faces = np.asarray(faces, np.int64)
        free = np.asarray(free, bool)
        self.remesh = remesh_patch(vertices, faces, free, patch_faces, **(remesh_options or {}))
        self.rest_positions = self.remesh.vertices
        self.input_vertices, self.input_faces = vertices, faces
        self.flip_every = int(flip_every)
        self.options = dict(fairing_options)
        self.options.pop("fixed", None)
        self.faces = self.remesh.faces.copy()
        self.patch_faces = self.remesh.patch_faces.copy()
        self.free = self.remesh.free.copy()
        outside = self.faces[~self.patch_faces]
        in_patch = np.zeros(len(self.rest_positions), bool)
        in_patch[self.faces[self.patch_faces].ravel()] = True
        self._outside_near = outside[in_patch[outside].any(axis=1)]  # the faces a flip could clash with
        self._solver = WillmoreFairing(self.rest_positions, self.faces, fixed=~self.free, **self.options)
        self.warnings = list(self._solver.warnings)
        self.notes = list(self._solver.notes)
        st = self.remesh.stats
        self.notes.append(
            f"the patch was retriangulated: {st['patch_faces_before']} → {st['patch_faces_after']} triangles, "
            f"smallest angle {st['min_angle_before']:.1f}° → {st['min_angle_after']:.1f}°")
        self.steps_done = 0
        self.converged = False
        self.flips = 0
        self._since_flip = 0
        self._steps_before = 0
        self.energy_before = None
        self.factor_time = self.step_time = self.setup_time = 0.0
        self.factorizations = 0

    @property
    def positions(self):
        return self._solver.positions

    @property
    def solver(self):
        return self._solver

    def prepare(self):
        self._solver.prepare()
        if self.energy_before is None:
            self.energy_before = self._solver.energy_before

    def _flip(self):
        x = self._solver.positions
        tris, count = flip_patch_edges(x, self._outside_near, self.faces[self.patch_faces],
                                       rest=self.rest_positions, passes=50)
        if count == 0:
            return False
        self.flips += count
        self._accumulate()
        self.faces = np.vstack([self.faces[~self.patch_faces], tris])
        options = dict(self.options)
        old = self._solver
        if old.adaptive_step:  # go on with the step reached, within the same overall growth
            options["step_size"] = old.h / old.mean_edge_length ** 2
            options["max_step_growth"] = max(1.0, old.h_max / old.h)
        self._solver = self._fairing_cls(x, self.faces, fixed=~self.free, **options)
        self._solver.prepare()
        return True

    def _accumulate(self):
        s = self._solver
        self.factor_time += s.factor_time
        self.step_time += s.step_time
        self.setup_time += s.setup_time
        self.factorizations += s.factorizations

    def step(self):
        """One Willmore step (a copy of the positions); flips (and a restart on the new connectivity)
        every ``flip_every`` steps and on convergence; converged once a converged run has nothing to flip."""
        if self.converged:
            return self.positions
        if self.energy_before is None:
            self.prepare()
        for _ in range(3):
            before = self._solver.steps_done
            self._solver.step()
            moved = self._solver.steps_done > before
            if moved:
                self.steps_done += 1
                self._since_flip += 1
            if self._solver.converged or (self.flip_every and self._since_flip >= self.flip_every):
                self._since_flip = 0
                flipped = self._flip()
                if not flipped and self._solver.converged:
                    self.converged = True
                elif flipped and not moved:
                    continue  # take the first step on the new connectivity
            break
        return self.positions

    def iter_frames(self, n_steps):
        for _ in range(int(n_steps)):
            if self.converged:
                return
            before = self.steps_done
            x = self.step()
            if self.steps_done == before and self.converged:
                return
            yield x

    def run(self, n_steps):
        for _ in self.iter_frames(n_steps):
            pass
        return self.result()

    def result(self):
        from dataclasses import replace

        res = self._solver.result()
        s = self._solver
        return replace(
            res, willmore_before=self._willmore(self.input_vertices, self.input_faces),
            hinge_energy_before=self.energy_before if self.energy_before is not None else res.hinge_energy_before,
            steps=self.steps_done, converged=self.converged,
            factor_time=self.factor_time + s.factor_time, step_time=self.step_time + s.step_time,
            setup_time=self.setup_time + s.setup_time, factorizations=self.factorizations + s.factorizations,
            notes=list(self.notes))
