"""Shell dynamics (course notes ch. 4 §4–5, ch. 5 §6, §8, ch. 12): integrators, conservation, pins,
damping, wind, plasticity, the prefactored inexact Newton and its exact fallback, bad input."""

import numpy as np
import pytest
import scipy.sparse as sp

from mesh_factory import sheet
from solvers.shells import (CubicShellBending, DiscreteShellBending, EdgeSpringMembrane, ShellEnergy,
                            ShellMaterial)
from solvers.shells.forces import (WindField, bending_damping_forces, bending_damping_matrix,
                                   isotropic_damping_matrix, lumped_masses, wind_forces)
from solvers.shells.integrators import best_rotation
from solvers.shells.simulation import ShellInputError, ShellSimulation, ShellSimulationError, interpolate_track

# a soft, light sheet: stretch rigidity 200 N/m, bending rigidity 1e-4 N·m, 0.1 kg/m²
SOFT = ShellMaterial.from_rigidities(0.1, 1.0e-4, 200.0, 0.3)


def test_lumped_masses_are_a_third_of_the_incident_area():
    v, f = sheet(5, 2.0)
    m = lumped_masses(v, f, 0.3)
    assert m.sum() == pytest.approx(0.3 * 4.0, rel=1e-13)
    corner = np.flatnonzero((v[:, 0] == 0) & (v[:, 1] == 0))[0]
    h = 0.5
    # corner (0,0) is where the quad's diagonal starts: it touches both triangles (h²/2 each)
    assert m[corner] == pytest.approx(0.3 * 2 * (h * h / 2) / 3, rel=1e-12)
    other = np.flatnonzero((v[:, 0] == 2.0) & (v[:, 1] == 0))[0]  # touches one triangle
    assert m[other] == pytest.approx(0.3 * (h * h / 2) / 3, rel=1e-12)


@pytest.mark.parametrize("integrator", ["NEWMARK", "EXPLICIT"])
def test_free_fall_is_exact(integrator):
    v, f = sheet(6, 1.0, z=3.0)
    sim = ShellSimulation(v, f, material=SOFT, air_damping=0.0, integrator=integrator, frame_dt=1 / 24,
                          substeps=2 if integrator == "NEWMARK" else 20)
    frames = list(sim.iter_frames(24))
    t = sim.time
    assert t == pytest.approx(1.0, rel=1e-12)
    drop = 0.5 * 9.81 * t * t
    err = np.abs(frames[-1][:, 2] - (3.0 - drop)).max()
    assert err <= 1e-9 * drop
    assert np.abs(frames[-1][:, :2] - v[:, :2]).max() <= 1e-12
    assert np.abs(sim.v[:, 2] + 9.81 * t).max() <= 1e-9 * 9.81 * t


def _spinning_state(v, seed=0, bump=0.05, spin=(0.3, -0.2, 1.0), wobble=0.2):
    rng = np.random.default_rng(seed)
    x = v.copy()
    x[:, 2] += bump * np.sin(np.pi * v[:, 0]) * np.sin(np.pi * v[:, 1])
    c = x.mean(axis=0)
    vel = np.cross(np.asarray(spin, float), x - c) + wobble * rng.standard_normal(v.shape)
    return x, vel


def _invariants(sim):
    return (sim.kinetic_energy() + sim.energy.energy(sim.x), sim.linear_momentum(), sim.angular_momentum())


def test_plate_ibm_newmark_conserves_energy_and_momenta_exactly():
    """Linear forces (flat rest IBM): Newmark (¼, ½) is the implicit midpoint rule, which keeps every
    quadratic invariant — energy and angular momentum — and linear momentum (ch. 5 §8, ch. 12)."""
    v, f = sheet(8)
    energy = ShellEnergy([CubicShellBending(v, f, 2e-3)])
    x0, v0 = _spinning_state(v)
    sim = ShellSimulation(v, f, material=SOFT, energy=energy, initial_vertices=x0, initial_velocities=v0,
                          gravity=(0, 0, 0), frame_dt=0.01, substeps=1)
    E0, P0, L0 = _invariants(sim)
    assert abs(sim.energy.energy(x0)) > 0.01 * sim.kinetic_energy()  # the bending really is exercised
    for _ in range(1000):
        sim.step()
    E1, P1, L1 = _invariants(sim)
    pscale = float(np.sum(sim.masses[:, None] * np.abs(v0)))
    lscale = float(np.linalg.norm(L0))
    assert abs(E1 - E0) <= 1e-10 * E0
    assert np.abs(P1 - P0).max() <= 1e-10 * pscale
    assert np.abs(L1 - L0).max() <= 1e-10 * lscale
    assert sim.stats["jacobian_refactorisations"] == 0  # the constant Jacobian is exact here
    assert sim.stats["unconverged_steps"] == 0


