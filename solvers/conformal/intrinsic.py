"""Intrinsic triangulations in Penner coordinates and Ptolemy flips.

The log-lengths ``λ_e = 2 log l_e`` of ch. 10 are Penner coordinates of a
decorated hyperbolic surface (ch. 10 §2.2.1). A *Ptolemy flip* replaces the
diagonal ``ij`` of the quad ``v0, i, v1, j`` (counter-clockwise) by ``v0 v1`` with

    l_{v0 v1} = (l_{v0 i} l_{v1 j} + l_{i v1} l_{j v0}) / l_{ij}

which keeps the length cross ratios — the discrete conformal class — of every
other edge, and commutes with the vertex scaling ``λ̃ = λ + u_i + u_j``: the
flip can be applied to the base ``λ`` and ``u`` kept (Gillespie, Springborn,
Crane 2021, "Discrete conformal equivalence of polyhedral surfaces"). Flipping
every edge that violates the Delaunay condition

    (l_a² + l_b² − l_c²)/(l_a l_b) + (l_d² + l_e² − l_c²)/(l_d l_e) ≥ 0

(``c`` the edge, ``a, b`` and ``d, e`` the other edges of its two triangles;
the sum is ``2 cos γ + 2 cos γ'`` for Euclidean triangles, i.e. ``γ + γ' ≤ π``)
terminates in a Delaunay triangulation, whose triangles satisfy the triangle
inequality, and the conformal energy evaluated on it is a convex C² function
of ``u`` on all of ℝⁿ.

Boundary edges are never flipped. Flips are applied in rounds to sets of
edges no two of which share a triangle, so each round is one vectorised
update.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import unique_edges

__all__ = ["Triangulation", "edge_incidence"]


def edge_incidence(face_edge: np.ndarray, n_edges: int):
    """``(edge_face (e, 2), edge_corner (e, 2))``: the faces of each edge and the corner opposite it.

    Boundary edges have ``edge_face[e, 1] == -1``. Raises ``ValueError`` for an
    edge used by more than two triangles.
    """
    m = len(face_edge)
    flat = face_edge.ravel()
    counts = np.bincount(flat, minlength=n_edges)
    if (counts > 2).any():
        raise ValueError(f"{int((counts > 2).sum())} edges are used by more than two triangles")
    order = np.argsort(flat, kind="stable")
    first = np.zeros(n_edges + 1, np.int64)
    np.cumsum(counts, out=first[1:])
    edge_face = -np.ones((n_edges, 2), np.int64)
    edge_corner = -np.ones((n_edges, 2), np.int64)
    slot = np.arange(len(flat)) - first[flat[order]]
    edge_face[flat[order], slot] = order // 3
    edge_corner[flat[order], slot] = order % 3
    return edge_face, edge_corner


@dataclass
class Triangulation:
    """A (possibly intrinsic) triangulation with Penner coordinates.

    faces ``(m, 3)`` vertex indices, counter-clockwise; face_edge ``(m, 3)`` the
    edge opposite each corner; edges ``(e, 2)`` vertex pairs; edge_face /
    edge_corner ``(e, 2)`` (``-1`` in the second slot on boundary edges);
    lam ``(e,)`` base log-lengths (the scale factor ``u`` is applied on top).
    ``n_flips`` counts the Ptolemy flips applied so far.
    """

    faces: np.ndarray
    face_edge: np.ndarray
    edges: np.ndarray
    edge_face: np.ndarray
    edge_corner: np.ndarray
    lam: np.ndarray
    n_vertices: int
    n_flips: int = 0

    @classmethod
    def from_mesh(cls, faces: np.ndarray, lam_of_edge=None, vertices: np.ndarray | None = None,
                  n_vertices: int | None = None):
        """Build from ``faces (m, 3)`` and either 3D ``vertices (n, 3)`` or ``lam_of_edge(edges) -> (e,)``."""
        faces = np.asarray(faces, np.int64)
        edges, face_edge = unique_edges(faces)
        edge_face, edge_corner = edge_incidence(face_edge, len(edges))
        if vertices is not None:
            d = vertices[edges[:, 1]] - vertices[edges[:, 0]]
            lam = np.log(np.einsum("ed,ed->e", d, d))
            n = len(vertices)
        else:
            lam = np.asarray(lam_of_edge(edges), float)
            n = int(faces.max()) + 1 if n_vertices is None else int(n_vertices)
        return cls(faces.copy(), np.array(face_edge), np.array(edges), edge_face, edge_corner, np.array(lam, float), n)

    def copy(self) -> "Triangulation":
        return Triangulation(self.faces.copy(), self.face_edge.copy(), self.edges.copy(), self.edge_face.copy(),
                             self.edge_corner.copy(), self.lam.copy(), self.n_vertices, self.n_flips)

    @property
    def interior_edges(self) -> np.ndarray:
        return np.flatnonzero(self.edge_face[:, 1] >= 0)

    def corner_lam(self, u: np.ndarray) -> np.ndarray:
        """``λ̃`` of the edge opposite each corner ``(m, 3)`` for scale factors ``u (n,)``."""
        lam_t = self.lam + u[self.edges[:, 0]] + u[self.edges[:, 1]]
        return lam_t[self.face_edge]

    # --- Delaunay test -------------------------------------------------------------------

    def delaunay_defect(self, u: np.ndarray, edges: np.ndarray | None = None) -> np.ndarray:
        """``log(Σ l_c²/(l_a l_b)) − log(Σ (l_a/l_b + l_b/l_a))`` per interior edge (``> 0``: not Delaunay).

        The two sums run over the edge's two triangles; written in logs with
        ``logaddexp`` it is finite even where the triangle inequality fails.
        ``edges`` defaults to :attr:`interior_edges`. Dimensionless.
        """
        if edges is None:
            edges = self.interior_edges
        cl = self.corner_lam(u)
        log_pos, log_neg = [], []
        for side in (0, 1):
            f = self.edge_face[edges, side]
            k = self.edge_corner[edges, side]
            lc = cl[f, k]
            la = cl[f, (k + 1) % 3]
            lb = cl[f, (k + 2) % 3]
            log_pos.append(np.logaddexp(0.5 * (la - lb), 0.5 * (lb - la)))
            log_neg.append(lc - 0.5 * (la + lb))
        return np.logaddexp(*log_neg) - np.logaddexp(*log_pos)

    # --- flips -----------------------------------------------------------------------------

    def _flippable(self, edges: np.ndarray) -> np.ndarray:
        """Interior edges of two different triangles whose flipped triangles have three distinct edges.

        The triangulation may be a Δ-complex (two triangles sharing two edges, a
        vertex of degree 2); only a flip that would put one edge twice into a
        triangle is refused.
        """
        f0, f1 = self.edge_face[edges, 0], self.edge_face[edges, 1]
        k0, k1 = self.edge_corner[edges, 0], self.edge_corner[edges, 1]
        fe = self.face_edge
        e_a, e_b = fe[f0, (k0 + 1) % 3], fe[f0, (k0 + 2) % 3]
        e_c, e_d = fe[f1, (k1 + 1) % 3], fe[f1, (k1 + 2) % 3]
        sides_ok = (e_c != e_b) & (e_a != e_d)
        not_self = (e_a != edges) & (e_b != edges) & (e_c != edges) & (e_d != edges)
        return (f1 >= 0) & (f0 != f1) & sides_ok & not_self

    def flip(self, edges: np.ndarray) -> int:
        """Ptolemy-flip ``edges`` (interior, no two sharing a triangle); returns how many were flipped."""
        edges = np.asarray(edges, np.int64)
        edges = edges[self._flippable(edges)]
        if len(edges) == 0:
            return 0
        F, FE, EF, EC, lam = self.faces, self.face_edge, self.edge_face, self.edge_corner, self.lam
        f0, f1 = EF[edges, 0], EF[edges, 1]
        k0, k1 = EC[edges, 0], EC[edges, 1]
        v0, i, j = F[f0, k0], F[f0, (k0 + 1) % 3], F[f0, (k0 + 2) % 3]
        v1 = F[f1, k1]
        e_a, e_b = FE[f0, (k0 + 1) % 3], FE[f0, (k0 + 2) % 3]  # (j, v0), (v0, i)
        e_c, e_d = FE[f1, (k1 + 1) % 3], FE[f1, (k1 + 2) % 3]  # (i, v1), (v1, j)
        # Ptolemy: l_{v0 v1} = (l_{v0 i} l_{v1 j} + l_{i v1} l_{j v0}) / l_{ij}
        lam_new = 2.0 * np.logaddexp(0.5 * (lam[e_b] + lam[e_d]), 0.5 * (lam[e_c] + lam[e_a])) - lam[edges]

        def slot_of(edge, face):
            return np.where(EF[edge, 0] == face, 0, 1)

        s_a, s_b, s_c, s_d = slot_of(e_a, f0), slot_of(e_b, f0), slot_of(e_c, f1), slot_of(e_d, f1)
        # new faces: f0 = (v0, i, v1) opposite (e_c, e, e_b); f1 = (v1, j, v0) opposite (e_a, e, e_d)
        F[f0] = np.stack([v0, i, v1], 1)
        F[f1] = np.stack([v1, j, v0], 1)
        FE[f0] = np.stack([e_c, edges, e_b], 1)
        FE[f1] = np.stack([e_a, edges, e_d], 1)
        EF[e_c, s_c], EC[e_c, s_c] = f0, 0
        EF[e_b, s_b], EC[e_b, s_b] = f0, 2
        EF[e_a, s_a], EC[e_a, s_a] = f1, 0
        EF[e_d, s_d], EC[e_d, s_d] = f1, 2
        EF[edges, 0], EC[edges, 0] = f0, 1
        EF[edges, 1], EC[edges, 1] = f1, 1
        self.edges[edges] = np.stack([np.minimum(v0, v1), np.maximum(v0, v1)], 1)
        lam[edges] = lam_new
        self.n_flips += len(edges)
        return len(edges)

    def flip_independent(self, edges: np.ndarray, priority: np.ndarray) -> int:
        """Ptolemy-flip a subset of ``edges`` no two of which share a triangle; returns the flips.

        Every triangle nominates its candidate edge of highest ``priority`` and an
        edge is flipped when both its triangles nominate it — so the candidate of
        highest priority always is, and repeated calls make progress.
        """
        edges = np.asarray(edges, np.int64)
        priority = np.asarray(priority, float)
        ok = self._flippable(edges)
        edges, priority = edges[ok], priority[ok]
        if len(edges) == 0:
            return 0
        m = len(self.faces)
        f0, f1 = self.edge_face[edges, 0], self.edge_face[edges, 1]
        best = np.full(m, -np.inf)
        np.maximum.at(best, np.concatenate([f0, f1]), np.concatenate([priority, priority]))
        chosen = (best[f0] == priority) & (best[f1] == priority)
        pick = edges[chosen]
        # equal priorities on a shared triangle can nominate two of its edges: keep the lower pick
        owner = np.full(m, len(pick))
        idx = np.arange(len(pick))
        np.minimum.at(owner, self.edge_face[pick, 0], idx)
        np.minimum.at(owner, self.edge_face[pick, 1], idx)
        pick = pick[(owner[self.edge_face[pick, 0]] == idx) & (owner[self.edge_face[pick, 1]] == idx)]
        return self.flip(pick)

    def make_delaunay(self, u: np.ndarray, tol: float = 1e-12, max_rounds: int = 10_000) -> int:
        """Flip until every interior edge is Delaunay for the metric ``λ + u_i + u_j``; returns the flips.

        With a larger ``tol`` only strongly non-Delaunay edges are flipped (the
        defect of :meth:`delaunay_defect` above ``tol``). Each round flips an
        independent set of the non-Delaunay edges (:meth:`flip_independent`).
        """
        total = 0
        interior = self.interior_edges
        for _ in range(max_rounds):
            defect = self.delaunay_defect(u, interior)
            bad = defect > tol
            if not bad.any():
                return total
            n = self.flip_independent(interior[bad], defect[bad])
            if n == 0:
                return total
            total += n
        return total
