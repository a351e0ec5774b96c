"""Willmore fairing (course notes ch. 5 §7, App. C): energy, gradient, the prefactored inexact Newton solver."""

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from mesh_factory import grid_disk, icosphere, random_rotation, torus
from solvers import curvature, measures
from solvers import geometry as geo
from solvers import hinges as hg
from solvers import willmore as wm
from solvers.mesh_checks import MeshError


def _radial_noise(level=3, amp=0.2, seed=0):
    """Icosphere with noise along the normals, ``amp`` in mean edge lengths."""
    v, f = icosphere(level)
    rng = np.random.default_rng(seed)
    hbar = geo.mean_edge_length(v, f)
    return v + amp * hbar * rng.standard_normal(len(v))[:, None] * v, f


def _radius_spread(x):
    """Std of the distances to the least-squares sphere's centre, over their mean (radius std / R)."""
    a = np.column_stack([2 * x, np.ones(len(x))])
    centre = np.linalg.lstsq(a, np.einsum("ij,ij->i", x, x), rcond=None)[0][:3]
    r = np.linalg.norm(x - centre, axis=1)
    return r.std() / r.mean()


def _flat_cap(level=4, cap_degrees=30.0):
    """Unit icosphere whose cap (polar angle < 30°) is flattened onto the plane of its rim."""
    v, f = icosphere(level)
    cap = v[:, 2] > np.cos(np.radians(cap_degrees))
    rim = np.zeros(len(v), bool)
    touches = cap[f].any(axis=1)
    rim[f[touches].ravel()] = True
    rim &= ~cap
    x = v.copy()
    x[cap, 2] = v[rim, 2].mean()
    return x, f, cap


# --- energy and gradient ---------------------------------------------------------------


def test_fast_kernel_matches_the_per_hinge_reference():
    v, f = _radial_noise(level=2, amp=0.5)
    h = hg.hinge_stencils(f, len(v))
    g = hg.hinge_geometry(v, h)
    ratio = g.edge_length**2 / g.area
    energy_ref = float(np.sum(3 * ratio * g.one_minus_cos))
    per_vertex = (3 * g.one_minus_cos)[:, None, None] * hg.edge_area_ratio_gradients(g)
    per_vertex += (3 * ratio * g.sin_theta)[:, None, None] * hg.dihedral_angle_gradients(g)
    grad_ref = hg.scatter_hinge_vectors(h, per_vertex)
    energy, grad = wm.hinge_bending_gradient(v, f)
    assert energy == pytest.approx(energy_ref, rel=1e-13)
    assert wm.hinge_bending_energy(v, f) == pytest.approx(energy_ref, rel=1e-13)
    assert np.abs(grad - grad_ref).max() <= 1e-12 * np.abs(grad_ref).max()


@pytest.mark.parametrize("mesh", ["sphere", "open"])
def test_gradient_matches_finite_differences(mesh):
    if mesh == "sphere":
        v, f = _radial_noise(level=1, amp=1.0)
    else:
        v, f = grid_disk(4, 1.0, z_func=lambda x, y: 0.2 * np.sin(3 * x) * np.cos(2 * y))
        v[:, :2] += np.random.default_rng(2).uniform(-0.03, 0.03, (len(v), 2))
    _, grad = wm.hinge_bending_gradient(v, f)
    eps = 1e-6
    fd = np.zeros_like(v)
    for i in range(len(v)):
        for d in range(3):
            vp, vm = v.copy(), v.copy()
            vp[i, d] += eps
            vm[i, d] -= eps
            fd[i, d] = (wm.hinge_bending_energy(vp, f) - wm.hinge_bending_energy(vm, f)) / (2 * eps)
    assert np.abs(grad - fd).max() <= 1e-6 * np.abs(fd).max()


