#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""The magnetometer against VIO on a slam3d trace: two calibrations the estimator could use.

Default: the time offset. For offsets d from -150 to +150 ms, the rms change of the field
direction in F_AR between consecutive samples while the phone turns (the field does not turn with
the phone, so the right d holds it stillest). The estimator key mag_time_offset_s takes it.

--hard-iron: the residual hard iron h of the "calibrated" field. Where the phone stays in one
spot (within 0.4 m for 3 s) and turns through more than 120°, the field in F_AR is one constant c,
so R_i (b_i - h) = c for every sample: least squares for (c, h) per such window.

The attitude is the slam3d README's: R_world<-camera = Ry(yaw) Rx(pitch) Rz(roll), ARKit y-up to
z-up, camera = device turned +90° about z (as daemon/io/slam3d.cpp).

usage: /usr/bin/python3 test/eval/mag_lag.py [--hard-iron] TRACE_DIR
"""
import argparse

import numpy as np


def qmul(a, b):
    w1, x1, y1, z1 = a.T
    w2, x2, y2, z2 = b.T
    return np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], -1)


def axis_quat(axis, angle):
    q = np.zeros((len(angle), 4))
    q[:, 0] = np.cos(angle / 2)
    q[:, 1 + axis] = np.sin(angle / 2)
    return q


def rotate(q, v):
    w, u = q[:, 0:1], q[:, 1:]
    t = 2 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def rot_matrix(q):
    w, x, y, z = q.T
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
                     np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
                     np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], 1)


class Trace:
    def __init__(self, d):
        ts, eu, pt, pos = [], [], [], []
        for line in open(d + "/vio.csv"):
            v = line.split(",")
            if v[1] == "orientation":
                ts.append(float(v[0]))
                eu.append([float(v[4]), float(v[5]), float(v[6])])
            elif v[1] == "position":  # ARKit (a, b, c) -> z-up (c, a, b)
                pt.append(float(v[0]))
                pos.append([float(v[6]), float(v[4]), float(v[5])])
        self.ts, eu = np.array(ts), np.array(eu)
        self.pos_t, self.pos = np.array(pt), np.array(pos)
        n = len(self.ts)
        p = np.tile([0.5, 0.5, 0.5, 0.5], (n, 1))
        self.q = qmul(qmul(qmul(qmul(p, axis_quat(1, eu[:, 1])), axis_quat(0, eu[:, 0])),
                           axis_quat(2, eu[:, 2])), axis_quat(2, np.full(n, np.pi / 2)))
        mt, mb = [], []
        for line in open(d + "/mag.csv"):
            v = line.split(",")
            if v[1] == "calibrated":
                b = [float(v[3]), float(v[4]), float(v[5])]
                if any(b):  # zeros until iOS's calibration settles
                    mt.append(float(v[0]))
                    mb.append(b)
        self.mt, self.mb = np.array(mt), np.array(mb)
        dots = np.abs(np.sum(self.q[1:] * self.q[:-1], 1)).clip(0, 1)
        self.rate = 2 * np.arccos(dots) / np.diff(self.ts).clip(1e-3)

    def attitude(self, t):
        """Attitude at times t (normalized linear interpolation: exact enough over 15 ms)."""
        n = len(self.ts)
        i = np.searchsorted(self.ts, t).clip(1, n - 1)
        f = ((t - self.ts[i - 1]) / (self.ts[i] - self.ts[i - 1])).clip(0, 1)[:, None]
        q0 = self.q[i - 1]
        q1 = self.q[i] * np.sign(np.sum(q0 * self.q[i], 1))[:, None]
        q = q0 * (1 - f) + q1 * f
        return q / np.linalg.norm(q, axis=1)[:, None], self.rate[(i - 1).clip(0, n - 2)]


def time_offset(tr):
    for lo in (1.0, 2.0, 3.0):
        res = []
        for d in np.arange(-0.15, 0.151, 0.01):
            q, rate = tr.attitude(tr.mt + d)
            ba = rotate(q, tr.mb)
            phi = np.arctan2(ba[:, 1], ba[:, 0])
            dphi = np.angle(np.exp(1j * (phi[1:] - phi[:-1])))
            m = (rate[1:] > lo) & (np.diff(tr.mt) < 0.06)
            res.append((d, np.sqrt(np.mean(dphi[m] ** 2)), m.sum()))
        best = min(res, key=lambda x: x[1])
        print(f"turning > {lo} rad/s: {best[2]} samples; rms change of the F_AR field direction "
              "between samples: " + " ".join(f"{d * 1000:+.0f} ms {np.degrees(v):.2f}°" for d, v, _ in res[::3])
              + f"; best {best[0] * 1000:+.0f} ms")


def hard_iron(tr):
    t = tr.mt
    q, _ = tr.attitude(t)
    R = rot_matrix(q)
    p = tr.pos[np.searchsorted(tr.pos_t, t).clip(0, len(tr.pos_t) - 1)]
    yaw = np.arctan2(R[:, 1, 1], R[:, 0, 1])  # the device's y axis in F_AR
    k, found = 0, []
    while k < len(t):
        j = k
        while j < len(t) and t[j] - t[k] < 3.0:
            j += 1
        if j - k > 30 and np.max(np.linalg.norm(p[k:j] - p[k], axis=1)) < 0.4:
            span = np.degrees(np.ptp(np.unwrap(yaw[k:j])))
            if span > 120:
                m = j - k
                A = np.zeros((3 * m, 6))
                y = np.zeros(3 * m)
                for r, i in enumerate(range(k, j)):
                    A[3 * r:3 * r + 3, :3] = np.eye(3)
                    A[3 * r:3 * r + 3, 3:] = R[i]
                    y[3 * r:3 * r + 3] = R[i] @ tr.mb[i]
                sol = np.linalg.lstsq(A, y, rcond=None)[0]
                rms = np.sqrt(np.mean((y - A @ sol) ** 2))
                found.append((t[k] - tr.ts[0], span, sol[3:], np.hypot(sol[0], sol[1]), rms))
                print(f"t {found[-1][0]:6.1f} s, turned {span:4.0f}°: h = {np.round(sol[3:], 1)} µT "
                      f"(horizontal field {found[-1][3]:.1f} µT, residual rms {rms:.2f} µT)")
                k = j
                continue
        k += 5
    if found:
        H = np.array([f[2] for f in found])
        print(f"{len(found)} windows: median h {np.round(np.median(H, 0), 1)} µT, spread {np.round(H.std(0), 1)} µT")
    else:
        print("no window where the phone turned in one spot")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--hard-iron", action="store_true")
    ap.add_argument("trace")
    a = ap.parse_args()
    tr = Trace(a.trace)
    (hard_iron if a.hard_iron else time_offset)(tr)


if __name__ == "__main__":
    main()
