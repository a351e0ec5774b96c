"""Whole-mesh unwrap without Blender: islands split like Blender's, n-gons, pins, quality measures."""

import numpy as np
import pytest

from mesh_factory import icosphere
from solvers.conformal import topology as tp
from solvers.conformal.chart import ChartOptions
from solvers.conformal.islands import split_islands
from solvers.conformal.quality import triangle_distortion, uv_quality
from solvers.conformal.unwrap import align_to_pins, unwrap_mesh
from solvers.mesh_checks import MeshError


def polymesh(vertices, polygons, seams=()):
    """The arrays of ``bridge.MeshArrays`` for a polygon mesh (fan-triangulated like Blender's loop triangles)."""
    sizes = np.array([len(p) for p in polygons])
    start = np.r_[0, np.cumsum(sizes)[:-1]]
    loops = np.concatenate([np.asarray(p) for p in polygons])
    k = np.concatenate([np.arange(1, s - 1) for s in sizes])
    poly = np.repeat(np.arange(len(polygons)), sizes - 2)
    tri_loops = np.stack([start[poly], start[poly] + k, start[poly] + k + 1], 1)
    nxt = np.concatenate([np.roll(np.arange(s), -1) + st for s, st in zip(sizes, start)])
    pairs = np.sort(np.stack([loops, loops[nxt]], 1), axis=1)
    edges = np.unique(pairs, axis=0)
    seam = np.zeros(len(edges), bool)
    for a, b in seams:  # a handful of test seams
        seam |= (edges == sorted((a, b))).all(axis=1)
    return dict(positions=np.asarray(vertices, float), loop_vertices=loops, polygon_loop_start=start,
                polygon_sizes=sizes, edges=edges, seams=seam, selected_polygons=np.ones(len(polygons), bool),
                triangle_loops=tri_loops, triangle_polygons=poly)


def quad_grid(n=8, bump=0.25):
    x = np.linspace(0, 1, n + 1)
    xx, yy = np.meshgrid(x, x, indexing="ij")
    v = np.stack([xx, yy, bump * np.sin(3 * xx) * np.cos(2 * yy)], -1).reshape(-1, 3)
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    polys = [[idx[i, j], idx[i + 1, j], idx[i + 1, j + 1], idx[i, j + 1]] for i in range(n) for j in range(n)]
    return v, polys, idx


def cube(subdiv=4):
    """A closed quad cube: 6 subdivided faces."""
    v, polys, _ = quad_grid(subdiv, 0.0)
    verts, faces = [], []
    rots = [np.eye(3), np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]]), np.array([[1, 0, 0], [0, 0, 1], [0, -1, 0]]),
            np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0]]), np.array([[0, 0, -1], [0, 1, 0], [1, 0, 0]]),
            np.array([[1, 0, 0], [0, -1, 0], [0, 0, -1]])]
    base = v - [0.5, 0.5, 0.0] + [0, 0, 0.5]
    for r in rots:
        off = len(verts) * len(v)
        verts.append(base @ np.asarray(r, float).T)
        faces += [[p + off for p in poly] for poly in polys]
    pts = np.concatenate(verts)
    _, inv = np.unique(np.round(pts, 9), axis=0, return_inverse=True)
    inv = inv.ravel()
    return np.unique(np.round(pts, 9), axis=0), [[int(inv[p]) for p in poly] for poly in faces]


# --- islands ----------------------------------------------------------------------------------


