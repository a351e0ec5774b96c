"""Blender test fixtures: real bpy, the built zip installed into an isolated user directory.

Nothing here mocks Blender. The session installs ``dist/ddg_physics-*-<platform>.zip``
(built by ``make build``) with ``extensions.package_install_files`` into a fresh
``build/blender_user_<python>`` directory and enables it; every test starts
from an empty scene with the add-on enabled.
"""

from __future__ import annotations

import importlib
import os
import shutil
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools"))

import blender_session  # noqa: E402

# DDG_BLENDER_USER_DIR: a private user directory, so parallel test runs do not wipe each other's install
USER_DIR = Path(os.environ.get("DDG_BLENDER_USER_DIR") or ROOT / "build" / f"blender_user_py{sys.version_info.major}{sys.version_info.minor}")
if "bpy" not in sys.modules:
    shutil.rmtree(USER_DIR, ignore_errors=True)
blender_session.isolate(USER_DIR)

import bpy  # noqa: E402

MODULE = blender_session.MODULE


def pytest_collection_modifyitems(items):
    for item in items:
        if "tests/blender" in str(item.fspath).replace("\\", "/"):
            item.add_marker(pytest.mark.blender)


@pytest.fixture(scope="session")
def addon():
    """Install the built zip once per session; returns the add-on's module name."""
    zip_path = blender_session.platform_zip()
    blender_session.install_and_enable(zip_path)
    return MODULE


@pytest.fixture
def scene(addon):
    """An empty scene with the add-on enabled (re-enabled if a test disabled it)."""
    blender_session.reset_scene()
    if not blender_session.is_enabled():
        blender_session.enable()
    return bpy.context.scene


@pytest.fixture
def addon_module(addon):
    """Import a sub-module of the installed add-on, e.g. ``addon_module('ddg_addon.writers')``."""
    return lambda name: importlib.import_module(f"{addon}.{name}")
