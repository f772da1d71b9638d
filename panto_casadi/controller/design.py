"""The contact-force law: LQR with integral action, designed on ``prm_linear``.

Design model, sampled at Ts (the controller period), deviations from the static state:

- the PRM's friction-free x' = A x + B u (``prm_linear``) with the line as a spring of the mean
  contact stiffness k0 on the panhead: the contact force is F - F_ref = k0 dy2 + f_d, where the
  **contact-force disturbance** f_d is everything the mean-stiffness spring does not explain
  (the stiffness varying over the span, the wire's waves); the controller knows it every
  sample from the measured force and the estimated panhead, f_d = F - F_ref - k0 dy2^;
- the actuator force a on the frame mass: the command u, delayed by D = round(delay / Ts)
  samples (a buffer of the last D commands), through the first-order lag, exact for commands
  held over a sample: a[k+1] = alpha a[k] + (1 - alpha) b[k], with b the delayed command; the
  PRM sees the lag's mean over the sample, a_mean = c_a a + (1 - c_a) b;
- the unmodelled frame force d of the estimator and f_d as decaying disturbances (time
  constants ``frame_force_time_s``, ``disturbance_time_s``: uncontrollable, stable modes,
  so the Riccati equation has its stabilizing solution; the gain on them is the feedforward
  that the cost asks for while they persist);
- the integral z[k+1] = z[k] + Ts (F - F_ref)[k] (integral action: no mean force error) and
  the low-passed force error f_lp[k+1] = beta f_lp[k] + (1 - beta) (F - F_ref)[k] (first
  order at ``force_filter_hz``: the band the delayed, lagged actuator can reach).

The PRM block with the spring is discretized like the PRM itself (2-stage Gauss-Legendre,
inputs held over the sample, :func:`~panto_casadi.simulation.prm_step.gauss_legendre`).
State xi = [dx (4), d, a, buffer (max(D, 1)), z, f_d, f_lp]; u = -K xi minimizes the sum of

    q_f f_lp^2 + q_z z^2 + q_p (m_b / K_d) (y2' - y1')^2 + r u^2 + r_d (u[k] - u[k-1])^2.

Why these terms. Weighting the raw force error makes the law fight the panhead mode (7.9 Hz on
the DSA150) through a 20 ms lag and a 5 ms delay: crossover near 9 Hz, and unstable on a line
that is not a spring. Weighting only the low-passed error, the law leaves the panhead mode alone
(nominally), but that mode has a damping ratio of ~0.002 of its own, so a PRM whose m_b or K_d
is 20 % off destabilizes it through the estimator (spectral radius up to 1.004). The weight on
the panhead's relative velocity (scaled by its impedance sqrt(m_b / K_d), so that one number
fits pantographs of different panheads) has the law damp that mode instead: stable at every
+-20 % corner of the PRM, and the force variation at the mode falls too. The rate weight
(default 0) could keep the unclipped law inside the rate limit, at the price of most of that
damping (see :class:`~.options.DesignOptions`).

Force and rate limits are applied to u after the law (the command never leaves them); how often
they bind in the closed loop is measured and reported: when they do not, a constrained MPC with
this cost computes the same commands (its QP's constraints are inactive, and with the Riccati
solution as terminal cost its unconstrained solution is this LQR).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_are

from ..models.chain import Chain
from ..models.prm import PRMParams
from . import model as mdl
from .observer import kalman_gain
from .options import ActuatorOptions, DesignOptions, SensorOptions

#: Contact stiffness of the design model when neither the options nor a catenary give one [N/m].
DEFAULT_CONTACT_STIFFNESS = 3000.0


@dataclass(frozen=True)
class ControllerDesign:
    """Everything the controller's C and its Python twin compute with (SI units)."""

    prm: PRMParams | None
    """The two-mass PRM the controller is designed on (None for a chain of three masses,
    :attr:`chain`)."""
    F_ref: float
    """Reference contact force = the static contact force [N]."""
    F_ext0: float
    """Static raising force on the frame (eq. 15 on m_a; a chain's uplift on its lowest
    mass) [N]."""
    y2_static: float
    """Static panhead position (eq. 15; a chain's q[0] at rest) [m]."""
    Ts: float
    """Sample period [s]."""
    delay_steps: int
    """Transport delay in samples, D."""
    alpha: float
    """Lag decay over a sample, exp(-Ts / lag) (0 without lag)."""
    c_a: float
    """a_mean = c_a a + (1 - c_a) b over a sample."""
    beta: float
    """Low-pass of the weighted force error: f_lp[k+1] = beta f_lp + (1 - beta) (F - F_ref)."""
    k0: float
    """Mean contact stiffness of the design model [N/m]."""
    L: np.ndarray
    """Kalman gain on the y1 innovation, (n_x + 1,) for [x; d]."""
    K: np.ndarray
    """LQR gain, (n_x + 5 + max(D, 1),) for xi = [dx, d, a, buffer, z, f_d, f_lp] (module
    docstring)."""
    u_max: float
    """Force limit [N]."""
    du_max: float
    """Rate limit per sample [N]."""
    actuator: ActuatorOptions
    sensor: SensorOptions
    options: DesignOptions
    G_freqs_hz: np.ndarray = None
    """Frequency grid of :attr:`G` [Hz] (uniform, from 0)."""
    G: np.ndarray = None
    """The harmonic law's gain G(f) = -T / P (complex) on the grid: P the contact force's
    response on the design model (PRM on the spring k0, actuator delay and lag, the LQR loop
    closed) to a command added to the LQR's, T its response to the contact-force disturbance
    f_d. The law adds u_j = Re(G(f_j) psi_j), psi_j f_d's phasor at harmonic j."""
    P_inv: np.ndarray = None
    """1 / P on the grid (the force-error form of the harmonic law)."""
    S_lqr: np.ndarray | None = None
    """|S| of the LQR law alone on its design model on the grid (the LQR's notches,
    ``lqr_span_mode`` "notch": a slot is on where this exceeds ``notch_above`` below
    :attr:`notch_f_max_hz`); None for the other laws."""
    notch_f_max_hz: float = 0.0
    """Upper end of the lowest band where the LQR alone has |S| > ``notch_above`` [Hz] (the
    band around the passive pantograph's low-frequency zero, where the frame follows the
    wire): the notches act in that band only. Above it lies the band beside the panhead mode,
    where the loop needs its gain to damp that mode: a notch there can make a corner of the
    model +-20 % unstable."""
    c_w: float = 0.0
    """Dashpot of the design model's line [N s/m] (``DesignOptions.wire_damping_Ns_per_m``):
    F - F_ref = k0 dy2 + c_w dy2' + f_d."""
    chain: Chain | None = None
    """The N-mass chain the controller is designed on when it is not the PRM (a three-mass
    fit, :mod:`.model`: the frame is the lowest mass, y1 its displacement); None: :attr:`prm`."""

    @property
    def model(self) -> mdl.Model:
        """The design's lumped pantograph: :attr:`chain` or :attr:`prm`."""
        return self.chain if self.chain is not None else self.prm

    @property
    def layout(self) -> mdl.Layout:
        return mdl.layout(self.model)

    @property
    def n_x(self) -> int:
        """Length of the model's state (4 for the PRM, 6 for a three-mass chain)."""
        return self.layout.n_x

    @property
    def x_static(self) -> np.ndarray:
        """The model's state at rest under F_ref."""
        return mdl.static(self.model, self.F_ref)[0]

    @property
    def n_harmonics(self) -> int:
        """Phasor slots: the harmonic law's cancellers, or the LQR law's span-harmonic slots
        (``DesignOptions.lqr_span_harmonics``: notches or cancellers)."""
        o = self.options
        return o.n_harmonics if o.law == "harmonic" else o.lqr_span_harmonics

    @property
    def n_dropper_harmonics(self) -> int:
        """Of the slots, those around the dropper passing (the harmonic law's only)."""
        return self.options.n_dropper_harmonics if self.options.law == "harmonic" else 0

    @property
    def learns_force(self) -> bool:
        """The slots are cancellers learning from the force error (an LMS through 1/P: the
        LQR law's in ``lqr_span_mode`` "cancel", the harmonic law's with ``harmonic_error``
        "force") rather than from the contact-force disturbance, or notches."""
        o = self.options
        return ((o.law == "lqr" and o.lqr_span_mode == "cancel")
                or (o.law == "harmonic" and o.harmonic_error == "force"))

    @property
    def notches(self) -> bool:
        """The LQR law's slots are notches of its own command (``lqr_span_mode`` "notch")."""
        return self.options.law == "lqr" and self.options.lqr_span_mode == "notch"

    @property
    def n_buffer(self) -> int:
        """Commands the controller remembers: max(D, 1)."""
        return max(self.delay_steps, 1)

    @property
    def n_xi(self) -> int:
        return self.n_x + 5 + self.n_buffer

    def Phi_Gamma(self) -> tuple[np.ndarray, np.ndarray]:
        """The estimator's (Phi, Gamma): ``prm_transition(p, Ts)`` (``chain_transition``)."""
        return mdl.transition(self.model, self.Ts)


