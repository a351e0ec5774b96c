"""The linearly implicit backward Euler integrator of shells (solvers/shells/linear_implicit.py; ch. 12 §3.2):
exact on free fall and on linear forces (it is then backward Euler itself), momentum-conserving,
dissipative, pins on their track, the PSD stiffness it factorises, and contact as velocity constraints
(ground, a collider sphere, Coulomb friction on a slope) for stiff cotton as well as a soft sheet."""

import numpy as np
import pytest
import scipy.sparse as sp

from mesh_factory import icosphere, inclined_plane, sheet
from solvers import sparse_cholesky
from solvers.shells import MATERIAL_PRESETS, ShellColliders, ShellMaterial, build_shell_energy
from solvers.shells.materials import ShellEnergy
from solvers.shells.linear_implicit import largest_singular_values, psd_stiffness
from solvers.shells.simulation import ShellSimulation, ShellSimulationError, interpolate_track
from solvers.shells.statics import static_solve
from solvers.sparse_cholesky import available_backends

SOFT = ShellMaterial.from_rigidities(0.1, 1.0e-4, 200.0, 0.3)
LI = "LINEARLY_IMPLICIT"


def test_free_fall_is_backward_euler_exactly():
    """Constant force: v_k = −g k h and z_k = z0 − g h² k(k + 1)/2 (backward Euler), x and y unchanged."""
    v, f = sheet(6, 1.0, z=3.0)
    sim = ShellSimulation(v, f, material=SOFT, air_damping=0.0, integrator=LI, frame_dt=1 / 24, substeps=2)
    for _ in range(24):
        x = sim.step()
    k, h = 48, 1 / 48
    assert np.abs(x[:, 2] - (3.0 - 9.81 * h * h * k * (k + 1) / 2)).max() <= 1e-12 * 3.0
    assert np.abs(x[:, :2] - v[:, :2]).max() <= 1e-12
    assert np.abs(sim.v[:, 2] + 9.81 * k * h).max() <= 1e-12 * 9.81
    assert sim.stats["newton_iterations"] == 48 and sim.stats["unconverged_steps"] == 0
    # the lumped preconditioner is exact on translations: one PCG iteration per substep
    assert sim.stats["linear_iterations"] == 48 and sim.stats["linear_direct_fallbacks"] == 0


def test_with_linear_forces_it_is_backward_euler():
    """A plate with bending only (IBM: E = ½ xᵀ(Q̄ ⊗ I₃)x, linear forces): one Newton step is the whole
    backward Euler step, so it matches the converged BACKWARD_EULER integrator to round-off."""
    v, f = sheet(7, 1.0)
    li, be = _linearly_implicit_and_backward_euler(v, f, lambda: build_shell_energy(v, f, SOFT, membrane="NONE"), 3)
    assert np.abs(li.x - be.x).max() <= 1e-9 * np.abs(be.x).max()


@pytest.mark.parametrize("scale", [1e-12, 1.0, 1e9])
def test_largest_singular_values_in_closed_form(scale):
    """``σ_max`` of 3 × 3 blocks bounds LAPACK's SVD from above within 1e-6 (random, zero, multiples of I₃ —
    exactly —, rank one, repeated singular values) at extreme scales."""
    rng = np.random.default_rng(2)
    B = rng.standard_normal((200, 3, 3))
    B[0] = 0.0
    B[1] = 2.5 * np.eye(3)
    B[2] = np.outer([1.0, 2.0, 3.0], [0.0, 1.0, -1.0])
    B[3] = np.diag([1.0, 1.0, 0.5])
    B[4] = np.diag([-3.0, 1.0, 3.0])
    B *= scale
    expected = np.linalg.norm(B, ord=2, axis=(1, 2))
    got = largest_singular_values(B)
    assert np.all(got >= expected * (1 - 1e-14)) and np.all(got <= expected * (1 + 1e-6))
    assert got[0] == 0.0 and abs(got[1] - 2.5 * scale) <= 1e-15 * scale  # exact on multiples of I₃


def _captured_system(material, n=10, frames=3, z=1.0, with_product=False, **kwargs):
    """A cubic-shell sheet at height ``z`` pinned along one edge and bent by gravity for ``frames``: its
    stepper and the last filtered system (blocks on the stepper's pattern) with its right-hand side (and
    the product the step applies it with)."""
    v, f = sheet(n, 0.5, z=z)
    sim = ShellSimulation(v, f, material=MATERIAL_PRESETS[material], pinned=v[:, 0] < 1e-9, integrator=LI,
                          frame_dt=1 / 24, substeps=2, **kwargs)
    stepper = sim.linear_stepper
    seen = []
    solve = stepper._solve

    def capture(system, rhs, product=None, held=None):
        seen.append((system.copy(), rhs.copy(), product, held))
        return solve(system, rhs, product, held)

    stepper._solve = capture
    stepper.captured = seen  # every substep's (system, rhs, product, fully held vertices)
    for _ in range(frames):
        sim.step()
    system, rhs, product, _ = seen[-1]
    return (sim, stepper, system, rhs, product) if with_product else (sim, stepper, system, rhs)


def test_a_nan_in_the_state_stops_with_a_simulation_error():
    """NaN positions make the system's factorisation fail: the step raises the simulation's own error (the
    bake reports it and keeps its frames), the state is left as it was, nothing else escapes."""
    v, f = sheet(6, 0.5, z=1.0)
    sim = ShellSimulation(v, f, material=MATERIAL_PRESETS["COTTON"], integrator=LI, substeps=2)
    sim.step()
    sim.x[4] = np.nan
    before = sim.time
    with pytest.raises(ShellSimulationError, match="unstable"):
        sim.step()
    assert sim.time == before


