// SPDX-License-Identifier: BSD-3-Clause
//
// lodestone eval --scenario cafe|office|large|all --seeds N [--radio] --json FILE --plots DIR
//                [--first-seed S] [--threads N] [--time-scale X] [--max-starts N]
//                [--set KEY=VALUE ...] [--quiet]
// The paper's evaluation (§V) on simulated worlds (eval/eval.hpp): a progress bar on stderr, a
// table on stdout putting each figure beside the paper's number, the summary JSON, and with
// --plots the figures as PNG and SVG (Fig. 7b/c, 9a, 9b, 10) drawn by eval/plots.py
// (python3-matplotlib). Exit 0 when everything ran, whether or not the goals were met (the
// JSON's "goals" and the table say); 1 when a plot could not be drawn; 2 on bad usage.
#include <cstdio>
#include <cstdlib>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include "cli/common.hpp"
#include "core/config_keys.hpp"
#include "eval/eval.hpp"
#include "io/error.hpp"

#ifndef LODESTONE_PLOT_SCRIPT_SRC
#define LODESTONE_PLOT_SCRIPT_SRC ""
#endif
#ifndef LODESTONE_PLOT_SCRIPT_DATA
#define LODESTONE_PLOT_SCRIPT_DATA ""
#endif

namespace lodestone::cli
{

namespace
{

bool exists(const std::string &p)
{
	struct stat st {
	};
	return !p.empty() && ::stat(p.c_str(), &st) == 0;
}

std::string plot_script()
{
	if (const char *e = std::getenv("LODESTONE_PLOT_SCRIPT"); e && exists(e)) {
		return e;
	}
	for (const char *p : {LODESTONE_PLOT_SCRIPT_SRC, LODESTONE_PLOT_SCRIPT_DATA}) {
		if (exists(p)) {
			return p;
		}
	}
	return "";
}

} // namespace

bool draw_plots(const std::string &data, const std::string &dir, bool quiet)
{
	const std::string script = plot_script();
	if (script.empty()) {
		std::fprintf(stderr, "lodestone eval: the plot script (eval/plots.py) is not "
				     "installed\n");
		return false;
	}
	const pid_t pid = fork();
	if (pid == 0) {
		const char *py = exists("/usr/bin/python3") ? "/usr/bin/python3" : "python3";
		execlp(py, py, script.c_str(), data.c_str(), dir.c_str(),
		       quiet ? "--quiet" : nullptr, static_cast<char *>(nullptr));
		_exit(127);
	}
	int st = 0;
	if (pid < 0 || waitpid(pid, &st, 0) < 0 || !WIFEXITED(st) || WEXITSTATUS(st) != 0) {
		std::fprintf(stderr, "lodestone eval: drawing the plots failed (needs "
				     "python3-matplotlib: make deps)\n");
		return false;
	}
	return true;
}

int cmd_eval(int argc, char **argv)
{
	const Args a("lodestone eval", argc, argv, 2,
		     {{"scenario", true},
		      {"seeds", true},
		      {"radio", false},
		      {"json", true},
		      {"plots", true},
		      {"first-seed", true},
		      {"threads", true},
		      {"time-scale", true},
		      {"max-starts", true},
		      {"set", true, true},
		      {"quiet", false}});
	eval::Options o;
	const std::string sc = a.required("scenario");
	if (sc == "all") {
		o.scenarios = {"cafe", "office", "large"};
	} else {
		o.scenarios = {sc};
	}
	for (const auto &name : o.scenarios) {
		try {
			(void)world::find_scenario(name);
		} catch (const world::ScenarioError &e) {
			throw UsageError(std::string("lodestone eval: --scenario: ") + e.what() +
					 " or all");
		}
	}
	o.seeds = static_cast<int>(a.integer("seeds", 10, 1, 1000));
	o.first_seed = static_cast<std::uint64_t>(a.integer("first-seed", 1, 0, 1ll << 40));
	o.radio = a.has("radio");
	o.threads = static_cast<int>(a.integer("threads", 2, 1, 64));
	o.time_scale = a.number("time-scale", 1.0);
	if (!(o.time_scale >= 0.05 && o.time_scale <= 10)) {
		throw UsageError("lodestone eval: --time-scale: expected a factor in [0.05, 10]");
	}
	o.max_starts = static_cast<int>(a.integer("max-starts", 0, 0, 100000));
	// an estimator configuration other than the site's (lodestoned --config-keys, without the
	// "estimator." prefix): to evaluate a change before making it the default
	for (const auto &kv : a.all("set")) {
		const auto eq = kv.find('=');
		EstimatorConfig probe;
		const std::string err =
			eq == std::string::npos
				? "expected KEY=VALUE"
				: set_estimator_config(probe, kv.substr(0, eq), kv.substr(eq + 1));
		if (!err.empty()) {
			throw UsageError("lodestone eval: --set " + kv + ": " += err);
		}
		o.estimator_set.emplace_back("estimator." + kv.substr(0, eq), kv.substr(eq + 1));
	}
	const std::string json = a.required("json");
	const bool quiet = a.has("quiet");
	eval::Result r;
	try {
		Progress prog("eval " + sc + (o.radio ? " (radio)" : ""));
		r = eval::run(o, [&](double f) { prog(f); });
	} catch (const world::ScenarioError &e) {
		throw io::InputError("scenario", 0, e.what());
	}
	FILE *f = std::fopen(json.c_str(), "w");
	if (!f) {
		throw io::InputError(json, 0, "cannot create");
	}
	eval::write_json(r, o, f);
	if (std::fclose(f) != 0) {
		throw io::InputError(json, 0, "write failed");
	}
	if (!quiet) {
		eval::print_table(r, stdout);
	}
	int rc = 0;
	if (a.has("plots")) {
		const std::string dir = a.required("plots");
		::mkdir(dir.c_str(), 0755);
		const std::string data = dir + "/eval-data.json";
		FILE *d = std::fopen(data.c_str(), "w");
		if (!d) {
			throw io::InputError(data, 0, "cannot create");
		}
		eval::write_plot_data(r, d);
		std::fclose(d);
		rc = draw_plots(data, dir, quiet) ? 0 : 1;
		if (rc == 0 && !quiet) {
			std::printf("\nplots: %s/*.png and *.svg\n", dir.c_str());
		}
	}
	if (!quiet) {
		std::printf("json: %s (%.1f s)\n", json.c_str(), r.wall_s);
	}
	return rc;
}

} // namespace lodestone::cli
