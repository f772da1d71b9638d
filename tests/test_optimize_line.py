"""Design optimization of the real chain on a short line: the command end to end (outputs,
optimum.yaml, the PAM confirmation, a rerun wholly from the journal) and a Dask LocalCluster
giving the local pool's evaluations bit for bit.

Kept quick: a 4 s step horizon, a 3-span line with 2 m elements and a 2 ms step at 100 km/h,
one variable (the lower-arm joint's viscous coefficient, whose frame damping the PRM sees as
D_c), a budget of 3 evaluations (the baseline and COBYQA's two initial steps).
"""

from __future__ import annotations

import csv
import json
import math

import pytest
import yaml
from conftest import DSA150

from panto_casadi import config, optimization, optimize
from panto_casadi.catenary import config as catenary_config
from panto_casadi.cli import run
from panto_casadi.studies import optimize as op
from panto_casadi.studies.engines import DaskEngine

VARY = "pam.joints.joint1.viscous=0.48:60"
SPEED = 100.0


@pytest.fixture(scope="module")
def short(tmp_path_factory):
    d = tmp_path_factory.mktemp("optline")
    data = config.read_yaml(DSA150)
    data["step"]["horizon"] = 4.0
    (d / "short.yaml").write_text(yaml.safe_dump(data))
    line = config.read_yaml(DSA150.parent / "catenary_en50318.yaml")
    line["catenary"]["n_spans"] = 3
    line["analysis"].update(first_span=2, last_span=2)
    line["numerics"].update(element_length=2.0, time_step=2e-3)
    (d / "line.yaml").write_text(yaml.safe_dump(line))
    return d


@pytest.fixture(scope="module")
def command_run(short):
    out = short / "out"
    argv = [str(short / "short.yaml"), "--catenary", str(short / "line.yaml"), "--speeds",
            f"{SPEED:g}", "--vary", VARY, "--budget", "3", "--workers", "2", "--out", str(out)]
    with pytest.raises(SystemExit) as e:
        run(optimize.main, argv)
    return argv, out, e.value.code


def test_command_end_to_end(command_run, capsys):
    _, out, code = command_run
    assert code == 0
    summary = json.loads((out / "optimize.json").read_text())
    evals = summary["evaluations"]
    assert len(evals) == 3 and evals[0]["values"] == {"pam.joints.joint1.viscous": 0.48}
    for e in evals:  # the objective from the statistics, recomputed here
        st = e["row"]["speeds"][f"{SPEED:g}"]
        assert e["objective"] == pytest.approx(st["std_N"] / st["mean_N"], rel=1e-12)
        assert e["feasible"] == (st["loss_percent"] == 0 and st["stat_min_N"] > 0)
    feasible = [e for e in evals if e["feasible"]]
    best = min(feasible, key=lambda e: e["objective"])
    assert summary["best"]["n"] == best["n"]
    # more frame damping, less force variation on this line: the best is not the baseline
    assert best["values"]["pam.joints.joint1.viscous"] > 0.48
    assert best["row"]["D_c"] > evals[0]["row"]["D_c"]
    # the confirmation ran the two PAMs: their static forces are those of the PRM rows
    conf = summary["confirmation"]
    assert conf["baseline"]["status"] == conf["optimum"]["status"] == "ok"
    assert conf["optimum"]["F_static_N"] == pytest.approx(best["row"]["F_static_N"], rel=1e-12)
    pam_std = conf["optimum"]["speeds"][f"{SPEED:g}"]["std_N"]
    assert pam_std == pytest.approx(best["row"]["speeds"][f"{SPEED:g}"]["std_N"], rel=0.1)
    # optimum.yaml: a valid config with the best value, marked as the optimizer's
    text = (out / "optimum.yaml").read_text()
    assert "viscous: " in text and "# optimizer: was 0.48, bounds 0.48..60" in text
    cfg = config.load(out / "optimum.yaml")
    assert cfg.pam.joints.joint1.viscous == best["values"]["pam.joints.joint1.viscous"]
    # another design: its own name (its own results folder) and no Table 2 beside it
    assert cfg.name == "dsa150_optimum" and not cfg.paper_table2
    with open(out / "history.csv") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["n"]) for r in rows] == [1, 2, 3]
    assert float(rows[1]["objective"]) == evals[1]["objective"]
    for name in ("convergence.png", "contact_force.png"):
        assert (out / name).stat().st_size > 10_000


def test_a_rerun_is_taken_wholly_from_the_journal(command_run, capsys):
    argv, out, _ = command_run
    before = json.loads((out / "optimize.json").read_text())
    with pytest.raises(SystemExit) as e:
        run(optimize.main, argv)
    std = capsys.readouterr()
    assert e.value.code == 0
    assert "3 evaluations (3 from the journal)" in std.out
    after = json.loads((out / "optimize.json").read_text())
    assert after["evaluations"] == before["evaluations"]
    assert after["confirmation"] == before["confirmation"]


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as c:
        yield c


def _trace(short, engine):
    cfg = config.load(short / "short.yaml")
    data = config.read_yaml(short / "short.yaml")
    data["name"] = cfg.name
    case = catenary_config.load(short / "line.yaml")
    case_data = optimization.line_mapping(config.read_yaml(short / "line.yaml"), case)
    goal = optimization.Goal(speeds=(SPEED,))
    variables = [op.parse_variable(cfg, VARY)]

    def args_of(values):
        return (optimization.design_config(data, values, cfg), case_data, goal.speeds), \
            json.dumps(values)

    return op.optimize(variables, optimization.evaluate_design, args_of,
                       lambda b, r: optimization.score(goal, b, r), engine,
                       n_margins=len(optimization.MARGINS),
                       options=op.OptimizerOptions(budget=3))


def test_dask_cluster_gives_the_local_pools_evaluations_bit_for_bit(short, command_run,
                                                                    cluster):
    """The command ran on the local pool (2 workers); the same optimization on a Dask
    LocalCluster gives the same evaluations, every value bit for bit (through JSON, which
    writes floats exactly)."""
    _, out, _ = command_run
    local = json.loads((out / "optimize.json").read_text())["evaluations"]
    engine = DaskEngine(cluster.scheduler_address)
    try:
        dask = _trace(short, engine)
    finally:
        engine.close()

    def strip(row):
        return {k: v for k, v in row.items() if k != "wall_s"}

    got = json.loads(json.dumps([{"values": e.values, "row": strip(e.row),
                                  "objective": e.score.objective} for e in dask.evaluations]))
    want = [{"values": e["values"], "row": strip(e["row"]), "objective": e["objective"]}
            for e in local]
    assert len(want) == 3 and all(e["row"]["status"] == "ok" for e in want)
    assert got == want
    assert not any(math.isnan(e["objective"]) for e in want)
