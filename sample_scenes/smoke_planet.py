"""Sample scene: weather on a planet — dye stirred by vortices on a sphere (DDG Smoke surface flow, ch. 9 §5, Fig. 11).

An icosphere (10 242 vertices) is the domain of a 2D circulation-preserving
flow (``ddg_smoke.domain_type = 'SURFACE'``). Its initial vorticity — the
float point attribute ``ddg_vorticity`` — is a handful of Gaussian storms of
both signs plus a weak zonal shear, with the mean removed (a closed surface
carries no net vorticity); the dye is the active colour attribute, bands of
latitude in gas-giant colours. ``object.ddg_smoke_bake`` advects the dye and
writes ``Planet_ddg_smoke`` with ``dye_####`` per frame; its Geometry Nodes
modifier shows the frame's dye through the colour attribute ``ddg_dye``.
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bpy  # noqa: E402
import numpy as np  # noqa: E402

import _common  # noqa: E402
import _smoke  # noqa: E402

FRAMES = 48
RENDER_FRAME = 48
BANDS = np.array([(0.75, 0.42, 0.18), (0.92, 0.85, 0.70), (0.45, 0.20, 0.10), (0.95, 0.90, 0.78),
                  (0.80, 0.55, 0.30), (0.30, 0.32, 0.45)])


def main():
    args = _common.start(__doc__)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, FRAMES
    scene.render.fps = 24
    bpy.ops.mesh.primitive_ico_sphere_add(radius=1.0, subdivisions=6, location=(0, 0, 1.1))
    planet = bpy.context.object
    planet.name = "Planet"
    planet.data.shade_smooth()
    p = _smoke.vertices(planet)  # object space: unit sphere
    rng = np.random.default_rng(7)
    storms = rng.normal(size=(9, 3))
    storms /= np.linalg.norm(storms, axis=1, keepdims=True)
    strength = rng.choice([-1.0, 1.0], size=9) * rng.uniform(2.5, 4.0, size=9)
    width = rng.uniform(0.15, 0.25, size=9)
    d2 = ((p[:, None, :] - storms[None]) ** 2).sum(-1)
    omega = (strength * np.exp(-d2 / (2 * width**2))).sum(axis=1)
    omega += 0.8 * np.sin(3 * np.arcsin(np.clip(p[:, 2], -1, 1)))  # zonal jets
    omega -= omega.mean()
    _smoke.point_attribute(planet.data, "ddg_vorticity", omega)
    lat = np.arcsin(np.clip(p[:, 2], -1, 1))
    x = (lat / np.pi + 0.5) * 9 + 0.25 * np.sin(5 * np.arctan2(p[:, 1], p[:, 0]))  # wavy latitude bands
    band, frac = np.floor(x).astype(int), x - np.floor(x)
    blend = np.clip((frac - 0.35) / 0.3, 0.0, 1.0)[:, None]  # soft edges: no vertex-sized steps
    rgb = (1 - blend) * BANDS[band % len(BANDS)] + blend * BANDS[(band + 1) % len(BANDS)]
    dye = planet.data.color_attributes.new("Bands", "FLOAT_COLOR", "POINT")
    dye.data.foreach_set("color", np.c_[rgb, np.ones(len(p))].astype(np.float32).ravel())
    planet.data.color_attributes.active_color = dye
    s = planet.ddg_smoke
    s.enabled = True
    s.domain_type = "SURFACE"
    s.vorticity_scale = 1.0
    _smoke.bake(planet)
    _common.studio(scene, camera_location=(0.0, -4.6, 1.9), target=(0, 0, 1.1), lens=50,
                   samples=args.samples, resolution=args.resolution)
    for light in bpy.data.lights:  # a planet, not a studio object: softer light
        light.energy *= 0.3
    world = scene.world.node_tree.nodes["Background"]
    world.inputs["Color"].default_value = (0.004, 0.004, 0.008, 1)
    _common.finish(scene, args.out, "smoke_planet", frame=RENDER_FRAME)


if __name__ == "__main__":
    main()
