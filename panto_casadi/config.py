"""Typed, validated configuration: YAML file → frozen dataclasses.

Every field carries its unit in its docstring; angles are in degrees here (as in the configs)
and converted to radians by the model. Loading fails with :class:`~panto_casadi.errors.InputError`
whose one-line message starts with the key path, e.g.
``pam.bodies.lower_arm.mass: must be > 0, got -3``.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from . import reading, schema
from .errors import InputError

_positive, _nonnegative, _one_of, _file_name, _integer_in = (
    schema.positive, schema.nonnegative, schema.one_of, schema.plain_name, schema.integer_in)
_f = schema.field
#: The engine under its former private names (other packages' configs use them).
_build, _convert = schema.build, schema.convert


# --------------------------------------------------------------------------- PAM description


@dataclass(frozen=True)
class Link:
    """A rigid arm turning about a joint axis (Table 1, bodies 1–4)."""

    mass: float = _f("M_i, mass [kg]", _positive)
    inertia: float = _f("J_i, moment of inertia about the body's reference axis [kg m^2]",
                        _positive)
    com: float = _f(
        "distance of the centre of mass from the reference axis along the link's line [m]",
        _nonnegative,
    )


@dataclass(frozen=True)
class PointMass:
    """A body in pure translation (Table 1, bodies 5 and 6)."""

    mass: float = _f("mass [kg]", _positive)


@dataclass(frozen=True)
class Bodies:
    lower_arm: Link = _f("body 1: lower arm, about axis 1 (pivot 1)")
    lower_guide_rod: Link = _f("body 2: lower guide rod, about axis 2 (pivot 2)")
    upper_arm_lever: Link = _f("body 3: upper-arm lever, about axis 3 (knee)")
    upper_arm: Link = _f("body 4: equivalent upper-arm beam, about axis 3 (knee)")
    panhead_support: PointMass = _f("body 5: panhead support M5 at the apex")
    panhead: PointMass = _f("body 6: panhead unit M6 on the springs K7/D7")


@dataclass(frozen=True)
class Geometry:
    """The first articulated quadrilateral (pivot 1, knee, lever end, pivot 2) and the upper arm.

    Pivot 1 is the origin; x points horizontally towards the knee side, y up.
    """

    pivot2: tuple[float, float] = _f("(x, y) of pivot 2, the lower guide rod's base axis [m]")
    R1: float = _f("lower-arm length, pivot 1 to knee axis 3 [m]", _positive)
    R2: float = _f("lower guide rod length, pivot 2 to the lever end [m]", _positive)
    R3: float = _f("upper-arm lever length, knee to the guide rod joint [m]", _positive)
    R4: float = _f("equivalent upper-arm beam length, knee to the apex (M5 centre) [m]", _positive)
    lever_angle_deg: float = _f("angle from the lever R3 to the upper-arm beam R4 [deg]")
    assembly: int = _f("loop-closure branch of the quadrilateral: +1 or -1 [-]")


@dataclass(frozen=True)
class Joint:
    """One articulation's dissipation (Fig. 8): viscous coefficient and dry-friction level."""

    viscous: float = _f("viscous coefficient D_j [N m s/rad]", _nonnegative)
    dry: float = _f("dry-friction torque T_d,j [N m]", _nonnegative)


@dataclass(frozen=True)
class Joints:
    joint1: Joint = _f("pivot 1: lower arm to base, rate alpha1_dot (D1)")
    joint2: Joint = _f("pivot 2: lower guide rod to base, rate alpha2_dot (D2)")
    joint3: Joint = _f("lever to guide rod, rate beta_dot (D3)")
    joint4: Joint = _f("knee: lower arm to upper arm, rate gamma_dot (D4)")
    joint5: Joint = _f("apex: upper arm to panhead support, rate alpha5_dot (D5)")


@dataclass(frozen=True)
class PanheadSprings:
    K7: float = _f("compliance of the equivalent panhead spring [m/N]", _positive)
    D7: float = _f("viscous coefficient of the panhead support damper [N s/m]", _nonnegative)
    dry: float = _f("dry-friction force of the panhead guidance [N]", _nonnegative)


@dataclass(frozen=True)
class RaisingTorque:
    """T_ext(alpha1) = T0 + slope * alpha1_deg: linear and decreasing (paper, Fig. 9)."""

    T0: float = _f("torque at alpha1 = 0 [N m]")
    slope: float = _f("dT_ext/dalpha1 [N m/deg]")


