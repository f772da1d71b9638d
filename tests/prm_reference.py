"""Independent PRM simulator with exact Coulomb friction, for testing the identification.

Eq. (12) is written out by hand here and integrated with scipy's DOP853 in phases: slip upwards,
slip downwards, or stuck (y1' = 0, only m_b moves). Phase changes are located by solve_ivp events:
a slip phase ends where y1' crosses zero, a stuck phase where the force that friction has to
balance exceeds F_c. Nothing from panto_casadi's model or identification code is used, so that
the tests compare two independent implementations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

G = 9.81


@dataclass(frozen=True)
class TruePRM:
    """PRM parameters in SI units (compliances in m/N), as in the paper's Table 2."""

    m_a: float
    K_c: float
    D_c: float
    F_c: float
    m_b: float
    K_d: float
    D_d: float


TABLE2 = TruePRM(m_a=15.5, K_c=0.01, D_c=0.62, F_c=0.81, m_b=12.2, K_d=6.25e-5, D_d=0.9)


def simulate_step(prm: TruePRM, delta_Fy: float, F_y0: float, t_end: float, dt: float,
                  rtol: float = 1e-10, atol: float = 1e-13):
    """Response to a contact-force step F_y0 -> F_y0 + delta_Fy at t = 0 from the static state.

    Returns (t, y1, y2) sampled every dt from 0 to t_end, with y1 measured from its static
    position (which eq. (15) puts at y1 = 0) and y2 absolute [m].
    """
    k_c, k_d = 1.0 / prm.K_c, 1.0 / prm.K_d
    m_a, m_b, D_c, D_d, F_c = prm.m_a, prm.m_b, prm.D_c, prm.D_d, prm.F_c
    F_ext = (m_a + m_b) * G + F_y0          # eq. (15)
    y2_0 = -prm.K_d * (F_y0 + m_b * G)      # eq. (15), y1 = 0
    F_y = F_y0 + delta_Fy

    def force_a(y1, y2, v1, v2):
        """All forces on m_a except dry friction (eq. 12, first line)."""
        return F_ext - m_a * G - (k_c + k_d) * y1 + k_d * y2 - (D_c + D_d) * v1 + D_d * v2

    def acc_b(y1, y2, v1, v2):
        return (-F_y - m_b * G + k_d * (y1 - y2) + D_d * (v1 - v2)) / m_b

    def rhs_slip(direction):
        def f(t, x):
            y1, y2, v1, v2 = x
            return [v1, v2, (force_a(y1, y2, v1, v2) - F_c * direction) / m_a,
                    acc_b(y1, y2, v1, v2)]
        return f

    def rhs_stick(t, x):
        y1, y2, _, v2 = x
        return [0.0, v2, 0.0, acc_b(y1, y2, 0.0, v2)]

    def stop_slip(t, x):
        return x[2]

    def release_up(t, x):
        return force_a(x[0], x[1], 0.0, x[3]) - F_c

    def release_down(t, x):
        return -force_a(x[0], x[1], 0.0, x[3]) - F_c

    for ev in (stop_slip, release_up, release_down):
        ev.terminal = True
    release_up.direction = 1.0
    release_down.direction = 1.0

    def next_mode(x):
        """Stick if friction can hold the frame at rest, else slip along the net force."""
        R = force_a(x[0], x[1], 0.0, x[3])
        if abs(R) <= F_c:
            return 0
        return 1 if R > 0 else -1

    t_grid = np.arange(0.0, t_end + 0.5 * dt, dt)
    out = np.empty((t_grid.size, 4))
    t0, x0 = 0.0, np.array([0.0, y2_0, 0.0, 0.0])
    mode = next_mode(x0)
    for _ in range(100000):  # phases; guards against a zero-length phase loop
        if t0 >= t_end:
            break
        if mode == 0:
            x0[2] = 0.0
            fun, events = rhs_stick, [release_up, release_down]
        else:
            fun, events = rhs_slip(mode), [stop_slip]
            # A slip phase starts at y1' = 0; only a crossing against its direction ends it.
            stop_slip.direction = -float(mode)
        sol = solve_ivp(fun, (t0, t_end), x0, method="DOP853", rtol=rtol, atol=atol,
                        events=events, dense_output=True)
        t1 = sol.t[-1]
        sel = (t_grid >= t0) & (t_grid <= t1)
        if sel.any():
            out[sel] = sol.sol(t_grid[sel]).T
        if sol.status != 1:  # reached t_end
            break
        x0 = sol.y[:, -1].copy()
        if mode != 0:
            x0[2] = 0.0
            new = next_mode(x0)
        else:
            new = 1 if release_up(t1, x0) >= release_down(t1, x0) else -1
        if new == mode and mode != 0:
            # The velocity only touched zero (force still pushes the same way): keep slipping.
            t1 = np.nextafter(t1, np.inf)
        t0, mode = t1, new
    return t_grid, out[:, 0], out[:, 1]
