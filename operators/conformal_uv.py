"""Conformal UV unwrap operator (course notes ch. 10): ``uv.ddg_conformal_unwrap``.

Edit Mode › UV (U) › Conformal Unwrap (DDG), and the UV editor's UV menu.
Works like Blender's Unwrap on the selected faces of every mesh in (multi-object)
Edit Mode: islands split along seams and the selection border, pinned UVs kept,
the result packed with Blender's own ``uv.pack_islands``. Results go into the
UV map ``DDG_Conformal`` (created if missing; the user's maps and the active map
are left alone) or, with ``target='ACTIVE'``, into the active UV map. With
``distortion_attributes=True`` the distortion of each unwrapped face is written
into the FACE attributes ``ddg_conformal_qc`` (σ1/σ2, 1 = conformal) and
``ddg_conformal_log_area`` (log(A_uv/A_3D) minus its island's area-weighted
mean; 0 = average scale), n-gons the area-weighted mean of their triangles;
an attribute of that name the add-on did not create is never overwritten.

Everything is read and solved first; only when every object solved does any
data change, so a bad mesh (non-manifold, NaN, zero-area faces, impossible
boundary angles) is reported and nothing changes.
"""

from __future__ import annotations

import time

import bpy
import numpy as np

from ..ddg_addon import bridge, writers
from ..ddg_addon.polls import active_object_poll
from ..solvers.conformal.chart import ChartOptions
from ..solvers.conformal.islands import polygon_loop_next
from ..solvers.conformal.newton import ConformalError
from ..solvers.conformal.topology import edge_keys
from ..solvers.conformal.unwrap import unwrap_mesh
from ..solvers.mesh_checks import MeshError

LAYER = "DDG_Conformal"
MAX_UV_LAYERS = 8
ATTR_QC = "ddg_conformal_qc"
ATTR_LOG_AREA = "ddg_conformal_log_area"
#: mesh custom property listing the distortion attributes this operator created on the mesh
OWNED_ATTRIBUTES = "ddg_conformal_attributes"


class _Refused(Exception):
    """Raised inside ``execute`` after an error was reported: nothing was changed."""


def _target_name(mesh, target: str) -> str:
    if target == "NEW":
        return LAYER
    active = mesh.uv_layers.active
    return active.name if active is not None else "UVMap"