@pytest.mark.parametrize("bending", ["DISCRETE", "CUBIC"])
def test_nonlinear_shell_conserves_linear_momentum_and_bounds_energy(bending):
    v, f = sheet(7)
    # curved rest shape for the cubic shell (the cubic term is on)
    rest = v.copy()
    if bending == "CUBIC":
        rest[:, 2] = 0.25 * (v[:, 0] - 0.5) ** 2
    cls = DiscreteShellBending if bending == "DISCRETE" else CubicShellBending
    energy = ShellEnergy([EdgeSpringMembrane(rest, f, 20.0), cls(rest, f, 1e-3)])
    x0, v0 = _spinning_state(rest, seed=1, bump=0.03, wobble=0.05)
    sim = ShellSimulation(rest, f, material=SOFT, energy=energy, initial_vertices=x0, initial_velocities=v0,
                          gravity=(0, 0, 0), frame_dt=0.01, substeps=1, newton_tol=1e-10)
    E0, P0, L0 = _invariants(sim)
    energies, drift = [], []
    for _ in range(200):
        sim.step()
        E, P, L = _invariants(sim)
        energies.append(E)
        drift.append(np.abs(L - L0).max() / np.linalg.norm(L0))
        pscale = float(np.sum(sim.masses[:, None] * np.abs(sim.v)))
        assert np.abs(P - P0).max() <= 1e-12 * pscale  # measured ≤ 7e-14 relative
    energies = np.array(energies)
    # measured (n = 7, h = 0.01, 200 steps): energy within 0.07 % (discrete) / 0.14 % (cubic), angular
    # momentum drift 3.6e-4 / 6.9e-4 relative; asserted with margin
    assert np.abs(energies / E0 - 1).max() < 0.03
    assert max(drift) < 3e-3
    assert sim.stats["unconverged_steps"] == 0


def test_pinned_vertices_follow_their_track():
    v, f = sheet(6)
    pinned = v[:, 0] == 0.0
    k = int(pinned.sum())
    times = np.array([0.0, 0.5, 1.0])
    start = v[pinned]
    track = np.stack([start, start + [0.0, 0.0, 0.3], start + [0.2, 0.0, 0.3]])
    sim = ShellSimulation(v, f, material=SOFT, pinned=pinned, pin_track=(times, track), frame_dt=0.05, substeps=2)
    for frame in range(1, 21):
        x = sim.step()
        expect = interpolate_track(times, track, frame * 0.05)
        assert np.abs(x[pinned] - expect).max() <= 1e-12
    assert x[pinned][0] == pytest.approx(start[0] + [0.2, 0.0, 0.3], abs=1e-12)
    assert np.isfinite(sim.x).all() and (sim.x[~pinned, 2] < 0.3).any()  # the rest hangs under gravity
    with pytest.raises(ShellInputError):
        ShellSimulation(v, f, material=SOFT, pinned=pinned, pin_track=(times, track[:, :k - 1]))


def test_all_pinned_is_allowed_and_moves_rigidly():
    v, f = sheet(4)
    times = np.array([0.0, 1.0])
    track = np.stack([v, v + [1.0, 0.0, 0.0]])
    sim = ShellSimulation(v, f, material=SOFT, pinned=np.ones(len(v), bool), pin_track=(times, track),
                          frame_dt=0.25, substeps=1)
    x = list(sim.iter_frames(4))[-1]
    assert np.abs(x - (v + [1.0, 0, 0])).max() <= 1e-12


def test_air_damping_gives_the_terminal_velocity():
    v, f = sheet(4)
    c = 5.0
    sim = ShellSimulation(v, f, material=SOFT, air_damping=c, frame_dt=0.1, substeps=1)
    for _ in range(60):
        sim.step()
    assert np.abs(sim.v[:, 2] + 9.81 / c).max() <= 1e-6 * 9.81 / c
    assert np.abs(sim.v[:, :2]).max() <= 1e-12


def test_bending_damping_force_is_rayleigh_and_its_matrix_matches():
    v, f = sheet(5)
    rng = np.random.default_rng(3)
    x = v + 0.05 * rng.standard_normal(v.shape)
    bend = DiscreteShellBending(v, f, 1.0)
    _, g, ids = bend.hinge_angle_gradients(x)
    vel = rng.standard_normal(v.shape)
    force, theta_dot = bending_damping_forces(0.7, g, ids, vel)
    # θ̇ by finite differences of θ along the velocity
    eps = 1e-7
    fd = (bend.hinge_angles(x + eps * vel) - bend.hinge_angles(x - eps * vel)) / (2 * eps)
    assert np.abs(theta_dot - fd).max() <= 1e-6 * np.abs(fd).max()
    D = bending_damping_matrix(0.7, g, ids, len(v))
    assert np.abs(D @ vel.ravel() + force.ravel()).max() <= 1e-12 * np.abs(force).max()
    # damping forces do no net force or torque, and only dissipate
    assert np.abs(force.sum(axis=0)).max() <= 1e-12 * np.abs(force).max()
    assert np.abs(np.cross(x, force).sum(axis=0)).max() <= 1e-11 * np.abs(force).max()
    assert float(np.sum(force * vel)) < 0
    # the isotropic stand-in is exact on a flat rest hinge in its own plane
    _, g0, ids0 = bend.hinge_angle_gradients(v)
    D0 = bending_damping_matrix(0.7, g0, ids0, len(v))
    Di = isotropic_damping_matrix(0.7, g0, ids0, len(v))
    w = np.zeros_like(v)
    w[:, 2] = rng.standard_normal(len(v))
    assert np.abs((D0 - Di) @ w.ravel()).max() <= 1e-12 * np.abs(D0 @ w.ravel()).max()


