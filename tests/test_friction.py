"""Tests of the midpoint/Moreau friction stepper against analytic and independent references."""

import shutil
import subprocess

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import fsolve

from panto_casadi.simulation.friction import build_simulator, build_step

# Coulomb oscillator: m x'' + k x = -Fc sgn(x'), x0 = 1 m, Fc/k = 0.07 m. The half period is
# deliberately not a multiple of the steps used.
M1, K1 = 1.0, 40.0
FC_K = 0.07
X0 = 1.0
HALF = np.pi * np.sqrt(M1 / K1)  # 0.497 s, the duration of every half cycle
OMEGA = np.sqrt(K1 / M1)


def simulate(step, q0, v0, u, h, n, phi0=None):
    """Arrays Q, V, PHI, RES (rows: coordinates, columns: states after each step)."""
    nq = step.size1_in(0)
    phi0 = np.zeros(nq) if phi0 is None else phi0
    out = build_simulator(step, n)(q0, v0, phi0, u, h)
    return [np.array(o) for o in out]


def coulomb_step(**kw):
    q, v, u = ca.SX.sym("q"), ca.SX.sym("v"), ca.SX.sym("u", 0)
    return build_step(q, v, u, ca.SX(M1), -K1 * q, ca.SX(FC_K * K1), **kw)


def coulomb_analytic():
    """Turning points |x_j| = x0 - 2 j Fc/k (j = 1..n), up to the first with |x_j| <= Fc/k.

    Returns the amplitudes, the stop time n*pi*sqrt(m/k), the rest position and, per turning
    point, the timing bound of the scheme in units of h: the point itself lies within one step,
    and each earlier reversal j, whose friction switch is applied over the whole step (velocity
    error <= 2 Fc h/m at a turning point with deceleration (k|x_j| - Fc)/m), shifts it by at most
    2 (Fc/k) / (|x_j| - Fc/k) steps.
    """
    amps = [X0]
    while amps[-1] > FC_K:
        amps.append(amps[-1] - 2 * FC_K)
    amps = np.array(amps[1:])
    n = len(amps)
    shift = 2 * FC_K / (amps[:-1] - FC_K)
    t_bound = 1 + np.concatenate([[0.0], np.cumsum(shift)])
    return amps, n * HALF, (-1) ** n * amps[-1], t_bound


def turning_points(x, v, h):
    """Velocity sign changes and the position there.

    The time is extrapolated from the two samples before the switch step, which the friction
    switch has not yet touched.
    """
    v = np.where(np.abs(v) < 1e-12, 0.0, v)  # a stuck step counts as v = 0
    times, pos = [], []
    for i in range(1, len(v) - 1):
        if v[i] != 0 and v[i] * v[i + 1] <= 0:
            j = i if abs(v[i]) < abs(v[i + 1]) else i + 1
            times.append((i + 1) * h + h * v[i] / (v[i - 1] - v[i]))
            pos.append(x[j])
    return np.array(times), np.array(pos)


def stop_time(v, h, tol=1e-12):
    moving = np.nonzero(np.abs(v) > tol)[0]
    return (moving[-1] + 2) * h  # v is the state after each step: index i is t = (i + 1) h


def amplitude_tol(h):
    """Amplitude error bound [m]: the friction switch happens within one step where v = O(h),
    so its energy error, and with it the amplitude error, is O((omega h)^2) of the 2 Fc/k lost
    per half cycle; between events the midpoint rule conserves the shifted-oscillator energy.
    The factor 2 is twice the largest observed constant."""
    return 2 * (OMEGA * h) ** 2 * 2 * FC_K


@pytest.fixture(scope="module")
def coulomb():
    return coulomb_step()


@pytest.mark.parametrize("h", [1e-3, 2e-3])
def test_coulomb_oscillator_matches_analytic_decay(coulomb, h):
    Q, V, _, R = simulate(coulomb, X0, 0.0, np.zeros(0), h, int(5.0 / h))
    x, v = Q[0], V[0]
    amps, t_stop, x_rest, t_bound = coulomb_analytic()
    t_turn, x_turn = turning_points(x, v, h)
    n = len(amps)
    # n - 1 reversals, then the turning point where it sticks for good.
    assert len(t_turn) == n
    np.testing.assert_allclose(np.abs(x_turn), amps, rtol=0, atol=amplitude_tol(h))
    assert np.all(np.abs(t_turn - HALF * np.arange(1, n + 1)) <= t_bound * h)
    assert abs(stop_time(v, h) - t_stop) <= t_bound[-1] * h
    assert abs(x[-1] - x_rest) <= amplitude_tol(h)
    assert np.all(np.abs(v[int(t_stop / h + t_bound[-1]) :]) < 1e-12)
    assert R.max() < 1e-9


