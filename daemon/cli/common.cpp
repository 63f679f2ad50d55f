// SPDX-License-Identifier: BSD-3-Clause
#include "cli/common.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "core/config_keys.hpp"
#include <unistd.h>

namespace lodestone::cli
{

EstimatorConfig estimator_config(const Args &a)
{
	EstimatorConfig c;
	c.particles = static_cast<std::size_t>(a.integer("particles", 10000, 1, 1 << 17));
	c.seed = static_cast<std::uint64_t>(a.integer("seed", 1, 0, (1ll << 62)));
	c.scalar = a.choice("scalar", {"fixed", "double"}, "fixed") == "fixed" ? Scalar::fixed
									       : Scalar::dbl;
	for (const auto &kv : a.all("set")) {
		const auto eq = kv.find('=');
		if (eq == std::string::npos) {
			throw UsageError(a.command() + ": --set: expected KEY=VALUE, got '" + kv +
					 "'");
		}
		const std::string err =
			set_estimator_config(c, kv.substr(0, eq), kv.substr(eq + 1));
		if (!err.empty()) {
			throw UsageError(a.command() + ": --set " + kv.substr(0, eq) + ": " + err);
		}
	}
	return c;
}

Progress::Progress(std::string label) : label_(std::move(label)), tty_(isatty(2) != 0)
{
}

Progress::~Progress()
{
	if (tty_ && last_ >= 0) {
		std::fprintf(stderr, "\r\033[K");
	}
}

void Progress::operator()(double fraction)
{
	const int pct = static_cast<int>(fraction * 100);
	if (!tty_ || pct == last_) {
		return;
	}
	last_ = pct;
	const int bar = pct / 4;
	std::fprintf(stderr, "\r%s [%.*s%*s] %3d%%", label_.c_str(), bar,
		     "#########################", 25 - bar, "", pct);
}

FrameCheck compare_frames(const std::vector<BeaconPos> &a, const std::string &a_file,
			  const std::vector<BeaconPos> &b, const std::string &b_file)
{
	struct Pair {
		double d;
		const BeaconPos *a, *b;
	};
	std::vector<Pair> common;
	for (const auto &y : b) {
		for (const auto &x : a) {
			if (x.id == y.id) {
				common.push_back({std::sqrt((x.x - y.x) * (x.x - y.x) +
							    (x.y - y.y) * (x.y - y.y) +
							    (x.z - y.z) * (x.z - y.z)),
						  &x, &y});
			}
		}
	}
	FrameCheck r;
	if (common.empty()) {
		r.other_site = true;
		r.why = b_file + " has no beacon in common with " + a_file;
		return r;
	}
	std::vector<double> d;
	d.reserve(common.size());
	for (const auto &c : common) {
		d.push_back(c.d);
	}
	std::nth_element(d.begin(), d.begin() + static_cast<std::ptrdiff_t>(d.size() / 2), d.end());
	const double median = d[d.size() / 2];
	for (const auto &c : common) {
		if (c.d <= 0.1) {
			continue;
		}
		char msg[320];
		std::snprintf(msg, sizeof(msg),
			      "beacon %u is at (%.3f, %.3f, %.3f) m, but %s has it at (%.3f, %.3f, "
			      "%.3f) m (%.2f m apart)",
			      static_cast<unsigned>(c.b->id), c.b->x, c.b->y, c.b->z,
			      a_file.c_str(), c.a->x, c.a->y, c.a->z, c.d);
		if (median > 1.0) {
			char tail[96];
			std::snprintf(tail, sizeof(tail),
				      "; the beacons both list are a median %.2f m apart", median);
			r.other_site = true;
			r.why = b_file + ": " + msg + tail;
			return r;
		}
		r.moved.push_back(b_file + ": " + msg);
	}
	return r;
}

} // namespace lodestone::cli
