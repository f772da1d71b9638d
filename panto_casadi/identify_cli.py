"""``python -m panto_casadi.identify CONFIG``: the project's main job.

PAM steady state → damped and undamped step responses → two-stage PRM identification → report.
With a ``measurement`` section the reference is the measured waveform instead of the PAM's.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

from . import config as config_mod
from . import fileio, measurement, plots, step, validate
from .cli import Progress, default_out, parser, run
from .errors import InputError
from .identify import IdentifyOptions, IdentifyResult, Reference, identify
from .prm import PRMParams

#: The paper's Table 2, printed beside the identified values for comparison only.
PAPER_TABLE2 = {"m_a": 15.5, "K_c": 0.01, "D_c": 0.62, "F_c": 0.81}
UNITS = {"m_a": "kg", "K_c": "m/N", "D_c": "N s/m", "F_c": "N", "m_b": "kg", "K_d": "m/N",
         "D_d": "N s/m"}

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
Exit status: 0 ok, 2 bad input, 3 solver failure (result.json then has status "failed")."""


def _options(cfg: config_mod.Config) -> IdentifyOptions:
    """The config's identify section over IdentifyOptions' defaults; problems name the key."""
    given = {k: v for k, v in dataclasses.asdict(cfg.identify).items() if v is not None}
    opts = dataclasses.replace(IdentifyOptions(), **given)
    try:
        opts.validate()
    except InputError as e:
        raise InputError(f"identify.{e}") from None
    return opts


def _fixed(cfg: config_mod.Config) -> dict:
    if cfg.prm.fixed is not None:
        return dataclasses.asdict(cfg.prm.fixed)
    p = cfg.pam
    return {"m_b": p.bodies.panhead.mass, "K_d": p.panhead_springs.K7,
            "D_d": p.panhead_springs.D7}


def references(cfg: config_mod.Config, log):
    """(damped reference, undamped reference or None, PAM outputs to write or {},
    (PAM model, operating point) or None)."""
    if cfg.measurement is not None:
        ref = measurement.load(cfg.measurement)
        log(f"measured reference: {ref.t.size} samples over {ref.t[-1]:.2f} s")
        return ref, None, {}, None
    from .pam_cli import build_model, step_files, write_pam_outputs

    model, op = build_model(cfg, log)
    log(f"simulating the PAM step of {cfg.step.delta_Fy:g} N, damped")
    damped = step.run(cfg, model=model, op=op)
    log(f"simulating the PAM step, undamped (stage 1 reference); damped took "
        f"{damped.wall_s:.2f} s")
    undamped = step.run(cfg, undamped_variant=True, model=model, op=op)
    refs = [Reference(t=r.t, y=r.y5, delta_Fy=r.delta_Fy, F_y0=r.F_y0)
            for r in (damped, undamped)]

    def write_pam(out: Path):
        for name, write in step_files(damped).items():
            write(out / name)
        write_pam_outputs(out, model, op, {"step": damped.summary(),
                                           "step_undamped": undamped.summary()})

    return refs[0], refs[1], {"pam": write_pam}, (model, op)


def result_json(cfg, res: IdentifyResult, frf: dict | None = None,
                unc: dict | None = None) -> dict:
    out = {"status": res.status, "config": str(cfg.source) if cfg.source else None,
           "reference": "measurement" if cfg.measurement is not None else "pam"}
    if res.message:
        out["message"] = res.message
    out["stage1"] = {k: res.stage1.get(k) for k in ("m_a", "K_c", "iterations", "wall_s",
                                                     "source")}
    if res.prm is not None:
        out["prm"] = {**dataclasses.asdict(res.prm), "F_ext_N": res.F_ext_N}
        out["paper_table2"] = PAPER_TABLE2
    out["fit"] = res.fit
    if unc is not None:
        out["uncertainty"] = unc
    if frf is not None:
        out["frf"] = frf
    out["solver"] = {"iterations": res.solver.get("iterations"),
                     "wall_s": res.solver.get("wall_s"),
                     "build_s": res.solver.get("build_s"),
                     "steps": res.solver.get("steps")}
    return out


