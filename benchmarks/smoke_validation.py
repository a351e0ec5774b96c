"""Validation of the simplicial fluid's 2D solver against analytic solutions (course notes ch. 9 §4–5, Fig. 9).

Usage (from the repository root)::

    python benchmarks/smoke_validation.py lamb-oseen --nu 1e-3 --t0 10 --t1 20
    python benchmarks/smoke_validation.py taylor-green --nu 0.01 --T 10
    python benchmarks/smoke_validation.py compare --T 20        # ours vs semi-Lagrangian velocity advection

Modes (the last stdout line is one JSON object):

* ``lamb-oseen`` — Γ = 1 Lamb–Oseen vortex ``ω = Γ/(4πνt) exp(−r²/(4νt))``
  initialised at ``t0`` (with ``--nu``; ``--init-nu`` sets the initial core
  when ``--nu 0``) on a disc of radius 2 with a free-slip wall
  (:func:`solvers.fluid.surface.disc_mesh`, well-centred Delaunay hex lattice,
  every ⋆1 > 0), run to ``t1``. Prints ``peak_ratio`` = ω_max(t1)/ω_max(t0)
  (analytic ``t0/t1``), ``second_moment_t0/t1`` = ∫ r² ω dA about the
  vorticity centroid (analytic ``4νΓt``), ``circulation_drift``
  = |Γ(t1) − Γ(t0)|/|Γ(t0)|, plus the analytic values, mesh size and timing;
  ``--plot PATH`` writes ω(r) at t1 (black dots: every vertex) over the
  analytic profiles at t0 (blue) and t1 (red).
* ``taylor-green`` — ψ = sin x sin y on the doubly periodic [0, 2π]² flat
  torus (intrinsic edge lengths, ``SimplicialComplex.from_periodic``),
  initialised through ψ (Ω = Lψ). Prints ``amplitude_factor`` (projection of
  ω(T) on ω(0)) and ``expected`` = exp(−2νT); ``numerical_viscosity`` is the
  extra decay rate ``−ln(A/expected)/(2T)`` attributed to the scheme (run
  ``--nu 0`` to see it alone).
* ``compare`` — two co-rotating Gaussian vortices in the free-slip disc,
  inviscid (ch. 9 Fig. 9): our circulation-preserving solver against a
  semi-Lagrangian *velocity* advection with re-projection (stable fluids,
  implemented here on the same mesh, same interpolation and backtracking).
  Prints the integrated vorticity Σ Ω and ∫|ω| dA over the interior cells
  (relative to t = 0) and the peak vorticity of both at the end; ``--plot PATH`` writes a PNG (a
  hand-written PNG encoder: matplotlib is not in the project environment)
  with the vorticity of both at the end (left: ours, right: baseline, same
  colour scale) and, below, the integrated vorticity Σ Ω of the interior
  cells (y from 0.8 to 1.05) and the peak vorticity (y from 0 to 1.05), both
  relative to t = 0, over time (red: ours, blue: baseline).

Defaults were picked so each mode meets its bar in 1–3 minutes on the
project's 2-core machine (see ``--spacing`` / ``--n`` / ``--dt``).
"""

from __future__ import annotations

import argparse
import json
import os
import struct
import sys
import time
import zlib

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from solvers.dec import periodic_triangle_grid  # noqa: E402
from solvers.fluid.advection import backtrace, interpolate_vertex_field  # noqa: E402
from solvers.fluid.surface import SurfaceFluid, disc_mesh  # noqa: E402


def _load() -> float:
    try:
        return float(os.getloadavg()[0])
    except OSError:  # pragma: no cover
        return float("nan")


# ----------------------------------------------------------------------------
# diagnostics
# ----------------------------------------------------------------------------


def vortex_moments(fluid: SurfaceFluid) -> dict:
    """Peak density, total Γ = Σ Ω and ∫ r² ω dA about the vorticity centroid."""
    om = fluid.vorticity
    p = fluid.positions[:, :2]
    g = float(om.sum())
    c = (om[:, None] * p).sum(axis=0) / g
    m2 = float((om * ((p - c) ** 2).sum(axis=1)).sum())
    return {"peak": float(fluid.vorticity_density.max()), "circulation": g, "second_moment": m2}


