"""Headless pipeline: open a .blend, bake every enabled DDG simulation, save, optionally render.

Blender binary (render farms)::

    blender -b shot.blend --python-exit-code 1 --python path/to/ddg_addon/cli.py -- --bake-all --render

Blender as a Python module::

    python path/to/ddg_addon/cli.py shot.blend --bake-all [--render] [--output baked.blend]

The script enables the installed DDG Physics add-on itself (the bpy module
starts with factory preferences), or installs a zip first with ``--install``.
Exit code 0 on success, 1 if any bake, the save or the render failed, 2 on
bad arguments. This file imports nothing from the add-on package at import
time, so it runs as a plain script.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path


def _args(argv):
    ap = argparse.ArgumentParser(prog="ddg-cli", description="Bake DDG Physics simulations headless.")
    ap.add_argument("blend", nargs="?", help="the .blend to open (omit when Blender already opened it)")
    ap.add_argument("--bake-all", action="store_true", help="bake every object with a DDG simulation enabled")
    ap.add_argument("--render", action="store_true", help="render the scene's frame range after baking")
    ap.add_argument("--frame", type=int, default=None, help="render only this frame (with --render)")
    ap.add_argument("--output", default=None, help="save to this path instead of overwriting the .blend")
    ap.add_argument("--no-save", action="store_true", help="do not save the baked file")
    ap.add_argument("--install", default=None, help="install this extension zip into the user repository first")
    return ap.parse_args(argv)


def _find_module():
    import addon_utils

    for mod in addon_utils.modules(refresh=True):
        name = mod.__name__
        if name == "ddg_physics" or name.endswith(".ddg_physics"):
            return name
    return None


def _enable():
    import addon_utils
    import bpy

    name = _find_module()
    if name is None:
        raise RuntimeError("DDG Physics is not installed for this Blender (use --install ZIP)")
    if name not in bpy.context.preferences.addons:
        addon_utils.enable(name, default_set=True, handle_error=None)
    if name not in bpy.context.preferences.addons:
        raise RuntimeError(f"could not enable {name}")
    return name


def main(argv=None) -> int:
    import bpy

    if argv is None:
        argv = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else sys.argv[1:]
    try:
        args = _args(argv)
    except SystemExit as exc:
        return 2 if exc.code else 0
    try:
        if args.install:
            bpy.ops.extensions.package_install_files(filepath=str(Path(args.install).resolve()),
                                                     repo="user_default", enable_on_install=True, overwrite=True)
        module = _enable()
        if args.blend:
            path = Path(args.blend).resolve()
            if not path.exists():
                print(f"ddg-cli: {path} does not exist", file=sys.stderr)
                return 2
            bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
        if not bpy.data.filepath and not args.output and not args.no_save:
            print("ddg-cli: no .blend is open (pass one, or --output)", file=sys.stderr)
            return 2
        failed = 0
        if args.bake_all:
            bake = importlib.import_module(module + ".ddg_addon.bake")
            results = bake.bake_all(bpy.context)
            for obj, label, result in results:
                ok = "FINISHED" in result
                failed += not ok
                print(f"ddg-cli: {label} on {obj}: {'ok' if ok else 'FAILED'}", flush=True)
            if not results:
                print("ddg-cli: no object has a DDG simulation enabled", flush=True)
        if not args.no_save:
            out = str(Path(args.output).resolve()) if args.output else bpy.data.filepath
            bpy.ops.wm.save_as_mainfile(filepath=out, copy=False)
            print(f"ddg-cli: saved {out}", flush=True)
        if args.render:
            scene = bpy.context.scene
            if args.frame is not None:
                scene.frame_set(args.frame)
                bpy.ops.render.render(write_still=True)
            else:
                bpy.ops.render.render(animation=True)
            print(f"ddg-cli: rendered to {bpy.path.abspath(scene.render.filepath)}", flush=True)
    except Exception as exc:  # any failure is a non-zero exit for the pipeline
        print(f"ddg-cli: error: {type(exc).__name__}: {exc}", file=sys.stderr, flush=True)
        return 1
    return 1 if failed else 0


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    sys.exit(code)
