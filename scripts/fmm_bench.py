#!/usr/bin/env python3
"""Time skfmm.distance on FMM case headers (the JSON format of tests/fixtures/fmm/).

Installs nothing; needs `pip install scikit-fmm numpy`. `benches/fmm.rs` calls it with the
same grids it times, so both numbers come from one run on one machine:

    python3 scripts/fmm_bench.py CASE.json [CASE.json ...]

Prints one JSON object: {name: {"order2_ms": median, "order1_ms": median}}. The call is the
SemExp one: phi = 1 on free cells, 0 on goal cells, masked on obstacles.
"""

import json
import sys
import time

import numpy as np
import skfmm


def load(path):
    with open(path) as f:
        h = json.load(f)
    flat = np.zeros(h["rows"] * h["cols"], dtype=bool)
    pos = 0
    for k, run in enumerate(h["obstacle_runs"]):
        if k % 2 == 1:
            flat[pos : pos + run] = True
        pos += run
    return h, flat.reshape(h["rows"], h["cols"])


def median_ms(fn, reps):
    times = []
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t) * 1e3)
    return float(np.median(times))


def main():
    out = {}
    for path in sys.argv[1:]:
        h, obst = load(path)

        def run(order, h=h, obst=obst):
            # Building phi is part of the per-step cost in SemExp's planner too.
            phi = np.ma.MaskedArray(np.ones(obst.shape), mask=obst.copy())
            for r, c in h["goals"]:
                phi[r, c] = 0.0
            skfmm.distance(phi, dx=h["cell_size"], order=order)

        reps = 5 if h["rows"] * h["cols"] > 100_000 else 20
        out[h["name"]] = {"order2_ms": median_ms(lambda: run(2), reps), "order1_ms": median_ms(lambda: run(1), reps)}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
