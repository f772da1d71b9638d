"""The pipeline's design optimization: which change of the pantograph's config improves the
contact force on a line, found through the PRM and confirmed by the PAM.

One evaluation (:func:`evaluate_design`, a picklable task for the studies' engines) is the
chain the paper makes the PRM for: config variant → PAM steady state and steps → PRM identified
(no figures) → the PRM on the FE catenary at each speed → EN 50318 statistics. The objective
and constraints (:class:`Goal`, :func:`score`) are what an acceptance engineer checks: the
largest σ/F_m over the speeds, the static contact force kept within a band of the baseline's,
no loss of contact, a positive statistical minimum. The driver is
:func:`panto_casadi.studies.optimize.optimize` (COBYQA, journaled); the confirmation
(:func:`confirm_on_line`) runs the articulated model itself, baseline and optimum, on the same
line at the same speeds.

Each pass on the line stops one span after the analysis section: the contact force inside the
section depends only on what came before it, and the zero-phase filter's tail is far shorter
than a span (at 160 km/h a span is 1.35 s, the 20 Hz filter's impulse response dies out within
0.1 s). On the EN 50318 case this saves 3 of 10 spans and moves the statistics by at most
3e-12 N (measured at 160 km/h: README "Design optimization").
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from . import config as config_mod
from . import pipeline
from .catenary import config as catenary_config
from .catenary.model import build_model
from .catenary.pantographs import PAMPantograph, PRMPantograph
from .catenary.solver import simulate
from .catenary.stats import statistics
from .errors import InputError, SolverError
from .studies import optimize as driver
from .studies.design import fingerprint, set_key
from .studies.runner import execute

#: The PRM's parameters in an evaluation's row.
PRM_KEYS = ("m_a", "K_c", "D_c", "F_c", "m_b", "K_d", "D_d")
#: Every this many samples of a confirmation pass are kept for the figure.
TRACE_EVERY = 10
OBJECTIVES = {"cov": "largest sigma/F_m over the speeds [-]",
              "std": "largest sigma over the speeds [N]"}
#: The sections of a catenary case that a pass depends on: a design's journal key holds
#: these, so that another section (validation ranges, assessment criteria, the reference
#: pantograph, a train) or a comment can change without a recomputation.
LINE_SECTIONS = ("catenary", "contact", "numerics", "analysis")
#: Names of the constraint margins, in the order of :func:`score`.
MARGINS = ("static_low", "static_high", "stat_min", "contact")


@dataclass(frozen=True)
class Goal:
    """The objective and the constraints of a design optimization."""

    speeds: tuple[float, ...]
    """Train speeds [km/h]."""
    objective: str = "cov"
    """"cov": minimize the largest σ/F_m over the speeds (σ the filtered force's standard
    deviation, F_m its mean, over the analysis section); "std": the largest σ [N]."""
    static_band: float = 0.10
    """The static contact force kept within ± this fraction of the baseline's [-]."""
    static_range: tuple[float, float] | None = None
    """Or within this range [N] (replaces the band)."""

    def validate(self) -> None:
        if self.objective not in OBJECTIVES:
            raise InputError(f"--objective: must be one of {', '.join(OBJECTIVES)}, got "
                             f"{self.objective!r}")
        if not 0 < self.static_band < 1:
            raise InputError(f"--static-band: must be > 0 and < 1 (a fraction), got "
                             f"{self.static_band:g}")
        if self.static_range is not None:
            lo, hi = self.static_range
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
                raise InputError(f"--static-range: need 0 < LO < HI [N], got {lo:g}:{hi:g}")

    def static_limits(self, baseline_force: float) -> tuple[float, float]:
        """The admitted static contact force [N]."""
        if self.static_range is not None:
            return self.static_range
        return (baseline_force * (1 - self.static_band), baseline_force * (1 + self.static_band))

    def describe(self) -> dict:
        return {"objective": self.objective, "meaning": OBJECTIVES[self.objective],
                "speeds_kmh": list(self.speeds), "static_band": self.static_band,
                "static_range_N": list(self.static_range) if self.static_range else None,
                "constraints": ["static contact force within the limits",
                                "statistical minimum (mean - 3 sigma) > 0 at every speed",
                                "no loss of contact at any speed"]}


def pass_end(case) -> float:
    """Where a pass on the line stops [m]: one span after the analysis section (module doc)."""
    cat = case.catenary
    return min(cat.length, (case.analysis.last_span + 1) * cat.span_length)


_MODEL: dict[str, object] = {}


def _line_model(case, case_data: dict):
    """The FE model of the line, built once per process for the line in use (one entry)."""
    key = fingerprint(case_data)
    if key not in _MODEL:
        _MODEL.clear()
        _MODEL[key] = build_model(case.catenary, case.numerics.element_length)
    return _MODEL[key]


def _failed(message: str) -> dict:
    return {"status": "failed", "message": message, "F_static_N": math.nan,
            **{k: math.nan for k in PRM_KEYS}, "nrmse": math.nan, "speeds": {}, "wall_s": 0.0}


