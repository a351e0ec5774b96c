"""The sparse Cholesky of solvers/sparse_cholesky.py: exact solves with either backend, one analysis per
pattern (kept for matrices inside it, redone on the union for one outside it), a clear error for a matrix
that is not positive definite, and CHOLMOD present where the extension ships its wheel."""

import platform
import sys

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from mesh_factory import sheet
from solvers.sparse_cholesky import NotPositiveDefiniteError, SparseCholesky, available_backends, default_backend

BACKENDS = available_backends()


def _grid_system(n=12, shift=1.0, seed=0):
    """``(3N, 3N)`` SPD: a cotan-like vertex graph of an ``n × n`` sheet ⊗ random SPD 3 × 3 blocks + shift."""
    v, f = sheet(n, 1.0)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    rng = np.random.default_rng(seed)
    N = len(v)
    rows, cols, vals = [], [], []
    for a, b in np.unique(np.sort(e, axis=1), axis=0):
        B = rng.standard_normal((3, 3))
        blk = B @ B.T
        for i, j, s in ((a, a, 1), (b, b, 1), (a, b, -1), (b, a, -1)):
            r = 3 * i + np.arange(3)
            c = 3 * j + np.arange(3)
            rows.append(np.repeat(r, 3)); cols.append(np.tile(c, 3)); vals.append(s * blk.ravel())
    A = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(3 * N, 3 * N))
    return sp.csr_matrix(A + shift * sp.identity(3 * N))


@pytest.mark.parametrize("backend", BACKENDS)
def test_solves_match_a_direct_solve(backend):
    A = _grid_system()
    rng = np.random.default_rng(3)
    b = rng.standard_normal(A.shape[0])
    B = rng.standard_normal((A.shape[0], 4))
    chol = SparseCholesky(backend=backend, block_size=3).factor(A)
    ref = spla.spsolve(sp.csc_matrix(A), b)
    assert np.abs(chol.solve(b) - ref).max() <= 1e-10 * np.abs(ref).max()
    assert chol.solve(B).shape == B.shape
    assert np.allclose(A @ chol.solve(B), B, rtol=0, atol=1e-10)


@pytest.mark.parametrize("backend", BACKENDS)
def test_one_analysis_per_pattern(backend):
    """New values, a sub-pattern (entries dropped) and a scaled matrix reuse the analysis; a matrix with
    entries outside it is analysed on the union and still solves exactly; only the lower triangle is read."""
    A = _grid_system()
    chol = SparseCholesky(A, backend=backend, block_size=3)
    assert chol.analyses == 1
    rng = np.random.default_rng(5)
    b = rng.standard_normal(A.shape[0])
    for seed in range(4):
        M = _grid_system(seed=seed, shift=0.5 + seed)
        assert np.allclose(M @ chol.factor(M).solve(b), b, atol=1e-10)
    sub = sp.csr_matrix(sp.diags(A.diagonal()))  # a sub-pattern
    assert np.allclose(sub @ chol.factor(sub).solve(b), b, atol=1e-12)
    assert chol.analyses == 1 and chol.factorisations == 5
    outside = sp.csr_matrix(A + 0.1 * (sp.eye(A.shape[0], k=40) + sp.eye(A.shape[0], k=-40)))  # new couplings
    y = chol.factor(outside).solve(b)
    assert np.allclose(outside @ y, b, atol=1e-10)
    assert chol.analyses == (2 if backend == "CHOLMOD" else 1)  # SuperLU keeps its first order
    upper_garbage = sp.csr_matrix(sp.tril(A) + sp.triu(A, 1) * 7.0)
    assert np.allclose(A @ chol.factor(upper_garbage).solve(b), b, atol=1e-10)


@pytest.mark.skipif("CHOLMOD" not in BACKENDS, reason="CHOLMOD (cvxopt) is not shipped for this platform")
def test_not_positive_definite_is_reported_and_the_next_factor_works():
    A = _grid_system()
    chol = SparseCholesky(A, backend="CHOLMOD")
    bad = sp.csr_matrix(A - 50.0 * sp.identity(A.shape[0]))
    with pytest.raises(NotPositiveDefiniteError, match="not positive definite"):
        chol.factor(bad)
    with pytest.raises(RuntimeError, match="no factor"):
        chol.solve(np.ones(A.shape[0]))
    nan = A.copy()
    nan.data[0] = np.nan
    with pytest.raises(NotPositiveDefiniteError, match="NaN"):
        chol.factor(nan)
    b = np.ones(A.shape[0])
    assert np.allclose(A @ chol.factor(A).solve(b), b, atol=1e-10)


def test_bad_arguments():
    with pytest.raises(ValueError, match="not available"):
        SparseCholesky(backend="PARDISO")
    chol = SparseCholesky().factor(sp.identity(6, format="csr"))
    with pytest.raises(ValueError, match="rows"):
        chol.solve(np.ones(5))


def test_cholmod_is_the_default_where_the_extension_ships_it():
    """The manifest bundles cvxopt (CHOLMOD) for Linux x64 and Windows x64, and for macOS (Python 3.11 from
    macOS 11, Python 3.13 from macOS 14–15): there it must load and be used."""
    shipped = ((sys.platform.startswith("linux") or sys.platform == "win32")
               and platform.machine().lower() in ("x86_64", "amd64")) or (
        sys.platform == "darwin" and (sys.version_info[:2] == (3, 11) or int(platform.mac_ver()[0].split(".")[0]) >= 15))
    if not shipped:
        pytest.skip("no cvxopt wheel is shipped for this platform: SuperLU is the backend there")
    assert default_backend() == "CHOLMOD"


def test_the_implicit_solver_factor_falls_back_to_lu_for_an_indefinite_jacobian():
    """An exact shell Jacobian can be indefinite (compressed springs, the cubic term): the Newmark solver's
    factor then comes from SuperLU, and still solves."""
    from solvers.shells.integrators import _factor

    A = _grid_system()
    indefinite = sp.csr_matrix(A - 3.0 * sp.identity(A.shape[0]))
    eig = np.linalg.eigvalsh(indefinite.toarray())
    assert eig.min() < 0 < eig.max()
    b = np.random.default_rng(2).standard_normal(A.shape[0])
    solve = _factor(indefinite, None, symmetric=False, cholesky=SparseCholesky(block_size=3))
    assert np.allclose(indefinite @ solve(b), b, atol=1e-8)
    spd_solve = _factor(A, None, symmetric=True, cholesky=SparseCholesky(block_size=3))
    assert np.allclose(A @ spd_solve(b), b, atol=1e-10)
