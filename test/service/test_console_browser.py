#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""The web console's page in a real browser (Debian's headless Chromium, driven over the W3C
WebDriver protocol by chromedriver): it draws what the broker carries, and a user with the
console's token creates an anchor by clicking the plan, moves it and deletes it, and every
change is what the gateway published.

Usage: test_console_browser.py --build BUILD --source SRC --work DIR [unittest args]
Skipped (exit 77) when /usr/bin/chromium or /usr/bin/chromedriver is missing.
"""
import base64
import csv
import io
import json
import os
import shutil
import sys
import time
import unittest
import urllib.request

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import svc  # noqa: E402

ENV = None
CHROMIUM, CHROMEDRIVER = "/usr/bin/chromium", "/usr/bin/chromedriver"
ELEMENT = "element-6066-11e4-a52e-4f735466cecf"  # the W3C WebDriver element key


class WebDriver:
    """The few W3C WebDriver commands this test needs, over chromedriver's HTTP."""

    def __init__(self, port, profile):
        self.base = f"http://127.0.0.1:{port}"
        caps = {"capabilities": {"alwaysMatch": {"browserName": "chrome", "goog:chromeOptions": {
            "binary": CHROMIUM,
            # the closed network: no background connections, no first-run or update checks
            "args": ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                     "--no-first-run", "--disable-background-networking",
                     "--disable-component-update", "--disable-sync",
                     "--window-size=1400,900", f"--user-data-dir={profile}"]}}}}
        self.sid = self.call("POST", "/session", caps)["sessionId"]

    def call(self, method, path, body=None):
        data = json.dumps(body if body is not None else {}).encode() if method == "POST" else None
        req = urllib.request.Request(self.base + path, data=data, method=method,
                                     headers={"Content-Type": "application/json"})
        try:
            with urllib.request.urlopen(req, timeout=60) as r:
                return json.loads(r.read())["value"]
        except urllib.error.HTTPError as e:
            raise AssertionError(f"webdriver {method} {path}: {e.read()[:300]!r}") from None

    def s(self, method, path, body=None):
        return self.call(method, f"/session/{self.sid}{path}", body)

    def go(self, url):
        self.s("POST", "/url", {"url": url})

    def js(self, script, *args):
        return self.s("POST", "/execute/sync", {"script": script, "args": list(args)})

    def find(self, css):
        return self.s("POST", "/element", {"using": "css selector", "value": css})[ELEMENT]

    def click(self, css):
        self.s("POST", f"/element/{self.find(css)}/click")

    def type(self, css, text):
        e = self.find(css)
        self.s("POST", f"/element/{e}/clear")
        self.s("POST", f"/element/{e}/value", {"text": text})

    def click_at(self, css, dx, dy):
        """A mouse click dx, dy px from the element's centre."""
        self.s("POST", "/actions", {"actions": [{"type": "pointer", "id": "mouse", "actions": [
            {"type": "pointerMove", "origin": {ELEMENT: self.find(css)}, "x": dx, "y": dy},
            {"type": "pointerDown", "button": 0}, {"type": "pointerUp", "button": 0}]}]})
        self.s("DELETE", "/actions")

    def accept_alert(self):
        self.s("POST", "/alert/accept")

    def screenshot(self, path):
        with open(path, "wb") as f:
            f.write(base64.b64decode(self.s("GET", "/screenshot")))

    def wait(self, script, timeout=20, what=None):
        end = time.time() + timeout
        while time.time() < end:
            v = self.js(script)
            if v:
                return v
            time.sleep(0.1)
        raise AssertionError(f"not within {timeout} s: {what or script}")

    def quit(self):
        try:
            self.s("DELETE", "")
        except Exception:  # noqa: BLE001 - the browser may be gone already
            pass


