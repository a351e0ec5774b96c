"""Tridiagonal systems over edges of many rods at once (open: tridiagonal, closed: cyclic).

The rods' edges are stored consecutively (see :class:`~.topology.RodTopology`);
the matrix couples each edge to the next one of the same rod and, on a ring,
the last edge to the first. One banded LU (LAPACK ``gbsv`` through
``scipy.linalg.solve_banded``) solves every rod together; the cyclic corners
of rings are removed by one Sherman–Morrison correction per ring, all rings
in the same banded solve (their correction vectors do not overlap).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_banded

from .topology import RodTopology

__all__ = ["solve_edge_tridiagonal"]


def solve_edge_tridiagonal(topo: RodTopology, diag, upper, rhs, lower=None) -> np.ndarray:
    """Solve ``A x = rhs`` for the edge-coupling matrix A of ``topo``.

    Parameters
    ----------
    diag : ``(E,)`` ``A[j, j]``.
    upper : ``(E,)`` ``A[j, next(j)]`` where ``next(j)`` is the following edge
        of the rod (the first edge for a ring's last edge); ignored on an open
        rod's last edge.
    lower : ``(E,)`` ``A[next(j), j]``; defaults to ``upper`` (symmetric A).
    rhs : ``(E,)`` or ``(E, k)``.
    """
    diag = np.asarray(diag, float)
    upper = np.asarray(upper, float)
    lower = upper if lower is None else np.asarray(lower, float)
    b = np.asarray(rhs, float)
    vec = b.ndim == 1
    if vec:
        b = b[:, None]
    E = len(diag)
    last = topo.last_edge
    first = topo.first_edge
    up = upper.copy()
    lo = lower.copy()
    up[last] = 0.0
    lo[last] = 0.0
    d = diag.copy()
    rings = np.flatnonzero(topo.closed)
    if len(rings):
        f, l = first[rings], last[rings]
        a_fl = lower[l]  # A[first, last]: the coupling "next(last) = first" seen from the first row
        a_lf = upper[l]  # A[last, first]
        gamma = -d[f]
        gamma = np.where(gamma == 0, -1.0, gamma)
        d[f] -= gamma
        d[l] -= a_lf * a_fl / gamma
        u = np.zeros(E)
        u[f] = gamma
        u[l] = a_lf
        b = np.column_stack([b, u])
    ab = np.zeros((3, E))
    ab[0, 1:] = up[:-1]
    ab[1] = d
    ab[2, :-1] = lo[:-1]
    y = solve_banded((1, 1), ab, b, check_finite=False)
    if len(rings):
        z = y[:, -1]
        y = y[:, :-1]
        vy = y[f] + (a_fl / gamma)[:, None] * y[l]  # vᵀy per ring, v = e_first + (A[f,l]/γ) e_last
        vz = z[f] + (a_fl / gamma) * z[l]
        coef = vy / (1.0 + vz)[:, None]  # (rings, k)
        ring_of_edge = np.full(topo.n_rods, -1)
        ring_of_edge[rings] = np.arange(len(rings))
        ridx = ring_of_edge[topo.edge_rod]
        mask = ridx >= 0
        y[mask] -= z[mask, None] * coef[ridx[mask]]
    return y[:, 0] if vec else y
