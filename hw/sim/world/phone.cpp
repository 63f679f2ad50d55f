// SPDX-License-Identifier: BSD-3-Clause
#include "phone.hpp"

#include <algorithm>
#include <cmath>

#include "sim_sched.h"

namespace lodestone::world
{

namespace
{

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;
constexpr double kC = 299792458.0 / 1.000293; // [m/s] in air

double uniform(sim_rng *r, double a, double b)
{
	return a + (b - a) * sim_rng_uniform(r);
}

double exponential(sim_rng *r, double mean)
{
	return -mean * std::log(1.0 - sim_rng_uniform(r));
}

// v' = q v q* for a unit quaternion (w, x, y, z)
void rotate(const double q[4], const double v[3], double o[3])
{
	const double tx = 2 * (q[2] * v[2] - q[3] * v[1]);
	const double ty = 2 * (q[3] * v[0] - q[1] * v[2]);
	const double tz = 2 * (q[1] * v[1] - q[2] * v[0]);
	o[0] = v[0] + q[0] * tx + (q[2] * tz - q[3] * ty);
	o[1] = v[1] + q[0] * ty + (q[3] * tx - q[1] * tz);
	o[2] = v[2] + q[0] * tz + (q[1] * ty - q[2] * tx);
}

// Table lookup with linear interpolation, clamped at both ends.
double table(const std::vector<double> &v, double x0, double step, double x)
{
	if (v.empty()) {
		return 0;
	}
	const double f = (x - x0) / step;
	if (f <= 0) {
		return v.front();
	}
	const std::size_t i = static_cast<std::size_t>(f);
	if (i + 1 >= v.size()) {
		return v.back();
	}
	const double a = f - static_cast<double>(i);
	return v[i] + a * (v[i + 1] - v[i]);
}

} // namespace

const SessionTruth &PhoneSession::truth_at(double t) const noexcept
{
	auto it = std::upper_bound(truth.begin(), truth.end(), t,
				   [](double v, const SessionTruth &s) { return v < s.t; });
	return it == truth.begin() ? truth.front() : *(it - 1);
}

PhoneSession make_session(const Scenario &sc, const MagneticField &field, const Trajectory &walk,
			  const PhoneHardware &hw, double t0, double t1, std::uint64_t seed)
{
	PhoneSession ps;
	sim_rng rng;
	sim_rng_seed(&rng, sim_seed_mix(seed, 0x5e55));
	const VioParams &vp = sc.vio;
	ps.theta0 = uniform(&rng, -kPi, kPi);
	ps.scale = std::clamp(vp.scale_mean + vp.scale_sigma * sim_rng_normal(&rng), 0.8, 1.2);
	const double gyro = vp.turn_error * sim_rng_normal(&rng);
	const double sig = vp.drift_deg_sqrt_s * kDeg;
	const double dt = 1.0 / vp.rate_hz;
	double dtheta = 0, next_jump = vp.jumps_per_min > 0
					       ? t0 + exponential(&rng, 60.0 / vp.jumps_per_min)
					       : 1e300;
	// AR session restarts come from a stream of their own, so that a scenario without them
	// draws every other number as before
	sim_rng rrng;
	sim_rng_seed(&rrng, sim_seed_mix(seed, 0x7e57));
	double next_restart = vp.restarts_per_min > 0
				      ? t0 + exponential(&rrng, 60.0 / vp.restarts_per_min)
				      : 1e300;
	double theta_base = ps.theta0, limited_until = t0 + vp.start_limited_s;
	double p[3] = {0, 0, 0};
	TruthSample prev = walk.at(t0);
	const std::size_t n = static_cast<std::size_t>((t1 - t0) / dt) + 1;
	ps.vio.reserve(n);
	ps.truth.reserve(n);
	for (std::size_t k = 0; k < n; k++) {
		const double t = t0 + static_cast<double>(k) * dt;
		const TruthSample tr = walk.at(t);
		if (k > 0) {
			dtheta += sig * std::sqrt(dt) * sim_rng_normal(&rng) +
				  gyro * (tr.yaw - prev.yaw);
			const double th = theta_base + dtheta;
			const double dx = tr.x - prev.x, dy = tr.y - prev.y, dz = tr.z - prev.z;
			const double c = std::cos(th), s = std::sin(th);
			// F_BEAC -> F_AR is R(-θ); VIO reads s of every distance
			p[0] += ps.scale * (c * dx + s * dy);
			p[1] += ps.scale * (-s * dx + c * dy);
			p[2] += ps.scale * dz;
			if (t >= next_jump) {
				const double a = uniform(&rng, -kPi, kPi);
				const double m = uniform(&rng, vp.jump_m_min, vp.jump_m_max);
				p[0] += m * std::cos(a);
				p[1] += m * std::sin(a);
				dtheta += 1.0 * kDeg * sim_rng_normal(&rng);
				ps.jumps++;
				next_jump = t + exponential(&rng, 60.0 / vp.jumps_per_min);
			}
			if (t >= next_restart) {
				// the app's AR session starts over where the phone is: a new F_AR,
				// its origin here and its rotation about z drawn anew, tracking
				// limited again for its first moments; the scale stays (the same
				// phone in the same place)
				theta_base = uniform(&rrng, -kPi, kPi);
				dtheta = 0;
				p[0] = p[1] = p[2] = 0;
				limited_until = t + vp.start_limited_s;
				ps.restarts.push_back(t);
				next_restart = t + exponential(&rrng, 60.0 / vp.restarts_per_min);
			}
		}
		prev = tr;
		const double th = theta_base + dtheta;
		double qb[4], qz[4] = {std::cos(-th / 2), 0, 0, std::sin(-th / 2)}, q[4];
		// what VIO reports: the attitude with a little noise on each angle
		const double an = vp.attitude_deg * kDeg;
		device_attitude(tr.yaw + an * sim_rng_normal(&rng),
				tr.down + an * sim_rng_normal(&rng),
				tr.roll + an * sim_rng_normal(&rng), qb);
		// R_AR<-DEV = Rz(-θ) R_BEAC<-DEV
		q[0] = qz[0] * qb[0] - qz[3] * qb[3];
		q[1] = qz[0] * qb[1] - qz[3] * qb[2];
		q[2] = qz[0] * qb[2] + qz[3] * qb[1];
		q[3] = qz[0] * qb[3] + qz[3] * qb[0];
		VioSample v{t,
			    p[0] + vp.jitter_m * sim_rng_normal(&rng),
			    p[1] + vp.jitter_m * sim_rng_normal(&rng),
			    p[2] + vp.jitter_m * sim_rng_normal(&rng),
			    q[0],
			    q[1],
			    q[2],
			    q[3],
			    t < limited_until};
		ps.vio.push_back(v);
		ps.truth.push_back({t, tr.x, tr.y, tr.z, std::remainder(th, 2 * kPi)});
	}
	// magnetometer, its own clock phase
	const MagParams &mp = sc.mag;
	const double mdt = 1.0 / mp.rate_hz;
	const double cr = std::cos(hw.mag_rotation_rad), sr = std::sin(hw.mag_rotation_rad);
	// sample times accumulate the period, as a sensor clock does
	// NOLINTNEXTLINE(cert-flp30-c,clang-analyzer-security.FloatLoopCounter)
	for (double t = t0 + uniform(&rng, 0, mdt); t <= t1; t += mdt) {
		const TruthSample tr = walk.at(t);
		const Vec3 b = field.at(tr.x, tr.y, tr.z);
		const double bw[3] = {cr * b.x - sr * b.y, sr * b.x + cr * b.y, b.z};
		double q[4], bd[3];
		device_attitude(tr.yaw, tr.down, tr.roll, q);
		q[1] = -q[1], q[2] = -q[2], q[3] = -q[3]; // R_DEV<-BEAC
		rotate(q, bw, bd);
		double bs[3];
		for (int i = 0; i < 3; i++) {
			bs[i] = hw.soft[i][0] * bd[0] + hw.soft[i][1] * bd[1] +
				hw.soft[i][2] * bd[2];
		}
		ps.mag.push_back({t, bs[0] + hw.hard_iron_ut.x + mp.noise_ut * sim_rng_normal(&rng),
				  bs[1] + hw.hard_iron_ut.y + mp.noise_ut * sim_rng_normal(&rng),
				  bs[2] + hw.hard_iron_ut.z + mp.noise_ut * sim_rng_normal(&rng)});
	}
	return ps;
}

double RangeModel::path_loss_db(double d, double extra_db) const noexcept
{
	const double lambda = kC / fc_hz;
	const double dd = d < 0.1 ? 0.1 : d;
	return 20.0 * std::log10(4.0 * kPi * dd / lambda) + extra_db;
}

double RangeModel::offset(double loss_db) const noexcept
{
	return table(offset_m, loss0_db, step_db, loss_db);
}

double RangeModel::stddev(double loss_db) const noexcept
{
	return table(std_m, loss0_db, step_db, loss_db);
}

double RangeModel::loss_prob(double loss_db) const noexcept
{
	return 1.0 / (1.0 + std::exp(-(loss_db - l50_db) / width_db));
}

double nlos_hint_from_gap(double gap_db) noexcept
{
	const double h = (gap_db - 6.0) / 4.0;
	return h < 0 ? 0 : (h > 1 ? 1 : h);
}

Obstruction phone_link(const Site &site, const TruthSample &s, const BeaconSpec &b) noexcept
{
	Obstruction o = site.link({s.x, s.y, s.z}, {b.x, b.y, b.z});
	const UwbParams &u = site.scenario().uwb;
	const double bx = b.x - s.x, by = b.y - s.y, dh = std::hypot(bx, by);
	const double off = std::fabs(std::remainder(std::atan2(by, bx) - s.yaw, 2 * kPi));
	// the torso stands ~0.35 m behind the phone and ~0.4 m above it at the head
	if (dh > 0.35 && off > u.body_angle_deg * kDeg && (b.z - s.z) * 0.35 / dh < 0.4) {
		o.count++;
		o.nlos_mean_m += u.body_nlos_mean_m;
		o.loss_db += u.body_loss_db;
	}
	return o;
}

std::vector<RangeSample> measure_ranges(const Site &site, const Trajectory &walk,
					const RangeModel &model, double t0, double t1,
					std::uint64_t seed)
{
	const Scenario &sc = site.scenario();
	std::vector<RangeSample> out;
	sim_rng rng;
	sim_rng_seed(&rng, sim_seed_mix(seed, 0x0b0b));
	const double period = 1.0 / sc.uwb.rate_hz;
	std::size_t next = sim_rng_u64(&rng) % sc.beacons.size();
	std::uint32_t seq = 0;
	const double s = model.nlos_shape;
	// exchange times accumulate a jittered period, as the tag's schedule does
	// NOLINTBEGIN(cert-flp30-c,clang-analyzer-security.FloatLoopCounter)
	for (double t = t0 + uniform(&rng, 0, period); t <= t1;
	     t += period * (0.9 + 0.2 * sim_rng_uniform(&rng))) {
		// NOLINTEND(cert-flp30-c,clang-analyzer-security.FloatLoopCounter)
		const BeaconSpec &b = sc.beacons[next];
		next = (next + 1) % sc.beacons.size();
		const TruthSample tr = walk.at(t);
		const Obstruction ob = phone_link(site, tr, b);
		const double d =
			std::sqrt((tr.x - b.x) * (tr.x - b.x) + (tr.y - b.y) * (tr.y - b.y) +
				  (tr.z - b.z) * (tr.z - b.z));
		const double loss = model.path_loss_db(d, ob.loss_db);
		if (sim_rng_uniform(&rng) < model.loss_prob(loss)) {
			continue;
		}
		double e = model.offset(loss) + model.stddev(loss) * sim_rng_normal(&rng);
		if (ob.count > 0) {
			e += ob.nlos_mean_m * std::exp(s * sim_rng_normal(&rng) - s * s / 2);
		}
		const double gap = model.fp_gap_los_db + (ob.count > 0 ? model.fp_gap_nlos_db : 0) +
				   model.fp_gap_noise_db * sim_rng_normal(&rng);
		double r = d + e + sc.uwb.bias_m;
		const double g = sim_rng_uniform(&rng);
		if (g < sc.uwb.garbage_prob) {
			// what the recordings show: negative values, ±6.1e6 m, far beyond the floor
			const int kind = static_cast<int>(3 * g / sc.uwb.garbage_prob);
			r = kind == 0 ? -uniform(&rng, 0.1, 2)
				      : (kind == 1 ? 6.1e6 : uniform(&rng, 30, 60));
		}
		// the firmware reports millimetres
		r = std::round(r * 1000.0) / 1000.0;
		out.push_back({t, b.id, r, nlos_hint_from_gap(gap), ++seq, d, ob.count > 0});
	}
	return out;
}

} // namespace lodestone::world
