"""Rigid bodies welded to rod ends (ch. 6 §8, §8.2): wrench = −∇E (FD), momenta, statics, mass properties."""

import numpy as np
import pytest
import trimesh

from solvers.rods import RodModel, RodSimulation, RodTopology, solve_theta
from solvers.rods.rigid import (RigidBody, box_inertia, mesh_mass_properties, quaternion_from_matrix, rotation_matrix,
                                rotation_vector, sphere_inertia)


def _curved_rod(n=12):
    """An anisotropic, naturally curved rod hanging along −z (curling in x, slight helix in y)."""
    s = np.linspace(0, 1, n)
    rest = np.c_[0.15 * np.sin(2.5 * s), 0.05 * s**2, -s]
    model = RodModel(RodTopology.from_counts([n]), rest, bending_stiffness=np.array([[2e-3, 3e-4], [3e-4, 1e-3]]),
                     twist_stiffness=8e-4, linear_density=0.05)
    return model


def _sim_with_body(model, end="end", **kw):
    rest = model.rest_positions
    tip = rest[-1] if end == "end" else rest[0]
    body = RigidBody(0, end, mass=0.4, inertia=np.diag([2e-3, 3e-3, 1e-3]), center=tip + [0.02, -0.01, -0.05],
                     velocity=kw.pop("velocity", np.zeros(3)), angular_velocity=kw.pop("angular_velocity", np.zeros(3)))
    return RodSimulation(model, bodies=[body], **kw)


def test_rotation_helpers_round_trip():
    rng = np.random.default_rng(3)
    w = rng.standard_normal((20, 3))
    w *= (rng.uniform(0, 3.1, 20) / np.linalg.norm(w, axis=1))[:, None]
    R = rotation_matrix(w)
    assert np.abs(R @ np.swapaxes(R, 1, 2) - np.eye(3)).max() < 1e-14
    assert np.abs(np.linalg.det(R) - 1).max() < 1e-14
    assert np.abs(rotation_vector(R) - w).max() < 1e-10
    q = quaternion_from_matrix(R)  # (w, x, y, z) = (cos θ/2, sin θ/2 · axis)
    th = np.linalg.norm(w, axis=1)
    assert np.abs(q[:, 0] - np.cos(th / 2)).max() < 1e-12
    assert np.abs(q[:, 1:] - np.sin(th / 2)[:, None] * w / th[:, None]).max() < 1e-12
    # small angles: exp ≈ I + [w]×
    small = rotation_matrix(np.array([1e-9, -2e-9, 3e-9]))
    assert np.abs(small @ np.array([1.0, 0, 0]) - [1, 3e-9, 2e-9]).max() < 1e-17


def test_mass_properties_of_closed_meshes():
    box = trimesh.creation.box(extents=(0.2, 0.3, 0.5))
    box.apply_translation((1.0, 2.0, 3.0))
    m, c, inertia = mesh_mass_properties(box.vertices, box.faces, density=800.0)
    assert m == pytest.approx(800.0 * 0.2 * 0.3 * 0.5, rel=1e-12)
    assert np.allclose(c, (1, 2, 3), atol=1e-12)
    assert np.allclose(inertia, box_inertia(m, (0.2, 0.3, 0.5)), rtol=1e-10, atol=1e-14)
    ball = trimesh.creation.icosphere(subdivisions=4, radius=0.1)
    m, c, inertia = mesh_mass_properties(ball.vertices, ball.faces[:, ::-1], density=1000.0)  # inside-out is fixed
    assert m == pytest.approx(1000.0 * 4 / 3 * np.pi * 0.1**3, rel=3e-3)
    assert np.allclose(inertia, sphere_inertia(m, 0.1), rtol=6e-3)
    with pytest.raises(ValueError, match="not closed"):
        mesh_mass_properties(box.vertices, box.faces[:-2], density=1.0)


