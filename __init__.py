"""DDG Physics: Blender extension entry point.

Nothing from bpy is imported at module import time, so pytest (and any tool)
can import this package without Blender; the add-on modules are loaded in
``register()``.
"""


def register():
    from . import ddg_addon

    ddg_addon.register()


def unregister():
    from . import ddg_addon

    ddg_addon.unregister()
