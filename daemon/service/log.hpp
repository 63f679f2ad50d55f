// SPDX-License-Identifier: BSD-3-Clause
//
// The daemon's log: one line per event on stderr, "lodestoned: LEVEL: text". Thread-safe
// (one fprintf per line; stderr is unbuffered).
#pragma once

#include <cstdio>

namespace lodestone::service
{

enum class Level {
	error = 0,
	info = 1,
	debug = 2
};

/// The level lines must reach to be printed (process-wide: the log is the one shared sink).
void set_log_level(int level);
/// The name each line starts with (default "lodestoned"); a string that outlives the process.
void set_log_program(const char *name);
bool log_enabled(Level l);
/// Print one formatted line (no varargs: a template over snprintf).
void log_line(Level l, const char *text);

template <class... A> void log(Level l, const char *fmt, A... args)
{
	if (!log_enabled(l)) {
		return;
	}
	char line[1024];
	if constexpr (sizeof...(A) == 0) {
		std::snprintf(line, sizeof(line), "%s", fmt);
	} else {
		std::snprintf(line, sizeof(line), fmt, args...);
	}
	log_line(l, line);
}

} // namespace lodestone::service