def test_bending_damping_and_backward_euler_dissipate():
    v, f = sheet(7)
    energy = ShellEnergy([EdgeSpringMembrane(v, f, 20.0), DiscreteShellBending(v, f, 1e-3)])
    x0 = v.copy()
    x0[:, 2] = 0.05 * np.sin(np.pi * v[:, 0]) * np.sin(np.pi * v[:, 1])

    def run(**kw):
        sim = ShellSimulation(v, f, material=SOFT, energy=energy, initial_vertices=x0, gravity=(0, 0, 0),
                              frame_dt=0.02, substeps=1, **kw)
        E0 = _invariants(sim)[0]
        for _ in range(50):
            sim.step()
        return _invariants(sim)[0] / E0

    undamped = run()
    damped = run(bending_damping=2e-4)
    backward = run(integrator="BACKWARD_EULER")
    assert abs(undamped - 1.0) < 0.05  # measured 2.5 % (nonlinear forces: Newmark is not exact)
    assert damped < 0.7 * undamped
    assert backward < 0.7 * undamped


def test_wind_pushes_a_flag_along_the_wind_and_noise_is_deterministic():
    v, f = sheet(6)
    flag = v[:, [0, 2, 1]].copy()  # a vertical flag in the x–z plane, pole along z at x = 0
    pole = flag[:, 0] == 0.0

    def run(noise, seed):
        wind = WindField(strength=2.0, direction=(0.0, 1.0, 0.0), noise=noise, seed=seed)
        sim = ShellSimulation(flag, f, material=SOFT, pinned=pole, gravity=(0, 0, 0), wind=[wind],
                              air_damping=0.5, frame_dt=1 / 24, substeps=2)
        return list(sim.iter_frames(12))[-1]

    calm = run(0.0, 0)
    assert calm[~pole, 1].min() > 0.0 and calm[~pole, 1].mean() > 0.05  # blown along +y
    assert np.abs(calm[~pole, 1] - calm[~pole, 1].mean()).max() < calm[~pole, 1].max()
    gust_a, gust_b, other = run(0.5, 1), run(0.5, 1), run(0.5, 2)
    assert np.array_equal(gust_a, gust_b)
    assert np.abs(gust_a - calm).max() > 1e-3
    assert np.abs(gust_a - other).max() > 1e-3
    # the force is the pressure on the area-weighted normals: a unit square facing the wind feels s·A
    sq, sf = sheet(2)
    wf = wind_forces([WindField(strength=3.0, direction=(0, 0, 1))], 0.0, sq, sf)
    assert wf.sum(axis=0) == pytest.approx([0.0, 0.0, 3.0], abs=1e-12)
    wf = wind_forces([WindField(strength=3.0, direction=(0, 1, 1))], 0.0, sq, sf)
    assert wf.sum(axis=0) == pytest.approx([0.0, 0.0, 3.0 / np.sqrt(2)], abs=1e-12)


def test_wind_flow_is_a_drag_on_the_normal_velocity():
    """A field's ``flow`` adds ``−flow · A (v̄·n̂) n̂`` per face (v̄ the face's mean velocity, a third to each
    corner): on a flat 2 m sheet facing a wind of 3 N/m² and moving with (0.4, −0.7, 0.25) m/s, every vertex
    feels (s − flow·v_z) × its barycentric area along z — the tangential motion no drag — and, being linear
    in v, the drag of a random velocity field is the sum over faces of that formula; no velocity (or
    flow 0) leaves the pressure alone."""
    v, f = sheet(5, 2.0)
    area = lumped_masses(v, f, 1.0)  # barycentric areas, m²
    s, flow, u = 3.0, 1.5, np.array([0.4, -0.7, 0.25])
    wind = WindField(strength=s, direction=(0, 0, 1), flow=flow)
    got = wind_forces([wind], 0.0, v, f, np.tile(u, (len(v), 1)))
    assert np.abs(got[:, :2]).max() <= 1e-12
    assert got[:, 2] == pytest.approx((s - flow * u[2]) * area, rel=1e-12)
    pressure = wind_forces([wind], 0.0, v, f)
    assert pressure[:, 2] == pytest.approx(s * area, rel=1e-12)
    still = wind_forces([WindField(strength=s, direction=(0, 0, 1))], 0.0, v, f, np.tile(u, (len(v), 1)))
    assert np.array_equal(still, pressure)
    # a curved sheet and a random velocity field: the per-face closed form
    rng = np.random.default_rng(3)
    x = v + 0.1 * rng.standard_normal(v.shape)
    vel = rng.standard_normal(v.shape)
    drag = wind_forces([wind], 0.0, x, f, vel) - wind_forces([wind], 0.0, x, f)
    N = np.cross(x[f[:, 1]] - x[f[:, 0]], x[f[:, 2]] - x[f[:, 0]])  # 2 A n̂
    n_hat = N / np.linalg.norm(N, axis=1)[:, None]
    A = 0.5 * np.linalg.norm(N, axis=1)
    vbar = vel[f].mean(axis=1)
    per_face = -flow * A[:, None] * np.einsum("ij,ij->i", vbar, n_hat)[:, None] * n_hat
    expected = np.zeros_like(x)
    for k in range(3):
        np.add.at(expected, f[:, k], per_face / 3.0)
    assert np.abs(drag - expected).max() <= 1e-12 * np.abs(expected).max()


