"""Material mapping of shells (E, t, ν → hinge and membrane stiffness), presets, orthotropy and the cantilever."""

import numpy as np
import pytest

from mesh_factory import grid_disk, grid_rectangle
from solvers import geometry as geo
from solvers import hinges as hg
from solvers.shells import (
    MATERIAL_PRESETS,
    CubicShellBending,
    DiscreteShellBending,
    EdgeSpringMembrane,
    ShellEnergy,
    ShellMaterial,
    StVKMembrane,
    build_shell_energy,
    edge_spring_stiffness,
    orthotropic_hinge_stiffness,
    static_solve,
)
from test_shells_bending import _rolled_sheet


def test_continuum_rigidities_and_discrete_stiffnesses():
    m = ShellMaterial(area_density=0.2, thickness=1e-3, youngs_modulus=2e9, poisson_ratio=0.25)
    D = 2e9 * 1e-9 / (12 * (1 - 0.25**2))
    assert m.bending_rigidity() == pytest.approx(D, rel=1e-15)
    assert m.stretch_rigidity() == pytest.approx(2e9 * 1e-3 / (1 - 0.25**2), rel=1e-15)
    assert m.discrete_shell_hinge_stiffness() == pytest.approx(D / 6, rel=1e-15)
    assert m.cubic_shell_hinge_stiffness() == pytest.approx(D / 3, rel=1e-15)
    r = ShellMaterial.from_rigidities(0.1, 3e-5, 2e4, 0.3)
    assert r.bending_rigidity() == pytest.approx(3e-5, rel=1e-12)
    assert r.stretch_rigidity() == pytest.approx(2e4, rel=1e-12)
    for bad in (dict(thickness=0.0), dict(poisson_ratio=0.5), dict(area_density=-1.0)):
        kw = dict(area_density=0.2, thickness=1e-3, youngs_modulus=1e6, poisson_ratio=0.3) | bad
        with pytest.raises(ValueError):
            ShellMaterial(**kw)


@pytest.mark.parametrize("model", ["DISCRETE_SHELLS", "CUBIC_SHELLS"])
@pytest.mark.parametrize("n", [11, 41])
def test_rolled_cylinder_calibration(model, n):
    """Bending energy of a unit sheet rolled to curvature κ = 1/r against ∫ ½ D κ² dA = D/(2r²)."""
    mat = MATERIAL_PRESETS["PAPER"]
    D = mat.bending_rigidity()
    r = 1 / np.pi
    v, f, x = _rolled_sheet(n, r)
    e = build_shell_energy(v, f, mat, model=model, membrane="NONE")
    ratio = e.energy(x) / (D / (2 * r**2))
    theta = np.pi / (n - 1)
    expected = (n - 2) / (n - 1) * (1.0 if model == "DISCRETE_SHELLS" else np.sinc(theta / (2 * np.pi)) ** 4)
    assert ratio == pytest.approx(expected, rel=1e-11)
    if n == 41:
        assert abs(ratio - 1) < 0.03  # → 1 under refinement (boundary hinges missing: (n−2)/(n−1))


def test_edge_spring_calibration_matches_plane_stress_dilation():
    v, f = grid_disk(5, 1.0)
    rng = np.random.default_rng(0)
    v[:, :2] += 0.03 * rng.uniform(-1, 1, (len(v), 2))
    Y, nu, eps = 4e3, 0.3, 1e-6
    k = edge_spring_stiffness(v, f, Y, nu)
    springs = EdgeSpringMembrane(v, f, k)
    area = geo.face_areas(v, f).sum()
    centre = v.mean(axis=0)
    x = centre + (v - centre) * (1 + eps)
    assert springs.energy(x) == pytest.approx((1 + nu) * Y * eps**2 * area, rel=1e-9)
    # the same as the StVK triangles of that material under dilation
    t = 1e-3
    stvk = StVKMembrane(v, f, Y * (1 - nu**2) / t, nu, t)
    assert stvk.energy(x) == pytest.approx(springs.energy(x), rel=1e-5)


