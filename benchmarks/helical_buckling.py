"""Localized helical buckling of a twisted, end-shortened rod (course notes ch. 6 §9.1, Fig. 7).

    .venv/bin/python benchmarks/helical_buckling.py --n 160
    .venv/bin/python benchmarks/helical_buckling.py --convergence 40 80 160
    .venv/bin/python benchmarks/helical_buckling.py --n 100 --pyelastica /tmp/pe/bin/python [--pyelastica-time 40]

A naturally straight isotropic rod, L = 9.29, α = 1.345, β = 0.789, ρA = 1,
n vertices, clamped at both ends. Quasi-static loading: the end clamp turns
by 27 turns (the link) over 10 time units, then moves 0.3 towards the other
end over the next 10 (the end shortening is imposed exactly: the clamped
edge is placed, and every edge keeps its length by projection); the rod then
relaxes under viscous drag (γ = 5) until φ0 and s* change by less than 1e-6
per time unit. Linearly implicit steps with the inextensibility constraints
in the step (h = 0.01). A small initial kink (3e-2 rad, 7e-5 of slack) breaks the symmetry.

``--dt`` sets our step (0.05 is the coarsest that follows the loading: 0.1 turns the clamp 97° per step and
ends at φ0 = 0.64) and ``--implicit-stiffness`` its stiffness. Our wall times count the simulation only: the
φ0/s* fit after every time unit is timed separately (``wall_seconds_measuring``), as PyElastica's positions are
measured outside its clock.

Measured on the equilibrium: the tangent deviation φ^j = arccos(t^j·e_x) per
edge, φ0 = max φ, the envelope f = (cos φ − cos φ0)/(1 − cos φ0) against arc
length, and s* fitted by least squares to f ≈ tanh²((s − s_c)/s*) (centre
s_c fitted too). The continuum solution (van der Heijden & Thompson 2000):
φ0 = 0.91855, s* = 0.38165 (with twist density m = 18.063, writhe 0.29
turns). The last line is JSON ``{"phi0", "s_star", "envelope_linf",
"wall_seconds", ...}``; with ``--convergence`` one run per n and the observed
orders of the errors of φ0 and s*.

``--pyelastica PYTHON`` also runs PyElastica (not a dependency: install it in a
throwaway venv, ``python3 -m venv /tmp/pe && /tmp/pe/bin/pip install pyelastica``,
and pass that interpreter; it runs as a subprocess) on the same rod with its
own helical-buckling setup: a ``CosseratRod`` with ρA = 1, bend matrix
diag(α, α, β), shear matrix 1e5·I (nearly unshearable, as in its example),
``HelicalBucklingBC`` twisting both ends by 27 turns in total while shortening
by 0.3 over the same 20 time units (simultaneously: its BC's schedule, not
ours in sequence), ``AnalyticalLinearDamper`` at our drag rate γ/ρA, position
Verlet at its example's step rule dt = 1e-3·dl, n − 1 elements. Its positions
are sampled every time unit and measured with the same :func:`measure`.
Compared: the wall time until φ0 is within 3 % and s* within 3 % of the
continuum values and φ0 changes by less than 1e-3 per time unit (time to the
issue's accuracy), and the wall time per simulated second (PyElastica's first step, which
compiles its numba kernels, is not timed). PyElastica stops at
``--pyelastica-time`` time units (default 60); when it has not reached the
accuracy by then the JSON says so.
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


def run(n, dt=0.01, drag=5.0, t_twist=10.0, t_shorten=10.0, t_max=200.0, tol=1e-6, implicit_stiffness="straight"):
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
                        translation_schedule=shorten, dt=dt, drag=drag, integrator="implicit",
                        implicit_stiffness=implicit_stiffness)
    t0 = time.perf_counter()
    per_unit = int(round(1.0 / dt))
    prev = None
    history = []
    t_measuring = 0.0  # the per-time-unit φ0/s* fits are not simulation time (PyElastica's are done outside its clock)
    while sim.time < t_max:
        for _ in range(per_unit):
            sim.advance()
        if sim.time < t_twist + t_shorten:
            continue
        tm = time.perf_counter()
        cur = measure(sim.x)
        t_measuring += time.perf_counter() - tm
        history.append((sim.time, cur[0], cur[1], time.perf_counter() - t0 - t_measuring))
        if prev is not None and abs(cur[0] - prev[0]) < tol and abs(cur[1] - prev[1]) < tol:
            break
        prev = cur
    wall = time.perf_counter() - t0 - t_measuring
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
        "wall_seconds_measuring": t_measuring,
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
        "history": history,  # (time, φ0, s*, wall s) per time unit after the loading (dropped from the JSON)
    }


ELASTICA_WORKER = r"""
import json, sys, time
import numpy as np
import elastica as ea

