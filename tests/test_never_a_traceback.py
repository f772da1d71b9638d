"""Property: whatever a user feeds the main job (mutated configs and measured CSVs), it ends
with exit status 0, 2 or 3, at most one error line on stderr and never a traceback, and the
output folder holds either the previous good set or the new complete one, never a mix."""

from __future__ import annotations

import contextlib
import io
import json
import shutil
import tempfile
import time
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from prm_reference import TruePRM, simulate_step

from panto_casadi import identify
from panto_casadi.cli import run

PRM = TruePRM(m_a=11.0, K_c=0.007, D_c=0.9, F_c=1.1, m_b=9.0, K_d=8e-5, D_d=0.6)
BASE = {
    "measurement": {"csv": "rec.csv", "time_column": "t", "displacement_column": "y",
                    "static_contact_force_N": 100.0, "force_step_N": -20.0},
    "prm": {"fixed": {"m_b": PRM.m_b, "K_d": PRM.K_d, "D_d": PRM.D_d}},
}
VALUES = [None, -1, 0, 1, 2.5, 1e300, -1e-9, "abc", "1e-3", [], {}, True, [1, 2], 10**30,
          ".nan", "ms", "mm"]


def _csv_lines() -> list[str]:
    t, y, _ = simulate_step(PRM, -20.0, 100.0, 3.0, 2e-3)
    return ["t,y"] + [f"{a:.6f},{b:.9e}" for a, b in zip(t, y)]


CSV = _csv_lines()


def _paths(d, prefix=()):
    for k, v in d.items():
        yield prefix + (k,)
        if isinstance(v, dict):
            yield from _paths(v, prefix + (k,))


PATHS = list(_paths(BASE)) + [("identify", "max_iter"), ("identify", "sigmas"),
                               ("identify", "shooting_interval_s"), ("measurement", "time_unit"),
                               ("measurement", "offset_m"), ("measurement", "step_time_s"),
                               ("name",), ("bogus",)]


def _mutate_config(data: dict, path: tuple, value, delete: bool) -> dict:
    out = json.loads(json.dumps(data))
    node = out
    for k in path[:-1]:
        if not isinstance(node.get(k), dict):
            node[k] = {}
        node = node[k]
    if delete:
        node.pop(path[-1], None)
    else:
        node[path[-1]] = value
    return out


def _mutate_csv(lines: list[str], edits) -> str:
    lines = list(lines)
    for kind, i, text in edits:
        if not lines and kind != "insert":  # every line deleted: an empty file stays empty
            continue
        i = i % len(lines) if lines else 0
        if kind == "delete":
            del lines[i]
        elif kind == "insert":
            lines.insert(i, text)
        elif kind == "replace":
            lines[i] = text
        elif kind == "truncate":
            lines = lines[:i + 1]
        elif kind == "semicolon":
            lines = [ln.replace(",", ";") for ln in lines]
        elif kind == "bom":
            lines[0] = "\ufeff" + lines[0]
        elif kind == "scale":
            lines = [lines[0]] + [",".join(f"{float(c) * 1e3:g}" if j == 0 else c
                                           for j, c in enumerate(ln.split(",")))
                                  for ln in lines[1:] if ln.count(",") == 1
                                  and _is_number_row(ln)]
    return "\n".join(lines) + "\n"


def _is_number_row(line: str) -> bool:
    try:
        [float(c) for c in line.split(",")]
    except ValueError:
        return False
    return True


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    """A folder holding a good identify set of the base config, to be overwritten."""
    d = tmp_path_factory.mktemp("good")
    (d / "rec.csv").write_text("\n".join(CSV) + "\n")
    (d / "cfg.yaml").write_text(yaml.safe_dump(BASE))
    code, err = _run(d / "cfg.yaml", d / "out")
    assert code == 0, err
    return d / "out"


def _run(cfg: Path, out: Path) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            run(identify.main, [str(cfg), "--out", str(out), "--quiet"])
        except SystemExit as e:
            return int(e.code or 0), err.getvalue()
    return 0, err.getvalue()


