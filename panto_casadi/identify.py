"""``python -m panto_casadi.identify CONFIG``: the project's main job.

PAM steady state → damped and undamped step responses → two-stage PRM identification → report.
With a ``measurement`` section the reference is the measured waveform instead of the PAM's.
"""

from __future__ import annotations

if __name__ == "__main__":  # python -m: the signal handlers first, then the heavy imports
    from .launch import identify

    identify()  # imports this module as panto_casadi.identify, runs it and exits

import dataclasses
import sys

from . import config as config_mod
from . import outputs, pipeline, reports, runfiles
from .cli import Progress, check_interrupt, default_out, entry_point, parser
from .codegen.fmu import NO_STATIC_FORCE
from .errors import InputError
from .reports import identify as report

DESCRIPTION = """\
Identify the two-mass Pantograph Reference Model (PRM, eq. 12) of the pantograph in CONFIG:
simulate the articulated model's (PAM) response to the contact-force step, undamped and damped,
and fit the PRM's m_a, K_c, D_c, F_c to it (eq. 14) by a multiple-shooting NLP solved with
IPOPT: stage 1 fits (m_a, K_c) undamped, stage 2 all four with the dry friction as a relaxed
complementarity driven to sigma <= 1e-8. With a 'measurement' section in CONFIG the measured
waveform is fitted instead. Writes to DIR:
  result.json     status, stage1, prm, fit, solver (SI units, compliances in m/N)
  waveforms.csv   t,y_ref,y1_prm (s, m, m)
  fit.png         reference and PRM waveform with the residual (the paper's Fig. 10)
  frf.png         receptance at the panhead of the linearized PAM and the PRM, 0.1-20 Hz
                  (magnitude and phase; result.json "frf": resonances, largest dB error)
  result.json also has "uncertainty": std, 95 % interval and correlation of m_a, K_c, D_c,
                  F_c from the Gauss-Newton Jacobian with the residual variance as noise
                  (narrower than the true uncertainty when the misfit is model error)
  pam.json, torques.png, coefficients.png, pam_step.csv, step.png   (PAM reference only)
In frequency (identify.domain: frequency, or a 'frequency_response' section: a measured
receptance at the panhead) a chain of 2 or 3 masses is fitted to the receptance by IPOPT
instead: result.json (chain, prm for 2 masses, fit, uncertainty, frf), frf_fit.csv and
frf_fit.png (data and fit). identify.domain: both fits the PAM in time and in frequency and
reports both PRMs side by side with their errors in both domains.
Every run's files are published together with manifest.json, or not at all: a failed or
interrupted run leaves the previous results untouched and records itself in failure.json.
Exit status: 0 ok, 2 bad input (nothing written), 3 solver failure (failure.json then holds
the failed result), 130 SIGINT, 143 SIGTERM."""


def _progress_line(log):
    def cb(d: dict) -> None:
        check_interrupt()  # a Ctrl-C inside IPOPT ends its solve: end the run here
        sigma = "" if d["sigma"] is None else f", sigma {d['sigma']:.0e}"
        name = {1: "stage 1 (m_a, K_c; undamped)", 2: "stage 2 (all four)",
                3: "polish (Gauss-Newton, exact friction)"}[d["stage"]]
        # The NLPs report their scaled objective; the polish the sum of squares of eq. (14).
        what = "sum of squares" if d["stage"] == 3 else "objective"
        unit = " m^2" if d["stage"] == 3 else ""
        log(f"{name}{sigma}: {d['iterations']} iterations, {what} {d['objective']:.4g}{unit}, "
            f"{d['status']}, t = {d['wall_s']:.2f} s")
    return cb


def main(argv=None) -> int:
    p = parser("python -m panto_casadi.identify", DESCRIPTION)
    p.add_argument("--export", action="store_true",
                   help="also export the identified PRM and the PAM as C code and .casadi "
                        "files into DIR (see python -m panto_casadi.export --help)")
    p.add_argument("--fmu", action="store_true",
                   help="with --export: also write the FMI 2.0 units DIR/fmu/prm.fmu and "
                        "DIR/fmu/pam.fmu (needs FMPy for the FMI headers)")
    p.add_argument("--no-figures", action="store_true",
                   help="write no PNG figures (batch use: the JSON and CSV files only); by "
                        "default they are drawn in a second process while the run goes on")
    p.add_argument("--domain", choices=config_mod.DOMAINS, default=None,
                   help="what a PAM's PRM is fitted to, instead of the config's "
                        "identify.domain: time (the step response), frequency (the linearized "
                        "PAM's receptance) or both (each, side by side)")
    args = p.parse_args(argv)
    if args.fmu and not args.export:
        p.error("--fmu needs --export")
    log = Progress(args.quiet)
    cfg = config_mod.load(args.config)
    if args.domain is not None:
        cfg = dataclasses.replace(cfg, identify=dataclasses.replace(cfg.identify,
                                                                    domain=args.domain))
        try:
            cfg.validate()
        except InputError as e:
            raise InputError(f"--domain {args.domain}: {e}") from None
    fr = cfg.frequency_response
    if args.fmu and fr is not None and fr.chain.order != 2:
        raise InputError(f"--fmu: the FMUs are built for the two-mass PRM, and "
                         f"frequency_response.chain.order is {fr.chain.order} (--export alone "
                         "exports the chain's C)")
    if args.fmu and cfg.pam is None and cfg.measurement is None:
        raise InputError(NO_STATIC_FORCE)
    out = args.out or default_out(args.config, cfg.name)
    with (outputs.RunFolder(out, "identify", cfg.source, data=cfg.data_files()) as folder,
          runfiles.Figures(enabled=not args.no_figures) as figures):
        early = runfiles.EarlyFiles(folder.dir, figures)
        result = pipeline.run_identify(cfg, log, progress=_progress_line(log),
                                       on_references=early.references,
                                       on_identified=early.identified, on_frf=early.frf)
        check_interrupt()
        failed = runfiles.failure(result)
        if failed is not None:
            figures.close(stop=True)  # nothing more drawn into a folder that is not published
            folder.fail(failed[0], detail={"result": failed[1]})
            print(f"error: {failed[0]}; recorded in {folder.out}/{outputs.FAILURE}",
                  file=sys.stderr)
            return 3
        runfiles.write_identify(folder.dir, result, early)
        if args.export:
            model, setup = pipeline.identified(result)
            pipeline.export(cfg, model, folder.dir, setup=setup, fmu=args.fmu, log=log)
        check_interrupt()
        published = folder.commit()
    print(report.report(result))
    print(reports.wrote(out, published))
    return 0


cli = entry_point(main)
