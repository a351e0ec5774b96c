"""Shell contact (course notes ch. 5 §6.1): closest points, ground, collider meshes (static, animated,
open), Coulomb friction on a slope, self-collision; the contact energies of the implicit solve
(point–triangle distance, penalty, friction potential: finite-difference checks) and their dynamics
(a sheet dropped on a sphere settles outside it without gaining energy, a cloth at rest stays)."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from mesh_factory import grid_disk, icosphere, inclined_plane, sheet
from solvers.shells import MATERIAL_PRESETS, ShellMaterial
from solvers.shells.contact import (ShellColliders, beside_open_edge, build_contact_potential, candidate_pairs,
                                    closest_points_barycentric, contact_penalty, point_triangle_distance,
                                    subdivide_large_triangles)
from solvers.shells.simulation import ShellInputError, ShellSimulation

SOFT = ShellMaterial.from_rigidities(0.1, 1.0e-4, 200.0, 0.3)
LIMP = ShellMaterial.from_rigidities(0.1, 1.0e-7, 200.0, 0.3)  # cloth that barely resists bending


def test_closest_points_match_dense_sampling():
    rng = np.random.default_rng(0)
    a, b, c = (rng.standard_normal((200, 3)) for _ in range(3))
    p = 2.0 * rng.standard_normal((200, 3))
    q, w = closest_points_barycentric(p, a, b, c)
    assert np.all(w >= -1e-12) and np.allclose(w.sum(axis=1), 1.0)
    assert np.allclose(q, w[:, :1] * a + w[:, 1:2] * b + w[:, 2:] * c)
    s = np.linspace(0, 1, 61)
    uu, vv = np.meshgrid(s, s)
    keep = uu + vv <= 1
    uu, vv = uu[keep], vv[keep]
    samples = a[:, None] + uu[None, :, None] * (b - a)[:, None] + vv[None, :, None] * (c - a)[:, None]
    best = np.linalg.norm(samples - p[:, None], axis=2).min(axis=1)
    d = np.linalg.norm(p - q, axis=1)
    assert np.all(d <= best + 1e-12)
    assert np.all(d >= best - 0.05 * np.linalg.norm(b - a, axis=1))


def test_subdivision_keeps_the_surface_and_maps_animation():
    v = np.array([[0.0, 0, 0], [4, 0, 0], [0, 4, 0]])
    W, f, parent = subdivide_large_triangles(v, [[0, 1, 2]], 1.0)
    p = W @ v
    e = np.stack([p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 1]], p[f[:, 0]] - p[f[:, 2]]], 1)
    assert np.linalg.norm(e, axis=2).max() <= 1.0 + 1e-12
    area = 0.5 * np.linalg.norm(np.cross(p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]]), axis=1)
    assert area.sum() == pytest.approx(8.0, rel=1e-12) and np.all(parent == 0)
    moved = v + [0, 0, 1.0]
    assert np.allclose(W @ moved, p + [0, 0, 1.0])
    # thin triangles: a cap (one long side) and a needle (one short side), same surface, same winding
    for thin in ([[0.0, 0, 0], [4, 0, 0], [2, 0.1, 0]], [[0.0, 0, 0], [4, 0, 0], [4, 0.05, 0]]):
        v = np.array(thin)
        W, f, parent = subdivide_large_triangles(v, [[0, 1, 2]], 1.0)
        p = W @ v
        e = np.stack([p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 1]], p[f[:, 0]] - p[f[:, 2]]], 1)
        assert np.linalg.norm(e, axis=2).max() <= 1.0 + 1e-12 and len(f) < 16
        signed = 0.5 * np.cross(p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]])[:, 2]
        assert np.all(signed > 0) and signed.sum() == pytest.approx(0.5 * np.cross(v[1] - v[0], v[2] - v[0])[2])


def blender_cylinder(radius=0.006, length=0.8, segments=24, z=0.0):
    """Blender's default cylinder along y: two rings, each side quad split into two 0.8 m long slivers,
    fan caps; outward winding."""
    t = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    ring = np.c_[radius * np.cos(t), np.zeros(segments), radius * np.sin(t) + z]
    v = np.vstack([ring + [0, -length / 2, 0], ring + [0, length / 2, 0], [[0, -length / 2, z], [0, length / 2, z]]])
    i = np.arange(segments)
    j = (i + 1) % segments
    sides = np.concatenate([np.c_[i, j + segments, j], np.c_[i, i + segments, j + segments]])
    caps = np.concatenate([np.c_[np.full(segments, 2 * segments), i, j],
                           np.c_[np.full(segments, 2 * segments + 1), j + segments, i + segments]])
    return v, np.concatenate([sides, caps])


def test_long_thin_collider_triangles_become_short_pieces():
    v, f = blender_cylinder()
    col = ShellColliders(v, f)
    p = col.points
    e = np.stack([p[col.faces[:, 1]] - p[col.faces[:, 0]], p[col.faces[:, 2]] - p[col.faces[:, 1]],
                  p[col.faces[:, 0]] - p[col.faces[:, 2]]], 1)
    assert np.linalg.norm(e, axis=2).max() < 0.1  # the 0.8 m slivers are cut along their length
    assert len(col.faces) < 1200  # a strip of pieces per sliver, not 4ⁿ splits
    area = 0.5 * np.linalg.norm(np.cross(p[col.faces[:, 1]] - p[col.faces[:, 0]],
                                         p[col.faces[:, 2]] - p[col.faces[:, 0]]), axis=1).sum()
    a0 = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1).sum()
    assert area == pytest.approx(a0, rel=1e-12)
    normals = np.cross(p[col.faces[:, 1]] - p[col.faces[:, 0]], p[col.faces[:, 2]] - p[col.faces[:, 0]])
    centre = (p[col.faces[:, 0]] + p[col.faces[:, 1]] + p[col.faces[:, 2]]) / 3
    assert np.all(np.einsum("ij,ij->i", normals, centre * [1, 0, 1] + [0, 1, 0] * np.sign(centre)) > 0)  # outward


def test_contacts_on_a_long_cylinder_push_straight_out():
    """Points just above a Blender cylinder's long side triangles, all along it: the contact normal is
    radial (no component along the axis) and the depth is the clearance minus the gap. (With the
    nearest-k-centroid candidates the nearest triangle was often missing: its centroid lies 0.27 m from
    the middle, and normals tilted along the bar slid a frictionless sheet along it.)"""
    v, f = blender_cylinder()
    col = ShellColliders(v, f)
    y = np.linspace(-0.35, 0.35, 71)
    angle = np.radians(90 + 7.5)  # over the middle of a facet's top
    apothem = 0.006 * np.cos(np.pi / 24)
    gap = 0.0005
    x = np.c_[np.full_like(y, (apothem + gap) * np.cos(angle)), y, np.full_like(y, (apothem + gap) * np.sin(angle))]
    ids, target, normal, depth, vel, mu = col.contacts(x, x, np.ones(len(x), bool), 0.002, 0.01, 0.0)
    assert len(ids) == len(x)
    assert np.abs(normal[:, 1]).max() < 1e-9
    assert np.allclose(normal, [np.cos(angle), 0.0, np.sin(angle)], atol=1e-9)
    assert np.allclose(depth, 0.002 - gap, atol=1e-12)


def test_frictionless_sheet_on_a_cylinder_is_not_pushed_along_it():
    """A sheet dropped across a horizontal Blender cylinder (r = 3 cm), μ = 0, linearly implicit: contact
    impulses are normal to the bar's side, so the momentum along the bar stays 0 (round-off) and the sheet
    stays where it fell, off the bar's middle. With the nearest-12-centroid candidates: 4e-5 N·s after
    12 frames (1 % of Σ m|v|), and a paper sheet on a thin bar slid 4 cm along it.

    (Newmark's contact Newton does not converge on this drape within its iteration limit — 21 of 24
    steps — and an unconverged step keeps a residual force, so there the momentum is only approximate.)
    """
    v, f = sheet(9, 0.2, z=0.006)
    v = v - [0.1, 0.1, 0.0] + [0.0, 0.13, 0.0]  # centred over x = 0, off the bar's middle (y = 0.13)
    cv, cf = blender_cylinder(radius=0.03, z=-0.03)
    sim = ShellSimulation(v, f, material=SOFT, colliders=ShellColliders(cv, cf), collision_thickness=0.002,
                          friction=0.0, air_damping=0.5, integrator="LINEARLY_IMPLICIT", frame_dt=1 / 24, substeps=2)
    for _ in range(12):
        sim.step()
    assert sim.stats["contacts_in_solve"] > 100
    assert sim.x[:, 2].min() < -0.05  # it hangs over both sides
    p_y = float(np.sum(sim.masses * sim.v[:, 1]))
    p_scale = float(np.sum(sim.masses * np.linalg.norm(sim.v, axis=1)))
    assert abs(p_y) < 1e-9 * p_scale
    assert abs(np.average(sim.x[:, 1], weights=sim.masses) - 0.13) < 1e-9


def test_sheet_dropped_on_the_ground_rests_above_it():
    v, f = sheet(8, 1.0, z=0.3)
    sim = ShellSimulation(v, f, material=SOFT, ground_height=0.0, collision_thickness=0.005, friction=0.5,
                          air_damping=1.0, frame_dt=1 / 24, substeps=2)
    lowest = []
    for _ in range(24):
        lowest.append(sim.step()[:, 2].min())
    assert min(lowest) >= 0.005 - 1e-6  # never below the thickness
    assert sim.x[:, 2].max() < 0.02  # it has landed and lies flat
    assert np.abs(sim.v).max() < 0.05
    assert sim.stats["ground_contacts"] > 0


def test_cloth_draped_on_a_sphere_stays_outside():
    sv, sf = icosphere(2, 0.3)
    colliders = ShellColliders(sv, sf, thickness=0.002)
    v, f = sheet(12, 1.2, z=0.4, centre=True)
    thick = 0.004
    # backward Euler: Newmark (¼, ½) gains energy on this coarse, soft, strongly compressed drape
    # (measured: kinetic energy 0.01 J → 20 J within 18 frames; average acceleration is only
    # unconditionally stable for linear problems)
    sim = ShellSimulation(v, f, material=SOFT, colliders=colliders, collision_thickness=thick, friction=0.3,
                          air_damping=0.5, frame_dt=1 / 24, substeps=2, integrator="BACKWARD_EULER",
                          newton_tol=1e-5)
    for _ in range(18):
        x = sim.step()
        r = np.linalg.norm(x, axis=1)
        # the icosphere's flat faces lie inside its circumsphere: inside by at most the sagitta
        assert r.min() >= 0.3 * np.cos(0.2) + 0.002 + thick - 1e-6
    assert sim.stats["collisions_resolved"] > 0
    centre = np.argmin(np.linalg.norm(v[:, :2], axis=1))
    assert np.linalg.norm(x[centre]) == pytest.approx(0.3 + 0.006, abs=0.01)  # resting on the top
    assert np.linalg.norm(x[centre, :2]) < 0.1  # and it did not slide off
    assert x[:, 2].min() < 0.2  # the rest hangs down around it


def _slope(angle, mu):
    """A 4 m × 4 m inclined plane (two triangles, rising along +x by ``angle``)."""
    return ShellColliders(*inclined_plane(angle), thickness=0.0, friction=mu)


@pytest.mark.parametrize("mu,slides", [(0.0, True), (0.8, False)])
def test_friction_holds_a_sheet_on_a_slope_only_when_high(mu, slides):
    angle = np.radians(20.0)  # tan = 0.36
    v, f = sheet(4, 0.3, centre=True)
    c, s = np.cos(angle), np.sin(angle)
    thick = 0.003
    normal = np.array([-s, 0.0, c])
    x0 = np.stack([v[:, 0] * c, v[:, 1], v[:, 0] * s], 1) + (thick + 1e-4) * normal  # lying on the slope
    sim = ShellSimulation(x0, f, material=SOFT, colliders=_slope(angle, mu), collision_thickness=thick,
                          frame_dt=1 / 24, substeps=2)
    for _ in range(24):
        sim.step()
    moved = (sim.x - x0).mean(axis=0)
    downhill = -np.array([c, 0.0, s])
    travel = float(moved @ downhill)
    if slides:
        expect = 0.5 * 9.81 * np.sin(angle) * sim.time ** 2  # frictionless: g sin α t²/2
        assert travel == pytest.approx(expect, rel=0.05)
    else:
        assert abs(travel) < 2e-3
    gap = (sim.x - x0) @ normal
    assert gap.min() > -1e-3  # it stays on the slope


def test_open_collider_leaves_vertices_behind_it_alone_and_catches_crossings():
    plane = ShellColliders(np.array([[-5.0, -5, 0], [5, -5, 0], [5, 5, 0], [-5, 5, 0]]), [[0, 1, 2], [0, 2, 3]])
    v, f = sheet(5, 0.4, z=-0.2, centre=True)  # under the plane: falls away freely
    sim = ShellSimulation(v, f, material=SOFT, colliders=plane, frame_dt=1 / 24, substeps=1)
    sim.step()
    assert sim.stats["collisions_resolved"] == 0
    above, _ = sheet(5, 0.4, z=0.05, centre=True)
    fast = np.zeros_like(above)
    fast[:, 2] = -3.0  # crosses the plane within one step
    sim = ShellSimulation(above, f, material=SOFT, colliders=plane, initial_velocities=fast,
                          collision_thickness=0.002, frame_dt=1 / 24, substeps=1)
    sim.step()
    assert sim.x[:, 2].min() >= 0.002 - 1e-9
    assert sim.v[:, 2].min() >= -1e-9  # the normal velocity into the plane is gone (inelastic)


def test_a_vertex_passing_beside_an_open_colliders_edge_is_not_pulled_onto_it():
    """A vertex that goes below an open plane's level beside its edge, never within its clearance, is no
    contact (it was pulled 3 cm back onto the edge: behind the plane of its nearest triangle, it counted as
    having gone through it); one that goes through the plane is caught, even 3 cm deep in one step."""
    plane = ShellColliders(np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]), [[0, 1, 2], [0, 2, 3]])
    x_prev = np.array([[1.02, 0.5, 0.001], [0.5, 0.5, 0.003], [0.5, 0.5, 0.01]])
    x = np.array([[1.03, 0.5, -0.004], [0.5, 0.5, -0.002], [0.5, 0.5, -0.03]])
    ids, target, normal, depth, _, _ = plane.contacts(x_prev, x, np.ones(3, bool), 0.005, 1 / 48, 0.3)
    assert ids.tolist() == [1, 2]
    assert np.allclose(target, [[0.5, 0.5, 0.005]] * 2, rtol=0, atol=1e-15)
    assert np.allclose(normal, [[0, 0, 1]] * 2) and np.allclose(depth, [0.007, 0.035], rtol=1e-12)


def test_open_edges_are_the_sides_of_one_face_after_welding_and_subdivision():
    """``ShellColliders.open_edges``: a square of two triangles has its four outer sides open and its diagonal
    not; a closed icosphere has none, also when every face has its own vertices (welded by position); a
    long strip of two triangles cut into pieces with T-junctions has open sides only along its outline."""
    square = ShellColliders(np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]), [[0, 1, 2], [0, 2, 3]])
    assert square.open_edges.sum() == 4
    sv, sf = icosphere(2, 0.3)
    assert not ShellColliders(sv, sf).open_edges.any()
    split = ShellColliders(sv[sf.ravel()], np.arange(3 * len(sf)).reshape(-1, 3))  # no shared vertices
    assert not split.open_edges.any()
    # a 10 m × 0.1 m strip and a small square beside it: the strip's triangles are cut into short pieces
    strip = ShellColliders(np.array([[0.0, 0, 0], [10, 0, 0], [10, 0.1, 0], [0, 0.1, 0],
                                     [0, 1, 0], [0.1, 1, 0], [0.1, 1.1, 0]]), [[0, 1, 2], [0, 2, 3], [4, 5, 6]])
    assert len(strip.faces) > 10  # the two long triangles were cut
    a, b, c = strip.a, strip.b, strip.c
    for k, (p, q) in enumerate(((a, b), (b, c), (c, a))):
        mid = 0.5 * (p + q)
        on_outline = ((np.abs(mid[:, 1]) < 1e-12) | (np.abs(mid[:, 1] - 0.1) < 1e-12)
                      | (np.abs(mid[:, 0]) < 1e-12) | (np.abs(mid[:, 0] - 10) < 1e-12))
        strip_piece = mid[:, 1] <= 0.1 + 1e-12
        assert np.array_equal(strip.open_edges[strip_piece, k], on_outline[strip_piece]), k
    small = a[:, 1] > 0.5  # the lone small triangle: every side open
    assert small.sum() == 1 and strip.open_edges[small].all()


def test_beside_an_open_edge_the_distance_is_unsigned():
    """Below an open triangle's plane beyond its open side the distance is positive (outside, the side rounded)
    and continuous across the plane; beyond a closed side (shared with a neighbour) it keeps its sign; under
    the face it is negative either way. The derivatives still match finite differences there."""
    a, b, c = np.array([[0.0, 0, 0]]), np.array([[1.0, 0, 0]]), np.array([[0.0, 1, 0]])
    p = np.array([[0.5, -0.2, -0.05], [0.5, -0.2, 0.05], [0.2, 0.2, -0.05], [-0.1, -0.1, -0.05]])
    A, B, C = (np.repeat(z, len(p), 0) for z in (a, b, c))
    first_open = np.repeat([[True, False, False]], len(p), 0)  # side a → b (y = 0) open
    d_open = point_triangle_distance(p, A, B, C, open_edges=first_open)[0]
    d_closed = point_triangle_distance(p, A, B, C)[0]
    beside = np.hypot(0.2, 0.05)
    assert d_open[0] == pytest.approx(beside) and d_open[1] == pytest.approx(beside)  # below and above alike
    assert d_closed[0] == pytest.approx(-beside)
    assert d_open[2] == pytest.approx(-0.05) and d_closed[2] == pytest.approx(-0.05)  # under the face
    assert d_open[3] == pytest.approx(np.linalg.norm(p[3]))  # beside its corner a, on the open side
    w = closest_points_barycentric(p, A, B, C)[1]
    assert beside_open_edge(w, first_open).tolist() == [True, True, False, True]
    d, n, _, H = point_triangle_distance(p[:1], a, b, c, with_hessian=True, open_edges=first_open[:1])
    eps = 1e-6
    for k in range(3):
        e = np.zeros((1, 3))
        e[0, k] = eps
        dp = point_triangle_distance(p[:1] + e, a, b, c, open_edges=first_open[:1])
        dm = point_triangle_distance(p[:1] - e, a, b, c, open_edges=first_open[:1])
        assert (dp[0] - dm[0])[0] / (2 * eps) == pytest.approx(n[0, k], rel=1e-6)
        assert np.allclose((dp[1] - dm[1])[0] / (2 * eps), H[0, :, k], rtol=1e-5, atol=1e-8)


def test_a_vertex_in_a_faces_plane_beside_it_is_in_front():
    """A vertex right above a box's edge lies in its side face's plane, where d·n is round-off: 1 cm above the
    edge (within the 2.5 cm clearance) it goes up to the clearance over the rounded edge, 10 cm above it is
    no contact. (It was pulled 2.5 cm sideways, or from 10 cm above down onto the box's side, by whichever
    sign the round-off gave.)"""
    import trimesh

    box = trimesh.creation.box((0.6, 0.6, 0.6))
    col = ShellColliders(box.vertices, box.faces, thickness=0.02)
    x = np.array([[-0.3, 0.05 * k, 0.31] for k in range(-3, 4)] + [[-0.3, 0.05 * k, 0.4] for k in range(-3, 4)])
    ids, target, normal, depth, _, _ = col.contacts(x, x, np.ones(len(x), bool), 0.005, 1 / 48, 0.3)
    assert ids.tolist() == list(range(7))
    assert np.allclose(normal, [0, 0, 1], rtol=0, atol=1e-12)
    assert np.allclose(target, x[:7] + [0, 0, 0.015], rtol=0, atol=1e-12)


@pytest.mark.parametrize("integrator", ["NEWMARK", "LINEARLY_IMPLICIT"])
def test_cloth_lying_half_over_an_open_planes_edge_hangs_down_over_it(integrator):
    """A 1 m cotton sheet lying on an open plane collider (a 2 m square of two triangles, as Blender's Plane
    with a Collision modifier) with half of it beyond the edge: the overhang swings down over the edge and
    hangs (its lowest vertex 0.4–0.6 m below the plane within 0.4 s), the rest stays on the plane, nothing
    is pushed off it and the sheet gains no energy. It stayed flat in mid-air beyond the edge (linearly
    implicit: every vertex there that sank below the plane's level was taken for one that went through it)
    or was thrown up off the plane at 15 m/s (Newmark: the contact penalty took those vertices for ones half
    a metre inside)."""
    plane = ShellColliders(np.array([[-1.0, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]]), [[0, 1, 2], [0, 2, 3]])
    v, f = sheet(11, 1.0, z=0.003)
    v[:, 0] += 0.5
    v[:, 1] -= 0.5
    sim = ShellSimulation(v, f, material=MATERIAL_PRESETS["COTTON"], colliders=plane, frame_dt=1 / 24, substeps=4,
                          integrator=integrator, friction=0.5, collision_thickness=0.002)
    on_plane = v[:, 0] < 0.95
    lowest, peak_energy = [], 0.0
    for _ in range(10):
        sim.step()
        lowest.append(sim.x[:, 2].min())
        peak_energy = max(peak_energy, sim.kinetic_energy())
    assert -0.6 <= min(lowest) <= -0.4  # (the hanging half pulls the rest a little way over the edge)
    assert np.abs(sim.x[on_plane, 2] - 0.002).max() < 2e-3  # resting on the plane, within its contact band
    assert sim.x[:, 0].min() > 0.45
    potential_drop = 9.81 * sim.masses[~on_plane].sum() * 0.6  # the overhang's mass falling 0.6 m at most
    assert peak_energy < potential_drop
    assert sim.stats["contact_fallbacks"] <= 3


def test_animated_collider_lifts_the_sheet():
    plate_v = np.array([[-1.0, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]])
    plate = ShellColliders(plate_v, [[0, 1, 2], [0, 2, 3]], thickness=0.0)
    times = np.array([0.0, 1.0])
    track = np.stack([plate_v, plate_v + [0, 0, 0.5]])
    v, f = sheet(5, 0.5, z=0.003, centre=True)
    sim = ShellSimulation(v, f, material=SOFT, colliders=plate, collider_track=(times, track),
                          collision_thickness=0.003, frame_dt=1 / 24, substeps=2)
    for _ in range(24):
        sim.step()
    assert sim.x[:, 2].min() >= 0.5 + 0.003 - 1e-6
    assert sim.x[:, 2].max() < 0.5 + 0.02
    with pytest.raises(ShellInputError, match="collider_track"):
        ShellSimulation(v, f, material=SOFT, colliders=plate, collider_track=(times, track[:, :3]))


@pytest.mark.parametrize("integrator", ["NEWMARK", "BACKWARD_EULER"])
def test_a_sheet_whose_support_drops_away_falls_freely(integrator):
    """A sheet resting on a plate that, after a twelfth of a second, drops away faster than gravity: its first
    steps are in contact (backward Euler with the contact's Jacobian in its factor), the later ones not (the
    scheme's own solver on its constant factor), and the sheet falls freely, flat, each step the integrator's own
    exact recursion for a constant force to the Newton tolerance (from the state after the first free
    step, whose Newmark trapezoid still averages the supported a = 0 with the free a = −g): Newmark
    z' = z + h v − g h²/2, v' = v − g h; backward Euler v' = v − g h, z' = z + h v'."""
    plate_v = np.array([[-1.0, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]])
    plate = ShellColliders(plate_v, [[0, 1, 2], [0, 2, 3]], thickness=0.0)
    times = np.array([0.0, 1 / 12, 1 / 12 + 0.1])
    track = np.stack([plate_v, plate_v, plate_v - [0, 0, 2.0]])  # 2 m in 0.1 s: far faster than the sheet falls
    v, f = sheet(5, 0.5, z=0.003, centre=True)
    h = 1 / 48
    sim = ShellSimulation(v, f, material=SOFT, colliders=plate, collider_track=(times, track),
                          collision_thickness=0.003, frame_dt=h, substeps=1, integrator=integrator)
    free_from, states, held_contact = None, [], False
    for k in range(14):
        contacts = sim.stats["contacts_in_solve"]
        sim.step()
        held_contact |= sim.damped_solver._contact_factor
        if sim.stats["contacts_in_solve"] == contacts and free_from is None and k > 0:
            free_from = k  # this step had no contact
        states.append((sim.x.copy(), sim.v.copy()))
    assert held_contact and free_from is not None and free_from >= 3
    g, L = 9.81, sim.length_scale
    z, vz = states[free_from][0][:, 2], states[free_from][1][:, 2]
    for x, _ in states[free_from + 1:]:
        if integrator == "NEWMARK":
            z, vz = z + h * vz - 0.5 * g * h * h, vz - g * h
        else:
            vz = vz - g * h
            z = z + h * vz
        assert np.abs(x[:, 2] - z).max() <= 1e-7 * L
        assert np.ptp(x[:, 2]) <= 1e-7 * L
    assert states[-1][0][:, 2].max() < -0.05  # it left the plate's old place: it fell


def test_self_collision_keeps_a_folded_sheet_from_passing_through_itself():
    """A strip folded over itself (the upper half 10 cm above the pinned lower half, joined by one
    vertical row of edges at their rest length) falls under gravity: without self-collision it passes
    through the lower half, with it the upper layer stays above."""
    n = 11
    v, f = grid_disk(n - 1, 1.0)  # spacing 0.1
    lower = v[:, 0] <= 0.5 + 1e-9
    right = ~lower
    x0 = v.copy()
    x0[right, 0] = 1.1 - v[right, 0]  # column 0.6 goes to 0.5, right above column 0.5
    x0[right, 2] = 0.1

    def run(self_collision):
        sim = ShellSimulation(v, f, material=LIMP, initial_vertices=x0, pinned=lower, self_collision=self_collision,
                              collision_thickness=0.004, air_damping=1.0, frame_dt=1 / 24, substeps=2,
                              integrator="BACKWARD_EULER", newton_tol=1e-6)
        for _ in range(18):
            sim.step()
        return sim

    through = run(False)
    kept = run(True)
    over = right & (x0[:, 0] < 0.45)  # upper-layer vertices that lie over the lower half
    assert through.x[over, 2].min() < -0.02
    assert kept.x[over, 2].min() >= 0.004 - 1e-3
    assert kept.stats["self_collisions_resolved"] > 0


def test_collider_input_is_checked():
    with pytest.raises(ValueError):
        ShellColliders(np.zeros((3, 3)) * np.nan, [[0, 1, 2]])
    with pytest.raises(ValueError):
        ShellColliders(np.eye(3), [[0, 1, 5]])
    with pytest.raises(ValueError):
        ShellColliders(np.eye(3), [[0, 1, 2]], thickness=-1.0)


# --- contact energies of the implicit solve -------------------------------------------------------------

def _fd_columns(fun, x, eps):
    """Central differences of ``fun`` (vector valued) along every coordinate of ``x`` ``(K, 3)``: ``(K, ..., 3)``."""
    cols = []
    for j in range(3):
        dx = np.zeros_like(x)
        dx[:, j] = eps
        cols.append((fun(x + dx) - fun(x - dx)) / (2 * eps))
    return np.stack(cols, axis=-1)


def test_point_triangle_distance_gradient_and_hessian_match_finite_differences():
    rng = np.random.default_rng(3)
    K = 3000
    a, b, c = (rng.standard_normal((K, 3)) for _ in range(3))
    p = 1.5 * rng.standard_normal((K, 3))
    d, n, w, H = point_triangle_distance(p, a, b, c, with_hessian=True)
    q = w[:, :1] * a + w[:, 1:2] * b + w[:, 2:] * c
    assert np.allclose(np.abs(d), np.linalg.norm(p - q, axis=1), atol=1e-12)
    N = np.cross(b - a, c - a)
    assert np.all(np.sign(d) * np.sign(np.einsum("ij,ij->i", p - q, N)) >= 0)  # signed by the plane side
    # away from the Voronoi-region boundaries (where ∇²d jumps) and from the plane beside the triangle
    eps = 1e-6
    same = np.ones(K, bool)
    for j in range(3):
        for sgn in (1, -1):
            dp = np.zeros(3)
            dp[j] = sgn * 3 * eps
            w2 = point_triangle_distance(p + dp, a, b, c)[2]
            same &= np.all((w2 > 0) == (w > 0), axis=1)
    same &= np.abs(d) > 1e-3
    g_fd = _fd_columns(lambda y: point_triangle_distance(y, a, b, c)[0], p, eps)
    H_fd = _fd_columns(lambda y: point_triangle_distance(y, a, b, c)[1], p, eps)
    assert same.sum() > 0.95 * K
    assert np.abs(g_fd - n)[same].max() < 1e-6
    rel = np.abs(H_fd - H)[same].max(axis=(1, 2)) / np.maximum(np.abs(H[same]).max(axis=(1, 2)), 1.0)
    assert rel.max() < 1e-5
    # the distance is convex in front of the triangle and linear over its interior
    front = same & (d > 0)
    assert np.linalg.eigvalsh(H[front]).min() > -1e-12
    interior = (w > 0).all(axis=1)
    assert np.abs(H[interior]).max() == 0.0


def test_contact_penalty_is_c2_and_its_derivatives_match():
    kappa, width = 3.0, 0.01
    g = np.linspace(-0.02, 0.05, 7001)
    psi, d1, d2 = contact_penalty(g, kappa, width)
    h = g[1] - g[0]
    assert np.allclose(np.gradient(psi, h)[1:-1], d1[1:-1], atol=2e-4 * kappa * width)
    assert np.allclose(np.gradient(d1, h)[1:-1], d2[1:-1], atol=2e-2 * kappa)
    assert np.all(psi[g <= 0] == 0) and np.all(d2 >= 0)
    at = contact_penalty(np.array([width - 1e-12, width + 1e-12]), kappa, width)
    for values in at:
        assert values[0] == pytest.approx(values[1], rel=1e-9, abs=1e-12)
    assert contact_penalty(np.array([0.1]), kappa, width)[1][0] == pytest.approx(kappa * (0.1 - width / 2))


def _sphere_contact(friction=0.3, seed=5):
    sv, sf = icosphere(3, 0.3)
    col = ShellColliders(sv, sf, thickness=0.02)
    rng = np.random.default_rng(seed)
    x0 = rng.standard_normal((400, 3))
    x0 /= np.linalg.norm(x0, axis=1)[:, None]
    x0 = 0.335 * x0[x0[:, 2] > 0.2]
    masses = np.full(len(x0), 1e-3)
    cp = build_contact_potential(x0, 0.99 * x0, np.ones(len(x0), bool), masses, 1 / 48, 0.25, colliders=col,
                                 sheet_thickness=0.005, friction=friction, ground_height=0.1)
    return cp, x0, rng


@pytest.mark.parametrize("part", ["normal", "friction"])
def test_contact_potential_gradient_and_hessian_match_finite_differences(part):
    """Penalty (exact Hessian) and the lagged friction potential (both regimes: slips of 1e-5 m are static,
    1e-2 m kinetic, against a smoothing length of 4e-3 m/s × h = 8e-5 m) on a sphere collider plus the ground."""
    cp, x0, rng = _sphere_contact()
    assert len(cp) > 50 and cp.n_ground > 0
    cp.update_normal_forces(0.985 * x0)
    assert cp.has_friction()
    if part == "normal":
        eg = cp.normal_energy_gradient

        def hess(y):
            return cp.normal_hessian(y, exact=True)
    else:
        eg, hess = cp.friction_energy_gradient, cp.friction_hessian
    for scale in (1e-5, 1e-2):
        x = x0 + scale * rng.standard_normal(x0.shape)
        E, g = eg(x)
        H = hess(x).toarray()
        assert E > 0
        eps = 1e-8
        ids = cp.vertices[:40]
        g_fd, H_fd = np.zeros((len(ids), 3)), np.zeros((3 * len(x), 3 * len(ids)))
        for k, i in enumerate(ids):
            for j in range(3):
                xp, xm = x.copy(), x.copy()
                xp[i, j] += eps
                xm[i, j] -= eps
                Ep, gp = eg(xp)
                Em, gm = eg(xm)
                g_fd[k, j] = (Ep - Em) / (2 * eps)
                H_fd[:, 3 * k + j] = (gp - gm).ravel() / (2 * eps)
        assert np.abs(g_fd - g[ids]).max() <= 1e-6 * np.abs(g).max()
        cols = (3 * ids[:, None] + np.arange(3)).ravel()
        assert np.abs(H_fd - H[:, cols]).max() <= 1e-5 * np.abs(H).max()
        # the Jacobian's part is symmetric positive semidefinite
        Hs = cp.hessian(x).toarray()
        assert np.allclose(Hs, Hs.T) and np.linalg.eigvalsh(Hs).min() > -1e-9 * np.abs(Hs).max()


def test_friction_force_never_exceeds_mu_times_the_normal_force():
    cp, x0, rng = _sphere_contact(friction=0.4)
    cp.update_normal_forces(0.985 * x0)
    x = x0 + 0.05 * rng.standard_normal(x0.shape)
    _, g = cp.friction_energy_gradient(x)
    bound = np.zeros(len(x0))
    np.add.at(bound, cp.vertices, 0.4 * cp.normal_force)
    assert np.all(np.linalg.norm(g, axis=1) <= bound * (1 + 1e-12) + 1e-300)


def _total_energy(sim):
    return sim.kinetic_energy() + sim.potential_energy()


def test_cotton_dropped_on_a_sphere_settles_outside_it_without_gaining_energy():
    """The default material (cotton, stiff membrane) and integrator (Newmark) with contact inside the step:
    no vertex closer than the collider's outer thickness, total energy (kinetic + elastic − gravity work)
    never rises by more than round-off from frame to frame after the impact, the sheet comes to rest on top."""
    sv, sf = icosphere(2, 0.3)
    colliders = ShellColliders(sv, sf, thickness=0.02)
    v, f = sheet(8, 0.9, z=0.45, centre=True)
    sim = ShellSimulation(v, f, material=MATERIAL_PRESETS["COTTON"], colliders=colliders, collision_thickness=0.005,
                          friction=0.3, air_damping=0.1, frame_dt=1 / 24, substeps=2)
    energies, radii = [_total_energy(sim)], []
    for _ in range(24):
        x = sim.step()
        energies.append(_total_energy(sim))
        radii.append(np.linalg.norm(x, axis=1).min())
    energies = np.array(energies)
    inscribed = 0.3 * np.cos(0.2)  # flat faces inside the circumsphere
    assert min(radii) >= inscribed + 0.02  # outside the collider's thickness
    assert np.all(np.diff(energies) <= 1e-6 * energies[0])  # never gains energy (falls, lands, settles)
    assert sim.kinetic_energy() < 1e-3 * energies[0]
    assert sim.stats["contacts_in_solve"] > 0 and sim.stats["contact_fallbacks"] == 0
    centre = np.argmin(np.linalg.norm(v[:, :2], axis=1))
    assert 0.3 < sim.x[centre, 2] < 0.3 + 0.03 + 0.01  # resting on top, at the clearance
    assert sim.x[:, 2].min() < 0.15  # the rest hangs down


def test_cloth_at_rest_on_the_ground_stays_there():
    v, f = sheet(8, 0.5, z=0.0)
    level = 0.005 * 1.1  # clearance plus the penalty band: where the solver rests a sheet
    x0 = v + [0.0, 0.0, level]
    sim = ShellSimulation(x0, f, material=MATERIAL_PRESETS["COTTON"], ground_height=0.0, collision_thickness=0.005,
                          friction=0.3, frame_dt=1 / 24, substeps=2)
    for _ in range(24):
        sim.step()
    assert np.abs(sim.x - x0).max() < 1e-4
    assert np.abs(sim.v).max() < 1e-3
    assert sim.stats["contact_fallbacks"] == 0


def test_candidate_pairs_with_per_point_bounds_are_exactly_the_brute_force_ones():
    """Every (point, centroid) pair within that point's own bound, none outside it — for bounds spread over
    four orders of magnitude (grouped by a factor √2) and for one common bound."""
    rng = np.random.default_rng(7)
    centroids = rng.uniform(-1, 1, (400, 3))
    points = rng.uniform(-1.2, 1.2, (300, 3))
    tree = cKDTree(centroids)
    dist = np.linalg.norm(points[:, None, :] - centroids[None, :, :], axis=2)
    for bound in (10.0 ** rng.uniform(-3, 0, len(points)), np.full(len(points), 0.3), 0.3):
        vi, ti = candidate_pairs(tree, points, bound)
        b = np.broadcast_to(np.asarray(bound, float), (len(points),))
        expected = {(int(i), int(j)) for i, j in zip(*np.nonzero(dist <= b[:, None]))}
        assert set(zip(vi.tolist(), ti.tolist())) == expected
        assert len(vi) == len(expected) and np.all(np.diff(vi) >= 0)  # no duplicates, sorted by point
    empty = candidate_pairs(tree, np.zeros((0, 3)), 0.1)
    assert len(empty[0]) == 0 and len(empty[1]) == 0


def test_nearest_collider_triangle_pruning_matches_measuring_every_candidate():
    """The contact potential measures only the candidates whose centroid bound can beat the nearest one of
    the last evaluation, and only the slots that can act: distances, normals and Hessians equal measuring
    every candidate pair wherever the penalty can act, over iterates that move the sheet across the
    sphere's triangles; a slot left unmeasured returns a lower bound of its distance beyond d̂ (so the same
    zero penalty, force and stiffness) and a zero Hessian."""
    sv, sf = icosphere(2, 0.3)
    col = ShellColliders(sv, sf)
    v, f = sheet(10, 0.5, z=0.31, centre=True)
    n = len(v)
    rng = np.random.default_rng(11)
    guess = v + [0.0, 0.0, -0.02]
    pot = build_contact_potential(v, guess, np.ones(n, bool), np.full(n, 1e-3), 1 / 48, 0.25, colliders=col,
                                  sheet_thickness=0.005)
    assert pot is not None and len(pot.coll["vertices"]) > 20
    c = pot.coll
    ps = c["pair_slot"]
    assert len(ps) > 5 * len(c["vertices"])  # several candidates per slot: something to prune
    skipped = measured = 0
    for step in range(6):
        x = guess + 0.01 * step * np.array([1.0, 0.5, 0.0]) + 2e-3 * rng.standard_normal(guess.shape)
        d, nrm, H = pot._collider_distances(x, with_hessian=True)
        p = x[c["vertices"][ps]]
        full = point_triangle_distance(p, c["a"], c["b"], c["c"], True)
        order = np.lexsort((np.abs(full[0]), ps))
        best = order[np.concatenate([[True], ps[order][1:] != ps[order][:-1]])]
        idle = d > c["d_hat"]
        exact = ~idle | (d == full[0][best])
        assert np.array_equal(d[exact], full[0][best][exact]) and np.array_equal(nrm[exact], full[1][best][exact])
        assert np.array_equal(H[exact], full[3][best][exact])
        assert exact[full[0][best] <= c["d_hat"]].all()  # every slot that can act is measured
        unmeasured = ~exact
        assert np.all(full[0][best][unmeasured] >= d[unmeasured]) and np.all(H[unmeasured] == 0.0)
        for ours, reference in zip(contact_penalty(c["d_hat"] - d, c["kappa"], c["width"]),
                                   contact_penalty(c["d_hat"] - full[0][best], c["kappa"], c["width"])):
            assert np.array_equal(ours, reference)
        skipped += int(unmeasured.sum())
        measured += int((~idle).sum())
    assert skipped > 0 and measured > 0  # both kinds of slot were exercised


def _contacts_measuring_every_pair(col, x_prev, x, thickness):
    """Reference for :meth:`ShellColliders.contacts`' choice: the nearest front candidate of every vertex."""
    n = len(x)
    travel = np.linalg.norm(x - x_prev, axis=1)
    bound = col.reach + thickness + float(col.thickness.max()) + travel
    vi, ti = candidate_pairs(col.tree, x, bound)
    pa, _, _, pn = col._prev
    clearance = thickness + col.thickness[ti]
    front = np.einsum("ij,ij->i", x_prev[vi] - pa[ti], pn[ti]) >= -clearance
    vi, ti, clearance = vi[front], ti[front], clearance[front]
    q, _ = closest_points_barycentric(x[vi], col.a[ti], col.b[ti], col.c[ti])
    dist = np.linalg.norm(x[vi] - q, axis=1)
    side = np.einsum("ij,ij->i", x[vi] - q, col.normal[ti])
    pen = clearance - np.where(side >= 0, dist, -dist)
    order = np.lexsort((dist, vi))
    best = order[np.concatenate([[True], vi[order][1:] != vi[order][:-1]])]
    best = best[pen[best] > 0]
    return vi[best], q[best]


def test_collider_contacts_prune_to_the_same_nearest_triangles():
    """``ShellColliders.contacts`` measures only the candidates whose centroid bound can beat the nearest
    front one and that lie within the vertex's reach (clearance + its travel + the collider's motion): the
    same contact vertices and contact points as measuring every candidate, for sheets resting on, sinking
    into and moving fast past a sphere, and for a sphere moving up to 6 cm into them in the step."""
    sv, sf = icosphere(2, 0.3)
    col = ShellColliders(sv, sf, thickness=0.001)
    v, f = sheet(14, 0.8, z=0.0, centre=True)
    rng = np.random.default_rng(5)
    thickness = 0.004
    for trial in range(12):
        shift = np.zeros(3)
        if trial >= 8:  # the sphere moves (the step's start kept for the side test): it engulfs vertices
            shift = rng.standard_normal(3)
            shift *= 0.06 / np.linalg.norm(shift)
            col.set_vertices(sv)
            col.set_vertices(sv + shift)
            assert col.motion == pytest.approx(0.06, rel=1e-12)
        # sheet points scattered around the sphere's surface, some inside, moving up to 5 cm in the step
        dirs = rng.standard_normal((len(v), 3))
        dirs /= np.linalg.norm(dirs, axis=1)[:, None]
        x = dirs * (0.3 + rng.uniform(-0.01, 0.02, (len(v), 1)))
        x_prev = x + rng.uniform(0.0, 0.05, (len(v), 1)) * dirs * (1 if trial % 2 else 0.2)
        if trial >= 8:  # just outside the sphere's old placement, moving up to 1 cm: the sphere comes to them
            x_prev = dirs * (0.3 + rng.uniform(0.005, 0.02, (len(v), 1)))
            x = x_prev + rng.uniform(-0.01, 0.01, (len(v), 1)) * dirs
        ids, target, normal, depth, vel, mu = col.contacts(x_prev, x, np.ones(len(v), bool), thickness, 1 / 48, 0.3)
        ref_ids, ref_q = _contacts_measuring_every_pair(col, x_prev, x, thickness)
        assert len(ids) > 10
        assert np.array_equal(ids, ref_ids)
        clearance = thickness + 0.001
        assert np.allclose(target - clearance * normal, ref_q, rtol=0, atol=1e-12)


def test_first_minimum_per_group_is_what_a_stable_sort_puts_first():
    from solvers.shells.contact import _first_minimum_per_group

    rng = np.random.default_rng(3)
    groups = np.sort(rng.integers(0, 50, 600))
    values = rng.integers(0, 6, 600).astype(float)  # many ties
    order = np.lexsort((values, groups))
    expected = order[np.concatenate([[True], groups[order][1:] != groups[order][:-1]])]
    assert np.array_equal(_first_minimum_per_group(values, groups), expected)


def test_a_drape_does_not_depend_on_the_order_of_the_collider_triangles():
    """The same sphere with its triangles listed in another order, each starting at another corner (as
    Blender's UV sphere primitive lists its faces from run to run): the drape is the same to the bit,
    though folding cloth amplifies the smallest difference (a tie broken another way)."""
    sv, sf = icosphere(3, 0.35)
    rng = np.random.default_rng(3)
    shuffled = np.roll(sf[rng.permutation(len(sf))], 1, axis=1)  # other order, other first corner, same winding
    v, f = sheet(14, 1.0, z=0.6, centre=True)
    runs = []
    for faces in (sf, shuffled):
        sim = ShellSimulation(v, f, material=MATERIAL_PRESETS["COTTON"], colliders=ShellColliders(sv, faces),
                              integrator="LINEARLY_IMPLICIT", frame_dt=1 / 24, substeps=2, air_damping=0.1)
        for _ in range(14):
            x = sim.step()
        assert sim.stats["contacts_in_solve"] > 0
        runs.append(x)
    assert np.array_equal(runs[0], runs[1])