def test_q_matrix_is_the_hessian_of_the_fairing_energy_at_a_flat_state():
    """The solver's energy (current |e|²/A) has Q̄ as its normal Hessian at a flat rest state (ch. 5 §5–7)."""
    v, f = grid_disk(4)
    v[:, :2] += np.random.default_rng(1).uniform(-0.03, 0.03, (len(v), 2))
    h = hg.hinge_stencils(f, len(v))
    q = hg.assemble_q_matrix(h, hg.hinge_k_vectors(hg.hinge_cotangents(v, f, h)), hg.hinge_areas(v, f, h)).toarray()
    eps = 1e-5
    hess = np.zeros((len(v), len(v)))
    for i in range(len(v)):
        xp, xm = v.copy(), v.copy()
        xp[i, 2] += eps
        xm[i, 2] -= eps
        hess[:, i] = (wm.hinge_bending_gradient(xp, f)[1][:, 2] - wm.hinge_bending_gradient(xm, f)[1][:, 2]) / (2 * eps)
    assert np.abs(hess - q).max() <= 1e-6 * np.abs(q).max()


def test_energy_is_invariant_under_rigid_motions_and_uniform_scaling():
    v, f = _radial_noise(level=2, amp=0.5)
    e, g = wm.hinge_bending_gradient(v, f)
    R = random_rotation(3)
    e_rigid, g_rigid = wm.hinge_bending_gradient(v @ R.T + [4.0, -1.0, 2.5], f)
    assert e_rigid == pytest.approx(e, rel=1e-11)
    assert np.allclose(g_rigid, g @ R.T, atol=1e-9 * np.abs(g).max())
    for s in (1e-3, 1e3):
        e_s, g_s = wm.hinge_bending_gradient(v * s, f)
        assert e_s == pytest.approx(e, rel=1e-9)
        assert np.allclose(g_s * s, g, atol=1e-9 * np.abs(g).max())
    # ∇E is orthogonal to translations, rotations and scaling (rigid and scale invariance)
    assert np.abs(g.sum(axis=0)).max() < 1e-10 * np.abs(g).max()
    assert np.abs(np.cross(v, g).sum(axis=0)).max() < 1e-10 * np.abs(g).max()
    assert abs(np.sum(v * g)) < 1e-10 * np.abs(g).max()


def test_willmore_functional_sphere_torus_disk():
    v, f = icosphere(4)
    w4 = wm.willmore_functional(v, f)
    assert w4 == pytest.approx(-0.015, abs=5e-4)  # slightly negative on a discrete icosphere, reported as is
    w5 = wm.willmore_functional(*icosphere(5))
    assert abs(w5) < abs(w4) / 3  # → 0 for a round sphere (∫H² → 4π)
    vt, ft, _ = torus(np.sqrt(2), 1.0, 64, 32)  # the Willmore torus: ∫H² = 2π², χ = 0
    assert wm.willmore_functional(vt, ft) == pytest.approx(2 * np.pi**2, rel=0.01)
    vd, fd = grid_disk(6)
    assert wm.willmore_functional(vd, fd) == pytest.approx(-2 * np.pi, abs=1e-12)  # boundary term included
    # the hinge energy is a different, triangulation-dependent number (never shown as W)
    assert wm.hinge_bending_energy(v, f) / (4 * np.pi) == pytest.approx(2.0, abs=0.05)


def test_willmore_functional_equals_its_definition_from_the_curvature_module():
    """The fused one-pass W equals ∫H² dA − Σ K_i A_i built from curvature.mean_curvature,
    geometry.mixed_voronoi_areas and curvature.angle_defects, on closed, open, obtuse and noisy meshes."""
    rng = np.random.default_rng(3)
    v, f = grid_disk(12)
    v = v + 0.02 * rng.standard_normal(v.shape)  # open, irregular, obtuse triangles
    v[:, 2] += 0.3 * v[:, 0] ** 2
    vt, ft, _ = torus(2.0, 0.7, 24, 12)
    cases = [icosphere(3), (vt, ft), (v, f)]
    vi, fi = icosphere(2)
    cases.append((vi + 0.05 * rng.standard_normal(vi.shape), fi))
    for v, f in cases:
        h = curvature.mean_curvature(v, f)
        ref = float(np.sum(h * h * geo.mixed_voronoi_areas(v, f)) - np.sum(curvature.angle_defects(v, f)))
        assert abs(wm.willmore_functional(v, f) - ref) <= 1e-12 * max(1.0, abs(ref))
    # an unreferenced vertex contributes nothing
    v, f = icosphere(2)
    extra = np.vstack([v, [[5.0, 5.0, 5.0]]])
    assert abs(wm.willmore_functional(extra, f) - wm.willmore_functional(v, f)) < 1e-12


