"""Start Blender (the bpy module) isolated, install the built extension zip and enable it.

Used by the Blender tests, ``make demo`` and benchmarks. ``BLENDER_USER_RESOURCES``
must be set before ``import bpy`` (Blender reads it once), so call
:func:`isolate` first, then :func:`install_and_enable`.
"""

from __future__ import annotations

import os
import platform
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODULE = "bl_ext.user_default.ddg_physics"


def isolate(user_dir) -> Path:
    """Point Blender's user resources (config, scripts, extensions) at ``user_dir``."""
    if "bpy" in sys.modules:
        current = os.environ.get("BLENDER_USER_RESOURCES")
        if current != str(user_dir):
            raise RuntimeError("bpy was imported before the user directory was isolated")
    user_dir = Path(user_dir)
    user_dir.mkdir(parents=True, exist_ok=True)
    os.environ["BLENDER_USER_RESOURCES"] = str(user_dir)
    return user_dir


def platform_zip(dist=None) -> Path:
    """The built zip for this machine's platform (in ``$DDG_DIST`` when set, else ``dist/``)."""
    dist = Path(os.environ.get("DDG_DIST", ROOT / "dist")) if dist is None else dist
    machine = platform.machine().lower()
    arch = "arm64" if machine in {"arm64", "aarch64"} else "x64"
    osname = {"linux": "linux", "darwin": "macos", "win32": "windows"}[sys.platform]
    zips = sorted(Path(dist).glob(f"ddg_physics-*-{osname}_{arch}.zip"))
    if not zips:
        raise FileNotFoundError(f"no built zip for {osname}_{arch} in {dist}; run `make build`")
    return zips[-1]


def is_enabled(module: str = MODULE) -> bool:
    import bpy

    return module in bpy.context.preferences.addons


def install_and_enable(zip_path=None) -> str:
    """Install ``zip_path`` into the ``user_default`` repository and enable it.

    ``package_install_files`` reports FINISHED even when it refuses a package,
    so success is checked by the add-on actually being enabled. Returns the
    add-on's module name. Idempotent.
    """
    import bpy

    zip_path = Path(zip_path) if zip_path else platform_zip()
    bpy.ops.extensions.package_install_files(
        filepath=str(zip_path), repo="user_default", enable_on_install=True, overwrite=True
    )
    enable()
    return MODULE


def enable(module: str = MODULE) -> None:
    """Enable the installed add-on in this process (bpy starts with factory preferences)."""
    import addon_utils
    import bpy

    if not is_enabled(module):
        addon_utils.enable(module, default_set=True, handle_error=None)
    if not is_enabled(module):
        raise RuntimeError(f"the add-on {module} is not enabled: installation failed or was refused")
    if not bpy.ops.object.ddg_curvature_analysis.get_rna_type():
        raise RuntimeError("the add-on is enabled but its operators are missing")


def reset_scene() -> None:
    """Empty scene, add-ons kept (``read_factory_settings`` would disable them)."""
    import bpy

    bpy.ops.wm.read_homefile(use_empty=True)
