"""Panels: Properties › Physics for simulation settings, 3D View › Sidebar › DDG for actions."""

from __future__ import annotations

import bpy


class DDGPhysicsPanel:
    """Mixin for a simulation's panel in Properties › Physics: closed by default, shown for
    ``object_types``, its header toggling ``Object.<settings>.enabled``."""

    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "physics"
    bl_options = {"DEFAULT_CLOSED"}
    settings = ""  # name of the Object PointerProperty holding the settings
    object_types = frozenset({"MESH"})

    @classmethod
    def poll(cls, context):
        return context.object is not None and context.object.type in cls.object_types

    def draw_header(self, context):
        self.layout.prop(getattr(context.object, self.settings), "enabled", text="")


class DDG_PT_flow_physics(DDGPhysicsPanel, bpy.types.Panel):
    bl_label = "DDG Curvature Flow"
    settings = "ddg_flow"

    def draw_header_preset(self, context):
        self.layout.menu("DDG_MT_flow_presets", text="", icon="PRESET")

    def draw(self, context):
        obj = context.object
        s = obj.ddg_flow
        layout = self.layout
        layout.use_property_split = True
        layout.active = s.enabled
        row = layout.row(align=True)
        row.menu("DDG_MT_flow_presets", text=bpy.types.DDG_MT_flow_presets.bl_label)
        row.operator("object.ddg_flow_preset_add", text="", icon="ADD")
        row.operator("object.ddg_flow_preset_add", text="", icon="REMOVE").remove_active = True
        col = layout.column()
        col.prop(s, "step")
        col.prop(s, "substeps")
        col.prop(s, "preserve_volume")
        col.prop_search(s, "pin_group", obj, "vertex_groups")
        col.prop(s, "output")
        col.label(text=f"Frames {context.scene.frame_start}–{context.scene.frame_end} (scene range)")
        row = layout.row(align=True)
        row.operator("object.ddg_curvature_flow_bake", icon="PHYSICS")
        row.operator("object.ddg_curvature_flow_free", text="", icon="TRASH")


class DDG_PT_sidebar_analysis(bpy.types.Panel):
    bl_label = "Curvature Analysis"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "DDG"

    def draw(self, context):
        layout = self.layout
        layout.operator("object.ddg_curvature_analysis", icon="MOD_SMOOTH")
        report = context.scene.ddg.last_report
        if report:
            box = layout.box()
            for part in report.split(", "):
                box.label(text=part)


class DDG_PT_sidebar_bake(bpy.types.Panel):
    bl_label = "Bake"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "DDG"

    def draw(self, context):
        layout = self.layout
        obj = context.object
        if obj is not None and obj.type == "MESH":
            col = layout.column(align=True)
            col.prop(obj.ddg_flow, "enabled")
            row = col.row(align=True)
            row.operator("object.ddg_curvature_flow_bake", text="Bake Flow", icon="PHYSICS")
            row.operator("object.ddg_curvature_flow_free", text="", icon="TRASH")
            col = layout.column(align=True)
            col.prop(obj.ddg_shell, "enabled")
            row = col.row(align=True)
            row.operator("object.ddg_shell_bake", text="Bake Shell", icon="MOD_CLOTH")
            row.operator("object.ddg_shell_clear", text="", icon="TRASH")
        layout.separator()
        layout.operator("scene.ddg_bake_all", icon="RENDER_ANIMATION")


class DDG_PT_sidebar_willmore(bpy.types.Panel):
    bl_label = "Willmore Fairing"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "DDG"

    def draw(self, context):
        layout = self.layout
        col = layout.column(align=True)
        if context.mode == "EDIT_MESH":
            col.operator("object.ddg_willmore_fair", text="Fair Selection", icon="MOD_SMOOTH")
            col.label(text="Unselected vertices stay fixed")
        else:
            row = col.row(align=True)
            row.operator("object.ddg_willmore_fair", icon="MOD_SMOOTH")
            row.operator("object.ddg_willmore_clear", text="", icon="TRASH")
        col.label(text="Options: Adjust Last Operation (F9)")


class DDG_MT_object(bpy.types.Menu):
    """Object › DDG: the add-on's object-mode tools."""

    bl_label = "DDG"
    bl_idname = "DDG_MT_object"

    def draw(self, context):
        layout = self.layout
        layout.operator("object.ddg_curvature_analysis")
        layout.operator("object.ddg_willmore_fair")
        layout.operator("object.ddg_willmore_clear")
        layout.separator()
        layout.operator("object.ddg_curvature_flow_bake")
        layout.operator("object.ddg_curvature_flow_free")
        layout.operator("object.ddg_shell_bake")
        layout.operator("object.ddg_shell_clear")
        layout.operator("object.ddg_smoke_bake")
        layout.operator("object.ddg_smoke_clear")
        layout.operator("scene.ddg_bake_all")


def _object_menu(self, context):
    self.layout.separator()
    self.layout.menu(DDG_MT_object.bl_idname)


def _edit_mesh_menu(self, context):
    self.layout.separator()
    self.layout.operator("object.ddg_willmore_fair", text="Willmore Fairing (Selection)")


MENUS = ((bpy.types.VIEW3D_MT_object, _object_menu), (bpy.types.VIEW3D_MT_edit_mesh, _edit_mesh_menu))

CLASSES = (DDG_PT_flow_physics, DDG_PT_sidebar_analysis, DDG_PT_sidebar_bake, DDG_PT_sidebar_willmore, DDG_MT_object)


def register_menus():
    for menu, fn in MENUS:
        menu.append(fn)


def unregister_menus():
    for menu, fn in MENUS:
        menu.remove(fn)
