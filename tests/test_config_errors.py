"""Bad input ends with exit status 2, one line on stderr naming the key, no traceback, and
nothing written."""

import subprocess
import sys

import pytest
import yaml
from conftest import DSA150, ROOT, in_process

from panto_casadi import pam
from panto_casadi.catenary import config as catenary_config
from panto_casadi.errors import InputError


def _base():
    return yaml.safe_load(DSA150.read_text())


def _set(d, path, value):
    keys = path.split(".")
    for k in keys[:-1]:
        d = d[k]
    if value is _DELETE:
        del d[keys[-1]]
    else:
        d[keys[-1]] = value


_DELETE = object()

CASES = [
    ("pam.bodies.lower_arm.mass", -3, "pam.bodies.lower_arm.mass: must be > 0, got -3"),
    ("pam.geometry.R1", _DELETE, "pam.geometry.R1: missing"),
    ("pam.bodies.upper_arm.inertia", "ten", "pam.bodies.upper_arm.inertia: must be a number"),
    ("pam.geometry.R4x", 2.0, "pam.geometry.R4x: unknown key"),
    ("pam.geometry.R2", 0.4, "pam.geometry: the quadrilateral"),
    ("pam.raising_torque.T0", 100.0, "pam.raising_torque: no stable steady state"),
    ("pam.bodies.upper_arm.com", 0.9, "pam.bodies.upper_arm.inertia: 10 kg m^2 is not above"),
    ("pam.range_deg", [40, 30], "pam.range_deg: housed angle must be below maximum"),
    ("step.horizon", 0.0, "step.horizon: must be > 0"),
]


def _run(tmp_path, text: str):
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(text)
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "panto_casadi.pam", str(cfg), "--out", str(out)],
                       capture_output=True, text=True, cwd=ROOT, timeout=120)
    return p, out


@pytest.mark.parametrize("path,value,message", CASES, ids=[c[0] for c in CASES])
def test_bad_config_gives_one_line_and_exit_2(tmp_path, capfd, path, value, message):
    # in-process through cli.run, as `python -m` runs it (test_malformed_yaml below keeps a
    # real subprocess)
    d = _base()
    _set(d, path, value)
    cfg, out = tmp_path / "bad.yaml", tmp_path / "out"
    cfg.write_text(yaml.safe_dump(d))
    code, _, err = in_process(capfd, pam.main, cfg, "--out", out)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert lines[0].startswith("error: " + message), lines[0]
    assert not out.exists()


def test_malformed_yaml(tmp_path):
    p, out = _run(tmp_path, "name: x\npam: {geometry: [1, 2\n")
    assert p.returncode == 2
    assert len(p.stderr.strip().splitlines()) == 1
    assert "bad.yaml: malformed YAML at line" in p.stderr
    assert not out.exists()


def test_a_file_of_the_other_kind_is_one_line_naming_the_file_and_the_key(tmp_path, capfd):
    case = ROOT / "configs" / "catenary_en50318.yaml"
    code, _, err = in_process(capfd, pam.main, case, "--out", tmp_path / "out")
    assert code == 2, err
    assert err.strip().splitlines() == [
        f"error: {case}: catenary: unknown key (expected one of frequency_response, identify, "
        "measurement, name, pam, paper_table2, prm, step)"]
    # and the other way round: a pantograph config read as a catenary case
    with pytest.raises(InputError) as e:
        catenary_config.load(DSA150)
    assert str(e.value).startswith(f"{DSA150}: "), str(e.value)
    assert ": unknown key (expected one of analysis, " in str(e.value), str(e.value)
    assert "\n" not in str(e.value)
    # a typo inside a section of the right kind of file stays named by its key path alone
    d = _base()
    d["pam"]["geometry"]["R4x"] = 2.0
    cfg = tmp_path / "typo.yaml"
    cfg.write_text(yaml.safe_dump(d))
    code, _, err = in_process(capfd, pam.main, cfg, "--out", tmp_path / "out")
    assert err.startswith("error: pam.geometry.R4x: unknown key"), err


def test_missing_file(tmp_path):
    p = subprocess.run([sys.executable, "-m", "panto_casadi.pam", str(tmp_path / "nope.yaml")],
                       capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert p.returncode == 2
    assert p.stderr.strip().endswith("nope.yaml: no such file")


def test_pam_command_writes_its_outputs(tmp_path):
    import json

    out = tmp_path / "o"
    p = subprocess.run([sys.executable, "-m", "panto_casadi.pam", str(DSA150), "--out", str(out),
                        "--quiet"], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert p.returncode == 0, p.stderr
    summary = json.loads((out / "pam.json").read_text())
    op = summary["operating_point"]
    assert set(op) >= {"alpha1_deg", "y5_m", "contact_force_N", "T_ext_Nm", "T_g_Nm", "T_fy_Nm"}
    assert summary["equivalent"]["mass_kg"] > 0 and summary["equivalent"]["stiffness_N_per_m"] > 0
    for f in ("torques.png", "coefficients.png"):
        assert (out / f).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(out.glob(".*.tmp"))