def test_the_step_applies_the_filtered_system_without_its_matrix():
    """PCG applies ``S A S + I − S`` through ``A``'s CSR matrix and the filters of the constrained vertices
    (pins and, on the floor, contact normals): the same as the filtered blocks' own matrix."""
    sim, stepper, system, _, product = _captured_system("COTTON", z=0.004, with_product=True, ground_height=0.0,
                                                        collision_thickness=0.003, friction=0.3)
    assert sim.stats["contacts_in_solve"] > 0
    p = np.random.default_rng(5).standard_normal(3 * sim.n)
    expected = stepper.blocks.matrix(system) @ p
    assert np.allclose(product(p), expected, rtol=0, atol=1e-12 * np.abs(expected).max())


@pytest.mark.parametrize("material", ["COTTON", "PAPER"])
def test_the_lumped_preconditioner_bounds_the_system_and_keeps_translations(material):
    """The preconditioner (edge blocks, each hinge's wing-tip block ``B`` lumped as ``σ_max(B) I₃`` onto both
    diagonals) is ``≥`` the system — so it is positive definite whenever the system is — and for cubic
    shells (``B = h² q̄ I₃``, ``q̄ ≥ 0``) applies to a translation exactly as the system does."""
    sim, stepper, system, _ = _captured_system(material)
    A = stepper.blocks.matrix(system).toarray()
    Pm = stepper.narrow.matrix(stepper.preconditioner_blocks(system)).toarray()
    assert stepper.narrow.nb < stepper.blocks.nb
    assert np.linalg.eigvalsh(Pm - A).min() >= -1e-12 * np.abs(A).max()
    free = np.ones(sim.n, bool)
    free[sim.pinned_index] = False
    t = np.tile([0.3, -1.0, 0.7], sim.n)
    rows = np.repeat(free, 3)
    # rows of free vertices away from the pins (a pinned neighbour's filtered block is zero in both)
    assert np.allclose((Pm @ t)[rows], (A @ t)[rows], rtol=0, atol=1e-12 * np.abs(A @ t).max())


def test_the_constant_lumping_is_the_filtered_one_and_bounds_contacts():
    """Cubic shells (the dropped blocks are ``h² q̄ I₃`` alone): the σ lumped once equal those of the filtered
    system's blocks with pins (held blocks left out), and at floor contacts (normal projections, sticking
    vertices held) stay an upper bound, so the preconditioner is still ``≥`` the system."""
    sim, stepper, system, _ = _captured_system("COTTON")
    assert stepper.dropped_blocks_constant
    held = stepper.captured[-1][3]
    assert np.array_equal(held, sim.pinned_index)
    once = stepper.preconditioner_blocks(system, held)
    computed = stepper.preconditioner_blocks(system)
    assert np.allclose(once, computed, rtol=0, atol=1e-14 * np.abs(computed).max())

    sim, stepper, system, _ = _captured_system("COTTON", z=0.004, ground_height=0.0, collision_thickness=0.003,
                                               friction=0.3)
    assert sim.stats["contacts_in_solve"] > 0 and stepper.dropped_blocks_constant
    held = stepper.captured[-1][3]
    assert len(held) > len(sim.pinned_index)  # sticking contact vertices are held too
    once = stepper.preconditioner_blocks(system, held)
    computed = stepper.preconditioner_blocks(system)
    extra = (once - computed)[stepper.narrow.diagonal]  # lumped diagonal: at least the filtered one
    # (to round-off: the held blocks' σ are subtracted from sums of many — measured −1.7e-14 relative)
    assert np.all(np.linalg.eigvalsh(extra) >= -1e-13 * np.abs(computed).max())
    A = stepper.blocks.matrix(system).toarray()
    P = stepper.narrow.matrix(once).toarray()
    assert np.linalg.eigvalsh(P - A).min() >= -1e-12 * np.abs(A).max()


@pytest.mark.parametrize("kwargs", [dict(bending_damping=1e-6), dict(model="DISCRETE_SHELLS")])
def test_varying_wing_tip_blocks_are_lumped_from_the_system(kwargs):
    """Hinge damping or the nonlinear hinge's Gauss–Newton part reach the wing-tip blocks each substep:
    their σ are computed from the filtered system (the step passes no held set)."""
    sim, stepper, _, _ = _captured_system("COTTON", **kwargs)
    assert not stepper.dropped_blocks_constant
    assert all(held is None for *_, held in stepper.captured)


@pytest.mark.parametrize("material,iterations", [("COTTON", 6), ("PAPER", 12)])
def test_pcg_solves_to_its_tolerance(material, iterations):
    """The PCG solve of a captured system agrees with the direct factor of the whole pattern to its
    tolerance (the preconditioned residual tracks the error; 5× margin), within a few iterations, and to
    round-off at a tight tolerance."""
    sim, stepper, system, rhs = _captured_system(material)
    exact = stepper._direct(system, rhs)
    assert sim.linear_tolerance == 1e-3  # the default
    for tol, bound in ((1e-3, 5e-3), (1e-4, 5e-4), (1e-5, 5e-5), (1e-12, 1e-10)):
        sim.linear_tolerance = tol
        before = sim.stats["linear_iterations"]
        x = stepper._solve(system, rhs)
        assert np.linalg.norm(x - exact) <= bound * np.linalg.norm(exact)
        if tol == 1e-5:
            assert 1 <= sim.stats["linear_iterations"] - before <= iterations
    assert sim.stats["linear_direct_fallbacks"] == 0


