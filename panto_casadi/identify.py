"""Identification of the PRM parameters (m_a, K_c, D_c, F_c) from a step response, eq. (14).

The reference y_ref(t) is the frame-top displacement from its static position after a contact
force step delta_Fy applied at t = 0 to a pantograph at rest under the static contact force F_y0.
The PRM's y1(t) is fitted to it in the least-squares sense, with m_b, K_d, D_d fixed.

Deviations. Eq. (15) puts the PRM at rest at y1 = 0, y2 = y2_static with F_ext chosen for that,
so gravity, F_ext and F_y0 cancel from the equations for the deviations xi = x - x_static:
xi' = A xi + B [f, delta_Fy], where (A, B) come from ``prm_linear`` and f is the dry-friction
force on m_a (it enters like F_ext). xi(0) = 0.

Discretization. The shooting grid (``IdentifyOptions.shooting_interval_s``, far coarser than a
1 ms reference) holds the friction force constant per interval. The smooth part is integrated
with 2-stage Gauss-Legendre collocation, which for this linear system with piecewise constant
input is the (2,2) Pade approximant of the matrix exponential of the input-augmented system.
It is symplectic: no numerical damping (the panhead mode's physical damping ratio is ~0.0015 and
a damped scheme would bias D_c), and fourth order in phase. Its transition matrices depend on
the parameters only, so they are computed once per NLP and shared by all intervals.

Dry friction (complementarity). Per interval, the normalized friction force fh = f / F_c lies
in [-1, 1] and the interval-mean velocity (y1[k+1] - y1[k]) / h = vp - vm with vp, vm >= 0.
The mean velocity is the one whose product with f is the work of friction over the interval,
so slip needs f = -F_c sgn(v) and sticking (v = 0) allows any |f| <= F_c. The conditions
vp (1 + fh) = 0, vm (1 - fh) = 0, made dimensionless with the velocity scale, are relaxed to
<= sigma, and sigma is driven down by a homotopy (a parameter of one NLP built once), each solve
warm-started in primal and dual variables from the previous one.

Two stages, as in the paper. Stage 1 fits (m_a*, K_c*) of an undamped, friction-free PRM to an
undamped reference. Without one (measured data), stage 1 reads them off the damped waveform
(``waveform_estimates``): K_c* from the static deflection, y_eq = -delta_Fy K_c (the panhead
spring is in series and carries the same force, so it does not add to y1), and m_a* from the
frame-mode period via the two-mass frequency relation. Stage 2 starts from (m_a*, K_c*) and
fits all four parameters to the damped reference.

Polish. Holding the friction force over a 20 ms interval resolves stick-slip instants to one
interval, which biases D_c by up to a few per cent on friction-dominated records. A few
Gauss-Newton steps on eq. (14) itself, with the exact per-step friction simulation at the
reference's sampling (``prm_sim.polish``), remove that; the NLP's answer is their start.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .errors import InputError
from .prm import FIXED_NAMES, STAGE2_NAMES, F_ext_eq15, PRMParams
from .prm_sim import polish, residual_jacobian, simulate_prm, transition
from .reference import Reference, smooth, waveform_estimates

__all__ = ["IdentifyOptions", "IdentifyResult", "Reference", "identify", "polish",
           "residual_jacobian", "simulate_prm", "waveform_estimates"]
_IPOPT_OK = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


@dataclass(frozen=True)
class IdentifyOptions:
    """Settings of the identification NLPs."""

    shooting_interval_s: float = 0.02
    """Shooting interval h [s]; the reference is resampled on this grid, and the friction force
    is constant over an interval. Stick-slip timing is resolved to about h."""
    substeps: int = 4
    """Collocation steps per shooting interval for the smooth dynamics [-]. They cost nothing
    in NLP size (the transition matrix is multiplied out); the phase error per step is about
    (omega h / substeps)^5 / 720 for the panhead mode (omega ~ 50 rad/s)."""
    sigmas: tuple[float, ...] = (1e-2, 1e-5, 1e-8)
    """Complementarity relaxations of stage 2, solved in turn, each warm-started [-]."""
    tol: float = 1e-8
    """IPOPT ``tol`` (scaled NLP error) [-]."""
    acceptable_tol: float = 1e-6
    """IPOPT ``acceptable_tol`` [-]."""
    max_iter: int = 300
    """IPOPT iteration limit per solve [-]."""
    linear_solver: str = "mumps"
    """IPOPT linear solver (MUMPS ships with CasADi)."""
    bound_factor: float = 1e3
    """Parameters are kept within [start / f, start * f], which also keeps them positive [-]."""
    sim_dt: float = 1e-3
    """Time step of the exact-friction forward simulation of the PRM (``simulate_prm``), used
    by the polish and the reported fit [s]."""
    polish_steps: int = 3
    """Gauss-Newton steps on eq. (14) with the exact per-step friction simulation after stage
    2 (0: none). The NLP holds the friction force constant per shooting interval, which biases
    D_c by up to a few per cent on friction-dominated records; the polish removes that."""

    def validate(self) -> None:
        if not (self.shooting_interval_s > 0 and math.isfinite(self.shooting_interval_s)):
            raise InputError(f"shooting_interval_s: must be > 0, got {self.shooting_interval_s}")
        if not (isinstance(self.substeps, int) and 1 <= self.substeps <= 64):
            raise InputError(f"substeps: must be an integer in 1..64, got {self.substeps}")
        s = tuple(self.sigmas)
        if not s or any(not (v >= 0 and math.isfinite(v)) for v in s):
            raise InputError(f"sigmas: must be a non-empty list of values >= 0, got {s}")
        if any(b > a for a, b in zip(s, s[1:])):
            raise InputError(f"sigmas: must be non-increasing, got {s}")
        if s[-1] > 1e-8:
            raise InputError(f"sigmas: the last relaxation must be <= 1e-8, got {s[-1]}")
        for name in ("tol", "acceptable_tol", "sim_dt"):
            v = getattr(self, name)
            if not (v > 0 and math.isfinite(v)):
                raise InputError(f"{name}: must be > 0, got {v}")
        if not (isinstance(self.polish_steps, int) and self.polish_steps >= 0):
            raise InputError(f"polish_steps: must be an integer >= 0, got {self.polish_steps}")
        if not (isinstance(self.max_iter, int) and self.max_iter >= 1):
            raise InputError(f"max_iter: must be an integer >= 1, got {self.max_iter}")
        if not self.bound_factor > 1:
            raise InputError(f"bound_factor: must be > 1, got {self.bound_factor}")


@dataclass(frozen=True)
class IdentifyResult:
    """Outcome of ``identify``."""

    status: str
    """"ok" or "failed"."""
    message: str
    """Empty when ok; else names the stage (and sigma) and IPOPT's return status."""
    stage1: dict
    """{m_a [kg], K_c [m/N], source ("undamped fit", "waveform" or "guess + damped fit"),
    iterations, wall_s [s]}."""
    prm: PRMParams | None
    """Identified PRM (fixed m_b, K_d, D_d included); None when failed."""
    F_ext_N: float | None
    """Constant raising force of eq. (15) for the identified m_a [N]."""
    fit: dict = field(default_factory=dict)
    """{rms_m [m], nrmse [-] (rms over the reference's peak-to-peak)}, from ``simulate_prm``
    of the identified PRM (exact discrete friction, ``sim_dt`` step) against the reference."""
    solver: dict = field(default_factory=dict)
    """{iterations, wall_s [s] (both stages and the polish, from building the NLPs to the end),
    build_s [s], steps: list of per-solve progress dicts}."""
    t: np.ndarray | None = None
    """Reference sample times [s]."""
    y_ref: np.ndarray | None = None
    """Reference waveform [m]."""
    y_fit: np.ndarray | None = None
    """Identified PRM's y1 at the reference times [m]."""


