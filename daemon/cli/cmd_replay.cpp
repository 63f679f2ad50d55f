// SPDX-License-Identifier: BSD-3-Clause
//
// lodestone replay --format slam3d --trace DIR [--exclude-beacon ID] [--map FILE]
//                  [--start-at T] [--particles N] [--seed S] [--scalar fixed|double]
//                  --out FILE.csv
// Localize a recorded trace offline with the production estimator; one CSV row per VIO sample
// once initialized (columns in io/replay.hpp). Counters of skipped input go to stderr.
#include <cstdio>
#include <memory>

#include "io/error.hpp"

#include "cli/common.hpp"
#include "io/magmap_file.hpp"
#include "io/replay.hpp"

namespace lodestone::cli
{

int cmd_replay(int argc, char **argv)
{
	const Args a("lodestone replay", argc, argv, 2,
		     {{"format", true},
		      {"trace", true},
		      {"exclude-beacon", true},
		      {"map", true},
		      {"start-at", true},
		      {"stop-at", true},
		      {"particles", true},
		      {"seed", true},
		      {"scalar", true},
		      {"out", true},
		      {"quiet", false},
		      {"set", true, true},
		      {"diag", true}});
	a.choice("format", {"slam3d"}, "slam3d");
	const std::string dir = a.required("trace");
	const std::string out = a.required("out");
	EstimatorConfig cfg = estimator_config(a);
	io::ReplayOptions opt;
	if (a.has("exclude-beacon")) {
		opt.exclude_beacon =
			static_cast<std::uint32_t>(a.integer("exclude-beacon", 0, 0, 0xFFFFFFFFll));
	}
	opt.start_at = a.number("start-at", -1e300);
	opt.stop_at = a.number("stop-at", 1e300);
	std::unique_ptr<MagMap> map;
	if (a.has("map")) {
		map = std::make_unique<MagMap>(io::read_magmap(a.required("map")));
	}
	const io::Trace tr = io::read_slam3d(dir);
	const auto beacons = io::replay_beacons(tr, opt);
	if (beacons.empty()) {
		throw UsageError("lodestone replay: no beacons left after --exclude-beacon");
	}
	Estimator est(cfg, beacons, map.get());
	io::PoseCsv csv(out);
	// --diag FILE: the estimator's inner state per row, for people tuning or debugging it
	FILE *diag = nullptr;
	if (a.has("diag")) {
		diag = std::fopen(a.required("diag").c_str(), "w");
		if (!diag) {
			throw io::InputError(a.required("diag"), 0, "cannot create");
		}
		std::fprintf(diag, "t,scale,sigma_z,status\n");
	}
	std::size_t rows = 0;
	PoseOutput last{};
	{
		Progress prog("replay");
		io::replay(
			tr, est, opt,
			[&](const PoseOutput &p) {
				csv.write(p);
				rows++;
				last = p;
				if (diag) {
					std::fprintf(diag, "%.6f,%.4f,%.4f,%d\n", p.t, p.scale,
						     p.sigma_z, static_cast<int>(p.status));
				}
			},
			[&](double f) { prog(f); });
	}
	csv.close();
	if (diag) {
		std::fclose(diag);
	}
	if (!a.has("quiet")) {
		const auto &c = est.counters();
		std::fprintf(
			stderr,
			"replay: %zu rows; ranges %llu (applied %llu, gated %llu, garbage %llu, "
			"unknown beacon %llu); vio jumps %llu, resets %llu; heading updates %llu; "
			"resamples %llu, re-initializations %llu; unsorted input rows %llu\n",
			rows, (unsigned long long)c.ranges, (unsigned long long)c.ranges_applied,
			(unsigned long long)c.ranges_gated, (unsigned long long)c.ranges_garbage,
			(unsigned long long)c.ranges_unknown_beacon,
			(unsigned long long)c.vio_jumps, (unsigned long long)c.vio_resets,
			(unsigned long long)c.heading_updates, (unsigned long long)c.resamples,
			(unsigned long long)c.reinits, (unsigned long long)tr.unsorted_rows);
		std::fprintf(stderr,
			     "replay: final VIO scale %.4f; magnetometer %llu samples (%llu "
			     "rejected, %llu "
			     "disturbed windows, %llu heading lookups off the map)\n",
			     last.scale, (unsigned long long)c.mag,
			     (unsigned long long)c.mag_rejected,
			     (unsigned long long)c.mag_windows_disturbed,
			     (unsigned long long)c.heading_no_map);
	}
	return 0;
}

} // namespace lodestone::cli
