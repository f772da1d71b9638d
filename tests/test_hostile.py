"""The hostile corpus (issue 24): every reproducer ends with its documented exit status (2 bad
input, 3 a full disk or an unusable result), one line on stderr, no traceback, within a time
bound, and nothing outside the output folder DIR is created, changed or removed.

Commands run in-process (fast); only the signal cases need a process of their own.
"""

from __future__ import annotations

import contextlib
import errno
import importlib
import io
import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import yaml
from conftest import DSA150, ROOT, in_process

from panto_casadi import control, export, identify, interaction, outputs, pam, study
from panto_casadi.cli import run

CATENARY = ROOT / "configs" / "catenary_en50318.yaml"
COMMANDS = {"pam": pam, "identify": identify, "export": export, "interaction": interaction,
            "control": control, "study": study}
#: Seconds a refusal may take on the loaded 2-core machine (they take milliseconds).
BOUND_S = 20.0
PRM = {"m_a": 15.05, "K_c": 0.010008, "D_c": 0.67, "F_c": 0.82, "m_b": 12.2, "K_d": 6.25e-5,
       "D_d": 0.9, "F_ext_N": 367.3}


def _base() -> dict:
    return yaml.safe_load(DSA150.read_text())


def _case() -> dict:
    return yaml.safe_load(CATENARY.read_text())


def _set(d: dict, path: str, value) -> dict:
    keys = path.split(".")
    node = d
    for k in keys[:-1]:
        node = node.setdefault(k, {})
    node[keys[-1]] = value
    return d


def _bomb(levels: int = 9, width: int = 9) -> str:
    """A "billion laughs" document: ``width`` ** ``levels`` strings through aliases."""
    lines = [f"l0: &l0 [{', '.join(['lol'] * width)}]"]
    for i in range(1, levels):
        lines.append(f"l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * width)}]")
    return "\n".join(lines) + "\n"


def _write_cfg(box: Path, data: dict | str, name: str = "cfg.yaml") -> Path:
    p = box / name
    p.write_text(data if isinstance(data, str) else yaml.safe_dump(data))
    return p


def _with_result(box: Path, prm: dict | None = None, text: str | None = None) -> Path:
    """A pantograph config with DIR/result.json beside it (as identify leaves it)."""
    cfg = _write_cfg(box, _base())
    (box / "out").mkdir(exist_ok=True)
    body = text if text is not None else json.dumps(
        {"status": "ok", "config": str(cfg), "prm": prm or PRM})
    (box / "out" / "result.json").write_text(body)
    return cfg


# --------------------------------------------------------------------------- the table
# id -> (command, setup(box) -> argv, exit status, fragment of the error line)


def _cfg_case(mutate):
    def setup(box):
        return [str(_write_cfg(box, mutate(_base()))), "--out", str(box / "out")]
    return setup


def _yaml_case(text: str, name: str = "cfg.yaml"):
    def setup(box):
        return [str(_write_cfg(box, text, name)), "--out", str(box / "out")]
    return setup


def _big_int_text(key: str, old: str) -> str:
    text = DSA150.read_text()
    assert old in text
    return text.replace(old, f"{key}: 1{'0' * 400}", 1)


def _catenary(mutate, *extra):
    def setup(box):
        return [str(_write_cfg(box, mutate(_case()), "case.yaml")), "--out", str(box / "out"),
                "--quiet", *extra]
    return setup


def _control(*options):
    def setup(box):
        return [str(_with_result(box)), "--out", str(box / "out"), "--quiet", *options]
    return setup


def _export_result(text: str):
    def setup(box):
        return [str(_with_result(box, text=text)), "--out", str(box / "out"), "--quiet"]
    return setup


def _measurement_record(csv: str):
    def setup(box):
        data = {"measurement": {"csv": csv, "static_contact_force_N": 100.0,
                                "force_step_N": -20.0},
                "prm": {"fixed": {"m_b": 9.0, "K_d": 8e-5, "D_d": 0.6}}}
        return [str(_write_cfg(box, data)), "--out", str(box / "out"), "--quiet"]
    return setup


def _record_lines(scale: float = 1.0) -> list[str]:
    from prm_reference import TruePRM, simulate_step

    true = TruePRM(m_a=11.0, K_c=0.007, D_c=0.9, F_c=1.1, m_b=9.0, K_d=8e-5, D_d=0.6)
    t, y, _ = simulate_step(true, -20.0, 100.0, 3.0, 2e-3)
    return ["t,y"] + [f"{a:.6f},{b * scale:.9e}" for a, b in zip(t, y)]


def _record(scale: float = 1.0, **measurement):
    """A step record of a known PRM (K_c = 0.007 m/N), its displacement times ``scale``."""
    def setup(box):
        (box / "rec.csv").write_text("\n".join(_record_lines(scale)) + "\n")
        data = {"measurement": {"csv": "rec.csv", "static_contact_force_N": 100.0,
                                "force_step_N": -20.0, **measurement},
                "prm": {"fixed": {"m_b": 9.0, "K_d": 8e-5, "D_d": 0.6}}}
        return [str(_write_cfg(box, data)), "--out", str(box / "out"), "--quiet"]
    return setup


