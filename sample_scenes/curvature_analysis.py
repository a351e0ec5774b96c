"""Sample scene: discrete curvature as a colour map (course notes ch. 3).

Three surfaces — a bumpy blob, a torus and a subdivided Suzanne — analysed
with ``object.ddg_curvature_analysis``; their material shows the
``ddg_curvature_color`` attribute (mean curvature, blue concave → red convex).
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bpy  # noqa: E402
import numpy as np  # noqa: E402

import _common  # noqa: E402


def blob():
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=5, radius=0.9, location=(-2.4, 0, 0))
    obj = bpy.context.object
    obj.name = "Blob"
    co = np.empty(3 * len(obj.data.vertices), np.float32)
    obj.data.vertices.foreach_get("co", co)
    p = co.reshape(-1, 3).astype(float)
    u = p / np.linalg.norm(p, axis=1, keepdims=True)
    bump = 0.12 * np.sin(5 * u[:, 0]) * np.sin(4 * u[:, 1] + 1) + 0.08 * np.cos(7 * u[:, 2] + 2 * u[:, 0])
    obj.data.vertices.foreach_set("co", (p * (1 + bump)[:, None]).astype(np.float32).ravel())
    obj.data.update()
    return obj


def torus():
    bpy.ops.mesh.primitive_torus_add(major_radius=0.72, minor_radius=0.44, major_segments=96, minor_segments=48,
                                     location=(0, 0, 0), rotation=(_common.deg(65), 0, 0))
    obj = bpy.context.object
    obj.name = "Torus"
    return obj


def suzanne():
    bpy.ops.mesh.primitive_monkey_add(size=1.6, location=(2.4, 0, 0), rotation=(0, 0, _common.deg(-20)))
    obj = bpy.context.object
    obj.name = "Suzanne"
    mod = obj.modifiers.new("Subdivision", "SUBSURF")
    mod.levels = mod.render_levels = 2
    bpy.ops.object.modifier_apply(modifier=mod.name)
    return obj


def main():
    args = _common.start(__doc__)
    scene = bpy.context.scene
    mat = _common.color_attribute_material("Curvature", "ddg_curvature_color")
    for make in (blob, torus, suzanne):
        obj = make()
        bpy.ops.object.shade_smooth()
        for o in scene.objects:
            o.select_set(o == obj)
        bpy.context.view_layer.objects.active = obj
        result = bpy.ops.object.ddg_curvature_analysis()
        if result != {"FINISHED"}:
            raise SystemExit(f"curvature analysis failed on {obj.name}")
        obj.data.materials.append(mat)
        print(scene.ddg.last_report, flush=True)
    _common.ground(scene, z=-1.05)
    _common.studio(scene, camera_location=(0, -8.5, 2.6), target=(0, 0, -0.05), lens=42,
                   samples=args.samples, resolution=args.resolution)
    _common.finish(scene, args.out, "curvature_analysis")


if __name__ == "__main__":
    main()
