"""Sample scene: four orthotropic cylinders falling (DDG Shell, cubic shells; course notes ch. 5 Fig. 8).

Four identical open rubber tubes (radius 0.15 m, 0.4 m long, lying along Y)
fall onto the ground. Only the material axis differs, left to right:
isotropic, vertical (world Z), horizontal (world X, around the tube) and
diagonal (45° in XZ). Along the axis the bending stiffness is Y0 = 8 E,
across it Y1 = 0.5 E, with a low shear G01 = 0.2 E (ch. 5 eq. 17); a tube is
soft where its walls bend across the stiff axis, so the four flatten and
bounce differently. The axes come from rotated empties (Orthotropy › Object Axis).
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

FRAMES = 30
RENDER_FRAME = 14
R, L = 0.15, 0.4


def tube(name, x, z, mat, segments=20, rings=6):
    phi = 2 * np.pi * np.arange(segments) / segments
    y = np.linspace(-L / 2, L / 2, rings)
    verts = np.vstack([np.c_[x + R * np.cos(phi), np.full(segments, yy), z + R * np.sin(phi)] for yy in y])
    faces = []
    for i in range(rings - 1):
        for j in range(segments):
            a, b = i * segments + j, i * segments + (j + 1) % segments
            faces.append((a, a + segments, b + segments, b))  # outward normals
    return _shells.mesh_object(name, verts, faces, mat)


def main():
    args = _common.start(__doc__)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, FRAMES
    scene.render.fps = 24
    colours = [(0.8, 0.8, 0.82), (0.85, 0.3, 0.2), (0.2, 0.55, 0.85), (0.3, 0.7, 0.35)]
    axes = [("Isotropic", None), ("Vertical", (0.0, 0.0, 0.0)), ("Horizontal", (0.0, math.pi / 2, 0.0)),
            ("Diagonal", (0.0, math.pi / 4, 0.0))]  # the empty's local Z is the axis
    tubes = []
    for k, ((label, rot), rgb) in enumerate(zip(axes, colours)):
        x = -0.6 + 0.4 * k
        obj = tube(f"Tube {label}", x, 0.45 + 0.02 * k, _shells.material(label, rgb, 0.45))
        s = obj.ddg_shell
        s.enabled = True
        s.model = "CUBIC_SHELLS"
        s.material = "RUBBER"
        s.thickness = 0.004
        s.youngs_modulus = 1.0e8  # hard rubber: the tube holds its round section (ring sag ~ ρgR³/D ≈ 0.2)
        s.area_density = 4.4
        s.use_ground = True
        s.ground_height = 0.0
        s.air_damping = 0.05
        s.friction = 0.5
        s.output = "SHAPE_KEYS"
        s.substeps = 3
        s.jacobian = "EXACT"
        if rot is not None:
            axis = bpy.data.objects.new(f"Axis {label}", None)
            scene.collection.objects.link(axis)
            axis.empty_display_type = "SINGLE_ARROW"
            axis.location = (x, 0.0, 0.8)
            axis.rotation_euler = rot
            s.orthotropy = "OBJECT"
            s.axis_object = axis
            s.axis = "Z"
            s.young_0, s.young_1, s.shear_01 = 8.0, 0.5, 0.2
        _shells.label(label, (x, -0.4, 0.02), size=0.06, rotation=(0, 0, 0))
        tubes.append(obj)
    _shells.bake(tubes)
    scene.frame_set(RENDER_FRAME)
    for o in tubes:
        p = _shells.evaluated_positions(o)
        print(f"shells_cylinders: {o.name} height {p[:, 2].max() - p[:, 2].min():.3f} m at frame {RENDER_FRAME}", flush=True)
    _common.ground(scene, z=0.0)
    _common.studio(scene, camera_location=(0.0, -2.6, 1.0), target=(0.0, 0, 0.2), lens=40,
                   samples=args.samples, resolution=args.resolution)
    _common.finish(scene, args.out, "shells_cylinders", frame=RENDER_FRAME)


if __name__ == "__main__":
    main()
