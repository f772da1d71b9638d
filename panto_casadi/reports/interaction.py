"""Tables of an :class:`~panto_casadi.pipeline_interaction.InteractionRun`: the EN 50318
validation (each statistic beside its range), models side by side, the EN 50367 / TSI Energy
assessment with the source of each limit, and a speed sweep."""

from __future__ import annotations

from ..catenary import guards
from ..catenary.stats import STAT_KEYS, STAT_LABELS
from ..pipeline_interaction import InteractionRun, PantographRun


def _who(r: PantographRun, run: InteractionRun) -> str:
    many = len(run.names) > 1
    where = f" ({r.offset_m:g} m behind the leading one)" if r.offset_m else ""
    return f"{r.name} pantograph{where if many else ''} at {r.speed_kmh:g} km/h"


def validation(run: InteractionRun) -> str:
    """Each pantograph's statistics beside the EN 50318:2002 ranges of its speed."""
    lines = []
    for r in run.runs:
        if r.validation is None:
            lines.append(f"{_who(r, run)} (no EN 50318 range at this speed)")
            lines += [f"  {STAT_LABELS[k]:30}{r.stats[k]:10.2f}" for k in STAT_KEYS]
            continue
        lines.append(f"{_who(r, run)}, EN 50318:2002 ranges")
        lines.append(f"  {'':30}{'value':>10}{'range':>18}")
        for row in r.validation:
            mark = "pass" if row["inside"] else "FAIL"
            rng = f"{row['low']:g} .. {row['high']:g}"
            lines.append(f"  {STAT_LABELS[row['key']]:30}{row['value']:10.2f}{rng:>18}  {mark}")
    return "\n".join(lines)


def side_by_side(run: InteractionRun) -> str:
    """Two models' statistics at each speed and their difference (second - first)."""
    a, b = run.names[:2]
    lines = []
    for v in run.speeds:
        by = {r.name: r.stats for r in run.runs if r.speed_kmh == v}
        lines.append(f"at {v:g} km/h{'':21}{a.upper():>10}{b.upper():>10}"
                     f"{f'{b.upper()} - {a.upper()}':>12}")
        for k in STAT_KEYS:
            lines.append(f"  {STAT_LABELS[k]:30}{by[a][k]:10.2f}{by[b][k]:10.2f}"
                         f"{by[b][k] - by[a][k]:+12.2f}")
    return "\n".join(lines)


def assessment(run: InteractionRun) -> str:
    """Pass/fail of each criterion per pantograph and speed, with the source of its limit."""
    crit = run.case.assessment
    if crit is None:
        return ""
    lines = [f"Assessment (EN 50367 / TSI Energy, {crit.line} line)"]
    sources = {}
    for r in run.runs:
        lines.append(f"  {_who(r, run)}")
        for row in r.assessment:
            mark = "pass" if row["pass"] else "FAIL"
            lines.append(f"    {row['label']:32}{row['value']:9.2f}  {row['limit']:38} {mark}")
            sources[row["key"]] = (row["label"], row["source"])
    lines.append("  sources of the limits:")
    lines += [f"    {label}: {src}" for label, src in sources.values()]
    return "\n".join(lines)


SWEEP_COLUMNS = ("pantograph", "speed_kmh", "offset_m", *STAT_KEYS, "assessment")


def sweep_rows(run: InteractionRun) -> list[dict]:
    """One row per pantograph and speed (the columns of ``sweep.csv``): the statistics and
    the criteria that fail ('pass' when none)."""
    rows = []
    for r in run.runs:
        failed = [row["key"] for row in (r.assessment or ()) if not row["pass"]]
        verdict = ("not assessed" if r.assessment is None
                   else ("pass" if not failed else "FAIL " + " ".join(failed)))
        rows.append({"pantograph": r.name, "speed_kmh": r.speed_kmh, "offset_m": r.offset_m,
                     **{k: r.stats[k] for k in STAT_KEYS}, "assessment": verdict})
    return rows


def sweep(run: InteractionRun) -> str:
    """The sweep as a table: mean, sigma, statistical max/min, uplift, loss, verdict."""
    head = (f"{'pantograph':12}{'km/h':>6}{'mean':>8}{'sigma':>8}{'st.max':>8}{'st.min':>8}"
            f"{'uplift':>8}{'loss %':>8}  assessment")
    lines = [head, f"{'':18}{'[N]':>8}{'[N]':>8}{'[N]':>8}{'[N]':>8}{'[mm]':>8}"]
    for row in sweep_rows(run):
        lines.append(f"{row['pantograph']:12}{row['speed_kmh']:6g}{row['mean_N']:8.1f}"
                     f"{row['std_N']:8.1f}{row['stat_max_N']:8.1f}{row['stat_min_N']:8.1f}"
                     f"{row['uplift_max_mm']:8.1f}{row['loss_percent']:8.2f}  "
                     f"{row['assessment']}")
    return "\n".join(lines)


CONTACT_COLUMNS = ("pantograph", "speed_kmh", "x_m", "t_s", "force_N", "force_filtered_N")


def contact_rows(run: InteractionRun) -> list[dict]:
    """Every step of every pass that kept its histories (the rows of ``contact_force.csv``)."""
    rows = []
    for r in run.runs:
        res = r.result
        if res is None:
            continue
        for i in range(res.t.size):
            rows.append({"pantograph": r.name, "speed_kmh": float(r.speed_kmh),
                         "x_m": float(res.x[i]), "t_s": float(res.t[i]),
                         "force_N": float(res.force[i]),
                         "force_filtered_N": float(res.force_filtered[i])})
    return rows


def summary_json(run: InteractionRun) -> dict:
    """``interaction.json``: one entry per pantograph and pass."""
    return {"case": run.case.name, "contact_stiffness_N_per_m": run.case.contact.stiffness,
            "warnings": list(run.warnings), "workers": run.workers,
            "runs": [{"pantograph": r.name, "speed_kmh": r.speed_kmh, "offset_m": r.offset_m,
                      "stats": r.stats, "wall_s": r.wall_s, "steps": r.steps, "dt_s": r.dt,
                      "unsettled_steps": r.unsettled_steps,
                      "validation": list(r.validation) if r.validation else None,
                      "assessment": list(r.assessment) if r.assessment else None}
                     for r in run.runs]}


def tables(run: InteractionRun, speed_sweep: bool, compare: bool) -> str:
    """The command's tables: the speed sweep's, or the side-by-side comparison of a PAM and
    its PRM (``compare``), or the validation table; then the assessment."""
    first = (sweep(run) if speed_sweep else side_by_side(run) if compare
             else validation(run))
    return "\n".join(t for t in (first, assessment(run)) if t)


def notes(run: InteractionRun) -> list[str]:
    """Numerics accepted near a bound, and each run whose slack set did not settle (a wrong
    result in those steps: said, not hidden)."""
    out = list(guards.edge_notes(run.case))
    out += [f"{r.name} at {r.speed_kmh:g} km/h: {n}" for r in run.runs
            if (n := guards.settled_note({"unsettled_steps": r.unsettled_steps,
                                          "steps": r.steps}))]
    return out
