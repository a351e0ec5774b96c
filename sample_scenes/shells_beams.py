"""Sample scene: flat beams vs V-beams as cantilevers (DDG Shell, discrete shells; course notes ch. 4 Fig. 5).

Three pairs of 50 cm plastic strips (E = 200 MPa, 1100 kg/m³) clamped to a
wall (two vertex columns in the pin group), released under gravity. Left to
right the bending stiffness grows 10× per pair (thickness 2.5, 5.4, 11.6 mm). In each pair the front strip is flat; the back
one is folded into a V along its length — the fold turns bending into
stretching, so the V-beam stays up where the flat one droops, most of all for
the softest pair.
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bpy  # noqa: E402
import numpy as np  # noqa: E402

import _common  # noqa: E402
import _shells  # noqa: E402

FRAMES = 36
LENGTH, WIDTH = 0.5, 0.08
NU, NV = 26, 5


def beam(name, y0, z0, v_depth, thickness, mat):
    verts, quads = _shells.grid_arrays(NU, NV, LENGTH, WIDTH)
    verts[:, 0] += LENGTH / 2
    across = verts[:, 1] / (WIDTH / 2)  # −1 … 1
    verts[:, 2] = v_depth * (1 - np.abs(across))  # V cross-section (apex up), 0 for the flat beam
    verts[:, 1] += y0
    verts[:, 2] += z0
    obj = _shells.mesh_object(name, verts, quads, mat, smooth=False)
    clamp = np.flatnonzero(verts[:, 0] < LENGTH / (NU - 1) * 1.01).tolist()
    obj.vertex_groups.new(name="wall").add(clamp, 1.0, "REPLACE")
    s = obj.ddg_shell
    s.enabled = True
    s.model = "DISCRETE_SHELLS"
    s.material = "CUSTOM"
    s.youngs_modulus = 2.0e8  # a soft plastic (polyethylene), Pa
    s.poisson_ratio = 0.3
    s.thickness = thickness
    s.area_density = 1100.0 * thickness  # kg/m² of a 1100 kg/m³ solid
    s.membrane = "STVK"
    s.pin_group = "wall"
    s.air_damping = 0.5
    s.bending_damping = 0.002
    s.use_collisions = False
    s.output = "SHAPE_KEYS"
    s.substeps = 4
    s.jacobian = "EXACT"
    return obj


def main():
    args = _common.start(__doc__)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, FRAMES
    scene.render.fps = 24
    z0 = 1.2
    flat_mat = _shells.material("Flat beam", (0.85, 0.55, 0.15), 0.5)
    v_mat = _shells.material("V beam", (0.15, 0.45, 0.8), 0.5)
    beams = []
    for k, t in enumerate(0.0025 * 10 ** (np.arange(3) / 3)):
        y = -0.5 + 0.5 * k
        beams.append(beam(f"Flat {k + 1}", y - 0.07, z0, 0.0, float(t), flat_mat))
        beams.append(beam(f"V {k + 1}", y + 0.07, z0, 0.025, float(t), v_mat))
        _shells.label(f"D × {10 ** k}", (0.3, y, z0 + 0.12), size=0.07)
    _shells.bake(beams)
    bpy.ops.mesh.primitive_cube_add(size=1.0, location=(-0.03, 0, z0))
    wall = bpy.context.object
    wall.scale = (0.06, 1.6, 0.8)
    wall.data.materials.append(_shells.material("Wall", (0.5, 0.5, 0.52), 0.8))
    scene.frame_set(FRAMES)
    for o in beams:
        tip = _shells.evaluated_positions(o)[:, 2].min()
        print(f"shells_beams: {o.name} tip height {tip:.3f} m (clamped at {z0})", flush=True)
    _common.ground(scene, z=0.0)
    _common.studio(scene, camera_location=(1.6, -1.7, 1.45), target=(0.25, 0, 1.05), lens=38,
                   samples=args.samples, resolution=args.resolution)
    _common.finish(scene, args.out, "shells_beams", frame=FRAMES)


if __name__ == "__main__":
    main()
