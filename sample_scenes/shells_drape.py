"""Sample scene: cloth draped on a sphere (DDG Shell; course notes ch. 5 Fig. 4).

A 1.6 m square of cotton (48 × 48 vertices) falls onto a sphere that carries
a Collision modifier and settles into folds; bending damping (ch. 4 §4, the
Rayleigh force the notes use for draping) lets it come to rest. Baked with the
linearly implicit integrator (backward Euler, one Newton step per substep, contact
as velocity constraints in the solve): the stiff cotton membrane in contact
takes one factorisation per substep. Rendered through a Subdivision Surface
modifier after the baked shape keys.
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # _common, _shells

import bpy  # noqa: E402
import numpy as np  # noqa: E402

import _common  # noqa: E402
import _shells  # noqa: E402

FRAMES = 48


def main():
    args = _common.start(__doc__)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, FRAMES
    scene.render.fps = 24
    bpy.ops.mesh.primitive_uv_sphere_add(radius=0.45, location=(0, 0, 0.45), segments=48, ring_count=24)
    sphere = bpy.context.object
    sphere.name = "Sphere"
    bpy.ops.object.shade_smooth()
    sphere.data.materials.append(_shells.material("Sphere", (0.7, 0.55, 0.25), 0.35))
    sphere.modifiers.new("Collision", "COLLISION")
    verts, quads = _shells.grid_arrays(48, 48, 1.6, 1.6)
    verts[:, 2] = 1.05
    cloth = _shells.checker_material("Cloth", (0.1, 0.3, 0.65), (0.85, 0.87, 0.9), scale=10.0)
    sheet = _shells.mesh_object("Cloth", verts, quads, cloth)
    s = sheet.ddg_shell
    s.enabled = True
    s.material = "COTTON"
    s.use_ground = True
    s.ground_height = 0.0
    s.air_damping = 0.5
    s.bending_damping = 2e-6
    s.friction = 0.5
    s.integrator = "LINEARLY_IMPLICIT"  # one factorisation per substep: the drape in seconds, not minutes
    s.substeps = 4
    s.output = "SHAPE_KEYS"
    _shells.bake([sheet])
    x = _shells.evaluated_positions(sheet) if scene.frame_set(FRAMES) is None else None
    r = np.linalg.norm(x - np.array([0, 0, 0.45]), axis=1)
    print(f"shells_drape: closest approach to the sphere {r.min():.4f} m (radius 0.45)", flush=True)
    # rendered as cloth usually is: subdivided after the baked shape keys (the folds at the free edges
    # are a vertex or two wide at this resolution: cotton's own fold scale, (D/ρg)^(1/3) = 1.5 cm, is
    # below the 3.4 cm edges)
    subdivision = sheet.modifiers.new("Subdivision", "SUBSURF")
    subdivision.levels, subdivision.render_levels = 1, 2
    _common.ground(scene, z=0.0)
    _common.studio(scene, camera_location=(2.4, -2.9, 1.9), target=(0, 0, 0.45), lens=45,
                   samples=args.samples, resolution=args.resolution)
    _common.finish(scene, args.out, "shells_drape", frame=FRAMES)


if __name__ == "__main__":
    main()
