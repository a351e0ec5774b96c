"""UV islands of a polygon mesh, split exactly as Blender's unwrap splits them.

Input are the arrays of :class:`ddg_addon.bridge.MeshArrays` (no bpy here):
polygons as loops (``loop_vertices (l,)``, ``polygon_loop_start (p,)``,
``polygon_sizes (p,)``), ``edges (e, 2)`` with ``seams (e,)``, the polygon
selection, and Blender's loop triangles (``triangle_loops (t, 3)``,
``triangle_polygons (t,)``).

Selected polygons sharing an edge that is not a seam, and that no third
selected polygon uses, are glued; everything else — seams, the border of
the selection, mesh boundaries — splits. A UV vertex is a class of glued
loops, so a seam that ends inside an island (a slit) splits only the
vertices along it, and n-gons and quads keep their own loops: the solver
works on their triangles and every loop gets the UV of its UV vertex.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .topology import edge_keys, glue_loops

__all__ = ["Islands", "split_islands", "polygon_loop_next", "loop_edges"]


def polygon_loop_next(polygon_loop_start: np.ndarray, polygon_sizes: np.ndarray):
    """``(loop_next (l,), loop_polygon (l,))``: the next loop of each loop's polygon, and its polygon."""
    sizes = np.asarray(polygon_sizes, np.int64)
    start = np.asarray(polygon_loop_start, np.int64)
    offset = np.arange(sizes.sum()) - np.repeat(np.cumsum(sizes) - sizes, sizes)  # position in polygon
    loops = np.repeat(start, sizes) + offset
    poly = np.empty(len(loops), np.int64)
    nxt = np.empty(len(loops), np.int64)
    poly[loops] = np.repeat(np.arange(len(sizes)), sizes)
    nxt[loops] = np.repeat(start, sizes) + (offset + 1) % np.repeat(sizes, sizes)
    return nxt, poly


def loop_edges(loop_vertices, loop_next, edges, n_vertices):
    """Mesh edge index of each loop's edge ``(l,)`` (``-1`` if the edge is missing from ``edges``)."""
    ek = edge_keys(edges[:, 0], edges[:, 1], n_vertices)
    order = np.argsort(ek)
    lk = edge_keys(loop_vertices, loop_vertices[loop_next], n_vertices)
    pos = np.clip(np.searchsorted(ek[order], lk), 0, max(len(ek) - 1, 0))
    found = len(ek) > 0
    hit = (ek[order][pos] == lk) if found else np.zeros(len(lk), bool)
    return np.where(hit, order[pos], -1)


@dataclass
class Islands:
    """Islands of the selected polygons.

    loop_uv_vertex : ``(l,)`` UV vertex of each loop, ``-1`` outside the selection.
    uv_vertex_source : ``(k,)`` mesh vertex of each UV vertex.
    triangles : ``(t', 3)`` selected loop triangles in UV vertices; triangle_loops ``(t', 3)``;
    triangle_island ``(t',)``; polygon_island ``(p,)`` (``-1`` unselected); n_islands.
    nonmanifold_edges ``(k, 2)`` mesh vertex pairs used by more than two selected polygons.
    """

    loop_uv_vertex: np.ndarray
    uv_vertex_source: np.ndarray
    triangles: np.ndarray
    triangle_loops: np.ndarray
    triangle_island: np.ndarray
    polygon_island: np.ndarray
    n_islands: int
    nonmanifold_edges: np.ndarray

    def island_arrays(self):
        """Per island ``(uv vertex ids (k_i,), local triangles (t_i, 3), triangle rows (t_i,))``.

        One pass of sorting; the list has one entry per island.
        """
        order = np.argsort(self.triangle_island, kind="stable")
        bounds = np.searchsorted(self.triangle_island[order], np.arange(self.n_islands + 1))
        out = []
        for i in range(self.n_islands):
            rows = order[bounds[i] : bounds[i + 1]]
            verts, local = np.unique(self.triangles[rows], return_inverse=True)
            out.append((verts, local.reshape(-1, 3), rows))
        return out


def split_islands(loop_vertices, polygon_loop_start, polygon_sizes, edges, seams, selected_polygons,
                  triangle_loops, triangle_polygons) -> Islands:
    """Split the selected polygons into UV islands along seams and boundaries (see module doc)."""
    loop_vertices = np.asarray(loop_vertices, np.int64)
    edges = np.asarray(edges, np.int64).reshape(-1, 2)
    n_v = int(max(loop_vertices.max() if len(loop_vertices) else 0, edges.max() if len(edges) else 0)) + 1
    nxt, poly = polygon_loop_next(polygon_loop_start, polygon_sizes)
    le = loop_edges(loop_vertices, nxt, edges, n_v)
    seam_loop = np.where(le >= 0, np.asarray(seams, bool)[np.maximum(le, 0)], False)
    glue = glue_loops(loop_vertices, nxt, poly, len(polygon_sizes), cut=seam_loop,
                      used_polys=np.asarray(selected_polygons, bool))
    triangle_loops = np.asarray(triangle_loops, np.int64).reshape(-1, 3)
    triangle_polygons = np.asarray(triangle_polygons, np.int64)
    sel_t = np.flatnonzero(glue.poly_island[triangle_polygons] >= 0)
    tl = triangle_loops[sel_t]
    return Islands(
        loop_uv_vertex=glue.corner_vertex,
        uv_vertex_source=glue.vertex_source,
        triangles=glue.corner_vertex[tl],
        triangle_loops=tl,
        triangle_island=glue.poly_island[triangle_polygons[sel_t]],
        polygon_island=glue.poly_island,
        n_islands=glue.n_islands,
        nonmanifold_edges=glue.nonmanifold_edges,
    )