@dataclass(frozen=True)
class ContactLaw:
    """F_y(alpha1) = 0 below alpha_c, F_y = slope * (alpha1 - alpha_c) above (paper, Fig. 9)."""

    start_deg: float = _f("alpha_c, lower-arm angle at which the contact force begins [deg]")
    slope: float = _f("dF_y/dalpha1 above alpha_c [N/deg]", _positive)


@dataclass(frozen=True)
class PAMConfig:
    geometry: Geometry = _f("mechanism dimensions")
    bodies: Bodies = _f("Table 1 masses and inertias with centres of mass")
    joints: Joints = _f("joint dissipation D1-D5 and dry friction")
    panhead_springs: PanheadSprings = _f("K7, D7 and the panhead dry friction")
    range_deg: tuple[float, float] = _f("working range of alpha1: housed to maximum [deg]")
    raising_torque: RaisingTorque = _f("T_ext(alpha1) law")
    contact: ContactLaw = _f("F_y(alpha1) law defining the operating point")


@dataclass(frozen=True)
class StepConfig:
    delta_Fy: float = _f("contact-force step at t = 0, applied at M6 [N]", default=-20.0)
    horizon: float = _f("simulated time after the step [s]", _positive, default=20.0)
    sample: float = _f("sampling period of the output waveform [s]", _positive, default=1e-3)
    substeps: int = _f("integration steps per sample [-]", _positive, default=1)


@dataclass(frozen=True)
class MeasurementConfig:
    """A measured step response to fit instead of the PAM's (a test-stand record)."""

    csv: Path = _f("CSV file with a header row, relative to the config file")
    static_contact_force_N: float = _f("static contact force before the step, F_y0 [N]",
                                       _positive)
    force_step_N: float = _f("contact-force step delta_Fy applied at step_time_s [N]",
                             lambda x: None if x != 0 else "must be nonzero, got 0")
    time_column: str = _f("name of the time column [time_unit]", default="t")
    displacement_column: str = _f(
        "name of the frame-top displacement column, up positive [displacement_unit]",
        default="y")
    time_unit: str = _f("unit of the time column: s or ms", _one_of("s", "ms"), default="s")
    displacement_unit: str = _f("unit of the displacement column: m or mm", _one_of("m", "mm"),
                                default="m")
    step_time_s: float = _f(
        "time of the force step in the record [s]; samples before it are the pre-trigger, "
        "whose mean (with 20 or more of them) is taken as the static position", default=0.0)
    offset_m: float | None = _f(
        "static position in the record [m], subtracted; default: the pre-trigger mean, or 0 "
        "when the record starts at the step", default=None)


@dataclass(frozen=True)
class FixedPRM:
    """The PRM's panhead branch, fixed during identification (paper: m_b = M6, K_d = K7,
    D_d = D7)."""

    m_b: float = _f("panhead mass [kg]", _positive)
    K_d: float = _f("panhead spring compliance [m/N]", _positive)
    D_d: float = _f("panhead damper [N s/m]", _nonnegative)


@dataclass(frozen=True)
class PRMGuess:
    """Optional starting values of the estimated parameters (default: from the data)."""

    m_a: float = _f("frame equivalent mass [kg]", _positive)
    K_c: float = _f("frame equivalent compliance [m/N]", _positive)
    D_c: float = _f("frame damper [N s/m]", _positive)
    F_c: float = _f("frame dry-friction force [N]", _positive)


@dataclass(frozen=True)
class PRMSection:
    fixed: FixedPRM | None = _f("m_b, K_d, D_d; default: M6, K7, D7 of the PAM", default=None)
    guess: PRMGuess | None = _f("starting values; default: read off the waveforms", default=None)


#: IPOPT's linear solvers (option linear_solver of the IPOPT documentation): a closed set, so
#: that nothing else reaches the solver's options.
LINEAR_SOLVERS = ("mumps", "ma27", "ma57", "ma77", "ma86", "ma97", "pardiso", "pardisomkl",
                  "spral", "wsmp")
#: What the columns of a measured frequency response may hold.
FRF_QUANTITIES = ("receptance", "apparent_mass")
#: What identify fits a PAM's PRM to (identify.domain).
DOMAINS = ("time", "frequency", "both")


def _domain(x):
    return None if x is None or x in DOMAINS else (
        f"must be one of {', '.join(DOMAINS)}, got {x!r}")


def _band(x):
    if x is None:
        return None
    lo, hi = x
    ok = math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi
    return None if ok else f"must be [low, high] with 0 < low < high [Hz], got {list(x)}"


