"""The design of a study: which config keys vary, over which values, in which variants.

A key is a numeric key path of the config, as its error messages name it
(``pam.joints.joint3.dry``, ``pam.bodies.upper_arm.mass``, ``step.delta_Fy``, an element of a
list as ``pam.geometry.pivot2[0]``). Keys are resolved against the validated :class:`Config`,
so a key left at its default in the YAML (``identify.tol``) can vary too.

Two kinds of design:

* a full factorial **grid** of ``KEY=LO:HI:N`` factors (N equally spaced levels each; the
  first factor varies slowest, so the rows reshape to an array of shape (N1, N2, ...));
* a **sample** of N variants around the config's values, ``KEY=±P%`` (uniform on
  x0·(1 ± P/100)) or ``KEY=~P%`` (normal, σ = P % of x0), drawn as a Latin hypercube
  (each factor's N strata hit once) or plain Monte Carlo, from a seeded generator, so that
  the same command gives the same variants (which is what lets a study resume).

A variant is the parsed config mapping with its keys set; it is what a worker receives, so no
worker needs the user's files. Its journal key is the SHA-256 of that mapping.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import itertools
import json
import math
import re
from dataclasses import dataclass

import numpy as np

from .. import config as config_mod
from ..config import Config
from ..errors import InputError

#: Largest number of variants of one study: past it a study runs for days and its journal
#: and compile cache grow to gigabytes; it is almost always a typo in N.
MAX_VARIANTS = 10_000

_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_SPREAD = re.compile(rf"^\s*(±|\+-|\+/-|~)\s*({_NUMBER})\s*%\s*$")
_PART = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")


# --------------------------------------------------------------------------- key paths


def _ndtri(u):
    """The standard normal quantile of ``u`` (scipy.special.ndtri). SciPy is imported here, by
    the normal distribution's samples only: importing scipy.special takes ~0.25 s, and every
    command that imports the pipeline (the identify command among them) would pay for it."""
    from scipy.special import ndtri

    return ndtri(u)


@dataclass(frozen=True)
class Key:
    """A numeric key path of the config and its value there."""

    path: str
    nominal: float
    """The config's value (or its default) [the key's unit]."""
    integer: bool
    """An integer field (``step.substeps``): levels must be whole numbers."""


def _steps(path: str) -> list[str | int]:
    """'pam.geometry.pivot2[0]' → ['pam', 'geometry', 'pivot2', 0]."""
    steps: list[str | int] = []
    for part in path.split("."):
        m = _PART.match(part)
        if not m:
            raise ValueError(part)
        steps.append(m.group(1))
        steps.extend(int(i) for i in re.findall(r"\[(\d+)\]", m.group(2)))
    return steps


def resolve(cfg: Config, path: str, option: str) -> Key:
    """The key ``path`` of ``cfg``, or an InputError naming ``option`` and the key."""
    where = f"{option} {path}"
    try:
        steps = _steps(path)
    except ValueError:
        raise InputError(f"{where}: not a key path (e.g. pam.joints.joint3.dry)") from None
    node, seen = cfg, []
    for s in steps:
        if isinstance(s, int):
            if not isinstance(node, tuple):
                raise InputError(f"{where}: {'.'.join(seen)} is not a list")
            if s >= len(node):
                raise InputError(f"{where}: {'.'.join(seen)} has {len(node)} elements "
                                 f"(indices 0..{len(node) - 1})")
            node = node[s]
            seen[-1] += f"[{s}]"
            continue
        names = ([f.name for f in dataclasses.fields(node) if f.name != "source"]
                 if dataclasses.is_dataclass(node) else [])
        if s not in names:
            at = ".".join(seen) or "the config"
            if not names:
                raise InputError(f"{where}: {at} is a number, it has no key {s!r}")
            raise InputError(f"{where}: unknown key ({at} has {', '.join(names)})")
        node = getattr(node, s)
        seen.append(s)
        if node is None:
            raise InputError(f"{where}: {'.'.join(seen)} is not set in the config; set it in "
                             "the YAML to vary it")
    if dataclasses.is_dataclass(node):
        names = [f.name for f in dataclasses.fields(node)]
        raise InputError(f"{where}: is a section, not a number (its keys: {', '.join(names)})")
    if isinstance(node, tuple):
        raise InputError(f"{where}: is a list; vary one element, e.g. {path}[0]")
    if isinstance(node, bool) or not isinstance(node, int | float):
        raise InputError(f"{where}: not a numeric key (its value is {node!r})")
    return Key(path=path, nominal=float(node), integer=isinstance(node, int))


def set_key(data: dict, path: str, value: float, cfg: Config | None = None) -> None:
    """Set ``path`` in a config mapping, creating absent optional sections (a list left at its
    default in the YAML is copied from ``cfg`` first)."""
    steps = _steps(path)
    node, typed = data, cfg
    for s, nxt in zip(steps[:-1], steps[1:]):
        if isinstance(s, int):
            node, typed = node[s], None
            continue
        typed = getattr(typed, s, None) if typed is not None else None
        if node.get(s) is None:
            node[s] = list(typed) if isinstance(nxt, int) and typed is not None else {}
        node = node[s]
    node[steps[-1]] = value


# --------------------------------------------------------------------------- factors


@dataclass(frozen=True)
class Levels:
    """A grid factor, ``--vary KEY=LO:HI:N``: N equally spaced levels from LO to HI."""

    key: Key
    lo: float
    hi: float
    n: int

    def values(self) -> np.ndarray:
        # to 15 digits: 0.1:0.2:3 gives 0.15 (as typed), not linspace's 0.15000000000000002
        return np.array([float(f"{v:.15g}") for v in np.linspace(self.lo, self.hi, self.n)])

    def describe(self) -> dict:
        return {"key": self.key.path, "nominal": self.key.nominal, "lo": self.lo,
                "hi": self.hi, "n": self.n}


@dataclass(frozen=True)
class Spread:
    """A sampled factor, ``--spread KEY=±P%`` (uniform) or ``KEY=~P%`` (normal, σ = P %)."""

    key: Key
    percent: float
    distribution: str
    """"uniform" or "normal"."""

    def from_unit(self, u: np.ndarray) -> np.ndarray:
        """Values from probabilities u in (0, 1) (the inverse CDF)."""
        x0, p = self.key.nominal, self.percent / 100
        if self.distribution == "uniform":
            return x0 * (1 + p * (2 * u - 1))
        return x0 * (1 + p * _ndtri(u))

    def describe(self) -> dict:
        return {"key": self.key.path, "nominal": self.key.nominal,
                "distribution": self.distribution, "percent": self.percent}


def parse_vary(cfg: Config, text: str) -> Levels:
    """``KEY=LO:HI:N`` → Levels, or an InputError naming --vary."""
    key, sep, spec = text.partition("=")
    key = key.strip()
    example = "e.g. pam.joints.joint3.dry=0.1:0.2:3"
    if not sep or not key:
        raise InputError(f"--vary {text}: expected KEY=LO:HI:N ({example})")
    parts = spec.split(":")
    if len(parts) != 3:
        raise InputError(f"--vary {text}: expected KEY=LO:HI:N ({example})")
    try:
        lo, hi = float(parts[0]), float(parts[1])
    except ValueError:
        raise InputError(f"--vary {text}: LO and HI must be numbers ({example})") from None
    try:
        n = int(parts[2])
    except ValueError:
        raise InputError(f"--vary {text}: N must be a whole number ({example})") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise InputError(f"--vary {text}: LO and HI must be finite")
    if n < 1:
        raise InputError(f"--vary {text}: N must be >= 1, got {n}")
    if n == 1 and lo != hi:
        raise InputError(f"--vary {text}: N = 1 is one level; give LO = HI, or N >= 2")
    if n > 1 and not lo < hi:
        raise InputError(f"--vary {text}: LO must be below HI")
    k = resolve(cfg, key, "--vary")
    if k.integer:
        levels = np.linspace(lo, hi, n)
        if not np.all(levels == np.round(levels)):
            raise InputError(f"--vary {text}: {key} is an integer; LO:HI:N must give whole "
                             f"numbers, got {', '.join(f'{v:g}' for v in levels)}")
    return Levels(key=k, lo=lo, hi=hi, n=n)


def parse_spread(cfg: Config, text: str) -> Spread:
    """``KEY=±P%`` / ``KEY=+-P%`` (uniform) or ``KEY=~P%`` (normal) → Spread."""
    key, sep, spec = text.partition("=")
    key = key.strip()
    m = _SPREAD.match(spec) if sep else None
    if not m or not key:
        raise InputError(f"--spread {text}: expected KEY=±P% (uniform) or KEY=~P% (normal, "
                         "sigma = P %), e.g. pam.bodies.upper_arm.mass=±10%")
    p = float(m.group(2))
    if not 0 < p < 100:
        raise InputError(f"--spread {text}: P must be > 0 and < 100 (%), got {p:g}")
    k = resolve(cfg, key, "--spread")
    if k.integer:
        raise InputError(f"--spread {text}: {key} is an integer; vary it on a grid "
                         "(--vary KEY=LO:HI:N)")
    if k.nominal == 0:
        raise InputError(f"--spread {text}: {key} is 0 in the config, a relative spread "
                         "leaves it there; use --vary KEY=LO:HI:N")
    return Spread(key=k, percent=p, distribution="normal" if m.group(1) == "~" else "uniform")


# --------------------------------------------------------------------------- designs


@dataclass(frozen=True)
class Design:
    """The variants of a study: ``points[i, j]`` is key j's value in variant i."""

    kind: str
    """"grid", "lhs" (Latin hypercube) or "mc" (Monte Carlo)."""
    factors: tuple[Levels, ...] | tuple[Spread, ...]
    points: np.ndarray
    seed: int | None = None

    @property
    def keys(self) -> tuple[str, ...]:
        return tuple(f.key.path for f in self.factors)

    def __len__(self) -> int:
        return self.points.shape[0]

    def values(self, i: int) -> dict[str, float | int]:
        """Variant i's key values (integers for integer keys)."""
        return {f.key.path: (int(round(v)) if f.key.integer else float(v))
                for f, v in zip(self.factors, self.points[i])}

    def describe(self) -> dict:
        d = {"kind": self.kind, "variants": len(self),
             "factors": [f.describe() for f in self.factors]}
        if self.kind != "grid":
            d["seed"] = self.seed
        return d


