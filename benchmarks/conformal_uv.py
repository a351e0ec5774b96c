"""Conformal UV unwrap against Blender's own unwrap methods, same process, same islands.

    .venv/bin/python benchmarks/conformal_uv.py [--cases spot,fandisk,...] [--skip-slim]

Needs the built extension (``tools/build_extension.py``) and ``/work/shared/meshes``
(or ``$DDG_MESHES``). Cases: ``spot`` (Keenan Crane's cow, closed, cut to a disk
by the same slit the solver would cut), ``fandisk`` (CAD part, closed, cut the
same way), ``nefertiti`` (100k-face scan with slivers, cut the same way),
``alligator`` (a flat disk: every method must give qc = 1), ``spot_hole`` (the
cow with one triangle removed and no seams — a small hole). Every method gets
the same mesh with the same seams:

* Blender ``uv.unwrap(method='ANGLE_BASED' | 'CONFORMAL' | 'MINIMUM_STRETCH')``
  (ABF++, LSCM, SLIM; Blender also packs, which is part of its time);
* ``uv.ddg_conformal_unwrap(pack=False)`` (the time bar's configuration) and
  ``uv.ddg_conformal_unwrap(cone_mode='COUNT', cone_count=8, pack=False)``.

Measures (``solvers.conformal.quality``, float32 UVs as stored): area-weighted
mean and max qc = σ1/σ2, area-weighted std of log(A_uv/A_3D), flips (against
the island majority) and zero-area triangles, wall time of the operator call.
Bars (issue 4): mean qc ≤ 1.005 × ABF's without cones; zero flips and zero-area
triangles; with 8 cones area std ≤ ½ ABF's; time ≤ 2 × ABF's (islands ≤ 50k faces).
The last line printed is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

import numpy as np  # noqa: E402

import blender_session  # noqa: E402

MESHES = Path(os.environ.get("DDG_MESHES", "/work/shared/meshes"))
CASES = ("alligator", "spot", "fandisk", "nefertiti", "spot_hole")
BLENDER_METHODS = ("ANGLE_BASED", "CONFORMAL", "MINIMUM_STRETCH")


def read_obj(path: Path):
    """``(vertices (n, 3), faces (m, 3))`` of an OBJ's ``v``/``f`` lines (texture indices dropped)."""
    v, f = [], []
    with open(path) as fh:
        for line in fh:
            if line.startswith("v "):
                v.append(line.split()[1:4])
            elif line.startswith("f "):
                f.append([int(x.split("/")[0]) - 1 for x in line.split()[1:]])
    return np.array(v, float), np.array(f, np.int64)


def make_case(name: str):
    """``(vertices, faces, seam_keys, note)`` for a benchmark case."""
    from solvers.conformal import topology as tp

    base = "spot" if name == "spot_hole" else name
    v, f = read_obj(MESHES / f"{base}.obj")
    if name == "spot_hole":
        return v, f[1:], np.zeros(0, np.int64), "one triangle removed, no seams"
    keys, kind, desc = tp.cut_to_disk(v, f)
    return v, f, keys, desc


def build_object(bpy, name, v, f, seam_keys):
    from solvers.conformal.topology import edge_keys

    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(len(v))
    mesh.vertices.foreach_set("co", v.astype(np.float32).ravel())
    mesh.loops.add(3 * len(f))
    mesh.loops.foreach_set("vertex_index", f.astype(np.int32).ravel())
    mesh.polygons.add(len(f))
    mesh.polygons.foreach_set("loop_start", (3 * np.arange(len(f))).astype(np.int32))
    mesh.polygons.foreach_set("loop_total", np.full(len(f), 3, np.int32))
    mesh.update(calc_edges=True)
    ev = np.empty(2 * len(mesh.edges), np.int32)
    mesh.edges.foreach_get("vertices", ev)
    ev = ev.reshape(-1, 2)
    mesh.edges.foreach_set("use_seam", np.isin(edge_keys(ev[:, 0], ev[:, 1], len(v)), seam_keys))
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj
    return obj


