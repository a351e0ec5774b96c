"""Conformal solver: Newton, boundary conditions (ch. 10 §4), layout (§3.3), cuts, cones (§5–6), robustness."""

import math

import numpy as np
import pytest
import scipy.sparse as sp

from mesh_factory import grid_disk, icosphere, random_rotation, torus
from solvers import geometry
from solvers.conformal import energy as en
from solvers.conformal import topology as tp
from solvers.conformal.chart import ChartOptions, unwrap_chart
from solvers.conformal import cones as cn
from solvers.conformal.cones import quantize_cone_angles
from solvers.conformal.intrinsic import Triangulation
from solvers.conformal.layout import corners_to_vertices, layout_corners
from solvers.conformal.newton import ConformalError, factorize_spd, solve_conformal
from solvers.conformal.quality import uv_quality
from solvers.conformal.repair import bad_triangles, repair_uv


def _compact(v, f):
    used, inv = np.unique(f, return_inverse=True)
    return v[used], inv.reshape(-1, 3)


def _cap(level=3, z_max=0.5):
    v, f = icosphere(level)
    return _compact(v, f[(v[f][:, :, 2] < z_max).all(axis=1)])


def _bumpy_grid(n=16):
    return grid_disk(n, 2.0, lambda x, y: 0.3 * np.sin(2 * x) * np.cos(1.5 * y))


def _uv_lengths(res, v, f):
    """3D and UV lengths of every corner-opposite edge ``(m, 3)`` each."""
    p = v[f]
    l3 = np.linalg.norm(p[:, [2, 0, 1]] - p[:, [1, 2, 0]], axis=2)
    uv = res.uv
    l2 = np.linalg.norm(uv[:, [2, 0, 1]] - uv[:, [1, 2, 0]], axis=2)
    return l3, l2


def sliver_mesh(n=24, eps=5e-3, seed=0, interior_only=False):
    """A curved grid where a vertex is inserted near an edge of every other triangle: ~500 triangles
    with an angle of 170–179.9°, the configuration that breaks the 2008 method on scans."""
    v, f = grid_disk(n, 1.0, lambda x, y: 0.6 * np.sin(3 * x) * np.cos(2 * y) + 0.3 * x * y)
    rng = np.random.default_rng(seed)
    take = rng.random(len(f)) < 0.5
    if interior_only:  # keep slivers off the boundary (boundary edges cannot be flipped)
        on_b = np.zeros(len(v), bool)
        on_b[tp.boundary_halfedges(f).ravel()] = True
        take &= ~on_b[f].any(axis=1)
    k = rng.integers(0, 3, len(f))[take]
    ft = f[take]
    c = ft[np.arange(len(ft)), k]
    i = ft[np.arange(len(ft)), (k + 1) % 3]
    j = ft[np.arange(len(ft)), (k + 2) % 3]
    t = rng.uniform(0.3, 0.7, len(ft))[:, None]
    p = (1 - t) * v[i] + t * v[j]
    p = p + eps * (v[c] - p)
    m = len(v) + np.arange(len(ft))
    new = np.concatenate([np.stack([c, i, m], 1), np.stack([i, j, m], 1), np.stack([j, c, m], 1)])
    return np.concatenate([v, p]), np.concatenate([f[~take], new])


# --- Newton, natural boundary, layout -----------------------------------------------------


def test_flat_disk_unwraps_isometrically():
    rng = np.random.default_rng(1)
    v, f = grid_disk(12, 1.0)
    interior = (v[:, 0] > 0.01) & (v[:, 0] < 0.99) & (v[:, 1] > 0.01) & (v[:, 1] < 0.99)
    v[interior, :2] += 0.01 * rng.uniform(-1, 1, (interior.sum(), 2))  # irregular, still flat and valid
    v = v @ random_rotation(2).T + np.array([3.0, -1.0, 2.0])
    res = unwrap_chart(v, f)
    assert res.iterations == 0 and res.max_abs_u < 1e-12
    q = uv_quality(v[f], res.uv, float32=False)
    assert abs(q.mean_qc - 1) < 1e-9 and abs(q.max_qc - 1) < 1e-9 and q.flips == 0
    l3, l2 = _uv_lengths(res, v, f)
    assert np.abs(l2 / l3 - 1).max() < 1e-9


