"""Where a study's tasks run: the local process pool, or a Dask distributed cluster.

An engine maps a picklable top-level task over argument tuples and yields ``(i, result)`` in
completion order; a task whose worker process died on every attempt yields
:class:`~panto_casadi.pool.WorkerLost` instead of a result, and the others go on. Both engines
retry a task whose worker died (3 attempts in all: the pool's ``MAX_ATTEMPTS``, Dask's
``distributed.scheduler.allowed-failures``), and neither runs a task that already returned.

Each task carries everything it needs (a variant's config mapping, or a Config object), so a
worker needs no file of the user's, only the installed package. A worker compiles the PAM's time
step through its own machine's compile cache (:mod:`panto_casadi.compiled`), which is safe to
share between the processes of one machine.
"""

from __future__ import annotations

import contextlib
import importlib.util
import re
from collections.abc import Callable, Iterator, Sequence

from .. import pool
from ..errors import InputError
from ..pool import WorkerLost

INSTALL_HINT = "pip install 'panto_casadi[cluster]' (dask[distributed])"
#: Seconds to wait for the scheduler to answer and for a first worker to join it.
CONNECT_TIMEOUT_S = 10.0


class LocalEngine:
    """The local process pool (:mod:`panto_casadi.pool`): ``workers`` processes (None: all
    cores, 1: in this process)."""

    def __init__(self, workers: int | None = None):
        self.workers = workers

    def describe(self, n_tasks: int) -> str:
        return f"{pool.workers_for(n_tasks, self.workers)} local workers"

    def imap(self, task: Callable, args: Sequence[tuple]) -> Iterator[tuple[int, object]]:
        return pool.imap_unordered(task, args, self.workers)

    def close(self) -> None:
        pass


def distributed_available() -> bool:
    """Is dask.distributed installed (the ``cluster`` extra)?"""
    return importlib.util.find_spec("distributed") is not None


#: A scheduler address: SCHEME://HOST:PORT (or HOST:PORT, tcp), the schemes Dask serves.
_ADDRESS = re.compile(r"^(?:(?:tcp|tls|ucx|ws|wss)://)?(?:[A-Za-z0-9.-]+|\[[0-9A-Fa-f:.]+\])"
                      r":[0-9]{1,5}/?$")


def check_address(address: str) -> None:
    """A --scheduler address of the form tcp://HOST:PORT, else InputError (before connecting:
    a malformed one would only time out, after 20 s, inside Dask)."""
    m = _ADDRESS.match(address)
    port = int(address.rstrip("/").rsplit(":", 1)[-1]) if m else 0
    if not m or not 0 < port < 65536:
        shown = address if len(address) <= 60 else address[:57] + "..."
        raise InputError(f"--scheduler: expected an address like tcp://10.0.0.5:8786, got "
                         f"{shown!r}")


class DaskEngine:
    """A Dask distributed cluster, through the scheduler at ``address`` (``tcp://HOST:PORT``).

    Start the workers with one thread each (``dask worker ADDRESS --nworkers N --nthreads 1``):
    a variant is single-threaded CasADi and IPOPT code that holds the GIL.
    """

    def __init__(self, address: str, timeout: float | None = None):
        if not distributed_available():
            raise InputError(f"--scheduler: needs dask.distributed, which is not installed; "
                             f"{INSTALL_HINT}")
        check_address(address)
        from distributed import Client

        self.address = address
        timeout = CONNECT_TIMEOUT_S if timeout is None else timeout
        try:
            self.client = Client(address, timeout=timeout, set_as_default=False)
        except Exception as e:
            raise InputError(f"--scheduler {address}: cannot connect ({_line(e)})") from None
        try:
            self.client.wait_for_workers(1, timeout=timeout)
            # The tasks are the pipeline layer's functions (pipeline.run_variant, the
            # optimizer's evaluations): every worker must be able to import the pipeline and
            # what it needs (CasADi, SciPy). A name in a string: nothing is imported here.
            self.client.run(exec, "import panto_casadi.pipeline")
        except Exception as e:
            self.close()
            what = ("no worker joined" if isinstance(e, TimeoutError)
                    else f"a worker cannot import panto_casadi ({_line(e)}); install the "
                         "project on every worker")
            raise InputError(f"--scheduler {address}: {what}") from None

    def n_workers(self) -> int:
        return len(self.client.scheduler_info().get("workers", {}))

    def describe(self, n_tasks: int) -> str:
        return f"{self.n_workers()} Dask workers at {self.address}"

    def imap(self, task: Callable, args: Sequence[tuple]) -> Iterator[tuple[int, object]]:
        from distributed import KilledWorker, as_completed

        futures = {self.client.submit(task, *a, pure=False): i for i, a in enumerate(args)}
        try:
            for fut in as_completed(futures, loop=self.client.loop):
                i = futures.pop(fut)
                try:
                    result = fut.result()
                except KilledWorker as e:
                    result = WorkerLost(f"the worker process died on each attempt ({_line(e)})")
                fut.release()
                yield i, result
        finally:
            if futures:
                with contextlib.suppress(Exception):
                    self.client.cancel(list(futures))

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.client.close()


def _line(e: BaseException) -> str:
    return (f"{type(e).__name__}: {e}".splitlines() or ["?"])[0]


def engine_for(scheduler: str | None, workers: int | None):
    """The engine of a command's --scheduler and --workers options."""
    return DaskEngine(scheduler) if scheduler else LocalEngine(workers)
