"""Benchmark: the EN 50318 reference case at 300 km/h over 10 spans, the compiled time loop
against the Python loop, with the lumped reference pantograph and the same pantograph as a PRM.

    python benchmarks/bench_catenary.py                # medians of 5 runs of each, compiled and
                                                       # Python loop; targets: compiled <= 1.5 s,
                                                       # PRM <= 1.3x the lumped chain, statistics
                                                       # within 0.1 % of the Python loop
    python benchmarks/bench_catenary.py --runs 3 --reference-runs 1   # fewer runs
    python benchmarks/bench_catenary.py --builds       # the compiled loop in each build of its
                                                       # kernels this processor runs (AVX-512,
                                                       # AVX2, SSE2), results compared bit for bit
    python benchmarks/bench_catenary.py --profile      # plus the Python loop's pieces per step and
                                                       # a cProfile summary of one compiled run
    python benchmarks/bench_catenary.py --validate     # 250 and 300 km/h beside the EN ranges
    python benchmarks/bench_catenary.py --convergence  # element length / time step / contact
                                                       # stiffness study (about 25 min)
    python benchmarks/bench_catenary.py --sensitivity  # one assumed value at a time (~5 min)

Timings are wall times of whole runs (model build, factorization, time loop, filter) in one
process; the load average is printed before and after, since other work on the machine slows
every figure down. The compiled runs follow one untimed run that compiles (or loads from the
cache) the pantograph's step.
"""

from __future__ import annotations

import argparse
import cProfile
import dataclasses
import io
import os
import pstats
import statistics as pystats
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from panto_casadi.catenary import compiled_loop  # noqa: E402
from panto_casadi.catenary import config as ccfg  # noqa: E402
from panto_casadi.catenary.coupling import LumpedChain, solve_contact  # noqa: E402
from panto_casadi.catenary.model import build_model  # noqa: E402
from panto_casadi.catenary.pantographs import PRMPantograph  # noqa: E402
from panto_casadi.catenary.solver import CatenaryStepper, simulate  # noqa: E402
from panto_casadi.catenary.stats import (  # noqa: E402
    STAT_KEYS,
    compare,
    format_comparison,
    statistics,
)
from panto_casadi.models.prm import PRMParams  # noqa: E402

CASE = ROOT / "configs" / "catenary_en50318.yaml"
TARGET_S = 1.5          # issue 21: the reference case at 300 km/h, compiled
TARGET_PRM_RATIO = 1.3  # the PRM's run at most 1.3x the lumped chain's
TARGET_STATS = 1e-3     # statistics within 0.1 % of the Python loop
SHORT = {"mean_N": "mean", "std_N": "std", "stat_max_N": "st.max", "stat_min_N": "st.min",
         "max_N": "max", "min_N": "min", "uplift_max_mm": "upl.mm", "loss_percent": "loss%"}


def _with(case, h=None, dt=None, kc=None):
    num = case.numerics
    num = dataclasses.replace(num, element_length=h or num.element_length,
                              time_step=dt or num.time_step)
    contact = dataclasses.replace(case.contact, stiffness=kc or case.contact.stiffness)
    return dataclasses.replace(case, numerics=num, contact=contact)


def _run(case, speed):
    r = simulate(case, LumpedChain.from_config(case.pantograph), speed)
    return r, statistics(r)


