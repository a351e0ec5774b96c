"""Measurements on rod states used by the validation tests and benchmarks (ch. 6 §9)."""

from __future__ import annotations

import numpy as np

__all__ = ["circle_points", "out_of_plane_mode_amplitude", "michell_threshold", "tangent_deviation", "fit_tanh_envelope"]


def circle_points(n: int, radius: float = 1.0, *, perturbation: float = 0.0, mode: int = 2) -> np.ndarray:
    """``(n, 3)`` vertices of a ring of ``radius`` (m) in the xy plane, vertex k at angle 2πk/n,
    lifted out of plane by ``perturbation · cos(mode · φ)`` (m)."""
    phi = 2.0 * np.pi * np.arange(n) / n
    return np.column_stack([radius * np.cos(phi), radius * np.sin(phi), perturbation * np.cos(mode * phi)])


def out_of_plane_mode_amplitude(x: np.ndarray, mode: int = 2) -> float:
    """Amplitude (m) of the Fourier mode ``mode`` of a ring's out-of-plane displacement.

    The plane is the least-squares plane through the points (so rigid tilts
    and translations do not count); angles are measured around the centroid in
    that plane. For ``z = a cos(mode φ + c)`` it returns ``|a|``.
    """
    x = np.asarray(x, float)
    c = x.mean(axis=0)
    d = x - c
    _, _, vt = np.linalg.svd(d, full_matrices=False)
    normal = vt[2]
    z = d @ normal
    phi = np.arctan2(d @ vt[1], d @ vt[0])
    return float(2.0 * np.abs(np.mean(z * np.exp(-1j * mode * phi))))


def michell_threshold(beta_over_alpha: float) -> float:
    """Continuum critical twist of Michell's instability, ``Θ_c = 2π√3 α/β`` (rad) for a ring (Goriely 2006)."""
    return 2.0 * np.pi * np.sqrt(3.0) / beta_over_alpha


def tangent_deviation(x: np.ndarray, axis) -> np.ndarray:
    """Angle φ^j = arccos(t^j · axis) per edge of a polyline ``(k, 3)`` (rad)."""
    e = np.diff(x, axis=0)
    t = e / np.linalg.norm(e, axis=1)[:, None]
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    return np.arccos(np.clip(t @ a, -1.0, 1.0))


def fit_tanh_envelope(s: np.ndarray, envelope: np.ndarray, s_center: float | None = None, *, s_star0: float = 0.4):
    """Least-squares fit of ``f(s) = tanh²((s − s_c)/s*)`` to measured envelope values.

    ``s`` arc length (m) and ``envelope`` values in [0, 1] (the helical
    buckling envelope ``(cos φ − cos φ0)/(1 − cos φ0)``); ``s_center`` the
    centre of the localised pattern (fitted too if None). Returns
    ``(s_star, s_center, residual_linf)``. Gauss–Newton with a
    scipy least-squares solver.
    """
    from scipy.optimize import least_squares

    s = np.asarray(s, float)
    f = np.asarray(envelope, float)

    def model(p):
        sc = p[1] if s_center is None else s_center
        return np.tanh((s - sc) / p[0]) ** 2

    p0 = np.array([s_star0, s[np.argmin(f)] if s_center is None else s_center])
    res = least_squares(lambda p: model(p) - f, p0, bounds=([1e-6, s.min()], [np.inf, s.max()]))
    fit = model(res.x)
    sc = res.x[1] if s_center is None else s_center
    return float(res.x[0]), float(sc), float(np.abs(fit - f).max())
