"""Trains of pantographs on the FE catenary: the single-pantograph pass kept bit for bit, each
pantograph's static force on a rigid flat wire, and the coupled contact solve of pantographs
close together against the assembled displacement."""

import dataclasses
import json

import numpy as np
import pytest
import yaml
from conftest import ROOT
from prm_reference import TABLE2

from panto_casadi.catenary import config as ccfg
from panto_casadi.catenary.assessment import assess
from panto_casadi.catenary.coupling import LumpedChain
from panto_casadi.catenary.model import build_model
from panto_casadi.catenary.pantographs import ChainPantograph, PRMPantograph
from panto_casadi.catenary.solver import (
    CatenaryStepper,
    StaticSolver,
    elasticity,
    simulate_train,
)
from panto_casadi.catenary.stats import statistics
from panto_casadi.errors import InputError
from panto_casadi.models.chain import Chain
from panto_casadi.models.prm import PRMParams
from panto_casadi.pipeline_interaction import build_pantograph, reference_train, run_interaction

CASE = ROOT / "configs" / "catenary_en50318.yaml"
RECORD = ROOT / "tests" / "data" / "single_pantograph_f84b069.json"
PRM = PRMParams(**dataclasses.asdict(TABLE2))


def _short(**catenary):
    d = yaml.safe_load(CASE.read_text())
    d["catenary"].update(n_spans=3, **catenary)
    d["numerics"].update(element_length=1.0, time_step=1e-3)
    d["analysis"].update(first_span=2, last_span=2)
    return d


def test_one_pantograph_train_is_the_single_pantograph_run_of_before():
    # the pass recorded with the single-pantograph solver (commit f84b069), slack droppers and
    # 174 steps without contact included, repeated by the train solver with one pantograph
    rec = json.loads(RECORD.read_text())["speeds"]["300.0"]
    case = ccfg.from_dict(_short())
    (r,) = simulate_train(case, [LumpedChain.from_config(case.pantograph)], 300.0)
    assert r.uplift_mask is None
    assert int(r.contact_lost.sum()) == rec["steps_without_contact"]
    assert np.abs(r.force - np.array(rec["force_N"])).max() <= 1e-9 * 120.0
    st = statistics(r)
    for k, v in rec["stats"].items():
        assert st[k] == pytest.approx(v, rel=1e-9, abs=1e-12), k


@pytest.mark.parametrize("compiled", [False, True])
def test_a_waiting_trailing_pantograph_leaves_the_leading_run_untouched(compiled):
    # The trailing pantograph waits at the first mast (pinned: it loads nothing) until the
    # train has moved 60 m: until then the leading pantograph's pass is, bit for bit, the
    # single pantograph's recorded before the solver took a list. After that the two interact
    # through the line (the implicit step couples every point, if only at 1e-17 of a metre
    # 50 m away at first; the contact-loss bounces of this run amplify any such difference).
    # Bit for bit against the single pantograph's run on this machine by the same loop (same
    # code, same inputs); against the run recorded on another machine within 1e-9 of the static
    # force, as the first test: another CPU's vector paths round the linear algebra differently
    # (1.2e-9 N here on an AVX-512 machine). The compiled loop, which rounds differently from
    # the Python loop (within 1e-7 N, tests/test_compiled_loop.py), is only compared with its
    # own single-pantograph run.
    rec = json.loads(RECORD.read_text())["speeds"]["300.0"]
    case = ccfg.from_dict(_short())
    lead, trail = simulate_train(case, [LumpedChain.from_config(case.pantograph),
                                        LumpedChain.from_config(case.pantograph)], 300.0,
                                 offsets=[0.0, 60.0], compiled=compiled)
    single = simulate_train(case, [LumpedChain.from_config(case.pantograph)], 300.0,
                            compiled=compiled)[0].force
    leaves = int(np.flatnonzero(trail.x > 0.0)[0])
    assert leaves == pytest.approx(60.0 / (300.0 / 3.6) / 1e-3, abs=1)
    assert np.array_equal(lead.force[:leaves + 1], single[:leaves + 1])
    if not compiled:
        recorded = np.array(rec["force_N"])[:leaves + 1]
        assert np.abs(lead.force[:leaves + 1] - recorded).max() <= 1e-9 * 120.0
    assert np.all(trail.force[:leaves] == 120.0)  # at rest, pressing with its static force
    assert trail.x[-1] == pytest.approx(120.0) and np.ptp(trail.force) > 50.0


def _rigid_flat(lam=1e6):
    """The reference line with every stiffness, tension and mass times ``lam`` and (almost) no
    gravity: flat (sag ~ g rho / T), its compliance 1/lam of the real line's."""
    d = _short(gravity=1e-6)
    c = d["catenary"]
    for w in ("contact_wire", "messenger_wire"):
        for k in ("linear_density", "tension", "bending_stiffness"):
            c[w][k] *= lam
    for k in ("stiffness", "linear_density", "clamp_mass_contact", "clamp_mass_messenger"):
        c["droppers"][k] *= lam
    c["messenger_support"]["stiffness"] *= lam
    c["steady_arm"]["mass"] *= lam
    c["steady_arm"]["stiffness"] *= lam
    d["numerics"].update(element_length=2.0, time_step=2e-3)
    d["contact"]["stiffness"] = 5e4
    return ccfg.from_dict(d)


