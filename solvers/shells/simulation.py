"""Dynamics of discrete shells and cubic shells (course notes ch. 4 §4–5, ch. 5 §6, ch. 12).

:class:`ShellSimulation` is the stateful solver behind the DDG Shell bake: it validates everything in
its constructor, keeps the factorised Jacobian, and exposes :meth:`~ShellSimulation.step` (one frame of
``substeps`` inner steps) and :meth:`~ShellSimulation.iter_frames`.

Per inner step of length ``h = frame_dt / substeps`` (state ``x, v, a`` at time ``t``):

1. prescribed motion at ``t + h``: pinned vertices on their track (linear interpolation of
   ``pin_track``), colliders on theirs (``collider_track``);
2. external forces ``M g`` and wind (:class:`~.forces.WindField`, evaluated at the step's start);
3. the integrator (:mod:`.integrators`): Newmark β = ¼, γ = ½ (ch. 4 §4) solved by inexact Newton with
   the constant prefactored Jacobian (ch. 5 §6.2), explicit Newmark (β = 0), or backward Euler. Air
   damping ``−c_air m_i v_i`` and hinge Rayleigh damping ``−c θ̇ ∇θ`` (ch. 4 §4) are implicit;
4. contact (:mod:`.contact`): ground plane, collider meshes, optionally self-collision — push-out to
   the thickness with an inelastic Coulomb-frictional projection of velocity and acceleration;
5. plasticity (ch. 4 §5): where ``|θ − θ̄| > plastic_yield_angle`` the rest angle moves toward ``θ``,
   ``θ̄ ← θ̄ + min(1, plastic_rate h) (θ − θ̄ − yield · sign(θ − θ̄))`` (``set_rest_angles``), so creases
   stay after release;
6. NaN/∞ anywhere stops the simulation with :class:`ShellSimulationError` (the state stays at the last
   good step, so a bake keeps its frames).

Momenta (ch. 5 §8): with no gravity, wind, pins, contact or damping the elastic forces are rigid-motion
invariant, Newmark conserves linear momentum exactly (after the first Newton iteration already) and,
for linear forces (plates with the IBM), energy and angular momentum too.

Times: ``time`` starts at 0 with the initial state; ``pin_track`` and ``collider_track`` times are
seconds on that clock. SI units throughout (m, s, kg, N).
"""

from __future__ import annotations

import numpy as np

from .contact import SelfCollision, ShellColliders, apply_contact_response, ground_contacts
from .forces import WindField, isotropic_damping_matrix, lumped_masses, wind_forces
from .integrators import ImplicitSolver, predict, scheme_coefficients

__all__ = ["ShellSimulation", "ShellInputError", "ShellSimulationError", "interpolate_track"]

MODELS = ("CUBIC_SHELLS", "DISCRETE_SHELLS")
MEMBRANES = ("SPRINGS", "STVK", "NONE")
JACOBIANS = ("CONSTANT", "EXACT")


class ShellInputError(ValueError):
    """Bad input to a shell simulation; the message is a sentence for the user."""


class ShellSimulationError(RuntimeError):
    """The simulation became unstable (NaN or infinite values); the state is the last good step."""


def interpolate_track(times: np.ndarray, positions: np.ndarray, t: float) -> np.ndarray:
    """Positions ``(k, 3)`` at time ``t`` by linear interpolation of ``positions`` ``(F, k, 3)`` at ``times``
    ``(F,)`` (held constant before the first and after the last time)."""
    if len(times) == 1 or t <= times[0]:
        return positions[0].copy()
    if t >= times[-1]:
        return positions[-1].copy()
    j = int(np.searchsorted(times, t, side="right")) - 1
    w = (t - times[j]) / (times[j + 1] - times[j])
    return (1.0 - w) * positions[j] + w * positions[j + 1]


def _array(value, shape, name, dtype=float):
    try:
        a = np.array(value, dtype=dtype)
    except (TypeError, ValueError):
        raise ShellInputError(f"{name} must be a numeric array of shape {shape}") from None
    if a.shape != shape:
        raise ShellInputError(f"{name} must have shape {shape}, not {a.shape}")
    if dtype is float and not np.isfinite(a).all():
        raise ShellInputError(f"{name} has NaN or infinite values")
    return a


