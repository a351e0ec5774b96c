"""Circulation-preserving simplicial fluid on tet meshes (course notes ch. 9 §2–4, Fig. 6, App. B).

State: face fluxes ``U`` ``(F,)`` (primal 2-form, ``U_f = ∫_f u·n``) and
vorticity ``Ω`` ``(E,)`` on the dual faces of edges (dual 2-form, ``Ω = C U``
with ``C = d1ᵀ ⋆2`` — ch. 9 §3.3). One step of length ``h`` (Fig. 6):

1. **advect vorticity** — every dual vertex ``c_t`` (tet circumcentre, or
   barycentre where the mesher's fallback applies, :attr:`TetMesh.dual_points`)
   is traced backwards through the velocity field with the explicit midpoint
   rule (RK2), ``ĉ = c − h u(c − ½h u(c))``; the velocity ``v̂_t = u(ĉ_t)`` is
   interpolated there and every dual edge ``a → b`` (the dual of interior face
   ``f``, oriented along its normal, from the tet where ``f`` is outward to the
   other) gets the trapezoid circulation ``g_f = ½(v̂_a + v̂_b)·(ĉ_b − ĉ_a)``.
   The new vorticity is the circulation around each backtracked dual loop,
   ``Ω = d1ᵀ g`` — the sum of ``g`` over the ring of tets around each edge, so
   Kelvin's theorem holds for every union of dual faces by construction;
2. **forces** — ``Ω += h C F`` with ``F`` the face fluxes of a body force
   given per dual vertex (:meth:`VolumeFluid.force_fluxes`: ``⋆2 F`` is the
   trapezoid circulation of the force along dual edges, so a gradient force
   adds no vorticity);
3. **viscosity** — implicit ``(⋆1 + νhL) ⋆1⁻¹ Ω' = Ω`` on interior edges with
   App. B's ``L = d1ᵀ⋆2d1 + ⋆1d0⋆0⁻¹d0ᵀ⋆1``. ``L`` is positive semidefinite,
   so this *diffuses*; §4.3 / Fig. 6 print ``⋆ − νhL``, which would amplify
   (the sign is tested);
4. **fluxes from vorticity** — ``L Φ = Ω`` (App. B eq. (8)) on the interior
   edges, ``U = d1 Φ`` (+ the harmonic part, below). ``L`` is factorised once.
   Every ``Ω`` of an inviscid step is a sum over dual loops, ``Ω = d1ᵀ g``; for those
   ``d1Φ`` is the ``⋆2``-orthogonal projection of ``⋆2⁻¹g`` onto ``range(d1)``, which
   :meth:`VolumeFluid._loop_fluxes` computes from the complementary Hodge parts with
   the (7× sparser) tet Laplacian ``d2⋆2⁻¹d2ᵀ`` — the same ``U`` to 1e-14, ``Φ`` is
   then solved for only when asked (:attr:`VolumeFluid.Phi`). Measured on the 32K-tet
   bunny: 0.013 s per projection instead of 0.07 s per solve with ``L`` (30M factor
   non-zeros), CPU per frame 0.31 → 0.11 s with the smoke.

Boundaries (§4.5): no-transfer walls — ``Φ = 0`` on boundary edges so every
boundary face has ``U = 0``; the wall is free-slip (the tangential wall
velocity is whatever the interior solve gives; vorticity is stored on interior
edges only, the inviscid wall bookkeeping of §4.5 is therefore not needed).
Inflow/outflow (§4.5): :meth:`VolumeFluid.set_boundary_flux` precomputes the
harmonic (curl-free, divergence-free) field carrying prescribed boundary fluxes and
re-adds it after every Poisson solve.

Topology (§4.6): for domains with tunnels (``b1 > 0``) the ``⋆2``-orthonormal
harmonic fluxes ``H`` of :func:`solvers.dec.harmonic_flux_basis` carry the
circulation around each tunnel: ``U = d1Φ + H c``; ``c`` is the projection of
the initial velocity and changes only by the forces' projection ``h Hᵀ⋆2F``.
Both curl-free parts (``H c`` and the inflow field) carry the backtracking but are left out
of the backtracked loops' circulation, which is taken of ``d1Φ`` alone: their exact
circulation round every dual loop is zero, their interpolant's is not.
Obstacles (voids, ``b2 > 0``) add one aggregated gauge row per obstacle surface (the
sum of its vertices' rows: the potential may take any constant there), which keeps
``L`` definite without over-constraining ``Φ``.

Velocity field used for backtracking (§4.4, "an equally accurate scheme"):
the Whitney vector of every tet (exact for divergence-free tets,
:func:`solvers.dec.tet_vectors_from_fluxes`), averaged to vertices with volume
weights, tangential at boundary vertices (normal part removed), and linearly
interpolated inside each tet (:class:`Velocity`). The whole map ``U → vertex
velocities`` is one precomputed sparse matrix. Point location is a vectorised
walk across faces from the previous tet (:class:`TetLocator`).
``exact_dual_vectors=True`` adds a per-tet constant so the field equals the
Whitney vector at every dual vertex (then Fig. 6's trapezoid reproduces ``⋆2U``
exactly on circumcentric dual edges); it is off by default because sliver tets
of mesher output have ill-conditioned Whitney vectors (measured: blow-up within
50 frames on a meshed cube).

Circulation of the backtracked loops — measured, and why the default is not the
literal Fig. 6: with the vertex-averaged field the trapezoid circulation of the
*unmoved* dual edges differs from ``⋆2U`` by O(h_mesh²) (28 % of ‖Ω‖ on a coarse
BCC box), and Fig. 6 re-applies that smoothing every step: on a mesher-made cube
a rigid rotation keeps 0.4 % of its energy after 30 steps of 0.04 s. The
default ``circulation="consistent"`` uses
``g = g(ĉ) + (1 − θ)(⋆2U − g(c))`` per dual edge: the backtracked-loop
circulation plus the rest-quadrature error of the unmoved loop, which is exact
at ``h = 0``; ``θ = fig6_blend`` (default 0.02) keeps a small part of Fig. 6's
smoothing, without which grid-scale noise grows slowly (+0.4 % energy per 20
steps from random fluxes; with θ = 0.02 it decays, ×0.46 in 20 steps, and the
rotation keeps 91 % of its energy after 30 steps). ``θ = 1`` is Fig. 6 exactly.
Either way every new ``Ω`` is a sum over dual loops, so Kelvin's theorem for
unions of dual faces holds by construction (tested).

Energy limiter (``energy_limiter=True``, default) — measured need: with a fixed
θ = 0.02 an inviscid, unforced, grid-scale puff (Gaussian jet σ ≈ 1.5 edges, CFL
0.6, h = 1/24 s) *gains* kinetic energy: ×5.1 in 60 steps on a 12K-tet BCC box,
×2.7 on a 10K-tet meshed sphere, and the bunny plume (F3's repro, buoyancy only)
diverges after frame 25 (KE 0.031 → 3.9, CFL 1.8 → 12 by frame 40). Switching the
ingredients: θ = 0 grows faster (×25), θ = 0.05 decays slowly (×0.91), θ = 0.1
loses 74 %, Fig. 6 (θ = 1) loses 80 % in 5 steps; the least-squares vertex
velocity of :mod:`.advection` (with or without tangential walls) instead of the
volume-averaged Whitney vectors changes nothing (×3.4–3.7); ``exact_dual_vectors``
grows too (×18). Backtracking through the exactly divergence-free piecewise-constant
Whitney field is stable on the BCC box (max ×1.02, then ×0.90) but blows up within
10 steps on the meshed sphere (slivers). So the gain comes from advecting the dual
loops through a reconstructed field that is not divergence-free (the P1 field has
‖div u‖ ≈ 15 % of ‖∇u‖ here), with too little of Fig. 6's smoothing to damp it,
not from the walls or the fallback tets. The limiter: after the advection (before
forces) the energy ``½‖d1Φ‖²_⋆2`` of the vortical part may not exceed its value
before the step; θ is raised just as far as needed (one extra projection when it
acts; the quadratic ``E(θ)`` is solved exactly, :meth:`VolumeFluid._limit_energy`),
so the result is still a sum over dual loops (Kelvin holds) and only grid-scale
smoothing is added. Measured: θ stays 0.03–0.08 on the puffs (KE non-increasing),
0.02–0.35 in the bunny plume, which then stays bounded (CFL ≤ 2.6 over 60 frames).
A uniform rescale of ``Ω`` is the last resort if even θ = 1 gains energy (never
needed in these measurements; ``advection_scale`` reports it).
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.spatial import cKDTree

from ..dec import harmonic_flux_basis
from ..dec.decomposition import flux_cohomology_generators
from ..hinges import SymmetricFactor, nested_dissection_order

__all__ = ["TetLocator", "FluxVelocityField", "Velocity", "VolumeFluid"]


# ----------------------------------------------------------------------------
# point location
# ----------------------------------------------------------------------------


class TetLocator:
    """Vectorised point location in a tet mesh by walking across faces.

    Parameters
    ----------
    vertices : (p, 3) float.
    tets : (q, 4) int.

    ``locate(points, start)`` returns ``(tet (n,), lam (n, 4), inside (n,))``:
    the tet containing each point (barycentric coordinates ``lam``). A point
    outside the domain is clamped to the boundary tet where its walk stopped
    (``lam`` clipped to ≥ 0 and renormalised, ``inside = False``). Walks that
    stall (non-convex boundary in the way, or a cycle) are finished by a
    nearest-centroid search over the ``k`` closest tets.
    """

    def __init__(self, vertices, tets):
        X = np.asarray(vertices, dtype=float)
        T = np.asarray(tets, dtype=np.int64)
        self.vertices, self.tets = X, T
        p = X[T]
        self.origin = p[:, 0].copy()
        M = np.swapaxes(p[:, 1:] - p[:, :1], 1, 2)  # (q, 3, 3) columns p_i - p_0
        self.inv = np.linalg.inv(M)
        # neighbour across the face opposite local vertex j
        q = len(T)
        fcs = np.sort(np.stack([np.delete(T, j, axis=1) for j in range(4)], axis=1), axis=2).reshape(-1, 3)
        n = len(X)
        key = (fcs[:, 0] * n + fcs[:, 1]) * n + fcs[:, 2]
        order = np.argsort(key, kind="stable")
        sk = key[order]
        same = np.flatnonzero(sk[1:] == sk[:-1])
        nb = np.full(4 * q, -1, dtype=np.int64)
        nb[order[same]] = order[same + 1] // 4
        nb[order[same + 1]] = order[same] // 4
        self.neighbours = nb.reshape(q, 4)
        self.centroids = p.mean(axis=1)
        self._tree = None
        self.search_threshold = 0.25

    def barycentric(self, points, tet):
        """Barycentric coordinates ``(n, 4)`` of ``points`` ``(n, 3)`` in tets ``tet`` ``(n,)``."""
        l = np.einsum("nij,nj->ni", self.inv[tet], points - self.origin[tet])
        return np.concatenate([1.0 - l.sum(axis=1, keepdims=True), l], axis=1)

    def locate(self, points, start, max_steps: int = 40, eps: float = 1e-10):
        pts = np.asarray(points, dtype=float)
        tet = np.asarray(start, dtype=np.int64).copy()
        lam = self.barycentric(pts, tet)
        inside = np.ones(len(pts), dtype=bool)
        active = np.flatnonzero(lam.min(axis=1) < -eps)
        stuck = np.zeros(0, dtype=np.int64)
        for _ in range(max_steps):
            if len(active) == 0:
                break
            la = lam[active]
            j = np.argmin(la, axis=1)
            nb = self.neighbours[tet[active], j]
            wall = nb < 0
            if wall.any():
                stuck = np.concatenate([stuck, active[wall]])
            move = active[~wall]
            tet[move] = nb[~wall]
            lam[move] = self.barycentric(pts[move], tet[move])
            active = move[lam[move].min(axis=1) < -eps]
        stuck = np.concatenate([stuck, active])
        if len(stuck):
            # points just outside a wall are clamped there; only points far from their last tet
            # (a concave part of the boundary in the way, or a cycling walk) are searched for
            far = lam[stuck].min(axis=1) < -self.search_threshold
            if far.any():
                sf = stuck[far]
                t2, l2, ok = self._search(pts[sf])
                tet[sf[ok]] = t2[ok]
                lam[sf[ok]] = l2[ok]
                lost = np.concatenate([stuck[~far], sf[~ok]])
            else:
                lost = stuck
            if len(lost):
                inside[lost] = False
                c = np.clip(lam[lost], 0.0, None)
                lam[lost] = c / c.sum(axis=1, keepdims=True)
        return tet, lam, inside

    def _search(self, pts, k: int = 16, eps: float = 1e-10):
        if self._tree is None:
            self._tree = cKDTree(self.centroids)
        k = min(k, len(self.tets))
        _, cand = self._tree.query(pts, k=k)
        cand = cand.reshape(len(pts), k)
        lam = self.barycentric(np.repeat(pts, k, axis=0), cand.ravel()).reshape(len(pts), k, 4)
        m = lam.min(axis=2)
        best = np.argmax(m, axis=1)
        r = np.arange(len(pts))
        return cand[r, best], lam[r, best], m[r, best] >= -eps

    def point_positions(self, tet, lam):
        """Positions ``(n, 3)`` of barycentric points."""
        return np.einsum("nj,njd->nd", lam, self.vertices[self.tets[tet]])


# ----------------------------------------------------------------------------
# velocity reconstruction
# ----------------------------------------------------------------------------


class FluxVelocityField:
    """Continuous velocity from face fluxes: Whitney per-tet vectors → vertex averages → linear in tets.

    ``matrix`` ``(3p, F)`` maps fluxes to vertex velocities (row ``3i+d`` =
    component ``d`` at vertex ``i``); boundary vertices keep only their
    tangential part (normal = area-weighted normal of the boundary faces).
    Exact for constant divergence-free fields tangent to the walls.
    """

    def __init__(self, cx, open_faces=None):
        """``open_faces``: optional mask over ``cx.boundary_simplices(2)`` of inflow/outflow faces;
        their vertices keep the normal part of the velocity."""
        X = cx.vertices
        T = cx.tets
        q = len(T)
        fi3 = cx.face_index(3)  # (q, 4) face opposite sorted vertex j
        b3 = cx.boundary(3).tocsc()  # (F, T): +1 when the face is outward-oriented in the tet
        # sign of face fi3[t, j] in tet t
        sign = np.asarray(b3[fi3.ravel(), np.repeat(np.arange(q), 4)]).reshape(q, 4)
        vol = np.abs(np.einsum("qi,qi->q", X[T[:, 1]] - X[T[:, 0]],
                               np.cross(X[T[:, 2]] - X[T[:, 0]], X[T[:, 3]] - X[T[:, 0]]))) / 6.0
        # u_t = -Σ_j F_j x_j / (3 vol), F_j = outward flux of face opposite corner j = sign * U
        coef = -(sign[:, :, None] * X[T]) / (3.0 * vol)[:, None, None]  # (q, 4, 3)
        rows = (3 * np.arange(q))[:, None, None] + np.arange(3)[None, None, :]
        rows = np.broadcast_to(rows, (q, 4, 3))
        cols = np.broadcast_to(fi3[:, :, None], (q, 4, 3))
        self.tet_matrix = sp.csr_matrix((coef.ravel(), (rows.ravel(), cols.ravel())), shape=(3 * q, cx.n_triangles))
        nv = len(X)
        w = np.bincount(T.ravel(), weights=np.repeat(vol, 4), minlength=nv)
        avg = sp.csr_matrix((np.repeat(vol, 4) / w[T.ravel()], (T.ravel(), np.repeat(np.arange(q), 4))), shape=(nv, q))
        # boundary vertex normals
        bidx = cx.boundary_simplices(2)
        tri = cx.triangles[bidx].copy()
        neg = cx.boundary_orientation < 0
        tri[neg, 1], tri[neg, 2] = tri[neg, 2].copy(), tri[neg, 1].copy()
        nrm = np.cross(X[tri[:, 1]] - X[tri[:, 0]], X[tri[:, 2]] - X[tri[:, 0]])
        vn = np.zeros((nv, 3))
        for k in range(3):
            np.add.at(vn, tri[:, k], nrm)
        ln = np.linalg.norm(vn, axis=1)
        onb = ln > 0
        vn[onb] /= ln[onb, None]
        if open_faces is not None and np.any(open_faces):
            vn[np.unique(tri[np.asarray(open_faces, bool)])] = 0.0
        P = np.broadcast_to(np.eye(3), (nv, 3, 3)) - vn[:, :, None] * vn[:, None, :]
        prow = np.repeat(3 * np.arange(nv), 9) + np.tile(np.repeat(np.arange(3), 3), nv)
        pcol = np.repeat(3 * np.arange(nv), 9) + np.tile(np.tile(np.arange(3), 3), nv)
        proj = sp.csr_matrix((P.ravel(), (prow, pcol)), shape=(3 * nv, 3 * nv))
        avg3 = sp.kron(avg, sp.eye(3), format="csr")
        self.matrix = (proj @ avg3 @ self.tet_matrix).tocsr()
        self.boundary_normals = vn
        self.tets = T
        self.tet_volumes = vol

    def vertex_velocities(self, U):
        """``(p, 3)`` vertex velocities of fluxes ``U`` ``(F,)``."""
        return (self.matrix @ U).reshape(-1, 3)

    def tet_velocities(self, U):
        """``(q, 3)`` Whitney (piecewise-constant) velocity per tet."""
        return (self.tet_matrix @ U).reshape(-1, 3)

    def evaluate(self, vertex_velocity, tet, lam):
        """Velocity ``(n, 3)`` at barycentric points: ``Σ_j λ_j u(v_j)``."""
        return np.einsum("nj,njd->nd", lam, vertex_velocity[self.tets[tet]])


class Velocity:
    """A velocity field ready for evaluation: P1 vertex values plus a constant per tet.

    ``u(p) = Σ_j λ_j vertex[T_sj] + offset[s]`` for ``p`` in tet ``s``, with ``offset``
    chosen so that ``u`` equals the tet's Whitney vector at its dual vertex
    (``offset_s = w_s − P1(c_s)``): at the dual vertices the field is the unique
    vector consistent with the tet's fluxes (ch. 9 §4.4), so on unmoved dual edges the
    trapezoid rule reproduces ``⋆2 U`` exactly for circumcentric duals
    (``½(w_a + w_b)·(c_b − c_a) = U_f |⋆f| / |f|``), and the P1 part adds the
    linear variation inside each tet (second-order reconstruction).
    """

    def __init__(self, vertex, offset, tet_vectors, tets):
        self.vertex, self.offset, self.tet_vectors, self.tets = vertex, offset, tet_vectors, tets
        self._has_offset = bool(np.any(offset))

    def at(self, tet, lam):
        """Velocity ``(n, 3)`` at barycentric points ``(tet (n,), lam (n, 4))``."""
        u = np.einsum("nj,njd->nd", lam, self.vertex[self.tets[tet]])
        if self._has_offset:
            u += self.offset[tet]
        return u

    def max_speed(self) -> float:
        """Largest speed of the field: at the vertices, plus the per-tet offsets when they are used."""
        return float(np.linalg.norm(self.vertex, axis=1).max() + np.linalg.norm(self.offset, axis=1).max())


# ----------------------------------------------------------------------------
# the solver
# ----------------------------------------------------------------------------


def _pcg(A, b, inv_diag, x0, rtol, maxiter: int = 2000):
    """Jacobi-preconditioned conjugate gradients for SPD ``A``; returns ``(x, iterations)``."""
    x = np.zeros_like(b) if x0 is None else x0.copy()
    bn = float(np.linalg.norm(b))
    if bn == 0.0:
        return np.zeros_like(b), 0
    r = b - A @ x
    tol = rtol * bn
    if np.linalg.norm(r) <= tol:
        return x, 0
    z = inv_diag * r
    p = z.copy()
    rz = float(r @ z)
    for it in range(1, maxiter + 1):
        Ap = A @ p
        alpha = rz / float(p @ Ap)
        x += alpha * p
        r -= alpha * Ap
        if np.linalg.norm(r) <= tol:
            return x, it
        z = inv_diag * r
        rz_new = float(r @ z)
        p *= rz_new / rz
        p += z
        rz = rz_new
    return x, maxiter


class VolumeFluid:
    """Inviscid / viscous incompressible fluid on a :class:`~solvers.fluid.tetmesh.TetMesh` (ch. 9 §4).

    Parameters
    ----------
    mesh : TetMesh (its mixed circumcentric/barycentric stars and dual points are used).
    viscosity : kinematic viscosity ν (m²/s), ``>= 0``.
    circulation : ``"consistent"`` (default) or ``"fig6"``, see :meth:`advect_vorticity`
        and the module docstring.
    fig6_blend : θ in [0, 1], the share of Fig. 6's own quadrature in ``"consistent"`` mode.
    exact_dual_vectors : see :class:`Velocity` / module docstring (default False).
    energy_limiter : bool (default True) — the advection step may not raise the kinetic
        energy of the vortical part ``d1Φ`` of the flow (:meth:`advect_vorticity`): θ is raised
        above ``fig6_blend`` just as far as needed (Fig. 6's own smoothing, so Kelvin still
        holds exactly), with a uniform rescale of the new ``Ω`` as a last resort.
    solver : ``"direct"`` (one sparse LU of ``L`` with a nested-dissection order),
        ``"cg"`` (Jacobi-preconditioned CG warm-started from the last ``Φ``, stops at
        ``‖LΦ − Ω‖ <= cg_rtol·‖Ω‖``; ``U = d1Φ`` is divergence-free whatever the
        tolerance) or ``"auto"`` (direct up to 150K edges, CG above; on the 32K-tet bunny
        one LU solve, 30M factor non-zeros, costs less than the ~125 Jacobi-CG iterations
        a warm-started solve still needs). ``"direct"`` steps use the tet-Laplacian
        projection (:meth:`_loop_fluxes`, factorised at set-up); the LU of ``L`` is built
        on its first use (:attr:`Phi`, :meth:`fluxes_from_vorticity`, viscous steps).

    Attributes
    ----------
    U : (F,) face fluxes (m³/s), zero on boundary faces.
    Omega : (E,) vorticity on dual faces (m²/s), meaningful on interior edges.
    harmonic_coefficients : (b1,) tunnel circulations' coefficients on ``H``.
    timings : dict of seconds spent in each part of the last :meth:`step`.
    """

    def __init__(self, mesh, *, viscosity: float = 0.0, solver: str = "auto", cg_rtol: float = 1e-6,
                 circulation: str = "consistent", exact_dual_vectors: bool = False, fig6_blend: float = 0.02,
                 energy_limiter: bool = True):
        if viscosity < 0 or not np.isfinite(viscosity):
            raise ValueError("viscosity must be a finite number >= 0 (m²/s)")
        if circulation not in ("consistent", "fig6"):
            raise ValueError("circulation must be 'consistent' or 'fig6'")
        self.circulation = circulation
        self.exact_dual_vectors = bool(exact_dual_vectors)
        if not 0.0 <= fig6_blend <= 1.0:
            raise ValueError("fig6_blend must be in [0, 1]")
        self.fig6_blend = float(fig6_blend)
        self.energy_limiter = bool(energy_limiter)
        self.advection_blend = self.fig6_blend  # θ used by the last advect_vorticity (≥ fig6_blend)
        self.advection_scale = 1.0  # fallback factor of the last advect_vorticity (1 unless θ = 1 was not enough)
        self._advected_flux = None
        if solver not in ("direct", "cg", "auto"):
            raise ValueError("solver must be 'direct', 'cg' or 'auto'")
        if solver == "auto":
            solver = "direct" if mesh.complex.n_edges <= 150000 else "cg"
        self.mesh = mesh
        self.viscosity = float(viscosity)
        self.solver = solver
        self.cg_rtol = float(cg_rtol)
        cx = mesh.complex
        self.cx = cx
        s = mesh.stars
        self.star0, self.star1, self.star2 = s.star(0), s.star(1), s.star(2)
        if min(self.star0.min(), self.star1.min(), self.star2.min()) <= 0:
            raise ValueError("the mesh has non-positive Hodge star entries after the fallback")
        # the mesh-only operators (matrices, locator, factorisation) are built once per mesh
        # and solver kind and shared by every VolumeFluid on it (re-bakes, parameter sweeps)
        cache = mesh.__dict__.setdefault("_fluid_operators", {})
        key = (solver,)
        if key in cache:
            self.__dict__.update(cache[key])
        else:
            before = set(self.__dict__)
            self._build_operators(cx)
            cache[key] = {k: v for k, v in self.__dict__.items() if k not in before}
        self.U = np.zeros(cx.n_triangles)
        self.Omega = np.zeros(cx.n_edges)
        self.Phi = np.zeros(len(self.interior_edges))
        self._vortical = np.zeros(cx.n_triangles)  # d1Φ, the vortical part of U
        self.harmonic_coefficients = np.zeros(self.H.shape[1])
        self.inflow = None
        self._viscous = {}
        self.timings = {}
        self.cg_iterations = 0
        self.time = 0.0
        self.mean_edge_length = float(cx.edge_lengths.mean())

    # ------------------------------------------------------------ operators
    def _build_operators(self, cx):
        mesh = self.mesh
        self.d0, self.d1, self.d2 = cx.d(0), cx.d(1), cx.d(2)
        self.C = (self.d1.T @ sp.diags(self.star2)).tocsr()  # curl: fluxes → vorticity (E, F)
        self.interior_edges = np.flatnonzero(~cx.is_boundary(1))
        self.interior_faces = np.flatnonzero(~cx.is_boundary(2))
        self.dual_points = mesh.dual_points
        # dual edges of interior faces: from tet a (face outward) to tet b
        b3 = cx.boundary(3).tocsr()[self.interior_faces].tocoo()
        order = np.lexsort((-b3.data, b3.row))
        r, c = b3.row[order], b3.col[order]
        self.face_a = c[0::2]
        self.face_b = c[1::2]
        assert np.array_equal(r[0::2], np.arange(len(self.interior_faces)))
        # d1ᵀ restricted: interior edges × interior faces (circulation of dual loops)
        self.loop_matrix = self.d1.T.tocsr()[self.interior_edges][:, self.interior_faces].tocsr()
        self.locator = TetLocator(cx.vertices, cx.tets)
        self.field = FluxVelocityField(cx)
        self._dual_lam = self.locator.barycentric(self.dual_points, np.arange(len(cx.tets)))
        self._rest_circulation = self._rest_circulation_matrix()
        self._force_circulation_box = [None]  # (F_int, 3q) forces → dual-edge circulations, built on first use
        self._build_laplacian()
        self._harmonic_setup()

    def _rest_circulation_matrix(self):
        """Sparse ``(F_int, 3p)``: P1 vertex velocities → ``½(v(c_a) + v(c_b))·(c_b − c_a)``."""
        a, b = self.face_a, self.face_b
        dvec = self.dual_points[b] - self.dual_points[a]
        n = len(a)
        T = self.cx.tets
        rows, cols, vals = [], [], []
        for side in (a, b):
            lam, verts = self._dual_lam[side], T[side]
            for d in range(3):
                rows.append(np.repeat(np.arange(n), 4))
                cols.append((3 * verts + d).ravel())
                vals.append((0.5 * lam * dvec[:, d:d + 1]).ravel())
        return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                             shape=(n, 3 * len(self.cx.vertices)))

    def _build_laplacian(self):
        cx = self.cx
        ei = self.interior_edges
        # gauge rows: one per interior vertex, plus one per obstacle surface (every boundary
        # component but the largest) summing its vertices — the potential may be any constant
        # there, so a single condition per void keeps L definite without over-constraining Φ
        nv = cx.n_vertices
        interior_v = np.flatnonzero(~cx.is_boundary(0))
        rows = [np.arange(len(interior_v))]
        cols = [interior_v]
        n_rows = len(interior_v)
        if len(cx.boundary_simplices(0)):
            bc, vmap, _ = cx.boundary_complex()
            lab = bc.vertex_components
            if lab.max() > 0:
                big = np.argmax(np.bincount(lab))
                for c in np.unique(lab[lab != big]):
                    vs = vmap[lab == c]
                    rows.append(np.full(len(vs), n_rows))
                    cols.append(vs)
                    n_rows += 1
        rows, cols = np.concatenate(rows), np.concatenate(cols)
        agg = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n_rows, nv))
        self.gauge_aggregation = agg
        d1i = self.d1[:, ei]
        D = (agg @ self.d0[ei].T).tocsr()  # (gauge rows, interior edges)
        w0 = agg @ self.star0
        s1 = sp.diags(self.star1[ei])
        A = d1i.T @ sp.diags(self.star2) @ d1i
        G = s1 @ D.T @ sp.diags(1.0 / w0) @ D @ s1
        self.L = (A + G).tocsr()
        self.curl_curl = A.tocsr()
        X = cx.vertices
        mid = 0.5 * (X[cx.edges[ei, 0]] + X[cx.edges[ei, 1]])
        coo = self.L.tocoo()
        self._order = nested_dissection_order((coo.row, coo.col), mid)
        self._inv_order = np.empty_like(self._order)
        self._inv_order[self._order] = np.arange(len(self._order))
        t = time.perf_counter()
        self._L_factor_box = [None]  # LU of L, built on the first solve that needs it (see _factor);
        # a list so that every VolumeFluid sharing the cached operators shares it
        if self.solver == "direct":
            self._build_projection()
        else:
            self._jacobi_diag = 1.0 / self.L.diagonal()
        self.factor_seconds = time.perf_counter() - t

    @property
    def _factor(self):
        """The one-time LU of ``L`` (nested-dissection order), built on first use (``solver="direct"``)."""
        box = self._L_factor_box
        if box[0] is None and self.solver == "direct":
            t = time.perf_counter()
            box[0] = SymmetricFactor(self.L[self._order][:, self._order])
            self.factor_seconds += time.perf_counter() - t
        return box[0]

    def _build_projection(self):
        """Factor of the tet Laplacian ``K = d2 ⋆2⁻¹ d2ᵀ`` (interior faces; tet 0 pinned) for
        :meth:`_loop_fluxes`: ``q`` unknowns with 5 non-zeros per row (bunny, 30K tets: 4M factor
        non-zeros, 0.4 s) instead of ``L``'s 32K edge unknowns (30M non-zeros). ``K``'s kernel is
        the constants on each connected component of the tet adjacency: the first tet of each
        component is pinned (``d2 w`` sums to zero over every component)."""
        from scipy.sparse.csgraph import connected_components

        fi = self.interior_faces
        d2i = self.d2[:, fi].tocsr()
        K = (d2i @ sp.diags(1.0 / self.star2[fi]) @ d2i.T).tocsr()
        _, comp = connected_components(K, directed=False)
        first = np.unique(comp, return_index=True)[1]
        keep = np.setdiff1d(np.arange(K.shape[0]), first)
        Kr = K[keep][:, keep].tocsr()
        coo = Kr.tocoo()
        order = nested_dissection_order((coo.row, coo.col), self.dual_points[keep])
        self._proj_d2 = d2i
        self._proj_keep = keep[order]  # unknown k of the factor is tet _proj_keep[k]
        self._proj_factor = SymmetricFactor(Kr[order][:, order])

    def _harmonic_setup(self):
        cx = self.cx
        b = cx.betti_numbers
        if b[1] > 0:
            self.H = harmonic_flux_basis(cx, stars=self.mesh.stars)
        else:
            self.H = np.zeros((cx.n_triangles, 0))

    def _solve_L(self, rhs, x0=None):
        if self.solver == "direct":
            return self._factor.solve(rhs[self._order])[self._inv_order]
        x, self.cg_iterations = _pcg(self.L, rhs, self._jacobi_diag, x0, self.cg_rtol)
        return x

    @property
    def Phi(self):
        """``(E_int,)`` vector potential with ``L Φ = Ω`` on interior edges (App. B eq. (8)).

        :meth:`step` finds ``U`` through :meth:`_loop_fluxes` without ``Φ``; it is then solved
        for on first access (one solve with ``L``, same result to round-off)."""
        if self._phi is None:
            self._phi = self._solve_L(np.asarray(self.Omega, dtype=float)[self.interior_edges], None)
        return self._phi

    @Phi.setter
    def Phi(self, value):
        self._phi = value

    def _loop_fluxes(self, g, project: bool = True):
        """Vortical fluxes ``V = d1 Φ`` ``(F,)`` of the vorticity ``Ω = d1ᵀ g`` (interior edges) of
        circulations ``g`` ``(F_int,)`` on the interior dual edges, with ``L Φ = Ω``.

        Every ``Ω`` the step solves for (advected loops, the limiter's defect, ``h C F``) is such a
        sum over dual loops, and then ``d1Φ`` is the ``⋆2``-orthogonal projection of ``w = ⋆2⁻¹g``
        onto ``range(d1)`` (proof: ``d1 Dᵀ = 0`` for the gauge rows ``D`` — interior vertices and
        obstacle sums — so ``DΩ = 0``, which forces the gauge term ``GΦ = 0``, hence
        ``d1ᵀ⋆2 d1Φ = d1ᵀ⋆2 w``). With ``solver="direct"`` it is computed from the complementary
        Hodge parts, ``V = w − ⋆2⁻¹d2ᵀφ − H Hᵀ⋆2w`` with the tet Laplacian ``d2⋆2⁻¹d2ᵀ φ = d2 w``:
        one solve with a factor 7× smaller than ``L``'s (bunny: 4M non-zeros, 0.013 s instead of
        0.07 s), equal to ``d1 L⁻¹Ω`` to 1e-14 relative (tested). ``project=False`` returns
        ``w − H Hᵀ⋆2w`` before the gradient part is removed (``solver="direct"`` only), so that
        :meth:`step` projects the force's part and refines the advected one in one solve.
        Other solvers: ``V = d1 L⁻¹ d1ᵀ g``.
        """
        fi = self.interior_faces
        if self.solver != "direct":
            V = self.d1[:, self.interior_edges] @ self._solve_L(self.loop_matrix @ g, self._phi)
            return V
        w = np.zeros(self.cx.n_triangles)
        w[fi] = g / self.star2[fi]
        if self.H.shape[1]:
            w -= self.H @ (self.H.T @ (self.star2 * w))
        return self._remove_divergence(w) if project else w

    def _remove_divergence(self, w):
        """``w − ⋆2⁻¹d2ᵀφ`` with ``d2⋆2⁻¹d2ᵀφ = d2 w`` (interior faces): the divergence-free part
        (``solver="direct"`` only). Applied to an already divergence-free ``V`` it removes the
        round-off divergence of the solve (one step of iterative refinement)."""
        fi = self.interior_faces
        d2, keep = self._proj_d2, self._proj_keep
        phi = np.zeros(d2.shape[0])
        phi[keep] = self._proj_factor.solve((d2 @ w[fi])[keep])
        out = w.copy()
        out[fi] -= (d2.T @ phi) / self.star2[fi]
        return out

    # ------------------------------------------------------------- state io
    def fluxes_from_vorticity(self, Omega):
        """``U = d1 Φ + H c`` with ``L Φ = Ω`` on interior edges (App. B); returns ``U`` ``(F,)``."""
        rhs = np.asarray(Omega, dtype=float)[self.interior_edges]
        self.Phi = self._solve_L(rhs, self._phi)
        U = self.d1[:, self.interior_edges] @ self.Phi
        self._vortical = U.copy()
        if self.H.shape[1]:
            U = U + self.H @ self.harmonic_coefficients
        if self.inflow is not None:
            U = U + self.inflow
        return U

    # ------------------------------------------------------ inflow / outflow
    def boundary_face_fluxes(self, func, quadrature: int = 3):
        """Fluxes ``(nb,)`` of a velocity function through the boundary faces (outward positive),
        in the order of ``cx.boundary_simplices(2)`` — a helper for :meth:`set_boundary_flux`."""
        U = self._face_fluxes(func, quadrature)
        bf = self.cx.boundary_simplices(2)
        return U[bf] * self.cx.boundary_orientation

    def set_boundary_flux(self, outward_flux):
        """Prescribe inflow/outflow: outward fluxes ``(nb,)`` (m³/s) on the boundary faces (ch. 9 §4.5).

        The fluxes must sum to zero (``ValueError`` otherwise). The harmonic field
        ``h`` carrying them is computed once: ``h = ⋆2⁻¹ d̃φ`` on interior faces with
        ``φ`` per tet solving ``d2 ⋆2⁻¹ d2ᵀ φ = −(d2 h_boundary)`` (a tet Laplacian),
        so ``d2 h = 0`` in every tet and ``C h = d1ᵀ d̃φ = 0`` on interior edges
        exactly: it adds no vorticity and is re-added to ``U`` after every
        Poisson solve (and so seen by the backtracking). ``None`` or all zeros
        removes it. Returns ``h`` ``(F,)``.
        """
        cx = self.cx
        bf = cx.boundary_simplices(2)
        if outward_flux is None:
            self.inflow = None
            self.field = FluxVelocityField(cx)
            self.U = self.fluxes_from_vorticity(self.Omega)
            return np.zeros(cx.n_triangles)
        b = np.asarray(outward_flux, dtype=float).reshape(-1)
        if b.shape != (len(bf),):
            raise ValueError(f"outward_flux must have one value per boundary face ({len(bf)})")
        net = float(b.sum())
        if abs(net) > 1e-9 * max(np.abs(b).sum(), 1e-300):
            raise ValueError(f"the boundary fluxes must sum to zero (incompressible fluid); net outflow {net:.3g} m³/s")
        h = np.zeros(cx.n_triangles)
        h[bf] = b * cx.boundary_orientation
        fi = self.interior_faces
        d2i = self.d2[:, fi]
        A = (d2i @ sp.diags(1.0 / self.star2[fi]) @ d2i.T).tocsr()
        rhs = -(self.d2 @ h)
        # one constant per component: pin tet 0 (the domain is connected)
        A = A.tolil()
        A[0, :] = 0.0
        A[0, 0] = 1.0
        rhs[0] = 0.0
        phi = spla.spsolve(A.tocsc(), rhs)
        h[fi] = (d2i.T @ phi) / self.star2[fi]
        self.inflow = h
        # vertices of inflow/outflow faces keep the normal velocity in the reconstruction
        self.field = FluxVelocityField(cx, open_faces=np.abs(b) > 1e-12 * np.abs(b).max())
        self.U = self.fluxes_from_vorticity(self.Omega)
        return h

    def set_fluxes(self, U):
        """Set the state from fluxes ``(F,)`` (projected: boundary fluxes zeroed, then ``Ω = C U``,
        tunnel coefficients ``c = Hᵀ⋆2U`` and ``U`` re-solved, so the state is divergence-free)."""
        U = np.array(U, dtype=float)
        U[self.cx.boundary_simplices(2)] = 0.0
        if self.H.shape[1]:
            self.harmonic_coefficients = self.H.T @ (self.star2 * U)
        self.Omega = self.C @ U
        self.U = self.fluxes_from_vorticity(self.Omega)

    def set_velocity_function(self, func, quadrature: int = 3):
        """Set the state from a velocity function ``func((n,3)) -> (n,3)``: face fluxes by a
        ``quadrature``-point (1 or 3) rule, then :meth:`set_fluxes`."""
        self.set_fluxes(self._face_fluxes(func, quadrature))

    def _face_fluxes(self, func, quadrature=3):
        X = self.cx.vertices
        tri = X[self.cx.triangles]
        n = 0.5 * np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # area-weighted normal
        if quadrature == 1:
            q = [(tri.mean(axis=1), 1.0)]
        else:
            q = [((4 * tri[:, k] + tri[:, (k + 1) % 3] + tri[:, (k + 2) % 3]) / 6.0, 1.0 / 3.0) for k in range(3)]
        return sum(w * np.einsum("fi,fi->f", func(p), n) for p, w in q)

    def vertex_velocities(self):
        """``(p, 3)`` reconstructed velocity at the vertices."""
        return self.field.vertex_velocities(self.U)

    def velocity_state(self, U=None) -> Velocity:
        """The continuous velocity of fluxes ``U`` (default: the current ones), see :class:`Velocity`."""
        U = self.U if U is None else U
        vv = self.field.vertex_velocities(U)
        tv = self.field.tet_velocities(U)
        if self.exact_dual_vectors:
            p1 = np.einsum("nj,njd->nd", self._dual_lam, vv[self.cx.tets])
            off = tv - p1
        else:
            off = np.zeros_like(tv)
        return Velocity(vv, off, tv, self.cx.tets)

    def velocity_at(self, points, start_tets=None):
        """Velocity ``(n, 3)`` at arbitrary points (located from ``start_tets`` or by search)."""
        pts = np.asarray(points, dtype=float)
        if start_tets is None:
            t, _, _ = self.locator._search(pts)
        else:
            t = start_tets
        tet, lam, _ = self.locator.locate(pts, t)
        return self.velocity_state().at(tet, lam)

    # ------------------------------------------------------------- kinematics
    def backtrack(self, points, tets, h, velocity=None, lam0=None):
        """Trace ``points`` ``(n,3)`` (in ``tets``) back over ``h`` seconds with the midpoint rule.

        Returns ``(positions (n,3), tet (n,), lam (n,4))`` of the departure points
        (clamped to the domain).
        """
        vel = self.velocity_state() if velocity is None else velocity
        loc = self.locator
        if lam0 is None:
            lam0 = loc.barycentric(points, tets)
        v1 = vel.at(tets, lam0)
        mid = points - 0.5 * h * v1
        tm, lm, ins = loc.locate(mid, tets)
        v2 = vel.at(tm, lm)
        back = points - h * v2
        tb, lb, ins = loc.locate(back, tm)
        out = ~ins  # points clamped to the wall: their position is the clamped one
        if out.any():
            back[out] = loc.point_positions(tb[out], lb[out])
        return back, tb, lb

    def dual_edge_circulations(self, positions, velocities):
        """Trapezoid circulation ``½(v_a + v_b)·(x_b − x_a)`` ``(F_int,)`` along every interior dual edge."""
        a, b = self.face_a, self.face_b
        return 0.5 * np.einsum("fi,fi->f", velocities[a] + velocities[b], positions[b] - positions[a])

    def advect_vorticity(self, h, velocity=None):
        """Fig. 6's first block: new ``Ω`` (interior edges) = circulation around backtracked dual loops.

        ``circulation="fig6"``: ``Ω = d1ᵀ g(ĉ)`` exactly as printed.
        ``circulation="consistent"`` (default): ``Ω = d1ᵀ [g(ĉ) + (1 − θ)(⋆2U − g(c))]`` — the
        same backtracked-loop circulation with (most of) the quadrature error of the
        *unmoved* loop removed, so that ``h → 0`` returns ``Ω ≈ C U`` (exactly for θ = 0;
        the trapezoid rule on the reconstructed field differs from ``⋆2U`` by
        O(h_mesh²), which Fig. 6 re-applies as numerical dissipation every step). Both
        are sums over dual loops, so Kelvin's theorem holds by construction either way.
        """
        vel = self.velocity_state() if velocity is None else velocity
        q = len(self.cx.tets)
        pos, tb, lb = self.backtrack(self.dual_points, np.arange(q), h, vel, self._dual_lam)
        # the loops' circulation is taken of the vortical part d1Φ alone when a harmonic part (tunnels, §4.6) or an
        # inflow field (§4.5) is present: those are curl free, so their exact circulation round every (contractible)
        # dual loop is zero, and only the backtracking needs them; their interpolant's would seed vorticity
        loop_U = self.U
        loop_vel = vel
        if self.inflow is not None or (self.H.shape[1] and self.harmonic_coefficients.any()):
            loop_U = self._vortical
            loop_vel = self.velocity_state(loop_U)
        g = self.dual_edge_circulations(pos, loop_vel.at(tb, lb))
        defect = None
        theta = 1.0
        if self.circulation == "consistent":
            if self.exact_dual_vectors:
                g0 = self.dual_edge_circulations(self.dual_points, loop_vel.tet_vectors)
            else:  # precomputed: vertex velocities → trapezoid circulations of the unmoved dual edges
                g0 = self._rest_circulation @ loop_vel.vertex.ravel()
            defect = (self.star2 * loop_U)[self.interior_faces] - g0
            theta = self.fig6_blend
            g = g + (1.0 - theta) * defect
        self.advection_blend, self.advection_scale = theta, 1.0
        if self.energy_limiter:
            g = self._limit_energy(g, defect, theta)
        self._advected_circulation = g
        Om = np.zeros(self.cx.n_edges)
        Om[self.interior_edges] = self.loop_matrix @ g
        return Om

    def _limit_energy(self, g, defect, theta0):
        """Energy limiter of the advection step (measured need: see the module docstring).

        ``g`` ``(F_int,)`` are the dual-edge circulations of the advected loops with blend ``θ0``
        (``Ω = d1ᵀ g``); ``defect`` ``= ⋆2U − g(c)`` (``None`` in ``"fig6"`` mode), so the
        circulations with blend ``θ`` are ``g − (θ − θ0)·defect`` and their vortical fluxes
        ``V(θ) = V0 − (θ − θ0)·VΔ`` (``L`` is linear; :meth:`_loop_fluxes`). With
        ``E(θ) = ½‖V(θ)‖²_⋆2`` and ``E_before = ½‖d1Φ‖²_⋆2`` of the current state, the smallest
        ``θ ∈ [θ0, 1]`` with ``E(θ) <= E_before`` is taken (a root of the quadratic); if even
        ``θ = 1`` (Fig. 6) gains energy, the circulations are scaled by ``sqrt(E_before / E(1))``.
        The harmonic / inflow parts are ``⋆2``-orthogonal to ``d1Φ`` and not touched. Returns
        the limited ``g``; sets ``advection_blend``, ``advection_scale`` and ``_advected_flux``
        (``V`` of the returned ``g``, which :meth:`step` reuses).
        """
        s2 = self.star2
        v_before = self._vortical
        e_before = 0.5 * float(v_before @ (s2 * v_before))
        v0 = self._loop_fluxes(g)
        e0 = 0.5 * float(v0 @ (s2 * v0))
        if e0 <= e_before * (1.0 + 1e-12):
            self._advected_flux = v0
            return g
        theta = theta0
        if defect is not None and theta0 < 1.0:
            vd = self._loop_fluxes(defect)
            # E(θ0 + t) = e0 − b t + ½ c t², t = θ − θ0 ∈ [0, 1 − θ0]
            b = float(v0 @ (s2 * vd))
            c = float(vd @ (s2 * vd))
            t_max = 1.0 - theta0
            disc = b * b - 2.0 * c * (e0 - e_before)
            if c > 0 and disc >= 0:
                t = (b - np.sqrt(disc)) / c
                t = min(max(t, 0.0), t_max)
            else:
                t = t_max
            g = g - t * defect
            theta = theta0 + t
            v0 = v0 - t * vd  # V is linear in g
            e0 = 0.5 * float(v0 @ (s2 * v0))
        scale = 1.0
        if e0 > e_before * (1.0 + 1e-9) and e0 > 0:
            scale = float(np.sqrt(e_before / e0))
            g, v0 = scale * g, scale * v0
        self.advection_blend, self.advection_scale = float(theta), scale
        self._advected_flux = v0
        return g

    # ---------------------------------------------------------------- forces
    @property
    def _force_circulation(self):
        return self._force_circulation_box[0]

    def force_fluxes(self, dual_forces):
        """Face fluxes ``F`` ``(F,)`` of a body force given per dual vertex ``(q, 3)`` (m/s²).

        ``⋆2 F`` on an interior face is the trapezoid circulation of the force
        along its dual edge, so ``C F = d1ᵀ⋆2F`` is the force's circulation
        around each dual loop; a constant or gradient force gives ``C F = 0``
        on interior edges to round-off. Boundary faces get 0 (no transfer).
        """
        f = np.asarray(dual_forces, dtype=float).reshape(-1, 3)
        if self._force_circulation is None:  # the trapezoid rule along the fixed dual edges as a matrix
            a, b = self.face_a, self.face_b
            dvec = 0.5 * (self.dual_points[b] - self.dual_points[a])
            n = len(a)
            rows = np.repeat(np.arange(n), 6)
            cols = np.concatenate([3 * a[:, None] + np.arange(3), 3 * b[:, None] + np.arange(3)], axis=1).ravel()
            self._force_circulation_box[0] = sp.csr_matrix((np.concatenate([dvec, dvec], axis=1).ravel(), (rows, cols)),
                                                           shape=(n, 3 * len(self.dual_points)))
        g = self._force_circulation @ f.ravel()
        F = np.zeros(self.cx.n_triangles)
        F[self.interior_faces] = g / self.star2[self.interior_faces]
        return F

    # -------------------------------------------------------------- viscosity
    def diffuse(self, Omega, h):
        """Implicit viscous step ``(⋆1 + νhL)⋆1⁻¹Ω' = Ω`` on interior edges (diffusing sign); returns ``Ω'``."""
        if self.viscosity == 0.0:
            return Omega
        key = float(h)
        if key not in self._viscous:
            ei = self.interior_edges
            A = sp.diags(self.star1[ei]) + self.viscosity * h * self.L
            Ap = A[self._order][:, self._order].tocsr()
            self._viscous = {key: SymmetricFactor(Ap)}
        fac = self._viscous[key]
        ei = self.interior_edges
        psi = fac.solve(Omega[ei][self._order])[self._inv_order]
        out = Omega.copy()
        out[ei] = self.star1[ei] * psi
        return out

    # ------------------------------------------------------------------ step
    def step(self, h, dual_forces=None, velocity=None):
        """Advance by ``h`` seconds (Fig. 6); ``dual_forces`` ``(q, 3)`` body force per dual vertex (m/s²).

        Inviscid: ``U = V(advected loops) + h V(⋆2F) + H c (+ inflow)`` with ``V`` =
        :meth:`_loop_fluxes` (``= d1Φ``, ``LΦ = Ω``; ``Φ`` itself is solved for only on demand).
        Viscous: ``U`` from ``L Φ = Ω`` of the diffused ``Ω``.
        """
        t0 = time.perf_counter()
        vel = self.velocity_state() if velocity is None else velocity
        self._advected_flux = None
        Om = self.advect_vorticity(h, vel)
        v_adv, self._advected_flux = self._advected_flux, None
        t1 = time.perf_counter()
        force_circ = None
        if dual_forces is not None:
            F = self.force_fluxes(dual_forces)
            force_circ = h * (self.star2 * F)[self.interior_faces]  # h C F = d1ᵀ(h ⋆2F) on interior edges
            Om += h * (self.C @ F)
            if self.H.shape[1]:
                self.harmonic_coefficients = self.harmonic_coefficients + h * (self.H.T @ (self.star2 * F))
        t2 = time.perf_counter()
        Om = self.diffuse(Om, h)
        t3 = time.perf_counter()
        self.Omega = Om
        if self.viscosity == 0.0 and (v_adv is not None or self.solver == "direct"):
            # Φ is linear in Ω: the advected part (from the limiter when it ran) plus the force's part
            direct = self.solver == "direct"
            if v_adv is None:
                g = self._advected_circulation
                V = self._loop_fluxes(g if force_circ is None else g + force_circ)
            elif force_circ is None:
                V = v_adv
            else:
                V = v_adv + self._loop_fluxes(force_circ, project=not direct)
            if direct:
                # projects the force's part and refines the rest (one step of iterative refinement:
                # measured ~1e-15 of the largest flux, like d2 d1 Φ); a second pass when the force's
                # part leaves more than 1e-14 (measured 3e-14 on the bunny)
                for _ in range(2):
                    V = self._remove_divergence(V)
                    if np.abs(self.d2 @ V).max() <= 1e-14 * np.abs(V).max():
                        break
            self._vortical = V
            self._phi = None  # solved for on demand (Phi)
            U = V.copy()
            if self.H.shape[1]:
                U = U + self.H @ self.harmonic_coefficients
            if self.inflow is not None:
                U = U + self.inflow
            self.U = U
        else:
            self.U = self.fluxes_from_vorticity(Om)
        t4 = time.perf_counter()
        self.time += h
        self.timings = {"advect_vorticity": t1 - t0, "forces": t2 - t1, "viscosity": t3 - t2, "poisson": t4 - t3}
        return self.U

    # ------------------------------------------------------------ diagnostics
    def divergence(self, U=None):
        """Net outward flux per tet ``d2 U`` ``(q,)``."""
        return self.d2 @ (self.U if U is None else U)

    def cfl(self, h, velocity=None):
        """``max |u| h / (mean edge length)``, ``|u|`` over vertices and dual vertices."""
        vel = self.velocity_state() if velocity is None else velocity
        return float(vel.max_speed() * h / self.mean_edge_length)

    def kinetic_energy(self):
        """``½ Σ ⋆2 U²`` (the discrete ``½∫|u|²``, m⁵/s² per unit density)."""
        return 0.5 * float(np.sum(self.star2 * self.U**2))
