"""Repair of original triangles that flip or collapse after a Ptolemy-flipped layout.

The flat metric found with Ptolemy flips is realised exactly by the intrinsic
(Delaunay) triangulation; the original triangles, drawn with straight edges
between the laid-out vertices, are only guaranteed valid on the common
refinement (Gillespie–Springborn–Crane 2021). Where an original triangle
flips or collapses, this step moves the vertices near it — off the exact
conformal solution: first each vertex of a bad triangle (then also their
neighbours, up to two rings) is projected into the kernel of its star, the
region where all its triangles are counter-clockwise with a small margin;
if that is not enough, a local Tutte-style re-solve with Floater's mean-value
weights from the 3D triangles (positive, so each moved vertex goes into the
interior of its neighbours' polygon) over growing regions (1, 2, 4, … rings),
holding every other vertex fixed, until no triangle of the island is bad.
If even the whole interior does not suffice, the island falls back to a Tutte
embedding with its boundary on a circle (Floater 1997: injective), which is
reported.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..geometry import corner_angles
from .topology import boundary_halfedges, boundary_loops

__all__ = ["RepairReport", "bad_triangles", "repair_uv", "mean_value_weights"]


@dataclass
class RepairReport:
    """bad_before / bad_after triangles, vertices moved, rings used (-1: circle fallback), max displacement (UV units)."""

    bad_before: int = 0
    bad_after: int = 0
    moved_vertices: int = 0
    rings: int = 0
    fallback: bool = False
    max_displacement: float = 0.0

    def describe(self) -> str:
        if self.bad_before == 0:
            return ""
        how = "a circle-boundary Tutte fallback" if self.fallback else f"{self.rings}-ring neighbourhoods"
        return (f"repaired {self.bad_before} flipped/zero-area triangles by moving {self.moved_vertices} vertices "
                f"({how}); {self.bad_after} left")


def bad_triangles(faces: np.ndarray, z: np.ndarray, rel_tol: float = 1e-12) -> np.ndarray:
    """Triangles with signed UV area ``≤ rel_tol · d²`` (``d`` the bounding-box diagonal): ``(m,)`` bool.

    ``z`` ``(n,)`` complex vertex positions; the layout is counter-clockwise.
    """
    a = z[faces]
    area2 = np.imag(np.conj(a[:, 1] - a[:, 0]) * (a[:, 2] - a[:, 0]))
    ext = np.ptp(z.real) ** 2 + np.ptp(z.imag) ** 2 if len(z) else 0.0
    return area2 <= rel_tol * ext


def mean_value_weights(vertices: np.ndarray, faces: np.ndarray) -> sp.csr_matrix:
    """Floater's mean-value weights ``w_ij = (tan(δ/2) + tan(γ/2)) / |p_i − p_j|`` ``(n, n)``, positive.

    ``δ, γ`` are the angles at ``i`` of the two triangles on edge ``ij`` (one on
    the boundary). Row ``i`` holds the weights of ``i``'s neighbours.
    """
    n = len(vertices)
    ang = corner_angles(vertices, faces)
    t = np.tan(0.5 * ang)  # (m, 3) at corner k
    rows, cols, vals = [], [], []
    for k in range(3):  # the two edges at corner k: to k+1 and to k+2 (three fixed passes)
        i = faces[:, k]
        for kk in ((k + 1) % 3, (k + 2) % 3):
            j = faces[:, kk]
            length = np.linalg.norm(vertices[i] - vertices[j], axis=1)
            rows.append(i)
            cols.append(j)
            vals.append(t[:, k] / np.maximum(length, 1e-300))
    return sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)).tocsr()


def _solve_region(W: sp.csr_matrix, z: np.ndarray, free: np.ndarray) -> np.ndarray:
    """Positions with each free vertex at the weighted mean of its neighbours (the rest fixed)."""
    n = len(z)
    fidx = np.flatnonzero(free)
    D = np.asarray(W.sum(axis=1)).ravel()
    A = (sp.diags(D) - W).tocsr()
    Aff = A[fidx][:, fidx].tocsc()
    fixed_idx = np.flatnonzero(~free)
    rhs = -(A[fidx][:, fixed_idx] @ z[fixed_idx])
    out = z.copy()
    out[fidx] = spla.spsolve(Aff, rhs)
    return out


def _kernel_projection(faces: np.ndarray, z: np.ndarray, movable: np.ndarray, iterations: int = 300,
                       margin: float = 1e-3) -> np.ndarray:
    """Move the ``movable`` vertices into the kernels of their stars (all others fixed).

    For a vertex ``m`` each incident triangle ``(m, a, b)`` asks ``m`` to lie at
    least ``2·margin·|ab|`` to the left of ``a → b`` (counter-clockwise with a
    non-negligible area). Simultaneous projection onto the violated half-planes
    (Cimmino's method), averaged per vertex, converges to a point satisfying all
    of them when the kernel is not empty; vectorised over all corners.
    """
    z = z.copy()
    m_idx = np.flatnonzero(movable[faces.ravel()])
    if len(m_idx) == 0:
        return z
    f, k = m_idx // 3, m_idx % 3
    me = faces[f, k]
    a = faces[f, (k + 1) % 3]
    b = faces[f, (k + 2) % 3]
    for _ in range(iterations):  # fixed number of vectorised sweeps
        ab = z[b] - z[a]
        length = np.abs(ab)
        normal = 1j * ab / np.maximum(length, 1e-300)  # left normal of a → b
        h = np.real(np.conj(normal) * (z[me] - z[a]))
        need = 2 * margin * length - h
        viol = need > 0
        if not viol.any():
            break
        push = np.zeros(len(z), complex)
        cnt = np.zeros(len(z))
        np.add.at(push, me[viol], need[viol] * normal[viol])
        np.add.at(cnt, me[viol], 1.0)
        moved = cnt > 0
        z[moved] += push[moved] / cnt[moved]
    return z


def _rings(adj: sp.csr_matrix, seed: np.ndarray, k: int) -> np.ndarray:
    mask = seed.copy()
    for _ in range(k):  # one ring per step
        mask = mask | (adj @ mask.astype(float) > 0)
    return mask


def repair_uv(vertices: np.ndarray, faces: np.ndarray, z: np.ndarray, *, max_rings: int = 64):
    """Fix flipped / zero-area triangles of one disk island: ``(z_new (n,) complex, RepairReport)``.

    ``vertices (n, 3)`` 3D positions (for the weights), ``faces (m, 3)``,
    ``z (n,)`` laid-out UVs (counter-clockwise). Untouched if nothing is bad.
    """
    bad = bad_triangles(faces, z)
    report = RepairReport(bad_before=int(bad.sum()))
    if not bad.any():
        return z, report
    n = len(z)
    W = mean_value_weights(vertices, faces)
    adj = ((W + W.T) > 0).astype(float).tocsr()
    on_boundary = np.zeros(n, bool)
    on_boundary[boundary_halfedges(faces).ravel()] = True
    # 1) move the vertices of bad triangles into the kernels of their stars, then their neighbours too
    movable = np.zeros(n, bool)
    movable[faces[bad].ravel()] = True
    for rings in range(3):
        z_try = _kernel_projection(faces, z, movable)
        if not bad_triangles(faces, z_try).any():
            report.moved_vertices = int(np.sum(np.abs(z_try - z) > 0))
            report.rings = rings
            report.max_displacement = float(np.abs(z_try - z).max())
            return z_try, report
        movable = _rings(adj, movable, 1)
    # 2) a mean-value (Tutte) re-solve of growing regions
    k = 1
    while k <= max_rings:
        seed = np.zeros(n, bool)
        seed[faces[bad].ravel()] = True
        region = _rings(adj, seed, k)
        # boundary vertices move only when they belong to a bad triangle
        free = region & (~on_boundary | seed)
        if free.all():
            free = free & ~on_boundary
        if not free.any():
            break
        z_try = _solve_region(W, z, free)
        bad_try = bad_triangles(faces, z_try)
        if not bad_try.any():
            report.moved_vertices = int(free.sum())
            report.rings = k
            report.max_displacement = float(np.abs(z_try - z).max())
            return z_try, report
        if free.sum() >= (~on_boundary).sum():
            break
        k *= 2
    # fallback: Tutte embedding with the boundary on a circle (injective for a disk)
    loop = max(boundary_loops(faces), key=len)
    seg = np.abs(z[np.roll(loop, -1)] - z[loop])
    total = seg.sum()
    ang = 2 * np.pi * np.r_[0.0, np.cumsum(seg)[:-1]] / total
    radius = total / (2 * np.pi)
    centre = z[loop].mean()
    z_fix = z.copy()
    z_fix[loop] = centre + radius * np.exp(1j * ang)
    free = np.ones(n, bool)
    free[loop] = False
    z_new = _solve_region(W, z_fix, free)
    report.fallback = True
    report.rings = -1
    report.moved_vertices = n
    report.bad_after = int(bad_triangles(faces, z_new).sum())
    report.max_displacement = float(np.abs(z_new - z).max())
    return z_new, report
