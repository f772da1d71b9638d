"""The PRM's one discrete model: fitted, simulated and exported alike.

Smooth part. Eq. (12) without friction is linear, x' = A x + B u + c (``prm_linear``; c is
gravity). Over a step of length h with u held, 2-stage Gauss-Legendre collocation on the
input-augmented system [x; u; 1]' = [[A, B, c], [0, 0, 0]] [x; u; 1] gives
x[k+1] = Phi x[k] + Gamma [u; 1], the (2,2) Pade approximant of the matrix exponential:
symplectic (no numerical damping: the panhead mode's damping ratio is ~0.0015 and a damped
scheme would bias D_c), fourth order in phase. Phi and Gamma depend on the parameters and h only.

Dry friction. The friction force f on m_a is held over the step like F_ext (Gamma's column 0).
Its work over the step is f times the step-mean velocity w = (y1[k+1] - y1[k]) / h, which is
affine in f: w = a + c f with c = Gamma[0, 0] / h > 0. Coulomb's law on w (slip: f = -F_c
sgn(w); stick: w = 0 with |f| <= F_c) is then a scalar complementarity problem with the closed
form f = clip(-a / c, -F_c, F_c): the sigma -> 0 limit of the identification NLP's relaxed
complementarity, with no iteration. A stuck step leaves y1 exactly unchanged (w is written as a
soft threshold, so no rounding residue).

Who uses it: :func:`simulate_prm` (the reported fit, the polish and the intervals of
:mod:`panto_casadi.estimation`), the exported C ``prm_step(x, u, p, h)`` (the composition of
the two Functions below, built by :func:`prm_step`) and the identification NLP's interval model
(:func:`transition`, with friction held over a coarser shooting interval).
"""

from __future__ import annotations

import math
from functools import lru_cache

import casadi as ca
import numpy as np

from ..compiled import compile_function, compiler
from ..models.prm import PARAM_NAMES, F_ext_eq15, PRMParams, prm_mechanics, y2_static_eq15

_TINY = 1e-300  # guards -a/c: c = Gamma[0,0]/h > 0 for every admissible parameter set


def gauss_legendre(A, B, h, substeps: int = 1):
    """Phi, Gamma with x[k+1] = Phi x[k] + Gamma w for x' = A x + B w, w held over h [s]
    (``substeps`` steps of h / substeps); any linear model (the PRM, an N-mass chain).

    2-stage Gauss-Legendre on the augmented system [x; w]' = [[A, B], [0, 0]] [x; w] is
    R(Z) = (I - Z/2 + Z^2/12)^-1 (I + Z/2 + Z^2/12); with Z block upper triangular only the
    n x n block needs a solve, and the Z^2/12 terms of the input columns cancel.
    """
    n = A.shape[0]
    hs = h / substeps
    I = ca.SX.eye(n)
    A2 = A @ A
    N11 = I + hs / 2 * A + hs**2 / 12 * A2
    D11 = I - hs / 2 * A + hs**2 / 12 * A2
    R = ca.solve(D11, ca.horzcat(N11, hs * B))
    Phi, Gam = R[:, :n], R[:, n:]
    Phi_n, Gam_n = Phi, Gam
    for _ in range(substeps - 1):
        Phi_n, Gam_n = Phi @ Phi_n, Phi @ Gam_n + Gam
    return Phi_n, Gam_n


#: z1 = 3 + i sqrt(3), a root of z^2 - 6 z + 12: I - Z/2 + Z^2/12 = (Z - z1 I)(Z - z2 I) / 12
_SQ3 = math.sqrt(3.0)


def _cmul(a, b):
    """Product of complex numbers held as (re, im) pairs of SX scalars."""
    return a[0] * b[0] - a[1] * b[1], a[0] * b[1] + a[1] * b[0]


def _mkd(p):
    """M, K, D (2x2) and the force of the inputs Bf (2x3 over [F_ext, F_y, 1], gravity in the
    last column) of M q'' = -K q - D q' + Bf [u; 1]: the Jacobians of the PRM's generalized force
    (Lagrangian (8), Rayleigh function (9)), so nothing here is a hand-written coefficient."""
    mech = prm_mechanics()
    state = ca.vertcat(mech.q, mech.v, mech.u)
    gravity = ca.substitute(mech.F, state, ca.DM.zeros(6))
    parts = [mech.M, -ca.jacobian(mech.F, mech.q), -ca.jacobian(mech.F, mech.v),
             ca.horzcat(ca.jacobian(mech.F, mech.u), gravity)]
    return ca.substitute(parts, [mech.p], [p])