@dataclass(frozen=True)
class ChainSection:
    """The lumped chain fitted to a frequency response (``frequency_response.chain``)."""

    order: int = _f("number of masses, 2 (the PRM) or 3 [-]", _integer_in(2, 3), default=2)
    fixed: Mapping[str, float] | None = _f(
        "parameters held at a value, by name: m1.. [kg], k1.. [N/m], c1.. [N s/m], listed from "
        "the panhead down (element i joins mass i to mass i + 1, the last to the ground), and "
        "F_c [N] (dry friction of the lowest mass: not in a linear response, reported only; "
        "default 0); for order 2 also the PRM's m_a, K_c, D_c, m_b, K_d, D_d (compliances in "
        "m/N). Default: none, all fitted", default=None)
    guess: Mapping[str, float] | None = _f(
        "starting values by the same names [SI]; default: read off the data's resonances",
        default=None)


@dataclass(frozen=True)
class FrequencyResponseConfig:
    """A measured frequency response of the panhead to fit a chain to (a sine-sweep test, EN
    50317 / EN 50206-1), instead of a step record."""

    csv: Path = _f("CSV file with a header row, relative to the config file")
    frequency_column: str = _f("name of the frequency column [Hz], > 0 and increasing",
                               default="f")
    real_column: str | None = _f("name of the real-part column [m/N, or kg for apparent_mass]; "
                                 "with imag_column", default=None)
    imag_column: str | None = _f("name of the imaginary-part column [m/N, or kg]; with "
                                 "real_column", default=None)
    magnitude_column: str | None = _f("name of the magnitude column [m/N, or kg], >= 0; with "
                                      "phase_column", default=None)
    phase_column: str | None = _f("name of the phase column [deg]; with magnitude_column",
                                  default=None)
    quantity: str = _f("what the columns hold: 'receptance' (panhead displacement per unit "
                       "downward force [m/N]) or 'apparent_mass' (force per acceleration [kg])",
                       _one_of(*FRF_QUANTITIES), default="receptance")
    weight_column: str | None = _f("name of a column of relative weights [-], >= 0 "
                                   "(default: all 1)", default=None)
    chain: ChainSection = _f("the chain to fit: order and fixed values", default=ChainSection())

    def validate(self, path: str = "frequency_response") -> None:
        """Exactly one of the pairs (real, imag) and (magnitude, phase), each complete."""
        cart = (self.real_column, self.imag_column)
        polar = (self.magnitude_column, self.phase_column)
        for pair, keys in ((cart, ("real_column", "imag_column")),
                           (polar, ("magnitude_column", "phase_column"))):
            if (pair[0] is None) != (pair[1] is None):
                given, missing = (keys[0], keys[1]) if pair[1] is None else (keys[1], keys[0])
                raise InputError(f"{path}.{missing}: missing (needed with {path}.{given})")
        if cart[0] is None and polar[0] is None:
            raise InputError(f"{path}: give real_column and imag_column, or magnitude_column "
                             "and phase_column")
        if cart[0] is not None and polar[0] is not None:
            raise InputError(f"{path}: give either real_column/imag_column or "
                             "magnitude_column/phase_column, not both")


