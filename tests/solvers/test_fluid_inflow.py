"""Inflow / outflow of the 2D simplicial fluid (ch. 9 §4.5, Fig. 7): harmonic flux field, channel flow, Kármán street."""

import numpy as np
import pytest

from solvers.fluid.advection import loop_circulation
from solvers.fluid.surface import SurfaceFlowSimulation, SurfaceFluid, channel_mesh, strouhal_number

LENGTH, WIDTH, SPEED = 2.0, 0.5, 1.0
DISK = ((0.4, 0.004), 0.05)


def _ends(fl):
    x = fl.positions
    return np.flatnonzero(x[:, 0] < 1e-9), np.flatnonzero(x[:, 0] > LENGTH - 1e-9)


def _channel(spacing=0.04, obstacle=True, **kw):
    v, f = channel_mesh(LENGTH, WIDTH, spacing, *(DISK if obstacle else (None, 0.0)))
    fl = SurfaceFluid(v, f, **kw)
    inlet, outlet = _ends(fl)
    flux = fl.uniform_inflow_fluxes(inlet, outlet, SPEED)
    psi = fl.set_boundary_flux(flux)
    return fl, flux, psi


def test_harmonic_field_is_divergence_and_curl_free_with_the_prescribed_fluxes():
    fl, flux, psi = _channel(spacing=0.02)
    assert len(fl.hole_vertex_sets) == 1
    U = fl.inflow_fluxes
    # divergence free in every triangle (d1 d0 = 0), curl free at every interior vertex, no circulation round the disk
    assert np.abs(fl.complex.d(1) @ U).max() <= 1e-14 * np.abs(U).max()
    Lpsi = fl.laplacian @ psi
    assert np.abs(Lpsi[fl.free]).max() <= 1e-12 * np.abs(fl.star1 * U).max()
    assert abs(fl._hole_SL @ psi) <= 1e-12 * np.abs(fl.star1 * U).max()
    # the boundary fluxes are what was prescribed: outward flux of p → q is ψ_q − ψ_p
    p, q = fl._wall_pq
    assert np.abs((psi[q] - psi[p]) - flux).max() <= 1e-12
    inlet, outlet = flux < 0, flux > 0
    assert abs(flux[inlet].sum() + SPEED * WIDTH) < 1e-12 and abs(flux[outlet].sum() - SPEED * WIDTH) < 1e-12
    assert abs(flux.sum()) < 1e-15 and np.all(flux[~(inlet | outlet)] == 0)  # walls and the disk: none
    hole = fl.hole_vertex_sets[0]
    assert np.ptp(psi[hole]) < 1e-12  # the disk is a streamline
    # the same fluxes again from the reconstructed velocity (Gauss quadrature on the boundary edges)
    # on the straight outer boundary (inlet, outlet, walls); the 16-gon disk's corners tilt the interpolated
    # wall velocity (not checked there)
    back = fl.boundary_edge_fluxes(fl.velocity_at)
    outer = ~np.isin(fl.complex.edges[fl.boundary_edges], hole).any(axis=1)
    assert np.abs(back - flux)[outer].max() < 3e-3 * SPEED * fl.mean_edge  # measured 1.0e-3
    # the continuous (interpolated) field: no circulation round the disk, potential flow there (|u| ≈ 2U on top)
    th = np.linspace(0, 2 * np.pi, 801)[:-1]
    (cx, cy), r = DISK
    ring = np.stack([cx + 2.5 * r * np.cos(th), cy + 2.5 * r * np.sin(th), 0 * th], axis=1)
    assert abs(loop_circulation(ring, fl.velocity_at, n_gauss=4)) < 1e-2 * SPEED * 2 * np.pi * 2.5 * r
    # potential flow past a cylinder, U(1 + r0²/r²) above it and U(1 − r0²/r²) ahead of it (unbounded: 1.444, 1.25,
    # 0.889; the walls' images add a few %; measured 1.518, 1.300, 0.914 at h = 0.02, 1.497, 1.297, 0.914 at h = 0.01)
    u = fl.velocity_at(np.array([[cx, cy + 1.5 * r, 0.0], [cx, cy + 2 * r, 0.0], [cx - 3 * r, cy, 0.0]]))
    assert np.allclose(u[:, 0], [1.497, 1.297, 0.914], atol=0.03) and np.abs(u[:, 1]).max() < 0.01