# --------------------------------------------------------------------------------------------
# Multiple-shooting NLPs


@dataclass
class _Grid:
    """A reference resampled on the shooting grid, with scales and state seeds."""

    h: float
    y: np.ndarray        # y_ref at nodes 1..N [m]
    X0: np.ndarray       # 4 x N seeds of the deviation states at nodes 1..N
    scale: np.ndarray    # [Y, Y, V, V]: state scales [m, m, m/s, m/s]

    @property
    def N(self) -> int:
        return self.y.size


def _grid(ref: Reference, h_target: float, m_b: float, K_d: float) -> _Grid:
    t = np.asarray(ref.t, dtype=float)
    y = np.asarray(ref.y, dtype=float)
    N = max(2, int(round(t[-1] / h_target)))
    h = t[-1] / N
    tk = np.linspace(0.0, t[-1], N + 1)[1:]
    # Velocities from the signal smoothed over one panhead period (noise and ripple would
    # dominate a raw finite difference); they only seed the NLP.
    dt = t[1] - t[0]
    ys = smooth(y, max(1, int(round(2 * math.pi * math.sqrt(m_b * K_d) / dt))))
    v = np.interp(tk, t, np.gradient(ys, dt))
    y1 = np.interp(tk, t, y)
    # Quasi-static panhead: (y2 - y1) / K_d balances the force step on m_b.
    y2 = y1 - K_d * ref.delta_Fy
    Y = max(float(np.max(np.abs(y))), 1e-12)
    V = max(float(np.max(np.abs(v))), Y / t[-1])
    return _Grid(h=h, y=y1, X0=np.vstack([y1, y2, v, v]),
                 scale=np.array([Y, Y, V, V]))


