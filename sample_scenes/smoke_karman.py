"""Sample scene: flow past a disk at three viscosities — a von Kármán street at the lowest (DDG Smoke surface flow, ch. 9 Fig. 7).

Three flat channels (2 m × 0.5 m, a 0.1 m disk cut out 0.4 m behind the inlet,
20 % blockage) carry the same inflow, 1 m/s through the left end
(``ddg_smoke.inflow_speed``, vertex groups ``ddg_inflow`` / ``ddg_outflow``:
a harmonic flux field, ch. 9 §4.5), with the disk a no-slip wall
(``no_slip_obstacles``). Viscosity grows from the top channel down:
Re = U D / ν = 200, 60 and 15. Bands of dye enter with the fluid. At Re 200
and 60 the disk sheds alternating vortices that fold the bands into a street
(measured St = f D / U = 0.269 at Re 200 on this mesh, see
``tests/solvers/test_fluid_inflow.py``); at Re 15 the wake stays a steady,
symmetric pair. Each channel is baked by ``object.ddg_smoke_bake`` into
``<channel>_ddg_smoke`` with ``dye_####`` per frame, shown by its material.
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bpy  # noqa: E402
import numpy as np  # noqa: E402

import _common  # noqa: E402
import _smoke  # noqa: E402

FRAMES = 72  # 3 s at 24 fps: the street fills the channel
RENDER_FRAME = 72
LENGTH, WIDTH, SPACING = 2.0, 0.5, 0.0125  # 8 edges per diameter: coarser walls do not separate
DISK_X, DISK_Y, DISK_R = 0.4, 0.004, 0.05  # the disk sits a hair off the axis: the street starts within a second
SPEED = 1.0
REYNOLDS = (200.0, 60.0, 15.0)
GAP = 0.14
COLORS = np.array([(0.95, 0.93, 0.86), (0.02, 0.12, 0.55), (0.95, 0.93, 0.86), (0.90, 0.28, 0.02)])


def channel_object(name, y0, surface):
    """A flat channel mesh with a round hole (the solver's own mesher), dye bands and inlet/outlet groups."""
    v, f = surface.channel_mesh(LENGTH, WIDTH, SPACING, (DISK_X, DISK_Y), DISK_R)
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(v.tolist(), [], f.tolist())
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    obj.location = (-0.5 * LENGTH, y0, 0.0)
    for group, where in (("ddg_inflow", v[:, 0] < 1e-9), ("ddg_outflow", v[:, 0] > LENGTH - 1e-9)):
        vg = obj.vertex_groups.new(name=group)
        vg.add(np.flatnonzero(where).tolist(), 1.0, "REPLACE")
    band = np.floor((v[:, 1] + 0.5 * WIDTH) / WIDTH * 12).astype(int)
    rgb = COLORS[band % len(COLORS)]
    dye = mesh.color_attributes.new("Dye", "FLOAT_COLOR", "POINT")
    dye.data.foreach_set("color", np.c_[rgb, np.ones(len(v))].astype(np.float32).ravel())
    mesh.color_attributes.active_color = dye
    return obj


def label(text, location):
    curve = bpy.data.curves.new(text, "FONT")
    curve.body = text
    curve.size = 0.07
    obj = bpy.data.objects.new(text, curve)
    bpy.context.scene.collection.objects.link(obj)
    obj.location = location
    obj.data.materials.append(_smoke.solid_material("Label", (0.9, 0.9, 0.9), emission=1.0))
    return obj


def main():
    args = _common.start(__doc__)
    import importlib

    surface = importlib.import_module(_common.enable_addon() + ".solvers.fluid.surface")
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, FRAMES
    scene.render.fps = 24
    disk_mat = _smoke.solid_material("Disk", (0.05, 0.05, 0.05), roughness=0.3)
    D = 2 * DISK_R
    for i, re in enumerate(REYNOLDS):
        y0 = (1 - i) * (WIDTH + GAP)
        ch = channel_object(f"Channel Re{int(re)}", y0, surface)
        s = ch.ddg_smoke
        s.enabled = True
        s.domain_type = "SURFACE"
        s.viscosity = SPEED * D / re
        s.inflow_speed = SPEED
        s.no_slip_obstacles = True
        s.sharp_dye = True  # MacCormack dye: the street's folds stay sharper
        _smoke.bake(ch)
        bpy.ops.mesh.primitive_cylinder_add(radius=DISK_R, depth=0.01, vertices=48,
                                            location=(DISK_X - 0.5 * LENGTH, y0 + DISK_Y, 0.0))
        bpy.context.object.data.materials.append(disk_mat)
        label(f"Re {int(re)}   ν = {s.viscosity:.2g} m²/s", (-0.5 * LENGTH + 0.02, y0 + 0.5 * WIDTH + 0.015, 0.0))
    _common.studio(scene, camera_location=(0.0, 0.0, 4.0), target=(0, 0, 0), lens=50,
                   samples=min(args.samples, 16), resolution=args.resolution)  # flat, lit plates: 16 are clean
    cam = scene.camera
    cam.data.type = "ORTHO"
    cam.data.ortho_scale = 2.1
    cam.rotation_euler = (0.0, 0.0, 0.0)
    scene.render.resolution_y = int(args.resolution * 0.95)
    for light in bpy.data.lights:
        light.energy *= 0.25
    scene.world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.01, 0.01, 0.012, 1)
    _common.finish(scene, args.out, "smoke_karman", frame=RENDER_FRAME)


if __name__ == "__main__":
    main()
