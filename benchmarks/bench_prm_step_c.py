"""Benchmark: one generated-C ``prm_step`` call, and the same step called through CasADi from
Python. Target: <= 100 ns per C call on this machine.

The C side is timed inside a small C driver (clock_gettime around N calls, N = 1e6 by default,
several repetitions, median), so no Python overhead is included; the state is fed back so that
the calls cannot be hoisted, and the loop alternates stick and slip (a square-wave F_y). The
Python side times ``Function.__call__`` per call on the same step, and also a trivial Function
(x -> x) to show how much of it is CasADi's per-call overhead.

    python benchmarks/bench_prm_step_c.py [--calls 1000000] [--reps 7]
    python benchmarks/bench_prm_step_c.py --tradeoff      # accuracy and speed vs n_iter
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
import numpy as np

from panto_casadi.export import STEP_METHOD, build_prm_functions, build_prm_step, generated_sources
from panto_casadi.prm import F_ext_eq15, PRMParams, y2_static_eq15

PRM = PRMParams(m_a=15.5, K_c=0.01, D_c=0.62, F_c=0.81, m_b=12.2, K_d=6.25e-5, D_d=0.9)
F_Y0 = 120.0

DRIVER = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "prm.h"

static double now(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return t.tv_sec + 1e-9 * t.tv_nsec;
}

int main(int argc, char** argv) {
  long n = atol(argv[1]);
  int reps = atoi(argv[2]);
  const double p[7] = {PVALS};
  const double h = 1e-3;
  double x[4] = {0.0, Y2, 0.0, 0.0}, u[2] = {FEXT, FY0};
  const casadi_real* arg[PRM_STEP_SZ_ARG];
  casadi_real* res[PRM_STEP_SZ_RES];
  casadi_int iw[PRM_STEP_SZ_IW];
  casadi_real w[PRM_STEP_SZ_W];
  int r, k;
  long i;
  arg[0] = x; arg[1] = u; arg[2] = p; arg[3] = &h; res[0] = x;
  for (r = 0; r < reps; ++r) {
    double t0 = now();
    for (i = 0; i < n; ++i) {
      /* 0.25 s square wave of +-20 N on F_y: slip after each edge, then stick. */
      u[1] = FY0 + (((i / 250) & 1) ? -20.0 : 20.0);
      prm_step(arg, res, iw, w, 0);
    }
    printf("%.3f\n", 1e9 * (now() - t0) / n);
  }
  for (k = 0; k < 4; ++k) fprintf(stderr, "%g ", x[k]);
  return 0;
}
"""


def c_ns_per_call(step: ca.Function, calls: int, reps: int, workdir: Path) -> list[float]:
    """ns per call of the generated prm_step, one value per repetition."""
    sources = generated_sources([build_prm_functions()[0], step, build_prm_functions()[2]], None)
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
    subprocess.run(["gcc", "-O2", "-std=c99", "-o", str(exe), "bench.c", "prm.c", "-lm"],
                   cwd=workdir, check=True)
    out = subprocess.run([str(exe), str(calls), str(reps)], capture_output=True, text=True,
                         check=True)
    return [float(s) for s in out.stdout.split()]


def py_ns_per_call(f: ca.Function, args, calls: int, reps: int) -> list[float]:
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        for _ in range(calls):
            f(*args)
        times.append(1e9 * (time.perf_counter() - t0) / calls)
    return times


def exact_step(x, u, h):
    """The scheme's one-step equations solved exactly (independently of the Newton iteration).

    The PRM is linear, so the midpoint step is x1 = x_free + g f with the friction force f on
    m_a, and the end velocity y1'(f) is affine with positive slope: the Coulomb law on it is a
    scalar problem with the closed-form solution f = clip(-a / c, -F_c, F_c).
    """
    m = np.diag([PRM.m_a, PRM.m_b])
    kc, kd = 1 / PRM.K_c, 1 / PRM.K_d
    K = np.array([[kc + kd, -kd], [-kd, kd]])
    D = np.array([[PRM.D_c + PRM.D_d, -PRM.D_d], [-PRM.D_d, PRM.D_d]])
    f0 = np.array([u[0] - PRM.m_a * 9.81, -u[1] - PRM.m_b * 9.81])
    q0, v0 = np.asarray(x[:2]), np.asarray(x[2:])
    # M (v1 - v0) = h (f0 + e f - K qm - D vm), qm = q0 + h/4 (v0 + v1), vm = (v0 + v1)/2
    A = m + h * h / 4 * K + h / 2 * D
    rhs = m @ v0 + h * (f0 - K @ (q0 + h / 4 * v0) - D @ v0 / 2)
    v_free = np.linalg.solve(A, rhs)
    g = np.linalg.solve(A, h * np.array([1.0, 0.0]))
    f = np.clip(-v_free[0] / g[0], -PRM.F_c, PRM.F_c)
    v1 = v_free + g * f
    return np.concatenate([q0 + h / 2 * (v0 + v1), v1])


