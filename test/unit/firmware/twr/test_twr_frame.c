/* SPDX-License-Identifier: BSD-3-Clause */
/* The 802.15.4 ranging frames: golden bytes, round trips, and every way a frame can be bad. */
#include <errno.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "twr_frame.h"

static const uint8_t types[] = {TWR_MSG_POLL, TWR_MSG_RESPONSE, TWR_MSG_FINAL, TWR_MSG_REPORT};

static void assert_frames_equal(const struct twr_frame *a, const struct twr_frame *b)
{
	assert_int_equal(a->seq, b->seq);
	assert_int_equal(a->pan_id, b->pan_id);
	assert_int_equal(a->dst, b->dst);
	assert_int_equal(a->src, b->src);
	assert_int_equal(a->type, b->type);
	assert_int_equal(a->xid, b->xid);
	for (int i = 0; i < 3; i++) {
		assert_int_equal(a->ts[i], b->ts[i]);
	}
}

static struct twr_frame sample(uint8_t type)
{
	struct twr_frame f;

	memset(&f, 0, sizeof(f)); /* padding too: frames are compared field by field anyway */
	f = (struct twr_frame){
		.seq = 7,
		.pan_id = 0xDECA,
		.dst = 0x0001,
		.src = 0x0100,
		.type = type,
		.xid = 0x1234,
		.ts = {0x0102030405ull, 0xFFFFFFFFFFull, 0x00000000FFull},
	};

	if (type == TWR_MSG_POLL || type == TWR_MSG_FINAL) {
		memset(f.ts, 0, sizeof(f.ts));
	} else if (type == TWR_MSG_RESPONSE) {
		f.ts[1] = f.ts[2] = 0;
	}
	return f;
}

static void test_poll_and_report_golden_bytes(void **state)
{
	(void)state;
	/* PROTOCOL.md "UWB ranging frames" shows these. */
	static const uint8_t poll[] = {0x41, 0x88, 0x07, 0xCA, 0xDE, 0x01,
				       0x00, 0x00, 0x01, 0xA1, 0x34, 0x12};
	static const uint8_t report[] = {0x41, 0x88, 0x07, 0xCA, 0xDE, 0x01, 0x00, 0x00, 0x01,
					 0xA4, 0x34, 0x12, 0x05, 0x04, 0x03, 0x02, 0x01, 0xFF,
					 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0x00, 0x00, 0x00, 0x00};
	uint8_t buf[TWR_FRAME_MAX_LEN];
	size_t len;
	struct twr_frame f = sample(TWR_MSG_POLL);

	assert_int_equal(twr_frame_encode(&f, buf, sizeof(buf), &len), 0);
	assert_int_equal(len, sizeof(poll));
	assert_memory_equal(buf, poll, sizeof(poll));
	f = sample(TWR_MSG_REPORT);
	assert_int_equal(twr_frame_encode(&f, buf, sizeof(buf), &len), 0);
	assert_int_equal(len, sizeof(report));
	assert_memory_equal(buf, report, sizeof(report));
}

static void test_every_message_round_trips(void **state)
{
	(void)state;
	for (size_t i = 0; i < sizeof(types); i++) {
		struct twr_frame f = sample(types[i]), g;
		uint8_t buf[TWR_FRAME_MAX_LEN];
		size_t len;

		assert_int_equal(twr_frame_encode(&f, buf, sizeof(buf), &len), 0);
		assert_int_equal(len, twr_frame_len(types[i]));
		assert_int_equal(twr_frame_decode(buf, len, &g), 0);
		assert_frames_equal(&f, &g);
	}
}

static void test_truncated_or_padded_frames_are_refused(void **state)
{
	(void)state;
	for (size_t i = 0; i < sizeof(types); i++) {
		struct twr_frame f = sample(types[i]), g;
		uint8_t buf[TWR_FRAME_MAX_LEN + 4] = {0};
		size_t len;

		assert_int_equal(twr_frame_encode(&f, buf, sizeof(buf), &len), 0);
		for (size_t n = 0; n < len; n++) {
			int ret = twr_frame_decode(buf, n, &g);

			assert_true(ret == -EBADMSG);
		}
		assert_int_equal(twr_frame_decode(buf, len + 1, &g), -EBADMSG);
	}
}

static void test_other_frame_types_and_unknown_codes(void **state)
{
	(void)state;
	struct twr_frame f = sample(TWR_MSG_POLL), g;
	uint8_t buf[TWR_FRAME_MAX_LEN];
	size_t len;

	assert_int_equal(twr_frame_encode(&f, buf, sizeof(buf), &len), 0);
	/* An ACK, a beacon frame, long addresses, a security bit: not ours. */
	const uint16_t fcs[] = {0x0002, 0x8840, 0xCC41, 0x8849, 0x8861, 0x9841};

	for (size_t i = 0; i < sizeof(fcs) / sizeof(fcs[0]); i++) {
		uint8_t b[TWR_FRAME_MAX_LEN];

		memcpy(b, buf, len);
		b[0] = (uint8_t)fcs[i];
		b[1] = (uint8_t)(fcs[i] >> 8);
		assert_int_equal(twr_frame_decode(b, len, &g), -EBADMSG);
	}
	buf[9] = 0x55;
	assert_int_equal(twr_frame_decode(buf, len, &g), -ENOMSG);
	assert_int_equal(twr_frame_decode(NULL, 0, &g), -EBADMSG);
}

static void test_encode_errors(void **state)
{
	(void)state;
	struct twr_frame f = sample(TWR_MSG_REPORT);
	uint8_t buf[TWR_FRAME_MAX_LEN];
	size_t len;

	assert_int_equal(twr_frame_encode(&f, buf, 10, &len), -ENOSPC);
	f.type = 0x42;
	assert_int_equal(twr_frame_encode(&f, buf, sizeof(buf), &len), -EINVAL);
	/* Timestamps above 40 bits are cut to 40. */
	f = sample(TWR_MSG_RESPONSE);
	f.ts[0] = 0xAB0102030405ull;
	struct twr_frame g;

	assert_int_equal(twr_frame_encode(&f, buf, sizeof(buf), &len), 0);
	assert_int_equal(twr_frame_decode(buf, len, &g), 0);
	assert_int_equal(g.ts[0], 0x0102030405ull);
}

int main(void)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_poll_and_report_golden_bytes),
		cmocka_unit_test(test_every_message_round_trips),
		cmocka_unit_test(test_truncated_or_padded_frames_are_refused),
		cmocka_unit_test(test_other_frame_types_and_unknown_codes),
		cmocka_unit_test(test_encode_errors),
	};

	return cmocka_run_group_tests(tests, NULL, NULL);
}
