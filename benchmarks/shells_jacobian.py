"""Cubic shells: implicit Newmark step with the constant prefactored Jacobian vs the exact Jacobian.

Course notes ch. 5 §6.2: inexact Newton with the constant part of the cubic-shell Jacobian
(``M + βh² (Q̄_θ̄ ⊗ I₃ + rest membrane stiffness)``, factorised once, turned with the sheet) against
full Newton with the exact Jacobian assembled and factorised at every iteration — same forces, same
tolerance, so the same converged steps.

Scene: a curved rest shell (a half tube of radius 0.3 m, 1 m long — a rubber gutter) spinning about
two axes, dropped from 0.55 m onto the ground: it tumbles and lands (``--open-radius 0.4`` starts it
opened isometrically, so it also springs back while falling). Grids of 40 × 40 and 80 × 80 vertices.

Reported per size: ms per step of each solver (wall clock, same process, the fastest of ``--repeats``
runs, default 3, the two solvers' runs alternating — on a shared machine load only ever slows a run, so
the minimum is the steadiest estimate; every run is in ``*_ms_runs``, and repeated runs must agree bit
for bit), their ratio, and the max vertex deviation at the last frame, relative to the sheet size, of the constant-
Jacobian run against (a) the exact-Jacobian run and (b) a 4×-substep constant-Jacobian run (the
convergence criterion of the issue: ≤ 1 %).

Measured (2 shared cores, 25 Dec 2026, load 0.6–1.9, CHOLMOD, the fastest of 3 interleaved runs each;
three runs): 1,600 vertices 43–53 vs 140–176 ms/step (3.51×, 3.28×, 3.27×), 6,400 vertices 0.25–0.30 vs
0.85–1.05 s/step (3.44×, 3.57×, 3.37×); one timed run each (the same day) read 2.2–3.7× and 3.0–3.4×.
Earlier (2 shared cores, load 0.6–1.4, 6 frames, 2 substeps, tol 1e-7, 24 Dec 2026, after an untimed
warm-up of both solvers, with the L-BFGS correction of the kept factor, the residual-and-step stall test
and the contraction stopping rule; three runs): 1,600 vertices 96–216 vs 355–744 ms/step (2.87×, 3.44×,
4.56×; 13 refactorisations, 92 iterations in 12 steps), 6,400 vertices 0.78–1.34 vs 2.49–3.92 s (2.92×,
3.00×, 3.19×; 14 refactorisations, 105 iterations against 52 exact ones); deviation from the 4×-substep run
0.53 % of the size, from the exact-Jacobian run < 5e-6. Without the warm-up the first (constant) run paid up to 0.97 s
instead of 0.53 s per factorisation and the ratio at 6,400 read 2.2–2.6. Before the L-BFGS pairs and the
stall test (14 Dec): 20 refactorisations and 151 iterations at 6,400 vertices, 2.21×. The rubber membrane
is ~10³ times stiffer than m/h², so every local rotation of the hinges makes the rest Jacobian stale and
the constant path refactorises about once per step; factorisation is 80–90 % of its time.

Usage: ``.venv/bin/python benchmarks/shells_jacobian.py [--sizes 40 80] [--frames 6]``; the last line
is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import numpy as np  # noqa: E402

from solvers.shells import MATERIAL_PRESETS  # noqa: E402
from solvers.shells.simulation import ShellSimulation  # noqa: E402


def half_tube(n: int, r: float, rest_radius: float = 0.3):
    """``n × n`` grid on a half tube with the arc length of radius ``rest_radius`` rolled to radius ``r``."""
    u, w = np.meshgrid(np.linspace(0, np.pi * rest_radius / r, n), np.linspace(0, 1, n), indexing="ij")
    v = np.stack([r * np.cos(u), w, -r * np.sin(u)], -1).reshape(-1, 3)  # opening upward
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    f = np.concatenate([np.stack([a, c, b], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3)])
    return v, f


OPEN_RADIUS = 0.3  # initial radius (0.3 = the rest shape; larger = opened isometrically)


def run(n, frames, substeps, jacobian, tol):
    rest, f = half_tube(n, 0.3)
    x0, _ = half_tube(n, OPEN_RADIUS)
    x0 = x0 - x0.mean(axis=0) + [0.0, 0.0, 0.55]
    spin = np.cross([0.4, 3.0, 0.0], x0 - x0.mean(axis=0))
    sim = ShellSimulation(rest, f, material=MATERIAL_PRESETS["RUBBER"], initial_vertices=x0, initial_velocities=spin,
                          ground_height=0.0, collision_thickness=0.002, friction=0.5, jacobian=jacobian,
                          frame_dt=1 / 24, substeps=substeps, newton_tol=tol, max_newton=40)
    t0 = time.perf_counter()
    x = None
    for _ in range(frames):
        x = sim.step()
    elapsed = time.perf_counter() - t0
    return x, elapsed / sim.stats["steps"] * 1e3, dict(sim.stats), sim.length_scale


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=int, nargs="+", default=[40, 80])
    ap.add_argument("--frames", type=int, default=6)
    ap.add_argument("--substeps", type=int, default=2)
    ap.add_argument("--tol", type=float, default=1e-7)
    ap.add_argument("--open-radius", type=float, default=0.3)
    ap.add_argument("--repeats", type=int, default=3,
                    help="timed runs of each solver, interleaved; the fastest of each is reported")
    args = ap.parse_args()
    if args.repeats < 1:
        raise SystemExit("--repeats must be at least 1")
    global OPEN_RADIUS
    OPEN_RADIUS = args.open_radius
    out = {"verts": [], "constant_ms_per_step": [], "exact_ms_per_step": [], "ratio": [], "deviation": [],
           "deviation_vs_exact": [], "substeps": args.substeps, "frames": args.frames,
           "constant_refactorisations": [], "constant_newton_iterations": [], "exact_newton_iterations": [],
           "constant_ms_runs": [], "exact_ms_runs": [], "repeats": args.repeats,
           "load_average": os.getloadavg()[0]}
    for n in args.sizes:
        # untimed warm-up of both solvers: the first large factorisations of a process pay for growing the
        # heap (measured 0.97 vs 0.53 s per factorisation at 6,400 vertices), which would bias the first run
        run(n, 1, 1, "CONSTANT", args.tol)
        run(n, 1, 1, "EXACT", args.tol)
        constant_runs, exact_runs = [], []
        xc = xe = None
        for _ in range(args.repeats):  # interleaved: a spell of load on the shared machine hits both
            x, t, sc, size = run(n, args.frames, args.substeps, "CONSTANT", args.tol)
            if xc is not None and not np.array_equal(x, xc):
                raise SystemExit("the constant-Jacobian run differed between two identical runs")
            xc = x
            constant_runs.append(t)
            x, t, se, _ = run(n, args.frames, args.substeps, "EXACT", args.tol)
            if xe is not None and not np.array_equal(x, xe):
                raise SystemExit("the exact-Jacobian run differed between two identical runs")
            xe = x
            exact_runs.append(t)
        tc, te = min(constant_runs), min(exact_runs)
        out["constant_ms_runs"].append([round(t, 2) for t in constant_runs])
        out["exact_ms_runs"].append([round(t, 2) for t in exact_runs])
        xr, _, _, _ = run(n, args.frames, 4 * args.substeps, "CONSTANT", args.tol)
        out["verts"].append(n * n)
        out["constant_ms_per_step"].append(round(tc, 2))
        out["exact_ms_per_step"].append(round(te, 2))
        out["ratio"].append(round(te / tc, 2))
        out["deviation"].append(float(np.abs(xc - xr).max() / size))
        out["deviation_vs_exact"].append(float(np.abs(xc - xe).max() / size))
        out["constant_refactorisations"].append(sc["jacobian_refactorisations"])
        out["constant_newton_iterations"].append(sc["newton_iterations"])
        out["exact_newton_iterations"].append(se["newton_iterations"])
        print(f"{n * n} vertices: constant {tc:.1f} ms/step ({sc['newton_iterations']} iterations, "
              f"{sc['jacobian_refactorisations']} refactorisations), exact {te:.1f} ms/step "
              f"({se['newton_iterations']} iterations), ratio {te / tc:.2f}, deviation vs 4x substeps "
              f"{out['deviation'][-1]:.2e}, vs exact {out['deviation_vs_exact'][-1]:.2e}", flush=True)
    out["load_average_end"] = os.getloadavg()[0]
    print(json.dumps(out))


if __name__ == "__main__":
    main()
