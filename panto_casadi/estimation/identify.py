"""Identification of the PRM parameters (m_a, K_c, D_c, F_c) from a step response, eq. (14).

The reference y_ref(t) is the frame-top displacement from its static position after a contact
force step delta_Fy applied at t = 0 to a pantograph at rest under the static contact force F_y0.
The PRM's y1(t) is fitted to it in the least-squares sense, with m_b, K_d, D_d fixed.

Two stages, as in the paper (the NLPs are in :mod:`panto_casadi.estimation.nlp`). Stage 1 fits
(m_a*, K_c*) of an undamped, friction-free PRM to an undamped reference. Without one (measured
data), stage 1 reads them off the damped waveform (``waveform_estimates``): K_c* from the static
deflection, y_eq = -delta_Fy K_c (the panhead spring is in series and carries the same force,
so it does not add to y1), and m_a* from the frame-mode period via the two-mass frequency
relation. Stage 2 starts from (m_a*, K_c*) and fits all four parameters to the damped
reference, its friction complementarity relaxed by sigma and driven down by a homotopy, each
solve warm-started in primal and dual variables from the previous one.

Polish. Holding the friction force over a 20 ms interval resolves stick-slip instants to one
interval, which biases D_c by up to a few per cent on friction-dominated records. A few
Gauss-Newton steps on eq. (14) itself, with the exact per-step friction simulation at the
reference's sampling (:mod:`panto_casadi.estimation.polish`), remove that; the NLP's answer is
their start.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..config import IdentifyOptions
from ..errors import InputError
from ..models.prm import FIXED_NAMES, STAGE2_NAMES, F_ext_eq15, PRMParams
from ..simulation.prm_step import simulate_prm
from . import nlp
from .polish import polish_fit
from .reference import Reference, waveform_estimates

_IPOPT_OK = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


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
    jacobian: np.ndarray | None = None
    """(N, 4) d y_fit / d (m_a, K_c, D_c, F_c) at ``prm`` by central differences (relative
    step ``jacobian_rel_step``), left by the polish for the confidence intervals; None without
    a polish."""
    jacobian_rel_step: float | None = None
    """Relative step of ``jacobian`` [-]."""


def check_fixed(fixed: dict[str, float]) -> dict[str, float]:
    """m_b [kg], K_d [m/N], D_d [N s/m] as floats; InputError names a missing or bad one."""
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


def _estimates(ref: Reference, fx: dict[str, float], options: IdentifyOptions) -> dict:
    """:func:`waveform_estimates` of ``ref`` read at a quarter of the shooting interval.

    They only start the NLP, which sees the record on that grid; the smoothing, the crossings
    and the extrema they are read from need no finer samples (at 5 ms the frame mode's extrema
    move by ~1e-5 relative), and the reading is a Python loop over the samples (0.08 s for 20 s
    at 1 kHz, 2 s for 80 s at 5 kHz).
    """
    t = np.asarray(ref.t, dtype=float)
    k = max(1, int(0.25 * options.shooting_interval_s / (t[1] - t[0])))
    if k > 1:
        ref = Reference(t=t[::k], y=np.asarray(ref.y, dtype=float)[::k], delta_Fy=ref.delta_Fy,
                        F_y0=ref.F_y0)
    return waveform_estimates(ref, fx["m_b"], fx["K_d"])


#: Stage 1's iterate is kept when IPOPT stops in its step computation there: the dynamics
#: hold to STALL_PR and the scaled dual infeasibility is below STALL_DU. Fitting the undamped
#: PRM to a damped record from a guess off by a factor 3 ends so on some CPUs: the objective
#: (~20) no longer changes in its last digits, the line search backtracks to 1e-6 and the
#: inertia correction gives up with inf_pr 1e-14 and inf_du 6e-6.
STALL_PR, STALL_DU = 1e-10, 1e-4


def _stalled_at_optimum(stats: dict) -> bool:
    if str(stats.get("return_status")) != "Error_In_Step_Computation":
        return False
    it = stats.get("iterations") or {}
    pr, du = it.get("inf_pr") or [np.inf], it.get("inf_du") or [np.inf]
    return float(pr[-1]) <= STALL_PR and float(du[-1]) <= STALL_DU


class _Run:
    """Book-keeping of one identification: iterations, timings, progress reports."""

    def __init__(self, progress: Callable[[dict], None] | None):
        self.t0 = time.perf_counter()
        self.steps: list[dict] = []
        self.iterations = 0
        self.build_s = 0.0
        self.progress = progress

    def build(self, builder, *args) -> nlp.StageNLP:
        tb = time.perf_counter()
        out = builder(*args)
        self.build_s += time.perf_counter() - tb
        return out

    def solve(self, stage: int, solver, sigma=None, **kw) -> tuple[dict, str]:
        t0 = time.perf_counter()
        sol = solver(**kw, **({"p": sigma} if sigma is not None else {}))
        st = solver.stats()
        self.iterations += int(st.get("iter_count", 0))
        # the solve's time and the NLP callbacks' within it (the rest is IPOPT's linear algebra)
        timing = {"ipopt_s": time.perf_counter() - t0,
                  "callbacks_s": float(sum(v for k, v in st.items()
                                           if k.startswith("t_wall_nlp_")))}
        self.report(stage, sigma, st, float(sol["f"]), timing)
        return sol, str(st["return_status"])

    def report(self, stage: int, sigma, stats: dict, f: float, extra: dict | None = None) -> None:
        d = {"stage": stage, "sigma": sigma, "iterations": int(stats.get("iter_count", 0)),
             "objective": float(f), "wall_s": time.perf_counter() - self.t0,
             "status": str(stats.get("return_status", "unknown")), **(extra or {})}
        self.steps.append(d)
        if self.progress is not None:
            self.progress(d)

    def solver_stats(self) -> dict:
        return {"iterations": self.iterations, "wall_s": time.perf_counter() - self.t0,
                "build_s": self.build_s, "steps": self.steps}


def identify(damped: Reference, fixed: dict[str, float], undamped: Reference | None = None,
             options: IdentifyOptions | None = None, guess: PRMParams | None = None,
             progress: Callable[[dict], None] | None = None) -> IdentifyResult:
    """Fit m_a, K_c, D_c, F_c of the PRM to the damped reference (two stages, see module doc).

    fixed holds m_b [kg], K_d [m/N], D_d [N s/m]; options default to IdentifyOptions().
    guess (optional) replaces the data-based starting values: its (m_a, K_c) start the stage-1
    fit (to the undamped reference, or without one to the damped reference) and its (D_c,
    F_c) start stage 2. progress, if given,
    is called after every IPOPT solve with {stage, sigma, iterations, objective, wall_s,
    status}. Bad inputs raise InputError; a solver failure is returned as status "failed".
    """
    options = options or IdentifyOptions()
    options.validate()
    damped.validate("damped")
    if undamped is not None:
        undamped.validate("undamped")
    fx = check_fixed(fixed)
    if guess is not None:
        bad = [n for n in STAGE2_NAMES if not (getattr(guess, n) > 0)]
        if bad:
            raise InputError(f"guess.{bad[0]}: must be > 0, got {getattr(guess, bad[0])}")

    run = _Run(progress)

    def failed(msg: str, stage1: dict) -> IdentifyResult:
        return IdentifyResult(status="failed", message=msg, stage1=stage1, prm=None,
                              F_ext_N=None, fit={}, solver=run.solver_stats(),
                              t=np.asarray(damped.t), y_ref=np.asarray(damped.y), y_fit=None)

    est = _estimates(damped, fx, options)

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
            e1 = _estimates(ref1, fx, options)
            start = np.array([e1["m_a"], e1["K_c"]])
        grid1 = nlp.grid(ref1, options.shooting_interval_s, fx["m_b"], fx["K_d"])
        nlp1 = run.build(nlp.build_stage1, grid1, ref1, fx, start, options)
        n_before = run.iterations
        sol, status = run.solve(1, nlp1.cold, x0=nlp1.seed(grid1), lbx=nlp1.lbx, ubx=nlp1.ubx,
                                lbg=nlp1.lbg, ubg=nlp1.ubg)
        stage1.update(iterations=run.iterations - n_before,
                      source="undamped fit" if undamped is not None else "guess + damped fit")
        # Stage 1 only starts stage 2, which is converged to tol on its own: an iterate on
        # the dynamics whose gradient is down to the objective's rounding is kept (with its
        # real status in the note and the solver's steps).
        kept = status not in _IPOPT_OK and _stalled_at_optimum(nlp1.cold.stats())
        if kept:
            stage1["note"] = f"IPOPT stopped with {status} at the optimum's rounding level"
        if status not in _IPOPT_OK and not kept:
            stage1["wall_s"] = time.perf_counter() - t1
            return failed(f"stage 1: IPOPT returned {status}", stage1)
        found = nlp1.parameters(sol["x"])
        m_a1, K_c1 = found["m_a"], found["K_c"]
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
    grid2 = nlp.grid(damped, options.shooting_interval_s, fx["m_b"], fx["K_d"])
    nlp2 = run.build(nlp.build_stage2, grid2, damped, fx, start2, options)
    x0 = nlp2.seed(grid2)
    lam_x0 = np.zeros_like(x0)
    lam_g0 = np.zeros(nlp2.lbg.size)
    for i, sigma in enumerate(options.sigmas):
        last = i == len(options.sigmas) - 1
        solver = nlp2.cold if i == 0 else nlp2.warm if last else nlp2.mid
        sol, status = run.solve(2, solver, sigma=sigma, x0=x0, lam_x0=lam_x0, lam_g0=lam_g0,
                                lbx=nlp2.lbx, ubx=nlp2.ubx, lbg=nlp2.lbg, ubg=nlp2.ubg)
        if status not in _IPOPT_OK:
            return failed(f"stage 2 (sigma = {sigma:g}): IPOPT returned {status}", stage1)
        x0 = np.asarray(sol["x"]).ravel()
        lam_x0 = np.asarray(sol["lam_x"]).ravel()
        lam_g0 = np.asarray(sol["lam_g"]).ravel()
    prm = PRMParams(**nlp2.parameters(x0), **fx)
    t = np.asarray(damped.t, dtype=float)
    dt = min(options.sim_dt, t[1] - t[0])
    jac = rel_step = None
    if options.polish_steps:
        pol = polish_fit(prm, damped, dt, options.polish_steps)
        prm, y_fit, jac, rel_step = pol.prm, pol.y_fit, pol.jacobian, pol.rel_step
    else:
        y_fit = simulate_prm(prm, damped.F_y0, damped.delta_Fy, t, dt=dt)
    res = y_fit - np.asarray(damped.y)
    if options.polish_steps:
        run.report(3, None, {"iter_count": pol.steps, "return_status": "Gauss-Newton"},
                   float(res @ res))

    rms = float(np.sqrt(np.mean(res**2)))
    return IdentifyResult(
        status="ok", message="", stage1=stage1, prm=prm,
        F_ext_N=F_ext_eq15(prm.m_a, fx["m_b"], damped.F_y0),
        fit={"rms_m": rms, "nrmse": rms / float(np.ptp(damped.y))},
        solver=run.solver_stats(), t=t, y_ref=np.asarray(damped.y), y_fit=y_fit,
        jacobian=jac, jacobian_rel_step=rel_step)
