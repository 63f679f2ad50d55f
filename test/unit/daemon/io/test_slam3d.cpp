// SPDX-License-Identifier: BSD-3-Clause
// The slam3d trace reader (io/slam3d) on small trace folders the tests write (format:
// ../shared/data/slam3d/README.md). What the reader documents: structural problems are
// InputErrors naming file and line; values the estimator judges (absurd ranges) pass through;
// rows out of time order within a file are counted, and the merged event list is in time order.
#include <cmath>
#include <cstdint>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include <unistd.h>

#include "io/error.hpp"
#include "io/slam3d.hpp"
#include "temp_dir.hpp"

// last: CMocka defines fail() and friends as macros
#include "../../cmocka.hpp"

using namespace lodestone;
using lodestone::test::TempDir;
using lodestone::test::write_text;
using namespace std::string_literals;

namespace
{

// ---- a small valid trace --------------------------------------------------------------------

const char *kDeploy = "0,1.5,2.5,2.4\n"
		      "1,-3.25,0,2.5\n"
		      "3,4,-1.75,2.6\n";

// Diagnostics of a row: unused, RXPACC, FP_AMPL1..3, CIR_PWR, then the rest the reader ignores.
// FP power F² = 3·4000² = 4.8e7; CIR 3000: gap 10 log10(3000 · 2^17 / 4.8e7) = 9.134 dB.
const char *kUwb = "100.10,uwb_range,1,aesir.wv.cc.cmu.edu,2.50\n"
		   "100.20,uwb_range,1,bor.wv.cc.cmu.edu,-6100000.00\n"
		   "100.30,uwb_range,1,day.wv.cc.cmu.edu,3.75,1,100,4000,4000,4000,3000,7,8,9,10,"
		   "11,12,13,0.00001\n"
		   "100.40,uwb_range,2,aesir,31.20\n";

// Positions (a, b, c) in ARKit's y-up world; tracking 2, 2, 1, 0.
const char *kVio = "100.00,position,1,2,0.1,1.2,-0.3\n"
		   "100.00,orientation,1,2,0,0,-1.5707963267948966\n"
		   "100.05,position,1,2,0.2,1.25,-0.35\n"
		   "100.05,orientation,1,2,0.1,0.2,-1.5\n"
		   "100.30,position,1,1,0.3,1.3,-0.4\n"
		   "100.30,orientation,1,1,0,0.5,-1.5\n"
		   "100.45,position,2,0,0.4,1.35,-0.45\n"
		   "100.45,orientation,2,0,0,0.5,-1.5\n";

// Two samples; the first calibrated one is all zeros (calibration not settled yet).
const char *kMag = "100.01,uncalibrated,0,17.1,-17.3,-25.7\n"
		   "100.01,calibrated,0,0.000,0.000,0.000\n"
		   "100.01,heading,0,0.000,0.000,0\n"
		   "100.01,heading Comp,0,0.000,0.000,0.000\n"
		   "100.01,acceleration,0,-0.002,-0.983,-0.171\n"
		   "100.30,uncalibrated,0,17.2,-17.2,-25.8\n"
		   "100.30,calibrated,0,12.5,-20.25,-30.125\n"
		   "100.30,heading,0,120.5,118.25,5\n"
		   "100.30,heading Comp,0,1.0,2.0,3.0\n"
		   "100.30,acceleration,0,-0.001,-0.990,-0.160\n";

struct Files {
	std::string deploy = kDeploy, uwb = kUwb, vio = kVio, mag = kMag;
};

void write_trace(const std::string &dir, const Files &f)
{
	write_text(dir + "/deploy.csv", f.deploy);
	write_text(dir + "/uwb.csv", f.uwb);
	write_text(dir + "/vio.csv", f.vio);
	write_text(dir + "/mag.csv", f.mag);
}

/// read_slam3d(dir) must throw an InputError naming dir/file and @p line, with @p what in it.
void expect_error(const std::string &dir, const Files &f, const char *file, std::size_t line,
		  const char *what)
{
	write_trace(dir, f);
	const std::string path = dir + "/" + file;
	try {
		(void)io::read_slam3d(dir);
	} catch (const io::InputError &e) {
		const std::string msg = e.what();
		const std::string where = path + (line ? ":" + std::to_string(line) : "") + ": ";
		if (e.file() != path || e.line() != line || msg.rfind(where, 0) != 0 ||
		    msg.find(what) == std::string::npos) {
			fail_msg("expected '%s...%s', got '%s'", where.c_str(), what, msg.c_str());
		}
		return;
	}
	fail_msg("read without an error; expected %s:%zu: %s", path.c_str(), line, what);
}

/// @p text with line @p no (1-based) replaced by @p repl.
std::string with_line(const std::string &text, std::size_t no, const std::string &repl)
{
	std::string out;
	std::size_t s = 0, k = 1;
	while (s < text.size()) {
		std::size_t e = text.find('\n', s);
		e = e == std::string::npos ? text.size() : e;
		out += (k == no ? repl : text.substr(s, e - s)) + "\n";
		s = e + 1, k++;
	}
	return out;
}

// ---- the documented conventions, computed independently with rotation matrices --------------

using M3 = double[3][3];

void rot(int axis, double a, M3 r)
{
	const double c = std::cos(a), s = std::sin(a);
	const int i = (axis + 1) % 3, j = (axis + 2) % 3;
	for (int u = 0; u < 3; u++) {
		for (int v = 0; v < 3; v++) {
			r[u][v] = u == v ? 1 : 0;
		}
	}
	r[i][i] = c, r[i][j] = -s, r[j][i] = s, r[j][j] = c;
}

void mul(const M3 a, const M3 b, M3 o)
{
	M3 t;
	for (int u = 0; u < 3; u++) {
		for (int v = 0; v < 3; v++) {
			t[u][v] = a[u][0] * b[0][v] + a[u][1] * b[1][v] + a[u][2] * b[2][v];
		}
	}
	std::memcpy(o, t, sizeof(M3));
}

/// R_AR<-dev from the README: R_world<-camera = Ry(yaw) Rx(pitch) Rz(roll), camera = device
/// rotated +90° about z, and ARKit's (a, b, c) is F_AR's (y, z, x).
void expected_attitude(double pitch, double yaw, double roll, M3 r)
{
	M3 ry, rx, rz, r90;
	rot(1, yaw, ry), rot(0, pitch, rx), rot(2, roll, rz), rot(2, M_PI / 2, r90);
	M3 w;
	mul(ry, rx, w), mul(w, rz, w), mul(w, r90, w);
	// F_AR (x, y, z) = ARKit (c, a, b): row k of the permutation picks ARKit axis perm[k]
	const int perm[3] = {2, 0, 1};
	for (int u = 0; u < 3; u++) {
		for (int v = 0; v < 3; v++) {
			r[u][v] = w[perm[u]][v];
		}
	}
}

void apply(const double q[4], const double v[3], double out[3])
{
	quat_rotate(q[0], q[1], q[2], q[3], v, out);
}

} // namespace

