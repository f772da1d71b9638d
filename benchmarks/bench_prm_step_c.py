"""Benchmark: one generated-C ``prm_step`` call, and the same step called through CasADi from
Python. Target: <= 100 ns per C call on this machine.

The C side is timed inside a small C driver (clock_gettime around N calls, N = 1e6 by default,
several repetitions, median), so no Python overhead is included; the state is fed back so that
the calls cannot be hoisted, under a square-wave F_y (+-20 N every 0.25 s: the panhead's
lightly damped ringing keeps the frame slipping nearly all the time) and, as a check that the
cost does not depend on the stick/slip pattern, at rest under a constant F_y (every step
stuck) and with a pseudo-random sign of the +-20 N every step (stick and slip at random: the
worst case for the branches gcc makes of the friction clip's selects); the share of stuck
steps is reported for each. Beside the
wall time, the process's CPU time and, when valgrind is installed, callgrind's count of
machine instructions per call: the figure a loaded machine cannot disturb. (The driver's
arg/res arrays hold every function's entries: sized for prm_advance alone, prm_transition's
second output was written past them.) The Python side times ``Function.__call__`` per call on
the same step, and also a trivial Function (x -> x) to show how much of it is CasADi's
per-call overhead.

    python benchmarks/bench_prm_step_c.py [--calls 1000000] [--reps 7]
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import casadi as ca

from panto_casadi.codegen.c_export import build_prm_functions, generated_sources
from panto_casadi.models.prm import F_ext_eq15, PRMParams, y2_static_eq15

PRM = PRMParams(m_a=15.5, K_c=0.01, D_c=0.62, F_c=0.81, m_b=12.2, K_d=6.25e-5, D_d=0.9)
F_Y0 = 120.0

DRIVER = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "prm.h"

static double now(clockid_t c) {
  struct timespec t;
  clock_gettime(c, &t);
  return t.tv_sec + 1e-9 * t.tv_nsec;
}

int main(int argc, char** argv) {
  long n = atol(argv[1]);
  int reps = atoi(argv[2]);
  int fast = atoi(argv[3]);  /* 0: prm_step; 1: prm_transition once, then prm_advance */
  double amp = argc > 4 ? atof(argv[4]) : 20.0;  /* square-wave amplitude on F_y [N] */
  int rnd = argc > 5 ? atoi(argv[5]) : 0;  /* 1: a pseudo-random sign every step */
  const double p[7] = {PVALS};
  const double h = 1e-3;
  double x[4] = {0.0, Y2, 0.0, 0.0}, u[2] = {FEXT, FY0};
  double Phi[16], Gam[12];
  /* room for every function called here: prm_transition has two outputs */
  const casadi_real* arg[PRM_ADVANCE_SZ_ARG + PRM_STEP_SZ_ARG + PRM_TRANSITION_SZ_ARG];
  casadi_real* res[PRM_ADVANCE_SZ_RES + PRM_STEP_SZ_RES + PRM_TRANSITION_SZ_RES];
  casadi_int iw[PRM_STEP_SZ_IW + PRM_ADVANCE_SZ_IW];
  casadi_real w[PRM_STEP_SZ_W + PRM_ADVANCE_SZ_W + PRM_TRANSITION_SZ_W];
  int r, k;
  long i, stuck = 0;
  double y1_prev = x[0];
  arg[0] = p; arg[1] = &h; res[0] = Phi; res[1] = Gam;
  prm_transition(arg, res, iw, w, 0);
  if (fast) {
    arg[0] = x; arg[1] = u; arg[2] = Phi; arg[3] = Gam; arg[4] = &p[3]; arg[5] = &h;
  } else {
    arg[0] = x; arg[1] = u; arg[2] = p; arg[3] = &h;
  }
  res[0] = x;
  for (r = 0; r < reps; ++r) {
    double t0 = now(CLOCK_MONOTONIC), c0 = now(CLOCK_PROCESS_CPUTIME_ID);
    for (i = 0; i < n; ++i) {
      /* 0.25 s square wave of +-amp on F_y (amp = 0: at rest, stuck), or a random sign */
      int neg = rnd ? (int)((((unsigned long)i * 2654435761u) >> 7) & 1) : (int)((i / 250) & 1);
      u[1] = FY0 + (neg ? -amp : amp);
      if (fast) prm_advance(arg, res, iw, w, 0); else prm_step(arg, res, iw, w, 0);
      stuck += (x[0] == y1_prev);
      y1_prev = x[0];
    }
    double c1 = now(CLOCK_PROCESS_CPUTIME_ID), t1 = now(CLOCK_MONOTONIC);
    printf("%.3f %.3f\n", 1e9 * (t1 - t0) / n, 1e9 * (c1 - c0) / n);
  }
  /* the share of stuck steps (y1 unchanged), to show that the loop exercises both branches */
  fprintf(stderr, "%g\n", (double)stuck / ((double)n * reps));
  for (k = 0; k < 4; ++k) fprintf(stderr, "%g ", x[k]);
  return 0;
}
"""


