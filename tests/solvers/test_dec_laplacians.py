"""Laplacians: cotan = d0ᵀ⋆1d0 = −igl.cotmatrix, ch. 11 properties, the 1-form operator of ch. 9 App. B."""

import igl
import numpy as np
import pytest
import scipy.sparse as sp
import trimesh
from scipy.spatial import Delaunay

from solvers.dec import (
    SimplicialComplex,
    bcc_tets,
    cotan_laplacian,
    curl_matrix,
    laplacian_properties,
    mass_matrix,
    one_form_laplacian,
    periodic_triangle_grid,
    torus_surface,
)
from solvers.geometry import cotan_laplacian as geometry_cotan_laplacian


def planar_grid(n, jitter=0.0, seed=0, pattern="right"):
    rng = np.random.default_rng(seed)
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    X = np.stack([i.ravel(), j.ravel()], axis=1).astype(float)
    interior = (X[:, 0] > 0) & (X[:, 0] < n - 1) & (X[:, 1] > 0) & (X[:, 1] < n - 1)
    X[interior] += jitter * rng.uniform(-1, 1, (interior.sum(), 2))
    vid = lambda a, b: a * n + b
    F = []
    for a in range(n - 1):
        for b in range(n - 1):
            F += [[vid(a, b), vid(a + 1, b), vid(a + 1, b + 1)], [vid(a, b), vid(a + 1, b + 1), vid(a, b + 1)]]
    return X, np.array(F)


def test_cotan_equals_d0t_star1_d0_geometry_and_minus_igl():
    rng = np.random.default_rng(0)
    s = trimesh.creation.icosphere(3)
    v = s.vertices + 0.05 * rng.standard_normal(s.vertices.shape)
    f = s.faces[np.linalg.norm(s.vertices[s.faces].mean(axis=1) - [0, 0, 1], axis=1) > 0.5]  # open
    for faces in (s.faces, f):
        cx = SimplicialComplex.from_faces(faces, v)
        L = cotan_laplacian(cx)
        prod = cx.d(0).T @ sp.diags(cx.hodge().star(1)) @ cx.d(0)
        ref = -igl.cotmatrix(v, faces)
        scale = abs(ref).max()
        assert abs(L - prod).max() <= 1e-14 * scale
        assert abs(L - geometry_cotan_laplacian(v, faces)).max() <= 1e-13 * scale
        assert abs(L - ref).max() <= 1e-12 * scale
        M = igl.massmatrix(v, faces, igl.MASSMATRIX_TYPE_VORONOI)
        assert np.allclose(mass_matrix(cx).diagonal(), M.diagonal(), rtol=1e-12, atol=1e-16)


def test_regular_grid_gives_five_point_stencil():
    X, F = planar_grid(5)
    cx = SimplicialComplex.from_faces(F, X)
    L = cotan_laplacian(cx).toarray()
    c = 2 * 5 + 2  # interior vertex (2, 2)
    row = L[c]
    assert row[c] == pytest.approx(4.0)
    for nb in (c - 1, c + 1, c - 5, c + 5):
        assert row[nb] == pytest.approx(-1.0)
    assert np.abs(row[[c - 6, c + 6]]).max() < 1e-15  # diagonal edges: cot 90° + cot 90° = 0
    assert np.count_nonzero(np.abs(row) > 1e-12) == 5
    # corner vertex (0, 0): edges to (1,0), (0,1) with one triangle each, cot 45°/2
    assert L[0, 0] == pytest.approx(1.0) and L[0, 1] == pytest.approx(-0.5)


def test_single_triangle_laplacian_by_hand():
    cx = SimplicialComplex.from_faces([[0, 1, 2]], np.array([[0, 0], [1, 0], [0.5, 1.0]]))
    L = cotan_laplacian(cx).toarray()
    w01, w02, w12 = 0.375, 0.25, 0.25
    expected = np.array([[w01 + w02, -w01, -w02], [-w01, w01 + w12, -w12], [-w02, -w12, w02 + w12]])
    assert np.allclose(L, expected, atol=1e-15)


def test_ch11_properties_of_the_surface_cotan_laplacian():
    # jittered planar grid: obtuse triangles give negative weights (POS fails) but
    # SYM, LOC, LIN, NULL, PSD hold; two components give nullity 2
    X, F = planar_grid(9, jitter=0.35, seed=3)
    X2 = X + [20.0, 0.0]
    Xa = np.vstack([X, X2])
    Fa = np.vstack([F, F + len(X)])
    cx = SimplicialComplex.from_faces(Fa, Xa)
    L = cotan_laplacian(cx)
    props = laplacian_properties(cx, L, planar_positions=Xa)
    assert props["SYM"] and props["LOC"] and props["NULL"]
    assert props["LIN"] and props["LIN_residual"] < 1e-12
    assert not props["POS"] and props["negative_weights"] > 0
    assert props["PSD"] and props["min_eigenvalue"] > -1e-12
    assert props["nullity"] == 2 == cx.n_components


