"""The project's pantographs behind the catenary's coupling interface, and the interaction
command end to end on a short, coarse catenary."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest
import yaml
from conftest import DSA150, ROOT, in_process
from prm_reference import TABLE2

from panto_casadi import interaction
from panto_casadi.catenary.coupling import LumpedChain
from panto_casadi.catenary.pantographs import PAMPantograph, PRMPantograph
from panto_casadi.models import steady
from panto_casadi.models.prm import PRMParams

PRM = PRMParams(**dataclasses.asdict(TABLE2))
CATENARY = ROOT / "configs" / "catenary_en50318.yaml"


def test_prm_at_its_static_force_stays_at_rest():
    p = PRMPantograph(PRM, 100.0)
    for _ in range(2000):
        assert abs(p.trial(100.0, 1e-3)) < 1e-15
        p.commit()
    assert p.frame_displacement == 0.0


def test_pam_at_its_static_force_stays_at_rest(dsa150_model):
    op = steady.solve(dsa150_model)
    p = PAMPantograph(dsa150_model, op)
    for _ in range(200):
        assert abs(p.trial(op.contact_force, 1e-3)) < 1e-9
        p.commit()
    assert abs(p.alpha1 - op.alpha1) < 1e-9


def test_frictionless_prm_agrees_with_an_independent_newmark_chain():
    # The same two-mass chain under the same force history, stepped by two different schemes
    # (the project's Gauss-Legendre PRM with the force held at its step mean, and the
    # catenary's Newmark LumpedChain): they agree to the schemes' second order.
    prm = PRM.replace(F_c=0.0)
    F0 = 100.0
    chain = LumpedChain([prm.m_b, prm.m_a], [1 / prm.K_d, 1 / prm.K_c], [prm.D_d, prm.D_c],
                        F0)
    errs = []
    for dt in (1e-3, 5e-4):
        a, b = PRMPantograph(prm, F0), LumpedChain([prm.m_b, prm.m_a], [1 / prm.K_d, 1 / prm.K_c],
                                                   [prm.D_d, prm.D_c], F0)
        za, zb = [], []
        for k in range(1, int(round(4.0 / dt)) + 1):
            F = F0 + 20 * np.sin(2 * np.pi * 6.0 * k * dt) + 10 * np.sin(2 * np.pi * 0.8 * k * dt)
            za.append(a.trial(F, dt))
            zb.append(b.trial(F, dt))
            a.commit()
            b.commit()
        za, zb = np.array(za), np.array(zb)
        errs.append(np.abs(za - zb).max() / np.ptp(zb))
    assert errs[0] < 1e-3 and errs[1] < errs[0] / 3, errs
    assert chain.static_force == F0


def _coarse_case(tmp_path, **numerics):
    data = yaml.safe_load(CATENARY.read_text())
    data["numerics"].update({"element_length": 2.0, "time_step": 2e-3, **numerics})
    data["catenary"]["n_spans"] = 3
    data["analysis"].update({"first_span": 2, "last_span": 2})
    data["validation"] = [dict(v, speed_kmh=v["speed_kmh"]) for v in data["validation"]]
    path = tmp_path / "coarse.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _cmd(*args):
    return subprocess.run([sys.executable, "-m", "panto_casadi.interaction", *map(str, args)],
                          capture_output=True, text=True, cwd=ROOT, timeout=600)


def test_reference_case_prints_ranges_and_writes_outputs(tmp_path):
    out = tmp_path / "out"
    p = _cmd(_coarse_case(tmp_path), "--speeds", "250", "--out", out, "--quiet")
    assert p.returncode == 0, p.stderr
    assert "EN 50318:2002 ranges" in p.stdout and "mean contact force [N]" in p.stdout
    r = json.loads((out / "interaction.json").read_text())
    (run,) = r["runs"]
    assert run["pantograph"] == "reference" and run["speed_kmh"] == 250
    assert set(run["stats"]) == {"mean_N", "std_N", "stat_max_N", "stat_min_N", "max_N",
                                 "min_N", "uplift_max_mm", "loss_percent"}
    # the mean of the contact force is the static uplift force (the pantograph does not rise
    # on average): 120 N, within the oscillation's residue over one span
    assert run["stats"]["mean_N"] == pytest.approx(120.0, rel=0.05)
    header = (out / "contact_force.csv").read_text().splitlines()[0]
    assert header == "pantograph,speed_kmh,x_m,t_s,force_N,force_filtered_N"
    for f in ("contact_force.png", "uplift.png", "spectrum.png"):
        assert (out / f).read_bytes()[:4] == b"\x89PNG"


def test_pam_and_prm_side_by_side(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "result.json").write_text(json.dumps({"status": "ok", "prm": PRM.__dict__}))
    p = _cmd(DSA150, "--catenary", _coarse_case(tmp_path), "--speeds", "100", "--out", out,
             "--quiet")
    assert p.returncode == 0, p.stderr
    assert "PAM" in p.stdout and "PRM - PAM" in p.stdout
    runs = json.loads((out / "interaction.json").read_text())["runs"]
    assert {r["pantograph"] for r in runs} == {"pam", "prm"}
    pam, prm = (next(r["stats"] for r in runs if r["pantograph"] == n) for n in ("pam", "prm"))
    # both carry the PAM's static contact force on average
    assert pam["mean_N"] == pytest.approx(prm["mean_N"], rel=0.02)


@pytest.mark.parametrize("args,message", [
    (lambda tmp: [DSA150, "--catenary", CATENARY, "--speeds", "100", "--out", tmp / "o"],
     "no identification result"),
    (lambda tmp: [DSA150, "--speeds", "100"], "--catenary: needed"),
    (lambda tmp: [CATENARY, "--speeds", "600"], "at or above the wave speed"),
    (lambda tmp: [CATENARY, "--speeds", "fast"], "--speeds: expected"),
    (lambda tmp: [CATENARY, "--spans", "2"], "--spans: need at least 3"),
])
def test_bad_input_is_one_line(tmp_path, capfd, args, message):
    code, _, err = in_process(capfd, interaction.main, *args(tmp_path))
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], err


def test_sweep_of_a_train_writes_csv_figure_and_assessment(tmp_path):
    # two pantographs 60 m apart on the short line, a two-speed sweep (the second above 70 %
    # of the contact wire's wave speed: one warning line), statistics per pantograph
    out = tmp_path / "out"
    chain = tmp_path / "result.json"
    chain.write_text(json.dumps({"status": "ok", "domain": "frequency", "chain": {
        "order": 3, "masses_kg": [7.1, 6.0, 5.8], "stiffness_N_per_m": [9400.0, 14000.0, 0.1],
        "damping_Ns_per_m": [9.8, 5.1, 0.5], "dry_friction_N": 0.0}}))
    p = _cmd(_coarse_case(tmp_path), "--speeds", "250:320:70", "--pantograph",
             "lead=reference@0", "--pantograph", f"trail={chain}@60", "--workers", "1",
             "--out", out)
    assert p.returncode == 0, p.stderr
    warnings = [ln for ln in p.stderr.splitlines() if ln.startswith("warning:")]
    assert len(warnings) == 1 and "320 km/h" in warnings[0]
    assert "about" in p.stderr and "s left" in p.stderr  # progress with the time left
    rows = (out / "sweep.csv").read_text().splitlines()
    assert rows[0].startswith("pantograph,speed_kmh,offset_m,mean_N,std_N")
    got = {(r.split(",")[0], float(r.split(",")[1])) for r in rows[1:]}
    assert got == {("lead", 250.0), ("trail", 250.0), ("lead", 320.0), ("trail", 320.0)}
    assert (out / "sweep.png").read_bytes()[:4] == b"\x89PNG"
    assert not (out / "contact_force.csv").exists()
    assert "Assessment (EN 50367 / TSI Energy, AC line)" in p.stdout
    assert "sigma_max = 0.3 F_m" in p.stdout  # the source of a limit is printed
    runs = json.loads((out / "interaction.json").read_text())["runs"]
    # at 250 km/h each pantograph carries its static force on average (120 N, both), within
    # the residue of the oscillation over the one-span section
    for r in runs:
        if r["speed_kmh"] == 250.0:
            assert r["stats"]["mean_N"] == pytest.approx(120.0, rel=0.06), r
    assert {r["offset_m"] for r in runs} == {0.0, 60.0}


@pytest.mark.parametrize("speeds,expected", [
    ("80:320:20", [80.0 + 20 * i for i in range(13)]), ("250,300", [250.0, 300.0]),
    ("100:100:5", [100.0])])
def test_parse_speeds(speeds, expected):
    from panto_casadi.cli import parse_speeds

    assert parse_speeds(speeds)[0] == expected


@pytest.mark.parametrize("args,message", [
    (["--speeds", "300:100:20"], "--speeds: need 0 < FROM <= TO"),
    (["--speeds", "a:b:c"], "--speeds: expected FROM:TO:STEP"),
    (["--pantograph", "lead"], "--pantograph: expected NAME=MODEL@OFFSET"),
    (["--pantograph", "a=reference@0", "--pantograph", "b=nofile.json@20"],
     "nofile.json: no such file"),
    (["--pantograph", "a=reference@0", "--pantograph", "b=reference@500"],
     "the last must cross the section"),
    (["--contact-stiffness", "-1"], "--contact-stiffness: must be > 0"),
    (["--speeds", "80:320:1e-9"], "at most 200 in a sweep"),
    (["--speeds", "80:inf:10"], "--speeds: need 0 < FROM <= TO"),
    # the output folder is checked before any pass (no progress line before the refusal)
    (["--speeds", "200", "--spans", "3", "--out", ROOT / "pyproject.toml"], "is a file"),
    # argparse's own refusals are one line too, as in every other command (not the usage)
    (["--out", ""], "error: argument --out: must name a folder, got an empty string (see "),
    (["--bogus"], "error: unrecognized arguments: --bogus (see "),
    (["--spans", "2.5"], "error: argument --spans: invalid int value: '2.5' (see "),
])
def test_bad_train_and_sweep_options_are_one_line(capfd, args, message):
    code, _, err = in_process(capfd, interaction.main, CATENARY, *args)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], err
