"""Rigid bodies welded to rod ends (course notes ch. 6 §8 rigid-body coupling, §8.2 torque transfer).

A body is attached to the first or last edge of an open rod: the edge's two
vertices move with the body (the weld constraints of §8, ``x_a = r + R·ā``)
and the edge's material director follows the body's orientation
(``m1 = R·m̄1``, §8.1). The solver integrates the body itself.

**Composite body.** The two welded rod vertices are rigidly part of the body,
so the state is kept for the *composite* (body + welded vertex masses):
centre of mass ``r`` (m), orientation ``R`` (3×3, body frame = world axes at
t = 0), linear momentum ``P = M v`` (kg·m/s) and angular momentum about the
composite centre ``L`` (kg·m²/s, world axes). With the reference point at the
composite centre, translation and rotation decouple (kinetic energy
``½|P|²/M + ½ Lᵀ I_w⁻¹ L``, ``I_w = R I Rᵀ``), so a rotation never moves the
centre of mass and linear momentum is conserved exactly.

**Wrench on the body.** The rod's forces on the welded vertices act at their
positions; the twist torque of §8.2 acts about the welded edge's tangent:
``τ_θ = −(∂E/∂θ^a) t^a`` (the virtual work of rotating the welded material
frame by δθ about t). Derivation: a body rotation δφ moves the welded
vertices by ``δφ × d`` and turns the welded material frame by ``δφ·t`` about t
(its part ⊥ t is the parallel transport that ``RodModel.position_gradient``
already assumes for prescribed edges), so
``τ = Σ_a d_a × f_a − t ∂E/∂θ^a`` with ``d_a = x_a − r``.

**Projection.** The only inextensibility constraint that involves a body is the
*connection edge* between the last free vertex and the welded edge; its row of
``∇C M̃⁻¹ ∇Cᵀ`` (the generalized mass metric of §8.1, translation and rotation
of the body included) gains the body's mobility ``|g|²/M + (d×g)ᵀ I_w⁻¹ (d×g)``
on the diagonal, so fast projection stays tridiagonal. Each correction moves
the body by ``δr = Φ/M``, ``δφ = I_w⁻¹ (d × Φ)`` (Φ the constraint "force"
at the weld) and is booked as the impulse ``Φ/h`` and ``d × Φ/h`` — equal and
opposite to the rod's, so momenta balance exactly.

Mass properties: :func:`box_inertia`, :func:`sphere_inertia`,
:func:`mesh_mass_properties` (closed triangle mesh, uniform density, via trimesh).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .frames import cross, dot, signed_angle
from .model import RodModel
from .topology import RodTopology

__all__ = ["RigidBody", "BodyState", "rotation_matrix", "rotation_vector", "skew", "box_inertia", "sphere_inertia",
           "mesh_mass_properties", "quaternion_from_matrix"]


def skew(a: np.ndarray) -> np.ndarray:
    """``(..., 3, 3)`` cross-product matrices ``[a]×`` with ``[a]× b = a × b``."""
    a = np.asarray(a, float)
    m = np.zeros(a.shape[:-1] + (3, 3))
    m[..., 0, 1], m[..., 0, 2] = -a[..., 2], a[..., 1]
    m[..., 1, 0], m[..., 1, 2] = a[..., 2], -a[..., 0]
    m[..., 2, 0], m[..., 2, 1] = -a[..., 1], a[..., 0]
    return m


def rotation_matrix(rotvec: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` of rotation vectors ``(..., 3)`` (axis × angle in rad; Rodrigues)."""
    w = np.asarray(rotvec, float)
    th = np.linalg.norm(w, axis=-1)[..., None, None]
    K = skew(w)
    small = th < 1e-8
    safe = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th**2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - th**2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    return np.eye(3) + a * K + b * (K @ K)


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """Rotation vectors ``(..., 3)`` of rotation matrices ``(..., 3, 3)`` (angle in [0, π])."""
    R = np.asarray(R, float)
    c = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    th = np.arccos(c)
    v = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], axis=-1)
    s = np.sin(th)
    scale = np.where(s > 1e-8, th / (2.0 * np.where(s > 1e-8, s, 1.0)), 0.5 + th**2 / 12.0)
    out = v * scale[..., None]
    near_pi = th > np.pi - 1e-6
    if np.any(near_pi):  # axis from the symmetric part
        idx = np.flatnonzero(np.atleast_1d(near_pi))
        Rf = R.reshape(-1, 3, 3)
        of = out.reshape(-1, 3)
        for i in idx:  # rare; at most one per body
            B = 0.5 * (Rf[i] + np.eye(3))
            k = int(np.argmax(np.diag(B)))
            axis = B[:, k] / np.sqrt(max(B[k, k], 1e-300))
            of[i] = np.pi * axis / np.linalg.norm(axis)
        out = of.reshape(out.shape)
    return out