def actuator_coefficients(lag_s: float, Ts: float) -> tuple[float, float]:
    """(alpha, c_a) of the lag over one sample with a held input b: a[k+1] = alpha a[k] +
    (1 - alpha) b, and its mean over the sample a_mean = c_a a[k] + (1 - c_a) b."""
    if lag_s <= 0:
        return 0.0, 0.0
    alpha = math.exp(-Ts / lag_s)
    return alpha, lag_s / Ts * (1.0 - alpha)


def delay_samples(delay_s: float, Ts: float) -> int:
    return int(round(delay_s / Ts))


def coupled_prm(prm: mdl.Model, k0: float, Ts: float,
                c_w: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(Phi_k, Gamma_k): the friction-free model (PRM 4x4, or an N-mass chain 2N x 2N) with a
    spring k0 [N/m] (and a dashpot c_w [N s/m]) from the panhead to the (still) wire, in
    deviations, inputs [force on the frame, contact-force disturbance f_d, force up on the
    mass below the panhead] held over Ts."""
    A, B = mdl.continuous(prm)
    lay = mdl.layout(prm)
    e2 = np.zeros((1, A.shape[0]))
    e2[0, lay.i_head] = 1.0
    Ak = A + k0 * B[:, 1:2] @ e2  # F_y - F_ref = k0 dy2 + f_d pushes the panhead down
    if c_w:
        e2v = np.zeros((1, A.shape[0]))
        e2v[0, lay.n_q + lay.i_head] = 1.0
        Ak = Ak + c_w * B[:, 1:2] @ e2v
    return mdl.discretize(prm, Ak, B, Ts)


def design_model(prm: mdl.Model, k0: float, Ts: float, D: int, alpha: float, c_a: float,
                 rho_d: float, rho_f: float, beta: float, location: str = "frame",
                 c_w: float = 0.0):
    """(A, B, C) of the LQR design model: xi[k+1] = A xi + B u; C's rows give F - F_ref, z,
    f_lp and u[k-1]. State order [dx (n_x: 4 for the PRM), d, a, buffer (max(D, 1)), z, f_d,
    f_lp]: the buffer holds the last commands, newest first (with D = 0 only u[k-1], for the
    rate weight)."""
    lay = mdl.layout(prm)
    nx = lay.n_x
    nb = max(D, 1)
    n = nx + 5 + nb
    i_d, i_a, i_b = nx, nx + 1, nx + 2
    i_z, i_f, i_l = nx + 2 + nb, nx + 3 + nb, nx + 4 + nb
    Phi, Gam = coupled_prm(prm, k0, Ts, c_w)
    # the actuator's force: up on the frame, or up on the panhead and down on the mass below
    # it (for the PRM that mass is the frame: Gamma's columns 2 and 0 are the same)
    g_u = Gam[:, 0] if location == "frame" else -(Gam[:, 0 if not mdl.is_chain(prm) else 2]
                                                  + Gam[:, 1])
    A = np.zeros((n, n))
    B = np.zeros((n, 1))
    # b, the command that reaches the lag over this sample: the buffer's D-th, or u itself
    b_row, b_u = np.zeros(n), 0.0
    if D:
        b_row[i_b + D - 1] = 1.0
    else:
        b_u = 1.0
    # the model with the spring; force on the frame = d, the actuator's a_mean through g_u
    A[:nx, :nx] = Phi
    A[:nx, i_d] += Gam[:, 0]
    A[:nx, i_a] += c_a * g_u
    A[:nx] += np.outer(g_u, (1 - c_a) * b_row)
    B[:nx, 0] += g_u * (1 - c_a) * b_u
    A[:nx, i_f] += Gam[:, 1]
    A[i_d, i_d] = rho_d
    A[i_a, i_a] = alpha
    A[i_a] += (1 - alpha) * b_row
    B[i_a, 0] += (1 - alpha) * b_u
    B[i_b, 0] = 1.0
    for j in range(1, nb):
        A[i_b + j, i_b + j - 1] = 1.0
    C = np.zeros((4, n))
    C[0, lay.i_head] = k0
    C[0, lay.n_q + lay.i_head] += c_w
    C[0, i_f] = 1.0
    C[1, i_z] = 1.0
    C[2, i_l] = 1.0
    C[3, i_b] = 1.0
    A[i_z] += Ts * C[0]
    A[i_z, i_z] += 1.0
    A[i_f, i_f] = rho_f
    A[i_l] += (1 - beta) * C[0]
    A[i_l, i_l] += beta
    return A, B, C


def harmonic_gain(A, B, C, K, freqs_hz, Ts) -> np.ndarray:
    """G(f) = -T / P at ``freqs_hz`` on the LQR design model (A, B, C) with u = -K xi + u_h:
    P from u_h to the force error C[0] xi, T from the contact-force disturbance f_d (as the
    input w of f_d[k+1] = w[k]: T(z) = z C (zI - A_w)^-1 e_f), by direct solves (separation: an
    added command known to the estimator reaches the force as through the state feedback)."""
    n = A.shape[0]
    A_cl = A - B @ K[None, :]
    i_f = n - 2
    A_w = A_cl.copy()
    A_w[i_f] = 0.0
    e_f = np.zeros(n)
    e_f[i_f] = 1.0
    z = np.exp(2j * np.pi * np.asarray(freqs_hz) * Ts)
    I = np.eye(n)
    P = np.linalg.solve(z[:, None, None] * I - A_cl,
                        np.broadcast_to(B[:, 0], (z.size, n))[..., None])[..., 0] @ C[0]
    T = z * (np.linalg.solve(z[:, None, None] * I - A_w,
                             np.broadcast_to(e_f, (z.size, n))[..., None])[..., 0] @ C[0])
    return -T / P, 1.0 / P


def lqr(A, B, Q, R, S=None) -> np.ndarray:
    """K of u = -K x minimizing sum x'Qx + u'Ru + 2 x'S u."""
    S = np.zeros((A.shape[0], B.shape[1])) if S is None else S
    P = solve_discrete_are(A, B, Q, R, s=S)
    return np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A + S.T).ravel()


