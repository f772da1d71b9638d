"""Runs as transactions: a good set is never lost, sets are never mixed, one run at a time,
signals end a run with 130/143, and the output folder is checked before any work."""

from __future__ import annotations

import hashlib
import json
import signal
import subprocess
import sys

import numpy as np
import pytest
import yaml
from conftest import DSA150, ROOT
from conftest import in_process as _in_process
from prm_reference import TruePRM, simulate_step

from panto_casadi import export, identify, pam

PRM = TruePRM(m_a=11.0, K_c=0.007, D_c=0.9, F_c=1.1, m_b=9.0, K_d=8e-5, D_d=0.6)


def _cmd(command, *args, **kw):
    return subprocess.run([sys.executable, "-m", f"panto_casadi.{command}", *map(str, args)],
                          capture_output=True, text=True, cwd=ROOT, timeout=600, **kw)


def _config(d, t_end=6.0, **extra):
    d.mkdir(parents=True, exist_ok=True)
    t, y, _ = simulate_step(PRM, -20.0, 100.0, t_end, 1e-3)
    (d / "rec.csv").write_text("t,y\n" + "".join(f"{a:.6f},{b:.9e}\n" for a, b in zip(t, y)))
    cfg = {"measurement": {"csv": "rec.csv", "static_contact_force_N": 100.0,
                           "force_step_N": -20.0},
           "prm": {"fixed": {"m_b": PRM.m_b, "K_d": PRM.K_d, "D_d": PRM.D_d}}, **extra}
    (d / "lab.yaml").write_text(yaml.safe_dump(cfg))
    return d / "lab.yaml"


def _files(out):
    return {p.relative_to(out).as_posix(): p.read_bytes() for p in out.rglob("*")
            if p.is_file()}


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    d = tmp_path_factory.mktemp("good")
    cfg = _config(d)
    out = d / "out"
    p = _cmd("identify", cfg, "--out", out)
    assert p.returncode == 0, p.stderr
    return cfg, out


def test_manifest_lists_the_set_with_the_config_hash(good):
    cfg, out = good
    m = json.loads((out / "manifest.json").read_text())
    run = m["runs"]["identify"]
    assert run["status"] == "ok" and set(run["files"]) == set(_files(out)) - {"manifest.json"}
    # the config and the record it names: another record is another pantograph's data
    data = cfg.read_bytes() + b"\0" + (cfg.parent / "rec.csv").read_bytes()
    assert m["config_sha256"] == hashlib.sha256(data).hexdigest()


@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_mid_run_exits_128_plus_n_and_keeps_the_good_set(good, tmp_path, sig, code):
    cfg, out0 = good
    out = tmp_path / "out"
    subprocess.run(["cp", "-r", str(out0), str(out)], check=True)
    before = _files(out)
    p = subprocess.Popen([sys.executable, "-m", "panto_casadi.identify", str(cfg), "--out",
                          str(out)], cwd=ROOT, stderr=subprocess.PIPE, stdout=subprocess.PIPE,
                         text=True)
    for line in p.stderr:  # the first homotopy step is done: the next one is in IPOPT
        if "sigma 1e-02" in line:
            p.send_signal(sig)
            break
    _, err = p.communicate(timeout=300)
    assert p.returncode == code, err
    assert err.strip().splitlines()[-1] == f"interrupted ({sig.name})"
    after = _files(out)
    failure = json.loads(after.pop("failure.json"))
    assert failure["status"] == "interrupted"
    assert after == before
    assert not list(out.glob(".staging-*")) and not (out / ".lock").exists()


def test_a_second_run_into_a_busy_folder_is_refused(good, tmp_path):
    cfg, _ = good
    out = tmp_path / "busy"
    out.mkdir()
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (out / ".lock").write_text(f"{sleeper.pid} identify\n")
        p = _cmd("identify", cfg, "--out", out)
        assert p.returncode == 2
        assert p.stderr.strip() == (f"error: --out {out}: another run (pid {sleeper.pid}) is "
                                    "writing there; wait for it to finish or choose another "
                                    "--out")
    finally:
        sleeper.kill()
        sleeper.wait()
    # a lock left by a dead process is taken over
    p = _cmd("identify", cfg, "--out", out, "--quiet")
    assert p.returncode == 0, p.stderr
    assert not (out / ".lock").exists()


def test_a_different_config_replaces_the_whole_set_and_export_sits_beside_identify(good,
                                                                                   tmp_path):
    cfg, out0 = good
    out = tmp_path / "out"
    subprocess.run(["cp", "-r", str(out0), str(out)], check=True)
    assert _cmd("export", cfg, "--out", out, "--quiet").returncode == 0
    m = json.loads((out / "manifest.json").read_text())
    assert set(m["runs"]) == {"identify", "export"}
    assert (out / "result.json").exists() and (out / "c" / "prm.c").exists()
    # another pantograph into the same folder: nothing of the first one stays
    other = _config(tmp_path / "other", t_end=5.0)
    assert _cmd("identify", other, "--out", out, "--quiet").returncode == 0
    m = json.loads((out / "manifest.json").read_text())
    assert set(m["runs"]) == {"identify"} and not (out / "c").exists()
    assert set(_files(out)) == set(m["runs"]["identify"]["files"]) | {"manifest.json"}