@pytest.mark.parametrize("material", ["COTTON", "PAPER"])
def test_the_default_tolerance_errs_far_less_than_the_integrator(material):
    """A 1 m sheet swinging down from one edge for a quarter second: the default tolerance (1e-3 of Δv) moves
    it from the solve to round-off by under a quarter of what doubling the substeps does (measured: 0.5 %
    of it on cotton, 5–8 % on paper). (Later frames amplify any difference: such a sheet buckles, and a
    1e-7 m nudge of its start grows to centimetres within a second.)"""
    v, f = sheet(20, 1.0, z=1.0)

    def run(substeps, **kwargs):
        sim = ShellSimulation(v, f, material=MATERIAL_PRESETS[material], pinned=v[:, 0] < 1e-9, integrator=LI,
                              frame_dt=1 / 24, substeps=substeps, linear_max_iterations=200, **kwargs)
        for _ in range(6):
            x = sim.step()
        return x, sim

    tight, _ = run(2, linear_tolerance=1e-12)
    default, sim = run(2)
    finer, _ = run(4, linear_tolerance=1e-12)
    assert sim.linear_tolerance == 1e-3 and sim.stats["linear_direct_fallbacks"] == 0
    solver_error = np.linalg.norm(default - tight, axis=1).max()
    integrator_error = np.linalg.norm(finer - tight, axis=1).max()
    assert 0 < solver_error < 0.25 * integrator_error


def test_pcg_falls_back_to_the_direct_solve():
    """With no PCG iterations allowed, each substep is solved by the factor of the whole pattern; after three
    such substeps PCG is no longer tried. The steps are those of the direct solve."""
    runs = []
    for limit in (0, 20):
        sim, stepper, _, _ = _captured_system("PAPER", linear_max_iterations=limit, linear_tolerance=1e-11)
        runs.append(sim)
    direct, iterative = runs
    assert direct.stats["linear_direct_fallbacks"] == 3 and not direct.linear_stepper.use_pcg
    assert iterative.stats["linear_direct_fallbacks"] == 0 and iterative.linear_stepper.use_pcg
    assert np.abs(direct.x - iterative.x).max() <= 1e-9  # m, on a 0.5 m sheet


def _linearly_implicit_and_backward_euler(v, f, make_energy, seed):
    """Twenty steps of a free, weightless sheet with random initial velocities under ``make_energy()``: the
    linearly implicit and the converged BACKWARD_EULER simulations."""
    v0 = 0.3 * np.random.default_rng(seed).standard_normal(v.shape)
    sims = []
    # the linear solve to round-off (its default tolerance is tested on its own: test_pcg_solves_to_its_tolerance)
    for integrator, extra in ((LI, {"linear_tolerance": 1e-14}),
                              ("BACKWARD_EULER", {"newton_tol": 1e-13, "max_newton": 50})):
        sim = ShellSimulation(v, f, material=SOFT, energy=make_energy(), initial_velocities=v0, gravity=(0, 0, 0),
                              integrator=integrator, frame_dt=0.02, substeps=1, **extra)
        for _ in range(20):
            sim.step()
        sims.append(sim)
    return sims


class _TetherEnergy:
    """``E = ½ k |x_a − x_b|²`` between two far vertices: a term with only its own sparse Hessian, coupling
    vertices no face or hinge couples."""

    def __init__(self, n, a, b, k):
        self.n_vertices, self.a, self.b, self.k = n, a, b, k
        d = np.zeros((3, 3 * n))
        d[:, 3 * a:3 * a + 3] = np.eye(3)
        d[:, 3 * b:3 * b + 3] = -np.eye(3)
        self._H = sp.csr_matrix(k * d.T @ d)

    def energy(self, x):
        return 0.5 * self.k * float(np.sum((x[self.a] - x[self.b]) ** 2))

    def gradient(self, x):
        return (self._H @ np.asarray(x, float).ravel()).reshape(-1, 3)

    def energy_and_gradient(self, x):
        return self.energy(x), self.gradient(x)

    def hessian(self, x):
        return self._H

    def rest_hessian(self):
        return self._H


def test_a_term_coupling_vertices_outside_the_mesh_stencils_widens_the_pattern():
    """A custom term (a tether between opposite corners) is assembled through its own Hessian: the block
    pattern and the Cholesky analysis grow once to hold it, and the step is still exactly backward Euler
    (linear forces: the converged BACKWARD_EULER integrator, to round-off)."""
    v, f = sheet(7, 1.0)

    def tethered():
        return ShellEnergy([*build_shell_energy(v, f, SOFT, membrane="NONE").terms,
                            _TetherEnergy(len(v), 0, len(v) - 1, 50.0)])

    li, be = _linearly_implicit_and_backward_euler(v, f, tethered, 4)
    assert li.linear_stepper.pattern_setups == 2  # the mesh's pattern, then the union with the tether
    assert li.linear_stepper.cholesky.analyses == 1
    assert li.linear_stepper.blocks.block_index(np.array([len(v) - 1]), np.array([0]))[0] >= 0
    assert np.abs(li.x - be.x).max() <= 1e-9 * np.abs(be.x).max()
    assert np.linalg.norm(li.x[0] - li.x[-1]) < np.linalg.norm(v[0] - v[-1])  # the tether pulled


def test_momentum_conserved_and_energy_dissipated():
    """No external force: the linear momentum is kept to round-off (K's rows sum to zero, M is diagonal; the
    stiff solve, cond ~ 10⁶, leaves ~1e-11 of Σ m|v|);
    the total energy of a spinning, bumped cotton sheet only decreases (backward Euler damps)."""
    v, f = sheet(8, 0.5)
    rng = np.random.default_rng(0)
    x0 = v + 0.02 * rng.standard_normal(v.shape)
    v0 = np.cross([0.3, -0.2, 1.0], v - v.mean(axis=0)) + [0.4, 0.1, -0.2]
    sim = ShellSimulation(v, f, initial_vertices=x0, initial_velocities=v0, material=MATERIAL_PRESETS["COTTON"],
                          gravity=(0, 0, 0), air_damping=0.0, integrator=LI, frame_dt=1 / 24, substeps=2)
    p0 = sim.linear_momentum()
    energies = [sim.kinetic_energy() + sim.potential_energy()]
    for _ in range(24):
        sim.step()
        energies.append(sim.kinetic_energy() + sim.potential_energy())
    scale = float(np.sum(sim.masses * np.linalg.norm(v0, axis=1)))
    assert np.abs(sim.linear_momentum() - p0).max() <= 1e-9 * scale
    assert np.all(np.diff(energies) <= 1e-12 * energies[0])


