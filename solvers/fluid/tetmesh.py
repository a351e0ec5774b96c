"""Tetrahedral meshes of closed domains for the simplicial fluid (course notes ch. 9 §2.2.1, ch. 8 §6.2).

:func:`tetrahedralize` fills the inside of a closed (watertight) triangle mesh,
minus optional closed obstacle meshes (holes), with about ``target_tets`` tets:

1. a body-centred-cubic (BCC) lattice of spacing ``h = (12·vol / target)^(1/3)``
   (12 well-centred BCC tets per cube, :mod:`solvers.dec.lattice`);
2. boundary samples: the surface is sampled densely (mesh vertices, edge
   points, triangle points) and thinned to a Poisson-disk set of radius
   ``0.75 h`` (a maximal independent set, mesh vertices first, so corners and
   fine features survive when the mesh is coarser than ``h``);
3. lattice points closer than ``0.45 h`` to the boundary samples are dropped,
   the rest are kept when they are inside (winding number > ½);
4. ``scipy.spatial.Delaunay`` of lattice + boundary points; tets whose
   centroid has winding number < ½ are trimmed (the domain's inside test is a
   numpy generalized winding number, :func:`winding_numbers` — trimesh's
   ``contains`` needs rtree, which is not shipped);
5. improvement: boundary slivers (tets with a face on the boundary and all
   vertices on it, minimum dihedral below 12°) are peeled repeatedly; the
   mesh is made manifold (at a vertex/edge whose star has several
   components only the largest component is kept) and reduced to its largest
   connected component;
6. Hodge stars: the signed circumcentric duals of :mod:`solvers.dec.hodge`;
   every entry that is not positive — or below 10 % of its barycentric value,
   which leaves the fluid's Poisson problem nearly unconstrained there (measured
   blow-up on the bunny) — falls back to the barycentric value (always
   positive), and every tet whose circumcentre is outside it uses its barycentre
   as dual vertex. :attr:`TetMesh.report` has the counts before
   (``nonpositive_star_counts_circumcentric``) and after the fallback
   (``nonpositive_star_counts``, all zero) and the replaced entries
   (``barycentric_fallbacks``). On a 30K-tet bunny: [15, 470, 609, 0]
   non-positive circumcentric ⋆0..⋆3 entries, [16, 1764, 1991, 0] replaced,
   4893 barycentric dual vertices.

Interior tets come from a jittered (±0.001 h) lattice: exactly cospherical cube
corners would otherwise give flat Delaunay tets whose removal leaves zero-volume
voids; the jitter leaves a few interior slivers (min dihedral ~0.03°), whose
duals take the barycentric fallback.

:func:`tetrahedralize_box` is the open-air mode: a BCC block around given
bounds (well-centred: no fallback needed).

Both are cached: an in-memory dict keyed by a SHA-1 of the input arrays and
the target, plus an optional ``.npz`` file (``cache_path``) whose stored key is
checked, so a domain is re-meshed only when it changes.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph
from scipy.spatial import Delaunay, cKDTree

from ..dec import SimplicialComplex, bcc_tets, circumcenters, signed_tet_volumes
from ..dec.complex import NonManifoldError, orient_tets
from ..dec.hodge import HodgeStars

__all__ = [
    "DomainError",
    "TetMesh",
    "tetrahedralize",
    "tetrahedralize_box",
    "winding_numbers",
    "check_closed_surface",
    "mixed_hodge_stars",
    "dihedral_angles",
    "clear_cache",
]


class DomainError(ValueError):
    """The container mesh cannot be filled with tets (open, non-manifold, empty, NaN, …).

    The message is a user-facing sentence that names the problem and where it is.
    """


_CACHE: dict = {}
_TREES: dict = {}


def clear_cache() -> None:
    """Forget every in-memory tet mesh."""
    _CACHE.clear()


@dataclass
class TetMesh:
    """A tet mesh of a fluid domain with the metric the fluid uses.

    Attributes
    ----------
    vertices : (p, 3) float, positions (scene units).
    tets : (q, 4) int, positively oriented (``det[p1-p0, p2-p0, p3-p0] > 0``).
    report : dict, mesher statistics — ``tets``, ``vertices``, ``spacing``,
        ``nonpositive_star_counts_circumcentric`` ``[⋆0, ⋆1, ⋆2, ⋆3]`` (before the
        fallback), ``nonpositive_star_counts`` (after it, all zero),
        ``barycentric_fallbacks`` (entries per degree replaced),
        ``barycentric_dual_vertices`` (tets whose dual vertex is the barycentre),
        ``min_dihedral_degrees``, ``seconds``, ``slivers_removed``, ``manifold_repairs``.
    key : str, cache key of the input.
    """

    vertices: np.ndarray
    tets: np.ndarray
    report: dict = field(default_factory=dict)
    key: str = ""
    _complex: object = field(default=None, repr=False)
    _stars: object = field(default=None, repr=False)
    _dual_points: object = field(default=None, repr=False)

    @property
    def complex(self) -> SimplicialComplex:
        """The :class:`solvers.dec.SimplicialComplex` of the tets (built once)."""
        if self._complex is None:
            self._complex = SimplicialComplex.from_tets(self.vertices, self.tets, degenerate="raise")
        return self._complex

    @property
    def stars(self) -> HodgeStars:
        """Hodge stars: circumcentric where positive, barycentric elsewhere (see module docstring)."""
        if self._stars is None:
            self._stars, self._dual_points, info = mixed_hodge_stars(self.complex)
            self.report.update(info)
        return self._stars

    @property
    def dual_points(self) -> np.ndarray:
        """``(q, 3)`` dual vertex per tet (complex's tet order): circumcentre inside the tet, else barycentre."""
        if self._dual_points is None:
            _ = self.stars
        return self._dual_points


# ----------------------------------------------------------------------------
# input checks
# ----------------------------------------------------------------------------


def check_closed_surface(vertices, faces, name: str = "domain") -> tuple:
    """Validate a closed triangle mesh; returns ``(vertices (n,3) float, faces (m,3) int)``.

    Raises :class:`DomainError` naming the problem: empty input, NaN/inf
    coordinates, bad indices, degenerate (repeated-vertex) faces, open boundary
    (with the number of boundary edges and the coordinates of one of them), edges
    in more than two faces, or inconsistent winding.
    """
    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0:
        raise DomainError(f"the {name} mesh has no vertices (expected an (n, 3) array)")
    if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
        raise DomainError(f"the {name} mesh has no triangles (expected an (m, 3) array; triangulate n-gons first)")
    f = f.astype(np.int64)
    if not np.all(np.isfinite(v)):
        bad = np.flatnonzero(~np.all(np.isfinite(v), axis=1))
        raise DomainError(f"the {name} mesh has {len(bad)} vertices with NaN or infinite coordinates, e.g. vertex {int(bad[0])}")
    if f.min() < 0 or f.max() >= len(v):
        raise DomainError(f"the {name} mesh has face indices outside [0, {len(v)})")
    rep = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])
    if rep.any():
        raise DomainError(f"the {name} mesh has {int(rep.sum())} degenerate triangles with a repeated vertex, "
                          f"e.g. face {int(np.flatnonzero(rep)[0])}")
    directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    und = np.sort(directed, axis=1)
    n = len(v)
    key = und[:, 0] * n + und[:, 1]
    uk, inv, counts = np.unique(key, return_inverse=True, return_counts=True)
    open_e = np.flatnonzero(counts == 1)
    if len(open_e):
        a, b = int(uk[open_e[0]] // n), int(uk[open_e[0]] % n)
        pa, pb = np.round(v[a], 4).tolist(), np.round(v[b], 4).tolist()
        raise DomainError(f"the {name} mesh is not watertight: {len(open_e)} open boundary edges, "
                          f"e.g. the edge between vertices {a} {pa} and {b} {pb}; close the holes "
                          "(fill or merge by distance) before baking")
    over = np.flatnonzero(counts > 2)
    if len(over):
        a, b = int(uk[over[0]] // n), int(uk[over[0]] % n)
        raise DomainError(f"the {name} mesh is non-manifold: {len(over)} edges in more than two faces, "
                          f"e.g. the edge between vertices {a} {np.round(v[a], 4).tolist()} and {b}")
    # consistent winding: the two uses of each edge go in opposite directions
    fwd = (directed[:, 0] < directed[:, 1]).astype(np.int64)
    s = np.bincount(inv.ravel(), weights=fwd, minlength=len(uk))
    bad = np.flatnonzero(s != 1)
    if len(bad):
        a, b = int(uk[bad[0]] // n), int(uk[bad[0]] % n)
        raise DomainError(f"the {name} mesh has inconsistent face winding at {len(bad)} edges, "
                          f"e.g. the edge between vertices {a} {np.round(v[a], 4).tolist()} and {b}; recalculate normals")
    return v, f


# ----------------------------------------------------------------------------
# generalized winding numbers
# ----------------------------------------------------------------------------


def _solid_angles(points, tri):
    """Signed solid angles ``(P, m)`` of triangles ``(m, 3, 3)`` seen from ``points`` (van Oosterom–Strackee)."""
    a = tri[None, :, 0, :] - points[:, None, :]
    b = tri[None, :, 1, :] - points[:, None, :]
    c = tri[None, :, 2, :] - points[:, None, :]
    la, lb, lc = (np.sqrt(np.einsum("pmi,pmi->pm", x, x)) for x in (a, b, c))
    num = np.einsum("pmi,pmi->pm", a, np.cross(b, c))
    den = (la * lb * lc + np.einsum("pmi,pmi->pm", a, b) * lc + np.einsum("pmi,pmi->pm", a, c) * lb
           + np.einsum("pmi,pmi->pm", b, c) * la)
    return 2.0 * np.arctan2(num, den)


def winding_numbers(points, vertices, faces, *, exact: bool = False, leaf_size: int = 16,
                    far_factor: float = 2.0) -> np.ndarray:
    """Generalized winding numbers ``(P,)`` of a triangle mesh at ``points`` ``(P, 3)``.

    ``w(p) = Σ_f Ω_f(p) / 4π`` with ``Ω_f`` the signed solid angle of triangle
    ``f`` (van Oosterom–Strackee ``tan(Ω/2) = a·(b×c) / (abc + (a·b)c + (a·c)b + (b·c)a)``).
    For an outward-wound closed mesh ``w = 1`` inside, ``0`` outside (obstacles
    wound outward subtract). Exact sums over all triangles cost ``P·m``; with
    ``exact=False`` the triangles sit in a bounding-sphere tree (leaves of
    ``leaf_size``) and a node farther than ``far_factor`` × its radius from a
    point contributes its dipole term ``A·(x_c − p) / |x_c − p|³`` (``A`` its
    vector area, ``x_c`` its area centroid) — the "fast winding number"
    traversal, vectorised over (point, node) pairs level by level. Its error is
    far below the ½ threshold of the inside test (tested against exact sums).
    """
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces, dtype=np.int64)
    tri = v[f]
    out = np.zeros(len(p))
    if len(p) == 0:
        return out
    if exact or len(f) <= 4 * leaf_size:
        step = max(1, int(2e6 // max(len(f), 1)))
        for s in range(0, len(p), step):
            out[s:s + step] = _solid_angles(p[s:s + step], tri).sum(axis=1)
        return out / (4.0 * np.pi)
    tkey = _hash_arrays(v, f, leaf_size)
    tree = _TREES.get(tkey)
    if tree is None:
        tree = _triangle_tree(tri, leaf_size)
        if len(_TREES) >= 8:
            _TREES.pop(next(iter(_TREES)))
        _TREES[tkey] = tree
    centre, radius, varea, child, leaf_tris = tree
    pad_tri = np.concatenate([tri, np.zeros((1, 3, 3))])  # index len(f): degenerate, zero solid angle
    pi = np.arange(len(p))
    node = np.zeros(len(p), dtype=np.int64)
    while len(pi):
        d = centre[node] - p[pi]
        dist = np.sqrt(np.einsum("ni,ni->n", d, d))
        far = dist > far_factor * radius[node]
        if far.any():
            fd = d[far]
            out += np.bincount(pi[far], np.einsum("ni,ni->n", fd, varea[node[far]]) / dist[far] ** 3, len(p))
        near = ~far
        leaf = near & (child[node, 0] < 0)
        if leaf.any():
            lp, ln = pi[leaf], node[leaf]
            step = max(1, int(2e6 // leaf_size))
            for s in range(0, len(lp), step):
                tt = pad_tri[leaf_tris[ln[s:s + step]]]  # (n, L, 3, 3)
                pp = p[lp[s:s + step]]
                a = tt[:, :, 0] - pp[:, None]
                b = tt[:, :, 1] - pp[:, None]
                c = tt[:, :, 2] - pp[:, None]
                la, lb, lc = (np.sqrt(np.einsum("nmi,nmi->nm", x, x)) for x in (a, b, c))
                num = np.einsum("nmi,nmi->nm", a, np.cross(b, c))
                den = (la * lb * lc + np.einsum("nmi,nmi->nm", a, b) * lc + np.einsum("nmi,nmi->nm", a, c) * lb
                       + np.einsum("nmi,nmi->nm", b, c) * la)
                out += np.bincount(lp[s:s + step], 2.0 * np.arctan2(num, den).sum(axis=1), len(p))
        inner = near & (child[node, 0] >= 0)
        pi = np.repeat(pi[inner], 2)
        node = child[node[inner]].ravel()
    return out / (4.0 * np.pi)


def _triangle_tree(tri, leaf_size):
    """Bounding-sphere tree of triangles ``(m, 3, 3)``: per node centre, radius, vector area,
    children ``(N, 2)`` (−1 for leaves) and leaf triangle lists ``(N, leaf_size)`` (padded with m)."""
    m = len(tri)
    cen = tri.mean(axis=1)
    starts, ends, kids = [0], [m], []
    order = np.arange(m)
    stack = [0]
    child = []
    while stack:
        k = stack.pop()
        while len(child) <= k:
            child.append([-1, -1])
        s, e = starts[k], ends[k]
        if e - s <= leaf_size:
            continue
        seg = order[s:e]
        x = cen[seg]
        ax = int(np.argmax(x.max(axis=0) - x.min(axis=0)))
        half = (e - s) // 2
        o = np.argpartition(x[:, ax], half)
        order[s:e] = seg[o]
        for a, b in ((s, s + half), (s + half, e)):
            starts.append(a)
            ends.append(b)
            stack.append(len(starts) - 1)
        child[k] = [len(starts) - 2, len(starts) - 1]
    while len(child) < len(starts):
        child.append([-1, -1])
    starts, ends, child = np.asarray(starts), np.asarray(ends), np.asarray(child, dtype=np.int64)
    nn = len(starts)
    varea_t = 0.5 * np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area_t = np.linalg.norm(varea_t, axis=1) + 1e-300
    # per-node sums with cumulative sums over the final order
    ot = order
    cs_va = np.concatenate([np.zeros((1, 3)), np.cumsum(varea_t[ot], axis=0)])
    cs_a = np.concatenate([[0.0], np.cumsum(area_t[ot])])
    cs_ac = np.concatenate([np.zeros((1, 3)), np.cumsum(area_t[ot, None] * cen[ot], axis=0)])
    varea = cs_va[ends] - cs_va[starts]
    centre = (cs_ac[ends] - cs_ac[starts]) / (cs_a[ends] - cs_a[starts])[:, None]
    # radius: max distance from the centre to the node's triangle vertices
    tri_o = tri[ot]
    radius = np.zeros(nn)
    node_of = np.zeros(m, dtype=np.int64)
    # exact radius per node via a segment maximum of vertex distances (one pass per depth level)
    for k in range(nn):  # nodes are few (≈ 2 m / leaf_size)
        seg = tri_o[starts[k]:ends[k]].reshape(-1, 3)
        radius[k] = np.sqrt(((seg - centre[k]) ** 2).sum(axis=1).max())
    del node_of
    leaves = np.flatnonzero(child[:, 0] < 0)
    leaf_tris = np.full((nn, leaf_size), m, dtype=np.int64)
    for k in leaves:
        idx = ot[starts[k]:ends[k]]
        leaf_tris[k, :len(idx)] = idx
    return centre, radius, varea, child, leaf_tris


# ----------------------------------------------------------------------------
# sampling
# ----------------------------------------------------------------------------


def _surface_samples(v, f, spacing):
    """Dense surface points (mesh vertices first) with about ``spacing / 3`` between them."""
    tri = v[f]
    lmax = np.max(np.linalg.norm(tri[:, [1, 2, 0]] - tri, axis=2), axis=1)
    n_sub = np.clip(np.ceil(lmax / (spacing / 3.0)).astype(np.int64), 1, 64)
    pts = [v]
    prio = [np.ones(len(v))]
    for n in np.unique(n_sub):
        if n <= 1:
            continue
        sel = np.flatnonzero(n_sub == n)
        i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
        keep = (i + j <= n) & ~(((i == 0) & (j == 0)) | ((i == n) & (j == 0)) | ((i == 0) & (j == n)))
        bi, bj = i[keep] / n, j[keep] / n
        bk = 1.0 - bi - bj
        t = tri[sel]
        q = bk[None, :, None] * t[:, None, 0] + bi[None, :, None] * t[:, None, 1] + bj[None, :, None] * t[:, None, 2]
        pts.append(q.reshape(-1, 3))
        prio.append(np.zeros(q.shape[0] * q.shape[1]))
    return np.concatenate(pts), np.concatenate(prio)


def _poisson_thin(points, radius, priority, seed=0):
    """Maximal independent set of the ``radius`` neighbour graph (Luby rounds); higher ``priority`` wins."""
    n = len(points)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    rng = np.random.default_rng(seed)
    key = priority + 0.5 * rng.random(n)
    pairs = cKDTree(points).query_pairs(radius, output_type="ndarray")
    state = np.zeros(n, dtype=np.int8)  # 0 undecided, 1 in, -1 out
    if len(pairs) == 0:
        return np.arange(n)
    a, b = pairs[:, 0], pairs[:, 1]
    for _ in range(200):
        und = state == 0
        if not und.any():
            break
        live = und[a] & und[b]
        best = key.copy()
        best[~und] = -np.inf
        # a point joins if it beats every undecided neighbour
        nb_max = np.full(n, -np.inf)
        np.maximum.at(nb_max, a[live], key[b[live]])
        np.maximum.at(nb_max, b[live], key[a[live]])
        join = und & (key > nb_max)
        state[join] = 1
        # neighbours of joiners leave
        out = np.zeros(n, dtype=bool)
        out[b[join[a]]] = True
        out[a[join[b]]] = True
        state[out & (state == 0)] = -1
    return np.flatnonzero(state == 1)


# ----------------------------------------------------------------------------
# quality and repair
# ----------------------------------------------------------------------------


def dihedral_angles(vertices, tets) -> np.ndarray:
    """Interior dihedral angles ``(q, 6)`` in radians at the 6 edges of each tet."""
    p = np.asarray(vertices, float)[np.asarray(tets)]
    # face normals (outward up to a common sign), face j opposite vertex j
    nrm = []
    for j in range(4):
        o = [k for k in range(4) if k != j]
        n = np.cross(p[:, o[1]] - p[:, o[0]], p[:, o[2]] - p[:, o[0]])
        side = np.einsum("qi,qi->q", n, p[:, j] - p[:, o[0]])
        n = n * -np.sign(side)[:, None]
        nrm.append(n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300))
    out = []
    for i, j in ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)):
        # the edge (i, j) is shared by the faces opposite the two other vertices
        k, l = [m for m in range(4) if m not in (i, j)]
        c = -np.einsum("qi,qi->q", nrm[k], nrm[l])
        out.append(np.arccos(np.clip(c, -1.0, 1.0)))
    return np.stack(out, axis=1)


def _face_adjacency(tets):
    """Boundary-face mask ``(q, 4)`` (face opposite local vertex j) and tet pairs across interior faces."""
    q = len(tets)
    fcs = np.sort(np.stack([np.delete(tets, j, axis=1) for j in range(4)], axis=1), axis=2).reshape(-1, 3)
    n = int(tets.max()) + 1 if q else 1
    key = (fcs[:, 0] * n + fcs[:, 1]) * n + fcs[:, 2]
    order = np.argsort(key, kind="stable")
    sk = key[order]
    same = np.flatnonzero(sk[1:] == sk[:-1])
    t1, t2 = order[same] // 4, order[same + 1] // 4
    on_b = np.ones(4 * q, dtype=bool)
    on_b[order[same]] = False
    on_b[order[same + 1]] = False
    return on_b.reshape(q, 4), t1, t2


def _largest_component(tets):
    if len(tets) == 0:
        return tets
    _, t1, t2 = _face_adjacency(tets)
    q = len(tets)
    g = sp.coo_matrix((np.ones(len(t1)), (t1, t2)), shape=(q, q))
    _, lab = csgraph.connected_components(g, directed=False)
    big = np.argmax(np.bincount(lab))
    return tets[lab == big]


def _star_components_keep_largest(tets, centre_sets):
    """For each vertex set (a vertex, or an edge's two vertices), keep only the largest face-connected
    component of the tets containing it; returns the mask of tets to drop."""
    drop = np.zeros(len(tets), dtype=bool)
    for cs in centre_sets:
        has = np.all(np.isin(tets, cs).sum(axis=1, keepdims=True) >= len(cs), axis=1)
        idx = np.flatnonzero(has & ~drop)
        if len(idx) < 2:
            continue
        sub = tets[idx]
        _, t1, t2 = _face_adjacency(sub)
        # faces must contain the centre simplex to connect the star
        shared_ok = np.array([len(np.intersect1d(np.intersect1d(sub[a], sub[b]), cs)) == len(cs)
                              for a, b in zip(t1, t2)], dtype=bool) if len(t1) else np.zeros(0, bool)
        g = sp.coo_matrix((np.ones(int(shared_ok.sum())), (t1[shared_ok], t2[shared_ok])), shape=(len(idx), len(idx)))
        nc, lab = csgraph.connected_components(g, directed=False)
        if nc > 1:
            big = np.argmax(np.bincount(lab))
            drop[idx[lab != big]] = True
    return drop


def _refill_cavities(pts, tets, inside, min_obstacle_volume):
    """Put back groups of trimmed tets enclosed by kept ones (spurious voids of the inside test).

    A face-connected group of removed tets that does not reach the convex hull
    is a cavity; it is refilled unless its volume is at least a quarter of the
    smallest obstacle's (then it is the obstacle's hole).
    """
    on_b, t1, t2 = _face_adjacency(tets)
    out = ~inside
    both = out[t1] & out[t2]
    q = len(tets)
    g = sp.coo_matrix((np.ones(int(both.sum())), (t1[both], t2[both])), shape=(q, q))
    _, lab = csgraph.connected_components(g, directed=False)
    lab = np.where(out, lab, -1)
    hull = np.unique(lab[on_b.any(axis=1) & out])
    vol = np.abs(signed_tet_volumes(pts, tets))
    cav = out & ~np.isin(lab, hull)
    if not cav.any():
        return inside
    labs = lab[cav]
    cv = np.bincount(labs, weights=vol[cav], minlength=int(lab.max()) + 1)
    refill = cav & (cv[np.maximum(lab, 0)] < 0.25 * min_obstacle_volume)
    return inside | refill


def _make_manifold(vertices, tets, max_rounds=12):
    """Drop tets until :meth:`SimplicialComplex.check_manifold` passes; returns ``(tets, repairs)``."""
    repairs = 0
    for _ in range(max_rounds):
        tets = _largest_component(tets)
        try:
            SimplicialComplex.from_tets(vertices, tets, degenerate="raise", check=True)
            return tets, repairs
        except NonManifoldError as err:
            sims = np.asarray(err.simplices)
            if "link" in err.kind:
                # the link is an annulus/torus: peel the tets at these vertices that touch the boundary
                on_b, _, _ = _face_adjacency(tets)
                drop = np.isin(tets, sims.ravel()).any(axis=1) & on_b.any(axis=1)
                if not drop.any():
                    raise
                repairs += int(drop.sum())
                tets = tets[~drop]
                continue
            if "vertex" in err.kind:
                sets = [np.array([int(s)]) for s in sims.ravel()]
            elif "edge" in err.kind:
                sets = [np.asarray(s) for s in sims]
            else:  # overlapping tets — should not happen for Delaunay subsets
                raise
            drop = _star_components_keep_largest(tets, sets)
            if not drop.any():
                raise
            repairs += int(drop.sum())
            tets = tets[~drop]
    tets = _largest_component(tets)
    SimplicialComplex.from_tets(vertices, tets, degenerate="raise", check=True)
    return tets, repairs


# ----------------------------------------------------------------------------
# stars with barycentric fallback
# ----------------------------------------------------------------------------


def mixed_hodge_stars(cx: SimplicialComplex, min_fraction: float = 0.1):
    """Circumcentric stars with a per-entry barycentric fallback, and the dual vertices.

    Returns ``(stars, dual_points (T, 3), info)``: ``stars`` a :class:`HodgeStars`
    (``kind="mixed"``) whose dual volume ``k`` is the signed circumcentric one
    where that is positive and at least ``min_fraction`` of the barycentric one,
    and the barycentric one elsewhere (a positive but nearly vanishing circumcentric
    dual leaves the fluid's Poisson problem almost unconstrained on that face/edge:
    the fluxes there grow without bound although their energy ``⋆2U²`` stays small —
    measured as a blow-up after ~25 frames on the bunny with only the ``> 0`` test);
    ``dual_points`` is each tet's circumcentre when its barycentric
    coordinates are all ≥ 0 (well-centred tet) and its barycentre otherwise;
    ``info`` the counts (``nonpositive_star_counts_circumcentric``,
    ``barycentric_fallbacks``, ``nonpositive_star_counts``, ``barycentric_dual_vertices``).
    """
    circ = cx.hodge("circumcentric")
    bary = cx.hodge("barycentric")
    dual = []
    fallbacks = []
    for k, (dc, db) in enumerate(zip(circ.dual_volumes, bary.dual_volumes)):
        bad = ~(dc > min_fraction * db)
        fallbacks.append(int(bad.sum()))
        dual.append(np.where(bad, db, dc))
    stars = HodgeStars("mixed", circ.primal_volumes, dual)
    X = cx.vertices
    corners = X[cx.tets]
    cc = circumcenters(corners)
    # barycentric coordinates of the circumcentre in its own tet
    T = np.swapaxes(corners[:, 1:] - corners[:, :1], 1, 2)
    lam = np.linalg.solve(T, (cc - corners[:, 0])[:, :, None])[:, :, 0]
    lam = np.concatenate([1.0 - lam.sum(axis=1, keepdims=True), lam], axis=1)
    outside = ~np.all(lam >= -1e-12, axis=1)
    dual_points = np.where(outside[:, None], corners.mean(axis=1), cc)
    info = {
        "nonpositive_star_counts_circumcentric": list(circ.nonpositive_counts),
        "barycentric_fallbacks": fallbacks,
        "nonpositive_star_counts": list(stars.nonpositive_counts),
        "barycentric_dual_vertices": int(outside.sum()),
    }
    return stars, dual_points, info


# ----------------------------------------------------------------------------
# cache
# ----------------------------------------------------------------------------


def _hash_arrays(*parts) -> str:
    h = hashlib.sha1()
    for p in parts:
        if isinstance(p, np.ndarray):
            a = np.ascontiguousarray(p)
            h.update(str(a.dtype).encode() + str(a.shape).encode())
            h.update(a.tobytes())
        else:
            h.update(repr(p).encode())
    return h.hexdigest()


def _load_npz(path, key):
    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z["key"]) != key:
                return None
            import json

            return TetMesh(z["vertices"].copy(), z["tets"].copy(), json.loads(str(z["report"])), key)
    except (OSError, KeyError, ValueError):
        return None


def _save_npz(path, mesh: TetMesh):
    import json

    rep = {k: v for k, v in mesh.report.items()}
    np.savez_compressed(path, key=np.array(mesh.key), vertices=mesh.vertices, tets=mesh.tets,
                        report=np.array(json.dumps(rep, default=float)))


def _finish(mesh: TetMesh, t0: float, cache_path):
    _ = mesh.stars  # fills the star counts into the report
    mesh.report["tets"] = int(len(mesh.tets))
    mesh.report["vertices"] = int(len(mesh.vertices))
    dih = dihedral_angles(mesh.vertices, mesh.tets)
    mesh.report["min_dihedral_degrees"] = float(np.degrees(dih.min()))
    mesh.report["max_dihedral_degrees"] = float(np.degrees(dih.max()))
    mesh.report["seconds"] = float(time.perf_counter() - t0)
    mesh.report["cached"] = False
    _remember(mesh)
    if cache_path is not None:
        _save_npz(cache_path, mesh)
    return mesh


def _remember(mesh, keep: int = 4):
    """Keep the ``keep`` most recent meshes in memory (each may hold the fluid's factorisation)."""
    _CACHE.pop(mesh.key, None)
    _CACHE[mesh.key] = mesh
    while len(_CACHE) > keep:
        _CACHE.pop(next(iter(_CACHE)))


def _from_cache(key, cache_path):
    if key in _CACHE:
        m = _CACHE[key]
        m.report["cached"] = True
        return m
    if cache_path is not None:
        m = _load_npz(cache_path, key)
        if m is not None:
            m.report["cached"] = True
            _remember(m)
            return m
    return None


# ----------------------------------------------------------------------------
# public entry points
# ----------------------------------------------------------------------------


def tetrahedralize_box(bounds_min, bounds_max, target_tets: int, *, cache_path=None) -> TetMesh:
    """BCC tet mesh of the box ``[bounds_min, bounds_max]`` with about ``target_tets`` tets (open-air mode).

    Cubes of side ``h`` chosen so that ``12·nx·ny·nz ≈ target_tets``; the
    lattice is centred on the box and every simplex is well-centred (all
    circumcentric ⋆ positive, no fallback). The boundary is made of BCC faces
    (cube-centre/corner triangles), i.e. the box minus a thin pyramid layer.
    """
    lo = np.asarray(bounds_min, dtype=float).reshape(3)
    hi = np.asarray(bounds_max, dtype=float).reshape(3)
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(hi > lo)):
        raise DomainError(f"the box bounds must be finite with max > min, got {lo.tolist()} and {hi.tolist()}")
    target = int(target_tets)
    if target < 48:
        raise DomainError("target_tets must be at least 48")
    key = _hash_arrays("box", lo, hi, target)
    hit = _from_cache(key, cache_path)
    if hit is not None:
        return hit
    t0 = time.perf_counter()
    size = hi - lo
    h = (12.0 * np.prod(size) / target) ** (1.0 / 3.0)
    shape = np.maximum(np.round(size / h).astype(int), 2)
    h = float(np.max(size / shape))
    origin = 0.5 * (lo + hi) - 0.5 * h * shape
    V, T = bcc_tets(tuple(shape), h, origin)
    mesh = TetMesh(V, orient_tets(V, T), {"spacing": h, "mode": "box", "slivers_removed": 0,
                                          "manifold_repairs": 0}, key)
    return _finish(mesh, t0, cache_path)


def tetrahedralize(vertices, faces, target_tets: int, *, obstacles=(), cache_path=None, seed: int = 0) -> TetMesh:
    """Tet mesh of the inside of a closed triangle mesh (minus closed obstacle meshes).

    Parameters
    ----------
    vertices : (n, 3) float, the container's vertices (world space, metres).
    faces : (m, 3) int, triangles wound outward (n-gons must be triangulated first).
    target_tets : int, wanted number of tets (the result is within ~±30 %).
    obstacles : sequence of ``(V, F)`` closed meshes inside the container; their
        inside becomes a hole of the domain.
    cache_path : optional ``.npz`` path; a stored mesh with the same key is
        loaded instead of re-meshing, a new one is written there.
    seed : random seed of the Poisson-disk thinning (deterministic output).

    Returns
    -------
    :class:`TetMesh` with positively oriented tets and its :attr:`~TetMesh.report`.

    Raises
    ------
    DomainError : the container or an obstacle is open (number of open edges and
        one open edge's coordinates in the message), non-manifold, badly wound,
        has NaNs, encloses no volume, or the target is too small.
    """
    v, f = check_closed_surface(vertices, faces, "domain")
    obs = []
    for i, o in enumerate(obstacles):
        ov, of = check_closed_surface(o[0], o[1], f"obstacle {i}")
        obs.append((ov, of))
    target = int(target_tets)
    if target < 48:
        raise DomainError("target_tets must be at least 48")
    key = _hash_arrays("mesh", v, f, target, seed, *[a for o in obs for a in o])
    hit = _from_cache(key, cache_path)
    if hit is not None:
        return hit
    t0 = time.perf_counter()

    def signed_volume(vv, ff):
        t = vv[ff]
        return float(np.einsum("mi,mi->m", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() / 6.0)

    vol = signed_volume(v, f)
    if vol < 0:  # inward-wound container: flip it
        f = f[:, ::-1]
        vol = -vol
    scale = float(np.max(v.max(axis=0) - v.min(axis=0)))
    if not vol > 1e-9 * scale**3:
        raise DomainError("the domain mesh encloses no volume")
    obs_fixed = []
    obs_volumes = []
    for ov, of in obs:
        ovl = signed_volume(ov, of)
        if ovl < 0:
            of = of[:, ::-1]
            ovl = -ovl
        vol -= ovl
        obs_fixed.append((ov, of))
        obs_volumes.append(ovl)
    if vol <= 0:
        raise DomainError("the obstacles fill the whole domain")
    # all surfaces in one winding-number call: obstacles enter reversed (holes)
    allv = [v]
    allf = [f]
    off = len(v)
    for ov, of in obs_fixed:
        allv.append(ov)
        allf.append(of[:, ::-1] + off)
        off += len(ov)
    Vs = np.concatenate(allv)
    Fs = np.concatenate(allf)

    h = (12.0 * vol / target) ** (1.0 / 3.0)
    # boundary samples
    dense, prio = _surface_samples(Vs, Fs, h)
    keep = _poisson_thin(dense, 0.75 * h, prio, seed)
    bpts = dense[keep]
    # BCC lattice over the bounding box
    lo, hi = Vs.min(axis=0) - h, Vs.max(axis=0) + h
    shape = np.ceil((hi - lo) / h).astype(int)
    g = np.stack(np.meshgrid(*[np.arange(s + 1) for s in shape], indexing="ij"), axis=-1).reshape(-1, 3)
    lattice = np.concatenate([lo + h * g, lo + h * (g + 0.5)])
    dist, _ = cKDTree(dense).query(lattice, distance_upper_bound=0.45 * h)
    lattice = lattice[~np.isfinite(dist)]
    # the lattice far from the surface: cheap inside test through the dense samples is not possible,
    # use winding numbers (clustered) on all remaining lattice points
    w = winding_numbers(lattice, Vs, Fs)
    lattice = lattice[w > 0.5]
    # a tiny jitter: cube corners are cospherical/coplanar, and an exactly flat Delaunay tet
    # between them would leave a zero-volume void once removed
    lattice = lattice + 1e-3 * h * np.random.default_rng(seed).uniform(-1, 1, lattice.shape)
    pts = np.concatenate([bpts, lattice])
    nb = len(bpts)
    dl = Delaunay(pts, qhull_options="Qbb Qc Qz Q12")
    tets = dl.simplices.astype(np.int64)
    flat = np.abs(signed_tet_volumes(pts, tets)) <= 1e-10 * h**3
    tets = tets[~flat]
    cen = pts[tets].mean(axis=1)
    inside = winding_numbers(cen, Vs, Fs) > 0.5
    inside = _refill_cavities(pts, tets, inside, min((ovl for ovl in obs_volumes), default=np.inf))
    tets = tets[inside]
    # peel boundary slivers: a face on the boundary, every vertex a boundary sample, small dihedral
    removed = 0
    for _ in range(6):
        on_b, _, _ = _face_adjacency(tets)
        allb = np.all(tets < nb, axis=1)
        dmin = dihedral_angles(pts, tets).min(axis=1)
        sliver = on_b.any(axis=1) & allb & (dmin < np.radians(12.0))
        if not sliver.any():
            break
        removed += int(sliver.sum())
        tets = tets[~sliver]
    try:
        tets, repairs = _make_manifold(pts, tets)
    except NonManifoldError as err:
        raise DomainError(f"could not make a manifold tet mesh of the domain at {target} tets ({err}); "
                          "try another target tet count or remesh the container") from err
    if len(tets) < 8:
        raise DomainError(f"the domain is too thin for {target} tets (only {len(tets)} tets left inside)")
    used, inv = np.unique(tets, return_inverse=True)
    V = pts[used]
    T = orient_tets(V, inv.reshape(tets.shape))
    mesh = TetMesh(V, T, {"spacing": float(h), "mode": "closed mesh", "boundary_samples": int(nb),
                          "lattice_points": int(len(lattice)), "slivers_removed": removed,
                          "manifold_repairs": repairs, "obstacles": len(obs_fixed)}, key)
    return _finish(mesh, t0, cache_path)
