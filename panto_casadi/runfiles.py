"""The files a run publishes, written into its staging folder (:class:`outputs.RunFolder`):
the PAM's (``pam`` and ``identify``), the time-domain identification's, the frequency
fit's and the control command's export of its PRMs. Commands call these; the library below
the pipeline never writes files.

Every function takes a pipeline result and a folder, writes, and returns nothing the report
needs: the report's "wrote ..." line comes from what the folder published
(:func:`panto_casadi.reports.wrote`).
"""

from __future__ import annotations

import multiprocessing
import signal
from concurrent.futures import Future, ProcessPoolExecutor
from pathlib import Path

import numpy as np

from . import codegen, fileio, pipeline, plots
from .analysis import frf as analysis_frf
from .models.steady import PAMSetup
from .results import both_json, frequency_json, identify_json
from .simulation.pam_step import StepResponse

# --------------------------------------------------------------------------------------------
# Figures: rendered beside the run (a worker process), or not at all


def _render(name: str, path: Path, args: tuple) -> None:
    """Draw figure ``name`` of :mod:`plots` with ``args`` and save it to ``path`` (in the
    worker)."""
    fileio.save_figure(getattr(plots, name)(*args), path)


def _worker_init() -> None:
    # The command handles Ctrl-C and SIGTERM; the worker must not die on them half-way.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


class Figures:
    """The PNG figures of a run, drawn in one worker process while the run goes on.

    A figure costs 0.1-0.5 s of matplotlib per panel (more on a loaded machine), and the PAM's
    figures do not depend on the identification: submitted when their data exist, they are
    drawn on the second core during the solve. The worker starts when the context is entered
    and loads matplotlib and its fonts at once (:func:`plots.preload`, ~0.5 s), beside the
    PAM's simulation, so that the first figure is drawn as soon as its data exist.
    ``enabled=False`` (``--no-figures``) draws none; ``concurrent=False``, or no fork start
    method (not Linux), draws each in turn at :meth:`submit`. :meth:`wait` before the run
    folder is published; use as a context manager so that the worker ends with the run,
    whatever happens (on an error it is stopped, not waited for).
    """

    def __init__(self, enabled: bool = True, concurrent: bool = True):
        self.enabled = enabled
        self.concurrent = concurrent and "fork" in multiprocessing.get_all_start_methods()
        self._pool: ProcessPoolExecutor | None = None
        self._jobs: list[Future] = []

    def _start(self) -> None:
        if self._pool is None:
            self._pool = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("fork"),
                                             initializer=_worker_init)
            self._jobs.append(self._pool.submit(plots.preload))

    def submit(self, name: str, path: Path, *args) -> None:
        """Draw plots.<name>(*args) into ``path``."""
        if not self.enabled:
            return
        if not self.concurrent:
            _render(name, path, args)
            return
        self._start()
        self._jobs.append(self._pool.submit(_render, name, path, args))

    def wait(self) -> None:
        """Every submitted figure written (a drawing error is raised here)."""
        jobs, self._jobs = self._jobs, []
        for job in jobs:
            job.result()

    def close(self, stop: bool = False) -> None:
        """End the worker: after its figures, or at once with ``stop`` (nothing more is
        drawn)."""
        if self._pool is not None:
            pool, self._pool = self._pool, None
            if stop:
                # e.g. a bad input found after the worker started: do not wait for its
                # preload; the folder is not published. SIGKILL, not SIGTERM: a worker just
                # forked still has the command's handler, which would print a traceback.
                for proc in list(getattr(pool, "_processes", {}).values()):
                    proc.kill()
            pool.shutdown(wait=True, cancel_futures=True)
            self._jobs = []

    def __enter__(self) -> Figures:
        if self.enabled and self.concurrent:
            self._start()
        return self

    def __exit__(self, exc_type, *exc) -> None:
        self.close(stop=exc_type is not None)


def _inline() -> Figures:
    """Draws each figure at once, in this process (the default of the writers below)."""
    return Figures(concurrent=False)


# --------------------------------------------------------------------------------------------
# The PAM: pam.json, torques.png, coefficients.png, pam_step.csv, step.png


