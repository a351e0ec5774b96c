"""Point location, velocity reconstruction and backtracking for the simplicial fluids (course notes ch. 9 §4, §4.4).

Dimension-generic helpers over arrays, shared by the surface solver
(:mod:`.surface`, triangles, planar or embedded in 3D) and the tet solver
(k = 3). Everything is vectorised over points / simplices.

* :class:`SimplexLocator` — which simplex contains a point, with barycentric
  coordinates: ``scipy.spatial.cKDTree`` on simplex centroids gives candidate
  simplices, tested with precomputed barycentric gradients (more candidates
  for misses); points outside the domain are clamped to the closest point of
  the boundary (closest point on the boundary facets); for a surface embedded
  in 3D (no containing "inside") the closest point on the mesh is returned.
* :func:`vertex_velocity_matrix` — the per-vertex velocity reconstruction
  used by both solvers: at every vertex ``v`` a linear field
  ``u(x) = a_v + G_v (x − x_v)`` (in ``v``'s tangent space) is fitted by least
  squares to the fluxes of all facets of ``v``'s star (flux = ``(a + G(m − x_v))·N``
  with ``m`` the facet centroid and ``N`` its area normal: exact for linear
  fields), and ``a_v`` is kept. The map fluxes → vertex vectors is a constant
  sparse matrix (built once). Interpolated piecewise linearly (barycentric)
  inside the containing simplex this is a second-order accurate velocity
  field (measured RMS orders 2.06, 1.99 on a disc at h = 0.1, 0.05, 0.025 in
  ``tests/solvers/test_fluid_advection.py``), unlike the first-order
  piecewise-constant Whitney field; the fitted gradients ``G_v`` give the
  optional gradient-corrected interpolation of :func:`interpolate_vertex_field`.
* :func:`backtrace` — RK2 / RK3 / RK4 backtracking of points through a
  velocity field frozen over the step (``x ← x − ∫ u``), with sub-steps and a
  projection hook (wrap on a torus, closest point on a surface / domain).
* :func:`loop_circulation` — Gauss–Legendre circulation of a velocity field
  along closed polylines (Kelvin checks).

Units: positions in metres, velocities m/s, fluxes m²/s (2D: m²/s through an
edge per unit depth; 3D: m³/s through a face).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

__all__ = [
    "SimplexLocator",
    "barycentric_frames",
    "closest_point_on_segments",
    "closest_point_on_triangles",
    "boundary_facets",
    "vertex_velocity_matrix",
    "ring_pairs",
    "triangle_flux_normals",
    "tet_flux_normals",
    "tangent_bases",
    "interpolate_vertex_field",
    "backtrace",
    "loop_circulation",
    "gauss_legendre_segments",
]


# ----------------------------------------------------------------------------
# barycentric coordinates and closest points
# ----------------------------------------------------------------------------


def barycentric_frames(corners: np.ndarray):
    """Precomputed barycentric maps of simplices ``corners`` ``(m, k+1, 3)``.

    Returns ``(origin (m, 3), grads (m, k, 3))`` with
    ``λ_j = grads[:, j-1] · (x − origin)`` for ``j = 1..k`` and
    ``λ_0 = 1 − Σ λ_j``. For triangles in 3D the gradients are tangent, so
    points off the plane are projected orthogonally onto it.
    """
    p = np.asarray(corners, dtype=float)
    E = np.swapaxes(p[:, 1:] - p[:, :1], 1, 2)  # (m, 3, k)
    gram = np.einsum("mdi,mdj->mij", E, E)
    grads = np.linalg.solve(gram, np.swapaxes(E, 1, 2))  # (m, k, 3)
    return p[:, 0].copy(), grads


def _bary(origin, grads, simplex, points):
    lam = np.einsum("mkd,md->mk", grads[simplex], points - origin[simplex])
    return np.concatenate([1.0 - lam.sum(axis=1, keepdims=True), lam], axis=1)


def closest_point_on_segments(p: np.ndarray, a: np.ndarray, b: np.ndarray):
    """Closest points ``(m, 3)`` on segments ``a``–``b`` to ``p`` (all ``(m, 3)``) and the parameter ``t (m,)``."""
    ab = b - a
    denom = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / denom, 0.0, 1.0)
    return a + t[:, None] * ab, t


def closest_point_on_triangles(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray):
    """Closest points ``(m, 3)`` on triangles ``abc`` to points ``p`` and their barycentric coordinates ``(m, 3)``.

    Vectorised region test (Voronoi regions of vertices, edges, face) of the
    standard closest-point-on-triangle algorithm.
    """
    ab, ac, ap = b - a, c - a, p - a
    d1 = np.einsum("ij,ij->i", ab, ap)
    d2 = np.einsum("ij,ij->i", ac, ap)
    bp = p - b
    d3 = np.einsum("ij,ij->i", ab, bp)
    d4 = np.einsum("ij,ij->i", ac, bp)
    cp = p - c
    d5 = np.einsum("ij,ij->i", ab, cp)
    d6 = np.einsum("ij,ij->i", ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    m = len(p)
    bary = np.zeros((m, 3))
    done = np.zeros(m, dtype=bool)

    def put(mask, l0, l1, l2):
        nonlocal done
        mask = mask & ~done
        bary[mask, 0] = l0[mask] if np.ndim(l0) else l0
        bary[mask, 1] = l1[mask] if np.ndim(l1) else l1
        bary[mask, 2] = l2[mask] if np.ndim(l2) else l2
        done |= mask

    with np.errstate(divide="ignore", invalid="ignore"):
        put((d1 <= 0) & (d2 <= 0), 1.0, 0.0, 0.0)
        put((d3 >= 0) & (d4 <= d3), 0.0, 1.0, 0.0)
        v = d1 / (d1 - d3)
        put((vc <= 0) & (d1 >= 0) & (d3 <= 0), 1 - v, v, 0.0)
        put((d6 >= 0) & (d5 <= d6), 0.0, 0.0, 1.0)
        w = d2 / (d2 - d6)
        put((vb <= 0) & (d2 >= 0) & (d6 <= 0), 1 - w, 0.0, w)
        w2 = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        put((va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0), 0.0, 1 - w2, w2)
        den = 1.0 / (va + vb + vc)
        vv, ww = vb * den, vc * den
        put(np.ones(m, dtype=bool), 1 - vv - ww, vv, ww)
    bary = np.nan_to_num(bary)
    q = bary[:, :1] * a + bary[:, 1:2] * b + bary[:, 2:] * c
    return q, bary


def boundary_facets(simplices: np.ndarray):
    """Boundary facets of a pure simplicial complex ``simplices`` ``(m, k+1)``.

    Returns ``(facets (nb, k), owner (nb,), local (nb,))``: vertex ids of each
    facet lying in exactly one simplex, that simplex and the local index of
    the vertex opposite the facet.
    """
    s = np.asarray(simplices, dtype=np.int64)
    m, k1 = s.shape
    faces = np.concatenate([np.delete(s, j, axis=1) for j in range(k1)])
    owner = np.tile(np.arange(m), k1)
    local = np.repeat(np.arange(k1), m)
    key = np.sort(faces, axis=1)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    once = cnt[inv] == 1
    return faces[once], owner[once], local[once]


def simplex_neighbors(simplices: np.ndarray) -> np.ndarray:
    """``(m, k+1)`` index of the simplex sharing the facet opposite local corner ``j`` (−1 on the boundary)."""
    s = np.asarray(simplices, dtype=np.int64)
    m, k1 = s.shape
    faces = np.sort(np.concatenate([np.delete(s, j, axis=1) for j in range(k1)]), axis=1)
    owner = np.tile(np.arange(m), k1)
    local = np.repeat(np.arange(k1), m)
    _, inv = np.unique(faces, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    order = np.argsort(inv, kind="stable")
    si = inv[order]
    pair = np.flatnonzero(si[1:] == si[:-1])  # consecutive entries with the same facet: the two sides
    a, b = order[pair], order[pair + 1]
    out = np.full((m, k1), -1, dtype=np.int64)
    out[owner[a], local[a]] = owner[b]
    out[owner[b], local[b]] = owner[a]
    return out


# ----------------------------------------------------------------------------
# point location
# ----------------------------------------------------------------------------


class SimplexLocator:
    """Locate points in a mesh of simplices (triangles or tets) given by corner positions.

    Parameters
    ----------
    corners : (m, k+1, 3) float — corner positions of every simplex (for a
        periodic torus: the unwrapped corners of each face).
    simplices : (m, k+1) int, optional — vertex ids of the corners; needed to
        find the boundary (clamping). Without it no clamping is done.
    surface : bool — ``True`` for a triangle surface embedded in 3D (curved or
        not): :meth:`locate` returns the closest point on the mesh. ``False``
        (default): a planar triangle mesh (z = 0) or a tet mesh; points
        outside are clamped to the closest boundary point.
    period : (2,) or (3,) float, optional — a periodic box ``[0, L)``; points
        are wrapped and tried in the neighbouring images.

    :meth:`locate` returns ``(simplex (p,), bary (p, k+1), position (p, 3),
    inside (p,))``: the containing (or closest) simplex, barycentric
    coordinates of the (clamped) position, that position and whether the
    input point was inside. The simplices of the last query with as many
    points are tried first (backtracking moves points a little per stage;
    one hint is kept per point count, so interleaved queries of dual points
    and vertices keep theirs); on planar and tet meshes the points that left
    their hint then walk across the facet of their most negative barycentric
    coordinate (up to 4 steps, :func:`simplex_neighbors`) — a point that
    walks out through the boundary gets one centroid-tree test and is
    otherwise clamped — and only the rest go to the centroid tree. Measured
    on the 3.7K-triangle Kármán channel: 0.45 → 0.065 s per fluid step.
    """

    def __init__(self, corners, simplices=None, *, surface: bool = False, period=None, candidates: int = 8):
        self.corners = np.asarray(corners, dtype=float)
        if self.corners.ndim != 3 or self.corners.shape[2] != 3 or self.corners.shape[1] not in (3, 4):
            raise ValueError("corners must be (m, 3, 3) triangles or (m, 4, 3) tets")
        self.k = self.corners.shape[1] - 1
        self.surface = bool(surface)
        self.origin, self.grads = barycentric_frames(self.corners)
        self.centroids = self.corners.mean(axis=1)
        self.tree = cKDTree(self.centroids)
        self.candidates = int(candidates)
        self.period = None if period is None else np.asarray(period, dtype=float)
        edge = np.linalg.norm(self.corners[:, 1] - self.corners[:, 0], axis=1)
        self.scale = float(np.mean(edge))
        self.tolerance = 1e-10
        self._boundary = None
        self._last = None  # simplices of the previous query (a hint when the next has as many points)
        self._hints = {}  # simplices of the last queries, by their number of points
        self.neighbors = None  # (m, k+1) simplex across the facet opposite local corner j (−1: boundary)
        if simplices is not None and not self.surface and self.period is None:
            self.neighbors = simplex_neighbors(simplices)
        if simplices is not None and not self.surface:
            facets, owner, local = boundary_facets(simplices)
            if len(facets):
                cols = np.array([np.delete(np.arange(self.k + 1), j) for j in range(self.k + 1)])[local]
                fc = self.corners[owner[:, None], cols]  # (nb, k, 3) facet corners
                self._boundary = (fc, owner, cols, cKDTree(fc.mean(axis=1)))

    # ------------------------------------------------------------ helpers
    def _test(self, points, cand):
        """Best candidate per point among ``cand`` ``(p, c)``: returns simplex, bary, score."""
        p, c = cand.shape
        flat = cand.ravel()
        pts = np.repeat(points, c, axis=0)
        lam = _bary(self.origin, self.grads, flat, pts)
        score = lam.min(axis=1)  # >= 0 inside
        if self.surface:
            # distance from the point to the (projected) plane point, inside candidates only
            q = np.einsum("mk,mkd->md", lam, self.corners[flat])
            dist = np.linalg.norm(q - pts, axis=1)
            score = np.where(score >= -self.tolerance, -dist, -np.inf)
        score = score.reshape(p, c)
        best = np.argmax(score, axis=1)
        rows = np.arange(p)
        return cand[rows, best], lam.reshape(p, c, -1)[rows, best], score[rows, best]

    def _query(self, points, n):
        n = min(n, len(self.centroids))
        _, cand = self.tree.query(points, k=n)
        return cand.reshape(len(points), n)

    def _wrap(self, points):
        out = points.copy()
        d = len(self.period)
        out[:, :d] = np.mod(out[:, :d], self.period)
        return out

    # -------------------------------------------------------------- locate
    def locate(self, points):
        pts = np.array(points, dtype=float, copy=True).reshape(-1, 3)
        if self.period is not None:
            pts = self._wrap(pts)
        n = len(pts)
        simplex = np.zeros(n, dtype=np.int64)
        bary = np.zeros((n, self.k + 1))
        inside = np.zeros(n, dtype=bool)
        position = pts.copy()
        todo = np.arange(n)
        if self.surface:
            return self._locate_surface(pts)
        hint = self._hints.get(n)
        if hint is not None:  # points usually move little between queries: try the previous simplices first
            lam = _bary(self.origin, self.grads, hint, pts)
            ok = lam.min(axis=1) >= -self.tolerance
            simplex[ok], bary[ok], inside[ok] = hint[ok], lam[ok], True
            todo = todo[~ok]
            if len(todo) and self.neighbors is not None:  # then walk across the most negative facet
                cur, lt = hint[todo], lam[todo]
                walked_out = np.zeros(n, dtype=bool)
                for _ in range(4):
                    nb = self.neighbors[cur, np.argmin(lt, axis=1)]
                    go = nb >= 0
                    walked_out[todo[~go]] = True  # left through a boundary facet: most likely outside
                    if not go.any():
                        todo = todo[:0]
                        break
                    todo, cur, nb = todo[go], cur[go], nb[go]
                    lt = _bary(self.origin, self.grads, nb, pts[todo])
                    cur = nb
                    ok = lt.min(axis=1) >= -self.tolerance
                    simplex[todo[ok]], bary[todo[ok]], inside[todo[ok]] = cur[ok], lt[ok], True
                    todo, cur, lt = todo[~ok], cur[~ok], lt[~ok]
                    if not len(todo):
                        break
                # what is left (outside, or far) goes to the tree
                rest = np.zeros(n, dtype=bool)
                rest[todo] = True
                out = np.flatnonzero(walked_out & ~inside)
                if len(out):  # one cheap tree test (a concave boundary may hide the point), else clamp
                    s_, lam_, score_ = self._test(pts[out], self._query(pts[out], self.candidates))
                    ok_ = score_ >= -self.tolerance
                    simplex[out[ok_]], bary[out[ok_]], inside[out[ok_]] = s_[ok_], lam_[ok_], True
                    if np.any(~ok_):
                        self._clamp(pts, out[~ok_], simplex, bary, position)
                        done = np.zeros(n, dtype=bool)
                        done[out[~ok_]] = True
                        rest &= ~done
                todo = np.flatnonzero(rest & ~inside)
        for ncand in (self.candidates, 4 * self.candidates, 24 * self.candidates):
            if not len(todo):
                break
            s, lam, score = self._test(pts[todo], self._query(pts[todo], ncand))
            ok = score >= -self.tolerance
            simplex[todo[ok]] = s[ok]
            bary[todo[ok]] = lam[ok]
            inside[todo[ok]] = True
            todo = todo[~ok]
            if self.period is not None and len(todo):
                todo = self._try_images(pts, todo, simplex, bary, inside, position, ncand)
        if len(todo):
            self._clamp(pts, todo, simplex, bary, position)
        self._last = simplex.copy()
        if n not in self._hints and len(self._hints) >= 6:
            self._hints.pop(next(iter(self._hints)))
        self._hints[n] = self._last
        return simplex, bary, position, inside

    def _try_images(self, pts, todo, simplex, bary, inside, position, ncand):
        d = len(self.period)
        shifts = np.array(np.meshgrid(*[[-1, 0, 1]] * d, indexing="ij")).reshape(d, -1).T
        shifts = shifts[np.any(shifts != 0, axis=1)]
        for sh in shifts:
            if not len(todo):
                break
            q = pts[todo].copy()
            q[:, :d] += sh * self.period
            s, lam, score = self._test(q, self._query(q, ncand))
            ok = score >= -self.tolerance
            idx = todo[ok]
            simplex[idx], bary[idx], inside[idx] = s[ok], lam[ok], True
            position[idx] = q[ok]
            todo = todo[~ok]
        return todo

    def _clamp(self, pts, todo, simplex, bary, position):
        """Closest boundary point for points outside (or, without a boundary, the best-scoring candidate)."""
        q = pts[todo]
        if self._boundary is None:
            s, lam, _ = self._test(q, self._query(q, 24 * self.candidates))
            lam = np.clip(lam, 0.0, None)
            lam /= lam.sum(axis=1, keepdims=True)
            simplex[todo], bary[todo] = s, lam
            position[todo] = np.einsum("mk,mkd->md", lam, self.corners[s])
            return
        fc, owner, cols, tree = self._boundary
        nc = min(8, len(fc))
        _, cand = tree.query(q, k=nc)
        cand = cand.reshape(len(q), nc)
        best_d = np.full(len(q), np.inf)
        best_q = np.zeros_like(q)
        best_f = np.zeros(len(q), dtype=np.int64)
        best_w = np.zeros((len(q), self.k))
        for j in range(nc):
            f = cand[:, j]
            c = fc[f]
            if self.k == 2:
                cp, t = closest_point_on_segments(q, c[:, 0], c[:, 1])
                w = np.stack([1 - t, t], axis=1)
            else:
                cp, w = closest_point_on_triangles(q, c[:, 0], c[:, 1], c[:, 2])
            dist = np.linalg.norm(cp - q, axis=1)
            better = dist < best_d
            best_d[better], best_q[better], best_f[better], best_w[better] = dist[better], cp[better], f[better], w[better]
        lam = np.zeros((len(q), self.k + 1))
        rows = np.arange(len(q))
        for j in range(self.k):
            lam[rows, cols[best_f, j]] = best_w[:, j]
        simplex[todo] = owner[best_f]
        bary[todo] = lam
        position[todo] = best_q

    def _locate_surface(self, pts):
        """Closest point on a triangle surface in 3D (candidates from the centroid tree)."""
        n = len(pts)
        best_d = np.full(n, np.inf)
        best_q = np.zeros_like(pts)
        best_s = np.zeros(n, dtype=np.int64)
        best_w = np.zeros((n, 3))
        todo = np.arange(n)
        hint = self._last if (self._last is not None and len(self._last) == n) else None
        if hint is not None:
            # a point whose projection falls inside its previous triangle, close to its plane, is taken there
            lam = _bary(self.origin, self.grads, hint, pts)
            q = np.einsum("mk,mkd->md", lam, self.corners[hint])
            dist = np.linalg.norm(q - pts, axis=1)
            ok = (lam.min(axis=1) >= -self.tolerance) & (dist <= 0.05 * self.scale)
            best_d[ok], best_q[ok], best_s[ok], best_w[ok] = dist[ok], q[ok], hint[ok], lam[ok]
            todo = np.flatnonzero(~ok)
        if len(todo):  # cheap pass: nearest centroids, projection inside a triangle close to its plane
            s, lam, score = self._test(pts[todo], self._query(pts[todo], self.candidates))
            ok = score >= -0.05 * self.scale
            idx = todo[ok]
            best_s[idx], best_w[idx], best_d[idx] = s[ok], lam[ok], -score[ok]
            best_q[idx] = np.einsum("mk,mkd->md", lam[ok], self.corners[s[ok]])
            todo = todo[~ok]
        if len(todo):
            p = pts[todo]
            ncand = min(max(self.candidates, 12), len(self.centroids))
            cand = self._query(p, ncand)
            bd = np.full(len(todo), np.inf)
            bq = np.zeros_like(p)
            bs = np.zeros(len(todo), dtype=np.int64)
            bw = np.zeros((len(todo), 3))
            for j in range(ncand):
                s = cand[:, j]
                c = self.corners[s]
                cp, w = closest_point_on_triangles(p, c[:, 0], c[:, 1], c[:, 2])
                dist = np.linalg.norm(cp - p, axis=1)
                better = dist < bd - 1e-15
                bd[better], bq[better], bs[better], bw[better] = dist[better], cp[better], s[better], w[better]
            best_d[todo], best_q[todo], best_s[todo], best_w[todo] = bd, bq, bs, bw
        self._last = best_s.copy()
        inside = best_d <= 1e-9 * self.scale
        return best_s, best_w, best_q, inside


# ----------------------------------------------------------------------------
# velocity reconstruction from fluxes
# ----------------------------------------------------------------------------


def tangent_bases(normals: np.ndarray) -> np.ndarray:
    """Orthonormal tangent bases ``(n, 2, 3)`` orthogonal to unit ``normals`` ``(n, 3)``."""
    nrm = np.asarray(normals, dtype=float)
    nrm = nrm / np.linalg.norm(nrm, axis=1, keepdims=True)
    helper = np.where(np.abs(nrm[:, [0]]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    t1 = np.cross(nrm, helper)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(nrm, t1)
    return np.stack([t1, t2], axis=1)


def triangle_flux_normals(corners: np.ndarray, orientation: np.ndarray) -> np.ndarray:
    """Area normals ``(F, 3, 3)`` of the edges of triangles, for edge fluxes.

    ``corners`` ``(F, 3, 3)`` in *sorted* vertex order (``solvers.dec.whitney.simplex_corners``),
    ``orientation`` ``(F,)`` the complex's ±1 winding of the sorted order.
    Local edge ``j`` is the one opposite sorted corner ``j`` (DEC's
    ``face_index(2)`` order), directed from its lower to its higher corner.
    Returned ``N = (x_b − x_a) × n`` with ``n`` the unit normal of the
    winding: the flux convention of ``solvers.dec.whitney.triangle_vectors_from_fluxes``
    (positive to the right of the edge direction), ``|N|`` = edge length.
    """
    c = np.asarray(corners, dtype=float)
    n = np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    n *= np.asarray(orientation, dtype=float)[:, None]
    pairs = [(1, 2), (0, 2), (0, 1)]  # edge opposite sorted corner j
    return np.stack([np.cross(c[:, b] - c[:, a], n) for a, b in pairs], axis=1)


def tet_flux_normals(corners: np.ndarray) -> np.ndarray:
    """Area normals ``(T, 4, 3)`` of the faces of tets (sorted corners), for face fluxes.

    Local face ``j`` is the one opposite sorted corner ``j`` (DEC's
    ``face_index(3)`` order), oriented by the right-hand rule of its sorted
    corners (DEC's positive orientation of triangles): ``N = ½ (p1 − p0) × (p2 − p0)``.
    """
    c = np.asarray(corners, dtype=float)
    out = []
    for j in range(4):
        f = [i for i in range(4) if i != j]
        out.append(0.5 * np.cross(c[:, f[1]] - c[:, f[0]], c[:, f[2]] - c[:, f[0]]))
    return np.stack(out, axis=1)


def vertex_velocity_matrix(corners, simplices, facet_ids, facet_normals, n_vertices: int, n_facets: int,
                           bases=None, ridge: float = 1e-9, extra_pairs=None, vertex_positions=None,
                           return_gradient: bool = False):
    """Sparse map ``(3V, n_facets)`` from facet fluxes to one velocity per vertex (least-squares linear fit).

    For each vertex ``v`` and each simplex ``t`` of its star and each facet
    ``σ`` of ``t`` (facet ``j`` opposite local corner ``j``) the row
    ``(a + G (m_σ − x_v)) · N_σ = U_σ`` is imposed in least squares, with
    ``m_σ`` the facet centroid and ``N_σ`` its area normal *in t's corner
    frame* (so periodic tori need no unwrapping); ``a`` (``d`` numbers) and
    ``G`` (``d×d``) are expressed in ``v``'s tangent basis ``bases[v]``
    ``(V, d, 3)`` (default: the identity of ``R³`` for tets, ``x, y`` for
    planar triangles). A tiny ridge ``ridge · h²|G|²`` makes stars with few
    facets (corners of the boundary) solvable. The vertex velocity is
    ``basesᵀ a`` (3D world vector); the result ``R`` satisfies
    ``(R @ U).reshape(V, 3)`` = vertex velocities. Exact for linear fields
    (centroid rule), hence second order when interpolated linearly.
    With ``return_gradient=True`` also the map ``(9V, n_facets)`` to the
    fitted gradients, ``(RG @ U).reshape(V, 3, 3)`` = ``∂u_a/∂x_b`` in world
    coordinates (tangential), as used by :func:`interpolate_vertex_field`.

    Parameters
    ----------
    corners : (m, k+1, 3) corner positions of every top simplex.
    simplices : (m, k+1) vertex ids of those corners.
    facet_ids : (m, k+1) global index of the facet opposite local corner j.
    facet_normals : (m, k+1, 3) area normals oriented like the global flux.
    extra_pairs : optional ``(vertex ids (q,), simplex ids (q,))`` — more
        simplices to fit at a vertex (e.g. the 2-ring of boundary vertices,
        whose stars alone leave ``G`` undetermined); needs ``vertex_positions``
        ``(V, 3)`` in the same frame as those simplices' corners.
    """
    c = np.asarray(corners, dtype=float)
    s = np.asarray(simplices, dtype=np.int64)
    m, k1 = s.shape
    k = k1 - 1
    if bases is None:
        bases = np.broadcast_to(np.eye(3)[:k], (n_vertices, k, 3))
    bases = np.asarray(bases, dtype=float)
    d = bases.shape[1]
    nunk = d + d * d
    centroids = np.stack([np.delete(c, j, axis=1).mean(axis=1) for j in range(k1)], axis=1)  # (m, k1, 3)
    # rows: (simplex t, corner i -> vertex v, facet j)
    t_idx = np.repeat(np.arange(m), k1 * k1)
    i_idx = np.tile(np.repeat(np.arange(k1), k1), m)
    j_idx = np.tile(np.arange(k1), m * k1)
    v = s[t_idx, i_idx]
    origin = c[t_idx, i_idx]
    if extra_pairs is not None and len(extra_pairs[0]):
        ev, et = (np.asarray(a, dtype=np.int64) for a in extra_pairs)
        ev = np.repeat(ev, k1)
        et_r = np.repeat(et, k1)
        ej = np.tile(np.arange(k1), len(et))
        v = np.concatenate([v, ev])
        t_idx = np.concatenate([t_idx, et_r])
        j_idx = np.concatenate([j_idx, ej])
        origin = np.concatenate([origin, np.asarray(vertex_positions, dtype=float)[ev]])
    B = bases[v]  # (r, d, 3)
    N = facet_normals[t_idx, j_idx]
    r = centroids[t_idx, j_idx] - origin
    h = np.sqrt(np.einsum("ij,ij->i", r, r)).mean() if len(r) else 1.0
    Nt = np.einsum("rdk,rk->rd", B, N)  # (r, d)
    rt = np.einsum("rdk,rk->rd", B, r) / h  # scaled for conditioning
    A = np.concatenate([Nt, (Nt[:, :, None] * rt[:, None, :]).reshape(len(v), d * d)], axis=1)  # (r, nunk)
    # normal matrices per vertex
    AtA = np.zeros((n_vertices, nunk, nunk))
    np.add.at(AtA, v, A[:, :, None] * A[:, None, :])
    scale = np.maximum(np.trace(AtA[:, :d, :d], axis1=1, axis2=2) / d, 1e-300)
    reg = np.zeros(nunk)
    reg[d:] = ridge
    AtA += scale[:, None, None] * np.diag(reg)[None]
    used = np.bincount(v, minlength=n_vertices) > 0
    AtA[~used] = np.eye(nunk)
    inv = np.linalg.inv(AtA)  # (V, nunk, nunk)
    # a = inv[:d] @ Aᵀ U  -> coefficient of row r on a: inv[v, :d, :] @ A[r]
    coef = np.einsum("rij,rj->ri", inv[v][:, :d, :], A)  # (r, d)
    world = np.einsum("rd,rdk->rk", coef, B)  # (r, 3)
    rows = (3 * v[:, None] + np.arange(3)[None, :]).ravel()
    facet = facet_ids[t_idx, j_idx]
    cols = np.repeat(facet, 3)
    R = sp.csr_matrix((world.ravel(), (rows, cols)), shape=(3 * n_vertices, n_facets))
    if not return_gradient:
        return R
    gcoef = np.einsum("rij,rj->ri", inv[v][:, d:, :], A).reshape(len(v), d, d) / h  # tangent-frame gradient
    gworld = np.einsum("rak,rab,rbl->rkl", B, gcoef, B)  # (r, 3, 3): Bᵀ G B
    grows = (9 * v[:, None] + np.arange(9)[None, :]).ravel()
    RG = sp.csr_matrix((gworld.reshape(-1), (grows, np.repeat(facet, 9))), shape=(9 * n_vertices, n_facets))
    return R, RG


def ring_pairs(simplices: np.ndarray, n_vertices: int, vertices) -> tuple:
    """``(vertex ids, simplex ids)`` of the simplices in the 2-ring but not the star of each of ``vertices``.

    The extra simplices :func:`vertex_velocity_matrix` fits at boundary
    vertices (whose own star is too small to determine a linear field).
    """
    s = np.asarray(simplices, dtype=np.int64)
    m, k1 = s.shape
    nv = int(n_vertices)
    vf = sp.csr_matrix((np.ones(m * k1), (s.ravel(), np.repeat(np.arange(m), k1))), shape=(nv, m))
    sel = np.zeros(nv)
    sel[np.asarray(vertices, dtype=np.int64)] = 1.0
    adj = (vf @ vf.T).tocsr()  # vertex-vertex through common simplices (incl. itself)
    two = (sp.diags(sel) @ adj @ vf).tocoo()
    own = (sp.diags(sel) @ vf).tocsr()
    keep = np.asarray(own[two.row, two.col]).ravel() == 0
    return two.row[keep], two.col[keep]


def interpolate_vertex_field(values: np.ndarray, simplices: np.ndarray, simplex: np.ndarray, bary: np.ndarray,
                             gradients=None, corners=None):
    """Interpolate per-vertex values ``(V,)`` or ``(V, c)`` at located points (``simplex (p,)``, ``bary (p, k+1)``).

    Without ``gradients``: barycentric (piecewise linear), error
    ``½ Σ λ_i (x_i − x)ᵀ H (x_i − x)`` for a field with Hessian ``H``.
    With per-vertex ``gradients`` ``(V, c, 3)`` (and the simplices'
    ``corners`` ``(m, k+1, 3)`` in the frame the gradients act in):
    ``Σ λ_i (f_i + ½ ∇f_i · (x − x_i))`` — the mean of the linear interpolant
    and of the blend of the local linear fits, whose Hessian error terms
    cancel (third order for exact values and gradients; with the
    least-squares values and gradients of :func:`vertex_velocity_matrix`
    the measured order stays 2, with a 1.5× smaller constant and, in the
    fluid, far less drift of a steady vortex than the linear interpolant).
    Continuous across faces (the correction vanishes with λ_i).
    """
    vals = np.asarray(values)
    idx = np.asarray(simplices)[simplex]  # (p, k+1)
    if vals.ndim == 1:
        out = np.einsum("pk,pk->p", vals[idx], bary)
    else:
        out = np.einsum("pkc,pk->pc", vals[idx], bary)
    if gradients is not None:
        c = np.asarray(corners)[simplex]  # (p, k+1, 3)
        x = np.einsum("pk,pkd->pd", bary, c)
        rel = x[:, None, :] - c  # (p, k+1, 3)
        g = np.asarray(gradients)[idx]  # (p, k+1, c, 3)
        out = out + 0.5 * np.einsum("pk,pkcd,pkd->pc", bary, g, rel)
    return out


# ----------------------------------------------------------------------------
# time integration and circulation
# ----------------------------------------------------------------------------

_RK = {
    2: ([[], [0.5]], [0.0, 1.0]),  # midpoint
    3: ([[], [0.5], [-1.0, 2.0]], [1 / 6, 2 / 3, 1 / 6]),  # Kutta's third order
    4: ([[], [0.5], [0.0, 0.5], [0.0, 0.0, 1.0]], [1 / 6, 1 / 3, 1 / 3, 1 / 6]),
}


def backtrace(points, velocity_at, dt: float, *, order: int = 3, substeps: int = 1, project=None):
    """Backtrack points through a velocity field frozen over the step: ``x(t−dt)`` from ``x(t)``.

    Integrates ``dx/ds = −u(x)`` over ``dt`` with an explicit Runge–Kutta
    method of ``order`` 2 (midpoint), 3 (Kutta) or 4 (classical) in
    ``substeps`` equal sub-steps. ``velocity_at(points (p, 3)) -> (p, 3)``.
    ``project(points) -> points`` is applied to the result of every
    sub-step (closest point on a surface, clamping into a domain); the
    intermediate Runge–Kutta stages rely on ``velocity_at`` accepting points
    slightly off the domain (the locators clamp them); on a periodic box
    pass a ``velocity_at`` that wraps internally and no projection, so the
    result stays unwrapped (displacements are then exact differences).
    Returns ``(p, 3)``.
    """
    if order not in _RK:
        raise ValueError("order must be 2, 3 or 4")
    a, b = _RK[order]
    x = np.array(points, dtype=float, copy=True)
    h = -float(dt) / int(substeps)
    proj = project if project is not None else (lambda y: y)
    for _ in range(int(substeps)):
        ks = []
        for i in range(len(b)):
            y = x
            for aij, kj in zip(a[i], ks):
                if aij:
                    y = y + (h * aij) * kj
            ks.append(velocity_at(y))
        x = proj(x + h * sum(bi * ki for bi, ki in zip(b, ks)))
    return x


def gauss_legendre_segments(p0: np.ndarray, p1: np.ndarray, n: int = 4):
    """Gauss–Legendre points ``(s, n, 3)`` and weights ``(n,)`` on segments ``p0 → p1`` (weights sum to 1)."""
    x, w = np.polynomial.legendre.leggauss(int(n))
    t = 0.5 * (x + 1.0)
    pts = p0[:, None, :] + t[None, :, None] * (p1 - p0)[:, None, :]
    return pts, 0.5 * w


def loop_circulation(loops, velocity_at, n_gauss: int = 4) -> np.ndarray:
    """Circulation ``∮ u · dl`` around closed polylines with Gauss–Legendre quadrature per segment.

    ``loops``: ``(L, P, 3)`` array of ``L`` closed loops of ``P`` points each
    (the last point connects back to the first) or a single ``(P, 3)`` loop.
    Returns ``(L,)`` (or a float for a single loop). Exact for fields that are
    polynomial of degree ``2 n_gauss − 1`` along each segment.
    """
    arr = np.asarray(loops, dtype=float)
    single = arr.ndim == 2
    if single:
        arr = arr[None]
    L, P, _ = arr.shape
    p0 = arr.reshape(-1, 3)
    p1 = np.roll(arr, -1, axis=1).reshape(-1, 3)
    pts, w = gauss_legendre_segments(p0, p1, n_gauss)
    u = velocity_at(pts.reshape(-1, 3)).reshape(len(p0), n_gauss, 3)
    seg = np.einsum("snk,n,sk->s", u, w, p1 - p0)
    out = seg.reshape(L, P).sum(axis=1)
    return float(out[0]) if single else out
