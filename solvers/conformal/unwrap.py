"""Conformal unwrap of a whole (selected) polygon mesh: islands → charts → per-loop UVs.

:func:`unwrap_mesh` is the solver entry point of the Blender operator
(``uv.ddg_conformal_unwrap``); it takes plain arrays (the fields of
:class:`ddg_addon.bridge.MeshArrays`) and returns per-loop UVs, so nothing
here imports bpy. Steps:

1. islands (:mod:`.islands`), validated together (:mod:`solvers.mesh_checks`:
   NaN, zero-area or non-manifold input raises :class:`MeshError` before any
   work is done);
2. each island unwrapped as a chart (:func:`.chart.unwrap_chart`); n-gon
   diagonals are never cut;
3. islands with pinned loops are aligned to their pins by a similarity
   transform (1 pin: translation, at 3D-area scale; 2 pins: exact; ≥ 3:
   least squares, residual reported; pinned loops keep their UVs exactly);
   the other islands are scaled so their UV area equals their 3D area and
   placed side by side in rows (Blender's packer replaces this placement when
   the operator packs);
4. quality (:mod:`.quality`) of the result, as stored (float32); with
   ``distortion=True`` also per polygon (``qc = σ1/σ2`` and the log area
   ratio about its island's mean, n-gons the area-weighted mean of their
   triangles) for the operator's distortion attributes.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..mesh_checks import MeshError, validate_triangle_mesh
from .chart import ChartOptions, unwrap_chart
from .islands import Islands, polygon_loop_next, split_islands
from .quality import QualityReport, polygon_distortion, uv_quality
from .topology import edge_keys

__all__ = ["IslandReport", "UnwrapResult", "unwrap_mesh", "align_to_pins", "arrange_islands"]


@dataclass
class IslandReport:
    """What happened to one island (see :class:`.chart.ChartResult` for the solver fields)."""

    triangles: int
    topology: str
    cuts: str
    iterations: int
    max_abs_u: float
    cones: int
    cone_angles: np.ndarray
    ptolemy_flips: int
    repaired: int
    pins: int = 0
    pin_residual: float = 0.0
    notes: list = field(default_factory=list)


@dataclass
class UnwrapResult:
    """Per-loop UVs and the report.

    uv : ``(l, 2)`` float64 (unselected loops keep ``uv_in`` or NaN); loop_mask ``(l,)`` loops written.
    cut_edges : ``(c, 2)`` mesh vertex pairs the solver cut (cut graphs, cone paths).
    polygon_qc, polygon_log_area : ``(p,)`` per-polygon σ1/σ2 and log(A_uv/A_3D) minus the island's
        area-weighted mean (NaN for polygons not unwrapped); None unless ``distortion=True``.
    """

    uv: np.ndarray
    loop_mask: np.ndarray
    islands: list
    cut_edges: np.ndarray
    quality: QualityReport
    iterations: int
    max_abs_u: float
    seconds: float
    triangle_island: np.ndarray
    triangle_loops: np.ndarray
    polygon_qc: np.ndarray | None = None
    polygon_log_area: np.ndarray | None = None

    def summary(self) -> str:
        """The operator's report line."""
        q = self.quality
        return (
            f"{len(self.islands)} islands, {self.iterations} iterations, max |u| {self.max_abs_u:.3g}, "
            f"qc mean {q.mean_qc:.4f} max {q.max_qc:.3g}, flips {q.flips}, zero-area {q.degenerate}, "
            f"{self.seconds:.2f} s"
        )

    def details(self) -> list[str]:
        """Extra report lines: cuts, cones, repairs, pin residuals, notes (one per island that has any)."""
        out = []
        for i, r in enumerate(self.islands):
            parts = []
            if r.cuts:
                parts.append(r.cuts)
            if r.cones:
                angles = ", ".join(f"{np.degrees(a):.0f}°" for a in r.cone_angles[:8])
                parts.append(f"cone angles {angles}{'…' if r.cones > 8 else ''}")
            if r.pins >= 3:
                parts.append(f"{r.pins} pins, similarity residual {r.pin_residual:.3g}")
            parts.extend(r.notes)
            if parts:
                out.append(f"island {i + 1} ({r.topology}): " + "; ".join(parts))
        return out


def align_to_pins(z: np.ndarray, w: np.ndarray, area_scale: float):
    """Similarity ``a z + b`` (complex) taking points ``z (k,)`` onto pinned ``w (k,)``: ``(a, b, rms residual)``.

    One distinct point: translation at ``area_scale``; two: exact; more: least squares.
    """
    zc, wc = z.mean(), w.mean()
    dz = z - zc
    spread = float(np.sum(np.abs(dz) ** 2))
    if spread <= 1e-24 * max(float(np.max(np.abs(z))) ** 2, 1e-300):
        a = complex(area_scale)
    else:
        a = complex(np.sum((w - wc) * np.conj(dz)) / spread)
    b = wc - a * zc
    res = float(np.sqrt(np.mean(np.abs(a * z + b - w) ** 2)))
    return a, b, res


