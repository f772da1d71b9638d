"""The design optimization's report: its table (text), history.csv rows, optimize.json,
optimum.yaml and its two figures. Plain formatting of an
:class:`~panto_casadi.optimization.OptimizeRun`: nothing here computes a result."""

from __future__ import annotations

import math
import re

import numpy as np
import yaml

from ..optimization import MARGINS, OptimizeRun, improvement, speed_table


def _g(x) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.4g}"


def progress(e, source: str, budget: int, objective: str) -> str:
    """The progress line of one evaluation, with the best value so far."""
    best = "none feasible yet" if math.isnan(e.best) else f"best {e.best:.5g}"
    what = (f"{objective} {e.score.objective:.5g}" if e.score.ok
            else f"failed: {e.row.get('message', '')}")
    tag = "" if e.score.feasible or not e.score.ok else " (infeasible)"
    where = " from the journal" if source != "run" else ""
    return f"evaluation {e.n}/{budget}{where}: {what}{tag}; {best}"


def history_columns(run: OptimizeRun) -> list[str]:
    keys = [v.key.path for v in run.trace.variables]
    speeds = [f"{v:g}" for v in run.goal.speeds]
    return ["n", *keys, "objective", "feasible", "best_so_far", "F_static_N",
            *(f"std_N_{s}" for s in speeds), *(f"mean_N_{s}" for s in speeds),
            *(f"stat_min_N_{s}" for s in speeds), *(f"loss_percent_{s}" for s in speeds),
            *(f"margin_{m}" for m in MARGINS), "m_a", "K_c", "D_c", "F_c", "nrmse", "status",
            "wall_s", "message"]


def history_rows(run: OptimizeRun) -> list[dict]:
    out = []
    for e in run.trace.evaluations:
        r = e.row
        row = {"n": e.n, **e.values, "objective": e.score.objective,
               "feasible": int(e.score.feasible), "best_so_far": e.best,
               "F_static_N": r.get("F_static_N", math.nan),
               **{f"margin_{m}": x for m, x in zip(MARGINS, e.score.margins)},
               **{k: r.get(k, math.nan) for k in ("m_a", "K_c", "D_c", "F_c", "nrmse")},
               "status": r.get("status", "failed"), "wall_s": r.get("wall_s", math.nan),
               "message": r.get("message", "")}
        for v in run.goal.speeds:
            s = (r.get("speeds") or {}).get(f"{v:g}", {})
            for name in ("std_N", "mean_N", "stat_min_N", "loss_percent"):
                row[f"{name}_{v:g}"] = s.get(name, math.nan)
        out.append(row)
    return out


def summary(run: OptimizeRun) -> dict:
    """optimize.json (without the figures' traces)."""
    tr = run.trace
    best = tr.evaluations[tr.best] if tr.best is not None else None
    conf = None
    if run.confirmation:
        conf = {who: {k: v for k, v in row.items() if k != "trace"}
                for who, row in run.confirmation.items()}
    wall = [e.row.get("wall_s") for e in tr.evaluations if e.row.get("status") == "ok"]
    return {
        "line": run.line, "goal": run.goal.describe(),
        "variables": [v.describe() for v in tr.variables],
        "optimizer": {"method": "COBYQA (scipy.optimize.minimize)", "message": tr.message},
        "evaluations": [{"n": e.n, "values": e.values, "objective": e.score.objective,
                         "margins": dict(zip(MARGINS, e.score.margins)),
                         "feasible": e.score.feasible, "best_so_far": e.best, "row": e.row}
                        for e in tr.evaluations],
        "resumed": tr.resumed,
        "baseline": {"values": tr.baseline.values, "objective": tr.baseline.score.objective},
        "best": None if best is None else {"n": best.n, "values": best.values,
                                           "objective": best.score.objective, "row": best.row},
        "per_speed": speed_table(run), "confirmation": conf,
        "time_per_evaluation_s": {"median": float(np.median(wall)) if wall else None,
                                  "evaluations_run": len(tr.evaluations) - tr.resumed},
        "wall_s": run.wall_s,
    }


def table(run: OptimizeRun) -> str:
    """The report printed on stdout."""
    tr = run.trace
    lines = [f"{len(tr.evaluations)} evaluations ({tr.resumed} from the journal), "
             f"{sum(e.score.feasible for e in tr.evaluations)} feasible; COBYQA: {tr.message}"]
    if tr.best is None:
        lines.append("no feasible design found")
        return "\n".join(lines)
    best = tr.evaluations[tr.best]
    width = max(len(v.key.path) for v in tr.variables) + 2
    lines.append(f"  {'variable':<{width}}{'baseline':>12}{'optimum':>12}{'bounds':>24}")
    for v in tr.variables:
        k = v.key.path
        lines.append(f"  {k:<{width}}{_g(tr.baseline.values[k]):>12}{_g(best.values[k]):>12}"
                     f"{f'{_g(v.lo)} .. {_g(v.hi)}':>24}")
    lines.append(f"  objective ({run.goal.objective}): baseline {_g(tr.baseline.score.objective)}"
                 f", optimum {_g(best.score.objective)} (evaluation {best.n})")
    lines.append(f"  {'speed':>9}{'':3}{'sigma [N]: PRM base':>20}{'PRM opt':>9}{'PAM base':>10}"
                 f"{'PAM opt':>9}{'PRM cut':>9}{'PAM cut':>9}")
    for s in speed_table(run):
        lines.append(
            f"  {s['speed_kmh']:>5g} km/h{'':3}{s['prm_base_std_N']:20.2f}"
            f"{s['prm_opt_std_N']:9.2f}{s['pam_base_std_N']:10.2f}{s['pam_opt_std_N']:9.2f}"
            f"{100 * improvement(s['prm_base_std_N'], s['prm_opt_std_N']):8.1f}%"
            f"{100 * improvement(s['pam_base_std_N'], s['pam_opt_std_N']):8.1f}%")
    return "\n".join(lines)


