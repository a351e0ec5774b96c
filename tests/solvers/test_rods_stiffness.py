"""Gauss–Newton stiffness about the current configuration (solvers/rods/stiffness.py): strain Jacobians = finite
differences with time-parallel frames, rigid motions in the null space, and the implicit step that uses it."""

import numpy as np

from solvers.rods import RodModel, RodSimulation, RodTopology
from solvers.rods.frames import material_frames, parallel_transport, signed_angle
from solvers.rods.stiffness import gauss_newton_stiffness, strain_jacobians


def _helix_model(n=14, closed=False):
    s = np.linspace(0, 1, n)
    rest = np.c_[0.2 * np.cos(5 * s), 0.2 * np.sin(5 * s), 0.3 * s]
    if closed:
        p = 2 * np.pi * np.arange(n) / n
        rest = np.c_[np.cos(p), np.sin(p), 0.1 * np.sin(3 * p)]
    topo = RodTopology.from_counts([n], closed=[closed])
    return RodModel(topo, rest, bending_stiffness=np.array([[2e-3, 4e-4], [4e-4, 1e-3]]), twist_stiffness=7e-4,
                    linear_density=0.05)


def _strains(model, geo, theta, x_new, theta_new):
    """Strains (J, 5) at x_new, θ_new with each edge's reference frame parallel-transported in time from ``geo``."""
    topo = model.topology
    e = x_new[topo.edge_head] - x_new[topo.edge_tail]
    t = e / np.linalg.norm(e, axis=1)[:, None]
    u = parallel_transport(geo.tangents, t, geo.u)
    geo_new = model._geometry(x_new, e, np.linalg.norm(e, axis=1), t, u)
    m1, m2 = material_frames(t, u, theta_new)
    jp, jn = topo.joint_prev_edge, topo.joint_next_edge
    kb = geo_new.kb

    def ref(tt, uu):
        return signed_angle(parallel_transport(tt[jp], tt[jn], uu[jp]), uu[jn], tt[jn])

    r = ref(t, u) - ref(geo.tangents, geo.u)  # change of the reference twist
    return np.stack([np.einsum("ij,ij->i", kb, m2[jp]), -np.einsum("ij,ij->i", kb, m1[jp]),
                     np.einsum("ij,ij->i", kb, m2[jn]), -np.einsum("ij,ij->i", kb, m1[jn]),
                     theta_new[jn] - theta_new[jp] + r], axis=1)


def _local_variation(model, dx, dth):
    topo = model.topology
    vtx = np.stack([topo.joint_prev_vertex, topo.joint_vertex, topo.joint_next_vertex], axis=1)
    return dx[vtx].reshape(-1, 9), np.stack([dth[topo.joint_prev_edge], dth[topo.joint_next_edge]], axis=1)


def test_strain_jacobians_match_finite_differences():
    rng = np.random.default_rng(4)
    for closed in (False, True):
        model = _helix_model(closed=closed)
        x = model.rest_positions + 0.01 * rng.standard_normal(model.rest_positions.shape)
        geo = model.geometry(x, model.rest_u_first)
        theta = 0.3 * rng.standard_normal(model.topology.n_edges)
        Jx, Jt, _ = strain_jacobians(model, geo, theta)
        dx = rng.standard_normal(x.shape)
        dth = rng.standard_normal(theta.shape)
        eps = 1e-6
        fd = (_strains(model, geo, theta, x + eps * dx, theta + eps * dth)
              - _strains(model, geo, theta, x - eps * dx, theta - eps * dth)) / (2 * eps)
        lx, lt = _local_variation(model, dx, dth)
        lin = np.einsum("jsa,ja->js", Jx, lx) + np.einsum("jsa,ja->js", Jt, lt)
        assert np.abs(lin - fd).max() < 1e-7 * np.abs(fd).max(), np.abs(lin - fd).max()