def test_psd_stiffness_is_symmetric_semidefinite_and_matches_a_stretched_hessian():
    """The factorised stand-in of ∇²E: symmetric and PSD at a crumpled state; equal to the exact Hessian for
    stretched springs with a flat plate (where clamping and Gauss–Newton drop nothing)."""
    v, f = sheet(6, 1.0)
    for model in ("CUBIC_SHELLS", "DISCRETE_SHELLS"):
        energy = build_shell_energy(v, f, SOFT, model=model)
        x = v + 0.05 * np.random.default_rng(1).standard_normal(v.shape)
        K = psd_stiffness(energy, x).toarray()
        assert np.abs(K - K.T).max() <= 1e-12 * np.abs(K).max()
        assert np.linalg.eigvalsh(K).min() >= -1e-9 * np.abs(K).max()
    energy = build_shell_energy(v, f, SOFT, model="CUBIC_SHELLS")
    stretched = v * [1.1, 1.1, 1.0]  # every spring longer than at rest, still flat
    exact = sp.csr_matrix(energy.hessian(stretched)).toarray()
    assert np.abs(psd_stiffness(energy, stretched).toarray() - exact).max() <= 1e-10 * np.abs(exact).max()


def test_pinned_vertices_follow_their_track():
    v, f = sheet(6)
    pinned = v[:, 0] == 0.0
    times = np.array([0.0, 0.5, 1.0])
    start = v[pinned]
    track = np.stack([start, start + [0.0, 0.0, 0.3], start + [0.2, 0.0, 0.3]])
    sim = ShellSimulation(v, f, material=SOFT, pinned=pinned, pin_track=(times, track), frame_dt=0.05, substeps=2,
                          integrator=LI)
    for frame in range(1, 21):
        x = sim.step()
        assert np.abs(x[pinned] - interpolate_track(times, track, frame * 0.05)).max() <= 1e-12
    assert (sim.x[~pinned, 2] < 0.3).any()  # the rest hangs under gravity


def test_a_hanging_sheet_comes_to_rest_at_the_static_equilibrium():
    """Its fixed point is f(x) = 0: a cotton sheet pinned along one edge, hanging in the XZ plane, released
    from flat (horizontal), ends where the static Newton solve puts it."""
    n = 7
    v, f = sheet(n, 0.4)
    pinned = v[:, 0] == 0.0
    sim = ShellSimulation(v, f, material=MATERIAL_PRESETS["COTTON"], pinned=pinned, air_damping=2.0, integrator=LI,
                          frame_dt=1 / 24, substeps=2)
    for _ in range(240):
        sim.step()
    gravity = sim.masses[:, None] * np.array([0.0, 0.0, -9.81])
    static, info = static_solve(sim.energy, sim.x, fixed_mask=pinned, external_force=gravity, tol=1e-10)
    assert np.abs(sim.v).max() < 1e-4
    assert np.abs(sim.x - static).max() < 1e-4 * 0.4
    assert sim.x[:, 2].min() < -0.3  # it really hangs down


def test_sheet_dropped_on_the_ground_lands_and_rests_above_the_clearance():
    v, f = sheet(8, 1.0, z=0.3)
    sim = ShellSimulation(v, f, material=MATERIAL_PRESETS["COTTON"], ground_height=0.0, collision_thickness=0.005,
                          friction=0.5, air_damping=1.0, integrator=LI, frame_dt=1 / 24, substeps=2)
    lowest = []
    for _ in range(24):
        lowest.append(sim.step()[:, 2].min())
    assert min(lowest) >= 0.005 - 1e-9  # never inside the clearance
    assert np.abs(sim.x[:, 2] - 0.005).max() < 1e-6  # lying flat on it
    assert np.abs(sim.v).max() < 1e-6
    assert sim.stats["contacts_in_solve"] > 0 and sim.stats["contact_fallbacks"] == 0


@pytest.mark.parametrize("material", ["SOFT", "COTTON"])
def test_cloth_draped_on_a_sphere_stays_outside_and_on_top(material):
    sv, sf = icosphere(2, 0.3)
    colliders = ShellColliders(sv, sf, thickness=0.002)
    v, f = sheet(12, 1.2, z=0.4, centre=True)
    thick = 0.004
    mat = SOFT if material == "SOFT" else MATERIAL_PRESETS["COTTON"]
    sim = ShellSimulation(v, f, material=mat, colliders=colliders, collision_thickness=thick, friction=0.3,
                          air_damping=0.5, frame_dt=1 / 24, substeps=2, integrator=LI)
    for _ in range(24):
        x = sim.step()
        # the icosphere's flat faces lie inside its circumsphere: inside by at most the sagitta
        assert np.linalg.norm(x, axis=1).min() >= 0.3 * np.cos(0.2) + 0.002 + thick - 1e-6
    assert sim.stats["contacts_in_solve"] > 0
    centre = np.argmin(np.linalg.norm(v[:, :2], axis=1))
    # resting on the top: the vertices over the top lie on it at the clearance (the centre vertex itself may
    # ride a fold — 10 cm edges, 1.2 m of cloth on a 0.3 m sphere: measured 1.3 cm above it)
    top = np.linalg.norm(x[:, :2], axis=1) < 0.1
    assert top.sum() >= 3 and np.linalg.norm(x[top], axis=1).min() == pytest.approx(0.3 + 0.006, abs=0.005)
    assert np.linalg.norm(x[centre]) < 0.3 + 0.006 + 0.03
    assert np.linalg.norm(x[centre, :2]) < 0.1  # and it did not slide off (one-diagonal grid: not symmetric)
    assert x[:, 2].min() < 0.2  # the rest hangs down around it


