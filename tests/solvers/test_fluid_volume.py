"""Simplicial fluid on tets (ch. 9 §3–4, Fig. 6, App. B): identities, Poisson, forces, Kelvin, viscosity."""

import numpy as np
import pytest
import scipy.sparse as sp

from mesh_factory import icosphere
from solvers.fluid.tetmesh import tetrahedralize, tetrahedralize_box
from solvers.fluid.volume import TetLocator, VolumeFluid


@pytest.fixture(scope="module")
def box_fluid():
    return VolumeFluid(tetrahedralize_box((0, 0, 0), (1, 1, 1), 3000))


@pytest.fixture(scope="module")
def sphere_fluid():
    V, F = icosphere(3)
    return VolumeFluid(tetrahedralize(V, F, 2500))


def _rel(a, b):
    return np.linalg.norm(a) / max(np.linalg.norm(b), 1e-300)


def test_d_of_d_is_exactly_zero(sphere_fluid):
    fl = sphere_fluid
    for a, b in ((fl.d1, fl.d0), (fl.d2, fl.d1)):
        prod = (a @ b).tocoo()
        assert prod.nnz == 0 or np.abs(prod.data).max() == 0  # integer arithmetic: exact


def test_fluxes_from_potential_are_divergence_free_per_tet(sphere_fluid):
    fl = sphere_fluid
    rng = np.random.default_rng(1)
    U = fl.d1[:, fl.interior_edges] @ rng.standard_normal(len(fl.interior_edges))
    scale = np.abs(U)[fl.cx.face_index(3)].max(axis=1)  # largest flux of each tet
    assert (np.abs(fl.divergence(U)) / scale).max() < 1e-14
    assert np.abs(U[fl.cx.boundary_simplices(2)]).max() == 0.0  # no transfer through the wall


def test_poisson_residual_and_curl_reproduces_vorticity(sphere_fluid, box_fluid):
    for fl in (sphere_fluid, box_fluid):
        rng = np.random.default_rng(2)
        U0 = fl.d1[:, fl.interior_edges] @ rng.standard_normal(len(fl.interior_edges))
        Om = fl.C @ U0
        U = fl.fluxes_from_vorticity(Om)
        ei = fl.interior_edges
        assert _rel(fl.L @ fl.Phi - Om[ei], Om[ei]) < 1e-10
        assert _rel((fl.C @ U - Om)[ei], Om[ei]) < 1e-9
        assert _rel(U - U0, U0) < 1e-8  # simply connected: the flux is determined by its vorticity


def test_gradient_force_adds_no_vorticity(sphere_fluid):
    fl = sphere_fluid
    ei = fl.interior_edges
    g = np.array([0.3, -1.2, 9.81])
    F = fl.force_fluxes(np.broadcast_to(g, (len(fl.cx.tets), 3)))
    # F is the flux form of the dual 1-form d(g·x): ⋆2F = g·(c_b − c_a) on every dual edge
    c = fl.dual_points
    assert np.allclose((fl.star2 * F)[fl.interior_faces], (c[fl.face_b] - c[fl.face_a]) @ g, rtol=1e-12, atol=1e-15)
    CF = fl.C @ F
    scale = np.abs(fl.d1.T)[ei] @ np.abs(fl.star2 * F)  # sum of |terms| per dual loop
    assert (np.abs(CF[ei]) / scale).max() < 1e-14
    # any potential sampled at the dual vertices: F = ⋆2⁻¹ d̃φ gives C F = 0
    phi = np.sin(3 * c[:, 0]) * np.cos(2 * c[:, 1]) + c[:, 2] ** 3
    F2 = np.zeros(fl.cx.n_triangles)
    F2[fl.interior_faces] = (phi[fl.face_b] - phi[fl.face_a]) / fl.star2[fl.interior_faces]
    sc2 = np.abs(fl.d1.T)[ei] @ np.abs(fl.star2 * F2)
    assert (np.abs((fl.C @ F2)[ei]) / sc2).max() < 1e-14
    # a rotational force does add vorticity
    rot = np.stack([-c[:, 1], c[:, 0], 0 * c[:, 2]], axis=1)
    assert np.abs((fl.C @ fl.force_fluxes(rot))[ei]).max() > 1e-3


