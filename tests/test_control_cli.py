"""The control command end to end on a short, coarse catenary, its bad-input paths, and the
README's embedding example compiled against the generated controller."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys

import pytest
import yaml
from conftest import DSA150, ROOT, in_process
from prm_reference import TABLE2

from panto_casadi import config, control, pipeline
from panto_casadi.catenary.stats import STAT_KEYS
from panto_casadi.codegen.c_export import STRICT_FLAGS
from panto_casadi.compiled import compiler
from panto_casadi.controller import guards
from panto_casadi.errors import InputError
from panto_casadi.models.chain import Chain
from panto_casadi.models.prm import PRMParams

CATENARY = ROOT / "configs" / "catenary_en50318.yaml"
DSA380 = ROOT / "configs" / "dsa380_frf.yaml"
#: A three-mass chain result as identify writes it for configs/dsa380_frf.yaml (no "prm").
CHAIN3 = {"status": "ok", "domain": "frequency",
          "chain": {"order": 3, "masses_kg": [7.12, 6.0, 5.8],
                    "stiffness_N_per_m": [9430.0, 14100.0, 0.1],
                    "damping_Ns_per_m": [10.0, 5.0, 0.5], "dry_friction_N": 0.0}}
needs_cc = pytest.mark.skipif(compiler() is None, reason="no C compiler")


def _cmd(*args):
    return subprocess.run([sys.executable, "-m", "panto_casadi.control", *map(str, args)],
                          capture_output=True, text=True, cwd=ROOT, timeout=600)


def _coarse_case(tmp_path):
    data = yaml.safe_load(CATENARY.read_text())
    data["numerics"].update({"element_length": 2.0, "time_step": 2e-3})
    data["catenary"]["n_spans"] = 3
    data["analysis"].update({"first_span": 2, "last_span": 2})
    path = tmp_path / "coarse.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _out_with_result(tmp_path, result=None):
    out = tmp_path / "out"
    out.mkdir()
    result = {"status": "ok", "prm": TABLE2.__dict__} if result is None else result
    (out / "result.json").write_text(json.dumps(result))
    return out


@pytest.fixture(scope="module")
def closed_loop_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("control")
    out = _out_with_result(tmp)
    p = _cmd(DSA150, "--catenary", _coarse_case(tmp), "--speed", "160", "--out", out,
             "--quiet")
    return p, out


@needs_cc
def test_command_writes_the_controller_and_the_passive_active_table(closed_loop_run):
    p, out = closed_loop_run
    assert p.returncode == 0, p.stderr
    assert "passive -> active" in p.stdout and "reference pantograph" in p.stdout
    for f in ("c/controller.c", "c/controller.h", "c/ctrl_law.c", "c/ctrl_law.h", "c/prm.c",
              "c/prm.h", "c/prm_params.h",
              "libcontroller.so", "reference/c/controller.c", "reference/libcontroller.so",
              "control.json", "control_runs.csv", "result.json"):
        assert (out / f).is_file(), f
    for f in ("control_force.png", "control_actuator.png", "control_spectrum.png"):
        assert (out / f).read_bytes()[:4] == b"\x89PNG"
    r = json.loads((out / "control.json").read_text())
    assert {(e["plant"], e["actuator"], e["speed_kmh"]) for e in r["runs"]} == {
        ("pam", "frame", 160), ("reference", "frame", 300), ("reference", "panhead", 300)}
    assert [s["speed_kmh"] for s in r["sensitivity"]] == [160]
    for e in r["runs"]:
        assert set(e["passive"]) == set(e["active"]) == set(STAT_KEYS)
        lim, rate = (100.0, 2500.0) if e["actuator"] == "frame" else (60.0, 20000.0)
        assert 0 < e["u_max_N"] <= lim and 0 < e["du_max_N_per_s"] <= rate * (1 + 1e-9)
        assert e["u_max_pass_N"] <= lim and e["du_max_pass_N_per_s"] <= rate * (1 + 1e-9)
    pam = next(e for e in r["runs"] if e["plant"] == "pam")
    # integral action: the mean contact force stays at the static force
    assert pam["active"]["mean_N"] == pytest.approx(pam["passive"]["mean_N"], rel=0.05)
    assert pam["active"]["std_N"] < pam["passive"]["std_N"]
    assert 0 < r["ctrl_step_ns"] < 2000
    assert r["design"]["stability"]["worst_spectral_radius_pm20"] < 1.0
    # the frame actuator's design model has the contact wire's point impedance 2 sqrt(T rho)
    wire = yaml.safe_load(CATENARY.read_text())["catenary"]["contact_wire"]
    c_w = 2.0 * math.sqrt(wire["tension"] * wire["linear_density"])
    assert r["catenary"]["wire_impedance_Ns_per_m"] == pytest.approx(c_w, rel=1e-12)
    assert r["design"]["wire_damping_Ns_per_m"] == pytest.approx(c_w, rel=1e-12)
    assert r["reference_design"]["wire_damping_Ns_per_m"] == pytest.approx(c_w, rel=1e-12)
    manifest = json.loads((out / "manifest.json").read_text())
    assert "control" in manifest["runs"]


@needs_cc
def test_the_controllers_prm_is_the_exports(closed_loop_run, tmp_path):
    """The PRM's C beside the controller is the export's artefact (codegen.export), not a
    second writer's: the same files as the export command gives for the config and PRM."""
    p, out = closed_loop_run
    assert p.returncode == 0, p.stderr
    exported = pipeline.export(config.load(DSA150), PRMParams(**TABLE2.__dict__),
                               tmp_path / "export")
    names = {f.relative_to(tmp_path / "export").as_posix() for f in exported}
    assert {"c/prm.c", "c/prm_params.h", "c/pam.c", "libpanto_models.so",
            "prm_step.casadi"} <= names
    for name in names - {"libpanto_models.so"}:
        assert (out / name).read_bytes() == (tmp_path / "export" / name).read_bytes(), name
    assert (out / "libpanto_models.so").is_file()
    for sub in ("reference", "reference_panhead"):
        for name in ("c/prm.c", "c/prm_params.h", "libpanto_models.so", "prm_step.casadi"):
            assert (out / sub / name).is_file(), f"{sub}/{name}"
    assert not (out / "reference" / "c" / "pam.c").exists()  # a lumped chain: no PAM