@dataclass
class _NLP:
    """One built NLP: a cold-start and a warm-start IPOPT instance, bounds and layout."""

    cold: ca.Function
    warm: ca.Function
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    theta_scale: np.ndarray


def _ipopt_opts(o: IdentifyOptions, warm: bool) -> dict:
    opts = {
        "ipopt.tol": o.tol,
        "ipopt.acceptable_tol": o.acceptable_tol,
        "ipopt.max_iter": o.max_iter,
        "ipopt.linear_solver": o.linear_solver,
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "print_time": False,
        "error_on_fail": False,
        # Multipliers of the parameters are not needed; skipping them avoids building a
        # Lagrangian gradient over the whole horizon.
        "no_nlp_grad": True,
        "calc_lam_p": False,
    }
    if o.linear_solver == "mumps":
        # QAMD ordering copes with the few dense rows the parameters add to the KKT matrix.
        opts["ipopt.mumps_pivot_order"] = 6
    if warm:
        # Each homotopy step starts next to the solution: keep the iterate there instead of
        # pushing it into the interior with the default barrier parameter.
        opts.update({
            "ipopt.warm_start_init_point": "yes",
            "ipopt.mu_init": 1e-6,
            "ipopt.warm_start_bound_push": 1e-9,
            "ipopt.warm_start_bound_frac": 1e-9,
            "ipopt.warm_start_slack_bound_push": 1e-9,
            "ipopt.warm_start_slack_bound_frac": 1e-9,
            "ipopt.warm_start_mult_bound_push": 1e-9,
        })
    return opts


def _assemble(n_row: int, n_col: int, blocks) -> ca.SX:
    """Sparse SX matrix from (rows, cols, values) blocks with disjoint positions."""
    rows = np.concatenate([b[0] for b in blocks])
    cols = np.concatenate([b[1] for b in blocks])
    vals = ca.vertcat(*[b[2] for b in blocks])
    order = np.lexsort((rows, cols))
    sp = ca.Sparsity.triplet(n_row, n_col, rows[order].tolist(), cols[order].tolist())
    return ca.SX(sp, vals[order.tolist()])


