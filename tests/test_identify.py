"""PRM equations and the two-stage identification against an independent Coulomb simulator."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.linalg
from prm_reference import TABLE2, TruePRM, simulate_step

from panto_casadi import G
from panto_casadi.config import IdentifyOptions
from panto_casadi.errors import InputError
from panto_casadi.estimation.identify import identify
from panto_casadi.estimation.reference import Reference, waveform_estimates
from panto_casadi.models.prm import (
    F_ext_eq15,
    PRMParams,
    prm_linear,
    prm_mechanics,
    prm_ode,
    y2_static_eq15,
)
from panto_casadi.simulation.prm_step import simulate_prm

NAMES = ("m_a", "K_c", "D_c", "F_c")
T_END, DT = 20.0, 1e-3

# A second and third pantograph, unlike Table 2: lighter and stiffer frame with more friction,
# and a heavier, softer, lightly damped one loaded by a positive step.
SET_B = TruePRM(m_a=9.0, K_c=0.005, D_c=1.5, F_c=1.2, m_b=8.0, K_d=1e-4, D_d=0.5)
SET_C = TruePRM(m_a=22.0, K_c=0.015, D_c=0.3, F_c=0.4, m_b=10.0, K_d=5e-5, D_d=1.5)


def _fixed(prm: TruePRM) -> dict[str, float]:
    return {"m_b": prm.m_b, "K_d": prm.K_d, "D_d": prm.D_d}


def _refs(prm: TruePRM, delta_Fy: float, F_y0: float, t_end: float = T_END):
    t, y, _ = simulate_step(prm, delta_Fy, F_y0, t_end, DT)
    und = dataclasses.replace(prm, D_c=0.0, F_c=0.0, D_d=0.0)
    tu, yu, _ = simulate_step(und, delta_Fy, F_y0, t_end, DT)
    return Reference(t, y, delta_Fy, F_y0), Reference(tu, yu, delta_Fy, F_y0)


def _rel_errors(res, prm: TruePRM) -> dict[str, float]:
    assert res.status == "ok", res.message
    return {n: getattr(res.prm, n) / getattr(prm, n) - 1.0 for n in NAMES}


@pytest.fixture(scope="module")
def table2_refs():
    return _refs(TABLE2, -20.0, 100.0)


# ---------------------------------------------------------------------------- PRM equations


def _eq12_by_hand(x, u, p):
    y1, y2, v1, v2 = x
    F_ext, F_y = u
    m_a, K_c, D_c, F_c, m_b, K_d, D_d = p
    a1 = (F_ext - m_a * G - (1 / K_c + 1 / K_d) * y1 + y2 / K_d - (D_c + D_d) * v1 + D_d * v2
          - F_c * np.sign(v1)) / m_a
    a2 = (-F_y - m_b * G + y1 / K_d - y2 / K_d + D_d * v1 - D_d * v2) / m_b
    return np.array([v1, v2, a1, a2])


def _random_p(rng):
    return [rng.uniform(5, 30), rng.uniform(1e-3, 2e-2), rng.uniform(0, 2), rng.uniform(0, 2),
            rng.uniform(5, 20), rng.uniform(2e-5, 2e-4), rng.uniform(0, 2)]


def test_prm_ode_matches_eq12():
    rng = np.random.default_rng(1)
    f = prm_ode()
    assert f.name_in() == ["x", "u", "p"] and f.name_out() == ["xdot"]
    for _ in range(20):
        x = rng.normal(size=4) * [0.1, 0.1, 0.5, 0.5]
        u = [rng.uniform(100, 500), rng.uniform(0, 200)]
        p = _random_p(rng)
        np.testing.assert_allclose(np.asarray(f(x, u, p)).ravel(), _eq12_by_hand(x, u, p),
                                   rtol=1e-12, atol=1e-9)


def test_prm_linear_against_finite_differences():
    rng = np.random.default_rng(2)
    f = prm_ode()
    for _ in range(5):
        p = _random_p(rng)
        p[3] = 0.0  # friction off
        A, B = (np.asarray(v) for v in prm_linear()(p))
        x0 = rng.normal(size=4) * 0.05
        u0 = np.array([300.0, 100.0])
        eps = 1e-6
        A_fd = np.column_stack([(np.asarray(f(x0 + eps * e, u0, p)) -
                                 np.asarray(f(x0 - eps * e, u0, p))).ravel() / (2 * eps)
                                for e in np.eye(4)])
        B_fd = np.column_stack([(np.asarray(f(x0, u0 + e, p)) -
                                 np.asarray(f(x0, u0 - e, p))).ravel() / 2.0
                                for e in np.eye(2)])
        np.testing.assert_allclose(A, A_fd, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(B, B_fd, rtol=1e-9, atol=1e-12)


def test_mechanics_pieces_and_eq15_steady_state():
    mech = prm_mechanics()
    assert mech.M.shape == (2, 2) and mech.F.shape == (2, 1) and mech.mu.shape == (2, 1)
    p = PRMParams(**dataclasses.asdict(TABLE2))
    F_y = 100.0
    F_ext = F_ext_eq15(p.m_a, p.m_b, F_y)
    y2 = y2_static_eq15(p.m_b, p.K_d, F_y)
    assert F_ext == pytest.approx((p.m_a + p.m_b) * G + F_y)
    assert y2 == pytest.approx(-p.K_d * (F_y + p.m_b * G))
    xdot = np.asarray(prm_ode()([0.0, y2, 0.0, 0.0], [F_ext, F_y], p.as_vector())).ravel()
    np.testing.assert_allclose(xdot, 0.0, atol=1e-9)
    assert p.as_vector() == [15.5, 0.01, 0.62, 0.81, 12.2, 6.25e-5, 0.9]


# --------------------------------------------------------------- reference simulator checks


def test_reference_simulator_undamped_matches_matrix_exponential():
    und = dataclasses.replace(TABLE2, D_c=0.0, F_c=0.0, D_d=0.0)
    t, y1, _ = simulate_step(und, -20.0, 100.0, 5.0, 1e-2)
    k_c, k_d = 1 / und.K_c, 1 / und.K_d
    K = np.array([[k_c + k_d, -k_d], [-k_d, k_d]])
    Minv = np.diag([1 / und.m_a, 1 / und.m_b])
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-Minv @ K, np.zeros((2, 2))]])
    x_end = np.linalg.solve(K, [0.0, 20.0])  # deviation equilibrium after the step
    x_exact = [(np.eye(4) - scipy.linalg.expm(A * tk))[:2] @ np.r_[x_end, 0, 0] for tk in t]
    np.testing.assert_allclose(y1, np.array(x_exact)[:, 0], atol=1e-8)


def test_reference_simulator_sticks_within_friction_band(table2_refs):
    damped, _ = table2_refs
    y_eq = -damped.delta_Fy * TABLE2.K_c
    # Dry friction leaves the frame at rest inside the band y_eq +- F_c K_c (plus ripple).
    assert abs(damped.y[-1] - y_eq) <= TABLE2.F_c * TABLE2.K_c * 1.05


# ------------------------------------------------------------------------- identification


def test_simulate_prm_matches_reference_simulator(table2_refs):
    damped, _ = table2_refs
    y = simulate_prm(PRMParams(**dataclasses.asdict(TABLE2)), damped.F_y0, damped.delta_Fy,
                     damped.t)
    assert np.sqrt(np.mean((y - damped.y) ** 2)) < 1e-3 * np.ptp(damped.y)


def test_table2_two_stages_recover_within_1_percent(table2_refs):
    damped, undamped = table2_refs
    steps = []
    res = identify(damped, _fixed(TABLE2), undamped, progress=steps.append)
    err = _rel_errors(res, TABLE2)
    assert max(abs(e) for e in err.values()) < 0.01, err
    assert res.stage1["source"] == "undamped fit"
    assert res.stage1["m_a"] == pytest.approx(TABLE2.m_a, rel=1e-3)
    assert res.stage1["K_c"] == pytest.approx(TABLE2.K_c, rel=1e-3)
    # stage 1, the homotopy of stage 2, then the Gauss-Newton polish
    assert [s["stage"] for s in steps] == [1] + [2] * len(IdentifyOptions().sigmas) + [3]
    assert res.fit["nrmse"] < 2e-3
    assert res.F_ext_N == pytest.approx((res.prm.m_a + TABLE2.m_b) * G + 100.0)
    assert res.y_fit.shape == damped.y.shape


@pytest.mark.parametrize("prm, delta_Fy, F_y0", [(SET_B, -30.0, 80.0), (SET_C, 15.0, 120.0)])
def test_other_sets_from_damped_waveform_only(prm, delta_Fy, F_y0):
    damped, _ = _refs(prm, delta_Fy, F_y0)
    res = identify(damped, _fixed(prm))
    assert res.stage1["source"] == "waveform"
    err = _rel_errors(res, prm)
    assert max(abs(e) for e in err.values()) < 0.01, err


def test_noise_1mm_within_5_percent(table2_refs):
    damped, undamped = table2_refs
    rng = np.random.default_rng(7)
    noisy = dataclasses.replace(damped, y=damped.y + rng.normal(0.0, 1e-3, damped.y.size))
    noisy_u = dataclasses.replace(undamped, y=undamped.y + rng.normal(0.0, 1e-3, damped.y.size))
    for und in (noisy_u, None):
        err = _rel_errors(identify(noisy, _fixed(TABLE2), und), TABLE2)
        assert max(abs(e) for e in err.values()) < 0.05, err


@pytest.mark.parametrize("factor", [3.0, 1 / 3.0])
def test_guess_off_by_factor_3_converges_to_same(table2_refs, factor):
    damped, undamped = table2_refs
    guess = PRMParams(**{**dataclasses.asdict(TABLE2),
                         **{n: getattr(TABLE2, n) * factor for n in NAMES}})
    for und in (undamped, None):
        res = identify(damped, _fixed(TABLE2), und, guess=guess)
        err = _rel_errors(res, TABLE2)
        assert max(abs(e) for e in err.values()) < 0.01, (und is None, err)


def test_waveform_estimates_close_to_truth(table2_refs):
    damped, undamped = table2_refs
    e = waveform_estimates(undamped, TABLE2.m_b, TABLE2.K_d)
    assert e["K_c"] == pytest.approx(TABLE2.K_c, rel=1e-3)
    assert e["m_a"] == pytest.approx(TABLE2.m_a, rel=1e-2)
    e = waveform_estimates(damped, TABLE2.m_b, TABLE2.K_d)
    assert e["K_c"] == pytest.approx(TABLE2.K_c, rel=1e-2)
    assert e["m_a"] == pytest.approx(TABLE2.m_a, rel=0.1)


def test_failure_reports_stage_and_ipopt_status(table2_refs):
    damped, _ = table2_refs
    res = identify(damped, _fixed(TABLE2), options=IdentifyOptions(max_iter=2))
    assert res.status == "failed" and res.prm is None
    assert "stage 2" in res.message and "Maximum_Iterations_Exceeded" in res.message


def test_input_validation(table2_refs):
    damped, _ = table2_refs
    with pytest.raises(InputError, match="fixed: missing"):
        identify(damped, {"m_b": 12.2})
    with pytest.raises(InputError, match="sigmas"):
        IdentifyOptions(sigmas=(1e-2, 1e-4)).validate()
    with pytest.raises(InputError, match="uniform"):
        Reference(damped.t ** 1.01, damped.y, -20.0, 100.0).validate()


def test_stage1_keeps_only_a_feasible_stationary_stall():
    # The rule that lets stage 1 keep an iterate IPOPT gave up on in its step computation:
    # feasible and stationary to rounding, nothing else (a real failure still fails).
    from panto_casadi.estimation.identify import _stalled_at_optimum

    def stats(status, pr, du):
        return {"return_status": status, "iterations": {"inf_pr": [1.0, pr], "inf_du": [1.0, du]}}

    assert _stalled_at_optimum(stats("Error_In_Step_Computation", 2e-14, 6e-6))
    assert not _stalled_at_optimum(stats("Error_In_Step_Computation", 1e-6, 6e-6))
    assert not _stalled_at_optimum(stats("Error_In_Step_Computation", 2e-14, 1e-2))
    assert not _stalled_at_optimum(stats("Restoration_Failed", 2e-14, 6e-6))
    assert not _stalled_at_optimum({"return_status": "Error_In_Step_Computation"})
