"""Hinge stencils, the K̄ vectors, Q̄ and the per-hinge App. C gradients (course notes ch. 5 §3, §5, App. C).

Every formula taken from the notes is checked here against finite differences
or against an independent construction, because the notes have misprints.
"""

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from mesh_factory import grid_disk, icosphere, random_rotation
from solvers import curvature
from solvers import geometry as geo
from solvers import hinges as hg
from solvers import sparse_cholesky
from solvers.sparse_cholesky import available_backends


def _noisy_sphere(level=1, amp=0.1, seed=1):
    v, f = icosphere(level)
    rng = np.random.default_rng(seed)
    return v * (1 + amp * rng.standard_normal(len(v)))[:, None], f


def _jittered_grid(n=6, seed=0, amp=0.15):
    """Flat grid in z = 0 with irregular in-plane vertex positions (generic cotangents)."""
    v, f = grid_disk(n, 1.0)
    rng = np.random.default_rng(seed)
    v[:, :2] += amp / n * rng.uniform(-1, 1, (len(v), 2))
    return v, f


def _hinges(v, f):
    return hg.hinge_stencils(f, len(v))


def test_stencil_layout_matches_the_figure():
    v, f = _noisy_sphere()
    h = _hinges(v, f)
    edges, _ = geo.unique_edges(f)
    assert len(h) == len(edges)  # closed mesh: every edge is a hinge
    # T0 = (x0, x1, x2) and T1 = (x0, x3, x1) are the faces, with their winding.
    cyc = {tuple(np.roll(face, k)) for face in f.tolist() for k in range(3)}
    x0, x1, x2, x3 = h.vertices.T
    assert all((a, b, c) in cyc for a, b, c in zip(x0, x1, x2))
    assert all((a, b, c) in cyc for a, b, c in zip(x0, x3, x1))
    assert np.array_equal(np.sort(h.vertices[:, :2], axis=1), edges[h.edges])
    # the signed dihedral angle agrees with solvers.curvature
    _, theta = curvature.dihedral_angles(v, f)
    assert np.allclose(hg.hinge_geometry(v, h).theta, theta[h.edges], atol=1e-14)


def test_boundary_edges_have_no_hinge():
    v, f = grid_disk(4)
    h = _hinges(v, f)
    edges, _, counts = curvature.edge_face_incidence(f)
    assert len(h) == int((counts == 2).sum()) == 40


def test_k_vector_is_the_sum_of_the_two_edge_perpendiculars():
    """K̄ · x = t0⁽⁰⁾ + t0⁽¹⁾ with eqs. (6), (7) of ch. 5 written out literally."""
    v, f = _noisy_sphere()
    h = _hinges(v, f)
    cot = hg.hinge_cotangents(v, f, h)
    k = hg.hinge_k_vectors(cot)
    g = hg.hinge_geometry(v, h)
    c01, c02, c03, c04 = cot.T
    t0 = -c03[:, None] * g.e1 - c01[:, None] * g.e3  # eq. (6)
    t1 = -c04[:, None] * g.e2 - c02[:, None] * g.e4  # eq. (7)
    # perpendicular to e0, of length |e0|, in the triangle's plane, pointing away from x2 / x3
    for t, n, opposite in ((t0, g.n0, g.e1), (t1, g.n1, g.e2)):
        assert np.allclose(np.einsum("ij,ij->i", t, g.e0), 0, atol=1e-13)
        assert np.allclose(np.linalg.norm(t, axis=1), g.edge_length, rtol=1e-12)
        assert np.allclose(np.einsum("ij,ij->i", t, n), 0, atol=1e-13)
        assert (np.einsum("ij,ij->i", t, opposite) < 0).all()
    kx = np.einsum("hk,hkd->hd", k, g.p)
    assert np.allclose(kx, t0 + t1, atol=1e-13)
    assert np.allclose(k.sum(axis=1), 0, atol=1e-13)  # translations in the kernel
    # the notes' cos θ = −⟨t0⁽⁰⁾, t0⁽¹⁾⟩ / |e0|² (ch. 5 §3.1)
    assert np.allclose(-np.einsum("ij,ij->i", t0, t1) / g.edge_length**2, np.cos(g.theta), atol=1e-12)
    # and |K̄x| = 2|e0| sin(θ/2): the edge mean-curvature vector of eq. (13)
    assert np.allclose(np.linalg.norm(kx, axis=1), 2 * g.edge_length * np.abs(np.sin(g.theta / 2)), atol=1e-13)