def _message(e: Exception) -> str:
    if isinstance(e, InputError | SolverError):
        return str(e).splitlines()[0] if str(e) else type(e).__name__
    return f"{type(e).__name__}: {e}".splitlines()[0]


def evaluate_design(data: dict, case_data: dict, speeds: Sequence[float],
                    jit: bool | None = None) -> dict:
    """One design: its config mapping → PAM → identified PRM → the PRM on the line of
    ``case_data`` at each speed [km/h] → statistics. A row: status ("ok"/"failed"), message,
    F_static_N (the PAM's static contact force), the PRM (``PRM_KEYS``), nrmse, ``speeds``
    {"160": {mean_N, std_N, ...}}, wall_s. Never raises for a problem of the design: a variant
    that cannot be built (no steady state in range, no contact) is a failed row."""
    t0 = time.perf_counter()
    row = _failed("")
    try:
        cfg = config_mod.from_dict(data)
        case = catenary_config.from_dict(case_data)
        pam = pipeline.build_pam(cfg)
        row["F_static_N"] = float(pam.op.contact_force)
        res = pipeline.identify(cfg, pipeline.references(cfg, pam=pam, jit=jit))
        if res.status != "ok":
            raise SolverError(f"identification: {res.message}")
        row.update({k: float(getattr(res.prm, k)) for k in PRM_KEYS})
        row["nrmse"] = float(res.fit["nrmse"])
        model = _line_model(case, case_data)
        for v in speeds:
            r = simulate(case, PRMPantograph(res.prm, pam.op.contact_force), v, model=model,
                         x_end=pass_end(case))
            row["speeds"][f"{v:g}"] = statistics(r)
        row.update(status="ok", message="")
    except Exception as e:  # a design's failure is its row, the optimization goes on
        row.update(status="failed", message=_message(e), speeds={})
    row["wall_s"] = time.perf_counter() - t0
    return row


def confirm_design(data: dict, case_data: dict, speeds: Sequence[float],
                   jit: bool | None = None) -> dict:
    """The articulated model of a design itself on the line (same passes as
    :func:`evaluate_design`): a row with status, message, F_static_N, ``speeds`` (statistics)
    and ``trace`` {"160": {"x_m": [...], "force_N": [...]}} (the filtered contact force, every
    ``TRACE_EVERY``-th sample), wall_s."""
    t0 = time.perf_counter()
    row = {"status": "failed", "message": "", "F_static_N": math.nan, "speeds": {},
           "trace": {}}
    try:
        cfg = config_mod.from_dict(data)
        case = catenary_config.from_dict(case_data)
        pam = pipeline.build_pam(cfg)
        row["F_static_N"] = float(pam.op.contact_force)
        model = _line_model(case, case_data)
        for v in speeds:
            r = simulate(case, PAMPantograph(pam.model, pam.op, jit=jit), v, model=model,
                         x_end=pass_end(case))
            row["speeds"][f"{v:g}"] = statistics(r)
            row["trace"][f"{v:g}"] = {"x_m": r.x[::TRACE_EVERY].tolist(),
                                      "force_N": r.force_filtered[::TRACE_EVERY].tolist()}
        row.update(status="ok")
    except Exception as e:
        row.update(status="failed", message=_message(e), speeds={}, trace={})
    row["wall_s"] = time.perf_counter() - t0
    return row


def score(goal: Goal, baseline: dict, row: dict) -> driver.Score:
    """The objective (``goal.objective``) and the margins ``MARGINS`` of a row, each >= 0
    where its constraint holds: the static force's distance to each limit and the statistical
    minimum, both over the baseline's static force; minus the worst loss of contact [-]."""
    nan = (math.nan,) * len(MARGINS)
    if row.get("status") != "ok" or not row.get("speeds"):
        return driver.Score(math.nan, nan)
    st = [row["speeds"][f"{v:g}"] for v in goal.speeds]
    if goal.objective == "cov":
        obj = max(s["std_N"] / s["mean_N"] for s in st)
    else:
        obj = max(s["std_N"] for s in st)
    ref = baseline["F_static_N"] if math.isfinite(baseline.get("F_static_N", math.nan)) \
        else row["F_static_N"]
    lo, hi = goal.static_limits(ref)
    F0 = row["F_static_N"]
    return driver.Score(float(obj), (
        (F0 - lo) / ref, (hi - F0) / ref, min(s["stat_min_N"] for s in st) / ref,
        -max(s["loss_percent"] for s in st) / 100.0))


def line_key(case_data: dict) -> dict:
    """What of a case's mapping a pass depends on (``LINE_SECTIONS``)."""
    return {k: case_data.get(k) for k in LINE_SECTIONS}


def line_mapping(case_data: dict, case) -> dict:
    """The parsed case file with the spans and analysis section of ``case`` (its
    ``with_spans`` version): what each evaluation's task receives."""
    d = copy.deepcopy(case_data)
    d["catenary"]["n_spans"] = case.catenary.n_spans
    d["analysis"].update(first_span=case.analysis.first_span, last_span=case.analysis.last_span)
    return d


