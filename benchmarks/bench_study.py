"""Design-study engines: the efficiency of the local pool on 2 workers against 1, and the
per-variant overhead of the Dask path (a LocalCluster of 2 worker processes on 127.0.0.1) over
the local pool on 2 workers.

    python benchmarks/bench_study.py [--variants 16] [--horizon 20] [--no-dask]

The variants are a grid of the contact-force step (step.delta_Fy), which leaves the PAM's
compiled time step unchanged: every variant does the same work (steps, identification) in
every run, with no compilation that a later run would find cached. Times are whole studies
(run_study: workers' start-up included; for Dask from connecting the client, the cluster
being up as a real one would be), after one untimed warm-up variant. Targets: efficiency
T1 / (2 T2) >= 85 %, Dask overhead (T_dask - T2) / T2 <= 5 %. With --repeat R the three runs
are interleaved R times and the shortest of each is taken.

The machine's load average is printed beside them: on a shared machine the figures are only as
good as its quiet. Less sensitive to other jobs is each engine's own overhead per variant,
(workers x wall - the variants' summed task time) / variants: the time a worker was not
running a variant (start-up, dispatch, results, the idle tail of the last round).
"""

from __future__ import annotations

import argparse
import math
import os
import time
from pathlib import Path

from panto_casadi import config
from panto_casadi.pipeline import run_study, run_variant
from panto_casadi.studies import design as dm
from panto_casadi.studies.engines import DaskEngine, LocalEngine
from panto_casadi.studies.runner import FIELDS

ROOT = Path(__file__).resolve().parents[1]


def cells(rows):
    return [[repr(r[f]) for f in ("variant", *FIELDS) if f != "wall_s"] for r in rows]


def timed(label, data, design, cfg, engine, workers):
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    res = run_study(data, design, engine, cfg=cfg)
    wall = time.perf_counter() - t0
    busy = sum(r["wall_s"] for r in res.rows)
    n_ok = sum(r["status"] == "ok" for r in res.rows)
    idle = (workers * wall - busy) / len(design)
    print(f"  {label:<30} {wall:7.1f} s  {wall / len(design):5.2f} s/variant  task time "
          f"{busy:6.1f} s  engine overhead {idle:+.3f} s/variant  {n_ok}/{len(design)} ok  "
          f"load {load:.1f}", flush=True)
    return wall, res.rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", type=int, default=16)
    ap.add_argument("--horizon", type=float, default=20.0, help="step.horizon [s] (20)")
    ap.add_argument("--repeat", type=int, default=1, help="interleaved repetitions (1)")
    ap.add_argument("--no-dask", action="store_true", help="skip the LocalCluster run")
    args = ap.parse_args()

    data = config.read_yaml(ROOT / "configs" / "dsa150.yaml")
    data["step"]["horizon"] = args.horizon
    cfg = config.from_dict(data, source=ROOT / "configs" / "dsa150.yaml")
    data["name"] = cfg.name
    design = dm.grid([dm.parse_vary(cfg, f"step.delta_Fy=-28:-12:{args.variants}")])
    print(f"{len(design)} variants (step.delta_Fy -28..-12 N), horizon {args.horizon:g} s, "
          f"{os.cpu_count()} cores")
    run_variant(dm.variant(data, design, 0, cfg))  # warm-up: imports, compile cache

    cluster = None
    if not args.no_dask:
        from distributed import LocalCluster

        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None)
    t1 = t2 = t3 = math.inf
    rows = []
    try:
        for _ in range(args.repeat):
            w, r = timed("local pool, 1 worker (here)", data, design, cfg, LocalEngine(1), 1)
            t1, rows = min(t1, w), rows + [r]
            w, r = timed("local pool, 2 workers", data, design, cfg, LocalEngine(2), 2)
            t2, rows = min(t2, w), rows + [r]
            if cluster is not None:
                t0 = time.perf_counter()
                engine = DaskEngine(cluster.scheduler_address)  # connecting is part of it
                connect = time.perf_counter() - t0
                try:
                    w, r = timed("Dask LocalCluster, 2 workers", data, design, cfg, engine, 2)
                finally:
                    engine.close()
                t3, rows = min(t3, w + connect), rows + [r]
    finally:
        if cluster is not None:
            cluster.close()
    eff = t1 / (2 * t2)
    print(f"efficiency on 2 workers: T1 / (2 T2) = {t1:.1f} / (2 x {t2:.1f}) = "
          f"{100 * eff:.1f} % (target >= 85 %: {'met' if eff >= 0.85 else 'not met'})")
    if cluster is not None:
        over = (t3 - t2) / t2
        print(f"Dask path over the local pool: ({t3:.1f} - {t2:.1f}) / {t2:.1f} = "
              f"{100 * over:+.1f} % = {(t3 - t2) / len(design):+.3f} s per variant "
              f"(target <= 5 %: {'met' if over <= 0.05 else 'not met'})")
    same = all(cells(r) == cells(rows[0]) for r in rows)
    print(f"rows identical across all runs and engines (bit for bit): {same}")
    assert not any(math.isnan(r["m_a"]) for r in rows[0])


if __name__ == "__main__":
    main()