def test_seams_split_islands_like_blender():
    v, polys, idx = quad_grid(6)
    a = polymesh(v, polys)
    isl = split_islands(**{k: a[k] for k in ("loop_vertices", "polygon_loop_start", "polygon_sizes", "edges", "seams",
                                              "selected_polygons")}, triangle_loops=a["triangle_loops"],
                        triangle_polygons=a["triangle_polygons"])
    assert isl.n_islands == 1 and len(isl.uv_vertex_source) == 49
    # a seam across the grid splits it in two, duplicating the 7 vertices on it
    full = [(idx[3, j], idx[3, j + 1]) for j in range(6)]
    b = polymesh(v, polys, seams=full)
    r = unwrap_mesh(**b)
    assert len(r.islands) == 2
    isl2 = split_islands(**{k: b[k] for k in ("loop_vertices", "polygon_loop_start", "polygon_sizes", "edges",
                                               "seams", "selected_polygons", "triangle_loops", "triangle_polygons")})
    assert len(isl2.uv_vertex_source) == 49 + 7
    # a seam that stops inside (a slit) keeps one island and splits only its inner vertices
    c = polymesh(v, polys, seams=full[:3])
    isl3 = split_islands(**{k: c[k] for k in ("loop_vertices", "polygon_loop_start", "polygon_sizes", "edges",
                                               "seams", "selected_polygons", "triangle_loops", "triangle_polygons")})
    assert isl3.n_islands == 1 and len(isl3.uv_vertex_source) == 49 + 3  # boundary end + 2 inner vertices
    r3 = unwrap_mesh(**c)
    assert r3.quality.flips == 0 and r3.quality.degenerate == 0
    # the selection splits too: deselected faces are not part of any island
    d = polymesh(v, polys)
    d["selected_polygons"][[i * 6 + 3 for i in range(6)]] = False  # a column of quads
    r4 = unwrap_mesh(**d)
    assert len(r4.islands) == 2 and not r4.loop_mask[np.repeat(d["polygon_loop_start"][~d["selected_polygons"]], 4)
                                                    + np.tile(np.arange(4), 6)].any()


def test_cube_with_all_seams_gives_six_flat_squares():
    v, polys = cube(3)
    a = polymesh(v, polys)
    a["seams"] = np.array([len(np.unique(np.round(np.abs(v[e]), 6), axis=0)) > 0 for e in a["edges"]])
    # seams on the 12 cube edges: both endpoints on the same cube edge (two coordinates at ±0.5)
    on_edge = (np.abs(np.abs(v) - 0.5) < 1e-9).sum(axis=1) >= 2
    a["seams"] = on_edge[a["edges"]].all(axis=1)
    r = unwrap_mesh(**a)
    assert len(r.islands) == 6
    assert r.max_abs_u < 1e-12 and r.iterations == 0  # flat squares: isometric
    assert abs(r.quality.mean_qc - 1) < 1e-6 and r.quality.area_std < 1e-6  # float32 UVs
    assert r.quality.flips == 0


def test_closed_cube_without_seams_is_cut_and_reported():
    v, polys = cube(3)
    r = unwrap_mesh(**polymesh(v, polys))
    assert len(r.islands) == 1 and "slit" in r.islands[0].cuts and len(r.cut_edges) > 0
    assert r.quality.flips == 0 and r.quality.degenerate == 0
    # the cut runs along mesh edges
    a = polymesh(v, polys)
    keys = tp.edge_keys(a["edges"][:, 0], a["edges"][:, 1], len(v))
    assert np.isin(tp.edge_keys(r.cut_edges[:, 0], r.cut_edges[:, 1], len(v)), keys).all()