class UV_OT_ddg_conformal_unwrap(bpy.types.Operator):
    """Unwrap the selected faces conformally (discrete conformal equivalence, Springborn–Schröder–Pinkall): angle-preserving by construction, isometric boundary, no flipped or zero-area UV triangles; optional cones reduce area distortion"""

    bl_idname = "uv.ddg_conformal_unwrap"
    bl_label = "Conformal Unwrap (DDG)"
    bl_options = {"REGISTER", "UNDO"}

    boundary: bpy.props.EnumProperty(
        name="Boundary",
        items=[
            ("FREE", "Free", "Natural boundary: every boundary edge keeps its 3D length (least distortion)"),
            ("RECTANGLE", "Rectangle", "Straight boundary with four right-angle corners (four pinned boundary "
             "vertices pick the corners, otherwise they are chosen along the boundary)"),
        ],
        default="FREE",
    )
    cone_mode: bpy.props.EnumProperty(
        name="Cones",
        items=[
            ("OFF", "Off", "No cone singularities (a few are still added if the scale range would exceed e^±8)"),
            ("COUNT", "Count", "Place Cone Count cones greedily where they most reduce the area distortion"),
            ("AUTO", "Automatic", "Add cones until max |u| ≤ Max Scale, at most Cone Count"),
        ],
        default="OFF",
    )
    cone_count: bpy.props.IntProperty(name="Cone Count", description="Number of cones (Count) or their upper limit (Automatic)",
                                      default=8, min=0, max=64)
    max_scale: bpy.props.FloatProperty(name="Max Scale", description="Automatic cones: largest accepted |u| = |log length scale|",
                                       default=5.0, min=0.01, soft_max=10.0)
    quantize_cones: bpy.props.BoolProperty(name="Quantize Cones", description="Round cone angles to multiples of 90° (seamless for grid textures)",
                                           default=False)
    target: bpy.props.EnumProperty(
        name="Target",
        items=[
            ("NEW", "DDG_Conformal", "Write into the UV map DDG_Conformal (created if missing); other maps untouched"),
            ("ACTIVE", "Active UV Map", "Overwrite the active UV map"),
        ],
        default="NEW",
    )
    pack: bpy.props.BoolProperty(name="Pack Islands", description="Pack the islands with Blender's Pack Islands", default=True)
    margin: bpy.props.FloatProperty(name="Margin", description="Space between packed islands", default=0.001, min=0.0, max=1.0)
    mark_seams: bpy.props.BoolProperty(name="Mark Seams", description="Mark the cuts the solver adds (cut graphs, cone paths) as seams",
                                       default=False)
    distortion_attributes: bpy.props.BoolProperty(
        name="Distortion Attributes",
        description=f"Write each unwrapped face's distortion into the face attributes {ATTR_QC} (σ1/σ2, 1 = "
                    f"angle-preserving) and {ATTR_LOG_AREA} (log of UV area / 3D area minus its island's mean, "
                    "0 = average scale); view them with an Attribute node or the spreadsheet",
        default=False)

    @classmethod
    def poll(cls, context):
        return active_object_poll(cls, context, {"MESH"}, "a mesh", modes=("EDIT",),
                                  mode_message="Enter Edit Mode and select the faces to unwrap")

    def _options(self):
        return ChartOptions(boundary=self.boundary, cone_mode=self.cone_mode, cone_count=self.cone_count,
                            max_scale=self.max_scale, quantize_cones=self.quantize_cones)

    def execute(self, context):
        t0 = time.perf_counter()
        objects = [o for o in context.objects_in_mode_unique_data if o.type == "MESH"]
        # UV data is only readable outside Edit Mode (bridge.read_uv sees an empty layer there); leaving
        # Edit Mode writes the edit-mesh back unchanged, and every error path returns to Edit Mode
        bpy.ops.object.mode_set(mode="OBJECT")
        try:
            plans = self._solve(objects)
        except _Refused:
            bpy.ops.object.mode_set(mode="EDIT")
            return {"CANCELLED"}
        except BaseException:
            bpy.ops.object.mode_set(mode="EDIT")
            raise
        if not plans:
            bpy.ops.object.mode_set(mode="EDIT")
            self.report({"ERROR"}, "No faces selected")
            return {"CANCELLED"}
        self._write(context, plans)
        seconds = time.perf_counter() - t0
        msg = self._report_line(plans, seconds)
        context.scene.ddg.last_report = msg
        self.report({"INFO"}, msg)
        for obj, _, _, result in plans:
            for line in result.details():
                self.report({"INFO"}, f"{obj.name}: {line}")
        return {"FINISHED"}

    def _solve(self, objects):
        """Read and unwrap every object (no data changes); raises :class:`_Refused` after reporting."""
        plans = []
        for obj in objects:
            arrays = bridge.read_mesh(obj, space="WORLD")
            if not arrays.selected_polygons.any():
                continue
            mesh = obj.data
            name = _target_name(mesh, self.target)
            if mesh.uv_layers.get(name) is None and len(mesh.uv_layers) >= MAX_UV_LAYERS:
                self.report({"ERROR"}, f"{obj.name}: already has {MAX_UV_LAYERS} UV maps (Blender's limit); remove one or use Target › Active")
                raise _Refused
            uv_in = pinned = None
            if mesh.uv_layers.get(name) is not None:
                uv_in, pinned = bridge.read_uv(mesh, name)
            if self.distortion_attributes:
                owned = _owned_attributes(mesh)
                for attr_name in (ATTR_QC, ATTR_LOG_AREA):
                    if mesh.attributes.get(attr_name) is not None and attr_name not in owned:
                        self.report({"ERROR"}, f"{obj.name}: the attribute {attr_name!r} exists and was not made by "
                                               "this unwrap; rename it or turn Distortion Attributes off")
                        raise _Refused
            opts = self._options()
            if self.boundary == "RECTANGLE" and pinned is not None:
                loop_poly = polygon_loop_next(arrays.polygon_loop_start, arrays.polygon_sizes)[1]
                corners = np.unique(arrays.loop_vertices[pinned & arrays.selected_polygons[loop_poly]])
                if len(corners) == 4:
                    opts.corners = corners
            try:
                result = unwrap_mesh(
                    arrays.positions, arrays.loop_vertices, arrays.polygon_loop_start, arrays.polygon_sizes,
                    arrays.edges, arrays.seams, arrays.selected_polygons, arrays.triangle_loops,
                    arrays.triangle_polygons, options=opts, uv_in=uv_in, pinned=pinned, arrange=not self.pack,
                    distortion=self.distortion_attributes)
            except (MeshError, ConformalError) as exc:
                self.report({"ERROR"}, f"{obj.name}: {exc}")
                raise _Refused from exc
            plans.append((obj, arrays, name, result))
        return plans

    # --- writing ---------------------------------------------------------------------------------

    def _write(self, context, plans):
        """Write the UVs (Object Mode, entered by ``execute``), return to Edit Mode, pack."""
        active_before = {obj.name: (obj.data.uv_layers.active.name if obj.data.uv_layers.active else None)
                         for obj, *_ in plans}
        try:
            for obj, arrays, name, result in plans:
                mesh = obj.data
                writers.write_uv(mesh, np.nan_to_num(result.uv), name, loop_mask=result.loop_mask,
                                 replace=self.target == "ACTIVE", make_active=False)
                if self.mark_seams and len(result.cut_edges):
                    _mark_seams(mesh, arrays, result.cut_edges)
                if self.distortion_attributes:
                    _write_distortion(mesh, result)
        finally:
            bpy.ops.object.mode_set(mode="EDIT")
        if self.pack:
            self._pack(context, plans)
        for obj, *_ in plans:  # the user's active UV map stays active (unless it is the target)
            before = active_before[obj.name]
            layers = obj.data.uv_layers
            if before is not None and layers.get(before) is not None:
                layers.active = layers[before]
            elif self.target == "ACTIVE":
                layers.active = layers[_target_name(obj.data, "ACTIVE")]

    def _pack(self, context, plans):
        """Blender's own packer on the target map: it packs the active map, so switch and switch back."""
        for obj, _, name, _ in plans:
            layers = obj.data.uv_layers
            layers.active = layers[name]
        ts = context.scene.tool_settings
        sync = ts.use_uv_select_sync
        ts.use_uv_select_sync = True  # pack exactly the selected faces, as the mesh selection says
        try:
            bpy.ops.uv.pack_islands(margin=self.margin, rotate=True, scale=True, pin=True, pin_method="LOCKED")
        finally:
            ts.use_uv_select_sync = sync

    def _report_line(self, plans, seconds):
        islands = sum(len(r.islands) for *_, r in plans)
        iters = sum(r.iterations for *_, r in plans)
        max_u = max(r.max_abs_u for *_, r in plans)
        tri = np.array([r.quality.n_triangles for *_, r in plans], float)
        mean_qc = float(np.sum(tri * [r.quality.mean_qc for *_, r in plans]) / max(tri.sum(), 1))
        max_qc = max(r.quality.max_qc for *_, r in plans)
        flips = sum(r.quality.flips for *_, r in plans)
        zero = sum(r.quality.degenerate for *_, r in plans)
        cuts = sum(len(r.cut_edges) for *_, r in plans)
        cones = sum(isl.cones for *_, r in plans for isl in r.islands)
        extra = (f", {cones} cones" if cones else "") + (f", {cuts} edges cut" if cuts else "")
        return (f"Conformal unwrap: {islands} islands, {iters} iterations, max |u| {max_u:.3g}, "
                f"qc mean {mean_qc:.4f} max {max_qc:.3g}, flips {flips}, zero-area {zero}{extra}, {seconds:.2f} s")


