"""Running a study: its variants through a task, on an engine, journaled.

:func:`execute` is the engine-neutral core the height sweep shares: independent tasks, results
in design order, a dead worker's task turned into a failed row (never a lost study), and, with
a journal, every result made durable as it arrives and taken from there on the next run.
:func:`run_study` runs a design's variants through the task it is given: the whole chain is a
layer above (:func:`panto_casadi.pipeline.run_variant`, handed down by
:func:`panto_casadi.pipeline.run_study`), so this layer never imports the pipeline.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from .. import config as config_mod
from ..pool import WorkerLost
from .design import Design, fingerprint, variant
from .journal import Journal

#: The identified PRM parameters, the outputs of a study.
PARAMS = ("m_a", "K_c", "D_c", "F_c")
#: A variant's result fields, in the order of study.csv (after the variant and its keys).
FIELDS = (*PARAMS, "nrmse", "status", "wall_s", "message")


def failed_row(message: str, fields: Sequence[str] = FIELDS) -> dict:
    row = {f: math.nan for f in fields}
    row.update(status="failed", message=message)
    return row


def execute(task: Callable, args: Sequence[tuple], engine,
            on_crash: Callable[[int, Exception], dict],
            on_done: Callable[[int, dict], None] | None = None,
            keys: Sequence[str] | None = None, journal: Journal | None = None,
            values: Sequence[dict] | None = None,
            on_start: Callable[[int, int], None] | None = None,
            check: Callable[[], None] | None = None) -> tuple[list[dict], int]:
    """``[task(*a) for a in args]`` on ``engine``, in order; returns (results, resumed).

    A task whose worker died on every attempt gets ``on_crash(i, error)``. With ``keys`` (one
    per task; equal keys are computed once) and a ``journal``, results already journaled are
    taken from it (``resumed`` counts them) and each new one is journaled, with ``values[i]``,
    before ``on_done(i, result)`` is called; an ``on_crash`` result is not journaled, so the
    next run tries that task again. ``on_start(resumed, to_run)`` comes first.
    ``check()`` is called on each result before it is journaled: the command's
    ``cli.check_interrupt``, since a Ctrl-C inside IPOPT (a task run in this process) comes
    back as a failed solve, which must not be journaled as the variant's result.
    """
    n = len(args)
    results: list[dict | None] = [None] * n
    done = journal.read() if (journal is not None and keys is not None) else {}
    resumed = 0
    todo: list[int] = []
    first: dict[str, int] = {}
    for i in range(n):
        k = keys[i] if keys is not None else None
        if k is not None and k in done:
            results[i] = done[k]["row"]
            resumed += 1
        elif k is None or first.setdefault(k, i) == i:
            todo.append(i)
    twins = {}  # variants equal to an earlier one share its run
    if keys is not None:
        for i in range(n):
            if results[i] is None and first.get(keys[i], i) != i:
                twins.setdefault(first[keys[i]], []).append(i)
    if on_start:
        on_start(resumed, n - resumed)
    with contextlib.closing(engine.imap(task, [args[i] for i in todo])) as stream:
        for j, out in stream:
            i = todo[j]
            if check:
                check()
            lost = isinstance(out, WorkerLost)
            row = on_crash(i, out) if lost else out
            # A variant whose workers died is not journaled: the next run tries it again.
            if journal is not None and keys is not None and not lost:
                journal.append(keys[i], i, values[i] if values else {}, row)
            for t in (i, *twins.get(i, ())):
                results[t] = row
                if on_done:
                    on_done(t, row)
    return results, resumed


@dataclass(frozen=True)
class StudyRun:
    """A study's rows (design order) and how they were obtained."""

    design: Design
    rows: list[dict]
    """Per variant: ``variant`` (its index), its keys' values, then the ``FIELDS``."""
    resumed: int
    """Variants taken from the journal, not run."""
    wall_s: float
    """Wall time of this run [s]."""


def variant_configs(data: dict, design: Design, cfg=None) -> list[dict]:
    """Every variant's config mapping (what its task receives)."""
    return [variant(data, design, i, cfg) for i in range(len(design))]


#: A study's unit of work: ``task(config_mapping, jit) -> row`` with the ``FIELDS``, never
#: raising for a problem of the variant; a picklable top-level function.
Task = Callable[..., dict]


def run_study(task: Task, data: dict, design: Design, engine, journal: Journal | None = None,
              on_done: Callable[[int, dict], None] | None = None, jit: bool | None = None,
              cfg=None, on_start: Callable[[int, int], None] | None = None,
              check: Callable[[], None] | None = None) -> StudyRun:
    """Run ``task`` on every variant of ``design`` around the config mapping ``data`` (its
    ``name`` set; ``cfg`` its Config, for lists left at their defaults) on ``engine``.
    Variants already in the journal are not run again; ``on_start(resumed, to_run)`` is
    called once that is known, ``on_done(i, row)`` as each new row arrives (journaled first,
    when a journal is given); ``check()`` before each is journaled (see :func:`execute`)."""
    t0 = time.perf_counter()
    configs = variant_configs(data, design, cfg)
    vals = [design.values(i) for i in range(len(design))]

    def crashed(_i: int, e: Exception) -> dict:
        return failed_row(f"worker failed: {e}")

    def row_of(i: int, res: dict) -> dict:
        return {"variant": i, **vals[i], **{f: res.get(f) for f in FIELDS}}

    results, resumed = execute(
        task, [(c, jit) for c in configs], engine, crashed,
        on_done=(lambda i, r: on_done(i, row_of(i, r))) if on_done else None,
        keys=[fingerprint(config_mod.computed(c)) for c in configs], journal=journal,
        values=vals,
        on_start=on_start, check=check)
    rows = [row_of(i, r) for i, r in enumerate(results)]
    return StudyRun(design=design, rows=rows, resumed=resumed, wall_s=time.perf_counter() - t0)