def _frf_in_radians(box):
    import numpy as np

    src = ROOT / "tests" / "data" / "dsa380_frf.csv"
    lines = src.read_text().splitlines()
    body = [ln.split(",") for ln in lines[1:]]
    rows = [f"{f},{m},{np.deg2rad(float(p)):.9g}" for f, m, p in body]
    (box / "frf.csv").write_text("\n".join([lines[0], *rows]) + "\n")
    data = yaml.safe_load((ROOT / "configs" / "dsa380_frf.yaml").read_text())
    data["frequency_response"]["csv"] = "frf.csv"
    return [str(_write_cfg(box, data)), "--out", str(box / "out"), "--quiet"]


def _foreign_result(box):
    cfg = _with_result(box, text=json.dumps({"status": "ok", "config": "configs/other.yaml",
                                             "config_sha256": "f" * 64, "prm": PRM}))
    return [str(cfg), "--out", str(box / "out"), "--quiet"]


def _planted(plant):
    """A pantograph config whose DIR holds something planted by another user."""
    def setup(box):
        out = box / "out"
        out.mkdir()
        plant(box, out)
        return [str(_write_cfg(box, _base())), "--out", str(out), "--quiet"]
    return setup


def _manifest_listing(name):
    def plant(box, out):
        (box / "victim.txt").write_text("keep me")
        (out / "manifest.json").write_text(json.dumps(
            {"config": "x", "config_sha256": "0", "runs": {"pam": {"files": [name]}}}))
    return plant


def _symlink(name, target_is_dir=True):
    def plant(box, out):
        victim = box / "victim"
        victim.mkdir()
        (victim / "keep.txt").write_text("keep me")
        os.symlink(victim if target_is_dir else victim / "keep.txt", out / name)
    return plant


