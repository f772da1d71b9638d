"""Output folders as transactions: a run's files are published together or not at all.

A command writes into a staging folder ``DIR/.staging-<pid>/``; only when the run has succeeded
are its files moved into ``DIR`` together, with ``DIR/manifest.json`` (config path, SHA-256 of
the config and the data files it names, command line, time, status, file list per command).
So ``DIR`` always holds complete sets:

* a failed, interrupted or killed run publishes nothing: the previous good set stays as it was,
  and the failure is recorded in ``DIR/failure.json`` (command, config, time, status, message);
* a run of the same config replaces its own command's previous files (and leaves the other
  commands' files, e.g. ``export`` beside ``identify``); a run of a different config (another
  SHA-256) replaces the whole folder's set, so two pantographs are never mixed;
* one run at a time: ``DIR/.lock`` holds the writer's pid; a second run into the same folder is
  refused with one line while the first is alive, and a lock or staging folder left by a dead
  process is taken over.

Bad input (exit 2) writes nothing at all; only solver failures and interruptions leave
``failure.json``.

The folder trusts nothing it finds there: a manifest that lists anything but plain relative
names inside ``DIR`` (``../victim.txt``, an absolute path) is refused before any work, and so
is ``DIR`` itself when it is a symbolic link, or a symbolic link anywhere inside ``DIR`` (its
files are replaced, never written through a link). SIGINT and SIGTERM are deferred while the
set is moved into place and honoured right after (exit 130/143, the set complete). A full
disk is one line naming the file, exit 3, with the lock released.
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import signal
import stat
import sys
import threading
import time
from pathlib import Path

from . import fileio, reading
from .errors import SIGNALS_RECEIVED, InputError, OutputError

MANIFEST = "manifest.json"
FAILURE = "failure.json"
LOCK = ".lock"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except (OverflowError, ValueError, OSError):  # a lock holding a pid no process can have
        return False
    return True


def plain_relative(name) -> bool:
    """Is ``name`` a relative path of plain names inside a folder ('a.csv', 'c/x.c'), never
    absolute, never '..', '.', empty or with a backslash or control character?"""
    if not isinstance(name, str) or not name or name.startswith("/") or "\\" in name:
        return False
    parts = name.split("/")
    return all(p not in ("", ".", "..") and not any(ord(c) < 32 for c in p) for p in parts)


def _symlink_inside(out: Path) -> Path | None:
    """The first symbolic link found inside ``out`` (not following any), or None."""
    for root, dirs, files in os.walk(out, followlinks=False):
        for name in dirs + files:
            p = Path(root, name)
            if p.is_symlink():
                return p
    return None


def _no_space(e: OSError) -> bool:
    return e.errno in (errno.ENOSPC, errno.EDQUOT)


def _disk_error(e: OSError, path: Path) -> OutputError:
    what = "no space left on device" if _no_space(e) else (e.strerror or str(e))
    return OutputError(f"{what} writing {path}")


@contextlib.contextmanager
def _signals_deferred():
    """SIGINT and SIGTERM held back while the set is moved into place; a signal that arrived
    meanwhile is handed to the command's own handler when the block ends (which then ends the
    run: 130/143). Done with Python handlers, not a signal mask: the mask is per thread, and a
    library's worker thread (OpenBLAS) would take the signal for the whole process."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []

    def defer(signum, _frame):
        pending.append(signum)

    sigs = (signal.SIGINT, signal.SIGTERM)
    old = {s: signal.signal(s, defer) for s in sigs}
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
        if pending:
            s = pending[-1]
            if callable(old[s]):
                old[s](s, None)  # the command's handler: raises KeyboardInterrupt/Terminated
            elif old[s] != signal.SIG_IGN:
                signal.raise_signal(s)


def _sha256(paths: list[Path]) -> str | None:
    """SHA-256 of the run's inputs: the config file, then the data files it names."""
    return reading.sha256_of(paths)


def _read_json(path: Path) -> dict:
    """A manifest or failure record, {} when it is missing, unreadable or not a mapping."""
    if path.is_symlink():
        return {}
    try:
        data = reading.read_json(path)
    except InputError:
        return {}
    return data if isinstance(data, dict) else {}


def _manifest_problem(manifest: dict) -> str | None:
    """Why a manifest found in DIR cannot be trusted, or None."""
    runs = manifest.get("runs", {})
    if not isinstance(runs, dict):
        return "its 'runs' is not a mapping"
    for command, run in runs.items():
        files = run.get("files", []) if isinstance(run, dict) else None
        if not isinstance(files, list):
            return f"its run {reading.short(command, 30)} has no list of files"
        for name in files:
            if not plain_relative(name):
                return f"it lists {reading.short(name, 60)}, not a plain name inside the folder"
    return None