def test_locator_finds_random_points(sphere_fluid):
    fl = sphere_fluid
    loc = fl.locator
    rng = np.random.default_rng(3)
    t = rng.integers(0, len(fl.cx.tets), 500)
    lam = rng.dirichlet(np.ones(4), 500)
    pts = loc.point_positions(t, lam)
    start = rng.integers(0, len(fl.cx.tets), 500)
    tt, ll, inside = loc.locate(pts, start)
    assert inside.all()
    assert np.abs(loc.point_positions(tt, ll) - pts).max() < 1e-12
    assert ll.min() > -1e-9
    # a point outside is clamped to the domain
    tt, ll, inside = loc.locate(np.array([[5.0, 0, 0]]), np.array([0]))
    assert not inside[0] and ll.min() >= 0


def _rings(fl, edges):
    """Independent dual loops: the tets around each edge ordered by angle about it (right-handed)."""
    X = fl.cx.vertices
    T = fl.cx.tets
    out = []
    for e in edges:
        a, b = fl.cx.edges[e]
        tets = np.flatnonzero(np.isin(T, [a, b]).sum(axis=1) == 2)
        axis = X[b] - X[a]
        axis /= np.linalg.norm(axis)
        u = np.cross(axis, [1.0, 0, 0] if abs(axis[0]) < 0.9 else [0, 1.0, 0])
        u /= np.linalg.norm(u)
        w = np.cross(axis, u)
        r = X[T[tets]].mean(axis=1) - X[a]
        ang = np.arctan2(r @ w, r @ u)
        out.append(tets[np.argsort(ang)])
    return out


def test_kelvin_vorticity_of_dual_cells_equals_circulation_of_their_boundary(box_fluid):
    fl = VolumeFluid(box_fluid.mesh, circulation="fig6")
    fl.set_velocity_function(lambda p: np.stack([np.sin(np.pi * p[:, 0]) * np.cos(np.pi * p[:, 1]),
                                                 -np.cos(np.pi * p[:, 0]) * np.sin(np.pi * p[:, 1]),
                                                 0.3 * np.sin(np.pi * p[:, 2])], axis=1))
    h = 0.05
    field = fl.velocity_state()
    Om = fl.advect_vorticity(h, field)
    q = len(fl.cx.tets)
    pos, tb, lb = fl.backtrack(fl.dual_points, np.arange(q), h, field)
    vel = field.at(tb, lb)

    def segment(i, j):
        return 0.5 * (vel[i] + vel[j]) @ (pos[j] - pos[i])

    # union of dual faces: the interior edges crossing a plane z = z0 near the axis x = y = 0.5
    X = fl.cx.vertices
    E = fl.cx.edges
    ei = fl.interior_edges
    za, zb = X[E[ei, 0], 2], X[E[ei, 1], 2]
    mid = 0.5 * (X[E[ei, 0]] + X[E[ei, 1]])
    z0 = 0.5 + 0.013  # off the lattice planes: each triangle crossing it has two crossing edges
    cross = ((za - z0) * (zb - z0) < 0) & (np.hypot(mid[:, 0] - 0.5, mid[:, 1] - 0.5) < 0.3)
    sel = ei[cross]
    sign = np.sign(zb - za)[cross]
    assert len(sel) > 10
    rings = _rings(fl, sel)
    # each backtracked dual loop's circulation is that edge's new vorticity
    for e, s, ring in zip(sel, sign, rings):
        circ = sum(segment(ring[k], ring[(k + 1) % len(ring)]) for k in range(len(ring)))
        # (the angle order is right-handed about the sorted edge's direction, the dual face's orientation)
        assert abs(circ - Om[e]) < 1e-12 * max(1.0, abs(Om[e]))
    # the union's boundary: dual edges not cancelled between neighbouring loops
    count = {}
    for s, ring in zip(sign, rings):
        for k in range(len(ring)):
            i, j = int(ring[k]), int(ring[(k + 1) % len(ring)])
            key = (min(i, j), max(i, j))
            count[key] = count.get(key, 0) + (s if i < j else -s)
    boundary = [(i, j, c) for (i, j), c in count.items() if c != 0]
    assert 0 < len(boundary) < sum(len(r) for r in rings)
    circ_boundary = sum(c * segment(i, j) for i, j, c in boundary)
    total = float(sign @ Om[sel])
    assert abs(total - circ_boundary) < 1e-12 * max(1.0, abs(total))
    assert abs(total) > 1e-4


