"""What the contact-force controller is designed for: the actuator, the sensors, the weights.

Frozen dataclasses with the meaning and unit of every field under it and one ``validate()``
that raises :class:`~panto_casadi.errors.InputError` naming the field by its command-line
option (:data:`OPTION_NAMES`) or, for the design weights, by class and field.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields

from ..errors import InputError

#: The command-line option of each field (``python -m panto_casadi.control``); the others are
#: named after the field.
OPTION_NAMES = {"lag_s": "--lag", "delay_s": "--delay", "force_limit_N": "--force-limit",
                "rate_limit_N_per_s": "--rate-limit", "period_s": "--period",
                "noise_y1_m": "--noise-y1", "noise_force_N": "--noise-force",
                "location": "--actuator", "law": "--law",
                "lqr_span_harmonics": "--span-harmonics", "lqr_span_mode": "--span-mode"}

#: Where the actuator acts (:class:`ActuatorOptions`.location).
LOCATIONS = ("frame", "panhead")
#: The control laws (:class:`DesignOptions`.law).
LAWS = ("harmonic", "lqr")


def _check(obj, positive=(), nonnegative=(), choices=None) -> None:
    for f in fields(obj):
        v = getattr(obj, f.name)
        if v is None:
            continue
        if choices and f.name in choices:
            if v not in choices[f.name]:
                key = OPTION_NAMES.get(f.name, f"{type(obj).__name__}.{f.name}")
                raise InputError(f"{key}: must be one of {', '.join(choices[f.name])}, "
                                 f"got {v!r}")
            continue
        key = OPTION_NAMES.get(f.name, f"{type(obj).__name__}.{f.name}")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise InputError(f"{key}: must be a finite number, got {v!r}")
        if f.name in positive and not v > 0:
            raise InputError(f"{key}: must be > 0, got {v:g}")
        if f.name in nonnegative and not v >= 0:
            raise InputError(f"{key}: must be >= 0, got {v:g}")


@dataclass(frozen=True)
class ActuatorOptions:
    """The actuator on the frame: a vertical force at M5 (in the PAM a torque about axis 1,
    T = F_act dy5/dalpha1), behind a transport delay and a first-order lag."""

    lag_s: float = 0.020
    """Time constant of the first-order lag between command and force [s]."""
    delay_s: float = 0.005
    """Transport delay from the command to the lag's input [s]. The design rounds it to whole
    controller periods; the plant applies it exactly."""
    force_limit_N: float = 100.0
    """Largest actuator force either way, |u| <= force_limit_N [N]."""
    rate_limit_N_per_s: float = 2500.0
    """Largest rate of the commanded force, |du/dt| <= rate_limit_N_per_s [N/s]."""
    location: str = "frame"
    """"frame": a vertical force on the frame (the PRM's m_a; at M5 on the PAM); "panhead": a
    force between frame and panhead (up on m_b, down on m_a), an active panhead."""

    def validate(self) -> None:
        _check(self, positive=("force_limit_N", "rate_limit_N_per_s"),
               nonnegative=("lag_s", "delay_s"), choices={"location": LOCATIONS})


def panhead_actuator(delay_s: float = 0.005) -> ActuatorOptions:
    """The active-panhead option's defaults, all assumed (no datasheet in the sources): a 2 ms
    lag (a voice-coil or small servo-pneumatic unit inside the panhead suspension, an order
    faster than the 20 ms frame actuator), +-60 N (half the static contact force) and
    20 000 N/s (60 N at 12.8 Hz, the dropper passing of the reference case at 300 km/h,
    needs 4800 N/s), behind the same transport delay as the frame actuator."""
    return ActuatorOptions(lag_s=0.002, delay_s=delay_s, force_limit_N=60.0,
                           rate_limit_N_per_s=20000.0, location="panhead")


@dataclass(frozen=True)
class SensorOptions:
    """What an active pantograph measures: the frame displacement at M5 (the PRM's y1) and the
    contact force (panhead load cells), sampled together; no catenary state."""

    period_s: float = 1e-3
    """Sampling and control period [s] (1 kHz)."""
    noise_y1_m: float = 1e-4
    """Standard deviation of the white noise on the frame displacement [m] (0.1 mm)."""
    noise_force_N: float = 1.0
    """Standard deviation of the white noise on the contact force [N]."""

    def validate(self) -> None:
        _check(self, positive=("period_s",), nonnegative=("noise_y1_m", "noise_force_N"))


@dataclass(frozen=True)
class DesignOptions:
    """Weights and disturbance models of the LQR and the estimator (defaults chosen on the
    closed loop, see the README section "Active pantograph control")."""

    contact_stiffness_N_per_m: float | None = None
    """Mean contact stiffness of the line in the design model [N/m]; None: the reciprocal of
    the catenary's mean static elasticity over a central span when a catenary is given, else
    3000 N/m. The line's stiffness varies about it (2000 to 4900 N/m on the EN 50318 line);
    that variation is the disturbance."""
    wire_damping_Ns_per_m: float | None = None
    """A dashpot from the panhead to the ground beside the spring of the design model's line
    [N s/m]; None: the contact wire's point impedance 2 sqrt(T rho) when a catenary is given
    (:func:`~panto_casadi.pipeline_control.wire_impedance`), else 0 (the line as a spring
    only). A tensioned wire opposes a point load with that impedance (force per velocity,
    the same for a load moving slower than the wave speed): 329 N s/m for the EN 50318
    contact wire (20 kN, 1.35 kg/m). At 12.8 Hz that is 26 000 N/m, ten times the static
    contact stiffness, and measured so on the FE line (the README). It damps the panhead
    mode on the line, so a law designed with it adds less damping of its own there."""
    weight_force: float = 1.0
    """LQR weight on the low-passed contact-force error f_lp^2 per sample [1/N^2] (only the
    band the delayed, lagged actuator can reach is weighted, see ``force_filter_hz``)."""
    force_filter_hz: float = 2.0
    """Cut-off of the first-order low-pass that gives f_lp from the force error F - F_ref
    [Hz]."""
    weight_integral: float = 400.0
    """LQR weight on the integral of the contact-force error [1/(N s)^2]."""
    weight_input: float = 30.0
    """LQR weight on the actuator command u^2 [1/N^2]."""
    weight_rate: float = 0.0
    """LQR weight on the command's change per sample (u[k] - u[k-1])^2 [1/N^2]. A weight
    that keeps the unclipped law inside the rate limit (about 1e4) also takes away most of
    its action at the panhead mode: measured on the EN 50318 line at 100 km/h, 20 % less
    contact-force deviation without it, 6 % with 1e4. So by default the law is clipped by
    the limit instead."""
    weight_panhead: float = 50.0
    """LQR weight on the panhead's velocity relative to the frame, as the force
    sqrt(m_b / K_d) (y2' - y1') (the panhead's characteristic impedance times the velocity)
    [1/N^2]: damps the panhead mode (7.9 Hz on the DSA150, damping ratio ~0.002 of its own),
    which keeps the loop stable when the PRM's parameters are off and takes out the
    contact-force variation at that mode."""
    disturbance_time_s: float = 0.05
    """Persistence the LQR assumes for the contact-force disturbance (the part of F that the
    mean-stiffness model does not explain), a first-order decay [s]."""
    frame_force_noise_N: float = 0.1
    """Estimator: random-walk intensity of the unmodelled force on the frame mass (the PAM's
    nonlinear raising torque, friction, actuator error), standard deviation per sqrt(s)
    [N/sqrt(s)]; it is estimated as a state and compensated by the law."""
    frame_force_time_s: float = 2.0
    """Persistence the LQR assumes for that unmodelled frame force [s]."""
    law: str = "lqr"
    """"lqr": the LQR with integral action (the weights above) behind the speed gate
    ``on_span_hz``; "harmonic": an internal model of the span-periodic disturbance (one
    phasor per harmonic of v / L, :func:`~.law.ctrl_line`) on a damping-only LQR, an option
    (on the nominal test plant -14 .. -82 % from 70 km/h, but not robust to the plant 20 %
    off: see the README)."""
    n_harmonics: int = 24
    """Harmonics of the span-passing frequency v/L the harmonic law cancels (the lowest ones,
    and with a known dropper spacing d a group around the dropper passing v/d)."""
    n_dropper_harmonics: int = 6
    """Of those, the ones around the dropper passing when the dropper spacing is given."""
    adapt_time_s: float = 2.0
    """Time constant of each canceller's convergence on the design model [s]: shorter reacts
    faster to a change of the line, longer keeps each notch narrower (less waterbed between
    the harmonics)."""
    harmonic_f_max_hz: float = 20.0
    """Highest harmonic frequency cancelled (and notched, for the LQR's slots) [Hz] (the
    EN 50318 statistics filter at 20 Hz)."""
    harmonic_f_min_hz: float = 0.0
    """Lowest harmonic frequency cancelled (and notched) [Hz]."""
    harmonic_gain_max: float = 10.0
    """A harmonic is cancelled only where the command it needs per newton of contact-force
    disturbance, |T / P| on the design model, is at most this [N/N]: above it the actuator
    barely reaches the contact force (the frame actuator above the panhead mode)."""
    harmonic_inner_panhead: float = 50.0
    """The harmonic law's LQR: weight on the panhead's relative velocity (as weight_panhead)."""
    harmonic_inner_input_weight: float = 3.0
    """The harmonic law's LQR: weight on the command (as weight_input); lower than the LQR
    law's 30 so that it damps the frame-line mode (damping ratio ~0.26 instead of ~0.1) and
    the phasors near it stay stable."""
    harmonic_inner_force_weight: float = 1e-6
    """The harmonic law's LQR: weight on the low-passed force error (as weight_force)."""
    harmonic_error: str = "disturbance"
    """What the phasors learn from: "force", the force error F - F_ref (each phasor's command
    drives that harmonic of the force to zero, an LMS through 1/P: robust to the line's
    stiffness varying about k0); "disturbance", the contact-force disturbance f_d (the
    command -T/P times its harmonics, feedforward on the design model)."""
    on_span_hz: float = 0.53
    """The speed gate: the law acts only from this span-passing frequency v / L on [Hz] (0.53
    Hz: 115 km/h on 60 m spans); below it, and until ctrl_set_line gives the speed, u = 0 and
    the pantograph is passive. Chosen from measurements, not derived: on the independent test
    plant (tests/test_control_plant.py) the LQR makes sigma worse at 50-110 km/h with the PRM
    20 % stiff and light (up to +27 %), better from 120 km/h (-13 .. -81 %), and the linear
    sensitivity check (which finds |S| > 1 below 1.3 Hz on the friction-free spring model at
    every speed) cannot place the limit; see the README."""
    lqr_span_harmonics: int = 1
    """Span harmonics n v / L, n = 1 .. lqr_span_harmonics, that the LQR law treats apart, one
    phasor slot each, as ``lqr_span_mode`` says (0: the LQR alone). The LQR's |S| exceeds 1
    around the first span harmonic at 115-170 km/h on 60 m spans (README)."""
    lqr_span_mode: str = "notch"
    """What the LQR law's slots (``lqr_span_harmonics``) do at n v / L: "notch", an adaptive
    notch of the LQR's own command (the command keeps nothing at those harmonics, so the loop
    gain there is zero and the contact force's harmonic is the passive one, |S| = 1, on any
    plant); "cancel", an LMS canceller through the design model's 1/P (|S| = 0 on the
    model, not robust: see the README)."""
    notch_above: float = 1.0
    """The LQR's notches act only at the span harmonics where the LQR alone has |S| above this
    on its design model (its own loop with the line as the design's spring and dashpot), in
    the lowest band where it does (around the passive pantograph's low-frequency zero; not the
    band beside the panhead mode, where the loop needs its gain): the law then leaves the
    contact force's passive content there and acts as the LQR elsewhere."""
    contact_force_min_N: float = 0.0
    """A measured contact force at or below this is contact loss [N]: the harmonic law's
    cancellers stop learning until the panhead is back on the wire. The LQR's integral does
    not stop: the lost contact's 0 N is part of the mean contact force it regulates (see
    :func:`~.law.ctrl_update`)."""

    def validate(self) -> None:
        _check(self, positive=("contact_stiffness_N_per_m", "weight_input",
                               "disturbance_time_s", "frame_force_time_s", "force_filter_hz",
                               "adapt_time_s", "harmonic_f_max_hz", "harmonic_gain_max",
                               "harmonic_inner_input_weight", "notch_above"),
               nonnegative=("wire_damping_Ns_per_m", "weight_force", "weight_integral",
                            "frame_force_noise_N",
                            "weight_rate", "weight_panhead", "n_harmonics", "on_span_hz",
                            "n_dropper_harmonics", "harmonic_f_min_hz", "lqr_span_harmonics"),
               choices={"law": LAWS, "harmonic_error": ("force", "disturbance"),
                        "lqr_span_mode": ("notch", "cancel")})
        if not (isinstance(self.lqr_span_harmonics, int) and self.lqr_span_harmonics <= 24):
            raise InputError(f"--span-harmonics: must be a whole number from 0 to 24, got "
                             f"{self.lqr_span_harmonics!r}")
        if self.n_dropper_harmonics > self.n_harmonics:
            raise InputError("DesignOptions.n_dropper_harmonics: must be <= n_harmonics")
        if self.weight_force == 0 and self.weight_integral == 0:
            raise InputError("DesignOptions.weight_force, weight_integral: at least one must "
                             "be > 0")


def panhead_design(options: DesignOptions, wire_damping_Ns_per_m: float) -> DesignOptions:
    """The active panhead's design: ``options`` with the line's wire impedance as the design
    model's dashpot (``wire_damping_Ns_per_m``, 2 sqrt(T rho) of the contact wire) and the
    force error weighted up to 20 Hz, the band the 2 ms actuator reaches (force_filter_hz 20,
    weight_force 100, weight_input 3). Chosen on the closed loop, not derived: on the 6-span
    EN 50318 line at 300 km/h sigma falls by 10-20 % for weight_force 30-1000 with the
    dashpot, 6 % with these weights on the spring alone, and the frame actuator's weights with
    the dashpot leave it unchanged (see the README)."""
    return dataclasses.replace(options, wire_damping_Ns_per_m=float(wire_damping_Ns_per_m),
                               force_filter_hz=20.0, weight_force=100.0, weight_input=3.0)
