#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""TLS for the phone connection and for MQTT, with a self-signed test certificate.

Usage: test_tls.py --build BUILD --source SRC --work DIR
"""
import json
import os
import subprocess
import sys
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import svc  # noqa: E402

ENV = None


def self_signed(d, name):
    cert, key = os.path.join(d, name + ".pem"), os.path.join(d, name + "-key.pem")
    subprocess.run(["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", key,
                    "-out", cert, "-days", "2", "-subj", "/CN=localhost", "-addext",
                    "subjectAltName=DNS:localhost,IP:127.0.0.1"],
                   check=True, capture_output=True, timeout=60)
    # mosquitto started as root drops to its own user: let it read the test key
    os.chmod(d, 0o755)
    os.chmod(cert, 0o644)
    os.chmod(key, 0o644)
    return cert, key


class Tls(unittest.TestCase):
    def test_phone_and_mqtt_over_tls(self):
        d = ENV.tmpdir("tls")
        cert, key = self_signed(d, "server")
        other, _ = self_signed(d, "other")
        store = os.path.join(d, "s.db")
        tok = ENV.device(store, "phone-t")
        ENV.run("beacon", "import", "--store", store, "--scenario", "room")
        broker = svc.Broker(ENV, "tls", tls={"cert": cert, "key": key})
        dm = svc.Daemon(ENV, store, mqtt=broker.port,
                        config={"tls.cert": cert, "tls.key": key, "mqtt.ca": cert,
                                "rate.messages_per_s": 0, "estimator.particles": 500,
                                "mqtt.gateway_id": "gw-tls"})
        watch = svc.Mqtt(broker.port, ["lodestone/#"], tls_ca=cert)
        try:
            self.assertIn("(TLS)", dm.text())
            dm.wait_log("mqtt: connected")
            # a phone verifying the server against the test CA, by address and by name
            r, _ = svc.phone(ENV, dm, tok, "--scenario", "room", "--speed", "5",
                             "--duration", "10", "--tls", "--ca", cert)
            self.assertEqual((r["lost"], r["misordered"]), (0, 0))
            self.assertGreater(r["rows"], 300)
            r, _ = svc.phone(ENV, dm, tok, "--scenario", "idle", "--duration", "1", "--tls",
                             "--ca", cert, "--server-name", "localhost")
            self.assertEqual(r["lost"], 0)
            # poses reach the broker over TLS
            watch.wait(lambda t, p, ret: t == "lodestone/device/phone-t/pose")
            watch.wait(lambda t, p, ret: t == "lodestone/gateway/gw-tls/status" and
                       json.loads(p)["state"] == "online")
            # a certificate the phone does not trust: refused
            out = subprocess.run([ENV.lodestone, "phone", "--connect", dm.addr, "--token", tok,
                                  "--scenario", "idle", "--duration", "1", "--tls", "--ca",
                                  other], capture_output=True, text=True, timeout=60)
            self.assertNotEqual(out.returncode, 0)
            self.assertIn("TLS handshake failed", out.stderr)
            # plain TCP to the TLS listener gets no Welcome
            c = svc.Client(ENV, dm.port, timeout=3)
            e = ENV.pb.Envelope()
            e.hello.protocol_version = 1
            e.hello.token = tok
            c.send(e)
            try:
                got = c.recv(timeout=3)
            except TimeoutError:
                got = None
            self.assertIsNone(got)
            c.close()
            self.assertTrue(dm.alive())
        finally:
            watch.close()
            dm.stop()
            broker.stop()


if __name__ == "__main__":
    svc.main(sys.modules[__name__])
