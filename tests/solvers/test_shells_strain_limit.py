"""Strain limiting of linearly implicit shell steps (solvers/shells/strain_limit.py)."""

import numpy as np
import pytest

from mesh_factory import icosphere, sheet
from solvers.geometry import unique_edges
from solvers.shells import MATERIAL_PRESETS
from solvers.shells.contact import ShellColliders
from solvers.shells.forces import WindField
from solvers.shells.simulation import ShellInputError, ShellSimulation
from solvers.shells.strain_limit import EdgeIncidence, limit_strain


def _edges(f):
    return unique_edges(f)[0].astype(np.int64)


def _strain(x, e, rest):
    return np.linalg.norm(x[e[:, 1]] - x[e[:, 0]], axis=1) / rest - 1.0


def _distorted_sheet(seed=0, n=9, amount=0.3):
    v, f = sheet(n, 1.0)
    e = _edges(f)
    rest = np.linalg.norm(v[e[:, 1]] - v[e[:, 0]], axis=1)
    rng = np.random.default_rng(seed)
    x = v + amount / n * rng.standard_normal(v.shape)
    masses = rng.uniform(0.5, 2.0, len(v))
    return x, e, rest, masses


def test_edges_inside_the_band_are_left_alone():
    v, f = sheet(6, 1.0)
    e = _edges(f)
    rest = np.linalg.norm(v[e[:, 1]] - v[e[:, 0]], axis=1)
    x = v * 1.04  # every edge 4 % long
    y, limited, sweeps = limit_strain(x, e, rest, np.ones(len(v)), 0.05)
    assert y is x and limited == 0 and sweeps == 0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_every_edge_ends_inside_the_band_and_momentum_is_kept(seed):
    """Stretched and squashed edges (strains of ±40 %) come back within ±10 % (up to the 2 % tolerance of the
    limit); corrections are equal and opposite along the edges: Σ mᵢ Δxᵢ = 0, and in a single sweep (the
    corrections taken at the same positions) Σ mᵢ xᵢ × Δxᵢ = 0."""
    x, e, rest, masses = _distorted_sheet(seed)
    before = np.abs(_strain(x, e, rest))
    assert before.max() > 0.3
    y, limited, sweeps = limit_strain(x, e, rest, 1.0 / masses, 0.1, max_sweeps=500)
    after = np.abs(_strain(y, e, rest))
    assert after.max() <= 0.1 * 1.02 + 1e-12
    assert limited >= np.sum(before > 0.102) and 1 <= sweeps < 500
    scale = float(np.sum(masses[:, None] * np.abs(y - x)))
    assert np.abs((masses[:, None] * (y - x)).sum(axis=0)).max() <= 1e-13 * scale
    y1, _, one = limit_strain(x, e, rest, 1.0 / masses, 0.1, max_sweeps=1)
    assert one == 1 and np.abs(y1 - x).max() > 0
    torque = (masses[:, None] * np.cross(x, y1 - x)).sum(axis=0)
    assert np.abs(torque).max() <= 1e-13 * float(np.sum(masses[:, None] * np.abs(y1 - x)))


def test_pinned_vertices_do_not_move_and_their_edges_are_shortened_from_the_free_end():
    """A chain of three edges, its first vertex pinned (zero inverse mass), stretched by 50 %: the pin stays,
    the free vertices come in until every edge is within the band."""
    x = np.c_[np.array([0.0, 0.15, 0.30, 0.45]), np.zeros(4), np.zeros(4)]
    e = np.array([[0, 1], [1, 2], [2, 3]])
    rest = np.full(3, 0.1)
    w = np.array([0.0, 1.0, 1.0, 1.0])
    y, limited, _ = limit_strain(x, e, rest, w, 0.05, max_sweeps=200, tolerance=1e-6)
    assert np.array_equal(y[0], x[0]) and limited == 3
    assert np.allclose(np.linalg.norm(np.diff(y, axis=0), axis=1), 0.105, rtol=1e-5)
    # two pinned ends: nothing can move, nothing is corrected
    pair = x[:2].copy()
    y2, limited2, _ = limit_strain(pair, e[:1], rest[:1], np.zeros(2), 0.05)
    assert y2 is pair and limited2 == 0


def test_edge_incidence_lists_the_edges_at_each_vertex():
    _, f = sheet(5, 1.0)
    e = _edges(f)
    inc = EdgeIncidence(e, 25)
    for vs in ([0], [12], [3, 7, 7, 24], []):
        expected = np.flatnonzero(np.isin(e[:, 0], vs) | np.isin(e[:, 1], vs))
        assert np.array_equal(inc.around(np.array(vs, np.int64)), expected)


def _cotton_flag(n, strain_limit):
    v, f = sheet(n, 1.0)
    x0 = np.c_[v[:, 0], np.zeros(len(v)), 1.0 - v[:, 1]]
    wind = [WindField(strength=20.0, direction=np.array([np.cos(0.5), np.sin(0.5), 0.0]), noise=0.5, seed=1)]
    sim = ShellSimulation(x0, f, material=MATERIAL_PRESETS["COTTON"], pinned=x0[:, 0] == 0.0, wind=wind,
                          frame_dt=1 / 24, substeps=2, air_damping=0.1, integrator="LINEARLY_IMPLICIT",
                          strain_limit=strain_limit)
    return sim, x0, f


