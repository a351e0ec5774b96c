"""The built zip installs like any extension, registers cleanly and unregisters without leftovers."""

import sys
from pathlib import Path

import addon_utils
import bpy
import pytest

from conftest import MODULE, USER_DIR


def _operator_exists(idname):
    group, name = idname.split(".")
    try:
        getattr(getattr(bpy.ops, group), name).get_rna_type()
        return True
    except KeyError:
        return False


OPERATORS = [
    "object.ddg_curvature_analysis",
    "object.ddg_curvature_flow_bake",
    "object.ddg_curvature_flow_free",
    "scene.ddg_bake_all",
    "object.ddg_flow_preset_add",
]
PANELS = ["DDG_PT_flow_physics", "DDG_PT_sidebar_analysis", "DDG_PT_sidebar_bake", "DDG_MT_flow_presets", "DDG_MT_object"]


def test_installed_from_zip_into_isolated_user_dir(addon):
    mod = sys.modules[MODULE]
    path = Path(mod.__file__).resolve()
    assert USER_DIR.resolve() in path.parents, path  # not the source tree
    assert (path.parent / "blender_manifest.toml").exists()
    assert not (path.parent / "tests").exists() and not (path.parent / "benchmarks").exists()
    # the bundled wheels were installed for this Python
    site = USER_DIR / "extensions" / ".local" / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages"
    assert (site / "scipy").is_dir() and (site / "trimesh").is_dir()
    assert (site / "cvxopt").is_dir()  # CHOLMOD (shipped for Linux x64, Windows x64 and macOS)
    assert not (site / "numpy").exists()  # Blender's own numpy is used


def test_everything_registered(addon):
    assert MODULE in bpy.context.preferences.addons
    for op in OPERATORS:
        assert _operator_exists(op), op
    for cls in PANELS:
        assert hasattr(bpy.types, cls), cls
    assert "ddg_flow" in bpy.types.Object.bl_rna.properties
    assert "ddg" in bpy.types.Scene.bl_rna.properties
    prefs = bpy.context.preferences.addons[MODULE].preferences
    assert prefs.modal_time_slice_ms == 33


def test_unregister_leaves_nothing_and_enable_twice(scene):
    addon_utils.disable(MODULE, default_set=True)
    assert MODULE not in bpy.context.preferences.addons
    for op in OPERATORS:
        assert not _operator_exists(op), op
    for cls in PANELS:
        assert not hasattr(bpy.types, cls), cls
    assert "ddg_flow" not in bpy.types.Object.bl_rna.properties
    assert "ddg" not in bpy.types.Scene.bl_rna.properties
    assert not any(getattr(f, "__module__", "").startswith(MODULE) for f in bpy.types.VIEW3D_MT_object._dyn_ui_initialize())
    addon_utils.enable(MODULE, default_set=True)
    addon_utils.enable(MODULE, default_set=True)  # enabling twice is harmless
    assert MODULE in bpy.context.preferences.addons
    assert all(_operator_exists(op) for op in OPERATORS)
    bpy.ops.mesh.primitive_ico_sphere_add()
    assert bpy.ops.object.ddg_curvature_analysis() == {"FINISHED"}


def test_poll_messages(scene):
    assert not bpy.ops.object.ddg_curvature_analysis.poll()
    with pytest.raises(RuntimeError, match="Select a mesh or curve"):
        bpy.ops.object.ddg_curvature_analysis()
    bpy.ops.object.empty_add()
    assert not bpy.ops.object.ddg_curvature_flow_bake.poll()


def test_bundled_scipy_matches_blender_numpy(addon):
    import numpy
    import scipy

    major, minor, patch = (int(x) for x in numpy.__version__.split(".")[:3])
    assert (1, 26, 4) <= (major, minor, patch) < (2, 7, 0), numpy.__version__  # scipy 1.17.1's requirement
    assert scipy.__version__ == "1.17.1"


