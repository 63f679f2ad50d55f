// SPDX-License-Identifier: BSD-3-Clause
#include "service/log.hpp"

#include <cstdio>

namespace lodestone::service
{

namespace
{
// The one piece of process state in the service: where the stderr sink's threshold is.
std::atomic<int> g_level{1}; // NOLINT
} // namespace

void set_log_level(int level)
{
	g_level.store(level);
}

bool log_enabled(Level l)
{
	return static_cast<int>(l) <= g_level.load(std::memory_order_relaxed);
}

void log(Level l, const char *fmt, ...)
{
	if (!log_enabled(l)) {
		return;
	}
	char line[1024];
	va_list ap;
	va_start(ap, fmt);
	std::vsnprintf(line, sizeof(line), fmt, ap);
	va_end(ap);
	static const char *names[] = {"error", "info", "debug"};
	std::fprintf(stderr, "lodestoned: %s: %s\n", names[static_cast<int>(l)], line);
}

} // namespace lodestone::service
