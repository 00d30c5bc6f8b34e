"""Contact forces and slack-dropper corrections of one time step: the fast
path's solver (``Simulation(fast=True)``; the plain path keeps the reference
solver in simulation.py, and test/test_core_fastpath.py checks the two agree).

After the catenary predictor ``u_free`` (every known load applied), the
unknowns are the forces P_k of the pantographs in contact and the corrections
s_j of the slack droppers (a force pair that cancels dropper j's force). Both
act on the wires through local responses, g_k = A^-1 N_k^T and h_j = A^-1 d_j,
so the conditions are a small dense system (equations in
Simulation._solve_active):

    contact k:  a_k P_k + sum_{l != k} (N_k . g_l) P_l + c_k[S] . s = r_k
    dropper j:  -kk_j sum_k c_kj P_k + (B_SS s)_j                 = t_j

with c_kj = d_j . g_k, B = I - diag(kk) D, D_ij = d_i . h_j, and t the dropper
forces without corrections. How it is kept cheap:

- B_SS depends on the slack set S only; S changes every few tens of steps, so
  B_SS^-1 (and the other per-set arrays) are cached per set (`SlackSet`), and
  the system is solved by its Schur complement on the contacts: a scalar
  division for one pantograph.
- The active-set loop (who is in contact, which droppers are slack) starts
  from the previous step's sets and usually ends after its first pass. A
  dropper is slack when its force t + kk (d . (sum P g + sum s h)) is negative,
  which for a dropper already slack is its own s_j (the same number).
- Every per-step quantity is a handful of numpy calls on arrays of the
  droppers' length; nothing of the length of the mesh except the final
  superposition on the responses' windows.
"""
from __future__ import annotations

import numpy as np

MAX_ACTIVE_SET_PASSES = 30
#: slack sets kept; a run visits a few hundred
SLACK_SET_CACHE_SIZE = 4096
_EMPTY = np.zeros(0)


class SlackSet:
    """One set S of slack droppers and what the solve needs of it."""
    __slots__ = ("mask", "index", "size", "binv", "binv_kk", "coupling", "patches", "load_dofs")

    def __init__(self, mask: np.ndarray, solver: "ConstraintSolver"):
        self.mask = mask.copy()
        self.mask.flags.writeable = False
        idx = np.flatnonzero(mask)
        self.index, self.size = idx, len(idx)
        kk = solver.kk[idx]
        block = np.eye(self.size) - kk[:, None] * solver.dropper_coupling[np.ix_(idx, idx)]
        self.binv = np.linalg.inv(block) if self.size else np.zeros((0, 0))
        self.binv_kk = self.binv * kk  # B_SS^-1 diag(kk_S)
        self.coupling = np.ascontiguousarray(solver.dropper_coupling[:, idx])  # D[:, S]
        self.patches = self._patches([solver.dropper_responses[j] for j in idx])
        self.load_dofs = np.concatenate([solver.md[idx], solver.cd[idx]])

    @staticmethod
    def _patches(responses) -> list[tuple[int, int, slice, np.ndarray]]:
        """The responses h_j of the set, merged where their windows overlap:
        (start, stop, columns of s, h_j side by side on [start, stop))."""
        groups: list[list[int]] = []
        for i, r in enumerate(responses):
            if groups and r.start <= max(responses[j].start + len(responses[j].values) for j in groups[-1]):
                groups[-1].append(i)
            else:
                groups.append([i])
        patches = []
        for g in groups:
            start = min(responses[i].start for i in g)
            stop = max(responses[i].start + len(responses[i].values) for i in g)
            h = np.zeros((stop - start, len(g)))
            for col, i in enumerate(g):
                r = responses[i]
                h[r.start - start:r.start - start + len(r.values), col] = r.values
            patches.append((start, stop, slice(g[0], g[-1] + 1), h))
        return patches


