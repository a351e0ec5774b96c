"""Thin Blender operators: gather inputs, call one solver entry point, write results back."""

from . import bake_all, conformal_uv, curvature, curvature_flow, rods, shells, smoke, willmore

MODULES = (curvature, curvature_flow, rods, willmore, bake_all, conformal_uv, shells, smoke)
CLASSES = tuple(cls for m in MODULES for cls in m.CLASSES)


def register():
    for m in MODULES:
        if hasattr(m, "register"):
            m.register()


def unregister():
    for m in reversed(MODULES):
        if hasattr(m, "unregister"):
            m.unregister()
