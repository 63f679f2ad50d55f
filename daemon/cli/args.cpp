// SPDX-License-Identifier: BSD-3-Clause
#include "cli/args.hpp"

#include <cerrno>
#include <cmath>
#include <cstdlib>

namespace lodestone::cli
{

namespace
{

// What each command is for, shown above its option list by --help. The option list itself is
// generated from the command's OptionSpec table, so it cannot drift from what is accepted.
struct Synopsis {
	const char *command;
	const char *text;
};

constexpr Synopsis kSynopses[] = {
	{"lodestone replay",
	 "Localize a recorded trace offline with the production estimator.\n"
	 "  lodestone replay --format slam3d --trace DIR [--exclude-beacon ID] [--map FILE]\n"
	 "      [--start-at T] [--particles N] [--seed S] [--scalar fixed|double] --out FILE.csv\n"
	 "  lodestone replay --format lodestone (--trace FILE.lsr | --store FILE.db --session ID)\n"
	 "      [--map FILE] [--set KEY=VALUE ...] --out FILE.csv\n"
	 "Rows: t,x,y,z,theta,status,sigma_xy,sigma_theta (status 0 initializing, 1 converging,\n"
	 "2 tracking, 3 lost). --set takes the estimator keys `lodestoned --config-keys` lists."},
	{"lodestone map build",
	 "Localize each trace and build a magnetic map from the converged parts; each further\n"
	 "pass localizes again with the previous pass's map (--passes, default 3). Each trace's\n"
	 "residual hard iron is fitted and kept in the map as a device calibration\n"
	 "(--hard-iron fit|off, default fit).\n"
	 "  lodestone map build --format slam3d --trace DIR [--trace DIR ...] [--cell 0.3] --out "
	 "MAP"},
	{"lodestone device add",
	 "Register a device; prints its token on stdout and nothing else.\n"
	 "  lodestone device add --store FILE.db --id NAME [--role phone|console|admin]"},
	{"lodestone device list", "List devices: lodestone device list --store FILE.db"},
	{"lodestone device revoke",
	 "Revoke a device's token (its map contributions are rolled back)."},
	{"lodestone beacon import", "Import the beacon map (id, position, antenna delays)."},
	{"lodestone beacon list",
	 "List the beacon map; with --health, each beacon's latest health instead: status (ok,\n"
	 "stale after --stale seconds, default 10, never heard, not-in-map), age, uptime, "
	 "exchange\n"
	 "success, faults, temperature, voltage and the configuration version it runs.\n"
	 "  lodestone beacon list --store FILE.db [--health [--stale S]]"},
	{"lodestone phone",
	 "Simulate phones against lodestoned.\n"
	 "  lodestone phone --connect HOST:PORT --token TOKEN (--format slam3d --trace DIR |\n"
	 "      --scenario NAME) [--speed X] [--count N] [--out FILE.csv]\n"
	 "Prints one JSON line at exit: sent, received, lost, misordered, latency_p99_ms, ..."},
	{"lodestone recording list", "List session recordings: --store FILE.db"},
	{"lodestone recording export", "Write a session recording to a .lsr file."},
	{"lodestoned",
	 "The gateway service; serves until SIGTERM, a missing store is created.\n"
	 "  lodestoned --listen HOST:PORT --store FILE.db [--config FILE] [--mqtt HOST:PORT]\n"
	 "  lodestoned --config-keys    list the configuration file's keys"},
};

// One message from its pieces (one allocation, no temporaries).
template <class... T> std::string cat(const T &...parts)
{
	std::string m;
	(m.append(parts), ...);
	return m;
}

std::string help_text(const std::string &command, const std::vector<OptionSpec> &spec)
{
	std::string t;
	for (const auto &s : kSynopses) {
		if (command == s.command) {
			t += s.text;
			t += "\n";
		}
	}
	if (t.empty()) {
		t = cat("usage: ", command, " [OPTIONS]\n");
	}
	t += "options:\n";
	for (const auto &o : spec) {
		t += cat("  --", o.name, o.takes_value ? " VALUE" : "",
			 o.repeatable ? "  (repeatable)" : "", "\n");
	}
	t += "  --help\n";
	return t;
}

} // namespace

Args::Args(const std::string &command, int argc, char **argv, int first,
	   const std::vector<OptionSpec> &spec)
    : command_(command)
{
	for (int i = first; i < argc; i++) {
		std::string a = argv[i];
		if (a == "--help" || a == "-h") {
			throw HelpRequested(help_text(command, spec));
		}
		if (a.rfind("--", 0) != 0 || a.size() < 3) {
			throw UsageError(cat(command, ": unexpected argument '", a, "'"));
		}
		std::string name = a.substr(2), value;
		const auto eq = name.find('=');
		bool inline_value = eq != std::string::npos;
		if (inline_value) {
			value = name.substr(eq + 1);
			name = name.substr(0, eq);
		}
		const OptionSpec *s = nullptr;
		for (const auto &o : spec) {
			if (name == o.name) {
				s = &o;
			}
		}
		if (!s) {
			throw UsageError(cat(command, ": unknown option --", name));
		}
		if (s->takes_value && !inline_value) {
			if (i + 1 >= argc) {
				throw UsageError(cat(command, ": --", name, " needs a value"));
			}
			value = argv[++i];
		} else if (!s->takes_value && inline_value) {
			throw UsageError(cat(command, ": --", name, " takes no value"));
		}
		if (!s->repeatable && values_.count(name)) {
			throw UsageError(cat(command, ": --", name, " given twice"));
		}
		values_.emplace(name, value);
	}
}

const std::string &Args::required(const std::string &name) const
{
	auto it = values_.find(name);
	if (it == values_.end()) {
		throw UsageError(cat(command_, ": --", name, " is required"));
	}
	return it->second;
}

std::string Args::get(const std::string &name, const std::string &dflt) const
{
	auto it = values_.find(name);
	return it == values_.end() ? dflt : it->second;
}

std::vector<std::string> Args::all(const std::string &name) const
{
	std::vector<std::string> v;
	auto r = values_.equal_range(name);
	for (auto it = r.first; it != r.second; ++it) {
		v.push_back(it->second);
	}
	return v;
}

double Args::number(const std::string &name, double dflt) const
{
	auto it = values_.find(name);
	if (it == values_.end()) {
		return dflt;
	}
	char *end = nullptr;
	errno = 0;
	const double v = std::strtod(it->second.c_str(), &end);
	if (it->second.empty() || *end != '\0' || errno == ERANGE || !std::isfinite(v)) {
		throw UsageError(
			cat(command_, ": --", name, ": expected a number, got '", it->second, "'"));
	}
	return v;
}

long long Args::integer(const std::string &name, long long dflt, long long min, long long max) const
{
	auto it = values_.find(name);
	if (it == values_.end()) {
		return dflt;
	}
	char *end = nullptr;
	errno = 0;
	const long long v = std::strtoll(it->second.c_str(), &end, 10);
	if (it->second.empty() || *end != '\0' || errno == ERANGE || v < min || v > max) {
		throw UsageError(cat(command_, ": --", name, ": expected an integer in [",
				     std::to_string(min), ", ", std::to_string(max), "], got '",
				     it->second, "'"));
	}
	return v;
}

std::string Args::choice(const std::string &name, const std::vector<std::string> &choices,
			 const std::string &dflt) const
{
	std::string v = get(name, dflt);
	for (const auto &c : choices) {
		if (v == c) {
			return v;
		}
	}
	std::string all;
	for (const auto &c : choices) {
		all += (all.empty() ? "" : "|") + c;
	}
	throw UsageError(cat(command_, ": --", name, ": expected ", all, ", got '", v, "'"));
}

} // namespace lodestone::cli
