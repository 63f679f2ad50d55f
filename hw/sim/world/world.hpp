// SPDX-License-Identifier: BSD-3-Clause
//
// The simulated world of one scenario and seed: the floor (site), the magnetic field with the
// scenario's fixed and randomly drawn sources, and walkers with their phones and tags. The seed
// draws the random sources, the walks, each phone's hardware and every sensor's noise; the
// same (scenario, seed) gives the same world on every run.
//
// Two fidelities of UWB ranges come from the same walks: measurement-level (ranges(), an error
// model fitted to the radio level) and radio-level (radio.hpp: the firmware on simulated
// DW1000s, all walkers' tags sharing the air).
#pragma once

#include <cstdint>
#include <vector>

#include "field.hpp"
#include "phone.hpp"
#include "scenario.hpp"
#include "site.hpp"
#include "walker.hpp"

namespace lodestone::world
{

class World
{
      public:
	/// @throws ScenarioError (an unwalkable floor plan)
	World(const Scenario &sc, std::uint64_t seed);
	World(const World &) = delete;
	World &operator=(const World &) = delete;

	const Scenario &scenario() const noexcept
	{
		return sc_;
	}
	const Site &site() const noexcept
	{
		return site_;
	}
	const MagneticField &field() const noexcept
	{
		return field_;
	}
	/// Move a group of sources (a rearranged shelf); later sessions see the new field.
	void move_group(int group, double dx, double dy, double turn_rad)
	{
		field_.move_group(group, dx, dy, turn_rad);
	}
	/// Time passes (paper Fig. 8): every source of the scenario's movable groups moves by a
	/// random amount within its bounds. @p visit numbers the rearrangements.
	void rearrange(std::uint64_t visit);
	std::uint64_t seed() const noexcept
	{
		return seed_;
	}

	/// Walker @p k's walk of @p duration_s (@p explore: see Trajectory).
	Trajectory walk(int k, double duration_s, bool explore = false) const;
	/// Walker @p k's phone hardware (hard-iron residual).
	PhoneHardware phone(int k) const;
	/// An AR session of walker @p k's phone from @p t0 to @p t1; @p session numbers the
	/// app starts of that phone (each draws new VIO errors).
	PhoneSession session(int k, const Trajectory &walk, double t0, double t1,
			     std::uint64_t session) const;
	/// Measurement-level ranges of walker @p k's tag.
	std::vector<RangeSample> ranges(int k, const Trajectory &walk, double t0, double t1) const;

	const RangeModel &range_model() const noexcept
	{
		return model_;
	}

      private:
	Scenario sc_;
	Site site_;
	MagneticField field_;
	RangeModel model_;
	std::uint64_t seed_;
};

/// The field's spatial statistics (paper Fig. 7): angle between the horizontal field's
/// directions at pairs of points a fixed distance apart, 50th and 95th percentile per distance
/// (Fig. 7b/c), and the change over device heights 0.7-1.8 m (Fig. 7a).
struct FieldVariation {
	std::vector<double> dist_m, p50_deg, p95_deg;
	double z_p50_deg = 0, z_p95_deg = 0; ///< largest deviation from the mean over 0.7-1.8 m
	std::vector<std::vector<double>> samples; ///< per distance, the pairs' angles [deg]
	std::vector<double> z_samples;
	double at(double d, bool p95) const; ///< interpolated in distance

	/// Percentiles over the samples of several (one per seed: one building each).
	static FieldVariation pool(const std::vector<FieldVariation> &v);
};

/// The @p p quantile (0..1) of @p v, linearly interpolated; 0 for an empty vector.
double percentile(std::vector<double> v, double p);

/**
 * Sample pairs with one end on the walk graph's legs (where people walk and maps are made, as
 * the paper's measurements were) and the other the distance away in a random direction,
 * within 0.5 m of a leg too, at phone height @p z.
 */
FieldVariation field_variation(const Site &site, const MagneticField &field, double z,
			       std::uint64_t seed, int pairs = 4000);

/// The distances field_variation() uses by default [m].
const std::vector<double> &variation_distances();

} // namespace lodestone::world
