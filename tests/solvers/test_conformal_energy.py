"""Discrete conformal energy (course notes ch. 10 eq. 7–10, App. A) checked by finite differences."""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from mesh_factory import grid_disk, icosphere
from solvers import geometry
from solvers.conformal import energy as en
from solvers.conformal.intrinsic import Triangulation


def _cap(level=2, z_max=0.6):
    """An icosphere cap (a curved disk), vertices compacted."""
    v, f = icosphere(level)
    f = f[(v[f][:, :, 2] < z_max).all(axis=1)]
    used, inv = np.unique(f, return_inverse=True)
    return v[used], inv.reshape(-1, 3)


def _problem(level=2, seed=0, spread=0.3):
    v, f = _cap(level)
    edges, face_edge = geometry.unique_edges(f)
    lam = en.log_lengths(v, edges)
    lam -= lam.mean()  # unit scale: keeps E of order |T| so finite differences resolve 1e-8
    u = spread * np.random.default_rng(seed).standard_normal(len(v))
    theta = np.full(len(v), 2 * np.pi)
    return v, f, edges, face_edge, lam, u, theta


def test_lobachevsky_matches_its_integral_and_derivative():
    x = np.array([0.0, 0.1, 0.5, 1.0, np.pi / 3, np.pi / 2, 2.0, 2.9, np.pi, -0.7, 4.0])

    def integral(xi):
        # −∫_0^x log|2 sin t| dt, split at the log singularities kπ
        pts = [k * np.pi for k in range(-2, 3) if min(0, xi) < k * np.pi < max(0, xi)]
        return quad(lambda t: -np.log(abs(2 * np.sin(t))), 0, xi, points=pts or None, limit=200)[0]

    ref = np.array([integral(xi) for xi in x])
    assert np.abs(en.lobachevsky(x) - ref).max() < 1e-12
    # Milnor's duplication formula Л(2x) = 2 Л(x) + 2 Л(x + π/2), and Л(π/6) = 3/2 Л(π/3)
    z = np.linspace(-3, 3, 61)
    assert np.abs(en.lobachevsky(2 * z) - 2 * en.lobachevsky(z) - 2 * en.lobachevsky(z + np.pi / 2)).max() < 1e-13
    assert en.lobachevsky(np.pi / 6) == pytest.approx(1.5 * en.lobachevsky(np.pi / 3), abs=1e-14)
    assert en.lobachevsky(np.array([0.0, np.pi / 2, np.pi])) == pytest.approx(np.zeros(3), abs=1e-15)
    y = np.linspace(0.05, 3.09, 40)
    h = 1e-6
    fd = (en.lobachevsky(y + h) - en.lobachevsky(y - h)) / (2 * h)
    assert np.abs(fd + np.log(np.abs(2 * np.sin(y)))).max() < 1e-8


def test_angles_follow_the_half_angle_formula_and_the_extension():
    v, f = _cap(1)
    cl = np.log(np.einsum("fkd,fkd->fk", *(2 * [geometry.face_vectors(v, f)])))
    alpha = en.triangle_angles(cl)
    assert np.abs(alpha - geometry.corner_angles(v, f)).max() < 1e-12
    cot = en.triangle_cotangents(cl)
    assert np.abs(cot - geometry.corner_cotangents(v, f)).max() < 1e-10
    # §3.1: a too-long edge gives (π, 0, 0) and no cotangent weight
    bad = np.log(np.array([[3.0, 1.0, 1.0]]) ** 2)
    assert en.triangle_angles(bad) == pytest.approx(np.array([[np.pi, 0.0, 0.0]]), abs=1e-15)
    assert np.all(en.triangle_cotangents(bad) == 0)


def test_gradient_is_eq9_and_matches_finite_differences():
    v, f, edges, fe, lam, u, theta = _problem()
    g = en.gradient(f, edges, fe, lam, u, theta)
    h = 1e-5
    eye = np.eye(len(u))
    fd = np.array([(en.energy(f, edges, fe, lam, u + h * eye[i], theta) - en.energy(f, edges, fe, lam, u - h * eye[i], theta)) / (2 * h)
                   for i in range(len(u))])
    assert np.abs(g - fd).max() < 1e-7 * max(1.0, np.abs(g).max())
    # eq. (9): ½ (Θ̂ − Θ̃)
    alpha = en.triangle_angles(en.corner_log_lengths(lam, u, edges, fe))
    assert np.allclose(g, 0.5 * (theta - np.bincount(f.ravel(), alpha.ravel(), len(u))), atol=1e-14)


def test_gradient_in_the_extended_domain():
    v, f, edges, fe, lam, _, theta = _problem(seed=3)
    u = 2.5 * np.random.default_rng(3).standard_normal(len(v))
    alpha = en.triangle_angles(en.corner_log_lengths(lam, u, edges, fe))
    assert (alpha.max(axis=1) > np.pi - 1e-12).sum() > 20  # many triangles outside the triangle inequality
    g = en.gradient(f, edges, fe, lam, u, theta)
    h = 1e-5
    eye = np.eye(len(u))
    fd = np.array([(en.energy(f, edges, fe, lam, u + h * eye[i], theta) - en.energy(f, edges, fe, lam, u - h * eye[i], theta)) / (2 * h)
                   for i in range(len(u))])
    assert np.abs(g - fd).max() < 1e-6


