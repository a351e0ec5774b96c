"""Membrane energies of shells: edge springs (ch. 4 §3) and compression-safe StVK triangles (ch. 5 §6.1)."""

import numpy as np
import pytest

from mesh_factory import grid_disk, random_rotation
from solvers.shells import EdgeSpringMembrane, StVKMembrane, static_solve
from test_shells_bending import _fd_gradient, _fd_hessian, _rel

MEMBRANES = [
    ("springs", lambda v, f: EdgeSpringMembrane(v, f, 3.0)),
    ("stvk_safe", lambda v, f: StVKMembrane(v, f, 2e3, 0.3, 0.01)),
    ("stvk_plain", lambda v, f: StVKMembrane(v, f, 2e3, 0.3, 0.01, compression_safe=False)),
]


def _shapes(seed=0, n=3, amp=0.1):
    v, f = grid_disk(n, 1.0)
    rng = np.random.default_rng(seed)
    rest = v.copy()
    rest[:, 2] += 0.1 * rng.standard_normal(len(v))
    rest[:, :2] += 0.05 * rng.uniform(-1, 1, (len(v), 2))
    return rest, f, rest + amp * rng.standard_normal(rest.shape)


@pytest.mark.parametrize("name,make", MEMBRANES)
@pytest.mark.parametrize("seed,amp", [(0, 0.1), (1, 0.3)])
def test_gradient_and_hessian_match_central_differences(name, make, seed, amp):
    rest, f, x = _shapes(seed, amp=amp)
    e = make(rest, f)
    g = e.gradient(x)
    assert _rel(g, _fd_gradient(e.energy, x)) < 1e-6
    H = e.hessian(x).toarray()
    assert np.abs(H - H.T).max() <= 1e-12 * np.abs(H).max()
    assert _rel(H, _fd_hessian(e.gradient, x)) < 1e-5
    e2, g2 = e.energy_and_gradient(x)
    assert e2 == pytest.approx(e.energy(x), rel=1e-14)
    assert np.array_equal(g2, g)
    # at rest: zero energy and force; rest_hessian is the Hessian there, PSD
    assert e.energy(rest) < 1e-25 and np.abs(e.gradient(rest)).max() < 1e-12
    rh = e.rest_hessian().toarray()
    assert np.abs(rh - e.hessian(rest).toarray()).max() <= 1e-12 * np.abs(rh).max()
    assert np.linalg.eigvalsh(rh).min() > -1e-9 * np.abs(rh).max()


@pytest.mark.parametrize("name,make", MEMBRANES)
def test_rigid_invariance_and_conserved_momenta(name, make):
    rest, f, x = _shapes(2, amp=0.2)
    e = make(rest, f)
    g = e.gradient(x)
    assert np.abs(g.sum(axis=0)).max() <= 1e-12 * np.sum(np.linalg.norm(g, axis=1))
    moment = np.sum(np.linalg.norm(x, axis=1) * np.linalg.norm(g, axis=1))
    assert np.abs(np.cross(x, g).sum(axis=0)).max() <= 1e-12 * moment
    R, t = random_rotation(3), np.array([1.0, -2.0, 0.5])
    assert e.energy(x @ R.T + t) == pytest.approx(e.energy(x), rel=1e-12)


def test_edge_springs_are_the_notes_formula():
    rest, f, x = _shapes(4)
    m = EdgeSpringMembrane(rest, f, 1.0)
    k = np.linspace(1.0, 4.0, len(m.edges))
    m = EdgeSpringMembrane(rest, f, k)
    le = np.linalg.norm(x[m.edges[:, 1]] - x[m.edges[:, 0]], axis=1)
    lb = np.linalg.norm(rest[m.edges[:, 1]] - rest[m.edges[:, 0]], axis=1)
    assert m.energy(x) == pytest.approx(np.sum(k * (le - lb) ** 2), rel=1e-12)
    assert m.energy(x) == pytest.approx(np.sum(k * lb**2 * (le / lb - 1) ** 2), rel=1e-12)  # k|ē|² precomputed
    with pytest.raises(ValueError):
        EdgeSpringMembrane(rest, f, np.ones(3))


def test_stvk_small_strain_moduli_and_compression_fix_keeps_them():
    v, f = grid_disk(4, 1.0)
    E, nu, t = 3e3, 0.3, 0.02
    safe, plain = StVKMembrane(v, f, E, nu, t), StVKMembrane(v, f, E, nu, t, compression_safe=False)
    a, b = safe.rest_hessian().toarray(), plain.rest_hessian().toarray()
    assert np.abs(a - b).max() <= 1e-12 * np.abs(b).max()
    Y = E * t / (1 - nu**2)
    eps = 1e-6
    # uniaxial strain (the other direction held): ½ Y ε² per area
    x = v.copy()
    x[:, 0] *= 1 + eps
    for m in (safe, plain):
        assert m.energy(x) == pytest.approx(0.5 * Y * eps**2, rel=1e-5)
    # uniform dilation: (1 + ν) Y ε² per area
    assert safe.energy(v * (1 + eps)) == pytest.approx((1 + nu) * Y * eps**2, rel=1e-5)
    # pure shear (engineering strain γ): ½ G t γ² per area
    x = v.copy()
    x[:, 0] += eps * v[:, 1]
    G = E / (2 * (1 + nu))
    assert safe.energy(x) == pytest.approx(0.5 * G * t * eps**2, rel=1e-5)


