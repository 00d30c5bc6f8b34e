"""The coupled catenary-pantograph time stepper: the train's travel, the contact
points, the step's constraint solve (constraints.py, the one solver of every
path) and the output; the catenary's response is a part it is given (direct.py:
banded solves; modal.py: modal coordinates), chosen by the config's
``numerics.method`` in ``make_simulation``, and so are the pantographs' step and
loads (pantograph_dynamics.py).

One step: the catenary and the pantographs are predicted with the known loads,
the contact points found, the contact forces and slack-dropper corrections
solved together (an active-set loop on a small dense system, usually one pass),
and both sides advanced with them.

Positions: ``mesh x`` is the coordinate on the finite-element line; the
odometer ``position_m`` reported to users also counts the spans recycled in
continuous mode.
"""
from __future__ import annotations

import math

import numpy as np

from .config import KMH, ModelConfig, override_step_and_mesh
from .direct import DirectCatenary
from .integrator import Integrator
from .modal import ModalCatenary
from .pantograph_dynamics import PantographDynamics
from .results import PantographSample, StepHistory, StepResult, WireProfile
from .statistics import ContactStatistics, RunningContactStatistics, contact_statistics

#: a 'window' run goes on this long past the analysed spans (20 Hz filter edge)
FILTER_MARGIN_S = 0.25
#: steps between two feeds of the running statistics from the history (well inside the ring)
RUNNING_STATISTICS_FEED_STEPS = 1000


def make_simulation(cfg: ModelConfig, speed_kmh: float | None = None, time_step_s: float | None = None,
                    continuous: bool = False, end: str = "line", element_length_m: float | None = None,
                    prescribed_force_n: float | None = None, history_capacity: int | None = None,
                    fast: bool = True, cutoff_hz: float | None = None, cache: bool = True) -> "Simulation":
    """The Simulation of ``cfg`` with the catenary response its ``numerics.method`` names: 'direct'
    (direct.DirectCatenary) or 'modal' (modal.ModalCatenary; ``cutoff_hz`` overrides
    numerics.modal_cutoff_hz, ``cache`` uses the on-disk basis cache). The other arguments: Simulation's."""
    if continuous and cfg.irregularities is not None:
        raise ValueError("continuous mode runs on a regular line: the spans it appends ahead are copies of the "
                         "mesh's, which cannot carry the irregularities' profile along the line")
    if time_step_s is not None or element_length_m is not None:   # checked as the model file's keys are
        cfg = override_step_and_mesh(cfg, time_step_s, element_length_m,
                                     names={"time_step_s": "time_step_s", "element_length_m": "element_length_m"})
    dt = cfg.simulation.time_step_s
    integrator = Integrator.from_config(cfg.simulation.integrator, dt)
    if cfg.numerics.method == "modal":
        if continuous:
            raise ValueError("continuous mode needs the direct method (numerics.method: direct): the modal "
                             "basis belongs to the fixed line and cannot follow the moving window")
        catenary = ModalCatenary(cfg, integrator, element_length_m, fast, prescribed_force_n, cutoff_hz, cache)
    else:
        catenary = DirectCatenary(cfg, integrator, element_length_m, fast, prescribed_force_n)
    return Simulation(cfg, catenary, speed_kmh=speed_kmh, continuous=continuous, end=end,
                      history_capacity=history_capacity)


