"""Cone singularities: greedy placement (ch. 10 §5.1) and quantisation of cone angles (§6).

A *free cone* is a vertex whose ``u`` is fixed at 0 and whose angle sum is
left free (§4.2): the limit of a tiny hole with natural boundary conditions.
Greedy placement puts the next cone at ``argmax |u|`` of the current solution
and re-solves (warm started), which reduces the variation of ``u`` — the
length distortion — most where it is worst (:func:`next_cone`).

:func:`area_greedy_cone` applies the same greedy rule to the quantity that
is measured, the area distortion: the area-weighted standard deviation of
``log(A_uv/A_3D) ≈ 2 ū_t`` (``ū_t`` the mean ``u`` of a triangle's corners)
after removing its mean. ``|u|`` is measured from the scale of the fixed
vertices (the boundary, or the slit of a closed surface), which the standard
deviation does not see: on the Nefertiti scan cut open by a slit, the first
four ``argmax |u|`` cones (``u`` from −3.1 to −2.1, 24–53 mean edge lengths
from the slit) leave the standard deviation at 1.00–1.05, no better than
without cones (0.99). A cone at ``c`` changes ``u``
to first order by one Newton step, ``u' = u − u_c g/g_c`` with
``H_FF g = e_c`` (``H`` the Hessian, eq. 10, ``F`` the free vertices), so each
candidate's resulting deviation is one back-substitution with one
factorisation; the candidates are the local maxima of ``|u|`` and of
``|u − ū|``. Measured on that scan (100k faces, 8 cones): area std 0.465
against 0.798 for ``argmax |u|`` (ABF++: 0.977); the prediction is within
0.3 % of the laid-out value (``log(A_uv/A_3D)`` correlates with ``2 ū_t`` at
0.996, so neither slivers, the repair step nor the cone cuts contribute).
The back-substitutions reuse the factorised Hessian of the Newton step that
placed the previous cone (:attr:`.newton.SolveResult.factor`), one 1-D solve
per candidate (SuperLU is slower per column with a 2-D right-hand side:
measured 0.147 s against 0.095 s for 60 columns on a 6.4k system, 1.01 s
against 0.71 s on 50k). :func:`multi_cone_update` is the same linearisation
for several cones at once, ``δu = −G (G_CC)⁻¹ u_C``; ``'COUNT'`` uses it to
predict the ``argmax |u|`` set cheaply (:mod:`.chart`).

Quantisation rounds each cone's angle sum to the nearest positive multiple of
π/2; when the angle sums are all prescribed (no fixed ``u``), Gauss–Bonnet
fixes their total, and the angle rounded furthest in the offending direction
is moved by π/2 until the total matches (§6: this minimises the largest
rounding error).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

__all__ = ["quantize_cone_angles", "next_cone", "area_greedy_cone", "area_deviation", "cone_updates",
           "area_candidates", "score_cones", "face_average", "multi_cone_update"]

QUARTER = 0.5 * np.pi
#: candidates of :func:`area_greedy_cone`: this many local maxima of each of ``|u|`` and ``|u − ū|`` …
AREA_CANDIDATES = 30
#: … at least this fraction of ``sqrt(total 3D area)`` apart
AREA_CANDIDATE_SPACING = 0.07


def face_average(face_vertices: np.ndarray, n_vertices: int) -> sp.csr_matrix:
    """``(m, n)`` sparse matrix taking ``u`` to ``2 ū_t`` (twice the mean ``u`` of each triangle's corners)."""
    m = len(face_vertices)
    return sp.csr_matrix((np.full(3 * m, 2.0 / 3.0), (np.repeat(np.arange(m), 3), face_vertices.ravel())),
                         shape=(m, n_vertices))


def area_deviation(u: np.ndarray, face_vertices: np.ndarray, face_areas: np.ndarray,
                   average: sp.spmatrix | None = None) -> np.ndarray:
    """Predicted area distortion: area-weighted std of ``2 ū_t`` about its weighted mean.

    ``u (n,)`` or ``(n, k)`` (one column per candidate); ``face_vertices (m, 3)``;
    ``face_areas (m,)`` 3D areas; ``average``: :func:`face_average` (built here if None).
    Returns a float or ``(k,)``.
    """
    if average is None:
        average = face_average(face_vertices, len(u))
    two_mean = average @ u  # (m,) or (m, k): 2 ū_t
    w = face_areas / face_areas.sum()
    mean = w @ two_mean
    # E[x²] − E[x]² would cancel badly (the mean is far from 0); centre first
    centred = two_mean - mean
    if centred.ndim == 1:
        return float(np.sqrt(max(float(w @ (centred * centred)), 0.0)))
    return np.sqrt(np.maximum(np.einsum("m,mk,mk->k", w, centred, centred), 0.0))


def _spread_maxima(score, candidates, positions, tree, radius, count):
    """Up to ``count`` candidates with the largest ``score``, each ``radius`` away from the ones before."""
    s = np.where(candidates, score, -np.inf)
    out = []
    for _ in range(count):  # one step per candidate picked (count is small)
        c = int(np.argmax(s))
        if not np.isfinite(s[c]):
            break
        out.append(c)
        s[tree.query_ball_point(positions[c], radius)] = -np.inf
    return out


def cone_updates(u: np.ndarray, fixed: np.ndarray, vertices: np.ndarray, hessian: sp.spmatrix | None,
                 factorize=None, *, solve=None) -> np.ndarray:
    """First-order change of ``u`` ``(n, k)`` when each of the free ``vertices (k,)`` becomes a free cone.

    Fixing ``u_c`` at 0 (from ``u_c``) and re-solving moves the solution by
    ``δu = −u_c g/g_c`` where ``H_FF g = e_c`` over the free vertices ``F``
    (``g`` is zero on the fixed vertices): the linearisation of ``∇_F E = 0``
    (``H δu = 0`` on ``F`` except ``c``, ``δu_c = −u_c``). ``hessian (n, n)`` is eq. (10) at ``u``,
    factorised by ``factorize`` (``A ↦ solve``); or pass ``solve`` (``b ↦ H_FF⁻¹ b`` over ``F``, e.g. the
    factor a Newton step just used: :attr:`.newton.SolveResult.factor`) and ``hessian=None``.
    Columns whose ``g_c ≤ 0`` (a vertex cut off from the rest) are NaN.
    """
    u = np.asarray(u, float)
    vertices = np.asarray(vertices, np.int64)
    free = np.flatnonzero(~np.asarray(fixed, bool))
    if solve is None:
        solve = factorize(sp.csr_matrix(hessian)[free][:, free])
    pos = np.searchsorted(free, vertices)
    g = np.zeros((len(u), len(vertices)))
    e = np.zeros(len(free))
    for k, p in enumerate(pos):  # one 1-D back-substitution per column: SuperLU is slower with a 2-D rhs
        e[p] = 1.0
        g[free, k] = solve(e)
        e[p] = 0.0
    gc = g[vertices, np.arange(len(vertices))]
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(gc > 0, -u[vertices] / gc, np.nan)
    return g * scale[None, :]


def area_candidates(u: np.ndarray, candidates: np.ndarray, face_vertices: np.ndarray, face_areas: np.ndarray,
                    positions: np.ndarray, *, count: int = AREA_CANDIDATES, tree: cKDTree | None = None):
    """Candidate cones of the area rule ``(k,)``: spread local maxima of ``|u|`` and of ``|u − ū|``.

    The first of them is ``argmax |u|`` over ``candidates``, the §5.1 rule's choice.
    """
    area = float(face_areas.sum())
    tree = cKDTree(positions) if tree is None else tree
    radius = AREA_CANDIDATE_SPACING * np.sqrt(area)
    w = face_areas / area
    ubar = float(np.sum(w * u[face_vertices].mean(axis=1)))
    by_u = _spread_maxima(np.abs(u), candidates, positions, tree, radius, count)
    by_dev = _spread_maxima(np.abs(u - ubar), candidates, positions, tree, radius, count)
    _, first = np.unique(np.array(by_u + by_dev, np.int64), return_index=True)
    return np.array(by_u + by_dev, np.int64)[np.sort(first)]


def score_cones(u, fixed, pool, solve, face_vertices, face_areas, average=None):
    """Predicted area std ``(k,)`` (inf where undefined) and first-order updates ``(n, k)`` of cones at ``pool``.

    ``solve``: ``b ↦ H_FF⁻¹ b`` over the free vertices (see :func:`cone_updates`).
    """
    D = cone_updates(u, fixed, pool, None, solve=solve)
    pred = area_deviation(u[:, None] + D, face_vertices, face_areas, average)
    return np.where(np.isfinite(pred), pred, np.inf), D


def area_greedy_cone(u: np.ndarray, fixed: np.ndarray, candidates: np.ndarray, hessian: sp.spmatrix | None,
                     face_vertices: np.ndarray, face_areas: np.ndarray, positions: np.ndarray,
                     factorize=None, *, count: int = AREA_CANDIDATES, solve=None):
    """The candidate whose cone most reduces the predicted area distortion: ``(vertex, predicted std)``.

    u : ``(n,)`` current solution (converged or nearly so) with ``fixed (n,)`` vertices;
    candidates : ``(n,)`` bool (a subset of the free vertices); hessian : ``(n, n)`` eq. (10) at ``u``;
    face_vertices ``(m, 3)``, face_areas ``(m,)``, positions ``(n, 3)``: the 3D triangles;
    factorize : ``A ↦ solve`` for a sparse SPD matrix (:func:`.newton.factorize_spd`), or ``solve``
    for ``H_FF`` directly (see :func:`cone_updates`).
    Returns ``(-1, nan)`` if there is no candidate. The prediction is the
    first-order update :func:`cone_updates`, see the module docstring.
    """
    u = np.asarray(u, float)
    if not candidates.any():
        return -1, float("nan")
    pool = area_candidates(u, candidates, face_vertices, face_areas, positions, count=count)
    if solve is None:
        free = np.flatnonzero(~np.asarray(fixed, bool))
        solve = factorize(sp.csr_matrix(hessian)[free][:, free])
    pred, _ = score_cones(u, fixed, pool, solve, face_vertices, face_areas)
    best = int(np.argmin(pred))
    if not np.isfinite(pred[best]):
        return -1, float("nan")
    return int(pool[best]), float(pred[best])


def multi_cone_update(u: np.ndarray, fixed: np.ndarray, cones: np.ndarray, solve, columns: dict | None = None):
    """First-order change of ``u`` ``(n,)`` when all free vertices ``cones (k,)`` become free cones at once.

    ``δu = −G (G_CC)⁻¹ u_C`` with ``G = H_FF⁻¹ E_C`` (``E_C`` the unit columns of the cones;
    ``solve``: ``b ↦ H_FF⁻¹ b`` over the free vertices of ``fixed``): zero gradient on ``F \\ C`` of the
    quadratic model and ``u + δu = 0`` on ``C`` (:func:`cone_updates` is the case ``k = 1``).
    ``columns``: cache ``{vertex: G column (n,)}`` shared between calls with the same ``solve``.
    """
    cones = np.asarray(cones, np.int64)
    columns = {} if columns is None else columns
    free = np.flatnonzero(~np.asarray(fixed, bool))
    for c in cones:
        if int(c) not in columns:
            e = np.zeros(len(free))
            e[np.searchsorted(free, c)] = 1.0
            g = np.zeros(len(u))
            g[free] = solve(e)
            columns[int(c)] = g
    if len(cones) == 0:
        return np.zeros(len(u))
    G = np.stack([columns[int(c)] for c in cones], axis=1)
    return -G @ np.linalg.solve(G[cones], u[cones])


def next_cone(u: np.ndarray, candidates: np.ndarray) -> int:
    """Index of the candidate vertex with the largest ``|u|`` (``-1`` if none is left)."""
    if not candidates.any():
        return -1
    score = np.where(candidates, np.abs(u), -np.inf)
    return int(np.argmax(score))


def quantize_cone_angles(angles: np.ndarray, total: float | None = None) -> np.ndarray:
    """Round cone angles (radians) to multiples ``k π/2``, ``k ≥ 1``; keep ``Σ = total`` if given.

    ``total`` must itself be a multiple of π/2 reachable with ``k ≥ 1`` per
    cone (``ValueError`` otherwise). Each correction moves the cone whose
    rounding error is largest in the wrong direction by one quarter turn.
    """
    angles = np.asarray(angles, float)
    k = np.maximum(np.rint(angles / QUARTER), 1).astype(np.int64)
    if total is None or len(k) == 0:
        return k * QUARTER
    k_total = total / QUARTER
    if abs(k_total - round(k_total)) > 1e-6:
        raise ValueError(f"the cone angles must sum to {total:.6g} rad, not a multiple of π/2")
    k_total = int(round(k_total))
    if k_total < len(k):
        raise ValueError(f"{len(k)} cones cannot share a total angle of {total:.6g} rad with each ≥ π/2")
    diff = k_total - int(k.sum())
    # one quarter turn per step; |diff| steps, each picking the most-off cone (vectorised choice)
    for _ in range(abs(diff)):
        err = k * QUARTER - angles  # > 0: rounded up
        if diff < 0:
            err = np.where(k > 1, err, -np.inf)
            k[np.argmax(err)] -= 1
        else:
            k[np.argmin(err)] += 1
    return k * QUARTER
