"""The controller designed on, and run against, lumped chains of two and three masses (a chain
from a three-mass fit has no PRM): the chain path against the PRM path (two independent
derivations of the same two-mass pantograph), the closed loop on a three-mass chain against an
independent simulation (the chain's equations written out here, matrix exponential), a
three-mass chain with a stiff middle spring against the two-mass design it reduces to, the
generated C of a chain design against its Python twin, and the actuated chain plant."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from prm_reference import TABLE2
from scipy.linalg import expm

from panto_casadi.catenary.coupling import solve_contact
from panto_casadi.catenary.pantographs import ChainPantograph
from panto_casadi.catenary.stats import lowpass
from panto_casadi.compiled import compiler
from panto_casadi.controller import c_code, stability
from panto_casadi.controller.closed_loop import ControlledPantograph
from panto_casadi.controller.design import design
from panto_casadi.controller.law import PyController
from panto_casadi.controller.options import panhead_actuator
from panto_casadi.controller.plants import ActuatedChainPantograph
from panto_casadi.models.chain import Chain
from panto_casadi.models.prm import PRMParams

PRM = PRMParams(**dataclasses.asdict(TABLE2))
F0, K0 = 100.0, 2700.0
#: The published DSA380 three-mass model of configs/dsa380_frf.yaml's record (from the panhead
#: down), with a frame friction as the PRM's.
DSA380 = Chain(m=(7.12, 6.0, 5.8), k=(9430.0, 14100.0, 0.1), c=(10.0, 5.0, 0.5), F_c=0.8)
needs_cc = pytest.mark.skipif(compiler() is None, reason="no C compiler")
ACTUATORS = {"frame": {}, "panhead": {"actuator": panhead_actuator()}}


def _drive(ctl, n=3000, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        out.append(ctl.step((0.01 * math.sin(0.01 * k) + 1e-4 * rng.standard_normal(),
                             F0 + 30 * math.sin(0.02 * k) + rng.standard_normal())))
    return np.array(out)


@pytest.mark.parametrize("location", ACTUATORS)
def test_a_two_mass_chain_design_is_the_prm_design(location):
    """chain_affine / chain_transition / chain_advance (masses from the panhead down) against
    prm_linear / prm_transition / prm_advance (frame first): the same gains, permuted, and the
    same commands with friction and limits in the loop."""
    kw = ACTUATORS[location]
    g_p = design(PRM, F0, contact_stiffness=K0, **kw)
    g_c = design(Chain.from_prm(PRM), F0, contact_stiffness=K0, **kw)
    assert g_c.chain is not None and g_c.prm is None and g_c.n_x == 4
    perm = [1, 0, 3, 2]  # chain x = [y2, y1, y2', y1']
    np.testing.assert_allclose(g_c.K[:4], g_p.K[perm], rtol=1e-6)
    np.testing.assert_allclose(g_c.K[4:], g_p.K[4:], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(g_c.L[:4], g_p.L[perm], rtol=1e-6, atol=1e-12)
    assert g_c.F_ext0 == pytest.approx(g_p.F_ext0, rel=1e-12)
    assert g_c.y2_static == pytest.approx(g_p.y2_static, rel=1e-9)
    py_p, py_c = PyController(g_p), PyController(g_c)
    for ctl in (py_p, py_c):
        ctl.set_line(160 / 3.6, 60.0, 0.0)
    u_p, u_c = _drive(py_p), _drive(py_c)
    assert np.max(np.abs(u_p)) > 10.0
    assert np.max(np.abs(u_c - u_p)) < 1e-5 * np.max(np.abs(u_p))
    assert stability.spectral_radius(g_c) == pytest.approx(stability.spectral_radius(g_p),
                                                           abs=1e-9)


def _hand_chain(ch: Chain, k: float, lag: float, location: str):
    """A three-mass chain's M q'' + C q' + K q = forces written out by hand, the wire a spring
    k on the panhead, the actuator's lag a' = (b - a) / lag as a seventh state: continuous
    (A, B) with input b."""
    m, kk, c = ch.m, ch.k, ch.c
    K = np.array([[kk[0] + k, -kk[0], 0.0], [-kk[0], kk[0] + kk[1], -kk[1]],
                  [0.0, -kk[1], kk[1] + kk[2]]])
    C = np.array([[c[0], -c[0], 0.0], [-c[0], c[0] + c[1], -c[1]],
                  [0.0, -c[1], c[1] + c[2]]])
    Minv = np.diag(1.0 / np.array(m))
    act = np.array([0.0, 0.0, 1.0]) if location == "frame" else np.array([1.0, -1.0, 0.0])
    A = np.zeros((7, 7))
    A[:3, 3:6] = np.eye(3)
    A[3:6, :3] = -Minv @ K
    A[3:6, 3:6] = -Minv @ C
    A[3:6, 6] = Minv @ act
    A[6, 6] = -1.0 / lag
    B = np.zeros(7)
    B[6] = 1.0 / lag
    return A, B


@pytest.mark.parametrize("location", ACTUATORS)
def test_the_closed_loop_on_a_three_mass_chain_matches_an_independent_simulation(location):
    ch = dataclasses.replace(DSA380, F_c=0.0)
    g = design(ch, F0, contact_stiffness=K0, **ACTUATORS[location])
    assert g.n_x == 6 and g.K.size == 6 + 5 + g.n_buffer
    plant = Chain(m=(7.12 * 1.15, 6.0 * 0.9, 5.8), k=(9430.0 * 0.85, 14100.0, 0.1),
                  c=(10.0, 5.0, 0.5))  # not the design model
    k, Ts, D = 3300.0, g.Ts, g.delay_steps
    A, B = _hand_chain(plant, k, g.actuator.lag_s, location)
    M = expm(np.block([[A, B[:, None]], [np.zeros((1, 8))]]) * Ts)
    Phi, gam = M[:7, :7], M[:7, 7]
    x = np.array([1e-3, 2e-3, 3e-3, 0.0, 0.0, 0.0, 0.0])  # from the rest state
    py = PyController(g)
    py.set_line(1e3, 1.0, 0.0)  # on, as stability.loop's default
    buf, f_sim = [0.0] * D, []
    for _ in range(3000):
        F = F0 + k * x[0]
        f_sim.append(F - F0)
        u = py.step((x[2], F))  # y1: the lowest mass
        buf.insert(0, u)
        x = Phi @ x + gam * buf.pop()
    f_sim = np.array(f_sim)
    Al, b, c = stability.loop(g, plant=plant, k=k)
    Acl = Al + np.outer(b, c)
    s = np.zeros(Al.shape[0])
    s[:3] = [1e-3, 2e-3, 3e-3]
    f_mat = []
    for _ in range(3000):
        f_mat.append(k * s[0])
        s = Acl @ s
    assert np.max(np.abs(np.array(f_mat) - f_sim)) < 4e-3 * np.max(np.abs(f_sim))
    # and the loop decays (the design is stable on this plant)
    assert np.max(np.abs(f_sim[-500:])) < 0.2 * np.max(np.abs(f_sim[:500]))


def test_a_stiff_middle_spring_reduces_the_three_mass_design_to_the_two_mass_one():
    """m2 and m3 joined by a spring 1e6 N/m move as one frame of m2 + m3: the three-mass
    design's closed loop on its own design model has the two-mass PRM's sensitivity."""
    ch = Chain(m=(7.2, 6.0, 9.0), k=(4200.0, 1e6, 50.0), c=(10.0, 0.0, 90.0))
    prm = PRMParams(m_a=15.0, K_c=1 / 50.0, D_c=90.0, F_c=0.0, m_b=7.2, K_d=1 / 4200.0,
                    D_d=10.0)
    f = np.geomspace(0.2, 20.0, 60)
    S3 = stability.sensitivity(design(ch, F0, contact_stiffness=K0), f)
    S2 = stability.sensitivity(design(prm, F0, contact_stiffness=K0), f)
    assert np.all(np.isfinite(S2)) and np.all(np.isfinite(S3))
    np.testing.assert_allclose(S3, S2, rtol=0.02)
    # a soft middle spring makes a different loop (the comparison can fail)
    S3_soft = stability.sensitivity(design(dataclasses.replace(ch, k=(4200.0, 3000.0, 50.0)),
                                           F0, contact_stiffness=K0), f)
    assert np.max(np.abs(S3_soft / S2 - 1)) > 0.1


@needs_cc
@pytest.mark.parametrize("location", ACTUATORS)
def test_the_chain_controller_in_c_is_the_function_python_evaluates(tmp_path, location):
    g = design(DSA380, 120.0, contact_stiffness=K0, **ACTUATORS[location])
    c_code.write(g, tmp_path / "c")
    assert "#define CTRL_N_X 6" in (tmp_path / "c" / "controller.h").read_text()
    c = c_code.CController(c_code.compile_library(tmp_path / "c", tmp_path / "l.so"))
    py = PyController(g)
    for ctl in (c, py):
        ctl.set_line(160 / 3.6, 60.0, 0.0)
    u_c, u_py = _drive(c), _drive(py)
    assert np.max(np.abs(u_py)) > 1.0
    assert np.max(np.abs(u_c - u_py)) <= 1e-12 * max(1.0, np.max(np.abs(u_py)))
    np.testing.assert_allclose(c.state_vector(g.n_buffer, g.n_harmonics, g.n_x), py.state,
                               rtol=1e-12, atol=1e-15)


def test_the_actuated_chain_without_force_is_the_chain_and_follows_its_actuator():
    a, b = ActuatedChainPantograph(DSA380, 120.0), ChainPantograph(DSA380, 120.0)
    for k in range(300):
        F = 120.0 + 10 * math.sin(0.05 * k)
        assert a.trial(F, 1e-3) == b.trial(F, 1e-3)
        a.commit()
        b.commit()
    # a held 5 N from rest under the static force (friction-free, wire force held): the
    # panhead's motion against the hand-written chain integrated by the matrix exponential
    ch = dataclasses.replace(DSA380, F_c=0.0)
    for location in ("frame", "panhead"):
        p = ActuatedChainPantograph(ch, 120.0, location)
        p.actuator_force = 5.0
        z = []
        for _ in range(400):
            z.append(p.trial(120.0, 1e-3))
            p.commit()
        A, _ = _hand_chain(ch, 0.0, 1.0, location)
        Ad = expm(np.block([[A[:6, :6], A[:6, 6:7]], [np.zeros((1, 7))]]) * 1e-3)
        x, z_ref = np.zeros(7), []
        x[6] = 5.0  # the actuator force, held
        for _ in range(400):
            x = Ad @ x
            z_ref.append(x[0])
        assert np.max(np.abs(z_ref)) > 1e-4
        np.testing.assert_allclose(z, z_ref, rtol=0, atol=1e-3 * np.max(np.abs(z_ref)))


@needs_cc
def test_a_three_mass_chain_controller_cuts_the_force_variation_on_a_periodic_line(tmp_path):
    g = design(DSA380, 120.0, contact_stiffness=K0)
    c_code.write(g, tmp_path / "c")
    lib = c_code.compile_library(tmp_path / "c", tmp_path / "l.so")

    def run(panto, v=160 / 3.6, span=60.0, dt=1e-3, n=8000):
        panto.start(120.0)
        F = np.empty(n + 1)
        F[0] = 120.0
        for i in range(1, n + 1):
            k = K0 * (1 + 0.3 * math.cos(2 * math.pi * v * i * dt / span))
            F[i], _, _ = solve_contact(panto, dt, 120.0 / K0, 0.0, 0.0, k, guess=F[i - 1])
            panto.commit()
        return F

    passive = run(ChainPantograph(DSA380, 120.0))
    loop = ControlledPantograph(ActuatedChainPantograph(DSA380, 120.0), c_code.CController(lib),
                                line=(160 / 3.6, 60.0, 0.0))
    active = run(loop)
    keep = slice(3000, None)
    sp, sa = (np.std(lowpass(f, 1e-3, 20.0)[keep]) for f in (passive, active))
    assert sa < 0.75 * sp, (sp, sa)
    u = np.array(loop.samples)[:, 3]
    assert np.max(np.abs(u)) <= g.u_max and np.max(np.abs(np.diff(u))) <= g.du_max + 1e-12
