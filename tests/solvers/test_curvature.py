"""Curvature measures (course notes ch. 2–3): Gauss–Bonnet, convergence, Steiner, invariance."""

import math

import numpy as np
import pytest
import trimesh

from mesh_factory import grid_disk, icosphere, random_rotation, torus, torus_curvatures, voxel_surface
from solvers import curvature, geometry, measures
from solvers.mesh_checks import MeshError, validate_triangle_mesh


def _genus_plate(holes: int):
    """Voxel plate (2·holes+1) × 3 × 1 with `holes` through-holes: closed, genus = holes."""
    filled = np.ones((2 * holes + 1, 3, 1), bool)
    for h in range(holes):
        filled[2 * h + 1, 1, 0] = False
    return voxel_surface(filled, size=0.5)


CLOSED = {
    "sphere": lambda: icosphere(3),
    "torus": lambda: torus(2.0, 0.7, 40, 20)[:2],
    "genus2": lambda: _genus_plate(2),
    "genus3": lambda: _genus_plate(3),
}


@pytest.mark.parametrize("name", sorted(CLOSED))
def test_gauss_bonnet_closed(name):
    v, f = CLOSED[name]()
    chi = measures.euler_characteristic(f, len(v))
    g = {"sphere": 0, "torus": 1, "genus2": 2, "genus3": 3}[name]
    assert chi == 2 - 2 * g
    assert measures.genus(f, len(v)) == g
    K = curvature.gaussian_curvature(v, f)
    A = geometry.mixed_voronoi_areas(v, f)
    assert abs(math.fsum(K * A) - 2 * math.pi * chi) < 1e-12
    assert abs(math.fsum(curvature.angle_defects(v, f)) - 2 * math.pi * chi) < 1e-12


def test_gauss_bonnet_with_boundary():
    # A curved disk (height field) and a sphere with two holes: boundary term π − Σθ.
    v, f = grid_disk(12, 1.0, z_func=lambda x, y: 0.3 * np.sin(3 * x) * np.cos(2 * y))
    assert measures.euler_characteristic(f, len(v)) == 1
    assert abs(math.fsum(curvature.gaussian_curvature(v, f) * geometry.mixed_voronoi_areas(v, f)) - 2 * math.pi) < 1e-12
    v, f = icosphere(3)
    keep = np.abs(v[f].mean(axis=1)[:, 2]) < 0.8  # cut both caps: an annulus, χ = 0
    f = f[keep]
    assert measures.count_boundary_loops(f, len(v)) == 2
    assert abs(math.fsum(curvature.angle_defects(v, f))) < 1e-12


def _l2(A, err):
    return float(np.sqrt(np.sum(A * err**2) / np.sum(A)))


def test_icosphere_convergence_second_order():
    hs, eH, eK = [], [], []
    for level in range(2, 6):
        v, f = icosphere(level)
        A = geometry.mixed_voronoi_areas(v, f)
        hs.append(geometry.mean_edge_length(v, f))
        eH.append(_l2(A, curvature.mean_curvature(v, f) - 1.0))
        eK.append(_l2(A, curvature.gaussian_curvature(v, f) - 1.0))
    order_H = np.diff(np.log(eH)) / np.diff(np.log(hs))
    order_K = np.diff(np.log(eK)) / np.diff(np.log(hs))
    # Observed: H 2.2, 2.4, 2.5; K 2.0, 2.0, 2.0 (area-weighted L2, levels 2..5).
    assert np.all(order_H > 1.9), order_H
    assert np.all(order_K > 1.9), order_K
    assert eH[-1] < 1e-6 and eK[-1] < 5e-4
    # Pointwise: at level 5 the worst vertex is within 2e-6 of H = 1.
    v, f = icosphere(5)
    assert np.abs(curvature.mean_curvature(v, f) - 1).max() < 2e-6


