// SPDX-License-Identifier: BSD-3-Clause
#include "io/replay.hpp"

#include <cstdint>

#include "io/error.hpp"

namespace lodestone::io
{

std::vector<BeaconPos> replay_beacons(const Trace &tr, const ReplayOptions &opt)
{
	std::vector<BeaconPos> b;
	for (const auto &x : tr.beacons) {
		if (!opt.exclude_beacon || x.id != *opt.exclude_beacon) {
			b.push_back(x);
		}
	}
	return b;
}

void replay(const Trace &tr, Estimator &est, const ReplayOptions &opt,
	    const std::function<void(const PoseOutput &)> &on_pose,
	    const std::function<void(double)> &progress)
{
	const std::size_t n = tr.events.size();
	const std::size_t every = n / 100 + 1;
	bool started = false;
	for (std::size_t k = 0; k < n; k++) {
		const TraceEvent &e = tr.events[k];
		if (progress && k % every == 0) {
			progress(static_cast<double>(k) / static_cast<double>(n));
		}
		if (!opt.uses(e.t)) {
			continue;
		}
		switch (e.kind) {
		case TraceEvent::vio:
			est.on_vio(tr.vio[e.index]);
			started = started || est.status() != PoseStatus::initializing;
			if (started) {
				on_pose(est.pose());
			}
			break;
		case TraceEvent::mag:
			est.on_mag(tr.mag[e.index]);
			break;
		case TraceEvent::range: {
			const RangeInput &r = tr.ranges[e.index];
			if (opt.exclude_beacon && r.beacon == *opt.exclude_beacon) {
				break;
			}
			est.on_range(r);
			break;
		}
		}
	}
	if (progress) {
		progress(1.0);
	}
}

PoseCsv::PoseCsv(const std::string &path) : path_(path)
{
	f_ = std::fopen(path.c_str(), "w");
	if (!f_) {
		throw InputError(path, 0, "cannot create");
	}
	std::fprintf(f_, "%s\n", header());
}

PoseCsv::~PoseCsv()
{
	if (f_) {
		std::fclose(f_);
	}
}

namespace
{

// Fixed-point decimal: v rounded to @p dec decimals, written at @p o; returns the end. The
// same digits printf("%.*f") gives except in exact ties, and the same on every platform.
char *put_fixed(char *o, double v, int dec)
{
	static constexpr double scale[] = {1, 10, 100, 1e3, 1e4, 1e5, 1e6};
	if (!(v == v) || v > 9e12 || v < -9e12) {
		return o + std::sprintf(o, "%.*f", dec, v);
	}
	const bool neg = v < 0;
	const double a = (neg ? -v : v) * scale[dec] + 0.5;
	std::uint64_t n = static_cast<std::uint64_t>(a);
	char buf[32];
	int len = 0;
	for (int i = 0; i < dec; i++) {
		buf[len++] = static_cast<char>('0' + n % 10);
		n /= 10;
	}
	if (dec > 0) {
		buf[len++] = '.';
	}
	do {
		buf[len++] = static_cast<char>('0' + n % 10);
		n /= 10;
	} while (n > 0);
	if (neg && !(len == dec + 2 && buf[len - 1] == '0' && [&] {
		    for (int i = 0; i < dec; i++) {
			    if (buf[i] != '0') {
				    return false;
			    }
		    }
		    return true;
	    }())) {
		*o++ = '-';
	}
	while (len > 0) {
		*o++ = buf[--len];
	}
	return o;
}

} // namespace

void PoseCsv::write(const PoseOutput &p)
{
	char line[256], *o = line;
	o = put_fixed(o, p.t, 6);
	*o++ = ',';
	o = put_fixed(o, p.x, 4);
	*o++ = ',';
	o = put_fixed(o, p.y, 4);
	*o++ = ',';
	o = put_fixed(o, p.z, 4);
	*o++ = ',';
	o = put_fixed(o, p.theta, 5);
	*o++ = ',';
	*o++ = static_cast<char>('0' + static_cast<int>(p.status));
	*o++ = ',';
	o = put_fixed(o, p.sigma_xy, 4);
	*o++ = ',';
	o = put_fixed(o, p.sigma_theta, 5);
	*o++ = '\n';
	std::fwrite(line, 1, static_cast<std::size_t>(o - line), f_);
}

void PoseCsv::close()
{
	const bool bad = std::ferror(f_) != 0;
	const int rc = std::fclose(f_);
	f_ = nullptr;
	if (bad || rc != 0) {
		throw InputError(path_, 0, "write failed");
	}
}

} // namespace lodestone::io
