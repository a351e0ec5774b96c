"""Property groups: per object (``Object.ddg_flow``) and per scene (``Scene.ddg``)."""

from __future__ import annotations

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty, StringProperty

from .writers import OUTPUT_ITEMS


class DDG_PG_flow(bpy.types.PropertyGroup):
    """Mean-curvature flow settings of one mesh object (Properties › Physics › DDG Curvature Flow)."""

    enabled: BoolProperty(
        name="Curvature Flow",
        description="Include this object in DDG bakes (Bake All, command-line --bake-all)",
        default=False,
    )
    step: FloatProperty(
        name="Step",
        description=(
            "Flow time per frame, dimensionless: τ = step × (mean edge length)², so a value means the same "
            "on any mesh and scale; 1 smooths features about one edge wide per frame"
        ),
        default=0.5, min=1e-6, soft_max=20.0, precision=3,
    )
    substeps: IntProperty(name="Substeps", description="Implicit steps per frame (dimensionless count)", default=1, min=1, max=100)
    preserve_volume: BoolProperty(
        name="Preserve Volume",
        description="Closed meshes: rescale each step so the enclosed volume stays that of the rest shape",
        default=True,
    )
    pin_group: StringProperty(
        name="Pin Group",
        description="Vertex group whose vertices (weight > 0.5) do not move; open boundaries are always pinned",
        default="",
    )
    output: EnumProperty(name="Output", items=OUTPUT_ITEMS, default="AUTO",
                         description="Where baked frames go")


class DDG_PG_scene(bpy.types.PropertyGroup):
    """Scene-wide DDG settings."""

    analysis_space: EnumProperty(
        name="Space",
        items=[
            ("WORLD", "World", "Measure in world space, in scene units (metres), with the object's transform"),
            ("OBJECT", "Object", "Measure the mesh's local coordinates (ignores the object transform)"),
        ],
        default="WORLD",
    )
    last_report: StringProperty(name="Last Measurement", default="")


CLASSES = (DDG_PG_flow, DDG_PG_scene)


def register_properties():
    bpy.types.Object.ddg_flow = PointerProperty(type=DDG_PG_flow)
    bpy.types.Scene.ddg = PointerProperty(type=DDG_PG_scene)


def unregister_properties():
    for owner, attr in ((bpy.types.Object, "ddg_flow"), (bpy.types.Scene, "ddg")):
        if hasattr(owner, attr):
            delattr(owner, attr)
