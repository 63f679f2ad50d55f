#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Heading acquisition from fresh starts, with and without a magnetic map.

For one trace:
  1. the reference: `lodestone replay` over the whole trace (converged heading θ_ref(t)), with
     a map of the whole trace (--ref-map, the default: the best heading the data supports) or
     without (--ref-nomap: heading from motion alone, which drifts where VIO's tracking does);
  2. maps from *other data of the same site*, two ways with a single trace per site:
     "halves" — the map built from one half (`lodestone map build --start-at/--stop-at`) serves
     the fresh starts in the other; "leave-out" — for each start T the map is built from the
     whole trace except [T - W, T + W] (`--exclude-time`), the other passes over the same spots;
  3. fresh starts every STEP seconds (`lodestone replay --start-at T`): θ at T + 2 s compared
     with θ_ref(T + 2 s); the share within 10° is the number the estimator goal names;
  4. the same starts without a map (heading from motion alone) for comparison, and the time each
     map-less start takes to settle within 10° of the reference for good.

usage: heading_eval.py --bin build/bin/lodestone --out DIR [--step 2] [--json FILE]
                       [--set KEY=VALUE ...] [--start-set KEY=VALUE ...] [--map-passes N]
                       [--seed S] [--leave-out-group K] [--modes halves,leaveout,nomap]
                       [--require MODE=SHARE ...] TRACE
(--set goes to every `lodestone replay` and `lodestone map build`: the estimator keys
`lodestoned --config-keys` lists. --start-set goes to the fresh starts' replays only, on top of
--set, so the reference and the maps stay as they were: `--start-set mag_map_calibration=0` is
a phone whose platform calibration state the map has not seen, as a recording from another day
can be, judged against the reference of the phone as it was.
--calibration-from MAP puts MAP's device calibrations (another recording's, from `lodestone map
build` on it) into the maps of the fresh starts in place of their own: the phone's platform state
then matches none of them, and the estimator falls back to their mean (mag_calibration_fallback),
as a phone would that the map's builders saw in other states only.)
"""
import argparse
import concurrent.futures as cf
import json
import math
import os
import subprocess
import sys


def run(cmd):
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def read_csv(path):
    rows = []
    with open(path) as f:
        head = f.readline().strip().split(",")
        it, ith, ix, iy = head.index("t"), head.index("theta"), head.index("x"), head.index("y")
        ist = head.index("status")
        for line in f:
            p = line.split(",")
            rows.append((float(p[it]), float(p[ith]), float(p[ix]), float(p[iy]), int(p[ist])))
    return rows


def at(rows, t):
    """First row at or after t (rows sorted by time)."""
    lo, hi = 0, len(rows)
    while lo < hi:
        mid = (lo + hi) // 2
        if rows[mid][0] < t:
            lo = mid + 1
        else:
            hi = mid
    return rows[lo] if lo < len(rows) else None


def angdiff(a, b):
    return abs((a - b + math.pi) % (2 * math.pi) - math.pi)


def trace_span(trace):
    with open(os.path.join(trace, "uwb.csv")) as f:
        ts = [float(line.split(",")[0]) for line in f if line.strip()]
    return ts[0], ts[-1]


def calibration_block(path):
    """The 'calibrations K' line, its column line and its K lines of a map file."""
    with open(path) as f:
        lines = f.read().split("\n")
    for i, line in enumerate(lines):
        if line.startswith("calibrations "):
            k = int(line.split()[1])
            return lines, i, i + 1 + (k + 1 if k > 0 else 0)
    raise SystemExit(f"heading_eval: {path}: no 'calibrations' line (a map of version 2 or "
                     f"later is needed)")


def replace_calibrations(path, source):
    """Write @p source's device calibrations into the map @p path in place of its own."""
    src, i0, i1 = calibration_block(source)
    dst, j0, j1 = calibration_block(path)
    with open(path, "w") as f:
        f.write("\n".join(dst[:j0] + src[i0:i1] + dst[j1:]))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--step", type=float, default=2.0)
    ap.add_argument("--json")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--settle-window", type=float, default=40.0)
    ap.add_argument("--leave-out", type=float, default=15.0, help="W for the leave-out maps [s]")
    ap.add_argument("--leave-out-group", type=int, default=1, metavar="K",
                    help="one leave-out map per K consecutive starts, built without [first - W, "
                         "last + W]: every start's ±W and up to (K - 1) steps more are out "
                         "(K times fewer map builds)")
    ap.add_argument("--ref-nomap", action="store_true")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--start-set", action="append", default=[], metavar="KEY=VALUE",
                    help="a setting for the fresh starts' replays only (not the reference's, not "
                         "the maps')")
    ap.add_argument("--map-passes", type=int, help="`lodestone map build --passes` (its default)")
    ap.add_argument("--map-hard-iron", choices=["fit", "off"],
                    help="`lodestone map build --hard-iron` (its default)")
    ap.add_argument("--seed", help="the filters' seed, for every replay and map build")
    ap.add_argument("--calibration-from", metavar="MAP",
                    help="the fresh starts' maps carry MAP's device calibrations instead of "
                         "their own")
    ap.add_argument("--modes", default="halves,leaveout,nomap",
                    help="comma-separated subset of halves, leaveout, nomap")
    ap.add_argument("--require", action="append", default=[], metavar="MODE=SHARE",
                    help="exit 1 when a mode's share of starts within 10° at 2 s is below SHARE")
    ap.add_argument("--also-at", default="", metavar="T,T,...",
                    help="with a map: the share within 10° at these times after a start too [s]")
    ap.add_argument("trace")
    a = ap.parse_args()
    try:
        also = [float(x) for x in a.also_at.split(",") if x]
    except ValueError:
        ap.error("--also-at: expected seconds, e.g. 3,4")
    if any(not 0 < x <= 30 for x in also):
        ap.error("--also-at: times in (0, 30] s")
    if a.leave_out_group < 1:
        ap.error("--leave-out-group: expected K >= 1")
    os.makedirs(a.out, exist_ok=True)
    lod = a.bin
    sets = [x for kv in a.set for x in ("--set", kv)] + (["--seed", a.seed] if a.seed else [])
    ssets = sets + [x for kv in a.start_set for x in ("--set", kv)]
    msets = sets + (["--passes", str(a.map_passes)] if a.map_passes else []) + \
        (["--hard-iron", a.map_hard_iron] if a.map_hard_iron else [])
    t0, t1 = trace_span(a.trace)
    mid = (t0 + t1) / 2

    ref = os.path.join(a.out, "ref.csv")
    cmd = [lod, "replay", "--format", "slam3d", "--trace", a.trace, "--out", ref, "--quiet"] + sets
    if not a.ref_nomap:
        full = os.path.join(a.out, "full.map")
        run([lod, "map", "build", "--format", "slam3d", "--trace", a.trace, "--out", full, "--quiet"] + msets)
        cmd += ["--map", full]
    run(cmd)
    maps = {"first": os.path.join(a.out, "first.map"), "second": os.path.join(a.out, "second.map")}
    run([lod, "map", "build", "--format", "slam3d", "--trace", a.trace, "--stop-at", str(mid),
         "--out", maps["first"], "--quiet"] + msets)
    run([lod, "map", "build", "--format", "slam3d", "--trace", a.trace, "--start-at", str(mid),
         "--out", maps["second"], "--quiet"] + msets)
    if a.calibration_from:
        for m in maps.values():
            replace_calibrations(m, a.calibration_from)
    R = read_csv(ref)

    starts = []
    T = t0 + 12.0
    while T < t1 - a.settle_window * 0 - 5:
        if abs(T - mid) > 3:
            starts.append(T)
        T += a.step

    # the leave-out maps: one per group of consecutive starts
    groups = [starts[i:i + a.leave_out_group] for i in range(0, len(starts), a.leave_out_group)]
    leaveout_map = {}

    def build_leaveout(group):
        m = os.path.join(a.out, f"leaveout_{group[0]:.1f}.map")
        run([lod, "map", "build", "--format", "slam3d", "--trace", a.trace, "--exclude-time",
             f"{group[0] - a.leave_out:.3f}:{group[-1] + a.leave_out:.3f}", "--out", m,
             "--quiet"] + msets)
        if a.calibration_from:
            replace_calibrations(m, a.calibration_from)
        return group, m

    def one(job):
        T, mode = job
        out = os.path.join(a.out, f"start_{T:.1f}_{mode}.csv")
        stop = T + (max([3.0] + [x + 0.5 for x in also]) if mode != "nomap" else a.settle_window)
        cmd = [lod, "replay", "--format", "slam3d", "--trace", a.trace, "--start-at", f"{T:.3f}",
               "--stop-at", f"{stop:.3f}", "--out", out, "--quiet"] + ssets
        if mode == "halves":
            cmd += ["--map", maps["first"] if T > mid else maps["second"]]
        elif mode == "leaveout":
            cmd += ["--map", leaveout_map[T]]
        run(cmd)
        rows = read_csv(out)
        r2, ref2 = at(rows, T + 2.0), at(R, T + 2.0)
        err2 = angdiff(r2[1], ref2[1]) if r2 and ref2 else float("inf")
        pos2 = math.hypot(r2[2] - ref2[2], r2[3] - ref2[3]) if r2 and ref2 else float("inf")
        settle = None
        if mode == "nomap":
            # the first time after which the heading stays within 10° of the reference
            last_bad = None
            for row in rows:
                rr = at(R, row[0])
                if rr is None or angdiff(row[1], rr[1]) > math.radians(10):
                    last_bad = row[0]
            settle = (last_bad - T) if last_bad is not None else 0.0
            if rows and last_bad is not None and last_bad >= rows[-1][0] - 0.1:
                settle = float("inf")
        later = {}
        for x in also:
            rx, refx = at(rows, T + x), at(R, T + x)
            later[x] = math.degrees(angdiff(rx[1], refx[1])) if rx and refx else float("inf")
        return T, mode, math.degrees(err2), pos2, settle, later

    modes = tuple(m for m in a.modes.split(",") if m)
    if not modes or any(m not in ("halves", "leaveout", "nomap") for m in modes):
        ap.error("--modes: a comma-separated subset of halves, leaveout, nomap")
    required = {}
    for r in a.require:
        m, _, v = r.partition("=")
        if m not in modes:
            ap.error(f"--require {r}: mode {m!r} is not run (--modes)")
        try:
            required[m] = float(v)
        except ValueError:
            ap.error(f"--require {r}: expected MODE=SHARE, e.g. halves=0.8")
    jobs = [(T, m) for m in modes for T in starts]
    res = []
    with cf.ThreadPoolExecutor(a.jobs) as ex:
        if "leaveout" in modes:
            for i, (group, m) in enumerate(ex.map(build_leaveout, groups)):
                leaveout_map.update({T: m for T in group})
                if sys.stderr.isatty():
                    print(f"\rheading: {i + 1}/{len(groups)} leave-out maps", end="",
                          file=sys.stderr, flush=True)
        for i, r in enumerate(ex.map(one, jobs)):
            res.append(r)
            if sys.stderr.isatty():
                print(f"\rheading: {i + 1}/{len(jobs)} fresh starts", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)

    with open(os.path.join(a.out, "starts.csv"), "w") as f:
        f.write("t_start,mode,err_deg_2s,pos_err_m_2s,settle_s\n")
        for r in sorted(res, key=lambda r: (r[0], r[1])):
            f.write(f"{r[0]:.3f},{r[1]},{r[2]:.2f},{r[3]:.3f},{'' if r[4] is None else f'{r[4]:.2f}'}\n")

    def summary(mode):
        rs = [r for r in res if r[1] == mode]
        errs = sorted(r[2] for r in rs)
        within = sum(e <= 10.0 for e in errs) / len(errs)
        fix = sum(r[2] <= 10.0 and r[3] <= 0.5 for r in rs) / len(rs)
        o = {"starts": len(rs), "within_10deg_at_2s": within, "fix_at_2s": fix,
             "median_err_deg_at_2s": errs[len(errs) // 2],
             "p80_err_deg_at_2s": errs[int(0.8 * (len(errs) - 1))]}
        if mode != "nomap":
            for x in also:
                o[f"within_10deg_at_{x:g}s"] = sum(r[5][x] <= 10.0 for r in rs) / len(rs)
        return o

    out = {"trace": a.trace}
    if a.start_set:
        out["start_set"] = a.start_set
    for m in modes:
        out[m] = summary(m)
    if "nomap" in modes:
        settles = sorted(r[4] for r in res if r[1] == "nomap")
        out["nomap"]["settle_median_s"] = settles[len(settles) // 2]
        out["nomap"]["settle_p80_s"] = settles[int(0.8 * (len(settles) - 1))]
    leaveout_name = f"map leaving ±{a.leave_out:g} s out" + \
        (f" (one per {a.leave_out_group} starts)" if a.leave_out_group > 1 else "")
    names = {"halves": "map from the other half", "leaveout": leaveout_name, "nomap": "no map"}
    for m in modes:
        s = out[m]
        print(f"{a.trace} {names[m]:>26s}: {s['starts']} starts, θ within 10° at 2 s: "
              f"{100 * s['within_10deg_at_2s']:.1f}% (and position within 0.5 m: "
              f"{100 * s['fix_at_2s']:.1f}%), median {s['median_err_deg_at_2s']:.1f}°, "
              f"p80 {s['p80_err_deg_at_2s']:.1f}°")
        if m != "nomap" and also:
            print(f"{a.trace} {names[m]:>26s}: θ within 10° " + ", ".join(
                f"at {x:g} s: {100 * s[f'within_10deg_at_{x:g}s']:.1f}%" for x in also))
    if "nomap" in modes:
        print(f"{a.trace} {'no map':>26s}: heading within 10° for good after "
              f"{out['nomap']['settle_median_s']:.1f} s (median), {out['nomap']['settle_p80_s']:.1f} s (p80)")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)
    failed = [m for m, v in required.items() if not out[m]["within_10deg_at_2s"] >= v]
    for m in failed:
        print(f"heading_eval: FAIL {a.trace} {names[m]}: {100 * out[m]['within_10deg_at_2s']:.0f}% "
              f"of starts within 10° at 2 s, required {100 * required[m]:.0f}%")
    if failed:
        sys.exit(1)


if __name__ == "__main__":
    main()
