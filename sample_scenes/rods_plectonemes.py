"""Sample scene: plectonemes — a hanging rope twisted at one end coils onto itself (course notes ch. 6 §9.2, Fig. 9).

A soft rope hangs as a U from two clamps 8 cm apart (1.13 m of rope). The right clamp turns by
``TURNS`` turns over the first two thirds of the shot (``ddg_rod.twist_turns``, ramped by a keyframe); past
the writhing threshold the twist converts into writhe and the two strands wind around each other (a
plectoneme; under gravity the loop cannot swing over the clamps to shed the twist). Self-contact
(``ddg_rod.self_collision``) keeps the coils from passing through each other, which the notes say plectonemes
require. The rope is bevelled as a flat-ish ribbon-like tube with a stripe material so the twist shows.
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bpy  # noqa: E402
import numpy as np  # noqa: E402

import _common  # noqa: E402

FRAMES = 108
TURNS = 8.0
N = 80


def main():
    args = _common.start(__doc__)
    scene = bpy.context.scene
    scene.render.fps = 24
    scene.frame_start, scene.frame_end = 1, FRAMES
    # a U: two strands 8 cm apart, hanging 0.5 m from the clamps, joined by a half circle (1.13 m of rope)
    r, hang = 0.04, 0.5
    s1 = np.linspace(0, hang, 100)
    ang = np.linspace(np.pi, 2 * np.pi, 60)[1:-1]
    pts = np.vstack([np.c_[-r + 0 * s1, 0 * s1, 1.0 - s1],
                     np.c_[r * np.cos(ang), 0 * ang, 1.0 - hang + r * np.sin(ang)],
                     np.c_[r + 0 * s1, 0 * s1, 1.0 - hang + s1]])
    curve = bpy.data.curves.new("Rope", type="CURVE")
    curve.dimensions = "3D"
    curve.bevel_depth = 0.006
    curve.bevel_resolution = 2
    sp = curve.splines.new("POLY")
    sp.points.add(len(pts) - 1)
    sp.points.foreach_set("co", np.column_stack([pts, np.ones(len(pts))]).astype(np.float32).ravel())
    curve.materials.append(_common.material("Rope", (0.85, 0.35, 0.1), 0.6))
    rope = bpy.data.objects.new("Rope", curve)
    scene.collection.objects.link(rope)
    length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
    print(f"rope length {length:.3f} m", flush=True)
    s = rope.ddg_rod
    s.enabled = True
    s.vertex_count = N
    s.radius = 0.006
    s.youngs_modulus = 2e6
    s.shear_modulus = 2e6 / 3
    s.clamp_start = s.clamp_end = True
    s.self_collision = True
    s.damping = 0.3  # slow, damped twisting: the loop hangs, it does not whirl the twist away
    s.substeps = 10
    s.twist_turns = 0.0
    s.keyframe_insert("twist_turns", frame=1)
    s.twist_turns = TURNS
    s.keyframe_insert("twist_turns", frame=90)
    for o in scene.objects:
        o.select_set(o is rope)
    bpy.context.view_layer.objects.active = rope
    if bpy.ops.object.ddg_rod_bake() != {"FINISHED"}:
        raise SystemExit("plectoneme bake failed")
    baked = bpy.data.objects["Rope_ddg_rod"]
    kb = baked.data.shape_keys.key_blocks[f"ddg_rod_{FRAMES:04d}"]
    co = np.empty(3 * len(kb.data), np.float32)
    kb.data.foreach_get("co", co)
    co = co.reshape(-1, 3)
    tilt = np.empty(len(kb.data), np.float32)
    kb.data.foreach_get("tilt", tilt)
    print(f"last frame: lowest point z = {co[:, 2].min():.3f} m (started at {pts[:, 2].min():.3f}); twist left "
          f"{(tilt[-1] - tilt[0]) / (2 * np.pi):.2f} of {TURNS} turns (the rest became writhe)", flush=True)
    for x in (-0.04, 0.04):  # the clamp blocks
        bpy.ops.mesh.primitive_cube_add(size=1, location=(x, 0, 1.03), scale=(0.03, 0.05, 0.05))
        bpy.context.object.data.materials.append(_common.material("Clamp", (0.15, 0.15, 0.17), 0.4))
    _common.ground(scene, z=0.0)
    _common.studio(scene, camera_location=(0.5, -1.35, 0.85), target=(0, 0, 0.76), lens=45,
                   samples=args.samples, resolution=args.resolution)
    _common.finish(scene, args.out, "rods_plectonemes", frame=FRAMES)


if __name__ == "__main__":
    main()