static void test_a_small_trace_parses_into_its_rows(void **)
{
	TempDir d;
	write_trace(d.path(), Files{});
	const io::Trace tr = io::read_slam3d(d.path());
	assert_true(tr.dir == d.path());
	// beacons, in file order
	assert_int_equal(tr.beacons.size(), 3);
	assert_int_equal(tr.beacons[1].id, 1);
	expect_near(tr.beacons[1].x, -3.25, 0);
	expect_near(tr.beacons[1].y, 0, 0);
	expect_near(tr.beacons[1].z, 2.5, 0);
	assert_int_equal(tr.beacons[2].id, 3);

	// ranges: beacon id from the host name's first letter, values as recorded (the garbage
	// one and the out-of-area one included: the estimator judges and counts them), numbered
	assert_int_equal(tr.ranges.size(), 4);
	const std::uint32_t ids[4] = {0, 1, 3, 0};
	const double rs[4] = {2.5, -6100000.0, 3.75, 31.2};
	for (std::size_t i = 0; i < 4; i++) {
		assert_int_equal(tr.ranges[i].beacon, ids[i]);
		expect_near(tr.ranges[i].range_m, rs[i], 0);
		assert_int_equal(tr.ranges[i].seq, i + 1);
	}
	expect_near(tr.ranges[2].t, 100.30, 0);
	// rows without diagnostics carry no NLOS hint; the one with them carries the hint of
	// its first-path / total power gap: 9.134 dB → (9.134 − 6) / 4
	assert_true(tr.ranges[0].nlos < 0);
	const double gap = 10 * std::log10(3000.0 * 131072.0 / (3 * 4000.0 * 4000.0));
	expect_near(tr.ranges[2].nlos, (gap - 6) / 4, 1e-9);

	// VIO: one input per position/orientation pair, ARKit (a, b, c) → F_AR (c, a, b)
	assert_int_equal(tr.vio.size(), 4);
	expect_near(tr.vio[0].t, 100.0, 0);
	expect_near(tr.vio[0].px, -0.3, 0);
	expect_near(tr.vio[0].py, 0.1, 0);
	expect_near(tr.vio[0].pz, 1.2, 0);
	assert_true(tr.vio[0].tracking == Tracking::normal);
	assert_true(tr.vio[2].tracking == Tracking::limited);
	assert_true(tr.vio[3].tracking == Tracking::not_available);
	for (const auto &v : tr.vio) {
		expect_near(v.qw * v.qw + v.qx * v.qx + v.qy * v.qy + v.qz * v.qz, 1, 1e-12);
	}

	// magnetometer: the calibrated rows only; all zeros means not calibrated yet
	assert_int_equal(tr.mag.size(), 2);
	assert_false(tr.mag[0].calibrated);
	assert_true(tr.mag[1].calibrated);
	expect_near(tr.mag[1].bx, 12.5, 0);
	expect_near(tr.mag[1].by, -20.25, 0);
	expect_near(tr.mag[1].bz, -30.125, 0);
	// what iOS's calibration subtracted: the sample's uncalibrated row minus its calibrated
	// one (none while calibration has not settled)
	assert_false(tr.mag[0].has_platform_bias);
	assert_true(tr.mag[1].has_platform_bias);
	expect_near(tr.mag[1].platform_bias[0], 17.2 - 12.5, 1e-12);
	expect_near(tr.mag[1].platform_bias[1], -17.2 + 20.25, 1e-12);
	expect_near(tr.mag[1].platform_bias[2], -25.8 + 30.125, 1e-12);

	// the merged events: every row once, in time order, ties as vio, mag, range
	assert_int_equal(tr.events.size(), 4 + 4 + 2);
	assert_int_equal(tr.unsorted_rows, 0);
	for (std::size_t i = 1; i < tr.events.size(); i++) {
		const auto &a = tr.events[i - 1], &b = tr.events[i];
		assert_true(a.t < b.t || (a.t == b.t && a.kind <= b.kind));
	}
	// at t = 100.30 a VIO pair, a magnetometer sample and a range
	std::vector<io::TraceEvent::Kind> at30;
	for (const auto &e : tr.events) {
		if (e.t == 100.30) {
			at30.push_back(e.kind);
		}
	}
	assert_int_equal(at30.size(), 3);
	assert_true(at30[0] == io::TraceEvent::vio && at30[1] == io::TraceEvent::mag &&
		    at30[2] == io::TraceEvent::range);
	expect_near(tr.t_first, 100.0, 0);
	expect_near(tr.t_last, 100.45, 0);
}