def arrange_islands(uv: np.ndarray, island: np.ndarray, movable: np.ndarray, margin: float = 0.02):
    """Place the movable islands in rows (by decreasing height) and fit everything into [0, 1]².

    ``uv (t, 3, 2)`` corner UVs, ``island (t,)`` labels, ``movable (n_islands,)``.
    Islands that do not move (pinned) keep their UVs. One step per island.
    """
    n = len(movable)
    lo = np.full((n, 2), np.inf)
    hi = np.full((n, 2), -np.inf)
    flat = uv.reshape(-1, 2)
    ci = np.repeat(island, 3)
    for ax in (0, 1):
        np.minimum.at(lo[:, ax], ci, flat[:, ax])
        np.maximum.at(hi[:, ax], ci, flat[:, ax])
    size = hi - lo
    mov = np.flatnonzero(movable)
    if len(mov) == 0:
        return uv
    total = float(np.sum(size[mov, 0] * size[mov, 1]))
    width = max(np.sqrt(total) * 1.3, float(size[mov, 0].max()))
    gap = margin * np.sqrt(total)
    offset = np.zeros((n, 2))
    x = y = row_h = 0.0
    for i in mov[np.argsort(-size[mov, 1], kind="stable")]:  # one step per island
        if x > 0 and x + size[i, 0] > width:
            x, y, row_h = 0.0, y + row_h + gap, 0.0
        offset[i] = np.array([x, y]) - lo[i]
        x += size[i, 0] + gap
        row_h = max(row_h, size[i, 1])
    out = uv + np.where(movable[island][:, None, None], offset[island][:, None, :], 0.0)
    if movable.all():
        ext = max(float(out[..., 0].max()), float(out[..., 1].max()), 1e-300)
        out = out / ext
    return out


def _internal_edge_keys(isl: Islands, loop_next: np.ndarray, n_uv: int) -> np.ndarray:
    """Keys (UV vertices) of loop-triangle edges that are n-gon diagonals, not mesh edges."""
    tl = isl.triangle_loops
    a, b = tl, tl[:, [1, 2, 0]]
    real = (loop_next[a] == b) | (loop_next[b] == a)
    ta, tb = isl.triangles, isl.triangles[:, [1, 2, 0]]
    return np.unique(edge_keys(ta[~real], tb[~real], n_uv))


