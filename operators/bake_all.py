"""Bake every enabled DDG simulation in the scene."""

from __future__ import annotations

import bpy

from ..ddg_addon.bake import bake_all


class SCENE_OT_ddg_bake_all(bpy.types.Operator):
    """Bake every object whose DDG simulation is enabled, one after the other"""

    bl_idname = "scene.ddg_bake_all"
    bl_label = "Bake All DDG"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        if context.scene is None:
            cls.poll_message_set("No scene")
            return False
        if context.mode != "OBJECT":
            cls.poll_message_set("Switch to Object Mode to bake")
            return False
        return True

    def execute(self, context):
        results = bake_all(context)
        if not results:
            self.report({"WARNING"}, "no object has a DDG simulation enabled")
            return {"CANCELLED"}
        failed = [f"{o} ({label})" for o, label, r in results if "FINISHED" not in r]
        if failed:
            self.report({"ERROR"}, "bake failed for " + ", ".join(failed))
            return {"FINISHED"} if len(failed) < len(results) else {"CANCELLED"}
        self.report({"INFO"}, f"baked {len(results)} simulations")
        return {"FINISHED"}


CLASSES = (SCENE_OT_ddg_bake_all,)
