"""Sample scene: curvature-flow smoothing baked to shape keys (course notes ch. 3).

A noisy bumpy blob (left, the rest shape) and the same mesh after 12 frames
of implicit, volume-preserving mean-curvature flow (right), rendered at the
last baked frame: the noise is gone, the bumps and the volume stay.
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bpy  # noqa: E402
import numpy as np  # noqa: E402

import _common  # noqa: E402


def clay(name, rgb):
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    bsdf = mat.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = (*rgb, 1)
    bsdf.inputs["Roughness"].default_value = 0.5
    return mat


def noisy_blob(location):
    """A bumpy closed blob with per-vertex noise along the normals (a stand-in for a scan)."""
    bpy.ops.mesh.primitive_ico_sphere_add(subdivisions=6, radius=0.95, location=location)
    obj = bpy.context.object
    me = obj.data
    co = np.empty(3 * len(me.vertices), np.float32)
    me.vertices.foreach_get("co", co)
    p = co.reshape(-1, 3).astype(float)
    u = p / np.linalg.norm(p, axis=1, keepdims=True)
    bump = 0.12 * np.sin(5 * u[:, 0]) * np.sin(4 * u[:, 1] + 1) + 0.08 * np.cos(7 * u[:, 2] + 2 * u[:, 0])
    noise = 0.012 * np.random.default_rng(7).standard_normal(len(p))
    me.vertices.foreach_set("co", (p * (1 + bump + noise)[:, None]).astype(np.float32).ravel())
    me.update()
    bpy.ops.object.shade_smooth()
    return obj


def main():
    args = _common.start(__doc__)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, 12
    before = noisy_blob((-1.15, 0, 0))
    before.name = "Noisy"
    before.data.materials.append(clay("Clay Noisy", (0.75, 0.45, 0.3)))
    after = before.copy()
    after.data = before.data.copy()
    after.name = "Curvature Flow"
    after.location.x = 1.15
    scene.collection.objects.link(after)
    after.data.materials[0] = clay("Clay Smooth", (0.35, 0.55, 0.75))
    for o in scene.objects:
        o.select_set(o == after)
    bpy.context.view_layer.objects.active = after
    after.ddg_flow.enabled = True
    after.ddg_flow.step = 0.25
    after.ddg_flow.output = "SHAPE_KEYS"
    if bpy.ops.object.ddg_curvature_flow_bake() != {"FINISHED"}:
        raise SystemExit("bake failed")
    _common.ground(scene, z=-0.95)
    _common.studio(scene, camera_location=(0, -6.2, 1.6), target=(0, 0, -0.05), lens=45,
                   samples=args.samples, resolution=args.resolution)
    _common.finish(scene, args.out, "curvature_flow", frame=scene.frame_end)


if __name__ == "__main__":
    main()
