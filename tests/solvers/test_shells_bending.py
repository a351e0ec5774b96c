"""Hinge bending energies of shells: discrete shells (ch. 4 eq. 2) and cubic shells / IBM (ch. 5 §3, §5).

Every formula is checked against finite differences or a closed form, because
the notes have misprints (the §5 / App. A coefficient k̄ among them).
"""

import numpy as np
import pytest
import scipy.sparse as sp

from mesh_factory import grid_disk, grid_rectangle, icosphere, random_rotation
from solvers import hinges as hg
from solvers.shells import CubicShellBending, DiscreteShellBending, ShellEnergy, EdgeSpringMembrane
from solvers.shells.bending import dihedral_angle_hessians, wrap_angle

MODELS = [
    ("DS", lambda v, f, k=0.7: DiscreteShellBending(v, f, k)),
    ("CS", lambda v, f, k=0.7: CubicShellBending(v, f, k)),
    ("CS_COURSE", lambda v, f, k=0.7: CubicShellBending(v, f, k, plate_matrix="COURSE")),
]


def _random_shapes(seed=0, n=4, rest_amp=0.15, amp=0.06):
    """A curved, irregular rest shape and a current shape near it (grid of (n+1)² vertices)."""
    v, f = grid_disk(n, 1.0)
    rng = np.random.default_rng(seed)
    rest = v.copy()
    rest[:, :2] += 0.2 / n * rng.uniform(-1, 1, (len(v), 2))
    rest[:, 2] += rest_amp * rng.standard_normal(len(v))
    x = rest + amp * rng.standard_normal(rest.shape)
    return rest, f, x


def _fd_gradient(energy, x, h=1e-6):
    g = np.zeros_like(x)
    for i in range(len(x)):
        for k in range(3):
            xp, xm = x.copy(), x.copy()
            xp[i, k] += h
            xm[i, k] -= h
            g[i, k] = (energy(xp) - energy(xm)) / (2 * h)
    return g


def _fd_hessian(gradient, x, h=1e-6):
    n = x.size
    out = np.zeros((n, n))
    for j in range(n):
        xp, xm = x.ravel().copy(), x.ravel().copy()
        xp[j] += h
        xm[j] -= h
        out[:, j] = (gradient(xp.reshape(-1, 3)) - gradient(xm.reshape(-1, 3))).ravel() / (2 * h)
    return out


def _rel(a, b):
    return np.abs(a - b).max() / np.abs(b).max()


@pytest.mark.parametrize("name,make", MODELS)
@pytest.mark.parametrize("seed", [0, 1])
def test_gradient_and_hessian_match_central_differences(name, make, seed):
    rest, f, x = _random_shapes(seed)
    e = make(rest, f)
    g = e.gradient(x)
    assert _rel(g, _fd_gradient(e.energy, x)) < 1e-6
    H = e.hessian(x)
    assert isinstance(H, sp.csr_matrix) and H.shape == (3 * len(x), 3 * len(x))
    Hd = H.toarray()
    assert np.abs(Hd - Hd.T).max() <= 1e-12 * np.abs(Hd).max()
    assert _rel(Hd, _fd_hessian(e.gradient, x)) < 1e-5
    e2, g2 = e.energy_and_gradient(x)
    assert e2 == pytest.approx(e.energy(x), rel=1e-13, abs=1e-13)
    assert np.allclose(g2, g, rtol=0, atol=1e-13 * np.abs(g).max())


@pytest.mark.parametrize("name,make", MODELS)
def test_rigid_invariance_and_conserved_momenta(name, make):
    rest, f, x = _random_shapes(3)
    e = make(rest, f)
    g = e.gradient(x)
    scale = np.sum(np.linalg.norm(g, axis=1))
    assert np.abs(g.sum(axis=0)).max() <= 1e-12 * scale  # Σ ∇_i E = 0
    moment_scale = np.sum(np.linalg.norm(x, axis=1) * np.linalg.norm(g, axis=1))
    assert np.abs(np.cross(x, g).sum(axis=0)).max() <= 1e-12 * moment_scale  # Σ x_i × ∇_i E = 0
    R, t = random_rotation(5), np.array([0.3, -1.2, 2.0])
    assert e.energy(x @ R.T + t) == pytest.approx(e.energy(x), rel=1e-12)
    assert np.allclose(e.gradient(x @ R.T + t), g @ R.T, atol=1e-11 * np.abs(g).max())


