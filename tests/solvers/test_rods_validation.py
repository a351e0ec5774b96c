"""Validation against the course notes' §9: Michell's instability of a twisted ring (ch. 6 Fig. 8)."""

import numpy as np
import pytest
from scipy.linalg import eigh, null_space

from solvers.rods import (RodModel, RodSimulation, RodTopology, circle_points, michell_threshold,
                          out_of_plane_mode_amplitude, solve_theta, wrap_angle)


def _ring(n, beta):
    topo = RodTopology.from_counts([n], [True])
    return RodModel(topo, circle_points(n), bending_stiffness=1.0, twist_stiffness=beta, linear_density=1.0,
                    naturally_straight=True)


def _lowest_stiffness(model, twist, h=1e-6):
    """Lowest eigenvalues of the Hessian of the Lagrangian E − λ·C at the twisted circle, on the tangent
    space of the inextensibility constraints minus the six rigid motions. The ring's total twist follows
    the holonomy of the centerline; θ is quasistatic (closed form)."""
    topo = model.topology
    n = topo.n_vertices
    x0 = model.rest_positions
    geo0 = model.geometry(x0, model.rest_u_first)
    raw0 = model.closing_angles(geo0)
    free = np.zeros(topo.n_edges, bool)

    def grad(flat):
        geo, dpsi = model.transport_in_time(geo0, flat.reshape(-1, 3))
        ref = np.zeros(topo.n_joints)
        ref[topo.joint_closing] = twist + wrap_angle(model.closing_angles(geo) - raw0)[0]
        th, _ = solve_theta(model, geo, -dpsi, ref, free)
        return model.position_gradient(geo, th, ref, free).ravel()

    flat = x0.ravel()
    g0 = grad(flat)
    H = np.empty((3 * n, 3 * n))
    for k in range(3 * n):
        e = np.zeros(3 * n)
        e[k] = h
        H[:, k] = (grad(flat + e) - grad(flat - e)) / (2 * h)
    H = 0.5 * (H + H.T)
    e = x0[topo.edge_head] - x0[topo.edge_tail]
    rl = model.rest_lengths
    Jc = np.zeros((topo.n_edges, 3 * n))
    rows = np.arange(topo.n_edges)
    for c in range(3):
        Jc[rows, 3 * topo.edge_head + c] = 2 * e[:, c] / rl
        Jc[rows, 3 * topo.edge_tail + c] = -2 * e[:, c] / rl
    lam = np.linalg.lstsq(Jc.T, g0, rcond=None)[0]  # tension balancing the bending of the circle
    assert np.abs(Jc.T @ lam - g0).max() < 1e-10  # the twisted circle is an equilibrium
    HC = np.zeros((n, n))
    for j in range(topo.n_edges):
        a, b = topo.edge_head[j], topo.edge_tail[j]
        w = 2 * lam[j] / rl[j]
        HC[a, a] += w
        HC[b, b] += w
        HC[a, b] -= w
        HC[b, a] -= w
    HL = H - np.kron(HC, np.eye(3))
    Z = null_space(Jc)
    rigid = np.array([np.tile(ax, n) for ax in np.eye(3)] + [np.cross(ax, x0).ravel() for ax in np.eye(3)]).T
    B = Z @ null_space((Z.T @ rigid).T)
    return eigh(B.T @ HL @ B, eigvals_only=True)[:3]


def test_michell_discrete_threshold_n50():
    """The circle loses stability where the issue's pinned discrete value says: Θ_c(n=50) = 11.0195 (β = α = 1);
    the lowest mode is a degenerate pair (mode 2, two orientations). Continuum: 2π√3 = 10.8828."""
    model = _ring(50, 1.0)
    lo, hi = 11.0, 11.04
    e_lo = _lowest_stiffness(model, lo)
    e_hi = _lowest_stiffness(model, hi)
    assert e_lo[0] > 0 > e_hi[0]
    assert e_lo[0] == pytest.approx(e_lo[1], rel=1e-4) and e_lo[2] > 100 * e_lo[0]
    crossing = lo + (hi - lo) * e_lo[0] / (e_lo[0] - e_hi[0])  # the eigenvalue is linear in Θ² ≈ Θ here
    assert crossing == pytest.approx(11.0195, abs=5e-4)
    assert michell_threshold(1.0) == pytest.approx(10.8828, abs=1e-4)


@pytest.mark.parametrize("factor, grows", [(0.9, False), (1.1, True)])
def test_michell_ring_dynamics(factor, grows):
    """n = 50, α = β = 1, ρA = 1, 1e-4 mode-2 perturbation, 5 time units: grows at 1.1·Θc, not at 0.9·Θc."""
    model = _ring(50, 1.0)
    twist = factor * michell_threshold(1.0)
    sim = RodSimulation(model, circle_points(50, perturbation=1e-4), ring_twist=twist, dt=0.01,
                        projection="shake")
    a0 = out_of_plane_mode_amplitude(sim.x)
    amps = []
    for k in range(500):
        sim.advance()
        if k % 100 == 99:
            amps.append(out_of_plane_mode_amplitude(sim.x))
    assert a0 == pytest.approx(1e-4, rel=1e-6)
    if grows:
        assert amps[-1] > 10 * a0
        rate = amps[-1] / amps[-2]
        assert 1.8 < rate < 3.2  # ≈ e per time unit
        assert sim.ref_twist[0] < twist  # writhe takes twist out of the ring (Călugăreanu–White–Fuller)
    else:
        assert max(amps) < 2 * a0
    assert sim.last_strain < 1e-8