def lamb_oseen_vorticity(gamma: float, nu: float, t: float):
    """``ω(x) = Γ/(4πνt) exp(−r²/(4νt))`` as a function of points ``(n, 3)``."""
    def omega(x):
        r2 = x[:, 0] ** 2 + x[:, 1] ** 2
        return gamma / (4 * np.pi * nu * t) * np.exp(-r2 / (4 * nu * t))
    return omega


def run_lamb_oseen(nu: float = 1e-3, t0: float = 10.0, t1: float = 20.0, *, spacing: float = 0.04,
                   radius: float = 2.0, dt: float = 0.5, init_nu: float | None = None, update: str = "corrected",
                   plot=None):
    """Lamb–Oseen vortex on a free-slip disc; returns the JSON dict of the ``lamb-oseen`` mode."""
    start = time.perf_counter()
    v, f = disc_mesh(radius, spacing)
    fluid = SurfaceFluid(v, f, viscosity=nu, update=update)
    core_nu = nu if nu > 0 else (1e-3 if init_nu is None else init_nu)
    if init_nu is not None:
        core_nu = init_nu
    fluid.set_vorticity(lamb_oseen_vorticity(1.0, core_nu, t0))
    a = vortex_moments(fluid)
    n_steps = max(1, int(round((t1 - t0) / dt)))
    h = (t1 - t0) / n_steps
    for _ in range(n_steps):
        fluid.step(h)
    b = vortex_moments(fluid)
    if plot:
        write_profile_png(plot, fluid, lamb_oseen_vorticity(1.0, core_nu, t0),
                          lamb_oseen_vorticity(1.0, core_nu, t0 + (t1 - t0) * nu / core_nu) if nu > 0 else None)
    return {
        "peak_ratio": b["peak"] / a["peak"],
        "second_moment_t0": a["second_moment"],
        "second_moment_t1": b["second_moment"],
        "circulation_drift": abs(b["circulation"] - a["circulation"]) / abs(a["circulation"]),
        "peak_t0": a["peak"],
        "peak_t1": b["peak"],
        "analytic_peak_ratio": t0 / t1 if nu > 0 else 1.0,
        "analytic_second_moment_t1": 4 * core_nu * t0 + 4 * nu * (t1 - t0),
        "nu": nu,
        "core_nu": core_nu,
        "vertices": int(fluid.complex.n_vertices),
        "spacing": spacing,
        "dt": h,
        "steps": n_steps,
        "nonpositive_star1": fluid.n_nonpositive_star1,
        "seconds": time.perf_counter() - start,
        "load": _load(),
    }


def run_taylor_green(nu: float = 0.01, T: float = 10.0, *, n: int = 48, dt: float = 0.5, update: str = "corrected"):
    """Taylor–Green cells on the [0, 2π]² flat torus; returns the JSON dict of the ``taylor-green`` mode."""
    start = time.perf_counter()
    pos, faces, offsets, period = periodic_triangle_grid(n, n, (2 * np.pi, 2 * np.pi))
    fluid = SurfaceFluid(pos, faces, periodic=(offsets, period), viscosity=nu, update=update)
    fluid.set_stream_function(lambda x: np.sin(x[:, 0]) * np.sin(x[:, 1]))
    w0 = fluid.vorticity_density.copy()
    n_steps = max(1, int(round(T / dt)))
    for _ in range(n_steps):
        fluid.step(T / n_steps)
    w = fluid.vorticity_density
    mass = fluid.star0
    amp = float((w * w0 * mass).sum() / (w0 * w0 * mass).sum())
    expected = float(np.exp(-2 * nu * T))
    resid = float(np.sqrt(((w - amp * w0) ** 2 * mass).sum() / ((w0 ** 2) * mass).sum()))
    return {
        "amplitude_factor": amp,
        "expected": expected,
        "relative_error": abs(amp - expected) / expected,
        "numerical_viscosity": float(-np.log(amp / expected) / (2 * T)),
        "non_taylor_green_residual": resid,
        "total_vorticity": fluid.total_circulation(),
        "nu": nu,
        "T": T,
        "n": n,
        "vertices": int(fluid.complex.n_vertices),
        "dt": T / n_steps,
        "seconds": time.perf_counter() - start,
        "load": _load(),
    }


# ----------------------------------------------------------------------------
# semi-Lagrangian velocity advection baseline (stable fluids on the same mesh)
# ----------------------------------------------------------------------------


