"""``python -m panto_casadi.optimize CONFIG --catenary CASE --speeds V,... --vary KEY=LO:HI ...``:
the design change of the pantograph that improves its contact force on a line, found through
its PRM (:mod:`panto_casadi.optimization`, :mod:`panto_casadi.studies.optimize`) and confirmed
by its articulated model."""

from __future__ import annotations

if __name__ == "__main__":  # python -m: the signal handlers first, then the heavy imports
    from .launch import launch

    launch("optimize")  # imports this module as panto_casadi.optimize, runs it and exits

import os
from pathlib import Path

from . import config as config_mod
from . import optimization, outputs, pipeline, runfiles
from .catenary import config as catenary_config
from .cli import (
    Progress,
    check_interrupt,
    default_out,
    entry_point,
    parse_values,
    parser,
    whole_number,
)
from .errors import InputError
from .reports import optimize as report
from .reports import wrote
from .studies import engines
from .studies import optimize as driver
from .studies.journal import Journal

JOURNAL = "optimize.journal.jsonl"

DESCRIPTION = f"""\
Find the values of config keys of the pantograph in CONFIG, each within its bounds, that
minimize the largest sigma/F_m of its contact force over the speeds on the catenary of CASE
(sigma, F_m: standard deviation and mean of the 20 Hz filtered force over the analysis
section, EN 50318), keeping the static contact force within a band of the baseline's, no
loss of contact and a statistical minimum (F_m - 3 sigma) above 0 at every speed.

Every evaluation runs the chain on the design: PAM steady state and steps, the two-mass PRM
identified, the PRM on the FE catenary at each speed. A design that cannot be built (no
steady state, no contact, a failed identification) is an infeasible point, not an error.
The optimizer is COBYQA (scipy), derivative-free and bound-constrained; its first 2n + 1
points run as one batch on all workers. At the end the PAM itself of the baseline and of the
best design run on the same line at the same speeds (the confirmation).

Writes to DIR:
  optimize.json   variables, bounds, goal, every evaluation (values, PRM, statistics per
                  speed, objective, margins), the best design, the confirmation, timings
  optimum.yaml    CONFIG with the best values, each marked as the optimizer's
  history.csv     one row per evaluation, in the optimizer's order
  convergence.png the objective of each evaluation and the best so far
  contact_force.png  the PAM's contact force, baseline and optimum, per speed
  {JOURNAL}  every evaluation as it arrived (beside the outputs): an interrupted
                  run resumes with the same command and --out, a repeated point is never
                  recomputed; delete it to recompute everything
Progress with the best value so far goes to stderr, the report to stdout.
Exit status: 0 a feasible design found and confirmed, 1 no feasible design (or the PAM
confirmation failed), 2 bad input (nothing written), 130/143 interrupted (the journal keeps
what was done)."""


def main(argv=None) -> int:
    p = parser("python -m panto_casadi.optimize", DESCRIPTION,
               quiet_help="no progress lines on stderr")
    p.add_argument("--catenary", type=Path, required=True,
                   help="the line: a catenary case, e.g. configs/catenary_en50318.yaml")
    p.add_argument("--speeds", required=True, help="comma-separated speeds [km/h], e.g. 160")
    p.add_argument("--vary", action="append", metavar="KEY=LO:HI", default=[],
                   help="a decision variable: a numeric config key and its bounds, e.g. "
                        "pam.panhead_springs.D7=0.9:20 (repeat for more; the config's value "
                        "must lie within, the optimizer starts there)")
    p.add_argument("--objective", default="cov", choices=sorted(optimization.OBJECTIVES),
                   help="cov: the largest sigma/F_m over the speeds (default); std: the "
                        "largest sigma [N]")
    static = p.add_mutually_exclusive_group()  # a band or a range, not both
    static.add_argument("--static-band", type=float, default=0.10, metavar="FRACTION",
                        help="static contact force kept within +- this fraction of the "
                             "baseline's (default 0.10)")
    static.add_argument("--static-range", default=None, metavar="LO:HI",
                        help="static contact force kept within LO..HI [N] instead of the band")
    p.add_argument("--budget", default="60", metavar="N",
                   help="most evaluations, the baseline included (default 60)")
    p.add_argument("--spans", type=int, default=None,
                   help="spans of the line (default: the case's); statistics over the "
                        "central two")
    p.add_argument("--workers", metavar="N", default=None,
                   help=f"local processes (default: all cores, here {os.cpu_count()}); 1 runs "
                        "in this process")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="run on the Dask cluster of this scheduler, e.g. tcp://10.0.0.5:8786 "
                        "(needs the 'cluster' extra)")
    args = p.parse_args(argv)
    log = Progress(args.quiet)
    workers = whole_number(args.workers, "--workers", 1)
    if args.scheduler is not None and workers is not None:
        raise InputError("--workers: the cluster's workers run a --scheduler run; give one")
    speeds = parse_values(args.speeds, "--speeds", "speeds", "km/h", "160")
    goal = optimization.Goal(speeds=tuple(speeds), objective=args.objective,
                             static_band=args.static_band,
                             static_range=args.static_range and optimization.parse_range(
                                 args.static_range))
    goal.validate()
    options = driver.OptimizerOptions(budget=whole_number(args.budget, "--budget", 1))
    options.validate()
    cfg = config_mod.load(args.config)
    pipeline.check_study_config(cfg, "the optimizer changes the articulated model")
    variables = [driver.parse_variable(cfg, t) for t in args.vary]
    driver.check_variables(variables)
    case = catenary_config.with_spans(catenary_config.load(args.catenary), args.spans)
    for v in speeds:
        catenary_config.check_speed(case.catenary, v, "--speeds")
    case_data = optimization.line_mapping(config_mod.read_yaml(args.catenary), case)
    data = config_mod.read_yaml(args.config)
    data["name"] = cfg.name
    out = args.out or default_out(args.config, cfg.name)
    engine = engines.engine_for(args.scheduler, workers)
    try:
        with outputs.RunFolder(out, "optimize", cfg.source, data=cfg.data_files(),
                               inputs=(args.catenary,)) as folder, \
                Journal(folder.out / JOURNAL) as journal:
            log(f"optimizing {len(variables)} keys of {cfg.name} on {case.name} at "
                f"{args.speeds} km/h on {engine.describe(2 * len(variables) + 1)}")
            res = optimization.run_optimize(
                cfg, data, case, case_data, variables, goal, engine, journal, options,
                check=check_interrupt, log=log,
                on_eval=lambda e, src: log(report.progress(e, src, options.budget,
                                                           args.objective)),
                on_arrive=lambda i, n: n > 1 and log(f"batch: {i}/{n} in"))
            runfiles.write_optimize(folder.dir, res, f"{cfg.name} on {case.name} at "
                                    f"{args.speeds} km/h", cfg.name, args.config)
            written = folder.commit()
    finally:
        engine.close()
    print(report.table(res))
    print(f"{wrote(out, written)} (journal {out}/{JOURNAL})")
    conf = res.confirmation or {}
    return 0 if conf and all(r.get("status") == "ok" for r in conf.values()) else 1


cli = entry_point(main)