class ConsoleInABrowser(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.dir = ENV.tmpdir("console-browser")
        cls.store = os.path.join(cls.dir, "s.db")
        cls.token = ENV.device(cls.store, "web", "console")
        ENV.run("beacon", "import", "--store", cls.store, "--scenario", "room")
        cls.beacons = [(float(r["x"]), float(r["y"])) for r in csv.DictReader(io.StringIO(
            ENV.run("beacon", "list", "--store", cls.store).stdout))]
        cls.broker = svc.Broker(ENV, "console-browser")
        cls.d = svc.Daemon(ENV, cls.store, mqtt=cls.broker.port,
                           config={"mqtt.gateway_id": "gw-b", "mqtt.stats_s": 0.5,
                                   "estimator.particles": 1000})
        cls.port = svc.free_port()
        cls.con = svc.Proc([ENV.lodestone, "console", "--mqtt", f"127.0.0.1:{cls.broker.port}",
                            "--listen", f"127.0.0.1:{cls.port}", "--gateway", cls.d.addr,
                            "--token", cls.token], os.path.join(cls.dir, "console.log"))
        cls.con.wait_log(f"http://127.0.0.1:{cls.port}/")
        cls.dport = svc.free_port()
        cls.driver_proc = svc.Proc([CHROMEDRIVER, f"--port={cls.dport}"],
                                   os.path.join(cls.dir, "chromedriver.log"))
        cls.driver_proc.wait_log("was started successfully")
        cls.b = WebDriver(cls.dport, os.path.join(cls.dir, "profile"))

    @classmethod
    def tearDownClass(cls):
        cls.b.quit()
        cls.driver_proc.stop()
        cls.con.stop()
        cls.d.stop()
        cls.broker.stop()
        shutil.rmtree(os.path.join(cls.dir, "profile"), ignore_errors=True)

    def published(self, anchor_id, pred, timeout=10):
        """The anchor's retained state on the broker, as the console's /api/state holds it."""
        end = time.time() + timeout
        while time.time() < end:
            with urllib.request.urlopen(f"http://127.0.0.1:{self.port}/api/state", timeout=5) as r:
                t = json.loads(r.read())["topics"].get(f"lodestone/content/{anchor_id}")
            if t and t["payload"] and pred(t["payload"]):
                return t["payload"]
            time.sleep(0.1)
        self.fail(f"lodestone/content/{anchor_id}: not as expected within {timeout} s")

    def form(self):
        return self.b.js("return ['edId','edVer','edX','edY','edZ','edPayload']"
                         ".map((k) => document.getElementById(k).value)")

    def test_a_user_places_moves_and_deletes_an_anchor(self):
        b = self.b
        b.go(f"http://127.0.0.1:{self.port}/")
        # the page is live and shows the room's beacons; the editor shows since the console
        # edits through a gateway
        b.wait("return document.getElementById('stream').textContent === 'events: connected'")
        b.wait(f"return document.querySelectorAll('#beacons tr').length === {len(self.beacons)}",
               what="a row per beacon")
        b.wait("return !document.getElementById('editor').hidden", what="the editor shows")
        b.type("#edToken", self.token)
        b.click("#edPlace")
        # a click in the middle of the plan: a point inside the room the beacons span
        b.click_at("#cv", 0, 0)
        _, _, xs, ys, _, _ = self.form()
        x, y = float(xs), float(ys)
        bx, by = [p[0] for p in self.beacons], [p[1] for p in self.beacons]
        self.assertTrue(min(bx) <= x <= max(bx) and min(by) <= y <= max(by), (x, y))
        b.type("#edPayload", "exit sign #2")
        b.type("#edYaw", "90")  # facing +y
        b.click("#edSave")
        msg = b.wait("const m = document.getElementById('edMsg').textContent;"
                     "return /done|: [0-9]{3} /.test(m) && m", what="an answer")
        self.assertIn("create: done", msg)
        aid, ver, *_ = self.form()
        self.assertEqual(ver, "1")
        a = self.published(aid, lambda p: p["version"] == 1)
        self.assertEqual((a["owner"], base64.b64decode(a["payload"])), ("web", b"exit sign #2"))
        self.assertAlmostEqual(a["pose"]["position"]["x"], round(x, 2), places=4)
        self.assertAlmostEqual(a["pose"]["position"]["y"], round(y, 2), places=4)
        o = a["pose"]["orientation"]  # a quarter turn about z: w = z = cos 45°
        for k, v in (("w", 0.5 ** 0.5), ("x", 0), ("y", 0), ("z", 0.5 ** 0.5)):
            self.assertAlmostEqual(o.get(k, 0), v, places=5)
        # the table and the plan have it (drawn as picked)
        b.wait("return [...document.querySelectorAll('#anchors tr')].some((r) =>"
               f" r.textContent.includes('{aid}') && r.textContent.includes('exit sign #2'))",
               what="the anchor's row")
        # the console's own connection to the gateway is a row that says it edits, not a
        # greyed phone without a pose
        row = b.wait("const r = [...document.querySelectorAll('#devices tr')].find((r) =>"
                     " r.cells[0] && r.cells[0].textContent === 'web');"
                     " return r && [r.cells[1].textContent.trim(), r.className]",
                     what="the console's own device row")
        self.assertEqual(row[0], "editor", row)
        self.assertNotIn("stale", row[1], row)
        b.screenshot(os.path.join(self.dir, "console.png"))
        # moved: a click 60 px to the right sets x larger, Save makes version 2 there
        b.click_at("#cv", 60, 0)
        x2 = float(self.form()[2])
        self.assertGreater(x2, x)
        b.click("#edSave")
        b.wait("return /save [0-9a-f]+: done/.test(document.getElementById('edMsg').textContent)",
               what="the move's answer")
        self.assertEqual(self.form()[1], "2")
        a2 = self.published(aid, lambda p: p["version"] == 2)
        self.assertAlmostEqual(a2["pose"]["position"]["x"], round(x2, 2), places=4)
        self.assertEqual(a2["pose"]["orientation"], o)  # moved, not turned
        # stood up: roll 90° on heading 90° makes the sign face +y on a wall, (½, ½, ½, ½)
        self.assertEqual(b.js("return ['edYaw','edPitch','edRoll']"
                              ".map((k) => document.getElementById(k).value)"), ["90.0", "0.0", "0.0"])
        b.type("#edRoll", "90")
        b.click("#edSave")
        b.wait("return /save [0-9a-f]+: done, [0-9a-f]+ version 3/.test("
               "document.getElementById('edMsg').textContent)", what="the tilt's answer")
        a3 = self.published(aid, lambda p: p["version"] == 3)
        for k in "wxyz":
            self.assertAlmostEqual(a3["pose"]["orientation"].get(k, 0), 0.5, places=5)
        self.assertEqual(a3["pose"]["position"], a2["pose"]["position"])
        # deleted, after the confirmation
        b.click("#edDelete")
        b.accept_alert()
        b.wait("return /deleted/.test(document.getElementById('edMsg').textContent)",
               what="the delete's answer")
        self.published(aid, lambda p: p.get("deleted") is True)
        b.wait("return ![...document.querySelectorAll('#anchors tr')].some((r) =>"
               f" r.textContent.includes('{aid}'))", what="the row gone")
        # a wrong token: the gateway is never asked, and the page says why
        b.type("#edToken", "wrong")
        b.click("#edNew")
        b.click("#edSave")
        msg = b.wait("const m = document.getElementById('edMsg').textContent;"
                     "return /: [0-9]{3} /.test(m) && m", what="the refusal")
        self.assertIn("401 token", msg)
        self.assertEqual(b.js("return document.getElementById('foot').textContent"
                              ".match(/page errors ([0-9]+)/)[1]"), "0")


if __name__ == "__main__":
    if not (os.access(CHROMIUM, os.X_OK) and os.access(CHROMEDRIVER, os.X_OK)):
        print("skipped: no /usr/bin/chromium and /usr/bin/chromedriver", file=sys.stderr)
        sys.exit(77)
    svc.main(sys.modules[__name__])