def design(prm: PRMParams | Chain, F_ref: float, actuator: ActuatorOptions | None = None,
           sensor: SensorOptions | None = None, options: DesignOptions | None = None,
           contact_stiffness: float | None = None,
           wire_damping: float | None = None) -> ControllerDesign:
    """The controller of ``prm`` (the PRM, or an identified chain of two or three masses,
    :mod:`.model`) for the static contact force ``F_ref`` [N]. The design model's contact
    stiffness is ``options.contact_stiffness_N_per_m``, else ``contact_stiffness`` (e.g. from
    the catenary), else DEFAULT_CONTACT_STIFFNESS; its dashpot is
    ``options.wire_damping_Ns_per_m``, else ``wire_damping`` (the catenary's contact-wire
    impedance 2 sqrt(T rho)), else 0 (the line as a spring alone)."""
    actuator, sensor = actuator or ActuatorOptions(), sensor or SensorOptions()
    options = options or DesignOptions()
    for o in (actuator, sensor, options):
        o.validate()
    Ts = sensor.period_s
    k0 = (options.contact_stiffness_N_per_m or contact_stiffness or DEFAULT_CONTACT_STIFFNESS)
    D = delay_samples(actuator.delay_s, Ts)
    alpha, c_a = actuator_coefficients(actuator.lag_s, Ts)
    rho_d = math.exp(-Ts / options.frame_force_time_s)
    rho_f = math.exp(-Ts / options.disturbance_time_s)
    beta = math.exp(-2 * math.pi * options.force_filter_hz * Ts)
    c_w = (options.wire_damping_Ns_per_m if options.wire_damping_Ns_per_m is not None
           else wire_damping or 0.0)
    A, B, C = design_model(prm, k0, Ts, D, alpha, c_a, rho_d, rho_f, beta, actuator.location,
                           c_w)
    o = options
    if o.law == "harmonic":
        # the harmonic law's LQR only damps (the panhead mode through its relative velocity,
        # the frame-line mode through the command's cost): the force is the harmonics' job
        o = dataclasses.replace(o, weight_force=o.harmonic_inner_force_weight,
                                weight_integral=1e-6, weight_panhead=o.harmonic_inner_panhead,
                                weight_input=o.harmonic_inner_input_weight)
    # (u - u_prev)^2 = u^2 - 2 u_prev u + u_prev^2: the rate weight's share of Q, R and S
    Q = C.T @ np.diag([0.0, o.weight_integral, o.weight_force, o.weight_rate]) @ C
    lay = mdl.layout(prm)
    rel = np.zeros(A.shape[0])
    rel[lay.n_q + lay.i_sub], rel[lay.n_q + lay.i_head] = -1.0, 1.0
    # the panhead's impedance squared, m_b / K_d (a chain's m1 k1)
    w_rel = (o.weight_panhead * prm.m[0] * prm.k[0] if mdl.is_chain(prm)
             else o.weight_panhead * prm.m_b / prm.K_d)
    Q += w_rel * np.outer(rel, rel)
    Q += 1e-12 * np.eye(A.shape[0])  # keeps the Riccati solve well posed, no effect otherwise
    R = np.array([[o.weight_input + o.weight_rate]])
    S = -o.weight_rate * C[3:4].T
    K = lqr(A, B, Q, R, S)
    L = kalman_gain(prm, Ts, sensor.noise_y1_m, sensor.noise_force_N,
                    options.frame_force_noise_N)
    x_s, F_ext0 = mdl.static(prm, F_ref)
    # the harmonic law's gain on a 0.01 Hz grid (interpolated linearly by ctrl_line)
    G_f = np.arange(0.01, options.harmonic_f_max_hz + 0.5, 0.01)
    G, P_inv = harmonic_gain(A, B, C, K, G_f, Ts)
    chain = prm if mdl.is_chain(prm) else None
    g = ControllerDesign(
        prm=None if chain else prm, chain=chain, F_ref=float(F_ref), F_ext0=F_ext0,
        y2_static=float(x_s[lay.i_head]), Ts=Ts, delay_steps=D,
        alpha=alpha, c_a=c_a, beta=beta, k0=float(k0), c_w=float(c_w), L=L, K=K,
        u_max=actuator.force_limit_N,
        du_max=actuator.rate_limit_N_per_s * Ts, actuator=actuator, sensor=sensor,
        options=options, G_freqs_hz=G_f, G=G, P_inv=P_inv)
    if g.notches and g.n_harmonics:
        # where the LQR alone would amplify the line's harmonics on its own design model: the
        # loop of the law's own Function (estimator, delay, lag) without its slots
        from .stability import sensitivity  # stability builds on this module
        plain = dataclasses.replace(g, options=dataclasses.replace(options,
                                                                   lqr_span_harmonics=0))
        S = sensitivity(plain, G_f)
        above = S > options.notch_above
        f_hi = 0.0
        # an LQR unstable on its own design model (|S| not finite) gets no notch: the
        # stability check reports that design as it is
        if above.any() and np.all(np.isfinite(S)):
            i0 = int(np.argmax(above))
            rest = np.flatnonzero(~above[i0:])
            f_hi = float(G_f[i0 + rest[0]] if rest.size else G_f[-1])
        g = dataclasses.replace(g, S_lqr=S, notch_f_max_hz=f_hi)
    return g
