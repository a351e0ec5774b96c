"""The 2D / surface simplicial fluid (solvers/fluid/surface.py, ch. 9 §4–5) and the validation benchmark's functions."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from solvers.dec import periodic_triangle_grid, triangle_vectors_from_fluxes, circumcenters, simplex_corners
from solvers.fluid.advection import backtrace, loop_circulation
from solvers.fluid.surface import SurfaceFlowSimulation, SurfaceFluid, disc_mesh

ROOT = Path(__file__).resolve().parents[2]


def _bench():
    spec = importlib.util.spec_from_file_location("smoke_validation", ROOT / "benchmarks" / "smoke_validation.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def gaussian(center=(0.2, -0.1), sigma=0.3, amp=3.0):
    def omega(x):
        r2 = (x[:, 0] - center[0]) ** 2 + (x[:, 1] - center[1]) ** 2
        return amp * np.exp(-r2 / sigma**2)
    return omega


@pytest.fixture(scope="module")
def disc():
    v, f = disc_mesh(1.0, 0.08)
    return v, f


@pytest.fixture(scope="module")
def sphere():
    trimesh = pytest.importorskip("trimesh")
    s = trimesh.creation.icosphere(subdivisions=3)
    return np.asarray(s.vertices), np.asarray(s.faces)


def test_mesh_is_well_centred_and_dd_zero(disc):
    fl = SurfaceFluid(*disc)
    assert fl.n_nonpositive_star1 == 0 and fl.star0.min() > 0
    dd = (fl.complex.d(1) @ fl.complex.d(0)).tocoo()
    assert dd.nnz == 0 or np.abs(dd.data).max() == 0


def test_divergence_free_poisson_and_curl(disc):
    fl = SurfaceFluid(*disc)
    fl.set_vorticity(gaussian())
    div = fl.divergence()
    assert np.abs(div).max() <= 1e-14 * np.abs(fl.fluxes).max()
    assert fl.poisson_residual() < 1e-10
    curl = fl.complex.d(0).T @ (fl.star1 * fl.fluxes)  # C U = d0ᵀ ⋆1 U
    assert np.linalg.norm((curl - fl.vorticity)[fl.free]) < 1e-10 * np.linalg.norm(fl.vorticity[fl.free])


def test_gradient_force_adds_no_vorticity(disc, sphere):
    for v, f in (disc, sphere):
        fl = SurfaceFluid(v, f)
        fl.set_vorticity(gaussian())
        before = fl.vorticity.copy()
        scale = np.abs(before).max()
        fl.add_force(lambda x: np.tile([0.0, -9.81, 0.0], (len(x), 1)), 0.1)  # gravity: F = d(g·x)
        assert np.abs(fl.vorticity - before).max() <= 1e-14 * max(scale, 1) * 10
        fl.add_potential_force(lambda x: np.sin(3 * x[:, 0]) * x[:, 1] + x[:, 2] ** 2, 0.1)
        assert np.abs(fl.vorticity - before).max() <= 1e-14 * max(scale, 1) * 10
        # a force with curl does add vorticity: f = (−y, x) has curl 2
        fl.add_force(lambda x: np.stack([-x[:, 1], x[:, 0], 0 * x[:, 0]], axis=1), 0.1)
        if f is disc[1]:
            inner = fl.free
            assert np.allclose((fl.vorticity - before)[inner], 0.2 * fl.star0[inner], rtol=1e-9)


def test_kelvin_union_of_dual_cells_equals_whitney_circulation(disc):
    """Σ Ω over a union of dual cells = circulation of the Whitney (per-triangle) velocity around its boundary."""
    v, f = disc
    fl = SurfaceFluid(v, f)
    fl.set_vorticity(gaussian())
    cx = fl.complex
    u = triangle_vectors_from_fluxes(cx, fl.fluxes)  # independent code path (solvers.dec.whitney)
    cc = circumcenters(simplex_corners(cx))
    e = cx.edges
    mid = 0.5 * (v[e[:, 0]] + v[e[:, 1]])
    # faces left / right of every sorted edge from the winding
    of = cx.faces
    left = np.full(cx.n_edges, -1)
    right = np.full(cx.n_edges, -1)
    for k in range(3):
        a, b = of[:, (k + 1) % 3], of[:, (k + 2) % 3]
        ed = cx.face_edge[:, k]
        left[ed[a < b]] = np.flatnonzero(a < b)
        right[ed[a > b]] = np.flatnonzero(a > b)
    for radius in (0.3, 0.55, 0.8):
        inside = np.linalg.norm(v[:, :2], axis=1) < radius
        cut = inside[e[:, 0]] != inside[e[:, 1]]
        assert np.all((left[cut] >= 0) & (right[cut] >= 0))
        # dual edge right -> left crosses a -> b from its right to its left; CCW around the cells of the union
        sign = np.where(inside[e[cut, 0]], 1.0, -1.0)
        fr, fl_ = right[cut], left[cut]
        gam = (np.einsum("ij,ij->i", u[fr], mid[cut] - cc[fr]) + np.einsum("ij,ij->i", u[fl_], cc[fl_] - mid[cut]))
        circ = np.sum(sign * gam)
        total = fl.vorticity[inside].sum()
        assert abs(circ - total) <= 1e-12 * abs(total)


def test_kelvin_material_loop_conserved_inviscid(disc):
    """A loop of many points advected with the flow keeps its circulation (fine Gauss quadrature)."""
    v, f = disc_mesh(1.0, 0.05)
    fl = SurfaceFluid(v, f)
    fl.set_vorticity(lambda x: gaussian((0.25, 0.0), 0.25, 4.0)(x) + gaussian((-0.25, 0.05), 0.25, 4.0)(x))
    th = np.linspace(0, 2 * np.pi, 401)[:-1]
    loop = np.stack([0.05 + 0.45 * np.cos(th), 0.4 * np.sin(th), 0 * th], axis=1)
    c0 = loop_circulation(loop, fl.velocity_at, n_gauss=6)
    dt = 0.1
    for _ in range(10):
        loop = backtrace(loop, fl.velocity_at, -dt, order=4, substeps=4)  # forward in time with the step's field
        fl.step(dt)
    c1 = loop_circulation(loop, fl.velocity_at, n_gauss=6)
    assert abs(c1 - c0) < 3e-3 * abs(c0), (c0, c1)  # measured 4.8e-4 (the plain Fig. 6 update: −4.4e-2)
    # the loop really moved (a non-trivial test)
    assert np.abs(loop - np.stack([0.05 + 0.45 * np.cos(th), 0.4 * np.sin(th), 0 * th], axis=1)).max() > 0.05


def test_total_vorticity_zero_on_closed_surfaces(sphere):
    v, f = sphere
    fl = SurfaceFluid(v, f)
    assert fl.closed
    fl.set_vorticity(lambda x: np.exp(-((x[:, 0] - 0.6) ** 2 + x[:, 1] ** 2 + (x[:, 2] - 0.8) ** 2) / 0.2) * 5)
    assert abs(fl.total_circulation()) < 1e-12
    # tangent velocity on the sphere
    n = v / np.linalg.norm(v, axis=1, keepdims=True)
    vv = fl.vertex_velocities
    assert np.abs(np.einsum("ij,ij->i", vv, n)).max() < 0.05 * np.abs(vv).max()
    start = fl.vorticity.copy()
    for _ in range(4):
        fl.step(0.1)
        assert abs(fl.total_circulation()) < 1e-12
    assert np.abs(fl.vorticity - start).max() > 1e-3 * np.abs(start).max()  # it moved
    # flat torus too
    pos, faces, off, per = periodic_triangle_grid(16, 16, (2 * np.pi, 2 * np.pi))
    tor = SurfaceFluid(pos, faces, periodic=(off, per), viscosity=0.01)
    tor.set_vorticity(lambda x: np.sin(x[:, 0]) * np.cos(2 * x[:, 1]) + 0.3)
    for _ in range(3):
        tor.step(0.3)
        assert abs(tor.total_circulation()) < 1e-12


def test_resting_fluid_stays_at_rest(disc, sphere):
    for v, f in (disc, sphere):
        fl = SurfaceFluid(v, f, viscosity=1e-3)
        for _ in range(3):
            fl.add_force(lambda x: np.tile([0.0, 0.0, -9.81], (len(x), 1)), 0.1)
            fl.step(0.1)
        assert np.abs(fl.fluxes).max() < 1e-13 and np.abs(fl.vorticity).max() < 1e-13


def test_viscosity_diffuses_with_the_right_sign(disc):
    """(⋆0 + νhL) w' = Ω: the second moment grows by exactly 4νΓh (discrete identity L r² = −4⋆0), peak drops.

    The sign printed in ch. 9 §4.3 / Fig. 6, (⋆0 − νhL), would shrink it (anti-diffusion): checked too.
    """
    v, f = disc_mesh(2.0, 0.08)
    fl = SurfaceFluid(v, f, viscosity=0.01)
    fl.set_vorticity(gaussian((0.0, 0.0), 0.3, 1.0))
    p = fl.positions[:, :2]
    r2 = (p**2).sum(1)
    om = fl.vorticity.copy()
    m2 = (om * r2).sum()
    fl.step(0.5)
    m2b = (fl.vorticity * r2).sum()
    gamma = om.sum()
    assert abs((m2b - m2) - 4 * 0.01 * gamma * 0.5) < 0.02 * (4 * 0.01 * gamma * 0.5)
    assert fl.vorticity_density.max() < om.max() / fl.star0[np.argmax(om)]
    # the printed sign: (⋆0 − νhL) w = Ω
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    w = spla.spsolve((sp.diags(fl.star0) - 0.01 * 0.5 * fl.laplacian).tocsc(), om)
    assert ((fl.star0 * w) * r2).sum() < m2


def test_dye_and_frame_loop(disc):
    v, f = disc
    dye = np.c_[v[:, 0] > 0, v[:, 1] > 0, np.ones(len(v))].astype(float)
    sim = SurfaceFlowSimulation(v, f, viscosity=1e-3, frame_dt=0.1, substeps=2, initial_vorticity=gaussian(), dye=dye)
    frames = list(sim.iter_frames(3))
    assert len(frames) == 3 and frames[-1].shape == dye.shape
    assert frames[-1].min() >= -1e-12 and frames[-1].max() <= 1 + 1e-12  # linear interpolation: no overshoot
    assert np.allclose(frames[-1][:, 2], 1.0)  # a uniform dye stays uniform
    assert np.abs(frames[-1] - dye).max() > 0.1  # it moved
    with pytest.raises(ValueError):
        SurfaceFlowSimulation(v, f, dye=np.ones((3, 3)))
    with pytest.raises(ValueError):
        SurfaceFluid(v, f, viscosity=-1.0)


def test_benchmark_functions_show_the_trends():
    """Short, small runs of benchmarks/smoke_validation.py's modes (the full bars are in the benchmark)."""
    bench = _bench()
    lo = bench.run_lamb_oseen(1e-3, 10.0, 12.0, spacing=0.06, dt=0.5)
    assert abs(lo["peak_ratio"] - 10 / 12) < 0.03
    assert abs(lo["second_moment_t1"] - lo["second_moment_t0"] - 4e-3 * 2) < 0.15 * 8e-3
    assert lo["circulation_drift"] < 1e-3
    tg = bench.run_taylor_green(0.01, 2.0, n=24, dt=0.5)
    assert abs(tg["amplitude_factor"] - tg["expected"]) < 0.03 * tg["expected"]
    assert tg["expected"] == pytest.approx(np.exp(-0.04))


