"""Validate and build the extension with Blender's own ``blender_ext.py``.

    .venv/bin/python tools/build_extension.py      # -> dist/ddg_physics-<ver>-<platform>.zip

Steps: ``validate`` the source, ``build --split-platforms`` into ``dist/``,
``validate`` every zip, write ``dist/sizes.json``. The tool is located through
``bpy.utils.system_resource('SCRIPTS')`` of the running bpy module. Exits
non-zero on any failure.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DIST = Path(os.environ.get("DDG_DIST", ROOT / "dist")).resolve()  # DDG_DIST: a private output folder (parallel work)


def blender_ext_path() -> Path:
    """Path of Blender's extension CLI inside the installed bpy module."""
    os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="ddg_build_user_"))
    import bpy  # noqa: PLC0415 (only here: building needs Blender's tool)

    path = Path(bpy.utils.system_resource("SCRIPTS")) / "addons_core" / "bl_pkg" / "cli" / "blender_ext.py"
    if not path.exists():
        raise SystemExit(f"build_extension: {path} not found")
    return path


def run(tool: Path, *args: str) -> None:
    cmd = [sys.executable, str(tool), *args]
    res = subprocess.run(cmd, cwd=ROOT, text=True, capture_output=True)
    out = (res.stdout + res.stderr).strip()
    if out:
        print("\n".join("  " + ln for ln in out.splitlines()))
    if res.returncode != 0:
        raise SystemExit(f"build_extension: {' '.join(args[:1])} failed ({res.returncode})")


def main() -> int:
    tool = blender_ext_path()
    print("build_extension: validate source", flush=True)
    run(tool, "validate", str(ROOT))
    DIST.mkdir(exist_ok=True)
    for old in DIST.glob("ddg_physics-*.zip"):
        old.unlink()
    print("build_extension: build --split-platforms", flush=True)
    run(tool, "build", "--source-dir", str(ROOT), "--output-dir", str(DIST), "--split-platforms")
    sizes = {}
    for z in sorted(DIST.glob("ddg_physics-*.zip")):
        run(tool, "validate", str(z))
        sizes[z.name] = z.stat().st_size
    if not sizes:
        raise SystemExit("build_extension: no zip was built")
    (DIST / "sizes.json").write_text(json.dumps(sizes, indent=2) + "\n")
    for name, size in sizes.items():
        print(f"build_extension: {name} {size / 2**20:.1f} MiB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