BIG = 10**400
CASES = {
    # big integers: out of range, not an OverflowError
    "big-int-mass": ("pam", _yaml_case(_big_int_text("mass", "mass: 38.5")), 2,
                     "pam.bodies.lower_arm.mass: out of range"),
    "big-int-T0": ("pam", _cfg_case(lambda d: _set(d, "pam.raising_torque.T0", BIG)), 2,
                   "pam.raising_torque.T0: out of range"),
    "big-int-substeps": ("pam", _cfg_case(lambda d: _set(d, "step.substeps", BIG)), 2,
                         "step.substeps: out of range"),
    "big-int-max-iter": ("identify", _cfg_case(lambda d: _set(d, "identify.max_iter", BIG)), 2,
                         "identify.max_iter: out of range"),
    "big-float-range": ("pam", _cfg_case(lambda d: _set(d, "pam.range_deg", [0, 1e400])), 2,
                        "pam.range_deg[1]: must be finite"),
    "result-big-int": ("export", _export_result(json.dumps(
        {"status": "ok", "prm": {**PRM, "m_a": BIG}})), 2, "prm.m_a: out of range"),
    # alias bombs and deep nesting
    "bomb-as-name": ("pam", _yaml_case(_bomb() + "name: *l8\n"), 2, "aliases would expand"),
    "bomb-as-pam": ("pam", _yaml_case(_bomb() + "pam: *l8\n"), 2, "aliases would expand"),
    "bomb-as-range": ("pam", _yaml_case(_bomb() + "pam: {range_deg: *l8}\n"), 2,
                      "aliases would expand"),
    "bomb-as-mapping": ("pam", _yaml_case(
        "a: &a {x: 1, y: 2, z: 3}\n" + "".join(
            f"b{i}: &b{i} {{p: *{'a' if i == 0 else f'b{i - 1}'}, q: "
            f"*{'a' if i == 0 else f'b{i - 1}'}, r: *{'a' if i == 0 else f'b{i - 1}'}}}\n"
            for i in range(16)) + "name: x\n"), 2, "expand to more than"),
    "nested-5000-brackets": ("pam", _yaml_case("name: " + "[" * 5000 + "]" * 5000 + "\n"), 2,
                             "nested deeper than 64"),
    "nested-5000-braces": ("pam", _yaml_case("pam: " + "{a: " * 5000 + "1" + "}" * 5000), 2,
                           "nested deeper than 64"),
    "nested-block": ("pam", _yaml_case("".join(" " * i + f"k{i}:\n" for i in range(300))
                                       + " " * 300 + "x\n"), 2, "nested deeper than 64"),
    "result-nested": ("export", _export_result('{"prm": ' + "[" * 5000 + "]" * 5000 + "}"), 2,
                      "nested deeper than 64"),
    "result-not-json": ("export", _export_result("{\"prm\": "), 2, "not JSON"),
    # endless or special files
    "config-dev-zero": ("pam", lambda box: ["/dev/zero", "--out", str(box / "out")], 2,
                        "/dev/zero: not a regular file"),
    "config-dev-urandom": ("pam", lambda box: ["/dev/urandom", "--out", str(box / "out")], 2,
                           "/dev/urandom: not a regular file"),
    "config-a-folder": ("pam", lambda box: [str(box), "--out", str(box / "out")], 2,
                        "is a folder, not a file"),
    "record-dev-zero": ("identify", _measurement_record("/dev/zero"), 2,
                        "/dev/zero: not a regular file (a device, pipe or socket) "
                        "(measurement.csv)"),
    "record-dev-urandom": ("identify", _measurement_record("/dev/urandom"), 2,
                           "not a regular file"),
    "config-too-large": ("pam", _yaml_case("name: x\n" + "# padding\n" * 120_000), 2,
                         "larger than the 1048576 bytes accepted"),
    "result-dev-zero": ("export", lambda box: [str(_with_result(box)), "--result", "/dev/zero",
                                               "--out", str(box / "out")], 2,
                        "not a regular file"),
    # closed sets
    "linear-solver-injection": ("identify", _cfg_case(
        lambda d: _set(d, "identify.linear_solver", "mumps; rm -rf /")), 2,
        "identify.linear_solver: must be one of mumps"),
    "domain-garbage": ("identify", _cfg_case(lambda d: _set(d, "identify.domain", "time; x")), 2,
                       "identify.domain: must be one of time"),
    "sampling-garbage": ("study", lambda box: [
        str(_write_cfg(box, _base())), "--spread", "pam.bodies.upper_arm.mass=±10%",
        "--samples", "4", "--sampling", "sobol; rm", "--out", str(box / "out")], 2,
        "--sampling"),
    "study-samples-1e5": ("study", lambda box: [
        str(_write_cfg(box, _base())), "--spread", "pam.bodies.upper_arm.mass=±10%",
        "--samples", "100000", "--out", str(box / "out")], 2, "--samples: 100,000 variants"),
    "study-samples-400-digits": ("study", lambda box: [
        str(_write_cfg(box, _base())), "--spread", "pam.bodies.upper_arm.mass=±10%",
        "--samples", "9" * 400, "--out", str(box / "out")], 2, "--samples"),
    "study-grid-too-large": ("study", lambda box: [
        str(_write_cfg(box, _base())), "--vary", "pam.bodies.upper_arm.mass=1:2:1000",
        "--vary", "pam.bodies.lower_arm.mass=30:40:1000", "--out", str(box / "out")], 2,
        "--vary: the grid has 1,000,000 variants"),
    # names
    "name-300-characters": ("pam", _cfg_case(lambda d: _set(d, "name", "n" * 300)), 2,
                            "name: must be at most 100 characters"),
    "name-escapes": ("pam", _cfg_case(lambda d: _set(d, "name", "../../escaped")), 2,
                     "name: must be a plain file name"),
    "name-absolute": ("pam", _cfg_case(lambda d: _set(d, "name", "/tmp/escaped")), 2,
                      "name: must be a plain file name"),
    "config-stem-dotdot": ("pam", lambda box: [str(_write_cfg(box, _base() | {"name": None},
                                                              "...yaml"))], 2,
                           "the file name's stem '..' cannot name the output folder"),
    "catenary-name-escapes": ("interaction", _catenary(
        lambda d: _set(d, "name", "../../escaped")), 2, "name: must be a plain file name"),
    "catenary-name-absolute": ("interaction", _catenary(
        lambda d: _set(d, "name", "/tmp/escaped")), 2, "name: must be a plain file name"),
    "catenary-stem-dotdot": ("interaction", lambda box: [
        str(_write_cfg(box, _case(), "...yaml")), "--quiet"], 2, "stem '..'"),
    "out-empty": ("pam", lambda box: [str(_write_cfg(box, _base())), "--out", ""], 2,
                  "--out: must name a folder"),
    # the output folder trusts nothing it finds
    "manifest-lists-parent": ("pam", _planted(_manifest_listing("../victim.txt")), 2,
                              "manifest.json cannot be trusted"),
    "manifest-lists-absolute": ("pam", _planted(_manifest_listing("/etc/passwd")), 2,
                                "manifest.json cannot be trusted"),
    "manifest-runs-not-mapping": ("pam", _planted(lambda box, out: (out / "manifest.json")
                                                  .write_text('{"runs": [1]}')), 2,
                                  "manifest.json cannot be trusted"),
    "symlink-dir-c": ("pam", _planted(_symlink("c")), 2, "is a symbolic link"),
    "symlink-manifest": ("pam", _planted(_symlink("manifest.json", target_is_dir=False)), 2,
                         "is a symbolic link"),
    "symlink-staging": ("pam", _planted(_symlink(".staging-999999999")), 2,
                        "is a symbolic link"),
    # size guards of the catenary: refused before any work
    "catenary-10000-spans": ("interaction", _catenary(
        lambda d: _set(d, "catenary.n_spans", 10_000)), 2, "beam elements, more than"),
    "catenary-spans-option": ("interaction", _catenary(lambda d: d, "--spans", "10000"), 2,
                              "beam elements, more than"),
    "catenary-1-kmh": ("interaction", _catenary(lambda d: d, "--speeds", "1"), 2,
                       "speed 1 km/h"),
    "catenary-0.001-kmh": ("interaction", _catenary(lambda d: d, "--speeds", "0.001"), 2,
                           "speed 0.001 km/h"),
    "catenary-time-step-1e-7": ("interaction", _catenary(
        lambda d: _set(d, "numerics.time_step", 1e-7)), 2, "steps"),
    # catenary numerics outside their valid range
    "contact-stiffness-1e12": ("interaction", _catenary(
        lambda d: _set(d, "contact.stiffness", 1e12)), 2, "contact.stiffness: 1e+12 N/m"),
    "contact-stiffness-1": ("interaction", _catenary(
        lambda d: _set(d, "contact.stiffness", 1)), 2, "mm into the wire"),
    "time-step-0.02": ("interaction", _catenary(
        lambda d: _set(d, "numerics.time_step", 0.02)), 2, "numerics.time_step: 0.02 s"),
    "element-length-100": ("interaction", _catenary(
        lambda d: _set(d, "numerics.element_length", 100)), 2,
        "numerics.element_length: 100 m"),
    "static-force-1e6": ("interaction", _catenary(
        lambda d: _set(d, "pantograph.static_force", 1e6)), 2, "pantograph.static_force"),
    # records and results that are not what they claim to be
    "record-mm-declared-m": ("identify", _record(1e3), 2,
                             "is the displacement in mm? set measurement.displacement_unit: mm"),
    "record-m-declared-mm": ("identify", _record(1.0, displacement_unit="mm"), 2,
                             "is the displacement in m? set measurement.displacement_unit: m"),
    "force-step-below-zero": ("identify", _record(1.0, force_step_N=-200.0), 2,
                              "measurement.force_step_N: -200 N on the static force 100 N"),
    "frf-phase-in-radians": ("identify", _frf_in_radians, 2, "is it in radians?"),
    "result-of-another-config-export": ("export", _foreign_result, 2,
                                        "identified from another config (configs/other.yaml"),
    "result-of-another-config-control": ("control", _foreign_result, 2,
                                         "identified from another config"),
    "result-of-another-config-interaction": ("interaction", lambda box: [
        *_foreign_result(box), "--catenary", str(CATENARY), "--speeds", "100"], 2,
        "identified from another config"),
    # plausibility before the work
    "geometry-other-assembly": ("pam", _cfg_case(
        lambda d: _set(d, "pam.geometry.assembly", -d["pam"]["geometry"]["assembly"])), 2,
        "pam.geometry"),
    "geometry-lever-angle-1e6": ("pam", _cfg_case(
        lambda d: _set(d, "pam.geometry.lever_angle_deg", 1e6)), 2, "pam.geometry"),
    "pam-force-step-below-zero": ("pam", _cfg_case(lambda d: _set(d, "step.delta_Fy", -1000.0)),
                                  2, "step.delta_Fy: -1000 N on the static contact force"),
    # size guards of the controller
    "control-period-1": ("control", _control("--period", "1"), 2, "--period: 1 s"),
    "control-delay-100": ("control", _control("--delay", "100"), 2, "--delay: 100 s"),
}


