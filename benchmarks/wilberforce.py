"""Wilberforce pendulum (course notes ch. 6 §9.4, Fig. 11): a helical spring rod with a welded bob (§8).

The spring is a naturally curved rod (a helix), clamped at its top edge; a rigid bob whose centre lies on the
helix axis is welded to its last edge (the body plays the part of the spring's radial end leg) and integrated
by the rod solver (solvers/rods/rigid.py). Protocol:

1. **Statics** (same discretisation, gravity on): relax to the loaded equilibrium with heavy drag, then add a
   small vertical force ±δF and, separately, a torque ±δτ about the axis to the bob and relax again; the
   central differences give the 2×2 compliance C = ∂(z, φ)/∂(F, τ) and the stiffness K = C⁻¹ (spring constant
   k, torsion constant κ and the bending–twisting coupling ε of the stretched spring).
2. **Linear two-mode theory**: M = diag(m + m_s/3, I + I_s/3) (bob plus a third of the spring's mass and of
   its moment of inertia m_s·R², the usual effective-mass correction); normal frequencies ω₁,₂ from
   det(K − ω²M) = 0; energy goes back and forth between bouncing and twisting with the beat period
   T_b = 2π/(ω₂ − ω₁). The bob's moment of inertia is tuned so that k/m = κ/I (full energy exchange).
3. **Dynamics**: hold the bob δz higher by a static force, release it without drag, simulate several beat
   periods with symplectic Euler + the coupled fast projection (default; explicit: a coarse, heavy-ish wire keeps
   the stable step at 0.15 ms — 0.3 ms blows up) or, with ``--integrator implicit``, the linearly implicit step
   with ``--implicit-stiffness`` ``current`` (default: the Gauss–Newton stiffness about the current state,
   solvers/rods/stiffness.py; measured at ``--dt 2e-3``: beat 2.199 s vs 2.197 s theory, 95 % of the energy reaches
   the twisting, decay 0.10/0.19 1/s; at 4e-3: 2.204 s, 93 %, 0.20/0.38 1/s) or ``straight`` (the old stencil,
   which overdamps the helix's torsion); fit z(t) with two damped sinusoids (scipy.optimize.curve_fit) for ω₁, ω₂;
   also read the beat period off the envelope of z(t) and the fraction of the oscillation energy that reaches the
   torsional mode. The statics use the implicit step with the same ``--implicit-stiffness`` (fixed points are exact;
   ``--static-dt 0.02 --relax-seconds 3`` reproduce k, κ to 1e-5).

Prints one JSON object (last line). ``--turns``, ``--per-turn``, ``--beats`` and ``--dt`` set the size.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from scipy.optimize import curve_fit  # noqa: E402
from scipy.signal import hilbert  # noqa: E402

from solvers.rods import RodModel, RodSimulation, RodTopology  # noqa: E402
from solvers.rods.rigid import RigidBody, rotation_vector  # noqa: E402

G = 9.81


def spring_points(turns, radius, pitch, per_turn):
    """Helix of ``turns`` turns (radius m, rise per turn m) descending along −z from (radius, 0, 0)."""
    s = np.linspace(0.0, turns, int(round(turns * per_turn)) + 1)
    return np.c_[radius * np.cos(2 * np.pi * s), radius * np.sin(2 * np.pi * s), -pitch * s]


def build(args):
    pts = spring_points(args.turns, args.radius, args.pitch, args.per_turn)
    topo = RodTopology.from_counts([len(pts)])
    model = RodModel(topo, pts, bending_stiffness=args.alpha, twist_stiffness=args.beta, linear_density=args.rho_a)
    wire = model.rod_lengths[0]
    m_spring = float(model.vertex_mass.sum())
    # tune the bob: spring constants of a close-coiled spring, k ≈ β/(L R²), κ ≈ α/L, then I = κ m / k
    L_helix = 2 * np.pi * args.radius * args.turns
    k_est = args.beta / (L_helix * args.radius**2)
    kappa_est = args.alpha / L_helix
    inertia_z = args.inertia if args.inertia > 0 else kappa_est * args.mass / k_est
    return pts, model, wire, m_spring, inertia_z


def make_sim(args, model, pts, inertia_z, damping, dt=None):
    bob = np.array([0.0, 0.0, pts[-1, 2] - args.bob_offset])  # on the axis: the body is the spring's rigid end leg
    inertia = np.diag([inertia_z * 0.6, inertia_z * 0.6, inertia_z])
    body = RigidBody(0, "end", mass=args.mass, inertia=inertia, center=bob,
                     drag=damping * 2 * args.mass * 10.0, angular_drag=damping * 2 * inertia_z * 10.0)
    return RodSimulation(model, clamp_start=True, bodies=[body], gravity=(0, 0, -G), drag=damping * args.rod_drag,
                         dt=args.dt if dt is None else dt, integrator="implicit",
                         implicit_stiffness=args.implicit_stiffness)


def state(sim):
    c, R = sim.body_poses()
    return float(c[0, 2]), float(rotation_vector(R[0])[2])


def relax(sim, seconds, force=0.0, torque=0.0):
    sim.bodies.force[0] = (0, 0, force)
    sim.bodies.torque[0] = (0, 0, torque)
    for _ in range(int(round(seconds / sim.dt))):
        sim.advance()
    return state(sim)


def two_modes(t, a1, w1, p1, d1, a2, w2, p2, d2, c):
    return a1 * np.exp(-d1 * t) * np.cos(w1 * t + p1) + a2 * np.exp(-d2 * t) * np.cos(w2 * t + p2) + c


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--turns", type=float, default=5.0)
    ap.add_argument("--per-turn", type=int, default=8)
    ap.add_argument("--radius", type=float, default=0.03, help="helix radius, m")
    ap.add_argument("--pitch", type=float, default=0.04, help="rise per turn at rest, m")
    ap.add_argument("--alpha", type=float, default=0.1, help="bending stiffness, N·m²")
    ap.add_argument("--beta", type=float, default=0.025, help="twist stiffness, N·m²")
    ap.add_argument("--rho-a", type=float, default=0.06, help="linear density of the wire, kg/m")
    ap.add_argument("--mass", type=float, default=0.5, help="bob mass, kg")
    ap.add_argument("--inertia", type=float, default=0.0,
                    help="bob moment of inertia about the axis, kg·m² (0: tuned to k/m = κ/I from the measured statics)")
    ap.add_argument("--bob-offset", type=float, default=0.02, help="bob centre below the spring's end, m")
    ap.add_argument("--rod-drag", type=float, default=0.5)
    ap.add_argument("--dt", type=float, default=1.5e-4, help="time step of the released motion, s (3e-4 is unstable here)")
    ap.add_argument("--integrator", default="symplectic", choices=("symplectic", "implicit"),
                    help="integrator of the released motion (the implicit step's straight-rod stabiliser damps the "
                         "helix's torsional mode; see RodSimulation._body_implicit_velocity)")
    ap.add_argument("--implicit-stiffness", default="current", choices=("current", "straight"),
                    help="K of the implicit step (statics and an implicit release): the Gauss–Newton Hessian about the "
                         "current state (default) or the old straight-rod stencil")
    ap.add_argument("--beats", type=float, default=1.25)
    ap.add_argument("--static-dt", type=float, default=5e-3, help="time step of the static relaxations (their fixed points are exact)")
    ap.add_argument("--statics-only", action="store_true")
    ap.add_argument("--relax-seconds", type=float, default=8.0,
                    help="length of each damped static relaxation (the implicit step creeps on the torsion: 1.5 s is not enough)")
    ap.add_argument("--save", default="", help="write the time series (t, z, φ) and K, M to this .npz")
    ap.add_argument("--lift", type=float, default=0.005, help="initial lift of the bob, m")
    args = ap.parse_args(argv)
    t_start = time.perf_counter()
    pts, model, wire, m_spring, inertia_z = build(args)
    # ---- 1. statics
    base = make_sim(args, model, pts, inertia_z, damping=1.0, dt=args.static_dt)
    z0, phi0 = relax(base, args.relax_seconds)
    dF = 0.05 * args.mass * G
    dT = dF * 0.02
    cols = []
    for load in ((dF, 0.0), (0.0, dT)):
        plus = copy.deepcopy(base)
        minus = copy.deepcopy(base)
        zp, pp = relax(plus, args.relax_seconds, *load)
        zm, pm = relax(minus, args.relax_seconds, *(-np.array(load)))
        cols.append(np.array([zp - zm, pp - pm]) / (2 * (load[0] or load[1])))
    C = np.column_stack(cols)
    K = np.linalg.inv(0.5 * (C + C.T))
    t_static = time.perf_counter() - t_start
    # ---- 2. linear two-mode theory
    m_eff = args.mass + m_spring / 3.0
    I_eff = inertia_z + m_spring * args.radius**2 / 3.0
    M = np.diag([m_eff, I_eff])
    if args.inertia <= 0:  # tune: κ/I_eff = k/m_eff (statics do not depend on I)
        tuned = K[1, 1] * m_eff / K[0, 0] - m_spring * args.radius**2 / 3.0
        delta = tuned - inertia_z
        inertia_z = tuned
        I_eff = inertia_z + m_spring * args.radius**2 / 3.0
        M = np.diag([m_eff, I_eff])
        b = base.bodies  # the statics are at rest, so L = 0 stays consistent
        b.body_inertia[0] += np.diag([0.6 * delta, 0.6 * delta, delta])
        b.inertia[0] += np.diag([0.6 * delta, 0.6 * delta, delta])
        b.inertia_inv = np.linalg.inv(b.inertia)
    w2, _ = np.linalg.eig(np.linalg.solve(M, K))
    w_th = np.sort(np.sqrt(np.real(w2)))
    beat_th = 2 * np.pi / (w_th[1] - w_th[0])
    if args.statics_only:
        print(json.dumps({"k": K[0, 0], "kappa": K[1, 1], "coupling": K[0, 1], "z0": z0, "phi0": phi0,
                          "omega_theory": w_th.tolist(), "beat_period_theory": beat_th, "inertia": inertia_z,
                          "spring_mass": m_spring, "wall_seconds": time.perf_counter() - t_start}))
        return None
    # ---- 3. dynamics: lift by a static force, release without drag
    dyn = copy.deepcopy(base)
    k_est = K[0, 0]
    relax(dyn, args.relax_seconds, force=k_est * args.lift)
    dyn.dt = args.dt
    dyn.integrator = args.integrator
    z_eq, phi_eq = z0, phi0
    dyn.bodies.force[0] = 0.0
    dyn.bodies.torque[0] = 0.0
    dyn.bodies.drag[:] = 0.0
    dyn.bodies.angular_drag[:] = 0.0
    dyn.vertex_drag[:] = 0.0
    dyn._body_A_dt = None  # the implicit matrix includes the drag
    duration = args.beats * beat_th
    steps = int(round(duration / args.dt))
    every = max(int(round(5e-3 / args.dt)), 1)  # sample every ~5 ms
    ts, zs, ps = [], [], []
    t_release = dyn.time
    t_dyn = time.perf_counter()
    for i in range(steps):
        dyn.advance()
        if i % every == every - 1:
            z, p = state(dyn)
            ts.append(dyn.time)
            zs.append(z - z_eq)
            ps.append(p - phi_eq)
    t_dyn = time.perf_counter() - t_dyn
    t = np.array(ts) - t_release
    z = np.array(zs)
    phi = np.array(ps)
    if args.save:
        np.savez(args.save, t=t, z=z, phi=phi, K=K, M=M)
    # linear two-mode prediction from the same initial state (released at rest from (z, φ) at the first sample)
    w2v, vecs = np.linalg.eig(np.linalg.solve(M, K))
    order = np.argsort(np.real(w2v))
    w_modes = np.sqrt(np.real(w2v[order]))
    vecs = np.real(vecs[:, order])
    x_init = np.array([z[0], phi[0]])
    c = np.linalg.solve(vecs, x_init)
    lin = (vecs[:, None, :] * (c * np.cos(np.outer(t - t[0], w_modes)))[None]).sum(axis=2)  # (2, T)
    amp = np.abs(z).max()
    p0 = [c[0] * vecs[0, 0], w_modes[0], 0.0, 0.0, c[1] * vecs[0, 1], w_modes[1], 0.0, 0.0, 0.0]
    popt, _ = curve_fit(two_modes, t, z, p0=p0, maxfev=20000)
    w_fit = np.sort(np.abs([popt[1], popt[5]]))
    resid = float(np.sqrt(np.mean((two_modes(t, *popt) - z) ** 2)) / amp)
    beat_fit = 2 * np.pi / (w_fit[1] - w_fit[0])

    def envelope_minima(sig):
        env = np.abs(hilbert(sig - sig.mean()))
        k = max(int(round(0.25 * beat_th / (t[1] - t[0]))), 1)  # local minima over a quarter beat
        idx = [i for i in range(k, len(env) - k) if env[i] == env[i - k:i + k + 1].min()]
        return env, [float(t[i]) for i in idx]

    env, minima_sim = envelope_minima(z)
    _, minima_lin = envelope_minima(lin[0])
    zd = np.gradient(z, t)
    pd = np.gradient(phi, t)
    e_z = 0.5 * K[0, 0] * z**2 + 0.5 * m_eff * zd**2
    e_p = 0.5 * K[1, 1] * phi**2 + 0.5 * I_eff * pd**2
    i_min = int(np.searchsorted(t, minima_sim[0])) if minima_sim else int(np.argmin(env))
    frac_torsion = float((e_p / (e_z + e_p))[i_min])
    lin_rms = float(np.sqrt(np.mean((lin[0] - z) ** 2)) / amp)
    out = {
        "vertices": int(model.topology.n_vertices), "wire_length": float(wire), "spring_mass": m_spring,
        "bob_mass": args.mass, "bob_inertia": float(inertia_z), "dt": args.dt, "integrator": args.integrator,
        "static_stretch": float(-(z0 - (pts[-1, 2] - args.bob_offset))), "static_twist": float(phi0),
        "k": float(K[0, 0]), "kappa": float(K[1, 1]), "coupling": float(K[0, 1]),
        "k_close_coiled": float(args.beta / (2 * np.pi * args.radius * args.turns * args.radius**2)),
        "kappa_close_coiled": float(args.alpha / (2 * np.pi * args.radius * args.turns)),
        "omega_theory": w_th.tolist(), "omega_fit": w_fit.tolist(),
        "beat_period_theory": float(beat_th), "beat_period_fit": float(beat_fit),
        "beat_period_rel_error": float(abs(beat_fit - beat_th) / beat_th),
        "envelope_minima_sim": minima_sim, "envelope_minima_linear_theory": minima_lin,
        "z_rms_deviation_from_linear_theory": lin_rms,
        "torsion_energy_fraction_at_min": frac_torsion, "fit_rms_rel": resid,
        "mode_decay_rates": [float(popt[3]), float(popt[7])],
        "simulated_seconds": float(duration), "steps": steps, "wall_seconds_dynamics": t_dyn,
        "ms_per_step": 1e3 * t_dyn / steps, "wall_seconds_statics": t_static,
        "wall_seconds": time.perf_counter() - t_start,
    }
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