def test_a_sheet_at_rest_on_a_frictionless_floor_starts_sliding_at_once():
    """μ = 0: a sheet lying still on the floor, then pushed sideways by a horizontal acceleration of 1 m/s²,
    slides as backward Euler from the first substep on, travel h² a k(k + 1)/2 — no vertex at rest counts
    as stuck by friction when there is none (budget μλ = 0)."""
    v, f = sheet(5, 0.3, z=0.003)
    sim = ShellSimulation(v, f, material=SOFT, ground_height=0.0, collision_thickness=0.003, friction=0.0,
                          air_damping=0.0, integrator=LI, frame_dt=1 / 24, substeps=2)
    for _ in range(4):
        sim.step()
    assert np.abs(sim.x - v).max() < 1e-10  # at rest on the floor (in-plane: the linear solve's tolerance)
    start = sim.x.copy()
    sim.gravity = np.array([1.0, 0.0, -9.81])
    for _ in range(24):
        sim.step()
    k, h = 48, 1 / 48
    assert np.allclose(sim.x[:, 0] - start[:, 0], h * h * k * (k + 1) / 2, rtol=1e-9, atol=0)
    assert np.abs(sim.x[:, 1:] - start[:, 1:]).max() < 1e-10  # round-off of the iterative solve (cond ~ 10⁶)


def _slope(angle, mu):
    return ShellColliders(*inclined_plane(angle), thickness=0.0, friction=mu)


@pytest.mark.parametrize("mu,slides", [(0.0, True), (0.2, True), (0.8, False)])
def test_friction_holds_a_sheet_on_a_slope_only_when_high(mu, slides):
    """Frictionless: it slides as backward Euler under g sin α (travel g sin α h² k(k + 1)/2 after k steps);
    μ = 0.2 < tan 20°: lying at rest, it sticks for its first substep (static friction, checked against the
    cone after the solve), then slides under kinetic friction, g (sin α − μ cos α) — travel
    a h² (k − 1) k / 2, the impulse μλ of the previous substep against the slide in each solve;
    μ = 0.8 > tan 20°: it stays."""
    angle = np.radians(20.0)
    v, f = sheet(4, 0.3, centre=True)
    c, s = np.cos(angle), np.sin(angle)
    thick = 0.003
    normal = np.array([-s, 0.0, c])
    x0 = np.stack([v[:, 0] * c, v[:, 1], v[:, 0] * s], 1) + thick * normal  # lying on the slope
    sim = ShellSimulation(x0, f, material=SOFT, colliders=_slope(angle, mu), collision_thickness=thick,
                          frame_dt=1 / 24, substeps=2, integrator=LI)
    for _ in range(24):
        sim.step()
    travel = float((sim.x - x0).mean(axis=0) @ -np.array([c, 0.0, s]))
    if slides:
        k, h = 48, 1 / 48
        accel = 9.81 * (np.sin(angle) - mu * np.cos(angle))
        sliding_steps = k if mu == 0.0 else k - 1  # (frictionless: never held, not even for a substep)
        # exact for the rigidly sliding sheet (measured 1e-13)
        assert travel == pytest.approx(accel * h * h * sliding_steps * (sliding_steps + 1) / 2, rel=1e-9), travel
    else:
        assert abs(travel) < 1e-4
    assert ((sim.x - x0) @ normal).min() > -1e-6  # it stays on the slope


@pytest.mark.parametrize("mu", [0.3, 1.0])
@pytest.mark.parametrize("stretch", [1.05, 1.2])
def test_a_stretched_sheet_on_a_floor_with_friction_contracts(mu, stretch):
    """A cotton sheet lying on the floor stretched by 5 or 20 %: its tension (about 10⁴ N/m × the strain) is
    far beyond what friction can hold (μ m g per vertex, millinewtons), so it contracts to its rest size within
    a few frames and lies still. Friction inside the step's solve: the vertex's own velocity change μλ/m after it
    held it stretched for ever (measured: 3–10 % left after a second, whatever μ) — each substep stopped the
    vertices the springs pull, which then stuck, broke away and were stopped again."""
    v, f = sheet(10, 0.5, z=0.0, centre=True)
    e = np.unique(np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1), axis=0)
    rest = np.linalg.norm(v[e[:, 1]] - v[e[:, 0]], axis=1)
    x0 = v * [stretch, stretch, 1.0] + [0.0, 0.0, 0.005]
    sim = ShellSimulation(v, f, initial_vertices=x0, material=MATERIAL_PRESETS["COTTON"], ground_height=0.0,
                          collision_thickness=0.005, friction=mu, air_damping=0.1, frame_dt=1 / 24, substeps=2,
                          integrator=LI)
    for _ in range(12):
        sim.step()
    strain = np.abs(np.linalg.norm(sim.x[e[:, 1]] - sim.x[e[:, 0]], axis=1) / rest - 1.0)
    assert strain.max() < 1e-3
    assert np.abs(sim.x[:, 2] - 0.005).max() < 1e-6  # on the floor, at its clearance
    assert np.abs(sim.v).max() < 1e-3
    centre = np.mean(sim.x[:, :2], axis=0)
    assert np.abs(centre).max() < 1e-6  # it contracted about its centre, friction or not (symmetric forces)


