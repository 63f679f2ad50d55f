// SPDX-License-Identifier: BSD-3-Clause
// One share of a CMocka group, so that a long test binary can run as several ctest tests side
// by side (the estimator's take minutes under qemu): `--shard I/N` deals the tests out in blocks
// of `block` consecutive ones (a test's fixed and double runs stay together) and runs the I-th
// of every N blocks; `--without TEXT` leaves out the tests whose name contains TEXT; no argument
// runs them all.
#pragma once

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <vector>

#include "cmocka.hpp"

namespace lodestone::test
{

template <std::size_t N>
int run_shard(const char *group, const CMUnitTest (&tests)[N], int argc, char **argv,
	      std::size_t block = 1)
{
	unsigned long i = 0, n = 1;
	const char *without = nullptr;
	for (int a = 1; a < argc; a += 2) {
		if (a + 1 < argc && std::strcmp(argv[a], "--shard") == 0) {
			char *end = nullptr;
			i = std::strtoul(argv[a + 1], &end, 10);
			if (end && *end == '/') {
				n = std::strtoul(end + 1, &end, 10);
			}
			if (!end || *end != '\0' || n == 0 || i >= n) {
				std::fprintf(stderr, "%s: --shard wants I/N with I < N, not '%s'\n",
					     argv[0], argv[a + 1]);
				return 2;
			}
		} else if (a + 1 < argc && std::strcmp(argv[a], "--without") == 0 &&
			   argv[a + 1][0] != '\0') {
			without = argv[a + 1];
		} else {
			std::fprintf(stderr, "usage: %s [--shard I/N] [--without TEXT]\n", argv[0]);
			return 2;
		}
	}
	std::vector<CMUnitTest> mine;
	for (std::size_t k = 0; k < N; k++) {
		if ((k / block) % n == i &&
		    (without == nullptr || std::strstr(tests[k].name, without) == nullptr)) {
			mine.push_back(tests[k]);
		}
	}
	if (mine.empty()) {
		std::fprintf(stderr, "%s: no test left to run\n", argv[0]);
		return 2;
	}
	return _cmocka_run_group_tests(group, mine.data(), mine.size(), nullptr, nullptr);
}

} // namespace lodestone::test