def test_ngons_keep_their_loops_and_are_never_cut_through():
    # a disk of quads around an octagon, on a dome
    k = 8
    t = 2 * np.pi * np.arange(k) / k
    inner = np.c_[0.4 * np.cos(t), 0.4 * np.sin(t), np.full(k, 0.3)]
    outer = np.c_[np.cos(t), np.sin(t), np.zeros(k)]
    v = np.concatenate([inner, outer])
    polys = [list(range(k))] + [[i, k + i, k + (i + 1) % k, (i + 1) % k] for i in range(k)]  # all CCW from +z
    a = polymesh(v, polys)
    r = unwrap_mesh(**a)
    uv = r.uv
    assert np.isfinite(uv).all() and r.loop_mask.all()
    # loops of the same vertex inside the island share one UV (no tear inside the n-gon)
    for vert in range(len(v)):
        same = uv[a["loop_vertices"] == vert]
        assert np.abs(same - same[0]).max() < 1e-12
    assert r.quality.flips == 0 and r.quality.degenerate == 0
    # closed version (octagon cap on both sides): the cut avoids the n-gon diagonals
    v2 = np.concatenate([inner, outer, inner * [1, 1, -1]])
    polys2 = [list(range(k))] + [[i, k + i, k + (i + 1) % k, (i + 1) % k] for i in range(k)]
    polys2 += [[2 * k + (i + 1) % k, k + (i + 1) % k, k + i, 2 * k + i] for i in range(k)]  # outward: down
    polys2 += [list(range(3 * k - 1, 2 * k - 1, -1))]
    b = polymesh(v2, polys2)
    r2 = unwrap_mesh(**b)
    keys = tp.edge_keys(b["edges"][:, 0], b["edges"][:, 1], len(v2))
    assert len(r2.cut_edges) and np.isin(tp.edge_keys(r2.cut_edges[:, 0], r2.cut_edges[:, 1], len(v2)), keys).all()
    for vert in range(len(v2)):
        same = r2.uv[b["loop_vertices"] == vert]
        # a vertex on the cut has one UV per side; off the cut, exactly one
        assert len(np.unique(np.round(same, 9), axis=0)) <= 2
    assert r2.quality.flips == 0


def test_quad_meshes_with_holes_and_handles_are_cut_along_mesh_edges():
    # an annulus of quads (two boundary loops) and a torus of quads: the diagonals of the quads are
    # never cut, and the cuts stay short paths
    k, rings = 24, 6
    t = 2 * np.pi * np.arange(k) / k
    r = np.linspace(0.5, 1.0, rings + 1)
    v = np.stack([np.outer(r, np.cos(t)), np.outer(r, np.sin(t)), 0.2 * np.outer(r**2, np.ones(k))], -1).reshape(-1, 3)
    idx = np.arange((rings + 1) * k).reshape(rings + 1, k)
    polys = [[idx[i, j], idx[i + 1, j], idx[i + 1, (j + 1) % k], idx[i, (j + 1) % k]] for i in range(rings) for j in range(k)]
    a = polymesh(v, polys)
    res = unwrap_mesh(**a)
    assert "joining 2 boundary loops" in res.islands[0].cuts and len(res.cut_edges) <= 2 * rings
    assert res.quality.flips == 0 and res.quality.degenerate == 0
    keys = tp.edge_keys(a["edges"][:, 0], a["edges"][:, 1], len(v))
    assert np.isin(tp.edge_keys(res.cut_edges[:, 0], res.cut_edges[:, 1], len(v)), keys).all()
    # torus of quads
    n1, n2 = 24, 12
    u1, u2 = np.meshgrid(2 * np.pi * np.arange(n1) / n1, 2 * np.pi * np.arange(n2) / n2, indexing="ij")
    rr = 2 + 0.7 * np.cos(u2)
    vt = np.stack([rr * np.cos(u1), rr * np.sin(u1), 0.7 * np.sin(u2)], -1).reshape(-1, 3)
    it = np.arange(n1 * n2).reshape(n1, n2)
    pt = [[it[i, j], it[(i + 1) % n1, j], it[(i + 1) % n1, (j + 1) % n2], it[i, (j + 1) % n2]] for i in range(n1) for j in range(n2)]
    b = polymesh(vt, pt)
    rt = unwrap_mesh(**b)
    assert "2 generator loops" in rt.islands[0].cuts and len(rt.cut_edges) <= 1.5 * (n1 + n2)
    kt = tp.edge_keys(b["edges"][:, 0], b["edges"][:, 1], len(vt))
    assert np.isin(tp.edge_keys(rt.cut_edges[:, 0], rt.cut_edges[:, 1], len(vt)), kt).all()
    assert rt.quality.flips == 0 and rt.max_abs_u < 1.0


