"""Sample scene: a trefoil knot tied in a rope and twisted until it jumps (course notes ch. 6 §9.2, Fig. 1).

The course's experiment: a loose trefoil (overhand) knot on a naturally straight, isotropic rod with both ends
clamped — a large, almost circular loop joined to two tails by a braid region — is twisted at its ends; the
knot's shape first changes smoothly and then jumps at a critical twist, for both directions of twist.

Two identical ropes (1.12 m, 5 mm radius, E = 1 MPa, G = E/3, 80 vertices) each carry the loose knot of
``_trefoil.open_trefoil`` (the standard trefoil scaled to 3 cm, cut open, 15 cm tails along ±x), both ends
clamped with their material frames, gravity off (so the knot's own elasticity and contact set its shape) and
self-contact on (``ddg_rod.self_collision``, ``contact_iterations = 16``, 20 substeps). For the first 1.5 s the
knot relaxes untwisted while the end clamp moves ``PULL`` = 8 cm outwards (``pull_distance`` keyframed: the
loop shrinks and the tails straighten); then the clamps turn in opposite directions (``twist_turns_start`` and
``twist_turns`` keyframed linearly, ∓``TURNS``/2 each, 0.066 relative turn per frame) until they are
``TURNS`` = 5.7 turns apart — the left rope twisted positively, the right one negatively.

The bake prints, per rope, the writhe of the rope (closed far away, ``_trefoil.knot_writhe``) frame by frame
around the jump, the largest frame-to-frame writhe change after the relaxation and how many times the median
change it is, the twist at which it happens, and the smallest distance between strands over the shot (in rod
radii: 2 = touching; a strand slipping through the other would also step the writhe by ±2). The picture is
the frame just after the later of the two jumps.

Measured (bake 34 s for 123 frames, 2-core machine at load ≈ 2): both knots relax to writhe −3.01; the positive
one jumps between +4.90 and +4.97 turns (+0.45 in one frame, 211× the median change; +2.26 over frames
104–113), the negative one between −4.18 and −4.24 turns (−0.28, 74×; −1.83 over frames 90–105); closest
strands 1.92 radii over the shot.
"""

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bpy  # noqa: E402
import numpy as np  # noqa: E402

import _common  # noqa: E402
# the knot geometry and shape measures (numpy only); RADIUS, open_trefoil and min_nonadjacent_distance are also
# this module's public names (tests load them from here)
from _trefoil import RADIUS, find_jump, knot_writhe, min_nonadjacent_distance, open_trefoil  # noqa: E402, F401

FPS = 24
N = 80
TAIL = 0.15
PULL = 0.08  # the end clamp moves this far along +x while the knot relaxes (m): the loop shrinks, tails show
PULL_FRAMES = 24
RELAX = 36  # frames of untwisted relaxation (the pull included) before the clamps turn
TURNS = 5.7  # relative turns of the two clamps at the end of the ramp
RAMP = 86  # frames of the twist ramp (0.066 turn per frame)
FRAMES = RELAX + RAMP + 1
GAP = 0.12  # between the two ropes' inner clamps once pulled (m)


def twist_at(frame):
    """Relative clamp turns (end minus start) at ``frame`` (linear ramp after the relaxation)."""
    return TURNS * float(np.clip((frame - 1 - RELAX) / RAMP, 0.0, 1.0))


def make_rope(scene, name, pts, sign, rgb):
    curve = bpy.data.curves.new(name, type="CURVE")
    curve.dimensions = "3D"
    curve.bevel_depth = RADIUS
    curve.bevel_resolution = 3
    sp = curve.splines.new("POLY")
    sp.points.add(len(pts) - 1)
    sp.points.foreach_set("co", np.column_stack([pts, np.ones(len(pts))]).astype(np.float32).ravel())
    curve.materials.append(_common.material(name, rgb, 0.6))
    rope = bpy.data.objects.new(name, curve)
    scene.collection.objects.link(rope)
    s = rope.ddg_rod
    s.enabled = True
    s.vertex_count = N
    s.radius = RADIUS
    s.clamp_start = s.clamp_end = True
    s.use_gravity = False
    s.self_collision = True
    s.contact_iterations = 16  # the twisted braid presses the strands hard: 8 passes let them overlap to 1.4 r
    s.damping = 0.15  # about critical for the knot's loop: it relaxes in a second and jumps freely
    s.substeps = 20  # with 10 (and 8 passes) strands slip through each other past ~6 turns
    # the two clamps turn in opposite directions, half the relative twist each, after RELAX still frames
    for prop, half in (("twist_turns_start", -0.5 * sign * TURNS), ("twist_turns", 0.5 * sign * TURNS)):
        setattr(s, prop, 0.0)
        s.keyframe_insert(prop, frame=1 + RELAX)
        setattr(s, prop, half)
        s.keyframe_insert(prop, frame=1 + RELAX + RAMP)
    s.pull_distance = 0.0
    s.keyframe_insert("pull_distance", frame=1)
    s.pull_distance = PULL
    s.keyframe_insert("pull_distance", frame=1 + PULL_FRAMES)
    for fc in _common.action_fcurves(rope):
        for kp in fc.keyframe_points:
            kp.interpolation = "LINEAR"
    return rope