def test_two_pantographs_on_a_rigid_flat_wire_each_keep_their_static_force():
    case = _rigid_flat()
    model = build_model(case.catenary, case.numerics.element_length)
    lead = LumpedChain([7.2, 15.0], [4200.0, 50.0], [10.0, 90.0], 120.0)
    trail = LumpedChain([7.2, 9.0, 15.0], [4200.0, 8000.0, 50.0], [10.0, 5.0, 90.0], 90.0)
    a, b = simulate_train(case, [lead, trail], 250.0, offsets=[0.0, 60.0], model=model)
    # the trailing pantograph waits at the first mast until the train has moved 60 m
    assert a.x[0] == b.x[0] == 0.0 and a.x[-1] == 180.0 and b.x[-1] == 120.0
    # the force moves by k_c times the wire's displacement; a static load F0 deflects this line
    # at most F0 e_max, a suddenly applied one at most twice that
    e_max = elasticity(model, np.linspace(1.0, 179.0, 60)).max()
    kc = case.contact.stiffness
    for r, F0 in ((a, 120.0), (b, 90.0)):
        bound = 2.0 * F0 * kc * e_max * 2.0  # both pantographs' loads on the line
        assert 0 < np.abs(r.force - F0).max() < bound, (np.abs(r.force - F0).max(), bound)
        assert bound < 2e-4 * F0  # a rigid wire: the static force to 0.02 %
    # the nearest-pantograph masks split every mast's time between the two
    assert np.array_equal(a.uplift_mask | b.uplift_mask, np.ones_like(a.uplift_mask))


def test_pantographs_close_together_satisfy_both_contact_laws_on_the_assembled_wire():
    # 0.3 m apart the step compliance between the contact points is not zero: the forces are
    # solved together. The wire displacement the solve predicts at each contact point must be
    # the one the full displacement vector has after the step, and each force its contact law.
    case = ccfg.from_dict(_short())
    model = build_model(case.catenary, case.numerics.element_length)
    kc = 5e4
    p = [LumpedChain([7.2, 15.0], [4200.0, 50.0], [10.0, 90.0], 120.0),
         LumpedChain([7.2, 15.0], [4200.0, 50.0], [10.0, 90.0], 100.0)]
    x = np.array([70.35, 70.05])  # both on the element 70..71 m
    stat = StaticSolver(model)
    load = stat.load_vector(x[0], 120.0) + stat.load_vector(x[1], 100.0)
    u, _, slack = stat.solve(load)
    st = CatenaryStepper(model, 1e-3)
    st.start(u, load=load, slack=slack)
    for q in p:
        q.start(q.static_force)
    _, dofs, N = model.contact_shapes(x)
    gap = np.array([0.004, 0.003])  # pushed into the wire: not the static state
    for i in range(2):
        st.enter(dofs[i], i)
    W01 = N[0] @ st._elements[1][1][dofs[0]] @ N[1]
    assert W01 > 0.1 * (N[0] @ st._elements[0][3] @ N[0])  # truly coupled
    F = np.array([120.0, 100.0])
    for _ in range(20):
        F, z, w = st.step(p, [N[0], N[1]], gap, kc, F)
        for i in range(2):
            assert w[i] == pytest.approx(N[i] @ st.u[dofs[i]], abs=1e-12)
            assert F[i] == pytest.approx(kc * max(0.0, gap[i] + z[i] - w[i]), abs=1e-6)
    assert st.uncoupled == 0



# --------------------------------------------------------------------------- pantograph kinds


def test_three_mass_chain_pantograph_agrees_with_an_independent_newmark_chain():
    # the identified chain's own scheme (Gauss-Legendre, force held at its step mean) against
    # the catenary's Newmark LumpedChain: two second-order schemes, one answer as dt shrinks
    chain = Chain(m=(7.12, 6.0, 5.8), k=(9430.0, 14100.0, 0.1), c=(10.0, 5.0, 0.5))
    errs = []
    for dt in (1e-3, 5e-4):
        a, b = ChainPantograph(chain, 120.0), LumpedChain(chain.m, chain.k, chain.c, 120.0)
        za, zb = [], []
        for k in range(1, int(round(3.0 / dt)) + 1):
            F = 120.0 + 20 * np.sin(2 * np.pi * 6.0 * k * dt) + 10 * np.sin(2 * np.pi * k * dt)
            za.append(a.trial(F, dt))
            zb.append(b.trial(F, dt))
            a.commit()
            b.commit()
        errs.append(np.abs(np.array(za) - np.array(zb)).max() / np.ptp(zb))
    assert errs[0] < 1e-3 and errs[1] < errs[0] / 3, errs