def print_table(res: IdentifyResult, unc=None, table2: bool = True) -> None:
    """The identified values, beside the paper's Table 2 (a DSA150 modelled by the PAM) when
    ``table2``; with ``unc`` (validate.Uncertainty) also each parameter's standard error and
    95 % interval."""
    p = res.prm
    iv = f"{'std':>11}{'95 % interval (*)':>26}" if unc is not None else ""
    t2 = f"{'paper Table 2':>16}{'deviation':>11}" if table2 else ""
    print(f"{'':6}{'identified':>14}{iv}{t2}  unit")
    for i, k in enumerate(("m_a", "K_c", "D_c", "F_c")):
        v, ref = getattr(p, k), PAPER_TABLE2[k]
        iv = ""
        if unc is not None:
            lo, hi = unc.ci95[i]
            iv = f"{unc.std[i]:11.3g}{f'[{lo:.6g}, {hi:.6g}]':>26}"
        t2 = f"{ref:16.5g}{100 * (v / ref - 1):+10.1f}%" if table2 else ""
        print(f"{k:6}{v:14.5g}{iv}{t2}  {UNITS[k]}")
    pad = " " * 37 if unc is not None else ""
    for k in ("m_b", "K_d", "D_d"):
        print(f"{k:6}{getattr(p, k):14.5g}{pad}{'(fixed)':>16}{'':11}  {UNITS[k]}")
    print(f"{'F_ext':6}{res.F_ext_N:14.5g}{pad}{'(eq. 15)':>16}{'':11}  N")
    print(f"fit: rms {1e3 * res.fit['rms_m']:.3f} mm, nrmse {100 * res.fit['nrmse']:.2f} % of "
          f"peak-to-peak; solver {res.solver['iterations']} IPOPT iterations, "
          f"{res.solver['wall_s']:.2f} s")
    if unc is not None:
        print(f"(*) Gauss-Newton, white-noise residual s = {1e3 * unc.sigma_m:.3f} mm, "
              f"N = {unc.n}.\n"
              f"    Residual lag-1 autocorrelation {unc.lag1_autocorrelation:.4f}: if that is "
              f"model error, not noise, the intervals are about {unc.ar1_inflation:.3g}x too "
              f"narrow (AR(1)).")


def _progress_line(log):
    def cb(d: dict) -> None:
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
    args = p.parse_args(argv)
    log = Progress(args.quiet)
    cfg = config_mod.load(args.config)
    out = args.out or default_out(args.config, cfg.name)
    options = _options(cfg)
    damped, undamped, writers, pam_model = references(cfg, log)
    guess = None
    if cfg.prm.guess is not None:
        g = cfg.prm.guess
        guess = PRMParams(m_a=g.m_a, K_c=g.K_c, D_c=g.D_c, F_c=g.F_c, **_fixed(cfg))
    res = identify(damped, _fixed(cfg), undamped=undamped, options=options, guess=guess,
                   progress=_progress_line(log))
    if res.status != "ok":
        fileio.write_json(out / "result.json", result_json(cfg, res))
        print(f"error: identification failed: {res.message}; wrote {out}/result.json",
              file=sys.stderr)
        return 3
    for write in writers.values():
        write(out)
    log("confidence intervals (Gauss-Newton, finite-difference Jacobian)")
    unc = validate.uncertainty(res.prm, damped, dt=options.sim_dt)
    frf = None
    if pam_model is not None:
        fr = validate.frequency_response(*pam_model, res.prm)
        frf = fr.summary()
        fig = plots.frf(fr.f_hz, fr.pam, fr.prm,
                        f"{cfg.name}: receptance at the panhead, linearized PAM and PRM "
                        f"(max error {frf['max_magnitude_error_dB']:.1f} dB)",
                        frf["pam_resonances_Hz"], frf["prm_resonances_Hz"])
        fileio.save_figure(fig, out / "frf.png")
    fileio.write_csv(out / "waveforms.csv", ["t", "y_ref", "y1_prm"], [res.t, res.y_ref,
                                                                     res.y_fit])
    source = "PAM" if cfg.measurement is None else "measurement"
    fig = plots.fit(res.t, res.y_ref, res.y_fit,
                    f"{cfg.name}: PRM fitted to the {source} step response "
                    f"(nrmse {100 * res.fit['nrmse']:.2f} %)")
    fileio.save_figure(fig, out / "fit.png")
    exported = []
    if args.export:
        from .export import export_all

        log("exporting C code and .casadi files")
        exported = export_all(cfg, res.prm, out, log=log)
    fileio.write_json(out / "result.json", result_json(cfg, res, frf, unc.to_json()))
    print(f"PRM of {cfg.name} identified from the {source} step response "
          f"(delta_Fy = {damped.delta_Fy:g} N)")
    print_table(res, unc, table2=cfg.measurement is None)
    if frf is not None:
        fp, fr_ = frf["pam_resonances_Hz"], frf["prm_resonances_Hz"]
        print(f"frf: resonances PAM {fp[0]:.3f}, {fp[1]:.3f} Hz; PRM {fr_[0]:.3f}, "
              f"{fr_[1]:.3f} Hz; largest magnitude error {frf['max_magnitude_error_dB']:.2f} dB "
              f"at {frf['max_magnitude_error_at_Hz']:.3f} Hz (0.1-20 Hz)")
    print(f"wrote {out}/result.json, waveforms.csv, fit.png" + (", frf.png" if frf else "")
          + (", pam.json, torques.png, coefficients.png, pam_step.csv, step.png" if writers
             else "") + (f", {len(exported)} exported files" if exported else ""))
    return 0


if __name__ == "__main__":
    run(main)
