"""Fixed-iteration time stepper for mechanical systems with Coulomb (set-valued) dry friction.

System (per step, ``u`` held constant)::

    M(q) q'' = F(q, q', u) + diag(mu(q, u)) phi,     phi_i in -Sgn(q'_i),

with ``mu_i >= 0`` the friction force/torque magnitude on coordinate ``i`` (``mu_i = 0`` is allowed
and simply switches friction off). Units follow the caller's: if ``q`` is in m or rad, velocities
are in m/s or rad/s, ``h`` in s, and the relaxation parameter sigma is in the units of ``q'``.

Time discretization
-------------------
Implicit midpoint for the smooth forces, Moreau-type friction on the end velocity::

    q1 = q0 + h (v0 + v1) / 2,         qm = (q0 + q1) / 2,   vm = (v0 + v1) / 2,
    M(qm) (v1 - v0) = h F(qm, vm, u) + h diag(mu(qm, u)) phi,    phi_i in -Sgn(v1_i).

Why: the users' systems are lightly damped (damping ratio ~ 0.001); implicit Euler would add
numerical damping of the order of h*omega and bias identified dampers. Implicit midpoint is
symmetric, A-stable and has |R(i omega h)| = 1: it neither adds nor removes energy from an undamped
linear oscillator (quadratic invariants are conserved exactly). On nonlinear conservative systems
it is neither exactly energy-conserving nor, in these velocity coordinates, symplectic, but being
symmetric its energy error is O(h^2) and bounded, without drift (tested over 20 000 steps).
Smooth motion is second order.

The friction law is imposed on the END velocity v1 (as in Moreau's time stepping) rather than on
vm: a stuck step then has v1 = 0 exactly and the stuck phase stays at rest; a condition on
vm = (v0 + v1)/2 would instead make v alternate +-v0 from step to step. The price is the event
resolution: a switch (reversal, stick, breakaway) is applied over the whole step in which it
happens, so event times are first order in h. Positions and amplitudes lose less: at a reversal
or a stop v = O(h), so the misplaced impulse costs only O(h^2) of energy (the Coulomb
oscillator's turning-point amplitudes and rest position converge with order two, its stop time
with order one). The friction impulse does negative work h*mu*phi.vm except at a reversal step,
where it can be positive by O(h^2).

Friction law as relaxed complementarity
---------------------------------------
Split v1 = a - b with a, b >= 0 (forward/backward slip) and use the slacks s+ = 1 + phi,
s- = 1 - phi >= 0. The law is a*s+ = 0, b*s- = 0. Relaxing both products to sigma > 0 gives the
central path  v1 (1 - phi^2) + 2 sigma phi = 0,  i.e.  phi = -v1 / (sigma + sqrt(sigma^2 + v1^2)),
unique and with |phi| < 1. Unlike a fixed tanh smoothing (which makes a stuck body creep at a
velocity set by the smoothing width), sigma is driven towards zero, so a stuck body sticks.

The unknowns are (v1, phi, a, b): a primal-dual interior-point Newton iteration. Keeping a, b as
separate iterates (rather than Newton on v1(1-phi^2) + 2 sigma phi = 0 alone, whose phi-derivative
2(sigma - v1 phi) changes sign when the iterate has v1 phi > 0, e.g. right after a reversal) makes
the condensed Jacobian  dR/dv1 + h diag(mu / D),  D = a/s+ + b/s- > 0,  as regular as the smooth
midpoint Jacobian; the Newton system stays n x n. With mu_i = 0 the phi_i block decouples and
v1_i follows the frictionless Newton iterate exactly (no division by mu, hence no NaN).

Each step warm-starts phi from the previous step and runs a FIXED schedule: sigma falls
geometrically from ``sigma0`` to ``sigma_min`` over the first iterations (each level starting from
the last), a few more iterations stay at ``sigma_min``, and a final affine-scaling (sigma = 0)
Newton step extrapolates the central path to its limit. For a strictly complementary solution that
path is analytic in sigma, so the extrapolation removes the O(sigma_min) residual creep of a stuck
coordinate and the O(sigma_min/|v1|) gap of a slipping phi to within O(sigma_min^2). The
fraction-to-boundary rule (tau = 0.995) on (a, b, s+, s-) keeps |phi| < 1 during the iteration;
it is applied per coordinate, and never to v1, which is unconstrained, so that one coordinate
near its boundary does not stall the others. The last phi is clipped to [-1, 1]. Everything is
plain SX with fmin/fmax: no rootfinder, no data-dependent Python branches, so the step can be
code-generated.

Pattern predictor. Most steps keep the previous step's stick/slip pattern (on the dsa150's
20 s step, 99.8 % of them). With that pattern fixed the step is a smooth system (stuck: v1_i = 0,
phi_i unknown; slipping: phi_i = -sign(v0_i), v1_i unknown), solved by two chord-Newton
iterations on the same Jacobian; the answer is taken when it is consistent and converged,
otherwise the interior-point iteration above runs instead (a short-circuit conditional, so a
step costs one or the other, plus the predictor on a change of pattern). Taken, it agrees with
the interior-point answer to 1e-12 where that converged, and it is closer to the exact step
where that did not (a degenerate event).

Convergence check: ``res`` is, in velocity units, the larger of ||M(qm)^-1 R_dyn||_inf (dynamics
residual) and the natural residual of the friction law, ||lam - clip(lam - v1, -c, c)||_inf with
c_i = h mu_i / M_ii and lam = c * phi. It is ~1e-12 or smaller after convergence; a step at an
exactly degenerate event (v1 ~ 0 with |phi| ~ 1) may show a larger value.
"""

