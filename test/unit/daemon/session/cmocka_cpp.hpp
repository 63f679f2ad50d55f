// SPDX-License-Identifier: BSD-3-Clause
// CMocka from C++: its header wants these C headers first.
#pragma once

#include <csetjmp>
#include <cstdarg>
#include <cstddef>
#include <cstdint>

extern "C" {
#include <cmocka.h>
}
