/* SPDX-License-Identifier: BSD-3-Clause */
/*
 * Envelope encoding against the committed golden vectors (proto/vectors/, path in argv[1]),
 * decoder robustness on corrupted payloads, static-size limits, and the JSON rendering.
 * Runs natively and as ARMv6 code under qemu: the same bytes must come out on both.
 */
#include <errno.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "ls_frame.h"
#include "ls_msg.h"
#include "vectors.h"

static const char *vector_dir;

static size_t read_vector(const char *name, uint8_t *buf, size_t cap)
{
	char path[4096];

	snprintf(path, sizeof(path), "%s/%s.bin", vector_dir, name);
	FILE *f = fopen(path, "rb");

	if (!f) {
		fail_msg("cannot open %s", path);
	}
	size_t n = fread(buf, 1, cap, f);

	fclose(f);
	return n;
}

static void test_committed_vectors_match_this_builds_encoding(void **state)
{
	(void)state;
	static uint8_t mine[LS_FRAME_MAX_LEN], disk[LS_FRAME_MAX_LEN + 1];

	for (size_t i = 0; i < ls_vectors_count; i++) {
		ls_envelope env;
		size_t len;

		assert_int_equal(ls_vector_frame(&ls_vectors[i], &env, mine, sizeof(mine), &len),
				 0);
		size_t n = read_vector(ls_vectors[i].name, disk, sizeof(disk));

		if (n != len || memcmp(mine, disk, len) != 0) {
			fail_msg("vector %s: committed bytes differ from this build",
				 ls_vectors[i].name);
		}
	}
}

static void test_committed_vectors_decode_to_their_messages(void **state)
{
	(void)state;
	static uint8_t disk[LS_FRAME_MAX_LEN + 1], mine[LS_FRAME_MAX_LEN];
	static struct ls_frame_decoder d;

	for (size_t i = 0; i < ls_vectors_count; i++) {
		const struct ls_vector *v = &ls_vectors[i];
		size_t n = read_vector(v->name, disk, sizeof(disk)), used;
		struct ls_frame f;

		ls_frame_decoder_init(&d);
		int ev = ls_frame_decoder_feed(&d, disk, n, &used, &f);

		if (v->frame_version != 0) {
			assert_int_equal(ev, LS_FRAME_BAD_VERSION);
			assert_int_equal(d.last_version, v->frame_version);
			continue;
		}
		assert_int_equal(ev, LS_FRAME_OK);
		ls_envelope want, got;
		size_t len, relen;

		assert_int_equal(ls_vector_frame(v, &want, mine, sizeof(mine), &len), 0);
		assert_int_equal(ls_msg_decode(f.payload, f.len, &got), 0);
		/* Re-encoding what was decoded gives the payload minus the skipped unknown fields. */
		assert_int_equal(ls_msg_encode(&got, mine, sizeof(mine), &relen), 0);
		assert_int_equal(relen, f.len - v->unknown_len);
		assert_memory_equal(mine, f.payload, relen);
		assert_int_equal(got.which_body, want.which_body);
		assert_int_equal(got.seq, want.seq);
	}
}

static void test_corrupted_payloads_decode_cleanly_or_fail_with_ebadmsg(void **state)
{
	(void)state;
	static uint8_t frame[LS_FRAME_MAX_LEN];

	for (size_t i = 0; i < ls_vectors_count; i++) {
		ls_envelope env, out;
		size_t len;

		assert_int_equal(ls_vector_frame(&ls_vectors[i], &env, frame, sizeof(frame), &len),
				 0);
		uint8_t *p = frame + LS_FRAME_HEADER_LEN;
		size_t plen = len - LS_FRAME_OVERHEAD;

		/* Every bit flip and every truncation: ASan and UBSan watch for over-reads. */
		for (size_t bit = 0; bit < plen * 8; bit++) {
			p[bit / 8] ^= (uint8_t)(1u << (bit % 8));
			int rc = ls_msg_decode(p, plen, &out);

			assert_true(rc == 0 || rc == -EBADMSG);
			p[bit / 8] ^= (uint8_t)(1u << (bit % 8));
		}
		for (size_t cut = 0; cut < plen; cut++) {
			int rc = ls_msg_decode(p, cut, &out);

			assert_true(rc == 0 || rc == -EBADMSG);
		}
	}
}