def unwrap_mesh(
    positions: np.ndarray,
    loop_vertices: np.ndarray,
    polygon_loop_start: np.ndarray,
    polygon_sizes: np.ndarray,
    edges: np.ndarray,
    seams: np.ndarray,
    selected_polygons: np.ndarray,
    triangle_loops: np.ndarray,
    triangle_polygons: np.ndarray,
    *,
    options: ChartOptions | None = None,
    uv_in: np.ndarray | None = None,
    pinned: np.ndarray | None = None,
    arrange: bool = True,
    distortion: bool = False,
) -> UnwrapResult:
    """Conformally unwrap the selected polygons; see the module docstring.

    positions ``(n, 3)`` (world units); loops/polygons/edges/triangles as in
    :class:`ddg_addon.bridge.MeshArrays`; ``uv_in (l, 2)`` and ``pinned (l,)``
    the target layer's current UVs and pin flags (pins inside the selection
    anchor their islands). Raises :class:`MeshError` (bad geometry) or
    :class:`.newton.ConformalError` (impossible boundary conditions) before
    returning anything.
    """
    t0 = time.perf_counter()
    opt = options or ChartOptions()
    opt.check()
    positions = np.asarray(positions, float)
    n_loops = len(loop_vertices)
    isl = split_islands(loop_vertices, polygon_loop_start, polygon_sizes, edges, seams, selected_polygons,
                        triangle_loops, triangle_polygons)
    if isl.n_islands == 0:
        raise MeshError("no faces are selected")
    if len(isl.nonmanifold_edges):
        raise MeshError(f"Cannot unwrap: {len(isl.nonmanifold_edges)} non-manifold edges (used by more than two selected faces).")
    uv_vert_pos = positions[isl.uv_vertex_source]
    validate_triangle_mesh(uv_vert_pos, isl.triangles)  # raises MeshError with the user-facing sentence
    loop_next, loop_poly = polygon_loop_next(polygon_loop_start, polygon_sizes)
    internal = _internal_edge_keys(isl, loop_next, len(isl.uv_vertex_source))
    n_uv = len(isl.uv_vertex_source)
    t_count = len(isl.triangles)
    corner_uv = np.zeros((t_count, 3, 2))
    reports: list[IslandReport] = []
    cut_pairs = []
    iterations = 0
    max_u = 0.0
    for verts, local, rows in isl.island_arrays():
        # n-gon diagonals of this island in its local numbering (never cut)
        ka, kb = internal // n_uv, internal % n_uv
        inside = np.isin(ka, verts) & np.isin(kb, verts)
        forbid = edge_keys(np.searchsorted(verts, ka[inside]), np.searchsorted(verts, kb[inside]), len(verts))
        chart_opt = ChartOptions(**{**opt.__dict__, "validate": False, "forbidden_edges": forbid})
        if opt.corners is not None:
            chart_opt.corners = np.flatnonzero(np.isin(isl.uv_vertex_source[verts], opt.corners))
        res = unwrap_chart(uv_vert_pos[verts], local, chart_opt)
        corner_uv[rows] = res.uv
        if len(res.cut_edges):
            cut_pairs.append(isl.uv_vertex_source[verts[res.cut_edges]])
        iterations += res.iterations
        max_u = max(max_u, res.max_abs_u)
        reports.append(IslandReport(
            triangles=len(rows), topology=res.topology, cuts=res.cut_description, iterations=res.iterations,
            max_abs_u=res.max_abs_u, cones=len(res.cones), cone_angles=res.cone_angles,
            ptolemy_flips=res.ptolemy_flips, repaired=res.repair.bad_before, notes=list(res.notes)))
    # --- scale, pins, placement ----------------------------------------------------------------
    tri_isl = isl.triangle_island
    p3 = uv_vert_pos[isl.triangles]
    a3 = 0.5 * np.linalg.norm(np.cross(p3[:, 1] - p3[:, 0], p3[:, 2] - p3[:, 0]), axis=1)
    w1 = corner_uv[:, 1] - corner_uv[:, 0]
    w2 = corner_uv[:, 2] - corner_uv[:, 0]
    auv = 0.5 * np.abs(w1[:, 0] * w2[:, 1] - w1[:, 1] * w2[:, 0])
    n_isl = isl.n_islands
    scale = np.sqrt(np.bincount(tri_isl, a3, n_isl) / np.maximum(np.bincount(tri_isl, auv, n_isl), 1e-300))
    corner_uv = corner_uv * scale[tri_isl][:, None, None]
    movable = np.ones(n_isl, bool)
    if pinned is not None and uv_in is not None:
        pinned = np.asarray(pinned, bool)
        uv_in = np.asarray(uv_in, float)
        corner_pinned = pinned[isl.triangle_loops]  # (t, 3)
        if corner_pinned.any():
            tr, kk = np.nonzero(corner_pinned)
            loops_p = isl.triangle_loops[tr, kk]
            isl_p = tri_isl[tr]
            _, first = np.unique(loops_p, return_index=True)  # one point per pinned loop
            tr, kk, loops_p, isl_p = tr[first], kk[first], loops_p[first], isl_p[first]
            z_all = corner_uv[..., 0] + 1j * corner_uv[..., 1]
            for i in np.unique(isl_p):  # one similarity per pinned island
                sel = isl_p == i
                z = z_all[tr[sel], kk[sel]]
                w = uv_in[loops_p[sel], 0] + 1j * uv_in[loops_p[sel], 1]
                a, b, resid = align_to_pins(z, w, 1.0)
                rows = tri_isl == i
                zi = a * z_all[rows] + b
                corner_uv[rows] = np.stack([zi.real, zi.imag], -1)
                movable[i] = False
                reports[i].pins = int(sel.sum())
                reports[i].pin_residual = resid
            # pinned loops keep their UVs exactly
            corner_uv[corner_pinned] = uv_in[isl.triangle_loops[corner_pinned]]
    if arrange:
        corner_uv = arrange_islands(corner_uv, tri_isl, movable)
    uv = np.full((n_loops, 2), np.nan) if uv_in is None else np.asarray(uv_in, float).copy()
    uv[isl.triangle_loops.ravel()] = corner_uv.reshape(-1, 2)
    loop_mask = np.zeros(n_loops, bool)
    loop_mask[isl.triangle_loops.ravel()] = True
    quality = uv_quality(p3, uv[isl.triangle_loops], tri_isl)
    poly_qc = poly_la = None
    if distortion:
        poly_qc, poly_la = polygon_distortion(p3, uv[isl.triangle_loops], tri_isl,
                                              loop_poly[isl.triangle_loops[:, 0]], len(polygon_sizes))
    cuts = np.unique(np.sort(np.concatenate(cut_pairs), axis=1), axis=0) if cut_pairs else np.zeros((0, 2), np.int64)
    return UnwrapResult(
        uv=uv, loop_mask=loop_mask, islands=reports, cut_edges=cuts, quality=quality, iterations=iterations,
        max_abs_u=max_u, seconds=time.perf_counter() - t0, triangle_island=tri_isl,
        triangle_loops=isl.triangle_loops, polygon_qc=poly_qc, polygon_log_area=poly_la,
    )
