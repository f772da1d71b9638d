"""Benchmark of the identification (issue #11): the whole ``identify`` command, the PAM step
references, both stages + polish on the dsa150 against a Levenberg–Marquardt single-shooting
baseline (scipy.optimize.least_squares(method='lm') on the event-exact scipy PRM of
tests/prm_reference.py, the paper's method) on the same data in the same process, where the
time goes (phases, IPOPT, cProfile), and how the cost grows with the record (synthetic
event-exact records, one subprocess per case for its peak memory).

Targets: solver.wall_s <= 0.5 s; the command <= 2.5 s from process start to exit; each 20 s PAM
step <= 0.2 s; >= 50x faster than the baseline; cost linear in samples and intervals (fitted
exponent <= 1.1); 80 s at 5 kHz identified in < 1 GiB. The machine is shared: medians are
quoted and process CPU times beside the wall times.

    python benchmarks/bench_identify.py [--runs 5] [--no-baseline] [--quick] [--no-scaling]
        [--levers] [--compare REV]

--levers: each solver lever of issue #20 reverted on its own, interleaved with today's options
in the same process (CPU time, iterations, the values' change). --compare REV: the command of
git revision REV (a temporary worktree) and this checkout's, interleaved, start to exit.
"""

from __future__ import annotations

import argparse
import cProfile
import dataclasses
import io
import json
import os
import pstats
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from panto_casadi.launch import tune_for_small_matrices  # noqa: E402

tune_for_small_matrices()  # as the identify command does, before NumPy loads

import numpy as np  # noqa: E402

sys.path.insert(0, str(ROOT / "tests"))  # the independent scipy PRM simulator

from prm_reference import TABLE2, TruePRM, simulate_step  # noqa: E402

from panto_casadi import config, pipeline  # noqa: E402
from panto_casadi.estimation import nlp  # noqa: E402
from panto_casadi.estimation.identify import identify  # noqa: E402
from panto_casadi.estimation.reference import Reference, waveform_estimates  # noqa: E402
from panto_casadi.simulation import pam_step  # noqa: E402

NAMES = ("m_a", "K_c", "D_c", "F_c")
#: dsa150 values before issue #11 (solver.wall_s 1.9-2.3 s then); now within 0.1 % required
BEFORE = {"m_a": 15.0500, "K_c": 0.0100077, "D_c": 0.670517, "F_c": 0.823932}
#: dsa150 values before issue #20 (result.json of the command on main then); within 1e-6 required
BEFORE_20 = {"m_a": 15.05001159210371, "K_c": 0.010007720737705453, "D_c": 0.6705173691355204,
             "F_c": 0.8239324750819258}


def _med(xs):
    return statistics.median(xs), min(xs), max(xs)


def _timed(fn):
    """(result, wall [s], process CPU [s], all threads)."""
    c0, t0 = time.process_time(), time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0, time.process_time() - c0


# ------------------------------------------------------------------------------ the command


def command(cfg_path: Path, runs: int, extra: tuple[str, ...] = ()) -> dict:
    """The identify command in a fresh process, start to exit, and its floor: the interpreter
    with the command's imports, and the five report figures."""
    walls, cpus = [], []
    for _ in range(runs):
        with tempfile.TemporaryDirectory() as out:
            r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            t0 = time.perf_counter()
            p = subprocess.run([sys.executable, "-m", "panto_casadi.identify", str(cfg_path),
                                "--out", str(Path(out) / "o"), "--quiet", *extra],
                               capture_output=True, text=True, cwd=ROOT)
            walls.append(time.perf_counter() - t0)
            r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpus.append(r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime)
            if p.returncode != 0:
                raise SystemExit(f"identify command failed: {p.stderr.strip()}")
    imports = []
    for _ in range(runs):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", "import panto_casadi.identify"], check=True,
                       cwd=ROOT)
        imports.append(time.perf_counter() - t0)
    return {"wall": _med(walls), "cpu": statistics.median(cpus),
            "imports": statistics.median(imports)}


