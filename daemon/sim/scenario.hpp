// SPDX-License-Identifier: BSD-3-Clause
//
// A small, self-contained world for `lodestone phone --scenario NAME`: a named rectangular
// room with UWB beacons, one walker, and the phone's synthetic VIO, magnetometer and relayed
// ranges. It exists so the service can be exercised (load, bridges, kill loops, map trust)
// before the simulation work (hw/sim: floor plans, the magnetic field model, walkers, VIO
// error models) replaces it with the full world model; keep its interface (beacons(), next())
// and the scenario names when that happens.
//
// The room: 12 m × 8 m, F_BEAC origin at a corner, beacons 0-3 in the corners and 4 on the
// middle of the long wall (2.5-2.6 m high). The walker goes from random waypoint to random
// waypoint at 1 m/s, pausing up to 2 s, phone held at 1.3 m pointing where it walks.
//   VIO       60 Hz, F_AR = F_BEAC rotated by a random θ0 about z and moved to the start
//             point; distances read 0.98 of true (paper §III) plus a 5 mm/√s random walk
//   ranges    50/s round-robin over the beacons, relayed 20 ms after the exchange; +0.20 m
//             antenna-delay bias, 4 cm noise, beacon 4 NLOS 30 % of the time (+0.3 m, hint
//             0.6), 0.2 % garbage; the tag's clock runs 20 ppm fast from its own origin
//   mag       50 Hz, 22 µT horizontal at a direction that varies smoothly over the room
//             (tens of degrees over metres, < 5° over 30 cm), −42 µT vertical, 0.3 µT noise
// Names:
//   room             the above
//   room-badmag      a phone whose magnetometer reads the field rotated by 60° (a bad
//                    calibration): converges on ranges, then offers an inconsistent map
//   room-rearranged  the field in the part x > 8 m turned by 70° (furniture moved)
//   room-hardiron    one particular phone: its platform calibration (reported with every
//                    sample as the platform bias, [31, −18, 24.5] µT) leaves a hard-iron
//                    residual of [2.0, −1.5, 1.0] µT, and it is held as people hold phones,
//                    tilting ±20° and rolling ±17° as it goes (so the residual shows in every
//                    axis); the same phone whatever the seed
//   room-magcase     room-hardiron's phone in a magnetic case its platform calibration has not
//                    caught up with: a residual of [20, −14, 8] µT (26 µT, as much as the
//                    horizontal field), under the same platform bias
//   idle             the phone stands still in the middle of the room
//
// Pure and deterministic for (name, seed): no clock, no I/O.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "core/estimator.hpp"
#include "core/rng.hpp"

namespace lodestone::sim
{

struct ScenarioEvent {
	enum Kind : std::uint8_t {
		kVio = 0,
		kMag = 1,
		kRange = 2
	} kind = kVio;
	double send_t = 0; ///< phone time it is sent at [s] (ranges: exchange + relay delay)
	VioInput vio{};
	MagInput mag{};
	RangeInput range{};            ///< range.t: the exchange on the phone's clock
	std::uint64_t tag_time_us = 0; ///< the exchange on the tag's clock
};

struct ScenarioName {
	const char *name;
	const char *about;
};
const std::vector<ScenarioName> &scenario_names();

class Scenario
{
      public:
	/// @throws std::invalid_argument for an unknown name
	Scenario(const std::string &name, std::uint64_t seed);

	const std::vector<BeaconPos> &beacons() const noexcept
	{
		return beacons_;
	}
	/// The next event by send time (the walk never ends).
	ScenarioEvent next();
	/// Phone clock at the start [s].
	double t0() const noexcept
	{
		return t0_;
	}
	/// Truth at the newest event: walker position in F_BEAC and θ_AR→BEAC.
	void truth(double &x, double &y, double &theta) const noexcept;
	/// Horizontal field direction at (x, y) in F_BEAC [rad] (as the scenario's world has it).
	double field_direction(double x, double y) const noexcept;

      private:
	void step_walker(double dt);
	void device_attitude(double q[4]) const noexcept; // R_AR<-DEV

	std::string name_;
	Rng rng_;
	std::vector<BeaconPos> beacons_;
	double t0_;
	double theta0_, ox_, oy_; // F_AR origin and rotation
	// walker
	double x_, y_, heading_ = 0, wx_ = 0, wy_ = 0, pause_ = 0;
	double vio_dx_ = 0, vio_dy_ = 0; // VIO drift
	double t_walk_ = 0;              // time the walker state is at (since t0)
	// schedules: next times since t0
	double next_vio_ = 0, next_mag_ = 0.01, next_range_ = 0.005;
	std::uint32_t range_seq_ = 0;
	std::size_t next_beacon_ = 0;
	bool stand_ = false;
	double mag_rot_ = 0;
	bool rearranged_ = false;
	double hard_iron_[3] = {0, 0, 0}, platform_bias_[3] = {0, 0, 0};
	bool has_platform_bias_ = false, wobble_ = false;
	double tag_offset_s_;
};

} // namespace lodestone::sim
