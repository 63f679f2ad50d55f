#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""lodestoned end to end: the contracts, sessions, security, content, stats and MQTT.

Usage: test_service.py --build BUILD --source SRC --work DIR [unittest args]
"""
import json
import os
import sqlite3
import subprocess
import sys
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import svc  # noqa: E402

ENV = None


class Contracts(unittest.TestCase):
    def test_device_add_prints_the_token_and_nothing_else(self):
        d = ENV.tmpdir("dev")
        store = os.path.join(d, "s.db")
        out = ENV.run("device", "add", "--store", store, "--id", "phone-1")
        self.assertRegex(out.stdout, r"^[0-9a-f]{64}\n$")
        self.assertEqual(out.stderr, "")
        # the store keeps a digest only
        db = sqlite3.connect(store)
        row = db.execute("SELECT token_sha256, role FROM devices WHERE id = 'phone-1'").fetchone()
        self.assertEqual(row[1], "phone")
        self.assertNotEqual(row[0], out.stdout.strip())
        db.close()
        again = ENV.run("device", "add", "--store", store, "--id", "phone-1", check=False)
        self.assertNotEqual(again.returncode, 0)
        self.assertEqual(again.stdout, "")
        bad = ENV.run("device", "add", "--store", store, "--id", "x", "--role", "root",
                      check=False)
        self.assertEqual(bad.returncode, 2)
        self.assertIn("--role", bad.stderr)
        ok = ENV.run("device", "add", "--store", store, "--id", "web", "--role", "console")
        self.assertRegex(ok.stdout, r"^[0-9a-f]{64}\n$")

    def test_beacon_list_health_shows_each_beacons_latest_report(self):
        d = ENV.tmpdir("health")
        store = os.path.join(d, "s.db")
        ENV.run("beacon", "import", "--store", store, "--scenario", "room")  # ids 0-4
        db = sqlite3.connect(store)
        now_us = int(time.time() * 1e6)
        # what lodestoned stores from a beacon's BeaconHealth: 3 heard just now, 1 a minute
        # ago, 9 is on the bus but not in the beacon map
        for bid, age_s, att, succ in ((3, 1, 200, 150), (1, 60, 10, 10), (9, 2, 4, 0)):
            db.execute("INSERT INTO beacon_health(id, uptime_ms, attempts, successes, timeouts, "
                       "rx_errors, resets, temperature_c, voltage_v, config_version, updated_us) "
                       "VALUES (?, 5000, ?, ?, 50, 2, 1, 40.5, 3.3, 77, ?)",
                       (bid, att, succ, now_us - age_s * 1000000))
        db.commit()
        db.close()
        plain = ENV.run("beacon", "list", "--store", store).stdout.splitlines()
        self.assertEqual(plain[0], "id,x,y,z,tx_antenna_delay,rx_antenna_delay,name")
        self.assertEqual(len(plain), 6)
        out = ENV.run("beacon", "list", "--store", store, "--health").stdout.splitlines()
        head = out[0].split(",")
        self.assertEqual(head[:4], ["id", "name", "status", "age_s"])
        rows = {r.split(",")[0]: dict(zip(head, r.split(","))) for r in out[1:]}
        self.assertEqual(sorted(rows, key=int), ["0", "1", "2", "3", "4", "9"])
        self.assertEqual(rows["3"]["status"], "ok")
        self.assertAlmostEqual(float(rows["3"]["age_s"]), 1, delta=5)
        self.assertEqual(rows["3"]["success_pct"], "75.0")
        self.assertEqual(rows["3"]["config_version"], "77")
        self.assertEqual(rows["1"]["status"], "stale")  # older than --stale 10
        self.assertEqual(rows["9"]["status"], "not-in-map")
        self.assertEqual(rows["0"]["status"], "never")
        longer = ENV.run("beacon", "list", "--store", store, "--health", "--stale", "120")
        self.assertIn("\n1,,ok,", longer.stdout)
        bad = ENV.run("beacon", "list", "--store", store, "--health", "--stale", "0", check=False)
        self.assertEqual(bad.returncode, 2)
        self.assertIn("--stale", bad.stderr)

    def test_a_missing_store_is_created_and_sigterm_stops_the_daemon(self):
        d = ENV.tmpdir("create")
        store = os.path.join(d, "new.db")
        self.assertFalse(os.path.exists(store))
        dm = svc.Daemon(ENV, store)
        self.assertTrue(os.path.exists(store))
        self.assertEqual(dm.stop(), 0)
        self.assertIn("stopped", dm.text())

    def test_a_bad_config_line_names_file_line_and_key(self):
        d = ENV.tmpdir("conf")
        conf = os.path.join(d, "bad.conf")
        with open(conf, "w") as f:
            f.write("# comment\nworkers = 2\n\nestimator.particles = lots\n")
        out = subprocess.run([ENV.lodestoned, "--listen", "127.0.0.1:0", "--store",
                              os.path.join(d, "s.db"), "--config", conf],
                             capture_output=True, text=True, timeout=30)
        self.assertEqual(out.returncode, 1)
        self.assertIn(f"{conf}:4: key 'estimator.particles'", out.stderr)
        with open(conf, "w") as f:
            f.write("rate.messages_per_s = 10\nno.such.key = 1\n")
        out = subprocess.run([ENV.lodestoned, "--listen", "127.0.0.1:0", "--store",
                              os.path.join(d, "s.db"), "--config", conf],
                             capture_output=True, text=True, timeout=30)
        self.assertIn(f"{conf}:2: key 'no.such.key': unknown key", out.stderr)

    def test_unknown_options_are_refused(self):
        out = subprocess.run([ENV.lodestoned, "--listen", "127.0.0.1:0", "--store", "x.db",
                              "--mqqt", "1"], capture_output=True, text=True, timeout=30)
        self.assertEqual(out.returncode, 2)
        self.assertIn("unknown option --mqqt", out.stderr)
        out = ENV.run("phone", "--connect", "127.0.0.1:1", "--token", "t", "--scenario", "room",
                      "--partciles", "1", check=False)
        self.assertEqual(out.returncode, 2)


class Sessions(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.dir = ENV.tmpdir("sessions")
        cls.store = os.path.join(cls.dir, "s.db")
        cls.token = ENV.device(cls.store, "phone-a")
        cls.token_b = ENV.device(cls.store, "phone-b")
        cls.console = ENV.device(cls.store, "console-1", "console")
        ENV.run("beacon", "import", "--store", cls.store, "--scenario", "room")
        cls.broker = svc.Broker(ENV, "sessions")
        cls.d = svc.Daemon(ENV, cls.store, mqtt=cls.broker.port,
                           config={"session.linger_s": 30, "rate.messages_per_s": 0,
                                   "mqtt.gateway_id": "gw-test", "mqtt.stats_s": 0.2,
                                   "estimator.particles": 1000,
                                   # says so in map/version (it decays every 600 s: not
                                   # within these tests)
                                   "map.half_life_days": 12.5})

    @classmethod
    def tearDownClass(cls):
        cls.d.stop()
        cls.broker.stop()

    def test_unknown_token_gets_an_auth_error_and_the_connection_closes(self):
        c = svc.Client(ENV, self.d.port)
        e = ENV.pb.Envelope()
        e.hello.protocol_version = 1
        e.hello.token = "0" * 64
        c.send(e)
        err = c.expect("error")
        self.assertEqual(err.error.code, ENV.pb.ERROR_AUTH)
        self.assertTrue(c.closed())
        c.close()

    def test_messages_before_hello_are_refused(self):
        c = svc.Client(ENV, self.d.port)
        e = ENV.pb.Envelope()
        e.vio.time_us = 1
        c.send(e)
        self.assertEqual(c.expect("error").error.code, ENV.pb.ERROR_AUTH)
        self.assertTrue(c.closed())
        c.close()

    def test_a_token_does_not_open_another_devices_session(self):
        c = svc.Client(ENV, self.d.port)
        e = ENV.pb.Envelope()
        e.hello.protocol_version = 1
        e.hello.token = self.token
        e.hello.device_id = "phone-b"
        c.send(e)
        self.assertEqual(c.expect("error").error.code, ENV.pb.ERROR_AUTH)
        self.assertTrue(c.closed())
        c.close()

    def test_a_reconnecting_phone_gets_its_session_back(self):
        c = svc.Client(ENV, self.d.port)
        w1 = c.hello(self.token, ":reconnect")
        c.close()
        time.sleep(0.2)
        c2 = svc.Client(ENV, self.d.port)
        w2 = c2.hello(self.token, ":reconnect")
        self.assertEqual(w1.welcome.session_id, w2.welcome.session_id)
        # while connected, a second connection of the same device takes over
        c3 = svc.Client(ENV, self.d.port)
        w3 = c3.hello(self.token, ":reconnect")
        self.assertEqual(w3.welcome.session_id, w1.welcome.session_id)
        self.assertTrue(c2.closed())
        c2.close()
        c3.close()
        other = svc.Client(ENV, self.d.port)
        w4 = other.hello(self.token, ":another")
        self.assertNotEqual(w4.welcome.session_id, w1.welcome.session_id)
        other.close()

    def test_a_frame_of_another_version_gets_a_version_error_and_close(self):
        c = svc.Client(ENV, self.d.port)
        c.hello(self.token, ":v2")
        with open(os.path.join(ENV.vectors, "21-frame-version-2.bin"), "rb") as f:
            c.send_raw(f.read())
        self.assertEqual(c.expect("error").error.code, ENV.pb.ERROR_VERSION)
        self.assertTrue(c.closed())
        c.close()

    def test_duplicates_gaps_and_old_seqs_are_counted_and_skipped(self):
        c = svc.Client(ENV, self.d.port)
        c.hello(self.token, ":seq")
        e = ENV.pb.Envelope()
        e.mag.time_us = 1000
        e.mag.field_ut.x = 20
        c.send(e, seq=2)
        c.send(e, seq=2)   # duplicate
        c.send(e, seq=10)  # 7 lost
        c.send(e, seq=5)   # out of order
        c.send(e, seq=0)   # unnumbered
        c.seq = 10
        st = c.stats()
        self.assertEqual(st.messages_duplicate, 1)
        self.assertEqual(st.messages_lost, 7)
        self.assertEqual(st.messages_out_of_order, 1)
        self.assertEqual(st.messages_unsupported, 1)
        c.close()

    def test_poses_come_back_and_stats_reach_mqtt(self):
        m = svc.Mqtt(self.broker.port, ["lodestone/#"])
        try:
            r, _ = svc.phone(ENV, self.d, self.token_b, "--scenario", "room", "--speed", "4",
                             "--duration", "12")
            self.assertEqual(r["lost"], 0)
            self.assertEqual(r["misordered"], 0)
            self.assertGreater(r["rows"], 600)  # 60 Hz once initialized
            self.assertGreater(r["latency_samples"], 400)
            m.wait(lambda t, p, ret: t == "lodestone/device/phone-b/pose" and
                   json.loads(p)["status"] == "POSE_TRACKING")
            m.wait(lambda t, p, ret: t == "lodestone/device/phone-b/stats" and
                   int(json.loads(p).get("frames_ok", "0")) > 100)
            m.wait(lambda t, p, ret: t == "lodestone/gateway/gw-test/status" and
                   json.loads(p)["state"] == "online")
            m.wait(lambda t, p, ret: t == "lodestone/gateway/gw-test/stats")
            _, p, _ = m.wait(lambda t, p, ret: t == "lodestone/map/version" and
                             json.loads(p)["version"] >= 1, timeout=15)
            v = json.loads(p)
            self.assertEqual((v["gateway"], v["cell_m"], v["half_life_days"]),
                             ("gw-test", 0.3, 12.5))
        finally:
            m.close()

    def test_content_edits_follow_the_version_rule_and_permissions(self):
        a = svc.Client(ENV, self.d.port)
        a.hello(self.token, ":content-a")
        b = svc.Client(ENV, self.d.port)
        b.hello(self.token_b, ":content-b")
        k = svc.Client(ENV, self.d.port)
        k.hello(self.console, "")
        pb = ENV.pb

        def anchor(id_, x, version=0, deleted=False, payload=b"lamp"):
            e = pb.Envelope()
            e.content.id = id_
            e.content.pose.position.x = x
            e.content.pose.position.y = 2
            e.content.pose.orientation.w = 1
            e.content.payload = payload
            e.content.version = version
            e.content.deleted = deleted
            return e

        def next_content(c, id_, version=None):
            while True:
                e = c.expect("content")
                if e.content.id == id_ and (version is None or e.content.version == version):
                    return e.content

        a.send(anchor("lamp-1", 1.0))
        for c in (a, b, k):
            got = next_content(c, "lamp-1")
            self.assertEqual(got.version, 1)
            self.assertEqual(got.owner, "phone-a:content-a")
        # b may not move a's anchor
        seq = b.send(anchor("lamp-1", 5.0, version=1))
        err = b.expect("error")
        self.assertEqual((err.error.code, err.error.ref_seq), (pb.ERROR_PERMISSION, seq))
        # a moves it (v2); a stale edit from v1 is a conflict and gets the current state
        a.send(anchor("lamp-1", 2.0, version=1))
        self.assertEqual(next_content(a, "lamp-1").version, 2)
        seq = a.send(anchor("lamp-1", 3.0, version=1))
        err = a.expect("error")
        self.assertEqual((err.error.code, err.error.ref_seq), (pb.ERROR_CONFLICT, seq))
        cur = next_content(a, "lamp-1")
        self.assertEqual((cur.version, round(cur.pose.position.x, 3)), (2, 2.0))
        # the console edits anyone's anchor, and deletes it
        k.send(anchor("lamp-1", 4.0, version=2))
        self.assertEqual(next_content(b, "lamp-1", 3).version, 3)
        k.send(anchor("lamp-1", 4.0, version=3, deleted=True))
        gone = next_content(a, "lamp-1", 4)
        self.assertTrue(gone.deleted)
        self.assertEqual(gone.version, 4)
        # an edit of something that does not exist
        a.send(anchor("nothing", 1.0, version=3))
        self.assertEqual(a.expect("error").error.code, pb.ERROR_NOT_FOUND)
        for c in (a, b, k):
            c.close()
        # it is in the store (within a store flush)
        end = time.time() + 5
        row = None
        while time.time() < end and row != (4, 1):
            time.sleep(0.05)
            db = sqlite3.connect(self.store, timeout=5)
            row = db.execute("SELECT version, deleted FROM anchors WHERE id = 'lamp-1'").fetchone()
            db.close()
        self.assertEqual(row, (4, 1))

    def test_the_rate_limit_drops_and_counts(self):
        d = svc.Daemon(ENV, self.store, config={"rate.messages_per_s": 50, "rate.burst": 20},
                       name="rate")
        try:
            c = svc.Client(ENV, d.port)
            c.hello(self.token, ":rate")
            e = ENV.pb.Envelope()
            e.mag.time_us = 1
            for _ in range(200):
                c.send(e)
            self.assertEqual(c.expect("error").error.code, ENV.pb.ERROR_RATE_LIMIT)
            time.sleep(0.1)
            st = c.stats()
            self.assertGreater(st.messages_dropped_rate, 150)
            c.close()
        finally:
            d.stop()


class Revocation(unittest.TestCase):
    def test_a_revoked_device_is_disconnected_and_its_map_contributions_leave(self):
        d = ENV.tmpdir("revoke")
        store = os.path.join(d, "s.db")
        tok = ENV.device(store, "phone-r")
        ENV.run("beacon", "import", "--store", store, "--scenario", "room")
        dm = svc.Daemon(ENV, store, config={"rate.messages_per_s": 0, "map.publish_s": 0.2,
                                            "estimator.particles": 1000})
        try:
            p = svc.Phone(ENV, dm, tok, "--scenario", "room", "--speed", "5", "--duration", "60")
            # wait for contributions in the store
            end = time.time() + 30
            n = 0
            while time.time() < end and n == 0:
                time.sleep(0.3)
                db = sqlite3.connect(store, timeout=5)
                n = db.execute("SELECT COUNT(*) FROM map_contributions").fetchone()[0]
                db.close()
            self.assertGreater(n, 0)
            ENV.run("device", "revoke", "--store", store, "--id", "phone-r")
            r = p.result(60)
            self.assertLess(r["elapsed_s"], 20)  # closed long before its 12 s of streaming
            end = time.time() + 10
            while time.time() < end:
                db = sqlite3.connect(store, timeout=5)
                n = db.execute("SELECT COUNT(*) FROM map_contributions").fetchone()[0]
                cells = db.execute("SELECT COUNT(*) FROM map_cells").fetchone()[0]
                db.close()
                if n == 0 and cells == 0:
                    break
                time.sleep(0.2)
            self.assertEqual((n, cells), (0, 0))
            c = svc.Client(ENV, dm.port)
            e = ENV.pb.Envelope()
            e.hello.protocol_version = 1
            e.hello.token = tok
            c.send(e)
            self.assertEqual(c.expect("error").error.code, ENV.pb.ERROR_AUTH)
            c.close()
        finally:
            dm.stop()
        self.assertEqual(svc.check_store(store), [])


if __name__ == "__main__":
    svc.main(sys.modules[__name__])
