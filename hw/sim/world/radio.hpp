// SPDX-License-Identifier: BSD-3-Clause
//
// Radio-level UWB for the world model: every beacon and every walker's tag runs the real
// firmware (firmware/app/node.c: DW1000 driver, DS-TWR, APS011 bias correction) on a simulated
// DW1000 and a simulated Pi (sim_node.h), all sharing one channel (sim_channel.h). The tags
// move along their walks; each frame's link is NLOS where the floor plan or the walker's body
// blocks it (the same obstruction model the measurement level uses, phone.hpp). The chips'
// physical antenna delays exceed the configured ones by the scenario's hardware bias, so ranges
// read long by uwb.bias_m as on the paper's hardware.
//
// Tags range without TDMA, each at the scenario's exchange rate (gap between exchanges), so
// several tags occasionally collide on the air, as independent tags do. The firmware logs
// nothing unless LODESTONE_RADIO_LOG is set in the environment (then at debug level, stderr).
#pragma once

#include <cstdint>
#include <vector>

#include "world.hpp"

namespace lodestone::world
{

/// The firmware's limit on one tag's beacon list (TWR_MAX_BEACONS).
int radio_max_beacons();

/**
 * Ranges of each walk's tag from 0 to @p t_end_s (one vector per walk, in time order).
 * Deterministic for @p seed.
 * @throws ScenarioError when the scenario has more beacons than a tag can range with, or the
 *         simulation cannot be set up
 */
std::vector<std::vector<RangeSample>> radio_ranges(const World &w,
						   const std::vector<const Trajectory *> &walks,
						   double t_end_s, std::uint64_t seed);

/// One static link of a fit run: distance and forced obstruction.
struct FitLink {
	double d_m;
	bool nlos;
	double nlos_mean_m, loss_db;
};
struct FitSample {
	double loss_db; ///< free-space + obstruction path loss of the link
	double error_m; ///< measured − true − hardware bias
	bool nlos;
	double hint;
};
struct FitRun {
	std::vector<FitSample> samples;
	std::vector<double> attempts, successes; ///< per link
};

/**
 * One tag at the origin ranging, at full rate, with up to 16 beacons at the given links for
 * @p seconds of virtual time: the data RangeModel is fitted to.
 */
FitRun radio_fit_run(const std::vector<FitLink> &links, double seconds, std::uint64_t seed,
		     double bias_m);

} // namespace lodestone::world