from __future__ import annotations

import math

import casadi as ca

from ..compiled import compile_function

__all__ = ["build_step", "build_simulator"]

_TAU = 0.995  # fraction-to-boundary: standard interior-point value
_TINY = 1e-200  # guards divisions in the step-length ratio; never a physical magnitude


def _max_step(x, dx):
    """Largest step in (0, 1] with x + alpha*dx >= (1 - tau) x, elementwise (x > 0)."""
    return ca.fmin(1.0, _TAU * x / ca.fmax(-dx, _TINY))


def build_step(
    q: ca.SX,
    v: ca.SX,
    u: ca.SX,
    M: ca.SX,
    F: ca.SX,
    mu: ca.SX,
    *,
    name: str = "step",
    sigma0: float = 1e-3,
    sigma_min: float = 1e-12,
    n_iter: int = 14,
    n_homotopy: int | None = None,
    phi_margin: float = 1e-3,
    inline: bool = True,
    chord: bool = True,
    predictor: bool = True,
    n_predict: int = 2,
    v_stick: float = 1e-9,
) -> ca.Function:
    """One step of the midpoint/Moreau scheme with relaxed-complementarity friction.

    Args:
        q, v: SX column symbols (n), generalized coordinates [m or rad] and velocities.
        u: SX column symbol (m, may be empty), parameters held constant over the step.
        M: n x n SX expression in (q, u), symmetric positive definite mass matrix.
        F: n SX expression in (q, v, u), all smooth generalized forces.
        mu: n SX expression in (q, u), friction magnitudes >= 0 (same units as F).
        name: name of the returned Function.
        sigma0: first relaxation level [units of v]; of the order of the smallest slip velocity
            worth resolving at the start of a step.
        sigma_min: last relaxation level [units of v]. At a degenerate event (breakaway or
            stop: v1 -> 0 while |phi| -> 1) the relaxed solution is only O(sqrt(sigma)) close to
            the exact one and the sigma = 0 extrapolation cannot help; 1e-12 keeps the residual
            of such steps below ~1e-7 (1e-9 gives ~1e-6) at no cost elsewhere.
        n_iter: total Newton iterations (homotopy plus iterations at sigma_min), not counting
            the final sigma = 0 extrapolation step.
        n_homotopy: iterations over which sigma falls from sigma0 to sigma_min (default: one per
            decade, at most n_iter).
        phi_margin: the warm-start phi is pulled this far inside (-1, 1) so the iteration starts
            strictly interior.
        inline: build the step as one flat SX algorithm (fastest for small models). With
            False the step is an MX Function that calls the Newton iteration n_iter times
            instead of repeating it: for large models (the PAM's iteration is ~10^4
            instructions) this keeps generated and JIT-compiled code n_iter times smaller.
        chord: evaluate the smooth part's Jacobian dR/dw once per step, at the warm start,
            and keep it for all iterations (the friction terms c = h mu / D stay exact in
            each). The converged step is the same: the Jacobian changes by O(h |v1 - v0|)
            over a step, so the smooth residual still contracts by ~1e-5 per iteration, far
            faster than the sigma schedule asks. It halves the PAM iteration's cost (its
            Jacobian is twice the work of its residual).
        predictor: (with ``inline=False`` and ``chord``) first try the step with the previous
            step's stick/slip pattern: a coordinate with friction that starts the step at rest
            (|v| <= ``v_stick``) stays stuck (v1 = 0, phi unknown), every other one slips in
            the direction it moves (phi = -sign(v), v1 unknown): a smooth system, ``n_predict``
            chord-Newton iterations on the same Jacobian. The answer is taken when it
            is consistent (stuck: |phi| <= 1; slipping: v1 keeps the sign of v) and its
            residual is below 1e-11; otherwise (the pattern changes: a stop, a breakaway, a
            reversal) the interior-point iteration runs, and only then (a short-circuit
            conditional: the branch not taken costs nothing). Where the pattern holds, the
            two agree to the interior-point iteration's own accuracy (~1e-12 and below).
        n_predict: chord-Newton iterations of the predictor.
        v_stick: velocity at or below which a coordinate with friction counts as stuck at the
            start of a step [units of v]; stuck steps end at exactly 0 (predictor) or at
            O(sigma_min^2) (interior point).

    Returns:
        Function name(q, v, phi, u, h) -> (q_next, v_next, phi_next, res); phi is the friction
        multiplier in [-1, 1] (pass phi_next into the next step), res the final residual [units
        of v].
    """
    n = q.numel()
    if not (0 < sigma_min <= sigma0):
        raise ValueError("need 0 < sigma_min <= sigma0")
    if n_iter < 1:
        raise ValueError("n_iter must be >= 1")
    if n_homotopy is None:
        n_homotopy = max(1, round(math.log10(sigma0 / sigma_min)) + 1)
    n_homotopy = min(int(n_homotopy), int(n_iter))

    f_M = ca.Function("M", [q, u], [M])
    f_F = ca.Function("F", [q, v, u], [F])
    f_mu = ca.Function("mu", [q, u], [mu])

    # Newton iteration as a Function of the iterate, built once and inlined n_iter times below.
    w, phi, a, b = (ca.SX.sym(s, n) for s in ("w", "phi_i", "a", "b"))
    h, sigma = ca.SX.sym("h"), ca.SX.sym("sigma")
    qm = q + h / 4 * (v + w)
    Mm, mum = f_M(qm, u), f_mu(qm, u)
    R = ca.mtimes(Mm, w - v) - h * f_F(qm, (v + w) / 2, u) - h * mum * phi
    # The smooth Jacobian: an input of the iteration with chord (evaluated once per step by
    # f_J), else its own expression.
    J_exact = ca.jacobian(R, w)
    Jin = ca.SX.sym("J", n, n)
    J = Jin if chord else J_exact

    sp, sm = 1 + phi, 1 - phi
    ra, rb = a * sp - sigma, b * sm - sigma
    D = a / sp + b / sm
    rt = -(w - a + b) - ra / sp + rb / sm
    c = h * mum / D
    dw = ca.solve(J + ca.diag(c), -R + c * rt)
    dphi = (rt - dw) / D
    da = (-ra - a * dphi) / sp
    db = (-rb + b * dphi) / sm
    alpha = ca.fmin(
        ca.fmin(_max_step(a, da), _max_step(b, db)),
        ca.fmin(_max_step(sp, dphi), _max_step(sm, -dphi)),
    )
    args = [q, v, u, h, w, phi, a, b, sigma] + ([Jin] if chord else [])
    # Common subexpressions (the kinematics' trigonometry appears many times over in M, F and
    # their derivatives) are computed once: about half the instructions.
    newton = ca.Function(
        "newton", args, ca.cse([w + dw, phi + alpha * dphi, a + alpha * da, b + alpha * db])
    )
    affine = ca.Function("affine", args, ca.cse([w + dw, ca.fmin(1, ca.fmax(-1, phi + dphi))]))
    f_J = ca.Function("smooth_jacobian", [q, v, u, h, w, phi], ca.cse([J_exact]))

    # Residual of the unrelaxed step equations, in velocity units (see module docstring).
    rv = ca.solve(Mm, R)
    cm = h * mum / ca.diag(Mm)
    lam = cm * phi
    law = lam - ca.fmin(cm, ca.fmax(-cm, lam - w))
    f_res = ca.Function("res", [q, v, u, h, w, phi],
                        ca.cse([ca.fmax(ca.norm_inf(rv), ca.norm_inf(law))]))

    # The predictor's chord-Newton iteration for a fixed pattern: stuck (s_i = 1) solves for
    # phi_i with w_i = 0, slipping (s_i = 0) for w_i with phi_i fixed. Column i of its matrix is
    # dR/dphi_i = -h mu_i e_i when stuck, dR/dw_i otherwise.
    s_stuck = ca.SX.sym("stuck", n)
    Jp = J @ ca.diag(1 - s_stuck) - h * ca.diag(mum * s_stuck)
    dp = ca.solve(Jp, -R)
    pnewton = ca.Function("predict", [q, v, u, h, w, phi, s_stuck, Jin],
                          ca.cse([w + (1 - s_stuck) * dp, phi + s_stuck * dp]))
    f_mu0 = ca.Function("mu0", [q, u], [mu])

    # The step itself: warm start, fixed sigma schedule, affine extrapolation.
    sym = ca.SX.sym if inline else ca.MX.sym
    q0, v0, phi0 = (sym(s, n) for s in ("q", "v", "phi"))
    u0, h0 = sym("u", u.numel()), sym("h")
    ratio = sigma_min / sigma0

    def warm_phi(phi0):
        return ca.fmin(1 - phi_margin, ca.fmax(-(1 - phi_margin), phi0))

    def interior_point(q0, v0, phi0, u0, h0, Jk):
        """(q1, v1, phi1, res) of the interior-point iteration; Jk: [the smooth Jacobian at
        the warm start] with chord, else []."""
        p = warm_phi(phi0)
        wk = v0
        # a, b: central-path slips at sigma0 for the warm-start phi, plus the previous slip.
        # This start is well centred (products >= sigma0) but not consistent with w = a - b;
        # Newton removes that linear mismatch (infeasible start). Starting instead from
        # a - b = v0 exactly converged measurably worse in the tests of this scheme
        # (residuals 10-100x larger).
        ak = sigma0 / (1 + p) + ca.fmax(v0, 0)
        bk = sigma0 / (1 - p) + ca.fmax(-v0, 0)
        for k in range(n_iter):
            s_k = sigma0 * ratio ** min(1.0, k / max(1, n_homotopy - 1))
            wk, p, ak, bk = newton(q0, v0, u0, h0, wk, p, ak, bk, s_k, *Jk)
        wk, p = affine(q0, v0, u0, h0, wk, p, ak, bk, 0.0, *Jk)
        return q0 + h0 / 2 * (v0 + wk), wk, p, f_res(q0, v0, u0, h0, wk, p)

    Jk = [f_J(q0, v0, u0, h0, v0, warm_phi(phi0))] if chord else []
    if predictor and chord and not inline:
        has_mu = f_mu0(q0, u0) > 0
        stuck = has_mu * (ca.fabs(v0) <= v_stick)
        wp = (1 - stuck) * v0
        pp = stuck * ca.fmin(1, ca.fmax(-1, phi0)) - (1 - stuck) * ca.sign(v0)
        for _ in range(n_predict):
            wp, pp = pnewton(q0, v0, u0, h0, wp, pp, stuck, *Jk)
        res_p = f_res(q0, v0, u0, h0, wp, pp)
        slip_ok = ca.logic_or(1 - has_mu, wp * v0 > 0)
        consistent = ca.if_else(stuck, ca.fabs(pp) <= 1, slip_ok)
        ok = ca.logic_and(ca.mmin(consistent) > 0, res_p <= 1e-11)
        predicted = ca.vertcat(q0 + h0 / 2 * (v0 + wp), wp, pp, res_p)
        # A switch between two Functions of the same inputs: the predicted step, passed in
        # (not recomputed: an if_else of the two expressions would evaluate the predictor
        # again inside its branch), and the interior-point iteration, evaluated only when the
        # pattern fails, on the Jacobian already computed.
        ins = [ca.MX.sym(s, n) for s in ("q", "v", "phi")] + [
            ca.MX.sym("u", u.numel()), ca.MX.sym("h"), ca.MX.sym("J", n, n),
            ca.MX.sym("predicted", 3 * n + 1)]
        f_ip = ca.Function("interior_point", ins,
                           [ca.vertcat(*interior_point(*ins[:5], [ins[5]]))])
        f_take = ca.Function("predicted", ins, [ins[6]])
        switch = ca.Function.conditional("pattern_switch", [f_ip], f_take)
        out = switch(ok, q0, v0, phi0, u0, h0, Jk[0], predicted)  # 0: f_ip, 1: f_take
        q1, wk, p, res = out[:n], out[n:2 * n], out[2 * n:3 * n], out[3 * n]
    else:
        q1, wk, p, res = interior_point(q0, v0, phi0, u0, h0, Jk)
    return ca.Function(
        name,
        [q0, v0, phi0, u0, h0],
        [q1, wk, p, res],
        ["q", "v", "phi", "u", "h"],
        ["q_next", "v_next", "phi_next", "res"],
    )


