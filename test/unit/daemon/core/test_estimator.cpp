// SPDX-License-Identifier: BSD-3-Clause
// The estimator (core/estimator) on synthetic walks built here from physics: beacons at known
// positions, a phone on a known path, ranges = true distance + the configured antenna bias +
// Gaussian noise from a seeded generator, VIO = the true motion seen from an AR frame rotated by
// a known θ and shrunk by a known scale s (X_BEAC = s R(θ) X_AR + T, paper Eq. 1), and a
// magnetometer reading a known field through the phone's attitude. Every test runs on the
// fixed-point filter (production) and the double reference.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include "core/estimator.hpp"
#include "core/magmap.hpp"

// last: CMocka defines fail() and friends as macros
#include "../../cmocka_shard.hpp"

using namespace lodestone;

namespace
{

constexpr double kDeg = M_PI / 180.0;

double wrap(double a)
{
	return std::remainder(a, 2 * M_PI);
}

// ---- the world ------------------------------------------------------------------------------

struct Truth {
	double x, y, z; ///< phone in F_BEAC [m]
	double yaw;     ///< where its top edge points, F_BEAC [rad]
};

/// A walk around a circle of radius 2 m about (4, 3), 0.6 m/s, the phone held flat (screen up)
/// and pointed where the walker goes, its height swaying a little about 1.3 m.
Truth circle_walk(double t)
{
	const double w = 0.3; // [rad/s]: 0.6 m/s on r = 2 m
	const double a = w * t;
	return {4 + 2 * std::cos(a), 3 + 2 * std::sin(a), 1.3 + 0.03 * std::sin(0.7 * t),
		a + M_PI / 2};
}

/// One AR session: from @c t on, VIO reports positions in a frame whose origin is where the
/// phone was at @c t, rotated by −θ (θ = θ_AR→BEAC) and scaled by 1/s.
struct ArSession {
	double t;
	double theta;
};

struct Scenario {
	std::vector<BeaconPos> beacons = {
		{0, 0.0, 0.0, 2.5}, {1, 8.0, 0.0, 2.3}, {2, 8.0, 6.0, 2.6}, {3, 0.0, 6.0, 2.4}};
	std::function<Truth(double)> path = circle_walk;
	std::vector<ArSession> ar = {{0.0, 0.7}};
	double scale = 1.04;       ///< s: VIO reads 1/s of the true distance
	double t_end = 50;         ///< [s]
	double range_start = 0.0;  ///< first range at this time [s]
	double range_sigma = 0.03; ///< [m]
	double bias = 0.20;        ///< added to every range (the estimator's range_bias_m)
	double vio_hz = 30, mag_hz = 25, range_hz = 10;
	bool mag = false;
	double field_dir = 130 * kDeg; ///< horizontal field direction in F_BEAC (90° from θ)
	double field_ut = 45, field_inclination = 60 * kDeg;
	std::uint64_t noise_seed = 1;
	double pitch = 0; ///< the phone's tilt about its x axis [rad] (0: flat)
	/// VIO's own vertical error [m] at time t, added to every VIO z (none if empty)
	std::function<double(double)> vio_z_drift;
};

enum Kind {
	kVio = 0,
	kMag = 1,
	kRange = 2
};

struct Event {
	double t;
	Kind kind;
	VioInput v{};
	MagInput m{};
	RangeInput r{};
};

const ArSession &session_at(const Scenario &sc, double t)
{
	std::size_t k = 0;
	for (std::size_t i = 0; i < sc.ar.size(); i++) {
		if (sc.ar[i].t <= t) {
			k = i;
		}
	}
	return sc.ar[k];
}

/// Rotation about z as a quaternion (w, x, y, z).
void yaw_quat(double a, double q[4])
{
	q[0] = std::cos(a / 2), q[1] = 0, q[2] = 0, q[3] = std::sin(a / 2);
}

/// The phone's attitude R_AR<-dev: its y axis (top edge) along @p yaw_ar, tilted up about its
/// x axis by @p pitch (0: flat, screen up).
void attitude(double yaw_ar, double q[4], double pitch = 0)
{
	double y[4];
	yaw_quat(yaw_ar - M_PI / 2, y);
	// q = y (cos p/2, sin p/2, 0, 0)
	const double c = std::cos(pitch / 2), sn = std::sin(pitch / 2);
	q[0] = y[0] * c - y[1] * sn;
	q[1] = y[0] * sn + y[1] * c;
	q[2] = y[2] * c + y[3] * sn;
	q[3] = y[3] * c - y[2] * sn;
}

std::vector<Event> make_events(const Scenario &sc)
{
	std::vector<Event> ev;
	std::mt19937_64 rng(sc.noise_seed);
	auto gauss = [&] {
		// Box-Muller from the exactly specified mt19937_64 stream
		const double u1 = (static_cast<double>(rng() >> 11) + 0.5) / 9007199254740992.0;
		const double u2 = static_cast<double>(rng() >> 11) / 9007199254740992.0;
		return std::sqrt(-2 * std::log(u1)) * std::cos(2 * M_PI * u2);
	};
	const int nv = static_cast<int>(sc.t_end * sc.vio_hz);
	for (int i = 0; i <= nv; i++) {
		const double t = i / sc.vio_hz;
		const ArSession &s = session_at(sc, t);
		const Truth p = sc.path(t), o = sc.path(s.t);
		const double dx = p.x - o.x, dy = p.y - o.y, dz = p.z - o.z;
		const double c = std::cos(s.theta), sn = std::sin(s.theta);
		Event e{t, kVio};
		e.v.t = t;
		e.v.px = (c * dx + sn * dy) / sc.scale;
		e.v.py = (-sn * dx + c * dy) / sc.scale;
		e.v.pz = dz / sc.scale + (sc.vio_z_drift ? sc.vio_z_drift(t) : 0.0);
		double q[4];
		attitude(p.yaw - s.theta, q, sc.pitch);
		e.v.qw = q[0], e.v.qx = q[1], e.v.qy = q[2], e.v.qz = q[3];
		ev.push_back(e);
	}
	if (sc.mag) {
		const int nm = static_cast<int>(sc.t_end * sc.mag_hz);
		for (int i = 0; i <= nm; i++) {
			const double t = (i + 0.37) / sc.mag_hz;
			const ArSession &s = session_at(sc, t);
			const Truth p = sc.path(t);
			// B in F_BEAC, then F_AR (rotate by −θ), then the device frame (inverse attitude)
			const double h = sc.field_ut * std::cos(sc.field_inclination);
			const double bz = -sc.field_ut * std::sin(sc.field_inclination);
			const double a = sc.field_dir - s.theta;
			double q[4];
			attitude(p.yaw - s.theta, q, sc.pitch);
			const double bar[3] = {h * std::cos(a), h * std::sin(a), bz};
			double bd[3];
			quat_rotate(q[0], -q[1], -q[2], -q[3], bar, bd);
			Event e{t, kMag};
			e.m.t = t;
			e.m.bx = bd[0], e.m.by = bd[1], e.m.bz = bd[2];
			ev.push_back(e);
		}
	}
	const int nr = static_cast<int>((sc.t_end - sc.range_start) * sc.range_hz);
	for (int i = 0; i <= nr; i++) {
		const double t = sc.range_start + (i + 0.5) / sc.range_hz;
		const BeaconPos &b = sc.beacons[static_cast<std::size_t>(i) % sc.beacons.size()];
		const Truth p = sc.path(t);
		const double d = std::sqrt((p.x - b.x) * (p.x - b.x) + (p.y - b.y) * (p.y - b.y) +
					   (p.z - b.z) * (p.z - b.z));
		Event e{t, kRange};
		e.r.t = t;
		e.r.beacon = b.id;
		e.r.range_m = d + sc.bias + sc.range_sigma * gauss();
		e.r.seq = static_cast<std::uint32_t>(i + 1);
		ev.push_back(e);
	}
	std::stable_sort(ev.begin(), ev.end(), [](const Event &a, const Event &b) {
		return a.t != b.t ? a.t < b.t : a.kind < b.kind;
	});
	return ev;
}

EstimatorConfig config(Scalar scalar, std::uint64_t seed = 3)
{
	EstimatorConfig c;
	c.particles = 4000;
	c.seed = seed;
	c.scalar = scalar;
	return c;
}

void feed(Estimator &est, const Event &e)
{
	switch (e.kind) {
	case kVio:
		est.on_vio(e.v);
		break;
	case kMag:
		est.on_mag(e.m);
		break;
	case kRange:
		est.on_range(e.r);
		break;
	}
}

/// One output row per input: the pose after it.
struct Row {
	double t;
	Kind kind;
	PoseOutput p;
};

std::vector<Row> run(Estimator &est, const std::vector<Event> &ev)
{
	std::vector<Row> rows;
	rows.reserve(ev.size());
	for (const auto &e : ev) {
		feed(est, e);
		rows.push_back({e.t, e.kind, est.pose()});
	}
	return rows;
}

double horiz_err(const Scenario &sc, const Row &r)
{
	const Truth p = sc.path(r.t);
	return std::hypot(r.p.x - p.x, r.p.y - p.y);
}

/// Largest horizontal error and largest |θ error| over the VIO rows in [t0, t1].
struct Errors {
	double xy = 0, z = 0, theta = 0, scale = 0;
	int n = 0;
};
Errors errors(const Scenario &sc, const std::vector<Row> &rows, double t0, double t1)
{
	Errors e;
	for (const auto &r : rows) {
		if (r.kind != kVio || r.t < t0 || r.t > t1) {
			continue;
		}
		const Truth p = sc.path(r.t);
		e.xy = std::fmax(e.xy, std::hypot(r.p.x - p.x, r.p.y - p.y));
		e.z = std::fmax(e.z, std::fabs(r.p.z - p.z));
		e.theta =
			std::fmax(e.theta, std::fabs(wrap(r.p.theta - session_at(sc, r.t).theta)));
		e.scale = std::fmax(e.scale, std::fabs(r.p.scale - sc.scale));
		e.n++;
	}
	return e;
}

const Row &row_at(const std::vector<Row> &rows, double t)
{
	for (const auto &r : rows) {
		if (r.t >= t) {
			return r;
		}
	}
	return rows.back();
}

Scalar scalar_of(void **state)
{
	return *static_cast<Scalar *>(*state);
}

/// The row right after the estimator initialized (its first range).
const Row &first_estimate(const std::vector<Row> &rows)
{
	for (const auto &r : rows) {
		if (r.p.status != PoseStatus::initializing) {
			return r;
		}
	}
	fail_msg("the estimator never initialized");
	return rows.back();
}

/// Mean resultant length of θ from the reported circular σ (σ = sqrt(−2 ln R)).
double resultant(const PoseOutput &p)
{
	return std::exp(-0.5 * p.sigma_theta * p.sigma_theta);
}

/// The statuses a run went through, consecutive repeats collapsed.
std::vector<PoseStatus> status_sequence(const std::vector<Row> &rows)
{
	std::vector<PoseStatus> v;
	for (const auto &r : rows) {
		if (v.empty() || v.back() != r.p.status) {
			v.push_back(r.p.status);
		}
	}
	return v;
}

/// A map of a constant field: direction @p dir everywhere in the rectangle, each finest cell
/// seen 20 times from two headings (full confidence).
MagMap constant_map(double dir, double x0, double x1, double y0, double y1)
{
	MagMap m;
	const double c = m.cell_m();
	for (int ix = 0; x0 + c / 2 + ix * c < x1; ix++) {
		const double x = x0 + c / 2 + ix * c;
		for (int iy = 0; y0 + c / 2 + iy * c < y1; iy++) {
			const double y = y0 + c / 2 + iy * c;
			for (double yaw : {0.3, 0.3 + M_PI}) {
				MagObservation o;
				o.x = x, o.y = y, o.dir_rad = dir, o.device_yaw_rad = yaw;
				o.magnitude_ut = 45, o.weight = 10;
				m.add(o);
			}
		}
	}
	return m;
}

bool same_pose(const PoseOutput &a, const PoseOutput &b)
{
	return a.t == b.t && a.x == b.x && a.y == b.y && a.z == b.z && a.theta == b.theta &&
	       a.tx == b.tx && a.ty == b.ty && a.tz == b.tz && a.scale == b.scale &&
	       a.sigma_xy == b.sigma_xy && a.sigma_z == b.sigma_z &&
	       a.sigma_theta == b.sigma_theta && a.status == b.status && a.range_seq == b.range_seq;
}

} // namespace