def test_star_over_three_normalisation_does_not_converge():
    # The Area(star)/3 normalisation keeps an O(1) error at irregular vertices (reason for mixed areas).
    v, f = icosphere(5)
    hn = curvature.mean_curvature_normal(v, f)
    H_bary = np.einsum("ij,ij->i", hn, geometry.vertex_normals(v, f)) / (2 * geometry.barycentric_areas(v, f))
    assert np.abs(H_bary - 1).max() > 0.1


def test_torus_convergence_second_order():
    R, r = 2.0, 0.7
    hs, eH, eK = [], [], []
    for n in (12, 24, 48):
        v, f, va = torus(R, r, 2 * n, n)
        A = geometry.mixed_voronoi_areas(v, f)
        Ht, Kt = torus_curvatures(R, r, va)
        hs.append(geometry.mean_edge_length(v, f))
        eH.append(_l2(A, curvature.mean_curvature(v, f) - Ht))
        eK.append(_l2(A, curvature.gaussian_curvature(v, f) - Kt))
    order_H = np.diff(np.log(eH)) / np.diff(np.log(hs))
    order_K = np.diff(np.log(eK)) / np.diff(np.log(hs))
    # Observed: both 2.0.
    assert np.all(order_H > 1.9) and np.all(order_K > 1.9), (order_H, order_K)


@pytest.mark.parametrize("side", [1e-3, 1.0, 2.5, 1e3])
def test_cube_total_mean_curvature_steiner(side):
    m = trimesh.creation.box(extents=(side, side, side))
    v, f = np.asarray(m.vertices), np.asarray(m.faces)
    assert measures.total_mean_curvature(v, f) == pytest.approx(3 * math.pi * side, rel=1e-12)
    assert measures.enclosed_volume(v, f) == pytest.approx(side**3, rel=1e-12)
    assert measures.surface_area(v, f) == pytest.approx(6 * side**2, rel=1e-12)


def test_sphere_limits_and_signs():
    v, f = icosphere(4, radius=2.0)
    H = curvature.mean_curvature(v, f)
    assert np.all(H > 0) and np.allclose(H, 0.5, rtol=1e-4)
    assert curvature.willmore_energy(v, f) == pytest.approx(4 * math.pi, rel=1e-3)
    assert measures.total_mean_curvature(v, f) == pytest.approx(4 * math.pi * 2.0, rel=1e-3)
    # course's h_p approximates κ1 + κ2 = 2H at regular vertices; like the
    # Area(star)/3 normalisation it keeps a ~15 % error at the 12 valence-5 vertices.
    h = curvature.vertex_h(v, f)
    assert np.median(h) == pytest.approx(1.0, rel=1e-3)
    assert np.sum(np.abs(h - 1) > 0.01) <= 12
    # inward winding flips the signed mean curvature, not the Gaussian one
    fi = f[:, ::-1]
    assert np.allclose(curvature.mean_curvature(v, fi), -H)
    assert np.allclose(curvature.gaussian_curvature(v, fi), curvature.gaussian_curvature(v, f))


def test_vector_area_is_volume_gradient():
    v, f = icosphere(2)
    rng = np.random.default_rng(1)
    v = v + 0.05 * rng.normal(size=v.shape)
    grad = curvature.vector_area(v, f)
    eps = 1e-6
    for i in (0, 7, 33):
        for d in range(3):
            vp, vm = v.copy(), v.copy()
            vp[i, d] += eps
            vm[i, d] -= eps
            fd = (measures.enclosed_volume(vp, f) - measures.enclosed_volume(vm, f)) / (2 * eps)
            assert grad[i, d] == pytest.approx(fd, abs=1e-8)
    # and the mean-curvature normal L x is the area gradient
    hn = curvature.mean_curvature_normal(v, f)
    for i in (3, 11):
        for d in range(3):
            vp, vm = v.copy(), v.copy()
            vp[i, d] += eps
            vm[i, d] -= eps
            fd = (measures.surface_area(vp, f) - measures.surface_area(vm, f)) / (2 * eps)
            assert hn[i, d] == pytest.approx(fd, abs=1e-8)