def _fd_per_hinge(fun, v, h, eps=1e-6, stride=5):
    """Central differences of a per-hinge scalar function w.r.t. the stencil vertices: (rows, 4, 3)."""
    rows = np.arange(0, len(h), stride)
    out = np.zeros((len(rows), 4, 3))
    for a in range(4):
        for d in range(3):
            vp, vm = v.copy(), v.copy()
            # move the a-th stencil vertex of each sampled hinge (the stencils overlap: one at a time)
            for r, hi in enumerate(rows):
                vp[:], vm[:] = v, v
                vi = h.vertices[hi, a]
                vp[vi, d] += eps
                vm[vi, d] -= eps
                out[r, a, d] = (fun(vp)[hi] - fun(vm)[hi]) / (2 * eps)
    return rows, out


def test_dihedral_angle_gradient_matches_finite_differences():
    v, f = _noisy_sphere(level=1, amp=0.15)
    h = _hinges(v, f)
    grad = hg.dihedral_angle_gradients(hg.hinge_geometry(v, h))
    rows, fd = _fd_per_hinge(lambda x: hg.hinge_geometry(x, h).theta, v, h)
    assert np.abs(grad[rows] - fd).max() <= 1e-6 * np.abs(fd).max()
    # normal to both triangles' planes: sums to zero, no moment
    assert np.allclose(grad.sum(axis=1), 0, atol=1e-12)
    g = hg.hinge_geometry(v, h)
    moment = np.cross(g.p, grad).sum(axis=1)
    assert np.abs(moment).max() < 1e-12


def test_notes_appendix_c_dihedral_gradient_has_the_opposite_sign_of_theta():
    """App. C's ∇θ is ours negated: the notes measure θ the other way round (their ∇_{x2}θ = +|e0| n0 / 2A(T0))."""
    v, f = _noisy_sphere(level=1, amp=0.15)
    h = _hinges(v, f)
    g = hg.hinge_geometry(v, h)
    cot_now = hg.hinge_cotangents(v, f, h)
    c01, c02, c03, c04 = (c[:, None] for c in cot_now.T)
    le = g.edge_length[:, None]
    notes = np.stack([
        -(c03 * g.n0 + c04 * g.n1) / le,
        -(c01 * g.n0 + c02 * g.n1) / le,
        (c01 + c03) / le * g.n0,
        (c02 + c04) / le * g.n1,
    ], axis=1)
    assert np.allclose(notes, -hg.dihedral_angle_gradients(g), atol=1e-12)
    # the identity used there: (cot α01 + cot α03)/|e0| = |e0| / (2 A(T0))
    assert np.allclose((c01 + c03)[:, 0] / g.edge_length, g.edge_length / (2 * g.area0), rtol=1e-12)


def test_edge_area_ratio_gradient_matches_finite_differences_and_the_notes():
    v, f = _noisy_sphere(level=1, amp=0.15)
    h = _hinges(v, f)
    g = hg.hinge_geometry(v, h)
    grad = hg.edge_area_ratio_gradients(g)
    rows, fd = _fd_per_hinge(lambda x: (lambda gg: gg.edge_length**2 / gg.area)(hg.hinge_geometry(x, h)), v, h)
    assert np.abs(grad[rows] - fd).max() <= 1e-6 * np.abs(fd).max()
    # App. C with t_i the outward edge perpendiculars (|t_i| = |e_i|) and A the combined area
    t0 = -np.cross(g.n0, g.e0)
    t1 = np.cross(g.n1, g.e0)
    t_1, t_2 = np.cross(g.n0, g.e1), -np.cross(g.n1, g.e2)
    t_3, t_4 = -np.cross(g.n0, g.e3), np.cross(g.n1, g.e4)
    a = g.area[:, None]
    c = g.edge_length[:, None] ** 2 / (2 * a**2)
    notes = np.stack([-2 / a * g.e0 + c * (t_3 + t_4), 2 / a * g.e0 + c * (t_1 + t_2), c * t0, c * t1], axis=1)
    assert np.allclose(notes, grad, atol=1e-12)