def build_driver(workdir: Path) -> Path:
    """The C driver around the generated prm.c, compiled with gcc -O2 in workdir."""
    sources = generated_sources(build_prm_functions(), None)
    for name, text in sources.items():
        (workdir / name).write_text(text)
    subs = {"PVALS": ", ".join(repr(v) for v in PRM.as_vector()),
            "Y2": repr(y2_static_eq15(PRM.m_b, PRM.K_d, F_Y0)),
            "FEXT": repr(F_ext_eq15(PRM.m_a, PRM.m_b, F_Y0)), "FY0": repr(F_Y0)}
    src = DRIVER
    for k, v in subs.items():
        src = src.replace(k, v)
    (workdir / "bench.c").write_text(src)
    exe = workdir / "bench"
    subprocess.run(["gcc", "-O2", "-std=c99", "-g", "-o", str(exe), "bench.c", "prm.c", "-lm"],
                   cwd=workdir, check=True)
    return exe


def c_ns_per_call(exe: Path, calls: int, reps: int, fast: bool = False, amp: float = 20.0,
                  random_sign: bool = False):
    """(wall, CPU, stuck share): ns per call of the generated prm_step (fast: of prm_advance
    with the transition computed once), one value per repetition, and the share of stuck steps,
    under a square wave of +-amp [N] on F_y (0: at rest; random_sign: a pseudo-random sign
    every step). The CPU time (the process's own clock) is what a loaded machine disturbs
    least."""
    out = subprocess.run([str(exe), str(calls), str(reps), str(int(fast)), repr(amp),
                          str(int(random_sign))], capture_output=True, text=True, check=True)
    vals = [float(s) for s in out.stdout.split()]
    return vals[0::2], vals[1::2], float(out.stderr.split()[0])


def instructions_per_call(exe: Path, fast: bool = False, calls: int = 20_000) -> float | None:
    """Machine instructions per call counted by callgrind (independent of the load): the
    instructions inside the function itself (inclusive), divided by the calls."""
    if shutil.which("valgrind") is None or shutil.which("callgrind_annotate") is None:
        return None
    name = "prm_advance" if fast else "prm_step"
    out_file = exe.parent / f"callgrind.{name}"
    subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out_file}",
                    f"--toggle-collect={name}", str(exe), str(calls), "1", str(int(fast))],
                   capture_output=True, check=True)
    text = subprocess.run(["callgrind_annotate", str(out_file)], capture_output=True,
                          text=True, check=True).stdout
    total = next(line for line in text.splitlines() if "PROGRAM TOTALS" in line)
    return float(total.split()[0].replace(",", "")) / calls