// ---- convergence ----------------------------------------------------------------------------

// Bounds: ranges carry σ = 3 cm and the phone is inside the beacons' hull (GDOP ≈ 1), so one
// set of four ranges fixes it to about 3 cm; the filter, which also knows the motion between
// ranges, must do no worse. θ is read off displacements of metres: 3 cm over the 4 m circle is
// under a degree; s likewise to about 1 %.
static void test_converges_to_the_true_position_heading_and_scale(void **state)
{
	Scenario sc;
	Estimator est(config(scalar_of(state)), sc.beacons, nullptr);
	const auto rows = run(est, make_events(sc));
	const Errors e = errors(sc, rows, 20, sc.t_end);
	double sum2 = 0;
	int n = 0;
	for (const auto &r : rows) {
		if (r.kind == kVio && r.t >= 20) {
			const double d = horiz_err(sc, r);
			sum2 += d * d, n++;
		}
	}
	const double rms = std::sqrt(sum2 / n);
	print_message("after 20 s: xy rms %.3f max %.3f m, z %.3f m, θ %.2f°, s %.4f\n", rms, e.xy,
		      e.z, e.theta / kDeg, e.scale);
	assert_true(e.n > 800);
	assert_true(rms < sc.range_sigma);
	assert_true(e.xy < 2 * sc.range_sigma);
	assert_true(e.z < 3 * sc.range_sigma); // beacons nearly coplanar: height is weaker
	assert_true(e.theta < 2 * kDeg);
	assert_true(e.scale < 0.015);
	assert_true(est.status() == PoseStatus::tracking);
	// the output's transform maps the phone's VIO position onto its estimate (Eq. 1:
	// X_BEAC = R(θ) X_AR + T)
	const auto ev = make_events(sc);
	auto last_vio = ev.rbegin();
	while (last_vio->kind != kVio) {
		++last_vio;
	}
	const VioInput &v = last_vio->v;
	const PoseOutput &p = rows.back().p;
	expect_near(std::cos(p.theta) * v.px - std::sin(p.theta) * v.py + p.tx, p.x, 1e-9);
	expect_near(std::sin(p.theta) * v.px + std::cos(p.theta) * v.py + p.ty, p.y, 1e-9);
	expect_near(v.pz + p.tz, p.z, 1e-9);
}

