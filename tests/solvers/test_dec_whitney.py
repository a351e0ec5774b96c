"""Whitney forms (ch. 7 §6) and per-simplex vector reconstruction (ch. 9 §4.4)."""

import numpy as np
import pytest
import trimesh

from solvers.dec import (
    SimplicialComplex,
    barycentric_coordinates,
    barycentric_gradients,
    bcc_tets,
    interpolate_form,
    periodic_triangle_grid,
    simplex_corners,
    tet_vectors_from_circulations,
    tet_vectors_from_fluxes,
    triangle_vectors_from_circulations,
    triangle_vectors_from_fluxes,
    whitney_0form,
    whitney_1form,
    whitney_2form,
)
from solvers.dec.whitney import LOCAL_EDGES, LOCAL_FACES

RNG = np.random.default_rng(7)
TETS = RNG.standard_normal((20, 4, 3))
TRIS = RNG.standard_normal((20, 3, 3))
GAUSS = (np.array([-np.sqrt(3 / 5), 0.0, np.sqrt(3 / 5)]), np.array([5 / 9, 8 / 9, 5 / 9]))


def _delaunay_faces(points2d):
    from scipy.spatial import Delaunay

    f = Delaunay(points2d).simplices
    p = points2d[f]
    ccw = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]) > 0
    f[~ccw] = f[~ccw][:, [0, 2, 1]]
    return f


def random_bary(m, k):
    b = RNG.random((m, k))
    return b / b.sum(axis=1, keepdims=True)


@pytest.mark.parametrize("corners", [TRIS, TETS])
def test_barycentric_gradients(corners):
    g = barycentric_gradients(corners)
    k = corners.shape[1]
    assert np.abs(g.sum(axis=1)).max() < 1e-12
    edges = corners - corners[:, :1]
    dots = np.einsum("mid,mjd->mij", g, edges)  # ∇λ_i · (p_j − p_0)
    expected = np.eye(k)[None].repeat(len(corners), 0)
    expected[:, 0, :] -= 1.0
    expected[:, :, 0] = 0.0
    assert np.abs(dots - expected).max() < 1e-10
    pts = np.einsum("mk,mkd->md", random_bary(len(corners), k), corners)
    lam = barycentric_coordinates(pts, corners)
    assert np.abs(np.einsum("mk,mkd->md", lam, corners) - pts).max() < 1e-10


def test_whitney_0form_reproduces_linear_functions():
    a, c = np.array([0.4, -1.0, 2.0]), 0.3
    vals = TETS @ a + c
    bary = random_bary(len(TETS), 4)
    pts = np.einsum("mk,mkd->md", bary, TETS)
    assert np.allclose(whitney_0form(vals, bary), pts @ a + c, atol=1e-12)


@pytest.mark.parametrize("corners", [TRIS, TETS])
def test_whitney_1form_kronecker_property_and_constant_fields(corners):
    k = corners.shape[1] - 1
    edges = LOCAL_EDGES[k]
    for col, _ in enumerate(edges):
        vals = np.zeros((len(corners), len(edges)))
        vals[:, col] = 1.0
        for row, (i, j) in enumerate(edges):  # ∫ over local edge (i → j), 3-point Gauss
            total = np.zeros(len(corners))
            for x, w in zip(*GAUSS):
                t = 0.5 * (x + 1)
                bary = np.zeros((len(corners), k + 1))
                bary[:, i], bary[:, j] = 1 - t, t
                phi = whitney_1form(corners, vals, bary)
                total += 0.5 * w * np.einsum("md,md->m", phi, corners[:, j] - corners[:, i])
            assert np.allclose(total, 1.0 if row == col else 0.0, atol=1e-12)
    u = np.array([1.0, -2.0, 0.5])
    circ = np.stack([(corners[:, j] - corners[:, i]) @ u for i, j in edges], axis=1)
    v = whitney_1form(corners, circ, random_bary(len(corners), k + 1))
    if k == 3:
        assert np.allclose(v, u, atol=1e-11)
    else:  # in a triangle the tangential part of u is recovered
        n = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        assert np.allclose(v, u - (n @ u)[:, None] * n, atol=1e-11)


