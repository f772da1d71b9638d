"""Shared plumbing of the command-line entry points: argument parsing, one-line errors and exit
statuses, progress lines and bars. Library modules never print; only the commands do, through
this module."""

from __future__ import annotations

import argparse
import errno
import math
import os
import re
import select
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

from .errors import SIGNALS_RECEIVED, InputError, OutputError, SolverError, Terminated


class ArgumentParser(argparse.ArgumentParser):
    """argparse with the project's one-line errors: "error: argument --out: ..." and exit 2
    (the usage is in --help), and no abbreviated long options: argparse would take
    ``--speed 100`` for ``--speeds`` (or, once a second option shares the prefix, refuse
    what a script ran yesterday), so every option is spelled out."""

    def __init__(self, *args, **kwargs):
        kwargs["allow_abbrev"] = False
        super().__init__(*args, **kwargs)

    def error(self, message: str):
        self.exit(2, f"error: {message.splitlines()[0]} (see {self.prog} --help)\n")


def parser(prog: str, description: str,
           quiet_help: str = "no progress lines on stderr") -> argparse.ArgumentParser:
    """A command's parser with the arguments every command shares: CONFIG, --out, --quiet."""
    # Defaults are stated in each option's help text: several derive from the config.
    p = ArgumentParser(prog=prog, description=description,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("config", type=Path, help="pantograph config (YAML), e.g. configs/dsa150.yaml")
    p.add_argument("--out", type=out_folder, default=None,
                   help="output folder (default: results/<config name>/)")
    p.add_argument("--quiet", action="store_true", help=quiet_help)
    return p


def out_folder(text: str) -> Path:
    """The --out option's type: a folder name, not empty (an empty --out would write into the
    current folder)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must name a folder, got an empty string")
    if "\0" in text:
        raise argparse.ArgumentTypeError("must name a folder, got a NUL character")
    return Path(text)


def parse_values(text: str, option: str, what: str, unit: str, example: str) -> list[float]:
    """'1.0,1.18,1.4' -> [1.0, 1.18, 1.4] for a comma-separated option of distinct, finite,
    positive values; anything else -> InputError (one line naming the option)."""
    try:
        values = [float(p.strip()) for p in text.split(",")]
    except ValueError:
        raise InputError(f"{option}: expected comma-separated {what} in {unit}, e.g. {example}, "
                         f"got {text!r}") from None
    bad = [v for v in values if not (math.isfinite(v) and v > 0)]
    if bad:
        raise InputError(f"{option}: {what} must be finite and > 0 {unit}, got {bad[0]:g}")
    if len(set(values)) != len(values):
        raise InputError(f"{option}: repeated value in {text!r}")
    return values


_WHOLE = re.compile(r"^\s*[-+]?\d+\s*$")


def whole_number(text: str | None, option: str, low: int) -> int | None:
    """An option's text as a whole number >= ``low`` (None stays None), else InputError
    naming the option (the study's and optimizer's --workers, --samples, --seed, --budget)."""
    if text is None:
        return None
    if not _WHOLE.match(text):
        raise InputError(f"{option}: expected a whole number, got {text!r}")
    value = int(text)
    if value < low:
        raise InputError(f"{option}: must be >= {low}, got {value}")
    return value


#: Most speeds one sweep runs (each is a full pass along the line) [-].
MAX_SWEEP_SPEEDS = 200


def parse_speeds(text: str) -> tuple[list[float], bool]:
    """'250,300' -> ([250, 300], False); '80:320:20' -> ([80, 100, ..., 320], True)."""
    if ":" not in text:
        return parse_values(text, "--speeds", "speeds", "km/h", "250,300"), False
    parts = text.split(":")
    try:
        lo, hi, step = (float(v) for v in parts)
    except ValueError:
        raise InputError(f"--speeds: expected FROM:TO:STEP in km/h, e.g. 80:320:20, got "
                         f"{text!r}") from None
    if not (0 < lo <= hi < math.inf and 0 < step < math.inf):
        raise InputError(f"--speeds: need 0 < FROM <= TO and STEP > 0, got {text!r}")
    n = int(round((hi - lo) / step))
    if n + 1 > MAX_SWEEP_SPEEDS:
        raise InputError(f"--speeds: {text} is {n + 1} speeds, at most {MAX_SWEEP_SPEEDS} in a "
                         "sweep (is STEP in km/h?)")
    return [lo + i * step for i in range(n + 1) if lo + i * step <= hi + 1e-9], True


def default_out(cfg_path: Path, name: str | None = None) -> Path:
    return Path("results") / (name or Path(cfg_path).stem)


_received = SIGNALS_RECEIVED


def _on_signal(signum, _frame) -> None:
    _received.append(signum)
    raise Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


def check_interrupt() -> None:
    """Raise a pending SIGINT/SIGTERM again. A signal that arrives while IPOPT runs is turned
    by it into a failed solve ("NonIpopt_Exception_Thrown"); the commands call this after every
    solve so that it still ends the run as an interruption, not as a solver failure."""
    if _received:
        raise Terminated() if _received[-1] == signal.SIGTERM else KeyboardInterrupt()


def run(main: Callable[[list[str] | None], int], argv: list[str] | None = None) -> None:
    """Run ``main`` and turn every error into one line on stderr, never a traceback.

    Exit status: 0 success, 2 bad input (config, data, operating point, output folder), 3 a
    solver failure (or an internal error), 130 SIGINT (Ctrl-C), 143 SIGTERM, 141 the reader of
    stdout went away (``| head``: no message, as a SIGPIPE would end a C program).
    """
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, _on_signal)
        signal.signal(signal.SIGTERM, _on_signal)
    _received.clear()
    try:
        code = main(argv)
        check_interrupt()
        sys.stdout.flush()
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
    except (SolverError, OutputError) as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(3)
    except KeyboardInterrupt:
        print("interrupted (SIGINT)", file=sys.stderr)
        sys.exit(130)
    except Terminated:
        print("interrupted (SIGTERM)", file=sys.stderr)
        sys.exit(143)
    except Exception as e:  # a bug, or a CasADi error no check foresaw: still one line
        if isinstance(e, BrokenPipeError) and _stdout_closed():
            sys.exit(141)
        if _received:  # the handler's exception surfaced through C code as another error
            term = _received[-1] == signal.SIGTERM
            print(f"interrupted ({'SIGTERM' if term else 'SIGINT'})", file=sys.stderr)
            sys.exit(143 if term else 130)
        if isinstance(e, OSError) and e.errno in (errno.ENOSPC, errno.EDQUOT):
            print(f"error: no space left on device writing {e.filename or 'the outputs'}",
                  file=sys.stderr)
            sys.exit(3)
        msg = f"{type(e).__name__}: {e}".splitlines()[0]
        print(f"error: internal error, {msg}", file=sys.stderr)
        sys.exit(3)
    sys.exit(code or 0)


def _stdout_closed() -> bool:
    """True when stdout is a pipe whose reader has gone (``... | head``); stdout then points at
    /dev/null so that the interpreter's last flush does not fail again."""
    try:
        fd = sys.stdout.fileno()
        poller = select.poll()
        poller.register(fd, select.POLLOUT)
        if not any(ev & select.POLLERR for _, ev in poller.poll(0)):
            return False
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, fd)
        os.close(null)
        return True
    except (OSError, ValueError, AttributeError):
        return False


