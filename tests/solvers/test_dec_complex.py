"""Oriented complexes: ∂ and d, d∘d = 0, χ and Betti numbers, Stokes, manifold checks, orientation."""

import numpy as np
import pytest
import scipy.sparse as sp
import trimesh
from scipy.spatial import Delaunay

from solvers.dec import (
    NonManifoldError,
    SimplicialComplex,
    bcc_tets,
    betti_numbers_gf2,
    gf2_rank,
    periodic_triangle_grid,
    torus_surface,
)


def compact(faces, vertices):
    used, inv = np.unique(faces, return_inverse=True)
    return inv.reshape(faces.shape), vertices[used]


def sphere_with_holes(n_holes, subdiv=3):
    s = trimesh.creation.icosphere(subdiv)
    v, f = s.vertices, s.faces
    dirs = np.array([[0, 0, 1], [0, 0, -1], [1, 0, 0], [-1, 0, 0]])[:n_holes]
    drop = np.zeros(len(f), dtype=bool)
    for d in dirs:
        drop |= ((v[f] @ d) > 0.92).any(axis=1)
    return compact(f[~drop], v)


def solid_torus():
    mask = np.ones((6, 6, 2), dtype=bool)
    mask[2:4, 2:4, :] = False
    return bcc_tets((6, 6, 2), mask=mask)


def ball_with_void():
    mask = np.ones((5, 5, 5), dtype=bool)
    mask[2, 2, 2] = False
    return bcc_tets((5, 5, 5), mask=mask)


def two_tunnels():
    mask = np.ones((9, 5, 2), dtype=bool)
    mask[2:4, 2:3, :] = False
    mask[5:7, 2:3, :] = False
    return bcc_tets((9, 5, 2), mask=mask)


# ---------------------------------------------------------------- ∂ and d


def test_single_triangle_and_tet_boundaries_follow_ch8_signs():
    tri = SimplicialComplex.from_faces([[0, 1, 2]], np.eye(3))
    # faces of +(0,1,2): +(0,1) -(0,2) +(1,2); edges sorted (0,1),(0,2),(1,2)
    assert tri.boundary(2).toarray().ravel().tolist() == [1, -1, 1]
    assert tri.boundary(1).toarray().tolist() == [[-1, -1, 0], [1, 0, -1], [0, 1, 1]]
    flipped = SimplicialComplex.from_faces([[0, 2, 1]], np.eye(3))
    assert flipped.boundary(2).toarray().ravel().tolist() == [-1, 1, -1]

    X = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    tet = SimplicialComplex.from_tets(X, [[0, 1, 2, 3]])
    # faces of +(t0..t3): -(0,1,2) +(0,1,3) -(0,2,3) +(1,2,3)
    assert tet.boundary(3).toarray().ravel().tolist() == [-1, 1, -1, 1]
    assert tet.boundary(3).dtype == np.int32
    inverted = SimplicialComplex.from_tets(X, [[0, 2, 1, 3]])  # negative volume input
    assert inverted.orientation.tolist() == [1]  # sorted tuple is the positive one
    assert inverted.boundary(3).toarray().ravel().tolist() == [-1, 1, -1, 1]
    X2 = X.copy()
    X2[3, 2] = -1.0  # now (0,1,2,3) has negative volume
    neg = SimplicialComplex.from_tets(X2, [[0, 1, 2, 3]])
    assert neg.orientation.tolist() == [-1]
    assert neg.boundary(3).toarray().ravel().tolist() == [1, -1, 1, -1]
    assert (neg.d(2).toarray() == neg.boundary(3).T.toarray()).all()


@pytest.mark.parametrize("maker", ["icosphere", "torus", "bcc", "delaunay", "periodic"])
def test_dd_is_exactly_zero(maker):
    rng = np.random.default_rng(0)
    if maker == "icosphere":
        s = trimesh.creation.icosphere(3)
        cx = SimplicialComplex.from_faces(s.faces, s.vertices)
    elif maker == "torus":
        cx = SimplicialComplex.from_faces(*torus_surface()[::-1])
    elif maker == "bcc":
        cx = SimplicialComplex.from_tets(*bcc_tets((4, 3, 3)))
    elif maker == "delaunay":
        P = rng.random((300, 3))
        cx = SimplicialComplex.from_tets(P, Delaunay(P).simplices)
    else:
        cx = SimplicialComplex.from_periodic(*periodic_triangle_grid(6, 8))
    for k in range(cx.dim - 1):
        prod = (cx.d(k + 1) @ cx.d(k)).tocoo()
        assert prod.dtype.kind == "i"
        assert prod.nnz == 0 or np.abs(prod.data).max() == 0
    # boundary matrices: ±1 entries, k+1 per column
    for k in range(1, cx.dim + 1):
        b = cx.boundary(k)
        assert set(np.unique(b.data).tolist()) <= {-1, 1}
        assert (np.diff(b.tocsc().indptr) == k + 1).all()


