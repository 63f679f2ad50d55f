// SPDX-License-Identifier: BSD-3-Clause
#include "sim/scenario.hpp"

#include <stdexcept>

#include "core/fixed.hpp"

namespace lodestone::sim
{
namespace det = fx::det;

namespace
{

constexpr double kW = 12.0, kH = 8.0; // room [m]
constexpr double kPhoneZ = 1.3;
constexpr double kVioHz = 60, kMagHz = 50, kRangeHz = 50;
constexpr double kRelay = 0.020; // tag -> phone relay [s]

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

double wrap_pi(double a)
{
	while (a > det::kPi) {
		a -= 2 * det::kPi;
	}
	while (a <= -det::kPi) {
		a += 2 * det::kPi;
	}
	return a;
}

} // namespace

const std::vector<ScenarioName> &scenario_names()
{
	static const std::vector<ScenarioName> n = {
		{"room", "12 x 8 m room, 5 beacons, a walker (60 Hz VIO, 50 Hz mag, 50 ranges/s)"},
		{"room-badmag", "room, with a magnetometer that reads the field rotated by 60 deg"},
		{"room-hardiron", "room, one phone whose calibration leaves a hard-iron residual"},
		{"room-magcase", "room-hardiron's phone in a magnetic case: a 26 uT residual"},
		{"room-recalibrated",
		 "room-hardiron's phone after its platform recalibrated: 12 uT of platform bias "
		 "away, most of the residual left"},
		{"room-rearranged", "room, with the field beyond x = 8 m turned by 70 deg"},
		{"idle", "room, the phone standing still in the middle"},
	};
	return n;
}

Scenario::Scenario(const std::string &name, std::uint64_t seed)
    : name_(name), rng_(seed * 0x9E3779B97F4A7C15ull + 17)
{
	bool known = false;
	for (const auto &n : scenario_names()) {
		known = known || name == n.name;
	}
	if (!known) {
		std::string all;
		for (const auto &n : scenario_names()) {
			all += (all.empty() ? "" : ", ") + std::string(n.name);
		}
		throw std::invalid_argument("unknown scenario '" + name + "' (known: " + all + ")");
	}
	beacons_ = {{0, 0.0, 0.0, 2.5},
		    {1, kW, 0.0, 2.5},
		    {2, kW, kH, 2.5},
		    {3, 0.0, kH, 2.5},
		    {4, kW / 2, kH, 2.6}};
	stand_ = name == "idle";
	mag_rot_ = name == "room-badmag" ? 60.0 * det::kPi / 180.0 : 0.0;
	rearranged_ = name == "room-rearranged";
	if (name == "room-hardiron" || name == "room-magcase" || name == "room-recalibrated") {
		// |b| = 2.7 µT, within the 0.5-3 µT of the world model's phones (hw/sim/world); in
		// the case, 26 µT more than the platform calibrated out (a magnetic clasp or mount
		// plate adds tens of µT), as much as the horizontal field. Recalibrated: the
		// platform's new estimate of the phone's offset is 12 µT from the old, and its
		// residual moved by 0.5 µT (the slam3d iPhone's, 55 µT of platform bias and a month
		// apart, kept +2.5 to +3.3 µT along x).
		const bool cased = name == "room-magcase";
		const bool recal = name == "room-recalibrated";
		const double b[3] = {cased ? 20.0 : (recal ? 2.4 : 2.0),
				     cased ? -14.0 : (recal ? -1.2 : -1.5), cased ? 8.0 : 1.0},
			     pb[3] = {recal ? 43.0 : 31.0, -18.0, 24.5};
		for (int k = 0; k < 3; k++) {
			hard_iron_[k] = b[k];
			platform_bias_[k] = pb[k];
		}
		has_platform_bias_ = true;
		wobble_ = true;
	}
	t0_ = 1.7e9 + static_cast<double>(seed % 1000) * 10.0;
	tag_offset_s_ = 3.0 + rng_.uniform() * 100.0;
	theta0_ = rng_.uniform() * 2 * det::kPi - det::kPi;
	x_ = stand_ ? kW / 2 : 1.0 + rng_.uniform() * (kW - 2);
	y_ = stand_ ? kH / 2 : 1.0 + rng_.uniform() * (kH - 2);
	ox_ = x_;
	oy_ = y_;
	wx_ = x_;
	wy_ = y_;
	heading_ = rng_.uniform() * 2 * det::kPi - det::kPi;
}

double Scenario::field_direction(double x, double y) const noexcept
{
	double s1 = 0, c1 = 0, s2 = 0, c2 = 0, s3 = 0, c3 = 0;
	det::sincos(0.9 * x + 0.3, s1, c1);
	det::sincos(0.7 * y, s2, c2);
	det::sincos(1.7 * y + 2.1 * x, s3, c3);
	(void)c1, (void)s2, (void)c3;
	double phi = 0.3 + 0.35 * s1 * c2 + 0.15 * s3;
	if (rearranged_ && x > 7.5) {
		const double blend = x > 8.5 ? 1.0 : (x - 7.5);
		phi += blend * 70.0 * det::kPi / 180.0;
	}
	return phi;
}

void Scenario::step_walker(double dt)
{
	if (stand_) {
		return;
	}
	if (pause_ > 0) {
		pause_ -= dt;
		return;
	}
	const double dx = wx_ - x_, dy = wy_ - y_;
	const double d = det::sqrt(dx * dx + dy * dy);
	if (d < 0.05) {
		pause_ = rng_.uniform() * 2.0;
		wx_ = 1.0 + rng_.uniform() * (kW - 2);
		wy_ = 1.0 + rng_.uniform() * (kH - 2);
		return;
	}
	// turn towards the waypoint at up to 90°/s, walk at 1 m/s
	const double want = det::atan2(dy, dx);
	const double turn = wrap_pi(want - heading_);
	const double max_turn = 1.57 * dt;
	heading_ = wrap_pi(heading_ +
			   (turn > max_turn ? max_turn : (turn < -max_turn ? -max_turn : turn)));
	const double step = d < dt ? d : 1.0 * dt;
	double s = 0, c = 0;
	det::sincos(heading_, s, c);
	x_ += c * step;
	y_ += s * step;
}

void Scenario::device_attitude(double q[4]) const noexcept
{
	// R_BEAC<-DEV = Rz(heading − π/2) Rx(1.2): the top edge (device y) points where the walker
	// goes, tilted up; R_AR<-DEV = Rz(−θ0) R_BEAC<-DEV.
	double a[4], b[4], c[4], t[4];
	axis_quat(2, -theta0_, a);
	axis_quat(2, heading_ - det::kPi / 2, b);
	if (!wobble_) {
		axis_quat(0, 1.2, c);
		quat_mul(a, b, t);
		quat_mul(t, c, q);
		return;
	}
	// room-hardiron: tilt 1.2 ± 0.35 rad over 7 s, then roll (about device y) ± 0.3 rad
	// over 11 s
	double s1 = 0, c1 = 0, s2 = 0, c2 = 0, r[4], u[4];
	det::sincos(2 * det::kPi * t_walk_ / 7.0, s1, c1);
	det::sincos(2 * det::kPi * t_walk_ / 11.0, s2, c2);
	axis_quat(0, 1.2 + 0.35 * s1, c);
	axis_quat(1, 0.3 * s2, r);
	quat_mul(a, b, t);
	quat_mul(t, c, u);
	quat_mul(u, r, q);
}

void Scenario::truth(double &x, double &y, double &theta) const noexcept
{
	x = x_;
	y = y_;
	theta = theta0_;
}

ScenarioEvent Scenario::next()
{
	ScenarioEvent e;
	// the earliest of the three schedules (ranges by send time)
	const double tr = next_range_ + kRelay;
	double t = next_vio_;
	int kind = 0;
	if (next_mag_ < t) {
		t = next_mag_, kind = 1;
	}
	if (tr < t) {
		t = tr, kind = 2;
	}
	const double t_state = kind == 2 ? next_range_ : t;
	if (t_state > t_walk_) {
		step_walker(t_state - t_walk_);
		t_walk_ = t_state;
	}
	e.send_t = t0_ + t;
	switch (kind) {
	case 0: {
		const double dt = 1.0 / kVioHz;
		next_vio_ += dt;
		vio_dx_ += 0.005 * det::sqrt(dt) * rng_.gauss();
		vio_dy_ += 0.005 * det::sqrt(dt) * rng_.gauss();
		double s = 0, c = 0;
		det::sincos(-theta0_, s, c);
		const double rx = x_ - ox_, ry = y_ - oy_;
		e.kind = ScenarioEvent::kVio;
		e.vio.t = t0_ + t;
		e.vio.px = 0.98 * (c * rx - s * ry) + vio_dx_;
		e.vio.py = 0.98 * (s * rx + c * ry) + vio_dy_;
		e.vio.pz = 0.002 * rng_.gauss();
		double q[4];
		device_attitude(q);
		e.vio.qw = q[0], e.vio.qx = q[1], e.vio.qy = q[2], e.vio.qz = q[3];
		e.vio.tracking = Tracking::normal;
		break;
	}
	case 1: {
		next_mag_ += 1.0 / kMagHz;
		double phi = field_direction(x_, y_) + mag_rot_;
		double s = 0, c = 0;
		det::sincos(phi, s, c);
		const double b_beac[3] = {22.0 * c, 22.0 * s, -42.0};
		// F_AR = Rz(−θ0) F_BEAC, then into F_DEV with the inverse attitude
		double q[4];
		device_attitude(q);
		double st = 0, ct = 0;
		det::sincos(-theta0_, st, ct);
		const double b_ar[3] = {ct * b_beac[0] - st * b_beac[1],
					st * b_beac[0] + ct * b_beac[1], b_beac[2]};
		double b_dev[3];
		quat_rotate(q[0], -q[1], -q[2], -q[3], b_ar, b_dev);
		e.kind = ScenarioEvent::kMag;
		e.mag.t = t0_ + t;
		e.mag.bx = b_dev[0] + hard_iron_[0] + 0.3 * rng_.gauss();
		e.mag.by = b_dev[1] + hard_iron_[1] + 0.3 * rng_.gauss();
		e.mag.bz = b_dev[2] + hard_iron_[2] + 0.3 * rng_.gauss();
		e.mag.calibrated = true;
		if (has_platform_bias_) {
			for (int k = 0; k < 3; k++) {
				e.mag.platform_bias[k] = platform_bias_[k];
			}
			e.mag.has_platform_bias = true;
		}
		break;
	}
	default: {
		const double tx = next_range_;
		next_range_ += 1.0 / kRangeHz;
		const BeaconPos &b = beacons_[next_beacon_];
		next_beacon_ = (next_beacon_ + 1) % beacons_.size();
		const double dx = x_ - b.x, dy = y_ - b.y, dz = kPhoneZ - b.z;
		double r = det::sqrt(dx * dx + dy * dy + dz * dz) + 0.20 + 0.04 * rng_.gauss();
		double nlos = 0.05;
		if (b.id == 4 && rng_.uniform() < 0.3) {
			const double g = rng_.gauss();
			r += 0.3 + 0.2 * (g < 0 ? -g : g);
			nlos = 0.6;
		}
		const double u = rng_.uniform();
		if (u < 0.001) {
			r = -1.0;
		} else if (u < 0.002) {
			r = 6.1e6;
		}
		e.kind = ScenarioEvent::kRange;
		e.range.t = t0_ + tx;
		e.range.beacon = b.id;
		e.range.range_m = r;
		e.range.nlos = nlos;
		e.range.seq = ++range_seq_;
		// the tag's clock: its own origin, 20 ppm fast
		const double tag_s = tag_offset_s_ + tx * (1.0 + 20e-6);
		e.tag_time_us = static_cast<std::uint64_t>(tag_s * 1e6);
		break;
	}
	}
	return e;
}

} // namespace lodestone::sim