def _mapped_block(small_sp: ca.Sparsity, mapped: ca.SX, N: int, row_step: int,
                  col_offsets: np.ndarray, keep: np.ndarray):
    """Place the N copies of a per-interval block; keep selects the intervals used."""
    r, c = (np.asarray(v) for v in small_sp.get_triplet())
    nnz = r.size
    assert mapped.nnz() == nnz * N
    k = np.repeat(np.arange(N), nnz)
    rows = np.tile(r, N) + row_step * k
    cols = np.tile(c, N) + col_offsets[k]
    sel = keep[k]
    idx = np.flatnonzero(sel).tolist()
    return rows[sel], cols[sel], mapped.nz[idx]


def _build(stage: int, grid: _Grid, ref: Reference, fixed: dict[str, float],
           theta_scale: np.ndarray, o: IdentifyOptions) -> _NLP:
    """Stage 1: theta = (m_a, K_c)/scale, no damping, no friction. Stage 2: all four.

    Decision variables: theta, then per interval k the states at node k+1 (scaled), and in
    stage 2 fh, vp, vm. The constraint Jacobian is assembled from per-interval blocks (the
    parameters enter only through the shared transition matrices m(theta)), and the Hessian is
    of Gauss-Newton type: exact for the objective and the complementarity products, without
    the curvature of the continuity constraints (their multipliers vanish with the residual).
    Both therefore cost O(N) to build, without a graph colouring over the whole horizon.
    """
    N, h, S = grid.N, grid.h, grid.scale
    n_th = theta_scale.size
    theta = ca.SX.sym("theta", n_th)
    q = theta * ca.DM(theta_scale)
    if stage == 1:
        p = ca.vertcat(q[0], q[1], 0, 0, fixed["m_b"], fixed["K_d"], 0)
    else:
        p = ca.vertcat(q[0], q[1], q[2], q[3], fixed["m_b"], fixed["K_d"], fixed["D_d"])
    Phi, Gam = transition(p, h, o.substeps)
    Sd, Si = ca.diag(ca.DM(S)), ca.diag(ca.DM(1.0 / S))
    # Scaled transition: x_hat[k+1] = Phi_s x_hat[k] + g_f fh[k] + g_d
    m_parts = [ca.vec(Si @ Phi @ Sd), Si @ Gam[:, 1] * ref.delta_Fy]
    if stage == 2:
        m_parts.append(Si @ Gam[:, 0] * q[3])
    m_th = ca.vertcat(*m_parts)
    dm_th = ca.jacobian(m_th, theta)
    n_m = m_th.numel()

    xk = ca.SX.sym("xk", 4)
    m = ca.SX.sym("m", n_m)
    P, a = ca.reshape(m[:16], 4, 4), m[16:20]
    sigma = ca.SX.sym("sigma", 1 if stage == 2 else 0)
    if stage == 1:
        z = ca.SX.sym("z", 4)
        out = z - P @ xk - a
    else:
        z = ca.SX.sym("z", 7)
        x1, fh, vp, vm = z[:4], z[4], z[5], z[6]
        b = m[20:24]
        gap = x1 - P @ xk - b * fh - a
        v_mean = (x1[0] - xk[0]) * (S[0] / (h * S[2]))
        comp = ca.vertcat(vp * (1 + fh), vm * (1 - fh)) - sigma
        out = ca.vertcat(gap, vp - vm - v_mean, comp)
    n_per, n_g = z.numel(), out.numel()
    dm_in = ca.SX.sym("dm", n_m, n_th)
    J_th = ca.jacobian(out, m) @ dm_in
    J_x = ca.jacobian(out, xk)
    J_z = ca.jacobian(out, z)
    fun = ca.Function("interval", [xk, z, m, sigma], [out])
    jfun = ca.Function("interval_jac", [xk, z, m, dm_in, sigma], [J_th, J_x, J_z])

    Z = ca.SX.sym("Z", n_per, N)
    Xp = ca.horzcat(ca.SX.zeros(4, 1), Z[:4, :N - 1])
    w = ca.vertcat(theta, ca.vec(Z))
    G = ca.vec(fun.map(N)(Xp, Z, m_th, sigma))
    Jth, Jx, Jz = jfun.map(N)(Xp, Z, m_th, dm_th, sigma)
    k = np.arange(N)
    every = np.ones(N, dtype=bool)
    jac = _assemble(n_g * N, w.numel(), [
        _mapped_block(jfun.sparsity_out(0), Jth, N, n_g, np.zeros(N, dtype=int), every),
        # x_k of interval 0 is the fixed initial state, not a decision variable.
        _mapped_block(jfun.sparsity_out(1), Jx, N, n_g, n_th + n_per * (k - 1), k > 0),
        _mapped_block(jfun.sparsity_out(2), Jz, N, n_g, n_th + n_per * k, every),
    ])

    r = Z[0, :].T - ca.DM(grid.y / S[0])
    J = 0.5 * ca.sumsqr(r)
    lam_f = ca.SX.sym("lam_f")
    lam_g = ca.SX.sym("lam_g", n_g * N)
    i_y1 = n_th + n_per * k
    blocks = [(i_y1, i_y1, ca.repmat(lam_f, N, 1))]
    if stage == 2:
        i_f = i_y1 + 4
        blocks += [(i_f, i_f + 1, lam_g[(n_g * k + 5).tolist()]),
                   (i_f, i_f + 2, -lam_g[(n_g * k + 6).tolist()])]
    hess = _assemble(w.numel(), w.numel(), blocks)

    jac_g = ca.Function("identify_jac_g", [w, sigma], [G, jac], ["x", "p"], ["g", "jac_g_x"])
    hess_lag = ca.Function("identify_hess_lag", [w, sigma, lam_f, lam_g], [hess],
                           ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])
    grad_f = ca.Function("identify_grad_f", [w, sigma], [J, ca.gradient(J, w)], ["x", "p"],
                         ["f", "grad_f_x"])
    nlp = {"x": w, "f": J, "g": G, "p": sigma}
    solvers = []
    for warm in (False, True) if stage == 2 else (False,):
        opts = _ipopt_opts(o, warm)
        opts.update(grad_f=grad_f, jac_g=jac_g, hess_lag=hess_lag)
        solvers.append(ca.nlpsol(f"identify_stage{stage}_{'warm' if warm else 'cold'}",
                                 "ipopt", nlp, opts))

    lo_z = np.full(n_per, -np.inf)
    hi_z = np.full(n_per, np.inf)
    lo_g = np.zeros(n_g)
    hi_g = np.zeros(n_g)
    if stage == 2:
        lo_z[4:] = [-1.0, 0.0, 0.0]
        hi_z[4] = 1.0
        lo_g[5:] = -np.inf
    lbx = np.concatenate([np.full(n_th, 1.0 / o.bound_factor), np.tile(lo_z, N)])
    ubx = np.concatenate([np.full(n_th, o.bound_factor), np.tile(hi_z, N)])
    return _NLP(cold=solvers[0], warm=solvers[-1], lbx=lbx, ubx=ubx, lbg=np.tile(lo_g, N),
                ubg=np.tile(hi_g, N), theta_scale=theta_scale)