def _check_keys(factors, option: str) -> None:
    seen = set()
    for f in factors:
        if f.key.path in seen:
            raise InputError(f"{option} {f.key.path}: given twice")
        seen.add(f.key.path)


def grid(factors: list[Levels]) -> Design:
    """The full factorial design of ``factors``, the first varying slowest."""
    _check_keys(factors, "--vary")
    n = math.prod(f.n for f in factors)
    if n > MAX_VARIANTS:
        raise InputError(f"--vary: the grid has {n:,} variants, more than the limit of "
                         f"{MAX_VARIANTS:,}")
    points = np.array(list(itertools.product(*(f.values() for f in factors))), dtype=float)
    return Design(kind="grid", factors=tuple(factors), points=points.reshape(n, len(factors)))


def sample(factors: list[Spread], n: int, method: str = "lhs", seed: int = 0) -> Design:
    """``n`` variants drawn around the config's values: a Latin hypercube ("lhs", each factor's
    n equiprobable strata hit once, in an independent random order per factor) or plain Monte
    Carlo ("mc"), from ``numpy.random.default_rng(seed)``."""
    _check_keys(factors, "--spread")
    if n < 1:
        raise InputError(f"--samples: must be >= 1, got {n}")
    if n > MAX_VARIANTS:
        raise InputError(f"--samples: {n:,} variants, more than the limit of {MAX_VARIANTS:,}")
    rng = np.random.default_rng(seed)
    cols = []
    for f in factors:
        if method == "lhs":
            u = (rng.permutation(n) + rng.random(n)) / n
        else:
            u = rng.random(n)
        # (0, 1) open: the normal's inverse CDF is infinite at the ends
        cols.append(f.from_unit(np.clip(u, 1e-12, 1 - 1e-12)))
    return Design(kind=method, factors=tuple(factors), points=np.column_stack(cols), seed=seed)


