// SPDX-License-Identifier: BSD-3-Clause
//
// Reader for the slam3d recordings of the paper's authors (WiseLabCMU/slam3d sampledata; format
// in ../shared/data/slam3d/README.md): deploy.csv, uwb.csv, vio.csv, mag.csv of one trace
// directory, converted to the estimator's inputs and merged in time order.
//
// Conversions (checked on the data: the accelerometer, rotated this way, points down to 0.06 g):
//   ARKit world is y-up; F_AR here is z-up: (x, y, z) = (c, a, b) of ARKit's (a, b, c).
//   R_world<-camera = Ry(yaw) Rx(pitch) Rz(roll) (ARKit eulerAngles), and the camera frame is
//   the device frame rotated +90° about z, so R_AR<-dev = P Ry Rx Rz Rz(90°), P the axis cycle.
//
// Structural problems (missing columns, text where a number belongs) are InputErrors naming
// file and line. Values the estimator must judge (absurd ranges, time going backwards) pass
// through and are counted there; rows out of time order within a file are counted here.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/estimator.hpp"

namespace lodestone::io
{

struct TraceEvent {
	enum Kind : std::uint8_t {
		vio = 0,
		mag = 1,
		range = 2
	} kind;
	double t;
	std::size_t index; ///< into the matching vector of Trace
};

struct Trace {
	std::string dir;
	std::vector<BeaconPos> beacons;
	std::vector<VioInput> vio;
	std::vector<MagInput> mag;
	std::vector<RangeInput> ranges;
	std::vector<TraceEvent> events;  ///< all inputs in time order (stable: vio, mag, range)
	std::uint64_t unsorted_rows = 0; ///< rows whose time went backwards within their file
	/// mag.csv was there (without it the trace localizes, heading from ranges and motion
	/// alone, but cannot build a map)
	bool has_mag = true;
	double t_first = 0, t_last = 0;
};

/**
 * Read a slam3d trace directory. mag.csv may be missing (Trace::has_mag); the others may not.
 * @throws InputError naming the file and line of the first structural problem, or a missing
 *         file
 */
Trace read_slam3d(const std::string &dir);

/// Beacon id of a uwb.csv host name: first letter − 'a' (aesir → 0, bor → 1, ...).
int slam3d_beacon_id(const std::string &hostname);

/**
 * NLOS hint 0..1 from the DW1000 receive diagnostics a slam3d uwb.csv row carries after the
 * range: columns 6-11 are (unused, RXPACC, FP_AMPL1, FP_AMPL2, FP_AMPL3, CIR_PWR) — identified
 * on the data: with these, first-path power never exceeds total power, and the gap is ~4 dB in
 * the line-of-sight cafe and ~15 dB in the office. Returns < 0 when the row cannot say.
 */
double slam3d_nlos_hint(double unused, double rxpacc, double f1, double f2, double f3, double cir);

/// Quaternion (w, x, y, z) of R_AR<-dev from ARKit's Euler angles (see above). Deterministic.
void slam3d_attitude(double pitch, double yaw, double roll, double q[4]);

} // namespace lodestone::io