def test_uniform_channel_stays_uniform_with_and_without_viscosity():
    for nu in (0.0, 1e-3):
        fl, flux, psi = _channel(obstacle=False, viscosity=nu)
        u0 = fl.vertex_velocities.copy()
        assert np.abs(u0 - [SPEED, 0, 0]).max() < 1e-9  # the discrete potential flow of a channel is exact
        for _ in range(24):
            fl.step(1 / 24)
        assert np.abs(fl.vertex_velocities - [SPEED, 0, 0]).max() < 1e-9, nu
        assert np.abs(fl.vorticity).max() < 1e-10
        # mass balance: the boundary fluxes never change (inflow = outflow = U·W)
        p, q = fl._wall_pq
        psi = fl.stream_function
        assert np.abs((psi[q] - psi[p]) - flux).max() < 1e-12


def test_vorticity_leaves_through_the_outlet_and_the_inlet_brings_none():
    fl, flux, _ = _channel(obstacle=False)
    x = fl.positions
    fl.set_vorticity(lambda p: 20.0 * np.exp(-((p[:, 0] - 1.2) ** 2 + p[:, 1] ** 2) / 0.08**2))
    gamma0 = fl.vorticity.sum()
    assert gamma0 > 0.3
    inlet, _ = _ends(fl)
    for i in range(36):  # 1.5 s at U = 1: the vortex (at x = 1.2) is carried out through x = 2
        fl.step(1 / 24)
        assert np.all(fl.vorticity[inlet] == 0)
        if i == 11:  # after 0.5 s: mostly still inside, moved downstream
            w = fl.vorticity
            xc = (w * x[:, 0]).sum() / w.sum()
            assert 1.55 < xc < 1.85 and w.sum() > 0.6 * gamma0, (xc, w.sum() / gamma0)
    assert abs(fl.vorticity.sum()) < 0.02 * gamma0  # measured 0.4 %
    # what is left sits in free-slip wall cells the vortex passed (their stored Ω keeps some memory): measured 5.5 %
    assert np.abs(fl.vorticity_density).max() < 0.08 * 20.0
    # the flux balance holds throughout (ψ on the boundary is fixed by the prescribed fluxes)
    p, q = fl._wall_pq
    assert np.abs((fl.stream_function[q] - fl.stream_function[p]) - flux).max() < 1e-12
    assert np.abs(fl.divergence()).max() <= 1e-14 * np.abs(fl.fluxes).max()


