"""Sample scene: a Wilberforce pendulum — a helical spring with a weight trades bouncing for twisting and back
(course notes ch. 6 §8, §9.4, Fig. 11).

A 5-turn helical spring (radius 3 cm, 4 cm pitch, 0.94 m of wire with bending stiffness α = 0.1 N·m², twist
stiffness β = 0.025 N·m², 0.06 kg/m) hangs from a clamp; its lower end is welded to a brass disc
(``ddg_rod.attached_object``: 0.5 kg, radius 6.1 cm, so its moment of inertia about the axis, 9.4e-4 kg·m², tunes the
torsional frequency to the bouncing one — ``benchmarks/wilberforce.py`` measures the spring's k = 75.09 N/m,
κ = 0.1379 N·m/rad and their coupling statically and tunes the disc the same way). The rod solver integrates the disc
itself (ch. 6 §8) and keys it as object animation. The disc is let go with the spring unloaded: it drops, and its
bouncing slowly turns into twisting (the spring's stretch–twist coupling) and back, with the beat period
2π/(ω₂ − ω₁) ≈ 2.2 s of the two normal modes.

The implicit step uses the Gauss–Newton stiffness of the *current* configuration (``implicit_stiffness`` Auto →
Current State with an attached body): a straight-rod stencil would damp the spring's rotation about its axis so much
that the twisting never shows. No drag, 10 substeps (h = 4.2 ms), 41 vertices, 110 frames (4.6 s). The bake prints
the share of the disc's oscillation energy that is in twisting over each half beat (from the keyed animation).
"""

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bpy  # noqa: E402
import numpy as np  # noqa: E402

import _common  # noqa: E402

FRAMES = 110
TURNS, PER_TURN, RADIUS, PITCH = 5, 8, 0.03, 0.04
TOP = 0.62
BOB_MASS = 0.5
BOB_INERTIA = 9.356e-4  # kg·m², the tuned value of benchmarks/wilberforce.py
BOB_RADIUS = float(np.sqrt(2 * BOB_INERTIA / BOB_MASS))  # a solid disc: I = m r²/2
K_SPRING, KAPPA = 75.09, 0.1379  # N/m, N·m/rad measured statically by benchmarks/wilberforce.py


def spring_points():
    s = np.linspace(0.0, TURNS, TURNS * PER_TURN + 1)
    return np.c_[RADIUS * np.cos(2 * np.pi * s), RADIUS * np.sin(2 * np.pi * s), TOP - PITCH * s]


