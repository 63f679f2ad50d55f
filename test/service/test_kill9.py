#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""kill -9 of lodestoned during map writes, again and again.

A phone streams the scenario walker ten times faster than real time and reconnects whenever
the daemon dies; each round starts lodestoned on the same store, waits until it is writing map
contributions, and kills it with SIGKILL at a random moment. After every kill the store must
open consistent — PRAGMA integrity_check, foreign keys, every map cell equal to the sum of its
contributions, no rows of rolled-back segments, map version bookkeeping — and every
contribution chunk the daemon produced more than a second before the kill must be in it.

Usage: test_kill9.py --build BUILD --source SRC --work DIR [--rounds N]
"""
import argparse
import os
import random
import re
import sqlite3
import sys
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import svc  # noqa: E402

ENV = None
ROUNDS = 100
CHUNK = re.compile(r"map: chunk produced session=(\d+) seq=(\d+) at_us=(\d+)")


class Kill9(unittest.TestCase):
    def test_the_store_survives_kill_9_during_map_writes(self):
        d = ENV.tmpdir("kill9")
        store = os.path.join(d, "s.db")
        tok = ENV.device(store, "walker")
        ENV.run("beacon", "import", "--store", store, "--scenario", "room")
        port = svc.free_port()
        config = {"rate.messages_per_s": 0, "map.publish_s": 0.25, "map.chunk_s": 0.25,
                  "log.map_chunks": 1, "store.flush_ms": 200, "estimator.particles": 500,
                  "workers": 1, "session.linger_s": 1}
        rng = random.Random(5)
        phone = None
        lags = []
        checked = 0
        try:
            for r in range(ROUNDS):
                dm = svc.Daemon(ENV, store, config=config, port=port, name=f"k{r}")
                if phone is None:
                    phone = svc.Phone(ENV, dm, tok, "--scenario", "room", "--speed", "10",
                                      "--duration", "1000000", "--reconnect", "--timeout",
                                      "3600", name="walker")
                dm.wait_log("map: chunk produced", timeout=30)
                time.sleep(rng.uniform(0.05, 0.6))
                t_kill = time.time()
                dm.kill9()
                problems = svc.check_store(store)
                self.assertEqual(problems, [], f"round {r}")
                # every chunk produced more than a second before the kill is committed
                db = sqlite3.connect(f"file:{store}?mode=ro", uri=True, timeout=10)
                committed = dict(db.execute(
                    "SELECT session_id, MAX(last_chunk) FROM map_segments GROUP BY session_id"))
                db.close()
                newest = None
                for m in CHUNK.finditer(dm.text()):
                    s, k, at = int(m.group(1)), int(m.group(2)), int(m.group(3)) / 1e6
                    if committed.get(s, 0) >= k:
                        newest = at if newest is None else max(newest, at)
                    elif at < t_kill - 1.0:
                        self.fail(f"round {r}: chunk {k} of session {s}, produced "
                                  f"{t_kill - at:.2f} s before the kill, is not in the store")
                    checked += 1
                if newest is not None:
                    lags.append(t_kill - newest)
        finally:
            if phone is not None:
                phone.stop()
        lags.sort()
        print(f"\n  {ROUNDS} kills, {checked} chunks checked, {len(lags)} rounds with commits; "
              f"newest committed chunk before the kill: median {lags[len(lags) // 2]:.3f} s, worst {lags[-1]:.3f} s "
              "(everything older than 1 s committed)", file=sys.stderr)
        self.assertGreater(len(lags), ROUNDS // 2)  # (a kill may come before the first commit)
        # the store still serves
        dm = svc.Daemon(ENV, store, config=config, port=port, name="final")
        dm.stop()
        self.assertEqual(svc.check_store(store), [])


def main():
    global ENV, ROUNDS
    ap = argparse.ArgumentParser()
    ap.add_argument("--build", required=True)
    ap.add_argument("--source", required=True)
    ap.add_argument("--work", required=True)
    ap.add_argument("--rounds", type=int, default=100)
    args, rest = ap.parse_known_args()
    ENV = svc.Env(args.build, args.source, args.work)
    ROUNDS = args.rounds
    unittest.main(argv=[sys.argv[0]] + rest, verbosity=2)


if __name__ == "__main__":
    main()
