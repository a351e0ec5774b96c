"""Rod contact: segment closest points and a rope draped over a clamped bar (ch. 6 §9.2)."""

import numpy as np
import pytest
import trimesh

from solvers.rods import MeshColliders, RodModel, RodSimulation, RodTopology
from solvers.rods.contact import contact_candidates, segment_closest_points


def _capsule_distances(topo, x, pairs):
    a, b = pairs
    ta, ha, tb, hb = topo.edge_tail[a], topo.edge_head[a], topo.edge_tail[b], topo.edge_head[b]
    s, t = segment_closest_points(x[ta], x[ha], x[tb], x[hb])
    P = x[ta] + s[:, None] * (x[ha] - x[ta])
    Q = x[tb] + t[:, None] * (x[hb] - x[tb])
    return np.linalg.norm(P - Q, axis=1)


def test_segment_closest_points_match_brute_force():
    rng = np.random.default_rng(0)
    p0, p1, q0, q1 = (rng.standard_normal((60, 3)) for _ in range(4))
    p1[:5] = p0[:5] + 1e-3 * (q1[:5] - q0[:5])  # nearly parallel pairs
    s, t = segment_closest_points(p0, p1, q0, q1)
    assert np.all((0 <= s) & (s <= 1) & (0 <= t) & (t <= 1))
    g = np.linspace(0, 1, 201)
    S, T = (a.ravel() for a in np.meshgrid(g, g))
    for k in range(60):
        d = np.linalg.norm(p0[k] + S[:, None] * (p1[k] - p0[k]) - q0[k] - T[:, None] * (q1[k] - q0[k]), axis=1).min()
        mine = np.linalg.norm(p0[k] + s[k] * (p1[k] - p0[k]) - q0[k] - t[k] * (q1[k] - q0[k]))
        assert mine <= d + 1e-12


