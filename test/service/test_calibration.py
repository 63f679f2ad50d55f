#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Device calibrations: lodestoned learns a phone's residual hard iron and applies it next time.

The phone of the `room-hardiron` scenario reports its platform calibration state (the platform
bias, [31, -18, 24.5] uT) with every sample, and that calibration leaves a hard-iron residual
of [2.0, -1.5, 1.0] uT in its "calibrated" field. Its first session ends with the residual fitted
from its map observations (cells it saw with the phone turned) and stored for the device under
that platform bias, and what it contributed to the map is recalibrated with it: the map comes
out closer to the simulated field than the same session's map on a gateway that keeps no
calibrations. Its second session matches the platform bias, has the stored residual
removed from every sample, and its own fit (made from the field as the phone read it) finds
the same offset again, which is averaged in. A session with more observations than it keeps
for the fit still recalibrates every row it contributed. A phone in a magnetic case
(`room-magcase`), rejected for its residual while it ran uncorrected, keeps its fit and passes
next time; out of the case, its next fit replaces the stale calibration. A phone that does not
report a platform bias gets no calibration, another phone with the same platform bias does not
get this one's, and a revoked device loses its own.

Between gateways (one mosquitto): what gateway 1 fitted reaches gateway 2 as gateway 1's
(`remote_calibrations`, a DeviceCalibrations on lodestone/sync/cal/gw1/DEVICE), the phone's
first session on gateway 2 applies it, gateway 2's own fit stays its own, a residual that
changed on gateway 1 (the phone in its case) holds on gateway 2 over gateway 2's older fit, a
malformed or misaddressed message is counted and skipped, and revoking the device on gateway 1
takes gateway 1's calibration out of gateway 2.

Usage: test_calibration.py --build BUILD --source SRC --work DIR
"""
import json
import math
import os
import re
import sqlite3
import sys
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import svc  # noqa: E402

ENV = None
TRUTH = (2.0, -1.5, 1.0)     # daemon/sim/scenario.cpp, room-hardiron
PLATFORM = (31.0, -18.0, 24.5)
CASE = (20.0, -14.0, 8.0)    # room-magcase
RECAL = (2.4, -1.2, 1.0)     # room-recalibrated, under the platform bias RECAL_PLATFORM
RECAL_PLATFORM = (43.0, -18.0, 24.5)


def calibrations(store):
    db = sqlite3.connect(f"file:{store}?mode=ro", uri=True, timeout=10)
    out = [(r[0], r[1:4], r[4:7], r[7]) for r in db.execute(
        "SELECT device_id, pb_x, pb_y, pb_z, b_x, b_y, b_z, observations "
        "FROM device_calibrations ORDER BY device_id, slot")]
    db.close()
    return out


def room_field(x, y):
    """The room scenario's field direction in F_BEAC (daemon/sim/scenario.cpp)."""
    return (0.3 + 0.35 * math.sin(0.9 * x + 0.3) * math.cos(0.7 * y)
            + 0.15 * math.sin(1.7 * y + 2.1 * x))


def map_error_deg(store, cell=0.3):
    """The stored map's cells against the simulated field at their centres: the weighted
    mean |difference| [deg] (the field turns within a cell too: both runs share that part)."""
    db = sqlite3.connect(f"file:{store}?mode=ro", uri=True, timeout=10)
    rows = db.execute("SELECT ix, iy, n, c, s FROM map_cells WHERE n > 0").fetchall()
    db.close()
    w = e = 0.0
    for ix, iy, n, c, s in rows:
        d = math.atan2(s, c) - room_field((ix + 0.5) * cell, (iy + 0.5) * cell)
        e += n * abs(math.remainder(d, 2 * math.pi))
        w += n
    return math.degrees(e / w) if w else float("nan")


def vec(v):
    """A 3-vector as the daemon logs it: [x, y, z], two decimals."""
    return "[" + ", ".join("%.2f" % x for x in v) + "]"


def device_weight(store, device):
    db = sqlite3.connect(f"file:{store}?mode=ro", uri=True, timeout=10)
    row = db.execute("SELECT weight FROM devices WHERE id = ?", (device,)).fetchone()
    db.close()
    return row[0]


