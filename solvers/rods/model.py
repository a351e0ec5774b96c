"""Discrete elastic rod energy and its derivatives (course notes ch. 6 §4–§7).

Conventions (``R`` rods, ``N`` vertices, ``E`` edges, ``J`` joints; see
:mod:`.topology`). SI units throughout: positions in m, bending stiffness
B̄ = E·I in N·m², twist stiffness β = G·J in N·m², stretch stiffness k = E·A
in N, energies in J, forces in N.

* Edges ``e^j``, lengths ``|e^j|``, unit tangents ``t^j``; rest lengths ``|ē^j|``.
* ``l̄_i = |ē^{i−1}| + |ē^i|`` per joint (twice the Voronoi length of §4.2).
* Curvature binormal ``(κb)_i`` (eq. 1), dimensionless.
* Bishop frame ``{t^j, u^j, v^j}`` transported from the first edge (§4.2.2);
  material frame at angle θ^j: ``m1 = cos θ u + sin θ v``, ``m2 = −sin θ u + cos θ v``.
* Material curvatures (eq. 2) ``ω_i^j = ((κb)_i·m2^j, −(κb)_i·m1^j)`` for
  ``j ∈ {i−1, i}``; ω̄ the same on the rest shape with θ = 0 (the rest
  material frame is the rest Bishop frame, §4.1.1).
* Bending energy (eq. 3) ``E_b = Σ_i 1/(2 l̄_i) Σ_j (ω_i^j − ω̄_i^j)ᵀ B̄^j (ω_i^j − ω̄_i^j)``
  with B̄^j a symmetric positive definite 2×2 matrix per edge (N·m²).
* Twist ``m_i = θ^i − θ^{i−1} + r_i`` where the reference twist r_i is 0 on
  the Bishop chain and, at a ring's closing joint, the angle from the
  transported frame ``P_0(u^{n−1})`` to ``u^0`` (tracked continuously, so it
  carries the ring's prescribed total twist and the holonomy of the loop).
  Twist energy ``E_t = Σ_i β_i (m_i − m̄_i)² / l̄_i`` (§4.2.2; m̄ natural twist,
  0 unless given).
* Optional stretching ``E_s = ½ Σ_j k_j (|e^j|/|ē^j| − 1)² |ē^j|`` for
  extensible rods.

The derivative formulas were checked against finite differences (tests in
``tests/solvers/test_rods_model.py``), which corrected two points of the
notes: the gradient of (κb)_i is used exactly (the notes' §7.1 formula drops
the terms along the tangents, valid only for inextensible variations), and the
bending Hessian in θ is used with its sign-indefinite part guarded (§5.1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .frames import (bishop_frames, bishop_from_reference, cross, dot, material_frames, normalize, parallel_transport,
                     perpendicular_unit, signed_angle)
from .topology import RodTopology

__all__ = ["RodModel", "Geometry", "scatter_vectors"]


def scatter_vectors(index: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """``out[index[k]] += values[k]`` for ``(K, 3)`` values → ``(n, 3)`` (bincount per coordinate)."""
    out = np.empty((n, 3))
    for c in range(3):
        out[:, c] = np.bincount(index, weights=values[:, c], minlength=n)
    return out


def _per_edge(value, topo: RodTopology, name: str, shape=()) -> np.ndarray:
    """Broadcast a scalar, per-rod ``(R, …)`` or per-edge ``(E, …)`` parameter to ``(E, …)``."""
    a = np.asarray(value, float)
    if a.shape == shape:
        return np.broadcast_to(a, (topo.n_edges,) + shape).copy()
    if a.shape == (topo.n_rods,) + shape:
        return a[topo.edge_rod].copy()
    if a.shape == (topo.n_edges,) + shape:
        return a.copy()
    raise ValueError(f"{name} must be a scalar, one value per rod or one per edge (got shape {a.shape})")


def _per_joint(value, topo: RodTopology, name: str) -> np.ndarray:
    a = np.asarray(value, float)
    if a.ndim == 0:
        return np.full(topo.n_joints, float(a))
    if a.shape == (topo.n_rods,):
        return a[topo.joint_rod].copy()
    if a.shape == (topo.n_joints,):
        return a.copy()
    raise ValueError(f"{name} must be a scalar, one value per rod or one per joint (got shape {a.shape})")


@dataclass
class Geometry:
    """Centerline quantities of one configuration (arrays as in the module docstring)."""

    x: np.ndarray  # (N, 3) positions, m
    edges: np.ndarray  # (E, 3)
    lengths: np.ndarray  # (E,)
    tangents: np.ndarray  # (E, 3)
    u: np.ndarray  # (E, 3) Bishop vectors
    v: np.ndarray  # (E, 3) t × u
    kb: np.ndarray  # (J, 3) curvature binormal (eq. 1)
    kb_denominator: np.ndarray  # (J,) |e^{i−1}||e^i| + e^{i−1}·e^i, m²


class RodModel:
    """Rest shape and stiffness of a batch of rods; evaluates E, ∂E/∂θ, ∂²E/∂θ², dE/dx.

    Parameters
    ----------
    topology : :class:`RodTopology`.
    rest_positions : ``(N, 3)`` rest centerline, m (also the natural curvature
        ω̄ unless ``naturally_straight``).
    bending_stiffness : B̄ in N·m² — a scalar α (isotropic), per rod ``(R,)``,
        per edge ``(E,)``, or full 2×2 matrices ``(2, 2)`` / ``(R, 2, 2)`` /
        ``(E, 2, 2)`` in the rest material (= rest Bishop) frame.
    twist_stiffness : β in N·m², scalar, ``(R,)`` or ``(J,)``.
    linear_density : ρA in kg/m, scalar, ``(R,)`` or ``(E,)``; lumped vertex
        masses are ρA × half of each adjacent rest edge.
    stretch_stiffness : k = E·A in N (scalar/``(R,)``/``(E,)``) for extensible
        rods; ``None`` for inextensible rods (the constraint is enforced by
        projection in the time stepper).
    naturally_straight : ω̄ = 0 (ignore the rest curvature); one flag or one per rod.
    natural_twist : m̄ per joint (radians), default 0.
    rest_u_first : ``(R, 3)`` Bishop vector on each first rest edge; default
        world +Z made perpendicular (+X for near-vertical first edges).
    """

    def __init__(self, topology: RodTopology, rest_positions, *, bending_stiffness, twist_stiffness,
                 linear_density=1.0, stretch_stiffness=None, naturally_straight=False, natural_twist=0.0,
                 rest_u_first=None):
        topo = topology
        self.topology = topo
        x = np.asarray(rest_positions, float)
        if x.shape != (topo.n_vertices, 3):
            raise ValueError(f"rest positions must be ({topo.n_vertices}, 3), got {x.shape}")
        if not np.isfinite(x).all():
            raise ValueError("the rest positions have NaN or infinite coordinates")
        e = x[topo.edge_head] - x[topo.edge_tail]
        rl = np.linalg.norm(e, axis=1)
        scale = max(float(np.ptp(x, axis=0).max()), 1e-300)
        if np.any(rl <= 1e-9 * scale):
            j = int(np.argmin(rl))
            raise ValueError(f"rod {int(topo.edge_rod[j])} has a zero-length edge ({int(topo.edge_local[j])}); remove duplicate points")
        t = e / rl[:, None]
        cos_turn = dot(t[topo.joint_prev_edge], t[topo.joint_next_edge])
        if np.any(cos_turn < -0.999):
            i = int(np.argmin(cos_turn))
            raise ValueError(f"rod {int(topo.joint_rod[i])} folds back on itself at vertex {int(topo.joint_vertex[i] - topo.vertex_offset[topo.joint_rod[i]])} (turning angle near 180°)")
        self.rest_positions = x.copy()
        self.rest_lengths = rl  # (E,) m
        self.rest_joint_lengths = rl[topo.joint_prev_edge] + rl[topo.joint_next_edge]  # (J,) l̄_i, m
        self.rod_lengths = topo.sum_per_rod(rl, "edge")  # (R,) m

        B = np.asarray(bending_stiffness, float)
        if B.shape[-2:] == (2, 2) and B.ndim >= 2:
            Bm = _per_edge(B, topo, "bending_stiffness", (2, 2))
        else:
            a = _per_edge(B, topo, "bending_stiffness")
            Bm = a[:, None, None] * np.eye(2)
        Bm = 0.5 * (Bm + np.swapaxes(Bm, 1, 2))
        ev = np.linalg.eigvalsh(Bm)
        if not np.isfinite(Bm).all() or np.any(ev[:, 0] <= 0):
            raise ValueError("the bending stiffness must be positive (a symmetric positive definite 2×2 matrix per edge), N·m²")
        self.bending_stiffness = Bm  # (E, 2, 2) N·m²
        self.bending_stiffness_max = ev[:, 1]  # (E,) largest eigenvalue
        self.twist_stiffness = _per_joint(twist_stiffness, topo, "twist_stiffness")  # (J,) N·m²
        if not np.isfinite(self.twist_stiffness).all() or np.any(self.twist_stiffness < 0):
            raise ValueError("the twist stiffness must be ≥ 0 N·m²")
        rho = _per_edge(linear_density, topo, "linear_density")
        if not np.isfinite(rho).all() or np.any(rho <= 0):
            raise ValueError("the linear density must be positive, kg/m")
        self.linear_density = rho  # (E,) kg/m
        half = 0.5 * rho * rl
        self.vertex_mass = np.bincount(topo.edge_tail, half, topo.n_vertices) + np.bincount(topo.edge_head, half, topo.n_vertices)
        self.vertex_rest_length = np.bincount(topo.edge_tail, 0.5 * rl, topo.n_vertices) + np.bincount(topo.edge_head, 0.5 * rl, topo.n_vertices)
        if stretch_stiffness is None:
            self.stretch_stiffness = None
        else:
            k = _per_edge(stretch_stiffness, topo, "stretch_stiffness")
            if not np.isfinite(k).all() or np.any(k <= 0):
                raise ValueError("the stretch stiffness must be positive, N")
            self.stretch_stiffness = k  # (E,) N
        self.natural_twist = _per_joint(natural_twist, topo, "natural_twist")  # (J,) rad

        if rest_u_first is None:
            rest_u_first = perpendicular_unit(t[topo.first_edge])
        else:
            rest_u_first = np.asarray(rest_u_first, float).reshape(topo.n_rods, 3)
            rest_u_first = perpendicular_unit(t[topo.first_edge], rest_u_first)
        self.rest_u_first = rest_u_first
        rest_geo = self.geometry(x, rest_u_first)
        self.rest_closing_angle = self.closing_angles(rest_geo)  # (R,) rad (0 for open rods)
        J = topo.n_joints
        self.natural_curvature_prev = np.zeros((J, 2))  # ω̄_i^{i−1}
        self.natural_curvature_next = np.zeros((J, 2))  # ω̄_i^{i}
        curved = ~np.broadcast_to(np.asarray(naturally_straight, bool), (topo.n_rods,))[topo.joint_rod]
        if curved.any():
            wp, wn = self.material_curvatures(rest_geo, np.zeros(topo.n_edges))
            self.natural_curvature_prev[curved] = wp[curved]
            self.natural_curvature_next[curved] = wn[curved]
        iso = np.abs(Bm[:, 0, 1]) + np.abs(Bm[:, 0, 0] - Bm[:, 1, 1]) <= 1e-12 * Bm[:, 0, 0]
        straight = (np.abs(self.natural_curvature_prev).max(axis=1, initial=0) <= 1e-12) & (
            np.abs(self.natural_curvature_next).max(axis=1, initial=0) <= 1e-12)
        rod_iso = np.bincount(topo.edge_rod, ~iso, topo.n_rods) == 0
        rod_straight = np.bincount(topo.joint_rod, ~straight, topo.n_rods) == 0
        #: rods whose quasistatic θ has the closed form of §5.1 (isotropic and naturally straight)
        self.simple_rods = rod_iso & rod_straight

    # ------------------------------------------------------------------ geometry
    def geometry(self, x, u_first) -> Geometry:
        """Edges, tangents, Bishop frame (from ``u_first`` ``(R, 3)``) and κb of positions ``x`` ``(N, 3)``."""
        topo = self.topology
        e = x[topo.edge_head] - x[topo.edge_tail]
        l = np.linalg.norm(e, axis=1)
        t = e / l[:, None]
        u = bishop_frames(topo, t, u_first)
        return self._geometry(x, e, l, t, u)

    def _geometry(self, x, e, l, t, u) -> Geometry:
        topo = self.topology
        ep, en = e[topo.joint_prev_edge], e[topo.joint_next_edge]
        den = l[topo.joint_prev_edge] * l[topo.joint_next_edge] + dot(ep, en)
        kb = 2.0 * cross(ep, en) / den[:, None]
        return Geometry(x=x, edges=e, lengths=l, tangents=t, u=u, v=cross(t, u), kb=kb, kb_denominator=den)

    def closing_angles(self, geo: Geometry) -> np.ndarray:
        """Raw closing angle per rod (radians in (−π, π]; 0 for open rods): the angle about t^0
        from the transported last Bishop vector ``P_0(u^{n−1})`` to ``u^0``."""
        topo = self.topology
        out = np.zeros(topo.n_rods)
        rings = np.flatnonzero(topo.closed)
        if len(rings):
            f, l = topo.first_edge[rings], topo.last_edge[rings]
            moved = parallel_transport(geo.tangents[l], geo.tangents[f], geo.u[l])
            out[rings] = signed_angle(moved, geo.u[f], geo.tangents[f])
        return out

    # ------------------------------------------------------------------ strains
    def material_curvatures(self, geo: Geometry, theta, frames=None):
        """``(ω_i^{i−1}, ω_i^i)``, each ``(J, 2)`` (eq. 2), for edge angles θ ``(E,)``."""
        topo = self.topology
        m1, m2 = material_frames(geo.tangents, geo.u, theta) if frames is None else frames
        jp, jn = topo.joint_prev_edge, topo.joint_next_edge
        wp = np.stack([dot(geo.kb, m2[jp]), -dot(geo.kb, m1[jp])], axis=1)
        wn = np.stack([dot(geo.kb, m2[jn]), -dot(geo.kb, m1[jn])], axis=1)
        return wp, wn

    def twist(self, theta, ref_twist) -> np.ndarray:
        """Integrated twist ``m_i = θ^i − θ^{i−1} + r_i`` ``(J,)`` (radians)."""
        topo = self.topology
        return theta[topo.joint_next_edge] - theta[topo.joint_prev_edge] + ref_twist

    # ------------------------------------------------------------------ energies
    def energy_terms(self, geo: Geometry, theta, ref_twist, per_rod=False):
        """``{'bend', 'twist', 'stretch'}`` energies in J (totals, or ``(R,)`` with ``per_rod``)."""
        topo = self.topology
        wp, wn = self.material_curvatures(geo, theta)
        B = self.bending_stiffness
        dp = wp - self.natural_curvature_prev
        dn = wn - self.natural_curvature_next
        bend_j = (np.einsum("ja,jab,jb->j", dp, B[topo.joint_prev_edge], dp)
                  + np.einsum("ja,jab,jb->j", dn, B[topo.joint_next_edge], dn)) / (2.0 * self.rest_joint_lengths)
        m = self.twist(theta, ref_twist) - self.natural_twist
        twist_j = self.twist_stiffness * m**2 / self.rest_joint_lengths
        if self.stretch_stiffness is not None:
            strain = geo.lengths / self.rest_lengths - 1.0
            stretch_e = 0.5 * self.stretch_stiffness * strain**2 * self.rest_lengths
        else:
            stretch_e = np.zeros(topo.n_edges)
        if per_rod:
            return {"bend": topo.sum_per_rod(bend_j, "joint"), "twist": topo.sum_per_rod(twist_j, "joint"),
                    "stretch": topo.sum_per_rod(stretch_e, "edge")}
        return {"bend": float(bend_j.sum()), "twist": float(twist_j.sum()), "stretch": float(stretch_e.sum())}

    def energy(self, geo: Geometry, theta, ref_twist) -> float:
        """Total elastic energy E = E_b + E_t (+ E_s), J."""
        return float(sum(self.energy_terms(geo, theta, ref_twist).values()))

    # ------------------------------------------------------------------ θ derivatives (§5.1)
    def _bending_theta_terms(self, geo, theta, frames=None):
        topo = self.topology
        wp, wn = self.material_curvatures(geo, theta, frames)
        B = self.bending_stiffness
        Bp, Bn = B[topo.joint_prev_edge], B[topo.joint_next_edge]
        gp = np.einsum("jab,jb->ja", Bp, wp - self.natural_curvature_prev)  # B̄(ω − ω̄)
        gn = np.einsum("jab,jb->ja", Bn, wn - self.natural_curvature_next)
        return wp, wn, Bp, Bn, gp, gn

    def _theta_gradient_parts(self, theta, ref_twist, wp, wn, gp, gn):
        topo = self.topology
        E = topo.n_edges
        inv_l = 1.0 / self.rest_joint_lengths
        # ∂ω/∂θ = −Jω = (ω2, −ω1)
        sp = (wp[:, 1] * gp[:, 0] - wp[:, 0] * gp[:, 1]) * inv_l
        sn = (wn[:, 1] * gn[:, 0] - wn[:, 0] * gn[:, 1]) * inv_l
        s = np.bincount(topo.joint_prev_edge, sp, E) + np.bincount(topo.joint_next_edge, sn, E)
        tau = 2.0 * self.twist_stiffness * (self.twist(theta, ref_twist) - self.natural_twist) * inv_l  # ∂E/∂m_i
        tw = np.bincount(topo.joint_next_edge, tau, E) - np.bincount(topo.joint_prev_edge, tau, E)
        return s, tw, tau

    def theta_gradient(self, geo: Geometry, theta, ref_twist, parts=False):
        """∂E/∂θ^j ``(E,)`` in N·m (eq. 7): bending ``(1/l̄_i)(−Jω_i^j)ᵀB̄^j(ω_i^j − ω̄_i^j)`` + twist.

        With ``parts`` returns ``(bending part s, twist part)``.
        """
        wp, wn, _, _, gp, gn = self._bending_theta_terms(geo, theta)
        s, tw, _ = self._theta_gradient_parts(theta, ref_twist, wp, wn, gp, gn)
        return (s, tw) if parts else s + tw

    def theta_hessian(self, geo: Geometry, theta, gauss_newton=False):
        """Tridiagonal ∂²E/∂θ² as ``(diag (E,), upper (E,))``; ``upper[j] = H[j, next(j)]``.

        Bending adds to the diagonal ``(1/l̄)[(Jω)ᵀB̄(Jω) − ωᵀB̄(ω − ω̄)]`` (§5.1);
        ``gauss_newton`` drops the second, sign-indefinite term (a positive
        semi-definite Hessian for the line-search fallback). Twist adds
        ``2β/l̄`` to both diagonals and ``−2β/l̄`` off the diagonal.
        """
        topo = self.topology
        E = topo.n_edges
        wp, wn, Bp, Bn, gp, gn = self._bending_theta_terms(geo, theta)
        inv_l = 1.0 / self.rest_joint_lengths
        Jwp = np.stack([-wp[:, 1], wp[:, 0]], axis=1)
        Jwn = np.stack([-wn[:, 1], wn[:, 0]], axis=1)
        hp = np.einsum("ja,jab,jb->j", Jwp, Bp, Jwp)
        hn = np.einsum("ja,jab,jb->j", Jwn, Bn, Jwn)
        if not gauss_newton:
            hp = hp - dot(wp, gp)
            hn = hn - dot(wn, gn)
        k = 2.0 * self.twist_stiffness * inv_l
        diag = np.bincount(topo.joint_prev_edge, hp * inv_l + k, E) + np.bincount(topo.joint_next_edge, hn * inv_l + k, E)
        upper = np.zeros(E)
        upper[topo.joint_prev_edge] = -k
        return diag, upper

    # ------------------------------------------------------------------ centerline gradient (§6, §7.1)
    def holonomy_gradient_terms(self, geo: Geometry):
        """Per-joint gradients of the holonomy ψ_i (eq. 9), ``(J, 3)`` each, at the
        previous, middle and next vertex: ``∇_{i−1}ψ_i = (κb)_i/(2|e^{i−1}|)``,
        ``∇_{i+1}ψ_i = −(κb)_i/(2|e^i|)``, ``∇_iψ_i = −(∇_{i−1} + ∇_{i+1})ψ_i`` (1/m)."""
        topo = self.topology
        gp = geo.kb / (2.0 * geo.lengths[topo.joint_prev_edge])[:, None]
        gn = -geo.kb / (2.0 * geo.lengths[topo.joint_next_edge])[:, None]
        return gp, -(gp + gn), gn

    def holonomy_coefficients(self, edge_weights, ring_weights):
        """Joint weights C_k with ``Σ_j edge_weights[j] ∇Ψ^j + Σ_rings ring_weights[r] ∇r_r = Σ_k C_k ∇ψ_k``.

        ``Ψ^j = Σ_{chain joints k ≤ j} ψ_k`` (eq. 10) is the rotation of the
        Bishop frame at edge j under a centerline variation; a ring's closing
        reference twist varies by ``−Σ_{all joints} ψ_k``.
        """
        topo = self.topology
        suffix = topo.edge_suffix_sum(edge_weights)
        C = np.where(topo.joint_closing, 0.0, suffix[topo.joint_next_edge])
        C = C - ring_weights[topo.joint_rod]
        return C

    def position_gradient(self, geo: Geometry, theta, ref_twist, prescribed=None) -> np.ndarray:
        """dE/dx ``(N, 3)`` in N, the negative elastic force.

        θ is held fixed against the Bishop frame on free edges (where the
        quasistatic condition ∂E/∂θ = 0 makes this the total derivative) and
        the material frame is held fixed in space on ``prescribed`` edges
        ``(E,)`` bool (clamps: θ^j varies by −∇Ψ^j, the clamped-end term of
        §7.1). Terms: the bending energy through (κb)_i (eq. 11, first part),
        the rotation of the Bishop frames (eq. 11, −Jω∇Ψ; eq. 10), twist through
        the clamp and ring-closing terms, and stretching.
        """
        topo = self.topology
        N = topo.n_vertices
        E = topo.n_edges
        inv_l = 1.0 / self.rest_joint_lengths
        m1, m2 = material_frames(geo.tangents, geo.u, theta)
        wp, wn, _, _, gp_, gn_ = self._bending_theta_terms(geo, theta, (m1, m2))
        jp, jn = topo.joint_prev_edge, topo.joint_next_edge
        # ∂E_b/∂(κb)_i = (1/l̄_i) Σ_j (m2^j g_0 − m1^j g_1),  g = B̄(ω − ω̄)
        g = ((m2[jp] * gp_[:, :1] - m1[jp] * gp_[:, 1:]) + (m2[jn] * gn_[:, :1] - m1[jn] * gn_[:, 1:])) * inv_l[:, None]
        ep, en = geo.edges[jp], geo.edges[jn]
        lp, ln = geo.lengths[jp], geo.lengths[jn]
        tp, tn = geo.tangents[jp], geo.tangents[jn]
        kbg = dot(geo.kb, g)[:, None]
        D = geo.kb_denominator[:, None]
        dE_dep = (2.0 * cross(en, g) - kbg * (ln[:, None] * tp + en)) / D
        dE_den = (2.0 * cross(g, ep) - kbg * (lp[:, None] * tn + ep)) / D
        dE_de = scatter_vectors(np.concatenate([jp, jn]), np.concatenate([dE_dep, dE_den]), E)
        if self.stretch_stiffness is not None:
            strain = geo.lengths / self.rest_lengths - 1.0
            dE_de += (self.stretch_stiffness * strain)[:, None] * geo.tangents
        grad = scatter_vectors(np.concatenate([topo.edge_head, topo.edge_tail]), np.concatenate([dE_de, -dE_de]), N)
        # frame rotation: Σ_j c_j ∇Ψ^j, with c = s on free edges and −(twist part) on prescribed ones
        s, tw, tau = self._theta_gradient_parts(theta, ref_twist, wp, wn, gp_, gn_)
        c = s.copy()
        if prescribed is not None and np.any(prescribed):
            c[prescribed] = -tw[prescribed]
        ring_w = np.zeros(topo.n_rods)
        closing = np.flatnonzero(topo.joint_closing)
        ring_w[topo.joint_rod[closing]] = tau[closing]  # ∂E/∂r at the closing joint
        C = self.holonomy_coefficients(c, ring_w)
        hp, hm, hn = self.holonomy_gradient_terms(geo)
        grad += scatter_vectors(np.concatenate([topo.joint_prev_vertex, topo.joint_vertex, topo.joint_next_vertex]),
                                np.concatenate([C[:, None] * hp, C[:, None] * hm, C[:, None] * hn]), N)
        return grad

    # ------------------------------------------------------------------ frames in time (§4.2.2)
    def transport_in_time(self, geo_old: Geometry, x_new):
        """Re-adapt the Bishop frame after the centerline moved to ``x_new``.

        ``u^0`` of each rod is parallel-transported in time from the old to the
        new first tangent, then transported along the rod (§4.2.2). Returns
        ``(geo_new, dpsi)`` where ``dpsi`` ``(E,)`` is the angle by which each new
        Bishop vector is rotated about its tangent from the time-transported
        old one (the finite version of Ψ^j, §6.1).
        """
        topo = self.topology
        x_new = np.asarray(x_new, float)
        e = x_new[topo.edge_head] - x_new[topo.edge_tail]
        l = np.linalg.norm(e, axis=1)
        t_new = e / l[:, None]
        reference = parallel_transport(geo_old.tangents, t_new, geo_old.u)
        reference = normalize(reference - dot(reference, t_new)[:, None] * t_new)
        u, dpsi = bishop_from_reference(topo, t_new, reference)
        return self._geometry(x_new, e, l, t_new, u), dpsi
