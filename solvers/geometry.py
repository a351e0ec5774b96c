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

import numpy as np
import scipy.sparse as sp

__all__ = [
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


def face_vectors(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Edge vectors of each triangle.

    Returns ``(m, 3, 3)``: ``out[f, k]`` is the vector of the edge opposite
    corner ``k``, pointing from corner ``k+1`` to corner ``k+2`` (indices mod 3).
    """
    p = vertices[faces]  # (m, 3, 3)
    return p[:, [2, 0, 1]] - p[:, [1, 2, 0]]


def face_normals(vertices: np.ndarray, faces: np.ndarray, unit: bool = True) -> np.ndarray:
    """Face normals ``(m, 3)`` by the right-hand rule of the winding.

    With ``unit=False`` the vector has length twice the triangle area (the
    un-normalised cross product ``(p1 - p0) × (p2 - p0)``). Degenerate faces
    get a zero normal when ``unit=True``.
    """
    p = vertices[faces]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    if not unit:
        return n
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, length, out=np.zeros_like(n), where=length > 0)


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Triangle areas ``(m,)``, non-negative, in scene units squared."""
    return 0.5 * np.linalg.norm(face_normals(vertices, faces, unit=False), axis=1)


def corner_angles(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Interior angles ``(m, 3)`` in radians; ``out[f, k]`` is the angle at corner ``k``.

    Computed with ``atan2(|a × b|, a · b)``, accurate for angles near 0 and π
    (unlike ``arccos``). Degenerate (zero-length) edges give angle 0.
    """
    p = vertices[faces]
    a = p[:, [1, 2, 0]] - p  # to next corner
    b = p[:, [2, 0, 1]] - p  # to previous corner
    cross = np.linalg.norm(np.cross(a, b), axis=2)
    dot = np.einsum("fkd,fkd->fk", a, b)
    return np.arctan2(cross, dot)


def corner_cotangents(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Cotangents of the interior angles ``(m, 3)``, ``cot = (a · b) / |a × b|``.

    A zero-area triangle gives ``±inf``/``nan``; callers validate input first
    (see :mod:`solvers.mesh_checks`).
    """
    p = vertices[faces]
    a = p[:, [1, 2, 0]] - p
    b = p[:, [2, 0, 1]] - p
    cross = np.linalg.norm(np.cross(a, b), axis=2)
    dot = np.einsum("fkd,fkd->fk", a, b)
    with np.errstate(divide="ignore", invalid="ignore"):
        return dot / cross


def unique_edges(faces: np.ndarray):
    """Unique undirected edges of a triangle mesh.

    Returns
    -------
    edges : ``(e, 2)`` int, each row sorted ``(i < j)``, rows sorted lexicographically.
    face_edge : ``(m, 3)`` int, ``face_edge[f, k]`` is the index of the edge
        opposite corner ``k`` of face ``f``.
    """
    faces = np.asarray(faces)
    half = np.stack([faces[:, [1, 2, 0]], faces[:, [2, 0, 1]]], axis=2).reshape(-1, 2)
    half = np.sort(half, axis=1)
    edges, inverse = np.unique(half, axis=0, return_inverse=True)
    return edges, inverse.reshape(-1, 3)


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
    fv = face_vectors(vertices, faces)
    sq = np.einsum("fkd,fkd->fk", fv, fv)  # squared length of edge opposite corner k
    cot = corner_cotangents(vertices, faces)
    area = face_areas(vertices, faces)
    angles = corner_angles(vertices, faces)
    # Voronoi part at corner k: edges adjacent to k are opposite k+1 and k+2.
    voronoi = (sq[:, [1, 2, 0]] * cot[:, [1, 2, 0]] + sq[:, [2, 0, 1]] * cot[:, [2, 0, 1]]) / 8.0
    obtuse = angles > 0.5 * np.pi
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
