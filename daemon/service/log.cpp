// SPDX-License-Identifier: BSD-3-Clause
#include "service/log.hpp"

#include <atomic>
#include <cstdio>

namespace lodestone::service
{

namespace
{
// The one piece of process state in the service: where the stderr sink's threshold is.
std::atomic<int> g_level{1}; // NOLINT
// ... and the program that names each line (`lodestone console` shares the MQTT client)
std::atomic<const char *> g_program{"lodestoned"}; // NOLINT
} // namespace

void set_log_program(const char *name)
{
	g_program.store(name);
}

void set_log_level(int level)
{
	g_level.store(level);
}

bool log_enabled(Level l)
{
	return static_cast<int>(l) <= g_level.load(std::memory_order_relaxed);
}

void log_line(Level l, const char *text)
{
	static const char *names[] = {"error", "info", "debug"};
	std::fprintf(stderr, "%s: %s: %s\n", g_program.load(), names[static_cast<int>(l)], text);
}

} // namespace lodestone::service