class VelocityAdvectionBaseline:
    """Semi-Lagrangian advection of per-vertex velocities, then projection (Stam's stable fluids, ch. 9 §1.2).

    Same mesh, locator, reconstruction and backtracking as :class:`SurfaceFluid`:
    each step backtracks the vertices, interpolates the velocity there, takes
    the fluxes of the advected field through the edges (trapezoid), projects
    them to the divergence-free ``U = d0 ψ`` with ``L ψ = d0ᵀ ⋆1 U`` (ψ = 0 on
    the wall) and rebuilds the vertex velocities from ``U``.
    """

    def __init__(self, fluid: SurfaceFluid):
        self.fluid = fluid
        cx = fluid.complex
        e = cx.edges
        self.edge_normals = np.cross(fluid.positions[e[:, 1]] - fluid.positions[e[:, 0]], np.array([0.0, 0.0, 1.0]))
        if np.mean(cx.orientation) < 0:  # pragma: no cover - the disc mesh is counter-clockwise
            self.edge_normals = -self.edge_normals
        self.velocity = fluid.vertex_velocities.copy()
        self.vorticity = fluid.vorticity.copy()

    def step(self, dt: float):
        fl = self.fluid
        vel = self.velocity

        def velocity_at(points):
            return fl.velocity_at(points, vertex_velocities=vel)

        foot = backtrace(fl.positions, velocity_at, dt, order=fl.rk_order, substeps=fl._substeps(dt),
                         project=fl._project)
        s, b, _, _ = fl.locator.locate(foot)
        adv = interpolate_vertex_field(vel, fl.sorted_faces, s, b)
        e = fl.complex.edges
        flux = 0.5 * np.einsum("ek,ek->e", adv[e[:, 0]] + adv[e[:, 1]], self.edge_normals)
        omega = fl.complex.d(0).T @ (fl.star1 * flux)
        psi = np.zeros(fl.complex.n_vertices)
        psi[fl.free] = fl._poisson.solve(omega[fl.free])
        self.vorticity = fl.laplacian @ psi
        self.velocity = (fl.velocity_matrix @ (fl.d0 @ psi)).reshape(-1, 3)


def two_vortices(x, sigma=0.3, d=0.5):
    """Two co-rotating Gaussian vortices (Γ = 1 each) at (±d, 0) with core radius σ."""
    out = np.zeros(len(x))
    for cx_ in (-d, d):
        r2 = (x[:, 0] - cx_) ** 2 + x[:, 1] ** 2
        out += np.exp(-r2 / sigma**2) / (np.pi * sigma**2)
    return out


def run_compare(T: float = 20.0, *, spacing: float = 0.05, dt: float = 0.5, radius: float = 2.0, plot=None,
                update: str = "corrected"):
    """Ours vs the velocity-advection baseline on merging vortices; returns the JSON dict of ``compare``."""
    start = time.perf_counter()
    v, f = disc_mesh(radius, spacing)
    ours = SurfaceFluid(v, f, viscosity=0.0, update=update)
    ours.set_vorticity(two_vortices)
    base_fluid = SurfaceFluid(v, f, viscosity=0.0)
    base_fluid.set_vorticity(two_vortices)
    base = VelocityAdvectionBaseline(base_fluid)
    area = ours.star0
    inner = ~np.isin(np.arange(len(v)), ours.boundary_vertices)

    def integrals(om):
        return float(om[inner].sum()), float(np.abs(om[inner]).sum())

    i0_ours, a0_ours = integrals(ours.vorticity)
    i0_base, a0_base = integrals(base.vorticity)
    times, abs_ours, abs_base = [0.0], [1.0], [1.0]
    int_ours, int_base, peak_ours, peak_base = [1.0], [1.0], [1.0], [1.0]
    p0_ours = float((ours.vorticity / area).max())
    p0_base = float((base.vorticity / area).max())
    n_steps = max(1, int(round(T / dt)))
    h = T / n_steps
    for k in range(n_steps):
        ours.step(h)
        base.step(h)
        times.append((k + 1) * h)
        abs_ours.append(integrals(ours.vorticity)[1] / a0_ours)
        abs_base.append(integrals(base.vorticity)[1] / a0_base)
        int_ours.append(integrals(ours.vorticity)[0] / i0_ours)
        int_base.append(integrals(base.vorticity)[0] / i0_base)
        peak_ours.append(float((ours.vorticity / area).max()) / p0_ours)
        peak_base.append(float((base.vorticity / area).max()) / p0_base)
    i1_ours, a1_ours = integrals(ours.vorticity)
    i1_base, a1_base = integrals(base.vorticity)
    out = {
        "integrated_vorticity_ours": i1_ours / i0_ours,
        "integrated_vorticity_baseline": i1_base / i0_base,
        "abs_vorticity_ours": a1_ours / a0_ours,
        "abs_vorticity_baseline": a1_base / a0_base,
        "peak_ours": float((ours.vorticity / area).max()),
        "peak_baseline": float((base.vorticity / area).max()),
        "peak_initial": float(two_vortices(v).max()),
        "total_circulation_ours": ours.total_circulation(),
        "T": T,
        "dt": h,
        "vertices": int(len(v)),
        "seconds": time.perf_counter() - start,
        "load": _load(),
        "history_t": times,
        "history_abs_ours": abs_ours,
        "history_abs_baseline": abs_base,
        "history_integrated_ours": int_ours,
        "history_integrated_baseline": int_base,
        "history_peak_ours": peak_ours,
        "history_peak_baseline": peak_base,
    }
    if plot:
        write_compare_png(plot, ours, ours.vorticity / area, base.vorticity / area, times,
                          [(int_ours, int_base, 0.8, 1.05), (peak_ours, peak_base, 0.0, 1.05)], radius)
        out["plot"] = plot
    return out