def test_coulomb_stop_time_and_rest_position_converge(coulomb):
    _, t_stop, x_rest, t_bound = coulomb_analytic()
    e_t, e_x = [], []
    hs = (4e-3, 2e-3, 1e-3, 5e-4, 2.5e-4)
    for h in hs:
        Q, V, _, _ = simulate(coulomb, X0, 0.0, np.zeros(0), h, int(4.0 / h))
        e_t.append(abs(stop_time(V[0], h) - t_stop))
        e_x.append(abs(Q[0, -1] - x_rest))
    assert np.all(np.array(e_t) <= t_bound[-1] * np.array(hs))  # first order
    assert np.all(np.array(e_x) <= amplitude_tol(np.array(hs)))  # second order
    assert e_t[-1] < 0.25 * e_t[0] and e_x[-1] < 0.02 * e_x[0]


def test_stuck_below_breakaway_does_not_creep():
    # Pendulum with pivot friction, released at rest where gravity's torque is 60 % of the
    # friction torque (nonlinear in q): the exact solution stays put.
    m, l, g, mu = 1.0, 0.5, 9.81, 2.0
    th0 = np.arcsin(0.6 * mu / (m * g * l))
    q, v, u = ca.SX.sym("q"), ca.SX.sym("v"), ca.SX.sym("u", 0)
    step = build_step(q, v, u, ca.SX(m * l**2), -m * g * l * ca.sin(q), ca.SX(mu))
    Q, V, PHI, R = simulate(step, th0, 0.0, np.zeros(0), 1e-3, 3000)
    assert np.max(np.abs(Q - th0)) < 1e-12
    assert np.max(np.abs(V)) < 1e-12
    np.testing.assert_allclose(PHI, 0.6, atol=1e-9)  # friction balances gravity exactly
    assert R.max() < 1e-12


def test_constant_force_above_breakaway_is_exact_parabola():
    # x'' = (f - Fc)/m once slipping: the midpoint rule is exact for a constant acceleration.
    m, fc, f = 2.0, 1.0, 1.5
    q, v, u = ca.SX.sym("q"), ca.SX.sym("v"), ca.SX.sym("u", 1)
    step = build_step(q, v, u, ca.SX(m), u[0], ca.SX(fc))
    h, n = 1e-3, 1000
    Q, V, PHI, _ = simulate(step, 0.0, 0.0, [f], h, n)
    t = h * np.arange(1, n + 1)
    a = (f - fc) / m
    np.testing.assert_allclose(V[0], a * t, rtol=0, atol=1e-11)
    np.testing.assert_allclose(Q[0], a * t**2 / 2, rtol=0, atol=1e-11)
    np.testing.assert_allclose(PHI[0], -1.0, atol=1e-12)


# Cart (x) with a pendulum (theta from the downward vertical): configuration-dependent mass.
MC, MP, LP, GR, KX = 2.0, 1.0, 0.5, 9.81, 20.0


def cart_pendulum():
    q, v, u = ca.SX.sym("q", 2), ca.SX.sym("v", 2), ca.SX.sym("u", 2)
    c, s = ca.cos(q[1]), ca.sin(q[1])
    M = ca.blockcat([[MC + MP, MP * LP * c], [MP * LP * c, MP * LP**2]])
    F = ca.vertcat(MP * LP * v[1] ** 2 * s - KX * q[0], -MP * GR * LP * s)
    return q, v, u, M, F


def cart_pendulum_rhs(_, z):
    x, th, xd, thd = z
    c, s = np.cos(th), np.sin(th)
    M = np.array([[MC + MP, MP * LP * c], [MP * LP * c, MP * LP**2]])
    F = np.array([MP * LP * thd**2 * s - KX * x, -MP * GR * LP * s])
    return np.concatenate([[xd, thd], np.linalg.solve(M, F)])