def test_annulus_hole_circulation_is_kept():
    """Free-slip annulus: ψ constant on each wall, the hole's circulation is a constant of the motion (§4.5–4.6)."""
    from solvers.fluid.surface import annulus_mesh

    v, f = annulus_mesh(2.0, 0.5, 0.08)
    fl = SurfaceFluid(v, f)
    assert len(fl.hole_vertex_sets) == 1 and np.allclose(fl.hole_circulations, 0)
    fl.hole_circulations = [1.0]  # potential vortex u_θ = 1/(2πr) around the hole
    psi = fl.stream_function
    inner = fl.hole_vertex_sets[0]
    assert np.ptp(psi[inner]) == 0 and abs(psi[inner][0]) > 0.1
    assert np.abs(fl.vorticity[fl.free]).max() < 1e-12  # irrotational
    th = np.linspace(0, 2 * np.pi, 721)[:-1]
    circle = np.stack([1.2 * np.cos(th), 1.2 * np.sin(th), 0 * th], axis=1)
    c0 = loop_circulation(circle, fl.velocity_at)
    assert abs(c0 - 1.0) < 0.01
    for _ in range(4):
        fl.step(0.5)
    assert fl.hole_circulations[0] == 1.0
    assert abs(loop_circulation(circle, fl.velocity_at) - 1.0) < 0.02
    # away from the walls the flow stays irrotational (near curved walls cell-scale noise remains, see the report)
    r = np.linalg.norm(fl.positions[:, :2], axis=1)
    mid = (r > 0.8) & (r < 1.8)
    assert np.abs(fl.vorticity_density[mid]).max() < 0.05 * (2 * 1 / (2 * np.pi * 0.5**2))


