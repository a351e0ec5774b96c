"""Sample scene: Willmore fairing against Blender's Smooth Vertices (course notes ch. 5 §7).

Three copies of one noisy torus: the input (left), Blender's Smooth Vertices
run until it is as smooth as the fairing — same Willmore energy W — (middle),
and ``object.ddg_willmore_fair`` (right, the ``ddg_willmore`` shape key). The
Laplacian-type smoother removes the noise by shrinking the tube; Willmore
flow is scale invariant and keeps the volume. The numbers under each torus
are measured in the scene script.
"""

import importlib
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bpy  # noqa: E402
import numpy as np  # noqa: E402

import _common  # noqa: E402

SPACING = 2.45


def clay(name, rgb, roughness=0.45):
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    bsdf = mat.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = (*rgb, 1)
    bsdf.inputs["Roughness"].default_value = roughness
    return mat


def read_positions(obj, evaluated=True):
    if evaluated:
        ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
        me = ev.to_mesh()
    else:
        me = obj.data
    co = np.empty(3 * len(me.vertices), np.float32)
    me.vertices.foreach_get("co", co)
    if evaluated:
        ev.to_mesh_clear()
    return co.reshape(-1, 3).astype(float)


def triangles(obj):
    me = obj.data
    me.calc_loop_triangles()
    t = np.empty(3 * len(me.loop_triangles), np.int32)
    me.loop_triangles.foreach_get("vertices", t)
    return t.reshape(-1, 3).astype(np.int64)


def noisy_torus(location):
    """A torus with noise along its normals, like a scan (0.3 of the edge length, fixed seed)."""
    bpy.ops.mesh.primitive_torus_add(major_radius=0.78, minor_radius=0.32, major_segments=120,
                                     minor_segments=40, location=location, rotation=(math.radians(62), 0, 0))
    obj = bpy.context.object
    p = read_positions(obj, evaluated=False)
    ring = p[:, :2] / np.linalg.norm(p[:, :2], axis=1, keepdims=True) * 0.78
    normal = np.c_[p[:, :2] - ring, p[:, 2]]
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    noise = 0.3 * 0.041 * np.random.default_rng(11).standard_normal(len(p))
    obj.data.vertices.foreach_set("co", (p + noise[:, None] * normal).astype(np.float32).ravel())
    obj.data.update()
    bpy.ops.object.shade_smooth()
    return obj


def duplicate(obj, name, dx):
    new = obj.copy()
    new.data = obj.data.copy()
    new.name = name
    new.location.x += dx
    bpy.context.scene.collection.objects.link(new)
    return new


def activate(obj):
    for o in bpy.context.view_layer.objects:
        o.select_set(o == obj)
    bpy.context.view_layer.objects.active = obj


def label(text, location, size=0.14):
    curve = bpy.data.curves.new(f"Label {text[:12]}", type="FONT")
    curve.body = text
    curve.align_x = "CENTER"
    curve.align_y = "BOTTOM"
    curve.size = size
    obj = bpy.data.objects.new(curve.name, curve)
    bpy.context.scene.collection.objects.link(obj)
    obj.location = location
    obj.rotation_euler = (math.radians(35), 0, 0)
    mat = bpy.data.materials.new("Label")
    mat.use_nodes = True
    nodes = mat.node_tree.nodes
    bsdf = nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = (0.9, 0.9, 0.88, 1)
    bsdf.inputs["Emission Color"].default_value = (0.9, 0.9, 0.88, 1)
    bsdf.inputs["Emission Strength"].default_value = 1.5
    curve.materials.append(mat)
    return obj


def main():
    args = _common.start(__doc__)
    addon = _common.enable_addon()
    wm = importlib.import_module(f"{addon}.solvers.willmore")
    measures = importlib.import_module(f"{addon}.solvers.measures")
    scene = bpy.context.scene

    noisy = noisy_torus((-SPACING, 0, 0))
    noisy.name = "Noisy"
    tris = triangles(noisy)
    rest = read_positions(noisy, evaluated=False)
    volume0 = measures.enclosed_volume(rest, tris)
    w0 = wm.willmore_functional(rest, tris)

    faired = duplicate(noisy, "Willmore Fairing", 2 * SPACING)
    activate(faired)
    if bpy.ops.object.ddg_willmore_fair(steps=20, step_size=1.0, preserve="VOLUME") != {"FINISHED"}:
        raise SystemExit("Willmore fairing failed")
    x = read_positions(faired)
    w_fair = wm.willmore_functional(x, tris)
    dv_fair = measures.enclosed_volume(x, tris) / volume0 - 1

    # Smooth Vertices, one repeat at a time, until it is as smooth (in W) as the fairing.
    smooth = duplicate(noisy, "Smooth Vertices", SPACING)
    activate(smooth)
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.select_all(action="SELECT")
    repeats, w_smooth = 0, w0
    while w_smooth > w_fair and repeats < 400:
        bpy.ops.mesh.vertices_smooth(factor=0.5, repeat=1)
        repeats += 1
        smooth.update_from_editmode()
        w_smooth = wm.willmore_functional(read_positions(smooth, evaluated=False), tris)
    bpy.ops.object.mode_set(mode="OBJECT")
    y = read_positions(smooth, evaluated=False)
    dv_smooth = measures.enclosed_volume(y, tris) / volume0 - 1

    noisy.data.materials.append(clay("Clay Noisy", (0.72, 0.5, 0.36)))
    smooth.data.materials.append(clay("Clay Smooth Vertices", (0.62, 0.62, 0.6)))
    faired.data.materials.append(clay("Clay Willmore", (0.32, 0.52, 0.74)))
    z = -1.0
    label(f"noisy input\nW = {w0:.0f}", (-SPACING, -1.25, z + 0.01))
    label(f"Smooth Vertices ×{repeats}\nW = {w_smooth:.1f}, volume {100 * dv_smooth:+.1f} %", (0, -1.25, z + 0.01))
    label(f"Willmore fairing, 20 steps\nW = {w_fair:.1f}, volume {100 * dv_fair:+.1f} %", (SPACING, -1.25, z + 0.01))
    print(f"Willmore scene: W {w0:.1f} → {w_fair:.2f} (volume {100 * dv_fair:+.4f} %); Smooth Vertices ×{repeats}: "
          f"W {w_smooth:.2f}, volume {100 * dv_smooth:+.2f} %", flush=True)

    _common.ground(scene, z=z)
    _common.studio(scene, camera_location=(0, -8.4, 2.5), target=(0, 0, -0.25), lens=40,
                   samples=args.samples, resolution=args.resolution)
    scene.view_settings.exposure = -0.9  # keep the clay colours out of the Standard transform's clipping
    _common.finish(scene, args.out, "willmore_fairing")


if __name__ == "__main__":
    main()
