"""The toolchain as a library: config → PAM and its operating point → step references →
identification → validation, each a typed function returning a frozen result.

Every command, benchmark and study calls these; none assembles the chain itself (a study's
variants run :func:`run_variant`, handed to the studies' runner by :func:`run_study`). Nothing here
prints or writes files: progress goes to an optional ``log(message)`` callable.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from . import codegen, plausibility
from . import config as config_mod
from .analysis import frf as frf_mod
from .analysis import heights
from .analysis.uncertainty import Uncertainty, uncertainty
from .codegen.c_export import DEFAULT_H, Exported
from .config import Config
from .errors import InputError, SolverError
from .estimation import frf_data, frf_fit, measurement
from .estimation.frf_data import MeasuredFRF
from .estimation.frf_fit import FrfFitResult
from .estimation.identify import IdentifyResult
from .estimation.identify import identify as identify_references
from .estimation.reference import Reference
from .models import kinematics, steady
from .models.chain import Chain
from .models.pam import build as build_pam_model
from .models.prm import F_ext_eq15, PRMParams
from .models.steady import PAMSetup
from .simulation import pam_step
from .simulation.pam_step import StepResponse
from .simulation.prm_step import simulate_prm
from .studies import engines as study_engines
from .studies import runner as study_runner
from .studies.design import Design
from .studies.journal import Journal

Log = Callable[[str], None]

# Problem sizes accepted. Past them a run would take minutes to hours and gigabytes, and is
# almost always a unit mistake (a time column in ms read as s) rather than a wish.
#: Largest number of reference samples (an 80 s record at 25 kHz).
MAX_SAMPLES = 2_000_000
#: Largest number of PAM time steps (horizon / sample * substeps; 50x the default).
MAX_PAM_STEPS = 1_000_000
#: Shooting intervals of the identification NLP: at least this many to resolve the frame
#: mode, at most MAX_INTERVALS (20x the default 20 s / 20 ms).
MIN_INTERVALS = 20
MAX_INTERVALS = 20_000


def _quiet(_msg: str) -> None:
    pass


@dataclass(frozen=True)
class References:
    """The waveforms to fit: from the PAM's step simulations or from a measured record."""

    damped: Reference
    """The damped step response (the fitted waveform)."""
    undamped: Reference | None
    """The undamped PAM's response (stage 1), None for a measured record."""
    source: str
    """"pam" or "measurement"."""
    pam: PAMSetup | None = None
    damped_step: StepResponse | None = None
    undamped_step: StepResponse | None = None


@dataclass(frozen=True)
class Validation:
    """What the identified PRM is worth beyond its fit."""

    uncertainty: Uncertainty
    frf: frf_mod.FrequencyResponse | None
    """Receptance of the linearized PAM and the PRM (PAM references only)."""


@dataclass(frozen=True)
class IdentifyRun:
    """The whole identify chain of one config."""

    config: Config
    references: References
    result: IdentifyResult
    validation: Validation | None
    """None when the identification failed."""


def build_pam(cfg: Config, log: Log = _quiet) -> PAMSetup:
    """Config → PAM model and operating point, with the mechanism's closure checked."""
    if cfg.pam is None:
        kind = "frequency-response" if cfg.frequency_response is not None else "measurement"
        raise InputError(f"{cfg.source or 'config'}: no 'pam' section (a {kind}-only config "
                         "has no articulated model to build)")
    kinematics.check_closure(cfg.pam)
    model = build_pam_model(cfg.pam)
    op = steady.solve(model)
    if not op.contact_force > 0:
        raise InputError(f"pam.contact: the steady state at alpha1 = {op.alpha1_deg:.3f} deg is "
                         f"below the contact angle {cfg.pam.contact.start_deg:g} deg: no static "
                         "contact force to step from")
    plausibility.check_operating_point(op, cfg.step.delta_Fy)  # geometry, force through the step
    # Logged only once the phase succeeded, so a bad input's error stays the only line.
    log(f"steady state alpha1 = {op.alpha1_deg:.3f} deg, Y5 = {op.y5:.4f} m")
    return PAMSetup(model=model, op=op)