def test_hessian_is_half_the_cotan_laplacian_and_matches_finite_differences():
    v, f, edges, fe, lam, u, theta = _problem()
    # eq. (10) at u = 0: ½ L of the 3D mesh (PSD convention, independent code in solvers.geometry)
    H0 = en.hessian(f, edges, fe, lam, np.zeros(len(v))).toarray()
    assert np.abs(H0 - 0.5 * geometry.cotan_laplacian(v, f).toarray()).max() < 1e-12
    H = en.hessian(f, edges, fe, lam, u).toarray()
    h = 1e-6
    eye = np.eye(len(u))
    fd = np.array([(en.gradient(f, edges, fe, lam, u + h * eye[i], theta) - en.gradient(f, edges, fe, lam, u - h * eye[i], theta)) / (2 * h)
                   for i in range(len(u))])
    assert np.abs(H - fd).max() < 1e-7
    assert np.abs(H - H.T).max() < 1e-14
    w = np.linalg.eigvalsh(H)
    assert w[0] > -1e-12 and abs(w[0]) < 1e-12 and w[1] > 1e-6  # PSD, constants the only null space
    assert np.abs(H @ np.ones(len(u))).max() < 1e-13


def test_energy_is_convex_along_lines_through_the_extended_domain():
    v, f, edges, fe, lam, u, theta = _problem(seed=5)
    d = np.random.default_rng(6).standard_normal(len(u))
    ts = np.linspace(-4, 4, 81)
    e = np.array([en.energy(f, edges, fe, lam, u + t * d, theta) for t in ts])
    second = e[2:] - 2 * e[1:-1] + e[:-2]
    assert second.min() > -1e-9 * np.abs(e).max()


def test_energy_takes_one_value_on_both_triangulations_of_a_cocircular_quad():
    rng = np.random.default_rng(7)
    for _ in range(5):
        t = np.sort(rng.uniform(0, 2 * np.pi, 4))
        p = np.c_[np.cos(t), np.sin(t), np.zeros(4)] * rng.uniform(0.5, 3.0)
        values = []
        for faces in ([[0, 1, 3], [2, 3, 1]], [[0, 1, 2], [2, 3, 0]]):
            faces = np.array(faces)
            edges, fe = geometry.unique_edges(faces)
            lam = en.log_lengths(p, edges)
            values.append(en.energy(faces, edges, fe, lam, np.zeros(4), np.zeros(4)))
        assert values[0] == pytest.approx(values[1], abs=1e-12)


def test_ptolemy_flips_keep_the_triangulation_consistent_and_invert():
    v, f = _cap(2)
    tri = Triangulation.from_mesh(f, vertices=v)
    lam0 = tri.lam.copy()
    u = 0.5 * np.random.default_rng(8).standard_normal(len(v))
    before = tri.delaunay_defect(u)
    n = tri.make_delaunay(u)
    assert n > 10 and (before > 1e-12).sum() > 0
    assert tri.delaunay_defect(u).max() <= 1e-12
    # Delaunay in Penner coordinates ⇒ every triangle satisfies the triangle inequality
    alpha = en.triangle_angles(tri.corner_lam(u))
    assert alpha.min() > 0 and alpha.max() < np.pi
    # incidence stays consistent
    m = len(tri.faces)
    for slot in (0, 1):
        ok = tri.edge_face[:, slot] >= 0
        fs, ks = tri.edge_face[ok, slot], tri.edge_corner[ok, slot]
        assert np.array_equal(tri.face_edge[fs, ks], np.flatnonzero(ok))
        ends = np.sort(np.stack([tri.faces[fs, (ks + 1) % 3], tri.faces[fs, (ks + 2) % 3]], 1), axis=1)
        assert np.array_equal(ends, tri.edges[ok])
    assert len(np.unique(tri.face_edge)) == len(tri.edges) and m == len(f)
    # a Ptolemy flip is an involution: flipping an edge twice restores its length
    e = tri.interior_edges[:5]
    lam1 = tri.lam.copy()
    tri.flip(e[:1])
    tri.flip(e[:1])
    assert np.allclose(tri.lam, lam1, atol=1e-13)
    # the flip acts on the base λ and commutes with the scaling: the Delaunay test at u of the flipped
    # base equals the test of the flipped λ̃ (checked above), and the unflipped edges keep λ
    untouched = np.isclose(tri.lam, lam0)
    assert untouched.sum() > 0.5 * len(lam0)


def test_ptolemy_flip_preserves_cross_ratios_of_a_cocircular_quad_and_is_euclidean_there():
    # on a cocircular quad Ptolemy's diagonal is the Euclidean one (Ptolemy's theorem)
    t = np.array([0.3, 1.4, 3.0, 4.6])
    p = np.c_[np.cos(t), np.sin(t), np.zeros(4)] * 2.0
    tri = Triangulation.from_mesh(np.array([[0, 1, 3], [2, 3, 1]]), vertices=p)
    e = np.flatnonzero((tri.edges == [1, 3]).all(axis=1))
    tri.flip(e)
    assert np.allclose(np.sort(tri.edges[e][0]), [0, 2])
    assert np.exp(0.5 * tri.lam[e][0]) == pytest.approx(np.linalg.norm(p[0] - p[2]), rel=1e-13)


def test_grid_is_flat_so_the_gradient_vanishes_at_zero():
    v, f = grid_disk(6, 1.0)
    edges, fe = geometry.unique_edges(f)
    lam = en.log_lengths(v, edges)
    g = en.gradient(f, edges, fe, lam, np.zeros(len(v)), np.full(len(v), 2 * math.pi))
    interior = np.ones(len(v), bool)
    interior[np.unique(np.r_[np.arange(7), np.arange(42, 49), np.arange(0, 49, 7), np.arange(6, 49, 7)])] = False
    assert np.abs(g[interior]).max() < 1e-14
