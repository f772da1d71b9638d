"""Typed, validated description of a pantograph–catenary interaction case (YAML → dataclasses).

The loader is the project's own (:mod:`panto_casadi.config`): frozen dataclasses whose fields
carry their meaning and unit, unknown keys refused, every error an
:class:`~panto_casadi.errors.InputError` whose one-line message starts with the key path, e.g.
``catenary.contact_wire.tension: must be > 0, got -5``.

Units are SI except where a name says otherwise (``speed_kmh``, ``*_mm``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

from .. import schema
from ..errors import InputError
from ..reading import read_yaml
from ..schema import build, field, nonnegative, positive
from . import guards

KMH = 1.0 / 3.6  # m/s per km/h


def _at_least(n):
    def check(x):
        return None if x >= n else f"must be >= {n}, got {x}"
    return check


@dataclass(frozen=True)
class WireConfig:
    """A tensioned conductor modelled as an Euler–Bernoulli beam under axial tension."""

    linear_density: float = field("mass per length rho [kg/m]", positive)
    tension: float = field("axial tension T, constant (weight-tensioned) [N]", positive)
    bending_stiffness: float = field("EI [N m^2]", nonnegative)

    def wave_speed(self) -> float:
        """Transverse wave speed of the taut string, sqrt(T/rho) [m/s]."""
        return math.sqrt(self.tension / self.linear_density)


@dataclass(frozen=True)
class DropperConfig:
    """Droppers: bars carrying tension only, the same pattern in every span."""

    positions: tuple[float, ...] = field(
        "distance of each dropper from the span's first support, increasing [m]")
    stiffness: float = field("axial stiffness of a taut dropper [N/m]", positive)
    linear_density: float = field("mass per length of the dropper wire [kg/m]; half of each "
                                  "dropper's mass is lumped at either end", nonnegative)
    clamp_mass_contact: float = field("clamp mass at the contact-wire end [kg]", nonnegative)
    clamp_mass_messenger: float = field("clamp mass at the messenger-wire end [kg]", nonnegative)


@dataclass(frozen=True)
class MessengerSupportConfig:
    """The messenger wire's support at every mast: a vertical spring (and a lumped mass)."""

    stiffness: float = field("vertical stiffness of the support [N/m]", positive)
    mass: float = field("mass lumped on the messenger wire at the support [kg]", nonnegative,
                        default=0.0)


@dataclass(frozen=True)
class SteadyArmConfig:
    """Steady arm (registration) at every mast: lumped mass and vertical stiffness on the
    contact wire, acting on displacements from the static state."""

    mass: float = field("mass lumped on the contact wire at the support [kg]", nonnegative)
    stiffness: float = field("vertical stiffness acting on the contact wire [N/m]", nonnegative)
    static_load: str = field(
        "what the arm carries in the static state: 'own weight' (a hinged arm; the contact "
        "wire at the mast hangs where the droppers put it) or 'design height' (the arm holds "
        "the contact wire at its design height at the mast, carrying the reaction) [-]",
        lambda s: None if s in STATIC_LOADS else f"must be one of {', '.join(STATIC_LOADS)}, "
        f"got {s!r}", default="own weight")


STATIC_LOADS = ("own weight", "design height")


@dataclass(frozen=True)
class RayleighDamping:
    """Proportional damping C = alpha M + beta K of the whole line, taut droppers included (a
    slack dropper transmits neither its elastic nor its damping force)."""

    alpha: float = field("mass-proportional coefficient [1/s]", nonnegative)
    beta: float = field("stiffness-proportional coefficient [s]", nonnegative)


