"""Diagonal Hodge stars from signed circumcentric (or barycentric) dual volumes.

Course notes ch. 7 §5.4 (diagonal star ``(⋆k)_ii = |⋆σ_i| / |σ_i|``, eq. (8)),
ch. 8 §6.2.1 (dual volumes built up dimension by dimension from circumcentres)
and ch. 9 §3.2.

Signed duals
------------
ch. 8 §6.2.1 sums pyramids ``b·h/j`` (``j`` the dimension of the dual cell:
1 for dual edges, 2 for dual polygons, 3 for dual polyhedra — the notes'
pseudocode prints ``1/3`` for dual edges; the factor is ``1/j``) whose height
is the unsigned distance ``‖C(σ) − C(τ)‖`` between the circumcentre of a
simplex ``σ`` and that of a coface ``τ``. Here every height carries the sign of
the side of ``σ`` (within the affine hull of ``τ``) on which ``C(τ)`` lies:
positive when it is on the same side as ``τ`` itself. Hence

* on a well-centred mesh (every simplex contains its circumcentre) every dual
  volume is positive;
* a non-Delaunay configuration shows up as a negative (or zero) dual volume,
  and the stars reproduce the cotan formula exactly (surfaces:
  ``⋆1 = (cot α + cot β)/2``; tets: ``d0ᵀ⋆1 d0`` is the P1 stiffness matrix).

Dual cells of boundary simplices are truncated by the boundary; the
recursion handles that without special cases (a boundary triangle of a tet
mesh has a half dual edge, etc.). All dual volumes obey the diamond identity
``Σ_σ |σ|·|⋆σ| · k!(n−k)!/n! = |M|`` (tested).

Barycentric fallback
--------------------
Dual cells through barycentres (ch. 8 §6.2.1 footnote): ``⋆0`` gets
``|τ|/(n+1)`` from every top simplex; dual edges / polygons are measured as
the unsigned lengths / areas of their piecewise-flat pieces. Always positive,
but the resulting Laplacian is not the cotan one (loses LIN, ch. 11).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from ..geometry import (
    barycentric_areas,
    corner_cotangents,
    face_areas,
    mixed_voronoi_areas,
)
from .complex import SimplicialComplex, _kahan_areas, _TET_EDGES, signed_tet_volumes

__all__ = [
    "HodgeStars",
    "hodge_stars",
    "circumcenters",
    "primal_volumes",
    "circumcentric_dual_volumes",
    "barycentric_dual_volumes",
    "surface_corner_metric",
    "vertex_areas",
]


# ----------------------------------------------------------------------------
# geometry of single simplices
# ----------------------------------------------------------------------------


def circumcenters(points: np.ndarray) -> np.ndarray:
    """Circumcentres ``(m, 3)`` of simplices given by corner positions ``(m, k+1, 3)``, ``k = 1, 2, 3``.

    Edge: midpoint. Triangle: centre of the circle through the corners, in
    their plane. Tet: centre of the sphere through the corners.
    """
    p = np.asarray(points, dtype=float)
    k = p.shape[1] - 1
    a = p[:, 0]
    if k == 1:
        return 0.5 * (p[:, 0] + p[:, 1])
    if k == 2:
        u, v = p[:, 1] - a, p[:, 2] - a
        w = np.cross(u, v)
        num = np.cross(np.einsum("ij,ij->i", u, u)[:, None] * v - np.einsum("ij,ij->i", v, v)[:, None] * u, w)
        return a + num / (2.0 * np.einsum("ij,ij->i", w, w))[:, None]
    if k == 3:
        u, v, w = p[:, 1] - a, p[:, 2] - a, p[:, 3] - a
        uu = np.einsum("ij,ij->i", u, u)[:, None]
        vv = np.einsum("ij,ij->i", v, v)[:, None]
        ww = np.einsum("ij,ij->i", w, w)[:, None]
        num = uu * np.cross(v, w) + vv * np.cross(w, u) + ww * np.cross(u, v)
        den = 2.0 * np.einsum("ij,ij->i", u, np.cross(v, w))[:, None]
        return a + num / den
    raise ValueError("circumcenters: simplices of dimension 1, 2 or 3")


def surface_corner_metric(cx: SimplicialComplex):
    """Per-corner metric of a surface: ``(lengths (F,3), cotangents (F,3), areas (F,))``.

    ``lengths[f, k]`` is the edge opposite input corner ``k``, ``cotangents[f, k]``
    the cotangent of the angle at corner ``k``. Embedded surfaces use
    :func:`solvers.geometry.corner_cotangents` / :func:`~solvers.geometry.face_areas`;
    intrinsic ones use ``cot θ_k = (l_i² + l_j² − l_k²) / (4A)`` with Kahan's Heron area.
    """
    l = cx.face_lengths
    if cx.vertices is not None:
        return l, corner_cotangents(cx.vertices, cx.faces), face_areas(cx.vertices, cx.faces)
    area = _kahan_areas(l)
    sq = l * l
    cot = (sq[:, [1, 2, 0]] + sq[:, [2, 0, 1]] - sq) / (4.0 * area[:, None])
    return l, cot, area


def primal_volumes(cx: SimplicialComplex) -> list:
    """``[1 (V,), lengths (E,), areas (F,) (, volumes (T,))]`` — unsigned primal volumes."""
    out = [np.ones(cx.n_vertices), cx.edge_lengths]
    if cx.dim == 2:
        area = np.empty(cx.n_triangles)
        area[:] = surface_corner_metric(cx)[2]
        out.append(area)
    else:
        out.append(face_areas(cx.vertices, cx.triangles))
        out.append(np.abs(signed_tet_volumes(cx.vertices, cx.tets)))
    return out


# ----------------------------------------------------------------------------
# dual volumes
# ----------------------------------------------------------------------------


def circumcentric_dual_volumes(cx: SimplicialComplex) -> list:
    """Signed circumcentric dual volumes ``[|⋆v| (V,), |⋆e| (E,), |⋆f| (F,) (, 1 (T,))]``.

    ch. 8 §6.2.1 with signed heights (module docstring). Surfaces: ``|⋆f| = 1``,
    ``|⋆e| = Σ_f (l_e/2) cot θ_f`` (θ the angle opposite ``e``), ``|⋆v| = Σ_e
    (l_e/4)|⋆e|``. Tets: ``|⋆f| = Σ_t h(f,t)``, ``|⋆e| = Σ_f h(e,f)|⋆f|/2``,
    ``|⋆v| = Σ_e (l_e/2)|⋆e|/3``, with ``h(e,f) = (l_e/2) cot θ`` and
    ``h(f,t)`` the signed distance from ``C(f)`` to ``C(t)``, positive towards
    the opposite vertex of ``t``. Units: length^(n−k).
    """
    nv = cx.n_vertices
    e = cx.edges
    le = cx.edge_lengths
    if cx.dim == 2:
        l, cot, _ = surface_corner_metric(cx)
        fe = cx.face_edge
        dual_e = np.bincount(fe.ravel(), weights=(0.5 * l * cot).ravel(), minlength=cx.n_edges)
        piece = 0.25 * le * dual_e
        dual_v = np.bincount(e[:, 0], piece, nv) + np.bincount(e[:, 1], piece, nv)
        return [dual_v, dual_e, np.ones(cx.n_triangles)]
    X = cx.vertices
    tets, tris = cx.tets, cx.triangles
    fi3 = cx.face_index(3)  # (T, 4) triangle opposite sorted vertex j
    fi2 = cx.face_index(2)  # (F, 3) edge opposite sorted vertex j
    c_t = circumcenters(X[tets])
    c_f = circumcenters(X[tris])
    pt = X[tris]
    normal = np.cross(pt[:, 1] - pt[:, 0], pt[:, 2] - pt[:, 0])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    n_tf = normal[fi3]  # (T, 4, 3)
    opp = X[tets]  # opposite vertex of face j is vertex j
    side = np.sign(np.einsum("tjd,tjd->tj", n_tf, opp - pt[fi3][:, :, 0]))
    h_ft = side * np.einsum("tjd,tjd->tj", n_tf, c_t[:, None, :] - c_f[fi3])
    dual_f = np.bincount(fi3.ravel(), weights=h_ft.ravel(), minlength=len(tris))
    cot = corner_cotangents(X, tris)  # angle at sorted corner j, opposite edge fi2[:, j]
    le_f = le[fi2]
    h_ef = 0.5 * le_f * cot
    dual_e = np.bincount(fi2.ravel(), weights=(0.5 * h_ef * dual_f[:, None]).ravel(), minlength=cx.n_edges)
    piece = (0.5 * le) * dual_e / 3.0
    dual_v = np.bincount(e[:, 0], piece, nv) + np.bincount(e[:, 1], piece, nv)
    return [dual_v, dual_e, dual_f, np.ones(len(tets))]


def barycentric_dual_volumes(cx: SimplicialComplex) -> list:
    """Barycentric dual volumes (always ≥ 0), same layout as :func:`circumcentric_dual_volumes`.

    Surfaces: ``|⋆v| = Σ A/3``, ``|⋆e| = Σ_f dist(centroid f, midpoint e)``.
    Tets: ``|⋆v| = Σ vol/4``, ``|⋆f| = Σ_t ‖b_t − b_f‖``, ``|⋆e|`` the total
    area of the triangles ``(b_e, b_f, b_t)`` over flags ``e ⊂ f ⊂ t``.
    """
    nv = cx.n_vertices
    if cx.dim == 2:
        l, _, area = surface_corner_metric(cx)
        sq = l * l
        median = 0.5 * np.sqrt(np.maximum(2 * sq[:, [1, 2, 0]] + 2 * sq[:, [2, 0, 1]] - sq, 0.0))
        dual_e = np.bincount(cx.face_edge.ravel(), weights=(median / 3.0).ravel(), minlength=cx.n_edges)
        if cx.vertices is not None:
            dual_v = barycentric_areas(cx.vertices, cx.faces)
        else:
            dual_v = np.bincount(cx.faces.ravel(), weights=np.repeat(area / 3.0, 3), minlength=nv)
        return [dual_v, dual_e, np.ones(cx.n_triangles)]
    X = cx.vertices
    tets, tris = cx.tets, cx.triangles
    fi3 = cx.face_index(3)
    b_t = X[tets].mean(axis=1)
    b_f = X[tris].mean(axis=1)
    b_e = 0.5 * (X[cx.edges[:, 0]] + X[cx.edges[:, 1]])
    dual_f = np.bincount(fi3.ravel(), weights=np.linalg.norm(b_t[:, None] - b_f[fi3], axis=2).ravel(),
                         minlength=len(tris))
    te = cx.tet_edges  # (T, 6)
    # the two faces of a tet containing local edge (i, j) are those opposite the other two vertices
    others = np.array([[k for k in range(4) if k not in p] for p in _TET_EDGES])  # (6, 2)
    fl = fi3[:, others]  # (T, 6, 2) triangle ids
    be = b_e[te][:, :, None, :]
    bf = b_f[fl]
    bt = b_t[:, None, None, :]
    area = 0.5 * np.linalg.norm(np.cross(bf - be, bt - be), axis=3)  # (T, 6, 2)
    dual_e = np.bincount(np.repeat(te, 2, axis=1).ravel(), weights=area.ravel(), minlength=cx.n_edges)
    vol = np.abs(signed_tet_volumes(X, tets))
    dual_v = np.bincount(tets.ravel(), weights=np.repeat(vol / 4.0, 4), minlength=nv)
    return [dual_v, dual_e, dual_f, np.ones(len(tets))]


def vertex_areas(cx: SimplicialComplex, kind: str = "mixed") -> np.ndarray:
    """Vertex masses ``(V,)``: ``"mixed"`` Voronoi (surfaces; the curvature mass matrix of ch. 3),
    ``"circumcentric"`` (signed ⋆0) or ``"barycentric"``.

    For embedded surfaces ``"mixed"`` is :func:`solvers.geometry.mixed_voronoi_areas`;
    intrinsic surfaces use the same rule from edge lengths. Tets: ``"mixed"`` is not
    defined (``ValueError``).
    """
    if kind in ("circumcentric", "barycentric"):
        return cx.hodge(kind).dual_volumes[0]
    if kind != "mixed":
        raise ValueError("kind must be 'mixed', 'circumcentric' or 'barycentric'")
    if cx.dim != 2:
        raise ValueError("mixed Voronoi areas exist for surfaces only")
    if cx.vertices is not None:
        return mixed_voronoi_areas(cx.vertices, cx.faces)
    l, cot, area = surface_corner_metric(cx)
    sq = l * l
    voronoi = (sq[:, [1, 2, 0]] * cot[:, [1, 2, 0]] + sq[:, [2, 0, 1]] * cot[:, [2, 0, 1]]) / 8.0
    obtuse = cot < 0
    any_obtuse = obtuse.any(axis=1)
    part = np.where(any_obtuse[:, None], np.where(obtuse, 0.5, 0.25) * area[:, None], voronoi)
    return np.bincount(cx.faces.ravel(), weights=part.ravel(), minlength=cx.n_vertices)


# ----------------------------------------------------------------------------
# the stars
# ----------------------------------------------------------------------------


@dataclass
class HodgeStars:
    """Diagonal Hodge stars ``⋆0 .. ⋆n`` of a complex and the volumes they come from.

    ``stars[k][i] = dual_volumes[k][i] / primal_volumes[k][i]`` maps a primal
    k-form (integrated values on k-simplices) to the dual (n−k)-form on their
    dual cells (ch. 7 §5.4, ch. 9 §3.2). The inverse maps dual to primal;
    ``⋆k⋆_{n−k} = (−1)^{k(n−k)}`` is implicit in the orientation of dual cells
    and not applied here (all stars are stored as positive-diagonal matrices
    on a well-centred mesh).
    """

    kind: str
    primal_volumes: list
    dual_volumes: list
    zero_tolerance: float = 1e-12
    stars: list = field(init=False)

    def __post_init__(self):
        with np.errstate(divide="ignore", invalid="ignore"):
            self.stars = [d / p for d, p in zip(self.dual_volumes, self.primal_volumes)]

    @property
    def dim(self) -> int:
        return len(self.stars) - 1

    def star(self, k: int) -> np.ndarray:
        """Diagonal of ``⋆k`` ``(n_k,)``."""
        return self.stars[k]

    def matrix(self, k: int) -> sp.dia_matrix:
        """``⋆k`` as a sparse diagonal matrix."""
        return sp.diags(self.stars[k])

    def _zero(self, values: np.ndarray) -> float:
        finite = np.abs(values[np.isfinite(values)])
        return self.zero_tolerance * (finite.max() if len(finite) else 0.0)

    def inverse(self, k: int) -> np.ndarray:
        """Diagonal of ``⋆k⁻¹``; ``ValueError`` when some entry is zero (``|⋆| <= zero_tolerance·max|⋆|``) or not finite."""
        s = self.stars[k]
        bad = np.flatnonzero(~np.isfinite(s) | (np.abs(s) <= self._zero(s)))
        if len(bad):
            raise ValueError(f"⋆{k} has {len(bad)} zero or non-finite entries (e.g. {bad[:8].tolist()}); "
                             "it is not invertible — use the barycentric stars")
        return 1.0 / s

    def inverse_matrix(self, k: int) -> sp.dia_matrix:
        """``⋆k⁻¹`` as a sparse diagonal matrix."""
        return sp.diags(self.inverse(k))

    @property
    def nonpositive_counts(self) -> list:
        """Number of dual volumes ``<= zero_tolerance · max`` (or NaN) per k, boundary-truncated cells included.

        Round-off zeros (e.g. the diagonals of right-triangle grids, whose
        dual edges have length ~1e-17) count as non-positive.
        """
        return [int(np.count_nonzero(~(d > self._zero(d)))) for d in self.dual_volumes]

    @property
    def n_nonpositive(self) -> int:
        return int(sum(self.nonpositive_counts))

    @property
    def min_dual_volume(self) -> float:
        """Smallest dual volume over every k (mixed units; its sign is what matters)."""
        return float(min(np.nanmin(d) if len(d) else np.inf for d in self.dual_volumes))


def hodge_stars(cx: SimplicialComplex, kind: str = "circumcentric") -> HodgeStars:
    """Hodge stars ``⋆0..⋆n`` of a surface or tet complex.

    ``kind="circumcentric"`` (signed, ch. 8 §6.2.1) or ``"barycentric"``.
    For embedded surfaces the per-corner cotangents come from
    :func:`solvers.geometry.corner_cotangents`, so ⋆1 equals
    :func:`solvers.geometry.cotan_weights` (tested) without its
    ``np.unique(axis=0)`` edge search. Prefer ``cx.hodge(kind)``, which caches.
    """
    prim = primal_volumes(cx)
    if kind == "circumcentric":
        dual = circumcentric_dual_volumes(cx)
    elif kind == "barycentric":
        dual = barycentric_dual_volumes(cx)
    else:
        raise ValueError("kind must be 'circumcentric' or 'barycentric'")
    return HodgeStars(kind, prim, dual)
