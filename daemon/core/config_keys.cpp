// SPDX-License-Identifier: BSD-3-Clause
#include "core/config_keys.hpp"

#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <functional>

namespace lodestone
{

namespace
{

struct Entry {
	ConfigKey key;
	double min, max;
	std::function<void(EstimatorConfig &, double)> set;
	std::function<double(const EstimatorConfig &)> get;
};

#define NUM(field, lo, hi, help)                                                              \
	Entry                                                                                 \
	{                                                                                     \
		{#field, help}, lo, hi, [](EstimatorConfig &c, double v) { c.field = v; },    \
			[](const EstimatorConfig &c) { return static_cast<double>(c.field); } \
	}
#define SUB(name, field, lo, hi, help)                                                        \
	Entry                                                                                 \
	{                                                                                     \
		{name, help}, lo, hi, [](EstimatorConfig &c, double v) { c.field = v; },      \
			[](const EstimatorConfig &c) { return static_cast<double>(c.field); } \
	}
#define INT(field, lo, hi, help)                                                              \
	Entry                                                                                 \
	{                                                                                     \
		{#field, help}, lo, hi,                                                       \
			[](EstimatorConfig &c, double v) {                                    \
				c.field = static_cast<decltype(c.field)>(v);                  \
			},                                                                    \
			[](const EstimatorConfig &c) { return static_cast<double>(c.field); } \
	}

const std::vector<Entry> &table()
{
	static const std::vector<Entry> t = {
		INT(particles, 1, 131072, "number of particles"),
		NUM(range_bias_m, -5, 5, "subtracted from every range [m]"),
		NUM(range_max_m, 1, 1000, "longer ranges are garbage [m]"),
		SUB("range_sigma_m", range.sigma_m, 0.005, 5, "LOS range noise [m]"),
		SUB("range_nlos_prob", range.nlos_prob, 0, 0.95, "NLOS share of ranges (no hint)"),
		SUB("nlos_class1_prob", nlos_class_prob[0], 0, 0.95, "NLOS share, hint 0.25-0.5"),
		SUB("nlos_class2_prob", nlos_class_prob[1], 0, 0.95, "NLOS share, hint 0.5-0.75"),
		SUB("nlos_class3_prob", nlos_class_prob[2], 0, 0.95, "NLOS share, hint above 0.75"),
		Entry{{"use_nlos_hint", "1: use receive diagnostics, 0: ignore"},
		      0,
		      1,
		      [](EstimatorConfig &c, double v) { c.use_nlos_hint = v != 0; },
		      [](const EstimatorConfig &c) { return c.use_nlos_hint ? 1.0 : 0.0; }},
		SUB("range_nlos_mean_m", range.nlos_mean_m, 0, 10, "NLOS extra length [m]"),
		SUB("range_nlos_sigma_m", range.nlos_sigma_m, 0.01, 10, "NLOS spread [m]"),
		SUB("range_outlier_prob", range.outlier_prob, 0.0001, 0.5, "uniform garbage share"),
		SUB("height_floor_z_m", height.floor_z_m, -1000, 1000, "floor level in F_BEAC [m]"),
		SUB("height_min_m", height.min_m, 0, 5, "lowest device height above floor [m]"),
		SUB("height_max_m", height.max_m, 0, 5, "highest device height above floor [m]"),
		SUB("height_edge_sigma_m", height.edge_sigma_m, 0.01, 2,
		    "softness of the band [m]"),
		INT(height_every, 1, 100, "apply the height prior every n-th range update"),
		SUB("height_center_m", height.center_m, 0, 5, "preferred height, 0 = none [m]"),
		SUB("height_center_sigma_m", height.center_sigma_m, 0.01, 10, "its spread [m]"),
		SUB("heading_uniform_share", heading.uniform_share, 0, 1, "map heading floor"),
		SUB("process_noise_interval_s", process.noise_interval_s, 0, 10,
		    "draw process noise at resampling after this long [s]"),
		SUB("process_height_share", process.height_share, 0, 10,
		    "vertical drift, share of the distance noise"),
		SUB("process_distance_sigma", process.distance_sigma, 0, 0.5,
		    "per-step distance noise"),
		SUB("process_heading_sigma_rad", process.heading_sigma_rad, 0, 1,
		    "heading drift [rad/sqrt s]"),
		SUB("process_scale_min", process.scale_min, 0.3, 1, "VIO scale bounds"),
		SUB("process_scale_max", process.scale_max, 1, 3, "VIO scale bounds"),
		NUM(scale_prior_mean, 0.5, 2, "VIO scale prior mean"),
		NUM(scale_prior_sigma, 0, 1, "VIO scale prior sigma"),
		NUM(ess_threshold, 0, 1, "resample below this ESS fraction"),
		NUM(diffuse_interval_s, 0.05, 10, "process noise at least this often [s]"),
		INT(resample_every, 0, 1000,
		    "resample after this many updates regardless, 0 = off"),
		NUM(regularization, 0, 2, "resampling kernel bandwidth (fraction of spread)"),
		NUM(vio_jump_m, 0.01, 100, "VIO step longer than this is a jump [m]"),
		NUM(vio_reset_max_gap_s, 0, 10,
		    "carry θ across a VIO restart when its samples are this close [s]; 0 never"),
		NUM(vio_reset_heading_sigma_deg, 0, 180, "the carried θ's added spread [deg]"),
		NUM(gate_sigmas, 1, 100, "outlier gate width [sigma]"),
		NUM(gate_min_m, 0, 100, "outlier gate minimum [m]"),
		INT(gate_reopen, 1, 1000, "rejections that reopen the gate"),
		NUM(tracking_sigma_xy, 0.01, 100, "tracking status threshold [m]"),
		NUM(tracking_sigma_theta_deg, 0.1, 180, "tracking status threshold [deg]"),
		NUM(lost_likelihood, 0, 1, "marginal likelihood counted as a miss"),
		INT(lost_misses, 1, 16, "misses of the last 16 ranges that mean lost"),
		NUM(inject_fast, 0.001, 1, "augmented-MCL fast average rate"),
		NUM(inject_slow, 0.0001, 1, "augmented-MCL slow average rate"),
		NUM(inject_ratio, 0, 1, "fast/slow likelihood ratio that triggers injection"),
		NUM(inject_max, 0, 1, "largest share of headings redrawn per update"),
		NUM(map_uniform_share, 0, 1, "share of headings drawn uniformly at start"),
		NUM(map_min_confidence, 0, 1, "map cells below this are ignored"),
		NUM(map_redraw_sigma_xy, 0, 100,
		    "once the cloud is this narrow, headings are drawn from the map again [m]"),
		NUM(mag_period_s, 0.01, 60, "heading measurement window [s]"),
		NUM(mag_move_m, 0, 100, "distance between heading measurements [m]"),
		NUM(mag_each_sigma_xy, 0, 100,
		    "per-particle map lookups while wider than this [m]"),
		NUM(mag_sigma_deg, 0.1, 90, "magnetometer direction noise [deg]"),
		NUM(map_position_spread, 0, 10,
		    "the map's spread over this many sigma_xy adds to a heading measurement's "
		    "sigma"),
		NUM(mag_max_rotation_rad_s, 0.1, 100,
		    "skip magnetometer samples while turning faster [rad/s]"),
		NUM(mag_time_offset_s, -1, 1, "magnetometer time stamp to VIO's [s]"),
		SUB("mag_hard_iron_x_ut", mag_hard_iron_ut[0], -100, 100,
		    "device residual hard iron, F_DEV x [uT]"),
		SUB("mag_hard_iron_y_ut", mag_hard_iron_ut[1], -100, 100,
		    "device residual hard iron, F_DEV y [uT]"),
		SUB("mag_hard_iron_z_ut", mag_hard_iron_ut[2], -100, 100,
		    "device residual hard iron, F_DEV z [uT]"),
		Entry{{"mag_map_calibration",
		       "1: apply the map's calibration of a device whose platform bias matches"},
		      0,
		      1,
		      [](EstimatorConfig &c, double v) { c.mag_map_calibration = v != 0; },
		      [](const EstimatorConfig &c) { return c.mag_map_calibration ? 1.0 : 0.0; }},
		Entry{{"mag_calibration_fallback",
		       "1: a platform state the map has no calibration for takes the mean of the "
		       "device's others"},
		      0,
		      1,
		      [](EstimatorConfig &c, double v) { c.mag_calibration_fallback = v != 0; },
		      [](const EstimatorConfig &c) {
			      return c.mag_calibration_fallback ? 1.0 : 0.0;
		      }},
		NUM(mag_fallback_sigma_ut, 0, 100,
		    "a fallback calibration's residual uncertainty, widening the heading [uT]"),
		NUM(mag_calibration_match_ut, 0, 100,
		    "platform bias distance that matches a map's device calibration [uT]"),
		Entry{{"mag_attitude_interpolate",
		       "1: attitude at each magnetometer sample's time, 0: the latest VIO's"},
		      0,
		      1,
		      [](EstimatorConfig &c, double v) { c.mag_attitude_interpolate = v != 0; },
		      [](const EstimatorConfig &c) {
			      return c.mag_attitude_interpolate ? 1.0 : 0.0;
		      }},
		NUM(contribute_sigma_theta_deg, 0.1, 90, "map contribution threshold [deg]"),
		NUM(contribute_sigma_xy, 0.01, 10, "map contribution threshold [m]"),
		NUM(contribute_theta_smooth_s, 0, 600, "θ averaging for map contributions [s]"),
		NUM(contribute_theta_gap_s, 0, 600, "θ averaging restarts after this gap [s]"),
		NUM(contribute_theta_jump_deg, 0, 180, "θ averaging restarts at this jump [deg]"),
	};
	return t;
}

} // namespace

const std::vector<ConfigKey> &estimator_config_keys()
{
	static const std::vector<ConfigKey> keys = [] {
		std::vector<ConfigKey> k;
		for (const auto &e : table()) {
			k.push_back(e.key);
		}
		return k;
	}();
	return keys;
}

std::string set_estimator_config(EstimatorConfig &cfg, const std::string &key,
				 const std::string &value)
{
	for (const auto &e : table()) {
		if (key != e.key.name) {
			continue;
		}
		char *end = nullptr;
		errno = 0;
		const double v = std::strtod(value.c_str(), &end);
		if (value.empty() || *end != '\0' || errno == ERANGE || !std::isfinite(v) ||
		    v < e.min || v > e.max) {
			return "expected a number in [" + std::to_string(e.min) + ", " +
			       std::to_string(e.max) + "], got '" + value + "'";
		}
		e.set(cfg, v);
		return {};
	}
	return "unknown key";
}

std::string get_estimator_config(const EstimatorConfig &cfg, const std::string &key)
{
	for (const auto &e : table()) {
		if (key == e.key.name) {
			return format_config_number(e.get(cfg));
		}
	}
	return {};
}

std::string format_config_number(double v)
{
	// The shortest text that reads back as exactly @p v (1/0.98 is 1.0204081632653061).
	char b[32];
	const auto r = std::to_chars(b, b + sizeof b, v);
	return std::string(b, r.ptr);
}

} // namespace lodestone
