"""Index arrays of many rods packed into one state (course notes ch. 6 §4.2 notation).

A batch holds R rods, open or closed, of any vertex counts, in flat global
arrays so every quantity is computed by numpy fancy indexing — no Python loop
per rod or per vertex.

* **vertices** — rod r owns vertices ``vertex_offset[r] : vertex_offset[r+1]``.
* **edges** ``e^j = x[edge_head[j]] − x[edge_tail[j]]`` (dual quantities, upper
  index in the notes). An open rod with k vertices ``x_0..x_{k−1}`` has the
  k − 1 edges ``e^0..e^{k−2}``; a closed rod (ring) with k vertices has k edges,
  the last one joining ``x_{k−1}`` back to ``x_0``.
* **joints** — the vertices where two edges meet and curvature lives (primal
  quantities, lower index): the interior vertices ``x_1..x_{k−2}`` of an open
  rod, every vertex of a ring. Joint i joins ``joint_prev_edge`` (e^{i−1}) to
  ``joint_next_edge`` (e^i) at ``joint_vertex``.
* **Bishop chain** — the Bishop frame is transported from the rod's first edge
  along the joints in order (§4.2.2). On a ring the joint at vertex 0 (from the
  last edge back to the first) is the *closing joint*: it is not part of the
  chain, and the angle by which the transported frame fails to close up there
  (the holonomy of the loop) enters that joint's twist.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["RodTopology"]


def _segment_ids(counts: np.ndarray) -> np.ndarray:
    return np.repeat(np.arange(len(counts)), counts)


def _local_index(counts: np.ndarray) -> np.ndarray:
    offsets = np.concatenate([[0], np.cumsum(counts)])
    return np.arange(offsets[-1]) - np.repeat(offsets[:-1], counts)


@dataclass(frozen=True)
class RodTopology:
    """Connectivity of R rods (all arrays int64 unless noted; see the module docstring)."""

    vertex_counts: np.ndarray  # (R,) vertices per rod
    closed: np.ndarray  # (R,) bool
    vertex_offset: np.ndarray  # (R+1,)
    edge_offset: np.ndarray  # (R+1,)
    joint_offset: np.ndarray  # (R+1,)
    vertex_rod: np.ndarray  # (N,)
    edge_tail: np.ndarray  # (E,)
    edge_head: np.ndarray  # (E,)
    edge_rod: np.ndarray  # (E,)
    edge_local: np.ndarray  # (E,) position of the edge in its rod's Bishop chain (0 = first edge)
    edge_prev_joint: np.ndarray  # (E,) joint whose next edge this is, −1 for an open rod's first edge
    edge_next_joint: np.ndarray  # (E,) joint whose previous edge this is, −1 for an open rod's last edge
    joint_vertex: np.ndarray  # (J,)
    joint_prev_vertex: np.ndarray  # (J,) tail of the previous edge
    joint_next_vertex: np.ndarray  # (J,) head of the next edge
    joint_prev_edge: np.ndarray  # (J,)
    joint_next_edge: np.ndarray  # (J,)
    joint_rod: np.ndarray  # (J,)
    joint_closing: np.ndarray  # (J,) bool: a ring's closing joint (vertex 0), outside the Bishop chain

    @classmethod
    def from_counts(cls, vertex_counts, closed=None) -> "RodTopology":
        """Topology of rods with ``vertex_counts[r]`` vertices; ``closed[r]`` makes rod r a ring.

        Open rods need ≥ 2 vertices, rings ≥ 3 (raises ``ValueError`` otherwise).
        """
        k = np.asarray(vertex_counts, dtype=np.int64).reshape(-1)
        if len(k) == 0:
            raise ValueError("there are no rods")
        cl = np.zeros(len(k), bool) if closed is None else np.asarray(closed, bool).reshape(-1)
        if len(cl) != len(k):
            raise ValueError("closed must have one flag per rod")
        bad = np.flatnonzero(k < np.where(cl, 3, 2))
        if len(bad):
            r = int(bad[0])
            need = 3 if cl[r] else 2
            raise ValueError(f"rod {r} has {int(k[r])} vertices; a {'closed' if cl[r] else 'open'} rod needs at least {need}")
        n_edges = np.where(cl, k, k - 1)
        n_joints = np.where(cl, k, k - 2)
        vo = np.concatenate([[0], np.cumsum(k)])
        eo = np.concatenate([[0], np.cumsum(n_edges)])
        jo = np.concatenate([[0], np.cumsum(n_joints)])
        edge_rod = _segment_ids(n_edges)
        el = _local_index(n_edges)
        tail = vo[edge_rod] + el
        head = vo[edge_rod] + (el + 1) % k[edge_rod]
        joint_rod = _segment_ids(n_joints)
        jl = _local_index(n_joints)
        jcl = cl[joint_rod]
        # open: joint jl sits at vertex jl+1, between edges jl and jl+1
        # closed: joint jl sits at vertex jl, between edges jl−1 (mod k) and jl
        jv_local = np.where(jcl, jl, jl + 1)
        prev_local = np.where(jcl, (jl - 1) % np.maximum(k[joint_rod], 1), jl)
        next_local = np.where(jcl, jl, jl + 1)
        jprev = eo[joint_rod] + prev_local
        jnext = eo[joint_rod] + next_local
        E = int(eo[-1])
        prev_joint = np.full(E, -1, np.int64)
        next_joint = np.full(E, -1, np.int64)
        prev_joint[jnext] = np.arange(len(jnext))
        next_joint[jprev] = np.arange(len(jprev))
        return cls(
            vertex_counts=k,
            closed=cl,
            vertex_offset=vo,
            edge_offset=eo,
            joint_offset=jo,
            vertex_rod=_segment_ids(k),
            edge_tail=tail,
            edge_head=head,
            edge_rod=edge_rod,
            edge_local=el,
            edge_prev_joint=prev_joint,
            edge_next_joint=next_joint,
            joint_vertex=vo[joint_rod] + jv_local,
            joint_prev_vertex=tail[jprev],
            joint_next_vertex=head[jnext],
            joint_prev_edge=jprev,
            joint_next_edge=jnext,
            joint_rod=joint_rod,
            joint_closing=jcl & (jl == 0),
        )

    # sizes -------------------------------------------------------------------------
    @property
    def n_rods(self) -> int:
        return len(self.vertex_counts)

    @property
    def n_vertices(self) -> int:
        return int(self.vertex_offset[-1])

    @property
    def n_edges(self) -> int:
        return int(self.edge_offset[-1])

    @property
    def n_joints(self) -> int:
        return int(self.joint_offset[-1])

    @property
    def first_edge(self) -> np.ndarray:
        return self.edge_offset[:-1]

    @property
    def last_edge(self) -> np.ndarray:
        return self.edge_offset[1:] - 1

    @property
    def first_vertex(self) -> np.ndarray:
        return self.vertex_offset[:-1]

    @property
    def last_vertex(self) -> np.ndarray:
        return self.vertex_offset[1:] - 1

    # segmented reductions ------------------------------------------------------------
    def sum_per_rod(self, values: np.ndarray, over: str) -> np.ndarray:
        """Sum ``(V,)`` values over ``over`` ∈ {'vertex', 'edge', 'joint'} of each rod → ``(R,)``."""
        rod = {"vertex": self.vertex_rod, "edge": self.edge_rod, "joint": self.joint_rod}[over]
        return np.bincount(rod, weights=values, minlength=self.n_rods)

    def edge_suffix_sum(self, values: np.ndarray) -> np.ndarray:
        """``out[j] = Σ values[j'] over the edges j' ≥ j of the same rod`` (chain order), ``(E,)``."""
        c = np.concatenate([np.cumsum(values[::-1])[::-1], [0.0]])
        return c[:-1] - c[self.edge_offset[1:]][self.edge_rod]

    def edge_prefix_sum(self, values: np.ndarray) -> np.ndarray:
        """``out[j] = Σ values[j'] over the edges j' ≤ j of the same rod``, ``(E,)``."""
        c = np.concatenate([[0.0], np.cumsum(values)])
        return c[1:] - c[self.edge_offset[:-1]][self.edge_rod]
