"""Sample scene: four orthotropic cylinders falling (DDG Shell, cubic shells; course notes ch. 5 Fig. 8).

Four identical open rubber tubes (radius 0.15 m, 0.4 m long, lying along Y)
fall onto the ground. Only the material's stiff axis differs, left to right:
isotropic, around the tube, along it, and a 45° helix — each the u direction
of the tube's own UV map (Orthotropy › UV Map; u running around, along or
diagonally over the unrolled wall). Along the axis the bending stiffness is
Y0 = 8 E, across it Y1 = 0.5 E, with a low shear G01 = 0.2 E (ch. 5 eq. 17).
Squashing a ring bends its wall around the tube, across the hinges that run
along it: the tube stiff around keeps its round section, the one stiff along
it squashes flatter than the isotropic one, the helix lies between and shears
(measured at their flattest, out of 0.30 m round: isotropic 0.20 m, around
0.28 m, along 0.14 m, helix 0.25 m).
(A constant world axis cannot say this: every direction across the tube
projects onto its wall as "around", so such tubes all behave alike.)
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # _common, _shells

import bpy  # noqa: E402
import numpy as np  # noqa: E402

import _common  # noqa: E402
import _shells  # noqa: E402

FRAMES = 30
RENDER_FRAME = 9  # the landing: the tubes at their flattest
R, L = 0.15, 0.4


def tube(name, x, z, mat, axis, segments=20, rings=6):
    """A closed ring of quads; its UV map ``Tube`` has u along ``axis`` — ``'AROUND'``, ``'ALONG'`` or
    ``'HELIX'`` — on the unrolled wall (arc length s around, y along; metres)."""
    phi = 2 * np.pi * np.arange(segments) / segments
    y = np.linspace(-L / 2, L / 2, rings)
    verts = np.vstack([np.c_[x + R * np.cos(phi), np.full(segments, yy), z + R * np.sin(phi)] for yy in y])
    faces, corners = [], []
    for i in range(rings - 1):
        for j in range(segments):
            a, b = i * segments + j, i * segments + (j + 1) % segments
            faces.append((a, a + segments, b + segments, b))  # outward normals
            corners += [(j, i), (j, i + 1), (j + 1, i + 1), (j + 1, i)]  # (around, along) grid indices: no seam jump
    obj = _shells.mesh_object(name, verts, faces, mat, uv=False)
    k = np.array(corners, float)
    s_around = 2 * np.pi * R * k[:, 0] / segments
    y_along = L * k[:, 1] / (rings - 1)
    u, v = {"AROUND": (s_around, y_along), "ALONG": (y_along, -s_around),
            "HELIX": ((s_around + y_along) / np.sqrt(2), (y_along - s_around) / np.sqrt(2))}[axis]
    layer = obj.data.uv_layers.new(name="Tube")
    layer.uv.foreach_set("vector", np.c_[u, v].astype(np.float32).ravel())
    return obj


def main():
    args = _common.start(__doc__)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, FRAMES
    scene.render.fps = 24
    colours = [(0.8, 0.8, 0.82), (0.85, 0.3, 0.2), (0.2, 0.55, 0.85), (0.3, 0.7, 0.35)]
    axes = [("Isotropic", "AROUND"), ("Around", "AROUND"), ("Along", "ALONG"), ("Helix", "HELIX")]
    tubes = []
    for k, ((label, axis), rgb) in enumerate(zip(axes, colours)):
        x = -0.6 + 0.4 * k
        obj = tube(f"Tube {label}", x, 0.45 + 0.02 * k, _shells.material(label, rgb, 0.45), axis)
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
        if label != "Isotropic":
            s.orthotropy = "UV"
            s.uv_map = "Tube"
            s.young_0, s.young_1, s.shear_01 = 8.0, 0.5, 0.2
        _shells.label(label, (x, -0.4, 0.02), size=0.06, rotation=(0, 0, 0))
        tubes.append(obj)
    _shells.bake(tubes)
    heights = {o.name: [] for o in tubes}
    for frame in range(1, FRAMES + 1):
        scene.frame_set(frame)
        for o in tubes:
            p = _shells.evaluated_positions(o)
            heights[o.name].append(p[:, 2].max() - p[:, 2].min())
    for name, h in heights.items():
        print(f"shells_cylinders: {name} height {min(h):.3f} m at its flattest (frame {int(np.argmin(h)) + 1}), "
              f"{h[RENDER_FRAME - 1]:.3f} m at frame {RENDER_FRAME} (round: {2 * R:.3f} m)", flush=True)
    for o in tubes:  # rendered smooth, after the baked keys
        subdivision = o.modifiers.new("Subdivision", "SUBSURF")
        subdivision.levels, subdivision.render_levels = 1, 2
    scene.frame_set(RENDER_FRAME)
    _common.ground(scene, z=0.0)
    _common.studio(scene, camera_location=(0.0, -2.6, 1.0), target=(0.0, 0, 0.2), lens=40,
                   samples=args.samples, resolution=args.resolution)
    _common.finish(scene, args.out, "shells_cylinders", frame=RENDER_FRAME)


if __name__ == "__main__":
    main()
