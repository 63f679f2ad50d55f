// SPDX-License-Identifier: BSD-3-Clause
//
// The filter's measurement and prior models as plain functions of doubles: the single place
// their equations live. The double reference evaluates them directly; the fixed-point filter
// evaluates tables built from them (with the deterministic math of fixed.hpp, so the tables are
// the same bytes on every platform).
#pragma once

#include <cstdint>

#include "core/fixed.hpp"

namespace lodestone::pf
{

/**
 * Range likelihood (paper §IV measurement update, made robust). e = r_measured − d_predicted:
 *
 *   p(e) = (1 − π_n − π_o) N(e; 0, σ²)  +  π_n N(e; μ_n, σ_n²)  +  π_o / R_max
 *
 * the line-of-sight core; a positively biased, wider NLOS component (a blocked first path
 * arrives late, never early: APS006); and a uniform floor for garbage the gate let through,
 * which bounds every particle's loss from one bad range and so keeps the cloud alive.
 */
struct RangeModel {
	double sigma_m = 0.08;      ///< LOS noise σ
	double nlos_mean_m = 0.35;  ///< μ_n
	double nlos_sigma_m = 0.35; ///< σ_n
	double nlos_prob = 0.2;     ///< π_n
	double outlier_prob = 0.02; ///< π_o
	double max_range_m = 30.0;  ///< R_max

	/// Density (unnormalized: the constant factors common to all particles are dropped).
	constexpr double density(double e) const
	{
		const double core = (1.0 - nlos_prob - outlier_prob) / sigma_m *
				    fx::det::exp(-0.5 * (e / sigma_m) * (e / sigma_m));
		const double en = (e - nlos_mean_m) / nlos_sigma_m;
		const double nlos = nlos_prob / nlos_sigma_m * fx::det::exp(-0.5 * en * en);
		const double floor = outlier_prob * 2.5066282746310002 / max_range_m; // sqrt(2π)
		return core + nlos + floor;
	}
	/// Largest value of density() (at e = 0 for any sensible parameters), for normalizing.
	constexpr double peak() const
	{
		return density(0.0) > density(nlos_mean_m) ? density(0.0) : density(nlos_mean_m);
	}
};

/**
 * Device-height prior: the phone is hand-held between @c min_m and @c max_m above the floor
 * (paper §V: users hold the device at standing height). Flat inside the band, Gaussian
 * shoulders of @c edge_sigma_m outside — a soft wall, so a tall user is pulled, not cut.
 */
struct HeightModel {
	double floor_z_m = 0.0;
	double min_m = 0.7;
	double max_m = 1.8;
	double edge_sigma_m = 0.02;
	/// Optional preference inside the band for the usual AR pose, phone at chest height:
	/// a broad Gaussian around @c center_m (0 disables). It separates a common range bias from
	/// height where beacons are coplanar, which the flat band alone cannot.
	double center_m = 0;
	double center_sigma_m = 0.5;

	constexpr double factor(double z) const
	{
		const double h = z - floor_z_m;
		double d = 0;
		if (h < min_m) {
			d = (min_m - h) / edge_sigma_m;
		} else if (h > max_m) {
			d = (h - max_m) / edge_sigma_m;
		}
		double c = 0;
		if (center_m > 0) {
			c = (h - center_m) / center_sigma_m;
		}
		return fx::det::exp(-0.5 * (d * d + c * c));
	}
};

/**
 * Heading likelihood from the magnetic map (paper Eq. 4 used as a measurement): wrapped
 * Gaussian of the difference between a particle's θ and the map's θ, with a uniform share for
 * the chance that the map is wrong here (a moved shelf), so a wrong map cannot lock θ.
 */
struct HeadingModel {
	double uniform_share = 0.02;

	constexpr double factor(double diff_rad, double sigma_rad) const
	{
		const double z = diff_rad / sigma_rad;
		return (1.0 - uniform_share) * fx::det::exp(-0.5 * z * z) + uniform_share;
	}
};

} // namespace lodestone::pf