def test_natural_boundary_keeps_boundary_lengths_and_converges_quadratically():
    v, f = _cap(3)
    tri = Triangulation.from_mesh(f, vertices=v)
    bnd = np.zeros(len(v), bool)
    bnd[tp.boundary_halfedges(f).ravel()] = True
    res = solve_conformal(tri, np.full(len(v), 2 * np.pi), bnd)
    assert res.converged and res.grad_inf < 1e-10 and 2 <= res.iterations <= 20
    h = np.array(res.history)
    assert h[-1] < 1e-10 and h[-2] < 1e-5  # quadratic: the last steps square the residual
    assert np.all(res.u[bnd] == 0) and res.u[~bnd].min() < -0.5  # the interior shrinks to lie flat
    z, spread = corners_to_vertices(res.triangulation.faces, layout_corners(res.triangulation, res.u), len(v))
    assert spread.max() < 1e-10
    be = tp.boundary_halfedges(f)
    l3 = np.linalg.norm(v[be[:, 0]] - v[be[:, 1]], axis=1)
    l2 = np.abs(z[be[:, 0]] - z[be[:, 1]])
    assert np.abs(l2 / l3 - 1).max() < 1e-8
    # every edge has the length e^{(u_i+u_j)/2} l_ij of eq. (2)
    e = tri.edges
    lt = np.exp(0.5 * (res.u[e[:, 0]] + res.u[e[:, 1]])) * np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1)
    assert np.abs(np.abs(z[e[:, 0]] - z[e[:, 1]]) / lt - 1).max() < 1e-8


def test_sum_of_angles_matches_prescription_and_gauss_bonnet_errors():
    v, f = _bumpy_grid(10)
    tri = Triangulation.from_mesh(f, vertices=v)
    loop = tp.boundary_loops(f)[0]
    theta = np.full(len(v), 2 * np.pi)
    theta[loop] = np.pi
    corners = loop[[0, 10, 20, 30]]
    theta[corners] = 0.5 * np.pi
    res = solve_conformal(tri, theta, np.zeros(len(v), bool))
    assert res.converged and abs(res.u.mean()) < 1e-12
    alpha = en.triangle_angles(res.triangulation.corner_lam(res.u))
    sums = en.angle_sums(res.triangulation.faces, alpha, len(v))
    assert np.abs(sums - theta).max() < 1e-9
    # Gauss–Bonnet: Σ Θ̂ = π |T| exactly for these targets; break it by π/2 at one corner
    assert math.fsum(theta) == pytest.approx(np.pi * len(f), rel=1e-14)
    bad = theta.copy()
    bad[corners[0]] = np.pi
    with pytest.raises(ConformalError, match="Gauss–Bonnet"):
        solve_conformal(tri, bad, np.zeros(len(v), bool))
    with pytest.raises(ConformalError, match="outside"):
        solve_conformal(tri, np.where(np.arange(len(v)) == loop[1], -1.0, theta), np.zeros(len(v), bool))


def test_rectangle_boundary_gives_four_right_angles():
    v, f = _bumpy_grid(16)
    res = unwrap_chart(v, f, ChartOptions(boundary="RECTANGLE"))
    z = res.uv[..., 0] + 1j * res.uv[..., 1]
    zv = np.zeros(len(v), complex)
    zv[f] = z
    loop = tp.boundary_loops(f)[0]
    a = zv[np.roll(loop, 1)] - zv[loop]
    b = zv[np.roll(loop, -1)] - zv[loop]
    inner = np.mod(np.angle(a / b), 2 * np.pi)  # interior angle at each boundary vertex
    right = np.abs(inner - np.pi / 2) < 1e-6
    assert right.sum() == 4
    assert np.abs(inner[right] - np.pi / 2).max() < 1e-8
    assert np.abs(inner[~right] - np.pi).max() < 1e-8  # straight sides
    # the grid's own corners are found, and the first side lies on the x axis
    assert set(np.flatnonzero(np.isin(np.arange(len(v)), loop[right]))) == {0, 16, 272, 288}
    q = uv_quality(v[f], res.uv)
    assert q.flips == 0 and q.mean_qc < 1.02


