"""Sample scene: a hat dropped on a table (DDG Shell, discrete shells with a curved rest shape; ch. 4 Fig. 4).

The hat is a surface of revolution (crown, band and a wide brim, 48 segments);
its modelled shape is its rest shape — a *shell* — so after the impact the
brim bends and springs back instead of staying flat or crumpling like cloth.
The table top is the shell's ground plane (Collisions › Ground at the table's height).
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

FRAMES = 40
RENDER_FRAME = 17
TABLE_TOP = 0.75


def hat_arrays(segments=48):
    """Vertices and faces of a hat: profile (r, z) revolved about Z, closed on top by a vertex fan."""
    brim = [(0.30 - 0.17 * i / 6, -0.012 * math.cos(math.pi / 2 * i / 6)) for i in range(7)]  # brim droops outward
    band = [(0.13, 0.02 * i) for i in range(1, 7)]  # crown wall
    top = [(0.13 * math.cos(a), 0.12 + 0.035 * math.sin(a)) for a in np.linspace(0.25, 1.3, 5)]  # rounded top
    profile = np.array(brim + band + top)
    phi = 2 * np.pi * np.arange(segments) / segments
    rings = len(profile)
    verts = np.vstack([np.c_[r * np.cos(phi), r * np.sin(phi), np.full(segments, z)] for r, z in profile])
    apex = len(verts)
    verts = np.vstack([verts, [0.0, 0.0, profile[-1, 1] + 0.006]])
    faces = []
    for i in range(rings - 1):
        for j in range(segments):
            a, b = i * segments + j, i * segments + (j + 1) % segments
            faces.append((a, b, b + segments, a + segments))  # outward normals
    last = (rings - 1) * segments
    faces += [(last + j, last + (j + 1) % segments, apex) for j in range(segments)]
    return verts, faces


def main():
    args = _common.start(__doc__)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, FRAMES
    scene.render.fps = 24
    bpy.ops.mesh.primitive_cube_add(size=1.0, location=(0, 0, TABLE_TOP - 0.03))
    table = bpy.context.object
    table.name = "Table"
    table.scale = (1.4, 0.9, 0.06)
    table.data.materials.append(_shells.material("Wood", (0.36, 0.2, 0.1), 0.5))
    for sx in (-1, 1):
        for sy in (-1, 1):
            bpy.ops.mesh.primitive_cube_add(size=1.0, location=(0.62 * sx, 0.38 * sy, (TABLE_TOP - 0.06) / 2))
            leg = bpy.context.object
            leg.scale = (0.05, 0.05, TABLE_TOP - 0.06)
            leg.data.materials.append(table.data.materials[0])
    verts, faces = hat_arrays()
    tilt = math.radians(14)
    rot = np.array([[1, 0, 0], [0, math.cos(tilt), -math.sin(tilt)], [0, math.sin(tilt), math.cos(tilt)]])
    verts = verts @ rot.T + np.array([0.0, 0.0, TABLE_TOP + 0.35])
    felt = _shells.material("Felt", (0.12, 0.12, 0.14), 0.85, sheen=0.6)
    hat = _shells.mesh_object("Hat", verts, faces, felt, uv=False)
    s = hat.ddg_shell
    s.enabled = True
    s.model = "DISCRETE_SHELLS"
    s.material = "RUBBER"  # a soft felt / rubber hat: 1 mm, E = 1 MPa scaled up below
    s.thickness = 0.0025
    s.youngs_modulus = 4.0e6
    s.area_density = 0.5
    s.bending_damping = 0.002
    s.air_damping = 0.2
    s.friction = 0.6
    s.collision_thickness = 0.004
    s.use_collisions = False
    s.use_ground = True
    s.ground_height = TABLE_TOP
    s.jacobian = "EXACT"
    s.output = "SHAPE_KEYS"
    s.substeps = 3
    _shells.bake([hat])
    _common.ground(scene, z=0.0)
    _common.studio(scene, camera_location=(1.35, -1.75, 1.45), target=(0, 0, TABLE_TOP + 0.08), lens=55,
                   samples=args.samples, resolution=args.resolution)
    _common.finish(scene, args.out, "shells_hat", frame=RENDER_FRAME)


if __name__ == "__main__":
    main()