def check_step_size(cfg: Config) -> None:
    """Refuse a PAM step test of more than MAX_PAM_STEPS time steps, naming the key."""
    s = cfg.step
    n = s.horizon / s.sample * s.substeps
    if n > MAX_PAM_STEPS:
        key = "step.substeps" if s.substeps > 1 else "step.sample"
        raise InputError(f"{key}: {n:,.0f} PAM time steps (step.horizon / step.sample * "
                         f"step.substeps) exceed the limit of {MAX_PAM_STEPS:,}; the default "
                         "1 ms sample resolves the pantograph's modes")


def check_study_config(cfg: Config, what: str) -> None:
    """Refuse a config whose variants a study or the optimizer (``what``) cannot build: no PAM,
    an over-long step test, or a fit other than the time domain's, which is what both
    identify every variant with."""
    if cfg.pam is None:
        raise InputError(f"pam: missing ({what})")
    check_step_size(cfg)
    if cfg.domain != "time":
        raise InputError(f"identify.domain: {cfg.domain!r}, but every variant is identified in "
                         "the time domain; set identify.domain: time")


def check_fit_size(cfg: Config, t_end: float, n_samples: int, dt: float) -> None:
    """Refuse an identification of a record of ``n_samples`` every ``dt`` [s] over ``t_end``
    [s] whose size is out of bounds, naming the likely cause."""
    n_int = t_end / cfg.identify.shooting_interval_s
    unit = (" is the time column in ms? set measurement.time_unit: ms"
            if cfg.measurement is not None and cfg.measurement.time_unit == "s" else "")
    if n_samples > MAX_SAMPLES:
        raise InputError(f"reference: {n_samples:,} samples exceed the limit of "
                         f"{MAX_SAMPLES:,};{unit or ' resample the record'}")
    if n_int > MAX_INTERVALS:
        raise InputError(f"identify.shooting_interval_s: {n_int:,.0f} shooting intervals over "
                         f"the {t_end:g} s record exceed the limit of {MAX_INTERVALS:,};"
                         f"{unit or ' use a longer interval (default 0.02 s)'}")
    if n_int < MIN_INTERVALS:
        raise InputError(f"identify.shooting_interval_s: {cfg.identify.shooting_interval_s:g} s "
                         f"leaves {n_int:.1f} shooting intervals over the {t_end:g} s record, "
                         f"fewer than {MIN_INTERVALS}; use at most "
                         f"{t_end / MIN_INTERVALS:.3g} s (or a longer record)")
    n_sim = t_end / min(cfg.identify.sim_dt, dt)
    if n_sim > MAX_SAMPLES:
        raise InputError(f"identify.sim_dt: {n_sim:,.0f} simulation steps exceed the limit of "
                         f"{MAX_SAMPLES:,}; use a longer step (default 0.001 s)")


def step_response(cfg: Config, pam: PAMSetup, undamped: bool = False,
                  jit: bool | None = None) -> StepResponse:
    """The config's contact-force step on the PAM (undamped: no viscous or dry friction)."""
    check_step_size(cfg)
    s = cfg.step
    return pam_step.simulate(pam.model, pam.op, s.delta_Fy, s.horizon, s.sample, s.substeps,
                             undamped=undamped, jit=jit)


def _as_reference(r: StepResponse) -> Reference:
    return Reference(t=r.t, y=r.y5, delta_Fy=r.delta_Fy, F_y0=r.F_y0)


