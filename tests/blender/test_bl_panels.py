"""Physics-tab panels: each shows for its object types only and its header toggles a real setting."""

import bpy
import pytest

from bl_helpers import link_and_select, mesh_from_arrays

PANELS = {  # class name: (settings attribute, object types it is for)
    "DDG_PT_flow_physics": ("ddg_flow", {"MESH"}),
    "DDG_PT_rod_physics": ("ddg_rod", {"CURVE", "CURVES"}),
    "DDG_PT_shell_physics": ("ddg_shell", {"MESH"}),
    "DDG_PT_smoke": ("ddg_smoke", {"MESH"}),
    "DDG_PT_smoke_emitter": ("ddg_smoke_emitter", {"MESH"}),
}


def _objects():
    mesh = mesh_from_arrays("m", [(0, 0, 0), (1, 0, 0), (0, 1, 0)], [(0, 1, 2)])
    curve_data = bpy.data.curves.new("c", "CURVE")
    curve_data.splines.new("POLY").points.add(1)
    curve = link_and_select(bpy.data.objects.new("c", curve_data))
    return {"MESH": mesh, "CURVE": curve}


@pytest.mark.parametrize("name", sorted(PANELS))
def test_physics_panel_poll_and_header_setting(scene, name):
    cls = getattr(bpy.types, name)
    settings, types = PANELS[name]
    assert cls.bl_context == "physics" and cls.settings == settings
    for kind, obj in _objects().items():
        with bpy.context.temp_override(object=obj, active_object=obj):
            assert cls.poll(bpy.context) == (kind in types), (name, kind)
        if kind in types:
            assert isinstance(getattr(obj, settings).enabled, bool)  # what draw_header toggles


def test_smoke_panels_hide_on_the_baked_output(scene, addon_module):
    smoke_output = addon_module("ddg_addon.smoke_output")
    out = mesh_from_arrays("d_ddg_smoke", [(0, 0, 0), (1, 0, 0), (0, 1, 0)], [(0, 1, 2)])
    out[smoke_output.SOURCE_PROP] = "d"
    with bpy.context.temp_override(object=out, active_object=out):
        assert not bpy.types.DDG_PT_smoke.poll(bpy.context)
        assert not bpy.types.DDG_PT_smoke_emitter.poll(bpy.context)
        assert bpy.types.DDG_PT_shell_physics.poll(bpy.context)
