"""Sample scene: tendril perversion — a curled ribbon held straight, then let go, coils into two helices of
opposite handedness (course notes ch. 6 §9, Fig. 2; Goriely & Tabor 1998).

A 0.7 m ribbon (12 mm wide, 6 mm thick — ``cross_section = 'RIBBON'``, aspect 0.5, E = 2 MPa) is naturally
curled: its rest shape (``rest_shape = 'OBJECT'``, the hidden curve ``RibbonRest``) is a flat coil of radius
2 cm, curving across the ribbon's thin side. It starts pulled straight between two clamps (the clamps fix
position *and* material frame, so the ribbon cannot shed twist at its ends: its link stays zero). The right
clamp then moves 0.42 m towards the left one over 3 s (``ddg_rod.pull_distance`` keyframed) and the tension
is released: each half coils up, and since a single-handed coil would need several turns of twist to keep the
link zero, the halves coil with opposite handedness and meet at a *perversion* near the middle. A 4 mm helical
wobble of opposite hand on each half (the drawn starting curve) picks which half gets which hand; gravity is
off (the ribbon is held by its ends only).

The bake prints the mean discrete torsion of each half (its sign is the handedness: + right-handed,
− left-handed) and where it changes sign. 100 vertices, 10 substeps, 120 frames (5 s).
"""

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bpy  # noqa: E402
import numpy as np  # noqa: E402

import _common  # noqa: E402

FRAMES = 120
N = 100
LENGTH = 0.7
COIL_RADIUS = 0.02
HALF_WIDTH = 0.006
ASPECT = 0.5
WOBBLE = 0.004
PULL = 0.6 * LENGTH
HEIGHT = 0.25


def ribbon_shapes(n=N, length=LENGTH, coil_radius=COIL_RADIUS, wobble=WOBBLE):
    """``(rest (n, 3), start (n, 3))``: the flat rest coil (xy plane, starting along +x; a 1e-4 rise per metre keeps
    its overlapping turns from sharing points) and the straight start with the rest coil's edge lengths, wobbled by a
    helix of opposite hand on each half, from the origin along +x."""
    s = np.linspace(0.0, length, n)
    a = s / coil_radius
    rest = np.c_[coil_radius * np.sin(a), coil_radius * (1 - np.cos(a)), 1e-4 * s]
    el = np.linalg.norm(np.diff(rest, axis=0), axis=1)
    ss = np.r_[0.0, np.cumsum(el)]
    amp = wobble * np.sin(np.pi * ss / ss[-1])
    hand = np.where(ss < ss[-1] / 2, 1.0, -1.0)
    ph = ss / coil_radius
    wobbly = np.c_[ss, amp * np.cos(ph), hand * amp * np.sin(ph)]
    d = np.diff(wobbly, axis=0)
    d /= np.linalg.norm(d, axis=1)[:, None]
    start = np.vstack([[0.0, 0.0, 0.0], np.cumsum(el[:, None] * d, axis=0)])  # exactly the rest edge lengths
    return rest, start


def half_torsions(x):
    """``(mean torsion of the first half, of the second half, sign-change position / length)`` of a polyline
    ``(n, 3)``: the discrete torsion at edge i is the signed angle between the curvature binormals of its two joints
    (about the edge) over the edge length, 1/m; its sign is the local handedness."""
    e = np.diff(x, axis=0)
    el = np.linalg.norm(e, axis=1)
    t = e / el[:, None]
    kb = np.cross(t[:-1], t[1:])
    tau = np.arctan2(np.einsum("ij,ij->i", np.cross(kb[:-1], kb[1:]), t[1:-1]), np.einsum("ij,ij->i", kb[:-1], kb[1:]))
    tau = tau / el[1:-1]
    h = len(tau) // 2
    smooth = np.convolve(tau, np.ones(8) / 8, "same")
    change = np.flatnonzero(np.sign(smooth[:-1]) != np.sign(smooth[1:]))
    mid = (change[np.argmin(np.abs(change - h))] + 1.5) / (len(tau) + 2) if len(change) else float("nan")
    return float(tau[:h].mean()), float(tau[h:].mean()), float(mid)


