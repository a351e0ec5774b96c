"""Retriangulation of a free patch for Willmore hole filling (solvers/patch_remesh.py).

The hole: a unit icosphere (trimesh, 2,562 vertices) with its 30° cap removed, filled by a flat
one-vertex fan (what Blender's Fill + Poke makes) or a polar fan (rings of the rim's vertex count
around a centre); the rim and everything outside are fixed. Measured here (2 shared cores, load ~5):
one-vertex fan 6.5° → 35° smallest angle, radius error 0.174 (plain fairing) → 0.00066 (c = 3);
polar fan 5.6° → 32°, 0.024 → 0.00072.
"""

import numpy as np
import pytest
import trimesh

from solvers import patch_remesh as pr
from solvers import willmore as wm
from solvers.mesh_checks import edge_face_incidence, validate_triangle_mesh


def _holed_icosphere(level=4, cap_degrees=30.0):
    m = trimesh.creation.icosphere(subdivisions=level, radius=1.0)
    v, f = np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)
    cap = v[:, 2] > np.cos(np.radians(cap_degrees))
    keep = f[~cap[f].any(axis=1)]
    _, he_edge, counts = edge_face_incidence(keep)
    heads, tails = keep[:, [1, 2, 0]].ravel(), keep[:, [2, 0, 1]].ravel()
    boundary = counts[he_edge] == 1
    nxt = dict(zip(heads[boundary].tolist(), tails[boundary].tolist()))
    loop = [next(iter(nxt))]
    while nxt[loop[-1]] != loop[0]:
        loop.append(nxt[loop[-1]])
    return v, keep, np.array(loop)


def _fan(n_rings=1):
    """The hole filled flat by ``n_rings`` rings of the rim's vertex count around the rim's centroid
    (1: a one-vertex fan). Returns (positions, triangles, free)."""
    v, keep, loop = _holed_icosphere()
    x, faces, free = pr.fill_hole_with_rings(v, keep, loop, n_rings)
    validate_triangle_mesh(x, faces)
    return x, faces, free


FANS = {"one_vertex": 1, "polar": 7}  # 7 rings: about one per edge length


@pytest.fixture(scope="module", params=sorted(FANS))
def remeshed(request):
    x, f, free = _fan(FANS[request.param])
    return request.param, x, f, free, pr.remesh_patch(x, f, free)


def _closed_and_oriented(faces, n):
    heads, tails = faces.ravel(), faces[:, [1, 2, 0]].ravel()
    directed = heads * n + tails
    return len(np.unique(directed)) == len(directed) and np.isin(tails * n + heads, directed).all()


def test_outside_and_boundary_are_unchanged_exactly(remeshed):
    _, x, f, free, r = remeshed
    patch = pr.patch_face_mask(f, free)
    # every fixed vertex is kept, in order, at exactly its position, with an identity weight row
    assert not r.removed[~free].any()
    fixed_out = np.flatnonzero(np.isin(r.kept, np.flatnonzero(~free)))
    assert np.array_equal(r.kept[fixed_out], np.flatnonzero(~free))
    assert np.array_equal(r.vertices[fixed_out], x[~free])
    w = r.weights[fixed_out]
    assert np.array_equal(w.indices, np.flatnonzero(~free)) and np.all(w.data == 1.0)
    # the faces outside the patch come first, the same faces in the same order
    back = r.kept[r.faces[~r.patch_faces]]
    assert np.array_equal(back, f[~patch])
    # the patch's boundary (the rim loop) is the same set of directed edges
    def boundary(faces):
        e, he, c = edge_face_incidence(faces)
        heads, tails = faces[:, [1, 2, 0]].ravel(), faces[:, [2, 0, 1]].ravel()
        return {(int(a), int(b)) for a, b in zip(heads[c[he] == 1], tails[c[he] == 1])}
    new = boundary(r.faces[r.patch_faces])
    assert max(max(e) for e in new) < len(r.kept)  # the boundary consists of kept vertices
    assert {(int(r.kept[a]), int(r.kept[b])) for a, b in new} == boundary(f[patch])


def test_result_is_manifold_oriented_and_valid(remeshed):
    _, x, f, free, r = remeshed
    validate_triangle_mesh(r.vertices, r.faces)
    assert _closed_and_oriented(r.faces, len(r.vertices))
    assert len(r.free) == len(r.vertices) and not r.free[: len(r.kept)][~free[r.kept]].any()