def test_consistent_circulation_returns_CU_at_zero_step(box_fluid):
    rot = lambda p: np.stack([-(p[:, 1] - 0.5), p[:, 0] - 0.5, 0 * p[:, 2]], axis=1)  # noqa: E731
    fl = VolumeFluid(box_fluid.mesh, fig6_blend=0.0)
    fl.set_velocity_function(rot)
    ei = fl.interior_edges
    CU = (fl.C @ fl.U)[ei]
    assert _rel(fl.advect_vorticity(0.0)[ei] - CU, CU) < 1e-12
    # Fig. 6 as printed re-applies the quadrature error of the unmoved loops (measured here)
    f6 = VolumeFluid(box_fluid.mesh, circulation="fig6")
    f6.set_velocity_function(rot)
    err_fig6 = _rel(f6.advect_vorticity(0.0)[ei] - CU, CU)
    assert 0.01 < err_fig6 < 0.5
    # the default keeps θ = 2 % of it
    d = VolumeFluid(box_fluid.mesh)
    d.set_velocity_function(rot)
    assert abs(_rel(d.advect_vorticity(0.0)[ei] - CU, CU) - 0.02 * err_fig6) < 1e-9


def test_grid_noise_decays_and_does_not_blow_up(sphere_fluid):
    fl = VolumeFluid(sphere_fluid.mesh)
    rng = np.random.default_rng(5)
    fl.set_fluxes(fl.d1[:, fl.interior_edges] @ rng.standard_normal(len(fl.interior_edges)) * 1e-3)
    e0 = fl.kinetic_energy()
    energies = []
    for _ in range(8):
        fl.step(0.04)
        energies.append(fl.kinetic_energy() / e0)
    assert all(b <= a * 1.001 for a, b in zip([1.0] + energies, energies))
    assert energies[-1] < 0.95


def test_viscosity_diffuses_with_the_positive_sign(box_fluid):
    mesh = box_fluid.mesh
    fl = VolumeFluid(mesh, viscosity=0.01)
    fl.set_velocity_function(lambda p: np.stack([np.sin(2 * np.pi * p[:, 2]), 0 * p[:, 0], 0 * p[:, 0]], axis=1))
    ei = fl.interior_edges
    Om = fl.Omega.copy()
    h = 0.5
    Om2 = fl.diffuse(Om, h)
    ens = lambda w: float(w[ei] @ (w[ei] / fl.star1[ei]))  # noqa: E731  enstrophy ⟨Ω, ⋆1⁻¹Ω⟩
    assert ens(Om2) < 0.97 * ens(Om)
    e0 = fl.kinetic_energy()
    fl.U = fl.fluxes_from_vorticity(Om2)
    assert fl.kinetic_energy() < e0
    # the sign printed in §4.3 / Fig. 6, (⋆ − νhL), amplifies instead
    A_minus = sp.diags(fl.star1[ei]) - fl.viscosity * h * fl.L
    psi = sp.linalg.spsolve(A_minus.tocsc(), Om[ei])
    assert ens(_embed(fl, fl.star1[ei] * psi)) > ens(Om)
    # ν = 0 leaves the vorticity unchanged
    assert VolumeFluid(mesh).diffuse(Om, h) is Om


def _embed(fl, interior_values):
    out = np.zeros(fl.cx.n_edges)
    out[fl.interior_edges] = interior_values
    return out


def test_inviscid_rotation_keeps_its_energy(sphere_fluid):
    fl = VolumeFluid(sphere_fluid.mesh)
    fl.set_velocity_function(lambda p: np.stack([-p[:, 1], p[:, 0], 0 * p[:, 2]], axis=1))
    e0 = fl.kinetic_energy()
    for _ in range(10):
        fl.step(0.05)
    ratio = fl.kinetic_energy() / e0
    assert 0.85 < ratio < 1.01  # no growth; the loss is the θ = 2 % Fig. 6 smoothing
    assert np.abs(fl.divergence()).max() < 1e-14 * np.abs(fl.U).max() * 10


def test_tunnel_circulation_is_carried_by_the_harmonic_part():
    from solvers.dec import torus_surface

    V, F = torus_surface(32, 12, 2.0, 0.8)
    fl = VolumeFluid(tetrahedralize(V, F, 3000))  # same mesh as the mesher test (cached)
    assert fl.H.shape[1] == 1  # b1 = 1
    swirl = lambda p: np.stack([-p[:, 1], p[:, 0], 0 * p[:, 2]], axis=1) / (p[:, :1] ** 2 + p[:, 1:2] ** 2)  # noqa: E731
    fl.set_velocity_function(swirl)  # curl-free, circulation 2π around the tunnel
    c0 = fl.harmonic_coefficients.copy()
    assert abs(c0[0]) > 0
    e0 = fl.kinetic_energy()
    assert 0.5 * float(c0 @ c0) > 0.9 * e0  # ⋆2-orthonormal H: the harmonic part holds most of the energy
    for _ in range(3):
        fl.step(0.05)
    assert np.array_equal(fl.harmonic_coefficients, c0)  # no force: the tunnel circulation is constant
    assert fl.kinetic_energy() > 0.9 * e0  # the irrotational flow around the tunnel is kept
    assert np.abs(fl.divergence()).max() < 1e-13 * np.abs(fl.U).max()


