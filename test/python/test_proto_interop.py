#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""Interoperability of the wire protocol with Google's protobuf implementation.

Compiles proto/lodestone.proto with protoc for Python, then for every golden vector in
proto/vectors/: parses the frame with an independent implementation of the framing
(proto/PROTOCOL.md), decodes the payload with the `protobuf` package, and checks it equals the
message the vector's .json describes. Passing means an iOS, Android or Python client generated
from the same schema reads exactly what nanopb writes (and, by the byte comparison, writes it the
same way).

Usage: test_proto_interop.py --proto-dir proto --vectors proto/vectors --work DIR
"""
import argparse
import glob
import importlib
import json
import os
import struct
import subprocess
import sys
import unittest

ARGS = None
MAGIC = b"LS"
MAX_PAYLOAD = 1024


def crc16_ibm3740(data: bytes) -> int:
    """CRC-16/IBM-3740: poly 0x1021, init 0xFFFF, no reflection (bitwise, independent of C)."""
    crc = 0xFFFF
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def crc32c(data: bytes) -> int:
    """CRC-32C (Castagnoli), reflected poly 0x82F63B78 (bitwise)."""
    crc = 0xFFFFFFFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ 0x82F63B78 if crc & 1 else crc >> 1
    return crc ^ 0xFFFFFFFF


def parse_frame(frame: bytes):
    """Return (version, payload) of one complete frame; raise ValueError when it is bad."""
    if len(frame) < 12 or frame[:2] != MAGIC:
        raise ValueError("no magic")
    version, flags, length, hcrc = struct.unpack_from("<BBHH", frame, 2)
    if crc16_ibm3740(frame[:6]) != hcrc:
        raise ValueError("header crc")
    if length > MAX_PAYLOAD:
        raise ValueError("oversize")
    if len(frame) != 12 + length:
        raise ValueError("length")
    payload = frame[8:8 + length]
    (pcrc,) = struct.unpack_from("<I", frame, 8 + length)
    if crc32c(payload) != pcrc:
        raise ValueError("payload crc")
    return version, payload


def read_json(path):
    with open(path, encoding="utf-8") as f:
        return json.load(f)


def read_bytes(path):
    with open(path, "rb") as f:
        return f.read()


def load_module():
    os.makedirs(ARGS.work, exist_ok=True)
    subprocess.run(["protoc", f"--proto_path={ARGS.proto_dir}", f"--python_out={ARGS.work}",
                    os.path.join(ARGS.proto_dir, "lodestone.proto")], check=True)
    sys.path.insert(0, ARGS.work)
    return importlib.import_module("lodestone_pb2")


class Interop(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.pb = load_module()
        from google.protobuf import json_format
        cls.json_format = json_format
        cls.vectors = sorted(glob.glob(os.path.join(ARGS.vectors, "*.bin")))

    def test_crc_check_values(self):
        self.assertEqual(crc16_ibm3740(b"123456789"), 0x29B1)
        self.assertEqual(crc32c(b"123456789"), 0xE3069283)

    def test_there_are_vectors_for_every_body_member(self):
        names = set()
        for path in self.vectors:
            desc = read_json(path[:-4] + ".json")
            names.update(k for k in desc["envelope"] if k not in ("seq", "sent_us"))
        members = {f.name for f in self.pb.Envelope.DESCRIPTOR.oneofs_by_name["body"].fields}
        self.assertEqual(members - names, set(), "body members without a golden vector")

    def test_every_vector_decodes_to_its_description(self):
        self.assertGreater(len(self.vectors), 0)
        for path in self.vectors:
            with self.subTest(vector=os.path.basename(path)):
                desc = read_json(path[:-4] + ".json")
                frame = read_bytes(path)
                self.assertEqual(len(frame), desc["frame_len"])
                version, payload = parse_frame(frame)
                self.assertEqual(version, desc["frame_version"])
                if desc["expect"] == "bad-version":
                    self.assertNotEqual(version, 1)
                    continue
                self.assertEqual(desc["expect"], "ok")
                got = self.pb.Envelope()
                got.ParseFromString(payload)
                want = self.json_format.ParseDict(desc["envelope"], self.pb.Envelope())
                unknown = bytes.fromhex(desc["unknown_fields_hex"])
                if unknown:
                    # The newer fields are kept as unknown and re-serialized verbatim.
                    self.assertEqual(got.SerializeToString(), payload)
                    got.DiscardUnknownFields()
                    self.assertEqual(got.SerializeToString() + unknown, payload)
                self.assertEqual(got, want)
                # Both encoders write fields in field-number order: the bytes agree too.
                self.assertEqual(want.SerializeToString() + unknown, payload)

    def test_python_encoding_round_trips_through_the_framing(self):
        env = self.pb.Envelope(seq=7)
        env.range.beacon_id = 5
        env.range.range_mm = -1
        payload = env.SerializeToString()
        header = MAGIC + struct.pack("<BBH", 1, 0, len(payload))
        frame = header + struct.pack("<H", crc16_ibm3740(header)) + payload
        frame += struct.pack("<I", crc32c(payload))
        version, back = parse_frame(frame)
        self.assertEqual((version, back), (1, payload))


def main():
    global ARGS
    ap = argparse.ArgumentParser()
    ap.add_argument("--proto-dir", required=True)
    ap.add_argument("--vectors", required=True)
    ap.add_argument("--work", required=True)
    ARGS, rest = ap.parse_known_args()
    unittest.main(argv=[sys.argv[0]] + rest, verbosity=2)


if __name__ == "__main__":
    main()