def _kernels(case):
    """Per-step cost of the pieces of a step, timed on the reference model."""
    model = build_model(case.catenary, case.numerics.element_length)
    st = CatenaryStepper(model, case.numerics.time_step)
    st.start(np.zeros(model.n_dof))
    nm = st.newmark
    b = nm.history()
    panto = LumpedChain.from_config(case.pantograph)
    kc = case.contact.stiffness

    def timed(fn, n=500):
        fn()
        t = time.perf_counter()
        for _ in range(n):
            fn()
        return (time.perf_counter() - t) / n * 1e6

    def contact():
        solve_contact(panto, nm.dt, 120.0 / kc, 0.0, 1e-4, kc, guess=100.0)
        panto.commit()

    dofs = np.flatnonzero(model.reduced[: 4 * 80] >= 0)[:4]
    st.enter(model.reduced[[4 * 60, 4 * 60 + 1, 4 * 61, 4 * 61 + 1]])
    w = np.array([0.5, 0.01, 0.5, -0.01])
    return {
        "K_eff solve (banded Cholesky)": timed(lambda: nm.solve(b)),
        "history product [M C][p; q]": timed(nm.history),
        "state update": timed(lambda: nm.advance(nm.u.copy())),
        "contact solve (3 trials)": timed(contact),
        "whole step, no slack dropper": timed(
            lambda: st.step([panto], [w], [120.0 / kc], kc, [100.0])),
        "element change (4-column solve)": timed(lambda: st.enter(model.reduced[dofs])),
    }, model.n_dof


def _prm(case) -> PRMPantograph:
    """The reference two-mass pantograph as a PRM (eq. 12: m_a the frame, m_b the panhead,
    compliances the inverse stiffnesses, no dry friction): the same pantograph, so the PRM's
    time against the lumped chain's is the cost of its step alone."""
    p = case.pantograph
    prm = PRMParams(m_a=p.masses[1], K_c=1 / p.stiffnesses[1], D_c=p.dampers[1], F_c=0.0,
                    m_b=p.masses[0], K_d=1 / p.stiffnesses[0], D_d=p.dampers[0])
    return PRMPantograph(prm, p.static_force)


def _median_run(case, make, speed, compiled, runs):
    """Median wall and CPU time of ``runs`` whole runs, and the last run's result."""
    walls, cpus = [], []
    for _ in range(runs):
        p = make()
        t, c = time.perf_counter(), time.process_time()
        r = simulate(case, p, speed, compiled=compiled)
        walls.append(time.perf_counter() - t)
        cpus.append(time.process_time() - c)
    return pystats.median(walls), pystats.median(cpus), r


def _load() -> str:
    return " ".join(f"{v:.2f}" for v in os.getloadavg())


def bench(case, profile: bool, runs: int, reference_runs: int) -> None:
    speed = 300.0
    kinds = {"lumped chain": lambda: LumpedChain.from_config(case.pantograph),
             "PRM": lambda: _prm(case)}
    print(f"load average before: {_load()}")
    times, cpus, stats = {}, {}, {}
    for name, make in kinds.items():
        simulate(case, make(), speed, compiled=True, x_end=1.0)  # compile or load the step
        for compiled, n in ((True, runs), (False, reference_runs)):
            if n == 0:
                continue
            wall, cpu, r = _median_run(case, make, speed, compiled, n)
            times[name, compiled], stats[name, compiled] = wall, statistics(r)
            cpus[name, compiled] = cpu
            print(f"  {name}, {'compiled' if compiled else 'Python loop'}: median of {n} "
                  f"{wall:.2f} s wall, {cpu:.2f} s CPU", flush=True)
    d = r.diagnostics
    print(f"reference case at {speed:g} km/h, {case.catenary.n_spans} spans: {d['dofs']} DOFs, "
          f"{d['steps']} steps of {r.dt:g} s; wall time of a whole run, median of {runs} "
          f"compiled and {reference_runs} Python-loop runs")
    print(f"{'':22s}{'compiled':>10s}{'Python loop':>13s}{'speed-up':>10s}")
    for label, tab in (("wall", times), ("CPU", cpus)):
        for name in kinds:
            c, py = tab[name, True], tab.get((name, False))
            print(f"{name + f' [s {label}]':22s}{c:10.2f}"
                  + (f"{py:13.2f}{py / c:9.1f}x" if py else ""))
    ratio = times["PRM", True] / times["lumped chain", True]
    ref_ratio = (times["PRM", False] / times["lumped chain", False]
                 if ("PRM", False) in times else None)
    print(f"{'PRM / lumped chain':22s}{ratio:9.2f}x"
          + (f"{ref_ratio:12.2f}x" if ref_ratio else ""))
    wall = times["lumped chain", True]
    print(f"target: reference case <= {TARGET_S:g} s: {'met' if wall <= TARGET_S else 'MISSED'} "
          f"({wall:.2f} s); PRM <= {TARGET_PRM_RATIO:g}x the lumped chain: "
          f"{'met' if ratio <= TARGET_PRM_RATIO else 'MISSED'} ({ratio:.2f}x)")
    for name in kinds:
        if (name, False) in stats:
            a, b = stats[name, True], stats[name, False]
            rel = max(abs(a[k] - b[k]) / max(abs(b[k]), 1e-12) for k in STAT_KEYS
                      if b[k] != 0 or a[k] != 0)
            print(f"statistics, {name}, compiled vs Python loop: largest relative difference "
                  f"{rel:.1e} (<= {TARGET_STATS:g}: {'met' if rel <= TARGET_STATS else 'MISSED'})")
    st = stats["lumped chain", True]
    print("statistics (lumped chain): " + ", ".join(f"{SHORT[k]} {st[k]:.2f}" for k in STAT_KEYS))
    print(f"load average after: {_load()}")
    if profile:
        kern, _ = _kernels(case)
        print("the Python loop's pieces per step, timed alone:")
        for k, v in kern.items():
            print(f"    {k:34s} {v:8.1f} us")
        pr = cProfile.Profile()
        pr.enable()
        _run(case, speed)
        pr.disable()
        s = io.StringIO()
        pstats.Stats(pr, stream=s).sort_stats("tottime").print_stats(14)
        print(s.getvalue())


