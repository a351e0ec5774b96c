"""Point location, velocity reconstruction, backtracking and loop circulation (solvers/fluid/advection.py)."""

import numpy as np
import pytest

from solvers.dec import SimplicialComplex, bcc_tets, periodic_triangle_grid, simplex_corners
from solvers.fluid.advection import (
    SimplexLocator,
    backtrace,
    closest_point_on_triangles,
    gauss_legendre_segments,
    interpolate_vertex_field,
    loop_circulation,
    ring_pairs,
    simplex_neighbors,
    tet_flux_normals,
    triangle_flux_normals,
    vertex_velocity_matrix,
)
from solvers.fluid.surface import disc_mesh


def _disc(h, radius=1.0):
    v, f = disc_mesh(radius, h)
    cx = SimplicialComplex.from_faces(f, v)
    return v, cx


def _edge_fluxes(cx, v, field, n=4):
    """Exact (Gauss) fluxes through sorted edges, positive to the right of a→b (planar, normal +z)."""
    e = cx.edges
    pa, pb = v[e[:, 0]], v[e[:, 1]]
    pts, w = gauss_legendre_segments(pa, pb, n)
    u = field(pts.reshape(-1, 3)).reshape(len(e), n, 3)
    return np.einsum("ek,ek->e", np.einsum("enk,n->ek", u, w), np.cross(pb - pa, [0.0, 0.0, 1.0]))


def _planar_matrix(cx, v, gradient=False):
    corners = simplex_corners(cx)
    normals = triangle_flux_normals(corners, cx.orientation)
    b = cx.boundary_simplices(0)
    extra = ring_pairs(cx.simplices(2), cx.n_vertices, b)
    bases = np.broadcast_to(np.eye(3)[:2], (cx.n_vertices, 2, 3))
    return vertex_velocity_matrix(corners, cx.simplices(2), cx.face_index(2), normals, cx.n_vertices, cx.n_edges,
                                  bases=bases, extra_pairs=extra, vertex_positions=v, return_gradient=gradient)


def _kuhn_cube(n):
    """Unit cube cut into n³ cubes of 6 Kuhn tets each (the domain is exactly the cube)."""
    g = np.arange(n + 1)
    I, J, K = np.meshgrid(g, g, g, indexing="ij")
    X = np.stack([I.ravel(), J.ravel(), K.ravel()], axis=1) / n

    def vid(i, j, k):
        return (i * (n + 1) + j) * (n + 1) + k

    c = np.stack(np.meshgrid(np.arange(n), np.arange(n), np.arange(n), indexing="ij"), axis=-1).reshape(-1, 3)
    tets = []
    from itertools import permutations

    for perm in permutations(range(3)):
        p = c.copy()
        ids = [vid(*p.T)]
        for axis in perm:
            p = p.copy()
            p[:, axis] += 1
            ids.append(vid(*p.T))
        tets.append(np.stack(ids, axis=1))
    return X.astype(float), np.concatenate(tets)


def linear_field(x):
    return np.stack([0.3 + 2 * x[:, 0] - x[:, 1], -0.5 - 3 * x[:, 0] + 0.7 * x[:, 1], 0 * x[:, 0]], axis=1)


def smooth_field(x):
    return np.stack([np.sin(2 * x[:, 1]) + 0.3 * x[:, 0] ** 2, np.cos(2 * x[:, 0]) * x[:, 1], 0 * x[:, 0]], axis=1)


def test_closest_point_on_triangles_matches_brute_force():
    rng = np.random.default_rng(1)
    a, b, c = (rng.normal(size=(200, 3)) for _ in range(3))
    p = rng.normal(size=(200, 3)) * 2
    q, bary = closest_point_on_triangles(p, a, b, c)
    assert np.all(bary >= -1e-12) and np.allclose(bary.sum(1), 1)
    assert np.allclose(q, bary[:, :1] * a + bary[:, 1:2] * b + bary[:, 2:] * c)
    s, t = np.meshgrid(np.linspace(0, 1, 201), np.linspace(0, 1, 201))
    keep = s + t <= 1
    s, t = s[keep], t[keep]
    for i in range(0, 200, 20):
        grid = a[i] + s[:, None] * (b[i] - a[i]) + t[:, None] * (c[i] - a[i])
        best = np.min(np.linalg.norm(grid - p[i], axis=1))
        assert np.linalg.norm(q[i] - p[i]) <= best + 1e-12
        assert np.linalg.norm(q[i] - p[i]) >= best - 1e-2