# ----------------------------------------------------------------------------
# a minimal PNG writer (no matplotlib in the environment)
# ----------------------------------------------------------------------------


def write_png(path: str, rgb: np.ndarray) -> None:
    """Write an ``(h, w, 3)`` uint8 image as PNG (zlib, filter 0)."""
    img = np.ascontiguousarray(rgb, dtype=np.uint8)
    h, w, _ = img.shape
    raw = b"".join(b"\x00" + img[y].tobytes() for y in range(h))

    def chunk(tag, data):
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
    png += chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b"")
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, "wb") as fh:
        fh.write(png)


def _colour(values, vmax):
    t = np.clip(values / vmax, 0.0, 1.0)
    # black -> red -> yellow -> white (positive vorticity)
    r = np.clip(3 * t, 0, 1)
    g = np.clip(3 * t - 1, 0, 1)
    b = np.clip(3 * t - 2, 0, 1)
    return (np.stack([r, g, b], axis=-1) * 255).astype(np.uint8)


def _field_image(fluid, density, radius, size):
    xs = np.linspace(-radius, radius, size)
    X, Y = np.meshgrid(xs, -xs)
    pts = np.stack([X.ravel(), Y.ravel(), np.zeros(X.size)], axis=1)
    s, b, _, _ = fluid.locator.locate(pts)
    val = interpolate_vertex_field(density, fluid.sorted_faces, s, b)
    val[np.hypot(pts[:, 0], pts[:, 1]) > radius] = 0.0
    return val.reshape(size, size)


def _graph(w, gh, t, ours, base, lo, hi):
    graph = np.full((gh, w, 3), 255, np.uint8)
    graph[[10, gh - 10], 10:w - 10] = 0
    graph[10:gh - 10, [10, w - 10]] = 0
    for level in np.arange(np.ceil(lo * 10), np.floor(hi * 10) + 1) / 10:  # grid lines every 0.1
        y = int(gh - 10 - (level - lo) / (hi - lo) * (gh - 20))
        graph[y, 11:w - 11:4] = 160
    t = np.asarray(t)
    for ys, col in ((ours, (200, 0, 0)), (base, (0, 0, 200))):
        tt = np.linspace(t[0], t[-1], 4 * (w - 20))
        yy = np.interp(tt, t, np.asarray(ys))
        px = (10 + (tt - t[0]) / max(t[-1] - t[0], 1e-12) * (w - 20)).astype(int).clip(10, w - 11)
        py = (gh - 10 - (np.clip(yy, lo, hi) - lo) / (hi - lo) * (gh - 20)).astype(int).clip(10, gh - 11)
        for dy in (-1, 0, 1):
            graph[(py + dy).clip(0, gh - 1), px] = col
    return graph


