"""Hodge decomposition and harmonic forms from homology generators (ch. 7 §4.4, §7; ch. 9 §4.5–4.6).

Surfaces (1-forms on edges)
---------------------------
``ω = d0 α + ⋆1⁻¹ d1ᵀ β + h`` with ``d1 h = 0`` and ``d0ᵀ ⋆1 h = 0``: exact,
coexact and harmonic parts, mutually orthogonal for ``⟨a, b⟩ = aᵀ ⋆1 b``
(ch. 7 Theorem 7.1). No boundary condition is imposed on α or β, so on a
surface with boundary the harmonic part is the absolute (tangential,
"Neumann") one, of dimension ``2g + b − 1`` (``2g`` when closed).

The harmonic basis comes from cohomology generators found by tree–cotree
(ch. 7 §4.4.4 computes the same classes by column reduction; the tree–cotree
version is linear time): a BFS spanning tree ``T*`` of the dual graph
(faces, joined across edges, plus one vertex "∞" joined to every face
through each boundary edge), then a spanning forest ``T`` of the primal
graph on the edges not in ``T*``. Each remaining edge ``ℓ`` gives

* a closed 1-cochain ``z_ℓ``: ±1 on the edges crossed by the dual loop
  ``ℓ + path in T*`` (``d1 z = 0`` exactly, integers);
* a primal homology loop ``c_ℓ = ℓ + path in T`` (``∂1 c = 0``), with
  ``z_ℓ(c_m) = ±δ_ℓm``: both sets are bases.

The harmonic representative of each class is ``h = z − d0 f`` with
``(d0ᵀ⋆1d0) f = d0ᵀ⋆1 z`` (ch. 7 eq. (13)); never small eigenvectors of a
1-form Laplacian (negative cotan weights make it indefinite).

Tet meshes (face fluxes, zero boundary flux)
--------------------------------------------
The harmonic flux fields of ch. 9 §4.5–4.6 (divergence-free, curl-free in
the interior, no flux through the boundary) represent the relative
cohomology ``H²(M, ∂M) ≅ H_1(M)``: one per tunnel (``b1``). Generators: a
BFS tree of the dual graph (tets joined across interior faces); each
non-tree face closes a dual loop, a relative 2-cocycle. The relations are
the dual faces of interior edges; a spanning forest of interior edges rooted
at the boundary removes the dependent ones, then a greedy collapse (a loop in
exactly one remaining relation is eliminated with it, level by level) leaves
the generators, with an exact GF(2) elimination for whatever a collapse
cannot remove. Each generator ``z`` is made harmonic by ``U = z + d1 Φ``,
``L_rel Φ = −(d1ᵀ ⋆2 z)`` on interior edges (ch. 9 App. B eq. (8) with the
gauge term on interior vertices).

All loops are over BFS levels or collapse rounds, each vectorised.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.sparse import csgraph

from .complex import SimplicialComplex

__all__ = [
    "spanning_forest",
    "cohomology_generators",
    "homology_generators",
    "harmonic_basis",
    "HodgeDecomposition",
    "hodge_decomposition",
    "flux_cohomology_generators",
    "harmonic_flux_basis",
    "harmonic_dimension",
]


# ----------------------------------------------------------------------------
# graphs: BFS spanning forests and tree paths
# ----------------------------------------------------------------------------


def spanning_forest(n_nodes: int, ends: np.ndarray, allowed=None, roots=None):
    """BFS spanning forest of a multigraph.

    Parameters
    ----------
    n_nodes : number of nodes.
    ends : ``(m, 2)`` int end nodes of each edge.
    allowed : optional bool ``(m,)``: edges that may be used.
    roots : optional node ids to root BFS trees at (one per component they
        are in); other components are rooted at their lowest node.

    Returns
    -------
    parent : ``(n,)`` parent node (−1 at roots).
    parent_edge : ``(n,)`` edge joining a node to its parent (−1 at roots).
    depth : ``(n,)`` BFS depth (0 at roots).
    """
    ends = np.asarray(ends, dtype=np.int64)
    m = len(ends)
    use = np.ones(m, dtype=bool) if allowed is None else np.asarray(allowed, dtype=bool)
    eid = np.flatnonzero(use & (ends[:, 0] != ends[:, 1]))
    lo = np.minimum(ends[eid, 0], ends[eid, 1])
    hi = np.maximum(ends[eid, 0], ends[eid, 1])
    key = lo * n_nodes + hi
    key, first = np.unique(key, return_index=True)  # drop parallel edges
    eid, lo, hi = eid[first], lo[first], hi[first]
    g = sp.coo_matrix((np.ones(len(eid)), (lo, hi)), shape=(n_nodes, n_nodes)).tocsr()
    n_comp, labels = csgraph.connected_components(g, directed=False)
    comp_root = np.full(n_comp, -1, dtype=np.int64)
    if roots is not None:
        roots = np.asarray(roots, dtype=np.int64)
        comp_root[labels[roots[::-1]]] = roots[::-1]  # first listed root wins
    _, first_node = np.unique(labels, return_index=True)
    comp_root = np.where(comp_root >= 0, comp_root, first_node)
    # one BFS from a virtual super-root joined to every component root
    s = n_nodes
    rows = np.concatenate([lo, hi, np.full(n_comp, s)])
    cols = np.concatenate([hi, lo, comp_root])
    big = sp.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n_nodes + 1, n_nodes + 1)).tocsr()
    _, pred = csgraph.breadth_first_order(big, s, directed=True, return_predecessors=True)
    parent = pred[:n_nodes].astype(np.int64)
    parent[parent == s] = -1
    parent[parent < 0] = -1
    child = np.flatnonzero(parent >= 0)
    q = np.minimum(child, parent[child]) * n_nodes + np.maximum(child, parent[child])
    parent_edge = np.full(n_nodes, -1, dtype=np.int64)
    parent_edge[child] = eid[np.searchsorted(key, q)]
    # depth by pointer jumping
    depth = _depth_by_jumping(parent)
    return parent, parent_edge, depth


def _depth_by_jumping(parent: np.ndarray) -> np.ndarray:
    n = len(parent)
    idx = np.arange(n)
    up = np.where(parent >= 0, parent, idx)  # roots point to themselves
    dist = (parent >= 0).astype(np.int64)    # distance to `up`
    while True:
        moving = up != up[up]
        if not moving.any():
            break
        dist = dist + np.where(moving, dist[up], 0)
        up = up[up]
    return dist


def _tree_solve(ends, vals, parent, parent_edge, depth, demand):
    """Edge values ``x`` on tree edges with ``B_T x = demand`` (leaves to root, one vectorised step per level).

    ``B[node, e] = vals[e, side]`` where ``ends[e, side] == node``. ``demand``
    ``(n_nodes, k)`` must sum to zero over each tree. Returns ``(m, k)``.
    """
    s = np.array(demand, dtype=float, copy=True)
    x = np.zeros((len(ends), s.shape[1]))
    nodes = np.flatnonzero(parent >= 0)
    order = nodes[np.argsort(-depth[nodes], kind="stable")]
    dd = depth[order]
    cuts = np.flatnonzero(np.r_[True, dd[1:] != dd[:-1], True])
    for a, b in zip(cuts[:-1], cuts[1:]):
        lvl = order[a:b]
        e = parent_edge[lvl]
        side = (ends[e, 1] == lvl).astype(np.int64)
        c_self = vals[e, side]
        c_par = vals[e, 1 - side]
        xe = s[lvl] / c_self[:, None]
        x[e] = xe
        np.add.at(s, parent[lvl], -c_par[:, None] * xe)
    return x


# ----------------------------------------------------------------------------
# surfaces: tree–cotree
# ----------------------------------------------------------------------------


@dataclass
class _TreeCotree:
    dual_ends: np.ndarray
    dual_vals: np.ndarray
    dual_tree: tuple
    primal_tree: tuple
    generators: np.ndarray  # edge ids ℓ


def _surface_tree_cotree(cx: SimplicialComplex) -> _TreeCotree:
    if cx.dim != 2:
        raise ValueError("tree–cotree on surfaces only; use flux_cohomology_generators for tets")
    key = ("tree_cotree",)
    if key in cx._hodge_cache:
        return cx._hodge_cache[key]
    nf, ne = cx.n_triangles, cx.n_edges
    b = cx.boundary(2).tocoo()  # (E, F): entry = d1[f, e]
    order = np.lexsort((b.col, b.row))
    er, fc, val = b.row[order], b.col[order], b.data[order].astype(float)
    cnt = np.bincount(er, minlength=ne)
    start = np.r_[0, np.cumsum(cnt)[:-1]]
    inf = nf  # the "∞" node exists only if there is a boundary
    has_b = bool((cnt == 1).any())
    ends = np.full((ne, 2), inf, dtype=np.int64)
    vals = np.zeros((ne, 2))
    ends[:, 0] = fc[start]
    vals[:, 0] = val[start]
    two = cnt == 2
    ends[two, 1] = fc[start[two] + 1]
    vals[two, 1] = val[start[two] + 1]
    one = cnt == 1
    vals[one, 1] = -vals[one, 0]
    nodes = nf + (1 if has_b else 0)
    dual_tree = spanning_forest(nodes, ends, roots=[inf] if has_b else None)
    in_dual = np.zeros(ne, dtype=bool)
    pe = dual_tree[1]
    in_dual[pe[pe >= 0]] = True
    primal_tree = spanning_forest(cx.n_vertices, cx.edges, allowed=~in_dual)
    in_primal = np.zeros(ne, dtype=bool)
    pp = primal_tree[1]
    in_primal[pp[pp >= 0]] = True
    gens = np.flatnonzero(~in_dual & ~in_primal)
    out = _TreeCotree(ends, vals, dual_tree, primal_tree, gens)
    cx._hodge_cache[key] = out
    return out


def cohomology_generators(cx: SimplicialComplex):
    """Closed 1-cochains spanning ``H¹`` of a surface, by tree–cotree.

    Returns ``(Z, loop_edges)``: ``Z`` ``(E, k)`` integer-valued float array,
    ``d1 Z = 0`` exactly, classes independent; ``loop_edges`` ``(k,)`` the
    generating edges ``ℓ`` (``Z[ℓ_i, i] = 1``). ``k = Σ (2g + b − 1)`` over
    components with boundary plus ``Σ 2g`` over closed ones.
    """
    tc = _surface_tree_cotree(cx)
    gens = tc.generators
    nodes = len(tc.dual_tree[0])
    demand = np.zeros((nodes, len(gens)))
    cols = np.arange(len(gens))
    np.add.at(demand, (tc.dual_ends[gens, 0], cols), -tc.dual_vals[gens, 0])
    np.add.at(demand, (tc.dual_ends[gens, 1], cols), -tc.dual_vals[gens, 1])
    z = _tree_solve(tc.dual_ends, tc.dual_vals, *tc.dual_tree, demand)
    z[gens, cols] += 1.0
    return np.rint(z), gens


def homology_generators(cx: SimplicialComplex):
    """Primal 1-cycles ``(E, k)`` (``∂1 C = 0``) dual to :func:`cohomology_generators`.

    Column ``i`` is the loop ``ℓ_i + path in T``; ``Zᵀ C`` is the identity.
    """
    tc = _surface_tree_cotree(cx)
    gens = tc.generators
    e = cx.edges
    vals = np.stack([-np.ones(len(e)), np.ones(len(e))], axis=1)  # ∂1 entries of (a, b)
    demand = np.zeros((cx.n_vertices, len(gens)))
    cols = np.arange(len(gens))
    demand[e[gens, 0], cols] += 1.0
    demand[e[gens, 1], cols] -= 1.0
    c = _tree_solve(e, vals, *tc.primal_tree, demand)
    c[gens, cols] += 1.0
    return np.rint(c)


def _pinned_solve(A, rhs, pin):
    """Solve ``A x = rhs`` with ``x[pin] = 0`` (rows/cols of ``pin`` removed), sparse LU."""
    A = sp.csc_matrix(A)
    n = A.shape[0]
    free = np.ones(n, dtype=bool)
    free[np.asarray(pin, dtype=np.int64)] = False
    idx = np.flatnonzero(free)
    rhs = np.asarray(rhs, dtype=float)
    x = np.zeros_like(rhs)
    if len(idx) == 0:
        return x
    lu = spla.splu(A[idx][:, idx].tocsc())
    x[idx] = lu.solve(rhs[idx])
    return x


def _component_pins_vertices(cx):
    labels = cx.vertex_components
    _, first = np.unique(labels, return_index=True)
    return first


def _closed_component_pins_faces(cx):
    labels = cx.vertex_components
    face_comp = labels[cx.triangles[:, 0]]
    bcomp = np.unique(labels[cx.edges[cx.boundary_simplices(1), 0]])
    comps, first = np.unique(face_comp, return_index=True)
    closed = ~np.isin(comps, bcomp)
    return first[closed]


def _positive_star1(cx, stars):
    s = cx.hodge("circumcentric") if stars is None else (cx.hodge(stars) if isinstance(stars, str) else stars)
    return s


def harmonic_basis(cx: SimplicialComplex, stars=None, orthonormalize: bool = True) -> np.ndarray:
    """Harmonic 1-forms ``(E, k)`` of a surface: ``d1 H = 0``, ``d0ᵀ ⋆1 H = 0``.

    Built from :func:`cohomology_generators` by ``h = z − d0 f`` with
    ``(d0ᵀ ⋆1 d0) f = d0ᵀ ⋆1 z`` (one vertex pinned per component). With
    ``orthonormalize`` the columns are made ``⋆1``-orthonormal (needs
    ``Hᵀ⋆1H`` positive definite, true when every ``⋆1 > 0``).
    """
    s = _positive_star1(cx, stars)
    z, _ = cohomology_generators(cx)
    if z.shape[1] == 0:
        return np.zeros((cx.n_edges, 0))
    d0 = cx.d(0)
    w = s.star(1)
    L = d0.T @ sp.diags(w) @ d0
    f = _pinned_solve(L, d0.T @ (w[:, None] * z), _component_pins_vertices(cx))
    h = z - d0 @ f
    if orthonormalize:
        g = h.T @ (w[:, None] * h)
        r = np.linalg.cholesky(0.5 * (g + g.T))
        h = np.linalg.solve(r, h.T).T
    return h


@dataclass
class HodgeDecomposition:
    """``omega = exact + coexact + harmonic`` (+ ``residual``, round-off), see :func:`hodge_decomposition`.

    ``potential`` α ``(V,)`` with ``exact = d0 α``; ``copotential`` β ``(F,)``
    (a dual 0-form) with ``coexact = ⋆1⁻¹ d1ᵀ β``.
    """

    exact: np.ndarray
    coexact: np.ndarray
    harmonic: np.ndarray
    potential: np.ndarray
    copotential: np.ndarray
    residual: np.ndarray


def hodge_decomposition(cx: SimplicialComplex, omega: np.ndarray, stars=None, basis=None) -> HodgeDecomposition:
    """Hodge decomposition of a 1-form ``omega`` ``(E,)`` on a surface (ch. 7 §7).

    * exact ``d0 α``: ``(d0ᵀ⋆1d0) α = d0ᵀ⋆1 ω`` (one vertex pinned per component);
    * coexact ``⋆1⁻¹ d1ᵀ β``: ``(d1 ⋆1⁻¹ d1ᵀ) β = d1 ω`` (one face pinned per closed component);
    * harmonic: ``⋆1``-orthogonal projection on :func:`harmonic_basis` (or on
      the ``⋆1``-orthonormal ``basis`` given).

    The three parts are ``⋆1``-orthogonal and sum to ``ω`` up to round-off
    (``residual``). Requires every ``⋆1 > 0``: pass
    ``stars=cx.hodge("barycentric")`` on meshes with non-positive cotan weights.
    """
    s = _positive_star1(cx, stars)
    w = s.star(1)
    n_bad = int(np.count_nonzero(~(w > 0)))
    if n_bad:
        raise ValueError(f"⋆1 has {n_bad} non-positive entries: the ⋆1 inner product is not definite; "
                         "use stars=cx.hodge('barycentric')")
    omega = np.asarray(omega, dtype=float)
    d0, d1 = cx.d(0), cx.d(1)
    L0 = d0.T @ sp.diags(w) @ d0
    alpha = _pinned_solve(L0, d0.T @ (w * omega), _component_pins_vertices(cx))
    exact = d0 @ alpha
    L2 = d1 @ sp.diags(1.0 / w) @ d1.T
    beta = _pinned_solve(L2, d1 @ omega, _closed_component_pins_faces(cx))
    coexact = (d1.T @ beta) / w
    H = harmonic_basis(cx, s, orthonormalize=True) if basis is None else np.asarray(basis)
    harmonic = H @ (H.T @ (w * omega)) if H.shape[1] else np.zeros_like(omega)
    residual = omega - exact - coexact - harmonic
    return HodgeDecomposition(exact, coexact, harmonic, alpha, beta, residual)


# ----------------------------------------------------------------------------
# tets: relative flux cohomology
# ----------------------------------------------------------------------------


def _gf2_pivot_columns(dense: np.ndarray) -> np.ndarray:
    """Pivot (leading) columns of the GF(2) row-echelon form of a 0/1 matrix."""
    rows, cols = dense.shape
    bits = np.packbits(dense.astype(bool), axis=1)
    alive = np.ones(rows, dtype=bool)
    pivots = []
    for c in range(cols):
        byte, bit = divmod(c, 8)
        mask = np.uint8(1 << (7 - bit))
        idx = np.flatnonzero(((bits[:, byte] & mask) != 0) & alive)
        if len(idx) == 0:
            continue
        p = idx[0]
        if len(idx) > 1:
            bits[idx[1:]] ^= bits[p]
        alive[p] = False
        pivots.append(c)
    return np.asarray(pivots, dtype=np.int64)


def _collapse(cell_loop: sp.csr_matrix, fallback_limit: int = 20000):
    """Greedy collapse of (relation cell, loop) pairs; returns the generator loops.

    A loop contained in exactly one remaining cell is removed with that cell
    (one pair per cell per round). Loops left in no cell are generators;
    loops still in cells when no free loop remains are settled by GF(2)
    elimination of the remaining relations.
    """
    cl = sp.csr_matrix(cell_loop, dtype=np.int8)
    cl.data[:] = 1
    lc = cl.T.tocsr()
    n_cells, n_loops = cl.shape
    count = np.diff(lc.indptr).astype(np.int64)
    alive_loop = np.ones(n_loops, dtype=bool)
    alive_cell = np.ones(n_cells, dtype=bool)

    def gather(mat, which):
        st = mat.indptr[which]
        ln = mat.indptr[which + 1] - st
        if ln.sum() == 0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        owner = np.repeat(which, ln)
        off = np.arange(ln.sum()) - np.repeat(np.cumsum(ln) - ln, ln)
        return mat.indices[np.repeat(st, ln) + off], owner

    while True:
        free = np.flatnonzero(alive_loop & (count == 1))
        if len(free) == 0:
            break
        cells, owner = gather(lc, free)
        keep = alive_cell[cells]
        cells, owner = cells[keep], owner[keep]
        ucells, first = np.unique(cells, return_index=True)
        loops = owner[first]
        alive_loop[loops] = False
        alive_cell[ucells] = False
        affected, _ = gather(cl, ucells)
        count -= np.bincount(affected, minlength=n_loops)
    gens = np.flatnonzero(alive_loop & (count == 0))
    stuck = np.flatnonzero(alive_loop & (count > 0))
    if len(stuck):
        cells = np.flatnonzero(alive_cell)
        sub = cl[cells][:, stuck]
        sub = sub[np.flatnonzero(np.diff(sub.indptr) > 0)]
        if sub.shape[0] * len(stuck) > fallback_limit**2:
            raise RuntimeError(f"collapse stuck with {len(stuck)} loops; too large for the dense GF(2) fallback")
        piv = _gf2_pivot_columns(sub.toarray())
        extra = np.setdiff1d(np.arange(len(stuck)), piv)
        gens = np.sort(np.concatenate([gens, stuck[extra]]))
    return gens


def flux_cohomology_generators(cx: SimplicialComplex):
    """Relative 2-cocycles ``(F, k)`` of a tet mesh spanning ``H²(M, ∂M)``, ``k = b1``.

    Each column is ±1 on the faces crossed by a closed loop of tets (unit
    flux along a tube), zero on boundary faces; ``d2 Z = 0`` exactly.
    Returns ``(Z, loop_faces)``.
    """
    if cx.dim != 3:
        raise ValueError("flux cohomology: tet complexes only")
    key = ("flux_generators",)
    if key in cx._hodge_cache:
        return cx._hodge_cache[key]
    nt, nf, ne = len(cx.tets), cx.n_triangles, cx.n_edges
    b3 = cx.boundary(3).tocoo()  # (F, T)
    order = np.lexsort((b3.col, b3.row))
    fr, tc, val = b3.row[order], b3.col[order], b3.data[order].astype(float)
    cnt = np.bincount(fr, minlength=nf)
    interior_f = np.flatnonzero(cnt == 2)
    start = np.r_[0, np.cumsum(cnt)[:-1]][interior_f]
    ends = np.stack([tc[start], tc[start + 1]], axis=1)
    vals = np.stack([val[start], val[start + 1]], axis=1)
    dual_tree = spanning_forest(nt, ends)
    pe = dual_tree[1]
    in_tree = np.zeros(len(interior_f), dtype=bool)
    in_tree[pe[pe >= 0]] = True
    loops = np.flatnonzero(~in_tree)  # local ids into interior_f
    # relations: interior edges, minus a forest rooted at the boundary vertices
    e_int = np.flatnonzero(~cx.is_boundary(1))
    bverts = cx.boundary_simplices(0)
    sroot = cx.n_vertices
    ends_v = np.concatenate([cx.edges[e_int], np.stack([np.full(len(bverts), sroot), bverts], axis=1)])
    ptree = spanning_forest(cx.n_vertices + 1, ends_v, roots=[sroot])
    pe_v = ptree[1]
    tree_e = pe_v[(pe_v >= 0) & (pe_v < len(e_int))]
    cell_mask = np.ones(len(e_int), dtype=bool)
    cell_mask[tree_e] = False
    cells = e_int[cell_mask]
    d1t = cx.boundary(2)  # (E, F)
    face_pos = np.full(nf, -1, dtype=np.int64)
    face_pos[interior_f[loops]] = np.arange(len(loops))
    sub = d1t[cells].tocoo()
    keep = face_pos[sub.col] >= 0
    cell_loop = sp.csr_matrix((np.ones(int(keep.sum())), (sub.row[keep], face_pos[sub.col[keep]])),
                              shape=(len(cells), len(loops)))
    gens_local = loops[_collapse(cell_loop)]
    k = len(gens_local)
    demand = np.zeros((nt, k))
    cols = np.arange(k)
    np.add.at(demand, (ends[gens_local, 0], cols), -vals[gens_local, 0])
    np.add.at(demand, (ends[gens_local, 1], cols), -vals[gens_local, 1])
    x = _tree_solve(ends, vals, *dual_tree, demand)
    x[gens_local, cols] += 1.0
    z = np.zeros((nf, k))
    z[interior_f] = np.rint(x)
    out = (z, interior_f[gens_local])
    cx._hodge_cache[key] = out
    return out


def harmonic_flux_basis(cx: SimplicialComplex, stars=None, orthonormalize: bool = True) -> np.ndarray:
    """Harmonic face fluxes ``(F, b1)`` of a tet mesh with zero boundary flux (ch. 9 §4.5–4.6).

    ``U = z + d1 Φ`` for each generator ``z`` of :func:`flux_cohomology_generators`,
    ``Φ`` on interior edges solving
    ``[(d1ᵀ⋆2d1) + ⋆1 d0 ⋆0⁻¹ d0ᵀ ⋆1]_interior Φ = −(d1ᵀ ⋆2 z)_interior``
    (gauge term on interior vertices). Then ``d2 U = 0`` (exactly), ``U = 0`` on
    boundary faces and ``d1ᵀ ⋆2 U = 0`` on interior edges (solver accuracy).
    ``orthonormalize``: ``⋆2``-orthonormal columns (needs ``⋆2 > 0``).
    """
    s = cx.hodge("circumcentric") if stars is None else (cx.hodge(stars) if isinstance(stars, str) else stars)
    z, _ = flux_cohomology_generators(cx)
    if z.shape[1] == 0:
        return np.zeros((cx.n_triangles, 0))
    d0, d1 = cx.d(0), cx.d(1)
    e_int = np.flatnonzero(~cx.is_boundary(1))
    v_int = np.flatnonzero(~cx.is_boundary(0))
    s1, s2 = s.star(1), s.star(2)
    d1i = d1[:, e_int]
    d0ii = d0[e_int][:, v_int]
    A = d1i.T @ sp.diags(s2) @ d1i
    G = sp.diags(s1[e_int]) @ d0ii @ sp.diags(1.0 / s.star(0)[v_int]) @ d0ii.T @ sp.diags(s1[e_int])
    L = (A + G).tocsc()
    rhs = -(d1i.T @ (s2[:, None] * z))
    spd = bool((s.star(0)[v_int] > 0).all() and (s2 > 0).all() and (s1[e_int] > 0).all())
    phi = _solve_symmetric(L, rhs, spd)
    U = z + d1i @ phi
    if orthonormalize:
        g = U.T @ (s2[:, None] * U)
        r = np.linalg.cholesky(0.5 * (g + g.T))
        U = np.linalg.solve(r, U.T).T
    return U


def _solve_symmetric(A, B, spd: bool, direct_limit: int = 20000, rtol: float = 1e-12):
    """Solve ``A X = B`` for symmetric ``A``: sparse LU when small or not known SPD,
    Jacobi-preconditioned CG (one column at a time) for large SPD systems; falls
    back to least squares for singular consistent systems (voids, ``b2 > 0``)."""
    n = A.shape[0]
    if not spd or n <= direct_limit:
        B = np.asarray(B, dtype=float)
        try:
            X = spla.splu(sp.csc_matrix(A)).solve(B)
            res = np.abs(A @ X - B).max() if X.size else 0.0
            if np.all(np.isfinite(X)) and res <= 1e-9 * max(np.abs(B).max(), 1e-300):
                return X
        except RuntimeError:  # exactly singular
            pass
        return np.stack([spla.lsqr(A, B[:, i], atol=1e-14, btol=1e-14, iter_lim=20 * n)[0]
                         for i in range(B.shape[1])], axis=1)
    d = A.diagonal()
    M = sp.diags(1.0 / d)
    cols = []
    for i in range(B.shape[1]):
        b = B[:, i]
        x, info = spla.cg(A, b, rtol=rtol, atol=0.0, M=M, maxiter=20 * n)
        if info != 0:  # pragma: no cover - not seen on well-centred meshes
            x = spla.lsqr(A, b, atol=1e-14, btol=1e-14, iter_lim=20 * n)[0]
        cols.append(x)
    return np.stack(cols, axis=1)


def harmonic_dimension(cx: SimplicialComplex) -> int:
    """Surfaces: number of harmonic 1-forms (``2g + b − 1`` per bounded component, ``2g`` closed).
    Tets: number of harmonic face-flux fields with zero boundary flux (``b1``).
    Counted from the generators (tree–cotree / collapse), not from Betti numbers."""
    if cx.dim == 2:
        return int(len(_surface_tree_cotree(cx).generators))
    return int(flux_cohomology_generators(cx)[0].shape[1])