def _plate_energy_rest_metric(x, v_rest, h):
    """Eq. (5) with the rest edge lengths and areas: Σ 3|ē|²/Ā (1 − cos θ)."""
    g_rest = hg.hinge_geometry(v_rest, h)
    g = hg.hinge_geometry(x, h)
    return float(np.sum(3 * g_rest.edge_length**2 / g_rest.area * g.one_minus_cos))


def _q_matrix(v, f, h):
    cot = hg.hinge_cotangents(v, f, h)
    return hg.assemble_q_matrix(h, hg.hinge_k_vectors(cot), hg.hinge_areas(v, f, h))


@pytest.mark.parametrize("angle", [0.3, 1.1, 2.0])
def test_energy_equals_quadratic_form_on_an_exact_isometry(angle):
    """Fold a flat sheet along a straight line of edges: eq. (5) = ½ xᵀ (Q̄ ⊗ I₃) x exactly (ch. 5 §3)."""
    v, f = _jittered_grid(6)
    v[:, 1] = np.round(v[:, 1] * 6) / 6  # keep the row y = 1/2 straight: fold line along edges
    v[:, 1] += np.random.default_rng(3).uniform(-0.02, 0.02, len(v)) * (np.abs(v[:, 1] - 0.5) > 1e-9)
    h = _hinges(v, f)
    q = _q_matrix(v, f, h)
    side = v[:, 1] > 0.5 + 1e-9
    rot = np.array([[1, 0, 0], [0, np.cos(angle), -np.sin(angle)], [0, np.sin(angle), np.cos(angle)]])
    x = v.copy()
    x[side] = (v[side] - [0, 0.5, 0]) @ rot.T + [0, 0.5, 0]
    R = random_rotation(5)
    x = x @ R.T + [0.3, -2.0, 1.0]  # and a rigid motion of the whole sheet
    quadratic = 0.5 * sum(float(x[:, d] @ (q @ x[:, d])) for d in range(3))
    energy = _plate_energy_rest_metric(x, v, h)
    folded = np.abs(hg.hinge_geometry(x, h).theta) > 1e-9
    assert folded.sum() == 6  # the 6 edges of the fold line
    assert energy == pytest.approx(quadratic, rel=1e-9)  # round-off of xᵀQ̄x after the translation
    g_rest = hg.hinge_geometry(v, h)
    weight = 3 * g_rest.edge_length**2 / g_rest.area
    assert energy == pytest.approx(weight[folded].sum() * (1 - np.cos(angle)), rel=1e-12)


def test_q_matrix_is_the_hessian_at_the_flat_rest_state():
    """Q̄ = ∂²E/∂z² of eq. (5) at a flat rest state (finite differences of the analytic gradient)."""
    v, f = _jittered_grid(4)
    h = _hinges(v, f)
    q = _q_matrix(v, f, h).toarray()
    n = len(v)
    g_rest = hg.hinge_geometry(v, h)
    weight = 3 * g_rest.edge_length**2 / g_rest.area

    def grad(x):  # ∇ of Σ w (1 − cos θ) = Σ w sin θ ∇θ
        g = hg.hinge_geometry(x, h)
        return hg.scatter_hinge_vectors(h, (weight * g.sin_theta)[:, None, None] * hg.dihedral_angle_gradients(g))

    eps = 1e-6
    hess_zz = np.zeros((n, n))
    hess_xz = np.zeros((n, n))
    for i in range(n):
        xp, xm = v.copy(), v.copy()
        xp[i, 2] += eps
        xm[i, 2] -= eps
        d = (grad(xp) - grad(xm)) / (2 * eps)
        hess_zz[:, i] = d[:, 2]
        hess_xz[:, i] = d[:, 0]
    assert np.abs(hess_zz - q).max() <= 1e-6 * np.abs(q).max()
    assert np.abs(hess_xz).max() <= 1e-6 * np.abs(q).max()  # in-plane and normal motions decouple


