"""The fast paths of issue #11 compute what the plain paths compute: the chord Newton step and
the exact one, the compiled PRM simulation and CasADi's virtual machine, the side-by-side PAM
steps and the single ones, the polish's Jacobian and the intervals' own. Deterministic, no
timing (the speed is measured by benchmarks/bench_identify.py)."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest
from prm_reference import TABLE2, simulate_step

from panto_casadi.analysis.uncertainty import uncertainty
from panto_casadi.estimation.polish import polish, polish_fit, residual_jacobian
from panto_casadi.estimation.reference import Reference
from panto_casadi.models import pam, steady
from panto_casadi.models.prm import F_ext_eq15, PRMParams, y2_static_eq15
from panto_casadi.simulation import pam_step
from panto_casadi.simulation.friction import build_simulator, build_step
from panto_casadi.simulation.prm_step import prm_advance, prm_transition, simulate_y1

TRUE = PRMParams(**dataclasses.asdict(TABLE2))


@pytest.fixture(scope="module")
def ref():
    t, y, _ = simulate_step(TABLE2, -20.0, 100.0, 6.0, 1e-3)
    rng = np.random.default_rng(3)
    return Reference(t, y + rng.normal(0.0, 2e-4, y.size), -20.0, 100.0)


def test_chord_newton_step_equals_the_exact_one():
    # A pendulum with dry friction in its joint and a spring-mass with a nonlinear spring:
    # the frozen smooth Jacobian must converge to the same step as full Newton.
    q, v, u = ca.SX.sym("q", 2), ca.SX.sym("v", 2), ca.SX.sym("u", 1)
    M = ca.vertcat(ca.horzcat(2.0 + ca.cos(q[1]), 0.3), ca.horzcat(0.3, 1.0))
    F = ca.vertcat(-9.81 * ca.sin(q[0]) - 0.1 * v[0], -40 * q[1] - 30 * q[1] ** 3 + u[0])
    mu = ca.vertcat(0.8, 0.3 + 0.1 * q[1] ** 2)
    sims = [build_simulator(build_step(q, v, u, M, F, mu, chord=c), 3000) for c in (True, False)]
    a, b = ([np.asarray(o) for o in s([0.6, 0.2], [0, 0], [0, 0], [5.0], 1e-3)] for s in sims)
    assert np.ptp(a[0][0]) > 0.1 and np.max(a[3]) < 1e-9  # it moves and converges
    for x, y in zip(a[:3], b[:3]):
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-12)


def test_compiled_prm_simulation_equals_the_virtual_machine():
    # The chunked, compiled simulation against prm_advance mapped step by step in CasADi's VM.
    sets = [TRUE, TRUE.replace(m_a=9.0, F_c=1.2), TRUE.replace(D_c=0.0, F_c=0.0)]
    n, h = 1234, 1e-3  # not a multiple of the chunk
    t = np.arange(n + 1) * h
    got = simulate_y1(sets, 100.0, -20.0, t, dt=h)
    run = prm_advance().mapaccum("sim", n, [0], [0])
    for p, y in zip(sets, got):
        tr = prm_transition()(p=p.as_vector(), h=h)
        x0 = [0.0, y2_static_eq15(p.m_b, p.K_d, 100.0), 0.0, 0.0]
        u = [F_ext_eq15(p.m_a, p.m_b, 100.0), 80.0]
        X = np.asarray(run(x0, u, tr["Phi"], tr["Gamma"], p.F_c, h))
        # To rounding, not bit for bit: generated C compiled by the system's gcc against
        # CasADi's virtual machine is two code paths that agree exactly only while the compiler
        # keeps every operation as written (on x86-64 at -O2 it does; where it contracts
        # a * b + c into one fused multiply-add, e.g. aarch64, the last bits move).
        np.testing.assert_allclose(y, np.concatenate([[0.0], X[0]]), rtol=0,
                                   atol=1e-12 * np.ptp(y))


def test_damped_and_undamped_side_by_side_equal_the_single_runs(dsa150):
    model = pam.build(dsa150.pam)
    op = steady.solve(model)
    both = pam_step.simulate_both(model, op, -20.0, 2.0, 1e-3)
    for undamped, r in zip((False, True), both):
        one = pam_step.simulate(model, op, -20.0, 2.0, 1e-3, undamped=undamped)
        assert r.undamped == undamped
        np.testing.assert_array_equal(r.y5, one.y5)
        np.testing.assert_array_equal(r.alpha1_dot, one.alpha1_dot)
    assert np.ptp(both[0].y5 - both[1].y5) > 1e-4  # the variants differ


def test_polish_leaves_the_jacobian_the_intervals_compute(ref):
    start = TRUE.replace(m_a=TRUE.m_a * 1.01, D_c=TRUE.D_c * 1.1)
    out = polish_fit(start, ref, dt=1e-3, steps=3)
    assert out.steps >= 1
    assert (out.prm, out.steps) == polish(start, ref, dt=1e-3, steps=3)
    y, J = residual_jacobian(out.prm, ref, 1e-3)
    np.testing.assert_array_equal(out.y_fit, y)
    np.testing.assert_array_equal(out.jacobian, J)
    given = uncertainty(out.prm, ref, jacobian=(out.y_fit, out.jacobian))
    own = uncertainty(out.prm, ref)
    np.testing.assert_array_equal(given.ci95, own.ci95)
    np.testing.assert_array_equal(given.std_hac, own.std_hac)


def test_csv_writer_writes_what_the_csv_module_writes(tmp_path):
    # fileio.write_csv formats each row with %r over Python floats; the reference is the csv
    # module over repr strings, as before #20 (shortest repr, nan, inf, -0.0, ints as floats).
    import csv
    import io

    from panto_casadi import fileio

    rng = np.random.default_rng(5)
    cols = [rng.standard_normal(300) * 10.0 ** k for k in (-9, 0, 7)]
    cols[0][3], cols[1][4], cols[2][5] = np.nan, -np.inf, -0.0
    cols.append(np.arange(300))  # integers, written as floats
    header = ["t", "a b", "c,d", "e"]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for row in zip(*cols):
        w.writerow([repr(float(x)) for x in row])
    fileio.write_csv(tmp_path / "x.csv", header, cols)
    assert (tmp_path / "x.csv").read_text() == buf.getvalue()
    fileio.write_csv(tmp_path / "one.csv", ["y"], [np.array([0.1, 2.0])])
    assert (tmp_path / "one.csv").read_text() == "y\n0.1\n2.0\n"


def test_the_identify_command_imports_no_scipy_matplotlib_dask_or_fmpy():
    # Importing the main job's module must not pay for libraries only some paths need
    # (scipy.special alone is ~0.25 s): they are imported where they are used.
    import subprocess
    import sys

    code = ("import sys, panto_casadi.identify; print(sorted({m.split('.')[0] for m in "
            "sys.modules} & {'scipy', 'matplotlib', 'dask', 'distributed', 'fmpy'}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "[]"
