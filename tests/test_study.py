"""Design studies without the PAM: designs, sensitivities on synthetic responses, the journal,
the resume logic, the pool's worker retry, and every bad input of the command."""

from __future__ import annotations

import json
import math
import os
import warnings
from pathlib import Path

import numpy as np
import pytest
from conftest import DSA150

from panto_casadi import config as config_mod
from panto_casadi import pool, study
from panto_casadi.cli import run
from panto_casadi.errors import InputError
from panto_casadi.studies import design as dm
from panto_casadi.studies import engines, report, runner, sensitivity
from panto_casadi.studies.journal import Journal

# ----------------------------------------------------------------------------- sensitivities


def test_grid_slopes_of_a_linear_response_are_exact():
    levels = [np.linspace(0.1, 0.5, 3), np.linspace(10.0, 16.0, 4), np.array([-2.0, 3.0])]
    b = np.array([3.0, -0.5, 7.0])
    X = np.array(np.meshgrid(*levels, indexing="ij"))
    Y = 2.0 + np.tensordot(b, X, axes=1)
    np.testing.assert_allclose(sensitivity.grid_slopes(levels, Y), b, rtol=1e-12)
    # failed variants (NaN) leave the remaining pairs' slopes exact
    Y[1, 2, 0] = np.nan
    np.testing.assert_allclose(sensitivity.grid_slopes(levels, Y), b, rtol=1e-12)
    # an interaction: the slope along x1 is 3 + 0.2 x2, averaged over x2's levels
    Yi = 2.0 + np.tensordot(b, X, axes=1) + 0.2 * X[0] * X[1]
    s = sensitivity.grid_slopes(levels, Yi)
    assert s[0] == pytest.approx(3.0 + 0.2 * levels[1].mean(), rel=1e-12)


def test_one_level_has_no_slope():
    s = sensitivity.grid_slopes([np.array([1.0]), np.array([0.0, 1.0])], np.array([[1.0, 3.0]]))
    assert math.isnan(s[0]) and s[1] == pytest.approx(2.0)


@pytest.mark.parametrize("n_ok", [0, 1, 2])
def test_regression_of_too_few_successes_is_nan_without_numpy_warnings(n_ok):
    # a study whose variants all (or all but one or two) failed: NaN sensitivities, and no
    # RuntimeWarning of NumPy's on stderr (an empty mean and std warn)
    X = np.array([[1.0, 2.0], [2.0, 1.0], [3.0, 5.0], [4.0, 3.0]])
    y = np.full(4, np.nan)
    y[:n_ok] = [1.0, 3.0][:n_ok]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = sensitivity.regression(X, y)
    assert r["n"] == n_ok and math.isnan(r["r2"])
    assert np.isnan(r["src"]).all() and np.isnan(r["slope"]).all()


def test_regression_of_a_linear_response():
    rng = np.random.default_rng(1)
    X = rng.normal(size=(50, 3)) * [1.0, 10.0, 0.1] + [5.0, 100.0, 1.0]
    b = np.array([2.0, -0.3, 40.0])
    y = 1.0 + X @ b
    r = sensitivity.regression(X, y)
    np.testing.assert_allclose(r["slope"], b, rtol=1e-10)
    # SRC_j = b_j sigma(x_j) / sigma(y), and R^2 = 1 for an exact linear response
    np.testing.assert_allclose(r["src"], b * X.std(axis=0) / y.std(), rtol=1e-10)
    assert r["r2"] == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(r["elasticity"], b * X.mean(axis=0) / y.mean(), rtol=1e-10)


