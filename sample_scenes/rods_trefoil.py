"""Sample scene: a trefoil (overhand) knot in a rope pulled tight from both ends (course notes ch. 6 §9.2, Fig. 1).

A loose open trefoil is tied in a 1.28 m soft rope (5 mm radius, E = 1 MPa): the standard trefoil
``(sin t + 2 sin 2t, cos t − 2 cos 2t, −sin 3t)`` scaled to 3 cm, cut open at its outermost point and
continued by two straight 25 cm tails leaving along the tip's tangent in the knot's plane, slightly outwards
(so they cross nothing). Both ends are clamped 0.5 m apart at 0.7 m height; the right clamp moves 0.6 m to the
right over the shot (``ddg_rod.pull_distance``, ramped) and the knot is pulled tight under gravity.

Self-contact (``ddg_rod.self_collision``) is what keeps it a knot: the strands are frictionless capsules of
the rod radius, and ``ddg_rod.contact_iterations = 16`` passes of the contact projection per round keep the
pulled strands from slipping through each other while they slide (the default 4 passes suffice for loose
contact; R1 measured the knot untying with them in a faster pull). 100 vertices, 20 substeps, 72 frames (3 s).
The bake prints the smallest distance between non-adjacent rope edges over the shot (in rod radii: 2 is
touching) and the knot's final size.
"""

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bpy  # noqa: E402
import numpy as np  # noqa: E402

import _common  # noqa: E402

FRAMES = 72
N = 100
RADIUS = 0.005
KNOT_SCALE = 0.03
TAIL = 0.25
HEIGHT = 0.7
PULL = 0.6


def material(name, rgb, roughness=0.5, metallic=0.0):
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    bsdf = mat.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = (*rgb, 1)
    bsdf.inputs["Roughness"].default_value = roughness
    bsdf.inputs["Metallic"].default_value = metallic
    return mat


def _rotation(a, b):
    """Rotation matrix (3, 3) taking the unit vector ``a`` to the unit vector ``b`` (not antiparallel)."""
    v, c = np.cross(a, b), float(a @ b)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1 + c)


def open_trefoil(scale=KNOT_SCALE, tail=TAIL, height=HEIGHT, gap=0.2, n_dense=3000):
    """Points ``(k, 3)`` of a loose overhand knot: its tails run from x < 0 (start) to x > 0 (end) at ``z = height``
    and the knot's plane faces −y (the camera)."""
    t = np.linspace(0, 2 * np.pi, n_dense, endpoint=False)

    def trefoil(u):
        return np.c_[np.sin(u) + 2 * np.sin(2 * u), np.cos(u) - 2 * np.cos(2 * u), -np.sin(3 * u)]

    t0 = t[int(np.argmax((trefoil(t)[:, :2] ** 2).sum(1)))]  # outermost point: cut the loop open there
    q = trefoil(np.linspace(t0 + gap, t0 + 2 * np.pi - gap, n_dense)) * scale
    tip = trefoil(np.array([t0 - 1e-4, t0, t0 + 1e-4]))
    tangent = np.array([tip[2, 0] - tip[0, 0], tip[2, 1] - tip[0, 1], 0.0])  # in the shadow's plane
    tangent /= np.linalg.norm(tangent)
    outward = np.array([tip[1, 0], tip[1, 1], 0.0]) / np.linalg.norm(tip[1, :2])
    outward -= (outward @ tangent) * tangent
    # the tails leave along the tip's tangent (a supporting line of the knot's shadow), bent slightly outwards
    d0 = tangent + 0.3 * outward  # the start (just past the tip) leaves ahead, the end behind
    d1 = -tangent + 0.3 * outward
    d0, d1 = d0 / np.linalg.norm(d0), d1 / np.linalg.norm(d1)
    s = np.linspace(0, tail, 100)[1:, None]
    pts = np.vstack([(q[0] + s * d0)[::-1], q, q[-1] + s * d1])
    # turn the end-to-end chord to +x, then the knot's plane normal (z of the trefoil) about x towards −y
    chord = (pts[-1] - pts[0]) / np.linalg.norm(pts[-1] - pts[0])
    rot = _rotation(chord, np.array([1.0, 0.0, 0.0]))
    n = rot @ np.array([0.0, 0.0, 1.0])
    a = np.arctan2(n[2], n[1]) - np.arctan2(0.0, -1.0)
    rx = np.array([[1, 0, 0], [0, np.cos(a), np.sin(a)], [0, -np.sin(a), np.cos(a)]])
    pts = pts @ (rx @ rot).T
    mid = 0.5 * (pts[0] + pts[-1])
    return pts - mid + [0.0, 0.0, height]


