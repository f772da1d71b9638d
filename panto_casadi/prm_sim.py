"""The PRM's discrete model shared by the identification NLP and its forward simulation, and
the final Gauss-Newton polish of eq. (14) on the exact-friction simulation.

The smooth part is integrated with 2-stage Gauss-Legendre collocation: for this linear system
with an input held over the step it is the (2,2) Pade approximant of the matrix exponential of
the input-augmented system, symplectic (no numerical damping) and fourth order in phase. Its
transition matrices depend on the parameters only. The forward simulation solves each step's
friction exactly (the sigma = 0 limit of the NLP's relaxed complementarity).
"""

from __future__ import annotations

import math
from functools import lru_cache

import casadi as ca
import numpy as np

from .prm import STAGE2_NAMES, PRMParams, prm_linear
from .reference import Reference


def transition(p: ca.SX, h: float, substeps: int) -> tuple[ca.SX, ca.SX]:
    """Phi (4x4), Gamma (4x2) with xi[k+1] = Phi xi[k] + Gamma w for constant w over h.

    Gauss-Legendre (2 stages) on the augmented system [xi; w]' = [[A, B], [0, 0]] [xi; w] is
    R(Z) = (I - Z/2 + Z^2/12)^-1 (I + Z/2 + Z^2/12); with Z block upper triangular, only the
    4x4 block needs a solve.
    """
    A, B = prm_linear()(p)
    hs = h / substeps
    I4 = ca.SX.eye(4)
    A2 = A @ A
    N11 = I4 + hs / 2 * A + hs**2 / 12 * A2
    D11 = I4 - hs / 2 * A + hs**2 / 12 * A2
    rhs = ca.horzcat(N11, hs * B)  # N12 - D12 = h B: the Z^2 / 12 terms cancel
    R = ca.solve(D11, rhs)
    Phi, Gam = R[:, :4], R[:, 4:]
    Phi_n, Gam_n = Phi, Gam
    for _ in range(substeps - 1):
        Phi_n, Gam_n = Phi @ Phi_n, Phi @ Gam_n + Gam
    return Phi_n, Gam_n


@lru_cache(maxsize=8)
def _transition_fn(h: float, substeps: int) -> ca.Function:
    p = ca.SX.sym("p", 7)
    Phi, Gam = transition(p, h, substeps)
    return ca.Function("prm_transition", [p], [Phi, Gam], ["p"], ["Phi", "Gamma"])


@lru_cache(maxsize=4)
def _sim_fn(n_steps: int, h: float) -> ca.Function:
    """n_steps of the discrete PRM with the exact per-step friction (the sigma = 0 limit).

    The interval-mean velocity is affine in the friction force f: v(f) = a + c f with c > 0,
    so the complementarity problem of one step is solved by f = clip(-a / c, -F_c, F_c).
    """
    x = ca.SX.sym("x", 4)
    Phi = ca.SX.sym("Phi", 4, 4)
    Gam = ca.SX.sym("Gam", 4, 2)
    dF = ca.SX.sym("dF")
    F_c = ca.SX.sym("F_c")
    x_free = Phi @ x + Gam[:, 1] * dF
    a = (x_free[0] - x[0]) / h
    c = Gam[0, 0] / h
    f = ca.fmin(ca.fmax(-a / c, -F_c), F_c)
    x_next = x_free + Gam[:, 0] * f
    step = ca.Function("prm_step", [x, Phi, Gam, dF, F_c], [x_next])
    return step.mapaccum("prm_sim", n_steps)


def simulate_prm(params: PRMParams, ref: Reference, t, dt: float = 1e-3) -> np.ndarray:
    """y1(t) [m] of the PRM after the step ref.delta_Fy at t = 0 from its static state.

    Uses the NLP's discretization (Gauss-Legendre for the smooth part, friction constant per
    step) with step <= dt [s] and each step's friction solved exactly; the result is
    interpolated linearly at t [s] (t >= 0).
    """
    t = np.asarray(t, dtype=float)
    t_end = float(t.max()) if t.size else 0.0
    if t_end <= 0.0:
        return np.zeros_like(t)
    n = max(1, math.ceil(t_end / dt - 1e-9))
    h = t_end / n
    Phi, Gam = _transition_fn(h, 1)(params.as_vector())
    X = _sim_fn(n, h)(ca.DM.zeros(4), Phi, Gam, ref.delta_Fy, params.F_c)
    y1 = np.concatenate([[0.0], np.asarray(X[0, :]).ravel()])
    return np.interp(t, np.linspace(0.0, t_end, n + 1), y1)