# ---------------------------------------------------------------- topology


def _named_complex(name):
    """The complexes of the topology tests, by name."""
    if name == "icosphere":
        s = trimesh.creation.icosphere(2)
        cx = SimplicialComplex.from_faces(s.faces, s.vertices)
    elif name == "surface torus":
        v, f = torus_surface()
        cx = SimplicialComplex.from_faces(f, v)
    elif name == "periodic torus":
        cx = SimplicialComplex.from_periodic(*periodic_triangle_grid(6, 6))
    elif name == "sphere with two holes":
        f, v = sphere_with_holes(2)
        cx = SimplicialComplex.from_faces(f, v)
    elif name == "sphere with three holes":
        f, v = sphere_with_holes(3)
        cx = SimplicialComplex.from_faces(f, v)
    elif name == "disk":
        f, v = sphere_with_holes(1)
        cx = SimplicialComplex.from_faces(f, v)
    elif name == "ball":
        cx = SimplicialComplex.from_tets(*bcc_tets((3, 3, 3)))
    elif name == "solid torus":
        cx = SimplicialComplex.from_tets(*solid_torus())
    elif name == "ball with void":
        cx = SimplicialComplex.from_tets(*ball_with_void())
    else:
        cx = SimplicialComplex.from_tets(*two_tunnels())
    return cx


@pytest.mark.parametrize(
    "name, expected",
    [
        ("icosphere", [1, 0, 1]),
        ("surface torus", [1, 2, 1]),
        ("periodic torus", [1, 2, 1]),
        ("sphere with two holes", [1, 1, 0]),
        ("sphere with three holes", [1, 2, 0]),
        ("disk", [1, 0, 0]),
        ("ball", [1, 0, 0, 0]),
        ("solid torus", [1, 1, 0, 0]),
        ("ball with void", [1, 0, 1, 0]),
        ("two tunnels", [1, 2, 0, 0]),
    ],
)
def test_betti_numbers_combinatorial_and_gf2(name, expected):
    cx = _named_complex(name)
    assert cx.betti_numbers == expected
    assert betti_numbers_gf2(cx) == expected
    c = cx.counts
    assert cx.euler_characteristic == sum((-1) ** k * c[k] for k in range(len(c)))
    assert cx.euler_characteristic == sum((-1) ** k * b for k, b in enumerate(expected))


@pytest.mark.parametrize(
    "name, boundaries, genus",
    [
        ("icosphere", 0, 0),
        ("surface torus", 0, 1),
        ("periodic torus", 0, 1),
        ("sphere with two holes", 2, 0),
        ("sphere with three holes", 3, 0),
        ("disk", 1, 0),
        ("ball", 1, None),
        ("solid torus", 1, None),
        ("ball with void", 2, None),
        ("two tunnels", 1, None),
    ],
)
def test_boundary_components_and_genus(name, boundaries, genus):
    """Boundary loops of a surface (closed boundary surfaces of a tet mesh) and a surface's genus from
    χ = 2 − 2g − b per component; genus is for surfaces only."""
    cx = _named_complex(name)
    assert cx.boundary_components == boundaries
    if genus is None:
        with pytest.raises(AttributeError, match="surfaces only"):
            cx.genus
    else:
        assert cx.genus == genus
        assert cx.euler_characteristic == 2 * cx.n_components - 2 * genus - boundaries


def test_boundary_of_tet_meshes_is_a_closed_outward_surface():
    for (V, T), chi_expected, betti_b in [
        (solid_torus(), 0, [1, 2, 1]),
        (ball_with_void(), 2, [2, 0, 2]),
        (two_tunnels(), -1, [1, 4, 1]),
    ]:
        cx = SimplicialComplex.from_tets(V, T)
        bc, vmap, maps = cx.boundary_complex()
        assert cx.euler_characteristic == chi_expected
        assert bc.euler_characteristic == 2 * cx.euler_characteristic  # χ(∂M) = 2χ(M)
        assert bc.betti_numbers == betti_b
        # outward winding: the divergence theorem gives the enclosed volume
        p = bc.vertices[bc.faces]
        vol_surface = np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6.0
        vol_tets = np.abs(np.linalg.det(V[T[:, 1:]] - V[T[:, :1]])).sum() / 6.0
        assert vol_surface == pytest.approx(vol_tets, rel=1e-12)
        assert np.array_equal(np.sort(vmap[bc.edges], axis=1), cx.edges[maps[1]])
        assert np.array_equal(np.sort(vmap[bc.faces], axis=1), cx.triangles[maps[2]])


