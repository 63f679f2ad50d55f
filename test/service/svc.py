# SPDX-License-Identifier: BSD-3-Clause
"""Test harness for lodestoned: brokers, daemons, phones and a raw protocol client.

Everything runs on 127.0.0.1 with ports the kernel hands out; every process started here is
stopped by the object that started it (by its pid), also when a test fails. Python stdlib only,
plus the protobuf classes protoc generates from proto/lodestone.proto (python3-protobuf, which
the interop test uses too).
"""
import argparse
import importlib
import json
import os
import signal
import socket
import sqlite3
import struct
import subprocess
import sys
import tempfile
import threading
import time
import unittest

MAGIC = b"LS"


def crc16_ibm3740(data: bytes) -> int:
    crc = 0xFFFF
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


_CRC32C = []


def crc32c(data: bytes) -> int:
    if not _CRC32C:
        for n in range(256):
            c = n
            for _ in range(8):
                c = (c >> 1) ^ 0x82F63B78 if c & 1 else c >> 1
            _CRC32C.append(c)
    crc = 0xFFFFFFFF
    for b in data:
        crc = _CRC32C[(crc ^ b) & 0xFF] ^ (crc >> 8)
    return crc ^ 0xFFFFFFFF


def frame(payload: bytes, version: int = 1) -> bytes:
    header = MAGIC + struct.pack("<BBH", version, 0, len(payload))
    return header + struct.pack("<H", crc16_ibm3740(header)) + payload + struct.pack(
        "<I", crc32c(payload))


# How fast the simulated phones of the tests that only need whole sessions walk (`lodestone
# phone --speed`). A 90-s walk of the room takes the sanitized daemon about 2.4 s of CPU, so
# at 30x (3 s of wall time) it keeps up with one phone.
WALK_SPEED = "30"


def free_port() -> int:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


class Env:
    """Paths of the build and the sources, and the generated protobuf module."""

    def __init__(self, build, source, work):
        self.build = os.path.abspath(build)
        self.source = os.path.abspath(source)
        self.bin = os.path.join(self.build, "bin")
        self.lodestone = os.path.join(self.bin, "lodestone")
        self.lodestoned = os.path.join(self.bin, "lodestoned")
        self.work = os.path.abspath(work)
        os.makedirs(self.work, exist_ok=True)
        self.vectors = os.path.join(self.source, "proto", "vectors")
        self._pb = None

    @property
    def pb(self):
        if self._pb is None:
            out = os.path.join(self.work, "pb")
            os.makedirs(out, exist_ok=True)
            proto = os.path.join(self.source, "proto")
            subprocess.run(["protoc", f"--proto_path={proto}", f"--python_out={out}",
                            os.path.join(proto, "lodestone.proto")], check=True)
            sys.path.insert(0, out)
            self._pb = importlib.import_module("lodestone_pb2")
        return self._pb

    def tmpdir(self, name):
        return tempfile.mkdtemp(prefix=name + "-", dir=self.work)

    def run(self, *args, check=True, timeout=120, **kw):
        return subprocess.run([self.lodestone, *args], capture_output=True, text=True,
                              check=check, timeout=timeout, **kw)

    def device(self, store, name, role="phone"):
        out = self.run("device", "add", "--store", store, "--id", name, "--role", role)
        return out.stdout.strip()


class Proc:
    """A child process that is stopped (by its pid) when the object is closed."""

    def __init__(self, args, log_path, env=None):
        self.log_path = log_path
        self.log = open(log_path, "w")
        self.p = subprocess.Popen(args, stdout=self.log, stderr=subprocess.STDOUT, env=env,
                                  start_new_session=True)

    def text(self):
        with open(self.log_path, errors="replace") as f:
            return f.read()

    def wait_log(self, needle, timeout=10.0):
        end = time.time() + timeout
        while time.time() < end:
            if needle in self.text():
                return True
            if self.p.poll() is not None:
                break
            time.sleep(0.02)
        raise AssertionError(f"'{needle}' not in {self.log_path}:\n{self.text()[-3000:]}")

    def alive(self):
        return self.p.poll() is None

    def stop(self, sig=signal.SIGTERM, timeout=10.0):
        if self.p.poll() is None:
            self.p.send_signal(sig)
            try:
                self.p.wait(timeout)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait(5)
        self.log.close()
        return self.p.returncode

    def kill9(self):
        if self.p.poll() is None:
            os.kill(self.p.pid, signal.SIGKILL)
            self.p.wait(10)
        self.log.close()

    close = stop


