"""Shared set-up for sample scenes: enable the add-on, camera, lights, Cycles, output paths.

A scene script runs either as ``python sample_scenes/X.py --out out`` (Blender
as a module; ``make demo`` installs the extension first and passes
``DDG_EXTENSION_ZIP``) or inside Blender: ``blender -b --python sample_scenes/X.py -- --out out``.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

import bpy

ROOT = Path(__file__).resolve().parents[1]


def start(description: str):
    argv = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else sys.argv[1:]
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--out", default=str(ROOT / "out"))
    ap.add_argument("--samples", type=int, default=int(os.environ.get("DDG_DEMO_SAMPLES", "48")))
    ap.add_argument("--resolution", type=int, default=int(os.environ.get("DDG_DEMO_RES", "720")))
    args = ap.parse_args(argv)
    Path(args.out).mkdir(parents=True, exist_ok=True)
    enable_addon()
    bpy.ops.wm.read_homefile(use_empty=True)
    return args


def enable_addon():
    import addon_utils

    zip_path = os.environ.get("DDG_EXTENSION_ZIP")
    name = next((m.__name__ for m in addon_utils.modules(refresh=True) if m.__name__.endswith("ddg_physics")), None)
    if name is None and zip_path:
        bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default", enable_on_install=True, overwrite=True)
        name = next((m.__name__ for m in addon_utils.modules(refresh=True) if m.__name__.endswith("ddg_physics")), None)
    if name is None:
        raise SystemExit("DDG Physics is not installed (run `make demo`)")
    if name not in bpy.context.preferences.addons:
        addon_utils.enable(name, default_set=True)
    if name not in bpy.context.preferences.addons:
        raise SystemExit(f"could not enable {name}")
    return name


def look_at(obj, target):
    from mathutils import Vector

    direction = Vector(target) - obj.location
    obj.rotation_euler = direction.to_track_quat("-Z", "Y").to_euler()


def studio(scene, camera_location, target=(0, 0, 0), lens=50, samples=48, resolution=720):
    """Camera, a key/fill light rig, a soft grey world and Cycles settings."""
    cam_data = bpy.data.cameras.new("Camera")
    cam_data.lens = lens
    cam = bpy.data.objects.new("Camera", cam_data)
    scene.collection.objects.link(cam)
    cam.location = camera_location
    look_at(cam, target)
    scene.camera = cam
    for name, loc, energy, size in (("Key", (4, -4, 6), 900, 3), ("Fill", (-5, -2, 3), 300, 4), ("Rim", (0, 6, 4), 500, 2)):
        light_data = bpy.data.lights.new(name, "AREA")
        light_data.energy = energy
        light_data.size = size
        light = bpy.data.objects.new(name, light_data)
        scene.collection.objects.link(light)
        light.location = loc
        look_at(light, target)
    world = bpy.data.worlds.new("World")
    world.use_nodes = True
    bg = world.node_tree.nodes.get("Background")
    bg.inputs["Color"].default_value = (0.05, 0.055, 0.06, 1)
    bg.inputs["Strength"].default_value = 1.0
    scene.world = world
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = samples
    # OpenImageDenoise ships in the bpy module too: clean volumes and glass at demo sample counts
    scene.cycles.use_denoising = True
    try:
        scene.cycles.denoiser = "OPENIMAGEDENOISE"
    except TypeError:  # a build without OIDN: Cycles keeps its default denoiser
        pass
    scene.render.resolution_x = resolution
    scene.render.resolution_y = int(resolution * 9 / 16)
    scene.render.film_transparent = False
    scene.view_settings.view_transform = "Standard"  # colour maps keep their colours


def color_attribute_material(name, attribute, roughness=0.45):
    """Principled material whose base colour is a colour attribute (what the viewport shows)."""
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    nt = mat.node_tree
    bsdf = nt.nodes.get("Principled BSDF")
    attr = nt.nodes.new("ShaderNodeVertexColor")
    attr.layer_name = attribute
    nt.links.new(attr.outputs["Color"], bsdf.inputs["Base Color"])
    bsdf.inputs["Roughness"].default_value = roughness
    return mat


def ground(scene, z=-1.0, size=30):
    bpy.ops.mesh.primitive_plane_add(size=size, location=(0, 0, z))
    plane = bpy.context.object
    plane.name = "Ground"
    mat = bpy.data.materials.new("Ground")
    mat.use_nodes = True
    mat.node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value = (0.18, 0.18, 0.19, 1)
    plane.data.materials.append(mat)
    return plane


def finish(scene, out_dir, stem, frame=None):
    out = Path(out_dir)
    if frame is not None:
        scene.frame_set(frame)
    scene.render.filepath = str(out / f"{stem}.png")
    scene.render.image_settings.file_format = "PNG"
    bpy.ops.render.render(write_still=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(out / f"{stem}.blend"))
    print(f"wrote {out / stem}.blend and .png", flush=True)


def deg(x):
    return math.radians(x)


def material(name, rgb, roughness=0.5, metallic=0.0):
    """A Principled BSDF material of one colour."""
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    bsdf = mat.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = (*rgb, 1)
    bsdf.inputs["Roughness"].default_value = roughness
    bsdf.inputs["Metallic"].default_value = metallic
    return mat


def action_fcurves(obj):
    """The F-curves of an object's action (legacy actions, or the channel bags of slotted ones)."""
    act = obj.animation_data.action
    if hasattr(act, "fcurves") and len(act.fcurves):
        return list(act.fcurves)
    out = []
    for layer in getattr(act, "layers", []):
        for strip in layer.strips:
            for bag in strip.channelbags:
                out.extend(bag.fcurves)
    return out
