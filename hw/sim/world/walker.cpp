// SPDX-License-Identifier: BSD-3-Clause
#include "walker.hpp"

#include <algorithm>
#include <cmath>

#include "sim_sched.h"

namespace lodestone::world
{

namespace
{

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;
constexpr double kAccel = 1.2;      // [m/s²] starting and stopping
constexpr double kTurnLag_s = 0.3;  // the phone follows the body's heading with this lag
constexpr double kMaxTurn = 2.5;    // [rad/s] and turns no faster than a brisk about-turn
constexpr double kHandLag_s = 0.25; // smoothing of the hand's random motion

double wrap_pi(double a)
{
	return std::remainder(a, 2 * kPi);
}

// Unit Ornstein-Uhlenbeck step: correlation time tau, stationary std 1.
double ou(double z, double dt, double tau, sim_rng *r)
{
	const double a = std::exp(-dt / tau);
	return a * z + std::sqrt(1 - a * a) * sim_rng_normal(r);
}

double uniform(sim_rng *r, double a, double b)
{
	return a + (b - a) * sim_rng_uniform(r);
}

void quat_mul(const double a[4], const double b[4], double o[4])
{
	o[0] = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3];
	o[1] = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2];
	o[2] = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1];
	o[3] = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0];
}

void axis_quat(int axis, double angle, double q[4])
{
	q[0] = std::cos(angle / 2);
	q[1] = axis == 0 ? std::sin(angle / 2) : 0;
	q[2] = axis == 1 ? std::sin(angle / 2) : 0;
	q[3] = axis == 2 ? std::sin(angle / 2) : 0;
}

} // namespace

void device_attitude(double yaw, double down, double roll, double q[4])
{
	double a[4], b[4], c[4], t[4];
	axis_quat(2, yaw - kPi / 2, a);
	axis_quat(0, kPi / 2 - down, b);
	axis_quat(2, roll, c);
	quat_mul(a, b, t);
	quat_mul(t, c, q);
}

