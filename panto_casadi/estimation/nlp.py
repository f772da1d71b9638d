"""The multiple-shooting NLPs of the two identification stages, eq. (14).

Deviations. Eq. (15) puts the PRM at rest at y1 = 0, y2 = y2_static with F_ext chosen for that,
so gravity, F_ext and F_y0 cancel from the equations for the deviations xi = x - x_static:
xi[k+1] = Phi xi[k] + Gamma_f f[k] + Gamma_y delta_Fy, with the transition of
:func:`panto_casadi.simulation.prm_step.transition` over one shooting interval (f: the
dry-friction force on m_a, held over the interval). xi(0) = 0.

Stage 1: theta = (m_a, K_c), an undamped, friction-free PRM; per interval the end state.
Stage 2: theta = (m_a, K_c, D_c, F_c); per interval the end state and the friction variables:
the normalized friction force fh = f / F_c in [-1, 1] and the interval-mean velocity split
(y1[k+1] - y1[k]) / h = vp - vm with vp, vm >= 0. Slip needs f = -F_c sgn(v) and sticking
(v = 0) allows any |f| <= F_c: vp (1 + fh) = 0, vm (1 - fh) = 0, made dimensionless with the
velocity scale and relaxed to <= sigma (an NLP parameter, driven down by a homotopy).

Derivatives. The parameters enter only through the interval transition m(theta) shared by all
intervals, so the constraint Jacobian is assembled from per-interval blocks (mapped Functions)
at O(N) cost, without a graph colouring over the horizon. The Hessian of the Lagrangian is of
Gauss-Newton type: exact for the objective and the complementarity products, without the
curvature of the continuity constraints (their multipliers vanish with the residual). Every
variable and constraint is addressed through :class:`Layout` by name.

Cost. The NLP is MX: the horizon is one mapped call of the per-interval Functions, so building
it is O(1) symbolic work. Their code holds no number of the record (scales and data enter as
arguments), so they are compiled once per stage and cached on disk like the time stepper.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..compiled import compile_function, compiler
from ..config import IdentifyOptions
from ..simulation.prm_step import transition
from .reference import Reference, smooth

STATE = ("y1", "y2", "v1", "v2")
FRICTION = ("fh", "vp", "vm")


@dataclass(frozen=True)
class Layout:
    """Named positions in the decision vector w = [theta; z_1; ...; z_N] and the constraint
    vector g = [g_1; ...; g_N] (z_k, g_k: the variables and constraints of interval k)."""

    theta: tuple[str, ...]
    """Names of the scaled parameters at the front of w."""
    z: tuple[str, ...]
    """Names of the variables of one interval."""
    g: tuple[str, ...]
    """Names of the constraints of one interval."""
    N: int
    """Number of shooting intervals."""

    @property
    def n_w(self) -> int:
        return len(self.theta) + self.N * len(self.z)

    @property
    def n_g(self) -> int:
        return self.N * len(self.g)

    def w(self, name: str) -> np.ndarray:
        """Indices into w of variable ``name`` in every interval (or of parameter ``name``)."""
        if name in self.theta:
            return np.array([self.theta.index(name)])
        return len(self.theta) + len(self.z) * np.arange(self.N) + self.z.index(name)

    def rows(self, name: str) -> np.ndarray:
        """Indices into g of constraint ``name`` in every interval."""
        return len(self.g) * np.arange(self.N) + self.g.index(name)


@dataclass(frozen=True)
class Grid:
    """A reference resampled on the shooting grid, with state scales and seeds."""

    h: float
    """Shooting interval [s]."""
    y: np.ndarray
    """y_ref at nodes 1..N [m]."""
    X0: np.ndarray
    """Seeds of the deviation states at nodes 1..N, 4 x N [m, m, m/s, m/s]."""
    scale: np.ndarray
    """State scales [Y, Y, V, V] [m, m, m/s, m/s]."""

    @property
    def N(self) -> int:
        return self.y.size


def grid(ref: Reference, h_target: float, m_b: float, K_d: float) -> Grid:
    """Resample ``ref`` on a grid of about ``h_target`` [s] ending at its last sample."""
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
    return Grid(h=h, y=y1, X0=np.vstack([y1, y2, v, v]), scale=np.array([Y, Y, V, V]))


@dataclass(frozen=True)
class StageNLP:
    """One built stage: its IPOPT instances, bounds, layout and the Functions behind them."""

    layout: Layout
    cold: ca.Function
    """IPOPT from the seed (in a homotopy of several relaxations to ``HOMOTOPY_TOL``)."""
    warm: ca.Function
    """IPOPT warm-started in primal and dual variables (the homotopy's last step)."""
    mid: ca.Function
    """As ``warm``, to ``MID_TOL`` (the homotopy's steps between the first and the last)."""
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    theta_scale: np.ndarray
    """Physical value of each scaled parameter at theta = 1 (the starting values)."""
    nlp: ca.Function
    """(x, p) -> (f, g): the objective and constraints, for checks of the derivatives."""
    jac_g: ca.Function
    hess_lag: ca.Function
    grad_f: ca.Function

    def seed(self, grid: Grid) -> np.ndarray:
        """Initial w: theta = 1, states from the data, friction opposing the seeded motion."""
        L = self.layout
        w = np.zeros(L.n_w)
        for name in L.theta:
            w[L.w(name)] = 1.0
        Xh = grid.X0 / grid.scale[:, None]
        for i, name in enumerate(STATE):
            w[L.w(name)] = Xh[i]
        if "fh" in L.z:
            v = (np.diff(np.concatenate([[0.0], grid.X0[0]])) / grid.h) / grid.scale[2]
            # softened where the frame is nearly at rest
            w[L.w("fh")] = -np.clip(v / 0.05, -0.99, 0.99)
            w[L.w("vp")] = np.maximum(v, 0.0) + 1e-3
            w[L.w("vm")] = np.maximum(-v, 0.0) + 1e-3
        return w

    def parameters(self, w) -> dict[str, float]:
        """Physical parameter values of a solution w."""
        w = np.asarray(w, dtype=float).ravel()
        return {n: float(w[i] * s) for i, (n, s) in enumerate(zip(self.layout.theta,
                                                                self.theta_scale))}


#: IPOPT tol of the homotopy's first solve when more relaxations follow [-]. That solve only
#: has to find the stick-slip pattern for the next, warm-started one; converging it to tol
#: 1e-8 took twice the iterations (28 instead of 14 on the dsa150) for a start the next solve
#: cannot tell apart (its answer changed by 1e-11 relative); 1e-3 takes 13 and leaves the
#: final NLP answer within 2e-11 of 1e-4's.
HOMOTOPY_TOL = 1e-3

#: IPOPT tol of the homotopy's steps between the first and the last [-]. They start the last
#: solve, which needs a well-centred iterate more than an exact one: at 1e-4 the last solve
#: took 45 iterations instead of 18, at 1e-6 it takes 14-16 and the step itself 18 instead of
#: 22 (dsa150; the final NLP answer within 2e-11 of the tight homotopy's).
MID_TOL = 1e-6


def ipopt_options(o: IdentifyOptions, warm: bool, tol: float | None = None) -> dict:
    """IPOPT's options for ``o``; ``warm``: warm-started in primal and dual variables; ``tol``
    (a homotopy's early solves) loosens ``o.tol`` to it."""
    tol = o.tol if tol is None else max(o.tol, tol)
    opts = {
        "ipopt.tol": tol,
        "ipopt.acceptable_tol": max(o.acceptable_tol, tol),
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
        # No iterative refinement unless the residual of the KKT solve asks for it (IPOPT
        # still refines when it exceeds residual_ratio_max): the default extra back-solve
        # and residual per search direction was 12 % of a stage-2 solve's instructions
        # (callgrind 2.20e9 -> 1.92e9 for its 22 iterations), with the same iterations there.
        "ipopt.min_refinement_steps": 0,
    }
    if o.linear_solver == "mumps":
        # QAMD ordering copes with the few dense rows the parameters add to the KKT matrix.
        opts["ipopt.mumps_pivot_order"] = 6
        # No MUMPS scaling: the NLP is scaled already (states by their ranges, parameters by
        # their starting values), and the automatic choice (a maximum-transversal permutation
        # and scaling in every solve's analysis) was 9 % of a 22-iteration solve's machine
        # instructions (callgrind: 2.43e9 -> 2.20e9), for the same iterations.
        opts["ipopt.mumps_scaling"] = 0
        opts["ipopt.mumps_permuting_scaling"] = 0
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


# --------------------------------------------------------------------------------------------
# Sparse assembly from per-interval blocks


def _assemble(n_row: int, n_col: int, blocks) -> ca.MX:
    """Sparse MX matrix from (rows, cols, values) blocks with disjoint positions."""
    rows = np.concatenate([b[0] for b in blocks])
    cols = np.concatenate([b[1] for b in blocks])
    vals = ca.vertcat(*[b[2] for b in blocks])
    order = np.lexsort((rows, cols))
    sp = ca.Sparsity.triplet(n_row, n_col, rows[order].tolist(), cols[order].tolist())
    return ca.MX(sp, vals[order.tolist()])


def _mapped_block(small_sp: ca.Sparsity, mapped: ca.MX, N: int, row_step: int,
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


@dataclass(frozen=True)
class _Interval:
    """A stage's interval model: g_k = out(x_k, z_k, m, sigma) with m = m(theta) shared."""

    layout: Layout
    m_theta: ca.SX
    """The interval transition's entries as a function of theta."""
    xk: ca.SX
    z: ca.SX
    m: ca.SX
    sigma: ca.SX
    out: ca.SX
    lbz: np.ndarray
    ubz: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    hessian_blocks: tuple
    """(row variable, column variable, constraint name, sign): the complementarity products'
    curvature; lam_g of that constraint times sign at (row, column) in every interval."""


def _stage1(theta: ca.SX, q: ca.SX, N: int, h: float, S: np.ndarray, ref: Reference,
            fixed: dict, o: IdentifyOptions) -> _Interval:
    p = ca.vertcat(q[0], q[1], 0, 0, fixed["m_b"], fixed["K_d"], 0)
    Phi, Gam = transition(p, h, o.substeps)
    Sd, Si = ca.diag(ca.DM(S)), ca.diag(ca.DM(1.0 / S))
    # Scaled transition: x_hat[k+1] = Phi_s x_hat[k] + a
    m_theta = ca.vertcat(ca.vec(Si @ Phi @ Sd), Si @ Gam[:, 1] * ref.delta_Fy)
    xk, z, m = ca.SX.sym("xk", 4), ca.SX.sym("z", 4), ca.SX.sym("m", m_theta.numel())
    P, a = ca.reshape(m[:16], 4, 4), m[16:20]
    layout = Layout(theta=("m_a", "K_c"), z=STATE, g=("gap_y1", "gap_y2", "gap_v1", "gap_v2"),
                    N=N)
    inf = np.full(4, np.inf)
    return _Interval(layout=layout, m_theta=m_theta, xk=xk, z=z, m=m, sigma=ca.SX.sym("sigma", 0),
                     out=z - P @ xk - a, lbz=-inf, ubz=inf, lbg=np.zeros(4), ubg=np.zeros(4),
                     hessian_blocks=())


def _stage2(theta: ca.SX, q: ca.SX, N: int, h: float, S: np.ndarray, ref: Reference,
            fixed: dict, o: IdentifyOptions) -> _Interval:
    p = ca.vertcat(q[0], q[1], q[2], q[3], fixed["m_b"], fixed["K_d"], fixed["D_d"])
    Phi, Gam = transition(p, h, o.substeps)
    Sd, Si = ca.diag(ca.DM(S)), ca.diag(ca.DM(1.0 / S))
    # Scaled transition: x_hat[k+1] = Phi_s x_hat[k] + b fh[k] + a
    # The last entry, the velocity scale of y1's difference, keeps the interval's code free of
    # the record's numbers (it is compiled once, not per record).
    m_theta = ca.vertcat(ca.vec(Si @ Phi @ Sd), Si @ Gam[:, 1] * ref.delta_Fy,
                         Si @ Gam[:, 0] * q[3], S[0] / (h * S[2]))
    xk, z, m = ca.SX.sym("xk", 4), ca.SX.sym("z", 7), ca.SX.sym("m", m_theta.numel())
    sigma = ca.SX.sym("sigma")
    P, a, b = ca.reshape(m[:16], 4, 4), m[16:20], m[20:24]
    x1, fh, vp, vm = z[:4], z[4], z[5], z[6]
    gap = x1 - P @ xk - b * fh - a
    v_mean = (x1[0] - xk[0]) * m[24]
    comp = ca.vertcat(vp * (1 + fh), vm * (1 - fh)) - sigma
    layout = Layout(theta=("m_a", "K_c", "D_c", "F_c"), z=STATE + FRICTION,
                    g=("gap_y1", "gap_y2", "gap_v1", "gap_v2", "split", "comp_p", "comp_m"), N=N)
    return _Interval(
        layout=layout, m_theta=m_theta, xk=xk, z=z, m=m, sigma=sigma,
        out=ca.vertcat(gap, vp - vm - v_mean, comp),
        lbz=np.array([-np.inf] * 4 + [-1.0, 0.0, 0.0]),
        ubz=np.array([np.inf] * 4 + [1.0, np.inf, np.inf]),
        lbg=np.array([0.0] * 5 + [-np.inf] * 2), ubg=np.zeros(7),
        hessian_blocks=(("fh", "vp", "comp_p", 1.0), ("fh", "vm", "comp_m", -1.0)))


def _build(make, grid: Grid, ref: Reference, fixed: dict, theta_scale: np.ndarray,
           o: IdentifyOptions, name: str, warm_start: bool) -> StageNLP:
    N, h, S = grid.N, grid.h, grid.scale
    theta = ca.SX.sym("theta", theta_scale.size)
    q = theta * ca.DM(theta_scale)
    iv = make(theta, q, N, h, S, ref, fixed, o)
    L = iv.layout
    n_th, n_per, n_g = len(L.theta), len(L.z), len(L.g)

    dm_theta = ca.jacobian(iv.m_theta, theta)
    dm_in = ca.SX.sym("dm", iv.m.numel(), n_th)
    fun = ca.Function(f"{name}_interval", [iv.xk, iv.z, iv.m, iv.sigma], [iv.out])
    jfun = ca.Function(f"{name}_interval_jac", [iv.xk, iv.z, iv.m, dm_in, iv.sigma],
                       [ca.jacobian(iv.out, iv.m) @ dm_in, ca.jacobian(iv.out, iv.xk),
                        ca.jacobian(iv.out, iv.z)], ["xk", "z", "m", "dm", "sigma"],
                       ["d_theta", "d_xk", "d_z"])
    fun_vm = fun
    if compiler() is not None:
        # The interval's code holds no number of the record: compiled once per stage and
        # cached on disk (panto_casadi.compiled); called N times per evaluation, it is
        # ~4x faster than CasADi's virtual machine.
        fun, jfun = compile_function(fun), compile_function(jfun)

    f_m = ca.Function("transition", [theta], [iv.m_theta, dm_theta])

    # MX: the horizon is one mapped call of the interval Functions, not N inlined copies, so
    # building the NLP costs O(1) symbolic work (the SX expansion took 0.4 s for N = 1000).
    w = ca.MX.sym("w", L.n_w)
    sigma = ca.MX.sym("sigma", iv.sigma.numel())
    Z = ca.reshape(w[n_th:], n_per, N)
    # x_k of interval 0 is the fixed initial state (zero deviation), not a decision variable.
    Xp = ca.horzcat(ca.MX.zeros(4, 1), Z[:4, :N - 1])
    m_val, dm_val = f_m(w[:n_th])
    G = ca.vec(fun.map(N)(Xp, Z, m_val, sigma))
    J_th, J_x, J_z = jfun.map(N)(Xp, Z, m_val, dm_val, sigma)
    k = np.arange(N)
    z0 = n_th + n_per * k  # column of interval k's first variable
    jac = _assemble(L.n_g, L.n_w, [
        _mapped_block(jfun.sparsity_out("d_theta"), J_th, N, n_g, np.zeros(N, dtype=int),
                      np.ones(N, dtype=bool)),
        _mapped_block(jfun.sparsity_out("d_xk"), J_x, N, n_g, z0 - n_per, k > 0),
        _mapped_block(jfun.sparsity_out("d_z"), J_z, N, n_g, z0, np.ones(N, dtype=bool)),
    ])

    r = w[L.w("y1").tolist()] - ca.DM(grid.y / S[0])
    f = 0.5 * ca.sumsqr(r)
    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", L.n_g)
    i_y1 = L.w("y1")
    blocks = [(i_y1, i_y1, ca.repmat(lam_f, N, 1))]
    for row_var, col_var, g_name, sign in iv.hessian_blocks:
        blocks.append((L.w(row_var), L.w(col_var), sign * lam_g[L.rows(g_name).tolist()]))
    hess = _assemble(L.n_w, L.n_w, blocks)

    p = sigma
    jac_g = ca.Function(f"{name}_jac_g", [w, p], [G, jac], ["x", "p"], ["g", "jac_g_x"])
    hess_lag = ca.Function(f"{name}_hess_lag", [w, p, lam_f, lam_g], [hess],
                           ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])
    grad_f = ca.Function(f"{name}_grad_f", [w, p], [f, ca.gradient(f, w)], ["x", "p"],
                         ["f", "grad_f_x"])
    # uncompiled, so that it can be differentiated (the checks of jac_g and hess_lag)
    G_vm = ca.vec(fun_vm.map(N)(Xp, Z, m_val, sigma))
    nlp_fun = ca.Function(f"{name}_nlp", [w, p], [f, G_vm], ["x", "p"], ["f", "g"])
    solvers = {}
    n_sig = len(o.sigmas) if warm_start else 1
    # a homotopy's solves are loose while more solves follow them, the last one is tight
    kinds = {"cold": (False, HOMOTOPY_TOL if n_sig > 1 else None)}
    if n_sig > 1:
        kinds["warm"] = (True, None)
    if n_sig > 2:
        kinds["mid"] = (True, MID_TOL)
    for kind, (warm, tol) in kinds.items():
        opts = ipopt_options(o, warm, tol)
        opts.update(grad_f=grad_f, jac_g=jac_g, hess_lag=hess_lag)
        solvers[kind] = ca.nlpsol(f"{name}_{kind}", "ipopt", {"x": w, "f": f, "g": G, "p": p},
                                  opts)
    lbx = np.concatenate([np.full(n_th, 1.0 / o.bound_factor), np.tile(iv.lbz, N)])
    ubx = np.concatenate([np.full(n_th, o.bound_factor), np.tile(iv.ubz, N)])
    return StageNLP(layout=L, cold=solvers["cold"], warm=solvers.get("warm", solvers["cold"]),
                    mid=solvers.get("mid", solvers.get("warm", solvers["cold"])),
                    lbx=lbx, ubx=ubx, lbg=np.tile(iv.lbg, N), ubg=np.tile(iv.ubg, N),
                    theta_scale=np.asarray(theta_scale, dtype=float), nlp=nlp_fun,
                    jac_g=jac_g, hess_lag=hess_lag, grad_f=grad_f)


def build_stage1(grid: Grid, ref: Reference, fixed: dict, start: np.ndarray,
                 o: IdentifyOptions) -> StageNLP:
    """Stage 1: (m_a, K_c) of the undamped, friction-free PRM, scaled by ``start``
    [kg, m/N]."""
    return _build(_stage1, grid, ref, fixed, np.asarray(start, dtype=float), o,
                  "identify_stage1", warm_start=False)


def build_stage2(grid: Grid, ref: Reference, fixed: dict, start: np.ndarray,
                 o: IdentifyOptions) -> StageNLP:
    """Stage 2: (m_a, K_c, D_c, F_c) with the friction complementarity, scaled by ``start``
    [kg, m/N, N s/m, N]; sigma is the NLP parameter p."""
    return _build(_stage2, grid, ref, fixed, np.asarray(start, dtype=float), o,
                  "identify_stage2", warm_start=True)
