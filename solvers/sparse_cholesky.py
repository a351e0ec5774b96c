"""Sparse Cholesky factorisation ``A = P L Lᵀ Pᵀ`` of symmetric positive definite systems that share one
sparsity pattern — the implicit shell steps (ch. 4 §4, ch. 5 §6, ch. 12 §3.2) factorise such a system
every substep.

Backend: CHOLMOD (supernodal, AMD order) from the ``cvxopt`` wheel the extension ships where a wheel
exists (Linux x64, Windows x64, macOS — whose Python 3.13 wheels need macOS 14–15); anywhere else,
or if it fails to load, scipy's SuperLU in symmetric
mode with a kept minimum-degree order. Measured on the linearly implicit system of a 40 × 40 cotton
flag (4,800 DOF, 79K nonzeros; 2 shared cores): CHOLMOD 7 ms per numeric factorisation against
SuperLU's 72 ms; 80 × 80 (19,200 DOF): 40 vs 530 ms. The symbolic analysis (AMD + supernodes, ≈ 5 ms
at 4,800 DOF) is done once per pattern and kept: a matrix whose pattern lies inside the analysed one
(``pattern=``) reuses it, its entries scattered into the analysed pattern (missing ones are zeros); one
with entries outside it is analysed anew on the union. SuperLU keeps the order of its first analysis
(each node's DOFs together, ``block_size``) for every later matrix.

Only the lower triangle of ``A`` is read (``A`` must be symmetric). A matrix that is not positive
definite raises :class:`NotPositiveDefiniteError` with the CHOLMOD backend; callers that may hand in
an indefinite matrix catch it (SuperLU factorises it without a check).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

__all__ = ["NotPositiveDefiniteError", "SparseCholesky", "available_backends", "default_backend"]

try:  # CHOLMOD as cvxopt ships it; any failure to load (missing wheel, a platform's library) → SuperLU
    from cvxopt import cholmod as _cholmod
    from cvxopt import matrix as _cvx_matrix
    from cvxopt import spmatrix as _cvx_spmatrix

    _cholmod.options["supernodal"] = 2  # always supernodal (the simplicial code is 5× slower here)
    _cholmod.options["postorder"] = True
    _HAVE_CHOLMOD = True
except Exception:  # pragma: no cover - depends on the platform's wheel
    _HAVE_CHOLMOD = False


class NotPositiveDefiniteError(ArithmeticError):
    """The matrix handed to :meth:`SparseCholesky.factor` has a non-positive pivot."""


def available_backends() -> list[str]:
    """``['CHOLMOD', 'SUPERLU']`` or ``['SUPERLU']``."""
    return (["CHOLMOD"] if _HAVE_CHOLMOD else []) + ["SUPERLU"]


def default_backend() -> str:
    return available_backends()[0]


def _lower_keys(A: sp.spmatrix) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows, columns and values of the lower triangle of ``A``, in column-major (CSC) order."""
    L = sp.tril(sp.csc_matrix(A), format="csc")
    L.sum_duplicates()
    L.sort_indices()
    cols = np.repeat(np.arange(L.shape[1], dtype=np.int64), np.diff(L.indptr))
    return L.indices.astype(np.int64), cols, L.data