def test_a_point_wind_blows_radially_and_bad_fields_are_refused():
    """``shape='POINT'``: each face feels ``s (n̂·r̂) A n̂`` with ``r̂`` from the field's location to the face's
    centroid (a sheet 1 m above the point: the closed form per face, and the total upward push is below the
    plane field's s·A, by the mean cosine). NaN, a zero direction, an unknown shape, negative noise or flow
    raise ``ValueError``."""
    v, f = sheet(6, 1.0, z=1.0)
    v[:, :2] -= 0.5
    s, loc = 4.0, np.array([0.0, 0.0, 0.0])
    got = wind_forces([WindField(strength=s, location=loc, shape="POINT")], 0.0, v, f)
    N = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    A = 0.5 * np.linalg.norm(N, axis=1)
    n_hat = N / (2 * A)[:, None]
    r = v[f].mean(axis=1) - loc
    r_hat = r / np.linalg.norm(r, axis=1)[:, None]
    per_face = s * (A * np.einsum("ij,ij->i", n_hat, r_hat))[:, None] * n_hat
    expected = np.zeros_like(v)
    for k in range(3):
        np.add.at(expected, f[:, k], per_face / 3.0)
    assert np.abs(got - expected).max() <= 1e-12 * np.abs(expected).max()
    assert 0.8 * s < got[:, 2].sum() < s and np.abs(got[:, :2].sum(axis=0)).max() <= 1e-12  # symmetric: no net side push
    for bad in (dict(strength=np.nan), dict(direction=(0, 0, 0)), dict(shape="SPHERE"), dict(noise=-1.0),
                dict(flow=-0.5), dict(location=(0, np.inf, 0))):
        with pytest.raises(ValueError):
            WindField(**{"strength": 1.0, "direction": (0, 0, 1), **bad})


def test_the_implicit_steps_factor_solves_spd_and_indefinite_jacobians():
    """``integrators._factor``: CHOLMOD where the matrix is positive definite, SuperLU's LU (with or without
    the fill-reducing vertex order) where it is not — an exact Jacobian ``M + βh²∇²E`` of compressed cloth
    can be indefinite —, each solve equal to ``A⁻¹ b`` to round-off."""
    from solvers.shells.integrators import _factor
    from solvers.sparse_cholesky import SparseCholesky

    rng = np.random.default_rng(5)
    n = 30  # 10 vertices × 3
    B = sp.random(n, n, density=0.2, random_state=7) + sp.eye(n)
    spd = (B @ B.T + sp.eye(n)).tocsr()
    indefinite = (spd - 2.0 * sp.diags(np.r_[np.full(6, np.abs(spd.diagonal()).max()), np.zeros(n - 6)])).tocsr()
    assert np.linalg.eigvalsh(indefinite.toarray()).min() < 0 < np.abs(np.linalg.eigvalsh(indefinite.toarray())).min()
    b = rng.standard_normal(n)
    order = (3 * rng.permutation(10)[:, None] + np.arange(3)).ravel()
    for A in (spd, indefinite):
        exact = np.linalg.solve(A.toarray(), b)
        for o in (None, order):
            for symmetric in (True, False):
                for chol in (None, SparseCholesky(block_size=3)):
                    if symmetric and A is indefinite:
                        continue  # symmetric=True promises SPD
                    x = _factor(A, o, symmetric=symmetric, cholesky=chol)(b)
                    assert np.abs(x - exact).max() <= 1e-9 * np.abs(exact).max()


def test_plasticity_keeps_a_crease_past_the_yield_angle_and_springs_back_below():
    v, f = sheet(7, 1.0)
    fold = 1.2  # rad, about the mid line x = 0.5

    def folded(angle):
        x = v.copy()
        right = v[:, 0] > 0.5
        d = v[right, 0] - 0.5
        x[right, 0] = 0.5 + d * np.cos(angle)
        x[right, 2] = d * np.sin(angle)
        return x

    def run(yield_angle):
        energy = ShellEnergy([EdgeSpringMembrane(v, f, 50.0), DiscreteShellBending(v, f, 2e-3)])
        sim = ShellSimulation(v, f, material=SOFT, energy=energy, initial_vertices=folded(fold),
                              gravity=(0, 0, 0), air_damping=3.0, plastic_yield_angle=yield_angle,
                              plastic_rate=50.0, frame_dt=0.02, substeps=1)
        for _ in range(40):
            sim.step()
        theta = sim.bending.hinge_angles(sim.x)
        crease = np.abs(v[sim.bending.hinges.vertices[:, :2]][:, :, 0] - 0.5).max(axis=1) < 1e-9
        return np.abs(theta[crease]).mean(), np.abs(sim.rest_angles[crease]).mean(), sim.stats["plastic_hinges"]

    kept, rest_kept, moved = run(0.3)
    back, rest_back, unmoved = run(1.5)
    assert moved > 0 and unmoved == 0
    assert kept > 0.5 and rest_kept > 0.5  # a crease of several tenths of a radian stays
    assert back < 0.1 and rest_back == 0.0  # elastic: springs back flat


def _curved_shell(n=9, r=0.3):
    """A cylinder patch (half tube) of radius 0.3 — the rest shape of a shell — rolled to radius ``r``
    (same arc lengths: an isometric bend)."""
    u, w = np.meshgrid(np.linspace(0, np.pi * 0.3 / r, n), np.linspace(0, 1, n), indexing="ij")
    v = np.stack([r * np.cos(u), w, r * np.sin(u)], -1).reshape(-1, 3)
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    f = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return v, f


