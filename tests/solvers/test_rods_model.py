"""Discrete elastic rods: energy, θ derivatives, holonomy and centerline gradients (ch. 6 §4–§7)."""

import numpy as np
import pytest

from solvers.rods import RodModel, RodTopology, newton_theta, solve_theta, uniform_twist, wrap_angle
from solvers.rods.frames import bishop_frames, curvature_binormal, parallel_transport


def _helix(k, closed=False, pitch=0.3):
    s = np.linspace(0, 2 * np.pi, k, endpoint=not closed)
    if closed:
        return np.c_[np.cos(s), np.sin(s), 0.2 * np.sin(3 * s)]
    return np.c_[np.cos(s), np.sin(s), pitch * s]


def _general_batch(stretch=None):
    """An anisotropic, naturally curved open rod and ring in one batch, perturbed off rest."""
    topo = RodTopology.from_counts([7, 6], [False, True])
    rest = np.vstack([_helix(7), _helix(6, True) + [3, 0, 0]])
    B = np.array([[2.0, 0.3], [0.3, 1.0]])
    model = RodModel(topo, rest, bending_stiffness=B, twist_stiffness=np.array([0.7, 1.3]), stretch_stiffness=stretch)
    rng = np.random.default_rng(1)
    x = rest + 0.1 * rng.standard_normal(rest.shape)
    geo = model.geometry(x, model.rest_u_first)
    theta = rng.standard_normal(topo.n_edges)
    ref = np.zeros(topo.n_joints)
    ref[topo.joint_closing] = 0.4 + model.closing_angles(geo)[1]
    return topo, model, x, geo, theta, ref


def _moved(model, geo0, ref0, x_new):
    """Geometry at x_new with frames transported in time from geo0 and the ring twist following the holonomy."""
    geo, dpsi = model.transport_in_time(geo0, x_new)
    ref = ref0.copy()
    d = wrap_angle(model.closing_angles(geo) - model.closing_angles(geo0))
    ref[model.topology.joint_closing] += d[model.topology.joint_rod[model.topology.joint_closing]]
    return geo, dpsi, ref


def _fd_gradient(f, x, h=1e-6):
    g = np.zeros_like(x)
    for i in range(x.shape[0]):
        for c in range(3):
            xp, xm = x.copy(), x.copy()
            xp[i, c] += h
            xm[i, c] -= h
            g[i, c] = (f(xp) - f(xm)) / (2 * h)
    return g


def test_topology_open_and_closed():
    topo = RodTopology.from_counts([4, 3], [False, True])
    assert (topo.n_vertices, topo.n_edges, topo.n_joints) == (7, 6, 5)
    assert topo.edge_tail.tolist() == [0, 1, 2, 4, 5, 6] and topo.edge_head.tolist() == [1, 2, 3, 5, 6, 4]
    assert topo.joint_vertex.tolist() == [1, 2, 4, 5, 6]
    assert topo.joint_prev_edge.tolist() == [0, 1, 5, 3, 4] and topo.joint_next_edge.tolist() == [1, 2, 3, 4, 5]
    assert topo.joint_closing.tolist() == [False, False, True, False, False]
    with pytest.raises(ValueError, match="at least 3"):
        RodTopology.from_counts([2], [True])
    with pytest.raises(ValueError, match="at least 2"):
        RodTopology.from_counts([1])


def test_curvature_binormal_magnitude_is_2_tan_half_turning_angle():
    phi = np.array([0.0, 0.3, 1.0, 2.5])
    e0 = np.tile([1.0, 0, 0], (4, 1)) * 0.7
    e1 = np.c_[np.cos(phi), np.sin(phi), 0 * phi] * 1.3
    kb = curvature_binormal(e0, e1)
    assert np.allclose(np.linalg.norm(kb, axis=1), 2 * np.tan(phi / 2), atol=1e-14)
    assert np.allclose(kb[:, :2], 0) and np.all(kb[1:, 2] > 0)