@pytest.mark.parametrize("name,make", MODELS)
def test_bending_is_scale_invariant(name, make):
    rest, f, x = _random_shapes(4)
    e1 = make(rest, f).energy(x)
    e2 = make(2.7 * rest, f).energy(2.7 * x)
    assert e2 == pytest.approx(e1, rel=1e-12)


def test_fast_kernel_equals_per_hinge_formula_and_angle_gradients_are_exact():
    rest, f, x = _random_shapes(6)
    ds = DiscreteShellBending(rest, f, 1.3)
    theta, grad, ids = ds.hinge_angle_gradients(x)
    assert np.allclose(ds.hinge_angles(x), theta, atol=1e-14)
    d = wrap_angle(theta - ds.rest_angles)
    ref = hg.scatter_hinge_vectors(ds.hinges, (2 * ds.rest_weights * d)[:, None, None] * grad)
    assert np.abs(ds.gradient(x) - ref).max() <= 1e-12 * np.abs(ref).max()
    # ∇θ against finite differences of θ, hinge by hinge
    h = 1e-6
    for e_idx in range(0, len(theta), 7):
        for a in range(4):
            for k in range(3):
                yp, ym = x.copy(), x.copy()
                yp[ids[e_idx, a], k] += h
                ym[ids[e_idx, a], k] -= h
                fd = (ds.hinge_angles(yp)[e_idx] - ds.hinge_angles(ym)[e_idx]) / (2 * h)
                assert fd == pytest.approx(grad[e_idx, a, k], abs=1e-7)
    # atan2 Hessian route gives the same θ and ∇θ
    th2, g2, _ = dihedral_angle_hessians(x, ids)
    assert np.allclose(th2, theta, atol=1e-14)
    assert np.allclose(g2, grad, atol=1e-12 * np.abs(grad).max())


def test_discrete_shell_energy_is_eq_2_with_h_bar_a_sixth_of_the_heights():
    rest, f, x = _random_shapes(7)
    ds = DiscreteShellBending(rest, f, 0.9)
    g = hg.hinge_geometry(rest, ds.hinges)
    heights = 2 * g.area0 / g.edge_length + 2 * g.area1 / g.edge_length
    h_bar = heights / 6.0  # "a third of the average of the heights"
    theta = hg.hinge_geometry(x, ds.hinges).theta
    expected = np.sum(0.9 * (theta - g.theta) ** 2 * g.edge_length / h_bar)
    assert ds.energy(x) == pytest.approx(expected, rel=1e-12)
    assert ds.energy(rest) < 1e-25


def test_hinge_angles_are_robust_near_zero_and_pi():
    # one hinge, wing x3 rotated about the edge (x-axis) to angle phi
    def hinge(phi):
        return np.array([[0, 0, 0], [1, 0, 0], [0.4, 1, 0], [0.6, -np.cos(phi), np.sin(phi)]], float)

    f = np.array([[0, 1, 2], [0, 3, 1]])
    ds = DiscreteShellBending(hinge(0.0), f, 1.0)
    for phi in (0.0, 1e-9, -1e-9, np.pi - 1e-9, -np.pi + 1e-9):
        th = ds.hinge_angles(hinge(phi))[0]
        assert abs(abs(th) - abs(phi)) < 1e-12
    # rest angle near π: the energy is continuous through the ±π wrap
    ds.set_rest_angles(np.array([np.pi - 0.05]))
    th_a = ds.hinge_angles(hinge(np.pi - 1e-7))[0]
    sgn = np.sign(th_a)
    ds.set_rest_angles(np.array([sgn * (np.pi - 0.05)]))
    e_a = ds.energy(hinge(np.pi - 1e-7))
    e_b = ds.energy(hinge(-np.pi + 1e-7))  # past the fold: θ jumps by 2π, the energy does not
    assert np.isfinite(e_a) and np.isfinite(e_b)
    assert abs(e_a - e_b) < 1e-5 * e_a
    g = ds.gradient(hinge(-np.pi + 1e-7))
    assert np.isfinite(g).all()