def test_locator_planar_inside_and_clamped_outside():
    v, cx = _disc(0.1)
    corners = simplex_corners(cx)
    loc = SimplexLocator(corners, cx.simplices(2))
    rng = np.random.default_rng(0)
    p = np.c_[rng.uniform(-1.3, 1.3, (3000, 2)), np.zeros(3000)]
    s, bary, pos, inside = loc.locate(p)
    assert np.all(bary >= -1e-10)
    assert np.allclose(np.einsum("pk,pkd->pd", bary, corners[s]), pos, atol=1e-12)
    r = np.linalg.norm(p[:, :2], axis=1)
    assert np.all(inside[r < 0.99]) and not np.any(inside[r > 1.0 + 1e-9])
    assert np.allclose(pos[inside], p[inside])
    out = ~inside
    # clamped onto the boundary polygon (inscribed in the unit circle), radially close to the circle
    rp = np.linalg.norm(pos[out, :2], axis=1)
    assert np.all(rp <= 1.0 + 1e-12) and np.all(rp > 1.0 - 0.01)
    # the clamped point is the closest point of the mesh: no vertex is closer than it (up to the polygon)
    d_clamp = np.linalg.norm(pos[out] - p[out], axis=1)
    d_vert = np.min(np.linalg.norm(p[out][:, None, :] - v[None, cx.boundary_simplices(0)], axis=2), axis=1)
    assert np.all(d_clamp <= d_vert + 1e-12)


def test_neighbors_and_the_walking_locator_agree_with_a_fresh_search():
    """The walk from the previous query's simplices (across the most negative facet) finds what a cold search
    finds — inside, clamped outside, and across a hole (an annulus: walks that leave through the inner wall)."""
    from solvers.fluid.surface import annulus_mesh

    v, f = annulus_mesh(1.0, 0.3, 0.08)
    cx = SimplicialComplex.from_faces(f, v)
    tri = cx.simplices(2)
    nb = simplex_neighbors(tri)
    # brute force: simplex t and nb[t, j] share exactly the facet opposite corner j
    for t in range(0, len(tri), 23):
        for j in range(3):
            facet = set(np.delete(tri[t], j))
            others = [u for u in range(len(tri)) if u != t and facet <= set(tri[u])]
            assert (others[0] if others else -1) == nb[t, j]
    corners = simplex_corners(cx)
    walker = SimplexLocator(corners, tri)
    rng = np.random.default_rng(1)
    p = np.c_[rng.uniform(-1.2, 1.2, (2000, 2)), np.zeros(2000)]
    walker.locate(p)
    for step in range(6):  # move the points: 0.4 to 2 edge lengths, some across the hole or out of the domain
        p = p + np.c_[rng.normal(0, 0.04 * (step + 1), (2000, 2)), np.zeros(2000)]
        s1, b1, pos1, in1 = walker.locate(p)
        s0, b0, pos0, in0 = SimplexLocator(corners, tri).locate(p)  # no hint: the centroid tree
        assert np.array_equal(in1, in0)
        assert np.allclose(pos1, pos0, atol=1e-12)
        same = s1 == s0  # a point on a shared edge may sit in either triangle: same position, same values
        assert same.mean() > 0.99
        assert np.allclose(np.einsum("pk,pkd->pd", b1, corners[s1]), pos1, atol=1e-12)
    assert walker.neighbors is not None and SimplexLocator(corners, tri, period=(1.0, 1.0)).neighbors is None


