"""The compiled interaction loop (catenary/interaction_loop.c with generated pantograph steps)
against the Python loop it replaces, which stays the reference: the lumped chain, the PRM and
the PAM on a short line, slack droppers and loss of contact included; two contact points
against one (two half pantographs at one point are one pantograph with twice the penalty
stiffness); and the fallbacks."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from prm_reference import TABLE2
from test_catenary import _short_case

from panto_casadi.catenary import compiled_loop, solver
from panto_casadi.catenary.coupling import LumpedChain
from panto_casadi.catenary.model import build_model
from panto_casadi.catenary.newmark import BandedCholesky
from panto_casadi.catenary.pantographs import (
    ActuatedPRMPantograph,
    ChainPantograph,
    PAMPantograph,
    PRMPantograph,
)
from panto_casadi.catenary.solver import CatenaryStepper, StaticSolver, simulate, simulate_train
from panto_casadi.catenary.stats import STAT_KEYS, statistics
from panto_casadi.errors import SolverError
from panto_casadi.models import steady
from panto_casadi.models.chain import Chain
from panto_casadi.models.prm import PRMParams

pytestmark = pytest.mark.skipif(not compiled_loop.available(), reason="no C compiler")

PRM = PRMParams(**dataclasses.asdict(TABLE2))


@pytest.fixture(scope="module")
def line():
    case = _short_case(n_spans=2, h=1.0, dt=8e-4)
    return case, build_model(case.catenary, case.numerics.element_length)


def _both(case, model, make, speed, **kw):
    runs = {}
    for c in (False, True):
        p = make()
        runs[c] = (simulate(case, p, speed, model=model, compiled=c, **kw), p)
    (ref, p_ref), (cmp, p_cmp) = runs[False], runs[True]
    assert not ref.diagnostics["compiled"] and cmp.diagnostics["compiled"]
    return ref, cmp, p_ref, p_cmp


def _same(ref, cmp, force_tol, disp_tol):
    assert np.abs(cmp.force - ref.force).max() <= force_tol
    for k in ("panhead", "wire", "uplift"):
        assert np.abs(getattr(cmp, k) - getattr(ref, k)).max() <= disp_tol, k
    # The number of slack droppers at each step, not bit for bit: the two loops are different
    # code (the C loop's sums against SciPy's sparse LU and the BLAS kernels OpenBLAS picks for
    # the CPU), so a dropper on its slack threshold to within rounding may be slack in one and
    # taut in the other for a step (its tension there is ~0, so the forces above still agree).
    # At most one dropper, in at most 0.2 % of the steps (none on the machines run so far).
    diff = np.abs(cmp.slack.astype(int) - ref.slack.astype(int))
    assert diff.max(initial=0) <= 1 and np.count_nonzero(diff) <= max(1, 0.002 * diff.size)
    assert cmp.diagnostics["unsettled_steps"] == ref.diagnostics["unsettled_steps"]
    s_ref, s_cmp = statistics(ref), statistics(cmp)
    for k in STAT_KEYS:
        assert s_cmp[k] == pytest.approx(s_ref[k], rel=1e-3, abs=1e-9), k


def test_lumped_chain_equals_the_python_loop(line):
    case, model = line
    ref, cmp, p_ref, p_cmp = _both(case, model, lambda: LumpedChain.from_config(
        case.pantograph), 300.0)
    # the run exercises every branch: slack droppers and loss of contact
    assert ref.slack.max() > 0 and ref.contact_lost.any()
    _same(ref, cmp, 1e-6, 1e-10)
    # the state (y, v, a: accelerations up to ~1e3 m/s^2) is handed back
    assert np.allclose(p_cmp.state, p_ref.state, rtol=1e-9, atol=1e-12)


def test_every_build_of_the_kernels_equals_the_python_loop_and_the_others(line, monkeypatch):
    # the loop's kernels are built per instruction set (AVX-512, AVX2, SSE2 on x86-64 Linux:
    # 8-, 4- and 2-wide vectors); each one this processor runs is held to the Python loop, and
    # their runs are the same bit for bit (each lane does the same operations in the same order)
    case, model = line
    ref = simulate(case, LumpedChain.from_config(case.pantograph), 300.0, model=model,
                   compiled=False)
    runs = []
    for build in compiled_loop.loop_builds():
        monkeypatch.setattr(compiled_loop, "_LEVEL", build)
        cmp = simulate(case, LumpedChain.from_config(case.pantograph), 300.0, model=model,
                       compiled=True)
        assert cmp.diagnostics["compiled"]
        _same(ref, cmp, 1e-6, 1e-10)
        runs.append(cmp)
    for cmp in runs[1:]:
        for k in ("force", "panhead", "wire", "uplift", "slack"):
            assert np.array_equal(getattr(cmp, k), getattr(runs[0], k)), k


def test_the_builds_of_the_kernels_are_the_ones_this_processor_runs():
    builds = compiled_loop.loop_builds()
    assert builds == [""] or (builds[-1] == "_v1" and set(builds) <= {"_v4", "_v3", "_v1"})


def test_prm_equals_the_python_loop(line):
    case, model = line
    ref, cmp, p_ref, p_cmp = _both(case, model, lambda: PRMPantograph(PRM, 120.0), 300.0,
                                   x_end=70.0)
    assert ref.slack.max() > 0
    _same(ref, cmp, 1e-6, 1e-10)
    assert p_cmp.frame_displacement == pytest.approx(p_ref.frame_displacement, abs=1e-10)


def test_pam_equals_the_python_loop(line, dsa150_model):
    case, model = line
    op = steady.solve(dsa150_model)
    ref, cmp, p_ref, p_cmp = _both(case, model, lambda: PAMPantograph(dsa150_model, op), 160.0,
                                   x_end=12.0)
    _same(ref, cmp, 1e-5, 1e-10)
    assert p_cmp.alpha1 == pytest.approx(p_ref.alpha1, abs=1e-10)


def test_a_train_of_two_equals_the_python_loop(line):
    # a PRM leading and an identified three-mass chain 60 m behind: per-pantograph results of
    # the train solver's Python loop and of the C loop's Gauss-Seidel over the two points
    case, model = line
    chain = Chain(m=(7.12, 6.0, 5.8), k=(9430.0, 14100.0, 0.1), c=(10.0, 5.0, 0.5))
    runs = {}
    for c in (False, True):
        runs[c] = simulate_train(case, [PRMPantograph(PRM, 120.0), ChainPantograph(chain, 90.0)],
                                 250.0, offsets=[0.0, 60.0], model=model, compiled=c)
    for ref, cmp in zip(runs[False], runs[True]):
        assert cmp.diagnostics["compiled"] and not ref.diagnostics["compiled"]
        _same(ref, cmp, 1e-6, 1e-10)
    assert runs[True][1].force.max() > 1.2 * 90.0  # the trailing one rides a moving wire


def _loop(case, model, chains, kc, speed, x_end):
    """The compiled loop for len(chains) contact points all at the moving abscissa."""
    dt = case.numerics.time_step
    v = speed / 3.6
    n_steps = int(np.ceil(x_end / (v * dt)))
    xs = np.minimum(v * dt * np.arange(n_steps + 1), case.catenary.length)
    elem, dofs, N = model.contact_shapes(xs)
    N = np.where(dofs >= 0, N, 0.0)
    dofs = np.where(dofs >= 0, dofs, 0)
    F0 = sum(c.static_force for c in chains)
    stat = StaticSolver(model)
    load = stat.load_vector(xs[0], F0)
    u, _, slack = stat.solve(load)
    w_start = float(N[0] @ u[dofs[0]])
    stepper = CatenaryStepper(model, dt, case.numerics.max_slack_iterations)
    stepper.start(u, load=load, slack=slack)
    P = len(chains)
    gap0 = [model.static_height(xs[0]) + w_start + c.static_force / kc
            - model.static_height(xs) for c in chains]
    trials = [c.compiled_trial(dt) for c in chains]
    sup = np.where(model.support_cw >= 0, model.support_cw, 0)
    loop = compiled_loop.CompiledLoop(
        stepper, trials, np.repeat(elem[:, None], P, 1), np.repeat(dofs[:, None], P, 1),
        np.repeat(N[:, None], P, 1), np.column_stack(gap0), kc, sup,
        [c.static_force for c in chains])
    loop.run(1, n_steps + 1)
    return loop


def test_two_half_pantographs_at_one_point_are_one_with_twice_the_stiffness(line):
    case, model = line
    cfg = case.pantograph
    kc = case.contact.stiffness

    def chain(f):
        return LumpedChain([f * m for m in cfg.masses], [f * k for k in cfg.stiffnesses],
                           [f * c for c in cfg.dampers], f * cfg.static_force)

    one = _loop(case, model, [chain(1.0)], 2 * kc, 300.0, 60.0)
    two = _loop(case, model, [chain(0.5), chain(0.5)], kc, 300.0, 60.0)
    assert one.force[:, 0].max() > 1.2 * cfg.static_force  # a real dynamic run
    assert np.abs(two.force.sum(axis=1) - one.force[:, 0]).max() < 1e-6
    assert np.abs(two.force[:, 0] - two.force[:, 1]).max() < 1e-6
    assert np.abs(two.panhead[:, 0] - one.panhead[:, 0]).max() < 1e-10
    assert np.abs(two.uplift - one.uplift).max() < 1e-10


def test_an_actuated_pantograph_keeps_the_python_loop(line):
    case, model = line
    r = simulate(case, ActuatedPRMPantograph(PRM, 120.0), 300.0, model=model, x_end=5.0)
    assert not r.diagnostics["compiled"]
    with pytest.raises(SolverError, match="has no compiled step"):
        simulate(case, ActuatedPRMPantograph(PRM, 120.0), 300.0, model=model, x_end=5.0,
                 compiled=True)


def _banded_spd(n, kb, seed):
    """A random symmetric positive definite matrix of half-bandwidth kb (diagonally dominant,
    a mass-like diagonal far above the off-diagonal terms, as K_eff is)."""
    rng = np.random.default_rng(seed)
    A = sp.diags([rng.standard_normal(n - o) for o in range(1, kb + 1)],
                 list(range(1, kb + 1)), shape=(n, n))
    A = A + A.T
    dominance = np.asarray(abs(A).sum(axis=1)).ravel()
    return (A + sp.diags(dominance + 1.0 + rng.random(n))).tocsr()


@pytest.mark.parametrize("kb", [1, 3, 5, 8, 11, 20])
def test_the_blocked_solve_equals_a_direct_solve(kb, monkeypatch):
    # the C loop's solve by blocks (one vector per block for kb <= 8, several beyond) against
    # scipy's sparse LU, for one right-hand side and for unit vectors with the nonzero range
    # in every build of the kernels this processor runs, the same bit for bit
    n = 203  # not a multiple of the block size: the padding is exercised
    K = _banded_spd(n, kb, kb)
    b = np.random.default_rng(1).standard_normal(n)
    results = []
    for build in compiled_loop.loop_builds():
        monkeypatch.setattr(compiled_loop, "_LEVEL", build)
        solver = compiled_loop.BlockSolve(BandedCholesky(K))
        assert solver.bs >= kb and solver.bs % 8 == 0
        ref = spla.spsolve(K.tocsc(), b)
        x = solver.solve(b)
        assert np.abs(x - ref).max() <= 1e-13 * np.abs(ref).max()
        out = [x]
        for j in (0, 7, 100, n - 1):
            col, lo, hi = solver.column(j)
            e = np.zeros(n)
            e[j] = 1.0
            ref = spla.spsolve(K.tocsc(), e)
            assert np.abs(col - ref).max() <= 1e-13 * np.abs(ref).max()
            assert 0 <= lo <= j < hi and not col[:lo].any() and not col[hi:].any()
            assert np.all(np.abs(ref[:lo]) < 1e-290) and np.all(np.abs(ref[hi:]) < 1e-290)
            out += [col, np.array([lo, hi])]
        results.append(out)
    for out in results[1:]:
        assert all(np.array_equal(a, b) for a, b in zip(out, results[0]))


def test_a_band_wider_than_the_blocks_is_refused():
    K = _banded_spd(80, compiled_loop.BLOCK_MAX + 1, 0)
    with pytest.raises(SolverError, match="wider than"):
        compiled_loop.BlockSolve(BandedCholesky(K))


def test_the_general_damping_path_equals_the_python_loop(line, monkeypatch):
    # the loop's product M p + C q for a damping that is not Rayleigh's (the catenary's is:
    # its C = alpha M + beta K lets the loop take M alone); forced here on the same line
    case, model = line
    monkeypatch.setattr(compiled_loop, "_is_rayleigh", lambda *a: False)
    ref, cmp, _, _ = _both(case, model, lambda: LumpedChain.from_config(case.pantograph), 300.0,
                           x_end=60.0)
    assert ref.slack.max() > 0
    _same(ref, cmp, 1e-6, 1e-10)


def test_a_band_too_wide_for_the_blocks_keeps_the_python_loop(line, monkeypatch):
    case, model = line
    monkeypatch.setattr(solver, "block_size", lambda kb: None)
    r = simulate(case, LumpedChain.from_config(case.pantograph), 300.0, model=model, x_end=5.0)
    assert not r.diagnostics["compiled"]
    with pytest.raises(SolverError, match="wider than"):
        simulate(case, LumpedChain.from_config(case.pantograph), 300.0, model=model, x_end=5.0,
                 compiled=True)
