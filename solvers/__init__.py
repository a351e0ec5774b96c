"""DDG Physics solver layer: numpy / scipy / trimesh only, never bpy.

Importable as the top-level package ``solvers`` with the repository root on
``sys.path`` (tests, benchmarks) and as a sub-package of the installed extension
(``from .solvers import ...`` inside Blender). Every module is arrays in, arrays
out: ``(n, 3)`` float64 vertex positions, ``(m, 3)`` int triangle indices.
"""
