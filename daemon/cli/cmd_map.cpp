// SPDX-License-Identifier: BSD-3-Clause
//
// lodestone map build --format slam3d --trace DIR [--trace DIR ...] [--cell 0.3]
//                     [--particles N] [--seed S] [--start-at T] [--stop-at T]
//                     [--exclude-time FROM:TO ...] [--passes N] --out MAP
// Localize each trace with the production estimator (no map) and build the magnetic map from
// what converged sessions observed (paper §IV Steps 1-4). Each further pass (--passes, default 2)
// localizes the traces again with the previous pass's map for heading and builds the map anew
// from that pass's contributions: a session that knows its heading from the start converges
// sooner and contributes where the map-less pass was still converging. On cic/0 two passes map
// 9-28% more cells and raise heading acquisition from other data (test/eval/heading_eval.py,
// seeds 1 and 2) from 75/68% to 77/73% (other half) and 85/81% to 90/86% (leave-out); a third
// pass does not help (71% / 87%, seed 1).
#include <cstdio>

#include "cli/common.hpp"
#include "io/error.hpp"
#include "io/magmap_file.hpp"
#include "io/replay.hpp"

namespace lodestone::cli
{

int cmd_map(int argc, char **argv)
{
	if (argc < 3 || std::string(argv[2]) != "build") {
		throw UsageError(
			"usage: lodestone map build --format slam3d --trace DIR [--trace DIR ...] "
			"[--cell 0.3] --out MAP");
	}
	const Args a("lodestone map build", argc, argv, 3,
		     {{"format", true},
		      {"trace", true, true},
		      {"cell", true},
		      {"particles", true},
		      {"seed", true},
		      {"scalar", true},
		      {"out", true},
		      {"quiet", false},
		      {"start-at", true},
		      {"stop-at", true},
		      {"exclude-time", true, true},
		      {"passes", true},
		      {"set", true, true}});
	a.choice("format", {"slam3d"}, "slam3d");
	const auto dirs = a.all("trace");
	if (dirs.empty()) {
		throw UsageError("lodestone map build: at least one --trace is required");
	}
	const std::string out = a.required("out");
	MagMap::Params mp;
	mp.cell_m = a.number("cell", 0.3);
	if (!(mp.cell_m > 0.01 && mp.cell_m < 100)) {
		throw UsageError("lodestone map build: --cell: expected metres in (0.01, 100)");
	}
	MagMap map(mp);
	EstimatorConfig cfg = estimator_config(a);
	io::ReplayOptions opt; // --start-at / --stop-at: use part of each trace (cross-validation)
	opt.start_at = a.number("start-at", -1e300);
	opt.stop_at = a.number("stop-at", 1e300);
	for (const auto &w : a.all("exclude-time")) {
		const auto colon = w.find(':');
		double from = 0, to = 0;
		if (colon == std::string::npos || !io::parse_double(w.substr(0, colon), from) ||
		    !io::parse_double(w.substr(colon + 1), to) || !(to > from)) {
			throw UsageError("lodestone map build: --exclude-time: expected FROM:TO "
					 "with FROM < TO, "
					 "got '" +
					 w + "'");
		}
		opt.exclude.emplace_back(from, to);
	}
	const double passes = a.number("passes", 2);
	if (!(passes >= 1 && passes <= 10 && passes == static_cast<int>(passes))) {
		throw UsageError("lodestone map build: --passes: expected 1..10");
	}
	std::vector<io::Trace> traces;
	traces.reserve(dirs.size());
	for (const auto &dir : dirs) {
		traces.push_back(io::read_slam3d(dir));
	}
	for (int pass = 1; pass <= static_cast<int>(passes); pass++) {
		MagMap next(mp);
		std::uint32_t session = 1;
		for (const auto &tr : traces) {
			Estimator est(cfg, tr.beacons, pass > 1 ? &map : nullptr);
			Progress prog(passes > 1 ? "map pass " + std::to_string(pass) + " " + tr.dir
						 : "map " + tr.dir);
			io::replay(
				tr, est, opt, [](const PoseOutput &) {},
				[&](double f) { prog(f); });
			std::size_t n = 0;
			for (auto o : est.take_contributions()) {
				o.session = session;
				next.add(o);
				n++;
			}
			if (!a.has("quiet")) {
				std::fprintf(
					stderr, "map: %s: %zu observations%s\n", tr.dir.c_str(), n,
					passes > 1
						? (" (pass " + std::to_string(pass) + ")").c_str()
						: "");
			}
			session++;
		}
		map = std::move(next);
	}
	io::write_magmap(map, out);
	if (!a.has("quiet")) {
		std::fprintf(stderr, "map: %zu cells of %.2f m written to %s\n", map.cells(),
			     mp.cell_m, out.c_str());
	}
	return 0;
}

} // namespace lodestone::cli
