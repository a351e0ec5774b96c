"""Colour maps for visualising scalar fields as vertex colours (no bpy).

Colours are returned in **linear** RGB(A) float, which is what Blender's
FLOAT_COLOR attributes store; the map itself is defined in sRGB.
"""

from __future__ import annotations

import numpy as np

__all__ = ["srgb_to_linear", "symmetric_limit", "diverging_colors"]

# Moreland's "cool to warm" diverging map, sampled at t = 0, 0.25, 0.5, 0.75, 1 (sRGB).
_COOLWARM = np.array(
    [
        [0.230, 0.299, 0.754],
        [0.552, 0.690, 0.996],
        [0.865, 0.865, 0.865],
        [0.958, 0.604, 0.483],
        [0.706, 0.016, 0.150],
    ]
)


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """IEC 61966-2-1 sRGB transfer function inverted, elementwise."""
    c = np.asarray(c, float)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def symmetric_limit(values: np.ndarray, low_percentile: float = 2.0, high_percentile: float = 98.0) -> float:
    """``max(|P_low|, |P_high|)`` of the finite values: a clip range symmetric about 0."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if len(v) == 0:
        return 1.0
    lim = float(max(abs(np.percentile(v, low_percentile)), abs(np.percentile(v, high_percentile))))
    return lim if lim > 0 else 1.0


def diverging_colors(values: np.ndarray, limit: float | None = None) -> np.ndarray:
    """Map values to ``(n, 4)`` linear RGBA: blue (−limit) → grey (0) → red (+limit).

    ``limit`` defaults to :func:`symmetric_limit` (2nd/98th percentile), so a
    few extreme vertices do not wash out the map; values beyond are clipped.
    """
    v = np.asarray(values, float)
    lim = symmetric_limit(v) if limit is None else float(limit)
    t = np.clip(np.nan_to_num(v / lim, nan=0.0), -1.0, 1.0) * 0.5 + 0.5
    x = np.linspace(0.0, 1.0, len(_COOLWARM))
    rgb = np.stack([np.interp(t, x, _COOLWARM[:, k]) for k in range(3)], axis=1)
    return np.column_stack([srgb_to_linear(rgb), np.ones(len(v))])
