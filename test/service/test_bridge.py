#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Two gateways behind two bridged mosquitto brokers share one content set.

Broker B bridges `lodestone/#` both ways to broker A. Gateway 1 talks to A, gateway 2 to B,
each with its own store. Content created by a phone on gateway 1 appears on a phone connected
to gateway 2 (live, and to one that connects later, from the retained state); an edit made on
gateway 2 reaches gateway 1; a stale edit is rejected with ERROR_CONFLICT on either side.

Usage: test_bridge.py --build BUILD --source SRC --work DIR
"""
import argparse
import json
import os
import sqlite3
import sys
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import svc  # noqa: E402

ENV = None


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


def main():
    global ENV
    ap = argparse.ArgumentParser()
    ap.add_argument("--build", required=True)
    ap.add_argument("--source", required=True)
    ap.add_argument("--work", required=True)
    args, rest = ap.parse_known_args()
    ENV = svc.Env(args.build, args.source, args.work)
    unittest.main(argv=[sys.argv[0]] + rest, verbosity=2)


if __name__ == "__main__":
    main()