def references(cfg: Config, log: Log = _quiet, pam: PAMSetup | None = None,
               jit: bool | None = None) -> References:
    """The measured record, or the PAM's damped and undamped step responses."""
    if cfg.measurement is not None:
        ref = measurement.load(cfg.measurement)
        check_fit_size(cfg, float(ref.t[-1]), ref.t.size, float(ref.t[1] - ref.t[0]))
        log(f"measured reference: {ref.t.size} samples over {ref.t[-1]:.2f} s")
        return References(damped=ref, undamped=None, source="measurement")
    s = cfg.step
    check_step_size(cfg)
    check_fit_size(cfg, s.horizon, int(round(s.horizon / s.sample)) + 1, s.sample)
    pam = pam or build_pam(cfg, log)
    log(f"simulating the PAM step of {cfg.step.delta_Fy:g} N, damped and undamped (stage 1 "
        "reference) side by side")
    s = cfg.step
    damped, undamped = pam_step.simulate_both(pam.model, pam.op, s.delta_Fy, s.horizon,
                                              s.sample, s.substeps, jit=jit)
    log(f"PAM steps simulated in {damped.wall_s:.2f} s")
    return References(damped=_as_reference(damped), undamped=_as_reference(undamped),
                      source="pam", pam=pam, damped_step=damped, undamped_step=undamped)


def fixed_prm(cfg: Config) -> dict[str, float]:
    """m_b, K_d, D_d held during identification: the config's, else the PAM's M6, K7, D7."""
    if cfg.prm.fixed is not None:
        return dataclasses.asdict(cfg.prm.fixed)
    p = cfg.pam
    return {"m_b": p.bodies.panhead.mass, "K_d": p.panhead_springs.K7,
            "D_d": p.panhead_springs.D7}


def guess(cfg: Config) -> PRMParams | None:
    """The config's starting values, completed with the fixed panhead branch."""
    g = cfg.prm.guess
    if g is None:
        return None
    return PRMParams(m_a=g.m_a, K_c=g.K_c, D_c=g.D_c, F_c=g.F_c, **fixed_prm(cfg))


def identify(cfg: Config, refs: References,
             progress: Callable[[dict], None] | None = None) -> IdentifyResult:
    """The two-stage identification of the PRM to the references, with cfg's settings."""
    return identify_references(refs.damped, fixed_prm(cfg), undamped=refs.undamped,
                               options=cfg.identify, guess=guess(cfg), progress=progress)


def validate(cfg: Config, refs: References, res: IdentifyResult, log: Log = _quiet,
             on_frf: Callable[[Config, frf_mod.FrequencyResponse], None] | None = None,
             ) -> Validation:
    """Confidence intervals and, for a PAM reference, the frequency-response comparison
    (computed first, and handed to ``on_frf`` at once: its figure can be drawn while the
    intervals are computed)."""
    fr = None
    if refs.pam is not None:
        fr = frf_mod.frequency_response(refs.pam.model, refs.pam.op, res.prm)
        if on_frf is not None:
            on_frf(cfg, fr)
    log("confidence intervals (Gauss-Newton, finite-difference Jacobian)")
    if res.jacobian is not None:  # the polish's last Jacobian, at res.prm
        unc = uncertainty(res.prm, refs.damped, dt=cfg.identify.sim_dt,
                          rel_step=res.jacobian_rel_step, jacobian=(res.y_fit, res.jacobian))
    else:
        unc = uncertainty(res.prm, refs.damped, dt=cfg.identify.sim_dt)
    return Validation(uncertainty=unc, frf=fr)


def run_identify(cfg: Config, log: Log = _quiet,
                 progress: Callable[[dict], None] | None = None,
                 on_references: Callable[[References], None] | None = None,
                 on_identified: Callable[[Config, References, IdentifyResult], None]
                 | None = None,
                 on_frf: Callable[[Config, frf_mod.FrequencyResponse], None] | None = None,
                 ) -> IdentifyRun | BothDomains | FrequencyFit:
    """The main job, in the config's ``identify.domain``:

    * time: references, identification and (when it succeeded) validation, an
      :class:`IdentifyRun` (``validation`` None when the identification failed);
    * both: :func:`run_both`, a :class:`BothDomains` (the failed :class:`IdentifyRun` when the
      time-domain identification failed);
    * frequency (a PAM, or a frequency_response config): :func:`identify_frequency`, a
      :class:`FrequencyFit`.

    ``on_references(refs)``, ``on_identified(cfg, refs, result)`` and ``on_frf(cfg, frf)``
    (time domain, and the time part of both) are called as soon as the references, the
    identified PRM and its frequency-response comparison exist, so that a caller can start on
    their files (figures in a worker) while the run goes on.
    """
    if cfg.domain == "both":
        return run_both(cfg, log, progress, on_references, on_identified, on_frf)
    if cfg.domain == "frequency":
        return identify_frequency(cfg, log)
    refs = references(cfg, log)
    if on_references is not None:
        on_references(refs)
    res = identify(cfg, refs, progress)
    if on_identified is not None:
        on_identified(cfg, refs, res)
    val = validate(cfg, refs, res, log, on_frf) if res.status == "ok" else None
    return IdentifyRun(config=cfg, references=refs, result=res, validation=val)