def test_constraint_gradients_match_finite_differences():
    v, f = _radial_noise(level=1, amp=0.5)
    eps = 1e-6
    for fun, grad in ((measures.enclosed_volume, wm.volume_gradient), (measures.surface_area, wm.area_gradient)):
        g = grad(v, f)
        for i in (0, 5, 17):
            for d in range(3):
                vp, vm = v.copy(), v.copy()
                vp[i, d] += eps
                vm[i, d] -= eps
                assert g[i, d] == pytest.approx((fun(vp, f) - fun(vm, f)) / (2 * eps), abs=1e-7)
    assert np.allclose(wm.area_gradient(v, f), geo.cotan_laplacian(v, f) @ v, atol=1e-12)


# --- the solver --------------------------------------------------------------------------


def test_fairing_is_scale_invariant():
    v, f = _radial_noise(level=2, amp=0.5)
    base = wm.willmore_fair(v, f, steps=5, step_size=2.0, tolerance=0).positions
    for s in (1e-3, 1e3):
        scaled = wm.willmore_fair(v * s, f, steps=5, step_size=2.0, tolerance=0).positions
        assert np.abs(scaled / s - base).max() <= 1e-9
    # a smooth input takes the tangential regulariser from the first step (pre-relaxation included)
    v, f = icosphere(3)
    smooth = wm.WillmoreFairing(v, f, tolerance=0)
    base = smooth.run(5).positions
    assert smooth.projecting and np.abs(base - v).max() > 1e-3
    for s in (1e-3, 1e3):
        scaled = wm.willmore_fair(v * s, f, steps=5, tolerance=0).positions
        assert np.abs(scaled / s - base).max() <= 1e-9


def test_icosphere_neither_shrinks_nor_grows():
    """Unlike mean-curvature flow, Willmore flow leaves a sphere where it is (no size constraint here).

    "Moves along its normals" is read as the normal motion of the surface, for a sphere centred at the
    origin the change of |x|: vertices also slide *along* the sphere by design (the tangential
    regulariser moves them by up to 0.03 R), and a slide by t changes (x − v)·v by −t²/2 without
    moving the surface.
    """
    v, f = icosphere(4)
    valence = np.bincount(f.ravel())
    solver = wm.WillmoreFairing(v, f, step_size=1.0, preserve="NONE", tolerance=0)
    for _ in range(10):
        x = solver.step()
    radial = np.linalg.norm(x, axis=1) - 1  # R = 1
    assert abs(radial.mean()) < 1e-4  # the bar, for the surface as a whole; measured −1.7e-5
    assert np.abs(x.mean(axis=0)).max() < 1e-12
    # Per vertex the hinge energy's minimiser is not exactly round on this triangulation: the 12
    # valence-5 vertices move most. Measured 3.9e-4 with the regulariser, 4.6e-3 without (RELAX);
    # the floor for this energy is ≈ 1.2e-4 (10 steps from the layout that minimises E over all
    # layouts of the sphere), so a per-vertex 1e-4 is out of reach at 2,562 vertices.
    assert np.abs(radial).max() < 1e-3
    assert np.abs(radial[valence == 5]).max() == pytest.approx(np.abs(radial).max())
    relax = wm.WillmoreFairing(v, f, step_size=1.0, preserve="NONE", tolerance=0, tangential="RELAX")
    for _ in range(10):
        y = relax.step()
    assert np.abs(np.linalg.norm(y, axis=1) - 1).max() > 5 * np.abs(radial).max()
    # implicit cotan-Laplacian smoothing of the same h shrinks the same sphere visibly
    h = geo.mean_edge_length(v, f) ** 2
    y = v.copy()
    for _ in range(10):
        m = sp.diags(geo.mixed_voronoi_areas(y, f))
        y = spla.spsolve((m + h * geo.cotan_laplacian(y, f)).tocsc(), m @ y)
    assert 1 - np.linalg.norm(y, axis=1).mean() > 100 * abs(radial.mean())


