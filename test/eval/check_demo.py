#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""`lodestone demo --quick` runs both acts and writes the report: the demo summary (every
device tracking, the fresh phone relocalized), the evaluation JSON and its figures.

usage: check_demo.py --bin build/bin/lodestone --work DIR
"""
import argparse
import json
import os
import shutil
import subprocess
import sys


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", required=True)
    ap.add_argument("--work", required=True)
    a = ap.parse_args()
    shutil.rmtree(a.work, ignore_errors=True)
    p = subprocess.run([a.bin, "demo", "--quick", "--out", a.work], capture_output=True,
                       text=True, timeout=900)
    if p.returncode != 0:
        sys.exit("FAIL: demo exited %d\n%s%s" % (p.returncode, p.stdout, p.stderr))
    checks = 0
    for word in ("act 1/2", "act 2/2", "phone-3 relocalized", "report: "):
        if word not in p.stdout:
            sys.exit("FAIL: the demo's output lacks '%s'" % word)
    checks += 1
    with open(os.path.join(a.work, "demo.json")) as f:
        d = json.load(f)
    if d["fidelity"] != "radio" or d["ranges"] < 100 or d["map_cells"] < 10:
        sys.exit("FAIL: demo.json: %s" % d)
    for dev in d["devices"]:
        if dev["status"] != "tracking" or not 0 <= dev["location_p80_m"] < 1.0:
            sys.exit("FAIL: %s ended %s with p80 %.2f m" % (dev["device"], dev["status"],
                                                           dev["location_p80_m"]))
    checks += 1
    with open(os.path.join(a.work, "eval.json")) as f:
        e = json.load(f)
    if "cafe" not in e["sites"]:
        sys.exit("FAIL: eval.json has no cafe")
    for name in ("fig7_variation", "fig9a_location", "fig9b_heading", "fig10_map_cafe"):
        for ext in ("png", "svg"):
            if not os.path.exists(os.path.join(a.work, "plots", name + "." + ext)):
                sys.exit("FAIL: %s.%s not drawn" % (name, ext))
    checks += 1
    print("%d passed, 0 failed" % checks)


if __name__ == "__main__":
    main()
