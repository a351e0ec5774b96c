"""Tet mesher of closed domains for the simplicial fluid (ch. 9 §2.2.1, ch. 8 §6.2)."""

import time

import numpy as np
import pytest

from mesh_factory import icosphere
from solvers.dec import SimplicialComplex, signed_tet_volumes, torus_surface
from solvers.fluid.tetmesh import (
    DomainError,
    clear_cache,
    tetrahedralize,
    tetrahedralize_box,
    winding_numbers,
)


def test_winding_numbers_match_the_analytic_sphere():
    V, F = icosphere(3)  # 1280 triangles: the tree path (leaves of 16)
    rng = np.random.default_rng(0)
    dirs = rng.standard_normal((400, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    r = rng.uniform(0.0, 2.0, 400)
    r = r[np.abs(r - 1.0) > 0.03]  # the polyhedron deviates from the sphere by < 0.005
    pts = dirs[: len(r)] * r[:, None]
    expected = (r < 1.0).astype(float)
    w_exact = winding_numbers(pts, V, F, exact=True)
    w_fast = winding_numbers(pts, V, F)
    assert np.abs(w_exact - expected).max() < 0.02
    assert np.abs(w_fast - w_exact).max() < 0.1
    assert np.array_equal(w_fast > 0.5, expected > 0.5)
    # a closed surface subtends exactly 4π from any inside point
    assert abs(winding_numbers(np.zeros((1, 3)), V, F, exact=True)[0] - 1.0) < 1e-12


def test_open_domain_is_refused_with_the_open_boundary_named():
    V, F = icosphere(1)
    with pytest.raises(DomainError) as err:
        tetrahedralize(V, F[1:], 500)
    msg = str(err.value)
    assert "not watertight" in msg and "3 open boundary edges" in msg
    a = F[0]
    assert any(f"vertices {int(i)} " in msg for i in a)  # names one of the hole's edges and its coordinates
    assert "[" in msg and "]" in msg
    with pytest.raises(DomainError, match="NaN"):
        bad = V.copy()
        bad[0, 0] = np.nan
        tetrahedralize(bad, F, 500)
    with pytest.raises(DomainError, match="triangulate"):
        tetrahedralize(V, np.zeros((0, 3), int), 500)


def _check_mesh(tm, target, volume):
    assert np.all(signed_tet_volumes(tm.vertices, tm.tets) > 0)  # positively oriented
    cx = tm.complex
    cx.check_manifold()
    rep = tm.report
    assert rep["nonpositive_star_counts"] == [0, 0, 0, 0]  # every ⋆ entry positive after the fallback
    assert all(np.all(tm.stars.star(k) > 0) for k in range(4))
    # every non-positive circumcentric entry was replaced (and the nearly vanishing ones too)
    assert all(f >= n for f, n in zip(rep["barycentric_fallbacks"], rep["nonpositive_star_counts_circumcentric"]))
    assert 0.6 * target < rep["tets"] < 1.5 * target
    vol = np.abs(signed_tet_volumes(tm.vertices, tm.tets)).sum()
    assert abs(vol - volume) < 0.08 * volume
    return cx


def test_sphere_domain_all_stars_positive_after_fallback():
    clear_cache()
    V, F = icosphere(3)
    tm = tetrahedralize(V, F, 2500)
    true_vol = np.abs(np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]]))).sum() / 6
    cx = _check_mesh(tm, 2500, true_vol)
    assert cx.betti_numbers == [1, 0, 0, 0]
    rep = tm.report
    print("sphere report:", rep)
    # the fallback is what makes them positive: the circumcentric counts are reported, not hidden
    assert sum(rep["nonpositive_star_counts_circumcentric"]) > 0
    assert sum(rep["barycentric_fallbacks"]) < 0.2 * (rep["vertices"] + 2 * rep["tets"])
    assert rep["min_dihedral_degrees"] > 0
    # boundary vertices lie on the sphere (conforming boundary)
    bv = cx.boundary_simplices(0)
    assert np.abs(np.linalg.norm(tm.vertices[bv], axis=1) - 1.0).max() < 0.02


def test_torus_domain_has_one_tunnel_and_positive_stars():
    V, F = torus_surface(32, 12, 2.0, 0.8)
    tm = tetrahedralize(V, F, 3000)
    vol = 2 * np.pi**2 * 2.0 * 0.8**2
    cx = _check_mesh(tm, 3000, vol)
    assert cx.betti_numbers == [1, 1, 0, 0]
    print("torus report:", tm.report)


def test_obstacle_becomes_a_void():
    V, F = icosphere(3, 1.0)
    Vo, Fo = icosphere(2, 0.4)
    tm = tetrahedralize(V, F, 2000, obstacles=[(Vo, Fo)])
    vol = 4 / 3 * np.pi * (1.0 - 0.4**3)
    cx = _check_mesh(tm, 2000, 0.985 * vol)
    assert cx.betti_numbers == [1, 0, 1, 0]  # one void
    cen = tm.vertices[tm.tets].mean(axis=1)
    assert np.linalg.norm(cen, axis=1).min() > 0.35  # no tet inside the obstacle


def test_box_mode_is_well_centred():
    tm = tetrahedralize_box((0, 0, 0), (2, 1, 1), 3000)
    assert tm.report["nonpositive_star_counts_circumcentric"] == [0, 0, 0, 0]
    assert tm.report["barycentric_dual_vertices"] == 0
    assert 0.6 * 3000 < tm.report["tets"] < 1.5 * 3000
    lo, hi = tm.vertices.min(axis=0), tm.vertices.max(axis=0)
    assert np.all(lo >= -1e-12) and np.all(hi <= np.array([2, 1, 1]) + 1e-12)
    with pytest.raises(DomainError):
        tetrahedralize_box((0, 0, 0), (0, 1, 1), 3000)


def test_cache_returns_the_same_mesh_without_rebuilding(tmp_path):
    clear_cache()
    V, F = icosphere(2)
    t0 = time.perf_counter()
    a = tetrahedralize(V, F, 800)
    t_build = time.perf_counter() - t0
    t0 = time.perf_counter()
    b = tetrahedralize(V.copy(), F.copy(), 800)
    t_hit = time.perf_counter() - t0
    assert b is a and b.report["cached"] is True
    assert t_hit < 0.2 * t_build
    c = tetrahedralize(V, F, 1200)  # a different target rebuilds
    assert c is not a and len(c.tets) != len(a.tets)
    moved = V.copy()
    moved[0] *= 1.01
    assert tetrahedralize(moved, F, 800) is not a  # a changed domain rebuilds
    # on-disk cache: a fresh process (emulated by clearing memory) loads the same arrays
    path = tmp_path / "domain.npz"
    d = tetrahedralize(V, F, 900, cache_path=path)
    assert path.exists()
    clear_cache()
    e = tetrahedralize(V, F, 900, cache_path=path)
    assert e.report["cached"] is True
    assert np.array_equal(e.vertices, d.vertices) and np.array_equal(e.tets, d.tets)