def identified(run: IdentifyRun | BothDomains | FrequencyFit,
               ) -> tuple[PRMParams | Chain, PAMSetup | None]:
    """What a successful :func:`run_identify` run exports: the PRM (a chain of three masses
    has none: the chain) and the PAM it was built from (None for measured data)."""
    if isinstance(run, BothDomains):
        run = run.time
    if isinstance(run, IdentifyRun):
        return run.result.prm, run.references.pam
    return (run.prm if run.prm is not None else run.fit.chain), run.pam


def export(cfg: Config, model: PRMParams | Chain, out: Path, setup: PAMSetup | None = None,
           fmu: bool = False, h: float = DEFAULT_H, log: Log = _quiet) -> Exported:
    """The config's export of ``model`` (:func:`panto_casadi.codegen.export`) into ``out``.

    The PAM of a config with a 'pam' section is ``setup`` when the caller has built it (the
    run's references), else built here: once either way. The PRM's FMU starts under the PAM's
    static contact force, or the measurement's.
    """
    if setup is None and cfg.pam is not None and not isinstance(model, Chain):
        setup = build_pam(cfg, log)
    static = (cfg.measurement.static_contact_force_N
              if setup is None and cfg.measurement is not None else None)
    log("exporting C code and .casadi files" + (" and the FMUs" if fmu else ""))
    return codegen.export(setup, model, out, fmu=fmu, h=h, name=cfg.name or "",
                          static_force=static,
                          stop_time=cfg.step.horizon if cfg.pam is not None else 20.0, log=log)


# --------------------------------------------------------------------------------------------
# A design study (the study's unit of work, handed to the studies' runner)


def run_variant(data: dict, jit: bool | None = None) -> dict:
    """One variant's config mapping → steady state, damped and undamped steps, identification:
    a row with the study's ``FIELDS`` (:mod:`panto_casadi.studies.runner`). Never raises for
    a problem of the variant (a bad value, no steady state, a solver failure): it comes back
    as status "failed" with the reason."""
    t0 = time.perf_counter()
    row = study_runner.failed_row("")
    # A variant's simulators (1-2 MB each) live as long as its model (pam_step keeps them in
    # a WeakKeyDictionary), so a long-lived worker running thousands of variants stays flat.
    try:
        cfg = config_mod.from_dict(data)
        res = identify(cfg, references(cfg, jit=jit))
        if res.status != "ok":
            raise SolverError(f"identification: {res.message}")
        row.update({k: float(getattr(res.prm, k)) for k in study_runner.PARAMS})
        row.update(nrmse=float(res.fit["nrmse"]), status="ok")
    except (InputError, SolverError) as e:
        row["message"] = str(e).splitlines()[0] if str(e) else type(e).__name__
    except Exception as e:  # a bug or a CasADi error in one variant must not stop the others
        row["message"] = f"{type(e).__name__}: {e}".splitlines()[0]
    row["wall_s"] = time.perf_counter() - t0
    return row


