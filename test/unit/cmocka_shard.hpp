// SPDX-License-Identifier: BSD-3-Clause
// One share of a CMocka group, so that a long test binary can run as several ctest tests side
// by side (the estimator's take three minutes under qemu): `--shard I/N` deals the tests out
// in blocks of `block` consecutive ones (a test's fixed and double runs stay together) and runs
// the I-th of every N blocks; no argument runs them all.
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
	if (argc == 3 && std::strcmp(argv[1], "--shard") == 0) {
		char *end = nullptr;
		i = std::strtoul(argv[2], &end, 10);
		if (end && *end == '/') {
			n = std::strtoul(end + 1, &end, 10);
		}
		if (!end || *end != '\0' || n == 0 || i >= n) {
			std::fprintf(stderr, "%s: --shard wants I/N with I < N, not '%s'\n",
				     argv[0], argv[2]);
			return 2;
		}
	} else if (argc != 1) {
		std::fprintf(stderr, "usage: %s [--shard I/N]\n", argv[0]);
		return 2;
	}
	std::vector<CMUnitTest> mine;
	for (std::size_t k = 0; k < N; k++) {
		if ((k / block) % n == i) {
			mine.push_back(tests[k]);
		}
	}
	return _cmocka_run_group_tests(group, mine.data(), mine.size(), nullptr, nullptr);
}

} // namespace lodestone::test
