"""Pantograph–catenary interaction in time, and static responses of the catenary.

Each Newmark step of the catenary is one solve with the once-factorized K_eff, plus two kinds of
nonlinearity that only touch a few numbers:

- Slack droppers. The matrices hold every dropper taut; a dropper whose force
  ``T = f_static + k dl + c dl_dot`` (dl = u_messenger - u_contact, c its share of the Rayleigh
  damping) would be negative gets a correction force pair that cancels its linear force, so it
  transmits nothing. With D = K_eff^-1 B (B the dropper
  elongation operator, one column per dropper, precomputed once) and A = B^T D, the tensions of a
  trial slack set S follow from a |S| x |S| solve; an active-set loop (bounded) repeats until
  the set that is slack is the set that was assumed.
- The contact. For a fixed slack set the wire's displacement at the contact point is affine in
  the contact force, w = w0 + F w1, because the step is a linear solve: w1 = N^T K_eff^-1 N with
  N the Hermite weights of the element under the pantograph. K_eff^-1 restricted to that
  element's four DOFs is computed when the pantograph enters the element (about every 15
  steps), so the contact costs no solve per step. The scalar law is solved by
  :func:`~panto_casadi.catenary.coupling.solve_contact` against any :class:`Pantograph`.

The full displacement is assembled once per step from the base solve, the dropper corrections
and the contact response.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse.linalg as spla

from ..errors import SolverError
from . import guards
from .compiled_loop import BLOCK_MAX, CompiledLoop, block_size, trial_of
from .config import KMH, CatenaryCase, check_speed
from .coupling import Pantograph, solve_contact
from .model import CatenaryModel, build_model
from .newmark import BandedCholesky, Newmark
from .stats import lowpass


@dataclass(frozen=True)
class InteractionResult:
    """Time histories of one pass of the pantograph. Arrays have one entry per time step,
    starting at t = 0 (the pantograph at rest under its static force at ``x[0]``)."""

    speed_kmh: float
    dt: float                    # time step [s]
    t: np.ndarray                # time [s]
    x: np.ndarray                # contact point abscissa [m]
    force: np.ndarray            # contact force, raw [N]
    force_filtered: np.ndarray   # contact force, zero-phase low-pass [N]
    panhead: np.ndarray          # panhead displacement from its static position, up [m]
    wire: np.ndarray             # contact-wire displacement under the pantograph, from its
                                 # static position, up [m]
    support_x: np.ndarray        # mast abscissae [m]
    uplift: np.ndarray           # contact-wire uplift at each mast over time (n_t, n_masts) [m]
    contact_lost: np.ndarray     # True where the contact force is zero
    slack: np.ndarray            # number of slack droppers at each step
    section: tuple[float, float]  # abscissae bounding the statistics section [m]
    filter_hz: float             # cut-off used for force_filtered [Hz]
    diagnostics: dict = field(default_factory=dict)
    uplift_mask: np.ndarray | None = None  # (n_t, n_masts): where this pantograph is the one
                                           # nearest to the mast (None: everywhere)


# --------------------------------------------------------------------------- active set


def _slack_tensions(S: np.ndarray, A: np.ndarray, k: np.ndarray, f: np.ndarray,
                    d0: np.ndarray, H: np.ndarray | None):
    """Tensions of the slack set S as T0 + T1 F, F the pantographs' contact forces (T1 None
    without ``H``, the droppers' elongations per unit contact force, one column per
    pantograph).

    For j in S the correction force equals the linear tension f_j + k_j delta_j, and delta_S =
    d0_S + H_S F + A_SS T_S, so (I - k_S A_SS) T_S = f_S + k_S (d0_S + H_S F). The matrix is
    nonsingular: it is the structure with those droppers removed, still positive definite.
    """
    if len(S) == 1 and H is not None:  # the common case, without the small-matrix machinery
        j = S[0]
        m = 1.0 - k[j] * A[j, j]
        return np.array([(f[j] + k[j] * d0[j]) / m]), (k[j] * H[j] / m)[None, :]
    kS = k[S]
    Mx = np.eye(len(S)) - kS[:, None] * A[np.ix_(S, S)]
    if H is None:
        return np.linalg.solve(Mx, f[S] + kS * d0[S]), None
    sol = np.linalg.solve(Mx, np.column_stack([f[S] + kS * d0[S], kS[:, None] * H[S]]))
    return sol[:, 0], sol[:, 1:]


class _Droppers:
    """The dropper operator B (elongation = u_mw - u_cw) against one factorized matrix."""

    def __init__(self, model: CatenaryModel, solve: Callable[[np.ndarray], np.ndarray]):
        n, nd = model.n_dof, model.n_droppers
        B = np.zeros((n, nd))
        B[model.dropper_mw, np.arange(nd)] = 1.0
        B[model.dropper_cw, np.arange(nd)] = -1.0
        self.cw, self.mw = model.dropper_cw, model.dropper_mw
        self.k = model.dropper_k
        self.c = model.dropper_c
        self.f = model.dropper_tension
        self.D = solve(B)                                 # (n, nd)
        self.DT = np.ascontiguousarray(self.D.T)          # rows for cheap gathers
        self.A = self.D[self.mw] - self.D[self.cw]        # B^T D, (nd, nd)

    def elongation(self, u: np.ndarray) -> np.ndarray:
        return u[self.mw] - u[self.cw]


# --------------------------------------------------------------------------- statics


class StaticSolver:
    """Static response of the catenary (from its gravity equilibrium) to vertical point forces
    on the contact wire, slack droppers included."""

    def __init__(self, model: CatenaryModel, max_iter: int = 100):
        self.model = model
        self.factor = BandedCholesky(model.K)
        self.drop = _Droppers(model, self.factor.solve)
        self.max_iter = max_iter

    def load_vector(self, x: float, force: float) -> np.ndarray:
        _, dofs, N = self.model.contact_shapes(np.array([x]))
        f = np.zeros(self.model.n_dof)
        ok = dofs[0] >= 0
        f[dofs[0][ok]] = force * N[0][ok]
        return f

    def solve(self, load: np.ndarray):
        """Displacement (n_dof,), dropper tensions (>= 0) and slack mask under ``load`` [N]."""
        d = self.drop
        u0 = self.factor.solve(load)
        d0 = d.elongation(u0)
        slack = np.zeros(len(d.f), dtype=bool)
        for _ in range(self.max_iter):
            S = np.flatnonzero(slack)
            T = _slack_tensions(S, d.A, d.k, d.f, d0, None)[0] if S.size else np.zeros(0)
            lin = d.f + d.k * (d0 + d.A[:, S] @ T)
            new = lin < 0
            if np.array_equal(new, slack):
                break
            slack = new
        else:  # pragma: no cover - cycling of the active set
            raise SolverError(f"static slack-dropper active set did not settle in "
                              f"{self.max_iter} passes")
        u = u0 + d.DT[S].T @ T if S.size else u0
        return u, np.maximum(lin, 0.0), slack

    def uplift(self, x: float, force: float) -> float:
        """Contact-wire uplift at x under an upward force there [m]."""
        u, _, _ = self.solve(self.load_vector(x, force))
        _, dofs, N = self.model.contact_shapes(np.array([x]))
        ok = dofs[0] >= 0
        return float(N[0][ok] @ u[dofs[0][ok]])


def elasticity(model: CatenaryModel, xs, force: float = 1.0) -> np.ndarray:
    """Static uplift per newton [m/N] under an upward ``force`` [N] at each abscissa."""
    s = StaticSolver(model)
    return np.array([s.uplift(float(x), force) / force for x in np.atleast_1d(xs)])


# --------------------------------------------------------------------------- dynamics


class CatenaryStepper:
    """Newmark steps of the catenary with slack droppers and, optionally, a pantograph in
    contact at a given point. K_eff is factorized once per model and time step."""

    def __init__(self, model: CatenaryModel, dt: float, max_slack_iterations: int = 30):
        self.model = model
        self.dt = dt
        self.newmark = Newmark(model.M, model.C, model.K, dt)
        self.drop = _Droppers(model, self.newmark.solve)
        self.thr = -self.drop.f / self.drop.k  # a dropper is slack below this elongation [m]
        # a dropper is a tension-only Kelvin-Voigt bar: it transmits max(0, f + k dl + c dl_dot)
        # (c = beta k, its share of the Rayleigh damping). With Newmark's dl_dot = a1 (dl -
        # dl_n) - dl_dot_n = a1 dl - B^T q_n the linear force is (f - c B^T q_n) + (k + a1 c) dl
        # at the end of the step: affine in the new elongation, like a spring
        self.k_step = self.drop.k + self.newmark.a1 * self.drop.c
        self.damped = bool(self.drop.c.any())
        self.max_iter = max_slack_iterations
        self.S = np.zeros(0, dtype=int)        # slack droppers after the last step
        self.unsettled = 0                     # steps whose active set hit max_iter
        self.max_passes = 0
        self.uncoupled = 0                     # steps whose pantographs' forces did not settle
        self._E = np.zeros((model.n_dof, 4))
        self._elements: list = []              # per pantograph, the element it is on

    def start(self, u: np.ndarray, v: np.ndarray | None = None,
              load: np.ndarray | None = None, slack: np.ndarray | None = None) -> None:
        """State at t = 0: displacement from the static equilibrium, velocity (default 0) and
        the external load acting then (default none); the acceleration follows from the
        equations of motion, so a state released from a deflected shape starts consistently
        (Newmark's energy balance needs it) and a static equilibrium starts at rest."""
        m, d = self.model, self.drop
        n = m.n_dof
        v = np.zeros(n) if v is None else np.asarray(v, dtype=float)
        S = np.flatnonzero(slack) if slack is not None else np.zeros(0, dtype=int)
        r = -(m.K @ u) - m.C @ v
        if load is not None:
            r += load
        if S.size:  # a slack dropper's correction cancels its linear force
            T = d.f[S] + d.k[S] * d.elongation(u)[S] + d.c[S] * d.elongation(v)[S]
            np.add.at(r, d.mw[S], T)
            np.add.at(r, d.cw[S], -T)
        a = spla.spsolve(m.M.tocsc(), r)
        self.newmark.set_state(u, v, a)
        self.S = S

    @property
    def u(self) -> np.ndarray:
        return self.newmark.u

    def enter(self, dofs: np.ndarray, i: int = 0) -> None:
        """Prepare pantograph ``i``'s contact on an element (reduced DOFs, 4): K_eff^-1 on its
        columns."""
        d = self.drop
        E = self._E
        E[:] = 0.0
        E[dofs, np.arange(4)] = 1.0  # a pinned DOF's column is unused (its weight is 0)
        G4 = self.newmark.solve(E)
        while len(self._elements) <= i:
            self._elements.append(None)
        self._elements[i] = (dofs, G4, G4[d.mw] - G4[d.cw], G4[dofs], d.DT[:, dofs].T)

    def step(self, pantographs: Sequence[Pantograph] = (), weights: Sequence[np.ndarray] = (),
             gap0: Sequence[float] = (), stiffness: float = 0.0, guess: Sequence[float] = ()):
        """Advance one step. With pantographs: pantograph i in contact on the element last
        ``enter``-ed for i, with Hermite ``weights[i]`` (4), the penetration ``gap0[i]`` [m] that
        the static geometry gives and the penalty ``stiffness`` [N/m]; ``guess[i]`` starts its
        contact solve [N]. Every pantograph is committed. Returns arrays, one entry per
        pantograph: (contact force [N], panhead displacement [m], wire displacement at the
        contact point [m]).

        The wire's displacements at the contact points are affine in the contact forces, w = w0
        + W F with W the (symmetric) step compliance between the points, slack droppers
        included; the unilateral laws are solved pantograph by pantograph (Gauss-Seidel) until
        no pantograph's input moves its force by more than the contact tolerance. One
        pantograph is one scalar solve, as before; at the spacing of a train (tens of metres)
        W's off-diagonal terms vanish (K_eff^-1 decays over centimetres) and the forces couple
        through the wire's motion only.
        """
        d = self.drop
        A, k = d.A, self.k_step
        if self.damped:
            q = self.newmark.q
            f0 = d.f - d.c * (q[d.mw] - q[d.cw])
            thr = -f0 / k  # the linear force f0 + k dl pushes below this elongation
        else:
            f0, thr = d.f, self.thr
        u0 = self.newmark.solve(self.newmark.history())
        d0 = u0[d.mw] - u0[d.cw]
        P = len(pantographs)
        if P:
            els = self._elements[:P]
            wc0 = np.array([weights[i] @ u0[els[i][0]] for i in range(P)])
            W = np.empty((P, P))
            for i in range(P):
                W[i, i] = weights[i] @ els[i][3] @ weights[i]
                for j in range(P):
                    if j != i:
                        W[i, j] = weights[i] @ els[j][1][els[i][0]] @ weights[j]
            H = np.column_stack([els[i][2] @ weights[i] for i in range(P)])
            dc = np.array([weights[i] @ els[i][4] for i in range(P)])
        else:
            H = None
        F = np.zeros(P)
        z = np.zeros(P)
        w0 = np.zeros(P)
        w1 = np.zeros((P, P))
        S = self.S
        passes = 0
        while True:
            passes += 1
            if S.size:
                T0, T1 = _slack_tensions(S, A, k, f0, d0, H)
            if P:
                if S.size:
                    w0, w1 = wc0 + dc[:, S] @ T0, W + dc[:, S] @ T1
                else:
                    w0, w1 = wc0, W
                F, z = self._contact(pantographs, gap0, w0, w1, stiffness, guess)
                dlt = d0 + H @ F
                TS = T0 + T1 @ F if S.size else None
            else:
                dlt = d0.copy()
                TS = T0 if S.size else None
            if S.size:
                dlt += A[:, S] @ TS
            S_new = np.flatnonzero(dlt < thr)
            if S_new.size == S.size and (S_new == S).all():
                break
            if passes == self.max_iter:  # keep the last consistent solve, count the step
                self.unsettled += 1
                break
            S = S_new
        self.max_passes = max(self.max_passes, passes)
        for i in range(P):  # the base solve becomes the new displacement in place
            u0 += self._elements[i][1] @ (F[i] * weights[i])
        if S.size:
            u0 += TS @ d.DT[S]
        self.newmark.advance(u0)
        self.S = S
        for p in pantographs:
            p.commit()
        return F, z, w0 + w1 @ F

    def _contact(self, pantographs, gap0, w0, W, stiffness, guess, max_sweeps: int = 50,
                 tol: float = 1e-10):
        """The contact forces of every pantograph for wire displacements w = w0 + W F:
        Gauss-Seidel over the pantographs, each a scalar :func:`solve_contact` with the others'
        forces held. A pantograph is solved again only when the others' forces moved its
        input by more than ``tol`` in force, so its last trial is at the force returned."""
        P = len(pantographs)
        F = np.array(guess, dtype=float)
        z = np.zeros(P)
        used = np.full(P, np.nan)
        for sweep in range(max_sweeps):
            moved = False
            for i in range(P):
                w0i = w0[i] + sum(W[i, j] * F[j] for j in range(P) if j != i)
                if sweep and abs(w0i - used[i]) * stiffness <= tol * max(1.0, abs(F[i])):
                    continue
                F[i], z[i], _ = solve_contact(pantographs[i], self.dt, gap0[i], w0i, W[i, i],
                                              stiffness, guess=guess[i])
                used[i] = w0i
                moved = True
            if not moved or P == 1:
                return F, z
        self.uncoupled += 1  # pragma: no cover - only for pantographs centimetres apart
        return F, z

    def dropper_tensions(self) -> np.ndarray:
        """Force every dropper transmits now, static + elastic + damping, zero when slack
        [N]."""
        d = self.drop
        return np.maximum(d.f + d.k * d.elongation(self.u)
                          + d.c * d.elongation(self.newmark.velocity), 0.0)

    def energy(self) -> float:
        """Kinetic plus potential energy measured from the static equilibrium [J], with the
        slack droppers' true (tension-only) potential."""
        m, d, nm = self.model, self.drop, self.newmark
        u, v = nm.u, nm.velocity
        dl = d.elongation(u)
        taut = dl >= self.thr
        # a dropper's potential from the static state: int_0^dl (max(0, f + k s) - f) ds
        psi = np.where(taut, 0.5 * d.k * dl**2, -d.f * dl - d.f**2 / (2 * d.k))
        return float(0.5 * v @ (m.M @ v) + 0.5 * u @ (m.K_structure @ u) + psi.sum())


def simulate(case: CatenaryCase, pantograph: Pantograph, speed_kmh: float, *,
             model: CatenaryModel | None = None, x_start: float = 0.0,
             x_end: float | None = None, log: Callable[[str], None] | None = None,
             compiled: bool | None = None) -> InteractionResult:
    """One pass of ``pantograph`` along the catenary of ``case`` at ``speed_kmh``: the train
    of :func:`simulate_train` with this one pantograph."""
    return simulate_train(case, [pantograph], speed_kmh, model=model, x_start=x_start,
                          x_end=x_end, log=log, compiled=compiled)[0]


def simulate_train(case: CatenaryCase, pantographs: Sequence[Pantograph], speed_kmh: float, *,
                   offsets: Sequence[float] | None = None, model: CatenaryModel | None = None,
                   x_start: float = 0.0, x_end: float | None = None,
                   log: Callable[[str], None] | None = None,
                   compiled: bool | None = None) -> tuple[InteractionResult, ...]:
    """One pass of a train of ``pantographs`` along the catenary of ``case`` at ``speed_kmh``.

    ``offsets[i]`` is pantograph i's distance behind the leading one [m] (default all 0 for one
    pantograph; the smallest offset is the leading pantograph). The catenary starts in its
    gravity equilibrium loaded by every pantograph's static force, each pantograph at rest in
    equilibrium with it; the leading contact point starts at ``x_start`` [m] (default the first
    mast) and moves at constant speed until it reaches ``x_end`` (default the last mast); a
    pantograph behind it waits at ``x_start`` until the train has moved its offset, then
    follows at the same speed. ``model`` reuses an already built FE model (it must match
    ``case``). ``log`` receives progress lines, with the time left. Returns one result per
    pantograph, in the order given; the uplift at the masts is the line's, counted for each
    pantograph over the times it is the nearest pantograph to the mast (``uplift_mask``; None
    for one pantograph).
    ``compiled``: run the time loop in C (:mod:`.compiled_loop`); None (default) does when there
    is a C compiler and every pantograph offers a compiled step, False keeps the Python loop
    (the reference the tests compare the C loop with), True requires the C loop.
    """
    P = len(pantographs)
    if P == 0:
        raise ValueError("simulate_train needs at least one pantograph")
    offsets = np.zeros(P) if offsets is None else np.asarray(offsets, dtype=float)
    if offsets.shape != (P,) or not np.all(np.isfinite(offsets)):
        raise ValueError("offsets: one finite distance per pantograph")
    offsets = offsets - offsets.min()
    cat = case.catenary
    check_speed(cat, speed_kmh)
    guards.check_run(case, speed_kmh)  # size, before any work
    for p in pantographs:
        guards.check_static_force(case, p.static_force, "the pantograph's static force")
    num = case.numerics
    t_wall = time.perf_counter()
    if model is None:
        model = build_model(cat, num.element_length)
    t_built = time.perf_counter()
    v = speed_kmh * KMH
    dt = num.time_step
    x_end = cat.length if x_end is None else x_end
    length = float(offsets.max())
    if x_end - x_start - length <= 0.0:
        raise ValueError(f"the train ({length:g} m long) does not fit between {x_start:g} and "
                         f"{x_end:g} m")
    n_steps = int(math.ceil((x_end - x_start) / (v * dt) - 1e-9))
    t = np.arange(n_steps + 1) * dt
    # a pantograph behind the leading one waits at x_start, pressing at rest, until the train
    # has moved its offset: at the first mast (pinned) it loads nothing, so until it leaves
    # the line is in the state of the leading pantograph's single run
    xs = [np.maximum(x_start, np.minimum(x_start + v * t - off, cat.length)) for off in offsets]
    kc = case.contact.stiffness

    # ---- everything that depends on the position only, for all steps at once
    shapes = []
    for x in xs:
        elem, dofs, N = model.contact_shapes(x)
        N = np.where(dofs >= 0, N, 0.0)       # a pinned DOF does not move: weight 0 ...
        dofs = np.where(dofs >= 0, dofs, 0)   # ... at any valid index
        shapes.append((elem, dofs, N))
    stat = StaticSolver(model)
    F0 = np.array([p.static_force for p in pantographs], dtype=float)
    load = sum(stat.load_vector(x[0], f) for x, f in zip(xs, F0))
    u, _, slack = stat.solve(load)
    for p, f in zip(pantographs, F0):
        p.start(f)
    w_start = np.array([float(N[0] @ u[dofs[0]]) for _, dofs, N in shapes])
    gap0 = [model.static_height(x[0]) + w + f / kc - model.static_height(x)
            for x, w, f in zip(xs, w_start, F0)]

    stepper = CatenaryStepper(model, dt, num.max_slack_iterations)
    stepper.start(u, load=load, slack=slack)  # a static equilibrium
    sup = np.where(model.support_cw >= 0, model.support_cw, 0)
    force = np.zeros((P, n_steps + 1))
    panhead = np.zeros((P, n_steps + 1))
    wire = np.zeros((P, n_steps + 1))
    uplift = np.zeros((n_steps + 1, len(sup)))
    n_slack = np.zeros(n_steps + 1, dtype=int)
    force[:, 0], wire[:, 0], uplift[0], n_slack[0] = F0, w_start, u[sup], slack.sum()
    if log:
        log(f"catenary: {model.n_dof} DOFs, {model.n_droppers} droppers, band "
            f"{stepper.newmark.factor.bandwidth}; {n_steps} steps of {dt:g} s at "
            f"{speed_kmh:g} km/h, {P} pantograph{'s' if P > 1 else ''}")
    report = max(1, n_steps // 10)
    trials = [trial_of(p, dt, compiled) for p in pantographs]
    trials = trials if all(tr is not None for tr in trials) else None
    if trials is not None and block_size(stepper.newmark.factor.bandwidth) is None:
        if compiled:  # a band wider than the C loop's blocks: the Python loop only
            raise SolverError(f"compiled interaction loop: the catenary's half-bandwidth "
                              f"{stepper.newmark.factor.bandwidth} is wider than the "
                              f"{BLOCK_MAX} its blocks hold")
        trials = None
    t_loop = time.perf_counter()
    if trials is not None:
        loop = CompiledLoop(stepper, trials, np.stack([e for e, _, _ in shapes], axis=1),
                            np.stack([d for _, d, _ in shapes], axis=1),
                            np.stack([w for _, _, w in shapes], axis=1), np.stack(gap0, axis=1),
                            kc, sup, F0)
        for k0 in range(1, n_steps + 1, report):
            k1 = min(n_steps + 1, k0 + report)
            loop.run(k0, k1)
            if log:
                spent = time.perf_counter() - t_loop
                log(f"  step {k1 - 1}/{n_steps}, x = {xs[0][k1 - 1]:.1f} m, F = "
                    + ", ".join(f"{f:.1f}" for f in loop.force[k1 - 1])
                    + f" N, {loop.nS[0]} slack droppers, {spent:.1f} s, about "
                    f"{spent / (k1 - 1) * (n_steps + 1 - k1):.0f} s left (compiled)")
        loop.finish()
        force[:, 1:], panhead[:, 1:], wire[:, 1:] = (a[1:].T for a in (loop.force, loop.panhead,
                                                                       loop.wire))
        uplift[1:], n_slack[1:] = loop.uplift[1:], loop.n_slack[1:]
        stepper.newmark.set_history(loop.pq, loop.displacement)
        stepper.S = loop.S[: loop.nS[0]].copy()
        stepper.unsettled, stepper.max_passes = loop.unsettled, loop.max_passes
        stepper.uncoupled = loop.uncoupled
    else:
        _python_loop(stepper, pantographs, shapes, gap0, kc, sup, F0, xs, force, panhead, wire,
                     uplift, n_slack, report, t_loop, log)
    uplift *= model.support_cw >= 0  # the end masts are pinned
    t_done = time.perf_counter()

    a = case.analysis
    section = ((a.first_span - 1) * cat.span_length, a.last_span * cat.span_length)
    filtered = [lowpass(f, dt, a.filter_hz, a.filter_order) for f in force]
    if P > 1:  # which pantograph is nearest to each mast at each step
        dist = np.abs(np.stack(xs)[:, :, None] - model.support_x[None, None, :])
        masks = [m for m in (dist == dist.min(axis=0, keepdims=True))]
    else:
        masks = [None]
    t_end = time.perf_counter()
    diagnostics = {"dofs": model.n_dof, "steps": n_steps, "wall_s": t_end - t_wall,
                   "build_s": t_built - t_wall, "setup_s": t_loop - t_built,
                   "loop_s": t_done - t_loop, "filter_s": t_end - t_done,
                   "unsettled_steps": stepper.unsettled,
                   "max_active_set_passes": stepper.max_passes,
                   "uncoupled_steps": stepper.uncoupled,
                   "bandwidth": stepper.newmark.factor.bandwidth,
                   "compiled": trials is not None}
    return tuple(InteractionResult(
        speed_kmh=speed_kmh, dt=dt, t=t, x=xs[i], force=force[i],
        force_filtered=filtered[i],
        panhead=panhead[i], wire=wire[i], support_x=model.support_x, uplift=uplift,
        contact_lost=force[i] <= 0.0, slack=n_slack, section=section, filter_hz=a.filter_hz,
        diagnostics=dict(diagnostics, offset_m=float(offsets[i])), uplift_mask=masks[i])
        for i in range(P))


def _python_loop(stepper, pantographs, shapes, gap0, kc, sup, F0, xs, force, panhead, wire,
                 uplift, n_slack, report, t_loop, log) -> None:
    """The time loop step by step in Python: the reference the compiled loop is tested
    against."""
    P = len(pantographs)
    n_steps = force.shape[1] - 1
    cur = [-1] * P
    F = F0.copy()
    step = stepper.step
    for k in range(1, n_steps + 1):
        for i, (elem, dofs, _) in enumerate(shapes):
            if elem[k] != cur[i]:
                cur[i] = elem[k]
                stepper.enter(dofs[k], i)
        F, z, w = step(pantographs, [N[k] for _, _, N in shapes], [g[k] for g in gap0], kc, F)
        force[:, k], panhead[:, k], wire[:, k] = F, z, w
        uplift[k] = stepper.u[sup]
        n_slack[k] = stepper.S.size
        if log and k % report == 0:
            spent = time.perf_counter() - t_loop
            log(f"  step {k}/{n_steps}, x = {xs[0][k]:.1f} m, F = "
                + ", ".join(f"{f:.1f}" for f in F) + f" N, {stepper.S.size} slack droppers, "
                f"{spent:.1f} s, about {spent / k * (n_steps - k):.0f} s left")