def quaternion_from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(..., 4)`` as (w, x, y, z) of rotation matrices ``(..., 3, 3)``, w ≥ 0."""
    R = np.asarray(R, float)
    w = np.sqrt(np.maximum(0.0, 1.0 + R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2])) / 2.0
    x = np.sqrt(np.maximum(0.0, 1.0 + R[..., 0, 0] - R[..., 1, 1] - R[..., 2, 2])) / 2.0
    y = np.sqrt(np.maximum(0.0, 1.0 - R[..., 0, 0] + R[..., 1, 1] - R[..., 2, 2])) / 2.0
    z = np.sqrt(np.maximum(0.0, 1.0 - R[..., 0, 0] - R[..., 1, 1] + R[..., 2, 2])) / 2.0
    x = np.copysign(x, R[..., 2, 1] - R[..., 1, 2])
    y = np.copysign(y, R[..., 0, 2] - R[..., 2, 0])
    z = np.copysign(z, R[..., 1, 0] - R[..., 0, 1])
    q = np.stack([w, x, y, z], axis=-1)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def box_inertia(mass: float, size) -> np.ndarray:
    """Inertia tensor ``(3, 3)`` kg·m² about the centre of a solid box of ``mass`` kg and edge lengths ``size`` (3,) m."""
    a, b, c = np.asarray(size, float)
    return mass / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])


def sphere_inertia(mass: float, radius: float) -> np.ndarray:
    """Inertia tensor ``(3, 3)`` kg·m² of a solid ball: ``(2/5) m r² I``."""
    return 0.4 * mass * radius * radius * np.eye(3)


def mesh_mass_properties(vertices, triangles, density: float):
    """``(mass kg, centre of mass (3,) m, inertia about it (3, 3) kg·m²)`` of a closed triangle mesh of uniform
    ``density`` (kg/m³), world axes (trimesh's divergence-theorem integrals). Raises ``ValueError`` for an open
    or inside-out mesh."""
    import trimesh

    mesh = trimesh.Trimesh(np.asarray(vertices, float), np.asarray(triangles, np.int64), process=True)
    if not mesh.is_watertight:
        raise ValueError("the mesh is not closed, so it has no volume to compute a mass from")
    if mesh.volume <= 0:
        mesh.invert()
    if not mesh.volume > 0:
        raise ValueError("the mesh encloses no volume")
    mesh.density = float(density)
    return float(mesh.mass), np.array(mesh.center_mass, float), np.array(mesh.moment_inertia, float)


@dataclass
class RigidBody:
    """A rigid body welded to one end of an open rod (SI units).

    ``rod`` index of the rod, ``end`` ``'start'`` (first edge) or ``'end'``
    (last edge); ``mass`` kg; ``inertia`` ``(3, 3)`` kg·m² about the body's
    centre of mass in world axes at t = 0; ``center`` ``(3,)`` m its centre
    of mass at t = 0 (the welded edge is attached where it lies then);
    ``velocity`` m/s and ``angular_velocity`` rad/s at t = 0 (with the welded
    vertices moving rigidly with it); ``force`` N and ``torque`` N·m constant
    external loads at the centre of mass (gravity is added by the simulation);
    ``drag`` N·s/m and ``angular_drag`` N·m·s viscous resistance of the body
    (force −drag·v at its centre, torque −angular_drag·ω; explicit).
    """

    rod: int
    end: str
    mass: float
    inertia: np.ndarray
    center: np.ndarray
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    angular_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    force: np.ndarray = field(default_factory=lambda: np.zeros(3))
    torque: np.ndarray = field(default_factory=lambda: np.zeros(3))
    drag: float = 0.0
    angular_drag: float = 0.0


class BodyState:
    """Vectorised state of ``B`` composite bodies (see the module docstring); arrays are ``(B, …)``.

    ``x`` is the rod state's positions (N, 3) at t = 0 (after the initial
    inextensibility projection); the weld offsets are taken from it.
    """

    def __init__(self, bodies, topo: RodTopology, model: RodModel, x: np.ndarray):
        bodies = list(bodies)
        if not bodies:
            raise ValueError("no rigid bodies given")
        B = len(bodies)
        self.n = B
        rods = np.array([int(b.rod) for b in bodies])
        if np.any((rods < 0) | (rods >= topo.n_rods)):
            raise ValueError("a rigid body names a rod that does not exist")
        ends = [str(b.end) for b in bodies]
        if any(e not in ("start", "end") for e in ends):
            raise ValueError("a rigid body's end must be 'start' or 'end'")
        keys = list(zip(rods.tolist(), ends))
        if len(set(keys)) != B:
            raise ValueError("two rigid bodies are attached to the same rod end")
        if np.any(topo.closed[rods]):
            raise ValueError("rigid bodies attach to open rods only (a ring has no end)")
        if np.any(topo.vertex_counts[rods] < 3):
            raise ValueError("a rod with a rigid body needs at least 3 vertices")
        both = {r for r in rods.tolist() if keys.count((r, "start")) and keys.count((r, "end"))}
        if any(topo.vertex_counts[r] < 4 for r in both):
            raise ValueError("a rod with rigid bodies at both ends needs at least 4 vertices")
        mass = np.array([float(b.mass) for b in bodies])
        if not np.all(np.isfinite(mass) & (mass > 0)):
            raise ValueError("a rigid body's mass must be positive (kg)")
        inertia = np.array([np.asarray(b.inertia, float).reshape(3, 3) for b in bodies])
        inertia = 0.5 * (inertia + np.swapaxes(inertia, 1, 2))
        if not np.isfinite(inertia).all() or np.any(np.linalg.eigvalsh(inertia)[:, 0] <= 0):
            raise ValueError("a rigid body's inertia tensor must be symmetric positive definite (kg·m²)")
        center = np.array([np.asarray(b.center, float).reshape(3) for b in bodies])
        vel = np.array([np.asarray(b.velocity, float).reshape(3) for b in bodies])
        omega = np.array([np.asarray(b.angular_velocity, float).reshape(3) for b in bodies])
        self.force = np.array([np.asarray(b.force, float).reshape(3) for b in bodies])
        self.torque = np.array([np.asarray(b.torque, float).reshape(3) for b in bodies])
        if not all(np.isfinite(a).all() for a in (center, vel, omega, self.force, self.torque)):
            raise ValueError("a rigid body has NaN or infinite position, velocity or load")
        self.drag = np.array([float(b.drag) for b in bodies])
        self.angular_drag = np.array([float(b.angular_drag) for b in bodies])
        if not (np.all(np.isfinite(self.drag) & (self.drag >= 0)) and np.all(np.isfinite(self.angular_drag) & (self.angular_drag >= 0))):
            raise ValueError("a rigid body's drag must be ≥ 0")
        start = np.array([e == "start" for e in ends])
        self.rod = rods
        self.at_start = start
        fv, lv = topo.first_vertex[rods], topo.last_vertex[rods]
        # welded vertices: [0] the one shared with the connection edge, [1] the far end
        self.vertices = np.stack([np.where(start, fv + 1, lv - 1), np.where(start, fv, lv)], axis=1)  # (B, 2)
        self.edge = np.where(start, topo.first_edge[rods], topo.last_edge[rods])  # welded edge (B,)
        self.connection_edge = np.where(start, topo.first_edge[rods] + 1, topo.last_edge[rods] - 1)  # (B,)
        # the welded vertex is the tail of the connection edge at the start, its head at the end
        self.connection_sign = np.where(start, -1.0, 1.0)
        self.body_mass = mass
        self.body_inertia = inertia
        m_weld = model.vertex_mass[self.vertices]  # (B, 2)
        xa = x[self.vertices]  # (B, 2, 3)
        M = mass + m_weld.sum(axis=1)
        r = (mass[:, None] * center + np.einsum("bk,bkj->bj", m_weld, xa)) / M[:, None]
        self.mass = M  # composite mass (B,) kg
        self.weld_mass = m_weld
        self.weld_offset = xa - r[:, None, :]  # (B, 2, 3) body frame (= world at t = 0)
        self.body_offset = center - r  # (B, 3) the body's own centre from the composite centre
        eye = np.eye(3)

        def parallel_axis(m, d):
            return m[..., None, None] * (dot(d, d)[..., None, None] * eye - d[..., :, None] * d[..., None, :])

        self.inertia = inertia + parallel_axis(mass, self.body_offset) + parallel_axis(m_weld, self.weld_offset).sum(axis=1)
        self.inertia_inv = np.linalg.inv(self.inertia)
        self.r = r
        self.R = np.broadcast_to(eye, (B, 3, 3)).copy()
        # initial momenta: the body and its welded vertices move rigidly with (velocity, angular_velocity) at the body centre
        v_c = vel + cross(omega, r - center)
        self.P = M[:, None] * v_c
        self.L = np.einsum("bij,bj->bi", self.inertia, omega)
        self.m1_body = None  # (B, 3) the welded edge's m1 in the body frame; set by the simulation

    # ------------------------------------------------------------------ kinematics
    def world_inertia(self, R=None):
        R = self.R if R is None else R
        return R @ self.inertia @ np.swapaxes(R, 1, 2)

    def world_inertia_inv(self, R=None):
        R = self.R if R is None else R
        return R @ self.inertia_inv @ np.swapaxes(R, 1, 2)

    def velocity(self):
        """``(v (B, 3) m/s of the composite centre, ω (B, 3) rad/s)``."""
        return self.P / self.mass[:, None], np.einsum("bij,bj->bi", self.world_inertia_inv(), self.L)

    def weld_positions(self, r=None, R=None):
        """World positions ``(B, 2, 3)`` of the welded vertices."""
        r = self.r if r is None else r
        R = self.R if R is None else R
        return r[:, None, :] + np.einsum("bij,bkj->bki", R, self.weld_offset)

    def place(self, x):
        """Write the welded vertices of the current pose into positions ``x`` (N, 3) (in place)."""
        x[self.vertices.ravel()] = self.weld_positions().reshape(-1, 3)
        return x

    def body_pose(self):
        """``(centre of mass (B, 3) m, rotation (B, 3, 3))`` of the bodies themselves (for output)."""
        return self.r + np.einsum("bij,bj->bi", self.R, self.body_offset), self.R.copy()

    def kinetic_energy(self):
        """Kinetic energy of the composite bodies (B,) J."""
        v, w = self.velocity()
        return 0.5 * self.mass * dot(v, v) + 0.5 * dot(w, self.L)

    # ------------------------------------------------------------------ dynamics
    def wrench(self, x, f, dE_dtheta, tangents, gravity, drag_force=None):
        """Force ``(B, 3)`` N and torque about the composite centre ``(B, 3)`` N·m on each composite body.

        ``f`` (N, 3) the rod forces incl. vertex gravity, ``dE_dtheta`` (E,) ∂E/∂θ, ``tangents`` (E, 3),
        ``gravity`` (3,) m/s² (on the body's own mass), ``drag_force`` (N, 3) optional explicit drag.
        """
        va = self.vertices
        fa = f[va]  # (B, 2, 3)
        if drag_force is not None:
            fa = fa + drag_force[va]
        d = x[va] - self.r[:, None, :]
        body_arm = np.einsum("bij,bj->bi", self.R, self.body_offset)
        v, w = self.velocity()
        fb = self.body_mass[:, None] * gravity + self.force - self.drag[:, None] * (v + cross(w, body_arm))
        F = fa.sum(axis=1) + fb
        tau = cross(d, fa).sum(axis=1) + cross(body_arm, fb) + self.torque - self.angular_drag[:, None] * w
        tau -= dE_dtheta[self.edge][:, None] * tangents[self.edge]  # §8.2 torque transfer
        return F, tau

    def advance(self, h, v, omega):
        """Move the composite bodies with velocity ``v`` and angular velocity ``ω`` for ``h`` s (Lie–Euler)."""
        self.r = self.r + h * v
        self.R = rotation_matrix(h * omega) @ self.R

    def welded_material_angle(self, tangents, u, theta):
        """θ ``(B,)`` of the welded edges that puts their m1 on the body's ``R·m̄1``, unwrapped next to ``theta``."""
        e = self.edge
        t, uu = tangents[e], u[e]
        vv = cross(t, uu)
        th = theta[e]
        m1 = np.cos(th)[:, None] * uu + np.sin(th)[:, None] * vv
        target = np.einsum("bij,bj->bi", self.R, self.m1_body)
        target -= dot(target, t)[:, None] * t
        return th + signed_angle(m1, target, t)


class ProjectionCoupling:
    """The bodies' part of fast projection (module docstring): extra diagonal and body corrections.

    Accumulates ``impulse_force`` Σ Φ and ``impulse_torque`` Σ d × Φ (per body, N·s·h, i.e. divide by h)
    over the iterations; the metric uses the inertia at the orientation where the projection started.
    """

    def __init__(self, bodies: BodyState, topo: RodTopology):
        self.b = bodies
        self.topo = topo
        self.I_inv = bodies.world_inertia_inv()
        self.impulse_force = np.zeros((bodies.n, 3))
        self.impulse_torque = np.zeros((bodies.n, 3))
        self.weld = bodies.vertices[:, 0]

    def extra_diagonal(self, x, grad):
        b = self.b
        g = grad[b.connection_edge]
        d = x[self.weld] - b.r
        dg = cross(d, g)
        out = np.zeros(len(grad))
        out[b.connection_edge] = dot(g, g) / b.mass + np.einsum("bi,bij,bj->b", dg, self.I_inv, dg)
        return out

    def apply(self, x, lam, grad):
        b = self.b
        # the weld vertex would move by −w·λ·g as a head (+w·λ·g as a tail): Φ is that "force"
        phi = -(b.connection_sign * lam[b.connection_edge])[:, None] * grad[b.connection_edge]
        d = x[self.weld] - b.r
        tq = cross(d, phi)
        self.impulse_force += phi
        self.impulse_torque += tq
        b.r = b.r + phi / b.mass[:, None]
        b.R = rotation_matrix(np.einsum("bij,bj->bi", self.I_inv, tq)) @ b.R
        return b.place(x)