def parse_range(text: str) -> tuple[float, float]:
    """``LO:HI`` [N] of --static-range."""
    lo, _sep, hi = text.partition(":")
    try:
        return float(lo), float(hi)
    except ValueError:
        raise InputError(f"--static-range: expected LO:HI in N, e.g. 90:110, got "
                         f"{text!r}") from None


def design_config(data: dict, values: dict, cfg=None) -> dict:
    """``data`` (not modified) with the variables' ``values`` set."""
    d = copy.deepcopy(data)
    for k, v in values.items():
        set_key(d, k, v, cfg)
    return d


@dataclass(frozen=True)
class OptimizeRun:
    """A design optimization and its confirmation."""

    goal: Goal
    trace: driver.Trace
    line: str
    """The catenary case's name."""
    confirmation: dict | None
    """{"baseline": row, "optimum": row} of :func:`confirm_design` (None: nothing feasible)."""
    best_config: dict | None
    """The config mapping of the best design."""
    wall_s: float
    section_m: tuple[float, float] = (math.nan, math.nan)
    """The analysis section [m], where the statistics are taken."""


def run_optimize(cfg, data: dict, case, case_data: dict, variables, goal: Goal, engine,
                 journal=None, options: driver.OptimizerOptions | None = None,
                 on_eval: Callable | None = None, check: Callable[[], None] | None = None,
                 log: Callable[[str], None] = lambda _m: None,
                 jit: bool | None = None,
                 on_arrive: Callable[[int, int], None] | None = None) -> OptimizeRun:
    """Optimize ``variables`` of the config mapping ``data`` (its Config ``cfg``) for ``goal``
    on the line ``case`` (its mapping ``case_data``) on ``engine``, every evaluation journaled;
    then run the best design's PAM and the baseline PAM on the same line."""
    t0 = time.perf_counter()
    options = options or driver.OptimizerOptions()
    goal.validate()
    for v in goal.speeds:
        catenary_config.check_speed(case.catenary, v, "--speeds")
    speeds = tuple(float(v) for v in goal.speeds)

    line = line_key(case_data)

    def args_of(values: dict):
        d = design_config(data, values, cfg)
        key = fingerprint({"task": "prm", "config": config_mod.computed(d), "line": line,
                           "speeds": speeds})
        return (d, case_data, speeds, jit), key

    trace = driver.optimize(variables, evaluate_design, args_of,
                            lambda base, row: score(goal, base, row), engine, journal,
                            n_margins=len(MARGINS), options=options, on_eval=on_eval,
                            on_crash=lambda e: _failed(f"worker failed: {e}"), check=check,
                            on_arrive=on_arrive)
    cat = case.catenary
    section = ((case.analysis.first_span - 1) * cat.span_length,
               case.analysis.last_span * cat.span_length)
    if trace.best is None:
        return OptimizeRun(goal=goal, trace=trace, line=case.name, confirmation=None,
                           best_config=None, wall_s=time.perf_counter() - t0,
                           section_m=section)
    best = design_config(data, trace.evaluations[trace.best].values, cfg)
    base = design_config(data, trace.baseline.values, cfg)
    log("confirmation: the PAM of the baseline and of the optimum on the line")
    configs = [base, best]
    keys = [fingerprint({"task": "pam", "config": config_mod.computed(d), "line": line,
                         "speeds": speeds})
            for d in configs]
    rows, _ = execute(confirm_design, [(d, case_data, speeds, jit) for d in configs], engine,
                      lambda _i, e: {"status": "failed", "message": f"worker failed: {e}",
                                     "speeds": {}, "trace": {}},
                      keys=keys, journal=journal, values=[{"confirm": "baseline"},
                                                          {"confirm": "optimum"}], check=check)
    return OptimizeRun(goal=goal, trace=trace, line=case.name,
                       confirmation={"baseline": rows[0], "optimum": rows[1]},
                       best_config=best, wall_s=time.perf_counter() - t0, section_m=section)


def speed_table(run: OptimizeRun) -> list[dict]:
    """Per speed: σ and F_m of the baseline and the optimum, PRM and PAM [N]."""
    out = []
    tr = run.trace
    best = tr.evaluations[tr.best].row if tr.best is not None else None
    conf = run.confirmation or {}
    for v in run.goal.speeds:
        k = f"{v:g}"

        def stat(row, name, k=k):
            return row["speeds"][k][name] if row and row.get("speeds") else math.nan

        out.append({"speed_kmh": v,
                    **{f"{who}_{name}": stat(row, name)
                       for who, row in (("prm_base", tr.baseline.row), ("prm_opt", best),
                                        ("pam_base", conf.get("baseline")),
                                        ("pam_opt", conf.get("optimum")))
                       for name in ("std_N", "mean_N", "stat_min_N", "loss_percent")}})
    return out


def improvement(base: float, new: float) -> float:
    """Relative reduction (base - new) / base [-]."""
    return (base - new) / base if base and np.isfinite(base) else math.nan