def test_a_sheet_sliding_on_a_floor_stops_under_kinetic_friction():
    """Cotton lying on a floor, thrown sideways at 1 m/s (μ = 0.5, no air): each substep its velocity drops
    by μ g h — the first by μ times the impulse that holds its weight (a new contact), then by μλ of the
    previous substep's solve — so after k substeps it is v₀ − k μ g h (backward Euler, the whole sheet
    alike). The substep whose friction turns the slide round is kept as solved (it moves back by less than
    μ g h²); from the next on it sticks: velocity exactly zero, where it is, at the clearance."""
    v, f = sheet(8, 0.4, z=0.005, centre=True)
    mu, v0, h, g = 0.5, 1.0, 1 / 48, 9.81
    sim = ShellSimulation(v, f, material=MATERIAL_PRESETS["COTTON"], ground_height=0.0, collision_thickness=0.005,
                          friction=mu, air_damping=0.0, frame_dt=1 / 24, substeps=2, integrator=LI)
    sim.v[:, 0] = v0
    for _ in range(12):
        sim.step()
    turning = int(np.floor(v0 / (mu * g * h))) + 1  # the substep that turns it round
    expected = h * sum(v0 - k * mu * g * h for k in range(1, turning + 1))
    travel = sim.x[:, 0] - v[:, 0]
    assert np.abs(travel - expected).max() <= 1e-9 * expected
    assert np.all(sim.v == 0.0)
    at_rest = sim.x.copy()
    for _ in range(12):
        sim.step()
    assert np.all(sim.x == at_rest) and np.all(sim.v == 0.0)
    assert np.abs(sim.x[:, 2] - 0.005).max() < 1e-12


@pytest.mark.parametrize("preset", ["COTTON", "SILK"])
def test_a_sheet_lifted_off_a_table_by_an_edge_comes_to_rest(preset):
    """A 0.5 m sheet lying on a table (μ = 0.5) has one edge lifted 0.25 m within a second and then held:
    it hangs from the edge, its far part on the table, and comes to rest — after the lift the total
    energy (kinetic, elastic, gravity) never rises from frame to frame by more than a micro-joule, and
    in the fifth second no vertex moves faster than 1 mm/s. Friction applied after the solve, as a
    vertex's own velocity change (μλ/m, or the stop of a turned slide), stored the slide it took out as
    stretch of the stiff membrane: measured, the sheet gained up to 0.024 J in a substep and its edge
    vertices chattered at 3–8 cm/s for ever."""
    v, f = sheet(12, 0.5, z=0.005)
    pinned = v[:, 0] < v[:, 0].min() + 1e-9
    times = np.append(np.linspace(0.0, 1.0, 25), 100.0)
    track = np.repeat(v[pinned][None], len(times), axis=0)
    track[:25, :, 2] += 0.25 * times[:25, None]
    track[25] = track[24]
    sim = ShellSimulation(v, f, material=MATERIAL_PRESETS[preset], ground_height=0.0, collision_thickness=0.005,
                          friction=0.5, air_damping=0.5, pinned=pinned, pin_track=(times, track),
                          frame_dt=1 / 24, substeps=2, integrator=LI)
    m = sim.masses

    def total_energy():
        return (0.5 * np.einsum("i,ij,ij->", m, sim.v, sim.v) + sim.energy.energy(sim.x)
                + 9.81 * float(m @ sim.x[:, 2]))

    energies, speeds = [], []
    for _ in range(120):
        sim.step()
        energies.append(total_energy())
        speeds.append(np.abs(sim.v).max())
    assert np.diff(energies[25:]).max() < 1e-6
    assert max(speeds[96:]) < 1e-3
    assert sim.x[:, 2].min() >= 0.005 - 1e-9  # on the table at its clearance, not in it
    assert np.sum(sim.x[:, 2] < 0.006) >= 24  # two rows of it and more still lie on the table


@pytest.mark.parametrize("backend", available_backends())
def test_the_kept_analysis_is_that_of_the_unconstrained_system(backend, monkeypatch):
    """The sparse Cholesky analysis (fill-reducing order, supernodes) of the preconditioner's edge pattern is
    done once, on the first substep: from the mesh's edges, not from the constrained system — for a sheet
    lying on a floor that holds only the in-plane blocks (the normal velocity is prescribed), and once
    friction holds every vertex, none at all. Measured on 33 × 24 paper, lifted off such a floor by a bar
    (SuperLU): 3.4M L+U non-zeros (560 ms per factorisation) with the order of the in-plane pattern, 0.44M
    (24 ms) with the unconstrained one. A bent sheet's preconditioner then factorises without a new
    analysis and solves exactly."""
    import scipy.sparse.linalg as spla

    monkeypatch.setattr(sparse_cholesky, "default_backend", lambda: backend)
    v, f = sheet(16, 0.3, z=0.003)
    sim = ShellSimulation(v, f, model="DISCRETE_SHELLS", material=MATERIAL_PRESETS["PAPER"], ground_height=0.0,
                          collision_thickness=0.003, friction=0.5, integrator=LI, frame_dt=1 / 24, substeps=2)
    for _ in range(3):
        sim.step()
    stepper = sim.linear_stepper
    chol = stepper.cholesky
    assert len(stepper._sticking) == len(v)  # all held: the constrained system is the identity
    assert chol.backend == backend and chol.analyses == 1
    rng = np.random.default_rng(1)
    K = psd_stiffness(sim.energy, sim.x + 1e-3 * rng.standard_normal(sim.x.shape))  # a bent sheet
    system = stepper.blocks.from_sparse(sp.diags(np.repeat(sim.masses, 3)) + sim.dt ** 2 * K)
    assert stepper.narrow.nb < stepper.blocks.nb  # the hinges' wing-tip couplings are lumped
    A = stepper.narrow.matrix(stepper.preconditioner_blocks(system))
    b = rng.standard_normal(A.shape[0])
    y = chol.factor(A).solve(b)
    assert chol.analyses == 1  # its pattern lies in the kept analysis
    assert np.allclose(A @ y, b, rtol=0, atol=1e-9 * np.abs(b).max())
    if backend == "SUPERLU":
        fresh = sparse_cholesky.SparseCholesky(A, backend="SUPERLU", block_size=3)._order

        def fill(perm):
            lu = spla.splu(sp.csc_matrix(A[perm][:, perm]), permc_spec="NATURAL", diag_pivot_thresh=0.0,
                           options={"SymmetricMode": True})
            return lu.L.nnz + lu.U.nnz

        assert fill(chol._order) <= 1.05 * fill(fresh)


