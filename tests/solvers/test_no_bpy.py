"""The solver layer and the root package import without Blender."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

BLOCK = r"""
import importlib, importlib.abc, pkgutil, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in {'bpy', 'bmesh', 'mathutils', 'bpy_extras', 'addon_utils'}:
            raise ImportError('blocked: ' + name)
sys.meta_path.insert(0, Block())
sys.path.insert(0, ROOT)
import solvers
names = [m.name for m in pkgutil.walk_packages(solvers.__path__, 'solvers.')]
for n in names:
    importlib.import_module(n)
# the root package (the extension's __init__.py) imports nothing from Blender either
spec = importlib.util.spec_from_file_location('ddg_root', ROOT + '/__init__.py')
mod = importlib.util.module_from_spec(spec); spec.loader.exec_module(mod)
assert callable(mod.register) and callable(mod.unregister)
print(len(names))
"""


def test_every_solver_module_imports_with_bpy_blocked():
    code = f"ROOT = {str(ROOT)!r}\n" + BLOCK
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert int(res.stdout.strip().splitlines()[-1]) >= 8


def test_solvers_use_only_relative_internal_imports():
    import ast

    forbidden = {"solvers", "bpy", "bmesh", "mathutils", "bl_ext", "bpy_extras", "addon_utils"}
    for path in (ROOT / "solvers").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module or ""]
            else:
                continue
            bad = [n for n in names if n.split(".")[0] in forbidden]
            assert not bad, f"{path}:{node.lineno} imports {bad} (solvers/ uses relative imports, never Blender)"