@dataclass(frozen=True)
class CatenaryConfig:
    """A stitchless simple catenary: contact and messenger wire joined by droppers."""

    span_length: float = field("distance between masts [m]", positive)
    n_spans: int = field("number of spans; the first and last are run-in/run-out [-]",
                         _at_least(1))
    encumbrance: float = field("system height: messenger above contact wire at the masts [m]",
                               positive)
    presag: float = field("contact-wire pre-sag at mid-span, a parabola through the dropper "
                          "points, down positive [m]", nonnegative)
    contact_wire: WireConfig = field("the contact wire")
    messenger_wire: WireConfig = field("the messenger (catenary) wire")
    droppers: DropperConfig = field("the droppers of every span")
    messenger_support: MessengerSupportConfig = field("messenger support at every mast")
    steady_arm: SteadyArmConfig = field("steady arm at every mast")
    damping: RayleighDamping = field("proportional damping")
    gravity: float = field("gravitational acceleration [m/s^2]", positive, default=9.81)

    @property
    def length(self) -> float:
        """Length of the modelled line, first to last mast [m]."""
        return self.span_length * self.n_spans

    def validate(self, path: str = "catenary") -> None:
        pos = self.droppers.positions
        key = f"{path}.droppers.positions"
        if not pos:
            raise InputError(f"{key}: needs at least one dropper per span")
        for i, x in enumerate(pos):
            if not 0.0 < x < self.span_length:
                raise InputError(f"{key}[{i}]: {x:g} m is outside the span (0, "
                                 f"{self.span_length:g}) m")
            if i and x <= pos[i - 1]:
                raise InputError(f"{key}[{i}]: {x:g} m does not follow {pos[i - 1]:g} m "
                                 "(positions must increase)")


@dataclass(frozen=True)
class ChainConfig:
    """A lumped pantograph: masses from the panhead down; stiffness and damper i join mass i
    to mass i+1, the last ones join the lowest mass to the roof (ground)."""

    masses: tuple[float, ...] = field("masses from the panhead down [kg]")
    stiffnesses: tuple[float, ...] = field("stiffness below each mass [N/m]")
    dampers: tuple[float, ...] = field("viscous damper below each mass [N s/m]")
    static_force: float = field("static uplift force on the lowest mass = contact force at rest "
                                "[N]", positive)

    def validate(self, path: str = "pantograph") -> None:
        n = len(self.masses)
        if n == 0:
            raise InputError(f"{path}.masses: needs at least one mass")
        for name, values, ok, rule in (("masses", self.masses, lambda v: v > 0, "> 0"),
                                       ("stiffnesses", self.stiffnesses, lambda v: v > 0, "> 0"),
                                       ("dampers", self.dampers, lambda v: v >= 0, ">= 0")):
            if len(values) != n:
                raise InputError(f"{path}.{name}: {len(values)} values for {n} masses")
            for i, v in enumerate(values):
                if not ok(v):
                    raise InputError(f"{path}.{name}[{i}]: must be {rule}, got {v:g}")


PANTOGRAPH_KINDS = ("chain", "result", "pam")


@dataclass(frozen=True)
class TrainPantograph:
    """One pantograph of the train: where it runs and which model it is. Exactly one of
    ``chain``, ``result`` and ``pam`` is given."""

    name: str = field("label in tables, files and figures, e.g. 'leading' [-]")
    offset: float = field("distance behind the leading pantograph [m] (0 for the leading one)",
                          nonnegative, default=0.0)
    chain: ChainConfig | None = field("a lumped chain of masses, springs and dampers (2 or 3 "
                                      "masses, from the panhead down)", default=None)
    result: Path | None = field("an identify result.json (relative to the case file): its PRM, "
                                "or its chain (e.g. a three-mass fit of a receptance)",
                                default=None)
    pam: Path | None = field("a pantograph config with a 'pam' section (relative to the case "
                             "file): the articulated model itself, at its own static force",
                             default=None)
    static_force: float | None = field("contact force at rest [N] for a 'result' model (default: "
                                       "the case's reference pantograph's)", positive,
                                       default=None)

    @property
    def kind(self) -> str:
        return next(k for k in PANTOGRAPH_KINDS if getattr(self, k) is not None)

    def validate(self, path: str) -> None:
        given = [k for k in PANTOGRAPH_KINDS if getattr(self, k) is not None]
        if len(given) != 1:
            raise InputError(f"{path}: give exactly one of chain, result, pam (got "
                             f"{', '.join(given) or 'none'})")
        if self.chain is not None:
            self.chain.validate(f"{path}.chain")
            if len(self.chain.masses) not in (2, 3):
                raise InputError(f"{path}.chain.masses: 2 or 3 masses, got "
                                 f"{len(self.chain.masses)}")
        if self.static_force is not None and self.result is None:
            raise InputError(f"{path}.static_force: only for a 'result' model (a chain has "
                             "its own, a PAM rests at its own)")


