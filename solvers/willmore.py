"""Willmore fairing with the isometric bending model and a prefactored inexact Newton (ch. 5 §7, App. C).

The surface descends the thin-plate hinge energy (ch. 5 eq. (5) with a flat
rest angle, App. C)

    E(x) = Σ_interior edges  3 |e|² / A_e · (1 − cos θ_e),

``|e|`` the current edge length, ``A_e`` the current combined area of its two
triangles, ``θ_e`` the dihedral angle. ``E`` is dimensionless and invariant
under rigid motions and uniform scaling; for closed surfaces (or boundaries
fixed to first order) it is variationally equivalent to the Willmore energy
(ch. 5 §7).

Time stepping (ch. 5 §6 "Inexact Newton", §7): backward Euler on the course's
flow ``ẋ = −∇E`` (no mass matrix: a lumped area mass would make ``M + hQ̄``
nearly singular and break scale invariance),

    G(y) = y − x_k + h ∇E(y) = 0,

solved by inexact Newton steps ``(I + h Q̄) Δ = −G(y)`` whose left-hand side is
the constant isometric-bending matrix ``Q̄`` of the rest state (ch. 5 §5,
acting on each coordinate), factorised once, and whose right-hand side is the
full nonlinear gradient (App. C). One Newton iteration per step by default
(the course's "semi-implicit" choice): ``Δ = −h (I + h Q̄)⁻¹ ∇E(x_k)``.
The factorisation is CHOLMOD's sparse Cholesky where the extension ships it
(:class:`solvers.hinges.SymmetricFactor`), else SuperLU on a nested-dissection
order (:func:`solvers.hinges.nested_dissection_order`).

On top of the course's scheme, for robustness at large steps:

* **line search** — backtracking (Armijo, halving) on ``E`` along the step,
  so ``E`` never increases; a trust region caps each step so that no vertex
  moves more than ``max_move`` mean edge lengths (the constant Jacobian is
  only a good model near the metric it was built on).
* **size constraint** — a scale-invariant flow has nothing that holds its
  size, and the inexact steps let it drift (measured without a constraint:
  +29 % volume at c = 0.2, +95 % at c = 100). With ``preserve`` the enclosed
  volume (closed meshes) or the total area is restored after every step to
  1e-9 relative: by a uniform scaling about the centroid when nothing is
  fixed (exact, and ``E`` is scale invariant, so the line search is
  unaffected), otherwise by Newton projection along the constraint gradient
  restricted to the free vertices. When fixed vertices surround the free
  region (a filled hole, an open mesh with its boundary fixed, an Edit-Mode
  selection inside a mesh) they hold the size and the constraint is *not*
  applied: a filled hole must bulge out to become round, and a denoised patch
  must lose the area its noise added (a fixed-area constraint there produced
  bulges larger than the noise).
* **tangential handling** (``tangential``) — the hinge energy depends on the
  triangulation, so its gradient has tangential components: they relax
  irregular triangles and tangential noise (without them a noisy cow reaches
  W 114 instead of 45 after 10 steps, and tangential noise turns into bumps),
  but at the end they make vertices creep along the surface, the energy
  keeps decreasing by ~1e-5 per step and the flow never settles.
  Worse, the energy's own minimiser depends on the layout: on an icosphere
  the triangle shapes vary across each icosahedron face, ``E`` weighs
  bending by a shape-dependent factor, and its minimiser is 1.2–1.5e-3·R off
  round (levels 3–5) — the 12 valence-5 vertices sink by 4.6e-3·R within 10
  steps. Re-laying the same sphere's vertices out by uniform Laplacian
  relaxation lowers ``E`` (25.51 → 25.14 at 2,562 vertices, about the
  minimum over all layouts, 25.14) and makes its minimiser round to 5e-5.
  ``'REGULARIZE'`` (default, *tangential regulariser*): a noisy input
  (a free first step would lower ``E`` by more than 2 %: noise, scans, the
  cow 15 %, Nefertiti 3.8 %) first takes free steps while a step lowers ``E``
  by more than ``relax_tolerance`` (1e-3) of it (noise and tangential
  irregularity relax fast this way); a smooth input (an icosphere: 0.4 %)
  instead has its layout relaxed once (``initial_sweeps`` umbrella sweeps in
  the tangent planes, kept only if ``E`` drops). After that every update is
  the Newton step projected onto the vertex normals
  (``d ← N (Nᵀ(I + hQ̄)⁻¹N) Nᵀ(−∇E)``, still a descent direction) plus
  ``relax_sweeps`` umbrella sweeps of the free interior vertices in their
  tangent planes (with a second-order curvature correction that keeps them
  on the surface, :meth:`WillmoreFairing._regularizer`), both under one
  line search (the regulariser is dropped for a step where it would raise
  ``E``, so ``E`` stays monotone). The regulariser vanishes once the layout
  is even, so the flow settles; the early stop ends the run.
  ``'RELAX'`` is the same without the regulariser (free, then normal
  projection), ``'NORMAL'`` projects from the start, ``'FREE'`` never.
* **early stop** — a step that lowers ``E`` by less than ``tolerance`` of it
  (or a line search that finds no lower energy) ends the run; ``steps`` is a cap.
* **refactorisation** (optional) — rebuild ``Q̄`` at the current shape every
  ``refactor_every`` steps, or when the edge lengths drifted (RMS relative
  change) more than ``refactor_drift`` from the metric it was built on.

The step is dimensionless: ``h = c · h̄²`` with ``h̄`` the mean edge length of
the input, so a value of ``c`` means the same on every mesh and at every
scale (``c ≈ 0.05`` gentle denoising, ``1`` the default, ``2–10`` strong).

The Willmore energy reported to users is :func:`willmore_functional`,
``W = ∫ H² dA − Σ K_i A_i``. The hinge energy ``E`` is only the quantity being
minimised: it depends on the triangulation (≈ 2× ∫H² on icospheres, ≈ 6× on
grids) and is never shown as "Willmore energy".
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from . import geometry as geo
from . import hinges as hg
from .curvature import boundary_vertex_mask
from .measures import enclosed_volume, surface_area
from .mesh_checks import edge_face_incidence, validate_triangle_mesh

__all__ = [
    "PRESERVE_MODES",
    "TANGENTIAL_MODES",
    "PlateHingeKernel",
    "hinge_bending_energy",
    "hinge_bending_gradient",
    "willmore_functional",
    "volume_gradient",
    "area_gradient",
    "WillmoreFairing",
    "WillmoreResult",
    "willmore_fair",
]

PRESERVE_MODES = ("VOLUME", "AREA", "NONE")
TANGENTIAL_MODES = ("REGULARIZE", "RELAX", "NORMAL", "FREE")


# --- energy and gradient --------------------------------------------------------------


class PlateHingeKernel(hg.HingeCornerTables):
    """Fast evaluation of the plate hinge energy and its fully nonlinear gradient (ch. 5 eq. (5), App. C).

    Built once per connectivity (``faces`` ``(m, 3)``, ``hinges`` from
    :func:`solvers.hinges.hinge_stencils`); then :meth:`energy` and
    :meth:`energy_and_gradient` take positions ``(n, 3)``.

    Per hinge the gradient is ``3 (1 − cos θ) ∇(|e|²/A) + 3 (|e|²/A) sin θ ∇θ``
    with ``∇θ`` and ``∇(|e|²/A)`` of :mod:`solvers.hinges`. Both are sums of
    per-triangle terms (the unit normal times a scalar per corner for ``∇θ``,
    the triangle-area gradients ``½ n × e`` for ``∇A``, plus ``±2e0/A`` on the
    edge), so the hinge scalars are accumulated into their triangles first and
    the vectors are formed once per triangle corner: the same numbers as the
    per-hinge reference (``tests/solvers/test_willmore.py`` checks 1e-12), in
    a third of the time. ``1 − cos θ = ½ |n0 − n1|²`` (exact for unit
    normals, no cancellation near θ = 0).
    """

    def __init__(self, faces: np.ndarray, hinges: hg.HingeStencils):
        super().__init__(faces, hinges)
        self.face_targets = np.concatenate([self.fa, self.fb])
        self.scatter_targets = np.concatenate([*self.corners, self.x1, self.x0])
        self._corner_vertices = np.concatenate(self.corners)

    def _faces(self, x, comps=None):
        if comps is None:
            comps = [np.ascontiguousarray(x[:, d]) for d in range(3)]
        p = [[np.take(c, idx) for c in comps] for idx in self.corners]  # p[k][d]
        # ev[k]: edge opposite corner k, from corner k+1 to corner k+2.
        ev = [[p[(k + 2) % 3][d] - p[(k + 1) % 3][d] for d in range(3)] for k in range(3)]
        a, b = ev[1], ev[2]  # (p0 − p2) × (p1 − p0) = (p1 − p0) × (p2 − p0)
        mx = a[1] * b[2] - a[2] * b[1]
        my = a[2] * b[0] - a[0] * b[2]
        mz = a[0] * b[1] - a[1] * b[0]
        twice_area = np.sqrt(mx * mx + my * my + mz * mz)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / twice_area
        return ev, (mx * inv, my * inv, mz * inv), twice_area, inv

    def _edge(self, comps):
        """``e0 = x1 − x0`` of every hinge, per component."""
        return [np.take(c, self.x1) - np.take(c, self.x0) for c in comps]

    def energy(self, x: np.ndarray) -> float:
        """``E`` at positions ``x`` ``(n, 3)``; ``nan``/``inf`` if a triangle collapsed."""
        with np.errstate(divide="ignore", invalid="ignore"):
            comps = [np.ascontiguousarray(x[:, d]) for d in range(3)]
            ev, nrm, twice_area, _ = self._faces(x, comps)
            fa, fb = self.fa, self.fb
            dx, dy, dz = (np.take(c, fa) - np.take(c, fb) for c in nrm)
            ex, ey, ez = self._edge(comps)
            ratio2 = (ex * ex + ey * ey + ez * ez) / (np.take(twice_area, fa) + np.take(twice_area, fb))
            return 3.0 * float(np.dot(ratio2, dx * dx + dy * dy + dz * dz))

    def energy_and_gradient(self, x: np.ndarray):
        """``(E, ∇E (n, 3))`` at positions ``x``; the gradient is in 1/length (minus the force)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return self._energy_and_gradient(x)

    def _energy_and_gradient(self, x):
        comps = [np.ascontiguousarray(x[:, d]) for d in range(3)]
        ev, (nx, ny, nz), twice_area, inv = self._faces(x, comps)
        m, fa, fb = self.m, self.fa, self.fb
        n0x, n0y, n0z = np.take(nx, fa), np.take(ny, fa), np.take(nz, fa)
        n1x, n1y, n1z = np.take(nx, fb), np.take(ny, fb), np.take(nz, fb)
        ex, ey, ez = self._edge(comps)
        area = 0.5 * (np.take(twice_area, fa) + np.take(twice_area, fb))
        e2 = ex * ex + ey * ey + ez * ez
        dx, dy, dz = n0x - n1x, n0y - n1y, n0z - n1z
        one_minus_cos = 0.5 * (dx * dx + dy * dy + dz * dz)
        sin_times_len = (n0y * n1z - n0z * n1y) * ex + (n0z * n1x - n0x * n1z) * ey + (n0x * n1y - n0y * n1x) * ez
        ratio = e2 / area
        energy = 3.0 * float(np.dot(ratio, one_minus_cos))
        # Corner cotangents cot_k = −(ev[k+2] · ev[k+1]) / (2 A), corner-major.
        cot = np.concatenate([
            -(ev[(k + 2) % 3][0] * ev[(k + 1) % 3][0] + ev[(k + 2) % 3][1] * ev[(k + 1) % 3][1]
              + ev[(k + 2) % 3][2] * ev[(k + 1) % 3][2]) * inv
            for k in range(3)
        ])
        c01, c03 = np.take(cot, self.i_c01), np.take(cot, self.i_c03)
        c02, c04 = np.take(cot, self.i_c02), np.take(cot, self.i_c04)
        # Bending part 3 (|e|²/A) sin θ ∇θ: scalar weights on the unit normal at each corner.
        s = 3.0 * ratio * sin_times_len / e2
        w = np.concatenate([s * c03, s * c01, -s * (c01 + c03), s * c04, s * c02, -s * (c02 + c04)])
        corner_weight = np.bincount(self.corner_targets, weights=w, minlength=3 * m)
        # In-plane part 3 (1 − cos θ) ∇(|e|²/A) = t (2 (∂e) · e / A − (|e|²/A²) (∇A0 + ∇A1)).
        t = 3.0 * one_minus_cos
        r = -t * ratio / area
        area_weight = 0.5 * np.bincount(self.face_targets, weights=np.concatenate([r, r]), minlength=m)
        q = 2.0 * t / area
        rn = (area_weight * nx, area_weight * ny, area_weight * nz)
        per_corner = []
        for k in range(3):
            wk = corner_weight[k * m:(k + 1) * m]
            e = ev[k]  # ∇_k A = ½ n × e_k
            per_corner.append((wk * nx + (rn[1] * e[2] - rn[2] * e[1]),
                               wk * ny + (rn[2] * e[0] - rn[0] * e[2]),
                               wk * nz + (rn[0] * e[1] - rn[1] * e[0])))
        grad = np.empty((self.n, 3))
        for d, ed in enumerate((ex, ey, ez)):
            qd = q * ed
            weights = np.concatenate([per_corner[0][d], per_corner[1][d], per_corner[2][d], qd, -qd])
            grad[:, d] = np.bincount(self.scatter_targets, weights=weights, minlength=self.n)
        return energy, grad

    def volume(self, x: np.ndarray) -> float:
        """Enclosed volume ``Σ p0 · (p1 × p2) / 6`` (length³; origin independent on closed meshes)."""
        comps = [np.ascontiguousarray(x[:, d]) for d in range(3)]
        p0, p1, p2 = ([np.take(c, idx) for c in comps] for idx in self.corners)
        return float(np.sum(p0[0] * (p1[1] * p2[2] - p1[2] * p2[1]) + p0[1] * (p1[2] * p2[0] - p1[0] * p2[2])
                            + p0[2] * (p1[0] * p2[1] - p1[1] * p2[0]))) / 6.0

    def area(self, x: np.ndarray) -> float:
        """Total area (length²)."""
        return 0.5 * float(np.sum(self._faces(x)[2]))

    def area_weighted_vertex_normals(self, x: np.ndarray) -> np.ndarray:
        """``Σ_{faces ∋ i} 2 A_f n_f`` ``(n, 3)`` (length²): twice the vertex vector area of the 1-ring."""
        comps = [np.ascontiguousarray(x[:, d]) for d in range(3)]
        p0, p1, p2 = ([np.take(c, idx) for c in comps] for idx in self.corners)
        a = [p1[d] - p0[d] for d in range(3)]
        b = [p2[d] - p0[d] for d in range(3)]
        m = (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])
        targets = self._corner_vertices
        return np.stack([np.bincount(targets, weights=np.tile(m[d], 3), minlength=self.n) for d in range(3)], axis=1)

    def face_normals(self, x: np.ndarray) -> np.ndarray:
        """Unit face normals ``(m, 3)`` at ``x`` (for the vertex normals of the projection)."""
        _, nrm, _, _ = self._faces(x)
        return np.stack(nrm, axis=1)


