"""Combinatorics for unwrapping: gluing corners into vertices, boundary loops, cut graphs.

Polygons are given by their *loops* (face corners, as in Blender): ``loop_vertex
(l,)`` and ``loop_next (l,)`` (the next loop counter-clockwise in the same
polygon). The half-edge of loop ``h`` runs from ``loop_vertex[h]`` to
``loop_vertex[loop_next[h]]``. Triangles ``(m, 3)`` are the special case
``loop = 3 f + k``.

*Gluing*: two polygons sharing an edge that is used by exactly two polygons
and not cut are glued: their corners at each end of the edge become one
vertex. The connected components of glued corners are the vertices of the
unwrap (a seam or a cut splits a mesh vertex into several), the components
of glued polygons are the islands. This is how Blender's unwrap splits charts
along seams; an edge used by three or more selected polygons is never glued
and is reported.

Cut graphs (ch. 10 §3.3): a closed genus-0 component is slit along a path
between two far-apart vertices; handles are resolved by a tree–cotree system
of loops (Erickson–Whittlesey 2005); several boundary loops are joined by
paths, each boundary treated as one vertex (its hole filled with a fan to a
virtual vertex); cones are joined to the boundary along shortest paths.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components, dijkstra, minimum_spanning_tree

from ..geometry import corner_angles

__all__ = [
    "GlueResult",
    "glue_loops",
    "triangle_loops",
    "halfedge_keys",
    "boundary_halfedges",
    "boundary_loops",
    "boundary_loop_labels",
    "surface_topology",
    "SurfaceTopology",
    "split_triangles",
    "tree_path_edges",
    "cut_to_disk",
    "paths_to_boundary",
    "edge_keys",
    "cut_weights",
    "short_boundary_slit",
]


def edge_keys(a: np.ndarray, b: np.ndarray, n: int) -> np.ndarray:
    """Undirected int64 keys ``min·n + max`` of vertex pairs."""
    a = np.asarray(a, np.int64)
    b = np.asarray(b, np.int64)
    return np.minimum(a, b) * np.int64(n) + np.maximum(a, b)


def triangle_loops(faces: np.ndarray):
    """``(loop_vertex (3m,), loop_next (3m,), loop_poly (3m,))`` of a triangle array."""
    m = len(faces)
    idx = np.arange(3 * m)
    nxt = 3 * (idx // 3) + (idx % 3 + 1) % 3
    return np.asarray(faces, np.int64).ravel(), nxt, idx // 3


def halfedge_keys(loop_vertex: np.ndarray, loop_next: np.ndarray, n_vertices: int) -> np.ndarray:
    """Undirected key of each loop's half-edge ``(l,)``."""
    return edge_keys(loop_vertex, loop_vertex[loop_next], n_vertices)


@dataclass
class GlueResult:
    """Vertices and islands after gluing.

    corner_vertex : ``(l,)`` new vertex of each loop (``-1`` for loops not in any used polygon).
    n_vertices : number of glued vertices; vertex_source ``(n_vertices,)`` the input vertex of each.
    poly_island : ``(p,)`` island of each polygon (``-1`` for unused polygons); n_islands.
    nonmanifold_edges : ``(k, 2)`` input vertex pairs used by three or more polygons.
    misoriented_edges : ``(k, 2)`` pairs whose two polygons run the edge the same way.
    """

    corner_vertex: np.ndarray
    n_vertices: int
    vertex_source: np.ndarray
    poly_island: np.ndarray
    n_islands: int
    nonmanifold_edges: np.ndarray
    misoriented_edges: np.ndarray


