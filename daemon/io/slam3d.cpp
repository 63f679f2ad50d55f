// SPDX-License-Identifier: BSD-3-Clause
#include "io/slam3d.hpp"

#include <algorithm>
#include <filesystem>
#include <fstream>

#include "core/fixed.hpp"
#include "io/error.hpp"

namespace lodestone::io
{
namespace det = fx::det;

namespace
{

struct Lines {
	std::ifstream in;
	std::string path, line;
	std::size_t no = 0;
	std::vector<std::string_view> f;

	explicit Lines(const std::string &p) : in(p), path(p)
	{
		if (!in) {
			throw InputError(p, 0, "cannot open");
		}
	}
	bool next()
	{
		while (std::getline(in, line)) {
			no++;
			if (line.empty() || line == "\r") {
				continue;
			}
			split_csv(line, f);
			return true;
		}
		return false;
	}
	double num(std::size_t i, const char *what)
	{
		double v;
		if (i >= f.size() || !parse_double(f[i], v)) {
			throw InputError(
				path, no,
				std::string("column ") + std::to_string(i + 1) + " (" + what +
					"): not a number: '" +
					(i < f.size() ? std::string(f[i]) : std::string()) + "'");
		}
		return v;
	}
	void need(std::size_t n, const char *what)
	{
		if (f.size() < n) {
			throw InputError(path, no,
					 std::string(what) + ": expected at least " +
						 std::to_string(n) + " columns, found " +
						 std::to_string(f.size()));
		}
	}
};

void quat_mul(const double a[4], const double b[4], double o[4])
{
	const double w = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3];
	const double x = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2];
	const double y = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1];
	const double z = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0];
	o[0] = w, o[1] = x, o[2] = y, o[3] = z;
}

void axis_quat(int axis, double angle, double q[4])
{
	double s = 0, c = 0;
	det::sincos(angle / 2, s, c);
	q[0] = c;
	q[1] = axis == 0 ? s : 0;
	q[2] = axis == 1 ? s : 0;
	q[3] = axis == 2 ? s : 0;
}

} // namespace

int slam3d_beacon_id(const std::string &hostname)
{
	if (hostname.empty() || hostname[0] < 'a' || hostname[0] > 'z') {
		return -1;
	}
	return hostname[0] - 'a';
}

double slam3d_nlos_hint(double, double rxpacc, double f1, double f2, double f3, double cir)
{
	if (!(rxpacc > 0) || !(cir > 0)) {
		return -1;
	}
	const double fpp = f1 * f1 + f2 * f2 + f3 * f3;
	if (!(fpp > 0)) {
		return 1; // no first path at all
	}
	// DW1000 User Manual §4.7: RX = 10 log10(C 2^17 / N²) − A, FP = 10 log10(F²/N²) − A; the
	// constant A cancels in the difference. APS006: < 6 dB likely LOS, > 10 dB likely NLOS.
	const double gap_db = 10.0 * fx::det::log(cir * 131072.0 / fpp) / fx::det::log(10.0);
	const double h = (gap_db - 6.0) / 4.0;
	return h < 0 ? 0 : (h > 1 ? 1 : h);
}

void slam3d_attitude(double pitch, double yaw, double roll, double q[4])
{
	static const double P[4] = {0.5, 0.5, 0.5, 0.5}; // x -> y -> z -> x: ARKit y-up to z-up
	double qy[4], qx[4], qz[4], q90[4], t1[4], t2[4], t3[4];
	axis_quat(1, yaw, qy);
	axis_quat(0, pitch, qx);
	axis_quat(2, roll, qz);
	axis_quat(2, det::kPi / 2, q90);
	quat_mul(P, qy, t1);
	quat_mul(t1, qx, t2);
	quat_mul(t2, qz, t3);
	quat_mul(t3, q90, q);
}

