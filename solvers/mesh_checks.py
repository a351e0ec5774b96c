"""Input validation for triangle meshes, shared by every solver.

A solver calls :func:`validate_triangle_mesh` before it computes anything, so
bad input never reaches a formula and the Blender operator can report one
clear sentence and change nothing. All checks are vectorised.

Vertices ``(n, 3)`` float64, faces ``(m, 3)`` int.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .geometry import edge_topology, unique_rows

__all__ = ["MeshError", "MeshReport", "validate_triangle_mesh", "edge_face_incidence"]


class MeshError(ValueError):
    """Raised for meshes a solver cannot accept; the message is meant for the user."""


@dataclass
class MeshReport:
    """What :func:`validate_triangle_mesh` found.

    Errors make the mesh unusable (the validator raises :class:`MeshError`
    listing them); warnings are reported but the solver proceeds.
    """

    n_vertices: int
    n_faces: int
    loose_vertices: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    nan_vertices: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    degenerate_faces: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    repeated_index_faces: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    nonmanifold_edges: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), int))
    nonmanifold_vertices: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    misoriented_edges: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), int))
    duplicate_faces: np.ndarray = field(default_factory=lambda: np.zeros(0, int))

    @property
    def errors(self) -> list[str]:
        out = []
        if self.n_faces == 0:
            out.append("the mesh has no faces")
        if len(self.nan_vertices):
            out.append(f"{len(self.nan_vertices)} vertices have NaN or infinite coordinates")
        if len(self.repeated_index_faces):
            out.append(f"{len(self.repeated_index_faces)} faces use the same vertex twice")
        if len(self.degenerate_faces):
            out.append(f"{len(self.degenerate_faces)} faces have zero area (merge or dissolve them first)")
        if len(self.duplicate_faces):
            out.append(f"{len(self.duplicate_faces)} faces are duplicates of other faces")
        if len(self.nonmanifold_edges):
            out.append(f"{len(self.nonmanifold_edges)} non-manifold edges (used by more than two faces)")
        if len(self.nonmanifold_vertices):
            out.append(
                f"{len(self.nonmanifold_vertices)} non-manifold vertices (their faces do not form one fan)"
            )
        if len(self.misoriented_edges):
            out.append(
                f"{len(self.misoriented_edges)} edges join faces of opposite winding (recalculate normals first)"
            )
        return out

    @property
    def warnings(self) -> list[str]:
        out = []
        if len(self.loose_vertices):
            out.append(f"{len(self.loose_vertices)} loose vertices (in no face) were skipped")
        return out


def edge_face_incidence(faces: np.ndarray):
    """Directed half-edges grouped by undirected edge (see :func:`solvers.geometry.edge_topology`).

    Returns ``(edges (e, 2), half_edge_edge (3m,), counts (e,))``.
    """
    return edge_topology(faces)


def validate_triangle_mesh(
    vertices: np.ndarray,
    faces: np.ndarray,
    *,
    area_tolerance: float = 1e-12,
    require_orientable: bool = True,
    raise_on_error: bool = True,
) -> MeshReport:
    """Check a triangle mesh for everything a DDG solver cannot handle.

    Parameters
    ----------
    vertices : ``(n, 3)`` float positions.
    faces : ``(m, 3)`` int indices into ``vertices``.
    area_tolerance : a face is degenerate when its area is below
        ``area_tolerance × (mean edge length)²`` — relative, so the test is
        the same at every scale (1e-3 m or 1e3 m meshes).
    require_orientable : reject edges whose two faces traverse it in the same
        direction (inconsistent winding makes signed curvature meaningless).
    raise_on_error : raise :class:`MeshError` (message lists every problem)
        instead of returning a report with errors.

    Returns
    -------
    MeshReport; its ``warnings`` (loose vertices) do not stop a solver.
    """
    vertices = np.asarray(vertices, dtype=float)
    faces = np.asarray(faces)
    n, m = len(vertices), len(faces)
    report = MeshReport(n_vertices=n, n_faces=m)
    if m == 0:
        if raise_on_error:
            raise MeshError("; ".join(report.errors))
        return report
    if faces.ndim != 2 or faces.shape[1] != 3:
        raise MeshError(f"faces must be an (m, 3) array of triangles, got shape {faces.shape}")
    if faces.min() < 0 or faces.max() >= n:
        raise MeshError("faces reference vertices that do not exist")

    used = np.zeros(n, bool)
    used[faces.ravel()] = True
    report.loose_vertices = np.flatnonzero(~used)
    finite = np.isfinite(vertices).all(axis=1)
    report.nan_vertices = np.flatnonzero(~finite & used)

    repeated = (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 2] == faces[:, 0])
    report.repeated_index_faces = np.flatnonzero(repeated)

    if not len(report.nan_vertices):
        p = vertices[faces]
        cross = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
        area2 = np.linalg.norm(cross, axis=1)
        edge_len = np.linalg.norm(p - p[:, [1, 2, 0]], axis=2)
        scale = edge_len.mean() if np.isfinite(edge_len).all() else 1.0
        report.degenerate_faces = np.flatnonzero((area2 <= 2 * area_tolerance * scale**2) & ~repeated)

    _, face_class, counts_f = unique_rows(np.sort(faces, axis=1), n)
    if (counts_f > 1).any():
        first = np.full(len(counts_f), m)
        np.minimum.at(first, face_class, np.arange(m))
        dup_mask = np.ones(m, bool)
        dup_mask[first] = False
        report.duplicate_faces = np.flatnonzero(dup_mask)

    edges, he_edge, counts = edge_face_incidence(faces)
    report.nonmanifold_edges = edges[counts > 2]

    heads = faces[:, [1, 2, 0]].ravel()
    tails = faces[:, [2, 0, 1]].ravel()
    if require_orientable:
        # On a manifold edge used twice, the two half-edges must run in opposite directions.
        forward = (heads < tails).astype(int)
        fwd_count = np.bincount(he_edge, weights=forward, minlength=len(edges))
        mis = (counts == 2) & (fwd_count != 1)
        report.misoriented_edges = edges[mis]

    report.nonmanifold_vertices = _nonmanifold_vertices(faces, n, he_edge, counts)

    if raise_on_error and report.errors:
        raise MeshError("Cannot use this mesh: " + "; ".join(report.errors) + ".")
    return report


def _nonmanifold_vertices(faces, n, he_edge, counts):
    """Vertices whose incident faces split into more than one edge-connected fan.

    Corners are graph nodes; the two corners at the same vertex in two faces
    that share an (at most two-face) edge through that vertex are joined. A
    manifold vertex (disk or half-disk) has exactly one component of corners.
    """
    m = len(faces)
    corner_vertex = faces.ravel()  # corner 3 f + k
    # Half-edge 3f+k joins corners (f, k+1) and (f, k+2).
    f_idx = np.repeat(np.arange(m), 3)
    k_idx = np.tile(np.arange(3), m)
    c1 = 3 * f_idx + (k_idx + 1) % 3
    c2 = 3 * f_idx + (k_idx + 2) % 3
    manifold = counts[he_edge] == 2
    order = np.argsort(he_edge[manifold], kind="stable")
    he = np.flatnonzero(manifold)[order]
    a, b = he[0::2], he[1::2]  # the two half-edges of each manifold edge
    # Match corners by vertex: the corners of a at vertex x and of b at vertex x.
    a1, a2, b1, b2 = c1[a], c2[a], c1[b], c2[b]
    same = corner_vertex[a1] == corner_vertex[b1]
    rows = np.concatenate([a1, a2])
    cols = np.concatenate([np.where(same, b1, b2), np.where(same, b2, b1)])
    graph = sp.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(3 * m, 3 * m))
    n_comp, labels = connected_components(graph, directed=False)
    # Count distinct components per vertex.
    pairs, _, _ = unique_rows(np.stack([corner_vertex, labels], axis=1), max(n, n_comp))
    fans = np.bincount(pairs[:, 0], minlength=n)
    return np.flatnonzero(fans > 1)