def test_presets_are_physical():
    assert set(MATERIAL_PRESETS) == {"COTTON", "SILK", "PAPER", "RUBBER", "THIN_METAL"}
    volume_density = {"PAPER": 800.0, "RUBBER": 1100.0, "THIN_METAL": 2700.0}
    for name, rho in volume_density.items():
        m = MATERIAL_PRESETS[name]
        assert m.area_density / m.thickness == pytest.approx(rho, rel=0.05)
    assert MATERIAL_PRESETS["COTTON"].bending_rigidity() == pytest.approx(5e-6, rel=1e-9)
    assert MATERIAL_PRESETS["SILK"].bending_rigidity() == pytest.approx(1e-6, rel=1e-9)
    D = {k: m.bending_rigidity() for k, m in MATERIAL_PRESETS.items()}
    assert D["THIN_METAL"] > D["PAPER"] > D["COTTON"] > D["SILK"]
    for m in MATERIAL_PRESETS.values():
        # thin: membrane much stiffer than bending on a 1 cm patch (Y h²/D = 12 (h/t)² ≫ 1)
        assert m.stretch_rigidity() * 1e-4 / m.bending_rigidity() > 100
        assert 0 <= m.poisson_ratio < 0.5


@pytest.mark.parametrize("model", ["CUBIC_SHELLS", "DISCRETE_SHELLS"])
@pytest.mark.parametrize("membrane", ["SPRINGS", "STVK", "NONE"])
def test_build_shell_energy_combinations(model, membrane):
    v, f = grid_disk(4, 0.2)
    mat = MATERIAL_PRESETS["COTTON"]
    e = build_shell_energy(v, f, mat, model=model, membrane=membrane)
    x = v.copy()
    x[:, 2] = 0.3 * x[:, 0] ** 2
    bend = e.bending
    assert isinstance(bend, CubicShellBending if model == "CUBIC_SHELLS" else DiscreteShellBending)
    assert np.allclose(bend.hinge_stiffness, mat.hinge_stiffness(model))
    assert (e.membrane is None) == (membrane == "NONE")
    assert e.energy(v) < 1e-20
    assert e.energy(x) > 0 and e.rest_hessian().shape == (3 * len(v), 3 * len(v))
    with pytest.raises(ValueError):
        build_shell_energy(v, f, mat, model="HINGES")


def test_orthotropic_hinge_stiffness():
    v, f = grid_disk(4, 1.0)
    hs = hg.hinge_stencils(f, len(v))
    d = v[hs.vertices[:, 1]] - v[hs.vertices[:, 0]]
    along_y = np.abs(d[:, 0]) < 1e-12  # edges perpendicular to axis 0 = x
    along_x = np.abs(d[:, 1]) < 1e-12
    diag = ~(along_x | along_y)
    G01 = 0.7
    lam = orthotropic_hinge_stiffness(v, f, hs, np.array([1.0, 0.0, 0.0]), 10.0, 1.0, G01, 0.0)
    # an edge across axis 0 bends along axis 0: Y0-like; an edge along it: Y1-like
    assert np.allclose(lam[along_y], 10.0 / 3)
    assert np.allclose(lam[along_x], 1.0 / 3)
    assert np.allclose(lam[diag], (10 / 4 + 1 / 4 + 0.5 * (2 * G01)) / 3)
    ds = orthotropic_hinge_stiffness(v, f, hs, np.array([1.0, 0.0, 0.0]), 10.0, 1.0, G01, 0.0, model="DISCRETE_SHELLS")
    assert np.allclose(ds, lam / 2)
    # the axis is a line: flipping it changes nothing; per-face axes with mixed signs neither
    axes = np.tile([1.0, 0.0, 0.0], (len(f), 1)) * np.where(np.arange(len(f)) % 2, -1.0, 1.0)[:, None]
    assert np.allclose(orthotropic_hinge_stiffness(v, f, hs, axes, 10.0, 1.0, G01, 0.0), lam)
    # isotropy: Y0 = Y1 = E, Y01 = νE, G01 = E/(2(1+ν)) gives D/3 for every edge direction
    rng = np.random.default_rng(1)
    w = v.copy()
    w[:, :2] += 0.05 * rng.uniform(-1, 1, (len(v), 2))
    w[:, 2] = 0.2 * np.sin(2 * w[:, 0])
    E, nu, t = 3e6, 0.35, 2e-3
    D = E * t**3 / (12 * (1 - nu**2))
    for axis in (rng.normal(size=3), rng.normal(size=(len(f), 3))):
        iso = orthotropic_hinge_stiffness(w, f, None, axis, E, E, E / (2 * (1 + nu)), nu * E, thickness=t)
        assert np.allclose(iso, D / 3, rtol=1e-12)