n_elem, L, alpha, beta = int(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4])
turns, shortening, t_load, drag, t_end = float(sys.argv[5]), float(sys.argv[6]), float(sys.argv[7]), float(sys.argv[8]), float(sys.argv[9])
r = 0.35 * L / 100.0  # the example's radius/length ratio (only the section's look: stiffnesses are set below)
A = np.pi * r * r
dl = L / n_elem
dt = 1e-3 * dl  # the example's step rule

class Sim(ea.BaseSystemCollection, ea.Constraints, ea.Damping):
    pass

sim = Sim()
rod = ea.CosseratRod.straight_rod(n_elem, np.zeros(3), np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), L, r, 1.0 / A,
                                  youngs_modulus=1e6, shear_modulus=1e6 / 100.0)
rod.shear_matrix[:] = (1e5 * np.eye(3))[:, :, None]
rod.bend_matrix[:] = np.diag([alpha, alpha, beta])[:, :, None]
sim.append(rod)
sim.constrain(rod).using(ea.HelicalBucklingBC, constrained_position_idx=(0, -1), constrained_director_idx=(0, -1),
                         twisting_time=t_load, slack=shortening, number_of_rotations=turns)
sim.dampen(rod).using(ea.AnalyticalLinearDamper, uniform_damping_constant=drag, time_step=dt)
sim.finalize()
rod.velocity_collection[..., n_elem // 2] += np.array([0, 1e-6, 0.0])  # the example's symmetry breaking
stepper = ea.PositionVerlet()
per = int(round(1.0 / dt))
t = stepper.step(sim, 0.0, dt)  # the first step compiles numba's kernels: not timed
steps = 1
t0 = time.perf_counter()
while t < t_end - 1e-9:
    for _ in range(per - (steps == 1)):
        t = stepper.step(sim, t, dt)
    steps = int(round(t / dt))
    x = rod.position_collection.T
    if not np.isfinite(x).all():
        print(json.dumps({"t": t, "blew_up": True, "wall": time.perf_counter() - t0}), flush=True)
        break
    print(json.dumps({"t": t, "wall": time.perf_counter() - t0, "steps": steps, "dt": dt, "x": x.tolist()}), flush=True)
"""


def _time_to_accuracy(history, t_load, phi_tol=0.03, s_tol=0.03, settle=1e-3):
    """First ``(time, wall)`` after the loading with φ0 and s* within tolerance and φ0 settled, else None."""
    prev = None
    for t, phi0, s_star, wall in history:
        if t >= t_load - 1e-9 and prev is not None and abs(phi0 - PHI0_EXACT) < phi_tol * PHI0_EXACT \
                and abs(s_star - S_STAR_EXACT) < s_tol * S_STAR_EXACT and abs(phi0 - prev) < settle:
            return t, wall
        prev = phi0
    return None


def run_pyelastica(python, n, drag=5.0, t_load=20.0, t_end=60.0):
    """PyElastica on the Fig. 7 rod (module docstring); ``{"phi0", "s_star", ..., "history"}``."""
    import subprocess

    args = [python, "-c", ELASTICA_WORKER, str(n - 1), str(L), str(ALPHA), str(BETA), str(TURNS), str(SHORTENING),
            str(t_load), str(drag), str(t_end)]
    proc = subprocess.run(args, capture_output=True, text=True, timeout=7200)
    lines = [json.loads(s) for s in proc.stdout.splitlines() if s.startswith("{")]
    if proc.returncode != 0 and not lines:
        return {"error": (proc.stderr.strip().splitlines() or ["failed"])[-1]}
    history, last = [], None
    for rec in lines:
        if rec.get("blew_up"):
            return {"error": f"PyElastica blew up at t = {rec['t']:.2f}", "wall_seconds": rec["wall"]}
        if rec["t"] >= t_load - 1e-9:
            phi0, s_star, _, _ = measure(np.array(rec["x"]))
            history.append((rec["t"], phi0, s_star, rec["wall"]))
        last = rec
    x = np.array(last["x"])
    phi0, s_star, s_c, linf = measure(x)
    return {"phi0": phi0, "s_star": s_star, "envelope_linf": linf, "phi0_rel_error": abs(phi0 - PHI0_EXACT) / PHI0_EXACT,
            "s_star_rel_error": abs(s_star - S_STAR_EXACT) / S_STAR_EXACT, "wall_seconds": last["wall"],
            "simulated_time": last["t"], "steps": last["steps"], "dt": last["dt"], "elements": n - 1,
            "us_per_step": 1e6 * last["wall"] / last["steps"], "wall_per_simulated_second": last["wall"] / last["t"],
            "end_shortening": float(L - np.linalg.norm(x[-1] - x[0])), "history": history}


def compare_pyelastica(python, n, t_end, dt=0.01, implicit_stiffness="straight"):
    ours = run(n, dt=dt, implicit_stiffness=implicit_stiffness)
    theirs = run_pyelastica(python, n, t_end=t_end)
    t_load = 20.0
    out = {"n": n, "ddg_rods": {k: v for k, v in ours.items() if k != "history"},
           "pyelastica": {k: v for k, v in theirs.items() if k != "history"}}
    mine = _time_to_accuracy(ours["history"], t_load)
    out["ddg_rods"]["wall_per_simulated_second"] = ours["wall_seconds"] / ours["simulated_time"]
    out["ddg_rods"]["time_to_accuracy"] = None if mine is None else {"simulated": mine[0], "wall_seconds": mine[1]}
    if "history" in theirs:
        th = _time_to_accuracy(theirs["history"], t_load)
        out["pyelastica"]["time_to_accuracy"] = None if th is None else {"simulated": th[0], "wall_seconds": th[1]}
        out["speedup_per_simulated_second"] = theirs["wall_per_simulated_second"] / out["ddg_rods"]["wall_per_simulated_second"]
        if th is not None and mine is not None:
            out["speedup_wall_to_accuracy"] = th[1] / mine[1]
        else:
            out["speedup_wall_to_accuracy"] = None
            out["note"] = ("PyElastica did not reach φ0 and s* within 3 % (settled) by t = "
                           f"{theirs['simulated_time']:.0f}" if th is None else "ours did not reach the accuracy")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=160, help="rod vertices")
    ap.add_argument("--dt", type=float, default=0.01, help="time step")
    ap.add_argument("--implicit-stiffness", default="straight", choices=("straight", "current"),
                    help="K of our implicit step (RodSimulation implicit_stiffness)")
    ap.add_argument("--convergence", type=int, nargs="+", metavar="N", help="run these vertex counts and report orders")
    ap.add_argument("--pyelastica", metavar="PYTHON", help="interpreter of a throwaway venv with pyelastica: compare with it")
    ap.add_argument("--pyelastica-time", type=float, default=60.0, help="PyElastica's simulated time units (≥ 20)")
    args = ap.parse_args(argv)
    if args.convergence:
        runs = [run(n, dt=args.dt, implicit_stiffness=args.implicit_stiffness) for n in args.convergence]
        for r in runs:
            r.pop("history")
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
    if args.pyelastica:
        print(json.dumps(compare_pyelastica(args.pyelastica, args.n, args.pyelastica_time, dt=args.dt,
                                            implicit_stiffness=args.implicit_stiffness)))
        return 0
    res = run(args.n, dt=args.dt, implicit_stiffness=args.implicit_stiffness)
    res.pop("history")
    print(json.dumps(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