def glue_loops(loop_vertex, loop_next, loop_poly, n_polys, *, cut=None, used_polys=None) -> GlueResult:
    """Glue polygons along uncut manifold edges (see the module docstring).

    cut : ``(l,)`` bool per loop, its half-edge may not be glued (seams, cuts).
    used_polys : ``(p,)`` bool, polygons taking part (the selection); default all.
    """
    loop_vertex = np.asarray(loop_vertex, np.int64)
    loop_next = np.asarray(loop_next, np.int64)
    loop_poly = np.asarray(loop_poly, np.int64)
    n_loops = len(loop_vertex)
    n_in = int(loop_vertex.max()) + 1 if n_loops else 0
    used_polys = np.ones(n_polys, bool) if used_polys is None else np.asarray(used_polys, bool)
    used_loop = used_polys[loop_poly]
    cut = np.zeros(n_loops, bool) if cut is None else np.asarray(cut, bool)
    loops = np.flatnonzero(used_loop)
    keys = halfedge_keys(loop_vertex, loop_next, max(n_in, 1))[loops]
    order = np.argsort(keys, kind="stable")
    sk = keys[order]
    starts = np.flatnonzero(np.r_[True, sk[1:] != sk[:-1]])
    counts = np.diff(np.r_[starts, len(sk)])
    two = starts[counts == 2]
    h1, h2 = loops[order[two]], loops[order[two + 1]]
    many = starts[counts > 2]
    nm_keys = sk[many]
    nonmanifold = np.stack([nm_keys // max(n_in, 1), nm_keys % max(n_in, 1)], 1) if len(many) else np.zeros((0, 2), np.int64)
    ok = ~cut[h1] & ~cut[h2]
    h1, h2 = h1[ok], h2[ok]
    same_dir = loop_vertex[h1] == loop_vertex[h2]
    mis = np.stack([loop_vertex[h1[same_dir]], loop_vertex[loop_next[h1[same_dir]]]], 1)
    # corners at the tail of h1 and at its head, matched with h2's corners at the same vertices
    a1, b1 = h1, loop_next[h1]
    a2 = np.where(same_dir, h2, loop_next[h2])
    b2 = np.where(same_dir, loop_next[h2], h2)
    rows = np.concatenate([a1, b1])
    cols = np.concatenate([a2, b2])
    g = sp.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n_loops, n_loops))
    _, lab = connected_components(g, directed=False)
    corner_vertex = -np.ones(n_loops, np.int64)
    uniq, inv = np.unique(lab[loops], return_inverse=True)
    corner_vertex[loops] = inv
    n_vertices = len(uniq)
    vertex_source = np.zeros(n_vertices, np.int64)
    vertex_source[inv] = loop_vertex[loops]
    pg = sp.coo_matrix((np.ones(len(h1)), (loop_poly[h1], loop_poly[h2])), shape=(n_polys, n_polys))
    _, plab = connected_components(pg, directed=False)
    poly_island = -np.ones(n_polys, np.int64)
    used_idx = np.flatnonzero(used_polys)
    pu, pinv = np.unique(plab[used_idx], return_inverse=True)
    poly_island[used_idx] = pinv
    return GlueResult(corner_vertex, n_vertices, vertex_source, poly_island, len(pu), nonmanifold, mis)


def split_triangles(faces: np.ndarray, cut_keys: np.ndarray | None = None, n_vertices: int | None = None):
    """Split a triangle mesh along cut edges: ``(new_faces (m, 3), vertex_source (n',))``.

    ``cut_keys`` are :func:`edge_keys` of the cut edges (in the input
    numbering, with ``n = n_vertices``). Vertices on a cut get one copy per
    side; the rest keep a single copy (renumbered).
    """
    faces = np.asarray(faces, np.int64)
    n = int(faces.max()) + 1 if n_vertices is None else int(n_vertices)
    lv, ln, lp = triangle_loops(faces)
    cut = None
    if cut_keys is not None and len(cut_keys):
        cut = np.isin(halfedge_keys(lv, ln, n), cut_keys)
    res = glue_loops(lv, ln, lp, len(faces), cut=cut)
    return res.corner_vertex.reshape(-1, 3), res.vertex_source


def boundary_halfedges(faces: np.ndarray) -> np.ndarray:
    """``(b, 2)`` directed boundary edges ``(tail, head)`` of a manifold triangle mesh (face on the left)."""
    faces = np.asarray(faces, np.int64)
    tails = faces.ravel()
    heads = faces[:, [1, 2, 0]].ravel()
    n = int(faces.max()) + 1 if len(faces) else 1
    keys = edge_keys(tails, heads, n)
    uniq, inv, counts = np.unique(keys, return_inverse=True, return_counts=True)
    single = counts[inv.ravel()] == 1
    return np.stack([tails[single], heads[single]], 1)


