"""Quasistatic material frame (course notes ch. 6 §5): θ minimises E for the given centerline.

Free edge angles satisfy ∂E/∂θ^j = 0 (eq. 4); angles of clamped edges are
prescribed. Two solvers, both for all rods at once:

* :func:`uniform_twist` — the closed form for isotropic, naturally straight
  rods (§5.1, eq. 5): bending does not depend on θ, so the twist is uniform,
  ``β_i (m_i − m̄_i)/l̄_i = τ`` per rod, with τ fixed by the prescribed ends
  (open rods clamped at both ends: ``Σ m_i = θ^n − θ^0``; rings: ``Σ m_i`` is
  the reference twist carried by the closing joint) and τ = 0 otherwise.
* :func:`newton_theta` — Newton's method on the tridiagonal Hessian (§5.1)
  with a backtracking line search per rod, warm-started from the previous θ.
"""

from __future__ import annotations

import numpy as np

from .model import Geometry, RodModel
from .tridiagonal import solve_edge_tridiagonal

__all__ = ["uniform_twist", "newton_theta", "solve_theta"]


def uniform_twist(model: RodModel, geo: Geometry, theta, ref_twist, prescribed, rods=None) -> np.ndarray:
    """Closed-form quasistatic θ ``(E,)`` for the rods ``rods`` (bool ``(R,)``, default all).

    Uses θ of the prescribed edges (and θ of the first edge of rods with no
    prescribed edge, which fixes the free rotation) from ``theta``; other rods'
    angles are returned unchanged. Exact for ``model.simple_rods``.
    """
    topo = model.topology
    theta = np.asarray(theta, float).copy()
    if rods is None:
        rods = np.ones(topo.n_rods, bool)
    f, l = topo.first_edge, topo.last_edge
    pf = prescribed[f]
    pl = prescribed[l] & ~topo.closed
    beta = np.maximum(model.twist_stiffness, 1e-300)
    lbar = model.rest_joint_lengths
    # target total twist Σ m_i per rod
    target = np.zeros(topo.n_rods)
    both = pf & pl
    target[both] = theta[l[both]] - theta[f[both]]
    target += topo.sum_per_rod(ref_twist, "joint")  # open: r = 0 except user offsets; rings: closing twist
    constrained = both | topo.closed
    compliance = topo.sum_per_rod(lbar / beta, "joint")
    tau = np.where(constrained & (compliance > 0), (target - topo.sum_per_rod(model.natural_twist, "joint")) / np.where(compliance > 0, compliance, 1.0), 0.0)
    m = model.natural_twist + tau[topo.joint_rod] * lbar / beta
    # θ^{next} = θ^{prev} + m − r along the chain (closing joints excluded)
    inc = np.zeros(topo.n_edges)
    chain = ~topo.joint_closing
    inc[topo.joint_next_edge[chain]] = (m - ref_twist)[chain]
    cum = topo.edge_prefix_sum(inc)  # Σ of increments up to and including edge j
    from_first = theta[f][topo.edge_rod] + cum
    end_only = pl & ~pf
    from_last = theta[l][topo.edge_rod] - (cum[l][topo.edge_rod] - cum)
    new = np.where(end_only[topo.edge_rod], from_last, from_first)
    sel = rods[topo.edge_rod]
    theta[sel] = new[sel]
    return theta


def newton_theta(model: RodModel, geo: Geometry, theta, ref_twist, prescribed, *, tol=1e-10, max_iter=50):
    """Newton on ∂E/∂θ = 0 for the free edges (prescribed ones held), all rods at once.

    Each iteration solves the tridiagonal (cyclic on rings) system ``H d = −g``
    with the full Hessian of §5.1; where that direction is not a descent
    direction of a rod (H indefinite far from equilibrium) the Gauss–Newton
    Hessian is used for that rod. A backtracking (Armijo) line search runs per
    rod. Stops when every step is below ``tol`` radians. Returns
    ``(theta, iterations)``.
    """
    topo = model.topology
    theta = np.asarray(theta, float).copy()
    free = ~np.asarray(prescribed, bool)
    reg = 1e-12 * (2.0 * model.twist_stiffness / model.rest_joint_lengths).max(initial=1.0)
    it = 0
    for it in range(1, max_iter + 1):
        g = model.theta_gradient(geo, theta, ref_twist)
        g[~free] = 0.0
        d = _newton_direction(model, geo, theta, g, free, reg, gauss_newton=False)
        slope = topo.sum_per_rod(g * d, "edge")
        bad = ~(slope < 0) & (topo.sum_per_rod(np.abs(d), "edge") > 0)
        if np.any(bad):
            d_gn = _newton_direction(model, geo, theta, g, free, reg, gauss_newton=True)
            use = bad[topo.edge_rod]
            d[use] = d_gn[use]
            slope = topo.sum_per_rod(g * d, "edge")
        step = np.abs(d).max(initial=0.0)
        if not np.isfinite(step):
            raise FloatingPointError("the quasistatic twist solve diverged")
        if step < tol:
            break
        e0 = _rod_energy(model, geo, theta, ref_twist)
        alpha = np.ones(topo.n_rods)
        pending = np.ones(topo.n_rods, bool)
        for _ in range(30):
            trial = theta + alpha[topo.edge_rod] * d
            e1 = _rod_energy(model, geo, trial, ref_twist)
            ok = e1 <= e0 + 1e-4 * alpha * np.minimum(slope, 0.0) + 1e-13 * np.abs(e0)
            pending &= ~ok
            if not pending.any():
                break
            alpha[pending] *= 0.5
        theta = theta + alpha[topo.edge_rod] * d
        if step * alpha.min() < tol and np.all(alpha == 1.0):
            break
    return theta, it


def _rod_energy(model, geo, theta, ref_twist):
    parts = model.energy_terms(geo, theta, ref_twist, per_rod=True)
    return parts["bend"] + parts["twist"]


def _newton_direction(model, geo, theta, g, free, reg, gauss_newton):
    diag, upper = model.theta_hessian(geo, theta, gauss_newton=gauss_newton)
    topo = model.topology
    diag = diag + reg
    fixed = ~free
    diag[fixed] = 1.0
    upper = upper.copy()
    upper[fixed] = 0.0
    # zero the coupling into a fixed edge from its predecessor: upper[j] couples j → next(j)
    nxt = np.arange(topo.n_edges) + 1
    nxt[topo.last_edge] = topo.first_edge
    upper[fixed[nxt]] = 0.0
    d = solve_edge_tridiagonal(topo, diag, upper, -g)
    d[fixed] = 0.0
    return d


def solve_theta(model: RodModel, geo: Geometry, theta, ref_twist, prescribed, *, tol=1e-10, max_iter=50):
    """Quasistatic θ for all rods: closed form on ``model.simple_rods``, Newton on the others."""
    theta = uniform_twist(model, geo, theta, ref_twist, prescribed, rods=model.simple_rods)
    if np.all(model.simple_rods):
        return theta, 0
    return newton_theta(model, geo, theta, ref_twist, prescribed, tol=tol, max_iter=max_iter)