@pytest.mark.parametrize("end", ["end", "start"])
def test_body_wrench_is_minus_the_energy_gradient(end):
    """Force and torque on the body (rod forces at the welds + §8.2's −(∂E/∂θ^a) t^a) equal −dE/d(pose) by FD,
    with the free vertices held and the free material frames quasistatic."""
    model = _curved_rod()
    sim = _sim_with_body(model, end=end, clamp_start=(end == "end"), dt=2e-3, gravity=(0, 0, -9.81),
                         angular_velocity=(1.0, -2.0, 3.0), velocity=(0.2, 0.1, 0.0))
    for _ in range(25):  # a generic bent and twisted state
        sim.advance()
    b = sim.bodies
    g = model.position_gradient(sim.geo, sim.theta, sim.ref_twist, sim.prescribed)
    dE_dtheta = model.theta_gradient(sim.geo, sim.theta, sim.ref_twist)
    assert np.abs(dE_dtheta[~sim.prescribed]).max() < 1e-9  # quasistatic free frames
    assert abs(dE_dtheta[b.edge[0]]) > 1e-5  # the welded frame carries a torque
    F, tau = b.wrench(sim.x, -g, dE_dtheta, sim.geo.tangents, np.zeros(3))
    b.drag[:] = 0.0
    r0, R0 = b.r.copy(), b.R.copy()

    def energy(dr, dphi):
        b.r, b.R = r0 + dr, rotation_matrix(dphi) @ R0
        x = b.place(sim.x.copy())
        geo, dpsi = model.transport_in_time(sim.geo, x)
        th = sim.theta - dpsi
        th[b.edge] = b.welded_material_angle(geo.tangents, geo.u, th)
        th, _ = solve_theta(model, geo, th, sim.ref_twist, sim.prescribed, tol=1e-13)
        return model.energy(geo, th, sim.ref_twist)

    eps = 1e-6
    fd_F, fd_tau = np.zeros(3), np.zeros(3)
    for k in range(3):
        e = np.zeros((1, 3))
        e[0, k] = eps
        fd_F[k] = -(energy(e, 0 * e) - energy(-e, 0 * e)) / (2 * eps)
        fd_tau[k] = -(energy(0 * e, e) - energy(0 * e, -e)) / (2 * eps)
    b.r, b.R = r0, R0
    assert np.abs(F[0] - fd_F).max() < 1e-6 * np.abs(fd_F).max() + 1e-9
    assert np.abs(tau[0] - fd_tau).max() < 1e-6 * np.abs(fd_tau).max() + 1e-9


@pytest.mark.parametrize("integrator", ["symplectic", "implicit"])
def test_free_rod_and_body_conserve_linear_momentum_exactly(integrator):
    """No gravity, drag or clamps: linear momentum of rod + body is exact, angular momentum to the fast projection's
    accuracy; energy is never gained, and symplectic Euler + fast projection loses under 0.5 % in 0.2 s (the
    projection's first-order dissipation: it halves with the time step, measured 0.27 % / 0.14 %)."""
    model = _curved_rod(14)
    rng = np.random.default_rng(1)
    x0 = model.rest_positions + 0.01 * rng.standard_normal(model.rest_positions.shape)
    v0 = 0.2 * rng.standard_normal(x0.shape)
    sim = _sim_with_body(model, positions=x0, velocities=v0, dt=5e-4, integrator=integrator,
                         velocity=(0.1, 0.3, -0.2), angular_velocity=(2.0, -1.0, 4.0))
    p0, l0 = sim.momentum()
    e0 = sim.energy()
    energies = []
    for _ in range(400):
        sim.advance()
        energies.append(sim.energy()["total"])
    p1, l1 = sim.momentum()
    assert np.abs(p1 - p0).max() < 1e-13 * max(1.0, np.abs(p0).max()) + 1e-14
    assert np.abs(l1 - l0).max() < 2e-3 * np.abs(l0).max()
    assert sim.last_strain < 1e-9
    # the body spins: its rotation has moved well away from the start
    assert np.linalg.norm(rotation_vector(sim.bodies.R[0])) > 0.4
    et = e0["total"]
    assert e0["body_kinetic"] > 0.5 * e0["kinetic"]
    if integrator == "symplectic":
        assert max(energies) <= et * (1 + 1e-6) and min(energies) > (1 - 5e-3) * et
    else:
        assert max(energies) <= et * (1 + 1e-9) and energies[-1] > 0.5 * et