def _triangle(height, shift=0.3):
    rest = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.2, 1.0, 0.0]])
    x = rest.copy()
    x[2] = [shift, height, 0.0]
    return rest, np.array([[0, 1, 2]]), x


def test_squashed_flat_and_inverted_triangles_are_pushed_back():
    rest, f, _ = _triangle(1.0)
    safe = StVKMembrane(rest, f, 1e3, 0.3, 0.01)
    plain = StVKMembrane(rest, f, 1e3, 0.3, 0.01, compression_safe=False)
    scale = np.abs(safe.hessian(rest).toarray()).max()  # N/m: force per metre of displacement
    # squashed flat (x2 on the edge line): finite energy; a hair above it the safe model pushes it out
    _, _, flat = _triangle(0.0)
    assert np.isfinite(safe.energy(flat)) and np.isfinite(plain.energy(flat))
    assert np.isfinite(safe.gradient(flat)).all()
    _, _, near = _triangle(1e-7)
    push_safe = -safe.gradient(near)[2, 1]
    push_plain = -plain.gradient(near)[2, 1]
    assert push_safe > 0.05 * scale  # restoring force of order the rest stiffness × 1 m
    assert abs(push_plain) < 1e-5 * scale  # plain StVK: no restoring force at collapse
    # inverted (pushed through itself in its plane): finite energy, pushed on to the mirrored rest shape
    _, _, inv = _triangle(-0.4)
    force = -safe.gradient(inv)
    assert np.isfinite(safe.energy(inv)) and force[2, 1] < 0
    # a static solve from the nearly collapsed state recovers the rest edge lengths (x0, x1 held)
    fixed = np.array([True, True, False])
    for start in (near, inv):
        x, info = static_solve(safe, start, fixed, tol=1e-9, max_iter=100)
        assert info["converged"]
        lengths = [np.linalg.norm(x[i] - x[j]) for i, j in ((0, 1), (1, 2), (2, 0))]
        rest_lengths = [np.linalg.norm(rest[i] - rest[j]) for i, j in ((0, 1), (1, 2), (2, 0))]
        assert np.allclose(lengths, rest_lengths, rtol=1e-6)
    x, info = static_solve(plain, flat, fixed, tol=1e-9, max_iter=100)
    assert abs(x[2, 1]) < 1e-12  # plain StVK stays collapsed: no force out of the line


def test_bad_input_is_refused():
    rest, f, _ = _shapes(0)
    with pytest.raises(ValueError):
        StVKMembrane(rest, f, 1e3, 0.5, 0.01)
    with pytest.raises(ValueError):
        StVKMembrane(rest[:, :2], f, 1e3, 0.3, 0.01)
    bad = rest.copy()
    bad[f[0, 1]] = bad[f[0, 0]]
    with pytest.raises(ValueError):
        EdgeSpringMembrane(bad, f, 1.0)
    with pytest.raises(ValueError):
        StVKMembrane(bad, f, 1e3, 0.3, 0.01)


def test_stvk_projected_hessian_is_positive_semidefinite_and_exact_where_the_exact_one_is():
    """``hessian(x, project=True)``: each face's block with its negative eigenvalues set to zero. On a sheet
    compressed by 30 % along x and sheared the exact Hessian is indefinite and the projected one is not; at
    rest (every block PSD) and under pure stretch they agree; each projected block differs from the exact one
    by a negative semidefinite part only (what is removed is its negative spectrum)."""
    v, f = grid_disk(4, 1.0)
    m = StVKMembrane(v, f, 3e3, 0.3, 0.02)
    squashed = v.copy()
    squashed[:, 0] *= 0.7
    squashed[:, 0] += 0.2 * v[:, 1]
    squashed[:, 2] = 0.01 * np.sin(3 * v[:, 0])
    exact, projected = m.hessian(squashed).toarray(), m.hessian(squashed, project=True).toarray()
    scale = np.abs(exact).max()
    assert np.linalg.eigvalsh(exact).min() < -1e-3 * scale
    assert np.linalg.eigvalsh(projected).min() > -1e-10 * scale
    assert np.allclose(projected, projected.T, atol=1e-12 * scale)
    assert np.linalg.eigvalsh(projected - exact).min() > -1e-10 * scale  # only negative parts were removed
    for x in (v, v * np.array([1.2, 1.1, 1.0])):
        a, b = m.hessian(x).toarray(), m.hessian(x, project=True).toarray()
        assert np.abs(a - b).max() <= 1e-9 * np.abs(a).max()