def py_ns_per_call(f: ca.Function, args, calls: int, reps: int) -> list[float]:
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        for _ in range(calls):
            f(*args)
        times.append(1e9 * (time.perf_counter() - t0) / calls)
    return times


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=1_000_000, help="C calls per repetition")
    ap.add_argument("--py-calls", type=int, default=20_000, help="Python calls per repetition")
    ap.add_argument("--reps", type=int, default=7)
    args = ap.parse_args()
    if shutil.which("gcc") is None:
        sys.exit("needs gcc to compile the generated code")
    step = build_prm_functions()[1]
    with tempfile.TemporaryDirectory() as d:
        exe = build_driver(Path(d))
        c_ns, c_cpu, stuck = c_ns_per_call(exe, args.calls, args.reps)
        c_fast, c_fast_cpu, _ = c_ns_per_call(exe, args.calls, args.reps, fast=True)
        _, c_rest_cpu, stuck_rest = c_ns_per_call(exe, args.calls, args.reps, amp=0.0)
        _, c_rnd_cpu, stuck_rnd = c_ns_per_call(exe, args.calls, args.reps, random_sign=True)
        ir, ir_fast = (instructions_per_call(exe, fast) for fast in (False, True))
    x0 = [0.0, y2_static_eq15(PRM.m_b, PRM.K_d, F_Y0), 0.0, 0.0]
    u0 = [F_ext_eq15(PRM.m_a, PRM.m_b, F_Y0), F_Y0 - 20.0]
    py_ns = py_ns_per_call(step, (x0, u0, PRM.as_vector(), 1e-3), args.py_calls, args.reps)
    dm_args = [ca.DM(a) for a in (x0, u0, PRM.as_vector(), 1e-3)]
    py_dm = py_ns_per_call(step.call, (dm_args,), args.py_calls, args.reps)
    xs = ca.SX.sym("x", 4)
    ident = ca.Function("identity", [xs], [xs])
    overhead = py_ns_per_call(ident, (x0,), args.py_calls, args.reps)
    c, cc, cf, cfc, crc, crr, py, dm, ov = (statistics.median(v) for v in
                                            (c_ns, c_cpu, c_fast, c_fast_cpu, c_rest_cpu,
                                             c_rnd_cpu, py_ns, py_dm, overhead))
    with open("/proc/loadavg") as f:
        load = " ".join(f.read().split()[:3])
    irs = ("" if ir is None else f", {ir:.0f} machine instructions (callgrind)",
           "" if ir_fast is None else f", {ir_fast:.0f} machine instructions")
    print(f"prm_step ({step.n_instructions()} SX instructions), "
          f"median of {args.reps} repetitions, load average {load}")
    print(f"  generated C, gcc -O2     {c:10.1f} ns/call wall, {cc:.1f} ns CPU{irs[0]}")
    print(f"  C fast path prm_advance  {cf:10.1f} ns/call wall, {cfc:.1f} ns CPU{irs[1]} "
          "(prm_transition once for fixed p, h)")
    print(f"  stuck steps in the loop  {100 * stuck:10.3f} %  (square wave of +-20 N on F_y)")
    print(f"  at rest, constant F_y    {crc:10.1f} ns/call CPU, {100 * stuck_rest:.3f} % stuck")
    print(f"  random sign every step   {crr:10.1f} ns/call CPU, {100 * stuck_rnd:.3f} % stuck "
          "(stick and slip at random: the worst case for the clip's branches)")
    print(f"  CasADi from Python       {py:10.1f} ns/call  ({args.py_calls} calls per repetition)")
    print(f"    of which call overhead {ov:10.1f} ns/call  (identity Function, same call path)")
    print(f"  Function.call on DM args {dm:10.1f} ns/call  (inputs converted once beforehand)")
    print(f"  ratio Python / C         {py / c:10.1f}")
    print(f"  target <= 100 ns per C call (CPU time): prm_step {'met' if cc <= 100 else 'NOT met'}"
          f", prm_advance {'met' if cfc <= 100 else 'NOT met'}")


if __name__ == "__main__":
    main()
