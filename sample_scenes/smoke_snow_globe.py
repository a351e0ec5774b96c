"""Sample scene: a snow globe with a swirl (DDG Smoke, course notes ch. 9 Fig. 10).

A glass sphere (the container, ~12K tets) on a wooden base holds a little
fir tree — a closed mesh in the domain's *Obstacles* collection, so it is a
hole in the tet mesh and the flow goes round it. Two small emitters near
the top push heavy, cold "snow" smoke (α = 0.6, no heat lift) sideways
around the vertical axis for the first second, then stop: the swirl keeps
turning (circulation is preserved) while the two snow arms sink and wind
round the tree. Rendered at frame 20, before the snow fills the globe.
"""

import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bpy  # noqa: E402

import _common  # noqa: E402
import _smoke  # noqa: E402

FRAMES = 36
RENDER_FRAME = 20  # the two snow arms still wind round the axis (later they fill the globe)
N_EMITTERS = 2  # two arms read as a swirl; four symmetric ones smear into a ring
CENTRE = (0.0, 0.0, 0.75)
RADIUS = 0.6


def main():
    args = _common.start(__doc__)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, FRAMES
    scene.render.fps = 24
    bpy.ops.mesh.primitive_ico_sphere_add(radius=RADIUS, subdivisions=4, location=CENTRE)
    globe = bpy.context.object
    globe.name = "Globe"
    globe.data.shade_smooth()
    globe.data.materials.append(_smoke.glass_material("Globe Glass", tint=(0.95, 0.97, 1.0), ior=1.02))
    # the tree: a stack of two cones on a trunk, joined into one closed mesh
    parts = []
    for depth, r, z in ((0.28, 0.16, 0.42), (0.22, 0.12, 0.58)):
        bpy.ops.mesh.primitive_cone_add(vertices=16, radius1=r, depth=depth, location=(0, 0, z))
        parts.append(bpy.context.object)
    bpy.ops.mesh.primitive_cylinder_add(vertices=12, radius=0.035, depth=0.16, location=(0, 0, 0.27))
    parts.append(bpy.context.object)
    tree = _smoke.union(parts, "Tree")
    tree.data.materials.append(_smoke.solid_material("Fir", (0.05, 0.25, 0.08), 0.7))
    holes = bpy.data.collections.new("Globe Obstacles")
    scene.collection.children.link(holes)
    for c in list(tree.users_collection):
        c.objects.unlink(tree)
    holes.objects.link(tree)
    bpy.ops.mesh.primitive_cylinder_add(vertices=48, radius=0.5, depth=0.18, location=(0, 0, 0.09))
    base = bpy.context.object
    base.name = "Base"
    base.data.materials.append(_smoke.solid_material("Wood", (0.25, 0.12, 0.05), 0.5))
    s = globe.ddg_smoke
    s.enabled = True
    s.target_tets = 12000
    s.obstacles = holes
    s.buoyancy_density = 0.6
    s.buoyancy_temperature = 0.0
    s.hide_domain = False
    s.smoke_color = (0.95, 0.97, 1.0)
    s.density_scale = 20.0
    s.emission_strength = 0.0
    for i in range(N_EMITTERS):
        a = i * 2 * math.pi / N_EMITTERS
        loc = (0.3 * math.cos(a), 0.3 * math.sin(a), 0.95)
        bpy.ops.mesh.primitive_ico_sphere_add(radius=0.12, subdivisions=2, location=loc)
        em = bpy.context.object
        em.name = f"Snow {i}"
        e = em.ddg_smoke_emitter
        e.enabled = True
        e.rate = 3.0
        e.temperature = 0.0
        e.velocity = (-1.2 * math.sin(a), 1.2 * math.cos(a), 0.0)  # counter-clockwise about z
        em.hide_render = True
        e.keyframe_insert("rate", frame=24)  # one second of snow and stirring, then still
        e.keyframe_insert("velocity", frame=24)
        e.rate, e.velocity = 0.0, (0.0, 0.0, 0.0)
        e.keyframe_insert("rate", frame=25)
        e.keyframe_insert("velocity", frame=25)
    _smoke.bake(globe)
    ground = _common.ground(scene, z=0.0)
    # a near-black floor: seen through the globe it is the backdrop of the white snow
    ground.active_material.node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value = (0.02, 0.02, 0.025, 1)
    _common.studio(scene, camera_location=(0.0, -2.9, 1.1), target=(0, 0, 0.7), lens=50,
                   samples=args.samples, resolution=args.resolution)
    _smoke.volume_render_settings(scene)
    scene.cycles.volume_bounces = 1  # snow is white: it needs light scattered more than once
    _common.finish(scene, args.out, "smoke_snow_globe", frame=RENDER_FRAME)


if __name__ == "__main__":
    main()