def test_q_matrix_is_symmetric_psd_with_affine_kernel_on_a_plate():
    v, f = _jittered_grid(5)
    h = _hinges(v, f)
    q = _q_matrix(v, f, h)
    assert abs(q - q.T).max() < 1e-12
    dense = q.toarray()
    assert np.linalg.eigvalsh(dense).min() > -1e-9 * np.abs(dense).max()
    for u in (np.ones(len(v)), v[:, 0], v[:, 1]):  # constants and linear functions: no bending
        assert np.abs(q @ u).max() < 1e-10 * np.abs(dense).max()


@pytest.mark.parametrize("backend", available_backends())
def test_nested_dissection_factor_solves_and_reduces_fill(backend, monkeypatch):
    """SuperLU (the fallback where cvxopt is not shipped) factorises in the given order: nested dissection
    cuts its fill; CHOLMOD orders the matrix itself. Either solves exactly."""
    monkeypatch.setattr(sparse_cholesky, "default_backend", lambda: backend)
    v, f = icosphere(3)
    h = _hinges(v, f)
    q = _q_matrix(v, f, h)
    system = (sp.identity(len(v)) + 0.02 * q).tocsc()
    order = hg.nested_dissection_order(hg.stencil_pairs(h), v, leaf_size=16)
    assert np.array_equal(np.sort(order), np.arange(len(v)))
    factor = hg.SymmetricFactor(system[order][:, order], prefer_cholmod=True)
    assert factor.backend == backend
    if backend == "SUPERLU":
        natural = hg.SymmetricFactor(system)
        assert factor.nnz < 0.6 * natural.nnz
    b = np.random.default_rng(0).standard_normal((len(v), 3))
    x = np.empty_like(b)
    x[order] = factor.solve(b[order])
    assert np.allclose(x, spla.spsolve(system, b), atol=1e-10)


def test_symmetric_factor_of_a_matrix_that_is_not_positive_definite_falls_back_to_superlu():
    """A symmetric matrix that is not positive definite is refused by CHOLMOD and factorised by SuperLU, which
    solves it; a barely positive definite one goes to CHOLMOD where it is shipped."""
    v, f = icosphere(2)
    h = _hinges(v, f)
    q = _q_matrix(v, f, h)
    shifted = (sp.identity(len(v)) * 1e-9 + q).tocsc()  # positive definite, barely
    assert hg.SymmetricFactor(shifted, prefer_cholmod=True).backend == available_backends()[0]
    assert hg.SymmetricFactor(shifted).backend == "SUPERLU"  # only on request (the fluid keeps SuperLU)
    indefinite = (q - sp.identity(len(v)) * 1e-3).tocsc()
    factor = hg.SymmetricFactor(indefinite, prefer_cholmod=True)
    assert factor.backend == "SUPERLU"
    b = indefinite @ np.random.default_rng(1).standard_normal(len(v))
    assert np.allclose(indefinite @ factor.solve(b), b, atol=1e-8)
    # on a closed mesh the stencil graph is exactly the sparsity of Q̄
    i, j = hg.stencil_pairs(h)
    pattern = sp.coo_matrix((np.ones(len(i)), (i, j)), shape=q.shape)
    pattern = ((pattern + pattern.T) != 0).astype(int) + sp.identity(len(v), dtype=int)
    assert ((pattern != 0) != (q != 0)).nnz == 0