def optimum_yaml(run: OptimizeRun, config_name: str, source) -> str:
    """The config with the best values, each marked as the optimizer's (a comment on its
    line); the original's comments are in ``source``."""
    tr = run.trace
    best = tr.evaluations[tr.best]
    # Another design than the original's: its own name (identify then writes its own folder,
    # results/<name>_optimum/, instead of replacing the baseline's set), and not the paper's
    # pantograph, so no Table 2 beside it.
    cfg = dict(run.best_config)
    base_name = str(cfg.get("name", config_name))
    cfg["name"] = f"{base_name}_optimum"
    cfg.pop("paper_table2", None)
    text = yaml.safe_dump(cfg, sort_keys=False, default_flow_style=False)
    marks = {v.key.path: (f"optimizer: was {tr.baseline.values[v.key.path]:g}, bounds "
                          f"{v.lo:g}..{v.hi:g}") for v in tr.variables}
    marks["name"] = f"the optimum of {base_name}"
    out, stack = [], []
    for line in text.splitlines():
        m = re.match(r"^(\s*)(- )?([A-Za-z_][A-Za-z0-9_]*):", line)
        if m and not m.group(2):
            depth = len(m.group(1)) // 2
            stack = stack[:depth] + [m.group(3)]
            path = ".".join(stack)
            if path in marks:
                line = f"{line}  # {marks[path]}"
        out.append(line)
    head = (f"# {config_name} with the design found by python -m panto_casadi.optimize on "
            f"{run.line}\n# (evaluation {best.n} of {len(tr.evaluations)}, objective "
            f"{run.goal.objective} {best.score.objective:.5g} against the baseline's "
            f"{tr.baseline.score.objective:.5g});\n# the values marked 'optimizer' are its own, "
            f"every other value and its source as in {source}\n")
    return head + "\n".join(out) + "\n"


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def convergence_figure(run: OptimizeRun, title: str):
    """Objective of every evaluation (feasible filled, infeasible open, failed on the axis)
    and the best feasible so far."""
    plt = _plt()
    tr = run.trace
    n = np.array([e.n for e in tr.evaluations])
    f = np.array([e.score.objective for e in tr.evaluations], dtype=float)
    ok = np.array([e.score.feasible for e in tr.evaluations])
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(n[ok], f[ok], "o", color="C0", label="feasible")
    bad = ~ok & np.isfinite(f)
    ax.plot(n[bad], f[bad], "o", mfc="none", color="C3", label="infeasible")
    failed = ~np.isfinite(f)
    if failed.any():
        lo = np.nanmin(f) if np.isfinite(f).any() else 0.0
        ax.plot(n[failed], np.full(failed.sum(), lo), "x", color="k", label="failed")
    ax.step(n, [e.best for e in tr.evaluations], where="post", color="C2",
            label="best feasible so far")
    ax.axhline(tr.baseline.score.objective, color="0.5", ls=":", lw=1, label="baseline")
    ax.set_xlabel("evaluation")
    ax.set_ylabel({"cov": r"max $\sigma / F_m$ over the speeds",
                   "std": r"max $\sigma$ over the speeds [N]"}[run.goal.objective])
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def contact_force_figure(run: OptimizeRun, title: str):
    """The PAM's filtered contact force, baseline and optimum, per speed (the confirmation)."""
    plt = _plt()
    conf = run.confirmation
    speeds = [f"{v:g}" for v in run.goal.speeds]
    fig, axes = plt.subplots(len(speeds), 1, figsize=(9, 2.8 * len(speeds)), squeeze=False)
    for ax, v in zip(axes[:, 0], speeds):
        ax.axvspan(*run.section_m, color="0.92", zorder=0, label="analysis section")
        for who, color in (("baseline", "0.45"), ("optimum", "C0")):
            row = conf[who]
            if row.get("status") != "ok":
                continue
            t = row["trace"][v]
            s = row["speeds"][v]
            ax.plot(t["x_m"], t["force_N"], color=color, lw=0.8,
                    label=f"PAM {who}: sigma {s['std_N']:.1f} N, mean {s['mean_N']:.1f} N")
        ax.set_ylabel(f"{v} km/h: force [N]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="lower right")
    axes[-1, 0].set_xlabel("position [m]")
    axes[0, 0].set_title(title, fontsize=10)
    fig.tight_layout()
    return fig
