// SPDX-License-Identifier: BSD-3-Clause
//
// The magnetic-field direction map (paper §IV Steps 1-4, Eq. 4): a 2-D grid in F_BEAC that keeps,
// per cell, additive sufficient statistics of the horizontal field direction — Σcos, Σsin of the
// angle, a count — plus magnitude and inclination statistics and which device headings and
// sessions contributed. Because every statistic is a sum, a session's contribution can be added,
// subtracted again (rollback of a session later found inconsistent) or decayed (a rearranged
// room heals), exactly.
//
// Lookups interpolate between the four surrounding cells and fall back to coarser levels
// (2×, 4×, 8× the cell) where the fine grid has no data, with a σ that grows with the level and a
// confidence that grows with samples, passes and heading diversity: a sensor-fixed hard-iron
// residual rotates with the device, so a cell seen from one heading only is not trusted alone.
//
// Pure: no I/O here (see io/magmap_file for the file format), deterministic arithmetic only
// (the fixed-point filter consumes lookups).
#pragma once

#include <cstdint>
#include <string>
#include <unordered_map>
#include <vector>

namespace lodestone
{

/// One calibrated magnetometer sample, already in F_BEAC (paper §IV Steps 1-3).
struct MagObservation {
	double x = 0, y = 0;        ///< where [m], F_BEAC
	double dir_rad = 0;         ///< direction of the horizontal field in F_BEAC
	double magnitude_ut = 0;    ///< |B| [µT]
	double inclination_rad = 0; ///< angle below the horizontal
	double device_yaw_rad = 0;  ///< where the phone pointed, F_BEAC (heading diversity)
	std::uint32_t session = 0;  ///< contributing session (pass counting)
	double weight = 1;          ///< contributor's weight (trust); negative subtracts
	/// What the direction was computed from, for fitting the device's hard iron
	/// (fit_hard_iron): the field in F_DEV after the device's calibration [µT], the attitude
	/// F_DEV→F_AR (w, x, y, z) and θ_AR→BEAC. All zero: not kept.
	double dev[3] = {0, 0, 0};
	double q[4] = {0, 0, 0, 0};
	double theta = 0;
};

/// A device's residual hard iron (a field fixed in F_DEV that the platform's calibration left)
/// fitted from its map observations: where one session saw a cell with the device turned
/// several ways, the field in F_BEAC is the same while R_i (m_i − b) turns, which pins b down.
struct HardIronFit {
	double b[3] = {0, 0, 0};              ///< [µT] F_DEV, to subtract from the device's field
	double info[3] = {0, 0, 0};           ///< eigenvalues of the normal matrix (observability)
	std::size_t observations = 0;         ///< used: in cells seen with the device turned
	std::size_t cells = 0;                ///< cells that constrain b
	double rms_before = 0, rms_after = 0; ///< field residual about the cell means [µT]
};

/// Fit b by least squares with each cell's field eliminated (F_c = mean R_i (m_i − b)):
/// b = argmin Σ |(R_i m_i − ā_c) − (R_i − R̄_c) b|² + ridge |b|², with Huber weights
/// against disturbed samples. Cells of @p cell_m; observations without dev/q are skipped.
HardIronFit fit_hard_iron(const std::vector<MagObservation> &obs, double cell_m, double ridge = 5,
			  double huber_ut = 2.0);

/// Recompute direction, magnitude and inclination of @p o with @p b removed from its F_DEV
/// field (and subtract b from o.dev). Observations without dev/q are returned unchanged.
MagObservation remove_hard_iron(const MagObservation &o, const double b[3]);

struct MagCell {
	double n = 0;               ///< Σ weight
	double c = 0, s = 0;        ///< Σ w cos, Σ w sin of the direction
	double mag = 0, mag2 = 0;   ///< Σ w |B|, Σ w |B|²
	double inc = 0, inc2 = 0;   ///< Σ w inclination, Σ w inclination²
	std::uint8_t sectors = 0;   ///< bit k: a sample with device yaw in sector k of 8
	std::uint32_t sessions = 0; ///< distinct sessions seen (saturating)
	std::uint32_t last_session = 0;
};

struct MagLookup {
	bool ok = false;
	double mean_rad = 0;   ///< map direction M_BEAC(x, y)
	double sigma_rad = 0;  ///< M^σ(x, y), including interpolation and level penalties
	double confidence = 0; ///< 0..1
	int level = 0;         ///< 0 = the finest grid
};

/// A device's residual hard iron as fitted while building a map (fit_hard_iron), with the
/// platform calibration it was fitted under: the residual belongs to that calibration state
/// (iOS re-estimates its own offset; two recordings' "calibrated" fields differ by 3 µT here).
struct DeviceCalibration {
	double platform_bias[3] = {0, 0, 0}; ///< uncalibrated − calibrated [µT] F_DEV
	double hard_iron[3] = {0, 0, 0};     ///< [µT] F_DEV, subtract from the calibrated field
	double observations = 0;             ///< map observations it was fitted from
	/// Since when this residual holds: the time of the fit that made the calibration, or that
	/// replaced it when the residual changed (averaged fits keep it), on the fitting gateway's
	/// clock [µs]. 0: not known (a map file's, a store from before it was kept).
	std::uint64_t since_us = 0;
	/// The device it was fitted for ("ID" or "ID:N"; empty: no particular one, as `lodestone
	/// map build` fits it for the phone of a recording).
	std::string device;
};

/// Squared distance between two platform biases [µT²] (calibration states within a match
/// radius of each other are one state).
double platform_bias_d2(const double a[3], const double b[3]) noexcept;

class MagMap
{
      public:
	struct Params {
		double cell_m = 0.30; ///< finest grid (paper: 30 cm)
		int levels = 4;       ///< 30 cm, 60 cm, 1.2 m, 2.4 m
		double min_n = 3;     ///< samples for a cell to count
		/// added σ per coarser level: what the coarse cell's own spread (which already holds
		/// the field's variation across the cell) misses about the spot inside it
		double level_sigma_deg = 3;
		double one_sector_sigma_deg = 6; ///< added σ for a cell seen from one heading only
		double sigma_floor_deg = 2;      ///< no cell is trusted beyond this
		double full_confidence_n = 20;
	};

