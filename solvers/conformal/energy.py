"""The discrete conformal energy of Springborn, Schröder and Pinkall (course notes ch. 10).

Notation (ch. 10 §2): a triangle mesh with edges ``e = (i, j)`` carries
*logarithmic lengths* ``λ_e = 2 log l_e`` (eq. 3); a conformal factor ``u``
(one number per vertex, the logarithm of the length scale) changes them to

    λ̃_ij = λ_ij + u_i + u_j                                   (eq. 3)

and the new triangle angles ``α̃`` follow from the new lengths ``l̃ = exp(λ̃/2)``
by the half-angle formula (eq. 6). The convex energy (eq. 7–8) is

    E(u) = Σ_t ( f(λ̃_ij, λ̃_jk, λ̃_ki) − π/2 (u_i + u_j + u_k) ) + ½ Σ_i Θ̂_i u_i
    f    = ½ (α̃_i λ̃_jk + α̃_j λ̃_ki + α̃_k λ̃_ij) + Л(α̃_i) + Л(α̃_j) + Л(α̃_k)

with Milnor's Lobachevsky function ``Л`` (App. A). Its gradient (eq. 9) is
``∂E/∂u_i = ½ (Θ̂_i − Θ̃_i)`` (target minus current angle sum, radians) and its
Hessian (eq. 10) is half the cotan Laplacian of the *current* metric in the
positive-semidefinite convention: ``H_ij = −¼ (cot α̃_ij^k + cot α̃_ij^l)``,
``H_ii = −Σ_j H_ij``.

The energy is extended to all of ℝⁿ (§3.1): a triangle whose new lengths
violate the triangle inequality gets the angles (π, 0, 0), the π at the corner
opposite the too-long edge, and contributes no cotangent weights. The
extension is C¹ and stays convex.

Arrays: ``faces (m, 3)`` int; ``face_edge (m, 3)`` int, the edge opposite each
corner (as :func:`solvers.geometry.unique_edges` returns it); ``edges (e, 2)``;
``lam (e,)`` float log-lengths; ``u (n,)`` float. Angles in radians.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp

__all__ = [
    "lobachevsky",
    "clausen2",
    "log_lengths",
    "corner_log_lengths",
    "triangle_angles",
    "triangle_cotangents",
    "angle_sums",
    "energy",
    "gradient",
    "hessian",
    "cotan_matrix",
]

# Taylor coefficients of Clausen's integral Cl2(θ) = θ − θ log|θ| + Σ_k c_k θ^(2k+1), |θ| ≤ π:
# c_k = |B_2k| / (2k (2k+1)!). With |θ| ≤ π the terms fall like 4^-k; 30 terms reach 1e-18.
_N_TERMS = 30


def _clausen_coefficients(n_terms: int = _N_TERMS) -> np.ndarray:
    from fractions import Fraction

    # Bernoulli numbers B_0..B_2n by the Akiyama–Tanigawa recurrence (exact rationals).
    size = 2 * n_terms + 1
    bern = []
    a = [Fraction(0)] * (size + 1)
    for m in range(size + 1):
        a[m] = Fraction(1, m + 1)
        for j in range(m, 0, -1):
            a[j - 1] = j * (a[j - 1] - a[j])
        bern.append(a[0])  # B_m with B_1 = +1/2 (irrelevant: only even indices are used)
    coeffs = [abs(bern[2 * k]) / (2 * k * math.factorial(2 * k + 1)) for k in range(1, n_terms + 1)]
    return np.array([float(c) for c in coeffs])


_CL2_COEFFS = _clausen_coefficients()


def clausen2(theta: np.ndarray) -> np.ndarray:
    """Clausen's integral ``Cl2(θ) = −∫_0^θ log|2 sin(t/2)| dt`` (elementwise, any shape).

    2π-periodic and odd; evaluated by reduction to ``[−π, π]`` and the
    Bernoulli series (course notes ch. 10 App. A), accurate to ~1e-16.
    """
    theta = np.asarray(theta, dtype=float)
    t = theta - 2.0 * np.pi * np.round(theta / (2.0 * np.pi))  # [−π, π]
    t2 = t * t
    poly = np.zeros_like(t)
    for c in _CL2_COEFFS[::-1]:  # Horner in t²: Σ c_k t^(2k)
        poly = poly * t2 + c
    abs_t = np.abs(t)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_log = np.where(abs_t > 0, t * np.log(np.where(abs_t > 0, abs_t, 1.0)), 0.0)
    return t - t_log + t * t2 * poly


def lobachevsky(x: np.ndarray) -> np.ndarray:
    """Milnor's Lobachevsky function ``Л(x) = −∫_0^x log|2 sin t| dt = ½ Cl2(2x)`` (App. A).

    π-periodic, odd, continuous; ``Л'(x) = −log|2 sin x|``, ``Л(0) = Л(π/2) = Л(π) = 0``.
    """
    return 0.5 * clausen2(2.0 * np.asarray(x, dtype=float))


def log_lengths(vertices: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """``λ_e = 2 log l_e`` ``(e,)`` of the 3D edge lengths (eq. 3); lengths must be positive."""
    d = vertices[edges[:, 1]] - vertices[edges[:, 0]]
    return np.log(np.einsum("ed,ed->e", d, d))


def corner_log_lengths(lam: np.ndarray, u: np.ndarray, edges: np.ndarray, face_edge: np.ndarray) -> np.ndarray:
    """``λ̃`` of the edge opposite each corner ``(m, 3)``: ``λ̃_e = λ_e + u_i + u_j`` (eq. 3)."""
    lam_t = lam + u[edges[:, 0]] + u[edges[:, 1]]
    return lam_t[face_edge]


def _half_perimeter_parts(corner_lam: np.ndarray):
    """Scaled lengths and ``x_k = s − l_k`` per corner, each triangle scaled so its longest edge is 1.

    Angles are scale invariant, so the per-triangle normalisation keeps
    ``exp`` in range however large ``u`` grows.
    """
    scaled = corner_lam - corner_lam.max(axis=1, keepdims=True)
    l = np.exp(0.5 * scaled)  # (m, 3), max 1
    x = 0.5 * (l[:, [1, 2, 0]] + l[:, [2, 0, 1]] - l)  # s − l_k
    s = 0.5 * l.sum(axis=1)
    return x, s


def triangle_angles(corner_lam: np.ndarray) -> np.ndarray:
    """Corner angles ``(m, 3)`` from the log-lengths of the opposite edges (eq. 6, §3.1 extension).

    ``α_k = 2 atan2( sqrt(x_{k+1} x_{k+2}), sqrt(s x_k) )`` with ``x_k = s − l_k``
    clipped at 0: a violated triangle inequality at corner ``k`` gives
    ``α_k = π`` and 0 at the other two corners; every row sums to π.
    """
    x, s = _half_perimeter_parts(corner_lam)
    xp = np.maximum(x, 0.0)
    num = np.sqrt(xp[:, [1, 2, 0]] * xp[:, [2, 0, 1]])
    den = np.sqrt(s[:, None] * xp)
    return 2.0 * np.arctan2(num, den)


def triangle_cotangents(corner_lam: np.ndarray) -> np.ndarray:
    """Cotangents of the corner angles ``(m, 3)``; 0 in triangles outside the triangle inequality (§3.1).

    ``cot α_k = (s x_k − x_{k+1} x_{k+2}) / (2 sqrt(s x_0 x_1 x_2))``, i.e. the
    law of cosines divided by four times Heron's area.
    """
    x, s = _half_perimeter_parts(corner_lam)
    valid = (x > 0).all(axis=1)
    prod = np.where(valid, s * x[:, 0] * x[:, 1] * x[:, 2], 1.0)
    cot = (s[:, None] * x - x[:, [1, 2, 0]] * x[:, [2, 0, 1]]) / (2.0 * np.sqrt(prod))[:, None]
    return np.where(valid[:, None], cot, 0.0)


def angle_sums(faces: np.ndarray, angles: np.ndarray, n_vertices: int) -> np.ndarray:
    """``Θ_i = Σ_t α_i^t`` ``(n,)``: the angle sum at each vertex (ch. 10 §2.1)."""
    return np.bincount(faces.ravel(), weights=angles.ravel(), minlength=n_vertices)


def energy(faces, edges, face_edge, lam, u, theta_target) -> float:
    """``E(u)`` of eq. (7)–(8) (extended to ℝⁿ, §3.1), up to a constant. ``theta_target (n,)`` radians.

    Evaluated as ``Σ_t (f(λ̃_t) − π/4 Σ_{e∈t} λ̃_e) + ½ Σ_i Θ̂_i u_i``: on a fixed
    triangulation ``π/4 Σ_{e∈t} λ̃_e = π/2 (u_i + u_j + u_k) + π/4 Σ_{e∈t} λ_e``,
    so this is eq. (7) minus the constant ``π/4 Σ_t Σ_{e∈t} λ_e`` (same
    gradient, Hessian and minimiser). Unlike eq. (7) literally, this form
    depends on ``λ̃`` only, so it takes the same value on both triangulations
    of a cocircular quad and stays one continuous function of ``u`` when
    Ptolemy flips change the triangulation (:mod:`.intrinsic`).
    Vertices whose ``u`` the caller keeps fixed may carry any target: the term
    ``½ Θ̂_i u_i`` is then a constant.
    """
    cl = corner_log_lengths(lam, u, edges, face_edge)
    alpha = triangle_angles(cl)
    f = np.einsum("fk,fk->f", 0.5 * alpha - 0.25 * np.pi, cl) + lobachevsky(alpha).sum(axis=1)
    return float(f.sum() + 0.5 * np.dot(theta_target, u))


def gradient(faces, edges, face_edge, lam, u, theta_target) -> np.ndarray:
    """``∇E (n,)`` of eq. (9): ``½ (Θ̂_i − Σ_t α̃_i^t)`` (radians)."""
    alpha = triangle_angles(corner_log_lengths(lam, u, edges, face_edge))
    return 0.5 * (theta_target - angle_sums(faces, alpha, len(u)))


def cotan_matrix(faces: np.ndarray, cot: np.ndarray, n_vertices: int, scale: float = 0.5) -> sp.csr_matrix:
    """PSD Laplacian ``(n, n)`` from per-corner cotangents: ``(L x)_i = Σ_j w_ij (x_i − x_j)``.

    ``w_ij = scale · (cot α_ij^k + cot α_ij^l)``; ``scale = ½`` gives the cotan
    Laplacian of :func:`solvers.geometry.cotan_laplacian` (which builds it from
    3D positions; this one works from intrinsic angles of any metric).
    """
    i = faces[:, [1, 2, 0]].ravel()  # endpoints of the edge opposite corner k
    j = faces[:, [2, 0, 1]].ravel()
    w = scale * cot.ravel()
    rows = np.concatenate([i, j, i, j])
    cols = np.concatenate([j, i, i, j])
    vals = np.concatenate([-w, -w, w, w])
    return sp.coo_matrix((vals, (rows, cols)), shape=(n_vertices, n_vertices)).tocsr()


def hessian(faces, edges, face_edge, lam, u) -> sp.csr_matrix:
    """``Hess E (n, n)`` of eq. (10): half the cotan Laplacian of the metric ``λ̃(u)``, PSD.

    ``(H δu)_i = ¼ Σ_j (cot α̃_ij^k + cot α̃_ij^l)(δu_i − δu_j)``; cotangents of
    triangles outside the triangle inequality are replaced by 0 (§3.1).
    """
    cot = triangle_cotangents(corner_log_lengths(lam, u, edges, face_edge))
    return cotan_matrix(faces, cot, len(u), scale=0.25)