@pytest.mark.skipif(len(available_backends()) < 2, reason="needs CHOLMOD and SuperLU to compare")
def test_cholmod_and_superlu_take_the_same_steps(monkeypatch):
    """The backend is a speed choice only: cotton pinned at a corner falling onto a sphere (pins, then
    contacts with friction in the solve) takes the same steps with CHOLMOD and with SuperLU (the fallback
    where cvxopt is not shipped), to round-off, up to and including the first frame with contacts. (Later
    a vertex at the edge of the contact band can be caught by one and not the other — round-off decides —
    and the runs part by millimetres.)"""
    sims = {}
    for backend in ("CHOLMOD", "SUPERLU"):
        monkeypatch.setattr(sparse_cholesky, "default_backend", lambda b=backend: b)
        sv, sf = icosphere(2, 0.3)
        v, f = sheet(12, 1.2, z=0.4, centre=True)
        pinned = np.zeros(len(v), bool)
        pinned[0] = True
        sims[backend] = ShellSimulation(v, f, material=MATERIAL_PRESETS["COTTON"], colliders=ShellColliders(sv, sf),
                                        collision_thickness=0.004, friction=0.3, pinned=pinned, air_damping=0.5,
                                        frame_dt=1 / 24, substeps=2, integrator=LI)
        sims[backend].step()  # the Cholesky is made (with this backend) on the first substep
        assert sims[backend].linear_stepper.cholesky.backend == backend
    a, b = sims["CHOLMOD"], sims["SUPERLU"]
    for _ in range(12):
        a.step()
        b.step()
        assert np.abs(a.x - b.x).max() < 1e-12 * 1.2
        assert a.stats["contacts_in_solve"] == b.stats["contacts_in_solve"]
        if a.stats["contacts_in_solve"] > 0:
            break
    assert a.stats["contacts_in_solve"] > 0


def test_plastic_flow_of_a_cubic_shell_renews_the_constant_part():
    """Plasticity moves a cubic shell's rest angles, and with them its ``Q̄_θ̄`` (``rest_hessian_revision``):
    the step's constant part ``M (1 + h c_air) + h² Q̄_θ̄ ⊗ I₃`` and its lumped wing-tip σ follow it."""
    v, f = sheet(8, 0.4, z=1.0)
    sim = ShellSimulation(v, f, material=MATERIAL_PRESETS["PAPER"], pinned=v[:, 0] < 1e-9, integrator=LI,
                          frame_dt=1 / 24, substeps=2, plastic_yield_angle=0.02, plastic_rate=50.0)
    for _ in range(4):
        sim.step()
    assert sim.stats["plastic_hinges"] > 0 and sim.bending.rest_hessian_revision > 0
    stepper = sim.linear_stepper
    stepper._system_blocks(sim.x)
    P, h = stepper.blocks, sim.dt
    expected = h * h * P.from_sparse(sim.bending.rest_hessian())
    P.add_diagonal(expected, sim.masses * (1.0 + h * sim.air_damping))
    assert np.allclose(stepper._constant_A, expected, rtol=0, atol=1e-14 * np.abs(expected).max())
    assert np.allclose(stepper._constant_sigma, largest_singular_values(expected[stepper._dropped]), rtol=1e-12)


def test_compressed_springs_at_a_collider_keep_a_transverse_stiffness():
    """The spring blocks' compressive transverse factor ``1 − |ē|/|e| < 0``: clamped to 0, or its absolute value
    (per spring); stretched springs are the same either way."""
    from solvers.shells.integrators import spring_gauss_newton_blocks
    from solvers.shells.membrane import EdgeSpringMembrane

    v, f = sheet(4, 1.0)
    springs = EdgeSpringMembrane(v, f, 10.0)
    x = v.copy()
    x[:, 0] *= 0.9  # compressed along x, the same along y
    e, clamp = spring_gauss_newton_blocks(springs, x)
    _, absolute = spring_gauss_newton_blocks(springs, x, "ABSOLUTE")
    d = x[e[:, 1]] - x[e[:, 0]]
    length = np.linalg.norm(d, axis=1)
    strain = 1.0 - np.asarray(springs.rest_lengths) / length
    u = d / length[:, None]
    k2 = 2.0 * np.asarray(springs.stiffness, float)[:, None, None]
    uu = u[:, :, None] * u[:, None, :]
    assert np.allclose(absolute, k2 * (uu + np.abs(strain)[:, None, None] * (np.eye(3) - uu)), rtol=1e-12, atol=0)
    assert np.allclose(clamp, k2 * (uu + np.maximum(strain, 0)[:, None, None] * (np.eye(3) - uu)), rtol=1e-12, atol=0)
    compressed = strain < -1e-12
    assert compressed.any() and np.allclose(clamp[~compressed], absolute[~compressed], rtol=1e-12, atol=0)
    _, mixed = spring_gauss_newton_blocks(springs, x, compressed & (np.arange(len(e)) % 2 == 0))
    pick = compressed & (np.arange(len(e)) % 2 == 0)
    assert np.allclose(mixed[pick], absolute[pick]) and np.allclose(mixed[~pick], clamp[~pick])
    with pytest.raises(ValueError):
        spring_gauss_newton_blocks(springs, x, "NONE")


