"""Hot smoke in a tet domain on the circulation-preserving fluid (course notes ch. 9 §4.2, §5, Fig. 1).

:class:`SmokeSimulation` couples :class:`solvers.fluid.volume.VolumeFluid`
with two passive scalars, smoke **density** ρ and **temperature** T:

* storage: per mesh **vertex** (linear inside tets); reported at the
  **tet centroids** (:meth:`SmokeSimulation.sample_points`, the mean of the four
  vertex values) — circumcentres of boundary tets can lie outside the container;
* advection: semi-Lagrangian, the vertices are traced back with the same
  RK2 backtracking and the same reconstructed velocity as the vorticity, and
  the scalars are interpolated linearly at the departure points;
* buoyancy (a body force per unit mass, m/s²):
  ``f = (β (T − T_ambient) − α ρ) · (−g)``, evaluated at the dual vertices
  (P1 interpolation of the vertex values) and turned into face fluxes /
  vorticity through ``Ω += h C F`` (:meth:`VolumeFluid.force_fluxes`); a uniform
  ρ and T give a constant force, whose curl is zero, so a resting fluid with
  uniform density stays at rest;
* emitters: closed meshes; the vertices inside (winding number > ½, computed
  once) receive ``rate·h`` density per step and the emitter's temperature
  (``T = max(T, T_ambient + temperature)``); an emitter ``velocity`` is imposed
  as a force ``(v_emit − u)/h`` on the dual vertices inside the emitter (only
  its curl acts, like any force);
* dissipation: ``ρ, T − T_ambient ← · exp(−dissipation·h)``.

Defaults (α = 0.05 per density unit, β = 0.02 1/K, emitter at +10 K,
``g = (0, 0, −9.81)``) give hot smoke that rises from the emitter.
"""

from __future__ import annotations

import time

import numpy as np

from .tetmesh import check_closed_surface, winding_numbers
from .volume import VolumeFluid

__all__ = ["Emitter", "SmokeSimulation"]


class Emitter:
    """A smoke source: a closed triangle mesh in world space.

    Parameters
    ----------
    vertices : (n, 3) float, world space (metres).
    faces : (m, 3) int, closed (watertight), triangulated.
    rate : density units added per second inside the emitter (>= 0).
    temperature : kelvin above ambient imposed inside the emitter.
    velocity : (3,) m/s initial velocity imposed inside the emitter.
    """

    def __init__(self, vertices, faces, rate: float = 1.0, temperature: float = 10.0, velocity=(0.0, 0.0, 0.0)):
        self.vertices, self.faces = check_closed_surface(vertices, faces, "emitter")
        self.rate = float(rate)
        self.temperature = float(temperature)
        self.velocity = np.asarray(velocity, dtype=float).reshape(3)
        if not (np.isfinite(self.rate) and self.rate >= 0):
            raise ValueError("emitter rate must be a finite number >= 0")
        if not np.isfinite(self.temperature):
            raise ValueError("emitter temperature must be finite")
        if not np.all(np.isfinite(self.velocity)):
            raise ValueError("emitter velocity must be finite")

    def contains(self, points) -> np.ndarray:
        """Boolean mask ``(k,)``: points inside the emitter (winding number > ½)."""
        return np.abs(winding_numbers(points, self.vertices, self.faces)) > 0.5


