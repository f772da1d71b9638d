"""The reports' shared pieces: the "wrote" line comes from what a run published."""

import json
from types import SimpleNamespace

import pytest

from panto_casadi import reports
from panto_casadi.estimation.identify import IdentifyResult
from panto_casadi.models.prm import PRMParams
from panto_casadi.outputs import MANIFEST, RunFolder
from panto_casadi.reports import identify as identify_report


def test_wrote_line_is_the_published_manifest(tmp_path):
    out = tmp_path / "run"
    with RunFolder(out, "identify", argv=["x"]) as run:
        for name in ("result.json", "fit.png", "waveforms.csv", "prm_ode.casadi",
                     "prm_step.casadi", "pam_ode.casadi", "pam_coeffs.casadi"):
            (run.dir / name).write_text("x")
        (run.dir / "c").mkdir()
        for name in ("prm.c", "prm.h"):
            (run.dir / "c" / name).write_text("x")
        published = run.commit()
    files = json.loads((out / MANIFEST).read_text())["runs"]["identify"]["files"]
    assert published == files
    line = reports.wrote(out, published)
    assert line == (f"wrote {out}/result.json, waveforms.csv, fit.png, 4 .casadi files, "
                    "c/ (2 files)")
    # every published top-level file is named or counted, every folder counted
    assert sum(1 for f in files if "/" not in f and not f.endswith(".casadi")) == 3


def test_table_aligns_the_value_columns():
    text = reports.table(["identified", "unit"], [("m_a", ["15.05", "kg"]),
                                                   ("K_c", ["0.010008", "m/N"])])
    lines = text.splitlines()
    assert len({len(s) for s in lines}) == 1  # same width: right-aligned cells
    assert lines[1].startswith("m_a") and lines[1].endswith("kg")


@pytest.mark.parametrize("table2", [True, False])
@pytest.mark.parametrize("with_intervals", [True, False])
def test_prm_table_units_share_one_column(table2, with_intervals):
    # a pantograph other than the paper's (paper_table2: false) has no Table 2 column: the
    # fixed rows' "(fixed)" must not push their unit past the header's (it did by 27 columns)
    prm = PRMParams(m_a=17.5, K_c=0.0112, D_c=1.23, F_c=1.71, m_b=14.64, K_d=6.25e-5, D_d=0.9)
    res = IdentifyResult(status="ok", message="", stage1={}, prm=prm, F_ext_N=360.5,
                         fit={"rms_m": 1e-3, "nrmse": 1.6e-3}, solver={"iterations": 57,
                                                                       "wall_s": 0.6})
    unc = None
    if with_intervals:
        unc = SimpleNamespace(std=[1e-3] * 4, ci95=[(1.0, 2.0)] * 4, ci95_hac=[(0.5, 2.5)] * 4,
                              sigma_m=1e-3, n=20001, lag1_autocorrelation=0.99)
    lines = identify_report.prm_table(res, unc, table2=table2).splitlines()[:9]
    col = lines[0].index("unit")
    for line, unit in zip(lines[1:], ["kg", "m/N", "N s/m", "N", "kg", "m/N", "N s/m", "N"]):
        assert line[col:].rstrip() == unit, (line, lines[0])