def test_spring_gauss_newton_hessian_on_the_membranes_kept_pattern():
    """The clamped spring Hessian of a Newton refresh is summed on the membrane's own kept csr pattern (one
    bincount); a spring term without one gets the same matrix from coordinates. Stretched everywhere it is
    the exact Hessian; compressed springs lose exactly their negative transverse part."""
    from solvers.shells.integrators import spring_gauss_newton_hessian
    from solvers.shells.membrane import EdgeSpringMembrane

    v, f = sheet(6, 1.0)
    springs = EdgeSpringMembrane(v, f, 10.0)

    class PlainSprings:  # the same springs, no assembler of their own
        edges, rest_lengths, stiffness = springs.edges, springs.rest_lengths, springs.stiffness

    rng = np.random.default_rng(3)
    bent = v + 0.05 * rng.standard_normal(v.shape)
    stretched = 1.5 * (v + 0.01 * rng.standard_normal(v.shape))

    def lengths(x):
        e = springs.edges
        return np.linalg.norm(x[e[:, 1]] - x[e[:, 0]], axis=1)

    assert (lengths(bent) < springs.rest_lengths).any() and (lengths(stretched) > springs.rest_lengths).all()
    for x in (bent, stretched):
        kept = spring_gauss_newton_hessian(springs, x)
        plain = spring_gauss_newton_hessian(PlainSprings(), x)
        assert isinstance(kept, sp.csr_matrix) and kept.shape == plain.shape == (3 * len(v), 3 * len(v))
        assert abs(kept - plain).max() <= 1e-13 * abs(plain).max()
        assert abs(kept - kept.T).max() <= 1e-13 * abs(plain).max()
    exact = springs.hessian(stretched)
    assert abs(spring_gauss_newton_hessian(springs, stretched) - exact).max() <= 1e-12 * abs(exact).max()
    # on the mixed state the difference is the compressed springs' 2k(1 − |ē|/|e|)(I − êêᵀ), negative semidefinite
    dropped = np.linalg.eigvalsh((springs.hessian(bent) - spring_gauss_newton_hessian(springs, bent)).toarray())
    assert dropped.max() <= 1e-12 * abs(exact).max() and dropped.min() < -1e-3 * abs(exact).max()


def test_a_released_contact_is_not_carried_deep_into_the_collider():
    """Cotton settling on a sphere: a contact released because its constraint pulled is free in the next
    substep, where its still-held neighbours' compressed springs, with no transverse stiffness in the step's
    matrix, let it move across them at almost no cost — measured up to 8.6 cm into the 0.35 m sphere
    (26 cm at 80 × 80 vertices) before the projection after the step put it back. With the absolute
    transverse stiffness for the springs at the collider: 4 mm (2 mm), the same cost per substep."""
    sv, sf = icosphere(4, 0.35)
    a, b, c = sv[sf[:, 0]], sv[sf[:, 1]], sv[sf[:, 2]]
    planes = np.cross(b - a, c - a)
    inscribed = np.abs(np.einsum("ij,ij->i", a, planes / np.linalg.norm(planes, axis=1)[:, None])).min()
    v, f = sheet(40, 1.0, z=0.6, centre=True)
    sim = ShellSimulation(v, f, material=MATERIAL_PRESETS["COTTON"], colliders=ShellColliders(sv, sf), integrator=LI,
                          frame_dt=1 / 24, substeps=2, air_damping=0.1, friction=0.3, collision_thickness=0.002)
    stepper = sim.linear_stepper
    step = stepper.step
    depth = []

    def measured(*args):
        out = step(*args)
        depth.append(inscribed - np.linalg.norm(out[0], axis=1).min())  # before the projection after the step
        return out

    stepper.step = measured
    for _ in range(24):
        sim.step()
    assert sim.stats["contacts_in_solve"] > 10000
    assert max(depth) < 0.01  # m


@pytest.mark.parametrize("integrator", ["LINEARLY_IMPLICIT", "NEWMARK"])
def test_stvk_cotton_flag_in_wind_bakes(integrator):
    """St. Venant–Kirchhoff cotton (16 × 16, pinned along its pole) in a gusty wind, 2 substeps: the linearly
    implicit step uses each face's Hessian with its negative eigenvalues dropped (the exact one, indefinite
    where the sheet is compressed, stopped the first substep as 'unstable'), so both it and Newmark, whose
    failed substeps it redoes, bake every frame with the pins in place."""
    from solvers.shells.forces import WindField

    v, f = sheet(16, 1.0)
    x0 = np.c_[v[:, 0], np.zeros(len(v)), 1.0 - v[:, 1]]
    wind = [WindField(strength=20.0, direction=np.array([np.cos(0.5), np.sin(0.5), 0.0]), noise=0.5, seed=1)]
    sim = ShellSimulation(x0, f, material=MATERIAL_PRESETS["COTTON"], membrane="STVK", pinned=x0[:, 0] == 0.0,
                          wind=wind, frame_dt=1 / 24, substeps=2, air_damping=0.1, integrator=integrator,
                          strain_limit=0.1)
    for _ in range(24):
        sim.step()
    assert np.isfinite(sim.x).all() and np.array_equal(sim.x[sim.pinned_index], x0[sim.pinned_index])
    assert sim.x[:, 1].mean() > 0.05  # blown downwind
    if integrator == "NEWMARK":
        assert sim.stats["linear_fallback_steps"] > 0