class SmokeSimulation:
    """Buoyant smoke on a tet domain (ch. 9 §4 + §4.2 forces); ``step()`` advances one frame.

    Parameters
    ----------
    tetmesh : :class:`solvers.fluid.tetmesh.TetMesh` of the domain.
    emitters : sequence of :class:`Emitter`.
    viscosity : kinematic viscosity ν (m²/s).
    buoyancy_density : α, downward acceleration per density unit (m/s² / (9.81 · unit)).
    buoyancy_temperature : β, upward acceleration per kelvin (1/K, times |g|).
    ambient_temperature : T_ambient (K); the initial temperature.
    gravity : (3,) m/s².
    dissipation : 1/s, exponential decay of density and temperature excess.
    frame_dt : seconds per frame (e.g. 1/24).
    substeps : fluid steps per frame (>= 1).
    solver : linear solver of the Poisson step, ``"auto"``, ``"direct"`` or ``"cg"`` (see :class:`VolumeFluid`).
    conserve_mass : rescale the advected density each step so the total smoke mass ``Σ V_i ρ_i``
        (``V_i`` a quarter of the incident tet volumes) is exactly what it was before advection — the
        domain is closed, so only emitters and dissipation change it. Linear semi-Lagrangian
        interpolation alone loses mass (measured: 87 % in 1.5 s of heavy smoke settling in a sphere).

    Attributes
    ----------
    density, temperature : (p,) per-vertex fields.
    emitter_warnings : list of str, e.g. ``"emitter 1 is outside the domain"``.
    stats : dict, last frame's timings (s), CFL, frame index, max density.
    """

    def __init__(self, tetmesh, *, emitters=(), viscosity: float = 0.0, buoyancy_density: float = 0.05,
                 buoyancy_temperature: float = 0.02, ambient_temperature: float = 0.0,
                 gravity=(0.0, 0.0, -9.81), dissipation: float = 0.0, frame_dt: float = 1.0 / 24.0,
                 substeps: int = 1, solver: str = "auto", conserve_mass: bool = True):
        for name, val in (("buoyancy_density", buoyancy_density), ("buoyancy_temperature", buoyancy_temperature),
                          ("ambient_temperature", ambient_temperature), ("dissipation", dissipation),
                          ("frame_dt", frame_dt)):
            if not np.isfinite(val):
                raise ValueError(f"{name} must be finite")
        if dissipation < 0:
            raise ValueError("dissipation must be >= 0 (1/s)")
        if not frame_dt > 0:
            raise ValueError("frame_dt must be > 0 (s)")
        if int(substeps) < 1:
            raise ValueError("substeps must be >= 1")
        self.gravity = np.asarray(gravity, dtype=float).reshape(3)
        if not np.all(np.isfinite(self.gravity)):
            raise ValueError("gravity must be finite")
        self.mesh = tetmesh
        self.fluid = VolumeFluid(tetmesh, viscosity=viscosity, solver=solver)
        self.alpha = float(buoyancy_density)
        self.beta = float(buoyancy_temperature)
        self.ambient_temperature = float(ambient_temperature)
        self.dissipation = float(dissipation)
        self.frame_dt = float(frame_dt)
        self.substeps = int(substeps)
        cx = self.fluid.cx
        self.vertices = cx.vertices
        self.tets = cx.tets
        nv = len(self.vertices)
        self.density = np.zeros(nv)
        self.conserve_mass = bool(conserve_mass)
        self.vertex_volumes = np.bincount(self.tets.ravel(), np.repeat(self.fluid.field.tet_volumes / 4.0, 4),
                                          minlength=nv)
        self.temperature = np.full(nv, self.ambient_temperature)
        # each vertex starts in one of its tets
        self._vertex_tet = np.zeros(nv, dtype=np.int64)
        self._vertex_tet[self.tets.ravel()] = np.repeat(np.arange(len(self.tets)), 4)
        self._vertex_lam = self.fluid.locator.barycentric(self.vertices, self._vertex_tet)
        self._dual_lam = self.fluid._dual_lam
        self.emitters = list(emitters)
        self.emitter_warnings = []
        self._emit_vertex = []
        self._emit_dual = []
        lo, hi = self.vertices.min(axis=0), self.vertices.max(axis=0)
        for i, em in enumerate(self.emitters):
            if not isinstance(em, Emitter):
                raise TypeError(f"emitter {i} is not an Emitter")
            mv = em.contains(self.vertices)
            # dual vertices inside the emitter: tets whose centroid is inside
            md = em.contains(self.sample_points())
            if not mv.any():  # density and temperature are injected at vertices: nothing would be emitted
                elo, ehi = em.vertices.min(axis=0), em.vertices.max(axis=0)
                if np.any(ehi < lo) or np.any(elo > hi):
                    where = "outside the domain"
                elif md.any():
                    where = "smaller than the mesh spacing (raise the tet count or enlarge the emitter)"
                else:
                    where = "too small for the mesh resolution or outside the domain"
                self.emitter_warnings.append(f"emitter {i} is {where}: no mesh vertex inside it, so it emits nothing")
            self._emit_vertex.append(np.flatnonzero(mv))
            self._emit_dual.append(np.flatnonzero(md))
        self.frame = 0
        self.stats = {}

    # --------------------------------------------------------------- queries
    def sample_points(self) -> np.ndarray:
        """``(k, 3)`` tet centroids, where :meth:`step` reports the fields (k = number of tets)."""
        return self.vertices[self.tets].mean(axis=1)

    def sample(self, values) -> np.ndarray:
        """Per-vertex ``(p,)`` field at the sample points ``(k,)`` (mean of the 4 vertex values)."""
        return np.asarray(values)[self.tets].mean(axis=1)

    def fields(self) -> dict:
        """``{'density': (k,), 'temperature': (k,)}`` at the sample points (temperature in K, absolute)."""
        return {"density": self.sample(self.density), "temperature": self.sample(self.temperature)}

    def total_mass(self, density=None) -> float:
        """``Σ V_i ρ_i``: the smoke in the domain (density units × m³)."""
        return float(np.dot(self.vertex_volumes, self.density if density is None else density))

    def density_centroid(self) -> np.ndarray:
        """``(3,)`` density-weighted mean position (tet volumes as weights); NaN when there is no smoke."""
        d = self.sample(self.density) * self.fluid.field.tet_volumes
        s = d.sum()
        if s <= 0:
            return np.full(3, np.nan)
        return (self.sample_points() * d[:, None]).sum(axis=0) / s

    # ----------------------------------------------------------------- step
    def _substep(self, h):
        fl = self.fluid
        t0 = time.perf_counter()
        vv = fl.velocity_state()
        # scalars: semi-Lagrangian on the vertices
        _, tb, lb = fl.backtrack(self.vertices, self._vertex_tet, h, vv, self._vertex_lam)
        tt = self.tets[tb]
        rho = np.einsum("nj,nj->n", lb, self.density[tt])
        if self.conserve_mass:
            before, after = self.total_mass(self.density), self.total_mass(rho)
            if after > 0:
                rho *= before / after
        temp = np.einsum("nj,nj->n", lb, self.temperature[tt])
        if self.dissipation > 0:
            k = np.exp(-self.dissipation * h)
            rho *= k
            temp = self.ambient_temperature + (temp - self.ambient_temperature) * k
        for em, iv in zip(self.emitters, self._emit_vertex):
            if len(iv):
                rho[iv] += em.rate * h
                temp[iv] = np.maximum(temp[iv], self.ambient_temperature + em.temperature)
        self.density, self.temperature = rho, temp
        t1 = time.perf_counter()
        # buoyancy at the dual vertices
        q = len(self.tets)
        r_d = np.einsum("nj,nj->n", self._dual_lam, rho[self.tets])
        T_d = np.einsum("nj,nj->n", self._dual_lam, temp[self.tets])
        coef = self.beta * (T_d - self.ambient_temperature) - self.alpha * r_d
        force = coef[:, None] * (-self.gravity)[None, :]
        for em, idd in zip(self.emitters, self._emit_dual):
            if len(idd) and np.any(em.velocity != 0):
                u = vv.at(idd, self._dual_lam[idd])
                force[idd] += (em.velocity[None, :] - u) / h
        t2 = time.perf_counter()
        fl.step(h, dual_forces=force, velocity=vv)
        t3 = time.perf_counter()
        cfl = fl.cfl(h, vv)
        return {"scalars": t1 - t0, "buoyancy": t2 - t1, **fl.timings, "fluid": t3 - t2, "cfl": cfl}

    def step(self) -> dict:
        """Advance one frame (``substeps`` fluid steps of ``frame_dt/substeps``); returns :meth:`fields`."""
        t0 = time.perf_counter()
        h = self.frame_dt / self.substeps
        acc = {}
        cfl = 0.0
        for _ in range(self.substeps):
            st = self._substep(h)
            cfl = max(cfl, st.pop("cfl"))
            for k, v in st.items():
                acc[k] = acc.get(k, 0.0) + v
        self.frame += 1
        out = self.fields()
        self.stats = {"frame": self.frame, "seconds": time.perf_counter() - t0, "cfl": cfl,
                      "max_density": float(self.density.max()), "timings": acc}
        return out

    def iter_frames(self, n: int):
        """Yield :meth:`step` ``n`` times (frames 1..n after the initial state)."""
        for _ in range(int(n)):
            yield self.step()