def test_whitney_2form_unit_fluxes_and_constant_fields():
    for col, _ in enumerate(LOCAL_FACES[3]):
        vals = np.zeros((len(TETS), 4))
        vals[:, col] = 1.0
        for row, (i, j, k) in enumerate(LOCAL_FACES[3]):
            area_vec = 0.5 * np.cross(TETS[:, j] - TETS[:, i], TETS[:, k] - TETS[:, i])
            bary = np.zeros((len(TETS), 4))
            bary[:, [i, j, k]] = 1 / 3  # the field is linear: centroid rule is exact
            flux = np.einsum("md,md->m", whitney_2form(TETS, vals, bary), area_vec)
            assert np.allclose(flux, 1.0 if row == col else 0.0, atol=1e-11)
    u = np.array([0.2, 0.9, -1.4])
    fluxes = np.stack([0.5 * np.cross(TETS[:, j] - TETS[:, i], TETS[:, k] - TETS[:, i]) @ u
                       for i, j, k in LOCAL_FACES[3]], axis=1)
    assert np.allclose(whitney_2form(TETS, fluxes, random_bary(len(TETS), 4)), u, atol=1e-11)


def test_whitney_commutes_with_d():
    V, T = bcc_tets((2, 2, 2))
    cx = SimplicialComplex.from_tets(V, T)
    f = RNG.standard_normal(cx.n_vertices)
    corners = simplex_corners(cx)
    g = barycentric_gradients(corners)
    grad = np.einsum("tk,tkd->td", f[cx.tets], g)  # gradient of the hat interpolant
    bary = random_bary(len(T), 4)
    assert np.allclose(interpolate_form(cx, 1, cx.d(0) @ f, np.arange(len(T)), bary), grad, atol=1e-12)
    # curl of the Whitney 1-form = Whitney 2-form of d1 ω (curl φ_ij = 2 ∇λ_i × ∇λ_j, constant)
    omega = RNG.standard_normal(cx.n_edges)
    loc = omega[cx.tet_edges]
    curl = sum(loc[:, [c]] * 2 * np.cross(g[:, i], g[:, j]) for c, (i, j) in enumerate(LOCAL_EDGES[3]))
    w2 = interpolate_form(cx, 2, cx.d(1) @ omega, np.arange(len(T)), bary)
    assert np.allclose(w2, curl, atol=1e-11)
    # top forms: density = value / volume
    c3 = RNG.standard_normal(len(T))
    vol = np.abs(np.linalg.det(corners[:, 1:] - corners[:, :1])) / 6
    assert np.allclose(interpolate_form(cx, 3, c3, np.arange(len(T)), bary), c3 / vol)


def test_tet_vectors_from_fluxes_and_circulations():
    V, T = bcc_tets((3, 3, 2), spacing=0.4)
    cx = SimplicialComplex.from_tets(V, T)
    u = np.array([0.3, -0.8, 1.1])
    tri = cx.triangles
    area_vec = 0.5 * np.cross(V[tri[:, 1]] - V[tri[:, 0]], V[tri[:, 2]] - V[tri[:, 0]])
    U = area_vec @ u  # fluxes through the sorted (right-hand) orientation of each face
    assert np.abs(cx.d(2) @ U).max() < 1e-14  # a constant field is divergence-free
    assert np.allclose(tet_vectors_from_fluxes(cx, U), u, atol=1e-12)
    circ = (V[cx.edges[:, 1]] - V[cx.edges[:, 0]]) @ u
    assert np.allclose(tet_vectors_from_circulations(cx, circ), u, atol=1e-12)
    # random divergence-free fluxes: the Whitney field is constant in each tet and its
    # fluxes through the four faces are the given ones
    Uf = cx.d(1) @ RNG.standard_normal(cx.n_edges)
    v = tet_vectors_from_fluxes(cx, Uf)
    other = interpolate_form(cx, 2, Uf, np.arange(len(T)), random_bary(len(T), 4))
    assert np.allclose(v, other, atol=1e-12)
    fi = cx.face_index(3)
    assert np.allclose(np.einsum("tjd,td->tj", area_vec[fi], v), Uf[fi], atol=1e-12)