def _tree(box: Path, out: Path) -> dict[str, tuple]:
    """Every entry under ``box`` except inside ``out``: its kind, bytes or link target."""
    seen = {}
    for root, dirs, files in os.walk(box, followlinks=False):
        rootp = Path(root)
        if rootp == out or out in rootp.parents:
            dirs[:] = []
            continue
        for name in dirs + files:
            p = rootp / name
            if p == out:
                continue
            if p.is_symlink():
                seen[str(p)] = ("link", os.readlink(p))
            elif p.is_dir():
                seen[str(p)] = ("dir",)
            else:
                seen[str(p)] = ("file", p.read_bytes())
    return seen


def _run(command: str, argv: list[str]) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            run(COMMANDS[command].main, argv)
        except SystemExit as e:
            code = e.code if isinstance(e.code, int) else (2 if e.code else 0)
            return code, err.getvalue()
    return 0, err.getvalue()


def _check_one_line(err: str) -> str:
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    return lines[0]


@pytest.mark.parametrize("case", list(CASES))
def test_hostile_input_is_refused_in_one_line(case, tmp_path, monkeypatch):
    command, setup, status, fragment = CASES[case]
    box = tmp_path / "box"
    box.mkdir()
    monkeypatch.chdir(box)  # a default output folder lands in the box
    argv = setup(box)
    out = box / "out"
    before = _tree(tmp_path, out)
    out_before = _tree(out, box / "none") if out.exists() else None
    t0 = time.perf_counter()
    code, err = _run(command, argv)
    elapsed = time.perf_counter() - t0
    line = _check_one_line(err)
    assert code == status, err
    assert fragment in line, line
    assert elapsed < BOUND_S, f"{elapsed:.1f} s"
    assert _tree(tmp_path, out) == before  # nothing outside DIR created, changed or removed
    if out_before is not None:  # refused before any work: DIR as it was
        assert _tree(out, box / "none") == out_before
    assert not (box / "results").exists()