def test_badly_shaped_mesh_falls_back_and_bad_input_is_refused():
    from solvers.fluid.surface import planar_delaunay

    rng = np.random.default_rng(3)
    v, f = planar_delaunay(rng.uniform(-1, 1, (400, 2)))
    fl = SurfaceFluid(v, f)
    assert fl.n_nonpositive_star1 > 0 and fl.n_star0_fallback > 0 and fl.star0.min() > 0
    fl.set_vorticity(gaussian((0.0, 0.0), 0.3, 1.0))
    g = fl.total_circulation()
    for _ in range(3):
        fl.step(0.2)
    assert abs(fl.total_circulation() - g) < 1e-12 and fl.poisson_residual() < 1e-10
    bad = v.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError):
        SurfaceFluid(bad, f)
    with pytest.raises(ValueError):
        SurfaceFluid(v, np.vstack([f, f[:1]]))  # duplicate face


def _wrapped_centroid(fl, ref, radius=1.5):
    """Centroid of ``ω − min ω`` within ``radius`` of ``ref`` on a flat torus (distances unwrapped), iterated 3×."""
    w = fl.vorticity_density
    per = fl.period
    for _ in range(3):
        d = np.mod(fl.positions[:, :2] - ref + 0.5 * per, per) - 0.5 * per
        near = np.linalg.norm(d, axis=1) < radius
        weight = (w - w.min())[near]
        ref = ref + (weight[:, None] * d[near]).sum(axis=0) / weight.sum()
    return ref