def test_constant_and_exact_jacobian_reach_the_same_steps():
    v, f = _curved_shell()
    energy = lambda: ShellEnergy([EdgeSpringMembrane(v, f, 30.0), CubicShellBending(v, f, 5e-3)])  # noqa: E731
    x0 = _curved_shell(r=0.45)[0]  # opened up isometrically: it springs back while falling and spinning
    spin = np.cross([0.0, 2.0, 0.5], x0 - x0.mean(axis=0))
    runs = {}
    for jac in ("CONSTANT", "EXACT"):
        sim = ShellSimulation(v, f, material=SOFT, energy=energy(), initial_vertices=x0, initial_velocities=spin,
                              jacobian=jac, frame_dt=1 / 24, substeps=2, newton_tol=1e-11)
        runs[jac] = (list(sim.iter_frames(12))[-1], sim.stats)
    dev = np.abs(runs["CONSTANT"][0] - runs["EXACT"][0]).max()
    assert dev <= 1e-8
    assert runs["CONSTANT"][1]["unconverged_steps"] == 0 and runs["EXACT"][1]["unconverged_steps"] == 0
    # the constant Jacobian (turned with the sheet) needs more, cheaper iterations and fewer factorisations
    # (measured 47 against 123 here; the opening shell turns its hinges, which the rest membrane
    # stiffness does not follow, so it does refactorise)
    assert runs["CONSTANT"][1]["jacobian_refactorisations"] < 0.6 * runs["EXACT"][1]["jacobian_refactorisations"]


def test_with_hinge_damping_constant_and_exact_jacobian_reach_the_same_steps():
    """The same opening, spinning shell with Rayleigh hinge damping (c_θ = 2e-4 N·m·s): the exact Jacobian and
    the constant one's refreshes both carry its matrix c_v h c_θ Σ∇θ∇θᵀ, and both reach the same steps; the
    damping takes energy out."""
    v, f = _curved_shell()
    energy = lambda: ShellEnergy([EdgeSpringMembrane(v, f, 30.0), CubicShellBending(v, f, 5e-3)])  # noqa: E731
    x0 = _curved_shell(r=0.45)[0]
    spin = np.cross([0.0, 2.0, 0.5], x0 - x0.mean(axis=0))
    runs = {}
    for jac, damping in (("CONSTANT", 2e-4), ("EXACT", 2e-4), ("CONSTANT", 0.0)):
        sim = ShellSimulation(v, f, material=SOFT, energy=energy(), initial_vertices=x0, initial_velocities=spin,
                              jacobian=jac, frame_dt=1 / 24, substeps=2, newton_tol=1e-11, bending_damping=damping,
                              gravity=(0, 0, 0))
        runs[jac, damping] = (list(sim.iter_frames(8))[-1], dict(sim.stats), sim.kinetic_energy() + sim.potential_energy())
    const, exact, undamped = runs["CONSTANT", 2e-4], runs["EXACT", 2e-4], runs["CONSTANT", 0.0]
    assert np.abs(const[0] - exact[0]).max() <= 1e-8
    assert const[1]["unconverged_steps"] == 0 and exact[1]["unconverged_steps"] == 0
    assert const[1]["jacobian_refactorisations"] > 0  # it refreshed (with the damping matrix)
    assert const[2] < undamped[2]


def test_quasi_newton_pairs_reach_the_same_steps_in_fewer_iterations():
    """The L-BFGS correction of the kept factor (ImplicitSolver.quasi_newton_memory) changes the path, not
    the converged step: the springing, spinning shell of the test above with and without it."""
    v, f = _curved_shell()
    energy = lambda: ShellEnergy([EdgeSpringMembrane(v, f, 30.0), CubicShellBending(v, f, 5e-3)])  # noqa: E731
    x0 = _curved_shell(r=0.45)[0]
    spin = np.cross([0.0, 2.0, 0.5], x0 - x0.mean(axis=0))
    runs = {}
    for memory in (0, 8):
        sim = ShellSimulation(v, f, material=SOFT, energy=energy(), initial_vertices=x0, initial_velocities=spin,
                              frame_dt=1 / 24, substeps=2, newton_tol=1e-11)
        for solver in {id(sim.solver): sim.solver, id(sim.damped_solver): sim.damped_solver}.values():
            solver.quasi_newton_memory = memory
        runs[memory] = (list(sim.iter_frames(12))[-1], sim.stats)
    assert np.abs(runs[8][0] - runs[0][0]).max() <= 1e-8
    assert runs[8][1]["unconverged_steps"] == 0 and runs[0][1]["unconverged_steps"] == 0
    # measured 282 against 311 iterations, 44 against 46 factorisations (tolerance 1e-11: most iterations
    # sit near round-off, where secant pairs carry little; on the benchmark's rubber tube at 6,400 vertices, 1e-7: 107 vs 151)
    assert runs[8][1]["newton_iterations"] < runs[0][1]["newton_iterations"]
    assert runs[8][1]["jacobian_refactorisations"] <= runs[0][1]["jacobian_refactorisations"]


def test_constant_jacobian_falls_back_to_the_exact_one_when_newton_stalls():
    """A stiff sheet hanging from one edge swings through 90°: the rest membrane stiffness points the
    wrong way and the constant-Jacobian iteration stalls, so the solver refactorises (and converges)."""
    v, f = sheet(7)
    stiff = ShellMaterial.from_rigidities(0.1, 1e-4, 5e3, 0.3)
    pinned = v[:, 0] == 0.0
    sim = ShellSimulation(v, f, material=stiff, pinned=pinned, frame_dt=1 / 24, substeps=4, newton_tol=1e-7)
    for _ in range(12):
        sim.step()
    assert sim.stats["jacobian_refactorisations"] > 0
    assert sim.stats["unconverged_steps"] == 0
    assert sim.x[:, 2].min() < -0.5  # it did swing down
    # the same with the exact Jacobian gives the same motion
    ref = ShellSimulation(v, f, material=stiff, pinned=pinned, frame_dt=1 / 24, substeps=4, newton_tol=1e-7,
                          jacobian="EXACT")
    for _ in range(12):
        ref.step()
    assert np.abs(ref.x - sim.x).max() < 1e-5