@dataclass(frozen=True)
class AssessmentConfig:
    """Acceptance criteria of a simulated pass (EN 50367 / TSI Energy, see the case file for
    the source of each value): mean force on the target curve F_m(v) = a v^2 + c, sigma at
    most a share of F_m, statistical minimum above a floor, uplift at the steady arm at most a
    limit."""

    line: str = field("label of the line type the target curve is for, e.g. 'AC' [-]",
                      default="AC")
    target_a: float = field("F_m(v) = target_a v^2 + target_c: quadratic coefficient "
                            "[N/(km/h)^2]", nonnegative, default=0.00097)
    target_c: float = field("constant term of F_m(v) [N]", nonnegative, default=70.0)
    mean_tolerance: float = field("accepted relative deviation of the mean contact force from "
                                  "F_m(v) [-]", nonnegative, default=0.1)
    sigma_ratio: float = field("sigma at most this share of F_m(v) [-]", positive, default=0.3)
    stat_min_floor_N: float = field("statistical minimum (mean - 3 sigma) must exceed this [N]",
                                    default=0.0)
    uplift_limit_mm: float = field("largest accepted uplift at the steady arm [mm]", positive,
                                   default=120.0)
    sources: dict[str, str] = field("where each limit comes from, by criterion (mean, sigma, "
                                    "stat_min, uplift) [-]", default=None)

    def target(self, speed_kmh: float) -> float:
        """F_m at ``speed_kmh`` [N]."""
        return self.target_a * speed_kmh**2 + self.target_c


@dataclass(frozen=True)
class ContactConfig:
    stiffness: float = field("penalty stiffness of the unilateral contact spring [N/m]", positive)


@dataclass(frozen=True)
class NumericsConfig:
    """Discretization, chosen by a convergence study (see the config's comments)."""

    element_length: float = field("target beam element length; each interval between masts and "
                                  "droppers is cut into equal elements no longer than this [m]",
                                  positive)
    time_step: float = field("Newmark time step [s]", positive)
    max_slack_iterations: int = field("active-set iterations on the slack droppers per step [-]",
                                      _at_least(1), default=30)


@dataclass(frozen=True)
class AnalysisConfig:
    """Where and how the EN 50318 statistics are taken."""

    first_span: int = field("first span of the analysis section, 1-based [-]", _at_least(1))
    last_span: int = field("last span of the analysis section, inclusive [-]", _at_least(1))
    filter_hz: float = field("cut-off of the zero-phase low-pass on the contact force [Hz]",
                             positive, default=20.0)
    filter_order: int = field("Butterworth order of that filter (applied forwards and "
                              "backwards) [-]", _at_least(1), default=4)


@dataclass(frozen=True)
class ValidationCase:
    """EN 50318 acceptance ranges (low, high) at one speed."""

    speed_kmh: float = field("train speed [km/h]", positive)
    mean_N: tuple[float, float] = field("mean contact force [N]")
    std_N: tuple[float, float] = field("standard deviation [N]")
    stat_max_N: tuple[float, float] = field("statistical maximum, mean + 3 sigma [N]")
    stat_min_N: tuple[float, float] = field("statistical minimum, mean - 3 sigma [N]")
    max_N: tuple[float, float] = field("actual maximum [N]")
    min_N: tuple[float, float] = field("actual minimum [N]")
    uplift_max_mm: tuple[float, float] = field("maximum uplift at the support [mm]")
    loss_percent: tuple[float, float] = field("loss of contact [% of time]")

    def ranges(self) -> dict[str, tuple[float, float]]:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                if f.name != "speed_kmh"}


