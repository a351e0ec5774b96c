"""Unwrap one connected chart: cut to a disk, solve for the flat metric, add cones, lay out, repair.

The steps (course notes ch. 10):

1. *Topology* (§3.3): a chart that is not a disk is cut (:func:`.topology.cut_to_disk`).
   A closed sphere is slit and a closed surface of genus ≥ 2 cut along its
   generators; these cuts become boundary with natural boundary conditions
   (``u = 0`` on them). A closed torus (which has a flat metric) and every
   chart with a boundary are cut *for the layout only*: ``u`` stays one
   unknown per vertex across such a cut, so the metric is that of the uncut
   surface.
2. *Boundary conditions* (§4): ``'FREE'`` — natural, ``u = 0`` on the boundary
   (isometric boundary, least distortion); ``'RECTANGLE'`` — Θ̂ = π on the
   boundary except four corners with π/2 (picked by the caller, or spread
   evenly along the boundary preferring sharp turns).
3. *Solve* (§3.1): Newton on the convex energy (:func:`.newton.solve_conformal`),
   with Ptolemy flips where the 2008 method leaves degenerate triangles.
4. *Cones* (§5.1): greedily as free cones (``u = 0``); ``'COUNT'`` places
   ``cone_count``, each where it most reduces the area distortion the
   solution would have (the §5.1 greedy rule applied to the measured
   quantity, :func:`.cones.area_greedy_cone`), and also by the literal
   ``argmax |u|`` rule, keeping the set with less area distortion — the
   ``argmax |u|`` set is placed only if its first-order prediction comes close
   to the area set's (``MAX_U_SCREEN``)
   (``cone_rule='MAX_U'``: the literal rule only); ``'AUTO'`` adds them at ``argmax |u|`` until
   ``max |u| ≤ max_scale`` (at most ``cone_count``). Without cones the scale
   range is still capped at ``scale_cap`` by adding cones, reported. Each cone
   is joined to the boundary along a shortest path, cut for the layout.
   Optional quantisation of the cone angles to multiples of π/2 (§6).
5. *Layout* (§3.3) of the (flipped) triangulation, then the original
   triangles get the vertex positions; any that flip or collapse are
   repaired (:mod:`.repair`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from ..mesh_checks import validate_triangle_mesh
from . import energy as en
from .cones import (
    area_candidates,
    area_deviation,
    cone_updates,
    face_average,
    multi_cone_update,
    next_cone,
    quantize_cone_angles,
    score_cones,
)
from .intrinsic import Triangulation
from .layout import corners_to_vertices, layout_corners
from .newton import MIN_ANGLE, ConformalError, factorize_spd, solve_conformal
from .repair import RepairReport, repair_uv
from .topology import (
    boundary_halfedges,
    boundary_loops,
    cut_to_disk,
    edge_keys,
    paths_to_boundary,
    short_boundary_slit,
    split_triangles,
    surface_topology,
)

__all__ = ["ChartOptions", "ChartResult", "unwrap_chart", "BOUNDARY_MODES", "CONE_MODES"]

BOUNDARY_MODES = ("FREE", "RECTANGLE")
CONE_MODES = ("OFF", "COUNT", "AUTO")
CONE_RULES = ("AREA", "MAX_U")
#: ‖∇E‖∞ and Newton steps of the intermediate solves during greedy cone placement
CONE_PLACEMENT_TOL = 1e-4
CONE_PLACEMENT_STEPS = 2
#: 'COUNT' places the argmax |u| set as well when its first-order prediction is within this fraction of the area set's
MAX_U_SCREEN = 0.02


@dataclass
class ChartOptions:
    """Options of :func:`unwrap_chart` (the operator's properties, plus solver knobs).

    corners : 4 input vertex indices for ``'RECTANGLE'`` (None: chosen automatically).
    fixed_u : ``(vertex indices, values)`` — §4.2's fixed scale on chosen vertices.
    flips : Ptolemy flips ``'AUTO'`` / ``'ALWAYS'`` / ``'NEVER'``; tol: ``‖∇E‖∞`` target.
    scale_cap : largest ``|u|`` accepted without cones (cones are added beyond it).
    max_auto_cones : upper limit on cones added for the ``scale_cap``.
    cone_rule : how ``'COUNT'`` places its cones: ``'AREA'`` (greedily by least predicted area
        distortion, :func:`.cones.area_greedy_cone`, and by ``argmax |u|``; the better set is kept)
        or ``'MAX_U'`` (``argmax |u|``, §5.1 literally).
        ``'AUTO'`` and the ``scale_cap`` always use ``argmax |u|`` (their stopping rule is ``|u|``).
    """

    boundary: str = "FREE"
    cone_mode: str = "OFF"
    cone_count: int = 8
    max_scale: float = 5.0
    quantize_cones: bool = False
    corners: np.ndarray | None = None
    fixed_u: tuple | None = None
    flips: str = "AUTO"
    tol: float = 1e-10
    scale_cap: float = 8.0
    max_auto_cones: int = 32
    cone_rule: str = "AREA"
    repair: bool = True
    validate: bool = True
    forbidden_edges: np.ndarray | None = None  # edge_keys of n-gon diagonals: never cut

    def check(self):
        if self.boundary not in BOUNDARY_MODES:
            raise ValueError(f"boundary must be one of {BOUNDARY_MODES}, not {self.boundary!r}")
        if self.cone_mode not in CONE_MODES:
            raise ValueError(f"cone_mode must be one of {CONE_MODES}, not {self.cone_mode!r}")
        if self.cone_rule not in CONE_RULES:
            raise ValueError(f"cone_rule must be one of {CONE_RULES}, not {self.cone_rule!r}")
        if self.cone_count < 0 or not np.isfinite(self.max_scale) or self.max_scale <= 0:
            raise ValueError("cone_count must be ≥ 0 and max_scale > 0")


@dataclass
class ChartResult:
    """One unwrapped chart.

    uv : ``(m, 3, 2)`` UV of each input triangle corner, in 3D length units (the
        flat metric ``e^u · l``; the caller normalises the scale).
    corner_vertex : ``(m, 3)`` UV vertex of each corner; vertex_source ``(k,)`` its input vertex.
    u : ``(n,)`` log scale factor of each input vertex (the first copy where a
        boundary-type cut split it).
    cones : input vertex indices of the cones; cone_angles their angle sums (radians).
    cut_edges : ``(c, 2)`` input vertex pairs the unwrap cut (topology and cones).
    """

    uv: np.ndarray
    corner_vertex: np.ndarray
    vertex_source: np.ndarray
    u: np.ndarray
    iterations: int
    grad_inf: float
    max_abs_u: float
    ptolemy_flips: int
    cones: np.ndarray
    cone_angles: np.ndarray
    cut_edges: np.ndarray
    cut_description: str
    topology: str
    repair: RepairReport
    notes: list = field(default_factory=list)


def _domain(faces, n, keys_split, q_faces):
    """Split ``faces`` along ``keys_split``; map the new vertices to the solve vertices of ``q_faces``."""
    fd, src = split_triangles(faces, keys_split, n)
    to_q = np.zeros(len(src), np.int64)
    to_q[fd.ravel()] = q_faces.ravel()
    return fd, src, to_q


def _auto_corners(vertices, q_faces, q_src, loop):
    """Four boundary corners spread evenly by length along ``loop``, preferring sharp 3D turns.

    Vertices of a single triangle (which cannot lie on a straight side) weigh most.
    """
    ang = en.triangle_angles(np.log(_sq_lengths(vertices[q_src], q_faces)))
    theta = np.bincount(q_faces.ravel(), weights=ang.ravel(), minlength=len(q_src))
    ear = np.bincount(q_faces.ravel(), minlength=len(q_src))[loop] == 1
    kappa = np.pi - theta[loop] + 100.0 * ear
    p = vertices[q_src[loop]]
    seg = np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)
    s = np.r_[0.0, np.cumsum(seg)[:-1]]
    total = seg.sum()
    nb = len(loop)
    if nb < 4:
        raise ConformalError("a rectangle boundary needs at least four boundary vertices")
    # first corner among the sharpest vertices; the others near a quarter, half and three quarters of
    # the boundary length after it, each the sharpest vertex within ±1/8 of the length of its target
    starts = np.argsort(-kappa, kind="stable")[: min(nb, 64)]
    rel = (s[None, :] - s[starts, None]) % total  # (k, nb) arc length after each start
    picks = [starts]
    for q in (0.25, 0.5, 0.75):
        window = np.abs(rel - q * total) <= total / 8
        picks.append(np.argmax(np.where(window, kappa[None, :], -np.inf), axis=1))
    picks = np.stack(picks, axis=1)
    srt = np.sort(picks, axis=1)
    distinct = (srt[:, 1:] != srt[:, :-1]).all(axis=1)
    score = np.where(distinct, kappa[picks].sum(axis=1), -np.inf)
    return np.sort(picks[int(np.argmax(score))])


def _boundary_slivers(res, d_faces, d_to_q, fixed, excluded):
    """Triangles outside the triangle inequality whose long edge is on the boundary; marks them.

    A boundary edge cannot be Ptolemy-flipped, so such a sliver stays
    degenerate when the interior shrinks. It is taken out of the solve domain
    (``excluded``, in place) and its apex — an interior vertex, which thereby
    becomes a boundary vertex of the remaining disk — gets the natural
    condition ``u = 0`` (``fixed``, in place). Returns how many were taken out.
    """
    t = res.triangulation
    alpha = en.triangle_angles(t.corner_lam(res.u[d_to_q]))
    bad = np.flatnonzero(alpha.min(axis=1) < MIN_ANGLE)
    k = np.argmax(alpha[bad], axis=1)
    e = t.face_edge[bad, k]
    bad, k = bad[t.edge_face[e, 1] < 0], k[t.edge_face[e, 1] < 0]
    if len(bad) == 0:
        return 0
    # the laid-out triangulation may be flipped; find the same triangles among the domain's faces
    live = np.flatnonzero(~excluded)
    key_t = np.sort(t.faces[bad], axis=1)
    key_d = np.sort(d_faces[live], axis=1)
    n = int(d_faces.max()) + 1
    code_t = (key_t[:, 0] * n + key_t[:, 1]) * n + key_t[:, 2]
    code_d = (key_d[:, 0] * n + key_d[:, 1]) * n + key_d[:, 2]
    rows = live[np.isin(code_d, code_t)]
    apex_d = t.faces[bad, k]
    counts = np.bincount(d_faces[~excluded].ravel(), minlength=n)
    on_boundary_q = fixed[d_to_q[apex_d]]
    # only interior apexes, and only if every vertex keeps another triangle
    ok = ~on_boundary_q
    if not ok.any() or len(rows) == 0:
        return 0
    excluded[rows] = True
    if (np.bincount(d_faces[~excluded].ravel(), minlength=n)[np.unique(d_faces[rows])] == 0).any():
        excluded[rows] = False  # would leave a vertex without triangles: keep them (repair will see)
        return 0
    fixed[d_to_q[apex_d[ok]]] = True
    return len(rows)


def _sq_lengths(v, faces):
    p = v[faces]
    d = p[:, [2, 0, 1]] - p[:, [1, 2, 0]]
    return np.einsum("fkd,fkd->fk", d, d)


def unwrap_chart(vertices: np.ndarray, faces: np.ndarray, options: ChartOptions | None = None) -> ChartResult:
    """Unwrap one connected manifold triangle mesh ``vertices (n, 3)``, ``faces (m, 3)`` (see module doc).

    Raises :class:`solvers.mesh_checks.MeshError` for bad input and
    :class:`.newton.ConformalError` for impossible boundary conditions.
    """
    opt = options or ChartOptions()
    opt.check()
    vertices = np.asarray(vertices, float)
    faces = np.asarray(faces, np.int64)
    n = len(vertices)
    if opt.validate:
        validate_triangle_mesh(vertices, faces)
    notes: list[str] = []
    topo = surface_topology(faces)
    keys_topo, kind, cut_desc = cut_to_disk(vertices, faces, opt.forbidden_edges)
    boundary_cut = kind == "slit" or (kind == "generators" and topo.genus >= 2)
    keys_b = keys_topo if boundary_cut else np.zeros(0, np.int64)
    if topo.genus == 0 and topo.boundaries >= 1:
        keys_short, short_desc = short_boundary_slit(vertices, faces, opt.forbidden_edges)
        if len(keys_short):  # a nearly closed chart: slit it like a sphere (natural boundary on the slit)
            keys_b = np.union1d(keys_b, keys_short)
            keys_topo = np.union1d(keys_topo, keys_short)
            kind = "slit"
            cut_desc = short_desc if topo.is_disk else f"{cut_desc}; {short_desc}"
    q_faces, q_src = split_triangles(faces, keys_b, n)
    n_q = len(q_src)
    d_faces, d_src, d_to_q = _domain(faces, n, keys_topo, q_faces)
    if not surface_topology(d_faces).is_disk:  # a cut graph that does not open the chart is a bug, not input
        raise ConformalError(f"internal error: cutting this {topo.describe()} did not give a disk ({cut_desc})")
    mean_len = np.sqrt(_sq_lengths(vertices, faces)).mean()
    log_scale = 2.0 * np.log(mean_len)

    excluded = np.zeros(len(faces), bool)  # boundary slivers taken out of the solve (see _boundary_slivers)

    def triangulation(fd, src):
        return Triangulation.from_mesh(fd[~excluded], lam_of_edge=lambda E: np.log(
            np.einsum("ed,ed->e", *(2 * [vertices[src[E[:, 1]]] - vertices[src[E[:, 0]]]]))) - log_scale,
            n_vertices=len(src))

    tri = triangulation(d_faces, d_src)
    on_bq = np.zeros(n_q, bool)
    on_bq[boundary_halfedges(q_faces).ravel()] = True
    theta = np.full(n_q, 2.0 * np.pi)
    fixed = np.zeros(n_q, bool)
    u0 = np.zeros(n_q)
    corners_q = np.zeros(0, np.int64)
    if opt.boundary == "FREE":
        fixed |= on_bq
    else:
        loops = boundary_loops(q_faces)
        if len(loops) != 1:
            raise ConformalError(f"a rectangle boundary needs a disk-like island; this one is a {topo.describe()}")
        loop = loops[0]
        if opt.corners is not None:
            want = np.asarray(opt.corners, np.int64)
            on_loop = np.isin(q_src[loop], want)
            corners_q = np.unique(loop[on_loop])
            _, first = np.unique(q_src[corners_q], return_index=True)
            corners_q = corners_q[first]
            if len(corners_q) != 4:
                raise ConformalError(f"a rectangle needs exactly 4 corner vertices on the boundary; got {len(corners_q)}")
        else:
            corners_q = loop[_auto_corners(vertices, q_faces, q_src, loop)]
        theta[loop] = np.pi
        theta[corners_q] = 0.5 * np.pi
        corners_at = np.bincount(q_faces.ravel(), minlength=n_q)
        ears = np.setdiff1d(loop[corners_at[loop] == 1], corners_q)
        if len(ears):
            raise ConformalError(
                f"a rectangle boundary cannot pass straight through {len(ears)} boundary vertices that belong to a "
                "single triangle; choose them as corners or add an edge there"
            )
    if opt.fixed_u is not None:
        idx = np.asarray(opt.fixed_u[0], np.int64)
        val = np.broadcast_to(np.asarray(opt.fixed_u[1], float), idx.shape)
        value_of = np.full(n, np.nan)
        value_of[idx] = val
        sel = np.isfinite(value_of[q_src])
        fixed[sel] = True
        u0[sel] = value_of[q_src[sel]]

    flip_mode = opt.flips
    total_iters = 0

    def solve(t, to_q, fx, th, start, tol=opt.tol, max_iter=200, flips=None, chord=False):
        nonlocal total_iters, flip_mode
        res = solve_conformal(t, th, fx, vertex_var=to_q, u0=start, flips=flips or flip_mode, tol=tol,
                              max_iter=max_iter, chord=chord)
        total_iters += res.iterations
        if res.used_flips and flip_mode == "AUTO":
            flip_mode = "DEMAND"  # later solves of this chart start right away with flips on demand
        return res

    res = solve(tri, d_to_q, fixed, theta, u0)
    if opt.boundary == "FREE":
        for _ in range(8):  # each round re-solves once; nested slivers need a few at most
            if not _boundary_slivers(res, d_faces, d_to_q, fixed, excluded):
                break
            tri = triangulation(d_faces, d_src)
            res = solve(tri, d_to_q, fixed, theta, np.where(fixed, 0.0, res.u))
        if excluded.any():
            notes.append(f"{int(excluded.sum())} boundary slivers placed after the solve (their apex kept u = 0)")
    # --- cones ---------------------------------------------------------------------------
    candidates = ~fixed & ~on_bq
    candidates[corners_q] = False
    cones: list[int] = []
    if opt.cone_mode == "COUNT":
        limit, threshold = opt.cone_count, -1.0
    elif opt.cone_mode == "AUTO":
        limit, threshold = opt.cone_count, opt.max_scale
    else:
        limit, threshold = opt.max_auto_cones, opt.scale_cap
    by_area = opt.cone_mode == "COUNT" and opt.cone_rule == "AREA"
    n_d = len(d_src)
    to_q = sp.csr_matrix((np.ones(n_d), (np.arange(n_d), d_to_q)), shape=(n_d, n_q))
    if by_area:
        q_pos = vertices[q_src]
        p3 = vertices[faces]
        q_area = 0.5 * np.linalg.norm(np.cross(p3[:, 1] - p3[:, 0], p3[:, 2] - p3[:, 0]), axis=1)
        q_average = face_average(q_faces, n_q)
        q_tree = cKDTree(q_pos)

    def hessian_factor(r, fx):
        """``b ↦ H_FF⁻¹ b`` with eq. (10) at ``r.u`` over the free vertices of ``fx``."""
        t_now = r.triangulation
        cot = en.triangle_cotangents(t_now.corner_lam(r.u[d_to_q]))
        H = (to_q.T @ en.cotan_matrix(t_now.faces, cot, n_d, scale=0.25) @ to_q).tocsr()
        free = np.flatnonzero(~fx)
        return factorize_spd(H[free][:, free])

    def place_cones(rule, res, fixed, candidates, factor=None):
        """Greedy placement by ``rule`` from the cone-free solution; ``(cones, res, fixed)``.

        Each round predicts the effect of a cone to first order (:func:`.cones.cone_updates`) with the
        factorised Hessian of the previous Newton step (one back-substitution per candidate), places the
        chosen cone and starts Newton from the predicted ``u``: up to ``CONE_PLACEMENT_STEPS`` chord steps
        with one factorisation, which the next round reuses.
        """
        fixed, candidates, cones = fixed.copy(), candidates.copy(), []
        while len(cones) < limit and float(np.abs(res.u).max()) > max(threshold, 1e-6):
            if factor is None:
                factor = hessian_factor(res, fixed)
            if rule == "AREA":
                pool = area_candidates(res.u, candidates, q_faces, q_area, q_pos, tree=q_tree)
                if len(pool) == 0:
                    break
                pred, D = score_cones(res.u, fixed, pool, factor, q_faces, q_area, q_average)
                best = int(np.argmin(pred))
                if not np.isfinite(pred[best]):
                    break
                c, du = int(pool[best]), D[:, best]
            else:
                c = next_cone(res.u, candidates)
                if c < 0:
                    break
                du = cone_updates(res.u, fixed, [c], None, solve=factor)[:, 0]
            cones.append(c)
            candidates[c] = False
            fixed[c] = True
            start = res.u + du if np.isfinite(du).all() else res.u.copy()
            start[c] = 0.0
            # placement needs only the next choice: from the predicted u, chord-Newton steps of the 2008
            # energy (ch. 10 §5.1 uses one Newton step); the final solve below is to full accuracy
            res = solve(tri, d_to_q, fixed, theta, start, tol=CONE_PLACEMENT_TOL, max_iter=CONE_PLACEMENT_STEPS,
                        flips="NEVER", chord=True)
            factor = res.factor
        return cones, res, fixed

    if by_area:
        # greedy is not optimal: the area rule wins on scans (Nefertiti 0.46 against 0.80 for argmax |u|),
        # argmax |u| can win on a few smooth shapes; keep the set with less area distortion. The argmax |u|
        # set is first predicted to first order from the cone-free solution (one back-substitution per cone,
        # :func:`.cones.multi_cone_update`) and placed with Newton only if that prediction comes within
        # MAX_U_SCREEN of the area set's, predicted the same way (measured: the two predictions differ as
        # the placed sets do, to 0.01; fandisk 0.256 / 0.299, spot 0.654 / 0.671, spot with a hole 0.676 / 0.779)
        factor0 = hessian_factor(res, fixed) if limit > 0 and float(np.abs(res.u).max()) > 1e-6 else None
        area_set = place_cones("AREA", res, fixed, candidates, factor0)
        predicted_area = predicted_max_u = np.inf
        if area_set[0]:
            columns: dict = {}

            def predicted_u(cone_list):
                return res.u + multi_cone_update(res.u, fixed, cone_list, factor0, columns)

            predicted_area = area_deviation(predicted_u(area_set[0]), q_faces, q_area, q_average)
            seq, cand = [], candidates.copy()
            while len(seq) < limit:  # the argmax |u| sequence of the first-order model
                c = next_cone(predicted_u(seq), cand)
                if c < 0:
                    break
                seq.append(c)
                cand[c] = False
            predicted_max_u = area_deviation(predicted_u(seq), q_faces, q_area, q_average)
        placed = [area_set]
        if predicted_max_u < (1.0 + MAX_U_SCREEN) * predicted_area:
            placed.append(place_cones("MAX_U", res, fixed, candidates, factor0))
        spread = [area_deviation(r.u, q_faces, q_area, q_average) for _, r, _ in placed]
        cones, res, fixed = placed[int(np.argmin(spread))]
    else:
        cones, res, fixed = place_cones("MAX_U", res, fixed, candidates)
    if opt.cone_mode == "OFF" and cones:
        notes.append(f"added {len(cones)} cones to keep |u| ≤ {opt.scale_cap:g}")
    cones_q = np.array(cones, np.int64)
    keys_all = keys_topo
    cone_desc = ""
    if len(cones_q):
        # one copy of each cone in the topological domain; a copy already on its boundary needs no path
        any_copy = np.zeros(n_q, np.int64)
        any_copy[d_to_q] = np.arange(len(d_to_q))
        nd = len(d_src)
        forbid_d = None
        if opt.forbidden_edges is not None and len(opt.forbidden_edges):
            ka = np.stack([d_faces.ravel(), d_faces[:, [1, 2, 0]].ravel()], 1)
            kd = edge_keys(ka[:, 0], ka[:, 1], nd)
            forbid_d = np.unique(kd[np.isin(edge_keys(d_src[ka[:, 0]], d_src[ka[:, 1]], n), opt.forbidden_edges)])
        path_keys_d = paths_to_boundary(vertices[d_src], d_faces, any_copy[cones_q], forbid_d)
        a, b = path_keys_d // nd, path_keys_d % nd
        keys_cone = np.unique(edge_keys(d_src[a], d_src[b], n))
        keys_all = np.union1d(keys_topo, keys_cone)
        cone_desc = f"{len(cones_q)} cones joined to the boundary along {len(keys_cone)} edges"
        d_faces, d_src, d_to_q = _domain(faces, n, keys_all, q_faces)
        tri = triangulation(d_faces, d_src)
    if len(cones_q) or res.grad_inf >= opt.tol:
        res = solve(tri, d_to_q, fixed, theta, res.u)
    cone_angles = np.zeros(0)
    if len(cones_q):
        alpha = en.triangle_angles(res.triangulation.corner_lam(res.u[d_to_q]))
        cone_angles = en.angle_sums(d_to_q[res.triangulation.faces], alpha, n_q)[cones_q]
        if opt.quantize_cones:
            fixed_q = fixed.copy()
            fixed_q[cones_q] = False
            total = None
            if not fixed_q.any():
                others = np.ones(n_q, bool)
                others[cones_q] = False
                total = np.pi * len(faces) - theta[others].sum()
            try:
                q_angles = quantize_cone_angles(cone_angles, total)
            except ValueError as exc:
                raise ConformalError(f"cone angles cannot be quantised: {exc}") from exc
            theta_q = theta.copy()
            theta_q[cones_q] = q_angles
            res = solve(tri, d_to_q, fixed_q, theta_q, res.u)
            cone_angles = q_angles
    if not res.converged:
        notes.append(f"Newton stopped at ‖∇E‖∞ = {res.grad_inf:.2e} after {res.iterations} iterations")
    # --- layout --------------------------------------------------------------------------
    u_split = res.u[d_to_q]
    Z = layout_corners(res.triangulation, u_split)
    z, spread = corners_to_vertices(res.triangulation.faces, Z, len(d_src))
    extent = max(np.ptp(z.real), np.ptp(z.imag), 1e-300)
    if spread.max() > 1e-6 * extent:
        notes.append(f"layout closes only to {spread.max() / extent:.1e} of the island size")
    rep = RepairReport()
    if opt.repair:
        z, rep = repair_uv(vertices[d_src], d_faces, z)
        if rep.bad_before:
            notes.append(rep.describe())
    if opt.boundary == "RECTANGLE":
        # first corner at the origin, second on the positive x axis
        c_d = np.zeros(n_q, np.int64)
        c_d[d_to_q] = np.arange(len(d_to_q))
        loop = boundary_loops(q_faces)[0]
        zc = z[c_d[loop[np.isin(loop, corners_q)]]]  # corners in boundary order
        rot = np.conj(zc[1] - zc[0]) / max(abs(zc[1] - zc[0]), 1e-300)
        z = (z - zc[0]) * rot
    z = z * mean_len
    uv = np.stack([z.real, z.imag], axis=-1)[d_faces]
    cut_pairs = np.stack([keys_all // n, keys_all % n], 1) if len(keys_all) else np.zeros((0, 2), np.int64)
    u_in = np.zeros(n)
    u_in[q_src[::-1]] = res.u[::-1]  # first copy wins
    desc = "; ".join(x for x in (cut_desc if kind != "none" else "", cone_desc) if x)
    return ChartResult(
        uv=uv,
        corner_vertex=d_faces,
        vertex_source=d_src,
        u=u_in,
        iterations=total_iters,
        grad_inf=res.grad_inf,
        max_abs_u=float(np.abs(res.u).max()) if n_q else 0.0,
        ptolemy_flips=res.flips,
        cones=q_src[cones_q],
        cone_angles=cone_angles,
        cut_edges=cut_pairs,
        cut_description=desc,
        topology=topo.describe(),
        repair=rep,
        notes=notes,
    )
