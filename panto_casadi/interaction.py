"""``python -m panto_casadi.interaction``: pantographs on the finite-element catenary, the
EN 50318 statistics of the contact force and their EN 50367 / TSI Energy assessment.

Parse, call :func:`panto_casadi.pipeline_interaction.run_interaction`, print its tables
(:mod:`panto_casadi.reports.interaction`), publish."""

from __future__ import annotations

if __name__ == "__main__":  # python -m: the signal handlers first, then the heavy imports
    from .launch import launch

    launch("interaction")  # imports this module as panto_casadi.interaction, runs it and exits

import argparse
import sys
from pathlib import Path

from . import config as config_mod
from . import outputs, pipeline_interaction, runfiles
from .catenary import config as catenary_config
from .cli import ArgumentParser, Progress, default_out, entry_point, out_folder, parse_speeds
from .errors import InputError
from .reports import interaction as report
from .reports import wrote as wrote_line
from .results import check_origin

DESCRIPTION = """\
Run pantographs along the finite-element catenary; report the EN 50318 statistics of the
contact force (filtered at 20 Hz, over the analysis section) and assess them (EN 50367 / TSI
Energy: mean force on its target curve, sigma <= 0.3 F_m, statistical minimum > 0, uplift at
the steady arm):
  python -m panto_casadi.interaction configs/catenary_en50318.yaml
      the case's train (its 'train' list of pantographs with offsets, each a lumped chain, an
      identify result.json or a PAM config; default: its reference pantograph) at its
      validation speeds, each statistic beside its EN 50318 range, pass/fail per criterion
  python -m panto_casadi.interaction configs/catenary_en50318.yaml --speeds 80:320:20
      a speed sweep (from:to:step km/h), in parallel when more than one core is free
  python -m panto_casadi.interaction configs/dsa150.yaml --catenary configs/catenary_en50318.yaml
      --speeds 100,140,160
      the PAM of that config and its identified PRM (DIR/result.json) side by side
Writes to DIR:
  interaction.json    {"runs": [{"pantograph", "speed_kmh", "offset_m", "stats", "validation",
                      "assessment", "wall_s", ...}]}; stats mean_N, std_N, stat_max_N,
                      stat_min_N, max_N, min_N, uplift_max_mm, loss_percent
  contact_force.csv   pantograph,speed_kmh,x_m,t_s,force_N,force_filtered_N (not in a sweep)
  contact_force.png, uplift.png, spectrum.png (not in a sweep)
  sweep.csv, sweep.png  per pantograph and speed: statistics and assessment (a sweep only)
Exit status: 0 ok (also when a statistic is outside its range or a criterion fails: see the
tables), 2 bad input, 3 solver failure, 130 SIGINT, 143 SIGTERM."""


def _parser():
    p = ArgumentParser(prog="python -m panto_casadi.interaction", description=DESCRIPTION,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("config", type=Path,
                   help="a catenary case (YAML with a 'catenary' section) or a pantograph config")
    p.add_argument("--catenary", type=Path, default=None,
                   help="catenary case for a pantograph config, e.g. configs/catenary_en50318.yaml")
    p.add_argument("--speeds", default=None,
                   help="comma-separated speeds [km/h], or FROM:TO:STEP for a sweep (default: "
                        "the case's validation speeds; needed with a pantograph config)")
    p.add_argument("--spans", type=int, default=None,
                   help="number of spans (default: the case's); statistics over the central two")
    p.add_argument("--pantograph", action="append", default=[], metavar="NAME=MODEL@OFFSET",
                   help="a pantograph of the train (repeat for more), replacing the case's: "
                        "MODEL 'reference', a result.json or a PAM config; OFFSET [m] behind "
                        "the leading one, e.g. trailing=results/dsa380/result.json@200")
    p.add_argument("--contact-stiffness", type=float, default=None,
                   help="penalty stiffness of the contact [N/m] instead of the case's "
                        "contact.stiffness (e.g. 5e4, see the README)")
    p.add_argument("--workers", type=int, default=None,
                   help="processes for a sweep (default: the free cores; 1: in this process)")
    p.add_argument("--result", type=Path, default=None,
                   help="identify's result.json for a pantograph config (default: "
                        "DIR/result.json)")
    p.add_argument("--out", type=out_folder, default=None,
                   help="output folder (default: results/<name>/)")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    return p


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    log = Progress(args.quiet)
    speeds, sweep = parse_speeds(args.speeds) if args.speeds is not None else (None, False)
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers: must be >= 1, got {args.workers}")
    if "catenary" in config_mod.read_yaml(args.config):
        if args.catenary is not None:
            raise InputError("--catenary: CONFIG is itself a catenary case; give a pantograph "
                             "config as CONFIG to run it on this catenary")
        case = catenary_config.with_spans(catenary_config.load(args.config), args.spans)
        if args.pantograph:
            case = catenary_config.train_from_option(args.pantograph, case)
        speeds = speeds or [c.speed_kmh for c in case.validation]
        if not speeds:
            raise InputError(f"--speeds: {args.config} has no validation speeds; give --speeds")
        name, data, inputs, trains = case.name, (), (), None
        origin_note = None
        title = f"{case.name}: " + ", ".join(p.name for p in pipeline_interaction
                                             .reference_train(case))
    else:
        if args.pantograph:
            raise InputError("--pantograph: only with a catenary case as CONFIG")
        if args.catenary is None:
            raise InputError("--catenary: needed with a pantograph config, e.g. --catenary "
                             "configs/catenary_en50318.yaml")
        if speeds is None:
            raise InputError("--speeds: needed with a pantograph config, e.g. --speeds "
                             "100,140,160")
        cfg = config_mod.load(args.config)
        if cfg.pam is None:
            raise InputError(f"{args.config}: no 'pam' section: the interaction compares the "
                             "articulated model with its PRM")
        case = catenary_config.with_spans(catenary_config.load(args.catenary), args.spans)
        result = args.result or (args.out or default_out(args.config, cfg.name)) / "result.json"
        origin_note = check_origin(result, cfg, args.result is not None)
        trains = pipeline_interaction.compare_trains(args.config, result)
        name, data, inputs = cfg.name, cfg.data_files(), (args.catenary,)
        title = f"{cfg.name} (PAM and its PRM) on {case.name}"
    out = args.out or default_out(args.config, name)
    # the folder is opened (and so checked) before any work, like identify's
    with outputs.RunFolder(out, "interaction", args.config, data=data, inputs=inputs) as folder:
        res = pipeline_interaction.run_interaction(
            case, speeds, trains=trains, sweep=sweep, contact_stiffness=args.contact_stiffness,
            workers=args.workers, title=title, log=log,
            warn=lambda w: print(w, file=sys.stderr, flush=True))
        runfiles.write_interaction(folder.dir, res, sweep)
        wrote = folder.commit()
    print(report.tables(res, sweep, compare=trains is not None))
    for n in filter(None, [origin_note, *report.notes(res)]):
        print(n)
    print(wrote_line(out, wrote))
    return 0


cli = entry_point(main)
