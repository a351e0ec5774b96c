"""Strain limiting of a linearised cloth step: no edge ends a step longer or shorter than ``(1 ± limit)``
of its rest length.

A linearly implicit step (:mod:`.linear_implicit`) sees each spring only along its direction at the step's
start, so an edge that turns by φ within the step comes out stretched by ``1/cos φ − 1`` with no force
against it in the solve (25° gives 10 %). Measured on the cloth benchmark's 40 × 40 cotton scenes at 2
substeps per frame: on the flag in wind the largest stretch added within a substep is 10 % in half of the
substeps and up to 60 %; on the drape landing on a sphere the stretches reach 35–80 % (while friction was
applied after the solve, the contacts' static friction then held them: at the last frame 1 % of the edges
over 35 %, the longest 82 %), where the nonlinear backward Euler solve of the same steps keeps every edge
within 0.2 %.

After the step each edge outside the band is brought back to its edge, its two ends moved along it in
inverse proportion to their masses (Provot 1995, "Deformation constraints in a mass-spring model to
describe rigid cloth behavior"; Bridson, Fedkiw & Anderson 2002 §7 apply it to velocities): equal and
opposite central corrections, so linear and angular momentum are unchanged; a vertex of zero inverse mass
(pinned) does not move. Each sweep corrects in full an independent set of the edges outside the band (no
two sharing a vertex, the worst first), until none is more than ``tolerance`` (relative to the limit)
outside it, or ``max_sweeps``; what is left is corrected after the next step. Measured on a 58 % spike of
the benchmark flag: Jacobi sweeps averaging each vertex's corrections needed 141 sweeps to clear it, these
68. (Goldenthal et al. 2007's fast projection, a Newton iteration on the set's constraints, took 7 but
diverged on the drape, where a triangle mesh's held edges outnumber its vertices' freedoms.) Only the
violated edges and their neighbours are touched: a step without violations costs one length evaluation
of every edge.
"""

from __future__ import annotations

import numpy as np

__all__ = ["EdgeIncidence", "limit_strain"]


class EdgeIncidence:
    """The edges at each vertex, as CSR arrays: ``edges[ids[start[v]:start[v + 1]]]`` are vertex ``v``'s.

    ``edges`` ``(k, 2)`` int; ``n`` vertices."""

    def __init__(self, edges, n):
        edges = np.asarray(edges, np.int64)
        ends = edges.ravel()
        order = np.argsort(ends, kind="stable")
        self.ids = (order // 2).astype(np.int64)
        self.start = np.concatenate([[0], np.cumsum(np.bincount(ends, minlength=n))]).astype(np.int64)

    def around(self, vertices) -> np.ndarray:
        """The distinct edges ``(j,)`` touching any of ``vertices``."""
        vertices = np.asarray(vertices, np.int64)
        first, count = self.start[vertices], self.start[vertices + 1] - self.start[vertices]
        total = int(count.sum())
        if total == 0:
            return np.zeros(0, np.int64)
        offsets = np.repeat(first - np.cumsum(count) + count, count) + np.arange(total)
        return np.unique(self.ids[offsets])


def limit_strain(x, edges, rest_lengths, inverse_masses, limit, *, incidence=None, tolerance=0.02,
                 max_sweeps=20):
    """Positions with every edge's strain within ``±limit``, and counts.

    Parameters
    ----------
    x : ``(n, 3)`` m, positions after the step (not modified).
    edges : ``(k, 2)`` int, vertex pairs.
    rest_lengths : ``(k,)`` m, their rest lengths (> 0).
    inverse_masses : ``(n,)`` 1/kg; 0 holds a vertex in place (pins).
    limit : the largest strain ``| |e|/|ē| − 1 |`` allowed (dimensionless, > 0).
    incidence : an :class:`EdgeIncidence` of ``edges`` (made here if not given; keep one for repeated calls).
    tolerance : an edge counts as inside the band up to ``tolerance × limit`` (relative) outside it.
    max_sweeps : sweeps at most (what is left outside the band stays for the next step).

    Returns
    -------
    ``(y, limited, sweeps)``: ``y`` ``(n, 3)`` the corrected positions (``x`` itself when every edge was
    inside the band), ``limited`` the number of distinct edges corrected, ``sweeps`` the sweeps taken.
    """
    edges = np.asarray(edges, np.int64)
    rest_lengths = np.asarray(rest_lengths, float)
    w = np.asarray(inverse_masses, float)
    lo = (1.0 - limit * (1.0 + tolerance)) * rest_lengths
    hi = (1.0 + limit * (1.0 + tolerance)) * rest_lengths

    movable = w[edges[:, 0]] + w[edges[:, 1]] > 0.0  # an edge with both ends held cannot be corrected

    def outside(y, ids):
        d = y[edges[ids, 1]] - y[edges[ids, 0]]
        ln = np.sqrt(np.einsum("ij,ij->i", d, d))
        return ids[((ln > hi[ids]) | (ln < lo[ids])) & movable[ids]]

    d = x[edges[:, 1]] - x[edges[:, 0]]  # every edge, once (no index array): the common no-violation step
    ln = np.sqrt(np.einsum("ij,ij->i", d, d))
    active = np.flatnonzero(((ln > hi) | (ln < lo)) & movable)
    if len(active) == 0:
        return x, 0, 0
    if incidence is None:
        incidence = EdgeIncidence(edges, len(x))
    y = np.array(x, float)
    touched = [active]
    sweeps = 0
    while len(active) and sweeps < max_sweeps:
        sweeps += 1
        i, j = edges[active, 0], edges[active, 1]
        wi, wj = w[i], w[j]
        d = y[j] - y[i]
        ln = np.sqrt(np.einsum("ij,ij->i", d, d))
        target = np.clip(ln, (1.0 - limit) * rest_lengths[active], (1.0 + limit) * rest_lengths[active])
        # the change of length each edge needs, split by inverse mass: i moves along ê, j against it
        excess = ((ln - target) / (np.maximum(ln, 1e-300) * (wi + wj)))[:, None] * d
        # an independent set of them (no two sharing a vertex), the worst first: each vertex takes the worst
        # violated edge at it, and an edge taken at both of its ends is corrected in full this sweep
        vertices, local = np.unique(np.concatenate([i, j]), return_inverse=True)
        m, k = len(vertices), len(active)
        rank = np.empty(k, np.int64)
        rank[np.argsort(-np.abs(ln - target) / rest_lengths[active], kind="stable")] = np.arange(k)
        best = np.full(m, k, np.int64)
        np.minimum.at(best, local[:k], rank)
        np.minimum.at(best, local[k:], rank)
        chosen = (best[local[:k]] == rank) & (best[local[k:]] == rank)
        y[i[chosen]] += wi[chosen, None] * excess[chosen]
        y[j[chosen]] -= wj[chosen, None] * excess[chosen]
        moved = np.union1d(i[chosen], j[chosen])
        active = outside(y, np.union1d(active, incidence.around(moved)))
        touched.append(active)
    return y, len(np.unique(np.concatenate(touched))), sweeps
