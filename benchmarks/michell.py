"""Michell's instability of a twisted elastic ring (course notes ch. 6 §9.1, Fig. 8).

    .venv/bin/python benchmarks/michell.py --beta-over-alpha 1 --n 50 --twist-factor 1.1 [--time 10]

A closed, naturally straight, isotropic ring of radius 1 with n vertices (= n
edges), α = 1, β = X·α, ρA = 1, carrying a total twist Θ = F·Θ_c with the
continuum threshold Θ_c = 2π√3·α/β (Goriely 2006). It starts as the circle
lifted out of plane by 1e-4·cos 2φ (a mode-2 perturbation) at rest and is
integrated for T time units (default: the linearly implicit step with the
constraints in the step, h = 0.01; ``--integrator symplectic``: symplectic
Euler, h = 0.002·(50/n)²; SHAKE-type projection onto inextensible edges;
the ring's total twist follows the holonomy of its centerline). The mode-2 out-of-plane amplitude is measured
against the ring's best-fit plane; ``unstable`` is true when it grew more than
10×. The last line is JSON::

    {"theta_c", "twist", "initial_amplitude", "final_amplitude", "unstable",
     "max_amplitude", "growth_per_time_unit", "discrete_threshold_note", "wall_seconds", ...}

For n = 50 the discrete model's own threshold (where the constrained energy
Hessian at the circle loses positivity) is 22.0390 / 11.0195 / 5.5098 for
β/α = 0.5 / 1 / 2 (tests/solvers/test_rods_validation.py checks β/α = 1), so
F = 0.9 and 1.1 are on either side of it.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from solvers.rods import RodModel, RodSimulation, RodTopology, circle_points, michell_threshold, out_of_plane_mode_amplitude  # noqa: E402


def run(beta_over_alpha: float, n: int, twist_factor: float, total_time: float = 10.0, dt: float | None = None,
        perturbation: float = 1e-4, integrator: str = "implicit") -> dict:
    theta_c = michell_threshold(beta_over_alpha)
    twist = twist_factor * theta_c
    topo = RodTopology.from_counts([n], [True])
    model = RodModel(topo, circle_points(n), bending_stiffness=1.0, twist_stiffness=beta_over_alpha,
                     linear_density=1.0, naturally_straight=True)
    if dt is None:  # symplectic Euler needs h ∝ l² for bending; 0.002 is stable at n = 50
        dt = 0.01 if integrator == "implicit" else 0.002 * (50.0 / n) ** 2
    sim = RodSimulation(model, circle_points(n, perturbation=perturbation), ring_twist=twist, dt=dt,
                        integrator=integrator, projection="shake")
    a0 = out_of_plane_mode_amplitude(sim.x)
    t0 = time.perf_counter()
    steps = int(round(total_time / dt))
    per_unit = max(1, int(round(1.0 / dt)))
    samples = [(0.0, a0)]
    for k in range(1, steps + 1):
        sim.advance()
        if k % per_unit == 0 or k == steps:
            samples.append((sim.time, out_of_plane_mode_amplitude(sim.x)))
    wall = time.perf_counter() - t0
    t, a = np.array(samples).T
    a_final = float(a[-1])
    # growth per time unit: slope of log amplitude over the last half of the run
    half = t >= 0.5 * t[-1]
    growth = float(np.exp(np.polyfit(t[half], np.log(np.maximum(a[half], 1e-300)), 1)[0])) if half.sum() > 1 else float("nan")
    return {
        "theta_c": theta_c,
        "twist": twist,
        "initial_amplitude": a0,
        "final_amplitude": a_final,
        "unstable": bool(a_final > 10.0 * a0),
        "max_amplitude": float(a.max()),
        "growth_per_time_unit": growth,
        "final_total_twist": float(sim.ref_twist[topo.joint_closing].sum()),
        "max_strain": sim.last_strain,
        "n": n,
        "beta_over_alpha": beta_over_alpha,
        "twist_factor": twist_factor,
        "time": total_time,
        "dt": dt,
        "integrator": integrator,
        "steps": steps,
        "wall_seconds": wall,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--beta-over-alpha", type=float, required=True, help="twist over bending stiffness β/α")
    ap.add_argument("--n", type=int, default=50, help="vertices (= edges) of the ring")
    ap.add_argument("--twist-factor", type=float, required=True, help="total twist as a multiple of Θ_c")
    ap.add_argument("--time", type=float, default=10.0, help="simulated time units (α = 1, ρA = 1)")
    ap.add_argument("--dt", type=float, default=None, help="time step (default 0.01 implicit, 0.002·(50/n)² symplectic)")
    ap.add_argument("--integrator", choices=("implicit", "symplectic"), default="implicit",
                    help="implicit: a little numerical damping of stable oscillations; symplectic: none, smaller steps")
    args = ap.parse_args(argv)
    if args.n < 3 or args.beta_over_alpha <= 0 or args.time <= 0 or (args.dt is not None and args.dt <= 0):
        ap.error("need n ≥ 3 and positive β/α, time and dt")
    res = run(args.beta_over_alpha, args.n, args.twist_factor, args.time, args.dt, integrator=args.integrator)
    print(json.dumps(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
