"""Discrete curvature of triangle meshes (course notes ch. 3; ch. 2 §5 for Steiner).

Conventions used throughout the project:

* ``H`` is the **mean** of the principal curvatures, ``H = (κ1 + κ2) / 2``:
  a unit sphere with outward normals has ``H = +1`` and ``∫H² dA = 4π``.
* Outward means the side the face winding's right-hand normal points to.
* The cotan Laplacian ``L`` is positive semidefinite (``L = −igl.cotmatrix``),
  so ``(L x)_i = ∇_i Area ≈ 2 H_i A_i n_i`` (the smooth mean-curvature
  vector ``H ν`` of ch. 3 is ``−∇Area``: it points to the concave side).
* Pointwise quantities are integrated quantities divided by the mixed Voronoi
  area ``A_i`` (Meyer et al. 2003), which tiles the surface exactly; the
  normalisation ``Area(star)/3`` has an O(1) error that never shrinks under
  refinement and is not used for pointwise values.

Inputs: vertices ``(n, 3)`` float64, faces ``(m, 3)`` int. Vertices used by no
face (loose) get zero area and zero curvature.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import geometry as geo
from .mesh_checks import edge_face_incidence, validate_triangle_mesh

__all__ = [
    "boundary_vertex_mask",
    "angle_defects",
    "gaussian_curvature",
    "mean_curvature_normal",
    "mean_curvature",
    "dihedral_angles",
    "edge_mean_curvature",
    "vector_area",
    "vertex_h",
    "willmore_energy",
    "CurvatureResult",
    "analyze_mesh",
]


def boundary_vertex_mask(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """``(n,)`` bool, True for vertices on a boundary edge (an edge in one face)."""
    edges, _, counts = edge_face_incidence(faces)
    mask = np.zeros(n_vertices, bool)
    mask[edges[counts == 1].ravel()] = True
    return mask


def angle_defects(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Integrated Gaussian curvature per vertex ``(n,)`` in radians (ch. 3 §2.1).

    Interior vertices: the angle defect ``2π − Σθ``. Boundary vertices: the
    geodesic-curvature (turning) term ``π − Σθ``, so that on every mesh
    ``Σ_i out_i = 2π χ`` exactly (discrete Gauss–Bonnet). Loose vertices: 0.
    """
    n = len(vertices)
    angle_sum = geo.scatter_to_vertices(faces, geo.corner_angles(vertices, faces), n)
    used = np.bincount(np.asarray(faces).ravel(), minlength=n) > 0
    full = np.where(boundary_vertex_mask(faces, n), np.pi, 2 * np.pi)
    return np.where(used, full - angle_sum, 0.0)


def _pointwise(integrated: np.ndarray, areas: np.ndarray) -> np.ndarray:
    return np.divide(integrated, areas, out=np.zeros_like(integrated, dtype=float), where=areas > 0)


