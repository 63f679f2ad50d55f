#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Bad input through a live TCP connection, and a phone that stops reading.

- Every golden frame, truncated at every byte and with every single bit flipped, each followed
  by an intact frame, goes through one connection while another phone streams: the damaged
  frames are counted (in the stats message and on MQTT) and skipped, every intact frame arrives
  exactly once, and the other phone loses nothing.
- A phone that never reads: the daemon drops its poses (counted), and a phone next to it keeps
  its latency.

Usage: test_bad_input.py --build BUILD --source SRC --work DIR
"""
import glob
import json
import os
import sys
import time
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import svc  # noqa: E402

ENV = None


class BadFrames(unittest.TestCase):
    def test_every_golden_frame_damaged_through_a_live_connection(self):
        d = ENV.tmpdir("badframes")
        store = os.path.join(d, "s.db")
        tok = ENV.device(store, "fuzzer")
        good = ENV.device(store, "good")
        ENV.run("beacon", "import", "--store", store, "--scenario", "room")
        broker = svc.Broker(ENV, "bad")
        dm = svc.Daemon(ENV, store, mqtt=broker.port,
                        config={"rate.messages_per_s": 0, "mqtt.stats_s": 0.2,
                                "estimator.particles": 1000})
        m = svc.Mqtt(broker.port, ["lodestone/device/#"])
        try:
            other = svc.Phone(ENV, dm, good, "--scenario", "room", "--speed", "2",
                              "--duration", "30")
            c = svc.Client(ENV, dm.port, timeout=30)
            c.hello(tok)
            pb = ENV.pb
            vectors = sorted(glob.glob(os.path.join(ENV.vectors, "*.bin")))
            self.assertGreater(len(vectors), 10)
            # a frame whose (intact) header says version 2 closes the connection
            # (PROTOCOL.md): vector 21's damages each get their own connection below
            v2 = [p for p in vectors if "version-2" in p]
            vectors = [p for p in vectors if p not in v2]
            intact = 0
            damaged = 0
            batch = b""
            for path in vectors:
                with open(path, "rb") as f:
                    v = f.read()
                cases = [v[:k] for k in range(1, len(v))]
                for i in range(len(v) * 8):
                    b = bytearray(v)
                    b[i // 8] ^= 1 << (i % 8)
                    cases.append(bytes(b))
                for bad in cases:
                    e = pb.Envelope()
                    e.mag.time_us = 1000 + intact
                    e.mag.field_ut.x = 20.0
                    c.seq += 1
                    e.seq = c.seq
                    batch += bad + svc.frame(e.SerializeToString())
                    intact += 1
                    damaged += 1
                    if len(batch) > 60000:
                        c.send_raw(batch)
                        batch = b""
            c.send_raw(batch)
            st = c.stats()
            # hello + every intact frame + this stats request, each exactly once
            self.assertEqual(st.frames_ok, intact + 2)
            self.assertEqual(st.messages_lost, 0)
            self.assertEqual(st.messages_duplicate, 0)
            self.assertEqual(st.messages_out_of_order, 0)
            self.assertGreater(st.frames_bad_crc, damaged // 2)
            self.assertGreater(st.frames_truncated, 0)
            self.assertGreater(st.bytes_skipped, 0)
            print(f"\n  {damaged} damaged frames: bad_crc {st.frames_bad_crc}, truncated "
                  f"{st.frames_truncated}, oversize {st.frames_oversize}, version "
                  f"{st.frames_version}, skipped {st.bytes_skipped} B; {intact} intact, all "
                  "delivered once", file=sys.stderr)
            # the counters are on MQTT too
            m.wait(lambda t, p, r: t == "lodestone/device/fuzzer/stats" and
                   int(json.loads(p).get("frames_bad_crc", "0")) == st.frames_bad_crc,
                   timeout=10)
            c.close()
            version_closes = 0
            for path in v2:
                with open(path, "rb") as f:
                    v = f.read()
                cases = [v[:k] for k in range(1, len(v))]
                for i in range(len(v) * 8):
                    b = bytearray(v)
                    b[i // 8] ^= 1 << (i % 8)
                    cases.append(bytes(b))
                for bad in cases:
                    k = svc.Client(ENV, dm.port)
                    k.hello(tok)
                    e = pb.Envelope()
                    e.mag.time_us = 1
                    k.seq += 1
                    e.seq = k.seq
                    k.send_raw(bad + svc.frame(e.SerializeToString()))
                    header_intact = len(bad) >= 8 and bad[:8] == v[:8]
                    if header_intact:
                        self.assertEqual(k.expect("error").error.code, pb.ERROR_VERSION)
                        self.assertTrue(k.closed())
                        version_closes += 1
                    else:
                        self.assertEqual(k.stats().frames_ok, 3)
                    k.close()
            self.assertGreater(version_closes, 0)
            r = other.result(120)
            self.assertEqual((r["lost"], r["misordered"]), (0, 0))
            self.assertGreater(r["rows"], 1000)
            self.assertTrue(dm.alive())
        finally:
            m.close()
            dm.stop()
            broker.stop()


class SlowPhone(unittest.TestCase):
    def test_a_phone_that_does_not_read_loses_its_own_poses_only(self):
        d = ENV.tmpdir("slow")
        store = os.path.join(d, "s.db")
        tok = ENV.device(store, "phones")
        ENV.run("beacon", "import", "--store", store, "--scenario", "room")
        dm = svc.Daemon(ENV, store, config={"rate.messages_per_s": 0,
                                            "connection.out_bytes": 8192,
                                            "estimator.particles": 1000})
        try:
            # 20 s of stall: long enough, even for a sanitized daemon on a busy machine that
            # takes seconds to initialize the session, to make far more poses than 8 KiB hold
            stalled = svc.Phone(ENV, dm, tok, "--scenario", "room", "--speed", "10",
                                "--duration", "200", "--stall", "--device-id", ":stalled",
                                name="stalled")
            normal = svc.Phone(ENV, dm, tok, "--scenario", "room", "--speed", "1",
                               "--duration", "12", "--device-id", ":normal", name="normal")
            rn = normal.result(120)
            rs = stalled.result(120)
            print(f"\n  normal phone: lost {rn['lost']}, latency p99 {rn['latency_p99_ms']} ms; "
                  f"stalled phone: {rs['server_dropped_queue']} poses dropped by the daemon",
                  file=sys.stderr)
            self.assertEqual((rn["lost"], rn["misordered"]), (0, 0))
            self.assertLess(rn["latency_p99_ms"], 100.0)
            self.assertGreater(rs["server_dropped_queue"], 100)
            self.assertTrue(dm.alive())
        finally:
            dm.stop()


if __name__ == "__main__":
    svc.main(sys.modules[__name__])