def min_nonadjacent_distance(x, exclude=2):
    """Smallest distance (m) between edges of the polyline ``x`` (k, 3) that are ≥ ``exclude`` edges apart."""
    a, b = np.triu_indices(len(x) - 1, exclude)
    p0, p1, q0, q1 = x[a], x[a + 1], x[b], x[b + 1]
    # segment–segment distance by dense sampling of one segment against the other's closest point
    u = np.linspace(0.0, 1.0, 9)[:, None, None]
    P = p0 + u * (p1 - p0)
    dq = q1 - q0
    t = np.clip(np.einsum("skj,kj->sk", P - q0, dq) / np.maximum(np.einsum("kj,kj->k", dq, dq), 1e-30), 0, 1)
    Q = q0 + t[..., None] * dq
    return float(np.linalg.norm(P - Q, axis=-1).min())


def _common_fcurves(obj):
    """The F-curves of an object's action (legacy or slotted actions)."""
    act = obj.animation_data.action
    if hasattr(act, "fcurves") and len(act.fcurves):
        return list(act.fcurves)
    out = []
    for layer in getattr(act, "layers", []):
        for strip in layer.strips:
            for bag in strip.channelbags:
                out.extend(bag.fcurves)
    return out


def main():
    args = _common.start(__doc__)
    scene = bpy.context.scene
    scene.render.fps = 24
    scene.frame_start, scene.frame_end = 1, FRAMES
    pts = open_trefoil()
    curve = bpy.data.curves.new("Rope", type="CURVE")
    curve.dimensions = "3D"
    curve.bevel_depth = RADIUS
    curve.bevel_resolution = 3
    sp = curve.splines.new("POLY")
    sp.points.add(len(pts) - 1)
    sp.points.foreach_set("co", np.column_stack([pts, np.ones(len(pts))]).astype(np.float32).ravel())
    curve.materials.append(material("Rope", (0.9, 0.45, 0.08), 0.6))
    rope = bpy.data.objects.new("Rope", curve)
    scene.collection.objects.link(rope)
    length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
    s = rope.ddg_rod
    s.enabled = True
    s.vertex_count = N
    s.radius = RADIUS
    s.clamp_start = s.clamp_end = True
    s.self_collision = True
    s.contact_iterations = 16
    s.damping = 1.0  # a slow, overdamped pull: the knot tightens instead of whipping
    s.substeps = 20
    s.pull_distance = PULL  # the end clamp moves PULL metres to the right, ramped over the shot
    for o in scene.objects:
        o.select_set(o is rope)
    bpy.context.view_layer.objects.active = rope
    t0 = time.perf_counter()
    if bpy.ops.object.ddg_rod_bake() != {"FINISHED"}:
        raise SystemExit("trefoil bake failed")
    bake_s = time.perf_counter() - t0
    baked = bpy.data.objects["Rope_ddg_rod"]
    keys = baked.data.shape_keys.key_blocks
    closest = np.inf
    for f in range(1, FRAMES + 1):
        kb = keys[f"ddg_rod_{f:04d}"]
        co = np.empty(3 * len(kb.data), np.float32)
        kb.data.foreach_get("co", co)
        co = co.reshape(-1, 3).astype(float)
        closest = min(closest, min_nonadjacent_distance(co))
        last = co
    # the knot: the stretch of rope between the first and last sharply bent vertex (turning > 0.3 rad per vertex)
    e = np.diff(last, axis=0)
    e /= np.linalg.norm(e, axis=1)[:, None]
    turn = np.arccos(np.clip(np.einsum("ij,ij->i", e[1:], e[:-1]), -1, 1))
    bent = np.flatnonzero(turn[3:-3] > 0.3) + 4  # not the clamp's or the weld's own bend
    knot = last[bent[0]:bent[-1] + 1] if len(bent) else last[:0]
    size = np.ptp(knot, axis=0) if len(knot) else np.zeros(3)
    center = knot.mean(axis=0) if len(knot) else last.mean(axis=0)
    print(f"trefoil: rope {length:.3f} m, {N} vertices, bake {bake_s:.1f} s for {FRAMES} frames; closest non-adjacent "
          f"edges {closest / RADIUS:.2f} rod radii over the shot; knot at the end: {len(knot)} sharply bent "
          f"vertices, extent {np.round(size, 3)} m around z = {center[2]:.3f} m", flush=True)
    clamp_mat = material("Clamp", (0.15, 0.15, 0.17), 0.4)
    for end, x in ((0, pts[0, 0] - 0.02), (1, pts[-1, 0] + 0.02)):  # clamp blocks; the right one moves with the pull
        bpy.ops.mesh.primitive_cube_add(size=1, location=(x, 0, HEIGHT), scale=(0.04, 0.04, 0.04))
        block = bpy.context.object
        block.data.materials.append(clamp_mat)
        if end:
            block.keyframe_insert("location", frame=1)
            block.location.x += PULL
            block.keyframe_insert("location", frame=FRAMES)
            for fc in _common_fcurves(block):
                for kp in fc.keyframe_points:
                    kp.interpolation = "LINEAR"
    _common.ground(scene, z=0.0)
    _common.studio(scene, camera_location=(center[0] + 0.08, center[1] - 0.42, center[2] + 0.1), target=tuple(center), lens=50,
                   samples=args.samples, resolution=args.resolution)
    _common.finish(scene, args.out, "rods_trefoil", frame=FRAMES)


if __name__ == "__main__":
    main()