def room_gateway(name, config):
    """A gateway on the room scenario's beacons with device phone-a: (store, token, daemon);
    @p config on top of the settings these tests share."""
    store = os.path.join(ENV.tmpdir(f"cal-{name}"), "s.db")
    tok = ENV.device(store, "phone-a")
    ENV.run("beacon", "import", "--store", store, "--scenario", "room")
    dm = svc.Daemon(ENV, store, name=name,
                    config=dict({"rate.messages_per_s": 0, "map.publish_s": 0.5,
                                 "session.linger_s": 0.3, "estimator.particles": 1000},
                                **config))
    return store, tok, dm


def walk(test, dm, tok, scenario, duration, seed):
    """A simulated phone's session through @p dm (svc.WALK_SPEED); it must not get lost."""
    r, _ = svc.phone(ENV, dm, tok, "--scenario", scenario, "--speed", svc.WALK_SPEED,
                     "--duration", str(duration), "--seed", str(seed))
    test.assertEqual(r["lost"], 0)
    return r


def remote_calibrations(store):
    db = sqlite3.connect(f"file:{store}?mode=ro", uri=True, timeout=10)
    out = [(r[0], r[1], r[2:5], r[5:8], r[8]) for r in db.execute(
        "SELECT origin, device_id, pb_x, pb_y, pb_z, b_x, b_y, b_z, observations "
        "FROM remote_calibrations ORDER BY origin, device_id, slot")]
    db.close()
    return out


def recalibration(log):
    """The first recalibration in @p log: (rows recalibrated, rows the session had in the map,
    mean direction change [deg])."""
    m = re.search(r"(\d+) of the (\d+) rows of its contributions recalibrated from \d+ "
                  r"observations \(direction changed ([0-9.]+) deg", log)
    return int(m.group(1)), int(m.group(2)), float(m.group(3))


def fits(log):
    """Per session that kept a fit, in order: (fitted, applied, samples corrected)."""
    num = r"([-0-9.]+), ([-0-9.]+), ([-0-9.]+)"
    out = []
    for m in re.finditer(r"hard iron \[" + num + r"\] uT from .*; it applied \[" + num +
                         r"\] uT to (\d+) samples", log):
        g = [float(v) for v in m.groups()]
        out.append((tuple(g[0:3]), tuple(g[3:6]), int(g[6])))
    return out