@pytest.mark.parametrize("integrator, dt", [("implicit", 4e-3), ("symplectic", 2e-3)])
def test_hanging_body_statics_stretch_and_twist(integrator, dt):
    """A straight rod clamped at the top carries a 0.5 kg body and a 2 mN·m torque about the vertical: at rest
    the rod pulls the body up with its weight, the body hangs on the axis, and it has turned by
    φ = τ·L̄/β (the uniform twist of eq. 5, 2L̄ = Σ l̄ over the joints between the clamped and the welded edge).
    Drag is near-critical for both the pendulum swing and the torsional mode."""
    n, beta = 16, 4e-3
    rest = np.c_[np.zeros(n), np.zeros(n), -np.linspace(0, 0.8, n)]
    model = RodModel(RodTopology.from_counts([n]), rest, bending_stiffness=2e-3, twist_stiffness=beta,
                     linear_density=0.02, naturally_straight=True)
    torque = 2e-3
    body = RigidBody(0, "end", mass=0.5, inertia=np.diag([1e-3, 1e-3, 5e-4]), center=rest[-1] + [0, 0, -0.04],
                     torque=(0, 0, torque), drag=3.4, angular_drag=3.2e-3, velocity=(0.05, 0, 0))
    sim = RodSimulation(model, clamp_start=True, bodies=[body], gravity=(0, 0, -9.81), drag=0.2, dt=dt,
                        integrator=integrator)
    for _ in range(int(round(6.0 / dt))):
        sim.advance()
    g = np.array([0, 0, -9.81])
    f = sim.forces()
    dE_dtheta = model.theta_gradient(sim.geo, sim.theta, sim.ref_twist)
    F, tau = sim.bodies.wrench(sim.x, f, dE_dtheta, sim.geo.tangents, g)
    weight = (0.5 + model.vertex_mass[sim.bodies.vertices].sum()) * 9.81
    # at rest; the weight is held by the inextensibility constraint (the elastic forces carry none of it)
    v, w = sim.bodies.velocity()
    assert np.abs(v).max() < 1e-6 and np.abs(w).max() < 1e-5
    assert np.abs(F[0, :2]).max() < 1e-4 * weight and F[0, 2] == pytest.approx(-weight, rel=1e-4)
    assert np.abs(tau).max() < 1e-4 * torque  # the rod's twist torque (§8.2) balances the applied one
    centre, R = sim.body_poses()
    assert np.abs(centre[0, :2]).max() < 1e-5
    assert centre[0, 2] == pytest.approx(-0.84, abs=1e-6)  # inextensible: no stretch
    lbar = model.rest_joint_lengths.sum() / 2  # every joint lies between the clamped and the welded edge
    phi = rotation_vector(R[0])
    assert phi[2] == pytest.approx(torque * lbar / beta, rel=1e-4)
    assert np.abs(phi[:2]).max() < 1e-5
    assert sim.last_strain < 1e-9


def test_extensible_rod_stretches_under_the_body_weight():
    n, k = 10, 400.0
    rest = np.c_[np.zeros(n), np.zeros(n), -np.linspace(0, 1, n)]
    model = RodModel(RodTopology.from_counts([n]), rest, bending_stiffness=1e-3, twist_stiffness=1e-3,
                     linear_density=0.01, stretch_stiffness=k, naturally_straight=True)
    body = RigidBody(0, "end", mass=2.0, inertia=1e-3 * np.eye(3), center=rest[-1], drag=20.0)
    sim = RodSimulation(model, clamp_start=True, bodies=[body], gravity=(0, 0, -9.81), drag=0.5, dt=2e-3)
    for _ in range(1500):
        sim.advance()
    # edges between the clamp and the weld carry the body and the rod below them
    rl = model.rest_lengths
    m = model.vertex_mass
    below = np.array([2.0 + m[j + 1:].sum() for j in range(n - 1)])
    stretch = (rl * 9.81 * below / k)[1:-1].sum()
    assert -sim.body_poses()[0][0, 2] - 1.0 == pytest.approx(stretch, rel=2e-3)


def test_bad_body_input():
    model = _curved_rod(6)
    tip = model.rest_positions[-1]
    ok = dict(mass=1.0, inertia=np.eye(3) * 1e-3, center=tip)
    with pytest.raises(ValueError, match="clamped"):
        RodSimulation(model, clamp_end=True, bodies=[RigidBody(0, "end", **ok)])
    with pytest.raises(ValueError, match="mass"):
        RodSimulation(model, bodies=[RigidBody(0, "end", mass=0.0, inertia=np.eye(3), center=tip)])
    with pytest.raises(ValueError, match="positive definite"):
        RodSimulation(model, bodies=[RigidBody(0, "end", mass=1.0, inertia=-np.eye(3), center=tip)])
    with pytest.raises(ValueError, match="same rod end"):
        RodSimulation(model, bodies=[RigidBody(0, "end", **ok), RigidBody(0, "end", **ok)])
    with pytest.raises(ValueError, match="'start' or 'end'"):
        RodSimulation(model, bodies=[RigidBody(0, "middle", **ok)])
    short = RodModel(RodTopology.from_counts([4]), model.rest_positions[:4], bending_stiffness=1e-3, twist_stiffness=1e-3)
    with pytest.raises(ValueError, match="too short"):
        RodSimulation(short, clamp_start=True, bodies=[RigidBody(0, "end", **ok)])