def test_bad_input_is_refused_before_anything_is_computed():
    v, polys, _ = quad_grid(3)
    a = polymesh(v, polys)
    a["positions"] = a["positions"].copy()
    a["positions"][5, 0] = np.nan
    with pytest.raises(MeshError, match="NaN"):
        unwrap_mesh(**a)
    # a fin: three quads on one edge
    v2 = np.array([[0, 0, 0], [0, 1, 0], [1, 0, 0], [1, 1, 0], [-1, 0, 0], [-1, 1, 0], [0, 0, 1], [0, 1, 1]], float)
    fin = polymesh(v2, [[0, 2, 3, 1], [1, 5, 4, 0], [0, 1, 7, 6]])
    with pytest.raises(MeshError, match="non-manifold"):
        unwrap_mesh(**fin)
    flat = polymesh(np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0]], float), [[0, 1, 2], [0, 3, 1]][::-1])
    with pytest.raises(MeshError, match="zero area"):
        unwrap_mesh(**flat)
    a = polymesh(v, polys)
    a["selected_polygons"][:] = False
    with pytest.raises(MeshError, match="no faces"):
        unwrap_mesh(**a)


# --- pins -------------------------------------------------------------------------------------


def test_pins_align_the_island_by_a_similarity():
    v, polys, idx = quad_grid(6)
    a = polymesh(v, polys)
    free = unwrap_mesh(**a, arrange=False)
    loops = a["loop_vertices"]
    l0 = np.flatnonzero(loops == idx[0, 0])[0]
    l1 = np.flatnonzero(loops == idx[6, 6])[0]
    pinned = np.zeros(len(loops), bool)
    pinned[[l0, l1]] = True
    uv_in = np.zeros((len(loops), 2))
    uv_in[l0], uv_in[l1] = [0.2, 0.3], [0.9, 0.1]
    r = unwrap_mesh(**a, uv_in=uv_in, pinned=pinned)
    assert np.allclose(r.uv[l0], [0.2, 0.3]) and np.allclose(r.uv[l1], [0.9, 0.1])
    # every other loop follows by the same similarity: the shape (qc) is the free unwrap's
    assert r.quality.mean_qc == pytest.approx(free.quality.mean_qc, rel=1e-6)
    assert r.islands[0].pins == 2
    # three consistent pins: least squares with (almost) zero residual
    l2 = np.flatnonzero(loops == idx[6, 0])[0]
    zf = free.uv[:, 0] + 1j * free.uv[:, 1]
    a_, b_ = 0.5 * np.exp(0.7j), 0.1 + 0.2j
    target = a_ * zf + b_
    pinned[l2] = True
    for l in (l0, l1, l2):
        uv_in[l] = [target[l].real, target[l].imag]
    r3 = unwrap_mesh(**a, uv_in=uv_in, pinned=pinned)
    assert r3.islands[0].pin_residual < 1e-9
    assert np.allclose(r3.uv[:, 0] + 1j * r3.uv[:, 1], target, atol=1e-9)
    assert "3 pins" in " ".join(r3.details())


def test_align_to_pins_cases():
    z = np.array([0.0, 1.0, 1j])
    w = 2j * z + (1 + 1j)
    a, b, res = align_to_pins(z, w, 1.0)
    assert a == pytest.approx(2j) and b == pytest.approx(1 + 1j) and res < 1e-14
    a, b, res = align_to_pins(z[:1], w[:1], 3.0)  # one pin: translation at the given scale
    assert a == 3.0 and a * z[0] + b == pytest.approx(w[0])
    noisy = w + np.array([0.01, -0.01, 0.0])
    assert 1e-4 < align_to_pins(z, noisy, 1.0)[2] < 0.01


# --- quality measures -------------------------------------------------------------------------