Trajectory::Trajectory(const Site &site, double duration_s, std::uint64_t seed, bool explore)
    : duration_(duration_s)
{
	const Scenario &sc = site.scenario();
	const WalkerParams &wp = sc.walkers;
	sim_rng rng;
	sim_rng_seed(&rng, sim_seed_mix(seed, 0x3a1c));
	const auto &pts = site.points();
	speed_ = uniform(&rng, wp.speed_kmh_min, wp.speed_kmh_max) / 3.6;
	const double height = uniform(&rng, wp.height_m_min, wp.height_m_max);
	const double step_hz = 1.8 * speed_ / 1.25; // cadence grows with pace
	const double dt = 1.0 / kRateHz;

	int cur = sc.idle ? 0 : static_cast<int>(sim_rng_u64(&rng) % pts.size());
	int prev = -1, next = -1;
	double x = pts[static_cast<std::size_t>(cur)].x, y = pts[static_cast<std::size_t>(cur)].y;
	// body heading (unwrapped), the leg being walked, progress along it
	double body = uniform(&rng, -kPi, kPi), phone_yaw = body;
	double leg_len = 0, along = 0, v = 0, lx = 0, ly = 0;
	bool walking = false;
	double stop_end = uniform(&rng, wp.stop_s_min, wp.stop_s_max);
	stops_.push_back({0.0, stop_end, cur});
	// slow random motions of the hand: unit OU processes, each smoothed by a first-order lag
	// so the attitude changes smoothly (a raw OU path has no rate: hands do)
	double z_look = 0, z_down = 0, z_roll = 0, z_sway = 0;
	double o_look = 0, o_down = 0, o_roll = 0, o_sway = 0;
	const double smooth = 1 - std::exp(-dt / kHandLag_s);
	const double look_sigma = wp.look_deg * kDeg;
	const std::size_t n = static_cast<std::size_t>(duration_s * kRateHz) + 2;
	s_.reserve(n);
	std::vector<int> visits(pts.size(), 0);
	visits[static_cast<std::size_t>(cur)]++;
	auto pick_next = [&]() {
		const auto &nb = site.neighbours(cur);
		if (explore) {
			// towards the nearest of the least visited points (breadth first over the
			// walk graph, ties at random): surveying the whole floor
			int least = visits[0];
			for (int n_visits : visits) {
				least = std::min(least, n_visits);
			}
			std::vector<int> parent(pts.size(), -1), queue{cur};
			parent[static_cast<std::size_t>(cur)] = cur;
			int target = -1;
			for (std::size_t q = 0; q < queue.size() && target < 0; q++) {
				const int i = queue[q];
				std::vector<int> order = site.neighbours(i);
				for (std::size_t k = order.size(); k > 1; k--) {
					std::swap(order[k - 1], order[sim_rng_u64(&rng) % k]);
				}
				for (int j : order) {
					if (parent[static_cast<std::size_t>(j)] >= 0) {
						continue;
					}
					parent[static_cast<std::size_t>(j)] = i;
					queue.push_back(j);
					if (visits[static_cast<std::size_t>(j)] == least) {
						target = j;
						break;
					}
				}
			}
			if (target >= 0) {
				while (parent[static_cast<std::size_t>(target)] != cur) {
					target = parent[static_cast<std::size_t>(target)];
				}
				return target;
			}
		}
		int j = nb[sim_rng_u64(&rng) % nb.size()];
		// do not walk straight back unless there is no other way
		for (int tries = 0; tries < 4 && j == prev && nb.size() > 1; tries++) {
			j = nb[sim_rng_u64(&rng) % nb.size()];
		}
		return j;
	};
	next = sc.idle ? cur : pick_next();
	for (std::size_t k = 0; k < n; k++) {
		const double t = static_cast<double>(k) * dt;
		TruthSample s;
		s.t = t;
		if (!walking) {
			// At a stop: turn the body towards the next leg halfway through.
			const auto &pn = pts[static_cast<std::size_t>(next)];
			const auto &pc = pts[static_cast<std::size_t>(cur)];
			const Stop &st = stops_.back();
			if (next != cur && t > 0.5 * (st.t0 + st.t1)) {
				const double want = std::atan2(pn.y - pc.y, pn.x - pc.x);
				body += wrap_pi(want - body);
			}
			if (t >= stop_end && !sc.idle) {
				walking = true;
				lx = pn.x - pc.x, ly = pn.y - pc.y;
				leg_len = std::hypot(lx, ly);
				lx /= leg_len, ly /= leg_len;
				along = 0, v = 0;
				body = body + wrap_pi(std::atan2(ly, lx) - body);
			}
			s.point = walking ? -1 : cur;
		}
		if (walking) {
			// accelerate to pace; brake to stand exactly at the point
			const double left = leg_len - along;
			const double vmax = std::sqrt(2 * kAccel * std::fmax(left, 0.0));
			v = std::fmin(std::fmin(speed_, v + kAccel * dt), vmax);
			along += v * dt;
			const auto &pc = pts[static_cast<std::size_t>(cur)];
			x = pc.x + lx * along, y = pc.y + ly * along;
			if (left < 0.01 || (v < 1e-3 && left < 0.05)) {
				prev = cur;
				cur = next;
				x = pts[static_cast<std::size_t>(cur)].x;
				y = pts[static_cast<std::size_t>(cur)].y;
				walking = false;
				v = 0;
				stop_end = t + uniform(&rng, wp.stop_s_min, wp.stop_s_max);
				stops_.push_back({t, stop_end, cur});
				visits[static_cast<std::size_t>(cur)]++;
				next = pick_next();
				s.point = cur;
			}
		}
		// the phone: lagging the body, looking around more when standing
		const double turn = (body - phone_yaw) * (1 - std::exp(-dt / kTurnLag_s));
		phone_yaw += std::fmax(-kMaxTurn * dt, std::fmin(kMaxTurn * dt, turn));
		o_look = ou(o_look, dt, 1.5, &rng);
		o_down = ou(o_down, dt, 3.0, &rng);
		o_roll = ou(o_roll, dt, 2.0, &rng);
		o_sway = ou(o_sway, dt, 0.8, &rng);
		z_look += smooth * (o_look - z_look);
		z_down += smooth * (o_down - z_down);
		z_roll += smooth * (o_roll - z_roll);
		z_sway += smooth * (o_sway - z_sway);
		const double gait = walking ? 1.0 : 0.0;
		const double phase = 2 * kPi * step_hz * t;
		s.yaw = phone_yaw + (walking ? 5 * kDeg : look_sigma) * z_look +
			gait * 2 * kDeg * std::sin(phase / 2);
		s.down = wp.camera_down_deg * kDeg + 8 * kDeg * z_down;
		s.roll = 3 * kDeg * z_roll;
		// lateral sway at half the step rate, bob at the step rate, a little hand motion
		const double sway = gait * 0.02 * std::sin(phase / 2) + 0.01 * z_sway;
		s.x = x - std::sin(body) * sway;
		s.y = y + std::cos(body) * sway;
		s.z = height + gait * 0.015 * std::sin(phase) + 0.01 * z_down;
		s.speed = v;
		s_.push_back(s);
	}
	if (!stops_.empty() && stops_.back().t1 > duration_s) {
		stops_.back().t1 = duration_s;
	}
}

TruthSample Trajectory::at(double t) const noexcept
{
	const double f = t * kRateHz;
	if (f <= 0) {
		return s_.front();
	}
	const std::size_t i = static_cast<std::size_t>(f);
	if (i + 1 >= s_.size()) {
		return s_.back();
	}
	const double a = f - static_cast<double>(i);
	const TruthSample &p = s_[i], &q = s_[i + 1];
	TruthSample o = a < 0.5 ? p : q;
	o.t = t;
	o.x = p.x + a * (q.x - p.x);
	o.y = p.y + a * (q.y - p.y);
	o.z = p.z + a * (q.z - p.z);
	o.yaw = p.yaw + a * (q.yaw - p.yaw);
	o.down = p.down + a * (q.down - p.down);
	o.roll = p.roll + a * (q.roll - p.roll);
	o.speed = p.speed + a * (q.speed - p.speed);
	return o;
}

} // namespace lodestone::world
