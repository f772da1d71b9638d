"""An independent numerical PAM for the tests: loop closure by a generic nonlinear solve,
velocities by finite differences, kinetic energy in centre-of-mass form (1/2 M v_G^2 +
1/2 J_G omega^2 with J_G from the parallel-axis theorem), and the Euler–Lagrange equations by
finite differences of the Lagrangian. It shares nothing with panto_casadi but the config."""

from __future__ import annotations

import numpy as np
from scipy.optimize import fsolve

G = 9.81


def e(a):
    return np.array([np.cos(a), np.sin(a)])


class ReferencePAM:
    def __init__(self, pam, guess):
        """``guess(alpha1) -> (alpha2, alpha3)``: a rough starting point for the closure solve."""
        self.p = pam
        self.guess = guess

    def closure(self, a1):
        g = self.p.geometry
        P2 = np.array(g.pivot2)
        K = g.R1 * e(a1)

        def r(z):
            a2, a3 = z
            return K + g.R3 * e(a3) - P2 - g.R2 * e(a2)

        z = fsolve(r, self.guess(a1), xtol=1e-13)
        assert np.max(np.abs(r(z))) < 1e-12, "closure solve did not converge"
        return z

    def points(self, a1):
        """Centres of mass of bodies 1-4, the apex A, and the joint angles of eq. (2)."""
        g, b = self.p.geometry, self.p.bodies
        a2, a3 = self.closure(a1)
        a4 = a3 + np.deg2rad(g.lever_angle_deg)
        K = g.R1 * e(a1)
        P2 = np.array(g.pivot2)
        return {
            "G1": b.lower_arm.com * e(a1),
            "G2": P2 + b.lower_guide_rod.com * e(a2),
            "G3": K + b.upper_arm_lever.com * e(a3),
            "G4": K + b.upper_arm.com * e(a4),
            "A": K + g.R4 * e(a4),
            "angles": np.array([a1, a2, a3, a4]),
            "joints": np.array([a1, a2, a3 - a2, a4 - a1, a4]),
        }

    def _d(self, a1, h=1e-3):
        # five-point central difference: truncation O(h^4), rounding O(eps / h)
        p2, p1, m1, m2 = (self.points(a1 + k * h) for k in (2, 1, -1, -2))
        return {k: (-p2[k] + 8 * p1[k] - 8 * m1[k] + m2[k]) / (12 * h) for k in p1}

    def lagrangian(self, q, qd):
        b, sp = self.p.bodies, self.p.panhead_springs
        a1, y = q
        w = qd[0]
        P, D = self.points(a1), self._d(a1)
        T = 0.0
        links = [(b.lower_arm, "G1", 0), (b.lower_guide_rod, "G2", 1),
                 (b.upper_arm_lever, "G3", 2), (b.upper_arm, "G4", 3)]
        for link, key, k in links:
            J_G = link.inertia - link.mass * link.com**2
            T += 0.5 * link.mass * np.sum((D[key] * w) ** 2) + 0.5 * J_G * (D["angles"][k] * w) ** 2
        vA = D["A"] * w
        T += 0.5 * b.panhead_support.mass * np.sum(vA**2)
        T += 0.5 * b.panhead.mass * (vA[0] ** 2 + (vA[1] + qd[1]) ** 2)
        V = G * (b.lower_arm.mass * P["G1"][1] + b.lower_guide_rod.mass * P["G2"][1]
                 + b.upper_arm_lever.mass * P["G3"][1] + b.upper_arm.mass * P["G4"][1]
                 + b.panhead_support.mass * P["A"][1] + b.panhead.mass * (P["A"][1] + y))
        V += 0.5 * y**2 / sp.K7
        return T - V

    def rayleigh_grad(self, q, qd):
        j = self.p.joints
        Dv = [j.joint1.viscous, j.joint2.viscous, j.joint3.viscous, j.joint4.viscous,
              j.joint5.viscous]
        c = self._d(q[0])["joints"]
        return np.array([np.sum(np.array(Dv) * c**2) * qd[0],
                         self.p.panhead_springs.D7 * qd[1]])

    def euler_lagrange(self, q, qd, qdd, hq=1e-4):
        """d/dt dL/dqd - dL/dq + dP/dqd, all by finite differences."""
        q, qd, qdd = map(np.asarray, (q, qd, qdd))
        I2 = np.eye(2)

        def dL_dqd(qq, vv):
            # L is quadratic in qd: a central difference of step 1 is exact.
            return np.array([(self.lagrangian(qq, vv + I2[i]) - self.lagrangian(qq, vv - I2[i])) / 2
                             for i in range(2)])

        def d5(f, k):
            return (-f(q + 2 * hq * I2[k]) + 8 * f(q + hq * I2[k]) - 8 * f(q - hq * I2[k])
                    + f(q - 2 * hq * I2[k])) / (12 * hq)

        p0 = dL_dqd(q, qd)
        d2_qdqd = np.column_stack([dL_dqd(q, qd + I2[k]) - p0 for k in range(2)])
        d2_qdq = np.column_stack([d5(lambda qq: dL_dqd(qq, qd), k) for k in range(2)])
        dL_dq = np.array([d5(lambda qq: self.lagrangian(qq, qd), k) for k in range(2)])
        return d2_qdqd @ qdd + d2_qdq @ qd - dL_dq + self.rayleigh_grad(q, qd)