def test_linearly_implicit_flag_stays_within_the_strain_limit():
    """A 16 × 16 cotton flag in a gusty wind, Linearly Implicit at 2 substeps: without the limit some substeps
    end with an edge 29 % long (measured; cotton's own strain here is a few tenths of a percent), with a
    limit of 10 % no substep ends with an edge outside 10.2 %; the pins stay put."""
    peaks = {}
    for limit in (0.0, 0.1):
        sim, x0, f = _cotton_flag(16, limit)
        e = _edges(f)
        rest = np.linalg.norm(x0[e[:, 1]] - x0[e[:, 0]], axis=1)
        worst = 0.0
        for _ in range(48):
            sim._substep()
            worst = max(worst, float(np.abs(_strain(sim.x, e, rest)).max()))
        assert np.isfinite(sim.x).all() and np.array_equal(sim.x[sim.pinned_index], x0[sim.pinned_index])
        peaks[limit] = (worst, sim.stats["strain_limited_edges"])
    assert peaks[0.0][0] > 0.2 and peaks[0.0][1] == 0
    assert peaks[0.1][0] <= 0.1 * 1.02 + 1e-9 and peaks[0.1][1] > 0


def test_linearly_implicit_drape_keeps_its_edges_within_the_limit():
    """A 20 × 20 cotton sheet dropped on a Collision sphere, Linearly Implicit at 2 substeps, 24 frames: without
    the limit the impact stretches edges by 31 % (measured), with 10 % no substep ends with an edge outside
    10.2 %; the sheet ends outside the collider's thickness either way, and the stretch of the impact is not
    held by friction: the last frame's longest edge is shorter than the worst one."""
    sv, sf = icosphere(2, 0.3)
    v, f = sheet(20, 0.9, z=0.45, centre=True)
    e = _edges(f)
    rest = np.linalg.norm(v[e[:, 1]] - v[e[:, 0]], axis=1)
    peak, final = {}, {}
    for limit in (0.0, 0.1):
        sim = ShellSimulation(v, f, material=MATERIAL_PRESETS["COTTON"], colliders=ShellColliders(sv, sf, thickness=0.02),
                              collision_thickness=0.005, friction=0.3, air_damping=0.1, frame_dt=1 / 24, substeps=2,
                              integrator="LINEARLY_IMPLICIT", strain_limit=limit)
        worst = 0.0
        for _ in range(48):
            sim._substep()
            worst = max(worst, float(np.abs(_strain(sim.x, e, rest)).max()))
        peak[limit], final[limit] = worst, float(np.abs(_strain(sim.x, e, rest)).max())
        assert np.linalg.norm(sim.x, axis=1).min() >= 0.3 * np.cos(0.2) + 0.02  # outside the collider's thickness
    assert peak[0.0] > 0.2 and peak[0.1] <= 0.1 * 1.02 + 1e-9
    assert final[0.0] < 0.5 * peak[0.0] and final[0.1] < 0.9 * peak[0.1]


def test_the_frame_whose_substeps_pulled_back_the_most_edges_is_recorded():
    """stats['peak_frame_strain_limited_edges'] is the largest number of edges the strain limit pulled back
    within one frame (all its substeps) and stats['peak_strain_limited_frame'] that frame's index from 0: a
    20 × 20 cotton sheet landing on a sphere at 2 substeps peaks at its landing, above its average."""
    sv, sf = icosphere(2, 0.3)
    v, f = sheet(20, 0.9, z=0.45, centre=True)
    sim = ShellSimulation(v, f, material=MATERIAL_PRESETS["COTTON"], colliders=ShellColliders(sv, sf, thickness=0.02),
                          collision_thickness=0.005, friction=0.3, air_damping=0.1, frame_dt=1 / 24, substeps=2,
                          integrator="LINEARLY_IMPLICIT", strain_limit=0.1)
    assert sim.stats["peak_frame_strain_limited_edges"] == 0 and sim.stats["peak_strain_limited_frame"] == -1
    per_frame = []
    for _ in range(24):
        before = sim.stats["strain_limited_edges"]
        sim.step()
        per_frame.append(sim.stats["strain_limited_edges"] - before)
    assert max(per_frame) > 0
    assert sim.stats["peak_frame_strain_limited_edges"] == max(per_frame)
    assert sim.stats["peak_strain_limited_frame"] == int(np.argmax(per_frame))  # the first frame of that count
    assert max(per_frame) > 3 * np.mean(per_frame)  # a landing, not a steady state


def test_the_limit_is_checked():
    v, f = sheet(4, 1.0)
    for bad in (-0.1, 1.0, float("nan")):
        with pytest.raises(ShellInputError):
            ShellSimulation(v, f, material=MATERIAL_PRESETS["COTTON"], integrator="LINEARLY_IMPLICIT", strain_limit=bad)