def test_gf2_rank_small_cases():
    assert gf2_rank(np.array([[1, 1, 0], [0, 1, 1], [1, 0, 1]])) == 2  # sum of rows = 0 mod 2
    assert gf2_rank(sp.csr_matrix(np.eye(5))) == 5
    assert gf2_rank(np.array([[2, 4], [6, 8]])) == 0


# ---------------------------------------------------------------- Stokes


def test_stokes_on_edges_and_closed_surfaces():
    rng = np.random.default_rng(1)
    v, f = torus_surface()
    cx = SimplicialComplex.from_faces(f, v)
    fv = rng.standard_normal(cx.n_vertices)
    df = cx.d(0) @ fv
    a, b = cx.edges[:, 0], cx.edges[:, 1]
    assert np.abs(df - (fv[b] - fv[a])).max() == 0.0  # ∫_e df = f(b) − f(a)
    omega = rng.standard_normal(cx.n_edges)
    # faces carry the mesh's own (consistent) orientation: Σ_f dω = ∫_∂M ω = 0
    assert abs((cx.d(1) @ omega).sum()) < 1e-11
    omega_int = rng.integers(-5, 6, cx.n_edges)
    assert (cx.d(1) @ omega_int).sum() == 0


def test_stokes_on_tet_meshes():
    rng = np.random.default_rng(2)
    cx = SimplicialComplex.from_tets(*solid_torus())
    bt = cx.boundary_simplices(2)
    rho = cx.boundary_orientation
    U = rng.standard_normal(cx.n_triangles)
    # divergence theorem: Σ_t (d2 U)_t = Σ_∂ ρ_f U_f
    assert (cx.d(2) @ U).sum() == pytest.approx((rho * U[bt]).sum(), abs=1e-11)
    # the boundary surface is closed: Σ over its faces (outward) of d1 ω = 0
    omega = rng.standard_normal(cx.n_edges)
    assert abs((rho * (cx.d(1) @ omega)[bt]).sum()) < 1e-11


def test_surface_dual_derivative_boundary_terms_close_dual_cells():
    # boundary loops: d̃ of the loop complex, landing on its vertices, is −∂1 with edges in the
    # induced orientation; [[D1], [0, d̃_∂]] composed with D0 vanishes
    f, v = sphere_with_holes(2)
    cx = SimplicialComplex.from_faces(f, v)
    be, bv = cx.boundary_simplices(1), cx.boundary_simplices(0)
    rho = cx.boundary_orientation
    d_loop = -(cx.boundary(1)[bv][:, be] @ sp.diags(rho.astype(float)))
    D1, D0 = cx.dual_d_with_boundary(1), cx.dual_d_with_boundary(0)
    full = sp.bmat([[D1], [sp.hstack([sp.csr_matrix((len(bv), cx.n_triangles)), d_loop])]])
    assert abs(D0 @ full).max() == 0
    # a constant dual 0-form (circumcentres and boundary edge midpoints) has zero d̃
    const = np.ones(cx.n_triangles + len(be))
    assert np.abs(D1 @ const).max() == 0


def test_dual_derivatives_and_boundary_terms():
    for cx in (SimplicialComplex.from_tets(*solid_torus()),
               SimplicialComplex.from_faces(*sphere_with_holes(2))):
        n = cx.dim
        for k in range(n):
            expected = (-1) ** (k + 1) * cx.boundary(k + 1).toarray()
            assert np.array_equal(cx.dual_d(k).toarray(), expected)
        for k in range(1, n):
            assert abs(cx.dual_d(k - 1) @ cx.dual_d(k)).max() == 0
        # with boundary terms: [[D_k], [0, d̃_∂]] composed with D_{k-1} vanishes (d̃ d̃ = 0)
        if n == 3:
            bc, vmap, maps = cx.boundary_complex()
            for k in (1, 2):
                Dk = cx.dual_d_with_boundary(k)
                Dk1 = cx.dual_d_with_boundary(k - 1)
                nb_k = len(cx.boundary_simplices(k))
                assert Dk.shape == (cx.counts[k], cx.counts[k + 1] + nb_k)
                # boundary complex's own dual derivative landing on its (k-1)-simplices
                db = bc.dual_d(k - 1)  # rows: bc (k-1)-simplices, cols: bc k-simplices
                # reorder bc simplices to the parent's boundary_simplices order
                pr = np.argsort(maps[k - 1])
                pc = np.argsort(maps[k])
                assert np.array_equal(np.sort(maps[k - 1]), cx.boundary_simplices(k - 1))
                assert np.array_equal(np.sort(maps[k]), cx.boundary_simplices(k))
                db = db[pr][:, pc]  # columns: the boundary's dual cells, oriented as the boundary complex
                nbk1 = len(cx.boundary_simplices(k - 1))
                full = sp.bmat([[Dk], [sp.hstack([sp.csr_matrix((nbk1, cx.counts[k + 1])), db])]])
                assert abs(Dk1 @ full).max() == 0


