"""Measures of polygonal curves (course notes ch. 1, ch. 3 §1.3).

A curve is a ``(k, 3)`` float64 array of points (metres) in traversal order,
open or closed (``closed=True`` joins the last point to the first; do not
repeat the first point at the end). Consecutive duplicate points are dropped.
"""

from __future__ import annotations

import numpy as np

__all__ = ["CurveError", "clean_polyline", "best_fit_plane", "turning_angles", "curve_measures"]


class CurveError(ValueError):
    """Raised for curves that cannot be measured; the message is for the user."""


def clean_polyline(points: np.ndarray, closed: bool, tolerance: float = 1e-12) -> np.ndarray:
    """Drop consecutive duplicates (relative ``tolerance`` × curve extent); check for NaN.

    Returns ``(k', 3)``. Raises :class:`CurveError` for NaN coordinates or
    fewer than 2 distinct points (3 for a closed curve).
    """
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    if not np.isfinite(p).all():
        raise CurveError("the curve has NaN or infinite coordinates")
    if len(p) == 0:
        raise CurveError("the curve has no points")
    extent = float(np.ptp(p, axis=0).max()) if len(p) > 1 else 0.0
    step = np.linalg.norm(np.diff(p, axis=0), axis=1)
    keep = np.concatenate([[True], step > tolerance * max(extent, 1e-300)])
    p = p[keep]
    if closed and len(p) > 1 and np.linalg.norm(p[-1] - p[0]) <= tolerance * max(extent, 1e-300):
        p = p[:-1]
    need = 3 if closed else 2
    if len(p) < need:
        raise CurveError(f"the curve needs at least {need} distinct points, it has {len(p)}")
    return p


def best_fit_plane(points: np.ndarray):
    """Least-squares plane through the points: ``(centroid (3,), basis (2, 3), normal (3,))``.

    The basis rows span the plane and ``normal = basis[0] × basis[1]``. The
    normal's sign is canonical: its largest-magnitude component is positive
    (a curve in the xy plane gets ``+z``), so signed results do not depend on
    the SVD's arbitrary signs.
    """
    c = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - c, full_matrices=True)
    normal = vt[2]
    if normal[np.argmax(np.abs(normal))] < 0:
        normal = -normal
    b0 = vt[0]
    return c, np.stack([b0, np.cross(normal, b0)]), normal


def turning_angles(points: np.ndarray, closed: bool, plane_normal=None) -> np.ndarray:
    """Turning angle at each vertex (radians), signed if ``plane_normal`` is given.

    Without a normal the angle is unsigned (the 3D angle between consecutive
    edge vectors, in ``[0, π]``). With a normal ``ν``, the sign is that of
    ``ν · (e_prev × e_next)``: counter-clockwise seen from the tip of ``ν`` is
    positive (ch. 1 §3). Open curves have no turning angle at their two ends
    (returns ``k − 2`` values); closed ones have ``k``.
    """
    p = np.asarray(points, float)
    if closed:
        e_prev = p - np.roll(p, 1, axis=0)
        e_next = np.roll(p, -1, axis=0) - p
    else:
        e_prev = p[1:-1] - p[:-2]
        e_next = p[2:] - p[1:-1]
    cross = np.cross(e_prev, e_next)
    dot = np.einsum("ij,ij->i", e_prev, e_next)
    if plane_normal is None:
        return np.arctan2(np.linalg.norm(cross, axis=1), dot)
    return np.arctan2(cross @ np.asarray(plane_normal, float), dot)


def curve_measures(points: np.ndarray, closed: bool) -> dict:
    """Length, total curvature and (planar) turning number of a polyline.

    The signed quantities use the curve's projection to its best-fit plane,
    seen from the tip of the canonical normal of :func:`best_fit_plane`: a
    curve in the xy plane traversed counter-clockwise about ``+z`` has turning
    number ``+1``.
    By the discrete turning-number theorem ``total_signed_curvature`` equals
    ``2π × turning_number`` exactly for closed curves (ch. 1 §3).

    Returns a dict with ``length``, ``total_curvature`` (3D, Σ|α|, ≥ 2π for
    closed curves by Fenchel), ``total_signed_curvature`` (planar),
    ``turning_number`` (int, closed curves only, else None),
    ``planarity`` (RMS distance to the best-fit plane / length), ``points``.
    """
    p = clean_polyline(points, closed)
    seg = np.diff(np.vstack([p, p[:1]]) if closed else p, axis=0)
    length = float(np.linalg.norm(seg, axis=1).sum())
    total = float(turning_angles(p, closed).sum())
    c, basis, normal = best_fit_plane(p)
    flat = (p - c) @ basis.T
    flat3 = np.column_stack([flat, np.zeros(len(flat))])
    signed = float(turning_angles(flat3, closed, plane_normal=[0.0, 0.0, 1.0]).sum())
    rms = float(np.sqrt(np.mean(((p - c) @ normal) ** 2)))
    return {
        "length": length,
        "total_curvature": total,
        "total_signed_curvature": signed,
        "turning_number": int(round(signed / (2 * np.pi))) if closed else None,
        "planarity": rms / length if length > 0 else 0.0,
        "points": int(len(p)),
        "plane_normal": normal.tolist(),
    }
