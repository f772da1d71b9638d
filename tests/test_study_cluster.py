"""Design studies of the real chain: a Dask LocalCluster gives the local pool's rows bit for bit,
a worker killed midway loses and duplicates nothing, an interrupted study resumes with only
the missing variants.

A 4 s step horizon and 6 variants keep this quick: the grid varies the force step and the
shooting interval, which leave the PAM's compiled time step (and so the compile cache) alone;
the two variants with a zero force step fail at once (a bad value) and must come back as rows.
"""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time

import pytest
import yaml
from conftest import DSA150

from panto_casadi import config, study
from panto_casadi.cli import run
from panto_casadi.pipeline import run_study
from panto_casadi.studies import design as dm
from panto_casadi.studies.engines import DaskEngine, LocalEngine
from panto_casadi.studies.journal import NAME, Journal
from panto_casadi.studies.runner import FIELDS

distributed = pytest.importorskip("distributed")

VARY = ["step.delta_Fy=-24:0:3", "identify.shooting_interval_s=0.02:0.025:2"]
KEYS = ("step.delta_Fy", "identify.shooting_interval_s")
COLUMNS = ("variant", *KEYS, *(f for f in FIELDS if f != "wall_s"))
HORIZON = 4.0


@pytest.fixture(scope="module")
def study_config(tmp_path_factory):
    data = config.read_yaml(DSA150)
    data["step"]["horizon"] = HORIZON
    path = tmp_path_factory.mktemp("study") / "short.yaml"
    path.write_text(yaml.safe_dump(data))
    cfg = config.load(path)
    data["name"] = cfg.name
    return path, data, cfg, dm.grid([dm.parse_vary(cfg, v) for v in VARY])


@pytest.fixture(scope="module")
def local_rows(study_config):
    _, data, cfg, design = study_config
    return run_study(data, design, LocalEngine(2), cfg=cfg).rows


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as c:
        yield c


def _key(v) -> str:
    """A cell as study.csv writes it: exact repr, empty for NaN."""
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(v)
    return str(v)


def _results(rows) -> list[list[str]]:
    """Every cell but the wall time, exactly."""
    return [[_key(r[f]) for f in COLUMNS] for r in rows]


def test_local_pool_study_rows(local_rows):
    assert [r["status"] for r in local_rows] == ["ok"] * 4 + ["failed"] * 2
    assert all("delta_Fy: must be nonzero" in r["message"] for r in local_rows[4:])
    assert [(r["step.delta_Fy"], r["identify.shooting_interval_s"]) for r in local_rows] == [
        (-24.0, 0.02), (-24.0, 0.025), (-12.0, 0.02), (-12.0, 0.025), (0.0, 0.02),
        (0.0, 0.025)]
    for r in local_rows[:4]:
        assert r["m_a"] == pytest.approx(15.1, rel=0.05) and r["nrmse"] < 0.01


def test_dask_cluster_gives_the_local_rows_bit_for_bit(study_config, local_rows, cluster,
                                                       tmp_path, capsys):
    path = study_config[0]
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as e:
        run(study.main, [str(path), *sum((["--vary", v] for v in VARY), []), "--out", str(out),
                         "--scheduler", cluster.scheduler_address])
    std = capsys.readouterr()
    assert e.value.code == 1, std.err  # the two zero-step variants failed
    assert f"2 Dask workers at {cluster.scheduler_address}" in std.out
    assert "6/6 variants" in std.err and "ETA" in std.err
    with open(out / "study.csv") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == ["variant", *KEYS, *FIELDS]
    got = [[r[f] for f in COLUMNS] for r in rows]
    assert got == _results(local_rows)
    summary = json.loads((out / "study.json").read_text())
    assert summary["design"]["kind"] == "grid" and summary["ok"] == 4
    assert set(summary["sensitivity"]["slope_fd"]["m_a"]) == set(KEYS)
    assert (out / "study.png").stat().st_size > 10_000
    assert len(Journal(out / NAME).read()) == 6


def test_a_worker_killed_midway_loses_and_repeats_nothing(study_config, local_rows, cluster,
                                                          tmp_path):
    _, data, cfg, design = study_config
    engine = DaskEngine(cluster.scheduler_address)
    client = engine.client
    killed = []

    def kill_a_busy_worker(_i, _row):
        if killed:
            return
        busy = [w for w, keys in client.processing().items() if keys]
        if busy:
            os.kill(client.run(os.getpid)[busy[0]], signal.SIGKILL)
            killed.append(busy[0])

    journal = Journal(tmp_path / NAME)
    try:
        res = run_study(data, design, engine, journal, on_done=kill_a_busy_worker, cfg=cfg)
    finally:
        journal.close()
        engine.close()
    assert killed
    assert _results(res.rows) == _results(local_rows)
    lines = (tmp_path / NAME).read_text().splitlines()[1:]
    assert sorted(json.loads(s)["variant"] for s in lines) == list(range(len(design)))


def test_an_interrupted_study_resumes_with_only_the_missing_variants(study_config, local_rows,
                                                                     tmp_path):
    path = study_config[0]
    out = tmp_path / "out"
    journal = out / NAME
    cmd = [sys.executable, "-m", "panto_casadi.study", str(path),
           *sum((["--vary", v] for v in VARY), []), "--out", str(out), "--workers", "1"]

    def records() -> int:
        try:
            return journal.read_text().count("\n") - 1
        except FileNotFoundError:
            return 0

    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while records() < 2 and p.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    first = journal.read_text().splitlines()
    k = len(first) - 1
    assert 2 <= k < 6
    assert not (out / "study.csv").exists()
    assert json.loads((out / "failure.json").read_text())["status"] == "interrupted"

    p2 = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert p2.returncode == 1, p2.stderr
    assert f"{k} from the journal" in p2.stdout and f"{k}/6 variants" in p2.stderr
    lines = journal.read_text().splitlines()
    assert lines[:len(first)] == first  # append-only
    assert sorted(json.loads(s)["variant"] for s in lines[1:]) == list(range(6))
    with open(out / "study.csv") as f:
        rows = list(csv.DictReader(f))
    got = [[r[f] for f in COLUMNS] for r in rows]
    assert got == _results(local_rows)
    assert not (out / "failure.json").exists()


def test_a_sampled_study_end_to_end(study_config, tmp_path, capsys):
    path = study_config[0]
    out = tmp_path / "out"
    argv = [str(path), "--spread", "step.delta_Fy=±20%", "--spread",
            "identify.shooting_interval_s=~10%", "--samples", "3", "--seed", "7", "--workers",
            "1", "--out", str(out), "--quiet"]
    with pytest.raises(SystemExit) as e:
        run(study.main, argv)
    std = capsys.readouterr()
    assert e.value.code == 0, std.err
    assert std.err == ""  # --quiet
    summary = json.loads((out / "study.json").read_text())
    assert summary["design"]["kind"] == "lhs" and summary["design"]["seed"] == 7
    assert "slope_fd" not in summary["sensitivity"]
    with open(out / "study.csv") as f:
        rows = list(csv.DictReader(f))
    assert [r["status"] for r in rows] == ["ok"] * 3
    assert all(-24 <= float(r["step.delta_Fy"]) <= -16 for r in rows)
    # the same command again: every variant from the journal, the same rows
    with pytest.raises(SystemExit) as e:
        run(study.main, argv)
    assert e.value.code == 0 and "3 from the journal" in capsys.readouterr().out
    with open(out / "study.csv") as f:
        assert list(csv.DictReader(f)) == rows
