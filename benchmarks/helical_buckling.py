"""Localized helical buckling of a twisted, end-shortened rod (course notes ch. 6 §9.1, Fig. 7).

    .venv/bin/python benchmarks/helical_buckling.py --n 160
    .venv/bin/python benchmarks/helical_buckling.py --convergence 40 80 160

A naturally straight isotropic rod, L = 9.29, α = 1.345, β = 0.789, ρA = 1,
n vertices, clamped at both ends. Quasi-static loading: the end clamp turns
by 27 turns (the link) over 10 time units, then moves 0.3 towards the other
end over the next 10 (the end shortening is imposed exactly: the clamped
edge is placed, and every edge keeps its length by projection); the rod then
relaxes under viscous drag (γ = 5) until φ0 and s* change by less than 1e-6
per time unit. Linearly implicit steps with the inextensibility constraints
in the step (h = 0.01). A small initial kink (3e-2 rad, 7e-5 of slack) breaks the symmetry.

Measured on the equilibrium: the tangent deviation φ^j = arccos(t^j·e_x) per
edge, φ0 = max φ, the envelope f = (cos φ − cos φ0)/(1 − cos φ0) against arc
length, and s* fitted by least squares to f ≈ tanh²((s − s_c)/s*) (centre
s_c fitted too). The continuum solution (van der Heijden & Thompson 2000):
φ0 = 0.91855, s* = 0.38165 (with twist density m = 18.063, writhe 0.29
turns). The last line is JSON ``{"phi0", "s_star", "envelope_linf",
"wall_seconds", ...}``; with ``--convergence`` one run per n and the observed
orders of the errors of φ0 and s*.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from solvers.rods import RodModel, RodSimulation, RodTopology, fit_tanh_envelope, tangent_deviation  # noqa: E402

L, ALPHA, BETA = 9.29, 1.345, 0.789
TURNS, SHORTENING = 27.0, 0.3
PHI0_EXACT, S_STAR_EXACT = 0.91855, 0.38165


def _initial_shape(n, kink=3e-2, width=0.5):
    """Arc-length parametrised rod along x with a small antisymmetric kink at the middle (ends on the axis)."""
    s = np.linspace(0.0, L, n)
    mid = 0.5 * (s[1:] + s[:-1])
    psi = kink * (mid - L / 2) / width * np.exp(-(((mid - L / 2) / width) ** 2))
    dl = L / (n - 1)
    e = np.c_[dl * np.cos(psi), dl * np.sin(psi), 0 * psi]
    return np.vstack([[0.0, 0.0, 0.0], np.cumsum(e, axis=0)]), s


def measure(x):
    """``(phi0, s_star, s_center, envelope_linf)`` of a buckled state ``x`` ``(n, 3)``."""
    phi = tangent_deviation(x, [1.0, 0.0, 0.0])
    phi0 = float(phi.max())
    f = (np.cos(phi) - np.cos(phi0)) / (1.0 - np.cos(phi0))
    e = np.linalg.norm(np.diff(x, axis=0), axis=1)
    s_mid = np.concatenate([[0.0], np.cumsum(e)])[:-1] + 0.5 * e
    s_star, s_c, linf = fit_tanh_envelope(s_mid, f, s_star0=0.4)
    return phi0, s_star, s_c, linf


def run(n, dt=0.01, drag=5.0, t_twist=10.0, t_shorten=10.0, t_max=200.0, tol=1e-6):
    rest = np.c_[np.linspace(0.0, L, n), np.zeros(n), np.zeros(n)]
    topo = RodTopology.from_counts([n])
    model = RodModel(topo, rest, bending_stiffness=ALPHA, twist_stiffness=BETA, linear_density=1.0,
                     naturally_straight=True)
    x0, _ = _initial_shape(n)
    slack = L - x0[-1, 0]

    def twist(t):
        return 0.0, 2 * np.pi * TURNS * min(t / t_twist, 1.0)

    def shorten(t):
        u = min(max((t - t_twist) / t_shorten, 0.0), 1.0)
        return np.zeros(3), np.array([-(SHORTENING - slack) * u, 0.0, 0.0])

    sim = RodSimulation(model, x0, clamp_start=True, clamp_end=True, twist_schedule=twist,
                        translation_schedule=shorten, dt=dt, drag=drag, integrator="implicit")
    t0 = time.perf_counter()
    per_unit = int(round(1.0 / dt))
    prev = None
    history = []
    while sim.time < t_max:
        for _ in range(per_unit):
            sim.advance()
        if sim.time < t_twist + t_shorten:
            continue
        cur = measure(sim.x)
        history.append((sim.time, cur[0], cur[1]))
        if prev is not None and abs(cur[0] - prev[0]) < tol and abs(cur[1] - prev[1]) < tol:
            break
        prev = cur
    wall = time.perf_counter() - t0
    phi0, s_star, s_c, linf = measure(sim.x)
    twist_turns = float((sim.theta[-1] - sim.theta[0]) / (2 * np.pi))
    twist_density = 2 * np.pi * twist_turns / L
    # the continuum relation 1/s* = (β m / 2α) tan(φ0/2) evaluated with the simulated m and φ0
    s_star_from_phi0 = 1.0 / (BETA * twist_density / (2 * ALPHA) * np.tan(phi0 / 2))
    return {
        "phi0": phi0,
        "s_star": s_star,
        "envelope_linf": linf,
        "wall_seconds": wall,
        "n": n,
        "phi0_exact": PHI0_EXACT,
        "s_star_exact": S_STAR_EXACT,
        "phi0_rel_error": abs(phi0 - PHI0_EXACT) / PHI0_EXACT,
        "s_star_rel_error": abs(s_star - S_STAR_EXACT) / S_STAR_EXACT,
        "twist_density": twist_density,
        "writhe_turns": TURNS - twist_turns,
        "s_star_from_phi0": float(s_star_from_phi0),
        "centre": s_c,
        "end_shortening": float(L - (sim.x[-1, 0] - sim.x[0, 0])),
        "max_strain": sim.last_strain,
        "simulated_time": sim.time,
        "steps": sim.steps_done,
        "dt": dt,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=160, help="rod vertices")
    ap.add_argument("--dt", type=float, default=0.01, help="time step")
    ap.add_argument("--convergence", type=int, nargs="+", metavar="N", help="run these vertex counts and report orders")
    args = ap.parse_args(argv)
    if args.convergence:
        runs = [run(n, dt=args.dt) for n in args.convergence]
        for r in runs:
            print(json.dumps(r), flush=True)
        orders = {}
        for key in ("phi0_rel_error", "s_star_rel_error"):
            errs = [r[key] for r in runs]
            ns = [r["n"] for r in runs]
            orders[key.replace("_rel_error", "_order")] = [
                float(np.log(errs[i] / errs[i + 1]) / np.log((ns[i + 1] - 1) / (ns[i] - 1))) for i in range(len(runs) - 1)]
        out = {**{k: runs[-1][k] for k in ("phi0", "s_star", "envelope_linf")},
               "wall_seconds": sum(r["wall_seconds"] for r in runs), "n": [r["n"] for r in runs],
               "phi0_by_n": [r["phi0"] for r in runs], "s_star_by_n": [r["s_star"] for r in runs], **orders}
        print(json.dumps(out))
        return 0
    if args.n < 10:
        ap.error("n must be at least 10")
    print(json.dumps(run(args.n, dt=args.dt)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