def test_parallel_transport_and_bishop_frame():
    rng = np.random.default_rng(0)
    t = rng.standard_normal((50, 3))
    t /= np.linalg.norm(t, axis=1)[:, None]
    t2 = np.roll(t, 1, axis=0)
    v = rng.standard_normal((50, 3))
    moved = parallel_transport(t, t2, v)
    assert np.allclose(parallel_transport(t, t2, t), t2, atol=1e-13)
    assert np.allclose(np.linalg.norm(moved, axis=1), np.linalg.norm(v, axis=1))
    b = np.cross(t, t2)
    assert np.allclose(np.einsum("ij,ij->i", parallel_transport(t, t2, b), b), np.einsum("ij,ij->i", b, b))
    # the doubling scan equals transporting edge by edge
    topo = RodTopology.from_counts([20, 9])
    x = np.vstack([_helix(20), _helix(9) + 5])
    e = x[topo.edge_head] - x[topo.edge_tail]
    tt = e / np.linalg.norm(e, axis=1)[:, None]
    u0 = np.cross(tt[topo.first_edge], [0.3, 0.4, 0.5])
    u0 /= np.linalg.norm(u0, axis=1)[:, None]
    u = bishop_frames(topo, tt, u0)
    seq = []
    for r in range(2):
        cur = u0[r]
        for j in range(topo.first_edge[r], topo.last_edge[r] + 1):
            if j > topo.first_edge[r]:
                cur = parallel_transport(tt[j - 1], tt[j], cur)
            seq.append(cur)
    assert np.allclose(u, np.array(seq), atol=1e-12)
    assert np.abs(np.einsum("ij,ij->i", u, tt)).max() < 1e-13


def test_theta_gradient_and_hessian_match_finite_differences():
    topo, model, x, geo, theta, ref = _general_batch()
    g = model.theta_gradient(geo, theta, ref)
    d, up = model.theta_hessian(geo, theta)
    h = 1e-6
    for j in range(topo.n_edges):
        tp, tm = theta.copy(), theta.copy()
        tp[j] += h
        tm[j] -= h
        fd = (model.energy(geo, tp, ref) - model.energy(geo, tm, ref)) / (2 * h)
        assert fd == pytest.approx(g[j], abs=1e-7)
        col = (model.theta_gradient(geo, tp, ref) - model.theta_gradient(geo, tm, ref)) / (2 * h)
        assert col[j] == pytest.approx(d[j], abs=1e-6)
        r = topo.edge_rod[j]
        nxt = j + 1 if j < topo.last_edge[r] else (topo.first_edge[r] if topo.closed[r] else None)
        if nxt is not None:
            assert col[nxt] == pytest.approx(up[j], abs=1e-6)
        others = np.delete(np.arange(topo.n_edges), [k for k in (j, nxt, j - 1, topo.last_edge[r]) if k is not None])
        assert np.abs(col[others][topo.edge_rod[others] == r]).max(initial=0) < 1e-6 or topo.closed[r]


def test_holonomy_gradient_matches_finite_differences():
    """∇Ψ^j = Σ_{k≤j} ∇ψ_k (eq. 9–10) and the ring closing twist's −Σ_k ∇ψ_k, against transported frames."""
    topo, model, x, geo, theta, ref = _general_batch()
    hp, hm, hn = model.holonomy_gradient_terms(geo)
    from solvers.rods.model import scatter_vectors

    def analytic(edge_w, ring_w):
        C = model.holonomy_coefficients(edge_w, ring_w)
        idx = np.concatenate([topo.joint_prev_vertex, topo.joint_vertex, topo.joint_next_vertex])
        return scatter_vectors(idx, np.concatenate([C[:, None] * hp, C[:, None] * hm, C[:, None] * hn]), topo.n_vertices)

    for j in (2, 4, 5, 8, 11):
        w = np.zeros(topo.n_edges)
        w[j] = 1.0
        fd = _fd_gradient(lambda xn: _moved(model, geo, ref, xn)[1][j], x)
        assert np.abs(fd - analytic(w, np.zeros(2))).max() < 1e-8, j
    # ring closing reference twist
    fd = _fd_gradient(lambda xn: _moved(model, geo, ref, xn)[2][topo.joint_closing][0], x)
    assert np.abs(fd - analytic(np.zeros(topo.n_edges), np.array([0.0, 1.0]))).max() < 1e-8
    assert np.abs(fd).max() > 0.1


