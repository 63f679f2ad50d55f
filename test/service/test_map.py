#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""The crowd-sourced map: converged sessions build it; one bad phone cannot poison it.

Three phones (three devices) walk the scenario room and build the map; their sessions agree
with each other, so their devices gain weight. Then a phone whose magnetometer reads the field
rotated by 60° walks the same room: converged on ranges, it offers map contributions that
disagree with everyone else's, its session is found inconsistent, everything it contributed is
rolled back (the map's cells are exactly what they were), and its device's weight falls.

And a gateway's own segment states on the broker survive outages without a flood: after a
reconnect it republishes only what the broker does not hold as it is now, and a rolled-back
segment's state leaves the broker after map.tombstone_days.

Usage: test_map.py --build BUILD --source SRC --work DIR
"""
import json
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


def retained_segments(port, gateway):
    """What a new subscriber gets of @p gateway's segment states: {segment: state}."""
    w = svc.Mqtt(port, [f"lodestone/sync/map/{gateway}/#"], name="retained")
    time.sleep(1.0)
    with w.lock:
        states = [ENV.pb.MapContribution.FromString(p) for _, p, _ in w.msgs if p]
    w.close()
    return {m.segment: m.state for m in states}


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
                phones = [svc.Phone(ENV, dm, t, "--scenario", "room", "--speed", svc.WALK_SPEED,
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
            r, _ = svc.phone(ENV, dm, bad, "--scenario", "room-badmag", "--speed", svc.WALK_SPEED,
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


    def test_a_reconnect_republishes_only_what_the_broker_lacks(self):
        """After a broker outage a gateway hears back its own retained segment states and
        republishes only the ones the broker does not hold as they are now: none that did not
        change to a broker that kept its retained messages, every one to a broker that lost
        them."""
        d = ENV.tmpdir("resync")
        store = os.path.join(d, "s.db")
        keep, gone = ENV.device(store, "keep"), ENV.device(store, "gone")
        ENV.run("beacon", "import", "--store", store, "--scenario", "room")
        kept = ENV.tmpdir("mqtt-kept")
        broker = svc.Broker(ENV, "resync", persist=kept)
        port = broker.port
        dm = svc.Daemon(ENV, store, mqtt=port, name="resync",
                        config={"rate.messages_per_s": 0, "map.publish_s": 0.5,
                                "session.linger_s": 0.3, "estimator.particles": 1000,
                                "mqtt.gateway_id": "gwr", "mqtt.stats_s": 0.5,
                                "mqtt.sync_settle_s": 2})

        def segments(device=None):
            """This gateway's own segments in its store: {id: state}."""
            db = sqlite3.connect(f"file:{store}?mode=ro", uri=True, timeout=10)
            q = ("SELECT g.id, g.state FROM map_segments g WHERE NOT EXISTS "
                 "(SELECT 1 FROM map_remote r WHERE r.segment_id = g.id)")
            rows = db.execute(q + (" AND g.device_id = ?" if device else ""),
                              (device,) if device else ()).fetchall()
            db.close()
            return dict(rows)

        def retained():
            return retained_segments(port, "gwr")

        def stats():
            w = svc.Mqtt(port, ["lodestone/gateway/gwr/stats"], name="stats")
            try:
                m = w.wait(lambda t, p, r: not r, timeout=15)  # a fresh one, not the retained
                return json.loads(m[1])
            finally:
                w.close()

        try:
            dm.wait_log("mqtt: connected")
            phones = [svc.Phone(ENV, dm, t, "--scenario", "room", "--speed", svc.WALK_SPEED,
                                "--duration", "60", "--seed", str(40 + k), name=f"resync{k}")
                      for k, t in enumerate((keep, gone))]
            for p in phones:
                self.assertEqual(p.result(120)["lost"], 0)
            self.assertTrue(svc.wait_for(lambda: open_segments(store) == 0))
            own, of_gone = segments(), segments("gone")
            self.assertGreater(len(of_gone), 0)
            self.assertGreater(len(own), len(of_gone))
            self.assertTrue(svc.wait_for(lambda: retained() == own),
                            f"the broker holds {retained()}, the store {own}")
            s0 = stats()
            # Outage 1: the broker keeps its retained messages; meanwhile one device is
            # revoked, so its segments become rollbacks the broker has not heard of.
            broker.stop()
            ENV.run("device", "revoke", "--store", store, "--id", "gone")
            dm.wait_log("contributions of revoked device gone rolled back")
            self.assertTrue(svc.wait_for(lambda: all(v == 2 for v in segments("gone").values())))
            broker = svc.Broker(ENV, "resync2", persist=kept, port=port)
            self.assertTrue(svc.wait_for(lambda: dm.text().count("republishing what it lacks") >= 2,
                                         timeout=30), dm.text()[-2000:])
            held = dm.text().split("republishing what it lacks")[-2].rsplit("the broker holds", 1)[1]
            self.assertEqual(int(held.split()[0]), len(own), held)  # it heard all of them back
            own = segments()
            self.assertTrue(svc.wait_for(lambda: retained() == own),
                            f"the broker holds {retained()}, the store {own}")
            s1 = stats()
            again = s1["map_sync_republished"] - s0["map_sync_republished"]
            # only the revoked device's segments may go out again (if the client library
            # did not already send them on reconnecting), never one that did not change
            self.assertLessEqual(again, len(of_gone))
            self.assertGreaterEqual(s1["map_sync_broker_held"] - s0["map_sync_broker_held"],
                                    len(own) - len(of_gone))
            # Outage 2: a broker that comes back empty gets every state again.
            broker.stop()
            broker = svc.Broker(ENV, "resync3", port=port)
            self.assertTrue(svc.wait_for(lambda: dm.text().count("republishing what it lacks") >= 3,
                                         timeout=30), dm.text()[-2000:])
            self.assertTrue(svc.wait_for(lambda: retained() == own),
                            f"the broker holds {retained()}, the store {own}")
            s2 = stats()
            self.assertEqual(s2["map_sync_republished"] - s1["map_sync_republished"], len(own))
            print(f"\n  map sync after reconnects: {len(own)} own segments; a broker that kept "
                  f"them was sent {again} again (the revoked device's {len(of_gone)} rollbacks), "
                  f"an empty one all {len(own)}", file=sys.stderr)
        finally:
            dm.stop()
            broker.stop()
        self.assertEqual(svc.check_store(store), [])


    def test_an_old_tombstone_leaves_the_broker(self):
        """A rolled-back segment's state (tombstone) stays retained for map.tombstone_days,
        then the gateway clears it, whether the time passes while it is connected or while the
        broker is away (then it is cleared when the gateway hears it back). The store keeps
        its record of the rollback."""
        d = ENV.tmpdir("tomb")
        store = os.path.join(d, "s.db")
        toks = [ENV.device(store, f"tomb-{k}") for k in range(2)]
        ENV.run("beacon", "import", "--store", store, "--scenario", "room")
        kept = ENV.tmpdir("mqtt-tomb-kept")
        broker = svc.Broker(ENV, "tomb", persist=kept)
        port = broker.port
        ttl = 9.0  # map.tombstone_days is at least 1e-4 days (8.64 s)
        dm = svc.Daemon(ENV, store, mqtt=port, name="tomb",
                        config={"rate.messages_per_s": 0, "map.publish_s": 0.5,
                                "session.linger_s": 0.3, "estimator.particles": 1000,
                                "mqtt.gateway_id": "gwt", "mqtt.stats_s": 0.5,
                                "mqtt.sync_settle_s": 2, "map.decay_every_s": 1,
                                "map.tombstone_days": ttl / 86400})

        def segments(device):
            db = sqlite3.connect(f"file:{store}?mode=ro", uri=True, timeout=10)
            rows = db.execute("SELECT id, state FROM map_segments WHERE device_id = ?",
                              (device,)).fetchall()
            db.close()
            return dict(rows)

        def retained():
            return retained_segments(port, "gwt")

        def walk_and_revoke(k):
            r, _ = svc.phone(ENV, dm, toks[k], "--scenario", "room", "--speed", svc.WALK_SPEED,
                             "--duration", "60", "--seed", str(60 + k))
            self.assertEqual(r["lost"], 0)
            self.assertTrue(svc.wait_for(lambda: open_segments(store) == 0))
            segs = segments(f"tomb-{k}")
            self.assertGreater(len(segs), 0)
            self.assertTrue(svc.wait_for(lambda: retained() == segs))
            ENV.run("device", "revoke", "--store", store, "--id", f"tomb-{k}")
            t0 = time.time()
            self.assertTrue(svc.wait_for(lambda: retained() == {i: 2 for i in segs}),
                            f"the broker holds {retained()}")
            return segs, t0

        try:
            dm.wait_log("mqtt: connected")
            # while connected: the tombstones are retained, then cleared after the TTL
            segs, t0 = walk_and_revoke(0)
            self.assertTrue(svc.wait_for(lambda: retained() == {}, timeout=ttl + 30),
                            f"the broker still holds {retained()}")
            self.assertGreater(time.time() - t0, ttl - 1)  # not before it
            self.assertEqual(segments("tomb-0"), {i: 2 for i in segs})  # the store keeps them
            # while the broker is away: it keeps the tombstones over its restart, and the
            # gateway clears them when it hears them back
            segs1, t1 = walk_and_revoke(1)
            broker.stop()
            time.sleep(max(0.0, t1 + ttl + 2 - time.time()))
            broker = svc.Broker(ENV, "tomb2", persist=kept, port=port)
            self.assertTrue(svc.wait_for(lambda: dm.text().count("republishing what it lacks") >= 2,
                                         timeout=30), dm.text()[-2000:])
            self.assertTrue(svc.wait_for(lambda: retained() == {}),
                            f"the broker still holds {retained()}")
            w = svc.Mqtt(port, ["lodestone/gateway/gwt/stats"], name="stats")
            st = json.loads(w.wait(lambda t, p, r: not r, timeout=15)[1])
            w.close()
            self.assertEqual(st["map_sync_republished"], 0)  # nothing live to send again
            self.assertGreaterEqual(st["map_sync_retracted"], len(segs) + len(segs1))
            print(f"\n  tombstones: {len(segs)} rollbacks left the broker after "
                  f"{ttl:.0f} s while connected, {len(segs1)} after an outage", file=sys.stderr)
        finally:
            dm.stop()
            broker.stop()
        self.assertEqual(svc.check_store(store), [])


if __name__ == "__main__":
    svc.main(sys.modules[__name__])
