"""Robustness campaign at the issue's scale: 10,000 plants × 3 controllers × 78 s at 1 kHz.

Runs the same campaign on the local process pool and on a 2-worker Dask local cluster, side by
side, and checks that both give identical per-plant results.  Target: ≤ 5 minutes each on the
2-core development machine.

    .venv/bin/python benchmarks/bench_campaign.py            # the full size (~4 min in all)
    .venv/bin/python benchmarks/bench_campaign.py --n-plants 1000 --duration 10   # quick look
    .venv/bin/python benchmarks/bench_campaign.py --target physical --n-plants 1000
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from imrac.campaign import CampaignSpec, run_campaign


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n-plants", type=int, default=10_000)
    p.add_argument("--duration", type=float, default=78.0)
    p.add_argument("--chunk", type=int, default=500)
    p.add_argument("--executors", default="local,dask-local")
    p.add_argument("--target", choices=["coefficients", "physical"], default="coefficients")
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    spec = CampaignSpec(n_plants=args.n_plants, duration_s=args.duration, chunk=args.chunk,
                        seed=0, target=args.target)  # fmt: skip
    # Joint simulations: coefficients run hip and knee separately; physical runs them together
    # on one leg (counted as two joints, so the rates compare per joint).
    sims = spec.n_plants * len(spec.controllers) * 2
    periods = sims * round(spec.duration_s / spec.dt)
    print(f"perturbation target: {spec.target}")
    print(f"{spec.n_plants} plants × {len(spec.controllers)} controllers × {spec.duration_s:g} s "
          f"at {1 / spec.dt:g} Hz = {sims:,} joint simulations, {periods:,} periods; "
          f"{os.cpu_count()} CPUs; load {os.getloadavg()[0]:.2f}")  # fmt: skip
    rows = {}
    tables = {}
    for ex in args.executors.split(","):
        t0 = time.perf_counter()
        r = run_campaign(spec, executor=ex, progress=None)
        wall = time.perf_counter() - t0
        rows[ex] = {"wall_s": wall, "plant_sims_per_s": sims / wall,
                    "periods_per_s": periods / wall, "failed": len(r.failed)}  # fmt: skip
        tables[ex] = r.table
        full = (spec.n_plants, spec.duration_s, spec.target) == (10_000, 78.0, "coefficients")
        verdict = (
            ("met" if wall <= 300 else f"NOT met ({wall / 300:.2f}x)")
            if full
            else ("n/a (the target is for 10,000 plants × 78 s, coefficients)")
        )
        print(f"{ex:<11} wall {wall:7.1f} s  {sims / wall:8.1f} joint-sims/s  "
              f"{periods / wall / 1e6:6.2f} M periods/s  target ≤ 300 s: {verdict}")  # fmt: skip
    names = list(tables)
    if len(names) == 2:
        a, b = (tables[n] for n in names)
        same = all(np.array_equal(a[k], b[k], equal_nan=True) for k in a)
        print(f"identical per-plant results across executors: {same}")
        ratio = rows[names[1]]["wall_s"] / rows[names[0]]["wall_s"]
        print(f"{names[1]} / {names[0]} wall-time ratio: {ratio:.2f}")
        rows["identical"] = same  # type: ignore[assignment]
    if args.json:
        print(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