def test_a_result_of_another_config_given_on_purpose_is_used_and_said(tmp_path):
    from panto_casadi import config, results

    argv = _foreign_result(tmp_path)
    cfg = config.load(argv[0])
    note = results.check_origin(tmp_path / "out" / "result.json", cfg, given=True)
    assert note.startswith("note: ") and "used as given by --result" in note


def test_table2_only_for_the_papers_pantograph(tmp_path):
    from panto_casadi import config

    assert config.load(DSA150).paper_table2 is True
    assert config.load(ROOT / "configs" / "dsa380_frf.yaml").paper_table2 is False
    code, err = _run("pam", [str(_write_cfg(tmp_path, _base() | {"paper_table2": "yes"})),
                             "--out", str(tmp_path / "out")])
    assert code == 2 and "paper_table2: must be true or false" in _check_one_line(err)


# --------------------------------------------------------------------------- output folder


def _publish(out: Path, files: dict[str, str], config: Path):
    def main(_argv):
        with outputs.RunFolder(out, "pam", config) as folder:
            for name, text in files.items():
                (folder.dir / name).parent.mkdir(parents=True, exist_ok=True)
                outputs.fileio.write_text(folder.dir / name, text)
            folder.commit()
        return 0
    return main


def _run_main(main) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            run(main, [])
        except SystemExit as e:
            return int(e.code or 0), err.getvalue()
    return 0, err.getvalue()


def test_a_lock_holding_a_huge_pid_is_taken_over(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / ".lock").write_text("9" * 400 + " pam\n")
    cfg = _write_cfg(tmp_path, "name: x\n")
    code, err = _run_main(_publish(out, {"a.txt": "a"}, cfg))
    assert code == 0, err
    assert (out / "a.txt").read_text() == "a" and not (out / ".lock").exists()


@pytest.mark.parametrize("where", ["staged file", "lock"])
def test_a_full_disk_is_one_line_exit_3_and_no_lock_left(tmp_path, monkeypatch, where):
    out = tmp_path / "out"
    cfg = _write_cfg(tmp_path, "name: x\n")
    code, err = _run_main(_publish(out, {"a.txt": "a"}, cfg))  # a previous good set
    assert code == 0, err
    before = _tree(tmp_path, tmp_path / "none")

    def full(*_args, **_kw):
        raise OSError(errno.ENOSPC, "No space left on device")

    if where == "lock":
        monkeypatch.setattr(outputs.os, "write", full)
    else:
        monkeypatch.setattr(Path, "write_bytes", full)
    code, err = _run_main(_publish(out, {"a.txt": "b", "c/b.txt": "b"}, cfg))
    monkeypatch.undo()
    line = _check_one_line(err)
    assert code == 3, err
    assert line.startswith("error: no space left on device writing "), line
    assert str(out) in line
    assert not (out / ".lock").exists() and not list(out.glob(".staging-*"))
    after = _tree(tmp_path, tmp_path / "none")
    after.pop(str(out / "failure.json"), None)
    assert after == before  # the previous set as it was


def test_a_symlink_planted_after_open_is_replaced_not_followed(tmp_path):
    out, victim = tmp_path / "out", tmp_path / "victim"
    victim.mkdir()
    cfg = _write_cfg(tmp_path, "name: x\n")

    def main(_argv):
        with outputs.RunFolder(out, "pam", cfg) as folder:
            (folder.dir / "c").mkdir()
            outputs.fileio.write_text(folder.dir / "c" / "x.c", "int x;")
            os.symlink(victim, out / "c")  # planted while the run works
            folder.commit()
        return 0

    code, err = _run_main(main)
    assert code == 0, err
    assert list(victim.iterdir()) == []
    assert not (out / "c").is_symlink() and (out / "c" / "x.c").read_text() == "int x;"


# --------------------------------------------------------------------------- signals


def _subprocess(script: str, timeout: float = 120) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-c", textwrap.dedent(script)], capture_output=True,
                          text=True, timeout=timeout, env=env, cwd=ROOT)


