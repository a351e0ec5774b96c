"""Layout of a flat metric by breadth-first traversal of the dual graph (ch. 10 §3.3).

Given a triangulated disk with log-lengths ``λ̃`` that are flat at interior
vertices, the root triangle is placed with its first edge on the positive x
axis; then, level by level of a breadth-first traversal of the dual graph,
each triangle is placed across the edge it shares with its parent: its two
shared corners are copied and the third is

    z_k = z_i + (z_j − z_i) · (l̃_ik / l̃_ij) · exp(i α̃_i)

(complex numbers, ``α̃_i`` the angle at corner ``i``, counter-clockwise
triangles). The direction of every new edge is thus the parent's edge turned
by a sum of corner angles. One BFS level is one vectorised step.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components, dijkstra

from . import energy as en
from .intrinsic import Triangulation

__all__ = ["layout_corners", "corners_to_vertices"]


def _dual_graph(tri: Triangulation) -> sp.csr_matrix:
    interior = tri.interior_edges
    f0, f1 = tri.edge_face[interior, 0], tri.edge_face[interior, 1]
    m = len(tri.faces)
    return sp.csr_matrix((np.ones(2 * len(f0)), (np.concatenate([f0, f1]), np.concatenate([f1, f0]))), shape=(m, m))


def layout_corners(tri: Triangulation, u_split: np.ndarray, root: int | None = None) -> np.ndarray:
    """Planar positions of every triangle corner ``(m, 3)`` complex (units of ``exp(λ̃/2)``).

    ``u_split`` ``(n,)`` are the scale factors per triangulation vertex. Each
    connected component of the dual graph is laid out from its own root (the
    triangle nearest the component's centre in BFS depth when ``root`` is None);
    components are placed independently at the origin.
    """
    m = len(tri.faces)
    cl = tri.corner_lam(u_split)  # (m, 3) λ̃ opposite each corner
    alpha = en.triangle_angles(cl)
    Z = np.zeros((m, 3), complex)
    if m == 0:
        return Z
    graph = _dual_graph(tri)
    n_comp, comp = connected_components(graph, directed=False)
    depth = np.full(m, -1, np.int64)
    parent = np.full(m, -1, np.int64)
    roots = []
    for c in range(n_comp):
        faces_c = np.flatnonzero(comp == c)
        r = int(faces_c[0]) if root is None or comp[root] != c else int(root)
        if root is None and len(faces_c) > 2:
            # a central root keeps the BFS shallow: halfway between two far-apart triangles
            d0 = dijkstra(graph, indices=r, unweighted=True)
            far = int(faces_c[np.argmax(d0[faces_c])])
            d1 = dijkstra(graph, indices=far, unweighted=True)
            r = int(faces_c[np.argmin(np.abs(d1[faces_c] - 0.5 * d1[faces_c].max()))])
        dist, pred = dijkstra(graph, indices=r, unweighted=True, return_predecessors=True)
        roots.append(r)
        parent[faces_c] = pred[faces_c]
        parent[r] = -1
        depth[faces_c] = dist[faces_c].astype(np.int64)
    roots = np.array(roots)
    # root triangles: corner 0 at the origin, edge 0→1 (opposite corner 2) on the x axis
    l_root = np.exp(0.5 * cl[roots])
    Z[roots, 0] = 0.0
    Z[roots, 1] = l_root[:, 2]
    Z[roots, 2] = l_root[:, 1] * np.exp(1j * alpha[roots, 0])
    max_depth = int(depth.max())
    by_depth = np.argsort(depth, kind="stable")
    bounds = np.searchsorted(depth[by_depth], np.arange(max_depth + 2))
    FE, EF, EC = tri.face_edge, tri.edge_face, tri.edge_corner
    for level in range(1, max_depth + 1):
        f = by_depth[bounds[level] : bounds[level + 1]]
        p = parent[f]
        # corner k of f whose opposite edge is shared with the parent
        e3 = FE[f]  # (q, 3)
        other = np.where(EF[e3, 0] == f[:, None], EF[e3, 1], EF[e3, 0])
        k = np.argmax(other == p[:, None], axis=1)
        e = e3[np.arange(len(f)), k]
        kp = np.where(EF[e, 0] == p, EC[e, 0], EC[e, 1])
        k1, k2 = (k + 1) % 3, (k + 2) % 3
        zi = Z[p, (kp + 2) % 3]  # the parent runs the shared edge the other way
        zj = Z[p, (kp + 1) % 3]
        lam_ik = cl[f, k2]  # edge between corners k and k+1 is opposite corner k+2
        lam_ij = cl[f, k]
        zk = zi + (zj - zi) * np.exp(0.5 * (lam_ik - lam_ij) + 1j * alpha[f, k1])
        Z[f, k1] = zi
        Z[f, k2] = zj
        Z[f, k] = zk
    return Z


def corners_to_vertices(faces: np.ndarray, corner_z: np.ndarray, n_vertices: int):
    """Average the corner positions of each vertex: ``(z (n,) complex, spread (n,))``.

    ``spread`` is the largest distance of a corner from its vertex's mean —
    zero up to round-off for a flat disk, large across an uncut cone or handle.
    """
    idx = faces.ravel()
    cnt = np.bincount(idx, minlength=n_vertices).astype(float)
    zr = np.bincount(idx, weights=corner_z.real.ravel(), minlength=n_vertices)
    zi = np.bincount(idx, weights=corner_z.imag.ravel(), minlength=n_vertices)
    with np.errstate(invalid="ignore", divide="ignore"):
        z = (zr + 1j * zi) / np.maximum(cnt, 1)
    dev = np.abs(corner_z.ravel() - z[idx])
    spread = np.zeros(n_vertices)
    np.maximum.at(spread, idx, dev)
    return z, spread
