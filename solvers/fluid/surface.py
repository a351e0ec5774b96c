"""Circulation-preserving fluid on triangle meshes: planar domains, flat tori, curved surfaces (course notes ch. 9 §4–5, App. B).

The 2D version of ch. 9's integrator (Fig. 6), on the DEC library
:mod:`solvers.dec`:

* state: the stream function ``ψ`` on vertices (primal 0-form); fluxes
  through primal edges ``U = d0 ψ`` (primal 1-form, positive to the right of
  the sorted edge direction, the convention of
  :func:`solvers.dec.whitney.triangle_vectors_from_fluxes`); the velocity is
  ``u = ∇ψ × n`` (``n`` the unit normal of the face winding), so
  ``d1 U = d1 d0 ψ = 0`` — every triangle is exactly divergence free;
* vorticity ``Ω`` on vertices: a dual 2-form, the *integral* of the scalar
  vorticity ``ω = n · curl u`` over the vertex's circumcentric dual cell
  (units m²/s). ``Ω = d0ᵀ ⋆1 U = L ψ`` with the positive semidefinite cotan
  Laplacian ``L = d0ᵀ ⋆1 d0`` (App. B's operator in 2D; ``ω = −Δψ``);
  :attr:`SurfaceFluid.vorticity_density` is ``Ω / ⋆0`` (1/s);
* one step of length ``h`` (Fig. 6):

  1. per-vertex velocities and gradients from the fluxes (least-squares
     linear fit over the vertex's star, :func:`.advection.vertex_velocity_matrix`),
     interpolated inside the containing triangle as
     ``Σ λ_i (u_i + ½ ∇u_i (x − x_i))`` (``interpolation="gradient"``,
     default) or linearly (``"linear"``) — both second order (measured in
     the tests; the piecewise-constant Whitney field is first order); the
     gradient form drifts a steady vortex ~80× less per step than the linear
     one (its Hessian errors cancel instead of biasing the loop integrals);
  2. every dual vertex (triangle circumcentre; on free-slip walls also the
     boundary edge midpoints and boundary vertices, which slide along the
     wall: they are projected back onto the boundary polyline) is
     backtracked with RK4 in sub-steps through the frozen field;
  3. the new ``Ω`` of each dual cell is the circulation around its
     backtracked dual loop, ``Σ ½(v_i + v_j)·(ĉ_j − ĉ_i)`` over its dual edges
     (Kelvin's theorem by construction: the loops of neighbouring cells share
     their edges, so the vorticity of any union of cells is the circulation
     around the union's backtracked boundary; on a closed surface the total
     is zero to round-off). With ``update="corrected"`` (default) the
     quadrature/interpolation defect of the *unmoved* loop is subtracted,
     ``Ω' = Ω + Γ_h(ĉ-loop) − Γ_h(c-loop)``, so that a zero displacement
     reproduces ``Ω`` exactly (no numerical diffusion from re-sampling a
     steady flow); ``update="fig6"`` is the plain formula of Fig. 6;
  4. forces: ``Ω += h ·`` (circulation of the force around each dual loop),
     :meth:`SurfaceFluid.add_force` / :meth:`SurfaceFluid.add_potential_force`;
  5. viscosity, implicit: ``(⋆0 + ν h L) w' = Ω``, ``Ω' = ⋆0 w'``. With the
     PSD ``L`` this *diffuses* (``⋆0 (w' − w)/h = −ν L w' ≈ ν ⋆0 Δw``); the
     minus sign printed in ch. 9 §4.3 / Fig. 6 would be anti-diffusive with a
     PSD ``L`` (``tests/solvers/test_fluid_surface.py`` checks the sign). The
     natural (Neumann) condition of ``L`` conserves the total circulation;
  6. ``ψ`` from the Poisson equation ``L ψ = Ω`` (factorised once with
     ``splu``): free-slip walls keep ``ψ = 0`` on the boundary (no flux through
     it) on the largest boundary loop and ``ψ = c_k`` on every other loop
     (a hole), with ``c_k`` from the hole's wall circulation, a constant of
     the inviscid motion (Kelvin; ch. 9 §4.6's harmonic part:
     :attr:`SurfaceFluid.hole_circulations`, default 0); closed surfaces
     pin one vertex (the constant null space; ``Σ Ω = 0`` there). Closed
     surfaces of genus g ≥ 1 (flat tori, embedded tori) also carry the 2g
     harmonic fields ``H`` (:func:`solvers.dec.harmonic_basis`: ``d1 H = 0``,
     ``d0ᵀ⋆1 H = 0``, ``⋆1``-orthonormal; §4.6): ``U = d0 ψ + H c`` with the
     coefficients :attr:`SurfaceFluid.harmonic_coefficients` constant in
     free motion (Kelvin on the non-contractible loops; ``ΔH = 0``, so
     viscosity leaves them too) and changed only by the harmonic part of a
     force, ``c += h Hᵀ⋆1 F``. A uniform stream on a flat torus is such a
     field (:meth:`SurfaceFluid.harmonic_coefficients_of`). The harmonic part is curl free, so
     like the inflow field of §4.5 it is left out of the loops' circulation
     and only carries the backtracking.

Boundaries (ch. 9 §4.5, inviscid slip): boundary vertices store the
vorticity of their truncated (half) dual cell, whose loop runs along the wall
(edge midpoint → vertex → edge midpoint); those wall pieces are backtracked
with the wall points, so the wall circulation — the total circulation
``Σ Ω`` — is carried by the same loop update (the §4.5 bookkeeping).

Inflow / outflow (ch. 9 §4.5, Fig. 7): :meth:`SurfaceFluid.set_boundary_flux`
precomputes the harmonic stream function ``ψ_h`` carrying prescribed normal
fluxes through boundary edges (cumulative flux along each boundary loop,
``Lψ_h = 0`` inside, zero circulation around holes); the solver runs with zero
boundary fluxes and re-adds ``ψ_h`` after every Poisson solve. Points of open
edges are not held on the wall: outlet cells take the circulation of the fluid
arriving from upstream (vorticity leaves with it), inlet cells are reset to zero
vorticity (fresh irrotational fluid). Viscous flow past obstacles uses
``boundary='NO_SLIP_HOLES'``: the obstacle's cells get the vortex sheet that
cancels the slip each step and the viscous solve diffuses it into the flow —
the source of the von Kármán street (``sample_scenes/smoke_karman.py``).
:func:`channel_mesh` builds the channel; :func:`strouhal_number` measures the
shedding frequency from a probe signal.

Flat tori: :meth:`solvers.dec.SimplicialComplex.from_periodic` (intrinsic edge
lengths); points are backtracked in unwrapped coordinates and wrapped for
point location. Curved surfaces (Fig. 11): backtracking moves in 3D along
the tangent velocity and every sub-step is projected back to the closest
point on the mesh.

Dye (per-vertex colours) is advected semi-Lagrangianly with the same field
(:meth:`SurfaceFluid.advect`); :class:`SurfaceFlowSimulation` bundles the
frame loop (``step()``, ``iter_frames(n)``) for Blender output.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.spatial import Delaunay

from ..dec import SimplicialComplex, circumcenters, cotan_laplacian, simplex_corners
from .advection import (
    SimplexLocator,
    backtrace,
    interpolate_vertex_field,
    ring_pairs,
    tangent_bases,
    triangle_flux_normals,
    vertex_velocity_matrix,
)

__all__ = ["SurfaceFluid", "SurfaceFlowSimulation", "annulus_mesh", "channel_mesh", "disc_mesh", "planar_delaunay",
           "strouhal_number"]


# ----------------------------------------------------------------------------
# meshes for tests and benchmarks
# ----------------------------------------------------------------------------


def planar_delaunay(points: np.ndarray):
    """Delaunay triangulation of 2D points, faces counter-clockwise: ``(vertices (n, 3), faces (m, 3))``."""
    p = np.asarray(points, dtype=float)[:, :2]
    tri = Delaunay(p).simplices.astype(np.int64)
    a, b, c = p[tri[:, 0]], p[tri[:, 1]], p[tri[:, 2]]
    cross = (b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0]
    tri[cross < 0] = tri[cross < 0][:, [0, 2, 1]]
    return np.c_[p, np.zeros(len(p))], tri


def annulus_mesh(outer_radius: float = 2.0, inner_radius: float = 0.5, spacing: float = 0.05):
    """Well-centred Delaunay mesh of an annulus (a disc with a round hole at its centre).

    Hexagonal lattice points between the circles (kept ``0.55 spacing`` away
    from them) plus both boundary rings; triangles inside the hole are
    removed. Returns ``(vertices (n, 3), faces (m, 3))`` counter-clockwise.
    """
    h = float(spacing)
    R, r = float(outer_radius), float(inner_radius)
    n = int(np.ceil(R / h)) + 2
    i, j = np.meshgrid(np.arange(-n, n + 1), np.arange(-n, n + 1), indexing="ij")
    p = np.stack([((i + 0.5 * (j % 2)) * h).ravel(), (j * h * np.sqrt(3.0) / 2.0).ravel()], axis=1)
    rad = np.linalg.norm(p, axis=1)
    p = p[(rad < R - 0.55 * h) & (rad > r + 0.55 * h)]
    rings = []
    for rr in (R, r):
        m = int(np.ceil(2 * np.pi * rr / h))
        th = np.arange(m) * 2 * np.pi / m
        rings.append(rr * np.stack([np.cos(th), np.sin(th)], axis=1))
    v, f = planar_delaunay(np.vstack([p] + rings))
    cen = v[f].mean(axis=1)
    f = f[np.linalg.norm(cen[:, :2], axis=1) > r]
    used = np.unique(f)
    remap = np.full(len(v), -1)
    remap[used] = np.arange(len(used))
    return v[used], remap[f]


def disc_mesh(radius: float = 2.0, spacing: float = 0.05, center=(0.0, 0.0), jitter: float = 0.0, seed: int = 0):
    """Well-centred Delaunay mesh of a disc: hexagonal lattice (a vertex at the centre) plus a boundary ring.

    Lattice points closer than ``0.55 spacing`` to the circle are dropped,
    the ring has ``ceil(2π r / spacing)`` points; optional jitter (fraction of
    the spacing) perturbs interior points. Returns ``(vertices (n, 3), faces (m, 3))``
    counter-clockwise. Check ``⋆1 > 0`` with ``SimplicialComplex.hodge()``.
    """
    h = float(spacing)
    r = float(radius)
    n = int(np.ceil(r / h)) + 2
    i, j = np.meshgrid(np.arange(-n, n + 1), np.arange(-n, n + 1), indexing="ij")
    x = (i + 0.5 * (j % 2)) * h
    y = j * h * np.sqrt(3.0) / 2.0
    p = np.stack([x.ravel(), y.ravel()], axis=1)
    p = p[np.linalg.norm(p, axis=1) < r - 0.55 * h]
    if jitter:
        rng = np.random.default_rng(seed)
        move = rng.uniform(-jitter * h, jitter * h, p.shape)
        move[np.linalg.norm(p, axis=1) < 1e-12] = 0.0
        p = p + move
        p = p[np.linalg.norm(p, axis=1) < r - 0.55 * h]
    m = int(np.ceil(2 * np.pi * r / h))
    th = np.arange(m) * 2 * np.pi / m
    ring = r * np.stack([np.cos(th), np.sin(th)], axis=1)
    v, f = planar_delaunay(np.vstack([p, ring]))
    v[:, :2] += np.asarray(center, dtype=float)
    return v, f


def channel_mesh(length: float = 2.0, width: float = 0.5, spacing: float = 0.02, obstacle_center=None,
                 obstacle_radius: float = 0.0):
    """Delaunay mesh of the channel ``[0, length] × [−width/2, width/2]``, optionally with a round hole (a disk obstacle).

    Hexagonal lattice rows (the row spacing stretched so that the walls
    ``y = ±width/2`` are lattice rows: equilateral-like triangles along them),
    both ends closed by points on ``x = 0`` and ``x = length``; with an
    obstacle, lattice points closer than ``0.55 spacing`` to its circle are
    dropped and a ring of ``ceil(2π r / spacing)`` points is added, triangles
    inside it removed. Returns ``(vertices (n, 3), faces (m, 3))``
    counter-clockwise. Inlet: the vertices with ``x = 0``; outlet: ``x = length``.
    """
    h = float(spacing)
    L, W = float(length), float(width)
    if not (h > 0 and L > 2 * h and W > 2 * h):
        raise ValueError("the channel must be longer and wider than two spacings")
    rows = max(2, int(round(W / (h * np.sqrt(3.0) / 2.0))))
    dy = W / rows
    pts = []
    nx = max(2, int(round(L / h)))
    hx = L / nx
    for j in range(rows + 1):
        y = -0.5 * W + j * dy
        if j % 2 == 0:
            x = np.arange(nx + 1) * hx
        else:
            x = np.r_[0.0, (np.arange(nx) + 0.5) * hx, L]
        pts.append(np.stack([x, np.full(len(x), y)], axis=1))
    p = np.vstack(pts)
    if obstacle_center is not None and obstacle_radius > 0:
        c = np.asarray(obstacle_center, dtype=float)[:2]
        r = float(obstacle_radius)
        if np.any(np.abs(c - [0.5 * L, 0.0]) + r >= [0.5 * L - h, 0.5 * W - h]):
            raise ValueError("the obstacle must lie inside the channel, at least one spacing from its walls")
        p = p[np.linalg.norm(p - c, axis=1) > r + 0.55 * h]
        m = int(np.ceil(2 * np.pi * r / h))
        th = np.arange(m) * 2 * np.pi / m
        p = np.vstack([p, c + r * np.stack([np.cos(th), np.sin(th)], axis=1)])
    v, f = planar_delaunay(p)
    if obstacle_center is not None and obstacle_radius > 0:
        cen = v[f].mean(axis=1)[:, :2]
        f = f[np.linalg.norm(cen - c, axis=1) > r]
        used = np.unique(f)
        remap = np.full(len(v), -1)
        remap[used] = np.arange(len(used))
        v, f = v[used], remap[f]
    return v, f


def strouhal_number(signal, dt: float, diameter: float, speed: float) -> dict:
    """Shedding frequency of a probe signal ``(n,)`` sampled every ``dt`` s: ``St = f D / U``.

    The mean is removed and the dominant frequency is the peak of the
    periodogram (Hann window, zero-padded ×8), refined by a parabola through
    the peak's neighbours. Returns ``{"frequency": f (Hz), "strouhal": St,
    "amplitude": rms of the signal}``; ``St`` is 0 when the signal is flat.
    """
    x = np.asarray(signal, dtype=float).reshape(-1)
    x = x - x.mean()
    rms = float(np.sqrt(np.mean(x**2))) if len(x) else 0.0
    if len(x) < 8 or rms == 0.0:
        return {"frequency": 0.0, "strouhal": 0.0, "amplitude": rms}
    n = 8 * len(x)
    spec = np.abs(np.fft.rfft(x * np.hanning(len(x)), n=n)) ** 2
    freq = np.fft.rfftfreq(n, d=float(dt))
    k = int(np.argmax(spec[1:])) + 1
    if 1 <= k < len(spec) - 1:
        a, b, c = np.log(spec[k - 1:k + 2] + 1e-300)
        shift = 0.5 * (a - c) / (a - 2 * b + c) if (a - 2 * b + c) != 0 else 0.0
    else:
        shift = 0.0
    f = float((k + shift) * (freq[1] - freq[0]))
    return {"frequency": f, "strouhal": f * float(diameter) / float(speed), "amplitude": rms}


# ----------------------------------------------------------------------------
# the solver
# ----------------------------------------------------------------------------


class SurfaceFluid:
    """Inviscid / viscous incompressible flow on a triangle mesh by backtracked dual loops (ch. 9 §4–5).

    Parameters
    ----------
    vertices : (n, 3) float (or (n, 2)) positions; for a periodic torus the
        positions inside the box.
    faces : (m, 3) int, consistently wound (normal = right-hand rule).
    viscosity : kinematic viscosity ν (m²/s), ≥ 0.
    periodic : ``None`` or ``(offsets (m, 3, 2), period (2,))`` — a flat torus
        built with :meth:`SimplicialComplex.from_periodic` (intrinsic lengths).
    boundary : ``'FREE_SLIP'`` (default: every wall slips), ``'NO_SLIP'``
        (every wall sticks) or ``'NO_SLIP_HOLES'`` (obstacles stick, the outer
        wall slips; the set-up of Fig. 7). No-slip acts in viscous flow only
        (§4.5: zero wall velocity, so a wall cell's circulation is that of its
        interior dual edges — :meth:`_no_slip_vorticity`); ignored on closed
        surfaces.
    update : ``'corrected'`` (default) or ``'fig6'`` (module docstring, step 3).
    interpolation : ``'gradient'`` (default) or ``'linear'`` (step 1).
    rk_order : 2, 3 or 4 (default) — backtracking integrator (RK4: a rotating core needs it).
    max_rotation : sub-steps are chosen so that ``h_sub · max|∇u| ≤ max_rotation``
        and ``h_sub · max|u| ≤ 3 × mean edge length``.
    time_order : 1 (default, Fig. 6 as printed): points are backtracked (and dye
        advected) through the field frozen at the step's start — first order in
        time for a moving flow (a vortex carried by a stream lags and turns by
        O(h): 7.5 % of its displacement at h = 0.2 s on a 48² torus); 2: through
        the field extrapolated to the middle of the step,
        ``u(t + h/2) ≈ u + (h/2)(u − u_prev)/h_prev`` (0.85 % there). Measured
        trade-off: flow past a disk at Re 200 with 8 edges per diameter sheds a
        street with 1 and settles to a steady wake with 2 (both shed at 16 edges
        per diameter: the first-order error destabilises the under-resolved wall
        layer). Setting the state (``set_vorticity``, …) forgets the previous field.

    Attributes
    ----------
    n_nonpositive_star1 : edges with ``⋆1 ≤ 0`` (obtuse pairs; the cotan
        Laplacian stays positive semidefinite, the mesh is just not well
        centred there); ``n_star0_fallback``: vertices whose signed
        circumcentric dual area was ≤ 0 and that use the barycentric one.
    complex : the :class:`SimplicialComplex`; ``mode``: ``'planar'``,
        ``'periodic'`` or ``'surface'`` (embedded in 3D, curved or not).
    vorticity : ``(V,)`` integrated vorticity of each dual cell (m²/s).
    stream_function : ``(V,)`` ψ (m²/s); ``fluxes`` ``(E,)`` ``= d0 ψ``.
    time : simulated time (s).
    """

    def __init__(self, vertices, faces, *, viscosity: float = 0.0, periodic=None, boundary: str = "FREE_SLIP",
                 update: str = "corrected", rk_order: int = 4, max_rotation: float = 0.25, time_order: int = 1,
                 interpolation: str = "gradient"):
        if boundary not in ("FREE_SLIP", "NO_SLIP", "NO_SLIP_HOLES"):
            raise ValueError("boundary must be 'FREE_SLIP', 'NO_SLIP' or 'NO_SLIP_HOLES'")
        self.boundary = boundary
        if update not in ("corrected", "fig6"):
            raise ValueError("update must be 'corrected' or 'fig6'")
        if not np.isfinite(viscosity) or viscosity < 0:
            raise ValueError("viscosity must be a finite number >= 0")
        vertices = np.asarray(vertices, dtype=float)
        faces = np.asarray(faces, dtype=np.int64)
        if vertices.ndim != 2 or vertices.shape[1] not in (2, 3) or not np.all(np.isfinite(vertices)):
            raise ValueError("vertices must be a finite (n, 2) or (n, 3) array")
        if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
            raise ValueError("faces must be a non-empty (m, 3) triangle array")
        if vertices.shape[1] == 2:
            vertices = np.c_[vertices, np.zeros(len(vertices))]
        self.viscosity = float(viscosity)
        if interpolation not in ("gradient", "linear"):
            raise ValueError("interpolation must be 'gradient' or 'linear'")
        self.interpolation = interpolation
        if time_order not in (1, 2):
            raise ValueError("time_order must be 1 or 2")
        self.time_order = int(time_order)
        self._history = None  # (dt, vertex velocities, gradients) of the previous step's start (time_order 2)
        self.update = update
        self.rk_order = int(rk_order)
        self.max_rotation = float(max_rotation)
        if periodic is not None:
            offsets, period = periodic
            cx = SimplicialComplex.from_periodic(vertices[:, :2], faces, offsets, period)
            self.mode = "periodic"
            self.period = np.asarray(period, dtype=float)
        else:
            cx = SimplicialComplex.from_faces(faces, vertices)
            span = np.ptp(vertices, axis=0)
            self.mode = "planar" if span[2] <= 1e-12 * max(span.max(), 1e-300) else "surface"
            self.period = None
        self.complex = cx
        if cx.isolated_vertex_count:
            raise ValueError(f"{cx.isolated_vertex_count} loose vertices (not in any face)")
        self.positions = vertices.copy()
        stars = cx.hodge()
        self.star0 = stars.star(0)
        self.star1 = stars.star(1)
        self.n_nonpositive_star1 = int(np.sum(self.star1 <= 0))
        bad0 = self.star0 <= 0
        self.n_star0_fallback = int(bad0.sum())
        if self.n_star0_fallback:  # obtuse fans: barycentric dual areas there (always positive)
            self.star0 = np.where(bad0, cx.hodge("barycentric").star(0), self.star0)
        if not np.all(self.star0 > 0):
            raise ValueError("zero-area faces: some vertices have no dual area")
        self.laplacian = cotan_laplacian(cx, stars)
        self.d0 = cx.d(0).astype(float)
        nv, ne, nf = cx.counts
        self._build_geometry()
        self._build_dual_loops()
        self._build_poisson()
        self.vorticity = np.zeros(nv)
        self.stream_function = np.zeros(nv)
        self.fluxes = np.zeros(ne)
        self._vertex_velocity = np.zeros((nv, 3))
        self._vertex_gradient = np.zeros((nv, 3, 3)) if interpolation == "gradient" else None
        self._loop_velocity, self._loop_gradient = self._vertex_velocity, self._vertex_gradient
        self.harmonic_fields = np.zeros((ne, 0))
        self._harmonic_coefficients = np.zeros(0)
        if self.closed and cx.euler_characteristic < 2:  # a torus or higher genus (§4.6)
            from ..dec import harmonic_basis

            try:
                self.harmonic_fields = harmonic_basis(cx, stars)
            except np.linalg.LinAlgError:  # ⋆1 not positive enough for a ⋆1-orthonormal basis: flow without them
                self.harmonic_fields = np.zeros((ne, 0))
            self._harmonic_coefficients = np.zeros(self.harmonic_fields.shape[1])
        self.time = 0.0
        self._visc_cache = {}
        # inflow / outflow (§4.5): none until set_boundary_flux
        self.inflow_stream_function = np.zeros(nv)
        self.boundary_flux = np.zeros(len(self.boundary_edges))
        self.open_edges = np.zeros(len(self.boundary_edges), dtype=bool)
        self.inflow_vertices = np.zeros(0, dtype=np.int64)
        self.outflow_vertices = np.zeros(0, dtype=np.int64)
        self._free_wall_points = np.zeros(self.n_wall_points, dtype=bool)
        self._set_no_slip()

    # ------------------------------------------------------------ setup
    def _build_geometry(self):
        cx = self.complex
        nv, ne, nf = cx.counts
        self.corners = simplex_corners(cx)  # (F, 3, 3) sorted corners (unwrapped on tori)
        self.sorted_faces = cx.simplices(2)
        fid = cx.face_index(2)
        normals = triangle_flux_normals(self.corners, cx.orientation)
        if self.mode == "surface":
            fn = np.cross(self.corners[:, 1] - self.corners[:, 0], self.corners[:, 2] - self.corners[:, 0])
            fn *= cx.orientation[:, None]
            vn = np.zeros((nv, 3))
            for j in range(3):
                np.add.at(vn, self.sorted_faces[:, j], fn)
            bases = tangent_bases(vn)
        else:
            bases = np.broadcast_to(np.eye(3)[:2], (nv, 2, 3))
        self.boundary_vertices = cx.boundary_simplices(0)
        extra = None
        if len(self.boundary_vertices) and self.mode != "periodic":
            extra = ring_pairs(self.sorted_faces, nv, self.boundary_vertices)
        self.velocity_matrix, self.gradient_matrix = vertex_velocity_matrix(
            self.corners, self.sorted_faces, fid, normals, nv, ne, bases=bases, extra_pairs=extra,
            vertex_positions=self.positions, return_gradient=True)
        self.locator = SimplexLocator(self.corners, self.sorted_faces, surface=(self.mode == "surface"),
                                      period=self.period)
        self.mean_edge = float(np.mean(cx.edge_lengths))

    def _build_dual_loops(self):
        """Dual points (circumcentres, wall midpoints, wall vertices) and the dual-edge segments of every cell."""
        cx = self.complex
        nv, ne, nf = cx.counts
        of = cx.faces  # oriented (winding) faces
        cc = circumcenters(self.corners)  # (F, 3) in each face's frame
        # f_plus[e]: face whose winding runs along the sorted edge a->b (edge on its left); f_minus: the other
        f_plus = np.full(ne, -1)
        f_minus = np.full(ne, -1)
        fe = cx.face_edge  # edge opposite oriented corner k
        mid_in_face = np.zeros((nf, 3, 3))
        order = np.argsort(of, axis=1, kind="stable")  # oriented corner -> sorted corner position
        rank = np.argsort(order, axis=1)  # rank[f, k] = sorted position of oriented corner k
        for k in range(3):
            a, b = of[:, (k + 1) % 3], of[:, (k + 2) % 3]
            along = a < b
            f_plus[fe[along, k]] = np.flatnonzero(along)
            f_minus[fe[~along, k]] = np.flatnonzero(~along)
            ca = self.corners[np.arange(nf), rank[:, (k + 1) % 3]]
            cb = self.corners[np.arange(nf), rank[:, (k + 2) % 3]]
            mid_in_face[:, k] = 0.5 * (ca + cb)
        half = cc[:, None, :] - mid_in_face  # (F, 3, 3) circumcentre minus edge midpoint, face frame
        # per (edge, side) half dual edge vector: midpoint -> circumcentre
        hp = np.zeros((ne, 3))
        hm = np.zeros((ne, 3))
        for k in range(3):
            e = fe[:, k]
            a, b = of[:, (k + 1) % 3], of[:, (k + 2) % 3]
            along = a < b
            hp[e[along]] = half[along, k]
            hm[e[~along]] = half[~along, k]
        bedges = np.flatnonzero((f_plus < 0) | (f_minus < 0))
        bverts = self.boundary_vertices
        edges = cx.edges
        # dual points: [circumcentres (F) | boundary edge midpoints (nbe) | boundary vertices (nbv)]
        nbe, nbv = len(bedges), len(bverts)
        mid_id = np.full(ne, -1)
        mid_id[bedges] = nf + np.arange(nbe)
        vert_id = np.full(nv, -1)
        vert_id[bverts] = nf + nbe + np.arange(nbv)
        if self.mode == "periodic":
            points = cc.copy()
        else:
            mids = 0.5 * (self.positions[edges[bedges, 0]] + self.positions[edges[bedges, 1]])
            points = np.vstack([cc, mids, self.positions[bverts]])
        seg_i, seg_j, seg_vec, rows, cols, vals = [], [], [], [], [], []
        interior = np.flatnonzero((f_plus >= 0) & (f_minus >= 0))
        # interior dual edges: f_minus -> f_plus, +1 to edge start a, -1 to end b
        seg_i.append(f_minus[interior])
        seg_j.append(f_plus[interior])
        seg_vec.append(hp[interior] - hm[interior])
        n_int = len(interior)
        ids = np.arange(n_int)
        rows += [edges[interior, 0], edges[interior, 1]]
        cols += [ids, ids]
        vals += [np.ones(n_int), -np.ones(n_int)]
        s0 = n_int
        if nbe:
            plus = f_plus[bedges] >= 0
            f = np.where(plus, f_plus[bedges], f_minus[bedges])
            m = mid_id[bedges]
            hv = np.where(plus[:, None], hp[bedges], hm[bedges])  # midpoint -> circumcentre
            # half dual edges: f is f_plus: mid -> f ; else f -> mid
            seg_i.append(np.where(plus, m, f))
            seg_j.append(np.where(plus, f, m))
            seg_vec.append(np.where(plus[:, None], hv, -hv))
            ids = s0 + np.arange(nbe)
            rows += [edges[bedges, 0], edges[bedges, 1]]
            cols += [ids, ids]
            vals += [np.ones(nbe), -np.ones(nbe)]
            s0 += nbe
            # wall pieces, boundary direction p -> q (domain on the left)
            p = np.where(plus, edges[bedges, 0], edges[bedges, 1])
            q = np.where(plus, edges[bedges, 1], edges[bedges, 0])
            self._wall_seg = slice(s0, s0 + 2 * nbe)
            self._wall_pq = (p, q)  # directed boundary edges (domain on the left), in boundary_edges order
            self._build_wall_loops(p, q, m, vert_id)
            pm = points[m] - self.positions[p]
            mq = self.positions[q] - points[m]
            seg_i += [vert_id[p], m]
            seg_j += [m, vert_id[q]]
            seg_vec += [pm, mq]
            ids1 = s0 + np.arange(nbe)
            ids2 = s0 + nbe + np.arange(nbe)
            rows += [p, q]
            cols += [ids1, ids2]
            vals += [np.ones(nbe), np.ones(nbe)]
            s0 += 2 * nbe
        self.dual_points = points
        self.seg_i = np.concatenate(seg_i)
        self.seg_j = np.concatenate(seg_j)
        self.seg_vec = np.concatenate(seg_vec)
        self.loop_matrix = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                                         shape=(nv, s0))
        self.boundary_edges = bedges
        self._boundary_vertex_point = vert_id  # vertex -> dual point index (−1 off the boundary)
        self.n_wall_points = nbe + nbv
        self._wall_start = nf
        if nbe:
            _, k0, t0 = self._project_wall(points[nf:], with_parameter=True)
            self._wall_param0 = (k0, t0)

    def _build_poisson(self):
        nv = self.complex.n_vertices
        fixed = np.zeros(nv, dtype=bool)
        if len(self.boundary_vertices):
            fixed[self.boundary_vertices] = True
            self.closed = False
        else:
            fixed[0] = True  # closed surface: constant null space
            self.closed = True
        self.free = np.flatnonzero(~fixed)
        A = self.laplacian[self.free][:, self.free].tocsc()
        self._poisson = spla.splu(A)
        # free-slip walls with several components (holes): ψ = 0 on the reference (largest) loop,
        # ψ = c_k on every other loop k, c_k fixed by the wall circulation of that loop (Kelvin, §4.5–4.6)
        self.hole_vertex_sets = []
        self.wall_circulation = np.zeros(0)
        if self.closed:
            return
        from scipy.sparse import csgraph

        b = self.boundary_vertices
        e = self.complex.edges[self.boundary_edges]
        g = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(nv, nv))
        _, labels = csgraph.connected_components(g, directed=False)
        lab = labels[b]
        comps = [b[lab == c] for c in np.unique(lab)]
        if len(comps) < 2:
            return
        comps.sort(key=len, reverse=True)
        self.hole_vertex_sets = comps[1:]
        L = self.laplacian.tocsr()
        free = self.free
        K = len(self.hole_vertex_sets)
        H = np.zeros((nv, K))  # ψ of a unit constant on loop k, zero vorticity inside (discrete harmonic)
        for k, verts in enumerate(self.hole_vertex_sets):
            chi = np.zeros(nv)
            chi[verts] = 1.0
            H[:, k] = chi
            H[free, k] = self._poisson.solve(-(L[free] @ chi))
        S = np.zeros((K, nv))
        for k, verts in enumerate(self.hole_vertex_sets):
            S[k, verts] = 1.0
        self._hole_H = H
        self._hole_S = S
        self._hole_SL = sp.csr_matrix(S) @ L  # (K, V): Σ over loop k's half cells of (Lψ)
        self._hole_M = np.asarray(self._hole_SL @ H)
        self.wall_circulation = np.zeros(K)

    # ------------------------------------------------------------ state
    @property
    def vorticity_density(self) -> np.ndarray:
        """``(V,)`` vorticity ω = Ω / ⋆0 (1/s)."""
        return self.vorticity / self.star0

    def set_vorticity(self, omega, integrated: bool = False):
        """Set the vorticity: a callable ``ω(points (n, 3)) -> (n,)`` (1/s) or an array ``(V,)``.

        Arrays are densities ω (1/s) unless ``integrated=True`` (then dual-cell
        integrals Ω, m²/s). Densities are integrated as ``Ω = ω(x_v) ⋆0``. On a
        closed surface the mean is removed (``Σ Ω = 0`` is required there).
        Then ``ψ``, the fluxes and the velocity are recomputed.
        """
        if callable(omega):
            w = np.asarray(omega(self.positions), dtype=float).reshape(-1)
            Om = w * self.star0
        else:
            w = np.asarray(omega, dtype=float).reshape(-1)
            if w.shape != (self.complex.n_vertices,):
                raise ValueError("vorticity must have one value per vertex")
            Om = w.copy() if integrated else w * self.star0
        if not np.all(np.isfinite(Om)):
            raise ValueError("vorticity must be finite")
        if self.closed:
            Om = Om - self.star0 * (Om.sum() / self.star0.sum())
        self.vorticity = Om
        self._history = None
        self._solve_stream()

    def set_stream_function(self, psi):
        """Set ψ ``(V,)`` (or a callable of positions) directly; ``Ω = L ψ`` (boundary values are kept as given)."""
        psi = np.asarray(psi(self.positions) if callable(psi) else psi, dtype=float).reshape(-1)
        if psi.shape != (self.complex.n_vertices,):
            raise ValueError("stream function must have one value per vertex")
        self.stream_function = psi.copy()
        self.vorticity = self.laplacian @ psi
        self._history = None
        self._update_velocity()

    def _solve_stream(self):
        psi = np.zeros(self.complex.n_vertices)
        psi[self.free] = self._poisson.solve(self.vorticity[self.free])
        if len(self.hole_vertex_sets):
            # Σ_{half cells of loop k} (Lψ) = Σ Ω − W_k  (W_k: circulation of the wall pieces of loop k)
            rhs = self._hole_S @ self.vorticity - self.wall_circulation - self._hole_SL @ psi
            c = np.linalg.solve(self._hole_M, rhs)
            psi = psi + self._hole_H @ c
        # §4.5: the precomputed harmonic inflow/outflow part is re-added after every solve (it has no
        # vorticity in any interior cell and no circulation around any hole, so the constraints above hold)
        psi = psi + self.inflow_stream_function
        self.stream_function = psi
        self._update_velocity()

    @property
    def hole_circulations(self) -> np.ndarray:
        """``(K,)`` counter-clockwise circulation around each hole (boundary loop other than the largest).

        The wall of a hole is a material loop: with free slip and no
        viscosity its circulation is constant (Kelvin), so it is a parameter
        of the flow (ch. 9 §4.6's harmonic part), kept fixed while stepping.
        Default 0 (no flow around holes); set it to start a potential flow
        around an obstacle.
        """
        return -self.wall_circulation.copy()

    @hole_circulations.setter
    def hole_circulations(self, values):
        values = np.asarray(values, dtype=float).reshape(-1)
        if values.shape != self.wall_circulation.shape:
            raise ValueError(f"this mesh has {len(self.wall_circulation)} holes")
        # the stored Ω of the hole's half cells is their vorticity; the solve splits it into the
        # interior dual-edge part (Lψ) and the wall part, whose sum over the loop is W_k = −Γ_k
        self.wall_circulation = -values
        self._history = None
        self._solve_stream()

    # ------------------------------------------------------------ inflow / outflow (§4.5)
    def _set_no_slip(self):
        """Vertices of no-slip wall edges (``boundary='NO_SLIP'``: every wall; ``'NO_SLIP_HOLES'``: the holes)."""
        nbe = len(self.boundary_edges)
        if self.boundary == "FREE_SLIP" or self.closed or nbe == 0:
            self.no_slip_vertices = np.zeros(0, dtype=np.int64)
            self._no_slip_loops = np.zeros(0, dtype=np.int64)
            return
        e = self.complex.edges[self.boundary_edges]
        wall = ~self.open_edges
        if self.boundary == "NO_SLIP_HOLES":
            on_hole = np.zeros(self.complex.n_vertices, dtype=bool)
            for verts in self.hole_vertex_sets:
                on_hole[verts] = True
            wall &= on_hole[e[:, 0]] & on_hole[e[:, 1]]
            self._no_slip_loops = np.arange(len(self.hole_vertex_sets))
        else:
            self._no_slip_loops = np.arange(len(self.hole_vertex_sets))
        self.no_slip_vertices = np.unique(e[wall])

    def _no_slip_vorticity(self, omega):
        """No-slip walls (viscous flow, §4.5): the wall velocity is zero, so a wall cell's circulation is that of
        its interior dual edges alone, ``Ω_b = (Lψ)_b`` — the vortex sheet that cancels the slip of the current
        field, which the viscous step then diffuses into the flow. The no-slip holes' wall circulation moves into
        their cells (``W_k → 0``), so the circulation around every hole's ring of cells is unchanged."""
        self.vorticity = omega
        self._solve_stream()
        out = omega.copy()
        ns = self.no_slip_vertices
        out[ns] = (self.laplacian @ self.stream_function)[ns]
        if len(self._no_slip_loops):
            self.wall_circulation = self.wall_circulation.copy()
            self.wall_circulation[self._no_slip_loops] = 0.0
        return out

    def boundary_edge_fluxes(self, velocity, n_gauss: int = 4) -> np.ndarray:
        """Outward fluxes ``(nbe,)`` (m²/s) of a velocity function ``velocity((p, 3)) -> (p, 3)`` through the
        boundary edges (order of :attr:`boundary_edges`), Gauss–Legendre per edge — a helper for
        :meth:`set_boundary_flux`. The outward normal of the directed edge ``p → q`` (domain on its left) is
        ``(q − p) × n`` (in the plane: ``(dy, −dx)``)."""
        from .advection import gauss_legendre_segments

        if len(self.boundary_edges) == 0:
            return np.zeros(0)
        p, q = self._wall_pq
        a, b = self.positions[p], self.positions[q]
        pts, w = gauss_legendre_segments(a, b, n_gauss)
        u = np.asarray(velocity(pts.reshape(-1, 3)), dtype=float).reshape(len(a), n_gauss, 3)
        t = b - a
        if self.mode == "surface":
            nrm = self._boundary_face_normals()
        else:
            nrm = np.broadcast_to([0.0, 0.0, 1.0], t.shape)
        out = np.cross(t, nrm)  # length |t|: flux = ∫ u·n̂ ds = Σ w u·(t × n)
        return np.einsum("snk,n,sk->s", u, w, out)

    def _boundary_face_normals(self):
        cx = self.complex
        fn = np.cross(self.corners[:, 1] - self.corners[:, 0], self.corners[:, 2] - self.corners[:, 0])
        fn *= cx.orientation[:, None]
        fn /= np.linalg.norm(fn, axis=1, keepdims=True)
        e2f = sp.csr_matrix(np.abs(cx.d(1)).T)  # (E, F)
        face = np.asarray(e2f[self.boundary_edges].argmax(axis=1)).ravel()
        return fn[face]

    def uniform_inflow_fluxes(self, inlet_vertices, outlet_vertices, speed: float) -> np.ndarray:
        """Outward boundary fluxes ``(nbe,)`` of a normal inflow of ``speed`` (m/s) through the boundary edges whose
        two vertices are in ``inlet_vertices``, leaving through those with both vertices in ``outlet_vertices``
        with a uniform normal speed (total out = total in). ``ValueError`` when either set holds no boundary edge."""
        nv = self.complex.n_vertices
        e = self.complex.edges[self.boundary_edges]
        masks = []
        for name, verts in (("inlet", inlet_vertices), ("outlet", outlet_vertices)):
            sel = np.zeros(nv, dtype=bool)
            idx = np.asarray(verts)
            if idx.dtype == bool:
                if idx.shape != (nv,):
                    raise ValueError(f"{name} mask must have one entry per vertex")
                sel = idx.copy()
            elif idx.size:
                idx = idx.astype(np.int64)
                if idx.min() < 0 or idx.max() >= nv:
                    raise ValueError(f"{name} vertex index out of range")
                sel[idx] = True
            m = sel[e[:, 0]] & sel[e[:, 1]]
            if not m.any():
                raise ValueError(f"the {name} holds no boundary edge (select at least two neighbouring boundary vertices)")
            masks.append(m)
        inlet, outlet = masks
        if np.any(inlet & outlet):
            raise ValueError("an edge is both inlet and outlet")
        length = self.complex.edge_lengths[self.boundary_edges] if self.mode == "periodic" else \
            np.linalg.norm(self.positions[e[:, 1]] - self.positions[e[:, 0]], axis=1)
        flux = np.zeros(len(e))
        flux[inlet] = -float(speed) * length[inlet]
        flux[outlet] = float(speed) * length[inlet].sum() * length[outlet] / length[outlet].sum()
        return flux

    def set_boundary_flux(self, outward_flux, open_edges=None) -> np.ndarray:
        """Prescribe inflow/outflow (ch. 9 §4.5): outward fluxes ``(nbe,)`` (m²/s) through the boundary edges.

        ``outward_flux`` is in the order of :attr:`boundary_edges` (see
        :meth:`boundary_edge_fluxes`, :meth:`uniform_inflow_fluxes`);
        walls have 0. The fluxes of every boundary loop must sum to zero
        (``ValueError`` otherwise: an incompressible fluid, and a single-valued
        stream function). Computed once: the harmonic stream function ``ψ_h``
        whose boundary values are the cumulative flux along each loop
        (``ψ_q − ψ_p`` = the outward flux of the directed edge ``p → q``), with
        ``Lψ_h = 0`` at interior vertices (no vorticity: curl free) and a
        constant on every hole chosen for zero circulation around it; its
        fluxes ``d0 ψ_h`` are divergence free in every triangle
        (``d1 d0 = 0``). The solver then runs with zero boundary fluxes and
        re-adds ``ψ_h`` after every Poisson solve, so the backtracking sees the
        whole velocity (§4.5). ``open_edges`` ``(nbe,)`` bool marks inflow and
        outflow edges (default: nonzero flux): their points are not kept on
        the wall; vertices of edges with inward flux are the inlet, where
        fresh fluid with zero vorticity enters each step; vorticity leaves
        through the outlet with the fluid. ``None`` removes the field.
        Returns ``ψ_h`` ``(V,)``.
        """
        nbe = len(self.boundary_edges)
        nv = self.complex.n_vertices
        if outward_flux is None:
            flux = np.zeros(nbe)
        else:
            flux = np.asarray(outward_flux, dtype=float).reshape(-1)
        if flux.shape != (nbe,):
            raise ValueError(f"outward_flux must have one value per boundary edge ({nbe})")
        if not np.all(np.isfinite(flux)):
            raise ValueError("the boundary fluxes must be finite")
        psi_b = np.zeros(nv)
        if nbe:
            p, q = self._wall_pq
            loop_id, s_start = self._wall_edges[3], self._wall_edges[4]
            scale = max(np.abs(flux).sum(), 1e-300)
            net = np.bincount(loop_id, weights=flux)
            if np.any(np.abs(net) > 1e-9 * scale):
                raise ValueError("the boundary fluxes of every boundary loop must sum to zero (incompressible fluid); "
                                 f"net outflow {net[np.argmax(np.abs(net))]:.3g} m²/s")
            order = np.lexsort((s_start, loop_id))
            csum = np.cumsum(flux[order])
            first = np.r_[True, loop_id[order][1:] != loop_id[order][:-1]]
            base = np.maximum.accumulate(np.where(first, np.arange(nbe), 0))
            before = csum - flux[order] - (csum[base] - flux[order][base])  # flux from the loop start to p
            psi_b[p[order]] = before
        psi = psi_b.copy()
        if len(self.free) and nbe:
            psi[self.free] = self._poisson.solve(-(self.laplacian.tocsr()[self.free] @ psi_b))
        if len(self.hole_vertex_sets):
            c = np.linalg.solve(self._hole_M, -(self._hole_SL @ psi))
            psi = psi + self._hole_H @ c
        self.boundary_flux = flux
        if open_edges is None:
            open_edges = np.abs(flux) > 1e-12 * max(np.abs(flux).max(initial=0.0), 1e-300)
        self.open_edges = np.asarray(open_edges, dtype=bool).reshape(nbe).copy()
        if not flux.any():
            psi = np.zeros(nv)
            self.open_edges[:] = False
        self.inflow_stream_function = psi
        e = self.complex.edges[self.boundary_edges]
        self.inflow_vertices = np.unique(e[self.open_edges & (flux < 0)])
        self.outflow_vertices = np.setdiff1d(np.unique(e[self.open_edges]), self.inflow_vertices)
        # wall points that move freely: midpoints of open edges, boundary vertices with open edges only
        free = np.zeros(self.n_wall_points, dtype=bool)
        if nbe:
            free[:nbe] = self.open_edges
            on_wall = np.zeros(nv, dtype=bool)
            on_wall[e[~self.open_edges].ravel()] = True
            bv = self.boundary_vertices
            free[nbe:] = ~on_wall[bv]
        self._free_wall_points = free
        self._set_no_slip()
        self._history = None
        self._solve_stream()
        return psi

    @property
    def inflow_fluxes(self) -> np.ndarray:
        """``(E,)`` fluxes ``d0 ψ_h`` of the harmonic inflow/outflow field (zeros without one)."""
        return self.d0 @ self.inflow_stream_function

    @property
    def harmonic_coefficients(self) -> np.ndarray:
        """``(2g,)`` coefficients ``c`` of the harmonic fields (m²/s: ``U = d0ψ + H c`` with ``⋆1``-orthonormal
        ``H``) on a closed surface of genus g ≥ 1; empty otherwise (module docstring, step 6)."""
        return self._harmonic_coefficients.copy()

    @harmonic_coefficients.setter
    def harmonic_coefficients(self, values):
        values = np.asarray(values, dtype=float).reshape(-1)
        if values.shape != self._harmonic_coefficients.shape:
            raise ValueError(f"this surface has {len(self._harmonic_coefficients)} harmonic fields")
        if not np.all(np.isfinite(values)):
            raise ValueError("harmonic coefficients must be finite")
        self._harmonic_coefficients = values.copy()
        self._history = None
        self._update_velocity()

    def edge_fluxes_of(self, velocity) -> np.ndarray:
        """``(E,)`` fluxes (m²/s) of a velocity function ``velocity((p, 3)) -> (p, 3)`` across every edge (midpoint
        rule, exact for a uniform field; in the sign of ``d0 ψ``: across the sorted edge ``a → b`` from its right to its
        left), averaged over the edge's faces. On a flat torus the midpoint and edge vector are unwrapped."""
        cx = self.complex
        of = cx.faces  # oriented faces; corner positions in the same order (unwrapped on tori)
        if self.mode == "periodic":
            corners = cx.corner_positions
            normal = np.tile([0.0, 0.0, 1.0], (len(of), 1))
        else:
            corners = self.positions[of]
            normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
            normal /= np.linalg.norm(normal, axis=1, keepdims=True)
        total = np.zeros(cx.n_edges)
        count = np.zeros(cx.n_edges)
        for k in range(3):  # the edge opposite oriented corner k runs from corner k+1 to corner k+2
            i, j = (k + 1) % 3, (k + 2) % 3
            vec = corners[:, j] - corners[:, i]
            vec = np.where((of[:, i] < of[:, j])[:, None], vec, -vec)  # along the sorted edge a → b
            mid = 0.5 * (corners[:, j] + corners[:, i])
            if self.mode == "periodic":
                mid = mid.copy()
                mid[:, :2] = np.mod(mid[:, :2], self.period)
            u = np.asarray(velocity(mid), dtype=float).reshape(-1, 3)
            flux = np.einsum("ij,ij->i", u, np.cross(vec, normal))
            np.add.at(total, cx.face_edge[:, k], flux)
            np.add.at(count, cx.face_edge[:, k], 1.0)
        return total / np.maximum(count, 1.0)

    def harmonic_coefficients_of(self, velocity) -> np.ndarray:
        """``(2g,)`` the harmonic part ``Hᵀ⋆1 U`` of a velocity function's edge fluxes (:meth:`edge_fluxes_of`): set
        :attr:`harmonic_coefficients` to it for a stream round the torus (a uniform stream on a flat torus is harmonic)."""
        if not self.harmonic_fields.shape[1]:
            return np.zeros(0)
        return self.harmonic_fields.T @ (self.star1 * self.edge_fluxes_of(velocity))

    def _update_velocity(self):
        self.fluxes = self.d0 @ self.stream_function
        if self.harmonic_fields.shape[1]:
            self.fluxes = self.fluxes + self.harmonic_fields @ self._harmonic_coefficients
        self._vertex_velocity = (self.velocity_matrix @ self.fluxes).reshape(-1, 3)
        self._vertex_gradient = (self.gradient_matrix @ self.fluxes).reshape(-1, 3, 3) if self.interpolation == "gradient" else None
        # the loops' circulation is taken of the field without the harmonic parts — the inflow field (§4.5: the
        # algorithm runs with zero boundary fluxes; only the backtracking sees the whole velocity) and a torus's H c
        # (§4.6). Both are curl free, so their exact circulation round every contractible dual loop is zero; their
        # interpolant's is not (O(h) near an obstacle), and counting it would seed vorticity into an irrotational
        # flow past a disk (Fig. 7, ν = 0).
        if self.inflow_stream_function.any() or self._harmonic_coefficients.any():
            rot = self.d0 @ (self.stream_function - self.inflow_stream_function)
            self._loop_velocity = (self.velocity_matrix @ rot).reshape(-1, 3)
            self._loop_gradient = (self.gradient_matrix @ rot).reshape(-1, 3, 3) if self.interpolation == "gradient" else None
        else:
            self._loop_velocity, self._loop_gradient = self._vertex_velocity, self._vertex_gradient

    def loop_field_at(self, points) -> np.ndarray:
        """``(p, 3)`` the velocity at points without the harmonic parts (the inflow field of :meth:`set_boundary_flux`,
        a torus's :attr:`harmonic_coefficients`): the field whose circulation round the backtracked dual loops is the
        new vorticity (= :meth:`velocity_at` when there are none)."""
        return self.velocity_at(points, self._loop_velocity, self._loop_gradient)

    def poisson_residual(self) -> float:
        """``‖(Lψ − Ω)_free‖ / ‖Ω_free‖`` of the last stream-function solve."""
        r = (self.laplacian @ self.stream_function - self.vorticity)[self.free]
        return float(np.linalg.norm(r) / max(np.linalg.norm(self.vorticity[self.free]), 1e-300))

    def divergence(self) -> np.ndarray:
        """``(F,)`` net outflow ``d1 U`` of every triangle (zero up to round-off: ``d1 d0 = 0``)."""
        return self.complex.d(1) @ self.fluxes

    def total_circulation(self) -> float:
        """``Σ Ω``: the circulation around the outer wall minus those around the holes (free-slip walls);
        zero on a closed surface."""
        return float(self.vorticity.sum())

    @property
    def vertex_velocities(self) -> np.ndarray:
        """``(V, 3)`` reconstructed velocity at the vertices (m/s)."""
        return self._vertex_velocity

    # ------------------------------------------------------------ field
    def locate(self, points):
        """``(face (p,), bary (p, 3), position (p, 3))``: containing face (sorted corners) of clamped / projected points."""
        s, b, pos, _ = self.locator.locate(points)
        return s, b, pos

    def velocity_at(self, points, vertex_velocities=None, vertex_gradients=None) -> np.ndarray:
        """Velocity ``(p, 3)`` at points: linear interpolation of the per-vertex velocities in the containing face.

        Points outside a planar domain are clamped to the wall, points off a
        curved surface are projected to the closest point, points on a torus
        wrapped.
        """
        if vertex_velocities is None:
            vv, vg = self._vertex_velocity, self._vertex_gradient
        else:
            vv, vg = vertex_velocities, vertex_gradients
        s, b, _, _ = self.locator.locate(np.asarray(points, dtype=float).reshape(-1, 3))
        return interpolate_vertex_field(vv, self.sorted_faces, s, b, gradients=vg, corners=self.corners)

    def _project(self, points):
        if self.mode == "periodic":
            return points
        return self.locator.locate(points)[2]

    def _build_wall_loops(self, p, q, mid_ids, vert_id):
        """Order the directed boundary edges ``p → q`` into loops: arclength of every wall point (§4.5 bookkeeping)."""
        from scipy.spatial import cKDTree

        nbe = len(p)
        out_edge = np.full(self.complex.n_vertices, -1)
        out_edge[p] = np.arange(nbe)
        loop_id = np.full(nbe, -1)
        s_start = np.zeros(nbe)
        a, b = self.positions[p], self.positions[q]
        length = np.linalg.norm(b - a, axis=1)
        loop_length = []
        for start in range(nbe):  # setup only: one pass over the boundary edges
            if loop_id[start] >= 0:
                continue
            lid = len(loop_length)
            k, acc = start, 0.0
            while loop_id[k] < 0:
                loop_id[k] = lid
                s_start[k] = acc
                acc += length[k]
                k = out_edge[q[k]]
            loop_length.append(acc)
        self._wall_edges = (a, b, length, loop_id, s_start, np.asarray(loop_length))
        self._wall_tree = cKDTree(0.5 * (a + b))
        self._wall_seg_loop = np.concatenate([loop_id, loop_id])

    def _project_wall(self, points, with_parameter: bool = False):
        """Closest points on the boundary polyline (wall points stay on the wall: no flow through it).

        With ``with_parameter`` also the directed boundary edge ``k`` and the
        parameter ``t ∈ [0, 1]`` along it.
        """
        from .advection import closest_point_on_segments

        a, b = self._wall_edges[:2]
        nc = min(6, len(a))
        _, cand = self._wall_tree.query(points, k=nc)
        cand = cand.reshape(len(points), nc)
        best = np.full(len(points), np.inf)
        out = points.copy()
        kk = np.zeros(len(points), dtype=np.int64)
        tt = np.zeros(len(points))
        for j in range(nc):
            c = cand[:, j]
            q, t = closest_point_on_segments(points, a[c], b[c])
            d = np.linalg.norm(q - points, axis=1)
            better = d < best
            best[better], out[better], kk[better], tt[better] = d[better], q[better], c[better], t[better]
        if with_parameter:
            return out, kk, tt
        return out

    def _wall_circulations(self, field_at, k, t):
        """Circulation of ``field_at`` along the wall between consecutive wall points (exact path along the polyline).

        ``k, t`` locate the wall points on the directed boundary edges. Each
        edge and each partial edge is integrated with Simpson's rule (exact
        for the quadratic-along-edge interpolants); the wall segment from point
        i to point j gets ``F(j) − F(i)`` (plus a whole loop when it wraps),
        with ``F`` the cumulative circulation along its loop.
        """
        a, b, length, loop_id, s_start, loop_length = self._wall_edges
        e = b - a
        ne_w = len(a)
        np_w = len(k)
        pts = np.concatenate([a, 0.5 * (a + b), b,
                              a[k], a[k] + (0.5 * t)[:, None] * e[k], a[k] + t[:, None] * e[k]])
        f = np.asarray(field_at(pts), dtype=float).reshape(-1, 3)
        fa, fm, fb = f[:ne_w], f[ne_w:2 * ne_w], f[2 * ne_w:3 * ne_w]
        full = np.einsum("ij,ij->i", (fa + 4 * fm + fb) / 6.0, e)
        g0, g1, g2 = f[3 * ne_w:3 * ne_w + np_w], f[3 * ne_w + np_w:3 * ne_w + 2 * np_w], f[3 * ne_w + 2 * np_w:]
        part = t * np.einsum("ij,ij->i", (g0 + 4 * g1 + g2) / 6.0, e[k])
        # cumulative circulation at each edge start, per loop, in loop order
        order = np.lexsort((s_start, loop_id))
        csum = np.cumsum(full[order])
        first = np.r_[True, loop_id[order][1:] != loop_id[order][:-1]]
        base = np.maximum.accumulate(np.where(first, np.arange(ne_w), 0))
        excl = csum - full[order] - (csum[base] - full[order][base])
        F_edge = np.zeros(ne_w)
        F_edge[order] = excl
        loop_total = np.bincount(loop_id, weights=full, minlength=len(loop_length))
        F = F_edge[k] + part
        s = s_start[k] + t * length[k]
        si, sj = self.seg_i[self._wall_seg] - self._wall_start, self.seg_j[self._wall_seg] - self._wall_start
        lid = self._wall_seg_loop
        ds = s[sj] - s[si]
        Lw = loop_length[lid]
        wraps = np.where(ds < -0.5 * Lw, 1.0, np.where(ds > 0.5 * Lw, -1.0, 0.0))
        return F[sj] - F[si] + wraps * loop_total[lid]

    def _substeps(self, dt):
        vv = self._vertex_velocity
        e = self.complex.edges
        if self.mode == "periodic":
            lengths = self.complex.edge_lengths
        else:
            lengths = np.linalg.norm(self.positions[e[:, 1]] - self.positions[e[:, 0]], axis=1)
        grad = np.max(np.linalg.norm(vv[e[:, 1]] - vv[e[:, 0]], axis=1) / lengths) if len(e) else 0.0
        speed = np.max(np.linalg.norm(vv, axis=1)) if len(vv) else 0.0
        n = max(1, int(np.ceil(abs(dt) * grad / self.max_rotation)), int(np.ceil(abs(dt) * speed / (3.0 * self.mean_edge))))
        return min(n, 64)

    def _advecting_field(self, dt):
        """``(vertex velocities, gradients)`` that carry points over the next step of ``dt`` (``time_order``)."""
        vv, vg = self._vertex_velocity, self._vertex_gradient
        if self.time_order == 2 and self._history is not None:
            dt_prev, vv_prev, vg_prev = self._history
            w = 0.5 * abs(float(dt)) / dt_prev
            vv = vv + w * (vv - vv_prev)
            if vg is not None and vg_prev is not None:
                vg = vg + w * (vg - vg_prev)
        return vv, vg

    def backtrack(self, points, dt):
        """Backtrack points ``(p, 3)`` by ``dt`` through the field of the coming step (``time_order``: extrapolated
        to its middle, or the current one frozen; RK, sub-steps, projection)."""
        vv, vg = self._advecting_field(dt)
        return backtrace(points, lambda y: self.velocity_at(y, vv, vg), dt, order=self.rk_order,
                         substeps=self._substeps(dt), project=self._project)

    def loop_circulations(self, points=None, velocities=None, *, field_at=None, wall=None) -> np.ndarray:
        """``(V,)`` circulation around every dual loop: trapezoid ``Σ ½(v_i + v_j)·(p_j − p_i)`` on dual edges.

        ``points`` ``(P, 3)`` the (backtracked) dual points (default: unmoved)
        and ``velocities`` ``(P, 3)`` the velocity there (default: the current
        field at the points); ``field_at`` a callable field (default the
        velocity) — used on the wall pieces of boundary cells, which are
        integrated along the wall polyline (Simpson per edge) between the
        wall points (``wall = (edge, t)`` their location on it, found by
        projection if not given). Displacements are added to the stored
        dual-edge vectors, so tori need no unwrapping.
        """
        p0 = self.dual_points
        p = p0 if points is None else points
        v = self.velocity_at(p) if velocities is None else velocities
        disp = p - p0
        vec = self.seg_vec + disp[self.seg_j] - disp[self.seg_i]
        gam = 0.5 * np.einsum("sk,sk->s", v[self.seg_i] + v[self.seg_j], vec)
        if self.n_wall_points and (velocities is None or field_at is not None):
            # wall pieces follow the wall polyline (a chord would cut its corners and lose circulation)
            if wall is None:
                if points is None:
                    wall = self._wall_param0
                else:
                    _, kk, tt = self._project_wall(p[self._wall_start:], with_parameter=True)
                    wall = (kk, tt)
            wc = self._wall_circulations(field_at or self.velocity_at, *wall)
            if self.open_edges.any():  # inflow/outflow edges are no wall: their points move freely (trapezoid)
                seg_open = np.concatenate([self.open_edges, self.open_edges])
                wc = np.where(seg_open, gam[self._wall_seg], wc)
            gam[self._wall_seg] = wc
        return self.loop_matrix @ gam

    # ------------------------------------------------------------ forces
    def add_force(self, force_at, dt: float):
        """``Ω += dt ·`` circulation of a force field (m/s²) around every dual loop (trapezoid, ch. 9 §4.2).

        ``force_at(points (p, 3)) -> (p, 3)``. Only the curl of the force
        changes the flow: a constant (or any gradient of a linear potential)
        force adds exactly nothing (the loops are closed). ψ is recomputed.
        """
        f = np.asarray(force_at(self.dual_points), dtype=float).reshape(-1, 3)
        wall = self._wall_param0 if self.n_wall_points else None
        self.vorticity = self.vorticity + dt * self.loop_circulations(self.dual_points, f, field_at=force_at, wall=wall)
        if self.harmonic_fields.shape[1]:
            # the force's harmonic part (§4.6): its dual-edge circulations are g_e = −⋆1 F_e (closed surface: one
            # dual edge per edge, in edge order), so c += dt Hᵀ⋆1 F = −dt Hᵀ g
            g = 0.5 * np.einsum("sk,sk->s", f[self.seg_i] + f[self.seg_j], self.seg_vec)
            self._harmonic_coefficients = self._harmonic_coefficients - dt * (self.harmonic_fields.T @ g)
        self._solve_stream()

    def add_potential_force(self, potential_at, dt: float):
        """Force ``−∇g`` given by its potential ``g(points) -> (p,)`` (m²/s²): adds the (zero) loop sums of ``g`` differences.

        Each dual edge gets ``g_i − g_j``; every loop telescopes, so the
        vorticity changes by round-off only (a gradient force has no curl).
        """
        g = np.asarray(potential_at(self.dual_points), dtype=float).reshape(-1)
        gam = g[self.seg_i] - g[self.seg_j]
        self.vorticity = self.vorticity + dt * (self.loop_matrix @ gam)
        self._solve_stream()

    # ------------------------------------------------------------ stepping
    def _viscous_factor(self, dt):
        key = round(float(dt), 15)
        if key not in self._visc_cache:
            A = (sp.diags(self.star0) + (self.viscosity * dt) * self.laplacian).tocsc()
            self._visc_cache = {key: spla.splu(A)}
        return self._visc_cache[key]

    def step(self, dt: float):
        """Advance by ``dt`` (s): backtracked dual loops → forces (none here) → viscosity → Poisson."""
        dt = float(dt)
        if not np.isfinite(dt) or dt <= 0:
            raise ValueError("dt must be a positive number")
        p0 = self.dual_points
        p = self.backtrack(p0, dt)
        start_field = (dt, self._vertex_velocity, self._vertex_gradient)
        wall = None
        if self.n_wall_points:
            wp = p[self._wall_start:]
            proj, kk, tt = self._project_wall(wp, with_parameter=True)
            # wall points slide along the wall; points of inflow/outflow edges are carried freely
            # (outlet points come from upstream, inlet points stay clamped on the inlet)
            p[self._wall_start:] = np.where(self._free_wall_points[:, None], wp, proj)
            wall = (kk, tt)
        field = self.loop_field_at
        new = self.loop_circulations(p, field(p), field_at=field, wall=wall)
        if self.update == "corrected":
            p0w = self._wall_param0 if self.n_wall_points else None
            corrected = self.vorticity + new - self.loop_circulations(p0, field(p0), field_at=field, wall=p0w)
            # outlet cells take the circulation of the fluid arriving (Fig. 6 as printed): their stored Ω does not
            # enter the Poisson solve, so a remembered value would never be flushed out with the fluid
            corrected[self.outflow_vertices] = new[self.outflow_vertices]
            new = corrected
        if len(self.inflow_vertices):
            new[self.inflow_vertices] = 0.0  # fresh, irrotational fluid enters through the inlet
        if self.viscosity > 0 and len(self.no_slip_vertices):
            new = self._no_slip_vorticity(new)
        if self.viscosity > 0:
            w = self._viscous_factor(dt).solve(new)
            new = self.star0 * w
        self.vorticity = new
        self._solve_stream()
        self._history = start_field
        self.time += dt
        return self

    def advect(self, field, dt: float, vertex_velocities=None, scheme: str = "linear"):
        """Semi-Lagrangian advection of a per-vertex field ``(V,)`` or ``(V, c)`` by ``dt`` with the current velocity.

        ``scheme="linear"``: each vertex is backtracked and the field is
        interpolated linearly at the foot point (first-order diffusive).
        ``"maccormack"``: that result ``φ̂`` is traced forward again
        (``φ̃``) and half the round-trip error is removed,
        ``φ̂ + ½(φ − φ̃)`` (second order), the correction limited (one factor per
        vertex for all components) to the range of ``φ`` on the foot point's
        triangle — no new extrema, no new colours, far less smearing
        (measured in ``tests/solvers/test_fluid_inflow.py``). Returns the new
        field (same shape).
        """
        if scheme not in ("linear", "maccormack"):
            raise ValueError("scheme must be 'linear' or 'maccormack'")
        field = np.asarray(field, dtype=float)
        if field.shape[0] != self.complex.n_vertices:
            raise ValueError("field must have one row per vertex")
        start = self.positions
        foot = self.backtrack(start, dt)
        s, b, _, _ = self.locator.locate(foot)
        hat = interpolate_vertex_field(field, self.sorted_faces, s, b)
        if scheme == "linear":
            return hat
        ahead = self.backtrack(start, -dt)
        s2, b2, _, _ = self.locator.locate(ahead)
        tilde = interpolate_vertex_field(hat, self.sorted_faces, s2, b2)
        corners = field[self.sorted_faces[s]]  # (V, 3[, c]) values on the foot triangle
        lo, hi = corners.min(axis=1), corners.max(axis=1)
        corr = 0.5 * (field - tilde)
        # limit the correction by one factor per vertex, the largest s ≤ 1 that keeps every component within the
        # foot triangle's range: for one component this is the clamp; for colours it keeps the result on the line
        # through the first-order value (a per-channel clamp mixed channels of different dyes: cream and orange
        # made a yellow streak along the wake's dividing streamline)
        with np.errstate(divide="ignore", invalid="ignore"):
            room = np.where(corr > 0, (hi - hat) / corr, np.where(corr < 0, (lo - hat) / corr, np.inf))
        scale = np.clip(room.min(axis=1) if room.ndim > 1 else room, 0.0, 1.0)
        scale = scale[:, None] if corr.ndim > 1 else scale
        return np.clip(hat + scale * corr, lo, hi)


class SurfaceFlowSimulation:
    """Frame loop of a :class:`SurfaceFluid` with advected dye, for Blender output (ch. 9 §5, Fig. 7 / 11).

    Parameters
    ----------
    vertices, faces : the surface (see :class:`SurfaceFluid`).
    viscosity : ν (m²/s).
    frame_dt : seconds per frame (``fps_base / fps``).
    substeps : fluid steps per frame (≥ 1).
    initial_vorticity : callable ``ω(points) -> (n,)`` (1/s) or ``(V,)`` densities.
    dye : ``(V, 3)`` per-vertex colours (any number of columns).
    periodic : optional ``(offsets, period)`` for a flat torus.
    inflow_vertices, outflow_vertices, inflow_speed : a uniform normal inflow
        of ``inflow_speed`` (m/s) through the boundary edges between inlet
        vertices, leaving through those between outlet vertices (ch. 9 §4.5,
        :meth:`SurfaceFluid.uniform_inflow_fluxes`); the inlet keeps its
        initial dye (streaks of the fluid entering).
    dye_advection : ``'linear'`` (default) or ``'maccormack'`` (sharper, ~2× the
        dye cost; :meth:`SurfaceFluid.advect`).

    ``step()`` advances one frame and returns the dye ``(V, 3)``;
    ``iter_frames(n)`` yields ``n`` frames (frame 0 — the initial state — is
    not yielded: it is the caller's ``frame_start``).
    """

    def __init__(self, vertices, faces, *, viscosity: float = 0.0, frame_dt: float = 1.0 / 24.0, substeps: int = 1,
                 initial_vorticity=None, dye=None, periodic=None, inflow_vertices=None, outflow_vertices=None,
                 inflow_speed: float = 0.0, dye_advection: str = "linear", **fluid_options):
        if not np.isfinite(frame_dt) or frame_dt <= 0:
            raise ValueError("frame_dt must be positive")
        if int(substeps) < 1:
            raise ValueError("substeps must be >= 1")
        self.fluid = SurfaceFluid(vertices, faces, viscosity=viscosity, periodic=periodic, **fluid_options)
        n = self.fluid.complex.n_vertices
        if initial_vorticity is not None:
            self.fluid.set_vorticity(initial_vorticity)
        if dye_advection not in ("linear", "maccormack"):
            raise ValueError("dye_advection must be 'linear' or 'maccormack'")
        self.dye_advection = dye_advection
        self.held_dye = np.zeros(0, dtype=np.int64)
        if inflow_speed:
            if not np.isfinite(inflow_speed) or inflow_speed < 0:
                raise ValueError("inflow_speed must be a finite number >= 0")
            if inflow_vertices is None or outflow_vertices is None:
                raise ValueError("an inflow needs inlet and outlet vertices")
            self.fluid.set_boundary_flux(self.fluid.uniform_inflow_fluxes(inflow_vertices, outflow_vertices,
                                                                          inflow_speed))
            self.held_dye = self.fluid.inflow_vertices  # the inlet keeps feeding its initial dye
        if dye is None:
            dye = np.ones((n, 3))
        dye = np.asarray(dye, dtype=float)
        if dye.shape[0] != n or not np.all(np.isfinite(dye)):
            raise ValueError("dye must be a finite (V, c) array, one row per vertex")
        self.dye = dye.copy()
        self.frame_dt = float(frame_dt)
        self.substeps = int(substeps)
        self.frame = 0

    def step(self) -> np.ndarray:
        """One frame: ``substeps`` × (advect dye, fluid step). Returns the dye ``(V, c)``."""
        h = self.frame_dt / self.substeps
        for _ in range(self.substeps):
            held = self.dye[self.held_dye]
            self.dye = self.fluid.advect(self.dye, h, scheme=self.dye_advection)
            self.dye[self.held_dye] = held
            self.fluid.step(h)
        self.frame += 1
        return self.dye.copy()

    def iter_frames(self, n: int):
        """Yield the dye of the next ``n`` frames."""
        for _ in range(int(n)):
            yield self.step()
