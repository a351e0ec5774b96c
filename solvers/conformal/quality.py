"""Distortion measures of a UV map, shared by the solver report, the tests and the benchmarks.

For each triangle the linear map ``J`` from the triangle (in its own plane,
3D units) to UV has singular values ``σ1 ≥ σ2``:

* quasi-conformal distortion ``qc = σ1 / σ2`` (1 = angles preserved), the
  ``‖qc‖`` of ch. 10 §7 when averaged with 3D-area weights;
* area ratio ``|det J| = A_uv / A_3D``; the *area distortion* of an island is
  the area-weighted standard deviation of ``log(A_uv/A_3D)`` after removing its
  weighted mean (so a uniform scale does not count);
* a *flip* is a triangle whose UV orientation disagrees with the majority of
  its island; *degenerate* (zero area) means ``|2 A_uv| ≤ 1e-12 · d²`` with ``d``
  the island's UV bounding-box diagonal — below what float32 UVs resolve.

Inputs are per-corner arrays: ``p3 (m, 3, 3)`` 3D positions, ``uv (m, 3, 2)``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["TriangleDistortion", "triangle_distortion", "QualityReport", "uv_quality", "polygon_distortion",
           "DEGENERATE_TOL"]

DEGENERATE_TOL = 1e-12


@dataclass
class TriangleDistortion:
    """Per triangle: ``area3d (m,)`` ≥ 0, ``area_uv (m,)`` signed (counter-clockwise > 0), ``qc (m,)`` (inf if degenerate), ``log_area (m,)``."""

    area3d: np.ndarray
    area_uv: np.ndarray
    qc: np.ndarray
    log_area: np.ndarray


def triangle_distortion(p3: np.ndarray, uv: np.ndarray) -> TriangleDistortion:
    """σ1/σ2 and the area ratio of every triangle's 3D → UV map (see the module docstring)."""
    p3 = np.asarray(p3, float)
    uv = np.asarray(uv, float)
    e1 = p3[:, 1] - p3[:, 0]
    e2 = p3[:, 2] - p3[:, 0]
    l1 = np.linalg.norm(e1, axis=1)
    n = np.cross(e1, e2)
    area2 = np.linalg.norm(n, axis=1)  # 2 A_3D
    with np.errstate(divide="ignore", invalid="ignore"):
        x2 = np.einsum("md,md->m", e2, e1) / l1
        y2 = area2 / l1
        w1 = uv[:, 1] - uv[:, 0]
        w2 = uv[:, 2] - uv[:, 0]
        # J [l1 x2; 0 y2] = [w1 w2]  →  J = [w1, (w2 − x2/l1 w1)/y2]
        c0 = w1 / l1[:, None]
        c1 = (w2 - (x2 / l1)[:, None] * w1) / y2[:, None]
        det = c0[:, 0] * c1[:, 1] - c0[:, 1] * c1[:, 0]
        # J = conformal part (p, q) + anticonformal part (r, s): σ1,2 = |z1| ± |z2| (exact to round-off
        # even when J is nearly a similarity, unlike the root of frob² − 4 det²)
        z1 = 0.5 * np.hypot(c0[:, 0] + c1[:, 1], c0[:, 1] - c1[:, 0])
        z2 = 0.5 * np.hypot(c0[:, 0] - c1[:, 1], c0[:, 1] + c1[:, 0])
        qc = (z1 + z2) / np.abs(z1 - z2)
        area_uv = 0.5 * (w1[:, 0] * w2[:, 1] - w1[:, 1] * w2[:, 0])
        log_area = np.log(np.abs(det))
    qc = np.where(np.isfinite(qc), qc, np.inf)
    return TriangleDistortion(0.5 * area2, area_uv, qc, log_area)


@dataclass
class QualityReport:
    """Summary over all triangles (islands pooled; weights are 3D areas).

    mean_qc / max_qc over non-degenerate triangles; area_std = area-weighted std of
    ``log(A_uv/A_3D)`` with each island's weighted mean removed; flips; degenerate;
    n_triangles.
    """

    mean_qc: float
    max_qc: float
    area_std: float
    flips: int
    degenerate: int
    n_triangles: int

    def as_dict(self) -> dict:
        return asdict(self)