def boundary_loop_labels(faces: np.ndarray):
    """``(halfedges (b, 2), loop (b,), n_loops)``: boundary half-edges and the loop each belongs to."""
    be = boundary_halfedges(faces)
    if len(be) == 0:
        return be, np.zeros(0, np.int64), 0
    n = int(np.asarray(faces).max()) + 1
    g = sp.coo_matrix((np.ones(len(be)), (be[:, 0], be[:, 1])), shape=(n, n))
    _, lab = connected_components(g, directed=False)
    uniq, loop = np.unique(lab[be[:, 0]], return_inverse=True)
    return be, loop, len(uniq)


def boundary_loops(faces: np.ndarray) -> list[np.ndarray]:
    """Boundary loops as ordered vertex arrays (face on the left, i.e. counter-clockwise for a disk).

    Orders each loop by pointer doubling (list ranking), vectorised over all
    boundary vertices. Needs a manifold mesh (one outgoing boundary edge per
    boundary vertex).
    """
    be = boundary_halfedges(faces)
    if len(be) == 0:
        return []
    n = int(np.asarray(faces).max()) + 1
    succ_v = np.full(n, -1, np.int64)
    succ_v[be[:, 0]] = be[:, 1]
    verts = be[:, 0]
    g = sp.coo_matrix((np.ones(len(be)), (be[:, 0], be[:, 1])), shape=(n, n))
    _, lab = connected_components(g, directed=False)
    lab_b = lab[verts]
    uniq, loop_id = np.unique(lab_b, return_inverse=True)
    start = np.full(len(uniq), n, np.int64)
    np.minimum.at(start, loop_id, verts)
    # rank along each loop: distance from its start, by pointer doubling on the reversed links
    pos = np.full(n, -1, np.int64)
    pos[verts] = np.arange(len(verts))
    is_start = np.zeros(n, bool)
    is_start[start] = True
    # predecessor of each vertex; the start's predecessor is itself (the list's head)
    pred_v = np.full(n, -1, np.int64)
    pred_v[be[:, 1]] = be[:, 0]
    ptr = pred_v[verts].copy()
    ptr[is_start[verts]] = verts[is_start[verts]]
    dist = (~is_start[verts]).astype(np.int64)
    ptr_idx = pos[ptr]
    for _ in range(int(np.ceil(np.log2(max(len(verts), 2)))) + 1):
        dist = dist + np.where(ptr_idx != np.arange(len(verts)), dist[ptr_idx], 0)
        ptr_idx = ptr_idx[ptr_idx]
    order = np.lexsort((dist, loop_id))
    bounds = np.flatnonzero(np.r_[True, loop_id[order][1:] != loop_id[order][:-1], True])
    return [verts[order[bounds[i] : bounds[i + 1]]] for i in range(len(bounds) - 1)]


@dataclass
class SurfaceTopology:
    """Euler characteristic χ = V − E + F, boundary loop count b and genus g = (2 − χ − b)/2."""

    euler: int
    boundaries: int
    genus: int

    @property
    def is_disk(self) -> bool:
        return self.boundaries == 1 and self.genus == 0

    def describe(self) -> str:
        if self.boundaries == 0:
            kind = "closed sphere" if self.genus == 0 else f"closed genus-{self.genus} surface"
        elif self.is_disk:
            kind = "disk"
        else:
            kind = f"genus-{self.genus} surface with {self.boundaries} boundary loops"
        return kind


