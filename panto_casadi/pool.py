"""A local process pool that runs independent units of work (heights, study variants).

Each worker is a long-lived process that takes one task at a time over its own pipe, so the
pool always knows which task a worker holds: a worker that dies (killed, out of memory) takes
only that task with it, and the task runs again on a fresh worker, up to ``max_attempts`` in
all (a task that kills every worker it meets is then given up as :class:`WorkerLost`, as
Dask's ``allowed-failures`` does). The other tasks never notice.

The workers use the "spawn" start method: CasADi and the BLAS under NumPy start threads, and a
forked child of a threaded process can deadlock; spawn starts clean interpreters, so the task
must be a picklable top-level function. Workers ignore SIGINT (Ctrl-C reaches the whole
process group), from their first instruction on (they start with it blocked, so not even
their start-up prints a traceback): the parent decides, and stops them when it ends, however
it ends.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from multiprocessing import resource_tracker
from multiprocessing.connection import wait

#: Runs of one task on workers that died before it is given up.
MAX_ATTEMPTS = 3


class WorkerLost(Exception):
    """The worker process running a task died, every time it was tried."""


def workers_for(n_tasks: int, workers: int | None) -> int:
    """Processes to use: ``workers`` (None: all cores), never more than the tasks."""
    return max(1, min(workers or os.cpu_count() or 1, n_tasks))


def _serve(conn) -> None:
    """A worker's loop: (i, task, args) in, (i, ok, value) out, until None or EOF."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):  # blocked since the start (_sigint_blocked)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        i, task, args = msg
        try:
            out = (i, True, task(*args))
        except Exception as e:  # sent back and raised in the parent
            out = (i, False, e)
        try:
            conn.send(out)
        except Exception as e:  # an unpicklable result or exception
            conn.send((i, False, RuntimeError(f"{type(e).__name__}: {e}")))


def _died(proc) -> str:
    proc.join(timeout=1)
    code = proc.exitcode
    if code is not None and code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exited with status {code}"


@contextlib.contextmanager
def _sigint_blocked():
    """SIGINT blocked in this thread meanwhile. A process started inside inherits the blocked
    signal across fork and exec, so a Ctrl-C during its start-up (the interpreter and the
    imports, about a second, before :func:`_serve` can ignore it) cannot print a traceback
    from it; here it is only held back, and delivered (to the parent's handler) on leaving."""
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    # Started first: starting it inside would unblock SIGINT here (resource_tracker blocks
    # and then unblocks SIGINT and SIGTERM around its own start), before the worker starts.
    resource_tracker.ensure_running()
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


class _Worker:
    def __init__(self, ctx):
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_serve, args=(child,), daemon=True)
        with _sigint_blocked():
            self.proc.start()
        child.close()
        self.task: int | None = None

    def stop(self) -> None:
        with contextlib.suppress(OSError, ValueError):
            self.conn.send(None)
        self.proc.join(timeout=2)
        if self.proc.is_alive():
            self.proc.terminate()
            self.proc.join(timeout=2)
        self.conn.close()


def imap_unordered(task: Callable, args: Sequence[tuple], workers: int | None = None,
                   max_attempts: int = MAX_ATTEMPTS) -> Iterator[tuple[int, object]]:
    """Yield ``(i, task(*args[i]))`` as each task completes, on ``workers_for`` processes
    (1: in this process, in order).

    A task whose worker died ``max_attempts`` times yields ``(i, WorkerLost(...))``. An
    exception raised by a task propagates (the pool is stopped). Close the generator (or
    exhaust it) to stop the workers; ``contextlib.closing`` does both.
    """
    n = workers_for(len(args), workers)
    if n <= 1:
        for i, a in enumerate(args):
            yield i, task(*a)
        return
    ctx = multiprocessing.get_context("spawn")
    pending = deque(range(len(args)))
    attempts = [0] * len(args)
    pool: list[_Worker] = []
    try:
        while pending or any(w.task is not None for w in pool):
            busy = sum(w.task is not None for w in pool)
            while len(pool) < min(n, busy + len(pending)):
                pool.append(_Worker(ctx))
            for w in pool:
                if w.task is None and pending:
                    w.task = pending.popleft()
                    w.conn.send((w.task, task, args[w.task]))
            running = [w for w in pool if w.task is not None]
            ready = set(wait([w.conn for w in running] + [w.proc.sentinel for w in running]))
            for w in running:
                got = dead = False
                if w.conn in ready or w.proc.sentinel in ready:
                    try:
                        if w.conn.poll():
                            msg, got = w.conn.recv(), True
                    except (EOFError, OSError):  # the pipe closed: the process is gone
                        dead = True
                if got:
                    i, ok, value = msg
                    w.task = None
                    if not ok:
                        raise value
                    yield i, value
                elif dead or w.proc.sentinel in ready:  # died holding its task
                    i, w.task = w.task, None
                    why = _died(w.proc)
                    w.conn.close()
                    pool.remove(w)
                    attempts[i] += 1
                    if attempts[i] < max_attempts:
                        pending.appendleft(i)
                    else:
                        yield i, WorkerLost(f"the worker process died ({why}) on each of "
                                            f"{attempts[i]} attempts")
    finally:
        for w in pool:
            w.stop()


def run_all(task: Callable, args: Sequence[tuple], workers: int | None = None,
            on_done: Callable[[int, object], None] | None = None,
            on_crash: Callable[[int, Exception], object] | None = None) -> list:
    """[task(*a) for a in args] in their order, on ``workers_for`` processes (1: here).

    ``on_done(i, result)`` is called as each completes (completion order). A task whose worker
    process died on every attempt (e.g. out of memory) gives ``on_crash(i, error)`` as its
    result; without ``on_crash`` the error propagates.
    """
    results: dict[int, object] = {}
    with contextlib.closing(imap_unordered(task, args, workers)) as it:
        for i, r in it:
            if isinstance(r, WorkerLost):
                if on_crash is None:
                    raise r
                r = on_crash(i, r)
            results[i] = r
            if on_done:
                on_done(i, r)
    return [results[i] for i in range(len(args))]
