"""The controller's sample step as one CasADi Function, ``ctrl_update(state, meas, line) -> (
state_next, u)``, and its speed schedule ``ctrl_line(line_in) -> line``: the only
implementation of the law. The generated C (:mod:`.c_code`) is these Functions through
CasADi's code generator; :class:`PyController` evaluates them; the closed-loop analysis
(:mod:`.stability`) differentiates them.

One sample (LQR law, ``DesignOptions.law = "lqr"``), with the measurements y1 [m] (frame at
M5, from its static position) and F [N] (contact force), the estimator's prior [x-, d-] and
the controller's memory (modelled actuator force a, the last D commands, the integral z, the
last command)::

    e    = y1 - x-[0]                              innovation
    x, d = x- + L[:4] e, d- + L[4] e               correction (Kalman, :mod:`.observer`)
    f    = F - F_ref,  f_d = f - k0 (x[1] - y2s)   force error, contact-force disturbance
    v    = -K [x - x_s, d, a, buffer, z, f_d, f_lp]    the LQR law (:mod:`.design`)
    u    = fmin(fmax(fmin(fmax(v, u_prev - du_max), u_prev + du_max), -u_max), u_max)
    z   += if_else(|v| > u_max and the step pushes v further out, 0, Ts f)
    f_lp = beta f_lp + (1 - beta) f                 the weighted, low-passed force error
    b    = buffer[D-1] (or u when D = 0)           the command reaching the lag now
    a_m  = c_a a + (1 - c_a) b,  a = alpha a + (1 - alpha) b
    x-   = prm_advance(x, [F_ext0 + a_m + d, F], Phi, Gamma, F_c, Ts),  d- = d
    buffer <- [u, buffer[:-1]]

with v multiplied by the speed gate of :func:`ctrl_line` (1 from the span-passing frequency
``on_span_hz`` on, else 0: u = 0, the passive pantograph, the integral held). The integral's
anti-windup holds it only while the law is beyond the force limit and the step would push it
further; it integrates through the rate limit and through contact loss (F = 0 is the contact
force then), so the mean of the measured force is F_ref (the harmonic law's phasors stop
learning while F <= ``contact_force_min_N``).

The harmonic law (``law = "harmonic"``, an option; the LQR is the default) replaces the LQR
term by an internal model of the span-periodic disturbance: one canceller per harmonic slot j
at f_j = n_j v / L (:func:`ctrl_line`, from the train speed v, the span length L and the
dropper spacing), a phasor psi_j with u = sum_j Re psi_j and, while in contact and off the
force limit,

    psi_j <- exp(2 pi i f_j Ts) (psi_j + g_j (F - F_ref)),   g_j = -2 mu / P(exp(2 pi i f_j Ts))

the stationary form of an LMS that drives the force's component at f_j to zero (P the design
model's force response to the command, mu = Ts / adapt_time). As a linear system it is a
resonator at each f_j: the sensitivity is zero there and the controller stays out of the way
between the harmonics, where a periodic line does not excite.

The LQR law has such slots too (``lqr_span_harmonics``, the lowest span harmonics, one by
default), beside its LQR term and integral. By default (``lqr_span_mode`` "notch") each is an
adaptive notch of the LQR's own command v, on only where the LQR alone has |S| > notch_above
at f_j on its design model (:attr:`~.design.ControllerDesign.S_lqr`, a table in ctrl_line)::

    e = v - sum_j Re psi_j,   psi_j <- exp(2 pi i f_j Ts) (psi_j + 2 mu e),   u from e

so the command keeps nothing at f_j and the contact force its passive content there, on any
plant. "cancel" makes them LMS cancellers learning from the force error, as above.

Phi, Gamma = prm_transition(p, Ts) and every gain are constants of the Function (numbers of the
design). State vector (the order of the C ``ctrl_state``'s fields)::

    state = [x- (4; 2 N for an N-mass chain), d-, a, buffer (max(D, 1)), z, f_lp, psi (2 K),
             u_prev, F_ref]

For a chain design (:mod:`.model`) x is the chain's [q; q'] from the panhead down, y1 its
lowest mass, and the prediction the chain's own ``chain_advance``.

A measurement that is not finite leaves the state untouched and repeats the last command
(status 1): that check is the wrapper's (the C ``ctrl_step``, :meth:`PyController.step`), not
the Function's.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..simulation.prm_step import prm_advance
from . import model as mdl
from .design import ControllerDesign

#: Named slices of the state vector, for a buffer of nb commands.
FIELDS = ("x", "d", "a", "buffer", "z", "f_lp", "psi", "u", "F_ref")

#: The line input of :func:`ctrl_line`: train speed [m/s], span length [m], dropper spacing [m]
#: (0: unknown).
LINE_INPUTS = ("speed_m_s", "span_m", "dropper_m")


def state_slices(n_buffer: int, n_harmonics: int = 0, n_x: int = 4) -> dict[str, slice]:
    """{field: slice of the state vector} (module docstring); psi holds the cancellers'
    phasors, [Re, Im] per harmonic slot; x has n_x entries (4 for the PRM, 2 N for an N-mass
    chain)."""
    sizes = {"x": n_x, "d": 1, "a": 1, "buffer": n_buffer, "z": 1, "f_lp": 1,
             "psi": 2 * n_harmonics, "u": 1, "F_ref": 1}
    out, i = {}, 0
    for name in FIELDS:
        out[name] = slice(i, i + sizes[name])
        i += sizes[name]
    return out


def state_size(n_buffer: int, n_harmonics: int = 0, n_x: int = 4) -> int:
    return state_slices(n_buffer, n_harmonics, n_x)["F_ref"].stop


def line_size(n_harmonics: int) -> int:
    """Length of the line vector of :func:`ctrl_line`: [gate, then cos, sin, G_re, G_im per
    slot] (1 for the LQR law)."""
    return 1 + 4 * n_harmonics


def initial_state(design: ControllerDesign) -> np.ndarray:
    """At rest under the static contact force: x- = [0, y2s, 0, 0] (a chain's rest state),
    memory zero, F_ref."""
    g = design
    s = np.zeros(state_size(g.n_buffer, g.n_harmonics, g.n_x))
    sl = state_slices(g.n_buffer, g.n_harmonics, g.n_x)
    s[sl["x"]] = [0.0, g.y2_static, 0.0, 0.0] if g.chain is None else g.x_static
    s[sl["F_ref"]] = g.F_ref
    return s


def harmonic_numbers(design: ControllerDesign, span, dropper):
    """The harmonic number n_j of each slot j (symbolic in span and dropper): 1, 2, ... for
    the low slots; with a dropper spacing d > 0 the last ``n_dropper_harmonics`` slots are
    the harmonics around the dropper passing, round(L / d), that the low ones do not cover."""
    K, K_d = design.n_harmonics, design.n_dropper_harmonics
    K_low = K - K_d
    centre = ca.floor(span / ca.fmax(dropper, 1e-9) + 0.5)
    start = ca.fmax(K_low + 1, centre - K_d // 2)
    return [j + 1.0 if j < K_low else ca.if_else(dropper > 0, start + (j - K_low), j + 1.0)
            for j in range(K)]


def ctrl_line(design: ControllerDesign) -> ca.Function:
    """``ctrl_line(line_in) -> line``: the speed schedule for line_in = [v [m/s], L [m], d [m]
    (0: unknown)]: line[0] is the speed gate (1 from v / L >= ``on_span_hz`` on, else 0); for
    the harmonic law four numbers per slot follow. Per slot j with harmonic number n_j and
    frequency f_j = n_j v / L: the rotation over a sample (cos, sin of 2 pi f_j Ts) and the
    gain G(f_j) on the disturbance's phasor (:attr:`~.design.ControllerDesign.G`,
    interpolated linearly), zero outside [harmonic_f_min_hz, harmonic_f_max_hz], where
    |G| > harmonic_gain_max (the
    actuator barely reaches the contact force) and for v <= 0. Called when the speed changes,
    not every sample."""
    g, o = design, design.options
    K = g.n_harmonics
    if K == 0:
        x = ca.SX.sym("line_in", 3)
        f1 = ca.fmax(x[0], 0) / ca.fmax(x[1], 1e-9)
        gate = ca.if_else(f1 >= o.on_span_hz, 1, 0)
        return ca.Function("ctrl_line", [x], [gate], ["line_in"], ["line"])
    line_in = ca.MX.sym("line_in", 3)
    v, span, dropper = line_in[0], line_in[1], line_in[2]
    f_top = float(g.G_freqs_hz[-1])
    if g.notches:  # the notches carry no gain (1): they filter the LQR's own command
        amplifies = ca.interpolant("ctrl_s_lqr", "linear", [g.G_freqs_hz], g.S_lqr)
    else:
        gain = -g.P_inv if g.learns_force else g.G
        table = ca.interpolant("ctrl_gain", "linear", [g.G_freqs_hz],
                               np.column_stack([gain.real, gain.imag]).ravel())
    f1 = ca.fmax(v, 0) / ca.fmax(span, 1e-9)
    # the gate: the whole law acts only from the span-passing frequency the schedule found
    # robust (:mod:`.schedule`); below it the pantograph is passive (u = 0)
    out = [ca.if_else(f1 >= o.on_span_hz, 1, 0)]
    for n_j in harmonic_numbers(g, span, dropper):
        f = n_j * f1
        th = 2 * math.pi * f * g.Ts
        if g.notches:
            Gr, Gi = 1.0, 0.0
        else:
            G = table(ca.fmin(f, f_top))
            Gr, Gi = G[0], G[1]
        on = ca.logic_and(ca.logic_and(f >= o.harmonic_f_min_hz, f <= o.harmonic_f_max_hz),
                          f1 > 0)
        if g.notches:  # a notch only where the LQR would amplify, in the lowest such band
            on = ca.logic_and(ca.logic_and(on, f <= g.notch_f_max_hz),
                              amplifies(ca.fmin(f, f_top)) > o.notch_above)
        else:  # a canceller only where the actuator reaches the contact force
            on = ca.logic_and(on, Gr * Gr + Gi * Gi <= o.harmonic_gain_max ** 2)
        # a slot that is off holds no phasor at all (no undamped mode in the loop)
        out += [ca.if_else(on, ca.cos(th), 0), ca.if_else(on, ca.sin(th), 0),
                ca.if_else(on, Gr, 0), ca.if_else(on, Gi, 0)]
    return ca.Function("ctrl_line", [line_in], [ca.vertcat(*out)], ["line_in"], ["line"])


def ctrl_update(design: ControllerDesign, friction: bool = True) -> ca.Function:
    """``ctrl_update(state, meas, line) -> (state_next, u)`` of ``design`` (module
    docstring; ``line`` from :func:`ctrl_line`); with ``friction=False`` the prediction
    without the PRM's dry friction (the linear law of the closed-loop analysis)."""
    g = design
    nb, D, K_h = g.n_buffer, g.delay_steps, g.n_harmonics
    lay, nx = g.layout, g.n_x
    sl = state_slices(nb, K_h, nx)
    state = ca.SX.sym("state", state_size(nb, K_h, nx))
    meas = ca.SX.sym("meas", 2)
    line = ca.SX.sym("line", line_size(K_h))
    xp, dp, a = state[sl["x"]], state[sl["d"]], state[sl["a"]]
    buf, z, f_lp = state[sl["buffer"]], state[sl["z"]], state[sl["f_lp"]]
    psi = state[sl["psi"]]
    u_prev, F_ref = state[sl["u"]], state[sl["F_ref"]]
    y1, F = meas[0], meas[1]
    L, K = [float(v) for v in g.L], [float(v) for v in g.K]
    contact = F > g.options.contact_force_min_N
    # correction
    e = y1 - xp[lay.i_frame]
    x = [xp[i] + L[i] * e for i in range(nx)]
    d = dp + L[nx] * e
    f = F - F_ref
    f_d = f - g.k0 * (x[lay.i_head] - g.y2_static)
    if g.c_w:
        f_d = f_d - g.c_w * x[lay.n_q + lay.i_head]  # the line's dashpot (design.c_w)
    # the LQR law (with the harmonic law: its damping part only)
    if g.chain is None:
        dx = [x[0], x[1] - g.y2_static, x[2], x[3]]
    else:
        dx = [x[i] - float(x_i) for i, x_i in enumerate(g.x_static)]
    xi = [*dx, d, a, *ca.vertsplit(buf), z, f_d, f_lp]
    v = 0
    for k_i, xi_i in zip(K, xi):
        v = v - k_i * xi_i
    by_force, notch = g.learns_force, g.notches
    for j in range(K_h):
        # the harmonic law adds sum_j Re psi_j ("force") or sum_j Re(G_j psi_j); the LQR's
        # notches take out sum_j Re psi_j, the LQR command's own component at f_j
        Gr, Gi = line[1 + 4 * j + 2], line[1 + 4 * j + 3]
        if notch:
            v = v - psi[2 * j]
        else:
            v = v + (psi[2 * j] if by_force else Gr * psi[2 * j] - Gi * psi[2 * j + 1])
    e_notch = v
    v = line[0] * v  # the speed gate (ctrl_line): off, the pantograph is passive
    # limits: rate, then force (the result stays within the rate limit)
    u = ca.fmin(ca.fmax(v, u_prev - g.du_max), u_prev + g.du_max)
    u = ca.fmin(ca.fmax(u, -g.u_max), g.u_max)
    # anti-windup: the integral takes no step that pushes a law beyond the force limit further
    # out. The rate limit does not stop it: it only delays the command (the integral's own
    # share moves by K_z Ts |f|, a fraction of du_max), and skipping the steps taken while it
    # binds (most samples on the FE line) keeps only the steps of one sign of the force error
    # per direction of the slew, so the integral would regulate the mean of a biased subset
    # (+6 N on the EN 50318 reference case). Nor does a contact loss: the load cells then read
    # the true contact force, 0, which the mean contact force counts; integrating it makes
    # the long-run mean of the measured force F_ref (README, "the mean contact force").
    if g.options.law == "lqr" or K_h == 0:
        dz = line[0] * g.Ts * f
        windup = ca.logic_and(ca.fabs(v) > g.u_max, v * (-K[nx + 2 + nb] * dz) > 0)
        z_next = z + ca.if_else(windup, 0, dz)
    else:
        z_next = 0 * z  # the harmonic law has no integral (its mean force is the passive one)
    f_lp_next = g.beta * f_lp + (1.0 - g.beta) * f
    # the phasors learn while in contact and off the force limit (anti-windup):
    # "force":       psi_j <- R_j (psi_j + 2 mu G_j (F - F_ref)), G_j = -1/P(f_j): an LMS
    # "disturbance": psi_j <- R_j (psi_j + 2 mu r), r = f_d - sum_j Re psi_j: f_d's phasors
    # "notch" (the LQR's): psi_j <- R_j (psi_j + 2 mu e), e the command less sum_j Re psi_j:
    #                an adaptive notch of the command at f_j, whatever the plant (no model in it)
    mu2 = 2.0 * g.Ts / g.options.adapt_time_s
    if notch:
        r_l = mu2 * e_notch
    else:
        if by_force:
            r = f
        else:
            r = f_d
            for j in range(K_h):
                r = r - psi[2 * j]
        learn = ca.logic_and(contact, ca.fabs(u) < g.u_max)
        r_l = ca.if_else(learn, mu2 * r, 0)
    psi_next = []
    for j in range(K_h):
        c, s = line[1 + 4 * j], line[1 + 4 * j + 1]
        Gr, Gi = line[1 + 4 * j + 2], line[1 + 4 * j + 3]
        if by_force:
            pr, pi = psi[2 * j] + Gr * r_l, psi[2 * j + 1] + Gi * r_l
        else:
            pr, pi = psi[2 * j] + r_l, psi[2 * j + 1]
        psi_next += [c * pr - s * pi, s * pr + c * pi]
    # the actuator model: delayed command b into the lag
    b = buf[D - 1] if D else u
    a_mean = g.c_a * a + (1.0 - g.c_a) * b
    a_next = g.alpha * a + (1.0 - g.alpha) * b
    # prediction with the exported PRM step: the frame actuator's force is up on m_a, the
    # panhead actuator's up on m_b (less on the contact input F_y) and down on m_a
    Phi, Gam = g.Phi_Gamma()
    panhead = g.actuator.location == "panhead"
    if g.chain is not None:
        # a chain's own step; the panhead actuator's reaction on mass 1 (:mod:`.model`)
        F_frame, F_head, F_sub = (g.F_ext0 + (0.0 if panhead else a_mean) + d,
                                  F - a_mean if panhead else F, -a_mean if panhead else 0.0)
        gam_sub = mdl.sub_column(g.chain, g.Ts)
        u_prm = ca.vertcat(F_frame, F_head)
    else:
        u_prm = (ca.vertcat(g.F_ext0 - a_mean + d, F - a_mean) if panhead
                 else ca.vertcat(g.F_ext0 + a_mean + d, F))
    if not friction:
        # the friction-free step written as what it is, Phi x + Gamma [u; 1]: the friction's
        # closed form with F_c = 0 has the right value but, at a rest state where the frame's
        # free displacement is exactly 0, a wrong derivative (fmin/fmax ties: 1/4 of a
        # stuck frame), so its Jacobian would depend on the rest state's round-off
        x_next = ca.DM(Phi) @ ca.vertcat(*x) + ca.DM(Gam) @ ca.vertcat(u_prm, 1)
        if g.chain is not None and panhead:
            x_next = x_next + ca.DM(gam_sub) * F_sub
    elif g.chain is not None:
        x_next = mdl.chain_prediction(g.chain, ca.vertcat(*x), F_frame, F_head, F_sub, Phi, Gam,
                                      gam_sub, mdl.friction(g.model), g.Ts)
    else:
        x_next = prm_advance()(ca.vertcat(*x), u_prm, ca.DM(Phi), ca.DM(Gam),
                               mdl.friction(g.model), g.Ts)
    # the buffer shifted by one (none of it kept with one slot: vertsplit, since an empty
    # slice of an SX still counts as a row in vertcat)
    state_next = ca.vertcat(x_next, d, a_next, u, *ca.vertsplit(buf)[:nb - 1], z_next, f_lp_next,
                            *psi_next, u, F_ref)
    return ca.Function("ctrl_update", [state, meas, line], [state_next, u],
                       ["state", "meas", "line"], ["state_next", "u"])


