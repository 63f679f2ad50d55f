// SPDX-License-Identifier: BSD-3-Clause
//
// Drive an Estimator from a recorded trace, in time order, and hand out one pose per VIO
// sample once the estimator has initialized: what `lodestone replay`, `lodestone map build` and
// the evaluation run. Also the pose CSV every tool shares:
//   t,x,y,z,theta,status,sigma_xy,sigma_theta
#pragma once

#include <cstdio>
#include <functional>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "core/estimator.hpp"
#include "io/slam3d.hpp"

namespace lodestone::io
{

struct ReplayOptions {
	std::optional<std::uint32_t> exclude_beacon;
	double start_at = -1e300; ///< ignore every input before this time
	double stop_at = 1e300;   ///< ... and after this one
	/// ... and inside these windows [from, to) (cross-validation: leave a stretch out)
	std::vector<std::pair<double, double>> exclude;

	/// True when an input at time @p t is inside what these options replay.
	bool uses(double t) const noexcept
	{
		if (t < start_at || t > stop_at) {
			return false;
		}
		for (const auto &w : exclude) {
			if (t >= w.first && t < w.second) {
				return false;
			}
		}
		return true;
	}
};

/// Beacons of @p tr minus the excluded one.
std::vector<BeaconPos> replay_beacons(const Trace &tr, const ReplayOptions &opt);

/**
 * Feed @p tr into @p est. @p on_pose gets the estimate after every VIO sample once the
 * estimator has been initialized (and while lost). @p progress (may be empty) gets the
 * fraction done now and then.
 */
void replay(const Trace &tr, Estimator &est, const ReplayOptions &opt,
	    const std::function<void(const PoseOutput &)> &on_pose,
	    const std::function<void(double)> &progress = {});

/// The shared pose CSV.
class PoseCsv
{
      public:
	/// @throws InputError if @p path cannot be created
	explicit PoseCsv(const std::string &path);
	~PoseCsv();
	PoseCsv(const PoseCsv &) = delete;
	PoseCsv &operator=(const PoseCsv &) = delete;
	void write(const PoseOutput &p);
	/// @throws InputError if writing failed
	void close();
	static const char *header()
	{
		return "t,x,y,z,theta,status,sigma_xy,sigma_theta";
	}

      private:
	std::string path_;
	FILE *f_ = nullptr;
};

} // namespace lodestone::io