class Broker(Proc):
    """A mosquitto on 127.0.0.1 (anonymous, for tests only), optionally TLS and a bridge."""

    def __init__(self, env, name, bridge_to=None, tls=None, port=None, persist=None):
        """@p persist: a directory where the broker keeps its retained messages across a
        restart (mosquitto writes them there when it stops); None: it keeps nothing."""
        self.dir = env.tmpdir("mqtt-" + name)
        self.port = port or free_port()
        conf = os.path.join(self.dir, "mosquitto.conf")
        with open(conf, "w") as f:
            if persist:
                os.chmod(persist, 0o777)  # mosquitto started as root writes as user mosquitto
                f.write(f"persistence true\npersistence_location {persist}/\n")
            else:
                f.write("persistence false\n")
            f.write("log_dest stdout\nlog_type error\nlog_type warning\nlog_type notice\n")
            f.write(f"listener {self.port} 127.0.0.1\nallow_anonymous true\n")
            if tls:
                f.write(f"certfile {tls['cert']}\nkeyfile {tls['key']}\n")
            if bridge_to:
                f.write(f"connection bridge-{name}\naddress 127.0.0.1:{bridge_to}\n"
                        "topic lodestone/# both 1\ncleansession true\n"
                        "restart_timeout 1\nstart_type automatic\n")
        super().__init__(["/usr/sbin/mosquitto", "-c", conf], os.path.join(self.dir, "log"))
        deadline = time.time() + 10
        while time.time() < deadline:
            try:
                socket.create_connection(("127.0.0.1", self.port), 0.2).close()
                return
            except OSError:
                time.sleep(0.05)
        raise AssertionError("mosquitto did not start:\n" + self.text())


class Daemon(Proc):
    def __init__(self, env, store, config=None, mqtt=None, name="d", port=None):
        self.dir = env.tmpdir("lodestoned-" + name)
        self.port = port or free_port()
        self.store = store
        args = [env.lodestoned, "--listen", f"127.0.0.1:{self.port}", "--store", store]
        if config is not None:
            path = os.path.join(self.dir, "lodestoned.conf")
            with open(path, "w") as f:
                for k, v in config.items():
                    f.write(f"{k} = {v}\n")
            args += ["--config", path]
        if mqtt:
            args += ["--mqtt", f"127.0.0.1:{mqtt}"]
        super().__init__(args, os.path.join(self.dir, "log"))
        self.wait_log("listening on")

    @property
    def addr(self):
        return f"127.0.0.1:{self.port}"


def wait_for(pred, timeout=20.0):
    """Poll @pred every 0.2 s until it holds (True) or @timeout seconds pass (False)."""
    end = time.time() + timeout
    while time.time() < end:
        if pred():
            return True
        time.sleep(0.2)
    return False


def phone(env, daemon, token, *args, timeout=300, check=True):
    """Run `lodestone phone` to completion; return (json summary, stderr)."""
    out = subprocess.run([env.lodestone, "phone", "--connect", daemon.addr, "--token", token,
                          "--quiet", *args], capture_output=True, text=True, timeout=timeout)
    if check and out.returncode != 0:
        raise AssertionError(f"phone failed ({out.returncode}):\n{out.stdout}\n{out.stderr}")
    line = out.stdout.strip().splitlines()[-1] if out.stdout.strip() else "{}"
    return json.loads(line), out.stderr


class Phone(Proc):
    """`lodestone phone` in the background."""

    def __init__(self, env, daemon, token, *args, name="phone"):
        d = env.tmpdir(name)
        super().__init__([env.lodestone, "phone", "--connect", daemon.addr, "--token", token,
                          "--quiet", *args], os.path.join(d, "log"))

    def result(self, timeout=300):
        self.p.wait(timeout)
        self.log.close()
        lines = [l for l in self.text().splitlines() if l.startswith("{")]
        if not lines:
            raise AssertionError("phone printed no summary:\n" + self.text())
        return json.loads(lines[-1])