def test_rigid_motions_are_in_the_null_space():
    rng = np.random.default_rng(5)
    model = _helix_model(20)
    x = model.rest_positions
    geo = model.geometry(x, model.rest_u_first)
    theta = 0.2 * rng.standard_normal(model.topology.n_edges)
    K = gauss_newton_stiffness(model, geo, theta)
    N = model.topology.n_vertices
    omega = np.array([0.3, -0.7, 0.5])
    z_rot = np.concatenate([np.cross(omega, x).ravel(), geo.tangents @ omega])  # rotation: θ^j moves by Ω·t^j
    z_tr = np.concatenate([np.tile([0.2, 0.1, -0.4], N), np.zeros(model.topology.n_edges)])
    z_any = rng.standard_normal(K.shape[0])
    scale = z_any @ (K @ z_any) / (z_any @ z_any)
    for z in (z_rot, z_tr):
        assert abs(z @ (K @ z)) < 1e-12 * scale * (z @ z)
    assert np.abs(K - K.T).max() < 1e-12 * abs(K).max()
    assert np.linalg.eigvalsh(K.toarray()).min() > -1e-10 * scale
    # θ eliminated (quasistatic): the centerline stiffness K_xx − K_xθ K_θθ⁻¹ K_θx has the rotation of the helix about
    # its axis in its null space; the old straight-rod stencil does not (that is the damping it adds)
    Kd = K.toarray()
    n3 = 3 * N
    K_eff = Kd[:n3, :n3] - Kd[:n3, n3:] @ np.linalg.solve(Kd[n3:, n3:], Kd[n3:, :n3])
    v = np.cross([0, 0, 1.0], x).ravel()
    gn = v @ K_eff @ v / (v @ v)
    Ks = RodSimulation(model, integrator="implicit").stiffness_matrix()
    vv = v.reshape(-1, 3)
    straight = np.einsum("ij,ij->", vv, Ks @ vv) / (v @ v)
    assert straight > 1e-2 and abs(gn) < 1e-9 * straight, (gn, straight)


def test_spinning_helix_is_not_damped_by_the_current_stiffness():
    """A free 3-turn helix (radius 3 cm) spinning rigidly about its axis at 3 rad/s, 1 s at h = 4 ms: with the
    Gauss–Newton stiffness of the current state it keeps spinning (measured: 97 % of the energy, L_z within 1.6 %,
    the loss being fast projection's first-order dissipation); the straight-rod stencil stops it (0.16 % kept)."""
    s = np.linspace(0.0, 3, 25)
    pts = np.c_[0.03 * np.cos(2 * np.pi * s), 0.03 * np.sin(2 * np.pi * s), -0.04 * s]
    pts -= pts.mean(axis=0)
    model = RodModel(RodTopology.from_counts([len(pts)]), pts, bending_stiffness=0.1, twist_stiffness=0.025,
                     linear_density=0.06)
    kept = {}
    for k in ("current", "straight"):
        sim = RodSimulation(model, velocities=np.cross([0, 0, 3.0], pts), dt=4e-3, integrator="implicit",
                            implicit_stiffness=k)
        e0, l0 = sim.energy()["total"], sim.momentum()[1]
        for _ in range(250):
            sim.advance()
        kept[k] = (sim.energy()["total"] / e0, sim.momentum()[1][2] / l0[2])
        assert sim.last_strain < 1e-9
    assert kept["current"][0] > 0.95 and abs(kept["current"][1] - 1) < 0.03, kept
    assert kept["straight"][0] < 0.01 and kept["straight"][1] < 0.01, kept


def test_current_stiffness_keeps_momentum_and_statics():
    """Free curved rod + body, no gravity/drag/clamps: linear momentum exact, energy never gained; and a hanging body
    under a torque settles at φ = τL̄/β (the straight-stencil tests of test_rods_rigid.py, with the new stiffness)."""
    from solvers.rods import RigidBody
    from solvers.rods.rigid import rotation_vector

    s = np.linspace(0, 1, 14)
    rest = np.c_[0.15 * np.sin(2.5 * s), 0.05 * s**2, -s]
    model = RodModel(RodTopology.from_counts([14]), rest, bending_stiffness=np.array([[2e-3, 3e-4], [3e-4, 1e-3]]),
                     twist_stiffness=8e-4, linear_density=0.05)
    rng = np.random.default_rng(1)
    x0 = rest + 0.01 * rng.standard_normal(rest.shape)
    body = RigidBody(0, "end", mass=0.4, inertia=np.diag([2e-3, 3e-3, 1e-3]), center=rest[-1] + [0.02, -0.01, -0.05],
                     velocity=(0.1, 0.3, -0.2), angular_velocity=(2.0, -1.0, 4.0))
    sim = RodSimulation(model, x0, 0.2 * rng.standard_normal(x0.shape), bodies=[body], dt=5e-4, integrator="implicit",
                        implicit_stiffness="current")
    p0, _ = sim.momentum()
    e0 = sim.energy()["total"]
    energies = []
    for _ in range(200):
        sim.advance()
        energies.append(sim.energy()["total"])
    p1, _ = sim.momentum()
    assert np.abs(p1 - p0).max() < 1e-13 * max(1.0, np.abs(p0).max()) + 1e-14
    assert max(energies) <= e0 * (1 + 1e-9) and energies[-1] > 0.5 * e0
    # statics
    n, beta, torque = 16, 4e-3, 2e-3
    rest = np.c_[np.zeros(n), np.zeros(n), -np.linspace(0, 0.8, n)]
    model = RodModel(RodTopology.from_counts([n]), rest, bending_stiffness=2e-3, twist_stiffness=beta,
                     linear_density=0.02, naturally_straight=True)
    body = RigidBody(0, "end", mass=0.5, inertia=np.diag([1e-3, 1e-3, 5e-4]), center=rest[-1] + [0, 0, -0.04],
                     torque=(0, 0, torque), drag=3.4, angular_drag=3.2e-3, velocity=(0.05, 0, 0))
    sim = RodSimulation(model, clamp_start=True, bodies=[body], gravity=(0, 0, -9.81), drag=0.2, dt=4e-3,
                        integrator="implicit", implicit_stiffness="current")
    for _ in range(1500):
        sim.advance()
    phi = rotation_vector(sim.body_poses()[1][0])
    assert phi[2] == np.float64(torque * model.rest_joint_lengths.sum() / 2 / beta) * (1 + 0 * phi[2]) or \
        abs(phi[2] / (torque * model.rest_joint_lengths.sum() / 2 / beta) - 1) < 1e-4
    assert np.abs(sim.body_poses()[0][0, :2]).max() < 1e-5 and sim.last_strain < 1e-9


