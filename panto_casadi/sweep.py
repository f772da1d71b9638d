"""``python -m panto_casadi.sweep CONFIG --heights ...``: the identified PRM over working heights.

At each height H of the M5 centre the pantograph works at the lower-arm angle alpha1_H with
y5(alpha1_H) = H. The config's laws are moved there as in the paper, where the contact begins
4 deg below the 36 deg operating angle:

* the contact law is shifted in angle by delta = alpha1_H - alpha1_0 (alpha1_0: the config's own
  steady state), so the contact begins the same angle below alpha1_H and gives the same static
  contact force F_y0 there;
* the raising torque keeps its slope and is shifted in angle by its own amount (for a linear law
  a new offset T0) so that eq. (13) balances exactly at alpha1_H.

Why not shift T_ext by delta too: the gravity torque and the contact force's lever arm
dy6/dalpha1 change with the angle, so with one common shift the balance drifts off alpha1_H
(by a fraction of a degree) and F_y0 changes with it; the step test and the identification
would then compare different loads as well as different geometries. Resetting the raising
torque is what an operator does to a real pantograph (its air-bellows pressure or spring
preload is set for a nominal static contact force), and it keeps the differences between the
heights due to the mechanism alone: the equivalent frame mass (through dy5/dalpha1) and the
frame stiffness (through dT_g/dalpha1 and the contact force's lever arm).

Each height then runs the whole chain of the identify command: steady state, damped and
undamped step, two-stage identification. Heights run in parallel on a local process pool;
one that fails is reported in its row and the others go on.
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import math
import multiprocessing
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

import casadi as ca
import numpy as np

from . import config as config_mod
from . import fileio, plots, steady, step
from .cli import default_out, parser
from .config import Config
from .errors import InputError, SolverError
from .identify import Reference, identify
from .pam import PAM, POSITION_OUTPUTS, contact_force
from .pam import build as build_pam
from .prm import PRMParams

#: Columns of sweep.csv, in order.
COLUMNS = ("height_m", "alpha1_deg", "m_a", "K_c", "D_c", "F_c", "nrmse", "status",
           "y5_m", "F_y0_N", "contact_start_deg", "T_ext_shift_deg", "wall_s", "message")
PARAMS = ("m_a", "K_c", "D_c", "F_c")
UNITS = {"m_a": "kg", "K_c": "m/N", "D_c": "N s/m", "F_c": "N"}

DESCRIPTION = """\
Identify the two-mass PRM of the pantograph in CONFIG at several working heights H (of the M5
centre, in m). At each height: the lower-arm angle alpha1_H with y5 = H; the contact law shifted
in angle so that the contact begins as far below alpha1_H as below the config's own operating
angle (the paper: 4 deg below 36 deg) and gives the same static contact force; the raising
torque's offset reset so that eq. (13) balances at alpha1_H; then the steady state, the damped and
undamped step and the two-stage identification, as python -m panto_casadi.identify does.
Writes to DIR:
  sweep.csv   one row per height: height_m, alpha1_deg, m_a [kg], K_c [m/N], D_c [N s/m],
              F_c [N], nrmse [-], status ("ok" or "failed"), y5_m, F_y0_N,
              contact_start_deg, T_ext_shift_deg (angle shift of the raising torque), wall_s,
              message (why a height failed)
  sweep.png   m_a, K_c, D_c, F_c and the nrmse over the height