def _mark_seams(mesh, arrays, cut_pairs):
    """Set the seam flag on the mesh edges the solver cut (object mode, vectorised)."""
    n = len(arrays.positions)
    ek = edge_keys(arrays.edges[:, 0], arrays.edges[:, 1], n)
    seams = arrays.seams | np.isin(ek, edge_keys(cut_pairs[:, 0], cut_pairs[:, 1], n))
    mesh.edges.foreach_set("use_seam", seams)


def _owned_attributes(mesh) -> set:
    return set(filter(None, str(mesh.get(OWNED_ATTRIBUTES, "")).split(",")))


def _write_distortion(mesh, result):
    """Per-face σ1/σ2 and centred log area ratio of the unwrapped faces (others keep their values)."""
    done = np.isfinite(result.polygon_qc)
    writers.write_face_attribute(mesh, ATTR_QC, np.nan_to_num(result.polygon_qc, nan=0.0), mask=done)
    writers.write_face_attribute(mesh, ATTR_LOG_AREA, np.nan_to_num(result.polygon_log_area, nan=0.0), mask=done)
    mesh[OWNED_ATTRIBUTES] = ",".join(sorted(_owned_attributes(mesh) | {ATTR_QC, ATTR_LOG_AREA}))


def _menu(self, context):
    self.layout.operator(UV_OT_ddg_conformal_unwrap.bl_idname)


MENUS = ("VIEW3D_MT_uv_map", "IMAGE_MT_uvs")
CLASSES = (UV_OT_ddg_conformal_unwrap,)


def register():
    for name in MENUS:
        menu = getattr(bpy.types, name, None)
        if menu is not None:
            menu.append(_menu)


def unregister():
    for name in MENUS:
        menu = getattr(bpy.types, name, None)
        if menu is not None:
            menu.remove(_menu)