def test_icosphere_defect_vanishes_with_the_edge_length():
    """The per-vertex motion of the valence-5 vertices is a discretisation defect of the hinge energy: it falls
    at least linearly with the mean edge length, and the issue's per-vertex 1e-4·R holds from the 6×-subdivided
    icosahedron on. Measured max |Δ|x|| over 10 default steps: 1.2e-3, 4.6e-4, 2.4e-4, 7.8e-5 at 642, 2,562,
    10,242 and 40,962 vertices (mean −6e-5 … −9e-7)."""
    worst = []
    for level in (4, 5, 6):
        v, f = icosphere(level)
        solver = wm.WillmoreFairing(v, f, step_size=1.0, preserve="NONE", tolerance=0)
        for _ in range(10):
            x = solver.step()
        worst.append(np.abs(np.linalg.norm(x, axis=1) - 1).max())
    assert worst[2] < 1e-4, worst  # R = 1
    assert worst[0] / worst[2] > 4.0, worst  # the edge length halves twice: ≥ first order


def test_regularizer_slides_along_the_sphere_and_lowers_the_energy():
    """The tangential regulariser re-lays the vertices out in the surface: second-order off it, E lower."""
    v, f = icosphere(4)
    solver = wm.WillmoreFairing(v, f, preserve="NONE")
    solver.prepare()
    x = solver._x
    move = solver._regularizer(x, solver._vertex_normals(x), 50)
    y = x + move
    assert np.abs(move).max() > 0.01  # R = 1, mean edge 0.077: a real re-layout
    assert np.abs(np.linalg.norm(y, axis=1) - 1).max() < 2e-4  # on the sphere to second order
    assert solver._kernel.energy(y) < solver._kernel.energy(x) - 0.2  # measured 25.51 → 25.2
    # only free, interior vertices move
    v2, f2 = grid_disk(8, 1.0, z_func=lambda a, b: 0.1 * a * b)
    pins = np.zeros(len(v2), bool)
    pins[:5] = True
    s2 = wm.WillmoreFairing(v2, f2, fixed=pins)
    s2.prepare()
    m2 = s2._regularizer(s2._x, s2._vertex_normals(s2._x), 10)[s2._rank]
    held = pins | curvature.boundary_vertex_mask(f2, len(v2))
    assert np.all(m2[held] == 0) and np.abs(m2[~held]).max() > 0


@pytest.mark.parametrize("amp, seed, tolerance", [(0.1, 1, 1e-6), (0.1, 2, 1e-6), (0.2, 3, 1e-7)])
def test_perturbed_icosphere_converges_to_a_sphere(amp, seed, tolerance):
    """Radius std about the least-squares centre at c = 1, run until the early stop.

    With the default tolerance (1e-6) for noise of 0.1 mean edge lengths. Stronger noise (0.2) leaves an
    ellipsoidal (l = 2) residual that the flow removes slowly (its energy is tiny, and without a mass
    matrix low modes decay at a rate ∝ h̄²): the default early stop ends at 0.96e-3 / 1.15e-3 (seeds 0 / 3);
    run on to a 1e-7 relative change per step it reaches 0.71e-3.
    """
    x0, f = _radial_noise(level=4, amp=amp, seed=seed)
    result = wm.willmore_fair(x0, f, steps=200, step_size=1.0, tolerance=tolerance)
    assert result.converged and result.steps < 100  # settles (measured 28, 33, 90 steps)
    assert abs(result.willmore_after) < 0.05  # from W ≥ 100 (measured −0.015)
    assert result.willmore_before > 50
    # From 7.6e-3 (0.1) to 7.4e-4 / 4.4e-4 / 7.1e-4. Without the tangential regulariser (RELAX) it
    # stops at 1.4–1.5e-3: the hinge energy's minimiser on the icosphere's own layout is 1.2–1.5e-3
    # off round (levels 3–5); on an evened-out layout it is round to 5e-5.
    assert _radius_spread(result.positions) < 1e-3
    assert result.volume_change == pytest.approx(0, abs=1e-9)
    if seed == 1:  # at the default of 20 steps it is already there (measured 7.6e-4)
        assert _radius_spread(wm.willmore_fair(x0, f, steps=20).positions) < 1e-3
        relax = wm.willmore_fair(x0, f, steps=200, step_size=1.0, tangential="RELAX")
        assert _radius_spread(relax.positions) > 1.2e-3


