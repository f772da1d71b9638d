"""What ``python -m panto_casadi.control`` prints and tabulates from a
:class:`~panto_casadi.pipeline_control.ControlResult`: the summary, the passive -> active tables
and the rows of control_runs.csv / control_samples.csv."""

from __future__ import annotations

from ..catenary.stats import STAT_KEYS, STAT_LABELS

RUNS_CSV = ["plant", "actuator", "speed_kmh", "mode", "x_m", "t_s", "force_N",
            "force_filtered_N"]
SAMPLES_CSV = ["plant", "actuator", "speed_kmh", "t_s", "y1_m", "force_N", "u_N"]

_USE_ROWS = (("std_change_percent", "std change [%]"),
             ("u_max_N", "largest |u| [N]"),
             ("du_max_N_per_s", "largest |du/dt| [N/s]"),
             ("rate_limited_percent", "at the rate limit [% samples]"),
             ("force_limited_percent", "at the force limit [% samples]"))


def passive_active_table(title: str, entries: list[dict]) -> str:
    """Rows: the statistics; columns: the speeds, each cell "passive -> active"."""
    lines = [title, f"  {'':30}" + "".join(f"{e['speed_kmh']:g} km/h".rjust(18)
                                          for e in entries)]
    for k in STAT_KEYS:
        lines.append(f"  {STAT_LABELS[k]:30}" + "".join(
            f"{e['passive'][k]:9.2f} ->{e['active'][k]:7.2f}" for e in entries))
    for key, label in _USE_ROWS:
        lines.append(f"  {label:30}" + "".join(f"{e[key]:18.1f}" for e in entries))
    return "\n".join(lines)


def summary(res, name: str, result_path) -> str:
    """The design, its stability and one table per plant."""
    g, stab = res.design, res.stability
    worst = stab["worst_spectral_radius_pm20"]
    k_lo, k_hi = stab["stiffness_range_N_per_m"]
    what = "PRM" if g.chain is None else f"{g.chain.n}-mass chain"
    lines = [f"controller for {name}: designed on the {what} of {result_path}, contact stiffness "
             f"{g.k0:.0f} N/m, delay {g.delay_steps} samples at {1 / g.Ts:g} Hz, law "
             f"{g.options.law}, speed gate v/L >= {g.options.on_span_hz:g} Hz; ctrl_step "
             f"{res.timing['median_ns']:.0f} ns, ctrl_set_line {res.timing['set_line_ns']:.0f} ns",
             f"  closed loop on the design model: spectral radius "
             f"{stab['nominal_spectral_radius']:.6f}; {what} off by +-20 % "
             f"({stab.get('corners', 64)} corners, k "
             f"{k_lo:.0f} and {k_hi:.0f} N/m): worst {worst:.6f}"
             f" ({'stable' if worst < 1 else 'UNSTABLE'})"]
    by_plant: dict[tuple[str, str], list[dict]] = {}
    for r in res.runs:
        by_plant.setdefault((r.plant, r.actuator), []).append(r.entry)
    for (plant, actuator), entries in by_plant.items():
        who = {"pam": f"PAM of {name}", "chain": f"{what} of {name} (the identified model "
               "as the plant)"}.get(plant, "reference pantograph")
        lines.append(passive_active_table(
            f"{who}, {actuator} actuator, passive -> active (EN 50318 statistics over the "
            "analysis section)", entries))
    if res.sensitivity:
        lines.append(sensitivity_table(res.sensitivity))
    return "\n".join(lines)


def sensitivity_table(rows: list[dict]) -> str:
    """The sensitivity check per speed (control.json's "sensitivity")."""
    corners = rows[0]["corners"] // 2 if rows else 64
    out = ["sensitivity |S| at the line's harmonics n v/L <= 20 Hz (friction-free model on a "
           f"spring; model +-20 %: {corners} corners x 2 stiffnesses)",
           f"  {'speed':>9}{'v/L [Hz]':>10}{'gate':>6}{'nominal max':>13}{'at [Hz]':>9}"
           f"{'+-20 % max':>12}{'at [Hz]':>9}{'unstable':>10}"]
    nan = float("nan")
    for r in rows:
        at, at_n = r["max_S_pm20_at_Hz"], r["max_S_nominal_at_Hz"]
        out.append(f"  {r['speed_kmh']:>5.0f} km/h{r['span_hz']:>10.3f}"
                   f"{'on' if r['gate_on'] else 'off':>6}{r['max_S_nominal']:>13.3f}"
                   f"{at_n if at_n is not None else nan:>9.2f}{r['max_S_pm20']:>12.3f}"
                   f"{at if at is not None else nan:>9.2f}"
                   f"{r['unstable_corners_pm20']:>6d}/{r['corners']}")
    return "\n".join(out)


def wrote(out, files: list[str]) -> str:
    """The "wrote ..." line from the files the output folder published."""
    return f"wrote {out}/" + ", ".join(files)


def run_rows(res) -> list[dict]:
    """control_runs.csv: every step of every pass."""
    rows = []
    for r in res.runs:
        for mode, sim in (("passive", r.pair.passive), ("active", r.pair.active)):
            for i in range(sim.t.size):
                rows.append({"plant": r.plant, "actuator": r.actuator,
                             "speed_kmh": r.pair.speed_kmh, "mode": mode,
                             "x_m": float(sim.x[i]), "t_s": float(sim.t[i]),
                             "force_N": float(sim.force[i]),
                             "force_filtered_N": float(sim.force_filtered[i])})
    return rows


def sample_rows(res) -> list[dict]:
    """control_samples.csv: what the controller measured and commanded, every sample."""
    return [{"plant": r.plant, "actuator": r.actuator, "speed_kmh": r.pair.speed_kmh,
             "t_s": float(t), "y1_m": float(y), "force_N": float(F), "u_N": float(u)}
            for r in res.runs for t, y, F, u in r.pair.samples]
