#!/usr/bin/env python3
# SPDX-License-Identifier: BSD-3-Clause
"""The magnetometer-to-VIO time offset of a slam3d trace: for offsets d from -150 to +150 ms,
the rms change of the field direction in F_AR between consecutive samples while the phone turns
(the field does not turn with the phone, so the right d holds it stillest). The estimator key
mag_time_offset_s takes the result.

usage: /usr/bin/python3 test/eval/mag_lag.py TRACE_DIR
"""


import sys, numpy as np
D = sys.argv[1]
def qmul(a, b):
    w1,x1,y1,z1 = a.T; w2,x2,y2,z2 = b.T
    return np.stack([w1*w2-x1*x2-y1*y2-z1*z2, w1*x2+x1*w2+y1*z2-z1*y2, w1*y2-x1*z2+y1*w2+z1*x2, w1*z2+x1*y2-y1*x2+z1*w2], -1)
def axq(ax, a):
    q = np.zeros((len(a), 4)); q[:, 0] = np.cos(a/2); q[:, 1+ax] = np.sin(a/2); return q
ts=[]; eu=[]
for l in open(D + "/vio.csv"):
    v = l.split(",")
    if v[1] == "orientation": ts.append(float(v[0])); eu.append([float(v[4]), float(v[5]), float(v[6])])
ts = np.array(ts); eu = np.array(eu); n = len(ts)
P = np.tile([0.5,0.5,0.5,0.5], (n,1))
q = qmul(qmul(qmul(qmul(P, axq(1, eu[:,1])), axq(0, eu[:,0])), axq(2, eu[:,2])), axq(2, np.full(n, np.pi/2)))
mt=[]; mb=[]
for l in open(D + "/mag.csv"):
    v = l.split(",")
    if v[1] == "calibrated":
        b = [float(v[3]), float(v[4]), float(v[5])]
        if abs(b[0])+abs(b[1])+abs(b[2]) > 0: mt.append(float(v[0])); mb.append(b)
mt = np.array(mt); mb = np.array(mb)
# rotation rate at the VIO samples
dots = np.abs(np.sum(q[1:]*q[:-1], 1)).clip(0, 1); rate = 2*np.arccos(dots)/np.diff(ts).clip(1e-3)
def rot(qq, v):
    w = qq[:,0:1]; u = qq[:,1:]
    t = 2*np.cross(u, v); return v + w*t + np.cross(u, t)
def phi_at(d):
    t = mt + d
    i = np.searchsorted(ts, t).clip(1, n-1)
    f = ((t - ts[i-1]) / (ts[i] - ts[i-1])).clip(0, 1)[:, None]
    q0 = q[i-1]; q1 = q[i].copy(); s = np.sign(np.sum(q0*q1, 1))[:, None]; q1 *= s
    qq = q0*(1-f) + q1*f; qq /= np.linalg.norm(qq, axis=1)[:, None]   # nlerp: fine at 15 ms
    ba = rot(qq, mb)
    return np.arctan2(ba[:,1], ba[:,0]), rate[(i-1).clip(0, n-2)]
for lo in (1.0, 2.0, 3.0):
    res = []
    for d in np.arange(-0.15, 0.151, 0.01):
        phi, r = phi_at(d)
        # consecutive-sample change of phi while turning faster than lo rad/s
        dphi = np.angle(np.exp(1j*(phi[1:] - phi[:-1])))
        m = (r[1:] > lo) & (np.diff(mt) < 0.06)
        res.append((d, np.sqrt(np.mean(dphi[m]**2)), m.sum()))
    best = min(res, key=lambda x: x[1])
    print(f"turning > {lo} rad/s: {best[2]} samples; rms change of phi_AR between samples: " +
          " ".join(f"{d*1000:+.0f}ms:{np.degrees(v):.2f}" for d, v, _ in res[::3]) + f"  best {best[0]*1000:+.0f} ms")