def test_poisson_is_definite_with_an_obstacle_void():
    V, F = icosphere(3, 1.0)
    Vo, Fo = icosphere(2, 0.4)
    fl = VolumeFluid(tetrahedralize(V, F, 2000, obstacles=[(Vo, Fo)]))  # cached from the mesher test
    assert fl.cx.betti_numbers[2] == 1
    rng = np.random.default_rng(4)
    U0 = fl.d1[:, fl.interior_edges] @ rng.standard_normal(len(fl.interior_edges))
    Om = fl.C @ U0
    U = fl.fluxes_from_vorticity(Om)
    ei = fl.interior_edges
    assert _rel(fl.L @ fl.Phi - Om[ei], Om[ei]) < 1e-10
    assert _rel((fl.C @ U - Om)[ei], Om[ei]) < 1e-9


def test_inflow_outflow_harmonic_field_carries_a_uniform_stream():
    mesh = tetrahedralize_box((0, 0, 0), (2, 1, 1), 3000)
    fl = VolumeFluid(mesh)
    uniform = lambda p: np.tile([0.5, 0.0, 0.0], (len(p), 1))  # noqa: E731
    b = fl.boundary_face_fluxes(uniform)
    h = fl.set_boundary_flux(b)
    exact = fl._face_fluxes(uniform)
    assert _rel(h - exact, exact) < 1e-10  # well-centred mesh: the uniform stream is the discrete potential flow
    ei = fl.interior_edges
    assert np.abs((fl.C @ h)[ei]).max() < 1e-13 * np.abs(fl.star2 * h).max()  # no vorticity
    assert np.abs(fl.divergence(h)).max() < 1e-10 * np.abs(h).max()  # (the sparse solve's round-off)
    for _ in range(5):
        fl.step(0.05)
    assert _rel(fl.U - exact, exact) < 1e-3  # the stream stays (steady Euler solution)
    with pytest.raises(ValueError, match="sum to zero"):
        fl.set_boundary_flux(np.abs(b))


def _jet(centre, amplitude, width):
    def f(p):
        w = amplitude * np.exp(-((p - centre) ** 2).sum(axis=1) / width**2)
        return np.stack([0 * w, 0 * w, w], axis=1)
    return f


@pytest.mark.parametrize("domain", ["box", "sphere"])
def test_unforced_flow_does_not_gain_energy(domain, box_fluid, sphere_fluid):
    """Inviscid, unforced puff (a grid-scale Gaussian jet, σ ≈ 1.5 edges, CFL 0.6, h = 1/24 s, 100 steps).

    Measured without the limiter (θ = 2 % fixed): KE ×7.4 (box, CFL → 1.1) and ×1.58 (sphere)
    within 100 steps — the loop advection through the reconstructed (P1, not divergence-free)
    velocity gains energy at the grid scale. With the default energy limiter the advection
    step never raises the energy (θ rises to 3–8 %); measured KE(100)/KE(0) = 0.48 / 0.50.
    """
    mesh, centre = (box_fluid.mesh, np.array([0.5, 0.5, 0.3])) if domain == "box" else \
        (sphere_fluid.mesh, np.array([0.0, 0.0, -0.4]))
    h = 1 / 24
    fl = VolumeFluid(mesh)
    fl.set_velocity_function(_jet(centre, 1.0, 0.15))
    amplitude = 0.6 / fl.cfl(h)
    fl.set_velocity_function(_jet(centre, amplitude, 0.15))
    e0 = fl.kinetic_energy()
    energies, blends = [e0], []
    for _ in range(100):
        fl.step(h)
        energies.append(fl.kinetic_energy())
        blends.append(fl.advection_blend)
        assert fl.advection_scale == 1.0  # the θ ≤ 1 blend was enough: no uniform rescale
    energies = np.array(energies)
    assert np.all(np.isfinite(energies))
    assert np.all(energies[1:] <= energies[:-1] * (1 + 1e-9))  # step by step: no gain at all
    assert energies.max() / e0 <= 1.0 + 1e-9 and energies[-1] / e0 > 0.3  # bounded, not killed
    assert fl.fig6_blend <= min(blends) and max(blends) < 0.2  # only a little more Fig. 6 smoothing
    assert np.abs(fl.divergence()).max() < 1e-12 * np.abs(fl.U).max()
    if domain == "box":  # the instability the limiter removes (measured ×7.4)
        raw = VolumeFluid(mesh, energy_limiter=False)
        raw.set_velocity_function(_jet(centre, amplitude, 0.15))
        for _ in range(100):
            raw.step(h)
        assert raw.kinetic_energy() / e0 > 2.0