def test_moebius_invariance_with_prescribed_boundary_angles():
    v, f = _bumpy_grid(12)
    centre, radius = np.array([0.7, 1.1, 2.5]), 1.8
    d = v - centre
    w = centre + radius**2 * d / np.einsum("nd,nd->n", d, d)[:, None]  # inversion (reverses orientation)
    rho = radius / np.linalg.norm(d, axis=1)  # |f(x) − f(y)| = ρ(x) ρ(y) |x − y|
    fw = f[:, ::-1]
    loop = tp.boundary_loops(f)[0]
    theta = np.full(len(v), 2 * np.pi)
    theta[loop] = np.pi
    theta[[0, 12, 168, 156]] = 0.5 * np.pi
    free = np.zeros(len(v), bool)
    r1 = solve_conformal(Triangulation.from_mesh(f, vertices=v), theta, free)
    r2 = solve_conformal(Triangulation.from_mesh(fw, vertices=w), theta, free)
    diff = r2.u - (r1.u - 2 * np.log(rho))
    assert np.std(diff) < 1e-8
    # length cross ratios (eq. 4) of every interior edge are preserved by the inversion
    def cross_ratios(pts, faces):
        t = Triangulation.from_mesh(faces, vertices=pts)
        e = t.interior_edges
        cl = t.corner_lam(np.zeros(len(pts)))
        f0, k0, f1, k1 = t.edge_face[e, 0], t.edge_corner[e, 0], t.edge_face[e, 1], t.edge_corner[e, 1]
        return np.sort(np.abs(0.5 * (cl[f0, (k0 + 1) % 3] - cl[f0, (k0 + 2) % 3] + cl[f1, (k1 + 1) % 3] - cl[f1, (k1 + 2) % 3])))
    # log |c| is flipped in sign by the orientation reversal; its magnitude is invariant
    assert np.abs(cross_ratios(v, f) - cross_ratios(w, fw)).max() < 1e-12


# --- topology: cut graphs -----------------------------------------------------------------


def test_sphere_is_slit_open_and_unwraps_without_flips():
    v, f = icosphere(3)
    res = unwrap_chart(v, f)
    assert res.topology == "closed sphere" and "slit" in res.cut_description
    q = uv_quality(v[f], res.uv)
    assert q.flips == 0 and q.degenerate == 0 and res.grad_inf < 1e-10
    # the slit is boundary with u = 0: its vertices keep u = 0
    assert np.abs(res.u[np.unique(res.cut_edges)]).max() == 0.0
    assert len(res.cones) == 0


def test_a_tiny_hole_is_slit_like_a_sphere():
    v, f = icosphere(3)
    holed = unwrap_chart(v, f[1:])  # one triangle missing: natural BC there alone has no flat metric
    assert "short boundary" in holed.cut_description and len(holed.cones) == 0
    sphere = unwrap_chart(v, f)
    assert holed.max_abs_u < 1.2 * sphere.max_abs_u < 3
    q = uv_quality(v[f[1:]], holed.uv)
    assert q.flips == 0 and q.degenerate == 0 and q.mean_qc < 1.1