def _snapshot(out: Path) -> dict[str, bytes]:
    return {p.relative_to(out).as_posix(): p.read_bytes() for p in out.rglob("*") if p.is_file()}


edits = st.lists(st.tuples(
    st.sampled_from(["delete", "insert", "replace", "truncate", "semicolon", "bom", "scale"]),
    st.integers(0, 10_000),
    st.sampled_from(["", "x,y", "nan,1", "1e400,0", "0.5,abc", "s,m", ";;;", "1,2,3", "-1,0",
                     "\x00", "5,0.5"])), max_size=3)


@settings(max_examples=30, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(path=st.sampled_from(PATHS), value=st.sampled_from(VALUES), delete=st.booleans(),
       mutate_config=st.booleans(), csv_edits=edits)
def test_every_run_ends_cleanly_and_never_mixes_the_folder(good, path, value, delete,
                                                           mutate_config, csv_edits):
    data = _mutate_config(BASE, path, value, delete) if mutate_config else BASE
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        (d / "rec.csv").write_text(_mutate_csv(CSV, csv_edits))
        (d / "cfg.yaml").write_text(yaml.safe_dump(data))
        out = d / "out"
        shutil.copytree(good, out)
        before = _snapshot(out)
        code, err = _run(d / "cfg.yaml", out)
        assert code in (0, 2, 3), err
        assert "Traceback" not in err
        assert len([ln for ln in err.splitlines() if ln.strip()]) <= 1, err
        assert not list(out.glob(".staging-*")) and not (out / ".lock").exists()
        after = _snapshot(out)
        if code == 0:
            listed = set(json.loads(after["manifest.json"])["runs"]["identify"]["files"])
            assert listed == set(after) - {"manifest.json"}, (listed, set(after))
        else:
            after.pop("failure.json", None)
            if code == 2:
                assert "failure.json" not in _snapshot(out)
            assert after == before  # the previous good set, untouched


# --------------------------------------------------------------------------- the other inputs
# The catenary case, the FRF config and its record, a result.json and the study journal: read
# through the one reading layer, whatever they hold they load or are refused in one line
# (exit 2), never a traceback, and within a few seconds.

from conftest import ROOT  # noqa: E402

from panto_casadi import config as config_mod  # noqa: E402
from panto_casadi import results  # noqa: E402
from panto_casadi.catenary import config as catenary_config  # noqa: E402
from panto_casadi.estimation import frf_data  # noqa: E402
from panto_casadi.studies.journal import Journal  # noqa: E402

CASE = yaml.safe_load((ROOT / "configs" / "catenary_en50318.yaml").read_text())
FRF_CFG = yaml.safe_load((ROOT / "configs" / "dsa380_frf.yaml").read_text())
FRF_LINES = (ROOT / "tests" / "data" / "dsa380_frf.csv").read_text().splitlines()
HOSTILE = VALUES + [10**400, -10**400, "../../x", "/abs", "n" * 300, [[[[[]]]]], 1e-300,
                    "mumps; rm -rf /", {"a": {"b": {"c": 1}}}]


def _leaf_paths(d, prefix=()):
    for k, v in d.items():
        yield prefix + (k,)
        if isinstance(v, dict):
            yield from _leaf_paths(v, prefix + (k,))


def _ends_cleanly(load) -> tuple[int, str]:
    """Run ``load()`` as a command would: (exit status, stderr)."""
    def main(_argv):
        load()
        return 0
    err = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            run(main, [])
        except SystemExit as e:
            code = int(e.code or 0)
    assert time.perf_counter() - t0 < 10
    text = err.getvalue()
    assert code in (0, 2), text
    assert "Traceback" not in text and "internal error" not in text, text
    assert len([ln for ln in text.splitlines() if ln.strip()]) == (1 if code else 0), text
    return code, text


FAST = settings(max_examples=40, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture])


