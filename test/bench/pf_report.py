#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Assemble build/bench/pf.json from the pieces scripts/bench.sh measured, and print a table.

The measures are defined in test/bench/README.md. Inputs in --work:
  timing.json                  bench_pf's output (ns per particle per update, bytes per particle)
  x86-TRACE-SCALAR.count       callgrind Ir of one whole `lodestone replay`
  armv6-TRACE-fixed.count      qemu insn-plugin count of the same replay as ARMv6 code
  *.stderr                     each replay's summary ("ranges N (applied M, ...)")
  *.out                        each replay's poses (the ARMv6 and x86 fixed outputs are compared)
TRACE is the trace folder with '/' replaced by '-'.
"""
import argparse
import datetime
import hashlib
import json
import os
import re
import sys

SUMMARY = re.compile(r"ranges (\d+) \(applied (\d+),.*resamples (\d+)")


def replay_summary(path):
    with open(path, encoding="utf-8") as f:
        text = f.read()
    m = SUMMARY.search(text)
    if not m:
        sys.exit(f"pf_report: no 'ranges N (applied M ...' summary in {path}")
    return {"ranges": int(m.group(1)), "ranges_applied": int(m.group(2)),
            "resamples": int(m.group(3))}


def count(path):
    with open(path, encoding="utf-8") as f:
        return int(f.read().strip())


def trace_digest(folder):
    """SHA-256 over the trace's CSV files, in name order (identifies the input exactly)."""
    h = hashlib.sha256()
    files = sorted(n for n in os.listdir(folder) if n.endswith(".csv"))
    for name in files:
        h.update(name.encode() + b"\0")
        with open(os.path.join(folder, name), "rb") as f:
            h.update(f.read())
    return files, h.hexdigest()


def counted(work, name, particles):
    s = replay_summary(os.path.join(work, name + ".stderr"))
    n = count(os.path.join(work, name + ".count"))
    return {"instructions": n, **s,
            "instructions_per_particle_per_range": round(n / (s["ranges"] * particles), 2)}


def same_file(a, b):
    with open(a, "rb") as fa, open(b, "rb") as fb:
        return fa.read() == fb.read()


def main():
    ap = argparse.ArgumentParser()
    for a in ("work", "out", "commit", "dirty", "data", "data-label", "build-type", "cxx",
              "valgrind", "qemu", "cpu", "x86-binary", "armv6-binary", "armv6-reason"):
        ap.add_argument("--" + a, required=True)
    ap.add_argument("--particles", type=int, required=True)
    ap.add_argument("--trace", action="append", required=True)
    o = ap.parse_args()

    with open(os.path.join(o.work, "timing.json"), encoding="utf-8") as f:
        timing = json.load(f)
    bytes_pp = {"fixed": timing.pop("fixed_bytes_per_particle"),
                "double": timing.pop("double_bytes_per_particle")}
    timing.pop("baseline_checksum", None)

    inputs = []
    x86 = {}
    armv6 = {}
    for t in o.trace:
        tag = t.replace("/", "-")
        files, digest = trace_digest(os.path.join(o.data, t))
        inputs.append({"trace": f"{o.data_label}/{t}", "files": files, "sha256": digest})
        x86[t] = {s: counted(o.work, f"x86-{tag}-{s}", o.particles) for s in ("fixed", "double")}
        x86[t]["double_vs_fixed"] = round(
            x86[t]["double"]["instructions"] / x86[t]["fixed"]["instructions"], 3)
        if not o.armv6_reason:
            a = counted(o.work, f"armv6-{tag}-fixed", o.particles)
            a["output_identical_to_x86_fixed"] = same_file(
                os.path.join(o.work, f"armv6-{tag}-fixed.out"),
                os.path.join(o.work, f"x86-{tag}-fixed.out"))
            armv6[t] = {"fixed": a}
        else:
            armv6[t] = {"fixed": None}

    doc = {
        "benchmark": "particle filter, fixed point (production) vs double (reference)",
        "definitions": "test/bench/README.md",
        "git_commit": o.commit,
        "git_dirty": o.dirty == "true",
        "generated_utc": datetime.datetime.now(datetime.timezone.utc).strftime(
            "%Y-%m-%dT%H:%M:%SZ"),
        "host": {"cpu": o.cpu, "cxx": o.cxx, "build_type": o.build_type,
                 "valgrind": o.valgrind, "qemu": o.qemu},
        "particles": o.particles,
        "inputs": {
            "replays": inputs,
            "replay_command": f"lodestone replay --format slam3d --trace TRACE "
                              f"--particles {o.particles} --scalar fixed|double --out FILE",
            "timing": "bench_pf: synthetic walk among 6 beacons (test/bench/bench_pf.cpp), "
                      f"{timing['updates']} range updates, {timing['rounds']} rounds",
        },
        "bytes_per_particle": {**bytes_pp,
                               "source": "ParticleFilter<FixedTraits|DoubleTraits>"
                                         "::bytes_per_particle()"},
        "ns_per_particle_per_update": timing,
        "x86_instructions_per_particle_per_range_update": {
            "tool": "valgrind --tool=callgrind, Ir of the whole process",
            "binary": o.x86_binary,
            "traces": x86,
        },
        "armv6_instructions_per_particle_per_range_update": {
            "tool": "qemu-arm -cpu arm1176 -plugin libinsn.so,inline=on -d plugin "
                    "(qemu's tests/plugin/insn.c from the Debian source of the installed qemu)",
            "binary": o.armv6_binary,
            "reason_null": o.armv6_reason or None,
            "traces": armv6,
        },
    }
    with open(o.out, "w", encoding="utf-8") as f:
        json.dump(doc, f, indent=2)
        f.write("\n")

    # The table
    print(f"particle filter, {o.particles} particles, commit {o.commit[:12]}"
          f"{' (dirty)' if doc['git_dirty'] else ''}")
    print(f"  bytes per particle       fixed {bytes_pp['fixed']:>8}   double "
          f"{bytes_pp['double']:>8}")
    print(f"  ns per particle-update   fixed {timing['fixed_ns_per_particle_update']:>8.2f}   "
          f"double {timing['double_ns_per_particle_update']:>8.2f}   baseline "
          f"{timing['baseline_ns_per_particle_update']:.2f}   double/fixed "
          f"{timing['double_vs_fixed']:.2f}")
    print("  instructions per particle per range (whole replay / (input ranges x particles))")
    print(f"    {'trace':<10} {'ranges':>7} {'x86 fixed':>10} {'x86 double':>11} "
          f"{'ARMv6 fixed':>12}")
    for t in o.trace:
        a = armv6[t]["fixed"]
        av = f"{a['instructions_per_particle_per_range']:.1f}" if a else "null"
        print(f"    {t:<10} {x86[t]['fixed']['ranges']:>7} "
              f"{x86[t]['fixed']['instructions_per_particle_per_range']:>10.1f} "
              f"{x86[t]['double']['instructions_per_particle_per_range']:>11.1f} {av:>12}")
    if o.armv6_reason:
        print(f"  ARMv6: null: {o.armv6_reason}")


if __name__ == "__main__":
    main()
