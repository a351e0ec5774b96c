"""Sample scene: discrete elastic rods baked on Blender curves (course notes ch. 6).

* three ropes clamped to a bar, released horizontally, swinging down — a soft
  rope, a stiffer cable and a thin cord (``object.ddg_rod_bake`` on two-point
  lines, resampled to 40 vertices on ``<name>_ddg_rod`` copies), baked
  together with collisions so they knock into each other instead of crossing;
* a ribbon hung between two posts and twisted by its end clamp through
  1.5 turns — the tilt keys turn the flat strip;
* a closed ring carrying 2 turns of twist, above Michell's threshold
  (Θ_c = 2π√3·α/β): it writhes out of its plane (ch. 6 Fig. 8).
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bpy  # noqa: E402
import numpy as np  # noqa: E402

import _common  # noqa: E402

FRAMES = 36
RENDER_FRAME = 22


def poly_curve(name, points, *, cyclic=False, bevel=0.0, extrude=0.0, mat=None):
    curve = bpy.data.curves.new(name, type="CURVE")
    curve.dimensions = "3D"
    curve.bevel_depth = bevel
    curve.bevel_resolution = 4
    curve.extrude = extrude
    curve.twist_mode = "MINIMUM"
    sp = curve.splines.new("POLY")
    p = np.asarray(points, float)
    sp.points.add(len(p) - 1)
    sp.points.foreach_set("co", np.column_stack([p, np.ones(len(p))]).astype(np.float32).ravel())
    sp.use_cyclic_u = cyclic
    if mat is not None:
        curve.materials.append(mat)
    obj = bpy.data.objects.new(name, curve)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def bake(objects):
    for o in bpy.context.scene.objects:
        o.select_set(o in objects)
    bpy.context.view_layer.objects.active = objects[0]
    if bpy.ops.object.ddg_rod_bake() != {"FINISHED"}:
        raise SystemExit(f"rod bake failed for {[o.name for o in objects]}")


def cylinder(name, a, b, radius, mat):
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = b - a
    bpy.ops.mesh.primitive_cylinder_add(radius=radius, depth=float(np.linalg.norm(d)), location=tuple((a + b) / 2))
    obj = bpy.context.object
    obj.name = name
    obj.rotation_mode = "QUATERNION"
    from mathutils import Vector

    obj.rotation_quaternion = Vector((0, 0, 1)).rotation_difference(Vector(tuple(d)))
    obj.data.materials.append(mat)
    bpy.ops.object.shade_smooth()
    return obj


def main():
    args = _common.start(__doc__)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, FRAMES
    scene.render.fps = 24
    steel = _common.material("Steel", (0.55, 0.56, 0.58), 0.3, 1.0)
    wood = _common.material("Wood", (0.35, 0.2, 0.1), 0.6)

    # --- ropes on a bar
    bar_z = 2.0
    cylinder("Bar", (-3.0, 0, bar_z), (-0.9, 0, bar_z), 0.035, wood)
    ropes = []
    for i, (x0, name, rgb, E, r) in enumerate([(-2.8, "Soft Rope", (0.8, 0.25, 0.1), 1e6, 0.012),
                                               (-2.1, "Cable", (0.1, 0.35, 0.8), 2e7, 0.008),
                                               (-1.4, "Cord", (0.85, 0.7, 0.15), 3e6, 0.005)]):
        start = np.array([x0, 0.0, bar_z])
        obj = poly_curve(name, [start, start + [1.3, 0, 0]], bevel=r, mat=_common.material(name, rgb, 0.7))
        s = obj.ddg_rod
        s.enabled = True
        s.vertex_count = 40
        s.radius = r
        s.youngs_modulus = E
        s.shear_modulus = E / 3
        s.damping = 0.01
        s.substeps = 10
        s.self_collision = True  # the three ropes swing in one plane: they collide instead of crossing
        ropes.append(obj)
    bake(ropes)

    # --- a twisted ribbon between two posts
    cylinder("Post L", (-0.5, 0, 0), (-0.5, 0, 1.6), 0.03, wood)
    cylinder("Post R", (1.0, 0, 0), (1.0, 0, 1.6), 0.03, wood)
    s_ = np.linspace(0, 1, 30)
    ribbon_pts = np.c_[-0.5 + 1.5 * s_, 0 * s_, 1.6 - 0.45 * np.sin(np.pi * s_)]
    ribbon = poly_curve("Ribbon", ribbon_pts, extrude=0.04, mat=_common.material("Ribbon", (0.1, 0.6, 0.35), 0.45))
    s = ribbon.ddg_rod
    s.enabled = True
    s.vertex_count = 30
    s.cross_section = "RIBBON"
    s.radius = 0.04
    s.aspect = 0.08
    s.youngs_modulus = 5e6
    s.shear_modulus = 5e6 / 3
    s.clamp_start = s.clamp_end = True
    s.twist_turns = 1.5
    s.damping = 0.05
    bake([ribbon])

    # --- Michell: a twisted ring writhes out of plane
    n = 48
    phi = 2 * np.pi * np.arange(n) / n
    R = 0.45
    ring_pts = np.c_[1.75 + R * np.cos(phi), 0.01 * np.cos(2 * phi), 1.1 + R * np.sin(phi)]
    ring = poly_curve("Twisted Ring", ring_pts, cyclic=True, bevel=0.018, mat=steel)
    s = ring.ddg_rod
    s.enabled = True
    s.vertex_count = n
    s.radius = 0.006
    s.youngs_modulus = 2e7
    s.shear_modulus = 2e7 / 3  # β/α = 2/3: Θ_c = 2π√3·3/2 ≈ 16.3 rad ≈ 2.6 turns
    s.twist_turns = 4.5
    s.use_gravity = False
    s.damping = 0.002
    s.substeps = 20
    bake([ring])

    _common.ground(scene, z=0.0)
    _common.studio(scene, camera_location=(-0.45, -6.2, 1.8), target=(-0.45, 0, 1.1), lens=32,
                   samples=args.samples, resolution=args.resolution)
    _common.finish(scene, args.out, "rods", frame=RENDER_FRAME)


if __name__ == "__main__":
    main()