def _rolled_sheet(n, radius):
    """Unit sheet with n vertices per side rolled along x onto a cylinder, vertices at arc length."""
    v, f = grid_disk(n - 1, 1.0)
    s = v[:, 0]
    x = np.stack([radius * np.sin(s / radius), v[:, 1], radius * (1 - np.cos(s / radius))], axis=1)
    return v, f, x


@pytest.mark.parametrize("n", [5, 11, 21])
def test_rolled_cylinder_closed_forms(n):
    r = 1 / np.pi
    v, f, x = _rolled_sheet(n, r)
    ds = DiscreteShellBending(v, f, 1.0)  # Σ K_θ θ² 3|ē|²/Ā, K_θ = 1
    E = ds.energy(x)
    assert E == pytest.approx(3 * (n - 2) / ((n - 1) * r**2), rel=1e-12)
    theta = np.pi / (n - 1)
    assert np.sort(np.abs(ds.hinge_angles(x)))[-1] == pytest.approx(theta, rel=1e-12)
    ibm = CubicShellBending(v, f, 1.0)  # flat rest: ½ xᵀQ̄x
    assert ibm.is_plate
    e_ibm = ibm.energy(x)
    q = hg.assemble_q_matrix(ibm.hinges, ibm.k_vectors, ibm.rest_areas, 1.0)
    assert e_ibm == pytest.approx(0.5 * np.sum(x * (q @ x)), rel=1e-9)  # ½xᵀQ̄x (with its cancellation)
    kx = np.einsum("hk,hkd->hd", ibm.k_vectors, x[ibm.hinges.vertices])
    assert e_ibm == pytest.approx(np.sum(1.5 / ibm.rest_areas * np.sum(kx * kx, axis=1)), rel=1e-13)
    assert e_ibm / (0.5 * E) == pytest.approx(np.sinc(theta / (2 * np.pi)) ** 4, rel=1e-12)  # sinc⁴(θ/2)
    # the notes' eq. (4): ½ Σ 3|ē|²/Ā (2 sin(θ/2))² — about half of E
    g = hg.hinge_geometry(x, ds.hinges)
    eq4 = 0.5 * np.sum(3 * ds.rest_edge_lengths**2 / ds.rest_areas * (2 * np.sin(g.theta / 2)) ** 2)
    assert eq4 / E == pytest.approx(0.5 * np.sinc(theta / (2 * np.pi)) ** 2, rel=1e-12)
    assert 0.45 < eq4 / E <= 0.5


def test_q_matrix_kernel_psd_and_nullity_3_on_a_flat_sheet():
    v, f = grid_disk(5, 1.0)
    rng = np.random.default_rng(2)
    v[:, :2] += 0.03 * rng.uniform(-1, 1, (len(v), 2))
    cs = CubicShellBending(v, f, 1.0)
    q = cs.plate_q
    ref = hg.assemble_q_matrix(cs.hinges, cs.k_vectors, cs.rest_areas, 1.0)
    assert np.abs((q - ref).toarray()).max() <= 1e-12 * np.abs(ref.toarray()).max()  # Q̄_θ̄ = Q̄ for plates
    scale = np.abs(q).max()
    for fn in (np.ones(len(v)), v[:, 0], v[:, 1], 2 * v[:, 0] - 3 * v[:, 1] + 1):
        assert np.abs(q @ fn).max() <= 1e-12 * scale * np.abs(fn).max() * 10
    ev = np.linalg.eigvalsh(q.toarray())
    assert ev.min() > -1e-10 * ev.max()
    assert int(np.sum(ev < 1e-9 * ev.max())) == 3
    # rest_hessian is Q̄ ⊗ I3 (vertex-major) and the exact Hessian for plates
    rh = cs.rest_hessian()
    assert np.abs((rh - sp.kron(q, sp.identity(3))).toarray()).max() == 0.0
    x = v + 0.1 * rng.standard_normal(v.shape)
    assert np.abs((cs.hessian(x) - rh).toarray()).max() == 0.0


