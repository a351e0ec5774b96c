"""A hair groom in one vectorised rod state vs a single 200-vertex rod (course notes ch. 6).

    .venv/bin/python benchmarks/rod_groom.py [--strands 10000] [--vertices 32] [--steps 5]

Strands of ``--vertices`` vertices (5 cm, r = 40 µm, keratin-like E = 3 GPa,
ρ = 1300 kg/m³) grow from a unit-radius scalp (a spherical cap), clamped at
the root, under gravity, naturally curled (each strand's rest shape is a
gentle helix, so the general-case Newton solve for θ runs too). One
``RodSimulation`` holds every strand: no Python loop per strand. The same
run times a single 200-vertex rod with the same settings. Reported: ms per
step and µs per vertex-step of each, and their ratio (the issue's bar: the
groom's cost per vertex-step at most 2× the single rod's). JSON last line.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from solvers.rods import RodModel, RodSimulation, RodTopology, rod_stiffness  # noqa: E402


def strands(count, k, length=0.05, seed=0):
    """Rest points ``(count·k, 3)`` of curled strands growing along the normals of a spherical cap."""
    rng = np.random.default_rng(seed)
    z = rng.uniform(0.3, 1.0, count)
    a = rng.uniform(0, 2 * np.pi, count)
    root = np.c_[np.sqrt(1 - z * z) * np.cos(a), np.sqrt(1 - z * z) * np.sin(a), z]
    normal = root
    side = np.cross(normal, [0.0, 0.0, 1.0])
    side[np.linalg.norm(side, axis=1) < 1e-9] = [1.0, 0.0, 0.0]
    side /= np.linalg.norm(side, axis=1)[:, None]
    other = np.cross(normal, side)
    s = np.linspace(0.0, length, k)
    curl = 0.004 * (1 - np.cos(2 * np.pi * s / 0.02))  # radius of the curl grows from the root
    phase = 2 * np.pi * s / 0.02
    pts = (root[:, None, :] + s[None, :, None] * normal[:, None, :]
           + (curl * np.cos(phase))[None, :, None] * side[:, None, :]
           + (curl * np.sin(phase))[None, :, None] * other[:, None, :])
    return pts.reshape(-1, 3)


def time_run(count, k, steps, dt):
    p = rod_stiffness(youngs_modulus=3e9, density=1300.0, radius=40e-6)
    topo = RodTopology.from_counts(np.full(count, k))
    rest = strands(count, k)
    model = RodModel(topo, rest, bending_stiffness=p["bending_stiffness"], twist_stiffness=p["twist_stiffness"],
                     linear_density=p["linear_density"])
    t_build = time.perf_counter()
    sim = RodSimulation(model, clamp_start=True, gravity=(0, 0, -9.81), dt=dt, drag=1e-4, integrator="implicit")
    sim.advance()  # factorisations, first Newton solve
    t_build = time.perf_counter() - t_build
    t0 = time.perf_counter()
    for _ in range(steps):
        sim.advance()
    per_step = (time.perf_counter() - t0) / steps
    return {"strands": count, "vertices": topo.n_vertices, "ms_per_step": 1e3 * per_step,
            "us_per_vertex_step": 1e6 * per_step / topo.n_vertices, "setup_seconds": t_build,
            "max_strain": sim.last_strain, "finite": bool(np.isfinite(sim.x).all())}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--strands", type=int, default=10000)
    ap.add_argument("--vertices", type=int, default=32)
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--dt", type=float, default=1 / 240)
    args = ap.parse_args(argv)
    single = time_run(1, 200, max(args.steps, 20), args.dt)
    groom = time_run(args.strands, args.vertices, args.steps, args.dt)
    ratio = groom["us_per_vertex_step"] / single["us_per_vertex_step"]
    print(json.dumps({"groom": groom, "single_200": single, "cost_ratio_per_vertex_step": ratio,
                      "meets_2x_bar": bool(ratio <= 2.0)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
