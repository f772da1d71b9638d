"""The YAML-to-dataclass engine behind every config (the pantograph's, the catenary case's, the
FRF's chain section): frozen dataclasses whose fields carry a docstring (meaning and unit) and
an optional value check, built from a parsed mapping with unknown keys refused.

Every problem is an :class:`~panto_casadi.errors.InputError` whose one-line message starts with
the key path, e.g. ``pam.bodies.lower_arm.mass: must be > 0, got -3``. Numbers go through
:func:`panto_casadi.reading.real` / :func:`~panto_casadi.reading.integer`: a 400-digit integer
is "out of range", never an OverflowError.

Use::

    @dataclass(frozen=True)
    class Wire:
        tension: float = field("axial tension T [N]", positive)

    wire = build(Wire, {"tension": 2e4}, "catenary.contact_wire")
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Mapping
from pathlib import Path

from .errors import InputError
from .reading import integer, real, short


def positive(x):
    return None if x > 0 else f"must be > 0, got {x:g}"


def nonnegative(x):
    return None if x >= 0 else f"must be >= 0, got {x:g}"


def one_of(*options: str):
    """A check against a closed set of values (an option with a fixed list of choices)."""
    def check(x):
        return None if x in options else (f"must be one of {', '.join(options)}, got "
                                          f"{short(x)}")
    return check


#: Longest name accepted where a name becomes a file or folder name (most file systems allow
#: 255 bytes; the outputs add suffixes such as ".staging-<pid>") [characters].
MAX_NAME = 100


def plain_name(x) -> str | None:
    """A plain file name: no folders, not '.' or '..', no control characters, at most
    MAX_NAME characters."""
    bad = (not x or x in (".", "..") or "/" in x or "\\" in x or x != x.strip()
           or any(ord(c) < 32 for c in x))
    if bad:
        return f"must be a plain file name (no folders), got {short(x)}"
    if len(x) > MAX_NAME:
        return f"must be at most {MAX_NAME} characters (a file name), got {len(x)}"
    return None


def resolved_name(given: str | None, source, default: str) -> str:
    """The name of a config: ``given`` (its ``name`` key, already checked by
    :func:`plain_name`), else the stem of the file it was read from, else ``default``; a stem
    that is not a plain name (a file called ``...yaml`` has the stem '..') is refused, since the
    name becomes the default output folder results/<name>/."""
    if given:
        return given
    if source is None:
        return default
    stem = Path(source).stem
    problem = plain_name(stem)
    if problem:
        raise InputError(f"{source}: the file name's stem {short(stem)} cannot name the output "
                         f"folder ({problem.split(', got')[0]}); give a 'name' key")
    return stem


def integer_in(lo: int, hi: int | None = None):
    def check(x):
        ok = isinstance(x, int) and not isinstance(x, bool) and x >= lo
        if ok and (hi is None or x <= hi):
            return None
        return (f"must be an integer in {lo}..{hi}, got {x}" if hi is not None
                else f"must be an integer >= {lo}, got {x}")
    return check


def field(doc: str, check=None, default=dataclasses.MISSING, reporting: bool = False):
    """A config field: its docstring (meaning and unit) and an optional value check.
    ``reporting``: the field changes what a run reports, never what it computes (see
    :func:`computed`)."""
    return dataclasses.field(default=default, metadata={"doc": doc, "check": check,
                                                        "reporting": reporting})


def computed(cls, data):
    """The mapping ``data`` of the dataclass ``cls`` without the keys of its reporting-only
    fields, at any depth: what a run's numbers depend on (a journal's key), so that toggling
    how a result is reported does not force its recomputation. Keys the schema does not know
    are kept (they make a different, failing, variant)."""
    if not (dataclasses.is_dataclass(cls) and isinstance(data, dict)):
        return data
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    out = {}
    for key, value in data.items():
        f = fields.get(key)
        if f is None:
            out[key] = value
        elif not f.metadata.get("reporting"):
            tp = hints[key]
            if typing.get_origin(tp) in (typing.Union, types.UnionType):
                tp = next(a for a in typing.get_args(tp) if a is not type(None))
            out[key] = computed(tp, value)
    return out


def _type_name(tp) -> str:
    return getattr(tp, "__name__", str(tp))


def convert(tp, value, path: str):
    """Convert a parsed YAML value to the annotated type, or raise InputError naming ``path``."""
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        return build(tp, value, path)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None:
            return None
        return convert(args[0], value, path)
    if origin is tuple and typing.get_args(tp)[-1] is Ellipsis:
        if not isinstance(value, list | tuple):
            raise InputError(f"{path}: must be a list, got {short(value)}")
        item = typing.get_args(tp)[0]
        return tuple(convert(item, v, f"{path}[{i}]") for i, v in enumerate(value))
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, list | tuple) or len(value) != len(args):
            raise InputError(f"{path}: must be a list of {len(args)} numbers, got "
                             f"{short(value)}")
        return tuple(convert(a, v, f"{path}[{i}]") for i, (a, v) in enumerate(zip(args, value)))
    if origin in (dict, Mapping):
        if not isinstance(value, dict):
            raise InputError(f"{path}: must be a mapping of names to values, got "
                             f"{short(value)}")
        key_type, value_type = typing.get_args(tp)
        return {convert(key_type, k, path): convert(value_type, v, f"{path}.{k}")
                for k, v in value.items()}
    if tp is bool:
        if not isinstance(value, bool):
            raise InputError(f"{path}: must be true or false, got {short(value)}")
        return value
    if tp is float:
        return real(value, path)
    if tp is int:
        return integer(value, path)
    if tp is str:
        if not isinstance(value, str):
            raise InputError(f"{path}: must be a string, got {short(value)}")
        return value
    if tp is Path:
        if not isinstance(value, str):
            raise InputError(f"{path}: must be a file name, got {short(value)}")
        if "\0" in value:
            raise InputError(f"{path}: must be a file name, got {short(value)}")
        return Path(value)
    raise TypeError(f"unsupported config type {_type_name(tp)} at {path}")  # programming error


def build(cls, data, path: str, source=None):
    """An instance of the dataclass ``cls`` from the mapping ``data`` found at key ``path``
    ("" for the top level); unknown keys and missing required ones are refused.

    ``source``: the file ``data`` was read from. An unknown key at its top level is most often
    a file of another kind (a catenary case given as a pantograph config), so that error
    names the file as well as the key, on one line."""
    where = path or "config"
    if not isinstance(data, dict):
        raise InputError(f"{where}: must be a mapping, got {short(data)}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls) if f.name != "source"}
    for key in data:
        if key not in names:
            options = ", ".join(sorted(names))
            where = f"{path}.{short(key, 40)}" if path else short(key, 40)
            if isinstance(key, str) and len(key) <= 40:
                where = f"{path}.{key}" if path else key
            where = f"{source}: {where}" if source is not None and not path else where
            raise InputError(f"{where}: unknown key (expected one of {options})")
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name == "source":
            continue
        key = f"{path}.{f.name}" if path else f.name
        if f.name not in data:
            if f.default is dataclasses.MISSING:
                raise InputError(f"{key}: missing")
            continue
        value = convert(hints[f.name], data[f.name], key)
        check = f.metadata.get("check")
        if check is not None and value is not None:
            problem = check(value)
            if problem:
                raise InputError(f"{key}: {problem}")
        kwargs[f.name] = value
    return cls(**kwargs)