def builds(case, runs: int) -> None:
    """The reference case with each build of the C loop's kernels this processor runs, the
    builds interleaved run by run; their records compared bit for bit."""
    speed, names = 300.0, compiled_loop.loop_builds()
    label = {"_v4": "AVX-512 (x86-64-v4)", "_v3": "AVX2 (x86-64-v3)", "_v1": "SSE2 (x86-64)",
             "": "the one build"}
    print(f"load average before: {_load()}")
    make = lambda: LumpedChain.from_config(case.pantograph)  # noqa: E731
    simulate(case, make(), speed, compiled=True, x_end=1.0)
    walls, cpus, recs = {b: [] for b in names}, {b: [] for b in names}, {}
    try:
        for _ in range(runs):
            for b in names:
                compiled_loop._LEVEL = b
                t, c = time.perf_counter(), time.process_time()
                r = simulate(case, make(), speed, compiled=True)
                walls[b].append(time.perf_counter() - t)
                cpus[b].append(time.process_time() - c)
                recs[b] = [r.force, r.panhead, r.wire, r.uplift, r.slack]
    finally:
        compiled_loop._LEVEL = ""
    print(f"reference case at {speed:g} km/h, {case.catenary.n_spans} spans, lumped chain, "
          f"compiled; median of {runs} runs per build, interleaved")
    for b in names:
        same = all(np.array_equal(x, y) for x, y in zip(recs[b], recs[names[0]]))
        print(f"  {label[b]:22s} {pystats.median(walls[b]):6.2f} s wall "
              f"{pystats.median(cpus[b]):6.2f} s CPU   records "
              f"{'bit-identical to' if same else 'DIFFER from'} the first build's")
    print(f"load average after: {_load()}")


def validate(case) -> None:
    tables = {}
    for v in case.validation:
        r, st = _run(case, v.speed_kmh)
        tables[v.speed_kmh] = compare(st, v)
        print(f"{v.speed_kmh:g} km/h: {r.diagnostics['wall_s']:.1f} s, "
              f"{r.diagnostics['unsettled_steps']} unsettled steps")
    print(format_comparison(tables))


W = 44


def _row(label, st):
    return f"{label:{W}s}" + "".join(f"{st[k]:9.2f}" for k in STAT_KEYS)


def _header():
    return f"{'':{W}s}" + "".join(f"{SHORT[k]:>9s}" for k in STAT_KEYS)