@FAST
@given(path=st.sampled_from(list(_leaf_paths(CASE)) + [("name",), ("validation",)]),
       value=st.sampled_from(HOSTILE), delete=st.booleans())
def test_a_mutated_catenary_case_loads_or_is_refused_in_one_line(path, value, delete):
    data = _mutate_config(CASE, path, value, delete)
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "case.yaml"
        p.write_text(yaml.safe_dump(data))
        _ends_cleanly(lambda: catenary_config.load(p))


@FAST
@given(path=st.sampled_from(list(_leaf_paths(FRF_CFG)) + [
           ("frequency_response", "real_column"), ("frequency_response", "weight_column"),
           ("frequency_response", "chain", "fixed"), ("frequency_response", "chain", "guess")]),
       value=st.sampled_from(HOSTILE), delete=st.booleans(), mutate_config=st.booleans(),
       csv_edits=edits)
def test_a_mutated_frf_config_and_record_load_or_are_refused(path, value, delete,
                                                             mutate_config, csv_edits):
    data = _mutate_config(FRF_CFG, path, value, delete) if mutate_config else FRF_CFG
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        if isinstance(data.get("frequency_response"), dict):
            data["frequency_response"]["csv"] = "frf.csv"
        (d / "frf.csv").write_text(_mutate_csv(FRF_LINES, csv_edits))
        (d / "frf.yaml").write_text(yaml.safe_dump(data))

        def load():
            cfg = config_mod.load(d / "frf.yaml")
            if cfg.frequency_response is not None:
                frf_data.load(cfg.frequency_response)
        _ends_cleanly(load)


RESULT = {"status": "ok", "config": "configs/dsa150.yaml",
          "prm": {"m_a": 15.05, "K_c": 0.01, "D_c": 0.67, "F_c": 0.82, "m_b": 12.2,
                  "K_d": 6.25e-5, "D_d": 0.9, "F_ext_N": 367.3},
          "chain": {"order": 2, "masses_kg": [12.2, 15.05], "stiffness_N_per_m": [16000, 100],
                    "damping_Ns_per_m": [0.9, 0.67], "dry_friction_N": 0.82}}


@FAST
@given(path=st.sampled_from(list(_leaf_paths(RESULT))), value=st.sampled_from(HOSTILE),
       delete=st.booleans(), drop_prm=st.booleans(),
       raw=st.sampled_from([None, "", "{", "[" * 3000, '{"prm": 1e999}', "\x00", "null"]))
def test_a_mutated_result_json_is_read_or_refused_in_one_line(path, value, delete, drop_prm,
                                                              raw):
    data = _mutate_config(RESULT, path, value, delete)
    if drop_prm:
        data.pop("prm", None)
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "result.json"
        p.write_text(raw if raw is not None else json.dumps(data))
        _ends_cleanly(lambda: results.read_chain(p))


@FAST
@given(lines=st.lists(st.one_of(
    st.sampled_from(["", "x", "null", '"row"', "[" * 3000, '{"key": "k", "row": {}}',
                     '{"key": "k", "variant": 0, "values": {}, "row": {"m_a": 1}, '
                     '"sha256": "0"}']),
    st.builds(lambda v: json.dumps({"key": "k", "variant": 0, "values": {},
                                    "row": {"m_a": v}}, default=str),
              st.sampled_from(HOSTILE))), max_size=6), torn=st.binary(max_size=20))
def test_a_mutated_journal_is_read_never_trusting_a_bad_row(lines, torn):
    with tempfile.TemporaryDirectory() as tmp:
        j = Journal(Path(tmp) / "study.journal.jsonl")
        j.append("a" * 64, 0, {"x": 1.0}, {"m_a": 15.0, "status": "ok"})
        j.close()
        with open(j.path, "ab") as f:
            f.write(("\n".join(lines) + "\n").encode() + torn)
        recs = Journal(j.path).read()
        assert list(recs) == ["a" * 64] and recs["a" * 64]["row"]["m_a"] == 15.0