def _cotton_flag_in_wind(skip, fallback, monkeypatch=None, strength=20.0):
    """A 12 × 12 cotton flag (1 m) pinned along its pole in a gusty wind (the benchmark's kind of scene, where
    the Newmark solve fails again and again), Newmark at 2 substeps; records by step index the Newmark
    solves and the fallback's steps."""
    from solvers.shells import MATERIAL_PRESETS
    from solvers.shells.linear_implicit import LinearlyImplicitStepper

    v, f = sheet(12, 1.0)
    x0 = np.c_[v[:, 0], np.zeros(len(v)), 1.0 - v[:, 1]]
    wind = [WindField(strength=strength, direction=np.array([np.cos(0.5), np.sin(0.5), 0.0]), noise=0.5, seed=1)]
    sim = ShellSimulation(x0, f, material=MATERIAL_PRESETS["COTTON"], pinned=x0[:, 0] == 0.0, wind=wind,
                          frame_dt=1 / 24, substeps=2, air_damping=0.1, step_fallback=fallback)
    sim.fallback_skip_limit = skip
    calls = {"NEWMARK": [], "FALLBACK": []}

    def recording(key, method):
        def recorded(*args, **kwargs):
            calls[key].append(sim.stats["steps"])  # the index of the step being taken
            return method(*args, **kwargs)
        return recorded

    sim.solver.solve = recording("NEWMARK", sim.solver.solve)
    if fallback == "BACKWARD_EULER":
        sim.damped_solver.solve = recording("FALLBACK", sim.damped_solver.solve)
    else:  # (made on first use: recorded through the class, for this simulation's stepper)
        step = LinearlyImplicitStepper.step

        def recorded_step(stepper, *args, **kwargs):
            if stepper.sim is sim:
                calls["FALLBACK"].append(sim.stats["steps"])
            return step(stepper, *args, **kwargs)
        monkeypatch.setattr(LinearlyImplicitStepper, "step", recorded_step)
    for _ in range(24):
        sim.step()
    return sim, calls, x0


def _fallback_schedule(sim, calls, cap):
    """Check each step against the back-off rule; returns (the longest run skipped, resets after failures)."""
    attempts, redone = calls["NEWMARK"], set(calls["FALLBACK"])
    assert len(set(attempts)) == len(attempts)
    skip = backoff = 0
    longest = resets = 0
    for s in range(sim.stats["steps"]):
        if skip:
            assert s not in attempts and s in redone, s
            skip -= 1
            continue
        assert s in attempts, s
        if s in redone:  # redone by the fallback
            backoff = min(2 * backoff or 1, cap)
            skip = backoff
            longest = max(longest, backoff)
        else:
            resets += backoff > 0
            backoff = 0
    assert sim.stats["fallback_skipped_steps"] == sim.stats["steps"] - len(attempts)
    return longest, resets


@pytest.mark.parametrize("fallback", ["LINEARLY_IMPLICIT", "BACKWARD_EULER"])
def test_failed_newmark_steps_back_off_to_the_fallback(fallback, monkeypatch):
    """A Newmark step whose Newton solve failed is redone by the fallback (the linearly implicit step, or
    backward Euler with Newton), and the next 1, 2, 4, 8 (at most ``fallback_skip_limit``, 8 here) steps go
    to it directly, doubling with each failure in a row; a Newmark step that is kept (converged, or close
    enough not to be redone) resets it. Without it (``fallback_skip_limit = 0``) every step pays for a Newmark
    solve that fails first (the backward Euler fallback, measured on the benchmark's 40 × 40 flag: 22 % fewer
    Newton iterations, 1.16 → 0.94 s per frame). After the linear fallback's damped steps the Newmark solve
    in a strong wind fails every time: a gentler wind shows its resets."""
    sim, calls, x0 = _cotton_flag_in_wind(8, fallback, monkeypatch)
    longest, resets = _fallback_schedule(sim, calls, 8)
    if fallback == "LINEARLY_IMPLICIT":
        gentle, gentle_calls, _ = _cotton_flag_in_wind(8, fallback, monkeypatch, strength=5.0)
        resets = _fallback_schedule(gentle, gentle_calls, 8)[1]
        assert sim.stats["linear_fallback_steps"] == len(set(calls["FALLBACK"]))
        assert sim.stats["backward_euler_steps"] == 0
    else:
        assert sim.stats["backward_euler_steps"] == len(set(calls["FALLBACK"]))
        assert sim.stats["linear_fallback_steps"] == 0
    assert longest == 8 and resets >= 1  # the schedule was exercised: doubled to its cap, and reset
    # off: every step tries Newmark first, at more Newton iterations in all
    plain, plain_calls, _ = _cotton_flag_in_wind(0, fallback, monkeypatch)
    assert plain_calls["NEWMARK"] == list(range(plain.stats["steps"])) and plain.stats["fallback_skipped_steps"] == 0
    assert sim.stats["newton_iterations"] < plain.stats["newton_iterations"]
    for run in (sim, plain):
        assert np.isfinite(run.x).all()
        assert np.array_equal(run.x[run.pinned_index], x0[run.pinned_index])


