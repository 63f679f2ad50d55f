#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Two gateways behind two bridged mosquitto brokers share one content set and one map.

Broker B bridges `lodestone/#` both ways to broker A. Gateway 1 talks to A, gateway 2 to B,
each with its own store. Content created by a phone on gateway 1 appears on a phone connected
to gateway 2 (live, and to one that connects later, from the retained state); an edit made on
gateway 2 reaches gateway 1; a stale edit is rejected with ERROR_CONFLICT on either side.

The map: a phone walking on gateway 1 builds map cells; gateway 2's map gets the same cells
with the same statistics, keeps them across a restart, and a fresh phone on gateway 2 starts
with its heading from that map (a heading drawn from the map, not uniform); what that phone
contributes on gateway 2 reaches gateway 1; revoking the first phone's device on gateway 1
takes its contributions out of both maps.

Usage: test_bridge.py --build BUILD --source SRC --work DIR
"""
import csv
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

COLS = ["n", "c", "s", "mag", "mag2", "inc", "inc2"] + [f"w{k}" for k in range(8)]


def map_cells(store):
    db = sqlite3.connect(f"file:{store}?mode=ro", uri=True, timeout=10)
    out = {(r[0], r[1]): r[2:] for r in
           db.execute("SELECT ix, iy, " + ", ".join(COLS) + ", sessions FROM map_cells")}
    db.close()
    return out


def map_difference(m1, m2, rel):
    """Why two maps differ (None: the same cells, every statistic within rel)."""
    if set(m1) != set(m2):
        return f"cells {len(m1)} vs {len(m2)}, {len(set(m1) ^ set(m2))} not in both"
    for k, a in m1.items():
        b = m2[k]
        if a[-1] != b[-1]:
            return f"cell {k}: sessions {a[-1]} vs {b[-1]}"
        for i, (x, y) in enumerate(zip(a[:-1], b[:-1])):
            if abs(x - y) > rel * max(1.0, abs(x), abs(y)):
                return f"cell {k} {COLS[i]}: {x} vs {y}"
    return None


def wait_same(s1, s2, rel, timeout=30.0):
    end = time.time() + timeout
    why = None
    while time.time() < end:
        why = map_difference(map_cells(s1), map_cells(s2), rel)
        if why is None:
            return None
        time.sleep(0.25)
    return why


def wait_stable(store, quiet=1.5, timeout=30.0):
    """The map once it stopped changing for @p quiet seconds (sessions over, all published)."""
    end = time.time() + timeout
    last, since = None, time.time()
    while time.time() < end:
        m = map_cells(store)
        if m != last:
            last, since = m, time.time()
        elif time.time() - since >= quiet:
            return m
        time.sleep(0.1)
    raise AssertionError(f"{store}: the map kept changing")


def heading_time(path, sigma):
    """Seconds from a phone's first pose to its first with sigma_theta below @p sigma."""
    t0 = None
    with open(path) as f:
        for row in csv.DictReader(f):
            t = float(row["t"])
            t0 = t if t0 is None else t0
            if float(row["sigma_theta"]) < sigma:
                return t - t0
    raise AssertionError(f"{path}: sigma_theta never below {sigma}")


def query(store, sql):
    db = sqlite3.connect(f"file:{store}?mode=ro", uri=True, timeout=10)
    r = db.execute(sql).fetchall()
    db.close()
    return r