def test_flat_torus_harmonic_fields_carry_a_uniform_stream_and_a_vortex_with_it(disc, sphere):
    """§4.6 on a flat torus (genus 1): the two harmonic fields, a uniform stream as their combination (exact),
    constant coefficients in free motion, Galilean invariance (a vortex in the stream moves with it), and the
    harmonic part of a uniform force."""
    pos, faces, off, per = periodic_triangle_grid(32, 32, (2 * np.pi, 2 * np.pi))
    fl = SurfaceFluid(pos, faces, periodic=(off, per))
    H = fl.harmonic_fields
    assert H.shape[1] == 2
    assert np.abs(fl.complex.d(1) @ H).max() < 1e-13 and np.abs(fl.d0.T @ (fl.star1[:, None] * H)).max() < 1e-12
    assert np.allclose(H.T @ (fl.star1[:, None] * H), np.eye(2), atol=1e-12)
    stream = np.array([0.6, 0.3, 0.0])
    uniform = lambda p: np.tile(stream, (len(p), 1))  # noqa: E731
    fl.harmonic_coefficients = fl.harmonic_coefficients_of(uniform)
    # a uniform stream is harmonic on a flat torus: its fluxes and (linear-exact) vertex velocities are reproduced
    assert np.abs(fl.fluxes - fl.edge_fluxes_of(uniform)).max() < 1e-12
    assert np.abs(fl.vertex_velocities - stream).max() < 1e-12
    c0 = fl.harmonic_coefficients
    # the same vortex with and without the stream: after T it sits U T further along, same shape. The backtracking
    # through the field frozen at each step's start (time_order=1, Fig. 6) is first order in dt — the vortex lags and
    # turns (measured 7.2 % of the displacement at dt = 0.2, 1.0 % at 0.025); through the field extrapolated to the
    # middle of the step (time_order=2) 0.8 % at dt = 0.2
    centre = np.array([np.pi, np.pi])
    vortex = lambda x: 3.0 * np.exp(-((x[:, 0] - centre[0]) ** 2 + (x[:, 1] - centre[1]) ** 2) / 1.0**2)  # noqa: E731
    T = 2.0

    def carried(order, dt):
        moving = SurfaceFluid(pos, faces, periodic=(off, per), time_order=order)
        moving.harmonic_coefficients = c0
        still = SurfaceFluid(pos, faces, periodic=(off, per), time_order=order)
        for f in (moving, still):
            f.set_vorticity(vortex)
        for _ in range(int(round(T / dt))):
            moving.step(dt)
            still.step(dt)
        assert np.array_equal(moving.harmonic_coefficients, c0)  # Kelvin on the non-contractible loops
        assert abs(moving.total_circulation()) < 1e-12
        moved = _wrapped_centroid(moving, centre + stream[:2] * T) - _wrapped_centroid(still, centre)
        peak = moving.vorticity_density.max() / still.vorticity_density.max()
        return np.linalg.norm(moved - stream[:2] * T) / np.linalg.norm(stream[:2] * T), peak, moving

    err1, peak1, _ = carried(1, 0.025)
    assert err1 < 0.02 and abs(peak1 - 1.0) < 0.02, (err1, peak1)
    err2, peak2, fl = carried(2, 0.2)
    assert err2 < 0.015 and abs(peak2 - 1.0) < 0.02, (err2, peak2)
    err1_coarse, _, _ = carried(1, 0.2)
    assert err1_coarse > 4 * err2, (err1_coarse, err2)
    # a uniform force accelerates the stream: its harmonic part is the uniform velocity change, no vorticity added
    om = fl.vorticity.copy()
    accel = np.array([0.2, -0.1, 0.0])
    fl.add_force(lambda p: np.tile(accel, (len(p), 1)), 0.5)
    expected = c0 + fl.harmonic_coefficients_of(lambda p: np.tile(0.5 * accel, (len(p), 1)))
    assert np.allclose(fl.harmonic_coefficients, expected, rtol=0, atol=1e-12)
    assert np.abs(fl.vorticity - om).max() < 1e-12
    with pytest.raises(ValueError, match="2 harmonic fields"):
        fl.harmonic_coefficients = [1.0]
    # genus 0 and open surfaces have none
    assert SurfaceFluid(*disc).harmonic_fields.shape[1] == 0 and SurfaceFluid(*sphere).harmonic_fields.shape[1] == 0