def entry_point(main: Callable[[list[str] | None], int]) -> Callable[[], None]:
    """The console-script function of a command's ``main`` (see pyproject's [project.scripts])."""
    return lambda: run(main)


class Progress:
    """Timestamped progress lines on stderr, so stdout stays the report."""

    def __init__(self, quiet: bool = False):
        self.quiet = quiet
        self.t0 = time.perf_counter()

    def __call__(self, msg: str) -> None:
        if not self.quiet:
            print(f"[{time.perf_counter() - self.t0:6.2f} s] {msg}", file=sys.stderr, flush=True)


class ProgressBar:
    """A text bar on stderr, redrawn in place on a terminal, one line per update otherwise."""

    def __init__(self, total: int, unit: str, width: int = 30, stream=None,
                 quiet: bool = False):
        self.total, self.unit, self.width, self.done = total, unit, width, 0
        self.stream = stream or sys.stderr
        self.quiet = quiet
        self.t0 = time.perf_counter()
        self.tty = getattr(self.stream, "isatty", lambda: False)()
        self._draw("")

    def _draw(self, note: str) -> None:
        if self.quiet:
            return
        n = int(self.width * self.done / max(self.total, 1))
        bar = "#" * n + "-" * (self.width - n)
        line = (f"[{bar}] {self.done}/{self.total} {self.unit}, "
                f"{time.perf_counter() - self.t0:6.1f} s{note}")
        end = "" if self.tty and self.done < self.total else "\n"
        self.stream.write(("\r" if self.tty else "") + line + end)
        self.stream.flush()

    def advance(self, note: str = "") -> None:
        """One more unit done; ``note`` is shown after the bar."""
        self.done += 1
        self._draw(f"  ({note})" if note else "")