def range_curves(pam: PAMSetup, n: int = 241):
    """Torques and coefficients of eq. (5)/(6) sampled over the working range: (alpha1 [deg],
    {T_ext, T_g, T_fy} [N m], {J_alpha, h_alpha, k_y, h_y, D_alpha})."""
    model = pam.model
    lo, hi = model.config.range_deg
    deg = np.linspace(lo, hi, n)
    a = np.deg2rad(deg)
    F_y = model.contact.map(n)(a)
    T = model.torques.map(n)(alpha1=a, F_y=F_y)
    C = model.coefficients.map(n)(alpha1=a)
    torques = {k: np.asarray(T[k]).ravel() for k in ("T_ext", "T_g", "T_fy")}
    coeffs = {k: np.asarray(C[k]).ravel()
              for k in ("J_alpha", "h_alpha", "k_y", "h_y", "D_alpha")}
    return deg, torques, coeffs


def pam_summary(pam: PAMSetup) -> dict:
    """pam.json without the step: the operating point and the equivalent frame at M5."""
    op = pam.op
    return {
        "operating_point": op.to_json(),
        "equivalent": {
            "mass_kg": op.mass_eq,
            "stiffness_N_per_m": op.stiffness_eq,
            "compliance_m_per_N": 1 / op.stiffness_eq,
            "dy5_dalpha1_m_per_rad": op.s,
        },
    }


def write_step(out: Path, resp: StepResponse, figures: Figures | None = None) -> None:
    """pam_step.csv and step.png of one step response."""
    kind = "undamped" if resp.undamped else "with damping and dry friction"
    a_deg = np.rad2deg(resp.alpha1)
    fileio.write_csv(out / "pam_step.csv", ["t", "alpha1_deg", "y", "y5"],
                     [resp.t, a_deg, resp.y, resp.y5])
    with _inline() if figures is None else _borrowed(figures) as figs:
        figs.submit("step", out / "step.png", resp.t, resp.y5, a_deg,
                    f"PAM response to a {resp.delta_Fy:g} N contact-force step ({kind})")


def write_pam_files(out: Path, pam: PAMSetup, step: StepResponse | None = None,
                    undamped_step: StepResponse | None = None,
                    figures: Figures | None = None) -> dict:
    """pam.json, torques.png, coefficients.png and, with ``step``, pam_step.csv and step.png
    (pam.json then has "step" and, with ``undamped_step``, "step_undamped"); returns pam.json's
    mapping. The figures go to ``figures`` (default: drawn here and now)."""
    with _inline() if figures is None else _borrowed(figures) as figs:
        if step is not None:
            write_step(out, step, figs)
        deg, T, C = range_curves(pam)
        summary = pam_summary(pam)
        if step is not None:
            summary["step"] = step.summary()
        if undamped_step is not None:
            summary["step_undamped"] = undamped_step.summary()
        figs.submit("torques", out / "torques.png", deg, T["T_ext"], T["T_g"], T["T_fy"],
                    pam.op.alpha1_deg, pam.model.config.contact.start_deg)
        figs.submit("coefficients", out / "coefficients.png", deg, C, pam.op.alpha1_deg)
        fileio.write_json(out / "pam.json", summary)
    return summary


class _borrowed:
    """A caller's Figures as a context manager that leaves it open."""

    def __init__(self, figures: Figures):
        self.figures = figures

    def __enter__(self) -> Figures:
        return self.figures

    def __exit__(self, *exc) -> None:
        pass


class EarlyFiles:
    """The hooks of :func:`pipeline.run_identify` that write a time-domain run's files as soon
    as their data exist: the PAM's files (and figures, in the worker) once the references are
    simulated, waveforms.csv and fit.png once the PRM is identified, frf.png once its
    frequency response is compared, while the run goes on (the solve, the intervals).
    :func:`write_identify` writes the rest and waits for the figures."""

    def __init__(self, out: Path, figures: Figures):
        self.out, self.figures = out, figures
        self.wrote_pam = self.wrote_fit = self.wrote_frf = False

    def references(self, refs: pipeline.References) -> None:
        if refs.pam is not None:
            write_pam_files(self.out, refs.pam, refs.damped_step, refs.undamped_step,
                            self.figures)
            self.wrote_pam = True

    def identified(self, cfg, refs: pipeline.References, res) -> None:
        if res.status == "ok":
            write_fit(self.out, cfg, refs, res, self.figures)
            self.wrote_fit = True

    def frf(self, cfg, fr: analysis_frf.FrequencyResponse) -> None:
        write_frf_figure(self.out, cfg, fr, self.figures)
        self.wrote_frf = True


# --------------------------------------------------------------------------------------------
# identify: result.json and the figures of each kind of run