class DeviceCalibrations(unittest.TestCase):
    def test_a_phones_residual_is_learned_and_applied_in_its_next_session(self):
        d = ENV.tmpdir("cal")
        store = os.path.join(d, "s.db")
        tok = ENV.device(store, "phone-a")
        plain = ENV.device(store, "phone-b")
        ENV.run("beacon", "import", "--store", store, "--scenario", "room")
        dm = svc.Daemon(ENV, store, config={"rate.messages_per_s": 0, "map.publish_s": 0.5,
                                            "session.linger_s": 0.3, "store.record": 1,
                                            "estimator.particles": 1000})
        try:
            walk(self, dm, tok, "room-hardiron", 90, 11)
            self.assertTrue(svc.wait_for(lambda: len(calibrations(store)) == 1),
                            f"no calibration stored:\n{dm.text()[-3000:]}")
            dev, pb, b, n = calibrations(store)[0]
            self.assertEqual(dev, "phone-a")
            # the platform bias is reported exactly (as float32) and the median keeps it
            for got, want in zip(pb, PLATFORM):
                self.assertAlmostEqual(got, want, delta=1e-4)
            # the fit recovers the simulated residual: 0.3 uT noise per axis over thousands
            # of samples leaves far less than this; what is left is the estimate's own
            # heading and position error in the cells' field
            err = math.dist(b, TRUTH)
            self.assertLess(err, 0.5, f"fitted {b}, the phone has {TRUTH}")
            self.assertGreater(n, 200)
            first = fits(dm.text())
            self.assertEqual(len(first), 1)
            self.assertEqual(first[0][2], 0)  # nothing to apply yet
            # what the session contributed went in with the residual in it (it had nothing
            # to apply); the map recalibrated it with the fit, and it is now closer to the
            # field than the same session's map made without calibrations (the baseline)
            dm.wait_log("rows of its contributions recalibrated", timeout=20)
            rows, held, changed = recalibration(dm.text())
            self.assertGreater(rows, 50)
            self.assertEqual(rows, held)  # every row it contributed
            time.sleep(1.5)  # the recalibrated rows are written with the next delta (0.5 s)
            recalibrated = map_error_deg(store)
            baseline = self.baseline_map_error()
            # |b| = 2.7 uT against a 22 uT horizontal field turns a direction by up to 7 deg
            self.assertGreater(changed, 0.5, dm.text()[-2000:])
            self.assertLess(recalibrated, baseline - 0.5 * changed,
                            f"map error {recalibrated:.2f} deg recalibrated, {baseline:.2f} "
                            f"without calibrations (directions changed {changed:.2f} deg)")
            # the map publishes it (map.publish_s 0.5); the next session starts from that
            time.sleep(1.5)
            r = walk(self, dm, tok, "room-hardiron", 90, 12)
            dm.wait_log("observations, averaged)", timeout=20)
            second = fits(dm.text())
            self.assertEqual(len(second), 2)
            fitted, applied, corrected = second[1]
            # the second session matched its platform bias and removed the stored offset
            # from its samples (all but the 9 that decided the state)...
            self.assertLess(math.dist(applied, b), 0.011, f"applied {applied}, stored {b}")
            self.assertGreater(corrected, 1000)
            # ... and its own fit, made from the field as the phone read it, finds the same
            self.assertLess(math.dist(fitted, TRUTH), 0.5, f"second fit {fitted}")
            self.assertTrue(svc.wait_for(lambda: calibrations(store)[0][3] > n),
                            "the second session's fit was not averaged in")
            # its rows, recalibrated with the average, are judged again against the first
            # session's: no bias left to speak of (consistent means under 10 deg)
            dm.wait_log("judged again with its recalibrated rows", timeout=20)
            m = re.search(r"judged again with its recalibrated rows: bias against the others "
                          r"([-0-9.]+) -> ([-0-9.]+) deg, \d+% -> (\d+)% of its compared "
                          r"observations disagree; consistent", dm.text())
            self.assertIsNotNone(m, dm.text()[-2000:])
            self.assertLess(abs(float(m.group(2))), 3.0)
            self.assertLess(int(m.group(3)), 30)
            # its recording replays with the calibration it had: the map version's snapshot
            # keeps whose each calibration is, the recording its device
            out = ENV.run("replay", "--format", "lodestone", "--store", store, "--session",
                          r["session"], "--out", os.path.join(d, "second.csv"))
            m = re.search(r"(\d+) corrected by the map's device calibration", out.stderr)
            self.assertIsNotNone(m, out.stderr)
            self.assertEqual(int(m.group(1)), corrected, out.stderr)
            cals = calibrations(store)
            self.assertEqual(len(cals), 1)  # the same calibration state: one, averaged
            self.assertLess(math.dist(cals[0][2], TRUTH), 0.5)
            # and `lodestone device list --calibrations` shows it
            rows = ENV.run("device", "list", "--store", store,
                           "--calibrations").stdout.strip().splitlines()
            self.assertEqual(rows[0], "device,pb_x,pb_y,pb_z,b_x,b_y,b_z,observations,"
                                      "since_us,origin")
            self.assertEqual(len(rows), 2)
            f = rows[1].split(",")
            self.assertEqual(f[0], "phone-a")
            # since when its residual holds: the first session's end, on this gateway's clock
            self.assertLess(abs(int(f[8]) / 1e6 - time.time()), 600)
            self.assertEqual(f[9], "")  # this gateway's own
            self.assertLess(math.dist([float(v) for v in f[4:7]], cals[0][2]), 0.002)
            # a phone that does not say how its platform calibrated gets none
            walk(self, dm, plain, "room", 60, 13)
            time.sleep(1.0)
            self.assertEqual([c[0] for c in calibrations(store)], ["phone-a"])
            # another phone whose platform bias is the same (the same simulated unit, under
            # another device id) does not get phone-a's residual: it fits its own
            other = ENV.device(store, "phone-c")
            r = walk(self, dm, other, "room-hardiron", 90, 14)
            self.assertTrue(svc.wait_for(lambda: len(fits(dm.text())) == 3))
            self.assertEqual(fits(dm.text())[2][1:], ((0.0, 0.0, 0.0), 0))
            # and its recording replays as another device's: none applied (a replay that did
            # not know the device would take phone-a's)
            out = ENV.run("replay", "--format", "lodestone", "--store", store, "--session",
                          r["session"], "--out", os.path.join(d, "other.csv"))
            self.assertIn(" 0 corrected by the map's device calibration", out.stderr)
            self.assertTrue(svc.wait_for(
                lambda: [c[0] for c in calibrations(store)] == ["phone-a", "phone-c"]))
            # a revoked device's calibrations go with its contributions
            ENV.run("device", "revoke", "--store", store, "--id", "phone-a")
            self.assertTrue(svc.wait_for(
                lambda: [c[0] for c in calibrations(store)] == ["phone-c"]),
                "a revoked device kept its calibration")
            print(f"\n  calibration: the first session's map {baseline:.2f} deg from the field "
                  f"without calibrations, {recalibrated:.2f} deg recalibrated with its fit "
                  f"(directions changed {changed:.2f} deg)", file=sys.stderr)
            print(f"\n  calibration: first session fitted {vec(first[0][0])} uT (truth "
                  f"{list(TRUTH)}), the second applied it to {corrected} samples and fitted "
                  f"{vec(fitted)} uT, stored {vec(cals[0][2])} uT from {cals[0][3]:.0f} "
                  f"observations", file=sys.stderr)
        finally:
            dm.stop()
        self.assertEqual(svc.check_store(store), [])

    def test_a_long_session_recalibrates_every_row_it_contributed(self):
        """A session with more map observations than it keeps for the fit
        (map.calibration_observations, here 1,500 of about 4,000) still recalibrates every
        row it put in the map: each chunk's cell keeps its first observation and every k-th
        after it. (Every k-th of the whole session missed the rows a walk crosses with one or
        two samples.)"""
        store, tok, dm = room_gateway("thin", {"map.calibration_observations": 1500})
        try:
            walk(self, dm, tok, "room-hardiron", 90, 11)
            dm.wait_log("rows of its contributions recalibrated", timeout=20)
            m = re.search(r"(\d+) of its (\d+) map observations kept for its device "
                          r"calibration \(every (\d+)-th of each chunk's cell; (\d+) cells "
                          r"kept none\)", dm.text())
            self.assertIsNotNone(m, dm.text()[-3000:])
            kept, offered, stride, none = (int(v) for v in m.groups())
            self.assertLessEqual(kept, 1500)
            self.assertGreater(offered, 2 * 1500)
            self.assertGreaterEqual(stride, 2)
            self.assertEqual(none, 0)
            rows, held, changed = recalibration(dm.text())
            self.assertGreater(rows, 50)
            self.assertEqual(rows, held, dm.text()[-3000:])
            self.assertGreater(changed, 0.5)
            self.assertTrue(svc.wait_for(lambda: len(calibrations(store)) == 1))
            cal = calibrations(store)
            self.assertLess(math.dist(cal[0][2], TRUTH), 0.5, f"fitted {cal[0][2]}")
            print(f"\n  calibration: {kept} of {offered} observations kept (every "
                  f"{stride}-th of a cell), {rows} of {held} rows recalibrated",
                  file=sys.stderr)
        finally:
            dm.stop()
        self.assertEqual(svc.check_store(store), [])

    def test_a_new_platform_state_starts_from_the_devices_other_states(self):
        """The phone's platform recalibrates (room-recalibrated: its platform bias 12 uT from
        the state the map has a calibration of, more than estimator.mag_calibration_match_ut,
        and the residual moved by 0.5 uT). Its session has no calibration of that state, so
        it applies the mean of its device's others (the one it has), not none: its map
        contributions carry 0.5 uT of residual instead of 2.8. Its own fit becomes the new
        state's calibration, beside the old one. With estimator.mag_calibration_fallback 0
        it applies none."""
        store, tok, dm = room_gateway("recal", {})
        try:
            walk(self, dm, tok, "room-hardiron", 90, 11)
            self.assertTrue(svc.wait_for(lambda: len(calibrations(store)) == 1),
                            f"no calibration stored:\n{dm.text()[-3000:]}")
            old = calibrations(store)[0][2]
            time.sleep(1.5)  # published with the next map version (map.publish_s 0.5)
            walk(self, dm, tok, "room-recalibrated", 90, 12)
            self.assertTrue(svc.wait_for(lambda: len(fits(dm.text())) == 2),
                            f"the second session made no fit:\n{dm.text()[-3000:]}")
            fitted, applied, corrected = fits(dm.text())[1]
            self.assertLess(math.dist(applied, old), 0.011, f"applied {applied}, stored {old}")
            self.assertGreater(corrected, 1000)
            self.assertIn("(no calibration of its platform state: the mean of its 1 in "
                          "others)", dm.text())
            # its own fit, from the field as the phone read it, is the new residual's
            self.assertLess(math.dist(fitted, RECAL), 0.5, f"fitted {fitted}, truth {RECAL}")
            self.assertTrue(svc.wait_for(lambda: len(calibrations(store)) == 2),
                            f"the new state was not kept:\n{dm.text()[-3000:]}")
            cals = calibrations(store)
            self.assertEqual([c[0] for c in cals], ["phone-a", "phone-a"])
            states = sorted(cals, key=lambda c: c[1][0])
            self.assertLess(math.dist(states[0][1], PLATFORM), 1e-3)
            self.assertLess(math.dist(states[1][1], RECAL_PLATFORM), 1e-3)
            self.assertLess(math.dist(states[0][2], old), 1e-6)  # the old state's, unchanged
        finally:
            dm.stop()
        self.assertEqual(svc.check_store(store), [])
        store, tok, dm = room_gateway("recal-off", {"estimator.mag_calibration_fallback": 0})
        try:
            walk(self, dm, tok, "room-hardiron", 90, 11)
            self.assertTrue(svc.wait_for(lambda: len(calibrations(store)) == 1))
            time.sleep(1.5)
            walk(self, dm, tok, "room-recalibrated", 90, 12)
            self.assertTrue(svc.wait_for(lambda: len(fits(dm.text())) == 2))
            _, applied_off, corrected_off = fits(dm.text())[1]
            self.assertEqual((applied_off, corrected_off), ((0.0, 0.0, 0.0), 0))
        finally:
            dm.stop()
        print(f"\n  calibration: a new platform state applied {vec(applied)} uT from the old "
              f"state's {vec(old)}, its own fit {vec(fitted)} (truth {list(RECAL)})",
              file=sys.stderr)

    def test_a_phone_rejected_for_its_residual_is_corrected_next_time(self):
        """A phone in a magnetic case (room-magcase: a 26 uT residual, as much as the
        horizontal field) reads directions the map disagrees with, and its first session is
        rejected. Its residual may be what made it disagree, and the fit is the phone's own:
        the fit is kept (its rows are not). The next session applies it and is consistent:
        the device earns back weight. Out of the case (room-hardiron, the same platform
        state) the calibration is 24 uT off: that session is rejected too, and its fit
        replaces the calibration instead of being averaged with it."""
        store, tok, dm = room_gateway("case", {})
        other = ENV.device(store, "phone-b")
        try:
            for seed in (21, 22):  # a map to compare with, from a phone with no residual
                walk(self, dm, other, "room", 90, seed)
            first = walk(self, dm, tok, "room-magcase", 90, 23)
            rejected = (f"session {first['session']} of phone-a is inconsistent with the "
                        f"map")
            dm.wait_log("its device calibration fit is kept, its rows are not", timeout=20)
            self.assertIn(rejected, dm.text())
            self.assertTrue(svc.wait_for(lambda: len(calibrations(store)) == 1))
            cal = calibrations(store)[0]
            self.assertEqual(cal[0], "phone-a")
            self.assertLess(math.dist(cal[2], CASE), 1.0, f"fitted {cal[2]}, truth {CASE}")
            w1 = device_weight(store, "phone-a")
            time.sleep(1.5)  # published with the next map version (map.publish_s 0.5)
            second = walk(self, dm, tok, "room-magcase", 90, 24)
            dm.wait_log("observations, averaged)", timeout=20)
            f = fits(dm.text())
            self.assertLess(math.dist(f[-1][1], cal[2]), 0.011, f"applied {f[-1][1]}")
            self.assertGreater(f[-1][2], 1000)
            self.assertNotIn(f"session {second['session']} of phone-a is inconsistent",
                             dm.text())
            self.assertTrue(svc.wait_for(lambda: device_weight(store, "phone-a") > w1),
                            f"weight {w1} after the rejection, "
                            f"{device_weight(store, 'phone-a')} after the corrected session")
            w2 = device_weight(store, "phone-a")
            # out of its case: corrected by 24 uT too much, rejected, and its fit replaces
            # the stale calibration
            time.sleep(1.5)
            third = walk(self, dm, tok, "room-hardiron", 90, 25)
            dm.wait_log("the residual changed, the fit replaces it", timeout=20)
            self.assertIn(f"session {third['session']} of phone-a is inconsistent", dm.text())
            self.assertTrue(svc.wait_for(
                lambda: math.dist(calibrations(store)[0][2], TRUTH) < 0.5),
                f"stored {calibrations(store)[0][2]} out of the case, truth {TRUTH}")
            print(f"\n  calibration: magnetic case: first session rejected, fit {vec(cal[2])} "
                  f"uT kept (truth {list(CASE)}); second session consistent, device weight "
                  f"{w1:.3f} -> {w2:.3f}; out of the case rejected, fit "
                  f"{vec(calibrations(store)[0][2])} uT replaces it (truth {list(TRUTH)})",
                  file=sys.stderr)
        finally:
            dm.stop()
        self.assertEqual(svc.check_store(store), [])

    def baseline_map_error(self):
        """The first session of test_a_phones_residual..., on a gateway that keeps no
        calibrations (map.calibrate 0): its map error against the field [deg]."""
        store, tok, dm = room_gateway("baseline", {"map.calibrate": 0})
        try:
            walk(self, dm, tok, "room-hardiron", 90, 11)
            self.assertTrue(svc.wait_for(lambda: not math.isnan(map_error_deg(store))))
            time.sleep(1.5)  # the session's last chunk is written with the next delta
            self.assertNotIn("recalibrated", dm.text())
        finally:
            dm.stop()
        return map_error_deg(store)

    def test_a_calibration_fitted_on_one_gateway_is_applied_on_another(self):
        broker = svc.Broker(ENV, "cal")
        stores = [os.path.join(ENV.tmpdir(f"calgw{k}"), "s.db") for k in (1, 2)]
        toks = [ENV.device(s, "phone-a") for s in stores]
        for s in stores:
            ENV.run("beacon", "import", "--store", s, "--scenario", "room")
        conf = {"rate.messages_per_s": 0, "map.publish_s": 0.5, "session.linger_s": 0.3,
                "estimator.particles": 1000, "mqtt.stats_s": 0.5}
        g1 = svc.Daemon(ENV, stores[0], mqtt=broker.port, name="calgw1",
                        config=dict(conf, **{"mqtt.gateway_id": "gw1"}))
        g2 = svc.Daemon(ENV, stores[1], mqtt=broker.port, name="calgw2",
                        config=dict(conf, **{"mqtt.gateway_id": "gw2"}))
        watch = svc.Mqtt(broker.port, ["lodestone/sync/cal/#", "lodestone/gateway/+/stats"])

        def map_calibrations(gw):
            """How many device calibrations gateway @p gw's map applies, from its next stats
            (after a map publish has had time to happen)."""
            time.sleep(1.5)
            with watch.lock:
                watch.msgs.clear()
            m = watch.wait(lambda t, p, r: t == f"lodestone/gateway/{gw}/stats", timeout=15)
            return json.loads(m[1])["map_calibrations"]

        try:
            g1.wait_log("mqtt: connected")
            g2.wait_log("mqtt: connected")
            walk(self, g1, toks[0], "room-hardiron", 90, 21)
            self.assertTrue(svc.wait_for(lambda: len(calibrations(stores[0])) == 1),
                            f"gateway 1 kept no calibration:\n{g1.text()[-3000:]}")
            _, pb1, b1, n1 = calibrations(stores[0])[0]
            # gateway 2 has it as gateway 1's, exactly as fitted there (float32 on the wire)
            self.assertTrue(svc.wait_for(lambda: len(remote_calibrations(stores[1])) == 1),
                            f"gateway 2 got no calibration:\n{g2.text()[-3000:]}")
            origin, dev, pb2, b2, n2 = remote_calibrations(stores[1])[0]
            self.assertEqual((origin, dev), ("gw1", "phone-a"))
            self.assertLess(math.dist(b2, b1), 1e-5)
            self.assertLess(math.dist(pb2, pb1), 1e-4)
            self.assertEqual(n2, n1)
            self.assertEqual(calibrations(stores[1]), [])  # not gateway 2's own
            self.assertEqual(map_calibrations("gw2"), 1)
            rows = ENV.run("device", "list", "--store", stores[1],
                           "--calibrations").stdout.strip().splitlines()
            self.assertEqual(len(rows), 2)
            self.assertEqual(rows[1].split(",")[0], "phone-a")
            self.assertEqual(rows[1].split(",")[-1], "gw1")
            self.assertGreater(int(rows[1].split(",")[-2]), 0)  # since when it holds
            # the phone's first session on gateway 2 (whose map came from gateway 1 too)
            # applies gateway 1's fit, and gateway 2's own fit stays gateway 2's
            time.sleep(1.5)
            walk(self, g2, toks[1], "room-hardiron", 90, 22)
            self.assertTrue(svc.wait_for(lambda: len(fits(g2.text())) == 1),
                            f"gateway 2's session made no fit:\n{g2.text()[-3000:]}")
            fitted, applied, corrected = fits(g2.text())[0]
            self.assertLess(math.dist(applied, b1), 0.011, f"applied {applied}, shared {b1}")
            self.assertGreater(corrected, 1000)
            self.assertLess(math.dist(fitted, TRUTH), 0.5, f"gateway 2's fit {fitted}")
            self.assertTrue(svc.wait_for(lambda: len(calibrations(stores[1])) == 1))
            # which gateway 1 gets in turn, while its own is unchanged
            self.assertTrue(svc.wait_for(lambda: len(remote_calibrations(stores[0])) == 1))
            self.assertEqual(remote_calibrations(stores[0])[0][:2], ("gw2", "phone-a"))
            self.assertEqual(calibrations(stores[0])[0][3], n1)
            # one calibration state of one device: each map applies one, the two fits merged
            self.assertEqual(map_calibrations("gw1"), 1)
            self.assertEqual(map_calibrations("gw2"), 1)
            # The phone goes into its magnetic case and visits gateway 1: that session's fit
            # replaces gateway 1's (the residual changed). Gateway 2 still holds its own fit
            # from before the case, in the same calibration state: the newer residual holds
            # in its map, not an average of the two, so the phone's next session there is
            # corrected by the case's.
            time.sleep(1.5)
            walk(self, g1, toks[0], "room-magcase", 90, 23)
            g1.wait_log("the residual changed, the fit replaces it")
            self.assertTrue(svc.wait_for(
                lambda: math.dist(calibrations(stores[0])[0][2], CASE) < 1.0),
                f"gateway 1 kept {calibrations(stores[0])}")
            case1 = calibrations(stores[0])[0][2]
            self.assertTrue(svc.wait_for(lambda: any(
                math.dist(c[3], case1) < 1e-4 for c in remote_calibrations(stores[1]))),
                f"gateway 2 did not get gateway 1's new fit: {remote_calibrations(stores[1])}")
            own2 = calibrations(stores[1])[0][2]
            self.assertLess(math.dist(own2, TRUTH), 0.5)  # gateway 2's own: out of the case
            g2.wait_log("the residual changed, and the map takes theirs (the newer)")
            num = r"([-0-9.]+), ([-0-9.]+), ([-0-9.]+)"
            said = re.search(r"device phone-a: gateway gw1's calibration \[" + num +
                             r"\] uT is [0-9.]+ uT from ours \[" + num + r"\] uT", g2.text())
            self.assertIsNotNone(said, g2.text()[-3000:])
            v = [float(x) for x in said.groups()]
            self.assertLess(math.dist(v[0:3], case1), 0.011)
            self.assertLess(math.dist(v[3:6], own2), 0.011)
            time.sleep(1.5)
            walk(self, g2, toks[1], "room-magcase", 90, 24)
            self.assertTrue(svc.wait_for(lambda: len(fits(g2.text())) == 2),
                            f"gateway 2's second session made no fit:\n{g2.text()[-3000:]}")
            _, applied_case, corrected_case = fits(g2.text())[1]
            self.assertLess(math.dist(applied_case, case1), 0.011,
                            f"gateway 2 applied {applied_case}, gateway 1's new fit {case1}, "
                            f"its own {own2}")
            self.assertGreater(corrected_case, 1000)
            # malformed and misaddressed: counted, logged, skipped
            watch.publish("lodestone/sync/cal/gw9/phone-z", b"\xff\x01garbage", retain=False)
            g2.wait_log("not a DeviceCalibrations")
            g1.wait_log("not a DeviceCalibrations")
            m = ENV.pb.DeviceCalibrations(gateway="gw9", device="phone-q", revision=1)
            sl = m.slots.add()
            sl.platform_bias_ut.x, sl.hard_iron_ut.x, sl.observations = 31.0, 9.0, 500
            watch.publish("lodestone/sync/cal/gw9/phone-z", m.SerializeToString())
            g2.wait_log("DeviceCalibrations of gateway gw9 device phone-q")
            sl.observations = -1  # a fit from nothing
            watch.publish("lodestone/sync/cal/gw9/phone-q", m.SerializeToString())
            self.assertTrue(svc.wait_for(
                lambda: g2.text().count("not a DeviceCalibrations") == 2))
            self.assertEqual([c[0] for c in remote_calibrations(stores[1])], ["gw1"])
            # revoking the device on gateway 1 takes gateway 1's calibration out of gateway 2,
            # even when the broker is away at the time (and comes back without its retained
            # messages): gateway 1 says "none" again when it reconnects
            port = broker.port
            watch.close()
            broker.stop()
            ENV.run("device", "revoke", "--store", stores[0], "--id", "phone-a")
            g1.wait_log("contributions of revoked device phone-a rolled back")
            broker = svc.Broker(ENV, "cal2", port=port)
            for g in (g1, g2):
                self.assertTrue(svc.wait_for(lambda: g.text().count("mqtt: connected") >= 2,
                                             timeout=30), g.text()[-2000:])
            watch = svc.Mqtt(broker.port, [])
            self.assertTrue(svc.wait_for(lambda: remote_calibrations(stores[1]) == []),
                            "gateway 2 kept a calibration gateway 1 revoked")
            self.assertEqual(len(calibrations(stores[1])), 1)  # gateway 2's own stays
            print(f"\n  calibration over MQTT: gateway 1 fitted "
                  f"{vec(b1)} uT, gateway 2 applied it to "
                  f"{corrected} samples of the phone's first session there; in its case, "
                  f"gateway 1's fit {vec(case1)} uT replaced it, and gateway 2 applied that "
                  f"(not an average with its own {vec(own2)} uT) to {corrected_case} samples",
                  file=sys.stderr)
        finally:
            watch.close()
            g1.stop()
            g2.stop()
            broker.stop()
        for st in stores:
            self.assertEqual(svc.check_store(st), [])


if __name__ == "__main__":
    svc.main(sys.modules[__name__])