@pytest.mark.parametrize("amp, seed", [(0.1, 1), (0.1, 2), (0.2, 0), (0.2, 1), (0.2, 3)])
def test_perturbed_icosphere_converges_to_a_sphere_with_the_adaptive_step(amp, seed):
    """Run to the minimiser with the adaptive step and the default early stop (1e-6): every case settles in
    at most 20 steps at a radius std of 1.3–2.6e-4 (the fixed step stops at 4.4e-4 … 1.44e-3 after 28–53
    steps: the slow ellipsoidal mode), W at the icosphere's own −0.0147, the volume kept."""
    x0, f = _radial_noise(level=4, amp=amp, seed=seed)
    result = wm.willmore_fair(x0, f, steps=200, step_size=1.0, adaptive_step=True)
    assert result.converged and result.steps <= 20
    assert _radius_spread(result.positions) < 3e-4
    assert result.willmore_after == pytest.approx(-0.0147, abs=2e-3)
    assert result.volume_change == pytest.approx(0, abs=1e-9)


def test_ten_steps_reach_low_energy():
    x0, f = _radial_noise(level=4, amp=0.2)
    solver = wm.WillmoreFairing(x0, f, step_size=1.0)
    assert solver.willmore_before > 300
    solver.run(10)
    assert solver.steps_done == 10 and solver.factorizations == 1
    assert solver.willmore < 0.1  # measured 0.02


def test_energy_is_monotone_with_the_line_search():
    x0, f = _radial_noise(level=3, amp=0.5)
    solver = wm.WillmoreFairing(x0, f, step_size=10.0, tolerance=0)
    solver.run(25)
    energies = np.array(solver.energy_history)
    assert len(energies) == 26
    assert np.all(np.diff(energies) <= 0)
    assert energies[-1] < 0.1 * energies[0]
    # the smooth path (pre-relaxation, then normal steps with the tangential regulariser)
    v, f = icosphere(3)
    smooth = wm.WillmoreFairing(v, f, step_size=10.0, tolerance=0)
    smooth.run(25)
    assert smooth.projecting and len(smooth.energy_history) == 26
    assert np.all(np.diff(smooth.energy_history) <= 0)


@pytest.mark.parametrize("step_size", [0.2, 100.0])
def test_volume_constraint_holds(step_size):
    x0, f = _radial_noise(level=3, amp=0.5)
    v0 = measures.enclosed_volume(x0, f)
    solver = wm.WillmoreFairing(x0, f, step_size=step_size, tolerance=0)
    for x in solver.iter_frames(8):
        assert measures.enclosed_volume(x, f) == pytest.approx(v0, rel=1e-9)
    free = wm.willmore_fair(x0, f, steps=8, step_size=step_size, preserve="NONE", tolerance=0)
    assert abs(free.volume_change) > 1e-3  # without the constraint the size drifts
    area = wm.willmore_fair(x0, f, steps=8, step_size=step_size, preserve="AREA", tolerance=0)
    assert area.area_change == pytest.approx(0, abs=1e-9)


def test_open_mesh_volume_falls_back_to_area_when_the_boundary_is_free():
    v, f = grid_disk(10, 1.0, z_func=lambda x, y: 0.08 * np.sin(7 * x) * np.sin(5 * y))
    pins = np.zeros(len(v), bool)
    pins[[0, 10]] = True  # two corners held: the rest of the boundary moves
    solver = wm.WillmoreFairing(v, f, step_size=1.0, fixed=pins)
    assert solver.preserve == "AREA" and solver.constrained
    assert any("area is kept" in w for w in solver.warnings)
    result = solver.run(10)
    assert result.area_change == pytest.approx(0, abs=1e-8)
    assert np.array_equal(result.positions[pins], v[pins])


