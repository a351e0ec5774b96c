"""Per-triangle and per-edge geometry of triangle meshes, vectorised over elements.

Every function takes plain arrays:

* ``vertices`` — ``(n, 3)`` float64 positions (scene units, metres);
* ``faces``    — ``(m, 3)`` int vertex indices, counter-clockwise seen from the
  side the normal points to (the mesh's own winding defines "outside").

Corner ``k`` of face ``f`` is vertex ``faces[f, k]``; the edge *opposite* corner
``k`` joins ``faces[f, (k+1)%3]`` and ``faces[f, (k+2)%3]``.

These are the building blocks of the curvature measures (course notes ch. 3),
the cotan Laplacian (ch. 3 §2.3, ch. 8, ch. 11) and the shell energies (ch. 4–5).
"""

from __future__ import annotations

import hashlib

import numpy as np
import scipy.sparse as sp

__all__ = [
    "clear_caches",
    "triangle_metrics",
    "unique_rows",
    "edge_topology",
    "scatter_to_vertices",
    "face_vectors",
    "face_normals",
    "face_areas",
    "corner_angles",
    "corner_cotangents",
    "unique_edges",
    "edge_lengths",
    "mean_edge_length",
    "vertex_normals",
    "mixed_voronoi_areas",
    "barycentric_areas",
    "cotan_weights",
    "cotan_laplacian",
]