def _number(value, name, minimum=None, strictly=False):
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ShellInputError(f"{name} must be a number") from None
    if not np.isfinite(x):
        raise ShellInputError(f"{name} must be finite")
    if minimum is not None and (x < minimum or (strictly and x == minimum)):
        raise ShellInputError(f"{name} must be {'greater than' if strictly else 'at least'} {minimum}")
    return x


def _track(track, k, name):
    if track is None:
        return None
    try:
        times, positions = track
    except (TypeError, ValueError):
        raise ShellInputError(f"{name} must be a pair (times, positions)") from None
    times = np.asarray(times, float).reshape(-1)
    positions = np.asarray(positions, float)
    F = len(times)
    if F == 0:
        raise ShellInputError(f"{name} needs at least one time")
    if positions.shape != (F, k, 3):
        raise ShellInputError(f"{name} positions must have shape ({F}, {k}, 3), not {positions.shape}")
    if not (np.isfinite(times).all() and np.isfinite(positions).all()):
        raise ShellInputError(f"{name} has NaN or infinite values")
    if F > 1 and not np.all(np.diff(times) > 0):
        raise ShellInputError(f"{name} times must be strictly increasing")
    return times, positions


def _bending_term(energy):
    terms = getattr(energy, "terms", None)
    for term in ([energy] if terms is None else list(terms)):
        if hasattr(term, "hinge_angle_gradients") and hasattr(term, "set_rest_angles"):
            return term
    return None