def test_rope_drapes_over_a_clamped_bar_without_passing_through():
    n = 21
    u = np.linspace(-0.5, 0.5, n)
    bar = np.c_[u, 0 * u, 0.03 * np.cos(np.pi * u)]  # slightly arched: clamped ends are not taut
    rope = np.c_[0 * u, u, 0.08 + 0 * u]
    topo = RodTopology.from_counts([n, n])
    model = RodModel(topo, np.vstack([bar, rope]), bending_stiffness=[1e-2, 1e-4], twist_stiffness=1e-4,
                     linear_density=0.05, naturally_straight=True)
    r = 0.005
    sim = RodSimulation(model, clamp_start=[True, False], clamp_end=[True, False], gravity=(0, 0, -9.81),
                        dt=1 / 480, contact_radius=r, drag=0.01)
    closest = np.inf
    for k in range(240):
        sim.advance()
        if k % 10 == 9:
            pairs = contact_candidates(topo, sim.x, sim.contact_radius, sim.contact_exclude)
            a, b = pairs
            cross = topo.edge_rod[a] != topo.edge_rod[b]
            if cross.any():
                closest = min(closest, _capsule_distances(topo, sim.x, (a[cross], b[cross])).min())
    assert closest > 0.85 * 2 * r  # capsules overlap by less than 15 % of their thickness
    assert sim.x[n:, 2].min() < -0.15  # the rope's ends fell …
    mid = sim.x[n + n // 2]
    assert mid[2] > sim.x[n // 2, 2]  # … while its middle rests on top of the bar
    assert sim.last_strain < 1e-8


def test_closest_points_on_triangles_match_brute_force():
    from solvers.rods.contact import closest_points_on_triangles

    rng = np.random.default_rng(1)
    a, b, c, p = (rng.standard_normal((80, 3)) for _ in range(4))
    q = closest_points_on_triangles(p, a, b, c)
    u, v = (g.ravel() for g in np.meshgrid(np.linspace(0, 1, 151), np.linspace(0, 1, 151)))
    inside = u + v <= 1
    u, v = u[inside], v[inside]
    for k in range(80):
        pts = a[k] + u[:, None] * (b[k] - a[k]) + v[:, None] * (c[k] - a[k])
        assert np.linalg.norm(q[k] - p[k]) <= np.linalg.norm(pts - p[k], axis=1).min() + 1e-12


def test_rope_lands_on_a_collider_mesh():
    from solvers.rods import MeshColliders

    ground = MeshColliders([[-2, -2, 0], [2, -2, 0], [2, 2, 0], [-2, 2, 0]], [[0, 1, 2], [0, 2, 3]])
    n = 16
    rest = np.c_[np.linspace(-0.4, 0.4, n), np.zeros(n), np.full(n, 0.05)]
    model = RodModel(RodTopology.from_counts([n]), rest, bending_stiffness=1e-4, twist_stiffness=1e-4,
                     linear_density=0.05, naturally_straight=True)
    sim = RodSimulation(model, gravity=(0, 0, -9.81), dt=1 / 480, colliders=ground, collider_radius=0.004, drag=0.05)
    for _ in range(240):
        sim.advance()
    assert sim.x[:, 2].min() > 0.004 - 1e-9  # on the ground, radius above it
    assert np.abs(sim.x[:, 2] - 0.004).max() < 1e-3 and np.abs(sim.v).max() < 0.05  # resting
    assert sim.last_strain < 1e-8


def test_collider_contacts_use_each_vertexs_nearest_triangle():
    """A rod vertex is pushed out of a collider only by its nearest triangle: beside a cube's face, or above
    it, it is left alone (it was below the plane of the cube's top or beside one of its other faces, and each
    such face counted: it was moved onto the cube half a metre away); within the radius, or inside, it goes
    to the radius on the nearest face's side."""
    box = trimesh.creation.box((1.0, 1.0, 1.0))
    col = MeshColliders(box.vertices, box.faces)
    assert not col.has_open_edges
    x = np.array([[0.6, 0, 0], [0.52, 0.1, 0.2], [0, 0, 0.6], [1.2, 0, 0.55], [0.505, 0.1, 0.1], [0.45, 0.1, 0.1]])
    y, contacts, deepest = col.resolve(x, np.ones(len(x), bool), np.full(len(x), 0.01))
    assert np.array_equal(y[:4], x[:4])
    assert np.allclose(y[4:], [[0.51, 0.1, 0.1]] * 2, rtol=0, atol=1e-12)
    assert contacts == 2 and deepest == pytest.approx(0.06)
    # right above the edge (in the side face's plane, where d·n is round-off): up over the rounded edge
    above = np.array([[-0.5, 0.1 * k, 0.505] for k in range(-4, 5)])
    y, contacts, _ = col.resolve(above, np.ones(len(above), bool), np.full(len(above), 0.01))
    assert contacts == len(above) and np.allclose(y, above + [0, 0, 0.005], rtol=0, atol=1e-12)


def test_a_rope_lying_over_the_edge_of_a_box_or_a_plane_hangs_down():
    """A rope lying on a box (closed) or on an open plane, half of it beyond the edge: the overhang hangs
    down over the edge; nothing goes inside the box. (On the box the rope was thrown about — every face it
    was below the plane of pushed it; beyond the plane's edge it stayed at the plane's level.)"""
    box = trimesh.creation.box((1.0, 1.0, 1.0))
    box.apply_translation([0, 0, -0.5])  # top face at z = 0
    plane = (np.array([[-0.5, -0.5, 0], [0.5, -0.5, 0], [0.5, 0.5, 0], [-0.5, 0.5, 0]], float), [[0, 1, 2], [0, 2, 3]])
    for (vertices, faces), closed in (((box.vertices, box.faces), True), (plane, False)):
        n = 21
        rest = np.c_[np.linspace(0.0, 1.0, n), np.zeros(n), np.full(n, 0.006)]  # x = 0.5: the edge
        model = RodModel(RodTopology.from_counts([n]), rest, bending_stiffness=1e-4, twist_stiffness=1e-4,
                         linear_density=0.05, naturally_straight=True)
        sim = RodSimulation(model, gravity=(0, 0, -9.81), dt=1 / 480, colliders=MeshColliders(vertices, faces),
                            collider_radius=0.005, drag=0.05)
        for _ in range(240):
            sim.advance()
        assert sim.x[:, 2].min() < -0.3  # the overhang hangs
        assert np.all(sim.x[:, 0] > -0.1) and np.all(np.abs(sim.x[:, 1]) < 0.05)  # not thrown about
        if closed:
            inside = (np.abs(sim.x[:, 0]) < 0.5 - 1e-3) & (np.abs(sim.x[:, 1]) < 0.5) & (sim.x[:, 2] < -1e-3)
            assert not inside.any()


def test_an_animated_collider_lifts_a_rope():
    """A floor moving up at 0.5 m/s carries a rope lying on it (collider_schedule, positions per time)."""
    n = 12
    rest = np.c_[np.linspace(-0.5, 0.5, n), np.zeros(n), np.full(n, 0.006)]
    model = RodModel(RodTopology.from_counts([n]), rest, bending_stiffness=1e-4, twist_stiffness=1e-4,
                     linear_density=0.05, naturally_straight=True)
    floor = np.array([[-2, -2, 0], [2, -2, 0], [2, 2, 0], [-2, 2, 0]], float)
    tris = np.array([[0, 1, 2], [0, 2, 3]])
    col = MeshColliders(floor, tris)
    sim = RodSimulation(model, colliders=col, collider_radius=0.005, gravity=(0, 0, -9.81), dt=2e-3,
                        collider_schedule=lambda t: floor + [0, 0, 0.5 * t])
    for _ in range(200):  # 0.4 s: the floor rises 0.2 m
        sim.advance()
    assert np.allclose(sim.x[:, 2], 0.205, atol=2e-3)
    assert sim.last_collider_contacts == n
    with pytest.raises(ValueError, match="vertices"):
        col.update(floor[:3])
    static = RodSimulation(model, colliders=MeshColliders(floor, tris), collider_radius=0.005, gravity=(0, 0, -9.81), dt=2e-3)
    for _ in range(50):
        static.advance()
    assert np.allclose(static.x[:, 2], 0.005, atol=1e-3)
