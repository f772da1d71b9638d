"""The state estimator: a Kalman filter on the PRM whose prediction is the exported step.

Measurements per sample: the frame displacement y1 (M5, from its static position) and the
contact force F. The force is not an output of the estimator's model but its measured input:
the PRM's panhead is driven by the force the load cells read, so the estimate of
x = [y1, y2, y1', y2'] needs no model of the catenary at all (whose stiffness varies by a
factor 2.5 over a span). The one correcting measurement is y1.

Estimator state [x; d]: d is an unmodelled force on the frame mass m_a (the articulated
pantograph's nonlinear raising torque and friction against the PRM's linear spring and
Coulomb friction, actuator error), a random walk, estimated so that the law can cancel it and
the estimate stays unbiased.

Prediction (the controller's C calls the generated ``prm_advance``, the PRM the
identification fitted, with its dry friction)::

    x-[k+1] = prm_advance(x[k], [F_ext0 + a_mean[k] + d[k], F[k]], Phi, Gamma, F_c, Ts)
    d-[k+1] = d[k]

with a_mean the actuator force's mean over the sample (from the controller's own model of
its delayed, lagged commands) and F[k] held over the sample. Correction with the steady-state
Kalman gain L of the friction-free linearization: [x; d][k] = [x; d]-[k] + L (y1[k] - y1-[k]).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_discrete_are

from . import model as mdl

#: Smallest measurement-noise variance of y1 used in the gain [m^2]: a noise-free sensor would
#: make the Riccati equation singular.
_R_FLOOR = 1e-14


def transition(prm: mdl.Model, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """(Phi, Gamma) of the exported ``prm_transition(p, Ts)`` (4x4, 4x3; a chain's
    ``chain_transition``): the numbers the C computes with."""
    return mdl.transition(prm, Ts)


def estimator_model(prm: mdl.Model, Ts: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Friction-free linear estimator model in deviations: (A, G, H) with [x; d][k+1] =
    A [x; d][k] + (known inputs) + G w, w = [contact-force noise, d increment], y1 = H [x; d]
    (5x5, 5x2, 1x5 for the PRM; n_x + 1 for a chain, y1 its lowest mass)."""
    Phi, Gam = transition(prm, Ts)
    lay = mdl.layout(prm)
    nx = lay.n_x
    A = np.zeros((nx + 1, nx + 1))
    A[:nx, :nx] = Phi
    A[:nx, nx] = Gam[:, 0]
    A[nx, nx] = 1.0
    G = np.zeros((nx + 1, 2))
    G[:nx, 0] = Gam[:, 1]
    G[nx, 1] = 1.0
    H = np.zeros((1, nx + 1))
    H[0, lay.i_frame] = 1.0
    return A, G, H


def kalman_gain(prm: mdl.Model, Ts: float, noise_y1_m: float, noise_force_N: float,
                frame_force_noise_N: float) -> np.ndarray:
    """Steady-state Kalman gain L (n_x + 1,) of the filter form (correction of the
    prediction): contact-force noise noise_force_N [N] on the panhead input, a random walk of
    frame_force_noise_N [N/sqrt(s)] on d, white noise noise_y1_m [m] on y1."""
    A, G, H = estimator_model(prm, Ts)
    W = np.diag([max(noise_force_N, 1e-3) ** 2, frame_force_noise_N ** 2 * Ts + 1e-12])
    Q = G @ W @ G.T
    R = np.array([[max(noise_y1_m ** 2, _R_FLOOR)]])
    P = solve_discrete_are(A.T, H.T, Q, R)  # prior covariance
    L = P @ H.T / (H @ P @ H.T + R)
    return L.ravel()