@pytest.mark.parametrize("clamped", [False, True])
def test_centerline_gradient_with_fixed_theta_matches_finite_differences(clamped):
    """dE/dx of eq. 11 (anisotropic B̄, curved ω̄, open rod and ring, stretching), θ held against the
    Bishop frame, or (clamped) the first and last edge's material frame held fixed in space."""
    topo, model, x, geo, theta, ref = _general_batch(stretch=5.0)
    presc = np.zeros(topo.n_edges, bool)
    if clamped:
        presc[[0, 5]] = True

    def energy(xn):
        g2, dpsi, r2 = _moved(model, geo, ref, xn)
        th = theta.copy()
        th[presc] -= dpsi[presc]
        return model.energy(g2, th, r2)

    grad = model.position_gradient(geo, theta, ref, prescribed=presc)
    fd = _fd_gradient(energy, x)
    assert np.abs(grad - fd).max() < 1e-7 * np.abs(grad).max()


@pytest.mark.parametrize("isotropic", [True, False])
def test_total_gradient_with_quasistatic_theta(isotropic):
    """Forces with θ quasistatic (closed form or Newton), one clamped end twisted by 2 rad: dE/dx = FD."""
    topo = RodTopology.from_counts([9])
    rest = _helix(9, pitch=0.5) if not isotropic else np.c_[np.linspace(0, 2, 9), np.zeros(9), np.zeros(9)]
    B = 1.3 if isotropic else np.array([[2.0, 0.2], [0.2, 0.7]])
    model = RodModel(topo, rest, bending_stiffness=B, twist_stiffness=0.9, naturally_straight=isotropic)
    assert model.simple_rods[0] == isotropic
    rng = np.random.default_rng(3)
    x = rest + 0.15 * rng.standard_normal(rest.shape)
    geo = model.geometry(x, model.rest_u_first)
    presc = np.zeros(topo.n_edges, bool)
    presc[[0, topo.n_edges - 1]] = True
    theta0 = np.zeros(topo.n_edges)
    theta0[-1] = 2.0
    ref = np.zeros(topo.n_joints)
    theta, _ = solve_theta(model, geo, theta0, ref, presc, tol=1e-13)

    def energy(xn):
        g2, dpsi, _ = _moved(model, geo, ref, xn)
        th = theta - dpsi
        th, _ = solve_theta(model, g2, th, ref, presc, tol=1e-13)
        return model.energy(g2, th, ref)

    grad = model.position_gradient(geo, theta, ref, prescribed=presc)
    fd = _fd_gradient(energy, x)
    assert np.abs(grad - fd).max() < 1e-6 * np.abs(grad).max()


def test_energy_invariant_under_rigid_motion():
    topo, model, x, geo, theta, ref = _general_batch(stretch=5.0)
    from scipy.spatial.transform import Rotation

    Q = Rotation.from_rotvec([0.3, -1.1, 0.7]).as_matrix()
    y = x @ Q.T + [0.5, -2.0, 3.0]
    geo_y = model.geometry(y, geo.u[topo.first_edge] @ Q.T)
    assert np.allclose(geo_y.u, geo.u @ Q.T, atol=1e-12)
    assert model.energy(geo_y, theta, ref) == pytest.approx(model.energy(geo, theta, ref), rel=1e-12)
    f = model.position_gradient(geo, theta, ref)
    fy = model.position_gradient(geo_y, theta, ref)
    assert np.allclose(fy, f @ Q.T, atol=1e-11)
    # internal forces: zero net force; zero net torque once θ is quasistatic (free ends)
    assert np.abs(f.sum(axis=0)).max() < 1e-11
    th, _ = solve_theta(model, geo, theta, ref, np.zeros(topo.n_edges, bool), tol=1e-13)
    f = model.position_gradient(geo, th, ref)
    assert np.abs(np.cross(x, f).sum(axis=0)).max() < 1e-10 * np.abs(f).max()