static void test_string_longer_than_its_static_size_is_rejected(void **state)
{
	(void)state;
	/* Envelope.hello (field 7) { device_id (2): 33 bytes } -- the limit is 32. */
	uint8_t buf[64];
	size_t n = 0;

	buf[n++] = (7 << 3) | 2;
	buf[n++] = 2 + 33;
	buf[n++] = (2 << 3) | 2;
	buf[n++] = 33;
	memset(buf + n, 'a', 33);
	n += 33;
	ls_envelope env;

	assert_int_equal(ls_msg_decode(buf, n, &env), -EBADMSG);
	buf[1] = 2 + 32;
	buf[3] = 32;
	assert_int_equal(ls_msg_decode(buf, n - 1, &env), 0);
	assert_int_equal(strlen(env.body.hello.device_id), 32);
}

static void test_encode_reports_enospc_for_a_short_buffer(void **state)
{
	(void)state;
	uint8_t buf[LS_FRAME_MAX_LEN];
	ls_envelope env;
	size_t len, need;

	assert_int_equal(ls_vector_frame(&ls_vectors[0], &env, buf, sizeof(buf), &len), 0);
	assert_int_equal(ls_msg_encode(&env, buf, sizeof(buf), &need), 0);
	assert_int_equal(ls_msg_encode(&env, buf, need - 1, &len), -ENOSPC);
	assert_int_equal(ls_msg_frame(&env, buf, need + LS_FRAME_OVERHEAD - 1, &len), -ENOSPC);
	assert_int_equal(ls_msg_frame(&env, buf, need + LS_FRAME_OVERHEAD, &len), 0);
	assert_int_equal(len, need + LS_FRAME_OVERHEAD);
}

static void test_json_of_a_range_report_is_canonical_proto3(void **state)
{
	(void)state;
	uint8_t buf[LS_FRAME_MAX_LEN];
	char json[1024];
	ls_envelope env;
	size_t len;

	assert_int_equal(ls_vector_frame(&ls_vectors[3], &env, buf, sizeof(buf), &len), 0);
	int n = ls_msg_to_json(&env, json, sizeof(json));

	assert_true(n > 0);
	assert_string_equal(
		json, "{\"seq\":1043,\"sent_us\":\"1520631996170101\",\"range\":{\"tag_id\":1,"
		      "\"beacon_id\":3,\"seq\":1042,\"range_mm\":2880,"
		      "\"tag_time_us\":\"1520631996169449\",\"quality\":{"
		      "\"rx_power_dbm\":-79.25,\"fp_power_dbm\":-81.5,\"clock_offset_ppm\":-7,"
		      "\"nlos\":0.125,\"bias_correction_mm\":-23}}}");
	assert_int_equal(ls_msg_to_json(&env, json, 20), -ENOSPC);
}

int main(int argc, char **argv)
{
	const struct CMUnitTest tests[] = {
		cmocka_unit_test(test_committed_vectors_match_this_builds_encoding),
		cmocka_unit_test(test_committed_vectors_decode_to_their_messages),
		cmocka_unit_test(test_corrupted_payloads_decode_cleanly_or_fail_with_ebadmsg),
		cmocka_unit_test(test_string_longer_than_its_static_size_is_rejected),
		cmocka_unit_test(test_encode_reports_enospc_for_a_short_buffer),
		cmocka_unit_test(test_json_of_a_range_report_is_canonical_proto3),
	};

	if (argc != 2) {
		fprintf(stderr, "usage: %s VECTOR_DIR\n", argv[0]);
		return 2;
	}
	vector_dir = argv[1];
	return cmocka_run_group_tests(tests, NULL, NULL);
}
