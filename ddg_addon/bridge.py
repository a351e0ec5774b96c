"""Blender → numpy: read meshes and curves into the arrays the solvers take.

Everything moves with ``foreach_get`` into preallocated numpy arrays; no
Python loop runs per vertex, edge or loop (the one exception is
:func:`vertex_group_weights`, see there).

Spaces: ``space='OBJECT'`` returns local coordinates (what shape keys and
PC2 caches store); ``space='WORLD'`` applies ``matrix_world`` (metres as the
user sees them, what measurements report).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import bpy
import numpy as np

__all__ = [
    "MeshArrays",
    "read_mesh",
    "read_positions",
    "vertex_group_weights",
    "read_uv",
    "read_curve_polylines",
    "nonuniform_scale_warning",
    "to_world",
]


@dataclass
class MeshArrays:
    """A Blender mesh as arrays. Shapes: n vertices, e edges, p polygons, l loops, t triangles."""

    positions: np.ndarray  # (n, 3) float64, in ``space``
    triangles: np.ndarray  # (t, 3) int64 vertex indices (Blender's loop triangles: n-gons triangulated)
    triangle_polygons: np.ndarray  # (t,) int64 polygon of each triangle
    triangle_loops: np.ndarray  # (t, 3) int64 loop (face corner) of each triangle corner
    edges: np.ndarray  # (e, 2) int64
    loop_vertices: np.ndarray  # (l,) int64 vertex of each loop
    polygon_sizes: np.ndarray  # (p,) int64 corners per polygon
    polygon_loop_start: np.ndarray  # (p,) int64
    seams: np.ndarray  # (e,) bool
    sharp_edges: np.ndarray  # (e,) bool
    selected_vertices: np.ndarray  # (n,) bool
    selected_polygons: np.ndarray  # (p,) bool
    hidden_vertices: np.ndarray  # (n,) bool
    space: str = "OBJECT"
    matrix_world: np.ndarray = field(default_factory=lambda: np.eye(4))

    @property
    def n_vertices(self) -> int:
        return len(self.positions)


def _get(collection, attr, n, dtype, width=1):
    out = np.empty(n * width, dtype=dtype)
    if n:
        collection.foreach_get(attr, out)
    return out.reshape(n, width) if width > 1 else out


def _stored(mesh, name, size, data_type):
    """The attribute ``name`` when it holds ``size`` values of ``data_type``, else None.

    Blender 4.x/5.x keep positions, edge and corner vertices as (internal)
    generic attributes; reading those directly is 100–300× faster than the
    RNA collections (``loops.vertex_index``: 36 ms → 0.1 ms at 300k loops).
    """
    attr = mesh.attributes.get(name)
    if attr is not None and attr.data_type == data_type and len(attr.data) == size:
        return attr
    return None


def _int_array(mesh, name, size, width, fallback_collection, fallback_attr):
    attr = _stored(mesh, name, size, "INT" if width == 1 else "INT32_2D")
    if attr is not None:
        return _get(attr.data, "value", size, np.int32, width)
    return _get(fallback_collection, fallback_attr, size, np.int32, width)


def _bool_attribute(mesh, name, domain_size, fallback_collection=None, fallback_attr=None):
    """Read a boolean attribute (Blender 4.x stores seams/sharpness/selection as attributes)."""
    attr = mesh.attributes.get(name)
    if attr is not None and attr.data_type == "BOOLEAN" and len(attr.data) == domain_size:
        return _get(attr.data, "value", domain_size, bool)
    if fallback_collection is not None:
        try:
            return _get(fallback_collection, fallback_attr, domain_size, bool)
        except (AttributeError, TypeError, RuntimeError):
            pass
    return np.zeros(domain_size, bool)


def to_world(positions: np.ndarray, matrix_world) -> np.ndarray:
    """Apply a 4×4 world matrix to ``(n, 3)`` positions."""
    m = np.asarray(matrix_world, float).reshape(4, 4)
    return positions @ m[:3, :3].T + m[:3, 3]


def read_positions(mesh: bpy.types.Mesh) -> np.ndarray:
    """``(n, 3)`` float64 local vertex positions of a mesh datablock."""
    n = len(mesh.vertices)
    attr = _stored(mesh, "position", n, "FLOAT_VECTOR")
    if attr is not None:
        return _get(attr.data, "vector", n, np.float32, 3).astype(np.float64)
    return _get(mesh.vertices, "co", n, np.float32, 3).astype(np.float64)


def read_mesh(obj: bpy.types.Object, *, space: str = "OBJECT", evaluated: bool = False, depsgraph=None) -> MeshArrays:
    """Read a mesh object into :class:`MeshArrays`.

    Parameters
    ----------
    obj : a MESH object. In Edit Mode the edit-mesh is flushed first so the
        arrays match what the user sees.
    space : ``'OBJECT'`` (local coordinates) or ``'WORLD'`` (× ``matrix_world``).
    evaluated : read the evaluated mesh (modifiers and shape keys applied)
        instead of the original data; needs ``depsgraph`` (defaults to the
        context's evaluated depsgraph).
    """
    if obj is None or obj.type != "MESH":
        raise ValueError("the active object is not a mesh")
    if obj.mode == "EDIT":
        obj.update_from_editmode()
    temp_owner = None
    if evaluated:
        depsgraph = depsgraph or bpy.context.evaluated_depsgraph_get()
        temp_owner = obj.evaluated_get(depsgraph)
        mesh = temp_owner.to_mesh()
    else:
        mesh = obj.data
    try:
        n, e, p, l = len(mesh.vertices), len(mesh.edges), len(mesh.polygons), len(mesh.loops)
        positions = read_positions(mesh)
        mw = np.array(obj.matrix_world, dtype=float)
        if space == "WORLD":
            positions = to_world(positions, mw)
        elif space != "OBJECT":
            raise ValueError(f"space must be 'OBJECT' or 'WORLD', not {space!r}")
        loop_vertices = _int_array(mesh, ".corner_vert", l, 1, mesh.loops, "vertex_index").astype(np.int64)
        loop_start = _get(mesh.polygons, "loop_start", p, np.int32).astype(np.int64)
        polygon_sizes = np.diff(np.append(loop_start, l)) if p else np.zeros(0, np.int64)
        if p and polygon_sizes.min() < 3:  # offsets not in order (a mesh being built by a script)
            polygon_sizes = _get(mesh.polygons, "loop_total", p, np.int32).astype(np.int64)
        if p and np.all(polygon_sizes == 3) and np.array_equal(loop_start, np.arange(0, l, 3)):
            # All triangles, stored in order: Blender's loop triangles are the
            # polygons' own corners (tested against ``loop_triangles``).
            triangle_loops = np.arange(l, dtype=np.int64).reshape(p, 3)
            triangle_polygons = np.arange(p, dtype=np.int64)
        else:
            mesh.calc_loop_triangles()
            t = len(mesh.loop_triangles)
            triangle_loops = _get(mesh.loop_triangles, "loops", t, np.int32, 3).astype(np.int64).reshape(t, 3)
            triangle_polygons = _get(mesh.loop_triangle_polygons, "value", t, np.int32).astype(np.int64) \
                if hasattr(mesh, "loop_triangle_polygons") else \
                _get(mesh.loop_triangles, "polygon_index", t, np.int32).astype(np.int64)
        arrays = MeshArrays(
            positions=positions,
            triangles=loop_vertices[triangle_loops],
            triangle_polygons=triangle_polygons,
            triangle_loops=triangle_loops,
            edges=_int_array(mesh, ".edge_verts", e, 2, mesh.edges, "vertices").astype(np.int64).reshape(e, 2),
            loop_vertices=loop_vertices,
            polygon_sizes=polygon_sizes,
            polygon_loop_start=loop_start,
            seams=_bool_attribute(mesh, ".uv_seam", e, mesh.edges, "use_seam"),
            sharp_edges=_bool_attribute(mesh, "sharp_edge", e, mesh.edges, "use_edge_sharp"),
            selected_vertices=_bool_attribute(mesh, ".select_vert", n, mesh.vertices, "select"),
            selected_polygons=_bool_attribute(mesh, ".select_poly", p, mesh.polygons, "select"),
            hidden_vertices=_bool_attribute(mesh, ".hide_vert", n, mesh.vertices, "hide"),
            space=space,
            matrix_world=mw,
        )
    finally:
        if temp_owner is not None:
            temp_owner.to_mesh_clear()
    return arrays


def vertex_group_weights(obj: bpy.types.Object, name: str) -> np.ndarray:
    """``(n,)`` float64 weights of vertex group ``name`` (0 for vertices not in it).

    Blender's Python API has no bulk accessor for deform weights (there is no
    ``foreach_get`` on ``MeshVertex.groups``), so this is the one reader that
    walks the vertices; it does so once, in a comprehension, and only reads the
    membership lists. Raises ``KeyError`` if the group does not exist.
    """
    vg = obj.vertex_groups.get(name)
    if vg is None:
        raise KeyError(f"vertex group {name!r} not found on {obj.name!r}")
    if obj.mode == "EDIT":
        obj.update_from_editmode()
    index = vg.index
    mesh = obj.data
    weights = np.zeros(len(mesh.vertices))
    pairs = [(v.index, g.weight) for v in mesh.vertices for g in v.groups if g.group == index]
    if pairs:
        idx, w = np.array(pairs).T
        weights[idx.astype(np.int64)] = w
    return weights


def read_uv(mesh: bpy.types.Mesh, name: str):
    """``(uv (l, 2) float64, pinned (l,) bool)`` of UV layer ``name``; ``KeyError`` if missing.

    Reads the object data, so in Edit Mode call it after switching to Object
    Mode (the edit BMesh holds the live UVs there).
    """
    layer = mesh.uv_layers.get(name)
    if layer is None:
        raise KeyError(f"UV map {name!r} not found on {mesh.name!r}")
    l = len(mesh.loops)
    uv = _get(layer.uv, "vector", l, np.float32, 2).astype(np.float64)
    pinned = _get(layer.pin, "value", l, bool) if len(layer.pin) == l else np.zeros(l, bool)
    return uv, pinned


def read_curve_polylines(obj: bpy.types.Object, *, space: str = "WORLD", depsgraph=None):
    """Evaluated polylines of a curve object: list of ``(points (k, 3), closed)``.

    Uses the evaluated mesh of the curve (resolution, bevel off) so Bézier and
    NURBS splines come out as the polyline Blender draws. Each connected chain
    of edges is one polyline; a chain whose ends meet is closed.
    """
    depsgraph = depsgraph or bpy.context.evaluated_depsgraph_get()
    ev = obj.evaluated_get(depsgraph)
    curve = obj.data
    saved = (curve.bevel_depth, curve.extrude, curve.bevel_mode) if obj.type == "CURVE" else None
    try:
        if saved is not None and (curve.bevel_depth or curve.extrude):
            curve.bevel_depth, curve.extrude = 0.0, 0.0
            depsgraph.update()
            ev = obj.evaluated_get(depsgraph)
        mesh = ev.to_mesh()
        pts = _get(mesh.vertices, "co", len(mesh.vertices), np.float32, 3).astype(np.float64)
        edges = _get(mesh.edges, "vertices", len(mesh.edges), np.int32, 2).astype(np.int64).reshape(-1, 2)
        ev.to_mesh_clear()
    finally:
        if saved is not None and (curve.bevel_depth, curve.extrude) != saved[:2]:
            curve.bevel_depth, curve.extrude = saved[0], saved[1]
    if space == "WORLD":
        pts = to_world(pts, np.array(obj.matrix_world))
    return _chains(pts, edges)


def _chains(points, edges):
    """Split a curve's evaluated edge graph into polylines.

    Blender emits the vertices of each evaluated spline consecutively, so a
    connected component in vertex order is the polyline; it is closed when it
    has as many edges as vertices.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = len(points)
    if n == 0:
        return []
    g = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n)) if len(edges) else coo_matrix((n, n))
    n_comp, labels = connected_components(g, directed=False)
    edge_count = np.bincount(labels[edges[:, 0]], minlength=n_comp) if len(edges) else np.zeros(n_comp, int)
    vert_count = np.bincount(labels, minlength=n_comp)
    order = np.argsort(labels, kind="stable")
    groups = np.split(order, np.cumsum(vert_count)[:-1])
    return [(points[idx], bool(edge_count[c] == vert_count[c] and vert_count[c] > 2)) for c, idx in enumerate(groups)]


def nonuniform_scale_warning(obj: bpy.types.Object) -> str | None:
    """A warning sentence if ``obj`` has an unapplied non-uniform scale, else None."""
    s = np.abs(np.array(obj.matrix_world.to_scale()))
    if s.max() > 0 and (s.max() - s.min()) > 1e-4 * s.max():
        return (
            f"{obj.name} has a non-uniform scale {tuple(round(float(x), 4) for x in s)}; "
            "apply it (Ctrl+A › Scale) so mesh-relative parameters mean the same in every direction"
        )
    return None