def key_points(obj, frame):
    kb = obj.data.shape_keys.key_blocks[f"ddg_rod_{frame:04d}"]
    co = np.empty(3 * len(kb.data), np.float32)
    kb.data.foreach_get("co", co)
    return co.reshape(-1, 3).astype(float)


def main():
    args = _common.start(__doc__)
    scene = bpy.context.scene
    scene.render.fps = FPS
    scene.frame_start, scene.frame_end = 1, FRAMES
    pts = open_trefoil(tail=TAIL)
    length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
    # side by side: the left rope's pulled span ends GAP/2 left of x = 0, the right one's starts GAP/2 right of it
    offsets = (-0.5 * GAP - PULL - pts[-1, 0], 0.5 * GAP - pts[0, 0])
    ropes = [make_rope(scene, "RopePositive", pts + [offsets[0], 0, 0], +1, (0.9, 0.45, 0.08)),
             make_rope(scene, "RopeNegative", pts + [offsets[1], 0, 0], -1, (0.12, 0.45, 0.85))]
    for o in scene.objects:
        o.select_set(o in ropes)
    bpy.context.view_layer.objects.active = ropes[0]
    t0 = time.perf_counter()
    if bpy.ops.object.ddg_rod_bake() != {"FINISHED"}:
        raise SystemExit("trefoil bake failed")
    bake_s = time.perf_counter() - t0
    print(f"trefoil: two ropes of {length:.3f} m, {N} vertices, {FRAMES} frames: bake {bake_s:.1f} s", flush=True)
    after = []
    for rope, sign in zip(ropes, (+1, -1)):
        baked = bpy.data.objects[rope.name + "_ddg_rod"]
        shapes = [key_points(baked, f) for f in range(1, FRAMES + 1)]
        wr = np.array([knot_writhe(x) for x in shapes])
        closest = np.array([min_nonadjacent_distance(x, exclude=3) for x in shapes]) / RADIUS
        i, change, ratio = find_jump(wr, start=RELAX)
        typical = np.median(np.abs(np.diff(wr[RELAX:])))
        # the jump: the run of frames around the largest change whose changes exceed both 3× the typical one and a
        # tenth of the largest, ending early where the writhe turns back (the snap overshoots and rings)
        dw = np.diff(wr)
        d, small = np.abs(dw), max(3 * typical, 0.1 * change)
        first = next((k for k in range(i, RELAX, -1) if d[k - 1] < small), RELAX)  # frame index where it starts
        last = next((k for k in range(i + 1, len(d)) if d[k] < small or dw[k] * dw[i] < 0), len(d))  # it is over
        after.append(last + 1)
        print(f"{rope.name} ({sign:+d}): writhe {wr[0]:+.2f} at the start, {wr[RELAX]:+.2f} after relaxing, "
              f"{wr[-1]:+.2f} at {twist_at(FRAMES) * sign:+.2f} turns", flush=True)
        for f in range(max(first - 3, 0), min(last + 3, FRAMES)):
            print(f"  frame {f + 1:3d}  twist {twist_at(f + 1) * sign:+.3f} turns  writhe {wr[f]:+.3f}  "
                  f"closest strands {closest[f]:.2f} r", flush=True)
        print(f"  JUMP at twist {twist_at(i + 1) * sign:+.3f} → {twist_at(i + 2) * sign:+.3f} turns (frames {i + 1}–{i + 2}): "
              f"writhe changes by {wr[i + 1] - wr[i]:+.3f} in one frame, {ratio:.0f}× the median change "
              f"{typical:.4f}; the fast stretch (frames {first + 1}–{last + 1}, twist {twist_at(first + 1) * sign:+.2f} → "
              f"{twist_at(last + 1) * sign:+.2f}) moves it {wr[last] - wr[first]:+.2f}. Closest strands over the shot "
              f"{closest.min():.2f} r, at the end {closest[-1]:.2f} r (2 = touching)", flush=True)
    frame = min(max(after), FRAMES)
    clamp_mat = _common.material("Clamp", (0.15, 0.15, 0.17), 0.4)
    for off in offsets:  # clamp blocks; the right one of each rope moves with the pull
        for end, x in ((0, pts[0, 0] - 0.015), (1, pts[-1, 0] + 0.015)):
            bpy.ops.mesh.primitive_cube_add(size=1, location=(x + off, 0, pts[0, 2]), scale=(0.03, 0.04, 0.04))
            block = bpy.context.object
            block.data.materials.append(clamp_mat)
            if end:
                block.keyframe_insert("location", frame=1)
                block.location.x += PULL
                block.keyframe_insert("location", frame=1 + PULL_FRAMES)
                for fc in _common.action_fcurves(block):
                    for kp in fc.keyframe_points:
                        kp.interpolation = "LINEAR"
    z = pts[0, 2] - 0.05
    _common.ground(scene, z=0.0)
    _common.studio(scene, camera_location=(0.0, -1.45, z + 0.3), target=(0.0, 0.0, z), lens=50,
                   samples=args.samples, resolution=args.resolution)
    print(f"rendering frame {frame} (just after the later jump)", flush=True)
    _common.finish(scene, args.out, "rods_trefoil", frame=frame)


if __name__ == "__main__":
    main()
