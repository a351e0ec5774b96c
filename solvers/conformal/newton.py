"""Newton's method with a line search for the discrete conformal energy (ch. 10 §3.1).

The unknowns are the log scale factors ``u`` of the *solve vertices*. The
triangulation may be a cut-open copy of the surface (cut to a disk for the
layout) whose vertices map onto the solve vertices through ``vertex_var``
(``(n,)`` int): a vertex split by a layout-only cut keeps one unknown, so the
energy, gradient (eq. 9) and Hessian (eq. 10) are those of the uncut surface:
``g = Pᵀ g_split``, ``H = Pᵀ H_split P`` with the 0/1 matrix ``P``.

Boundary conditions (§4): every solve vertex either has a prescribed angle
sum ``Θ̂`` (2π: flat interior; π: straight boundary; a cone angle) or a fixed
``u`` (0 on the boundary: the natural boundary condition; 0 at a free cone).
Without any fixed vertex the energy is invariant under adding a constant,
which requires Gauss–Bonnet ``Σ Θ̂ = π |T|``; one vertex is then held at 0
and ``u`` is returned with zero mean.

Ptolemy flips (:mod:`.intrinsic`): with ``flips='ALWAYS'`` the triangulation is
kept intrinsically Delaunay for the current metric at every evaluation (C²
convex energy, Gillespie–Springborn–Crane 2021); ``'NEVER'`` is the 2008
method alone; ``'AUTO'`` runs the 2008 method and, if Newton stalls where
triangles leave the triangle inequality, continues with Ptolemy flips of just
those triangles' long edges ("flips on demand"), and falls back to the
Delaunay energy if that does not converge either.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..sparse_cholesky import NotPositiveDefiniteError, SparseCholesky, default_backend
from . import energy as en
from .intrinsic import Triangulation

__all__ = ["ConformalError", "SolveResult", "solve_conformal", "check_gauss_bonnet", "factorize_spd"]

#: a triangle counts as degenerate for the 2008 method when an angle is below this (radians)
MIN_ANGLE = 1e-7
#: flips on demand flip the long edge of triangles with an angle below this (radians)
FEASIBLE_ANGLE = 1e-6
#: at most this many rounds of independent flips after one Newton step
MAX_DEMAND_ROUNDS = 50
#: flips on demand wait until Newton converges or has not halved ‖∇E‖∞ for this many iterations
STALL_ITERATIONS = 6


class ConformalError(ValueError):
    """Raised for a problem the conformal solver cannot pose or solve; the message is for the user."""


@dataclass
class SolveResult:
    """Result of :func:`solve_conformal`.

    u : ``(n_var,)`` log scale factors of the solve vertices.
    triangulation : the triangulation at the solution (Ptolemy-flipped if flips were used).
    iterations : Newton iterations (all phases); grad_inf : ``‖∇E‖∞`` at the end (radians / 2).
    flips : Ptolemy flips applied; used_flips : whether the flip phase ran.
    min_angle : smallest corner angle of the final triangulation (radians).
    factor : ``b ↦ H_FF⁻¹ b`` over the free vertices ``F`` (``~fixed``) with the Hessian of the last
        Newton step (at the iterate before it), or None if no step was taken; greedy cone placement
        reuses it to predict the next cone (:mod:`.cones`).
    """

    u: np.ndarray
    triangulation: Triangulation
    iterations: int
    grad_inf: float
    converged: bool
    flips: int = 0
    used_flips: bool = False
    min_angle: float = 0.0
    energy: float = 0.0
    history: list = field(default_factory=list)
    degenerate_history: list = field(default_factory=list)
    factor: object = None


def check_gauss_bonnet(theta_target: np.ndarray, fixed: np.ndarray, n_faces: int, var_faces_count: np.ndarray):
    """Validate prescribed angle sums; raise :class:`ConformalError` with the numbers if impossible.

    ``0 < Θ̂_i < π · (corners at i)`` for every prescribed vertex, and when no
    ``u`` is fixed, Gauss–Bonnet ``Σ Θ̂ = π |T|`` (ch. 10 §2.1; for a disk this
    is ``Σ κ_boundary + Σ K_interior = 2π``) to 1e-9 relative.
    """
    free = ~fixed
    th = theta_target[free]
    cap = np.pi * var_faces_count[free]
    bad = (th <= 0) | (th >= cap)
    if bad.any():
        i = int(np.flatnonzero(free)[np.flatnonzero(bad)[0]])
        raise ConformalError(
            f"{int(bad.sum())} prescribed angle sums are outside (0, π·corners); e.g. vertex {i}: "
            f"Θ̂ = {theta_target[i]:.6g} rad with {int(var_faces_count[i])} corners"
        )
    if not fixed.any():
        total, need = math.fsum(theta_target), math.pi * n_faces
        if abs(total - need) > 1e-9 * need:
            raise ConformalError(
                f"the prescribed angles violate Gauss–Bonnet: Σ Θ̂ = {total:.10g} rad but a surface with "
                f"{n_faces} triangles and no fixed scale needs π·|T| = {need:.10g} rad "
                f"(off by {total - need:+.3g} rad = {(total - need) / (2 * math.pi):+.4g}·2π)"
            )


def factorize_spd(A: sp.spmatrix, cholesky: SparseCholesky | None = None):
    """``solve`` (``b ↦ A⁻¹ b``, ``b`` ``(N,)`` or ``(N, k)``) for a symmetric positive (semi)definite ``A``.

    A sparse Cholesky factor (CHOLMOD, from the shipped cvxopt: :mod:`solvers.sparse_cholesky`) where it
    is available and ``A`` is positive definite — ``cholesky``, a :class:`SparseCholesky` kept across calls,
    reuses its analysis while the pattern stays (Newton's Hessians between flips); the returned ``solve``
    then uses its latest factor. Otherwise SuperLU's LU with a symmetric ordering, retried with a tiny
    diagonal shift (1e-12 of the mean diagonal) if the matrix is numerically singular (degenerate
    triangles contribute no weights).
    """
    A = A.tocsc()
    if A.shape[0] and default_backend() == "CHOLMOD":
        chol = SparseCholesky() if cholesky is None else cholesky
        try:
            return chol.factor(A).solve
        except NotPositiveDefiniteError:
            pass
    opts = dict(permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
    try:
        return spla.splu(A, **opts).solve
    except RuntimeError:
        shift = 1e-12 * max(float(np.abs(A.diagonal()).mean()), 1e-300)
        return spla.splu((A + shift * sp.identity(A.shape[0], format="csc")).tocsc(), **opts).solve


def _min_angle(tri: Triangulation, u_split: np.ndarray) -> float:
    return float(en.triangle_angles(tri.corner_lam(u_split)).min())


def solve_conformal(
    tri: Triangulation,
    theta_target: np.ndarray,
    fixed: np.ndarray,
    *,
    vertex_var: np.ndarray | None = None,
    u0: np.ndarray | None = None,
    flips: str = "AUTO",
    tol: float = 1e-10,
    max_iter: int = 200,
    chord: bool = False,
) -> SolveResult:
    """Minimise the conformal energy over the free ``u``; ``‖∇E‖∞ < tol`` (eq. 9) stops it.

    Parameters
    ----------
    tri : triangulation of the (possibly cut) surface with base log-lengths (not modified).
    theta_target : ``(n_var,)`` prescribed angle sums Θ̂ (radians; ignored where ``fixed``).
    fixed : ``(n_var,)`` bool, vertices whose ``u`` stays at ``u0``.
    vertex_var : ``(n,)`` solve vertex of each triangulation vertex (default identity).
    u0 : ``(n_var,)`` start and fixed values (default 0).
    chord : factorise the Hessian at the first step only and reuse it (chord Newton: linear
        convergence; meant for the approximate solves of greedy cone placement, with ``flips='NEVER'``).
    flips : ``'AUTO'``, ``'DEMAND'`` (AUTO without its first stage: for a warm start of a
        problem known to need flips), ``'ALWAYS'`` or ``'NEVER'`` (see the module docstring).
    """
    n = tri.n_vertices
    vertex_var = np.arange(n) if vertex_var is None else np.asarray(vertex_var, np.int64)
    n_var = int(vertex_var.max()) + 1
    theta_target = np.asarray(theta_target, float)
    fixed = np.asarray(fixed, bool).copy()
    if not (len(theta_target) == len(fixed) == n_var):
        raise ValueError("theta_target and fixed need one entry per solve vertex")
    u = np.zeros(n_var) if u0 is None else np.asarray(u0, float).copy()
    corners = np.bincount(vertex_var[tri.faces.ravel()], minlength=n_var)
    check_gauss_bonnet(theta_target, fixed, len(tri.faces), corners)
    gauge = None
    if not fixed.any():
        gauge = int(np.argmax(corners))
        fixed[gauge] = True
    free = np.flatnonzero(~fixed)
    if flips not in {"AUTO", "DEMAND", "ALWAYS", "NEVER"}:
        raise ValueError(f"flips must be 'AUTO', 'DEMAND', 'ALWAYS' or 'NEVER', not {flips!r}")

    P = sp.csr_matrix((np.ones(n), (np.arange(n), vertex_var)), shape=(n, n_var))
    Pf = P[:, free].tocsc()
    history: list = []
    degenerate_history: list = []
    last_factor = [None]
    cholesky = SparseCholesky() if default_backend() == "CHOLMOD" else None  # its analysis kept between flips
    last_eval: dict = {}

    def evaluate(t: Triangulation, u_var):
        us = u_var[vertex_var]
        cl = t.corner_lam(us)
        alpha = en.triangle_angles(cl)
        f = np.einsum("fk,fk->f", 0.5 * alpha - 0.25 * np.pi, cl) + en.lobachevsky(alpha).sum(axis=1)
        E = float(f.sum() + 0.5 * np.dot(theta_target[~fixed], u_var[~fixed]))
        scale = float(np.abs(f).sum()) + 1.0
        theta = en.angle_sums(vertex_var[t.faces], alpha, n_var)
        g = 0.5 * (theta_target - theta)
        last_eval.update(t=t, u=u_var, cl=cl, alpha=alpha, E=E)  # the final state needs no re-evaluation
        return E, g, scale, cl

    def angles_of(cl):
        return last_eval["alpha"] if last_eval.get("cl") is cl else en.triangle_angles(cl)

    def blocking_edges(t: Triangulation, cl_try: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Interior long edges of the triangles that the trial step pushes out of the triangle inequality."""
        alpha = en.triangle_angles(cl_try)
        bad = np.flatnonzero(alpha.min(axis=1) < FEASIBLE_ANGLE)
        k = np.argmax(alpha[bad], axis=1)
        e = t.face_edge[bad, k]
        interior = t.edge_face[e, 1] >= 0
        return e[interior], alpha[bad, k][interior]

    def run(t: Triangulation, u_var, mode: str, stop_on_stall: bool = False):
        """Newton iterations on ``t``.

        mode ``'fixed'``: the 2008 energy on ``t`` (extended to ℝⁿ); ``'demand'``: the same, but after
        every step the long edge of each triangle outside the triangle inequality is Ptolemy-flipped
        (a Delaunay flip, so this terminates) — the metric changes only where the 2008 method fails; ``'delaunay'``: ``t`` is kept Delaunay for the current metric at every evaluation
        (Gillespie–Springborn–Crane 2021). ``stop_on_stall``: give up when ‖∇E‖∞ has not halved for
        ``STALL_ITERATIONS`` iterations (the 2008 energy is only C¹ where triangles degenerate).
        """
        if mode == "delaunay":
            t.make_delaunay(u_var[vertex_var])
        E, g, scale, cl = evaluate(t, u_var)
        it = 0
        converged = False
        stall, best = 0, np.inf
        while it < max_iter:
            gf = g[free]
            gnorm = float(np.abs(gf).max()) if len(gf) else 0.0
            history.append(gnorm)
            degenerate_history.append(int((angles_of(cl).min(axis=1) < MIN_ANGLE).sum()))
            if gnorm < tol:
                converged = True
                break
            if chord and last_factor[0] is not None:
                solve_h = last_factor[0]
            else:
                cot = en.triangle_cotangents(cl)
                H = Pf.T @ en.cotan_matrix(t.faces, cot, n, scale=0.25) @ Pf
                solve_h = factorize_spd(H, cholesky)
                last_factor[0] = solve_h
            d = solve_h(-gf)
            if not np.all(np.isfinite(d)):
                break
            slope = float(np.dot(gf, d))
            if slope >= 0:  # not a descent direction (singular Hessian): fall back to the gradient
                d, slope = -gf, -float(np.dot(gf, gf))
            step = 1.0
            while True:
                u_try = u_var.copy()
                u_try[free] += step * d
                t_try = t
                if mode == "delaunay":
                    t_try = t.copy()
                    t_try.make_delaunay(u_try[vertex_var])
                E_try, g_try, scale_try, cl_try = evaluate(t_try, u_try)
                noise = 64 * np.finfo(float).eps * max(scale, scale_try)
                if E_try <= E + 1e-4 * step * slope + noise or step < 1e-10:
                    break
                step *= 0.5
            if mode == "delaunay":
                t.__dict__.update(t_try.__dict__)
            u_var, E, g, cl = u_try, E_try, g_try, cl_try
            scale = scale_try
            it += 1
            if stop_on_stall:
                gn = float(np.abs(g[free]).max()) if len(free) else 0.0
                if gn < 0.5 * best:
                    best, stall = gn, 0
                else:
                    stall += 1
                if stall >= STALL_ITERATIONS:
                    break
            if mode == "demand":
                # Ptolemy-flip the long edges of triangles the step left outside the triangle inequality
                flipped = 0
                for _ in range(MAX_DEMAND_ROUNDS):
                    e, angle = blocking_edges(t, cl)
                    k = t.flip_independent(e, angle) if len(e) else 0
                    if k == 0:
                        break
                    flipped += k
                    cl = t.corner_lam(u_var[vertex_var])
                if flipped:
                    E, g, scale, cl = evaluate(t, u_var)
        return u_var, g, it, converged

    work = tri.copy()
    u_start = u.copy()
    if flips in ("AUTO", "DEMAND"):
        # 1. the 2008 method; kept when it converges — even with a few degenerate triangles, which the
        #    layout's repair step handles far more gently than Ptolemy flips would (each flip of a sliver
        #    edge lengthens the metric around it)
        iters, converged = 0, False
        if flips == "AUTO":
            u, g, iters, converged = run(work, u, "fixed", stop_on_stall=True)
        if not converged:
            # 2. it stalled at the kinks of the extended energy: flip what leaves the triangle inequality
            u, g, more, converged = run(work, u, "demand", stop_on_stall=True)
            iters += more
        if not converged:
            # 3. the Delaunay (Ptolemy) energy is C² and convex on all of ℝⁿ: Newton always converges
            work = tri.copy()
            u, g, more, converged = run(work, u_start, "delaunay")
            iters += more
    else:
        u, g, iters, converged = run(work, u, {"ALWAYS": "delaunay", "NEVER": "fixed"}[flips])
    t_last = last_eval.get("t")
    same = last_eval.get("u") is u and t_last is not None and (t_last is work or t_last.faces is work.faces)
    min_angle = float(last_eval["alpha"].min()) if same else _min_angle(work, u[vertex_var])
    use_flips = work.n_flips > tri.n_flips
    if gauge is not None:
        u = u - u.mean()
    gf = g[free]
    E_final = last_eval["E"] if same and gauge is None else evaluate(work, u)[0]
    return SolveResult(
        u=u,
        triangulation=work,
        iterations=iters,
        grad_inf=float(np.abs(gf).max()) if len(gf) else 0.0,
        converged=converged,
        flips=work.n_flips - tri.n_flips,
        used_flips=use_flips,
        min_angle=min_angle,
        energy=E_final,
        history=history,
        degenerate_history=degenerate_history,
        factor=last_factor[0] if gauge is None else None,
    )
