"""Sample scene: a checkerboard through the conformal UV map ``DDG_Conformal`` (course notes ch. 10).

Three meshes unwrapped with ``uv.ddg_conformal_unwrap`` in Edit Mode and shaded
with a checker texture read through ``DDG_Conformal`` (the meshes' own ``UVMap``
is left as Blender made it):

* a subdivided Suzanne, no seams at all — the solver joins the head's two
  holes with a cut and adds up to 8 cones automatically until |u| ≤ 0.5 (the
  checker squares stay square: conformal);
* a torus, closed and without seams — cut along its two generator loops, it is
  flat, so the checker tiles it without distortion of size;
* a wavy sheet unwrapped to a rectangle (four right-angle corners).
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bpy  # noqa: E402
import numpy as np  # noqa: E402

import _common  # noqa: E402

LAYER = "DDG_Conformal"


def checker_material(name, scale, color_a, color_b):
    """Principled material whose base colour is a checker texture in the UV map ``DDG_Conformal``."""
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    nt = mat.node_tree
    bsdf = nt.nodes.get("Principled BSDF")
    uvmap = nt.nodes.new("ShaderNodeUVMap")
    uvmap.uv_map = LAYER
    checker = nt.nodes.new("ShaderNodeTexChecker")
    checker.inputs["Scale"].default_value = scale
    checker.inputs["Color1"].default_value = color_a
    checker.inputs["Color2"].default_value = color_b
    nt.links.new(uvmap.outputs["UV"], checker.inputs["Vector"])
    nt.links.new(checker.outputs["Color"], bsdf.inputs["Base Color"])
    bsdf.inputs["Roughness"].default_value = 0.5
    return mat


def unwrap(obj, **kwargs):
    """Select only ``obj``, unwrap all its faces in Edit Mode, return the operator's report line."""
    for o in bpy.context.scene.objects:
        o.select_set(o == obj)
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.select_all(action="SELECT")
    result = bpy.ops.uv.ddg_conformal_unwrap(**kwargs)
    bpy.ops.object.mode_set(mode="OBJECT")
    if result != {"FINISHED"}:
        raise SystemExit(f"conformal unwrap failed on {obj.name}")
    return bpy.context.scene.ddg.last_report


def suzanne():
    bpy.ops.mesh.primitive_monkey_add(size=1.5, location=(-2.5, 0, 0.05), rotation=(0, 0, _common.deg(-25)))
    obj = bpy.context.object
    obj.name = "Suzanne"
    mod = obj.modifiers.new("Subdivision", "SUBSURF")
    mod.levels = mod.render_levels = 2
    bpy.ops.object.modifier_apply(modifier=mod.name)
    bpy.ops.object.shade_smooth()
    return obj


def torus():
    bpy.ops.mesh.primitive_torus_add(major_radius=0.75, minor_radius=0.33, major_segments=96, minor_segments=40,
                                     location=(0, 0, -0.3), rotation=(_common.deg(62), 0, 0))
    obj = bpy.context.object
    obj.name = "Torus"
    bpy.ops.object.shade_smooth()
    return obj


def sheet():
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=48, y_subdivisions=48, size=1.7, location=(2.5, 0, -0.2),
                                    rotation=(_common.deg(55), 0, _common.deg(20)))
    obj = bpy.context.object
    obj.name = "Sheet"
    me = obj.data
    co = np.empty(3 * len(me.vertices), np.float32)
    me.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    co[:, 2] = 0.25 * np.sin(3.5 * co[:, 0]) * np.cos(2.5 * co[:, 1]) + 0.15 * co[:, 0] ** 2
    me.vertices.foreach_set("co", co.ravel())
    me.update()
    bpy.ops.object.shade_smooth()
    return obj


def main():
    args = _common.start(__doc__)
    scene = bpy.context.scene
    warm = checker_material("Checker Warm", 12.0, (0.85, 0.42, 0.12, 1), (0.95, 0.9, 0.82, 1))
    cool = checker_material("Checker Cool", 24.0, (0.1, 0.35, 0.7, 1), (0.9, 0.93, 0.97, 1))
    green = checker_material("Checker Green", 14.0, (0.12, 0.5, 0.25, 1), (0.92, 0.95, 0.9, 1))
    for make, mat, kwargs in ((suzanne, warm, dict(cone_mode="AUTO", cone_count=8, max_scale=0.5)),
                              (torus, cool, dict()),
                              (sheet, green, dict(boundary="RECTANGLE"))):
        obj = make()
        print(f"{obj.name}: {unwrap(obj, **kwargs)}", flush=True)
        obj.data.materials.append(mat)
    _common.ground(scene, z=-1.05)
    _common.studio(scene, camera_location=(0, -8.5, 2.6), target=(0, 0, -0.1), lens=42,
                   samples=args.samples, resolution=args.resolution)
    _common.finish(scene, args.out, "conformal_uv")


if __name__ == "__main__":
    main()
