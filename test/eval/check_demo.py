#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""`lodestone demo --quick` end to end: a temporary store and tokens, lodestoned on localhost,
three mapping phones (`lodestone phone --scenario cafe --radio`: the firmware on simulated
DW1000s) building the crowd map, then a fresh phone relocalizing from it; the report written.

Checks (the bounds are the issue's definitions, not fitted numbers):
- both acts ran and the report's paths were printed;
- demo.json: every phone ended tracking; the mappers' location p80 under 1 m; the crowd map
  has cells and agrees with the simulated field (median under 10°, the fix's heading bound);
- the visitor's session started with a published map (map_version > 0), reached a fix
  (position within 0.5 m and heading within 10°, held 0.5 s), ended within those bounds, and
  its heading a second after its start was better than a constant-field map does (25°, the
  must-show's bound for "the map matters");
- eval.json has the cafe, and the figures were drawn (PNG and SVG);
- the web console's last picture (console.json, console.html): the five beacons, every phone
  tracking, the map's cells, nothing malformed.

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
    for word in ("act 1/2", "act 2/2", "lodestoned on 127.0.0.1:", "visitor relocalized",
                 "report: "):
        if word not in p.stdout:
            sys.exit("FAIL: the demo's output lacks '%s'\n%s" % (word, p.stdout))
    checks += 1
    with open(os.path.join(a.work, "demo.json")) as f:
        d = json.load(f)
    devs = {x["device"]: x for x in d["devices"]}
    if d["fidelity"] != "radio" or d["map_cells"] < 10 or d["map_version"] < 1:
        sys.exit("FAIL: demo.json: %s" % d)
    if not 0 <= d["map_error_p50_deg"] < 10:
        sys.exit("FAIL: the crowd map is %.1f° off the field (median)" % d["map_error_p50_deg"])
    for name, dev in devs.items():
        if dev["state"] != "tracking" or not dev["done"]:
            sys.exit("FAIL: %s ended %s" % (name, dev))
        if name.startswith("mapper") and not 0 <= dev["location_p80_m"] < 1.0:
            sys.exit("FAIL: %s location p80 %.2f m" % (name, dev["location_p80_m"]))
    if len(devs) < 2 or "visitor" not in devs:
        sys.exit("FAIL: devices %s" % list(devs))
    checks += 1
    v = devs["visitor"]
    if v["map_version"] < 1:
        sys.exit("FAIL: the visitor's session started without a map: %s" % v)
    if v["time_to_fix_s"] is None:
        sys.exit("FAIL: the visitor never reached a fix: %s" % v)
    if not (v["position_err_m"] < 0.5 and v["heading_err_deg"] < 10):
        sys.exit("FAIL: the visitor ended %.2f m and %.1f° off" % (v["position_err_m"],
                                                                 v["heading_err_deg"]))
    if not v["acquisition_err_deg"] < 25:
        sys.exit("FAIL: the visitor's heading a second after its start: %.1f°"
                 % v["acquisition_err_deg"])
    print("visitor: fix %.2f s after its start, heading %.1f° at 1 s, ended %.2f m / %.1f° off"
          % (v["time_to_fix_s"], v["acquisition_err_deg"], v["position_err_m"],
             v["heading_err_deg"]))
    checks += 1
    with open(os.path.join(a.work, "eval.json")) as f:
        e = json.load(f)
    if "cafe" not in e["sites"]:
        sys.exit("FAIL: eval.json has no cafe")
    for name in ("fig7_variation", "fig9a_location", "fig9b_heading", "fig10_map_cafe"):
        for ext in ("png", "svg"):
            if not os.path.exists(os.path.join(a.work, "plots", name + "." + ext)):
                sys.exit("FAIL: %s.%s not drawn" % (name, ext))
    if not os.path.getsize(os.path.join(a.work, "lodestoned.log")):
        sys.exit("FAIL: lodestoned.log is empty")
    checks += 1
    # the web console's last picture: what the gateway published reached it over MQTT
    if "console http://127.0.0.1:" not in p.stdout:
        sys.exit("FAIL: the demo did not say where its console is\n%s" % p.stdout)
    with open(os.path.join(a.work, "console.json")) as f:
        c = json.load(f)
    t = c["topics"]
    beacons = [k for k in t if k.startswith("lodestone/beacon/") and k.endswith("/info")]
    if len(beacons) != 5 or c["console"]["malformed"] != 0:
        sys.exit("FAIL: console.json: beacons %s, console %s" % (beacons, c["console"]))
    for name in devs:
        pose = t.get("lodestone/device/%s/pose" % name, {}).get("payload", {})
        if pose.get("status") != "POSE_TRACKING":
            sys.exit("FAIL: the console's last pose of %s: %s" % (name, pose))
    if len(c["map"]["cells"]) < 10:
        sys.exit("FAIL: the console's map has %d cells" % len(c["map"]["cells"]))
    with open(os.path.join(a.work, "console.html")) as f:
        page = f.read()
    if '<script id="lodestone-snapshot" type="application/json">' not in page:
        sys.exit("FAIL: console.html holds no snapshot")
    print("console: %d beacons, %d devices tracking, %d map cells" %
          (len(beacons), len(devs), len(c["map"]["cells"])))
    checks += 1
    print("%d passed, 0 failed" % checks)


if __name__ == "__main__":
    main()
