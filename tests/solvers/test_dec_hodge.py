"""Hodge stars: hand computations, signed circumcentric duals, BCC positivity, barycentric fallback."""

import numpy as np
import pytest
import trimesh
from scipy.spatial import Delaunay

from solvers.dec import (
    SimplicialComplex,
    bcc_tets,
    circumcenters,
    signed_tet_volumes,
    torus_surface,
    vertex_areas,
)
from solvers.geometry import cotan_weights, mixed_voronoi_areas


def test_single_triangle_by_hand():
    # (0,0) (1,0) (1/2,1): base angles have cot 1/2, apex cot 3/4
    cx = SimplicialComplex.from_faces([[0, 1, 2]], np.array([[0, 0], [1, 0], [0.5, 1.0]]))
    st = cx.hodge()
    assert cx.edges.tolist() == [[0, 1], [0, 2], [1, 2]]
    assert np.allclose(st.star(1), [0.375, 0.25, 0.25], rtol=1e-14)
    # circumcentric vertex areas (|e|² cot / 8 summed): 11/64, 11/64, 10/64; total = area 1/2
    assert np.allclose(st.star(0), [11 / 64, 11 / 64, 10 / 64], rtol=1e-14)
    assert np.allclose(st.star(2), [2.0])
    # dual edge lengths: ⋆1 · |e|; circumcentre (1/2, 3/8) to the edge midpoints
    cc = np.array([0.5, 0.375])
    mids = np.array([[0.5, 0], [0.25, 0.5], [0.75, 0.5]])
    assert np.allclose(st.dual_volumes[1], np.linalg.norm(mids - cc, axis=1), rtol=1e-14)


def test_obtuse_and_non_delaunay_give_negative_duals():
    # two triangles over edge (0, 1) whose opposite angles sum to more than π
    X = np.array([[0, 0], [2, 0], [1, 0.3], [1, -0.4]])
    cx = SimplicialComplex.from_faces([[0, 1, 2], [1, 0, 3]], X)
    st = cx.hodge()
    e01 = 0
    cot = lambda a, b: (a @ b) / abs(a[0] * b[1] - a[1] * b[0])
    expected = 0.5 * (cot(X[0] - X[2], X[1] - X[2]) + cot(X[0] - X[3], X[1] - X[3]))
    assert st.star(1)[e01] == pytest.approx(expected, rel=1e-13) and expected < 0
    assert st.nonpositive_counts[1] == 1
    assert st.nonpositive_counts[0] >= 1  # obtuse corners: the circumcentre leaves the triangle
    assert st.min_dual_volume < 0
    # the barycentric fallback is positive
    assert cx.hodge("barycentric").nonpositive_counts == [0, 0, 0]


def test_surface_stars_match_geometry_module_and_sum_to_area():
    rng = np.random.default_rng(0)
    s = trimesh.creation.icosphere(3)
    v = s.vertices + 0.02 * rng.standard_normal(s.vertices.shape)
    cx = SimplicialComplex.from_faces(s.faces, v)
    st = cx.hodge()
    edges, w = cotan_weights(v, s.faces)
    assert np.array_equal(edges, cx.edges)
    assert np.allclose(st.star(1), w, rtol=1e-12, atol=1e-15)
    area = trimesh.Trimesh(v, s.faces, process=False).area
    assert st.dual_volumes[0].sum() == pytest.approx(area, rel=1e-12)  # signed Voronoi areas tile
    assert (st.primal_volumes[1] * st.dual_volumes[1]).sum() / 2 == pytest.approx(area, rel=1e-12)
    assert np.allclose(vertex_areas(cx, "mixed"), mixed_voronoi_areas(v, s.faces))
    assert vertex_areas(cx, "barycentric").sum() == pytest.approx(area, rel=1e-12)


@pytest.mark.parametrize("which", ["bcc", "delaunay"])
def test_tet_diamond_identities(which):
    # Σ_σ |σ| |⋆σ| k!(n−k)!/n! = |M| for every k, signed volumes included
    rng = np.random.default_rng(1)
    if which == "bcc":
        V, T = bcc_tets((4, 3, 3), spacing=0.7)
    else:
        V = rng.random((150, 3))
        T = Delaunay(V).simplices
    cx = SimplicialComplex.from_tets(V, T)
    st = cx.hodge()
    vol = np.abs(signed_tet_volumes(V, cx.oriented_top)).sum()
    for k, factor in enumerate([1.0, 1 / 3, 1 / 3, 1.0]):
        total = (st.primal_volumes[k] * st.dual_volumes[k]).sum() * factor
        assert total == pytest.approx(vol, rel=1e-11)