def test_the_shell_solvers_factorise_with_the_bundled_cholmod(addon):
    """The installed add-on's sparse Cholesky is CHOLMOD from the bundled cvxopt wheel (under Blender 5.3 the
    test environment has no cvxopt of its own), and it solves."""
    import numpy as np
    import scipy.sparse as sp

    chol_mod = sys.modules[MODULE + ".solvers.sparse_cholesky"] if MODULE + ".solvers.sparse_cholesky" in sys.modules \
        else __import__(MODULE + ".solvers.sparse_cholesky", fromlist=["SparseCholesky"])
    assert chol_mod.default_backend() == "CHOLMOD"
    A = sp.diags([np.full(9, -1.0), np.full(10, 4.0), np.full(9, -1.0)], [-1, 0, 1], format="csr")
    y = chol_mod.SparseCholesky(A).factor(A).solve(np.ones(10))
    assert np.allclose(A @ y, 1.0)


def test_presets_apply(scene):
    from pathlib import Path

    bpy.ops.mesh.primitive_ico_sphere_add()
    preset = Path(sys.modules[MODULE].__file__).parent / "ddg_addon" / "presets" / "flow" / "Strong.py"
    bpy.ops.script.execute_preset(filepath=str(preset), menu_idname="DDG_MT_flow_presets")
    assert bpy.context.object.ddg_flow.step == 5.0 and bpy.context.object.ddg_flow.substeps == 2


def test_each_platform_zip_bundles_the_wheels_for_its_platform():
    """``make build`` writes one zip per platform; each carries scipy and trimesh for both Pythons and the
    cvxopt (CHOLMOD) wheels: 1.3.3 for Linux x64 and Windows x64, 1.3.2 for macOS (its Python 3.11 wheels
    run from macOS 11 / 10.9, its Python 3.13 ones need macOS 15 / 14 — older ones fall back to SuperLU).
    Every bundled wheel's platform tag is the zip's platform; none is numpy. Nothing else is in it but the
    add-on's own files."""
    import os
    import re
    import zipfile

    dist = Path(os.environ.get("DDG_DIST", Path(__file__).resolve().parents[2] / "dist"))  # as blender_session
    tags = {"linux_x64": "manylinux", "windows_x64": "win_amd64", "macos_arm64": "arm64", "macos_x64": "x86_64"}
    expected_cvxopt = {"linux_x64": {"1.3.3-cp311", "1.3.3-cp313"}, "windows_x64": {"1.3.3-cp311", "1.3.3-cp313"},
                       "macos_arm64": {"1.3.2-cp311", "1.3.2-cp313"}, "macos_x64": {"1.3.2-cp311", "1.3.2-cp313"}}
    for platform, tag in tags.items():
        zips = sorted(dist.glob(f"ddg_physics-*-{platform}.zip"))
        assert zips, f"no zip for {platform} in {dist} (make build)"
        with zipfile.ZipFile(zips[-1]) as z:
            names = z.namelist()
            wheels = [Path(n).name for n in names if n.endswith(".whl")]
        # the add-on and its wheels only: no development environment (a .venv* folder is 450 MiB) or cache
        assert {n.split("/")[0] for n in names} <= {"LICENSE", "README.md", "__init__.py", "blender_manifest.toml",
                                                   "ddg_addon", "operators", "solvers", "wheels"}, platform
        assert not any("site-packages/" in n or "__pycache__/" in n for n in names), platform
        assert not any(w.startswith("numpy-") for w in wheels)
        for w in wheels:
            platform_tag = w[:-4].split("-")[-1]
            assert platform_tag == "any" or tag in platform_tag, (platform, w)
            if platform.startswith("macos") and platform_tag != "any":
                assert platform_tag.startswith("macosx_") and ("x86_64" in platform_tag) == (platform == "macos_x64"), w
        cvxopt = {"-".join(w.split("-")[1:3]) for w in wheels if w.startswith("cvxopt-")}
        assert cvxopt == expected_cvxopt[platform], (platform, cvxopt)
        for py in ("cp311", "cp313"):
            assert any(re.match(rf"scipy-[\d.]+-{py}-", w) for w in wheels), (platform, py)
        assert any(w.startswith("trimesh-") for w in wheels)