def _triangle_terms(p3, uv, island, float32):
    """Shared by :func:`uv_quality` and :func:`polygon_distortion`.

    Returns ``(d, island, n_isl, degenerate, ok, w, dev)``: the per-triangle
    distortion, compact island labels, zero-area mask, the triangles that count,
    their 3D-area weights (0 elsewhere) and ``log(A_uv/A_3D)`` minus the island's
    weighted mean.
    """
    uv = np.asarray(uv, float)
    if float32:
        uv = uv.astype(np.float32).astype(float)
    m = len(uv)
    island = np.zeros(m, np.int64) if island is None else np.unique(np.asarray(island), return_inverse=True)[1].ravel()
    n_isl = int(island.max()) + 1 if m else 0
    d = triangle_distortion(p3, uv)
    lo = np.full((n_isl, 2), np.inf)
    hi = np.full((n_isl, 2), -np.inf)
    flat_uv = uv.reshape(-1, 2)
    corner_island = np.repeat(island, 3)
    for axis in (0, 1):
        np.minimum.at(lo[:, axis], corner_island, flat_uv[:, axis])
        np.maximum.at(hi[:, axis], corner_island, flat_uv[:, axis])
    diag2 = ((hi - lo) ** 2).sum(1)
    degenerate = np.abs(2 * d.area_uv) <= DEGENERATE_TOL * diag2[island]
    ok = ~degenerate & np.isfinite(d.qc) & (d.area3d > 0)
    w = np.where(ok, d.area3d, 0.0)
    la = np.where(ok, d.log_area, 0.0)
    wi = np.bincount(island, weights=w, minlength=n_isl)
    mean_i = np.bincount(island, weights=w * la, minlength=n_isl) / np.maximum(wi, 1e-300)
    dev = la - mean_i[island]
    return d, island, n_isl, degenerate, ok, w, dev


def uv_quality(p3: np.ndarray, uv: np.ndarray, island: np.ndarray | None = None, *, float32: bool = True) -> QualityReport:
    """Quality of a UV map given per-corner 3D positions and UVs (``island (m,)`` labels, default one).

    ``float32=True`` first rounds the UVs to float32, as Blender stores them.
    """
    m = len(uv)
    d, island, n_isl, degenerate, ok, w, dev = _triangle_terms(p3, uv, island, float32)
    positive = np.bincount(island, weights=(d.area_uv > 0) & ~degenerate, minlength=n_isl)
    negative = np.bincount(island, weights=(d.area_uv < 0) & ~degenerate, minlength=n_isl)
    majority_positive = positive >= negative
    flipped = ~degenerate & np.where(majority_positive[island], d.area_uv < 0, d.area_uv > 0)
    mean_qc = float(np.sum(w * np.where(ok, d.qc, 0)) / w.sum()) if w.sum() > 0 else float("nan")
    max_qc = float(d.qc[ok].max()) if ok.any() else float("nan")
    area_std = float(np.sqrt(np.sum(w * dev**2) / w.sum())) if w.sum() > 0 else float("nan")
    return QualityReport(mean_qc, max_qc, area_std, int(flipped.sum()), int(degenerate.sum()), m)


def polygon_distortion(p3: np.ndarray, uv: np.ndarray, island: np.ndarray | None, triangle_polygon: np.ndarray,
                       n_polygons: int, *, float32: bool = True):
    """Per-polygon distortion for display: ``(qc (P,), log_area (P,))``.

    For each polygon the 3D-area-weighted mean over its triangles
    (``triangle_polygon (m,)``) of ``qc = σ1/σ2`` and of ``log(A_uv/A_3D)``
    minus its island's area-weighted mean — the quantities whose mean and
    standard deviation :func:`uv_quality` reports. Polygons without a
    (non-degenerate) triangle get NaN. A triangle is its own polygon when
    ``triangle_polygon = arange(m)``.
    """
    d, island, n_isl, degenerate, ok, w, dev = _triangle_terms(p3, uv, island, float32)
    tp = np.asarray(triangle_polygon, np.int64)
    wp = np.bincount(tp, weights=w, minlength=n_polygons)
    with np.errstate(divide="ignore", invalid="ignore"):
        qc = np.bincount(tp, weights=w * np.where(ok, d.qc, 0.0), minlength=n_polygons) / wp
        log_area = np.bincount(tp, weights=w * dev, minlength=n_polygons) / wp
    has = wp > 0
    return np.where(has, qc, np.nan), np.where(has, log_area, np.nan)