def hinge_bending_energy(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Thin-plate hinge energy ``E = Σ 3|e|²/A (1 − cos θ)`` (dimensionless), ch. 5 eq. (5), App. C.

    ``vertices`` ``(n, 3)``, ``faces`` ``(m, 3)`` (manifold, consistently
    wound). All quantities are those of the current shape; boundary edges
    contribute nothing. Triangulation dependent: about 2× ``∫H² dA`` on
    icospheres and 6× on grids, so it is not the Willmore energy users see
    (:func:`willmore_functional`).
    """
    vertices = np.asarray(vertices, float)
    return PlateHingeKernel(faces, hg.hinge_stencils(faces, len(vertices))).energy(vertices)


def hinge_bending_gradient(vertices: np.ndarray, faces: np.ndarray):
    """Energy and fully nonlinear gradient of :func:`hinge_bending_energy` (ch. 5 App. C).

    Returns ``(energy, gradient (n, 3))`` in 1/length: the in-plane part
    ``3 (1 − cos θ) ∇(|e|²/A)`` plus the bending part ``3 (|e|²/A) sin θ ∇θ``.
    The gradient sums to zero and has no torque (rigid invariance) and is
    orthogonal to the positions about any point (scale invariance).
    """
    vertices = np.asarray(vertices, float)
    return PlateHingeKernel(faces, hg.hinge_stencils(faces, len(vertices))).energy_and_gradient(vertices)


def willmore_functional(vertices: np.ndarray, faces: np.ndarray) -> float:
    """The Willmore energy reported to users, ``W = ∫ H² dA − Σ_i K_i A_i`` (dimensionless), ch. 5 §7.

    ``H_i`` is the cotan mean curvature (the mean of the principal curvatures,
    :func:`solvers.curvature.mean_curvature`) with mixed-Voronoi areas
    ``A_i``; ``K_i A_i`` are the angle defects including the boundary term
    ``π − Σθ``, so on closed meshes ``W = ∫H² dA − 2πχ``. A round sphere gives
    ``W → 0`` (``∫H² → 4π``); a discrete icosphere gives a slightly negative
    value (−0.015 at 2,562 vertices), reported as is. On open meshes the
    boundary term is included (``W = −2π`` for a flat disk).

    (``solvers.curvature.willmore_energy`` is the course's ch. 3 ``∫H²``
    without the Gauss–Bonnet term.)
    """
    # one pass over the triangles (the same quantities as mean_curvature / mixed_voronoi_areas /
    # angle_defects, which each redo it): edge vectors, cotangents, corner angles, normals
    x = np.asarray(vertices, float)
    f = np.asarray(faces, np.int64)
    n = len(x)
    e = geo.face_vectors(x, f)  # e[:, k] = p_{k+2} − p_{k+1}, the edge opposite corner k
    sq = np.einsum("fkd,fkd->fk", e, e)
    area_normal = geo._cross(e[:, 0], e[:, 1])  # (p1 − p0) × (p2 − p0): 2 A n_f
    double_areas = np.sqrt(np.einsum("fd,fd->f", area_normal, area_normal))
    dots = -np.einsum("fkd,fkd->fk", e[:, [2, 0, 1]], e[:, [1, 2, 0]])
    with np.errstate(divide="ignore", invalid="ignore"):
        cot = dots / double_areas[:, None]
    # (L x) at corner c: ½ cot_{c+1} e_{c+1} − ½ cot_{c−1} e_{c−1} (the cotan Laplacian's rows)
    nxt, prv = [1, 2, 0], [2, 0, 1]
    lx_corner = 0.5 * (cot[:, nxt, None] * e[:, nxt] - cot[:, prv, None] * e[:, prv])
    idx = f.ravel()
    lx = np.stack([np.bincount(idx, weights=lx_corner[..., d].ravel(), minlength=n) for d in range(3)], axis=1)
    normal = np.stack([np.bincount(idx, weights=np.repeat(area_normal[:, d], 3), minlength=n) for d in range(3)], axis=1)
    # mixed Voronoi areas (geometry.mixed_voronoi_areas)
    voronoi = (sq[:, nxt] * cot[:, nxt] + sq[:, prv] * cot[:, prv]) / 8.0
    obtuse = dots < 0
    part = np.where(obtuse.any(axis=1)[:, None], np.where(obtuse, 0.25, 0.125) * double_areas[:, None], voronoi)
    area = np.bincount(idx, weights=part.ravel(), minlength=n)
    # H A = (L x)·n̂ / 2  →  H² A = ((L x)·n̂)² / (4 A)
    norm = np.linalg.norm(normal, axis=1)
    proj = np.divide(np.einsum("id,id->i", lx, normal), norm, out=np.zeros(n), where=norm > 0)
    h2a = np.divide(proj * proj, 4.0 * area, out=np.zeros(n), where=area > 0)
    angle_sum = np.bincount(idx, weights=np.arctan2(double_areas[:, None], dots).ravel(), minlength=n)
    used = np.bincount(idx, minlength=n) > 0
    full = np.where(boundary_vertex_mask(f, n), np.pi, 2.0 * np.pi)
    defects = np.where(used, full - angle_sum, 0.0)
    return float(np.sum(h2a) - np.sum(defects))


def volume_gradient(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """``∇ Vol`` ``(n, 3)`` in length²: ``⅙ Σ_{faces ∋ i} x_j × x_k`` (``(i, j, k)`` counter-clockwise).

    On a closed mesh this is the vertex vector area (ch. 3 §2.2) and does not
    depend on the origin.
    """
    p = np.asarray(vertices, float)[faces]
    per_corner = np.cross(p[:, [1, 2, 0]], p[:, [2, 0, 1]]) / 6.0  # (m, 3, 3)
    return _scatter_corners(faces, per_corner, len(vertices))


def area_gradient(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """``∇ Area`` ``(n, 3)`` in length: ``Σ_{faces ∋ i} ½ n_f × (x_k − x_j)`` (equal to ``L x``, the cotan Laplacian)."""
    x = np.asarray(vertices, float)
    n = geo.face_normals(x, faces)
    per_corner = 0.5 * np.cross(n[:, None, :], geo.face_vectors(x, faces))
    return _scatter_corners(faces, per_corner, len(vertices))


def _scatter_corners(faces, per_corner, n):
    idx = np.asarray(faces).ravel()
    flat = per_corner.reshape(-1, 3)
    return np.stack([np.bincount(idx, weights=flat[:, d], minlength=n) for d in range(3)], axis=1)


# --- the solver -----------------------------------------------------------------------


@dataclass
class WillmoreResult:
    """What :func:`willmore_fair` and :meth:`WillmoreFairing.result` return.

    ``positions`` ``(n, 3)``; ``willmore_before``/``willmore_after``: ``W`` of
    :func:`willmore_functional`; ``hinge_energy_before``/``after``: the
    minimised energy (never show it as "Willmore energy"); ``volume_*`` (None
    on open meshes) and ``area_*`` in length³ and length²; ``steps``: steps
    taken; ``converged``: stopped early (relative energy change below the
    tolerance, or no step lowered it); ``setup_time`` (stencils, ordering),
    ``factor_time`` (all factorisations), ``step_time`` (all steps), seconds;
    ``factorizations``; ``preserve``: the
    constraint actually applied (``'NONE'`` when fixed vertices hold the
    size); ``warnings`` and ``notes``: sentences for the user.
    """

    positions: np.ndarray
    willmore_before: float
    willmore_after: float
    hinge_energy_before: float
    hinge_energy_after: float
    volume_before: float | None
    volume_after: float | None
    area_before: float
    area_after: float
    steps: int
    converged: bool
    factor_time: float
    step_time: float
    factorizations: int
    preserve: str
    setup_time: float = 0.0
    warnings: list = field(default_factory=list)
    notes: list = field(default_factory=list)

    @property
    def volume_change(self) -> float | None:
        """Relative volume change ``(V1 − V0)/|V0|`` (None on open meshes)."""
        if self.volume_before is None or self.volume_after is None or self.volume_before == 0:
            return None
        return (self.volume_after - self.volume_before) / abs(self.volume_before)

    @property
    def area_change(self) -> float:
        """Relative area change ``(A1 − A0)/A0``."""
        return (self.area_after - self.area_before) / self.area_before


class WillmoreFairing:
    """Stateful Willmore fairing: validate once, factorise once, then :meth:`step`.

    Parameters
    ----------
    vertices : ``(n, 3)`` float64 positions (any unit; results scale with them).
    faces : ``(m, 3)`` int triangles, consistently wound. Validated with
        :func:`solvers.mesh_checks.validate_triangle_mesh` (``MeshError`` for
        NaN, zero-area, non-manifold or mis-wound input) before any state.
    step_size : dimensionless ``c`` of the time step ``h = c · h̄²`` (``h̄``
        the mean edge length of the input), > 0.
    preserve : ``'VOLUME'`` (closed meshes; an open mesh falls back to
        ``'AREA'`` with a warning), ``'AREA'`` or ``'NONE'``. Not applied when
        fixed vertices surround the free region (module docstring); a note
        says so.
    fixed : ``(n,)`` bool, vertices that never move (bit-exactly). Loose
        vertices are always fixed.
    fix_boundary : keep the open-boundary vertices fixed. ``None`` (default):
        only when ``fixed`` selects no vertex ("open meshes with no fixed set
        keep their boundary vertices fixed").
    newton_iterations : inexact Newton iterations per backward-Euler step (≥ 1).
    line_search : backtrack on the energy so that it never increases.
    tangential : ``'REGULARIZE'``, ``'RELAX'``, ``'NORMAL'`` or ``'FREE'`` (module docstring).
    relax_tolerance : for ``'REGULARIZE'`` and ``'RELAX'``: the relative energy
        decrease per step below which updates are projected onto the normals
        (and, for ``'REGULARIZE'``, the regulariser starts) from then on.
    relax_sweeps : for ``'REGULARIZE'``: umbrella sweeps of the tangential
        regulariser per step (count, ≥ 0; 0: none, only the one-time relaxation).
    initial_sweeps : for ``'REGULARIZE'``: sweeps of the one-time relaxation of
        the input's layout before the first step (count, ≥ 0).
    free_phase : for ``'REGULARIZE'``: start with free steps (True) or project
        onto the normals from the first step (False).
    tolerance : stop when a step lowers the hinge energy by less than this
        fraction of it (0 disables the early stop).
    max_move : trust region, in mean edge lengths: no vertex moves further in
        one step (0 disables).
    refactor_every : refactorise ``I + hQ̄`` at the current shape every this
        many steps (0: never).
    refactor_drift : also refactorise when the RMS relative change of the edge
        lengths since the last factorisation exceeds this (0: never).
    adaptive_step : grow the step towards the minimiser: after a step the line
        search took in full, ``h`` doubles (up to ``max_step_growth`` × the
        initial ``h``); after one it had to shorten below half, ``h`` halves (not
        below the initial one); each change refactorises ``I + hQ̄`` at the
        current shape. For hole filling, where the result wanted is the
        minimiser with the surrounding rings fixed, not a time of the flow: a
        Fill + Poke fan reaches 0.0006 of the sphere in 20 steps instead of
        0.05 at the fixed ``c = 1`` (which needs 86 steps). Off by default.

    Attributes: ``positions`` (current, ``(n, 3)``, input order), ``fixed``
    ``(n,)``, ``h``, ``mean_edge_length``, ``closed``, ``preserve`` (after the
    fallback), ``constrained`` (whether the size constraint is applied),
    ``warnings``, ``notes``, ``report`` (validation), ``energy`` (current
    hinge energy), ``energy_history``, ``steps_done``, ``converged``,
    ``projecting`` (updates are projected onto normals now),
    ``smooth_threshold`` (``'REGULARIZE'``: an input whose free first step
    would lower ``E`` by less than this fraction, 0.02, counts as smooth and
    skips the free phase). Nothing is
    factorised until :meth:`prepare` (called by the first :meth:`step`), so a
    progress bar can cover it.

    Internally vertices are renumbered in the nested-dissection order of the
    stencil graph (the factor needs no permutation per solve and gathers stay
    local); inputs and outputs are in the caller's order.
    """

    def __init__(self, vertices, faces, *, step_size: float = 1.0, preserve: str = "VOLUME", fixed=None,
                 fix_boundary: bool | None = None, newton_iterations: int = 1, line_search: bool = True,
                 tangential: str = "REGULARIZE", relax_tolerance: float = 1e-3, tolerance: float = 1e-6,
                 max_move: float = 0.5, refactor_every: int = 0, refactor_drift: float = 0.0,
                 adaptive_step: bool = False, max_step_growth: float = 1000.0,
                 relax_sweeps: int = 10, initial_sweeps: int = 50, free_phase: bool = True):
        vertices = np.asarray(vertices, float)
        faces = np.asarray(faces, np.int64)
        if vertices.ndim != 2 or vertices.shape[1] != 3:
            raise ValueError(f"vertices must be an (n, 3) array, got shape {vertices.shape}")
        self.report = validate_triangle_mesh(vertices, faces)
        if not np.isfinite(step_size) or step_size <= 0:
            raise ValueError("the step size must be a positive number")
        preserve = str(preserve).upper()
        if preserve not in PRESERVE_MODES:
            raise ValueError(f"preserve must be one of {', '.join(PRESERVE_MODES)}, not {preserve!r}")
        tangential = str(tangential).upper()
        if tangential not in TANGENTIAL_MODES:
            raise ValueError(f"tangential must be one of {', '.join(TANGENTIAL_MODES)}, not {tangential!r}")
        if int(newton_iterations) < 1:
            raise ValueError("newton_iterations must be at least 1")
        for name, value in (("tolerance", tolerance), ("relax_tolerance", relax_tolerance), ("max_move", max_move),
                            ("refactor_every", refactor_every), ("refactor_drift", refactor_drift)):
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"{name} must be a non-negative number")
        n = len(vertices)
        self.n_vertices = n
        self.faces = faces
        self.warnings = list(self.report.warnings)
        self.notes: list[str] = []
        self.rest_positions = vertices.copy()
        edges, _, edge_faces = edge_face_incidence(faces)  # once: closedness, boundary, edge length
        boundary_edges = edges[edge_faces == 1]
        self.closed = len(boundary_edges) == 0  # no boundary loop

        # -- fixed and free vertices
        used = np.bincount(faces.ravel(), minlength=n) > 0
        user_fixed = np.zeros(n, bool) if fixed is None else np.asarray(fixed, bool).copy()
        if user_fixed.shape != (n,):
            raise ValueError(f"fixed must be a boolean array of {n} entries, got shape {user_fixed.shape}")
        if fix_boundary is None:
            fix_boundary = not user_fixed[used].any()
        boundary = np.zeros(n, bool)
        boundary[boundary_edges.ravel()] = True
        fixed_mask = user_fixed | ~used
        if fix_boundary:
            fixed_mask |= boundary
        if not (~fixed_mask).any():
            raise ValueError("every vertex is fixed: nothing to fair (free some vertices or clear the fixed group)")
        self.fixed = fixed_mask
        self.boundary = boundary

        # -- size constraint
        self.anchored = bool(fixed_mask[used].any())
        free_boundary = bool((boundary & ~fixed_mask).any())
        self.constrained = preserve != "NONE" and (not self.anchored or free_boundary)
        if preserve == "VOLUME" and not self.closed:
            preserve = "AREA"
            if self.constrained:
                self.warnings.append("the mesh is open, so its area is kept instead of its volume")
        self.preserve = preserve
        if preserve != "NONE" and not self.constrained:
            self.notes.append("the fixed vertices hold the shape in place, so its size is not constrained")
        self.volume_before = enclosed_volume(vertices, faces) if self.closed else None
        self.area_before = surface_area(vertices, faces)
        if self.constrained and preserve == "VOLUME" and not abs(self.volume_before) > 1e-9 * self.area_before ** 1.5:
            raise ValueError("the mesh encloses no volume; use Preserve Area or None")
        self._target = self.volume_before if preserve == "VOLUME" else self.area_before

        # -- step and options
        self.mean_edge_length = float(geo.edge_lengths(vertices, edges).mean())
        self.step_size = float(step_size)
        self.h = self.step_size * self.mean_edge_length**2
        self.adaptive_step = bool(adaptive_step)
        growth = float(max_step_growth)
        if not np.isfinite(growth) or growth < 1.0:
            raise ValueError("max_step_growth must be a number ≥ 1")
        self.h_min, self.h_max = self.h, self.h * growth
        self._last_alpha = 1.0
        self.newton_iterations = int(newton_iterations)
        self.line_search = bool(line_search)
        self.tangential = tangential
        self.projecting = tangential == "NORMAL" or (tangential == "REGULARIZE" and not free_phase)
        if int(relax_sweeps) < 0 or int(initial_sweeps) < 0:
            raise ValueError("relax_sweeps and initial_sweeps must be non-negative")
        self.relax_sweeps = int(relax_sweeps) if tangential == "REGULARIZE" else 0
        self.initial_sweeps = int(initial_sweeps) if tangential == "REGULARIZE" else 0
        self._pre_relaxed = False
        self.smooth_threshold = 0.02  # predicted relative decrease of a free first step (icosphere 0.004, noise ≥ 0.15)
        self.relax_tolerance = float(relax_tolerance)
        self.tolerance = float(tolerance)
        self.max_move = float(max_move)
        self.refactor_every = int(refactor_every)
        self.refactor_drift = float(refactor_drift)

        self.steps_done = 0
        self.converged = False
        self.factorizations = 0
        self.factor_time = 0.0
        self.setup_time = 0.0
        self.step_time = 0.0
        self._factor = None
        self._kernel = None
        self._metric_lengths = None
        self._steps_since_factor = 0
        self._willmore_before = None
        self._x_input = self.rest_positions

    def _setup(self) -> None:
        """Stencils, nested-dissection numbering, the energy kernel and the first gradient (once)."""
        if self._kernel is not None:
            return
        t0 = time.perf_counter()
        vertices, faces, n = self._x_input, self.faces, self.n_vertices
        hinges = hg.hinge_stencils(faces, n)
        order = hg.nested_dissection_order(hg.stencil_pairs(hinges), vertices)
        self._order = order  # internal vertex i is input vertex order[i]
        self._rank = np.empty(n, np.int64)
        self._rank[order] = np.arange(n)
        rank = self._rank
        self._faces = rank[faces]
        self._hinges = hg.HingeStencils(vertices=rank[hinges.vertices], faces=hinges.faces, edges=hinges.edges,
                                        corners=hinges.corners, n_vertices=n)
        self._x = vertices[order]
        self._fixed = self.fixed[order]
        self._free = np.flatnonzero(~self._fixed)
        self._relax_idx = np.flatnonzero(~self._fixed & ~self.boundary[order])
        # every edge at a non-boundary vertex is interior, i.e. a hinge edge x0–x1
        e0, e1 = self._hinges.vertices[:, 0], self._hinges.vertices[:, 1]
        adjacency = sp.csr_matrix((np.ones(2 * len(e0)), (np.concatenate([e0, e1]), np.concatenate([e1, e0]))),
                                  shape=(n, n))
        self._relax_adjacency = adjacency[self._relax_idx]
        self._relax_inner = self._relax_adjacency[:, self._relax_idx]
        self._relax_inv_degree = 1.0 / np.maximum(np.asarray(self._relax_adjacency.sum(axis=1)).ravel(), 1.0)
        self._edges = geo.unique_edges(self._faces)[0] if self.refactor_drift else None
        kernel = PlateHingeKernel(self._faces, self._hinges)
        energy, gradient = kernel.energy_and_gradient(self._x)
        if not np.isfinite(energy):
            raise ValueError("the bending energy of this mesh is not finite (collapsed triangles)")
        self._kernel = kernel
        self._energy, self._gradient = energy, gradient
        self._energy_before = energy
        self._energy_history = [energy]
        self.setup_time += time.perf_counter() - t0

    @property
    def energy(self) -> float:
        """Current hinge energy ``E`` (the minimised quantity; not the Willmore energy ``W``)."""
        self._setup()
        return self._energy

    @property
    def energy_before(self) -> float:
        """Hinge energy of the input."""
        self._setup()
        return self._energy_before

    @property
    def energy_history(self) -> list:
        """Hinge energy after each accepted step, starting with the input's."""
        self._setup()
        return self._energy_history

    # -- positions in the caller's order ------------------------------------------

    @property
    def positions(self) -> np.ndarray:
        """Current positions ``(n, 3)`` in the input order (a copy)."""
        if self._kernel is None:
            return self._x_input.copy()
        return self._x[self._rank]

    @property
    def free(self) -> np.ndarray:
        """Indices (input order) of the vertices that move."""
        return np.flatnonzero(~self.fixed)

    # -- factorisation ------------------------------------------------------------

    def prepare(self) -> None:
        """Assemble ``Q̄`` at the current shape and factorise ``I + h Q̄`` on the free vertices (ch. 5 §5, §7).

        The first call also builds the stencils, the vertex numbering and the
        first gradient. Called by the first :meth:`step`; call it yourself to
        time or report the one-time cost separately.
        """
        self._setup()
        t0 = time.perf_counter()
        x, faces, hinges = self._x, self._faces, self._hinges
        cot = hg.hinge_cotangents(x, faces, hinges)
        q = hg.assemble_q_matrix(hinges, hg.hinge_k_vectors(cot), hg.hinge_areas(x, faces, hinges))
        f = self._free
        if len(f) < self.n_vertices:
            q = q[f][:, f]
        system = sp.identity(len(f), format="csc") + self.h * q
        self._factor = hg.SymmetricFactor(system, prefer_cholmod=True)
        self._metric_lengths = geo.edge_lengths(x, self._edges) if self._edges is not None else None
        self._steps_since_factor = 0
        self.factorizations += 1
        self.factor_time += time.perf_counter() - t0

    def _needs_refactor(self) -> bool:
        if self.refactor_every and self._steps_since_factor >= self.refactor_every:
            return True
        if self.refactor_drift:
            lengths = geo.edge_lengths(self._x, self._edges)
            return bool(np.sqrt(np.mean((lengths / self._metric_lengths - 1.0) ** 2)) > self.refactor_drift)
        return False

    # -- size constraint ----------------------------------------------------------

    def _measure(self, x):
        return self._kernel.volume(x) if self.preserve == "VOLUME" else self._kernel.area(x)

    def _constrain(self, x: np.ndarray) -> np.ndarray:
        """Restore the preserved volume or area in place (relative error ≤ 1e-9 when it converges)."""
        if not self.constrained:
            return x
        target, f = self._target, self._free
        if not self.anchored:
            # Uniform scaling about the centroid: exact, and E is scale invariant.
            value = self._measure(x)
            if np.isfinite(value) and value > 0:
                c = x[f].mean(axis=0)
                x[f] = c + (x[f] - c) * (target / value) ** (1.0 / 3.0 if self.preserve == "VOLUME" else 0.5)
            return x
        grad_fn = volume_gradient if self.preserve == "VOLUME" else area_gradient
        for _ in range(8):
            value = self._measure(x)
            if not np.isfinite(value) or abs(value - target) <= 1e-10 * abs(target):
                break
            g = grad_fn(x, self._faces)[f]
            gg = float(np.sum(g * g))
            if not gg > 0:
                break
            x[f] += ((target - value) / gg) * g
        return x

    # -- one step -----------------------------------------------------------------

    def _vertex_normals(self, x):
        """Area-weighted unit vertex normals ``(n, 3)`` (zero where undefined)."""
        acc = self._kernel.area_weighted_vertex_normals(x)
        length = np.linalg.norm(acc, axis=1, keepdims=True)
        return np.divide(acc, length, out=np.zeros_like(acc), where=length > 0)

    def _direction(self, x, grad, normals):
        """The inexact-Newton update ``y − x`` on the free vertices, ``(k, 3)``."""
        f = self._free

        def precondition(rhs):
            if normals is None:
                return self._factor.solve(rhs)
            rhs = np.einsum("ij,ij->i", rhs, normals)[:, None] * normals
            out = self._factor.solve(rhs)
            return np.einsum("ij,ij->i", out, normals)[:, None] * normals

        delta = -self.h * precondition(grad[f])
        for _ in range(self.newton_iterations - 1):
            y = x.copy()
            y[f] += delta
            _, grad_y = self._kernel.energy_and_gradient(y)
            if not np.isfinite(grad_y).all():
                break
            delta -= precondition(delta + self.h * grad_y[f])  # G(y) = y − x + h ∇E(y)
        if self.max_move:
            longest = float(np.sqrt(np.max(np.einsum("ij,ij->i", delta, delta)))) if len(delta) else 0.0
            limit = self.max_move * self.mean_edge_length
            if longest > limit:
                delta *= limit / longest
        return delta

    def _search(self, x, grad, direction):
        """Backtracking line search; returns ``(positions, energy, gradient)`` or None."""
        f, e0 = self._free, self._energy
        slope = min(float(np.sum(grad[f] * direction)), 0.0)
        alpha = 1.0
        for _ in range(40 if self.line_search else 1):
            trial = x.copy()
            trial[f] += alpha * direction
            trial = self._constrain(trial)
            energy, gradient = self._kernel.energy_and_gradient(trial)
            if np.isfinite(energy) and np.isfinite(gradient).all() and (
                    not self.line_search or energy <= e0 + 1e-4 * alpha * slope):
                self._last_alpha = alpha
                return trial, energy, gradient
            alpha *= 0.5
        return None

    def _regularizer(self, x, normals, sweeps=None):
        """The tangential regulariser's displacement ``(n, 3)`` (zero off the relaxed vertices).

        ``sweeps`` (default :attr:`relax_sweeps`) Jacobi sweeps of uniform (umbrella) Laplacian
        relaxation of the free interior vertices within their tangent planes
        (normals ``(n, 3)`` of ``x``): each sweep moves vertex ``i`` half-way
        to the centroid ``c_i`` of its edge neighbours along the tangential
        part of ``c_i − x_i``. The total tangential move ``t_i`` is then
        lowered along the normal by ``½ κ_i |t_i|²`` so the vertex stays on
        the surface to second order, with ``κ_i = −2 n_i·(c_i − x_i) /
        mean_j |x_j − x_i|²`` the normal curvature the umbrella vector
        measures at ``x`` (exact on a sphere). The triangulation evens out
        (an icosphere's lowers the hinge energy from 25.51 to 25.14) while the
        shape does not change to second order. Scale invariant.
        """
        idx = self._relax_idx
        sweeps = self.relax_sweeps if sweeps is None else int(sweeps)
        out = np.zeros_like(x)
        if len(idx) == 0 or sweeps == 0:
            return out
        n = normals[idx]
        adjacency, inner, inv_degree = self._relax_adjacency, self._relax_inner, self._relax_inv_degree
        xi = x[idx]
        neighbour_sum = adjacency @ x
        outer = neighbour_sum - inner @ xi  # the neighbours that do not move, once per call
        umbrella = neighbour_sum * inv_degree[:, None] - xi
        mean_sq = (adjacency @ np.einsum("ij,ij->i", x, x)) * inv_degree \
            - np.einsum("ij,ij->i", xi, xi) - 2 * np.einsum("ij,ij->i", xi, umbrella)
        normal_part = np.einsum("ij,ij->i", umbrella, n)
        curvature = np.divide(-2.0 * normal_part, mean_sq, out=np.zeros_like(mean_sq), where=mean_sq > 0)
        yi = xi.copy()
        for sweep in range(sweeps):
            if sweep:
                umbrella = inner @ yi
                umbrella += outer
                umbrella *= inv_degree[:, None]
                umbrella -= yi
                normal_part = np.einsum("ij,ij->i", umbrella, n)
            umbrella -= normal_part[:, None] * n
            umbrella *= 0.5
            yi += umbrella
        move = yi - xi
        out[idx] = move - (0.5 * curvature * np.einsum("ij,ij->i", move, move))[:, None] * n
        return out

    def _pre_relax(self):
        """Before the first step of a smooth input: relax its layout (``initial_sweeps``), kept if that lowers ``E``."""
        self._pre_relaxed = True
        if self.initial_sweeps == 0 or len(self._relax_idx) == 0:
            return
        x = self._x
        x = self._constrain(x + self._regularizer(x, self._vertex_normals(x), self.initial_sweeps))
        energy, gradient = self._kernel.energy_and_gradient(x)
        if np.isfinite(energy) and np.isfinite(gradient).all() and energy < self._energy:
            self._x, self._energy, self._gradient = x, energy, gradient

    def _regularized_step(self):
        """Normal-projected Newton step plus the tangential regulariser, searched together."""
        if not self._pre_relaxed:
            self._pre_relax()
            self._pre_relaxed = True
        x, grad, f = self._x, self._gradient, self._free
        normals = self._vertex_normals(x)
        normal_step = self._direction(x, grad, normals[f])
        tangential = self._regularizer(x, normals)[f]
        if self.max_move:
            longest = float(np.sqrt(np.max(np.einsum("ij,ij->i", tangential, tangential)))) if len(f) else 0.0
            limit = self.max_move * self.mean_edge_length
            if longest > limit:
                tangential *= limit / longest
        combined = normal_step + tangential
        accepted = None
        if float(np.sum(grad[f] * combined)) < 0:
            accepted = self._search(x, grad, combined)
        if accepted is None:  # the regulariser would raise the energy here: the normal step alone
            accepted = self._search(x, grad, normal_step)
        return accepted

    def step(self) -> np.ndarray:
        """Take one backward-Euler step (inexact Newton, line search, constraint); returns the positions (a copy).

        With ``tangential='REGULARIZE'`` the Newton step is projected onto the
        vertex normals and the tangential regulariser's displacement
        (:meth:`_regularizer`) is added to it, both under one line search.
        Once :attr:`converged` is True further calls change nothing.
        """
        if self.converged:
            return self.positions
        if self._factor is None or self._needs_refactor():
            self.prepare()
        t0 = time.perf_counter()
        e0 = self._energy
        free_direction = None
        if self.tangential == "REGULARIZE" and not self.projecting and self.steps_done == 0:
            # A smooth input (the free step would lower E by < smooth_threshold) skips the free phase.
            free_direction = self._direction(self._x, self._gradient, None)
            slope = float(np.sum(self._gradient[self._free] * free_direction))
            predicted = -0.5 * slope / abs(self._energy) if self._energy else 0.0
            if predicted < self.smooth_threshold:
                self.projecting = True
                self._pre_relax()
            self._pre_relaxed = True  # only smooth inputs are pre-relaxed (noisy tangent planes mislead it)
        if self.tangential == "REGULARIZE" and self.projecting:
            accepted = self._regularized_step()
        else:
            x, grad = self._x, self._gradient
            accepted = None
            for _ in range(2):
                normals = self._vertex_normals(x)[self._free] if self.projecting else None
                if free_direction is not None and normals is None:
                    direction, free_direction = free_direction, None
                else:
                    direction = self._direction(x, grad, normals)
                accepted = self._search(x, grad, direction)
                if accepted is not None or self.projecting or self.tangential not in ("RELAX", "REGULARIZE"):
                    break
                self.projecting = True  # a free step found no lower energy: try the normal part alone
        self.step_time += time.perf_counter() - t0
        if accepted is None:
            if not self.line_search:
                raise FloatingPointError("the fairing step produced degenerate triangles; use a smaller step size")
            self.converged = True  # no step along the update lowers the energy
            return self.positions
        self._x, self._energy, self._gradient = accepted
        if self.adaptive_step:
            if self._last_alpha >= 1.0 and self.h < self.h_max:
                self.h = min(2.0 * self.h, self.h_max)
                self._factor = None  # refactorised at the next step
            elif self._last_alpha < 0.5 and self.h > self.h_min:
                self.h = max(0.5 * self.h, self.h_min)
                self._factor = None
        self.steps_done += 1
        self._steps_since_factor += 1
        self._energy_history.append(self._energy)
        decrease = (e0 - self._energy) / abs(e0) if e0 else 0.0
        if self.tangential in ("RELAX", "REGULARIZE") and not self.projecting and decrease < self.relax_tolerance:
            self.projecting = True
        if self.tolerance and decrease <= self.tolerance:
            self.converged = True
        return self.positions

    def iter_frames(self, n_steps: int):
        """Generator of at most ``n_steps`` successive positions ``(n, 3)``; stops early on convergence."""
        for _ in range(int(n_steps)):
            if self.converged:
                return
            before = self.steps_done
            x = self.step()
            if self.steps_done == before:  # converged without moving
                return
            yield x

    def run(self, n_steps: int) -> "WillmoreResult":
        """Take up to ``n_steps`` steps (fewer on convergence) and return :meth:`result`."""
        for _ in self.iter_frames(n_steps):
            pass
        return self.result()

    @property
    def willmore_before(self) -> float:
        """``W`` of the input (computed on first use)."""
        if self._willmore_before is None:
            self._willmore_before = willmore_functional(self.rest_positions, self.faces)
        return self._willmore_before

    @property
    def willmore(self) -> float:
        """``W`` of the current positions (:func:`willmore_functional`)."""
        return willmore_functional(self.positions, self.faces)

    def result(self) -> WillmoreResult:
        """Summary of the run so far (:class:`WillmoreResult`)."""
        x = self.positions
        return WillmoreResult(
            positions=x,
            willmore_before=self.willmore_before,
            willmore_after=self.willmore,
            hinge_energy_before=self.energy_before,
            hinge_energy_after=self.energy,
            volume_before=self.volume_before,
            volume_after=enclosed_volume(x, self.faces) if self.closed else None,
            area_before=self.area_before,
            area_after=surface_area(x, self.faces),
            steps=self.steps_done,
            converged=self.converged,
            factor_time=self.factor_time,
            step_time=self.step_time,
            factorizations=self.factorizations,
            preserve=self.preserve if self.constrained else "NONE",
            setup_time=self.setup_time,
            warnings=list(self.warnings),
            notes=list(self.notes),
        )


def willmore_fair(vertices, faces, steps: int = 20, step_size: float = 1.0, preserve: str = "VOLUME",
                  fixed=None, **options) -> WillmoreResult:
    """One call: validate, fair for up to ``steps`` steps, return a :class:`WillmoreResult`.

    ``options`` are the remaining keyword arguments of :class:`WillmoreFairing`
    (``fix_boundary``, ``newton_iterations``, ``line_search``, ``tangential``,
    ``relax_tolerance``, ``tolerance``, ``max_move``, ``refactor_every``,
    ``refactor_drift``, ``relax_sweeps``, ``initial_sweeps``, ``free_phase``).
    """
    if int(steps) < 1:
        raise ValueError("steps must be at least 1")
    solver = WillmoreFairing(vertices, faces, step_size=step_size, preserve=preserve, fixed=fixed, **options)
    return solver.run(int(steps))