static void test_crlf_line_ends_and_blank_lines_read_the_same(void **)
{
	auto crlf = [](const std::string &s) {
		std::string o;
		for (char c : s) {
			o += c == '\n' ? std::string("\r\n") : std::string(1, c);
		}
		return o;
	};
	TempDir a, b;
	write_trace(a.path(), Files{});
	Files f;
	f.deploy = "\n" + crlf(f.deploy);
	f.uwb = crlf(f.uwb) + "\n\n";
	f.vio = crlf(f.vio);
	f.mag = crlf(f.mag);
	write_trace(b.path(), f);
	const io::Trace x = io::read_slam3d(a.path()), y = io::read_slam3d(b.path());
	assert_int_equal(x.beacons.size(), y.beacons.size());
	assert_int_equal(x.ranges.size(), y.ranges.size());
	assert_int_equal(x.vio.size(), y.vio.size());
	assert_int_equal(x.mag.size(), y.mag.size());
	for (std::size_t i = 0; i < x.ranges.size(); i++) {
		assert_true(x.ranges[i].range_m == y.ranges[i].range_m);
		assert_true(x.ranges[i].nlos == y.ranges[i].nlos);
	}
	for (std::size_t i = 0; i < x.vio.size(); i++) {
		assert_true(x.vio[i].qw == y.vio[i].qw && x.vio[i].pz == y.vio[i].pz);
	}
}