class PassRecord:
    """The per-step history of a pass (results.StepHistory; a ring of recent steps in continuous mode) and the
    EN 50318 statistics of it: over the analysed window, or running (statistics.RunningContactStatistics: fed
    from the history every RUNNING_STATISTICS_FEED_STEPS steps, a cost that does not grow with the run)."""

    def __init__(self, n_pantographs: int, capacity: int, dt: float, window_m: tuple[float, float],
                 cutoff_hz: float, continuous: bool):
        self.history = h = StepHistory(n_pantographs, capacity, ring=continuous)
        self.window_m, self.cutoff_hz, self.continuous = window_m, cutoff_hz, continuous
        window = (window_m[0], math.inf) if continuous else window_m
        self._running = [RunningContactStatistics(1.0 / dt, window, cutoff_hz) for _ in range(n_pantographs)]
        self.fed = 0  # steps fed to the running statistics; feed() is due every feed_every steps
        self.feed_every = max(1, min(RUNNING_STATISTICS_FEED_STEPS, h.capacity // 2))

    def feed(self) -> None:
        """The running statistics take the steps recorded since the last feed."""
        h = self.history
        rows = np.arange(self.fed, h.count) % h.capacity
        self.fed = h.count
        block = h.data[rows]
        for k, running in enumerate(self._running):
            b = block[:, k]
            running.add(b[:, 1], b[:, 2], b[:, 3], b[:, 5], b[:, 6])   # x, force, uplift, support x, uplift

    def statistics(self) -> tuple[ContactStatistics | None, ...]:
        """Per pantograph over the analysed window (in continuous mode: everything from the window's start on,
        which is running_statistics(): the history there is a ring of recent steps); None where the window
        holds no samples."""
        if self.continuous:
            return self.running_statistics()
        out = []
        for k in range(len(self._running)):
            h = self.history.arrays(k)
            try:
                out.append(contact_statistics(h["time"], h["x"], h["force"], h["uplift"], self.window_m,
                                              support_x_m=h["support_x"], support_uplift_m=h["support_uplift"],
                                              cutoff_hz=self.cutoff_hz))
            except ValueError:
                out.append(None)
        return tuple(out)

    def running_statistics(self) -> tuple[ContactStatistics | None, ...]:
        """statistics() to round-off, covering every step since the pass began (also beyond a ring)."""
        if self.history.count > self.fed:
            self.feed()
        return tuple(running.result() for running in self._running)


class Simulation:
    """Coupled catenary + pantograph(s) + contact, stepped in time (build it with make_simulation).

    ``catenary``: the catenary's response (DirectCatenary or ModalCatenary, built with the same integrator
    and prescribed force). ``end``: 'line' (single pass ends when the leading pantograph reaches the end of
    the line) or 'window' (when the last one has passed the analysed spans). The prescribed force (the
    moving-load analysis) replaces the pantographs' contact law by a constant moving force.
    """

    def __init__(self, cfg: ModelConfig, catenary, speed_kmh: float | None = None, continuous: bool = False,
                 end: str = "line", history_capacity: int | None = None):
        if end not in ("line", "window"):
            raise ValueError("end must be 'line' or 'window'")
        self.cfg = cfg
        self.catenary = catenary
        self.continuous = continuous
        self.end = end
        self._solver = catenary.solver
        self.prescribed_force_n = self._solver.prescribed_force_n
        self.integrator = catenary.integrator
        self.dt = self.integrator.dt
        self.fast = catenary.fast

        self.pantograph_names = tuple(p.name for p in cfg.pantographs)
        self.mass_names = tuple(p.mass_names for p in cfg.pantographs)
        self._offsets = np.array([p.offset_m for p in cfg.pantographs])
        self._offset_list = self._offsets.tolist()
        self._offset_min, self._offset_max = min(self._offset_list), max(self._offset_list)
        if continuous and self._offsets.max() > 0.4 * cfg.line.length_m:
            raise ValueError(f"continuous mode needs the whole train on the line: pantograph spacing "
                             f"{self._offsets.max():g} m is more than 40 % of the {cfg.line.length_m:g} m line")
        self._pantographs = pantographs = PantographDynamics(cfg.pantographs, self.integrator, self._offset_list)
        self.panto = pantographs.system
        self._mass_ranges = pantographs.mass_ranges
        self._contact_diag = (1.0 / cfg.contact_stiffness_n_m - pantographs.head_compliance).tolist()

        self.window_m = cfg.analysis.window_m
        if history_capacity is None:
            slowest = 50.0 * KMH
            history_capacity = (int(120.0 / self.dt) if continuous
                                else int((cfg.line.length_m + self._offsets.max()) / slowest / self.dt) + 16)
        self._history_capacity = history_capacity
        self.set_speed(cfg.simulation.speed_kmh if speed_kmh is None else speed_kmh)
        self.reset()

    @property
    def model(self):
        """The catenary's finite-element model (catenary.CatenaryModel)."""
        return self.catenary.model

    @property
    def u(self) -> np.ndarray:
        """The catenary's dynamic displacement on the free DOFs."""
        return self.catenary.u

    # ------------------------------------------------------------------ control
    @property
    def n_pantographs(self) -> int:
        return len(self.pantograph_names)

    @property
    def position_m(self) -> np.ndarray:
        """Odometer position of every pantograph [m]."""
        return self._mesh_positions() + self._origin_m

    def set_speed(self, speed_kmh: float) -> list[str]:
        """Change the train speed (validated; the old one is kept on error)."""
        warnings = self.cfg.validate_speed(speed_kmh)
        self.speed_kmh = float(speed_kmh)
        self.speed_mps = self.speed_kmh * KMH
        self._pantographs.set_speed(self.speed_kmh, self.speed_mps)
        return warnings

    def reset(self) -> None:
        """Back to t = 0: the static equilibrium at the start position."""
        self.time_s = 0.0
        self.step_index = 0
        self._origin_m = 0.0
        # The leading pantograph starts at start_position_m; trailing ones start
        # behind it, off the line, and join it at x = 0 (in continuous mode the
        # whole train starts on the line).
        self._travel_m = self.cfg.simulation.start_position_m + (float(self._offsets.max()) if self.continuous else 0.0)
        # (the contact elements stay: they belong to the mesh and the step, not to the pass)
        self._pantographs.set_actuator(0.0)
        self._contacts = self.catenary.contact_points(self._mesh_positions().tolist())
        self._static_start()
        self._record = PassRecord(self.n_pantographs, self._history_capacity, self.dt, self.window_m,
                                  self.cfg.analysis.filter_cutoff_hz, self.continuous)
        self._history = self._record.history
        self.last_result: StepResult | None = None
        self.active_set_failures = 0

    def _mesh_positions(self) -> np.ndarray:
        return self._travel_m - self._offsets - self._origin_m

    def _static_start(self) -> None:
        """Static equilibrium of catenary and pantographs at the start positions
        (droppers taut; pantographs on the line pressed against it, the others
        against a rigid wire at the nominal height)."""
        p, contacts = self.panto, self._contacts
        on = np.array([c.on_line for c in contacts])
        kc = self.cfg.contact_stiffness_n_m
        compliance = self.catenary.static_compliance(contacts)
        kp_inv = np.linalg.inv(p.K)
        forces = self._pantographs.static_forces(self._travel_m)   # (the roofs at their start heights)
        z0 = np.array([c.static_height if c.on_line else 0.0 for c in contacts])
        if self.prescribed_force_n is not None:
            contact = self.prescribed_force_n * on.astype(float)
        else:
            system = np.eye(self.n_pantographs) / kc + compliance + kp_inv[np.ix_(p.top, p.top)]
            contact = np.linalg.solve(system, (kp_inv @ forces)[p.top] - z0)
            if np.any(contact <= 0.0):
                raise ValueError("a pantograph does not reach the wire in its static start position "
                                 "(static uplift too small)")
        self.catenary.start(contacts, contact)
        self._contact_force = contact.copy()
        self._pantographs.start(forces, contact)

    # ------------------------------------------------------------------ stepping
    def step(self, actuator_forces_n=0.0) -> StepResult:
        """Advance one time step with the given actuator force(s) on the frame(s)."""
        self._pantographs.set_actuator(actuator_forces_n)
        x = self._advance()
        self.step_index += 1
        self.time_s = self.step_index * self.dt
        result = self._result(x)
        record = self._record
        if record.history.count - record.fed >= record.feed_every:
            record.feed()
        if self.continuous:
            self._recycle_span_if_due()
        self.last_result = result
        return result

    def _advance(self) -> list[float]:
        """One step of the catenary, the pantographs and the constraints; the new mesh x of each pantograph."""
        catenary, solver, pantographs = self.catenary, self._solver, self._pantographs
        catenary.predict()
        if pantographs.base_motion is None:
            s_free, f_known = pantographs.predict_fast() if self.fast else pantographs.predict()
        else:
            s_free, f_known = pantographs.predict_moving_base(self.time_s + self.dt,
                                                              self._travel_m + self.speed_mps * self.dt, self.fast)
        x = self._advance_position()
        self._contacts = contacts = catenary.contact_points(x, self._contacts)
        heads = [s_free.item(t - 1) for _, t in self._mass_ranges]
        terms = catenary.constraint_terms(contacts, heads, self._contact_diag)
        force, s, slack, converged, elongation = solver.solve(terms, contacts, self._contact_force.tolist(),
                                                              catenary.slack_set)
        self.active_set_failures += not converged
        catenary.advance(contacts, terms, force, s, slack, elongation)
        pantographs.advance(s_free, f_known, force)
        self._contact_force = force
        return x

    def set_base_state(self, pantograph: int, z_m: float | None, z_dot_mps: float = 0.0) -> None:
        """Drive pantograph ``pantograph``'s roof from outside: z_b [m] and z_b' [m/s] from the next step on, held
        until changed (in place of its model's base_motion); ``z_m`` None: back to the model's motion (or rest)."""
        self._pantographs.set_base_state(pantograph, z_m, z_dot_mps)

    def _advance_position(self) -> list[float]:
        self._travel_m += self.speed_mps * self.dt
        return [self._travel_m - offset - self._origin_m for offset in self._offset_list]

    # ------------------------------------------------------------------ output
    def _result(self, x: list[float]) -> StepResult:
        span, n_spans = self.cfg.line.span_length_m, self.cfg.line.n_spans
        pantographs = self._pantographs
        n = pantographs.n
        state, origin, time_s = pantographs.state, self._origin_m, self.time_s
        samples = []
        history = self._history
        row = history.next_row()
        forces, actuators = self._contact_force.tolist(), pantographs.actuator_list
        wire_uplift, support_uplift = self.catenary.wire_uplift, self.catenary.support_uplift
        for k, (name, (b, t)) in enumerate(zip(self.pantograph_names, self._mass_ranges)):
            c = self._contacts[k]
            uplift = wire_uplift(k, c)
            support = int(min(max(round(x[k] / span), 0), n_spans))
            s_uplift = support_uplift(support)
            position = x[k] + origin
            force = forces[k]
            support_x = support * span + origin
            samples.append(PantographSample(
                name=name, position_m=position, contact_force_n=force, in_contact=force > 0.0,
                on_line=c.on_line, uplift_m=uplift, wire_height_m=c.static_height + uplift,
                positions_m=state[b:t].copy(), velocities_mps=state[n + b:n + t].copy(),
                actuator_force_n=actuators[k], nearest_support_x_m=support_x, nearest_support_uplift_m=s_uplift))
            row[k] = (time_s, position, force, uplift, force > 0.0, support_x, s_uplift)
        history.count += 1
        return StepResult(time_s, self.step_index, tuple(samples))

    def dropper_forces(self) -> np.ndarray:
        """Tension in every dropper now [N], in line order (0 when slack; never negative when droppers are
        tension-only). Computed when called (a few vector operations), not by step()."""
        forces = self.catenary.dropper_forces()
        slack = self.catenary.slack_set
        if slack.size:
            forces[slack.index] = 0.0  # (the correction cancels its force to round-off: exactly 0)
        return forces

    @property
    def dropper_positions_m(self) -> np.ndarray:
        """Odometer position of every dropper [m], in line order."""
        return self.model.dropper_x + self._origin_m

    def droppers_near(self, radius_m: float) -> np.ndarray:
        """Indices (line order) of the droppers within ``radius_m`` of a pantograph on the line."""
        x = self.model.dropper_x
        near = np.zeros(len(x), dtype=bool)
        for xk in self._mesh_positions().tolist():
            if 0.0 <= xk <= self.cfg.line.length_m:
                near |= np.abs(x - xk) <= radius_m
        return np.flatnonzero(near)

    @property
    def slack_droppers(self) -> np.ndarray:
        return np.array(self.catenary.slack_set.mask)

    @property
    def pantograph_heights(self) -> np.ndarray:
        return self._pantographs.state[: self.panto.n].copy()

    @property
    def finished(self) -> bool:
        """Single pass over: 'line' when the last pantograph reaches the end of
        the line; 'window' when the last one is past the analysed spans by a
        margin that keeps the zero-phase filter's edge out of the window."""
        if self.continuous:
            return False
        last = self._travel_m - self._offset_max - self._origin_m  # the last pantograph's mesh x
        length = self.cfg.line.length_m
        if self.end == "line":
            return last >= length
        margin = FILTER_MARGIN_S * self.speed_mps
        return last >= min(self.window_m[1] + margin, length)

    def wire_profile(self) -> WireProfile:
        m = self.model
        s = m.static
        base = self.cfg.line.contact_wire_height_m
        mw, cw = m.node_displacements(self.u)
        d = m.dropper_nodes
        messenger = base + s.messenger_w + mw
        contact = base + s.contact_w + cw
        return WireProfile(x_m=m.x + self._origin_m, messenger_z_m=messenger, contact_z_m=contact,
                           dropper_x_m=m.x[d] + self._origin_m, dropper_top_z_m=messenger[d],
                           dropper_bottom_z_m=contact[d])

    def history(self, pantograph: int = 0) -> dict[str, np.ndarray]:
        """Per-step samples so far: time, x, force, uplift, in_contact, support_x, support_uplift."""
        return self._history.arrays(pantograph)

    def statistics(self) -> tuple[ContactStatistics | None, ...]:
        """EN 50318 statistics per pantograph over the analysed window (PassRecord.statistics)."""
        return self._record.statistics()

    def running_statistics(self) -> tuple[ContactStatistics | None, ...]:
        """statistics() to round-off, at a cost that does not grow with the run (PassRecord)."""
        return self._record.running_statistics()

    def energy(self) -> float:
        """Kinetic + elastic energy of the catenary's dynamic displacement
        (one-step path only: the fast path keeps no velocities)."""
        return self.catenary.energy()

    def set_catenary_state(self, u: np.ndarray, v: np.ndarray) -> None:
        """Start the catenary from a given displacement and velocity, with the
        consistent acceleration (one-step path, for free-vibration checks)."""
        self.catenary.set_state(u, v)

    # ------------------------------------------------------------------ continuous mode
    def _recycle_span_if_due(self) -> None:
        """Moving window: once the leading pantograph is past the middle of the
        line plus one span, the catenary drops the rear span and appends an
        undisturbed one ahead; the contact points move back by a span."""
        line = self.cfg.line
        if self._travel_m - self._offset_min - self._origin_m < (line.n_spans // 2 + 1) * line.span_length_m:
            return
        self.catenary.shift_span()
        self._origin_m += line.span_length_m
        self._contacts = self.catenary.contact_points(self._mesh_positions().tolist(), self._contacts)