def _seed(stage: int, grid: _Grid, theta0: np.ndarray) -> np.ndarray:
    Xh = grid.X0 / grid.scale[:, None]
    if stage == 1:
        Z = Xh
    else:
        v = (np.diff(np.concatenate([[0.0], grid.X0[0]])) / grid.h) / grid.scale[2]
        # Friction opposing the seeded motion, softened where the frame is nearly at rest.
        fh = -np.clip(v / 0.05, -0.99, 0.99)
        Z = np.vstack([Xh, fh, np.maximum(v, 0.0) + 1e-3, np.maximum(-v, 0.0) + 1e-3])
    return np.concatenate([theta0, Z.T.ravel()])


def _check_fixed(fixed: dict[str, float]) -> dict[str, float]:
    missing = [k for k in FIXED_NAMES if k not in fixed]
    if missing:
        raise InputError(f"fixed: missing {', '.join(missing)}")
    out = {k: float(fixed[k]) for k in FIXED_NAMES}
    for k in ("m_b", "K_d"):
        if not (out[k] > 0 and math.isfinite(out[k])):
            raise InputError(f"fixed.{k}: must be > 0, got {out[k]}")
    if not (out["D_d"] >= 0 and math.isfinite(out["D_d"])):
        raise InputError(f"fixed.D_d: must be >= 0, got {out['D_d']}")
    return out