def _folded_strip(angles, h=0.25, width=0.5, ny=3):
    """Isometric family: a strip whose generator lines (along y) carry fold angles ``angles``.

    The cross-section is a polyline of segments of length h in the xz-plane turning by the
    given angles; every quad is planar, so all members are isometric to each other.
    """
    nx = len(angles) + 2
    heading = np.concatenate([[0.0], np.cumsum(angles)])
    pts = np.concatenate([[[0.0, 0.0]], np.cumsum(h * np.stack([np.cos(heading), np.sin(heading)], 1), axis=0)])
    v, f = grid_rectangle(nx, ny, h * (nx - 1), width)
    ix = np.arange(nx).repeat(ny)
    x = np.stack([pts[ix, 0], v[:, 1], pts[ix, 1]], axis=1)
    return x, f


def test_cubic_energy_is_exact_on_isometric_deformations():
    rest_angles = np.array([0.5, -0.3, 0.9, 0.2])
    rest, f = _folded_strip(rest_angles)
    cs = CubicShellBending(rest, f, 1.7)
    course = CubicShellBending(rest, f, 1.7, plate_matrix="COURSE")
    assert not cs.is_plate
    w = 3 * 1.7 * cs.rest_edge_lengths**2 / cs.rest_areas
    assert abs(cs.energy(rest)) < 1e-12 * np.sum(w)
    R, t = random_rotation(1), np.array([1.0, 2.0, -0.5])
    for angles in (rest_angles + 0.2, -rest_angles, np.array([1.2, 0.1, -0.7, 2.5])):
        x, _ = _folded_strip(angles)
        x = x @ R.T + t
        theta = cs.hinge_angles(x)
        exact = np.sum(w * (1 - np.cos(theta - cs.rest_angles)))  # eq. (5)
        assert cs.energy(x) == pytest.approx(exact, rel=1e-12, abs=1e-12 * np.sum(w))
        lit = np.sum(w * (1 - np.cos(theta) - np.sin(theta) * np.sin(cs.rest_angles)))
        assert course.energy(x) == pytest.approx(lit, rel=1e-12, abs=1e-12 * np.sum(w))


def test_rest_shape_is_an_isometric_equilibrium_only_with_the_cos_weighted_plate_part():
    # one hinge folded by θ̄ = π/4; isometric family = rotating the wing x3 about the edge
    tb = np.pi / 4

    def hinge(phi):
        return np.array([[0, 0, 0], [1, 0, 0], [0.3, 1, 0], [0.6, -np.cos(phi), -np.sin(phi)]], float)

    f = np.array([[0, 1, 2], [0, 3, 1]])
    rest = hinge(tb)
    cs = CubicShellBending(rest, f, 1.0)
    course = CubicShellBending(rest, f, 1.0, plate_matrix="COURSE")
    assert abs(abs(cs.rest_angles[0]) - tb) < 1e-12
    from scipy.optimize import minimize_scalar

    opts = dict(bounds=(0.0, 1.5), method="bounded", options={"xatol": 1e-10})
    phi_cs = minimize_scalar(lambda p: cs.energy(hinge(p)), **opts).x
    phi_co = minimize_scalar(lambda p: course.energy(hinge(p)), **opts).x
    assert abs(phi_cs - tb) < 1e-7
    # the literal course form relaxes to tan θ = sin θ̄ (35.26° instead of 45°)
    assert abs(phi_co - np.arctan(np.sin(tb))) < 1e-7
    assert abs(np.degrees(np.arctan(np.sin(tb))) - 35.26) < 0.01


