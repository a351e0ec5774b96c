"""Time stepping of discrete elastic rods (course notes ch. 6 §7.2, §8; ch. 12).

One :class:`RodSimulation` advances any number of rods together — every
array is over all rods' vertices/edges, no Python loop per strand. Per time
step ``h`` (Algorithm 1 of ch. 6):

1. forces ``f = −dE/dx + m g`` with θ quasistatic (§7.1);
2. velocity update, either
   * ``'symplectic'`` — symplectic Euler (§7.2; ch. 12 §3.2): ``v⁺ = v + h M⁻¹ f``
     (viscous drag ``−γ v`` per unit length treated implicitly), or
   * ``'implicit'`` — linearly implicit Euler with the inextensibility
     constraints linearised in the step::

         [ A  Gᵀ ] [v⁺]   [ M v + h f ]        A = M + hD + h²K,
         [ G  0  ] [λ ] = [ −C(x)/h   ],       G = ∂C/∂x,

     where K is a constant, positive semi-definite stiffness — the
     Gauss–Newton bending Hessian of a straight rod,
     ``(λ_max(B̄^{i−1}) + λ_max(B̄^i))/l̄_i · b_i b_iᵀ`` with the curvature stencil
     ``b_i = (1/|ē^{i−1}|, −1/|ē^{i−1}| − 1/|ē^i|, 1/|ē^i|)``, on all three
     coordinates (plus ``k/|ē|`` per edge for extensible rods, which skip G).
     The saddle-point matrix is banded once its unknowns are ordered along the
     rods, so one sparse LU per step costs O(N). This removes the explicit
     ``h ∝ l²`` limit of bending (high modes are damped, low modes are
     accurate), and its fixed points are exactly the constrained equilibria
     (an implicit step followed by a mass-metric projection is not).
     With ``implicit_stiffness='current'`` K is instead the Gauss–Newton Hessian
     of the strains about the current state in (x, θ) (:mod:`.stiffness`), with
     the θ-rates as extra unknowns (:meth:`_current_implicit_velocity`): it
     annihilates rigid motions, so curved rods' rotations are not damped;
3. ``x ← x + h v⁺``, clamped vertices placed on their schedule;
4. manifold projection onto inextensible edges (§8.1): Goldenthal's fast
   projection (``'fast'``) or its SHAKE variant with the constraint gradients
   of the step's start (``'shake'``: symplectic, conserves momenta exactly,
   falls back to ``'fast'`` when edges turn too far in one step); then the
   velocity update ``v ← (x_projected − x_old)/h``;
5. the Bishop frame is transported in time (§4.2.2), clamped material frames
   are kept fixed in space (θ^j −= ΔΨ^j) and twisted by their schedule, ring
   closing twists follow the holonomy, and θ is re-solved quasistatically (§5).

SI units: m, s, kg, N; stiffnesses of :class:`~.model.RodModel`.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import scipy.linalg
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .contact import contact_candidates, resolve_contacts
from .frames import cross, material_frames
from .model import RodModel
from .projection import fast_projection, max_strain, project_velocities
from .quasistatic import solve_theta
from .rigid import BodyState, ProjectionCoupling

__all__ = ["RodSimulation", "wrap_angle"]


def wrap_angle(a):
    """Angles mapped to (−π, π]."""
    return np.angle(np.exp(1j * np.asarray(a, float)))


def _per_rod_bool(value, n_rods, name):
    a = np.asarray(value, bool)
    if a.ndim == 0:
        return np.full(n_rods, bool(a))
    if a.shape != (n_rods,):
        raise ValueError(f"{name} must be one flag or one per rod")
    return a.copy()


class RodSimulation:
    """Stateful rod dynamics: validate in ``__init__``, then :meth:`advance`, :meth:`step`, :meth:`iter_frames`.

    ``dense_limit`` (class attribute): the ``'current'`` implicit step solves with dense LU up to this many
    (x, θ) unknowns (3N + E) and with sparse LU above (measured crossover, see :meth:`_current_implicit_velocity`).

    Parameters
    ----------
    model : :class:`RodModel` (rest shape, stiffness, density).
    positions, velocities : initial ``(N, 3)`` state (m, m/s); default the rest shape at rest.
    clamp_start, clamp_end : per rod (or one flag): clamp the first / last edge
        (both its vertices and its material frame). Open rods only.
    twist_schedule : ``t ↦ (start (R,), end (R,))`` rotation in radians of the
        clamps' material frames about their edges at time t (s), e.g. an
        artist's "N turns over the shot"; default no rotation.
    translation_schedule : ``t ↦ (start (R, 3), end (R, 3))`` displacement in
        m of the clamped edges from their initial place (rigid translation).
    ring_twist : ``(R,)`` radians of twist added to each ring's material
        frame (its total twist Σ m_i starts at the initial holonomy + this).
    gravity : acceleration (3,) m/s².
    drag : viscous drag coefficient per unit length γ, N·s/m² (force −γ·v·length), scalar or ``(R,)``.
    dt : time step h in s; ``substeps`` steps make one :meth:`step` (frame).
    integrator : ``'implicit'`` (default) or ``'symplectic'``.
    projection : ``'fast'`` (Goldenthal et al. 2007) or ``'shake'`` (see step 4).
    projection_tol : relative edge-length tolerance of the projection.
    theta_tol : Newton tolerance (rad) of the quasistatic frame.
    implicit_weight : scale of h²K in the implicit step (≥ 0.5 keeps it stable; 1 default).
    contact_radius : capsule radius in m (scalar, ``(R,)`` or per edge ``(E,)``) for rod–rod and self-contact between
        non-adjacent edges (:mod:`.contact`); ``None`` disables contact.
    contact_iterations : Jacobi passes of the contact projection per round (two rounds per step,
        each followed by the inextensibility projection).
    colliders : :class:`~.contact.MeshColliders` (static triangle meshes) or ``None``.
    collider_radius : rod radius in m against colliders (scalar, ``(R,)``, per edge or per vertex ``(N,)``); default the
        ``contact_radius``, else 0.
    collider_schedule : ``t ↦ (V, 3)`` collider vertex positions at time t (s) for animated colliders
        (same triangles); the colliders are moved to the step's end time before contacts are resolved.
    implicit_stiffness : the stiffness K of the implicit step: ``'straight'`` (default) the constant straight-rod
        stencil of the module docstring, or ``'current'`` the Gauss–Newton Hessian about the current configuration
        in (x, θ) (:mod:`.stiffness`; θ-rates are extra unknowns of the step, assembled and factorised every step).
        ``'current'`` annihilates rigid motions, so curved rods (helical springs) are not damped by it.
    bodies : list of :class:`~.rigid.RigidBody` welded to rod ends (§8; one per rod end, not at a
        clamped end), integrated by this simulation (:mod:`.rigid`); gravity acts on them too. With
        bodies the projection is always ``'fast'`` (the coupled metric of §8.1).
    """

    dense_limit = 200

    def __init__(self, model: RodModel, positions=None, velocities=None, *, clamp_start=False, clamp_end=False,
                 twist_schedule: Callable | None = None, translation_schedule: Callable | None = None,
                 ring_twist=0.0, gravity=(0.0, 0.0, 0.0), drag=0.0, dt: float = 1e-3, substeps: int = 1,
                 integrator: str = "implicit", projection_tol: float = 1e-10, theta_tol: float = 1e-10,
                 max_projection_iter: int = 25, projection: str = "fast", implicit_weight: float = 1.0,
                 contact_radius=None, contact_iterations: int = 4, colliders=None, collider_radius=None,
                 bodies=None, collider_schedule: Callable | None = None, implicit_stiffness: str = "straight"):
        topo = model.topology
        self.model = model
        self.topology = topo
        R, N = topo.n_rods, topo.n_vertices
        x = model.rest_positions.copy() if positions is None else np.array(positions, float)
        v = np.zeros((N, 3)) if velocities is None else np.array(velocities, float)
        if x.shape != (N, 3) or v.shape != (N, 3):
            raise ValueError(f"positions and velocities must be ({N}, 3)")
        if not (np.isfinite(x).all() and np.isfinite(v).all()):
            raise ValueError("the initial state has NaN or infinite values")
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError("the time step must be a positive number of seconds")
        if int(substeps) < 1:
            raise ValueError("substeps must be at least 1")
        if integrator not in ("implicit", "symplectic"):
            raise ValueError("integrator must be 'implicit' or 'symplectic'")
        if projection not in ("fast", "shake"):
            raise ValueError("projection must be 'fast' or 'shake'")
        self.projection = projection
        self.implicit_weight = float(implicit_weight)
        if implicit_stiffness not in ("straight", "current"):
            raise ValueError("implicit_stiffness must be 'straight' or 'current'")
        self.implicit_stiffness = implicit_stiffness
        cs = _per_rod_bool(clamp_start, R, "clamp_start")
        ce = _per_rod_bool(clamp_end, R, "clamp_end")
        if np.any((cs | ce) & topo.closed):
            raise ValueError("closed rods (rings) cannot be clamped")
        self.clamp_start, self.clamp_end = cs, ce
        self.dt = float(dt)
        self.substeps = int(substeps)
        self.integrator = integrator
        self.projection_tol = float(projection_tol)
        self.max_projection_iter = int(max_projection_iter)
        self.theta_tol = float(theta_tol)
        self.gravity = np.asarray(gravity, float).reshape(3)
        drag = np.asarray(drag, float)
        if drag.ndim == 0:
            drag = np.full(R, float(drag))
        if drag.shape != (R,) or np.any(drag < 0) or not np.isfinite(drag).all():
            raise ValueError("drag must be ≥ 0 N·s/m², one value or one per rod")
        self.vertex_drag = drag[topo.vertex_rod] * model.vertex_rest_length  # (N,) N·s/m
        self.twist_schedule = twist_schedule
        if contact_radius is None:
            self.contact_radius = None
        else:
            cr = np.asarray(contact_radius, float)
            per_edge = cr.shape == (topo.n_edges,) and topo.n_edges != R
            cr = cr if per_edge else np.broadcast_to(cr, (R,))
            if not np.isfinite(cr).all() or np.any(cr <= 0):
                raise ValueError("the contact radius must be a positive length in metres")
            self.contact_radius = cr.copy() if per_edge else cr[topo.edge_rod].copy()  # (E,) m
            # neighbours along a rod always overlap: skip pairs closer than the capsules' reach
            self.contact_exclude = int(np.ceil(2.0 * cr.max() / model.rest_lengths.min())) + 1
        self.contact_iterations = int(contact_iterations)
        self.colliders = colliders
        if colliders is not None:
            cr = collider_radius if collider_radius is not None else (contact_radius if contact_radius is not None else 0.0)
            cr = np.asarray(cr, float)
            if cr.shape == (topo.n_edges,) and topo.n_edges != R:  # per edge → per vertex (mean of its edges)
                cnt = np.bincount(topo.edge_tail, None, N) + np.bincount(topo.edge_head, None, N)
                cr = (np.bincount(topo.edge_tail, cr, N) + np.bincount(topo.edge_head, cr, N)) / cnt
            per_vertex = cr.shape == (N,) and N != R
            cr = cr if per_vertex else np.broadcast_to(cr, (R,))
            if not np.isfinite(cr).all() or np.any(cr < 0):
                raise ValueError("the collider radius must be a length ≥ 0 in metres")
            self.collider_radius = cr.copy() if per_vertex else cr[topo.vertex_rod].copy()  # (N,) m
        self.collider_schedule = collider_schedule
        if collider_schedule is not None and colliders is None:
            raise ValueError("a collider schedule needs colliders")
        self.last_collider_contacts = 0
        self.last_contacts = 0
        self.last_penetration = 0.0
        self.translation_schedule = translation_schedule

        # clamped vertices and edges
        fixed = np.zeros(N, bool)
        prescribed = np.zeros(topo.n_edges, bool)
        fv, lv = topo.first_vertex, topo.last_vertex
        fixed[fv[cs]] = fixed[fv[cs] + 1] = True
        fixed[lv[ce]] = fixed[lv[ce] - 1] = True
        prescribed[topo.first_edge[cs]] = True
        prescribed[topo.last_edge[ce]] = True
        self.fixed = fixed
        self.prescribed = prescribed
        # rigid bodies welded to rod ends (§8): their two vertices move with the body
        welded = np.zeros(N, bool)
        bodies = list(bodies) if bodies is not None else []
        if bodies:
            for b in bodies:
                if not 0 <= int(b.rod) < R:
                    raise ValueError("a rigid body names a rod that does not exist")
                if (b.end == "start" and cs[int(b.rod)]) or (b.end == "end" and ce[int(b.rod)]):
                    raise ValueError(f"rod {int(b.rod)}: its {b.end} is clamped and cannot also carry a rigid body")
                k = int(b.rod)
                welded[[fv[k], fv[k] + 1] if b.end == "start" else [lv[k], lv[k] - 1]] = True
                prescribed[topo.first_edge[k] if b.end == "start" else topo.last_edge[k]] = True
            # the connection edge's other vertex must be free, else the body is over-constrained
            e_conn = np.flatnonzero(welded[topo.edge_head] ^ welded[topo.edge_tail])
            other = np.where(welded[topo.edge_head[e_conn]], topo.edge_tail[e_conn], topo.edge_head[e_conn])
            if np.any(fixed[other]) or len(np.unique(other)) < len(other):
                raise ValueError("a rod with a rigid body is too short: it needs a free vertex between the body and the other end")
            if projection == "shake":
                projection = "fast"  # the coupled projection of §8.1 uses the current gradients
                self.projection = projection
        self.welded = welded
        self.inverse_mass = np.where(fixed | welded, 0.0, 1.0 / model.vertex_mass)
        self._clamp_origin = x.copy()
        if model.stretch_stiffness is None:
            # start on the constraint manifold: project positions, then remove edge-stretching velocities
            x, _, strain = fast_projection(topo, x, self.inverse_mass, model.rest_lengths, tol=self.projection_tol,
                                           max_iter=self.max_projection_iter)
            if not strain < 1e-6:
                raise ValueError("the initial positions are too far from the rest edge lengths to be made inextensible")
        self.bodies = BodyState(bodies, topo, model, x) if bodies else None
        if self.bodies is not None:  # welded vertices move rigidly with their bodies
            bv, bw = self.bodies.velocity()
            wv = self.bodies.vertices
            v[wv] = bv[:, None, :] + cross(bw[:, None, :], x[wv] - self.bodies.r[:, None, :])
        if model.stretch_stiffness is None:  # remove edge-stretching velocities (bodies and clamps held)
            v = project_velocities(topo, x, v, self.inverse_mass)
        v[fixed] = 0.0

        # frames: u^0 transported in time from the rest shape to the initial one
        rest_geo = model.geometry(model.rest_positions, model.rest_u_first)
        self.geo, _ = model.transport_in_time(rest_geo, x)
        self.time = 0.0
        self.x, self.v = x, v
        self.ref_twist = np.zeros(topo.n_joints)
        closing = np.flatnonzero(topo.joint_closing)
        self._closing_rod = topo.joint_rod[closing]
        self._closing_joint = closing
        ring_twist = np.broadcast_to(np.asarray(ring_twist, float), (R,))
        self._raw_closing = model.closing_angles(self.geo)
        self.ref_twist[closing] = self._raw_closing[self._closing_rod] + ring_twist[self._closing_rod]
        self.theta = np.zeros(topo.n_edges)
        self._clamp_twist = self._twist_at(0.0)
        self.theta[topo.first_edge] += np.where(cs, self._clamp_twist[0], 0.0)
        self.theta[topo.last_edge] += np.where(ce, self._clamp_twist[1], 0.0)
        self.theta, _ = solve_theta(model, self.geo, self.theta, self.ref_twist, prescribed, tol=theta_tol)
        if self.bodies is not None:  # the welded material frames, in the body frame (= world at t = 0)
            m1, _ = material_frames(self.geo.tangents, self.geo.u, self.theta)
            self.bodies.m1_body = m1[self.bodies.edge].copy()
        self._factor = None
        self._factor_dt = None
        self._coupling = None
        self.last_projection_iterations = 0
        self.projection_fallbacks = 0
        self.last_strain = max_strain(topo, x, model.rest_lengths) if model.stretch_stiffness is None else None
        self.steps_done = 0
        self.frames_done = 0

    # ------------------------------------------------------------------ schedules
    def _twist_at(self, t):
        R = self.topology.n_rods
        if self.twist_schedule is None:
            return np.zeros(R), np.zeros(R)
        s, e = self.twist_schedule(t)
        return np.broadcast_to(np.asarray(s, float), (R,)).copy(), np.broadcast_to(np.asarray(e, float), (R,)).copy()

    def _clamp_positions(self, t):
        """Target positions of the clamped vertices at time t, ``(N, 3)`` (only fixed rows meaningful)."""
        x = self._clamp_origin.copy()
        if self.translation_schedule is not None:
            topo = self.topology
            s, e = self.translation_schedule(t)
            s = np.broadcast_to(np.asarray(s, float), (topo.n_rods, 3))
            e = np.broadcast_to(np.asarray(e, float), (topo.n_rods, 3))
            off = np.zeros((topo.n_vertices, 3))
            fv, lv = topo.first_vertex, topo.last_vertex
            off[fv] += s
            off[fv + 1] += s
            off[lv] += e
            off[lv - 1] += e
            x = x + off
        return x

    # ------------------------------------------------------------------ physics
    def forces(self) -> np.ndarray:
        """Total force ``(N, 3)`` in N at the current state: elastic (θ quasistatic) + gravity."""
        f = -self.model.position_gradient(self.geo, self.theta, self.ref_twist, self.prescribed)
        f += self.model.vertex_mass[:, None] * self.gravity
        return f

    def energy(self) -> dict:
        """``{'bend', 'twist', 'stretch', 'kinetic', 'gravity', 'total'}`` in J."""
        e = self.model.energy_terms(self.geo, self.theta, self.ref_twist)
        m = self.model.vertex_mass
        if self.bodies is None:
            e["kinetic"] = float(0.5 * np.sum(m * np.einsum("ij,ij->i", self.v, self.v)))
            e["gravity"] = float(-np.sum(m * (self.x @ self.gravity)))
        else:  # welded vertices belong to the composite bodies (kinetic energy from their momenta)
            own = ~self.welded
            b = self.bodies
            e["kinetic"] = float(0.5 * np.sum((m * np.einsum("ij,ij->i", self.v, self.v))[own]))
            e["gravity"] = float(-np.sum(m * (self.x @ self.gravity)))
            e["body_kinetic"] = float(b.kinetic_energy().sum())
            e["body_gravity"] = float(-np.sum(b.body_mass * (b.body_pose()[0] @ self.gravity)))
            e["body_work"] = float(-np.sum(b.body_pose()[0] * b.force))  # potential of the constant loads
        e["total"] = sum(e.values())
        return e

    def momentum(self):
        """``(linear (3,) kg·m/s, angular about the origin (3,) kg·m²/s)``."""
        mv = self.model.vertex_mass[:, None] * self.v
        if self.bodies is None:
            return mv.sum(axis=0), np.cross(self.x, mv).sum(axis=0)
        own = ~self.welded
        b = self.bodies
        p = mv[own].sum(axis=0) + b.P.sum(axis=0)
        ang = np.cross(self.x[own], mv[own]).sum(axis=0) + (np.cross(b.r, b.P) + b.L).sum(axis=0)
        return p, ang

    def stiffness_matrix(self) -> sp.csr_matrix:
        """The constant ``(N, N)`` stiffness K of the implicit step (N/m), see the module docstring."""
        model, topo = self.model, self.topology
        N = topo.n_vertices
        rl = model.rest_lengths
        lp, ln = rl[topo.joint_prev_edge], rl[topo.joint_next_edge]
        k = (model.bending_stiffness_max[topo.joint_prev_edge] + model.bending_stiffness_max[topo.joint_next_edge]) / model.rest_joint_lengths
        b = np.stack([1.0 / lp, -1.0 / lp - 1.0 / ln, 1.0 / ln], axis=1)  # (J, 3) 1/m
        idx = np.stack([topo.joint_prev_vertex, topo.joint_vertex, topo.joint_next_vertex], axis=1)
        rows = np.repeat(idx, 3, axis=1).ravel()
        cols = np.tile(idx, (1, 3)).ravel()
        vals = (k[:, None, None] * b[:, :, None] * b[:, None, :]).ravel()
        if model.stretch_stiffness is not None:
            ks = model.stretch_stiffness / rl
            h, t = topo.edge_head, topo.edge_tail
            rows = np.concatenate([rows, h, t, h, t])
            cols = np.concatenate([cols, h, t, t, h])
            vals = np.concatenate([vals, ks, ks, -ks, -ks])
        return sp.csr_matrix((vals, (rows, cols)), shape=(N, N))

    def _implicit_factor(self, h):
        if self._factor_dt != h:
            free = np.flatnonzero(~self.fixed)
            K = self.stiffness_matrix()
            A = sp.diags(self.model.vertex_mass + h * self.vertex_drag) + (self.implicit_weight * h * h) * K
            A = A.tocsr()
            self._A_fc = A[free][:, np.flatnonzero(self.fixed)].tocsr()
            A_ff = A[free][:, free].tocoo()
            self._free = free
            self._factor_dt = h
            if self.model.stretch_stiffness is not None:
                self._factor = spla.splu(A_ff.tocsc())  # constant: factorised once per h
            else:
                self._factor = None  # the constrained step refactors its saddle-point matrix each step
                self._setup_kkt(A_ff)
        return self._factor

    def _setup_kkt(self, A_ff):
        """Sparsity of the saddle-point system of the constrained implicit step (per-step values: G only)."""
        topo = self.topology
        free = self._free
        nf = len(free)
        fidx = np.full(topo.n_vertices, -1)
        fidx[free] = np.arange(nf)
        # A ⊗ I3 on interleaved dofs 3k + c
        rows = (3 * A_ff.row[:, None] + np.arange(3)).ravel()
        cols = (3 * A_ff.col[:, None] + np.arange(3)).ravel()
        vals = np.repeat(A_ff.data, 3)
        self._kkt_A = (rows, cols, vals)
        head, tail = topo.edge_head, topo.edge_tail
        edges = np.flatnonzero(~(self.fixed[head] & self.fixed[tail]))
        self._kkt_edges = edges
        # G entries: (row r, vertex, sign); the free ones go in the matrix, the fixed ones to the rhs
        r = np.arange(len(edges))
        self._kkt_g = []
        for vert, sign in ((head[edges], 1.0), (tail[edges], -1.0)):
            ok = fidx[vert] >= 0
            self._kkt_g.append((r[ok], fidx[vert[ok]], sign, ok, vert))
        self._kkt_n = 3 * nf + len(edges)
        # order the unknowns along the rods (vertex k, edge k, vertex k+1, …): the saddle-point matrix is
        # then banded (|i − j| ≤ 10 on open rods) and LU with the natural order has no fill beyond the band
        key = np.concatenate([np.repeat(2.0 * free, 3) + np.tile([0.0, 0.1, 0.2], nf), 2.0 * topo.edge_tail[edges] + 1.0])
        order = np.argsort(key, kind="stable")
        self._kkt_perm = np.empty_like(order)
        self._kkt_perm[order] = np.arange(len(order))  # unknown → position in the banded order

    def _constrained_implicit_velocity(self, h, f, v_fixed):
        """Solve the linearly implicit step with the inextensibility constraints linearised at x:

            [ A   Gᵀ ] [v⁺]   [ M v + h f ]
            [ G   0  ] [λ ] = [ −C(x)/h   ]

        with ``A = M + hD + h²K`` (⊗ I₃) and ``G = ∂C/∂x``. Its fixed points are the true constrained
        equilibria (force = constraint force), unlike an implicit step followed by a projection in
        the mass metric; the fast projection after it only removes the O(h²) drift.
        """
        topo, model = self.topology, self.model
        free = self._free
        nf = len(free)
        edges = self._kkt_edges
        x = self.x
        e = x[topo.edge_head[edges]] - x[topo.edge_tail[edges]]
        rl = model.rest_lengths[edges]
        grad = 2.0 * e / rl[:, None]  # ∂C_j/∂x_head, (Ec, 3)
        C = (np.einsum("ij,ij->i", e, e) - rl**2) / rl
        rows, cols, vals = [self._kkt_A[0]], [self._kkt_A[1]], [self._kkt_A[2]]
        rhs = np.zeros(self._kkt_n)
        m = model.vertex_mass
        top = m[free, None] * self.v[free] + h * f[free]
        if self.fixed.any():
            top -= self._A_fc @ v_fixed[self.fixed]
        rhs[: 3 * nf] = top.ravel()
        low = -C / h
        for r, k, sign, ok, vert in self._kkt_g:
            g = sign * grad[ok]  # (len r, 3)
            rr = (3 * nf + r)[:, None].repeat(3, axis=1).ravel()
            cc = (3 * k[:, None] + np.arange(3)).ravel()
            rows += [rr, cc]
            cols += [cc, rr]
            vals += [g.ravel(), g.ravel()]
            fixed_here = ~ok
            if fixed_here.any():
                low[fixed_here] -= np.einsum("ij,ij->i", sign * grad[fixed_here], v_fixed[vert[fixed_here]])
        rhs[3 * nf:] = low
        # a tiny compliance −εI keeps the system regular when constraints are redundant (a taut straight
        # rod between clamps); the projection that follows removes the 1e-10-relative slack it allows
        ne = len(edges)
        eps = 1e-10 * 4.0 / model.vertex_mass.mean()
        rows.append(3 * nf + np.arange(ne))
        cols.append(3 * nf + np.arange(ne))
        vals.append(np.full(ne, -eps))
        perm = self._kkt_perm
        K = sp.csc_matrix((np.concatenate(vals), (perm[np.concatenate(rows)], perm[np.concatenate(cols)])),
                          shape=(self._kkt_n,) * 2)
        b = np.empty_like(rhs)
        b[perm] = rhs
        sol = spla.splu(K, permc_spec="NATURAL", diag_pivot_thresh=0.1).solve(b)[perm]
        v_new = v_fixed.copy()
        v_new[free] = sol[: 3 * nf].reshape(nf, 3)
        return v_new

    def advance(self, h: float | None = None) -> None:
        """One time step of length ``h`` (default ``dt``) s."""
        h = self.dt if h is None else float(h)
        model, topo = self.model, self.topology
        m = model.vertex_mass
        t1 = self.time + h
        f = self.forces()
        x_target = self._clamp_positions(t1)
        v_fixed = (x_target - self.x) / h
        bodies = self.bodies
        if bodies is not None:
            # §8.2: the rod's forces on the welded vertices and the torque on the welded material frame
            dE_dtheta = model.theta_gradient(self.geo, self.theta, self.ref_twist)
            drag = -(self.vertex_drag[:, None] * self.v) if self.integrator == "symplectic" else None
            body_force, body_torque = bodies.wrench(self.x, f, dE_dtheta, self.geo.tangents, self.gravity, drag)
        if self.integrator == "symplectic":
            v_new = (self.v + h * f / m[:, None]) / (1.0 + h * self.vertex_drag / m)[:, None]
            if bodies is not None:
                bodies.P = bodies.P + h * body_force
                bodies.L = bodies.L + h * body_torque
                body_v, body_w = bodies.velocity()
        elif self.implicit_stiffness == "current":
            v_new, body_v, body_w = self._current_implicit_velocity(h, f, v_fixed, body_force if bodies is not None else None,
                                                                    body_torque if bodies is not None else None)
            if bodies is not None:
                bodies.P = bodies.mass[:, None] * body_v
                bodies.L = np.einsum("bij,bj->bi", bodies.world_inertia(), body_w)
        elif bodies is not None:
            v_new, body_v, body_w = self._body_implicit_velocity(h, f, v_fixed, body_force, body_torque)
            bodies.P = bodies.mass[:, None] * body_v
            bodies.L = np.einsum("bij,bj->bi", bodies.world_inertia(), body_w)
        else:
            lu = self._implicit_factor(h)
            free = self._free
            if model.stretch_stiffness is None:
                v_new = self._constrained_implicit_velocity(h, f, v_fixed)
            else:
                rhs = m[free, None] * self.v[free] + h * f[free]
                if self.fixed.any():
                    rhs -= self._A_fc @ v_fixed[self.fixed]
                v_new = v_fixed.copy()
                v_new[free] = lu.solve(rhs)
        v_new[self.fixed] = v_fixed[self.fixed]
        x_new = self.x + h * v_new
        x_new[self.fixed] = x_target[self.fixed]
        coupling = None
        if bodies is not None:
            bodies.advance(h, body_v, body_w)
            bodies.place(x_new)
            coupling = ProjectionCoupling(bodies, topo)
        self._coupling = coupling
        if model.stretch_stiffness is None:
            x_free = x_new
            x_new, it, strain = fast_projection(topo, x_free, self.inverse_mass, model.rest_lengths,
                                                tol=self.projection_tol, max_iter=self.max_projection_iter,
                                                directions_from=self.x if self.projection == "shake" else None,
                                                coupling=coupling)
            if self.projection == "shake" and not (strain < self.projection_tol and np.isfinite(x_new).all()):
                # SHAKE cannot reach the manifold along the old edge directions (edges turned
                # too far in one step): fall back to the fast projection for this step
                x_new, it2, strain = fast_projection(topo, x_free, self.inverse_mass, model.rest_lengths,
                                                     tol=self.projection_tol, max_iter=self.max_projection_iter)
                it += it2
                self.projection_fallbacks += 1
            self.last_projection_iterations, self.last_strain = it, strain
            if not strain < 1e-6:
                raise FloatingPointError(f"the inextensibility projection failed (edge strain {strain:.2g}): the rod "
                                         "simulation became unstable; use a smaller time step or more substeps")
        if self.contact_radius is not None:
            x_new = self._resolve_contacts(x_new)
        if self.colliders is not None:
            if self.collider_schedule is not None:
                self.colliders.update(self.collider_schedule(t1))
            x_new = self._resolve_colliders(x_new)
        if not np.isfinite(x_new).all():
            raise FloatingPointError("the rod simulation became unstable (non-finite positions); use a smaller time step or more substeps")
        if bodies is not None:  # the projection's corrections of the bodies are impulses (§8.1 velocity update)
            bodies.P = bodies.P + coupling.impulse_force / h
            bodies.L = bodies.L + coupling.impulse_torque / h
            if not (np.isfinite(bodies.P).all() and np.isfinite(bodies.L).all()):
                raise FloatingPointError("the rigid-body coupling became unstable; use a smaller time step or more substeps")
        self.v = (x_new - self.x) / h
        self.x = x_new
        self._update_frames(t1)
        self.time = t1
        self.steps_done += 1

    def _body_implicit_velocity(self, h, f, v_fixed, body_force, body_torque):
        """The linearly implicit step (module docstring) with rigid bodies as unknowns (ch. 6 §8).

        The welded vertices move rigidly, ``v_a = V + ω × d_a`` (``T_a = [I, −[d_a]×]``), so the unknowns are
        the free vertices' velocities, each composite body's ``(V, ω)`` and the constraint multipliers::

            [ A_ff      A_fw T      G_fᵀ   ] [v_f]   [ M v + h f        ]
            [ Tᵀ A_wf   Tᵀ A_ww T+B  Tᵀ G_wᵀ] [ y ] = [ (P, L) + h (F, τ) ]
            [ G_f       G_w T        0     ] [ λ ]   [ −C/h             ]

        where ``B = diag(M, I_w) − Σ_a m_a T_aᵀ T_a`` makes the body rows' mass part the composite's, and A is
        the step's ``M + hD + h²K``. One sparse LU per step. Returns ``(v (N, 3), V (B, 3), ω (B, 3))``.

        Limitation (measured, ``benchmarks/wilberforce.py``): K is the straight-rod stencil on all three
        coordinates, so on naturally curved rods it also acts as a viscosity ``h·K`` on rigid rotations of the
        curved parts; a helical spring turning about its axis is then strongly damped (the torsional mode of a
        Wilberforce pendulum is overdamped at h = 4 ms). Use ``implicit_stiffness='current'``
        (:meth:`_current_implicit_velocity`) or ``integrator='symplectic'`` for such springs.
        """
        from .rigid import skew

        topo, model, bodies = self.topology, self.model, self.bodies
        N, nb = topo.n_vertices, bodies.n
        if getattr(self, "_body_A_dt", None) != h:  # A = M + hD + h²K, constant per h; stored as 3×3 blocks
            K = self.stiffness_matrix().tocoo()
            diag = model.vertex_mass + h * self.vertex_drag
            self._body_A = (np.concatenate([np.arange(N), K.row]), np.concatenate([np.arange(N), K.col]),
                            np.concatenate([diag, (self.implicit_weight * h * h) * K.data])[:, None, None] * np.eye(3))
            self._body_A_dt = h
        i, j, blocks = self._body_A
        free = ~(self.fixed | self.welded)
        fidx = np.full(N, -1)
        fidx[free] = np.arange(int(free.sum()))
        nf = int(free.sum())
        wv = bodies.vertices.ravel()
        wb = np.repeat(np.arange(nb), 2)
        widx = np.full(N, -1)
        widx[wv] = np.arange(len(wv))
        d = self.x[wv] - bodies.r[wb]
        T = np.zeros((len(wv), 3, 6))
        T[:, :, :3] = np.eye(3)
        T[:, :, 3:] = -skew(d)
        nbody = 3 * nf
        n_unk = nbody + 6 * nb
        kind = np.where(free, 0, np.where(self.welded, 1, 2))  # free, welded, fixed
        ki, kj = kind[i], kind[j]
        rows, cols, vals = [], [], []
        rhs_top = np.zeros(n_unk)
        c3 = np.arange(3)
        c6 = np.arange(6)

        def dofs_free(v):  # (k,) vertices → (k, 3) unknown indices
            return 3 * fidx[v, None] + c3

        def dofs_body(v):  # (k,) welded vertices → (k, 6)
            return nbody + 6 * wb[widx[v], None] + c6

        def put(r_idx, c_idx, blk):  # r_idx (k, p), c_idx (k, q), blk (k, p, q)
            rows.append(np.broadcast_to(r_idx[:, :, None], blk.shape).ravel())
            cols.append(np.broadcast_to(c_idx[:, None, :], blk.shape).ravel())
            vals.append(blk.ravel())

        s_ = (ki == 0) & (kj == 0)
        put(dofs_free(i[s_]), dofs_free(j[s_]), blocks[s_])
        s_ = (ki == 0) & (kj == 1)
        put(dofs_free(i[s_]), dofs_body(j[s_]), blocks[s_] @ T[widx[j[s_]]])
        s_ = (ki == 1) & (kj == 0)
        put(dofs_body(i[s_]), dofs_free(j[s_]), np.swapaxes(T[widx[i[s_]]], 1, 2) @ blocks[s_])
        s_ = (ki == 1) & (kj == 1)
        put(dofs_body(i[s_]), dofs_body(j[s_]), np.swapaxes(T[widx[i[s_]]], 1, 2) @ blocks[s_] @ T[widx[j[s_]]])
        # couplings into clamped (fixed) vertices go to the right-hand side
        s_ = (ki == 0) & (kj == 2)
        np.add.at(rhs_top, dofs_free(i[s_]).ravel(), -np.einsum("kab,kb->ka", blocks[s_], v_fixed[j[s_]]).ravel())
        s_ = (ki == 1) & (kj == 2)
        contrib = -np.einsum("kai,kab,kb->ki", T[widx[i[s_]]], blocks[s_], v_fixed[j[s_]])
        np.add.at(rhs_top, dofs_body(i[s_]).ravel(), contrib.ravel())
        # body block: composite mass matrix minus the welded vertex masses already in A
        m6 = np.zeros((nb, 6, 6))
        m6[:, :3, :3] = bodies.mass[:, None, None] * np.eye(3)
        m6[:, 3:, 3:] = bodies.world_inertia()
        mw = model.vertex_mass[wv]
        np.add.at(m6, wb, -mw[:, None, None] * np.einsum("kai,kaj->kij", T, T))
        bidx = nbody + 6 * np.arange(nb)[:, None] + c6
        put(bidx, bidx, m6)
        m = model.vertex_mass
        rhs_top[:nbody] += (m[free, None] * self.v[free] + h * f[free]).ravel()
        rhs_top[nbody:] += np.concatenate([bodies.P + h * body_force, bodies.L + h * body_torque], axis=1).ravel()
        n_total = n_unk
        rhs_low = np.zeros(0)
        if model.stretch_stiffness is None:
            head, tail = topo.edge_head, topo.edge_tail
            edges = np.flatnonzero(free[head] | free[tail])
            e = self.x[head[edges]] - self.x[tail[edges]]
            rl = model.rest_lengths[edges]
            grad = 2.0 * e / rl[:, None]
            C = (np.einsum("ij,ij->i", e, e) - rl**2) / rl
            rhs_low = -C / h
            r = n_unk + np.arange(len(edges))
            for vert, sign in ((head[edges], 1.0), (tail[edges], -1.0)):
                g = sign * grad
                kv = kind[vert]
                s_ = kv == 0
                put(r[s_, None], dofs_free(vert[s_]), g[s_][:, None, :])
                put(dofs_free(vert[s_]), r[s_, None], g[s_][:, :, None])
                s_ = kv == 1
                gt = np.einsum("ka,kaj->kj", g[s_], T[widx[vert[s_]]])  # (k, 6)
                put(r[s_, None], dofs_body(vert[s_]), gt[:, None, :])
                put(dofs_body(vert[s_]), r[s_, None], gt[:, :, None])
                s_ = kv == 2
                rhs_low[s_] -= np.einsum("ij,ij->i", g[s_], v_fixed[vert[s_]])
            ne = len(edges)
            eps = 1e-10 * 4.0 / model.vertex_mass.mean()
            rows.append(r)
            cols.append(r)
            vals.append(np.full(ne, -eps))
            n_total = n_unk + ne
        K = sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n_total, n_total))
        sol = spla.splu(K).solve(np.concatenate([rhs_top, rhs_low]))
        v_new = v_fixed.copy()
        v_new[free] = sol[:nbody].reshape(nf, 3)
        y = sol[nbody:n_unk].reshape(nb, 6)
        v_new[wv] = np.einsum("kij,kj->ki", T, y[wb])
        return v_new, y[:, :3], y[:, 3:]

    def _current_implicit_velocity(self, h, f, v_fixed, body_force=None, body_torque=None):
        """The linearly implicit step with K the Gauss–Newton Hessian about the current state (:mod:`.stiffness`).

        Unknowns ``q``: the free vertices' velocities, the free edges' θ-rates ``w`` (θ is quasistatic, so its rows
        carry no inertia: they are the linearised condition ∂E/∂θ = 0 and eliminate θ exactly as
        ``K_xx − K_xθ K_θθ⁻¹ K_θx``), each composite body's ``(V, ω)`` and the constraint multipliers. The full rates
        ``z = (v (3N), w (E)) = S q + z_c``: welded vertices ``v_a = V + ω × d_a``, welded edges ``w = ω·t`` (the
        body's spin about the edge), clamped vertices their schedule, clamped θ-rates 0. With
        ``H = diag(M + hD, 0) + γh²K``::

            [ SᵀHS + B   (G S_x)ᵀ ] [q]   [ Sᵀ(b − H z_c) + (P, L) + h (F, τ) ]
            [ G S_x      −εI      ] [λ] = [ −C/h − G z_c                        ]

        with ``b = (M v + h f)`` on the free vertices and ``B`` the bodies' composite mass minus their welded
        vertex masses (as in :meth:`_body_implicit_velocity`). Returns ``(v (N, 3), V (B, 3), ω (B, 3))``.
        """
        from .rigid import skew
        from .stiffness import gauss_newton_stiffness

        topo, model, bodies = self.topology, self.model, self.bodies
        N, E = topo.n_vertices, topo.n_edges
        nb = 0 if bodies is None else bodies.n
        welded_v = self.welded
        free = ~(self.fixed | welded_v)
        nf = int(free.sum())
        fidx = np.full(N, -1)
        fidx[free] = np.arange(nf)
        welded_e = np.zeros(E, bool)
        if bodies is not None:
            welded_e[bodies.edge] = True
        theta_free = ~self.prescribed
        nt = int(theta_free.sum())
        tidx = np.full(E, -1)
        tidx[theta_free] = np.arange(nt)
        n_body0 = 3 * nf + nt
        nq = n_body0 + 6 * nb
        c3 = np.arange(3)
        # S: (3N + E) × nq
        fv = np.flatnonzero(free)
        rows = [(3 * fv[:, None] + c3).ravel(), 3 * N + np.flatnonzero(theta_free)]
        cols = [(3 * fidx[fv][:, None] + c3).ravel(), 3 * nf + tidx[theta_free]]
        vals = [np.ones(3 * nf), np.ones(nt)]
        if bodies is not None:
            wv = bodies.vertices.ravel()
            wb = np.repeat(np.arange(nb), 2)
            d = self.x[wv] - bodies.r[wb]
            T = np.zeros((len(wv), 3, 6))
            T[:, :, :3] = np.eye(3)
            T[:, :, 3:] = -skew(d)
            rows.append(np.broadcast_to((3 * wv[:, None] + c3)[:, :, None], T.shape).ravel())
            cols.append(np.broadcast_to((n_body0 + 6 * wb[:, None, None] + np.arange(6)), T.shape).ravel())
            vals.append(T.ravel())
            te = self.geo.tangents[bodies.edge]  # (B, 3)
            rows.append(np.repeat(3 * N + bodies.edge, 3))
            cols.append((n_body0 + 6 * np.arange(nb)[:, None] + 3 + c3).ravel())
            vals.append(te.ravel())
        n_full = 3 * N + E
        dense = n_full <= self.dense_limit  # small rods: dense LU beats scipy.sparse's per-call overhead
        rows, cols, vals = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
        if dense:
            S = None
            n_id = 3 * nf + nt  # the first rows/cols entries are unit entries (free vertices and θ), the rest body
            id_rows, id_cols = rows[:n_id], cols[:n_id]
            w_rows_u = np.unique(rows[n_id:])
            Sw = np.zeros((len(w_rows_u), 6 * nb))  # body block of S: welded rows × body columns
            Sw[np.searchsorted(w_rows_u, rows[n_id:]), cols[n_id:] - n_body0] = vals[n_id:]

            def s_mul(Mx):  # Mx @ S for a dense (k, n_full) matrix
                out = np.zeros((Mx.shape[0], nq))
                out[:, id_cols] = Mx[:, id_rows]
                if nb:
                    out[:, n_body0:] += Mx[:, w_rows_u] @ Sw
                return out

            def st_mul(Y):  # Sᵀ @ Y for a dense (n_full, k) matrix or (n_full,) vector
                out = np.zeros((nq,) + Y.shape[1:])
                out[id_cols] = Y[id_rows]
                if nb:
                    out[n_body0:] += Sw.T @ Y[w_rows_u]
                return out
        else:
            S = sp.csr_matrix((vals, (rows, cols)), shape=(n_full, nq))
        K = gauss_newton_stiffness(model, self.geo, self.theta, dense=dense)
        m = model.vertex_mass
        diag = np.concatenate([np.repeat(m + h * self.vertex_drag, 3), np.zeros(E)])
        # a tiny θ regularisation keeps K_θθ regular for straight, untwisted free rods
        theta_reg = 1e-9 * h * h * float(np.mean(2.0 * model.twist_stiffness / model.rest_joint_lengths) + 1e-300)
        diag[3 * N:] = theta_reg
        if dense:
            H = (self.implicit_weight * h * h) * K
            H[np.diag_indices(n_full)] += diag
        else:
            H = (sp.diags(diag) + (self.implicit_weight * h * h) * K).tocsr()
        z_c = np.zeros(n_full)
        z_c[: 3 * N] = np.where(self.fixed[:, None], v_fixed, 0.0).ravel()
        b = np.zeros(n_full)
        b[: 3 * N] = np.where(free[:, None], m[:, None] * self.v + h * f, 0.0).ravel()
        if dense:
            A = st_mul(s_mul(H))
            rhs = st_mul(b - H @ z_c)
        else:
            A = S.T @ (H @ S)
            rhs = S.T @ (b - H @ z_c)
        if bodies is not None:
            m6 = np.zeros((nb, 6, 6))
            m6[:, :3, :3] = bodies.mass[:, None, None] * np.eye(3)
            m6[:, 3:, 3:] = bodies.world_inertia()
            np.add.at(m6, wb, -m[wv][:, None, None] * np.einsum("kai,kaj->kij", T, T))
            bi = n_body0 + 6 * np.arange(nb)[:, None] + np.arange(6)
            br, bc = np.broadcast_to(bi[:, :, None], m6.shape).ravel(), np.broadcast_to(bi[:, None, :], m6.shape).ravel()
            if dense:
                np.add.at(A, (br, bc), m6.ravel())
            else:
                A = A + sp.csr_matrix((m6.ravel(), (br, bc)), shape=(nq, nq))
            rhs[n_body0:] += np.concatenate([bodies.P + h * body_force, bodies.L + h * body_torque], axis=1).ravel()
        if model.stretch_stiffness is None:
            head, tail = topo.edge_head, topo.edge_tail
            rigid = (self.fixed[head] & self.fixed[tail]) | (welded_v[head] & welded_v[tail])
            edges = np.flatnonzero(~rigid)
            ne = len(edges)
            e = self.x[head[edges]] - self.x[tail[edges]]
            rl = model.rest_lengths[edges]
            grad = 2.0 * e / rl[:, None]
            C = (np.einsum("ij,ij->i", e, e) - rl**2) / rl
            r = np.repeat(np.arange(ne), 6)
            c = np.concatenate([3 * head[edges][:, None] + c3, 3 * tail[edges][:, None] + c3], axis=1).ravel()
            gv = np.concatenate([grad, -grad], axis=1).ravel()
            eps = 1e-10 * 4.0 / m.mean()
            if dense:
                G = np.zeros((ne, 3 * N))
                G[r, c] = gv
                Gq = s_mul(np.concatenate([G, np.zeros((ne, E))], axis=1))
                KKT = np.zeros((nq + ne, nq + ne))
                KKT[:nq, :nq] = A
                KKT[:nq, nq:] = Gq.T
                KKT[nq:, :nq] = Gq
                KKT[np.arange(nq, nq + ne), np.arange(nq, nq + ne)] = -eps
            else:
                G = sp.csr_matrix((gv, (r, c)), shape=(ne, 3 * N))
                Gq = (G @ S[: 3 * N]).tocsr()
                KKT = sp.bmat([[A, Gq.T], [Gq, -eps * sp.identity(ne)]], format="csc")
            low = -C / h - G @ z_c[: 3 * N]
            full_rhs = np.concatenate([rhs, low])
            sol = (scipy.linalg.solve(KKT, full_rhs, assume_a="sym", check_finite=False) if dense
                   else spla.splu(KKT).solve(full_rhs))[:nq]
        else:
            sol = scipy.linalg.solve(A, rhs, assume_a="pos", check_finite=False) if dense else spla.splu(sp.csc_matrix(A)).solve(rhs)
        if dense:
            z = z_c.copy()
            z[id_rows] += sol[id_cols]
            if nb:
                z[w_rows_u] += Sw @ sol[n_body0:]
        else:
            z = S @ sol + z_c
        v_new = z[: 3 * N].reshape(N, 3)
        v_new[self.fixed] = v_fixed[self.fixed]
        if bodies is None:
            return v_new, None, None
        y = sol[n_body0:].reshape(nb, 6)
        return v_new, y[:, :3], y[:, 3:]

    def _resolve_contacts(self, x_new):
        """Contact projection (two rounds, each followed by the inextensibility projection)."""
        topo, model = self.topology, self.model
        pairs = contact_candidates(topo, x_new, self.contact_radius, self.contact_exclude,
                                   margin=float(np.abs(x_new - self.x).max(initial=0.0)))
        self.last_contacts, self.last_penetration = 0, 0.0
        if len(pairs[0]) == 0:
            return x_new
        for round_ in range(2):
            x_new, deepest, count = resolve_contacts(topo, x_new, self.inverse_mass, self.contact_radius, pairs,
                                                     iterations=self.contact_iterations)
            if round_ == 0:
                self.last_contacts, self.last_penetration = count, deepest
            if model.stretch_stiffness is None:
                x_new, _, self.last_strain = fast_projection(topo, x_new, self.inverse_mass, model.rest_lengths,
                                                             tol=self.projection_tol, max_iter=self.max_projection_iter,
                                                             coupling=self._coupling)
        return x_new

    def _resolve_colliders(self, x_new):
        """Push vertices out of the static colliders (two rounds with the inextensibility projection)."""
        topo, model = self.topology, self.model
        margin = float(np.abs(x_new - self.x).max(initial=0.0))
        for round_ in range(2):
            x_new, count, _ = self.colliders.resolve(x_new, ~(self.fixed | self.welded), self.collider_radius, margin)
            if round_ == 0:
                self.last_collider_contacts = count
            if count == 0:
                break
            if model.stretch_stiffness is None:
                x_new, _, self.last_strain = fast_projection(topo, x_new, self.inverse_mass, model.rest_lengths,
                                                             tol=self.projection_tol, max_iter=self.max_projection_iter,
                                                             coupling=self._coupling)
        return x_new

    def _update_frames(self, t1):
        model, topo = self.model, self.topology
        geo, dpsi = model.transport_in_time(self.geo, self.x)
        theta = self.theta - dpsi  # material frames follow the centerline (warm start; exact for clamps)
        raw = model.closing_angles(geo)
        if len(self._closing_joint):
            d = wrap_angle(raw - self._raw_closing)[self._closing_rod]
            self.ref_twist[self._closing_joint] += d
        self._raw_closing = raw
        ts, te = self._twist_at(t1)
        theta[topo.first_edge] += np.where(self.clamp_start, ts - self._clamp_twist[0], 0.0)
        theta[topo.last_edge] += np.where(self.clamp_end, te - self._clamp_twist[1], 0.0)
        self._clamp_twist = (ts, te)
        if self.bodies is not None:  # welded material frames follow the bodies (m1 = R·m̄1, §8.1)
            theta[self.bodies.edge] = self.bodies.welded_material_angle(geo.tangents, geo.u, theta)
        self.geo = geo
        self.theta, _ = solve_theta(model, geo, theta, self.ref_twist, self.prescribed, tol=self.theta_tol)

    def step(self) -> np.ndarray:
        """Advance one frame (``substeps`` steps of ``dt``); returns positions ``(N, 3)`` (a copy)."""
        for _ in range(self.substeps):
            self.advance()
        self.frames_done += 1
        return self.x.copy()

    def iter_frames(self, n_frames: int):
        """Generator of ``n_frames`` successive frames' positions (for the bake runner)."""
        for _ in range(int(n_frames)):
            yield self.step()

    # ------------------------------------------------------------------ output helpers
    def vertex_angles(self) -> np.ndarray:
        """Material angle θ per vertex ``(N,)`` (rad): the mean of its edges' θ (ends: their edge).

        Blender curves show it as the point's tilt; on a ring the closing
        twist is spread so the angle is continuous except for one jump of the
        total twist (mod 2π) at vertex 0.
        """
        topo = self.topology
        N = topo.n_vertices
        s = np.bincount(topo.edge_tail, self.theta, N) + np.bincount(topo.edge_head, self.theta, N)
        c = np.bincount(topo.edge_tail, None, N) + np.bincount(topo.edge_head, None, N)
        return s / c

    def body_poses(self):
        """``(centres of mass (B, 3) m, rotations (B, 3, 3))`` of the rigid bodies (rotation from their pose at t = 0)."""
        if self.bodies is None:
            return np.zeros((0, 3)), np.zeros((0, 3, 3))
        return self.bodies.body_pose()

    def material_directors(self):
        """``(m1, m2)`` ``(E, 3)`` material frame vectors of the current state."""
        from .frames import material_frames

        return material_frames(self.geo.tangents, self.geo.u, self.theta)
