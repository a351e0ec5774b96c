"""Resample polylines to a given number of points, uniformly in arc length (bpy-free)."""

from __future__ import annotations

import numpy as np

__all__ = ["resample_polyline", "resample_values"]


def resample_polyline(points, count: int, closed: bool = False) -> np.ndarray:
    """``(count, 3)`` points spaced uniformly in arc length along a polyline ``(k, 3)`` (m).

    Open: the first and last points are kept. Closed: ``count`` points around
    the loop (the closing segment included), starting at the first point.
    Raises ``ValueError`` for NaN, fewer than 2 (closed: 3) distinct points or
    zero length.
    """
    p = np.asarray(points, float).reshape(-1, 3)
    need = 3 if closed else 2
    if not np.isfinite(p).all():
        raise ValueError("the curve has NaN or infinite coordinates")
    if len(p) > 1:
        keep = np.concatenate([[True], np.linalg.norm(np.diff(p, axis=0), axis=1) > 0])
        p = p[keep]
    if closed and len(p) > 1 and np.allclose(p[0], p[-1]):
        p = p[:-1]
    if len(p) < need:
        raise ValueError(f"a {'closed' if closed else 'open'} rod needs at least {need} distinct points, the curve has {len(p)}")
    count = int(count)
    if count < need:
        raise ValueError(f"a {'closed' if closed else 'open'} rod needs at least {need} vertices")
    q = np.vstack([p, p[:1]]) if closed else p
    seg = np.linalg.norm(np.diff(q, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0:
        raise ValueError("the curve has zero length")
    target = np.linspace(0.0, s[-1], count, endpoint=not closed)
    return np.column_stack([np.interp(target, s, q[:, c]) for c in range(3)])


def resample_values(points, values, count: int, closed: bool = False) -> np.ndarray:
    """Per-point scalars ``values`` ``(k,)`` of a polyline ``(k, 3)`` at the ``count`` points that
    :func:`resample_polyline` places (linear in arc length; duplicate points are dropped the same way)."""
    p = np.asarray(points, float).reshape(-1, 3)
    v = np.asarray(values, float).reshape(-1)
    if len(v) != len(p):
        raise ValueError(f"{len(v)} values for {len(p)} points")
    if len(p) > 1:
        keep = np.concatenate([[True], np.linalg.norm(np.diff(p, axis=0), axis=1) > 0])
        p, v = p[keep], v[keep]
    if closed and len(p) > 1 and np.allclose(p[0], p[-1]):
        p, v = p[:-1], v[:-1]
    q = np.vstack([p, p[:1]]) if closed else p
    w = np.concatenate([v, v[:1]]) if closed else v
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
    if s[-1] <= 0:
        raise ValueError("the curve has zero length")
    target = np.linspace(0.0, s[-1], int(count), endpoint=not closed)
    return np.interp(target, s, w)