class RunFolder:
    """The output folder of one run (module docstring). Use as a context manager::

        with RunFolder(out, "identify", cfg.source, data=(csv,)) as run:
            ...write into run.dir...
            run.commit()           # or run.fail(message) for a solver failure
    """

    def __init__(self, out: Path, command: str, config: Path | None = None,
                 argv: list[str] | None = None, data: tuple[Path, ...] = (),
                 inputs: tuple[Path, ...] = ()):
        self.out = Path(out)
        self.command = command
        self.config = Path(config) if config is not None else None
        # The folder belongs to a config and the data it names; other files a command reads
        # (a catenary case) are recorded with its run but do not make the folder another's.
        self.inputs = ([self.config] if self.config else []) + [Path(d) for d in data]
        self.extra = [Path(d) for d in inputs]
        self.argv = list(sys.argv if argv is None else argv)
        self.pid = os.getpid()
        self.dir = self.out / f".staging-{self.pid}"
        self.done = False
        self._created: list[Path] = []
        self._locked = False

    # ------------------------------------------------------------------ opening and closing

    def __enter__(self) -> RunFolder:
        self.open()
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        # the staged files go first: on a full disk that frees the room failure.json needs
        shutil.rmtree(self.dir, ignore_errors=True)
        try:
            if exc is not None and not self.done and not isinstance(exc, InputError):
                if isinstance(exc, Exception) and not SIGNALS_RECEIVED:
                    self.fail(f"{exc_type.__name__}: {exc}")
                else:  # KeyboardInterrupt (SIGINT), Terminated (SIGTERM), or either
                    # surfacing through C code as another error
                    sig = {2: "SIGINT", 15: "SIGTERM"}.get(
                        SIGNALS_RECEIVED[-1] if SIGNALS_RECEIVED else 0,
                        "SIGINT" if isinstance(exc, KeyboardInterrupt) else exc_type.__name__)
                    self.fail(f"interrupted ({sig})", status="interrupted")
        finally:
            self.close()

    def open(self) -> None:
        """Check that DIR is a usable folder, take the lock, create the staging folder."""
        out = self.out
        if out.is_symlink():  # DIR itself: its files would land in the link's target
            raise InputError(f"--out {out}: is a symbolic link (to {os.readlink(out)}); the "
                             "output folder is never reached through a link: give the real "
                             "folder or another --out")
        if out.exists() and not out.is_dir():
            raise InputError(f"--out {out}: is a file, not a folder")
        if out.is_dir():
            link = _symlink_inside(out)
            if link is not None:
                raise InputError(f"--out {out}: {link} is a symbolic link; the output folder's "
                                 "files are replaced, never written through a link: remove it "
                                 "or choose another --out")
            problem = _manifest_problem(_read_json(out / MANIFEST))
            if problem:
                raise InputError(f"--out {out}: {out / MANIFEST} cannot be trusted ({problem}); "
                                 "remove it or choose another --out")
        missing = []
        p = out
        while not p.exists():
            missing.append(p)
            p = p.parent
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            if _no_space(e):
                raise _disk_error(e, out) from None
            raise InputError(f"--out {out}: cannot create the folder ({e.strerror})") from None
        self._created = missing
        self._lock()
        for old in out.glob(".staging-*"):
            pid = old.name.rsplit("-", 1)[-1]
            if pid.isdigit() and not _alive(int(pid)):
                shutil.rmtree(old, ignore_errors=True)
        try:
            self.dir.mkdir()
        except OSError as e:
            self.close()
            if _no_space(e):
                raise _disk_error(e, self.dir) from None
            raise InputError(f"--out {out}: cannot write there ({e.strerror})") from None

    def _lock(self) -> None:
        lock = self.out / LOCK
        for _ in range(2):
            try:
                fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY | os.O_NOFOLLOW, 0o644)
            except FileExistsError:
                try:
                    pid = int(reading.read_text(lock, limit=4096).split()[0])
                except (InputError, ValueError, IndexError):
                    pid = -1
                if 0 < pid != self.pid and _alive(pid):
                    raise InputError(f"--out {self.out}: another run (pid {pid}) is writing "
                                     "there; wait for it to finish or choose another --out"
                                     ) from None
                with contextlib.suppress(OSError):
                    lock.unlink()  # left by a process that died: take it over
                continue
            except OSError as e:
                self._remove_created()
                if _no_space(e):
                    raise _disk_error(e, lock) from None
                raise InputError(f"--out {self.out}: cannot write there ({e.strerror})"
                                 ) from None
            self._locked = True  # from here on close() removes it, whatever happens
            try:
                os.write(fd, f"{self.pid} {self.command}\n".encode())
            except OSError as e:
                self.close()
                raise _disk_error(e, lock) from None
            finally:
                os.close(fd)
            return
        raise InputError(f"--out {self.out}: cannot take the lock {lock}")

    def close(self) -> None:
        """Remove the staging folder and the lock; remove DIR itself if this run created it
        and left nothing in it."""
        shutil.rmtree(self.dir, ignore_errors=True)
        if self._locked:
            with contextlib.suppress(OSError):
                (self.out / LOCK).unlink()
            self._locked = False
        self._remove_created()

    def _remove_created(self) -> None:
        for p in self._created:  # deepest first
            with contextlib.suppress(OSError):
                p.rmdir()  # only if empty
        self._created = []

    # ------------------------------------------------------------------ outcome

    def _record(self, status: str) -> dict:
        return {"command": self.command, "argv": self.argv,
                "config": str(self.config) if self.config else None,
                "config_sha256": _sha256(self.inputs),
                **({"inputs": {str(p): _sha256([p]) for p in self.extra}} if self.extra else {}),
                "time": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "status": status}

    def commit(self) -> list[str]:
        """Publish the staged files as this command's set; returns their relative paths."""
        try:
            with _signals_deferred():
                return self._publish()
        except OSError as e:
            raise _disk_error(e, Path(e.filename) if e.filename else self.out) from None

    def _publish(self) -> list[str]:
        out, stage = self.out, self.dir
        new = sorted(p.relative_to(stage).as_posix() for p in stage.rglob("*") if p.is_file())
        old_manifest = _read_json(out / MANIFEST)
        record = self._record("ok")
        same_config = old_manifest.get("config_sha256") == record["config_sha256"]
        runs = dict(old_manifest.get("runs", {})) if same_config else {}
        replaced = set()
        if _manifest_problem(old_manifest):  # changed since open(): trust none of it
            old_manifest, runs, same_config = {}, {}, False
        for run in ([runs.get(self.command, {})] if same_config
                    else old_manifest.get("runs", {}).values()):
            replaced.update(run.get("files", []) if isinstance(run, dict) else [])
        replaced = {name for name in replaced if plain_relative(name)}
        trash = out / f".trash-{self.pid}"
        trash.mkdir(exist_ok=True)
        try:
            # File by file, so that a folder two commands write into (c/ of export and
            # control) keeps the other command's files.
            for name in new:
                target = out / name
                self._real_folders(target.parent, trash)
                if target.is_symlink() or target.is_dir():  # replaced, never followed
                    os.replace(target, trash / name.replace("/", "_"))
                os.replace(stage / name, target)
            for name in sorted(replaced - set(new)):
                target = out / name
                if any(p.is_symlink() for p in _parents_inside(out, target.parent)):
                    continue  # never through a link (refused at open; planted since)
                if target.is_file() or target.is_symlink():
                    dest = trash / name
                    dest.parent.mkdir(parents=True, exist_ok=True)
                    os.replace(target, dest)
                    if target.parent != out:
                        with contextlib.suppress(OSError):
                            target.parent.rmdir()  # only if that left it empty
            failure = _read_json(out / FAILURE)
            if failure and (failure.get("command") == self.command or not same_config):
                (out / FAILURE).unlink()
            runs[self.command] = {**record, "files": new}
            fileio.write_json(out / MANIFEST, {"config": record["config"],
                                              "config_sha256": record["config_sha256"],
                                              "runs": runs})
        finally:
            shutil.rmtree(trash, ignore_errors=True)
        self.done = True
        return new

    def _real_folders(self, folder: Path, trash: Path) -> None:
        """Create ``folder`` inside DIR, every level a real folder: a symbolic link planted
        on the way since open() is moved aside, not followed."""
        for p in _parents_inside(self.out, folder):
            st = p.lstat() if os.path.lexists(p) else None
            if st is not None and stat.S_ISLNK(st.st_mode):
                os.replace(p, trash / f"link-{p.name}")
                st = None
            if st is None:
                p.mkdir()
            elif not stat.S_ISDIR(st.st_mode):
                os.replace(p, trash / f"file-{p.name}")
                p.mkdir()

    def fail(self, message: str, status: str = "failed", detail: dict | None = None) -> None:
        """Record a failed or interrupted run in DIR/failure.json; publish nothing else."""
        with contextlib.suppress(OSError):
            fileio.write_json(self.out / FAILURE, {**self._record(status), "message": message,
                                                  **(detail or {})})
        self._created = []  # DIR now holds the record: keep it
        self.done = True


def _parents_inside(out: Path, folder: Path) -> list[Path]:
    """The folders from just inside ``out`` down to ``folder`` (empty when it is ``out``)."""
    rel = folder.relative_to(out)
    return [out.joinpath(*rel.parts[:i + 1]) for i in range(len(rel.parts))]
