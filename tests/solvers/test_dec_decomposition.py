"""Hodge decomposition of 1-forms (ch. 7 §7), tree–cotree generators, harmonic fluxes of tet meshes."""

import numpy as np
import pytest
import scipy.sparse as sp
import trimesh

from solvers.dec import (
    SimplicialComplex,
    bcc_tets,
    cohomology_generators,
    flux_cohomology_generators,
    harmonic_basis,
    harmonic_dimension,
    harmonic_flux_basis,
    hodge_decomposition,
    homology_generators,
    periodic_triangle_grid,
    spanning_forest,
    torus_surface,
)
from solvers.dec.decomposition import _collapse  # noqa: E402


def star_cos(a, b, w):
    return (a @ (w * b)) / np.sqrt((a @ (w * a)) * (b @ (w * b)))


def genus2_surface():
    mask = np.ones((7, 4, 2), dtype=bool)
    mask[2, 1:3, :] = False
    mask[4, 1:3, :] = False
    cx = SimplicialComplex.from_tets(*bcc_tets((7, 4, 2), mask=mask))
    return cx.boundary_complex()[0]


def sphere_with_holes(n_holes):
    s = trimesh.creation.icosphere(3)
    v, f = s.vertices, s.faces
    dirs = np.array([[0, 0, 1], [0, 0, -1], [1, 0, 0]])[:n_holes]
    drop = np.zeros(len(f), dtype=bool)
    for d in dirs:
        drop |= ((v[f] @ d) > 0.92).any(axis=1)
    used, inv = np.unique(f[~drop], return_inverse=True)
    return SimplicialComplex.from_faces(inv.reshape(-1, 3), v[used])


SURFACES = {
    "periodic torus": lambda: SimplicialComplex.from_periodic(*periodic_triangle_grid(10, 8)),
    "embedded torus": lambda: SimplicialComplex.from_faces(*torus_surface()[::-1]),
    "genus 2": genus2_surface,
    "sphere with two holes": lambda: sphere_with_holes(2),
    "sphere with three holes": lambda: sphere_with_holes(3),
}
EXPECTED_DIM = {"periodic torus": 2, "embedded torus": 2, "genus 2": 4, "sphere with two holes": 1,
                "sphere with three holes": 2}


@pytest.mark.parametrize("name", list(SURFACES))
def test_harmonic_dimension_and_generators(name):
    cx = SURFACES[name]()
    k = harmonic_dimension(cx)
    assert k == EXPECTED_DIM[name] == cx.betti_numbers[1]
    Z, loops = cohomology_generators(cx)
    C = homology_generators(cx)
    assert Z.shape == (cx.n_edges, k) and C.shape == (cx.n_edges, k)
    assert np.abs(cx.d(1) @ Z).max() == 0  # closed cochains, integer valued
    assert np.abs(cx.boundary(1) @ C).max() == 0  # cycles
    assert np.array_equal(Z.T @ C, np.eye(k))  # dual bases: classes independent
    assert set(np.unique(Z).tolist()) <= {-1.0, 0.0, 1.0}
    H = harmonic_basis(cx)
    w = cx.hodge().star(1)
    assert np.abs(cx.d(1) @ H).max() < 1e-12
    assert np.abs(cx.d(0).T @ (w[:, None] * H)).max() < 1e-11
    assert np.allclose(H.T @ (w[:, None] * H), np.eye(k), atol=1e-12)


@pytest.mark.parametrize("name", ["periodic torus", "embedded torus", "genus 2", "sphere with two holes"])
def test_hodge_decomposition_is_orthogonal_and_complete(name):
    cx = SURFACES[name]()
    w = cx.hodge().star(1)
    assert cx.hodge().nonpositive_counts[1] == 0
    omega = np.random.default_rng(1).standard_normal(cx.n_edges)
    hd = hodge_decomposition(cx, omega)
    assert np.abs(hd.residual).max() < 1e-10 * np.abs(omega).max()
    for a, b in [(hd.exact, hd.coexact), (hd.exact, hd.harmonic), (hd.coexact, hd.harmonic)]:
        assert abs(star_cos(a, b, w)) < 1e-10
    assert np.allclose(hd.exact, cx.d(0) @ hd.potential)
    assert np.abs(cx.d(1) @ hd.harmonic).max() < 1e-10  # closed
    assert np.abs(cx.d(0).T @ (w * hd.harmonic)).max() < 1e-10  # co-closed
    assert np.abs(cx.d(0).T @ (w * hd.coexact)).max() < 1e-10  # coexact part is co-closed
    assert np.abs(cx.d(1) @ hd.exact).max() < 1e-10  # exact part is closed
    # every part is non-trivial for a random input
    for part in (hd.exact, hd.coexact, hd.harmonic):
        assert np.sqrt(part @ (w * part)) > 1e-3 * np.sqrt(omega @ (w * omega))
    # a pure harmonic form decomposes into itself
    h = harmonic_basis(cx)[:, 0]
    hh = hodge_decomposition(cx, h)
    assert np.abs(hh.harmonic - h).max() < 1e-10 and np.abs(hh.exact).max() < 1e-10