def tradeoff(calls: int, reps: int, workdir: Path) -> None:
    """Error of prm_step against the exact one-step solution, and ns per C call, vs n_iter."""
    rng = np.random.default_rng(1)
    F_ext = F_ext_eq15(PRM.m_a, PRM.m_b, F_Y0)
    # Random states near the operating point: velocities from stuck (0) to fast slip.
    xs = []
    for _ in range(400):
        v1 = rng.choice([0.0, 1e-6, 1e-4, 1e-2, 0.3]) * rng.choice([-1, 1])
        xs.append([rng.normal(0, 0.01), y2_static_eq15(PRM.m_b, PRM.K_d, F_Y0)
                   + rng.normal(0, 1e-4), v1, rng.normal(0, 0.05)])
    us = [[F_ext + rng.normal(0, 1.0), F_Y0 + rng.normal(0, 20)] for _ in xs]
    ref = np.array([exact_step(x, u, 1e-3) for x, u in zip(xs, us)])
    print(f"{'method':>14} {'ops':>6} {'max |dy1| m':>12} {'max |dv1| m/s':>14} "
          f"{'max |dv2| m/s':>14} {'ns/call':>8}")
    variants = [("interior", {"n_iter": n}) for n in (2, 4, 6, 8, 10, 14)]
    variants += [("interior", {"n_iter": 6, "sigma0": 1e-2, "sigma_min": 1e-10,
                               "n_homotopy": 5}), ("exact", {})]
    for method, opts in variants:
        step = build_prm_step(method, **opts)
        F = step.map(len(xs))
        X = np.array(F(np.array(xs).T, np.array(us).T, PRM.as_vector(), 1e-3)).T
        err = np.abs(X - ref)
        ns = statistics.median(c_ns_per_call(step, calls, reps, workdir))
        label = method if not opts else f"n_iter {opts['n_iter']}" + ("*" if len(opts) > 1 else "")
        print(f"{label:>14} {step.n_instructions():6d} {err[:, 0].max():12.2e} "
              f"{err[:, 2].max():14.2e} {err[:, 3].max():14.2e} {ns:8.1f}")
    print("(* sigma0 1e-2, sigma_min 1e-10, 5 homotopy iterations; others friction.py defaults)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=1_000_000, help="C calls per repetition")
    ap.add_argument("--py-calls", type=int, default=20_000, help="Python calls per repetition")
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--tradeoff", action="store_true",
                    help="error against the exact step and C speed for several n_iter")
    args = ap.parse_args()
    if shutil.which("gcc") is None:
        sys.exit("needs gcc to compile the generated code")
    with tempfile.TemporaryDirectory() as d:
        if args.tradeoff:
            tradeoff(args.calls, args.reps, Path(d))
            return
        step = build_prm_step()
        c_ns = c_ns_per_call(step, args.calls, args.reps, Path(d))
    x0 = [0.0, y2_static_eq15(PRM.m_b, PRM.K_d, F_Y0), 0.0, 0.0]
    u0 = [F_ext_eq15(PRM.m_a, PRM.m_b, F_Y0), F_Y0 - 20.0]
    py_ns = py_ns_per_call(step, (x0, u0, PRM.as_vector(), 1e-3), args.py_calls, args.reps)
    dm_args = [ca.DM(a) for a in (x0, u0, PRM.as_vector(), 1e-3)]
    py_dm = py_ns_per_call(step.call, (dm_args,), args.py_calls, args.reps)
    xs = ca.SX.sym("x", 4)
    ident = ca.Function("identity", [xs], [xs])
    overhead = py_ns_per_call(ident, (x0,), args.py_calls, args.reps)
    c, py, dm, ov = (statistics.median(v) for v in (c_ns, py_ns, py_dm, overhead))
    print(f"prm_step (method '{STEP_METHOD}', {step.n_instructions()} SX instructions), "
          f"median of {args.reps} repetitions")
    print(f"  generated C, gcc -O2     {c:10.1f} ns/call  ({args.calls} calls per repetition)")
    print(f"  CasADi from Python       {py:10.1f} ns/call  ({args.py_calls} calls per repetition)")
    print(f"    of which call overhead {ov:10.1f} ns/call  (identity Function, same call path)")
    print(f"  Function.call on DM args {dm:10.1f} ns/call  (inputs converted once beforehand)")
    print(f"  ratio Python / C         {py / c:10.1f}")
    print(f"  target <= 100 ns per C call: {'met' if c <= 100 else 'NOT met'}")


if __name__ == "__main__":
    main()
