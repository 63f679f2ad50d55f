#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""`lodestone eval` end to end, small: one seed of the cafe, shortened walks. Checks the
command-line contract other tools rely on (flags, JSON keys, figures as PNG and SVG, exit
codes), that the run is deterministic, and that its numbers are physically sane — not the
paper's goals, which the full sweep (`make eval`) reports.

usage: check_eval_cli.py --bin build/bin/lodestone --work DIR
"""
import argparse
import json
import os
import shutil
import subprocess
import sys

FIGURES = ["fig7_variation", "fig9a_location", "fig9b_heading", "fig10_map_cafe", "time_to_fix"]


def run(cmd, expect):
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    if p.returncode != expect:
        sys.exit("FAIL: %s exited %d, expected %d\n%s%s" % (" ".join(cmd), p.returncode, expect,
                                                          p.stdout, p.stderr))
    return p


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", required=True)
    ap.add_argument("--work", required=True)
    a = ap.parse_args()
    shutil.rmtree(a.work, ignore_errors=True)
    os.makedirs(a.work)
    small = ["--scenario", "cafe", "--seeds", "1", "--time-scale", "0.3", "--max-starts", "5"]
    checks = 0

    # usage errors: exit 2 and the message names the problem
    for args, word in ((["--seeds", "1", "--json", "x.json"], "--scenario"),
                       (["--scenario", "moon", "--seeds", "1", "--json", "x.json"], "moon"),
                       (["--scenario", "cafe", "--seeds", "0", "--json", "x.json"], "--seeds"),
                       (["--scenario", "cafe", "--seeds", "1"], "--json"),
                       (["--scenario", "cafe", "--seeds", "1", "--json", "x", "--frobnicate"],
                        "--frobnicate")):
        p = run([a.bin, "eval"] + args, 2)
        if word not in p.stderr:
            sys.exit("FAIL: usage error for %s does not name %s: %s" % (args, word, p.stderr))
        checks += 1

    j1, j2 = os.path.join(a.work, "a.json"), os.path.join(a.work, "b.json")
    plots = os.path.join(a.work, "plots")
    p = run([a.bin, "eval"] + small + ["--json", j1, "--plots", plots], 0)
    for word in ("location p80 (Fig. 9a)", "heading p80, 30 cm map (Fig. 9b)", "goals:", plots):
        if word not in p.stdout:
            sys.exit("FAIL: the printed report lacks '%s':\n%s" % (word, p.stdout))
    checks += 1
    with open(j1) as f:
        d = json.load(f)
    site = d["sites"]["cafe"]
    for key in ("location_p80_m", "time_to_fix_p80_s", "variation_30cm_p50_deg",
                "variation_30cm_p95_deg", "heading_p80_deg", "map_std_p50_deg", "paper"):
        if key not in site:
            sys.exit("FAIL: sites.cafe.%s missing" % key)
    for kind in ("grid30", "grid300", "constant"):
        if not isinstance(site["heading_p80_deg"].get(kind), (int, float)):
            sys.exit("FAIL: sites.cafe.heading_p80_deg.%s missing" % kind)
    if not d["goals"] or not all({"name", "value", "limit", "ok"} <= set(g) for g in d["goals"]):
        sys.exit("FAIL: goals malformed: %s" % d["goals"])
    checks += 1

    # physically sane: UWB puts the phone within a metre, the field varies little over 30 cm
    # and more over metres, a map beats no map
    if not 0 < site["location_p80_m"] < 1.0:
        sys.exit("FAIL: location p80 %.3f m" % site["location_p80_m"])
    if not site["variation_30cm_p50_deg"] < site["variation_30cm_p95_deg"]:
        sys.exit("FAIL: variation percentiles out of order")
    if not site["heading_p80_deg"]["grid30"] < site["heading_p80_deg"]["constant"]:
        sys.exit("FAIL: the 30 cm map is no better than a constant field: %s"
                 % site["heading_p80_deg"])
    if site["fresh_starts"] < 3:
        sys.exit("FAIL: only %d fresh starts" % site["fresh_starts"])
    checks += 1

    for name in FIGURES:
        for ext, magic in (("png", b"\x89PNG"), ("svg", b"<?xml")):
            path = os.path.join(plots, "%s.%s" % (name, ext))
            if not os.path.exists(path):
                sys.exit("FAIL: %s not drawn" % path)
            with open(path, "rb") as f:
                if not f.read(5).startswith(magic):
                    sys.exit("FAIL: %s is not a %s file" % (path, ext))
    checks += 1

    # --radio: the ranges come from the firmware on simulated DW1000s
    jr = os.path.join(a.work, "radio.json")
    run([a.bin, "eval", "--scenario", "cafe", "--seeds", "1", "--time-scale", "0.2",
         "--max-starts", "3", "--radio", "--json", jr, "--quiet"], 0)
    with open(jr) as f:
        dr = json.load(f)
    if dr["fidelity"] != "radio" or dr["sites"]["cafe"]["ranges_from"] != "radio":
        sys.exit("FAIL: --radio did not use the radio level: %s" % dr["sites"]["cafe"])
    if not 0 < dr["sites"]["cafe"]["location_p80_m"] < 1.0:
        sys.exit("FAIL: radio level location p80 %.3f m" % dr["sites"]["cafe"]["location_p80_m"])
    checks += 1

    # deterministic: the same options give the same JSON (but for the wall time)
    run([a.bin, "eval"] + small + ["--json", j2, "--quiet"], 0)
    with open(j2) as f:
        d2 = json.load(f)
    for x in (d, d2):
        x.pop("wall_s")
    if d != d2:
        sys.exit("FAIL: two runs with the same options differ")
    checks += 1
    print("%d passed, 0 failed" % checks)


if __name__ == "__main__":
    main()
