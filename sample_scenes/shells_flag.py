"""Sample scene: a flag in the wind (DDG Shell, cubic shells on a flat plate; course notes ch. 5 Fig. 1).

A 1.5 m × 1 m cotton flag (30 × 20 vertices) is pinned along its pole (the
vertex group ``pole``) and blown by a Blender Wind force field with noise;
``object.ddg_shell_bake`` turns the scene's wind, gravity and the pin group
into the isometric bending model's simulation (a flat rest shape: the cubic
term vanishes, the bending force is linear with a prefactored Jacobian).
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

FRAMES = 60
RENDER_FRAME = 52


def main():
    args = _common.start(__doc__)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, FRAMES
    scene.render.fps = 24
    pole_top = 2.6
    verts, quads = _shells.grid_arrays(30, 20, 1.5, 1.0)
    verts = np.c_[verts[:, 0] + 0.75, np.zeros(len(verts)), pole_top - 0.5 + verts[:, 1]]  # XZ plane, left edge at x = 0
    cloth = _shells.checker_material("Flag", (0.75, 0.08, 0.08), (0.95, 0.9, 0.85), scale=6.0)
    flag = _shells.mesh_object("Flag", verts, quads, cloth)
    pole = np.flatnonzero(verts[:, 0] < 1e-9).tolist()
    flag.vertex_groups.new(name="pole").add(pole, 1.0, "REPLACE")
    s = flag.ddg_shell
    s.enabled = True
    s.material = "COTTON"
    s.pin_group = "pole"
    s.air_damping = 0.3
    s.integrator = "LINEARLY_IMPLICIT"  # one factorisation per substep while the sheet swings and folds
    s.substeps = 4
    s.output = "SHAPE_KEYS"
    # wind mostly along the flag, a little across it; noise makes it flutter
    _shells.wind_field((-1.0, -0.6, 2.0), (0.0, math.radians(90), math.radians(25)), strength=6.0, noise=1.5)
    _shells.bake([flag])
    subdivision = flag.modifiers.new("Subdivision", "SUBSURF")  # rendered smooth, after the baked keys
    subdivision.levels, subdivision.render_levels = 1, 2

    bpy.ops.mesh.primitive_cylinder_add(radius=0.025, depth=pole_top + 0.1, location=(-0.02, 0, (pole_top + 0.1) / 2))
    bpy.context.object.data.materials.append(_shells.material("Pole", (0.6, 0.6, 0.62), 0.3, 1.0))
    bpy.ops.object.shade_smooth()
    _common.ground(scene, z=0.0)
    _common.studio(scene, camera_location=(0.9, -4.6, 2.3), target=(0.75, 0, 2.0), lens=40,
                   samples=args.samples, resolution=args.resolution)
    _common.finish(scene, args.out, "shells_flag", frame=RENDER_FRAME)


if __name__ == "__main__":
    main()