def test_derived_nonflat_force_and_the_misprinted_coefficient():
    rest, f, x = _random_shapes(8)
    cs = CubicShellBending(rest, f, 1.4)
    hs = cs.hinges
    g0 = hg.hinge_geometry(rest, hs)
    c01, c02, c03, c04 = hg.hinge_cotangents(rest, f, hs).T
    beta = (c01 + c03) * (c02 + c04) / g0.edge_length
    # sin θ = −β [e0, e1, e2]/|e0|² in this module's sign convention (ch. 5 §3.1)
    V = np.einsum("ij,ij->i", g0.e0, np.cross(g0.e1, g0.e2))
    assert np.allclose(np.sin(g0.theta), -beta * V / g0.edge_length**2, atol=1e-12)
    k = 3 * 1.4 * beta * np.sin(g0.theta) / g0.area
    assert np.allclose(cs.cubic_coefficients, k, rtol=1e-13)
    assert np.allclose(k, -3 * 1.4 * beta**2 * V / (g0.area * g0.edge_length**2), rtol=1e-12)
    # f = −k ∇[e0, e1, e2]: f1 = −k e1×e2, f2 = −k e2×e0, f3 = −k e0×e1, f0 = −f1 − f2 − f3
    g = hg.hinge_geometry(x, hs)
    f1, f2, f3 = (-k[:, None] * np.cross(a, b) for a, b in ((g.e1, g.e2), (g.e2, g.e0), (g.e0, g.e1)))
    force = hg.scatter_hinge_vectors(hs, np.stack([-f1 - f2 - f3, f1, f2, f3], axis=1))
    cubic_grad = cs.gradient(x) - cs.plate_gradient(x)
    assert np.abs(cubic_grad + force).max() <= 1e-12 * np.abs(force).max()

    def cubic_energy(y):
        gy = hg.hinge_geometry(y, hs)
        return float(np.dot(k, np.einsum("ij,ij->i", gy.e0, np.cross(gy.e1, gy.e2))))

    assert _rel(-force, _fd_gradient(cubic_energy, x)) < 1e-7
    # the printed k̄ = 3λ̄(c01 − c03)(c04 − c02)[ē0, ē1, ē2]/(Ā|ē0|³) scales like 1/length², ours like 1/length³:
    notes = 3 * 1.4 * (c01 - c03) * (c04 - c02) * V / (g0.area * g0.edge_length**3)
    cs2 = CubicShellBending(2 * rest, f, 1.4)
    assert np.allclose(cs2.cubic_coefficients, cs.cubic_coefficients / 8, rtol=1e-12)
    notes2 = 3 * 1.4 * (c01 - c03) * (c04 - c02) * (8 * V) / (4 * g0.area * 8 * g0.edge_length**3)
    assert np.allclose(notes2, notes / 4, rtol=1e-12)  # off by a factor of dimension 1/length (β̄)


def test_plate_energy_of_an_icosphere_is_the_same_at_every_radius():
    energies = {}
    for r in (0.5, 1.0, 2.0):
        v, f = icosphere(2, r)
        ds = DiscreteShellBending(v, f, 1.0)
        ds.set_rest_angles(np.zeros(len(ds.hinges)))
        cs = CubicShellBending(v, f, 1.0)
        cs.set_rest_angles(np.zeros(len(cs.hinges)))
        assert cs.is_plate
        energies[r] = (ds.energy(v), cs.energy(v))
    for r in (0.5, 2.0):
        assert energies[r][0] == pytest.approx(energies[1.0][0], rel=1e-12)
        assert energies[r][1] == pytest.approx(energies[1.0][1], rel=1e-12)
    assert energies[1.0][0] > 0 and energies[1.0][1] > 0


def test_set_rest_angles_moves_the_equilibrium():
    rest_angles = np.array([0.5, -0.3, 0.9, 0.2])
    rest, f = _folded_strip(rest_angles)
    x, _ = _folded_strip(rest_angles + np.array([0.4, 0.0, -0.5, 0.3]))
    ds = DiscreteShellBending(rest, f, 1.0)
    cs = CubicShellBending(rest, f, 1.0)
    rh_ds = ds.rest_hessian()
    rev = cs.rest_hessian_revision
    q_old = cs.rest_hessian()
    for e in (ds, cs):
        e.set_rest_angles(e.hinge_angles(x))
        assert abs(e.energy(x)) < 1e-12
        w = 3 * e.rest_edge_lengths**2 / e.rest_areas
        assert e.energy(rest) > 0.01 * w.sum() * 0.1  # the old rest shape is now stressed
    assert np.abs(ds.gradient(x)).max() < 1e-12
    assert cs.rest_hessian_revision == rev + 1
    assert np.abs((cs.rest_hessian() - q_old).toarray()).max() > 0
    assert ds.rest_hessian() is rh_ds  # unchanged by plasticity
    with pytest.raises(ValueError):
        ds.set_rest_angles(np.zeros(3))


