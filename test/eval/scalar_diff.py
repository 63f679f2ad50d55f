#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Fixed point against the double reference: the same replay, seed and settings in both scalars.

Runs `lodestone replay --scalar fixed` and `--scalar double` on each trace (all beacons, same seed)
and reports, over the rows both emit at the same t, the p50/p80/max of the 3-D and horizontal
position difference. With --max-p80 M it exits 1 when any trace's 3-D p80 reaches M metres.

With --seed-floor it also runs the fixed-point filter with seed S+1 and reports the same
statistics for fixed seed S against fixed seed S+1: the Monte-Carlo floor, the difference two
equally valid runs of the production filter show. With --max-ratio R it exits 1 when a trace's
fixed-vs-double p80 reaches R times that floor (where N particles cannot resolve a smaller
difference, this is the bound that means something).

With --perturb KEY=VALUE it also runs the double reference (seed S) with that one setting changed,
on top of every --set, and reports double against perturbed double. Changed by a hair (say
range_bias_m=0.2000001, every range 0.1 µm shorter: ten thousand times finer than the fixed-point
filter's 1-mm grid), it shows what any arithmetic that is not the reference's to the last bit
must expect, however exact (daemon/core/README.md, "Where it stands").

usage: scalar_diff.py --bin build/bin/lodestone --out DIR [--seed S] [--seeds K] [--particles N]
                      [--max-p80 M] [--seed-floor [--max-ratio R]] [--perturb KEY=VALUE]
                      [--json FILE]
                      [--set KEY=VALUE ...] TRACE_DIR ...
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


def compare(a, b):
    """Position differences over the rows two runs emit at the same t."""
    common = [t for t in a if t in b]
    if not common:
        sys.exit("scalar_diff: the two runs have no row time in common")
    d3 = [math.dist(a[t], b[t]) for t in common]
    d2 = [math.dist(a[t][:2], b[t][:2]) for t in common]
    return {"rows": len(common), "p50_3d": pct(d3, .5), "p80_3d": pct(d3, .8), "max_3d": max(d3),
            "p80_xy": pct(d2, .8)}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--seed", default="1")
    ap.add_argument("--seeds", type=int, default=1, metavar="K",
                    help="seeds S..S+K-1, reporting each and their means")
    ap.add_argument("--particles", default="10000")
    ap.add_argument("--max-p80", type=float)
    ap.add_argument("--seed-floor", action="store_true",
                    help="also compare fixed seed S with fixed seed S+1")
    ap.add_argument("--max-ratio", type=float, metavar="R",
                    help="fail when fixed-vs-double p80 reaches R times the seed floor's")
    ap.add_argument("--perturb", metavar="KEY=VALUE",
                    help="also compare double with double with this setting changed")
    ap.add_argument("--json")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="estimator setting for every run (lodestoned --config-keys)")
    ap.add_argument("traces", nargs="+")
    a = ap.parse_args()
    if a.max_ratio is not None and not a.seed_floor:
        ap.error("--max-ratio needs --seed-floor")
    os.makedirs(a.out, exist_ok=True)

    if a.seeds < 1:
        ap.error("--seeds: at least 1")
    seeds = [str(int(a.seed) + i) for i in range(a.seeds)]

    def tag(kind, i):
        """A run's file tag; one seed keeps the names it always had."""
        if a.seeds == 1:
            return {"fixed": "fixed", "double": "double"}[kind] if i == 0 else "fixed_seed2"
        return f"{kind}_s{int(a.seed) + i}"

    runs = []
    for i, sd in enumerate(seeds):
        runs += [(tag("fixed", i), sd, "fixed"), (tag("double", i), sd, "double")]
    if a.seed_floor:
        runs.append((tag("fixed", a.seeds), str(int(a.seed) + a.seeds), "fixed"))
    if a.perturb:
        if "=" not in a.perturb:
            ap.error("--perturb: expected KEY=VALUE")
        runs.append(("double_perturbed", a.seed, "double", ["--set", a.perturb]))
    jobs = []
    for tr in a.traces:
        name = os.path.basename(os.path.dirname(tr.rstrip("/"))) + "_" + os.path.basename(tr.rstrip("/"))
        for tg, seed, sc, *more in runs:
            out = os.path.join(a.out, f"{name}_{tg}.csv")
            jobs.append((name, tg, out, [a.bin, "replay", "--format", "slam3d", "--trace", tr,
                                         "--particles", a.particles, "--seed", seed,
                                         "--scalar", sc, "--out", out] +
                         [x for kv in a.set for x in ("--set", kv)] + (more[0] if more else [])))
    with cf.ThreadPoolExecutor(max_workers=2) as ex:
        for (name, sc, out, cmd), r in zip(jobs, ex.map(
                lambda j: subprocess.run(j[3], capture_output=True, text=True), jobs)):
            if r.returncode:
                sys.exit(f"scalar_diff: {' '.join(cmd)} failed:\n{r.stderr}")

    summary, ok = {}, True
    for tr in a.traces:
        name = os.path.basename(os.path.dirname(tr.rstrip("/"))) + "_" + os.path.basename(tr.rstrip("/"))
        def csv(tg):
            return read(os.path.join(a.out, f"{name}_{tg}.csv"))
        per = []
        for i, sd in enumerate(seeds):
            f = csv(tag("fixed", i))
            s = compare(f, csv(tag("double", i)))
            print(f"{name}: fixed vs double: rows {s['rows']}  3-D p50 {s['p50_3d']:.4f}  "
                  f"p80 {s['p80_3d']:.4f}  max {s['max_3d']:.3f} m   xy p80 {s['p80_xy']:.4f} m"
                  + (f"   (seed {sd})" if a.seeds > 1 else ""))
            if a.seed_floor:
                fl = compare(f, csv(tag("fixed", i + 1)))
                s["seed_floor"] = fl
                print(f"{name}: fixed seed {sd} vs seed {int(sd) + 1}: rows {fl['rows']}  "
                      f"3-D p50 {fl['p50_3d']:.4f}  p80 {fl['p80_3d']:.4f}  max {fl['max_3d']:.3f} m"
                      f"   (fixed vs double p80 = {s['p80_3d'] / fl['p80_3d']:.2f} x the floor)")
            per.append(s)
        if a.perturb:
            pf = compare(csv(tag("double", 0)), csv("double_perturbed"))
            per[0]["perturbed"] = dict(pf, setting=a.perturb)
            head = f"{name}: double vs double with {a.perturb}"
            print(f"{head}: identical" if pf["max_3d"] == 0 else
                  f"{head}: rows {pf['rows']}  3-D p50 {pf['p50_3d']:.4f}  p80 {pf['p80_3d']:.4f}  "
                  f"max {pf['max_3d']:.3f} m   xy p80 {pf['p80_xy']:.4f} m" +
                  (f"   (fixed vs double p80 = {per[0]['p80_3d'] / pf['p80_3d']:.2f} x this)"
                   if pf["p80_3d"] > 0 else ""))
        p80 = sum(x["p80_3d"] for x in per) / len(per)
        floor = (sum(x["seed_floor"]["p80_3d"] for x in per) / len(per)) if a.seed_floor else None
        if a.seeds == 1:
            summary[name] = per[0]
        else:
            summary[name] = {"seeds": per, "mean_p80_3d": p80, "mean_seed_floor_p80_3d": floor}
            xy = sum(x["p80_xy"] for x in per) / len(per)
            print(f"{name}: seeds {seeds[0]}-{seeds[-1]}: fixed vs double p80 mean {p80:.4f} m "
                  f"(xy {xy:.4f} m)" + (f", seed floor p80 mean {floor:.4f} m "
                                       f"({p80 / floor:.2f} x)" if floor else ""))
        what = "p80" if a.seeds == 1 else "mean p80"
        if a.max_p80 is not None and not p80 < a.max_p80:
            print(f"scalar_diff: FAIL {name} {what} {p80:.4f} m is not below {a.max_p80} m")
            ok = False
        if floor and a.max_ratio is not None and not p80 < a.max_ratio * floor:
            print(f"scalar_diff: FAIL {name} fixed vs double {what} {p80:.4f} m is not "
                  f"below {a.max_ratio} x the seed floor {floor:.4f} m")
            ok = False
    if a.json:
        with open(a.json, "w") as fj:
            json.dump(summary, fj, indent=1)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
