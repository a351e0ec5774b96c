"""Sample scene: two co-rotating vortices merging (DDG Smoke surface flow on a flat disc, ch. 9 Fig. 9).

A flat hexagonal plate of equilateral triangles (every triangle well-centred,
so all circumcentric Hodge stars are positive; free-slip walls) carries two
Gaussian vortices of the same sign. They orbit each other, wind up into
spiral arms and merge into one — the 2D test case of the course's Fig. 9,
whose point is that the integrated vorticity is kept while a velocity-
advecting semi-Lagrangian scheme smears it. The dye (red on one vortex, blue
on the other, a pale background) is baked onto ``Plate_ddg_smoke``.
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bpy  # noqa: E402
import numpy as np  # noqa: E402

import _common  # noqa: E402
import _smoke  # noqa: E402

FRAMES = 36
RENDER_FRAME = 36  # mid-merge: the spiral arms wind round each other
RINGS = 26  # hexagon "radius" in triangle rows
SIZE = 0.75  # circumradius of the plate, m


def hex_plate(rings, size):
    """Vertices ``(n, 3)`` (z = 0) and triangles of a regular hexagon tiled by equilateral triangles."""
    h = size / rings
    pts, index = [], {}
    for a in range(-rings, rings + 1):
        for b in range(-rings, rings + 1):
            if abs(a + b) <= rings:
                index[a, b] = len(pts)
                pts.append((h * (a + 0.5 * b), h * (np.sqrt(3) / 2) * b, 0.0))
    tris = []
    for (a, b), i in index.items():
        for da, db, ea, eb in ((1, 0, 0, 1), (1, -1, 1, 0)):  # the up and the down triangle at (a, b)
            j, k = index.get((a + da, b + db)), index.get((a + ea, b + eb))
            if j is not None and k is not None:
                tris.append((i, j, k))  # both counter-clockwise seen from +z
    return np.array(pts), np.array(tris)


def main():
    args = _common.start(__doc__)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, FRAMES
    scene.render.fps = 24
    verts, tris = hex_plate(RINGS, SIZE)
    mesh = bpy.data.meshes.new("Plate")
    mesh.from_pydata(verts.tolist(), [], tris.tolist())
    mesh.update()
    plate = bpy.data.objects.new("Plate", mesh)
    scene.collection.objects.link(plate)
    p = verts[:, :2]
    centres = np.array([(-0.16, 0.0), (0.16, 0.0)])
    sigma, peak = 0.085, 22.0  # core width (m) and peak vorticity (1/s) of each vortex
    blobs = np.exp(-((p[:, None, :] - centres[None]) ** 2).sum(-1) / (2 * sigma**2))
    _smoke.point_attribute(mesh, "ddg_vorticity", peak * blobs.sum(axis=1))
    red, blue, paper = np.array([0.85, 0.12, 0.05]), np.array([0.05, 0.25, 0.85]), np.array([0.93, 0.92, 0.88])
    w = np.clip(2.2 * blobs, 0.0, 1.0)
    rgb = paper * (1 - w.sum(1, keepdims=True).clip(0, 1)) + w[:, :1] * red + w[:, 1:] * blue
    dye = mesh.color_attributes.new("Dye", "FLOAT_COLOR", "POINT")
    dye.data.foreach_set("color", np.c_[rgb.clip(0, 1), np.ones(len(p))].astype(np.float32).ravel())
    mesh.color_attributes.active_color = dye
    s = plate.ddg_smoke
    s.enabled = True
    s.domain_type = "SURFACE"
    _smoke.bake(plate)
    out = bpy.data.objects["Plate_ddg_smoke"]
    out.location.z = 0.0
    _common.studio(scene, camera_location=(0.0, 0.0, 2.6), target=(0, 0, 0), lens=45,
                   samples=args.samples, resolution=args.resolution)
    for light in bpy.data.lights:
        light.energy *= 0.25
    _common.finish(scene, args.out, "smoke_vortices", frame=RENDER_FRAME)


if __name__ == "__main__":
    main()
