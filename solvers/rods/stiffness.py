"""Gauss–Newton stiffness of the discrete elastic rod about its *current* configuration (ch. 6 eq. 2–3, §5, §7).

The strains of joint i are its two material curvatures ω_i^{i−1}, ω_i^i (eq. 2) and its integrated twist
``m_i = θ^i − θ^{i−1} + r_i``; the energy is ``Σ_i ½ sᵢᵀ W_i s_i`` (up to the natural strains) with
``W_i = diag(B̄^{i−1}/l̄_i, B̄^i/l̄_i, 2β_i/l̄_i)`` (eq. 3 and the twist energy). Its Gauss–Newton Hessian
``K = Σ_i J_iᵀ W_i J_i`` (``J_i = ∂s_i/∂(x_{i−1}, x_i, x_{i+1}, θ^{i−1}, θ^i)``, 5 × 11) is symmetric positive
semi-definite and *local* (banded) when the reference frames are transported in time edge by edge (the
time-parallel reference frame: a centerline variation moves each edge's frame by the parallel transport of its
own tangent, ch. 6 §4.2.2, and the twist picks up the reference-twist change). Derivatives (FD-tested in
``tests/solvers/test_rods_stiffness.py``)::

    ∂(κb)/∂e^{i−1} = (−2[e^i]× − κb (|e^i| t^{i−1} + e^i)ᵀ)/D,   ∂(κb)/∂e^i = (2[e^{i−1}]× − κb (|e^{i−1}| t^i + e^{i−1})ᵀ)/D
    ∂ω^j/∂e = (m2^j, −m1^j)ᵀ ∂(κb)/∂e        (the transport term −(κb·t^j)(m·δt^j) vanishes: κb ⊥ t^j)
    ∂ω^j/∂θ^j = (ω2^j, −ω1^j)
    ∂m_i/∂e^{i−1} = ∂m_i/∂e^i·(|e^i|/|e^{i−1}|) = κb/(2|e^{i−1}|) ... see ``twist_edge_gradients``;  ∂m_i/∂θ^{i∓1} = ∓1

with D = |e^{i−1}||e^i| + e^{i−1}·e^i. Because the strains are invariant under rigid motions (a rotation Ω moves
x by Ω × x and each edge's θ by Ω·t^j relative to its transported frame), K annihilates rigid motions exactly — the
straight-rod stencil of the implicit step does not, which damps the rigid rotation of curved rods (a helical
spring turning about its axis). Eliminating θ (quasistatic, §5) gives the centerline stiffness
``K_xx − K_xθ K_θθ⁻¹ K_θx``, which the implicit step uses implicitly by carrying the θ-rates as extra unknowns.

Extensible rods add ``(k/|ē|) t tᵀ`` per edge (Gauss–Newton of the stretching energy).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .frames import cross, dot, material_frames
from .model import Geometry, RodModel

__all__ = ["strain_jacobians", "gauss_newton_stiffness"]


def _skew(a):
    m = np.zeros(a.shape[:-1] + (3, 3))
    m[..., 0, 1], m[..., 0, 2] = -a[..., 2], a[..., 1]
    m[..., 1, 0], m[..., 1, 2] = a[..., 2], -a[..., 0]
    m[..., 2, 0], m[..., 2, 1] = -a[..., 1], a[..., 0]
    return m


def strain_jacobians(model: RodModel, geo: Geometry, theta: np.ndarray):
    """Per joint ``(Jx (J, 5, 9), Jtheta (J, 5, 2), W (J, 5, 5))``.

    Strain rows: ω_i^{i−1} (2), ω_i^i (2), m_i (1); ``Jx`` columns: x_{i−1}, x_i, x_{i+1} (3 each, 1/m·rad),
    ``Jtheta`` columns: θ^{i−1}, θ^i (dimensionless); ``W`` the stiffness weights (N·m).
    """
    topo = model.topology
    jp, jn = topo.joint_prev_edge, topo.joint_next_edge
    m1, m2 = material_frames(geo.tangents, geo.u, theta)
    ep, en = geo.edges[jp], geo.edges[jn]
    lp, ln = geo.lengths[jp], geo.lengths[jn]
    tp, tn = geo.tangents[jp], geo.tangents[jn]
    kb = geo.kb
    D = geo.kb_denominator[:, None, None]
    dkb_dep = (-2.0 * _skew(en) - kb[:, :, None] * (ln[:, None] * tp + en)[:, None, :]) / D  # (J, 3, 3)
    dkb_den = (2.0 * _skew(ep) - kb[:, :, None] * (lp[:, None] * tn + ep)[:, None, :]) / D
    # vertex derivatives: e_p = x_i − x_{i−1}, e_n = x_{i+1} − x_i
    dkb_dx = np.concatenate([-dkb_dep, dkb_dep - dkb_den, dkb_den], axis=2)  # (J, 3, 9)
    Jn = len(kb)
    Jx = np.zeros((Jn, 5, 9))
    Jt = np.zeros((Jn, 5, 2))
    for row, (a, b), col in ((0, (m2[jp], -m1[jp]), 0), (2, (m2[jn], -m1[jn]), 1)):
        Jx[:, row] = np.einsum("ja,jak->jk", a, dkb_dx)
        Jx[:, row + 1] = np.einsum("ja,jak->jk", b, dkb_dx)
        w1, w2 = dot(kb, a), dot(kb, b)  # ω1, ω2 on that edge
        Jt[:, row, col] = w2
        Jt[:, row + 1, col] = -w1
    dm_dep, dm_den = twist_edge_gradients(geo, topo)
    Jx[:, 4, 0:3] = -dm_dep
    Jx[:, 4, 3:6] = dm_dep - dm_den
    Jx[:, 4, 6:9] = dm_den
    Jt[:, 4, 0] = -1.0
    Jt[:, 4, 1] = 1.0
    inv_l = 1.0 / model.rest_joint_lengths
    B = model.bending_stiffness
    W = np.zeros((Jn, 5, 5))
    W[:, 0:2, 0:2] = B[jp] * inv_l[:, None, None]
    W[:, 2:4, 2:4] = B[jn] * inv_l[:, None, None]
    W[:, 4, 4] = 2.0 * model.twist_stiffness * inv_l
    return Jx, Jt, W


def twist_edge_gradients(geo: Geometry, topo):
    """``(∂m_i/∂e^{i−1}, ∂m_i/∂e^i)`` ``(J, 3)`` each, 1/m: the change of the reference twist when each edge's
    frame is parallel-transported with its own tangent, ``κb/(2|e^{i−1}|)`` and ``κb/(2|e^i|)``."""
    lp, ln = geo.lengths[topo.joint_prev_edge], geo.lengths[topo.joint_next_edge]
    return geo.kb / (2.0 * lp)[:, None], geo.kb / (2.0 * ln)[:, None]


def gauss_newton_stiffness(model: RodModel, geo: Geometry, theta: np.ndarray, dense: bool = False):
    """``(3N + E, 3N + E)`` Gauss–Newton Hessian of the elastic energy in (x, θ) (module docstring): a scipy CSR
    matrix, or a numpy array with ``dense`` (for small rods, where sparse overhead dominates).

    Unknown order: ``3k + c`` for vertex k's coordinate c, then ``3N + j`` for edge j's θ. Units N/m, N, N·m.
    """
    topo = model.topology
    N = topo.n_vertices
    Jx, Jt, W = strain_jacobians(model, geo, theta)
    Jfull = np.concatenate([Jx, Jt], axis=2)  # (J, 5, 11)
    Kloc = np.einsum("jsa,jst,jtb->jab", Jfull, W, Jfull)  # (J, 11, 11)
    vtx = np.stack([topo.joint_prev_vertex, topo.joint_vertex, topo.joint_next_vertex], axis=1)  # (J, 3)
    dofs = np.concatenate([(3 * vtx[:, :, None] + np.arange(3)).reshape(-1, 9),
                           3 * N + np.stack([topo.joint_prev_edge, topo.joint_next_edge], axis=1)], axis=1)  # (J, 11)
    rows = np.broadcast_to(dofs[:, :, None], Kloc.shape).ravel()
    cols = np.broadcast_to(dofs[:, None, :], Kloc.shape).ravel()
    vals = Kloc.ravel()
    if model.stretch_stiffness is not None:
        k = model.stretch_stiffness / model.rest_lengths
        tt = k[:, None, None] * geo.tangents[:, :, None] * geo.tangents[:, None, :]  # (E, 3, 3)
        blk = np.concatenate([np.concatenate([tt, -tt], axis=2), np.concatenate([-tt, tt], axis=2)], axis=1)  # (E, 6, 6)
        ed = np.concatenate([3 * topo.edge_head[:, None] + np.arange(3), 3 * topo.edge_tail[:, None] + np.arange(3)], axis=1)
        rows = np.concatenate([rows, np.broadcast_to(ed[:, :, None], blk.shape).ravel()])
        cols = np.concatenate([cols, np.broadcast_to(ed[:, None, :], blk.shape).ravel()])
        vals = np.concatenate([vals, blk.ravel()])
    n = 3 * N + topo.n_edges
    if dense:
        out = np.bincount(rows * n + cols, vals, n * n)
        return out.reshape(n, n)
    return sp.csr_matrix((vals, (rows, cols)), shape=(n, n))