	MagMap() : MagMap(Params{})
	{
	}
	explicit MagMap(const Params &p);

	const Params &params() const noexcept
	{
		return p_;
	}
	double cell_m() const noexcept
	{
		return p_.cell_m;
	}

	/// Add (or, with a negative weight, remove) one observation.
	void add(const MagObservation &o);

	/// Multiply every statistic by @p factor in (0, 1] (ageing of old contributions).
	void decay(double factor);

	/// Look up the direction at (x, y) in F_BEAC: the finest level whose answer has at least
	/// @p min_confidence (a fine cell seen a few times from one heading defers to the coarser
	/// cell around it, which pools more passes); if none has, the most confident answer.
	MagLookup lookup(double x, double y, double min_confidence = 0) const;

	/// How far the map's answer moves over a position error of @p r about (x, y): the RMS,
	/// about @p at_rad, of its answers at (x ± r, y) and (x, y ± r), those with at least
	/// @p min_confidence (0 when none has, or r <= 0). For a field whose direction turns by
	/// g rad/m, r g / √2: the direction's spread over an isotropic position error whose
	/// sqrt(var x + var y) is r.
	double spread(double x, double y, double r, double min_confidence, double at_rad) const;

	/// Number of populated cells of the finest level.
	std::size_t cells() const noexcept
	{
		return level_[0].size();
	}
	/// Total observation weight.
	double total_weight() const noexcept
	{
		return total_;
	}
	/// Version: bumped by every change, for the service and the file.
	std::uint64_t version() const noexcept
	{
		return version_;
	}
	void set_version(std::uint64_t v) noexcept
	{
		version_ = v;
	}

	/// Cells of the finest level, with their integer coordinates (for files and plots).
	struct Entry {
		std::int32_t ix, iy;
		MagCell cell;
	};
	std::vector<Entry> entries() const;
	/// Restore a cell exactly (file loading).
	void put(std::int32_t ix, std::int32_t iy, const MagCell &c);

	/// Device calibrations fitted with this map (its cells have their hard iron removed).
	const std::vector<DeviceCalibration> &calibrations() const noexcept
	{
		return calibrations_;
	}
	void add_calibration(const DeviceCalibration &c)
	{
		calibrations_.push_back(c);
	}
	/// The calibration whose platform bias is nearest @p platform_bias, if within
	/// @p max_ut; else nullptr. Of @p device's own first, then of those fitted for no
	/// particular device; never another device's (two phones whose platform biases happen to be
	/// close do not share a residual). An empty @p device (a replay that does not know the
	/// phone) takes any.
	const DeviceCalibration *find_calibration(const double platform_bias[3], double max_ut,
						  const std::string &device = {}) const noexcept;
	/// For a platform calibration state the map has no calibration of (find_calibration
	/// found none): the mean residual of @p device's calibrations in its other states,
	/// weighted by their observations, into @p b. A platform's recalibration moves the
	/// residual it leaves, but not all of it: the slam3d iPhone's, fitted a month and 55 µT
	/// of platform bias apart, share +2.5 to +3.3 µT along x. Never another device's; an
	/// empty @p device (a replay that does not know the phone) takes all of them.
	/// @return how many were averaged (0: none, @p b untouched)
	std::size_t mean_calibration(const std::string &device, double b[3]) const noexcept;

	/// Circular mean and circular standard deviation of one cell.
	static bool cell_direction(const MagCell &c, double &mean, double &sigma);

      private:
	static std::int64_t key(std::int32_t ix, std::int32_t iy) noexcept
	{
		return (static_cast<std::int64_t>(ix) << 32) ^ static_cast<std::uint32_t>(iy);
	}
	void add_to(int level, std::int32_t ix, std::int32_t iy, const MagObservation &o,
		    int sector);
	bool level_lookup(int level, double x, double y, MagLookup &out) const;

	Params p_;
	std::vector<std::unordered_map<std::int64_t, MagCell>> level_;
	double total_ = 0;
	std::uint64_t version_ = 0;
	std::vector<DeviceCalibration> calibrations_;
};

} // namespace lodestone