def test_bcc_is_well_centred_with_hand_values():
    h = 0.5
    V, T = bcc_tets((4, 4, 4), spacing=h, origin=(1.0, -2.0, 0.5))
    assert len(T) == 12 * 16 * 3
    assert np.all(signed_tet_volumes(V, T) > 0)
    # circumcentre = centroid for every tet
    assert np.abs(circumcenters(V[T]) - V[T].mean(axis=1)).max() < 1e-12
    cx = SimplicialComplex.from_tets(V, T)
    st = cx.hodge()
    assert st.nonpositive_counts == [0, 0, 0, 0]  # boundary-truncated cells included
    assert st.min_dual_volume > 0
    # interior Voronoi cells are truncated octahedra of volume h³/2 with
    # square faces (area h²/8, axis neighbours at distance h) and hexagons
    # (area 3√3 h²/16, diagonal neighbours at distance √3 h/2)
    interior_v = ~cx.is_boundary(0)
    assert np.allclose(st.dual_volumes[0][interior_v], h**3 / 2, rtol=1e-12)
    e_in = ~cx.is_boundary(1)
    l = cx.edge_lengths[e_in]
    a = st.dual_volumes[1][e_in]
    axis = np.isclose(l, h)
    assert np.allclose(a[axis], h**2 / 8, rtol=1e-12)
    assert np.allclose(a[~axis], 3 * np.sqrt(3) * h**2 / 16, rtol=1e-12)
    assert np.allclose(st.star(1)[e_in][axis], h / 8) and np.allclose(st.star(1)[e_in][~axis], 3 * h / 8)


def test_delaunay_and_freudenthal_are_not_well_centred():
    rng = np.random.default_rng(2)
    g = np.stack(np.meshgrid(*[np.arange(5.0)] * 3, indexing="ij"), -1).reshape(-1, 3)
    P = g + 0.15 * rng.standard_normal(g.shape)
    cx = SimplicialComplex.from_tets(P, Delaunay(P).simplices)
    counts = cx.hodge().nonpositive_counts
    assert counts[2] > 0 and counts[1] > 0  # slivers: circumcentres outside their tets
    assert cx.hodge("barycentric").nonpositive_counts == [0, 0, 0, 0]
    # Freudenthal: the 6 tets of a cube around its main diagonal share their circumcentre
    X = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], float)
    idx = {tuple(p): n for n, p in enumerate(X.astype(int))}
    paths = [(0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0)]
    T = []
    for p in paths:
        c = np.zeros(3, int)
        tet = [idx[tuple(c)]]
        for axis in p:
            c[axis] += 1
            tet.append(idx[tuple(c)])
        T.append(tet)
    fr = SimplicialComplex.from_tets(X, T)
    cc = circumcenters(X[np.array(T)])
    assert np.allclose(cc, 0.5)
    st = fr.hodge()
    assert st.nonpositive_counts[2] > 0  # interior triangles: zero dual edge length
    assert np.abs(st.dual_volumes[2]).min() < 1e-12


def test_barycentric_tet_duals():
    V, T = bcc_tets((3, 3, 3))
    cx = SimplicialComplex.from_tets(V, T)
    b = cx.hodge("barycentric")
    assert b.dual_volumes[0].sum() == pytest.approx(np.abs(signed_tet_volumes(V, T)).sum(), rel=1e-12)
    assert b.nonpositive_counts == [0, 0, 0, 0]
    # a barycentric dual edge through one tet is |b_t − b_f|
    t0 = cx.tets[0]
    f0 = cx.face_index(3)[0, 3]
    bf = V[cx.triangles[f0]].mean(axis=0)
    assert b.dual_volumes[2][cx.is_boundary(2)].min() > 0
    assert np.linalg.norm(V[t0].mean(axis=0) - bf) <= b.dual_volumes[2][f0] + 1e-15


def test_torus_surface_is_well_centred_and_inverse_guards():
    v, f = torus_surface()
    cx = SimplicialComplex.from_faces(f, v)
    st = cx.hodge()
    assert st.nonpositive_counts == [0, 0, 0]
    assert np.allclose(st.inverse(1) * st.star(1), 1.0)
    cx2 = SimplicialComplex.from_faces([[0, 1, 2], [0, 2, 3]], np.array([[0, 0], [1, 0], [1, 1], [0, 1.0]]))
    with pytest.raises(ValueError, match="not invertible"):
        cx2.hodge().inverse(1)  # the square's diagonal has ⋆1 = 0
