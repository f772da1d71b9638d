"""Atomic output: every file is written under a temporary name and renamed into place, so a
reader never sees a half-written file and a failed run never leaves one behind."""

from __future__ import annotations

import contextlib
import csv
import errno
import io
import json
import math
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from . import reading
from .errors import OutputError


def read_text(path: Path, what: str | None = None) -> str:
    """A UTF-8 data file (a measured record, an FRF) through the reading layer
    (:func:`panto_casadi.reading.read_text`): regular files only, at most
    ``reading.MAX_DATA_BYTES``; every problem a one-line InputError naming the file (and
    ``what`` names it in the config, e.g. "measurement.csv")."""
    return reading.read_text(path, what, limit=reading.MAX_DATA_BYTES)


_UMASK = os.umask(0)
os.umask(_UMASK)


@contextlib.contextmanager
def replacing(path: Path, executable: bool = False):
    """Yield a temporary path beside ``path`` for a writer (ours, a compiler, Function.save);
    on success it becomes ``path`` by an atomic rename, on failure it is removed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as e:
        if e.errno in (errno.ENOSPC, errno.EDQUOT):
            raise OutputError(f"no space left on device writing {path}") from None
        raise
    os.close(fd)
    try:
        yield Path(tmp)
        # mkstemp's 0600 would make reports private
        os.chmod(tmp, (0o777 if executable else 0o666) & ~_UMASK)
        os.replace(tmp, path)
    except OSError as e:
        if e.errno in (errno.ENOSPC, errno.EDQUOT):
            raise OutputError(f"no space left on device writing {path}") from None
        raise
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _atomic_bytes(path: Path, data: bytes) -> None:
    with replacing(path) as tmp:
        tmp.write_bytes(data)


def write_text(path: Path, text: str) -> None:
    _atomic_bytes(path, text.encode())


def write_json(path: Path, obj) -> None:
    write_text(path, json.dumps(obj, indent=2, sort_keys=False) + "\n")


def write_csv(path: Path, header: Sequence[str], columns: Sequence[np.ndarray]) -> None:
    """Write equally long columns as CSV with full float precision (each value's shortest
    repr, as ``repr(float(x))``)."""
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(header)
    # One %-format per row over Python floats: the same text as csv.writer over repr strings
    # (a float's repr has no comma or quote), ~1.5x faster (20,001 rows x 4: 0.08 s).
    lists = [np.asarray(c, dtype=float).ravel().tolist() for c in columns]
    row = ",".join(["%r"] * len(lists)) + "\n"
    buf.write("".join([row % r for r in zip(*lists)]))
    write_text(path, buf.getvalue())


def save_figure(fig, path: Path, dpi: int = 120) -> None:
    """Save a matplotlib figure atomically as PNG, as laid out by its maker (no
    bbox_inches="tight": that draws the figure twice, once to measure it)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    _atomic_bytes(path, buf.getvalue())


def write_rows(path: Path, header: Sequence[str], rows: Sequence[dict]) -> None:
    """Write dict rows as CSV: floats at full precision, empty cells for NaN and None."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for r in rows:
        cells = []
        for c in header:
            v = r.get(c)
            if isinstance(v, float):
                cells.append("" if math.isnan(v) else repr(v))
            else:
                cells.append("" if v is None else str(v))
        w.writerow(cells)
    write_text(path, buf.getvalue())
