"""Add-on preferences (Edit › Preferences › Add-ons › DDG Physics)."""

from __future__ import annotations

import bpy

ROOT_PACKAGE = __package__.rsplit(".", 1)[0]


class DDG_AP_preferences(bpy.types.AddonPreferences):
    bl_idname = ROOT_PACKAGE

    modal_time_slice_ms: bpy.props.IntProperty(
        name="Interactive Time Slice",
        description="Milliseconds of solver work per UI update during interactive bakes (lower keeps the UI smoother)",
        default=33, min=5, max=1000,
    )

    def draw(self, context):
        self.layout.prop(self, "modal_time_slice_ms")


def preferences(context=None):
    context = context or bpy.context
    addon = context.preferences.addons.get(ROOT_PACKAGE)
    return addon.preferences if addon is not None else None


CLASSES = (DDG_AP_preferences,)