def test_only_the_elastic_part_of_the_initial_acceleration_makes_a_stiff_start():
    """Newmark's first step is a backward Euler step when the initial state is far from elastic equilibrium
    (a flat start of a curved rest shape), not when an external force is strong: a cotton flag at rest in
    its rest shape that a gusty wind meets — a wind that would move its vertices twice the threshold in the
    first predictor — takes an ordinary Newmark step (it took a backward Euler solve of up to 60 Newton
    iterations, which failed there and was redone by the linear step anyway)."""
    from solvers.shells import MATERIAL_PRESETS
    from solvers.shells.forces import lumped_masses

    v, f = sheet(12, 1.0)
    x0 = np.c_[v[:, 0], np.zeros(len(v)), 1.0 - v[:, 1]]
    wind = [WindField(strength=60.0, direction=np.array([np.cos(0.5), np.sin(0.5), 0.0]), noise=0.5, seed=1)]
    cotton = MATERIAL_PRESETS["COTTON"]
    sim = ShellSimulation(x0, f, material=cotton, pinned=x0[:, 0] == 0.0, wind=wind, frame_dt=1 / 24,
                          substeps=2, air_damping=0.1)
    h = sim.dt
    free = ~sim.pinned
    wind_push = 0.25 * h * h * np.abs(sim.a[free] - sim.gravity).max()
    assert wind_push > 2 * 0.1 * sim.mean_edge  # what the rule took for a stiff start
    sim.step()
    assert sim.stats["backward_euler_steps"] == 0
    # a flat start of a rest shape rolled into a quarter cylinder (radius 2/π m): a stiff start
    angle = v[:, 0] * (np.pi / 2)
    radius = 2 / np.pi
    rest = np.c_[radius * np.sin(angle), v[:, 1], radius * (1 - np.cos(angle))]
    curved = ShellSimulation(rest, f, initial_vertices=v, material=cotton, frame_dt=1 / 24, substeps=2,
                             air_damping=0.1)
    elastic = -curved.energy.gradient(v).reshape(-1, 3) / lumped_masses(rest, f, cotton.area_density)[:, None]
    assert 0.25 * curved.dt ** 2 * np.abs(elastic).max() > 0.1 * curved.mean_edge
    curved.step()
    assert curved.stats["backward_euler_steps"] == 1


def test_the_linear_fallback_is_the_linearly_implicit_step_and_much_cheaper(monkeypatch):
    """A redone Newmark step is exactly the step of the Linearly Implicit integrator from the same state (the
    same stepper, a fresh contact state). On the cotton flag in wind the linear fallback leaves fewer steps
    unconverged (only ones kept within 1e-5 of the size: 1 of 48 against 7) in a fraction of the Newton
    iterations of the backward Euler fallback (247 against 1,995; on the benchmark's 40 × 40 flag 170 against
    2,449, 67 ms against 1.0 s per frame)."""
    from solvers.shells import MATERIAL_PRESETS

    linear, _, x0 = _cotton_flag_in_wind(32, "LINEARLY_IMPLICIT", monkeypatch)
    newton, _, _ = _cotton_flag_in_wind(8, "BACKWARD_EULER")
    assert linear.stats["unconverged_steps"] < newton.stats["unconverged_steps"]
    assert linear.stats["linear_fallback_steps"] > linear.stats["steps"] // 2
    assert linear.stats["newton_iterations"] < 0.5 * newton.stats["newton_iterations"]
    # replay one redone step with the Linearly Implicit integrator from the state before it
    v, f = sheet(12, 1.0)
    wind = [WindField(strength=20.0, direction=np.array([np.cos(0.5), np.sin(0.5), 0.0]), noise=0.5, seed=1)]
    kw = dict(material=MATERIAL_PRESETS["COTTON"], pinned=x0[:, 0] == 0.0, wind=wind, frame_dt=1 / 24, substeps=2,
              air_damping=0.1)
    sim = ShellSimulation(x0, f, **kw)
    replayed = 0
    for _ in range(12):
        before = (sim.x.copy(), sim.v.copy(), sim.time, sim.stats["linear_fallback_steps"])
        sim._substep()
        if sim.stats["linear_fallback_steps"] == before[3]:
            continue
        ref = ShellSimulation(x0, f, integrator="LINEARLY_IMPLICIT", initial_vertices=before[0],
                              initial_velocities=before[1], **kw)
        ref.time = before[2]
        ref._substep()
        assert np.array_equal(ref.x, sim.x) and np.array_equal(ref.v, sim.v)
        replayed += 1
    assert replayed >= 3


def test_explicit_needs_a_small_step_and_reports_blow_up():
    v, f = sheet(6)
    stiff = ShellMaterial.from_rigidities(0.1, 1e-4, 2e3, 0.3)
    ok = ShellSimulation(v, f, material=stiff, integrator="EXPLICIT", frame_dt=1 / 24, substeps=200)
    for _ in range(3):
        ok.step()
    assert np.isfinite(ok.x).all() and np.abs(ok.x[:, :2] - v[:, :2]).max() < 1e-6
    x0 = v.copy()
    x0[:, 2] = 0.01 * np.random.default_rng(0).standard_normal(len(v))
    bad = ShellSimulation(v, f, material=stiff, integrator="EXPLICIT", initial_vertices=x0, frame_dt=1 / 24,
                          substeps=1)
    frames = []
    with pytest.raises(ShellSimulationError, match="explicit"):
        for _ in range(200):
            frames.append(bad.step())
    assert np.isfinite(bad.x).all()  # the state is the last good step
    assert len(frames) >= 1