def gl_columns(M, K, D, h, cols):
    """D11^-1 h s, D11 = I - Z/2 + Z^2/12 with Z = h A, for columns s = [s_q; M^-1 f_v] of a
    2-mass model x' = A x = [q'; M^-1 (-K q - D q')] (+ inputs): the Gauss-Legendre transition
    written for the structure, ``cols`` a list of (s_q, f_v) pairs of 2-vectors.

    Returns (cols', sigma, sigma_v): D11^-1 h s = [sigma q'; sigma_v v'] for each (q'; v') of
    cols', so that a caller can do its own work (the friction's clip) before the one division
    that sigma holds, in parallel with it.

    D11 = (Z - z1 I)(Z - z2 I) / 12 with z1, z2 = 3 +- i sqrt(3), so by partial fractions
    D11^-1 s' = 4 sqrt(3) Im[(Z - z1 I)^-1 s'] for real s'. The block rows of (Z - z1 I) y = h s
    leave one complex symmetric 2x2 system for the position part, T y_q = -M g with
    T = h^2 K + z1 h D + z1^2 M and M g = h^2 (f_v + D s_q) + z1 h M s_q, and
    y_v = s_q + z1 y_q / h. T is never singular for a stable model (the eigenvalues of Z lie in
    the closed left half-plane, z1 in the right one), whatever h: one complex determinant and
    one real division serve every column, against a 4x4 factorization per call before.
    """
    z1, z1sq = (3.0, _SQ3), (6.0, 6.0 * _SQ3)
    h2 = h * h
    # M, K, D are symmetric (Hessians of quadratic forms), so T is: its (1, 0) entry is the
    # (0, 1) one (the expressions CasADi derives for the two differ in form, not in value)
    T00, T01, T11 = ((h2 * K[i, j] + 3.0 * h * D[i, j] + z1sq[0] * M[i, j],
                      _SQ3 * h * D[i, j] + z1sq[1] * M[i, j]) for i, j in ((0, 0), (0, 1), (1, 1)))
    ad, bb = _cmul(T00, T11), _cmul(T01, T01)
    det = (ad[0] - bb[0], ad[1] - bb[1])
    # -T^-1 = -(adj T) conj(det) / |det|^2: P = -(adj T) conj(det) here, the 1 / |det|^2 in sigma
    cdet = (-det[0], det[1])
    P01 = _cmul(cdet, (-T01[0], -T01[1]))
    P = [[_cmul(cdet, T11), P01], [P01, _cmul(cdet, T00)]]
    sigma = 4.0 * _SQ3 / (det[0] * det[0] + det[1] * det[1])
    sigma_v = 4.0 * _SQ3 / ((det[0] * det[0] + det[1] * det[1]) * h)
    out = []
    for s_q, f_v in cols:
        s_q, f_v = ca.SX(s_q), ca.SX(f_v)
        Ms, rhs = M @ s_q, h2 * (f_v + D @ s_q)
        Mg = [(rhs[i] + 3.0 * h * Ms[i], _SQ3 * h * Ms[i]) for i in range(2)]
        w = []
        for i in range(2):
            a0, a1 = _cmul(P[i][0], Mg[0]), _cmul(P[i][1], Mg[1])
            w.append((a0[0] + a1[0], a0[1] + a1[1]))
        # w = y_q |det|^2 / (4 sqrt 3): the answer is Im of y_q and of y_v = s_q + z1 y_q / h
        out.append(ca.vertcat(w[0][1], w[1][1], z1[1] * w[0][0] + z1[0] * w[0][1],
                              z1[1] * w[1][0] + z1[0] * w[1][1]))
    return out, sigma, sigma_v


def gl_solve(M, K, D, h, cols):
    """D11^-1 h s for each column of ``cols`` (see :func:`gl_columns`)."""
    out, sigma, sigma_v = gl_columns(M, K, D, h, cols)
    scale = ca.vertcat(sigma, sigma, sigma_v, sigma_v)
    return [scale * c for c in out]