@pytest.mark.parametrize("make,message", [
    (lambda tmp: (tmp / "afile").write_text("x") and tmp / "afile", "is a file, not a folder"),
    (lambda tmp: "/proc/panto_out", "cannot create the folder"),
])
def test_unusable_out_is_refused_before_any_work(tmp_path, capfd, make, message):
    out = make(tmp_path)
    code, _, err = _in_process(capfd, identify.main, DSA150, "--out", out)
    assert code == 2 and message in err
    assert len(err.strip().splitlines()) == 1  # no progress: nothing was computed


@pytest.mark.parametrize("target", ["real", "gone"])
def test_out_that_is_a_symbolic_link_is_refused_and_not_followed(tmp_path, capfd, target):
    # --out a link to a folder once wrote the run into the link's target; a dangling link
    # would have created its target
    real = tmp_path / target
    if target == "real":
        real.mkdir()
    link = tmp_path / "link"
    link.symlink_to(real)
    code, _, err = _in_process(capfd, pam.main, DSA150, "--out", link)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: --out {link}: is a symbolic link"), err
    assert link.is_symlink()
    assert (sorted(real.iterdir()) == []) if target == "real" else not real.exists()


@pytest.mark.parametrize("edit,message", [
    ({"D_c": float("nan")}, "prm.D_c: must be finite"),
    ({"m_a": -3.0}, "prm.m_a: must be > 0"),
    ({"D_c": True}, "prm.D_c: must be a number, got True"),
    ({"F_c": -0.1}, "prm.F_c: must be >= 0"),
])
def test_export_validates_the_result(good, tmp_path, capfd, edit, message):
    _, out0 = good
    r = json.loads((out0 / "result.json").read_text())
    r["prm"].update(edit)
    res = tmp_path / "result.json"
    res.write_text(json.dumps(r))
    out = tmp_path / "out"
    code, stdout, err = _in_process(capfd, export.main, DSA150, "--result", res, "--out", out)
    assert code == 2 and message in err, err
    assert not out.exists() and "nan" not in stdout


@pytest.mark.parametrize("step", ["nan", "inf", "-1", "0"])
def test_export_step_must_be_finite_and_positive(tmp_path, capfd, step):
    code, _, err = _in_process(capfd, export.main, DSA150, "--step", step, "--out", tmp_path / "o")
    assert code == 2 and "--step: must be a finite step > 0 s" in err


def test_measurement_record_in_mm_and_ms_with_pretrigger_is_fitted(tmp_path):
    # The same record as a test stand writes it: ms, mm, 500 pre-trigger samples, an offset.
    t, y, _ = simulate_step(PRM, -20.0, 100.0, 6.0, 1e-3)
    tt = np.concatenate([np.arange(-500, 0) * 1e-3, t]) + 0.5
    yy = np.concatenate([np.zeros(500), y]) + 0.0123
    (tmp_path / "rec.csv").write_text("time;disp\nms;mm\n" + "".join(
        f"{a * 1e3:.3f};{b * 1e3:.7f}\n" for a, b in zip(tt, yy)))
    cfg = {"measurement": {"csv": "rec.csv", "static_contact_force_N": 100.0,
                           "force_step_N": -20.0, "time_column": "time",
                           "displacement_column": "disp", "time_unit": "ms",
                           "displacement_unit": "mm", "step_time_s": 0.5},
           "prm": {"fixed": {"m_b": PRM.m_b, "K_d": PRM.K_d, "D_d": PRM.D_d}}}
    (tmp_path / "lab.yaml").write_text(yaml.safe_dump(cfg))
    p = _cmd("identify", tmp_path / "lab.yaml", "--out", tmp_path / "out", "--quiet")
    assert p.returncode == 0, p.stderr
    r = json.loads((tmp_path / "out" / "result.json").read_text())
    for k in ("m_a", "K_c", "D_c", "F_c"):
        assert r["prm"][k] == pytest.approx(getattr(PRM, k), rel=0.01), k


def test_a_commands_extra_inputs_do_not_make_the_folder_anothers(tmp_path):
    # interaction reads a catenary case besides the pantograph config: its run sits beside
    # identify's in the config's folder, it does not replace it
    from panto_casadi.outputs import RunFolder

    cfg, cat, out = tmp_path / "c.yaml", tmp_path / "cat.yaml", tmp_path / "out"
    cfg.write_text("a: 1\n")
    cat.write_text("b: 2\n")
    with RunFolder(out, "identify", cfg) as f:
        (f.dir / "result.json").write_text("{}")
        f.commit()
    with RunFolder(out, "interaction", cfg, inputs=(cat,)) as f:
        (f.dir / "interaction.json").write_text("{}")
        f.commit()
    m = json.loads((out / "manifest.json").read_text())
    assert set(m["runs"]) == {"identify", "interaction"}
    assert (out / "result.json").exists() and (out / "interaction.json").exists()
    assert str(cat) in m["runs"]["interaction"]["inputs"]