def gaussian_curvature(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Pointwise Gaussian curvature ``K_i = angle_defect_i / A_i`` ``(n,)``, in 1/length².

    ``A_i`` is the mixed Voronoi area, so ``Σ K_i A_i = 2πχ``. Boundary
    vertices hold the boundary term ``(π − Σθ)/A_i``.
    """
    return _pointwise(angle_defects(vertices, faces), geo.mixed_voronoi_areas(vertices, faces))


def mean_curvature_normal(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Integrated mean-curvature normal ``(L x)_i = ∇_i Area`` ``(n, 3)`` (ch. 3 §2.3).

    Equal to ``½ Σ_j (cot α_ij + cot β_ij)(x_i − x_j)``, the course's ``H_p``
    up to sign (the course's points to the concave side); on a smooth surface
    it approaches ``2 H A_i n`` with ``n`` the outward normal. Units: length.
    """
    return geo.cotan_laplacian(vertices, faces) @ np.asarray(vertices, float)


def mean_curvature(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Pointwise mean curvature ``H_i = (L x)_i · n_i / (2 A_i)`` ``(n,)``, in 1/length.

    ``H`` is the mean of the principal curvatures, positive where the surface
    bends away from its (winding) normal, e.g. ``+1/r`` on a sphere of radius
    ``r`` with outward normals. ``n_i`` is the area-weighted vertex normal; the
    projection removes the tangential part of ``L x`` that irregular sampling
    and boundaries produce. ``A_i`` is the mixed Voronoi area.
    """
    hn = mean_curvature_normal(vertices, faces)
    normals = geo.vertex_normals(vertices, faces)
    return _pointwise(np.einsum("ij,ij->i", hn, normals), 2.0 * geo.mixed_voronoi_areas(vertices, faces))


def dihedral_angles(vertices: np.ndarray, faces: np.ndarray):
    """Signed exterior dihedral angle per undirected edge.

    Returns ``(edges (e, 2), theta (e,))``. ``theta`` is the angle between the
    two face normals, in ``(−π, π]``, positive on convex edges (the surface
    turns away from its normal), negative on concave ones, 0 on boundary and
    non-manifold edges. Computed with ``atan2`` for accuracy near 0 and π.
    """
    vertices = np.asarray(vertices, float)
    edges, he_edge, counts = edge_face_incidence(faces)
    normals = geo.face_normals(vertices, faces)
    theta = np.zeros(len(edges))
    manifold = counts[he_edge] == 2
    order = np.argsort(he_edge[manifold], kind="stable")
    he = np.flatnonzero(manifold)[order]
    a, b = he[0::2], he[1::2]
    fa, fb = a // 3, b // 3
    # Direction of half-edge a (from corner k+1 to k+2 of face fa).
    ka = a % 3
    tail = faces[fa, (ka + 1) % 3]
    head = faces[fa, (ka + 2) % 3]
    e_vec = vertices[head] - vertices[tail]
    e_unit = e_vec / np.linalg.norm(e_vec, axis=1, keepdims=True)
    na, nb = normals[fa], normals[fb]
    sin = np.einsum("ij,ij->i", np.cross(na, nb), e_unit)
    cos = np.einsum("ij,ij->i", na, nb)
    theta[he_edge[a]] = np.arctan2(sin, cos)
    return edges, theta


def edge_mean_curvature(vertices: np.ndarray, faces: np.ndarray):
    """Integrated scalar mean curvature per edge ``|e| θ_e`` (ch. 3 §2.4).

    Returns ``(edges, values)``. With ``H`` the mean of the principal
    curvatures, ``∫H dA = ½ Σ_e |e| θ_e`` (Steiner's formula, ch. 2 §5): a cube
    of side ``a`` gives ``3πa``.
    """
    edges, theta = dihedral_angles(vertices, faces)
    return edges, geo.edge_lengths(np.asarray(vertices, float), edges) * theta


def vector_area(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Vertex vector area ``A_p = ⅓ ∫_Star(p) ν dA`` ``(n, 3)`` (ch. 3 §2.2).

    On a closed star this is ``∇_p Vol``; it is origin-independent on every
    star. Units: length².
    """
    fn = geo.face_normals(vertices, faces, unit=False) / 6.0  # area × normal / 3
    n = len(vertices)
    return np.stack([geo.scatter_to_vertices(faces, np.repeat(fn[:, [d]], 3, axis=1), n) for d in range(3)], axis=1)


def vertex_h(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """The course's ``h_p = |H_p| / |A_p| = |∇_p Area| / |∇_p Vol|`` ``(n,)`` (ch. 3 §2.5).

    Note the course's ``H_p`` integrates the *vector* mean curvature with
    ``H = κ1 + κ2``, so ``h_p`` approximates ``|κ1 + κ2| = 2|H|`` in this
    project's convention (``h = 2`` on a unit sphere). Unsigned.
    """
    hn = np.linalg.norm(mean_curvature_normal(vertices, faces), axis=1)
    va = np.linalg.norm(vector_area(vertices, faces), axis=1)
    return _pointwise(hn, va)


def willmore_energy(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Willmore energy ``W = ∫ H² dA`` (dimensionless, scale invariant), ch. 3 §2.5.

    Discretised as the course suggests, ``Σ_p (h_p / 2)² Area(Star p) / 3``,
    where the factor ½ converts the course's ``h_p ≈ κ1 + κ2`` to the mean
    curvature ``H``. Read literally (without the ½) the course's sum gives
    ``16π`` on a round sphere; with it a round sphere gives ``4π`` (→ exactly
    in the limit of refinement) and any closed surface ``W ≥ 4π``.
    """
    h = vertex_h(vertices, faces)
    star_third = geo.barycentric_areas(vertices, faces)
    return float(np.sum((0.5 * h) ** 2 * star_third))


@dataclass
class CurvatureResult:
    """Everything :func:`analyze_mesh` computes. Per-vertex arrays are ``(n,)``."""

    vertex_area: np.ndarray
    gaussian_curvature: np.ndarray
    mean_curvature: np.ndarray
    angle_defect: np.ndarray
    measures: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)


def analyze_mesh(vertices: np.ndarray, faces: np.ndarray) -> CurvatureResult:
    """Validate a triangle mesh and compute its curvatures and measures.

    The single entry point of the curvature-analysis operator. Raises
    :class:`solvers.mesh_checks.MeshError` (with a user-facing message) for
    NaNs, zero-area faces, non-manifold edges/vertices or inconsistent winding;
    loose vertices only produce a warning and zero values.

    Returns a :class:`CurvatureResult` with ``vertex_area`` (mixed Voronoi
    ``A_i``), ``gaussian_curvature`` (``K_i``, so ``Σ K_i A_i = 2πχ``),
    ``mean_curvature`` (``H_i``), ``angle_defect`` and the measures of
    :func:`solvers.measures.mesh_measures` plus ``willmore_energy``.
    """
    from .measures import mesh_measures

    vertices = np.asarray(vertices, dtype=float)
    faces = np.asarray(faces, dtype=np.int64)
    report = validate_triangle_mesh(vertices, faces)
    areas = geo.mixed_voronoi_areas(vertices, faces)
    defect = angle_defects(vertices, faces)
    result = CurvatureResult(
        vertex_area=areas,
        gaussian_curvature=_pointwise(defect, areas),
        mean_curvature=mean_curvature(vertices, faces),
        angle_defect=defect,
        warnings=list(report.warnings),
    )
    result.measures = mesh_measures(vertices, faces)
    result.measures["total_gaussian_curvature"] = float(defect.sum())
    result.measures["willmore_energy"] = willmore_energy(vertices, faces)
    return result
