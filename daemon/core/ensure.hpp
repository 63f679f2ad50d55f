// SPDX-License-Identifier: BSD-3-Clause
//
// LS_ENSURE: the one precondition macro (after Sophus' SOPHUS_ENSURE). A failed precondition is
// a programmer error: it prints where and why, then aborts. Documented in headers as
// "Precondition:". Always on — the checks guard entry points, never inner loops.
#pragma once

#include <cstdio>
#include <cstdlib>

#define LS_ENSURE(cond, msg)                                                                    \
	do {                                                                                    \
		if (!(cond)) [[unlikely]] {                                                     \
			std::fprintf(stderr, "%s:%d: precondition failed: %s (%s)\n", __FILE__, \
				     __LINE__, #cond, msg);                                     \
			std::abort();                                                           \
		}                                                                               \
	} while (0)
