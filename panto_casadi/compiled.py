"""The system C compiler: every shared object of the project, and CasADi Functions compiled to
machine code (cached on disk).

:func:`shared_library` is the one compile step: the JIT-compiled time steppers below, the
export's ``libpanto_models.so``, the FMUs' binaries and the controller's library all go
through it (and :func:`program`, its twin for an executable: the controller's timing
driver). A missing compiler raises :class:`~panto_casadi.errors.CompilerMissing` (one line,
exit 2); a compilation that fails is a bug of the generated code and raises
:class:`~panto_casadi.errors.SolverError` (one line, exit 3).


The PAM's time step generates ~0.4 MB of C that takes gcc ~2 s to compile; the same pantograph
gives the same code, so the shared library is kept under a name made of the code's hash and
reused by later runs. The cache lives in ``$PANTO_CASADI_CACHE``, else
``$XDG_CACHE_HOME/panto_casadi``, else ``~/.cache/panto_casadi`` (a per-user temporary folder
when that cannot be created); deleting it is always safe.

A library in the cache is loaded, i.e. executed, so the cache is trusted only when it is a real
folder (not a link) owned by the user and writable by nobody else; otherwise (e.g. a
``/tmp/panto_casadi-<uid>`` created beforehand by another user) the run compiles into a private
temporary folder of its own. Beside each library its SHA-256 is recorded (``<lib>.sha256``) and
checked before every load: a library that does not match, or is not a regular file of the user,
is compiled again, never loaded.

A generated Function's library is found by the hash of its C code, so finding it costs the
symbolic build and the code generation that produce that code (the PAM's step: ~0.07 s of CPU
on every run). :func:`keyed_function` skips both on a warm run: it also records, under a hash
of everything the code is made from (the caller's inputs key, the compiler with its version
line, the machine's architecture, the flags and the CasADi version), which library that code
went into (``<name>_inputs_<hash>.txt``, one line,
the library's file name), and loads that library, still only if :func:`verified`, without
building the Function. Any change of the inputs gives another key: the Function is built and
its code looked up (and compiled if new) as before.
"""

from __future__ import annotations

import atexit
import functools
import hashlib
import os
import platform
import re
import shutil
import stat
import subprocess
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

import casadi as ca

from . import fileio
from .errors import COMPILER_MISSING, CompilerMissing, SolverError

#: Flags of a shared object: position-independent, optimized.
SO_FLAGS = ("-O2", "-fPIC", "-shared")


def compiler() -> str | None:
    """The system C compiler, or None."""
    return shutil.which("gcc") or shutil.which("cc")


@functools.cache
def toolchain(cc: str) -> str:
    """What of the compiler ``cc`` and the machine a cached library's key holds besides the
    compiler's path: its version line and the machine's architecture, so that a compiler
    upgraded in place or a cache shared between an x86-64 and an aarch64 machine compiles
    anew instead of reusing a library of the other."""
    try:
        version = subprocess.run([cc, "--version"], capture_output=True, text=True,
                                 timeout=30).stdout.splitlines()[:1]
    except (OSError, subprocess.SubprocessError):
        version = []
    return "\n".join([cc, *version, platform.machine()])


def require_compiler(what: str) -> str:
    """The system C compiler; :class:`CompilerMissing` ("<what>: no C compiler ...") if none."""
    cc = compiler()
    if cc is None:
        raise CompilerMissing(f"{what}: {COMPILER_MISSING}")
    return cc


def shared_library(c_files: Sequence[Path | str], target: Path | str,
                   flags: Sequence[str] = SO_FLAGS, include: Sequence[Path | str] = (),
                   ) -> Path:
    """Compile ``c_files`` into the shared library ``target``; returns ``target``.

    ``cc *flags -I<include>... *c_files -o target -lm``, written under a temporary name and
    renamed, so that no reader ever loads a half-written library. Raises
    :class:`CompilerMissing` when there is no compiler and :class:`SolverError` (the first
    line of the compiler's message) when the compilation fails.
    """
    return _compile(c_files, Path(target), flags, include)


def program(c_files: Sequence[Path | str], target: Path | str,
            flags: Sequence[str] = ("-O2",), include: Sequence[Path | str] = ()) -> Path:
    """Compile and link ``c_files`` into the executable ``target`` (a test or timing driver),
    the same compile step and errors as :func:`shared_library`; returns ``target``."""
    return _compile(c_files, Path(target), flags, include)


def _compile(c_files, target: Path, flags, include) -> Path:
    cc = require_compiler(target.name)
    with fileio.replacing(target, executable=True) as tmp:
        cmd = [cc, *flags, *(f"-I{d}" for d in include), *map(str, c_files), "-o", str(tmp),
               "-lm"]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            first = (r.stderr.strip().splitlines() or ["?"])[0]
            raise SolverError(f"compiling {target.name} failed: {first}")
    return target