A progress bar goes to stderr, the table of results to stdout.
Exit status: 0 all heights ok, 1 some failed (their rows say why), 2 bad input, 3 all failed."""


# --------------------------------------------------------------------------------------------
# One height


def angle_at_height(model: PAM, height: float, n_scan: int = 721) -> float:
    """alpha1 [rad] in the working range where the M5 centre is at ``height`` [m].

    y5 depends on alpha1 only. It is bracketed on a grid (the first sign change from the housed
    end) and refined by bisection to 1e-12 rad; outside the reachable heights an InputError
    names them.
    """
    lo, hi = np.deg2rad(model.config.range_deg)
    a = ca.SX.sym("a")
    y5 = ca.Function("y5", [a], [model.positions(a, 0)[POSITION_OUTPUTS.index("y5")]])
    grid = np.linspace(lo, hi, n_scan)
    e = np.asarray(y5.map(n_scan)(grid)).ravel() - height
    idx = np.flatnonzero(np.sign(e[:-1]) != np.sign(e[1:]))
    if not np.isfinite(e).all() or idx.size == 0:
        reach = e + height
        raise InputError(f"height {height:g} m: outside the reachable range "
                         f"[{np.nanmin(reach):.3f}, {np.nanmax(reach):.3f}] m of M5 over "
                         f"pam.range_deg {list(model.config.range_deg)}")
    a0, a1 = grid[idx[0]], grid[idx[0] + 1]
    f0 = e[idx[0]]
    for _ in range(60):
        m = 0.5 * (a0 + a1)
        fm = float(y5(m)) - height
        if (fm > 0) == (f0 > 0):
            a0, f0 = m, fm
        else:
            a1 = m
        if a1 - a0 < 1e-12:
            break
    return 0.5 * (a0 + a1)


def height_config(cfg: Config, height: float, model: PAM | None = None,
                  op: steady.OperatingPoint | None = None) -> tuple[Config, dict]:
    """The config moved to ``height`` [m] (module docstring) and what was changed.

    ``model``/``op``: the config's own PAM and steady state, if already built.
    """
    model = model or build_pam(cfg.pam)
    op = op or steady.solve(model)
    alpha_h = angle_at_height(model, height)
    pam = cfg.pam
    delta_deg = math.degrees(alpha_h) - op.alpha1_deg
    contact = dataclasses.replace(pam.contact, start_deg=pam.contact.start_deg + delta_deg)
    moved = dataclasses.replace(pam, contact=contact)
    # Offset T0 that balances eq. (13) at alpha_h with the moved contact law; the torques are
    # linear in T0, so one evaluation with the old offset gives it.
    m2 = build_pam(moved)
    F = float(ca.Function("F", [m2.q[0]], [contact_force(moved, m2.q[0])])(alpha_h))
    T_ext, T_g, T_fy = (float(v) for v in m2.torques(alpha_h, F))
    rt = pam.raising_torque
    T0 = rt.T0 - (T_ext + T_g + T_fy)
    moved = dataclasses.replace(moved, raising_torque=dataclasses.replace(rt, T0=T0))
    shift = (rt.T0 - T0) / rt.slope if rt.slope else math.nan
    return dataclasses.replace(cfg, pam=moved), {
        "alpha1_target_deg": math.degrees(alpha_h), "contact_start_deg": contact.start_deg,
        "T_ext_shift_deg": shift, "F_y0_target_N": F}


def run_height(cfg: Config, height: float, jit: bool | None = None) -> dict:
    """Steady state, steps and identification at one height; a row of sweep.csv.

    Never raises for a problem of this height: bad input and solver failures come back as
    status "failed" with the message, so that the other heights go on.
    """
    from .identify_cli import _fixed, _options

    t0 = time.perf_counter()
    row = {c: math.nan for c in COLUMNS}
    row.update(height_m=float(height), status="failed", message="")
    try:
        hcfg, info = height_config(cfg, height)
        row.update(contact_start_deg=info["contact_start_deg"],
                   T_ext_shift_deg=info["T_ext_shift_deg"])
        model = build_pam(hcfg.pam)
        op = steady.solve(model)
        if abs(op.alpha1_deg - info["alpha1_target_deg"]) > 1e-6:
            raise SolverError(f"steady state at {op.alpha1_deg:.4f} deg, not at the height's "
                              f"{info['alpha1_target_deg']:.4f} deg (another balance in range)")
        row.update(alpha1_deg=op.alpha1_deg, y5_m=op.y5, F_y0_N=op.contact_force)
        damped = step.run(hcfg, model=model, op=op, jit=jit)
        undamped = step.run(hcfg, undamped_variant=True, model=model, op=op, jit=jit)
        refs = [Reference(t=r.t, y=r.y5, delta_Fy=r.delta_Fy, F_y0=r.F_y0)
                for r in (damped, undamped)]
        guess = None
        if hcfg.prm.guess is not None:
            g = hcfg.prm.guess
            guess = PRMParams(m_a=g.m_a, K_c=g.K_c, D_c=g.D_c, F_c=g.F_c, **_fixed(hcfg))
        res = identify(refs[0], _fixed(hcfg), undamped=refs[1], options=_options(hcfg),
                       guess=guess)
        if res.status != "ok":
            raise SolverError(f"identification: {res.message}")
        row.update({k: getattr(res.prm, k) for k in PARAMS})
        row.update(nrmse=res.fit["nrmse"], status="ok")
    except (InputError, SolverError) as e:
        row["message"] = str(e)
    except Exception as e:  # a bug or a CasADi error at one height must not stop the others
        row["message"] = f"{type(e).__name__}: {e}".splitlines()[0]
    row["wall_s"] = time.perf_counter() - t0
    return row


def _worker(args: tuple) -> dict:
    """Top-level (picklable) pool task: (config, height, jit) → row."""
    cfg, height, jit = args
    return run_height(cfg, height, jit)


# --------------------------------------------------------------------------------------------
# All heights


def sweep(cfg: Config, heights, workers: int | None = None, jit: bool | None = None,
          on_done: Callable[[dict], None] | None = None) -> list[dict]:
    """Rows for ``heights`` [m] in their given order, computed on ``workers`` processes.

    workers None: all cores; 1: in this process. The pool uses the "spawn" start method:
    CasADi and the BLAS under NumPy start threads, and a forked child of a threaded process can
    deadlock; spawn starts clean interpreters (hence the top-level ``_worker``). ``on_done`` is
    called with each row as it completes (in completion order).
    """
    heights = [float(h) for h in heights]
    workers = min(workers or os.cpu_count() or 1, len(heights))
    rows: dict[int, dict] = {}
    if workers <= 1:
        for i, h in enumerate(heights):
            rows[i] = run_height(cfg, h, jit)
            if on_done:
                on_done(rows[i])
        return [rows[i] for i in range(len(heights))]
    ctx = multiprocessing.get_context("spawn")
    with cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        futures = {pool.submit(_worker, (cfg, h, jit)): i for i, h in enumerate(heights)}
        for fut in cf.as_completed(futures):
            i = futures[fut]
            try:
                rows[i] = fut.result()
            except Exception as e:  # the worker process died (e.g. out of memory)
                rows[i] = {**{c: math.nan for c in COLUMNS}, "height_m": heights[i],
                           "status": "failed", "message": f"worker failed: {e}"}
            if on_done:
                on_done(rows[i])
    return [rows[i] for i in range(len(heights))]


# --------------------------------------------------------------------------------------------
# Command line


def parse_heights(text: str) -> list[float]:
    """'1.0,1.18,1.4' → [1.0, 1.18, 1.4]; anything else → InputError (one line)."""
    parts = [p.strip() for p in text.split(",")]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise InputError(f"--heights: expected comma-separated heights in m, e.g. "
                         f"1.0,1.18,1.4, got {text!r}") from None
    bad = [v for v in values if not (math.isfinite(v) and v > 0)]
    if bad:
        raise InputError(f"--heights: heights must be finite and > 0 m, got {bad[0]:g}")
    if len(set(values)) != len(values):
        raise InputError(f"--heights: repeated height in {text!r}")
    return values


class ProgressBar:
    """A text bar on stderr, redrawn in place on a terminal, one line per update otherwise."""

    def __init__(self, total: int, width: int = 30, stream=None, quiet: bool = False):
        self.total, self.width, self.done = total, width, 0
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
        line = (f"[{bar}] {self.done}/{self.total} heights, "
                f"{time.perf_counter() - self.t0:6.1f} s{note}")
        end = "" if self.tty and self.done < self.total else "\n"
        self.stream.write(("\r" if self.tty else "") + line + end)
        self.stream.flush()

    def __call__(self, row: dict) -> None:
        self.done += 1
        self._draw(f"  (H = {row['height_m']:g} m: {row['status']})")


def write_csv(path: Path, rows: list[dict]) -> None:
    """sweep.csv: numbers at full precision, empty where a failed height has none."""
    import csv
    import io

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for r in rows:
        cells = []
        for c in COLUMNS:
            v = r.get(c)
            if isinstance(v, float):
                cells.append("" if math.isnan(v) else repr(v))
            else:
                cells.append("" if v is None else str(v))
        w.writerow(cells)
    fileio.write_text(path, buf.getvalue())


def print_table(rows: list[dict]) -> None:
    print(f"{'H [m]':>7}{'alpha1 [deg]':>14}{'m_a [kg]':>11}{'K_c [m/N]':>12}"
          f"{'D_c [N s/m]':>13}{'F_c [N]':>10}{'nrmse':>9}  status")
    for r in rows:
        if r["status"] == "ok":
            print(f"{r['height_m']:7.3f}{r['alpha1_deg']:14.3f}{r['m_a']:11.4g}{r['K_c']:12.4g}"
                  f"{r['D_c']:13.4g}{r['F_c']:10.4g}{100 * r['nrmse']:8.2f}%  ok")
        else:
            print(f"{r['height_m']:7.3f}{'':59}  failed: {r['message']}")


def main(argv=None) -> int:
    p = parser("python -m panto_casadi.sweep", DESCRIPTION, quiet_help="no progress bar on stderr")
    p.add_argument("--heights", required=True,
                   help="comma-separated working heights of the M5 centre [m], e.g. 1.0,1.18,1.4")
    p.add_argument("--workers", type=int, default=None,
                   help="parallel processes, one height each (default: all cores, "
                        f"here {os.cpu_count()}); 1 runs in this process")
    args = p.parse_args(argv)
    heights = parse_heights(args.heights)
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers: must be >= 1, got {args.workers}")
    cfg = config_mod.load(args.config)
    if cfg.pam is None:
        raise InputError("pam: missing (the sweep simulates the PAM at each height)")
    # Fail on the config itself before starting any worker.
    model = build_pam(cfg.pam)
    op = steady.solve(model)
    out = args.out or default_out(args.config, cfg.name)

    bar = ProgressBar(len(heights), quiet=args.quiet)
    t0 = time.perf_counter()
    rows = sweep(cfg, heights, args.workers, on_done=bar)
    wall = time.perf_counter() - t0

    write_csv(out / "sweep.csv", rows)
    h = np.array([r["height_m"] for r in rows])
    order = np.argsort(h)
    params = {k: (np.array([rows[i][k] for i in order], dtype=float), UNITS[k]) for k in PARAMS}
    nrmse = np.array([rows[i]["nrmse"] for i in order], dtype=float)
    fig = plots.sweep(h[order], params, nrmse,
                      f"{cfg.name}: identified PRM over the working height", op.y5)
    fileio.save_figure(fig, out / "sweep.png")

    n_ok = sum(r["status"] == "ok" for r in rows)
    n_workers = min(args.workers or os.cpu_count() or 1, len(rows))
    print(f"PRM of {cfg.name} at {len(rows)} working heights ({n_ok} ok, "
          f"{len(rows) - n_ok} failed; {wall:.1f} s on {n_workers} workers)")
    print_table(rows)
    print(f"wrote {out}/sweep.csv, sweep.png")
    if n_ok == len(rows):
        return 0
    return 1 if n_ok else 3


if __name__ == "__main__":
    from .cli import run

    run(main)