def quality(obj, layer_name):
    from solvers.conformal.quality import uv_quality

    me = obj.data
    me.calc_loop_triangles()
    t = len(me.loop_triangles)
    tl = np.empty(3 * t, np.int32)
    me.loop_triangles.foreach_get("loops", tl)
    tv = np.empty(3 * t, np.int32)
    me.loop_triangles.foreach_get("vertices", tv)
    co = np.empty(3 * len(me.vertices), np.float32)
    me.vertices.foreach_get("co", co)
    uv = np.empty(2 * len(me.loops), np.float32)
    me.uv_layers[layer_name].uv.foreach_get("vector", uv)
    q = uv_quality(co.reshape(-1, 3).astype(float)[tv.reshape(-1, 3)], uv.reshape(-1, 2)[tl.reshape(-1, 3)])
    return q.as_dict()


def run_blender(bpy, obj, method):
    me = obj.data
    layer = me.uv_layers.get(method) or me.uv_layers.new(name=method)
    me.uv_layers.active = layer
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.select_all(action="SELECT")
    t0 = time.perf_counter()
    bpy.ops.uv.unwrap(method=method, margin=0.001)
    dt = time.perf_counter() - t0
    bpy.ops.object.mode_set(mode="OBJECT")
    return dict(seconds=dt, **quality(obj, method))


def run_ours(bpy, scene, obj, **kw):
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.select_all(action="SELECT")
    t0 = time.perf_counter()
    bpy.ops.uv.ddg_conformal_unwrap(pack=False, **kw)
    dt = time.perf_counter() - t0
    bpy.ops.object.mode_set(mode="OBJECT")
    return dict(seconds=dt, report=scene.ddg.last_report, **quality(obj, "DDG_Conformal"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--skip-slim", action="store_true", help="leave out MINIMUM_STRETCH (slow on the 100k scan)")
    args = ap.parse_args(argv)
    if not MESHES.is_dir():
        print(json.dumps({"error": f"{MESHES} not found"}))
        return 1
    blender_session.isolate(Path(tempfile.mkdtemp(prefix="ddg_bench_user_")))
    import bpy

    blender_session.install_and_enable(blender_session.platform_zip())
    results = {}
    methods = [m for m in BLENDER_METHODS if not (args.skip_slim and m == "MINIMUM_STRETCH")]
    for name in args.cases.split(","):
        blender_session.reset_scene()
        scene = bpy.context.scene
        v, f, seam_keys, note = make_case(name)
        obj = build_object(bpy, name, v, f, seam_keys)
        row = {"faces": len(f), "vertices": len(v), "seams": int(len(seam_keys)), "cut": note}
        for method in methods:
            row[method] = run_blender(bpy, obj, method)
        row["ddg"] = run_ours(bpy, scene, obj)
        row["ddg_8_cones"] = run_ours(bpy, scene, obj, cone_mode="COUNT", cone_count=8)
        abf, ours, cones = row["ANGLE_BASED"], row["ddg"], row["ddg_8_cones"]
        row["bars"] = {
            "qc_vs_abf": ours["mean_qc"] / abf["mean_qc"],
            "qc_within_0.5%": ours["mean_qc"] <= 1.005 * abf["mean_qc"],
            "no_flips_or_zero_area": ours["flips"] == 0 and ours["degenerate"] == 0
            and cones["flips"] == 0 and cones["degenerate"] == 0,
            # (a flat disk has nothing to reduce: ABF's std there is round-off, so the bar does not apply)
            "area_std_8_cones_vs_abf": cones["area_std"] / abf["area_std"] if abf["area_std"] > 1e-3 else None,
            "area_std_half_of_abf": (cones["area_std"] <= 0.5 * abf["area_std"]) if abf["area_std"] > 1e-3 else None,
            "time_vs_abf": ours["seconds"] / abf["seconds"],
            "time_within_2x": (ours["seconds"] <= 2 * abf["seconds"]) if len(f) <= 50_000 else None,
        }
        results[name] = row
        line = " | ".join(
            f"{m}: qc {row[m]['mean_qc']:.4f} std {row[m]['area_std']:.3f} flips {row[m]['flips']} "
            f"zero {row[m]['degenerate']} {row[m]['seconds']:.2f}s"
            for m in (*methods, "ddg", "ddg_8_cones"))
        print(f"{name} ({len(f)} faces; {note}): {line}", flush=True)
    import bpy as _bpy

    summary = {
        "benchmark": "conformal_uv",
        "blender": _bpy.app.version_string,
        "machine": f"{platform.machine()} {os.cpu_count()} cores",
        "cases": results,
        "all_bars": {
            k: all(r["bars"][k] for r in results.values() if r["bars"][k] is not None)
            for k in ("qc_within_0.5%", "no_flips_or_zero_area", "area_std_half_of_abf", "time_within_2x")
        },
    }
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