def test_current_stiffness_without_bodies_and_extensible():
    """Clamped rods without bodies, inextensible and extensible, under the current stiffness: a soft cantilever under
    gravity (w L⁴/8α = 1.9 m: large deflection) after 3 s of damped motion."""
    n = 20
    rest = np.c_[np.linspace(0, 0.5, n), np.zeros(n), np.zeros(n)]
    out = {}
    for stretch in (None, 2e3):
        for k in ("current", "straight"):
            model = RodModel(RodTopology.from_counts([n]), rest, bending_stiffness=2e-3, twist_stiffness=1e-3,
                             linear_density=0.05, stretch_stiffness=stretch)
            sim = RodSimulation(model, clamp_start=True, gravity=(0, 0, -9.81), drag=0.5, dt=5e-3,
                                integrator="implicit", implicit_stiffness=k)
            for _ in range(600):
                sim.advance()
            out[(stretch, k)] = sim.x.copy()
    # inextensible: both stiffnesses reach the same (large-deflection) equilibrium, tip 0.42 m down
    assert np.abs(out[(None, "current")] - out[(None, "straight")]).max() < 1e-6
    assert out[(None, "current")][-1, 2] < -0.4
    # stiff extensible rod (strain ~1e-4): the current stiffness (stretching along t only) settles at the same state;
    # the straight stencil's isotropic k/|ē| on all coordinates acts as a huge viscosity on bending and creeps
    # (measured: tip 1.6 cm down after 3 s)
    assert np.abs(out[(2e3, "current")] - out[(None, "current")]).max() < 2e-3
    assert out[(2e3, "straight")][-1, 2] > -0.05


def test_dense_and_sparse_solves_agree(monkeypatch):
    """The 'current' step solves densely for small rods and with sparse LU above ``RodSimulation.dense_limit``
    unknowns: both give the same trajectory (a clamped curved rod with a welded body under gravity, 40 steps)."""
    from solvers.rods import RigidBody

    s = np.linspace(0.0, 2, 17)
    pts = np.c_[0.03 * np.cos(2 * np.pi * s), 0.03 * np.sin(2 * np.pi * s), -0.04 * s]
    model = RodModel(RodTopology.from_counts([len(pts)]), pts, bending_stiffness=0.1, twist_stiffness=0.025,
                     linear_density=0.06)
    out = []
    for limit in (10**6, 0):
        monkeypatch.setattr(RodSimulation, "dense_limit", limit)
        body = RigidBody(0, "end", mass=0.3, inertia=np.diag([3e-4, 3e-4, 5e-4]), center=[0, 0, pts[-1, 2] - 0.02])
        sim = RodSimulation(model, clamp_start=True, bodies=[body], gravity=(0, 0, -9.81), dt=4e-3,
                            integrator="implicit", implicit_stiffness="current")
        for _ in range(40):
            sim.advance()
        out.append((sim.x.copy(), sim.bodies.L.copy()))
    assert np.abs(out[0][0] - out[1][0]).max() < 1e-10
    assert np.abs(out[0][1] - out[1][1]).max() < 1e-10 * max(1e-12, np.abs(out[0][1]).max()) + 1e-14