def figures_time(res, refs) -> float:
    """The five figures the command writes (fit, frf, step, torques, coefficients) [s]."""
    from panto_casadi import fileio, plots
    from panto_casadi.runfiles import write_pam_files

    with tempfile.TemporaryDirectory() as out:
        out = Path(out)
        t0 = time.perf_counter()
        fileio.save_figure(plots.fit(res.t, res.y_ref, res.y_fit, "fit"), out / "fit.png")
        f = np.geomspace(0.1, 20, 400)
        fileio.save_figure(plots.frf(f, 1 / (1 + f), 1 / (1 + f), "frf"), out / "frf.png")
        write_pam_files(out, refs.pam, refs.damped_step)  # step, torques, coefficients
        return time.perf_counter() - t0


def compare_command(cfg_path: Path, rev: str, runs: int, extra: tuple[str, ...] = ()) -> None:
    """The command of revision ``rev`` (a temporary git worktree) and this checkout's,
    interleaved run by run: wall, process CPU (with the figure worker), load average."""
    with tempfile.TemporaryDirectory() as tmp:
        old = Path(tmp) / "old"
        subprocess.run(["git", "worktree", "add", "--detach", str(old), rev], cwd=ROOT,
                       check=True, capture_output=True)
        try:
            rows = {"old": [], "new": []}
            for _ in range(runs):
                for name, root in (("old", old), ("new", ROOT)):
                    env = {**os.environ, "PYTHONPATH": str(root)}
                    with tempfile.TemporaryDirectory() as out:
                        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
                        t0 = time.perf_counter()
                        p = subprocess.run([sys.executable, "-m", "panto_casadi.identify",
                                            str(cfg_path), "--out", str(Path(out) / "o"),
                                            "--quiet", *extra], capture_output=True, text=True,
                                           cwd=root, env=env)
                        wall = time.perf_counter() - t0
                        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
                        if p.returncode != 0:
                            raise SystemExit(f"{name} command failed: {p.stderr.strip()}")
                        rj = json.loads((Path(out) / "o" / "result.json").read_text())
                        prm = {**rj["prm"], "solver_wall_s": rj["solver"]["wall_s"]}
                    with open("/proc/loadavg") as f:
                        load = f.read().split()[0]
                    rows[name].append((wall, r1.ru_utime - r0.ru_utime + r1.ru_stime
                                       - r0.ru_stime, float(load), prm))
            for name, rr in rows.items():
                dev = max(abs(rr[-1][3][n] / BEFORE_20[n] - 1) for n in NAMES)
                print(f"  {name} ({rev if name == 'old' else 'this checkout'}): wall median "
                      f"{statistics.median(r[0] for r in rr):.3f} s (min "
                      f"{min(r[0] for r in rr):.3f}), CPU median "
                      f"{statistics.median(r[1] for r in rr):.3f} s (min "
                      f"{min(r[1] for r in rr):.3f}), solver.wall_s median "
                      f"{statistics.median(r[3]['solver_wall_s'] for r in rr):.3f} s, load "
                      f"{min(r[2] for r in rr):.1f}-{max(r[2] for r in rr):.1f}; values within "
                      f"{dev:.1e} of before #20")
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(old)], cwd=ROOT,
                           capture_output=True)


# ------------------------------------------------------------------------------ the levers

#: Issue #20's solver levers, each as the options that revert it: {solve kind: IPOPT options},
#: kinds "all", "cold" (stage 1, and stage 2 without a homotopy), "first" (the homotopy's
#: first solve), "mid" (its middle steps), "last" (its last step).
LEVERS = {
    "MUMPS automatic scaling": {"all": {"ipopt.mumps_scaling": 77,
                                        "ipopt.mumps_permuting_scaling": 7}},
    "one refinement step per solve": {"all": {"ipopt.min_refinement_steps": 1}},
    "first solve to tol 1e-4": {"first": {"ipopt.tol": 1e-4, "ipopt.acceptable_tol": 1e-4}},
    "middle solves to tol 1e-8": {"mid": {"ipopt.tol": 1e-8, "ipopt.acceptable_tol": 1e-6}},
}


