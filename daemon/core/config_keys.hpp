// SPDX-License-Identifier: BSD-3-Clause
//
// Every estimator tunable by name, for config files ("estimator.range_sigma_m = 0.08") and the
// CLI's --set. One table, so the daemon's config file and the tools accept the same keys.
#pragma once

#include <string>
#include <vector>

#include "core/estimator.hpp"

namespace lodestone
{

struct ConfigKey {
	const char *name;
	const char *help;
};

/// All keys, in documentation order.
const std::vector<ConfigKey> &estimator_config_keys();

/**
 * Set @p key to @p value in @p cfg.
 * @return empty on success, else why not ("unknown key", "expected a number in [a, b]")
 */
std::string set_estimator_config(EstimatorConfig &cfg, const std::string &key,
				 const std::string &value);

/// @p key's value in @p cfg as set_estimator_config reads it back exactly; empty if unknown.
std::string get_estimator_config(const EstimatorConfig &cfg, const std::string &key);

/// The shortest decimal text that reads back as exactly @p v.
std::string format_config_number(double v);

} // namespace lodestone
