"""The closed loop as a linear discrete system: eigenvalues and loop transfer for a plant
other than the design model.

Plant (sampled at the controller's period, friction-free): a two-mass PRM with parameters of
its own, the line as a spring k [N/m] (and an optional wire mass m_w [kg] moving with the
panhead, so that the measured contact force k dy2 + m_w dy2'' differs from the spring's),
and an actuator with its own lag and delay. Controller: the law's own Function
:func:`.law.ctrl_update` without the PRM's friction, linearized at rest (where its limits do
not act). The state of the loop is [plant x (4), plant lag, plant's command buffer,
controller state without F_ref (estimator prior (5), modelled lag, command buffer, integral,
low-passed force error, last command)], in deviations from rest.

The matrices come from one symbolic sample of plant and controller (CasADi SX) and its
Jacobian, so the closed loop is exactly the composition of the two sample steps.
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from . import model as mdl
from .design import ControllerDesign, actuator_coefficients, delay_samples
from .law import ctrl_line, ctrl_update, initial_state


@functools.lru_cache(maxsize=4096)
def _plant(prm: mdl.Model, k: float, m_w: float, Ts: float, c_w: float = 0.0):
    """(Phi, Gamma, c_F, layout) of the plant in deviations: inputs [force on the frame,
    force down on the panhead, force up on the mass below the panhead] (Gamma n_x x 3; the
    contact-force disturbance f_d enters through the second), F = c_F x + f_d. Cached (the
    robustness checks run the same corner plants against the controller at many speeds);
    the arrays are read-only."""
    p = mdl.with_head_mass(prm, m_w)
    lay = mdl.layout(p)
    A, B = mdl.continuous(p)
    Ak = A.copy()
    Ak[:, lay.i_head] += k * B[:, 1]
    Ak[:, lay.n_q + lay.i_head] += c_w * B[:, 1]
    Phi, Gam = mdl.discretize(p, Ak, B, Ts)
    # measured force: k dy2 + m_w dy2'' (the wire mass's inertia is felt by the load cells)
    c_F = np.zeros(lay.n_x)
    c_F[lay.i_head] = k
    c_F[lay.n_q + lay.i_head] += c_w
    c_F += m_w * Ak[lay.n_q + lay.i_head, :]
    for a in (Phi, Gam, c_F):
        a.flags.writeable = False
    return Phi, Gam, c_F, lay


def controller_matrices(design: ControllerDesign, line=None):
    """(Ac, Bc, Cc, Dc) of the controller linearized at rest, in deviations: sc[k+1] = Ac sc +
    Bc [y1, F - F_ref], u = Cc sc + Dc [y1, F - F_ref], from the law's own Functions without
    the PRM's friction (the limits do not act at rest). ``line`` = (v [m/s], L [m], d [m])
    for the speed gate and the harmonic law's schedule (None: on, no harmonic); its state
    without F_ref."""
    g = design
    update = ctrl_update(g, friction=False)
    # no line given: the law on (past its speed gate), without harmonics (all above 20 Hz)
    line_v = ctrl_line(g)(ca.DM(line if line is not None else (1e3, 1.0, 0.0)))
    s_op = ca.DM(initial_state(g))
    nc = s_op.numel() - 1
    sc, m = ca.SX.sym("sc", nc), ca.SX.sym("m", 2)
    sc_next, u = update(ca.vertcat(sc, 0) + s_op, m + ca.DM([0.0, g.F_ref]), line_v)
    sc_next = sc_next[:nc] - s_op[:nc]
    jac = ca.Function("ctrl_lin", [sc, m], [ca.jacobian(sc_next, sc), ca.jacobian(sc_next, m),
                                            ca.jacobian(u, sc), ca.jacobian(u, m)])
    return tuple(np.asarray(M) for M in jac(ca.DM.zeros(nc), ca.DM.zeros(2)))


def loop_with_disturbance(design: ControllerDesign, plant: mdl.Model | None = None,
                          k: float | None = None, m_w: float = 0.0, lag_s: float | None = None,
                          delay_s: float | None = None, line=None, controller=None,
                          c_w: float | None = None):
    """(A, b, c, e, h, c_d) of the loop broken at the command with the contact-force
    disturbance f_d (what the line adds to the spring's force k dy2: the stiffness varying
    over the span, the wire's waves): s[k+1] = A s + b u_plant + e f_d, u_ctrl = c s + c_d f_d,
    F - F_ref = h s + f_d, for a plant (default: the design's PRM, or chain, with F_c = 0 and
    the design's k0, c_w and actuator; a PRM or a chain either way). ``controller``:
    :func:`controller_matrices` if already computed for this design and ``line``."""
    g = design
    Ts = g.Ts
    plant = (plant or mdl.without_friction(g.model))
    k = g.k0 if k is None else k
    c_w = g.c_w if c_w is None else c_w
    lag_s = g.actuator.lag_s if lag_s is None else lag_s
    delay_s = g.actuator.delay_s if delay_s is None else delay_s
    Dp = delay_samples(delay_s, Ts)
    alpha_p, c_p = actuator_coefficients(lag_s, Ts)
    Phi_p, gam_p, c_F, lay = _plant(plant, k, m_w, Ts, c_w)
    i_sub_col = 2 if mdl.is_chain(plant) else 0
    g_u = (gam_p[:, 0] if g.actuator.location == "frame"
           else -(gam_p[:, i_sub_col] + gam_p[:, 1]))
    Ac, Bc, Cc, Dc = controller if controller is not None else controller_matrices(g, line)
    nc = Ac.shape[0]
    npb = max(Dp, 1)
    nx = lay.n_x
    n = nx + 1 + npb + nc
    i_a, i_b, i_c = nx, nx + 1, nx + 1 + npb
    A = np.zeros((n, n))
    b, e, h = np.zeros(n), np.zeros(n), np.zeros(n)
    # the plant: the command reaching the lag (buffer's Dp-th, or u itself), the lag, the PRM
    b_row, b_u = np.zeros(n), 0.0
    if Dp:
        b_row[i_b + Dp - 1] = 1.0
    else:
        b_u = 1.0
    A[:nx, :nx] = Phi_p
    A[:nx, i_a] += c_p * g_u
    A[:nx] += np.outer(g_u, (1 - c_p) * b_row)
    b[:nx] += g_u * (1 - c_p) * b_u
    e[:nx] = gam_p[:, 1]
    A[i_a, i_a] = alpha_p
    A[i_a] += (1 - alpha_p) * b_row
    b[i_a] += (1 - alpha_p) * b_u
    b[i_b] = 1.0
    for j in range(1, npb):
        A[i_b + j, i_b + j - 1] = 1.0
    # measurements [y1, F - F_ref] = M s + [0, 1] f_d
    M = np.zeros((2, n))
    M[0, lay.i_frame] = 1.0
    M[1, :nx] = c_F
    h[:nx] = c_F
    A[i_c:, i_c:] = Ac
    A[i_c:] += Bc @ M
    e[i_c:] = Bc[:, 1]
    c = Dc @ M
    c = c.ravel()
    c[i_c:] += Cc.ravel()
    return A, b, c, e, h, float(Dc[0, 1])


def loop(design: ControllerDesign, **plant):
    """(A, b, c) of the loop broken at the command: s[k+1] = A s + b u_plant, u_ctrl = c s
    (:func:`loop_with_disturbance`'s plant). The closed loop is A + b c."""
    A, b, c, _, _, _ = loop_with_disturbance(design, **plant)
    return A, b, c


def sensitivity(design: ControllerDesign, freqs_hz, **plant) -> np.ndarray:
    """|S| at ``freqs_hz``: the contact force's response to the contact-force disturbance
    with the controller on, over the same without it (the passive pantograph, u = 0), for
    :func:`loop_with_disturbance`'s plant. |S| <= 1: the controller does not amplify the line's
    excitation at that frequency. A loop that is not stable gives inf everywhere."""
    A, b, c, e, h, c_d = loop_with_disturbance(design, **plant)
    Acl = A + np.outer(b, c)
    if np.max(np.abs(np.linalg.eigvals(Acl))) >= 1.0:
        return np.full(np.atleast_1d(freqs_hz).shape, np.inf)
    e_cl = e + b * c_d
    zz = np.exp(2j * np.pi * np.atleast_1d(np.asarray(freqs_hz, dtype=float)) * design.Ts)
    n = A.shape[0]
    I = np.eye(n)
    t_on = 1.0 + np.linalg.solve(zz[:, None, None] * I - Acl, np.broadcast_to(
        e_cl, (zz.size, n))[..., None])[..., 0] @ h
    # passive: with u = 0 only the plant's own states respond
    nx = mdl.layout(plant.get("plant") or design.model).n_x
    Ix = np.eye(nx)
    t_off = 1.0 + np.linalg.solve(zz[:, None, None] * Ix - A[:nx, :nx], np.broadcast_to(
        e[:nx], (zz.size, nx))[..., None])[..., 0] @ h[:nx]
    return np.abs(t_on / t_off)


def spectral_radius(design: ControllerDesign, **plant) -> float:
    """Largest eigenvalue modulus of the closed loop (< 1: stable) for :func:`loop`'s plant."""
    A, b, c = loop(design, **plant)
    return float(np.max(np.abs(np.linalg.eigvals(A + np.outer(b, c)))))


def loop_gain(design: ControllerDesign, freqs_hz, **plant) -> np.ndarray:
    """Loop transfer L(e^{jwTs}) = -c (zI - A)^-1 b at ``freqs_hz`` (negative feedback
    convention: the loop is stable with margins when 1 + L stays away from 0)."""
    A, b, c = loop(design, **plant)
    n = A.shape[0]
    out = []
    for f in np.atleast_1d(freqs_hz):
        zz = np.exp(2j * np.pi * f * design.Ts)
        out.append(-c @ np.linalg.solve(zz * np.eye(n) - A, b))
    return np.array(out)


def margins(design: ControllerDesign, f_lo: float = 0.01, f_hi: float = 200.0, n: int = 4000,
            **plant) -> dict:
    """Crossover frequency [Hz], phase margin [deg] and smallest |1 + L| (the vector margin)
    of :func:`loop_gain` on a log grid."""
    f = np.geomspace(f_lo, f_hi, n)
    Lf = loop_gain(design, f, **plant)
    mag = np.abs(Lf)
    cross = np.flatnonzero((mag[:-1] >= 1) & (mag[1:] < 1))
    fc = float(f[cross[-1]]) if cross.size else float("nan")
    pm = float(180 + np.degrees(np.angle(Lf[cross[-1]]))) if cross.size else float("nan")
    return {"crossover_Hz": fc, "phase_margin_deg": (pm + 180) % 360 - 180,
            "vector_margin": float(np.min(np.abs(1 + Lf)))}