def run_study(data: dict, design: Design, engine, journal: Journal | None = None,
              on_done: Callable[[int, dict], None] | None = None, jit: bool | None = None,
              cfg: Config | None = None, on_start: Callable[[int, int], None] | None = None,
              check: Callable[[], None] | None = None) -> study_runner.StudyRun:
    """Every variant of ``design`` around the config mapping ``data`` through
    :func:`run_variant` on ``engine`` (:func:`panto_casadi.studies.runner.run_study`: the
    journal, resumption, ``on_start``, ``on_done`` and ``check`` as there)."""
    return study_runner.run_study(run_variant, data, design, engine, journal, on_done=on_done,
                                  jit=jit, cfg=cfg, on_start=on_start, check=check)


# --------------------------------------------------------------------------------------------
# The chain at another working height (the sweep's unit of work)

#: Fields of a height's result row, in the order of sweep.csv.
HEIGHT_FIELDS = ("height_m", "alpha1_deg", "m_a", "K_c", "D_c", "F_c", "nrmse", "status",
                 "y5_m", "F_y0_N", "contact_start_deg", "T_ext_shift_deg", "wall_s", "message")


def run_height(cfg: Config, height: float, jit: bool | None = None) -> dict:
    """Steady state, steps and identification with the pantograph moved to ``height`` [m]
    (:mod:`panto_casadi.analysis.heights`): a row with the ``HEIGHT_FIELDS``.

    Never raises for a problem of this height: bad input and solver failures come back as
    status "failed" with the message, so that the other heights go on.
    """
    t0 = time.perf_counter()
    row = {c: math.nan for c in HEIGHT_FIELDS}
    row.update(height_m=float(height), status="failed", message="")
    try:
        hcfg, info = heights.height_config(cfg, height)
        row.update(contact_start_deg=info["contact_start_deg"],
                   T_ext_shift_deg=info["T_ext_shift_deg"])
        model = build_pam_model(hcfg.pam)
        pam = PAMSetup(model=model, op=steady.solve(model))
        if abs(pam.op.alpha1_deg - info["alpha1_target_deg"]) > 1e-6:
            raise SolverError(f"steady state at {pam.op.alpha1_deg:.4f} deg, not at the height's "
                              f"{info['alpha1_target_deg']:.4f} deg (another balance in range)")
        row.update(alpha1_deg=pam.op.alpha1_deg, y5_m=pam.op.y5, F_y0_N=pam.op.contact_force)
        res = identify(hcfg, references(hcfg, pam=pam, jit=jit))
        if res.status != "ok":
            raise SolverError(f"identification: {res.message}")
        row.update({k: getattr(res.prm, k) for k in ("m_a", "K_c", "D_c", "F_c")})
        row.update(nrmse=res.fit["nrmse"], status="ok")
    except (InputError, SolverError) as e:
        row["message"] = str(e)
    except Exception as e:  # a bug or a CasADi error at one height must not stop the others
        row["message"] = f"{type(e).__name__}: {e}".splitlines()[0]
    row["wall_s"] = time.perf_counter() - t0
    return row


def run_sweep(cfg: Config, heights, workers: int | None = None, jit: bool | None = None,
              on_done: Callable[[dict], None] | None = None) -> list[dict]:
    """:func:`run_height` at each of ``heights`` [m]: rows in their given order, computed on
    the studies' local pool of ``workers`` processes (None: all cores; 1: in this process);
    ``on_done(row)`` as each completes. A height whose worker died on every attempt is a
    failed row ("worker failed: ...")."""
    heights = [float(h) for h in heights]

    def crashed(i: int, e: Exception) -> dict:  # the worker process died (e.g. out of memory)
        return {**{c: math.nan for c in HEIGHT_FIELDS}, "height_m": heights[i],
                "status": "failed", "message": f"worker failed: {e}"}

    rows, _ = study_runner.execute(run_height, [(cfg, h, jit) for h in heights],
                                   study_engines.LocalEngine(workers), crashed,
                                   on_done=(lambda _i, row: on_done(row)) if on_done else None)
    return rows


# --------------------------------------------------------------------------------------------
# Frequency domain: a chain fitted to a panhead receptance, measured or the linearized PAM's