# ---------------------------------------------------------------- manifold checks


def test_manifold_errors_name_the_offending_simplices():
    X = np.random.default_rng(0).random((8, 3))
    with pytest.raises(NonManifoldError) as e:  # fin: edge (0, 1) in three faces
        SimplicialComplex.from_faces([[0, 1, 2], [1, 0, 3], [0, 1, 4]], X)
    assert e.value.kind.startswith("edge in more than two faces")
    assert e.value.simplices.tolist() == [[0, 1]]
    with pytest.raises(NonManifoldError) as e:  # inconsistent winding across edge (0, 1)
        SimplicialComplex.from_faces([[0, 1, 2], [0, 1, 3]], X)
    assert "winding" in e.value.kind and e.value.simplices.tolist() == [[0, 1]]
    with pytest.raises(NonManifoldError) as e:  # bowtie: two fans at vertex 0
        SimplicialComplex.from_faces([[0, 1, 2], [0, 3, 4]], X)
    assert "pinched" in e.value.kind and e.value.simplices.ravel().tolist() == [0]
    with pytest.raises(NonManifoldError):
        SimplicialComplex.from_faces([[0, 1, 2], [2, 1, 0]], X)  # duplicate triangle
    with pytest.raises(NonManifoldError):
        SimplicialComplex.from_faces([[0, 1, 1]], X)  # repeated vertex

    P = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, -1], [1, 1, 1], [0.3, 0.3, 2],
                  [-1, -1, 0.2]], float)
    with pytest.raises(NonManifoldError) as e:  # triangle (0,1,2) in three tets
        SimplicialComplex.from_tets(P, [[0, 1, 2, 3], [0, 1, 2, 4], [0, 1, 2, 6]])
    assert e.value.simplices.tolist() == [[0, 1, 2]]
    with pytest.raises(NonManifoldError) as e:  # two tets sharing only edge (0, 1): two rings
        SimplicialComplex.from_tets(P, [[0, 1, 2, 3], [0, 1, 4, 7]])
    assert "ring" in e.value.kind and e.value.simplices.tolist() == [[0, 1]]
    P = np.vstack([P, [-1.0, 0.5, -0.5]])
    with pytest.raises(NonManifoldError) as e:  # two tets sharing only vertex 0
        SimplicialComplex.from_tets(P, [[0, 1, 2, 3], [0, 4, 7, 8]])
    assert e.value.simplices.ravel().tolist() == [0]
    with pytest.raises(NonManifoldError) as e:  # overlapping tets on the same side of (0,1,2)
        SimplicialComplex.from_tets(P, [[0, 1, 2, 3], [0, 1, 2, 6]])
    assert "same side" in e.value.kind


def test_zero_volume_tets_are_removed_with_a_count_or_rejected():
    V, T = bcc_tets((3, 3, 2))
    base = SimplicialComplex.from_tets(V, T)
    # glue a flat tet on a boundary triangle (its 4th vertex is the triangle's centroid)
    bt = base.triangles[base.boundary_simplices(2)[0]]
    V2 = np.vstack([V, V[bt].mean(axis=0)])
    T2 = np.vstack([T, np.r_[bt, len(V)]])
    cx = SimplicialComplex.from_tets(V2, T2)
    assert cx.n_degenerate_removed == 1
    assert cx.counts[3] == len(T) and np.array_equal(cx.kept, np.arange(len(T)))
    assert cx.isolated_vertex_count == 1  # the flat tet's extra vertex keeps its index
    with pytest.raises(ValueError, match="1 zero-volume tets"):
        SimplicialComplex.from_tets(V2, T2, degenerate="raise")
    # Qhull on a regular grid: cospherical points give flat tets, some inside the hull;
    # they are counted, and removing interior ones leaves a non-manifold set that is named
    g = np.stack(np.meshgrid(*[np.arange(3.0)] * 3, indexing="ij"), -1).reshape(-1, 3)
    Tq = Delaunay(g).simplices
    with pytest.raises(ValueError, match="zero-volume tets"):
        SimplicialComplex.from_tets(g, Tq, degenerate="raise")
    with pytest.raises(NonManifoldError):
        SimplicialComplex.from_tets(g, Tq)


