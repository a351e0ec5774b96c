"""Whitney interpolation of discrete forms inside simplices (ch. 7 §6) and per-simplex vectors (ch. 9 §4.4).

Whitney forms of a simplex with barycentric coordinates ``λ_i`` (ch. 7 §6.3):

* 0-form: ``Σ f_i λ_i`` (hat functions);
* 1-form on edge ``(i, j)``: ``φ_ij = λ_i ∇λ_j − λ_j ∇λ_i`` (vector proxy, ``∫_{ij} φ_ij·dl = 1``);
* 2-form on face ``(i, j, k)`` of a tet: ``φ_ijk = 2 (λ_i ∇λ_j×∇λ_k + λ_j ∇λ_k×∇λ_i + λ_k ∇λ_i×∇λ_j)``
  (vector proxy of a flux density, unit flux through ``ijk`` oriented by the right-hand rule);
* top forms: the value divided by the simplex's area / volume.

Local sub-simplices are listed in lexicographic order of *sorted* local
corners — for a triangle ``(0,1), (0,2), (1,2)``; for a tet
``(0,1), (0,2), (0,3), (1,2), (1,3), (2,3)`` and faces ``(0,1,2), (0,1,3),
(0,2,3), (1,2,3)`` — which is exactly the positive orientation of the
complex's lower simplices, so global cochains need no sign changes.

Per-simplex vectors (what backtracking needs, ch. 9 §4.4): the Whitney field
evaluated at the centroid — exact (constant) for fluxes with zero divergence
in the tet (Raviart–Thomas: ``u = −Σ_i F_i x_i / (3 vol)``) and for
circulations with zero curl in the triangle / tet.
"""

from __future__ import annotations

from itertools import combinations

import numpy as np

from .complex import SimplicialComplex

__all__ = [
    "LOCAL_EDGES",
    "LOCAL_FACES",
    "barycentric_gradients",
    "barycentric_coordinates",
    "whitney_0form",
    "whitney_1form",
    "whitney_2form",
    "simplex_corners",
    "local_cochain",
    "interpolate_form",
    "triangle_vectors_from_circulations",
    "triangle_vectors_from_fluxes",
    "tet_vectors_from_circulations",
    "tet_vectors_from_fluxes",
]

LOCAL_EDGES = {2: list(combinations(range(3), 2)), 3: list(combinations(range(4), 2))}
LOCAL_FACES = {3: list(combinations(range(4), 3))}


def barycentric_gradients(corners: np.ndarray) -> np.ndarray:
    """Gradients ``(m, k+1, 3)`` of the barycentric coordinates of simplices ``(m, k+1, 3)``.

    The gradients lie in the affine hull of each simplex (tangent for a
    triangle in 3D) and satisfy ``Σ_i ∇λ_i = 0``, ``∇λ_i · (p_j − p_0) = δ_ij − δ_i0``.
    Units: 1/length.
    """
    p = np.asarray(corners, dtype=float)
    E = np.swapaxes(p[:, 1:] - p[:, :1], 1, 2)  # (m, 3, k)
    gram = np.einsum("mdi,mdj->mij", E, E)
    g = np.linalg.solve(gram, np.swapaxes(E, 1, 2))  # (m, k, 3) rows ∇λ_1..k
    return np.concatenate([-g.sum(axis=1, keepdims=True), g], axis=1)