@pytest.mark.parametrize("scale", [1e-3, 1e3])
def test_rigid_invariance_and_scaling(scale):
    v, f, _ = torus(2.0, 0.7, 30, 15)
    base = curvature.analyze_mesh(v, f)
    Q = random_rotation(3)
    moved = scale * (v @ Q.T) + np.array([5.0, -3.0, 11.0]) * scale
    res = curvature.analyze_mesh(moved, f)
    assert np.allclose(res.vertex_area, base.vertex_area * scale**2, rtol=1e-9)
    assert np.allclose(res.mean_curvature, base.mean_curvature / scale, rtol=1e-7, atol=1e-9 / scale)
    assert np.allclose(res.gaussian_curvature, base.gaussian_curvature / scale**2, rtol=1e-7, atol=1e-9 / scale**2)
    assert res.measures["willmore_energy"] == pytest.approx(base.measures["willmore_energy"], rel=1e-9)
    assert res.measures["total_mean_curvature"] == pytest.approx(base.measures["total_mean_curvature"] * scale, rel=1e-9)
    assert res.measures["genus"] == 1 and res.measures["euler_characteristic"] == 0


def test_analyze_mesh_measures_keys():
    v, f = icosphere(2)
    res = curvature.analyze_mesh(v, f)
    m = res.measures
    assert m["euler_characteristic"] == 2 and m["genus"] == 0 and m["boundary_loops"] == 0
    assert m["volume"] == pytest.approx(4 / 3 * math.pi, rel=0.05)
    assert m["total_gaussian_curvature"] == pytest.approx(4 * math.pi, abs=1e-12)


# --- bad input ---------------------------------------------------------------------------


def test_loose_vertices_warn_and_get_zero():
    v, f = icosphere(1)
    v2 = np.vstack([v, [[5.0, 5.0, 5.0]]])
    res = curvature.analyze_mesh(v2, f)
    assert res.warnings and "loose" in res.warnings[0]
    assert res.vertex_area[-1] == 0 and res.mean_curvature[-1] == 0
    assert np.allclose(res.mean_curvature[:-1], curvature.mean_curvature(v, f))


def _bowtie():
    # two triangles sharing only a vertex
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]], float)
    f = np.array([[0, 1, 2], [0, 3, 4]])
    return v, f


def test_nonmanifold_vertex_rejected():
    v, f = _bowtie()
    with pytest.raises(MeshError, match="1 non-manifold vertices"):
        curvature.analyze_mesh(v, f)


def test_nonmanifold_edge_rejected():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]], float)
    f = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    with pytest.raises(MeshError, match="1 non-manifold edges"):
        curvature.analyze_mesh(v, f)


def test_zero_area_and_nan_rejected():
    v, f = icosphere(1)
    bad = v.copy()
    bad[f[0, 2]] = 0.5 * (bad[f[0, 0]] + bad[f[0, 1]])  # collapse a face onto an edge
    with pytest.raises(MeshError, match="zero area"):
        curvature.analyze_mesh(bad, f)
    bad = v.copy()
    bad[3, 1] = np.nan
    with pytest.raises(MeshError, match="NaN"):
        curvature.analyze_mesh(bad, f)


def test_inconsistent_winding_rejected():
    v, f = icosphere(1)
    f = f.copy()
    f[0] = f[0, ::-1]
    with pytest.raises(MeshError, match="opposite winding"):
        curvature.analyze_mesh(v, f)


def test_validation_is_scale_relative():
    v, f = icosphere(2)
    for s in (1e-3, 1e3):
        assert validate_triangle_mesh(v * s, f).errors == []


def test_open_mesh_is_normal_input():
    v, f = grid_disk(6)
    res = curvature.analyze_mesh(v, f)
    assert res.measures["boundary_loops"] == 1 and res.measures["volume"] is None
    assert np.allclose(res.mean_curvature, 0, atol=1e-12)
    interior = ~curvature.boundary_vertex_mask(f, len(v))
    assert np.allclose(res.gaussian_curvature[interior], 0, atol=1e-9)
    corners = [0, 6, 42, 48]
    assert np.allclose(res.angle_defect[corners], np.pi / 2)