def transition(p: ca.SX, h, substeps: int = 1) -> tuple[ca.SX, ca.SX]:
    """Phi (4x4), Gamma (4x3) of the PRM: x[k+1] = Phi x[k] + Gamma [F_ext, F_y, 1] for
    inputs held over h [s] (``substeps`` steps of h / substeps). In deviations from the static
    state (eq. 15) the constant (gravity) column drops out.

    The same numbers as :func:`gauss_legendre` on ``prm_linear`` (to round-off, a test), from
    :func:`gl_solve`: Phi = I + D11^-1 h A (as N11 - D11 = h A), Gamma = D11^-1 h B.
    """
    M, K, D, Bf = _mkd(p)
    hs = h / substeps
    e = [ca.DM([1.0, 0.0]), ca.DM([0.0, 1.0])]
    zero = ca.DM.zeros(2)
    cols = ([(zero, -K[:, j]) for j in range(2)] + [(e[j], -D[:, j]) for j in range(2)]
            + [(zero, Bf[:, j]) for j in range(3)])
    Y = ca.horzcat(*gl_solve(M, K, D, hs, cols))
    Phi, Gam = ca.SX.eye(4) + Y[:, :4], Y[:, 4:]
    Phi_n, Gam_n = Phi, Gam
    for _ in range(substeps - 1):
        Phi_n, Gam_n = Phi @ Phi_n, Phi @ Gam_n + Gam
    return Phi_n, Gam_n


@lru_cache(maxsize=1)
def prm_transition() -> ca.Function:
    """``prm_transition(p, h) -> (Phi, Gamma)`` of :func:`transition` with one step."""
    p, h = ca.SX.sym("p", len(PARAM_NAMES)), ca.SX.sym("h")
    Phi, Gam = transition(p, h)
    return ca.Function("prm_transition", [p, h], [Phi, Gam], ["p", "h"], ["Phi", "Gamma"])


def _max(a, b):
    """max(a, b) as a select (fmax(a, b) for finite a, b, and b where a is NaN): CasADi writes
    fmax/fmin into C as calls of libm's fmax/fmin, which gcc does not inline without
    -ffast-math; a select is a compare and a jump (prm_advance 2.5x faster, 2x with stick
    and slip in random order)."""
    return ca.if_else(a > b, a, b)


def _min(a, b):
    """min(a, b) as a select (see :func:`_max`)."""
    return ca.if_else(a < b, a, b)


def coulomb_force(d, g, F_c):
    """(f, d_w) of one step's Coulomb friction F_c [N] on a coordinate that moves by d + g f
    over the step (d: without friction [m]; g > 0: per unit friction force [m/N]): the force
    f = clip(-d / g, -F_c, F_c) and the displacement d_w = d + g f, written as a soft threshold
    so that a stuck step gives exactly 0. Positively homogeneous: d, g scaled by the same
    s > 0 leave f and scale d_w by s."""
    f = _min(F_c, _max(-d / _max(g, _TINY), -F_c))
    return f, _max(d - g * F_c, 0) + _min(d + g * F_c, 0)


def coulomb_step(x, x_free, gam_f, F_c, h, i: int = 0):
    """End state of a step with Coulomb friction F_c [N] on position coordinate ``i`` (module
    docstring): ``x_free`` the end state without friction, ``gam_f`` the end state's response
    to a unit friction force held over the step [per N]; the velocity of coordinate i is the
    step-mean (x_next[i] - x[i]) / h, so Coulomb's law on it is :func:`coulomb_force` on the
    displacements d = h a, g = h c (h cancels from f = clip(-a / c))."""
    f, dw = coulomb_force(x_free[i] - x[i], gam_f[i], F_c)
    x_next = x_free + gam_f * f
    return ca.vertcat(x_next[:i], x[i] + dw, x_next[i + 1:])


def _advance(x, u, Phi, Gam, F_c, h):
    """x_next of one PRM step: held inputs, friction on m_a (Gamma's F_ext column)."""
    return coulomb_step(x, Phi @ x + Gam @ ca.vertcat(u, 1), Gam[:, 0], F_c, h)


