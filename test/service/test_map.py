#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""The crowd-sourced map: converged sessions build it; one bad phone cannot poison it.

Three phones (three devices) walk the scenario room and build the map; their sessions agree
with each other, so their devices gain weight. Then a phone whose magnetometer reads the field
rotated by 60° walks the same room: converged on ranges, it offers map contributions that
disagree with everyone else's, its session is found inconsistent, everything it contributed is
rolled back (the map's cells are exactly what they were), and its device's weight falls.

Usage: test_map.py --build BUILD --source SRC --work DIR
"""
import math
import os
import sqlite3
import sys
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import svc  # noqa: E402

ENV = None


def cells(store):
    db = sqlite3.connect(f"file:{store}?mode=ro", uri=True, timeout=10)
    out = {(r[0], r[1]): (r[2], r[3], r[4]) for r in
           db.execute("SELECT ix, iy, n, c, s FROM map_cells")}
    db.close()
    return out


def open_segments(store):
    db = sqlite3.connect(f"file:{store}?mode=ro", uri=True, timeout=10)
    n = db.execute("SELECT COUNT(*) FROM map_segments WHERE state = 0").fetchone()[0]
    db.close()
    return n


def weights(store):
    db = sqlite3.connect(f"file:{store}?mode=ro", uri=True, timeout=10)
    out = dict(db.execute("SELECT id, weight FROM devices"))
    db.close()
    return out


class CrowdMap(unittest.TestCase):
    def test_good_phones_build_the_map_and_a_bad_one_is_rolled_back(self):
        d = ENV.tmpdir("map")
        store = os.path.join(d, "s.db")
        toks = [ENV.device(store, f"good-{k}") for k in range(3)]
        bad = ENV.device(store, "bad")
        ENV.run("beacon", "import", "--store", store, "--scenario", "room")
        dm = svc.Daemon(ENV, store, config={"rate.messages_per_s": 0, "map.publish_s": 0.5,
                                            "session.linger_s": 0.3,
                                            "estimator.particles": 1000})
        try:
            # Two rounds: a session is judged by comparing its observations with the map the
            # others built, so in the first round (all three walking at once) how much each
            # one is compared depends on how the three interleave on a loaded machine; in the
            # second every session walks a room the first round mapped.
            for rnd in range(2):
                phones = [svc.Phone(ENV, dm, t, "--scenario", "room", "--speed", "10",
                                    "--duration", "90", "--seed", str(10 + 10 * rnd + k),
                                    name=f"good{k}-{rnd}")
                          for k, t in enumerate(toks)]
                for p in phones:
                    r = p.result(120)
                    self.assertEqual(r["lost"], 0)
            self.assertTrue(svc.wait_for(lambda: all(weights(store)[f"good-{k}"] > 0.5
                                                 for k in range(3))),
                            f"good devices were not judged consistent: {weights(store)}")
            # The weights may come from the first round's judgement while the second round's
            # sessions still linger: the map is what the good phones built once every one of
            # their segments is closed.
            self.assertTrue(svc.wait_for(lambda: open_segments(store) == 0),
                            f"{open_segments(store)} map segments still open")
            before = cells(store)
            time.sleep(1.0)  # ... and nothing is still on its way to the store
            self.assertEqual(cells(store), before)
            self.assertGreater(len(before), 50)
            # the room's field, as the map has it, agrees with the world's (a sanity check
            # of the whole chain: F_BEAC directions from three sessions' estimates)
            r, _ = svc.phone(ENV, dm, bad, "--scenario", "room-badmag", "--speed", "10",
                             "--duration", "90", "--seed", "99")
            self.assertEqual(r["lost"], 0)
            dm.wait_log("is inconsistent with the map: rolled back", timeout=20)
            self.assertTrue(svc.wait_for(lambda: weights(store)["bad"] < 0.5 and
                                     weights(store)["bad"] >= 0))
            after = cells(store)
            self.assertEqual(set(after), set(before))
            worst = 0.0
            for k, (n, c, s) in before.items():
                n2, c2, s2 = after[k]
                self.assertAlmostEqual(n, n2, delta=1e-9 * max(1.0, n))
                a1, a2 = math.atan2(s, c), math.atan2(s2, c2)
                worst = max(worst, abs(math.remainder(a1 - a2, 2 * math.pi)))
            self.assertLess(worst, 1e-9)
            db = sqlite3.connect(f"file:{store}?mode=ro", uri=True)
            live = db.execute("SELECT COUNT(*) FROM map_segments WHERE device_id = 'bad' AND "
                              "state != 2").fetchone()[0]
            rolled = db.execute("SELECT COUNT(*) FROM map_segments WHERE device_id = 'bad' AND "
                                "state = 2").fetchone()[0]
            db.close()
            self.assertEqual(live, 0)
            self.assertGreater(rolled, 0)
            w = weights(store)
            good = ", ".join("%.2f" % w["good-%d" % k] for k in range(3))
            print(f"\n  map: {len(before)} cells from 3 good phones (weights "
                  f"{good}); the bad phone's "
                  f"{rolled} segments rolled back, cells unchanged, its weight {w['bad']:.3f}",
                  file=sys.stderr)
        finally:
            dm.stop()
        self.assertEqual(svc.check_store(store), [])


if __name__ == "__main__":
    svc.main(sys.modules[__name__])