static void test_time_going_backwards_is_counted_and_the_events_are_sorted(void **)
{
	TempDir d;
	Files f;
	// one range row and one magnetometer sample earlier than their predecessors
	f.uwb = with_line(f.uwb, 3, "100.05,uwb_range,1,day,3.75");
	f.mag = with_line(with_line(f.mag, 6, "99.9,uncalibrated,0,1,2,3"), 7,
			  "99.9,calibrated,0,10,20,30");
	// and a VIO pair
	f.vio = with_line(with_line(f.vio, 5, "100.02,position,1,1,0.3,1.3,-0.4"), 6,
			  "100.02,orientation,1,1,0,0.5,-1.5");
	write_trace(d.path(), f);
	const io::Trace tr = io::read_slam3d(d.path());
	assert_int_equal(tr.unsorted_rows, 3);
	// nothing is dropped: the rows are kept and merged in time order
	assert_int_equal(tr.ranges.size(), 4);
	assert_int_equal(tr.vio.size(), 4);
	assert_int_equal(tr.mag.size(), 2);
	assert_int_equal(tr.events.size(), 10);
	for (std::size_t i = 1; i < tr.events.size(); i++) {
		assert_true(tr.events[i - 1].t <= tr.events[i].t);
	}
	expect_near(tr.t_first, 99.9, 0);
	// each event points at the row of its time
	for (const auto &e : tr.events) {
		const double t = e.kind == io::TraceEvent::vio   ? tr.vio[e.index].t
				 : e.kind == io::TraceEvent::mag ? tr.mag[e.index].t
								 : tr.ranges[e.index].t;
		assert_true(t == e.t);
	}
}