def build_simulator(
    step: ca.Function,
    n_steps: int,
    name: str = "simulate",
    *,
    jit: bool = False,
    compiler_flags: tuple[str, ...] = ("-O2",),
) -> ca.Function:
    """Run ``step`` n_steps times with u and h fixed (mapaccum).

    Returns Function name(q0, v0, phi0, u, h) -> (Q, V, PHI, RES), each n x n_steps (RES
    1 x n_steps): the states after each step. With ``jit=True`` the step is compiled by the
    system C compiler (:mod:`panto_casadi.compiled`, cached on disk by the code's hash): for a
    2-DOF nonlinear model this took ~0.5 s and made 20 000 steps ~4x faster (0.03 s instead of
    0.12 s in CasADi's virtual machine), for the PAM ~2 s and ~20x. An MX step (inline=False)
    keeps its calls to the Newton iteration, which is then compiled once.
    """
    if jit:
        step = compile_function(step, compiler_flags)
    acc = step.mapaccum(f"{name}_acc", n_steps, 3)
    q0, v0, phi0 = (ca.MX.sym(s, step.size1_in(i)) for i, s in enumerate(("q0", "v0", "phi0")))
    u, h = ca.MX.sym("u", step.size1_in(3)), ca.MX.sym("h")
    out = acc(q0, v0, phi0, ca.repmat(u, 1, n_steps), ca.repmat(h, 1, n_steps))
    return ca.Function(
        name, [q0, v0, phi0, u, h], out, ["q0", "v0", "phi0", "u", "h"], ["Q", "V", "PHI", "RES"]
    )