@pytest.mark.parametrize("sig,status", [("SIGINT", 130), ("SIGTERM", 143)])
def test_a_signal_during_the_imports_ends_in_one_line(tmp_path, sig, status):
    """The console script's first lines install the handlers: a signal 20 ms into the
    command's import (while CasADi and NumPy load) ends in one line and 130/143, not a
    traceback."""
    p = _subprocess(f"""
        import os, signal, sys, threading
        sys.argv = ["panto-pam", {str(DSA150)!r}, "--out", {str(tmp_path / 'out')!r}]
        from panto_casadi import launch
        real = launch.importlib.import_module
        def import_module(name, *args):
            if name == "panto_casadi.pam":  # the heavy import starts: signal during it
                threading.Timer(0.02, os.kill, (os.getpid(), signal.{sig})).start()
            return real(name, *args)
        launch.importlib.import_module = import_module
        launch.pam()
        """)
    assert p.returncode == status, p.stderr
    assert _check_one_line(p.stderr) == f"interrupted ({sig})"


@pytest.mark.parametrize("sig,status", [("SIGINT", 130), ("SIGTERM", 143)])
def test_a_signal_in_the_publish_window_is_honoured_after_it(tmp_path, sig, status):
    """A signal that arrives while the set is moved into place waits for the move to end:
    the set is complete, the status is 130/143 and no lock is left."""
    out = tmp_path / "out"
    p = _subprocess(f"""
        import os, signal, sys
        from panto_casadi import outputs, pam
        from panto_casadi.cli import run
        real = os.replace
        def replace(a, b):
            publishing = ".staging-" in str(a) and ".staging-" not in str(b)
            if publishing and not getattr(replace, "sent", False):
                replace.sent = True
                os.kill(os.getpid(), signal.{sig})  # mid-publish
            real(a, b)
        outputs.os.replace = replace
        run(pam.main, [{str(DSA150)!r}, "--out", {str(out)!r}, "--quiet"])
        """)
    assert p.returncode == status, p.stderr
    assert _check_one_line(p.stderr) == f"interrupted ({sig})"
    manifest = json.loads((out / "manifest.json").read_text())
    files = manifest["runs"]["pam"]["files"]
    assert files and all((out / f).is_file() for f in files)
    assert not (out / ".lock").exists() and not list(out.glob(".staging-*"))


# --------------------------------------------------------------------------- compile cache