def _bad_inputs():
    """``(ShellSimulation keyword changes, message fragment)``: every refusal of the solver's own checks."""
    v, f = sheet(4)
    no_hinges = ShellEnergy([EdgeSpringMembrane(v, f, 50.0)])
    return [
        (dict(rest_vertices="mesh"), "numeric arrays"),
        (dict(faces=np.c_[f, f[:, :1]]), "triangulate n-gons"),
        (dict(faces=f + 0.5), "integers"),
        (dict(faces=np.where(f == 0, np.nan, f)), "integers"),
        (dict(faces=f + 100), "do not exist"),
        (dict(faces=np.r_[f, [[0, 0, 1]]]), "repeat a vertex"),
        (dict(rest_vertices=np.zeros((16, 3))), "zero size"),
        (dict(model="SPRINGS"), "model must be one of"),
        (dict(membrane="CLOTH"), "membrane must be one of"),
        (dict(jacobian="SECANT"), "jacobian must be one of"),
        (dict(substeps="two"), "whole number"),
        (dict(substeps=1.5), "substeps"),
        (dict(air_damping=-1.0), "air_damping must be at least 0"),
        (dict(air_damping="still"), "air_damping must be a number"),
        (dict(air_damping=np.inf), "air_damping must be finite"),
        (dict(wind=["gale"]), "WindField"),
        (dict(colliders="Sphere"), "ShellColliders"),
        (dict(material=object()), "no area density"),
        (dict(material_axis=np.ones((3, 3))), "material_axis must be"),
        (dict(material_axis=[np.nan, 0.0, 1.0]), "material_axis has NaN"),
        (dict(energy=no_hinges, bending_damping=0.1), "bending damping needs"),
        (dict(energy=no_hinges, plastic_yield_angle=0.1, plastic_rate=1.0), "plasticity needs"),
        (dict(pinned=np.arange(16) < 4, pin_track=([0.0, 0.0], np.zeros((2, 4, 3)))), "strictly increasing"),
        (dict(pinned=np.arange(16) < 4, pin_track=([0.0], np.zeros((1, 3, 3)))), "positions must have shape"),
        (dict(pinned=np.arange(16) < 4, pin_track=([], np.zeros((0, 4, 3)))), "at least one time"),
        (dict(pinned=np.arange(16) < 4, pin_track="up"), "pair"),
        (dict(pinned=np.arange(16) < 4, pin_track=([0.0], np.full((1, 4, 3), np.nan))), "NaN"),
        (dict(initial_velocities=np.full((16, 3), np.inf)), "NaN or infinite"),
    ]


@pytest.mark.parametrize("changes, message", _bad_inputs(), ids=lambda c: str(c)[:40] if isinstance(c, str) else None)
def test_each_bad_input_is_refused_with_its_sentence(changes, message):
    """Every refusal of ShellSimulation's checks says what is wrong (``ShellInputError``, a ``ValueError``) and
    builds nothing."""
    v, f = sheet(4)
    kwargs = dict(rest_vertices=v, faces=f, material=SOFT)
    kwargs.update(changes)
    rest, faces = kwargs.pop("rest_vertices"), kwargs.pop("faces")
    with pytest.raises(ShellInputError, match=message):
        ShellSimulation(rest, faces, **kwargs)


def test_set_rest_angles_needs_hinges():
    v, f = sheet(4)
    sim = ShellSimulation(v, f, material=SOFT, energy=ShellEnergy([EdgeSpringMembrane(v, f, 50.0)]))
    with pytest.raises(ShellInputError, match="no hinges"):
        sim.set_rest_angles(np.zeros(3))


def test_best_rotation_recovers_a_rigid_motion():
    v, f = _curved_shell(5)
    q, r = np.linalg.qr(np.random.default_rng(4).standard_normal((3, 3)))
    R = q * np.sign(np.diag(r))
    if np.linalg.det(R) < 0:
        R[:, 0] *= -1
    m = lumped_masses(v, f, 1.0)
    assert np.abs(best_rotation(v, v @ R.T + [1, 2, 3], m) - R).max() < 1e-12


def test_bad_input_is_reported():
    v, f = sheet(4)
    with pytest.raises(ShellInputError, match="NaN"):
        bad = v.copy()
        bad[0, 0] = np.nan
        ShellSimulation(bad, f, material=SOFT)
    with pytest.raises(ShellInputError):
        ShellSimulation(v[:, :2], f, material=SOFT)
    with pytest.raises(ShellInputError, match="initial_vertices"):
        ShellSimulation(v, f, material=SOFT, initial_vertices=v[:-1])
    with pytest.raises(ShellInputError, match="loose"):
        ShellSimulation(np.vstack([v, [[5.0, 5.0, 5.0]]]), f, material=SOFT)
    with pytest.raises(ShellInputError, match="integrator"):
        ShellSimulation(v, f, material=SOFT, integrator="RK4")
    with pytest.raises(ShellInputError, match="substeps"):
        ShellSimulation(v, f, material=SOFT, substeps=0)
    with pytest.raises(ShellInputError, match="zero area"):
        mid = 0.5 * (v[0] + v[1])
        ShellSimulation(np.vstack([v, [mid]]), np.vstack([f, [[0, 1, len(v)]]]), material=SOFT)
    with pytest.raises(ShellInputError, match="material"):
        ShellSimulation(v, f)
    with pytest.raises(ValueError):
        WindField(strength=1.0, direction=(0, 0, 0))
