"""The console scripts (pyproject's [project.scripts]): each installs the SIGINT/SIGTERM
handling before it imports its command, so that Ctrl-C during the first half second (CasADi,
NumPy, SciPy and matplotlib loading) ends like any other interruption: one line, exit 130 (143
for SIGTERM), never a KeyboardInterrupt traceback.

This module imports nothing heavy: only the standard library and :mod:`panto_casadi.errors`.
"""

from __future__ import annotations

import ctypes
import importlib
import os
import signal
import sys

from .errors import SIGNALS_RECEIVED, Terminated


def _on_signal(signum, _frame) -> None:
    SIGNALS_RECEIVED.append(signum)
    raise Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


def _interrupted(term: bool) -> None:
    print(f"interrupted ({'SIGTERM' if term else 'SIGINT'})", file=sys.stderr)
    sys.exit(143 if term else 130)


def tune_for_small_matrices() -> None:
    """Process settings for a command whose linear algebra is small and sparse (identify):

    * one OpenBLAS thread (before NumPy loads): NumPy's BLAS otherwise starts a thread per
      core whose busy-wait after every multi-threaded call (a 20,001 x 4 least squares in the
      polish) takes a core from the solve and the figure worker; the same results to the bit,
      ~0.25 s less CPU for the dsa150 command;
    * glibc's malloc keeps freed memory instead of returning every large block to the system
      (MUMPS allocates and frees its factor storage in every IPOPT iteration): the page faults
      of the solve's ~0.1 s of system time go away. Other C libraries: nothing is changed.
    """
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    try:
        libc = ctypes.CDLL("libc.so.6")
        libc.mallopt(-3, 1 << 30)  # M_MMAP_THRESHOLD: blocks up to 1 GiB from the heap
        libc.mallopt(-1, 1 << 30)  # M_TRIM_THRESHOLD: keep up to 1 GiB of free heap
    except (OSError, AttributeError):
        pass


def launch(command: str) -> None:
    """Import ``panto_casadi.<command>`` and run its ``main`` through :func:`cli.run`, with the
    signal handlers in place from the first line."""
    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)
    try:
        module = importlib.import_module(f"panto_casadi.{command}")
        cli = importlib.import_module("panto_casadi.cli")
        cli.run(module.main)  # installs its own (equal) handlers and exits
    except KeyboardInterrupt:
        _interrupted(False)
    except Terminated:
        _interrupted(True)


def identify() -> None:
    tune_for_small_matrices()
    launch("identify")


def pam() -> None:
    launch("pam")


def export() -> None:
    launch("export")


def sweep() -> None:
    launch("sweep")


def study() -> None:
    launch("study")


def interaction() -> None:
    launch("interaction")


def control() -> None:
    launch("control")


def optimize() -> None:
    launch("optimize")