def test_study_sensitivities_recover_the_slopes_of_a_toy_grid():
    """The report on a grid whose "PRM" is a known linear function of the keys."""
    keys = [dm.Key("a.x", 1.0, False), dm.Key("a.y", 2.0, False)]
    d = dm.grid([dm.Levels(keys[0], 0.5, 1.5, 3), dm.Levels(keys[1], 1.0, 4.0, 4)])
    slopes = {"m_a": (4.0, -1.0), "K_c": (0.01, 0.0), "D_c": (0.0, 0.2), "F_c": (-3.0, 2.5)}
    rows = []
    for i in range(len(d)):
        x, y = d.points[i]
        rows.append({"variant": i, "a.x": x, "a.y": y, "status": "ok",
                     **{p: 10 + sx * x + sy * y for p, (sx, sy) in slopes.items()}})
    rows[5]["status"] = "failed"  # a failed variant is left out, the slopes stay exact
    sens = report.sensitivities(d, rows)
    for p, (sx, sy) in slopes.items():
        assert sens["slope_fd"][p]["a.x"] == pytest.approx(sx, rel=1e-12, abs=1e-15)
        assert sens["slope_fd"][p]["a.y"] == pytest.approx(sy, rel=1e-12, abs=1e-15)
        assert sens["slope"][p]["a.x"] == pytest.approx(sx, rel=1e-9, abs=1e-12)
        assert sens["variants_used"][p] == len(d) - 1
    assert sens["src"]["K_c"]["a.y"] == pytest.approx(0, abs=1e-9)
    json.dumps(sens, allow_nan=False)  # strict JSON: undefined values are null
    fig = report.figure(d, rows, sens, "toy")
    assert len(fig.axes) == 4 + 4 * 2


# ----------------------------------------------------------------------------- designs


def test_grid_is_full_factorial_first_key_slowest(dsa150):
    a = dm.parse_vary(dsa150, "pam.joints.joint3.dry=0.1:0.2:3")
    b = dm.parse_vary(dsa150, "step.delta_Fy=-25:-15:2")
    d = dm.grid([a, b])
    assert d.points.tolist() == [[0.1, -25], [0.1, -15], [0.15, -25], [0.15, -15],
                                 [0.2, -25], [0.2, -15]]
    assert a.key.nominal == 0.15 and b.key.nominal == -20


@pytest.mark.parametrize("method", ["lhs", "mc"])
def test_samples_are_seeded(dsa150, method):
    f = [dm.parse_spread(dsa150, "pam.bodies.upper_arm.mass=±10%"),
         dm.parse_spread(dsa150, "pam.joints.joint1.dry=~5%")]
    d1, d2 = dm.sample(f, 20, method, seed=3), dm.sample(f, 20, method, seed=3)
    assert np.array_equal(d1.points, d2.points)
    assert not np.array_equal(d1.points, dm.sample(f, 20, method, seed=4).points)
    assert np.all(np.abs(d1.points[:, 0] / 14.3 - 1) <= 0.1)


def test_latin_hypercube_hits_every_stratum_once(dsa150):
    f = [dm.parse_spread(dsa150, "pam.bodies.upper_arm.mass=+-10%"),
         dm.parse_spread(dsa150, "pam.geometry.R1=±2%")]
    n = 16
    d = dm.sample(f, n, "lhs", seed=0)
    for j, (x0, p) in enumerate([(14.3, 0.1), (0.92, 0.02)]):
        u = (d.points[:, j] / x0 - 1) / p / 2 + 0.5  # back to (0, 1)
        assert sorted(np.floor(u * n).astype(int)) == list(range(n))


def test_normal_spread_has_sigma_p_percent(dsa150):
    f = dm.parse_spread(dsa150, "pam.bodies.upper_arm.mass=~10%")
    x = dm.sample([f], 4000, "lhs", seed=0).points[:, 0]
    assert x.mean() == pytest.approx(14.3, rel=2e-3)
    assert x.std() == pytest.approx(1.43, rel=0.02)


def test_variant_sets_keys_without_touching_the_base(dsa150):
    data = {"pam": {"geometry": {"pivot2": [0.2, 0.0]}}}
    d = dm.Design("grid", (dm.Levels(dm.Key("pam.geometry.pivot2[0]", 0.2, False), 0.3, 0.3,
                                     1),
                           dm.Levels(dm.Key("identify.sigmas[2]", 1e-8, False), 1e-9, 1e-9,
                                     1),
                           dm.Levels(dm.Key("step.substeps", 1, True), 2, 2, 1)),
                  np.array([[0.3, 1e-9, 2.0]]))
    v = dm.variant(data, d, 0, dsa150)
    assert v["pam"]["geometry"]["pivot2"] == [0.3, 0.0]
    assert v["identify"]["sigmas"] == [1e-2, 1e-5, 1e-9]  # the default list, one element set
    assert v["step"]["substeps"] == 2 and isinstance(v["step"]["substeps"], int)
    assert data == {"pam": {"geometry": {"pivot2": [0.2, 0.0]}}}
    assert dm.fingerprint(v) != dm.fingerprint(data)
    assert dm.fingerprint(v) == dm.fingerprint(json.loads(json.dumps(v)))