@lru_cache(maxsize=1)
def prm_advance() -> ca.Function:
    """``prm_advance(x, u, Phi, Gamma, F_c, h) -> x_next``: one step with a given transition.

    x = [y1, y2, y1', y2'] [m, m, m/s, m/s], u = [F_ext, F_y] [N], F_c [N], h [s]. A
    simulation computes (Phi, Gamma) once and maps this over its steps.
    """
    x, u = ca.SX.sym("x", 4), ca.SX.sym("u", 2)
    Phi, Gam = ca.SX.sym("Phi", 4, 4), ca.SX.sym("Gamma", 4, 3)
    F_c, h = ca.SX.sym("F_c"), ca.SX.sym("h")
    return ca.Function("prm_advance", [x, u, Phi, Gam, F_c, h],
                       [_advance(x, u, Phi, Gam, F_c, h)],
                       ["x", "u", "Phi", "Gamma", "F_c", "h"], ["x_next"])


@lru_cache(maxsize=1)
def prm_step() -> ca.Function:
    """``prm_step(x, u, p, h) -> x_next``: the exported one-step Function, the step of
    :func:`prm_advance` with the transition of :func:`prm_transition`, as one flat SX algorithm
    (the C a controller calls: no iteration, no data-dependent loop, no allocation).

    Phi x + Gamma [u; 1] = x + D11^-1 h (A x + B u + c), so the step solves for two columns
    (the free motion from x, the response to friction) with :func:`gl_columns` instead of
    forming Phi and Gamma: the same numbers to round-off (closer to exact arithmetic than the
    product with Phi, whose x + (Phi - I) x loses digits of a small step; a test), a fraction
    of the operations.
    """
    x, u = ca.SX.sym("x", 4), ca.SX.sym("u", 2)
    p, h = ca.SX.sym("p", len(PARAM_NAMES)), ca.SX.sym("h")
    M, K, D, Bf = _mkd(p)
    q, v = x[:2], x[2:]
    force = -K @ q - D @ v + Bf @ ca.vertcat(u, 1)  # M (A x + B u + c)'s velocity rows
    (free, gam_f), sigma, sigma_v = gl_columns(M, K, D, h, [(v, force),
                                                            (ca.DM.zeros(2), Bf[:, 0])])
    # the friction's clip on the unscaled columns (coulomb_force is homogeneous), so that its
    # division and sigma's run side by side instead of one after the other
    f, dw = coulomb_force(free[0], gam_f[0], p[PARAM_NAMES.index("F_c")])
    inc = free + gam_f * f
    x_next = x + ca.vertcat(sigma * dw, sigma * inc[1], sigma_v * inc[2], sigma_v * inc[3])
    return ca.Function("prm_step", [x, u, p, h], [ca.cse(x_next)], ["x", "u", "p", "h"],
                       ["x_next"])


# --------------------------------------------------------------------------------------------
# The step test: the PRM at rest (eq. 15), contact force stepped by delta_Fy at t = 0


def static_state(params: PRMParams, F_y0: float) -> tuple[np.ndarray, np.ndarray]:
    """(x0, u0): the rest state of eq. (15) with y1 = 0 under F_y0 [N], and its inputs."""
    x0 = np.array([0.0, y2_static_eq15(params.m_b, params.K_d, F_y0), 0.0, 0.0])
    u0 = np.array([F_ext_eq15(params.m_a, params.m_b, F_y0), F_y0])
    return x0, u0


def steps_for(t_end: float, dt: float) -> tuple[int, float]:
    """(n, h): the fewest steps of at most dt [s] that end exactly at t_end [s]."""
    n = max(1, math.ceil(t_end / dt - 1e-9))
    return n, t_end / n


#: Steps per call of the compiled simulation chunk. The chunk's loop runs in C; the MX loop over
#: chunks costs ~1/_CHUNK of a step each, and a record is padded to whole chunks (the extra
#: steps past its end are simulated and dropped).
_CHUNK = 256