def test_bad_boundary_fluxes_are_refused():
    fl, flux, _ = _channel(obstacle=False)
    with pytest.raises(ValueError, match="sum to zero"):
        fl.set_boundary_flux(np.abs(flux))
    with pytest.raises(ValueError, match="one value per boundary edge"):
        fl.set_boundary_flux(flux[:-1])
    with pytest.raises(ValueError, match="holds no boundary edge"):
        fl.uniform_inflow_fluxes([0], _ends(fl)[1], 1.0)
    bad = flux.copy()
    bad[0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        fl.set_boundary_flux(bad)
    with pytest.raises(ValueError, match="boundary must be"):
        SurfaceFluid(fl.positions, fl.complex.faces, boundary="STICKY")
    fl.set_boundary_flux(None)  # removed: back to a closed, resting box
    assert np.abs(fl.fluxes).max() == 0 and not fl.open_edges.any()


def test_no_slip_channel_develops_the_poiseuille_profile():
    """boundary='NO_SLIP', ν = 0.02 m²/s (Re = U W / ν = 25): a uniform inflow becomes plane Poiseuille flow
    u = 1.5 U (1 − (2y/W)²) downstream (entrance length ≈ 0.05 Re W = 0.6 m). Measured at x = 1.5 m after 1 s
    (h = 0.04, steady by then): centreline 1.466, within 0.034 of the parabola everywhere, 0.067 at the wall
    itself (the interpolated slip of a cell-thick layer), flux 0.492 of 0.5 through the profile (trapezoid)."""
    fl, _, _ = _channel(spacing=0.04, obstacle=False, viscosity=0.02, boundary="NO_SLIP", max_rotation=1.0)
    assert len(fl.no_slip_vertices) and not np.isin(fl.no_slip_vertices, fl.outflow_vertices[
        np.abs(fl.positions[fl.outflow_vertices, 1]) < 0.5 * WIDTH - 1e-9]).any()  # open ends are not walls
    y = np.linspace(-0.5 * WIDTH, 0.5 * WIDTH, 11)
    pts = np.c_[np.full(11, 1.5), y, 0 * y]
    for _ in range(24):
        fl.step(1 / 24)
    u = fl.velocity_at(pts)
    parabola = 1.5 * SPEED * (1 - (2 * y / WIDTH) ** 2)
    assert np.abs(u[1:-1, 0] - parabola[1:-1]).max() < 0.05, u[:, 0]
    assert np.abs(u[[0, -1], 0]).max() < 0.1 and np.abs(u[:, 1]).max() < 0.01
    assert 1.42 < u[5, 0] < 1.5


def test_no_slip_wall_cells_take_the_sheet_and_keep_the_ring_circulation():
    """§4.5 bookkeeping for a sticky obstacle: the wall cells get Ω_b = (Lψ)_b (their wall pieces carry no
    circulation), the hole's wall circulation W moves into them (W → 0), so the sum over the hole's cells — the
    circulation round the ring of cells — is unchanged; the first viscous steps then shrink the wall slip."""
    fl, _, _ = _channel(spacing=0.0125, viscosity=1e-3, boundary="NO_SLIP_HOLES")
    hole = fl.hole_vertex_sets[0]
    assert set(fl.no_slip_vertices) == set(hole)  # the outer walls slip, the inlet and outlet are open
    fl.hole_circulations = [0.05]  # some circulation round the disk, W = −0.05
    omega = fl.vorticity.copy()
    ring = omega[hole].sum() - fl.wall_circulation[0]  # the circulation round the hole's ring of cells
    new = fl._no_slip_vorticity(omega)
    assert fl.wall_circulation[0] == 0.0
    assert abs(new[hole].sum() - ring) < 1e-12
    assert np.allclose(new[hole], (fl.laplacian @ fl.stream_function)[hole], atol=1e-14)
    other = np.setdiff1d(np.arange(len(omega)), hole)
    assert np.array_equal(new[other], omega[other])

    def slip():  # tangential speed half an edge off the disk, relative to the free stream
        (cx, cy), r = DISK
        th = np.linspace(0, 2 * np.pi, 64, endpoint=False)
        pts = np.stack([cx + (r + 0.5 * fl.mean_edge) * np.cos(th), cy + (r + 0.5 * fl.mean_edge) * np.sin(th),
                        0 * th], axis=1)
        u = fl.velocity_at(pts)
        return np.abs(-u[:, 0] * np.sin(th) + u[:, 1] * np.cos(th)).mean() / SPEED

    fl.hole_circulations = [0.0]
    s0 = slip()
    for _ in range(12):
        fl.step(1 / 24)
    # the boundary layer forms: measured 1.11 U → 0.59 U at h = 0.0125 (a cell-thick layer; at h = 0.025, 0.92 U → 0.76 U:
    # the wall cells' sheet reaches the flow only by diffusion, ν h / h_mesh² = 7 % of it per step there)
    assert slip() < 0.65 * s0, (s0, slip())


def test_inviscid_flow_past_the_disk_stays_irrotational():
    """Fig. 7 / §4.5: started with zero vorticity, inviscid flow past a disk stays irrotational — the loops'
    circulation is taken of the field without the precomputed harmonic part (exactly curl free), so no step
    seeds vorticity; the velocity is the potential flow at every step. (Counting the interpolated harmonic
    field's circulation instead gave |ω| up to 650 1/s after 2 s at h = 0.04, U/D = 10 1/s.)"""
    fl, _, _ = _channel(spacing=0.02, boundary="FREE_SLIP")
    u0 = fl.vertex_velocities.copy()
    for _ in range(24):
        fl.step(1 / 24)
    assert np.abs(fl.vorticity).max() < 1e-12
    assert np.abs(fl.vertex_velocities - u0).max() < 1e-12 * SPEED
    # the same field with a vortex in it: the vorticity it carries is kept (Σ Ω up to what leaves; none here yet)
    fl.set_vorticity(lambda p: 5.0 * np.exp(-((p[:, 0] - 1.0) ** 2 + (p[:, 1] - 0.1) ** 2) / 0.05**2))
    gamma0 = fl.vorticity.sum()
    for _ in range(6):
        fl.step(1 / 24)
    assert abs(fl.vorticity.sum() - gamma0) < 1e-3 * abs(gamma0)


def test_no_slip_disk_sheds_a_street_at_re_200_and_not_at_re_20():
    """Fig. 7: flow past a disk (D = 0.1 m, U = 1 m/s, 20 % blockage). Re = 200: periodic shedding, St ≈ 0.2–0.25;
    Re = 20: a steady wake. Needs 8 edges per diameter (h = 0.0125 m): vorticity enters the flow only from the
    no-slip wall, and at h = 0.025 the wall layer is too thick to separate (a steady wake at Re 200, measured).
    Measured (h = 0.0125 m, 7.5K vertices, dt = 1/24 s): St 0.269 at Re 200, probe rms 0.31 vs 0.0007 m/s at Re 20."""
    D = 2 * DISK[1]
    out = {}
    for re in (200.0, 20.0):
        fl, _, _ = _channel(spacing=0.0125, viscosity=SPEED * D / re, boundary="NO_SLIP_HOLES", max_rotation=1.0)
        probe = np.array([[DISK[0][0] + 3 * D, 0.0, 0.0]])
        sig = []
        for _ in range(72):
            fl.step(1 / 24)
            sig.append(fl.velocity_at(probe)[0, 1])
        out[re] = strouhal_number(sig[24:], 1 / 24, D, SPEED)
    assert out[200.0]["amplitude"] > 0.2 * SPEED, out
    assert 0.17 < out[200.0]["strouhal"] < 0.3, out
    assert out[20.0]["amplitude"] < 0.01 * SPEED, out


def test_strouhal_of_a_sine_and_the_dye_inlet():
    t = np.arange(200) / 24
    st = strouhal_number(0.3 * np.sin(2 * np.pi * 1.7 * t + 0.4) + 0.1, 1 / 24, 0.1, 1.0)
    assert abs(st["frequency"] - 1.7) < 0.01 and abs(st["strouhal"] - 0.17) < 0.001
    assert abs(st["amplitude"] - 0.3 / np.sqrt(2)) < 0.01
    assert strouhal_number(np.ones(50), 0.1, 1, 1)["strouhal"] == 0.0
    v, f = channel_mesh(LENGTH, WIDTH, 0.05)
    dye = np.c_[(np.floor(v[:, 1] * 20) % 2), np.zeros(len(v)), np.ones(len(v))]
    sim = SurfaceFlowSimulation(v, f, frame_dt=1 / 24, dye=dye, inflow_vertices=v[:, 0] < 1e-9,
                                outflow_vertices=v[:, 0] > LENGTH - 1e-9, inflow_speed=SPEED)
    inlet = sim.fluid.inflow_vertices
    frames = list(sim.iter_frames(12))
    assert np.array_equal(frames[-1][inlet], dye[inlet])  # the inlet keeps feeding its dye
    # a uniform stream carries the stripes straight downstream (they stay stripes in y)
    x, y = v[:, 0], v[:, 1]
    band = (np.floor(y * 20) % 2)
    mid = (x > 0.3) & (x < 1.5) & (np.abs((y * 20) % 1 - 0.5) < 0.2)
    assert np.abs(frames[-1][mid, 0] - band[mid]).max() < 0.05
    with pytest.raises(ValueError, match="inlet and outlet"):
        SurfaceFlowSimulation(v, f, inflow_speed=1.0)


def test_maccormack_dye_is_sharper_and_bounded():
    """A striped disc of dye turned a quarter turn by solid-body rotation (ω = 2 1/s, free-slip disc):
    MacCormack with clamping keeps the stripes sharper than linear semi-Lagrangian advection and makes no
    new extremes. Measured: mean error 0.281 (linear) vs 0.196 (h = 0.05); 0.247 vs 0.155 at h = 0.04."""
    from solvers.fluid.surface import disc_mesh

    v, f = disc_mesh(1.0, 0.05)
    fl = SurfaceFluid(v, f)
    fl.set_vorticity(lambda p: np.full(len(p), 2.0))
    x = fl.positions

    def stripes(angle):
        c, s = np.cos(-angle), np.sin(-angle)
        q = np.c_[c * x[:, 0] - s * x[:, 1], s * x[:, 0] + c * x[:, 1]]
        return (np.floor((q[:, 0] + 1) * 5) % 2) * (np.linalg.norm(q, axis=1) < 0.8)

    n = 38  # 38/24 s ≈ a quarter turn
    err = {}
    for scheme in ("linear", "maccormack"):
        d = stripes(0.0)
        for _ in range(n):
            d = fl.advect(d, 1 / 24, scheme=scheme)
        assert d.min() >= -1e-12 and d.max() <= 1.0 + 1e-12
        err[scheme] = np.abs(d - stripes(n / 24)).mean()
    assert err["maccormack"] < 0.75 * err["linear"], err
    # colours: three dyes in bands (cream, blue, orange, as in the Kármán scene) stay in the plane the three span —
    # the limiter scales all channels' correction by one factor, along the correction's own direction; a
    # per-channel clamp mixed channels of different dyes (a yellow streak along the Kármán wake's centre line)
    dyes = np.array([[0.95, 0.93, 0.86], [0.02, 0.12, 0.55], [0.90, 0.28, 0.02]])
    normal = np.cross(dyes[1] - dyes[0], dyes[2] - dyes[0])
    normal /= np.linalg.norm(normal)
    rgb = dyes[(np.floor((x[:, 0] + 1) * 5) % 3).astype(int)]
    for _ in range(12):
        rgb = fl.advect(rgb, 1 / 24, scheme="maccormack")
        assert np.abs((rgb - dyes[0]) @ normal).max() < 1e-12
        assert rgb.min() >= 0.02 - 1e-12 and rgb.max() <= 0.95 + 1e-12
    with pytest.raises(ValueError, match="scheme"):
        fl.advect(d, 0.1, scheme="cubic")