class Bridge(unittest.TestCase):
    def test_content_created_on_one_gateway_appears_on_a_phone_of_the_other(self):
        a = svc.Broker(ENV, "a")
        b = svc.Broker(ENV, "b", bridge_to=a.port)
        dirs = [ENV.tmpdir("gw1"), ENV.tmpdir("gw2")]
        stores = [os.path.join(x, "s.db") for x in dirs]
        toks = [ENV.device(stores[0], "phone-1"), ENV.device(stores[1], "phone-2")]
        for s in stores:
            ENV.run("beacon", "import", "--store", s, "--scenario", "room")
        conf = {"rate.messages_per_s": 0, "estimator.particles": 500}
        g1 = svc.Daemon(ENV, stores[0], mqtt=a.port, config=dict(conf, **{"mqtt.gateway_id": "gw1"}),
                        name="gw1")
        g2 = svc.Daemon(ENV, stores[1], mqtt=b.port, config=dict(conf, **{"mqtt.gateway_id": "gw2"}),
                        name="gw2")
        watch = svc.Mqtt(a.port, ["lodestone/#"])
        try:
            g1.wait_log("mqtt: connected")
            g2.wait_log("mqtt: connected")
            # the bridge is up when gateway 2's status reaches broker A
            watch.wait(lambda t, p, r: t == "lodestone/gateway/gw2/status", timeout=20)
            # a phone on gateway 2 waits for the anchor a phone on gateway 1 creates
            waiting = svc.Phone(ENV, g2, toks[1], "--scenario", "idle", "--duration", "1",
                                "--wait-anchor", "lamp-7", "--timeout", "30", name="waiting")
            time.sleep(1.0)
            creator, _ = svc.phone(ENV, g1, toks[0], "--scenario", "idle", "--duration", "2",
                                   "--create-anchor", "lamp-7,3.5,2.25,1.5,a lamp",
                                   "--wait-anchor", "lamp-7")
            self.assertTrue(any(x["id"] == "lamp-7" for x in creator["anchors"]))
            r = waiting.result(60)
            got = [x for x in r["anchors"] if x["id"] == "lamp-7"]
            self.assertEqual(len(got), 1, r)
            self.assertEqual(got[0]["version"], 1)
            self.assertEqual(got[0]["owner"], "phone-1")
            self.assertEqual(got[0]["beacon"], [3.5, 2.25, 1.5])
            self.assertIsNotNone(got[0]["ar"])  # where the phone on gateway 2 renders it
            # JSON for web clients, retained, on both brokers
            watch.wait(lambda t, p, r: t == "lodestone/content/lamp-7" and
                       json.loads(p)["version"] == 1 and r in (True, False))
            # a phone that connects to gateway 2 later gets it at Welcome
            late, _ = svc.phone(ENV, g2, toks[1], "--scenario", "idle", "--duration", "0.5",
                                "--device-id", ":late", "--wait-anchor", "lamp-7")
            self.assertTrue(any(x["id"] == "lamp-7" for x in late["anchors"]))
            # an edit on gateway 2 (by the owner's console) reaches gateway 1 and its store
            console = ENV.device(stores[1], "console", "console")
            k = svc.Client(ENV, g2.port)
            k.hello(console)
            e = ENV.pb.Envelope()
            e.content.id = "lamp-7"
            e.content.pose.position.x = 4.0
            e.content.pose.orientation.w = 1
            e.content.version = 1
            k.send(e)
            c1 = svc.Client(ENV, g1.port)
            c1.hello(toks[0])  # the owner
            end = time.time() + 15
            seen = None
            while time.time() < end:
                m = c1.expect("content", timeout=15)
                if m.content.id == "lamp-7" and m.content.version == 2:
                    seen = m.content
                    break
            self.assertIsNotNone(seen)
            self.assertAlmostEqual(seen.pose.position.x, 4.0, places=5)
            # the same stale edit is a conflict on gateway 1 as well
            e.content.version = 1
            c1.send(e)
            self.assertEqual(c1.expect("error").error.code, ENV.pb.ERROR_CONFLICT)
            c1.close()
            k.close()
            end = time.time() + 5
            row = None
            while time.time() < end and row != (2,):
                db = sqlite3.connect(stores[0], timeout=5)
                row = db.execute("SELECT version FROM anchors WHERE id = 'lamp-7'").fetchone()
                db.close()
                time.sleep(0.1)
            self.assertEqual(row, (2,))
        finally:
            watch.close()
            g1.stop()
            g2.stop()
            b.stop()
            a.stop()

    def test_the_map_built_on_one_gateway_is_the_map_of_the_other(self):
        a = svc.Broker(ENV, "ma")
        b = svc.Broker(ENV, "mb", bridge_to=a.port)
        dirs = [ENV.tmpdir("mgw1"), ENV.tmpdir("mgw2")]
        stores = [os.path.join(x, "s.db") for x in dirs]
        walker = ENV.device(stores[0], "walker")
        fresh = ENV.device(stores[1], "fresh")
        for s in stores:
            ENV.run("beacon", "import", "--store", s, "--scenario", "room")
        conf = {"rate.messages_per_s": 0, "estimator.particles": 1000, "map.publish_s": 0.5,
                "session.linger_s": 0.3}
        c1 = dict(conf, **{"mqtt.gateway_id": "gw1"})
        c2 = dict(conf, **{"mqtt.gateway_id": "gw2"})
        g1 = svc.Daemon(ENV, stores[0], mqtt=a.port, config=c1, name="mgw1")
        g2 = svc.Daemon(ENV, stores[1], mqtt=b.port, config=c2, name="mgw2")
        watch = svc.Mqtt(b.port, ["lodestone/sync/map/#", "lodestone/gateway/+/stats"])
        # Decay runs on each gateway's own clock; a state that arrives t seconds after it was
        # taken is aged by t at the configured half-life (30 days): 10 s is 2.7e-6 of it.
        rel = 1e-5
        try:
            g1.wait_log("mqtt: connected")
            g2.wait_log("mqtt: connected")
            watch.wait(lambda t, p, r: t == "lodestone/gateway/gw1/stats", timeout=20)
            out1 = os.path.join(dirs[0], "walker.csv")
            r, _ = svc.phone(ENV, g1, walker, "--scenario", "room", "--speed", svc.WALK_SPEED,
                             "--duration", "90", "--seed", "10", "--out", out1)
            self.assertEqual(r["lost"], 0)
            g1.wait_log("session s1 of walker ended")
            self.assertGreater(len(wait_stable(stores[0])), 50)
            # gateway 1's segments went over the bridge as retained MapContributions
            watch.wait(lambda t, p, r: t.startswith("lodestone/sync/map/gw1/"), timeout=20)
            self.assertIsNone(wait_same(stores[0], stores[1], rel))
            built = map_cells(stores[0])
            remote = query(stores[1], "SELECT COUNT(*) FROM map_remote WHERE origin = 'gw1'")
            self.assertGreater(remote[0][0], 0)
            self.assertEqual(query(stores[1], "SELECT COUNT(*) FROM map_remote WHERE "
                                              "origin = 'gw2'"), [(0,)])
            # the same map after a restart (the store has it; the retained states that come
            # again are not newer, so nothing changes)
            g2.stop()
            g2 = svc.Daemon(ENV, stores[1], mqtt=b.port, config=c2, name="mgw2b")
            g2.wait_log("mqtt: connected")
            g2.wait_log(f", {len(built)} cells, weight", timeout=10)
            time.sleep(2.0)
            self.assertIsNone(map_difference(built, map_cells(stores[1]), rel))
            # a fresh phone on gateway 2 starts from the map: its first heading is drawn from
            # the map (Eq. 4), where the walker on gateway 1, which started with no map, had a
            # uniform one
            out2 = os.path.join(dirs[1], "fresh.csv")
            r, _ = svc.phone(ENV, g2, fresh, "--scenario", "room", "--speed", svc.WALK_SPEED,
                             "--duration", "60", "--seed", "10", "--out", out2)
            self.assertEqual(r["lost"], 0)
            # The same walk (seed) as the walker's, whose session on gateway 1 started with no
            # map: from the map, its heading is within 20° (0.35 rad) in under half the time
            # the walker needed to find it from motion and ranges alone.
            s_map, s_none = heading_time(out2, 0.35), heading_time(out1, 0.35)
            self.assertLess(s_map, 0.5 * s_none)
            # what the fresh phone contributed on gateway 2 reaches gateway 1
            g2.wait_log("of fresh ended")
            wait_stable(stores[1])
            self.assertIsNone(wait_same(stores[0], stores[1], rel))
            both = map_cells(stores[0])
            w_before = sum(v[0] for v in both.values())
            fresh_segs = query(stores[0], "SELECT COUNT(*) FROM map_remote r JOIN map_segments "
                                          "g ON g.id = r.segment_id WHERE r.origin = 'gw2' "
                                          "AND g.device_id = 'fresh' AND g.state != 2")[0][0]
            # revoking the walker on gateway 1 takes its contributions out of both maps
            ENV.run("device", "revoke", "--store", stores[0], "--id", "walker")
            g1.wait_log("contributions of revoked device walker rolled back", timeout=10)
            end = time.time() + 30
            while time.time() < end and query(
                    stores[1], "SELECT COUNT(*) FROM map_remote r JOIN map_segments g ON "
                               "g.id = r.segment_id WHERE r.origin = 'gw1' AND g.state != 2"
                               )[0][0] > 0:
                time.sleep(0.2)
            self.assertEqual(query(stores[0], "SELECT COUNT(*) FROM map_segments WHERE "
                                              "device_id = 'walker' AND state != 2"), [(0,)])
            self.assertEqual(query(stores[1], "SELECT COUNT(*) FROM map_remote r JOIN "
                                              "map_segments g ON g.id = r.segment_id WHERE "
                                              "r.origin = 'gw1' AND g.state != 2"), [(0,)])
            self.assertIsNone(wait_same(stores[0], stores[1], rel))
            left = map_cells(stores[1])
            w_after = sum(v[0] for v in left.values())
            other = map_cells(stores[0])
            worst = max((abs(x - y) / max(1.0, abs(x), abs(y)) for k, v in left.items()
                         for x, y in zip(v[:-1], other[k][:-1])), default=0.0)
            self.assertLess(w_after, w_before)
            if fresh_segs == 0:
                self.assertEqual(left, {})
            # the wire form, as any protobuf reader sees it
            t, p, ret = watch.wait(lambda t, p, r: t.startswith("lodestone/sync/map/gw1/") and
                                   len(p) > 200)
            m = ENV.pb.MapContribution.FromString(p)
            self.assertEqual((m.gateway, t), ("gw1", f"lodestone/sync/map/gw1/{m.segment}"))
            self.assertTrue(all(len(c.sector) == 8 for c in m.cells))
            # quiet: no gateway passes on what it received, so nothing goes round the bridge
            time.sleep(1.0)
            with watch.lock:
                n0 = sum(1 for x in watch.msgs if x[0].startswith("lodestone/sync/map/"))
            time.sleep(3.0)
            with watch.lock:
                n1 = sum(1 for x in watch.msgs if x[0].startswith("lodestone/sync/map/"))
            self.assertEqual(n1, n0)
            # a state claiming to be gateway 2's own comes back to it: ignored (an echo);
            # garbage on the topic is counted and skipped
            forged = ENV.pb.MapContribution(gateway="gw2", segment=999999, session=1,
                                            device="forged", state=1,
                                            revision=time.time_ns() // 1000)
            c = forged.cells.add(ix=1000, iy=1000, n=50, c=50, s=0)
            c.sector.extend([50.0] + [0.0] * 7)
            inject = svc.Mqtt(b.port, [], name="inject")
            inject.publish("lodestone/sync/map/gw2/999999", forged.SerializeToString())
            inject.publish("lodestone/sync/map/gw9/1", b"\xff\xff\xff")
            watch.wait(lambda t, p, r: t == "lodestone/gateway/gw2/stats" and
                       json.loads(p)["map_sync_echoes"] >= 1 and
                       json.loads(p)["map_sync_bad"] >= 1, timeout=15)
            inject.close()
            self.assertNotIn((1000, 1000), map_cells(stores[1]))
            self.assertTrue(g2.alive())
            v1 = query(stores[0], "SELECT value FROM meta WHERE key = 'map_version'")[0][0]
            v2 = query(stores[1], "SELECT value FROM meta WHERE key = 'map_version'")[0][0]
            print(f"\n  map sync: walker on gw1 built {len(built)} cells, the same on gw2 "
                  f"(rel {rel:g}); same walk on gw2 from the map: heading within 20 deg after {s_map:.2f} s "
                  f"(without a map {s_none:.2f} s); both phones {len(both)} cells, "
                  f"weight {w_before:.1f}; after revoking the walker {len(left)} cells, "
                  f"weight {w_after:.1f} on both (largest relative difference {worst:.1e}); "
                  f"map versions gw1 {v1}, gw2 {v2}",
                  file=sys.stderr)
        finally:
            watch.close()
            g1.stop()
            g2.stop()
            b.stop()
            a.stop()
        for s in stores:
            self.assertEqual(svc.check_store(s), [])


if __name__ == "__main__":
    svc.main(sys.modules[__name__])