@dataclass(frozen=True)
class IdentifyOptions:
    """Settings of the identification (the config's ``identify`` section, every key optional).

    The estimation layer takes this object as it is; its defaults are the documented ones.
    """

    shooting_interval_s: float = _f(
        "shooting interval h of the NLP [s]; the reference is resampled on this grid and the "
        "friction force is constant over an interval, so stick-slip timing is resolved to "
        "about h", _positive, default=0.02)
    substeps: int = _f(
        "Gauss-Legendre steps per shooting interval for the smooth dynamics [-]; they cost "
        "nothing in NLP size (the transition matrix is multiplied out)", _integer_in(1, 64),
        default=4)
    sigmas: tuple[float, ...] = _f(
        "complementarity relaxations of stage 2, solved in turn, each warm-started; "
        "non-increasing, the last <= 1e-8 [-]", default=(1e-2, 1e-5, 1e-8))
    tol: float = _f("IPOPT tol (scaled NLP error) [-]", _positive, default=1e-8)
    acceptable_tol: float = _f("IPOPT acceptable_tol [-]", _positive, default=1e-6)
    max_iter: int = _f("IPOPT iteration limit per solve [-]", _integer_in(1), default=300)
    linear_solver: str = _f("IPOPT linear solver, one of " + ", ".join(LINEAR_SOLVERS)
                            + " (MUMPS ships with CasADi; the HSL and Pardiso ones need their "
                            "libraries)", _one_of(*LINEAR_SOLVERS), default="mumps")
    bound_factor: float = _f(
        "parameters are kept within [start / f, start * f], which also keeps them positive [-]",
        lambda x: None if x > 1 else f"must be > 1, got {x:g}", default=1e3)
    sim_dt: float = _f(
        "time step of the exact-friction forward simulation of the PRM, used by the polish "
        "and the reported fit [s]", _positive, default=1e-3)
    polish_steps: int = _f(
        "Gauss-Newton steps on eq. (14) with the exact per-step friction simulation after "
        "stage 2 (0: none) [-]", _integer_in(0), default=3)
    domain: str | None = _f(
        "what a PAM's PRM is fitted to: 'time' (the step response, eq. 14), 'frequency' (the "
        "linearized PAM's panhead receptance over band_hz) or 'both' (each, reported side by "
        "side with their errors in both domains); default time, frequency for a "
        "frequency_response config", _domain, default=None)
    band_hz: tuple[float, float] | None = _f(
        "frequency band [low, high] of the receptance fit and comparison [Hz]; default "
        "[0.1, 20] for the PAM, the whole record for a frequency_response (rows outside the "
        "band are left out)", _band, default=None)

    def validate(self) -> None:
        """Checks across fields and of values built in code (the loader checks each field)."""
        for f in dataclasses.fields(self):
            check = f.metadata.get("check")
            value = getattr(self, f.name)
            problem = check(value) if check is not None and value is not None else None
            if problem is None and f.type in ("float", float) and not math.isfinite(value):
                problem = f"must be finite, got {value}"
            if problem:
                raise InputError(f"{f.name}: {problem}")
        s = tuple(self.sigmas)
        if not s or any(not (v >= 0 and math.isfinite(v)) for v in s):
            raise InputError(f"sigmas: must be a non-empty list of values >= 0, got {s}")
        if any(b > a for a, b in zip(s, s[1:])):
            raise InputError(f"sigmas: must be non-increasing, got {s}")
        if s[-1] > 1e-8:
            raise InputError(f"sigmas: the last relaxation must be <= 1e-8, got {s[-1]}")