@lru_cache(maxsize=4)
def _y1_batch_fn(n_steps: int, h: float, k: int) -> ca.Function:
    """(P [7 x k], delta_Fy) -> [y1 of set 0, ..., y1 of set k-1] (1 x k n_steps):
    simulate_prm for k parameter sets at once, on two threads (the sets are independent)."""
    p = ca.MX.sym("p", 7)
    dF = ca.MX.sym("dF")
    # MX keeps the n_steps recursion a single mapaccum call instead of inlining it
    Phi, Gam = _transition_fn(h, 1)(p)
    X = _sim_fn(n_steps, h)(ca.MX.zeros(4), Phi, Gam, dF, p[3])
    one = ca.Function("y1", [p, dF], [X[0, :]])
    return one.map(k, "thread", 2)


def _y1_sets(sets: list[PRMParams], ref: Reference, t: np.ndarray, dt: float) -> np.ndarray:
    """simulate_prm for several parameter sets, rows in the order of ``sets``."""
    t_end = float(t.max())
    n = max(1, math.ceil(t_end / dt - 1e-9))
    h = t_end / n
    P = np.column_stack([q.as_vector() for q in sets])
    # map concatenates the k outputs (1 x n each) side by side
    Y = np.asarray(_y1_batch_fn(n, h, len(sets))(P, ref.delta_Fy)).reshape(len(sets), n)
    grid = np.linspace(0.0, t_end, n + 1)
    return np.vstack([np.interp(t, grid, np.concatenate([[0.0], row])) for row in Y])


def residual_jacobian(prm: PRMParams, ref: Reference, dt: float, rel_step: float = 1e-3,
                      names=STAGE2_NAMES) -> tuple[np.ndarray, np.ndarray]:
    """(y_fit, d y_fit(t_k) / d theta_i) [m, m per unit], the Jacobian (N, 4) by central
    differences of the exact-friction simulation.

    Why central differences with a relative step of about 1e-3 rather than exact derivatives:
    the friction makes y_fit(theta) continuous but only piecewise smooth: each change of the
    number of stuck time steps puts a kink in it. A derivative at one point (AD, or a tiny
    step) is that of whichever piece the estimate lies on, and jumps from piece to piece; a
    step of the size of the parameter uncertainty itself (0.1 % and up) averages over the kinks
    it crosses, which is the slope the least-squares problem sees on that scale. The smooth
    part's truncation error at this step is of order step^2 ~ 1e-6 relative, negligible.
    """
    t = np.asarray(ref.t, dtype=float)
    sets = [prm]
    for name in names:
        v = getattr(prm, name)
        sets += [prm.replace(**{name: v + rel_step * v}), prm.replace(**{name: v - rel_step * v})]
    Y = _y1_sets(sets, ref, t, dt)
    steps = np.array([2 * rel_step * getattr(prm, n) for n in names])
    return Y[0], (Y[1::2] - Y[2::2]).T / steps


def polish(prm: PRMParams, ref: Reference, dt: float = 1e-3, steps: int = 3,
           rel_step: float = 1e-3) -> tuple[PRMParams, int]:
    """Gauss-Newton steps on eq. (14) with the exact per-step friction simulation.

    Returns the polished parameters and the number of accepted steps. A step is kept only if it
    lowers the sum of squares (halved up to 4 times otherwise): the objective is piecewise
    smooth (see :func:`residual_jacobian`), so a full step can land on a worse piece.
    """
    t = np.asarray(ref.t, dtype=float)
    y_ref = np.asarray(ref.y, dtype=float)
    dt = min(dt, float(t[1] - t[0]))
    names = STAGE2_NAMES
    best, taken = prm, 0
    y, J = residual_jacobian(best, ref, dt, rel_step, names)
    r = y - y_ref
    f_best = float(r @ r)
    for it in range(steps):
        est = np.array([getattr(best, n) for n in names])
        d = -np.linalg.lstsq(J * est, r, rcond=None)[0]  # relative steps: well scaled
        if np.max(np.abs(d)) < 1e-7:  # at the optimum to well below any uncertainty
            break
        for _ in range(5):  # full step first, halved while it does not lower the SSR
            trial = best.replace(**{n: float(v * (1 + dv)) for n, v, dv in zip(names, est, d)})
            if all(getattr(trial, n) > 0 for n in names):
                r_trial = _y1_sets([trial], ref, t, dt)[0] - y_ref
                if float(r_trial @ r_trial) < f_best:
                    break
            d = d / 2
        else:
            break
        best, r, f_best, taken = trial, r_trial, float(r_trial @ r_trial), taken + 1
        if it + 1 < steps:
            _, J = residual_jacobian(best, ref, dt, rel_step, names)
    return best, taken

