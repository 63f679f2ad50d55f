#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""The web console end to end: lodestoned publishing to a real mosquitto, phones walking the
`room`, and `lodestone console` serving what the broker carries over HTTP.

Usage: test_console.py --build BUILD --source SRC --work DIR [unittest args]
"""
import base64
import csv
import io
import json
import math
import os
import socket
import sys
import time
import unittest
import urllib.error
import urllib.parse
import urllib.request

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import svc  # noqa: E402

ENV = None


def get(port, path, host=None, timeout=5):
    req = urllib.request.Request(f"http://127.0.0.1:{port}{path}")
    if host:
        req.add_header("Host", host)
    try:
        with urllib.request.urlopen(req, timeout=timeout) as r:
            return r.status, r.headers, r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.headers, e.read()


def raw(port, data: bytes, timeout=5):
    """Send @p data as it is; return the whole answer."""
    s = socket.create_connection(("127.0.0.1", port), timeout)
    try:
        s.sendall(data)
        out = b""
        while True:
            b = s.recv(65536)
            if not b:
                return out
            out += b
    finally:
        s.close()


def post(port, path, form, token=None, timeout=15):
    """POST @p form (a dict, or bytes as they are) as application/x-www-form-urlencoded."""
    data = form if isinstance(form, bytes) else urllib.parse.urlencode(form).encode()
    req = urllib.request.Request(f"http://127.0.0.1:{port}{path}", data=data, method="POST")
    req.add_header("Content-Type", "application/x-www-form-urlencoded")
    if token is not None:
        req.add_header("Authorization", "Bearer " + token)
    try:
        with urllib.request.urlopen(req, timeout=timeout) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as e:
        return e.code, json.loads(e.read())


class Events:
    """/api/events read as a browser's EventSource would: (event, data) pairs."""

    def __init__(self, port):
        self.s = socket.create_connection(("127.0.0.1", port), 5)
        self.s.sendall(b"GET /api/events HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
        self.buf = b""
        head = self._until(b"\r\n\r\n")
        assert head.startswith(b"HTTP/1.1 200"), head
        assert b"text/event-stream" in head, head

    def _until(self, sep, timeout=10):
        end = time.time() + timeout
        while sep not in self.buf:
            self.s.settimeout(max(0.01, end - time.time()))
            b = self.s.recv(65536)
            if not b:
                raise AssertionError("the event stream closed")
            self.buf += b
        i = self.buf.index(sep)
        out, self.buf = self.buf[:i], self.buf[i + len(sep):]
        return out

    def next(self, timeout=10):
        while True:
            block = self._until(b"\n\n", timeout).decode()
            name, data = "message", []
            for line in block.split("\n"):
                if line.startswith("event: "):
                    name = line[7:]
                elif line.startswith("data: "):
                    data.append(line[6:])
            if data:  # comments (": keepalive") and "retry:" alone carry no event
                return name, json.loads("\n".join(data))

    def wait(self, pred, timeout=10):
        end = time.time() + timeout
        while time.time() < end:
            name, data = self.next(max(0.05, end - time.time()))
            if pred(name, data):
                return name, data
        raise AssertionError("no such event")

    def close(self):
        self.s.close()


class Console(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.dir = ENV.tmpdir("console")
        cls.store = os.path.join(cls.dir, "s.db")
        cls.token = ENV.device(cls.store, "phone-c")
        ENV.run("beacon", "import", "--store", cls.store, "--scenario", "room")
        cls.beacons = {int(r["id"]): (float(r["x"]), float(r["y"]), float(r["z"]))
                       for r in csv.DictReader(io.StringIO(
                           ENV.run("beacon", "list", "--store", cls.store).stdout))}
        cls.console_token = ENV.device(cls.store, "web", "console")
        cls.broker = svc.Broker(ENV, "console")
        cls.d = svc.Daemon(ENV, cls.store, mqtt=cls.broker.port,
                           config={"mqtt.gateway_id": "gw-c", "mqtt.stats_s": 0.5,
                                   "rate.messages_per_s": 0, "estimator.particles": 1000})
        cls.port = svc.free_port()
        cls.con = svc.Proc([ENV.lodestone, "console", "--mqtt", f"127.0.0.1:{cls.broker.port}",
                            "--listen", f"127.0.0.1:{cls.port}"],
                           os.path.join(cls.dir, "console.log"))
        cls.con.wait_log(f"http://127.0.0.1:{cls.port}/")
        # a second console that edits content through the gateway
        cls.eport = svc.free_port()
        cls.econ = svc.Proc([ENV.lodestone, "console", "--mqtt", f"127.0.0.1:{cls.broker.port}",
                             "--listen", f"127.0.0.1:{cls.eport}", "--gateway", cls.d.addr,
                             "--token", cls.console_token],
                            os.path.join(cls.dir, "console-edit.log"))
        cls.econ.wait_log(f"http://127.0.0.1:{cls.eport}/")
        # one walk in the room, with an anchor: poses, a session's map segments, content
        cls.walk, _ = svc.phone(ENV, cls.d, cls.token, "--scenario", "room", "--speed", "4",
                                "--duration", "20", "--create-anchor", "lamp,1.5,2.0,1.2,desk lamp")

    @classmethod
    def tearDownClass(cls):
        cls.econ.stop()
        cls.con.stop()
        cls.d.stop()
        cls.broker.stop()

    def state(self):
        code, headers, body = get(self.port, "/api/state")
        self.assertEqual(code, 200)
        self.assertEqual(headers["Content-Type"], "application/json")
        return json.loads(body)

    def test_the_page_is_served_self_contained(self):
        code, headers, body = get(self.port, "/")
        self.assertEqual(code, 200)
        self.assertTrue(headers["Content-Type"].startswith("text/html"))
        page = body.decode()
        self.assertIn("<canvas", page)
        self.assertIn("EventSource", page)        # live, from /api/events
        self.assertIn('"api/events"', page)        # relative: it works behind a proxy's path
        self.assertIn('"api/state"', page)
        self.assertNotRegex(page, r"(src|href)=\"https?://")  # nothing from elsewhere: offline
        code, headers, body = get(self.port, "/", host="127.0.0.1:1")
        self.assertEqual(code, 200)
        self.assertEqual(get(self.port, "/index.html")[0], 200)

    def test_the_state_shows_beacons_the_phone_its_content_and_the_map(self):
        self.assertEqual(self.walk["lost"], 0)
        ok = svc.wait_for(lambda: len(self.state()["map"]["cells"]) > 0, 20)
        st = self.state()
        topics = st["topics"]
        self.assertTrue(st["console"]["connected"])
        # each malformed message (another test sends one) is reported as it is skipped
        self.assertEqual(st["console"]["malformed"], self.con.text().count(": skipped "))
        # every beacon of the store, at its position (single precision, as BeaconInfo has it)
        for bid, pos in self.beacons.items():
            info = topics[f"lodestone/beacon/{bid}/info"]["payload"]
            for axis, v in zip("xyz", pos):
                self.assertAlmostEqual(info["position"].get(axis, 0.0), v, places=3)
        # the phone's last pose: tracking, inside the room the beacons span (a 1 m margin)
        pose = topics["lodestone/device/phone-c/pose"]["payload"]
        self.assertEqual(pose["status"], "POSE_TRACKING")
        xs = [p[0] for p in self.beacons.values()]
        ys = [p[1] for p in self.beacons.values()]
        x, y = pose["position"]["x"], pose["position"]["y"]
        self.assertTrue(min(xs) - 1 <= x <= max(xs) + 1 and min(ys) - 1 <= y <= max(ys) + 1,
                        (x, y, xs, ys))
        self.assertLess(pose["sigma_xy"], 0.5)
        # the walk so far, kept by the console for a page loaded later: oldest first, inside
        # the room, the last point the pose itself
        trail = topics["lodestone/device/phone-c/pose"]["trail"]
        self.assertGreater(len(trail), 10)
        self.assertEqual(trail[-1][3], pose["time_us"])
        self.assertEqual(trail, sorted(trail, key=lambda q: -q[2]))
        for tx, ty, _, _ in trail:
            self.assertTrue(min(xs) - 1 <= tx <= max(xs) + 1 and min(ys) - 1 <= ty <= max(ys) + 1,
                            (tx, ty))
        ss = topics["lodestone/device/phone-c/session"]["payload"]
        self.assertIn(ss["state"], ("disconnected", "ended"))
        # what its Hello said it does, by name, and the role of its token
        self.assertEqual((ss["role"], ss["capabilities"]),
                         ("phone", ["vio", "mag", "ranges", "content", "pose"]))
        anchor = topics["lodestone/content/lamp"]["payload"]
        self.assertAlmostEqual(anchor["pose"]["position"]["x"], 1.5, places=3)
        self.assertEqual(anchor["owner"], "phone-c")
        self.assertEqual(topics["lodestone/gateway/gw-c/status"]["payload"]["state"], "online")
        self.assertIn("lodestone/gateway/gw-c/stats", topics)
        # the map the session published: cells of map.cell_m where the phone walked
        self.assertTrue(ok, "no map cells reached the console")
        m = st["map"]
        self.assertEqual(m["cell_m"], 0.3)
        self.assertGreaterEqual(m["segments"], 1)
        for ix, iy, d, w, r in m["cells"]:
            cx, cy = (ix + 0.5) * m["cell_m"], (iy + 0.5) * m["cell_m"]
            self.assertTrue(min(xs) - 1.5 <= cx <= max(xs) + 1.5 and
                            min(ys) - 1.5 <= cy <= max(ys) + 1.5, (cx, cy))
            self.assertTrue(-math.pi <= d <= math.pi and w > 0 and 0 <= r <= 1)
        for k, v in topics.items():
            self.assertGreaterEqual(v["age_s"], 0, k)

    def test_the_event_stream_starts_with_the_state_then_carries_each_message(self):
        ev = Events(self.port)
        m = svc.Mqtt(self.broker.port, [], name="console-test")
        try:
            name, data = ev.next()
            self.assertEqual(name, "state")
            self.assertIn("lodestone/beacon/0/info", data["topics"])
            before = self.state()["console"]["malformed"]
            pose = {"device_id": "ghost", "position": {"x": 3.25, "y": -1, "z": 1.2},
                    "status": "POSE_CONVERGING"}
            m.publish("lodestone/device/ghost/pose", json.dumps(pose).encode())
            name, data = ev.wait(lambda n, d: n == "msg" and
                                 d["topic"] == "lodestone/device/ghost/pose")
            self.assertEqual(data["payload"], pose)
            # not JSON: counted and skipped, never handed to the page
            m.publish("lodestone/device/ghost2/pose", b"{\"position\": ")
            m.publish("lodestone/device/ghost3/pose", json.dumps({"ok": 1}).encode())
            name, data = ev.wait(lambda n, d: n == "msg" and "ghost" in d["topic"])
            self.assertEqual(data["topic"], "lodestone/device/ghost3/pose")
            st = self.state()
            self.assertEqual(st["console"]["malformed"], before + 1)
            self.assertNotIn("lodestone/device/ghost2/pose", st["topics"])
            self.assertIn("lodestone/device/ghost2/pose", self.con.text())
            # a retained message cleared: the page is told the topic is gone
            m.publish("lodestone/device/ghost/pose", b"", retain=True)
            name, data = ev.wait(lambda n, d: n == "msg" and
                                 d["topic"] == "lodestone/device/ghost/pose")
            self.assertIsNone(data["payload"])
            self.assertNotIn("lodestone/device/ghost/pose", self.state()["topics"])
            # the console's own counters come every 2 s
            ev.wait(lambda n, d: n == "console" and d["clients"] >= 1, timeout=5)
        finally:
            m.close()
            ev.close()

    def test_bad_requests_get_their_status_and_the_console_keeps_serving(self):
        bad0 = self.state()["console"]["http_bad"]
        self.assertTrue(raw(self.port, b"POST / HTTP/1.1\r\nHost: localhost\r\n\r\n")
                        .startswith(b"HTTP/1.1 405"))
        self.assertTrue(raw(self.port, b"garbage\r\n\r\n").startswith(b"HTTP/1.1 400"))
        self.assertTrue(raw(self.port, b"GET / HTTP/1.1\r\nX: " + b"a" * 9000 + b"\r\n\r\n")
                        .startswith(b"HTTP/1.1 431"))
        self.assertEqual(get(self.port, "/nope")[0], 404)
        # bound to loopback, it answers to local names only (a rebound DNS name is refused)
        self.assertEqual(get(self.port, "/api/state", host="evil.example:8080")[0], 421)
        self.assertEqual(get(self.port, "/api/state", host="localhost")[0], 200)
        # HEAD: the head alone
        h = raw(self.port, b"HEAD /api/state HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
        self.assertTrue(h.startswith(b"HTTP/1.1 200") and h.endswith(b"\r\n\r\n"), h[-40:])
        # a request head that never ends is closed, not waited for forever
        s = socket.create_connection(("127.0.0.1", self.port), 5)
        s.sendall(b"GET / HTTP/1.1\r\n")
        s.settimeout(15)
        t0 = time.time()
        self.assertEqual(s.recv(100), b"")
        self.assertLess(time.time() - t0, 14)
        s.close()
        st = self.state()
        self.assertEqual(st["console"]["http_bad"], bad0 + 6)
        self.assertTrue(self.con.alive())

    def content_topic(self, port, anchor_id, pred, timeout=10):
        """The anchor's retained MQTT state as that console shows it, once pred holds."""
        end = time.time() + timeout
        while time.time() < end:
            code, _, body = get(port, "/api/state")
            t = json.loads(body)["topics"].get(f"lodestone/content/{anchor_id}")
            if t and t["payload"] and pred(t["payload"]):
                return t["payload"]
            time.sleep(0.1)
        self.fail(f"lodestone/content/{anchor_id}: not as expected within {timeout} s")

    def test_content_is_created_moved_and_deleted_from_the_console(self):
        st0 = json.loads(get(self.eport, "/api/state")[2])["console"]
        self.assertTrue(st0["edit"])
        # create: the console names it, the gateway makes it version 1, owned by the console
        code, r = post(self.eport, "/api/content",
                       {"x": "1.25", "y": "2.5", "z": "1.1", "payload": "exit #3"},
                       self.console_token)
        self.assertEqual(code, 200, r)
        a = r["anchor"]  # as the gateway publishes it: payload base64, defaults left out
        self.assertRegex(a["id"], "^[0-9a-f]{32}$")
        self.assertEqual((a["version"], a["owner"], a.get("deleted", False),
                          base64.b64decode(a["payload"])), (1, "web", False, b"exit #3"))
        p = a["pose"]["position"]
        for k, v in (("x", 1.25), ("y", 2.5), ("z", 1.1)):
            self.assertAlmostEqual(p[k], v, places=5)
        self.assertGreater(int(a["updated_us"]), 0)
        # what the gateway published (the broker, as both consoles read it) is that anchor
        for port in (self.port, self.eport):
            m = self.content_topic(port, a["id"], lambda p: p["version"] == 1)
            self.assertAlmostEqual(m["pose"]["position"]["x"], 1.25, places=4)
        # move it, edited from version 1
        code, r = post(self.eport, "/api/content",
                       {"id": a["id"], "version": "1", "x": "3", "y": "2.5", "z": "1.1",
                        "payload": "exit #3"}, self.console_token)
        self.assertEqual((code, r["anchor"]["version"], r["anchor"]["pose"]["position"]["x"]),
                         (200, 2, 3.0), r)
        # an edit from the old version is a conflict, and changes nothing
        code, r = post(self.eport, "/api/content",
                       {"id": a["id"], "version": "1", "x": "9", "y": "9", "z": "1"},
                       self.console_token)
        self.assertEqual((code, r["error"]), (409, "conflict"), r)
        # a console token may edit a phone's anchor
        lamp = self.content_topic(self.eport, "lamp", lambda p: True)
        code, r = post(self.eport, "/api/content",
                       {"id": "lamp", "version": str(lamp["version"]), "x": "1.5", "y": "2.2",
                        "z": "1.2", "payload": "desk lamp"}, self.console_token)
        self.assertEqual((code, r["anchor"]["version"]), (200, lamp["version"] + 1), r)
        # delete
        code, r = post(self.eport, "/api/content",
                       {"id": a["id"], "version": "2", "delete": "1"}, self.console_token)
        self.assertEqual((code, r["anchor"].get("deleted"), r["anchor"]["version"]), (200, True, 3))
        self.content_topic(self.port, a["id"], lambda p: p.get("deleted") is True)
        code, r = post(self.eport, "/api/content", {"id": "nope", "version": "4", "delete": "1"},
                       self.console_token)
        self.assertEqual((code, r["error"]), (404, "not_found"), r)
        st = json.loads(get(self.eport, "/api/state")[2])["console"]
        self.assertTrue(st["gateway_connected"])
        # the editing console's own session says it only edits content: the page shows it as
        # an editor, not as a phone that has no pose
        ss = json.loads(get(self.eport, "/api/state")[2])["topics"]["lodestone/device/web/session"]
        self.assertEqual((ss["payload"]["state"], ss["payload"]["role"], ss["payload"]["capabilities"]),
                         ("connected", "console", ["content"]))
        self.assertEqual(st["edits_accepted"] - st0["edits_accepted"], 4)
        self.assertEqual(st["edits_refused"] - st0["edits_refused"], 2)

    def test_an_edit_needs_the_token_and_a_good_form(self):
        ok = {"x": "1", "y": "1", "z": "1"}
        for token in (None, "", self.console_token + "x", self.token):
            code, r = post(self.eport, "/api/content", ok, token)
            self.assertEqual((code, r["error"]), (401, "token"), token)
        for form, needle in (({"x": "1", "y": "1"}, "x, y and z"),
                             ({"x": "1", "y": "1", "z": "nan"}, "z: expected a number"),
                             ({"x": "1", "y": "1", "z": "1", "colour": "red"}, "'colour'"),
                             ({"id": "a b", "x": "1", "y": "1", "z": "1"}, "id:"),
                             ({"x": "1", "y": "1", "z": "1", "version": "2"}, "names the anchor"),
                             ({"x": "1", "y": "1", "z": "1", "payload": "p" * 257}, "256 bytes"),
                             (b"x=1&x=2&y=1&z=1", "each name once"),
                             (b"x=%zz&y=1&z=1", "not a form")):
            code, r = post(self.eport, "/api/content", form, self.console_token)
            self.assertEqual(code, 400, (form, r))
            self.assertIn(needle, r["text"], form)
        # the console without --gateway only shows; GET is not an edit
        code, r = post(self.port, "/api/content", ok, self.console_token)
        self.assertEqual((code, r["error"]), (403, "read_only"))
        self.assertEqual(get(self.eport, "/api/content")[0], 405)
        h = raw(self.eport, b"POST /api/content HTTP/1.1\r\nHost: 127.0.0.1\r\n"
                b"Transfer-Encoding: chunked\r\n\r\n0\r\n\r\n")
        self.assertTrue(h.startswith(b"HTTP/1.1 411"), h[:40])
        h = raw(self.eport, b"POST /api/content HTTP/1.1\r\nHost: 127.0.0.1\r\n"
                b"Content-Length: 5000\r\n\r\n")
        self.assertTrue(h.startswith(b"HTTP/1.1 413"), h[:40])
        # a rebound DNS name cannot edit either
        req = urllib.request.Request(f"http://127.0.0.1:{self.eport}/api/content", data=b"x=1",
                                     method="POST")
        req.add_header("Host", "evil.example")
        req.add_header("Authorization", "Bearer " + self.console_token)
        with self.assertRaises(urllib.error.HTTPError) as e:
            urllib.request.urlopen(req, timeout=5)
        self.assertEqual(e.exception.code, 421)
        self.assertTrue(self.econ.alive())

    def test_an_unreachable_gateway_is_an_answer_not_a_hang_and_is_reached_once_up(self):
        store = os.path.join(ENV.tmpdir("console-gw"), "s.db")
        token = ENV.device(store, "web2", "console")
        port, gw = svc.free_port(), svc.free_port()  # nothing listens on gw yet
        con = svc.Proc([ENV.lodestone, "console", "--mqtt", f"127.0.0.1:{self.broker.port}",
                        "--listen", f"127.0.0.1:{port}", "--gateway", f"127.0.0.1:{gw}",
                        "--token", token], os.path.join(self.dir, "console-gw.log"))
        new = {"x": "1", "y": "1", "z": "1"}
        d = None
        try:
            con.wait_log(f"http://127.0.0.1:{port}/")
            t0 = time.time()
            code, r = post(port, "/api/content", new, token)
            self.assertEqual((code, r["error"]), (502, "gateway"), r)
            self.assertIn(f"127.0.0.1:{gw}", r["text"])
            self.assertLess(time.time() - t0, 10)
            self.assertEqual(get(port, "/api/state")[0], 200)  # and it keeps serving
            # the gateway comes up: the next edit connects
            d = svc.Daemon(ENV, store, port=gw, name="gw2")
            code, r = post(port, "/api/content", new, token)
            self.assertEqual((code, r["anchor"]["owner"]), (200, "web2"), r)
            # it goes away: an edit says so; it comes back: the console connects again
            d.stop()
            code, r = post(port, "/api/content", new, token)
            self.assertEqual((code, r["error"]), (502, "gateway"), r)
            d = svc.Daemon(ENV, store, port=gw, name="gw2b")
            code, r = post(port, "/api/content", new, token)
            self.assertEqual(code, 200, r)
            # restarted between two edits: the next one connects again and goes through
            d.stop()
            d = svc.Daemon(ENV, store, port=gw, name="gw2c")
            code, r = post(port, "/api/content", new, token)
            self.assertEqual(code, 200, r)
            st = json.loads(get(port, "/api/state")[2])["console"]
            self.assertEqual((st["edits_accepted"], st["edits_refused"], st["gateway_connected"]),
                             (3, 2, True))
        finally:
            if d:
                d.stop()
            con.stop()

    def test_options_are_checked(self):
        for args, needle in ((["--listen", "nope"], "HOST:PORT"),
                             (["--prefix", "a/#"], "--prefix"),
                             (["--cell", "0"], "--cell"),
                             (["--mqtt", "127.0.0.1:99999"], "--mqtt"),
                             (["--gateway", "127.0.0.1:7700"], "--token"),
                             (["--token", "t"], "--gateway"),
                             (["--gateway", "nope", "--token", "t"], "HOST:PORT"),
                             (["--map-half-life-days", "-1"], "--map-half-life-days"),
                             (["--map-half-life-days", "x"], "map-half-life-days")):
            out = ENV.run("console", *args, "--seconds", "0.1", check=False)
            self.assertNotEqual(out.returncode, 0, args)
            self.assertIn(needle, out.stderr, args)

    def test_seconds_and_snapshot_leave_the_state_in_a_file(self):
        snap = os.path.join(self.dir, "snap.json")
        out = ENV.run("console", "--mqtt", f"127.0.0.1:{self.broker.port}", "--listen",
                      "127.0.0.1:0", "--seconds", "2", "--snapshot", snap, timeout=20)
        self.assertEqual(out.returncode, 0, out.stderr)
        with open(snap) as f:
            st = json.load(f)
        # the broker's retained messages reach a console that starts later
        self.assertIn("lodestone/beacon/0/info", st["topics"])
        self.assertIn("lodestone/content/lamp", st["topics"])
        self.assertGreaterEqual(len(st["map"]["cells"]), 1)
        self.assertRegex(out.stderr, r"lodestone console: \d+ messages \(0 malformed")


if __name__ == "__main__":
    svc.main(sys.modules[__name__])