# ---------------------------------------------------------------- orientation invariance


def test_vertex_relabelling_changes_signs_not_metric():
    rng = np.random.default_rng(3)
    v, f = torus_surface(16, 8)
    a = SimplicialComplex.from_faces(f, v)
    perm = rng.permutation(len(v))  # new index of old vertex i is perm[i]
    v2 = np.empty_like(v)
    v2[perm] = v
    b = SimplicialComplex.from_faces(perm[f], v2)
    # match edges of a to edges of b through the relabelling
    eb = np.sort(perm[a.edges], axis=1)
    key_b = b.edges[:, 0] * len(v) + b.edges[:, 1]
    idx = np.searchsorted(key_b, eb[:, 0] * len(v) + eb[:, 1])
    flip = np.where(perm[a.edges[:, 0]] < perm[a.edges[:, 1]], 1, -1)
    sa, sb = a.hodge(), b.hodge()
    assert np.allclose(sa.star(1), sb.star(1)[idx], rtol=1e-13)
    assert np.allclose(sa.star(0), sb.star(0)[perm], rtol=1e-13)
    assert np.allclose(sa.star(2), sb.star(2), rtol=1e-13)
    assert (flip == -1).any()
    # d0 entries flip with the edge orientation
    fv = rng.standard_normal(len(v))
    fb = np.empty_like(fv)
    fb[perm] = fv
    assert np.allclose(a.d(0) @ fv, flip * (b.d(0) @ fb)[idx])
    # reversing every face's winding negates ∂2 and keeps the metric
    r = SimplicialComplex.from_faces(f[:, ::-1], v)
    assert np.array_equal(r.boundary(2).toarray(), -a.boundary(2).toarray())
    for k in range(3):
        assert np.allclose(r.hodge().star(k), sa.star(k))


def test_tet_vertex_order_does_not_matter():
    rng = np.random.default_rng(4)
    V, T = bcc_tets((3, 2, 2))
    a = SimplicialComplex.from_tets(V, T)
    T2 = np.array([rng.permutation(t) for t in T])
    b = SimplicialComplex.from_tets(V, T2)
    for k in range(1, 4):
        assert np.array_equal(a.boundary(k).toarray(), b.boundary(k).toarray())
    for k in range(4):
        assert np.array_equal(a.hodge().star(k), b.hodge().star(k))


def test_intrinsic_input_matches_embedded():
    rng = np.random.default_rng(5)
    s = trimesh.creation.icosphere(2)
    v = s.vertices + 0.03 * rng.standard_normal(s.vertices.shape)
    a = SimplicialComplex.from_faces(s.faces, v)
    b = SimplicialComplex.from_edge_lengths(s.faces, a.face_lengths)
    c = SimplicialComplex.from_edge_lengths(s.faces, a.edge_lengths)
    assert b.is_intrinsic and b.vertices is None
    for k in range(3):
        assert np.allclose(b.hodge().star(k), a.hodge().star(k), rtol=1e-12, atol=1e-14)
        assert np.allclose(c.hodge().star(k), a.hodge().star(k), rtol=1e-12, atol=1e-14)
    from solvers.dec import vertex_areas

    assert np.allclose(vertex_areas(b, "mixed"), vertex_areas(a, "mixed"), rtol=1e-12)
    assert np.allclose(vertex_areas(b, "barycentric"), vertex_areas(a, "barycentric"), rtol=1e-12)
    bad = a.face_lengths.copy()
    bad[0] = [1.0, 1.0, 3.0]
    with pytest.raises(ValueError):
        SimplicialComplex.from_edge_lengths(s.faces, bad)


def test_periodic_flat_torus():
    pos, faces, offsets, period = periodic_triangle_grid(8, 6, size=(2.0, 1.5))
    cx = SimplicialComplex.from_periodic(pos, faces, offsets, period)
    assert cx.betti_numbers == [1, 2, 1] and cx.genus == 1
    st = cx.hodge()
    assert st.dual_volumes[0].sum() == pytest.approx(3.0, rel=1e-13)  # area Lx·Ly
    assert st.nonpositive_counts == [0, 0, 0]
    right = SimplicialComplex.from_periodic(*periodic_triangle_grid(6, 6, pattern="right"))
    assert right.hodge().nonpositive_counts[1] == 36  # one diagonal per cell: ⋆1 = 0 (to round-off)
    assert np.abs(right.hodge().star(1)).min() < 1e-15
    with pytest.raises(ValueError):
        right.hodge().inverse(1)
