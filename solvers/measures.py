"""Global measures of triangle meshes: the intrinsic volumes of ch. 2 and topology.

Vertices ``(n, 3)`` float64 (metres), faces ``(m, 3)`` int.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from . import geometry as geo
from .mesh_checks import edge_face_incidence

__all__ = [
    "surface_area",
    "enclosed_volume",
    "total_mean_curvature",
    "count_components",
    "count_boundary_loops",
    "euler_characteristic",
    "genus",
    "mesh_measures",
]


def surface_area(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Total area (length²)."""
    return float(geo.face_areas(np.asarray(vertices, float), faces).sum())


def enclosed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Signed enclosed volume (length³) by the divergence theorem, ``Σ p0 · (p1 × p2) / 6``.

    Positive for a closed mesh with outward winding; translation invariant
    only for closed meshes (on open meshes it depends on the origin, so
    :func:`mesh_measures` reports it only when the mesh is closed).
    """
    p = np.asarray(vertices, float)[faces]
    return float(np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6.0)


def total_mean_curvature(vertices: np.ndarray, faces: np.ndarray) -> float:
    """``∫ H dA = ½ Σ_e |e| θ_e`` (length), H the mean of the principal curvatures.

    Steiner's formula (ch. 2 §5, ch. 3 §2.4): ``3πa`` for a cube of side ``a``,
    ``4πr`` for a sphere of radius ``r`` (in the limit).
    """
    from .curvature import edge_mean_curvature

    return float(0.5 * edge_mean_curvature(vertices, faces)[1].sum())


def _used_vertices(faces, n):
    used = np.zeros(n, bool)
    used[np.asarray(faces).ravel()] = True
    return used


def count_components(faces: np.ndarray, n_vertices: int) -> int:
    """Number of edge-connected components of the faces (loose vertices not counted)."""
    faces = np.asarray(faces)
    rows = faces.ravel()
    cols = faces[:, [1, 2, 0]].ravel()
    g = sp.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n_vertices, n_vertices))
    _, labels = connected_components(g, directed=False)
    return int(len(np.unique(labels[_used_vertices(faces, n_vertices)])))


def count_boundary_loops(faces: np.ndarray, n_vertices: int) -> int:
    """Number of boundary loops (cycles of edges used by one face).

    On a manifold mesh every boundary vertex has exactly two boundary edges,
    so the loops are the connected components of the boundary-edge graph.
    """
    edges, _, counts = edge_face_incidence(faces)
    b = edges[counts == 1]
    if len(b) == 0:
        return 0
    g = sp.coo_matrix((np.ones(len(b)), (b[:, 0], b[:, 1])), shape=(n_vertices, n_vertices))
    _, labels = connected_components(g, directed=False)
    return int(len(np.unique(labels[np.unique(b.ravel())])))


def euler_characteristic(faces: np.ndarray, n_vertices: int) -> int:
    """``χ = V − E + F`` over the vertices used by faces."""
    edges, _, _ = edge_face_incidence(faces)
    return int(_used_vertices(faces, n_vertices).sum() - len(edges) + len(faces))


def genus(faces: np.ndarray, n_vertices: int) -> int:
    """Total genus ``g = (2c − χ − b) / 2`` for ``c`` components and ``b`` boundary loops."""
    c = count_components(faces, n_vertices)
    b = count_boundary_loops(faces, n_vertices)
    return int(round((2 * c - euler_characteristic(faces, n_vertices) - b) / 2))


def mesh_measures(vertices: np.ndarray, faces: np.ndarray) -> dict:
    """Dictionary of the mesh's measures, all plain Python numbers.

    Keys: ``area``, ``volume`` (None unless closed), ``total_mean_curvature``,
    ``euler_characteristic``, ``genus``, ``boundary_loops``, ``components``,
    ``vertices``, ``faces``, ``mean_edge_length``.
    """
    vertices = np.asarray(vertices, float)
    n = len(vertices)
    b = count_boundary_loops(faces, n)
    return {
        "area": surface_area(vertices, faces),
        "volume": enclosed_volume(vertices, faces) if b == 0 else None,
        "total_mean_curvature": total_mean_curvature(vertices, faces),
        "euler_characteristic": euler_characteristic(faces, n),
        "genus": genus(faces, n),
        "boundary_loops": b,
        "components": count_components(faces, n),
        "vertices": int(_used_vertices(faces, n).sum()),
        "faces": int(len(faces)),
        "mean_edge_length": geo.mean_edge_length(vertices, faces),
    }
