// SPDX-License-Identifier: BSD-3-Clause
//
// The daemon's log: one line per event on stderr, "lodestoned: LEVEL: text". Thread-safe
// (one fprintf per line; stderr is unbuffered).
#pragma once

#include <atomic>
#include <cstdarg>

namespace lodestone::service
{

enum class Level {
	error = 0,
	info = 1,
	debug = 2
};

/// The level lines must reach to be printed (process-wide: the log is the one shared sink).
void set_log_level(int level);
bool log_enabled(Level l);
void log(Level l, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

} // namespace lodestone::service