static void test_structural_problems_name_file_and_line(void **)
{
	TempDir d;
	const std::string &dir = d.path();
	const Files ok;
	struct Case {
		const char *file;
		std::size_t line;
		std::string Files::*member;
		std::string repl;
		const char *what;
	};
	const Case cases[] = {
		// deploy.csv
		{"deploy.csv", 2, &Files::deploy, "1,-3.25,0",
		 "expected at least 4 columns, found 3"},
		{"deploy.csv", 1, &Files::deploy, "a,1.5,2.5,2.4",
		 "column 1 (beacon id): not an id"},
		{"deploy.csv", 1, &Files::deploy, "-1,1.5,2.5,2.4", "not an id"},
		{"deploy.csv", 3, &Files::deploy, "3,4,-1.75,high",
		 "column 4 (z): not a number: 'high'"},
		{"deploy.csv", 2, &Files::deploy, "1,-3.25,1e999,2.5",
		 "column 3 (y): not a number"},
		{"deploy.csv", 3, &Files::deploy, "0,4,-1.75,2.6", "beacon 0 listed twice"},
		// uwb.csv
		{"uwb.csv", 2, &Files::uwb, "100.20,uwb_range,1,bor",
		 "expected at least 5 columns"},
		{"uwb.csv", 1, &Files::uwb, "100.10,uwb_rng,1,aesir,2.50", "expected 'uwb_range'"},
		{"uwb.csv", 1, &Files::uwb, "1o0.10,uwb_range,1,aesir,2.50", "column 1 (time)"},
		{"uwb.csv", 2, &Files::uwb, "100.20,uwb_range,1,bor,2.5m", "column 5 (range)"},
		{"uwb.csv", 2, &Files::uwb, "100.20,uwb_range,1,bor,nan", "column 5 (range)"},
		{"uwb.csv", 2, &Files::uwb, "100.20,uwb_range,1,bor,2.5\0x"s, "column 5 (range)"},
		{"uwb.csv", 4, &Files::uwb, "100.40,uwb_range,2,Aesir,3", "no beacon letter"},
		{"uwb.csv", 4, &Files::uwb, "100.40,uwb_range,2,,3", "no beacon letter"},
		{"uwb.csv", 3, &Files::uwb, "100.30,uwb_range,1,day,3.75,1,100,40x0,4000,4000,3000",
		 "column 8 (fp1)"},
		// vio.csv
		{"vio.csv", 3, &Files::vio, "100.05,position,1,2,0.2,1.25", "expected at least 7"},
		{"vio.csv", 1, &Files::vio, "100.00,orientation,1,2,0,0,0",
		 "expected a 'position' row"},
		{"vio.csv", 3, &Files::vio, "100.05,position,1,two,0.2,1.25,-0.35",
		 "column 4 (tracking)"},
		{"vio.csv", 5, &Files::vio, "100.30,position,1,1,0.3,1.3,--0.4", "column 7 (z)"},
		{"vio.csv", 4, &Files::vio, "100.06,orientation,1,2,0.1,0.2,-1.5",
		 "expected the 'orientation' row of time 100.05"},
		{"vio.csv", 4, &Files::vio, "100.05,position,1,2,0.1,0.2,-1.5",
		 "expected the 'orientation' row"},
		{"vio.csv", 6, &Files::vio, "100.30,orientation,1,1,0,0.5,inf", "column 7 (roll)"},
		// mag.csv
		{"mag.csv", 7, &Files::mag, "100.30,calibrated,0,12.5,-20.25",
		 "expected at least 6"},
		{"mag.csv", 7, &Files::mag, "100.30,calibrated,0,12.5,-20.25,z", "column 6 (z)"},
		{"mag.csv", 8, &Files::mag, "100.30,heading,0", "expected at least 6"},
	};
	for (const Case &c : cases) {
		Files f;
		f.*c.member = with_line(ok.*c.member, c.line, c.repl);
		expect_error(dir, f, c.file, c.line, c.what);
	}
	// line numbers count blank lines
	Files f;
	f.uwb = "\n\n" + with_line(ok.uwb, 2, "100.20,uwb_range,1,bor,x");
	expect_error(dir, f, "uwb.csv", 4, "column 5 (range)");
	// a position row at the end without its orientation row
	f = Files{};
	f.vio += "100.50,position,2,2,0,0,0\n";
	expect_error(dir, f, "vio.csv", 9, "position row without its orientation row");
	// no beacons at all
	f = Files{};
	f.deploy = "\n";
	expect_error(dir, f, "deploy.csv", 0, "no beacons");
}

static void test_a_missing_file_is_named(void **)
{
	for (const char *file : {"deploy.csv", "uwb.csv", "vio.csv"}) {
		TempDir d;
		write_trace(d.path(), Files{});
		std::remove((d / file).c_str());
		try {
			(void)io::read_slam3d(d.path());
			fail_msg("read without %s", file);
		} catch (const io::InputError &e) {
			assert_true(e.file() == d / file);
			assert_int_equal(e.line(), 0);
			assert_non_null(std::strstr(e.what(), "cannot open"));
		}
	}
}

