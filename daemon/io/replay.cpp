// SPDX-License-Identifier: BSD-3-Clause
#include "io/replay.hpp"

#include "io/error.hpp"

namespace lodestone::io {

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
		if (e.t < opt.start_at || e.t > opt.stop_at) {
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

void PoseCsv::write(const PoseOutput &p)
{
	std::fprintf(f_, "%.6f,%.4f,%.4f,%.4f,%.5f,%d,%.4f,%.5f\n", p.t, p.x, p.y, p.z, p.theta,
		     static_cast<int>(p.status), p.sigma_xy, p.sigma_theta);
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
