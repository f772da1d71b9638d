"""The control chain as one library call: :func:`run_control` designs the contact-force
controller on an identified PRM, generates and compiles its C, checks its stability with the
PRM off by +-20 %, and (with a catenary case) closes it around the articulated pantograph and
the case's reference pantograph on the finite-element line, passive against active.

It returns a frozen :class:`ControlResult`; printing, file formats and publishing are the
command's (``python -m panto_casadi.control``, :mod:`panto_casadi.reports.control`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from . import pipeline
from .catenary import config as catenary_config
from .catenary.model import build_model
from .catenary.pantographs import (
    ActuatedPRMPantograph,
    ChainPantograph,
    PAMPantograph,
    PRMPantograph,
)
from .catenary.solver import elasticity
from .config import Config
from .controller import c_code, stability
from .controller import model as mdl
from .controller.closed_loop import ControlledPantograph, Pair, run_pair
from .controller.design import ControllerDesign, design
from .controller.law import ctrl_line
from .controller.options import (
    ActuatorOptions,
    DesignOptions,
    SensorOptions,
    panhead_actuator,
    panhead_design,
)
from .controller.plants import ActuatedChainPantograph
from .errors import InputError
from .models.chain import Chain
from .models.prm import PRMParams
from .models.steady import PAMSetup

Log = Callable[[str], None]

def _quiet(_msg: str) -> None:
    pass


@dataclass(frozen=True)
class ControlRun:
    """One plant at one speed, passive and active."""

    plant: str
    """"pam" (the config's articulated model), "chain" (the identified chain of a config
    without a PAM, e.g. a three-mass fit) or "reference" (the case's lumped chain)."""
    actuator: str
    """"frame" or "panhead"."""
    label: str
    """Name for tables and figures, e.g. "dsa150 (PAM) at 160 km/h"."""
    pair: Pair
    entry: dict
    """control.json's record of the run: statistics both ways, the actuator's use."""


@dataclass(frozen=True)
class ControlResult:
    design: ControllerDesign
    stability: dict
    timing: dict
    """ns per ctrl_step of the generated C in a C driver (:func:`.c_code.time_step`)."""
    files: tuple[Path, ...]
    """The C sources and libraries written into the build folder."""
    catenary: dict | None = None
    """The case, its SHA-256, spans, discretization and contact stiffness (with a catenary)."""
    reference_design: ControllerDesign | None = None
    reference_stability: dict | None = None
    panhead_design: ControllerDesign | None = None
    """The reference pantograph's controller for the active panhead."""
    panhead_stability: dict | None = None
    runs: tuple[ControlRun, ...] = ()
    sensitivity: tuple[dict, ...] = ()
    """The check per speed of the PAM runs (:func:`sensitivity_check`)."""
    pam: PAMSetup | None = None
    """The config's PAM and operating point, built once (None for a measured config): what
    the command's export of the PRM takes."""

    def to_json(self) -> dict:
        """control.json."""
        out = {"design": design_json(self.design, self.stability),
               "ctrl_step_ns": self.timing["median_ns"],
               "ctrl_set_line_ns": self.timing["set_line_ns"], "ctrl_step_timing": self.timing,
               "runs": [r.entry for r in self.runs]}
        if self.catenary is not None:
            out["catenary"] = self.catenary
        if self.reference_design is not None:
            out["reference_design"] = design_json(self.reference_design,
                                                  self.reference_stability)
        if self.panhead_design is not None:
            out["panhead_design"] = design_json(self.panhead_design, self.panhead_stability)
        if self.sensitivity:
            out["sensitivity"] = list(self.sensitivity)
        return out


def design_json(g: ControllerDesign, stab: dict) -> dict:
    model = {"prm": g.prm.__dict__} if g.chain is None else {"chain": mdl.as_json(g.chain)}
    return {**model, "F_ref_N": g.F_ref, "F_ext0_N": g.F_ext0,
            "period_s": g.Ts, "delay_samples": g.delay_steps,
            "contact_stiffness_N_per_m": g.k0, "wire_damping_Ns_per_m": g.c_w,
            "law": g.options.law,
            "speed_gate_span_hz": g.options.on_span_hz, "kalman_gain": list(map(float, g.L)),
            "lqr_gain": list(map(float, g.K)),
            "actuator": dataclasses.asdict(g.actuator), "sensor": dataclasses.asdict(g.sensor),
            "weights": dataclasses.asdict(g.options), "stability": stab}


def reference_prm(case) -> PRMParams | Chain:
    """The case's lumped reference pantograph (panhead first) as a PRM with F_c = 0 (two
    masses) or as a chain of three masses."""
    ch = case.pantograph
    if len(ch.masses) == 3:
        return Chain(m=ch.masses, k=ch.stiffnesses, c=ch.dampers, F_c=0.0)
    if len(ch.masses) != 2:
        raise InputError(f"{case.source}: pantograph: the reference run needs a chain of two or "
                         f"three masses, got {len(ch.masses)} (use --reference-speed 0)")
    return PRMParams(m_a=ch.masses[1], K_c=1.0 / ch.stiffnesses[1], D_c=ch.dampers[1], F_c=0.0,
                     m_b=ch.masses[0], K_d=1.0 / ch.stiffnesses[0], D_d=ch.dampers[0])


def _plants(model, F0: float, location: str):
    """(passive, actuated) pantograph factories of a lumped ``model`` (PRM or chain)."""
    if isinstance(model, Chain):
        return (lambda: ChainPantograph(model, F0),
                lambda: ActuatedChainPantograph(model, F0, location=location))
    return (lambda: PRMPantograph(model, F0),
            lambda: ActuatedPRMPantograph(model, F0, location=location))


def _corners(g: ControllerDesign):
    """(factors, plant) over the 2^n corners of the design model's masses, springs and
    dampers off by +-20 %, friction-free."""
    p0 = mdl.without_friction(g.model)
    names = mdl.robust_names(p0)
    for signs in itertools.product((0.8, 1.2), repeat=len(names)):
        factors = dict(zip(names, signs))
        yield factors, mdl.scaled(p0, factors)


def wire_impedance(case) -> float:
    """The contact wire's point impedance 2 sqrt(T rho) [N s/m]: the force per velocity a
    tensioned string opposes to a point load, standing or moving slower than its wave speed
    (329 N s/m on the EN 50318 line)."""
    cw = case.catenary.contact_wire
    return 2.0 * math.sqrt(cw.tension * cw.linear_density)


def contact_stiffness(case, model) -> tuple[float, float, float]:
    """(mean, min, max) static contact stiffness [N/m] over the first analysis span: the
    reciprocal of the mean elasticity, and the extremes of the reciprocal."""
    L = case.catenary.span_length
    x0 = (case.analysis.first_span - 1) * L
    e = elasticity(model, np.linspace(x0, x0 + L, 61), 100.0)
    return float(1.0 / e.mean()), float((1.0 / e).min()), float((1.0 / e).max())


def slot_lines(g: ControllerDesign) -> list[tuple[float, float, float]]:
    """The lines (v [m/s], L [m], d [m]) at which at least one of the LQR law's span-harmonic
    slots is on, on a grid of v / L from the speed gate to the highest span-passing frequency
    at which a slot can be on (a notch's band edge, a canceller's ``harmonic_f_max_hz``):
    every 0.02 Hz to 3 Hz (400 km/h on 37 m spans), every 0.1 Hz above. Empty for the LQR
    alone and for the harmonic law, whose check is per speed (:func:`sensitivity_check`)."""
    if g.options.law != "lqr" or not g.n_harmonics:
        return []
    f_top = g.notch_f_max_hz if g.notches else g.options.harmonic_f_max_hz
    # the gate itself and the band's top end (the last grid point below the edge where the
    # slot can still be on) besides the regular grid
    grid = np.unique(np.concatenate([np.arange(0.02, 3.0, 0.02),
                                     np.arange(3.0, f_top + 1e-9, 0.1),
                                     [g.options.on_span_hz, f_top - 0.01, f_top]]))
    line_fn = ctrl_line(g)
    out = []
    for f1 in grid[(grid >= g.options.on_span_hz) & (grid <= f_top + 1e-9)]:
        line = (float(f1), 1.0, 0.0)
        if np.any(np.asarray(line_fn(ca.DM(line))).ravel()[1:] != 0.0):
            out.append(line)
    return out


def stability_summary(g: ControllerDesign, k_range, lines=None) -> dict:
    """Spectral radius of the closed loop on the friction-free model with the line as a
    spring: nominal (design model), and the largest over all 2^6 corners of the PRM's m_a,
    K_c, D_c, m_b, K_d, D_d (a three-mass chain's 2^9 of its masses, springs and dampers) off
    by +-20 % with the stiffness at both ends of ``k_range``; for the LQR law with
    span-harmonic slots, also at every v / L of :func:`slot_lines` (the slots on as the
    schedule sets them there; ``lines``: those lines if already computed), the worst of all of
    it reported."""
    lines = slot_lines(g) if lines is None else lines
    p0 = mdl.without_friction(g.model)
    worst, where, nominal = 0.0, None, 0.0
    ctl_off = stability.controller_matrices(g)  # no line: every slot off
    for line in [None, *lines]:
        ctl = ctl_off if line is None else stability.controller_matrices(g, line)
        nominal = max(nominal, stability.spectral_radius(g, plant=p0, controller=ctl))
        for factors, p in _corners(g):
            for k in k_range:
                r = stability.spectral_radius(g, plant=p, k=k, controller=ctl)
                if r > worst:
                    worst, where = r, {"factors": factors, "k_N_per_m": k}
                    if line is not None:
                        where["span_hz"] = line[0]
    return {"nominal_spectral_radius": nominal,
            "worst_spectral_radius_pm20": worst, "worst_case": where,
            "corners": 2 ** len(mdl.robust_names(p0)),
            "stiffness_range_N_per_m": list(k_range), "slot_lines_checked": len(lines),
            **stability.margins(g, plant=p0, controller=ctl_off)}


def sensitivity_check(g: ControllerDesign, speeds_kmh, span_m: float, dropper_m: float,
                      k_range, f_max_hz: float = 20.0) -> list[dict]:
    """Per speed: the largest |S| (contact force over the passive one, for the contact-force
    disturbance, :func:`.stability.sensitivity`) at the frequencies a span-periodic line
    excites, the harmonics n v / L up to ``f_max_hz``; on the design model and the worst over
    all corners of the model +-20 % (:func:`stability_summary`) with the contact stiffness at
    both ends of ``k_range`` (the friction-free linear loop; with the speed gate closed
    |S| = 1)."""
    p0 = mdl.without_friction(g.model)
    n_corners = 2 ** len(mdl.robust_names(p0)) * len(k_range)
    out = []
    for v_kmh in speeds_kmh:
        line = (v_kmh / 3.6, span_m, dropper_m)
        f1 = line[0] / span_m
        f = f1 * np.arange(1, int(f_max_hz / f1) + 1)
        row = {"speed_kmh": float(v_kmh), "span_hz": f1,
               "gate_on": bool(f1 >= g.options.on_span_hz)}
        if not row["gate_on"]:  # u = 0: the passive pantograph, |S| = 1 by definition
            out.append({**row, "max_S_nominal": 1.0, "max_S_nominal_at_Hz": None,
                        "max_S_pm20": 1.0, "max_S_pm20_at_Hz": None, "unstable_corners_pm20": 0,
                        "corners": n_corners})
            continue
        ctl = stability.controller_matrices(g, line)
        nominal = stability.sensitivity(g, f, plant=p0, controller=ctl)
        worst, at, unstable = 0.0, None, 0
        for _, p in _corners(g):
            for k in k_range:
                S = stability.sensitivity(g, f, plant=p, k=k, controller=ctl)
                if not np.all(np.isfinite(S)):
                    unstable += 1
                elif S.max() > worst:
                    worst, at = float(S.max()), float(f[S.argmax()])
        out.append({**row, "max_S_nominal": float(nominal.max()),
                    "max_S_nominal_at_Hz": float(f[nominal.argmax()]),
                    "max_S_pm20": worst, "max_S_pm20_at_Hz": at,
                    "unstable_corners_pm20": unstable, "corners": n_corners})
    return out


def _entry(plant: str, pr: Pair, actuator: ActuatorOptions) -> dict:
    use = pr.usage(actuator.force_limit_N, actuator.rate_limit_N_per_s)
    return {"plant": plant, "actuator": actuator.location, "speed_kmh": pr.speed_kmh,
            "passive": pr.passive_stats,
            "active": pr.active_stats, **use,
            "std_change_percent": 100.0 * (pr.active_stats["std_N"] / pr.passive_stats["std_N"]
                                           - 1.0),
            "wall_s": pr.passive.diagnostics["wall_s"] + pr.active.diagnostics["wall_s"]}


def _build(g: ControllerDesign, cdir: Path, library: Path) -> list[Path]:
    files = c_code.write(g, cdir)
    return [*files, c_code.compile_library(cdir, library)]


def run_control(cfg: Config, prm: PRMParams | Chain, build_dir: Path,
                actuator: ActuatorOptions | None = None, sensor: SensorOptions | None = None,
                case=None, speeds=(), reference_speed: float | None = None, seed: int = 0,
                catenary_path: Path | None = None, options: DesignOptions | None = None,
                panhead: ActuatorOptions | None = None, log: Log = _quiet,
                tick: Callable[[], None] = lambda: None,
                static_force: float | None = None) -> ControlResult:
    """Design, generate (into ``build_dir``: c/, libcontroller.so, reference/...), check and,
    with a catenary ``case``, run the closed loops.

    ``prm``: the identified PRM, or the chain of a result without one (a three-mass fit);
    ``speeds`` [km/h]: the PAM runs (without a PAM in the config: the identified model itself,
    with its friction, as the plant); ``reference_speed`` [km/h]: the reference pantograph's
    run (None: the case's highest validation speed; 0: none); ``seed``: the sensor noise;
    ``tick`` is called between runs (the command's interrupt check); ``panhead``: the active
    panhead of the reference pantograph's second run (default
    :func:`~.controller.options.panhead_actuator`); ``static_force`` [N]: the contact force
    the controller holds (default: the PAM's static one, the measured record's, or for a
    frequency-response result the catenary case's pantograph's). Bad input raises InputError
    before any work."""
    actuator, sensor = actuator or ActuatorOptions(), sensor or SensorOptions()
    options = options or DesignOptions()
    panhead = panhead or panhead_actuator(actuator.delay_s)
    for o in (actuator, sensor, options, panhead):
        o.validate()
    ref_speed, ref = 0.0, None
    if case is not None:
        if cfg.pam is None and not isinstance(prm, Chain):
            raise InputError(f"{cfg.source}: no 'pam' section: the closed loop runs on the "
                             "articulated model (omit --catenary for the controller alone)")
        for v in speeds:
            catenary_config.check_speed(case.catenary, v, "--speed")
        if reference_speed is not None and not reference_speed >= 0:
            raise InputError(f"--reference-speed: must be > 0 km/h, or 0 for no reference "
                             f"run, got {reference_speed:g}")
        ref_speed = (max((c.speed_kmh for c in case.validation), default=0.0)
                     if reference_speed is None else reference_speed)
        if ref_speed:
            catenary_config.check_speed(case.catenary, ref_speed, "--reference-speed")
            ref = reference_prm(case)
        if case.numerics.time_step > actuator.delay_s:
            raise InputError(f"--delay: {actuator.delay_s:g} s is shorter than the catenary's "
                             f"time step {case.numerics.time_step:g} s")
    if static_force is not None:
        if cfg.pam is not None or cfg.measurement is not None:
            raise InputError(f"--static-force: {cfg.source} gives the static contact force "
                             "(its PAM's, or its measured record's); the option is for a "
                             "frequency-response result, which has none")
        if not (math.isfinite(static_force) and static_force > 0):
            raise InputError(f"--static-force: must be a finite number > 0, got "
                             f"{static_force!r}")
    setup = None
    if cfg.pam is not None:
        setup = pipeline.build_pam(cfg, log)
        F0 = setup.op.contact_force
    elif cfg.measurement is not None:
        F0 = cfg.measurement.static_contact_force_N
    elif static_force is not None or case is not None:
        F0 = case.pantograph.static_force if static_force is None else float(static_force)
    else:
        raise InputError(f"{cfg.source}: neither a 'pam' nor a 'measurement' section: no "
                         "static contact force to design the controller for (give "
                         "--static-force or a --catenary case)")
    model = k_mean = k_range = catenary = c_wire = None
    if case is not None:
        model = build_model(case.catenary, case.numerics.element_length)
        k_mean, k_lo, k_hi = contact_stiffness(case, model)
        k_range = (k_lo, k_hi)
        c_wire = wire_impedance(case)
        log(f"catenary {case.name}: static contact stiffness {k_lo:.0f} .. {k_hi:.0f} N/m, "
            f"mean {k_mean:.0f} N/m, contact-wire impedance {c_wire:.0f} N s/m (design)")
        catenary = {"case": str(catenary_path or case.source),
                    "sha256": hashlib.sha256(
                        Path(catenary_path or case.source).read_bytes()).hexdigest(),
                    "n_spans": case.catenary.n_spans,
                    "element_length_m": case.numerics.element_length,
                    "time_step_s": case.numerics.time_step,
                    "contact_stiffness_N_per_m": {"mean": k_mean, "min": k_lo, "max": k_hi},
                    "wire_impedance_Ns_per_m": c_wire}
    g = design(prm, F0, actuator, sensor, options, contact_stiffness=k_mean,
               wire_damping=c_wire)
    if k_range is None:
        k_range = (g.k0 / 1.5, g.k0 * 1.8)
    lines = slot_lines(g)
    if lines:
        log(f"stability check with the span-harmonic slots on at {len(lines)} values of v/L "
            f"({2 ** len(mdl.robust_names(g.model))} corners of the model +-20 %, "
            "2 stiffnesses)")
    stab = stability_summary(g, k_range, lines)
    log(f"controller: delay {g.delay_steps} samples, closed loop spectral radius "
        f"{stab['nominal_spectral_radius']:.6f}, worst with the model off by +-20 % "
        f"{stab['worst_spectral_radius_pm20']:.6f}")
    build_dir = Path(build_dir)
    lib = build_dir / c_code.LIBRARY
    files = _build(g, build_dir / "c", lib)
    timing = c_code.time_step(build_dir / "c")
    log(f"built c/controller.c, ctrl_law.c and {c_code.LIBRARY}; ctrl_step "
        f"{timing['median_ns']:.0f} ns (median of {timing['reps']} x {timing['calls']})")
    if case is None:
        return ControlResult(design=g, stability=stab, timing=timing, files=tuple(files),
                             pam=setup)
    span = case.catenary.span_length
    dropper = float(np.mean(np.diff(case.catenary.droppers.positions)))
    log(f"sensitivity check at {len(speeds)} speeds ({stab['corners']} corners of the model "
        "+-20 %, 2 stiffnesses)")
    sens = sensitivity_check(g, speeds, span, dropper, k_range)
    runs = []
    if setup is not None:
        kind, who = "pam", "PAM"
        passive = lambda: PAMPantograph(setup.model, setup.op)  # noqa: E731
        actuated = lambda: PAMPantograph(setup.model, setup.op, actuated=True)  # noqa: E731
    else:  # the identified model itself (a chain of a frequency-response fit)
        kind, who = "chain", f"{mdl.layout(prm).n_q}-mass chain"
        passive, actuated = _plants(prm, F0, actuator.location)
    for v in speeds:
        log(f"{who} at {v:g} km/h, passive and active")
        line = (v / 3.6, span, dropper)
        pr = run_pair(case, model, passive,
                      lambda line=line: ControlledPantograph(
                          actuated(), c_code.CController(lib), actuator, sensor, seed=seed,
                          line=line), v)
        tick()
        e = _entry(kind, pr, actuator)
        runs.append(ControlRun(kind, actuator.location, f"{cfg.name} ({who}) at {v:g} km/h",
                               pr, e))
        log(f"{who} at {v:g} km/h: std {e['passive']['std_N']:.2f} -> "
            f"{e['active']['std_N']:.2f} N ({e['std_change_percent']:+.1f} %), "
            f"|u| <= {e['u_max_N']:.1f} N")
    g_ref = stab_ref = g_pan = stab_pan = None
    if ref_speed:
        F_ref = case.pantograph.static_force
        line = (ref_speed / 3.6, span, dropper)
        for act in (actuator, panhead):
            opt_a = (options if act.location == "frame"
                     else panhead_design(options, c_wire))
            g_a = design(ref, F_ref, act, sensor, opt_a, contact_stiffness=k_mean,
                         wire_damping=c_wire)
            stab_a = stability_summary(g_a, k_range)
            sub = build_dir / ("reference" if act.location == "frame" else "reference_panhead")
            lib_a = sub / c_code.LIBRARY
            files += _build(g_a, sub / "c", lib_a)
            log(f"reference pantograph at {ref_speed:g} km/h, {act.location} actuator, passive "
                "and active")
            passive_r, actuated_r = _plants(ref, F_ref, act.location)
            pr = run_pair(case, model, passive_r,
                          lambda actuated_r=actuated_r, act=act, lib_a=lib_a:
                          ControlledPantograph(actuated_r(), c_code.CController(lib_a), act,
                                               sensor, seed=seed, line=line),
                          ref_speed)
            tick()
            runs.append(ControlRun("reference", act.location,
                                   f"reference pantograph at {ref_speed:g} km/h "
                                   f"({act.location} actuator)", pr,
                                   _entry("reference", pr, act)))
            if act.location == "frame":
                g_ref, stab_ref = g_a, stab_a
            else:
                g_pan, stab_pan = g_a, stab_a
    return ControlResult(design=g, stability=stab, timing=timing, files=tuple(files),
                         catenary=catenary, reference_design=g_ref,
                         reference_stability=stab_ref, panhead_design=g_pan,
                         panhead_stability=stab_pan, runs=tuple(runs), sensitivity=tuple(sens),
                         pam=setup)
