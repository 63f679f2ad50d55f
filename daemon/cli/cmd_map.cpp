// SPDX-License-Identifier: BSD-3-Clause
//
// lodestone map build --format slam3d --trace DIR [--trace DIR ...] [--cell 0.3]
//                     [--particles N] [--seed S] [--start-at T] [--stop-at T]
//                     [--exclude-time FROM:TO ...] [--passes N] [--hard-iron fit|off] --out MAP
// Localize each trace with the production estimator (no map) and build the magnetic map from
// what converged sessions observed (paper §IV Steps 1-4). Each further pass (--passes, default 3)
// localizes the traces again with the previous pass's map for heading and builds the map anew
// from that pass's contributions: a session that knows its heading from the start converges
// sooner and contributes where the map-less pass was still converging.
// The traces must be of one site's beacon frame: a beacon in common, and the beacons two deploy
// files both list at most 1 m apart at the median (else an error names a beacon and both files;
// one beacon more than 0.1 m off is a warning).
//
// --hard-iron fit (the default): after each pass, each trace's residual hard iron is fitted on
// its contributions (fit_hard_iron), removed from them before they enter the map, and applied
// to that trace from the next pass on; the final map carries it as the trace's device
// calibration, keyed by its platform calibration state, for sessions in the same state.
//
// Heading 2 s after fresh starts on cic/0 (test/eval/heading_eval.py, seeds 1 / 2, starts within
// 10° with a map from the other half; from the trace without ±15 s around the start):
//   1 pass, no fit         75 / 68%      85 / 81%
//   2 passes, no fit       77.4 / 73%    90 / 86%   (3 passes: 71 / 87%, seed 1)
//   2 passes, fit          79.6 / 80.6%  88 / 86%
//   3 passes, fit          80.6 / 80.6%  90.3 / 88.2%
// The third pass helps once the fit is there: each pass fits what the last one left.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>

#include "cli/common.hpp"
#include "io/error.hpp"
#include "io/magmap_file.hpp"
#include "io/replay.hpp"

namespace lodestone::cli
{

namespace
{

// A trace's platform calibration state: the median of what its source's calibration subtracted.
bool platform_bias(const io::Trace &tr, const io::ReplayOptions &opt, double out[3])
{
	std::vector<double> v[3];
	for (const auto &m : tr.mag) {
		if (opt.uses(m.t) && m.has_platform_bias) {
			for (int k = 0; k < 3; k++) {
				v[k].push_back(m.platform_bias[k]);
			}
		}
	}
	if (v[0].empty()) {
		return false;
	}
	for (int k = 0; k < 3; k++) {
		auto mid = v[k].begin() + static_cast<std::ptrdiff_t>(v[k].size() / 2);
		std::nth_element(v[k].begin(), mid, v[k].end());
		out[k] = *mid;
	}
	return true;
}

// A map is of one site's beacon frame: traces of two sites would mix two frames in one map,
// each cell's direction from whichever trace walked there (compare_frames).
void check_same_site(const io::Trace &first, const io::Trace &t)
{
	if (&first == &t) {
		return;
	}
	const FrameCheck fc = compare_frames(first.beacons, first.dir + "/deploy.csv", t.beacons,
					     t.dir + "/deploy.csv");
	if (fc.other_site) {
		throw UsageError("lodestone map build: " + fc.why +
				 ": a map is of one site's beacon frame");
	}
	for (const auto &m : fc.moved) {
		std::fprintf(stderr,
			     "lodestone map: warning: %s; the map takes both as one frame\n",
			     m.c_str());
	}
}

} // namespace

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
		      {"hard-iron", true},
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
	if (!(opt.start_at < opt.stop_at)) {
		throw UsageError("lodestone map build: --start-at must come before --stop-at");
	}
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
	const double passes = a.number("passes", 3);
	if (!(passes >= 1 && passes <= 10 && passes == static_cast<int>(passes))) {
		throw UsageError("lodestone map build: --passes: expected 1..10");
	}
	const bool fit_iron = a.choice("hard-iron", {"fit", "off"}, "fit") == "fit";
	std::vector<io::Trace> traces;
	traces.reserve(dirs.size());
	for (const auto &dir : dirs) {
		traces.push_back(io::read_slam3d(dir));
		if (!traces.back().has_mag) {
			throw io::InputError(dir + "/mag.csv", 0,
					     "missing: a map is built from the magnetometer");
		}
		check_same_site(traces.front(), traces.back());
	}
	// Each trace's device hard iron, fitted on its own observations and applied from the
	// next pass on (each pass fits what is left).
	std::vector<std::array<double, 3>> iron(traces.size(), {0, 0, 0});
	std::vector<std::size_t> fitted(traces.size(), 0);
	for (int pass = 1; pass <= static_cast<int>(passes); pass++) {
		MagMap next(mp);
		std::uint32_t session = 1;
		for (const auto &tr : traces) {
			auto &b = iron[session - 1];
			EstimatorConfig tc = cfg;
			tc.mag_map_calibration = false; // this build's own fit is applied instead
			for (int k = 0; k < 3; k++) {
				tc.mag_hard_iron_ut[k] += b[k];
			}
			Estimator est(tc, tr.beacons, pass > 1 ? &map : nullptr);
			Progress prog(passes > 1 ? "map pass " + std::to_string(pass) + " " + tr.dir
						 : "map " + tr.dir);
			io::replay(
				tr, est, opt, [](const PoseOutput &) {},
				[&](double f) { prog(f); });
			auto obs = est.take_contributions();
			HardIronFit hf;
			if (fit_iron) {
				hf = fit_hard_iron(obs, mp.cell_m);
				for (int k = 0; k < 3; k++) {
					b[k] += hf.b[k];
				}
			}
			const std::size_t n = obs.size();
			fitted[session - 1] = hf.observations;
			for (auto o : obs) {
				o.session = session;
				next.add(fit_iron ? remove_hard_iron(o, hf.b) : o);
			}
			if (!a.has("quiet")) {
				std::fprintf(
					stderr, "map: %s: %zu observations%s\n", tr.dir.c_str(), n,
					passes > 1
						? (" (pass " + std::to_string(pass) + ")").c_str()
						: "");
				if (fit_iron) {
					std::fprintf(
						stderr,
						"map: %s: hard iron [%.2f, %.2f, %.2f] uT "
						"(%zu cells seen turned, field residual %.2f -> "
						"%.2f uT, information %.0f %.0f %.0f)\n",
						tr.dir.c_str(), b[0], b[1], b[2], hf.cells,
						hf.rms_before, hf.rms_after, hf.info[0], hf.info[1],
						hf.info[2]);
				}
			}
			session++;
		}
		map = std::move(next);
	}
	for (std::size_t k = 0; fit_iron && k < traces.size(); k++) {
		DeviceCalibration c;
		if (!platform_bias(traces[k], opt, c.platform_bias)) {
			continue; // a source that cannot tell calibration states apart
		}
		for (int j = 0; j < 3; j++) {
			c.hard_iron[j] = iron[k][j]; // on top of mag_hard_iron_*_ut
		}
		c.observations = static_cast<double>(fitted[k]);
		map.add_calibration(c);
	}
	io::write_magmap(map, out, traces.front().beacons);
	if (!a.has("quiet")) {
		std::fprintf(stderr, "map: %zu cells of %.2f m written to %s\n", map.cells(),
			     mp.cell_m, out.c_str());
	}
	return 0;
}

} // namespace lodestone::cli
