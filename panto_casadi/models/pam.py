"""Pantograph Articulated Model (PAM): eqs. (1)–(7) built symbolically in CasADi.

Generalized coordinates q = (alpha1, y): the lower-arm angle [rad] and the panhead's displacement
on its springs relative to the panhead support M5 [m] (positive up, zero at the unloaded spring).

Kinetic energy. Eq. (1) writes the arms' energy as 1/2 J_i alpha_i_dot^2. That is exact for the
lower arm and the lower guide rod, which turn about fixed axes 1 and 2. The upper arm and its
lever have J_3, J_4 about the knee axis 3, which itself moves, so their energy is
``1/2 J omega^2 + 1/2 M |v_K|^2 + M v_K . (omega x r_G)`` (König about the moving axis); the two
extra terms are the knee's translation, which eq. (1) leaves implicit in "the coordinates assigned
to individual lumped elements". M5 and M6 translate (the support is kept level).

Everything else follows by CasADi differentiation, never by hand-written coefficients:
``M(q) = d^2 T / dq_dot^2`` (eq. 7's matrix: J_alpha, k_y, M6), the velocity-squared terms
``h(q) alpha1_dot^2 = d(M q_dot)/dq q_dot - dT/dq``, ``T_g = -dV_g/dalpha1``, the damping matrix
``D(q) = d^2 P_m / dq_dot^2`` of the Rayleigh function (2), and the generalized forces of the
contact force from ``dy6/dq`` (eq. 5).

Dry friction: joint j's torque T_d,j opposes its relative rate omega_j = c_j(alpha1) alpha1_dot,
c_j = d(joint angle)/dalpha1, so its generalized force is -T_d,j |c_j| sgn(alpha1_dot): the joints
sum to one set-valued friction on alpha1 of level ``mu_alpha = sum_j T_d,j |c_j|`` [N m]. The
panhead guidance adds one on y. The time-stepping treatment is in :mod:`panto_casadi.friction`.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .. import G
from ..config import PAMConfig
from .kinematics import constraints

#: Outputs of ``PAM.positions``: joints, centres of mass [m, 2-vectors], M5/M6 centres [m],
#: and the dependent angles [rad].
POSITION_OUTPUTS = ("P1", "P2", "K", "L", "A", "G1", "G2", "G3", "G4", "x5", "y5", "x6", "y6",
                    "alpha2", "alpha3", "alpha4", "alpha5")

#: Joint rates of the Rayleigh function (2), in the order of the config's joints 1–5.
JOINT_ANGLES = ("alpha1", "alpha2", "beta", "gamma", "alpha5")


def raising_torque(pam: PAMConfig, alpha1):
    """T_ext(alpha1) [N m], linear and decreasing (paper, Fig. 9)."""
    r = pam.raising_torque
    return r.T0 + r.slope * alpha1 * 180 / np.pi


def contact_force(pam: PAMConfig, alpha1):
    """F_y(alpha1) [N]: zero below the contact angle, rising linearly above it (Fig. 9)."""
    c = pam.contact
    return c.slope * ca.fmax(0, alpha1 * 180 / np.pi - c.start_deg)


@dataclass(frozen=True, eq=False)
class PAM:
    """The PAM's symbolic model and its CasADi Functions.

    Equality and hash are the object's identity (eq=False): the simulation layer keeps the
    Functions it derives from a model in a ``WeakKeyDictionary`` keyed by it.

    Attributes hold SX expressions in ``q = (alpha1, y)``, ``qd`` (their rates) and ``F_y``;
    the Functions (built once in :func:`build`) take plain numbers:

    * ``positions(alpha1, y)`` → every joint, centre of mass, x5, y5, x6, y6 [m]
    * ``mass_matrix(q)`` → M [kg m^2, kg m, kg]
    * ``coefficients(alpha1)`` → J_alpha [kg m^2], h_alpha [kg m^2], k_y [kg m], h_y [kg m],
      D_alpha [N m s/rad] of eq. (6)
    * ``torques(alpha1, F_y)`` → T_ext, T_g, T_fy [N m] of eq. (5)
    * ``ode(x, F_y)`` → xdot, with x = (alpha1, y, alpha1_dot, y_dot), friction-free
    * ``contact(alpha1)`` → F_y [N] of the config's contact law
    * ``stiffness(q, F_y)`` → k_alpha = -dQ_alpha/dalpha1 [N m/rad] with F_y held
    """

    config: PAMConfig
    q: ca.SX
    qd: ca.SX
    F_y: ca.SX
    M: ca.SX
    C: ca.SX  # velocity-squared terms h(q) alpha1_dot^2, vector of eq. (7)
    D: ca.SX
    Q: ca.SX  # generalized forces: T_ext + T_g + T_fy and Q_y (gravity and contact on M6)
    Q_passive: ca.SX  # Q without the raising-torque law: T_g + T_fy and Q_y
    mu: ca.SX  # dry-friction levels on (alpha1, y) [N m, N]
    T: ca.SX  # kinetic energy [J]
    V: ca.SX  # potential energy of gravity and the panhead springs [J]
    positions: ca.Function
    mass_matrix: ca.Function
    coefficients: ca.Function
    torques: ca.Function
    ode: ca.Function
    energy: ca.Function
    contact: ca.Function
    stiffness: ca.Function

    @property
    def M6(self) -> float:
        return self.config.bodies.panhead.mass


def _kinetic_energy(pam: PAMConfig, c: dict, q, qd):
    b = pam.bodies
    vel = {k: ca.jtimes(c[k], q, qd) for k in ("K", "G3", "G4", "A")}
    w = {k: ca.jtimes(c[k], q, qd) for k in ("alpha1", "alpha2", "alpha4")}

    def about_knee(link, G):
        # Rigid body referred to the moving knee: J about axis 3 plus the knee's translation.
        r = c[G] - c["K"]
        omega_x_r = w["alpha4"] * ca.vertcat(-r[1], r[0])
        return (0.5 * link.inertia * w["alpha4"] ** 2 + 0.5 * link.mass * ca.sumsqr(vel["K"])
                + link.mass * ca.dot(vel["K"], omega_x_r))

    v6 = ca.jtimes(ca.vertcat(c["x6"], c["y6"]), q, qd)
    return (0.5 * b.lower_arm.inertia * w["alpha1"] ** 2
            + 0.5 * b.lower_guide_rod.inertia * w["alpha2"] ** 2
            + about_knee(b.upper_arm_lever, "G3") + about_knee(b.upper_arm, "G4")
            + 0.5 * b.panhead_support.mass * ca.sumsqr(vel["A"])
            + 0.5 * b.panhead.mass * ca.sumsqr(v6))


def _gravity_potential(pam: PAMConfig, c: dict):
    b = pam.bodies
    return G * (b.lower_arm.mass * c["G1"][1] + b.lower_guide_rod.mass * c["G2"][1]
                + b.upper_arm_lever.mass * c["G3"][1] + b.upper_arm.mass * c["G4"][1]
                + b.panhead_support.mass * c["y5"] + b.panhead.mass * c["y6"])


#: The config of every model :func:`build` made, as its exact ``repr`` (floats round-trip).
_BUILT: weakref.WeakKeyDictionary[PAM, str] = weakref.WeakKeyDictionary()


def fingerprint(model: PAM) -> str | None:
    """The exact text of the config ``model`` was built from by :func:`build` (with this
    module's source, it determines every expression of the model), or None for a PAM made
    any other way (e.g. ``dataclasses.replace`` of a built one), whose expressions nothing
    vouches for."""
    return _BUILT.get(model)


def build(pam: PAMConfig) -> PAM:
    """Derive the PAM's equations of motion (7) from the Lagrangian (1) and Rayleigh function (2).
    """
    model = _build(pam)
    _BUILT[model] = repr(pam)
    return model


def _build(pam: PAMConfig) -> PAM:
    alpha1, y = ca.SX.sym("alpha1"), ca.SX.sym("y")
    q = ca.vertcat(alpha1, y)
    qd = ca.SX.sym("qd", 2)
    F_y = ca.SX.sym("F_y")
    c = constraints(pam, alpha1, y)
    sp = pam.panhead_springs

    T = _kinetic_energy(pam, c, q, qd)
    V_g = _gravity_potential(pam, c)
    V = V_g + 0.5 * y**2 / sp.K7

    M = ca.hessian(T, qd)[0]
    C = ca.jtimes(ca.mtimes(M, qd), q, qd) - ca.gradient(T, q)

    rates = [ca.jtimes(c[k], q, qd) for k in JOINT_ANGLES]
    j = pam.joints
    joints = (j.joint1, j.joint2, j.joint3, j.joint4, j.joint5)
    P_m = 0.5 * sum(jt.viscous * r**2 for jt, r in zip(joints, rates)) + 0.5 * sp.D7 * qd[1] ** 2
    D = ca.hessian(P_m, qd)[0]

    T_ext = raising_torque(pam, alpha1)
    T_g = -ca.jacobian(V_g, alpha1)
    dy6 = ca.jacobian(c["y6"], q)
    T_fy = -F_y * dy6[0]
    Q_y = -F_y * dy6[1] - G * pam.bodies.panhead.mass - y / sp.K7
    Q = ca.vertcat(T_ext + T_g + T_fy, Q_y)
    # For the users that drive the raising device themselves (simulation.pam_forces)
    Q_passive = ca.vertcat(T_g + T_fy, Q_y)

    c_j = [ca.jacobian(c[k], alpha1) for k in JOINT_ANGLES]
    mu = ca.vertcat(sum(jt.dry * ca.fabs(cj) for jt, cj in zip(joints, c_j)), sp.dry)

    x = ca.vertcat(q, qd)
    qdd = ca.solve(M, Q - C - ca.mtimes(D, qd))
    h = ca.substitute(C, qd, ca.DM([1, 0]))  # h(alpha1): C at alpha1_dot = 1, y_dot = 0
    coeff_out = [M[0, 0], h[0], M[0, 1], h[1], D[0, 0]]

    pos_names = POSITION_OUTPUTS
    positions = ca.Function("pam_positions", [alpha1, y], [c[k] for k in pos_names],
                            ["alpha1", "y"], list(pos_names))
    return PAM(
        config=pam, q=q, qd=qd, F_y=F_y, M=M, C=C, D=D, Q=Q, Q_passive=Q_passive, mu=mu, T=T,
        V=V,
        positions=positions,
        mass_matrix=ca.Function("pam_mass_matrix", [q], [M], ["q"], ["M"]),
        coefficients=ca.Function("pam_coeffs", [alpha1], coeff_out, ["alpha1"],
                                 ["J_alpha", "h_alpha", "k_y", "h_y", "D_alpha"]),
        torques=ca.Function("pam_torques", [alpha1, F_y], [T_ext, T_g, T_fy],
                            ["alpha1", "F_y"], ["T_ext", "T_g", "T_fy"]),
        ode=ca.Function("pam_ode", [x, F_y], [ca.vertcat(qd, qdd)], ["x", "F_y"], ["xdot"]),
        energy=ca.Function("pam_energy", [x], [T, V], ["x"], ["T", "V"]),
        contact=ca.Function("pam_contact_force", [alpha1], [contact_force(pam, alpha1)],
                            ["alpha1"], ["F_y"]),
        stiffness=ca.Function("pam_stiffness", [q, F_y], [-ca.jacobian(Q[0], alpha1)],
                              ["q", "F_y"], ["k_alpha"]),
    )