def test_fixed_vertices_do_not_move_and_hold_the_size():
    v, f = _radial_noise(level=3, amp=0.5)
    fixed = v[:, 2] < -0.3
    result = wm.willmore_fair(v, f, steps=10, step_size=2.0, fixed=fixed)
    assert np.array_equal(result.positions[fixed], v[fixed])  # exactly
    assert np.abs(result.positions[~fixed] - v[~fixed]).max() > 1e-3
    assert result.preserve == "NONE" and "not constrained" in result.notes[0]


def test_open_mesh_keeps_its_boundary_and_is_not_bulged():
    v, f = grid_disk(16, 1.0)
    rng = np.random.default_rng(0)
    boundary = curvature.boundary_vertex_mask(f, len(v))
    noisy = v.copy()
    noisy[~boundary, 2] += 0.2 / 16 * rng.standard_normal((~boundary).sum())
    result = wm.willmore_fair(noisy, f, steps=30, step_size=1.0)
    assert np.array_equal(result.positions[boundary], noisy[boundary])
    assert np.abs(result.positions[:, 2]).max() < 0.1 * np.abs(noisy[:, 2]).max()  # flat again
    assert result.preserve == "NONE"  # the fixed boundary holds the size: no fixed-area bulge
    assert not result.warnings and "not constrained" in result.notes[0]


def test_hole_filling_with_two_fixed_rings_is_round():
    x, f, cap = _flat_cap(level=4)
    result = wm.willmore_fair(x, f, steps=200, step_size=3.0, fixed=~cap)
    error = np.abs(np.linalg.norm(result.positions[cap], axis=1) - 1).max()
    assert np.abs(np.linalg.norm(x[cap], axis=1) - 1).max() > 0.14
    assert result.converged
    assert error < 0.002  # measured 0.0006 (0.0016 without the tangential regulariser); biharmonic: 0.012
    lap = geo.cotan_laplacian(x, f)
    bilap = (lap @ sp.diags(1 / geo.mixed_voronoi_areas(x, f)) @ lap).tocsr()
    free, held = np.flatnonzero(cap), np.flatnonzero(~cap)
    y = x.copy()
    y[free] = spla.spsolve(bilap[free][:, free].tocsc(), -bilap[free][:, held] @ x[held])
    assert np.abs(np.linalg.norm(y[cap], axis=1) - 1).max() > 5 * error


def test_early_stop_and_iter_frames():
    x0, f = _radial_noise(level=3, amp=0.2)
    solver = wm.WillmoreFairing(x0, f, step_size=1.0, tolerance=1e-5)
    frames = list(solver.iter_frames(500))
    assert solver.converged and 0 < len(frames) == solver.steps_done < 500
    assert np.array_equal(frames[-1], solver.positions)
    assert list(solver.iter_frames(5)) == []  # nothing left to do
    # without the early stop the cap is honoured
    solver = wm.WillmoreFairing(x0, f, step_size=1.0, tolerance=0)
    assert len(list(solver.iter_frames(7))) == 7


