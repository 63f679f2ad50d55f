#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Fixed point against the double reference: the same replay, seed and settings in both scalars.

Runs `lodestone replay --scalar fixed` and `--scalar double` on each trace (all beacons, same seed)
and reports, over the rows both emit at the same t, the p50/p80/max of the 3-D and horizontal
position difference. With --max-p80 M it exits 1 when any trace's 3-D p80 reaches M metres.

usage: scalar_diff.py --bin build/bin/lodestone --out DIR [--seed S] [--particles N]
                      [--max-p80 M] [--json FILE] TRACE_DIR ...
"""
import argparse
import concurrent.futures as cf
import json
import math
import os
import subprocess
import sys


def read(path):
    rows = {}
    with open(path) as f:
        cols = f.readline().strip().split(",")
        it, ix, iy, iz = (cols.index(c) for c in ("t", "x", "y", "z"))
        for line in f:
            p = line.split(",")
            rows[p[it]] = (float(p[ix]), float(p[iy]), float(p[iz]))
    return rows


def pct(v, q):
    v = sorted(v)
    return v[min(len(v) - 1, int(math.ceil(q * len(v))) - 1)] if v else float("nan")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--seed", default="1")
    ap.add_argument("--particles", default="10000")
    ap.add_argument("--max-p80", type=float)
    ap.add_argument("--json")
    ap.add_argument("traces", nargs="+")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)

    jobs = []
    for tr in a.traces:
        name = os.path.basename(os.path.dirname(tr.rstrip("/"))) + "_" + os.path.basename(tr.rstrip("/"))
        for sc in ("fixed", "double"):
            out = os.path.join(a.out, f"{name}_{sc}.csv")
            jobs.append((name, sc, out, [a.bin, "replay", "--format", "slam3d", "--trace", tr,
                                         "--particles", a.particles, "--seed", a.seed,
                                         "--scalar", sc, "--out", out]))
    with cf.ThreadPoolExecutor(max_workers=2) as ex:
        for (name, sc, out, cmd), r in zip(jobs, ex.map(
                lambda j: subprocess.run(j[3], capture_output=True, text=True), jobs)):
            if r.returncode:
                sys.exit(f"scalar_diff: {' '.join(cmd)} failed:\n{r.stderr}")

    summary, ok = {}, True
    for tr in a.traces:
        name = os.path.basename(os.path.dirname(tr.rstrip("/"))) + "_" + os.path.basename(tr.rstrip("/"))
        f = read(os.path.join(a.out, f"{name}_fixed.csv"))
        d = read(os.path.join(a.out, f"{name}_double.csv"))
        common = [t for t in f if t in d]
        d3 = [math.dist(f[t], d[t]) for t in common]
        d2 = [math.dist(f[t][:2], d[t][:2]) for t in common]
        s = {"rows": len(common), "p50_3d": pct(d3, .5), "p80_3d": pct(d3, .8), "max_3d": max(d3),
             "p80_xy": pct(d2, .8)}
        summary[name] = s
        print(f"{name}: rows {s['rows']}  3-D p50 {s['p50_3d']:.4f}  p80 {s['p80_3d']:.4f}  "
              f"max {s['max_3d']:.3f} m   xy p80 {s['p80_xy']:.4f} m")
        if a.max_p80 is not None and not s["p80_3d"] < a.max_p80:
            print(f"scalar_diff: {name} p80 {s['p80_3d']:.4f} m is not below {a.max_p80} m")
            ok = False
    if a.json:
        with open(a.json, "w") as fj:
            json.dump(summary, fj, indent=1)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