def test_decomposition_refuses_indefinite_star_and_accepts_barycentric():
    rng = np.random.default_rng(2)
    s = trimesh.creation.icosphere(2)
    v = s.vertices + 0.08 * rng.standard_normal(s.vertices.shape)
    cx = SimplicialComplex.from_faces(s.faces, v)
    assert cx.hodge().nonpositive_counts[1] > 0
    omega = rng.standard_normal(cx.n_edges)
    with pytest.raises(ValueError, match="non-positive"):
        hodge_decomposition(cx, omega)
    bary = cx.hodge("barycentric")
    hd = hodge_decomposition(cx, omega, stars=bary)
    w = bary.star(1)
    assert np.abs(hd.harmonic).max() == 0  # sphere: no harmonic 1-forms
    assert abs(star_cos(hd.exact, hd.coexact, w)) < 1e-10
    assert np.abs(hd.residual).max() < 1e-10


def test_spanning_forest_depths_and_parents():
    # path 0-1-2-3 and a separate edge 4-5, rooted at 3
    ends = np.array([[0, 1], [1, 2], [2, 3], [4, 5], [1, 2]])  # a parallel edge
    parent, pedge, depth = spanning_forest(6, ends, roots=[3])
    assert parent.tolist() == [1, 2, 3, -1, -1, 4]
    assert depth.tolist() == [3, 2, 1, 0, 0, 1]
    assert pedge[3] == -1 and pedge[0] == 0 and pedge[2] == 2


def test_collapse_fallback_on_a_stuck_cycle():
    # four relations in a cycle: every loop in two relations, no free loop; rank 3 → 1 generator
    cl = sp.csr_matrix(np.array([[1, 1, 0, 0], [0, 1, 1, 0], [0, 0, 1, 1], [1, 0, 0, 1]]))
    assert len(_collapse(cl)) == 1
    # a collapsible chain: rank 3 of 4 loops → 1 generator, no fallback
    chain = sp.csr_matrix(np.array([[1, 1, 0, 0], [0, 1, 1, 0], [0, 0, 1, 1]]))
    gens = _collapse(chain)
    assert len(gens) == 1 and 0 <= gens[0] < 4


@pytest.mark.parametrize("holes, expected", [(0, 0), (1, 1), (2, 2)])
def test_harmonic_flux_fields_of_tet_meshes(holes, expected):
    mask = np.ones((9, 5, 2), dtype=bool)
    if holes >= 1:
        mask[2:4, 2, :] = False
    if holes >= 2:
        mask[5:7, 2, :] = False
    cx = SimplicialComplex.from_tets(*bcc_tets((9, 5, 2), mask=mask))
    assert cx.betti_numbers[1] == expected
    Z, faces = flux_cohomology_generators(cx)
    assert Z.shape[1] == expected == harmonic_dimension(cx)
    if expected == 0:
        assert harmonic_flux_basis(cx).shape == (cx.n_triangles, 0)
        return
    assert np.abs(cx.d(2) @ Z).max() == 0
    bnd = cx.is_boundary(2)
    assert np.abs(Z[bnd]).max() == 0
    U = harmonic_flux_basis(cx)
    st = cx.hodge()
    assert np.abs(cx.d(2) @ U).max() < 1e-12  # divergence-free
    assert np.abs(U[bnd]).max() == 0  # no flux through the boundary
    vort = cx.d(1).T @ (st.star(2)[:, None] * U)
    assert np.abs(vort[~cx.is_boundary(1)]).max() < 1e-9 * np.abs(U).max()  # curl-free inside
    assert np.allclose(U.T @ (st.star(2)[:, None] * U), np.eye(expected), atol=1e-10)
    if expected == 1:
        # the Whitney velocity (constant per tet: divergence-free) circulates around the tunnel
        # axis in every tet without boundary faces (tets with two boundary faces can only carry
        # a velocity along their common edge: an RT0 artefact of the no-flux condition)
        from solvers.dec import tet_vectors_from_fluxes

        u = tet_vectors_from_fluxes(cx, U[:, 0])
        r = cx.vertices[cx.tets].mean(axis=1)[:, :2] - [3.0, 2.5]
        swirl = r[:, 0] * u[:, 1] - r[:, 1] * u[:, 0]
        inner = ~bnd[cx.face_index(3)].any(axis=1)
        assert inner.sum() > 400
        assert np.all(swirl[inner] > 0) or np.all(swirl[inner] < 0)
        assert abs(u[:, 2].mean()) < 1e-10 * np.abs(u).max()  # no net flow along the axis (z-symmetry)


def test_ball_with_void_has_no_harmonic_flux():
    mask = np.ones((5, 5, 5), dtype=bool)
    mask[2, 2, 2] = False
    cx = SimplicialComplex.from_tets(*bcc_tets((5, 5, 5), mask=mask))
    assert cx.betti_numbers == [1, 0, 1, 0]
    assert harmonic_dimension(cx) == 0


def test_harmonic_flux_with_a_void_and_a_tunnel():
    # singular interior system (b2 = 1 relative harmonic 1-form): the consistent right-hand
    # side still gives a divergence- and curl-free field
    mask = np.ones((8, 8, 5), dtype=bool)
    mask[2, 2, :] = False  # tunnel along z
    mask[5, 5, 2] = False  # enclosed void
    cx = SimplicialComplex.from_tets(*bcc_tets((8, 8, 5), mask=mask))
    assert cx.betti_numbers == [1, 1, 1, 0]
    U = harmonic_flux_basis(cx)
    assert U.shape[1] == 1
    st = cx.hodge()
    assert np.abs(cx.d(2) @ U).max() < 1e-12
    vort = cx.d(1).T @ (st.star(2)[:, None] * U)
    assert np.abs(vort[~cx.is_boundary(1)]).max() < 1e-8 * np.abs(U).max()