def write_profile_png(path, fluid, initial, final, rmax=0.8, w=640, h=360):
    """ω against r: simulated vertex values at the end (black dots), analytic initial (blue) and final (red) curves."""
    img = np.full((h, w, 3), 255, np.uint8)
    img[[10, h - 10], 10:w - 10] = 0
    img[10:h - 10, [10, w - 10]] = 0
    r = np.linalg.norm(fluid.positions[:, :2], axis=1)
    top = initial(np.zeros((1, 3)))[0] * 1.05

    def px(rr):
        return (10 + np.clip(rr / rmax, 0, 1) * (w - 21)).astype(int)

    def py(val):
        return (h - 10 - np.clip(val / top, 0, 1) * (h - 21)).astype(int)

    keep = r < rmax
    dx, dy = px(r[keep]), py(fluid.vorticity_density[keep])
    for ox in (-1, 0, 1):
        for oy in (-1, 0, 1):
            img[(dy + oy).clip(0, h - 1), (dx + ox).clip(0, w - 1)] = 0
    rs = np.linspace(0, rmax, 4 * w)
    pts = np.stack([rs, 0 * rs, 0 * rs], axis=1)
    for fn, col in ((initial, (0, 0, 220)), (final, (230, 0, 0))):
        if fn is not None:
            img[py(fn(pts)), px(rs)] = col
    write_png(path, img)


def write_compare_png(path, fluid, dens_ours, dens_base, times, graphs, radius, size=320):
    """Vorticity of ours (left) and the baseline (right) on one colour scale; below, one graph per
    ``(ours, baseline, y_min, y_max)`` over time (red: ours, blue: baseline, dotted lines every 0.1)."""
    vmax = max(dens_ours.max(), dens_base.max())
    a = _colour(_field_image(fluid, dens_ours, radius, size), vmax)
    b = _colour(_field_image(fluid, dens_base, radius, size), vmax)
    gap = np.full((size, 8, 3), 255, np.uint8)
    top = np.concatenate([a, gap, b], axis=1)
    w = top.shape[1]
    parts = [top]
    for ours, base, lo, hi in graphs:
        parts += [np.full((8, w, 3), 255, np.uint8), _graph(w, 160, times, ours, base, lo, hi)]
    write_png(path, np.concatenate(parts, axis=0))


# ----------------------------------------------------------------------------
# CLI
# ----------------------------------------------------------------------------


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="mode", required=True)
    lo = sub.add_parser("lamb-oseen")
    lo.add_argument("--nu", type=float, default=1e-3)
    lo.add_argument("--t0", type=float, default=10.0)
    lo.add_argument("--t1", type=float, default=20.0)
    lo.add_argument("--spacing", type=float, default=0.04)
    lo.add_argument("--dt", type=float, default=0.5)
    lo.add_argument("--init-nu", type=float, default=None, help="viscosity of the initial core (default: --nu, or 1e-3 if --nu 0)")
    lo.add_argument("--update", choices=["corrected", "fig6"], default="corrected")
    lo.add_argument("--plot", default=None, help="PNG of ω(r): simulated (dots) and analytic at t0 (blue) / t1 (red)")
    tg = sub.add_parser("taylor-green")
    tg.add_argument("--nu", type=float, default=0.01)
    tg.add_argument("--T", type=float, default=10.0)
    tg.add_argument("--n", type=int, default=48)
    tg.add_argument("--dt", type=float, default=0.5)
    tg.add_argument("--update", choices=["corrected", "fig6"], default="corrected")
    cp = sub.add_parser("compare")
    cp.add_argument("--T", type=float, default=20.0)
    cp.add_argument("--spacing", type=float, default=0.05)
    cp.add_argument("--dt", type=float, default=0.5)
    cp.add_argument("--plot", default=None)
    cp.add_argument("--update", choices=["corrected", "fig6"], default="corrected")
    args = ap.parse_args(argv)
    if args.mode == "lamb-oseen":
        out = run_lamb_oseen(args.nu, args.t0, args.t1, spacing=args.spacing, dt=args.dt, init_nu=args.init_nu,
                             update=args.update, plot=args.plot)
    elif args.mode == "taylor-green":
        out = run_taylor_green(args.nu, args.T, n=args.n, dt=args.dt, update=args.update)
    else:
        out = run_compare(args.T, spacing=args.spacing, dt=args.dt, plot=args.plot, update=args.update)
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    main()
