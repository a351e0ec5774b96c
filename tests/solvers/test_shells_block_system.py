"""The vertex-block matrices of the linearly implicit step (solvers/shells/block_system.py): element
assembly, the full matrix, products, the lower triangle for the Cholesky and the velocity filter
``S A S + (I − S)`` all equal scipy's sparse algebra on the same matrices, to round-off."""

import numpy as np
import pytest
import scipy.sparse as sp

from mesh_factory import sheet
from solvers.hinges import hinge_stencils
from solvers.shells.block_system import VertexBlockPattern
from solvers.shells.forces import _stencil_matrix


@pytest.fixture
def hinge_system():
    v, f = sheet(7, 1.0)
    n = len(v)
    st = hinge_stencils(f, n).vertices
    pattern = VertexBlockPattern((np.r_[f[:, [0, 1, 2]].ravel(), st[:, [0, 0, 0, 1, 1, 2]].ravel()],
                                  np.r_[f[:, [1, 2, 0]].ravel(), st[:, [1, 2, 3, 2, 3, 3]].ravel()]), n)
    rng = np.random.default_rng(0)
    E = rng.standard_normal((len(st), 12, 12))
    E = E + E.transpose(0, 2, 1)
    blocks = np.zeros((pattern.nb, 3, 3))
    pattern.add_elements(blocks, st, E)
    return pattern, blocks, _stencil_matrix(E, st, n), rng


def test_assembly_products_and_lower_triangle_match_scipy(hinge_system):
    pattern, blocks, M, rng = hinge_system
    scale = 1e-13 * abs(M).max()
    assert abs(pattern.matrix(blocks) - M).max() <= scale
    x = rng.standard_normal((pattern.n, 3))
    assert np.abs(pattern.matvec(blocks, x).ravel() - M @ x.ravel()).max() <= 1e-13 * np.abs(M @ x.ravel()).max()
    assert np.abs(pattern.from_sparse(M) - blocks).max() <= scale
    lower = sp.csc_matrix((pattern.lower_values(blocks), (pattern.lower_rows, pattern.lower_cols)), shape=M.shape)
    assert abs(lower - sp.tril(M)).max() <= scale
    # the same stencils in a new array (the scatter is cached by array): adding the elements again doubles
    v, f = sheet(7, 1.0)
    st = hinge_stencils(f, len(v)).vertices.copy()
    twice = blocks.copy()
    pattern.add_elements(twice, st, pattern_elements(M, st))
    assert abs(pattern.matrix(twice) - 2 * M).max() <= 2 * scale


def pattern_elements(M, st):
    """The element matrices that assembled ``M`` are not kept; rebuild them from the fixture's seed."""
    rng = np.random.default_rng(0)
    E = rng.standard_normal((len(st), 12, 12))
    return E + E.transpose(0, 2, 1)


def test_springs_add_as_their_six_by_six_elements(hinge_system):
    pattern, blocks, M, rng = hinge_system
    v, f = sheet(7, 1.0)
    edges = np.unique(np.sort(np.r_[f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]], axis=1), axis=0)[:, ::-1].copy()
    B = rng.standard_normal((len(edges), 3, 3))
    B = B + B.transpose(0, 2, 1)
    via_elements = np.zeros_like(blocks)
    pattern.add_elements(via_elements, edges, np.concatenate([np.concatenate([B, -B], 2), np.concatenate([-B, B], 2)], 1))
    direct = np.zeros_like(blocks)
    pattern.add_springs(direct, edges, B, scale=2.0)
    pattern.add_springs(direct, edges, B, scale=-1.0)  # cached second call
    assert np.abs(direct - via_elements).max() <= 1e-13 * np.abs(B).max()
    twice = np.zeros_like(blocks)
    pattern.add_springs(twice, np.r_[edges, edges], np.r_[B, B])  # repeated edges add up
    assert np.abs(twice - 2 * via_elements).max() <= 1e-13 * np.abs(B).max()


def test_filter_equals_the_sparse_product(hinge_system):
    """Pinned vertices (S = 0), contact normals (S = I − nnᵀ) and the rest (S = I); the same written over the
    input blocks (``in_place``)."""
    pattern, blocks, M, rng = hinge_system
    n = pattern.n
    filters = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
    pins = np.array([0, 1, 2])
    contact = np.array([20, 21, 30])
    normal = rng.standard_normal((3, 3))
    normal /= np.linalg.norm(normal, axis=1)[:, None]
    filters[pins] = 0.0
    filters[contact] = np.eye(3) - normal[:, :, None] * normal[:, None, :]
    S = sp.block_diag(list(filters), format="csr")
    expected = S @ M @ S + (sp.identity(3 * n) - S)
    got = pattern.matrix(pattern.filtered(blocks, filters, np.r_[pins, contact]))
    assert abs(got - expected).max() <= 1e-13 * abs(M).max()
    assert np.array_equal(pattern.filtered(blocks, filters, np.zeros(0, np.int64)), blocks)
    overwritten = blocks.copy()
    same = pattern.filtered(overwritten, filters, np.r_[pins, contact], in_place=True)
    assert same is overwritten and np.array_equal(pattern.matrix(same).toarray(), got.toarray())


def test_entries_outside_the_pattern_are_refused(hinge_system):
    pattern, blocks, M, rng = hinge_system
    far = sp.csr_matrix(([1.0], ([0], [3 * (pattern.n - 1)])), shape=M.shape)
    with pytest.raises(ValueError, match="outside the block pattern"):
        pattern.from_sparse(far + far.T)
    with pytest.raises(ValueError, match="outside the block pattern"):
        pattern.add_elements(np.zeros_like(blocks), np.array([[0, pattern.n - 1]]), np.ones((1, 6, 6)))
    assert pattern.block_index(np.array([pattern.n - 1]), np.array([0]))[0] == -1
