"""Discrete elastic rods in time: projection, symplectic Euler, implicit step, clamps, batching (ch. 6 §7–§8)."""

import numpy as np
import pytest

from solvers.rods import RodModel, RodSimulation, RodTopology, circle_points, max_strain, rod_stiffness


def _soft_rope(n, length=1.5, radius=0.005):
    """A 1.5 m soft rope (r = 5 mm, ρ = 1000 kg/m³, E = 1 MPa), straight along +x."""
    p = rod_stiffness(youngs_modulus=1e6, density=1000.0, radius=radius)
    rest = np.c_[np.linspace(0, length, n), np.zeros(n), np.zeros(n)]
    topo = RodTopology.from_counts([n])
    return RodModel(topo, rest, bending_stiffness=p["bending_stiffness"], twist_stiffness=p["twist_stiffness"],
                    linear_density=p["linear_density"], naturally_straight=True)


def _free_batch():
    """An anisotropic, naturally curved open rod and a twisted ring, moving freely, in one state."""
    k = 15
    topo = RodTopology.from_counts([k, 8], [False, True])
    s = np.linspace(0, 1, k)
    rest = np.vstack([np.c_[s, 0.2 * np.sin(3 * s), 0 * s], circle_points(8, 0.3) + [0, 0, 1]])
    model = RodModel(topo, rest, bending_stiffness=np.array([[2e-3, 0], [0, 1e-3]]), twist_stiffness=1e-3, linear_density=0.1)
    rng = np.random.default_rng(0)
    x0 = rest.copy()
    x0[:k, 2] += 0.05 * np.sin(4 * s)
    v0 = 0.3 * rng.standard_normal(rest.shape)
    return model, x0, v0


def test_gravity_swings_a_clamped_rope_down_and_projection_keeps_lengths():
    model = _soft_rope(24)
    sim = RodSimulation(model, clamp_start=True, gravity=(0, 0, -9.81), dt=1 / 240, integrator="implicit")
    x0 = sim.x.copy()
    strains, iters = [], []
    for _ in range(120):  # 0.5 s
        sim.advance()
        strains.append(max_strain(model.topology, sim.x, model.rest_lengths))
        iters.append(sim.last_projection_iterations)
    assert max(strains) < 1e-8  # inextensibility after projection (§8.1)
    assert max(iters) <= 6
    assert np.array_equal(sim.x[:2], x0[:2])  # the clamped edge does not move
    assert sim.x[-1, 2] < -0.9 and abs(sim.x[:, 1]).max() < 1e-12  # swung down, stays in its plane
    assert np.linalg.norm(sim.x[-1] - sim.x[0]) <= 1.5 + 1e-9


def test_symplectic_euler_with_shake_conserves_momenta_and_energy():
    """Free rods, no damping, no gravity: linear and angular momentum exact, energy bounded (ch. 12 §4.3)."""
    model, x0, v0 = _free_batch()
    sim = RodSimulation(model, x0, v0, dt=5e-4, integrator="symplectic", projection="shake", ring_twist=[0, 3.0])
    p0, l0 = sim.momentum()
    e0 = sim.energy()["total"]
    energies = []
    for _ in range(300):
        sim.advance()
        energies.append(sim.energy()["total"])
    p1, l1 = sim.momentum()
    assert np.abs(p1 - p0).max() < 1e-11
    assert np.abs(l1 - l0).max() < 1e-11
    assert max(abs(e - e0) for e in energies) < 2e-3 * e0
    assert sim.projection_fallbacks == 0 and sim.last_strain < 1e-8


def test_fast_projection_conserves_linear_momentum_and_dissipates_a_little():
    model, x0, v0 = _free_batch()
    sim = RodSimulation(model, x0, v0, dt=5e-4, integrator="symplectic", projection="fast", ring_twist=[0, 3.0])
    p0, l0 = sim.momentum()
    e0 = sim.energy()["total"]
    for _ in range(300):
        sim.advance()
    p1, l1 = sim.momentum()
    assert np.abs(p1 - p0).max() < 1e-11
    assert np.abs(l1 - l0).max() < 1e-3 * np.abs(l0).max()
    assert sim.energy()["total"] <= e0 * (1 + 1e-6)


def test_implicit_step_runs_a_200_vertex_rope_where_explicit_blows_up():
    model = _soft_rope(200)
    h = 1 / 240  # 24 fps with 10 substeps; the explicit bending limit here is ~3e-4 s
    sim = RodSimulation(model, clamp_start=True, gravity=(0, 0, -9.81), dt=h, integrator="implicit")
    e0 = sim.energy()["total"]
    for _ in range(48):
        sim.advance()
    assert np.isfinite(sim.x).all() and sim.last_strain < 1e-8
    assert sim.energy()["total"] <= e0 + 1e-9
    assert sim.x[-1, 2] == pytest.approx(-0.5 * 9.81 * 0.2**2, rel=0.1)  # the tip starts in free fall
    explicit = RodSimulation(model, clamp_start=True, gravity=(0, 0, -9.81), dt=h, integrator="symplectic")
    with pytest.raises(FloatingPointError, match="unstable"):
        for _ in range(48):
            explicit.advance()