def surface_topology(faces: np.ndarray) -> SurfaceTopology:
    """χ, b, g of one connected manifold triangle mesh (vertices unused by faces are ignored)."""
    faces = np.asarray(faces, np.int64)
    n = int(faces.max()) + 1
    keys = edge_keys(faces.ravel(), faces[:, [1, 2, 0]].ravel(), n)
    n_e = len(np.unique(keys))
    n_v = len(np.unique(faces))
    chi = n_v - n_e + len(faces)
    b = len(boundary_loops(faces))
    return SurfaceTopology(chi, b, (2 - chi - b) // 2)


def tree_path_edges(pred: np.ndarray, sources: np.ndarray) -> np.ndarray:
    """``(k, 2)`` (child, parent) pairs on the tree paths from ``sources`` to their roots.

    ``pred`` is a predecessor array (negative at roots, e.g. scipy's ``-9999``).
    Walks all paths together, one tree level per step.
    """
    cur = np.unique(np.asarray(sources, np.int64))
    cur = cur[pred[cur] >= 0]
    seen = np.zeros(len(pred), bool)
    out = []
    while len(cur):
        cur = cur[~seen[cur]]
        seen[cur] = True
        par = pred[cur]
        out.append(np.stack([cur, par], 1))
        cur = par[pred[par] >= 0] if len(par) else par
        cur = np.unique(cur)
    return np.concatenate(out) if out else np.zeros((0, 2), np.int64)


#: cut paths avoid edges opposite an angle above this (they would be boundary edges of slivers)
SLIVER_ANGLE = 2.0 * np.pi / 3.0


def cut_weights(vertices: np.ndarray, faces: np.ndarray, keys: np.ndarray, forbidden=None) -> np.ndarray:
    """Path weights ``(k,)`` of the edges ``keys`` (sorted :func:`edge_keys`): 3D length, ×100 where an
    opposite angle exceeds 120° — a cut along such an edge would leave a triangle that a flat metric
    can only keep valid by folding (its obtuse corner cannot be straightened by Ptolemy flips across a
    boundary). ``forbidden`` keys (n-gon diagonals) get an infinite weight: never cut."""
    n = len(vertices)
    ang = corner_angles(vertices, faces)  # (m, 3), corner k opposite edge (k+1, k+2)
    opp_keys = edge_keys(faces[:, [1, 2, 0]].ravel(), faces[:, [2, 0, 1]].ravel(), n)
    idx = np.searchsorted(keys, opp_keys)
    worst = np.zeros(len(keys))
    ok = (idx < len(keys)) & (keys[np.minimum(idx, len(keys) - 1)] == opp_keys)
    np.maximum.at(worst, idx[ok], ang.ravel()[ok])
    a, b = keys // n, keys % n
    length = np.linalg.norm(vertices[a] - vertices[b], axis=1)
    w = length * np.where(worst > SLIVER_ANGLE, 100.0, 1.0)
    if forbidden is not None and len(forbidden):
        w[np.isin(keys, forbidden)] = np.inf
    return w


def _edge_graph(n, a, b, w):
    keep = np.isfinite(w)
    a, b, w = a[keep], b[keep], w[keep]
    return sp.csr_matrix((np.concatenate([w, w]), (np.concatenate([a, b]), np.concatenate([b, a]))), shape=(n, n))


def cut_to_disk(vertices: np.ndarray, faces: np.ndarray, forbidden: np.ndarray | None = None):
    """Edges to cut so that one connected triangle mesh becomes a topological disk.

    Returns ``(cut_keys, kind, description)``: the :func:`edge_keys` of the cut
    edges; ``kind`` is ``'none'`` (already a disk), ``'slit'`` (closed genus 0:
    a path between two far-apart vertices), ``'generators'`` (closed genus ≥ 1:
    a tree–cotree system of 2g loops through one vertex) or ``'joins'`` (surfaces
    with boundary: paths joining the boundary loops and, for handles, the
    generator loops — every hole is filled with a fan to a virtual vertex so a
    boundary acts as one vertex). Edge weights are 3D lengths, so cuts follow
    short paths; ``forbidden`` edge keys (n-gon diagonals) are never cut.
    """
    vertices = np.asarray(vertices, float)
    faces = np.asarray(faces, np.int64)
    n = len(vertices)
    topo = surface_topology(faces)
    if topo.is_disk:
        return np.zeros(0, np.int64), "none", "disk, no cut"
    keys_all = edge_keys(faces.ravel(), faces[:, [1, 2, 0]].ravel(), n)
    uk = np.unique(keys_all)
    E = np.stack([uk // n, uk % n], 1)
    length = cut_weights(vertices, faces, uk, forbidden)
    if topo.boundaries == 0 and topo.genus == 0:
        g = _edge_graph(n, E[:, 0], E[:, 1], length)
        start = int(faces[0, 0])
        d0 = dijkstra(g, indices=start)
        a = int(np.argmax(np.where(np.isfinite(d0), d0, -1)))
        d1, pred = dijkstra(g, indices=a, return_predecessors=True)
        b = int(np.argmax(np.where(np.isfinite(d1), d1, -1)))
        path = tree_path_edges(pred, [b])
        keys = np.unique(edge_keys(path[:, 0], path[:, 1], n))
        return keys, "slit", f"closed sphere: slit along {len(keys)} edges"
    # fill holes with fans to virtual vertices n, n+1, ...
    be, loop_of_edge, n_loops = boundary_loop_labels(faces)
    virt = n + loop_of_edge
    fan = np.stack([be[:, 1], be[:, 0], virt], 1)
    faces2 = np.concatenate([faces, fan])
    n2 = n + n_loops
    tails = faces2.ravel()
    heads = faces2[:, [1, 2, 0]].ravel()
    keys2 = edge_keys(tails, heads, n2)
    uk2, inv2 = np.unique(keys2, return_inverse=True)
    E2 = np.stack([uk2 // n2, uk2 % n2], 1)
    real = E2[:, 1] < n
    finite = length[np.isfinite(length)]
    w = np.full(len(E2), 1e-9 * (finite.mean() if len(finite) else 1.0))  # fan edges: (almost) free
    w[real] = length[np.searchsorted(uk, edge_keys(E2[real, 0], E2[real, 1], n))]
    g = _edge_graph(n2, E2[:, 0], E2[:, 1], w)
    root = n if n_loops else int(faces[0, 0])
    _, pred = dijkstra(g, indices=root, return_predecessors=True)
    tree_child = np.flatnonzero(pred >= 0)
    tree_keys = edge_keys(tree_child, pred[tree_child], n2)
    in_tree = np.isin(uk2, tree_keys)
    # dual graph over faces2 through non-tree edges; its spanning tree is the cotree
    face_edge2 = inv2.reshape(-1, 3)
    fe_flat = face_edge2.ravel()
    order = np.argsort(fe_flat, kind="stable")
    f_of = order // 3
    pair_f0, pair_f1 = f_of[0::2], f_of[1::2]
    pair_e = fe_flat[order][0::2]
    cross = ~in_tree[pair_e]
    m2 = len(faces2)
    # dual spanning tree, minimum for weights 1 (never-cut n-gon diagonals: crossed first) or 2; a face
    # pair sharing two edges keeps one link, so only one of those edges joins the cotree
    is_forbidden = np.zeros(len(uk2), bool)
    if forbidden is not None and len(forbidden):  # keys of the fan-filled surface use base n2
        is_forbidden = np.isin(uk2, edge_keys(forbidden // n, forbidden % n, n2))
    ce = np.flatnonzero(cross)
    dual_w = np.where(is_forbidden[pair_e[ce]], 1.0, 2.0)
    pk = edge_keys(pair_f0[ce], pair_f1[ce], m2)
    order = np.lexsort((dual_w, pk))
    _, first = np.unique(pk[order], return_index=True)
    links = ce[order[first]]
    dw = dual_w[order[first]]
    dg = sp.csr_matrix((dw, (pair_f0[links], pair_f1[links])), shape=(m2, m2))
    mst = minimum_spanning_tree(dg).tocoo()
    tree_pairs = edge_keys(mst.row, mst.col, m2)
    in_cotree = np.zeros(len(uk2), bool)
    in_cotree[pair_e[links[np.isin(edge_keys(pair_f0[links], pair_f1[links], m2), tree_pairs)]]] = True
    leftover = np.flatnonzero(~in_tree & ~in_cotree)
    sources = np.concatenate([E2[leftover].ravel(), n + np.arange(1, n_loops)])
    path = tree_path_edges(pred, sources)
    cut_pairs = np.concatenate([E2[leftover], path]) if len(leftover) else path
    cut_pairs = cut_pairs[(cut_pairs < n).all(axis=1)]  # drop fan edges inside the holes
    keys = np.unique(edge_keys(cut_pairs[:, 0], cut_pairs[:, 1], n))
    if topo.boundaries == 0:
        return keys, "generators", f"closed genus-{topo.genus} surface: {2 * topo.genus} generator loops, {len(keys)} edges"
    parts = []
    if topo.boundaries > 1:
        parts.append(f"{topo.boundaries - 1} paths joining {topo.boundaries} boundary loops")
    if topo.genus:
        parts.append(f"{2 * topo.genus} generator loops")
    return keys, "joins", f"{topo.describe()}: " + " and ".join(parts) + f", {len(keys)} edges"


#: a genus-0 chart whose boundary length² is below this fraction of its area counts as "nearly closed"
SHORT_BOUNDARY = 0.1


def short_boundary_slit(vertices: np.ndarray, faces: np.ndarray, forbidden: np.ndarray | None = None):
    """Slit a nearly closed genus-0 chart from its boundary to the farthest vertex; ``(keys, description)``.

    A tiny hole with natural boundary conditions acts like a sphere with one
    free cone, which has no flat metric: ``u`` runs to −12 and more. When the
    total boundary length² is below ``SHORT_BOUNDARY`` × area, the chart is
    treated like a closed sphere: cut along the shortest path (3D lengths,
    slivers avoided) from the boundary to the vertex farthest from it. Returns
    no keys otherwise.
    """
    vertices = np.asarray(vertices, float)
    faces = np.asarray(faces, np.int64)
    n = len(vertices)
    be = boundary_halfedges(faces)
    if len(be) == 0:
        return np.zeros(0, np.int64), ""
    length = np.linalg.norm(vertices[be[:, 0]] - vertices[be[:, 1]], axis=1).sum()
    p = vertices[faces]
    area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1).sum()
    if length**2 >= SHORT_BOUNDARY * area:
        return np.zeros(0, np.int64), ""
    uk = np.unique(edge_keys(faces.ravel(), faces[:, [1, 2, 0]].ravel(), n))
    E = np.stack([uk // n, uk % n], 1)
    g = _edge_graph(n, E[:, 0], E[:, 1], cut_weights(vertices, faces, uk, forbidden))
    dist, pred, _ = dijkstra(g, indices=np.unique(be.ravel()), min_only=True, return_predecessors=True)
    far = int(np.argmax(np.where(np.isfinite(dist), dist, -1)))
    path = tree_path_edges(pred, [far])
    keys = np.unique(edge_keys(path[:, 0], path[:, 1], n))
    return keys, f"short boundary ({length:.3g} for an area of {area:.3g}): slit to the farthest point along {len(keys)} edges"


def paths_to_boundary(vertices: np.ndarray, faces: np.ndarray, targets: np.ndarray,
                      forbidden: np.ndarray | None = None) -> np.ndarray:
    """Edge keys of shortest paths (3D lengths) from ``targets`` to the boundary of a disk.

    One multi-source Dijkstra from all boundary vertices; the union of the
    paths is a forest hanging off the boundary, so cutting along it keeps the
    disk a disk.
    """
    vertices = np.asarray(vertices, float)
    faces = np.asarray(faces, np.int64)
    n = len(vertices)
    targets = np.asarray(targets, np.int64)
    if len(targets) == 0:
        return np.zeros(0, np.int64)
    keys_all = edge_keys(faces.ravel(), faces[:, [1, 2, 0]].ravel(), n)
    uk = np.unique(keys_all)
    E = np.stack([uk // n, uk % n], 1)
    g = _edge_graph(n, E[:, 0], E[:, 1], cut_weights(vertices, faces, uk, forbidden))
    bverts = np.unique(boundary_halfedges(faces).ravel())
    _, pred, _ = dijkstra(g, indices=bverts, min_only=True, return_predecessors=True)
    path = tree_path_edges(pred, targets)
    return np.unique(edge_keys(path[:, 0], path[:, 1], n))