def variant(data: dict, design: Design, i: int, cfg: Config | None = None) -> dict:
    """The config mapping of variant i: ``data`` (not modified) with the design's keys set
    (``cfg``, the config of ``data``, supplies lists left at their defaults)."""
    d = copy.deepcopy(data)
    for k, v in design.values(i).items():
        set_key(d, k, v, cfg)
    return d


def check_variants(data: dict, design: Design, option: str, cfg: Config | None = None) -> None:
    """InputError naming ``option`` when not one variant of ``design`` is a valid config (each
    variant's Config is built, as its worker would, until one passes: microseconds against a
    variant's seconds of work), with the first variant's values and reason. A design with
    some invalid variants runs: they come back as failed rows."""
    first = None
    for i in range(len(design)):
        try:
            config_mod.from_dict(variant(data, design, i, cfg))
            return
        except InputError as e:
            if first is None:
                first = (i, e)
    if first is None:  # an empty design
        return
    i, e = first
    values = ", ".join(f"{k}={v:g}" for k, v in design.values(i).items())
    n = len(design)
    every = "the variant is" if n == 1 else f"all {n:,} variants are"
    raise InputError(f"{option}: {every} invalid configs; variant {i} ({values}): "
                     f"{str(e).splitlines()[0]}")


def fingerprint(data: dict) -> str:
    """SHA-256 of a config mapping (its canonical JSON): the journal key of a variant."""
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()


def from_options(cfg: Config, vary: list[str], spread: list[str], samples: int | None,
                 sampling: str | None, seed: int | None) -> Design:
    """The design of a study command's options (``--vary`` texts for a grid, or ``--spread``
    texts with ``--samples``, ``--sampling``, ``--seed``), or an InputError naming the
    option."""
    if vary and spread:
        raise InputError("--vary, --spread: give one kind of design (a grid or a sample)")
    if not vary and not spread:
        raise InputError("--vary or --spread: no design given (e.g. --vary "
                         "pam.joints.joint3.dry=0.1:0.2:3, or --spread "
                         "pam.bodies.upper_arm.mass=±10% --samples 16)")
    if vary:
        for opt, given in (("--samples", samples), ("--seed", seed), ("--sampling", sampling)):
            if given is not None:
                raise InputError(f"{opt}: only with --spread (a grid has no samples)")
        return grid([parse_vary(cfg, t) for t in vary])
    if samples is None:
        raise InputError("--samples: needed with --spread (the number of variants)")
    method = sampling or "lhs"
    if method not in ("lhs", "mc"):
        raise InputError(f"--sampling: must be lhs or mc, got {method!r}")
    return sample([parse_spread(cfg, t) for t in spread], samples, method,
                  0 if seed is None else seed)
