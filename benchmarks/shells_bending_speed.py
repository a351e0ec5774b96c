"""Bending gradient cost: isometric bending model vs the nonlinear discrete-shell hinge (ch. 5 §6.1, Table 1).

For flat grids of 400, 1,600, 6,400 and 25,600 vertices (quads split along one
diagonal) and a curved version of each (the grid bent onto a cylinder, so the
cubic-shell term is active), times

* IBM: ``CubicShellBending.gradient`` — ``Q̄ x`` (one sparse product for the
  three coordinates) for the plate, plus the per-hinge nonflat term
  ``k ∇[e0, e1, e2]`` for the shell;
* nonlinear hinge: ``DiscreteShellBending.gradient`` — ``Σ 2 w (θ − θ̄) ∇θ``
  with the atan2 angle and the App. C angle gradients, accumulated per
  triangle corner (fully vectorised; no Python loop over hinges),

both at the same deformed shape, best of several repeats (the machine is
shared; ``uptime`` is printed). The course's Table 1 reports 7.0–11.7× for the
plate. Last line: JSON with the plate numbers (``sizes``, ``ratios``,
``ibm_ms``, ``hinge_ms``) and the shell numbers (``shell_*``).

Run: ``.venv/bin/python benchmarks/shells_bending_speed.py [--repeats R]``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from solvers.shells import CubicShellBending, DiscreteShellBending  # noqa: E402


def grid(n_side: int):
    """n_side × n_side vertices on the unit square, one diagonal per quad."""
    s = np.linspace(0.0, 1.0, n_side)
    xx, yy = np.meshgrid(s, s, indexing="ij")
    v = np.stack([xx, yy, np.zeros_like(xx)], -1).reshape(-1, 3)
    idx = np.arange(n_side * n_side).reshape(n_side, n_side)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    f = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return v, f


def curved(v, radius=0.5):
    """The sheet rolled along x onto a cylinder of the given radius (arc length kept)."""
    s = v[:, 0]
    return np.stack([radius * np.sin(s / radius), v[:, 1], radius * (1 - np.cos(s / radius))], axis=1)


def deformed(v, seed=0):
    rng = np.random.default_rng(seed)
    x = v.copy()
    x[:, 2] += 0.05 * np.sin(3 * v[:, 0] + 2 * v[:, 1])
    return x + 1e-3 * rng.standard_normal(v.shape)


def best_ms(fn, x, repeats, min_time=0.05):
    fn(x)
    number = 1
    while True:
        t0 = time.perf_counter()
        for _ in range(number):
            fn(x)
        dt = time.perf_counter() - t0
        if dt >= min_time or number >= 1 << 14:
            break
        number *= 2
    best = dt / number
    for _ in range(repeats - 1):
        t0 = time.perf_counter()
        for _ in range(number):
            fn(x)
        best = min(best, (time.perf_counter() - t0) / number)
    return 1e3 * best


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--sides", type=int, nargs="*", default=[20, 40, 80, 160])
    args = ap.parse_args()
    load = os.getloadavg()
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    out = {"sizes": [], "ratios": [], "ibm_ms": [], "hinge_ms": [],
           "shell_ratios": [], "shell_ibm_ms": [], "shell_hinge_ms": []}
    print(f"{'verts':>7} | {'plate IBM ms':>12} {'hinge ms':>9} {'ratio':>6} | {'shell IBM ms':>12} {'hinge ms':>9} {'ratio':>6}")
    for side in args.sides:
        v, f = grid(side)
        row = []
        for rest in (v, curved(v)):
            x = deformed(rest)
            ibm = CubicShellBending(rest, f, 1.0)
            hinge = DiscreteShellBending(rest, f, 1.0)
            assert np.isfinite(ibm.gradient(x)).all() and np.isfinite(hinge.gradient(x)).all()
            t_ibm = best_ms(ibm.gradient, x, args.repeats)
            t_hinge = best_ms(hinge.gradient, x, args.repeats)
            row.append((t_ibm, t_hinge, t_hinge / t_ibm, ibm.is_plate))
        (pi, ph, pr, plate), (si, sh, sr, shell_plate) = row
        assert plate and not shell_plate
        print(f"{side * side:>7} | {pi:>12.3f} {ph:>9.3f} {pr:>6.1f} | {si:>12.3f} {sh:>9.3f} {sr:>6.1f}")
        out["sizes"].append(side * side)
        out["ibm_ms"].append(round(pi, 4))
        out["hinge_ms"].append(round(ph, 4))
        out["ratios"].append(round(pr, 2))
        out["shell_ibm_ms"].append(round(si, 4))
        out["shell_hinge_ms"].append(round(sh, 4))
        out["shell_ratios"].append(round(sr, 2))
    load = os.getloadavg()
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    out["plate_bar_7x_met"] = bool(min(out["ratios"]) >= 7.0)
    out["shell_bar_7x_met"] = bool(min(out["shell_ratios"]) >= 7.0)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