def cache_dir() -> Path:
    """Where the libraries are cached (module docstring), before the ownership check."""
    env = os.environ.get("PANTO_CASADI_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "panto_casadi"


def _ours(path: Path, folder: bool) -> bool:
    """Is ``path`` a real folder (``folder``) or regular file, not a link, owned by this user
    and not writable by group or others?"""
    try:
        st = os.lstat(path)
    except OSError:
        return False
    kind = stat.S_ISDIR(st.st_mode) if folder else stat.S_ISREG(st.st_mode)
    return kind and st.st_uid == os.getuid() and not st.st_mode & (stat.S_IWGRP | stat.S_IWOTH)


_private: list[Path] = []


def _private_dir() -> Path:
    """A temporary folder of this process only (mode 0700), removed at exit."""
    if not (_private and _private[0].is_dir()):
        _private.clear()
        d = Path(tempfile.mkdtemp(prefix="panto_casadi-"))
        atexit.register(shutil.rmtree, d, True)
        _private.append(d)
    return _private[0]


def trusted_cache() -> Path:
    """The cache folder, created with mode 0700 when missing, if it can be trusted
    (:func:`_ours`); else the per-user temporary folder if that can; else a private one."""
    for cache in (cache_dir(), Path(tempfile.gettempdir()) / f"panto_casadi-{os.getuid()}"):
        try:
            cache.mkdir(mode=0o700, parents=True, exist_ok=True)
        except OSError:  # e.g. a read-only home
            continue
        if _ours(cache, folder=True):
            return cache
    return _private_dir()


def _digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def verified(lib: Path) -> bool:
    """Is ``lib`` a library this user compiled: a regular file of the user, not writable by
    others, whose SHA-256 is the one recorded beside it?"""
    record = lib.with_name(lib.name + ".sha256")
    if not (_ours(lib, folder=False) and _ours(record, folder=False)):
        return False
    try:
        return record.read_text().split()[0] == _digest(lib)
    except (OSError, IndexError, UnicodeDecodeError):
        return False


def record_digest(lib: Path) -> None:
    """Record the SHA-256 of a library just compiled, beside it (both writable by the user
    only, whatever the umask)."""
    os.chmod(lib, 0o755)
    fileio.write_text(lib.with_name(lib.name + ".sha256"), f"{_digest(lib)}  {lib.name}\n")
    os.chmod(lib.with_name(lib.name + ".sha256"), 0o644)


def cached_library(source: str, name: str, flags: tuple[str, ...] = ("-O2",)) -> Path:
    """The shared library of the C ``source``, compiled once by :func:`shared_library` into the
    trusted cache under ``name`` and the hash of source, compiler (:func:`toolchain`), flags
    and CasADi version, and loaded later only if :func:`verified` (the compiled interaction
    loop, every generated time step).

    Raises CompilerMissing if there is no C compiler, SolverError if the compilation fails.
    """
    cc = require_compiler(f"compiling {name}")
    key = hashlib.sha256("\n".join([source, toolchain(cc), *flags, ca.__version__]).encode()
                         ).hexdigest()
    cache = trusted_cache()
    lib = cache / f"{name}_{key[:24]}.so"
    if not verified(lib):  # missing, planted or damaged: compiled (again), never loaded as is
        # shared_library renames atomically: runs never load a partial one
        with tempfile.TemporaryDirectory(dir=cache) as tmp:
            # absolute: a source that includes itself (the interaction loop's per-build
            # passes) finds itself through __FILE__, which a relative cache would break
            c_file = Path(tmp).absolute() / f"{name}.c"
            c_file.write_text(source)
            shared_library([c_file], lib, flags=(*flags, "-fPIC", "-shared"))
        record_digest(lib)
    return lib


def function_library(f: ca.Function, flags: tuple[str, ...] = ("-O2",)) -> Path:
    """The cached shared library of ``f``'s generated C (symbol ``f.name()``), see
    :func:`cached_library`."""
    gen = ca.CodeGenerator(f"{f.name()}.c", {"with_header": False})
    gen.add(f)
    return cached_library(gen.dump(), f.name(), flags)


def compile_function(f: ca.Function, flags: tuple[str, ...] = ("-O2",)) -> ca.Function:
    """``f`` as an external Function loaded from a cached shared library.

    Raises CompilerMissing if there is no C compiler, SolverError if the compilation fails.
    """
    return ca.external(f.name(), str(function_library(f, flags)))


def _indexed(index: Path, name: str) -> Path | None:
    """The library an inputs index names, if the index is a regular file of this user naming a
    ``<name>_<hash>.so`` beside it that is :func:`verified`; else None."""
    if not _ours(index, folder=False):
        return None
    try:
        lib_name = index.read_text().strip()
    except (OSError, UnicodeDecodeError):
        return None
    if not re.fullmatch(re.escape(name) + r"_[0-9a-f]{24}\.so", lib_name):
        return None
    lib = index.with_name(lib_name)
    return lib if verified(lib) else None


def keyed_function(name: str, inputs_key: str, build: Callable[[], ca.Function],
                   flags: tuple[str, ...] = ("-O2",)) -> ca.Function:
    """The Function ``build()`` (named ``name``) as an external Function from the cache,
    without calling ``build`` when a library recorded for the same ``inputs_key``, compiler,
    flags and CasADi version is there and :func:`verified` (module docstring).

    ``inputs_key`` must determine ``build()``'s generated code entirely (the caller's numbers,
    options and a hash of the source that builds it). Otherwise ``build()`` runs and its
    library is found or compiled by :func:`function_library`, and recorded under the key.

    Raises CompilerMissing if there is no C compiler, SolverError if the compilation fails.
    """
    cc = require_compiler(f"compiling {name}")
    key = hashlib.sha256("\n".join([name, inputs_key, toolchain(cc), *flags,
                                    ca.__version__]).encode())
    index = trusted_cache() / f"{name}_inputs_{key.hexdigest()[:24]}.txt"
    lib = _indexed(index, name)
    if lib is None:
        f = build()
        if f.name() != name:
            raise ValueError(f"keyed_function: build() made {f.name()!r}, not {name!r}")
        lib = function_library(f, flags)
        if lib.parent == index.parent:  # the same trusted folder
            fileio.write_text(index, lib.name + "\n")
            os.chmod(index, 0o644)
    return ca.external(name, str(lib))