def test_result_json_chain_is_a_pantograph_at_rest_under_its_static_force(tmp_path):
    path = tmp_path / "result.json"
    path.write_text(json.dumps({"status": "ok", "domain": "frequency", "chain": {
        "order": 3, "masses_kg": [7.1, 6.0, 5.8], "stiffness_N_per_m": [9400.0, 14000.0, 0.1],
        "damping_Ns_per_m": [9.8, 5.1, 0.5], "dry_friction_N": 0.5}}))
    case = ccfg.from_dict(_short())
    p = build_pantograph(ccfg.TrainPantograph(name="t", result=path, static_force=110.0), case)
    assert isinstance(p, ChainPantograph) and p.n == 3 and p.static_force == 110.0
    for _ in range(500):
        assert abs(p.trial(110.0, 1e-3)) < 1e-12
        p.commit()
    # a PRM result.json gives the PRM
    path.write_text(json.dumps({"status": "ok", "prm": dataclasses.asdict(PRM)}))
    assert isinstance(build_pantograph(ccfg.TrainPantograph(name="t", result=path), case),
                      PRMPantograph)


@pytest.mark.parametrize("train,message", [
    ([{"name": "a", "chain": "REF", "result": "r.json"}], "exactly one of chain, result, pam"),
    ([{"name": "a", "offset": 10.0, "chain": "REF"}], "leading pantograph (offset 0)"),
    ([{"name": "a", "chain": "REF"}, {"name": "a", "offset": 5.0, "chain": "REF"}],
     "'a' is used twice"),
    ([{"name": "a", "chain": "REF"}, {"name": "b", "offset": 90.0, "chain": "REF"}],
     "the last must cross the section"),
    ([{"name": "a", "chain": "REF", "static_force": 100.0}], "only for a 'result' model"),
])
def test_bad_train_names_the_key(train, message):
    d = _short()
    for p in train:
        if p.get("chain") == "REF":
            p["chain"] = d["pantograph"]
    d["train"] = train
    with pytest.raises(InputError, match=message.replace("(", r"\(").replace(")", r"\)")):
        ccfg.from_dict(d)


def test_assessment_against_hand_computed_limits():
    crit = ccfg.AssessmentConfig()
    # at 300 km/h the AC target is 0.00097 * 300^2 + 70 = 157.3 N
    assert crit.target(300.0) == pytest.approx(157.3)
    st = {"mean_N": 150.0, "std_N": 47.0, "stat_min_N": 150.0 - 141.0, "uplift_max_mm": 121.0}
    rows = {r["key"]: r["pass"] for r in assess(st, 300.0, crit)}
    assert rows == {"mean": True, "sigma": True, "stat_min": True, "uplift": False}
    st.update(std_N=47.3, mean_N=141.0, stat_min_N=-0.9, uplift_max_mm=60.0)
    rows = {r["key"]: r["pass"] for r in assess(st, 300.0, crit)}
    assert rows == {"mean": False, "sigma": False, "stat_min": False, "uplift": True}


def test_wave_speed_warning_from_seventy_percent():
    cat = ccfg.from_dict(_short()).catenary
    c = cat.contact_wire.wave_speed() * 3.6  # the slower wire: sqrt(20000 / 1.35) m/s
    assert ccfg.wave_speed_warning(cat, 0.69 * c) is None
    w = ccfg.wave_speed_warning(cat, 0.71 * c)
    assert w.startswith("warning:") and "catenary.contact_wire" in w and "\n" not in w


def test_the_wave_speed_warning_comes_once_per_speed_in_a_sweep_of_several_trains():
    # two trains (as the PAM and its PRM side by side) at two speeds above 70 %: four passes,
    # two warnings, one per speed, in the speeds' order
    d = _short()
    d["numerics"].update(element_length=2.0, time_step=2e-3)
    case = ccfg.from_dict(d)
    c = case.catenary.contact_wire.wave_speed() * 3.6
    speeds = [round(0.71 * c), round(0.73 * c)]
    said = []
    res = run_interaction(case, speeds, trains=[reference_train(case)] * 2, sweep=True,
                          workers=1, warn=said.append)
    assert len(res.runs) == 4
    assert said == [ccfg.wave_speed_warning(case.catenary, v) for v in speeds]
    assert all(w is not None and f"{v:g} km/h" in w for w, v in zip(said, speeds))
    assert list(res.warnings) == said


def test_sweep_on_two_workers_gives_the_serial_numbers():
    # the pool path returns the passes of the in-process path, bit for bit and in order
    d = _short()
    d["numerics"].update(element_length=2.0, time_step=2e-3)
    case = ccfg.from_dict(d)
    serial = run_interaction(case, [280.0, 300.0], sweep=True, workers=1)
    pooled = run_interaction(case, [280.0, 300.0], sweep=True, workers=2)
    assert pooled.workers == 2 and serial.workers == 1
    assert [(r.name, r.speed_kmh) for r in pooled.runs] == [("reference", 280.0),
                                                              ("reference", 300.0)]
    assert [r.stats for r in pooled.runs] == [r.stats for r in serial.runs]
    assert all(r.result is None for r in pooled.runs)  # a sweep keeps statistics only
