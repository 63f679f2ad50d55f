// SPDX-License-Identifier: BSD-3-Clause
#include "cli/args.hpp"

#include <cerrno>
#include <cmath>
#include <cstdlib>

namespace lodestone::cli
{

Args::Args(const std::string &command, int argc, char **argv, int first,
	   const std::vector<OptionSpec> &spec)
    : command_(command)
{
	for (int i = first; i < argc; i++) {
		std::string a = argv[i];
		if (a.rfind("--", 0) != 0 || a.size() < 3) {
			throw UsageError(command + ": unexpected argument '" + a + "'");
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
			throw UsageError(command + ": unknown option --" + name);
		}
		if (s->takes_value && !inline_value) {
			if (i + 1 >= argc) {
				throw UsageError(command + ": --" + name + " needs a value");
			}
			value = argv[++i];
		} else if (!s->takes_value && inline_value) {
			throw UsageError(command + ": --" + name + " takes no value");
		}
		if (!s->repeatable && values_.count(name)) {
			throw UsageError(command + ": --" + name + " given twice");
		}
		values_.emplace(name, value);
	}
}

const std::string &Args::required(const std::string &name) const
{
	auto it = values_.find(name);
	if (it == values_.end()) {
		throw UsageError(command_ + ": --" + name + " is required");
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
		throw UsageError(command_ + ": --" + name + ": expected a number, got '" +
				 it->second + "'");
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
		throw UsageError(command_ + ": --" + name + ": expected an integer in [" +
				 std::to_string(min) + ", " + std::to_string(max) + "], got '" +
				 it->second + "'");
	}
	return v;
}

std::string Args::choice(const std::string &name, const std::vector<std::string> &choices,
			 const std::string &dflt) const
{
	const std::string v = get(name, dflt);
	for (const auto &c : choices) {
		if (v == c) {
			return v;
		}
	}
	std::string all;
	for (const auto &c : choices) {
		all += (all.empty() ? "" : "|") + c;
	}
	throw UsageError(command_ + ": --" + name + ": expected " + all + ", got '" + v + "'");
}

} // namespace lodestone::cli
