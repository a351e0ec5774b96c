"""Symmetric ``(3n, 3n)`` shell matrices held as their lower 3 × 3 vertex blocks on a fixed pattern — the
assembly of the linearly implicit step (:mod:`.linear_implicit`; ch. 12 §3.2) without scipy's per-substep
COO → CSR conversions, sums and products.

A matrix is ``blocks`` ``(nb, 3, 3)``: block ``k`` is ``A[3 bi_k : 3 bi_k + 3, 3 bj_k : 3 bj_k + 3]`` for the
vertex pairs ``bi_k ≥ bj_k`` of the pattern (diagonal blocks full; the upper triangle is the transpose).
Element matrices (a spring's ``(2, 2)`` vertex stencil, a hinge's ``(4, 4)``) are summed in with a scatter
matrix computed once per stencil set; a velocity filter ``S A S + (I − S)`` (pins, contact normals,
Baraff & Witkin) is a batched 3 × 3 product on the blocks touching constrained vertices; the lower
triangle goes to :class:`~solvers.sparse_cholesky.SparseCholesky` as one gather. Measured on a 40 × 40
cotton flag (2 shared cores): matrix, filter and right-hand side 2 ms per substep instead of 13 ms.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["VertexBlockPattern"]


class VertexBlockPattern:
    """The lower vertex-block pattern of symmetric ``(3n, 3n)`` matrices.

    Parameters
    ----------
    pairs : ``(i (k,), j (k,))`` vertex pairs coupled by some matrix (either order; the diagonal is always in).
    n : vertices.

    Attributes
    ----------
    bi, bj : ``(nb,)`` block rows and columns (``bi ≥ bj``), sorted by ``bi·n + bj``; ``diagonal`` ``(n,)``
    the index of block ``(i, i)``; ``lower_rows``, ``lower_cols`` ``(L,)`` the DOF lower triangle in
    column-major (CSC) order and ``lower_source`` ``(L,)`` where each entry is in ``blocks.ravel()``.
    """

    def __init__(self, pairs, n: int):
        n = int(n)
        i, j = (np.asarray(p, np.int64).ravel() for p in pairs)
        hi, lo = np.maximum(i, j), np.minimum(i, j)
        diag = np.arange(n, dtype=np.int64)
        self.keys = np.unique(np.r_[hi * n + lo, diag * (n + 1)])
        self.n = n
        self.bi, self.bj = self.keys // n, self.keys % n
        self.nb = len(self.keys)
        self.diagonal = np.searchsorted(self.keys, diag * (n + 1))
        a, b = np.meshgrid(np.arange(3), np.arange(3), indexing="ij")
        a, b = a.ravel(), b.ravel()
        rows = 3 * self.bi[:, None] + a
        cols = 3 * self.bj[:, None] + b
        src = 9 * np.arange(self.nb)[:, None] + 3 * a + b
        keep = (self.bi[:, None] != self.bj[:, None]) | (a >= b)[None, :]
        rows, cols, src = rows[keep], cols[keep], src[keep]
        order = np.argsort(cols * (3 * n) + rows, kind="stable")
        self.lower_rows, self.lower_cols, self.lower_source = rows[order], cols[order], src[order]
        self._scatters = {}
        # the full symmetric DOF matrix in CSR order, each entry's place in blocks.ravel() (an upper
        # entry is its mirror's lower one): for matvec
        rows_f = np.r_[rows, cols[rows != cols]]
        cols_f = np.r_[cols, rows[rows != cols]]
        src_f = np.r_[src, src[rows != cols]]  # A[c, r] = A[r, c]
        order = np.argsort(rows_f * (3 * n) + cols_f, kind="stable")
        self._full_source = src_f[order]
        self._full_indices = cols_f[order].astype(np.int32)
        self._full_indptr = np.searchsorted(rows_f[order], np.arange(3 * n + 1)).astype(np.int32)

    @classmethod
    def of_matrix(cls, A: sp.spmatrix) -> "VertexBlockPattern":
        """The vertex-block pattern of ``A`` ``(3n, 3n)`` (its entries' vertex pairs)."""
        coo = sp.coo_matrix(A)
        return cls((coo.row // 3, coo.col // 3), A.shape[0] // 3)

    def lower_matrix_pattern(self) -> sp.csc_matrix:
        """The DOF lower triangle as a CSC matrix of ones (to analyse a sparse Cholesky on)."""
        N = 3 * self.n
        return sp.csc_matrix((np.ones(len(self.lower_rows)), (self.lower_rows, self.lower_cols)), shape=(N, N))

    def lower_values(self, blocks: np.ndarray) -> np.ndarray:
        """The DOF lower triangle of ``blocks`` in the order of ``lower_rows`` / ``lower_cols``."""
        return blocks.reshape(-1)[self.lower_source]

    def block_index(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """Block numbers of the pairs ``(i, j)`` with ``i ≥ j`` (``-1`` where the pattern lacks them)."""
        key = np.asarray(i, np.int64) * self.n + np.asarray(j, np.int64)
        pos = np.minimum(np.searchsorted(self.keys, key), self.nb - 1)
        return np.where(self.keys[pos] == key, pos, -1)

    # --- assembly -----------------------------------------------------------------------------
    def _scatter(self, ids: np.ndarray):
        """For element stencils ``ids`` ``(k, s)``: the kept local pairs and the ``(nb, K)`` sum matrix."""
        key = (ids.shape, ids.ctypes.data)
        hit = self._scatters.get(key)
        if hit is not None and np.array_equal(hit[0], ids):
            return hit[1], hit[2]
        k, s = ids.shape
        va = np.repeat(ids[:, :, None], s, axis=2)  # (k, s, s): vertex of row a
        vb = np.repeat(ids[:, None, :], s, axis=1)
        la = np.broadcast_to(np.arange(s)[:, None], (s, s))
        keep = (va > vb) | ((va == vb) & (la == la.T)[None])
        flat = np.flatnonzero(keep.ravel())
        target = self.block_index(va.ravel()[flat], vb.ravel()[flat])
        if np.any(target < 0):
            raise ValueError("element stencils couple vertices outside the block pattern")
        G = sp.csr_matrix((np.ones(len(flat)), (target, np.arange(len(flat)))), shape=(self.nb, len(flat)))
        self._scatters[key] = (ids.copy(), flat, G)
        return flat, G

    def add_elements(self, blocks: np.ndarray, ids: np.ndarray, elements: np.ndarray, scale: float = 1.0) -> None:
        """``blocks += scale · Σ_e`` element matrices ``elements`` ``(k, 3s, 3s)`` (symmetric, vertex-major local
        DOFs) on stencils ``ids`` ``(k, s)`` — in place."""
        ids = np.asarray(ids, np.int64)
        k, s = ids.shape
        flat, G = self._scatter(ids)
        local = elements.reshape(k, s, 3, s, 3).transpose(0, 1, 3, 2, 4).reshape(k * s * s, 9)[flat]
        blocks += (scale * (G @ local)).reshape(self.nb, 3, 3)

    def add_springs(self, blocks: np.ndarray, edges: np.ndarray, spring_blocks: np.ndarray, scale: float = 1.0) -> None:
        """``blocks +=`` each edge's ``[[b, −b], [−b, b]]`` for symmetric ``spring_blocks`` ``b`` ``(k, 3, 3)`` on
        ``edges`` ``(k, 2)`` — in place; the same sum as :meth:`add_elements`, without the ``(k, 6, 6)``."""
        edges = np.asarray(edges, np.int64)
        key = ("springs", edges.shape, edges.ctypes.data)
        hit = self._scatters.get(key)
        if hit is None or not np.array_equal(hit[0], edges):
            off = self.block_index(edges.max(axis=1), edges.min(axis=1))
            if np.any(off < 0) or np.any(edges[:, 0] == edges[:, 1]):
                raise ValueError("element stencils couple vertices outside the block pattern")
            unique = len(np.unique(off)) == len(off)
            k = len(edges)
            ends = sp.csr_matrix((np.ones(2 * k), (edges.T.ravel(), np.r_[np.arange(k), np.arange(k)])),
                                 shape=(self.n, k))
            hit = (edges.copy(), off, unique, ends)
            self._scatters[key] = hit
        _, off, unique, ends = hit
        b = scale * spring_blocks
        if unique:
            blocks[off] -= b
        else:
            np.subtract.at(blocks, off, b)
        blocks[self.diagonal] += (ends @ b.reshape(len(b), 9)).reshape(self.n, 3, 3)

    def from_sparse(self, M: sp.spmatrix) -> np.ndarray:
        """``(nb, 3, 3)`` blocks of a symmetric sparse ``(3n, 3n)`` matrix (its lower blocks). Raises
        ``ValueError`` for an entry outside the pattern."""
        coo = sp.coo_matrix(M)
        r, c, v = coo.row.astype(np.int64), coo.col.astype(np.int64), coo.data
        keep = (r // 3) >= (c // 3)
        r, c, v = r[keep], c[keep], v[keep]
        target = self.block_index(r // 3, c // 3)
        if np.any(target < 0):
            raise ValueError("the matrix has entries outside the block pattern")
        flat = 9 * target + 3 * (r % 3) + c % 3
        return np.bincount(flat, weights=v, minlength=9 * self.nb).reshape(self.nb, 3, 3)

    def add_diagonal(self, blocks: np.ndarray, per_vertex: np.ndarray) -> None:
        """``blocks += diag`` of the ``(n,)`` scalars (times ``I₃``) or ``(n, 3, 3)`` blocks, in place."""
        per_vertex = np.asarray(per_vertex, float)
        if per_vertex.ndim == 1:
            per_vertex = per_vertex[:, None, None] * np.eye(3)
        blocks[self.diagonal] += per_vertex

    # --- products -------------------------------------------------------------------------------
    def matrix(self, blocks: np.ndarray) -> sp.csr_matrix:
        """The full symmetric ``(3n, 3n)`` CSR matrix of ``blocks`` (one gather, the structure kept)."""
        N = 3 * self.n
        return sp.csr_matrix((blocks.reshape(-1)[self._full_source], self._full_indices, self._full_indptr),
                             shape=(N, N))

    def matvec(self, blocks: np.ndarray, x: np.ndarray) -> np.ndarray:
        """``A x`` ``(n, 3)`` for ``x`` ``(n, 3)`` (the upper triangle as the transpose of the lower blocks)."""
        return (self.matrix(blocks) @ np.asarray(x, float).reshape(-1)).reshape(self.n, 3)

    def filtered(self, blocks: np.ndarray, filters: np.ndarray, constrained: np.ndarray,
                 in_place: bool = False) -> np.ndarray:
        """``S A S + (I − S)`` as blocks, ``S`` block diagonal with ``filters`` ``(n, 3, 3)`` (symmetric
        projections; ``I₃`` outside ``constrained``, the ``(c,)`` vertices a constraint acts on); written
        over ``blocks`` with ``in_place``."""
        out = blocks if in_place else blocks.copy()
        if len(constrained) == 0:
            return out
        hit = np.zeros(self.n, bool)
        hit[constrained] = True
        touched = np.flatnonzero(hit[self.bi] | hit[self.bj])
        out[touched] = np.einsum("kab,kbc,kcd->kad", filters[self.bi[touched]], blocks[touched],
                                 filters[self.bj[touched]])
        out[self.diagonal[constrained]] += np.eye(3) - filters[constrained]
        return out
