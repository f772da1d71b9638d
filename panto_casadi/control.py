"""``python -m panto_casadi.control CONFIG``: a contact-force controller for the active
pantograph, designed on the identified PRM of CONFIG, generated as C, and (with --catenary)
closed around the articulated pantograph on the finite-element catenary
(:func:`panto_casadi.pipeline_control.run_control`)."""

from __future__ import annotations

if __name__ == "__main__":  # python -m: the signal handlers first, then the heavy imports
    from .launch import launch

    launch("control")  # imports this module as panto_casadi.control, runs it and exits

import sys
from pathlib import Path

from . import config as config_mod
from . import fileio, outputs, pipeline_control, runfiles
from .catenary import config as catenary_config
from .cli import Progress, check_interrupt, default_out, entry_point, parse_values, parser
from .controller import figures
from .controller import guards as controller_guards
from .controller.options import LAWS, ActuatorOptions, DesignOptions, SensorOptions
from .errors import InputError
from .reports import control as report
from .results import check_origin, read_chain

DESCRIPTION = """\
Design an active-pantograph contact-force controller from the identified PRM of CONFIG
(DIR/result.json from 'python -m panto_casadi.identify CONFIG'): a Kalman estimator whose
prediction is the exported prm_advance, driven by the measured contact force and corrected by
the frame displacement y1 at M5 (a result of a three-mass chain: the chain, its lowest mass's
displacement); an LQR with integral action on the contact-force error,
designed on prm_linear with the actuator's delay and lag and the line's mean contact
stiffness; the whole sample step one CasADi Function, ctrl_update, generated to C. Writes to
DIR:
  c/controller.c, c/controller.h   ctrl_init(state*), ctrl_step(state*, meas[2], u*): the
                                   C contract, a thin wrapper over the generated law
  c/ctrl_law.c, c/ctrl_law.h       ctrl_update(state, meas) -> (state_next, u), by CasADi
  c/prm.*, *.casadi, libpanto_models.so  the PRM (and PAM) as identify --export writes them
  libcontroller.so                 controller.c + ctrl_law.c (-O2 -fPIC -shared, strict flags)
  control.json                     design, stability, ctrl_step time and, with --catenary,
                                   {"runs": [{"plant", "speed_kmh", "passive", "active",
                                   "u_max_N", "du_max_N_per_s", ...}]}
With --catenary CASE, the closed loop on the FE catenary, passive against active: the PAM of
CONFIG as the plant (designed on the PRM, run on the articulated pantograph with joint
friction), the C controller called through libcontroller.so every sample, at each --speed;
and the case's reference pantograph (its lumped chain as a PRM, F_c = 0) at
--reference-speed, with a controller designed on it for the frame actuator (reference/c/,
reference/libcontroller.so) and one for an active panhead (reference_panhead/...). The
controller gets the speed, span length and dropper spacing (ctrl_set_line). control.json's
"sensitivity": |S| at the line's harmonics per speed, PRM +-20 %. Also writes
  control_force.png, control_actuator.png, control_spectrum.png
  control_runs.csv    plant,actuator,speed_kmh,mode,x_m,t_s,force_N,force_filtered_N
  control_samples.csv plant,actuator,speed_kmh,t_s,y1_m,force_N,u_N: the controller's
                      measurements (with noise) and commands, every sample
Exit status: 0 ok, 2 bad input (missing result.json, bad option), 3 solver failure,
130 SIGINT, 143 SIGTERM."""

DEFAULT_SPEEDS = ",".join(str(v) for v in range(40, 161, 10))