static void test_a_trace_without_magnetometer_reads_the_rest(void **)
{
	// mag.csv is optional: the positions need only deploy, uwb and vio
	TempDir d;
	write_trace(d.path(), Files{});
	const io::Trace full = io::read_slam3d(d.path());
	assert_true(full.has_mag);
	assert_true(!full.mag.empty());
	std::remove((d / "mag.csv").c_str());
	const io::Trace tr = io::read_slam3d(d.path());
	assert_false(tr.has_mag);
	assert_true(tr.mag.empty());
	assert_int_equal(tr.vio.size(), full.vio.size());
	assert_int_equal(tr.ranges.size(), full.ranges.size());
	assert_int_equal(tr.events.size(), full.vio.size() + full.ranges.size());
	// but one that is there and cannot be read is an error, not a trace without it
	TempDir e;
	write_trace(e.path(), Files{});
	std::remove((e / "mag.csv").c_str());
	assert_int_equal(symlink("no-such-file", (e / "mag.csv").c_str()), 0);
	try {
		(void)io::read_slam3d(e.path());
		fail_msg("read a dangling mag.csv");
	} catch (const io::InputError &x) {
		assert_true(x.file() == e / "mag.csv");
		assert_non_null(std::strstr(x.what(), "cannot open"));
	}
}

static void test_damaged_files_give_input_errors_never_a_crash(void **)
{
	// Every truncation of every file, and random byte damage: the reader either reads the
	// trace or throws an InputError naming the damaged file (run under ASan/UBSan).
	TempDir d;
	std::mt19937_64 rng(42);
	const char junk[] = {',', '\n', '\r', '-', '.', 'e', 'x', '9', '0', '\0', ' ', '\xff'};
	std::size_t reads = 0, errors = 0;
	for (auto member : {&Files::deploy, &Files::uwb, &Files::vio, &Files::mag}) {
		const std::string orig = Files{}.*member;
		std::vector<std::string> variants;
		for (std::size_t n = 0; n < orig.size(); n++) {
			variants.push_back(orig.substr(0, n));
		}
		for (int k = 0; k < 300; k++) {
			std::string s = orig;
			const int hits = 1 + static_cast<int>(rng() % 3);
			for (int h = 0; h < hits; h++) {
				s[rng() % s.size()] = junk[rng() % sizeof(junk)];
			}
			variants.push_back(s);
		}
		for (const auto &v : variants) {
			Files f;
			f.*member = v;
			write_trace(d.path(), f);
			reads++;
			try {
				const io::Trace tr = io::read_slam3d(d.path());
				// what was read is consistent
				assert_int_equal(tr.events.size(),
						 tr.vio.size() + tr.mag.size() + tr.ranges.size());
				assert_false(tr.beacons.empty());
			} catch (const io::InputError &e) {
				errors++;
				assert_true(e.file().rfind(d.path() + "/", 0) == 0);
			}
		}
	}
	// most damage is structural
	assert_true(errors > reads / 4);
}

static void test_attitude_follows_the_documented_arkit_conventions(void **)
{
	std::mt19937_64 rng(5);
	std::uniform_real_distribution<double> u(-M_PI, M_PI);
	for (int k = 0; k < 200; k++) {
		const double pitch = u(rng) / 2, yaw = u(rng), roll = u(rng);
		double q[4];
		io::slam3d_attitude(pitch, yaw, roll, q);
		M3 r;
		expected_attitude(pitch, yaw, roll, r);
		for (int axis = 0; axis < 3; axis++) {
			const double e[3] = {axis == 0 ? 1.0 : 0, axis == 1 ? 1.0 : 0,
					     axis == 2 ? 1.0 : 0};
			double o[3];
			apply(q, e, o);
			for (int i = 0; i < 3; i++) {
				expect_near(o[i], r[i][axis], 1e-12);
			}
		}
	}
}

