"""Sample scene: paper creased by plasticity (DDG Shell; course notes ch. 4 §5, Fig. 6).

Two A4 sheets of 80 g/m² paper (33 × 24 vertices each, the nonlinear hinge model of ch. 4) lie on
the floor. A hand (an Empty, the pin target of each sheet's two left columns of vertices) lifts the
left edge and folds it over to the right round a 0.8 cm radius (170°, frames 10 to 45), holds it, lays
it back flat where it started (frames 55 to 80), then turns the held edge up and lifts it by 0.2 m
(frames 88 to 115), so each sheet hangs from it. The left sheet is plastic (yield angle 20°): hinges
bent beyond the yield angle move their rest angles toward the bent ones (ch. 4 §5), so it keeps a
crease across its middle and hangs bent there (measured: 7.3 cm out of its plane at frame 150); the
right sheet is the same paper without plasticity and hangs nearly flat, within 0.3 cm. (How far it
bends back is sensitive to the step: 5.6 cm and 2.0 cm before all friction on the floor went into the
solve, 5.8 cm and 0.45 cm before kinetic friction went through the step's system, 6.4 cm and 0.05 cm
before the strain limit (Strain Limit 0.1, the paper preset's), 6.6 cm at a linear tolerance of 1e-4
instead of the default 1e-3, 3.5 cm with the direct solve used before, whose elastic sheet swayed 2.5 cm.) No contact makes the fold —
paper folded by friction over a bar wrinkled (docs/shells_paper_attempts.md).
Baked with the linearly implicit integrator (paper's membrane, E t = 4·10⁵ N/m, is stiff:
one factorisation per substep).
"""

import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # _common, _shells

import bpy  # noqa: E402
import numpy as np  # noqa: E402

import _common  # noqa: E402
import _shells  # noqa: E402

FRAMES = 150
# the hand's keys: (frame, turn about the fold axis in degrees, lift in m) — fold over, hold, lay back flat,
# then turn the held edge upward and lift it, so each sheet hangs from it
KEYS = ((10, 0.0, 0.0), (45, 170.0, 0.0), (55, 170.0, 0.0), (80, 0.0, 0.0), (88, 0.0, 0.0), (115, 90.0, 0.2))
W, H = 0.297, 0.21  # A4, metres
FOLD_RADIUS = 0.008
CLEARANCE = 0.002  # the sheet's collision thickness: it rests this far above the floor


def _sheet(name, y, plastic):
    verts, quads = _shells.grid_arrays(33, 24, W, H)
    verts[:, 1] += y
    verts[:, 2] = CLEARANCE
    paper = _shells.mesh_object(name, verts, quads, _shells.material(name, (0.93, 0.92, 0.87), 0.7), smooth=False)
    held = np.flatnonzero(verts[:, 0] < -W / 2 + 1.5 * W / 32)  # the two left columns
    paper.vertex_groups.new(name="hand").add([int(i) for i in held], 1.0, "REPLACE")
    hand = bpy.data.objects.new(f"Hand {name}", None)
    bpy.context.scene.collection.objects.link(hand)
    hand.location = (0.0, y, CLEARANCE + FOLD_RADIUS)  # the fold axis, along y through the sheet's middle
    z0 = hand.location.z
    for frame, angle, lift in KEYS:
        hand.rotation_euler = (0.0, math.radians(angle), 0.0)
        hand.location.z = z0 + lift
        hand.keyframe_insert("rotation_euler", frame=frame)
        hand.keyframe_insert("location", frame=frame)
    s = paper.ddg_shell
    s.enabled = True
    s.model = "DISCRETE_SHELLS"
    s.material = "PAPER"
    s.pin_group = "hand"
    s.pin_target = hand
    s.use_plasticity = plastic
    s.plastic_yield_angle = math.radians(20)
    s.plastic_rate = 20.0
    s.bending_damping = 2e-4
    s.air_damping = 1.0
    s.collision_thickness = CLEARANCE
    s.friction = 0.4
    s.use_ground = True
    s.ground_height = 0.0
    s.integrator = "LINEARLY_IMPLICIT"
    s.substeps = 4
    s.output = "SHAPE_KEYS"
    return paper


def main():
    args = _common.start(__doc__)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, FRAMES
    scene.render.fps = 24
    plastic = _sheet("Plastic", -0.14, True)
    elastic = _sheet("Elastic", 0.14, False)
    _shells.bake([plastic, elastic])
    for frame in (45, 88, FRAMES):
        scene.frame_set(frame)
        for obj in (plastic, elastic):
            x = _shells.evaluated_positions(obj)
            print(f"shells_paper: frame {frame}: {obj.name}: highest point {x[:, 2].max():.4f} m, "
                  f"lowest {x[:, 2].min():.4f} m, x from {x[:, 0].min():.4f} to {x[:, 0].max():.4f} m", flush=True)
    _common.ground(scene, z=0.0)
    _common.studio(scene, camera_location=(0.78, -0.86, 0.42), target=(0.0, 0.0, 0.19), lens=45,
                   samples=args.samples, resolution=args.resolution)
    _common.finish(scene, args.out, "shells_paper", frame=FRAMES)


if __name__ == "__main__":
    main()
