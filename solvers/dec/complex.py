"""Oriented simplicial complexes of triangle and tetrahedral meshes (course notes ch. 7 §3–4, ch. 8 §2–5).

A complex is built once from its top simplices and stores, for every dimension
``k``, the *sorted* vertex tuples of its k-simplices (ch. 8 §3: the sorted alias
is the representative) together with

* an orientation sign per top simplex: ``+1`` when the sorted tuple is
  positively oriented — for tets "positive volume" (ch. 8 §3.2), for surface
  triangles "same winding as the input face";
* the signed incidence (boundary) matrices ``∂k`` of shape ``(n_{k-1}, n_k)``
  with entries ``±1`` (``int32``), built with ch. 7 eq. (2)
  ``∂{v0..vk} = Σ_j (-1)^j {v0..v̂j..vk}``; lower simplices are positively
  oriented in their sorted order;
* the exterior derivatives ``d_k = ∂_{k+1}ᵀ`` (ch. 8 §6.1, ch. 9 App. A) and the
  dual derivatives of ch. 7 eq. (7), optionally with the boundary terms of
  boundary-truncated dual cells;
* the manifold checks of ch. 8 §2, raising :class:`NonManifoldError` that names
  the offending simplices;
* Euler characteristic and Betti numbers, computed combinatorially
  (components, boundary components, χ), with a bit-packed GF(2) elimination
  (:func:`betti_numbers_gf2`) as an independent cross-check for small complexes.

Input variants: faces with positions (:meth:`SimplicialComplex.from_faces`),
faces with edge lengths and no positions (:meth:`SimplicialComplex.from_edge_lengths`),
a periodic flat torus (:meth:`SimplicialComplex.from_periodic`) and tets
(:meth:`SimplicialComplex.from_tets`, which orients tets to positive volume and
removes — or rejects — zero-volume tets with a count).

Everything is vectorised over simplices; the manifold checks use connected
components of "corner" graphs (:mod:`scipy.sparse.csgraph`).
"""

from __future__ import annotations

from functools import cached_property

import numpy as np
import scipy.sparse as sp
from scipy.sparse import csgraph

__all__ = [
    "NonManifoldError",
    "SimplicialComplex",
    "signed_tet_volumes",
    "orient_tets",
    "degenerate_tets",
    "permutation_parity",
    "gf2_rank",
    "betti_numbers_gf2",
]

D_DTYPE = np.int32  # dtype of boundary / derivative matrices (integer arithmetic, no overflow)


class NonManifoldError(ValueError):
    """The input is not an orientable manifold simplicial complex (ch. 8 §2).

    Attributes
    ----------
    kind : str
        Which check failed, e.g. ``"edge in more than two faces"``.
    simplices : ndarray
        The offending simplices as rows of vertex indices (or indices of the
        input top simplices for ``"duplicate"``/``"repeated vertex"`` checks).
    """

    def __init__(self, kind: str, simplices, detail: str = ""):
        simplices = np.asarray(simplices)
        shown = simplices[:8].tolist()
        more = f" (+{len(simplices) - 8} more)" if len(simplices) > 8 else ""
        msg = f"non-manifold input: {kind}: {len(simplices)} offending, e.g. {shown}{more}"
        if detail:
            msg += f"; {detail}"
        super().__init__(msg)
        self.kind = kind
        self.simplices = simplices


# ----------------------------------------------------------------------------
# small array helpers
# ----------------------------------------------------------------------------


def _row_keys(rows: np.ndarray, n: int):
    """Integer key per row (lexicographic order preserved) or None if it would overflow."""
    k = rows.shape[1]
    if float(max(n, 2)) ** k >= 2.0**62:
        return None
    key = rows[:, 0].astype(np.int64)
    for j in range(1, k):
        key = key * n + rows[:, j]
    return key


def _unique_rows(rows: np.ndarray, n: int):
    """Unique rows in lexicographic order and the inverse map ``rows = uniq[inverse]``."""
    rows = np.asarray(rows, dtype=np.int64)
    key = _row_keys(rows, n)
    if key is None:
        uniq, inverse = np.unique(rows, axis=0, return_inverse=True)
        return uniq, inverse.reshape(-1)
    _, first, inverse = np.unique(key, return_index=True, return_inverse=True)
    return rows[first], inverse.reshape(-1)


