"""Fast manifold projection onto inextensible edges (Goldenthal et al. 2007; ch. 6 §8.1).

Constraints ``C_j(x) = (|e^j|² − |ē^j|²)/|ē^j| = 0`` per edge (m). Each
iteration is the first Newton step of the closest-point problem in the mass
metric: ``(∇C M⁻¹ ∇Cᵀ) δλ = C``, ``x ← x − M⁻¹ ∇Cᵀ δλ``. Consecutive edges
share one vertex, so ``∇C M⁻¹ ∇Cᵀ`` is tridiagonal (cyclic on rings) and one
banded solve handles every rod at once. Vertices with zero inverse mass
(clamps) do not move.
"""

from __future__ import annotations

import numpy as np

from .frames import dot
from .model import scatter_vectors
from .topology import RodTopology
from .tridiagonal import solve_edge_tridiagonal

__all__ = ["fast_projection", "max_strain", "project_velocities"]


def max_strain(topo: RodTopology, x, rest_lengths) -> float:
    """``max_j | |e^j|/|ē^j| − 1 |`` (dimensionless)."""
    e = x[topo.edge_head] - x[topo.edge_tail]
    return float(np.abs(np.linalg.norm(e, axis=1) / rest_lengths - 1.0).max(initial=0.0))


def fast_projection(topo: RodTopology, x, inverse_mass, rest_lengths, *, tol=1e-10, max_iter=20, directions_from=None,
                    coupling=None):
    """Project positions ``x`` ``(N, 3)`` onto ``|e^j| = |ē^j|``; returns ``(x, iterations, max strain)``.

    ``inverse_mass`` ``(N,)`` in 1/kg (0 for fixed vertices); iterates until
    the largest relative edge-length error is below ``tol``.

    ``directions_from`` ``(N, 3)``: if given, the corrections are taken along
    the constraint gradients at these positions (the start of the time step)
    instead of at the current iterate — the SHAKE variant of the projection
    (Ryckaert et al. 1977), which keeps the step symplectic and conserves
    linear and angular momentum exactly; Goldenthal's fast projection
    (``None``) re-evaluates the gradients each iteration and dissipates some
    energy (ch. 6 §10).

    ``coupling``: rigid bodies in the projection's mass metric (ch. 6 §8.1), an
    object with ``extra_diagonal(x, grad) → (E,)`` (the bodies' mobility on
    their connection edges) and ``apply(x, lam, grad) → x`` (moves the bodies
    and their welded vertices); see :class:`~.rigid.ProjectionCoupling`.
    """
    x = np.array(x, float)
    w = np.asarray(inverse_mass, float)
    head, tail = topo.edge_head, topo.edge_tail
    E = topo.n_edges
    rl = rest_lengths
    nxt = np.arange(E) + 1
    nxt[topo.last_edge] = topo.first_edge
    moving = (w[head] + w[tail]) > 0
    if directions_from is not None:
        x0 = np.asarray(directions_from, float)
        dir0 = 2.0 * (x0[head] - x0[tail]) / rl[:, None]
    strain = np.inf
    it = 0
    for it in range(max_iter + 1):
        e = x[head] - x[tail]
        l2 = dot(e, e)
        strain = float(np.abs(np.sqrt(l2) / rl - 1.0)[moving].max(initial=0.0))
        if strain < tol or it == max_iter:
            break
        C = np.where(moving, (l2 - rl**2) / rl, 0.0)
        grad = 2.0 * e / rl[:, None]  # ∂C_j/∂x_head; ∂C_j/∂x_tail = −grad
        dirs = grad if directions_from is None else dir0
        diag = dot(grad, dirs) * (w[head] + w[tail]) * (1.0 + 1e-10)  # regular for redundant (taut, straight) chains
        if coupling is not None:
            diag = diag + coupling.extra_diagonal(x, grad)
        diag = np.where(moving, diag, 1.0)
        # edges j and next(j) share vertex head[j] = tail[next(j)]
        upper = -dot(grad, dirs[nxt]) * w[head]
        lower = -dot(grad[nxt], dirs) * w[head]
        both = moving & moving[nxt]
        upper = np.where(both, upper, 0.0)
        lower = np.where(both, lower, 0.0)
        lam = solve_edge_tridiagonal(topo, diag, upper, C, lower=None if directions_from is None else lower)
        dx_edge = lam[:, None] * dirs
        dx = scatter_vectors(np.concatenate([head, tail]), np.concatenate([dx_edge, -dx_edge]), topo.n_vertices)
        x -= w[:, None] * dx
        if coupling is not None:
            x = coupling.apply(x, lam, grad)
    return x, it, strain


def project_velocities(topo: RodTopology, x, v, inverse_mass):
    """Remove the edge-stretching part of velocities ``v`` ``(N, 3)`` in the mass metric.

    Solves ``(∇C M⁻¹ ∇Cᵀ) λ = ∇C v`` and returns ``v − M⁻¹ ∇Cᵀ λ``, the closest
    velocity (kinetic-energy norm) tangent to the inextensible manifold at ``x``.
    """
    w = np.asarray(inverse_mass, float)
    head, tail = topo.edge_head, topo.edge_tail
    E = topo.n_edges
    nxt = np.arange(E) + 1
    nxt[topo.last_edge] = topo.first_edge
    moving = (w[head] + w[tail]) > 0
    grad = 2.0 * (x[head] - x[tail])
    rate = np.where(moving, dot(grad, v[head] - v[tail]), 0.0)
    diag = np.where(moving, dot(grad, grad) * (w[head] + w[tail]) * (1.0 + 1e-10), 1.0)  # regular for taut straight chains
    upper = np.where(moving & moving[nxt], -dot(grad, grad[nxt]) * w[head], 0.0)
    lam = solve_edge_tridiagonal(topo, diag, upper, rate)
    dv_edge = lam[:, None] * grad
    dv = scatter_vectors(np.concatenate([head, tail]), np.concatenate([dv_edge, -dv_edge]), topo.n_vertices)
    return v - w[:, None] * dv
