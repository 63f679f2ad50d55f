#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""A recorded trace through `lodestone phone` into lodestoned gives the poses of `lodestone
replay` on the same trace and seed.

- byte for byte: the phone's CSV equals `lodestone replay` (whose default is the production
  path: the trace through the same wire messages and session logic) and the daemon's own
  session recording replayed with `lodestone replay --format lodestone`;
- against `lodestone replay --exact` (full double precision inputs), the rows differ only where
  the float quantization of the wire changed the filter's path: the test reports how much, and
  checks the poses agree to within the estimator's own uncertainty for most rows.

Usage: test_replay.py --build BUILD --source SRC --work DIR --trace DIR
"""
import argparse
import csv
import filecmp
import json
import math
import os
import subprocess
import sys
import unittest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import svc  # noqa: E402

ENV = None
TRACE = None


def rows(path):
    with open(path) as f:
        r = list(csv.reader(f))
    return r[0], r[1:]


def site_copy(name, shift_m, every=True):
    # the trace with its beacons (every=False: beacon 0 alone) moved by shift_m in x: its
    # recordings linked, its deploy.csv rewritten
    d = os.path.join(ENV.tmpdir("replay-args"), name)
    os.makedirs(d, exist_ok=True)
    for f in ("vio.csv", "mag.csv", "uwb.csv"):
        os.symlink(os.path.join(TRACE, f), os.path.join(d, f))
    with open(os.path.join(TRACE, "deploy.csv")) as src, \
            open(os.path.join(d, "deploy.csv"), "w") as dst:
        for line in src:
            p = line.strip().split(",")
            if every or p[0] == "0":
                p[1] = f"{float(p[1]) + shift_m:.4f}"
            dst.write(",".join(p) + "\n")
    return d


class Replay(unittest.TestCase):
    def run_case(self, speed, particles=None, seed=None):
        d = ENV.tmpdir("replay")
        store = os.path.join(d, "s.db")
        tok = ENV.device(store, "phone-1")
        ENV.run("beacon", "import", "--store", store, "--deploy",
                os.path.join(TRACE, "deploy.csv"))
        # At --speed 0 the phone sends the whole trace as fast as the daemon takes it, far
        # ahead of what it has read back: with the production per-connection output bound
        # (256 KiB, then poses are dropped as for a phone that stopped reading), a phone
        # process starved of CPU on a busy machine loses poses and the comparison fails for
        # reasons that have nothing to do with equivalence. Room for every pose of the trace.
        conf = {"rate.messages_per_s": 0, "store.record": 1, "connection.out_bytes": 1 << 26}
        extra = []
        if particles:
            conf["estimator.particles"] = particles
            extra += ["--particles", str(particles)]
        if seed:
            conf["estimator.seed"] = seed
            extra += ["--seed", str(seed)]
        dm = svc.Daemon(ENV, store, config=conf)
        try:
            phone_csv = os.path.join(d, "phone.csv")
            r, _ = svc.phone(ENV, dm, tok, "--format", "slam3d", "--trace", TRACE, "--speed",
                             str(speed), "--out", phone_csv)
            self.assertEqual((r["lost"], r["misordered"]), (0, 0))
        finally:
            dm.stop()
        wire_csv = os.path.join(d, "wire.csv")
        ENV.run("replay", "--format", "slam3d", "--trace", TRACE, "--quiet",
                "--out", wire_csv, *extra)
        rec_csv = os.path.join(d, "recording.csv")
        ENV.run("replay", "--format", "lodestone", "--store", store, "--session", r["session"],
                "--quiet", "--out", rec_csv)
        lsr = os.path.join(d, "session.lsr")
        ENV.run("recording", "export", "--store", store, "--session", r["session"], "--out", lsr)
        lsr_csv = os.path.join(d, "lsr.csv")
        ENV.run("replay", "--format", "lodestone", "--trace", lsr, "--quiet",
                "--out", lsr_csv, *extra)
        plain_csv = os.path.join(d, "plain.csv")
        ENV.run("replay", "--format", "slam3d", "--trace", TRACE, "--exact", "--quiet", "--out",
                plain_csv,
                *extra)
        return phone_csv, wire_csv, rec_csv, lsr_csv, plain_csv

    def test_the_phone_gets_the_replay_poses_byte_for_byte(self):
        phone_csv, wire_csv, rec_csv, lsr_csv, plain_csv = self.run_case(speed=0)
        self.assertTrue(filecmp.cmp(phone_csv, wire_csv, shallow=False),
                        "phone CSV differs from lodestone replay")
        self.assertTrue(filecmp.cmp(phone_csv, rec_csv, shallow=False),
                        "phone CSV differs from the replayed session recording")
        self.assertTrue(filecmp.cmp(phone_csv, lsr_csv, shallow=False),
                        "phone CSV differs from the exported recording's replay")
        head, a = rows(phone_csv)
        head2, b = rows(plain_csv)
        self.assertEqual(head, head2)
        self.assertEqual(len(a), len(b))
        self.assertEqual([r[0] for r in a], [r[0] for r in b])  # the same rows, same times
        same = sum(1 for x, y in zip(a, b) if x == y)
        dxy = sorted(math.hypot(float(x[1]) - float(y[1]), float(x[2]) - float(y[2]))
                     for x, y in zip(a, b))
        within = sum(1 for x, y in zip(a, b)
                     if math.hypot(float(x[1]) - float(y[1]), float(x[2]) - float(y[2])) <=
                     2 * max(float(x[6]), float(y[6])) + 0.02)
        n = len(a)
        # the session's recording profiles its range bias as the trace does, to the digit
        prof = {}
        for name, src in (("trace", TRACE), ("recording", os.path.join(
                os.path.dirname(lsr_csv), "session.lsr"))):
            js = os.path.join(os.path.dirname(lsr_csv), f"profile-{name}.json")
            subprocess.run([sys.executable, os.path.join(ENV.source, "test", "eval",
                                                         "range_bias_profile.py"),
                            "--bin", ENV.lodestone, "--out", os.path.dirname(js),
                            "--biases", "0.1,0.2", "--seeds", "1", "--json", js, src],
                           check=True, capture_output=True, text=True, timeout=300)
            with open(js) as f:
                prof[name] = [r["log_likelihood"] for r in json.load(f)[src]["rows"]]
        self.assertEqual(prof["trace"], prof["recording"])
        # a map of another frame is warned against when the recording replays with it too
        lsr = os.path.join(os.path.dirname(lsr_csv), "session.lsr")
        for src, warned in ((site_copy("far", 2.0), True), (TRACE, False)):
            m = os.path.join(os.path.dirname(lsr_csv), f"frame-{warned}.map")
            ENV.run("map", "build", "--format", "slam3d", "--trace", src, "--passes", "1",
                    "--particles", "1000", "--out", m)
            r = ENV.run("replay", "--format", "lodestone", "--trace", lsr, "--map", m,
                        "--particles", "1000", "--out", os.path.join(os.path.dirname(m), "f.csv"))
            self.assertEqual("the map was built in another beacon frame" in r.stderr, warned,
                             r.stderr)
        print(f"\n  {n} rows: phone == replay == recording replay, byte for byte; vs "
              f"replay --exact: {same} rows identical, position difference median "
              f"{dxy[n // 2]:.4f} m, p99 {dxy[int(0.99 * n)]:.4f} m, max {dxy[-1]:.4f} m; "
              f"{within} rows within 2 sigma_xy; range-bias profile (0.1, 0.2 m) of the trace and "
              f"of the recording: {prof['trace']} == {prof['recording']}", file=sys.stderr)
        self.assertGreater(within, 0.98 * n)

    def test_real_time_pacing_changes_nothing(self):
        # 20 % of the trace at 8x real time (the daemon sees realistic gaps between inputs)
        phone_csv, wire_csv, _, _, _ = self.run_case(speed=8, particles=2000, seed=7)
        self.assertTrue(filecmp.cmp(phone_csv, wire_csv, shallow=False))


class BadArguments(unittest.TestCase):
    """Arguments that would give a silently wrong answer are refused, naming what is wrong."""

    def test_excluding_a_beacon_the_deploy_file_lacks_is_an_error(self):
        out = os.path.join(ENV.tmpdir("replay-args"), "x.csv")
        r = ENV.run("replay", "--format", "slam3d", "--trace", TRACE, "--exclude-beacon", "99",
                    "--out", out, check=False)
        self.assertEqual(r.returncode, 2, r.stderr)
        self.assertIn("--exclude-beacon 99", r.stderr)
        self.assertIn(os.path.join(TRACE, "deploy.csv") + " has no such beacon", r.stderr)
        self.assertIn("its ids: ", r.stderr)

    def test_a_start_after_the_recording_warns_that_there_are_no_rows(self):
        out = os.path.join(ENV.tmpdir("replay-args"), "late.csv")
        r = ENV.run("replay", "--format", "slam3d", "--trace", TRACE, "--start-at", "1e10",
                    "--out", out)
        self.assertIn("leave none of the recording", r.stderr)
        with open(out) as f:
            self.assertEqual(len(f.read().splitlines()), 1)  # the header alone
        r = ENV.run("replay", "--format", "slam3d", "--trace", TRACE, "--start-at", "5",
                    "--stop-at", "1", "--out", out, check=False)
        self.assertEqual(r.returncode, 2, r.stderr)
        self.assertIn("--start-at must come before --stop-at", r.stderr)

    def test_a_map_is_built_from_one_sites_beacon_frame(self):
        out = os.path.join(ENV.tmpdir("replay-args"), "m.map")
        moved = site_copy("moved", 2.0)
        r = ENV.run("map", "build", "--format", "slam3d", "--trace", TRACE, "--trace", moved,
                    "--passes", "1", "--out", out, check=False)
        self.assertNotEqual(r.returncode, 0)
        self.assertIn(os.path.join(moved, "deploy.csv") + ": beacon 0 is at", r.stderr)
        self.assertIn("(2.00 m apart)", r.stderr)
        self.assertIn("a median 2.00 m apart", r.stderr)
        self.assertFalse(os.path.exists(out))
        # one beacon moved 0.4 m in the same layout: a warning; a re-survey 5 cm off: nothing
        for name, shift, warned in (("one-moved", 0.4, True), ("resurveyed", 0.05, False)):
            other = site_copy(name, shift, every=False)
            r = ENV.run("map", "build", "--format", "slam3d", "--trace", TRACE, "--trace",
                        other, "--passes", "1", "--out", out)
            self.assertEqual("warning: " + os.path.join(other, "deploy.csv") + ": beacon 0"
                             in r.stderr, warned, r.stderr)
            self.assertTrue(os.path.getsize(out) > 0)
        # the map keeps its frame (the first trace's), and a replay of another site's trace
        # with it is warned; of its own site's, not
        with open(out) as f:
            self.assertEqual(f.readline().strip(), "lodestone-magmap 3")
        csv_out = os.path.join(ENV.tmpdir("replay-args"), "with-map.csv")
        for trace, warned in ((moved, True), (TRACE, False)):
            r = ENV.run("replay", "--format", "slam3d", "--trace", trace, "--map", out,
                        "--particles", "1000", "--out", csv_out)
            self.assertEqual("the map was built in another beacon frame" in r.stderr, warned,
                             r.stderr)


def main():
    global ENV, TRACE
    ap = argparse.ArgumentParser()
    ap.add_argument("--build", required=True)
    ap.add_argument("--source", required=True)
    ap.add_argument("--work", required=True)
    ap.add_argument("--trace", required=True)
    args, rest = ap.parse_known_args()
    ENV = svc.Env(args.build, args.source, args.work)
    TRACE = os.path.abspath(args.trace)
    if not os.path.isdir(TRACE):
        print(f"test_replay: no trace at {TRACE} (../shared/data beside the checkout): skipped",
              file=sys.stderr)
        sys.exit(77)
    unittest.main(argv=[sys.argv[0]] + rest, verbosity=2)


if __name__ == "__main__":
    main()