def test_embedded_torus_carries_a_steady_stream_round_its_hole():
    """A curved genus-1 surface (a torus in 3D, one-diagonal grid): two harmonic fields; the flow round the big
    circle (the tangential part of ẑ × x / |x_xy|², curl free on the surface) is one of them, and kept exactly —
    no vorticity appears, the velocity does not change."""
    from mesh_factory import torus

    v, f, _ = torus(2.0, 0.7, 48, 16)
    fl = SurfaceFluid(v, f)
    assert fl.mode == "surface" and fl.harmonic_fields.shape[1] == 2
    swirl = lambda p: np.stack([-p[:, 1], p[:, 0], 0 * p[:, 0]], 1) / (p[:, :1] ** 2 + p[:, 1:2] ** 2)  # noqa: E731
    fl.harmonic_coefficients = fl.harmonic_coefficients_of(swirl)
    # the swirl's edge fluxes are harmonic up to discretisation: their projection keeps all but 0.15 % (⋆1 norm)
    flux = fl.edge_fluxes_of(swirl)
    assert np.sqrt((fl.star1 * (fl.fluxes - flux) ** 2).sum() / (fl.star1 * flux**2).sum()) < 0.005
    u0 = fl.vertex_velocities.copy()
    assert np.abs(np.einsum("ij,ij->i", u0, swirl(v))).min() > 0  # it flows round the hole everywhere
    for _ in range(5):
        fl.step(0.1)
    assert np.abs(fl.vorticity).max() < 1e-12 and np.abs(fl.vertex_velocities - u0).max() < 1e-12