class Client:
    """A raw protocol client: frames and envelopes by hand (protobuf from protoc)."""

    def __init__(self, env, port, timeout=5.0):
        self.pb = env.pb
        self.s = socket.create_connection(("127.0.0.1", port), timeout)
        self.s.settimeout(timeout)
        self.seq = 0
        self.buf = b""

    def close(self):
        self.s.close()

    def send_raw(self, data: bytes):
        self.s.sendall(data)

    def send(self, env, seq=None):
        if seq is None:
            self.seq += 1
            seq = self.seq
        env.seq = seq
        self.s.sendall(frame(env.SerializeToString()))
        return seq

    def hello(self, token, device_id=""):
        e = self.pb.Envelope()
        e.hello.protocol_version = 1
        e.hello.token = token
        e.hello.device_id = device_id
        e.hello.capabilities = 1 | 2 | 4 | 8 | 16
        self.send(e)
        return self.expect("welcome")

    def recv(self, timeout=5.0):
        """Next envelope, or None when the server closed the connection."""
        end = time.time() + timeout
        while True:
            while len(self.buf) >= 8:
                i = self.buf.find(MAGIC)
                if i < 0:
                    self.buf = self.buf[-1:]
                    break
                self.buf = self.buf[i:]
                if len(self.buf) < 8:
                    break
                ver, flags, length, hcrc = struct.unpack_from("<BBHH", self.buf, 2)
                if crc16_ibm3740(self.buf[:6]) != hcrc:
                    self.buf = self.buf[1:]
                    continue
                if len(self.buf) < 12 + length:
                    break
                payload = self.buf[8:8 + length]
                self.buf = self.buf[12 + length:]
                env = self.pb.Envelope()
                env.ParseFromString(payload)
                return env
            left = end - time.time()
            if left <= 0:
                raise TimeoutError("no message")
            self.s.settimeout(left)
            try:
                data = self.s.recv(65536)
            except socket.timeout:
                raise TimeoutError("no message")
            except ConnectionResetError:
                return None
            if not data:
                return None
            self.buf += data

    def expect(self, body, timeout=5.0):
        """Skip to the next envelope with this body (others are kept out of the way)."""
        end = time.time() + timeout
        while True:
            e = self.recv(max(0.01, end - time.time()))
            if e is None:
                raise AssertionError(f"connection closed while waiting for {body}")
            if e.WhichOneof("body") == body:
                return e

    def closed(self, timeout=5.0):
        """True if the server closes the connection within timeout (messages skipped)."""
        end = time.time() + timeout
        try:
            while time.time() < end:
                if self.recv(max(0.01, end - time.time())) is None:
                    return True
        except TimeoutError:
            return False
        return False

    def stats(self):
        e = self.pb.Envelope()
        e.stats.SetInParent()
        self.send(e)
        return self.expect("stats").stats


class Mqtt:
    """A minimal MQTT 3.1.1 subscriber (QoS 0/1 in, retained messages included)."""

    def __init__(self, port, topics, name="test", tls_ca=None):
        raw = socket.create_connection(("127.0.0.1", port), 5)
        if tls_ca:
            import ssl
            ctx = ssl.create_default_context(cafile=tls_ca)
            ctx.check_hostname = False
            raw = ctx.wrap_socket(raw)
        self.s = raw
        self.msgs = []
        self.lock = threading.Lock()
        cid = (name + str(os.getpid()) + str(time.time_ns() % 100000)).encode()
        var = b"\x00\x04MQTT\x04\x02\x00\x3c"
        self._send(0x10, var + struct.pack(">H", len(cid)) + cid)
        self._read_packet()  # CONNACK
        payload = b""
        for t in topics:
            tb = t.encode()
            payload += struct.pack(">H", len(tb)) + tb + b"\x01"
        if topics:  # a SUBSCRIBE without filters is a protocol error
            self._send(0x82, struct.pack(">H", 1) + payload)
        self.stop = False
        self.t = threading.Thread(target=self._loop, daemon=True)
        self.t.start()

    def _send(self, kind, body):
        n = len(body)
        rl = b""
        while True:
            d = n % 128
            n //= 128
            rl += bytes([d | (0x80 if n else 0)])
            if not n:
                break
        self.s.sendall(bytes([kind]) + rl + body)

    def _recv_exact(self, n):
        b = b""
        while len(b) < n:
            c = self.s.recv(n - len(b))
            if not c:
                raise EOFError
            b += c
        return b

    def _read_packet(self):
        h = self._recv_exact(1)[0]
        mult, n = 1, 0
        while True:
            d = self._recv_exact(1)[0]
            n += (d & 127) * mult
            mult *= 128
            if not d & 128:
                break
        return h, self._recv_exact(n)

    def _loop(self):
        self.s.settimeout(None)
        try:
            while not self.stop:
                h, body = self._read_packet()
                if h >> 4 == 3:
                    qos = (h >> 1) & 3
                    tl = struct.unpack(">H", body[:2])[0]
                    topic = body[2:2 + tl].decode()
                    off = 2 + tl
                    if qos:
                        pid = body[off:off + 2]
                        off += 2
                        self._send(0x40, pid)
                    with self.lock:
                        self.msgs.append((topic, body[off:], bool(h & 1)))
        except (EOFError, OSError):
            pass

    def publish(self, topic, payload: bytes, retain=False):
        """QoS 0."""
        tb = topic.encode()
        self._send(0x30 | (1 if retain else 0), struct.pack(">H", len(tb)) + tb + payload)

    def wait(self, pred, timeout=10.0):
        end = time.time() + timeout
        while time.time() < end:
            with self.lock:
                for m in self.msgs:
                    if pred(*m):
                        return m
            time.sleep(0.02)
        with self.lock:
            topics = sorted({m[0] for m in self.msgs})
        raise AssertionError(f"no matching MQTT message; topics seen: {topics[:40]}")

    def close(self):
        self.stop = True
        try:
            self.s.close()
        except OSError:
            pass


