// SPDX-License-Identifier: BSD-3-Clause
//
// The floor plan's geometry: which radio links walls, pillars and partitions block (and so
// make NLOS), and where walkers can go — a graph over the test points whose legs are straight
// lines clear of every wall and pillar.
#pragma once

#include <vector>

#include "field.hpp"
#include "scenario.hpp"

namespace lodestone::world
{

/// What stands between two points: summed over every obstruction the straight line meets.
struct Obstruction {
	int count = 0;
	double nlos_mean_m = 0; ///< mean positive range bias (lognormal) of the blocked path
	double loss_db = 0;
};

class Site
{
      public:
	/// @throws ScenarioError when the test points do not form one connected walk graph
	explicit Site(const Scenario &sc);

	/// Walls a straight line from @p a to @p b passes through below their top, and pillars
	/// it passes within the radius of.
	Obstruction link(const Vec3 &a, const Vec3 &b) const noexcept;

	/// A walker can go straight from @p a to @p b (keeping @c clearance_m from pillars and
	/// crossing no wall).
	bool walkable(const Point2 &a, const Point2 &b) const noexcept;

	/// Test points a walker can stand at (the scenario's, minus those inside obstacles).
	const std::vector<Point2> &points() const noexcept
	{
		return points_;
	}
	/// Neighbours of test point @p i in the walk graph.
	const std::vector<int> &neighbours(int i) const noexcept
	{
		return graph_[static_cast<std::size_t>(i)];
	}
	/// Distance from (x, y) to the nearest leg of the walk graph (where people walk) [m].
	double distance_to_paths(double x, double y) const noexcept;
	/// Whether (x, y) lies on the floor and outside every pillar.
	bool on_floor(double x, double y) const noexcept;

	const Scenario &scenario() const noexcept
	{
		return sc_;
	}

	static constexpr double clearance_m = 0.35;

      private:
	const Scenario &sc_;
	std::vector<Point2> points_;
	std::vector<std::vector<int>> graph_;
};

} // namespace lodestone::world