def identify(damped: Reference, fixed: dict[str, float], undamped: Reference | None = None,
             options: IdentifyOptions = IdentifyOptions(), guess: PRMParams | None = None,
             progress: Callable[[dict], None] | None = None) -> IdentifyResult:
    """Fit m_a, K_c, D_c, F_c of the PRM to the damped reference (two stages, see module doc).

    fixed holds m_b [kg], K_d [m/N], D_d [N s/m]. guess (optional) replaces the data-based
    starting values: its (m_a, K_c) start the stage-1 fit (to the undamped reference, or
    without one to the damped reference) and its (D_c, F_c) start stage 2. progress, if given,
    is called after every IPOPT solve with {stage, sigma, iterations, objective, wall_s,
    status}. Bad inputs raise InputError; a solver failure is returned as status "failed".
    """
    options.validate()
    damped.validate("damped")
    if undamped is not None:
        undamped.validate("undamped")
    fx = _check_fixed(fixed)
    if guess is not None:
        bad = [n for n in STAGE2_NAMES if not (getattr(guess, n) > 0)]
        if bad:
            raise InputError(f"guess.{bad[0]}: must be > 0, got {getattr(guess, bad[0])}")

    t_start = time.perf_counter()
    steps: list[dict] = []
    total_iter = 0
    build_s = 0.0

    def report(stage: int, sigma, sol_stats: dict, f: float) -> dict:
        d = {"stage": stage, "sigma": sigma, "iterations": int(sol_stats.get("iter_count", 0)),
             "objective": float(f), "wall_s": time.perf_counter() - t_start,
             "status": str(sol_stats.get("return_status", "unknown"))}
        steps.append(d)
        if progress is not None:
            progress(d)
        return d

    def failed(msg: str, stage1: dict) -> IdentifyResult:
        wall = time.perf_counter() - t_start
        return IdentifyResult(status="failed", message=msg, stage1=stage1, prm=None,
                              F_ext_N=None, fit={},
                              solver={"iterations": total_iter, "wall_s": wall,
                                      "build_s": build_s, "steps": steps},
                              t=np.asarray(damped.t), y_ref=np.asarray(damped.y), y_fit=None)

    est = waveform_estimates(damped, fx["m_b"], fx["K_d"])

    # ---- stage 1: (m_a*, K_c*)
    t1 = time.perf_counter()
    stage1 = {"iterations": 0}
    if undamped is not None or guess is not None:
        # With a user guess but no undamped reference, the undamped PRM is fitted to the
        # damped waveform instead: its frequency and mean level still pin (m_a, K_c) down
        # well enough for stage 2, far better than a guess that may be off by a factor 3.
        ref1 = undamped if undamped is not None else damped
        if guess is not None:
            start = np.array([guess.m_a, guess.K_c])
        else:
            e1 = waveform_estimates(ref1, fx["m_b"], fx["K_d"])
            start = np.array([e1["m_a"], e1["K_c"]])
        grid1 = _grid(ref1, options.shooting_interval_s, fx["m_b"], fx["K_d"])
        tb = time.perf_counter()
        nlp1 = _build(1, grid1, ref1, fx, start, options)
        build_s += time.perf_counter() - tb
        sol = nlp1.cold(x0=_seed(1, grid1, np.ones(2)), lbx=nlp1.lbx, ubx=nlp1.ubx,
                        lbg=nlp1.lbg, ubg=nlp1.ubg)
        st = nlp1.cold.stats()
        total_iter += int(st.get("iter_count", 0))
        report(1, None, st, float(sol["f"]))
        stage1.update(iterations=int(st.get("iter_count", 0)),
                      source="undamped fit" if undamped is not None else "guess + damped fit")
        if st["return_status"] not in _IPOPT_OK:
            stage1["wall_s"] = time.perf_counter() - t1
            return failed(f"stage 1: IPOPT returned {st['return_status']}", stage1)
        m_a1, K_c1 = (np.asarray(sol["x"][:2]).ravel() * start).tolist()
    else:
        m_a1, K_c1 = est["m_a"], est["K_c"]
        stage1["source"] = "waveform"
    stage1.update(m_a=float(m_a1), K_c=float(K_c1), wall_s=time.perf_counter() - t1)

    # ---- stage 2: all four, homotopy on the complementarity relaxation
    if guess is not None:
        D_c0, F_c0 = guess.D_c, guess.F_c
    else:
        D_c0, F_c0 = est["D_c"], est["F_c"]
    start2 = np.array([m_a1, K_c1, D_c0, F_c0])
    grid2 = _grid(damped, options.shooting_interval_s, fx["m_b"], fx["K_d"])
    tb = time.perf_counter()
    nlp2 = _build(2, grid2, damped, fx, start2, options)
    build_s += time.perf_counter() - tb
    x0 = _seed(2, grid2, np.ones(4))
    lam_x0 = np.zeros_like(x0)
    lam_g0 = np.zeros(nlp2.lbg.size)
    for i, sigma in enumerate(options.sigmas):
        solver = nlp2.cold if i == 0 else nlp2.warm
        sol = solver(x0=x0, lam_x0=lam_x0, lam_g0=lam_g0, p=sigma, lbx=nlp2.lbx,
                     ubx=nlp2.ubx, lbg=nlp2.lbg, ubg=nlp2.ubg)
        st = solver.stats()
        total_iter += int(st.get("iter_count", 0))
        report(2, sigma, st, float(sol["f"]))
        if st["return_status"] not in _IPOPT_OK:
            return failed(f"stage 2 (sigma = {sigma:g}): IPOPT returned "
                          f"{st['return_status']}", stage1)
        x0 = np.asarray(sol["x"]).ravel()
        lam_x0 = np.asarray(sol["lam_x"]).ravel()
        lam_g0 = np.asarray(sol["lam_g"]).ravel()
    m_a, K_c, D_c, F_c = (x0[:4] * start2).tolist()
    prm = PRMParams(m_a=m_a, K_c=K_c, D_c=D_c, F_c=F_c, **fx)
    t = np.asarray(damped.t, dtype=float)
    dt = min(options.sim_dt, t[1] - t[0])
    if options.polish_steps:
        prm, taken = polish(prm, damped, dt, options.polish_steps)
    y_fit = simulate_prm(prm, damped, t, dt=dt)
    res = y_fit - np.asarray(damped.y)
    if options.polish_steps:
        report(3, None, {"iter_count": taken, "return_status": "Gauss-Newton"}, float(res @ res))
    wall = time.perf_counter() - t_start

    rms = float(np.sqrt(np.mean(res**2)))
    return IdentifyResult(
        status="ok", message="", stage1=stage1, prm=prm,
        F_ext_N=F_ext_eq15(prm.m_a, fx["m_b"], damped.F_y0),
        fit={"rms_m": rms, "nrmse": rms / float(np.ptp(damped.y))},
        solver={"iterations": total_iter, "wall_s": wall, "build_s": build_s, "steps": steps},
        t=t, y_ref=np.asarray(damped.y), y_fit=y_fit)


if __name__ == "__main__":
    from .cli import run
    from .identify_cli import main

    run(main)
