"""Implicit mean-curvature flow: curvature-driven smoothing baked over time (ch. 3 §1.2).

The surface moves along its mean-curvature normal, ``ẋ = −2 H n = −M⁻¹ L x``
(the L²-gradient flow of area, ch. 3: ``∇Area = L x``). Each step is
backward Euler with the *conformalized* operator of Kazhdan, Solomon and
Ben-Chen (2012): the cotan Laplacian ``L₀`` of the rest shape is kept and only
the mass matrix ``M_t`` (mixed Voronoi areas, lumped) follows the surface,

    (M_t + τ L₀) x_{t+1} = M_t x_t,

which is unconditionally stable and does not develop the cotan singularities
of the plain flow. ``L₀`` is assembled once; only the diagonal changes, so
the SPD system keeps its pattern: its sparse Cholesky analysis (CHOLMOD, from
the shipped cvxopt; :mod:`solvers.sparse_cholesky`) is done once and only the
numeric factorisation is redone per step (SuperLU's LU where CHOLMOD is not
available or a step's matrix is not positive definite).

The step is dimensionless: ``τ = step · h̄²`` with ``h̄`` the rest mean edge
length, so ``step = 1`` smooths features about one edge wide per frame on any
mesh, at any scale.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from . import geometry as geo
from .measures import count_boundary_loops, enclosed_volume
from .mesh_checks import validate_triangle_mesh
from .sparse_cholesky import NotPositiveDefiniteError, SparseCholesky

__all__ = ["CurvatureFlow"]


class CurvatureFlow:
    """Stateful implicit (conformalized) mean-curvature flow.

    Parameters
    ----------
    vertices : ``(n, 3)`` float64 rest positions (metres, object space).
    faces : ``(m, 3)`` int triangles.
    step : dimensionless time step per frame, ``τ = step · h̄²`` (> 0).
    substeps : backward-Euler steps per frame (≥ 1).
    pinned : ``(n,)`` bool, vertices that never move. On open meshes the
        boundary is always pinned (otherwise the boundary shrinks inwards).
    preserve_volume : closed meshes only — rescale about the centroid after
        each step so the enclosed volume stays that of the rest shape
        (relative drift < 1e-12); mean-curvature flow alone shrinks.

    Loose vertices (in no face) never move.
    """

    def __init__(self, vertices, faces, *, step: float = 0.5, substeps: int = 1, pinned=None,
                 preserve_volume: bool = True):
        vertices = np.asarray(vertices, float)
        faces = np.asarray(faces, np.int64)
        self.report = validate_triangle_mesh(vertices, faces)
        if not np.isfinite(step) or step <= 0:
            raise ValueError("the flow step must be a positive number")
        if substeps < 1:
            raise ValueError("substeps must be at least 1")
        self.faces = faces
        self.positions = vertices.copy()
        n = len(vertices)
        self.mean_edge_length = geo.mean_edge_length(vertices, faces)
        self.tau = float(step) * self.mean_edge_length**2
        self.substeps = int(substeps)
        used = np.bincount(faces.ravel(), minlength=n) > 0
        fixed = ~used
        if pinned is not None:
            fixed |= np.asarray(pinned, bool)
        self.closed = count_boundary_loops(faces, n) == 0
        if not self.closed:
            from .curvature import boundary_vertex_mask

            fixed |= boundary_vertex_mask(faces, n)
        self.fixed = fixed
        self.free = np.flatnonzero(~fixed)
        self.preserve_volume = bool(preserve_volume) and self.closed and not fixed[used].any()
        self.rest_volume = enclosed_volume(vertices, faces) if self.closed else None
        L = geo.cotan_laplacian(vertices, faces)
        self._L_ff = L[self.free][:, self.free].tocsc()
        self._L_fc = L[self.free][:, np.flatnonzero(fixed)].tocsc()
        self._cholesky = SparseCholesky()  # analysed on the first step's matrix; every later one has its pattern
        self.frames_done = 0

    def _substep(self):
        x = self.positions
        mass = geo.mixed_voronoi_areas(x, self.faces)
        f = self.free
        A = (sp.diags(mass[f]) + self.tau * self._L_ff).tocsc()
        rhs = mass[f, None] * x[f] - self.tau * (self._L_fc @ x[self.fixed])
        x_new = x.copy()
        if len(f):
            try:
                x_new[f] = self._cholesky.factor(A).solve(rhs)
            except NotPositiveDefiniteError:  # (M_t > 0 and L₀ ⪰ 0: only for a degenerate or non-finite state)
                x_new[f] = spla.splu(A).solve(rhs)
        if self.preserve_volume:
            vol = enclosed_volume(x_new, self.faces)
            if vol > 0:
                c = x_new[f].mean(axis=0)
                x_new[f] = c + (x_new[f] - c) * (self.rest_volume / vol) ** (1.0 / 3.0)
        if not np.isfinite(x_new).all():
            raise FloatingPointError("the flow produced non-finite positions; use a smaller step")
        self.positions = x_new

    def step(self) -> np.ndarray:
        """Advance one frame; returns the new ``(n, 3)`` positions (a copy)."""
        for _ in range(self.substeps):
            self._substep()
        self.frames_done += 1
        return self.positions.copy()

    def iter_frames(self, n_frames: int):
        """Generator of ``n_frames`` successive frames (for the bake runner)."""
        for _ in range(int(n_frames)):
            yield self.step()
