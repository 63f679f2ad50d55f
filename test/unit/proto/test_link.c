/* SPDX-License-Identifier: BSD-3-Clause */
/*
 * The message-per-unit links (proto/c/ls_link.h): 64-byte HID reports, the per-stream sequence
 * check, the GATT UUIDs and CAN ids, checked against the rules in proto/PROTOCOL.md.
 * Runs natively and as ARMv6 code under qemu.
 */
#include <errno.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "ls_link.h"
#include "ls_msg.h"

static ls_envelope range_env(uint32_t seq, int32_t range_mm, bool quality)
{
	ls_envelope e;

	memset(&e, 0, sizeof(e));
	e.seq = seq;
	e.sent_us = 1234567890123ull;
	e.which_body = lodestone_v1_Envelope_range_tag;
	e.body.range.tag_id = 0x0100;
	e.body.range.beacon_id = 3;
	e.body.range.seq = seq * 7u;
	e.body.range.range_mm = range_mm;
	e.body.range.tag_time_us = 987654321ull;
	e.body.range.has_quality = quality;
	e.body.range.quality.rx_power_dbm = -81.5f;
	e.body.range.quality.fp_power_dbm = -84.25f;
	e.body.range.quality.clock_offset_ppm = 3.5f;
	e.body.range.quality.nlos = 0.25f;
	e.body.range.quality.bias_correction_mm = -42;
	return e;
}

static void test_hid_report_round_trips_a_typical_range(void **state)
{
	(void)state;
	uint8_t rep[LS_HID_REPORT_LEN];
	ls_envelope in = range_env(5, 4321, true), out;
	bool stripped = true;

	assert_int_equal(ls_hid_encode(&in, rep, &stripped), 0);
	assert_false(stripped);
	/* PROTOCOL.md: byte 0 is the length n (1..63), the rest after the envelope is zero. */
	assert_true(rep[0] >= 1 && rep[0] <= LS_HID_MAX_ENVELOPE);
	for (size_t i = 1u + rep[0]; i < sizeof(rep); i++) {
		assert_int_equal(rep[i], 0);
	}
	assert_int_equal(ls_hid_decode(rep, sizeof(rep), &out), 0);
	assert_int_equal(out.seq, 5);
	assert_int_equal(out.body.range.range_mm, 4321);
	assert_true(out.body.range.has_quality);
	assert_int_equal(out.body.range.quality.bias_correction_mm, -42);
}

static void test_hid_drops_quality_fields_before_the_report(void **state)
{
	(void)state;
	uint8_t rep[LS_HID_REPORT_LEN];
	/* Largest numbers everywhere: the envelope then needs more than 63 bytes. */
	ls_envelope in = range_env(UINT32_MAX, INT32_MIN, true), out;
	uint8_t full[256];
	size_t n;
	bool stripped = false;

	in.sent_us = UINT64_MAX;
	in.body.range.tag_id = UINT32_MAX;
	in.body.range.beacon_id = UINT32_MAX;
	in.body.range.seq = UINT32_MAX;
	in.body.range.tag_time_us = UINT64_MAX;
	in.body.range.quality.bias_correction_mm = INT32_MIN;
	assert_int_equal(ls_msg_encode(&in, full, sizeof(full), &n), 0);
	assert_true(n > LS_HID_MAX_ENVELOPE);
	assert_int_equal(ls_hid_encode(&in, rep, &stripped), 0);
	assert_true(stripped);
	assert_int_equal(ls_hid_decode(rep, sizeof(rep), &out), 0);
	assert_false(out.body.range.has_quality);
	assert_int_equal(out.body.range.range_mm, INT32_MIN);
	assert_int_equal(out.body.range.tag_time_us, UINT64_MAX);
}

static void test_hid_refuses_an_envelope_that_never_fits(void **state)
{
	(void)state;
	uint8_t rep[LS_HID_REPORT_LEN];
	ls_envelope e;

	memset(&e, 0, sizeof(e));
	e.seq = 1;
	e.which_body = lodestone_v1_Envelope_error_tag;
	memset(e.body.error.text, 'x', 100);
	assert_int_equal(ls_hid_encode(&e, rep, NULL), -EMSGSIZE);
}

static void test_hid_decode_names_every_bad_report(void **state)
{
	(void)state;
	uint8_t rep[LS_HID_REPORT_LEN + 8];
	ls_envelope in = range_env(9, 1000, true), out;

	assert_int_equal(ls_hid_encode(&in, rep, NULL), 0);
	/* Every shorter read is short, every longer one oversize, whatever the bytes say. */
	for (size_t len = 0; len < LS_HID_REPORT_LEN; len++) {
		assert_int_equal(ls_hid_decode(rep, len, &out), LS_HID_SHORT);
	}
	memset(rep + LS_HID_REPORT_LEN, 0, 8);
	for (size_t len = LS_HID_REPORT_LEN + 1; len <= sizeof(rep); len++) {
		assert_int_equal(ls_hid_decode(rep, len, &out), LS_HID_OVERSIZE);
	}
	uint8_t n = rep[0];

	rep[0] = 0;
	assert_int_equal(ls_hid_decode(rep, LS_HID_REPORT_LEN, &out), LS_HID_BAD_LENGTH);
	for (unsigned bad = LS_HID_MAX_ENVELOPE + 1u; bad <= 255u; bad++) {
		rep[0] = (uint8_t)bad;
		assert_int_equal(ls_hid_decode(rep, LS_HID_REPORT_LEN, &out), LS_HID_BAD_LENGTH);
	}
	/* A length that cuts the envelope inside a field: not an Envelope. */
	rep[0] = (uint8_t)(n - 1u);
	assert_int_equal(ls_hid_decode(rep, LS_HID_REPORT_LEN, &out), LS_HID_MALFORMED);
	assert_string_equal(ls_hid_error_name(LS_HID_MALFORMED), "malformed");
	assert_string_equal(ls_hid_error_name(LS_HID_SHORT), "short");
}