def test_set_rest_angles_renews_the_course_forms_cubic_term():
    """The literal course form (``plate_matrix='COURSE'``: ½xᵀQ̄x plus the cubic term of eq. 8) under plasticity:
    new rest angles give the cubic coefficients 3λ̄β̄ sin θ̄ / Ā of those angles, and its gradient and Hessian
    still match central differences."""
    rest, f, x = _random_shapes(6)
    cs = CubicShellBending(rest, f, 1.0, plate_matrix="COURSE")
    new = cs.rest_angles + 0.2 * np.random.default_rng(6).standard_normal(len(cs.rest_angles))
    before = cs.energy(x)
    cs.set_rest_angles(new)
    assert np.allclose(cs.cubic_coefficients, 3.0 / cs.rest_areas * cs.rest_beta * np.sin(wrap_angle(new)), rtol=1e-14)
    assert cs.energy(x) != before
    assert _rel(cs.gradient(x), _fd_gradient(cs.energy, x)) < 1e-6
    assert _rel(cs.hessian(x).toarray(), _fd_hessian(cs.gradient, x)) < 1e-5


def test_rest_hessians_are_the_hessians_at_rest_and_psd():
    rest, f, _ = _random_shapes(9)
    ds = DiscreteShellBending(rest, f, 1.0)
    a, b = ds.rest_hessian().toarray(), ds.hessian(rest).toarray()
    assert np.abs(a - b).max() <= 1e-12 * np.abs(b).max()
    assert np.linalg.eigvalsh(a).min() > -1e-9 * np.abs(a).max()
    cs = CubicShellBending(rest, f, 1.0)
    assert np.linalg.eigvalsh(cs.rest_hessian().toarray()).min() > -1e-9 * np.abs(cs.rest_hessian()).max()
    # ShellEnergy sums the terms
    mem = EdgeSpringMembrane(rest, f, 10.0)
    tot = ShellEnergy([mem, cs])
    x = rest + 0.01
    assert tot.energy(x) == pytest.approx(mem.energy(x) + cs.energy(x), rel=1e-14)
    assert np.allclose(tot.gradient(x), mem.gradient(x) + cs.gradient(x), rtol=0, atol=1e-12)
    assert abs(tot.rest_hessian() - mem.rest_hessian() - cs.rest_hessian()).max() < 1e-12
    assert tot.bending is cs and tot.membrane is mem


def test_hinge_angles_on_the_one_diagonal_grid_couple_bending_and_twist():
    """Why the cantilever on a one-diagonal grid is soft (see tests/solvers/test_shells_materials.py).

    For a small quadratic height field w = ε(½ a x² + b x y + ½ c y²) on the grid with
    (i, j)–(i+1, j+1) diagonals the hinge angles are exactly (up to O(ε³)):
    edges along y: θ = ε(a h_x + b h_y); along x: θ = ε(c h_y + b h_x); diagonals: θ = ε b ℓ_d.
    So Σ (3|ē|²/Ā) θ² per unit area is 3[(a + b)² + (c + b)² + 4b²] on a square grid: a pure
    bend a is not the energy minimiser at fixed a — b = −a/5, c = a/5 give 4/5 of it.
    """
    nx = ny = 7
    hx, hy = 0.1, 0.13
    a, b, c, eps = 0.7, -0.4, 0.3, 1e-5
    v, f = grid_rectangle(nx, ny, hx * (nx - 1), hy * (ny - 1))
    x = v.copy()
    x[:, 2] = eps * (0.5 * a * v[:, 0] ** 2 + b * v[:, 0] * v[:, 1] + 0.5 * c * v[:, 1] ** 2)
    ds = DiscreteShellBending(v, f, 1.0)
    theta = np.abs(ds.hinge_angles(x))
    d = v[ds.hinges.vertices[:, 1]] - v[ds.hinges.vertices[:, 0]]
    along_y = np.abs(d[:, 0]) < 1e-12
    along_x = np.abs(d[:, 1]) < 1e-12
    diag = ~(along_x | along_y)
    assert np.allclose(theta[along_y], abs(eps * (a * hx + b * hy)), rtol=1e-6)
    assert np.allclose(theta[along_x], abs(eps * (c * hy + b * hx)), rtol=1e-6)
    assert np.allclose(theta[diag], abs(eps * b * np.hypot(hx, hy)), rtol=1e-6)
    # the minimum over (b, c) of (a + b)² + (c + b)² + 4b² is 4a²/5
    bb, cc = np.meshgrid(np.linspace(-1, 1, 801), np.linspace(-1, 1, 801))
    q = (1 + bb) ** 2 + (cc + bb) ** 2 + 4 * bb**2
    assert q.min() == pytest.approx(0.8, abs=1e-5)