def failure(run) -> tuple[str, dict] | None:
    """(message, result.json mapping) of a failed identify run, for failure.json; None when
    it succeeded. ``run``: what :func:`pipeline.run_identify` returned."""
    if isinstance(run, pipeline.IdentifyRun) and run.result.status != "ok":
        return f"identification failed: {run.result.message}", identify_json(run)
    ff = run.frequency if isinstance(run, pipeline.BothDomains) else run
    if isinstance(ff, pipeline.FrequencyFit) and not ff.fit.success:
        message = f"frequency fit: IPOPT returned {ff.fit.status}"
        return message, {**frequency_json(ff, ff.config), "status": "failed",
                         "message": message}
    return None


def write_identify(out: Path, run, early: EarlyFiles | None = None) -> None:
    """Every file of a successful identify run but the export: result.json, the PAM's files
    (a PAM reference), waveforms.csv, fit.png, frf.png (time domain), frf_fit.csv and
    frf_fit.png (frequency domain). With ``early``, what it wrote already is left out, the
    figures go to its worker, and this returns when they are all written."""
    figures = early.figures if early is not None else None
    with _inline() if figures is None else _borrowed(figures) as figs:
        if isinstance(run, pipeline.IdentifyRun):
            refs = run.references
            if refs.pam is not None and not (early and early.wrote_pam):
                write_pam_files(out, refs.pam, refs.damped_step, refs.undamped_step, figs)
            write_time_files(out, run, figs, fit=not (early and early.wrote_fit),
                             frf=not (early and early.wrote_frf))
            fileio.write_json(out / "result.json", identify_json(run))
        elif isinstance(run, pipeline.BothDomains):
            refs = run.time.references
            if not (early and early.wrote_pam):
                write_pam_files(out, refs.pam, refs.damped_step, refs.undamped_step, figs)
            write_time_files(out, run.time, figs, fit=not (early and early.wrote_fit),
                             frf=not (early and early.wrote_frf))
            write_frequency_files(out, run.frequency, both=run)
            fileio.write_json(out / "result.json", both_json(run))
        else:
            if run.pam is not None:
                write_pam_files(out, run.pam, figures=figs)
            write_frequency_files(out, run)
            fileio.write_json(out / "result.json", frequency_json(run, run.config))
        figs.wait()


def write_fit(out: Path, cfg, refs: pipeline.References, res,
              figures: Figures | None = None) -> None:
    """waveforms.csv and fit.png of an identification."""
    fileio.write_csv(out / "waveforms.csv", ["t", "y_ref", "y1_prm"], [res.t, res.y_ref,
                                                                     res.y_fit])
    source = "PAM" if refs.source == "pam" else "measurement"
    with _inline() if figures is None else _borrowed(figures) as figs:
        figs.submit("fit", out / "fit.png", res.t, res.y_ref, res.y_fit,
                    f"{cfg.name}: PRM fitted to the {source} step response "
                    f"(nrmse {100 * res.fit['nrmse']:.2f} %)")


def write_frf_figure(out: Path, cfg, fr: analysis_frf.FrequencyResponse,
                     figures: Figures | None = None) -> None:
    """frf.png: the receptances of the linearized PAM and the PRM."""
    frf = fr.summary()
    with _inline() if figures is None else _borrowed(figures) as figs:
        figs.submit("frf", out / "frf.png", fr.f_hz, fr.pam, fr.prm,
                    f"{cfg.name}: receptance at the panhead, linearized PAM and PRM "
                    f"(max error {frf['max_magnitude_error_dB']:.1f} dB)",
                    frf["pam_resonances_Hz"], frf["prm_resonances_Hz"])


def write_time_files(out: Path, run: pipeline.IdentifyRun, figures: Figures | None = None,
                     fit: bool = True, frf: bool = True) -> None:
    """frf.png (PAM references; ``frf``), waveforms.csv and fit.png (``fit``) of a time-domain
    run."""
    cfg, refs, res, val = run.config, run.references, run.result, run.validation
    with _inline() if figures is None else _borrowed(figures) as figs:
        if val.frf is not None and frf:
            write_frf_figure(out, cfg, val.frf, figs)
        if fit:
            write_fit(out, cfg, refs, res, figs)


