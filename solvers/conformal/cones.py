"""Cone singularities: greedy placement (ch. 10 §5.1) and quantisation of cone angles (§6).

A *free cone* is a vertex whose ``u`` is fixed at 0 and whose angle sum is
left free (§4.2): the limit of a tiny hole with natural boundary conditions.
Greedy placement puts the next cone at ``argmax |u|`` of the current solution
and re-solves (warm started), which reduces the variation of ``u`` — the
length distortion — most where it is worst.

Quantisation rounds each cone's angle sum to the nearest positive multiple of
π/2; when the angle sums are all prescribed (no fixed ``u``), Gauss–Bonnet
fixes their total, and the angle rounded furthest in the offending direction
is moved by π/2 until the total matches (§6: this minimises the largest
rounding error).
"""

from __future__ import annotations

import numpy as np

__all__ = ["quantize_cone_angles", "next_cone"]

QUARTER = 0.5 * np.pi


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
