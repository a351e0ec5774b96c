"""Sample scene: paper creased by plasticity (DDG Shell; course notes ch. 4 §5, Fig. 6).

Two A4 sheets of 80 g/m² paper (33 × 24 vertices each, the nonlinear hinge model
of ch. 4) are laid across a thin steel bar and fold over it under their own
weight; from frame 36 to 72 the bar sinks into the floor and sets them down. The left
sheet is plastic: hinges bent beyond the yield angle move their rest angles
toward the bent ones (ch. 4 §5), so it keeps its crease and lands as a tent.
The right sheet is the same paper without plasticity and springs back flat.
Baked with the linearly implicit integrator (paper's membrane, E t = 4·10⁵ N/m,
is stiff: one factorisation per substep).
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

FRAMES = 90
W, H = 0.297, 0.21  # A4, metres
BAR_Z = 0.10
BAR_RADIUS = 0.006


def _sheet(name, y, plastic):
    verts, quads = _shells.grid_arrays(33, 24, W, H)
    verts[:, 1] += y
    verts[:, 2] = BAR_Z + BAR_RADIUS + 0.0025  # laid on the bar (a dropped sheet crumples on impact)
    paper = _shells.mesh_object(name, verts, quads, _shells.material(name, (0.93, 0.92, 0.87), 0.7), smooth=False)
    s = paper.ddg_shell
    s.enabled = True
    s.model = "DISCRETE_SHELLS"
    s.material = "PAPER"
    s.use_plasticity = plastic
    s.plastic_yield_angle = math.radians(4)
    s.plastic_rate = 20.0
    s.bending_damping = 2e-4
    s.air_damping = 1.0
    s.collision_thickness = 0.002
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
    bpy.ops.mesh.primitive_cylinder_add(radius=BAR_RADIUS, depth=0.8, location=(0.0, 0.0, BAR_Z),
                                        rotation=(math.pi / 2, 0, 0), vertices=24)
    bar = bpy.context.object
    bar.name = "Bar"
    bar.data.materials.append(_shells.material("Bar", (0.55, 0.56, 0.58), 0.3, 1.0))
    bpy.ops.object.shade_smooth()
    bar.modifiers.new("Collision", "COLLISION")
    bar.keyframe_insert("location", frame=36)
    bar.location.z = -2 * BAR_RADIUS  # lowered into the floor: it sets the sheets down
    bar.keyframe_insert("location", frame=72)
    plastic = _sheet("Plastic", -0.14, True)
    elastic = _sheet("Elastic", 0.14, False)
    _shells.bake([plastic, elastic])
    scene.frame_set(FRAMES)
    for obj in (plastic, elastic):
        x = _shells.evaluated_positions(obj)
        print(f"shells_paper: {obj.name}: highest point {x[:, 2].max():.4f} m, lowest {x[:, 2].min():.4f} m "
              f"after landing", flush=True)
    _common.ground(scene, z=0.0)
    _common.studio(scene, camera_location=(0.55, -0.62, 0.36), target=(0.0, 0.0, 0.04), lens=50,
                   samples=args.samples, resolution=args.resolution)
    _common.finish(scene, args.out, "shells_paper", frame=FRAMES)


if __name__ == "__main__":
    main()