@lru_cache(maxsize=1)
def _chunk() -> ca.Function:
    """``_CHUNK`` steps of :func:`prm_advance` as one Function (x, u, Phi, Gamma, F_c, h) ->
    (x_end, y1 [1 x _CHUNK]), compiled with the system C compiler when there is one (cached on
    disk, :mod:`panto_casadi.compiled`).

    Compiled, a step costs ~0.15 us instead of ~1.2 us in CasADi's virtual machine: the polish
    and the intervals simulate the record tens of times.
    """
    adv = prm_advance()
    x, u = ca.MX.sym("x", 4), ca.MX.sym("u", 2)
    Phi, Gam = ca.MX.sym("Phi", 4, 4), ca.MX.sym("Gamma", 4, 3)
    F_c, h = ca.MX.sym("F_c"), ca.MX.sym("h")
    X = adv.mapaccum("acc", _CHUNK, [0], [0])(x, u, Phi, Gam, F_c, h)
    f = ca.Function(f"prm_chunk{_CHUNK}", [x, u, Phi, Gam, F_c, h], [X[:, -1], X[0, :]],
                    ["x", "u", "Phi", "Gamma", "F_c", "h"], ["x_end", "y1"])
    return compile_function(f) if compiler() is not None else f


@lru_cache(maxsize=8)
def _y1_sim(n_steps: int, k: int) -> ca.Function:
    """(P [7 x k], F_y0, delta_Fy, h) -> y1 of k parameter sets over n_steps (1 x k n_steps),
    the sets on two threads (they are independent)."""
    p = ca.MX.sym("p", len(PARAM_NAMES))
    F_y0, dF, h = ca.MX.sym("F_y0"), ca.MX.sym("dF"), ca.MX.sym("h")
    m_a, F_c, m_b, K_d = (p[PARAM_NAMES.index(n)] for n in ("m_a", "F_c", "m_b", "K_d"))
    x0 = ca.vertcat(0, y2_static_eq15(m_b, K_d, F_y0), 0, 0)
    u = ca.vertcat(F_ext_eq15(m_a, m_b, F_y0), F_y0 + dF)
    tr = prm_transition()(p=p, h=h)
    # MX keeps the recursion one mapaccum call over the chunks instead of inlining it
    run = _chunk().mapaccum("prm_sim", -(-n_steps // _CHUNK), [0], [0])
    Y = run(x=x0, u=u, Phi=tr["Phi"], Gamma=tr["Gamma"], F_c=F_c, h=h)["y1"]
    one = ca.Function("y1", [p, F_y0, dF, h], [Y[0, :n_steps]])
    return one.map(k, "thread", 2)


def _call(f: ca.Function, *args) -> np.ndarray:
    """The only output of ``f`` at dense numeric ``args``, its nonzeros written straight into
    a numpy array: converting a long output to a DM and on to numpy costs ~80 ns an element
    (15 ms for the 9 sets of a difference stencil over 20 s at 1 ms)."""
    buf, run = f.buffer()
    ins = []
    for i, a in enumerate(args):
        a = np.asarray(a, dtype=float).ravel(order="F")
        if a.size != f.nnz_in(i):  # an argument a mapped Function repeats over its copies
            a = np.tile(a, f.nnz_in(i) // a.size)
        ins.append(np.ascontiguousarray(a))
        buf.set_arg(i, memoryview(ins[-1]))
    out = np.empty(f.nnz_out(0))
    buf.set_res(0, memoryview(out))
    run()
    return out


def simulate_y1(sets: list[PRMParams], F_y0: float, delta_Fy: float, t,
                dt: float = 1e-3) -> np.ndarray:
    """y1(t) [m] of each parameter set (rows) after the step delta_Fy [N] at t = 0 from the
    rest state under F_y0 [N]; steps of at most dt [s], linear interpolation at t [s] >= 0."""
    t = np.asarray(t, dtype=float)
    t_end = float(t.max()) if t.size else 0.0
    if t_end <= 0.0:
        return np.zeros((len(sets), t.size))
    n, h = steps_for(t_end, dt)
    P = np.column_stack([q.as_vector() for q in sets])
    Y = _call(_y1_sim(n, len(sets)), P, F_y0, delta_Fy, h).reshape(len(sets), n)
    grid = np.linspace(0.0, t_end, n + 1)
    return np.vstack([np.interp(t, grid, np.concatenate([[0.0], row])) for row in Y])


def simulate_prm(params: PRMParams, F_y0: float, delta_Fy: float, t,
                 dt: float = 1e-3) -> np.ndarray:
    """y1(t) [m] of one parameter set, see :func:`simulate_y1`."""
    return simulate_y1([params], F_y0, delta_Fy, t, dt)[0]