def cart_pendulum_energy(Q, V):
    x, th = Q
    c = np.cos(th)
    T = 0.5 * ((MC + MP) * V[0] ** 2 + 2 * MP * LP * c * V[0] * V[1] + MP * LP**2 * V[1] ** 2)
    return T + 0.5 * KX * x**2 - MP * GR * LP * c


@pytest.fixture(scope="module")
def frictionless():
    q, v, u, M, F = cart_pendulum()
    return build_step(q, v, u, M, F, ca.SX.zeros(2))


Z0 = (np.array([0.2, 1.2]), np.array([0.0, 0.5]))


def test_frictionless_energy_bounded(frictionless):
    h, n = 1e-3, 20000
    Q, V, _, R = simulate(frictionless, *Z0, [0, 0], h, n)
    e0 = cart_pendulum_energy(*Z0)
    scale = e0 + MP * GR * LP  # energy above the rest state
    err = np.abs(cart_pendulum_energy(Q, V) - e0) / scale
    assert err.max() < 2e-6  # observed 9.4e-7, O(h^2)
    # Bounded, no drift: the error of the last quarter is not larger than that of the first.
    q4 = n // 4
    assert err[-q4:].max() < 1.05 * err[:q4].max()
    assert R.max() < 1e-12


def test_frictionless_second_order(frictionless):
    T = 1.0
    ref = solve_ivp(
        cart_pendulum_rhs, (0, T), np.concatenate(Z0), "DOP853", rtol=1e-12, atol=1e-12
    ).y[:, -1]
    errs = []
    for h in (4e-3, 2e-3, 1e-3):
        Q, V, _, _ = simulate(frictionless, *Z0, [0, 0], h, round(T / h))
        errs.append(np.linalg.norm(np.concatenate([Q[:, -1], V[:, -1]]) - ref))
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    np.testing.assert_allclose(orders, 2.0, atol=0.1)


def implicit_midpoint_reference(q0, v0, h, n):
    """Independent plain implicit midpoint (no friction) with a scipy root solve per step."""
    z = np.concatenate([q0, v0])
    out = []
    for _ in range(n):

        def g(z1, z=z):
            return z1 - z - h * cart_pendulum_rhs(0, (z + z1) / 2)

        z = fsolve(g, z, xtol=1e-13)
        out.append(z)
    return np.array(out).T


def test_zero_friction_coefficient_equals_frictionless(frictionless):
    q, v, u, M, F = cart_pendulum()
    with_mu = build_step(q, v, u, M, F, u)  # friction magnitudes as runtime parameters
    h, n = 1e-3, 300
    # theta' passes through zero in this window, the delicate case for phi on a mu = 0 coordinate.
    Z = implicit_midpoint_reference(*Z0, h, n)
    Q0, V0, _, _ = simulate(frictionless, *Z0, [0, 0], h, n)
    Q1, V1, P1, R1 = simulate(with_mu, *Z0, [0, 0], h, n)
    assert np.all(np.isfinite(P1)) and np.all(np.isfinite(R1))
    np.testing.assert_allclose(Q1, Q0, rtol=0, atol=1e-13)
    np.testing.assert_allclose(V1, V0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.vstack([Q0, V0]), Z, rtol=0, atol=1e-10)
    # Friction on the cart only: still finite, converged, and the cart does stick.
    Q2, V2, P2, R2 = simulate(with_mu, *Z0, [30.0, 0.0], h, 3000)
    assert np.all(np.isfinite(Q2)) and np.all(np.isfinite(P2))
    assert np.max(np.abs(P2)) <= 1.0
    assert R2.max() < 1e-9
    assert np.any(np.abs(V2[0]) < 1e-13) and np.all(np.abs(V2[1, -100:]) > 0)


def test_step_is_code_generatable(tmp_path, monkeypatch):
    q, v, u, M, F = cart_pendulum()
    step = build_step(q, v, u, M, F, u, name="cp_step")
    assert step.is_a("SXFunction")
    assert step.name_in() == ["q", "v", "phi", "u", "h"]
    assert step.name_out() == ["q_next", "v_next", "phi_next", "res"]
    monkeypatch.chdir(tmp_path)  # generate() writes into the working directory
    step.generate("cp_step.c", {"with_header": True})
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("no gcc to compile the generated code")
    subprocess.run(
        [gcc, "-std=c99", "-Wall", "-c", "cp_step.c", "-o", "cp_step.o"], cwd=tmp_path, check=True
    )
    assert (tmp_path / "cp_step.o").exists()