class SparseCholesky:
    """Factorise a sequence of SPD ``(N, N)`` matrices of one pattern and solve with the latest factor.

    Parameters
    ----------
    pattern : optional sparse ``(N, N)`` matrix whose pattern contains that of every matrix factorised
        later (values ignored); default the first matrix's pattern. A later matrix with an entry outside
        it triggers a new analysis of the union (counted in ``analyses``).
    backend : ``'CHOLMOD'``, ``'SUPERLU'`` or ``None`` (:func:`default_backend`).
    block_size : DOFs per node kept together by SuperLU's minimum-degree order (3 for ``(n, 3)``
        positions); CHOLMOD finds its supernodes itself.

    Attributes
    ----------
    backend : the backend in use; ``analyses``, ``factorisations`` counters.
    """

    def __init__(self, pattern: sp.spmatrix | None = None, *, backend: str | None = None, block_size: int = 1):
        backend = default_backend() if backend is None else backend
        if backend not in available_backends():
            raise ValueError(f"sparse Cholesky backend {backend!r} is not available here ({available_backends()})")
        self.backend = backend
        self.block_size = int(block_size)
        self.analyses = 0
        self.factorisations = 0
        self._n = None
        self._keys = None  # (nnz,) int64 col * N + row of the analysed lower pattern, sorted
        self._C = None  # cvxopt spmatrix on the analysed pattern (its values replaced at every factor)
        self._symbolic = None
        self._numeric_ok = False
        self._order = None  # SuperLU: kept symmetric DOF order
        self._inverse = None
        self._lu = None
        if pattern is not None:
            self._analyse(*_lower_keys(pattern)[:2], pattern.shape[0])

    # --- analysis -----------------------------------------------------------------------------
    def _analyse(self, rows, cols, n):
        self._n = int(n)
        keys = np.unique(cols * n + rows)
        diag = np.arange(n, dtype=np.int64) * (n + 1)  # the diagonal always belongs (pivots)
        self._keys = np.union1d(keys, diag)
        self.analyses += 1
        if self.backend == "CHOLMOD":
            r = (self._keys % n).astype(np.int64)
            c = (self._keys // n).astype(np.int64)
            vals = np.where(r == c, 1.0, 0.0)
            self._C = _cvx_spmatrix(_cvx_matrix(vals), _cvx_matrix(r, tc="i"), _cvx_matrix(c, tc="i"), (n, n))
            if len(self._C.V) != len(self._keys):  # cvxopt keeps explicit zeros (tested)
                raise RuntimeError("cvxopt dropped entries of the analysed pattern")
            self._symbolic = _cholmod.symbolic(self._C, uplo="L")
        else:
            self._order = self._minimum_degree_order(self._keys, n)
            self._inverse = np.argsort(self._order)

    def _minimum_degree_order(self, keys, n):
        """SuperLU's minimum degree on the node graph of the pattern, each node's DOFs kept together."""
        bs = self.block_size if n % self.block_size == 0 else 1
        nodes = n // bs
        r, c = keys % n // bs, keys // n // bs
        graph = sp.csc_matrix((np.ones(2 * len(r)), (np.r_[r, c], np.r_[c, r])), shape=(nodes, nodes))
        graph = graph + sp.identity(nodes, format="csc") * (abs(graph).sum() + 1.0)  # nonsingular, same pattern
        perm = spla.splu(graph, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                         options={"SymmetricMode": True}).perm_c
        node_order = np.argsort(perm)
        return (bs * node_order[:, None] + np.arange(bs)).ravel()

    # --- factor and solve ---------------------------------------------------------------------
    def factor(self, A: sp.spmatrix) -> "SparseCholesky":
        """Factorise the SPD ``A`` ``(N, N)`` (its lower triangle). Raises :class:`NotPositiveDefiniteError`
        (CHOLMOD) if a pivot is not positive; the previous factor is then gone."""
        n = A.shape[0]
        if A.shape != (n, n):
            raise ValueError("the matrix must be square")
        rows, cols, vals = _lower_keys(A)
        if not np.all(np.isfinite(vals)):
            raise NotPositiveDefiniteError("the matrix has NaN or infinite entries")
        keys = cols * n + rows
        if self._keys is None or self._n != n:
            self._analyse(rows, cols, n)
        self._numeric_ok = False
        if self.backend == "CHOLMOD":
            pos = np.minimum(np.searchsorted(self._keys, keys), len(self._keys) - 1)
            if len(keys) and not np.array_equal(self._keys[pos], keys):  # entries outside: analyse the union
                old = self._keys
                self._analyse(np.r_[old % n, rows], np.r_[old // n, cols], n)
                pos = np.searchsorted(self._keys, keys)
            values = np.zeros(len(self._keys))
            values[pos] = vals
            self._C.V = _cvx_matrix(values)  # a copy into cvxopt's own array (C.V reads back a copy too)
            try:
                _cholmod.numeric(self._C, self._symbolic)
            except ArithmeticError as exc:
                raise NotPositiveDefiniteError(f"the matrix is not positive definite (CHOLMOD pivot {exc})") from None
        else:
            full = sp.csc_matrix(A)
            full = sp.tril(full) + sp.tril(full, -1).T  # symmetric from the lower triangle, as CHOLMOD reads it
            Ap = sp.csc_matrix(full[self._order][:, self._order])
            self._lu = spla.splu(Ap, permc_spec="NATURAL", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
        self._numeric_ok = True
        self.factorisations += 1
        return self

    def lower_keys(self) -> tuple[np.ndarray, np.ndarray]:
        """``(rows, cols)`` of the analysed lower triangle in the order :meth:`factor_values` takes."""
        return self._keys % self._n, self._keys // self._n

    def factor_values(self, values: np.ndarray) -> "SparseCholesky":
        """Factorise the SPD matrix whose lower triangle is ``values`` on the analysed pattern, in the order
        of :meth:`lower_keys` (column-major) — no conversion of a scipy matrix. Raises
        :class:`NotPositiveDefiniteError` like :meth:`factor`."""
        values = np.asarray(values, float)
        if self._keys is None or values.shape != self._keys.shape:
            raise ValueError("the values must match the analysed pattern (lower_keys())")
        if not np.all(np.isfinite(values)):
            raise NotPositiveDefiniteError("the matrix has NaN or infinite entries")
        self._numeric_ok = False
        if self.backend == "CHOLMOD":
            self._C.V = _cvx_matrix(values)
            try:
                _cholmod.numeric(self._C, self._symbolic)
            except ArithmeticError as exc:
                raise NotPositiveDefiniteError(f"the matrix is not positive definite (CHOLMOD pivot {exc})") from None
        else:
            n = self._n
            rows, cols = self._keys % n, self._keys // n
            lower = sp.csc_matrix((values, (rows, cols)), shape=(n, n))
            full = lower + sp.tril(lower, -1).T
            self._lu = spla.splu(sp.csc_matrix(full[self._order][:, self._order]), permc_spec="NATURAL",
                                 diag_pivot_thresh=0.0, options={"SymmetricMode": True})
        self._numeric_ok = True
        self.factorisations += 1
        return self

    def solve(self, b: np.ndarray) -> np.ndarray:
        """``A⁻¹ b`` for ``b`` ``(N,)`` or ``(N, k)`` with the latest factor."""
        if not self._numeric_ok:
            raise RuntimeError("no factor: call factor() first (or the last one failed)")
        b = np.asarray(b, float)
        if b.shape[0] != self._n:
            raise ValueError(f"right-hand side has {b.shape[0]} rows, the matrix {self._n}")
        if self.backend == "CHOLMOD":
            X = _cvx_matrix(np.array(b.reshape(self._n, -1), dtype=float, order="F"))
            _cholmod.solve(self._symbolic, X)
            out = np.array(X)
            return out[:, 0] if b.ndim == 1 else out
        return self._lu.solve(np.ascontiguousarray(b[self._order]))[self._inverse]
