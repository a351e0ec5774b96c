"""Sample scene: a sheet of paper curled and creased by plasticity (DDG Shell; course notes ch. 4 Fig. 6).

An A4 sheet of 80 g/m² paper (33 × 24 vertices) with plasticity on: one short
edge is pinned to an animated *pin target* that lifts it and rolls it over,
curling the sheet, and the sheet is dropped across a thin bar (a Collision
object), which folds it. Hinges bent beyond the yield angle move their rest
angles toward the bent ones (ch. 4 §5), so the curl and the crease stay: the
plastically deformed rest shape is no longer flat (and not stress-free).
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

FRAMES = 48
W, H = 0.297, 0.21


def main():
    args = _common.start(__doc__)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, FRAMES
    scene.render.fps = 24
    bar_z = 0.25
    bpy.ops.mesh.primitive_cylinder_add(radius=0.006, depth=0.5, location=(0.03, 0, bar_z), rotation=(math.pi / 2, 0, 0),
                                        vertices=24)
    bar = bpy.context.object
    bar.name = "Bar"
    bar.data.materials.append(_shells.material("Bar", (0.55, 0.56, 0.58), 0.3, 1.0))
    bpy.ops.object.shade_smooth()
    bar.modifiers.new("Collision", "COLLISION")
    verts, quads = _shells.grid_arrays(33, 24, W, H)
    verts[:, 2] = bar_z + 0.03
    paper = _shells.mesh_object("Paper", verts, quads, _shells.material("Paper", (0.92, 0.91, 0.86), 0.7), smooth=False)
    edge = np.flatnonzero(verts[:, 0] > W / 2 - 1e-6).tolist()  # the right short edge
    paper.vertex_groups.new(name="hold").add(edge, 1.0, "REPLACE")
    # the pin target: lifts the edge and turns it over toward the bar, rolling a curl into the sheet
    hand = bpy.data.objects.new("Hand", None)
    scene.collection.objects.link(hand)
    hand.empty_display_type = "ARROWS"
    pivot = np.array([W / 2, 0.0, bar_z + 0.03])
    hand.location = tuple(pivot)
    hand.keyframe_insert("location", frame=1)
    hand.keyframe_insert("rotation_euler", frame=1)
    hand.location = tuple(pivot + [-0.06, 0.0, 0.07])
    hand.rotation_euler = (0.0, math.radians(-150), 0.0)
    hand.keyframe_insert("location", frame=30)
    hand.keyframe_insert("rotation_euler", frame=30)
    # the sheet's vertices are pinned relative to the hand's motion; parent nothing (the bake samples matrix_world)
    s = paper.ddg_shell
    s.enabled = True
    s.model = "DISCRETE_SHELLS"
    s.material = "PAPER"
    s.pin_group = "hold"
    s.pin_target = hand
    s.use_plasticity = True
    s.plastic_yield_angle = math.radians(6)
    s.plastic_rate = 20.0
    s.bending_damping = 2e-4
    s.air_damping = 1.0
    s.collision_thickness = 0.002
    s.friction = 0.4
    s.output = "SHAPE_KEYS"
    s.integrator = "LINEARLY_IMPLICIT"  # 80 g/m² paper: E t = 4·10⁵ N/m, one factorisation per substep
    s.substeps = 4
    _shells.bake([paper])
    _common.ground(scene, z=0.0)
    _common.studio(scene, camera_location=(0.45, -0.75, 0.55), target=(0.0, 0, bar_z), lens=50,
                   samples=args.samples, resolution=args.resolution)
    _common.finish(scene, args.out, "shells_paper", frame=FRAMES)


if __name__ == "__main__":
    main()
