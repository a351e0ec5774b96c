"""Discrete conformal UV unwrapping (course notes ch. 10, Springborn–Schröder–Pinkall 2008).

Modules, from the bottom up:

* :mod:`.energy` — Lobachevsky function, angles from log-lengths, the convex
  energy (eq. 7–8), gradient (eq. 9), Hessian = ½ cotan Laplacian (eq. 10);
* :mod:`.intrinsic` — Penner coordinates and Ptolemy (intrinsic Delaunay) flips;
* :mod:`.newton` — Newton with line search, boundary conditions, Gauss–Bonnet checks;
* :mod:`.layout` — breadth-first layout over the dual graph (§3.3);
* :mod:`.topology` — gluing corners, boundary loops, cut graphs, cone paths;
* :mod:`.cones` — greedy cones (§5.1) and angle quantisation (§6);
* :mod:`.repair` — fixes original triangles that flip after a flipped layout;
* :mod:`.quality` — qc = σ1/σ2, area distortion, flips, zero-area triangles;
* :mod:`.chart` — one connected chart end to end; :mod:`.islands` and
  :mod:`.unwrap` — a Blender mesh's selection, per-loop UVs (the operator's entry point).
"""

from .chart import ChartOptions, ChartResult, unwrap_chart
from .intrinsic import Triangulation
from .islands import Islands, split_islands
from .layout import corners_to_vertices, layout_corners
from .newton import ConformalError, SolveResult, solve_conformal
from .quality import QualityReport, triangle_distortion, uv_quality
from .unwrap import UnwrapResult, unwrap_mesh

__all__ = [
    "ChartOptions",
    "ChartResult",
    "ConformalError",
    "Islands",
    "QualityReport",
    "SolveResult",
    "Triangulation",
    "UnwrapResult",
    "corners_to_vertices",
    "layout_corners",
    "solve_conformal",
    "split_islands",
    "triangle_distortion",
    "unwrap_chart",
    "unwrap_mesh",
    "uv_quality",
]