@dataclass(frozen=True)
class CatenaryCase:
    """Everything one interaction study needs."""

    catenary: CatenaryConfig = field("the overhead contact line")
    pantograph: ChainConfig = field("the lumped reference pantograph")
    contact: ContactConfig = field("the pantograph–wire contact")
    numerics: NumericsConfig = field("discretization")
    analysis: AnalysisConfig = field("statistics section and filter")
    name: str | None = field("name of the case, a plain file name (default: the file's stem)",
                             schema.plain_name, default=None)
    validation: tuple[ValidationCase, ...] = field("EN 50318 ranges per speed", default=())
    train: tuple[TrainPantograph, ...] = field("the pantographs that run, with their offsets "
                                               "(default: the reference pantograph alone)",
                                               default=())
    assessment: AssessmentConfig | None = field("acceptance criteria (EN 50367 / TSI Energy)",
                                                default=None)
    source: Path | None = field("file the case was read from", default=None)

    @property
    def train_length(self) -> float:
        """Distance between the first and the last pantograph [m] (0 for one)."""
        return max((p.offset for p in self.train), default=0.0)

    def validate(self) -> None:
        self.catenary.validate("catenary")
        self.pantograph.validate("pantograph")
        a = self.analysis
        if a.last_span < a.first_span:
            raise InputError(f"analysis.last_span: {a.last_span} is before analysis.first_span "
                             f"{a.first_span}")
        if a.last_span > self.catenary.n_spans:
            raise InputError(f"analysis.last_span: {a.last_span} is beyond the "
                             f"{self.catenary.n_spans} spans of catenary.n_spans")
        fs = 1.0 / self.numerics.time_step
        if a.filter_hz >= fs / 2:
            raise InputError(f"analysis.filter_hz: {a.filter_hz:g} Hz is not below the Nyquist "
                             f"frequency {fs / 2:g} Hz of numerics.time_step")
        names = set()
        for i, p in enumerate(self.train):
            p.validate(f"train[{i}]")
            if p.name in names:
                raise InputError(f"train[{i}].name: {p.name!r} is used twice")
            names.add(p.name)
        if self.train and min(p.offset for p in self.train) != 0.0:
            raise InputError("train: the leading pantograph (offset 0) is missing")
        length = self.train_length
        sec_lo = (a.first_span - 1) * self.catenary.span_length
        sec_hi = a.last_span * self.catenary.span_length
        if length and sec_hi > self.catenary.length - length:
            raise InputError(f"train: {length:g} m between the first and last pantograph, but "
                             f"the last must cross the section {sec_lo:g}..{sec_hi:g} m before "
                             f"the first leaves the {self.catenary.length:g} m line: more spans "
                             "(catenary.n_spans, --spans) or a shorter spacing")
        for i, case in enumerate(self.validation):
            check_speed(self.catenary, case.speed_kmh, f"validation[{i}].speed_kmh")
            for key, (lo, hi) in case.ranges().items():
                if lo > hi:
                    raise InputError(f"validation[{i}].{key}: low {lo:g} is above high {hi:g}")
        guards.check_case(self)  # size and numerics, before any work


def check_speed(catenary: CatenaryConfig, speed_kmh: float, key: str = "speed_kmh") -> None:
    """Refuse a speed that is not positive or not below either wire's wave speed: at or above
    sqrt(T/rho) the wire cannot build up a wave ahead of the pantograph and the moving-load
    problem has no bounded steady response."""
    if not (math.isfinite(speed_kmh) and speed_kmh > 0):
        raise InputError(f"{key}: must be > 0, got {speed_kmh:g}")
    for name in ("contact_wire", "messenger_wire"):
        c = getattr(catenary, name).wave_speed() / KMH
        if speed_kmh >= c:
            raise InputError(f"{key}: {speed_kmh:g} km/h is at or above the wave speed "
                             f"sqrt(T/rho) = {c:.1f} km/h of catenary.{name}")


#: Share of a wire's wave speed from which a speed is warned about.
WAVE_SPEED_WARNING = 0.7