@pytest.mark.parametrize("text, match", [
    ("pam.joints.joint9.dry=0:1:2", "unknown key"),
    ("pam.joints.joint1.wet=0:1:2", "unknown key"),
    ("name=0:1:2", "not a numeric key"),
    ("identify.linear_solver=0:1:2", "not a numeric key"),
    ("pam.geometry=0:1:2", "is a section"),
    ("pam.geometry.pivot2=0:1:2", "is a list"),
    ("pam.geometry.pivot2[2]=0:1:2", "has 2 elements"),
    ("pam.geometry.R1.x=0:1:2", "is a number"),
    ("prm.fixed.m_b=10:12:2", "not set in the config"),
    ("pam..R1=0:1:2", "not a key path"),
    ("pam.geometry.R1=0.9:1.0", "expected KEY=LO:HI:N"),
    ("pam.geometry.R1", "expected KEY=LO:HI:N"),
    ("pam.geometry.R1=a:1:2", "LO and HI must be numbers"),
    ("pam.geometry.R1=0.9:1.0:2.5", "N must be a whole number"),
    ("pam.geometry.R1=0.9:1.0:0", "N must be >= 1"),
    ("pam.geometry.R1=0.9:1.0:1", "N = 1 is one level"),
    ("pam.geometry.R1=1.0:0.9:3", "LO must be below HI"),
    ("pam.geometry.R1=nan:1:3", "finite"),
    ("step.substeps=1:2:3", "integer"),
])
def test_bad_vary(dsa150, text, match):
    with pytest.raises(InputError, match=match) as e:
        dm.parse_vary(dsa150, text)
    assert str(e.value).startswith("--vary ") and "\n" not in str(e.value)


@pytest.mark.parametrize("text, match", [
    ("pam.geometry.R1=10%", "expected KEY=±P%"),
    ("pam.geometry.R1=±10", "expected KEY=±P%"),
    ("pam.geometry.R1=±x%", "expected KEY=±P%"),
    ("pam.geometry.R1=±0%", "P must be > 0"),
    ("pam.geometry.R1=±150%", "P must be > 0 and < 100"),
    ("pam.panhead_springs.dry=±10%", "is 0 in the config"),
    ("step.substeps=±10%", "integer"),
    ("pam.joints.joint1=±10%", "is a section"),
])
def test_bad_spread(dsa150, text, match):
    with pytest.raises(InputError, match=match) as e:
        dm.parse_spread(dsa150, text)
    assert str(e.value).startswith("--spread ")


def test_huge_designs_are_refused(dsa150):
    f = [dm.parse_vary(dsa150, f"pam.joints.joint{j}.dry=0.1:0.2:10") for j in (1, 2, 3, 4, 5)]
    with pytest.raises(InputError, match="100,000 variants, more than the limit of 10,000"):
        dm.grid(f)
    with pytest.raises(InputError, match="--samples"):
        dm.sample([dm.parse_spread(dsa150, "pam.geometry.R1=±1%")], 10_001)


# ----------------------------------------------------------------------------- journal, resume


def test_journal_cuts_a_torn_line_and_keeps_the_first_record(tmp_path):
    j = Journal(tmp_path / "study.journal.jsonl")
    j.append("k1", 0, {"x": 1.0}, {"m_a": 15.0, "status": "ok"})
    j.append("k1", 0, {"x": 1.0}, {"m_a": 99.0, "status": "ok"})
    j.close()
    with open(j.path, "a") as f:
        f.write('{"key": "k2", "variant": 1, "row": {"m_a"')  # killed mid-write
    recs = Journal(j.path).read()
    assert list(recs) == ["k1"] and recs["k1"]["row"]["m_a"] == 15.0
    j2 = Journal(j.path)
    j2.append("k2", 1, {}, {"m_a": math.nan, "status": "failed"})
    j2.close()
    lines = j.path.read_text().splitlines()
    assert json.loads(lines[0])["journal"] == "panto_casadi.study"
    assert [json.loads(s)["key"] for s in lines[1:]] == ["k1", "k1", "k2"]
    assert math.isnan(Journal(j.path).read()["k2"]["row"]["m_a"])