def test_quality_of_known_maps():
    p = np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0]]], float)
    stretch = np.array([[[0, 0], [2, 0], [0, 1]]], float)  # σ = (2, 1)
    d = triangle_distortion(p, stretch)
    assert d.qc[0] == pytest.approx(2.0) and d.log_area[0] == pytest.approx(np.log(2)) and d.area_uv[0] > 0
    rot = np.array([[[0, 0], [0, 1], [-1, 0]]], float) * 3  # a similarity: qc 1
    assert triangle_distortion(p, rot).qc[0] == pytest.approx(1.0, abs=1e-14)
    # island majority decides what a flip is; zero area is degenerate
    p4 = np.repeat(p, 4, axis=0)
    uv = np.repeat(rot, 4, axis=0)
    uv[1] = uv[1][[0, 2, 1]]  # reversed
    uv[2] = [[0, 0], [1, 1], [2, 2]]  # collinear
    q = uv_quality(p4, uv)
    assert q.flips == 1 and q.degenerate == 1 and q.n_triangles == 4
    q2 = uv_quality(p4, uv, island=np.array([0, 1, 2, 3]))
    assert q2.flips == 0  # alone in its island, a reversed triangle is the majority
    # area distortion removes each island's mean: a uniform scale does not count
    v, f = icosphere(1)
    flat = np.stack([v[:, 0], v[:, 1]], -1)[f]
    assert uv_quality(v[f], 5 * flat).area_std == pytest.approx(uv_quality(v[f], flat).area_std, rel=1e-6)


def test_options_flow_through_unwrap_mesh():
    v, polys, _ = quad_grid(10)
    a = polymesh(v, polys)
    r = unwrap_mesh(**a, options=ChartOptions(boundary="RECTANGLE"))
    assert r.quality.flips == 0 and len(r.islands) == 1
    uv = r.uv
    # the four grid corners are the rectangle's corners: the UV bounding box touches them
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    corners = [0, 10, 110, 120]
    cl = np.array([np.flatnonzero(a["loop_vertices"] == c)[0] for c in corners])
    on_box = (np.abs(uv[cl] - lo) < 1e-6) | (np.abs(uv[cl] - hi) < 1e-6)
    assert on_box.all()
    with pytest.raises(ValueError):
        unwrap_mesh(**a, options=ChartOptions(boundary="SQUARE"))


def test_polygon_distortion_for_the_attributes():
    # flat quads: σ1/σ2 = 1 and centred log area 0 to float32 precision
    v, polys, _ = quad_grid(6, 0.0)
    res = unwrap_mesh(**polymesh(v, polys), distortion=True)
    assert res.polygon_qc.shape == (36,) and np.abs(res.polygon_qc - 1).max() < 1e-5
    assert np.abs(res.polygon_log_area).max() < 1e-5
    assert unwrap_mesh(**polymesh(v, polys)).polygon_qc is None  # only when asked
    # a bumpy quad grid, 40 of 64 quads selected: each quad is the 3D-area-weighted mean of its
    # two triangles, computed here from triangle_distortion; the log area is centred on the island
    v, polys, _ = quad_grid(8, 0.4)
    arrays = polymesh(v, polys)
    arrays["selected_polygons"] = np.arange(64) < 40
    res = unwrap_mesh(**arrays, distortion=True)
    tl, tp_ = arrays["triangle_loops"], arrays["triangle_polygons"]
    sel = arrays["selected_polygons"][tp_]
    d = triangle_distortion(v[arrays["loop_vertices"][tl[sel]]], res.uv[tl[sel]].astype(np.float32))
    w = d.area3d
    dev = d.log_area - np.sum(w * d.log_area) / w.sum()
    wp = np.bincount(tp_[sel], w, 64)[:40]
    assert np.allclose(res.polygon_qc[:40], np.bincount(tp_[sel], w * d.qc, 64)[:40] / wp, rtol=1e-12)
    assert np.allclose(res.polygon_log_area[:40], np.bincount(tp_[sel], w * dev, 64)[:40] / wp, atol=1e-12)
    assert np.isnan(res.polygon_qc[40:]).all() and np.isnan(res.polygon_log_area[40:]).all()
    assert res.polygon_qc[:40].max() > 1.01 and np.ptp(res.polygon_log_area[:40]) > 0.1  # not trivially flat
    # the pooled numbers are the report's: area-weighted mean of the per-triangle qc
    assert np.sum(w * d.qc) / w.sum() == pytest.approx(res.quality.mean_qc, rel=1e-12)