def _landing(substeps, halvings=0, **kw):
    """A 20 × 20 cotton sheet dropped on a rising sphere (animated collider), pinned at one corner that a track
    moves, with plasticity: every piece of state a retaken substep has to put back."""
    sv, sf = icosphere(2, 0.3)
    v, f = sheet(20, 0.9, z=0.45, centre=True)
    times = np.array([0.0, 2.0])
    track = np.stack([sv, sv + [0.0, 0.0, 0.1]])
    pinned = np.zeros(len(v), bool)
    pinned[0] = True
    pin_track = (times, np.stack([v[pinned], v[pinned] + [0.0, 0.0, 0.2]]))
    return ShellSimulation(v, f, material=MATERIAL_PRESETS["COTTON"], colliders=ShellColliders(sv, sf, thickness=0.02),
                           collider_track=(times, track), pinned=pinned, pin_track=pin_track,
                           collision_thickness=0.005, friction=0.3, air_damping=0.1, frame_dt=1 / 24,
                           substeps=substeps, integrator="LINEARLY_IMPLICIT", strain_limit=0.1,
                           plastic_yield_angle=0.3, plastic_rate=5.0, substep_halvings=halvings, **kw), f


def test_a_halved_substep_is_two_substeps_of_half_the_length():
    """Every substep retaken as two halves (halving forced) gives, bit for bit, the run with twice the substeps:
    the discarded try leaves nothing behind — state, counters, the linear step's lagged contacts and friction
    impulses (rescaled to the new length), the animated collider, plastic rest angles."""
    forced, f = _landing(2, halvings=1)
    forced.halving_fraction = -1.0  # halve every substep
    fine, _ = _landing(4)
    for _ in range(16):
        forced.step()
        fine.step()
        assert np.array_equal(forced.x, fine.x) and np.array_equal(forced.v, fine.v)
    assert np.array_equal(forced.rest_angles, fine.rest_angles)
    assert forced.stats["halved_substeps"] == 32
    assert forced.stats["steps"] == fine.stats["steps"] == 64
    assert forced.stats["strain_limited_edges"] == fine.stats["strain_limited_edges"]
    assert forced.stats["contacts_in_solve"] == fine.stats["contacts_in_solve"] > 0
    # and a pinned flag in a gusty wind (the gusts depend on time alone)
    forced, x0, f = _cotton_flag(10, 0.1)
    forced.substep_halvings, forced.halving_fraction = 1, -1.0
    fine, _, _ = _cotton_flag(10, 0.1)
    fine.substeps, fine.dt = 4, fine.dt / 2
    for _ in range(8):
        forced.step()
        fine.step()
    assert np.array_equal(forced.x, fine.x) and forced.stats["halved_substeps"] == 16


def test_adaptive_halving_takes_the_landing_again_and_leaves_calm_substeps_alone():
    """A 40 × 40 cotton sheet landing on a sphere at 2 substeps: its linear steps leave edges beyond the limit
    that friction then holds; halving the substeps that left more than 5 % of the edges (3 of them) keeps far
    less elastic energy in the sheet (measured over the first half second: the peak 4.1 against 27 J; its
    lowest point 5 cm further down at 0.5 s). The substeps it does not halve are those of the plain run (a
    calm hanging flag: the same bit for bit)."""
    sv, sf = icosphere(4, 0.35)
    v, f = sheet(40, 1.0, z=0.6, centre=True)
    peaks = {}
    for halvings in (0, 2):
        sim = ShellSimulation(v, f, material=MATERIAL_PRESETS["COTTON"], colliders=ShellColliders(sv, sf),
                              collision_thickness=0.005, friction=0.3, air_damping=0.1, frame_dt=1 / 24, substeps=2,
                              integrator="LINEARLY_IMPLICIT", strain_limit=0.1, substep_halvings=halvings)
        peak = 0.0
        for _ in range(12):
            sim.step()
            peak = max(peak, float(sim.energy.energy(sim.x)))
        peaks[halvings] = (peak, sim.stats["halved_substeps"], sim.x[:, 2].min())
    assert peaks[0][1] == 0 and peaks[2][1] > 0
    assert peaks[2][0] < 0.3 * peaks[0][0] and peaks[2][2] < peaks[0][2] - 0.02
    runs = []
    for halvings in (0, 2):
        sim, x0, f = _cotton_flag(12, 0.1)
        sim.substep_halvings = halvings
        sim.wind = ()
        for _ in range(12):
            sim.step()
        runs.append((sim.x.copy(), sim.stats["halved_substeps"]))
    assert runs[1][1] == 0 and np.array_equal(runs[0][0], runs[1][0])


def test_substep_halvings_is_checked():
    v, f = sheet(4, 1.0)
    with pytest.raises(ShellInputError, match="substep_halvings"):
        ShellSimulation(v, f, integrator="LINEARLY_IMPLICIT", strain_limit=0.1, substep_halvings=-1)