class Recording:
    """An engine that runs tasks here and records what it was given."""

    def __init__(self):
        self.ran = []

    def imap(self, task, args):
        for i, a in enumerate(args):
            self.ran.append(a)
            yield i, task(*a)


def _square(x):
    return {"y": x * x}


def test_execute_runs_only_what_the_journal_lacks(tmp_path):
    j = Journal(tmp_path / "j.jsonl")
    args = [(1,), (2,), (3,), (2,)]  # the last is the same variant as the second
    keys = ["a", "b", "c", "b"]
    first = Recording()
    seen = []
    with pytest.raises(KeyboardInterrupt):
        def stop_after_one(i, row):
            seen.append(i)
            raise KeyboardInterrupt
        runner.execute(_square, args, first, None, on_done=stop_after_one, keys=keys,
                       journal=j)
    assert first.ran == [(1,)] and seen == [0]
    again = Recording()
    res, resumed = runner.execute(_square, args, again, None, keys=keys, journal=j)
    j.close()
    assert resumed == 1 and again.ran == [(2,), (3,)]
    assert res == [{"y": 1}, {"y": 4}, {"y": 9}, {"y": 4}]
    assert sorted(r["key"] for r in Journal(j.path).read().values()) == ["a", "b", "c"]
    assert len(j.path.read_text().splitlines()) == 1 + 3


def _row_of_mapping(data, _jit):
    """A stand-in variant task: its row says which step force it was given."""
    return {**runner.failed_row(""), "status": "ok", "m_a": float(data["step"]["delta_Fy"])}


def test_a_reporting_flag_is_not_part_of_a_variants_journal_key(tmp_path):
    # paper_table2 changes the identify report only: toggled, the study resumes every variant
    data = config_mod.read_yaml(DSA150)
    data["name"] = "dsa150"
    cfg = config_mod.from_dict(data)
    design = dm.grid([dm.parse_vary(cfg, "step.delta_Fy=-24:-12:3")])
    assert data["paper_table2"] is True
    with Journal(tmp_path / "j.jsonl") as j:
        first = Recording()
        res = runner.run_study(_row_of_mapping, data, design, first, j, cfg=cfg)
    assert len(first.ran) == 3 and res.resumed == 0
    off = {**data, "paper_table2": False}
    with Journal(tmp_path / "j.jsonl") as j:
        again = Recording()
        res2 = runner.run_study(_row_of_mapping, off, design, again, j, cfg=cfg)
        assert again.ran == [] and res2.resumed == 3
        assert [r["m_a"] for r in res2.rows] == [-24.0, -18.0, -12.0]
        # a key that changes the numbers is part of the key: run again
        moved = {**data, "step": {**data["step"], "horizon": 10.0}}
        third = Recording()
        res3 = runner.run_study(_row_of_mapping, moved, design, third, j, cfg=cfg)
    assert len(third.ran) == 3 and res3.resumed == 0
    assert config_mod.computed(data) == config_mod.computed(off)
    assert "paper_table2" not in config_mod.computed(data) and "pam" in config_mod.computed(data)


class Losing:
    """An engine whose workers die on every attempt of the task with argument 2."""

    def imap(self, task, args):
        for i, a in enumerate(args):
            yield i, (pool.WorkerLost("died") if a == (2,) else task(*a))


def test_a_lost_variant_is_a_row_but_not_journaled(tmp_path):
    j = Journal(tmp_path / "j.jsonl")
    res, _ = runner.execute(_square, [(1,), (2,)], Losing(), lambda i, e: {"lost": str(e)},
                            keys=["a", "b"], journal=j)
    j.close()
    assert res == [{"y": 1}, {"lost": "died"}]
    assert list(Journal(j.path).read()) == ["a"]  # the next run tries "b" again


# ----------------------------------------------------------------------------- the pool


