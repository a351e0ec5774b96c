"""Laplacians assembled from ``d`` and the diagonal Hodge stars (ch. 7 §5.6, ch. 9 App. B, ch. 11).

Sign convention: every Laplacian here is positive semidefinite where it can be
(``L = dᵀ⋆d``), i.e. ``L = −cotmatrix`` of libigl on surfaces.

Which of ch. 11's properties hold (● always, ○ not in general):

======================  ====  ====  =========================  ====  =========================
operator                SYM   LOC   LIN                        POS   PSD
======================  ====  ====  =========================  ====  =========================
cotan, surface          ●     ●     ● (planar interior verts)  ○     ● (nullity = components)
``d0ᵀ⋆1d0``, tets       ●     ●     ● (interior vertices)      ○     ○ (● if all ⋆1 ≥ 0)
1-form ``L`` (ch. 9)    ●     ●*    ●† (interior edges)        n/a   ○ (● if ⋆0, ⋆2 > 0)
======================  ====  ====  =========================  ====  =========================

* Surface cotan ``d0ᵀ⋆1d0`` (:func:`cotan_laplacian`) is the P1 finite-element
  stiffness matrix, so it is PSD for every mesh even though obtuse angles give
  negative weights (POS fails on non-Delaunay edges). Its null space is the
  piecewise-constant functions (one per component).
* On tet meshes ``d0ᵀ⋆1d0`` with circumcentric (Voronoi) duals is the
  *orthogonal-dual* Laplacian of ch. 11 §3.1 in 3D. It is not libigl's FEM
  ``cotmatrix`` (the FEM weight of a BCC axis edge is 0, the Voronoi one is
  ``h/8``), and with negative ``⋆1`` it can be indefinite; on well-centred
  meshes every ``⋆1 > 0`` so SYM+LOC+LIN+POS+PSD all hold (regular
  triangulations, ch. 11 §3.2).
* ``*`` LOC for 1-forms: ``L[e, e'] ≠ 0`` only for edges sharing a triangle or a vertex.
* ``†`` LIN for 1-forms: the circulations ``u·(x_b − x_a)`` of a constant field
  ``u`` on a flat (planar or 3D) mesh are annihilated on every edge whose two
  end points are interior (closed dual cells, ``Σ ⋆e = 0``).
* POS is a property of vertex weights; for 1-forms the sign of an
  off-diagonal entry depends on the arbitrary edge orientations.
* The 1-form operator is ``d1ᵀ⋆2d1 + B ⋆0⁻¹ Bᵀ`` with ``B = ⋆1 d0``: it is PSD
  when ``⋆0 > 0`` and ``⋆2 > 0`` whatever the signs of ``⋆1`` (tested), with
  the harmonic 1-forms (dimension ``b1``) as null space when moreover
  ``⋆1 > 0``. Negative ``⋆0`` entries (vertices surrounded by obtuse
  triangles) make it indefinite (tested), and negative cotan weights make
  the ``⋆1`` "inner product" indefinite, so its small eigenvectors are not a
  reliable harmonic basis: harmonic bases come from homology generators
  (:mod:`solvers.dec.decomposition`).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .complex import SimplicialComplex
from .hodge import HodgeStars, vertex_areas

__all__ = [
    "cotan_laplacian",
    "edge_weight_laplacian",
    "mass_matrix",
    "one_form_laplacian",
    "curl_matrix",
    "laplacian_properties",
    "PROPERTIES",
]

PROPERTIES = {
    "cotan_surface": {"SYM": True, "LOC": True, "LIN": True, "POS": False, "PSD": True},
    "dec_tets": {"SYM": True, "LOC": True, "LIN": True, "POS": False, "PSD": False},
    "one_form": {"SYM": True, "LOC": True, "LIN": True, "POS": None, "PSD": False},
}
"""ch. 11 properties guaranteed on *every* mesh (see module docstring for the conditions)."""


def _stars(cx: SimplicialComplex, stars) -> HodgeStars:
    if stars is None:
        return cx.hodge("circumcentric")
    if isinstance(stars, str):
        return cx.hodge(stars)
    return stars


def cotan_laplacian(cx: SimplicialComplex, stars=None) -> sp.csr_matrix:
    """0-form Laplacian ``L = d0ᵀ ⋆1 d0`` ``(V, V)`` (ch. 7 §5.6 exercise; ch. 11 eq. (1)).

    ``(L u)_i = Σ_j w_ij (u_i − u_j)`` with ``w_ij = (⋆1)_ij``; on surfaces with
    circumcentric stars ``w = (cot α + cot β)/2`` and ``L`` equals
    :func:`solvers.geometry.cotan_laplacian` and ``−igl.cotmatrix`` (tested);
    assembled directly from the edge weights (same matrix as the product). ``stars``: a :class:`HodgeStars`, a kind
    string, or None (circumcentric). Units: length^(n−2).
    """
    s = _stars(cx, stars)
    return edge_weight_laplacian(cx.edges, s.star(1), cx.n_vertices)


def edge_weight_laplacian(edges: np.ndarray, weights: np.ndarray, n_vertices: int) -> sp.csr_matrix:
    """``d0ᵀ diag(w) d0`` ``(V, V)`` assembled directly: ``L_ij = −w_ij``, ``L_ii = Σ_j w_ij``."""
    i, j = edges[:, 0], edges[:, 1]
    w = np.asarray(weights, dtype=float)
    rows = np.concatenate([i, j, i, j])
    cols = np.concatenate([j, i, i, j])
    vals = np.concatenate([-w, -w, w, w])
    return sp.csr_matrix((vals, (rows, cols)), shape=(n_vertices, n_vertices))


def mass_matrix(cx: SimplicialComplex, kind: str = "mixed") -> sp.dia_matrix:
    """Diagonal vertex mass matrix ``(V, V)``.

    ``kind``: ``"mixed"`` (surfaces: mixed Voronoi areas, the curvature mass
    matrix, ``= igl.massmatrix(..., VORONOI)``), ``"circumcentric"`` (the
    signed ``⋆0``; negative entries possible on obtuse meshes) or
    ``"barycentric"`` (``|τ|/(n+1)`` per incident top simplex). Tets: default
    to ``"circumcentric"`` if ``"mixed"`` is asked.
    """
    if cx.dim == 3 and kind == "mixed":
        kind = "circumcentric"
    return sp.diags(vertex_areas(cx, kind))


def one_form_laplacian(cx: SimplicialComplex, stars=None) -> sp.csr_matrix:
    """The operator of ch. 9 App. B eq. (8) on primal 1-forms, ``(E, E)``.

    ``L = d1ᵀ ⋆2 d1 + ⋆1 d0 ⋆0⁻¹ d0ᵀ ⋆1``. With ``Ω = d1ᵀ ⋆2 U`` the vorticity
    on dual faces of edges (3D) and ``U = d1 Φ`` the face fluxes, the fluid
    solves ``L Φ = Ω`` (ch. 9 §4.1); on well-centred meshes ``L`` is SPD up
    to the harmonic 1-forms. On surfaces the same formula with the surface
    stars (``⋆2 = 1/area``) acts on edge 1-forms with ``U = d1Φ`` on faces.
    Natural (free) boundary conditions; impose zero boundary flux by
    restricting rows and columns to interior edges (``~cx.is_boundary(1)``).
    Requires ``⋆0`` invertible.
    """
    s = _stars(cx, stars)
    d0, d1 = cx.d(0), cx.d(1)
    s1 = sp.diags(s.star(1))
    a = d1.T @ sp.diags(s.star(2)) @ d1
    b = s1 @ d0 @ sp.diags(s.inverse(0)) @ d0.T @ s1
    return (a + b).tocsr()


def curl_matrix(cx: SimplicialComplex, stars=None) -> sp.csr_matrix:
    """ch. 9 §3.3's curl ``C = dᵀ ⋆``: fluxes to vorticities.

    Tets: ``C = d1ᵀ ⋆2`` ``(E, F)``, face fluxes → vorticity on the dual faces
    of edges (boundary edges' dual faces are truncated: add the boundary
    circulation with :meth:`SimplicialComplex.dual_d_with_boundary`).
    Surfaces: ``C = d0ᵀ ⋆1`` ``(V, E)``, edge fluxes → vorticity on dual cells
    of vertices (ch. 9's 2D setting, up to the sign of the rotation).
    """
    s = _stars(cx, stars)
    if cx.dim == 3:
        return (cx.d(1).T @ sp.diags(s.star(2))).tocsr()
    return (cx.d(0).T @ sp.diags(s.star(1))).tocsr()


def laplacian_properties(cx: SimplicialComplex, L, *, tol: float = 1e-10, planar_positions=None,
                         dense_limit: int = 3000) -> dict:
    """Measure ch. 11's properties of a 0-form Laplacian ``L`` ``(V, V)`` on a complex.

    Returns a dict with

    * ``SYM``: ``max|L − Lᵀ| <= tol·max|L|``;
    * ``NULL``: rows sum to zero;
    * ``LOC``: nonzeros only on the diagonal and on mesh edges;
    * ``POS``: every off-diagonal weight ``−L_ij >= 0`` (and the count of negative ones);
    * ``LIN``: ``max |(L x)_i|`` over interior vertices for ``planar_positions``
      ``(V, 2|3)`` (or the complex's positions for tets); True when ``<= tol·scale``;
    * ``PSD`` and ``nullity``: from the dense spectrum when ``V <= dense_limit``
      (None otherwise); nullity counts eigenvalues ``<= tol·max``.
    """
    L = sp.csr_matrix(L)
    scale = abs(L).max() if L.nnz else 1.0
    out = {}
    out["SYM"] = bool(abs(L - L.T).max() <= tol * scale) if L.nnz else True
    out["NULL"] = bool(np.abs(np.asarray(L.sum(axis=1)).ravel()).max() <= tol * scale)
    coo = sp.triu(L, k=1).tocoo()
    n = cx.n_vertices
    edge_key = cx.edges[:, 0].astype(np.int64) * n + cx.edges[:, 1]
    nz_key = np.minimum(coo.row, coo.col).astype(np.int64) * n + np.maximum(coo.row, coo.col)
    nonzero = np.abs(coo.data) > tol * scale
    out["LOC"] = bool(np.all(np.isin(nz_key[nonzero], edge_key)))
    w = -coo.data
    out["negative_weights"] = int(np.count_nonzero(w < -tol * scale))
    out["POS"] = out["negative_weights"] == 0
    x = planar_positions
    if x is None and cx.dim == 3:
        x = cx.vertices
    if x is not None:
        interior = ~cx.is_boundary(0)
        r = L @ np.asarray(x, dtype=float)
        res = float(np.abs(r[interior]).max()) if interior.any() else 0.0
        out["LIN_residual"] = res
        out["LIN"] = bool(res <= 1e-8 * scale * (np.abs(x).max() + 1.0))
    if n <= dense_limit:
        ev = np.linalg.eigvalsh(L.toarray())
        top = max(abs(ev).max(), 1e-300)
        out["min_eigenvalue"] = float(ev.min())
        out["PSD"] = bool(ev.min() >= -tol * top)
        out["nullity"] = int(np.count_nonzero(np.abs(ev) <= 1e-9 * top))
    else:
        out["PSD"] = None
        out["nullity"] = None
    return out