@dataclass(frozen=True)
class FrequencyFit:
    """A lumped chain identified from a panhead receptance."""

    source: str
    """"frequency_response" (a measured record) or "pam" (the linearized PAM's)."""
    data: MeasuredFRF
    """The fitted points (within the band)."""
    fit: FrfFitResult
    """The identified chain, its intervals and fit statistics."""
    band_hz: tuple[float, float]
    """Band of the fit [Hz]: identify.band_hz, else the data's span."""
    friction_source: str
    """Where the chain's F_c comes from (a linear response has none): "fixed", "default 0"
    or "PAM joint friction projected"."""
    prm: PRMParams | None = None
    """The two-mass chain as PRM parameters (None for three masses)."""
    F_ext_N: float | None = None
    """Eq. (15) raising force of ``prm`` under the PAM's static contact force [N] (PAM only)."""
    pam: PAMSetup | None = None
    config: Config | None = None
    """The config that was fitted."""


def pam_friction(pam: PAMSetup) -> float:
    """The PAM's dry joint friction at the operating point as a force at M5 [N]:
    mu_alpha(alpha1) / s with s = dy5/dalpha1, the projection the linearization makes of
    D_alpha (D_alpha / s^2) applied to the friction it drops."""
    mu = ca.Function("pam_mu", [pam.model.q], [pam.model.mu[0]])
    return float(mu(ca.vertcat(pam.op.alpha1, pam.op.y))) / pam.op.s


def frequency_data(cfg: Config, log: Log = _quiet, pam: PAMSetup | None = None,
                   ) -> tuple[MeasuredFRF, tuple[float, float]]:
    """The receptance to fit and its band: the measured record (within identify.band_hz when
    given, checked to hold enough points for the chain), or the linearized PAM's sampled over
    identify.band_hz (default 0.1-20 Hz)."""
    if cfg.frequency_response is not None:
        data = frf_data.load(cfg.frequency_response)
        if cfg.identify.band_hz is not None:
            data = data.within(cfg.identify.band_hz)
        frf_fit.check_points(data, frf_fit.frf_fit_options(cfg.frequency_response.chain))
        log(f"measured frequency response: {data.f_hz.size} frequencies, "
            f"{data.f_hz[0]:.4g}-{data.f_hz[-1]:.4g} Hz")
        return data, (float(data.f_hz[0]), float(data.f_hz[-1]))
    band = cfg.identify.band_hz or frf_mod.BAND_HZ
    pam = pam or build_pam(cfg, log)
    lin = frf_mod.pam_linear(pam.model, pam.op)
    f = frf_mod.receptance_grid(lin, band)
    data = MeasuredFRF.from_arrays(f, lin.receptance(f), source=f"{cfg.name} PAM (linearized)")
    log(f"linearized PAM receptance: {f.size} frequencies, {band[0]:g}-{band[1]:g} Hz")
    return data, (float(band[0]), float(band[1]))


def identify_frequency(cfg: Config, log: Log = _quiet,
                       pam: PAMSetup | None = None) -> FrequencyFit:
    """The chain fitted to the config's receptance by IPOPT (:func:`frf_fit.fit_frf`).

    A measured record: the chain of ``frequency_response.chain`` (order, fixed; F_c as fixed,
    default 0). The PAM: the two-mass PRM with m_b, K_d, D_d held as in the time fit
    (:func:`fixed_prm`), so both domains estimate the same three frame values; its F_c is the
    PAM's joint friction projected onto M5 (:func:`pam_friction`).
    """
    if cfg.frequency_response is not None:
        options = frf_fit.frf_fit_options(cfg.frequency_response.chain)
        data, band = frequency_data(cfg, log)
        F_c_src = "fixed" if "F_c" in options.fixed else "default 0"
    else:
        pam = pam or build_pam(cfg, log)
        F_c = pam_friction(pam)
        options = frf_fit.FrfFitOptions(order=2, fixed={**fixed_prm(cfg), "F_c": F_c},
                                        path="prm.fixed")
        data, band = frequency_data(cfg, log, pam)
        F_c_src = "PAM joint friction projected"
    res = frf_fit.fit_frf(data, options)
    log(f"frequency fit ({res.chain.n} masses, {len(res.free)} free): {res.iterations} "
        f"iterations, rms {res.rms_magnitude_db:.3g} dB / {res.rms_phase_deg:.3g} deg, "
        f"{res.status}, t = {res.wall_s:.2f} s")
    prm = res.chain.to_prm() if res.chain.n == 2 else None
    F_ext = (F_ext_eq15(prm.m_a, prm.m_b, pam.op.contact_force)
             if prm is not None and pam is not None else None)
    return FrequencyFit(source="pam" if pam is not None else "frequency_response", data=data,
                        fit=res, band_hz=band, friction_source=F_c_src, prm=prm,
                        F_ext_N=F_ext, pam=pam, config=cfg)