def test_torus_is_flat_after_cutting_its_generators():
    v, f, _ = torus(2.0, 0.7, 48, 24)
    res = unwrap_chart(v, f)
    assert "2 generator loops" in res.cut_description
    # the torus has a flat metric: no boundary condition, u has zero mean, no cones
    assert abs(res.u.mean()) < 1e-12 and len(res.cones) == 0 and res.grad_inf < 1e-10
    q = uv_quality(v[f], res.uv)
    assert q.flips == 0 and q.degenerate == 0 and q.mean_qc < 1.06
    # the cut domain is one disk: the UV polygon closes up (opposite sides are translates)
    cut_v, cut_f = tp.split_triangles(f, tp.edge_keys(res.cut_edges[:, 0], res.cut_edges[:, 1], len(v)), len(v))[::-1]
    assert tp.surface_topology(cut_f).is_disk


def test_cut_graphs_make_disks():
    v, f, _ = torus(2.0, 0.7, 24, 12)
    cases = {"torus": (v, f), "torus with a hole": (v, f[1:])}
    s, sf = icosphere(3)
    cases["annulus"] = _compact(s, sf[(np.abs(s[sf][:, :, 2]) < 0.8).all(axis=1)])
    cases["sphere"] = (s, sf)
    for name, (vv, ff) in cases.items():
        keys, kind, desc = tp.cut_to_disk(vv, ff)
        split, _ = tp.split_triangles(ff, keys, len(vv))
        assert tp.surface_topology(split).is_disk, name
    assert tp.surface_topology(f).genus == 1 and tp.surface_topology(sf).genus == 0


# --- cones ------------------------------------------------------------------------------


def test_greedy_cones_reduce_the_scale_range():
    v, f = icosphere(3)
    plain = unwrap_chart(v, f)
    counted = unwrap_chart(v, f, ChartOptions(cone_mode="COUNT", cone_count=6))
    auto = unwrap_chart(v, f, ChartOptions(cone_mode="AUTO", cone_count=12, max_scale=0.6))
    assert len(counted.cones) == 6 and "6 cones" in counted.cut_description
    assert counted.max_abs_u < 0.5 * plain.max_abs_u
    assert auto.max_abs_u <= 0.6 and 1 <= len(auto.cones) <= 12
    for r in (counted, auto):
        q = uv_quality(v[f], r.uv)
        assert q.flips == 0 and q.degenerate == 0 and r.grad_inf < 1e-10
    qp, qc = uv_quality(v[f], plain.uv), uv_quality(v[f], counted.uv)
    assert qc.area_std < 0.5 * qp.area_std


def _solved_cap(level, z_max):
    v, f = _cap(level, z_max)
    bnd = np.zeros(len(v), bool)
    bnd[tp.boundary_halfedges(f).ravel()] = True
    tri = Triangulation.from_mesh(f, vertices=v)
    res = solve_conformal(tri, np.full(len(v), 2 * np.pi), bnd, tol=1e-13)
    H = en.cotan_matrix(res.triangulation.faces, en.triangle_cotangents(res.triangulation.corner_lam(res.u)),
                        len(v), scale=0.25)
    p = v[f]
    area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    return v, f, tri, bnd, res, H, area


def _with_cone(tri, bnd, u, c, value):
    fixed = bnd.copy()
    fixed[c] = True
    start = u.copy()
    start[c] = value
    return solve_conformal(tri, np.full(len(u), 2 * np.pi), fixed, u0=start, tol=1e-13).u


