"""Sample scene: a trefoil (overhand) knot in a rope pulled tight from both ends (course notes ch. 6 §9.2).

The course's own experiment — the loose knot twisted until it jumps (Fig. 1) — is ``rods_trefoil.py``; this
scene pulls the same knot tight instead.

A loose open trefoil is tied in a 1.28 m soft rope (5 mm radius, E = 1 MPa): the standard trefoil
``(sin t + 2 sin 2t, cos t − 2 cos 2t, −sin 3t)`` scaled to 3 cm, cut open at its outermost point and
continued by two straight 25 cm tails leaving along the tip's tangent in the knot's plane, slightly outwards
(so they cross nothing). Both ends are clamped 0.5 m apart at 0.7 m height; the right clamp moves 0.6 m to the
right over the shot (``ddg_rod.pull_distance``, ramped) and the knot is pulled tight under gravity.

Self-contact (``ddg_rod.self_collision``) is what keeps it a knot: the strands are frictionless capsules of
the rod radius, and ``ddg_rod.contact_iterations = 16`` passes of the contact projection per round keep the
pulled strands from slipping through each other while they slide (the default 4 passes suffice for loose
contact; R1 measured the knot untying with them in a faster pull). 100 vertices, 20 substeps, 72 frames (3 s).
The bake prints the smallest distance between non-adjacent rope edges over the shot (in rod radii: 2 is
touching) and the knot's final size.
"""

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bpy  # noqa: E402
import numpy as np  # noqa: E402

import _common  # noqa: E402

from _trefoil import HEIGHT, RADIUS, min_nonadjacent_distance, open_trefoil  # noqa: E402

FRAMES = 72
N = 100
PULL = 0.6


def main():
    args = _common.start(__doc__)
    scene = bpy.context.scene
    scene.render.fps = 24
    scene.frame_start, scene.frame_end = 1, FRAMES
    pts = open_trefoil()
    curve = bpy.data.curves.new("Rope", type="CURVE")
    curve.dimensions = "3D"
    curve.bevel_depth = RADIUS
    curve.bevel_resolution = 3
    sp = curve.splines.new("POLY")
    sp.points.add(len(pts) - 1)
    sp.points.foreach_set("co", np.column_stack([pts, np.ones(len(pts))]).astype(np.float32).ravel())
    curve.materials.append(_common.material("Rope", (0.9, 0.45, 0.08), 0.6))
    rope = bpy.data.objects.new("Rope", curve)
    scene.collection.objects.link(rope)
    length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
    s = rope.ddg_rod
    s.enabled = True
    s.vertex_count = N
    s.radius = RADIUS
    s.clamp_start = s.clamp_end = True
    s.self_collision = True
    s.contact_iterations = 16
    s.damping = 1.0  # a slow, overdamped pull: the knot tightens instead of whipping
    s.substeps = 20
    s.pull_distance = PULL  # the end clamp moves PULL metres to the right, ramped over the shot
    for o in scene.objects:
        o.select_set(o is rope)
    bpy.context.view_layer.objects.active = rope
    t0 = time.perf_counter()
    if bpy.ops.object.ddg_rod_bake() != {"FINISHED"}:
        raise SystemExit("trefoil bake failed")
    bake_s = time.perf_counter() - t0
    baked = bpy.data.objects["Rope_ddg_rod"]
    keys = baked.data.shape_keys.key_blocks
    closest = np.inf
    for f in range(1, FRAMES + 1):
        kb = keys[f"ddg_rod_{f:04d}"]
        co = np.empty(3 * len(kb.data), np.float32)
        kb.data.foreach_get("co", co)
        co = co.reshape(-1, 3).astype(float)
        closest = min(closest, min_nonadjacent_distance(co))
        last = co
    # the knot: the stretch of rope between the first and last sharply bent vertex (turning > 0.3 rad per vertex)
    e = np.diff(last, axis=0)
    e /= np.linalg.norm(e, axis=1)[:, None]
    turn = np.arccos(np.clip(np.einsum("ij,ij->i", e[1:], e[:-1]), -1, 1))
    bent = np.flatnonzero(turn[3:-3] > 0.3) + 4  # not the clamp's or the weld's own bend
    knot = last[bent[0]:bent[-1] + 1] if len(bent) else last[:0]
    size = np.ptp(knot, axis=0) if len(knot) else np.zeros(3)
    center = knot.mean(axis=0) if len(knot) else last.mean(axis=0)
    print(f"trefoil: rope {length:.3f} m, {N} vertices, bake {bake_s:.1f} s for {FRAMES} frames; closest non-adjacent "
          f"edges {closest / RADIUS:.2f} rod radii over the shot; knot at the end: {len(knot)} sharply bent "
          f"vertices, extent {np.round(size, 3)} m around z = {center[2]:.3f} m", flush=True)
    clamp_mat = _common.material("Clamp", (0.15, 0.15, 0.17), 0.4)
    for end, x in ((0, pts[0, 0] - 0.02), (1, pts[-1, 0] + 0.02)):  # clamp blocks; the right one moves with the pull
        bpy.ops.mesh.primitive_cube_add(size=1, location=(x, 0, HEIGHT), scale=(0.04, 0.04, 0.04))
        block = bpy.context.object
        block.data.materials.append(clamp_mat)
        if end:
            block.keyframe_insert("location", frame=1)
            block.location.x += PULL
            block.keyframe_insert("location", frame=FRAMES)
            for fc in _common.action_fcurves(block):
                for kp in fc.keyframe_points:
                    kp.interpolation = "LINEAR"
    _common.ground(scene, z=0.0)
    _common.studio(scene, camera_location=(center[0] + 0.08, center[1] - 0.42, center[2] + 0.1), target=tuple(center), lens=50,
                   samples=args.samples, resolution=args.resolution)
    _common.finish(scene, args.out, "rods_trefoil_pull", frame=FRAMES)


if __name__ == "__main__":
    main()