static void test_sigmas_shrink_and_status_goes_initializing_converging_tracking(void **state)
{
	Scenario sc;
	sc.range_start = 1.0;
	Estimator est(config(scalar_of(state)), sc.beacons, nullptr);
	assert_true(est.status() == PoseStatus::initializing);
	const auto rows = run(est, make_events(sc));
	// before the first range: nothing known
	assert_true(rows.front().p.status == PoseStatus::initializing);
	// the first range puts the cloud on a sphere around its beacon: σ_xy is the ring's
	// radius, metres; θ is uniform: R near 0
	const Row &init = first_estimate(rows);
	assert_true(init.kind == kRange);
	assert_true(init.p.status == PoseStatus::converging);
	print_message("at init: σxy %.2f m σθ %.0f°; ", init.p.sigma_xy, init.p.sigma_theta / kDeg);
	assert_true(init.p.sigma_xy > 1.0);
	assert_true(resultant(init.p) < 0.1);
	// then the sigmas shrink: the median over each later stretch is below the one before
	auto median = [&](double t0, double t1, bool theta) {
		std::vector<double> v;
		for (const auto &r : rows) {
			if (r.t >= t0 && r.t < t1) {
				v.push_back(theta ? r.p.sigma_theta : r.p.sigma_xy);
			}
		}
		std::sort(v.begin(), v.end());
		return v[v.size() / 2];
	};
	const double t_init = init.t;
	double prev_xy = init.p.sigma_xy, prev_th = init.p.sigma_theta;
	for (double t1 : {0.5, 2.0, 6.0, 20.0}) {
		const double t0 = t1 / 2;
		const double mxy = median(t_init + t0, t_init + t1, false);
		const double mth = median(t_init + t0, t_init + t1, true);
		print_message("%g-%g s: σxy %.3f σθ %.1f°; ", t0, t1, mxy, mth / kDeg);
		assert_true(mxy < prev_xy && mth < prev_th);
		prev_xy = mxy, prev_th = mth;
	}
	print_message("\n");
	// converged: σ_xy of a few cm, σθ of a few degrees, and honest about the error
	assert_true(prev_xy < 0.1);
	assert_true(prev_th < 6 * kDeg);
	int inside = 0, n = 0;
	for (const auto &r : rows) {
		if (r.kind == kVio && r.t >= 10) {
			n++;
			inside += horiz_err(sc, r) < 3 * r.p.sigma_xy;
		}
	}
	assert_true(inside > 0.95 * n);
	// and about the heading: σθ is the cloud's own circular spread, never exactly zero while
	// the particles differ, and the error is within 3 σθ (the same share as for position)
	int th_inside = 0, th_n = 0;
	double th_min = 1;
	for (const auto &r : rows) {
		if (r.kind == kVio && r.t >= 10) {
			th_n++;
			th_inside += std::fabs(wrap(r.p.theta - session_at(sc, r.t).theta)) <
				     3 * r.p.sigma_theta;
			th_min = std::fmin(th_min, r.p.sigma_theta);
		}
	}
	print_message("θ within 3σθ: %d of %d rows, least σθ %.2f°\n", th_inside, th_n,
		      th_min / kDeg);
	assert_true(th_min > 0);
	assert_true(th_inside > 0.95 * th_n);
	// the status went initializing → converging → tracking, and stayed
	const auto seq = status_sequence(rows);
	assert_int_equal(seq.size(), 3);
	assert_true(seq[0] == PoseStatus::initializing);
	assert_true(seq[1] == PoseStatus::converging);
	assert_true(seq[2] == PoseStatus::tracking);
	// tracking once σ_xy < 0.5 m and σθ < 10° (the configured thresholds)
	for (const auto &r : rows) {
		if (r.p.status == PoseStatus::tracking) {
			assert_true(r.p.sigma_xy < 2 * 0.5 && r.p.sigma_theta < 2 * 10 * kDeg);
		}
	}
}

/// The fit's evidence (EstimatorCounters::range_log_likelihood) points at a recording's range
/// bias: ranges offset by 0.10 m are likeliest when the estimator subtracts 0.10 m, not 0.15 m
/// less or more. A wrong offset moves the phone's height instead, with the beacons 1-1.3 m above
/// it (slam3d scott/0: daemon/core/README.md, "Which range bias the ranges support").
static void test_the_ranges_are_likeliest_under_their_true_bias(void **state)
{
	Scenario sc;
	sc.bias = 0.10;
	sc.t_end = 100;
	const auto ev = make_events(sc);
	double ll[3], z_err[3], top[3], bottom[3];
	std::string note[3];
	const double cand[3] = {-0.05, 0.10, 0.25};
	for (int k = 0; k < 3; k++) {
		EstimatorConfig c = config(scalar_of(state));
		c.range_bias_m = cand[k];
		c.gate_min_m = 100; // every range in the sum, whatever the setting
		Estimator est(c, sc.beacons, nullptr);
		const auto rows = run(est, ev);
		ll[k] = est.counters().range_log_likelihood;
		const EstimatorCounters &cc = est.counters();
		top[k] = static_cast<double>(cc.ranges_height_top) /
			 static_cast<double>(cc.ranges_tracking);
		bottom[k] = static_cast<double>(cc.ranges_height_bottom) /
			    static_cast<double>(cc.ranges_tracking);
		note[k] = height_edge_note(cc, c.height);
		assert_int_equal(est.counters().ranges_applied, est.counters().ranges - 1);
		double dz = 0;
		int n = 0;
		for (const auto &r : rows) {
			if (r.kind == kVio && r.t >= 20) {
				dz += r.p.z - sc.path(r.t).z, n++;
			}
		}
		z_err[k] = dz / n;
		print_message("range_bias_m %.2f (true %.2f): ln-likelihood %.1f over %llu ranges, "
			      "mean z error %+.3f m, at the band's top / bottom %.0f / %.0f%%\n",
			      cand[k], sc.bias, ll[k],
			      static_cast<unsigned long long>(est.counters().ranges_applied),
			      z_err[k], 100 * top[k], 100 * bottom[k]);
	}
	// The true bias explains the ranges best. Subtracting too little, the ranges read long
	// and the cloud lowers the phone by ~0.5 m, which takes up most of the offset (lower, a
	// range sees more of z), so the margin is a few nats; subtracting too much lifts it toward
	// the beacons, where a range sees less of z, until the height band's top stops it, and the
	// margin is hundreds (scott/0's case). A margin of 3 is a Bayes factor over 20: "strong"
	// on Kass and Raftery's scale (JASA 1995, 2 ln B > 6); seeds 1-6 give 5.3-9.0 and 228-234.
	assert_true(ll[1] > ll[0] + 3);
	assert_true(ll[1] > ll[2] + 3);
	// Subtracting too much lifts the phone toward the beacons; too little lowers it.
	assert_true(std::fabs(z_err[1]) < 3 * sc.range_sigma);
	assert_true(z_err[2] > z_err[1] + 0.05);
	assert_true(z_err[0] < z_err[1] - 0.05);
	// And the logs say so where the band holds the phone (height_edge_note): subtracting
	// too much pins it at the band's top for nearly every tracked range. (Lowered, it stops
	// short of the bottom, 0.5 m below it, where a range sees more of z.)
	assert_true(top[1] == 0 && bottom[1] == 0 && note[1].empty());
	assert_true(top[2] > 0.9 && note[2].find("too large") != std::string::npos);
	assert_true(top[0] == 0);
}

// ---- VIO faults -----------------------------------------------------------------------------

/// ARKit's z can climb while the phone does not: on slam3d scott/0 it rises 0.9 m in 4 s
/// (10-14 s) before its tracking goes limited and resets. A hand-held phone stays in the
/// height band, so the estimate must not follow VIO past the band's edge, even where the ranges
/// already hold the cloud against it (a range bias 0.15 m too large: scott/0's case at 0.2 m).
static void test_vio_climbing_does_not_carry_the_phone_out_of_the_height_band(void **state)
{
	for (const double wrong_bias : {0.0, 0.15}) {
		Scenario sc;
		sc.bias = 0.10;
		sc.vio_z_drift = [](double t) { return 0.225 * std::clamp(t - 30, 0.0, 4.0); };
		EstimatorConfig c = config(scalar_of(state));
		c.range_bias_m = sc.bias + wrong_bias;
		const pf::HeightModel &hm = c.height;
		Estimator est(c, sc.beacons, nullptr);
		const auto rows = run(est, make_events(sc));
		double z_max = 0;
		for (const auto &r : rows) {
			if (r.kind == kVio && r.t >= 20) {
				z_max = std::fmax(z_max, r.p.z);
			}
		}
		const Errors before = errors(sc, rows, 20, 30), during = errors(sc, rows, 30, 40);
		print_message(
			"range bias off by %.2f m: highest z %.3f m (the phone at %.2f m, VIO "
			"climbing to %.2f m); z error before / during the climb %.3f / %.3f m, "
			"xy %.3f / %.3f m\n",
			wrong_bias, z_max, sc.path(30).z, sc.path(30).z + sc.vio_z_drift(40),
			before.z, during.z, before.xy, during.xy);
		// The band's top holds: its Gaussian shoulder is 2 cm (edge_sigma_m), and at one σ
		// past it the prior has already cost a particle 40% of its weight. Without the band
		// the estimate would have followed VIO to 2.2 m (the ranges see z weakly where the
		// beacons hang 1-1.3 m above the phone, several metres away).
		assert_true(z_max < hm.max_m + hm.edge_sigma_m);
		// The ranges trade the height's error for a horizontal one: held at the band's top,
		// 0.5 m too high, the phone is 5-10 cm off sideways (seeds 1-6); carried to 1.9 m by
		// VIO, 15 cm.
		assert_true(during.xy < 4 * sc.range_sigma);
	}
}

