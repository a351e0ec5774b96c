"""Bake implicit mean-curvature flow to shape keys or a PC2 cache."""

from __future__ import annotations

import bpy
import numpy as np

from ..ddg_addon import bridge, writers
from ..ddg_addon.polls import active_object_poll
from ..ddg_addon.bake import BakeError, BakeJob, BakeOperatorMixin, scene_frames
from ..ddg_addon.registry import BakeEntry, register_bake, unregister_bake
from ..solvers.curvature_flow import CurvatureFlow

PREFIX = "ddg_flow_"
SOLVER = "flow"


def _package():
    return __package__.rsplit(".", 1)[0]


def _mesh_poll(cls, context):
    return active_object_poll(cls, context, {"MESH"}, "a mesh object")


class OBJECT_OT_ddg_curvature_flow_bake(BakeOperatorMixin, bpy.types.Operator):
    """Bake mean-curvature flow smoothing over the scene's frame range (Esc cancels and keeps finished frames)"""

    bl_idname = "object.ddg_curvature_flow_bake"
    bl_label = "Bake Curvature Flow"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return _mesh_poll(cls, context)

    def build_job(self, context):
        obj = context.active_object
        settings = obj.ddg_flow
        scene = context.scene
        frames = scene_frames(scene)
        if obj.data.shape_keys is not None and any(
            not kb.name.startswith(PREFIX) for kb in obj.data.shape_keys.key_blocks[1:]
        ):
            self.extra_reports.append(("INFO", "the flow starts from the Basis shape; your shape keys are kept"))
        mesh = bridge.read_mesh(obj, space="OBJECT")
        if len(mesh.triangles) == 0:
            raise BakeError(f"{obj.name} has no faces")
        pinned = None
        if settings.pin_group:
            pinned = bridge.vertex_group_weights(obj, settings.pin_group) > 0.5
        flow = CurvatureFlow(mesh.positions, mesh.triangles, step=settings.step, substeps=settings.substeps,
                             pinned=pinned, preserve_volume=settings.preserve_volume)
        for w in flow.report.warnings:
            self.extra_reports.append(("WARNING", f"{obj.name}: {w}"))
        warn = bridge.nonuniform_scale_warning(obj)
        if warn:
            self.extra_reports.append(("WARNING", warn))
        mode = writers.choose_output(settings.output, len(frames), mesh.n_vertices)
        # The previous bake (keys or cache modifier, never the user's keys) goes when the first new frame arrives.
        if mode == "PC2":
            writer = writers.PC2CacheWriter(obj, SOLVER, mesh.n_vertices, frames[0], package=_package(),
                                            cleanup=lambda: remove_flow_bake(obj))
            if writer.warning:
                self.extra_reports.append(("WARNING", writer.warning))
        else:
            writer = writers.ShapeKeyWriter(obj, PREFIX, cleanup=lambda: remove_flow_bake(obj, keep_basis=True))
        return BakeJob("Curvature Flow", frames, mesh.positions, flow.iter_frames(len(frames) - 1), writer)


def remove_flow_bake(obj, keep_basis: bool = False) -> int:
    """Remove this solver's shape keys and cache modifier from ``obj``; returns items removed.

    The ``Basis`` left alone with no other keys is removed too unless ``keep_basis``.
    """
    removed = 0
    mod = obj.modifiers.get(f"DDG Cache {SOLVER}")
    if mod is not None:
        obj.modifiers.remove(mod)
        removed += 1
    return removed + writers.remove_shape_keys(obj, PREFIX, drop_lone_basis=not keep_basis)


class OBJECT_OT_ddg_curvature_flow_free(bpy.types.Operator):
    """Delete the baked curvature flow (its ddg_flow_ shape keys or cache modifier); other shape keys stay"""

    bl_idname = "object.ddg_curvature_flow_free"
    bl_label = "Free Curvature Flow Bake"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return _mesh_poll(cls, context)

    def execute(self, context):
        n = remove_flow_bake(context.active_object)
        self.report({"INFO"}, f"removed {n} baked items" if n else "nothing was baked")
        return {"FINISHED"}


CLASSES = (OBJECT_OT_ddg_curvature_flow_bake, OBJECT_OT_ddg_curvature_flow_free)


def register():
    register_bake(BakeEntry("curvature_flow", "Curvature Flow", "object.ddg_curvature_flow_bake",
                            lambda obj: obj.type == "MESH" and obj.ddg_flow.enabled))


def unregister():
    unregister_bake("curvature_flow")
