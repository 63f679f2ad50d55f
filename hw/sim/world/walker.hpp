// SPDX-License-Identifier: BSD-3-Clause
//
// Walkers: people carrying a phone (with the tag clipped to it) between test points at normal
// pace (paper §V: 4-5 km/h, a stop of at least a second at each test point), holding it up as
// an AR app is held — camera forward and somewhat down, the body's turns followed with a lag,
// step sway and bob while walking, looking around at stops.
//
// A walk is precomputed as a truth trajectory sampled at 200 Hz; sensors and the radio read
// it by interpolation.
#pragma once

#include <cstdint>
#include <vector>

#include "site.hpp"

namespace lodestone::world
{

struct TruthSample {
	double t = 0;               ///< [s] since the world's start
	double x = 0, y = 0, z = 0; ///< phone (and tag) in F_BEAC [m]
	double yaw = 0;             ///< direction the camera faces, from +x, unwrapped [rad]
	double down = 0;            ///< camera below the horizon [rad]
	double roll = 0;            ///< about the screen normal [rad]
	double speed = 0;           ///< [m/s]
	int point = -1;             ///< test point the walker stands at, or -1 while walking
};

struct Stop {
	double t0, t1; ///< [s]
	int point;
};

/// Unit quaternion (w, x, y, z) of R_BEAC<-DEV for a camera yaw, tilt and roll: the device's
/// y axis (top edge) up, its z axis (screen normal) towards the user, so the camera (−z) faces
/// @p yaw, @p down below the horizon. R = Rz(yaw − π/2) Rx(π/2 − down) Rz(roll).
void device_attitude(double yaw, double down, double roll, double q[4]);

class Trajectory
{
      public:
	static constexpr double kRateHz = 200;

	/**
	 * Walk for @p duration_s from a random test point (the first one when the scenario is
	 * idle), deterministically for @p seed: to a random neighbour at each point, or with
	 * @p explore to the least visited one (someone surveying the floor, as the people who
	 * build a map do).
	 */
	Trajectory(const Site &site, double duration_s, std::uint64_t seed, bool explore = false);

	/// Truth at time @p t (clamped to the walk), interpolated.
	TruthSample at(double t) const noexcept;
	double duration() const noexcept
	{
		return duration_;
	}
	const std::vector<Stop> &stops() const noexcept
	{
		return stops_;
	}
	const std::vector<TruthSample> &samples() const noexcept
	{
		return s_;
	}
	double speed_mps() const noexcept
	{
		return speed_;
	}

      private:
	std::vector<TruthSample> s_;
	std::vector<Stop> stops_;
	double duration_;
	double speed_;
};

} // namespace lodestone::world