static void test_vio_relocalization_jump_does_not_teleport_the_cloud(void **state)
{
	Scenario sc;
	auto ev = make_events(sc);
	// at 30 s ARKit relocalizes: every later VIO position is offset by 1.2 m (paper Fig. 2d)
	for (auto &e : ev) {
		if (e.kind == kVio && e.t >= 30) {
			e.v.px += 1.0, e.v.py -= 0.7, e.v.pz += 0.1;
		}
	}
	Estimator est(config(scalar_of(state)), sc.beacons, nullptr);
	const auto rows = run(est, ev);
	assert_int_equal(est.counters().vio_jumps, 1);
	assert_int_equal(est.counters().vio_resets, 0);
	// the estimate neither moves with the jump nor needs to recover from it
	const Errors at = errors(sc, rows, 29.5, 32);
	const Errors after = errors(sc, rows, 32, sc.t_end);
	print_message("around the jump: xy ≤ %.3f m; after: %.3f m, θ %.2f°\n", at.xy, after.xy,
		      after.theta / kDeg);
	assert_true(at.xy < 2 * sc.range_sigma);
	assert_true(after.xy < 2 * sc.range_sigma);
	assert_true(after.theta < 2 * kDeg);
	assert_true(est.status() == PoseStatus::tracking);
}

static void test_vio_tracking_reset_keeps_the_position_and_finds_the_new_heading(void **state)
{
	// At 30 s the AR session restarts: a new F_AR, origin where the phone is, turned 1.7 rad
	// against the old one. The phone, held tilted 40° up, turns on as before.
	Scenario sc;
	sc.t_end = 60;
	sc.pitch = 40 * kDeg;
	const double theta2 = sc.ar[0].theta + 1.7;
	sc.ar.push_back({30.0, theta2});
	const auto ev = make_events(sc);
	{
		// The attitude before the restart and after it, 33 ms apart, give the frames'
		// turn (both are gravity-aligned): θ is carried over, and the phone keeps its
		// status and its heading through the restart.
		Estimator est(config(scalar_of(state)), sc.beacons, nullptr);
		const auto rows = run(est, ev);
		assert_int_equal(est.counters().vio_resets, 1);
		assert_int_equal(est.counters().vio_resets_carried, 1);
		assert_int_equal(est.counters().vio_jumps, 0);
		assert_true(
			input_summary(est.counters())
				.find("jumps 0, AR restarts 1 with the heading carried over 1,") !=
			std::string::npos);
		const Errors before = errors(sc, rows, 25, 29.9), during = errors(sc, rows, 30, 32),
			     after = errors(sc, rows, 40, sc.t_end);
		print_message("carried over: θ error ≤ %.2f° before (25-30 s), %.2f° after (30-32 "
			      "s), xy ≤ %.3f / %.3f m\n",
			      before.theta / kDeg, during.theta / kDeg, before.xy, during.xy);
		for (const auto &r : rows) {
			if (r.t >= 25 && r.t <= 35) {
				assert_true(r.p.status == PoseStatus::tracking);
			}
		}
		// θ against the new frame's from the first row on, within the carried σ (2°)
		// of what it was
		assert_true(during.theta < before.theta + 2 * kDeg);
		assert_true(during.xy < 2 * sc.range_sigma);
		assert_true(after.xy < 2 * sc.range_sigma);
		assert_true(after.theta < 2 * kDeg);
	}
	{
		// VIO's samples stop for a second before the restart: the phone may have turned
		// in between, so θ is unknown again (converging, uniform) and found from the
		// motion.
		std::vector<Event> gap;
		for (const auto &e : ev) {
			if (!(e.kind == kVio && e.t >= 29 && e.t < 30)) {
				gap.push_back(e);
			}
		}
		Estimator est(config(scalar_of(state)), sc.beacons, nullptr);
		const auto rows = run(est, gap);
		assert_int_equal(est.counters().vio_resets, 1);
		assert_int_equal(est.counters().vio_resets_carried, 0);
		assert_true(input_summary(est.counters())
				    .find("AR restarts 1 with the heading carried over 0,") !=
			    std::string::npos);
		const Row &r = row_at(rows, 30.0);
		assert_true(r.p.status == PoseStatus::converging);
		assert_true(resultant(r.p) < 0.1);
		// positions are kept; the estimate lags by the second of motion VIO did not
		// report (0.6 m) and, while θ is rebuilt, a few steps more
		const Errors during = errors(sc, rows, 30, 32);
		const Errors after = errors(sc, rows, 40, sc.t_end);
		print_message("started over: xy ≤ %.3f m (30-32 s), %.3f m and θ %.2f° (40-60 s)\n",
			      during.xy, after.xy, after.theta / kDeg);
		assert_true(during.xy < 0.6 + 0.3);
		assert_true(after.xy < 2 * sc.range_sigma);
		assert_true(after.theta < 2 * kDeg); // against the new θ
		assert_true(est.status() == PoseStatus::tracking);
	}
}

// ---- bad ranges -----------------------------------------------------------------------------

static void test_garbage_ranges_are_counted_and_change_nothing(void **state)
{
	Scenario sc;
	sc.t_end = 30;
	const auto clean = make_events(sc);
	// slam3d's garbage (±6.1e6 m, negatives, beyond the area), NaN and ∞, a range that is
	// below the bias, exactly the limit after the bias, and a beacon nobody deployed
	const double junk[] = {-1.0,      -6.1e6, 6.1e6, std::nan(""), HUGE_VAL,
			       -HUGE_VAL, 0.1,    35.0,  30.2};
	const std::size_t nj = sizeof(junk) / sizeof(junk[0]);
	std::vector<Event> dirty;
	std::size_t bad = 0, unknown = 0;
	for (const auto &e : clean) {
		dirty.push_back(e);
		if (e.kind == kRange && e.r.seq % 5 == 0) {
			Event g = e;
			g.r.range_m = junk[bad % nj];
			g.r.seq = 100000 + e.r.seq;
			dirty.push_back(g);
			bad++;
			Event u = e;
			u.r.beacon = 99;
			u.r.seq = 200000 + e.r.seq;
			dirty.push_back(u);
			unknown++;
		}
	}
	Estimator a(config(scalar_of(state)), sc.beacons, nullptr);
	Estimator b(config(scalar_of(state)), sc.beacons, nullptr);
	const auto ra = run(a, clean);
	const auto rb = run(b, dirty);
	const auto &ca = a.counters(), &cb = b.counters();
	assert_int_equal(cb.ranges_garbage, bad);
	assert_int_equal(cb.ranges_unknown_beacon, unknown);
	assert_int_equal(cb.ranges, ca.ranges + bad + unknown);
	assert_int_equal(cb.ranges_applied, ca.ranges_applied);
	assert_int_equal(ca.ranges_garbage, 0);
	// ... and the session's end says so
	const std::string sum = input_summary(cb);
	print_message("%s\n", sum.c_str());
	assert_true(sum.find("garbage " + std::to_string(bad) + ",") != std::string::npos);
	assert_true(sum.find("unknown beacon " + std::to_string(unknown) + ",") !=
		    std::string::npos);
	assert_true(sum.find("ranges " + std::to_string(cb.ranges) + " (applied " +
			     std::to_string(ca.ranges_applied) + ",") == 0);
	// every pose after a clean input is exactly what the clean run gave
	std::size_t j = 0;
	for (std::size_t i = 0; i < rb.size(); i++) {
		if (dirty[i].kind == kRange && dirty[i].r.seq > 100000) {
			continue;
		}
		assert_true(same_pose(ra[j].p, rb[i].p));
		j++;
	}
	assert_int_equal(j, ra.size());
}