class ShellSimulation:
    """A shell (cloth, paper, a hat, a can) moving under gravity, wind, pins and contact.

    Parameters
    ----------
    rest_vertices : ``(n, 3)`` m, the rest (stress-free) shape — curved for a shell.
    faces : ``(m, 3)`` int triangles.
    initial_vertices, initial_velocities : ``(n, 3)`` m, m/s; default the rest shape at rest.
    model : ``'CUBIC_SHELLS'`` (isometric bending model, ch. 5) or ``'DISCRETE_SHELLS'`` (nonlinear hinge,
        ch. 4 eq. 2).
    material : a :class:`~.materials.ShellMaterial` (``area_density`` kg/m² gives the lumped masses).
    membrane : ``'SPRINGS'``, ``'STVK'`` or ``'NONE'`` (bending only).
    material_axis : ``(3,)`` or per face ``(m, 3)`` first material direction (orthotropy), or ``None``.
    pinned : ``(n,)`` bool; ``pin_track`` ``(times (F,), positions (F, k, 3))`` for the ``k`` pinned
        vertices in index order (``None``: they stay where they start).
    gravity : ``(3,)`` m/s². ``air_damping`` 1/s (force ``−c m_i v_i``; 0 = exact free fall).
    bending_damping : Rayleigh hinge damping ``c`` in N·m·s (force ``−c θ̇ ∇θ``, ch. 4 §4).
    wind : sequence of :class:`~.forces.WindField`.
    colliders : :class:`~.contact.ShellColliders` or ``None``; ``collider_track`` ``(times (F,),
        positions (F, V, 3))`` of its input vertices for animated colliders.
    ground_height : z (m) of a ground plane or ``None``.
    collision_thickness : m, the sheet's half thickness kept from colliders (and ``thickness`` of
        self-contact); ``friction`` Coulomb coefficient (ground, and colliders without their own).
    self_collision : vertex–triangle self-contact (:class:`~.contact.SelfCollision`).
    plastic_yield_angle : rad or ``None`` (no plasticity); ``plastic_rate`` 1/s.
    integrator : ``'NEWMARK'`` (β = ¼, γ = ½), ``'EXPLICIT'`` (β = 0, γ = ½), ``'BACKWARD_EULER'``.
    jacobian : ``'CONSTANT'`` (inexact Newton, prefactored, exact fallback on stalls) or ``'EXACT'``.
    frame_dt : s per frame; ``substeps`` inner steps per frame.
    newton_tol : Newton stops when ``max|Δx| ≤ newton_tol × L`` (``L`` the rest bounding-box diagonal).
    max_newton : iterations per step.
    stall_ratio : the constant-Jacobian iteration refactorises when ``‖G_k‖ > stall_ratio ‖G_{k−1}‖``.
    energy : optional prebuilt energy (``.gradient``, ``.hessian``, ``.rest_hessian``, ``.energy``) used
        instead of ``build_shell_energy`` (tests, custom models).

    Attributes
    ----------
    x, v, a : ``(n, 3)`` state; ``time`` s; ``masses`` ``(n,)`` kg; ``stats`` dict of counters.
    """

    def __init__(self, rest_vertices, faces, *, initial_vertices=None, initial_velocities=None,
                 model="CUBIC_SHELLS", material=None, membrane="SPRINGS", material_axis=None,
                 pinned=None, pin_track=None, gravity=(0.0, 0.0, -9.81), air_damping=0.0,
                 bending_damping=0.0, wind=(), colliders=None, collider_track=None, ground_height=None,
                 collision_thickness=0.002, friction=0.3, self_collision=False,
                 plastic_yield_angle=None, plastic_rate=0.0, integrator="NEWMARK", jacobian="CONSTANT",
                 frame_dt=1.0 / 24.0, substeps=1, newton_tol=1e-8, max_newton=20, energy=None,
                 stall_ratio=0.9):
        # --- mesh ---------------------------------------------------------------------------
        try:
            rest = np.array(rest_vertices, float)
            tri = np.array(faces)
        except (TypeError, ValueError):
            raise ShellInputError("the mesh must be numeric arrays of vertices (n, 3) and triangles (m, 3)") from None
        if rest.ndim != 2 or rest.shape[1] != 3 or len(rest) < 3:
            raise ShellInputError("the rest vertices must be an (n, 3) array with at least 3 vertices")
        if not np.isfinite(rest).all():
            raise ShellInputError("the rest shape has NaN or infinite coordinates")
        if tri.ndim != 2 or tri.shape[1] != 3 or len(tri) == 0:
            raise ShellInputError("the faces must be an (m, 3) array of triangles (triangulate n-gons first)")
        if not np.issubdtype(tri.dtype, np.integer):
            if not np.all(np.isfinite(tri)) or not np.all(tri == np.round(tri)):
                raise ShellInputError("face indices must be integers")
        tri = tri.astype(np.int64)
        n = len(rest)
        if tri.min() < 0 or tri.max() >= n:
            raise ShellInputError("faces refer to vertices that do not exist")
        if np.any((tri[:, 0] == tri[:, 1]) | (tri[:, 1] == tri[:, 2]) | (tri[:, 0] == tri[:, 2])):
            raise ShellInputError("some faces repeat a vertex (degenerate triangles)")
        area = 0.5 * np.linalg.norm(np.cross(rest[tri[:, 1]] - rest[tri[:, 0]], rest[tri[:, 2]] - rest[tri[:, 0]]), axis=1)
        extent = float(np.linalg.norm(rest.max(axis=0) - rest.min(axis=0)))
        if extent == 0.0:
            raise ShellInputError("the rest shape has zero size")
        if np.any(area <= 1e-14 * extent ** 2):
            raise ShellInputError(f"{int(np.sum(area <= 1e-14 * extent ** 2))} faces have zero area in the rest shape")
        self.rest_vertices = rest
        self.faces = tri
        self.n = n
        self.length_scale = extent

        # --- options ------------------------------------------------------------------------
        if model not in MODELS:
            raise ShellInputError(f"model must be one of {', '.join(MODELS)}")
        if membrane not in MEMBRANES:
            raise ShellInputError(f"membrane must be one of {', '.join(MEMBRANES)}")
        if jacobian not in JACOBIANS:
            raise ShellInputError(f"jacobian must be one of {', '.join(JACOBIANS)}")
        try:
            self.c_x, self.c_v = scheme_coefficients(integrator)
        except ValueError as exc:
            raise ShellInputError(str(exc)) from None
        self.model, self.membrane, self.integrator, self.jacobian = model, membrane, integrator, jacobian
        self.frame_dt = _number(frame_dt, "frame_dt", 0.0, strictly=True)
        try:
            substeps_int = int(substeps)
        except (TypeError, ValueError):
            raise ShellInputError("substeps must be a whole number") from None
        if substeps_int < 1 or substeps_int != substeps:
            raise ShellInputError("substeps must be a whole number of at least 1")
        self.substeps = substeps_int
        self.dt = self.frame_dt / self.substeps
        self.gravity = _array(gravity, (3,), "gravity")
        self.air_damping = _number(air_damping, "air_damping", 0.0)
        self.bending_damping = _number(bending_damping, "bending_damping", 0.0)
        self.collision_thickness = _number(collision_thickness, "collision_thickness", 0.0)
        self.friction = _number(friction, "friction", 0.0)
        self.newton_tol = _number(newton_tol, "newton_tol", 0.0, strictly=True)
        self.max_newton = int(_number(max_newton, "max_newton", 1))
        self.ground_height = None if ground_height is None else _number(ground_height, "ground_height")
        self.plastic_yield_angle = None if plastic_yield_angle is None else _number(
            plastic_yield_angle, "plastic_yield_angle", 0.0)
        self.plastic_rate = _number(plastic_rate, "plastic_rate", 0.0)
        wind = tuple(wind or ())
        if not all(isinstance(w, WindField) for w in wind):
            raise ShellInputError("wind must be a sequence of WindField")
        self.wind = wind
        if colliders is not None and not isinstance(colliders, ShellColliders):
            raise ShellInputError("colliders must be a ShellColliders or None")
        self.colliders = colliders
        self.collider_track = _track(collider_track, colliders.n_input_vertices, "collider_track") \
            if (colliders is not None and collider_track is not None) else None
        if collider_track is not None and colliders is None:
            raise ShellInputError("collider_track needs colliders")

        # --- state --------------------------------------------------------------------------
        self.x = rest.copy() if initial_vertices is None else _array(initial_vertices, (n, 3), "initial_vertices")
        self.v = np.zeros((n, 3)) if initial_velocities is None else _array(initial_velocities, (n, 3), "initial_velocities")
        self.pinned = np.zeros(n, bool) if pinned is None else _array(pinned, (n,), "pinned", dtype=bool)
        self.free = ~self.pinned
        self.pinned_index = np.flatnonzero(self.pinned)
        self.pin_track = _track(pin_track, len(self.pinned_index), "pin_track") if pin_track is not None else None
        self.pin_rest = self.x[self.pinned_index].copy()
        if self.pin_track is not None:
            self.x[self.pinned_index] = interpolate_track(*self.pin_track, 0.0)

        # --- material and energy --------------------------------------------------------------
        if material is None:
            raise ShellInputError("a material is needed (area density, thickness, Young's modulus)")
        density = getattr(material, "area_density", None)
        if density is None:
            raise ShellInputError("the material has no area density")
        density = _number(density, "the material's area density", 0.0, strictly=True)
        self.material = material
        self.masses = lumped_masses(rest, tri, density)
        loose = self.masses <= 0
        if loose.any():
            raise ShellInputError(f"{int(loose.sum())} vertices belong to no face (loose vertices have no mass); "
                                  "delete them first")
        if energy is None:
            try:
                from .materials import build_shell_energy
            except ImportError as exc:  # pragma: no cover - until the energies exist
                raise ShellInputError(f"the shell energies are not available: {exc}") from None
            axis = None if material_axis is None else np.asarray(material_axis, float)
            if axis is not None and axis.shape not in ((3,), (len(tri), 3)):
                raise ShellInputError(f"material_axis must be (3,) or ({len(tri)}, 3)")
            if axis is not None and not np.isfinite(axis).all():
                raise ShellInputError("material_axis has NaN or infinite values")
            energy = build_shell_energy(rest, tri, material, model=model, membrane=membrane, axis=axis)
        self.energy = energy
        self.bending = _bending_term(energy)
        if self.bending_damping > 0 and self.bending is None:
            raise ShellInputError("bending damping needs a bending energy with hinges")
        if self.plastic_yield_angle is not None and self.bending is None:
            raise ShellInputError("plasticity needs a bending energy with hinges")

        # --- solver ---------------------------------------------------------------------------
        self.warnings: list[str] = []  # sentences for the user about accepted but doubtful input
        if integrator == "EXPLICIT" and self.solver_hint_unstable(density):
            self.warnings.append("the explicit integrator needs small steps for this material; "
                                 "use more substeps (or NEWMARK) if the bake stops with an instability")
        self.a = np.zeros((n, 3))
        self.time = 0.0
        self.stats = {"steps": 0, "frames": 0, "newton_iterations": 0, "max_newton_iterations": 0,
                      "jacobian_refactorisations": 0, "unconverged_steps": 0, "collisions_resolved": 0,
                      "ground_contacts": 0, "self_collisions_resolved": 0, "plastic_hinges": 0}
        rest_damping = None
        if self.bending is not None and self.bending_damping > 0:
            _, g, ids = self.bending.hinge_angle_gradients(rest)
            rest_damping = isotropic_damping_matrix(self.bending_damping, g, ids, n)
        self.solver = None
        if integrator != "EXPLICIT":
            order = None  # SuperLU's own orderings (measured as fast as nested dissection here)
            self.solver = ImplicitSolver(
                energy, self.masses, self.free, self.dt, self.c_x, self.c_v, air_damping=self.air_damping,
                bending=self.bending, bending_damping=self.bending_damping, rest_damping=rest_damping,
                jacobian=jacobian, order=order, length_scale=extent, newton_tol=self.newton_tol,
                max_newton=self.max_newton, stall_ratio=stall_ratio, rest_vertices=rest)
        self.self_collision = SelfCollision(rest, tri, np.where(self.free, 1.0 / self.masses, 0.0),
                                            self.collision_thickness) if self_collision else None
        # initial acceleration a_0 = M⁻¹ f(x_0, v_0, 0) (Newmark needs it)
        self.a = self._accelerations(self.x, self.v, self._external(self.x, self.v, 0.0))
        if not np.isfinite(self.a).all():
            raise ShellInputError("the initial forces are not finite (check the material and the initial shape)")

    # --- helpers ---------------------------------------------------------------------------------
    def solver_hint_unstable(self, density) -> bool:
        """Whether an explicit step ``dt`` is beyond the stable limit ``≈ 2/ω_max`` of the edge springs
        (a rough estimate from the stiffest spring and the lightest vertex)."""
        terms = getattr(self.energy, "terms", [self.energy])
        k = max((float(np.max(t.stiffness)) for t in terms if hasattr(t, "rest_lengths") and hasattr(t, "stiffness")),
                default=0.0)
        if k == 0.0:
            return False
        omega = np.sqrt(8.0 * k / float(self.masses.min()))  # 2 vertices, 2k per spring, several springs
        return self.dt * omega > 2.0
    def _external(self, x, v, t):
        f = self.masses[:, None] * self.gravity
        if self.wind:
            f = f + wind_forces(self.wind, t, x, self.faces, v)
        return f

    def _forces(self, x, v, external):
        from .forces import bending_damping_forces

        f = external - np.asarray(self.energy.gradient(x), float).reshape(-1, 3)
        if self.air_damping:
            f = f - self.air_damping * self.masses[:, None] * v
        if self.bending is not None and self.bending_damping > 0:
            _, g, ids = self.bending.hinge_angle_gradients(x)
            f = f + bending_damping_forces(self.bending_damping, g, ids, v)[0]
        return f

    def _accelerations(self, x, v, external):
        a = self._forces(x, v, external) / self.masses[:, None]
        a[self.pinned] = 0.0
        return a

    def pinned_positions(self, t: float) -> np.ndarray:
        """Positions ``(k, 3)`` of the pinned vertices at time ``t``."""
        if self.pin_track is None:
            return self.pin_rest
        return interpolate_track(*self.pin_track, t)

    @property
    def rest_angles(self):
        """The bending term's rest dihedral angles ``θ̄`` ``(h,)`` rad (``None`` without hinges)."""
        return None if self.bending is None else np.array(self.bending.rest_angles, float)

    def set_rest_angles(self, theta_bar) -> None:
        """Set the rest angles ``θ̄`` ``(h,)`` (e.g. carry a crease over from another simulation)."""
        if self.bending is None:
            raise ShellInputError("this energy has no hinges")
        self.bending.set_rest_angles(np.asarray(theta_bar, float))

    # --- stepping --------------------------------------------------------------------------------
    def _substep(self):
        h = self.dt
        t1 = self.time + h
        x0, v0, a0 = self.x, self.v, self.a
        pin_now = self.pinned_positions(t1)
        v_pinned = np.zeros_like(x0)
        v_pinned[self.pinned_index] = (pin_now - x0[self.pinned_index]) / h
        colliders = self.colliders
        if colliders is not None and self.collider_track is not None:
            colliders.set_vertices(interpolate_track(*self.collider_track, t1))
        external = self._external(x0, v0, t1)
        x_hat, v_hat = predict(self.integrator, h, x0, v0, a0)
        if self.integrator == "EXPLICIT":
            x = x_hat
            x[self.pinned_index] = pin_now
            # M a = f(x, v̂ + γ h a): air damping exactly, hinge damping with v̂ (explicit)
            v_est = np.where(self.free[:, None], v_hat, v_pinned)
            a = self._forces(x, v_est, external) + self.air_damping * self.masses[:, None] * v_est
            a = a / (self.masses[:, None] * (1.0 + self.c_v * h * self.air_damping))
            a[self.pinned] = 0.0
            v = np.where(self.free[:, None], v_hat + self.c_v * h * a, v_pinned)
            iterations, refac, converged = 0, 0, True
        else:
            guess = x_hat + self.c_x * h * h * a0
            guess[self.pinned_index] = pin_now
            res = self.solver.solve(x_hat, v_hat, guess, v_pinned, external)
            x, v, a = res.x, res.v, res.a
            iterations, refac, converged = res.iterations, res.refactorisations, res.converged
        if not (np.isfinite(x).all() and np.isfinite(v).all()):
            raise ShellSimulationError(
                f"the shell simulation became unstable at t = {t1:.4g} s (NaN or infinite positions); "
                + ("the explicit integrator needs a smaller step: use more substeps or NEWMARK"
                   if self.integrator == "EXPLICIT" else "try more substeps, more damping or a stiffer membrane"))
        # contact
        movable = self.free
        if self.ground_height is not None:
            c = ground_contacts(x, movable, self.ground_height, self.collision_thickness, self.friction)
            self.stats["ground_contacts"] += apply_contact_response(x0, x, v, a, c, h)
        if colliders is not None:
            c = colliders.contacts(x0, x, movable, self.collision_thickness, h, self.friction)
            self.stats["collisions_resolved"] += apply_contact_response(x0, x, v, a, c, h)
        if self.self_collision is not None:
            self.stats["self_collisions_resolved"] += self.self_collision.resolve(x0, x, v)
        # plasticity
        if self.plastic_yield_angle is not None and self.plastic_rate > 0:
            theta = np.asarray(self.bending.hinge_angles(x), float)
            bar = np.array(self.bending.rest_angles, float)
            diff = theta - bar
            excess = diff - np.clip(diff, -self.plastic_yield_angle, self.plastic_yield_angle)
            moving = excess != 0
            if moving.any():
                bar = bar + min(1.0, self.plastic_rate * h) * excess
                self.bending.set_rest_angles(bar)
                self.stats["plastic_hinges"] += int(moving.sum())
        if not (np.isfinite(x).all() and np.isfinite(v).all() and np.isfinite(a).all()):
            raise ShellSimulationError(f"the shell simulation became unstable at t = {t1:.4g} s (NaN in the state)")
        self.x, self.v, self.a = x, v, a
        self.time = t1
        st = self.stats
        st["steps"] += 1
        st["newton_iterations"] += iterations
        st["max_newton_iterations"] = max(st["max_newton_iterations"], iterations)
        st["jacobian_refactorisations"] += refac
        st["unconverged_steps"] += int(not converged)

    def step(self) -> np.ndarray:
        """Advance one frame (``substeps`` inner steps of ``frame_dt / substeps``); returns ``x`` ``(n, 3)``.

        Raises :class:`ShellSimulationError` (state kept at the last good step) if it blows up."""
        for _ in range(self.substeps):
            with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                self._substep()
        self.stats["frames"] += 1
        return self.x.copy()

    def iter_frames(self, n_frames: int):
        """Yield the positions ``(n, 3)`` after each of the next ``n_frames`` frames."""
        for _ in range(int(n_frames)):
            yield self.step()

    # --- diagnostics -----------------------------------------------------------------------------
    def kinetic_energy(self) -> float:
        """``½ Σ m_i |v_i|²`` J."""
        return 0.5 * float(np.sum(self.masses[:, None] * self.v ** 2))

    def potential_energy(self) -> float:
        """Elastic energy ``E(x)`` minus the work of gravity, ``E − Σ m_i g·x_i`` J."""
        return float(self.energy.energy(self.x)) - float(np.sum(self.masses[:, None] * self.gravity * self.x))

    def linear_momentum(self) -> np.ndarray:
        """``Σ m_i v_i`` ``(3,)`` kg·m/s."""
        return (self.masses[:, None] * self.v).sum(axis=0)

    def angular_momentum(self, origin=(0.0, 0.0, 0.0)) -> np.ndarray:
        """``Σ m_i (x_i − o) × v_i`` ``(3,)`` kg·m²/s."""
        return (self.masses[:, None] * np.cross(self.x - np.asarray(origin, float), self.v)).sum(axis=0)