def barycentric_coordinates(points: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Barycentric coordinates ``(m, k+1)`` of ``points`` ``(m, 3)`` w.r.t. simplices ``(m, k+1, 3)``.

    Points off the affine hull are projected orthogonally onto it.
    """
    p = np.asarray(corners, dtype=float)
    g = barycentric_gradients(p)
    lam = np.einsum("mkd,md->mk", g, np.asarray(points, float) - p[:, 0])
    lam[:, 0] = 1.0 - lam[:, 1:].sum(axis=1)
    return lam


def whitney_0form(values: np.ndarray, bary: np.ndarray) -> np.ndarray:
    """Hat-function interpolation ``Σ f_i λ_i``: values ``(m, k+1)``, bary ``(m, k+1)`` → ``(m,)``."""
    return np.einsum("mk,mk->m", values, bary)


def whitney_1form(corners: np.ndarray, edge_values: np.ndarray, bary: np.ndarray) -> np.ndarray:
    """Vector proxy ``(m, 3)`` of the Whitney 1-form with integrals ``edge_values`` on local edges.

    ``corners`` ``(m, k+1, 3)`` (k = 2 or 3), ``edge_values`` ``(m, n_local_edges)``
    in :data:`LOCAL_EDGES` order (value = ∫ from local corner i to j, i < j),
    ``bary`` ``(m, k+1)`` the evaluation points. Units: value/length.
    """
    k = corners.shape[1] - 1
    g = barycentric_gradients(corners)
    out = np.zeros((len(corners), 3))
    for col, (i, j) in enumerate(LOCAL_EDGES[k]):
        phi = bary[:, [i]] * g[:, j] - bary[:, [j]] * g[:, i]
        out += edge_values[:, [col]] * phi
    return out


def whitney_2form(corners: np.ndarray, face_values: np.ndarray, bary: np.ndarray) -> np.ndarray:
    """Vector proxy ``(m, 3)`` (flux density) of the Whitney 2-form of tets.

    ``corners`` ``(m, 4, 3)``, ``face_values`` ``(m, 4)`` fluxes through the local
    faces (:data:`LOCAL_FACES` order, each oriented by the right-hand rule of
    its sorted corners), ``bary`` ``(m, 4)``. Units: value/length².
    """
    g = barycentric_gradients(corners)
    out = np.zeros((len(corners), 3))
    for col, (i, j, k) in enumerate(LOCAL_FACES[3]):
        phi = 2.0 * (bary[:, [i]] * np.cross(g[:, j], g[:, k])
                     + bary[:, [j]] * np.cross(g[:, k], g[:, i])
                     + bary[:, [k]] * np.cross(g[:, i], g[:, j]))
        out += face_values[:, [col]] * phi
    return out


# ----------------------------------------------------------------------------
# complex-level helpers
# ----------------------------------------------------------------------------


def simplex_corners(cx: SimplicialComplex) -> np.ndarray:
    """Corner positions ``(n_top, dim+1, 3)`` of the top simplices, corners in *sorted* vertex order.

    Embedded complexes: the vertex positions. Periodic tori: the unwrapped
    corners. Intrinsic surfaces: a local 2D layout per triangle (z = 0) from
    the edge lengths, laid out counter-clockwise in the face's winding, so
    that ``+z`` is the face normal in every local frame.
    """
    top = cx.simplices(cx.dim)
    if cx.vertices is not None:
        return cx.vertices[top]
    if cx.dim != 2:
        raise ValueError("complex without positions")
    order = np.argsort(cx.faces, axis=1, kind="stable")
    if getattr(cx, "corner_positions", None) is not None:
        return np.take_along_axis(cx.corner_positions, order[:, :, None], axis=1)
    l = np.take_along_axis(cx.face_lengths, order, axis=1)  # opposite sorted corner k
    a, b, c = l[:, 0], l[:, 1], l[:, 2]
    x = (b * b + c * c - a * a) / (2.0 * c)
    y = cx.orientation * np.sqrt(np.maximum(b * b - x * x, 0.0))
    out = np.zeros((len(top), 3, 3))
    out[:, 1, 0] = c
    out[:, 2, 0] = x
    out[:, 2, 1] = y
    return out


def _face_normals_winding(cx: SimplicialComplex, corners: np.ndarray) -> np.ndarray:
    n = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return n * cx.orientation[:, None]  # sorted corners: flip where sorted order is against the winding


def local_cochain(cx: SimplicialComplex, k: int, form: np.ndarray) -> np.ndarray:
    """Values of a global k-form on the local k-faces of every top simplex.

    ``k = 0``: ``(n_top, dim+1)``; ``k = 1``: ``(n_top, 3 | 6)`` in
    :data:`LOCAL_EDGES` order; ``k = 2`` on tets: ``(T, 4)`` in
    :data:`LOCAL_FACES` order. No signs: local sorted order = global orientation.
    """
    form = np.asarray(form)
    top = cx.simplices(cx.dim)
    if k == 0:
        return form[top]
    if k == 1:
        ids = cx.face_index(2)[:, [2, 1, 0]] if cx.dim == 2 else cx.tet_edges
        return form[ids]
    if k == 2 and cx.dim == 3:
        return form[cx.face_index(3)[:, [3, 2, 1, 0]]]
    raise ValueError("local_cochain: k = 0, 1 (or 2 on tets)")


def interpolate_form(cx: SimplicialComplex, k: int, form: np.ndarray, simplex: np.ndarray, bary: np.ndarray):
    """Whitney interpolant of a k-form at points given by top-simplex ids ``(m,)`` and barycentric coordinates.

    Returns ``(m,)`` for ``k = 0`` and for top forms (density), ``(m, 3)``
    vectors for 1-forms and (tets) 2-forms. Barycentric coordinates refer to
    the sorted corners (:func:`simplex_corners`).
    """
    simplex = np.asarray(simplex)
    bary = np.asarray(bary, dtype=float)
    corners = simplex_corners(cx)[simplex]
    if k == cx.dim:
        vol = _top_volumes(cx)[simplex]
        return np.asarray(form)[simplex] / vol  # top forms are oriented like their simplex
    vals = local_cochain(cx, k, form)[simplex]
    if k == 0:
        return whitney_0form(vals, bary)
    if k == 1:
        return whitney_1form(corners, vals, bary)
    return whitney_2form(corners, vals, bary)


def _top_volumes(cx):
    c = simplex_corners(cx)
    if cx.dim == 2:
        return 0.5 * np.linalg.norm(np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]), axis=1)
    return np.abs(np.einsum("ij,ij->i", c[:, 1] - c[:, 0], np.cross(c[:, 2] - c[:, 0], c[:, 3] - c[:, 0]))) / 6.0


def triangle_vectors_from_circulations(cx: SimplicialComplex, omega: np.ndarray) -> np.ndarray:
    """One tangent vector ``(F, 3)`` per triangle from edge circulations ``omega`` ``(E,)``.

    The Whitney 1-form at the centroid, ``(1/3) Σ_{i<j} ω_ij (∇λ_j − ∇λ_i)``:
    reproduces constant fields exactly (``ω_ij = u·(x_j − x_i)``). Frame:
    world coordinates for embedded surfaces and periodic tori, the per-face
    layout of :func:`simplex_corners` for intrinsic surfaces.
    """
    if cx.dim != 2:
        raise ValueError("surfaces only")
    corners = simplex_corners(cx)
    bary = np.full((len(corners), 3), 1.0 / 3.0)
    return whitney_1form(corners, local_cochain(cx, 1, omega), bary)


def triangle_vectors_from_fluxes(cx: SimplicialComplex, flux: np.ndarray) -> np.ndarray:
    """One tangent vector ``(F, 3)`` per triangle from normal fluxes across edges ``(E,)``.

    ``flux[e] = ∫_e u·(t × n) ds`` for the sorted edge direction ``t`` and the
    face normal ``n`` of the winding (i.e. positive to the right of ``t``). A
    flux across ``e`` is the circulation of ``n × u``, so ``u = −n × w`` with
    ``w`` from :func:`triangle_vectors_from_circulations`.
    """
    w = triangle_vectors_from_circulations(cx, flux)
    n = _face_normals_winding(cx, simplex_corners(cx))
    return -np.cross(n, w)


def tet_vectors_from_circulations(cx: SimplicialComplex, omega: np.ndarray) -> np.ndarray:
    """One vector ``(T, 3)`` per tet from edge circulations: Whitney 1-form at the centroid."""
    if cx.dim != 3:
        raise ValueError("tets only")
    corners = simplex_corners(cx)
    bary = np.full((len(corners), 4), 0.25)
    return whitney_1form(corners, local_cochain(cx, 1, omega), bary)


def tet_vectors_from_fluxes(cx: SimplicialComplex, flux: np.ndarray) -> np.ndarray:
    """One velocity ``(T, 3)`` per tet from face fluxes ``(F,)``: Whitney 2-form at the centroid.

    For a divergence-free tet (``d2 U = 0`` there) the Whitney field is
    constant, equal to ``−Σ_i F_i x_i / (3 vol)`` (``F_i`` the outward flux of
    the face opposite corner ``i``), and it is the unique vector whose fluxes
    are ``U`` — the per-dual-vertex velocity of ch. 9 §4.4.
    """
    if cx.dim != 3:
        raise ValueError("tets only")
    corners = simplex_corners(cx)
    bary = np.full((len(corners), 4), 0.25)
    return whitney_2form(corners, local_cochain(cx, 2, flux), bary)