def test_triangle_vectors_on_curved_periodic_and_intrinsic_surfaces():
    u = np.array([0.7, -0.2, 0.4])
    s = trimesh.creation.icosphere(2)
    cx = SimplicialComplex.from_faces(s.faces, s.vertices)
    circ = (cx.vertices[cx.edges[:, 1]] - cx.vertices[cx.edges[:, 0]]) @ u
    v = triangle_vectors_from_circulations(cx, circ)
    n = trimesh.Trimesh(s.vertices, s.faces, process=False).face_normals
    tangential = u - (n @ u)[:, None] * n
    assert np.allclose(v, tangential, atol=1e-12)
    # fluxes across edges (positive to the right of the sorted direction w.r.t. the face
    # normal): on a tilted planar mesh in 3D, flux_e = (n × u)·(x_b − x_a) is consistent
    # across faces and the tangential field is recovered
    g = np.stack(np.meshgrid(np.arange(5.0), np.arange(5.0), indexing="ij"), -1).reshape(-1, 2)
    g = g + 0.2 * RNG.uniform(-1, 1, g.shape)
    tri = trimesh.Trimesh(np.c_[g, np.zeros(len(g))], _delaunay_faces(g), process=False)
    R = np.linalg.qr(RNG.standard_normal((3, 3)))[0]
    Vp = tri.vertices @ R.T
    cp = SimplicialComplex.from_faces(tri.faces, Vp)
    npl = trimesh.Trimesh(Vp, tri.faces, process=False).face_normals[0]
    up = u - (npl @ u) * npl
    flux = (Vp[cp.edges[:, 1]] - Vp[cp.edges[:, 0]]) @ np.cross(npl, up)
    assert np.allclose(triangle_vectors_from_fluxes(cp, flux), up, atol=1e-12)
    corners = simplex_corners(cx)

    # flat periodic torus: exact for a constant field, both from circulations and fluxes
    pos, faces, offsets, period = periodic_triangle_grid(6, 6, size=(1.0, 1.0))
    ct = SimplicialComplex.from_periodic(pos, faces, offsets, period)
    u2 = np.array([0.3, -1.5, 0.0])
    cc = simplex_corners(ct)
    circ_t = np.zeros(ct.n_edges)
    fe_t = ct.face_index(2)[:, [2, 1, 0]]
    circ_t[fe_t.ravel()] = np.stack([(cc[:, j] - cc[:, i]) @ u2 for i, j in LOCAL_EDGES[2]], axis=1).ravel()
    assert np.allclose(triangle_vectors_from_circulations(ct, circ_t), u2, atol=1e-12)
    z = np.array([0.0, 0.0, 1.0])
    flux_t = np.zeros(ct.n_edges)
    flux_t[fe_t.ravel()] = np.stack([(cc[:, j] - cc[:, i]) @ np.cross(z, u2) for i, j in LOCAL_EDGES[2]],
                                    axis=1).ravel()
    assert np.allclose(triangle_vectors_from_fluxes(ct, flux_t), u2, atol=1e-12)

    # intrinsic surface: vectors live in per-face layouts; lengths and edge projections agree
    ci = SimplicialComplex.from_edge_lengths(s.faces, cx.face_lengths)
    vi = triangle_vectors_from_circulations(ci, circ)
    assert np.allclose(np.linalg.norm(vi, axis=1), np.linalg.norm(tangential, axis=1), atol=1e-12)
    li = simplex_corners(ci)
    assert np.allclose(np.einsum("fd,fd->f", vi, li[:, 1] - li[:, 0]),
                       np.einsum("fd,fd->f", tangential, corners[:, 1] - corners[:, 0]), atol=1e-12)
    assert np.abs(li[:, :, 2]).max() == 0