def test_cone_updates_equal_finite_differences_of_the_solution():
    # fixing u_c at (1 − ε) u_c moves the solution by ε · δu (cone_updates) to O(ε²)
    v, f, tri, bnd, res, H, _ = _solved_cap(3, 0.5)
    inner = np.flatnonzero(~bnd)
    picks = inner[[0, len(inner) // 3, np.argmin(res.u[inner])]]
    D = cn.cone_updates(res.u, bnd, picks, H, factorize_spd)
    assert np.allclose(D[picks, np.arange(3)], -res.u[picks], rtol=1e-12)  # δu_c = −u_c
    assert np.abs(D[bnd]).max() == 0.0
    eps = 1e-5
    for k, c in enumerate(picks):
        fd = (_with_cone(tri, bnd, res.u, c, (1 - eps) * res.u[c]) - res.u) / eps
        assert np.abs(fd - D[:, k]).max() < 1e-5 * np.abs(D[:, k]).max()  # measured 2–4e-7


def test_newton_factor_and_multi_cone_update_solve_the_linearised_cone_problem():
    v, f, tri, bnd, res, H, area = _solved_cap(3, 0.5)
    free = np.flatnonzero(~bnd)
    # the factor a solve returns is H_FF⁻¹ at the last Newton step's start, off by that (tiny) step
    b = np.random.default_rng(1).standard_normal(len(free))
    solve = factorize_spd(H[free][:, free])
    assert np.abs(res.factor(b) - solve(b)).max() < 1e-6 * np.abs(solve(b)).max()  # measured 4e-8
    inner = np.flatnonzero(~bnd)
    cones = inner[[0, len(inner) // 3, np.argmin(res.u[inner])]]
    cols = {}
    du = cn.multi_cone_update(res.u, bnd, cones, solve, cols)
    assert np.abs(res.u[cones] + du[cones]).max() < 1e-12  # u = 0 at every cone
    rest = np.setdiff1d(free, cones)
    assert np.abs((H @ du)[rest]).max() < 1e-9  # zero gradient of the quadratic model elsewhere
    assert np.abs(du[bnd]).max() == 0.0
    # one cone: the same as cone_updates; the cached columns are reused
    one = cn.multi_cone_update(res.u, bnd, cones[:1], solve, cols)
    assert np.allclose(one, cn.cone_updates(res.u, bnd, cones[:1], H, factorize_spd)[:, 0], atol=1e-10)
    # to first order the re-solve with all three cones: fixing u_C at (1 − ε) u_C moves u by ε δu
    eps = 1e-5
    fixed = bnd.copy()
    fixed[cones] = True
    start = res.u.copy()
    start[cones] *= 1 - eps
    fd = (solve_conformal(tri, np.full(len(v), 2 * np.pi), fixed, u0=start, tol=1e-13).u - res.u) / eps
    assert np.abs(fd - du).max() < 1e-5 * np.abs(du).max()


def test_chord_newton_converges_with_one_factorisation():
    v, f, tri, bnd, res, H, area = _solved_cap(3, 0.5)
    fixed = bnd.copy()
    c = int(np.argmin(res.u))
    fixed[c] = True
    start = res.u.copy()
    start[c] = 0.0
    exact = solve_conformal(tri, np.full(len(v), 2 * np.pi), fixed, u0=start, tol=1e-12)
    chord = solve_conformal(tri, np.full(len(v), 2 * np.pi), fixed, u0=start, tol=1e-12, chord=True)
    assert chord.converged and np.abs(chord.u - exact.u).max() < 1e-10
    assert chord.iterations >= exact.iterations  # linear against quadratic convergence


def test_factorize_spd_keeps_its_analysis_and_handles_a_singular_hessian():
    """factorize_spd solves eq. (10)'s Hessian as SuperLU does (1e-10), a kept SparseCholesky analyses a
    pattern once for every Newton Hessian on it, and a singular (semidefinite) matrix — the free Hessian
    of an unpinned disk, constants in its kernel — still gets a solve (SuperLU with the shift)."""
    import scipy.sparse.linalg as spla

    from solvers.sparse_cholesky import SparseCholesky, default_backend

    v, f, tri, bnd, res, H, area = _solved_cap(3, 0.5)
    interior = np.flatnonzero(~bnd)
    A = sp.csc_matrix(H)[interior][:, interior]
    b = np.random.default_rng(3).standard_normal(len(interior))
    expected = spla.splu(A).solve(b)
    chol = SparseCholesky() if default_backend() == "CHOLMOD" else None
    for scale in (1.0, 2.0, 0.5):  # same pattern, new values: one analysis
        x = factorize_spd(scale * A, chol)(b)
        assert np.abs(x - expected / scale).max() < 1e-10 * np.abs(expected / scale).max()
    if chol is not None:
        assert chol.analyses == 1 and chol.factorisations == 3
    singular = sp.csc_matrix(H)  # every vertex free: constants are in the kernel
    solve = factorize_spd(singular, chol)
    rhs = singular @ np.random.default_rng(4).standard_normal(singular.shape[0])  # in the range
    y = solve(rhs)
    assert np.all(np.isfinite(y)) and np.abs(singular @ y - rhs).max() < 1e-6 * np.abs(rhs).max()


def test_area_rule_predicts_the_re_solved_area_distortion(monkeypatch):
    # every interior vertex as a candidate: the first-order prediction against the full non-linear re-solve
    v, f, tri, bnd, res, H, area = _solved_cap(2, 0.4)
    inner = np.flatnonzero(~bnd)
    pred = cn.area_deviation(res.u[:, None] + cn.cone_updates(res.u, bnd, inner, H, factorize_spd), f, area)
    true = np.array([cn.area_deviation(_with_cone(tri, bnd, res.u, c, 0.0), f, area) for c in inner])
    before = cn.area_deviation(res.u, f, area)
    assert before > 0.5 and np.abs(pred - true).max() < 0.03 * before  # measured 0.013 of 0.53
    monkeypatch.setattr(cn, "AREA_CANDIDATE_SPACING", 0.0)
    c, p = cn.area_greedy_cone(res.u, bnd, ~bnd, H, f, area, v, factorize_spd, count=len(v))
    assert c == inner[np.argmin(pred)] and p == pytest.approx(pred.min(), rel=1e-12)
    assert true[np.searchsorted(inner, c)] <= true.min() + 0.01 * before
    # the argmax |u| cone (§5.1 literally) is the cap's centre; the area rule does at least as well
    c_max = cn.next_cone(res.u, ~bnd)
    assert true[np.searchsorted(inner, c)] <= true[np.searchsorted(inner, c_max)] + 1e-12


def _lobed_sphere():
    v, f = icosphere(3)
    r = 1 + 0.6 * np.maximum(v[:, 0], 0) ** 4 + 0.8 * np.maximum(-v[:, 1], 0) ** 4 + 0.5 * np.maximum(v[:, 2], 0) ** 6
    return v * r[:, None], f


def test_count_cones_by_area_beat_argmax_u_on_a_lobed_sphere():
    v, f = _lobed_sphere()
    out = {}
    for rule in ("MAX_U", "AREA"):
        r = unwrap_chart(v, f, ChartOptions(cone_mode="COUNT", cone_count=8, cone_rule=rule))
        q = uv_quality(v[f], r.uv)
        assert len(r.cones) == 8 and q.flips == 0 and q.degenerate == 0 and r.grad_inf < 1e-10
        # the rule's proxy, std of 2 ū_t, is the laid-out std of log(A_uv/A_3D) (measured to 0.3 %)
        p = v[f]
        area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
        assert cn.area_deviation(r.u, f, area) == pytest.approx(q.area_std, rel=0.01)
        out[rule] = q.area_std
    plain = uv_quality(v[f], unwrap_chart(v, f).uv).area_std
    # measured: 0.987 without cones, 0.216 (argmax |u|), 0.189 (area rule)
    assert out["AREA"] < 0.2 < out["MAX_U"] < 0.25 * plain
    with pytest.raises(ValueError):
        ChartOptions(cone_rule="NEAREST").check()


def test_quantised_cones_are_multiples_of_a_quarter_turn():
    v, f = _cap(3, 0.6)
    res = unwrap_chart(v, f, ChartOptions(cone_mode="COUNT", cone_count=3, quantize_cones=True))
    k = res.cone_angles / (np.pi / 2)
    assert len(k) == 3 and np.abs(k - np.round(k)).max() < 1e-12 and (np.round(k) >= 1).all()
    assert res.grad_inf < 1e-10 and uv_quality(v[f], res.uv).flips == 0
    # Gauss–Bonnet-consistent rounding (§6): the total is kept, the worst-rounded cone moves
    angles = np.array([1.2, 2.0, 2.9, 4.4])
    q = quantize_cone_angles(angles, total=4 * np.pi)
    assert q.sum() == pytest.approx(4 * np.pi) and np.all(np.abs(q - angles) <= np.pi / 2 + 1e-12)
    with pytest.raises(ValueError):
        quantize_cone_angles(angles, total=1.0)


# --- robustness: slivers, Ptolemy flips, repair ----------------------------------------------


def test_slivers_break_the_2008_method_but_not_the_unwrap():
    v, f = sliver_mesh(eps=5e-3)
    assert (np.degrees(geometry.corner_angles(v, f)).max(axis=1) > 170).sum() > 100
    old = unwrap_chart(v, f, ChartOptions(flips="NEVER", repair=False))
    q_old = uv_quality(v[f], old.uv)
    assert q_old.flips + q_old.degenerate > 0  # the 2008 method alone folds the map
    new = unwrap_chart(v, f)
    q = uv_quality(v[f], new.uv)
    assert new.grad_inf < 1e-10 and new.repair.bad_before > 0 and new.repair.bad_after == 0
    assert q.flips == 0 and q.degenerate == 0 and q.mean_qc < 1.05


def test_ptolemy_flips_when_the_2008_method_stalls():
    v, f = sliver_mesh(eps=1e-3)  # 179.9° angles: Newton on the 2008 energy stalls at its kinks
    tri = Triangulation.from_mesh(f, vertices=v)
    bnd = np.zeros(len(v), bool)
    bnd[tp.boundary_halfedges(f).ravel()] = True
    stalled = solve_conformal(tri, np.full(len(v), 2 * np.pi), bnd, flips="NEVER", max_iter=60)
    assert not stalled.converged and stalled.grad_inf > 1e-6
    res = unwrap_chart(v, f)
    q = uv_quality(v[f], res.uv)
    assert res.ptolemy_flips > 0 and res.grad_inf < 1e-10
    assert q.flips == 0 and q.degenerate == 0


def test_delaunay_energy_converges_with_valid_triangles():
    v, f = sliver_mesh(eps=1e-3, interior_only=True)
    tri = Triangulation.from_mesh(f, vertices=v)
    bnd = np.zeros(len(v), bool)
    bnd[tp.boundary_halfedges(f).ravel()] = True
    res = solve_conformal(tri, np.full(len(v), 2 * np.pi), bnd, flips="ALWAYS")
    assert res.converged and res.iterations <= 20 and res.min_angle > 1e-3
    assert res.triangulation.delaunay_defect(res.u).max() <= 1e-12
    z, spread = corners_to_vertices(res.triangulation.faces, layout_corners(res.triangulation, res.u), len(v))
    assert spread.max() < 1e-9 * np.ptp(z.real)
    assert not bad_triangles(res.triangulation.faces, z).any()  # the intrinsic triangulation lays out valid


def test_mean_value_weights_are_positive_with_linear_precision():
    """Floater's mean-value weights: positive on every edge, and on a planar mesh each interior vertex is the
    weighted mean of its neighbours, Σ_j w_ij (p_j − p_i) = 0 (linear precision) — on an irregular grid too."""
    from solvers.conformal.repair import mean_value_weights
    from solvers.conformal.topology import boundary_halfedges

    v, f = grid_disk(8, 1.0)
    rng = np.random.default_rng(2)
    interior = np.ones(len(v), bool)
    interior[boundary_halfedges(f).ravel()] = False
    v[interior, :2] += 0.03 * rng.uniform(-1, 1, (interior.sum(), 2))
    W = mean_value_weights(v, f)
    assert W.nnz and W.data.min() > 0
    assert ((W > 0) != (W.T > 0)).nnz == 0  # the same neighbours both ways
    residual = W @ v - np.asarray(W.sum(axis=1)).ravel()[:, None] * v
    assert np.abs(residual[interior]).max() <= 1e-12


def _folded_grid():
    """A 10 × 10 grid disk laid out as itself with a 5 × 5 block of interior vertices turned by 180° about its
    centre: a fold of 16 triangles."""
    v, f = grid_disk(10, 1.0)
    z = v[:, 0] + 1j * v[:, 1]
    block = np.array([i * 11 + j for i in range(3, 8) for j in range(3, 8)])
    z[block] = 2 * z[block].mean() - z[block]
    return v, f, z


def _without_star_projection(monkeypatch):
    """Stage 1 of the repair (projection into the stars' kernels) made to fail, as on folds whose stars have no
    kernel, so that the later stages run."""
    import solvers.conformal.repair as repair

    monkeypatch.setattr(repair, "_kernel_projection", lambda faces, z, movable, **kw: z.copy())


def test_repair_resolves_a_fold_by_a_mean_value_region_solve(monkeypatch):
    """Where projecting into the stars does not unfold it, the mean-value (Tutte) re-solve of a region grown
    around the fold does, holding the boundary and every vertex outside the region in place."""
    from solvers.conformal.topology import boundary_halfedges

    v, f, z = _folded_grid()
    z1, rep1 = repair_uv(v, f, z)
    assert rep1.bad_after == 0 and bad_triangles(f, z1).sum() == 0  # the star projection alone does it here
    _without_star_projection(monkeypatch)
    z2, rep = repair_uv(v, f, z)
    assert rep.bad_before == bad_triangles(f, z).sum() >= 8 and not rep.fallback and rep.rings >= 1
    assert bad_triangles(f, z2).sum() == 0
    boundary = np.unique(boundary_halfedges(f).ravel())
    assert np.array_equal(z2[boundary], z[boundary])
    moved = np.abs(z2 - z) > 0
    assert 0 < moved.sum() <= rep.moved_vertices  # (a freed vertex may stay where it was)
    assert rep.max_displacement == pytest.approx(np.abs(z2 - z).max())
    assert "0 left" in rep.describe()


def test_repair_falls_back_to_a_circle_tutte_embedding(monkeypatch):
    """With no region growth allowed (max_rings=0) after the stars failed, the island is re-embedded with its
    boundary on a circle of its own perimeter, spaced by arc length (Floater 1997: injective for a disk) — no
    bad triangle, reported."""
    from solvers.conformal.topology import boundary_loops

    v, f, z = _folded_grid()
    _without_star_projection(monkeypatch)
    z2, rep = repair_uv(v, f, z, max_rings=0)
    assert rep.fallback and rep.rings == -1 and rep.bad_after == 0 and rep.moved_vertices == len(z)
    assert bad_triangles(f, z2).sum() == 0
    loop = max(boundary_loops(f), key=len)
    perimeter = np.abs(z[np.roll(loop, -1)] - z[loop]).sum()
    assert np.allclose(np.abs(z2[loop] - z2[loop].mean()), perimeter / (2 * np.pi), rtol=1e-9)
    steps = np.abs(z2[np.roll(loop, -1)] - z2[loop])
    assert np.allclose(steps / steps.sum(), np.abs(z[np.roll(loop, -1)] - z[loop]) / perimeter, atol=1e-3)
    assert "circle-boundary Tutte fallback" in rep.describe()


def test_repair_unfolds_a_flipped_vertex():
    v, f = grid_disk(8, 1.0)
    z = v[:, 0] + 1j * v[:, 1]
    z[40] += 0.3 + 0.2j  # drag an interior vertex across its neighbours
    assert bad_triangles(f, z).sum() >= 2
    z2, rep = repair_uv(v, f, z)
    assert rep.bad_before >= 2 and rep.bad_after == 0 and not rep.fallback
    assert bad_triangles(f, z2).sum() == 0
    true = v[40, 0] + 1j * v[40, 1]
    assert abs(z2[40] - true) < 0.6 * abs(z[40] - true)  # moved back, just far enough to unfold
    moved = np.abs(z2 - z) > 0
    star = np.unique(f[(f == 40).any(axis=1)])
    assert set(np.flatnonzero(moved)) <= set(star)  # only the offending vertex and its ring move