def write_frequency_files(out: Path, ff: pipeline.FrequencyFit,
                          both: pipeline.BothDomains | None = None) -> None:
    """frf_fit.csv (data and fit) and frf_fit.png; with ``both`` the time-domain PRM's
    receptance beside the frequency-domain one."""
    cfg = ff.config
    d, chain = ff.data, ff.fit.chain
    H_fit = chain.receptance(d.f_hz)
    fileio.write_csv(out / "frf_fit.csv", ["f_Hz", "mag_data_m_per_N", "phase_data_deg",
                                           "mag_fit_m_per_N", "phase_fit_deg"],
                     [d.f_hz, d.magnitude, d.phase_deg, np.abs(H_fit),
                      d.phase_deg + np.rad2deg(np.angle(H_fit / d.H))])
    if both is not None:
        curves = [("PRM, time domain", analysis_frf.prm_linear_model(both.time.result.prm)
                   .receptance(d.f_hz)), ("PRM, frequency domain", H_fit)]
        title = f"{cfg.name}: receptance at the panhead, the PAM and both PRMs"
    else:
        what = "PRM" if chain.n == 2 else f"{chain.n}-mass chain"
        curves = [(f"{what} (fitted)", H_fit)]
        title = (f"{cfg.name}: {what} fitted to the receptance at the panhead (rms "
                 f"{ff.fit.rms_magnitude_db:.2g} dB, {ff.fit.rms_phase_deg:.2g} deg)")
    label = "PAM (linearized)" if ff.source == "pam" else "measured"
    fig = plots.frf_fit(d.f_hz, d.H, curves, title, data_label=label,
                        data_markers=ff.source != "pam")
    fileio.save_figure(fig, out / "frf_fit.png")


# --------------------------------------------------------------------------------------------
# The control command's PRMs


def export_control(cfg, res, out: Path, log=lambda m: None) -> None:
    """Each design of the control result ``res`` (:class:`~.pipeline_control.ControlResult`)
    exported as every export is (:func:`panto_casadi.codegen.export`: c/prm.*, the .casadi
    files, libpanto_models.so): the config's PRM into ``out`` with the PAM the run built, as
    ``identify --export`` writes it, and the reference pantograph's into reference/ and
    reference_panhead/; each with the controller's period as PRM_H (a chain design: the
    chain's export, c/chain.*)."""
    pipeline.export(cfg, res.design.model, out, setup=res.pam, h=res.design.Ts, log=log)
    for sub, g in (("reference", res.reference_design), ("reference_panhead", res.panhead_design)):
        if g is not None:
            codegen.export(None, g.model, Path(out) / sub, h=g.Ts)


# --------------------------------------------------------------------------------------------
# The optimizer's


def write_optimize(out: Path, res, title: str, name: str, config_path: Path) -> None:
    """optimize.json, history.csv, convergence.png and, with a best design, optimum.yaml and
    contact_force.png of the optimization ``res`` (:class:`~.optimization.OptimizeRun`)."""
    # Imported here, not with the module: the optimizer's report brings SciPy's optimizers
    # and the catenary, which the identify command (this module's main user) does not need.
    from .reports import optimize as optimize_report

    fileio.write_json(out / "optimize.json", optimize_report.summary(res))
    fileio.write_rows(out / "history.csv", optimize_report.history_columns(res),
                      optimize_report.history_rows(res))
    fileio.save_figure(optimize_report.convergence_figure(res, title), out / "convergence.png")
    if res.best_config is not None:
        fileio.write_text(out / "optimum.yaml",
                          optimize_report.optimum_yaml(res, name, config_path))
        fileio.save_figure(optimize_report.contact_force_figure(res, title),
                           out / "contact_force.png")


# --------------------------------------------------------------------------------------------
# The interaction's


def write_interaction(out: Path, run, sweep: bool) -> None:
    """interaction.json and, for a sweep, sweep.csv and sweep.png, else contact_force.csv and
    the contact force, uplift and spectrum figures of the interaction ``run``
    (:class:`~.pipeline_interaction.InteractionRun`)."""
    # Imported here, not with the module: the catenary and its SciPy (scipy.sparse,
    # scipy.signal: 0.76 s of imports) would otherwise load with every identify command.
    from .catenary.assessment import limits
    from .reports import interaction as interaction_report

    fileio.write_json(out / "interaction.json", interaction_report.summary_json(run))
    if sweep:
        rows = interaction_report.sweep_rows(run)
        fileio.write_rows(out / "sweep.csv", interaction_report.SWEEP_COLUMNS, rows)
        lim = ({v: limits(v, run.case.assessment) for v in run.speeds}
               if run.case.assessment else None)
        fileio.save_figure(plots.interaction_sweep(rows, lim, run.title), out / "sweep.png")
        return
    fileio.write_rows(out / "contact_force.csv", interaction_report.CONTACT_COLUMNS,
                      interaction_report.contact_rows(run))
    for fname, plot in (("contact_force.png", plots.contact_force), ("uplift.png", plots.uplift),
                        ("spectrum.png", plots.force_spectrum)):
        fileio.save_figure(plot(run.runs, run.title), out / fname)
