"""Sample scene: hot smoke rising inside a bunny-shaped glass container (DDG Smoke, course notes ch. 9 Fig. 1).

The container is built here from metaballs (body, head, ears, paws, tail —
a procedural bunny, not the scanned one), converted to a closed triangle
mesh and tetrahedralised by ``object.ddg_smoke_bake`` (about 16K tets). A
small hot emitter sits low in the body; buoyancy lifts the smoke into the
head and up the ears, where it curls along the curved walls — the point of a
simplicial (tet) domain, which follows the container instead of a grid box.
The result renders from ``Bunny_ddg_smoke`` (points + Geometry Nodes volume
+ Principled Volume, no add-on needed at render time).
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bpy  # noqa: E402

import _common  # noqa: E402
import _smoke  # noqa: E402

FRAMES = 24
RENDER_FRAME = 24


def main():
    args = _common.start(__doc__)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, FRAMES
    scene.render.fps = 24
    bunny = _smoke.bunny_container("Bunny")
    bunny.data.materials.append(_smoke.glass_material("Bunny Glass"))
    s = bunny.ddg_smoke
    s.enabled = True
    s.target_tets = 16000
    s.buoyancy_temperature = 0.03
    s.dissipation = 0.05
    s.hide_domain = False  # the glass stays visible
    s.density_scale = 6.0
    s.emission_strength = 3.0
    bpy.ops.mesh.primitive_ico_sphere_add(radius=0.1, subdivisions=2, location=(0.05, 0.0, 0.18))
    burner = bpy.context.object
    burner.name = "Burner"
    burner.ddg_smoke_emitter.enabled = True
    burner.ddg_smoke_emitter.rate = 2.0
    burner.ddg_smoke_emitter.temperature = 12.0
    burner.hide_render = True
    _smoke.bake(bunny)
    _common.ground(scene, z=-0.005)
    _common.studio(scene, camera_location=(1.5, -3.1, 1.1), target=(0.0, 0, 0.58), lens=42,
                   samples=args.samples, resolution=args.resolution)
    _smoke.volume_render_settings(scene)
    _common.finish(scene, args.out, "smoke_bunny", frame=RENDER_FRAME)


if __name__ == "__main__":
    main()
