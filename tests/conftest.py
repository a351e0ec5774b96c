"""Shared pytest setup: repository root and tests/ on sys.path.

Solver tests import ``solvers`` as a top-level package; Blender tests get
their fixtures from ``tests/blender/conftest.py`` and import bpy only there.
"""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for p in (ROOT, ROOT / "tests"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))
