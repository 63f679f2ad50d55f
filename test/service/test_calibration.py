#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Device calibrations: lodestoned learns a phone's residual hard iron and applies it next time.

The phone of the `room-hardiron` scenario reports its platform calibration state (the platform
bias, [31, -18, 24.5] uT) with every sample, and that calibration leaves a hard-iron residual
of [2.0, -1.5, 1.0] uT in its "calibrated" field. Its first session ends with the residual fitted
from its map observations (cells it saw with the phone turned) and stored for the device under
that platform bias. Its second session matches the platform bias, has the stored residual
removed from every sample, and its own fit (made from the field as the phone read it) finds
the same offset again, which is averaged in. A phone that
does not report a platform bias gets no calibration, and a revoked device loses its own.

Usage: test_calibration.py --build BUILD --source SRC --work DIR
"""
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


def calibrations(store):
    db = sqlite3.connect(f"file:{store}?mode=ro", uri=True, timeout=10)
    out = [(r[0], r[1:4], r[4:7], r[7]) for r in db.execute(
        "SELECT device_id, pb_x, pb_y, pb_z, b_x, b_y, b_z, observations "
        "FROM device_calibrations ORDER BY device_id, slot")]
    db.close()
    return out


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
                                            "session.linger_s": 0.3,
                                            "estimator.particles": 1000})
        try:
            r, _ = svc.phone(ENV, dm, tok, "--scenario", "room-hardiron", "--speed", "10",
                             "--duration", "90", "--seed", "11")
            self.assertEqual(r["lost"], 0)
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
            # the map publishes it (map.publish_s 0.5); the next session starts from that
            time.sleep(1.5)
            r, _ = svc.phone(ENV, dm, tok, "--scenario", "room-hardiron", "--speed", "10",
                             "--duration", "90", "--seed", "12")
            self.assertEqual(r["lost"], 0)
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
            cals = calibrations(store)
            self.assertEqual(len(cals), 1)  # the same calibration state: one, averaged
            self.assertLess(math.dist(cals[0][2], TRUTH), 0.5)
            # and `lodestone device list --calibrations` shows it
            rows = ENV.run("device", "list", "--store", store,
                           "--calibrations").stdout.strip().splitlines()
            self.assertEqual(rows[0], "device,pb_x,pb_y,pb_z,b_x,b_y,b_z,observations")
            self.assertEqual(len(rows), 2)
            f = rows[1].split(",")
            self.assertEqual(f[0], "phone-a")
            self.assertLess(math.dist([float(v) for v in f[4:7]], cals[0][2]), 0.002)
            # a phone that does not say how its platform calibrated gets none
            r, _ = svc.phone(ENV, dm, plain, "--scenario", "room", "--speed", "10",
                             "--duration", "60", "--seed", "13")
            self.assertEqual(r["lost"], 0)
            time.sleep(1.0)
            self.assertEqual([c[0] for c in calibrations(store)], ["phone-a"])
            # a revoked device's calibrations go with its contributions
            ENV.run("device", "revoke", "--store", store, "--id", "phone-a")
            self.assertTrue(svc.wait_for(lambda: calibrations(store) == []),
                            "a revoked device kept its calibration")
            print(f"\n  calibration: first session fitted "
                  f"[{', '.join('%.2f' % v for v in first[0][0])}] uT (truth "
                  f"{list(TRUTH)}), the second applied it to {corrected} samples and fitted "
                  f"[{', '.join('%.2f' % v for v in fitted)}] uT, stored "
                  f"[{', '.join('%.2f' % v for v in cals[0][2])}] uT from "
                  f"{cals[0][3]:.0f} observations", file=sys.stderr)
        finally:
            dm.stop()
        self.assertEqual(svc.check_store(store), [])


if __name__ == "__main__":
    svc.main(sys.modules[__name__])