static void test_old_inputs_are_counted_and_skipped(void **state)
{
	Scenario sc;
	sc.t_end = 20;
	const auto clean = make_events(sc);
	std::vector<Event> late;
	std::size_t vio_back = 0, range_back = 0;
	for (const auto &e : clean) {
		late.push_back(e);
		if (e.kind == kVio && e.t > 5 && std::lround(e.t * 30) % 37 == 0) {
			Event o = e; // a VIO sample from 0.2 s ago
			o.v.t = e.t - 0.2;
			late.push_back(o);
			vio_back++;
		}
		if (e.kind == kRange && e.t > 5 && e.r.seq % 7 == 0) {
			Event o = e; // a range that arrives 1.5 s late
			o.r.t = e.t - 1.5;
			o.r.seq = 100000 + e.r.seq;
			late.push_back(o);
			range_back++;
		}
	}
	Estimator a(config(scalar_of(state)), sc.beacons, nullptr);
	Estimator b(config(scalar_of(state)), sc.beacons, nullptr);
	const auto ra = run(a, clean);
	const auto rb = run(b, late);
	assert_int_equal(b.counters().vio_backwards, vio_back);
	assert_int_equal(b.counters().ranges_backwards, range_back);
	assert_true(same_pose(ra.back().p, rb.back().p));
}

static void test_the_outlier_gate_cannot_lock_the_filter_out(void **state)
{
	// Tracking on a 1 m circle in the middle of the room, the phone is moved 3 m along x in
	// half a second and VIO does not see it. From the centre every beacon lies along a
	// diagonal, so every range jumps by about 3 m × 0.8: far outside the gate.
	auto walk = [](double t) {
		Truth p = circle_walk(2 * t);
		p.x = 4 + (p.x - 4) / 2, p.y = 3 + (p.y - 3) / 2;
		return p;
	};
	Scenario sc;
	sc.t_end = 60;
	sc.path = walk;
	auto ev = make_events(sc);
	Scenario moved = sc;
	moved.path = [walk](double t) {
		Truth p = walk(t);
		p.x += 3.0 * (t < 30 ? 0 : (t > 30.5 ? 1 : (t - 30) / 0.5));
		return p;
	};
	const auto truth = make_events(moved);
	for (std::size_t i = 0; i < ev.size(); i++) {
		if (ev[i].kind == kRange) {
			ev[i].r = truth[i].r; // ranges from where the phone really is
		}
	}
	const EstimatorConfig cfg = config(scalar_of(state));
	Estimator est(cfg, sc.beacons, nullptr);
	const auto rows = run(est, ev);
	const auto &c = est.counters();
	const Errors before = errors(moved, rows, 20, 30);
	const Errors after = errors(moved, rows, 45, sc.t_end);
	print_message("gated %llu, gate reopened %llu times, re-initialized %llu; xy %.3f m "
		      "before, %.3f m after 45 s\n",
		      (unsigned long long)c.ranges_gated, (unsigned long long)c.gate_reopens,
		      (unsigned long long)c.reinits, before.xy, after.xy);
	assert_true(before.xy < 2 * sc.range_sigma);
	// the gate held the displaced ranges off for a while (at least one reopening's worth),
	// then reopened, and the filter found the phone again
	assert_true(c.ranges_gated >= static_cast<std::uint64_t>(cfg.gate_reopen));
	assert_true(c.gate_reopens >= 1);
	assert_true(after.xy < 2 * sc.range_sigma);
	assert_true(est.status() == PoseStatus::tracking);
}

static void test_status_goes_lost_when_ranges_stop_agreeing_and_recovers(void **state)
{
	Scenario sc;
	sc.t_end = 70;
	auto ev = make_events(sc);
	// from 30 to 45 s the ranges stop agreeing with any position: multipath garbage that
	// stays inside the plausible 0.5-12 m
	std::mt19937_64 rng(9);
	for (auto &e : ev) {
		if (e.kind == kRange && e.t >= 30 && e.t < 45) {
			e.r.range_m =
				0.5 + 11.5 * static_cast<double>(rng() >> 11) / 9007199254740992.0;
		}
	}
	Estimator est(config(scalar_of(state)), sc.beacons, nullptr);
	const auto rows = run(est, ev);
	bool lost_early = false, lost_in = false;
	for (const auto &r : rows) {
		lost_early = lost_early || (r.t < 30 && r.p.status == PoseStatus::lost);
		lost_in = lost_in || (r.t >= 30 && r.t < 46 && r.p.status == PoseStatus::lost);
	}
	const auto seq = status_sequence(rows);
	assert_true(seq[0] == PoseStatus::initializing && seq[1] == PoseStatus::converging &&
		    seq[2] == PoseStatus::tracking);
	assert_false(lost_early);
	assert_true(lost_in);
	assert_true(est.counters().reinits >= 1);
	// once the ranges agree again it starts over and tracks
	const Errors after = errors(sc, rows, 60, sc.t_end);
	print_message("%zu status changes, %llu re-initializations; xy %.3f m after 60 s\n",
		      seq.size() - 1, (unsigned long long)est.counters().reinits, after.xy);
	assert_true(after.xy < 2 * sc.range_sigma);
	assert_true(est.status() == PoseStatus::tracking);
}

// ---- few beacons ----------------------------------------------------------------------------

static void test_two_beacons_suffice_while_the_phone_moves(void **state)
{
	// Two ranges leave the position on a circle around the beacons' axis; the walk's shape,
	// which VIO knows up to θ and s, picks the point (a mirrored walk cannot be rotated
	// into the real one).
	for (const auto &pair : {std::vector<BeaconPos>{{0, 0.0, 0.0, 2.5}, {2, 8.0, 6.0, 2.6}},
				 std::vector<BeaconPos>{{0, 0.0, 0.0, 2.5}, {1, 8.0, 0.0, 2.3}}}) {
		Scenario sc;
		sc.beacons = pair;
		sc.t_end = 60;
		Estimator est(config(scalar_of(state)), sc.beacons, nullptr);
		const auto rows = run(est, make_events(sc));
		const Errors e = errors(sc, rows, 30, sc.t_end);
		print_message("beacons %u,%u: xy %.3f m θ %.2f° s %.4f after 30 s\n", pair[0].id,
			      pair[1].id, e.xy, e.theta / kDeg, e.scale);
		// half the ranges per beacon pair direction: allow twice the four-beacon bound
		assert_true(e.xy < 4 * sc.range_sigma);
		assert_true(e.theta < 3 * kDeg);
		assert_true(est.status() == PoseStatus::tracking);
	}
}

static void test_one_beacon_never_claims_to_track(void **state)
{
	// One range fixes the distance only: the walk can turn freely about the beacon (with θ),
	// so neither the position nor θ is known, and the estimator must say so.
	Scenario sc;
	sc.beacons = {{0, 0.0, 0.0, 2.5}};
	sc.t_end = 60;
	sc.mag = true;
	Estimator est(config(scalar_of(state)), sc.beacons, nullptr);
	const auto rows = run(est, make_events(sc));
	double min_sxy = 1e9;
	for (const auto &r : rows) {
		assert_true(r.p.status != PoseStatus::tracking);
		if (r.t > 10) {
			min_sxy = std::fmin(min_sxy, r.p.sigma_xy);
		}
	}
	print_message("one beacon: σxy ≥ %.2f m after 10 s\n", min_sxy);
	assert_true(min_sxy > 1.0);
	// an unconverged session contributes nothing to the map
	assert_true(est.take_contributions().empty());
}

// ---- online -----------------------------------------------------------------------------------

static void test_outputs_up_to_t_do_not_depend_on_later_inputs(void **state)
{
	Scenario sc;
	sc.t_end = 40;
	sc.mag = true;
	const auto ev = make_events(sc);
	const double cut = 23.4;
	const auto cfg = config(scalar_of(state), 11);
	Estimator full(cfg, sc.beacons, nullptr);
	const auto rf = run(full, ev);
	// The cut run shares the process with another estimator fed other inputs in between
	// (no state outside the object).
	Scenario other = sc;
	other.noise_seed = 77;
	other.ar[0].theta = -2.0;
	const auto ev2 = make_events(other);
	Estimator cutrun(cfg, sc.beacons, nullptr);
	Estimator noise(config(scalar_of(state), 12), other.beacons, nullptr);
	std::vector<Row> rc;
	for (std::size_t i = 0; i < ev.size() && ev[i].t <= cut; i++) {
		feed(noise, ev2[i]);
		feed(cutrun, ev[i]);
		rc.push_back({ev[i].t, ev[i].kind, cutrun.pose()});
	}
	assert_true(rc.size() > 1000);
	double moved = 0;
	for (std::size_t i = 0; i < rc.size(); i++) {
		if (!same_pose(rc[i].p, rf[i].p)) {
			fail_msg("row %zu (t %.3f) differs", i, rc[i].t);
		}
		moved = std::fmax(moved, std::fabs(rc[i].p.x - rc.back().p.x));
	}
	assert_true(moved > 1.0); // the rows compared are not all alike
}

