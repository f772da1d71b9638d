"""Benchmark: 20 s of the default PAM step response at 1 ms (20 000 implicit-midpoint steps with
complementarity friction). Target: <= 0.2 s for the simulation on a 2-core machine (issue #20).

Prints the median over several runs of the compiled simulator (process CPU time and the load
average beside the wall time), the interior-point-only step interleaved with it, the one-off
build and JIT compile time, one run in CasADi's virtual machine for comparison and, when
valgrind is installed, callgrind's count of machine instructions per step of the generated C
(the figure a loaded machine cannot disturb; 2,000 steps from the step's start, damped).

    python benchmarks/bench_pam_step.py [--runs 7] [--config configs/dsa150.yaml]
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import casadi as ca

from panto_casadi import config, pipeline
from panto_casadi.simulation import pam_step as pam_step_mod
from panto_casadi.simulation.friction import build_simulator
from panto_casadi.simulation.pam_forces import pam_step

ROOT = Path(__file__).resolve().parents[1]

DRIVER = r"""
#include <stdlib.h>
#include "pam_step.h"

int main(int argc, char** argv) {
  long n = atol(argv[1]), i;
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  pam_step_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  const casadi_real** arg = malloc(sizeof(casadi_real*) * sz_arg);
  casadi_real** res = malloc(sizeof(casadi_real*) * sz_res);
  casadi_int* iw = malloc(sizeof(casadi_int) * (sz_iw + 1));
  casadi_real* w = malloc(sizeof(casadi_real) * sz_w);
  double x[2][6] = {{Q0, Q1, 0, 0, 0, 0}}, u[2] = {FY, 1.0}, h = H, r;
  for (i = 0; i < n; ++i) {  /* ping-pong between two state buffers: no aliasing */
    double *a = x[i & 1], *b = x[(i + 1) & 1];
    arg[0] = a; arg[1] = a + 2; arg[2] = a + 4; arg[3] = u; arg[4] = &h;
    res[0] = b; res[1] = b + 2; res[2] = b + 4; res[3] = &r;
    pam_step(arg, res, iw, w, 0);
  }
  return x[n & 1][0] > 10.0;  /* use the result */
}
"""


def instructions_per_step(step: ca.Function, q0, f_y: float, h: float,
                          steps: int = 2000) -> float | None:
    """Machine instructions per call of the generated C step (gcc -O2, as the JIT compiles
    it), counted by callgrind inside ``pam_step`` (inclusive: libm's sin/cos/atan2 too), over
    ``steps`` steps of the damped step response; None without gcc or valgrind."""
    if not all(shutil.which(t) for t in ("gcc", "valgrind", "callgrind_annotate")):
        return None
    with tempfile.TemporaryDirectory() as d:
        gen = ca.CodeGenerator("pam_step.c", {"with_header": True})
        gen.add(step)
        gen.generate(d + os.sep)
        src = DRIVER
        for k, v in {"Q0": repr(q0[0]), "Q1": repr(q0[1]), "FY": repr(f_y), "H": repr(h)}.items():
            src = src.replace(k, v)
        (Path(d) / "drive.c").write_text(src)
        subprocess.run(["gcc", "-O2", "-o", "drive", "drive.c", "pam_step.c", "-lm"], cwd=d,
                       check=True)
        subprocess.run(["valgrind", "--tool=callgrind", "--callgrind-out-file=cg.out",
                        "--toggle-collect=pam_step", "./drive", str(steps)], cwd=d,
                       capture_output=True, check=True)
        text = subprocess.run(["callgrind_annotate", "cg.out"], cwd=d, capture_output=True,
                              text=True, check=True).stdout
    total = next(line for line in text.splitlines() if "PROGRAM TOTALS" in line)
    return float(total.split()[0].replace(",", "")) / steps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", type=Path, default=ROOT / "configs" / "dsa150.yaml")
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--no-vm", action="store_true", help="skip the slow virtual-machine run")
    args = ap.parse_args()
    cfg = config.load(args.config)
    t0 = time.perf_counter()
    setup = pipeline.build_pam(cfg)
    model, op = setup.model, setup.op
    t_model = time.perf_counter() - t0
    n = int(round(cfg.step.horizon / cfg.step.sample))
    args_sim = ([op.alpha1, op.y], [0, 0], [0, 0], [op.contact_force + cfg.step.delta_Fy, 1.0],
                cfg.step.sample)

    with tempfile.TemporaryDirectory() as cache:  # an empty cache: the first run's cost
        os.environ["PANTO_CASADI_CACHE"] = cache
        t0 = time.perf_counter()
        build_simulator(pam_step(model), n, jit=True)
        t_compile = time.perf_counter() - t0
        t0 = time.perf_counter()
        sim = build_simulator(pam_step(model), n, jit=True)
        t_cached = time.perf_counter() - t0
    # the interior-point iteration alone (issue #11's step), interleaved with the default one
    sim_ip = build_simulator(pam_step(model, predictor=False), n, jit=True)
    # what the commands run: the compiled 250-step chunks from the keyed cache
    t0 = time.perf_counter()
    sim_run = pam_step_mod._simulator(model, n, True)
    t_run_build = time.perf_counter() - t0
    walls, cpus, cpus_ip, walls_run, cpus_run = [], [], [], [], []
    for _ in range(args.runs):
        t0, c0 = time.perf_counter(), time.process_time()
        sim(*args_sim)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
        c0 = time.process_time()
        sim_ip(*args_sim)
        cpus_ip.append(time.process_time() - c0)
        t0, c0 = time.perf_counter(), time.process_time()
        sim_run(*args_sim)
        walls_run.append(time.perf_counter() - t0)
        cpus_run.append(time.process_time() - c0)
    med = statistics.median(walls)
    with open("/proc/loadavg") as f:
        load = " ".join(f.read().split()[:3])
    print(f"PAM step, {cfg.step.horizon:g} s at {cfg.step.sample * 1e3:g} ms = {n} steps")
    print(f"  model + steady state      {t_model:8.3f} s")
    print(f"  build + compile           {t_compile:8.3f} s (first run of a pantograph)")
    print(f"  build, library cached     {t_cached:8.3f} s (later runs)")
    print(f"  compiled simulation       {med:8.3f} s median of {args.runs} "
          f"(min {min(walls):.3f}, max {max(walls):.3f}); {1e6 * med / n:.1f} us/step; "
          f"CPU {statistics.median(cpus):.3f} s (min {min(cpus):.3f}); load average {load}; "
          f"target <= 0.2 s: {'met' if med <= 0.2 else 'NOT met'}")
    med_run = statistics.median(walls_run)
    print(f"  as the commands run it    {med_run:8.3f} s median (compiled 250-step chunks from "
          f"the keyed cache, ready in {t_run_build:.3f} s); CPU "
          f"{statistics.median(cpus_run):.3f} s; target <= 0.2 s: "
          f"{'met' if med_run <= 0.2 else 'NOT met'}")
    print(f"  interior point every step  CPU {statistics.median(cpus_ip):.3f} s median "
          f"(min {min(cpus_ip):.3f}): the step without the stick/slip pattern predictor")
    ir = instructions_per_step(pam_step(model), args_sim[0], args_sim[3][0], cfg.step.sample)
    if ir is not None:
        print(f"  generated C step          {ir:8.0f} machine instructions per step (callgrind, "
              "libm included)")
    if not args.no_vm:
        vm = build_simulator(pam_step(model), n, jit=False)
        t0 = time.perf_counter()
        vm(*args_sim)
        t_vm = time.perf_counter() - t0
        print(f"  virtual machine (no JIT)  {t_vm:8.3f} s, one run; compiled is "
              f"{t_vm / med:.1f}x faster")


if __name__ == "__main__":
    main()