def test_tet_laplacian_is_voronoi_dual_not_fem():
    h = 1.0
    V, T = bcc_tets((4, 4, 4), spacing=h)
    cx = SimplicialComplex.from_tets(V, T)
    L = cotan_laplacian(cx)
    props = laplacian_properties(cx, L)
    assert props["SYM"] and props["LOC"] and props["NULL"] and props["LIN"]
    assert props["POS"] and props["PSD"] and props["nullity"] == 1  # well-centred: no free lunch avoided
    # libigl's tet cotmatrix is the P1 FEM matrix: weight 0 on BCC axis edges (dihedral 90°),
    # the Voronoi dual face there is a square of area h²/8
    fem = -igl.cotmatrix(V, cx.oriented_top.astype(np.int64)).tocsr()
    e_in = np.flatnonzero(~cx.is_boundary(1) & np.isclose(cx.edge_lengths, h))
    a, b = cx.edges[e_in, 0], cx.edges[e_in, 1]
    assert np.allclose(-np.asarray(fem[a, b]).ravel(), 0.0, atol=1e-14)
    assert np.allclose(-L.toarray()[a, b], h / 8)
    # LIN on an irregular (non-well-centred) tet mesh: closed Voronoi cells
    rng = np.random.default_rng(4)
    P = rng.random((200, 3))
    cd = SimplicialComplex.from_tets(P, Delaunay(P).simplices)
    pd = laplacian_properties(cd, cotan_laplacian(cd))
    assert pd["LIN"] and pd["SYM"] and not pd["POS"]


def test_one_form_laplacian_properties():
    V, T = bcc_tets((3, 3, 3))
    ball = SimplicialComplex.from_tets(V, T)
    L = one_form_laplacian(ball)
    assert abs(L - L.T).max() <= 1e-14 * abs(L).max()
    ev = np.linalg.eigvalsh(L.toarray())
    assert ev.min() > 1e-6 * ev.max()  # b1 = 0: positive definite
    # LOC: couplings only between edges sharing a vertex
    coo = sp.triu(L, 1).tocoo()
    ea, eb = ball.edges[coo.row], ball.edges[coo.col]
    share = (ea[:, :, None] == eb[:, None, :]).any(axis=(1, 2))
    assert share[np.abs(coo.data) > 1e-14].all()
    # LIN: circulations of a constant field are annihilated on edges with both ends interior
    u = np.array([0.3, -1.2, 0.7])
    phi = (V[ball.edges[:, 1]] - V[ball.edges[:, 0]]) @ u
    inner_v = ~ball.is_boundary(0)
    inner_e = inner_v[ball.edges].all(axis=1)
    assert inner_e.sum() > 0
    assert np.abs((L @ phi)[inner_e]).max() < 1e-12
    # commutes with d up to stars: L d0 = ⋆1 d0 ⋆0⁻¹ (d0ᵀ⋆1d0)
    st = ball.hodge()
    f = np.random.default_rng(0).standard_normal(ball.n_vertices)
    lhs = L @ (ball.d(0) @ f)
    rhs = st.star(1) * (ball.d(0) @ (st.inverse(0) * (cotan_laplacian(ball) @ f)))
    assert np.allclose(lhs, rhs, atol=1e-12 * np.abs(lhs).max())


def test_one_form_laplacian_nullity_is_b1():
    mask = np.ones((5, 5, 2), dtype=bool)
    mask[2, 2, :] = False
    torus = SimplicialComplex.from_tets(*bcc_tets((5, 5, 2), mask=mask))
    assert torus.betti_numbers[1] == 1
    ev = np.linalg.eigvalsh(one_form_laplacian(torus).toarray())
    assert ev.min() > -1e-10 * ev.max()
    assert np.count_nonzero(ev < 1e-9 * ev.max()) == 1
    flat = SimplicialComplex.from_periodic(*periodic_triangle_grid(6, 6))
    ev = np.linalg.eigvalsh(one_form_laplacian(flat).toarray())
    assert np.count_nonzero(np.abs(ev) < 1e-9 * ev.max()) == 2
    assert ev.min() > -1e-10 * ev.max()
    v, f = torus_surface()
    surf = SimplicialComplex.from_faces(f, v)
    ev = np.linalg.eigvalsh(one_form_laplacian(surf).toarray())
    assert np.count_nonzero(np.abs(ev) < 1e-9 * ev.max()) == 2


def test_one_form_laplacian_is_indefinite_with_negative_stars():
    s = trimesh.creation.icosphere(2)
    # negative ⋆1 alone keeps it PSD (⋆1 enters as B ⋆0⁻¹ Bᵀ with B = ⋆1 d0, and ⋆2 > 0) ...
    v = s.vertices + 0.1 * np.random.default_rng(0).standard_normal(s.vertices.shape)
    cx = SimplicialComplex.from_faces(s.faces, v)
    assert cx.hodge().nonpositive_counts == [0, 50, 0]
    ev = np.linalg.eigvalsh(one_form_laplacian(cx).toarray())
    assert ev.min() > 0
    # ... negative ⋆0 (circumcentres far outside obtuse triangles) makes it indefinite
    v = s.vertices + 0.1 * np.random.default_rng(2).standard_normal(s.vertices.shape)
    cx = SimplicialComplex.from_faces(s.faces, v)
    assert cx.hodge().nonpositive_counts[0] == 3
    ev = np.linalg.eigvalsh(one_form_laplacian(cx).toarray())
    assert ev.min() < -0.1 * ev.max()
    # with the barycentric stars it is positive definite again (b1 = 0 on a sphere)
    evb = np.linalg.eigvalsh(one_form_laplacian(cx, "barycentric").toarray())
    assert evb.min() > 0


def test_curl_of_gradient_is_zero_and_shapes():
    V, T = bcc_tets((3, 2, 2))
    cx = SimplicialComplex.from_tets(V, T)
    C = curl_matrix(cx)
    assert C.shape == (cx.n_edges, cx.n_triangles)
    # vorticity of U = d1 Φ equals d1ᵀ⋆2 d1 Φ; of the flux of a curl of a gradient (d1 d0 f = 0) is zero
    f = np.arange(cx.n_vertices, dtype=float)
    assert np.abs(C @ (cx.d(1) @ (cx.d(0) @ f))).max() == 0
    s = SimplicialComplex.from_faces(*torus_surface()[::-1])
    assert curl_matrix(s).shape == (s.n_vertices, s.n_edges)