// ---- the magnetometer and the map -------------------------------------------------------------

static void test_map_concentrates_the_initial_heading_eq4(void **state)
{
	Scenario sc;
	sc.mag = true;
	sc.range_start = 2.0; // magnetometer windows close before the first range
	sc.t_end = 3;
	const auto ev = make_events(sc);
	const EstimatorConfig cfg = config(scalar_of(state));
	// the first range is to beacon 0 at the origin: the cloud starts on a ring of ~7 m
	// around it; the map covers all of it
	const MagMap map = constant_map(sc.field_dir, -12, 20, -12, 18);
	const MagMap elsewhere = constant_map(sc.field_dir, 100, 104, 100, 104);
	auto init_pose = [&](const MagMap *m, bool with_mag) {
		Estimator est(cfg, sc.beacons, m);
		std::vector<Row> rows;
		for (const auto &e : ev) {
			if (e.kind == kMag && !with_mag) {
				continue;
			}
			feed(est, e);
			rows.push_back({e.t, e.kind, est.pose()});
		}
		return first_estimate(rows).p;
	};
	// Eq. 4: θ = M_BEAC(x, y) − M_AR. A share map_uniform_share of the particles is drawn
	// uniformly, the rest from N(θ, σ²) with σ² = the map's σ² (its 2° floor here) + the
	// magnetometer's (4°): R = (1 − share) exp(−σ²/2).
	const PoseOutput with_map = init_pose(&map, true);
	const double sig = std::hypot(2.0, cfg.mag_sigma_deg) * kDeg;
	const double want = (1 - cfg.map_uniform_share) * std::exp(-0.5 * sig * sig);
	print_message("R with map %.3f (want %.3f), θ off by %.2f°; ", resultant(with_map), want,
		      wrap(with_map.theta - sc.ar[0].theta) / kDeg);
	// the statistics read every 4th of 4000 particles: R to about 1/sqrt(1000)
	expect_near(resultant(with_map), want, 0.05);
	expect_near(wrap(with_map.theta - sc.ar[0].theta), 0, 1 * kDeg);
	// no map, a map that does not cover the start, or no magnetometer: uniform θ
	const PoseOutput none = init_pose(nullptr, true);
	const PoseOutput far = init_pose(&elsewhere, true);
	const PoseOutput deaf = init_pose(&map, false);
	print_message("without: %.3f, map elsewhere %.3f, no magnetometer %.3f\n", resultant(none),
		      resultant(far), resultant(deaf));
	assert_true(resultant(none) < 0.1);
	assert_true(resultant(far) < 0.1);
	assert_true(resultant(deaf) < 0.1);
	// A phone in a platform state the map has no calibration of takes another state's
	// residual (the fallback; here exactly its own) and widens the magnetometer's σ by that
	// residual's uncertainty as an angle of the horizontal field: 11.25 µT of the 22.5 µT
	// field (45 µT at 60° inclination) is 0.5 rad more.
	MagMap cal_map = constant_map(sc.field_dir, -12, 20, -12, 18);
	DeviceCalibration cal;
	const double b[3] = {1.0, -2.0, 0.5};
	for (int k = 0; k < 3; k++) {
		cal.platform_bias[k] = 10.0 * (k + 1);
		cal.hard_iron[k] = b[k];
	}
	cal_map.add_calibration(cal);
	auto ev_b = ev;
	for (auto &e : ev_b) {
		if (e.kind == kMag) {
			e.m.bx += b[0], e.m.by += b[1], e.m.bz += b[2];
			for (int k = 0; k < 3; k++) {
				e.m.platform_bias[k] = cal.platform_bias[k] + (k == 0 ? 20.0 : 0.0);
			}
			e.m.has_platform_bias = true;
		}
	}
	auto fallback_pose = [&](double sigma_ut) {
		EstimatorConfig c = cfg;
		c.mag_fallback_sigma_ut = sigma_ut;
		Estimator est(c, sc.beacons, &cal_map);
		std::vector<Row> rows;
		for (const auto &e : ev_b) {
			feed(est, e);
			rows.push_back({e.t, e.kind, est.pose()});
		}
		assert_true(est.counters().mag_map_calibrated_fallback > 0);
		return first_estimate(rows).p;
	};
	const PoseOutput same = fallback_pose(0), wide = fallback_pose(11.25);
	const double sig_w = std::hypot(sig, 0.5);
	const double want_w = (1 - cfg.map_uniform_share) * std::exp(-0.5 * sig_w * sig_w);
	print_message("fallback: R %.3f with no widening (want %.3f), %.3f widened (want %.3f)\n",
		      resultant(same), want, resultant(wide), want_w);
	expect_near(resultant(same), want, 0.05);
	expect_near(resultant(wide), want_w, 0.05);
	expect_near(wrap(wide.theta - sc.ar[0].theta), 0, 3 * kDeg);
}

// Once the ranges have placed the phone (the cloud narrower than map_redraw_sigma_xy), Eq. 4
// again where each particle now is: the headings drawn from N(θ, σ²), σ the map's (its 2°
// floor), with no uniform share, so R = exp(−σ²/2), whatever the shell's draws left. Once
// per initialization, and never where the map does not answer or when turned off.
static void test_the_map_is_read_again_once_the_ranges_place_the_phone(void **state)
{
	Scenario sc;
	sc.mag = true;
	sc.range_start = 2.0;
	sc.t_end = 8;
	const auto ev = make_events(sc);
	const MagMap map = constant_map(sc.field_dir, -12, 20, -12, 18);
	const MagMap elsewhere = constant_map(sc.field_dir, 100, 104, 100, 104);
	// the pose right after the redraw (none: the last), and how many there were
	auto redraw = [&](const MagMap *m, double sigma_xy, PoseOutput &at) {
		EstimatorConfig cfg = config(scalar_of(state));
		cfg.map_redraw_sigma_xy = sigma_xy;
		Estimator est(cfg, sc.beacons, m);
		bool seen = false;
		for (const auto &e : ev) {
			feed(est, e);
			if (!seen && est.counters().heading_redraws > 0) {
				at = est.pose();
				seen = true;
			}
		}
		if (!seen) {
			at = est.pose();
		}
		return est.counters().heading_redraws;
	};
	PoseOutput p;
	const EstimatorConfig d = config(scalar_of(state));
	assert_int_equal(redraw(&map, d.map_redraw_sigma_xy, p), 1);
	const double want = std::exp(-0.5 * (2 * kDeg) * (2 * kDeg));
	print_message("after the redraw: σxy %.2f m, R %.4f (want %.4f), θ off by %.2f°\n",
		      p.sigma_xy, resultant(p), want,
		      wrap(p.theta - session_at(sc, p.t).theta) / kDeg);
	assert_true(p.sigma_xy < d.map_redraw_sigma_xy);
	expect_near(resultant(p), want, 0.01);
	expect_near(wrap(p.theta - session_at(sc, p.t).theta), 0, 1 * kDeg);
	assert_int_equal(redraw(&elsewhere, d.map_redraw_sigma_xy, p), 0);
	assert_int_equal(redraw(&map, 0, p), 0);
}