def die_once(marker: str, x: int) -> int:
    """Kills its own worker process the first time it runs (a worker killed mid-task)."""
    path = Path(marker)
    if not path.exists():
        path.write_text("died")
        os.kill(os.getpid(), 9)
    return x * 10


def die_on_one(x: int) -> int:
    if x == 1:
        os.kill(os.getpid(), 9)
    return x


def test_pool_reruns_only_the_task_of_a_killed_worker(tmp_path):
    marker = tmp_path / "marker"
    args = [(str(tmp_path / f"none{i}"), i) for i in range(5)]
    for a in args:
        Path(a[0]).write_text("already")  # these never die
    args[2] = (str(marker), 2)
    got = list(pool.imap_unordered(die_once, args, workers=2))
    assert sorted(got) == [(i, 10 * i) for i in range(5)]  # each exactly once
    assert marker.read_text() == "died"


def test_pool_gives_up_a_task_that_kills_every_worker():
    done = []
    rows = pool.run_all(die_on_one, [(1,), (2,), (3,)], workers=2,
                        on_crash=lambda i, e: str(e), on_done=lambda i, r: done.append(i))
    assert "killed by SIGKILL" in rows[0] and "3 attempts" in rows[0]
    assert rows[1:] == [2, 3] and sorted(done) == [0, 1, 2]


# ----------------------------------------------------------------------------- the command


def test_a_design_with_some_valid_variants_passes_the_check(dsa150):
    # the invalid ones come back as failed rows of the study; only an all-invalid design is
    # refused
    data = config_mod.read_yaml(DSA150)
    mixed = dm.from_options(dsa150, ["pam.bodies.panhead.mass=-1:5:3"], [], None, None, None)
    dm.check_variants(data, mixed, "--vary", dsa150)
    bad = dm.from_options(dsa150, ["pam.bodies.panhead.mass=-2:-1:2",
                                   "pam.geometry.R1=0.9:1.0:2"], [], None, None, None)
    with pytest.raises(InputError, match=r"^--vary: all 4 variants are invalid configs; "
                                         r"variant 0 \(pam.bodies.panhead.mass=-2, "
                                         r"pam.geometry.R1=0.9\): pam.bodies.panhead.mass: "):
        dm.check_variants(data, bad, "--vary", dsa150)


def _run(argv, capsys):
    with pytest.raises(SystemExit) as e:
        run(study.main, argv)
    return e.value.code, capsys.readouterr()


@pytest.mark.parametrize("args, starts", [
    (["--vary", "pam.joints.joint9.dry=0:1:2"], "--vary pam.joints.joint9.dry: unknown key"),
    (["--vary", "name=0:1:2"], "--vary name: not a numeric key"),
    (["--vary", "pam.geometry.R1=0.9:1.0"], "--vary pam.geometry.R1=0.9:1.0: expected"),
    (["--vary", "pam.geometry.R1=0.9:1.0:0"], "--vary pam.geometry.R1=0.9:1.0:0: N must be"),
    (["--spread", "pam.geometry.R1=±ten%", "--samples", "4"], "--spread pam.geometry.R1=±ten%"),
    (["--spread", "pam.geometry.R1=±1%"], "--samples: needed with --spread"),
    (["--spread", "pam.geometry.R1=±1%", "--samples", "0"], "--samples: must be >= 1"),
    (["--spread", "pam.geometry.R1=±1%", "--samples", "x"], "--samples: expected a whole"),
    (["--spread", "pam.geometry.R1=±1%", "--samples", "20000"], "--samples: 20,000 variants"),
    (["--spread", "pam.geometry.R1=±1%", "--samples", "4", "--sampling", "sobol"],
     "--sampling: must be lhs or mc"),
    (["--vary", "pam.geometry.R1=0.9:1.0:2", "--samples", "4"], "--samples: only with"),
    (["--vary", "pam.geometry.R1=0.9:1.0:2", "--seed", "1"], "--seed: only with"),
    (["--vary", "pam.geometry.R1=0.9:1.0:2", "--spread", "pam.geometry.R2=±1%"],
     "--vary, --spread: give one kind"),
    ([], "--vary or --spread: no design given"),
    # every variant an invalid config: refused before the pool starts or --out is made
    (["--vary", "pam.bodies.panhead.mass=-1:0:2"],
     "--vary: all 2 variants are invalid configs; variant 0 (pam.bodies.panhead.mass=-1): "
     "pam.bodies.panhead.mass: must be > 0"),
    (["--vary", "pam.joints.joint1.dry=0.1:0.2:100", "--vary",
      "pam.joints.joint2.dry=0.1:0.2:101"], "--vary: the grid has 10,100 variants"),
    (["--vary", "pam.geometry.R1=0.9:1.0:2", "--vary", "pam.geometry.R1=1:2:2"],
     "--vary pam.geometry.R1: given twice"),
    (["--vary", "pam.geometry.R1=0.9:1.0:2", "--workers", "0"], "--workers: must be >= 1"),
    (["--vary", "pam.geometry.R1=0.9:1.0:2", "--workers", "2", "--scheduler",
      "tcp://127.0.0.1:1"], "--workers: the cluster's workers"),
])
def test_bad_input_one_line_exit_2_nothing_written(args, starts, tmp_path, capsys):
    out = tmp_path / "out"
    code, std = _run([str(DSA150), "--out", str(out), *args], capsys)
    assert code == 2
    assert std.err.count("\n") == 1 and std.err.startswith(f"error: {starts}"), std.err
    assert not out.exists() and std.out == ""