def test_loop_fluxes_equal_d1_of_the_poisson_solution_on_every_topology(sphere_fluid):
    """The step's Hodge-projection route (tet Laplacian) gives ``d1Φ`` with ``LΦ = d1ᵀg`` (App. B),
    on a ball, on a solid torus (b1 = 1: the harmonic part is removed) and with an obstacle void
    (b2 = 1: aggregated gauge row); and after a forced step ``Φ`` (solved on demand) matches ``U``."""
    from solvers.dec import torus_surface

    V, F = torus_surface(32, 12, 2.0, 0.8)
    torus = VolumeFluid(tetrahedralize(V, F, 3000))
    Vs, Fs = icosphere(3, 1.0)
    Vo, Fo = icosphere(2, 0.4)
    void = VolumeFluid(tetrahedralize(Vs, Fs, 2000, obstacles=[(Vo, Fo)]))
    rng = np.random.default_rng(7)
    for fl in (sphere_fluid, torus, void):
        ei, fi = fl.interior_edges, fl.interior_faces
        g = rng.standard_normal(len(fi))
        ref = fl.d1[:, ei] @ fl._solve_L(fl.loop_matrix @ g)
        got = fl._loop_fluxes(g)
        assert _rel(got - ref, ref) < 1e-11
        assert np.abs(got[fl.cx.boundary_simplices(2)]).max() == 0.0
        if fl.H.shape[1]:
            assert np.abs(fl.H.T @ (fl.star2 * got)).max() < 1e-9 * np.linalg.norm(fl.star2 * got)  # no tunnel part
    fl = VolumeFluid(sphere_fluid.mesh)
    fl.set_velocity_function(lambda p: np.stack([-p[:, 1], p[:, 0], 0 * p[:, 2]], axis=1))
    X = fl.dual_points
    for _ in range(2):
        fl.step(0.05, dual_forces=np.stack([0 * X[:, 0], 0 * X[:, 0], X[:, 0] ** 2], axis=1))
    ei = fl.interior_edges
    assert _rel(fl.L @ fl.Phi - fl.Omega[ei], fl.Omega[ei]) < 1e-10
    assert _rel(fl.d1[:, ei] @ fl.Phi - fl.U, fl.U) < 1e-10
    assert np.abs(fl.divergence()).max() < 1e-14 * np.abs(fl.U).max()


def test_inviscid_stream_past_a_sphere_stays_irrotational():
    """§4.5 in 3D (the set-up of Fig. 7 with a ball): a stream through a box past a spherical obstacle, started
    with zero vorticity, stays the precomputed potential flow — the dual loops' circulation is taken of the
    vortical part alone (the inflow field is curl free)."""
    trimesh = pytest.importorskip("trimesh")
    box = trimesh.creation.box(extents=(2.0, 1.0, 1.0))
    box.apply_translation((1.0, 0.0, 0.0))
    Vo, Fo = icosphere(2, 0.2)
    mesh = tetrahedralize(np.asarray(box.vertices), np.asarray(box.faces), 3000, obstacles=[(Vo + [0.7, 0, 0], Fo)])
    fl = VolumeFluid(mesh)
    b = fl.boundary_face_fluxes(lambda p: np.tile([1.0, 0.0, 0.0], (len(p), 1)))
    X = fl.cx.vertices
    centre = X[fl.cx.triangles[fl.cx.boundary_simplices(2)]].mean(axis=1)
    b[(centre[:, 0] > 0.02) & (centre[:, 0] < 1.98)] = 0.0  # walls and the ball: no transfer; the two ends open
    b[b > 0] *= -b[b < 0].sum() / b[b > 0].sum()
    fl.set_boundary_flux(b)
    U0 = fl.U.copy()
    for _ in range(6):
        fl.step(1 / 24)
    assert np.abs(fl.Omega[fl.interior_edges]).max() < 1e-12 * np.abs(fl.star2 * U0).max()
    assert np.abs(fl.U - U0).max() < 1e-10 * np.abs(U0).max()
