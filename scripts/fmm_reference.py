#!/usr/bin/env python3
"""Regenerate the scikit-fmm reference fixtures in tests/fixtures/fmm/.

Installs nothing. Needs `pip install scikit-fmm numpy`. Run from the repository root:

    python3 scripts/fmm_reference.py

Each case is a pair of files:
- `<name>.json`: {"name", "rows", "cols", "cell_size", "goals": [[row, col], ...],
  "obstacle_runs": [n_free, n_blocked, n_free, ...]} (row-major run lengths, starting with a
  free run, possibly 0), plus "skfmm_version" and "order".
- `<name>.f32`: rows*cols little-endian float32 distances in metres from skfmm.distance with
  its default second order; NaN where skfmm masks the cell (an obstacle, or unreachable from
  every goal).
- `<name>.o1.f32`: the same with `order=1`, the scheme our solver implements.

The distances follow SemExp's planner call: phi = 1 on free cells, 0 on goal cells, masked on
obstacles, `skfmm.distance(phi, dx=cell_size)` (SemExp uses the default, second order).
Grids come from a seeded numpy Generator, so reruns give identical files.
"""

import json
import os
import sys

import numpy as np
import skfmm

CELL = 0.05
OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "fixtures", "fmm")


def runs(mask):
    """Row-major run lengths of a boolean obstacle mask, starting with a free run."""
    flat = mask.ravel().astype(np.int8)
    out = []
    current, count = 0, 0
    for v in flat:
        if v == current:
            count += 1
        else:
            out.append(count)
            current, count = v, 1
    out.append(count)
    return [int(x) for x in out]


def reference(obstacles, goals, cell_size, order=2):
    """skfmm distances (metres) with NaN on masked cells."""
    phi = np.ma.MaskedArray(np.ones(obstacles.shape), mask=obstacles.copy())
    for r, c in goals:
        phi[r, c] = 0.0  # assigning unmasks, exactly as SemExp does
    d = skfmm.distance(phi, dx=cell_size, order=order)
    return np.ma.filled(d.astype(np.float64), np.nan).astype("<f4")


def random_rectangles(rng, rows, cols, count, max_side):
    m = np.zeros((rows, cols), dtype=bool)
    for _ in range(count):
        h, w = rng.integers(3, max_side, size=2)
        r, c = rng.integers(0, rows - h), rng.integers(0, cols - w)
        m[r : r + h, c : c + w] = True
    return m


def maze(rows, cols):
    """Walls every 20 rows with a gap alternating left/right: a long serpentine corridor."""
    m = np.zeros((rows, cols), dtype=bool)
    for i, r in enumerate(range(20, rows - 5, 20)):
        m[r : r + 3, :] = True
        if i % 2 == 0:
            m[r : r + 3, cols - 14 : cols - 4] = False
        else:
            m[r : r + 3, 4:14] = False
    return m


def cases():
    rng = np.random.default_rng(20240607)
    out = []
    obst = random_rectangles(rng, 120, 160, 25, 22)
    goal = (5, 5)
    obst[goal] = False
    out.append(("rectangles_point", obst, [goal]))

    obst = maze(120, 160)
    out.append(("maze_point", obst, [(110, 150)]))

    obst = random_rectangles(rng, 120, 160, 30, 18)
    goals = [(r, c) for r in range(58, 63) for c in range(78, 83)] + [(3, 150), (115, 10)]
    for g in goals:
        obst[g] = False
    out.append(("rectangles_multi_goal", obst, goals))

    # A wall with a doorway and a disconnected closed room (unreachable cells).
    obst = np.zeros((120, 160), dtype=bool)
    obst[:, 80:84] = True
    obst[50:62, 80:84] = False
    obst[10:40, 120:150] = True
    obst[14:36, 124:146] = False
    goals = [(100, c) for c in range(10, 40)]  # a line goal, as a frontier would be
    out.append(("wall_door_line_goal", obst, goals))
    return out


def main():
    os.makedirs(OUT, exist_ok=True)
    for name, obst, goals in cases():
        d = reference(obst, goals, CELL)
        d1 = reference(obst, goals, CELL, order=1)
        header = {
            "name": name,
            "rows": int(obst.shape[0]),
            "cols": int(obst.shape[1]),
            "cell_size": CELL,
            "goals": [[int(r), int(c)] for r, c in goals],
            "obstacle_runs": runs(obst),
            "skfmm_version": skfmm.__version__,
            "orders": {"f32": 2, "o1.f32": 1},
        }
        with open(os.path.join(OUT, name + ".json"), "w") as f:
            json.dump(header, f)
            f.write("\n")
        d.tofile(os.path.join(OUT, name + ".f32"))
        d1.tofile(os.path.join(OUT, name + ".o1.f32"))
        reach = np.isfinite(d).sum()
        print(f"{name}: {obst.shape}, {obst.sum()} obstacle cells, {reach} reachable", file=sys.stderr)


if __name__ == "__main__":
    main()