static void test_only_a_converged_session_contributes_to_the_map(void **state)
{
	Scenario sc;
	sc.mag = true;
	sc.t_end = 40;
	const auto ev = make_events(sc);
	const EstimatorConfig cfg = config(scalar_of(state));
	Estimator est(cfg, sc.beacons, nullptr);
	std::size_t before = 0;
	bool converged_seen = false;
	std::vector<MagObservation> obs;
	for (const auto &e : ev) {
		feed(est, e);
		const PoseOutput p = est.pose();
		const bool converged = p.status == PoseStatus::tracking &&
				       p.sigma_theta <= cfg.contribute_sigma_theta_deg * kDeg &&
				       p.sigma_xy <= cfg.contribute_sigma_xy;
		converged_seen = converged_seen || converged;
		if (e.kind == kMag) {
			auto got = est.take_contributions();
			if (!converged) {
				before += got.size();
			}
			obs.insert(obs.end(), got.begin(), got.end());
		}
	}
	assert_true(converged_seen);
	assert_int_equal(before, 0);
	print_message("%zu contributions\n", obs.size());
	assert_true(obs.size() > 500);
	// The direction error of a contribution is the θ error of the estimate it was rotated with
	// (the magnetometer is exact here, rotated with the attitude at its own time): on average
	// well under a degree, and never beyond the σθ gate contributions pass.
	double mean_err = 0;
	for (const auto &o : obs) {
		mean_err += wrap(o.dir_rad - sc.field_dir) / static_cast<double>(obs.size());
	}
	print_message("mean direction error %.2f°\n", mean_err / kDeg);
	expect_near(mean_err, 0, 1 * kDeg);
	for (const auto &o : obs) {
		// on the walk's circle, the field seen in F_BEAC, the phone's true heading there
		const double r = std::hypot(o.x - 4, o.y - 3);
		expect_near(r, 2.0, 0.1);
		expect_near(wrap(o.dir_rad - sc.field_dir), 0,
			    cfg.contribute_sigma_theta_deg * kDeg);
		expect_near(o.magnitude_ut, sc.field_ut, 1e-6);
		expect_near(o.inclination_rad, sc.field_inclination, 1e-6);
		const double tangent = std::atan2(o.y - 3, o.x - 4) + M_PI / 2;
		expect_near(wrap(o.device_yaw_rad - tangent), 0, 5 * kDeg);
		assert_true(o.weight == 1);
	}
}

static void test_map_contributions_after_an_ar_restart_use_the_new_heading_alone(void **state)
{
	// Contributions are rotated into F_BEAC with θ averaged over recent converged estimates.
	// At an AR restart θ_AR→BEAC changes (here by 1.7 rad): the average must start over, or
	// the old F_AR's θ would bend the new session's observations for tens of seconds.
	Scenario sc;
	sc.mag = true;
	sc.t_end = 70;
	sc.ar.push_back({30.0, sc.ar[0].theta + 1.7});
	const EstimatorConfig cfg = config(scalar_of(state));
	Estimator est(cfg, sc.beacons, nullptr);
	const auto ev = make_events(sc);
	std::size_t late = 0;
	for (const auto &e : ev) {
		feed(est, e);
		if (e.kind != kMag) {
			continue;
		}
		for (const auto &o : est.take_contributions()) {
			// the field seen in F_BEAC is the field, whichever F_AR the phone was in (the
			// old F_AR's θ would put it 1.7 rad off), within the σθ gate contributions pass
			expect_near(wrap(o.dir_rad - sc.field_dir), 0,
				    cfg.contribute_sigma_theta_deg * kDeg);
			late += e.t > 30 ? 1 : 0;
		}
	}
	assert_int_equal(est.counters().vio_resets, 1);
	print_message("%zu contributions after the restart\n", late);
	assert_true(late > 200);
}

static void test_a_maps_device_calibration_applies_to_the_matching_platform_bias(void **state)
{
	// The device reads the field plus a residual hard iron b; the map carries b for the
	// platform calibration state P. A session reporting P has b removed from every sample
	// (its map contributions then see the field's exact magnitude and inclination). A
	// session in another state takes the mean of the map's calibrations in other states
	// (here b alone), unless that fallback is off, or it is a known device and the map's
	// calibration is not its own; with map calibrations off, none.
	Scenario sc;
	sc.mag = true;
	sc.t_end = 40;
	const double b[3] = {2.0, -1.5, 1.0};
	const double P[3] = {-53.0, 26.5, -96.9};
	MagMap map;
	DeviceCalibration cal;
	for (int k = 0; k < 3; k++) {
		cal.platform_bias[k] = P[k];
		cal.hard_iron[k] = b[k];
	}
	map.add_calibration(cal);
	struct Case {
		double offset; // of the session's platform bias from P [µT], per axis
		bool enabled;
		bool fallback;
		const char *device;
		bool corrected;
	};
	for (const Case c :
	     {Case{0.5, true, true, "", true}, Case{4.0, true, false, "", false},
	      Case{4.0, true, true, "", true}, Case{4.0, true, true, "phone-a", false},
	      Case{0.0, false, true, "", false}}) {
		auto ev = make_events(sc);
		std::size_t mags = 0;
		for (auto &e : ev) {
			if (e.kind == kMag) {
				e.m.bx += b[0], e.m.by += b[1], e.m.bz += b[2];
				for (int k = 0; k < 3; k++) {
					e.m.platform_bias[k] = P[k] + c.offset;
				}
				e.m.has_platform_bias = true;
				mags++;
			}
		}
		EstimatorConfig cfg = config(scalar_of(state));
		cfg.mag_map_calibration = c.enabled;
		cfg.mag_calibration_fallback = c.fallback;
		cfg.mag_device = c.device;
		Estimator est(cfg, sc.beacons, &map);
		double worst_mag = 0;
		std::size_t n = 0;
		for (const auto &e : ev) {
			feed(est, e);
			for (const auto &o : est.take_contributions()) {
				worst_mag = std::fmax(worst_mag,
						      std::fabs(o.magnitude_ut - sc.field_ut));
				n++;
			}
		}
		print_message(
			"offset %.1f µT, enabled %d, fallback %d, device '%s': %llu of %zu "
			"corrected "
			"(%llu by the fallback), %zu contributions, worst |B| error %.3f µT\n",
			c.offset, c.enabled, c.fallback, c.device,
			(unsigned long long)est.counters().mag_map_calibrated, mags,
			(unsigned long long)est.counters().mag_map_calibrated_fallback, n,
			worst_mag);
		assert_true(n > 300);
		// the platform bias the session decided on, whatever the map (what lodestoned
		// keys the calibration it fits at the session's end by)
		double pb[3], applied[3];
		assert_true(est.platform_bias(pb));
		est.applied_calibration(applied);
		for (int k = 0; k < 3; k++) {
			assert_true(std::fabs(pb[k] - (P[k] + c.offset)) < 1e-12);
			assert_true(applied[k] == (c.corrected ? b[k] : 0.0));
		}
		// the matching state (offset 0.5 µT per axis, 0.9 µT) is no fallback; 4 µT per
		// axis (6.9 µT) is past mag_calibration_match_ut
		const bool by_fallback = c.corrected && c.offset > 1;
		if (c.corrected) {
			// every sample from the 9th on: the first 9 decide the calibration state
			assert_true(est.counters().mag_map_calibrated + 8 == mags);
			assert_true(worst_mag < 1e-6);
		} else {
			assert_true(est.counters().mag_map_calibrated == 0);
			assert_true(worst_mag > 0.5);
		}
		assert_int_equal(est.counters().mag_map_calibrated_fallback,
				 by_fallback ? mags - 8 : 0);
		assert_int_equal(est.counters().mag_calibration_fallback_of, by_fallback ? 1 : 0);
	}
	// A session that starts without a map decides with the first map that has calibrations,
	// and corrects every sample from then on.
	auto ev = make_events(sc);
	std::size_t mags = 0, after = 0;
	for (auto &e : ev) {
		if (e.kind == kMag) {
			for (int k = 0; k < 3; k++) {
				e.m.platform_bias[k] = P[k];
			}
			e.m.has_platform_bias = true;
			mags++;
			after += e.t >= 20 ? 1 : 0;
		}
	}
	Estimator est(config(scalar_of(state)), sc.beacons, nullptr);
	bool set = false;
	for (const auto &e : ev) {
		if (!set && e.t >= 20) {
			est.set_map(&map);
			set = true;
		}
		feed(est, e);
	}
	assert_true(after > 100 && after < mags);
	assert_int_equal(est.counters().mag_map_calibrated, after);
}

