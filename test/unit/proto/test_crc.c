/* SPDX-License-Identifier: BSD-3-Clause */
/* CRC parameters against the RevEng catalogue's check values, and incremental use. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "ls_crc.h"

static const uint8_t check[] = "123456789";

static void test_crc16_matches_catalogue_check_value(void **state)
{
	(void)state;
	assert_int_equal(ls_crc16(check, 9), 0x29B1);
	assert_int_equal(ls_crc16(check, 0), 0xFFFF); /* init value, no data */
}

static void test_crc32c_matches_catalogue_check_value(void **state)
{
	(void)state;
	assert_int_equal(ls_crc32c(check, 9), 0xE3069283u);
	assert_int_equal(ls_crc32c(check, 0), 0u);
}

static void test_crc32c_incremental_equals_one_shot(void **state)
{
	(void)state;
	for (size_t split = 0; split <= 9; split++) {
		uint32_t c = ls_crc32c_update(0, check, split);

		c = ls_crc32c_update(c, check + split, 9 - split);
		assert_int_equal(c, 0xE3069283u);
	}
}

static void test_crc_detects_every_single_bit_flip(void **state)
{
	(void)state;
	uint8_t buf[64];

	for (size_t i = 0; i < sizeof(buf); i++) {
		buf[i] = (uint8_t)(i * 37u + 11u);
	}
	uint16_t c16 = ls_crc16(buf, sizeof(buf));
	uint32_t c32 = ls_crc32c(buf, sizeof(buf));

	for (size_t bit = 0; bit < sizeof(buf) * 8; bit++) {
		buf[bit / 8] ^= (uint8_t)(1u << (bit % 8));
		assert_int_not_equal(ls_crc16(buf, sizeof(buf)), c16);
		assert_int_not_equal(ls_crc32c(buf, sizeof(buf)), c32);
		buf[bit / 8] ^= (uint8_t)(1u << (bit % 8));
	}
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_crc16_matches_catalogue_check_value),
		cmocka_unit_test(test_crc32c_matches_catalogue_check_value),
		cmocka_unit_test(test_crc32c_incremental_equals_one_shot),
		cmocka_unit_test(test_crc_detects_every_single_bit_flip),
	};

	return cmocka_run_group_tests(tests, NULL, NULL);
}