def wave_speed_warning(catenary: CatenaryConfig, speed_kmh: float) -> str | None:
    """One line when ``speed_kmh`` is at least 70 % of either wire's wave speed sqrt(T/rho):
    the wire's response grows steeply there (the moving load's Doppler amplification), and
    loss of contact with it (18 % at 400 km/h on the reference line). None otherwise."""
    worst = max(("contact_wire", "messenger_wire"),
                key=lambda n: speed_kmh / (getattr(catenary, n).wave_speed() / KMH))
    c = getattr(catenary, worst).wave_speed() / KMH
    if speed_kmh >= WAVE_SPEED_WARNING * c:
        return (f"warning: {speed_kmh:g} km/h is {100 * speed_kmh / c:.0f} % of the wave speed "
                f"sqrt(T/rho) = {c:.0f} km/h of catenary.{worst} (from 70 % on, the wire's "
                "response and loss of contact grow steeply)")
    return None


def from_dict(data: dict, source: Path | None = None) -> CatenaryCase:
    """Build and validate a case from an already parsed mapping."""
    case = build(CatenaryCase, data, "", source=source)
    name = schema.resolved_name(case.name, source, "catenary")
    if source is not None:  # model files are named relative to the case that names them
        base = Path(source).parent
        case = dataclasses.replace(case, train=tuple(
            dataclasses.replace(p, **{k: base / getattr(p, k) for k in ("result", "pam")
                                      if getattr(p, k) is not None})
            for p in case.train))
    case = dataclasses.replace(case, name=name, source=source)
    case.validate()
    return case


def load(path: Path) -> CatenaryCase:
    """Load and validate a case file."""
    return from_dict(read_yaml(path), source=Path(path))


def with_spans(case: CatenaryCase, n: int | None) -> CatenaryCase:
    """The case with ``n`` spans (None: as it is), statistics over the central two."""
    if n is None:
        return case
    if n < 3:
        raise InputError(f"--spans: need at least 3 (run-in, section, run-out), got {n}")
    first = max(2, n // 2)
    cat = dataclasses.replace(case.catenary, n_spans=n)
    ana = dataclasses.replace(case.analysis, first_span=first, last_span=min(n - 1, first + 1))
    out = dataclasses.replace(case, catenary=cat, analysis=ana)
    out.validate()
    return out


def train_from_option(specs: list[str], case: CatenaryCase) -> CatenaryCase:
    """The case with the train of ``--pantograph NAME=MODEL@OFFSET`` options: MODEL is
    'reference' (the case's lumped pantograph), an identify result.json or a pantograph config
    with a 'pam' section (paths as given, relative to the working directory); OFFSET [m] behind
    the leading pantograph (default 0)."""
    train = []
    for text in specs:
        name, eq, rest = text.partition("=")
        model, at, offset = rest.partition("@")
        if not eq or not name or not model:
            raise InputError(f"--pantograph: expected NAME=MODEL@OFFSET, e.g. "
                             f"trailing=results/dsa380/result.json@200, got {text!r}")
        try:
            off = float(offset) if at else 0.0
        except ValueError:
            raise InputError(f"--pantograph: offset of {name!r} must be a number of metres, "
                             f"got {offset!r}") from None
        if model == "reference":
            kw = {"chain": case.pantograph}
        elif model.endswith(".json"):
            kw = {"result": Path(model)}
        elif model.endswith((".yaml", ".yml")):
            kw = {"pam": Path(model)}
        else:
            raise InputError(f"--pantograph: model of {name!r} must be 'reference', a "
                             f"result.json or a pantograph config (.yaml), got {model!r}")
        for key in ("result", "pam"):
            if key in kw and not kw[key].is_file():
                raise InputError(f"--pantograph: {kw[key]}: no such file")
        train.append(TrainPantograph(name=name, offset=off, **kw))
        if not math.isfinite(off) or off < 0:
            raise InputError(f"--pantograph: offset of {name!r} must be >= 0 m, got {off:g}")
    out = dataclasses.replace(case, train=tuple(train))
    try:
        out.validate()
    except InputError as e:
        raise InputError(f"--pantograph: {e}") from None
    return out