def test_a_cache_folder_others_can_write_is_not_used(tmp_path, monkeypatch):
    from panto_casadi import compiled

    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)
    monkeypatch.setenv("PANTO_CASADI_CACHE", str(shared))
    monkeypatch.setattr(compiled.tempfile, "gettempdir", lambda: str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    (tmp_path / "tmp" / f"panto_casadi-{os.getuid()}").mkdir(mode=0o777)
    os.chmod(tmp_path / "tmp" / f"panto_casadi-{os.getuid()}", 0o777)
    monkeypatch.setattr(compiled, "_private", [])
    cache = compiled.trusted_cache()
    assert cache not in (shared, tmp_path / "tmp" / f"panto_casadi-{os.getuid()}")
    assert cache.stat().st_mode & 0o077 == 0  # a private folder of this process
    ok = tmp_path / "mine"
    monkeypatch.setenv("PANTO_CASADI_CACHE", str(ok))
    assert compiled.trusted_cache() == ok and ok.stat().st_mode & 0o777 == 0o700


def test_a_planted_library_is_compiled_again_never_loaded(tmp_path, monkeypatch):
    import casadi as ca

    from panto_casadi import compiled

    if compiled.compiler() is None:
        pytest.skip("no C compiler")
    x = ca.SX.sym("x")
    f = ca.Function("hostile_probe", [x], [3 * x + 1])
    monkeypatch.setenv("PANTO_CASADI_CACHE", str(tmp_path / "first"))
    compiled.compile_function(f)
    (lib,) = (tmp_path / "first").glob("hostile_probe_*.so")
    assert compiled.verified(lib)
    # another cache holding a file of the expected name, planted (not loaded by this process)
    other = tmp_path / "second"
    other.mkdir(mode=0o700)
    planted = other / lib.name
    planted.write_bytes(b"planted, not the compiled library")
    planted.with_name(planted.name + ".sha256").write_text("0" * 64 + "\n")
    assert not compiled.verified(planted)
    monkeypatch.setenv("PANTO_CASADI_CACHE", str(other))
    g = compiled.compile_function(f)  # loading the planted file would fail
    assert float(g(2.0)) == 7.0 and compiled.verified(planted)


# --------------------------------------------------------------------------- study journal


def _journal_with(tmp_path, edit) -> dict:
    from panto_casadi.studies.journal import Journal

    j = Journal(tmp_path / "study.journal.jsonl")
    j.append("a" * 64, 0, {"x": 1.0}, {"m_a": 15.0, "status": "ok"})
    j.append("b" * 64, 1, {"x": 2.0}, {"m_a": 16.0, "status": "ok"})
    j.close()
    lines = j.path.read_text().splitlines()
    lines[2] = edit(lines[2])
    j.path.write_text("\n".join(lines) + "\n")
    return Journal(j.path).read()


JOURNAL_EDITS = {
    "edited-value": lambda s: s.replace('"m_a": 16.0', '"m_a": 9999'),
    "row-a-string": lambda s: json.dumps({**json.loads(s), "row": "ok"}),
    "row-empty": lambda s: json.dumps({**json.loads(s), "row": {}}),
    "row-big-int": lambda s: s.replace("16.0", "1" + "0" * 400),
    "row-bad-number": lambda s: s.replace("16.0", "1e999"),
    "line-a-string": lambda s: '"just a string"',
    "line-empty": lambda s: "",
    "line-nested": lambda s: "[" * 5000 + "]" * 5000,
    "checksum-removed": lambda s: json.dumps({k: v for k, v in json.loads(s).items()
                                              if k != "sha256"}),
}


@pytest.mark.parametrize("edit", list(JOURNAL_EDITS))
def test_an_edited_or_bad_journal_row_is_recomputed(tmp_path, edit):
    records = _journal_with(tmp_path, JOURNAL_EDITS[edit])
    assert list(records) == ["a" * 64]  # the untouched row is taken, the other recomputed
    assert records["a" * 64]["row"]["m_a"] == 15.0


def test_a_journal_that_is_a_folder_is_one_line(tmp_path):
    out = tmp_path / "out"
    (out / "study.journal.jsonl").mkdir(parents=True)
    cfg = _write_cfg(tmp_path, _base())
    t0 = time.perf_counter()
    code, err = _run("study", [str(cfg), "--spread", "pam.bodies.upper_arm.mass=±10%",
                               "--samples", "2", "--workers", "1", "--out", str(out)])
    line = _check_one_line(err)
    assert code == 2 and "study.journal.jsonl: is a folder, not a file" in line, err
    assert time.perf_counter() - t0 < BOUND_S
    assert not (out / "failure.json").exists() and not (out / ".lock").exists()


def test_a_malformed_scheduler_address_is_refused_before_connecting(tmp_path):
    pytest.importorskip("distributed")
    cfg = _write_cfg(tmp_path, _base())
    t0 = time.perf_counter()
    code, err = _run("study", [str(cfg), "--spread", "pam.bodies.upper_arm.mass=±10%",
                               "--samples", "2", "--scheduler", "garbage; rm -rf /",
                               "--out", str(tmp_path / "out")])
    line = _check_one_line(err)
    assert code == 2 and "--scheduler: expected an address like tcp://" in line, err
    assert time.perf_counter() - t0 < 5


def test_unsettled_slack_iterations_are_reported(tmp_path):
    """max_slack_iterations: 1 leaves the dropper active set unsettled in most steps (sigma
    41 N on the full case): the run says so, in the report and in interaction.json."""
    data = _case()
    data["numerics"].update(element_length=2.0, time_step=2e-3, max_slack_iterations=1)
    cfg = _write_cfg(tmp_path, data, "slack.yaml")
    out = tmp_path / "out"
    report = io.StringIO()
    with contextlib.redirect_stdout(report), contextlib.redirect_stderr(io.StringIO()):
        with pytest.raises(SystemExit) as e:
            run(interaction.main, [str(cfg), "--spans", "4", "--speeds", "300", "--out",
                                   str(out), "--quiet"])
    assert e.value.code == 0
    (line,) = [ln for ln in report.getvalue().splitlines() if "did not settle" in ln]
    n = json.loads((out / "interaction.json").read_text())["runs"][0]["unsettled_steps"]
    assert n > 0 and f"in {n} of" in line


# --------------------------------------------------------------------------- plausibility flags


def test_identified_values_no_engineer_would_accept_are_flagged():
    from types import SimpleNamespace

    from panto_casadi import plausibility
    from panto_casadi.models.prm import PRMParams

    prm = PRMParams(m_a=386.0, K_c=0.01, D_c=0.00126, F_c=0.8, m_b=12.2, K_d=6.25e-5, D_d=0.9)
    op = SimpleNamespace(mass_eq=15.0, stiffness_eq=100.0)
    flags = plausibility.time_flags(prm, {"m_a": (380.0, 390.0), "D_c": (-0.034, 0.037)},
                                    nrmse=0.08, op=op)
    assert [f.split(":")[0] for f in flags] == ["D_c", "fit", "m_a"], flags
    assert "[-0.034, 0.037] contains zero" in flags[0]
    assert plausibility.time_flags(prm.replace(m_a=15.05), {"D_c": (0.66, 0.68)}, 0.0014,
                                   op) == []
    # a step response is judged by its robust interval: a D_c whose white-noise interval
    # excludes zero but whose interval robust to the autocorrelated misfit does not (a +5 N
    # step on a DSA150 variant: D_c 0.046 N s/m, robust [-0.228, 0.320]) is flagged
    import numpy as np

    from panto_casadi import results
    unc = SimpleNamespace(names=("m_a", "K_c", "D_c", "F_c"),
                          ci95=np.array([[15.0, 15.1], [0.0099, 0.0101], [0.03, 0.06], [1.0, 1.1]]),
                          ci95_hac=np.array([[14.9, 15.2], [0.0098, 0.0102], [-0.228, 0.320],
                                             [0.9, 1.2]]))
    run = SimpleNamespace(result=SimpleNamespace(prm=prm.replace(m_a=15.05, D_c=0.046),
                                                 fit={"nrmse": 0.0014}),
                          validation=SimpleNamespace(uncertainty=unc),
                          references=SimpleNamespace(pam=None))
    (robust,) = results.time_flags(run)
    assert robust.startswith("D_c: its 95 % interval [-0.228, 0.32] contains zero"), robust
    # an order-2 fit of a three-mass record (8.1 dB / 45.6 deg) and a receptance declared as
    # apparent mass (m1 = 2.4e-9 kg)
    (misfit,) = plausibility.frequency_flags({}, 8.1, 45.6, masses=(7.0, 15.0))
    assert misfit.startswith("fit: rms errors 8.1 dB and 45.6 deg")
    (tiny,) = plausibility.frequency_flags({}, 0.1, 1.0, masses=(2.4e-9, 15.0))
    assert tiny.startswith("m1: 2.4e-09 kg is not a pantograph mass")


def test_numerics_near_the_edge_are_accepted_with_a_warning():
    from panto_casadi.catenary import config as catenary_config
    from panto_casadi.catenary import guards

    assert guards.edge_notes(catenary_config.load(CATENARY)) == []  # the reference case
    data = _case()
    data["numerics"]["element_length"] = 2.0  # sqrt(16000 / 1.07) / 20 Hz / 2 m = 3.06: near 2
    (note,) = guards.edge_notes(catenary_config.from_dict(data))
    assert note.startswith("warning: numerics.element_length: 3.06 elements per wavelength")


@pytest.mark.parametrize("command, argv, abbrev", [
    ("interaction", [CATENARY, "--speed", "100"], "--speed"),  # taken for --speeds before
    ("pam", [DSA150, "--und"], "--und"),
    ("identify", [DSA150, "--no-fig"], "--no-fig"),
    ("export", [DSA150, "--res", "result.json"], "--res"),
    ("control", [DSA150, "--cat", str(CATENARY)], "--cat"),
    ("study", [DSA150, "--var", "pam.geometry.R1=0.9:1.0:2"], "--var"),
    ("optimize", [DSA150, "--catenary", str(CATENARY), "--speeds", "160", "--bud", "5"],
     "--bud"),
    ("sweep", [DSA150, "--heights", "1.0,1.2", "--work", "1"], "--work"),
])
def test_an_abbreviated_option_is_refused_not_guessed(command, argv, abbrev, tmp_path, capfd):
    module = importlib.import_module(f"panto_casadi.{command}")
    out = tmp_path / "out"
    code, _, err = in_process(capfd, module.main, *argv, "--out", out)
    assert code == 2, err
    line = _check_one_line(err)
    assert line.startswith(f"error: unrecognized arguments: {abbrev}"), line
    assert not out.exists()


def test_a_relative_cache_compiles_a_source_that_includes_itself(tmp_path, monkeypatch):
    # The interaction loop's per-build passes include their own file through __FILE__: the
    # cache compiles from an absolute path, so a relative PANTO_CASADI_CACHE still builds it.
    import ctypes

    from panto_casadi import compiled

    if compiled.compiler() is None:
        pytest.skip("no C compiler")
    src = ('#ifndef PASS\n#define PASS\n#include __FILE__\n'
           'int probe_self(void) { return twice(21); }\n'
           '#else\nstatic int twice(int x) { return 2 * x; }\n#endif\n')
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("PANTO_CASADI_CACHE", "rel_cache")
    lib = compiled.cached_library(src, "self_include_probe")
    assert ctypes.CDLL(str(lib)).probe_self() == 42


def test_the_cache_key_holds_the_compilers_version_and_the_machine(monkeypatch):
    # a compiler upgraded in place (same path, another version) must not reuse a library
    import subprocess as sp

    from panto_casadi import compiled

    cc = compiled.compiler()
    if cc is None:
        pytest.skip("no C compiler")
    here = compiled.toolchain(cc)
    assert here.splitlines()[0] == cc and len(here.splitlines()) == 3
    compiled.toolchain.cache_clear()
    real = sp.run

    def other_version(args, **kw):
        out = real(args, **kw)
        return sp.CompletedProcess(args, 0, stdout="gcc (Other) 99.1.0\n" + out.stdout, stderr="")

    monkeypatch.setattr(compiled.subprocess, "run", other_version)
    try:
        assert compiled.toolchain(cc) != here
    finally:
        compiled.toolchain.cache_clear()