def test_weights_reproduce_positions_and_interpolate_keys(remeshed):
    _, x, f, free, r = remeshed
    w = r.weights
    assert np.allclose(np.asarray(w.sum(axis=1)).ravel(), 1.0, atol=1e-12)
    assert (w.data >= 0).all() and np.diff(w.indptr).max() <= 3
    assert np.abs(w @ x - r.vertices).max() == 0.0
    # a key that is an affine map of the Basis is interpolated exactly (barycentric weights)
    a = np.array([[1.0, 0.2, 0.0], [0.0, 0.9, 0.1], [0.3, 0.0, 1.1]])
    key = x @ a.T + [0.1, -0.2, 0.25]
    assert np.abs(r.interpolate(key) - (r.vertices @ a.T + [0.1, -0.2, 0.25])).max() < 1e-12
    # every vertex lies on the input patch (its weights come from one input triangle)
    moved = np.diff(w.indptr) == 3
    assert moved.sum() > 50


def test_angles_and_edge_lengths_improve(remeshed):
    name, x, f, free, r = remeshed
    st = r.stats
    before = {"one_vertex": 6.5, "polar": 5.6}[name]
    assert st["min_angle_before"] == pytest.approx(before, abs=0.1)
    assert st["min_angle_after"] > 25.0  # measured 35.1° and 32.4°
    assert pr.min_patch_angle(r.vertices, r.faces, r.patch_faces) == pytest.approx(st["min_angle_after"])
    t = r.faces[r.patch_faces]
    e = np.concatenate([np.linalg.norm(r.vertices[t[:, k]] - r.vertices[t[:, (k + 1) % 3]], axis=1) for k in range(3)])
    L = r.target_length
    assert L == pytest.approx(0.0736, abs=5e-4)  # the fixed ring's mean edge length
    assert e.max() < 4 / 3 * L * 1.0001 and np.median(e) == pytest.approx(L, rel=0.2)
    valence = np.bincount(t.ravel(), minlength=len(r.vertices))[r.free]
    assert valence.max() <= 9 and abs(valence.mean() - 6) < 0.5
    if name == "one_vertex":
        assert r.free.sum() > 100  # the fan had one free vertex


def test_flips_make_the_flat_patch_delaunay(remeshed):
    _, x, f, free, r = remeshed
    tris, flips = pr.flip_patch_edges(r.vertices, r.faces[~r.patch_faces], r.faces[r.patch_faces])
    assert flips == 0  # remesh_patch ends with flips: nothing left to flip
    a, b, c, d, f0, f1, _ = pr._edge_pairs(r.faces[r.patch_faces], len(r.vertices))
    ang = pr._corner_angles(r.vertices, r.faces[r.patch_faces])
    t = r.faces[r.patch_faces]
    opposite = ang[f0, np.argmax(t[f0] == c[:, None], axis=1)] + ang[f1, np.argmax(t[f1] == d[:, None], axis=1)]
    # the flat fill is Delaunay except where the new edge exists already or would invert a triangle
    assert np.mean(opposite > np.pi + 1e-9) < 0.02


def test_flip_on_a_quad():
    x = np.array([[-0.3, 0, 0], [0, -1, 0], [0.3, 0, 0], [0, 1, 0]], float)
    tris = np.array([[0, 1, 3], [1, 2, 3]])  # the long 1–3 diagonal: opposite angles 147° + 147° > 180°
    out, flips = pr.flip_patch_edges(x, np.zeros((0, 3), np.int64), tris)
    assert flips == 1
    assert {tuple(sorted(t)) for t in out} == {(0, 1, 2), (0, 2, 3)}
    n = np.cross(x[out[:, 1]] - x[out[:, 0]], x[out[:, 2]] - x[out[:, 0]])
    assert (n[:, 2] > 0).all()  # orientation kept
    # a rest shape on which the quad is not convex (reflex at 1): the flip would invert a triangle there
    rest = np.array([[-1, 0, 0], [0, 0.5, 0], [1, 0, 0], [0, 1, 0]], float)
    assert pr.flip_patch_edges(x, np.zeros((0, 3), np.int64), tris, rest=rest)[1] == 0
    # an edge 0–2 that exists elsewhere in the mesh forbids it too
    assert pr.flip_patch_edges(x, np.array([[0, 2, 4]]), tris)[1] == 0


@pytest.mark.parametrize("name", sorted(FANS))
def test_hole_fill_radius_error_meets_the_bar(name):
    x, f, free = _fan(FANS[name])
    plain = wm.willmore_fair(x, f, steps=300, step_size=3.0, fixed=~free)
    plain_error = np.abs(np.linalg.norm(plain.positions[free], axis=1) - 1).max()
    solver = pr.RemeshedPatchFairing(x, f, free, step_size=3.0)
    res = solver.run(300)
    error = np.abs(np.linalg.norm(res.positions[solver.free], axis=1) - 1).max()
    # measured: one-vertex fan 0.174 → 0.00066, polar fan 0.024 → 0.00072 (bar 0.002)
    assert plain_error > 0.02
    assert error < 0.002
    assert res.converged and res.steps < 300
    fixed_new = np.flatnonzero(~solver.free)
    assert np.array_equal(res.positions[fixed_new], solver.rest_positions[fixed_new])
    assert res.willmore_before == pytest.approx(wm.willmore_functional(x, f))