Trace read_slam3d(const std::string &dir)
{
	Trace tr;
	tr.dir = dir;
	{
		Lines l(dir + "/deploy.csv");
		while (l.next()) {
			unsigned long long id;
			l.need(4, "beacon");
			if (!parse_uint(l.f[0], id) || id > 0xFFFFFFFFull) {
				throw InputError(l.path, l.no,
						 "column 1 (beacon id): not an id: '" +
							 std::string(l.f[0]) + "'");
			}
			BeaconPos b{static_cast<std::uint32_t>(id), l.num(1, "x"), l.num(2, "y"),
				    l.num(3, "z")};
			for (const auto &o : tr.beacons) {
				if (o.id == b.id) {
					throw InputError(l.path, l.no,
							 "beacon " + std::string(l.f[0]) +
								 " listed twice");
				}
			}
			tr.beacons.push_back(b);
		}
		if (tr.beacons.empty()) {
			throw InputError(l.path, 0, "no beacons");
		}
	}
	{
		Lines l(dir + "/uwb.csv");
		double last = -1e300;
		while (l.next()) {
			l.need(5, "uwb_range");
			if (l.f[1] != "uwb_range") {
				throw InputError(l.path, l.no,
						 "column 2: expected 'uwb_range', found '" +
							 std::string(l.f[1]) + "'");
			}
			RangeInput r{};
			r.t = l.num(0, "time");
			const int id = slam3d_beacon_id(std::string(l.f[3]));
			if (id < 0) {
				throw InputError(l.path, l.no,
						 "column 4 (hostname): no beacon letter: '" +
							 std::string(l.f[3]) + "'");
			}
			r.beacon = static_cast<std::uint32_t>(id);
			r.range_m = l.num(4, "range");
			if (l.f.size() >= 11) {
				r.nlos = slam3d_nlos_hint(l.num(5, "diag"), l.num(6, "rxpacc"),
							  l.num(7, "fp1"), l.num(8, "fp2"),
							  l.num(9, "fp3"), l.num(10, "cir"));
			}
			r.seq = static_cast<std::uint32_t>(tr.ranges.size() + 1);
			tr.unsorted_rows += r.t < last;
			last = std::max(last, r.t);
			tr.ranges.push_back(r);
		}
	}
	{
		Lines l(dir + "/vio.csv");
		double last = -1e300;
		while (l.next()) {
			l.need(7, "vio");
			if (l.f[1] != "position") {
				throw InputError(l.path, l.no,
						 "expected a 'position' row, found '" +
							 std::string(l.f[1]) + "'");
			}
			const double t = l.num(0, "time");
			const double a = l.num(4, "x"), b = l.num(5, "y"), c = l.num(6, "z");
			unsigned long long trk = 2;
			if (!parse_uint(l.f[3], trk)) {
				throw InputError(l.path, l.no,
						 "column 4 (tracking): not a state: '" +
							 std::string(l.f[3]) + "'");
			}
			const std::size_t pos_line = l.no;
			const std::string pos_time(l.f[0]);
			if (!l.next()) {
				throw InputError(l.path, pos_line,
						 "position row without its orientation row");
			}
			l.need(7, "vio");
			if (l.f[1] != "orientation" || l.num(0, "time") != t) {
				throw InputError(l.path, l.no,
						 "expected the 'orientation' row of time " +
							 pos_time);
			}
			VioInput v{};
			v.t = t;
			v.px = c, v.py = a, v.pz = b;
			double q[4];
			slam3d_attitude(l.num(4, "pitch"), l.num(5, "yaw"), l.num(6, "roll"), q);
			v.qw = q[0], v.qx = q[1], v.qy = q[2], v.qz = q[3];
			v.tracking =
				trk >= 2 ? Tracking::normal
					 : (trk == 1 ? Tracking::limited : Tracking::not_available);
			tr.unsorted_rows += t < last;
			last = std::max(last, t);
			tr.vio.push_back(v);
		}
	}
	// The magnetometer is optional: a trace without it still localizes. Only a file that is
	// not there at all counts as missing; one that is there but cannot be read is an error.
	std::error_code ec;
	tr.has_mag = std::filesystem::symlink_status(dir + "/mag.csv", ec).type() !=
		     std::filesystem::file_type::not_found;
	if (tr.has_mag) {
		Lines l(dir + "/mag.csv");
		double last = -1e300;
		double uncal[3] = {0, 0, 0};
		bool have_uncal = false;
		while (l.next()) {
			l.need(6, "mag");
			if (l.f[1] == "uncalibrated") {
				// the raw field of the same sample (it precedes its calibrated row)
				uncal[0] = l.num(3, "x");
				uncal[1] = l.num(4, "y");
				uncal[2] = l.num(5, "z");
				have_uncal = true;
				continue;
			}
			if (l.f[1] != "calibrated") {
				continue; // heading, heading Comp, acceleration
			}
			MagInput m{};
			m.t = l.num(0, "time");
			m.bx = l.num(3, "x");
			m.by = l.num(4, "y");
			m.bz = l.num(5, "z");
			// all zeros until iOS's calibration settles
			m.calibrated = !(m.bx == 0 && m.by == 0 && m.bz == 0);
			if (have_uncal && m.calibrated) {
				// what iOS's calibration subtracted: identifies the device and its
				// calibration state (for the map's device calibrations)
				m.platform_bias[0] = uncal[0] - m.bx;
				m.platform_bias[1] = uncal[1] - m.by;
				m.platform_bias[2] = uncal[2] - m.bz;
				m.has_platform_bias = true;
			}
			have_uncal = false;
			tr.unsorted_rows += m.t < last;
			last = std::max(last, m.t);
			tr.mag.push_back(m);
		}
	}
	tr.events.reserve(tr.vio.size() + tr.mag.size() + tr.ranges.size());
	for (std::size_t i = 0; i < tr.vio.size(); i++) {
		tr.events.push_back({TraceEvent::vio, tr.vio[i].t, i});
	}
	for (std::size_t i = 0; i < tr.mag.size(); i++) {
		tr.events.push_back({TraceEvent::mag, tr.mag[i].t, i});
	}
	for (std::size_t i = 0; i < tr.ranges.size(); i++) {
		tr.events.push_back({TraceEvent::range, tr.ranges[i].t, i});
	}
	std::stable_sort(tr.events.begin(), tr.events.end(),
			 [](const TraceEvent &a, const TraceEvent &b) {
				 return a.t != b.t ? a.t < b.t : a.kind < b.kind;
			 });
	if (!tr.events.empty()) {
		tr.t_first = tr.events.front().t;
		tr.t_last = tr.events.back().t;
	}
	return tr;
}

} // namespace lodestone::io
