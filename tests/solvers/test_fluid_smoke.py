"""Buoyant smoke on the simplicial fluid (ch. 9 §4.2, §5): rest state, rising plume, emitters."""

import numpy as np
import pytest

from mesh_factory import icosphere
from solvers.fluid.smoke import Emitter, SmokeSimulation
from solvers.fluid.tetmesh import DomainError, tetrahedralize_box


@pytest.fixture(scope="module")
def tall_box():
    return tetrahedralize_box((0, 0, 0), (1, 1, 2), 4000)


def _sphere(radius, centre, level=2):
    V, F = icosphere(level, radius)
    return V + np.asarray(centre, float), F


def test_resting_fluid_with_uniform_density_stays_at_rest(tall_box):
    sim = SmokeSimulation(tall_box, buoyancy_density=0.5, buoyancy_temperature=0.1, ambient_temperature=293.0)
    sim.density[:] = 0.7  # uniform smoke, uniform (ambient + 5 K) temperature
    sim.temperature[:] = 298.0
    for _ in range(5):
        out = sim.step()
    assert np.abs(sim.fluid.U).max() < 1e-12  # no spurious currents (m³/s)
    assert np.abs(out["density"] - 0.7).max() < 1e-12
    assert np.abs(out["temperature"] - 298.0).max() < 1e-9


def test_hot_smoke_rises_from_the_emitter_with_defaults(tall_box):
    em = Emitter(*_sphere(0.2, (0.5, 0.5, 0.35)))
    sim = SmokeSimulation(tall_box, emitters=[em])
    assert sim.emitter_warnings == []
    first = sim.step()
    z0 = sim.density_centroid()[2]
    frames = list(sim.iter_frames(23))
    assert len(frames) == 23 and sim.frame == 24
    out = frames[-1]
    k = len(sim.sample_points())
    assert out["density"].shape == (k,) and out["temperature"].shape == (k,) and first["density"].shape == (k,)
    z1 = sim.density_centroid()[2]
    assert z1 - z0 > 0.1  # the density centroid moves up (m)
    w = sim.fluid.velocity_at(np.array([[0.5, 0.5, 0.5]]))
    assert w[0, 2] > 0.05  # the plume goes up above the emitter
    assert 0 < sim.stats["cfl"] <= 2.0
    assert sim.stats["max_density"] > 0
    assert out["temperature"].max() > 5.0


def test_emitter_velocity_pushes_the_fluid(tall_box):
    em = Emitter(*_sphere(0.25, (0.5, 0.5, 1.0)), rate=0.0, temperature=0.0, velocity=(0.6, 0.0, 0.0))
    sim = SmokeSimulation(tall_box, emitters=[em], buoyancy_temperature=0.0, buoyancy_density=0.0)
    for _ in range(3):
        sim.step()
    u = sim.fluid.velocity_at(np.array([[0.5, 0.5, 1.0]]))[0]
    assert u[0] > 0.1 and abs(u[2]) < 0.5 * u[0]


def test_dissipation_decays_density(tall_box):
    sim = SmokeSimulation(tall_box, dissipation=2.0, buoyancy_density=0.0, buoyancy_temperature=0.0)
    sim.density[:] = 1.0
    sim.step()
    assert np.allclose(sim.density, np.exp(-2.0 / 24.0), rtol=1e-12)


def test_emitter_outside_the_domain_is_reported_by_index(tall_box):
    inside = Emitter(*_sphere(0.2, (0.5, 0.5, 0.4)))
    outside = Emitter(*_sphere(0.2, (5.0, 0.5, 0.4)))
    sim = SmokeSimulation(tall_box, emitters=[inside, outside])
    assert len(sim.emitter_warnings) == 1 and sim.emitter_warnings[0].startswith("emitter 1 ")
    assert "outside the domain" in sim.emitter_warnings[0]


def test_an_emitter_between_vertices_is_reported(tall_box):
    """A tiny emitter around a tet centroid holds no vertex, so it would emit nothing: say so."""
    sim0 = SmokeSimulation(tall_box)
    c = sim0.sample_points()[len(sim0.sample_points()) // 2]
    tiny = Emitter(*_sphere(0.01, c))
    sim = SmokeSimulation(tall_box, emitters=[tiny])
    assert len(sim.emitter_warnings) == 1 and "smaller than the mesh spacing" in sim.emitter_warnings[0]
    sim.step()
    assert sim.total_mass() == 0.0


def test_bad_inputs_are_refused(tall_box):
    V, F = _sphere(0.2, (0.5, 0.5, 0.4))
    with pytest.raises(DomainError, match="not watertight"):
        Emitter(V, F[2:])
    with pytest.raises(ValueError):
        SmokeSimulation(tall_box, frame_dt=0.0)
    with pytest.raises(ValueError):
        SmokeSimulation(tall_box, substeps=0)
    with pytest.raises(ValueError):
        SmokeSimulation(tall_box, viscosity=-1.0)


def test_settling_smoke_keeps_its_mass(tall_box):
    """Heavy smoke falling in a closed box: the mass-corrected advection keeps Σ V ρ (to 1e-12); plain linear
    semi-Lagrangian interpolation loses some of it at the walls."""
    masses = {}
    for conserve in (True, False):
        sim = SmokeSimulation(tall_box, buoyancy_density=2.0, buoyancy_temperature=0.0, conserve_mass=conserve)
        p = sim.vertices
        sim.density[:] = np.exp(-np.sum((p - [0.5, 0.5, 1.4]) ** 2, axis=1) / 0.05)
        m0 = sim.total_mass()
        for _ in range(24):
            sim.step()
        masses[conserve] = sim.total_mass() / m0
        assert np.all(sim.density >= 0)
        assert sim.density_centroid()[2] < 1.3  # it sinks
    assert masses[True] == pytest.approx(1.0, abs=1e-12)
    assert masses[False] < 0.999