@dataclass(frozen=True)
class DomainErrors:
    """One PRM's errors against the PAM in both domains."""

    nrmse: float
    """Step response: rms of y1 - (y5 - Y5) over the reference's peak-to-peak [-]."""
    rms_m: float
    """Step response: rms error [m]."""
    frequency: dict
    """Receptance over the band: :func:`panto_casadi.analysis.frf.band_errors`."""

    def to_json(self) -> dict:
        return {"step_nrmse": self.nrmse, "step_rms_m": self.rms_m, **self.frequency}


def domain_errors(cfg: Config, refs: References, prm: PRMParams,
                  band=frf_mod.BAND_HZ) -> DomainErrors:
    """``prm``'s step response (``simulate_prm``, step identify.sim_dt) against the PAM's
    damped one, and its receptance against the linearized PAM's over ``band`` [Hz]."""
    ref = refs.damped
    t = np.asarray(ref.t, dtype=float)
    dt = min(cfg.identify.sim_dt, float(t[1] - t[0]))
    r = simulate_prm(prm, ref.F_y0, ref.delta_Fy, t, dt=dt) - np.asarray(ref.y)
    rms = float(np.sqrt(np.mean(r**2)))
    lin = frf_mod.pam_linear(refs.pam.model, refs.pam.op)
    return DomainErrors(nrmse=rms / float(np.ptp(ref.y)), rms_m=rms,
                        frequency=frf_mod.band_errors(lin, frf_mod.prm_linear_model(prm), band))


@dataclass(frozen=True)
class BothDomains:
    """The PAM's PRM identified in time and in frequency, each judged in both domains."""

    time: IdentifyRun
    frequency: FrequencyFit
    time_errors: DomainErrors
    frequency_errors: DomainErrors


def run_both(cfg: Config, log: Log = _quiet,
             progress: Callable[[dict], None] | None = None,
             on_references: Callable[[References], None] | None = None,
             on_identified: Callable[[Config, References, IdentifyResult], None] | None = None,
             on_frf: Callable[[Config, frf_mod.FrequencyResponse], None] | None = None,
             ) -> BothDomains | IdentifyRun:
    """Both identifications of a PAM config and their cross-errors; the failed IdentifyRun
    when the time-domain identification failed (hooks as in :func:`run_identify`)."""
    refs = references(cfg, log)
    if on_references is not None:
        on_references(refs)
    res = identify(cfg, refs, progress)
    if on_identified is not None:
        on_identified(cfg, refs, res)
    if res.status != "ok":
        return IdentifyRun(config=cfg, references=refs, result=res, validation=None)
    run = IdentifyRun(config=cfg, references=refs, result=res,
                      validation=validate(cfg, refs, res, log, on_frf))
    ff = identify_frequency(cfg, log, pam=refs.pam)
    log("errors of both PRMs in both domains")
    return BothDomains(time=run, frequency=ff,
                       time_errors=domain_errors(cfg, refs, res.prm, ff.band_hz),
                       frequency_errors=domain_errors(cfg, refs, ff.prm, ff.band_hz))