def test_locator_tets_and_periodic_and_sphere():
    X, T = _kuhn_cube(4)
    cx = SimplicialComplex.from_tets(X, T)
    corners = simplex_corners(cx)
    loc = SimplexLocator(corners, cx.simplices(3))
    rng = np.random.default_rng(2)
    lo, hi = X.min(0), X.max(0)
    p = rng.uniform(lo - 0.2, hi + 0.2, (2000, 3))
    s, bary, pos, inside = loc.locate(p)
    inbox = np.all((p > lo + 1e-9) & (p < hi - 1e-9), axis=1)
    assert np.all(inside[inbox]) and not np.any(inside[~np.all((p >= lo) & (p <= hi), axis=1)])
    assert np.allclose(np.einsum("pk,pkd->pd", bary, corners[s]), pos, atol=1e-12)
    assert np.allclose(pos, np.clip(p, lo, hi), atol=1e-12)  # closest point of a box
    # periodic torus: wrapped points are found in some image
    pos2, faces, offsets, period = periodic_triangle_grid(12, 12, (1.0, 1.0))
    tor = SimplicialComplex.from_periodic(pos2, faces, offsets, period)
    tc = simplex_corners(tor)
    ploc = SimplexLocator(tc, tor.simplices(2), period=period)
    q = np.c_[rng.uniform(-3, 3, (2000, 2)), np.zeros(2000)]
    s, bary, found, inside = ploc.locate(q)
    assert np.all(inside) and np.all(bary >= -1e-10)
    back = np.einsum("pk,pkd->pd", bary, tc[s])
    assert np.allclose(np.mod(back[:, :2] - q[:, :2] + 0.5, 1.0) - 0.5, 0, atol=1e-12)
    # sphere: closest point on the mesh
    trimesh = pytest.importorskip("trimesh")
    sph = trimesh.creation.icosphere(subdivisions=3)
    sx = SimplicialComplex.from_faces(np.asarray(sph.faces), np.asarray(sph.vertices))
    sloc = SimplexLocator(simplex_corners(sx), sx.simplices(2), surface=True)
    d = rng.normal(size=(500, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    s, bary, q3, _ = sloc.locate(1.3 * d)
    assert np.all(np.abs(np.linalg.norm(q3, axis=1) - 1) < 0.02)
    assert np.all(np.einsum("ij,ij->i", q3, d) > 0.99)


def test_vertex_velocities_exact_for_linear_fields_planar_and_tets():
    v, cx = _disc(0.1)
    R = _planar_matrix(cx, v)
    vv = (R @ _edge_fluxes(cx, v, linear_field)).reshape(-1, 3)
    assert np.abs(vv - linear_field(v)).max() < 1e-7  # ridge 1e-9 only
    _, RG = _planar_matrix(cx, v, gradient=True)
    grad = (RG @ _edge_fluxes(cx, v, linear_field)).reshape(-1, 3, 3)
    want = np.zeros((3, 3))
    want[:2, :2] = [[2.0, -1.0], [-3.0, 0.7]]
    assert np.abs(grad - want).max() < 1e-5
    # tets: face fluxes of a linear field (centroid rule is exact)
    X, T = bcc_tets((3, 3, 3), spacing=0.3)
    tx = SimplicialComplex.from_tets(X, T)
    c = simplex_corners(tx)
    normals = tet_flux_normals(c)
    G = np.array([[0.2, -1.0, 0.5], [1.0, 0.1, -0.3], [0.4, 0.6, -0.3]])

    def lin3(x):
        return np.array([0.1, -0.2, 0.3]) + x @ G.T

    tri = tx.triangles
    pt = X[tri]
    N = 0.5 * np.cross(pt[:, 1] - pt[:, 0], pt[:, 2] - pt[:, 0])
    flux = np.einsum("fk,fk->f", lin3(pt.mean(axis=1)), N)
    b = tx.boundary_simplices(0)
    extra = ring_pairs(tx.simplices(3), tx.n_vertices, b)
    R3 = vertex_velocity_matrix(c, tx.simplices(3), tx.face_index(3), normals, tx.n_vertices, len(tri),
                                extra_pairs=extra, vertex_positions=X)
    vv3 = (R3 @ flux).reshape(-1, 3)
    assert np.abs(vv3 - lin3(X)).max() < 1e-6


def test_velocity_reconstruction_is_second_order():
    """RMS error of the interpolated field inside the disc under refinement.

    Measured: linear interpolation 6.2e-3, 1.5e-3, 3.8e-4 (orders 2.06, 1.99);
    gradient-corrected 4.2e-3, 9.8e-4, 2.5e-4 (orders 2.09, 2.00). Asserted ≥ 1.7.
    """
    errs, gerrs = [], []
    hs = [0.1, 0.05, 0.025]
    rng = np.random.default_rng(0)
    q = np.c_[rng.uniform(-0.9, 0.9, (20000, 2)), np.zeros(20000)]
    q = q[np.linalg.norm(q, axis=1) < 0.9]
    for h in hs:
        v, cx = _disc(h)
        R, RG = _planar_matrix(cx, v, gradient=True)
        U = _edge_fluxes(cx, v, smooth_field)
        vv = (R @ U).reshape(-1, 3)
        corners = simplex_corners(cx)
        loc = SimplexLocator(corners, cx.simplices(2))
        s, bary, pos, _ = loc.locate(q)
        ui = interpolate_vertex_field(vv, cx.simplices(2), s, bary)
        errs.append(np.sqrt(np.mean(np.sum((ui - smooth_field(pos)) ** 2, axis=1))))
        ug = interpolate_vertex_field(vv, cx.simplices(2), s, bary, gradients=(RG @ U).reshape(-1, 3, 3),
                                      corners=corners)
        gerrs.append(np.sqrt(np.mean(np.sum((ug - smooth_field(pos)) ** 2, axis=1))))
    orders = np.log(np.array(errs[:-1]) / np.array(errs[1:])) / np.log(2)
    assert np.all(orders > 1.7), (errs, orders)
    gorders = np.log(np.array(gerrs[:-1]) / np.array(gerrs[1:])) / np.log(2)
    assert np.all(gorders > 1.7) and np.all(np.array(gerrs) < np.array(errs)), (gerrs, gorders)
    # the piecewise-constant Whitney field (per-triangle vector at the containing triangle) is only first order
    from solvers.dec import triangle_vectors_from_fluxes

    werr = []
    for h in hs[:2]:
        v, cx = _disc(h)
        wv = triangle_vectors_from_fluxes(cx, _edge_fluxes(cx, v, smooth_field))
        s, _, pos, _ = SimplexLocator(simplex_corners(cx), cx.simplices(2)).locate(q)
        werr.append(np.sqrt(np.mean(np.sum((wv[s] - smooth_field(pos)) ** 2, axis=1))))
    assert np.log(werr[0] / werr[1]) / np.log(2) < 1.3
    assert werr[1] > 5 * errs[1]


def test_backtrace_orders_on_rotation():
    def rot(x):
        return np.stack([-x[:, 1], x[:, 0], 0 * x[:, 0]], axis=1)

    p = np.array([[1.0, 0.0, 0.0], [0.3, -0.7, 0.0]])
    exact = np.stack([np.cos(-1.0) * p[:, 0] - np.sin(-1.0) * p[:, 1], np.sin(-1.0) * p[:, 0] + np.cos(-1.0) * p[:, 1],
                      0 * p[:, 0]], axis=1)
    for order, expected in ((2, 2), (3, 3), (4, 4)):
        e1 = np.abs(backtrace(p, rot, 1.0, order=order, substeps=8) - exact).max()
        e2 = np.abs(backtrace(p, rot, 1.0, order=order, substeps=16) - exact).max()
        assert abs(np.log2(e1 / e2) - expected) < 0.3
    assert np.abs(backtrace(p, rot, 1.0, order=4, substeps=32) - exact).max() < 1e-7


def test_loop_circulation_of_linear_field_is_twice_the_area_times_curl():
    th = np.linspace(0, 2 * np.pi, 37)[:-1]
    loop = np.stack([0.5 + 0.8 * np.cos(th), -0.2 + 0.5 * np.sin(th), 0 * th], axis=1)
    x, y = loop[:, 0], loop[:, 1]
    area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    curl = (-3.0) - (-1.0)  # ∂x u_y − ∂y u_x of linear_field
    assert abs(loop_circulation(loop, linear_field) - curl * area) < 1e-12
    both = loop_circulation(np.stack([loop, loop[::-1]]), linear_field)
    assert abs(both[0] + both[1]) < 1e-12
