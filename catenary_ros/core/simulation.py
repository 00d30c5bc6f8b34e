"""The coupled catenary-pantograph time stepper.

One step (all of it consistent at t_{n+1}, no force from the previous step):

1. Predict the catenary and the pantographs with only the known loads: one
   banded triangular solve with the constant, pre-factored effective matrix
   A = (1-am) c0 M + (1-af) (c1 C + K).
2. The unknown contact forces P_k and the corrections s_j of slack droppers
   act through A^-1 N_k^T and A^-1 d_j. Those responses are local: A is
   dominated by M / (beta dt^2), so its inverse decays by orders of magnitude
   per node, and a solve on a window of a few metres around the load equals
   the full solve to round-off (the window radius is measured at start-up).
   They are solved once when a contact point enters an element (and once per
   dropper at start-up), not every step.
3. The contact (penalty, unilateral) and dropper (tension-only) conditions
   then reduce to a small dense system in (P, s); an active-set loop picks who
   is in contact and which droppers are slack (usually one pass).
4. Superpose, advance.

Fast path (``fast=True`` with Newmark average acceleration, the default;
``_advance_fast``): the scheme is run in its equivalent three-level form
    A u[n+1] = F[n+1] + 2 F[n] + F[n-1] + b1 M u[n] + b2 A u[n] + b3 M u[n-1] + b4 A u[n-1]
(with Rayleigh damping every matrix is a combination of M and A), and A u[n]
is known from the previous solve, so a step costs one solve and one sparse
product with M. What else keeps it cheap (the solve is ~1/2 of the step):
- ``_y`` holds the previous right-hand sides, A u[n] - F[n]; the sparse
  constraint loads F (contact forces, slack corrections) enter with their
  combined weights b2 + 2 and b4 + 1, and the constant background load rides
  in the stored M u (see _add_background_load): four vector operations per
  right-hand side.
- Steps 2.-3. are the ConstraintSolver of constraints.py (per-slack-set
  cache, Schur complement, scalar single-pantograph loop).
- Contact elements are built ELEMENT_BATCH at a time, ahead of the contact
  point (_build_elements_ahead), and kept for the run.
- No per-step allocation of the length of the mesh beyond the solve's output
  and M u; the StepResult and the history row are written directly.
The plain path (``fast=False``, or HHT-alpha / generalized-alpha:
``_advance_plain``) is the one-step form with the reference constraint solve
(_solve_constraints below), unchanged: test/test_core_fastpath.py checks the
fast path against it.

Positions: ``mesh x`` is the coordinate on the finite-element line; the
odometer ``position_m`` reported to users also counts the spans recycled in
continuous mode.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.linalg.blas import daxpy
from scipy.linalg.lapack import dgesv, dpbtrs

from .banded import BandedSPD
from .constraints import ConstraintSolver
from .catenary import CT, CW, DOFS_PER_NODE, MW, CatenaryModel
from .config import KMH, ModelConfig
from .contact_elements import ContactElement, ContactPoint, LocalResponse
from .integrator import Integrator
from .pantograph import PantographSystem
from .results import PantographSample, StepHistory, StepResult, WireProfile
from .statistics import ContactStatistics, RunningContactStatistics, contact_statistics

#: relative size below which a local response is taken as zero
LOCAL_RESPONSE_TOLERANCE = 1e-15
MAX_ACTIVE_SET_PASSES = 30
#: fast path: contact elements whose local responses are computed together
ELEMENT_BATCH = 16
#: Static deflection [m] of a tiny constant background load kept on the wires.
#: Implicit solves spread exponentially decaying tails ahead of every
#: disturbance; on an undisturbed (all-zero) line those tails reach the
#: subnormal float range, where the CPU is ~100x slower. A physically
#: negligible equilibrium offset keeps every value far above that range.
BACKGROUND_DEFLECTION_M = 1e-20
#: a 'window' run goes on this long past the analysed spans (20 Hz filter edge)
FILTER_MARGIN_S = 0.25
#: steps between two feeds of the running statistics from the history (well inside the ring)
RUNNING_STATISTICS_FEED_STEPS = 1000


def _csr_accumulate(a):
    """(x, out) -> out += a @ x for a csr matrix, through scipy's CSR kernel
    directly: the sparse operator spends ~4 us per call in dispatch and checks
    (5 % of a fast step) and cannot add into a given vector. The kernel is
    scipy-internal, so it is checked once against the operator (from zero: the
    same kernel, bit-identical; onto a vector: to round-off, as scipy versions
    add in different orders) and the operator is used if it is missing or
    disagrees."""
    try:
        from scipy.sparse import _sparsetools
        n_row, n_col = a.shape
        indptr, indices, data = a.indptr, a.indices, a.data

        def accumulate(x, out):
            _sparsetools.csr_matvec(n_row, n_col, indptr, indices, data, x, out)

        probe = np.random.default_rng(0).standard_normal(n_col)
        product = a @ probe
        from_zero, onto_one = np.zeros(n_row), np.ones(n_row)
        accumulate(probe, from_zero)
        accumulate(probe, onto_one)
        if np.array_equal(from_zero, product) and np.allclose(onto_one, 1.0 + product, rtol=1e-14, atol=1e-14):
            return accumulate
    except Exception:  # noqa: BLE001 - any failure of the internal kernel: use the public operator
        pass

    def accumulate(x, out):
        out += a @ x
    return accumulate


class Simulation:
    """Coupled catenary + pantograph(s) + contact, stepped in time.

    ``end``: 'line' (single pass ends when the leading pantograph reaches the
    end of the line) or 'window' (when the last one has passed the analysed
    spans). ``prescribed_force_n``: replace the pantographs by a constant
    moving force (the moving-load analysis). With ``numerics.method: modal``
    in the config the constructor returns a modal.ModalSimulation (the same
    interface, the reduced formulation).
    """
    #: the current actuator forces as floats, one per pantograph (None: none yet)
    _actuator_list: list | None = None

    def __new__(cls, cfg: ModelConfig | None = None, *args, **kwargs):
        # ``numerics: {method: modal}`` in the config: the reduced formulation
        # (modal.py), built through the same constructor so every caller
        # (CLI, analyses, the ROS node) picks it up from the config alone.
        if cls is Simulation and getattr(getattr(cfg, "numerics", None), "method", "direct") == "modal":
            from .modal import ModalSimulation
            return super().__new__(ModalSimulation)
        return super().__new__(cls)

    def __init__(self, cfg: ModelConfig, speed_kmh: float | None = None, time_step_s: float | None = None,
                 continuous: bool = False, end: str = "line", element_length_m: float | None = None,
                 prescribed_force_n: float | None = None, history_capacity: int | None = None,
                 fast: bool = True):
        if end not in ("line", "window"):
            raise ValueError("end must be 'line' or 'window'")
        self.cfg = cfg
        self.continuous = continuous
        self.end = end
        self.prescribed_force_n = prescribed_force_n
        self.dt = float(time_step_s or cfg.simulation.time_step_s)
        self.model = CatenaryModel(cfg, element_length_m)
        m = self.model
        self.integrator = Integrator.from_config(cfg.simulation.integrator, self.dt)
        it = self.integrator
        self.fast = fast and it.alpha_m == 0.0 and it.alpha_f == 0.0 and it.beta == 0.25 and it.gamma == 0.5
        alpha_r, beta_r = cfg.damping.rayleigh_alpha_1_s, cfg.damping.rayleigh_beta_s
        self._rayleigh = (alpha_r, beta_r)
        effective = it.effective(m.M, alpha_r * m.M + beta_r * m.K, m.K)
        self._effective = BandedSPD(effective)
        self._factor = self._effective.factor
        # csr: the removed end DOFs add sparse extra diagonals that dia would store in full
        self._A = effective.tocsr()
        self._M = m.M.tocsr()
        self._M_accumulate = _csr_accumulate(self._M)  # fast path: M u every step
        self._K = m.K.tocsr()
        # three-level coefficients (fast path): A = p M + q K
        p_, q_ = it.mass_factor + it.damping_factor * alpha_r, 1.0 + it.damping_factor * beta_r
        self._effective_pq = (p_, q_)
        self._newmark_c1 = it.c1
        c0, c1 = it.c0, it.c1
        self._b = (2.0 * c0 + 2.0 * p_ / q_, -2.0 / q_,
                   -(c0 - c1 * alpha_r - (1.0 - c1 * beta_r) * p_ / q_), -(1.0 - c1 * beta_r) / q_)

        self.pantograph_names = tuple(p.name for p in cfg.pantographs)
        self.mass_names = tuple(p.mass_names for p in cfg.pantographs)
        self._offsets = np.array([p.offset_m for p in cfg.pantographs])
        self._offset_list = self._offsets.tolist()
        self._offset_min, self._offset_max = min(self._offset_list), max(self._offset_list)
        if continuous and self._offsets.max() > 0.4 * cfg.line.length_m:
            raise ValueError(f"continuous mode needs the whole train on the line: pantograph spacing "
                             f"{self._offsets.max():g} m is more than 40 % of the {cfg.line.length_m:g} m line")
        self.panto = PantographSystem(cfg.pantographs)
        self._mass_ranges = [(int(b), int(t) + 1) for b, t in zip(self.panto.bottom, self.panto.top)]
        self._support_dofs = [int(d) for d in self.model.support_contact_dof]
        self._build_pantograph_map()

        self._window_nodes = self._measure_window_radius()
        self._free_nodes = np.flatnonzero(m.free_mask) // DOFS_PER_NODE  # node of every free DOF
        self._node_first_free = np.searchsorted(np.flatnonzero(m.free_mask), DOFS_PER_NODE * np.arange(m.n_nodes))
        self._elements: dict[int, ContactElement] = {}
        self._md, self._cd = m.dropper_messenger_dof, m.dropper_contact_dof
        if not (np.all(np.diff(self._md) > 0) and np.all(np.diff(self._cd) > 0) and np.all(self._cd > self._md)):
            raise AssertionError("dropper DOFs are expected in order along the line (see ContactElement)")
        self._dropper_response = [self._local_response(np.array([a, b]), np.array([1.0, -1.0]))
                                  for a, b in zip(self._md, self._cd)]
        # D[i, j] = d_i . A^-1 d_j (nonzero only for neighbouring droppers)
        self._dropper_coupling = np.zeros((len(self._md), len(self._md)))
        for j, r in enumerate(self._dropper_response):
            self._dropper_coupling[:, j] = r.at(self._md) - r.at(self._cd)
        self._dropper_k = m.static.dropper_stiffness_n_m
        self._dropper_t0 = m.static.dropper_tension_n
        self._slack_enabled = cfg.droppers.slack_in_compression
        self._dropper_kk = self._dropper_k * (1.0 + beta_r * it.c1)
        # F = T0 + e_u du[n] + e_v dv[n] + e_a da[n] + kk du[n+1]
        self._uses_da = beta_r != 0.0 and it.c5 != 0.0
        self._dropper_e = (-beta_r * it.c1 * self._dropper_k, beta_r * it.c4 * self._dropper_k,
                           beta_r * it.c5 * self._dropper_k)
        # fast path: weights of F[n], F[n-1] in the right-hand side when y holds A u - F (see _advance_fast)
        self._load_weights = (self._b[1] + 2.0, self._b[3] + 1.0)
        self._solver = ConstraintSolver(1.0 / cfg.contact_stiffness_n_m - self._head_compliance, self._dropper_coupling,
                                        self._dropper_kk, self._dropper_response, self._md, self._cd,
                                        self._slack_enabled, prescribed_force_n)

        self.window_m = cfg.analysis.window_m
        if history_capacity is None:
            slowest = 50.0 * KMH
            history_capacity = (int(120.0 / self.dt) if continuous
                                else int((cfg.line.length_m + self._offsets.max()) / slowest / self.dt) + 16)
        self._history_capacity = history_capacity
        self.set_speed(cfg.simulation.speed_kmh if speed_kmh is None else speed_kmh)
        self.reset()

    # ------------------------------------------------------------------ setup
    def _build_pantograph_map(self) -> None:
        """The pantographs' Newmark step as a linear map on s = (y, y', y''):
        s[n+1] = Phi s[n] + B1 f[n+1] + B0 f[n]."""
        p, it = self.panto, self.integrator
        n = p.n
        a_inv = np.linalg.inv(it.effective(p.M, p.C, p.K))
        af = it.alpha_f

        def step(s, f1, f0):
            y, yv, ya = s[:n], s[n:2 * n], s[2 * n:]
            z, w = it.history_terms(y, yv, ya)
            y1 = a_inv @ ((1.0 - af) * f1 + af * f0 + p.M @ z + p.C @ w - af * (p.K @ y))
            v1, a1 = it.advance(y, yv, ya, y1)
            return np.concatenate([y1, v1, a1])

        eye, zero3, zero = np.eye(3 * n), np.zeros(3 * n), np.zeros(n)
        self._phi = np.array([step(eye[i], zero, zero) for i in range(3 * n)]).T
        self._b1 = np.array([step(zero3, np.eye(n)[i], zero) for i in range(n)]).T
        self._b0 = np.array([step(zero3, zero, np.eye(n)[i]) for i in range(n)]).T
        self._b1_top = self._b1[:, p.top]
        self._panto_map = np.hstack([self._phi, self._b1, self._b0])  # fast path: one product
        # head height response to its own unit contact force (pushes the head down)
        self._head_compliance = -self._b1[p.top, p.top]

    def _measure_window_radius(self) -> int:
        """Nodes on each side beyond which A^-1 of a contact load is round-off."""
        m = self.model
        node = m.n_nodes // 2
        rhs = np.zeros(m.n_free)
        rhs[m.free_index[DOFS_PER_NODE * node + CW]] = 1.0
        col = np.abs(self._effective.solve(rhs))
        per_node = np.zeros(m.n_nodes)
        np.maximum.at(per_node, np.flatnonzero(m.free_mask) // DOFS_PER_NODE, col)
        significant = np.flatnonzero(per_node > LOCAL_RESPONSE_TOLERANCE * per_node.max())
        return int(max(abs(significant[0] - node), abs(significant[-1] - node))) + 2

    def _free_range(self, first_node: int, last_node: int) -> tuple[int, int]:
        m = self.model
        first_node, last_node = max(first_node, 0), min(last_node, m.n_nodes - 1)
        start = int(self._node_first_free[first_node])
        stop = int(self._node_first_free[last_node + 1]) if last_node + 1 < m.n_nodes else m.n_free
        return start, stop

    def _local_response(self, dofs: np.ndarray, loads: np.ndarray) -> LocalResponse:
        """A^-1 of loads on ``dofs`` (free indices): ``loads`` 1-D is one
        combined load, 2-D one column per load."""
        nodes = self._free_nodes[dofs]
        start, stop = self._free_range(int(nodes.min()) - self._window_nodes, int(nodes.max()) + self._window_nodes)
        rhs = np.zeros((stop - start,) + loads.shape[1:])
        np.add.at(rhs, dofs - start, loads)
        x = self._effective.local_solve(start, stop, rhs if rhs.ndim == 2 else rhs[:, None])
        return LocalResponse(start, x if loads.ndim == 2 else x[:, 0])

    def _element(self, index: int) -> ContactElement:
        el = self._elements.get(index)
        if el is None and self.fast:
            self._build_elements_ahead(index)
            el = self._elements[index]
        if el is None:
            m = self.model
            dofs = m.contact_dofs(index)
            st = m.static
            static = np.array([st.contact_w[index], st.contact_theta[index],
                               st.contact_w[index + 1], st.contact_theta[index + 1]])
            valid = dofs[dofs >= 0]
            el = ContactElement(index, m.x[index], m.element_lengths[index], dofs, static,
                                self._local_response(valid, np.eye(len(valid))), self._md, self._cd)
            self._elements[index] = el
        return el

    def _build_elements_ahead(self, first: int) -> None:
        """Fast path: build elements first .. first + ELEMENT_BATCH - 1 together
        (the contact point moves forward through them): one local factor and
        one solve for all their DOFs on the joint window instead of one per
        element. Each element keeps its usual window, cut from the joint one;
        the values differ from the one-at-a-time build only by the window
        truncation (below LOCAL_RESPONSE_TOLERANCE), i.e. at round-off."""
        m = self.model
        last = min(first + ELEMENT_BATCH, m.n_nodes - 1)  # elements first .. last-1, nodes first .. last
        nodes = np.arange(first, last + 1)
        dofs = m.free_index[(DOFS_PER_NODE * nodes[:, None] + np.array([CW, CT])).ravel()]  # w, theta per node
        column = np.cumsum(dofs >= 0) - 1  # column of each valid DOF in the joint solve
        valid = dofs[dofs >= 0]
        start, stop = self._free_range(first - self._window_nodes, last + self._window_nodes)
        rhs = np.zeros((stop - start, len(valid)))
        rhs[valid - start, np.arange(len(valid))] = 1.0
        joint = self._effective.local_solve(start, stop, rhs)
        st = m.static
        statics = np.stack([st.contact_w[first:last + 1], st.contact_theta[first:last + 1]], axis=1).ravel()
        for e in range(first, last):
            if e in self._elements:
                continue
            i = 2 * (e - first)
            edofs = dofs[i:i + 4]
            # the element's own window (as in the one-at-a-time build; clipped to the line at its ends)
            e_start, e_stop = self._free_range(e - self._window_nodes, e + 1 + self._window_nodes)
            cols = column[i:i + 4][edofs >= 0]
            response = LocalResponse(e_start, np.ascontiguousarray(joint[e_start - start:e_stop - start, cols]))
            self._elements[e] = ContactElement(e, float(m.x[e]), float(m.element_lengths[e]), edofs,
                                               statics[i:i + 4], response, self._md, self._cd)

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
        self._constant_forces = self.panto.constant_forces(self.speed_kmh)
        self._known_forces = None  # (the aerodynamic uplift changed)
        return warnings

    def reset(self) -> None:
        """Back to t = 0: the static equilibrium at the start position."""
        m = self.model
        self.time_s = 0.0
        self.step_index = 0
        self._origin_m = 0.0
        # The leading pantograph starts at start_position_m; trailing ones start
        # behind it, off the line, and join it at x = 0 (in continuous mode the
        # whole train starts on the line).
        self._travel_m = self.cfg.simulation.start_position_m + (float(self._offsets.max()) if self.continuous else 0.0)
        # (the contact elements stay: they belong to the mesh and the step, not to the pass)
        n, nd = m.n_free, len(self._dropper_k)
        self._set_actuator(0.0)
        self._slack = np.zeros(nd, dtype=bool)
        self._slack_force = np.zeros(nd)
        self.v, self.a = np.zeros(n), np.zeros(n)
        self._static_start()
        self._add_background_load()
        self._contacts = self._contact_points(self._mesh_positions().tolist())
        # three-level state: u[n-1] = u[n] at rest; A u and M u of both
        self.u_prev = self.u.copy()
        self._loads = self._current_loads()
        self._loads_prev = self._loads
        self._y = self._A @ self.u
        if self.fast:
            np.add.at(self._y, self._loads[0], -self._loads[1])
        self._y_prev = self._y.copy()
        self._rhs_spare = np.empty(n)
        self._Mu = self._M @ self.u
        if self.fast:
            self._Mu += self._background_share
        self._Mu_prev = self._Mu.copy()
        self._Mu_spare = np.empty(n)
        self._slack_set = self._solver.slack_set(self._slack)
        self._du = self.u[self._md] - self.u[self._cd]
        self._dv = np.zeros(nd)
        self._da = np.zeros(nd)
        self._new_history(ring=self.continuous)
        self.last_result: StepResult | None = None
        self.active_set_failures = 0

    def _new_history(self, ring: bool) -> None:
        """An empty history, and the running statistics fed from it (running_statistics())."""
        self._history = h = StepHistory(self.n_pantographs, self._history_capacity, ring=ring)
        window = (self.window_m[0], math.inf) if self.continuous else self.window_m
        self._running = [RunningContactStatistics(1.0 / self.dt, window, self.cfg.analysis.filter_cutoff_hz)
                         for _ in range(self.n_pantographs)]
        self._running_fed = 0
        self._running_feed_every = max(1, min(RUNNING_STATISTICS_FEED_STEPS, h.capacity // 2))

    def _feed_running_statistics(self) -> None:
        h = self._history
        rows = np.arange(self._running_fed, h.count) % h.capacity
        self._running_fed = h.count
        block = h.data[rows]
        for k, running in enumerate(self._running):
            b = block[:, k]
            running.add(b[:, 1], b[:, 2], b[:, 3], b[:, 5], b[:, 6])   # x, force, uplift, support x, uplift

    def _mesh_positions(self) -> np.ndarray:
        return self._travel_m - self._offsets - self._origin_m

    def _on_line(self, x: float) -> bool:
        return 0.0 <= x <= self.cfg.line.length_m

    def _static_start(self) -> None:
        """Static equilibrium of catenary and pantographs at the start positions
        (droppers taut; pantographs on the line pressed against it, the others
        against a rigid wire at the nominal height)."""
        m, p = self.model, self.panto
        x = self._mesh_positions()
        on = np.array([self._on_line(xk) for xk in x])
        kc = self.cfg.contact_stiffness_n_m
        loads = np.array([m.contact_load_vector(xk) if on[k] else np.zeros(m.n_free)
                          for k, xk in enumerate(x)]).T
        flex_cols = BandedSPD(m.K).solve(loads) if on.any() else np.zeros_like(loads)
        kp_inv = np.linalg.inv(p.K)
        forces = self._constant_forces
        z0 = np.array([self._static_height(xk) if on[k] else 0.0 for k, xk in enumerate(x)])
        if self.prescribed_force_n is not None:
            contact = self.prescribed_force_n * on.astype(float)
        else:
            system = np.eye(self.n_pantographs) / kc + loads.T @ flex_cols + kp_inv[np.ix_(p.top, p.top)]
            contact = np.linalg.solve(system, (kp_inv @ forces)[p.top] - z0)
            if np.any(contact <= 0.0):
                raise ValueError("a pantograph does not reach the wire in its static start position "
                                 "(static uplift too small)")
        self.u = flex_cols @ contact
        self._contact_force = contact.copy()
        self._panto_state = np.concatenate([p.static_heights(forces, contact), np.zeros(2 * p.n)])
        self._panto_forces = forces.copy()
        self._panto_forces[p.top] -= contact

    def _add_background_load(self) -> None:
        m = self.model
        load = np.zeros(m.n_free)
        w = m.free_index[np.concatenate([DOFS_PER_NODE * np.arange(m.n_nodes) + MW,
                                         DOFS_PER_NODE * np.arange(m.n_nodes) + CW])]
        load[w[w >= 0]] = 1.0
        deflection = BandedSPD(m.K).solve(load)
        scale = BACKGROUND_DEFLECTION_M / np.abs(deflection).max()
        self.u = self.u + scale * deflection
        # the load enters every step's right-hand side: F[n+1] + 2 F[n] + F[n-1] on the fast path,
        # where it is kept in the stored M u instead, as M u + c load with (b1 + b3) c = 4 scale
        # (b1 + b3 = 4 p / q > 0, see _b): one vector operation less per step
        self._background_rhs = (4.0 if self.fast else 1.0) * scale * load
        p_, q_ = self._effective_pq
        self._background_share = (scale * q_ / p_) * load

    def _static_height(self, x: float) -> float:
        m = self.model
        e = m.element_of(x)
        return m.static_contact_height(e, m.shape_at(e, x))

    def _contact_points(self, x: list[float]) -> list[ContactPoint]:
        points = []
        previous = getattr(self, "_contacts", None) or []
        for k, xk in enumerate(x):
            if self._on_line(xk):
                el = previous[k].element if k < len(previous) and previous[k].on_line else None
                if el is None or not el.contains(xk):
                    el = self._element(self.model.element_of(xk))
                n = el.shape(xk)
                points.append(ContactPoint(True, el, n, float(n @ el.static), el.response))
            else:
                points.append(ContactPoint(False))
        return points

    def _current_loads(self) -> tuple[np.ndarray, np.ndarray]:
        """Free-DOF loads of this step's contact forces and slack corrections (sparse)."""
        dofs, vals = [], []
        for k, c in enumerate(self._contacts):
            if c.on_line and self._contact_force[k]:
                dofs.append(c.element.dofs)
                vals.append(self._contact_force[k] * c.n)
        if self._slack.any():
            s = self._slack_force[self._slack]
            dofs += [self._md[self._slack], self._cd[self._slack]]
            vals += [s, -s]
        if not dofs:
            return np.zeros(0, dtype=int), np.zeros(0)
        return np.concatenate(dofs), np.concatenate(vals)

    # ------------------------------------------------------------------ stepping
    def step(self, actuator_forces_n=0.0) -> StepResult:
        """Advance one time step with the given actuator force(s) on the frame(s)."""
        self._set_actuator(actuator_forces_n)
        x = self._advance()
        self.step_index += 1
        self.time_s = self.step_index * self.dt
        result = self._result(x)
        if self._history.count - self._running_fed >= self._running_feed_every:
            self._feed_running_statistics()
        if self.continuous:
            self._recycle_span_if_due()
        self.last_result = result
        return result

    def _advance(self) -> list[float]:
        """One step of the catenary, the pantographs and the constraints; the new mesh x of each
        pantograph (modal.ModalSimulation has its own)."""
        return self._advance_fast() if self.fast else self._advance_plain()

    def _set_actuator(self, actuator_forces_n) -> None:
        """The step's actuator force on every pantograph (validated; the old one is kept on error). The same
        numbers as the step before, as one number or as a list or tuple (what the sim node passes every step),
        keep _actuator_list and the fast path's _known_forces as they are: ~8 us of a step otherwise. Anything
        else replaces _actuator_list and clears _known_forces (made again by _pantograph_predictor_fast)."""
        if isinstance(actuator_forces_n, (float, int)):
            same = [actuator_forces_n] * len(self._offset_list) == self._actuator_list
        else:
            same = isinstance(actuator_forces_n, (list, tuple)) and list(actuator_forces_n) == self._actuator_list
        if same:  # (the stored forces are finite, and a NaN never equals a number)
            return
        act = np.array(np.broadcast_to(np.asarray(actuator_forces_n, dtype=float), (self.n_pantographs,)))
        if not np.all(np.isfinite(act)):
            raise ValueError("actuator forces must be finite")
        self._actuator_list, self._known_forces = act.tolist(), None

    def _pantograph_predictor(self) -> tuple[np.ndarray, np.ndarray]:
        """The pantographs' state at t[n+1] without the new contact forces, and
        the known forces on them."""
        p = self.panto
        f_known = self._constant_forces.copy()
        f_known[p.bottom] += self._actuator_list
        s_free = self._phi @ self._panto_state + self._b1 @ f_known + self._b0 @ self._panto_forces
        return s_free, f_known

    def _advance_position(self) -> list[float]:
        self._travel_m += self.speed_mps * self.dt
        return [self._travel_m - offset - self._origin_m for offset in self._offset_list]

    def _advance_pantographs(self, s_free: np.ndarray, f_known: np.ndarray, contact: np.ndarray) -> None:
        top = self.panto.top
        self._panto_state = s_free - self._b1_top @ contact
        self._panto_forces = f_known
        self._panto_forces[top] -= contact
        self._contact_force = contact

    def _advance_fast(self) -> list[float]:
        """One step on the fast path (module docstring)."""
        u_free = self._three_level_predictor()
        s_free, f_known = self._pantograph_predictor_fast()
        x = self._advance_position()
        self._contacts = self._contact_points_fast(x)
        e_u, e_v, _ = self._dropper_e  # Newmark: the da term is zero
        t0 = self._dropper_t0 + e_u * self._du + e_v * self._dv
        if self.prescribed_force_n is not None:
            in_contact = [c.on_line for c in self._contacts]
        else:
            in_contact = [f > 0.0 for f in self._contact_force.tolist()]
        heads = [s_free.item(t - 1) for _, t in self._mass_ranges]
        contact, s, du_new, slack, converged = self._solver.solve(self._contacts, u_free, heads, t0, in_contact,
                                                                  self._slack_set)
        self.active_set_failures += not converged
        self._panto_state = s_free - self._b1_top.dot(contact)
        for (_, t), f in zip(self._mass_ranges, contact.tolist()):
            f_known[t - 1] -= f
        self._panto_forces = f_known
        self._contact_force = contact
        self._advance_catenary_fast(u_free, contact, s, du_new, slack)
        return x

    def _three_level_predictor(self) -> np.ndarray:
        """u[n+1] with the known loads only. ``_y`` holds the previous right-hand
        sides, A u[n] - F[n], so the constraint loads enter with the weights
        (b2 + 2) for F[n] and (b4 + 1) for F[n-1]; ``_Mu`` carries the background load."""
        rhs = self._rhs_spare
        b1, b2, b3, b4 = self._b
        np.multiply(self._Mu, b1, out=rhs)
        daxpy(self._y, rhs, a=b2)
        daxpy(self._Mu_prev, rhs, a=b3)
        daxpy(self._y_prev, rhs, a=b4)
        dofs, vals = self._loads
        np.add.at(rhs, dofs, self._load_weights[0] * vals)
        dofs, vals = self._loads_prev
        np.add.at(rhs, dofs, self._load_weights[1] * vals)
        u_free, info = dpbtrs(self._factor, rhs)
        if info:
            raise np.linalg.LinAlgError(f"dpbtrs failed (info={info})")
        return u_free

    def _pantograph_predictor_fast(self) -> tuple[np.ndarray, np.ndarray]:
        """_pantograph_predictor() as one product with [Phi B1 B0]."""
        if self._known_forces is None:  # (cleared by a new actuator command or speed)
            known = self._constant_forces.copy()
            for (b, _), a in zip(self._mass_ranges, self._actuator_list):
                known[b] += a
            self._known_forces = known
        f_known = self._known_forces.copy()
        return self._panto_map.dot(np.concatenate((self._panto_state, f_known, self._panto_forces))), f_known

    def _advance_catenary_fast(self, u_new, contact, s, du_new, slack) -> None:
        """Shift the three-level state: u_new is the predictor with the
        constraint responses superposed (by the solver, in place)."""
        self._slack_set, self._slack = slack, slack.mask
        self._slack_force = np.zeros(len(self._md))
        self._slack_force[slack.index] = s
        # the new right-hand side (still in the spare buffer) becomes _y; the oldest buffer is reused next step
        self._rhs_spare, self._y_prev, self._y = self._y_prev, self._y, self._rhs_spare
        self.u_prev, self.u = self.u, u_new
        self._loads_prev, self._loads = self._loads, self._fast_loads(contact, s, slack)
        mu = self._Mu_spare  # the oldest M u buffer, as for _y
        np.copyto(mu, self._background_share)
        self._M_accumulate(u_new, mu)
        self._Mu_spare, self._Mu_prev, self._Mu = self._Mu_prev, self._Mu, mu
        self._dv = self._newmark_c1 * (du_new - self._du) - self._dv
        self._du = du_new

    def _contact_points_fast(self, x: list[float]) -> list[ContactPoint]:
        """_contact_points() for the fast path (same points, fewer numpy calls)."""
        points = []
        length = self.cfg.line.length_m
        for xk, previous in zip(x, self._contacts):
            if 0.0 <= xk <= length:
                el = previous.element
                if el is None or not el.contains(xk):
                    el = self._element(self.model.element_of(xk))
                n, height = el.shape_and_height(xk)
                points.append(ContactPoint(True, el, n, height, el.response))
            else:
                points.append(ContactPoint(False))
        return points

    def _fast_loads(self, contact: np.ndarray, s: np.ndarray, slack) -> tuple[np.ndarray, np.ndarray]:
        """_current_loads() from the solver's output."""
        dofs, vals = [], []
        for k, c in enumerate(self._contacts):
            if c.on_line and contact[k]:
                dofs.append(c.element.dofs)
                vals.append(contact[k] * c.n)
        if slack.size:
            dofs.append(slack.load_dofs)
            vals += [s, -s]
        if not dofs:
            return np.zeros(0, dtype=int), np.zeros(0)
        return np.concatenate(dofs), np.concatenate(vals)

    def _advance_plain(self) -> list[float]:
        """One step of the one-step generalized-alpha form with the reference
        constraint solve below (any integrator; the fast path's check)."""
        it = self.integrator
        af = it.alpha_f
        alpha_r, beta_r = self._rayleigh
        z, w = it.history_terms(self.u, self.v, self.a)
        rhs = self._M @ (z + alpha_r * w) + self._K @ (beta_r * w - af * self.u)
        if af:
            dofs, vals = self._loads
            np.add.at(rhs, dofs, af * vals)
        rhs += self._background_rhs
        u_free, info = dpbtrs(self._factor, rhs)
        if info:
            raise np.linalg.LinAlgError(f"dpbtrs failed (info={info})")
        s_free, f_known = self._pantograph_predictor()

        x = self._advance_position()
        self._contacts = self._contact_points(x)
        contact, u_new = self._solve_constraints(u_free, s_free[self.panto.top])

        self._advance_pantographs(s_free, f_known, contact)
        du_new = u_new[self._md] - u_new[self._cd]
        self.v, self.a = it.advance(self.u, self.v, self.a, u_new)
        self.u_prev, self.u = self.u, u_new
        self._loads = self._current_loads()
        self._du, self._dv = du_new, self.v[self._md] - self.v[self._cd]
        self._da = self.a[self._md] - self.a[self._cd]
        return x

    def _solve_constraints(self, u_free: np.ndarray, head_free: np.ndarray):
        """Contact forces and slack-dropper corrections of this step, and the
        displacements with them (active-set loop on a small dense system)."""
        omega = 1.0 - self.integrator.alpha_f
        contacts = self._contacts
        n_p = self.n_pantographs
        e_u, e_v, e_a = self._dropper_e
        t0 = self._dropper_t0 + e_u * self._du + e_v * self._dv
        if self._uses_da:
            t0 += e_a * self._da
        kk = self._dropper_kk
        du_free = u_free[self._md] - u_free[self._cd]
        prescribed = self.prescribed_force_n is not None

        if n_p == 1 and not prescribed and not self._slack.any():
            # The common case: one pantograph, every dropper taut so far.
            c = contacts[0]
            if c.on_line and self._contact_force[0] > 0.0:
                g = c.response.values @ c.n
                el = c.element
                diag = 1.0 / self.cfg.contact_stiffness_n_m - self._head_compliance[0] + omega * float(
                    c.n @ el.self_block @ c.n)
                force = (head_free[0] - c.static_height - float(c.n @ u_free[el.dofs])) / diag
                if force > 0.0:
                    du = du_free.copy()
                    du[el.near_droppers] += omega * force * (el.dropper_coupling @ c.n)
                    if not self._slack_enabled or not np.any(t0 + kk * du < 0.0):
                        start = c.response.start
                        u_free[start:start + g.shape[0]] += (omega * force) * g
                        return np.array([force]), u_free
        return self._solve_constraints_general(u_free, head_free, t0, kk, du_free, omega, prescribed)

    def _solve_constraints_general(self, u_free, head_free, t0, kk, du_free, omega, prescribed):
        contacts = self._contacts
        n_p = self.n_pantographs
        z0 = np.array([c.static_height for c in contacts])
        w_free = np.array([c.wire(u_free) for c in contacts])
        # g_k = A^-1 N_k^T on its window, and d_j . g_k for the droppers within reach
        g = [None if not c.on_line else c.response.values @ c.n for c in contacts]
        coupling = np.zeros((n_p, len(kk)))
        for k, c in enumerate(contacts):
            if c.on_line:
                coupling[k, c.element.near_droppers] = c.element.dropper_coupling @ c.n
        on_line = np.array([c.on_line for c in contacts])
        in_contact = on_line.copy() if prescribed else self._contact_force > 0.0
        slack = self._slack.copy() if self._slack_enabled else self._slack
        for _ in range(MAX_ACTIVE_SET_PASSES):
            contact, s = self._solve_active(in_contact, slack, g, coupling, head_free, w_free, z0, t0, kk,
                                            du_free, omega, prescribed)
            du_new = du_free + omega * (coupling.T @ contact)
            if slack.any():
                du_new += omega * (self._dropper_coupling[:, slack] @ s[slack])
            if prescribed:
                new_contact = in_contact
            else:
                walls = w_free.copy()
                for k, c in enumerate(contacts):
                    if c.on_line:
                        walls[k] += omega * sum(contact[l] * self._contact_coupling(k, l, g) for l in range(n_p)
                                                if contact[l])
                        walls[k] += omega * float(coupling[k, slack] @ s[slack]) if slack.any() else 0.0
                gaps = head_free + self._head_compliance * contact - z0 - walls
                new_contact = np.where(in_contact, contact > 0.0, gaps > 0.0)
            new_slack = np.where(slack, s < 0.0, t0 + kk * du_new < 0.0) if self._slack_enabled else slack
            if not ((new_contact ^ in_contact).any() or (new_slack ^ slack).any()):
                break
            in_contact, slack = new_contact, new_slack
        else:
            self.active_set_failures += 1
        contact = np.where(in_contact, contact, 0.0)
        u_new = u_free
        for k, c in enumerate(contacts):
            if contact[k] and c.on_line:
                start = c.response.start
                u_new[start:start + g[k].shape[0]] += omega * contact[k] * g[k]
        for j in np.flatnonzero(slack):
            self._dropper_response[j].add_to(u_new, omega * s[j])
        self._slack = slack
        self._slack_force = np.where(slack, s, 0.0)
        return contact, u_new

    def _contact_coupling(self, k: int, l: int, g) -> float:
        """N_k . g_l: how contact l's force moves the wire under contact k."""
        ck, cl = self._contacts[k], self._contacts[l]
        if not (ck.on_line and cl.on_line):
            return 0.0
        if k == l:
            return float(ck.n @ ck.element.self_block @ ck.n)
        values = LocalResponse(cl.response.start, g[l]).at(ck.element.dofs)
        return float(ck.n @ values)

    def _solve_active(self, in_contact, slack, g, coupling, head_free, w_free, z0, t0, kk, du_free, omega,
                      prescribed):
        """Forces of the active contacts and slack droppers (a small dense solve).

        contact k:  P_k (1/kc - c_k) + omega sum_l (N_k . g_l) P_l + omega sum_j (N_k . h_j) s_j
                      = head_free_k - z0_k - N_k . u_free
        dropper j:  s_j - kk_j omega [sum_l (d_j . g_l) P_l + sum_i (d_j . h_i) s_i] = t0_j + kk_j d_j . u_free
        with N_k . h_j = d_j . g_k (A is symmetric).
        """
        n_p = self.n_pantographs
        contact = np.zeros(n_p)
        s = np.zeros(len(kk))
        sj = np.flatnonzero(slack)
        if prescribed:
            contact[:] = np.where(in_contact, self.prescribed_force_n, 0.0)
            ci = np.zeros(0, dtype=int)
            known_du = du_free + omega * (coupling.T @ contact)
        else:
            ci = np.flatnonzero(in_contact)
            known_du = du_free
        nc = len(ci)
        if nc + len(sj) == 0:
            return contact, s
        kc = self.cfg.contact_stiffness_n_m
        if nc == 1 and not len(sj):  # the common case: one contact, no slack dropper
            k = ci[0]
            diag = 1.0 / kc - self._head_compliance[k] + omega * self._contact_coupling(k, k, g)
            contact[k] = (head_free[k] - z0[k] - w_free[k]) / diag
            return contact, s
        mat = np.zeros((nc + len(sj), nc + len(sj)))
        rhs = np.zeros(nc + len(sj))
        for r, k in enumerate(ci):
            mat[r, r] = 1.0 / kc - self._head_compliance[k]
            for col, l in enumerate(ci):
                mat[r, col] += omega * self._contact_coupling(k, l, g)
            rhs[r] = head_free[k] - z0[k] - w_free[k]
        if len(sj):
            cks = coupling[ci][:, sj]
            mat[:nc, nc:] = omega * cks
            mat[nc:, :nc] = -(kk[sj] * omega)[:, None] * cks.T
            mat[nc:, nc:] = -(kk[sj] * omega)[:, None] * self._dropper_coupling[sj][:, sj]
            mat[nc:, nc:].flat[::len(sj) + 1] += 1.0
            rhs[nc:] = t0[sj] + kk[sj] * known_du[sj]
        _lu, _piv, sol, info = dgesv(mat, rhs)
        if info:
            raise np.linalg.LinAlgError(f"singular contact/dropper system (info={info})")
        contact[ci] = sol[:nc]
        s[sj] = sol[nc:]
        return contact, s

    # ------------------------------------------------------------------ output
    def _result(self, x: list[float]) -> StepResult:
        span, n_spans = self.cfg.line.span_length_m, self.cfg.line.n_spans
        n = self.panto.n
        state, origin, time_s = self._panto_state, self._origin_m, self.time_s
        samples = []
        history = self._history
        row = history.next_row()
        forces, actuators = self._contact_force.tolist(), self._actuator_list
        for k, (name, (b, t)) in enumerate(zip(self.pantograph_names, self._mass_ranges)):
            c = self._contacts[k]
            uplift = self._uplift(k, c)
            support = int(min(max(round(x[k] / span), 0), n_spans))
            s_uplift = self._support_uplift(k, support)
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

    def _uplift(self, k: int, c: ContactPoint) -> float:
        """Contact-wire uplift at pantograph k's contact point (0 off the line)."""
        return c.wire(self.u)

    def _support_uplift(self, k: int, support: int) -> float:
        """Uplift of the contact wire at support `support` (0 at a fixed end)."""
        sdof = self._support_dofs[support]
        return self.u.item(sdof) if sdof >= 0 else 0.0

    def dropper_forces(self) -> np.ndarray:
        """Tension in every dropper now [N] (0 when slack; never negative when
        droppers are tension-only)."""
        beta_r = self._rayleigh[1]
        linear = self._dropper_t0 + self._dropper_k * (self._du + beta_r * self._dv)
        return linear - self._slack_force

    @property
    def slack_droppers(self) -> np.ndarray:
        return self._slack.copy()

    @property
    def pantograph_heights(self) -> np.ndarray:
        return self._panto_state[: self.panto.n].copy()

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
        """EN 50318 statistics per pantograph over the analysed window (in continuous mode: everything from
        the window's start on, which is running_statistics(): the history there is a ring of recent steps)."""
        if self.continuous:
            return self.running_statistics()
        out = []
        window = self.window_m
        for k in range(self.n_pantographs):
            h = self.history(k)
            try:
                out.append(contact_statistics(h["time"], h["x"], h["force"], h["uplift"], window,
                                              support_x_m=h["support_x"], support_uplift_m=h["support_uplift"],
                                              cutoff_hz=self.cfg.analysis.filter_cutoff_hz))
            except ValueError:
                out.append(None)
        return tuple(out)

    def running_statistics(self) -> tuple[ContactStatistics | None, ...]:
        """statistics() to round-off, at a cost that does not grow with the run (statistics.py,
        RunningContactStatistics): for reports while the simulation runs. Covers every step since reset(),
        also beyond a continuous run's history ring."""
        if self._history.count > self._running_fed:
            self._feed_running_statistics()
        return tuple(running.result() for running in self._running)

    def energy(self) -> float:
        """Kinetic + elastic energy of the catenary's dynamic displacement
        (one-step path only: the fast path keeps no velocities)."""
        if self.fast:
            raise RuntimeError("velocities are not kept on the fast path; build with fast=False")
        return 0.5 * float(self.v @ (self._M @ self.v)) + 0.5 * float(self.u @ (self._K @ self.u))

    def set_catenary_state(self, u: np.ndarray, v: np.ndarray) -> None:
        """Start the catenary from a given displacement and velocity, with the
        consistent acceleration (one-step path, for free-vibration checks)."""
        if self.fast:
            raise RuntimeError("set_catenary_state needs fast=False")
        alpha_r, beta_r = self._rayleigh
        self.u, self.v = np.array(u, dtype=float), np.array(v, dtype=float)
        force = -(self._K @ self.u) - alpha_r * (self._M @ self.v) - beta_r * (self._K @ self.v)
        from scipy.sparse.linalg import spsolve
        self.a = spsolve(self.model.M.tocsc(), force)
        self._du = self.u[self._md] - self.u[self._cd]
        self._dv = self.v[self._md] - self.v[self._cd]
        self._da = self.a[self._md] - self.a[self._cd]

    # ------------------------------------------------------------------ continuous mode
    def _recycle_span_if_due(self) -> None:
        """Moving window: once the leading pantograph is past the middle of the
        line plus one span, drop the rear span and append an undisturbed one
        ahead (zero dynamic displacement: the static equilibrium)."""
        line = self.cfg.line
        if self._travel_m - self._offset_min - self._origin_m < (line.n_spans // 2 + 1) * line.span_length_m:
            return
        m = self.model
        shift = DOFS_PER_NODE * m.nodes_per_span

        def moved(vec):
            full = m.full_vector(vec)
            out = np.zeros_like(full)
            out[:-shift] = full[shift:]
            return out[m.free_mask]

        self.u, self.u_prev, self.v, self.a = (moved(v) for v in (self.u, self.u_prev, self.v, self.a))
        self._y, self._y_prev = self._A @ self.u, self._A @ self.u_prev
        self._Mu, self._Mu_prev = self._M @ self.u, self._M @ self.u_prev
        if self.fast:  # M u holds the background load's share (see _add_background_load)
            self._Mu += self._background_share
            self._Mu_prev += self._background_share
        per_span = len(line.dropper_positions_m)

        def moved_droppers(arr):
            out = np.zeros_like(arr)
            out[:-per_span] = arr[per_span:]
            return out

        self._slack, self._slack_force = moved_droppers(self._slack), moved_droppers(self._slack_force)
        self._du, self._dv, self._da = (moved_droppers(a) for a in (self._du, self._dv, self._da))
        self._origin_m += line.span_length_m
        # (the element cache stays: it belongs to the mesh, which does not move)
        self._contacts = self._contact_points(self._mesh_positions().tolist())
        # The force records of the last two steps belong to the shifted mesh:
        # rebuild them there (dofs move with the shift; loads that fall off are dropped).
        self._loads = self._shift_loads(self._loads, shift)
        self._loads_prev = self._shift_loads(self._loads_prev, shift)
        if self.fast:  # y holds A u - F (see _advance_fast)
            np.add.at(self._y, self._loads[0], -self._loads[1])
            np.add.at(self._y_prev, self._loads_prev[0], -self._loads_prev[1])
        self._slack_set = self._solver.slack_set(self._slack)

    def _shift_loads(self, loads, shift_full: int):
        m = self.model
        dofs, vals = loads
        if not len(dofs):
            return loads
        full = np.flatnonzero(m.free_mask)[dofs] - shift_full
        keep = full >= 0
        new = m.free_index[full[keep]]
        ok = new >= 0
        return new[ok], vals[keep][ok]