class ConstraintSolver:
    """The contact/slack-dropper solve of a Simulation (see the module docstring).

    contact_diag: 1/k_contact - head compliance, per pantograph; dropper_coupling: D;
    dropper_kk: the droppers' effective stiffness in the step; dropper_responses:
    h_j (objects with .start and .values); md, cd: the droppers' messenger and
    contact DOFs; prescribed_force_n: a constant force instead of the contact law.
    """

    def __init__(self, contact_diag, dropper_coupling, dropper_kk, dropper_responses, md, cd,
                 slack_enabled: bool, prescribed_force_n: float | None):
        self.contact_diag = [float(v) for v in contact_diag]
        self.dropper_coupling = dropper_coupling
        self.kk = dropper_kk
        self.dropper_responses = dropper_responses
        self.md, self.cd = md, cd
        self.slack_enabled = slack_enabled
        self.prescribed_force_n = prescribed_force_n
        self._sets: dict[bytes, SlackSet] = {}

    def slack_set(self, mask: np.ndarray) -> SlackSet:
        key = mask.tobytes()
        s = self._sets.get(key)
        if s is None:
            if len(self._sets) >= SLACK_SET_CACHE_SIZE:
                self._sets.clear()
            s = self._sets[key] = SlackSet(mask, self)
        return s

    # ------------------------------------------------------------------
    def solve(self, contacts, u_free: np.ndarray, head_free: list[float], t0: np.ndarray,
              in_contact: list[bool], slack: SlackSet):
        """Solve the step's constraints and superpose them on ``u_free`` (in place).

        contacts: the step's contact points (on_line, element, n, static_height,
        response); head_free: panhead heights without contact force (floats); t0: dropper
        forces at zero elongation change (t = t0 + kk du); in_contact, slack: the
        previous step's sets. Returns (contact forces, s on slack.index, dropper
        elongations du with all forces, slack set, converged)."""
        du_free = u_free[self.md]
        du_free -= u_free[self.cd]
        if len(contacts) == 1 and self.prescribed_force_n is None:
            force, s, du_new, slack, converged = self._solve_single(contacts[0], u_free, head_free[0], t0,
                                                                    in_contact[0], slack, du_free)
        else:
            force, s, du_new, slack, converged = self._solve_general(contacts, u_free, head_free, t0, in_contact,
                                                                     slack, du_free)
        self._superpose(contacts, force, s, slack, u_free)
        return force, s, du_new, slack, converged

    def _next_slack_set(self, du_new, t0, slack: SlackSet) -> SlackSet:
        """The droppers whose linear force law would be in compression (the current set when
        droppers are not tension-only)."""
        if not self.slack_enabled:
            return slack
        tension = self.kk * du_new
        tension += t0
        return self.slack_set(tension < 0.0)

    def _solve_single(self, c, u_free, head, t0, in_contact: bool, slack: SlackSet, du_free):
        """The active-set loop for one pantograph under the contact law (the
        common case), in scalars where the general loop has small matrices."""
        kk = self.kk
        tension_free = None  # (only a slack set needs it: made on first use)
        coupling = np.zeros(len(kk))
        a, r = self.contact_diag[0], head
        if c.on_line:
            el, n = c.element, c.n
            a += float(n.dot(el.self_block.dot(n)))
            r = r - c.static_height - float(n.dot(u_free[el.dofs]))
            coupling[el.near_droppers] = el.dropper_coupling.dot(n)
        for attempt in range(MAX_ACTIVE_SET_PASSES):
            p = 0.0
            if slack.size:
                if tension_free is None:
                    tension_free = kk * du_free
                    tension_free += t0
                s = slack.binv.dot(tension_free[slack.index])  # with P = 0
                q = coupling[slack.index]
                if in_contact:
                    y_c = slack.binv_kk.dot(q)
                    p = (r - float(q.dot(s))) / (a + float(q.dot(y_c)))
                    y_c *= p
                    s += y_c
                du_new = coupling * p
                du_new += du_free
                du_new += slack.coupling.dot(s)
                gap = 0.0 if in_contact else r - float(q.dot(s))
            else:
                s = _EMPTY
                if in_contact:
                    p = r / a
                du_new = coupling * p
                du_new += du_free
                gap = r
            new_contact = p > 0.0 if in_contact else gap > 0.0
            new_slack = self._next_slack_set(du_new, t0, slack)
            converged = new_slack is slack and new_contact == in_contact
            if converged or attempt == MAX_ACTIVE_SET_PASSES - 1:
                break  # (not converged: keep the last solve, a consistent pair of sets and forces)
            in_contact, slack = new_contact, new_slack
        return np.array([p]), s, du_new, slack, converged

    def _solve_general(self, contacts, u_free, head_free, t0, in_contact, slack, du_free):
        """The active-set loop for any number of pantographs (and prescribed forces)."""
        kk = self.kk
        diag, rhs, coupling = self._contact_terms(contacts, u_free, head_free)
        cross = self._cross_terms(contacts) if len(contacts) > 1 else None
        prescribed = self.prescribed_force_n is not None
        if prescribed:  # known forces: they go into the dropper side's right-hand side
            known = np.array([self.prescribed_force_n if c.on_line else 0.0 for c in contacts])
            du_free += known.dot(coupling)
        tension_free = kk * du_free
        tension_free += t0
        for attempt in range(MAX_ACTIVE_SET_PASSES):
            if prescribed:
                force, s = known, (slack.binv.dot(tension_free[slack.index]) if slack.size else _EMPTY)
                du_new = du_free.copy()
            else:
                force, s = self._solve_active(in_contact, slack, diag, rhs, coupling, cross, tension_free)
                du_new = force.dot(coupling)
                du_new += du_free
            if slack.size:
                du_new += slack.coupling.dot(s)
            new_slack = self._next_slack_set(du_new, t0, slack)
            new_contact = in_contact if prescribed else self._contact_test(in_contact, force, s, slack, rhs,
                                                                           coupling, cross)
            converged = new_slack is slack and new_contact == in_contact
            if converged or attempt == MAX_ACTIVE_SET_PASSES - 1:
                break  # (not converged: keep the last solve, a consistent pair of sets and forces)
            in_contact, slack = new_contact, new_slack
        return force, s, du_new, slack, converged

    @staticmethod
    def _superpose(contacts, force, s, slack, u):
        for k, c in enumerate(contacts):
            if c.on_line and force[k]:
                r = c.response
                u[r.start:r.start + r.values.shape[0]] += r.values.dot(force[k] * c.n)
        for start, stop, cols, h in slack.patches:
            u[start:stop] += h.dot(s[cols])

    def _contact_terms(self, contacts, u_free, head_free):
        """a_k, r_k and c_k (full dropper length) of every pantograph."""
        diag = list(self.contact_diag)
        rhs = list(head_free)
        coupling = np.zeros((len(contacts), len(self.kk)))
        for k, c in enumerate(contacts):
            if c.on_line:
                el, n = c.element, c.n
                diag[k] += float(n.dot(el.self_block.dot(n)))
                rhs[k] = rhs[k] - c.static_height - float(n.dot(u_free[el.dofs]))
                coupling[k, el.near_droppers] = el.dropper_coupling.dot(n)
        return diag, rhs, coupling

    @staticmethod
    def _cross_terms(contacts) -> np.ndarray:
        """N_k . g_l for k != l: nonzero only when two contact windows overlap."""
        n_p = len(contacts)
        cross = np.zeros((n_p, n_p))
        for l, cl in enumerate(contacts):
            if not cl.on_line:
                continue
            start, stop = cl.response.start, cl.response.start + cl.response.values.shape[0]
            for k, ck in enumerate(contacts):
                if k == l or not ck.on_line:
                    continue
                dofs = ck.element.dofs
                ok = (dofs >= start) & (dofs < stop)
                if ok.any():
                    g = cl.response.values[dofs[ok] - start] @ cl.n
                    cross[k, l] = float(ck.n[ok] @ g)
        return cross

    def _solve_active(self, in_contact, slack, diag, rhs, coupling, cross, tension_free):
        """(P, s) for the given sets: s = y_t + Y_c P from the dropper rows, then
        the Schur complement on the contacts."""
        force = np.zeros(len(diag))
        active = [k for k, on in enumerate(in_contact) if on]
        y_t = slack.binv.dot(tension_free[slack.index]) if slack.size else _EMPTY
        if not active:
            return force, y_t
        if len(active) == 1:
            k = active[0]
            if not slack.size:
                force[k] = rhs[k] / diag[k]
                return force, _EMPTY
            q = coupling[k, slack.index]
            y_c = slack.binv_kk.dot(q)
            p = (rhs[k] - float(q.dot(y_t))) / (diag[k] + float(q.dot(y_c)))
            force[k] = p
            y_c *= p
            y_c += y_t
            return force, y_c
        a = np.diag(np.array(diag)[active]) + cross[np.ix_(active, active)]
        r = np.array(rhs)[active]
        if slack.size:
            q = coupling[np.ix_(active, slack.index)]
            y_c = slack.binv_kk @ q.T
            a += q @ y_c
            r -= q @ y_t
            force[active] = np.linalg.solve(a, r)
            return force, y_t + y_c @ force[active]
        force[active] = np.linalg.solve(a, r)
        return force, _EMPTY

    @staticmethod
    def _contact_test(in_contact, force, s, slack, rhs, coupling, cross):
        """Who is in contact after this pass: P > 0 for those in contact, a
        positive gap (the head above the wire) for the others."""
        new = []
        for k, on in enumerate(in_contact):
            if on:
                new.append(bool(force[k] > 0.0))
                continue
            gap = rhs[k]
            if cross is not None:
                gap -= float(cross[k] @ force)
            if slack.size:
                gap -= float(coupling[k, slack.index].dot(s))
            new.append(gap > 0.0)
        return new
