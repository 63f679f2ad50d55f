// SPDX-License-Identifier: BSD-3-Clause
//
// Bluetooth device addresses as text (firmware/ble/bt_link.h): "AA:BB:CC:DD:EE:FF", most
// significant byte first, to the little-endian bytes of the HCI/L2CAP structures and back.
#include <errno.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>
#include <cmocka.h>
#include "bt_link.h"

static void test_addr_text_round_trips_in_little_endian_order(void **state)
{
	(void)state;
	uint8_t a[6];
	char back[18];

	assert_int_equal(bt_addr_parse("00:AA:01:bb:7f:C3", a), 0);
	const uint8_t want[6] = {0xC3, 0x7F, 0xBB, 0x01, 0xAA, 0x00};

	assert_memory_equal(a, want, 6);
	bt_addr_format(a, back);
	assert_string_equal(back, "00:AA:01:BB:7F:C3");
}

static void test_anything_but_six_hex_pairs_is_refused_and_changes_nothing(void **state)
{
	(void)state;
	static const char *const bad[] = {
		"",
		"00:AA:01:BB:7F",     /* five */
		"00:AA:01:BB:7F:C3:", /* trailing */
		"00:AA:01:BB:7F:C",   /* short pair */
		"00-AA-01-BB-7F-C3",  /* other separator */
		"0G:AA:01:BB:7F:C3",  /* not hex */
		" 0:AA:01:BB:7F:C3",  /* space */
		"00:AA:01:BB:7F:C3x", /* too long */
	};
	for (size_t i = 0; i < sizeof(bad) / sizeof(bad[0]); i++) {
		uint8_t a[6] = {1, 2, 3, 4, 5, 6};
		const uint8_t was[6] = {1, 2, 3, 4, 5, 6};

		assert_int_equal(bt_addr_parse(bad[i], a), -EINVAL);
		assert_memory_equal(a, was, 6);
	}
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_addr_text_round_trips_in_little_endian_order),
		cmocka_unit_test(test_anything_but_six_hex_pairs_is_refused_and_changes_nothing),
	};
	return cmocka_run_group_tests(tests, NULL, NULL);
}
