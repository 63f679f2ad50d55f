// SPDX-License-Identifier: BSD-3-Clause
// CMocka from C++: its header declares C functions without extern "C" throughout.
#pragma once

#include <cstdarg>
#include <cstddef>
#include <cstdint>
#include <csetjmp>

extern "C" {
#include <cmocka.h>
}

/// assert_true with a printf-style message on failure.
#define expect_near(actual, expected, tol)                                                     \
	do {                                                                                   \
		const double a_ = (actual), e_ = (expected), t_ = (tol);                       \
		if (!(a_ - e_ <= t_ && e_ - a_ <= t_)) {                                       \
			fail_msg("%s = %.9g, expected %.9g within %.3g", #actual, a_, e_, t_); \
		}                                                                              \
	} while (0)
