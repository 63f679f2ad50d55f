// SPDX-License-Identifier: BSD-3-Clause
#include "cli/common.hpp"

#include <cstdio>

#include "core/config_keys.hpp"
#include <unistd.h>

namespace lodestone::cli
{

EstimatorConfig estimator_config(const Args &a)
{
	EstimatorConfig c;
	c.particles = static_cast<std::size_t>(a.integer("particles", 10000, 1, 1 << 17));
	c.seed = static_cast<std::uint64_t>(a.integer("seed", 1, 0, (1ll << 62)));
	c.scalar = a.choice("scalar", {"fixed", "double"}, "fixed") == "fixed" ? Scalar::fixed
									       : Scalar::dbl;
	for (const auto &kv : a.all("set")) {
		const auto eq = kv.find('=');
		if (eq == std::string::npos) {
			throw UsageError(a.command() + ": --set: expected KEY=VALUE, got '" + kv +
					 "'");
		}
		const std::string err =
			set_estimator_config(c, kv.substr(0, eq), kv.substr(eq + 1));
		if (!err.empty()) {
			throw UsageError(a.command() + ": --set " + kv.substr(0, eq) + ": " + err);
		}
	}
	return c;
}

Progress::Progress(std::string label) : label_(std::move(label)), tty_(isatty(2) != 0)
{
}

Progress::~Progress()
{
	if (tty_ && last_ >= 0) {
		std::fprintf(stderr, "\r\033[K");
	}
}

void Progress::operator()(double fraction)
{
	const int pct = static_cast<int>(fraction * 100);
	if (!tty_ || pct == last_) {
		return;
	}
	last_ = pct;
	const int bar = pct / 4;
	std::fprintf(stderr, "\r%s [%.*s%*s] %3d%%", label_.c_str(), bar,
		     "#########################", 25 - bar, "", pct);
}

} // namespace lodestone::cli
