#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Ranging at a known distance, measured from a tag's relay stream (proto/PROTOCOL.md "Tag
relay socket"): connect to tcp:HOST:PORT or unix:PATH, decode every frame with
`lodestone-proto dump`, and report per beacon the bias and standard deviation against the
known distance and the rate. One JSON line on stdout; exit 0 when every beacon heard meets the
limits, 1 otherwise, 2 on bad usage.

    range_stats.py --relay tcp:pi-tag.local:7701 --distance 3.000 --seconds 30 \\
        [--beacons 1,2] [--max-bias 0.10] [--max-std 0.10] [--min-rate 20]
"""
import argparse
import json
import math
import os
import socket
import subprocess
import sys
import threading
import time


def connect(spec, timeout):
    end = time.monotonic() + timeout
    while True:
        try:
            if spec.startswith("unix:"):
                s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
                s.connect(spec[5:])
            elif spec.startswith("tcp:"):
                host, port = spec[4:].rsplit(":", 1)
                s = socket.create_connection((host or "127.0.0.1", int(port)), timeout=5)
            else:
                raise SystemExit(2)
            return s
        except OSError:
            if time.monotonic() > end:
                raise
            time.sleep(0.2)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--relay", required=True)
    ap.add_argument("--distance", type=float, required=True, help="true distance [m]")
    ap.add_argument("--seconds", type=float, default=30)
    ap.add_argument("--beacons", default="", help="ids that must be heard (default: any)")
    ap.add_argument("--max-bias", type=float, default=0.10)
    ap.add_argument("--max-std", type=float, default=0.10)
    ap.add_argument("--min-rate", type=float, default=10.0, help="ranges/s per beacon")
    ap.add_argument("--proto", default=os.environ.get("LODESTONE_PROTO", "lodestone-proto"))
    a = ap.parse_args()
    s = connect(a.relay, 10)
    dump = subprocess.Popen([a.proto, "dump"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            text=False)
    stop = time.monotonic() + a.seconds

    def pump():
        s.settimeout(0.2)
        while time.monotonic() < stop:
            try:
                b = s.recv(65536)
            except socket.timeout:
                continue
            if not b:
                break
            dump.stdin.write(b)
            dump.stdin.flush()
        dump.stdin.close()

    t = threading.Thread(target=pump, daemon=True)
    t.start()
    per = {}
    t0 = None
    for line in dump.stdout:
        m = json.loads(line)
        r = m.get("range")
        if r is None:
            continue
        now = int(r.get("tag_time_us", "0")) * 1e-6
        t0 = now if t0 is None else t0
        b = per.setdefault(int(r.get("beacon_id", 0)), {"n": 0, "sum": 0.0, "sq": 0.0,
                                                          "first": now, "last": now})
        e = int(r.get("range_mm", 0)) / 1000.0 - a.distance
        b["n"] += 1
        b["sum"] += e
        b["sq"] += e * e
        b["last"] = now
    dump.wait()
    out = {"distance_m": a.distance, "beacons": {}}
    ok = bool(per)
    want = [int(x) for x in a.beacons.split(",") if x]
    for bid in want:
        ok = ok and bid in per
    for bid, b in sorted(per.items()):
        n = b["n"]
        bias = b["sum"] / n
        std = math.sqrt(max(0.0, b["sq"] / n - bias * bias))
        span = b["last"] - b["first"]
        rate = (n - 1) / span if span > 0 else 0.0
        good = abs(bias) <= a.max_bias and std <= a.max_std and rate >= a.min_rate
        ok = ok and good
        out["beacons"][str(bid)] = {"ranges": n, "bias_m": round(bias, 4),
                                    "std_m": round(std, 4), "rate_hz": round(rate, 1),
                                    "ok": good}
    out["ok"] = ok
    print(json.dumps(out))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
