#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""The lodestone-sim command-line contract: the exact invocation from issue #3, the JSON keys
other tools read, and usage errors. Prints the numbers it checks."""
import argparse
import json
import os
import subprocess
import sys

KEYS = ["ranges", "ranges_per_s_per_tag", "bias_m", "std_m", "p95_abs_m", "success_rate",
        "collisions", "sstwr_bias_m", "model_std_m"]


def run(sim, args, out):
    cmd = [sim, "ranging"] + args + ["--json", out]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=240)
    return p


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sim", required=True)
    ap.add_argument("--work", required=True)
    a = ap.parse_args()
    os.makedirs(a.work, exist_ok=True)
    out = os.path.join(a.work, "contract.json")
    failures = []

    base = ["--beacons", "5", "--tags", "1", "--distance-min", "1", "--distance-max", "30",
            "--ppm", "20", "--seconds", "4", "--seed", "7"]
    for extra, check in [
        (["--no-noise"], lambda d: abs(d["bias_m"]) < 0.01 and d["std_m"] < 0.01
         and d["sstwr_bias_m"] > 1.0),
        ([], lambda d: abs(d["std_m"] - d["model_std_m"]) < 0.1 * d["model_std_m"]),
        (["--nlos-fraction", "0.5"], lambda d: d["bias_m"] > 0.05),
    ]:
        p = run(a.sim, base + extra, out)
        if p.returncode != 0:
            failures.append(f"{extra}: exit {p.returncode}: {p.stderr}")
            continue
        d = json.load(open(out))
        missing = [k for k in KEYS if k not in d]
        if missing:
            failures.append(f"{extra}: missing keys {missing}")
            continue
        print(f"lodestone-sim ranging {' '.join(base + extra)}: " +
              ", ".join(f"{k} {d[k]}" for k in KEYS))
        if not check(d):
            failures.append(f"{extra}: check failed on {d}")

    # Usage errors name the option and exit 2; nothing is written.
    for bad, word in [(["--beacons", "0"], "--beacons"), (["--ppm", "x"], "--ppm"),
                      (["--frobnicate"], "--frobnicate"), (["--seconds"], "--seconds")]:
        p = subprocess.run([a.sim, "ranging"] + bad + ["--json", out], capture_output=True,
                           text=True, timeout=60)
        if p.returncode != 2 or word not in p.stderr:
            failures.append(f"{bad}: exit {p.returncode}, stderr {p.stderr!r}")
    p = subprocess.run([a.sim, "ranging", "--seconds", "1"], capture_output=True, text=True)
    if p.returncode != 2 or "--json" not in p.stderr:
        failures.append("missing --json not refused")
    p = subprocess.run([a.sim, "--help"], capture_output=True, text=True)
    if p.returncode != 0 or "--nlos-fraction" not in p.stdout:
        failures.append("--help")
    for f in failures:
        print("FAIL:", f)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