def test_jit_simulator_matches_virtual_machine():
    if shutil.which("gcc") is None:
        pytest.skip("no C compiler for the JIT")
    q, v, u, M, F = cart_pendulum()
    step = build_step(q, v, u, M, F, u)
    args = (*Z0, [0, 0], [2.0, 0.05], 1e-3)
    ref = build_simulator(step, 500)(*args)
    out = build_simulator(step, 500, jit=True)(*args)
    for a, b in zip(ref, out, strict=True):
        np.testing.assert_allclose(np.array(b), np.array(a), rtol=0, atol=1e-12)


def test_pattern_predictor_equals_the_interior_point_step():
    # A pendulum with joint friction coupled to a spring-mass with its own friction, driven
    # through stops, breakaways and reversals. The predictor (previous step's stick/slip
    # pattern, taken when consistent) against the interior-point iteration alone, step by step
    # from the same states: where the interior point converged (residual < 1e-13) the two
    # agree to 1e-12; elsewhere (a degenerate event) within a few times that residual.
    q, v, u = ca.SX.sym("q", 2), ca.SX.sym("v", 2), ca.SX.sym("u", 1)
    M = ca.vertcat(ca.horzcat(2.0 + ca.cos(q[1]), 0.3), ca.horzcat(0.3, 1.0))
    F = ca.vertcat(-9.81 * ca.sin(q[0]) - 0.05 * v[0] + u[0],
                   -40 * q[1] - 30 * q[1] ** 3 - 0.02 * v[1])
    mu = ca.vertcat(3.0, 2.0 + 0.1 * q[1] ** 2)
    ip, pred = (build_step(q, v, u, M, F, mu, inline=False, predictor=p) for p in (False, True))
    n, h = 3000, 1e-3
    Q, V, PHI, RES = (np.asarray(o) for o in build_simulator(ip, n)([0.9, 0.3], [0, 0], [0, 0],
                                                                     [0.0], h))
    assert 0.05 < (np.abs(V) < 1e-12).mean() < 0.95  # it sticks and slips
    assert np.ptp(Q[0]) > 0.3
    Q0 = np.hstack([[[0.9], [0.3]], Q[:, :-1]])
    V0 = np.hstack([np.zeros((2, 1)), V[:, :-1]])
    P0 = np.hstack([np.zeros((2, 1)), PHI[:, :-1]])
    b = [np.asarray(o) for o in pred.map(n)(Q0, V0, P0, np.zeros((1, n)), h)]
    dv = np.abs(b[1] - V).max(axis=0)
    dq = np.abs(b[0] - Q).max(axis=0)
    conv = RES[0] < 1e-13
    assert conv.mean() > 0.9
    assert dv[conv].max() <= 1e-12 and dq[conv].max() <= 1e-12
    assert np.all(dv[~conv] <= 10 * RES[0, ~conv])
    assert b[3].max() <= max(1e-11, RES.max())  # the same residual bound as the iteration
    assert np.any(b[1] != V)  # the predictor was taken (stuck steps end at exactly 0)


def test_pattern_predictor_is_evaluated_once_per_step():
    # The switch between the predicted step and the interior-point iteration must take the
    # predictor's results as inputs: an if_else of the two expressions evaluates the predictor
    # a second time inside its branch (twice the cost of a predicted step). In the generated C
    # every call of a sub-Function carries a comment "= name(...)": the predictor's chord
    # iteration is called n_predict times, the smooth Jacobian once (shared with the
    # interior-point branch), the residual twice (predictor's check; interior point's).
    q, v, u = ca.SX.sym("q", 2), ca.SX.sym("v", 2), ca.SX.sym("u", 1)
    M = ca.vertcat(ca.horzcat(2.0 + ca.cos(q[1]), 0.3), ca.horzcat(0.3, 1.0))
    F = ca.vertcat(-9.81 * ca.sin(q[0]) + u[0], -40 * q[1] - 0.02 * v[1])
    step = build_step(q, v, u, M, F, ca.vertcat(3.0, 2.0), inline=False, n_predict=2)
    gen = ca.CodeGenerator("count.c")
    gen.add(step)
    code = gen.dump()
    assert code.count("= predict(") == 2
    assert code.count("= smooth_jacobian(") == 1
    assert code.count("= res(") == 2