@needs_cc
def test_the_readme_embedding_example_compiles_and_runs(closed_loop_run, tmp_path):
    _, out = closed_loop_run
    readme = (ROOT / "README.md").read_text()
    section = readme.split("## Active pantograph control", 1)[1]
    code = re.search(r"```c\n(.*?)```", section, re.S).group(1)
    src = tmp_path / "main.c"
    src.write_text(code)
    exe = tmp_path / "main"
    c = out / "c"
    cc = subprocess.run([compiler(), "-O2", *STRICT_FLAGS, f"-I{c}", str(src),
                         str(c / "controller.c"), str(c / "ctrl_law.c"), "-o", str(exe), "-lm"],
                        capture_output=True, text=True)
    assert cc.returncode == 0, cc.stderr
    run = subprocess.run([str(exe)], capture_output=True, text=True, timeout=10)
    assert run.returncode == 0 and run.stdout.startswith("u = "), run.stdout + run.stderr
    assert abs(float(run.stdout.split()[2])) <= 100.0


@needs_cc
def test_without_a_catenary_the_command_designs_and_generates_only(tmp_path):
    out = _out_with_result(tmp_path)
    p = _cmd(DSA150, "--out", out, "--quiet", "--delay", "0.003")
    assert p.returncode == 0, p.stderr
    r = json.loads((out / "control.json").read_text())
    assert r["runs"] == [] and r["design"]["delay_samples"] == 3
    assert r["design"]["wire_damping_Ns_per_m"] == 0.0  # no line given: a spring alone
    assert "#define CTRL_DELAY_STEPS 3" in (out / "c" / "controller.h").read_text()


@needs_cc
def test_a_three_mass_chain_result_is_the_design_model_and_the_plant(tmp_path):
    """A frequency-response result (a three-mass chain, no PRM): the controller is designed on
    the chain, checked over its 2^9 corners +-20 %, and closed around the chain itself (with
    the static force of the case's pantograph) on the coarse line."""
    out = _out_with_result(tmp_path, CHAIN3)
    p = _cmd(DSA380, "--catenary", _coarse_case(tmp_path), "--speed", "160",
             "--reference-speed", "0", "--out", out, "--quiet")
    assert p.returncode == 0, p.stderr
    assert "3-mass chain" in p.stdout
    r = json.loads((out / "control.json").read_text())
    d = r["design"]
    assert d["chain"]["masses_kg"] == [7.12, 6.0, 5.8] and "prm" not in d
    assert d["stability"]["corners"] == 512
    assert d["stability"]["worst_spectral_radius_pm20"] < 1.0
    assert "#define CTRL_N_X 6" in (out / "c" / "controller.h").read_text()
    # beside it the chain's export, as python -m panto_casadi.export writes it
    assert "CHAIN_N 3" in (out / "c" / "chain_params.h").read_text()
    assert not (out / "c" / "prm.c").exists()
    (run,) = r["runs"]
    assert (run["plant"], run["actuator"], run["speed_kmh"]) == ("chain", "frame", 160)
    assert run["active"]["std_N"] < 0.8 * run["passive"]["std_N"]
    assert 0 < run["u_max_N"] <= 100.0
    assert r["sensitivity"][0]["corners"] == 1024