def convergence(case) -> None:
    h0, dt0, kc0 = (case.numerics.element_length, case.numerics.time_step,
                    case.contact.stiffness)
    for speed in (250.0, 300.0):
        print(f"\n{speed:g} km/h: element length and time step halved together (k_c = {kc0:g})")
        print(_header())
        prev = None
        for f in (1, 0.5, 0.25):
            r, st = _run(_with(case, h=h0 * f, dt=dt0 * f), speed)
            print(_row(f"h {h0 * f:g} m, dt {dt0 * f:g} s", st))
            if prev is not None:
                print(_row("  change", {k: st[k] - prev[k] for k in STAT_KEYS}))
            prev = st
        print(f"{speed:g} km/h: one halved at a time")
        for h, dt in ((h0 / 2, dt0), (h0, dt0 / 2)):
            r, st = _run(_with(case, h=h, dt=dt), speed)
            print(_row(f"h {h:g} m, dt {dt:g} s", st))
        print(f"{speed:g} km/h: contact stiffness (h {h0:g} m, dt {dt0:g} s)")
        print(_header())
        for kc in (2.5e4, 5e4, 1e5, 2e5, 4e5, 8e5, 1.6e6, 3.2e6):
            r, st = _run(_with(case, kc=kc), speed)
            print(_row(f"k_c {kc:g} N/m", st))


SENSITIVITY = [
    ("catenary.encumbrance", 1.6),
    ("catenary.presag", 0.03),
    ("catenary.droppers.linear_density", 0.07),
    ("catenary.droppers.clamp_mass_contact", 0.4),
    ("catenary.droppers.clamp_mass_messenger", 0.4),
    ("catenary.messenger_support.mass", 2.0),
    ("catenary.steady_arm.mass", 2.0),
    ("catenary.steady_arm.stiffness", 0.0),
    ("catenary.steady_arm.static_load", "own weight"),
    ("catenary.damping.alpha", 0.0),
    ("catenary.damping.beta", 0.0),
    ("catenary.damping.beta", 2e-4),
    ("contact.stiffness", 5e4),
    ("analysis.filter_order", 2),
]


def _changed(case, path, value):
    keys = path.split(".")

    def rec(obj, keys):
        if len(keys) == 1:
            return dataclasses.replace(obj, **{keys[0]: value})
        return dataclasses.replace(obj, **{keys[0]: rec(getattr(obj, keys[0]), keys[1:])})

    return rec(case, keys)


def _get(case, path):
    for k in path.split("."):
        case = getattr(case, k)
    return case


def sensitivity(case) -> None:
    for speed in (250.0, 300.0):
        print(f"\n{speed:g} km/h: one assumed value changed at a time (change from the "
              "reference run)")
        print(_header())
        _, base = _run(case, speed)
        print(_row("reference", base))
        for path, value in SENSITIVITY:
            _, st = _run(_changed(case, path, value), speed)
            label = f"{'.'.join(path.split('.')[-2:])} {_get(case, path)!s} -> {value!s}"
            print(_row(label[:W], {k: st[k] - base[k] for k in STAT_KEYS}))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--profile", action="store_true",
                   help="add the Python loop's pieces and a cProfile summary of a compiled run")
    p.add_argument("--runs", type=int, default=5, help="compiled runs per pantograph (median)")
    p.add_argument("--reference-runs", type=int, default=5,
                   help="Python-loop runs per pantograph (median; 0 skips them)")
    p.add_argument("--validate", action="store_true", help="both speeds vs EN 50318 ranges")
    p.add_argument("--builds", action="store_true",
                   help="the compiled loop in each build of its kernels this processor runs")
    p.add_argument("--convergence", action="store_true", help="the numerical parameter study")
    p.add_argument("--sensitivity", action="store_true", help="the assumed-value study")
    a = p.parse_args()
    case = ccfg.load(CASE)
    if a.convergence:
        convergence(case)
    elif a.sensitivity:
        sensitivity(case)
    elif a.validate:
        validate(case)
    elif a.builds:
        builds(case, max(1, a.runs))
    else:
        bench(case, a.profile, max(1, a.runs), max(0, a.reference_runs))


if __name__ == "__main__":
    main()