def _reverting(today, revert: dict):
    """``today``'s nlp.ipopt_options with ``revert``'s options laid over them."""

    def options(o, warm, tol=None):
        opts = today(o, warm, tol)
        kind = ("mid" if tol else "last") if warm else ("first" if tol else "cold")
        for k in ("all", kind):
            opts.update(revert.get(k, {}))
        return opts
    return options


def levers(cfg, refs, runs: int) -> None:
    """Each lever reverted alone, and all of them, interleaved with today's options."""
    every: dict = {}
    for revert in LEVERS.values():
        for kind, opts in revert.items():
            every.setdefault(kind, {}).update(opts)
    variants = {"today": {}, **LEVERS, "all four reverted": every}
    rows = {name: [] for name in variants}
    today = nlp.ipopt_options
    try:
        for _ in range(runs):
            for name, revert in variants.items():
                nlp.ipopt_options = _reverting(today, revert)
                res, _, cpu = _timed(lambda: pipeline.identify(cfg, refs))
                rows[name].append((cpu, res))
    finally:
        nlp.ipopt_options = today
    with open("/proc/loadavg") as f:
        load = " ".join(f.read().split()[:3])
    print(f"  {'variant':44}{'CPU med':>9}{'min':>8}  iterations (stage 1; 2 ...)   change vs "
          f"before #20   (load {load})")
    for name, rr in rows.items():
        res = rr[-1][1]
        its = [s["iterations"] for s in res.solver["steps"] if s["stage"] < 3]
        dev = max(abs(getattr(res.prm, n) / BEFORE_20[n] - 1) for n in NAMES)
        cpus = [c for c, _ in rr]
        print(f"  {name:44}{statistics.median(cpus):9.3f}{min(cpus):8.3f}  "
              f"{str(its):30}{dev:.1e}")


# ------------------------------------------------------------------------------ the profile


def profile(cfg, refs) -> tuple[str, object]:
    """Where one identification's time goes: its solves, IPOPT's split, a cProfile top."""
    prof = cProfile.Profile()
    prof.enable()
    res = pipeline.identify(cfg, refs)
    prof.disable()
    lines = [f"  build of the NLPs {res.solver['build_s']:.3f} s (inside the phases below)",
             f"  {'phase':34}{'iter':>5}{'wall s':>9}{'IPOPT s':>9}{'callbacks s':>13}"]
    t_prev = 0.0
    for s in res.solver["steps"]:
        name = {1: "stage 1 (undamped)", 2: f"stage 2, sigma {s['sigma'] or 0:g}",
                3: "polish (Gauss-Newton)"}[s["stage"]]
        ip = f"{s['ipopt_s']:9.3f}{s['callbacks_s']:13.3f}" if "ipopt_s" in s else ""
        lines.append(f"  {name:34}{s['iterations']:5d}{s['wall_s'] - t_prev:9.3f}{ip}")
        t_prev = s["wall_s"]
    buf = io.StringIO()
    pstats.Stats(prof, stream=buf).sort_stats("tottime").print_stats(10)
    top = [ln for ln in buf.getvalue().splitlines() if ln.strip()][-11:]
    lines.append("  cProfile, top 10 by own time (under the profiler):")
    lines += ["    " + ln.strip()[:110] for ln in top]
    return "\n".join(lines), res


# ------------------------------------------------------------------------------ the baseline