class PyController:
    """The controller of a :class:`~.design.ControllerDesign` in Python: ``reset``,
    ``set_line``, ``step`` evaluating :func:`ctrl_line` and :func:`ctrl_update` (the Functions
    the C is generated from)."""

    def __init__(self, design: ControllerDesign):
        self.design = design
        self._update = ctrl_update(design)
        self._line = ctrl_line(design)
        self.reset()

    def reset(self) -> None:
        self.state = initial_state(self.design)
        self.line = np.asarray(self._line([0.0, 1.0, 0.0])).ravel()
        self.status = 0

    def set_line(self, speed_m_s: float, span_m: float, dropper_m: float = 0.0) -> None:
        """The train speed [m/s], span length [m] and dropper spacing [m] (0: unknown)."""
        self.line = np.asarray(self._line([speed_m_s, span_m, dropper_m])).ravel()

    @property
    def F_ref(self) -> float:
        return float(self.state[-1])

    def step(self, meas) -> float:
        """The command [N] for the measurements (y1 [m], F [N])."""
        y1, F = float(meas[0]), float(meas[1])
        if not (math.isfinite(y1) and math.isfinite(F)):
            self.status = 1
            return float(self.state[-2])
        self.status = 0
        s, u = self._update(self.state, ca.DM([y1, F]), self.line)
        self.state = np.asarray(s).ravel()
        return float(u)