def test_batched_rods_match_separate_simulations():
    rods = []
    for seed, n in ((0, 9), (1, 14)):
        rng = np.random.default_rng(seed)
        s = np.linspace(0, 1, n)
        rods.append(np.c_[s, 0.1 * rng.standard_normal(n), 0.3 * np.sin(2 * s)])
    opts = dict(bending_stiffness=np.array([[1e-3, 2e-4], [2e-4, 5e-4]]), twist_stiffness=4e-4, linear_density=0.05)
    sims = [RodSimulation(RodModel(RodTopology.from_counts([len(r)]), r, **opts), clamp_start=True,
                          gravity=(0, 0, -9.81), dt=2e-3, drag=0.01) for r in rods]
    both = RodSimulation(RodModel(RodTopology.from_counts([9, 14]), np.vstack(rods), **opts), clamp_start=True,
                         gravity=(0, 0, -9.81), dt=2e-3, drag=0.01)
    for _ in range(40):
        both.advance()
        for s in sims:
            s.advance()
    assert np.abs(both.x - np.vstack([s.x for s in sims])).max() < 1e-10
    assert np.abs(both.theta - np.concatenate([s.theta for s in sims])).max() < 1e-8


def test_drag_dissipates_energy():
    model = _soft_rope(16)
    sim = RodSimulation(model, clamp_start=True, gravity=(0, 0, -9.81), dt=1 / 240, drag=0.05, projection="shake")
    free = RodSimulation(model, clamp_start=True, gravity=(0, 0, -9.81), dt=1 / 240, projection="shake")
    for _ in range(240):
        sim.advance()
        free.advance()
    assert sim.energy()["total"] < free.energy()["total"] - 0.05


def test_clamp_twist_schedule_twists_a_straight_rod_uniformly():
    """Both ends clamped, the end turned by 2 turns over 0.2 s: θ^n − θ^0 = 4π and uniform twist (eq. 5)."""
    n = 12
    rest = np.c_[np.linspace(0, 1, n), np.zeros(n), np.zeros(n)]
    model = RodModel(RodTopology.from_counts([n]), rest, bending_stiffness=1e-3, twist_stiffness=8e-4,
                     linear_density=0.05, naturally_straight=True)
    turns = lambda t: (0.0, 2 * 2 * np.pi * min(t / 0.2, 1.0))
    sim = RodSimulation(model, clamp_start=True, clamp_end=True, twist_schedule=turns, dt=1e-3)
    for _ in range(250):
        sim.advance()
    th = sim.theta
    assert th[-1] - th[0] == pytest.approx(4 * np.pi, abs=1e-9)
    m = model.twist(th, sim.ref_twist)
    assert np.allclose(m / model.rest_joint_lengths, 4 * np.pi / model.rest_joint_lengths.sum(), rtol=1e-9)
    assert np.abs(sim.x[:, 1:]).max() < 1e-9  # below the buckling threshold the rod stays straight


def test_extensible_rod_stretches_under_gravity():
    n = 10
    rest = np.c_[np.zeros(n), np.zeros(n), -np.linspace(0, 1, n)]
    model = RodModel(RodTopology.from_counts([n]), rest, bending_stiffness=1e-4, twist_stiffness=1e-4,
                     linear_density=1.0, stretch_stiffness=50.0, naturally_straight=True)
    sim = RodSimulation(model, clamp_start=True, gravity=(0, 0, -9.81), dt=2e-3, drag=2.0)
    for _ in range(1500):
        sim.advance()
    # a hanging bar: total extension ρ g L² / (2 k), less the clamped first edge
    L, lc = 1.0, 1.0 / (n - 1)
    expected = 9.81 * (L - lc) ** 2 / (2 * 50.0)
    assert -sim.x[-1, 2] - L == pytest.approx(expected, rel=0.05)


def test_bad_simulation_input():
    model = _soft_rope(5)
    with pytest.raises(ValueError, match="time step"):
        RodSimulation(model, dt=0)
    ring = RodModel(RodTopology.from_counts([6], [True]), circle_points(6), bending_stiffness=1, twist_stiffness=1)
    with pytest.raises(ValueError, match="cannot be clamped"):
        RodSimulation(ring, clamp_start=True)
    with pytest.raises(ValueError, match="NaN"):
        RodSimulation(model, positions=np.full((5, 3), np.nan))