def _lookup_rows(query: np.ndarray, table: np.ndarray, n: int) -> np.ndarray:
    """Index in ``table`` (lexicographically sorted unique rows) of each row of ``query``."""
    tk = _row_keys(table, n)
    qk = _row_keys(query, n)
    if tk is None:  # pragma: no cover - only for astronomically many vertices
        allrows = np.concatenate([table, query])
        _, inv = np.unique(allrows, axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        pos = np.empty(inv[: len(table)].max() + 1, dtype=np.int64)
        pos[inv[: len(table)]] = np.arange(len(table))
        return pos[inv[len(table):]]
    idx = np.searchsorted(tk, qk)
    idx = np.minimum(idx, len(tk) - 1)
    if len(qk) and not np.array_equal(tk[idx], qk):
        raise KeyError("some simplices are not in the table")
    return idx


def permutation_parity(rows: np.ndarray) -> np.ndarray:
    """Sign ``(m,)`` of the permutation that sorts each row: ``+1`` even, ``-1`` odd.

    Rows must have distinct entries. Computed from the inversion count.
    """
    rows = np.asarray(rows)
    k = rows.shape[1]
    inversions = np.zeros(len(rows), dtype=np.int64)
    for i in range(k):
        for j in range(i + 1, k):
            inversions += rows[:, i] > rows[:, j]
    return 1 - 2 * (inversions % 2)


def signed_tet_volumes(vertices: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Signed volumes ``(m,)`` of tets, ``det[p1-p0, p2-p0, p3-p0] / 6``.

    Positive when ``(p1-p0, p2-p0, p3-p0)`` is a right-handed frame
    (ch. 8 §3.2's volume form).
    """
    p = np.asarray(vertices, dtype=float)[np.asarray(tets)]
    a, b, c = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]
    return np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0


def degenerate_tets(vertices: np.ndarray, tets: np.ndarray, tolerance: float = 1e-10) -> np.ndarray:
    """Boolean mask ``(m,)`` of tets whose volume is zero relative to their size.

    A tet is degenerate when ``|6 vol| <= tolerance * l_max**3`` with ``l_max``
    its longest edge (scale-invariant; Qhull's flat "Qt" tets are ~1e-16).
    """
    p = np.asarray(vertices, dtype=float)[np.asarray(tets)]
    vol6 = np.abs(6.0 * signed_tet_volumes(vertices, tets))
    pairs = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
    lmax = np.max(np.stack([np.linalg.norm(p[:, i] - p[:, j], axis=1) for i, j in pairs], axis=1), axis=1)
    return vol6 <= tolerance * lmax**3


def orient_tets(vertices: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Copy of ``tets`` with the last two vertices swapped where the volume is negative."""
    tets = np.array(tets, dtype=np.int64, copy=True)
    neg = signed_tet_volumes(vertices, tets) < 0
    tets[neg, 2], tets[neg, 3] = tets[neg, 3].copy(), tets[neg, 2].copy()
    return tets


# local sub-simplex tables of a sorted tet (v0<v1<v2<v3)
_TET_EDGES = np.array([(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)])
_TRI_EDGES_OPPOSITE = np.array([(1, 2), (0, 2), (0, 1)])  # edge opposite sorted vertex j


def _faces_of_sorted(simplices: np.ndarray):
    """Sorted (k-1)-faces of sorted k-simplices: ``(m, k+1, k)``; face j omits vertex j."""
    k1 = simplices.shape[1]
    cols = [np.delete(np.arange(k1), j) for j in range(k1)]
    return np.stack([simplices[:, c] for c in cols], axis=1)


def _kahan_areas(l: np.ndarray) -> np.ndarray:
    """Triangle areas from side lengths ``(m, 3)`` by Kahan's stable Heron formula (NaN if invalid)."""
    s = -np.sort(-l, axis=1)  # descending a >= b >= c
    a, b, c = s[:, 0], s[:, 1], s[:, 2]
    prod = (a + (b + c)) * (c - (a - b)) * (c + (a - b)) * (a + (b - c))
    with np.errstate(invalid="ignore"):
        return 0.25 * np.sqrt(prod)


# ----------------------------------------------------------------------------
# GF(2) elimination (cross-check of Betti numbers on small complexes)
# ----------------------------------------------------------------------------


def gf2_rank(matrix) -> int:
    """Rank over GF(2) of a sparse or dense integer matrix (entries taken mod 2).

    Dense bit-packed Gaussian elimination: memory ``rows * cols / 8`` bytes and
    one vectorised XOR sweep per pivot, so it is meant for complexes of a few
    thousand simplices (tests, cross-checks). Over GF(2) the rank equals the
    rational rank for the torsion-free complexes of meshes embedded in R³.
    """
    if sp.issparse(matrix):
        m = matrix.tocsr()
        dense = np.zeros(m.shape, dtype=np.uint8)
        coo = m.tocoo()
        np.add.at(dense, (coo.row, coo.col), (coo.data.astype(np.int64) % 2).astype(np.uint8))
        dense %= 2
    else:
        dense = (np.asarray(matrix).astype(np.int64) % 2).astype(np.uint8)
    if dense.size == 0:
        return 0
    if dense.shape[0] < dense.shape[1]:
        dense = dense.T.copy()
    bits = np.packbits(dense.astype(bool), axis=1)  # rows x ceil(cols/8)
    n_rows, n_cols = dense.shape
    rank = 0
    row_alive = np.ones(n_rows, dtype=bool)
    for col in range(n_cols):
        byte, bit = divmod(col, 8)
        mask = np.uint8(1 << (7 - bit))
        has = ((bits[:, byte] & mask) != 0) & row_alive
        idx = np.flatnonzero(has)
        if len(idx) == 0:
            continue
        pivot = idx[0]
        others = idx[1:]
        if len(others):
            bits[others] ^= bits[pivot]
        row_alive[pivot] = False
        rank += 1
        if rank == n_rows:
            break
    return rank


def betti_numbers_gf2(complex_: "SimplicialComplex") -> list:
    """Betti numbers ``[b0, .., b_dim]`` from GF(2) ranks of the boundary matrices.

    ``b_k = n_k - rank ∂_k - rank ∂_{k+1}`` (ch. 7 §4.4.2). Dense elimination:
    use on small complexes only (a few thousand simplices).
    """
    n = complex_.dim
    ranks = [0] + [gf2_rank(complex_.boundary(k)) for k in range(1, n + 1)] + [0]
    counts = complex_.counts
    return [int(counts[k] - ranks[k] - ranks[k + 1]) for k in range(n + 1)]


# ----------------------------------------------------------------------------
# the complex
# ----------------------------------------------------------------------------


class SimplicialComplex:
    """Oriented manifold simplicial complex of dimension 2 (triangles) or 3 (tets).

    Build with one of the constructors:

    * :meth:`from_faces` — triangle surface (embedded, possibly curved, with boundary);
    * :meth:`from_edge_lengths` — intrinsic triangle surface (no positions);
    * :meth:`from_periodic` — flat torus from positions in a box and wrap offsets;
    * :meth:`from_tets` — tetrahedral mesh of a 3D domain.

    Indexing: simplices of dimension ``k`` are rows of :meth:`simplices` ``(n_k, k+1)``,
    each row sorted increasingly; lower simplices (edges, and triangles of a
    tet mesh) are in lexicographic order; the *top* simplices keep the order
    of the input (minus removed degenerate tets, see :attr:`kept`).
    For surfaces the edge order equals :func:`solvers.geometry.unique_edges`.

    Orientation: lower simplices are positively oriented in sorted order; a top
    simplex's orientation is :attr:`orientation` (``±1`` relative to its sorted
    tuple). Forms are vectors over these orientations (ch. 8 §3.1–3.2).

    Metric data: ``vertices`` ``(n, 3)`` positions (2D input padded with z = 0)
    or, for intrinsic surfaces, :attr:`face_lengths` ``(F, 3)``; metric
    operators live in :mod:`solvers.dec.hodge` and are cached on the complex
    through :meth:`hodge`.
    """

    # ------------------------------------------------------------------ init
    def __init__(self, top_sorted, orientation, n_vertices, *, vertices=None, oriented_top=None,
                 face_lengths=None, corner_positions=None, kept=None, n_degenerate_removed=0,
                 check=True):
        top_sorted = np.asarray(top_sorted, dtype=np.int64)
        self.dim = int(top_sorted.shape[1] - 1)
        if self.dim not in (2, 3):
            raise ValueError("top simplices must be triangles (m, 3) or tets (m, 4)")
        self.n_vertices = int(n_vertices)
        self.orientation = np.asarray(orientation, dtype=np.int64)
        self.vertices = None if vertices is None else np.asarray(vertices, dtype=float)
        self.oriented_top = oriented_top if oriented_top is not None else self._orient_sorted(top_sorted)
        self.kept = np.arange(len(top_sorted)) if kept is None else np.asarray(kept)
        self.n_degenerate_removed = int(n_degenerate_removed)
        self._face_lengths = None if face_lengths is None else np.asarray(face_lengths, dtype=float)
        self.corner_positions = corner_positions  # periodic tori: unwrapped corners (F, 3, 3)
        self.periodic_positions = None  # periodic tori: positions inside the box (n, 2)
        self.period = None  # periodic tori: box size (2,)
        self._hodge_cache = {}

        # simplices of every dimension, face-index tables, boundary matrices
        self._simplices = {self.dim: top_sorted}
        self._face_index = {}
        self._boundary = {}
        n = self.n_vertices
        for k in range(self.dim, 1, -1):
            faces = _faces_of_sorted(self._simplices[k])  # (m, k+1, k)
            m = len(faces)
            lower, inverse = _unique_rows(faces.reshape(-1, k), n)
            self._simplices[k - 1] = lower
            self._face_index[k] = inverse.reshape(m, k + 1)
        self._simplices[0] = np.arange(n, dtype=np.int64)[:, None]
        self._face_index[1] = self._simplices[1][:, ::-1].copy()  # vertex opposite sorted vertex j
        for k in range(1, self.dim + 1):
            m = len(self._simplices[k])
            sign = self.orientation if k == self.dim else np.ones(m, dtype=np.int64)
            alt = np.array([(-1) ** j for j in range(k + 1)], dtype=np.int64)
            vals = (sign[:, None] * alt[None, :]).ravel()
            rows = self._face_index[k].ravel()
            cols = np.repeat(np.arange(m), k + 1)
            self._boundary[k] = sp.csr_matrix(
                (vals.astype(D_DTYPE), (rows, cols)), shape=(len(self._simplices[k - 1]), m)
            )
        if check:
            self.check_manifold()

    def _orient_sorted(self, top_sorted):
        """Positively oriented vertex order: the sorted tuple with its first two entries swapped where needed."""
        out = top_sorted.copy()
        neg = self.orientation < 0
        out[neg, 0], out[neg, 1] = top_sorted[neg, 1], top_sorted[neg, 0]
        return out

    # ---------------------------------------------------------- constructors
    @classmethod
    def from_faces(cls, faces, vertices=None, n_vertices=None, check=True):
        """Surface complex from triangles ``(F, 3)`` and optional positions ``(n, 2|3)``.

        The orientation of each triangle is its input winding (the mesh's own
        "outside"); :meth:`check_manifold` rejects inconsistent windings.
        ``n_vertices`` defaults to ``len(vertices)`` or ``faces.max() + 1``;
        vertices referenced by no face are kept (isolated 0-simplices).
        """
        faces = np.asarray(faces, dtype=np.int64)
        if faces.ndim != 2 or faces.shape[1] != 3:
            raise ValueError("faces must be (F, 3)")
        if vertices is not None:
            vertices = _as_3d(vertices)
            n_vertices = len(vertices)
        n = int(n_vertices if n_vertices is not None else (faces.max() + 1 if len(faces) else 0))
        _validate_top(faces, n)
        top_sorted = np.sort(faces, axis=1)
        orientation = permutation_parity(faces)
        return cls(top_sorted, orientation, n, vertices=vertices, oriented_top=faces.copy(), check=check)

    @classmethod
    def from_edge_lengths(cls, faces, lengths, n_vertices=None, check=True):
        """Intrinsic surface complex from triangles and edge lengths, no positions.

        ``lengths`` is either ``(F, 3)`` with ``lengths[f, k]`` the length of the
        edge opposite corner ``k`` (the convention of :mod:`solvers.geometry`),
        or ``(E,)`` aligned with the complex's sorted edges (as returned by
        :func:`solvers.geometry.unique_edges` on the same faces). Raises
        ``ValueError`` for faces violating the triangle inequality and for
        per-face lengths that disagree on a shared edge.
        """
        faces = np.asarray(faces, dtype=np.int64)
        cx = cls.from_faces(faces, None, n_vertices=n_vertices, check=check)
        lengths = np.asarray(lengths, dtype=float)
        if lengths.ndim == 1:
            if len(lengths) != cx.n_edges:
                raise ValueError(f"expected {cx.n_edges} edge lengths, got {len(lengths)}")
            face_lengths = lengths[cx.face_edge]
        elif lengths.shape == faces.shape:
            face_lengths = lengths.copy()
        else:
            raise ValueError("lengths must be (F, 3) or (E,)")
        cx._set_face_lengths(face_lengths)
        return cx

    @classmethod
    def from_periodic(cls, positions, faces, offsets, period, check=True):
        """Flat torus (or cylinder) from positions in a box and per-corner wrap offsets.

        Parameters
        ----------
        positions : (n, 2) float, vertex positions inside the periodic box.
        faces : (F, 3) int, counter-clockwise once unwrapped.
        offsets : (F, 3, 2) int, corner ``k`` of face ``f`` sits at
            ``positions[faces[f, k]] + offsets[f, k] * period``.
        period : (2,) float, box size (use ``inf``-free values; a zero offset
            column gives a cylinder).

        The metric is intrinsic (edge lengths of the unwrapped corners); the
        unwrapped corner positions are kept in :attr:`corner_positions`
        ``(F, 3, 3)`` for Whitney interpolation. The torus must be a simplicial
        complex (no edge from a vertex to itself, no two edges with the same
        end points): use at least 3 vertices per period.
        """
        positions = np.asarray(positions, dtype=float)
        faces = np.asarray(faces, dtype=np.int64)
        offsets = np.asarray(offsets, dtype=float)
        period = np.asarray(period, dtype=float)
        corners = positions[faces] + offsets * period  # (F, 3, 2)
        corners3 = np.concatenate([corners, np.zeros(corners.shape[:2] + (1,))], axis=2)
        fv = corners3[:, [2, 0, 1]] - corners3[:, [1, 2, 0]]
        face_lengths = np.linalg.norm(fv, axis=2)
        cross = np.cross(corners3[:, 1] - corners3[:, 0], corners3[:, 2] - corners3[:, 0])[:, 2]
        if np.any(cross <= 0):
            bad = np.flatnonzero(cross <= 0)
            raise ValueError(f"{len(bad)} periodic faces are not counter-clockwise once unwrapped, e.g. {bad[:8].tolist()}")
        cx = cls.from_faces(faces, None, n_vertices=len(positions), check=check)
        cx._set_face_lengths(face_lengths)
        cx.corner_positions = corners3
        cx.periodic_positions = positions
        cx.period = period
        return cx

    @classmethod
    def from_tets(cls, vertices, tets, degenerate="remove", volume_tolerance=1e-10, check=True):
        """Tetrahedral complex; tets are oriented to positive volume (ch. 8 §3.2).

        Parameters
        ----------
        vertices : (n, 3) float positions.
        tets : (T, 4) int, any vertex order.
        degenerate : ``"remove"`` (default) drops zero-volume tets and records
            their number in :attr:`n_degenerate_removed` (kept input indices in
            :attr:`kept`); ``"raise"`` raises ``ValueError`` with the count.
        volume_tolerance : relative threshold of :func:`degenerate_tets`.

        Vertices left unreferenced keep their index (isolated 0-simplices; they
        count in ``V``, ``b0`` and get a zero dual volume).
        """
        vertices = _as_3d(vertices)
        tets = np.asarray(tets, dtype=np.int64)
        if tets.ndim != 2 or tets.shape[1] != 4:
            raise ValueError("tets must be (T, 4)")
        n = len(vertices)
        _validate_top(tets, n)
        flat = degenerate_tets(vertices, tets, volume_tolerance) if len(tets) else np.zeros(0, bool)
        n_flat = int(flat.sum())
        if n_flat and degenerate == "raise":
            raise ValueError(f"{n_flat} zero-volume tets, e.g. indices {np.flatnonzero(flat)[:8].tolist()}")
        if degenerate not in ("remove", "raise"):
            raise ValueError("degenerate must be 'remove' or 'raise'")
        kept = np.flatnonzero(~flat)
        tets = tets[kept]
        vol = signed_tet_volumes(vertices, tets)
        oriented = orient_tets(vertices, tets)
        top_sorted = np.sort(tets, axis=1)
        orientation = permutation_parity(tets) * np.where(vol > 0, 1, -1)
        return cls(top_sorted, orientation, n, vertices=vertices, oriented_top=oriented, kept=kept,
                   n_degenerate_removed=n_flat, check=check)

    # ----------------------------------------------------------- basic data
    def simplices(self, k: int) -> np.ndarray:
        """Sorted vertex tuples ``(n_k, k+1)`` of the k-simplices."""
        return self._simplices[k]

    @property
    def edges(self) -> np.ndarray:
        """``(E, 2)`` sorted edges, lexicographic order."""
        return self._simplices[1]

    @property
    def triangles(self) -> np.ndarray:
        """``(F, 3)`` sorted triangles (for surfaces: input order, sorted rows)."""
        return self._simplices[2]

    @property
    def tets(self) -> np.ndarray:
        """``(T, 4)`` sorted tets (3D only)."""
        return self._simplices[3]

    @property
    def faces(self) -> np.ndarray:
        """Surface triangles with their oriented (input) winding ``(F, 3)``."""
        if self.dim != 2:
            raise AttributeError("faces: only for surfaces; use simplices(2)")
        return self.oriented_top

    @property
    def counts(self) -> tuple:
        """``(V, E, F)`` for surfaces, ``(V, E, F, T)`` for tet meshes."""
        return tuple(len(self._simplices[k]) for k in range(self.dim + 1))

    @property
    def n_edges(self) -> int:
        return len(self._simplices[1])

    @property
    def n_triangles(self) -> int:
        return len(self._simplices[2])

    def face_index(self, k: int) -> np.ndarray:
        """``(n_k, k+1)``: index of the (k-1)-face of each k-simplex opposite its j-th sorted vertex."""
        return self._face_index[k]

    @cached_property
    def face_edge(self) -> np.ndarray:
        """Surfaces: ``(F, 3)`` index of the edge opposite input corner ``k`` of each face."""
        if self.dim != 2:
            raise AttributeError("face_edge: surfaces only")
        f = self.oriented_top
        q = np.sort(np.stack([f[:, [1, 2, 0]], f[:, [2, 0, 1]]], axis=2).reshape(-1, 2), axis=1)
        return _lookup_rows(q, self.edges, self.n_vertices).reshape(-1, 3)

    @cached_property
    def tet_edges(self) -> np.ndarray:
        """Tets: ``(T, 6)`` edge indices for local pairs (0,1),(0,2),(0,3),(1,2),(1,3),(2,3) of the sorted tet."""
        t = self.tets
        q = np.stack([t[:, list(p)] for p in _TET_EDGES], axis=1).reshape(-1, 2)
        return _lookup_rows(q, self.edges, self.n_vertices).reshape(-1, 6)

    # --------------------------------------------------------- intrinsic data
    def _set_face_lengths(self, face_lengths):
        face_lengths = np.asarray(face_lengths, dtype=float)
        if np.any(~np.isfinite(face_lengths)) or np.any(face_lengths <= 0):
            bad = np.flatnonzero(~np.all(np.isfinite(face_lengths) & (face_lengths > 0), axis=1))
            raise ValueError(f"{len(bad)} faces with non-positive or non-finite edge lengths, e.g. {bad[:8].tolist()}")
        area = _kahan_areas(face_lengths)
        bad = np.flatnonzero(~(area > 0))
        if len(bad):
            raise ValueError(f"{len(bad)} faces violate the strict triangle inequality, e.g. {bad[:8].tolist()}")
        fe = self.face_edge.ravel()
        lo = np.full(self.n_edges, np.inf)
        hi = np.zeros(self.n_edges)
        np.minimum.at(lo, fe, face_lengths.ravel())
        np.maximum.at(hi, fe, face_lengths.ravel())
        bad = np.flatnonzero(hi - lo > 1e-9 * hi)
        if len(bad):
            raise NonManifoldError("edge with inconsistent lengths in its faces", self.edges[bad],
                                   "two different edges with the same end points? (strong regularity, ch. 8 §2)")
        self._face_lengths = face_lengths

    @property
    def is_intrinsic(self) -> bool:
        """True when the metric comes from edge lengths only (no positions)."""
        return self.vertices is None and self._face_lengths is not None

    @property
    def face_lengths(self) -> np.ndarray:
        """Surfaces: ``(F, 3)`` length of the edge opposite input corner ``k``."""
        if self._face_lengths is not None:
            return self._face_lengths
        if self.vertices is None:
            raise ValueError("this complex has no metric (no positions, no edge lengths)")
        p = self.vertices[self.faces]
        return np.linalg.norm(p[:, [2, 0, 1]] - p[:, [1, 2, 0]], axis=2)

    @cached_property
    def edge_lengths(self) -> np.ndarray:
        """``(E,)`` primal edge lengths."""
        if self.vertices is not None:
            e = self.edges
            return np.linalg.norm(self.vertices[e[:, 1]] - self.vertices[e[:, 0]], axis=1)
        out = np.zeros(self.n_edges)
        out[self.face_edge.ravel()] = self.face_lengths.ravel()
        return out

    # ----------------------------------------------------- boundary operators
    def boundary(self, k: int) -> sp.csr_matrix:
        """Boundary matrix ``∂k`` ``(n_{k-1}, n_k)``, entries ±1 (``int32``), ``1 <= k <= dim``."""
        return self._boundary[k]

    def d(self, k: int) -> sp.csr_matrix:
        """Exterior derivative ``d_k = ∂_{k+1}ᵀ`` ``(n_{k+1}, n_k)`` on primal k-forms (Stokes, ch. 9 App. A).

        ``(d0 f)[e] = f[b] - f[a]`` for the sorted edge ``e = (a, b)``.
        """
        if not 0 <= k < self.dim:
            raise ValueError(f"d_k exists for 0 <= k < {self.dim}")
        key = ("d", k)
        if key not in self._hodge_cache:
            self._hodge_cache[key] = self._boundary[k + 1].T.tocsr()
        return self._hodge_cache[key]

    def dual_d(self, k: int) -> sp.csr_matrix:
        """Dual exterior derivative landing on the duals of primal k-simplices (ch. 7 eq. (7)).

        Maps dual ``(n-k-1)``-forms, stored on primal ``(k+1)``-simplices, to dual
        ``(n-k)``-forms, stored on primal k-simplices:
        ``d̃ = (-1)^(k+1) d_kᵀ``, shape ``(n_k, n_{k+1})``, ``0 <= k < dim``.
        In 3D this gives ``-d2ᵀ, +d1ᵀ, -d0ᵀ`` (ch. 9's vorticity ``Ω = d1ᵀ ⋆2 U``
        uses the middle one); on surfaces ``+d1ᵀ, -d0ᵀ``. The dual orientation
        is the one induced by ``(σ, ⋆σ)`` being positively oriented.
        Dual cells of boundary simplices are truncated: their missing boundary
        pieces are the terms of :meth:`dual_d_with_boundary`.
        """
        s = -1 if (k + 1) % 2 else 1
        return (s * self._boundary[k + 1]).tocsr()

    def dual_d_with_boundary(self, k: int) -> sp.csr_matrix:
        """Dual derivative on boundary-truncated dual cells, boundary terms appended.

        Shape ``(n_k, n_{k+1} + nb_k)``: the first ``n_{k+1}`` columns are
        :meth:`dual_d` ``(k)``; the last ``nb_k`` columns take the values of a
        dual ``(n-1-k)``-form of the *boundary* complex on the duals (within
        ``∂M``) of the boundary k-simplices :meth:`boundary_simplices` ``(k)``,
        in that order and oriented as in :meth:`boundary_complex` (sorted
        lower simplices, outward winding for ``k = dim-1``). These are the
        pieces of ``∂(⋆σ)`` lying in ``∂M``; their sign is ``(-1)^k`` (times
        :attr:`boundary_orientation` for ``k = dim-1``, which converts the
        boundary's orientation to the sorted one). Together with the boundary
        complex's own :meth:`dual_d` this satisfies ``d̃ d̃ = 0`` (tested), i.e.
        Stokes on every truncated dual cell. Example (3D, ``k = 1``): the
        vorticity on the dual face of a boundary edge is ``d1ᵀ ⋆2 U`` minus the
        circulation along that edge's dual edge in the boundary surface —
        zero for the no-slip walls of ch. 9 §4.5, the stored extra variable
        for inviscid walls.
        """
        if not 0 <= k < self.dim:
            raise ValueError(f"k must satisfy 0 <= k < {self.dim}")
        idx = self.boundary_simplices(k)
        sign = np.full(len(idx), (-1) ** k, dtype=D_DTYPE)
        if k == self.dim - 1:
            sign = sign * self.boundary_orientation.astype(D_DTYPE)
        extra = sp.csr_matrix((sign, (idx, np.arange(len(idx)))), shape=(len(self._simplices[k]), len(idx)))
        return sp.hstack([self.dual_d(k), extra], format="csr")

    # ------------------------------------------------------------- boundary
    @cached_property
    def _top_face_cofaces(self) -> np.ndarray:
        """Number of top simplices on each (dim-1)-simplex."""
        return np.bincount(self._face_index[self.dim].ravel(), minlength=len(self._simplices[self.dim - 1]))

    def boundary_simplices(self, k: int) -> np.ndarray:
        """Sorted indices of the k-simplices lying in the boundary ``∂M`` (``k <= dim-1``)."""
        n = self.dim
        if k > n - 1:
            return np.zeros(0, dtype=np.int64)
        top_b = np.flatnonzero(self._top_face_cofaces == 1)
        idx = top_b
        for j in range(n - 1, k, -1):
            idx = np.unique(self._face_index[j][idx].ravel())
        return idx

    def is_boundary(self, k: int) -> np.ndarray:
        """Boolean mask ``(n_k,)`` of k-simplices on the boundary."""
        mask = np.zeros(len(self._simplices[k]), dtype=bool)
        mask[self.boundary_simplices(k)] = True
        return mask

    @cached_property
    def boundary_orientation(self) -> np.ndarray:
        """``(nb,)`` induced orientation (±1 vs sorted) of the boundary (dim-1)-simplices.

        It is the coefficient of the boundary simplex in ``∂`` of its unique
        top simplex, i.e. outward normal first (ch. 7 §3.1.3).
        """
        idx = self.boundary_simplices(self.dim - 1)
        b = self._boundary[self.dim].tocsr()
        return np.asarray(b[idx].sum(axis=1)).ravel().astype(np.int64)

    def boundary_complex(self):
        """The boundary ``∂M`` as a surface (3D) complex with index maps.

        Returns ``(complex, vertex_map, maps)``: a :class:`SimplicialComplex`
        of the boundary triangles with the induced (outward) winding on
        compacted vertices, ``vertex_map`` its vertices' indices in ``self``,
        and ``maps[k]`` the indices in ``self`` of its k-simplices (k = 0, 1, 2).
        Only for tet complexes (the boundary of a surface is a set of loops).
        """
        if self.dim != 3:
            raise ValueError("boundary_complex: tet complexes only")
        tri_idx = self.boundary_simplices(2)
        tris = self.triangles[tri_idx].copy()
        neg = self.boundary_orientation < 0
        tris[neg, 1], tris[neg, 2] = tris[neg, 2].copy(), tris[neg, 1].copy()
        vmap, local = np.unique(tris, return_inverse=True)
        local = local.reshape(tris.shape)
        bc = SimplicialComplex.from_faces(local, self.vertices[vmap] if self.vertices is not None else None,
                                          n_vertices=len(vmap))
        emap = _lookup_rows(vmap[bc.edges], self.edges, self.n_vertices)
        # the boundary complex keeps the input order of its faces: face i is triangle tri_idx[i]
        return bc, vmap, {0: vmap, 1: emap, 2: tri_idx}

    # ----------------------------------------------------- manifold checks
    def check_manifold(self) -> None:
        """Raise :class:`NonManifoldError` unless the complex is an oriented manifold (ch. 8 §2).

        Surfaces: every edge in at most two triangles; windings consistent
        across interior edges (orientable, consistently oriented); every
        referenced vertex has a single fan of triangles (disk or half-disk).
        Tets: every triangle in at most two tets, on opposite sides (no
        overlapping tets); the tets around every edge form a single ring
        (closed, or open at the boundary); the tets around every referenced
        vertex form one component whose link is a sphere (χ = 2, interior) or
        a disk (χ = 1, boundary).
        """
        n = self.dim
        cof = self._top_face_cofaces
        over = np.flatnonzero(cof > 2)
        if len(over):
            name = "edge in more than two faces" if n == 2 else "triangle in more than two tets"
            raise NonManifoldError(name, self._simplices[n - 1][over])
        b = self._boundary[n]
        rowsum = np.asarray(b.sum(axis=1)).ravel()
        bad = np.flatnonzero((cof == 2) & (rowsum != 0))
        if len(bad):
            name = ("edge with inconsistent winding (non-orientable or flipped faces)" if n == 2
                    else "triangle whose two tets lie on the same side (overlapping or inverted tets)")
            raise NonManifoldError(name, self._simplices[n - 1][bad])
        # pairs of top simplices across interior (n-1)-simplices
        fi = self._face_index[n]
        m = len(fi)
        owner = np.repeat(np.arange(m), n + 1)
        local = np.tile(np.arange(n + 1), m)
        order = np.argsort(fi.ravel(), kind="stable")
        sf = fi.ravel()[order]
        first = np.flatnonzero(np.r_[True, sf[1:] != sf[:-1]])
        counts = np.diff(np.r_[first, len(sf)])
        pair_start = first[counts == 2]
        t1, t2 = owner[order][pair_start], owner[order][pair_start + 1]
        j1, j2 = local[order][pair_start], local[order][pair_start + 1]
        shared = sf[pair_start]  # (n-1)-simplex id shared by t1, t2
        top = self._simplices[n]
        if n == 3:
            self._check_rings(top, t1, t2, shared)
        self._check_vertex_links(top, t1, t2, shared)

    def _check_rings(self, top, t1, t2, shared):
        """Edge rings of tets: (tet, local edge) corners connected across shared triangles."""
        te = self.tet_edges  # (T, 6)
        tri_e = self._face_index[2][shared]  # (P, 3) global edges of the shared triangle
        loc1 = np.argmax(te[t1][:, None, :] == tri_e[:, :, None], axis=2)
        loc2 = np.argmax(te[t2][:, None, :] == tri_e[:, :, None], axis=2)
        a = (t1[:, None] * 6 + loc1).ravel()
        bnode = (t2[:, None] * 6 + loc2).ravel()
        nn = len(top) * 6
        g = sp.coo_matrix((np.ones(len(a)), (a, bnode)), shape=(nn, nn))
        _, labels = csgraph.connected_components(g, directed=False)
        n_comp = _distinct_per_group(te.ravel(), labels, self.n_edges)
        bad = np.flatnonzero(n_comp > 1)
        if len(bad):
            raise NonManifoldError("edge whose tets form more than one ring", self.edges[bad])

    def _check_vertex_links(self, top, t1, t2, shared):
        n = self.dim
        k1 = n + 1
        sh = self._simplices[n - 1][shared]  # (P, n) vertices of the shared simplex
        loc1 = np.argmax(top[t1][:, None, :] == sh[:, :, None], axis=2)
        loc2 = np.argmax(top[t2][:, None, :] == sh[:, :, None], axis=2)
        a = (t1[:, None] * k1 + loc1).ravel()
        bnode = (t2[:, None] * k1 + loc2).ravel()
        nn = len(top) * k1
        g = sp.coo_matrix((np.ones(len(a)), (a, bnode)), shape=(nn, nn))
        _, labels = csgraph.connected_components(g, directed=False)
        n_comp = _distinct_per_group(top.ravel(), labels, self.n_vertices)
        bad = np.flatnonzero(n_comp > 1)
        if len(bad):
            raise NonManifoldError("vertex whose star has more than one component (pinched vertex)", bad[:, None])
        if n == 3:
            nv = self.n_vertices
            e_v = np.bincount(self.edges.ravel(), minlength=nv)
            f_v = np.bincount(self.triangles.ravel(), minlength=nv)
            t_v = np.bincount(top.ravel(), minlength=nv)
            chi_link = e_v - f_v + t_v
            on_b = np.zeros(nv, dtype=bool)
            on_b[self.boundary_simplices(0)] = True
            want = np.where(on_b, 1, 2)
            bad = np.flatnonzero((t_v > 0) & (chi_link != want))
            if len(bad):
                raise NonManifoldError("vertex whose link is neither a sphere nor a disk", bad[:, None],
                                       f"link Euler characteristics {chi_link[bad][:8].tolist()}")

    # ------------------------------------------------------------ topology
    @cached_property
    def euler_characteristic(self) -> int:
        """χ = V − E + F (− T)."""
        c = self.counts
        return int(sum((-1) ** k * c[k] for k in range(len(c))))

    @cached_property
    def vertex_components(self) -> np.ndarray:
        """``(n,)`` connected-component label of each vertex (graph of edges)."""
        e = self.edges
        n = self.n_vertices
        g = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
        _, labels = csgraph.connected_components(g, directed=False)
        return labels

    @cached_property
    def n_components(self) -> int:
        return int(self.vertex_components.max() + 1) if self.n_vertices else 0

    @cached_property
    def boundary_components(self) -> int:
        """Number of boundary components: loops (surfaces) or closed surfaces (tets)."""
        if self.dim == 2:
            be = self.edges[self.boundary_simplices(1)]
            if len(be) == 0:
                return 0
            vs, loc = np.unique(be, return_inverse=True)
            loc = loc.reshape(-1, 2)
            g = sp.coo_matrix((np.ones(len(loc)), (loc[:, 0], loc[:, 1])), shape=(len(vs), len(vs)))
            return int(csgraph.connected_components(g, directed=False)[0])
        return int(self._boundary_surface_labels()[0])

    def _boundary_surface_labels(self):
        bt = self.boundary_simplices(2)
        if len(bt) == 0:
            return 0, bt, np.zeros(0, dtype=np.int64)
        fe = self._face_index[2][bt].ravel()
        tri = np.repeat(np.arange(len(bt)), 3)
        g = sp.coo_matrix((np.ones(len(fe)), (tri, fe)), shape=(len(bt), self.n_edges)).tocsr()
        adj = g @ g.T
        nb, labels = csgraph.connected_components(adj, directed=False)
        return nb, bt, labels

    @cached_property
    def betti_numbers(self) -> list:
        """Betti numbers ``[b0, b1, b2]`` (surfaces) or ``[b0, b1, b2, b3]`` (tets), combinatorially.

        Surfaces (orientable): ``b0`` = components, ``b2`` = closed components,
        ``b1 = b0 + b2 − χ``. Tet meshes in R³: ``b3`` = components without
        boundary (0 for embedded meshes), ``b2`` = Σ over components of
        (boundary surfaces − 1) (voids, by Alexander duality),
        ``b1 = b0 + b2 − b3 − χ`` (tunnels). Cross-check: :func:`betti_numbers_gf2`.
        """
        labels = self.vertex_components
        b0 = self.n_components
        top_comp = labels[self._simplices[self.dim][:, 0]]
        comps_with_top = np.unique(top_comp)
        chi = self.euler_characteristic
        if self.dim == 2:
            bedges = self.boundary_simplices(1)
            comps_with_bdry = np.unique(labels[self.edges[bedges, 0]])
            b2 = len(np.setdiff1d(comps_with_top, comps_with_bdry))
            return [b0, b0 + b2 - chi, b2]
        nb, bt, blabels = self._boundary_surface_labels()
        if nb:
            surf_comp = np.zeros(nb, dtype=np.int64)
            surf_comp[blabels] = labels[self.triangles[bt, 0]]
            per_comp = np.bincount(surf_comp, minlength=b0)
        else:
            per_comp = np.zeros(b0, dtype=np.int64)
        closed = [c for c in comps_with_top if per_comp[c] == 0]
        b3 = len(closed)
        b2 = int(sum(per_comp[c] - 1 for c in comps_with_top if per_comp[c] > 0))
        return [b0, b0 + b2 - b3 - chi, b2, b3]

    @cached_property
    def genus(self) -> int:
        """Surfaces: total genus Σ_c g_c, from χ_c = 2 − 2 g_c − b_c per component with faces."""
        if self.dim != 2:
            raise AttributeError("genus: surfaces only")
        labels = self.vertex_components
        nc = self.n_components
        chi = (np.bincount(labels, minlength=nc)
               - np.bincount(labels[self.edges[:, 0]], minlength=nc)
               + np.bincount(labels[self.triangles[:, 0]], minlength=nc))
        be = self.edges[self.boundary_simplices(1)]
        loops = np.zeros(nc, dtype=np.int64)
        if len(be):
            vs, loc = np.unique(be, return_inverse=True)
            loc = loc.reshape(-1, 2)
            g = sp.coo_matrix((np.ones(len(loc)), (loc[:, 0], loc[:, 1])), shape=(len(vs), len(vs)))
            nl, ll = csgraph.connected_components(g, directed=False)
            comp_of_loop = np.zeros(nl, dtype=np.int64)
            comp_of_loop[ll] = labels[vs]
            loops = np.bincount(comp_of_loop, minlength=nc)
        has_faces = np.bincount(labels[self.triangles[:, 0]], minlength=nc) > 0
        return int(np.sum(((2 - chi - loops) // 2)[has_faces]))

    @cached_property
    def isolated_vertex_count(self) -> int:
        """Vertices referenced by no top simplex."""
        used = np.zeros(self.n_vertices, dtype=bool)
        used[self._simplices[self.dim].ravel()] = True
        return int((~used).sum())

    # -------------------------------------------------------------- metric
    def hodge(self, kind: str = "circumcentric"):
        """Cached :class:`solvers.dec.hodge.HodgeStars` of this complex (``"circumcentric"`` or ``"barycentric"``)."""
        key = ("hodge", kind)
        if key not in self._hodge_cache:
            from .hodge import hodge_stars

            self._hodge_cache[key] = hodge_stars(self, kind)
        return self._hodge_cache[key]

    def __repr__(self) -> str:
        names = "VEFT"
        c = ", ".join(f"{names[k]}={v}" for k, v in enumerate(self.counts))
        return f"SimplicialComplex(dim={self.dim}, {c})"


# ----------------------------------------------------------------------------
# module helpers
# ----------------------------------------------------------------------------


def _as_3d(vertices) -> np.ndarray:
    v = np.asarray(vertices, dtype=float)
    if v.ndim != 2 or v.shape[1] not in (2, 3):
        raise ValueError("vertices must be (n, 2) or (n, 3)")
    if v.shape[1] == 2:
        v = np.concatenate([v, np.zeros((len(v), 1))], axis=1)
    return v


def _validate_top(top: np.ndarray, n: int) -> None:
    if len(top) == 0:
        raise ValueError("no simplices")
    if top.min() < 0 or top.max() >= n:
        raise ValueError(f"vertex indices out of range [0, {n})")
    s = np.sort(top, axis=1)
    rep = np.flatnonzero(np.any(s[:, 1:] == s[:, :-1], axis=1))
    if len(rep):
        raise NonManifoldError("simplex with a repeated vertex", rep[:, None])
    _, inverse = _unique_rows(s, n)
    counts = np.bincount(inverse)
    dup = np.flatnonzero(counts[inverse] > 1)
    if len(dup):
        raise NonManifoldError("duplicate simplex (input indices)", dup[:, None])


def _distinct_per_group(group: np.ndarray, labels: np.ndarray, n_groups: int) -> np.ndarray:
    """Number of distinct ``labels`` per ``group`` id; ``group`` and ``labels`` aligned."""
    base = int(labels.max()) + 1 if len(labels) else 1
    uk = np.unique(group.astype(np.int64) * base + labels)
    return np.bincount(uk // base, minlength=n_groups)