static void test_hid_decoder_survives_every_bit_flip(void **state)
{
	(void)state;
	uint8_t rep[LS_HID_REPORT_LEN], bad[LS_HID_REPORT_LEN];
	ls_envelope in = range_env(3, 2500, true), out;

	assert_int_equal(ls_hid_encode(&in, rep, NULL), 0);
	for (size_t bit = 0; bit < 8 * sizeof(rep); bit++) {
		memcpy(bad, rep, sizeof(rep));
		bad[bit / 8] ^= (uint8_t)(1u << (bit % 8));
		int r = ls_hid_decode(bad, sizeof(bad), &out);

		assert_true(r == 0 || r == LS_HID_BAD_LENGTH || r == LS_HID_MALFORMED);
	}
}

static void test_seq_counts_gaps_duplicates_and_reordering(void **state)
{
	(void)state;
	struct ls_seq s;

	memset(&s, 0, sizeof(s));
	/* The first numbered envelope starts the stream whatever its number. */
	assert_int_equal(ls_seq_check(&s, 40), LS_SEQ_OK);
	assert_int_equal(ls_seq_check(&s, 41), LS_SEQ_OK);
	assert_int_equal(ls_seq_check(&s, 45), LS_SEQ_OK); /* 42..44 lost */
	assert_int_equal(ls_seq_check(&s, 45), LS_SEQ_DUPLICATE);
	assert_int_equal(ls_seq_check(&s, 43), LS_SEQ_OUT_OF_ORDER);
	assert_int_equal(ls_seq_check(&s, 0), LS_SEQ_UNNUMBERED);
	assert_int_equal(ls_seq_check(&s, 46), LS_SEQ_OK);
	assert_int_equal(s.accepted, 4);
	assert_int_equal(s.lost, 3);
	assert_int_equal(s.duplicate, 1);
	assert_int_equal(s.out_of_order, 1);
	assert_int_equal(s.unnumbered, 1);
	/* A new stream (reconnect) may start low again; counters carry on. */
	ls_seq_restart(&s);
	assert_int_equal(ls_seq_check(&s, 1), LS_SEQ_OK);
	assert_int_equal(s.accepted, 5);
	assert_int_equal(s.lost, 3);
}

static void test_seq_jump_to_the_top_counts_every_missing_number(void **state)
{
	(void)state;
	struct ls_seq s;

	memset(&s, 0, sizeof(s));
	assert_int_equal(ls_seq_check(&s, 1), LS_SEQ_OK);
	assert_int_equal(ls_seq_check(&s, UINT32_MAX), LS_SEQ_OK);
	assert_int_equal(s.lost, (uint64_t)UINT32_MAX - 2u);
}

static void test_gatt_uuids_are_the_documented_ones(void **state)
{
	(void)state;
	/* PROTOCOL.md: 6e4c000N-7a1d-4c8e-9b3f-4c4f44455354, little-endian on the air. */
	const uint8_t be[16] = {0x6e, 0x4c, 0x00, 0x01, 0x7a, 0x1d, 0x4c, 0x8e,
				0x9b, 0x3f, 0x4c, 0x4f, 0x44, 0x45, 0x53, 0x54};
	const uint8_t *u[4] = {ls_gatt_service_uuid, ls_gatt_range_uuid, ls_gatt_config_uuid,
			       ls_gatt_stats_uuid};

	for (unsigned k = 0; k < 4; k++) {
		for (unsigned i = 0; i < 16; i++) {
			uint8_t want = i == 3 ? (uint8_t)(k + 1u) : be[i];

			assert_int_equal(u[k][15 - i], want);
		}
	}
	/* The characteristics differ from the service and from each other. */
	assert_memory_not_equal(ls_gatt_range_uuid, ls_gatt_config_uuid, 16);
}

static void test_can_ids_follow_the_table(void **state)
{
	(void)state;
	for (uint32_t id = 0; id <= LS_CAN_MAX_BEACON; id++) {
		uint32_t tx = ls_can_beacon_tx_id(id), rx = ls_can_beacon_rx_id(id);

		assert_true(tx >= 0x600 && tx < 0x700);
		assert_true(rx >= 0x700 && rx < 0x7FF); /* 0x7FF stays reserved */
		assert_int_equal(rx - tx, 0x100);
	}
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_hid_report_round_trips_a_typical_range),
		cmocka_unit_test(test_hid_drops_quality_fields_before_the_report),
		cmocka_unit_test(test_hid_refuses_an_envelope_that_never_fits),
		cmocka_unit_test(test_hid_decode_names_every_bad_report),
		cmocka_unit_test(test_hid_decoder_survives_every_bit_flip),
		cmocka_unit_test(test_seq_counts_gaps_duplicates_and_reordering),
		cmocka_unit_test(test_seq_jump_to_the_top_counts_every_missing_number),
		cmocka_unit_test(test_gatt_uuids_are_the_documented_ones),
		cmocka_unit_test(test_can_ids_follow_the_table),
	};

	return cmocka_run_group_tests(tests, NULL, NULL);
}