def poly_curve(name, pts, *, extrude=0.0, bevel=0.0, mat=None):
    curve = bpy.data.curves.new(name, type="CURVE")
    curve.dimensions = "3D"
    curve.twist_mode = "MINIMUM"
    curve.extrude = extrude
    curve.bevel_depth = bevel
    sp = curve.splines.new("POLY")
    sp.points.add(len(pts) - 1)
    sp.points.foreach_set("co", np.column_stack([pts, np.ones(len(pts))]).astype(np.float32).ravel())
    if mat is not None:
        curve.materials.append(mat)
    obj = bpy.data.objects.new(name, curve)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def main():
    args = _common.start(__doc__)
    scene = bpy.context.scene
    scene.render.fps = 24
    scene.frame_start, scene.frame_end = 1, FRAMES
    rest, start = ribbon_shapes()
    start = start + [-LENGTH / 2, 0.0, HEIGHT]
    rest_obj = poly_curve("RibbonRest", rest)
    rest_obj.hide_render = True
    rest_obj.hide_viewport = True
    ribbon = poly_curve("Ribbon", start, extrude=HALF_WIDTH, bevel=0.0015,
                        mat=_common.material("Ribbon", (0.85, 0.2, 0.35), 0.4))
    s = ribbon.ddg_rod
    s.enabled = True
    s.vertex_count = N
    s.cross_section = "RIBBON"
    s.radius = HALF_WIDTH
    s.aspect = ASPECT
    s.youngs_modulus = 2e6
    s.shear_modulus = 2e6 / 3
    s.density = 1000.0
    s.rest_shape = "OBJECT"
    s.rest_object = rest_obj
    s.clamp_start = s.clamp_end = True
    s.use_gravity = False
    s.damping = 0.3
    s.substeps = 10
    s.pull_distance = 0.0
    s.keyframe_insert("pull_distance", frame=1)
    s.pull_distance = -PULL  # towards the start clamp
    s.keyframe_insert("pull_distance", frame=73)
    for o in scene.objects:
        o.select_set(o is ribbon)
    bpy.context.view_layer.objects.active = ribbon
    t0 = time.perf_counter()
    if bpy.ops.object.ddg_rod_bake() != {"FINISHED"}:
        raise SystemExit("perversion bake failed")
    print(f"bake {time.perf_counter() - t0:.1f} s", flush=True)
    kb = ribbon.data.shape_keys.key_blocks[f"ddg_rod_{FRAMES:04d}"]
    co = np.empty(3 * len(kb.data), np.float32)
    kb.data.foreach_get("co", co)
    co = co.reshape(-1, 3).astype(float) @ np.array(ribbon.matrix_world)[:3, :3].T + np.array(ribbon.matrix_world)[:3, 3]
    t1, t2, mid = half_torsions(co)
    print(f"last frame: mean torsion {t1:+.1f} 1/m on the left half, {t2:+.1f} 1/m on the right half "
          f"(opposite hands: {np.sign(t1) != np.sign(t2)}); perversion at {mid:.2f} of the length; "
          f"clamps {co[-1, 0] - co[0, 0]:.3f} m apart", flush=True)
    clamp_mat = _common.material("Clamp", (0.15, 0.15, 0.17), 0.4)
    for x, moving in ((start[0, 0] - 0.015, False), (start[-1, 0] + 0.015, True)):
        bpy.ops.mesh.primitive_cube_add(size=1, location=(x, 0, HEIGHT), scale=(0.03, 0.04, 0.04))
        cube = bpy.context.object
        cube.data.materials.append(clamp_mat)
        if moving:
            cube.keyframe_insert("location", frame=1)
            cube.location.x -= PULL
            cube.keyframe_insert("location", frame=73)
    _common.ground(scene, z=0.0)
    _common.studio(scene, camera_location=(-0.12, -0.55, 0.45), target=(-0.21, 0, HEIGHT), lens=50,
                   samples=args.samples, resolution=args.resolution)
    _common.finish(scene, args.out, "rods_perversion", frame=FRAMES)


if __name__ == "__main__":
    main()