def lm_baseline(ref: Reference, fixed: dict, start: dict):
    """Single shooting: every residual evaluation simulates the PRM from t = 0 with scipy."""
    dt = ref.t[1] - ref.t[0]
    scale = np.array([start[n] for n in NAMES])
    n_sim = 0

    def residual(z):
        nonlocal n_sim
        n_sim += 1
        m_a, K_c, D_c, F_c = np.exp(z) * scale  # log-parameters keep them positive
        prm = TruePRM(m_a=m_a, K_c=K_c, D_c=D_c, F_c=F_c, **fixed)
        _, y1, _ = simulate_step(prm, ref.delta_Fy, ref.F_y0, ref.t[-1], dt, rtol=1e-8,
                                 atol=1e-11)
        return y1[: ref.y.size] - ref.y

    from scipy.optimize import least_squares

    t0 = time.perf_counter()
    sol = least_squares(residual, np.zeros(4), method="lm", xtol=1e-10, ftol=1e-10)
    wall = time.perf_counter() - t0
    est = dict(zip(NAMES, np.exp(sol.x) * scale))
    rms = float(np.sqrt(np.mean(sol.fun**2)))
    return est, wall, n_sim, rms, sol.status


# ------------------------------------------------------------------------------ scaling

SCALING = [(5, 1000), (10, 1000), (20, 1000), (40, 1000), (80, 1000),
           (10, 500), (10, 2000), (10, 5000)]
MEMORY_CASE = (80, 5000)


def _record(folder: Path, t_end: float, rate: float) -> Path:
    dt = 1.0 / rate
    t, y, _ = simulate_step(TABLE2, -20.0, 100.0, t_end, dt)
    und = dataclasses.replace(TABLE2, D_c=0.0, F_c=0.0, D_d=0.0)
    _, yu, _ = simulate_step(und, -20.0, 100.0, t_end, dt)
    path = folder / f"rec_{t_end:g}s_{rate:g}Hz.npz"
    np.savez(path, t=t, y=y, yu=yu)
    return path


