"""External and dissipative forces on a shell (course notes ch. 4 §4, ch. 5 §6.1).

Plain functions over ``(n, 3)`` arrays, SI units (m, s, kg, N):

* :func:`lumped_masses` — a third of the incident rest area times the area density (ch. 4 §4);
* :class:`WindField` — wind acting on the area-weighted face normals (ch. 5 §6.1 models the wind as
  a force proportional to the projection of the wind direction onto the area-weighted normal);
* :func:`wind_forces` — the sum of several wind fields;
* :func:`bending_damping_forces` and :func:`bending_damping_matrix` — Rayleigh damping of the hinges,
  ``f = −c θ̇ ∇θ`` with ``θ̇ = ∇θ · v`` (ch. 4 §4, "damping force proportional to θ̇ ∇θ"),
  and its velocity Jacobian ``D = c Σ_h ∇θ_h ∇θ_hᵀ``;
* :func:`isotropic_damping_matrix` — the constant, rotation-invariant approximation of ``D`` used in
  the prefactored Jacobian of the implicit step.

Air damping (``−c_air m_i v_i``) and gravity (``m_i g``) are one line each and live in
:mod:`.integrators`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

__all__ = [
    "lumped_masses",
    "WindField",
    "wind_forces",
    "bending_damping_forces",
    "bending_damping_matrix",
    "isotropic_damping_matrix",
    "scatter_vectors",
]


def scatter_vectors(index: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """Sum rows ``values`` ``(k, 3)`` into ``(n, 3)`` at rows ``index`` ``(k,)``."""
    index = np.asarray(index).ravel()
    values = np.asarray(values, float).reshape(-1, 3)
    return np.stack([np.bincount(index, weights=values[:, d], minlength=n) for d in range(3)], axis=1)


def lumped_masses(rest_vertices: np.ndarray, faces: np.ndarray, area_density: float) -> np.ndarray:
    """Vertex masses ``(n,)`` kg: a third of the incident rest triangle area (m²) × ``area_density`` (kg/m²)."""
    x = np.asarray(rest_vertices, float)
    f = np.asarray(faces, np.int64)
    area = 0.5 * np.linalg.norm(np.cross(x[f[:, 1]] - x[f[:, 0]], x[f[:, 2]] - x[f[:, 0]]), axis=1)
    return np.bincount(f.ravel(), weights=np.repeat(area / 3.0, 3), minlength=len(x)) * float(area_density)


@dataclass
class WindField:
    """A wind force field (Blender's Wind effector mapped onto the course's model, ch. 5 §6.1).

    Parameters
    ----------
    strength : pressure scale ``s`` in N/m² (Blender's wind strength).
    direction : ``(3,)`` direction the wind blows to (normalised here); used by ``'PLANE'``.
    location : ``(3,)`` m, the field's origin; ``'POINT'`` blows radially away from it.
    shape : ``'PLANE'`` (uniform direction everywhere) or ``'POINT'`` (radial from ``location``).
    noise : relative amplitude of a smooth pseudo-random modulation of the strength in time and space:
        ``s(t, c) = s · (1 + noise · ξ(t, c))`` with ``ξ`` a sum of four random plane waves drawn from
        ``numpy.random.default_rng(seed)`` (``|ξ| ≤ 1``; the same seed always gives the same gusts).
    flow : normal air drag in N·s/m³: every face also feels ``−flow · A_f · (v̄_f · n̂_f) n̂_f``
        (``v̄_f`` its mean velocity), which lets a flag settle into the wind instead of flapping
        forever; ``0`` = the pure pressure model.
    seed : seed of the noise.

    The force of the field on vertex ``i`` is ``f_i = Σ_{f ∋ i} s (n̂_f · ŵ_f) A_f / 3 · n̂_f`` (each face
    pushed along its normal by the normal component of the wind, split equally over its corners),
    with the current (deformed) normals and areas.
    """

    strength: float = 0.0
    direction: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))
    location: np.ndarray = field(default_factory=lambda: np.zeros(3))
    shape: str = "PLANE"
    noise: float = 0.0
    flow: float = 0.0
    seed: int = 0

    def __post_init__(self):
        self.strength = float(self.strength)
        self.noise = float(self.noise)
        self.flow = float(self.flow)
        self.seed = int(self.seed)
        d = np.asarray(self.direction, float).reshape(3)
        loc = np.asarray(self.location, float).reshape(3)
        if not (np.isfinite(d).all() and np.isfinite(loc).all() and np.isfinite(
                [self.strength, self.noise, self.flow]).all()):
            raise ValueError("the wind field has NaN or infinite parameters")
        if self.shape not in ("PLANE", "POINT"):
            raise ValueError("the wind shape must be 'PLANE' or 'POINT'")
        norm = np.linalg.norm(d)
        if self.shape == "PLANE" and norm == 0.0:
            raise ValueError("the wind direction must not be zero")
        if self.noise < 0 or self.flow < 0:
            raise ValueError("wind noise and flow must not be negative")
        self.direction = d / norm if norm > 0 else d
        self.location = loc
        rng = np.random.default_rng(self.seed)
        k = 4
        self._omega = rng.uniform(2.0, 12.0, k)  # rad/s
        wave = rng.normal(size=(k, 3))
        self._wavevector = wave / np.linalg.norm(wave, axis=1)[:, None] * rng.uniform(1.0, 6.0, k)[:, None]  # rad/m
        self._phase = rng.uniform(0.0, 2.0 * np.pi, k)

    def modulation(self, t: float, points: np.ndarray) -> np.ndarray:
        """The factor ``1 + noise · ξ(t, c)`` at ``points`` ``(k, 3)`` and time ``t`` s: ``(k,)``."""
        if self.noise == 0.0:
            return np.ones(len(points))
        arg = points @ self._wavevector.T + self._omega * t + self._phase  # (k, 4)
        return 1.0 + self.noise * np.sin(arg).mean(axis=1)

    def face_forces(self, t: float, area_normals: np.ndarray, centroids: np.ndarray,
                    face_velocity: np.ndarray | None = None) -> np.ndarray:
        """Force ``(m, 3)`` N on each face from its area-weighted normal ``N_f = 2 A_f n̂_f`` ``(m, 3)``."""
        norm = np.linalg.norm(area_normals, axis=1)
        safe = np.where(norm > 0, norm, 1.0)
        if self.shape == "PLANE":
            proj = area_normals @ self.direction  # N·ŵ
        else:
            rel = centroids - self.location
            r = np.linalg.norm(rel, axis=1)
            proj = np.einsum("ij,ij->i", area_normals, rel) / np.where(r > 0, r, 1.0)
        # s (n̂·ŵ) A n̂ = s (N·ŵ) N / (2 |N|)
        coeff = self.strength * self.modulation(t, centroids) * proj / (2.0 * safe)
        out = coeff[:, None] * area_normals
        if self.flow > 0.0 and face_velocity is not None:
            vn = np.einsum("ij,ij->i", face_velocity, area_normals) / safe  # v̄·n̂
            out -= (self.flow * 0.5 * vn)[:, None] * area_normals  # −flow A (v̄·n̂) n̂
        return out


def wind_forces(winds, t: float, x: np.ndarray, faces: np.ndarray, v: np.ndarray | None = None) -> np.ndarray:
    """Vertex forces ``(n, 3)`` N of all ``winds`` at time ``t`` on the sheet ``x`` ``(n, 3)`` (a third of each
    face's force to each of its corners)."""
    n = len(x)
    if not winds:
        return np.zeros((n, 3))
    p0, p1, p2 = x[faces[:, 0]], x[faces[:, 1]], x[faces[:, 2]]
    area_normals = np.cross(p1 - p0, p2 - p0)
    centroids = (p0 + p1 + p2) / 3.0
    fv = None  # the faces' mean velocities, for the fields with a normal drag ("flow") alone
    if v is not None and any(w.flow > 0.0 for w in winds):
        fv = (v[faces[:, 0]] + v[faces[:, 1]] + v[faces[:, 2]]) / 3.0
    total = np.zeros((len(faces), 3))
    for w in winds:
        total += w.face_forces(t, area_normals, centroids, fv)
    return scatter_vectors(faces.ravel(), np.repeat(total / 3.0, 3, axis=0), n)


def bending_damping_forces(coefficient: float, angle_gradients: np.ndarray, hinge_vertices: np.ndarray,
                           v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rayleigh hinge damping ``f = −c θ̇_h ∇θ_h`` summed over hinges (ch. 4 §4).

    ``angle_gradients`` ``(h, 4, 3)`` = ∇θ per stencil vertex (1/m), ``hinge_vertices`` ``(h, 4)``,
    ``v`` ``(n, 3)`` m/s, ``coefficient`` c in N·m·s. Returns ``(forces (n, 3) N, θ̇ (h,) rad/s)``.
    """
    theta_dot = np.einsum("hkd,hkd->h", angle_gradients, v[hinge_vertices])
    f = -coefficient * theta_dot[:, None, None] * angle_gradients
    return scatter_vectors(hinge_vertices.ravel(), f.reshape(-1, 3), len(v)), theta_dot


def _stencil_matrix(blocks: np.ndarray, hinge_vertices: np.ndarray, n: int) -> sp.csr_matrix:
    """Assemble per-hinge ``(h, 12, 12)`` blocks (vertex-major local DOFs) into a ``(3n, 3n)`` csr matrix."""
    dof = (3 * hinge_vertices[:, :, None] + np.arange(3)).reshape(len(hinge_vertices), 12)
    rows = np.repeat(dof, 12, axis=1).ravel()
    cols = np.tile(dof, (1, 12)).ravel()
    return sp.csr_matrix((blocks.ravel(), (rows, cols)), shape=(3 * n, 3 * n))


def bending_damping_matrix(coefficient: float, angle_gradients: np.ndarray, hinge_vertices: np.ndarray,
                           n: int) -> sp.csr_matrix:
    """The velocity Jacobian ``−∂f/∂v = c Σ_h ∇θ_h ∇θ_hᵀ`` ``(3n, 3n)`` of :func:`bending_damping_forces`."""
    g = angle_gradients.reshape(len(angle_gradients), 12)
    return _stencil_matrix(coefficient * g[:, :, None] * g[:, None, :], hinge_vertices, n)


def isotropic_damping_matrix(coefficient: float, angle_gradients: np.ndarray, hinge_vertices: np.ndarray,
                             n: int) -> sp.csr_matrix:
    """A rotation-invariant stand-in ``c Σ_h (k_h k_hᵀ) ⊗ I₃`` for :func:`bending_damping_matrix`.

    ``k_hj = ∇_j θ_h · n̂_h`` with ``n̂_h`` the mean direction of the hinge's four gradients (for a flat
    hinge all four are parallel to the normal and ``(k kᵀ) ⊗ n̂n̂ᵀ`` is exact); ``⊗ I₃`` makes it the same
    in every orientation, like ``Q̄ ⊗ I₃``. It only enters the constant Jacobian, never the forces.
    """
    g = np.asarray(angle_gradients, float)
    # all four gradients are (anti)parallel on a flat hinge: orient them by the x2 gradient (∝ n0)
    ref = g[:, 2] + g[:, 3]
    sign = np.sign(np.einsum("hkd,hd->hk", g, ref))
    axis = np.einsum("hk,hkd->hd", sign, g)
    axis /= np.maximum(np.linalg.norm(axis, axis=1), 1e-300)[:, None]
    k = np.einsum("hkd,hd->hk", g, axis)  # (h, 4)
    kk = coefficient * k[:, :, None] * k[:, None, :]  # (h, 4, 4)
    rows = np.repeat(hinge_vertices, 4, axis=1).ravel()
    cols = np.tile(hinge_vertices, (1, 4)).ravel()
    scalar = sp.csr_matrix((kk.ravel(), (rows, cols)), shape=(n, n))
    return sp.kron(scalar, sp.identity(3), format="csr")
