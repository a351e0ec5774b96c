"""Presets for simulation settings, as Blender's cloth has them.

Shipped presets live in ``ddg_addon/presets/<kind>/``; presets the user saves
go to Blender's user preset folder ``presets/ddg_physics/<kind>/``. The menu
lists both.
"""

from __future__ import annotations

from pathlib import Path

import bpy
from bl_operators.presets import AddPresetBase

SHIPPED = Path(__file__).resolve().parent / "presets"


class DDG_MT_flow_presets(bpy.types.Menu):
    bl_label = "Curvature Flow Presets"
    preset_subdir = "ddg_physics/flow"
    preset_operator = "script.execute_preset"

    def draw(self, context):
        dirs = [str(SHIPPED / "flow")] + bpy.utils.preset_paths(self.preset_subdir)
        self.path_menu(dirs, self.preset_operator, props_default={"menu_idname": self.bl_idname},
                       filter_ext=lambda ext: ext.lower() == ".py")


class DDG_OT_flow_preset_add(AddPresetBase, bpy.types.Operator):
    """Save or remove a curvature flow preset"""

    bl_idname = "object.ddg_flow_preset_add"
    bl_label = "Add Curvature Flow Preset"
    preset_menu = "DDG_MT_flow_presets"
    preset_subdir = "ddg_physics/flow"
    preset_defines = ["obj = bpy.context.object"]
    preset_values = ["obj.ddg_flow.step", "obj.ddg_flow.substeps", "obj.ddg_flow.preserve_volume"]


class DDG_MT_shell_presets(bpy.types.Menu):
    bl_label = "Shell Material Presets"
    preset_subdir = "ddg_physics/shell"
    preset_operator = "script.execute_preset"

    def draw(self, context):
        dirs = [str(SHIPPED / "shell")] + bpy.utils.preset_paths(self.preset_subdir)
        self.path_menu(dirs, self.preset_operator, props_default={"menu_idname": self.bl_idname},
                       filter_ext=lambda ext: ext.lower() == ".py")


class DDG_OT_shell_preset_add(AddPresetBase, bpy.types.Operator):
    """Save or remove a DDG Shell material preset"""

    bl_idname = "object.ddg_shell_preset_add"
    bl_label = "Add Shell Material Preset"
    preset_menu = "DDG_MT_shell_presets"
    preset_subdir = "ddg_physics/shell"
    preset_defines = ["obj = bpy.context.object"]
    preset_values = [f"obj.ddg_shell.{k}" for k in (
        "area_density", "thickness", "youngs_modulus", "poisson_ratio", "membrane", "air_damping", "bending_damping",
        "friction", "use_plasticity", "plastic_yield_angle", "plastic_rate", "substeps", "strain_limit")]


CLASSES = (DDG_MT_flow_presets, DDG_OT_flow_preset_add, DDG_MT_shell_presets, DDG_OT_shell_preset_add)
