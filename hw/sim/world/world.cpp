// SPDX-License-Identifier: BSD-3-Clause
#include "world.hpp"

#include <algorithm>
#include <cmath>

#include "sim_sched.h"

namespace lodestone::world
{

namespace
{

constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;

double uniform(sim_rng *r, double a, double b)
{
	return a + (b - a) * sim_rng_uniform(r);
}

MagneticField build_field(const Scenario &sc, const Site &site, std::uint64_t seed)
{
	std::vector<Dipole> dipoles = sc.dipoles;
	std::vector<Rod> rods = sc.rods;
	sim_rng rng;
	sim_rng_seed(&rng, sim_seed_mix(seed, 0xf1e1d));
	for (const auto &rs : sc.random) {
		for (int i = 0; i < rs.count; i++) {
			// Furniture and structure stand off the aisles: a source is placed where it
			// keeps clear_m from every leg of the walk graph (and left out where none is found).
			double x = 0, y = 0;
			bool clear = false;
			for (int tries = 0; tries < 64 && !clear; tries++) {
				x = uniform(&rng, sc.x0 - rs.margin_m, sc.x1 + rs.margin_m);
				y = uniform(&rng, sc.y0 - rs.margin_m, sc.y1 + rs.margin_m);
				clear = site.distance_to_paths(x, y) >= rs.clear_m;
			}
			const double m = uniform(&rng, rs.strength_min, rs.strength_max);
			if (!clear) {
				continue;
			}
			const double az = uniform(&rng, -kPi, kPi);
			if (rs.kind == RandomSources::rods) {
				rods.push_back({x, y, rs.z0, rs.z1, m * std::cos(az),
						m * std::sin(az), 0.15, rs.group});
			} else {
				const double cz = uniform(&rng, -1, 1), sz = std::sqrt(1 - cz * cz);
				dipoles.push_back({x, y, uniform(&rng, rs.z0, rs.z1),
						   m * sz * std::cos(az), m * sz * std::sin(az),
						   m * cz, rs.group});
			}
		}
	}
	return MagneticField(sc.earth, std::move(dipoles), std::move(rods));
}

} // namespace

double percentile(std::vector<double> v, double p)
{
	if (v.empty()) {
		return 0;
	}
	std::sort(v.begin(), v.end());
	const double f = p * static_cast<double>(v.size() - 1);
	const std::size_t i = static_cast<std::size_t>(f);
	const double a = f - static_cast<double>(i);
	return i + 1 < v.size() ? v[i] + a * (v[i + 1] - v[i]) : v[i];
}

World::World(const Scenario &sc, std::uint64_t seed)
    : sc_(sc), site_(sc_), field_(build_field(sc_, site_, seed)), model_(RangeModel::fitted()),
      seed_(seed)
{
}

void World::rearrange(std::uint64_t visit)
{
	sim_rng rng;
	sim_rng_seed(&rng, sim_seed_mix(seed_, 5000 + visit));
	for (const auto &mv : sc_.movable) {
		// a moved chair still keeps off the aisles as far as its kind was placed
		double clear = 0;
		for (const auto &rs : sc_.random) {
			if (rs.group == mv.group) {
				clear = std::max(clear, rs.clear_m);
			}
		}
		field_.jitter_group(
			mv.group, [&](double x, double y, double &dx, double &dy, double &turn) {
				dx = dy = 0;
				for (int tries = 0; tries < 8; tries++) {
					const double a = uniform(&rng, -kPi, kPi);
					const double m = mv.max_m * sim_rng_uniform(&rng);
					if (site_.distance_to_paths(x + m * std::cos(a),
								    y + m * std::sin(a)) >= clear) {
						dx = m * std::cos(a), dy = m * std::sin(a);
						break;
					}
				}
				turn = uniform(&rng, -1, 1) * mv.turn_deg * kDeg;
			});
	}
}

Trajectory World::walk(int k, double duration_s, bool explore) const
{
	return Trajectory(site_, duration_s,
			  sim_seed_mix(seed_, 1000 + static_cast<std::uint64_t>(k)), explore);
}

PhoneHardware World::phone(int k) const
{
	sim_rng rng;
	sim_rng_seed(&rng, sim_seed_mix(seed_, 2000 + static_cast<std::uint64_t>(k)));
	const double m = uniform(&rng, sc_.mag.hard_iron_ut_min, sc_.mag.hard_iron_ut_max);
	const double az = uniform(&rng, -kPi, kPi), cz = uniform(&rng, -1, 1);
	const double sz = std::sqrt(1 - cz * cz);
	PhoneHardware h;
	h.hard_iron_ut = {m * sz * std::cos(az), m * sz * std::sin(az), m * cz};
	// soft iron: I + E, E symmetric with entries of std soft_iron
	for (int i = 0; i < 3; i++) {
		for (int j = i; j < 3; j++) {
			const double e = sc_.mag.soft_iron * sim_rng_normal(&rng);
			h.soft[i][j] = (i == j ? 1.0 : 0.0) + e;
			h.soft[j][i] = h.soft[i][j];
		}
	}
	h.mag_rotation_rad = sc_.mag_rotation_deg * kDeg;
	// the platform's offset estimate: tens of µT in any direction (drawn last, so the
	// residuals above are what they were before it existed)
	const double pm = uniform(&rng, 20, 60), paz = uniform(&rng, -kPi, kPi),
		     pcz = uniform(&rng, -1, 1), psz = std::sqrt(1 - pcz * pcz);
	h.platform_bias_ut = {pm * psz * std::cos(paz), pm * psz * std::sin(paz), pm * pcz};
	return h;
}

PhoneSession World::session(int k, const Trajectory &walk, double t0, double t1,
			    std::uint64_t session) const
{
	return make_session(
		sc_, field_, walk, phone(k), t0, t1,
		sim_seed_mix(seed_, 3000 + 1000 * session + static_cast<std::uint64_t>(k)));
}

std::vector<RangeSample> World::ranges(int k, const Trajectory &walk, double t0, double t1) const
{
	return measure_ranges(site_, walk, model_, t0, t1,
			      sim_seed_mix(seed_, 4000 + static_cast<std::uint64_t>(k)));
}

const std::vector<double> &variation_distances()
{
	static const std::vector<double> d = {0.1, 0.3, 0.5, 1, 1.5, 2, 3, 4, 5, 6, 8, 10, 12};
	return d;
}

double FieldVariation::at(double d, bool p95) const
{
	const auto &v = p95 ? p95_deg : p50_deg;
	for (std::size_t i = 0; i + 1 < dist_m.size(); i++) {
		if (d <= dist_m[i + 1]) {
			const double a = (d - dist_m[i]) / (dist_m[i + 1] - dist_m[i]);
			return v[i] + std::clamp(a, 0.0, 1.0) * (v[i + 1] - v[i]);
		}
	}
	return v.empty() ? 0 : v.back();
}

FieldVariation field_variation(const Site &site, const MagneticField &field, double z,
			       std::uint64_t seed, int pairs)
{
	FieldVariation fv;
	sim_rng rng;
	sim_rng_seed(&rng, sim_seed_mix(seed, 0x7a7a));
	// the legs of the walk graph
	struct Leg {
		Point2 a, b;
	};
	std::vector<Leg> legs;
	const auto &pts = site.points();
	for (std::size_t i = 0; i < pts.size(); i++) {
		for (int j : site.neighbours(static_cast<int>(i))) {
			if (static_cast<std::size_t>(j) > i) {
				legs.push_back({pts[i], pts[static_cast<std::size_t>(j)]});
			}
		}
	}
	auto on_leg = [&]() {
		const Leg &l = legs[sim_rng_u64(&rng) % legs.size()];
		const double u = sim_rng_uniform(&rng);
		return Point2{l.a.x + u * (l.b.x - l.a.x), l.a.y + u * (l.b.y - l.a.y)};
	};
	for (double d : variation_distances()) {
		std::vector<double> diffs;
		diffs.reserve(static_cast<std::size_t>(pairs));
		for (int k = 0; k < pairs * 4 && static_cast<int>(diffs.size()) < pairs; k++) {
			const Point2 a = on_leg();
			const double az = uniform(&rng, -kPi, kPi);
			const double bx = a.x + d * std::cos(az), by = a.y + d * std::sin(az);
			if (!site.on_floor(bx, by) || site.distance_to_paths(bx, by) > 0.5) {
				continue;
			}
			const double da = field.direction(a.x, a.y, z),
				     db = field.direction(bx, by, z);
			diffs.push_back(std::fabs(std::remainder(da - db, 2 * kPi)) / kDeg);
		}
		fv.dist_m.push_back(d);
		fv.p50_deg.push_back(percentile(diffs, 0.50));
		fv.p95_deg.push_back(percentile(diffs, 0.95));
		fv.samples.push_back(std::move(diffs));
	}
	std::vector<double> zdev;
	for (int k = 0; k < pairs / 4; k++) {
		const Point2 a = on_leg();
		double c = 0, s = 0, dir[12];
		for (int i = 0; i < 12; i++) {
			dir[i] = field.direction(a.x, a.y, 0.7 + 0.1 * i);
			c += std::cos(dir[i]), s += std::sin(dir[i]);
		}
		const double mean = std::atan2(s, c);
		double worst = 0;
		for (double v : dir) {
			worst = std::fmax(worst, std::fabs(std::remainder(v - mean, 2 * kPi)));
		}
		zdev.push_back(worst / kDeg);
	}
	fv.z_p50_deg = percentile(zdev, 0.50);
	fv.z_p95_deg = percentile(zdev, 0.95);
	fv.z_samples = std::move(zdev);
	return fv;
}

FieldVariation FieldVariation::pool(const std::vector<FieldVariation> &v)
{
	FieldVariation out;
	if (v.empty()) {
		return out;
	}
	out.dist_m = v.front().dist_m;
	out.samples.resize(out.dist_m.size());
	for (const auto &f : v) {
		for (std::size_t i = 0; i < out.samples.size() && i < f.samples.size(); i++) {
			out.samples[i].insert(out.samples[i].end(), f.samples[i].begin(),
					      f.samples[i].end());
		}
		out.z_samples.insert(out.z_samples.end(), f.z_samples.begin(), f.z_samples.end());
	}
	for (const auto &s : out.samples) {
		out.p50_deg.push_back(percentile(s, 0.50));
		out.p95_deg.push_back(percentile(s, 0.95));
	}
	out.z_p50_deg = percentile(out.z_samples, 0.50);
	out.z_p95_deg = percentile(out.z_samples, 0.95);
	return out;
}

} // namespace lodestone::world