def run_case(path: str) -> None:
    """Child process: identify one record, print time, memory and values as JSON."""
    d = np.load(path)
    ref = Reference(d["t"], d["y"], -20.0, 100.0)
    und = Reference(d["t"], d["yu"], -20.0, 100.0)
    fixed = {"m_b": TABLE2.m_b, "K_d": TABLE2.K_d, "D_d": TABLE2.D_d}
    identify(ref, fixed, undamped=und)  # compiled pieces loaded, as in a warm command
    res, wall, cpu = _timed(lambda: identify(ref, fixed, undamped=und))
    err = max(abs(getattr(res.prm, n) / getattr(TABLE2, n) - 1) for n in NAMES)
    print(json.dumps({"samples": int(ref.t.size), "wall": res.solver["wall_s"], "cpu": cpu,
                      "iterations": res.solver["iterations"], "max_rel_err": err,
                      "maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))


def scaling(cases) -> list[dict]:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for t_end, rate in cases:
            path = _record(Path(tmp), t_end, rate)
            p = subprocess.run([sys.executable, __file__, "--case", str(path)],
                               capture_output=True, text=True, cwd=ROOT)
            if p.returncode != 0:
                raise SystemExit(f"case {t_end} s at {rate} Hz failed: {p.stderr[-2000:]}")
            row = json.loads(p.stdout.strip().splitlines()[-1])
            row.update(t_end=t_end, rate=rate, intervals=int(round(t_end / 0.02)))
            rows.append(row)
            print(f"  {t_end:5g} s {rate:6g} Hz {row['samples']:8d} samples "
                  f"{row['intervals']:5d} intervals {row['wall']:8.3f} s wall "
                  f"{row['cpu']:7.3f} s CPU {row['iterations']:4d} iterations "
                  f"{row['maxrss_mb']:8.1f} MiB peak, max error {100 * row['max_rel_err']:.2f} %",
                  flush=True)
    return rows


def exponent(rows, key) -> float:
    """Least-squares slope of log(key) against log(samples)."""
    x = np.log([r["samples"] for r in rows])
    y = np.log([r[key] for r in rows])
    return float(np.polyfit(x, y, 1)[0])


# ------------------------------------------------------------------------------ main


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", type=Path, default=ROOT / "configs" / "dsa150.yaml")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--no-baseline", action="store_true", help="skip the LM baseline (minutes)")
    ap.add_argument("--no-scaling", action="store_true", help="skip the scaling table")
    ap.add_argument("--quick", action="store_true",
                    help="development: 3 runs, no baseline, no 80 s at 5 kHz memory case")
    ap.add_argument("--levers", action="store_true",
                    help="only: each solver lever reverted alone, interleaved with today's")
    ap.add_argument("--compare", metavar="REV",
                    help="only: the command of git revision REV and this checkout's, "
                         "interleaved (with and without figures)")
    ap.add_argument("--case", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.case:
        run_case(args.case)
        return
    if args.compare:
        print(f"== the command, {args.compare} against this checkout, interleaved, "
              f"{args.runs} runs each")
        compare_command(args.config, args.compare, args.runs)
        print("  --no-figures:")
        compare_command(args.config, args.compare, args.runs, ("--no-figures",))
        return
    if args.levers:
        cfg = config.load(args.config)
        refs = pipeline.references(cfg)
        pipeline.identify(cfg, refs)  # compiled pieces loaded
        print(f"== solver levers on {args.config.name}, {args.runs} rounds, interleaved")
        levers(cfg, refs, args.runs)
        return
    if args.quick:
        args.runs, args.no_baseline = min(args.runs, 3), True
    cfg = config.load(args.config)

    print(f"== whole command: python -m panto_casadi.identify {args.config.name} "
          f"(compile cache warm)")
    cmd = command(args.config, args.runs)
    (mw, lo, hi) = cmd["wall"]
    print(f"  median {mw:.3f} s (min {lo:.3f}, max {hi:.3f}, {args.runs} runs), process CPU "
          f"{cmd['cpu']:.3f} s; target <= 2.5 s: {'met' if mw <= 2.5 else 'NOT met'}")
    with open("/proc/loadavg") as f:
        print(f"  load average {' '.join(f.read().split()[:3])}")
    bare = command(args.config, args.runs, ("--no-figures",))
    print(f"  --no-figures: median {bare['wall'][0]:.3f} s, process CPU {bare['cpu']:.3f} s")
    print(f"  floor: interpreter start + imports {cmd['imports']:.3f} s", end="")

    refs = pipeline.references(cfg)
    setup = refs.pam
    print(f", figures {figures_time(pipeline.identify(cfg, refs), refs):.3f} s")

    print("== PAM step references (20 s at 1 ms), in process")
    st = cfg.step

    def one(und: bool):
        return pam_step.simulate(setup.model, setup.op, st.delta_Fy, st.horizon, st.sample,
                                 st.substeps, undamped=und)

    pair, single = [], {False: [], True: []}
    for _ in range(args.runs):
        r, _, c = _timed(lambda: pipeline.references(cfg, pam=setup))
        pair.append((r.damped_step.wall_s, c))
        for und in (False, True):
            resp, _, c1 = _timed(lambda und=und: one(und))
            single[und].append((resp.wall_s, c1))
    for und in (False, True):
        m = _med([w for w, _ in single[und]])
        print(f"  {'undamped' if und else 'damped':9} alone   median {m[0]:.3f} s (min "
              f"{m[1]:.3f}), CPU {statistics.median(c for _, c in single[und]):.3f} s; "
              f"target <= 0.2 s: {'met' if m[0] <= 0.2 else 'NOT met'}")
    m = _med([w for w, _ in pair])
    print(f"  both side by side (two threads, as the pipeline runs them) median {m[0]:.3f} s, "
          f"CPU {statistics.median(c for _, c in pair):.3f} s")

    print("== identification on the PAM data (both stages + polish), in process")
    ref_d = refs.damped
    fixed = pipeline.fixed_prm(cfg)
    runs = [_timed(lambda: pipeline.identify(cfg, refs)) for _ in range(args.runs)]
    res = runs[-1][0]
    walls = [r.solver["wall_s"] for r, _, _ in runs]
    cpus = [c for _, _, c in runs]
    mw = _med(walls)
    print(f"  solver.wall_s median {mw[0]:.3f} s (min {mw[1]:.3f}, max {mw[2]:.3f}), process "
          f"CPU {statistics.median(cpus):.3f} s, {res.solver['iterations']} IPOPT iterations, "
          f"nrmse {100 * res.fit['nrmse']:.3f} %; target <= 0.5 s: "
          f"{'met' if mw[0] <= 0.5 else 'NOT met'}")
    dev = max(abs(getattr(res.prm, n) / BEFORE[n] - 1) for n in NAMES)
    print("  values " + ", ".join(f"{n} {getattr(res.prm, n):.6g}" for n in NAMES)
          + f"; largest change against before #11 {100 * dev:.4f} % (limit 0.1 %)")
    dev20 = max(abs(getattr(res.prm, n) / BEFORE_20[n] - 1) for n in NAMES)
    print(f"  largest relative change against before #20 {dev20:.1e} (limit 1e-6: "
          f"{'met' if dev20 <= 1e-6 else 'NOT met'})")
    alone = [identify(ref_d, fixed) for _ in range(max(1, args.runs // 2))]
    print(f"  stage 2 alone (default guess): median "
          f"{statistics.median(a.solver['wall_s'] for a in alone):.3f} s, "
          f"{alone[-1].solver['iterations']} iterations")
    t_val = _timed(lambda: pipeline.validate(cfg, refs, res))[1]
    print(f"  validate (intervals from the polish's Jacobian + FRF) {t_val:.3f} s")

    print("== profile of one identification")
    text, _ = profile(cfg, refs)
    print(text)

    if not args.no_baseline:
        print("== Levenberg-Marquardt single shooting, same data, same process (minutes)")
        guess = waveform_estimates(ref_d, fixed["m_b"], fixed["K_d"])
        est, t_lm, n_sim, rms_lm, status = lm_baseline(ref_d, fixed, guess)
        print("  " + ", ".join(f"{n} {est[n]:.5g}" for n in NAMES)
              + f"; {t_lm:.1f} s, {n_sim} simulations, rms {1e3 * rms_lm:.3f} mm (this tool "
              f"{1e3 * res.fit['rms_m']:.3f} mm), status {status}")
        ratio = t_lm / mw[0]
        print(f"  speed-up over the baseline {ratio:.1f}x (target >= 50x: "
              f"{'met' if ratio >= 50 else 'NOT met'})")

    if not args.no_scaling:
        print("== scaling: event-exact synthetic records (Table 2 PRM), both stages + polish, "
              "one subprocess each")
        rows = scaling(SCALING[:5])
        print(f"  length series (samples and intervals grow): exponent "
              f"{exponent(rows, 'wall'):.2f} wall, {exponent(rows, 'cpu'):.2f} CPU "
              f"(target <= 1.1)")
        rate_rows = scaling(SCALING[5:])
        rate_rows = sorted(rate_rows + [rows[1]], key=lambda r: r["samples"])
        print(f"  rate series (samples grow, 500 intervals): exponent "
              f"{exponent(rate_rows, 'wall'):.2f} wall, {exponent(rate_rows, 'cpu'):.2f} CPU")
        if not args.quick:
            (mem,) = scaling([MEMORY_CASE])
            print(f"  80 s at 5 kHz ({mem['samples']} samples): peak {mem['maxrss_mb']:.0f} MiB"
                  f" (target < 1024 MiB: {'met' if mem['maxrss_mb'] < 1024 else 'NOT met'})")


if __name__ == "__main__":
    main()