def test_tangential_modes():
    v, f = icosphere(3)
    rng = np.random.default_rng(4)
    x0 = v + 0.05 * rng.standard_normal(v.shape)  # tangential and normal noise
    # NORMAL: every update is along the vertex normals at the start of the step
    solver = wm.WillmoreFairing(x0, f, step_size=1.0, tangential="NORMAL", preserve="NONE")
    before = solver.positions
    normals = geo.vertex_normals(before, f)
    after = solver.step()
    move = after - before
    tangential = move - np.einsum("ij,ij->i", move, normals)[:, None] * normals
    assert np.abs(tangential).max() < 1e-12 * np.abs(move).max() + 1e-15
    # On tangential noise, normal-only motion turns the irregular triangulation into bumps; RELAX does not
    relax = wm.WillmoreFairing(x0, f, step_size=1.0, tangential="RELAX")
    relax.run(40)
    normal = wm.WillmoreFairing(x0, f, step_size=1.0, tangential="NORMAL")
    normal.run(40)
    assert relax.willmore < 0.05 * normal.willmore  # measured 0.43 against 31
    regularize = wm.WillmoreFairing(x0, f, step_size=1.0, tangential="REGULARIZE")
    regularize.run(40)
    assert regularize.willmore < relax.willmore  # measured 0.25: the free phase, then the regulariser
    # Settling: on a clean icosphere RELAX stops after a few steps, FREE keeps creeping tangentially
    relax = wm.WillmoreFairing(v, f, step_size=1.0, tangential="RELAX")
    relax.run(150)
    free = wm.WillmoreFairing(v, f, step_size=1.0, tangential="FREE")
    free.run(150)
    assert relax.converged and relax.projecting and relax.steps_done < 20  # measured 5
    regularize = wm.WillmoreFairing(v, f, step_size=1.0)  # the default, REGULARIZE: settles too
    regularize.run(150)
    assert regularize.converged and regularize.projecting and regularize.steps_done < 20  # measured 7
    assert not free.converged and free.steps_done == 150


def test_newton_iterations_approach_the_backward_euler_step():
    x0, f = _radial_noise(level=2, amp=0.1)
    residuals = []
    for iterations in (1, 2, 4):
        solver = wm.WillmoreFairing(x0, f, step_size=0.2, preserve="NONE", tangential="FREE", max_move=0,
                                    line_search=False, tolerance=0, newton_iterations=iterations)
        y = solver.step()
        _, grad = wm.hinge_bending_gradient(y, f)
        residuals.append(np.abs(y - x0 + solver.h * grad).max())  # G(y) of backward Euler
    assert residuals[2] < residuals[1] < residuals[0]


def test_refactorisation_options():
    x0, f = _radial_noise(level=3, amp=0.5)
    every = wm.WillmoreFairing(x0, f, step_size=1.0, tolerance=0, refactor_every=3)
    every.run(9)
    assert every.factorizations == 3
    drift = wm.WillmoreFairing(x0, f, step_size=1.0, tolerance=0, refactor_drift=1e-6)
    drift.run(3)
    assert drift.factorizations == 3
    never = wm.WillmoreFairing(x0, f, step_size=1.0, tolerance=0)
    never.run(9)
    assert never.factorizations == 1
    assert abs(every.willmore - never.willmore) < 0.5 * never.willmore_before


def test_bad_input_is_rejected_before_any_state():
    v, f = icosphere(1)
    with pytest.raises(ValueError, match="positive"):
        wm.WillmoreFairing(v, f, step_size=0)
    with pytest.raises(ValueError, match="preserve"):
        wm.WillmoreFairing(v, f, preserve="MASS")
    with pytest.raises(ValueError, match="every vertex is fixed"):
        wm.WillmoreFairing(v, f, fixed=np.ones(len(v), bool))
    bad = v.copy()
    bad[3] = np.nan
    with pytest.raises(MeshError, match="NaN"):
        wm.WillmoreFairing(bad, f)
    fan = np.array([[0, 1, 2], [0, 2, 3], [0, 2, 4]])  # edge (0, 2) in three faces
    with pytest.raises(MeshError, match="non-manifold"):
        wm.WillmoreFairing(np.random.default_rng(0).standard_normal((5, 3)), fan)
    flat = v.copy()
    flat[f[0]] = flat[f[0][0]]
    with pytest.raises(MeshError):
        wm.WillmoreFairing(flat, f)
    with pytest.raises(MeshError, match="no faces"):
        wm.WillmoreFairing(v, np.zeros((0, 3), int))


def test_loose_vertices_stay_and_result_reports():
    v, f = _radial_noise(level=2, amp=0.3)
    v = np.vstack([v, [[5.0, 5.0, 5.0]]])
    result = wm.willmore_fair(v, f, steps=5)
    assert np.array_equal(result.positions[-1], v[-1])
    assert any("loose" in w for w in result.warnings)
    assert result.willmore_after < result.willmore_before
    assert result.hinge_energy_after < result.hinge_energy_before
    assert result.factor_time > 0 and result.step_time > 0 and result.steps == 5
