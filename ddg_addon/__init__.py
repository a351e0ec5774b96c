"""Blender-facing half of DDG Physics: registration, properties, panels, bridge.

Imported lazily by the root ``register()``; nothing here runs at import of the
root package.
"""

from __future__ import annotations

import bpy

from .. import operators
from . import panels, prefs, presets_ui, props

_CLASSES = (*props.CLASSES, *prefs.CLASSES, *presets_ui.CLASSES, *operators.CLASSES, *panels.CLASSES)


def register():
    for cls in _CLASSES:
        bpy.utils.register_class(cls)
    props.register_properties()
    operators.register()
    panels.register_menus()


def unregister():
    panels.unregister_menus()
    operators.unregister()
    props.unregister_properties()
    for cls in reversed(_CLASSES):
        if getattr(cls, "is_registered", True):
            bpy.utils.unregister_class(cls)