def scatter_to_vertices(faces: np.ndarray, corner_values: np.ndarray, n_vertices: int) -> np.ndarray:
    """Sum per-corner values ``(m, 3)`` into their vertices: returns ``(n_vertices,)``."""
    return np.bincount(np.asarray(faces).ravel(), weights=np.asarray(corner_values, dtype=float).ravel(), minlength=n_vertices)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of ``(..., 3)`` arrays (faster than ``np.cross`` on many rows)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def face_vectors(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Edge vectors of each triangle.

    Returns ``(m, 3, 3)``: ``out[f, k]`` is the vector of the edge opposite
    corner ``k``, pointing from corner ``k+1`` to corner ``k+2`` (indices mod 3).
    """
    p = np.asarray(vertices, float)[faces]  # (m, 3, 3)
    return p[:, [2, 0, 1]] - p[:, [1, 2, 0]]


def triangle_metrics(vertices: np.ndarray, faces: np.ndarray):
    """The per-triangle numbers every other quantity is built from, in one pass.

    Returns
    -------
    double_areas : ``(m,)`` twice the triangle areas, ``|(p1 − p0) × (p2 − p0)|``.
    corner_dots : ``(m, 3)`` ``(p_{k+1} − p_k) · (p_{k+2} − p_k)`` at corner ``k``;
        ``cot θ_k = corner_dots / double_areas`` and ``θ_k = atan2(double_areas, corner_dots)``.
    squared_lengths : ``(m, 3)`` squared length of the edge opposite corner ``k``.
    """
    e = face_vectors(vertices, faces)  # e[:, k] = p_{k+2} − p_{k+1}
    squared = np.einsum("fkd,fkd->fk", e, e)
    double_areas = np.linalg.norm(_cross(e[:, 0], e[:, 1]), axis=1)
    # at corner k the two edges are −e[k+2] (to k+1) and e[k+1] (to k+2)
    dots = -np.einsum("fkd,fkd->fk", e[:, [2, 0, 1]], e[:, [1, 2, 0]])
    return double_areas, dots, squared


def face_normals(vertices: np.ndarray, faces: np.ndarray, unit: bool = True) -> np.ndarray:
    """Face normals ``(m, 3)`` by the right-hand rule of the winding.

    With ``unit=False`` the vector has length twice the triangle area (the
    un-normalised cross product ``(p1 - p0) × (p2 - p0)``). Degenerate faces
    get a zero normal when ``unit=True``.
    """
    p = np.asarray(vertices, float)[faces]
    n = _cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    if not unit:
        return n
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, length, out=np.zeros_like(n), where=length > 0)


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Triangle areas ``(m,)``, non-negative, in scene units squared."""
    return 0.5 * np.linalg.norm(face_normals(vertices, faces, unit=False), axis=1)


def corner_angles(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Interior angles ``(m, 3)`` in radians; ``out[f, k]`` is the angle at corner ``k``.

    Computed with ``atan2(2A, a · b)``, accurate for angles near 0 and π
    (unlike ``arccos``). Degenerate triangles give angles 0 or π.
    """
    double_areas, dots, _ = triangle_metrics(vertices, faces)
    return np.arctan2(double_areas[:, None], dots)


def corner_cotangents(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Cotangents of the interior angles ``(m, 3)``, ``cot θ = (a · b) / 2A``.

    A zero-area triangle gives ``±inf``/``nan``; callers validate input first
    (see :mod:`solvers.mesh_checks`).
    """
    double_areas, dots, _ = triangle_metrics(vertices, faces)
    with np.errstate(divide="ignore", invalid="ignore"):
        return dots / double_areas[:, None]


def unique_rows(rows: np.ndarray, n_values: int | None = None):
    """``np.unique(rows, axis=0, return_inverse=True, return_counts=True)`` for small int rows, fast.

    Rows of non-negative ints below ``n_values`` are packed into one int64 key
    (1-D sorting is ~20× faster than numpy's row-wise unique); falls back to
    the row-wise version when the key would overflow.
    """
    rows = np.asarray(rows, np.int64)
    k = rows.shape[1]
    n = int(rows.max()) + 1 if n_values is None and rows.size else int(n_values or 1)
    if rows.size == 0:
        return rows.reshape(0, k), np.zeros(0, np.int64), np.zeros(0, np.int64)
    if n ** k >= 2**62:
        uniq, inv, cnt = np.unique(rows, axis=0, return_inverse=True, return_counts=True)
        return uniq, inv.ravel(), cnt
    key = rows[:, 0].copy()
    for c in range(1, k):
        key = key * n + rows[:, c]
    ukey, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
    out = np.empty((len(ukey), k), np.int64)
    for c in range(k - 1, -1, -1):
        out[:, c] = ukey % n
        ukey = ukey // n
    return out, inv.ravel(), cnt


_TOPOLOGY_CACHE: dict = {}


def clear_caches() -> None:
    """Forget memoised topology (benchmarks call this so every timed run starts cold)."""
    _TOPOLOGY_CACHE.clear()


def edge_topology(faces: np.ndarray):
    """Undirected edges and their half-edges (memoised on the faces' contents).

    Returns
    -------
    edges : ``(e, 2)`` int64, each row sorted ``(i < j)``, rows sorted lexicographically.
    half_edge_edge : ``(3m,)`` int64, the edge of half-edge ``3 f + k`` — the
        half-edge of face ``f`` opposite corner ``k``, running from corner
        ``k+1`` to corner ``k+2``.
    counts : ``(e,)`` int64, the number of faces using each edge (1 on the boundary).
    """
    faces = np.ascontiguousarray(faces, np.int64)
    key = (faces.shape, hashlib.blake2b(faces.tobytes(), digest_size=16).digest())
    hit = _TOPOLOGY_CACHE.get(key)
    if hit is not None:
        return hit
    heads = faces[:, [1, 2, 0]].ravel()
    tails = faces[:, [2, 0, 1]].ravel()
    pairs = np.stack([np.minimum(heads, tails), np.maximum(heads, tails)], axis=1)
    out = unique_rows(pairs, int(faces.max()) + 1 if faces.size else 1)
    for a in out:
        a.flags.writeable = False  # shared between callers
    if len(_TOPOLOGY_CACHE) >= 4:
        _TOPOLOGY_CACHE.pop(next(iter(_TOPOLOGY_CACHE)))
    _TOPOLOGY_CACHE[key] = out
    return out


def unique_edges(faces: np.ndarray):
    """Unique undirected edges of a triangle mesh.

    Returns
    -------
    edges : ``(e, 2)`` int, each row sorted ``(i < j)``, rows sorted lexicographically.
    face_edge : ``(m, 3)`` int, ``face_edge[f, k]`` is the index of the edge
        opposite corner ``k`` of face ``f``.
    """
    edges, he_edge, _ = edge_topology(faces)
    return edges, he_edge.reshape(-1, 3)


def edge_lengths(vertices: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Lengths ``(e,)`` of edges given as ``(e, 2)`` vertex index pairs."""
    return np.linalg.norm(vertices[edges[:, 1]] - vertices[edges[:, 0]], axis=1)


def mean_edge_length(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Mean length of the unique edges: the length scale of mesh-relative parameters."""
    edges, _ = unique_edges(faces)
    return float(edge_lengths(vertices, edges).mean()) if len(edges) else 0.0


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit area-weighted vertex normals ``(n, 3)`` (zero for unreferenced vertices).

    This is the direction of the vector area ∇Vol of ch. 3 §2.2 (up to a factor).
    """
    n = face_normals(vertices, faces, unit=False)  # 2 × area × unit normal
    acc = np.stack([scatter_to_vertices(faces, np.repeat(n[:, [d]], 3, axis=1), len(vertices)) for d in range(3)], axis=1)
    length = np.linalg.norm(acc, axis=1, keepdims=True)
    return np.divide(acc, length, out=np.zeros_like(acc), where=length > 0)


def mixed_voronoi_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Mixed Voronoi vertex areas ``(n,)`` (Meyer, Desbrun, Schröder, Barr 2003).

    For a non-obtuse triangle each corner receives its circumcentric Voronoi
    part ``(|e_j|² cot α_j + |e_k|² cot α_k) / 8``; in an obtuse triangle the
    obtuse corner receives half of the area and the other two a quarter each.
    The areas tile the surface exactly: ``sum(out) == face_areas(...).sum()``.
    This is the mass matrix of the pointwise curvatures (ch. 3).
    """
    double_areas, dots, sq = triangle_metrics(vertices, faces)
    with np.errstate(divide="ignore", invalid="ignore"):
        cot = dots / double_areas[:, None]
    area = 0.5 * double_areas
    # Voronoi part at corner k: edges adjacent to k are opposite k+1 and k+2.
    voronoi = (sq[:, [1, 2, 0]] * cot[:, [1, 2, 0]] + sq[:, [2, 0, 1]] * cot[:, [2, 0, 1]]) / 8.0
    obtuse = dots < 0
    any_obtuse = obtuse.any(axis=1)
    part = np.where(any_obtuse[:, None], np.where(obtuse, 0.5, 0.25) * area[:, None], voronoi)
    return scatter_to_vertices(faces, part, len(vertices))


def barycentric_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Barycentric vertex areas ``(n,)``: a third of the incident triangle areas."""
    area = face_areas(vertices, faces) / 3.0
    return scatter_to_vertices(faces, np.repeat(area[:, None], 3, axis=1), len(vertices))


def cotan_weights(vertices: np.ndarray, faces: np.ndarray):
    """Edge weights ``w_ij = (cot α_ij + cot β_ij) / 2`` (one term on boundary edges).

    Returns ``(edges, weights)`` with ``edges`` as in :func:`unique_edges`.
    These are the diagonal entries of the primal–dual Hodge star ⋆1 on a surface.
    """
    edges, face_edge = unique_edges(faces)
    cot = corner_cotangents(vertices, faces)
    weights = np.bincount(face_edge.ravel(), weights=0.5 * cot.ravel(), minlength=len(edges))
    return edges, weights


def cotan_laplacian(vertices: np.ndarray, faces: np.ndarray) -> sp.csr_matrix:
    """The cotan Laplacian ``L`` ``(n, n)``, symmetric positive semidefinite.

    ``(L u)_i = Σ_j w_ij (u_i − u_j)`` with ``w_ij = (cot α_ij + cot β_ij)/2``,
    so ``uᵀ L u`` is the Dirichlet energy ``∫|∇u|²`` of the piecewise-linear
    interpolant, ``L = d0ᵀ ⋆1 d0`` and ``L = −cotmatrix`` of libigl.
    Applied to positions, ``(L x)_i = ∇_i Area ≈ 2 H_i A_i n_i`` (ch. 3 §2.3).
    """
    n = len(vertices)
    edges, w = cotan_weights(vertices, faces)
    i, j = edges[:, 0], edges[:, 1]
    off = sp.coo_matrix((np.concatenate([-w, -w]), (np.concatenate([i, j]), np.concatenate([j, i]))), shape=(n, n))
    diag = np.bincount(i, weights=w, minlength=n) + np.bincount(j, weights=w, minlength=n)
    return (off + sp.diags(diag)).tocsr()