def check_store(path):
    """The store's own invariants; returns a list of problems (empty: consistent)."""
    problems = []
    db = sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=10)
    try:
        r = db.execute("PRAGMA integrity_check").fetchall()
        if r != [("ok",)]:
            problems.append(f"integrity_check: {r}")
        fk = db.execute("PRAGMA foreign_key_check").fetchall()
        if fk:
            problems.append(f"foreign_key_check: {fk[:5]}")
        cols = ["n", "c", "s", "mag", "mag2", "inc", "inc2"] + [f"w{k}" for k in range(8)]
        sums = {}
        for row in db.execute("SELECT ix, iy, " + ", ".join(cols) + " FROM map_contributions c "
                              "JOIN map_segments g ON g.id = c.segment_id WHERE g.state != 2"):
            k = (row[0], row[1])
            acc = sums.setdefault(k, [0.0] * len(cols))
            for i, v in enumerate(row[2:]):
                acc[i] += v
        cells = {(r[0], r[1]): list(r[2:]) for r in
                 db.execute("SELECT ix, iy, " + ", ".join(cols) + " FROM map_cells")}
        for k in set(sums) | set(cells):
            a, b = sums.get(k), cells.get(k)
            if a is None or b is None:
                if (a and a[0] > 1e-3) or (b and b[0] > 1e-3):
                    problems.append(f"cell {k}: in {'cells' if b else 'contributions'} only")
                continue
            for i, (x, y) in enumerate(zip(a, b)):
                if abs(x - y) > 1e-6 * max(1.0, abs(x), abs(y)):
                    problems.append(f"cell {k} {cols[i]}: cells {y} != sum of contributions {x}")
                    break
        rolled = db.execute("SELECT COUNT(*) FROM map_contributions c JOIN map_segments g "
                            "ON g.id = c.segment_id WHERE g.state = 2").fetchone()[0]
        if rolled:
            problems.append(f"{rolled} contribution rows of rolled-back segments")
        mv = db.execute("SELECT value FROM meta WHERE key = 'map_version'").fetchone()
        top = db.execute("SELECT COALESCE(MAX(version), 0) FROM map_versions").fetchone()[0]
        if mv is None or int(mv[0]) != top:
            problems.append(f"meta map_version {mv} != newest map_versions {top}")
        bad = db.execute("SELECT COUNT(*) FROM anchors WHERE version < 1").fetchone()[0]
        if bad:
            problems.append(f"{bad} anchors with version < 1")
    finally:
        db.close()
    return problems


def main(module):
    """The entry point of a test module whose tests use the module's ENV: --build, --source,
    --work set it up; the rest goes to unittest."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--build", required=True)
    ap.add_argument("--source", required=True)
    ap.add_argument("--work", required=True)
    args, rest = ap.parse_known_args()
    module.ENV = Env(args.build, args.source, args.work)
    unittest.main(module=module, argv=[sys.argv[0]] + rest, verbosity=2)