static void test_disturbed_magnetometer_readings_are_rejected(void **state)
{
	const Scenario sc;
	Estimator est(config(scalar_of(state)), sc.beacons, nullptr);
	MagInput m{0.0, 20.0, 10.0, -40.0, true};
	est.on_mag(m); // before any attitude: cannot be rotated into F_AR
	assert_int_equal(est.counters().mag_rejected, 1);
	// a phone lying still, flat
	double q[4];
	attitude(0.0, q);
	double t = 0;
	auto still = [&](double dt) {
		t += dt;
		VioInput v{};
		v.t = t, v.qw = q[0], v.qx = q[1], v.qy = q[2], v.qz = q[3];
		est.on_vio(v);
	};
	still(0), still(0.033);
	auto mag = [&](double bx, double by, double bz, bool cal = true) {
		est.on_mag({t, bx, by, bz, cal});
	};
	mag(20, 10, -40, false); // not calibrated
	mag(0.3, 0.2, -0.5);     // |B| < 1 µT: no field at all (sensor fault)
	mag(0.9, -0.9, -45);     // field within 1.6° of vertical: no horizontal direction
	assert_int_equal(est.counters().mag_rejected, 4);
	mag(20, 10, -40); // a good one
	assert_int_equal(est.counters().mag_rejected, 4);
	// spinning at 6 rad/s, faster than mag_max_rotation_rad_s: the attitude is stale
	for (int k = 1; k <= 3; k++) {
		attitude(0.2 * k, q);
		still(0.033);
	}
	mag(20, 10, -40);
	assert_int_equal(est.counters().mag_rejected, 5);
	attitude(0.6, q);
	still(0.033); // still again
	mag(20, 10, -40);
	assert_int_equal(est.counters().mag_rejected, 5);
	// a steady field for 1 s: its windows are kept; then a disturbance (a motor, a passing
	// lift) that flips the direction between 0° and 120° from sample to sample for 2 s: every
	// window's resultant length is cos 60° = 0.5 < 0.9, and each is dropped
	auto stream = [&](double secs, bool flip) {
		for (int k = 0; k < static_cast<int>(secs / 0.04); k++) {
			t += 0.04;
			still(0);
			const double a = (flip && (k & 1)) ? 120 * kDeg : 0.0;
			mag(22 * std::cos(a), 22 * std::sin(a), -40);
		}
	};
	stream(1.0, false);
	const std::uint64_t w = est.counters().mag_windows_disturbed;
	assert_int_equal(w, 0);
	stream(2.0, true);
	// windows of 0.25 s at 25 Hz close every 8th sample: 50 samples close 6 windows
	assert_true(est.counters().mag_windows_disturbed >= 5);
	assert_int_equal(est.counters().mag_rejected,
			 5); // disturbed samples are not rejected one by one
}

// ---- the two arithmetics ------------------------------------------------------------------------

static Scalar g_fixed = Scalar::fixed, g_double = Scalar::dbl;

// Each test twice, named after its arithmetic; the scalar arrives as the test's state.
#define BOTH(name)                                                 \
	{#name "/fixed", name, nullptr, nullptr, &g_fixed},        \
	{                                                          \
#name "/double", name, nullptr, nullptr, &g_double \
	}

// A phone turning at a constant rate about a tilted axis: the attitude between two VIO samples
// and past the latest one is the rotation at that rate (axis-angle composed exactly), whichever
// sign the quaternions carry; past max_f periods and before q0 it stops.
static void test_attitude_at_a_magnetometer_sample_follows_a_constant_rate_turn(void **state)
{
	(void)state;
	const double axis[3] = {0.36, -0.48, 0.8}; // unit
	const double rate = 4.0;                   // rad/s
	auto at_time = [&](double t, double q[4]) {
		const double h = rate * t / 2;
		// a fixed initial attitude (yaw 0.7) turned by rate·t about axis, in F_AR
		double y[4];
		yaw_quat(0.7, y);
		const double r[4] = {std::cos(h), axis[0] * std::sin(h), axis[1] * std::sin(h),
				     axis[2] * std::sin(h)};
		q[0] = r[0] * y[0] - r[1] * y[1] - r[2] * y[2] - r[3] * y[3];
		q[1] = r[0] * y[1] + r[1] * y[0] + r[2] * y[3] - r[3] * y[2];
		q[2] = r[0] * y[2] - r[1] * y[3] + r[2] * y[0] + r[3] * y[1];
		q[3] = r[0] * y[3] + r[1] * y[2] - r[2] * y[1] + r[3] * y[0];
	};
	const double t0 = 10.000, t1 = 10.016; // a 60 Hz VIO period
	double q0[4], q1[4];
	at_time(t0, q0);
	at_time(t1, q1);
	const double v[3] = {0.3, 0.9, -0.2};
	for (double t : {10.000, 10.004, 10.008, 10.016, 10.024, 10.040, 10.064}) {
		double want[4], got[4], a[3], b[3];
		at_time(t, want);
		attitude_at(q0, t0, q1, t1, t, 3.0, got);
		quat_rotate(want[0], want[1], want[2], want[3], v, a);
		quat_rotate(got[0], got[1], got[2], got[3], v, b);
		for (int k = 0; k < 3; k++) {
			assert_true(std::fabs(a[k] - b[k]) < 1e-9);
		}
		// -q1 is the same attitude
		const double n1[4] = {-q1[0], -q1[1], -q1[2], -q1[3]};
		attitude_at(q0, t0, n1, t1, t, 3.0, got);
		quat_rotate(got[0], got[1], got[2], got[3], v, b);
		for (int k = 0; k < 3; k++) {
			assert_true(std::fabs(a[k] - b[k]) < 1e-9);
		}
	}
	// clamped: 3 periods past t1 at most, and q0 before t0
	double want[4], got[4], a[3], b[3];
	at_time(t1 + 3 * (t1 - t0), want);
	attitude_at(q0, t0, q1, t1, 11.0, 3.0, got);
	quat_rotate(want[0], want[1], want[2], want[3], v, a);
	quat_rotate(got[0], got[1], got[2], got[3], v, b);
	for (int k = 0; k < 3; k++) {
		assert_true(std::fabs(a[k] - b[k]) < 1e-9);
	}
	attitude_at(q0, t0, q1, t1, 9.0, 3.0, got);
	quat_rotate(q0[0], q0[1], q0[2], q0[3], v, a);
	quat_rotate(got[0], got[1], got[2], got[3], v, b);
	for (int k = 0; k < 3; k++) {
		assert_true(std::fabs(a[k] - b[k]) < 1e-9);
	}
	// no time between the two: the latest attitude
	attitude_at(q0, t1, q1, t1, 10.5, 3.0, got);
	for (int k = 0; k < 4; k++) {
		assert_true(got[k] == q1[k]);
	}
}

int main(int argc, char **argv)
{
	const struct CMUnitTest tests[] = {
		BOTH(test_converges_to_the_true_position_heading_and_scale),
		BOTH(test_the_ranges_are_likeliest_under_their_true_bias),
		BOTH(test_sigmas_shrink_and_status_goes_initializing_converging_tracking),
		BOTH(test_vio_climbing_does_not_carry_the_phone_out_of_the_height_band),
		BOTH(test_vio_relocalization_jump_does_not_teleport_the_cloud),
		BOTH(test_vio_tracking_reset_keeps_the_position_and_finds_the_new_heading),
		BOTH(test_garbage_ranges_are_counted_and_change_nothing),
		BOTH(test_old_inputs_are_counted_and_skipped),
		BOTH(test_the_outlier_gate_cannot_lock_the_filter_out),
		BOTH(test_status_goes_lost_when_ranges_stop_agreeing_and_recovers),
		BOTH(test_two_beacons_suffice_while_the_phone_moves),
		BOTH(test_one_beacon_never_claims_to_track),
		BOTH(test_outputs_up_to_t_do_not_depend_on_later_inputs),
		BOTH(test_map_concentrates_the_initial_heading_eq4),
		BOTH(test_the_map_is_read_again_once_the_ranges_place_the_phone),
		BOTH(test_only_a_converged_session_contributes_to_the_map),
		BOTH(test_map_contributions_after_an_ar_restart_use_the_new_heading_alone),
		BOTH(test_a_maps_device_calibration_applies_to_the_matching_platform_bias),
		BOTH(test_disturbed_magnetometer_readings_are_rejected),
		cmocka_unit_test(
			test_attitude_at_a_magnetometer_sample_follows_a_constant_rate_turn),
	};
	return lodestone::test::run_shard("estimator", tests, argc, argv, 2); // BOTH: 2 each
}
