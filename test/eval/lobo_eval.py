#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Leave-one-beacon-out evaluation of `lodestone replay` with the shared scorer.

For every trace and every beacon k of its deploy.csv, runs
    lodestone replay --format slam3d --trace DIR --exclude-beacon k --out OUT/<trace>/est_k.csv
(two at a time), then scores all runs with ../shared/eval/lobo.py --debias, and reports per
trace: the debiased LOBO p80 and the share of estimate rows whose z lies in the height band.
Writes a JSON summary.

With --start-after S every replay starts afresh S seconds after the trace's first range
(`--start-at`: the phone relocalizes there, knowing nothing of what came before) and is scored
from 10 s after that; a full run scored over the same window (--skip S + 10) is what to compare
it with (`../shared/eval/lobo.py --debias --skip S+10` on the full run's estimates).

With --max-p80 M and/or --min-height-share F it is a check: it exits 1, naming what was missed,
when a trace's debiased LOBO p80 is above M metres or its share of z inside the band is below F
(the measured numbers are printed either way).

usage: lobo_eval.py --bin build/bin/lodestone --out DIR [--json FILE] [--particles N]
                    [--seed S] [--scalar fixed|double] [--set KEY=VALUE ...]
                    [--start-after S] [--max-p80 M] [--min-height-share F] TRACE_DIR ...
"""
import argparse
import concurrent.futures as cf
import json
import os
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
SCORER = os.path.normpath(os.path.join(HERE, "..", "..", "..", "shared", "eval", "lobo.py"))


def beacons(trace):
    ids = []
    with open(os.path.join(trace, "deploy.csv")) as f:
        for line in f:
            p = line.strip().split(",")
            if len(p) >= 4:
                ids.append(int(p[0]))
    return ids


def height_share(path, lo, hi, skip_t):
    n = inside = 0
    with open(path) as f:
        cols = f.readline().strip().split(",")
        it, iz = cols.index("t"), cols.index("z")
        for line in f:
            p = line.split(",")
            if float(p[it]) < skip_t:
                continue
            n += 1
            inside += lo <= float(p[iz]) <= hi
    return inside / n if n else float("nan")


def first_uwb_time(trace):
    with open(os.path.join(trace, "uwb.csv")) as f:
        return float(f.readline().split(",")[0])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--json")
    ap.add_argument("--particles", default="10000")
    ap.add_argument("--seed", default="1")
    ap.add_argument("--scalar", default="fixed")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="estimator setting passed to every replay")
    ap.add_argument("--start-after", type=float, default=0.0, metavar="S",
                    help="start every replay afresh S seconds after the first range")
    ap.add_argument("--max-p80", type=float, metavar="M",
                    help="fail when a trace's debiased LOBO p80 exceeds M metres")
    ap.add_argument("--min-height-share", type=float, metavar="F",
                    help="fail when less than this share of a trace's z lies in 0.7-1.8 m")
    ap.add_argument("traces", nargs="+")
    a = ap.parse_args()
    if not a.start_after >= 0:
        ap.error("--start-after: expected 0 or more seconds")

    runs = []
    for tr in a.traces:
        name = tr.rstrip("/").replace("/", "_").strip("._")
        d = os.path.join(a.out, name)
        os.makedirs(d, exist_ok=True)
        for k in beacons(tr):
            runs.append((tr, k, os.path.join(d, f"est_{k}.csv")))

    def run(job):
        tr, k, out = job
        cmd = [a.bin, "replay", "--format", "slam3d", "--trace", tr, "--exclude-beacon", str(k),
               "--particles", a.particles, "--seed", a.seed, "--scalar", a.scalar, "--out", out,
               "--quiet"] + [x for kv in a.set for x in ("--set", kv)]
        if a.start_after > 0:
            cmd += ["--start-at", repr(first_uwb_time(tr) + a.start_after)]
        subprocess.run(cmd, check=True)

    with cf.ThreadPoolExecutor(a.jobs) as ex:
        for i, _ in enumerate(ex.map(run, runs)):
            if sys.stderr.isatty():
                print(f"\rlobo: {i + 1}/{len(runs)} replays", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)

    summary, missed = {}, []
    for tr in a.traces:
        name = tr.rstrip("/").replace("/", "_").strip("._")
        d = os.path.join(a.out, name)
        js = os.path.join(d, "lobo.json")
        skip = a.start_after + 10.0
        res = subprocess.run([sys.executable, SCORER, "--debias", "--skip", repr(skip), "--json",
                              js, "--trace", tr, os.path.join(d, "est_{k}.csv")], check=True,
                             capture_output=True, text=True)
        with open(js) as f:
            s = json.load(f)[tr]
        t0 = first_uwb_time(tr) + skip
        hs = [height_share(os.path.join(d, f"est_{k}.csv"), 0.7, 1.8, t0) for k in beacons(tr)]
        summary[tr] = {"lobo_p80_m": s["p80"], "lobo_median_m": s["median"],
                       "lobo_p95_m": s["p95"], "n": s["n"],
                       "height_in_band": sum(hs) / len(hs)}
        share = sum(hs) / len(hs)
        print(f"{tr}: debiased LOBO p80 {s['p80']:.3f} m (median {s['median']:.3f}, "
              f"p95 {s['p95']:.3f}, n {s['n']}); z in 0.7-1.8 m: {100 * share:.1f}%")
        if a.max_p80 is not None and not s["p80"] <= a.max_p80:
            missed.append(f"{tr}: debiased LOBO p80 {s['p80']:.3f} m is above {a.max_p80} m")
        if a.min_height_share is not None and not share >= a.min_height_share:
            missed.append(f"{tr}: z inside 0.7-1.8 m {100 * share:.1f}% of the time, "
                          f"below {100 * a.min_height_share:.1f}%")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(summary, f, indent=1)
    for m in missed:
        print(f"lobo_eval: FAIL {m}")
    return 1 if missed else 0


if __name__ == "__main__":
    sys.exit(main())
