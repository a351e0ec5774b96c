"""Kelvin's theorem checked independently of the update formula (ch. 9 §3–4): a material loop in 3D.

A closed loop of 400 points is carried forward by the solver's own reconstructed velocity (RK4, 4
sub-steps per fluid step, the field frozen over the step as in the backtracking), and its circulation
is measured by 4-point Gauss quadrature per segment of the interpolated velocity — nothing of the
dual-loop update is used. In an inviscid flow it must stay constant up to discretisation error, and
that error must shrink under refinement — in 3D on BCC boxes and in 2D on discs (the single-resolution 2D
check is ``test_fluid_surface.py::test_kelvin_material_loop_conserved_inviscid``).
"""

import numpy as np

from solvers.fluid.advection import backtrace, loop_circulation
from solvers.fluid.tetmesh import tetrahedralize_box
from solvers.fluid.volume import VolumeFluid


def swirl(p):
    """Two crossed cellular flows in the unit box: divergence free, tangent to the walls, not a steady Euler flow."""
    x, y, z = (np.pi * p[:, k] for k in range(3))
    return np.stack([np.sin(x) * np.cos(y),
                     -np.cos(x) * np.sin(y) + 0.6 * np.sin(y) * np.cos(z),
                     -0.6 * np.cos(y) * np.sin(z)], axis=1)


def material_loop(n=400):
    """A slightly tilted circle of radius 0.22 round the box centre (it encloses the strong ω_z of the first cell)."""
    th = np.linspace(0, 2 * np.pi, n + 1)[:-1]
    e1 = np.array([1.0, 0.0, 0.15])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross([0.1, 0.05, 1.0], e1)
    e2 /= np.linalg.norm(e2)
    return 0.5 + 0.22 * (np.cos(th)[:, None] * e1 + np.sin(th)[:, None] * e2)


def _drift(target_tets, steps=10, dt=0.05, **options):
    fl = VolumeFluid(tetrahedralize_box((0, 0, 0), (1, 1, 1), target_tets), **options)
    fl.set_velocity_function(swirl)
    loop = material_loop()

    def velocity(p):
        return fl.velocity_at(p)

    c0 = loop_circulation(loop, velocity, n_gauss=4)
    for _ in range(steps):
        loop = backtrace(loop, velocity, -dt, order=4, substeps=4)  # forward in time through this step's field
        fl.step(dt)
    c1 = loop_circulation(loop, velocity, n_gauss=4)
    moved = np.abs(loop - material_loop()).max()
    longest = np.linalg.norm(np.roll(loop, -1, axis=0) - loop, axis=1).max()
    return (c1 - c0) / c0, c0, moved, longest, len(fl.cx.tets)


def test_material_loop_circulation_is_conserved_and_converges_in_3d():
    """Measured (t = 0.5 s, |u| ≤ 1.2 m/s, the loop moves 0.28–0.29 m): relative drift +2.6 % on 2 160 tets,
    +0.60 % on 10 800, +0.30 % on 37 800 (not run here: 30 s) — first to second order in the edge length."""
    coarse, c0c, moved, longest, n1 = _drift(3000)
    fine, c0f, moved_f, longest_f, n2 = _drift(12000)
    exact = loop_circulation(material_loop(), swirl, n_gauss=4)  # 0.7567
    assert abs(c0f - exact) < 0.03 * exact and abs(c0c - exact) < 0.08 * exact  # the reconstruction itself
    assert moved > 0.2 and moved_f > 0.2  # the loop was really carried (and deformed) by the flow
    assert longest < 0.02 and longest_f < 0.02  # still finely resolved: the quadrature measures the loop
    assert abs(coarse) < 0.04, (coarse, n1)
    assert abs(fine) < 0.01, (fine, n2)
    assert abs(fine) < 0.4 * abs(coarse)  # converges under refinement (measured ratio 0.23)


def test_material_loop_circulation_converges_in_2d():
    """The 2D counterpart (two Gaussian vortices on a free-slip disc, a 400-point ellipse, 10 steps of 0.1 s):
    relative drift measured 1.2e-3 (h = 0.1), 4.8e-4 (h = 0.05), 1.3e-4 (h = 0.025, not run here)."""
    from solvers.fluid.surface import SurfaceFluid, disc_mesh

    def omega(x):
        return sum(4.0 * np.exp(-((x[:, 0] - cx) ** 2 + (x[:, 1] - cy) ** 2) / 0.25**2)
                   for cx, cy in ((0.25, 0.0), (-0.25, 0.05)))

    drift = []
    th = np.linspace(0, 2 * np.pi, 401)[:-1]
    for h in (0.1, 0.05):
        fl = SurfaceFluid(*disc_mesh(1.0, h))
        fl.set_vorticity(omega)
        loop = np.stack([0.05 + 0.45 * np.cos(th), 0.4 * np.sin(th), 0 * th], axis=1)
        c0 = loop_circulation(loop, fl.velocity_at, n_gauss=6)
        for _ in range(10):
            loop = backtrace(loop, fl.velocity_at, -0.1, order=4, substeps=4)
            fl.step(0.1)
        drift.append(abs(loop_circulation(loop, fl.velocity_at, n_gauss=6) - c0) / abs(c0))
    assert drift[0] < 3e-3 and drift[1] < 1e-3, drift
    assert drift[1] < 0.6 * drift[0], drift  # measured ratio 0.40
