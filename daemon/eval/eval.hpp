// SPDX-License-Identifier: BSD-3-Clause
//
// The paper's evaluation (§V) on simulated worlds: for each scenario and seed, mapping walkers
// localize with the production estimator and no map (location error, Fig. 9a) while their
// converged sessions build the magnetic map (§IV Steps 1-4); a further walker then starts the
// app afresh at every test point it stops at, once per map kind — the 30 cm map, a 3 m map and
// a constant-field map (Fig. 9b) — and the heading a second later is its orientation
// acquisition error; with the 30 cm map, the time until position and heading are within
// 0.5 m and 10° is its time to fix. The field's spatial variation (Fig. 7) and the map's
// per-cell mean and standard deviation (Fig. 10) come from the same worlds.
//
// Runs the estimator core exactly as the daemon does (EstimatorConfig defaults, except the
// site's range-bias calibration). Deterministic for its options; jobs run on worker threads
// and are merged in order.
#pragma once

#include <cstdint>
#include <cstdio>
#include <functional>
#include <string>
#include <vector>

#include "core/estimator.hpp"
#include "world.hpp"

namespace lodestone::eval
{

enum MapKind : int {
	grid30 = 0,
	grid300 = 1,
	constant = 2,
	kMapKinds = 3
};
const char *map_kind_name(int k);

struct Options {
	std::vector<std::string> scenarios; ///< names (cafe, office, large) or .scn paths
	int seeds = 10;
	std::uint64_t first_seed = 1;
	bool radio = false;     ///< ranges from the firmware on simulated DW1000s
	double acquire_s = 1.0; ///< heading acquisition: this long after a fresh start
	double window_s = 10;   ///< a fresh start is followed this long
	double fix_pos_m = 0.5, fix_heading_deg = 10;
	double fix_hold_s = 0.5; ///< ... and a fix must hold this long
	double time_scale = 1.0; ///< < 1 shortens every walk (smoke tests)
	int max_starts = 0;      ///< fresh starts per seed at most (0: every stop)
	int threads = 2;
	EstimatorConfig estimator{}; ///< production defaults
	/// applied after the site's gateway configuration: ("estimator.KEY", value)
	std::vector<std::pair<std::string, std::string>> estimator_set;
};

/// One cell of a map for the Fig. 10 heatmaps.
struct CellOut {
	double x, y;              ///< centre [m]
	double mean_deg, std_deg; ///< circular mean and standard deviation of the direction
	double n;
};

struct SeedResult {
	std::uint64_t seed = 0;
	bool radio = false;                ///< ranges came from the radio level
	std::vector<double> loc_err_m;     ///< 3-D error at the mapping walkers' test-point stops
	std::vector<double> loc_err_all_m; ///< at every VIO sample once converged
	std::vector<double> loc_err_2d_m;  ///< horizontal part of loc_err_m
	/// acquisition error per fresh start where the 30 cm map covers the spot (the paper's
	/// premise: "once the magnetic field is mapped"), and at every fresh start
	std::vector<double> heading_err_deg[kMapKinds], heading_err_all_deg[kMapKinds];
	std::vector<double> fix_s; ///< time to fix per fresh start (all of them)
	/// mapping sessions: heading error acquire_s after each AR session restart past skip_s
	std::vector<double> restart_heading_err_deg;
	/// ... and at the last VIO sample before each of those restarts (NaN: not yet initialized)
	std::vector<double> restart_heading_before_deg;
	int starts = 0, starts_on_map = 0, no_fix = 0;
	world::FieldVariation variation;
	std::vector<CellOut> cells; ///< the 30 cm map
	std::uint64_t ranges = 0, ranges_nlos = 0, vio_jumps = 0, vio_restarts = 0,
		      observations = 0;
	double wall_s = 0;
};

struct SiteResult {
	std::string name, about;
	double area_m2 = 0;
	std::size_t beacons = 0;
	std::vector<SeedResult> seeds;
	// pooled over seeds
	std::vector<double> loc_err_m, loc_err_all_m, loc_err_2d_m, heading_err_deg[kMapKinds],
		heading_err_all_deg[kMapKinds], fix_s, restart_heading_err_deg,
		restart_heading_before_deg;
	world::FieldVariation variation;
	std::vector<double> map_std_deg;
	int starts = 0, starts_on_map = 0, no_fix = 0;
	// plan of the floor for the plots
	world::Scenario scenario;
};

struct Result {
	std::vector<SiteResult> sites;
	double wall_s = 0;
	bool radio = false;
	int seeds = 0;
};

/**
 * Run every scenario for every seed. @p progress (may be empty) gets the fraction done, from
 * the calling thread. @throws world::ScenarioError for a bad scenario
 */
Result run(const Options &opt, const std::function<void(double)> &progress = {});

/// One site and seed (what run() does per job).
SeedResult run_one(const world::Scenario &sc, std::uint64_t seed, const Options &opt);

/// The summary JSON (keys in README): per site location_p80_m, heading_p80_deg per map kind,
/// time_to_fix_p80_s, variation_30cm_p50_deg, variation_30cm_p95_deg, ... and the goals.
void write_json(const Result &r, const Options &opt, FILE *f);
/// Everything the plots need (CDF samples, variation curves, map cells, floor plans).
void write_plot_data(const Result &r, FILE *f);
/// The printed table: each figure beside the paper's number and the goal.
void print_table(const Result &r, FILE *f);

struct Goal {
	std::string name;
	double value, limit;
	bool at_most; ///< value <= limit (else value >= limit)
	bool ok;
};
/// The "must show" list, evaluated on @p r.
std::vector<Goal> goals(const Result &r);

} // namespace lodestone::eval
