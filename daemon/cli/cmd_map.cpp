// SPDX-License-Identifier: BSD-3-Clause
//
// lodestone map build --format slam3d --trace DIR [--trace DIR ...] [--cell 0.3]
//                     [--particles N] [--seed S] [--start-at T] [--stop-at T]
//                     [--exclude-time FROM:TO ...] --out MAP
// Localize each trace with the production estimator (no map) and build the magnetic map from
// what converged sessions observed (paper §IV Steps 1-4).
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
	std::uint32_t session = 1;
	for (const auto &dir : dirs) {
		const io::Trace tr = io::read_slam3d(dir);
		Estimator est(cfg, tr.beacons, nullptr);
		Progress prog("map " + dir);
		io::replay(
			tr, est, opt, [](const PoseOutput &) {}, [&](double f) { prog(f); });
		std::size_t n = 0;
		for (auto o : est.take_contributions()) {
			o.session = session;
			map.add(o);
			n++;
		}
		if (!a.has("quiet")) {
			std::fprintf(stderr, "map: %s: %zu observations\n", dir.c_str(), n);
		}
		session++;
	}
	io::write_magmap(map, out);
	if (!a.has("quiet")) {
		std::fprintf(stderr, "map: %zu cells of %.2f m written to %s\n", map.cells(),
			     mp.cell_m, out.c_str());
	}
	return 0;
}

} // namespace lodestone::cli
