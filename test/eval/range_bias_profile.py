#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Which constant range bias do a recording's ranges support? A profile of the fit's evidence.

Every UWB range carries a constant offset from the antennas' delays (the slam3d README says
"roughly +0.2 m"; `range_bias_m`, subtracted from every range). Where the beacons hang above the
phone, a wrong offset does not show as a worse position so much as a wrong height: ranges that
read short lift the phone toward the beacons' plane until the height prior stops it. The
debiased LOBO score cannot see that (it takes each beacon's constant out), so this measures it
from the ranges themselves.

For each bias b and seed it runs `lodestone replay --set range_bias_m=b` with the outlier gate
open (`gate_min_m=100`, so that every setting is scored on every range) and reads the summary's
"ranges' log-likelihood": the sum over ranges of ln p(r_k | r_1..k-1) under the filter, the
evidence for that model of the ranges (each range's likelihood relative to the range model's
peak, so the same constant for every b). It prints, per trace, the log-likelihood (mean over
seeds), the mean height and the share of rows with z inside 0.7-1.8 m (after the first 10 s),
and the b with the highest evidence, refined by a parabola through it and its neighbours.

Each input is a slam3d trace folder or a session's recording from lodestoned (a file, from
`lodestone recording export`): a deployer's own walk through the site, replayed as recorded.

usage: range_bias_profile.py --bin build/bin/lodestone --out DIR [--biases 0,0.05,...]
                             [--seeds K] [--json FILE] [--set KEY=VALUE ...] TRACE_DIR|FILE.lsr ...
"""
import argparse
import concurrent.futures as cf
import json
import os
import re
import subprocess
import sys

LL = re.compile(r"ranges' log-likelihood (-?[0-9.]+) over ([0-9]+) applied")


def replay(a, trace, bias, seed, out):
    # a folder is a slam3d trace; a file, a lodestone recording (`lodestone recording export`)
    fmt = "slam3d" if os.path.isdir(trace) else "lodestone"
    cmd = [a.bin, "replay", "--format", fmt, "--trace", trace, "--seed", str(seed),
           "--set", f"range_bias_m={bias}", "--set", "gate_min_m=100", "--out", out]
    for kv in a.set:
        cmd += ["--set", kv]
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"range_bias_profile: {' '.join(cmd)} failed:\n{p.stderr}")
    m = LL.search(p.stderr)
    if not m:
        sys.exit(f"range_bias_profile: no log-likelihood in the summary of {' '.join(cmd)}")
    zs = []
    with open(out) as f:
        cols = f.readline().strip().split(",")
        it, iz = cols.index("t"), cols.index("z")
        t0 = None
        for line in f:
            p_ = line.split(",")
            t = float(p_[it])
            t0 = t if t0 is None else t0
            if t >= t0 + 10:
                zs.append(float(p_[iz]))
    return float(m.group(1)), int(m.group(2)), zs


def refine(bs, ll):
    """The maximum of the parabola through the best b and its neighbours (b itself at an end)."""
    k = max(range(len(bs)), key=lambda i: ll[i])
    if k == 0 or k == len(bs) - 1:
        return bs[k]
    (x0, x1, x2), (y0, y1, y2) = bs[k - 1:k + 2], ll[k - 1:k + 2]
    den = (x0 - x1) * (x0 - x2) * (x1 - x2)
    a = (x2 * (y1 - y0) + x1 * (y0 - y2) + x0 * (y2 - y1)) / den
    b = (x2 * x2 * (y0 - y1) + x1 * x1 * (y2 - y0) + x0 * x0 * (y1 - y2)) / den
    return -b / (2 * a) if a < 0 else bs[k]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bin", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--biases", default="0,0.05,0.1,0.15,0.2,0.25,0.3,0.35",
                    help="comma-separated range_bias_m values [m]")
    ap.add_argument("--seeds", type=int, default=2, metavar="K", help="seeds 1..K per bias")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--json")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="more estimator settings for every replay")
    ap.add_argument("traces", nargs="+", help="slam3d trace folders or exported recordings")
    a = ap.parse_args()
    try:
        bs = sorted(float(v) for v in a.biases.split(","))
    except ValueError:
        sys.exit(f"range_bias_profile: --biases {a.biases!r}: not a list of numbers")
    if len(bs) < 1 or a.seeds < 1:
        sys.exit("range_bias_profile: give at least one bias and one seed")
    os.makedirs(a.out, exist_ok=True)
    report = {}
    for tr in a.traces:
        if not os.path.exists(tr):
            sys.exit(f"range_bias_profile: {tr}: no such trace folder or recording")
        name = os.path.normpath(tr).replace(os.sep, "_").strip("._")
        jobs = {}
        with cf.ThreadPoolExecutor(max_workers=a.jobs) as ex:
            for b in bs:
                for s in range(1, a.seeds + 1):
                    out = os.path.join(a.out, f"{name}_b{b:g}_s{s}.csv")
                    jobs[(b, s)] = ex.submit(replay, a, tr, b, s, out)
            done = 0
            for f in cf.as_completed(jobs.values()):
                f.result()
                done += 1
                print(f"\r{tr}: {done}/{len(jobs)} replays", end="", file=sys.stderr,
                      flush=True)
        print(file=sys.stderr)
        rows = []
        for b in bs:
            res = [jobs[(b, s)].result() for s in range(1, a.seeds + 1)]
            zs = [z for r in res for z in r[2]]
            rows.append({"bias_m": b,
                         "log_likelihood": sum(r[0] for r in res) / len(res),
                         "per_seed": [r[0] for r in res],
                         "ranges": res[0][1],
                         "z_mean_m": sum(zs) / len(zs) if zs else float("nan"),
                         "z_in_band": (sum(0.7 <= z <= 1.8 for z in zs) / len(zs)
                                       if zs else float("nan"))})
        ll = [r["log_likelihood"] for r in rows]
        best = refine(bs, ll)
        print(f"{tr}: range_bias_m  log-likelihood (seeds 1-{a.seeds})  mean z  z in 0.7-1.8 m")
        for r in rows:
            mark = "  <- most likely" if r["log_likelihood"] == max(ll) else ""
            print(f"{tr}: {r['bias_m']:13.3f}  {r['log_likelihood']:14.1f}            "
                  f"{r['z_mean_m']:6.2f}  {100 * r['z_in_band']:5.1f}%{mark}")
        print(f"{tr}: the ranges are likeliest with range_bias_m {best:.3f} m "
              f"(ln-likelihood {max(ll) - ll[bs.index(0.2)] if 0.2 in bs else float('nan'):+.1f}"
              f" against 0.2 m, over {rows[0]['ranges']} ranges)")
        report[tr] = {"rows": rows, "best_bias_m": best}
    if a.json:
        with open(a.json, "w") as f:
            json.dump(report, f, indent=1)


if __name__ == "__main__":
    main()
