#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Load: N simulated phones against one lodestoned on loopback, in real time.

Each phone (`lodestone phone --count N --scenario room`) sends 60 Hz VIO, 50 Hz magnetometer
and 50 ranges/s; every session runs a 1,000-particle filter. Reported: messages sent and
received, lost and misordered (must be 0), the latency from sending a range to receiving the
pose it produced (p50, p99, max), and the daemon's CPU time per phone.

`make test` runs a short version (10 phones, 10 s); `make load` the full one (50 phones,
10 minutes) and writes build/load/load.json.

Usage: test_load.py --build BUILD --source SRC --work DIR [--phones N] [--seconds S]
       [--json FILE]
"""
import argparse
import json
import os
import sys
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import svc  # noqa: E402

ENV = None
PHONES = 10
SECONDS = 10.0
JSON_OUT = None


def cpu_s(pid):
    """User + system CPU time of a process (all threads) [s]."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class Load(unittest.TestCase):
    def test_phones_in_real_time_lose_nothing(self):
        d = ENV.tmpdir("load")
        store = os.path.join(d, "s.db")
        tok = ENV.device(store, "fleet")
        ENV.run("beacon", "import", "--store", store, "--scenario", "room")
        dm = svc.Daemon(ENV, store, config={"estimator.particles": 1000,
                                            "session.max_per_token": max(64, PHONES)})
        try:
            c0 = cpu_s(dm.p.pid)
            t0 = time.time()
            p = svc.Phone(ENV, dm, tok, "--scenario", "room", "--count", str(PHONES),
                          "--speed", "1", "--duration", str(SECONDS), "--timeout", "60",
                          name="fleet")
            r = p.result(SECONDS + 300)
            wall = time.time() - t0
            c1 = cpu_s(dm.p.pid)
            phone_cpu = None
            try:
                # the simulator's own CPU, from its exit (children's times of this process)
                t = os.times()
                phone_cpu = t.children_user + t.children_system
            except OSError:
                pass
        finally:
            dm.stop()
        daemon_cpu = c1 - c0
        out = {
            "phones": PHONES,
            "seconds": SECONDS,
            "particles": 1000,
            "rates_hz": {"vio": 60, "mag": 50, "range": 50},
            "sent": r["sent"],
            "received": r["received"],
            "lost": r["lost"],
            "misordered": r["misordered"],
            "latency_p50_ms": r["latency_p50_ms"],
            "latency_p99_ms": r["latency_p99_ms"],
            "latency_max_ms": r["latency_max_ms"],
            "latency_samples": r["latency_samples"],
            "server_dropped_queue": r["server_dropped_queue"],
            "server_dropped_rate": r["server_dropped_rate"],
            "daemon_cpu_s": round(daemon_cpu, 3),
            "daemon_cpu_per_phone_pct": round(100.0 * daemon_cpu / (PHONES * wall), 3),
            "wall_s": round(wall, 3),
            "simulator_cpu_s": round(phone_cpu, 3) if phone_cpu is not None else None,
            "cores": os.cpu_count(),
        }
        print("\n  " + json.dumps(out), file=sys.stderr)
        if JSON_OUT:
            os.makedirs(os.path.dirname(os.path.abspath(JSON_OUT)), exist_ok=True)
            with open(JSON_OUT, "w") as f:
                json.dump(out, f, indent=2)
                f.write("\n")
        self.assertEqual(r["lost"], 0)
        self.assertEqual(r["misordered"], 0)
        expected_ranges = PHONES * 50 * SECONDS
        self.assertGreater(r["latency_samples"], 0.8 * expected_ranges)


def main():
    global ENV, PHONES, SECONDS, JSON_OUT
    ap = argparse.ArgumentParser()
    ap.add_argument("--build", required=True)
    ap.add_argument("--source", required=True)
    ap.add_argument("--work", required=True)
    ap.add_argument("--phones", type=int, default=10)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--json")
    args, rest = ap.parse_known_args()
    ENV = svc.Env(args.build, args.source, args.work)
    PHONES, SECONDS, JSON_OUT = args.phones, args.seconds, args.json
    unittest.main(argv=[sys.argv[0]] + rest, verbosity=2)


if __name__ == "__main__":
    main()