def test_orthotropic_rolls_differ_by_the_modulus_ratio():
    n = 11
    r = 1 / np.pi
    v, f, x = _rolled_sheet(n, r)  # rolled along x: curvature along x, bending hinges along y
    xr = x[:, [1, 0, 2]]  # rolled along y instead (the same sheet, roles of x and y swapped)
    vr = v[:, [1, 0, 2]]
    fr = f[:, [0, 2, 1]]  # keep the winding after the swap
    mat = ShellMaterial(area_density=0.1, thickness=1e-3, youngs_modulus=1e6, poisson_ratio=0.0,
                        Y0=4e6, Y1=1e6, G01=5e5, Y01=0.0)
    with pytest.raises(ValueError):
        build_shell_energy(v, f, mat, membrane="NONE")  # orthotropy needs an axis
    for model in ("DISCRETE_SHELLS", "CUBIC_SHELLS"):
        e_x = build_shell_energy(v, f, mat, model=model, membrane="NONE", axis=[1.0, 0.0, 0.0]).energy(x)
        e_y = build_shell_energy(vr, fr, mat, model=model, membrane="NONE", axis=[1.0, 0.0, 0.0]).energy(xr)
        assert e_x / e_y == pytest.approx(4.0, rel=1e-12)


def _cantilever(diagonals: str):
    """L = 1, b = 0.1, 80 × 8 vertices; quads split along one diagonal or alternately by cell row."""
    nx, ny = 80, 8
    v, f = grid_rectangle(nx, ny, 1.0, 0.1)
    if diagonals == "ROWS":
        idx = np.arange(nx * ny).reshape(nx, ny)
        a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
        odd = (np.arange(ny - 1) % 2 == 1)[None, :].repeat(nx - 1, 0)
        t1 = np.where(odd[..., None], np.stack([a, b, d], -1), np.stack([a, b, c], -1)).reshape(-1, 3)
        t2 = np.where(odd[..., None], np.stack([b, c, d], -1), np.stack([a, c, d], -1)).reshape(-1, 3)
        f = np.concatenate([t1, t2])
    column = np.arange(nx).repeat(ny)
    return v, f, column, nx


@pytest.mark.parametrize("model", ["DISCRETE_SHELLS", "CUBIC_SHELLS"])
def test_cantilever_plate_tip_deflection(model):
    """E·I = 0.08333, total tip load 1e-3: beam theory P L³/(3 E I) = 4.000e-3.

    With ν = 0, D = E t³/12 = E I / b. Mirror-symmetric triangulation (diagonals alternating
    between cell rows): within 2 % (the remaining −1.4 % is the clamp discretisation: hinges
    at x_k = k h, δ = (P/EI) h³ Σ_{k=1}^{78} k² = 3.925e-3 for the discrete beam).
    On the one-diagonal grid the same mapping gives a plate ~27 % softer: hinge angles there
    couple bending and twist (test_shells_bending.py::
    test_hinge_angles_on_the_one_diagonal_grid_couple_bending_and_twist; a free strip lowers
    its energy to 4/5 by twisting), which shows as a tip that tilts across its width.
    """
    EI, b, P = 0.08333, 0.1, 1e-3
    t = 0.01
    mat = ShellMaterial(area_density=1.0, thickness=t, youngs_modulus=12 * (EI / b) / t**3, poisson_ratio=0.0)
    assert mat.bending_rigidity() * b == pytest.approx(EI, rel=1e-12)
    results = {}
    for diagonals in ("ROWS", "ONE"):
        v, f, column, nx = _cantilever(diagonals)
        fixed = column <= 1  # two rows of clamped vertices at x = 0
        tip = column == nx - 1
        load = np.zeros_like(v)
        load[tip, 2] = -P / tip.sum()
        energy = build_shell_energy(v, f, mat, model=model, membrane="SPRINGS")
        x, info = static_solve(energy, v, fixed, load, tol=1e-7, max_iter=20)
        assert info["converged"]
        results[diagonals] = (-x[tip, 2].mean(), np.ptp(x[tip, 2]) / -x[tip, 2].mean())
    h = 1 / 79
    discrete_beam = P / EI * h**3 * np.sum(np.arange(1, 79) ** 2.0)
    deflection, tilt = results["ROWS"]
    assert abs(deflection / 4.000e-3 - 1) < 0.02
    assert abs(deflection / discrete_beam - 1) < 0.01
    assert tilt < 0.01
    deflection_one, tilt_one = results["ONE"]
    assert 1.2 < deflection_one / 4.000e-3 < 1.32 and tilt_one > 0.02