@dataclass(frozen=True)
class Config:
    name: str | None = _f("name of the pantograph, a plain file name; default output folder "
                          "results/<name>/ (default: the config file's stem)", _file_name,
                          default=None)
    paper_table2: bool = _f(
        "true for the paper's own pantograph (the DSA150 of configs/dsa150.yaml): the report "
        "and result.json show the identified values beside the paper's Table 2 and their "
        "deviations; false (default) for any other", default=False, reporting=True)
    pam: PAMConfig | None = _f("the articulated model", default=None)
    step: StepConfig = _f("the contact-force step test", default=StepConfig())
    measurement: MeasurementConfig | None = _f("a measured reference instead of the PAM",
                                               default=None)
    frequency_response: FrequencyResponseConfig | None = _f(
        "a measured panhead frequency response instead of the PAM or a step record",
        default=None)
    prm: PRMSection = _f("the reference model's fixed values and starting guess",
                         default=PRMSection())
    identify: IdentifyOptions = _f("identification settings", default=IdentifyOptions())
    source: Path | None = _f("file the config was read from", default=None)

    def data_files(self) -> tuple[Path, ...]:
        """The data files the config names (the measured record), as read by a run."""
        return tuple(sec.csv for sec in (self.measurement, self.frequency_response)
                     if sec is not None)

    @property
    def domain(self) -> str:
        """What the PRM is fitted to: 'time', 'frequency' or 'both' (identify.domain, its
        default resolved)."""
        if self.identify.domain is not None:
            return self.identify.domain
        return "frequency" if self.frequency_response is not None else "time"

    def validate(self) -> None:
        """Cross-field checks that a single field cannot express."""
        frf = self.frequency_response
        if self.pam is None and self.measurement is None and frf is None:
            raise InputError("pam: missing (a config needs a 'pam', a 'measurement' or a "
                             "'frequency_response' section)")
        if self.pam is not None and self.measurement is not None:
            raise InputError("measurement: a config describes either an articulated model "
                             "('pam') or a measured reference ('measurement'), not both")
        if self.measurement is not None and frf is not None:
            raise InputError("frequency_response: a config fits either a step record "
                             "('measurement') or a frequency response ('frequency_response'), "
                             "not both")
        if self.pam is not None and frf is not None:
            raise InputError("frequency_response: a config describes either an articulated "
                             "model ('pam') or a measured frequency response, not both (the "
                             "PAM's own receptance is fitted with identify.domain: frequency)")
        m = self.measurement
        if m is not None and m.static_contact_force_N + m.force_step_N <= 0:
            raise InputError(f"measurement.force_step_N: {m.force_step_N:g} N on the static "
                             f"force {m.static_contact_force_N:g} N leaves a contact force of "
                             f"{m.static_contact_force_N + m.force_step_N:g} N after the step; "
                             "the panhead would leave the wire (the step must keep it > 0)")
        if self.measurement is not None and self.prm.fixed is None:
            raise InputError("prm.fixed: missing (needed with a measurement and no 'pam')")
        domain = self.identify.domain
        if self.measurement is not None and domain not in (None, "time"):
            raise InputError(f"identify.domain: {domain!r} needs the articulated model ('pam'); "
                             "a measured step record is fitted in time (a measured frequency "
                             "response goes in a 'frequency_response' section)")
        if frf is not None and domain not in (None, "frequency"):
            raise InputError(f"identify.domain: a frequency_response config is fitted in "
                             f"frequency, got {domain!r}")
        if (self.identify.band_hz is not None and self.pam is not None
                and self.domain == "time"):
            raise InputError("identify.band_hz: used by identify.domain frequency or both "
                             "(the time fit's frf.png comparison is 0.1-20 Hz)")
        if self.measurement is not None and self.identify.band_hz is not None:
            raise InputError("identify.band_hz: a measured step record has no frequency band")
        if frf is not None:
            frf.validate("frequency_response")
        if self.step.sample * 100 > self.step.horizon:
            raise InputError(f"step.horizon: {self.step.horizon:g} s holds fewer than 100 samples "
                             f"of step.sample = {self.step.sample:g} s")
        if not math.isfinite(self.step.delta_Fy):
            raise InputError("step.delta_Fy: must be finite")
        if self.step.delta_Fy == 0 and self.pam is not None:
            raise InputError("step.delta_Fy: must be nonzero (the step test needs a step), got 0")
        try:
            self.identify.validate()
        except InputError as e:
            raise InputError(f"identify.{e}") from None
        if self.pam is not None:
            self._validate_pam()

    def _validate_pam(self) -> None:
        p = self.pam
        lo, hi = p.range_deg
        if not lo < hi:
            raise InputError(f"pam.range_deg: housed angle must be below maximum, got {lo}, {hi}")
        if p.geometry.assembly not in (-1, 1):
            raise InputError(f"pam.geometry.assembly: must be +1 or -1, got {p.geometry.assembly}")
        for name in ("lower_arm", "lower_guide_rod", "upper_arm_lever", "upper_arm"):
            link = getattr(p.bodies, name)
            # J about the axis = J_G + M com^2 with J_G > 0: the data must leave J_G positive.
            if link.inertia <= link.mass * link.com**2:
                raise InputError(
                    f"pam.bodies.{name}.inertia: {link.inertia:g} kg m^2 is not above M*com^2 = "
                    f"{link.mass * link.com**2:g} kg m^2 (radius of gyration smaller than com)"
                )


# --------------------------------------------------------------------------- loading


def read_yaml(path: Path) -> dict:
    """Read a YAML mapping through the bounded reader (:func:`panto_casadi.reading.read_yaml`),
    every file and syntax problem a one-line InputError."""
    return reading.read_yaml(path)


def from_dict(data: dict, source: Path | None = None) -> Config:
    """Build and validate a Config from an already parsed mapping."""
    cfg = _build(Config, data, "", source=source)
    name = schema.resolved_name(cfg.name, source, "pantograph")
    m, fr = cfg.measurement, cfg.frequency_response
    if source is not None:
        # data files are named relative to the config that names them
        if m is not None and not m.csv.is_absolute():
            m = dataclasses.replace(m, csv=Path(source).parent / m.csv)
        if fr is not None and not fr.csv.is_absolute():
            fr = dataclasses.replace(fr, csv=Path(os.path.normpath(Path(source).parent / fr.csv)))
    cfg = dataclasses.replace(cfg, name=name, measurement=m, frequency_response=fr,
                              source=source)
    cfg.validate()
    return cfg


def computed(data: dict) -> dict:
    """A pantograph config mapping without its reporting-only keys (paper_table2): what the
    identified numbers depend on, the part of a study variant's journal key."""
    return schema.computed(Config, data)


def load(path: Path) -> Config:
    """Load and validate a config file."""
    return from_dict(read_yaml(path), source=Path(path))
