"""``python -m panto_casadi.study CONFIG --vary KEY=LO:HI:N ...`` (a grid) or ``--spread KEY=±P%
... --samples N`` (a sample): how each design choice moves the identified PRM.

Every variant runs the whole chain (:func:`panto_casadi.pipeline.run_variant`) on the local
process pool or a Dask cluster (:mod:`panto_casadi.studies.engines`); results are journaled as
they arrive (:mod:`panto_casadi.studies.journal`), so a study that was interrupted resumes with
the same command. The sensitivities and figure come from :mod:`panto_casadi.studies.report`.
"""

from __future__ import annotations

if __name__ == "__main__":  # python -m: the signal handlers first, then the heavy imports
    from .launch import launch

    launch("study")  # imports this module as panto_casadi.study, runs it and exits

import os

from . import config as config_mod
from . import fileio, outputs, pipeline
from .cli import check_interrupt, default_out, entry_point, parser, whole_number
from .errors import InputError
from .reports import study as tables
from .reports import wrote
from .studies import design as design_mod
from .studies import engines, report
from .studies.journal import NAME as JOURNAL_NAME
from .studies.journal import Journal
from .studies.runner import FIELDS

DESCRIPTION = """\
Run the identification of the pantograph in CONFIG for many variants of its config and report
how each varied key moves the identified PRM (m_a, K_c, D_c, F_c). A KEY is any numeric key
path of the config, e.g. pam.joints.joint3.dry, pam.bodies.upper_arm.mass, pam.geometry.R1,
step.delta_Fy, an element of a list as pam.geometry.pivot2[0].

Designs (one kind per study):
  --vary KEY=LO:HI:N     full factorial grid: N equally spaced levels of each KEY, every
                         combination (N = 1: one fixed value, LO = HI)
  --spread KEY=+-P%      N variants (--samples) around the config's values: uniform on
  --spread KEY=~P%       x0 (1 +- P/100), or normal with sigma = P % of x0; a Latin hypercube
                         (--sampling lhs, default) or Monte Carlo (--sampling mc), drawn from
                         --seed (default 0: the same command gives the same variants)
At most 10,000 variants. Every variant runs the whole chain: steady state, damped and undamped
PAM steps, two-stage identification. A variant that fails (a bad value, no steady state, a
solver failure) is a row with its reason; the study goes on.

Engines: a local process pool (--workers), or with --scheduler tcp://HOST:PORT a Dask
distributed cluster (pip install 'panto_casadi[cluster]'; the workers need the package
installed, not your files: each task carries its variant's config).

Writes to DIR:
  study.csv    one row per variant: variant, one column per KEY (named by its path), m_a [kg],
               K_c [m/N], D_c [N s/m], F_c [N], nrmse [-], status ("ok" or "failed"),
               wall_s, message (why a variant failed)
  study.json   the design, the summary (wall_s of this run, task_time_s: the variants' own
               wall times summed) and the sensitivities of each PRM parameter to each
               key: standardized regression coefficients (src, with r2), regression slopes
               and elasticities (% per %); for a grid also finite-difference slopes
  study.png    tornado charts of the SRC and scatter plots of each parameter against each key
  study.journal.jsonl  every variant's result as it arrived (kept beside the outputs): a
               study that was interrupted, or lost a worker, resumes with the same command and
               --out and runs only the missing variants; delete it to recompute everything
A progress bar with the ETA goes to stderr, the summary to stdout.
Exit status: 0 all variants ok, 1 some failed (their rows say why), 2 bad input (nothing
written), 3 all failed, 130/143 interrupted (the journal keeps what was done)."""

def main(argv=None) -> int:
    p = parser("python -m panto_casadi.study", DESCRIPTION,
               quiet_help="no progress bar on stderr")
    p.add_argument("--vary", action="append", metavar="KEY=LO:HI:N", default=[],
                   help="a grid factor: N levels of KEY from LO to HI (repeat for a full "
                        "factorial grid)")
    p.add_argument("--spread", action="append", metavar="KEY=±P%", default=[],
                   help="a sampled factor: KEY=±P%% (or +-P%%) uniform, KEY=~P%% normal with "
                        "sigma = P %% of the config's value (repeat for several keys)")
    p.add_argument("--samples", metavar="N", default=None,
                   help="number of variants of a --spread design (1 to 10,000)")
    p.add_argument("--sampling", metavar="lhs|mc", default=None,
                   help="a --spread design's sampling: lhs (Latin hypercube, default) or mc "
                        "(Monte Carlo)")
    p.add_argument("--seed", metavar="S", default=None,
                   help="seed of a --spread design's random generator (default 0)")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="run on the Dask distributed cluster of this scheduler, e.g. "
                        "tcp://10.0.0.5:8786 (needs the 'cluster' extra)")
    p.add_argument("--workers", metavar="N", default=None,
                   help="local processes, one variant each (default: all cores, here "
                        f"{os.cpu_count()}); 1 runs in this process")
    args = p.parse_args(argv)
    workers = whole_number(args.workers, "--workers", 1)
    if args.scheduler is not None:
        if workers is not None:
            raise InputError("--workers: the cluster's workers run a --scheduler study; give "
                             "one of the two")
        if not engines.distributed_available():
            raise InputError(f"--scheduler: needs dask.distributed, which is not installed; "
                             f"{engines.INSTALL_HINT}")
    cfg = config_mod.load(args.config)
    pipeline.check_study_config(cfg, "a study simulates the PAM of each variant")
    design = design_mod.from_options(cfg, args.vary, args.spread,
                                     whole_number(args.samples, "--samples", 1), args.sampling,
                                     whole_number(args.seed, "--seed", 0))
    data = config_mod.read_yaml(args.config)
    data["name"] = cfg.name  # the variants keep the pantograph's name, whatever their source
    # before the pool and the output folder: a design of invalid configs only is bad input
    design_mod.check_variants(data, design, "--vary" if args.vary else "--spread", cfg)
    out = args.out or default_out(args.config, cfg.name)
    engine = engines.engine_for(args.scheduler, workers)
    try:
        with outputs.RunFolder(out, "study", cfg.source, data=cfg.data_files()) as folder, \
                Journal(folder.out / JOURNAL_NAME) as journal:
            where = engine.describe(len(design))
            bar: list[tables.StudyBar] = []

            def started(resumed: int, _to_run: int) -> None:
                bar.append(tables.StudyBar(len(design), resumed, quiet=args.quiet))

            def done(i: int, row: dict) -> None:
                bar[0].advance(f"variant {i}: {row['status']}")

            res = pipeline.run_study(data, design, engine, journal, on_done=done, cfg=cfg,
                                     on_start=started, check=check_interrupt)
            sens = report.sensitivities(design, res.rows)
            fileio.write_rows(folder.dir / "study.csv", ("variant", *design.keys, *FIELDS),
                              res.rows)
            fileio.write_json(folder.dir / "study.json", tables.summary(cfg, res, sens, where))
            fig = report.figure(design, res.rows, sens,
                                f"{cfg.name}: sensitivity of the identified PRM")
            fileio.save_figure(fig, folder.dir / "study.png")
            written = folder.commit()
    finally:
        engine.close()
    print(tables.table(cfg, res, sens, where))
    print(f"{wrote(out, written)} (journal {out}/{JOURNAL_NAME})")
    n_ok = sum(r["status"] == "ok" for r in res.rows)
    return 0 if n_ok == len(res.rows) else (1 if n_ok else 3)


cli = entry_point(main)