def test_a_curved_paper_shell_holds_its_rest_shape():
    """Half-cylinder of paper (0.2 m, radius 6.4 cm), one edge held, no load: static equilibrium.

    The rest-consistent cubic shell stays put up to the tiny stretch its cubic term asks of the
    membrane off isometry; the literal course form (½xᵀQ̄x + cubic) relaxes every fold towards
    tan θ = sin θ̄ (θ̄ = π/10: ≈ θ̄³/2 = 0.0155 rad less), the discrete shell not at all.
    """
    n, L = 11, 0.2
    v, f, x = _rolled_sheet(n, 1 / np.pi)
    x *= L
    mat = MATERIAL_PRESETS["PAPER"]
    fixed = np.arange(n).repeat(n) == 0
    springs = EdgeSpringMembrane(x, f, mat.edge_spring_stiffness(x, f))
    moved = {}
    for name, bend in (("REST_CONSISTENT", CubicShellBending(x, f, mat.cubic_shell_hinge_stiffness())),
                       ("COURSE", CubicShellBending(x, f, mat.cubic_shell_hinge_stiffness(), plate_matrix="COURSE")),
                       ("DISCRETE", DiscreteShellBending(x, f, mat.discrete_shell_hinge_stiffness()))):
        y, info = static_solve(ShellEnergy([springs, bend]), x, fixed, tol=1e-10, max_iter=60)
        assert info["converged"]
        moved[name] = (np.abs(y - x).max() / L, np.abs(bend.hinge_angles(y) - bend.hinge_angles(x)).max())
    theta_bar = np.pi / (n - 1)
    assert moved["REST_CONSISTENT"][0] < 1e-4 and moved["REST_CONSISTENT"][1] < 1e-4 * theta_bar
    assert moved["DISCRETE"][0] < 1e-9
    assert moved["COURSE"][1] == pytest.approx(theta_bar - np.arctan(np.sin(theta_bar)), rel=0.1)
    assert moved["COURSE"][0] > 0.01


def test_static_flag_pinned_along_one_edge():
    """Cotton flag (1 m, 8 × 8) pinned along x = 0 under gravity and 20 N/m² of wind along +y.

    A single pinned row leaves the rotation about it without first-order stiffness, so the first
    Newton step is unbounded: the trust region of static_solve handles it. Tension ~20 N/m on
    Y = 1e4 N/m: strains of a few tenths of a percent; both bending models agree.
    """
    n = 8
    s = np.linspace(0, 1, n)
    a, b = np.meshgrid(s, s, indexing="ij")
    v = np.c_[a.ravel(), np.zeros(n * n), 2.0 - b.ravel()]
    idx = np.arange(n * n).reshape(n, n)
    q = np.c_[idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()]
    f = np.r_[q[:, [0, 1, 2]], q[:, [0, 2, 3]]]
    pinned = v[:, 0] < 1e-9
    mat = MATERIAL_PRESETS["COTTON"]
    area = geo.barycentric_areas(v, f)
    load = np.zeros_like(v)
    load[:, 2] = -9.81 * mat.area_density * area
    load[:, 1] = 20.0 * area
    out = []
    for model in ("CUBIC_SHELLS", "DISCRETE_SHELLS"):
        e = build_shell_energy(v, f, mat, model=model, membrane="SPRINGS")
        x, info = static_solve(e, v, pinned, load, tol=1e-9, max_iter=100)
        assert info["converged"]
        assert np.array_equal(x[pinned], v[pinned])
        strain = np.abs(geo.edge_lengths(x, e.membrane.edges) / e.membrane.rest_lengths - 1).max()
        assert 1e-4 < strain < 1e-2
        out.append(x)
    assert x[~pinned, 1].mean() > 0.3  # blown downwind
    assert np.abs(out[0] - out[1]).max() < 1e-6