def test_clamped_isotropic_straight_rod_has_uniform_twist():
    """§5.1 eq. 5: m_i/l̄_i = (θ^n − θ^0)/(2L̄) with 2L̄ = Σ l̄_i; Newton reproduces the closed form."""
    k = 12
    rng = np.random.default_rng(4)
    s = np.concatenate([[0], np.cumsum(0.5 + rng.random(k - 1))])  # non-uniform edges
    rest = np.c_[s, 0 * s, 0 * s]
    topo = RodTopology.from_counts([k])
    model = RodModel(topo, rest, bending_stiffness=1.0, twist_stiffness=0.6, naturally_straight=True)
    x = rest + 0.2 * rng.standard_normal(rest.shape)
    geo = model.geometry(x, model.rest_u_first)
    presc = np.zeros(topo.n_edges, bool)
    presc[[0, -1]] = True
    theta0 = rng.standard_normal(topo.n_edges)
    ref = np.zeros(topo.n_joints)
    closed_form = uniform_twist(model, geo, theta0, ref, presc)
    newton, iters = newton_theta(model, geo, theta0, ref, presc, tol=1e-13)
    assert iters <= 3
    assert np.allclose(newton, closed_form, atol=1e-11)
    m = model.twist(closed_form, ref)
    expected = (theta0[-1] - theta0[0]) / model.rest_joint_lengths.sum()
    assert np.allclose(m / model.rest_joint_lengths, expected, atol=1e-14)
    twist_energy = model.energy_terms(geo, closed_form, ref)["twist"]
    assert twist_energy == pytest.approx(0.6 * (theta0[-1] - theta0[0]) ** 2 / model.rest_joint_lengths.sum(), rel=1e-12)


def test_stress_free_straight_rod_carries_no_twist():
    topo = RodTopology.from_counts([10])
    rest = np.c_[np.linspace(0, 1, 10), np.zeros(10), np.zeros(10)]
    model = RodModel(topo, rest, bending_stiffness=1.0, twist_stiffness=1.0, naturally_straight=True)
    x = rest + 0.1 * np.random.default_rng(5).standard_normal(rest.shape)
    geo = model.geometry(x, model.rest_u_first)
    theta = np.random.default_rng(6).standard_normal(topo.n_edges)
    out, _ = solve_theta(model, geo, theta, np.zeros(topo.n_joints), np.zeros(topo.n_edges, bool))
    assert np.abs(model.twist(out, 0.0)).max() < 1e-14
    assert model.energy_terms(geo, out, 0.0)["twist"] < 1e-28


def test_newton_on_anisotropic_curved_rod_converges_and_warm_starts():
    topo, model, x, geo, theta, ref = _general_batch()
    presc = np.zeros(topo.n_edges, bool)
    presc[[0, 5]] = True
    th, iters = newton_theta(model, geo, theta, ref, presc, tol=1e-12)
    g = model.theta_gradient(geo, th, ref)
    assert np.abs(g[~presc]).max() < 1e-10 and iters <= 15
    assert np.array_equal(th[presc], theta[presc])
    # the minimiser: the Hessian there is positive definite
    d, up = model.theta_hessian(geo, th)
    assert np.all(d[~presc] > 0)
    # warm start after a small centerline move: converges in ≤ 3 iterations
    g2, dpsi, r2 = _moved(model, geo, ref, x + 1e-3 * np.random.default_rng(7).standard_normal(x.shape))
    th2, iters2 = newton_theta(model, g2, th - dpsi, r2, presc, tol=1e-12)
    assert iters2 <= 3


def test_rest_state_is_stress_free_in_general_case():
    topo, model, *_ = _general_batch(stretch=2.0)
    geo = model.geometry(model.rest_positions, model.rest_u_first)
    ref = np.zeros(topo.n_joints)
    ref[topo.joint_closing] = model.rest_closing_angle[topo.joint_rod[topo.joint_closing]]
    theta = np.zeros(topo.n_edges)
    # the ring's rest Bishop frame does not close; that closing twist is its natural twist here
    model.natural_twist[topo.joint_closing] = ref[topo.joint_closing]
    assert model.energy(geo, theta, ref) < 1e-28
    assert np.abs(model.position_gradient(geo, theta, ref)).max() < 1e-12


def test_bad_input_is_refused_with_a_message():
    topo = RodTopology.from_counts([3])
    with pytest.raises(ValueError, match="zero-length edge"):
        RodModel(topo, np.array([[0, 0, 0], [0, 0, 0], [1, 0, 0.0]]), bending_stiffness=1, twist_stiffness=1)
    with pytest.raises(ValueError, match="NaN"):
        RodModel(topo, np.array([[0, 0, 0], [np.nan, 0, 0], [1, 0, 0.0]]), bending_stiffness=1, twist_stiffness=1)
    with pytest.raises(ValueError, match="positive"):
        RodModel(topo, np.eye(3), bending_stiffness=-1, twist_stiffness=1)
    with pytest.raises(ValueError, match="folds back"):
        RodModel(topo, np.array([[0, 0, 0], [1, 0, 0], [0, 0, 0.0]]), bending_stiffness=1, twist_stiffness=1)