@pytest.mark.parametrize("args,message", [
    (lambda tmp: [DSA380, "--out", _out_with_result(tmp, CHAIN3)],
     "no static contact force"),
    (lambda tmp: [DSA150, "--out", _out_with_result(tmp), "--static-force", "120"],
     "--static-force: "),
    (lambda tmp: [DSA380, "--out", _out_with_result(tmp, CHAIN3), "--static-force", "-5"],
     "--static-force: must be a finite number > 0"),
])
def test_a_chain_without_a_static_force_is_refused_in_one_line(tmp_path, capfd, args, message):
    code, _, err = in_process(capfd, control.main, *args(tmp_path))
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], err


@pytest.mark.parametrize("args,message", [
    (lambda tmp: [DSA150, "--out", tmp / "none"], "no identification result"),
    (lambda tmp: [DSA150, "--out", _out_with_result(tmp), "--speed", "100"],
     "--speed: needs --catenary"),
    (lambda tmp: [DSA150, "--out", _out_with_result(tmp), "--lag", "-1"], "--lag: must be >= 0"),
    (lambda tmp: [DSA150, "--out", _out_with_result(tmp), "--span-harmonics", "-1"],
     "--span-harmonics: must be >= 0"),
    (lambda tmp: [DSA150, "--out", _out_with_result(tmp), "--span-harmonics", "25"],
     "--span-harmonics: must be a whole number from 0 to 24"),
    (lambda tmp: [DSA150, "--out", _out_with_result(tmp), "--span-harmonics", "1", "--law",
                  "harmonic"], "--span-harmonics: only with --law lqr"),
    (lambda tmp: [DSA150, "--out", _out_with_result(tmp), "--span-mode", "both"],
     "--span-mode"),
    (lambda tmp: [DSA150, "--out", _out_with_result(tmp), "--span-mode", "cancel", "--law",
                  "harmonic"], "--span-mode: only with --law lqr"),
    (lambda tmp: [DSA150, "--out", _out_with_result(tmp), "--span-mode", "cancel",
                  "--span-harmonics", "0"], "--span-mode: has no effect with --span-harmonics 0"),
    (lambda tmp: [DSA150, "--out", _out_with_result(tmp), "--catenary", CATENARY, "--speed",
                  "fast"], "--speed"),
    (lambda tmp: [DSA150, "--out", _out_with_result(tmp), "--catenary", CATENARY, "--speed",
                  "900"], "at or above the wave speed"),
    # 0 is allowed (no reference run), so the message must not say "> 0" alone
    (lambda tmp: [DSA150, "--out", _out_with_result(tmp), "--catenary", CATENARY, "--speed",
                  "100", "--reference-speed", "-1"],
     "--reference-speed: must be > 0 km/h, or 0 for no reference run, got -1"),
])
def test_bad_input_is_one_line(tmp_path, capfd, args, message):
    code, _, err = in_process(capfd, control.main, *args(tmp_path))
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], err


def test_a_lag_beyond_the_prms_slowest_mode_is_refused_before_any_work(tmp_path, capfd):
    # --lag 1e9 once ended in "internal error, LinAlgError" (exit 3) from the Riccati solver,
    # with a failure.json in --out; 20 is a 20 ms lag typed in ms (20 s, corner 8 mHz)
    out = _out_with_result(tmp_path)
    for lag in ("1e9", "20"):
        code, _, err = in_process(capfd, control.main, DSA150, "--out", out, "--lag", lag)
        assert code == 2, err
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: --lag: "), err
        assert "slowest mode" in lines[0] and "at most" in lines[0], err
    assert sorted(p.name for p in out.iterdir()) == ["result.json"]


def test_the_lag_limit_is_a_decade_below_the_slowest_mode():
    prm = PRMParams(**TABLE2.__dict__)
    f_min = Chain.from_prm(prm).natural_frequencies()[0]
    # the undamped two-mass PRM's slowest mode is its suspension's, well under 1 Hz
    assert 0.05 < f_min < 1.0
    limit = 10 / (2 * math.pi * f_min)
    guards.check_timing(prm, 0.005, 1e-3, 0.98 * limit)  # a slow actuator is still designed
    with pytest.raises(InputError, match="--lag: "):
        guards.check_timing(prm, 0.005, 1e-3, 1.02 * limit)