def test_scheduler_without_distributed_gives_the_install_hint(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr(engines, "distributed_available", lambda: False)
    out = tmp_path / "out"
    code, std = _run([str(DSA150), "--vary", "pam.geometry.R1=0.9:1.0:2", "--scheduler",
                      "tcp://127.0.0.1:8786", "--out", str(out)], capsys)
    assert code == 2 and std.err.count("\n") == 1
    assert std.err.startswith("error: --scheduler:") and "pip install" in std.err
    assert not out.exists()


def test_unreachable_scheduler_is_bad_input(monkeypatch, tmp_path, capsys):
    pytest.importorskip("distributed")
    monkeypatch.setattr(engines, "CONNECT_TIMEOUT_S", 1.0)
    out = tmp_path / "out"
    code, std = _run([str(DSA150), "--vary", "pam.geometry.R1=0.9:1.0:2", "--scheduler",
                      "tcp://127.0.0.1:9", "--out", str(out)], capsys)
    assert code == 2 and std.err.splitlines()[-1].startswith(
        "error: --scheduler tcp://127.0.0.1:9: cannot connect")
    assert not out.exists()


def test_help_explains_every_option(capsys):
    with pytest.raises(SystemExit):
        study.main(["--help"])
    out = capsys.readouterr().out
    for opt in ("--vary", "--spread", "--samples", "--sampling", "--seed", "--scheduler",
                "--workers", "--out", "--quiet", "study.csv", "study.json", "study.png",
                "study.journal.jsonl", "KEY=LO:HI:N", "10,000", "Exit status"):
        assert opt in out, opt


@pytest.mark.parametrize("command", ["study", "optimize"])
@pytest.mark.parametrize("domain", ["frequency", "both"])
def test_a_config_fitted_in_frequency_is_refused_not_identified_in_time(tmp_path, capfd, command,
                                                                        domain):
    # every variant is identified in the time domain: a config that asks for another fit is
    # refused in one line naming the key, before any work and with nothing written
    from conftest import in_process

    from panto_casadi import optimize

    text = Path(DSA150).read_text() + f"\nidentify:\n  domain: {domain}\n"
    cfg = tmp_path / "freq.yaml"
    cfg.write_text(text)
    main = study.main if command == "study" else optimize.main
    extra = ["--vary", "pam.panhead_springs.D7=0.5:1.5:2"] if command == "study" else \
        ["--vary", "pam.panhead_springs.D7=0.5:1.5", "--catenary", "configs/catenary_en50318.yaml",
         "--speeds", "160"]
    code, out, err = in_process(capfd, main, cfg, *extra, "--out", tmp_path / "o")
    assert code == 2, err
    assert err.strip().splitlines() == [f"error: identify.domain: '{domain}', but every variant "
                                        "is identified in the time domain; set identify.domain: "
                                        "time"]
    assert not (tmp_path / "o").exists()
