"""Benchmark: one generated-C ``ctrl_step`` (estimator correction, LQR law, limits, prediction
with the generated ``prm_advance``). Target: <= 2 us per call on this machine (LQR).

The C side is timed inside a small C driver (:func:`panto_casadi.controller.c_code.time_step`:
clock_gettime around N calls, several repetitions, median; the state is fed back and the
measurements move, so nothing is hoisted). For scale, the same step through ctypes (what the
closed-loop simulation calls every 1 ms sample) and in Python (:mod:`.law`).

    python benchmarks/bench_control.py [--result results/dsa150/result.json] [--calls 200000]
                                       [--law lqr|harmonic]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from panto_casadi.controller import c_code
from panto_casadi.controller.design import design
from panto_casadi.controller.law import PyController
from panto_casadi.controller.options import LAWS, DesignOptions
from panto_casadi.models.prm import PRMParams
from panto_casadi.results import read_prm

#: The paper's Table 2 values, when no result.json is given or found.
TABLE2 = PRMParams(m_a=15.5, K_c=0.01, D_c=0.62, F_c=0.81, m_b=12.2, K_d=6.25e-5, D_d=0.9)
TARGET_NS = 2000.0


def _per_call(step, meas, n: int) -> float:
    t0 = time.perf_counter()
    for i in range(n):
        step(meas[i % len(meas)])
    return 1e9 * (time.perf_counter() - t0) / n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--result", type=Path, default=Path("results/dsa150/result.json"))
    ap.add_argument("--calls", type=int, default=200000)
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--law", choices=LAWS, default="lqr")
    args = ap.parse_args()
    prm = read_prm(args.result) if args.result.is_file() else TABLE2
    g = design(prm, 100.0, options=DesignOptions(law=args.law))
    with tempfile.TemporaryDirectory() as tmp:
        cdir = Path(tmp) / "c"
        c_code.write(g, cdir)
        c = c_code.time_step(cdir, args.calls, args.reps)
        lib = c_code.compile_library(cdir, Path(tmp) / c_code.LIBRARY)
        rng = np.random.default_rng(0)
        meas = np.column_stack([rng.normal(0, 1e-3, 1000), 100 + rng.normal(0, 20, 1000)])
        ct = c_code.CController(lib)
        ct.set_line(160 / 3.6, 60.0, 6.25)  # past the speed gate
        ns_ctypes = _per_call(ct.step, meas, 50000)
        py = PyController(g)
        py.set_line(160 / 3.6, 60.0, 6.25)
        ns_py = _per_call(py.step, meas, 2000)
    print(f"PRM {'of ' + str(args.result) if args.result.is_file() else 'of Table 2'}; "
          f"{args.law} law, {g.n_xi} law states, {2 * g.n_harmonics} phasor states, delay "
          f"{g.delay_steps} samples")
    print(f"ctrl_step in C   median {c['median_ns']:8.1f} ns (min {c['min_ns']:.1f}, "
          f"{c['reps']} x {c['calls']} calls); target <= {TARGET_NS:.0f} ns: "
          f"{'met' if c['median_ns'] <= TARGET_NS else 'NOT met'}")
    print(f"ctrl_set_line in C      {c['set_line_ns']:8.1f} ns per call (the speed input)")
    print(f"through ctypes          {ns_ctypes:8.1f} ns per call (the closed-loop simulation)")
    print(f"Python (law.py)         {ns_py:8.1f} ns per call")


if __name__ == "__main__":
    main()