static void test_attitude_of_an_upright_phone_has_its_top_edge_up_whatever_the_yaw(void **)
{
	// Held upright in portrait (ARKit roll −90°, no pitch): gravity, which the accelerometer
	// reads as −y in the device frame, points down in F_AR; the screen normal is horizontal;
	// and yaw turns the phone about the vertical.
	double prev[3] = {0, 0, 0};
	for (int k = 0; k < 12; k++) {
		const double yaw = -M_PI + k * M_PI / 6;
		double q[4];
		io::slam3d_attitude(0, yaw, -M_PI / 2, q);
		const double down_dev[3] = {0, -1, 0}, screen[3] = {0, 0, 1};
		double g[3], n[3];
		apply(q, down_dev, g);
		apply(q, screen, n);
		expect_near(g[0], 0, 1e-12);
		expect_near(g[1], 0, 1e-12);
		expect_near(g[2], -1, 1e-12);
		expect_near(n[2], 0, 1e-12);
		if (k > 0) {
			// consecutive yaws 30° apart turn the screen normal by 30° about z
			const double turn = std::atan2(prev[0] * n[1] - prev[1] * n[0],
						       prev[0] * n[0] + prev[1] * n[1]);
			expect_near(turn, M_PI / 6, 1e-12);
		}
		std::memcpy(prev, n, sizeof(prev));
	}
	// tilted down by the pitch angle: the accelerometer's gravity leans into the screen by
	// sin(pitch), as the trace's first rows show (pitch −0.157, accel z −0.171 g ≈ −sin 9°)
	double q[4];
	io::slam3d_attitude(-0.157, 0.3, -M_PI / 2, q);
	const double down[3] = {0, 0, -1};
	double dev[3];
	// inverse rotation: conjugate quaternion
	quat_rotate(q[0], -q[1], -q[2], -q[3], down, dev);
	expect_near(dev[2], -std::sin(0.157), 1e-12);
	expect_near(dev[1], -std::cos(0.157), 1e-12);
}

static void test_nlos_hint_follows_the_first_path_power_gap(void **)
{
	// APS006: a gap under 6 dB is line of sight (0), over 10 dB NLOS (1), linear between
	const double f = 5000, fpp = 3 * f * f;
	for (double gap : {0.0, 3.0, 6.0, 7.0, 8.0, 9.5, 10.0, 14.0}) {
		const double cir = fpp * std::pow(10.0, gap / 10) / 131072.0;
		const double want = gap <= 6 ? 0 : (gap >= 10 ? 1 : (gap - 6) / 4);
		expect_near(io::slam3d_nlos_hint(0, 120, f, f, f, cir), want, 1e-9);
	}
	// rows that cannot say
	assert_true(io::slam3d_nlos_hint(0, 0, f, f, f, 1000) < 0);
	assert_true(io::slam3d_nlos_hint(0, 120, f, f, f, 0) < 0);
	// no first path at all: NLOS
	expect_near(io::slam3d_nlos_hint(0, 120, 0, 0, 0, 1000), 1, 0);
}

static void test_beacon_ids_come_from_the_host_names_first_letter(void **)
{
	assert_int_equal(io::slam3d_beacon_id("aesir.wv.cc.cmu.edu"), 0);
	assert_int_equal(io::slam3d_beacon_id("bor"), 1);
	assert_int_equal(io::slam3d_beacon_id("day"), 3);
	assert_int_equal(io::slam3d_beacon_id("loki"), 11);
	assert_int_equal(io::slam3d_beacon_id("zed"), 25);
	assert_int_equal(io::slam3d_beacon_id(""), -1);
	assert_int_equal(io::slam3d_beacon_id("Aesir"), -1);
	assert_int_equal(io::slam3d_beacon_id("1bor"), -1);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_a_small_trace_parses_into_its_rows),
		cmocka_unit_test(test_crlf_line_ends_and_blank_lines_read_the_same),
		cmocka_unit_test(test_time_going_backwards_is_counted_and_the_events_are_sorted),
		cmocka_unit_test(test_structural_problems_name_file_and_line),
		cmocka_unit_test(test_a_missing_file_is_named),
		cmocka_unit_test(test_a_trace_without_magnetometer_reads_the_rest),
		cmocka_unit_test(test_damaged_files_give_input_errors_never_a_crash),
		cmocka_unit_test(test_attitude_follows_the_documented_arkit_conventions),
		cmocka_unit_test(
			test_attitude_of_an_upright_phone_has_its_top_edge_up_whatever_the_yaw),
		cmocka_unit_test(test_nlos_hint_follows_the_first_path_power_gap),
		cmocka_unit_test(test_beacon_ids_come_from_the_host_names_first_letter),
	};
	return cmocka_run_group_tests(tests, nullptr, nullptr);
}