@pytest.mark.parametrize("name", sorted(FANS))
def test_adaptive_step_fills_the_hole_within_the_default_steps(name):
    """The operator's default cap (20 steps) at the default c = 1: with the adaptive step the fill reaches
    the bar (measured 0.0006 / 0.0011 in 17–20 steps), at the fixed step it is still 0.05 off; the energy
    never rises and the fixed vertices stay exactly."""
    x, f, free = _fan(FANS[name])
    fixed_step = pr.RemeshedPatchFairing(x, f, free, step_size=1.0)
    fixed_res = fixed_step.run(20)
    adaptive = pr.RemeshedPatchFairing(x, f, free, step_size=1.0, adaptive_step=True)
    res = adaptive.run(20)

    def error(solver, r):
        return np.abs(np.linalg.norm(r.positions[solver.free], axis=1) - 1).max()

    assert error(fixed_step, fixed_res) > 0.02
    assert error(adaptive, res) < 0.002
    assert res.steps <= 20
    h = adaptive.solver
    assert h.h > 10 * h.mean_edge_length ** 2  # it grew
    fixed_new = np.flatnonzero(~adaptive.free)
    assert np.array_equal(res.positions[fixed_new], adaptive.rest_positions[fixed_new])
    # on one connectivity (no retriangulation) the growing step keeps the energy monotone and its
    # factorisations counted
    plain = wm.WillmoreFairing(x, f, fixed=~free, step_size=1.0, adaptive_step=True)
    plain.run(20)
    history = np.array(plain.energy_history)
    assert np.all(np.diff(history) <= 0.0) and history[-1] < 0.5 * history[0]
    assert plain.factorizations > 1 and plain.h > plain.h_min


def test_a_good_patch_changes_little():
    """The 30° cap's own triangulation (not flattened): hardly anything to do."""
    m = trimesh.creation.icosphere(subdivisions=4, radius=1.0)
    v, f = np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)
    free = v[:, 2] > np.cos(np.radians(30))
    r = pr.remesh_patch(v, f, free)
    assert r.stats["splits"] == 0
    assert abs(r.stats["patch_faces_after"] - r.stats["patch_faces_before"]) <= 0.1 * r.stats["patch_faces_before"]
    assert r.stats["min_angle_after"] > 40.0  # measured 54.0° → 44.8°: still far from slivers


def test_bad_input():
    x, f, free = _fan(1)
    with pytest.raises(ValueError, match="empty"):
        pr.remesh_patch(x, f, np.zeros(len(x), bool))
    with pytest.raises(ValueError, match="boolean array"):
        pr.remesh_patch(x, f, free[:-1])
    with pytest.raises(ValueError, match="target edge length"):
        pr.remesh_patch(x, f, free, target_length=-1.0)


def test_needs_remesh_flags_fans_not_even_patches():
    for rings in (1, 7):
        x, f, free = _fan(rings)
        assert pr.patch_needs_remesh(x, f, free)  # the fan's centre has valence 40+
    m = trimesh.creation.icosphere(subdivisions=4, radius=1.0)
    v, f = np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)
    cap = v[:, 2] > np.cos(np.radians(30))
    assert not pr.patch_needs_remesh(v, f, cap)
    x = v.copy()
    x[cap, 2] = 0.87  # flattened: still even
    assert not pr.patch_needs_remesh(x, f, cap)
    # one long edge (a vertex pulled far out) is enough
    x[np.flatnonzero(cap)[0]] *= 1.3
    assert pr.patch_needs_remesh(x, f, cap)


@pytest.mark.parametrize("n_rings", [1, 3])
@pytest.mark.parametrize("reverse", [False, True])
def test_fill_hole_with_rings_closes_the_hole_consistently_oriented(n_rings, reverse):
    v, keep, loop = _holed_icosphere()
    x, faces, filled = pr.fill_hole_with_rings(v, keep, loop[::-1] if reverse else loop, n_rings)
    validate_triangle_mesh(x, faces)  # manifold, consistently oriented, no zero areas
    _, _, counts = edge_face_incidence(faces)
    assert (counts == 2).all()  # closed again
    assert filled.sum() == (n_rings - 1) * len(loop) + 1
    kept = np.unique(keep)
    assert np.array_equal(x[~filled], v[kept])  # the old vertices, in order, unmoved
    centre = x[filled][-1]
    assert np.allclose(centre, v[loop].mean(axis=0))
