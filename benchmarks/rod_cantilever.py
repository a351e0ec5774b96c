"""Cantilever under its own weight: discrete elastic rod vs Euler–Bernoulli (course notes ch. 6).

    .venv/bin/python benchmarks/rod_cantilever.py [--n 50]

A stiff rod (L = 1 m, r = 5 mm, E = 2e10 Pa: a 1 % deflection, small,
ρ = 1000 kg/m³) clamped horizontally at one end; gravity is ramped up over
0.5 s and the rod settles under viscous drag. The clamped first
edge straddles the wall (x ∈ [−dl/2, dl/2]) so the free length is L. The small-deflection
(Euler–Bernoulli) tip deflection is δ = q L⁴ / (8 E I) with q = ρ A g. The
run stops when the tip is within 1 % of δ and moves less than 1e-6 m per
0.1 s. Reported (JSON last line): the simulated tip deflection, its error
against δ, time steps, simulated seconds and wall time per simulated
second, for the linearly implicit step at h = 1/240 s.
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


def run(n=50, dt=1 / 240, length=1.0, radius=0.005, youngs=2e10, density=1000.0, ramp=0.5, drag=2.0, t_max=20.0):
    p = rod_stiffness(youngs_modulus=youngs, density=density, radius=radius)
    EI = float(p["bending_stiffness"][0, 0])
    q = p["linear_density"] * 9.81
    exact = q * length**4 / (8 * EI)
    # the clamped first edge straddles the wall at x = 0 (its midpoint is the discrete clamp): the free
    # length from the wall to the tip is L, as in the Euler–Bernoulli formula
    dl = length / (n - 1.5)
    rest = np.c_[-0.5 * dl + dl * np.arange(n), np.zeros(n), np.zeros(n)]
    model = RodModel(RodTopology.from_counts([n]), rest, bending_stiffness=p["bending_stiffness"],
                     twist_stiffness=p["twist_stiffness"], linear_density=p["linear_density"], naturally_straight=True)
    sim = RodSimulation(model, clamp_start=True, dt=dt, drag=drag, integrator="implicit")
    t0 = time.perf_counter()
    last = None
    per = max(1, int(round(0.1 / dt)))
    while sim.time < t_max:
        for _ in range(per):
            sim.gravity = np.array([0.0, 0.0, -9.81 * min((sim.time + dt) / ramp, 1.0)])
            sim.advance()
        tip = -sim.x[-1, 2]
        if sim.time > ramp and last is not None and abs(tip - last) < 1e-6 and abs(tip - exact) < 0.01 * exact:
            break
        last = tip
    wall = time.perf_counter() - t0
    tip = float(-sim.x[-1, 2])
    return {"tip_deflection": tip, "euler_bernoulli": exact, "relative_error": abs(tip - exact) / exact,
            "deflection_over_length": exact / length, "n": n, "dt": dt, "steps": sim.steps_done,
            "simulated_seconds": sim.time, "wall_seconds": wall, "wall_per_simulated_second": wall / sim.time}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=50)
    ap.add_argument("--dt", type=float, default=1 / 240)
    args = ap.parse_args(argv)
    print(json.dumps(run(args.n, args.dt)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