def energy_shares(t, z, phi, fps):
    """Share of the oscillation energy in twisting, ``E_φ/(E_z + E_φ)``, per half beat window (rest at the mean)."""
    zd, pd = np.gradient(z, t), np.gradient(phi, t)
    m_eff, i_eff = BOB_MASS, BOB_INERTIA
    ez = 0.5 * K_SPRING * (z - z.mean()) ** 2 + 0.5 * m_eff * zd**2
    ep = 0.5 * KAPPA * (phi - phi.mean()) ** 2 + 0.5 * i_eff * pd**2
    w = int(round(0.55 * fps))  # a few oscillation periods (0.6 s): smooths the exchange within one period
    k = np.ones(w) / w
    ez_s, ep_s = np.convolve(ez, k, "valid"), np.convolve(ep, k, "valid")
    return t[w // 2: w // 2 + len(ez_s)], ep_s / (ez_s + ep_s)


def main():
    args = _common.start(__doc__)
    scene = bpy.context.scene
    scene.render.fps = 24
    scene.frame_start, scene.frame_end = 1, FRAMES
    pts = spring_points()
    curve = bpy.data.curves.new("Spring", type="CURVE")
    curve.dimensions = "3D"
    curve.bevel_depth = 0.0025
    curve.bevel_resolution = 3
    sp = curve.splines.new("POLY")
    sp.points.add(len(pts) - 1)
    sp.points.foreach_set("co", np.column_stack([pts, np.ones(len(pts))]).astype(np.float32).ravel())
    curve.materials.append(_common.material("Steel", (0.75, 0.76, 0.8), 0.25, 1.0))
    spring = bpy.data.objects.new("Spring", curve)
    scene.collection.objects.link(spring)
    # the bob: a brass disc on the axis just below the spring's end (its welded end leg)
    bpy.ops.mesh.primitive_cylinder_add(vertices=48, radius=BOB_RADIUS, depth=0.03, location=(0, 0, pts[-1, 2] - 0.02))
    bob = bpy.context.object
    bob.name = "Bob"
    bob.data.materials.append(_common.material("Brass", (0.8, 0.55, 0.2), 0.3, 1.0))
    # a white mark on the disc's rim so the twisting shows
    bpy.ops.mesh.primitive_cube_add(size=1, location=(BOB_RADIUS, 0, pts[-1, 2] - 0.02), scale=(0.012, 0.012, 0.032))
    mark = bpy.context.object
    mark.name = "Bob Mark"
    mark.data.materials.append(_common.material("Mark", (0.9, 0.9, 0.9), 0.5))
    mark.parent = bob
    mark.matrix_parent_inverse = bob.matrix_world.inverted()
    s = spring.ddg_rod
    s.enabled = True
    s.vertex_count = len(pts)
    s.radius = 0.00156
    s.density = 7850.0  # ρA = 0.06 kg/m
    s.stiffness_mode = "DIRECT"
    s.bending_stiffness = 0.1
    s.twist_stiffness = 0.025
    s.naturally_straight = False  # the drawn helix is the stress-free spring
    s.clamp_start, s.clamp_end = True, False
    s.damping = 0.0
    s.substeps = 10
    s.attached_object = bob
    s.attach_end = "END"
    s.body_mass_mode = "MASS"
    s.body_mass = BOB_MASS
    s.body_inertia = "MESH"
    s.body_drag = 0.0
    for o in scene.objects:
        o.select_set(o is spring)
    bpy.context.view_layer.objects.active = spring
    t0 = time.perf_counter()
    if bpy.ops.object.ddg_rod_bake() != {"FINISHED"}:
        raise SystemExit("Wilberforce bake failed")
    print(f"bake {time.perf_counter() - t0:.1f} s", flush=True)
    # the disc's height and turn per frame, from its keyed animation
    zs, phis = [], []
    for f in range(1, FRAMES + 1):
        scene.frame_set(f)
        mw = np.array(bob.matrix_world)
        zs.append(mw[2, 3])
        phis.append(np.arctan2(mw[1, 0], mw[0, 0]))
    t = (np.arange(FRAMES)) / scene.render.fps
    z, phi = np.array(zs), np.unwrap(np.array(phis))
    tw, share = energy_shares(t, z, phi, scene.render.fps)
    i_max = int(np.argmax(share))
    after = tw > tw[i_max] + 0.4
    i_back = int(np.flatnonzero(after)[np.argmin(share[after])]) if after.any() else i_max
    print(f"disc: drops {z[0] - z.min():.3f} m; twisting share of the oscillation energy {share[0]:.2f} at "
          f"t = {tw[0]:.2f} s, {share[i_max]:.2f} at t = {tw[i_max]:.2f} s (turning ±{np.ptp(phi) / 2:.2f} rad), back to "
          f"{share[i_back]:.2f} at t = {tw[i_back]:.2f} s", flush=True)
    render_frame = 1 + int(round(tw[i_max] * scene.render.fps))
    # ceiling block at the clamp
    bpy.ops.mesh.primitive_cube_add(size=1, location=(RADIUS, 0, TOP + 0.02), scale=(0.16, 0.16, 0.03))
    bpy.context.object.data.materials.append(_common.material("Clamp", (0.15, 0.15, 0.17), 0.4))
    _common.ground(scene, z=0.0)
    _common.studio(scene, camera_location=(0.6, -1.25, 0.62), target=(0.0, 0, 0.43), lens=50,
                   samples=args.samples, resolution=args.resolution)
    _common.finish(scene, args.out, "rods_wilberforce", frame=render_frame)


if __name__ == "__main__":
    main()