def _parser():
    p = parser("python -m panto_casadi.control", DESCRIPTION)
    p.add_argument("--catenary", type=Path, default=None,
                   help="catenary case for the closed loop, e.g. configs/catenary_en50318.yaml "
                        "(without it: design and C only)")
    p.add_argument("--speed", default=None,
                   help=f"comma-separated speeds [km/h] of the PAM runs (default "
                        f"{DEFAULT_SPEEDS})")
    p.add_argument("--reference-speed", type=float, default=None,
                   help="speed [km/h] of the reference-pantograph run (default: the case's "
                        "highest validation speed; 0: no reference run)")
    p.add_argument("--spans", type=int, default=None,
                   help="number of spans of the catenary (default: the case's); statistics "
                        "over the central two")
    p.add_argument("--result", type=Path, default=None,
                   help="identify's result.json (default: DIR/result.json)")
    p.add_argument("--seed", type=int, default=0, help="seed of the sensor noise (default 0)")
    p.add_argument("--static-force", type=float, default=None,
                   help="static contact force [N] the controller holds, for a result without "
                        "one (a frequency-response fit, e.g. a three-mass chain; default: the "
                        "--catenary case's pantograph's)"),
    p.add_argument("--law", choices=LAWS, default="lqr",
                   help="control law: lqr (LQR behind the speed gate, default) or harmonic "
                        "(an internal model of the span-periodic disturbance)")
    p.add_argument("--span-harmonics", type=int, default=None, metavar="N",
                   help="with --law lqr: treat the lowest N span harmonics n v/L apart, as "
                        "--span-mode says (0 to 24, default 1; 0: the LQR alone)")
    p.add_argument("--span-mode", choices=("notch", "cancel"), default=None,
                   help="what --span-harmonics does: notch (default), take those harmonics "
                        "out of the LQR's command where the LQR alone would amplify them on "
                        "its design model (|S| > 1), so the contact force keeps its passive "
                        "content there on any plant; cancel, LMS cancellers that drive them "
                        "to zero on the design model (not robust, see the README)")
    a, s = ActuatorOptions(), SensorOptions()
    for name, default, unit, what in (
            ("lag", a.lag_s, "s", "actuator first-order lag"),
            ("delay", a.delay_s, "s", "actuator transport delay"),
            ("force-limit", a.force_limit_N, "N", "actuator force limit"),
            ("rate-limit", a.rate_limit_N_per_s, "N/s", "actuator rate limit"),
            ("period", s.period_s, "s", "sampling and control period"),
            ("noise-y1", s.noise_y1_m, "m", "noise on the frame displacement"),
            ("noise-force", s.noise_force_N, "N", "noise on the contact force")):
        p.add_argument(f"--{name}", type=float, default=default,
                       help=f"{what} [{unit}] (default {default:g})")
    return p


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    log = Progress(args.quiet)
    actuator = ActuatorOptions(lag_s=args.lag, delay_s=args.delay,
                               force_limit_N=args.force_limit,
                               rate_limit_N_per_s=args.rate_limit)
    sensor = SensorOptions(period_s=args.period, noise_y1_m=args.noise_y1,
                           noise_force_N=args.noise_force)
    for name, value in (("--span-harmonics", args.span_harmonics),
                        ("--span-mode", args.span_mode)):
        if value is not None and args.law != "lqr":
            raise InputError(f"{name}: only with --law lqr (the harmonic law has its own "
                             "cancellers)")
    if args.span_mode is not None and args.span_harmonics == 0:
        raise InputError("--span-mode: has no effect with --span-harmonics 0")
    given = {"lqr_span_harmonics": args.span_harmonics, "lqr_span_mode": args.span_mode}
    options = DesignOptions(law=args.law, **{k: v for k, v in given.items() if v is not None})
    actuator.validate()
    sensor.validate()
    options.validate()
    if args.speed is not None and args.catenary is None:
        raise InputError("--speed: needs --catenary (the closed loop runs on a catenary case)")
    speeds = (parse_values(args.speed or DEFAULT_SPEEDS, "--speed", "speeds", "km/h", "160")
              if args.catenary else [])
    cfg = config_mod.load(args.config)
    out = args.out or default_out(args.config, cfg.name)
    result_path = args.result or out / "result.json"
    if note := check_origin(result_path, cfg, args.result is not None):
        print(note)
    prm = read_chain(result_path, args.config)  # the PRM, or a chain without one; before work
    controller_guards.check_timing(prm, actuator.delay_s, sensor.period_s, actuator.lag_s)
    case = (catenary_config.with_spans(catenary_config.load(args.catenary), args.spans)
            if args.catenary is not None else None)
    # Keyed by the pantograph config (and its data) only, like identify: the controller sits
    # beside the result.json it was designed from; the catenary is recorded in control.json.
    with outputs.RunFolder(out, "control", cfg.source, data=cfg.data_files()) as folder:
        stage = folder.dir
        res = pipeline_control.run_control(
            cfg, prm, stage, actuator, sensor, case=case, speeds=speeds,
            reference_speed=args.reference_speed, seed=args.seed,
            catenary_path=args.catenary, options=options, log=log,
            tick=check_interrupt, static_force=args.static_force)
        runfiles.export_control(cfg, res, stage, log)  # the PRMs, as identify --export
        if res.runs:
            pairs = [(r.label, r.pair) for r in res.runs]
            title = f"{cfg.name} on {case.name}"
            fileio.save_figure(figures.contact_force(pairs, title), stage / "control_force.png")
            fileio.save_figure(figures.actuator(pairs, title), stage / "control_actuator.png")
            fileio.save_figure(figures.spectrum(pairs, title), stage / "control_spectrum.png")
            fileio.write_rows(stage / "control_runs.csv", report.RUNS_CSV, report.run_rows(res))
            fileio.write_rows(stage / "control_samples.csv", report.SAMPLES_CSV,
                              report.sample_rows(res))
        fileio.write_json(stage / "control.json", res.to_json())
        files = folder.commit()
    print(report.summary(res, cfg.name, result_path))
    print(report.wrote(out, files))
    nominal = res.stability["nominal_spectral_radius"]
    worst = res.stability["worst_spectral_radius_pm20"]
    if max(nominal, worst) >= 1:
        # published for inspection, but not a usable design: exit 3
        where = "on its design model" if nominal >= 1 else "with the model off by +-20 %"
        print(f"error: the controller design is UNSTABLE {where} (spectral radius "
              f"{max(nominal, worst):.6f} >= 1); see {out}/control.json", file=sys.stderr)
        return 3
    return 0


cli = entry_point(main)
