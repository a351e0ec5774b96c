"""Curvature analysis operator: writes curvature attributes and reports measures (ch. 1–3)."""

from __future__ import annotations

import math

import bpy
import numpy as np

from ..ddg_addon import bridge, writers
from ..solvers import colormaps
from ..solvers.curvature import analyze_mesh
from ..solvers.curves import CurveError, curve_measures
from ..solvers.mesh_checks import MeshError

ATTR_AREA = "ddg_vertex_area"
ATTR_K = "ddg_gaussian_curvature"
ATTR_H = "ddg_mean_curvature"
ATTR_COLOR = "ddg_curvature_color"


def _fmt(x, unit=""):
    return "n/a" if x is None else f"{x:.6g}{unit}"


class OBJECT_OT_ddg_curvature_analysis(bpy.types.Operator):
    """Measure discrete curvature: writes vertex area, Gaussian and mean curvature attributes and a colour map, and reports area, volume, total mean curvature, Euler characteristic and genus (curves: length, total curvature, turning number)"""

    bl_idname = "object.ddg_curvature_analysis"
    bl_label = "Curvature Analysis"
    bl_options = {"REGISTER", "UNDO"}

    color_map: bpy.props.BoolProperty(
        name="Colour Map",
        description="Also write ddg_curvature_color (mean curvature, diverging, clipped at the 2nd/98th percentile) and show it",
        default=True,
    )
    space: bpy.props.EnumProperty(
        name="Space",
        items=[
            ("WORLD", "World", "Curvatures in scene units (1/m), including the object's scale"),
            ("OBJECT", "Object", "Curvatures of the local coordinates"),
        ],
        default="WORLD",
    )

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        if obj is None or obj.type not in {"MESH", "CURVE"}:
            cls.poll_message_set("Select a mesh or curve object")
            return False
        return True

    def execute(self, context):
        obj = context.active_object
        if obj.type == "CURVE":
            return self._curve(context, obj)
        return self._mesh(context, obj)

    def _mesh(self, context, obj):
        was_edit = obj.mode == "EDIT"
        arrays = bridge.read_mesh(obj, space=self.space)
        if len(arrays.positions) == 0 or len(arrays.triangles) == 0:
            self.report({"ERROR"}, f"{obj.name} has no faces to measure")
            return {"CANCELLED"}
        try:
            result = analyze_mesh(arrays.positions, arrays.triangles)
        except MeshError as exc:
            self.report({"ERROR"}, f"{obj.name}: {exc}")
            return {"CANCELLED"}
        if was_edit:
            bpy.ops.object.mode_set(mode="OBJECT")
        mesh = obj.data
        writers.write_point_attribute(mesh, ATTR_AREA, result.vertex_area)
        writers.write_point_attribute(mesh, ATTR_K, result.gaussian_curvature)
        writers.write_point_attribute(mesh, ATTR_H, result.mean_curvature)
        if self.color_map:
            writers.write_color_attribute(mesh, ATTR_COLOR, colormaps.diverging_colors(result.mean_curvature))
        mesh.update()
        if was_edit:
            bpy.ops.object.mode_set(mode="EDIT")
        for w in result.warnings:
            self.report({"WARNING"}, f"{obj.name}: {w}")
        warn = bridge.nonuniform_scale_warning(obj) if self.space == "OBJECT" else None
        if warn:
            self.report({"WARNING"}, warn)
        m = result.measures
        unit = "" if self.space == "OBJECT" else " m"
        msg = (
            f"{obj.name}: area {_fmt(m['area'], unit + '²')}, volume {_fmt(m['volume'], unit + '³')}, "
            f"∫H dA {_fmt(m['total_mean_curvature'], unit)}, ∫K dA {m['total_gaussian_curvature']:.6f} "
            f"(2πχ = {2 * math.pi * m['euler_characteristic']:.6f}), χ {m['euler_characteristic']}, "
            f"genus {m['genus']}, boundary loops {m['boundary_loops']}, Willmore ∫H² dA {m['willmore_energy']:.6g}"
        )
        context.scene.ddg.last_report = msg
        self.report({"INFO"}, msg)
        return {"FINISHED"}

    def _curve(self, context, obj):
        polylines = bridge.read_curve_polylines(obj, space=self.space)
        if not polylines:
            self.report({"ERROR"}, f"{obj.name} has no points")
            return {"CANCELLED"}
        lines, total_len = [], 0.0
        for i, (pts, closed) in enumerate(polylines):
            try:
                m = curve_measures(pts, closed)
            except CurveError as exc:
                self.report({"ERROR"}, f"{obj.name}, spline {i + 1}: {exc}")
                return {"CANCELLED"}
            total_len += m["length"]
            tn = f", turning number {m['turning_number']}" if closed else " (open)"
            lines.append(
                f"spline {i + 1}: length {m['length']:.6g}, total curvature {m['total_curvature']:.6g} rad, "
                f"signed {m['total_signed_curvature']:.6g} rad{tn}"
            )
        msg = f"{obj.name}: " + "; ".join(lines)
        context.scene.ddg.last_report = msg
        self.report({"INFO"}, msg)
        return {"FINISHED"}


CLASSES = (OBJECT_OT_ddg_curvature_analysis,)
