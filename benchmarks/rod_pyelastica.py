"""Discrete elastic rods vs PyElastica on a cantilever settling under gravity (same problem, same schedule).

    .venv/bin/python benchmarks/rod_pyelastica.py --elastica-python /tmp/elastica_venv/bin/python [--n 50]

PyElastica is not a dependency of this project: install it into a throwaway
virtual environment outside the repository (``python3 -m venv /tmp/ev &&
/tmp/ev/bin/pip install pyelastica``) and pass that interpreter; it runs in a
subprocess (it needs numpy 2 and numba). The problem is
``benchmarks/rod_cantilever.py``'s: L = 1 m, r = 5 mm, E = 2e10 Pa,
G = E/3, ρ = 1000 kg/m³, clamped at x = 0, gravity ramped over 0.5 s, viscous
damping γ = 2 N·s/m² (PyElastica: the same rate ν = γ/ρA as its uniform
analytical damper), then settling. Each code stops when its tip is within
1 % of the Euler–Bernoulli deflection q L⁴/(8EI) and moves less than 1e-6 m
per 0.1 s of simulated time. PyElastica (extensible, shearable Cosserat rod,
explicit position Verlet) runs at the largest step of the ladder
``dt = c·dl/√(E/ρ)``, c ∈ {0.8, 0.4, 0.2, 0.1}, that stays stable and reaches the
accuracy. Reported: both wall times to the accuracy, per simulated second,
per step, and the speed-up. JSON last line.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import rod_cantilever  # noqa: E402

WORKER = r'''
import json, sys, time
import numpy as np
import elastica as ea

n, c_cfl = int(sys.argv[1]), float(sys.argv[2])
L, r, E, rho, gamma, ramp, t_max = 1.0, 0.005, 2e10, 1000.0, 2.0, 0.5, 20.0
A = np.pi * r * r
I = np.pi * r**4 / 4
exact = rho * A * 9.81 * L**4 / (8 * E * I)
dl = L / (n - 0.5)  # n elements from x = −dl/2 (the clamped first element straddles the wall) to L
dt = c_cfl * dl / np.sqrt(E / rho)

class Sim(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.Damping):
    pass

class RampedGravity(ea.NoForces):
    def __init__(self, g, ramp):
        super().__init__()
        self.g, self.ramp = g, ramp
    def apply_forces(self, system, time=0.0):
        system.external_forces[2, :] -= self.g * min(time / self.ramp, 1.0) * system.mass

sim = Sim()
rod = ea.CosseratRod.straight_rod(n, np.array([-0.5 * dl, 0, 0]), np.array([1.0, 0, 0]), np.array([0, 0, 1.0]), L + 0.5 * dl, r, rho,
                                  youngs_modulus=E, shear_modulus=E / 3)
sim.append(rod)
sim.constrain(rod).using(ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,))
sim.add_forcing_to(rod).using(RampedGravity, g=9.81, ramp=ramp)
sim.dampen(rod).using(ea.AnalyticalLinearDamper, uniform_damping_constant=gamma / (rho * A), time_step=dt)
sim.finalize()
stepper = ea.PositionVerlet()
t = 0.0
per = max(1, int(round(0.1 / dt)))
last = None
steps = 0
t0 = time.perf_counter()
ok = False
while t < t_max:
    for _ in range(per):
        t = stepper.step(sim, t, dt)
        steps += 1
    tip = -float(rod.position_collection[2, -1])
    if not np.isfinite(tip) or abs(tip) > 10 * L:
        break
    if t > ramp and last is not None and abs(tip - last) < 1e-6 and abs(tip - exact) < 0.01 * exact:
        ok = True
        break
    last = tip
wall = time.perf_counter() - t0
print(json.dumps({"ok": ok, "tip_deflection": tip, "euler_bernoulli": exact, "relative_error": abs(tip - exact) / exact,
                  "dt": dt, "cfl": c_cfl, "steps": steps, "simulated_seconds": t, "wall_seconds": wall,
                  "wall_per_simulated_second": wall / max(t, 1e-300), "us_per_step": 1e6 * wall / max(steps, 1)}))
'''


def run_elastica(python, n):
    last = None
    for c in (0.8, 0.4, 0.2, 0.1):
        res = subprocess.run([python, "-c", WORKER, str(n), str(c)], capture_output=True, text=True, timeout=3600)
        if res.returncode != 0:
            return {"error": res.stderr.strip().splitlines()[-1] if res.stderr.strip() else "failed"}
        out = json.loads(res.stdout.strip().splitlines()[-1])
        last = out
        if out["ok"]:
            return out
    return last


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--elastica-python", help="interpreter of a throwaway venv with pyelastica installed")
    ap.add_argument("--n", type=int, default=50, help="vertices (ours) = elements + 1 (PyElastica)")
    args = ap.parse_args(argv)
    ours = rod_cantilever.run(n=args.n)
    theirs = None
    if args.elastica_python:
        theirs = run_elastica(args.elastica_python, args.n - 1)
    out = {"ddg_rods": ours, "pyelastica": theirs}
    if theirs and theirs.get("ok"):
        out["speedup_wall_to_accuracy"] = theirs["wall_seconds"] / ours["wall_seconds"]
        out["speedup_per_simulated_second"] = theirs["wall_per_simulated_second"] / ours["wall_per_simulated_second"]
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
